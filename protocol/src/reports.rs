//! The end-of-run and per-behaviour reports on the bus: wall-clock figures live here,
//! never in frames, so that frames stay deterministic.

use crate::Pose2;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// What a single-robot pushing behaviour did (thesis ch. 2). Wall-clock figures live
/// here, never in frames, so that frames stay deterministic.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct PushReport {
    /// Pushes executed (preemptive pushes included).
    pub pushes: u32,
    pub side_changes: u32,
    /// Planner calls and how many failed (each failure leads to a preemptive push).
    pub plans: u32,
    pub plan_failures: u32,
    /// Plans made by the search over the object's whole pose, where §2.2's two layers
    /// found none (beyond the thesis: `planner::lattice`).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub lattice_plans: u32,
    /// Re-plans after the contact was lost while pushing.
    pub replans: u32,
    /// Wall time spent planning, s.
    pub planning_time_s: f64,
    /// MPC steps, solver failures, and solve times (timed around clarabel's solve by the
    /// shell's stopwatch; 0 when it is off), ms.
    pub mpc_steps: u64,
    pub mpc_failures: u64,
    pub mpc_solve_median_ms: f64,
    pub mpc_solve_p99_ms: f64,
    pub mpc_solve_max_ms: f64,
    /// The object's planned path (centre positions) of the current plan.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub plan: Vec<[f64; 2]>,
}

fn is_zero(n: &u32) -> bool {
    *n == 0
}

/// The simulator's timing report, published once at the end of a run (wall-clock
/// figures, so kept out of the frames). Key: `pushswarm/<run>/sim_stats`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SimStats {
    pub ticks: u64,
    pub wall_s: f64,
    pub ticks_per_s: f64,
    /// Simulated seconds per wall-clock second.
    pub real_time_factor: f64,
    /// Frame published → last command of that tick received, median, ms.
    pub round_trip_median_ms: f64,
    pub round_trip_p99_ms: f64,
    /// Physics step per tick, median, ms.
    pub step_median_ms: f64,
    pub lockstep_timeouts: u64,
    pub late_commands: u64,
    pub rejected_messages: u64,
    /// The same by reason.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub rejected_by_reason: crate::Rejections,
    /// Commands and frames lost by the scenario's `[faults]`.
    #[serde(default)]
    pub dropped_commands: u64,
    #[serde(default)]
    pub dropped_frames: u64,
    /// The plant's true object poses at the end, by object index (frames carry the
    /// motion capture's noisy ones).
    #[serde(default)]
    pub final_objects: Vec<Pose2>,
    /// A lab's bridge: the safety stops by reason (how many times a robot went from
    /// driven to stopped), and the robots it stopped for a low battery.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub safety_stops: std::collections::BTreeMap<String, u64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub battery_low: Vec<BatteryStop>,
}

/// A robot the bridge stopped because its battery read low.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct BatteryStop {
    pub robot: u32,
    /// Its last reading, V.
    pub battery_v: f64,
    /// The lab's threshold, V.
    pub threshold_v: f64,
}
