//! run.mcap is a valid MCAP file with schemas, and a run killed mid-way leaves what was
//! flushed readable.

use pushswarm::recorder::Recorder;
use std::time::Duration;

fn scenario() -> protocol::Scenario {
    protocol::scenario::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/demo.toml")).unwrap()
}

fn frame(seq: u64) -> Vec<u8> {
    let f = protocol::WorldFrame {
        contacts: Vec::new(),
        density: None,
        seq,
        time_s: seq as f64 * 0.05,
        task_version: 1,
        robots: vec![protocol::RobotState::at(0, protocol::Pose2::new(0.1, 0.2, 0.3))],
        objects: vec![],
    };
    protocol::encode(&f)
}

/// Messages of a possibly truncated MCAP file, up to the first unreadable record.
fn readable(bytes: &[u8]) -> Vec<(String, Option<String>)> {
    let mut out = Vec::new();
    let Ok(stream) = mcap::MessageStream::new(bytes) else { return out };
    for m in stream {
        match m {
            Ok(m) => out.push((m.channel.topic.clone(), m.channel.schema.as_ref().map(|s| s.name.clone()))),
            Err(_) => break,
        }
    }
    out
}

#[test]
fn a_finished_file_has_every_message_with_its_schema() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("run.mcap");
    let mut r = Recorder::create(&p, "pushswarm/t", &scenario(), pushswarm::recorder::CLOCK_LOCKSTEP).unwrap();
    for k in 0..5 {
        r.record("pushswarm/t/frame", &frame(k)).unwrap();
    }
    r.record("pushswarm/t/robot/0/cmd", br#"{"seq":0,"time_s":0,"robot":0,"left_rad_s":1,"right_rad_s":1}"#).unwrap();
    r.finish().unwrap();
    let msgs = readable(&std::fs::read(&p).unwrap());
    let frames: Vec<_> = msgs.iter().filter(|m| m.0 == "pushswarm/t/frame").collect();
    assert_eq!(frames.len(), 5);
    assert_eq!(frames[0].1.as_deref(), Some("pushswarm.WorldFrame"));
    assert!(msgs.iter().any(|m| m.0 == "pushswarm/t/robot/0/cmd" && m.1.as_deref() == Some("pushswarm.WheelCommand")));
    assert!(msgs.iter().any(|m| m.0 == "/scene" && m.1.as_deref() == Some("foxglove.SceneUpdate")));
    // The summary section is there too: the file is indexed.
    let bytes = std::fs::read(&p).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("summary section");
    assert!(summary.stats.unwrap().message_count >= 6);
}

#[test]
fn a_killed_run_leaves_the_flushed_messages_readable() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("run.mcap");
    let mut r = Recorder::create(&p, "pushswarm/t", &scenario(), pushswarm::recorder::CLOCK_LOCKSTEP).unwrap();
    r.record("pushswarm/t/frame", &frame(0)).unwrap();
    // The recorder flushes once a second on its own.
    std::thread::sleep(Duration::from_millis(1100));
    r.record("pushswarm/t/frame", &frame(1)).unwrap();
    // Killed: no finish, no drop.
    std::mem::forget(r);
    let msgs = readable(&std::fs::read(&p).unwrap());
    let frames = msgs.iter().filter(|m| m.0 == "pushswarm/t/frame").count();
    assert!(frames >= 1, "flushed frames are readable: {msgs:?}");
}

#[test]
fn replay_of_a_real_time_recording_exits_2_and_says_it_needs_a_lockstep_one() {
    let tmp = tempfile::tempdir().unwrap();
    let replay = |clock: &str| {
        let p = tmp.path().join(format!("{clock}.mcap"));
        let mut r = Recorder::create(&p, "pushswarm/t", &scenario(), clock).unwrap();
        for k in 0..3 {
            r.record("pushswarm/t/frame", &frame(k)).unwrap();
        }
        r.finish().unwrap();
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_pushswarm")).arg("replay").arg(&p).output().unwrap();
        (o.status.code(), format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
    };
    let (code, text) = replay(pushswarm::recorder::CLOCK_REALTIME);
    assert_eq!(code, Some(2), "{text}");
    assert!(text.contains("replay needs a lockstep recording"), "{text}");
    // The same messages recorded in lockstep are replayed (and differ: the demo's agents
    // answered nothing here), not refused.
    let (code, text) = replay(pushswarm::recorder::CLOCK_LOCKSTEP);
    assert_ne!(code, Some(2), "{text}");
    assert!(!text.contains("lockstep recording"), "{text}");
}

/// What a summary keeps when the coordinator is lost: the targets its recorded swarm
/// tasks moved past, at the times the coordinator's own summary gives them.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_recorded_tasks_give_the_times_targets_were_reached() {
    let tmp = tempfile::tempdir().unwrap();
    let src = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/thesis/ch4-octagon-12.toml"),
    )
    .unwrap();
    let cut: Vec<String> = src
        .lines()
        .map(|l| {
            if l.starts_with("targets =") {
                "targets = [[2.0, 2.0], [0.0, 0.0], [-1.0, 1.0]]".into()
            } else {
                l.into()
            }
        })
        .collect();
    let p = tmp.path().join("octagon.toml");
    std::fs::write(&p, cut.join("\n")).unwrap();
    let o = pushswarm::run(pushswarm::RunOptions {
        scenario: p.clone(),
        out: Some(tmp.path().join("run")),
        in_process: true,
        transport: pushswarm::Transport::None,
        ..Default::default()
    })
    .await
    .unwrap();
    let reached: Vec<Option<f64>> = o.summary.targets.iter().map(|t| t.reached_at_s).collect();
    assert!(reached.iter().all(Option::is_some), "{:?}", o.summary);
    // The run's messages again, through a recorder of their own.
    let sc = protocol::scenario::load(&p).unwrap();
    let mut r =
        Recorder::create(&tmp.path().join("again.mcap"), &format!("pushswarm/{}", o.summary.run), &sc, "lockstep")
            .unwrap();
    let bytes = std::fs::read(o.out_dir.join("run.mcap")).unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        r.record(&m.channel.topic, &m.data).unwrap();
    }
    // Every target but the last: the run ends on the last one (with the summary, and
    // no task after it).
    let n = reached.len();
    assert_eq!(r.reached[..n - 1], reached[..n - 1]);
    assert_eq!(r.reached[n - 1], None);
}
