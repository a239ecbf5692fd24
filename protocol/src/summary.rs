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
    /// The run's name (the `<run>` of its keys): a summary of another run is not this
    /// run's end.
    #[serde(default)]
    pub run: String,
    pub scenario: String,
    pub seed: u64,
    pub success: bool,
    /// Why the run ended (`all targets reached`, `time limit 60 s`, ...).
    pub reason: String,
    /// The run ended without the task's verdict because a role it needs was lost (the
    /// simulator, the bridge): the targets and metrics are those of the moment of the
    /// loss, and the launcher exits 3.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub aborted: bool,
    pub sim_time_s: f64,
    /// Wall time from the first frame to the end; filled by the launcher.
    pub wall_time_s: f64,
    pub ticks: u64,
    pub robots: u32,
    /// OS processes the run used (launcher included); filled by the launcher, `null`
    /// where it cannot be known (`pushswarm record` of a run started elsewhere).
    #[serde(default)]
    pub processes: Option<u32>,
    pub targets: Vec<TargetResult>,
    /// Behaviour-specific figures: errors, times, δ.
    pub metrics: Metrics,
    /// Agents lost (their liveliness token went) and rejoined, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub agent_events: Vec<AgentEvent>,
    /// Messages the coordinator rejected, by reason.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub rejected_by_reason: crate::Rejections,
    /// The run was stopped by Ctrl-C (or SIGTERM) before it ended: the figures are of
    /// the part that ran.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub interrupted: bool,
}

/// An agent that went or came back during a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct AgentEvent {
    pub robot: u32,
    pub event: AgentEventKind,
    /// Simulated time of the last frame the coordinator had seen, s.
    pub time_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum AgentEventKind {
    Lost,
    Rejoined,
}

/// A run's figures, by task kind; each present only where it applies (summary.json
/// lists the present ones under these keys).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct Metrics {
    /// Simulated time when the task was done (swarm: every target; push: plan executed), s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub total_time_s: Option<f64>,

    /// Goto: the largest and mean final distance of a robot from its goal, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_position_error_max_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_position_error_mean_m: Option<f64>,
    /// Goto: the largest final heading error of the robots with a goal heading, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_heading_error_max_rad: Option<f64>,
    /// Goto: mean time for a robot to first reach its goal, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_time_to_goal_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robots_at_goal: Option<u32>,

    /// Swarm: δ = T / (l / s), thesis §4.3.2, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delta_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub targets_reached: Option<u32>,
    /// Swarm: the object's enclosing radius, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_man_m: Option<f64>,
    /// Swarm with consensus: the agents' worst estimate of the steering mean per tick,
    /// its mean, 99th percentile and maximum over the run, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub consensus_error_mean_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub consensus_error_p99_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub consensus_error_max_m: Option<f64>,

    /// Push: 1 when the behaviour executed its plan, else 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan_executed: Option<u8>,
    /// Push: the object's final distance and heading from the target: the plant's true
    /// pose (filled by the launcher from the simulator's report), m and rad ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_position_error_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_orientation_error_rad: Option<f64>,
    /// ... and as the motion capture saw it in the last frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_final_position_error_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_final_orientation_error_rad: Option<f64>,
    /// Push: the pushing behaviour's latest report.
    #[serde(flatten)]
    pub report: Option<crate::PushReport>,

    /// Team (thesis ch. 3): the compatibility test's verdict on the configuration
    /// (§3.1.2: 1 compatible, 0 not) and its indices I_D (3.5), I_E (m²), I_G (3.6), the
    /// MHD (3.7)–(3.8) in its angular form (rad) and as printed (cosine).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compatible: Option<u8>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub i_d: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub i_e: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub i_g: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mhd: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mhd_cosine: Option<f64>,
    /// Team: the effectiveness δ (3.2) and the energy E (3.3, N) measured over the push.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub team_delta: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub team_energy_n: Option<f64>,
    /// Team: robots that lost their contact during the push.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact_losses: Option<u32>,
    /// Team: the object's tracking error over the push, RMS and max, m and rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracking_rms_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracking_max_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracking_rms_rad: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracking_max_rad: Option<f64>,
    /// Track (thesis §2.3.4; `tracking_*` above are then the robot's errors against its
    /// reference): the wheels' longitudinal slip (rim speed minus the axle's speed at
    /// the wheel) and lateral slip over the tracked ticks, RMS and max, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slip_longitudinal_rms_m_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slip_longitudinal_max_m_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slip_lateral_rms_m_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slip_lateral_max_m_s: Option<f64>,
    /// Track with a pushed object: its lateral motion in the robot's frame from its start
    /// offset (thesis Fig. 2.21), RMS and max, m; its centre's distance across its
    /// reference (the robot's reference moved by the start's offset), RMS over the run and
    /// at the end, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_lateral_rms_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_lateral_max_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_path_rms_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_final_path_error_m: Option<f64>,
    /// Team: the largest contact force of any robot over the push, N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peak_contact_force_n: Option<f64>,
    /// Team, force procedure: the residual ‖F_o,d − G F_c‖ of the force QP (3.22) over
    /// the push, RMS and max (the norm of [f_x, f_y, τ]: N and N m together).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub qp_residual_rms_n: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub qp_residual_max_n: Option<f64>,
    /// Team, force procedure: the force QP's solve time per tick (the coordinator's own
    /// solve of the QP every agent solves), median and p99, µs. Wall clock.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_qp_median_us: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_qp_p99_us: Option<f64>,

    /// The simulator's end-of-run report (filled by the launcher).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub simulator: Option<crate::SimStats>,
}

impl Metrics {
    /// A figure by its summary.json key (for tables and CSV columns named by key).
    pub fn get(&self, key: &str) -> Option<f64> {
        match serde_json::to_value(self) {
            Ok(serde_json::Value::Object(m)) => m.get(key).and_then(|v| v.as_f64()),
            _ => None,
        }
    }
}

impl crate::PushReport {
    /// Sets the figures named in [`WALL_CLOCK_METRICS`] to 0 (to compare two runs).
    pub fn blank_wall_clock(&mut self) {
        self.planning_time_s = 0.0;
        self.mpc_solve_median_ms = 0.0;
        self.mpc_solve_p99_ms = 0.0;
        self.mpc_solve_max_ms = 0.0;
    }
}

/// The run metrics that are wall-clock figures (they differ between two runs of the same
/// scenario and seed); every other metric is a function of scenario and seed.
pub const WALL_CLOCK_METRICS: [&str; 6] = [
    "planning_time_s",
    "mpc_solve_median_ms",
    "mpc_solve_p99_ms",
    "mpc_solve_max_ms",
    "force_qp_median_us",
    "force_qp_p99_us",
];
