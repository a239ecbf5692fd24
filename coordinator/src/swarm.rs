//! The swarm task (thesis ch. 4): the density steered round the object by the direction
//! law and the potential field (§4.2.2), targets advanced as the object reaches them, the
//! run stalled or timed out, and the consensus estimate's error measured.

use crate::{Coordinator, CoordinatorStep};
use ::swarm::consensus;
use ::swarm::potential::{self, Field};
use protocol::scenario::{MeanSource, TaskSpec};
use protocol::{Density, Metrics, RobotState, TaskKind, WorldFrame};

/// How far the object must move to count as moving for `task.stall_s`, m.
pub(crate) const STALL_MOVE_M: f64 = 0.01;

fn mean<'a>(robots: impl Iterator<Item = &'a RobotState> + Clone) -> [f64; 2] {
    let n = robots.clone().count().max(1) as f64;
    [robots.clone().map(|r| r.pose.x).sum::<f64>() / n, robots.map(|r| r.pose.y).sum::<f64>() / n]
}

/// The mean of the robots that cover the density: those behind the object, whom the
/// per-robot field leaves to their centroid, weighted by `potential::covering_weight`.
/// The robots it is taking round the object do not follow the density, and counting
/// them would hold the density beside the object while those behind it could already
/// push. The exact average of the signal the agents' consensus tracks, through the same
/// `consensus::steering_mean`, so both modes steer by one definition.
fn covering_mean<'a>(
    robots: impl Iterator<Item = &'a RobotState> + Clone,
    p_o: [f64; 2],
    v_des: [f64; 2],
    field: &Field,
    spread: f64,
) -> [f64; 2] {
    let n = robots.clone().count();
    let mut avg = [0.0; 5];
    for r in robots {
        let p = [r.pose.x, r.pose.y];
        let s = consensus::robot_signal(p, p_o, v_des, field, true);
        for k in 0..5 {
            avg[k] += s[k] / n as f64;
        }
    }
    consensus::steering_mean(&avg, n, true, p_o, spread)
}

impl Coordinator {
    pub(crate) fn step_swarm(&mut self, frame: &WorldFrame, out_of_time: bool) -> CoordinatorStep {
        let TaskSpec::Swarm {
            targets,
            tolerance_m,
            object,
            mean: source,
            delta_path_m,
            delta_object_size_m,
            stall_s,
            ..
        } = self.sc.task.clone()
        else {
            unreachable!("swarm scenario")
        };
        let TaskKind::Swarm { active, .. } = self.current else { unreachable!("swarm scenario, swarm task") };
        if source == MeanSource::Consensus {
            self.track_consensus(frame);
        }
        let mut active = active;
        let p_obj = frame.objects.iter().find(|o| o.id == object).map(|o| [o.pose.x, o.pose.y]);
        if let Some(o) = p_obj {
            if let Some(t) = targets.get(active) {
                if (o[0] - t[0]).hypot(o[1] - t[1]) < tolerance_m {
                    self.reached[active] = Some(frame.time_s);
                    active += 1;
                }
            }
        }
        let all = active >= targets.len();
        let stalled = stall_s.filter(|_| !all).zip(p_obj).and_then(|(s, o)| self.stalled_for(o, frame.time_s, s));
        if !(all || out_of_time || stalled.is_some()) {
            let kind = self.kind(active);
            return self.advance(frame, kind, None);
        }
        let reason = if all {
            "every target reached".to_string()
        } else if let Some(s) = stalled {
            format!(
                "stalled: the object moved less than {STALL_MOVE_M} m in {s} s, at target {} of {}",
                active + 1,
                targets.len()
            )
        } else {
            format!("time limit {} s at target {} of {}", self.sc.time.limit_s, active + 1, targets.len())
        };
        let mut metrics = Metrics {
            targets_reached: Some(active.min(targets.len()) as u32),
            r_man_m: Some(self.r_man()),
            ..Metrics::default()
        };
        if all {
            metrics.total_time_s = Some(frame.time_s);
            // δ = T_M / (l_M / s_O), thesis §4.3.2.
            metrics.delta_s = delta_path_m.zip(delta_object_size_m).map(|(l, s)| frame.time_s / (l / s));
        }
        if !self.consensus_error.is_empty() {
            let e = &self.consensus_error;
            metrics.consensus_error_mean_m = Some(e.iter().sum::<f64>() / e.len() as f64);
            metrics.consensus_error_max_m = Some(e.iter().cloned().fold(0.0, f64::max));
            // The worst ticks are the start-up transient (each estimate starts
            // from its own robot's signal); the 99th percentile is past it.
            metrics.consensus_error_p99_m = Some(mechanics::stats::nearest_rank(&mut e.clone(), 0.99));
        }
        let summary = self.summarize(frame, all, reason, metrics);
        self.end(frame, summary)
    }

    /// The density of tick `seq` from a frame, when the coordinator computes the mean.
    pub(crate) fn density_for(&self, frame: &WorldFrame, seq: u64) -> Option<Density> {
        let TaskKind::Swarm { r_man, params, consensus: false, .. } = &self.current else {
            return None;
        };
        let (p_mean, p_o, v_des) = self.steering_mean(frame)?;
        let (u, _) = potential::u_swarm(p_mean, p_o, v_des, &Field::thesis(*r_man));
        let g = potential::density(p_mean, p_o, u, params.dt_s, params.sigma_x, params.sigma_y);
        Some(Density {
            seq,
            time_s: seq as f64 * self.sc.time.tick_s,
            center: g.center,
            sigma_x: g.sigma_x,
            sigma_y: g.sigma_y,
            theta: g.theta,
            mean: p_mean,
        })
    }

    /// `Some(stall_s)` once the object, at `p` at time `t`, has moved less than
    /// `STALL_MOVE_M` for `stall_s`.
    fn stalled_for(&mut self, p: [f64; 2], t: f64, stall_s: f64) -> Option<f64> {
        match self.stall_anchor {
            Some((a, t0)) if (p[0] - a[0]).hypot(p[1] - a[1]) < STALL_MOVE_M => (t - t0 >= stall_s).then_some(stall_s),
            _ => {
                self.stall_anchor = Some((p, t));
                None
            }
        }
    }

    /// The arena's diagonal: no two robots are further apart (`consensus::steering_mean`).
    fn spread(&self) -> f64 {
        let a = &self.sc.arena;
        (a.x[1] - a.x[0]).hypot(a.y[1] - a.y[0])
    }

    /// The robots that make up the swarm at `frame`: all but those whose agent is lost
    /// or down by the crash schedule. A dead robot no longer follows the density, and
    /// counting it in the mean (4.4) would pull the density towards where it stopped.
    /// Every robot when none is in service.
    fn swarm_robots<'a>(&'a self, frame: &'a WorldFrame) -> impl Iterator<Item = &'a RobotState> + Clone + 'a {
        let serving = move |r: &&RobotState| self.in_service(r.id, frame.time_s);
        let any = frame.robots.iter().any(|r| serving(&r));
        frame.robots.iter().filter(move |r| !any || serving(r))
    }

    /// The true mean the swarm steers by (all robots', or the covering robots'), the
    /// object's position and the direction law's v_des; `None` without an object or target.
    fn steering_mean(&self, frame: &WorldFrame) -> Option<([f64; 2], [f64; 2], [f64; 2])> {
        let TaskKind::Swarm { object, targets, active, r_man, params, .. } = &self.current else {
            return None;
        };
        let o = frame.objects.iter().find(|o| o.id == *object)?;
        let p_o = [o.pose.x, o.pose.y];
        let v_des = potential::direction(*targets.get(*active)?, p_o);
        let robots = self.swarm_robots(frame);
        let m = if params.covering_mean {
            covering_mean(robots, p_o, v_des, &Field::thesis(*r_man), self.spread())
        } else {
            mean(robots)
        };
        Some((m, p_o, v_des))
    }

    /// Consensus mode: how far the means the agents steered by (from their beacons, made
    /// at the previous frame) were from the true one at that frame.
    fn track_consensus(&mut self, frame: &WorldFrame) {
        let TaskKind::Swarm { params, .. } = &self.current else { return };
        let covering = params.covering_mean;
        let (prev, now) = (self.prev_mean, self.steering_mean(frame).map(|s| (s.0, s.1)));
        self.prev_mean = now;
        // The beacons were made relative to the object where it was then.
        let Some((m, p_o)) = prev else { return };
        let (n, spread) = (frame.robots.len(), self.spread());
        let worst = frame
            .robots
            .iter()
            .filter_map(|r| r.beacon)
            .map(|b| {
                let e = consensus::steering_mean(&b.estimate(), n, covering, p_o, spread);
                (e[0] - m[0]).hypot(e[1] - m[1])
            })
            .fold(None, |a: Option<f64>, e| Some(a.map_or(e, |a| a.max(e))));
        if let Some(e) = worst {
            self.consensus_error.push(e);
        }
    }
}
