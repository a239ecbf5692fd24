//! results.csv holds what the runs did, every column a function of scenario and seed,
//! so the same campaign gives the same file over any transport; timing.csv holds the
//! wall-clock figures of the same runs (wall time, planning and MPC solve times).

use super::{metric, Row, RunOutcome};
use std::fmt::Write;
use std::path::Path;

/// Single-robot pushing figures written to results.csv when a run has them.
const PUSH_COLUMNS: [&str; 7] = [
    "final_position_error_m",
    "final_orientation_error_rad",
    "measured_final_position_error_m",
    "measured_final_orientation_error_rad",
    "pushes",
    "side_changes",
    "replans",
];

/// Team pushing (thesis ch. 3): the CSV column and the summary key of each figure;
/// `compatible` is true/false, `delta` and `energy` are δ (3.2) and E (3.3).
const TEAM_COLUMNS: [(&str, &str); 15] = [
    ("compatible", "compatible"),
    ("delta", "team_delta"),
    ("energy", "team_energy_n"),
    ("i_d", "i_d"),
    ("i_e", "i_e"),
    ("i_g", "i_g"),
    ("mhd", "mhd"),
    ("mhd_cosine", "mhd_cosine"),
    ("contact_losses", "contact_losses"),
    ("tracking_rms_m", "tracking_rms_m"),
    ("tracking_max_m", "tracking_max_m"),
    ("peak_contact_force_n", "peak_contact_force_n"),
    ("tracking_rms_rad", "tracking_rms_rad"),
    ("qp_residual_rms_n", "qp_residual_rms_n"),
    ("qp_residual_max_n", "qp_residual_max_n"),
];

/// Trajectory tracking (thesis §2.3.4): the robot's errors and its wheels' slip.
const TRACK_COLUMNS: [&str; 12] = [
    "tracking_rms_m",
    "tracking_max_m",
    "tracking_rms_rad",
    "tracking_max_rad",
    "slip_longitudinal_rms_m_s",
    "slip_longitudinal_max_m_s",
    "slip_lateral_rms_m_s",
    "slip_lateral_max_m_s",
    "object_lateral_rms_m",
    "object_lateral_max_m",
    "object_path_rms_m",
    "object_final_path_error_m",
];

const CONSENSUS_COLUMNS: [&str; 3] = ["consensus_error_mean_m", "consensus_error_p99_m", "consensus_error_max_m"];

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or(String::new(), |v| format!("{v:.digits$}"))
}

fn write(path: &Path, s: String) -> Result<(), String> {
    std::fs::write(path, s).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// The fault-free run a run compares with: a scenario named `<base>+<variant>` (a fault
/// variant, as under `scenarios/faults/`) against scenario `<base>` of the same seed.
fn baseline<'a>(rows: &'a [Row], r: &Row) -> Option<&'a RunOutcome> {
    let (base, _) = r.scenario.split_once('+')?;
    rows.iter().find(|b| b.scenario == base && b.seed == r.seed).and_then(|b| b.outcome.as_ref().ok())
}

/// results.csv: one row per run; an error row keeps the columns. A campaign with fault
/// variants (`<base>+<variant>`) also gets `baseline_time_s` and `time_ratio`: the
/// fault-free run's total time and this run's over it.
pub(super) fn results(path: &Path, rows: &[Row]) -> Result<(), String> {
    let targets =
        rows.iter().filter_map(|r| r.outcome.as_ref().ok()).map(|o| o.summary.targets.len()).max().unwrap_or(0);
    let variants = rows.iter().any(|r| r.scenario.contains('+'));
    let team = rows.iter().any(|r| r.outcome.as_ref().is_ok_and(|o| metric(o, "compatible").is_some()));
    let track = rows.iter().any(|r| {
        r.outcome.as_ref().is_ok_and(|o| metric(o, "tracking_rms_m").is_some() && metric(o, "compatible").is_none())
    });
    let mut s = String::from("scenario,seed,success,reason,sim_time_s,total_time_s,delta_s");
    if variants {
        s += ",baseline_time_s,time_ratio";
    }
    if track {
        for c in TRACK_COLUMNS {
            let _ = write!(s, ",{c}");
        }
    }
    if team {
        for (c, _) in TEAM_COLUMNS {
            let _ = write!(s, ",{c}");
        }
    }
    for k in CONSENSUS_COLUMNS.iter().chain(&PUSH_COLUMNS) {
        let _ = write!(s, ",{k}");
    }
    for i in 1..=targets {
        let _ = write!(s, ",target_{i}_s");
    }
    s.push('\n');
    for r in rows {
        match &r.outcome {
            Ok(o) => {
                let m = &o.summary;
                let _ = write!(
                    s,
                    "{},{},{},\"{}\",{:.3},{},{}",
                    r.scenario,
                    r.seed,
                    m.success,
                    m.reason.replace('"', "'"),
                    m.sim_time_s,
                    opt(metric(o, "total_time_s"), 3),
                    opt(metric(o, "delta_s"), 3),
                );
                if variants {
                    let base = baseline(rows, r).and_then(|b| metric(b, "total_time_s"));
                    let ratio = base.zip(metric(o, "total_time_s")).map(|(b, t)| t / b);
                    let _ = write!(s, ",{},{}", opt(base, 3), opt(ratio, 3));
                }
                if track {
                    for k in TRACK_COLUMNS {
                        let _ = write!(s, ",{}", opt(metric(o, k), 6));
                    }
                }
                if team {
                    for (c, k) in TEAM_COLUMNS {
                        let v = metric(o, k);
                        let _ = match c {
                            "compatible" => write!(s, ",{}", v.map_or(String::new(), |v| (v > 0.5).to_string())),
                            "contact_losses" => write!(s, ",{}", opt(v, 0)),
                            _ => write!(s, ",{}", opt(v, 6)),
                        };
                    }
                }
                for k in CONSENSUS_COLUMNS {
                    let _ = write!(s, ",{}", opt(metric(o, k), 3));
                }
                for k in PUSH_COLUMNS {
                    let _ = write!(s, ",{}", opt(metric(o, k), 5));
                }
                for i in 0..targets {
                    let _ = write!(s, ",{}", opt(m.targets.get(i).and_then(|t| t.reached_at_s), 3));
                }
            }
            Err(e) => {
                let _ = write!(s, "{},{},false,\"error: {}\",,,", r.scenario, r.seed, e.replace('"', "'"));
                if variants {
                    s += ",,";
                }
                if track {
                    s += &",".repeat(TRACK_COLUMNS.len());
                }
                if team {
                    s += &",".repeat(TEAM_COLUMNS.len());
                }
                s += &",".repeat(CONSENSUS_COLUMNS.len() + PUSH_COLUMNS.len() + targets);
            }
        }
        s.push('\n');
    }
    write(path, s)
}

/// timing.csv: the wall-clock figures, one row per run that ended.
pub(super) fn timing(path: &Path, rows: &[Row]) -> Result<(), String> {
    let mut s = String::from("scenario,seed,processes,wall_time_s");
    for k in protocol::WALL_CLOCK_METRICS {
        let _ = write!(s, ",{k}");
    }
    s.push('\n');
    for r in rows {
        if let Ok(o) = &r.outcome {
            let _ = write!(
                s,
                "{},{},{},{:.3}",
                r.scenario,
                r.seed,
                o.summary.processes.map_or(String::new(), |p| p.to_string()),
                o.summary.wall_time_s
            );
            for k in protocol::WALL_CLOCK_METRICS {
                let _ = write!(s, ",{}", opt(metric(o, k), 5));
            }
            s.push('\n');
        }
    }
    write(path, s)
}
