//! The virtual lab's logic (`pushswarm simulator --virtual-lab`), free of any transport:
//! the plant behind the lab's own protocols, so the bridge (and any third-party client)
//! runs against it as against real robots. Each robot answers e-puck2 WiFi command
//! packets (the speeds move the plant's robot; the sensor packet carries its encoder
//! steps and plausible fixed readings), and the scene streams as NatNet 4.1 frames
//! (one rigid body per robot and object, ids from the lab file).
//!
//! The motion capture streams at its own rate ([`Realism::mocap_hz`], Motive's 120 Hz
//! by default), not the plant's tick: between two plant ticks each body is carried on
//! by its velocity, so every NatNet frame holds a fresh pose, with Motive-like jitter
//! and, if asked, dropped frames; poses are streamed in Motive's floor frame (the lab
//! file's transform undone). The robots' WiFi can be given a latency, a jitter and
//! lost packets ([`Realism`]; the shell delays each command by [`VirtualLab::wifi_delay_s`]).
//!
//! Like a real e-puck2 it keeps its last speeds when commands stop: stopping a robot
//! is the bridge's job. Encoders count the steps commanded (steppers, no slip), wrapped
//! to i16 as the firmware's counters are.
//!
//! Latency stamps: a bridge started with `--stamp-frames` writes the motion-capture
//! frame number its command answers into LED2's colour (r = n mod 100, g = ⌊n/100⌋
//! mod 100, b = 1); the virtual lab then times each robot's first command for a frame
//! from the moment that frame left, which is the end-to-end latency NatNet frame →
//! wheel command on the robot's socket.

use crate::{Mocap, Plant};
use bridge::epuck2::{self, Command, PacketError, Sensors};
use bridge::lab::{Lab, Link};
use bridge::natnet::{self, Body, Server};
use protocol::{Pose2, Scenario, WorldFrame};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// How much the virtual lab is like a real one: the motion capture's rate and flaws and
/// the robots' WiFi. The defaults are a good lab: Motive at its default 120 Hz with a
/// sub-millimetre jitter (0.2 mm, 1 mrad: a guess at a calibrated room, not a
/// measurement), no lost frames, a perfect WiFi; the flaws are for rehearsing a bad day.
#[derive(Debug, Clone, PartialEq)]
pub struct Realism {
    /// NatNet frames per second (Motive: 30–360 and more; 120 by default).
    pub mocap_hz: f64,
    /// Gaussian jitter of every streamed position (m) and heading (rad), per frame.
    pub mocap_noise_m: f64,
    pub mocap_noise_rad: f64,
    /// Probability that a frame is not sent.
    pub mocap_drop: f64,
    /// Each command packet reaches its robot this late (ms), give or take a Gaussian
    /// jitter (ms, standard deviation; never earlier than the one before: TCP keeps order).
    pub wifi_latency_ms: f64,
    pub wifi_jitter_ms: f64,
    /// Probability that a packet is lost on the air: TCP resends it after its
    /// retransmission timeout ([`WIFI_RTO_S`]), and the packets behind it wait.
    pub wifi_loss: f64,
    /// Each robot's battery, V (robots not listed: [`FULL_BATTERY_V`]).
    pub battery_v: Vec<(u32, f64)>,
}

/// Linux's minimum TCP retransmission timeout, s: what a lost packet costs.
pub const WIFI_RTO_S: f64 = 0.2;
/// A charged e-puck2 battery, V.
pub const FULL_BATTERY_V: f64 = 4.1;

impl Default for Realism {
    fn default() -> Self {
        Self {
            mocap_hz: 120.0,
            mocap_noise_m: 0.0002,
            mocap_noise_rad: 0.001,
            mocap_drop: 0.0,
            wifi_latency_ms: 0.0,
            wifi_jitter_ms: 0.0,
            wifi_loss: 0.0,
            battery_v: Vec::new(),
        }
    }
}

impl Realism {
    /// Every figure within bounds, or which is not.
    pub fn check(&self) -> Result<(), String> {
        let within = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(format!("{name} = {v} is outside [{lo}, {hi}]"))
            }
        };
        within("mocap_hz", self.mocap_hz, 1.0, 1000.0)?;
        within("mocap_noise_m", self.mocap_noise_m, 0.0, 0.05)?;
        within("mocap_noise_rad", self.mocap_noise_rad, 0.0, 0.5)?;
        within("mocap_drop", self.mocap_drop, 0.0, 0.9)?;
        within("wifi_latency_ms", self.wifi_latency_ms, 0.0, 1000.0)?;
        within("wifi_jitter_ms", self.wifi_jitter_ms, 0.0, 1000.0)?;
        within("wifi_loss", self.wifi_loss, 0.0, 0.5)?;
        for (r, v) in &self.battery_v {
            within(&format!("battery of robot {r}"), *v, 0.0, 5.0)?;
        }
        Ok(())
    }
}

/// Frames whose send time is kept for latency stamps.
const SENT_KEPT: usize = 512;

pub struct VirtualLab {
    plant: Plant,
    mocap: Mocap,
    server: Server,
    /// Robot index → rigid body id; object index → rigid body id.
    robot_body: Vec<i32>,
    object_body: Vec<i32>,
    speeds: Vec<[i16; 2]>,
    encoders: Vec<[f64; 2]>,
    max_steps: f64,
    steps_per_rev: u32,
    tick_s: f64,
    frame_number: i32,
    sent: VecDeque<(i32, f64)>,
    last_stamp: Vec<Option<i32>>,
    latencies_ms: Vec<f64>,
    pub commands: u64,
    pub bad_packets: u64,
    /// Frames not sent ([`Realism::mocap_drop`]).
    pub dropped_frames: u64,
    realism: Realism,
    rng: ChaCha8Rng,
    /// The motion capture's view of the newest plant tick (the scenario's noise and
    /// latency applied), and when that tick was (wall time, s).
    seen: WorldFrame,
    seen_at: f64,
    transform: bridge::lab::Transform2,
    battery_raw: Vec<u16>,
    /// When each robot's last WiFi packet is delivered (wall time, s): none earlier.
    wifi_last: Vec<f64>,
}

impl VirtualLab {
    /// The lab's robots must all be e-puck2s on WiFi (what the virtual lab serves).
    pub fn new(scenario: &Scenario, lab: &Lab, realism: Realism) -> Result<Self, String> {
        lab.check(scenario)?;
        realism.check()?;
        let mut robot_body = Vec::new();
        for r in &scenario.robots {
            let l = lab.robots.iter().find(|l| l.id == r.id).ok_or(format!("robot {} not in the lab", r.id))?;
            if !matches!(l.link, Link::Wifi(_)) {
                return Err(format!("robot {}: the virtual lab serves e-puck2 robots on WiFi only", r.id));
            }
            robot_body.push(l.body);
        }
        let object_body = (0..scenario.objects.len() as u32)
            .map(|j| lab.objects.iter().find(|o| o.id == j).map(|o| o.body).ok_or(format!("object {j} not in the lab")))
            .collect::<Result<_, _>>()?;
        let multicast = match lab.mocap.multicast {
            Some(std::net::SocketAddr::V4(a)) => Some(a),
            Some(a) => return Err(format!("mocap.multicast {a}: IPv4 groups only")),
            None => None,
        };
        let n = scenario.robots.len();
        let m = &scenario.robot_model;
        let plant = Plant::new(scenario);
        let mut mocap = Mocap::new(&scenario.noise, scenario.seed);
        let seen = mocap.observe(plant.frame());
        let battery_raw = (0..n as u32)
            .map(|r| {
                let v = realism.battery_v.iter().find(|(id, _)| *id == r).map_or(FULL_BATTERY_V, |(_, v)| *v);
                Sensors::battery_raw_of(v)
            })
            .collect();
        Ok(Self {
            plant,
            mocap,
            server: Server::new(lab.mocap.up_axis, multicast),
            robot_body,
            object_body,
            speeds: vec![[0; 2]; n],
            encoders: vec![[0.0; 2]; n],
            max_steps: f64::from(m.max_steps_per_s.min(epuck2::MAX_STEPS_PER_S as u32)),
            steps_per_rev: m.steps_per_rev,
            tick_s: scenario.time.tick_s,
            frame_number: 0,
            sent: VecDeque::with_capacity(SENT_KEPT),
            last_stamp: vec![None; n],
            latencies_ms: Vec::new(),
            commands: 0,
            bad_packets: 0,
            dropped_frames: 0,
            rng: ChaCha8Rng::seed_from_u64(scenario.seed ^ 0x0076_6972_746c_6162),
            realism,
            seen,
            seen_at: 0.0,
            transform: lab.mocap.transform,
            battery_raw,
            wifi_last: vec![0.0; n],
        })
    }

    pub fn realism(&self) -> &Realism {
        &self.realism
    }

    fn gauss(&mut self) -> f64 {
        // Box–Muller on two uniforms in (0, 1].
        let u1: f64 = 1.0 - self.rng.gen::<f64>();
        let u2: f64 = self.rng.gen::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// When a command packet for `robot` that arrived at wall time `now` reaches the
    /// robot: the WiFi's latency and jitter, a retransmission if it was lost, never
    /// before the packet ahead of it.
    pub fn wifi_delay_s(&mut self, robot: usize, now: f64) -> f64 {
        let r = &self.realism;
        let (lat, jit, loss) = (r.wifi_latency_ms, r.wifi_jitter_ms, r.wifi_loss);
        if lat == 0.0 && jit == 0.0 && loss == 0.0 {
            return 0.0;
        }
        let mut d = ((lat + jit * self.gauss()) * 1e-3).max(0.0);
        if loss > 0.0 && self.rng.gen::<f64>() < loss {
            d += WIFI_RTO_S;
        }
        let last = self.wifi_last.get(robot).copied().unwrap_or(0.0);
        let at = (now + d).max(last);
        if let Some(l) = self.wifi_last.get_mut(robot) {
            *l = at;
        }
        at - now
    }

    /// A 21-byte command packet for robot `robot` at wall time `now` (s); returns the
    /// reply bytes the robot sends (by the request byte), or why the packet is not one.
    pub fn on_packet(&mut self, robot: usize, packet: &[u8], now: f64) -> Result<Vec<u8>, PacketError> {
        let c = match Command::decode(packet) {
            Ok(c) => c,
            Err(e) => {
                self.bad_packets += 1;
                return Err(e);
            }
        };
        self.commands += 1;
        if c.settings & 0b100 != 0 {
            // Bit 2: bytes 3..6 set the step counters.
            self.encoders[robot] = [f64::from(c.left_steps_s), f64::from(c.right_steps_s)];
        } else {
            let lim = self.max_steps as i16;
            self.speeds[robot] = [c.left_steps_s.clamp(-lim, lim), c.right_steps_s.clamp(-lim, lim)];
            let rad = |s: i16| epuck2::rad_per_s(s, self.steps_per_rev);
            self.plant.set_command(robot as u32, rad(self.speeds[robot][0]), rad(self.speeds[robot][1]));
        }
        if let Some(s) = epuck2::read_latency_stamp(&c).filter(|s| self.last_stamp[robot] != Some(*s)) {
            self.last_stamp[robot] = Some(s);
            if let Some((_, t)) = self.sent.iter().rev().find(|(n, _)| n.rem_euclid(10_000) == s) {
                self.latencies_ms.push((now - t) * 1e3);
            }
        }
        let mut reply = Vec::with_capacity(1 + epuck2::SENSORS_LEN);
        for id in c.replies() {
            reply.push(*id);
            match *id {
                epuck2::SENSORS_ID => reply.extend_from_slice(&self.sensors(robot).encode()),
                epuck2::IMAGE_ID => reply.resize(reply.len() + epuck2::IMAGE_LEN, 0),
                _ => {}
            }
        }
        Ok(reply)
    }

    /// What robot `robot`'s sensors read: its step counters, and fixed plausible values
    /// for the rest (level floor: gravity on z; nothing in front of the IR sensors; the
    /// battery it was given; selector 15).
    pub fn sensors(&self, robot: usize) -> Sensors {
        let wrap = |s: f64| (s.rem_euclid(65_536.0) as i64 as u16) as i16;
        Sensors {
            acc: [0, 0, 800],
            acc_magnitude: 9.81,
            gyro: [0; 3],
            temperature_c: 25,
            proximity: [12; 8],
            ambient: [3800; 8],
            tof_mm: 2000,
            left_steps: wrap(self.encoders[robot][0]),
            right_steps: wrap(self.encoders[robot][1]),
            battery_raw: self.battery_raw[robot],
            sd_ok: 1,
            selector: 15,
            ground_proximity: [800; 3],
            ground_ambient: [900; 3],
            ..Sensors::default()
        }
    }

    /// Advances the plant one tick at wall time `now`; the step counters advance by the
    /// speeds.
    pub fn step(&mut self, now: f64) {
        self.plant.step();
        self.seen = self.mocap.observe(self.plant.frame());
        self.seen_at = now;
        for (e, s) in self.encoders.iter_mut().zip(&self.speeds) {
            e[0] += f64::from(s[0]) * self.tick_s;
            e[1] += f64::from(s[1]) * self.tick_s;
        }
    }

    /// The motion capture's frame at wall time `now`, as a NatNet datagram, or `None`
    /// when this frame is dropped ([`Realism::mocap_drop`]). Each body is where the
    /// newest plant tick had it, carried on by its velocity for the time since (at most
    /// a tick), jittered, in Motive's floor frame.
    pub fn frame(&mut self, now: f64) -> Result<Option<Vec<u8>>, natnet::NatNetError> {
        self.frame_number = self.frame_number.wrapping_add(1);
        if self.realism.mocap_drop > 0.0 && self.rng.gen::<f64>() < self.realism.mocap_drop {
            self.dropped_frames += 1;
            return Ok(None);
        }
        let since = (now - self.seen_at).clamp(0.0, self.tick_s);
        let ahead = |p: Pose2, t: &protocol::Twist2| {
            Pose2::new(p.x + t.vx * since, p.y + t.vy * since, p.theta + t.omega * since)
        };
        let poses: Vec<(i32, Pose2)> = self
            .seen
            .robots
            .iter()
            .zip(&self.robot_body)
            .map(|(r, id)| (*id, ahead(r.pose, &r.twist)))
            .chain(self.seen.objects.iter().zip(&self.object_body).map(|(o, id)| (*id, ahead(o.pose, &o.twist))))
            .collect();
        let (sm, sr) = (self.realism.mocap_noise_m, self.realism.mocap_noise_rad);
        let mut bodies = Vec::with_capacity(poses.len());
        for (id, p) in poses {
            let p = if sm > 0.0 || sr > 0.0 {
                Pose2::new(p.x + sm * self.gauss(), p.y + sm * self.gauss(), p.theta + sr * self.gauss())
            } else {
                p
            };
            let pose = self.transform.invert(p);
            bodies.push(Body { id, pose, z: 0.0, tracked: true });
        }
        let time_s = self.seen.time_s + since;
        let d = self.server.frame(&natnet::Frame { number: self.frame_number, time_s, bodies })?;
        if self.sent.len() == SENT_KEPT {
            self.sent.pop_front();
        }
        self.sent.push_back((self.frame_number, now));
        Ok(Some(d))
    }

    /// The scenario's tick, s: how often the plant steps.
    pub fn tick_s(&self) -> f64 {
        self.tick_s
    }

    pub fn server(&self) -> &Server {
        &self.server
    }

    /// The rigid bodies' names and ids, as MODELDEF lists them.
    pub fn bodies(&self) -> Vec<(String, i32)> {
        let robots = self.robot_body.iter().enumerate().map(|(i, id)| (format!("epuck_{i}"), *id));
        robots.chain(self.object_body.iter().enumerate().map(|(j, id)| (format!("object_{j}"), *id))).collect()
    }

    /// End-to-end latencies measured so far, ms (frame sent → first command for it).
    pub fn latencies_ms(&self) -> &[f64] {
        &self.latencies_ms
    }

    /// The plant's time, s, and each robot's current wheel speeds, steps/s.
    pub fn time_s(&self) -> f64 {
        self.plant.time_s()
    }

    pub fn speeds(&self) -> &[[i16; 2]] {
        &self.speeds
    }
}
