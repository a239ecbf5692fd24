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

use crate::lab::{Lab, Model};
use crate::natnet;
use protocol::keys::Keys;
use protocol::{
    Beacon, ObjectState, Phase, Pose2, Reject, RejectCounter, RobotState, RunSummary, Scenario, SimStats, TickAck,
    Twist2, Watchdog, WheelCommand, WorldFrame,
};
use std::collections::{BTreeMap, BTreeSet, VecDeque};

/// Why a robot is sent zero wheel speeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stop {
    /// Its agent has not commanded it yet, or its commands stopped (the watchdog).
    Watchdog,
    /// Its rigid body is untracked or absent.
    BodyLost,
    /// No motion-capture frame for `mocap.silence_s`.
    MocapSilent,
    /// Its battery read low (latched for the run).
    BatteryLow,
    /// The coordinator went before its summary.
    CoordinatorLost,
    /// The bridge is shutting down.
    Shutdown,
}

impl Stop {
    pub fn as_str(self) -> &'static str {
        match self {
            Stop::Watchdog => "watchdog",
            Stop::BodyLost => "body_lost",
            Stop::MocapSilent => "mocap_silent",
            Stop::BatteryLow => "battery_low",
            Stop::CoordinatorLost => "coordinator_lost",
            Stop::Shutdown => "shutdown",
        }
    }
}

/// What one robot's wheels are to do now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wheels {
    pub robot: u32,
    pub left_steps_s: i16,
    pub right_steps_s: i16,
    pub stop: Option<Stop>,
    /// The motion-capture frame number the command answers (for latency stamps).
    pub mocap_frame: Option<i32>,
}

/// Where a tracked body was last seen, and its velocity.
///
/// The velocity is the pose's difference over the last tick of motion-capture time
/// (`time.tick_s`): from the newest pose back to the newest sample at least a tick
/// older. That is the mean of the frame-to-frame velocities over the tick, so the
/// stream's noise, divided by 1/240 s at 240 Hz, is averaged out; at 20 Hz (one
/// sample a tick) it is the plain difference of the two newest poses.
#[derive(Debug, Clone)]
struct Seen {
    pose: Pose2,
    mocap_time_s: f64,
    twist: Twist2,
    /// (Motive time, pose) over the last tick, oldest first.
    history: VecDeque<(f64, Pose2)>,
}

/// Battery readings below this are no readings, V.
pub const NO_BATTERY_READING_V: f64 = 1.0;

/// Samples kept per body for its velocity: a tick at 360 Hz and more.
const HISTORY: usize = 64;

impl Seen {
    fn new(pose: Pose2, t: f64) -> Self {
        let mut history = VecDeque::with_capacity(HISTORY);
        history.push_back((t, pose));
        Self { pose, mocap_time_s: t, twist: Twist2::default(), history }
    }

    fn update(&mut self, pose: Pose2, t: f64, window_s: f64) {
        if t <= self.mocap_time_s {
            // A repeated or older Motive timestamp: the pose, not a velocity.
            self.pose = pose;
            return;
        }
        if t - self.mocap_time_s > 4.0 * window_s {
            // Back after a gap: no velocity from poses that old.
            *self = Self::new(pose, t);
            return;
        }
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back((t, pose));
        while self.history.len() > 2 && self.history[1].0 <= t - window_s {
            self.history.pop_front();
        }
        let (t0, p0) = self.history[0];
        let dt = t - t0;
        let dth =
            (pose.theta - p0.theta + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        self.twist = Twist2 { vx: (pose.x - p0.x) / dt, vy: (pose.y - p0.y) / dt, omega: dth / dt };
        self.pose = pose;
        self.mocap_time_s = t;
    }
}

pub struct Bridge {
    keys: Keys,
    /// Scenario robot i: its rigid body, its speed limit (steps/s), steps per turn.
    robot_body: Vec<i32>,
    limit: Vec<i16>,
    steps_per_rev: u32,
    object_body: Vec<i32>,
    transform: crate::lab::Transform2,
    tick_s: f64,
    battery_low_v: f64,
    /// Each robot's newest battery reading (V) and since when it has read low.
    battery: Vec<Option<f64>>,
    battery_low_since: Vec<Option<f64>>,
    battery_low: Vec<bool>,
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
            battery_low_v: lab.battery_low_v,
            battery: vec![None; n],
            battery_low_since: vec![None; n],
            battery_low: vec![false; n],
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

    /// A datagram from the motion capture that did not decode (counted, never acted on).
    pub fn on_bad_mocap(&mut self) {
        self.bad_mocap += 1;
    }

    /// A motion-capture frame at wall time `now`: the newest pose of every body it
    /// tracks. World frames come from [`Bridge::frame`], at the scenario's tick.
    pub fn on_mocap(&mut self, f: &natnet::Frame, now: f64) {
        if !f.time_s.is_finite() {
            self.bad_mocap += 1;
            return;
        }
        self.mocap_frames += 1;
        self.last_mocap_at = Some(now);
        self.last_mocap_number = Some(f.number);
        if self.stream_ids.len() < 1024 {
            self.stream_ids.extend(f.bodies.iter().map(|b| b.id));
        }
        let window = self.tick_s;
        let transform = self.transform;
        let update = |seen: &mut Option<Seen>, body: &natnet::Body| {
            let pose = transform.apply(body.pose);
            match seen {
                Some(s) => s.update(pose, f.time_s, window),
                None => *seen = Some(Seen::new(pose, f.time_s)),
            }
        };
        for b in f.bodies.iter().filter(|b| b.tracked) {
            if let Some(r) = self.robot_body.iter().position(|id| *id == b.id) {
                update(&mut self.robots_seen[r], b);
                self.tracked_at[r] = Some(now);
            } else if let Some(j) = self.object_body.iter().position(|id| *id == b.id) {
                update(&mut self.objects_seen[j], b);
            }
        }
        // A body not tracked in this frame stands still in the world frame.
        let tracked = |id: &i32| f.bodies.iter().any(|b| b.tracked && b.id == *id);
        for (seen, body) in
            self.robots_seen.iter_mut().zip(&self.robot_body).chain(self.objects_seen.iter_mut().zip(&self.object_body))
        {
            if let Some(s) = seen.as_mut().filter(|_| !tracked(body)) {
                s.twist = Twist2::default();
            }
        }
    }

    /// When the next world frame is due (wall time, s): the run's start, then every
    /// `time.tick_s`; `None` before the start.
    pub fn next_frame_at(&self) -> Option<f64> {
        self.started_at.map(|t| t + self.next_slot as f64 * self.tick_s)
    }

    /// The world frame of now from the newest poses, once the run has started and every
    /// robot and object has been seen tracked at least once (a body lost later keeps
    /// its last pose, still, and its robot stops). Call it when [`Bridge::next_frame_at`]
    /// is due; a frame late by more than a tick skips the ticks it missed.
    pub fn frame(&mut self, now: f64) -> Option<WorldFrame> {
        let start = self.started_at?;
        let robots: Option<Vec<RobotState>> = self
            .robots_seen
            .iter()
            .enumerate()
            .map(|(i, s)| {
                s.as_ref().map(|s| RobotState {
                    id: i as u32,
                    pose: s.pose,
                    twist: s.twist,
                    beacon: self.beacons[i],
                    phase: self.phases[i].0,
                    failure: self.phases[i].1.clone(),
                    wheels: None,
                    battery_v: self.battery[i],
                })
            })
            .collect();
        let objects: Option<Vec<ObjectState>> = self
            .objects_seen
            .iter()
            .enumerate()
            .map(|(j, s)| s.as_ref().map(|s| ObjectState { id: j as u32, pose: s.pose, twist: s.twist }))
            .collect();
        let (robots, objects) = (robots?, objects?);
        let frame = WorldFrame {
            contacts: Vec::new(),
            density: None,
            seq: self.seq,
            time_s: now - start,
            task_version: 0,
            robots,
            objects,
        };
        if let Some(n) = self.last_mocap_number {
            if self.mocap_of_seq.len() == self.mocap_of_seq.capacity() {
                self.mocap_of_seq.pop_front();
            }
            self.mocap_of_seq.push_back((self.seq, n));
        }
        // Frames are numbered in order; the next is due a tick after this one's slot, so
        // a late frame does not make the next ones come in a burst.
        self.seq += 1;
        let slot = ((now - start) / self.tick_s).floor().max(self.next_slot as f64) as u64;
        self.next_slot = slot + 1;
        Some(frame)
    }

    /// A battery reading of robot `robot` (V) at `now`; true when it stops the robot
    /// (once). A reading under [`NO_BATTERY_READING_V`] is no reading (a robot cannot
    /// run on it: the firmware sent no measurement) and is ignored.
    pub fn on_battery(&mut self, robot: u32, volts: f64, now: f64) -> bool {
        let r = robot as usize;
        if r >= self.battery.len() || !volts.is_finite() || volts < NO_BATTERY_READING_V {
            return false;
        }
        self.battery[r] = Some(volts);
        if volts < self.battery_low_v {
            let since = *self.battery_low_since[r].get_or_insert(now);
            if now - since >= crate::lab::BATTERY_LOW_FOR_S && !self.battery_low[r] {
                self.battery_low[r] = true;
                return true;
            }
        } else {
            self.battery_low_since[r] = None;
        }
        false
    }

    /// The low-battery threshold, V.
    pub fn battery_low_v(&self) -> f64 {
        self.battery_low_v
    }

    /// The robots stopped for a low battery, with their last reading (V).
    pub fn battery_low(&self) -> Vec<(u32, f64)> {
        (0..self.battery.len())
            .filter(|r| self.battery_low[*r])
            .map(|r| (r as u32, self.battery[r].unwrap_or(0.0)))
            .collect()
    }

    /// Robots or objects not yet seen tracked (what a bridge waits for at start-up).
    pub fn unseen(&self) -> (Vec<u32>, Vec<u32>) {
        let idx =
            |v: &[Option<Seen>]| v.iter().enumerate().filter(|(_, s)| s.is_none()).map(|(i, _)| i as u32).collect();
        (idx(&self.robots_seen), idx(&self.objects_seen))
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

    /// From now on every robot gets zero speeds.
    pub fn shut_down(&mut self) {
        self.shutdown = true;
    }

    /// Every robot's wheels at `now`, the safety rules applied.
    pub fn wheels(&mut self, now: f64) -> Vec<Wheels> {
        let stale: BTreeSet<u32> = self.watchdog.stale(now).collect();
        let silent = self.last_mocap_at.is_none_or(|t| now - t > self.silence_s);
        let mut out = Vec::with_capacity(self.cmds.len());
        for r in 0..self.cmds.len() {
            let body_lost = self.tracked_at[r].is_none_or(|t| now - t > self.lost_body_s);
            let stop = if self.shutdown {
                Some(Stop::Shutdown)
            } else if self.coordinator_lost_at.is_some() && self.summary.is_none() {
                Some(Stop::CoordinatorLost)
            } else if self.battery_low[r] {
                Some(Stop::BatteryLow)
            } else if silent {
                Some(Stop::MocapSilent)
            } else if body_lost {
                Some(Stop::BodyLost)
            } else if stale.contains(&(r as u32)) || self.cmds[r].is_none() {
                Some(Stop::Watchdog)
            } else {
                None
            };
            if let (Some(s), None) = (stop, self.stopped[r]) {
                *self.stops.entry(s.as_str()).or_default() += 1;
            }
            self.stopped[r] = stop;
            let (l, rr, seq) = match (stop, self.cmds[r]) {
                (None, Some(c)) => c,
                (_, c) => (0.0, 0.0, c.map_or(u64::MAX, |c| c.2)),
            };
            let steps = |w: f64| crate::epuck2::steps_per_s(w, self.steps_per_rev, self.limit[r]);
            let mocap_frame = self.mocap_of_seq.iter().find(|(s, _)| *s == seq).map(|(_, n)| *n);
            out.push(Wheels { robot: r as u32, left_steps_s: steps(l), right_steps_s: steps(rr), stop, mocap_frame });
        }
        out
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
                .map(|(robot, battery_v)| protocol::BatteryStop { robot, battery_v, threshold_v: self.battery_low_v })
                .collect(),
        }
    }

    /// Safety stops by reason so far.
    pub fn stops(&self) -> &BTreeMap<&'static str, u64> {
        &self.stops
    }

    pub fn mocap_frames(&self) -> u64 {
        self.mocap_frames
    }
}
