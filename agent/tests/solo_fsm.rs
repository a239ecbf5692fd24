//! The pushing behaviour on scripted frames: a plan that cannot exist ends in a failure
//! after the preemptive pushes of §2.5 were tried, and the failure and its reason go on
//! the wire for the coordinator.

use agent::solo::Solo;
use agent::supervisor::Phase;
use agent::Agent;
use protocol::scenario::{Scenario, TaskSpec};
use protocol::{ObjectState, Pose2, RobotState, Task, TaskKind, WorldFrame};

/// Scenario 1 with the passage walled up: the target cannot be reached.
fn walled_up() -> Scenario {
    let src = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/thesis/ch2-s1.toml")).unwrap();
    let src = src
        .replace("center = [0.95, 0.625]", "center = [0.95, 0.2]")
        .replace("size = [0.1, 0.75]", "size = [0.1, 1.6]");
    protocol::scenario::parse("walled-up.toml", &src).unwrap()
}

/// The scenario's initial poses as frame `seq`.
fn frame(sc: &Scenario, seq: u64) -> WorldFrame {
    let p = |v: [f64; 3]| Pose2::new(v[0], v[1], v[2]);
    WorldFrame {
        contacts: Vec::new(),
        density: None,
        seq,
        time_s: seq as f64 * sc.time.tick_s,
        task_version: 1,
        robots: vec![RobotState::at(0, p(sc.robots[0].pose))],
        objects: vec![ObjectState::at(0, p(sc.objects[0].pose))],
    }
}

#[test]
fn no_plan_after_the_preemptive_pushes_is_a_failure() {
    let sc = walled_up();
    let TaskSpec::Push { target, .. } = sc.task else { panic!("a push scenario") };
    let mut solo = Solo::new(0, 0, &sc, (0.05, 0.15), Default::default()).unwrap();
    let out = solo.step(&frame(&sc, 0), target);
    assert_eq!(out.phase, Phase::Failed);
    assert_eq!(out.wheels, (0.0, 0.0), "a failed behaviour holds still");
    assert!(solo.detail.starts_with("planner:"), "{}", solo.detail);
    let r = solo.report.clone();
    // The first plan, then one from the end of every preemptive push that had room.
    assert!(r.plans > 1, "preemptive pushes were tried: {r:?}");
    assert_eq!(r.plan_failures, r.plans, "every plan failed: {r:?}");
    assert_eq!(r.planning_time_s, 0.0, "no clock was handed in: no time measured");
    // It stays failed: the next frame changes nothing.
    assert_eq!(solo.step(&frame(&sc, 1), target).phase, Phase::Failed);
    assert_eq!(solo.report.plans, r.plans);
}

#[test]
fn the_failure_and_its_reason_go_on_the_wire() {
    let sc = walled_up();
    let TaskSpec::Push { target, tolerance_m, heading_tolerance_rad, .. } = sc.task else { panic!() };
    let mut a = Agent::new(0, &sc);
    let task = Task {
        seq: 0,
        time_s: 0.0,
        version: 1,
        kind: TaskKind::Push { robot: 0, object: 0, target, tolerance_m, heading_tolerance_rad },
    };
    let answer = a.answer(&frame(&sc, 0), &task, None, &Default::default());
    assert_eq!(answer.cmd.phase, Some(Phase::Failed));
    let why = answer.cmd.failure.expect("a reason");
    assert!(why.starts_with("planner:") && why.len() <= protocol::MAX_REASON_BYTES, "{why}");
    let st = answer.status.expect("the first status is always sent");
    assert_eq!(st.state, protocol::AgentState::Failed);
    assert!(st.report.is_some(), "the pushing behaviour's report rides with its status");
    // Another robot of the same task is idle.
    let mut b = Agent::new(0, &sc);
    let other =
        Task { kind: TaskKind::Push { robot: 1, object: 0, target, tolerance_m, heading_tolerance_rad }, ..task };
    assert_eq!(
        b.answer(&frame(&sc, 0), &other, None, &Default::default()).status.unwrap().state,
        protocol::AgentState::NotThePusher
    );
}
