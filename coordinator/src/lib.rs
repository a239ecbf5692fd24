//! The task layer as a pure step function: it turns the scenario into the task, watches
//! the frames, decides success or failure and builds the run summary.

use mechanics::kinematics::wrap_angle;
use protocol::scenario::{Scenario, TaskSpec};
use protocol::{RobotGoal, RunSummary, TargetResult, Task, TaskKind, TickAck, WorldFrame};
use serde_json::{json, Map, Value};

pub struct Coordinator {
    sc: Scenario,
    reached: Vec<Option<f64>>,
    summary: Option<RunSummary>,
    current: TaskKind,
    version: u64,
}

/// What the coordinator publishes after frame k.
pub struct CoordinatorStep {
    /// Tick k + 1 may run, under this task version.
    pub ack: TickAck,
    /// The new task, when it changed.
    pub task: Option<Task>,
    /// Set once, when the run ends.
    pub summary: Option<RunSummary>,
}

impl Coordinator {
    pub fn new(sc: Scenario) -> Self {
        let n = sc.robots.len();
        let mut c = Self { sc, reached: vec![None; n], summary: None, current: TaskKind::Idle, version: 1 };
        c.current = c.kind();
        c
    }

    /// The task in force, stamped for tick `seq` (heartbeats, late joiners).
    pub fn task(&self, seq: u64) -> Task {
        Task { seq, time_s: seq as f64 * self.sc.time.tick_s, version: self.version, kind: self.current.clone() }
    }

    /// The acknowledgement that lets tick 0 run.
    pub fn initial_ack(&self) -> TickAck {
        TickAck { seq: 0, time_s: 0.0, task_version: self.version }
    }

    pub fn scenario(&self) -> &Scenario {
        &self.sc
    }

    fn kind(&self) -> TaskKind {
        match &self.sc.task {
            TaskSpec::Goto { tolerance_m, heading_tolerance_rad } => TaskKind::Goto {
                goals: self
                    .sc
                    .robots
                    .iter()
                    .filter_map(|r| r.goal.map(|g| RobotGoal { robot: r.id, x: g.x, y: g.y, theta: g.theta }))
                    .collect(),
                tolerance_m: *tolerance_m,
                heading_tolerance_rad: *heading_tolerance_rad,
            },
        }
    }

    /// The task for tick 0, published before the first frame.
    pub fn initial_task(&self) -> Task {
        self.task(0)
    }

    fn advance(&mut self, frame: &WorldFrame, kind: TaskKind, summary: Option<RunSummary>) -> CoordinatorStep {
        let seq = frame.seq + 1;
        let changed = kind != self.current;
        if changed {
            self.current = kind;
            self.version += 1;
        }
        CoordinatorStep {
            ack: TickAck { seq, time_s: seq as f64 * self.sc.time.tick_s, task_version: self.version },
            task: changed.then(|| self.task(seq)),
            summary,
        }
    }

    /// Position and heading errors of every robot against its goal.
    fn errors(&self, frame: &WorldFrame) -> Vec<(f64, Option<f64>)> {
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

    pub fn step(&mut self, frame: &WorldFrame) -> CoordinatorStep {
        if self.summary.is_some() {
            return self.advance(frame, TaskKind::Done, None);
        }
        let TaskSpec::Goto { tolerance_m, heading_tolerance_rad } = self.sc.task;
        let errors = self.errors(frame);
        let mut all = true;
        for (i, (d, h)) in errors.iter().enumerate() {
            let ok = *d <= tolerance_m && h.is_none_or(|h| h <= heading_tolerance_rad);
            if ok && self.reached[i].is_none() {
                self.reached[i] = Some(frame.time_s);
            }
            all &= ok;
        }
        let out_of_time = frame.time_s >= self.sc.time.limit_s;
        if !(all || out_of_time) {
            let kind = self.current.clone();
            return self.advance(frame, kind, None);
        }
        let reason =
            if all { "every robot at its goal".to_string() } else { format!("time limit {} s", self.sc.time.limit_s) };
        let summary = self.summarize(frame, all, reason, &errors);
        self.summary = Some(summary.clone());
        self.advance(frame, TaskKind::Done, Some(summary))
    }

    fn summarize(
        &self,
        frame: &WorldFrame,
        success: bool,
        reason: String,
        errors: &[(f64, Option<f64>)],
    ) -> RunSummary {
        let d: Vec<f64> = errors.iter().map(|e| e.0).collect();
        let mut metrics = Map::new();
        let max = d.iter().cloned().fold(0.0, f64::max);
        let mean = d.iter().sum::<f64>() / d.len().max(1) as f64;
        metrics.insert("final_position_error_max_m".into(), json!(max));
        metrics.insert("final_position_error_mean_m".into(), json!(mean));
        let h: Vec<f64> = errors.iter().filter_map(|e| e.1).collect();
        if !h.is_empty() {
            metrics.insert("final_heading_error_max_rad".into(), json!(h.iter().cloned().fold(0.0, f64::max)));
        }
        let times: Vec<f64> = self.reached.iter().flatten().copied().collect();
        if !times.is_empty() {
            metrics.insert("mean_time_to_goal_s".into(), json!(times.iter().sum::<f64>() / times.len() as f64));
        }
        metrics.insert(
            "robots_at_goal".into(),
            Value::from(errors.len() - self.reached.iter().filter(|r| r.is_none()).count()),
        );
        RunSummary {
            scenario: self.sc.name.clone(),
            seed: self.sc.seed,
            success,
            reason,
            sim_time_s: frame.time_s,
            wall_time_s: 0.0,
            ticks: frame.seq,
            robots: self.sc.robots.len() as u32,
            processes: 0,
            targets: self
                .sc
                .robots
                .iter()
                .zip(&self.reached)
                .map(|(r, t)| TargetResult {
                    name: match r.goal {
                        Some(g) => format!("robot {} -> ({:.3}, {:.3})", r.id, g.x, g.y),
                        None => format!("robot {}", r.id),
                    },
                    reached_at_s: *t,
                })
                .collect(),
            metrics,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{Pose2, RobotState, Twist2};

    fn scenario() -> Scenario {
        protocol::scenario::parse(
            "t.toml",
            "name = \"t\"\n[time]\nlimit_s = 1.0\n[arena]\nx = [-1.0, 1.0]\ny = [-1.0, 1.0]\n[task]\nmode = \"goto\"\n[[robots]]\npose = [0.0, 0.0]\ngoal = [0.5, 0.0]\n[[robots]]\npose = [0.0, 0.5]\ngoal = [0.0, 0.5, 1.0]\n",
        )
        .unwrap()
    }

    fn frame(seq: u64, poses: &[Pose2]) -> WorldFrame {
        WorldFrame {
            seq,
            time_s: seq as f64 * 0.05,
            task_version: 1,
            robots: poses
                .iter()
                .enumerate()
                .map(|(i, p)| RobotState { id: i as u32, pose: *p, twist: Twist2::default() })
                .collect(),
            objects: vec![],
        }
    }

    #[test]
    fn succeeds_when_every_robot_is_at_its_goal() {
        let mut c = Coordinator::new(scenario());
        assert_eq!(c.initial_task().seq, 0);
        let s = c.step(&frame(3, &[Pose2::new(0.49, 0.0, 0.0), Pose2::new(0.0, 0.5, 0.0)]));
        assert!(s.summary.is_none(), "robot 1's heading is off");
        assert_eq!(s.ack.seq, 4);
        assert_eq!(s.ack.task_version, 1);
        assert!(s.task.is_none(), "the task did not change");
        let s = c.step(&frame(4, &[Pose2::new(0.49, 0.0, 0.0), Pose2::new(0.0, 0.5, 0.95)]));
        let sum = s.summary.expect("done");
        assert!(sum.success);
        assert_eq!(sum.targets[0].reached_at_s, Some(3.0 * 0.05));
        assert_eq!(sum.targets[1].reached_at_s, Some(4.0 * 0.05));
        let done = s.task.expect("the task changed to done");
        assert_eq!((done.kind, done.version, done.seq), (TaskKind::Done, 2, 5));
        assert_eq!(s.ack.task_version, 2);
    }

    #[test]
    fn fails_at_the_time_limit() {
        let mut c = Coordinator::new(scenario());
        let s = c.step(&frame(20, &[Pose2::new(0.0, 0.0, 0.0), Pose2::new(0.0, 0.5, 1.0)]));
        let sum = s.summary.expect("time is up");
        assert!(!sum.success);
        assert!(sum.reason.contains("time limit"));
        assert_eq!(sum.targets[0].reached_at_s, None);
    }
}
