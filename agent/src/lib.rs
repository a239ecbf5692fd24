//! One robot's behaviour as pure step functions (DESIGN.md §3): given the world frame
//! and the task, produce the wheel command and the status. No transport, no clock.

pub mod contact;
pub mod coverage;
pub mod goto;
pub mod inbox;
pub mod pose_filter;
pub mod solo;
pub mod supervisor;
pub mod team;
pub mod track;

use coverage::{Coverage, SwarmStep};
use goto::Goto;
use mechanics::kinematics::DiffDrive;
use protocol::scenario::Scenario;
use protocol::{AgentState, AgentStatus, Behaviour, Density, Phase, Task, TaskKind, WheelCommand, WorldFrame};

/// The agent of robot `id`.
pub struct Agent {
    id: u32,
    drive: DiffDrive,
    steps_per_rev: u32,
    goto: Goto,
    coverage: Coverage,
    scenario: Scenario,
    solo: Option<solo::Solo>,
    tracker: Option<track::Tracker>,
    /// Times planning and MPC solves when the shell turned it on.
    stopwatch: mechanics::timing::Stopwatch,
    /// The state and detail of the last status sent (see [`Agent::answer`]).
    last_state: Option<(AgentState, Option<String>)>,
}

/// Ticks between two status messages when nothing changes (0.5 s at 20 Hz).
pub const STATUS_EVERY: u64 = 10;

/// What an agent sends for one frame: its command, and a status when it is due.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    pub cmd: WheelCommand,
    pub status: Option<AgentStatus>,
}

/// `s` cut to at most `max` bytes, at a character boundary.
fn truncated(s: &str, max: usize) -> String {
    let mut end = s.len().min(max);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    s[..end].to_string()
}

/// Rounds a wheel speed to the motor's resolution: e-puck steppers take whole steps/s.
pub fn quantize(rad_s: f64, steps_per_rev: u32) -> f64 {
    let per_step = std::f64::consts::TAU / steps_per_rev as f64;
    (rad_s / per_step).round() * per_step
}

impl Agent {
    pub fn new(id: u32, scenario: &Scenario) -> Self {
        let drive = scenario.robot_model.diff_drive();
        let a = &scenario.arena;
        Self {
            id,
            drive,
            steps_per_rev: scenario.robot_model.steps_per_rev,
            goto: Goto::new(scenario.controller.goto.clone(), drive),
            coverage: Coverage::new(
                drive,
                scenario.controller.goto.lookahead_m,
                [a.x[0], a.x[1], a.y[0], a.y[1]],
                scenario.robot_model.footprint_radius(),
            ),
            scenario: scenario.clone(),
            solo: None,
            tracker: None,
            last_state: None,
            stopwatch: Default::default(),
        }
    }

    /// Turns the timing counters on (planning and MPC solve times in the push report),
    /// read from `clock`; off, they are 0 and the agent reads no clock.
    pub fn time_with(&mut self, clock: mechanics::timing::WallClock) {
        self.stopwatch = mechanics::timing::Stopwatch::new(Some(clock));
    }

    /// Whether a step under this task may take long (planning inside the step), so that
    /// a shell should not run it on a thread its transport needs.
    pub fn may_think_long(task: &Task) -> bool {
        matches!(task.kind, TaskKind::Push { .. })
    }

    /// Whether this task needs the coordinator's density for a frame.
    pub fn needs_density(task: &Task) -> bool {
        matches!(task.kind, TaskKind::Swarm { consensus: false, .. })
    }

    /// The solo behaviour's report, for a status of behaviour `solo`. Not part of
    /// `step`'s status: it holds the planned path, and a status is sent only on a change
    /// or every few ticks, so the shell asks for it when it sends one.
    pub fn report(&self) -> Option<protocol::PushReport> {
        match (&self.solo, &self.tracker) {
            (Some(s), _) => Some(s.report.clone()),
            (None, Some(t)) => Some(t.report()),
            _ => None,
        }
    }

    /// One tick as it goes on the wire: [`Agent::step`]'s command, and its status when
    /// the behaviour's state changed or every [`STATUS_EVERY`] ticks (with the pushing
    /// behaviour's report attached).
    pub fn answer(
        &mut self,
        frame: &WorldFrame,
        task: &Task,
        density: Option<&Density>,
        rejects: &protocol::RejectCounter,
    ) -> Answer {
        let (cmd, mut st) = self.step(frame, task, density, rejects.count());
        let status = (Some((st.state, &st.detail)) != self.last_state.as_ref().map(|(s, d)| (*s, d))
            || cmd.seq.is_multiple_of(STATUS_EVERY))
        .then(|| {
            if matches!(st.behaviour, Behaviour::Solo | Behaviour::Track) {
                st.report = self.report();
            }
            st.rejected_by_reason = rejects.by_reason();
            self.last_state = Some((st.state, st.detail.clone()));
            st
        });
        Answer { cmd, status }
    }

    /// One tick: the command answering `frame` under `task` (and the density of this tick
    /// in a swarm task with a coordinator-computed mean). The status leaves `report` empty
    /// (see [`Agent::report`]).
    pub fn step(
        &mut self,
        frame: &WorldFrame,
        task: &Task,
        density: Option<&Density>,
        rejected: u64,
    ) -> (WheelCommand, AgentStatus) {
        let me = frame.robot(self.id);
        let mut beacon = None;
        let mut phase = None;
        let mut failure = None;
        let mut detail = None;
        let mut torque = None;
        let (wheels, behaviour, state, distance) = match (&task.kind, me) {
            (TaskKind::Track { robot, start, track }, Some(me)) if *robot == self.id => {
                if self.tracker.is_none() {
                    match track::Tracker::new(&self.scenario, track, *start, self.stopwatch) {
                        Ok(t) => self.tracker = Some(t),
                        Err(e) => detail = Some(truncated(&e, protocol::MAX_REASON_BYTES)),
                    }
                }
                match self.tracker.as_mut() {
                    Some(t) => {
                        let out = t.step(me, &frame.objects, frame.time_s);
                        torque = out.torque;
                        (out.wheels, Behaviour::Track, out.state, Some(out.error))
                    }
                    None => ((0.0, 0.0), Behaviour::Track, AgentState::Failed, None),
                }
            }
            (TaskKind::Track { .. }, Some(_)) => ((0.0, 0.0), Behaviour::Idle, AgentState::Idle, None),
            (TaskKind::Push { robot, object, target, tolerance_m, heading_tolerance_rad }, Some(_))
                if *robot == self.id =>
            {
                if self.solo.is_none() {
                    match solo::Solo::new(
                        self.id,
                        *object,
                        &self.scenario,
                        (*tolerance_m, *heading_tolerance_rad),
                        self.stopwatch,
                    ) {
                        Ok(s) => self.solo = Some(s),
                        Err(e) => detail = Some(truncated(&e, protocol::MAX_REASON_BYTES)),
                    }
                }
                match self.solo.as_mut() {
                    Some(s) => {
                        let out = s.step(frame, *target);
                        phase = Some(out.phase);
                        if !s.detail.is_empty() {
                            detail = Some(truncated(&s.detail, protocol::MAX_REASON_BYTES));
                        }
                        // A failure carries its reason, so the coordinator reports it in
                        // step with the frame.
                        if out.phase == Phase::Failed {
                            failure = Some(truncated(&s.detail, protocol::MAX_REASON_BYTES));
                        }
                        (out.wheels, Behaviour::Solo, out.phase.into(), out.distance)
                    }
                    None => {
                        phase = Some(Phase::Failed);
                        failure = detail.as_deref().map(|d| truncated(d, protocol::MAX_REASON_BYTES));
                        ((0.0, 0.0), Behaviour::Solo, AgentState::Failed, None)
                    }
                }
            }
            (TaskKind::Push { .. }, Some(_)) => ((0.0, 0.0), Behaviour::Idle, AgentState::NotThePusher, None),
            (TaskKind::Swarm { object, targets, active, r_man, params, .. }, Some(_)) => {
                let idx = frame.robots.iter().position(|r| r.id == self.id).unwrap_or(0);
                let step = SwarmStep { params, object: *object, target: targets.get(*active).copied(), r_man: *r_man };
                let out = self.coverage.step(idx, frame, &step, density);
                beacon = out.beacon;
                (out.wheels, Behaviour::Coverage, out.state, out.distance)
            }
            (TaskKind::Goto { goals, tolerance_m, heading_tolerance_rad }, Some(me)) => {
                match goals.iter().find(|g| g.robot == self.id) {
                    Some(goal) => {
                        let out = self.goto.step(&me.pose, goal, *tolerance_m, *heading_tolerance_rad);
                        (out.wheels, Behaviour::Goto, out.state.into(), Some(out.distance))
                    }
                    None => ((0.0, 0.0), Behaviour::Goto, AgentState::NoGoal, None),
                }
            }
            (TaskKind::Team { object, start, trajectory, start_s, contacts, procedure, gains }, Some(me))
                if *procedure == protocol::scenario::Procedure::Force =>
            {
                let task = protocol::scenario::team::ForceTask::of(
                    &self.scenario,
                    *object,
                    *start,
                    trajectory,
                    *start_s,
                    contacts,
                    *gains,
                );
                match (frame.objects.iter().find(|o| o.id == *object), task) {
                    (Some(o), Some(task)) => {
                        let b = self.scenario.controller.goto.lookahead_m;
                        let (w, st) = team::force_step(self.id, &me.pose, o, &task, frame.time_s, b, &self.drive);
                        (w, Behaviour::Team, st, None)
                    }
                    _ => ((0.0, 0.0), Behaviour::Team, AgentState::NoObject, None),
                }
            }
            (TaskKind::Team { start, trajectory, start_s, contacts, .. }, Some(me)) => {
                match contacts.iter().find(|c| c.robot == self.id) {
                    Some(c) => {
                        let g = &self.scenario.controller.goto;
                        let r = self.scenario.robot_model.body_radius;
                        let (w, st, err) = team::rigid_step(
                            &me.pose,
                            c,
                            *start,
                            trajectory,
                            *start_s,
                            r,
                            frame.time_s,
                            (g.gain, r),
                            &self.drive,
                        );
                        (w, Behaviour::Team, st, Some(err))
                    }
                    None => ((0.0, 0.0), Behaviour::Team, AgentState::NoGoal, None),
                }
            }
            (_, None) => ((0.0, 0.0), Behaviour::Idle, AgentState::NotInFrame, None),
            (TaskKind::Idle, _) => ((0.0, 0.0), Behaviour::Idle, AgentState::Idle, None),
            (TaskKind::Done, _) => ((0.0, 0.0), Behaviour::Idle, AgentState::Done, None),
        };
        let (l, r) = self.drive.saturate(wheels.0, wheels.1);
        let cmd = WheelCommand {
            seq: frame.seq,
            time_s: frame.time_s,
            robot: self.id,
            left_rad_s: quantize(l, self.steps_per_rev),
            right_rad_s: quantize(r, self.steps_per_rev),
            torque_nm: torque,
            beacon,
            phase,
            failure,
        };
        let status = AgentStatus {
            seq: frame.seq,
            time_s: frame.time_s,
            robot: self.id,
            behaviour,
            state,
            detail,
            goal_distance_m: distance,
            rejected_messages: rejected,
            rejected_by_reason: Default::default(),
            report: None,
        };
        (cmd, status)
    }
}
