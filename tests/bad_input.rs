//! Bad input gets a clear error and a non-zero exit, never a panic or a hang; bad
//! messages on the bus are rejected and counted while the run goes on.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_pushswarm")
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `pushswarm run FILE` and returns (exit code, stderr).
fn run_file(path: &Path, out: &Path) -> (i32, String) {
    let o = Command::new(exe())
        .args(["run", path.to_str().unwrap(), "--out", out.to_str().unwrap(), "--in-process"])
        .output()
        .unwrap();
    (o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stderr).into_owned())
}

const BASE: &str = "name = \"bad\"\n[arena]\nx = [-1.0, 1.0]\ny = [-1.0, 1.0]\n[task]\nmode = \"goto\"\n[[robots]]\npose = [0.0, 0.0, 0.0]\ngoal = [0.5, 0.0]\n";

#[test]
fn bad_scenarios_are_named_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let (code, err) = run_file(&tmp.path().join("missing.toml"), &out);
    assert_eq!(code, 2);
    assert!(err.contains("missing.toml") && err.contains("cannot read"), "{err}");

    let cases = [
        ("field.toml", BASE.replace("x = [-1.0, 1.0]", "x = [-1.0, \"one\"]"), "field.toml:3: field `arena.x`"),
        ("zero.toml", BASE.split("[[robots]]").next().unwrap().to_string(), "no robots"),
        ("overlap.toml", format!("{BASE}[[robots]]\npose = [0.03, 0.0]\ngoal = [-0.5, 0.0]\n"), "overlaps robot 0"),
        (
            "obstacle.toml",
            format!("{BASE}[[obstacles]]\nkind = \"box\"\ncenter = [0.0, 0.05]\nsize = [0.2, 0.2]\n"),
            "inside obstacle 0",
        ),
        ("goal.toml", BASE.replace("goal = [0.5, 0.0]", "goal = [5.0, 0.0]"), "outside the arena"),
        ("unknown.toml", BASE.replace("[task]", "[task]\nspeed = 3"), "unknown field `speed`"),
    ];
    for (name, text, want) in cases {
        let p = write(tmp.path(), name, &text);
        let (code, err) = run_file(&p, &out);
        assert_eq!(code, 2, "{name}: {err}");
        assert!(err.contains(want), "{name}: expected {want:?} in {err:?}");
        assert!(!err.contains("panicked"), "{name}: {err}");
    }
}

#[test]
fn an_impossible_goto_fails_at_the_time_limit() {
    let tmp = tempfile::tempdir().unwrap();
    // The goal is behind a wall that closes the arena's right half: time runs out.
    let text = BASE.replace(
        "[task]",
        "[time]\nlimit_s = 3.0\n[[obstacles]]\nkind = \"box\"\ncenter = [0.25, 0.0]\nsize = [0.05, 2.0]\n[task]",
    );
    let p = write(tmp.path(), "blocked.toml", &text);
    let start = std::time::Instant::now();
    let (code, err) = run_file(&p, &tmp.path().join("out"));
    assert_eq!(code, 1, "task failure exits 1: {err}");
    assert!(start.elapsed() < Duration::from_secs(60));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tmp.path().join("out/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["success"], false);
    assert!(summary["reason"].as_str().unwrap().contains("time limit"));
}

#[test]
fn a_zenoh_config_file_passes_through() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/goto-1.toml");
    // A lab-style config: a setting of its own; the launcher's endpoints go on top.
    let good = write(tmp.path(), "zenoh.json5", "{ transport: { unicast: { max_links: 2 } } }");
    let o = Command::new(exe())
        .args(["run", scenario.to_str().unwrap(), "--in-process", "--out"])
        .arg(tmp.path().join("out"))
        .arg("--zenoh-config")
        .arg(&good)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bad = write(tmp.path(), "bad.json5", "{ transport: ");
    let o = Command::new(exe())
        .args(["run", scenario.to_str().unwrap(), "--in-process", "--out"])
        .arg(tmp.path().join("out2"))
        .arg("--zenoh-config")
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.json5"), "{err}");
}

#[test]
fn bad_push_scenarios_are_named_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let base =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/thesis/ch2-s1.toml")).unwrap();
    let bumper = "bumper = { kind = \"flat\", width = 0.07, offset = 0.05, thickness = 0.01 }";
    let cases = [
        ("round.toml", base.replace(bumper, "bumper = { kind = \"round\" }"), "needs a robot_model with a flat bumper"),
        ("target.toml", base.replace("target = [1.3, 0.75, 0]", "target = [0.95, 0.6, 0]"), "inside obstacle"),
        (
            "margin.toml",
            base.replace("[controller.push]\n", "[controller.push]\nlimit_margin = 0.5\n"),
            "controller.push.limit_margin",
        ),
        (
            "mismatch.toml",
            base.replace("friction_mismatch = 0.25", "friction_mismatch = 1.5"),
            "noise.friction_mismatch",
        ),
    ];
    for (name, text, want) in cases {
        assert_ne!(text, base, "{name}: the case did not change the file");
        let p = write(tmp.path(), name, &text);
        let (code, err) = run_file(&p, &out);
        assert_eq!(code, 2, "{name}: {err}");
        assert!(err.contains(want), "{name}: expected {want:?} in {err:?}");
    }
}
