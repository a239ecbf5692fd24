//! The virtual lab's logic (`pushswarm simulator --virtual-lab`), free of any transport:
//! the plant behind the lab's own protocols, so the bridge (and any third-party client)
//! runs against it as against real robots. Each robot answers e-puck2 WiFi command
//! packets (the speeds move the plant's robot; the sensor packet carries its encoder
//! steps and plausible fixed readings), and the scene streams as NatNet 4.1 frames
//! (one rigid body per robot and object, ids from the lab file).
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
use protocol::Scenario;
use std::collections::VecDeque;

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
}

impl VirtualLab {
    /// The lab's robots must all be e-puck2s on WiFi (what the virtual lab serves).
    pub fn new(scenario: &Scenario, lab: &Lab) -> Result<Self, String> {
        lab.check(scenario)?;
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
        Ok(Self {
            plant: Plant::new(scenario),
            mocap: Mocap::new(&scenario.noise, scenario.seed),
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
        })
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
    /// for the rest (level floor: gravity on z; nothing in front of the IR sensors; a
    /// charged battery; selector 15).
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
            battery_raw: 3500,
            sd_ok: 1,
            selector: 15,
            ground_proximity: [800; 3],
            ground_ambient: [900; 3],
            ..Sensors::default()
        }
    }

    /// Advances the plant one tick; the step counters advance by the speeds.
    pub fn step(&mut self) {
        self.plant.step();
        for (e, s) in self.encoders.iter_mut().zip(&self.speeds) {
            e[0] += f64::from(s[0]) * self.tick_s;
            e[1] += f64::from(s[1]) * self.tick_s;
        }
    }

    /// The motion capture's frame of the current tick, as a NatNet datagram sent at
    /// wall time `now`.
    pub fn frame(&mut self, now: f64) -> Result<Vec<u8>, natnet::NatNetError> {
        let f = self.mocap.observe(self.plant.frame());
        let robots = f.robots.iter().zip(&self.robot_body).map(|(r, id)| (*id, r.pose));
        let objects = f.objects.iter().zip(&self.object_body).map(|(o, id)| (*id, o.pose));
        let bodies = robots.chain(objects).map(|(id, pose)| Body { id, pose, z: 0.0, tracked: true }).collect();
        self.frame_number = self.frame_number.wrapping_add(1);
        let d = self.server.frame(&natnet::Frame { number: self.frame_number, time_s: f.time_s, bodies })?;
        if self.sent.len() == SENT_KEPT {
            self.sent.pop_front();
        }
        self.sent.push_back((self.frame_number, now));
        Ok(d)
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
