//! The bridge's safety stops on the wire (issue 14): a real `pushswarm bridge` process
//! against robots and a motion capture this test plays itself, over real sockets: an
//! e-puck2 on WiFi (a TCP server that logs every 21-byte command), an e-puck on a
//! serial device (a pseudo-terminal whose far end speaks advanced sercom), and a NatNet
//! 4.1 server. A stand-in coordinator and two agents on a real Zenoh router answer each
//! frame with wheel commands.
//!
//! Each stop must put zero speeds on both wires within its limit (0.25 s here) plus
//! the bridge's pacing (its safety period and the link's gap): commands stopping (the
//! watchdog), the motion capture going silent, one robot's body lost (that robot only),
//! a dropped WiFi link (reconnected), and SIGINT (zero speeds before the exit).

use bridge::epuck2::{self, Command};
use bridge::natnet::{self, Body, Request, Server};
use bridge::sercom;
use protocol::keys::Keys;
use protocol::{encode, Pose2, TickAck, WheelCommand, WorldFrame};
use pushswarm::session::BusOptions;
use serialport::SerialPort;
use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

const LIMIT_S: f64 = 0.25;
/// The bridge's safety period (20 ms), the link's gap (10 ms), scheduling on 2 busy cores.
const SLACK_S: f64 = 0.15;

/// Every wheel command a robot received: (when, left, right).
type Log = Arc<Mutex<Vec<(Instant, i16, i16)>>>;

fn scenario(dir: &std::path::Path) -> std::path::PathBuf {
    let p = dir.join("two.toml");
    std::fs::write(
        &p,
        r#"name = "lab-safety"
seed = 1
[time]
tick_s = 0.05
physics_dt_s = 0.005
limit_s = 120
watchdog_s = 0.25
[arena]
x = [-1.0, 1.0]
y = [-1.0, 1.0]
[task]
mode = "goto"
tolerance_m = 0.02
heading_tolerance_rad = 0.1
[[robots]]
pose = [-0.5, -0.3, 0.0]
goal = [0.5, 0.4]
[[robots]]
pose = [0.5, -0.3, 0.0]
goal = [-0.5, 0.4]
"#,
    )
    .unwrap();
    p
}

/// A virtual e-puck2 on WiFi that logs commands; `drop_link` closes its connection once.
async fn wifi_robot(l: tokio::net::TcpListener, log: Log, drop_link: Arc<AtomicBool>, connects: Arc<AtomicU64>) {
    loop {
        let Ok((mut s, _)) = l.accept().await else { return };
        connects.fetch_add(1, Ordering::SeqCst);
        let mut p = [0u8; epuck2::COMMAND_LEN];
        while s.read_exact(&mut p).await.is_ok() {
            let c = Command::decode(&p).expect("the bridge sends well-formed command packets");
            log.lock().unwrap().push((Instant::now(), c.left_steps_s, c.right_steps_s));
            let mut reply = vec![];
            for id in c.replies() {
                reply.push(*id);
                if *id == epuck2::SENSORS_ID {
                    reply.extend_from_slice(&epuck2::Sensors::default().encode());
                }
            }
            if s.write_all(&reply).await.is_err() || drop_link.swap(false, Ordering::SeqCst) {
                break;
            }
        }
    }
}

/// A virtual e-puck on the far end of a pseudo-terminal, speaking binary sercom.
fn serial_robot(mut master: serialport::TTYPort, log: Log, stop: Arc<AtomicBool>) {
    let mut robot = sercom::Robot::default();
    let mut buf = [0u8; 256];
    while !stop.load(Ordering::SeqCst) {
        match master.read(&mut buf) {
            Ok(n) if n > 0 => {
                let before = robot.speeds;
                let reply = robot.feed(&buf[..n]);
                if !reply.is_empty() || robot.speeds != before {
                    log.lock().unwrap().push((Instant::now(), robot.speeds[0], robot.speeds[1]));
                }
                let _ = master.write_all(&reply);
            }
            _ => std::thread::sleep(Duration::from_millis(1)),
        }
    }
}

/// The first zero-speed command after `t` and whether every command after it is zero
/// up to `until`.
fn stopped_after(log: &Log, t: Instant) -> Option<f64> {
    let l = log.lock().unwrap();
    l.iter().find(|(at, a, b)| *at >= t && *a == 0 && *b == 0).map(|(at, _, _)| (*at - t).as_secs_f64())
}

fn moving_since(log: &Log, t: Instant) -> bool {
    let l = log.lock().unwrap();
    let after: Vec<_> = l.iter().filter(|(at, _, _)| *at >= t).collect();
    !after.is_empty() && after.iter().all(|(_, a, b)| *a != 0 && *b != 0)
}

/// The robots, the motion capture, the bus and a running `pushswarm bridge` (its
/// guardian; the link process is its child).
struct Rig {
    _tmp: tempfile::TempDir,
    log0: Log,
    log1: Log,
    drop_link: Arc<AtomicBool>,
    connects: Arc<AtomicU64>,
    serial_stop: Arc<AtomicBool>,
    mocap_on: Arc<AtomicBool>,
    track0: Arc<AtomicBool>,
    agents_on: Arc<AtomicBool>,
    last_cmd: Arc<Mutex<Instant>>,
    bridge: tokio::process::Child,
    acker: tokio::task::JoinHandle<()>,
    /// The coordinator's liveliness token, then the two agents'.
    tokens: Vec<zenoh::liveliness::LivelinessToken>,
    _frames: zenoh::pubsub::Subscriber<()>,
    _session: zenoh::Session,
    _router: zenoh::Session,
}

impl Drop for Rig {
    fn drop(&mut self) {
        self.serial_stop.store(true, Ordering::SeqCst);
        self.acker.abort();
    }
}

async fn rig() -> Rig {
    let tmp = tempfile::tempdir().unwrap();
    let sc = scenario(tmp.path());

    // Robot 0: e-puck2 on WiFi. Robot 1: e-puck on a serial device.
    let tcp = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let wifi_addr = tcp.local_addr().unwrap();
    let (log0, log1): (Log, Log) = Default::default();
    let (drop_link, connects) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicU64::new(0)));
    tokio::spawn(wifi_robot(tcp, log0.clone(), drop_link.clone(), connects.clone()));
    let (master, slave) = serialport::TTYPort::pair().expect("a pseudo-terminal pair");
    let device = slave.name().expect("the pty's name");
    let serial_stop = Arc::new(AtomicBool::new(false));
    let (l1, st) = (log1.clone(), serial_stop.clone());
    std::thread::spawn(move || serial_robot(master, l1, st));

    // The motion capture: NatNet 4.1, 100 Hz, to every client that connected.
    let udp = Arc::new(tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap());
    let mocap_addr = udp.local_addr().unwrap();
    let (mocap_on, track0) = (Arc::new(AtomicBool::new(true)), Arc::new(AtomicBool::new(true)));
    let clients: Arc<Mutex<Vec<std::net::SocketAddr>>> = Default::default();
    let server = Arc::new(Server::new(bridge::lab::UpAxis::Y, None));
    let (u, c, srv) = (udp.clone(), clients.clone(), server.clone());
    tokio::spawn(async move {
        let mut b = vec![0u8; 2048];
        while let Ok((n, from)) = u.recv_from(&mut b).await {
            if natnet::parse_request(&b[..n]).ok() == Some(Request::Connect) {
                c.lock().unwrap().push(from);
                let _ = u.send_to(&srv.server_info().unwrap(), from).await;
            }
        }
    });
    let (u, c, on, tr, srv) = (udp.clone(), clients.clone(), mocap_on.clone(), track0.clone(), server.clone());
    tokio::spawn(async move {
        for n in 0.. {
            tokio::time::sleep(Duration::from_millis(10)).await;
            if !on.load(Ordering::SeqCst) {
                continue;
            }
            let t = f64::from(n) * 0.01;
            let bodies = vec![
                Body { id: 1, pose: Pose2::new(-0.5, -0.3, 0.0), z: 0.0, tracked: tr.load(Ordering::SeqCst) },
                Body { id: 2, pose: Pose2::new(0.5, -0.3, 0.0), z: 0.0, tracked: true },
            ];
            let d = srv.frame(&natnet::Frame { number: n, time_s: t, bodies }).unwrap();
            let to: Vec<_> = c.lock().unwrap().clone();
            for a in to {
                let _ = u.send_to(&d, a).await;
            }
        }
    });
    let lab = tmp.path().join("lab.toml");
    std::fs::write(
        &lab,
        format!(
            "[mocap]\nserver = \"{mocap_addr}\"\nsilence_s = {LIMIT_S}\nlost_body_s = {LIMIT_S}\n\n\
             [[robots]]\nid = 0\nbody = 1\nmodel = \"e-puck2\"\nlink = \"wifi\"\naddress = \"{wifi_addr}\"\n\n\
             [[robots]]\nid = 1\nbody = 2\nmodel = \"e-puck\"\nlink = \"serial\"\ndevice = \"{device}\"\n"
        ),
    )
    .unwrap();

    // The bus: a router, a stand-in coordinator and two agents that answer every frame.
    let endpoint = pushswarm::launcher::free_loopback_endpoint().unwrap();
    let opts = BusOptions::loopback(&endpoint);
    let _router = pushswarm::bus::router(&opts).await.unwrap();
    let s = pushswarm::bus::client(&opts).await.unwrap();
    let keys = Keys::new("labsafety").unwrap();
    let mut tokens = vec![s.liveliness().declare_token(keys.alive("coordinator", "0")).await.unwrap()];
    for i in ["0", "1"] {
        tokens.push(s.liveliness().declare_token(keys.alive("agent", i)).await.unwrap());
    }
    let agents_on = Arc::new(AtomicBool::new(true));
    let last_cmd = Arc::new(Mutex::new(Instant::now()));
    let (s2, k2, on, last) = (s.clone(), keys.clone(), agents_on.clone(), last_cmd.clone());
    let _frames = s
        .declare_subscriber(keys.frame())
        .callback(move |sample| {
            let Ok(f) = protocol::decode::<WorldFrame>(&sample.payload().to_bytes()) else { return };
            if !on.load(Ordering::SeqCst) {
                return;
            }
            for r in 0..2 {
                let c = WheelCommand {
                    seq: f.seq,
                    time_s: f.time_s,
                    robot: r,
                    left_rad_s: 2.0,
                    right_rad_s: 2.0,
                    torque_nm: None,
                    beacon: None,
                    phase: None,
                    failure: None,
                };
                use zenoh::Wait;
                let _ = s2.put(k2.cmd(r), encode(&c)).wait();
            }
            *last.lock().unwrap() = Instant::now();
        })
        .await
        .unwrap();
    let ack_keys = keys.clone();
    let s3 = s.clone();
    let acker = tokio::spawn(async move {
        loop {
            let _ =
                s3.put(ack_keys.tick(), encode(&TickAck { seq: 0, time_s: 0.0, task_version: 0, density: None })).await;
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    });

    let bridge = tokio::process::Command::new(env!("CARGO_BIN_EXE_pushswarm"))
        .args(["bridge", "--scenario"])
        .arg(&sc)
        .arg("--lab")
        .arg(&lab)
        .args(["--run", "labsafety", "--connect", &endpoint])
        .kill_on_drop(true)
        .spawn()
        .unwrap();
    Rig {
        _tmp: tmp,
        log0,
        log1,
        drop_link,
        connects,
        serial_stop,
        mocap_on,
        track0,
        agents_on,
        last_cmd,
        bridge,
        acker,
        tokens,
        _frames,
        _session: s,
        _router,
    }
}

async fn wait_moving(log: Log, what: &'static str) {
    let t0 = Instant::now();
    while !moving_since(&log, Instant::now() - Duration::from_millis(200)) {
        assert!(t0.elapsed() < Duration::from_secs(30), "{what}: the robot does not move");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The bridge's link process: the guardian's only child.
fn link_process(guardian: u32) -> u32 {
    let t0 = Instant::now();
    loop {
        let children =
            std::fs::read_to_string(format!("/proc/{guardian}/task/{guardian}/children")).unwrap_or_default();
        if let Some(pid) = children.split_whitespace().next().and_then(|p| p.parse().ok()) {
            return pid;
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "the guardian {guardian} has no link process");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_safety_stop_puts_zero_speeds_on_the_wire_within_its_limit() {
    let mut rig = rig().await;
    let Rig { log0, log1, drop_link, connects, mocap_on, track0, agents_on, last_cmd, bridge, .. } = &mut rig;
    let (log0, log1) = (log0.clone(), log1.clone());
    wait_moving(log0.clone(), "wifi, start").await;
    wait_moving(log1.clone(), "serial, start").await;
    // 2 rad/s = 318 steps/s on both wires.
    assert_eq!(log0.lock().unwrap().last().map(|c| c.1), Some(318));
    assert_eq!(log1.lock().unwrap().last().map(|c| c.1), Some(318));

    let check = |log: &Log, t: Instant, what: &str| {
        let after = stopped_after(log, t).unwrap_or_else(|| panic!("{what}: no zero speeds on the wire"));
        eprintln!("{what}: zero speeds on the wire {:.0} ms after", after * 1e3);
        assert!(after <= LIMIT_S + SLACK_S, "{what}: zero speeds {after:.3} s after (limit {LIMIT_S} s)");
        assert!(after >= LIMIT_S - 0.05, "{what}: stopped too early, {after:.3} s after");
    };

    // 1. The agents stop commanding: the watchdog.
    agents_on.store(false, Ordering::SeqCst);
    tokio::time::sleep(Duration::from_millis(100)).await;
    let t = *last_cmd.lock().unwrap();
    tokio::time::sleep(Duration::from_millis(700)).await;
    check(&log0, t, "watchdog, wifi");
    check(&log1, t, "watchdog, serial");

    // 2. The motion capture goes silent while the agents would command.
    agents_on.store(true, Ordering::SeqCst);
    wait_moving(log0.clone(), "wifi, after the watchdog").await;
    wait_moving(log1.clone(), "serial, after the watchdog").await;
    mocap_on.store(false, Ordering::SeqCst);
    let t = Instant::now();
    tokio::time::sleep(Duration::from_millis(700)).await;
    check(&log0, t, "mocap silent, wifi");
    check(&log1, t, "mocap silent, serial");

    // 3. Robot 0's rigid body is lost: robot 0 stops, robot 1 goes on.
    mocap_on.store(true, Ordering::SeqCst);
    wait_moving(log0.clone(), "wifi, after the silence").await;
    wait_moving(log1.clone(), "serial, after the silence").await;
    track0.store(false, Ordering::SeqCst);
    let t = Instant::now();
    tokio::time::sleep(Duration::from_millis(700)).await;
    check(&log0, t, "body lost, wifi");
    assert!(moving_since(&log1, t), "robot 1 must keep moving while robot 0's body is lost");

    // 4. The WiFi link drops: the bridge reconnects and the robot moves again.
    track0.store(true, Ordering::SeqCst);
    drop_link.store(true, Ordering::SeqCst);
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert!(connects.load(Ordering::SeqCst) >= 2, "the bridge did not reconnect");
    wait_moving(log0.clone(), "wifi, after the reconnect").await;

    // 5. SIGINT: zero speeds on both wires before the bridge exits.
    let pid = bridge.id().unwrap().to_string();
    let t = Instant::now();
    assert!(std::process::Command::new("kill").args(["-INT", &pid]).status().unwrap().success());
    let status = tokio::time::timeout(Duration::from_secs(10), bridge.wait()).await.expect("the bridge exits").unwrap();
    assert!(!status.success(), "stopped by Ctrl-C is no success");
    for (log, what) in [(&log0, "SIGINT, wifi"), (&log1, "SIGINT, serial")] {
        let after = stopped_after(log, t).unwrap_or_else(|| panic!("{what}: no zero speeds"));
        assert!(after <= SLACK_S + 0.1, "{what}: {after:.3} s");
        assert_eq!(log.lock().unwrap().last().map(|c| (c.1, c.2)), Some((0, 0)), "{what}: the last command");
    }
}

/// The link process is killed (kill -9) or stopped (SIGSTOP) mid-run: its guardian puts
/// zero speeds on both wires within 300 ms, on links of its own.
async fn guardian_stops_the_robots(sig: &str) {
    let rig = &mut rig().await;
    wait_moving(rig.log0.clone(), "wifi, start").await;
    wait_moving(rig.log1.clone(), "serial, start").await;
    let link = link_process(rig.bridge.id().unwrap());
    let t = Instant::now();
    assert!(std::process::Command::new("kill").args([sig, &link.to_string()]).status().unwrap().success());
    tokio::time::sleep(Duration::from_millis(800)).await;
    for (log, what) in [(&rig.log0, "wifi"), (&rig.log1, "serial")] {
        let after = stopped_after(log, t).unwrap_or_else(|| panic!("{sig} {what}: no zero speeds"));
        eprintln!("{sig} of the link process, {what}: zero speeds {:.0} ms after", after * 1e3);
        assert!(after <= 0.3, "{sig} {what}: zero speeds {after:.3} s after (limit 0.3 s)");
        assert_eq!(log.lock().unwrap().last().map(|c| (c.1, c.2)), Some((0, 0)), "{sig} {what}: the last command");
    }
    // The guardian exits with an error: the bridge did not end well.
    let status =
        tokio::time::timeout(Duration::from_secs(10), rig.bridge.wait()).await.expect("the guardian exits").unwrap();
    assert_eq!(status.code(), Some(3), "{sig}: {status}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_guardian_stops_every_robot_when_the_link_process_is_killed() {
    guardian_stops_the_robots("-KILL").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_guardian_stops_every_robot_when_the_link_process_is_stopped() {
    guardian_stops_the_robots("-STOP").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn losing_the_coordinator_stops_every_robot_at_once() {
    let mut rig = rig().await;
    wait_moving(rig.log0.clone(), "wifi, start").await;
    wait_moving(rig.log1.clone(), "serial, start").await;
    // The coordinator's token goes (its process died); the agents would keep commanding.
    let t = Instant::now();
    drop(rig.tokens.remove(0));
    tokio::time::sleep(Duration::from_millis(600)).await;
    for (log, what) in [(&rig.log0, "wifi"), (&rig.log1, "serial")] {
        let after = stopped_after(log, t).unwrap_or_else(|| panic!("coordinator lost, {what}: no zero speeds"));
        eprintln!("coordinator lost, {what}: zero speeds {:.0} ms after", after * 1e3);
        // watchdog_s = 0.25 is the most it may take; it takes the bridge's pacing.
        assert!(after <= SLACK_S, "coordinator lost, {what}: {after:.3} s");
    }
    // The run ends as failed after watchdog_s without a summary: the bridge exits.
    let status =
        tokio::time::timeout(Duration::from_secs(10), rig.bridge.wait()).await.expect("the bridge exits").unwrap();
    assert!(!status.success(), "{status}");
}
