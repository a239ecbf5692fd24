//! The task layer as a pure step function: it turns the scenario into the task, watches
//! the frames, steers the swarm's density (thesis §4.2.2: direction law, potential field),
//! advances targets, decides success or failure and builds the run summary.

use mechanics::kinematics::{pose_error, wrap_angle};
use protocol::scenario::{MeanSource, Scenario, TaskSpec};
use protocol::{
    AgentStatus, Density, PushReport, RobotGoal, RunSummary, TargetResult, Task, TaskKind, TickAck, WorldFrame,
};
use serde_json::{json, Map, Value};
use swarm::consensus;
use swarm::potential::{self, Field};

pub struct Coordinator {
    sc: Scenario,
    /// When each target (robot goal or object target) was first reached.
    reached: Vec<Option<f64>>,
    summary: Option<RunSummary>,
    current: TaskKind,
    version: u64,
    consensus_error: Vec<f64>,
    /// The true steering mean of the previous frame and the object's position then:
    /// what this frame's beacons (sent with the answers to that frame) estimate, and the
    /// origin they were made relative to.
    prev_mean: Option<([f64; 2], [f64; 2])>,
    /// The pushing robot's latest report (single-robot pushing).
    report: Option<PushReport>,
    /// Swarm pushing: where the object was when it last moved by `STALL_MOVE_M`, and when.
    stall_anchor: Option<([f64; 2], f64)>,
}

/// How far the object must move to count as moving for `task.stall_s`, m.
const STALL_MOVE_M: f64 = 0.01;

/// Ticks between two publications of an unchanged task (a heartbeat for agents that
/// join a real-time run late).
pub const TASK_HEARTBEAT: u64 = 20;

/// What the coordinator publishes after frame k.
pub struct CoordinatorStep {
    /// Tick k + 1 may run, under this task version.
    pub ack: TickAck,
    /// The task, when it changed, and every [`TASK_HEARTBEAT`] ticks.
    pub task: Option<Task>,
    /// The density of tick k + 1 (swarm task, coordinator-computed mean).
    pub density: Option<Density>,
    /// Set once, when the run ends.
    pub summary: Option<RunSummary>,
}

fn mean(frame: &WorldFrame) -> [f64; 2] {
    let n = frame.robots.len().max(1) as f64;
    [frame.robots.iter().map(|r| r.pose.x).sum::<f64>() / n, frame.robots.iter().map(|r| r.pose.y).sum::<f64>() / n]
}

/// The mean of the robots that cover the density: those behind the object, whom the
/// per-robot field leaves to their centroid, weighted by `potential::covering_weight`.
/// The robots it is taking round the object do not follow the density, and counting
/// them would hold the density beside the object while those behind it could already
/// push. The exact average of the signal the agents' consensus tracks, through the same
/// `consensus::steering_mean`, so both modes steer by one definition.
fn covering_mean(frame: &WorldFrame, p_o: [f64; 2], v_des: [f64; 2], field: &Field, spread: f64) -> [f64; 2] {
    let n = frame.robots.len();
    let mut avg = [0.0; 5];
    for r in &frame.robots {
        let p = [r.pose.x, r.pose.y];
        let s = consensus::robot_signal(p, p_o, v_des, field, true);
        for k in 0..5 {
            avg[k] += s[k] / n as f64;
        }
    }
    consensus::steering_mean(&avg, n, true, p_o, spread)
}

impl Coordinator {
    pub fn new(sc: Scenario) -> Self {
        let n = match &sc.task {
            TaskSpec::Goto { .. } => sc.robots.len(),
            TaskSpec::Swarm { targets, .. } => targets.len(),
            TaskSpec::Push { .. } => 1,
        };
        let mut c = Self {
            sc,
            reached: vec![None; n],
            summary: None,
            current: TaskKind::Idle,
            version: 1,
            consensus_error: Vec::new(),
            prev_mean: None,
            stall_anchor: None,
            report: None,
        };
        c.current = c.kind(0);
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

    fn kind(&self, active: usize) -> TaskKind {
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
            TaskSpec::Swarm {
                targets,
                tolerance_m,
                sigma_x,
                sigma_y,
                dt_s,
                mean,
                object,
                gain,
                robot_field,
                covering_mean,
                ..
            } => TaskKind::Swarm {
                object: *object,
                targets: targets.clone(),
                active,
                tolerance_m: *tolerance_m,
                r_man: self.r_man(),
                sigma_x: *sigma_x,
                sigma_y: *sigma_y,
                dt_s: *dt_s,
                consensus: *mean == MeanSource::Consensus,
                gain: *gain,
                robot_field: *robot_field,
                covering_mean: *covering_mean,
            },
            TaskSpec::Push { robot, object, target, .. } => {
                TaskKind::Push { robot: *robot, object: *object, target: *target }
            }
        }
    }

    /// An agent's status: the pushing robot's report goes into the summary. Wall-clock
    /// figures only; completion is judged from the frames.
    pub fn on_status(&mut self, status: &AgentStatus) {
        if let TaskSpec::Push { robot, .. } = &self.sc.task {
            if status.robot == *robot && status.report.is_some() {
                self.report.clone_from(&status.report);
            }
        }
    }

    /// r_man: radius of the smallest circle enclosing the pushed object (thesis §4.2.2).
    pub fn r_man(&self) -> f64 {
        match &self.sc.task {
            TaskSpec::Swarm { object, .. } => self
                .sc
                .objects
                .get(*object as usize)
                .map_or(0.0, |o| mechanics::geometry::enclosing_circle(&o.shape.outline()).1),
            _ => 0.0,
        }
    }

    /// The task for tick 0, published before the first frame.
    pub fn initial_task(&self) -> Task {
        self.task(0)
    }

    /// The density for tick 0, from the scenario's initial poses.
    pub fn initial_density(&self) -> Option<Density> {
        let frame = WorldFrame {
            seq: 0,
            time_s: 0.0,
            task_version: self.version,
            robots: self
                .sc
                .robots
                .iter()
                .map(|r| protocol::RobotState {
                    id: r.id,
                    pose: protocol::Pose2::new(r.pose[0], r.pose[1], r.pose[2]),
                    twist: Default::default(),
                    beacon: None,
                    phase: None,
                })
                .collect(),
            objects: self
                .sc
                .objects
                .iter()
                .enumerate()
                .map(|(i, o)| protocol::ObjectState {
                    id: i as u32,
                    pose: protocol::Pose2::new(o.pose[0], o.pose[1], o.pose[2]),
                    twist: Default::default(),
                })
                .collect(),
        };
        self.density_for(&frame, 0)
    }

    /// The density of tick `seq` from a frame, when the coordinator computes the mean.
    fn density_for(&self, frame: &WorldFrame, seq: u64) -> Option<Density> {
        let TaskKind::Swarm { r_man, sigma_x, sigma_y, dt_s, consensus: false, .. } = &self.current else {
            return None;
        };
        let (p_mean, p_o, v_des) = self.steering_mean(frame)?;
        let (u, _) = potential::u_swarm(p_mean, p_o, v_des, &Field::thesis(*r_man));
        let g = potential::density(p_mean, p_o, u, *dt_s, *sigma_x, *sigma_y);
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

    fn advance(&mut self, frame: &WorldFrame, kind: TaskKind, summary: Option<RunSummary>) -> CoordinatorStep {
        let seq = frame.seq + 1;
        let changed = kind != self.current;
        if changed {
            self.current = kind;
            self.version += 1;
        }
        CoordinatorStep {
            ack: TickAck { seq, time_s: seq as f64 * self.sc.time.tick_s, task_version: self.version },
            task: (changed || seq.is_multiple_of(TASK_HEARTBEAT)).then(|| self.task(seq)),
            density: if summary.is_none() { self.density_for(frame, seq) } else { None },
            summary,
        }
    }

    /// Position and heading errors of every robot against its goal.
    fn goal_errors(&self, frame: &WorldFrame) -> Vec<(f64, Option<f64>)> {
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
        let out_of_time = frame.time_s >= self.sc.time.limit_s;
        match self.sc.task.clone() {
            TaskSpec::Goto { tolerance_m, heading_tolerance_rad } => {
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
                let reason = if all {
                    "every robot at its goal".to_string()
                } else {
                    format!("time limit {} s", self.sc.time.limit_s)
                };
                let metrics = self.goto_metrics(&errors);
                let summary = self.summarize(frame, all, reason, metrics);
                self.summary = Some(summary.clone());
                self.advance(frame, TaskKind::Done, Some(summary))
            }
            TaskSpec::Swarm {
                targets,
                tolerance_m,
                object,
                mean: source,
                delta_path_m,
                delta_object_size_m,
                stall_s,
                ..
            } => {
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
                let stalled =
                    stall_s.filter(|_| !all).zip(p_obj).and_then(|(s, o)| self.stalled_for(o, frame.time_s, s));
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
                let mut metrics = Map::new();
                if all {
                    metrics.insert("total_time_s".into(), json!(frame.time_s));
                    if let (Some(l), Some(s)) = (delta_path_m, delta_object_size_m) {
                        // δ = T_M / (l_M / s_O), thesis §4.3.2.
                        metrics.insert("delta_s".into(), json!(frame.time_s / (l / s)));
                    }
                }
                metrics.insert("targets_reached".into(), json!(active.min(targets.len())));
                metrics.insert("r_man_m".into(), json!(self.r_man()));
                if !self.consensus_error.is_empty() {
                    let e = &self.consensus_error;
                    metrics.insert("consensus_error_mean_m".into(), json!(e.iter().sum::<f64>() / e.len() as f64));
                    metrics.insert("consensus_error_max_m".into(), json!(e.iter().cloned().fold(0.0, f64::max)));
                    // The worst ticks are the start-up transient (each estimate starts
                    // from its own robot's signal); the 99th percentile is past it.
                    let (_, p99) = mechanics::stats::median_p99(&mut e.clone());
                    metrics.insert("consensus_error_p99_m".into(), json!(p99));
                }
                let summary = self.summarize(frame, all, reason, metrics);
                self.summary = Some(summary.clone());
                self.advance(frame, TaskKind::Done, Some(summary))
            }
            TaskSpec::Push { .. } => self.step_push(frame, out_of_time),
        }
    }

    /// Single-robot pushing: the run ends when the robot's behaviour reports `done`
    /// (plan executed) or `failed`, or at the time limit; it succeeds when the object
    /// ended within the task's tolerances of the target.
    fn step_push(&mut self, frame: &WorldFrame, out_of_time: bool) -> CoordinatorStep {
        let TaskSpec::Push { robot, object, target, tolerance_m, heading_tolerance_rad } = self.sc.task.clone() else {
            unreachable!("push scenario")
        };
        let phase = frame.robot(robot).and_then(|r| r.phase.clone()).unwrap_or_default();
        let (done, failed) = (phase == "done", phase.starts_with("failed"));
        if !(done || failed || out_of_time) {
            let kind = self.current.clone();
            return self.advance(frame, kind, None);
        }
        let o = frame.objects.iter().find(|o| o.id == object);
        let (pos_err, rot_err) =
            o.map_or((f64::INFINITY, f64::INFINITY), |o| pose_error([o.pose.x, o.pose.y, o.pose.theta], target));
        let within = pos_err <= tolerance_m && rot_err <= heading_tolerance_rad;
        let success = done && within;
        if success {
            self.reached[0] = Some(frame.time_s);
        }
        let reason = if failed {
            format!("the pushing behaviour {phase}")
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
        let mut metrics = Map::new();
        metrics.insert("plan_executed".into(), json!(u8::from(done)));
        metrics.insert("final_position_error_m".into(), json!(pos_err));
        metrics.insert("final_orientation_error_rad".into(), json!(rot_err));
        metrics.insert("total_time_s".into(), json!(frame.time_s));
        if let Some(r) = &self.report {
            if let Ok(Value::Object(m)) = serde_json::to_value(r) {
                metrics.extend(m);
            }
        }
        let summary = self.summarize(frame, success, reason, metrics);
        self.summary = Some(summary.clone());
        self.advance(frame, TaskKind::Done, Some(summary))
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

    /// The true mean the swarm steers by (all robots', or the covering robots'), the
    /// object's position and the direction law's v_des; `None` without an object or target.
    fn steering_mean(&self, frame: &WorldFrame) -> Option<([f64; 2], [f64; 2], [f64; 2])> {
        let TaskKind::Swarm { object, targets, active, r_man, covering_mean: covering, .. } = &self.current else {
            return None;
        };
        let o = frame.objects.iter().find(|o| o.id == *object)?;
        let p_o = [o.pose.x, o.pose.y];
        let v_des = potential::direction(*targets.get(*active)?, p_o);
        let m = if *covering {
            covering_mean(frame, p_o, v_des, &Field::thesis(*r_man), self.spread())
        } else {
            mean(frame)
        };
        Some((m, p_o, v_des))
    }

    /// Consensus mode: how far the means the agents steered by (from their beacons, made
    /// at the previous frame) were from the true one at that frame.
    fn track_consensus(&mut self, frame: &WorldFrame) {
        let TaskKind::Swarm { covering_mean: covering, .. } = &self.current else { return };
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
                let e = consensus::steering_mean(&b.estimate(), n, *covering, p_o, spread);
                (e[0] - m[0]).hypot(e[1] - m[1])
            })
            .fold(None, |a: Option<f64>, e| Some(a.map_or(e, |a| a.max(e))));
        if let Some(e) = worst {
            self.consensus_error.push(e);
        }
    }

    fn goto_metrics(&self, errors: &[(f64, Option<f64>)]) -> Map<String, Value> {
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
        metrics.insert("robots_at_goal".into(), Value::from(self.reached.iter().filter(|r| r.is_some()).count()));
        metrics
    }

    fn target_names(&self) -> Vec<String> {
        match &self.sc.task {
            TaskSpec::Goto { .. } => self
                .sc
                .robots
                .iter()
                .map(|r| match r.goal {
                    Some(g) => format!("robot {} -> ({:.3}, {:.3})", r.id, g.x, g.y),
                    None => format!("robot {}", r.id),
                })
                .collect(),
            TaskSpec::Swarm { targets, object, .. } => {
                targets.iter().map(|t| format!("object {object} -> ({:.3}, {:.3})", t[0], t[1])).collect()
            }
            TaskSpec::Push { object, target, .. } => {
                vec![format!("object {object} -> ({:.3}, {:.3}, {:.3})", target[0], target[1], target[2])]
            }
        }
    }

    fn summarize(&self, frame: &WorldFrame, success: bool, reason: String, metrics: Map<String, Value>) -> RunSummary {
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
                .target_names()
                .into_iter()
                .zip(&self.reached)
                .map(|(name, t)| TargetResult { name, reached_at_s: *t })
                .collect(),
            metrics,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{ObjectState, Pose2, RobotState, Twist2};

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
                .map(|(i, p)| RobotState {
                    id: i as u32,
                    pose: *p,
                    twist: Twist2::default(),
                    beacon: None,
                    phase: None,
                })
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

    fn swarm() -> Scenario {
        protocol::scenario::parse(
            "s.toml",
            "name = \"s\"\n[arena]\nx = [-2.0, 2.0]\ny = [-2.0, 2.0]\n[task]\nmode = \"swarm\"\ntargets = [[1.0, 0.0], [1.0, 1.0]]\nsigma_x = 0.1\nsigma_y = 0.1\ndelta_path_m = 2.0\ndelta_object_size_m = 0.4\n[[objects]]\nshape = { kind = \"rectangle\", width = 0.3, height = 0.4 }\npose = [0.0, 0.0, 0.0]\nmass = 0.5\nfloor_friction = 0.3\n[[robots]]\npose = [-0.5, 0.0]\n[[robots]]\npose = [-0.5, 0.2]\n",
        )
        .unwrap()
    }

    #[test]
    fn swarm_targets_advance_and_the_density_leads_the_mean() {
        let mut c = Coordinator::new(swarm());
        assert!((c.r_man() - 0.25).abs() < 1e-12, "half-diagonal of 0.3 x 0.4");
        let d0 = c.initial_density().expect("a density for tick 0");
        assert_eq!(d0.mean, [-0.5, 0.1]);
        let mut f = frame(10, &[Pose2::new(-0.5, 0.0, 0.0), Pose2::new(-0.5, 0.2, 0.0)]);
        f.objects = vec![ObjectState { id: 0, pose: Pose2::new(0.0, 0.0, 0.0), twist: Twist2::default() }];
        let s = c.step(&f);
        let d = s.density.expect("density");
        assert_eq!(d.seq, 11);
        // Behind the object (γ ≈ π), inside 110 % d_att: the magnetic zone pushes +x.
        assert!(d.center[0] > d.mean[0], "{d:?}");
        assert!(s.task.is_none());
        // The object reaches target 1: a new task version with the next target.
        f.seq = 11;
        f.time_s = 0.55;
        f.objects[0].pose = Pose2::new(0.95, 0.02, 0.0);
        let s = c.step(&f);
        let t = s.task.expect("target advanced");
        assert!(matches!(t.kind, TaskKind::Swarm { active: 1, .. }));
        f.seq = 12;
        f.time_s = 0.6;
        f.objects[0].pose = Pose2::new(1.0, 0.95, 0.0);
        let s = c.step(&f);
        let sum = s.summary.expect("all targets reached");
        assert!(sum.success);
        assert_eq!(sum.targets[0].reached_at_s, Some(0.55));
        assert!((sum.metrics["delta_s"].as_f64().unwrap() - 0.6 / 5.0).abs() < 1e-12);
    }

    /// A beacon is the estimate its agent made answering the previous frame, so it is
    /// judged against that frame's mean: exact beacons of a moving swarm give 0.
    #[test]
    fn consensus_error_compares_beacons_with_the_frame_they_answered() {
        let mut sc = swarm();
        if let protocol::scenario::TaskSpec::Swarm { mean, targets, .. } = &mut sc.task {
            *mean = MeanSource::Consensus;
            *targets = vec![[1.5, 0.0]];
        }
        sc.time.limit_s = 0.1;
        let mut c = Coordinator::new(sc);
        let at = |k: u64, beacon: Option<[f64; 2]>| {
            let x = 0.01 * k as f64;
            let mut f = frame(k, &[Pose2::new(-0.5 + x, 0.0, 0.0), Pose2::new(-0.5 + x, 0.2, 0.0)]);
            f.objects = vec![ObjectState { id: 0, pose: Pose2::new(x, 0.0, 0.0), twist: Twist2::default() }];
            for r in &mut f.robots {
                r.beacon = beacon.map(|m| protocol::Beacon { mean: m, degree: 1, covering: None });
            }
            f
        };
        c.step(&at(0, None));
        c.step(&at(1, Some([-0.5, 0.1]))); // the mean of frame 0
        let s = c.step(&at(2, Some([-0.49, 0.1]))); // the mean of frame 1
        let m = &s.summary.expect("time limit").metrics;
        // Against their own frame's mean they would be 1 cm off, the swarm's motion.
        assert!(m["consensus_error_max_m"].as_f64().unwrap() < 1e-12, "{m:?}");
    }

    /// With the covering mean the beacons are relative to the object where it was in the
    /// frame they answered: exact ones give 0 although the object moves 1 cm a frame (an
    /// origin one frame late would put them 7 mm off).
    #[test]
    fn covering_beacons_are_judged_relative_to_the_object_then() {
        let mut sc = swarm();
        if let protocol::scenario::TaskSpec::Swarm { mean, targets, robot_field, covering_mean, .. } = &mut sc.task {
            *mean = MeanSource::Consensus;
            *targets = vec![[1.5, 0.0]];
            *robot_field = true;
            *covering_mean = true;
        }
        sc.time.limit_s = 0.1;
        let mut c = Coordinator::new(sc);
        let field = Field::thesis(c.r_man());
        let place = |k: u64| {
            let x = 0.01 * k as f64;
            ([[-0.5 + x, 0.0], [-0.5 + x, 0.2], [x + 0.2, 0.45]], [x, 0.0])
        };
        let at = |k: u64| {
            let (robots, o) = place(k);
            let poses: Vec<Pose2> = robots.iter().map(|p| Pose2::new(p[0], p[1], 0.0)).collect();
            let mut f = frame(k, &poses);
            f.objects = vec![ObjectState { id: 0, pose: Pose2::new(o[0], o[1], 0.0), twist: Twist2::default() }];
            if k > 0 {
                // The exact average of the signals of frame k − 1.
                let (robots, o) = place(k - 1);
                let v = potential::direction([1.5, 0.0], o);
                let mut avg = [0.0; 5];
                for p in robots {
                    let w = potential::covering_weight(p, o, v, &field, potential::COVER_BAND_RAD);
                    let r = consensus::covering_signal(p, w, o);
                    for i in 0..5 {
                        avg[i] += r[i] / 3.0;
                    }
                }
                for r in &mut f.robots {
                    let covering = Some([avg[2], avg[3], avg[4]]);
                    r.beacon = Some(protocol::Beacon { mean: [avg[0], avg[1]], degree: 2, covering });
                }
            }
            f
        };
        c.step(&at(0));
        c.step(&at(1));
        let s = c.step(&at(2));
        let m = &s.summary.expect("time limit").metrics;
        assert!(m["consensus_error_max_m"].as_f64().unwrap() < 1e-12, "{m:?}");
    }

    /// `task.stall_s`: an object that creeps (under 1 cm) for that long ends the run as
    /// stalled; one that keeps moving does not, and without the setting nothing stalls.
    #[test]
    fn an_object_that_does_not_move_stalls_the_run() {
        let run = |stall_s: Option<f64>, step_m: f64| {
            let mut sc = swarm();
            if let protocol::scenario::TaskSpec::Swarm { stall_s: s, .. } = &mut sc.task {
                *s = stall_s;
            }
            sc.time.limit_s = 100.0;
            let mut c = Coordinator::new(sc);
            for k in 0..=40 {
                let mut f = frame(k, &[Pose2::new(-0.5, 0.0, 0.0), Pose2::new(-0.5, 0.2, 0.0)]);
                let x = step_m * k as f64;
                f.objects = vec![ObjectState { id: 0, pose: Pose2::new(x, 0.0, 0.0), twist: Twist2::default() }];
                if let Some(sum) = c.step(&f).summary {
                    return Some((sum.sim_time_s, sum.reason));
                }
            }
            None
        };
        // 0.2 mm a tick: 8 mm in 40 ticks (2 s), under 1 cm.
        let (t, reason) = run(Some(1.5), 0.0002).expect("stalled");
        assert!(
            (t - 1.5).abs() < 1e-9 && reason.starts_with("stalled") && reason.contains("target 1 of 2"),
            "{t} {reason}"
        );
        assert_eq!(run(Some(1.5), 0.001), None, "4 cm in 2 s is moving");
        assert_eq!(run(None, 0.0), None);
        let err = protocol::scenario::parse(
            "s.toml",
            "name = \"s\"\n[arena]\nx = [-2.0, 2.0]\ny = [-2.0, 2.0]\n[task]\nmode = \"swarm\"\ntargets = [[1.0, 0.0]]\nsigma_x = 0.1\nsigma_y = 0.1\nstall_s = 0.0\n[[objects]]\nshape = { kind = \"rectangle\", width = 0.3, height = 0.4 }\npose = [0.0, 0.0, 0.0]\nmass = 0.5\nfloor_friction = 0.3\n[[robots]]\npose = [-0.5, 0.0]\n",
        )
        .unwrap_err();
        assert!(err.to_string().contains("task.stall_s"), "{err}");
    }

    #[test]
    fn the_covering_mean_leaves_out_the_robots_going_round() {
        let three = |covering: bool| {
            let mut sc = swarm();
            if let protocol::scenario::TaskSpec::Swarm { robot_field, covering_mean, .. } = &mut sc.task {
                *robot_field = true;
                *covering_mean = covering;
            }
            let mut c = Coordinator::new(sc);
            // Two robots behind the object (target at +x), one in front of it.
            let mut f =
                frame(10, &[Pose2::new(-0.5, 0.0, 0.0), Pose2::new(-0.5, 0.2, 0.0), Pose2::new(0.4, 0.05, 0.0)]);
            f.objects = vec![ObjectState { id: 0, pose: Pose2::new(0.0, 0.0, 0.0), twist: Twist2::default() }];
            c.step(&f).density.expect("density").mean
        };
        // (Σ_cov p + x̄) / (n_cov + 1): the two behind, and all three's mean once.
        let cov = three(true);
        assert!((cov[0] - (-1.2) / 3.0).abs() < 1e-12 && (cov[1] - (0.2 + 0.25 / 3.0) / 3.0).abs() < 1e-12, "{cov:?}");
        let all = three(false);
        assert!((all[0] - (-0.2)).abs() < 1e-12 && (all[1] - 0.25 / 3.0).abs() < 1e-12, "{all:?}");
        // Only meaningful with the per-robot field.
        let err = protocol::scenario::parse(
            "s.toml",
            "name = \"s\"\n[arena]\nx = [-2.0, 2.0]\ny = [-2.0, 2.0]\n[task]\nmode = \"swarm\"\ntargets = [[1.0, 0.0]]\nsigma_x = 0.1\nsigma_y = 0.1\ncovering_mean = true\n[[objects]]\nshape = { kind = \"rectangle\", width = 0.3, height = 0.4 }\npose = [0.0, 0.0, 0.0]\nmass = 0.5\nfloor_friction = 0.3\n[[robots]]\npose = [-0.5, 0.0]\n",
        )
        .unwrap_err();
        assert!(err.to_string().contains("task.covering_mean"), "{err}");
    }
}
