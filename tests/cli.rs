//! The command line's contract (README: exit codes): every exit code from the binary as a
//! user meets it: 0 a task done, 1 a task failed, 2 bad input, 3 a run that could not be
//! carried out, 130 Ctrl-C with the outputs written; shell completions.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_pushswarm")
}

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(name)
}

fn code(args: &[&str]) -> (i32, String) {
    let o = Command::new(exe()).args(args).output().unwrap();
    (o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn success_is_0_and_a_failed_task_is_1() {
    let tmp = tempfile::tempdir().unwrap();
    let ok = tmp.path().join("ok");
    let (c, err) =
        code(&["run", scenario("goto-1.toml").to_str().unwrap(), "--transport", "none", "--out", ok.to_str().unwrap()]);
    assert_eq!(c, 0, "{err}");
    assert_eq!(summary(&ok)["success"], true);
    // The same robot with a second to reach a goal 0.5 m away: the task fails.
    let text = std::fs::read_to_string(scenario("goto-1.toml")).unwrap();
    let short = tmp.path().join("short.toml");
    std::fs::write(&short, text.replace("limit_s = 30", "limit_s = 1.0")).unwrap();
    let failed = tmp.path().join("failed");
    let (c, err) = code(&["run", short.to_str().unwrap(), "--transport", "none", "--out", failed.to_str().unwrap()]);
    assert_eq!(c, 1, "{err}");
    assert_eq!(summary(&failed)["success"], false);
    assert!(summary(&failed).get("interrupted").is_none(), "a run that ended on its own is not interrupted");
}

#[test]
fn bad_input_is_2_and_runs_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    for args in [
        vec!["run", "missing.toml", "--out", out.to_str().unwrap()],
        vec!["run", "--no-such-flag"],
        vec!["campaign", "missing-campaign.toml"],
        vec!["run", scenario("goto-1.toml").to_str().unwrap(), "--transport", "none", "--realtime"],
        vec!["run", scenario("goto-1.toml").to_str().unwrap(), "--foxglove", "no-port"],
        vec!["agent", "--id", "0", "--run", "a/b"],
    ] {
        let (c, err) = code(&args);
        assert_eq!(c, 2, "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    assert!(!out.join("summary.json").exists(), "bad input runs nothing");
}

#[test]
fn a_run_that_cannot_be_carried_out_is_3() {
    let tmp = tempfile::tempdir().unwrap();
    // The router's port is taken: not the input's fault, and nothing to run on.
    let held = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let endpoint = format!("tcp/{}", held.local_addr().unwrap());
    let (c, err) = code(&[
        "run",
        scenario("goto-1.toml").to_str().unwrap(),
        "--listen",
        &endpoint,
        "--out",
        tmp.path().join("out").to_str().unwrap(),
    ]);
    assert_eq!(c, 3, "{err}");
    assert!(err.contains("Address already in use"), "{err}");
    // A role process with no router to reach: it gives up with 3 after
    // ROUTER_PATIENCE (30 s), not a hang.
    let dead = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap();
    let start = Instant::now();
    let (c, err) = code(&["agent", "--id", "0", "--run", "nobody", "--connect", &format!("tcp/{dead}")]);
    assert_eq!(c, 3, "{err}");
    assert!(start.elapsed() < Duration::from_secs(120));
}

/// Starts `pushswarm run` with `args`, waits until its outputs have frames in them, sends
/// SIGINT and returns the exit code.
fn interrupt(args: &[&str], out: &Path) -> i32 {
    let mut child = Command::new(exe()).args(args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let mcap = out.join("run.mcap");
    let deadline = Instant::now() + Duration::from_secs(60);
    // The recording grows once frames flow (it is flushed every second).
    while std::fs::metadata(&mcap).map_or(0, |m| m.len()) < 20_000 {
        assert!(Instant::now() < deadline, "the run did not get going");
        std::thread::sleep(Duration::from_millis(100));
    }
    let ok = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success();
    assert!(ok);
    let start = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s.code().unwrap_or(-1);
        }
        assert!(start.elapsed() < Duration::from_secs(30), "the run did not stop on Ctrl-C");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn ctrl_c_is_130_writes_the_outputs_and_stops_every_process() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = scenario("thesis/ch4-ellipse-20.toml");
    // One process per robot: the launcher stops its roles; none is left over.
    let out = tmp.path().join("multi");
    let run = format!("cli-interrupt-{}", std::process::id());
    let c = interrupt(&["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap(), "--run", &run], &out);
    assert_eq!(c, 130);
    let s = summary(&out);
    assert_eq!((s["interrupted"].as_bool(), s["success"].as_bool()), (Some(true), Some(false)), "{s}");
    assert!(s["reason"].as_str().unwrap().contains("interrupted by the user"), "{s}");
    assert!(s["ticks"].as_u64().unwrap() > 0);
    // The coordinator's summary so far: every target, and the metrics of the moment.
    assert_eq!(s["targets"].as_array().map(Vec::len), Some(6), "{s}");
    assert!(s["metrics"]["targets_reached"].is_u64(), "{s}");
    let frames = pushswarm::recorder::read_topic(&out.join("run.mcap"), "/frame").unwrap();
    assert!(!frames.is_empty(), "run.mcap is complete and holds the frames so far");
    assert!(out.join("trajectories.svg").exists());
    let left = Command::new("pgrep").args(["-f", &run]).output().unwrap();
    assert!(left.stdout.is_empty(), "role processes left: {}", String::from_utf8_lossy(&left.stdout));

    // Without a transport: the same contract.
    let out = tmp.path().join("none");
    let c = interrupt(&["run", sc.to_str().unwrap(), "--transport", "none", "--out", out.to_str().unwrap()], &out);
    assert_eq!(c, 130);
    assert_eq!(summary(&out)["interrupted"], true);
}

#[test]
fn completions_are_scripts_for_the_shell() {
    for (shell, want) in [("bash", "_pushswarm()"), ("zsh", "#compdef pushswarm"), ("fish", "complete -c pushswarm -n")]
    {
        let o = Command::new(exe()).args(["completions", shell]).output().unwrap();
        assert!(o.status.success());
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains(want), "{shell}: no {want:?}");
        assert!(text.contains("campaign") && text.contains("transport"), "{shell}: subcommands and flags");
    }
    assert_eq!(code(&["completions", "tcsh"]).0, 2, "an unknown shell is bad input");
}
