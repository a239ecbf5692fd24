//! `pushswarm lab check --lab LAB.toml [--jog]`: the lab before every run. It listens to
//! the motion capture for a moment and lists the rigid bodies the stream carries (id,
//! name, pose in the arena, how often tracked) against the lab file (missing,
//! unexpected); connects to each robot over its own link and reads its sensors and
//! battery; with `--jog`, moves each robot a few centimetres forward and back, one at a
//! time, slowly, and checks that the body the lab file maps to it is the one that moved,
//! and that it moved forward (swapped ids, and a rigid body defined backwards, are the
//! classic mistakes). Prints a table; ready only when every robot and object is.
//!
//! Blocking sockets (std), as [`crate::roles::direct`]: nothing here needs a runtime.

use crate::roles::direct::DirectLink;
use bridge::lab::Lab;
use bridge::natnet::{self, Client};
use protocol::Pose2;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How long the stream is listened to before the table, s.
pub const LISTEN: Duration = Duration::from_millis(1500);
/// The jog: wheel speed (steps/s: 2.6 cm/s on an e-puck) and how long each way.
pub const JOG_STEPS_S: i16 = 200;
pub const JOG_FOR: Duration = Duration::from_millis(1000);
/// The least a jogged robot's body must move, m (it should move about 2.5 cm).
pub const JOG_MIN_M: f64 = 0.01;

/// What the stream said of one rigid body.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamBody {
    pub name: Option<String>,
    /// Its newest tracked pose, in the arena (the lab's axes and transform applied).
    pub pose: Option<Pose2>,
    pub frames: u64,
    pub tracked: u64,
}

#[derive(Debug, Default)]
struct Watch {
    frames: u64,
    bad: u64,
    server: Option<String>,
    bodies: BTreeMap<i32, StreamBody>,
    names: BTreeMap<i32, String>,
}

/// The motion capture, listened to on a thread of its own until dropped.
struct MocapWatch {
    shared: Arc<Mutex<Watch>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for MocapWatch {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn lock(w: &Mutex<Watch>) -> std::sync::MutexGuard<'_, Watch> {
    w.lock().unwrap_or_else(|p| p.into_inner())
}

impl MocapWatch {
    fn start(lab: &Lab) -> Result<Self, String> {
        let m = lab.mocap.clone();
        let cmd = std::net::UdpSocket::bind((m.local, 0)).map_err(|e| format!("NatNet socket on {}: {e}", m.local))?;
        cmd.set_read_timeout(Some(Duration::from_millis(20))).map_err(|e| e.to_string())?;
        let data = crate::roles::natnet_group_socket(&m)?;
        if let Some(d) = &data {
            d.set_read_timeout(Some(Duration::from_millis(20))).map_err(|e| e.to_string())?;
        }
        let shared: Arc<Mutex<Watch>> = Default::default();
        let stop = Arc::new(AtomicBool::new(false));
        let (w, st) = (shared.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let client = Client::new(m.up_axis);
            let mut buf = vec![0u8; 65_536];
            let mut last_sent = Instant::now() - Duration::from_secs(10);
            while !st.load(Ordering::SeqCst) {
                let connected = lock(&w).server.is_some();
                if last_sent.elapsed() >= Duration::from_millis(500) {
                    let msg = if connected { natnet::keepalive_request().to_vec() } else { natnet::connect_request() };
                    let _ = cmd.send_to(&msg, m.server);
                    if connected && lock(&w).names.is_empty() {
                        let _ = cmd.send_to(&natnet::model_def_request(), m.server);
                    }
                    last_sent = Instant::now();
                }
                for sock in std::iter::once(&cmd).chain(data.as_ref()) {
                    let Ok((n, _)) = sock.recv_from(&mut buf) else { continue };
                    let d = &buf[..n];
                    let mut g = lock(&w);
                    match Client::message_id(d) {
                        Some(natnet::NAT_SERVERINFO) => {
                            if let Some(i) = client.server_info(d) {
                                let v = i.server_version;
                                g.server = Some(format!(
                                    "{} {}.{}.{}.{}, NatNet {}.{}{}",
                                    i.application_name,
                                    v.major,
                                    v.minor,
                                    v.build,
                                    v.revision,
                                    i.protocol_version.major,
                                    i.protocol_version.minor,
                                    if i.connection.multicast { ", multicast" } else { ", unicast" }
                                ));
                            }
                        }
                        Some(natnet::NAT_MODELDEF) => {
                            if let Some(bodies) = client.model_def(d) {
                                g.names = bodies.into_iter().map(|(n, id)| (id, n)).collect();
                            }
                        }
                        Some(natnet::NAT_FRAMEOFDATA) => match client.frame(d) {
                            Ok(f) => {
                                g.frames += 1;
                                for b in &f.bodies {
                                    let e = g.bodies.entry(b.id).or_insert(StreamBody {
                                        name: None,
                                        pose: None,
                                        frames: 0,
                                        tracked: 0,
                                    });
                                    e.frames += 1;
                                    if b.tracked {
                                        e.tracked += 1;
                                        e.pose = Some(m.transform.apply(b.pose));
                                    }
                                }
                            }
                            Err(_) => g.bad += 1,
                        },
                        _ => {}
                    }
                }
            }
            let _ = cmd.send_to(&natnet::disconnect_request(), m.server);
        });
        Ok(Self { shared, stop, thread: Some(thread) })
    }

    fn bodies(&self) -> BTreeMap<i32, StreamBody> {
        let g = lock(&self.shared);
        let mut b = g.bodies.clone();
        for (id, s) in &mut b {
            s.name = g.names.get(id).cloned();
        }
        b
    }
}

/// How a jog went for one robot.
#[derive(Debug, Clone, PartialEq)]
pub enum Jog {
    /// Its own body moved this far (m), forward.
    Moved(f64),
    /// Its body moved backwards (m): the rigid body's forward axis is not the robot's.
    Backwards(f64),
    /// Another body moved (id, m) and its own did not: ids swapped in the lab file.
    OtherMoved(i32, f64),
    /// Nothing moved as much as [`JOG_MIN_M`].
    NothingMoved,
    /// The robot could not be driven.
    NoLink(String),
}

/// One robot's line of the check.
#[derive(Debug, Clone)]
pub struct RobotCheck {
    pub robot: u32,
    pub body: i32,
    pub link: String,
    pub answer: crate::roles::direct::Answer,
    pub jog: Option<Jog>,
}

/// The whole check, and its verdict.
#[derive(Debug, Clone)]
pub struct Check {
    pub server: Option<String>,
    pub frames: u64,
    pub listened_s: f64,
    pub stream: BTreeMap<i32, StreamBody>,
    pub robots: Vec<RobotCheck>,
    /// Objects: (id, body).
    pub objects: Vec<(u32, i32)>,
    pub battery_low_v: f64,
}

impl Check {
    fn seen(&self, body: i32) -> Option<&StreamBody> {
        self.stream.get(&body).filter(|b| b.tracked > 0)
    }

    /// What keeps each robot and object from being ready; empty when the lab is ready.
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.frames == 0 {
            out.push("no motion-capture frame".into());
        }
        for r in &self.robots {
            let who = format!("robot {}", r.robot);
            match self.stream.get(&r.body) {
                None => out.push(format!("{who}: rigid body {} is not in the stream", r.body)),
                Some(b) if b.tracked == 0 => out.push(format!("{who}: rigid body {} is not tracked", r.body)),
                _ => {}
            }
            match &r.answer {
                Err(e) => out.push(format!("{who}: {e}")),
                Ok((reading, _)) => {
                    if let Some(v) = reading.battery_v.filter(|v| *v < self.battery_low_v) {
                        out.push(format!("{who}: battery {v:.2} V, below {:.2} V", self.battery_low_v));
                    }
                }
            }
            match &r.jog {
                None | Some(Jog::Moved(_)) => {}
                Some(Jog::Backwards(d)) => out.push(format!(
                    "{who}: its body {} moved {:.1} cm backwards: define the rigid body with its x axis forward",
                    r.body,
                    d * 100.0
                )),
                Some(Jog::OtherMoved(id, d)) => out.push(format!(
                    "{who}: body {id} moved ({:.1} cm), not body {}: ids swapped in the lab file?",
                    d * 100.0,
                    r.body
                )),
                Some(Jog::NothingMoved) => {
                    out.push(format!("{who}: nothing moved when it was driven (is it switched on, its body tracked?)"))
                }
                Some(Jog::NoLink(e)) => out.push(format!("{who}: not jogged: {e}")),
            }
        }
        for (o, body) in &self.objects {
            if self.seen(*body).is_none() {
                out.push(format!("object {o}: rigid body {body} is not in the stream or not tracked"));
            }
        }
        out
    }

    /// The table.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let rate = self.frames as f64 / self.listened_s.max(1e-9);
        s += &format!(
            "motion capture: {}; {} frames in {:.1} s ({rate:.0} Hz)\n",
            self.server.as_deref().unwrap_or("no SERVERINFO"),
            self.frames,
            self.listened_s
        );
        s += "\nrigid bodies in the stream\n  id    name            x (m)    y (m)   θ (rad)  tracked  lab file\n";
        let mapped = |id: i32| {
            self.robots
                .iter()
                .find(|r| r.body == id)
                .map(|r| format!("robot {}", r.robot))
                .or_else(|| self.objects.iter().find(|o| o.1 == id).map(|o| format!("object {}", o.0)))
        };
        for (id, b) in &self.stream {
            let (x, y, t) = b.pose.map_or(("-".into(), "-".into(), "-".into()), |p| {
                (format!("{:.3}", p.x), format!("{:.3}", p.y), format!("{:.3}", p.theta))
            });
            s += &format!(
                "  {id:<5} {:<14} {x:>7} {y:>8} {t:>8}  {:>6.0} %  {}\n",
                b.name.as_deref().unwrap_or("?"),
                100.0 * b.tracked as f64 / b.frames.max(1) as f64,
                mapped(*id).unwrap_or_else(|| "UNEXPECTED (not in the lab file)".into())
            );
        }
        for r in &self.robots {
            if !self.stream.contains_key(&r.body) {
                s += &format!("  {:<5} {:<14} {:>35}  robot {} MISSING\n", r.body, "-", "-", r.robot);
            }
        }
        for (o, body) in &self.objects {
            if !self.stream.contains_key(body) {
                s += &format!("  {body:<5} {:<14} {:>35}  object {o} MISSING\n", "-", "-");
            }
        }
        s += "\nrobots\n  robot body  link                          answer          battery   jog\n";
        for r in &self.robots {
            let (answer, battery) = match &r.answer {
                Ok((reading, t)) => (
                    format!("ok, {:.0} ms", t.as_secs_f64() * 1e3),
                    reading.battery_v.map_or("-".into(), |v| format!("{v:.2} V")),
                ),
                Err(_) => ("NO ANSWER".into(), "-".into()),
            };
            let jog = match &r.jog {
                None => "-".to_string(),
                Some(Jog::Moved(d)) => format!("moved {:.1} cm", d * 100.0),
                Some(Jog::Backwards(d)) => format!("BACKWARDS {:.1} cm", d * 100.0),
                Some(Jog::OtherMoved(id, _)) => format!("BODY {id} MOVED"),
                Some(Jog::NothingMoved) => "NOTHING MOVED".into(),
                Some(Jog::NoLink(_)) => "NOT JOGGED".into(),
            };
            s += &format!("  {:<5} {:<5} {:<29} {answer:<15} {battery:<9} {jog}\n", r.robot, r.body, r.link);
        }
        if !self.objects.is_empty() {
            s += "\nobjects\n  object body  seen\n";
            for (o, body) in &self.objects {
                s += &format!(
                    "  {o:<6} {body:<5} {}\n",
                    if self.seen(*body).is_some() { "tracked" } else { "NOT SEEN" }
                );
            }
        }
        let p = self.problems();
        if p.is_empty() {
            s += &format!("\nREADY: {} robots and {} objects\n", self.robots.len(), self.objects.len());
        } else {
            s += "\nNOT READY:\n";
            for line in p {
                s += &format!("  - {line}\n");
            }
        }
        s
    }
}

/// Runs the check.
pub fn run(lab: &Lab, jog: bool) -> Result<Check, String> {
    let watch = MocapWatch::start(lab)?;
    let t0 = Instant::now();
    // Each robot's link, all at once while the stream is listened to.
    let answers: Vec<_> =
        crate::roles::direct::stop_all(lab, Duration::from_secs(2)).into_iter().map(|(_, a)| a).collect();
    std::thread::sleep(LISTEN.saturating_sub(t0.elapsed()));
    let mut robots: Vec<RobotCheck> = lab
        .robots
        .iter()
        .zip(answers)
        .map(|(r, answer)| RobotCheck {
            robot: r.id,
            body: r.body,
            link: match &r.link {
                bridge::lab::Link::Wifi(a) => format!("wifi {a}"),
                bridge::lab::Link::Serial { device, .. } => format!("serial {device}"),
            },
            answer,
            jog: None,
        })
        .collect();
    let (frames, listened_s) = (lock(&watch.shared).frames, t0.elapsed().as_secs_f64());
    if jog {
        for (i, r) in lab.robots.iter().enumerate() {
            if robots[i].answer.is_err() {
                robots[i].jog = Some(Jog::NoLink("it did not answer".into()));
                continue;
            }
            robots[i].jog = Some(jog_one(&watch, r));
        }
    }
    let server = lock(&watch.shared).server.clone();
    Ok(Check {
        server,
        frames,
        listened_s,
        stream: watch.bodies(),
        robots,
        objects: lab.objects.iter().map(|o| (o.id, o.body)).collect(),
        battery_low_v: lab.battery_low_v,
    })
}

/// Drives one robot forward for [`JOG_FOR`] and back, and sees which body moved.
fn jog_one(watch: &MocapWatch, r: &bridge::lab::RobotLink) -> Jog {
    let mut link = match DirectLink::open(r, Duration::from_secs(2)) {
        Ok(l) => l,
        Err(e) => return Jog::NoLink(e),
    };
    let poses = || -> BTreeMap<i32, Pose2> {
        watch.bodies().into_iter().filter_map(|(id, b)| b.pose.map(|p| (id, p))).collect()
    };
    let drive = |link: &mut DirectLink, speed: i16| -> Result<(), String> {
        let t0 = Instant::now();
        while t0.elapsed() < JOG_FOR {
            link.exchange(speed, speed, Duration::from_millis(500))?;
            std::thread::sleep(Duration::from_millis(100));
        }
        link.stop(Duration::from_millis(500))?;
        // Let the motion capture see it come to rest.
        std::thread::sleep(Duration::from_millis(200));
        Ok(())
    };
    let before = poses();
    if let Err(e) = drive(&mut link, JOG_STEPS_S) {
        let _ = link.stop(Duration::from_millis(500));
        return Jog::NoLink(e);
    }
    let after = poses();
    let _ = drive(&mut link, -JOG_STEPS_S);
    let _ = link.stop(Duration::from_millis(500));
    let moved: Vec<(i32, f64, f64)> = before
        .iter()
        .filter_map(|(id, p0)| {
            after.get(id).map(|p1| {
                let (dx, dy) = (p1.x - p0.x, p1.y - p0.y);
                (*id, dx.hypot(dy), dx * p0.theta.cos() + dy * p0.theta.sin())
            })
        })
        .collect();
    let most = moved.iter().cloned().max_by(|a, b| a.1.total_cmp(&b.1));
    match (moved.iter().find(|m| m.0 == r.body), most) {
        (Some(&(_, d, along)), _) if d >= JOG_MIN_M => {
            if along > 0.0 {
                Jog::Moved(d)
            } else {
                Jog::Backwards(d)
            }
        }
        (_, Some((id, d, _))) if d >= JOG_MIN_M => Jog::OtherMoved(id, d),
        _ => Jog::NothingMoved,
    }
}
