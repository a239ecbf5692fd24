//! The agent's lockstep inbox (DESIGN.md §6): which task and which density go with which
//! frame, whatever order the three arrive in.
//!
//! In lockstep, frame k names the task version it runs under (the one the coordinator
//! computed from frame k − 1), and a swarm task with the coordinator's mean needs the
//! density of tick k; the frame is answered once both are in. In real time the newest
//! frame is answered under the newest task and density. Pure: no transport, no clock.
//!
//! A message that decodes but does not fit the run is refused with its reason
//! ([`Reject`]): a frame of a tick already seen or far ahead, a task version older than
//! the one in force or far ahead of it, a density of a tick already answered or far
//! ahead, a second, different copy of a task version or a density. The scenario's
//! `[faults]` are applied here too: a frame the robot misses, and the frames of a
//! crash's downtime, are not answered.

use crate::Agent;
use protocol::scenario::FaultsSpec;
use protocol::{Clock, Density, Reject, Scenario, SeqWindow, Task, WorldFrame, MAX_SEQ_AHEAD};
use std::collections::BTreeMap;

/// Task versions kept: a frame names the version in force, at most a few changes old.
const TASKS_KEPT: usize = 8;
/// How far a task version may run ahead of the one the newest frame names (the
/// coordinator can change it once per tick, and frames are in flight).
const VERSIONS_AHEAD: u64 = 4;

/// Densities kept, by tick: they may run a few ticks ahead of the frames.
const DENSITIES_KEPT: usize = 8;

/// Frames, tasks and densities waiting to be answered.
#[derive(Debug)]
pub struct Inbox {
    clock: Clock,
    tasks: BTreeMap<u64, Task>,
    densities: BTreeMap<u64, Density>,
    pending: Option<WorldFrame>,
    /// The tick of the last frame answered.
    answered: Option<u64>,
    /// The ticks of the frames taken in (answered, waiting or missed by a fault).
    seqs: SeqWindow,
    /// The task version the newest frame taken in names.
    in_force: Option<u64>,
    /// This robot and the scenario's faults (frames it misses, its downtime).
    faults: Option<(u32, u64, FaultsSpec)>,
}

/// Keeps `v` under `k` in `map` (the newest `kept` keys): the first copy of a key stands,
/// a second one that is not `same` as it is refused.
fn hold<V>(map: &mut BTreeMap<u64, V>, k: u64, v: V, kept: usize, same: fn(&V, &V) -> bool) -> Result<(), Reject> {
    match map.get(&k) {
        Some(held) if !same(held, &v) => return Err(Reject::Conflicting),
        Some(_) => return Ok(()),
        None => {}
    }
    map.insert(k, v);
    while map.len() > kept {
        map.pop_first();
    }
    Ok(())
}

/// What became of a frame that fits the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// Waiting to be answered.
    Queued,
    /// Lost by the scenario's `faults.drop_frames`: not answered.
    Lost,
    /// In a downtime of this robot's agent by the crash schedule: not answered (an
    /// agent that had been answering crashes here).
    Down,
}

/// One frame's inputs, ready to be answered.
pub struct Ready<'a> {
    pub frame: WorldFrame,
    pub task: &'a Task,
    pub density: Option<&'a Density>,
}

impl Inbox {
    pub fn new(clock: Clock) -> Self {
        Self {
            clock,
            tasks: BTreeMap::new(),
            densities: BTreeMap::new(),
            pending: None,
            answered: None,
            seqs: SeqWindow::joining(),
            in_force: None,
            faults: None,
        }
    }

    /// The inbox of robot `robot`, with the scenario's faults applied to its frames.
    pub fn for_robot(clock: Clock, robot: u32, scenario: &Scenario) -> Self {
        let mut i = Self::new(clock);
        if scenario.faults.any() {
            i.faults = Some((robot, scenario.seed, scenario.faults.clone()));
        }
        i
    }

    /// A frame; an older one still waiting is dropped (it can no longer be answered in
    /// time). Its tick must fit the [`SeqWindow`]: a tick is answered once. The task
    /// version it names is not checked: a frame is the simulator's word on the version
    /// in force (an agent cut off for a while may find it several versions on). The
    /// density a lockstep frame carries is taken in as [`Inbox::density`] takes one.
    pub fn frame(&mut self, mut f: WorldFrame) -> Result<Arrival, Reject> {
        self.seqs.admit(f.seq)?;
        self.in_force = Some(f.task_version);
        if let Some(d) = f.density.take() {
            self.density(d)?;
        }
        if let Some((robot, seed, faults)) = &self.faults {
            if faults.down(*robot, f.time_s) {
                self.pending = None;
                return Ok(Arrival::Down);
            }
            if faults.drops_frame(*seed, *robot, f.seq) {
                self.pending = None;
                return Ok(Arrival::Lost);
            }
        }
        self.pending = Some(f);
        Ok(Arrival::Queued)
    }

    /// A task: kept by version. In lockstep one older than the version the newest frame
    /// names, or more than [`VERSIONS_AHEAD`] ahead of it, is refused; a second copy of
    /// a version must say the same (a heartbeat), or it is refused.
    pub fn task(&mut self, t: Task) -> Result<(), Reject> {
        let in_force = match self.clock {
            Clock::Lockstep => self.in_force,
            Clock::Realtime => self.tasks.last_key_value().map(|(v, _)| *v),
        };
        if let Some(v) = in_force {
            if t.version < v || (self.clock == Clock::Lockstep && t.version > v.saturating_add(VERSIONS_AHEAD)) {
                return Err(Reject::UnknownTaskVersion);
            }
        }
        hold(&mut self.tasks, t.version, t, TASKS_KEPT, |a, b| a.kind == b.kind)
    }

    /// A density: kept by tick. One of a tick already answered (or older than the
    /// newest, in real time), more than [`MAX_SEQ_AHEAD`] ticks ahead of the newest
    /// frame, or a second, different copy of a tick's, is refused.
    pub fn density(&mut self, d: Density) -> Result<(), Reject> {
        let floor = match self.clock {
            Clock::Lockstep => self.answered,
            Clock::Realtime => self.densities.last_key_value().map(|(s, _)| s.saturating_sub(1)),
        };
        if floor.is_some_and(|a| d.seq <= a) {
            return Err(Reject::StaleSeq);
        }
        if self.seqs.newest().is_some_and(|k| d.seq > k.saturating_add(MAX_SEQ_AHEAD)) {
            return Err(Reject::FutureSeq);
        }
        hold(&mut self.densities, d.seq, d, DENSITIES_KEPT, |a, b| a == b)
    }

    /// Whether a frame has been answered (an agent that has been running, as opposed to
    /// one waiting for its restart).
    pub fn has_answered(&self) -> bool {
        self.answered.is_some()
    }

    /// The waiting frame with its task (and density, when the task needs one), once
    /// all are in; the frame leaves the inbox.
    pub fn take(&mut self) -> Option<Ready<'_>> {
        let f = self.pending.as_ref()?;
        let task = match self.clock {
            Clock::Lockstep => self.tasks.get(&f.task_version),
            Clock::Realtime => self.tasks.last_key_value().map(|(_, t)| t),
        }?;
        let density = if Agent::needs_density(task) {
            let d = match self.clock {
                Clock::Lockstep => self.densities.get(&f.seq),
                Clock::Realtime => self.densities.last_key_value().map(|(_, d)| d),
            };
            Some(d?)
        } else {
            None
        };
        let frame = self.pending.take()?;
        self.answered = Some(frame.seq);
        Some(Ready { frame, task, density })
    }

    /// The newest task received (for a shell's logs and a late joiner's checks).
    pub fn newest_task(&self) -> Option<&Task> {
        self.tasks.last_key_value().map(|(_, t)| t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::TaskKind;

    fn frame(seq: u64, task_version: u64) -> WorldFrame {
        WorldFrame {
            contacts: Vec::new(),
            density: None,
            seq,
            time_s: seq as f64 * 0.05,
            task_version,
            robots: vec![],
            objects: vec![],
        }
    }

    fn task(version: u64, kind: TaskKind) -> Task {
        Task { seq: 0, time_s: 0.0, version, kind }
    }

    fn swarm() -> TaskKind {
        TaskKind::Swarm {
            object: 0,
            targets: vec![[1.0, 1.0]],
            active: 0,
            tolerance_m: 0.05,
            r_man: 0.1,
            consensus: false,
            params: protocol::SwarmParams {
                sigma_x: 0.1,
                sigma_y: 0.1,
                dt_s: 0.05,
                gain: 1.0,
                robot_field: false,
                covering_mean: false,
            },
        }
    }

    fn density(seq: u64) -> Density {
        Density { seq, time_s: 0.0, center: [0.0, 0.0], sigma_x: 0.1, sigma_y: 0.1, theta: 0.0, mean: [0.0, 0.0] }
    }

    #[test]
    fn a_frame_waits_for_the_task_version_it_names() {
        let mut i = Inbox::new(Clock::Lockstep);
        i.task(task(1, TaskKind::Idle)).unwrap();
        i.frame(frame(7, 2)).unwrap();
        assert!(i.take().is_none(), "version 2 has not arrived");
        i.task(task(2, TaskKind::Done)).unwrap();
        let r = i.take().expect("ready once version 2 is in");
        assert_eq!((r.frame.seq, r.task.version), (7, 2));
        assert!(i.take().is_none(), "a frame is answered once");
    }

    #[test]
    fn a_task_change_between_two_frames_applies_from_the_frame_that_names_it() {
        let mut i = Inbox::new(Clock::Lockstep);
        i.task(task(1, TaskKind::Idle)).unwrap();
        // The coordinator's change arrives before frame 3, which still runs under v1.
        i.task(task(2, TaskKind::Done)).unwrap();
        i.frame(frame(3, 1)).unwrap();
        assert_eq!(i.take().unwrap().task.kind, TaskKind::Idle);
        i.frame(frame(4, 2)).unwrap();
        assert_eq!(i.take().unwrap().task.kind, TaskKind::Done);
        // Real time takes the newest task whatever the frame names.
        let mut rt = Inbox::new(Clock::Realtime);
        rt.task(task(1, TaskKind::Idle)).unwrap();
        rt.task(task(2, TaskKind::Done)).unwrap();
        rt.frame(frame(3, 0)).unwrap();
        assert_eq!(rt.take().unwrap().task.version, 2);
    }

    #[test]
    fn a_density_that_comes_late_is_waited_for_and_matched_by_tick() {
        let mut i = Inbox::new(Clock::Lockstep);
        i.task(task(1, swarm())).unwrap();
        i.density(density(4)).unwrap();
        i.frame(frame(5, 1)).unwrap();
        assert!(i.take().is_none(), "the density of tick 5 is not in; 4's is not used");
        i.density(density(6)).unwrap(); // ahead of the frames: kept for later
        assert!(i.take().is_none());
        i.density(density(5)).unwrap();
        let r = i.take().unwrap();
        assert_eq!((r.frame.seq, r.density.map(|d| d.seq)), (5, Some(5)));
        i.frame(frame(6, 1)).unwrap();
        assert_eq!(i.take().unwrap().density.map(|d| d.seq), Some(6));
    }

    #[test]
    fn a_frame_that_carries_its_density_is_ready_at_once() {
        let mut i = Inbox::new(Clock::Lockstep);
        i.task(task(1, swarm())).unwrap();
        let mut f = frame(5, 1);
        f.density = Some(density(5));
        i.frame(f).unwrap();
        let r = i.take().expect("frame and density in one message");
        assert_eq!((r.frame.seq, r.density.map(|d| d.seq), r.frame.density), (5, Some(5), None));
        // A frame whose density contradicts the one already held for its tick.
        i.density(density(6)).unwrap();
        let mut f = frame(6, 1);
        let mut other = density(6);
        other.center = [9.0, 9.0];
        f.density = Some(other);
        assert_eq!(i.frame(f), Err(Reject::Conflicting));
    }

    #[test]
    fn out_of_order_frames_keep_the_newest() {
        let mut i = Inbox::new(Clock::Lockstep);
        i.frame(frame(9, 1)).unwrap();
        assert_eq!(i.frame(frame(8, 1)), Err(Reject::StaleSeq), "arrives late");
        i.task(task(1, TaskKind::Idle)).unwrap();
        assert_eq!(i.take().unwrap().frame.seq, 9);
        // A newer frame replaces one still waiting.
        i.frame(frame(10, 3)).unwrap();
        i.frame(frame(11, 1)).unwrap();
        assert_eq!(i.take().unwrap().frame.seq, 11);
        // A frame of a tick already answered (a duplicate, a stray) is not answered again.
        assert_eq!(i.frame(frame(11, 1)), Err(Reject::StaleSeq));
        assert_eq!(i.frame(frame(7, 1)), Err(Reject::StaleSeq));
        assert!(i.take().is_none());
    }

    #[test]
    fn messages_that_do_not_fit_the_run_are_refused_by_reason() {
        let mut i = Inbox::new(Clock::Lockstep);
        i.task(task(1, swarm())).unwrap();
        i.frame(frame(10, 1)).unwrap();
        i.density(density(10)).unwrap();
        assert!(i.take().is_some());
        // Frames: far ahead, or naming a version far ahead of any seen.
        assert_eq!(i.frame(frame(10 + MAX_SEQ_AHEAD + 1, 1)), Err(Reject::FutureSeq));
        // Tasks: older than in force, far ahead, or a version rewritten.
        assert_eq!(i.task(task(0, TaskKind::Idle)), Err(Reject::UnknownTaskVersion));
        assert_eq!(i.task(task(999, TaskKind::Idle)), Err(Reject::UnknownTaskVersion));
        assert_eq!(i.task(task(1, TaskKind::Done)), Err(Reject::Conflicting));
        assert_eq!(i.task(task(1, swarm())), Ok(()), "a heartbeat");
        // Densities: of a tick answered, far ahead, or a tick's rewritten.
        assert_eq!(i.density(density(10)), Err(Reject::StaleSeq));
        assert_eq!(i.density(density(10 + MAX_SEQ_AHEAD + 1)), Err(Reject::FutureSeq));
        i.density(density(11)).unwrap();
        let mut other = density(11);
        other.center = [9.0, 9.0];
        assert_eq!(i.density(other), Err(Reject::Conflicting));
        // None of it changed what the next frame is answered with.
        i.frame(frame(11, 1)).unwrap();
        let r = i.take().unwrap();
        assert_eq!((r.task.kind.clone(), r.density.cloned()), (swarm(), Some(density(11))));
        // A run that really moved on, several task versions too, while this agent was cut
        // off is followed: its frames after a streak, then its tasks.
        let far = 11 + MAX_SEQ_AHEAD + 50;
        let streak = SeqWindow::FUTURE_STREAK as u64;
        for k in 0..streak - 1 {
            assert_eq!(i.frame(frame(far + k, 9)), Err(Reject::FutureSeq));
        }
        assert_eq!(i.frame(frame(far + streak - 1, 9)), Ok(Arrival::Queued));
        assert_eq!(i.task(task(9, TaskKind::Done)), Ok(()));
        assert_eq!(i.take().map(|r| r.task.version), Some(9));
    }

    #[test]
    fn the_scenario_faults_hide_frames_from_their_robot() {
        let toml = r#"
            name = "f"
            seed = 3
            [arena]
            x = [0.0, 2.0]
            y = [0.0, 2.0]
            [[robots]]
            pose = [0.5, 0.5]
            goal = [1.0, 1.0]
            [[robots]]
            pose = [1.5, 1.5]
            goal = [1.0, 0.5]
            [task]
            mode = "goto"
            [faults]
            drop_frames = 0.3
            [[faults.crash]]
            robot = 1
            at_s = 1.0
            restart_s = 2.0
        "#;
        let sc = protocol::scenario::parse("f.toml", toml).unwrap();
        let (mut a, mut b) = (Inbox::for_robot(Clock::Lockstep, 0, &sc), Inbox::for_robot(Clock::Lockstep, 1, &sc));
        let mut lost = 0;
        for k in 0..200u64 {
            let f = WorldFrame { time_s: k as f64 * 0.05, ..frame(k, 1) };
            let expect = if sc.faults.drops_frame(3, 0, k) { Arrival::Lost } else { Arrival::Queued };
            lost += u32::from(expect == Arrival::Lost);
            assert_eq!(a.frame(f.clone()), Ok(expect));
            let down = (1.0..2.0).contains(&f.time_s);
            assert_eq!(b.frame(f).unwrap() == Arrival::Down, down, "tick {k}");
        }
        assert!((40..80).contains(&lost), "about 30 % of 200 frames lost, got {lost}");
    }

    #[test]
    fn old_tasks_and_densities_are_forgotten() {
        let mut i = Inbox::new(Clock::Lockstep);
        for v in 1..=10 {
            i.task(task(v, TaskKind::Idle)).unwrap();
        }
        for s in 0..20 {
            i.density(density(s)).unwrap();
        }
        assert_eq!(i.tasks.len(), TASKS_KEPT);
        assert_eq!(i.densities.len(), DENSITIES_KEPT);
        i.frame(frame(1, 2)).unwrap();
        assert!(i.take().is_none(), "version 2 was forgotten");
        assert_eq!(i.newest_task().map(|t| t.version), Some(10));
    }
}
