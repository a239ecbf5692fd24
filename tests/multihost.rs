//! A lab of several hosts, for real (DESIGN.md §5): Linux network namespaces stand for a
//! lab PC and three robot hosts, joined by veth pairs through a bridge in a fifth
//! namespace (the lab's switch), with addresses that exist only inside them. The lab PC
//! runs a router, the coordinator, the simulator and the recorder; each robot host runs a
//! router of its own joined to the lab PC's and four agents on it; every process holds
//! its own identity of one `pushswarm certs` PKI. These are the README's multi-host
//! commands ("Roles on several hosts"), host for host.
//!
//! A 12-robot swarm runs; one robot host's link is taken down at the switch for 3 s and
//! brought back: its four agents are lost, hold, rejoin, and the run succeeds.
//!
//! Network namespaces need root (CAP_SYS_ADMIN) and the `ip` tool: where they cannot be
//! made the test says why and passes without running.

mod common;

use protocol::{AgentEventKind, RunSummary, WorldFrame};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const EXE: &str = env!("CARGO_BIN_EXE_pushswarm");
/// The lab PC's address on the lab's network (and its router's endpoint).
const LAB_PC: &str = "10.77.0.1";
/// How many robot hosts, and agents on each.
const HOSTS: u32 = 3;
const PER_HOST: u32 = 4;
/// The environment variable that makes this binary's `observer_process` the observer.
const OBSERVER: &str = "PUSHSWARM_TEST_OBSERVER";

/// `ip ARGS`, its failure as text.
fn ip(args: &[&str]) -> Result<(), String> {
    let o = Command::new("ip").args(args).output().map_err(|e| format!("cannot run `ip`: {e}"))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!("`ip {}`: {}", args.join(" "), String::from_utf8_lossy(&o.stderr).trim()))
    }
}

/// The namespaces of one test and the processes started in them; dropping it kills
/// the processes and deletes the namespaces (and with them every veth and address).
struct Lab {
    prefix: String,
    spaces: Vec<String>,
    children: Vec<(String, Child)>,
    logs: PathBuf,
}

impl Lab {
    fn ns(&self, host: &str) -> String {
        format!("{}-{host}", self.prefix)
    }

    /// The lab's network: a switch namespace with a bridge, one namespace per host
    /// with `eth0` cabled to the switch's port `sw-<host>`.
    fn build(logs: &Path) -> Result<Lab, String> {
        let mut lab = Lab {
            prefix: format!("psm{}", std::process::id()),
            spaces: Vec::new(),
            children: Vec::new(),
            logs: logs.to_path_buf(),
        };
        let sw = lab.ns("sw");
        ip(&["netns", "add", &sw])?;
        lab.spaces.push(sw.clone());
        ip(&["-n", &sw, "link", "add", "br0", "type", "bridge"])?;
        ip(&["-n", &sw, "link", "set", "br0", "up"])?;
        let hosts = std::iter::once(("lab".to_string(), LAB_PC.to_string()))
            .chain((1..=HOSTS).map(|h| (format!("r{h}"), format!("10.77.0.{}", 10 + h))));
        for (host, addr) in hosts {
            let ns = lab.ns(&host);
            ip(&["netns", "add", &ns])?;
            lab.spaces.push(ns.clone());
            let port = format!("sw-{host}");
            ip(&["-n", &sw, "link", "add", &port, "type", "veth", "peer", "name", "eth0", "netns", &ns])?;
            ip(&["-n", &sw, "link", "set", &port, "master", "br0", "up"])?;
            ip(&["-n", &ns, "addr", "add", &format!("{addr}/24"), "dev", "eth0"])?;
            ip(&["-n", &ns, "link", "set", "eth0", "up"])?;
            ip(&["-n", &ns, "link", "set", "lo", "up"])?;
        }
        Ok(lab)
    }

    /// Starts `exe args` on `host`, its output in `<logs>/<name>.log`.
    fn start(&mut self, host: &str, name: &str, exe: &Path, args: &[String], env: &[(&str, String)]) {
        let log = std::fs::File::create(self.logs.join(format!("{name}.log"))).unwrap();
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.ns(host)]).arg(exe).args(args);
        c.stdin(Stdio::null()).stdout(log.try_clone().unwrap()).stderr(log);
        for (k, v) in env {
            c.env(k, v);
        }
        // The roles' log lines without colour, and no progress bar.
        c.env("NO_COLOR", "1").env_remove("RUST_LOG");
        let child = c.spawn().unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        self.children.push((name.to_string(), child));
    }

    /// Waits until the log of `name` has `line` in it.
    fn wait_log(&self, name: &str, line: &str) {
        let deadline = Instant::now() + Duration::from_secs(30);
        while !self.log(name).contains(line) {
            assert!(Instant::now() < deadline, "{name} did not log {line:?}:\n{}", self.log(name));
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Starts `pushswarm ARGS` on `host`.
    fn pushswarm(&mut self, host: &str, name: &str, args: &[&str]) {
        let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        self.start(host, name, Path::new(EXE), &args, &[]);
    }

    /// Waits for the process `name` to end; its exit code.
    fn wait(&mut self, name: &str, within: Duration) -> Option<i32> {
        let deadline = Instant::now() + within;
        let (_, c) = self.children.iter_mut().find(|(n, _)| n == name).unwrap();
        loop {
            if let Some(st) = c.try_wait().unwrap() {
                return st.code();
            }
            if Instant::now() > deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.logs.join(format!("{name}.log"))).unwrap_or_default()
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        for (_, c) in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
        for ns in &self.spaces {
            let _ = ip(&["netns", "del", ns]);
        }
    }
}

#[test]
fn a_lab_of_four_hosts_survives_a_robot_host_cut_off_for_3_s() {
    let tmp = tempfile::tempdir().unwrap();
    let mut lab = match Lab::build(tmp.path()) {
        Ok(l) => l,
        Err(e) => {
            println!("multihost: SKIPPED, network namespaces cannot be made here ({e}); they need root and `ip`");
            return;
        }
    };
    let pki = tmp.path().join("lab-pki");
    let st = Command::new(EXE)
        .args(["certs", "--robots", "12", "--host", LAB_PC, "--lease-s", "1", "--out"])
        .arg(&pki)
        .status()
        .unwrap();
    assert!(st.success(), "pushswarm certs");
    // The chapter-4 octagon, 12 robots, all six targets (about 190 s simulated: long
    // enough for a robot host to come back before the end).
    let s = common::scenario("thesis/ch4-octagon-12.toml");
    let (pki, s) = (pki.display().to_string(), s.display().to_string());
    let lab_router = format!("tls/{LAB_PC}:7447");
    let out = tmp.path().join("lab-1");
    let out_s = out.display().to_string();
    let run = ["--run", "lab-1", "--pki", &pki];

    // The lab PC.
    lab.pushswarm("lab", "router-lab", &["router", "--pki", &pki, "--listen", &lab_router]);
    lab.wait_log("router-lab", "router listening");
    let on_lab = |role: &[&str]| -> Vec<String> {
        role.iter().chain(run.iter()).chain(["--connect", &lab_router].iter()).map(|s| s.to_string()).collect()
    };
    let record = on_lab(&["record", "--out", &out_s]);
    lab.pushswarm("lab", "record", &record.iter().map(String::as_str).collect::<Vec<_>>());
    let coordinator = on_lab(&["coordinator", "--scenario", &s]);
    lab.pushswarm("lab", "coordinator", &coordinator.iter().map(String::as_str).collect::<Vec<_>>());
    let simulator = on_lab(&["simulator", "--scenario", &s]);
    lab.pushswarm("lab", "simulator", &simulator.iter().map(String::as_str).collect::<Vec<_>>());
    // The robot hosts: a router each, joined to the lab PC's, and four agents on it.
    for h in 1..=HOSTS {
        let host = format!("r{h}");
        let local = "tls/127.0.0.1:7447";
        lab.pushswarm(
            &host,
            &format!("router-{host}"),
            &["router", "--pki", &pki, "--listen", local, "--connect", &lab_router],
        );
        lab.wait_log(&format!("router-{host}"), "router listening");
        for i in (h - 1) * PER_HOST..h * PER_HOST {
            let id = i.to_string();
            let mut a = vec!["agent", "--id", &id];
            a.extend_from_slice(&run);
            a.extend_from_slice(&["--connect", local]);
            lab.pushswarm(&host, &format!("agent-{i}"), &a);
        }
    }

    // An observer on the lab PC (this binary again, `observer_process`, with the viewer's
    // identity) says when the run's time passes 10 s.
    let spec = serde_json::json!({ "endpoint": lab_router, "pki": pki, "run": "lab-1", "at_s": 10.0 });
    let me = std::env::current_exe().unwrap();
    let args: Vec<String> =
        ["--exact", "observer_process", "--nocapture", "--test-threads", "1"].iter().map(|s| s.to_string()).collect();
    lab.start("lab", "observer", &me, &args, &[(OBSERVER, spec.to_string())]);
    let seen = lab.wait("observer", Duration::from_secs(240));
    let logs = |lab: &Lab| {
        ["coordinator", "simulator", "record", "router-lab", "router-r1", "agent-0", "observer"]
            .iter()
            .map(|n| format!("--- {n}\n{}", lab.log(n)))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(seen, Some(0), "the run reaches t = 10 s\n{}", logs(&lab));

    // Robot host r1 (agents 0-3) cut off at the switch for 3 s.
    let port = "sw-r1";
    ip(&["-n", &lab.ns("sw"), "link", "set", port, "down"]).unwrap();
    std::thread::sleep(Duration::from_secs(3));
    ip(&["-n", &lab.ns("sw"), "link", "set", port, "up"]).unwrap();

    let code = lab.wait("coordinator", Duration::from_secs(600));
    let record_code = lab.wait("record", Duration::from_secs(60));
    assert_eq!(code, Some(0), "the coordinator ends the run with success\n{}", logs(&lab));
    assert_eq!(record_code, Some(0), "the recorder writes its outputs\n{}", logs(&lab));
    let summary: RunSummary = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary.success, "{summary:?}");
    assert_eq!(summary.targets.len(), 6, "{:?}", summary.targets);
    // Each of r1's agents lost once and rejoined; nobody else's.
    for robot in 0..12 {
        let ev: Vec<AgentEventKind> =
            summary.agent_events.iter().filter(|e| e.robot == robot).map(|e| e.event).collect();
        if robot < PER_HOST {
            assert_eq!(ev, vec![AgentEventKind::Lost, AgentEventKind::Rejoined], "robot {robot}: {summary:?}");
        } else {
            assert!(ev.is_empty(), "robot {robot} on a host that stayed up: {ev:?}");
        }
    }
    // r1's robots commanded again after they rejoined.
    let rejoined = summary.agent_events.iter().filter(|e| e.event == AgentEventKind::Rejoined).map(|e| e.time_s);
    let rejoined = rejoined.fold(0.0, f64::max);
    for robot in 0..PER_HOST {
        let cmds = pushswarm::recorder::read_topic(&out.join("run.mcap"), &format!("/robot/{robot}/cmd")).unwrap();
        let last =
            cmds.iter().map(|b| protocol::decode::<protocol::WheelCommand>(b).unwrap().time_s).fold(0.0, f64::max);
        assert!(last > rejoined, "robot {robot}: last command at {last} s, rejoined by {rejoined} s");
    }
    // Every role ended by itself.
    for name in ["simulator"].iter().map(|s| s.to_string()).chain((0..12).map(|i| format!("agent-{i}"))) {
        let c = lab.wait(&name, Duration::from_secs(30));
        assert!(c.is_some(), "{name} still running after the run's end\n{}", lab.log(&name));
    }
}

/// The observer's process: does nothing unless [`OBSERVER`] holds its errand. Exits 0
/// once a frame of the run is at or past `at_s`, 1 if none is within 200 s.
#[test]
fn observer_process() {
    let Ok(spec) = std::env::var(OBSERVER) else { return };
    let spec: serde_json::Value = serde_json::from_str(&spec).unwrap();
    let endpoint = spec["endpoint"].as_str().unwrap().to_string();
    let pki = PathBuf::from(spec["pki"].as_str().unwrap());
    let run = spec["run"].as_str().unwrap().to_string();
    let at_s = spec["at_s"].as_f64().unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    let reached = rt.block_on(async move {
        let mut c = zenoh::Config::from_file(pushswarm::pki::config_path(&pki, "viewer")).unwrap();
        c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]")).unwrap();
        c.insert_json5("scouting/multicast/enabled", "false").unwrap();
        let deadline = Instant::now() + Duration::from_secs(200);
        let s = loop {
            match zenoh::open(c.clone()).await {
                Ok(s) => break s,
                Err(e) if Instant::now() > deadline => panic!("no router at {endpoint}: {e}"),
                Err(_) => tokio::time::sleep(Duration::from_millis(200)).await,
            }
        };
        let frames = s.declare_subscriber(format!("pushswarm/{run}/frame")).await.unwrap();
        while Instant::now() < deadline {
            let Ok(Ok(sample)) = tokio::time::timeout(Duration::from_secs(1), frames.recv_async()).await else {
                continue;
            };
            if let Ok(f) = protocol::decode::<WorldFrame>(&sample.payload().to_bytes()) {
                if f.time_s >= at_s {
                    println!("observer: t = {:.2} s", f.time_s);
                    return true;
                }
            }
        }
        false
    });
    std::process::exit(if reached { 0 } else { 1 });
}
