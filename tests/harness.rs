//! The transport-free harness against Zenoh: for the same scenario and seed, the frames
//! of a harness run, an in-process Zenoh run and a multi-process run are the same bytes
//! (DESIGN.md §3, §6). One goto, one chapter-4 swarm with the consensus mean, one
//! chapter-2 push.

mod common;

use common::{first_target, run_in, scenario, topic, Layout};
use std::path::Path;

/// Runs `path` in every layout and asserts one set of frames.
async fn same_frames_in_every_layout(path: &Path, dir: &Path) -> pushswarm::RunOutcome {
    let h = run_in(path, &dir.join("harness"), Layout::Harness).await;
    let z = run_in(path, &dir.join("zenoh"), Layout::InProcess).await;
    let m = run_in(path, &dir.join("multi"), Layout::MultiProcess).await;
    assert!(h.summary.success, "{:?}", h.summary);
    assert_eq!((h.summary.processes, m.summary.processes), (Some(1), Some(3 + h.summary.robots)));
    let fh = topic(&h, "/frame");
    assert_eq!(fh.len() as u64, h.summary.ticks + 1, "one frame per tick, 0..=ticks");
    for (o, layout) in [(&z, "in-process Zenoh"), (&m, "multi-process")] {
        let fo = topic(o, "/frame");
        let first = fh.iter().zip(&fo).position(|(x, y)| x != y);
        assert!(fh == fo, "harness and {layout} differ: lengths {} / {}, first at {first:?}", fh.len(), fo.len());
    }
    // The same run ends the same way, and every output is there.
    for o in [&z, &m] {
        assert_eq!(
            (&o.summary.reason, o.summary.ticks, &o.summary.targets),
            (&h.summary.reason, h.summary.ticks, &h.summary.targets)
        );
    }
    for f in ["summary.json", "run.mcap", "trajectories.svg"] {
        assert!(h.out_dir.join(f).exists(), "the harness wrote no {f}");
    }
    // The recording holds the same topics: what agents and coordinator published too.
    for t in ["/task", "/tick", "/robot/0/cmd", "/robot/0/status", "/summary", "/sim_stats", "/scene"] {
        assert!(!topic(&h, t).is_empty(), "the harness recorded nothing on {t}");
    }
    // The coordinator's acknowledgements too, but for the last, which a Zenoh run's
    // recorder may close before it hears.
    let (th, tz) = (topic(&h, "/tick"), topic(&z, "/tick"));
    assert!(th.starts_with(&tz) && tz.len() + 1 >= th.len(), "acknowledgements differ: {} / {}", th.len(), tz.len());
    h
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn goto_20_frames_are_the_same_bytes_without_a_transport() {
    let tmp = tempfile::tempdir().unwrap();
    let h = same_frames_in_every_layout(&scenario("goto-20.toml"), tmp.path()).await;
    assert_eq!(h.summary.robots, 20);
    assert_eq!(h.stats.unwrap().lockstep_timeouts, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_consensus_swarm_gives_the_same_frames_without_a_transport() {
    let tmp = tempfile::tempdir().unwrap();
    let p = first_target("thesis/ch4-octagon-8.toml", tmp.path(), "consensus");
    let h = same_frames_in_every_layout(&p, tmp.path()).await;
    assert!(h.summary.metrics.consensus_error_mean_m.unwrap() > 0.0, "the agents estimated the mean");
    assert!(!topic(&h, "/frame").is_empty());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_push_gives_the_same_frames_without_a_transport() {
    let tmp = tempfile::tempdir().unwrap();
    let h = same_frames_in_every_layout(&scenario("thesis/ch2-s1.toml"), tmp.path()).await;
    assert!(h.summary.metrics.report.as_ref().unwrap().pushes >= 1);
}
