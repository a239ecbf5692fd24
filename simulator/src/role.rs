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
//! A summary, a command or an acknowledgement acts only once it decodes and validates; a
//! command that names another robot than its key, or no robot of the scenario, is
//! rejected and counted like a payload that does not decode.

use crate::lockstep::{Gate, Lockstep, Watchdog};
use crate::{Mocap, Plant};
use protocol::keys::Keys;
use protocol::{
    Beacon, Clock, Phase, RejectCounter, RunSummary, Scenario, SimStats, TickAck, WheelCommand, WorldFrame,
};
use std::collections::BTreeSet;

/// The simulator of one run.
pub struct Simulator {
    clock: Clock,
    keys: Keys,
    plant: Plant,
    mocap: Mocap,
    lockstep: Lockstep,
    watchdog: Watchdog,
    /// This tick's command per robot (lockstep), or the newest one (real time).
    cmds: Vec<Option<[f64; 2]>>,
    /// Each robot's newest broadcast, relayed in the next frame.
    beacons: Vec<Option<Beacon>>,
    /// Each robot's newest phase and failure reason, relayed likewise.
    phases: Vec<(Option<Phase>, Option<String>)>,
    task_version: u64,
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
            cmds: vec![None; n],
            beacons: vec![None; n],
            phases: vec![(None, None); n],
            task_version: 0,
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
        if self.keys.parse_robot(key).map(|(id, _)| id) != Some(c.robot) {
            self.rejects.reject(key, "the command names another robot than its key");
            return false;
        }
        let r = c.robot as usize;
        if r >= self.cmds.len() {
            self.rejects.reject(key, "no such robot in the scenario");
            return false;
        }
        match self.clock {
            Clock::Lockstep => {
                if !self.lockstep.command(c.robot, c.seq) {
                    return false;
                }
                self.last_answer_at = now;
            }
            Clock::Realtime => self.watchdog.fed(c.robot, now),
        }
        self.cmds[r] = Some([c.left_rad_s, c.right_rad_s]);
        self.beacons[r] = c.beacon;
        self.phases[r] = (c.phase, c.failure);
        self.clock == Clock::Lockstep && self.lockstep.ready()
    }

    /// The coordinator's acknowledgement: tick `seq` may run under its task version.
    /// Returns whether a shell should look again (always, once it decodes: an
    /// acknowledgement also completes the start-up).
    pub fn on_ack(&mut self, key: &str, bytes: &[u8]) -> bool {
        let Some(a) = self.rejects.decode::<TickAck>(key, bytes) else { return false };
        self.acked = true;
        self.task_version = self.task_version.max(a.task_version);
        self.lockstep.task(a.seq);
        true
    }

    /// The run's summary: the simulator stops before its next step.
    pub fn on_summary(&mut self, key: &str, bytes: &[u8]) -> bool {
        match self.rejects.decode::<RunSummary>(key, bytes) {
            Some(s) => {
                self.summary.get_or_insert(s);
                true
            }
            None => false,
        }
    }

    /// A liveliness token of `role` `id` came up or went.
    pub fn on_alive(&mut self, role: &str, id: &str, up: bool) {
        match role {
            "agent" => {
                if let Ok(id) = id.parse::<u32>() {
                    if (id as usize) < self.cmds.len() {
                        self.lockstep.set_live(id, up);
                        if up {
                            self.agents.insert(id);
                        } else {
                            self.agents.remove(&id);
                        }
                    }
                }
            }
            "coordinator" => self.coordinator_up = up,
            _ => {}
        }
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
    /// capture's view, stamped with the task version in force (lockstep), each robot's
    /// beacon and phase of its previous command relayed.
    pub fn frame(&mut self, now: f64) -> WorldFrame {
        let k = self.plant.tick();
        let mut frame = self.mocap.observe(self.plant.frame());
        frame.task_version = if self.clock == Clock::Lockstep { self.task_version } else { 0 };
        for ((r, b), ph) in frame.robots.iter_mut().zip(&self.beacons).zip(&self.phases) {
            r.beacon = *b;
            r.phase = ph.0;
            r.failure.clone_from(&ph.1);
        }
        self.lockstep.begin(k, now);
        if self.clock == Clock::Lockstep {
            self.cmds.iter_mut().for_each(|c| *c = None);
        }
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
    /// `time.watchdog_s` (real time), holds still. Returns the round trip of this tick,
    /// frame to its last command, s, when every robot answered (lockstep).
    pub fn apply(&mut self, now: f64) -> Option<f64> {
        let stale: BTreeSet<u32> = match self.clock {
            Clock::Realtime => self.watchdog.stale(now).collect(),
            Clock::Lockstep => BTreeSet::new(),
        };
        for (r, c) in self.cmds.iter().enumerate() {
            match c {
                Some([l, rr]) if !stale.contains(&(r as u32)) => self.plant.set_command(r as u32, *l, *rr),
                _ => self.plant.hold(r as u32),
            }
        }
        (self.clock == Clock::Lockstep && self.cmds.iter().all(Option::is_some))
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
            final_objects: self.plant.frame().objects.iter().map(|o| o.pose).collect(),
        }
    }
}
