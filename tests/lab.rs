//! The lab, rehearsed end to end (issue 14): the simulator serves the scenario as a
//! virtual lab (virtual e-puck2s over TCP, a NatNet 4.1 server), `pushswarm bridge` runs
//! in front of it, and the coordinator and agents run in real time, one process each,
//! through a Zenoh router, exactly as in a lab with real robots.
//!
//! - a chapter-4 swarm at real scale (5 e-pucks, the 327 g square) and the chapter-2
//!   push of scenario 1 succeed through `pushswarm run --virtual-lab`, and the virtual
//!   lab times each NatNet frame to the wheel command that answers it;
//! - `pushswarm run --lab FILE` (the real-lab path: the bridge only) against a virtual
//!   lab started by hand that streams multicast with Motive's Z-up axes.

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

fn virtual_lab_run(scenario: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let (status, text) = run(&["--virtual-lab"], &root().join(scenario), &out);
    assert!(status.success(), "{scenario}: {status}\n{text}");
    let summary = json(out.join("summary.json"));
    assert_eq!(summary["success"], true, "{summary}");
    let report = json(out.join("virtual_lab.json"));
    let samples = report["latency_samples"].as_u64().unwrap();
    let frames = report["frames"].as_u64().unwrap();
    // Nearly every frame of the run is answered by a command (the agents act on each).
    assert!(samples as f64 > 0.8 * summary["sim_time_s"].as_f64().unwrap() / 0.1, "{report}");
    assert!(frames > 0 && report["bad_packets"] == 0, "{report}");
    let (med, p99) = (report["latency_median_ms"].as_f64().unwrap(), report["latency_p99_ms"].as_f64().unwrap());
    assert!(med > 0.0 && med <= p99 && p99 < 100.0, "latency median {med} ms, p99 {p99} ms");
    assert!(text.contains("NatNet frame -> wheel command"), "{text}");
    // The bridge's frames are what the recorder kept.
    assert!(std::fs::metadata(out.join("run.mcap")).unwrap().len() > 10_000);
}

#[test]
fn a_real_scale_swarm_pushes_through_the_virtual_lab() {
    virtual_lab_run("scenarios/lab/ch4-real-short.toml");
}

#[test]
fn a_single_robot_push_succeeds_through_the_virtual_lab() {
    virtual_lab_run("scenarios/thesis/ch2-s1.toml");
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
