//! `pushswarm replay`: fresh agent and coordinator cores over a recorded run's inputs
//! give the recorded outputs byte for byte; a changed parameter shows where it departs.

mod common;

use common::{first_target, run_in, Layout};
use pushswarm::replay::{replay, ReplayOptions};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recorded_swarm_run_replays_without_a_difference() {
    let tmp = tempfile::tempdir().unwrap();
    let p = first_target("thesis/ch4-octagon-8.toml", tmp.path(), "consensus");
    // Recorded over Zenoh, one process per role: the recorder's order is not the agents'.
    let o = run_in(&p, &tmp.path().join("run"), Layout::MultiProcess).await;
    assert!(o.summary.success, "{:?}", o.summary);
    let mcap = o.out_dir.join("run.mcap");
    let r = replay(&mcap, &ReplayOptions::default()).unwrap();
    assert!(r.identical(), "{r:?}");
    let robots = u64::from(o.summary.robots);
    assert!(r.compared >= robots * o.summary.ticks, "every command of every tick compared: {r:?}");
    let one = replay(&mcap, &ReplayOptions { robot: Some(3), ..Default::default() }).unwrap();
    assert!(one.identical() && one.compared >= o.summary.ticks && one.compared < r.compared, "{one:?}");
    assert!(replay(&mcap, &ReplayOptions { robot: Some(8), ..Default::default() }).is_err(), "no robot 8");

    // A shorter time limit: the coordinator ends the run at the first frame at or past
    // it, and nothing before that frame differs.
    let mut sc = protocol::scenario::load(&p).unwrap();
    sc.time.limit_s = 10.0;
    let r = replay(&mcap, &ReplayOptions { scenario: Some(sc.clone()), ..Default::default() }).unwrap();
    let d = r.first.expect("the run departs");
    assert_eq!((d.tick, d.role.as_str()), (200, "coordinator"), "{d}");

    // An agent's own parameter: robot 3 departs, the recording's other robots do not.
    sc.time.limit_s = 300.0;
    sc.controller.goto.lookahead_m *= 2.0;
    let r = replay(&mcap, &ReplayOptions { robot: Some(3), scenario: Some(sc) }).unwrap();
    let d = r.first.expect("robot 3 departs");
    assert_eq!(d.role, "agent 3");
    assert!(d.topic.ends_with("robot/3/cmd") || d.topic.ends_with("robot/3/status"), "{d}");
    assert!(d.tick < o.summary.ticks);
}
