//! A campaign gives the same results.csv through the harness and over Zenoh: every
//! column is a function of scenario and seed (wall-clock figures go to timing.csv).

mod common;

use pushswarm::Transport;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn results_csv_is_the_same_over_any_transport() {
    let tmp = tempfile::tempdir().unwrap();
    let swarm = common::first_target("thesis/ch4-octagon-8.toml", tmp.path(), "consensus");
    let campaign = tmp.path().join("mixed.toml");
    let list = [
        swarm.display().to_string(),
        common::scenario("goto-8.toml").display().to_string(),
        common::scenario("thesis/ch2-s1.toml").display().to_string(),
    ];
    std::fs::write(
        &campaign,
        format!("name = \"mixed\"\nseeds = [1, 2]\nscenarios = {}\n", serde_json::to_string(&list).unwrap()),
    )
    .unwrap();
    let mut csv = Vec::new();
    for (t, dir) in [(Transport::None, "harness"), (Transport::Zenoh, "zenoh")] {
        let out = tmp.path().join(dir);
        let rows = pushswarm::campaign::run(&campaign, &out, 2, t).await.unwrap();
        assert_eq!(rows.len(), 6);
        for r in &rows {
            let o = r.outcome.as_ref().unwrap_or_else(|e| panic!("{} seed {}: {e}", r.scenario, r.seed));
            assert!(o.summary.success, "{:?}", o.summary);
        }
        assert!(out.join("timing.csv").exists());
        csv.push(std::fs::read_to_string(out.join("results.csv")).unwrap());
    }
    assert_eq!(csv[0].lines().count(), 7, "a header and six runs:\n{}", csv[0]);
    assert!(csv[0] == csv[1], "results.csv differs:\n{}\n---\n{}", csv[0], csv[1]);
    assert!(!csv[0].contains("wall_time_s"), "no wall-clock column in results.csv");
}
