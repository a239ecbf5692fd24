//! `pushswarm record`: a run that another process started (here a launcher in this test,
//! in a lab roles on several hosts) is recorded from outside: run.mcap, and at its end
//! summary.json and the plots, the same summary as the launcher's. Ctrl-C writes what
//! the recorder has, with a failed summary marked interrupted.

mod common;

use common::{options, scenario, topic, Layout};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

fn recorder(run: &str, endpoint: &str, out: &std::path::Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_pushswarm"))
        .args(["record", "--run", run, "--connect", endpoint, "--out"])
        .arg(out)
        .spawn()
        .unwrap()
}

fn frames(dir: &std::path::Path) -> Vec<Vec<u8>> {
    pushswarm::recorder::read_topic(&dir.join("run.mcap"), "/frame").unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_started_elsewhere_is_recorded_to_its_end() {
    let tmp = tempfile::tempdir().unwrap();
    let endpoint = pushswarm::launcher::free_loopback_endpoint().unwrap();
    let run = "recorded";
    let mut opts = options(&scenario("thesis/ch4-octagon-12.toml"), &tmp.path().join("launched"), Layout::InProcess);
    opts.listen = Some(endpoint.clone());
    opts.run = Some(run.into());
    let launched = tokio::spawn(pushswarm::run(opts));
    // The router is the launcher's: connect once it is up.
    let s = loop {
        match pushswarm::bus::client(&pushswarm::session::BusOptions::loopback(&endpoint)).await {
            Ok(s) => break s,
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    };
    let (full, cut) = (tmp.path().join("full"), tmp.path().join("cut"));
    let mut a = recorder(run, &endpoint, &full);
    let mut b = recorder(run, &endpoint, &cut);
    // Stop one recorder with Ctrl-C once the run is well under way.
    let sub = s.declare_subscriber(format!("pushswarm/{run}/frame")).await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let sample = tokio::time::timeout(Duration::from_secs(10), sub.recv_async()).await.unwrap().unwrap();
        let f: protocol::WorldFrame = protocol::decode(&sample.payload().to_bytes()).unwrap();
        if f.time_s >= 20.0 {
            break;
        }
        assert!(Instant::now() < deadline, "the run did not get to 20 s");
    }
    let ok = Command::new("kill").args(["-INT", &b.id().to_string()]).status().unwrap().success();
    assert!(ok);
    let o = launched.await.unwrap().unwrap();
    assert!(o.summary.success, "{:?}", o.summary);
    assert!(a.wait().unwrap().success(), "the recorder of the whole run exits 0 on a successful run");
    assert_eq!(b.wait().unwrap().code(), Some(130), "a recording stopped before the end exits 130 (interrupted)");

    // The whole run: the coordinator's summary, the simulator's report, the frames from
    // when the recorder joined to the end, the plots.
    let read = |d: &std::path::Path| -> protocol::RunSummary {
        serde_json::from_slice(&std::fs::read(d.join("summary.json")).unwrap()).unwrap()
    };
    let rec = read(&full);
    assert_eq!(
        (rec.success, &rec.reason, rec.ticks, &rec.targets),
        (true, &o.summary.reason, o.summary.ticks, &o.summary.targets)
    );
    assert_eq!(rec.metrics.simulator.as_ref().map(|s| s.ticks), o.stats.as_ref().map(|s| s.ticks));
    let (mine, theirs) = (frames(&full), topic(&o, "/frame"));
    assert!(
        !mine.is_empty() && theirs.ends_with(&mine),
        "{} frames recorded, a tail of the run's {}",
        mine.len(),
        theirs.len()
    );
    for f in ["trajectories.svg", "scenario.json"] {
        assert!(full.join(f).exists(), "no {f}");
    }
    // Stopped at about 20 s of a 176 s run: what it had, and why it ended.
    let cut_summary = read(&cut);
    assert!(!cut_summary.success && cut_summary.interrupted);
    assert!(cut_summary.reason.contains("interrupted by the user at t = "), "{}", cut_summary.reason);
    let kept = frames(&cut);
    assert!(!kept.is_empty() && kept.len() < theirs.len() / 2, "{} of {} frames", kept.len(), theirs.len());
    assert!(theirs.windows(kept.len()).any(|w| w == kept.as_slice()), "its frames are the run's");
}
