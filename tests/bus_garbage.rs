//! Garbage on the bus is rejected and counted; the run carries on and succeeds.

use protocol::keys::Keys;
use pushswarm::bus;
use pushswarm::roles::{agent_node, coordinator_node, simulator_node, Clock};
use pushswarm::session::BusOptions;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_messages_do_not_stop_a_run() {
    let sc = protocol::scenario::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/goto-1.toml"))
        .unwrap();
    let ep = pushswarm::launcher::free_loopback_endpoint().unwrap();
    let opts = BusOptions::loopback(&ep);
    let _router = bus::router(&opts).await.unwrap();
    let keys = Keys::new("garbage").unwrap();

    let s = bus::client(&opts).await.unwrap();
    let sim = tokio::spawn(simulator_node::run(s, keys.clone(), sc.clone(), Clock::Lockstep));
    let s = bus::client(&opts).await.unwrap();
    let coord = tokio::spawn(coordinator_node::run(s, keys.clone(), sc.clone()));
    let s = bus::client(&opts).await.unwrap();
    let agent = tokio::spawn(agent_node::run(s, keys.clone(), 0, Clock::Lockstep));

    // A vandal publishes junk on the keys every role listens to.
    let vandal = bus::client(&opts).await.unwrap();
    let junk: [&[u8]; 4] = [
        b"\xff\xfe",
        b"{\"seq\": 1}",
        b"[1,2,3]",
        br#"{"seq":0,"time_s":0,"robot":0,"left_rad_s":"NaN","right_rad_s":1}"#,
    ];
    for _ in 0..5 {
        for j in junk {
            for k in [keys.frame(), keys.cmd(0), keys.task()] {
                vandal.put(k, j.to_vec()).await.unwrap();
            }
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let stats = tokio::time::timeout(Duration::from_secs(120), sim).await.unwrap().unwrap().unwrap();
    let summary = coord.await.unwrap().unwrap();
    agent.await.unwrap().unwrap();
    assert!(summary.success, "{summary:?}");
    assert!(stats.rejected_messages > 0, "the simulator counted the junk it got");
}
