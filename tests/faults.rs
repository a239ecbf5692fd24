//! Faults (DESIGN.md §5, issue 13): a run survives stray messages, lost agents and lossy
//! links, and losing the coordinator or the simulator is a clean, bounded stop.
//!
//! - a seeded `[faults]` run (command and frame loss, a command delay, a crash with a
//!   restart and one without) gives the same frames in the harness, in one process and
//!   one process per robot;
//! - malformed and out-of-place messages from a foreign session change no frame and are
//!   counted, by reason, exactly;
//! - `kill -9` of agents in a multi-process swarm loses their robots, not the run; a
//!   killed agent started again by hand rejoins; killing the pusher of a push run, the
//!   coordinator or the simulator ends the run as failed with a reason.

mod common;

use common::{first_target, options, rewrite, run_in, scenario, topic, Layout};
use protocol::{AgentEventKind, AgentStatus, Reject, Rejections, RunSummary};
use pushswarm::session::BusOptions;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The chapter-4 octagon with 12 robots, cut to its first target, with `faults` appended.
fn octagon_12_with(dir: &Path, faults: &str) -> PathBuf {
    let p = first_target("thesis/ch4-octagon-12.toml", dir, "coordinator");
    let mut s = std::fs::read_to_string(&p).unwrap();
    s.push_str(faults);
    std::fs::write(&p, s).unwrap();
    p
}

const FAULTS: &str = r#"
[faults]
drop_commands = 0.1
drop_frames = 0.05
command_delay_ticks = 1

[[faults.crash]]
robot = 3
at_s = 5.0
restart_s = 10.0

[[faults.crash]]
robot = 7
at_s = 8.0
"#;

fn events(s: &RunSummary) -> Vec<(u32, AgentEventKind, f64)> {
    s.agent_events.iter().map(|e| (e.robot, e.event, e.time_s)).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fault_schedule_gives_the_same_frames_in_every_layout() {
    let tmp = tempfile::tempdir().unwrap();
    let p = octagon_12_with(tmp.path(), FAULTS);
    let h = run_in(&p, &tmp.path().join("h"), Layout::Harness).await;
    assert!(h.summary.success, "{:?}", h.summary);
    // Robot 3 is lost at its crash and back at its restart tick; robot 7 stays down.
    let (lost, back) = (AgentEventKind::Lost, AgentEventKind::Rejoined);
    assert_eq!(events(&h.summary), vec![(3, lost, 5.0), (7, lost, 8.0), (3, back, 10.0)]);
    let hs = h.stats.clone().unwrap();
    // 12 robots over about 590 ticks: 10 % of the commands and 5 % of the frames.
    let ticks = h.summary.ticks as f64;
    let commands = 12.0 * ticks;
    assert!((hs.dropped_commands as f64 / commands - 0.1).abs() < 0.02, "{} of {commands}", hs.dropped_commands);
    assert!((hs.dropped_frames as f64 / commands - 0.05).abs() < 0.015, "{} of {commands}", hs.dropped_frames);
    let fh = topic(&h, "/frame");
    // Robot 7 stands still from its crash on: its pose in every later frame is the same.
    let pose7 = |b: &Vec<u8>| {
        let f: protocol::WorldFrame = protocol::decode(b).unwrap();
        (f.time_s, f.robot(7).unwrap().pose)
    };
    let after: Vec<_> = fh.iter().map(pose7).filter(|(t, _)| *t >= 8.2).collect();
    assert!(after.windows(2).all(|w| (w[0].1.x - w[1].1.x).abs() < 1e-4), "robot 7 moved while its agent was down");
    for layout in [Layout::InProcess, Layout::MultiProcess] {
        let o = run_in(&p, &tmp.path().join(format!("{layout:?}")), layout).await;
        let fo = topic(&o, "/frame");
        let first = fh.iter().zip(&fo).position(|(a, b)| a != b);
        assert!(fh == fo, "harness and {layout:?} differ: {} / {} frames, first at {first:?}", fh.len(), fo.len());
        assert_eq!(events(&o.summary), events(&h.summary), "{layout:?}");
        let os = o.stats.unwrap();
        assert_eq!((os.dropped_commands, os.dropped_frames), (hs.dropped_commands, hs.dropped_frames), "{layout:?}");
    }
}

/// A free loopback endpoint and a session on it, once the run's router is up.
async fn observer(endpoint: &str) -> zenoh::Session {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        match pushswarm::bus::client(&BusOptions::loopback(endpoint)).await {
            Ok(s) => return s,
            Err(e) if Instant::now() > deadline => panic!("no router at {endpoint}: {e}"),
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
}

/// Waits until the run's frames pass `time_s`.
async fn wait_for_time(s: &zenoh::Session, run: &str, time_s: f64) {
    let sub = s.declare_subscriber(format!("pushswarm/{run}/frame")).await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    while Instant::now() < deadline {
        if let Ok(Ok(sample)) = tokio::time::timeout(Duration::from_secs(5), sub.recv_async()).await {
            let f: protocol::WorldFrame = protocol::decode(&sample.payload().to_bytes()).unwrap();
            if f.time_s >= time_s {
                return;
            }
        }
    }
    panic!("run {run} never reached t = {time_s} s");
}

/// The run key every launched run of these tests has: an agent started by hand, and the
/// strays' sender, hold it as an insider would.
fn run_key() -> protocol::auth::RunKey {
    protocol::auth::RunKey::from_hex(&"5a".repeat(32)).unwrap()
}

/// Starts scenario `path` in `layout` under run name `run`, its router on a free
/// loopback port; returns the launch, a session on the router and its endpoint.
async fn launch(
    dir: &Path,
    path: &Path,
    layout: Layout,
    run: &str,
) -> (tokio::task::JoinHandle<Result<pushswarm::RunOutcome, pushswarm::launcher::LaunchError>>, zenoh::Session, String)
{
    let endpoint = pushswarm::launcher::free_loopback_endpoint().unwrap();
    let mut opts = options(path, &dir.join(run), layout);
    opts.listen = Some(endpoint.clone());
    opts.run = Some(run.into());
    opts.run_key = Some(run_key());
    let launched = tokio::spawn(pushswarm::run(opts));
    let s = observer(&endpoint).await;
    (launched, s, endpoint)
}

/// Every malformed payload the test sends on each key.
fn malformed() -> Vec<Vec<u8>> {
    vec![
        Vec::new(),
        vec![0x00, 0xff, 0xfe, 0x80, 0x7f],
        br#"{"seq": 12, "time_s": 0.6, "robots": [{"id": 0, "pose""#.to_vec(),
        br#"{"seq": "twelve", "time_s": [], "task_version": null}"#.to_vec(),
        br#"{"seq": 1e999, "time_s": 1e999, "robot": 1e999}"#.to_vec(),
        vec![b'['; 1 << 20],
    ]
}

fn json(v: serde_json::Value) -> Vec<u8> {
    serde_json::to_vec(&v).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stray_messages_change_no_frame_and_are_counted_by_reason() {
    let tmp = tempfile::tempdir().unwrap();
    // 100 MB of strays through the router can hold a tick for seconds on a loaded
    // machine: the lockstep waits for it rather than stepping on (which would change the
    // frames for a reason that is not the strays').
    let p = rewrite(
        "thesis/ch4-octagon-12.toml",
        tmp.path(),
        &[("limit_s =", "limit_s = 1500.0\nlockstep_timeout_s = 60.0")],
    );
    let clean = run_in(&p, &tmp.path().join("clean"), Layout::Harness).await;

    let run = "strays";
    let (launched, s, _) = launch(tmp.path(), &p, Layout::InProcess, run).await;
    wait_for_time(&s, run, 5.0).await;
    let key = |leaf: &str| format!("pushswarm/{run}/{leaf}");
    let frame =
        |seq: u64| json(serde_json::json!({"seq": seq, "time_s": 0.0, "task_version": 1, "robots": [], "objects": []}));
    let task = |version: u64| {
        json(serde_json::json!({"seq": 1, "time_s": 0.05, "version": version, "kind": {"mode": "idle"}}))
    };
    let density = |seq: u64| {
        json(
            serde_json::json!({"seq": seq, "time_s": 0.0, "center": [0.0, 0.0], "sigma_x": 0.1, "sigma_y": 0.1, "theta": 0.0, "mean": [0.0, 0.0]}),
        )
    };
    let ack = |seq: u64, v: u64| json(serde_json::json!({"seq": seq, "time_s": 0.0, "task_version": v}));
    let cmd = |robot: u64, seq: u64| {
        json(serde_json::json!({"seq": seq, "time_s": 0.0, "robot": robot, "left_rad_s": 6.0, "right_rad_s": -6.0}))
    };
    let status = |robot: u64| {
        json(
            serde_json::json!({"seq": 30, "time_s": 1.5, "robot": robot, "behaviour": "idle", "state": "idle", "goal_distance_m": null, "rejected_messages": 0}),
        )
    };
    let mut summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(clean.out_dir.join("summary.json")).unwrap()).unwrap();
    summary["run"] = "another-run".into();
    let far = 1_000_000_000;
    let mut strays: Vec<(String, Vec<u8>)> = Vec::new();
    for leaf in ["frame", "task", "density", "tick", "summary", "robot/3/cmd", "robot/3/status"] {
        strays.extend(malformed().into_iter().map(|b| (key(leaf), b)));
    }
    strays.extend([
        (key("frame"), frame(0)),
        (key("frame"), frame(far)),
        (key("task"), task(0)),
        (key("task"), task(999)),
        (key("density"), density(0)),
        (key("density"), density(far)),
        (key("tick"), ack(0, 1)),
        (key("tick"), ack(far, 1)),
        (key("tick"), ack(5, 999)),
        (key("robot/3/cmd"), cmd(5, 30)),
        (key("robot/99/cmd"), cmd(99, 30)),
        (key("robot/3/cmd"), cmd(3, 0)),
        (key("robot/3/cmd"), cmd(3, far)),
        (key("robot/3/status"), status(5)),
        (key("robot/99/status"), status(99)),
        (key("summary"), json(summary)),
    ]);
    // Sent as the run's own traffic is (never dropped under load), so that every stray
    // reaches every subscriber and the counts are exact; tagged with the run's key, as
    // an insider's bad messages would be, so that they reach the decoders (a stranger's
    // untagged ones are refused before: tests/trust.rs). The 1 MB payload is over every
    // key's bound and is dropped undecoded.
    let key_of_run = run_key();
    for (k, b) in &strays {
        let tag = key_of_run.tag(k, b).to_vec();
        s.put(k, b.clone()).attachment(tag).congestion_control(zenoh::qos::CongestionControl::Block).await.unwrap();
    }
    let o = launched.await.unwrap().unwrap();
    assert!(o.summary.success, "{:?}", o.summary);
    assert_eq!(o.stats.as_ref().unwrap().lockstep_timeouts, 0);

    // Not a frame changed.
    let (fc, fd) = (topic(&clean, "/frame"), topic(&o, "/frame"));
    assert!(fc == fd, "strays changed the frames: {} / {}", fc.len(), fd.len());
    assert_eq!(o.stats.as_ref().unwrap().final_objects, clean.stats.as_ref().unwrap().final_objects);

    // Counted where they landed, by reason: 5 malformed payloads on each key (the sixth,
    // 1 MB, is over every key's bound: the router drops it, and no role sees it).
    let r = |pairs: &[(Reject, u64)]| -> Rejections { pairs.iter().copied().collect() };
    let sim = r(&[
        (Reject::Malformed, 15), // cmd, tick, summary
        (Reject::WrongKey, 1),
        (Reject::UnknownRobot, 1),
        (Reject::StaleSeq, 2), // a command and an acknowledgement of old ticks
        (Reject::FutureSeq, 2),
        (Reject::UnknownTaskVersion, 1),
        (Reject::OtherRun, 1),
    ]);
    assert_eq!(o.stats.as_ref().unwrap().rejected_by_reason, sim, "the simulator's count");
    // Lockstep agents take each tick's density from its frame: they do not listen on
    // `density`, so its strays reach no agent.
    let agents = r(&[
        (Reject::Malformed, 15), // frame, task, summary
        (Reject::StaleSeq, 1),   // a frame of an old tick
        (Reject::FutureSeq, 1),
        (Reject::UnknownTaskVersion, 2),
        (Reject::OtherRun, 1),
    ]);
    for id in 0..12u32 {
        let last = topic(&o, &format!("/robot/{id}/status")).pop().unwrap();
        let st: AgentStatus = protocol::decode(&last).unwrap();
        assert_eq!(st.rejected_by_reason, agents, "agent {id}'s count");
        assert_eq!(st.rejected_messages, 20);
    }
    let coordinator = r(&[
        (Reject::Malformed, 10), // frame, status
        (Reject::StaleSeq, 1),
        (Reject::FutureSeq, 1),
        (Reject::WrongKey, 1),
        (Reject::UnknownRobot, 1),
    ]);
    assert_eq!(o.summary.rejected_by_reason, coordinator, "the coordinator's count");
}

/// The processes of run `run` whose command line holds `args` in order.
fn pids(run: &str, args: &[&str]) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else { continue };
        let argv: Vec<String> = cmd.split(|b| *b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
        if argv.windows(args.len()).any(|w| w.iter().zip(args).all(|(a, b)| a == b)) && argv.iter().any(|a| a == run) {
            out.push(pid);
        }
    }
    out
}

fn kill9(run: &str, args: &[&str]) {
    let found = pids(run, args);
    assert_eq!(found.len(), 1, "one process {args:?} of run {run}: {found:?}");
    let ok = std::process::Command::new("kill").args(["-9", &found[0].to_string()]).status().unwrap().success();
    assert!(ok, "kill -9 {}", found[0]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_killed_agents_of_twelve_lose_their_robots_not_the_swarm() {
    let tmp = tempfile::tempdir().unwrap();
    let run = "kill-two";
    let (launched, s, _) = launch(tmp.path(), &scenario("thesis/ch4-octagon-12.toml"), Layout::MultiProcess, run).await;
    wait_for_time(&s, run, 10.0).await;
    kill9(run, &["agent", "--id", "3"]);
    kill9(run, &["agent", "--id", "8"]);
    let o = launched.await.unwrap().unwrap();
    assert!(o.summary.success, "{:?}", o.summary);
    assert_eq!(o.summary.metrics.targets_reached, Some(6), "every target");
    let lost: Vec<u32> = o.summary.agent_events.iter().map(|e| e.robot).collect();
    assert_eq!(lost.len(), 2, "{:?}", o.summary.agent_events);
    assert!(lost.contains(&3) && lost.contains(&8));
    assert!(o.summary.agent_events.iter().all(|e| e.event == AgentEventKind::Lost && e.time_s >= 10.0));
    // Not waited for: no tick of the run went ahead on the lockstep timeout.
    assert_eq!(o.stats.unwrap().lockstep_timeouts, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_agent_started_again_by_hand_rejoins() {
    let tmp = tempfile::tempdir().unwrap();
    let run = "kill-restart";
    let (launched, s, endpoint) =
        launch(tmp.path(), &scenario("thesis/ch4-octagon-12.toml"), Layout::MultiProcess, run).await;
    wait_for_time(&s, run, 10.0).await;
    kill9(run, &["agent", "--id", "5"]);
    // As a user would: the same command line on any host that reaches the router.
    let mut again = std::process::Command::new(env!("CARGO_BIN_EXE_pushswarm"))
        .args(["agent", "--id", "5", "--run", run, "--connect", &endpoint])
        .env(protocol::auth::ENV, run_key().to_hex())
        .spawn()
        .unwrap();
    let o = launched.await.unwrap().unwrap();
    assert!(again.wait().unwrap().success(), "the restarted agent ended on the summary");
    assert!(o.summary.success, "{:?}", o.summary);
    let ev = events(&o.summary);
    assert_eq!(
        ev.iter().map(|e| (e.0, e.1)).collect::<Vec<_>>(),
        vec![(5, AgentEventKind::Lost), (5, AgentEventKind::Rejoined)]
    );
    // It answers frames again within a second of simulated time of coming back.
    let rejoined = ev[1].2;
    let cmds: Vec<protocol::WheelCommand> =
        topic(&o, "/robot/5/cmd").iter().map(|b| protocol::decode(b).unwrap()).collect();
    let first_after = cmds.iter().map(|c| c.time_s).find(|t| *t >= ev[0].2 + 0.05).expect("commands after the restart");
    assert!(first_after <= rejoined + 1.0, "first command at {first_after} s, rejoined at {rejoined} s");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killing_the_pusher_the_coordinator_or_the_simulator_ends_the_run_as_failed() {
    let tmp = tempfile::tempdir().unwrap();
    for (run, rel, victim, why) in [
        ("kill-pusher", "thesis/ch2-s1.toml", vec!["agent", "--id", "0"], "the pushing robot, lost at t = "),
        ("kill-coordinator", "thesis/ch4-octagon-12.toml", vec!["coordinator"], "coordinator lost at t = "),
        ("kill-simulator", "thesis/ch4-octagon-12.toml", vec!["simulator"], "simulator lost at t = "),
    ] {
        let (launched, s, _) = launch(tmp.path(), &scenario(rel), Layout::MultiProcess, run).await;
        wait_for_time(&s, run, 5.0).await;
        let killed_at = Instant::now();
        kill9(run, &victim);
        let o = tokio::time::timeout(Duration::from_secs(30), launched)
            .await
            .unwrap_or_else(|_| panic!("{run}: no end within 30 s"))
            .unwrap()
            .unwrap();
        assert!(killed_at.elapsed() < Duration::from_secs(15), "{run}: {:?} to end", killed_at.elapsed());
        assert!(!o.summary.success, "{run}");
        assert!(o.summary.reason.contains(why), "{run}: {}", o.summary.reason);
        if run != "kill-pusher" {
            // A role the run needs is lost: exit 3.
            assert_eq!(o.exit_code(), 3, "{run}");
        }
        if run == "kill-simulator" {
            // The coordinator's summary of the moment: its targets and metrics.
            assert!(o.summary.aborted, "{run}");
            assert_eq!(o.summary.targets.len(), 6, "{run}: {:?}", o.summary.targets);
            assert!(o.summary.metrics.targets_reached.is_some(), "{run}");
        }
        if run == "kill-coordinator" {
            // The launcher's summary names the scenario's targets; none was reached by
            // t = 5 s, as the recorded tasks said.
            let names: Vec<_> = o.summary.targets.iter().map(|t| t.name.as_str()).collect();
            assert_eq!(names.len(), 6, "{run}: {names:?}");
            assert_eq!(names[0], "object 0 -> (2.000, 2.000)", "{run}");
            assert!(o.summary.targets.iter().all(|t| t.reached_at_s.is_none()), "{run}: {:?}", o.summary.targets);
        }
        let written: RunSummary =
            serde_json::from_slice(&std::fs::read(o.out_dir.join("summary.json")).unwrap()).unwrap();
        assert_eq!(written.reason, o.summary.reason, "{run}: summary.json written");
        assert!(o.out_dir.join("run.mcap").exists() && !topic(&o, "/frame").is_empty(), "{run}: run.mcap written");
        // No process of the run is left: each ends on its own.
        let deadline = Instant::now() + Duration::from_secs(10);
        while !pids(run, &["--run"]).is_empty() && Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        assert!(pids(run, &["--run"]).is_empty(), "{run}: processes left {:?}", pids(run, &["--run"]));
    }
}

/// An agent paused for longer than its link's lease (SIGSTOP, as a frozen host would be)
/// is lost, and when it runs again it comes back into service: the summary lists it
/// lost and rejoined, its robot is commanded again, and the run succeeds.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_agent_paused_past_its_lease_rejoins() {
    let tmp = tempfile::tempdir().unwrap();
    let run = "pause-agent";
    // A 1 s lease (every link of the run), so that a 4 s pause outlasts it.
    let lease = tmp.path().join("lease.json5");
    std::fs::write(&lease, "{ transport: { link: { tx: { lease: 1000, keep_alive: 4 } } } }").unwrap();
    let endpoint = pushswarm::launcher::free_loopback_endpoint().unwrap();
    let mut opts = options(&scenario("thesis/ch4-octagon-12.toml"), &tmp.path().join(run), Layout::MultiProcess);
    opts.listen = Some(endpoint.clone());
    opts.run = Some(run.into());
    opts.zenoh_config = Some(lease);
    let launched = tokio::spawn(pushswarm::run(opts));
    let s = observer(&endpoint).await;
    wait_for_time(&s, run, 10.0).await;
    let found = pids(run, &["agent", "--id", "5"]);
    assert_eq!(found.len(), 1, "{found:?}");
    let signal = |sig: &str| {
        let ok = std::process::Command::new("kill").args([sig, &found[0].to_string()]).status().unwrap().success();
        assert!(ok, "kill {sig}");
    };
    signal("-STOP");
    tokio::time::sleep(Duration::from_secs(4)).await;
    signal("-CONT");
    let o = tokio::time::timeout(Duration::from_secs(300), launched).await.expect("the run ends").unwrap().unwrap();
    assert!(o.summary.success, "{:?}", o.summary);
    let ev = events(&o.summary);
    assert_eq!(
        ev.iter().map(|e| (e.0, e.1)).collect::<Vec<_>>(),
        vec![(5, AgentEventKind::Lost), (5, AgentEventKind::Rejoined)],
        "{ev:?}"
    );
    let cmds: Vec<protocol::WheelCommand> =
        topic(&o, "/robot/5/cmd").iter().map(|b| protocol::decode(b).unwrap()).collect();
    assert!(cmds.iter().any(|c| c.time_s > ev[1].2), "robot 5 commanded after it rejoined at {} s", ev[1].2);
}
