//! The bridge role's logic (DESIGN.md §1, §5, §6), free of any transport and clock: in a
//! real lab it stands where the simulator stands. Motion-capture frames in, world frames
//! out (robots and objects mapped from rigid-body ids by the lab file, velocities by
//! differences, each robot's beacon and phase relayed as the simulator relays them);
//! agents' wheel commands in, wheel speeds for the robots out, in steps/s clamped to
//! each model's limit.
//!
//! Real time only. Safety: a robot gets zero wheel speeds ([`Stop`]) when it has had
//! no command yet, when its commands stop for `time.watchdog_s` (the shared
//! [`protocol::Watchdog`]), when its rigid body is untracked or absent for
//! `mocap.lost_body_s`, when the whole motion capture is silent for `mocap.silence_s`,
//! and once the bridge is shutting down (Ctrl-C, exit, the run's end, the coordinator
//! lost). Commands and the coordinator's messages are decoded and checked as the
//! simulator checks them; what does not fit is rejected and counted.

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
    /// The bridge is shutting down.
    Shutdown,
}

impl Stop {
    pub fn as_str(self) -> &'static str {
        match self {
            Stop::Watchdog => "watchdog",
            Stop::BodyLost => "body_lost",
            Stop::MocapSilent => "mocap_silent",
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

/// Where a tracked body was last seen.
#[derive(Debug, Clone, Copy)]
struct Seen {
    pose: Pose2,
    mocap_time_s: f64,
    twist: Twist2,
}

pub struct Bridge {
    keys: Keys,
    /// Scenario robot i: its rigid body, its speed limit (steps/s), steps per turn.
    robot_body: Vec<i32>,
    limit: Vec<i16>,
    steps_per_rev: u32,
    object_body: Vec<i32>,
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

    /// A motion-capture frame at wall time `now`. Returns the world frame to publish:
    /// once the run has started and every robot and object has been seen tracked at
    /// least once (a body lost later keeps its last pose, still, and its robot stops).
    pub fn on_mocap(&mut self, f: &natnet::Frame, now: f64) -> Option<WorldFrame> {
        if !f.time_s.is_finite() {
            self.bad_mocap += 1;
            return None;
        }
        self.mocap_frames += 1;
        self.last_mocap_at = Some(now);
        let update = |seen: &mut Option<Seen>, body: &natnet::Body| {
            let twist = match *seen {
                Some(s) if f.time_s > s.mocap_time_s => {
                    let dt = f.time_s - s.mocap_time_s;
                    let dth = (body.pose.theta - s.pose.theta + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI;
                    Twist2 { vx: (body.pose.x - s.pose.x) / dt, vy: (body.pose.y - s.pose.y) / dt, omega: dth / dt }
                }
                Some(s) => s.twist,
                None => Twist2::default(),
            };
            *seen = Some(Seen { pose: body.pose, mocap_time_s: f.time_s, twist });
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
        let tracked: BTreeSet<i32> = f.bodies.iter().filter(|b| b.tracked).map(|b| b.id).collect();
        for (seen, body) in
            self.robots_seen.iter_mut().zip(&self.robot_body).chain(self.objects_seen.iter_mut().zip(&self.object_body))
        {
            if let Some(s) = seen.as_mut().filter(|_| !tracked.contains(body)) {
                s.twist = Twist2::default();
            }
        }
        let start = self.started_at?;
        let robots: Option<Vec<RobotState>> = self
            .robots_seen
            .iter()
            .enumerate()
            .map(|(i, s)| {
                s.map(|s| RobotState {
                    id: i as u32,
                    pose: s.pose,
                    twist: s.twist,
                    beacon: self.beacons[i],
                    phase: self.phases[i].0,
                    failure: self.phases[i].1.clone(),
                    wheels: None,
                })
            })
            .collect();
        let objects: Option<Vec<ObjectState>> = self
            .objects_seen
            .iter()
            .enumerate()
            .map(|(j, s)| s.map(|s| ObjectState { id: j as u32, pose: s.pose, twist: s.twist }))
            .collect();
        let frame = WorldFrame {
            contacts: Vec::new(),
            density: None,
            seq: self.seq,
            time_s: now - start,
            task_version: 0,
            robots: robots?,
            objects: objects?,
        };
        if self.mocap_of_seq.len() == self.mocap_of_seq.capacity() {
            self.mocap_of_seq.pop_front();
        }
        self.mocap_of_seq.push_back((self.seq, f.number));
        self.seq += 1;
        Some(frame)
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
                    self.coordinator_lost_at.get_or_insert(now - self.started_at.unwrap_or(now));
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
        Err(format!(
            "agents {missing:?} not live, coordinator up {}, tick 0 acknowledged {}, robots {robots:?} and objects {objects:?} not yet seen by the motion capture",
            self.coordinator_up, self.acked
        ))
    }

    /// Starts the run at `now`: the next motion-capture frame is world frame 0.
    pub fn start(&mut self, now: f64) {
        self.started_at.get_or_insert(now);
    }

    pub fn started(&self) -> bool {
        self.started_at.is_some()
    }

    /// Why the run cannot go on: the coordinator went before its summary.
    pub fn lost(&self) -> Option<String> {
        match self.summary {
            Some(_) => None,
            None => self.coordinator_lost_at.map(|t| format!("coordinator lost at t = {t:.2} s")),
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
            final_objects: self.objects_seen.iter().map(|s| s.map(|s| s.pose).unwrap_or_default()).collect(),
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
