//! The lab, rehearsed end to end (issue 14): the simulator serves the scenario as a
//! virtual lab (virtual e-puck2s over TCP, a NatNet 4.1 server), `pushswarm bridge` runs
//! in front of it, and the coordinator and agents run in real time, one process each,
//! through a Zenoh router, exactly as in a lab with real robots.
//!
//! - a chapter-4 swarm at real scale (5 e-pucks, the 327 g square) and the chapter-2
//!   push of scenario 1 succeed through `pushswarm run --virtual-lab`, and the virtual
//!   lab times each NatNet frame to the wheel command that answers it;
//! - `pushswarm run --lab FILE` (the real-lab path: the bridge only) against a virtual
//!   lab started by hand that streams multicast with Motive's Z-up axes from a shifted,
//!   rotated origin (the lab file's transform);
//! - at Motive's rates (240 Hz in CI; 60, 120 and 360 Hz with `-- --ignored`), over a
//!   lossy WiFi, with a low battery;
//! - after kill -9 of a whole bridge (guardian and link process) the robots drive on, and
//!   `pushswarm stop --lab` zeroes every one;
//! - `pushswarm lab check` finds swapped ids, a missing body and a robot that does not
//!   answer; the virtual lab drops a silent robot client, counts bad datagrams and
//!   honours `--for-s`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn run(args: &[&str], scenario: &Path, out: &Path) -> (std::process::ExitStatus, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_pushswarm"))
        .arg("run")
        .arg(scenario)
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    (o.status, format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
}

fn json(p: PathBuf) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

fn virtual_lab_run(scenario: &str, extra: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let args: Vec<&str> = std::iter::once("--virtual-lab").chain(extra.iter().copied()).collect();
    let (status, text) = run(&args, &root().join(scenario), &out);
    assert!(status.success(), "{scenario}: {status}\n{text}");
    let summary = json(out.join("summary.json"));
    assert_eq!(summary["success"], true, "{summary}");
    let report = json(out.join("virtual_lab.json"));
    let samples = report["latency_samples"].as_u64().unwrap();
    let frames = report["frames"].as_u64().unwrap();
    // Nearly every frame of the run is answered by a command (the agents act on each).
    assert!(samples as f64 > 0.8 * summary["sim_time_s"].as_f64().unwrap() / 0.1, "{report}");
    assert!(frames > 0 && report["bad_packets"] == 0, "{report}");
    // The stream ran at the rate asked for (give or take the frames dropped on purpose).
    let hz = report["mocap_hz"].as_f64().unwrap();
    let sent = (frames + report["dropped_frames"].as_u64().unwrap()) as f64;
    let wall = report["final_time_s"].as_f64().unwrap();
    assert!(sent > 0.8 * hz * wall && sent < 1.2 * hz * wall, "{sent} frames in {wall} s at {hz} Hz");
    // World frames at the scenario's tick, not at the stream's rate.
    let tick_s = protocol::scenario::load(&root().join(scenario)).unwrap().time.tick_s;
    let ticks = summary["ticks"].as_f64().unwrap();
    let sim = summary["sim_time_s"].as_f64().unwrap();
    assert!((ticks / sim * tick_s - 1.0).abs() < 0.1, "{ticks} world frames in {sim} s at a {tick_s} s tick");
    let (med, p99) = (report["latency_median_ms"].as_f64().unwrap(), report["latency_p99_ms"].as_f64().unwrap());
    // A lost packet costs TCP a 200 ms retransmission: a lossy WiFi's p99 includes them.
    let bound = if extra.contains(&"--wifi-loss") { 500.0 } else { 100.0 };
    assert!(med > 0.0 && med <= p99 && p99 < bound, "latency median {med} ms, p99 {p99} ms");
    eprintln!("{scenario} {extra:?}: NatNet frame -> wheel command median {med:.1} ms, p99 {p99:.1} ms");
    assert!(text.contains("NatNet frame -> wheel command"), "{text}");
    // The bridge's frames are what the recorder kept.
    assert!(std::fs::metadata(out.join("run.mcap")).unwrap().len() > 10_000);
}

#[test]
fn a_real_scale_swarm_pushes_through_the_virtual_lab_at_240_hz() {
    virtual_lab_run("scenarios/lab/ch4-real-short.toml", &["--mocap-hz", "240"]);
}

#[test]
fn a_single_robot_push_succeeds_through_the_virtual_lab_at_240_hz() {
    virtual_lab_run("scenarios/thesis/ch2-s1.toml", &["--mocap-hz", "240"]);
}

#[test]
fn the_swarm_succeeds_over_a_lossy_wifi_at_240_hz() {
    virtual_lab_run(
        "scenarios/lab/ch4-real-short.toml",
        &[
            "--mocap-hz",
            "240",
            "--wifi-latency-ms",
            "20",
            "--wifi-jitter-ms",
            "10",
            "--wifi-loss",
            "0.02",
            "--mocap-drop",
            "0.01",
        ],
    );
}

#[test]
#[ignore = "six real-time runs (about 5 min): cargo test --release --test lab -- --ignored"]
fn both_lab_scenarios_succeed_at_60_120_and_360_hz() {
    for hz in ["60", "120", "360"] {
        virtual_lab_run("scenarios/lab/ch4-real-short.toml", &["--mocap-hz", hz]);
        virtual_lab_run("scenarios/thesis/ch2-s1.toml", &["--mocap-hz", hz]);
    }
}

#[test]
fn a_lab_run_through_the_bridge_reads_multicast_z_up_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = root().join("scenarios/goto-1.toml");
    let sc = protocol::scenario::load(&scenario).unwrap();
    let mut lab = bridge::Lab::loopback(&sc, 0);
    let free = || std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap();
    lab.mocap.server = free();
    lab.mocap.up_axis = bridge::lab::UpAxis::Z;
    // Motive's origin 0.8 m off the arena's, its axes turned by 2.5 rad.
    lab.mocap.transform = bridge::lab::Transform2 { offset_m: [0.8, -0.3], rotation_rad: 2.5 };
    lab.mocap.multicast = Some(format!("239.255.42.99:{}", free().port()).parse().unwrap());
    lab.robots[0].link = bridge::lab::Link::Wifi(free());
    let lab_path = tmp.path().join("lab.toml");
    std::fs::write(&lab_path, lab.to_toml()).unwrap();
    let mut plant = Command::new(env!("CARGO_BIN_EXE_pushswarm"))
        .args(["simulator", "--virtual-lab", "--scenario"])
        .arg(&scenario)
        .arg("--lab")
        .arg(&lab_path)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let out = tmp.path().join("run");
    let (status, text) = run(&["--lab", lab_path.to_str().unwrap()], &scenario, &out);
    let _ = plant.kill();
    let _ = plant.wait();
    assert!(status.success(), "{status}\n{text}");
    let summary = json(out.join("summary.json"));
    assert_eq!(summary["success"], true, "{summary}");
}

fn pushswarm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pushswarm"))
}

fn free_port() -> std::net::SocketAddr {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap()
}

/// A lab file for `scenario` on free loopback ports (unicast), written to `dir`.
fn loopback_lab(dir: &Path, scenario: &Path) -> (bridge::Lab, PathBuf) {
    let sc = protocol::scenario::load(scenario).unwrap();
    let mut lab = bridge::Lab::loopback(&sc, 0);
    let udp = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    lab.mocap.server = udp.local_addr().unwrap();
    for r in &mut lab.robots {
        r.link = bridge::lab::Link::Wifi(free_port());
    }
    let path = dir.join("lab.toml");
    std::fs::write(&path, lab.to_toml()).unwrap();
    (lab, path)
}

/// `pushswarm simulator --virtual-lab` on `lab`, with its report, until killed or `for_s`.
fn virtual_lab(scenario: &Path, lab: &Path, report: &Path, extra: &[&str]) -> std::process::Child {
    let child = pushswarm()
        .args(["simulator", "--virtual-lab", "--scenario"])
        .arg(scenario)
        .arg("--lab")
        .arg(lab)
        .arg("--report")
        .arg(report)
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !report.exists() {
        assert!(t0.elapsed().as_secs() < 20, "the virtual lab wrote no report");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    child
}

fn speeds(report: &Path) -> Vec<[i64; 2]> {
    let r = json(report.to_path_buf());
    r["speeds"].as_array().unwrap().iter().map(|s| [s[0].as_i64().unwrap(), s[1].as_i64().unwrap()]).collect()
}

const THREE: &str = r#"name = "lab-three"
seed = 1
[time]
tick_s = 0.05
physics_dt_s = 0.005
limit_s = 60
[arena]
x = [-1.5, 1.5]
y = [-1.5, 1.5]
[task]
mode = "goto"
tolerance_m = 0.02
heading_tolerance_rad = 0.2
[[robots]]
pose = [-1.0, -1.0, 0.0]
goal = [1.0, -1.0]
[[robots]]
pose = [-1.0, 0.0, 0.0]
goal = [1.0, 0.0]
[[robots]]
pose = [-1.0, 1.0, 0.0]
goal = [1.0, 1.0]
[[objects]]
name = "box"
shape = { kind = "rectangle", width = 0.1, height = 0.1 }
pose = [0.0, -0.5, 0.0]
mass = 0.1
floor_friction = 0.4
"#;

#[test]
fn lab_check_finds_swapped_ids_a_missing_body_and_a_robot_that_does_not_answer() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tmp.path().join("three.toml");
    std::fs::write(&scenario, THREE).unwrap();
    let (lab, lab_path) = loopback_lab(tmp.path(), &scenario);
    let report = tmp.path().join("vl.json");
    let mut plant = virtual_lab(&scenario, &lab_path, &report, &["--for-s", "60"]);
    let check = |lab: &Path, jog: bool| {
        let mut c = pushswarm();
        c.args(["lab", "check", "--lab"]).arg(lab);
        if jog {
            c.arg("--jog");
        }
        let o = c.output().unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stdout).into_owned())
    };
    // The lab as it is: ready.
    let (code, table) = check(&lab_path, true);
    assert_eq!(code, Some(0), "{table}");
    assert!(table.contains("READY: 3 robots and 1 objects") && table.matches("moved 2.").count() == 3, "{table}");
    // Robots 0 and 1's bodies swapped, the object's body wrong, robot 2 on a port that
    // accepts and never answers (another client holds the robot).
    let silent = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let mut wrong = lab.clone();
    wrong.robots[0].body = 2;
    wrong.robots[1].body = 1;
    wrong.objects[0].body = 999;
    wrong.robots[2].link = bridge::lab::Link::Wifi(silent.local_addr().unwrap());
    let wrong_path = tmp.path().join("wrong.toml");
    std::fs::write(&wrong_path, wrong.to_toml()).unwrap();
    let (code, table) = check(&wrong_path, true);
    let _ = plant.kill();
    let _ = plant.wait();
    assert_eq!(code, Some(1), "{table}");
    for want in [
        "robot 0: body 1 moved",
        "not body 2: ids swapped in the lab file?",
        "robot 1: body 2 moved",
        "object 0: rigid body 999 is not in the stream",
        "robot 2: no answer",
        "101   object_0",
        "UNEXPECTED (not in the lab file)",
    ] {
        assert!(table.contains(want), "{want:?} not in\n{table}");
    }
}

#[test]
fn after_kill_9_of_a_whole_bridge_the_robots_drive_on_and_pushswarm_stop_zeroes_them() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tmp.path().join("three.toml");
    std::fs::write(&scenario, THREE).unwrap();
    let (_, lab_path) = loopback_lab(tmp.path(), &scenario);
    let report = tmp.path().join("vl.json");
    let mut plant = virtual_lab(&scenario, &lab_path, &report, &["--for-s", "90"]);
    let mut launcher = pushswarm()
        .arg("run")
        .arg(&scenario)
        .args(["--lab", lab_path.to_str().unwrap(), "--out"])
        .arg(tmp.path().join("run"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !speeds(&report).iter().all(|s| s[0] != 0 || s[1] != 0) {
        assert!(t0.elapsed().as_secs() < 40, "the robots never all moved: {:?}", speeds(&report));
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    // The whole bridge: its guardian (the launcher's child) and the link process under it.
    let children = |pid: u32| -> Vec<u32> {
        std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
            .unwrap_or_default()
            .split_whitespace()
            .filter_map(|p| p.parse().ok())
            .collect()
    };
    let is_bridge = |pid: &u32| {
        std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| c.split(|b| *b == 0).any(|a| a == b"bridge"))
    };
    let guardian = children(launcher.id()).into_iter().find(is_bridge).expect("the bridge's guardian");
    let link = children(guardian).into_iter().next().expect("the bridge's link process");
    // Both at once, the link process first (a guardian that died alone would have its
    // link process stop the robots on the parent-death signal).
    let status = Command::new("kill").args(["-KILL", &link.to_string(), &guardian.to_string()]).status().unwrap();
    assert!(status.success());
    std::thread::sleep(std::time::Duration::from_millis(1000));
    let driving = speeds(&report);
    assert!(driving.iter().any(|s| s[0] != 0), "nothing stopped them, they drive on: {driving:?}");
    let o = pushswarm().args(["stop", "--lab"]).arg(&lab_path).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}");
    assert!(text.contains("every robot (3) stopped"), "{text}");
    std::thread::sleep(std::time::Duration::from_millis(500));
    let stopped = speeds(&report);
    let _ = launcher.kill();
    let _ = launcher.wait();
    let _ = plant.kill();
    let _ = plant.wait();
    assert!(stopped.iter().all(|s| *s == [0, 0]), "{stopped:?}");
}

#[test]
fn the_virtual_lab_drops_a_silent_robot_client_counts_bad_datagrams_and_honours_for_s() {
    use std::io::Read;
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tmp.path().join("three.toml");
    std::fs::write(&scenario, THREE).unwrap();
    let (lab, lab_path) = loopback_lab(tmp.path(), &scenario);
    let report = tmp.path().join("vl.json");
    let t0 = std::time::Instant::now();
    let mut plant = virtual_lab(&scenario, &lab_path, &report, &["--for-s", "6"]);
    // A NatNet client that comes and goes at once: the lab stays up for --for-s.
    let udp = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    udp.send_to(&bridge::natnet::connect_request(), lab.mocap.server).unwrap();
    udp.send_to(&bridge::natnet::disconnect_request(), lab.mocap.server).unwrap();
    // Garbage on the NatNet port.
    for _ in 0..5 {
        udp.send_to(&[0xff, 0xff, 0x01, 0x00, 0x42], lab.mocap.server).unwrap();
        udp.send_to(&[7], lab.mocap.server).unwrap();
    }
    // A robot client that says nothing is dropped, and the robot serves the next one.
    let bridge::lab::Link::Wifi(addr) = lab.robots[0].link else { unreachable!() };
    let mut idle = std::net::TcpStream::connect(addr).unwrap();
    idle.set_read_timeout(Some(std::time::Duration::from_secs(8))).unwrap();
    let mut b = [0u8; 1];
    let dropped_after = std::time::Instant::now();
    assert_eq!(idle.read(&mut b).unwrap_or(0), 0, "the silent client's link is closed");
    let waited = dropped_after.elapsed().as_secs_f64();
    assert!((2.5..5.0).contains(&waited), "dropped after {waited} s");
    let mut link =
        pushswarm::roles::direct::DirectLink::open(&lab.robots[0], std::time::Duration::from_secs(1)).unwrap();
    link.stop(std::time::Duration::from_secs(1)).expect("the next client is served");
    drop(link);
    assert!(plant.try_wait().unwrap().is_none(), "the lab is still up after its client left");
    let status = plant.wait().unwrap();
    let ran = t0.elapsed().as_secs_f64();
    assert!(status.success() && (6.0..9.0).contains(&ran), "{status} after {ran} s");
    let r = json(report);
    assert_eq!(r["bad_datagrams"], 10, "{r}");
    assert_eq!(r["idle_robot_clients"], 1, "{r}");
}

#[test]
fn a_robot_whose_battery_reads_low_is_stopped_and_the_verdict_names_it() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tmp.path().join("three.toml");
    std::fs::write(&scenario, THREE.replace("limit_s = 60", "limit_s = 12")).unwrap();
    let out = tmp.path().join("run");
    let (status, text) = run(&["--virtual-lab", "--battery", "1=3.3"], &scenario, &out);
    assert!(!status.success(), "{text}");
    let summary = json(out.join("summary.json"));
    let reason = summary["reason"].as_str().unwrap();
    assert!(reason.contains("robot 1 stopped: battery 3.30 V below 3.50 V"), "{reason}");
    let sim = &summary["metrics"]["simulator"];
    assert_eq!(sim["battery_low"][0]["robot"], 1, "{sim}");
    assert!(sim["safety_stops"]["battery_low"].as_u64() >= Some(1), "{sim}");
}

#[test]
fn a_motion_capture_that_never_answers_is_named_within_10_s() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tmp.path().join("three.toml");
    std::fs::write(&scenario, THREE).unwrap();
    let (mut lab, _) = loopback_lab(tmp.path(), &scenario);
    // A UDP port that takes every datagram and answers none (Motive not streaming).
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    lab.mocap.server = silent.local_addr().unwrap();
    let lab_path = tmp.path().join("silent.toml");
    std::fs::write(&lab_path, lab.to_toml()).unwrap();
    let t0 = std::time::Instant::now();
    let (status, text) = run(&["--lab", lab_path.to_str().unwrap()], &scenario, &tmp.path().join("run"));
    let took = t0.elapsed().as_secs_f64();
    assert!(!status.success(), "{text}");
    assert!(text.contains("has not answered in 10 s (no SERVERINFO, no frame)"), "{text}");
    assert!(took < 20.0, "it took {took:.1} s to say so");
}
