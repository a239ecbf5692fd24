//! Whole scenarios in one process, every role with its own Zenoh session over a real
//! router on loopback, lockstep.

mod common;

use common::{scenario, Layout};
use pushswarm::recorder::read_topic;
use pushswarm::{run, RunOptions};
use std::path::Path;

async fn run_in(dir: &Path, name: &str, in_process: bool) -> pushswarm::RunOutcome {
    let layout = if in_process { Layout::InProcess } else { Layout::MultiProcess };
    common::run_in(&scenario(name), dir, layout).await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn eight_agents_reach_their_goals_deterministically() {
    let tmp = tempfile::tempdir().unwrap();
    let a = run_in(&tmp.path().join("a"), "goto-8.toml", true).await;
    assert!(a.summary.success, "{:?}", a.summary);
    assert_eq!(a.summary.robots, 8);
    assert_eq!(a.summary.processes, Some(1));
    assert!(a.summary.targets.iter().all(|t| t.reached_at_s.is_some()));
    let err = a.summary.metrics.final_position_error_max_m.unwrap();
    assert!(err <= 0.02, "final error {err}");
    // Every tick was answered by every agent: no lockstep timeouts.
    let stats = a.stats.clone().unwrap();
    assert_eq!(stats.lockstep_timeouts, 0);
    assert_eq!(stats.rejected_messages, 0);

    let b = run_in(&tmp.path().join("b"), "goto-8.toml", true).await;
    let fa = read_topic(&a.out_dir.join("run.mcap"), "/frame").unwrap();
    let fb = read_topic(&b.out_dir.join("run.mcap"), "/frame").unwrap();
    assert_eq!(fa.len() as u64, a.summary.ticks + 1, "one frame per tick, 0..=ticks");
    assert!(fa == fb, "frame payloads differ between two runs");
    assert_eq!(a.summary.ticks, b.summary.ticks);

    // The outputs are there: summary, plot, and a Foxglove scene channel.
    assert!(a.out_dir.join("summary.json").exists());
    let svg = std::fs::read_to_string(a.out_dir.join("trajectories.svg")).unwrap();
    assert!(svg.contains("<svg"));
    let scene = read_topic(&a.out_dir.join("run.mcap"), "/scene").unwrap();
    assert!(scene.len() > fa.len(), "a scene update per frame plus the static scene");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_process_per_robot_gives_the_same_frames_as_one_process() {
    let tmp = tempfile::tempdir().unwrap();
    let multi = run_in(&tmp.path().join("multi"), "goto-8.toml", false).await;
    assert!(multi.summary.success, "{:?}", multi.summary);
    assert_eq!(multi.summary.processes, Some(11), "launcher + coordinator + simulator + 8 agents");
    let single = run_in(&tmp.path().join("single"), "goto-8.toml", true).await;
    let fm = read_topic(&multi.out_dir.join("run.mcap"), "/frame").unwrap();
    let fs = read_topic(&single.out_dir.join("run.mcap"), "/frame").unwrap();
    assert!(fm == fs, "multi-process and in-process frames differ");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn noisy_late_motion_capture_is_seeded() {
    let tmp = tempfile::tempdir().unwrap();
    let a = run_in(&tmp.path().join("a"), "goto-8-noise.toml", true).await;
    assert!(a.summary.success, "{:?}", a.summary);
    let b = run_in(&tmp.path().join("b"), "goto-8-noise.toml", true).await;
    let fa = read_topic(&a.out_dir.join("run.mcap"), "/frame").unwrap();
    let fb = read_topic(&b.out_dir.join("run.mcap"), "/frame").unwrap();
    assert!(fa == fb, "same seed, same noise");
    // Another seed draws other noise.
    let c = run(RunOptions {
        scenario: scenario("goto-8-noise.toml"),
        out: Some(tmp.path().join("c")),
        in_process: true,
        seed: Some(99),
        ..Default::default()
    })
    .await
    .unwrap();
    let fc = read_topic(&c.out_dir.join("run.mcap"), "/frame").unwrap();
    assert!(fa[5] != fc[5], "seed 99 gives other noise");
    let f: protocol::WorldFrame = protocol::decode(&fa[0]).unwrap();
    let sc = protocol::scenario::load(&scenario("goto-8-noise.toml")).unwrap();
    let dx = f.robots[0].pose.x - sc.robots[0].pose[0];
    assert!(dx != 0.0 && dx.abs() < 0.006, "noise of about 1 mm: {dx}");
}
