//! examples/python/watch_frames.py, the eclipse-zenoh example in docs/lab.md, watches a
//! real run (issue 14, item 7): it connects to the run's router, decodes the JSON frames
//! and prints every robot's pose; the poses it prints are the scenario's robot where it
//! starts and then moving.

use std::path::Path;
use std::process::{Command, Stdio};

#[test]
fn the_python_example_prints_each_robots_pose_from_a_live_run() {
    let python = std::env::var_os("PUSHSWARM_ORACLE_PYTHON")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("target/lab-venv/bin/python"));
    assert!(python.exists(), "{} not found: run scripts/test (it installs eclipse-zenoh)", python.display());
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().unwrap();
    let endpoint = pushswarm::launcher::free_loopback_endpoint().unwrap();
    let mut run = Command::new(env!("CARGO_BIN_EXE_pushswarm"))
        .args(["run", "--realtime", "--run", "pyexample", "--listen", &endpoint, "--out"])
        .arg(tmp.path().join("run"))
        .arg(root.join("scenarios/goto-1.toml"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let out = Command::new(&python)
        .arg(root.join("examples/python/watch_frames.py"))
        .args(["--run", "pyexample", "--connect", &endpoint, "--frames", "40"])
        .output()
        .unwrap();
    let _ = run.kill();
    let _ = run.wait();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}\n{text}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    let poses: Vec<(f64, f64)> = text
        .lines()
        .filter(|l| l.contains("robot  0"))
        .map(|l| {
            let num =
                |key: &str| l.split(key).nth(1).unwrap().split_whitespace().next().unwrap().parse::<f64>().unwrap();
            (num("x = "), num("y = "))
        })
        .collect();
    assert_eq!(poses.len(), 40, "{text}");
    // goto-1: robot 0 starts at (-0.5, -0.3) and drives towards (0.5, 0.4).
    let (first, last) = (poses[0], poses[39]);
    assert!((first.0 + 0.5).abs() < 0.1 && (first.1 + 0.3).abs() < 0.1, "first pose {first:?}");
    assert!(last.0 > first.0 && last.1 > first.1, "the robot moves towards its goal: {first:?} -> {last:?}");
}
