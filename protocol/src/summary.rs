//! The run summary, written by the coordinator and completed by the launcher as
//! `summary.json`.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// One target of the task and when it was reached.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TargetResult {
    /// What the target is (`robot 3 -> (0.5, 0.2)`, `object 0 -> (1.3, 0.75, 0)`).
    pub name: String,
    pub reached_at_s: Option<f64>,
}

/// Key: `pushswarm/<run>/summary`; also the launcher's `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RunSummary {
    pub scenario: String,
    pub seed: u64,
    pub success: bool,
    /// Why the run ended (`all targets reached`, `time limit 60 s`, ...).
    pub reason: String,
    pub sim_time_s: f64,
    /// Wall time from the first frame to the end; filled by the launcher.
    pub wall_time_s: f64,
    pub ticks: u64,
    pub robots: u32,
    /// OS processes the run used (launcher included); filled by the launcher.
    pub processes: u32,
    pub targets: Vec<TargetResult>,
    /// Behaviour-specific figures: errors, times, δ.
    pub metrics: serde_json::Map<String, serde_json::Value>,
}

/// The run metrics that are wall-clock figures (they differ between two runs of the same
/// scenario and seed); every other metric is a function of scenario and seed.
pub const WALL_CLOCK_METRICS: [&str; 4] =
    ["planning_time_s", "mpc_solve_median_ms", "mpc_solve_p99_ms", "mpc_solve_max_ms"];
