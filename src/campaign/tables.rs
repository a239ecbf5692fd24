//! The campaign's Markdown tables: times per scenario, times by swarm size, and thesis
//! Table 2.1 beside ours.

use super::{metric, Row};
use crate::launcher::RunOutcome;
use mechanics::stats::median;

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

fn mean_sd_max(v: &[f64]) -> [f64; 3] {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 { (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
    [m, sd, v.iter().cloned().fold(0.0, f64::max)]
}

/// Table 2.1 of our runs beside the thesis's: final position and orientation errors
/// (avg, σ, max) per scenario, over the runs that executed their plan (`plan_executed`).
pub fn table_2_1(rows: &[Row]) -> Option<String> {
    let mut names: Vec<&str> = Vec::new();
    for r in rows {
        let has = r.outcome.as_ref().is_ok_and(|o| o.summary.metrics.plan_executed.is_some());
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
    let all_thesis = names.iter().all(|n| THESIS_TABLE_2_1.iter().any(|(s, _)| s == n));
    for n in names {
        let mine: Vec<&RunOutcome> =
            rows.iter().filter(|r| r.scenario == n).filter_map(|r| r.outcome.as_ref().ok()).collect();
        let ok = mine.iter().filter(|o| o.summary.success).count();
        // Errors over the runs that executed their plan (as the thesis's table counts the
        // tests that ran); runs whose behaviour failed are counted in `success` only.
        let executed: Vec<&&RunOutcome> = mine.iter().filter(|o| o.summary.metrics.plan_executed == Some(1)).collect();
        let p: Vec<f64> = executed.iter().filter_map(|o| metric(o, "final_position_error_m")).collect();
        let q: Vec<f64> = executed.iter().filter_map(|o| metric(o, "final_orientation_error_rad")).collect();
        all_p.extend(&p);
        all_o.extend(&q);
        let (a, b) = (mean_sd_max(&p), mean_sd_max(&q));
        let th = THESIS_TABLE_2_1.iter().find(|(s, _)| *s == n).map(|(_, v)| *v);
        let thp = th.map_or("–".into(), |v| format!("{:.4} / {:.4} / {:.4}", v[0], v[1], v[2]));
        let tho = th.map_or("–".into(), |v| format!("{:.4} / {:.4} / {:.4}", v[3], v[4], v[5]));
        let med = |k: &str| median(&mut mine.iter().filter_map(|o| metric(o, k)).collect::<Vec<_>>());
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
    // The thesis's means only beside its own nine scenarios.
    let thesis = |v: &str| if all_thesis { format!("mean {v}") } else { "–".into() };
    // "–" where no run executed its plan (no mean of nothing).
    let ours = |v: &[f64], m: f64| if v.is_empty() { "–".to_string() } else { format!("mean {m:.4}") };
    t += &format!(
        "| all | | | {} | {} | {} | {} | |\n",
        ours(&all_p, a[0]),
        thesis("0.0174"),
        ours(&all_o, b[0]),
        thesis("0.0296")
    );
    Some(t)
}

/// Track runs (thesis §2.3.4, §2.4.6), medians per scenario: the robot's tracking error,
/// its wheels' longitudinal slip, the pushed object's lateral motion on the bumper and
/// its final distance across its line, and the controller's solve time.
pub fn track_table(rows: &[Row]) -> Option<String> {
    let track = |o: &RunOutcome| metric(o, "tracking_rms_m").is_some() && metric(o, "compatible").is_none();
    let mut names: Vec<&str> = Vec::new();
    for r in rows {
        if r.outcome.as_ref().is_ok_and(track) && !names.contains(&r.scenario.as_str()) {
            names.push(&r.scenario);
        }
    }
    if names.is_empty() {
        return None;
    }
    let mut t = String::from(
        "| scenario | runs | success | tracking RMS / max [m] | wheel slip RMS / max [m/s] | object across the bumper, max [m] | object off its line at the end [m] | solve median / p99 [ms] |
|---|---|---|---|---|---|---|---|
",
    );
    for n in names {
        let mine: Vec<&RunOutcome> =
            rows.iter().filter(|r| r.scenario == n).filter_map(|r| r.outcome.as_ref().ok()).collect();
        let ok = mine.iter().filter(|o| o.summary.success).count();
        let med = |k: &str| {
            let mut v: Vec<f64> = mine.iter().filter_map(|o| metric(o, k)).collect();
            (!v.is_empty()).then(|| median(&mut v))
        };
        let f = |k: &str, d: usize| med(k).map_or("–".to_string(), |v| format!("{v:.d$}"));
        t += &format!(
            "| {n} | {} | {ok} | {} / {} | {} / {} | {} | {} | {} / {} |\n",
            mine.len(),
            f("tracking_rms_m", 4),
            f("tracking_max_m", 4),
            f("slip_longitudinal_rms_m_s", 4),
            f("slip_longitudinal_max_m_s", 4),
            f("object_lateral_max_m", 4),
            f("object_final_path_error_m", 4),
            f("mpc_solve_median_ms", 2),
            f("mpc_solve_p99_ms", 2),
        );
    }
    Some(t)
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
    if let Some(tt) = track_table(rows) {
        t += "\n";
        t += &tt;
    }
    t
}

/// The one median of the campaign tables: the median time to every target over `rows`,
/// a run that failed (or did not run) counted as slower than any success, so failures
/// raise the median rather than drop out of it; `mechanics::stats::median`. "–" when
/// half or more of the runs failed (the median is then no time), "" when no run has a
/// time at all.
pub(crate) const TIME_MEDIAN_HEADER: &str = "median time to all targets, a failed run counted as slowest [s]";

fn time_median<'a>(rows: impl Iterator<Item = &'a Row>) -> String {
    let mut times: Vec<f64> = rows
        .map(|r| match &r.outcome {
            Ok(o) if o.summary.success => metric(o, "total_time_s").unwrap_or(f64::INFINITY),
            _ => f64::INFINITY,
        })
        .collect();
    let m = median(&mut times);
    if m.is_finite() {
        format!("{m:.1}")
    } else {
        "– (half or more failed)".into()
    }
}

fn time_table(rows: &[Row]) -> String {
    let mut names: Vec<&str> = Vec::new();
    for r in rows {
        if !names.contains(&r.scenario.as_str()) {
            names.push(&r.scenario);
        }
    }
    let mut t = format!(
        "| scenario | runs | success | {TIME_MEDIAN_HEADER} | δ of the successful runs, median [s] |\n|---|---|---|---|---|\n"
    );
    for n in names {
        let mine: Vec<&Row> = rows.iter().filter(|r| r.scenario == n).collect();
        let ok: Vec<&RunOutcome> =
            mine.iter().filter_map(|r| r.outcome.as_ref().ok()).filter(|o| o.summary.success).collect();
        let mut deltas: Vec<f64> = ok.iter().filter_map(|o| metric(o, "delta_s")).collect();
        let delta = if deltas.is_empty() { "–".to_string() } else { format!("{:.1}", median(&mut deltas)) };
        let done = mine.iter().filter(|r| r.outcome.is_ok()).count();
        let runs = if done == mine.len() { done.to_string() } else { format!("{done} (of {})", mine.len()) };
        t += &format!("| {n} | {runs} | {} | {} | {delta} |\n", ok.len(), time_median(mine.into_iter()));
    }
    t
}

/// Swarm campaigns (thesis Fig. 4.8): the median time to every target by swarm size,
/// over every scenario of that size (the one median, [`time_median`]). None when the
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
    let mut t = format!("| robots | runs | success | {TIME_MEDIAN_HEADER} |\n|---|---|---|---|\n");
    for n in sizes {
        let mine: Vec<&Row> = rows.iter().filter(|r| r.robots == n).collect();
        let ok = mine.iter().filter(|r| r.outcome.as_ref().is_ok_and(|o| o.summary.success)).count();
        t += &format!("| {n} | {} | {ok} | {} |\n", mine.len(), time_median(mine.into_iter()));
    }
    Some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(robots: usize, time: Option<f64>) -> Row {
        // As in the runs: a failed swarm run has no total time.
        let metrics = protocol::Metrics { total_time_s: time, ..Default::default() };
        crate::campaign::test_row(&format!("s-{robots}"), robots, time.is_some(), time.unwrap_or(600.0), metrics)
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

#[cfg(test)]
mod table_2_1_tests {
    use super::*;

    fn row(scenario: &str, executed: Option<u32>) -> Row {
        let summary: protocol::RunSummary = serde_json::from_value(serde_json::json!({
            "run": "r", "scenario": scenario, "seed": 1, "success": executed.is_some(), "reason": "",
            "sim_time_s": 1.0, "wall_time_s": 1.0, "ticks": 10, "robots": 1, "targets": [],
            "metrics": { "plan_executed": executed, "final_position_error_m": 0.01, "final_orientation_error_rad": 0.02 },
            "agent_events": [],
        }))
        .unwrap();
        let outcome = RunOutcome { summary, aborted: false, out_dir: Default::default(), stats: None };
        Row { scenario: scenario.into(), robots: 1, seed: 1, outcome: Ok(outcome) }
    }

    fn all_row(t: &str) -> String {
        t.lines().find(|l| l.starts_with("| all")).unwrap().to_string()
    }

    #[test]
    fn the_thesis_means_stand_only_beside_its_scenarios_and_nothing_has_no_mean() {
        let thesis = table_2_1(&[row("ch2-s1", Some(1))]).unwrap();
        assert_eq!(all_row(&thesis), "| all | | | mean 0.0100 | mean 0.0174 | mean 0.0200 | mean 0.0296 | |");
        let other = table_2_1(&[row("ch2-s1", Some(1)), row("ch2-clutter-door-t0", Some(1))]).unwrap();
        assert_eq!(all_row(&other), "| all | | | mean 0.0100 | – | mean 0.0200 | – | |");
        let none = table_2_1(&[row("ch2-clutter-door-t0", Some(0))]).unwrap();
        assert_eq!(all_row(&none), "| all | | | – | – | – | – | |");
    }
}
