//! Thesis chapter 2 end to end, in one process: the e-puck plans, positions, approaches
//! and pushes the 9 cm box through the narrow passage of Environment 1 to scenario 1's
//! target (1.3, 0.75, 0), under pose noise and a floor-friction mismatch.

mod common;

use common::{run_in, scenario, topic, Layout};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_robot_pushes_the_box_through_the_passage() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run_in(&scenario("thesis/ch2-s1.toml"), &tmp.path().join("out"), Layout::Harness).await;
    assert!(o.summary.success, "{:?}", o.summary);
    let m = &o.summary.metrics;
    let r = m.report.as_ref().expect("the pushing robot reported");
    let pos = m.final_position_error_m.unwrap();
    let rot = m.final_orientation_error_rad.unwrap();
    // The scenario's tolerance is 5 cm and 0.15 rad; thesis scenario 1: 1.3 cm, 0.046 rad.
    assert!(pos < 0.02 && rot < 0.06, "ended {pos} m and {rot} rad from the target");
    assert!(r.pushes >= 1 && r.mpc_steps > 100);
    // The FSM's phases went into the recording: it positioned, approached and pushed.
    let statuses = topic(&o, "robot/0/status");
    let states: Vec<protocol::AgentState> =
        statuses.iter().map(|b| serde_json::from_slice::<protocol::AgentStatus>(b).unwrap().state).collect();
    use protocol::AgentState::{Approach, Done, Positioning, Pushing};
    for phase in [Positioning, Approach, Pushing, Done] {
        assert!(states.contains(&phase), "no {phase:?} in {states:?}");
    }
}

/// A thesis scenario with a seed, through the harness; the temporary folder holds its
/// outputs.
async fn run_thesis(name: &str, seed: u64) -> (tempfile::TempDir, pushswarm::RunOutcome) {
    let tmp = tempfile::tempdir().unwrap();
    let mut opts = common::options(&scenario(&format!("thesis/{name}.toml")), &tmp.path().join("out"), Layout::Harness);
    opts.seed = Some(seed);
    let o = pushswarm::run(opts).await.unwrap_or_else(|e| panic!("{name}: {e}"));
    (tmp, o)
}

/// The N of Environment 2 with three side changes (ch2-s5, seed 2): before the robot
/// routed round the box with its bumper's footprint clear, each side change knocked the
/// box ~0.4 rad, the next approach met it off the plan, and the run re-planned six times
/// and ended 0.19 m off the target.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn side_changes_in_the_n_do_not_knock_the_box() {
    let (_tmp, o) = run_thesis("ch2-s5", 2).await;
    assert!(o.summary.success, "{:?}", o.summary);
    let m = &o.summary.metrics;
    let r = m.report.as_ref().expect("the pushing robot reported");
    assert!(r.side_changes >= 2, "{m:?}");
    assert_eq!(r.replans, 0, "{m:?}");
}

/// Positioning beside the box near the N's lower wall (ch2-s4, seed 10): the route used
/// to go on from the stand-off pose to one 4 cm nearer the side, a sharp corner when it
/// came from beside the box, and the MPC cut it into the box (7 cm, 0.5 rad; the re-plan
/// from there failed). The box must not move while the robot positions.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn positioning_does_not_move_the_box() {
    let (_tmp, o) = run_thesis("ch2-s4", 10).await;
    assert!(o.summary.success, "{:?}", o.summary);
    let frames = topic(&o, "/frame");
    // Box pose at the first and the last frame of each positioning phase (the phase the
    // robot's previous command reported, relayed in the frame).
    let mut spans: Vec<([f64; 3], [f64; 3])> = Vec::new();
    let mut inside = false;
    for b in &frames {
        let f: protocol::WorldFrame = serde_json::from_slice(b).unwrap();
        let q = f.objects[0].pose;
        let pose = [q.x, q.y, q.theta];
        let positioning = f.robots[0].phase == Some(protocol::Phase::Positioning);
        match (positioning, inside) {
            (true, false) => spans.push((pose, pose)),
            (true, true) => spans.last_mut().unwrap().1 = pose,
            _ => {}
        }
        inside = positioning;
    }
    assert!(spans.len() >= 3, "the plan has side changes: {} positioning phases", spans.len());
    for (i, (a, b)) in spans.iter().enumerate() {
        let moved = (b[0] - a[0]).hypot(b[1] - a[1]);
        let turned = mechanics::kinematics::wrap_angle(b[2] - a[2]).abs();
        assert!(moved < 0.01 && turned < 0.05, "positioning {i} moved the box {moved} m, {turned} rad");
    }
}

/// A room the thesis's planner cannot plan (the L-shaped corridor into a room,
/// scenarios/ch2-clutter/, target turned by π/4 from the way in): the whole-pose search
/// plans it, and the pushes take the box there through the corridor's corner.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_box_goes_round_a_corridor_corner_to_a_turned_target() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run_in(&scenario("ch2-clutter/ch2-clutter-corner-t3.toml"), &tmp.path().join("out"), Layout::Harness).await;
    assert!(o.summary.success, "{:?}", o.summary);
    let r = o.summary.metrics.report.as_ref().expect("the pushing robot reported");
    assert!(r.lattice_plans >= 1 && r.side_changes >= 1, "{r:?}");
    // The object never left the free space: each recorded pose clear of the walls.
    let sc = protocol::scenario::load(&scenario("ch2-clutter/ch2-clutter-corner-t3.toml")).unwrap();
    let outline = sc.objects[0].shape.outline();
    let walls: Vec<Vec<[f64; 2]>> = sc.obstacles.iter().map(|w| w.outline()).collect();
    for b in topic(&o, "/frame") {
        let f: protocol::WorldFrame = protocol::decode(&b).unwrap();
        let p = f.objects[0].pose;
        let body = mechanics::geometry::transform(&outline, p.x, p.y, p.theta);
        for w in &walls {
            assert!(!mechanics::geometry::polygons_overlap(&body, w), "the box in a wall at t = {}", f.time_s);
        }
    }
}
