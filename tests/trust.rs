//! Trust on a shared network (DESIGN.md §5): a stranger's session tries each attack on a
//! running swarm, and the run succeeds with frames byte-identical to the unattacked
//! run's (the transport-free harness, same scenario and seed).
//!
//! - Against a `--pki` run, the stranger holds another role's valid certificate
//!   (`agent-4`, whose robot is in the run, or `viewer`): the router's access control
//!   and payload bounds refuse every attack, so nothing forged is even recorded.
//! - Against a default run (no PKI, loopback), the stranger holds nothing: the roles
//!   refuse what lacks the run's tag, the router's liveliness state refutes forged
//!   token deletes, the router's bounds drop large messages, and the verdict names the
//!   forgeries.
//!
//! Each attack repeats from the moment the router is up to the run's end.

mod common;

use common::{options, rewrite, run_in, topic, Layout};
use protocol::{RunSummary, WheelCommand, WorldFrame};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const EXE: &str = env!("CARGO_BIN_EXE_pushswarm");

/// The lab's PKI for 12 robots, made once for this test binary.
fn pki() -> &'static Path {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("trust-pki");
        let st = std::process::Command::new(EXE)
            .args(["certs", "--robots", "12", "--force", "--out"])
            .arg(&dir)
            .status()
            .unwrap();
        assert!(st.success(), "pushswarm certs");
        dir
    })
}

/// The chapter-4 octagon with 12 robots, cut to its first target; a tick may wait 30 s
/// for its commands (the attacks load the machine; a timeout would change the frames
/// for a reason that is not an attack's).
fn swarm(dir: &Path) -> PathBuf {
    rewrite(
        "thesis/ch4-octagon-12.toml",
        dir,
        &[("targets =", "targets = [[2.0, 2.0]]"), ("limit_s =", "limit_s = 300.0\nlockstep_timeout_s = 30.0")],
    )
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Attack {
    /// A well-formed successful summary of this run.
    Summary,
    /// The simulator's and the coordinator's tokens declared and undeclared; tokens of
    /// another simulator and of a robot the run does not have, held.
    Tokens,
    /// Frames a billion ticks ahead.
    FarFrames,
    /// Full-speed commands for robot 3 at the tick each frame opens.
    OtherCommands,
    /// 200 KB payloads, about 4 MB/s, on every key the stranger can name.
    Flood,
}

/// A stranger's Zenoh session, as any eclipse-zenoh client opens one: from `config` (a
/// role's client config of the PKI) or from nothing.
async fn stranger(endpoint: &str, config: Option<&Path>) -> zenoh::Session {
    let mut c = match config {
        Some(p) => zenoh::Config::from_file(p).unwrap(),
        None => zenoh::Config::default(),
    };
    c.insert_json5("mode", "\"client\"").unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]")).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        match zenoh::open(c.clone()).await {
            Ok(s) => return s,
            Err(e) if Instant::now() > deadline => panic!("no router at {endpoint}: {e}"),
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
}

/// Runs `attack` from `s` on run `run` until this process is killed.
async fn attack(s: zenoh::Session, run: String, attack: Attack, summary: RunSummary) {
    let key = |leaf: &str| format!("pushswarm/{run}/{leaf}");
    // Read only by some attacks: a subscriber that never reads is one more attack.
    let frames = s.declare_subscriber(key("frame")).await.unwrap();
    let block = zenoh::qos::CongestionControl::Block;
    let mut n = 0u64;
    loop {
        n += 1;
        match attack {
            Attack::Summary => {
                let forged = RunSummary { run: run.clone(), success: true, reason: "forged".into(), ..summary.clone() };
                let _ = s.put(key("summary"), protocol::encode(&forged)).congestion_control(block).await;
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            Attack::Tokens => {
                let mut held = Vec::new();
                for k in ["alive/simulator/0", "alive/coordinator/0", "alive/simulator/7", "alive/agent/12"] {
                    if let Ok(t) = s.liveliness().declare_token(key(k)).await {
                        held.push(t);
                    }
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
                drop(held);
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            Attack::FarFrames | Attack::OtherCommands => {
                let Ok(Ok(sample)) = tokio::time::timeout(Duration::from_millis(200), frames.recv_async()).await else {
                    continue;
                };
                let Ok(f) = protocol::decode::<WorldFrame>(&sample.payload().to_bytes()) else { continue };
                if attack == Attack::FarFrames {
                    for k in 1..=3 {
                        let far = WorldFrame { seq: f.seq + 1_000_000_000 + k, time_s: f.time_s + 5e7, ..f.clone() };
                        let _ = s.put(key("frame"), protocol::encode(&far)).congestion_control(block).await;
                    }
                } else {
                    let cmd = WheelCommand {
                        seq: f.seq,
                        time_s: f.time_s,
                        robot: 3,
                        left_rad_s: 6.0,
                        right_rad_s: -6.0,
                        torque_nm: None,
                        beacon: None,
                        phase: None,
                        failure: None,
                    };
                    let _ = s.put(key("robot/3/cmd"), protocol::encode(&cmd)).congestion_control(block).await;
                }
            }
            Attack::Flood => {
                let leaves = ["frame", "summary", "task", "tick", "robot/3/cmd", "robot/4/cmd", "robot/4/status"];
                let leaf = leaves[n as usize % leaves.len()];
                let mut big = vec![b' '; 200 * 1024];
                big[0] = b'{';
                *big.last_mut().unwrap() = b'}';
                let _ = s.put(key(leaf), big).congestion_control(block).await;
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
    }
}

/// Runs the swarm with `attack` from a stranger holding `identity` (a PKI role, or none
/// on a default run); returns the attacked run and the unattacked one.
async fn attacked(
    attack_kind: Attack,
    identity: Option<&str>,
) -> (pushswarm::RunOutcome, pushswarm::RunOutcome, tempfile::TempDir) {
    let tmp = tempfile::tempdir().unwrap();
    let p = swarm(tmp.path());
    let clean = run_in(&p, &tmp.path().join("clean"), Layout::Harness).await;
    assert!(clean.summary.success, "{:?}", clean.summary);
    let run = format!("attack-{attack_kind:?}-{}", identity.unwrap_or("none")).to_lowercase();
    let mut opts = options(&p, &tmp.path().join("attacked"), Layout::InProcess);
    let plain = pushswarm::launcher::free_loopback_endpoint().unwrap();
    let endpoint = match identity {
        Some(_) => {
            opts.pki = Some(pki().to_path_buf());
            plain.replace("tcp/", "tls/")
        }
        None => plain,
    };
    opts.listen = Some(endpoint.clone());
    opts.run = Some(run.clone());
    let run = run.clone();
    let launched = tokio::spawn(pushswarm::run(opts));
    let config = identity.map(|r| pushswarm::pki::config_path(pki(), r).display().to_string());
    // The stranger is a process of its own (this test binary again, in
    // `stranger_process`): its Zenoh runtime shares no thread with the run's.
    let summary_file = tmp.path().join("forged-from.json");
    std::fs::write(&summary_file, serde_json::to_vec(&clean.summary).unwrap()).unwrap();
    let spec = serde_json::json!({
        "endpoint": endpoint, "config": config, "run": run,
        "attack": format!("{attack_kind:?}"), "summary": summary_file,
    });
    let mut attacker = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "stranger_process", "--nocapture", "--test-threads", "1"])
        .env(STRANGER, spec.to_string())
        .spawn()
        .unwrap();
    let o = tokio::time::timeout(Duration::from_secs(300), launched)
        .await
        .expect("the attacked run ends")
        .unwrap()
        .unwrap_or_else(|e| panic!("{attack_kind:?}: {e}"));
    let _ = attacker.kill();
    let _ = attacker.wait();
    (o, clean, tmp)
}

/// The environment variable that makes this binary's `stranger_process` the attacker.
const STRANGER: &str = "PUSHSWARM_TEST_STRANGER";

/// The attacker's process: does nothing unless [`STRANGER`] holds an attack.
#[test]
fn stranger_process() {
    let Ok(spec) = std::env::var(STRANGER) else { return };
    let v: serde_json::Value = serde_json::from_str(&spec).unwrap();
    let kind = match v["attack"].as_str().unwrap() {
        "Summary" => Attack::Summary,
        "Tokens" => Attack::Tokens,
        "FarFrames" => Attack::FarFrames,
        "OtherCommands" => Attack::OtherCommands,
        _ => Attack::Flood,
    };
    let summary: RunSummary = serde_json::from_slice(&std::fs::read(v["summary"].as_str().unwrap()).unwrap()).unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    rt.block_on(async move {
        let config = v["config"].as_str().map(PathBuf::from);
        let s = stranger(v["endpoint"].as_str().unwrap(), config.as_deref()).await;
        // Until the test kills this process.
        attack(s, v["run"].as_str().unwrap().to_string(), kind, summary).await
    });
}

/// The attacked run succeeded on its own and its frames are the unattacked run's.
fn unchanged(o: &pushswarm::RunOutcome, clean: &pushswarm::RunOutcome, what: &str) {
    assert!(o.summary.success, "{what}: {:?}", o.summary);
    assert!(!o.aborted, "{what}");
    let (fa, fc) = (topic(o, "/frame"), topic(clean, "/frame"));
    let first = fa.iter().zip(&fc).position(|(a, b)| a != b);
    assert!(fa == fc, "{what}: {} / {} frames, first difference at {first:?}", fa.len(), fc.len());
    let bound = protocol::keys::frame_bound(13);
    assert!(fc.iter().all(|f| f.len() * 2 < bound), "{what}: a frame near its bound ({bound} bytes)");
    assert_eq!(o.stats.as_ref().unwrap().final_objects, clean.stats.as_ref().unwrap().final_objects, "{what}");
}

/// Under a PKI nothing forged gets past the router: the run's recording holds the one
/// real summary and no message of the stranger's.
fn refused_at_the_router(o: &pushswarm::RunOutcome, what: &str) {
    assert_eq!(topic(o, "/summary").len(), 1, "{what}: one summary recorded");
    assert!(!o.summary.reason.contains("forged"), "{what}: {}", o.summary.reason);
    for leaf in ["/robot/3/cmd", "/robot/4/cmd", "/robot/4/status", "/task", "/tick"] {
        let big = topic(o, leaf).iter().filter(|b| b.len() > 100 * 1024).count();
        assert_eq!(big, 0, "{what}: a 200 KB message on {leaf} was recorded");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pki_a_forged_summary_from_a_viewer_or_another_agent_is_refused() {
    for who in ["viewer", "agent-4"] {
        let (o, clean, _tmp) = attacked(Attack::Summary, Some(who)).await;
        unchanged(&o, &clean, who);
        refused_at_the_router(&o, who);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pki_forged_liveliness_tokens_are_refused() {
    let (o, clean, _tmp) = attacked(Attack::Tokens, Some("agent-4")).await;
    unchanged(&o, &clean, "tokens");
    refused_at_the_router(&o, "tokens");
    assert!(o.summary.agent_events.is_empty(), "{:?}", o.summary.agent_events);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pki_frames_far_ahead_are_refused() {
    let (o, clean, _tmp) = attacked(Attack::FarFrames, Some("agent-4")).await;
    unchanged(&o, &clean, "far frames");
    refused_at_the_router(&o, "far frames");
    assert_eq!(o.stats.as_ref().unwrap().lockstep_timeouts, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pki_commands_on_another_robots_key_are_refused() {
    let (o, clean, _tmp) = attacked(Attack::OtherCommands, Some("agent-4")).await;
    unchanged(&o, &clean, "robot 3's commands");
    refused_at_the_router(&o, "robot 3's commands");
    assert_eq!(topic(&o, "/robot/3/cmd"), topic(&clean, "/robot/3/cmd"), "only agent 3's commands recorded");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pki_a_flood_of_200_kb_messages_is_dropped() {
    let (o, clean, _tmp) = attacked(Attack::Flood, Some("agent-4")).await;
    unchanged(&o, &clean, "flood");
    refused_at_the_router(&o, "flood");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_pki_a_flood_from_an_uncertified_stranger_is_dropped() {
    let (o, clean, _tmp) = attacked(Attack::Flood, None).await;
    unchanged(&o, &clean, "flood");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_pki_forgeries_are_refused_and_named_in_the_verdict() {
    for (a, named) in [
        (Attack::Summary, "summary"),
        (Attack::Tokens, "alive/simulator/7"),
        (Attack::FarFrames, "frame"),
        (Attack::OtherCommands, "robot/3/cmd"),
    ] {
        let (o, clean, _tmp) = attacked(a, None).await;
        let what = format!("{a:?}");
        unchanged(&o, &clean, &what);
        assert!(
            o.summary.reason.contains("forged") && o.summary.reason.contains(named),
            "{what}: {}",
            o.summary.reason
        );
        let written: RunSummary =
            serde_json::from_slice(&std::fs::read(o.out_dir.join("summary.json")).unwrap()).unwrap();
        assert_eq!(written.reason, o.summary.reason, "{what}: summary.json says it too");
    }
}
