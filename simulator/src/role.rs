//! The simulator role's logic (DESIGN.md §3, §6), free of any transport: the plant, the
//! motion-capture stand-in, the relay of each robot's beacon and phase into the next
//! frame, the task-version stamp, the lockstep gate or the real-time watchdog, and the
//! rule that a robot without a command for a tick holds still.
//!
//! Inputs arrive as the wire's bytes and are decoded here through the codec, so a
//! Zenoh shell and the transport-free harness feed it the same way; the wall-clock time
//! `now` (seconds since any fixed origin) is passed in, never read.
//!
//! One tick, as a shell drives it:
//! 1. [`Simulator::frame`] gives frame k (stamped, relays filled) and opens tick k;
//! 2. commands, acknowledgements and liveliness go in through the `on_*` methods;
//! 3. lockstep: when [`Simulator::gate`] says [`Gate::Step`], or real time: when the
//!    tick's wall time has come, [`Simulator::apply`] sets every robot's wheels;
//! 4. unless the coordinator's summary has come ([`Simulator::summary`]), which ends the
//!    run at frame k, [`Simulator::step`] advances the plant to k + 1.
//!
//! A summary, a command or an acknowledgement acts only once it decodes, validates and
//! fits the run (DESIGN.md §4); what does not is rejected and counted by reason
//! ([`protocol::Reject`]): a command naming no robot of the scenario or another robot
//! than its key, a stale, future or second answer to a tick, an acknowledgement of
//! another tick or of a task version the coordinator cannot have published, another
//! run's summary.
//!
//! Faults (DESIGN.md §5): an agent whose liveliness token goes is not waited for from
//! that moment and its robot holds still; one that comes up is waited for from the next
//! frame. The scenario's `[faults]` are applied here, as the radio link would: a dropped
//! command leaves the robot on its last command, a robot whose frame is dropped is not
//! waited for and keeps its last command, commands can reach the robots ticks late, and
//! an agent down by the crash schedule is not waited for; at its restart tick the
//! simulator waits for the fresh agent ([`Simulator::awaiting`]), so crash runs are as
//! deterministic as clean ones.

use crate::drive::Drive;
use crate::lockstep::{Gate, Lockstep};
use crate::{Mocap, Plant};
use protocol::keys::Keys;
use protocol::scenario::FaultsSpec;
use protocol::{
    Beacon, Clock, Density, Phase, Reject, RejectCounter, RunSummary, Scenario, SimStats, TickAck, Watchdog,
    WheelCommand, WorldFrame,
};
use std::collections::{BTreeSet, VecDeque};

/// What a robot's wheels do over one step.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Slot {
    /// No command: hold still.
    Hold,
    /// The robot's frame was lost: keep the last command.
    Keep,
    /// The command was lost on the way: keep the last one.
    Dropped,
    /// What drives the wheels: speeds, or a robot with dynamics' torques.
    Wheels(Drive),
}

/// The simulator of one run.
pub struct Simulator {
    clock: Clock,
    keys: Keys,
    plant: Plant,
    mocap: Mocap,
    lockstep: Lockstep,
    watchdog: Watchdog,
    /// This tick's command per robot (lockstep), or the newest one (real time).
    cmds: Vec<Slot>,
    /// The wheel speeds each robot runs now (what a lost command leaves it on).
    applied: Vec<Option<Drive>>,
    /// Commands on their way, oldest first (`faults.command_delay_ticks`).
    delayed: VecDeque<Vec<Slot>>,
    /// Real time: the newest tick each robot answered.
    answered_seq: Vec<Option<u64>>,
    faults: FaultsSpec,
    seed: u64,
    tick_s: f64,
    dropped_commands: u64,
    dropped_frames: u64,
    /// A frame has been handed out (the run has started).
    started: bool,
    /// When the coordinator's token went after the start, simulated s.
    coordinator_lost_at: Option<f64>,
    /// Each robot's newest broadcast, relayed in the next frame.
    beacons: Vec<Option<Beacon>>,
    /// Each robot's newest phase and failure reason, relayed likewise.
    phases: Vec<(Option<Phase>, Option<String>)>,
    task_version: u64,
    /// Lockstep: the density of the next tick, from its acknowledgement.
    density: Option<Density>,
    acked: bool,
    coordinator_up: bool,
    agents: BTreeSet<u32>,
    summary: Option<RunSummary>,
    /// When the current frame was handed out and when its last command came in.
    published_at: f64,
    last_answer_at: f64,
    rejects: RejectCounter,
}

impl Simulator {
    pub fn new(scenario: &Scenario, keys: Keys, clock: Clock) -> Self {
        let n = scenario.robots.len();
        Self {
            clock,
            keys,
            plant: Plant::new(scenario),
            mocap: Mocap::new(&scenario.noise, scenario.seed),
            lockstep: Lockstep::new(scenario.time.lockstep_timeout_s),
            watchdog: Watchdog::new(n, scenario.time.watchdog_s),
            cmds: vec![Slot::Hold; n],
            applied: vec![None; n],
            delayed: VecDeque::new(),
            answered_seq: vec![None; n],
            faults: scenario.faults.clone(),
            seed: scenario.seed,
            tick_s: scenario.time.tick_s,
            dropped_commands: 0,
            dropped_frames: 0,
            started: false,
            coordinator_lost_at: None,
            beacons: vec![None; n],
            phases: vec![(None, None); n],
            task_version: 0,
            density: None,
            acked: false,
            coordinator_up: false,
            agents: BTreeSet::new(),
            summary: None,
            published_at: 0.0,
            last_answer_at: 0.0,
            rejects: RejectCounter::default(),
        }
    }

    /// A wheel command from key `key`. Returns whether the lockstep gate may now open,
    /// so a shell wakes its loop once per tick, not once per message.
    pub fn on_command(&mut self, key: &str, bytes: &[u8], now: f64) -> bool {
        let Some(c) = self.rejects.decode::<WheelCommand>(key, bytes) else { return false };
        let r = c.robot as usize;
        let fits = if r >= self.cmds.len() {
            Err(Reject::UnknownRobot)
        } else if self.keys.parse_robot(key).map(|(id, _)| id) != Some(c.robot) {
            Err(Reject::WrongKey)
        } else {
            match self.clock {
                Clock::Lockstep => self.lockstep.command(c.robot, c.seq),
                Clock::Realtime if c.seq > self.plant.tick() => Err(Reject::FutureSeq),
                Clock::Realtime if self.answered_seq[r].is_some_and(|s| s >= c.seq) => Err(Reject::StaleSeq),
                Clock::Realtime => Ok(()),
            }
        };
        if let Err(why) = fits {
            self.rejects.reject(key, why);
            return false;
        }
        match self.clock {
            Clock::Lockstep => self.last_answer_at = now,
            Clock::Realtime => {
                self.answered_seq[r] = Some(c.seq);
                self.watchdog.fed(c.robot, now);
            }
        }
        if self.faults.drops_command(self.seed, c.robot, c.seq) {
            self.cmds[r] = Slot::Dropped;
        } else {
            self.cmds[r] = Slot::Wheels(match c.torque_nm {
                Some(t) => Drive::Torque(t),
                None => Drive::Speed([c.left_rad_s, c.right_rad_s]),
            });
            self.beacons[r] = c.beacon;
            self.phases[r] = (c.phase, c.failure);
        }
        self.clock == Clock::Lockstep && self.lockstep.ready()
    }

    /// The coordinator's acknowledgement: tick `seq` may run under its task version.
    /// Returns whether a shell should look again (an acknowledgement also completes the
    /// start-up). Lockstep: it must name the next tick (tick 0 before the start) and the
    /// task version in force or the next one.
    pub fn on_ack(&mut self, key: &str, bytes: &[u8]) -> bool {
        let Some(a) = self.rejects.decode::<TickAck>(key, bytes) else { return false };
        let fits = if a.task_version < self.task_version || a.task_version > self.task_version + 1 {
            Err(Reject::UnknownTaskVersion)
        } else if self.clock == Clock::Realtime {
            Ok(())
        } else if !self.started {
            match a.seq {
                0 => Ok(()),
                _ => Err(Reject::FutureSeq),
            }
        } else {
            self.lockstep.acknowledge(a.seq)
        };
        if let Err(why) = fits {
            self.rejects.reject(key, why);
            // The acknowledgement of the tick just stepped on the timeout: late, but its
            // version is the one in force now (else every later one would look unknown).
            if why == Reject::StaleSeq && self.started && a.seq == self.lockstep.tick() {
                self.task_version = a.task_version;
            }
            return false;
        }
        self.acked = true;
        self.task_version = a.task_version;
        self.density = a.density;
        true
    }

    /// The run's summary: the simulator stops before its next step. Another run's
    /// summary is rejected.
    pub fn on_summary(&mut self, key: &str, bytes: &[u8]) -> bool {
        let Some(s) = self.rejects.decode_summary(key, bytes, self.keys.run()) else { return false };
        self.summary.get_or_insert(s);
        true
    }

    /// A liveliness token of `role` `id` came up or went.
    pub fn on_alive(&mut self, role: &str, id: &str, up: bool) {
        match role {
            "agent" => {
                if let Ok(id) = id.parse::<u32>() {
                    // A crashed agent's token going is old news: the schedule dropped it at
                    // its crash tick ([`Simulator::frame`]), and a late Delete must not
                    // drop the fresh agent that may already be up.
                    let crashed = !up && self.faults.down(id, self.plant.time_s());
                    if (id as usize) < self.cmds.len() && !crashed {
                        self.lockstep.set_live(id, up);
                        if up {
                            self.agents.insert(id);
                        } else {
                            self.agents.remove(&id);
                        }
                    }
                }
            }
            "coordinator" => {
                self.coordinator_up = up;
                if !up && self.started {
                    self.coordinator_lost_at.get_or_insert(self.plant.time_s());
                }
            }
            _ => {}
        }
    }

    /// Why the run cannot go on: the coordinator went after the start and before its
    /// summary (after the summary its going is the run's normal end).
    pub fn lost(&self) -> Option<String> {
        match self.summary {
            Some(_) => None,
            None => self.coordinator_lost_at.map(|t| format!("coordinator lost at t = {t:.2} s")),
        }
    }

    /// Lockstep: robots whose agent restarts at the current tick by the crash schedule
    /// and is not up yet; a shell waits for them before it hands out the frame.
    pub fn awaiting(&self) -> Vec<u32> {
        if self.faults.crashes.is_empty() {
            return Vec::new();
        }
        let t = self.plant.time_s();
        (0..self.cmds.len() as u32)
            .filter(|r| self.faults.restarts(*r, t, self.tick_s) && !self.lockstep.is_live(*r))
            .collect()
    }

    /// Whether the run may start: every agent and the coordinator live, tick 0
    /// acknowledged. `Err` names what is missing.
    pub fn ready(&self) -> Result<(), String> {
        if self.agents.len() >= self.cmds.len() && self.coordinator_up && self.acked {
            return Ok(());
        }
        let missing: Vec<u32> = (0..self.cmds.len() as u32).filter(|i| !self.agents.contains(i)).collect();
        Err(format!(
            "agents {missing:?} not live, coordinator up {}, tick 0 acknowledged {}",
            self.coordinator_up, self.acked
        ))
    }

    /// Opens the plant's current tick k at `now` and returns frame k: the motion
    /// capture's view, stamped with the task version in force and carrying the density
    /// of its acknowledgement (lockstep), each robot's beacon and phase of its previous
    /// command relayed.
    pub fn frame(&mut self, now: f64) -> WorldFrame {
        let k = self.plant.tick();
        let t = self.plant.time_s();
        let mut frame = self.mocap.observe(self.plant.frame());
        if self.clock == Clock::Lockstep {
            frame.task_version = self.task_version;
            frame.density = self.density.take();
        }
        for ((r, b), ph) in frame.robots.iter_mut().zip(&self.beacons).zip(&self.phases) {
            r.beacon = *b;
            r.phase = ph.0;
            r.failure.clone_from(&ph.1);
        }
        let (faults, seed) = (&self.faults, self.seed);
        let lost_frame = |r: u32| faults.drops_frame(seed, r, k);
        let down = |r: u32| faults.down(r, t);
        let n = self.cmds.len() as u32;
        self.dropped_frames += (0..n).filter(|r| !down(*r) && lost_frame(*r)).count() as u64;
        // A crash by the schedule drops its agent here, at its first tick, whenever its
        // token's news comes: only a fresh agent's token makes it live again.
        for r in (0..n).filter(|r| down(*r) && !faults.down(*r, t - self.tick_s)) {
            self.lockstep.set_live(r, false);
        }
        self.lockstep.begin(k, now, (0..n).filter(|r| down(*r) || lost_frame(*r)));
        if self.clock == Clock::Lockstep {
            for (r, c) in self.cmds.iter_mut().enumerate() {
                *c = if !down(r as u32) && lost_frame(r as u32) { Slot::Keep } else { Slot::Hold };
            }
        }
        self.started = true;
        self.published_at = now;
        frame
    }

    /// Lockstep: whether tick k may be stepped at `now` (every live agent answered and
    /// the coordinator acknowledged, or the timeout passed).
    pub fn gate(&mut self, now: f64) -> Gate {
        self.lockstep.gate(now)
    }

    /// Lockstep: what tick k still waits for, in words (for a harness's error).
    pub fn waiting_for(&self) -> String {
        format!(
            "agents {:?} have not answered, coordinator acknowledged {}",
            self.lockstep.unanswered(),
            self.lockstep.acknowledged()
        )
    }

    /// Sets every robot's wheels for the step from k to k + 1. A robot without a
    /// command for this tick (lockstep), or whose commands went silent for longer than
    /// `time.watchdog_s` (real time), holds still; one whose command or frame was lost
    /// keeps its last command; with `faults.command_delay_ticks` = d, the commands
    /// answering frame k − d are the ones applied. Returns the round trip of this tick,
    /// frame to its last command, s, when every live agent answered (lockstep).
    pub fn apply(&mut self, now: f64) -> Option<f64> {
        let stale: BTreeSet<u32> = match self.clock {
            Clock::Realtime => self.watchdog.stale(now).collect(),
            Clock::Lockstep => BTreeSet::new(),
        };
        let d = self.faults.command_delay_ticks as usize;
        let now_slots: Vec<Slot> = if d == 0 {
            std::mem::take(&mut self.cmds)
        } else {
            self.delayed.push_back(self.cmds.clone());
            match self.delayed.len() > d {
                true => self.delayed.pop_front().unwrap_or_default(),
                false => vec![Slot::Hold; self.cmds.len()],
            }
        };
        for (r, slot) in now_slots.iter().enumerate() {
            let wheels = match slot {
                _ if stale.contains(&(r as u32)) => None,
                Slot::Hold => None,
                Slot::Keep => self.applied[r],
                Slot::Dropped => {
                    self.dropped_commands += 1;
                    self.applied[r]
                }
                Slot::Wheels(w) => Some(*w),
            };
            match wheels {
                Some(Drive::Speed([l, rr])) => self.plant.set_command(r as u32, l, rr),
                Some(Drive::Torque([l, rr])) => self.plant.set_torque(r as u32, l, rr),
                None => self.plant.hold(r as u32),
            }
            self.applied[r] = wheels;
        }
        if d == 0 {
            self.cmds = now_slots;
        }
        // Real time keeps the newest command: a lost one is counted once, then kept.
        if self.clock == Clock::Realtime {
            self.cmds.iter_mut().filter(|c| **c == Slot::Dropped).for_each(|c| *c = Slot::Keep);
        }
        (self.clock == Clock::Lockstep && self.lockstep.unanswered().is_empty())
            .then_some(self.last_answer_at - self.published_at)
    }

    /// Advances the plant one tick.
    pub fn step(&mut self) {
        self.plant.step();
    }

    /// The summary, once the coordinator has published it.
    pub fn summary(&self) -> Option<&RunSummary> {
        self.summary.as_ref()
    }

    pub fn tick(&self) -> u64 {
        self.plant.tick()
    }

    /// Simulated time of the current tick, s.
    pub fn time_s(&self) -> f64 {
        self.plant.time_s()
    }

    /// The end-of-run report. Timing figures are the shell's: `wall_s` of the run,
    /// round trips and plant steps, ms (sorted in place for their median).
    pub fn stats(&self, wall_s: f64, round_trips_ms: &mut [f64], steps_ms: &mut [f64]) -> SimStats {
        let ticks = self.plant.tick();
        let (rtt_med, rtt_p99) = mechanics::stats::median_p99(round_trips_ms);
        let (step_med, _) = mechanics::stats::median_p99(steps_ms);
        SimStats {
            ticks,
            wall_s,
            ticks_per_s: ticks as f64 / wall_s.max(1e-9),
            real_time_factor: self.plant.time_s() / wall_s.max(1e-9),
            round_trip_median_ms: rtt_med,
            round_trip_p99_ms: rtt_p99,
            step_median_ms: step_med,
            lockstep_timeouts: self.lockstep.timeouts,
            late_commands: self.lockstep.late,
            rejected_messages: self.rejects.count(),
            rejected_by_reason: self.rejects.by_reason(),
            dropped_commands: self.dropped_commands,
            dropped_frames: self.dropped_frames,
            final_objects: self.plant.frame().objects.iter().map(|o| o.pose).collect(),
            safety_stops: Default::default(),
            battery_low: Vec::new(),
        }
    }
}
