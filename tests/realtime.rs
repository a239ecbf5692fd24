//! `--realtime`: ticks paced by the wall clock.

use std::process::Command;
use std::time::Instant;

#[test]
fn a_realtime_run_keeps_to_the_wall_clock() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("short.toml");
    std::fs::write(
        &p,
        "name = \"short\"\n[time]\nlimit_s = 10.0\n[arena]\nx = [-1.0, 1.0]\ny = [-1.0, 1.0]\n[task]\nmode = \"goto\"\n[[robots]]\npose = [0.0, 0.0, 0.0]\ngoal = [0.15, 0.0]\n",
    )
    .unwrap();
    let out = tmp.path().join("out");
    let start = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_pushswarm"))
        .args(["run", p.to_str().unwrap(), "--out", out.to_str().unwrap(), "--realtime"])
        .output()
        .unwrap();
    let wall = start.elapsed().as_secs_f64();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let sim = s["sim_time_s"].as_f64().unwrap();
    let rtf = s["metrics"]["simulator"]["real_time_factor"].as_f64().unwrap();
    assert!(sim > 1.0, "the drive takes over a second: {sim}");
    assert!((0.8..1.05).contains(&rtf), "real-time factor {rtf}");
    assert!(wall >= sim, "wall {wall} s < simulated {sim} s");
}
