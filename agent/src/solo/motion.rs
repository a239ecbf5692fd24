//! Motion within a phase: turns in place, and trajectories tracked by the LTV MPC with
//! the pushing constraint (2.57) while pushing and disc obstacles (2.58) always.

use super::{Motion, Solo, LOST_ANGLE_RAD};
use crate::supervisor::Phase;
use control::error_model::State;
use control::ltv_mpc::forces::ForceConstraint;
use control::ltv_mpc::{DiscObstacle, PushConstraint};
use control::reference::Trajectory;
use mechanics::geometry as geo;
use mechanics::kinematics::wrap_angle;
use mechanics::P2;
use planner::cubic::Pose;

impl Solo {
    pub(super) fn track(&mut self, path: &[P2], speed: f64, reverse: bool) {
        let mut pts: Vec<P2> = Vec::with_capacity(path.len());
        for p in path {
            if pts.last().is_none_or(|q: &P2| geo::dist(*q, *p) > 1e-6) {
                pts.push(*p);
            }
        }
        if pts.len() < 2 {
            self.motion = Motion::Hold;
            return;
        }
        let traj = Trajectory::along(&pts, speed, 0.1, self.dt, reverse);
        self.mpc.reset();
        // Turn first towards the direction the trajectory starts in, unless pushing.
        let h0 = traj.points[0].theta;
        self.motion = Motion::Track { traj, t: 0.0 };
        if self.phase == Phase::Positioning {
            self.pending_turn(h0);
        }
    }

    /// Before a positioning route: a turn in place to its initial heading, then the route.
    pub(super) fn pending_turn(&mut self, heading: f64) {
        if let Motion::Track { traj, .. } = &self.motion {
            self.pre_turn = Some((heading, traj.clone()));
            self.motion = Motion::Turn(heading);
        }
    }

    pub(super) fn drive_motion(&mut self, r: Pose, o: Pose) -> (f64, f64) {
        match &mut self.motion {
            Motion::Hold => (0.0, 0.0),
            Motion::Turn(h) => {
                let err = wrap_angle(*h - r[2]);
                let w_max = self.drive.max_speed() / (self.drive.axle_length / 2.0) * 0.5;
                (0.0, (3.0 * err).clamp(-w_max, w_max))
            }
            Motion::Track { t, .. } => {
                let mut state: State = [r[0], r[1], r[2], self.cmd.0, self.cmd.1];
                let time = *t;
                *t += self.dt;
                let push = match self.forces.is_some() {
                    true => {
                        let fc = self.force_constraint(r, o);
                        self.mpc.set_force_constraint(fc);
                        None
                    }
                    false => {
                        if let Some(h) = self.heading_through_object(r, o) {
                            state[2] = h;
                        }
                        self.push_constraint(r, o)
                    }
                };
                self.collect_obstacles(r, o);
                let Motion::Track { traj, .. } = &self.motion else { unreachable!() };
                let out = self.mpc.step(&state, traj, time, push, &self.obstacles);
                self.report.mpc_steps += 1;
                if !out.solved {
                    self.report.mpc_failures += 1;
                }
                self.solve_ms.push(out.solve_time_s * 1e3);
                if self.phase == Phase::Pushing {
                    self.watch_contact(r, o);
                }
                (out.v, out.omega)
            }
        }
    }

    pub(super) fn motion_finished(&mut self, r: Pose) -> bool {
        match &self.motion {
            Motion::Hold => true,
            Motion::Turn(h) => {
                if wrap_angle(*h - r[2]).abs() < 0.03 {
                    if let Some((_, traj)) = self.pre_turn.take() {
                        self.mpc.reset();
                        self.motion = Motion::Track { traj, t: 0.0 };
                        return false;
                    }
                    return true;
                }
                false
            }
            Motion::Track { traj, t } => {
                let end = traj.end();
                let close = geo::dist([r[0], r[1]], [end.x, end.y]) < 0.01;
                *t >= traj.duration() + 0.5 && (close || *t >= traj.duration() + 4.0)
            }
        }
    }

    /// While pushing under (2.57): the heading the robot would have if the object sat on
    /// the bumper as planned, given to the MPC in place of the robot's own. A departure
    /// from §2.4: there the error model (2.43) is the robot's own pose error. The reference
    /// is the object's planned path carried to the robot through a fixed contact, so an
    /// object that has turned on the bumper is a heading error the robot can take out,
    /// where the robot's own heading hides it (a box that pivots a tenth of a radian on the
    /// last push then ends that far off the target's heading). `None` off a push. The
    /// difference from the robot's own heading is held within the contact watch's
    /// `LOST_ANGLE_RAD`, beyond which the contact counts as being lost and a re-plan
    /// follows: the MPC's error does not jump while that happens.
    pub(super) fn heading_through_object(&self, r: Pose, o: Pose) -> Option<f64> {
        let (_, planned) = self.planned_contact(o)?;
        let turn = wrap_angle(planned[2] - r[2]);
        Some(wrap_angle(r[2] + turn.clamp(-LOST_ANGLE_RAD, LOST_ANGLE_RAD)))
    }

    /// While pushing: the pushed side, and where the robot would be with the object at
    /// `o` on it as planned.
    fn planned_contact(&self, o: Pose) -> Option<(usize, Pose)> {
        let seg = self.current.as_ref().filter(|_| self.phase == Phase::Pushing)?;
        Some((seg.side, self.pusher.robot_pose(o, seg.side)))
    }

    /// (2.57) while pushing: r_lim± of the side and the object's lateral offset in the
    /// robot's frame, measured now, relative to the planned contact.
    pub(super) fn push_constraint(&self, r: Pose, o: Pose) -> Option<PushConstraint> {
        let (side, planned) = self.planned_contact(o)?;
        let lim = self.pusher.sides[side].limits;
        let y_in = |robot: Pose| -(robot[2].sin()) * (o[0] - robot[0]) + robot[2].cos() * (o[1] - robot[1]);
        let nominal = y_in(planned);
        Some(PushConstraint { r_plus: lim.plus, r_minus: lim.minus, y_or: y_in(r) - nominal })
    }

    /// (2.53) while pushing (`controller.push.contact = "forces"`): the contact measured
    /// from the robot's and the object's poses.
    pub(super) fn force_constraint(&self, r: Pose, o: Pose) -> Option<ForceConstraint> {
        let fp = self.forces.as_ref()?;
        if self.phase != Phase::Pushing {
            return None;
        }
        let pose = |p: Pose| protocol::Pose2::new(p[0], p[1], p[2]);
        let c = crate::contact::measure(&self.pusher.outline, fp.width, &pose(r), &pose(o))?;
        let x = self.pusher.axle_to_bumper;
        Some(ForceConstraint {
            p_or: c.p_or,
            theta_or: c.theta_or,
            contacts: [[x, c.y[0]], [x, c.y[1]]],
            mu: fp.mu,
            f_max: fp.ls.f_max,
            m_max: fp.ls.m_max,
            speed: self.p.push_speed,
        })
    }

    /// Disc obstacles for the MPC (2.58): occupied cells near the robot, and the object
    /// while positioning.
    pub(super) fn collect_obstacles(&mut self, r: Pose, o: Pose) {
        self.obstacles.clear();
        let cell_r = self.grid.resolution * std::f64::consts::FRAC_1_SQRT_2 + self.body_radius + 0.005;
        for c in &self.cells {
            if geo::dist(*c, [r[0], r[1]]) < 0.3 {
                self.obstacles.push(DiscObstacle { center: *c, radius: cell_r });
            }
        }
        if self.phase == Phase::Positioning {
            let radius = self.circumradius + self.body_radius + 0.005;
            self.obstacles.push(DiscObstacle { center: [o[0], o[1]], radius });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::Segment;

    fn pushing_on(side: usize) -> Solo {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/thesis/ch2-s1.toml");
        let sc = protocol::scenario::load(std::path::Path::new(path)).unwrap();
        let mut solo = Solo::new(0, 0, &sc, (0.05, 0.15), Default::default()).unwrap();
        solo.phase = Phase::Pushing;
        solo.current = Some(Segment { side, path: Vec::new(), start: [0.0; 3], preemptive: false });
        solo
    }

    #[test]
    fn the_mpc_sees_the_heading_of_the_object_on_the_bumper() {
        let solo = pushing_on(1);
        let o = [0.4, 0.2, 0.3];
        let r = solo.pusher.robot_pose(o, 1);
        // The object where the plan has it: the robot's own heading.
        let h = solo.heading_through_object(r, o).unwrap();
        assert!(wrap_angle(h - r[2]).abs() < 1e-12, "{h} against {}", r[2]);
        // The object turned 0.1 rad on the bumper (about the robot, which has not turned):
        // the robot is 0.1 rad behind the heading the planned contact asks for.
        let turned = [o[0], o[1], o[2] + 0.1];
        let h = solo.heading_through_object(r, turned).unwrap();
        assert!((wrap_angle(h - r[2]) - 0.1).abs() < 1e-12, "{}", wrap_angle(h - r[2]));
        let back = [o[0], o[1], o[2] - 0.2];
        let h = solo.heading_through_object(r, back).unwrap();
        assert!((wrap_angle(h - r[2]) + 0.2).abs() < 1e-12, "{}", wrap_angle(h - r[2]));
        // Turned beyond what the contact watch allows: held at its limit.
        let lost = [o[0], o[1], o[2] + LOST_ANGLE_RAD + 0.2];
        let h = solo.heading_through_object(r, lost).unwrap();
        assert!((wrap_angle(h - r[2]) - LOST_ANGLE_RAD).abs() < 1e-12);
        // Across ±π: a robot heading just below π, the object turned past it; the result is
        // wrapped and 0.1 rad on.
        let o_pi = [o[0], o[1], wrap_angle(o[2] + (std::f64::consts::PI - 0.05) - r[2])];
        let r_pi = solo.pusher.robot_pose(o_pi, 1);
        assert!((r_pi[2] - (std::f64::consts::PI - 0.05)).abs() < 1e-9, "{}", r_pi[2]);
        let h = solo.heading_through_object(r_pi, [o_pi[0], o_pi[1], o_pi[2] + 0.1]).unwrap();
        assert!((h - (-std::f64::consts::PI + 0.05)).abs() < 1e-9, "{h}");
        // Off a push, or with no push under way, never.
        let mut solo = solo;
        solo.current = None;
        assert_eq!(solo.heading_through_object(r, turned), None);
        solo.current = Some(Segment { side: 1, path: Vec::new(), start: [0.0; 3], preemptive: false });
        solo.phase = Phase::Approach;
        assert_eq!(solo.heading_through_object(r, turned), None);
    }
}
