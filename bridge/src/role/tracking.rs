//! Motion-capture frames in, world frames out at the scenario's tick: each body's newest
//! pose (the lab's transform applied) and its velocity over the last tick.

use super::Bridge;
use crate::natnet;
use protocol::{ObjectState, Pose2, RobotState, Twist2, WorldFrame};
use std::collections::VecDeque;

/// Where a tracked body was last seen, and its velocity.
///
/// The velocity is the pose's difference over the last tick of motion-capture time
/// (`time.tick_s`): from the newest pose back to the newest sample at least a tick
/// older. That is the mean of the frame-to-frame velocities over the tick, so the
/// stream's noise, divided by 1/240 s at 240 Hz, is averaged out; at 20 Hz (one
/// sample a tick) it is the plain difference of the two newest poses.
#[derive(Debug, Clone)]
pub(super) struct Seen {
    pub(super) pose: Pose2,
    mocap_time_s: f64,
    twist: Twist2,
    /// (Motive time, pose) over the last tick, oldest first.
    history: VecDeque<(f64, Pose2)>,
}

/// Samples kept per body for its velocity: a tick at 360 Hz and more.
const HISTORY: usize = 64;

impl Seen {
    pub(super) fn new(pose: Pose2, t: f64) -> Self {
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

impl Bridge {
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
                    battery_v: self.battery.reading[i],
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

    /// Robots or objects not yet seen tracked (what a bridge waits for at start-up).
    pub fn unseen(&self) -> (Vec<u32>, Vec<u32>) {
        let idx =
            |v: &[Option<Seen>]| v.iter().enumerate().filter(|(_, s)| s.is_none()).map(|(i, _)| i as u32).collect();
        (idx(&self.robots_seen), idx(&self.objects_seen))
    }
}
