//! `pushswarm campaign`: a list of scenarios × seeds, run up to `--jobs` at a time, into
//! `results.csv`, a box plot of the time to reach every target (thesis Fig. 4.8) and a
//! console table.

use crate::launcher::{self, RunOptions, RunOutcome};
use plotters::prelude::*;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The campaign file (TOML); scenario paths are relative to it.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignFile {
    pub name: String,
    pub seeds: Vec<u64>,
    pub scenarios: Vec<String>,
    /// One OS process per robot in every run (default: every run in one process).
    #[serde(default)]
    pub multi_process: bool,
}

/// One run of the campaign.
#[derive(Debug, Clone)]
pub struct Row {
    pub scenario: String,
    /// Robots in the scenario (the swarm size of a chapter-4 run).
    pub robots: usize,
    pub seed: u64,
    pub outcome: Result<RunOutcome, String>,
}

pub fn load(path: &Path) -> Result<CampaignFile, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let c: CampaignFile = toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    if c.seeds.is_empty() || c.scenarios.is_empty() {
        return Err(format!("{}: a campaign needs seeds and scenarios", path.display()));
    }
    Ok(c)
}

/// Rebuilds results.csv, the box plot and the tables from the run folders already in
/// `out` (an interrupted campaign, or new plots): a (scenario, seed) without a
/// summary.json counts as not run.
pub fn report(path: &Path, out: &Path) -> Result<Vec<Row>, String> {
    let c = load(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut rows = Vec::new();
    for s in &c.scenarios {
        let sc = protocol::scenario::load(&base.join(s)).map_err(|e| e.to_string())?;
        for &seed in &c.seeds {
            let dir = out.join(format!("{}-s{seed}", sc.name));
            let outcome = std::fs::read(dir.join("summary.json"))
                .map_err(|_| "not run".to_string())
                .and_then(|b| serde_json::from_slice(&b).map_err(|e| format!("bad summary.json: {e}")))
                .map(|summary| RunOutcome { summary, out_dir: dir.clone(), stats: None });
            rows.push(Row { scenario: sc.name.clone(), robots: sc.robots.len(), seed, outcome });
        }
    }
    write_outputs(out, &c.name, &rows)?;
    Ok(rows)
}

/// Runs every (scenario, seed) pair, `jobs` at a time.
pub async fn run(path: &Path, out: &Path, jobs: usize) -> Result<Vec<Row>, String> {
    let c = load(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut plan = Vec::new();
    for s in &c.scenarios {
        let p = base.join(s);
        // Fail fast on a bad scenario, before hours of runs.
        let sc = protocol::scenario::load(&p).map_err(|e| e.to_string())?;
        for &seed in &c.seeds {
            plan.push((p.clone(), sc.name.clone(), sc.robots.len(), seed));
        }
    }
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let permits = Arc::new(tokio::sync::Semaphore::new(jobs.max(1)));
    let total = plan.len();
    let mut handles = Vec::new();
    for (i, (p, name, robots, seed)) in plan.into_iter().enumerate() {
        let permits = permits.clone();
        let dir = out.join(format!("{name}-s{seed}"));
        let multi = c.multi_process;
        handles.push(tokio::spawn(async move {
            let _permit = permits.acquire_owned().await.expect("semaphore");
            let o = launcher::run(RunOptions {
                scenario: p,
                out: Some(dir),
                seed: Some(seed),
                in_process: !multi,
                ..Default::default()
            })
            .await
            .map_err(|e| e.to_string());
            match &o {
                Ok(o) => eprintln!(
                    "[{}/{total}] {name} seed {seed}: {} in {:.0} s simulated ({:.0} s wall)",
                    i + 1,
                    if o.summary.success { "success" } else { "FAILURE" },
                    o.summary.sim_time_s,
                    o.summary.wall_time_s
                ),
                Err(e) => eprintln!("[{}/{total}] {name} seed {seed}: error {e}", i + 1),
            }
            Row { scenario: name, robots, seed, outcome: o }
        }));
    }
    let mut rows = Vec::with_capacity(handles.len());
    for h in handles {
        rows.push(h.await.map_err(|e| e.to_string())?);
    }
    write_outputs(out, &c.name, &rows)?;
    Ok(rows)
}

/// results.csv, the box plot, and the tables that apply: Table 2.1 (single-robot
/// pushing) and the times by swarm size (swarm campaigns).
fn write_outputs(out: &Path, name: &str, rows: &[Row]) -> Result<(), String> {
    write_csv(&out.join("results.csv"), rows)?;
    box_plot(&out.join("times.svg"), name, rows).map_err(|e| format!("box plot: {e}"))?;
    let tables = [("table-2-1.md", table_2_1(rows)), ("by-size.md", size_table(rows))];
    for (file, t) in tables {
        if let Some(t) = t {
            std::fs::write(out.join(file), t).map_err(|e| format!("cannot write {file}: {e}"))?;
        }
    }
    Ok(())
}

/// Single-robot pushing figures written to results.csv when a run has them.
const PUSH_COLUMNS: [&str; 10] = [
    "final_position_error_m",
    "final_orientation_error_rad",
    "measured_final_position_error_m",
    "measured_final_orientation_error_rad",
    "pushes",
    "side_changes",
    "replans",
    "planning_time_s",
    "mpc_solve_median_ms",
    "mpc_solve_p99_ms",
];

/// Thesis Table 2.1: per scenario, position error avg, σ, max [m] and orientation error
/// mean, σ, max [rad] of the real-robot tests (reference values, not our results).
pub const THESIS_TABLE_2_1: [(&str, [f64; 6]); 9] = [
    ("ch2-s1", [0.0130, 0.0072, 0.0200, 0.0456, 0.0146, 0.0622]),
    ("ch2-s2", [0.0269, 0.0274, 0.0585, 0.0698, 0.0435, 0.0985]),
    ("ch2-s3", [0.0114, 0.0113, 0.0292, 0.0365, 0.0178, 0.0476]),
    ("ch2-s4", [0.0216, 0.0046, 0.0268, 0.0120, 0.0145, 0.0284]),
    ("ch2-s5", [0.0313, 0.0028, 0.0333, 0.0090, 0.0050, 0.0126]),
    ("ch2-s6", [0.0195, 0.0055, 0.0246, 0.0099, 0.0062, 0.0168]),
    ("ch2-s7", [0.0045, 0.0019, 0.0065, 0.0261, 0.0216, 0.0402]),
    ("ch2-s8", [0.0193, 0.0086, 0.0254, 0.0461, 0.0149, 0.0566]),
    ("ch2-s9", [0.0092, 0.0058, 0.0150, 0.0117, 0.0128, 0.0314]),
];

/// The middle value (the upper one of an even count), as the tables have always shown.
fn upper_median(mut v: Vec<f64>) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

fn mean_sd_max(v: &[f64]) -> [f64; 3] {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 { (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
    [m, sd, v.iter().cloned().fold(0.0, f64::max)]
}

/// Table 2.1 of our runs beside the thesis's: final position and orientation errors
/// (avg, σ, max) per scenario, over the runs that executed their plan (for summaries
/// without `plan_executed`, told by their reason).
pub fn table_2_1(rows: &[Row]) -> Option<String> {
    let mut names: Vec<&str> = Vec::new();
    for r in rows {
        let has = r.outcome.as_ref().is_ok_and(|o| metric(o, "final_position_error_m").is_some());
        if has && !names.contains(&r.scenario.as_str()) {
            names.push(&r.scenario);
        }
    }
    if names.is_empty() {
        return None;
    }
    let mut t = String::from(
        "| scenario | runs | success | position error avg / σ / max [m] | thesis | orientation error avg / σ / max [rad] | thesis | pushes / side changes / planning [s], medians |\n|---|---|---|---|---|---|---|---|\n",
    );
    let (mut all_p, mut all_o) = (Vec::new(), Vec::new());
    for n in names {
        let mine: Vec<&RunOutcome> =
            rows.iter().filter(|r| r.scenario == n).filter_map(|r| r.outcome.as_ref().ok()).collect();
        let ok = mine.iter().filter(|o| o.summary.success).count();
        // Errors over the runs that executed their plan (as the thesis's table counts the
        // tests that ran); runs whose behaviour failed are counted in `success` only.
        let executed: Vec<&&RunOutcome> = mine
            .iter()
            .filter(|o| match metric(o, "plan_executed") {
                Some(v) => v == 1.0,
                None => o.summary.reason.starts_with("plan executed") || o.summary.success,
            })
            .collect();
        let p: Vec<f64> = executed.iter().filter_map(|o| metric(o, "final_position_error_m")).collect();
        let q: Vec<f64> = executed.iter().filter_map(|o| metric(o, "final_orientation_error_rad")).collect();
        all_p.extend(&p);
        all_o.extend(&q);
        let (a, b) = (mean_sd_max(&p), mean_sd_max(&q));
        let th = THESIS_TABLE_2_1.iter().find(|(s, _)| *s == n).map(|(_, v)| *v);
        let thp = th.map_or("–".into(), |v| format!("{:.4} / {:.4} / {:.4}", v[0], v[1], v[2]));
        let tho = th.map_or("–".into(), |v| format!("{:.4} / {:.4} / {:.4}", v[3], v[4], v[5]));
        let med = |k: &str| upper_median(mine.iter().filter_map(|o| metric(o, k)).collect()).unwrap_or(f64::NAN);
        let extra = format!("{} / {} / {:.1}", med("pushes"), med("side_changes"), med("planning_time_s"));
        let three = |v: &[f64], m: [f64; 3]| {
            if v.is_empty() {
                "– (no run executed its plan)".to_string()
            } else {
                format!("{:.4} / {:.4} / {:.4}", m[0], m[1], m[2])
            }
        };
        t += &format!(
            "| {n} | {} | {ok} | {} | {thp} | {} | {tho} | {extra} |\n",
            mine.len(),
            three(&p, a),
            three(&q, b)
        );
    }
    let (a, b) = (mean_sd_max(&all_p), mean_sd_max(&all_o));
    t += &format!("| all | | | mean {:.4} | mean 0.0174 | mean {:.4} | mean 0.0296 | |\n", a[0], b[0]);
    Some(t)
}

/// The consensus error's columns (empty without `mean = "consensus"`): the mean over
/// ticks of the worst agent's error, its 99th percentile and its maximum.
const CONSENSUS_COLUMNS: [&str; 3] = ["consensus_error_mean_m", "consensus_error_p99_m", "consensus_error_max_m"];

fn metric(o: &RunOutcome, k: &str) -> Option<f64> {
    o.summary.metrics.get(k).and_then(|v| v.as_f64())
}

fn write_csv(path: &Path, rows: &[Row]) -> Result<(), String> {
    let targets =
        rows.iter().filter_map(|r| r.outcome.as_ref().ok()).map(|o| o.summary.targets.len()).max().unwrap_or(0);
    let mut s = String::from("scenario,seed,success,reason,sim_time_s,wall_time_s,total_time_s,delta_s");
    for k in CONSENSUS_COLUMNS {
        s += &format!(",{k}");
    }
    for k in PUSH_COLUMNS {
        s += &format!(",{k}");
    }
    for i in 1..=targets {
        s += &format!(",target_{i}_s");
    }
    s.push('\n');
    let f = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.3}"));
    for r in rows {
        match &r.outcome {
            Ok(o) => {
                let m = &o.summary;
                s += &format!(
                    "{},{},{},\"{}\",{:.3},{:.3},{},{}",
                    r.scenario,
                    r.seed,
                    m.success,
                    m.reason.replace('"', "'"),
                    m.sim_time_s,
                    m.wall_time_s,
                    f(metric(o, "total_time_s")),
                    f(metric(o, "delta_s")),
                );
                for k in CONSENSUS_COLUMNS {
                    s += &format!(",{}", f(metric(o, k)));
                }
                for k in PUSH_COLUMNS {
                    s += &format!(",{}", metric(o, k).map_or(String::new(), |v| format!("{v:.5}")));
                }
                for i in 0..targets {
                    s += &format!(",{}", f(m.targets.get(i).and_then(|t| t.reached_at_s)));
                }
            }
            Err(e) => {
                s += &format!("{},{},false,\"error: {}\",,,,", r.scenario, r.seed, e.replace('"', "'"));
                s += &",".repeat(CONSENSUS_COLUMNS.len() + PUSH_COLUMNS.len() + targets);
            }
        }
        s.push('\n');
    }
    std::fs::write(path, s).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn quartiles(v: &mut [f64]) -> [f64; 5] {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let x = p * (v.len() - 1) as f64;
        let (i, f) = (x.floor() as usize, x.fract());
        v[i] + (v[(i + 1).min(v.len() - 1)] - v[i]) * f
    };
    [v[0], q(0.25), q(0.5), q(0.75), v[v.len() - 1]]
}

/// Box plot of the time to reach every target per scenario; failed runs drawn as red
/// crosses at their time limit.
pub fn box_plot(path: &Path, title: &str, rows: &[Row]) -> Result<(), Box<dyn std::error::Error>> {
    let mut names: Vec<String> = Vec::new();
    for r in rows {
        if !names.contains(&r.scenario) {
            names.push(r.scenario.clone());
        }
    }
    let time = |o: &RunOutcome| metric(o, "total_time_s").unwrap_or(o.summary.sim_time_s);
    let ymax = rows.iter().filter_map(|r| r.outcome.as_ref().ok()).map(time).fold(1.0, f64::max) * 1.1;
    let width = (120 + 70 * names.len() as u32).max(500);
    let root = SVGBackend::new(path, (width, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let labels = names.clone();
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{title}: time to reach every target"), ("sans-serif", 18))
        .margin(15)
        .x_label_area_size(110)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.5f64..(names.len() as f64 - 0.5), 0.0..ymax)?;
    chart
        .configure_mesh()
        .x_labels(names.len())
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .x_label_style(("sans-serif", 11).into_font().transform(FontTransform::Rotate90))
        .y_desc("time [s]")
        .draw()?;
    for (i, n) in names.iter().enumerate() {
        let x = i as f64;
        let mut ok: Vec<f64> = rows
            .iter()
            .filter(|r| &r.scenario == n)
            .filter_map(|r| r.outcome.as_ref().ok())
            .filter(|o| o.summary.success)
            .map(time)
            .collect();
        let failed: Vec<f64> = rows
            .iter()
            .filter(|r| &r.scenario == n)
            .filter_map(|r| r.outcome.as_ref().ok())
            .filter(|o| !o.summary.success)
            .map(time)
            .collect();
        if !ok.is_empty() {
            let pts = ok.clone();
            let [lo, q1, med, q3, hi] = quartiles(&mut ok);
            let blue = RGBColor(40, 90, 200);
            chart
                .draw_series(std::iter::once(Rectangle::new([(x - 0.3, q1), (x + 0.3, q3)], blue.mix(0.3).filled())))?;
            chart.draw_series(std::iter::once(Rectangle::new([(x - 0.3, q1), (x + 0.3, q3)], blue.stroke_width(1))))?;
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x - 0.3, med), (x + 0.3, med)],
                blue.stroke_width(3),
            )))?;
            chart.draw_series(std::iter::once(PathElement::new(vec![(x, lo), (x, q1)], blue.stroke_width(1))))?;
            chart.draw_series(std::iter::once(PathElement::new(vec![(x, q3), (x, hi)], blue.stroke_width(1))))?;
            chart.draw_series(pts.iter().map(|&y| Circle::new((x, y), 3, BLACK.filled())))?;
        }
        chart.draw_series(failed.iter().map(|&y| Cross::new((x, y), 6, RED.stroke_width(2))))?;
    }
    root.present()?;
    Ok(())
}

/// The console table: per scenario, successes and the median time to every target,
/// then Table 2.1 when the runs are single-robot pushing.
pub fn table(rows: &[Row]) -> String {
    let mut t = time_table(rows);
    if let Some(s) = size_table(rows) {
        t += "\n";
        t += &s;
    }
    if let Some(t21) = table_2_1(rows) {
        t += "\n";
        t += &t21;
    }
    t
}

fn time_table(rows: &[Row]) -> String {
    let mut names: Vec<&str> = Vec::new();
    for r in rows {
        if !names.contains(&r.scenario.as_str()) {
            names.push(&r.scenario);
        }
    }
    let mut t = String::from(
        "| scenario | runs | success | median time to all targets [s] | median δ [s] |\n|---|---|---|---|---|\n",
    );
    for n in names {
        let mine: Vec<&Row> = rows.iter().filter(|r| r.scenario == n).collect();
        let ok: Vec<&RunOutcome> =
            mine.iter().filter_map(|r| r.outcome.as_ref().ok()).filter(|o| o.summary.success).collect();
        let med = |v: Vec<f64>| upper_median(v).map_or("–".to_string(), |m| format!("{m:.1}"));
        let times = ok.iter().filter_map(|o| metric(o, "total_time_s")).collect();
        let deltas = ok.iter().filter_map(|o| metric(o, "delta_s")).collect();
        let done = mine.iter().filter(|r| r.outcome.is_ok()).count();
        let runs = if done == mine.len() { done.to_string() } else { format!("{done} (of {})", mine.len()) };
        t += &format!("| {n} | {runs} | {} | {} | {} |\n", ok.len(), med(times), med(deltas));
    }
    t
}

/// Swarm campaigns (thesis Fig. 4.8): the median time to every target by swarm size,
/// over every scenario of that size; a run that failed counts as slower than any
/// success, so failures raise the median rather than drop out of it. None when the
/// runs have no times or one size only.
pub fn size_table(rows: &[Row]) -> Option<String> {
    if !rows.iter().any(|r| r.outcome.as_ref().is_ok_and(|o| metric(o, "total_time_s").is_some())) {
        return None;
    }
    let mut sizes: Vec<usize> = rows.iter().map(|r| r.robots).collect();
    sizes.sort_unstable();
    sizes.dedup();
    if sizes.len() < 2 {
        return None;
    }
    let mut t = String::from("| robots | runs | success | median time to all targets [s] |\n|---|---|---|---|\n");
    for n in sizes {
        let mine: Vec<&Row> = rows.iter().filter(|r| r.robots == n).collect();
        let times: Vec<f64> = mine
            .iter()
            .map(|r| match &r.outcome {
                Ok(o) if o.summary.success => metric(o, "total_time_s").unwrap_or(f64::INFINITY),
                _ => f64::INFINITY,
            })
            .collect();
        let ok = times.iter().filter(|t| t.is_finite()).count();
        let m = median(times);
        let m = if m.is_finite() { format!("{m:.1}") } else { "– (half or more failed)".into() };
        t += &format!("| {n} | {} | {ok} | {m} |\n", mine.len());
    }
    Some(t)
}

/// The median (the mean of the middle two of an even count; infinite values sort last).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

/// Default output folder of a campaign.
pub fn default_out(path: &Path) -> PathBuf {
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("campaign");
    PathBuf::from("runs").join(format!("campaign-{stem}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(robots: usize, time: Option<f64>) -> Row {
        // As in the runs: a failed swarm run has no total time.
        let mut metrics = serde_json::Map::new();
        if let Some(t) = time {
            metrics.insert("total_time_s".into(), t.into());
        }
        let summary = protocol::RunSummary {
            scenario: format!("s-{robots}"),
            seed: 1,
            success: time.is_some(),
            reason: String::new(),
            sim_time_s: time.unwrap_or(600.0),
            wall_time_s: 1.0,
            ticks: 1,
            robots: robots as u32,
            processes: 1,
            targets: Vec::new(),
            metrics,
        };
        let outcome = Ok(RunOutcome { summary, out_dir: PathBuf::new(), stats: None });
        Row { scenario: format!("s-{robots}"), robots, seed: 1, outcome }
    }

    #[test]
    fn size_table_takes_true_medians_and_counts_failures_as_slowest() {
        let rows = vec![
            row(8, Some(200.0)),
            row(8, Some(100.0)),
            row(8, None),
            row(8, Some(150.0)),
            row(20, Some(90.0)),
            row(20, None),
            row(20, None),
            row(12, None),
        ];
        let t = size_table(&rows).expect("two sizes");
        // 8 robots: 100, 150, 200, failed → (150 + 200) / 2; 20 robots: two of three failed.
        assert!(t.contains("| 8 | 4 | 3 | 175.0 |"), "{t}");
        assert!(t.contains("| 20 | 3 | 1 | – (half or more failed) |"), "{t}");
        assert!(t.contains("| 12 | 1 | 0 | – (half or more failed) |"), "a size with no success is listed: {t}");
        assert!(size_table(&rows[..4]).is_none(), "one size: no table");
    }
}
