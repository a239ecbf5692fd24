//! The goto task: every robot to its own goal; done when all are within the tolerances.

use crate::{Coordinator, CoordinatorStep};
use mechanics::kinematics::wrap_angle;
use protocol::scenario::TaskSpec;
use protocol::{Metrics, WorldFrame};

impl Coordinator {
    pub(crate) fn step_goto(&mut self, frame: &WorldFrame, out_of_time: bool) -> CoordinatorStep {
        let TaskSpec::Goto { tolerance_m, heading_tolerance_rad } = self.sc.task else { unreachable!("goto scenario") };
        let errors = self.goal_errors(frame);
        let mut all = true;
        for (i, (d, h)) in errors.iter().enumerate() {
            let ok = *d <= tolerance_m && h.is_none_or(|h| h <= heading_tolerance_rad);
            if ok && self.reached[i].is_none() {
                self.reached[i] = Some(frame.time_s);
            }
            all &= ok;
        }
        if !(all || out_of_time) {
            let kind = self.current.clone();
            return self.advance(frame, kind, None);
        }
        let reason =
            if all { "every robot at its goal".to_string() } else { format!("time limit {} s", self.sc.time.limit_s) };
        let metrics = self.goto_metrics(&errors);
        let summary = self.summarize(frame, all, reason, metrics);
        self.end(frame, summary)
    }

    /// Position and heading errors of every robot against its goal.
    pub(crate) fn goal_errors(&self, frame: &WorldFrame) -> Vec<(f64, Option<f64>)> {
        self.sc
            .robots
            .iter()
            .map(|r| match (frame.robot(r.id), r.goal) {
                (Some(s), Some(g)) => {
                    ((s.pose.x - g.x).hypot(s.pose.y - g.y), g.theta.map(|t| wrap_angle(s.pose.theta - t).abs()))
                }
                _ => (f64::INFINITY, None),
            })
            .collect()
    }

    fn goto_metrics(&self, errors: &[(f64, Option<f64>)]) -> Metrics {
        let d: Vec<f64> = errors.iter().map(|e| e.0).collect();
        let h: Vec<f64> = errors.iter().filter_map(|e| e.1).collect();
        let times: Vec<f64> = self.reached.iter().flatten().copied().collect();
        Metrics {
            final_position_error_max_m: Some(d.iter().cloned().fold(0.0, f64::max)),
            final_position_error_mean_m: Some(d.iter().sum::<f64>() / d.len().max(1) as f64),
            final_heading_error_max_rad: (!h.is_empty()).then(|| h.iter().cloned().fold(0.0, f64::max)),
            mean_time_to_goal_s: (!times.is_empty()).then(|| times.iter().sum::<f64>() / times.len() as f64),
            robots_at_goal: Some(self.reached.iter().filter(|r| r.is_some()).count() as u32),
            ..Metrics::default()
        }
    }
}
