//! `pushswarm bench`: the performance figures of the README, measured here and now.
//! Medians over repeats; the machine is shared and noisy, so ratios matter more than
//! absolute numbers.

use crate::launcher::{self, RunOptions};
use simulator::Plant;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A scenario text with `n` robots on a grid, for plant benchmarks.
pub fn grid_scenario(n: usize) -> String {
    let side = (n as f64).sqrt().ceil() as usize;
    let spacing = 0.12;
    let half = side as f64 * spacing / 2.0 + 0.2;
    let mut s = format!(
        "name = \"grid-{n}\"\n[arena]\nx = [{}, {}]\ny = [{}, {}]\n[task]\nmode = \"goto\"\n",
        -half, half, -half, half
    );
    for i in 0..n {
        let (r, c) = (i / side, i % side);
        let x = -half + 0.2 + spacing * (c as f64 + 0.5);
        let y = -half + 0.2 + spacing * (r as f64 + 0.5);
        s += &format!(
            "[[robots]]\npose = [{x}, {y}, {}]\ngoal = [{x}, {y}]\n",
            (i as f64 * 0.7) % std::f64::consts::TAU
        );
    }
    s
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median wall time of one plant tick (all substeps) with `n` robots driving in circles.
pub fn plant_tick_ms(n: usize, ticks: usize) -> f64 {
    let sc = protocol::scenario::parse("bench", &grid_scenario(n)).expect("bench scenario");
    let mut p = Plant::new(&sc);
    let mut t = Vec::with_capacity(ticks);
    for k in 0..ticks {
        for r in 0..n as u32 {
            let w = 2.0 + ((r as usize + k) % 7) as f64 * 0.3;
            p.set_command(r, w, 0.6 * w);
        }
        let s = Instant::now();
        p.step();
        t.push(s.elapsed().as_secs_f64() * 1e3);
    }
    median(t)
}

/// Lockstep figures of a whole run: (ticks/s, real-time factor, round trip median ms,
/// round trip p99 ms), medians over `repeats` runs.
pub async fn lockstep(
    scenario: &Path,
    in_process: bool,
    repeats: usize,
    exe: Option<PathBuf>,
    tmp: &Path,
) -> Result<[f64; 4], String> {
    let mut rows = Vec::new();
    for i in 0..repeats {
        let out = tmp.join(format!(
            "{}-{}-{i}",
            if in_process { "inproc" } else { "multiproc" },
            scenario.file_stem().and_then(|s| s.to_str()).unwrap_or("run")
        ));
        let o = launcher::run(RunOptions {
            scenario: scenario.to_path_buf(),
            out: Some(out),
            in_process,
            exe: exe.clone(),
            ..Default::default()
        })
        .await
        .map_err(|e| e.to_string())?;
        let s = o.stats.ok_or("no simulator stats")?;
        if !o.summary.success {
            return Err(format!("benchmark run failed: {}", o.summary.reason));
        }
        rows.push([s.ticks_per_s, s.real_time_factor, s.round_trip_median_ms, s.round_trip_p99_ms]);
    }
    let col = |k: usize| median(rows.iter().map(|r| r[k]).collect());
    Ok([col(0), col(1), col(2), col(3)])
}

/// Runs every benchmark and prints the README's performance table.
pub async fn all(scenarios: &Path, quick: bool) -> Result<String, String> {
    let mut out = String::from("| benchmark | median |\n|---|---|\n");
    for &(n, ticks) in &[(20usize, 200usize), (100, 100), (1000, if quick { 10 } else { 30 })] {
        let ms = plant_tick_ms(n, ticks);
        out += &format!(
            "| plant tick (10 substeps of 5 ms), {n} robots | {ms:.3} ms ({:.1} µs per robot) |\n",
            ms * 1e3 / n as f64
        );
        eprintln!("plant {n}: {ms:.3} ms");
    }
    let tmp = std::env::temp_dir().join(format!("pushswarm-bench-{}", std::process::id()));
    let goto20 = scenarios.join("goto-20.toml");
    let repeats = if quick { 1 } else { 3 };
    for in_process in [true, false] {
        let [tps, rtf, rtt, p99] = lockstep(&goto20, in_process, repeats, None, &tmp).await?;
        let how =
            if in_process { "in-process (1 OS process, 23 Zenoh sessions)" } else { "multi-process (23 OS processes)" };
        out += &format!("| goto-20 lockstep, {how}: ticks/s | {tps:.0} |\n");
        out += &format!("| goto-20 lockstep, {how}: real-time factor | {rtf:.1}x |\n");
        out += &format!("| goto-20 lockstep, {how}: frame → all 20 commands | {rtt:.2} ms (p99 {p99:.2} ms) |\n");
        eprintln!("{how}: {tps:.0} ticks/s, {rtf:.1}x, rtt {rtt:.2} ms");
    }
    let [_, _, rtt1, p991] = lockstep(&scenarios.join("goto-1.toml"), false, repeats, None, &tmp).await?;
    out += &format!("| goto-1 lockstep, multi-process: frame → command round trip (sim → router → agent → router → sim) | {rtt1:.2} ms (p99 {p991:.2} ms) |\n");
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(out)
}
