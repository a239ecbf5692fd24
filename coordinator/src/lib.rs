//! The task layer as a pure step function: it turns the scenario into the task, watches
//! the frames, steers the swarm's density (thesis §4.2.2: direction law, potential field),
//! advances targets, decides success or failure and builds the run summary.
//!
//! One module per task kind: [`goto`], [`swarm`], [`push`]; [`summary`] builds the run
//! summary. Here: the task in force, its versions, and the per-tick acknowledgement.

mod goto;
mod push;
mod summary;
pub use summary::target_names;
mod swarm;
mod team;
#[cfg(test)]
mod tests;
pub mod track;

use protocol::scenario::{MeanSource, Scenario, TaskSpec};
use protocol::{
    AgentEvent, AgentEventKind, AgentStatus, Density, PushReport, Reject, RejectCounter, RobotGoal, RunSummary, Task,
    TaskKind, TickAck, WorldFrame,
};
use std::collections::BTreeSet;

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
    /// The run's name, stamped into the summary.
    run: String,
    /// Messages that did not decode or did not fit the run.
    rejects: RejectCounter,
    /// The newest frame: its tick and time, and the judgement of a run cut short
    /// ([`Coordinator::interrupted`]).
    last: Option<WorldFrame>,
    /// The frames' ticks taken in.
    seqs: protocol::SeqWindow,
    /// Agents whose liveliness token is gone, and the run's lost and rejoined events.
    lost: BTreeSet<u32>,
    events: Vec<AgentEvent>,
    /// Team pushing: the configuration's verdict and what the push did so far.
    team: Option<team::TeamWatch>,
    /// Trajectory tracking: the reference and the errors so far.
    track: Option<track::TrackWatch>,
}

/// Ticks between two publications of an unchanged task (a heartbeat for agents that
/// join a real-time run late).
pub const TASK_HEARTBEAT: u64 = 20;

/// What the coordinator publishes after frame k.
pub struct CoordinatorStep {
    /// Tick k + 1 may run, under this task version, with the density of tick k + 1
    /// (swarm task, coordinator-computed mean).
    pub ack: TickAck,
    /// The task, when it changed, and every [`TASK_HEARTBEAT`] ticks.
    pub task: Option<Task>,
    /// Set once, when the run ends.
    pub summary: Option<RunSummary>,
}

impl Coordinator {
    pub fn new(sc: Scenario) -> Self {
        let n = match &sc.task {
            TaskSpec::Goto { .. } => sc.robots.len(),
            TaskSpec::Swarm { targets, .. } => targets.len(),
            TaskSpec::Push { .. } | TaskSpec::Team(_) | TaskSpec::Track(_) => 1,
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
            run: String::new(),
            rejects: RejectCounter::default(),
            last: None,
            seqs: protocol::SeqWindow::from_start(),
            lost: BTreeSet::new(),
            events: Vec::new(),
            team: None,
            track: None,
        };
        c.current = c.kind(0);
        if matches!(c.sc.task, TaskSpec::Team(_)) {
            c.team = Some(c.team_judge());
        }
        c
    }

    /// The task in force, stamped for tick `seq` (heartbeats, late joiners).
    pub fn task(&self, seq: u64) -> Task {
        Task { seq, time_s: seq as f64 * self.sc.time.tick_s, version: self.version, kind: self.current.clone() }
    }

    /// The acknowledgement that lets tick 0 run.
    pub fn initial_ack(&self) -> TickAck {
        TickAck { seq: 0, time_s: 0.0, task_version: self.version, density: self.initial_density() }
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
            TaskSpec::Team(_) => self.team_kind(),
            TaskSpec::Track(t) => TaskKind::Track { robot: t.robot, start: self.track_start(), track: t.clone() },
            TaskSpec::Push { robot, object, target, tolerance_m, heading_tolerance_rad } => TaskKind::Push {
                robot: *robot,
                object: *object,
                target: *target,
                tolerance_m: *tolerance_m,
                heading_tolerance_rad: *heading_tolerance_rad,
            },
        }
    }

    /// The run's name (the `<run>` of its keys), stamped into the summary.
    pub fn with_run(mut self, run: &str) -> Self {
        self.run = run.to_string();
        self
    }

    /// A frame as it came off the wire on `key`: decoded, checked to be the next tick
    /// (a stale or far-future frame is rejected and counted), then stepped.
    pub fn on_frame(&mut self, key: &str, bytes: &[u8]) -> Option<CoordinatorStep> {
        let f = self.rejects.decode::<WorldFrame>(key, bytes)?;
        if let Err(why) = self.seqs.admit(f.seq) {
            self.rejects.reject(key, why);
            return None;
        }
        Some(self.step(&f))
    }

    /// A status as it came off the wire on `key` (`…/robot/<id>/status`): decoded, and
    /// rejected when it names a robot the scenario does not have or another than its key.
    pub fn on_status(&mut self, key: &str, bytes: &[u8]) {
        let Some(st) = self.rejects.decode::<AgentStatus>(key, bytes) else { return };
        let key_robot = key.rsplit('/').nth(1).and_then(|id| id.parse::<u32>().ok());
        if st.robot as usize >= self.sc.robots.len() {
            self.rejects.reject(key, Reject::UnknownRobot);
        } else if key_robot != Some(st.robot) {
            self.rejects.reject(key, Reject::WrongKey);
        } else {
            self.status(&st);
        }
    }

    /// Robot `robot`'s agent came up or went (its liveliness token). Before the first
    /// frame this is the start-up; after it, a loss or a rejoin, listed in the summary.
    /// A robot in the scenario's crash schedule is left to the schedule
    /// ([`Coordinator::scheduled`]): when its token's news arrives against the frames is
    /// the transport's business, and the run must not depend on it.
    pub fn on_agent(&mut self, robot: u32, up: bool) {
        let Some(t) = self.last.as_ref().map(|f| f.time_s) else { return };
        if robot as usize >= self.sc.robots.len() || self.sc.faults.crashes.iter().any(|c| c.robot == robot) {
            return;
        }
        let event = match up {
            false if self.lost.insert(robot) => AgentEventKind::Lost,
            true if self.lost.remove(&robot) => AgentEventKind::Rejoined,
            _ => return,
        };
        self.events.push(AgentEvent { robot, event, time_s: t });
    }

    /// The crash schedule's losses and restarts that fall on `frame`, as events: a robot
    /// is lost at the first frame of its agent's downtime and rejoins at the first after.
    fn scheduled(&mut self, frame: &WorldFrame) {
        let (t, tick) = (frame.time_s, self.sc.time.tick_s);
        for c in &self.sc.faults.crashes {
            let down = |at: f64| self.sc.faults.down(c.robot, at);
            let event = match (down(t - tick), down(t)) {
                (false, true) => AgentEventKind::Lost,
                (true, false) => AgentEventKind::Rejoined,
                _ => continue,
            };
            // Two crashes of one robot may share a tick boundary: one event each.
            if self.events.last().is_some_and(|e| e.robot == c.robot && e.event == event && e.time_s == t) {
                continue;
            }
            self.events.push(AgentEvent { robot: c.robot, event, time_s: t });
        }
    }

    /// Whether robot `robot` works at time `t`: its agent neither lost nor down by the
    /// crash schedule.
    pub(crate) fn in_service(&self, robot: u32, t: f64) -> bool {
        !self.lost.contains(&robot) && !self.sc.faults.down(robot, t)
    }

    /// The simulator went before the run's end: the run fails, with the last frame seen.
    /// `None` when the run had already ended.
    pub fn simulator_lost(&mut self) -> Option<RunSummary> {
        let t = self.last.as_ref().map_or(0.0, |f| f.time_s);
        let mut s = self.cut_short(format!("simulator lost at t = {t:.2} s"))?;
        s.aborted = true;
        Some(s)
    }

    /// The summary so far when the run is stopped from outside (the user's Ctrl-C, a
    /// SIGTERM): failed and interrupted. `None` after the run's own summary.
    pub fn interrupted(&mut self) -> Option<RunSummary> {
        let t = self.last.as_ref().map_or(0.0, |f| f.time_s);
        let mut s = self.cut_short(format!("interrupted at t = {t:.2} s"))?;
        s.interrupted = true;
        Some(s)
    }

    /// The run's summary now, judged on the last frame as at the time limit (the targets
    /// reached so far, the metrics of that frame), failed with `reason`.
    fn cut_short(&mut self, reason: String) -> Option<RunSummary> {
        if self.summary.is_some() {
            return None;
        }
        let mut s = match self.last.clone() {
            Some(frame) => self.judge(&frame, true).summary,
            None => None,
        }
        .unwrap_or_else(|| self.summarize_at(0, 0.0, false, String::new(), Default::default()));
        s.success = false;
        s.reason = reason;
        self.summary = Some(s.clone());
        Some(s)
    }

    /// An agent's status: the pushing robot's report goes into the summary. Wall-clock
    /// figures only; completion is judged from the frames.
    fn status(&mut self, status: &AgentStatus) {
        let reporter = match &self.sc.task {
            TaskSpec::Push { robot, .. } => Some(*robot),
            TaskSpec::Track(t) => Some(t.robot),
            _ => None,
        };
        if let Some(robot) = reporter {
            if status.robot == robot && status.report.is_some() {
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
            contacts: Vec::new(),
            density: None,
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
            ack: TickAck {
                seq,
                time_s: seq as f64 * self.sc.time.tick_s,
                task_version: self.version,
                density: if summary.is_none() { self.density_for(frame, seq) } else { None },
            },
            task: (changed || seq.is_multiple_of(TASK_HEARTBEAT)).then(|| self.task(seq)),
            summary,
        }
    }

    /// One frame: the acknowledgement of the next tick, the task when it changed (or a
    /// heartbeat), the next density, and the summary when the run ends now.
    pub fn step(&mut self, frame: &WorldFrame) -> CoordinatorStep {
        match &mut self.last {
            Some(l) => l.clone_from(frame),
            None => self.last = Some(frame.clone()),
        }
        if !self.sc.faults.crashes.is_empty() {
            self.scheduled(frame);
        }
        if self.summary.is_some() {
            return self.advance(frame, TaskKind::Done, None);
        }
        let out_of_time = frame.time_s >= self.sc.time.limit_s;
        self.judge(frame, out_of_time)
    }

    /// The task's step on `frame`, as at the time limit when `out_of_time`.
    fn judge(&mut self, frame: &WorldFrame, out_of_time: bool) -> CoordinatorStep {
        match &self.sc.task {
            TaskSpec::Goto { .. } => self.step_goto(frame, out_of_time),
            TaskSpec::Swarm { .. } => self.step_swarm(frame, out_of_time),
            TaskSpec::Push { .. } => self.step_push(frame, out_of_time),
            TaskSpec::Team(_) => self.step_team(frame, out_of_time),
            TaskSpec::Track(_) => self.step_track(frame, out_of_time),
        }
    }

    /// Ends the run with `summary` at `frame`.
    fn end(&mut self, frame: &WorldFrame, summary: RunSummary) -> CoordinatorStep {
        self.summary = Some(summary.clone());
        self.advance(frame, TaskKind::Done, Some(summary))
    }
}
