//! The FSM's phases S3–S6 (thesis §2.5, Fig. 2.24): what each starts, and the events
//! that end them; which phase follows is [`transition`]'s decision.

use super::{Motion, Solo, LOST_ANGLE_RAD, LOST_DISTANCE_M, LOST_TICKS, SHORT_OF_END_M};
use crate::supervisor::{transition, Action, Event, Phase};
use mechanics::geometry as geo;
use mechanics::kinematics::{pose_error, wrap_angle};
use planner::cubic::Pose;
use planner::route;

impl Solo {
    /// S3: a route to a safe pose in front of the next push's side, the object an obstacle.
    pub(super) fn start_positioning(&mut self, from: Phase, r: Pose, o: Pose) {
        let Some(next) = self.plan.pending.front().cloned() else { return self.finish() };
        let h = next.start[2];
        let dir = [h.cos(), h.sin()];
        let keep_out = geo::transform(&self.pusher.outline, o[0], o[1], o[2]);
        let radius = self.body_radius + self.p.clearance_margin_m;
        // The bumper reaches past the body: a robot that turns or drives round the box
        // closer than its footprint knocks it (seen: 0.4 rad per side change in the N of
        // Environment 2). Back away first when a re-plan left it at the box, and keep the
        // footprint clear of the box on the way where there is room.
        let wide = self.footprint_radius + self.p.clearance_margin_m;
        if from != Phase::BackOff && geo::disc_overlaps_polygon([r[0], r[1]], wide, &keep_out) {
            return self.on(Event::TooClose, r, o);
        }
        // The safe pose backs off from the pushing pose along its heading; near a wall it
        // backs off less (the pushing pose itself is clear: the planner checked it).
        let back = |d: f64| [next.start[0] - d * dir[0], next.start[1] - d * dir[1]];
        let mut d = self.p.safe_distance_m + 0.04;
        while d >= 0.01 && !route::disc_clear(&self.grid, &keep_out, back(d), radius) {
            d -= 0.01;
        }
        if d < 0.01 {
            // No room to stand off (a wall or an obstacle right behind the side): turn to
            // face the side and approach from where the robot is, if it is close.
            if geo::dist([r[0], r[1]], [next.start[0], next.start[1]]) < 0.15 {
                self.motion = Motion::Turn(h);
            } else {
                self.detail = format!("no room to position at side {}", next.side);
                self.on(Event::NoRoom, r, o);
            }
            return;
        }
        // The route ends at the stand-off pose; the turn to face the side happens there,
        // in place. (A route that went on to a pose nearer the side made a sharp corner
        // when it came from beside the box, and the MPC cut it into the box: ch2-s4
        // seed 10 knocked the box 0.5 rad and the re-plan failed.)
        let pre = back(d);
        if geo::dist([r[0], r[1]], pre) < 0.01 {
            self.motion = Motion::Turn(h);
            return;
        }
        let route = route::route(&self.grid, &keep_out, [r[0], r[1]], pre, wide)
            .or_else(|| route::route(&self.grid, &keep_out, [r[0], r[1]], pre, radius));
        match route {
            Some(pts) => {
                self.track(&pts, self.p.travel_speed, false);
            }
            None => {
                self.detail = format!("no route to side {} ({:.2}, {:.2})", next.side, pre[0], pre[1]);
                self.on(Event::NoRoom, r, o);
            }
        }
    }

    pub(super) fn start_approach(&mut self, r: Pose) {
        let Some(next) = self.plan.pending.front() else { return self.finish() };
        let h = next.start[2];
        // 5 mm past the contact pose, so that the bumper does touch.
        let end = [next.start[0] + 0.005 * h.cos(), next.start[1] + 0.005 * h.sin()];
        self.track(&[[r[0], r[1]], end], self.p.approach_speed, false);
    }

    pub(super) fn start_push(&mut self) {
        let Some(seg) = self.plan.pending.pop_front() else { return self.finish() };
        self.report.pushes += 1;
        self.lost = 0;
        let path = seg.path.clone();
        self.current = Some(seg);
        self.track(&path, self.p.push_speed, false);
    }

    pub(super) fn start_back_off(&mut self, r: Pose) {
        let back = [r[0] - self.p.safe_distance_m * r[2].cos(), r[1] - self.p.safe_distance_m * r[2].sin()];
        self.track(&[[r[0], r[1]], back], self.p.travel_speed, true);
    }

    pub(super) fn finish(&mut self) {
        self.phase = Phase::Done;
        self.motion = Motion::Hold;
        self.update_report();
    }

    /// The FSM's transitions at the end of a motion (Algorithm 4): what ended, as an
    /// [`Event`] for [`transition`].
    pub(super) fn next(&mut self, r: Pose, o: Pose, target: [f64; 3]) {
        let event = match (self.phase, &self.motion) {
            (Phase::Positioning, Motion::Track { .. }) => Event::RouteDriven,
            (Phase::Positioning, _) => Event::Facing,
            (Phase::Approach, _) => Event::Touching,
            (Phase::Pushing, Motion::Track { traj, .. })
                if geo::dist([r[0], r[1]], [traj.end().x, traj.end().y]) > SHORT_OF_END_M =>
            {
                Event::PushEndedShort
            }
            (Phase::Pushing, _) => {
                let side = self.current.as_ref().map_or(0, |s| s.side);
                Event::PushEnded(self.plan.after_push(side))
            }
            (Phase::BackOff, _) => {
                let (pos, rot) = pose_error(o, target);
                let missed = pos > self.tolerance.0 || rot > self.tolerance.1;
                Event::BackedOff {
                    pushes_left: !self.plan.pending.is_empty(),
                    correct: missed && self.corrections_left > 0,
                }
            }
            _ => return self.update_report(),
        };
        self.on(event, r, o);
        self.update_report();
    }

    /// Carries out the transition of `event` from the current phase.
    pub(super) fn on(&mut self, event: Event, r: Pose, o: Pose) {
        let from = self.phase;
        let (to, action) = transition(from, event);
        // The phase first: the motions a phase starts depend on it (a positioning
        // route starts with a turn in place).
        self.phase = to;
        match action {
            Action::Stay | Action::Fail => {}
            Action::Position => self.start_positioning(from, r, o),
            Action::TurnToSide => {
                let h = self.plan.pending.front().map_or(r[2], |s| s.start[2]);
                self.motion = Motion::Turn(h);
            }
            Action::Approach => self.start_approach(r),
            Action::Push => self.start_push(),
            Action::BackOff { side_change } => {
                self.report.side_changes += u32::from(side_change);
                self.start_back_off(r);
            }
            Action::Replan => self.replan(),
            Action::Correct => {
                self.corrections_left -= 1;
                self.motion = Motion::Hold;
            }
            Action::Finish => self.finish(),
        }
    }

    /// Lost contact: the object is not where the robot's pose says; re-plan from where
    /// it is.
    pub(super) fn watch_contact(&mut self, r: Pose, o: Pose) {
        let Some(seg) = &self.current else { return };
        let expect = self.pusher.object_pose(r, seg.side);
        let off = geo::dist([expect[0], expect[1]], [o[0], o[1]]) > LOST_DISTANCE_M
            || wrap_angle(expect[2] - o[2]).abs() > LOST_ANGLE_RAD;
        self.lost = if off { self.lost + 1 } else { 0 };
        if self.lost >= LOST_TICKS {
            self.on(Event::ContactLost, r, o);
        }
    }

    /// Drops the rest of the plan and plans again from where the object is.
    pub(super) fn replan(&mut self) {
        self.report.replans += 1;
        self.plan.pending.clear();
        self.motion = Motion::Hold;
    }
}
