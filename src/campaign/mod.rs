//! `pushswarm campaign`: a list of scenarios × seeds, run up to `--jobs` at a time, into
//! `results.csv`, a box plot of the time to reach every target (thesis Fig. 4.8), a
//! console table and `report.html`. Runs here; [`csv`] writes results.csv and
//! timing.csv, [`tables`] the Markdown tables, [`plot`] the box plot, [`report`] the
//! report.

mod ch3;
mod csv;
pub mod hypothesis;
mod plot;
pub mod report;
mod tables;

pub use plot::box_plot;
pub use tables::{size_table, table, table_2_1, track_table, THESIS_TABLE_2_1};

use crate::launcher::{self, RunOptions, RunOutcome, Transport};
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

/// The folder of one run of a campaign, inside the campaign's: `<scenario>-s<seed>`.
pub(crate) fn run_dir(scenario: &str, seed: u64) -> String {
    format!("{scenario}-s{seed}")
}

/// Checks a campaign's input before anything runs: the file and every scenario it names.
pub fn check(path: &Path) -> Result<(), String> {
    let c = load(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    for s in &c.scenarios {
        protocol::scenario::load(&base.join(s)).map_err(|e| e.to_string())?;
    }
    Ok(())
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
            let dir = out.join(run_dir(&sc.name, seed));
            let outcome = std::fs::read(dir.join("summary.json"))
                .map_err(|_| "not run".to_string())
                .and_then(|b| serde_json::from_slice(&b).map_err(|e| format!("bad summary.json: {e}")))
                .map(|summary| RunOutcome { summary, out_dir: dir.clone(), stats: None, aborted: false });
            rows.push(Row { scenario: sc.name.clone(), robots: sc.robots.len(), seed, outcome });
        }
    }
    write_outputs(out, &c.name, path, &rows)?;
    Ok(rows)
}

/// Runs every (scenario, seed) pair, `jobs` at a time, over `transport` (the campaign
/// file's `multi_process` applies to Zenoh runs).
pub async fn run(path: &Path, out: &Path, jobs: usize, transport: Transport) -> Result<Vec<Row>, String> {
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
    // Ctrl-C: the runs under way stop (each hears the signal itself and writes what it
    // has), no new run starts, and the outputs are written for what ran.
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let signals = crate::roles::on_stop_signal({
        let stop = stop.clone();
        move || stop.store(true, std::sync::atomic::Ordering::Relaxed)
    });
    let total = plan.len();
    let mut handles = Vec::new();
    for (i, (p, name, robots, seed)) in plan.into_iter().enumerate() {
        let permits = permits.clone();
        let dir = out.join(run_dir(&name, seed));
        let multi = c.multi_process;
        let stop = stop.clone();
        handles.push(tokio::spawn(async move {
            let _permit = permits.acquire_owned().await.expect("semaphore");
            if stop.load(std::sync::atomic::Ordering::Relaxed) {
                return Row { scenario: name, robots, seed, outcome: Err(NOT_RUN_INTERRUPTED.into()) };
            }
            let o = launcher::run(RunOptions {
                scenario: p,
                out: Some(dir),
                seed: Some(seed),
                in_process: !multi,
                transport,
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
    drop(signals);
    write_outputs(out, &c.name, path, &rows)?;
    Ok(rows)
}

/// The outcome of a run a Ctrl-C kept from starting.
const NOT_RUN_INTERRUPTED: &str = "not run: the campaign was interrupted";

/// The campaign was stopped by the user: a run interrupted, or one not started for it.
pub fn interrupted(rows: &[Row]) -> bool {
    rows.iter().any(|r| match &r.outcome {
        Ok(o) => o.summary.interrupted,
        Err(e) => e == NOT_RUN_INTERRUPTED,
    })
}

/// results.csv, the box plot, and the tables that apply: Table 2.1 (single-robot
/// pushing) and the times by swarm size (swarm campaigns).
fn write_outputs(out: &Path, name: &str, file: &Path, rows: &[Row]) -> Result<(), String> {
    csv::results(&out.join("results.csv"), rows)?;
    csv::timing(&out.join("timing.csv"), rows)?;
    box_plot(&out.join("times.svg"), name, rows).map_err(|e| format!("box plot: {e}"))?;
    if let Some(drawn) = ch3::delta_plot(&out.join("ch3-delta.svg"), rows) {
        drawn?;
    }
    let tables = [
        ("table-2-1.md", table_2_1(rows)),
        ("by-size.md", size_table(rows)),
        ("ch3-tables.md", ch3::tables(rows)),
        ("track.md", track_table(rows)),
    ];
    for (table, t) in tables {
        if let Some(t) = t {
            std::fs::write(out.join(table), t).map_err(|e| format!("cannot write {table}: {e}"))?;
        }
    }
    report::write(out, name, Some(file), rows)
}

/// A finished run of `scenario` (seed 1) with these figures, for the tables' tests.
#[cfg(test)]
pub(crate) fn test_row(
    scenario: &str,
    robots: usize,
    success: bool,
    sim_time_s: f64,
    metrics: protocol::Metrics,
) -> Row {
    let summary = protocol::RunSummary {
        interrupted: false,
        scenario: scenario.into(),
        seed: 1,
        success,
        reason: String::new(),
        sim_time_s,
        wall_time_s: 1.0,
        ticks: 1,
        robots: robots as u32,
        processes: Some(1),
        aborted: false,
        targets: Vec::new(),
        metrics,
        run: String::new(),
        agent_events: Vec::new(),
        rejected_by_reason: Default::default(),
    };
    let outcome = Ok(RunOutcome { summary, out_dir: PathBuf::new(), stats: None, aborted: false });
    Row { scenario: scenario.into(), robots, seed: 1, outcome }
}

pub(crate) fn metric(o: &RunOutcome, k: &str) -> Option<f64> {
    o.summary.metrics.get(k)
}

/// Default output folder of a campaign.
pub fn default_out(path: &Path) -> PathBuf {
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("campaign");
    PathBuf::from("runs").join(format!("campaign-{stem}"))
}
