//! Third-party clients against the virtual lab (issue 14): code nobody here wrote talks
//! to `pushswarm simulator --virtual-lab` over its real sockets.
//!
//! - three PyPI NatNet clients (natnet 0.3.0 in unicast and multicast, OptiTrack's own
//!   sample natnetsdk 4.1.1, new-natnet-client 4.1.2) receive our rigid bodies with the
//!   lab file's ids and the scenario's poses in Motive's Y-up axes; the robots face
//!   ±90°, where a quaternion rounded past norm 1 crashes new-natnet-client;
//! - libmotioncapture (PyPI `motioncapture` 1.1, the C++ client Crazyswarm2 uses)
//!   receives them over multicast; over unicast it gets the handshake and no frames, as
//!   against Motive 3.x: Motive sends unicast frames to the address the client's
//!   CONNECT came from, and libmotioncapture 1.1 listens on the data port of another
//!   socket (docs/lab.md, "NatNet as Motive sends it");
//! - unifr-api-epuck 1.3.11 drives a virtual e-puck2: its speeds turn the plant's robot
//!   (seen again through NatNet) and it reads the step counters and sensors.
//!
//! The clients live in the pinned virtual environment that `scripts/test` builds
//! (`tests/oracles/requirements.txt`); `PUSHSWARM_ORACLE_PYTHON` names another.

use bridge::Lab;
use std::f64::consts::FRAC_PI_2;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

fn python() -> PathBuf {
    let p = std::env::var_os("PUSHSWARM_ORACLE_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("target/lab-venv/bin/python"));
    assert!(
        p.exists(),
        "{} not found: run scripts/test, which installs the pinned third-party clients, or set PUSHSWARM_ORACLE_PYTHON",
        p.display()
    );
    p
}

const SCENARIO: &str = r#"name = "oracles"
seed = 1
[time]
tick_s = 0.02
physics_dt_s = 0.005
limit_s = 120
[arena]
x = [-1.0, 1.0]
y = [-1.0, 1.0]
[task]
mode = "goto"
tolerance_m = 0.02
heading_tolerance_rad = 0.1
[[robots]]
pose = [0.3, 0.2, 1.5707963267948966]
goal = [0.5, 0.4]
[[robots]]
pose = [-0.4, -0.1, -1.5707963267948966]
goal = [-0.5, 0.4]
"#;

/// The robots' poses the clients must see.
const POSES: [[f64; 3]; 2] = [[0.3, 0.2, FRAC_PI_2], [-0.4, -0.1, -FRAC_PI_2]];

struct VirtualLab {
    child: Child,
    lab: Lab,
}

impl Drop for VirtualLab {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A virtual lab on free loopback ports, optionally streaming to a multicast group.
fn virtual_lab(dir: &Path, multicast: bool) -> VirtualLab {
    let sc_path = dir.join("oracles.toml");
    std::fs::write(&sc_path, SCENARIO).unwrap();
    let sc = protocol::scenario::parse("oracles.toml", SCENARIO).unwrap();
    let mut lab = Lab::loopback(&sc, 0);
    lab.mocap.server.set_port(free_port());
    for r in &mut lab.robots {
        r.link = bridge::lab::Link::Wifi(format!("127.0.0.1:{}", free_port()).parse().unwrap());
    }
    if multicast {
        lab.mocap.multicast = Some(format!("239.255.42.99:{}", free_port()).parse().unwrap());
    }
    let lab_path = dir.join(if multicast { "lab-mc.toml" } else { "lab.toml" });
    std::fs::write(&lab_path, lab.to_toml()).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_pushswarm"))
        .args(["simulator", "--virtual-lab", "--for-s", "120", "--scenario"])
        .arg(&sc_path)
        .arg("--lab")
        .arg(&lab_path)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(500));
    VirtualLab { child, lab }
}

fn oracle(script: &str, args: &[String], env: &[(&str, &str)]) -> serde_json::Value {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/oracles");
    let out = Command::new(python())
        .arg(dir.join(script))
        .args(args)
        .envs(env.iter().copied())
        .current_dir(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{script} {args:?}: {}\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let line =
        stdout.lines().rev().find(|l| l.starts_with('{')).unwrap_or_else(|| panic!("no JSON from {script}: {stdout}"));
    // The first JSON value of the line: a client's thread may print after it.
    serde_json::Deserializer::from_str(line)
        .into_iter::<serde_json::Value>()
        .next()
        .and_then(Result::ok)
        .unwrap_or_else(|| panic!("no JSON value in {line:?} from {script}"))
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap()
}

/// Checks a client's rigid bodies against the scenario's robots in Motive's Y-up axes:
/// position (x, 0, −y), a turn θ about +Y as the quaternion (0, sin θ/2, 0, cos θ/2).
fn check_bodies(got: &serde_json::Value, client: &str) {
    let bodies = got["bodies"].as_array().unwrap_or_else(|| panic!("{client}: {got}"));
    for (i, pose) in POSES.iter().enumerate() {
        let id = i as i64 + 1;
        let b = bodies
            .iter()
            .find(|b| b["id"].as_i64() == Some(id))
            .unwrap_or_else(|| panic!("{client}: no body {id}: {got}"));
        let (p, q) = (&b["pos"], &b["rot"]);
        let want_p = [pose[0], 0.0, -pose[1]];
        for k in 0..3 {
            assert!((f(&p[k]) - want_p[k]).abs() < 2e-3, "{client}: body {id} position {p} vs {want_p:?}");
        }
        let (s, c) = (0.5 * pose[2]).sin_cos();
        let want_q = [0.0, s, 0.0, c];
        let sign = if f(&q[3]) * c < 0.0 { -1.0 } else { 1.0 };
        for k in 0..4 {
            assert!((sign * f(&q[k]) - want_q[k]).abs() < 2e-3, "{client}: body {id} quaternion {q} vs {want_q:?}");
        }
        assert_eq!(b["tracked"], serde_json::Value::Bool(true), "{client}: body {id}");
    }
}

#[test]
fn pypi_natnet_clients_receive_our_rigid_bodies() {
    let tmp = tempfile::tempdir().unwrap();
    let vl = virtual_lab(tmp.path(), false);
    let port = vl.lab.mocap.server.port().to_string();
    for client in ["natnet", "natnetsdk", "new"] {
        let got = oracle("natnet_clients.py", &[client.into(), port.clone()], &[("BODIES", "2")]);
        check_bodies(&got, client);
        if client == "new" {
            // Its own Euler angles: pitch = asin(2(wy − xz)), our heading at ±90°.
            for (i, pose) in POSES.iter().enumerate() {
                let b = &got["bodies"][i];
                assert!((f(&b["pitch"]) - pose[2]).abs() < 1e-2, "new-natnet-client pitch: {b}");
            }
        }
    }
    let mc = virtual_lab(tmp.path(), true);
    let (server, group) = (mc.lab.mocap.server.port().to_string(), mc.lab.mocap.multicast.unwrap());
    let got =
        oracle("natnet_clients.py", &["natnet".into(), server, group.ip().to_string(), group.port().to_string()], &[]);
    check_bodies(&got, "natnet (multicast)");
}

#[test]
fn libmotioncapture_receives_multicast_and_no_unicast_frames_as_against_motive() {
    let tmp = tempfile::tempdir().unwrap();
    let mc = virtual_lab(tmp.path(), true);
    let got = oracle("libmotioncapture_client.py", &[mc.lab.mocap.server.port().to_string(), "10".into()], &[]);
    assert_eq!(got["frames"], 1, "{got}");
    // Its bodies by MODELDEF name, in Motive's Y-up axes: (x, 0, −y), a turn about +Y.
    let bodies: Vec<serde_json::Value> = got["bodies"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|b| {
            b["name"].as_str()?.strip_prefix("epuck_")?.parse::<i64>().ok().map(|i| {
                let mut b = b.clone();
                b["id"] = (i + 1).into();
                b["tracked"] = true.into();
                b
            })
        })
        .collect();
    check_bodies(&serde_json::json!({ "bodies": bodies }), "libmotioncapture (multicast)");
    drop(mc);
    let uni = virtual_lab(tmp.path(), false);
    let got = oracle("libmotioncapture_client.py", &[uni.lab.mocap.server.port().to_string(), "3".into()], &[]);
    assert_eq!((got["connected"].clone(), got["frames"].clone()), (true.into(), 0.into()), "{got}");
}

#[test]
fn unifr_api_epuck_drives_a_virtual_robot_and_reads_its_sensors() {
    let tmp = tempfile::tempdir().unwrap();
    let vl = virtual_lab(tmp.path(), false);
    let bridge::lab::Link::Wifi(robot0) = vl.lab.robots[0].link.clone() else { unreachable!() };
    let got = oracle("unifr_epuck.py", &["127.0.0.1".into(), robot0.port().to_string()], &[]);
    // set_speed(2, −2) is 212 / −212 steps/s: the step counters advance by that, at the
    // virtual lab's tick (20 ms) and the client's pace.
    let (dt, l0, r0) = (f(&got["seconds"]), f(&got["start_steps"][0]), f(&got["start_steps"][1]));
    let (dl, dr) = (f(&got["steps"][0]) - l0, f(&got["steps"][1]) - r0);
    let want = 212.0 * dt;
    assert!((dl - want).abs() < 0.1 * want + 10.0, "left steps {dl} in {dt} s, want ≈ {want}: {got}");
    assert!((dr + want).abs() < 0.1 * want + 10.0, "right steps {dr}: {got}");
    let full = bridge::epuck2::Sensors::battery_raw_of(simulator::virtual_lab::FULL_BATTERY_V);
    assert_eq!(got["battery"], full, "{got}");
    assert_eq!(got["tof"], 2000, "{got}");
    assert_eq!(got["prox"], serde_json::json!([12, 12, 12, 12, 12, 12, 12, 12]), "{got}");
    // The plant's robot turned, as NatNet shows it again (natnet 0.3.0): left wheel
    // forwards, right backwards at 212 steps/s is ω = −2·(212·2π/1000)·r / L ≈ −1.03 rad/s
    // (r = 20.5 mm, L = 53 mm), less what the tyres slip.
    let port = vl.lab.mocap.server.port().to_string();
    let after = oracle("natnet_clients.py", &["natnet".into(), port], &[]);
    let b = after["bodies"].as_array().unwrap().iter().find(|b| b["id"] == 1).unwrap().clone();
    let (qy, qw) = (f(&b["rot"][1]), f(&b["rot"][3]));
    let heading = 2.0 * qy.atan2(qw);
    let turned = (heading - FRAC_PI_2 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let omega = 2.0 * (212.0 * std::f64::consts::TAU / 1000.0) * 0.0205 / 0.053;
    assert!(
        turned < -0.5 * omega * dt && turned > -1.3 * omega * dt,
        "turned {turned:.3} rad in {dt:.2} s (ω ≈ {omega:.2})"
    );
}
