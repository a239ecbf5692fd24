//! The task layer as a pure step function: it turns the scenario into the task, watches
//! the frames, steers the swarm's density (thesis §4.2.2: direction law, potential field),
//! advances targets, decides success or failure and builds the run summary.
//!
//! One module per task kind: [`goto`], [`swarm`], [`push`]; [`summary`] builds the run
//! summary. Here: the task in force, its versions, and the per-tick acknowledgement.

mod goto;
mod push;
mod summary;
mod swarm;
#[cfg(test)]
mod tests;

use protocol::scenario::{MeanSource, Scenario, TaskSpec};
use protocol::{AgentStatus, Density, PushReport, RobotGoal, RunSummary, Task, TaskKind, TickAck, WorldFrame};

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
            TaskSpec::Swarm { targets, tolerance_m, mean, object, params, .. } => TaskKind::Swarm {
                object: *object,
                targets: targets.clone(),
                active,
                tolerance_m: *tolerance_m,
                r_man: self.r_man(),
                consensus: *mean == MeanSource::Consensus,
                params: *params,
            },
            TaskSpec::Push { robot, object, target, tolerance_m, heading_tolerance_rad } => TaskKind::Push {
                robot: *robot,
                object: *object,
                target: *target,
                tolerance_m: *tolerance_m,
                heading_tolerance_rad: *heading_tolerance_rad,
            },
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
                .map(|r| protocol::RobotState::at(r.id, protocol::Pose2::new(r.pose[0], r.pose[1], r.pose[2])))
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

    /// One frame: the acknowledgement of the next tick, the task when it changed (or a
    /// heartbeat), the next density, and the summary when the run ends now.
    pub fn step(&mut self, frame: &WorldFrame) -> CoordinatorStep {
        if self.summary.is_some() {
            return self.advance(frame, TaskKind::Done, None);
        }
        let out_of_time = frame.time_s >= self.sc.time.limit_s;
        match &self.sc.task {
            TaskSpec::Goto { .. } => self.step_goto(frame, out_of_time),
            TaskSpec::Swarm { .. } => self.step_swarm(frame, out_of_time),
            TaskSpec::Push { .. } => self.step_push(frame, out_of_time),
        }
    }

    /// Ends the run with `summary` at `frame`.
    fn end(&mut self, frame: &WorldFrame, summary: RunSummary) -> CoordinatorStep {
        self.summary = Some(summary.clone());
        self.advance(frame, TaskKind::Done, Some(summary))
    }
}
