//! The controllers' parameters in a scenario (`[controller.goto]`, `[controller.push]`,
//! `[controller.track]`), with the thesis's values as defaults.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Parameters of the `goto` behaviour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GotoParams {
    /// Proportional gain of u = k (goal − p_B), 1/s.
    pub gain: f64,
    /// Distance b of the controlled point ahead of the axle, m.
    pub lookahead_m: f64,
    /// Gain of the final turn to the goal heading, 1/s.
    pub turn_gain: f64,
    /// Fraction of the robot's top speed the behaviour may use.
    pub speed_fraction: f64,
}

impl Default for GotoParams {
    fn default() -> Self {
        Self { gain: 2.0, lookahead_m: 0.02, turn_gain: 3.0, speed_fraction: 1.0 }
    }
}

/// Parameters of the single-robot pushing behaviour (thesis ch. 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PushParams {
    /// Robot speed while pushing, m/s.
    pub push_speed: f64,
    /// Robot speed while positioning, m/s.
    pub travel_speed: f64,
    /// Robot speed of the final approach to contact, m/s.
    pub approach_speed: f64,
    /// Stand-off for the approach, m: positioning routes the robot to this distance plus
    /// 4 cm behind the pushing pose (less near a wall) and turns it there to face the
    /// side; the approach drives the rest straight.
    pub safe_distance_m: f64,
    /// Floor friction the controller and planner assume (None: the object's own); the
    /// plant may differ by `noise.friction_mismatch`.
    pub model_floor_friction: Option<f64>,
    /// Bumper–object friction the controller assumes (None: the object's contact friction).
    pub model_contact_friction: Option<f64>,
    /// The planner and the MPC use r_lim± times this (≥ 1): pushes planned right at the
    /// stable-pushing limit slide as soon as tracking errs a little (in the plant the
    /// contact holds from 1.26 r_lim on; simulator test `stable_pushing_…`).
    pub limit_margin: f64,
    /// Horizon of the LTV MPC, steps of `time.tick_s`.
    pub mpc_horizon: usize,
    /// Occupancy grid cell, m.
    pub grid_resolution_m: f64,
    /// Extra clearance kept from obstacles by the planner, m.
    pub clearance_margin_m: f64,
    /// The push planner: "thesis" (§2.2's two layers as printed: RRT* for the object's
    /// path, then A* over pushes along it), "lattice" (a search over the object's whole
    /// pose and the pushing side, `planner::lattice`), or "auto" (the lattice, then the
    /// thesis's two layers where it finds nothing). The thesis's scenarios name "thesis".
    pub planner: PushPlanner,
    /// Node expansions of the planner's A* (layer 2) before it gives up. 60 left the
    /// N-shaped Environment 2 unplanned from poses a lost contact leaves (ch2-s6 seed 1:
    /// failed with 60 after 15.5 s of planning, planned with 200 in 7.0 s).
    pub planner_expansions: usize,
    /// Preemptive pushes tried when the planner fails, before the task fails.
    pub preemptive_tries: u32,
    /// Re-plans from where the object ended when it missed the target by more than the
    /// task's tolerance (0 = execute the plan once, as the thesis does).
    pub corrections: u32,
    /// Gain α of the robot's pose filter (agent::pose_filter): the estimate moves this
    /// fraction of the way from the odometry prediction to the motion capture each tick
    /// (1 = use the measurement as it is).
    pub pose_filter_gain: f64,
    /// The LTV MPC's QP solver: "condensed" (the errors eliminated, a dense dual
    /// active-set solve) or "clarabel" (the sparse interior point); the same QP. Unset:
    /// condensed, or clarabel with `contact = "forces"` (see [`PushParams::solver`]); a
    /// resolved scenario always names the one in force.
    pub mpc_solver: Option<MpcSolver>,
    /// The pushing constraint while pushing: "curvature" ((2.57), §2.4.7) or "forces"
    /// (the contact forces in the decision variable and (2.53), §2.4.6; clarabel only).
    pub contact: PushContact,
}

/// The push planner (`controller.push.planner`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PushPlanner {
    Thesis,
    Lattice,
    #[default]
    Auto,
}

/// The pushing behaviour's contact constraint (`controller.push.contact`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PushContact {
    #[default]
    Curvature,
    Forces,
}

/// The LTV MPC's QP solver (`controller.push.mpc_solver`; unset, [`PushParams::solver`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MpcSolver {
    Clarabel,
    Condensed,
}

impl PushParams {
    /// The solver in force: the one asked for, else the condensed one, which the
    /// contact-force MPC's decision variable (§2.4.6) does not fit: it runs on clarabel.
    pub fn solver(&self) -> MpcSolver {
        match (self.mpc_solver, self.contact) {
            (Some(s), _) => s,
            (None, PushContact::Forces) => MpcSolver::Clarabel,
            (None, PushContact::Curvature) => MpcSolver::Condensed,
        }
    }
}

impl Default for PushParams {
    fn default() -> Self {
        Self {
            push_speed: 0.03,
            travel_speed: 0.06,
            approach_speed: 0.02,
            safe_distance_m: 0.06,
            model_floor_friction: None,
            model_contact_friction: None,
            limit_margin: 1.3,
            mpc_horizon: 15,
            grid_resolution_m: 0.02,
            clearance_margin_m: 0.01,
            planner: PushPlanner::default(),
            planner_expansions: 200,
            preemptive_tries: 8,
            corrections: 0,
            pose_filter_gain: 0.25,
            mpc_solver: None,
            contact: PushContact::default(),
        }
    }
}

/// Controller parameters, per behaviour.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSpec {
    pub goto: GotoParams,
    pub push: PushParams,
    pub track: TrackParams,
}

/// The track behaviour's controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TrackController {
    /// The NMPC with wheel-slip avoidance (thesis §2.3), commanding torques: needs
    /// `robot_model.dynamics`.
    #[default]
    Nmpc,
    /// The LTV MPC of §2.4 (accelerations in, wheel speeds out), with the pushing
    /// constraint `contact`.
    LtvMpc,
}

/// The LTV MPC's pushing constraint in a track task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ContactModel {
    /// None: the robot just tracks its path.
    #[default]
    None,
    /// The contact forces in the decision variable and the rigid-contact condition
    /// (2.50)–(2.53), §2.4.6.
    Forces,
    /// The linear curvature constraint (2.57), §2.4.7.
    Curvature,
}

/// Parameters of the track behaviour (thesis §2.3.2 and §2.4; defaults §2.3.4's NMPC).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TrackParams {
    pub controller: TrackController,
    /// `ltv_mpc` only.
    pub contact: ContactModel,
    /// Impose the wheel-slip constraints (2.31)–(2.33).
    pub slip_constraint: bool,
    /// The wheels' friction the controller assumes (case study III: 0.7 against a
    /// floor that gives less); absent: `robot_model.wheel_friction`.
    pub model_wheel_friction: Option<f64>,
    /// N and M (M: the NMPC's control horizon).
    pub horizon: usize,
    pub control_horizon: usize,
    /// Q's diagonal, and P = terminal_scale · Q; absent: the controller's thesis values
    /// (NMPC §2.3.4: diag(2.5, 5, 0.25, 0.05, 0.05), 4; LTV MPC §2.4.6: diag(15, 20, 5,
    /// 1, 1), 50).
    pub q: Option<[f64; 5]>,
    pub terminal_scale: Option<f64>,
    /// x_lim = y_lim, m, and Ω_lim, rad/s (2.19).
    pub position_limit_m: f64,
    pub wheel_speed_max_rad_s: f64,
}

impl Default for TrackParams {
    fn default() -> Self {
        Self {
            controller: TrackController::Nmpc,
            contact: ContactModel::None,
            slip_constraint: true,
            model_wheel_friction: None,
            horizon: 15,
            control_horizon: 6,
            q: None,
            terminal_scale: None,
            position_limit_m: 10.0,
            wheel_speed_max_rad_s: 4.0 * std::f64::consts::PI,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_solver_in_force() {
        let p = PushParams::default();
        assert_eq!(p.solver(), MpcSolver::Condensed, "unset, with (2.57): condensed");
        let forces = PushParams { contact: PushContact::Forces, ..p.clone() };
        assert_eq!(forces.solver(), MpcSolver::Clarabel, "unset, with contact forces: clarabel");
        let asked = PushParams { mpc_solver: Some(MpcSolver::Clarabel), ..p };
        assert_eq!(asked.solver(), MpcSolver::Clarabel, "what is asked for");
        // From a file: forces with the condensed solver asked for is refused, unset is fine.
        let file = |push: &str| {
            format!(
                "name = \"t\"\n[arena]\nx = [-1.0, 1.0]\ny = [-1.0, 1.0]\n[task]\nmode = \"goto\"\n\
                 [[robots]]\npose = [0.0, 0.0, 0.0]\ngoal = [0.5, 0.5]\n[controller.push]\n{push}\n"
            )
        };
        let sc = crate::scenario::parse("f.toml", &file("contact = \"forces\"")).unwrap();
        assert_eq!(sc.controller.push.mpc_solver, Some(MpcSolver::Clarabel), "resolved: named");
        let sc = crate::scenario::parse("f.toml", &file("")).unwrap();
        assert_eq!(sc.controller.push.mpc_solver, Some(MpcSolver::Condensed));
        let e = crate::scenario::parse("f.toml", &file("contact = \"forces\"\nmpc_solver = \"condensed\""))
            .unwrap_err()
            .to_string();
        assert!(e.contains("controller.push.contact") && e.contains("clarabel"), "{e}");
    }
}
