//! Thesis chapter 4 end to end: eight agents, each doing its own Voronoi coverage of the
//! coordinator's density, push an octagon too heavy for any one of them to the first
//! target of Table 4.1; the same with the swarm mean estimated by consensus; and twenty
//! agents with the thesis's round density (σ_y = σ_x), which needs the per-robot field.

mod common;

use common::{run_in, topic, Layout};

/// A chapter-4 scenario cut to its first target, run through the harness.
async fn first_target(scenario: &str, mean: &str) -> (tempfile::TempDir, pushswarm::RunOutcome) {
    let tmp = tempfile::tempdir().unwrap();
    let p = common::first_target(&format!("thesis/{scenario}"), tmp.path(), mean);
    let o = run_in(&p, &tmp.path().join("out"), Layout::Harness).await;
    (tmp, o)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn eight_robots_push_an_octagon_to_the_first_target() {
    let (_tmp, o) = first_target("ch4-octagon-8.toml", "coordinator").await;
    assert!(o.summary.success, "{:?}", o.summary);
    let t = o.summary.targets[0].reached_at_s.unwrap();
    // 2.83 m in under 300 s, by robots that cannot move it alone (plant test).
    assert!(t < 300.0, "{t}");
    let frames = topic(&o, "/density");
    assert!(frames.len() as u64 >= o.summary.ticks, "a density every tick");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_a_consensus_mean_too() {
    let (_tmp, o) = first_target("ch4-octagon-8.toml", "consensus").await;
    assert!(o.summary.success, "{:?}", o.summary);
    let e = o.summary.metrics.consensus_error_mean_m.unwrap();
    assert!(e < 0.1, "agents' mean estimates within 10 cm of the true mean on average: {e}");
    // Past the start-up transient (each estimate starts from its own robot's position)
    // even the worst agent's estimate stays close on 99 % of ticks.
    let p99 = o.summary.metrics.consensus_error_p99_m.unwrap();
    assert!(p99 < 0.2, "the worst agent within 20 cm on 99 % of ticks: {p99}");
    let d = topic(&o, "/density");
    assert!(d.is_empty(), "no coordinator density in consensus mode");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_robots_go_round_the_object_and_push_it() {
    let (_tmp, o) = first_target("ch4-octagon-20.toml", "coordinator").await;
    assert!(o.summary.success, "{:?}", o.summary);
    let statuses = topic(&o, "/status");
    let round = statuses
        .iter()
        .filter(|s| protocol::decode::<protocol::AgentStatus>(s).unwrap().state == protocol::AgentState::GoingRound)
        .count();
    assert!(round > 0, "robots started in front of the object go round it");
}
