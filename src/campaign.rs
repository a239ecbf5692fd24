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
            plan.push((p.clone(), sc.name.clone(), seed));
        }
    }
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let permits = Arc::new(tokio::sync::Semaphore::new(jobs.max(1)));
    let total = plan.len();
    let mut handles = Vec::new();
    for (i, (p, name, seed)) in plan.into_iter().enumerate() {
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
            Row { scenario: name, seed, outcome: o }
        }));
    }
    let mut rows = Vec::with_capacity(handles.len());
    for h in handles {
        rows.push(h.await.map_err(|e| e.to_string())?);
    }
    write_csv(&out.join("results.csv"), &rows)?;
    box_plot(&out.join("times.svg"), &c.name, &rows).map_err(|e| format!("box plot: {e}"))?;
    Ok(rows)
}

fn metric(o: &RunOutcome, k: &str) -> Option<f64> {
    o.summary.metrics.get(k).and_then(|v| v.as_f64())
}

fn write_csv(path: &Path, rows: &[Row]) -> Result<(), String> {
    let targets =
        rows.iter().filter_map(|r| r.outcome.as_ref().ok()).map(|o| o.summary.targets.len()).max().unwrap_or(0);
    let mut s =
        String::from("scenario,seed,success,reason,sim_time_s,wall_time_s,total_time_s,delta_s,consensus_error_mean_m");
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
                    "{},{},{},\"{}\",{:.3},{:.3},{},{},{}",
                    r.scenario,
                    r.seed,
                    m.success,
                    m.reason.replace('"', "'"),
                    m.sim_time_s,
                    m.wall_time_s,
                    f(metric(o, "total_time_s")),
                    f(metric(o, "delta_s")),
                    f(metric(o, "consensus_error_mean_m"))
                );
                for i in 0..targets {
                    s += &format!(",{}", f(m.targets.get(i).and_then(|t| t.reached_at_s)));
                }
            }
            Err(e) => s += &format!("{},{},false,\"error: {}\",,,,,", r.scenario, r.seed, e.replace('"', "'")),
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

/// The console table: per scenario, successes and the median time to every target.
pub fn table(rows: &[Row]) -> String {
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
        let med = |mut v: Vec<f64>| {
            if v.is_empty() {
                "–".to_string()
            } else {
                v.sort_by(f64::total_cmp);
                format!("{:.1}", v[v.len() / 2])
            }
        };
        let times = ok.iter().filter_map(|o| metric(o, "total_time_s")).collect();
        let deltas = ok.iter().filter_map(|o| metric(o, "delta_s")).collect();
        t += &format!("| {n} | {} | {} | {} | {} |\n", mine.len(), ok.len(), med(times), med(deltas));
    }
    t
}

/// Default output folder of a campaign.
pub fn default_out(path: &Path) -> PathBuf {
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("campaign");
    PathBuf::from("runs").join(format!("campaign-{stem}"))
}
