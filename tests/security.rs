//! Access (DESIGN.md §5): the lab's PKI as `pushswarm certs` makes it (a CA, one
//! certificate per role, the router's access control by certificate name):
//!
//! - an authorised run (router, coordinator, simulator and agents each with its own lab
//!   certificate, over TLS with access control) goes end to end;
//! - a session without a certificate, or with one of another CA, cannot connect;
//! - a lab session that is not agent 3 cannot make robot 3 move: its commands never
//!   reach the simulator, while agent 3's do;
//! - a password-protected router admits the right password only.

mod common;

use common::scenario;
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose,
};
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

const EXE: &str = env!("CARGO_BIN_EXE_pushswarm");

/// The lab's PKI as a user makes it (`pushswarm certs --robots 8`), in `tmp/pki`, and a
/// certificate of another CA ("stranger") with a client config like the roles'.
fn lab(tmp: &Path) -> PathBuf {
    let dir = tmp.join("pki");
    let st = Command::new(EXE).args(["certs", "--robots", "8", "--out"]).arg(&dir).status().unwrap();
    assert!(st.success());
    let mut p = CertificateParams::new(Vec::<String>::new()).unwrap();
    p.distinguished_name.push(DnType::CommonName, "another CA");
    p.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::DigitalSignature];
    let key = KeyPair::generate().unwrap();
    p.self_signed(&key).unwrap();
    let other = Issuer::new(p, key);
    let mut l = CertificateParams::new(Vec::<String>::new()).unwrap();
    l.distinguished_name.push(DnType::CommonName, "agent-3");
    l.extended_key_usages = vec![ExtendedKeyUsagePurpose::ClientAuth];
    let k = KeyPair::generate().unwrap();
    std::fs::write(dir.join("certs/stranger.pem"), l.signed_by(&k, &other).unwrap().pem()).unwrap();
    std::fs::write(dir.join("certs/stranger.key"), k.serialize_pem()).unwrap();
    let agent = std::fs::read_to_string(dir.join("agent-3.json5")).unwrap();
    std::fs::write(dir.join("stranger.json5"), agent.replace("agent-3.", "stranger.")).unwrap();
    dir
}

fn tls_endpoint() -> String {
    let plain = pushswarm::launcher::free_loopback_endpoint().unwrap();
    plain.replace("tcp/", "tls/")
}

/// A role process; killed when the guard drops.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn router(endpoint: &str, config: &Path) -> Proc {
    let p =
        Proc(Command::new(EXE).args(["router", "--listen", endpoint, "--zenoh-config"]).arg(config).spawn().unwrap());
    std::thread::sleep(Duration::from_millis(500));
    p
}

fn pki_router(endpoint: &str, pki: &Path) -> Proc {
    let p = Proc(Command::new(EXE).args(["router", "--listen", endpoint, "--pki"]).arg(pki).spawn().unwrap());
    std::thread::sleep(Duration::from_millis(500));
    p
}

async fn session(endpoint: &str, config: Option<&Path>) -> Result<zenoh::Session, pushswarm::bus::Error> {
    let opts = pushswarm::session::BusOptions {
        endpoints: vec![endpoint.to_string()],
        config_file: config.map(Path::to_path_buf),
        ..Default::default()
    };
    pushswarm::bus::client(&opts).await
}

/// Opens a session, retrying while the router comes up.
async fn session_retrying(endpoint: &str, config: &Path) -> zenoh::Session {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        match session(endpoint, Some(config)).await {
            Ok(s) => return s,
            Err(e) if Instant::now() > deadline => panic!("no session at {endpoint}: {e}"),
            Err(_) => tokio::time::sleep(Duration::from_millis(200)).await,
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_authorised_lab_run_goes_end_to_end_over_tls() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = lab(tmp.path());
    let ep = tls_endpoint();
    let _router = pki_router(&ep, &dir);
    let watch = session_retrying(&ep, &dir.join("recorder.json5")).await;
    let summaries = watch.declare_subscriber("pushswarm/lab-1/summary").await.unwrap();

    let sc = scenario("goto-8.toml");
    // Each role's stderr to a file, shown if the run does not end.
    let role = |args: &[&str], cfg: &str| {
        let log = std::fs::File::create(dir.join(format!("{cfg}.log"))).unwrap();
        let mut c = Command::new(EXE);
        c.args(args).args(["--run", "lab-1", "--connect", &ep, "--pki"]).arg(&dir);
        Proc(c.stderr(log).spawn().unwrap())
    };
    let logs = || {
        let mut all = String::new();
        for e in std::fs::read_dir(&dir).unwrap().flatten().filter(|e| e.path().extension().is_some_and(|x| x == "log"))
        {
            all += &format!("--- {}\n{}\n", e.path().display(), std::fs::read_to_string(e.path()).unwrap_or_default());
        }
        all
    };
    let file = sc.display().to_string();
    let mut procs = vec![
        role(&["coordinator", "--scenario", &file], "coordinator"),
        role(&["simulator", "--scenario", &file], "simulator"),
    ];
    for i in 0..8 {
        procs.push(role(&["agent", "--id", &i.to_string()], &format!("agent-{i}")));
    }
    let sample = match tokio::time::timeout(Duration::from_secs(120), summaries.recv_async()).await {
        Ok(s) => s.unwrap(),
        Err(_) => panic!("no summary within 2 min; the roles said:\n{}", logs()),
    };
    let s: protocol::RunSummary = protocol::decode(&sample.payload().to_bytes()).unwrap();
    assert!(s.success, "{s:?}");
    assert_eq!(s.robots, 8);
    // Every role ends on its own, successfully.
    for p in &mut procs {
        let deadline = Instant::now() + Duration::from_secs(20);
        let status = loop {
            if let Some(st) = p.0.try_wait().unwrap() {
                break st;
            }
            assert!(Instant::now() < deadline, "a role did not end");
            std::thread::sleep(Duration::from_millis(100));
        };
        assert!(status.success(), "{status}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_without_a_lab_certificate_cannot_connect() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = lab(tmp.path());
    let ep = tls_endpoint();
    let _router = pki_router(&ep, &dir);
    // The lab's certificate connects (the router is up) ...
    let ok = session_retrying(&ep, &dir.join("agent-3.json5")).await;
    drop(ok);
    // ... none, or one of another CA, does not.
    let t0 = Instant::now();
    assert!(session(&ep, None).await.is_err(), "no TLS at all");
    let ca_only = tmp.path().join("ca-only.json5");
    std::fs::write(
        &ca_only,
        format!(
            "{{ transport: {{ link: {{ tls: {{ root_ca_certificate: \"{}\" }} }} }} }}",
            dir.join("ca.pem").display()
        ),
    )
    .unwrap();
    assert!(session(&ep, Some(&ca_only)).await.is_err(), "TLS without a client certificate");
    assert!(session(&ep, Some(&dir.join("stranger.json5"))).await.is_err(), "a certificate of another CA");
    assert!(t0.elapsed() < Duration::from_secs(10), "refused at once, not after retries");
}

/// Whether `listener` hears anything on `key` within `wait`.
async fn hears(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    wait: Duration,
) -> Vec<Vec<u8>> {
    let mut got = Vec::new();
    let deadline = tokio::time::Instant::now() + wait;
    while let Ok(Ok(s)) = tokio::time::timeout_at(deadline, sub.recv_async()).await {
        got.push(s.payload().to_bytes().into_owned());
    }
    got
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_agent_3_moves_robot_3() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = lab(tmp.path());
    let ep = tls_endpoint();
    let _router = pki_router(&ep, &dir);
    // The simulator's session listens for robot 3's commands, as the simulator does.
    let sim = session_retrying(&ep, &dir.join("simulator.json5")).await;
    let cmds = sim.declare_subscriber("pushswarm/lab-1/robot/*/cmd").await.unwrap();
    let frames = sim.declare_subscriber("pushswarm/lab-1/task").await.unwrap();
    let agent3 = session_retrying(&ep, &dir.join("agent-3.json5")).await;
    let agent4 = session_retrying(&ep, &dir.join("agent-4.json5")).await;
    let coordinator = session_retrying(&ep, &dir.join("coordinator.json5")).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let cmd = |robot: u32, left: f64| {
        protocol::encode(&protocol::WheelCommand {
            seq: 7,
            time_s: 0.35,
            robot,
            left_rad_s: left,
            right_rad_s: left,
            torque_nm: None,
            beacon: None,
            phase: None,
            failure: None,
        })
    };
    // Another lab agent, on robot 3's key and on its own; and on the task.
    agent4.put("pushswarm/lab-1/robot/3/cmd", cmd(3, 6.0)).await.unwrap();
    agent4.put("pushswarm/lab-1/task", b"{}".to_vec()).await.unwrap();
    agent4.put("pushswarm/lab-1/robot/4/cmd", cmd(4, 4.0)).await.unwrap();
    // Agent 3 on its own key, and on robot 4's.
    agent3.put("pushswarm/lab-1/robot/3/cmd", cmd(3, 3.0)).await.unwrap();
    agent3.put("pushswarm/lab-1/robot/4/cmd", cmd(4, 5.0)).await.unwrap();
    coordinator.put("pushswarm/lab-1/task", b"{\"from\": \"coordinator\"}".to_vec()).await.unwrap();
    let heard: Vec<protocol::WheelCommand> =
        hears(&cmds, Duration::from_secs(2)).await.iter().map(|b| protocol::decode(b).unwrap()).collect();
    // Two sessions' messages arrive in either order.
    let mut pairs: Vec<(u32, f64)> = heard.iter().map(|c| (c.robot, c.left_rad_s)).collect();
    pairs.sort_by_key(|p| p.0);
    assert_eq!(pairs, vec![(3, 3.0), (4, 4.0)], "each agent moves its own robot only");
    let tasks = hears(&frames, Duration::from_millis(500)).await;
    assert_eq!(tasks, vec![b"{\"from\": \"coordinator\"}".to_vec()], "only the coordinator publishes the task");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_password_router_admits_the_right_password_only() {
    let tmp = tempfile::tempdir().unwrap();
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
    let users = tmp.path().join("users.txt");
    std::fs::copy(repo.join("users.txt"), &users).unwrap();
    let router_cfg = tmp.path().join("router.json5");
    let text = std::fs::read_to_string(repo.join("password-router.json5")).unwrap();
    std::fs::write(&router_cfg, text.replace("\"config/users.txt\"", &format!("{:?}", users.display().to_string())))
        .unwrap();
    let ep = pushswarm::launcher::free_loopback_endpoint().unwrap();
    let _router = router(&ep, &router_cfg);
    let right = repo.join("password-client.json5");
    let s = session_retrying(&ep, &right).await;
    drop(s);
    let wrong = tmp.path().join("wrong.json5");
    let text = std::fs::read_to_string(&right).unwrap();
    std::fs::write(&wrong, text.replace("change-me", "guess")).unwrap();
    assert!(session(&ep, Some(&wrong)).await.is_err(), "a wrong password");
    assert!(session(&ep, None).await.is_err(), "no password");
}
