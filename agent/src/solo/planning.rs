//! S2 of the FSM: the plan (RRT* through the free space, then A* over pushes along it,
//! [`planner`]), and its recovery by preemptive random-curvature pushes when it fails
//! (thesis §2.5).

use super::{Solo, PREEMPTIVE_LENGTH_M, WAYPOINT_SPACING_M};
use crate::supervisor::{Event, Segment};
use mechanics::geometry as geo;
use mechanics::kinematics::wrap_angle;
use planner::cubic::Pose;
use planner::lattice::{self, LatticeParams};
use planner::push_plan::{search, SearchParams};
use planner::rrt_star::{self, RrtParams};
use planner::PlanError;
use protocol::scenario::controller::PushPlanner;
use rand::Rng;

impl Solo {
    /// S2: plan from the object's pose; on failure, preemptive pushes (§2.5).
    pub(super) fn plan_and_start(&mut self, r: Pose, o: Pose, target: [f64; 3]) {
        let stopwatch = self.stopwatch;
        let (result, took) = stopwatch.time(|| self.plan_with_recovery(o, target));
        self.report.planning_time_s += took;
        let event = match result {
            Ok(segments) => {
                let pushes = segments.len();
                if pushes > 0 {
                    self.report.plan = self.object_path(&segments);
                    self.plan.pending = segments.into();
                }
                Event::Planned { pushes }
            }
            Err(e) => {
                self.detail = format!("planner: {e}");
                Event::PlanFailed
            }
        };
        self.on(event, r, o);
    }

    pub(super) fn plan_with_recovery(&mut self, o: Pose, target: [f64; 3]) -> Result<Vec<Segment>, PlanError> {
        let first = self.plan_from(o, target);
        let Err(mut err) = first else { return first };
        for _ in 0..self.p.preemptive_tries {
            // A random curvature the push can keep, on every side; the resulting poses
            // sorted by their distance to the target.
            let lim = self.pusher.sides.iter().fold((f64::NEG_INFINITY, f64::INFINITY), |(lo, hi), s| {
                (lo.max(1.0 / s.limits.minus), hi.min(1.0 / s.limits.plus))
            });
            let kappa = self.rng.gen_range(lim.0..=lim.1);
            let mut candidates: Vec<(f64, Segment, Pose)> = (0..self.pusher.sides.len())
                .filter_map(|s| self.preemptive_push(o, s, kappa))
                .map(|(seg, end)| {
                    let d = geo::dist([end[0], end[1]], [target[0], target[1]])
                        + 0.05 * wrap_angle(end[2] - target[2]).abs();
                    (d, seg, end)
                })
                .collect();
            candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
            for (_, seg, end) in candidates {
                match self.plan_from(end, target) {
                    Ok(rest) => {
                        let mut all = vec![seg];
                        all.extend(rest);
                        return Ok(all);
                    }
                    Err(e) => err = e,
                }
            }
        }
        Err(err)
    }

    /// The object's centre along a plan (every ~1 cm of each push), for plots.
    pub(super) fn object_path(&self, segments: &[Segment]) -> Vec<[f64; 2]> {
        let mut out = Vec::new();
        for seg in segments {
            let step = (seg.path.len() / 40).max(1);
            let pts: Vec<&[f64; 2]> = seg.path.iter().step_by(step).collect();
            for w in pts.windows(2) {
                let h = (w[1][1] - w[0][1]).atan2(w[1][0] - w[0][0]);
                let o = self.pusher.object_pose([w[0][0], w[0][1], h], seg.side);
                out.push([o[0], o[1]]);
            }
        }
        out
    }

    /// A push of constant curvature κ on side `s` from object pose `o`, if collision-free:
    /// the segment and the object's pose at its end (forward integration of the robot).
    pub(super) fn preemptive_push(&self, o: Pose, s: usize, kappa: f64) -> Option<(Segment, Pose)> {
        let start = self.pusher.robot_pose(o, s);
        let behind =
            [start[0] - self.pusher.approach_m * start[2].cos(), start[1] - self.pusher.approach_m * start[2].sin()];
        if !self.grid.disc_free(behind, self.pusher.robot_radius)
            || !self.grid.disc_free([start[0], start[1]], self.pusher.robot_radius)
        {
            return None; // no room for the robot at that side
        }
        let n = 30;
        let ds = PREEMPTIVE_LENGTH_M / n as f64;
        let mut pose = start;
        let mut path = vec![[pose[0], pose[1]]];
        for _ in 0..n {
            pose[0] += ds * (pose[2] + 0.5 * kappa * ds).cos();
            pose[1] += ds * (pose[2] + 0.5 * kappa * ds).sin();
            pose[2] += kappa * ds;
            let obj = self.pusher.object_pose(pose, s);
            if !self.grid.disc_free([pose[0], pose[1]], self.pusher.robot_radius)
                || self.grid.polygon_collides(&self.pusher.outline, obj)
            {
                return None;
            }
            path.push([pose[0], pose[1]]);
        }
        Some((Segment { side: s, path, start, preemptive: true }, self.pusher.object_pose(pose, s)))
    }

    /// Layers 1 and 2 of the planner from object pose `o` to `target`.
    pub(super) fn plan_from(&mut self, o: Pose, target: [f64; 3]) -> Result<Vec<Segment>, PlanError> {
        self.report.plans += 1;
        let done = geo::dist([o[0], o[1]], [target[0], target[1]]) <= self.tolerance.0 * 0.5
            && wrap_angle(o[2] - target[2]).abs() <= self.tolerance.1 * 0.5;
        if done {
            return Ok(Vec::new());
        }
        let thesis = |me: &mut Self| {
            let rrt = RrtParams {
                radius: me.circumradius + me.p.clearance_margin_m,
                seed: me.rng.gen(),
                ..RrtParams::default()
            };
            let plan = rrt_star::plan(&me.grid, [o[0], o[1]], [target[0], target[1]], &rrt).and_then(|path| {
                let gamma = rrt_star::densify(&path.points, WAYPOINT_SPACING_M);
                let sp = SearchParams { max_expansions: me.p.planner_expansions, ..SearchParams::default() };
                search(&me.grid, &me.pusher, &gamma, o, target, &sp)
            })?;
            Ok(plan
                .pushes
                .iter()
                .map(|p| {
                    let n = ((p.path.length() / 0.005).ceil() as usize).max(2);
                    let path = p.path.poses(n).iter().map(|q| [q[0], q[1]]).collect();
                    Segment { side: p.side, path, start: p.path.start, preemptive: false }
                })
                .collect())
        };
        // Beyond the thesis: the search over the object's whole pose ([`lattice`]).
        let whole_pose = |me: &mut Self| {
            let plan = lattice::search(&me.grid, &me.pusher, o, target, &LatticeParams::default())?;
            me.report.lattice_plans += 1;
            Ok(plan
                .pushes
                .iter()
                .map(|p| Segment {
                    side: p.side,
                    path: rrt_star::densify(&p.robot.iter().map(|r| [r[0], r[1]]).collect::<Vec<_>>(), 0.005),
                    start: p.robot[0],
                    preemptive: false,
                })
                .collect())
        };
        let segments = match self.p.planner {
            PushPlanner::Thesis => thesis(self),
            PushPlanner::Lattice => whole_pose(self),
            PushPlanner::Auto => match whole_pose(self) {
                Err(PlanError::NoPushSequence { .. }) => thesis(self),
                r => r,
            },
        };
        if segments.is_err() {
            self.report.plan_failures += 1;
        }
        segments
    }
}
