//! The bridge role's logic (DESIGN.md §1, §5, §6), free of any transport and clock: in a
//! real lab it stands where the simulator stands. Motion-capture frames in (at whatever
//! rate Motive streams, 120–360 Hz as a rule): the newest pose of each body is kept
//! (robots and objects mapped from rigid-body ids by the lab file, Motive's floor taken
//! to the arena by the lab's transform), with its velocity over the last tick. World
//! frames out at the scenario's tick (`time.tick_s`, [`Bridge::next_frame_at`] says
//! when), each robot's beacon and phase relayed as the simulator relays them. Agents'
//! wheel commands in, wheel speeds for the robots out, in steps/s clamped to each
//! model's limit.
//!
//! Real time only. Safety: a robot gets zero wheel speeds ([`Stop`]) when it has had
//! no command yet, when its commands stop for `time.watchdog_s` (the shared
//! [`protocol::Watchdog`]), when its rigid body is untracked or absent for
//! `mocap.lost_body_s`, when the whole motion capture is silent for `mocap.silence_s`,
//! when its battery has read below the lab's `battery_low_v` for
//! [`crate::lab::BATTERY_LOW_FOR_S`] (for the rest of the run), every robot at once
//! when the coordinator goes before its summary, and once the bridge is shutting down
//! (Ctrl-C, exit, the run's end). Commands and the coordinator's messages are decoded
//! and checked as the simulator checks them; what does not fit is rejected and counted.
//!
//! One core in three files: this one holds the state, the run's membership and
//! admission (commands, acknowledgements, liveliness, the summary) and the report;
//! [`tracking`] turns motion-capture frames into world frames at the tick; [`safety`]
//! decides every robot's wheels.

mod safety;
mod tracking;

pub use safety::{Stop, Wheels, NO_BATTERY_READING_V};

use crate::lab::{Lab, Model};
use protocol::keys::Keys;
use protocol::{Beacon, Phase, Reject, RejectCounter, RunSummary, Scenario, SimStats, TickAck, Watchdog, WheelCommand};
use safety::Batteries;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use tracking::Seen;

pub struct Bridge {
    keys: Keys,
    /// Scenario robot i: its rigid body, its speed limit (steps/s), steps per turn.
    robot_body: Vec<i32>,
    limit: Vec<i16>,
    steps_per_rev: u32,
    object_body: Vec<i32>,
    transform: crate::lab::Transform2,
    tick_s: f64,
    battery: Batteries,
    /// The newest motion-capture frame number (for the latency stamps).
    last_mocap_number: Option<i32>,
    /// Every rigid-body id the stream has carried (what a wrong id in the lab file is
    /// told against).
    stream_ids: BTreeSet<i32>,
    silence_s: f64,
    lost_body_s: f64,
    watchdog: Watchdog,
    cmds: Vec<Option<(f64, f64, u64)>>,
    answered_seq: Vec<Option<u64>>,
    beacons: Vec<Option<Beacon>>,
    phases: Vec<(Option<Phase>, Option<String>)>,
    robots_seen: Vec<Option<Seen>>,
    objects_seen: Vec<Option<Seen>>,
    /// Wall time each robot's body was last tracked.
    tracked_at: Vec<Option<f64>>,
    last_mocap_at: Option<f64>,
    /// World frame seq → the mocap frame it came from (the newest few).
    mocap_of_seq: VecDeque<(u64, i32)>,
    seq: u64,
    /// The tick slot the next world frame is due in (after the start).
    next_slot: u64,
    started_at: Option<f64>,
    coordinator_up: bool,
    coordinator_lost_at: Option<f64>,
    agents: BTreeSet<u32>,
    acked: bool,
    summary: Option<RunSummary>,
    shutdown: bool,
    rejects: RejectCounter,
    mocap_frames: u64,
    bad_mocap: u64,
    /// Safety stops by reason: how many times a robot went from moving to stopped.
    stops: BTreeMap<&'static str, u64>,
    stopped: Vec<Option<Stop>>,
}

impl Bridge {
    pub fn new(scenario: &Scenario, lab: &Lab, keys: Keys) -> Result<Self, String> {
        lab.check(scenario)?;
        let n = scenario.robots.len();
        let link = |id: u32| lab.robots.iter().find(|l| l.id == id).ok_or(format!("robot {id} not in the lab"));
        let mut robot_body = Vec::with_capacity(n);
        let mut limit = Vec::with_capacity(n);
        for (i, r) in scenario.robots.iter().enumerate() {
            if r.id as usize != i {
                return Err(format!("robot ids must be 0..{n} in order; robot {i} has id {}", r.id));
            }
            let l = link(r.id)?;
            robot_body.push(l.body);
            let model_limit = i32::from(Model::max_steps_per_s(l.model));
            let scenario_limit = i32::try_from(scenario.robot_model.max_steps_per_s).unwrap_or(i32::MAX);
            limit.push(model_limit.min(scenario_limit).max(0) as i16);
        }
        let object_body = (0..scenario.objects.len() as u32)
            .map(|j| lab.objects.iter().find(|o| o.id == j).map(|o| o.body).ok_or(format!("object {j} not in the lab")))
            .collect::<Result<_, _>>()?;
        Ok(Self {
            keys,
            robot_body,
            limit,
            steps_per_rev: scenario.robot_model.steps_per_rev,
            object_body,
            transform: lab.mocap.transform,
            tick_s: scenario.time.tick_s,
            battery: Batteries::new(n, lab.battery_low_v),
            last_mocap_number: None,
            stream_ids: BTreeSet::new(),
            silence_s: lab.mocap.silence_s,
            lost_body_s: lab.mocap.lost_body_s,
            watchdog: Watchdog::new(n, scenario.time.watchdog_s),
            cmds: vec![None; n],
            answered_seq: vec![None; n],
            beacons: vec![None; n],
            phases: vec![(None, None); n],
            robots_seen: vec![None; n],
            objects_seen: vec![None; scenario.objects.len()],
            tracked_at: vec![None; n],
            last_mocap_at: None,
            mocap_of_seq: VecDeque::with_capacity(256),
            seq: 0,
            next_slot: 0,
            started_at: None,
            coordinator_up: false,
            coordinator_lost_at: None,
            agents: BTreeSet::new(),
            acked: false,
            summary: None,
            shutdown: false,
            rejects: RejectCounter::default(),
            mocap_frames: 0,
            bad_mocap: 0,
            stops: BTreeMap::new(),
            stopped: vec![Some(Stop::Watchdog); n],
        })
    }

    /// A wheel command from key `key` at `now`; returns the robot it moves, if it fits.
    pub fn on_command(&mut self, key: &str, bytes: &[u8], now: f64) -> Option<u32> {
        let c = self.rejects.decode::<WheelCommand>(key, bytes)?;
        let r = c.robot as usize;
        let fits = if r >= self.cmds.len() {
            Err(Reject::UnknownRobot)
        } else if self.keys.parse_robot(key).map(|(id, _)| id) != Some(c.robot) {
            Err(Reject::WrongKey)
        } else if self.started_at.is_none() || c.seq >= self.seq {
            Err(Reject::FutureSeq)
        } else if self.answered_seq[r].is_some_and(|s| s >= c.seq) {
            Err(Reject::StaleSeq)
        } else {
            Ok(())
        };
        if let Err(why) = fits {
            self.rejects.reject(key, why);
            return None;
        }
        self.answered_seq[r] = Some(c.seq);
        self.watchdog.fed(c.robot, now);
        self.cmds[r] = Some((c.left_rad_s, c.right_rad_s, c.seq));
        self.beacons[r] = c.beacon;
        self.phases[r] = (c.phase, c.failure);
        Some(c.robot)
    }

    /// The coordinator's acknowledgement (of tick 0 before the start).
    pub fn on_ack(&mut self, key: &str, bytes: &[u8]) {
        if self.rejects.decode::<TickAck>(key, bytes).is_some() {
            self.acked = true;
        }
    }

    pub fn on_summary(&mut self, key: &str, bytes: &[u8]) -> bool {
        let Some(s) = self.rejects.decode_summary(key, bytes, self.keys.run()) else { return false };
        self.summary.get_or_insert(s);
        true
    }

    /// A liveliness token of `role` `id` came up or went, at `now`.
    pub fn on_alive(&mut self, role: &str, id: &str, up: bool, now: f64) {
        match (role, id.parse::<u32>()) {
            ("agent", Ok(i)) if (i as usize) < self.cmds.len() => {
                if up {
                    self.agents.insert(i);
                } else {
                    self.agents.remove(&i);
                }
            }
            ("coordinator", _) => {
                self.coordinator_up = up;
                if !up && self.started_at.is_some() {
                    self.coordinator_lost_at.get_or_insert(now);
                }
            }
            _ => {}
        }
    }

    /// Whether the run may start: every agent and the coordinator live, tick 0
    /// acknowledged, every body seen. `Err` names what is missing.
    pub fn ready(&self) -> Result<(), String> {
        let (robots, objects) = self.unseen();
        if self.agents.len() >= self.cmds.len()
            && self.coordinator_up
            && self.acked
            && robots.is_empty()
            && objects.is_empty()
        {
            return Ok(());
        }
        let missing: Vec<u32> = (0..self.cmds.len() as u32).filter(|i| !self.agents.contains(i)).collect();
        let mut why = Vec::new();
        if !missing.is_empty() {
            why.push(format!("agents {missing:?} not live"));
        }
        if !self.coordinator_up {
            why.push("no coordinator".to_string());
        } else if !self.acked {
            why.push("tick 0 not acknowledged".to_string());
        }
        if !robots.is_empty() || !objects.is_empty() {
            let bodies = |idx: &[u32], of: &[i32]| -> Vec<i32> { idx.iter().map(|i| of[*i as usize]).collect() };
            let stream = if self.mocap_frames == 0 {
                "no motion-capture frame yet".to_string()
            } else {
                format!("the stream carries rigid bodies {:?}", self.stream_ids)
            };
            why.push(format!(
                "robots {robots:?} (bodies {:?}) and objects {objects:?} (bodies {:?}) not seen tracked; {stream}",
                bodies(&robots, &self.robot_body),
                bodies(&objects, &self.object_body)
            ));
        }
        Err(why.join("; "))
    }

    /// Starts the run at `now`: the next motion-capture frame is world frame 0.
    pub fn start(&mut self, now: f64) {
        self.started_at.get_or_insert(now);
    }

    pub fn started(&self) -> bool {
        self.started_at.is_some()
    }

    /// Why the run cannot go on at `now`: the coordinator went before its summary, and
    /// `time.watchdog_s` (the grace in which its summary may still come) has passed.
    /// Its robots stopped the moment it went.
    pub fn lost(&self, now: f64) -> Option<String> {
        let start = self.started_at?;
        match (self.summary.as_ref(), self.coordinator_lost_at) {
            (None, Some(t)) if now - t >= self.watchdog.timeout_s() => {
                Some(format!("coordinator lost at t = {:.2} s", t - start))
            }
            _ => None,
        }
    }

    pub fn summary(&self) -> Option<&RunSummary> {
        self.summary.as_ref()
    }

    /// The end-of-run report in the simulator's shape: frames published, rejections,
    /// safety stops (in `dropped_commands`: none are dropped; see `stops`).
    pub fn stats(&self, wall_s: f64) -> SimStats {
        SimStats {
            ticks: self.seq,
            wall_s,
            ticks_per_s: self.seq as f64 / wall_s.max(1e-9),
            real_time_factor: 1.0,
            round_trip_median_ms: 0.0,
            round_trip_p99_ms: 0.0,
            step_median_ms: 0.0,
            lockstep_timeouts: 0,
            late_commands: 0,
            rejected_messages: self.rejects.count(),
            rejected_by_reason: self.rejects.by_reason(),
            dropped_commands: 0,
            dropped_frames: self.bad_mocap,
            final_objects: self.objects_seen.iter().map(|s| s.as_ref().map(|s| s.pose).unwrap_or_default()).collect(),
            safety_stops: self.stops.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
            battery_low: self
                .battery_low()
                .into_iter()
                .map(|(robot, battery_v)| protocol::BatteryStop { robot, battery_v, threshold_v: self.battery.low_v })
                .collect(),
        }
    }

    pub fn mocap_frames(&self) -> u64 {
        self.mocap_frames
    }
}
