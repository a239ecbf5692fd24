//! The agent's lockstep inbox (DESIGN.md §6): which task and which density go with which
//! frame, whatever order the three arrive in.
//!
//! In lockstep, frame k names the task version it runs under (the one the coordinator
//! computed from frame k − 1), and a swarm task with the coordinator's mean needs the
//! density of tick k; the frame is answered once both are in. In real time the newest
//! frame is answered under the newest task and density. Pure: no transport, no clock.

use crate::Agent;
use protocol::{Clock, Density, Task, WorldFrame};
use std::collections::BTreeMap;

/// Task versions kept: a frame names the version in force, at most one change old.
const TASKS_KEPT: usize = 4;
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
}

/// One frame's inputs, ready to be answered.
pub struct Ready<'a> {
    pub frame: WorldFrame,
    pub task: &'a Task,
    pub density: Option<&'a Density>,
}

impl Inbox {
    pub fn new(clock: Clock) -> Self {
        Self { clock, tasks: BTreeMap::new(), densities: BTreeMap::new(), pending: None, answered: None }
    }

    /// A frame; an older one still waiting is dropped (it can no longer be answered in
    /// time). A frame no newer than the one waiting or the last one answered is ignored:
    /// a tick is answered once.
    pub fn frame(&mut self, f: WorldFrame) {
        let newer = |seq: u64| f.seq > seq;
        if self.pending.as_ref().is_none_or(|p| newer(p.seq)) && self.answered.is_none_or(newer) {
            self.pending = Some(f);
        }
    }

    pub fn task(&mut self, t: Task) {
        self.tasks.insert(t.version, t);
        while self.tasks.len() > TASKS_KEPT {
            self.tasks.pop_first();
        }
    }

    pub fn density(&mut self, d: Density) {
        self.densities.insert(d.seq, d);
        while self.densities.len() > DENSITIES_KEPT {
            self.densities.pop_first();
        }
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
        WorldFrame { seq, time_s: seq as f64 * 0.05, task_version, robots: vec![], objects: vec![] }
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
        i.task(task(1, TaskKind::Idle));
        i.frame(frame(7, 2));
        assert!(i.take().is_none(), "version 2 has not arrived");
        i.task(task(2, TaskKind::Done));
        let r = i.take().expect("ready once version 2 is in");
        assert_eq!((r.frame.seq, r.task.version), (7, 2));
        assert!(i.take().is_none(), "a frame is answered once");
    }

    #[test]
    fn a_task_change_between_two_frames_applies_from_the_frame_that_names_it() {
        let mut i = Inbox::new(Clock::Lockstep);
        i.task(task(1, TaskKind::Idle));
        // The coordinator's change arrives before frame 3, which still runs under v1.
        i.task(task(2, TaskKind::Done));
        i.frame(frame(3, 1));
        assert_eq!(i.take().unwrap().task.kind, TaskKind::Idle);
        i.frame(frame(4, 2));
        assert_eq!(i.take().unwrap().task.kind, TaskKind::Done);
        // Real time takes the newest task whatever the frame names.
        let mut rt = Inbox::new(Clock::Realtime);
        rt.task(task(1, TaskKind::Idle));
        rt.task(task(2, TaskKind::Done));
        rt.frame(frame(3, 0));
        assert_eq!(rt.take().unwrap().task.version, 2);
    }

    #[test]
    fn a_density_that_comes_late_is_waited_for_and_matched_by_tick() {
        let mut i = Inbox::new(Clock::Lockstep);
        i.task(task(1, swarm()));
        i.density(density(4));
        i.frame(frame(5, 1));
        assert!(i.take().is_none(), "the density of tick 5 is not in; 4's is not used");
        i.density(density(6)); // ahead of the frames: kept for later
        assert!(i.take().is_none());
        i.density(density(5));
        let r = i.take().unwrap();
        assert_eq!((r.frame.seq, r.density.map(|d| d.seq)), (5, Some(5)));
        i.frame(frame(6, 1));
        assert_eq!(i.take().unwrap().density.map(|d| d.seq), Some(6));
    }

    #[test]
    fn out_of_order_frames_keep_the_newest() {
        let mut i = Inbox::new(Clock::Lockstep);
        i.frame(frame(9, 1));
        i.frame(frame(8, 1)); // arrives late: ignored
        i.task(task(1, TaskKind::Idle));
        assert_eq!(i.take().unwrap().frame.seq, 9);
        // A newer frame replaces one still waiting.
        i.frame(frame(10, 3));
        i.frame(frame(11, 1));
        assert_eq!(i.take().unwrap().frame.seq, 11);
        // A frame of a tick already answered (a duplicate, a stray) is not answered again.
        i.frame(frame(11, 1));
        i.frame(frame(7, 1));
        assert!(i.take().is_none());
    }

    #[test]
    fn old_tasks_and_densities_are_forgotten() {
        let mut i = Inbox::new(Clock::Lockstep);
        for v in 1..=10 {
            i.task(task(v, TaskKind::Idle));
        }
        for s in 0..20 {
            i.density(density(s));
        }
        assert_eq!(i.tasks.len(), TASKS_KEPT);
        assert_eq!(i.densities.len(), DENSITIES_KEPT);
        i.frame(frame(1, 2));
        assert!(i.take().is_none(), "version 2 was forgotten");
        assert_eq!(i.newest_task().map(|t| t.version), Some(10));
    }
}
