//! The push planner in clutter (scenarios/ch2-clutter/: four rooms, eight target
//! orientations each, every one reachable): each case has a plan, and so does each start
//! pose moved by a few millimetres. Planning only; the campaign
//! (scenarios/campaigns/ch2-clutter.toml) runs the pushes and reports the planning time.

use agent::solo::Solo;
use protocol::scenario::TaskSpec;
use std::path::Path;

fn cases() -> Vec<std::path::PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/ch2-clutter");
    let mut v: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    v.sort();
    assert_eq!(v.len(), 32, "4 rooms × 8 orientations");
    v
}

#[test]
fn every_reachable_target_in_clutter_has_a_plan_from_nearby_starts_too() {
    let mut failed = Vec::new();
    for path in cases() {
        let sc = protocol::scenario::load(&path).unwrap();
        let TaskSpec::Push { robot, object, target, tolerance_m, heading_tolerance_rad } = sc.task else {
            panic!("{}: a push scenario", path.display())
        };
        let start = sc.objects[object as usize].pose;
        // The start as written, and moved by 2 mm in x, in y, and by 0.01 rad.
        for d in [[0.0, 0.0, 0.0], [0.002, 0.0, 0.0], [0.0, -0.002, 0.0], [0.0, 0.0, 0.01]] {
            let mut solo =
                Solo::new(robot, object, &sc, (tolerance_m, heading_tolerance_rad), Default::default()).unwrap();
            let from = [start[0] + d[0], start[1] + d[1], start[2] + d[2]];
            match solo.debug_plan(from, target) {
                Ok(plan) => assert!(!plan.is_empty(), "{}: an empty plan", path.display()),
                Err(e) => failed.push(format!("{} from {from:?}: {e}", path.file_name().unwrap().to_string_lossy())),
            }
        }
    }
    assert!(failed.is_empty(), "{} of 128 starts have no plan:\n{}", failed.len(), failed.join("\n"));
}

/// The rooms are beyond the thesis's planner: its two layers alone (no preemptive
/// pushes) leave cases unplanned that the whole-pose search plans. The count is printed
/// for the README (`cargo test --release -p agent --test clutter_plans -- --nocapture`).
#[test]
fn the_thesis_planner_alone_leaves_cases_unplanned() {
    let mut planned = 0;
    for path in cases() {
        let mut sc = protocol::scenario::load(&path).unwrap();
        sc.controller.push.planner = protocol::scenario::controller::PushPlanner::Thesis;
        sc.controller.push.preemptive_tries = 0;
        let TaskSpec::Push { robot, object, target, tolerance_m, heading_tolerance_rad } = sc.task else {
            panic!("{}: a push scenario", path.display())
        };
        let mut solo = Solo::new(robot, object, &sc, (tolerance_m, heading_tolerance_rad), Default::default()).unwrap();
        planned += usize::from(solo.debug_plan(sc.objects[object as usize].pose, target).is_ok());
    }
    println!("the thesis's two layers alone, no preemptive pushes: {planned} of 32 clutter cases planned");
    assert!(planned < 32, "the thesis's planner plans every room: the rooms test nothing beyond it");
}
