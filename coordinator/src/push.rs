//! The push task (thesis ch. 2): judged from the pushing robot's phase, relayed in the
//! frame, and the object's pose against the target.

use crate::{Coordinator, CoordinatorStep};
use mechanics::kinematics::pose_error;
use protocol::scenario::TaskSpec;
use protocol::{Metrics, Phase, WorldFrame};

impl Coordinator {
    /// Single-robot pushing: the run ends when the robot's behaviour reports `done`
    /// (plan executed) or `failed`, or at the time limit; it succeeds when the object
    /// ended within the task's tolerances of the target.
    pub(crate) fn step_push(&mut self, frame: &WorldFrame, out_of_time: bool) -> CoordinatorStep {
        let TaskSpec::Push { robot, object, target, tolerance_m, heading_tolerance_rad } = self.sc.task.clone() else {
            unreachable!("push scenario")
        };
        let me = frame.robot(robot);
        let phase = me.and_then(|r| r.phase);
        let (done, failed) = (phase == Some(Phase::Done), phase == Some(Phase::Failed));
        let lost = !self.in_service(robot, frame.time_s);
        if !(done || failed || lost || out_of_time) {
            let kind = self.current.clone();
            return self.advance(frame, kind, None);
        }
        let o = frame.objects.iter().find(|o| o.id == object);
        let (pos_err, rot_err) =
            o.map_or((f64::INFINITY, f64::INFINITY), |o| pose_error([o.pose.x, o.pose.y, o.pose.theta], target));
        let within = pos_err <= tolerance_m && rot_err <= heading_tolerance_rad;
        let success = done && within && !lost;
        if success {
            self.reached[0] = Some(frame.time_s);
        }
        let reason = if lost {
            let at = self.events.iter().rev().find(|e| e.robot == robot).map_or(frame.time_s, |e| e.time_s);
            format!("robot {robot}, the pushing robot, lost at t = {at:.2} s")
        } else if failed {
            match me.and_then(|r| r.failure.as_deref()) {
                Some(why) => format!("the pushing behaviour failed: {why}"),
                None => "the pushing behaviour failed".to_string(),
            }
        } else if done && !within {
            format!(
                "plan executed, but the object ended {pos_err:.3} m and {rot_err:.3} rad from the target \
                 (tolerance {tolerance_m} m, {heading_tolerance_rad} rad)"
            )
        } else if done {
            "object at the target".to_string()
        } else {
            format!("time limit {} s", self.sc.time.limit_s)
        };
        let metrics = Metrics {
            plan_executed: Some(u8::from(done)),
            final_position_error_m: Some(pos_err),
            final_orientation_error_rad: Some(rot_err),
            total_time_s: Some(frame.time_s),
            report: self.report.clone(),
            ..Metrics::default()
        };
        let summary = self.summarize(frame, success, reason, metrics);
        self.end(frame, summary)
    }
}
