//! The `goto` behaviour: drive the robot's axle centre to a goal point through the
//! single-integrator → unicycle feedback linearization (thesis §3.2.2, §4.1), then turn
//! in place to the goal heading when one is given. This is the low layer the coverage and
//! team behaviours reuse.

use mechanics::kinematics::{feedback_linearize, wrap_angle, DiffDrive};
use protocol::scenario::GotoParams;
use protocol::{Pose2, RobotGoal};

/// Phase of the behaviour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GotoState {
    Driving,
    Turning,
    Arrived,
}

impl From<GotoState> for protocol::AgentState {
    fn from(s: GotoState) -> Self {
        match s {
            GotoState::Driving => protocol::AgentState::Driving,
            GotoState::Turning => protocol::AgentState::Turning,
            GotoState::Arrived => protocol::AgentState::Arrived,
        }
    }
}

/// Wheel speeds that drive the axle centre towards `target` as a single integrator:
/// u = k (target − p), capped at `cap`, through the feedback linearization about the
/// point b ahead. With the controlled point's target b ahead of `target` along the current
/// heading, ṗ_B = u drives p itself there: |target − p|² decreases at rate 2k (e·heading)²,
/// and ω turns the heading to e.
pub fn drive_to(p: &Pose2, target: [f64; 2], k: f64, cap: f64, b: f64, drive: &DiffDrive) -> (f64, f64) {
    let e = [target[0] - p.x, target[1] - p.y];
    let mut u = [k * e[0], k * e[1]];
    let n = u[0].hypot(u[1]);
    if n > cap {
        u = [u[0] * cap / n, u[1] * cap / n];
    }
    let (v, w) = feedback_linearize(p.theta, u, b);
    drive.wheels(v, w)
}

pub struct GotoOutput {
    /// Wheel speeds (left, right), rad/s, before saturation.
    pub wheels: (f64, f64),
    pub state: GotoState,
    pub distance: f64,
}

pub struct Goto {
    params: GotoParams,
    drive: DiffDrive,
    state: GotoState,
}

impl Goto {
    pub fn new(params: GotoParams, drive: DiffDrive) -> Self {
        Self { params, drive, state: GotoState::Driving }
    }

    pub fn step(&mut self, p: &Pose2, goal: &RobotGoal, tol: f64, heading_tol: f64) -> GotoOutput {
        let d = (goal.x - p.x).hypot(goal.y - p.y);
        // Hysteresis: settle well inside the tolerance, leave only when pushed out of it.
        self.state = match self.state {
            GotoState::Driving if d < 0.5 * tol => GotoState::Turning,
            GotoState::Turning | GotoState::Arrived if d > tol => GotoState::Driving,
            s => s,
        };
        if self.state == GotoState::Turning {
            match goal.theta {
                Some(t) if wrap_angle(t - p.theta).abs() > 0.5 * heading_tol => {}
                _ => self.state = GotoState::Arrived,
            }
        }
        if self.state == GotoState::Arrived {
            if let Some(t) = goal.theta {
                if wrap_angle(t - p.theta).abs() > heading_tol {
                    self.state = GotoState::Turning;
                }
            }
        }
        let wheels = match self.state {
            GotoState::Driving => {
                let cap = self.params.speed_fraction * self.drive.max_speed();
                drive_to(p, [goal.x, goal.y], self.params.gain, cap, self.params.lookahead_m, &self.drive)
            }
            GotoState::Turning => {
                let err = wrap_angle(goal.theta.unwrap_or(p.theta) - p.theta);
                self.drive.wheels(0.0, self.params.turn_gain * err)
            }
            GotoState::Arrived => (0.0, 0.0),
        };
        GotoOutput { wheels, state: self.state, distance: d }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mechanics::kinematics::DiffDrive;

    fn epuck() -> DiffDrive {
        DiffDrive { wheel_radius: 0.0205, axle_length: 0.053, max_wheel_rad_s: std::f64::consts::TAU }
    }

    /// Closed loop on the exact unicycle kinematics: the robot reaches the goal and turns.
    #[test]
    fn reaches_goal_points_from_any_heading() {
        let dd = epuck();
        for &(th0, goal) in &[(0.0, [0.5, 0.3]), (3.0, [0.5, 0.0]), (-1.5, [-0.4, 0.4]), (1.0, [0.0, -0.3])] {
            let mut g = Goto::new(GotoParams::default(), dd);
            let target = RobotGoal { robot: 0, x: goal[0], y: goal[1], theta: Some(1.0) };
            let mut p = Pose2::new(0.0, 0.0, th0);
            let dt = 0.01;
            let mut last = GotoState::Driving;
            for _ in 0..4000 {
                let out = g.step(&p, &target, 0.02, 0.1);
                last = out.state;
                let (l, r) = dd.saturate(out.wheels.0, out.wheels.1);
                let (v, w) = dd.unicycle(l, r);
                p.x += v * p.theta.cos() * dt;
                p.y += v * p.theta.sin() * dt;
                p.theta += w * dt;
            }
            assert_eq!(last, GotoState::Arrived, "from θ0={th0} to {goal:?}: ended at {p:?}");
            assert!((p.x - goal[0]).hypot(p.y - goal[1]) < 0.02);
            assert!(wrap_angle(p.theta - 1.0).abs() < 0.1);
        }
    }
}
