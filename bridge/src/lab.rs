//! The lab file: which motion-capture server to read, how the lab streams (unicast or
//! multicast, up axis), and for each robot of the scenario its rigid-body id and its
//! link; for each object its rigid-body id. The bridge reads it to drive real robots,
//! the simulator's virtual lab (`--virtual-lab`) to serve the same addresses, so a lab
//! rehearses with exactly the file it will use.
//!
//! ```toml
//! [mocap]
//! server = "192.168.1.2:1510"   # Motive's command port
//! local = "192.168.1.10"        # this host's address toward Motive
//! up_axis = "y"                 # Motive's streaming up axis: "y" (its default) or "z"
//!
//! [[robots]]
//! id = 0                        # the scenario's robot id
//! body = 1                      # its rigid body's id in Motive
//! model = "e-puck2"
//! link = "wifi"
//! address = "192.168.1.20:1000"
//!
//! [[robots]]
//! id = 1
//! body = 2
//! model = "e-puck"
//! link = "serial"
//! device = "/dev/rfcomm1"
//!
//! [[objects]]
//! id = 0
//! body = 10
//! ```
//!
//! Optional: `battery_low_v = 3.5` (top level: a robot whose battery reads below it for
//! a second is stopped for the rest of the run) and, under `[mocap]`,
//! `transform = { offset_m = [x, y], rotation_rad = a }`: Motive's floor frame to the
//! arena's, arena = R(a) · motive + offset (after the up-axis mapping), headings + a.

use serde::Deserialize;
use std::net::{IpAddr, SocketAddr};
use std::path::Path;

/// Largest time bound in a lab file, s.
pub const MAX_WAIT_S: f64 = 60.0;

/// Motive's streaming up axis. Positions in our frame: Y-up (x, −z, y), Z-up (x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    #[default]
    Y,
    Z,
}

/// The robot's make: its wire protocol and its firmware's speed limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum Model {
    #[serde(rename = "e-puck")]
    Epuck,
    #[serde(rename = "e-puck2")]
    Epuck2,
}

impl Model {
    /// The firmware's wheel speed limit, steps/s: e-puck `e_motors.c` clamps at 1000,
    /// the e-puck2's `motors.h` at 1100 (`MOTOR_SPEED_LIMIT`).
    pub fn max_steps_per_s(self) -> i16 {
        match self {
            Model::Epuck => 1000,
            Model::Epuck2 => crate::epuck2::MAX_STEPS_PER_S,
        }
    }
}

/// How the bridge reaches a robot.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Link {
    /// e-puck2 over WiFi: its TCP server (port 1000 on a real robot).
    Wifi(SocketAddr),
    /// e-puck or e-puck2 over Bluetooth (a bound rfcomm tty) or USB serial: advanced sercom.
    Serial { device: String, baud: u32 },
}

/// Motive's floor frame to the arena's: a point p of Motive's floor (after the up-axis
/// mapping) is R(rotation_rad) · p + offset_m in the arena, a heading θ is θ + rotation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Transform2 {
    pub offset_m: [f64; 2],
    pub rotation_rad: f64,
}

impl Transform2 {
    pub fn is_identity(&self) -> bool {
        self.offset_m == [0.0, 0.0] && self.rotation_rad == 0.0
    }
    /// Motive's floor → the arena.
    pub fn apply(&self, p: protocol::Pose2) -> protocol::Pose2 {
        let (s, c) = self.rotation_rad.sin_cos();
        protocol::Pose2::new(
            c * p.x - s * p.y + self.offset_m[0],
            s * p.x + c * p.y + self.offset_m[1],
            wrap(p.theta + self.rotation_rad),
        )
    }
    /// The arena → Motive's floor (what a virtual lab streams).
    pub fn invert(&self, p: protocol::Pose2) -> protocol::Pose2 {
        let (s, c) = self.rotation_rad.sin_cos();
        let (x, y) = (p.x - self.offset_m[0], p.y - self.offset_m[1]);
        protocol::Pose2::new(c * x + s * y, -s * x + c * y, wrap(p.theta - self.rotation_rad))
    }
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

#[derive(Debug, Clone, PartialEq)]
pub struct MocapSpec {
    /// Motive's command socket (NatNet CONNECT, keep-alives, model requests).
    pub server: SocketAddr,
    /// The bridge's address toward the server.
    pub local: IpAddr,
    /// Frames on this multicast group (e.g. 239.255.42.99:1511) instead of unicast.
    pub multicast: Option<SocketAddr>,
    pub up_axis: UpAxis,
    /// Every robot stops when no frame has come for this long, s.
    pub silence_s: f64,
    /// A robot stops when its rigid body has been untracked (or absent) this long, s.
    pub lost_body_s: f64,
    /// Motive's floor frame to the arena's.
    pub transform: Transform2,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RobotLink {
    pub id: u32,
    pub body: i32,
    pub model: Model,
    pub link: Link,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ObjectBody {
    pub id: u32,
    pub body: i32,
}

/// A resolved lab file.
#[derive(Debug, Clone, PartialEq)]
pub struct Lab {
    pub mocap: MocapSpec,
    pub robots: Vec<RobotLink>,
    pub objects: Vec<ObjectBody>,
    /// A robot whose battery reads below this for [`BATTERY_LOW_FOR_S`] stops, V.
    pub battery_low_v: f64,
}

/// Default low-battery threshold, V: the e-puck2's LiPo cell is near empty at 3.5 V
/// (4.2 V full); the firmware cuts out lower down.
pub const BATTERY_LOW_V: f64 = 3.5;
/// How long a battery must read low before its robot stops, s (the voltage sags
/// while the motors draw current).
pub const BATTERY_LOW_FOR_S: f64 = 1.0;

/// A lab file that cannot be used: the file, the line when known, the field and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}{}: {field}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct LabError {
    pub file: String,
    pub line: Option<usize>,
    pub field: String,
    pub message: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLab {
    battery_low_v: Option<toml::Spanned<f64>>,
    mocap: RawMocap,
    #[serde(default)]
    robots: Vec<toml::Spanned<RawRobot>>,
    #[serde(default)]
    objects: Vec<toml::Spanned<RawObject>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMocap {
    server: toml::Spanned<String>,
    local: Option<toml::Spanned<String>>,
    multicast: Option<toml::Spanned<String>>,
    #[serde(default)]
    up_axis: UpAxis,
    silence_s: Option<toml::Spanned<f64>>,
    lost_body_s: Option<toml::Spanned<f64>>,
    transform: Option<toml::Spanned<RawTransform>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTransform {
    #[serde(default)]
    offset_m: [f64; 2],
    #[serde(default)]
    rotation_rad: f64,
}

#[derive(Deserialize)]
#[serde(rename_all = "lowercase")]
enum RawLinkKind {
    Wifi,
    Serial,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    id: u32,
    body: i32,
    model: Model,
    link: RawLinkKind,
    address: Option<String>,
    device: Option<String>,
    baud: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObject {
    id: u32,
    body: i32,
}

impl Lab {
    pub fn load(path: &Path) -> Result<Lab, LabError> {
        let file = path.display().to_string();
        let src = std::fs::read_to_string(path).map_err(|e| LabError {
            file: file.clone(),
            line: None,
            field: "(file)".into(),
            message: e.to_string(),
        })?;
        Self::parse(&file, &src)
    }

    pub fn parse(file: &str, src: &str) -> Result<Lab, LabError> {
        let line = |offset: usize| src[..offset.min(src.len())].bytes().filter(|&b| b == b'\n').count() + 1;
        let err = |at: Option<usize>, field: &str, message: String| LabError {
            file: file.into(),
            line: at.map(line),
            field: field.into(),
            message,
        };
        let raw: RawLab = toml::from_str(src).map_err(|e| {
            let (field, message) = (e.message().to_string(), e.to_string());
            err(e.span().map(|s| s.start), "(syntax)", if field.is_empty() { message } else { field })
        })?;
        let addr = |s: &toml::Spanned<String>, field: &str| {
            s.get_ref().parse::<SocketAddr>().map_err(|e| {
                err(Some(s.span().start), field, format!("{:?} is not an address ip:port ({e})", s.get_ref()))
            })
        };
        let bounded = |v: &Option<toml::Spanned<f64>>, field: &str, default: f64, lo: f64, hi: f64| match v {
            None => Ok(default),
            Some(s) if (lo..=hi).contains(s.get_ref()) => Ok(*s.get_ref()),
            Some(s) => Err(err(Some(s.span().start), field, format!("{} is outside [{lo}, {hi}]", s.get_ref()))),
        };
        let m = &raw.mocap;
        let server = addr(&m.server, "mocap.server")?;
        let local = match &m.local {
            None => match server.ip() {
                IpAddr::V4(ip) if ip.is_loopback() => server.ip(),
                _ => IpAddr::from([0, 0, 0, 0]),
            },
            Some(s) => s.get_ref().parse::<IpAddr>().map_err(|e| {
                err(Some(s.span().start), "mocap.local", format!("{:?} is not an IP address ({e})", s.get_ref()))
            })?,
        };
        let multicast = match &m.multicast {
            None => None,
            Some(s) => {
                let a = addr(s, "mocap.multicast")?;
                if !a.ip().is_multicast() {
                    return Err(err(Some(s.span().start), "mocap.multicast", format!("{a} is not a multicast group")));
                }
                Some(a)
            }
        };
        let mocap = MocapSpec {
            server,
            local,
            multicast,
            up_axis: m.up_axis,
            silence_s: bounded(&m.silence_s, "mocap.silence_s", 0.25, 0.01, MAX_WAIT_S)?,
            lost_body_s: bounded(&m.lost_body_s, "mocap.lost_body_s", 0.25, 0.0, MAX_WAIT_S)?,
            transform: match &m.transform {
                None => Transform2::default(),
                Some(t) => {
                    let r = t.get_ref();
                    if !r.offset_m.iter().all(|v| v.is_finite() && v.abs() <= 100.0) {
                        return Err(err(Some(t.span().start), "mocap.transform.offset_m", "each within ±100 m".into()));
                    }
                    if !(r.rotation_rad.is_finite() && r.rotation_rad.abs() <= std::f64::consts::TAU) {
                        return Err(err(
                            Some(t.span().start),
                            "mocap.transform.rotation_rad",
                            format!("{} is outside [-2π, 2π]", r.rotation_rad),
                        ));
                    }
                    Transform2 { offset_m: r.offset_m, rotation_rad: r.rotation_rad }
                }
            },
        };
        let battery_low_v = bounded(&raw.battery_low_v, "battery_low_v", BATTERY_LOW_V, 0.0, 4.2)?;
        let mut robots = Vec::new();
        for (i, r) in raw.robots.iter().enumerate() {
            let at = Some(r.span().start);
            let r = r.get_ref();
            let f = |name: &str| format!("robots[{i}].{name}");
            let link = match r.link {
                RawLinkKind::Wifi => {
                    let a = r
                        .address
                        .as_ref()
                        .ok_or_else(|| err(at, &f("address"), "a wifi link needs an address".into()))?;
                    Link::Wifi(a.parse().map_err(|e| err(at, &f("address"), format!("{a:?} is not ip:port ({e})")))?)
                }
                RawLinkKind::Serial => Link::Serial {
                    device: r
                        .device
                        .clone()
                        .ok_or_else(|| err(at, &f("device"), "a serial link needs a device".into()))?,
                    baud: match r.baud {
                        None => 115_200,
                        Some(b) if (1200..=4_000_000).contains(&b) => b,
                        Some(b) => return Err(err(at, &f("baud"), format!("{b} is outside [1200, 4000000]"))),
                    },
                },
            };
            if matches!(link, Link::Wifi(_)) && r.model == Model::Epuck {
                return Err(err(at, &f("link"), "an e-puck (1) has no WiFi; use link = \"serial\"".into()));
            }
            if robots.iter().any(|o: &RobotLink| o.id == r.id) {
                return Err(err(at, &f("id"), format!("robot {} is listed twice", r.id)));
            }
            robots.push(RobotLink { id: r.id, body: r.body, model: r.model, link });
        }
        let objects: Vec<ObjectBody> =
            raw.objects.iter().map(|o| ObjectBody { id: o.get_ref().id, body: o.get_ref().body }).collect();
        let mut bodies: Vec<(i32, usize)> = raw
            .robots
            .iter()
            .map(|r| (r.get_ref().body, r.span().start))
            .chain(raw.objects.iter().map(|o| (o.get_ref().body, o.span().start)))
            .collect();
        bodies.sort();
        if let Some(w) = bodies.windows(2).find(|w| w[0].0 == w[1].0) {
            return Err(err(Some(w[1].1), "body", format!("rigid body {} is mapped twice", w[1].0)));
        }
        Ok(Lab { mocap, robots, objects, battery_low_v })
    }

    /// Checks the lab against the scenario it runs: every robot and object mapped, once.
    pub fn check(&self, scenario: &protocol::Scenario) -> Result<(), String> {
        for r in &scenario.robots {
            if !self.robots.iter().any(|l| l.id == r.id) {
                return Err(format!("robot {} of the scenario has no entry in the lab file", r.id));
            }
        }
        if let Some(l) = self.robots.iter().find(|l| !scenario.robots.iter().any(|r| r.id == l.id)) {
            return Err(format!("the lab file lists robot {}, which the scenario does not have", l.id));
        }
        for i in 0..scenario.objects.len() as u32 {
            if !self.objects.iter().any(|o| o.id == i) {
                return Err(format!("object {i} of the scenario has no entry in the lab file"));
            }
        }
        if let Some(o) = self.objects.iter().find(|o| o.id as usize >= scenario.objects.len()) {
            return Err(format!("the lab file lists object {}, which the scenario does not have", o.id));
        }
        Ok(())
    }

    /// A lab on loopback for a scenario: NatNet on `base_port`, robot i's e-puck2 on
    /// 127.0.0.1:`base_port` + 1 + i, robot i on rigid body i + 1, object j on body
    /// 101 + j. What `pushswarm run --virtual-lab` writes into the run's folder.
    pub fn loopback(scenario: &protocol::Scenario, base_port: u16) -> Lab {
        let lo = IpAddr::from([127, 0, 0, 1]);
        Lab {
            mocap: MocapSpec {
                server: SocketAddr::new(lo, base_port),
                local: lo,
                multicast: None,
                up_axis: UpAxis::Y,
                silence_s: 0.25,
                lost_body_s: 0.25,
                transform: Transform2::default(),
            },
            robots: scenario
                .robots
                .iter()
                .map(|r| RobotLink {
                    id: r.id,
                    body: r.id as i32 + 1,
                    model: Model::Epuck2,
                    link: Link::Wifi(SocketAddr::new(lo, base_port + 1 + r.id as u16)),
                })
                .collect(),
            objects: (0..scenario.objects.len() as u32).map(|j| ObjectBody { id: j, body: 101 + j as i32 }).collect(),
            battery_low_v: BATTERY_LOW_V,
        }
    }

    /// The lab as a file [`Lab::parse`] reads back.
    pub fn to_toml(&self) -> String {
        let m = &self.mocap;
        let mut s = format!("battery_low_v = {:?}\n\n", self.battery_low_v);
        s += &format!(
            "[mocap]\nserver = \"{}\"\nlocal = \"{}\"\nup_axis = \"{}\"\nsilence_s = {:?}\nlost_body_s = {:?}\n",
            m.server,
            m.local,
            match m.up_axis {
                UpAxis::Y => "y",
                UpAxis::Z => "z",
            },
            m.silence_s,
            m.lost_body_s
        );
        if let Some(g) = m.multicast {
            s += &format!("multicast = \"{g}\"\n");
        }
        if !m.transform.is_identity() {
            let t = m.transform;
            s += &format!(
                "transform = {{ offset_m = [{:?}, {:?}], rotation_rad = {:?} }}\n",
                t.offset_m[0], t.offset_m[1], t.rotation_rad
            );
        }
        for r in &self.robots {
            let model = match r.model {
                Model::Epuck => "e-puck",
                Model::Epuck2 => "e-puck2",
            };
            s += &format!("\n[[robots]]\nid = {}\nbody = {}\nmodel = \"{model}\"\n", r.id, r.body);
            match &r.link {
                Link::Wifi(a) => s += &format!("link = \"wifi\"\naddress = \"{a}\"\n"),
                Link::Serial { device, baud } => {
                    s += &format!("link = \"serial\"\ndevice = {device:?}\nbaud = {baud}\n")
                }
            }
        }
        for o in &self.objects {
            s += &format!("\n[[objects]]\nid = {}\nbody = {}\n", o.id, o.body);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAB: &str = r#"
[mocap]
server = "192.168.1.2:1510"
local = "192.168.1.10"
up_axis = "z"

[[robots]]
id = 0
body = 1
model = "e-puck2"
link = "wifi"
address = "192.168.1.20:1000"

[[robots]]
id = 1
body = 2
model = "e-puck"
link = "serial"
device = "/dev/rfcomm1"

[[objects]]
id = 0
body = 10
"#;

    #[test]
    fn a_lab_file_resolves_and_round_trips() {
        let lab = Lab::parse("lab.toml", LAB).unwrap();
        assert_eq!(lab.mocap.up_axis, UpAxis::Z);
        assert_eq!(lab.mocap.silence_s, 0.25);
        assert_eq!(lab.robots[0].link, Link::Wifi("192.168.1.20:1000".parse().unwrap()));
        assert_eq!(lab.robots[1].link, Link::Serial { device: "/dev/rfcomm1".into(), baud: 115_200 });
        assert_eq!(lab.robots[1].model.max_steps_per_s(), 1000);
        assert_eq!(Lab::parse("again", &lab.to_toml()).unwrap(), lab);
        assert_eq!(lab.battery_low_v, BATTERY_LOW_V);
        let moved = LAB
            .replace("up_axis = \"z\"", "up_axis = \"z\"\ntransform = { offset_m = [0.5, -0.25], rotation_rad = 0.3 }");
        let moved = Lab::parse("lab.toml", &format!("battery_low_v = 3.6\n{moved}")).unwrap();
        assert_eq!(moved.mocap.transform, Transform2 { offset_m: [0.5, -0.25], rotation_rad: 0.3 });
        assert_eq!(moved.battery_low_v, 3.6);
        assert_eq!(Lab::parse("again", &moved.to_toml()).unwrap(), moved);
    }

    #[test]
    fn the_transform_takes_motives_floor_to_the_arena_and_back() {
        let t = Transform2 { offset_m: [1.0, -2.0], rotation_rad: std::f64::consts::FRAC_PI_2 };
        // Motive's (1, 0) facing +x is, turned a quarter and shifted, the arena's (1, -1)
        // facing +y.
        let a = t.apply(protocol::Pose2::new(1.0, 0.0, 0.0));
        assert!((a.x - 1.0).abs() < 1e-12 && (a.y + 1.0).abs() < 1e-12, "{a:?}");
        assert!((a.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        for p in [protocol::Pose2::new(0.3, -0.7, 3.0), protocol::Pose2::new(-1.2, 0.4, -2.9)] {
            let back = t.apply(t.invert(p));
            assert!(
                (back.x - p.x).abs() < 1e-12 && (back.y - p.y).abs() < 1e-12 && (back.theta - p.theta).abs() < 1e-12
            );
        }
    }

    #[test]
    fn errors_name_the_file_the_line_and_the_field() {
        let bad = LAB.replace("address = \"192.168.1.20:1000\"", "address = \"robot-1\"");
        let e = Lab::parse("lab.toml", &bad).unwrap_err();
        assert_eq!((e.field.as_str(), e.line), ("robots[0].address", Some(7)), "{e}");
        let twice = LAB.replace("body = 10", "body = 2");
        let e = Lab::parse("lab.toml", &twice).unwrap_err();
        assert!(e.message.contains("rigid body 2 is mapped twice"), "{e}");
        let wifi1 = LAB.replace("model = \"e-puck2\"", "model = \"e-puck\"");
        assert_eq!(Lab::parse("lab.toml", &wifi1).unwrap_err().field, "robots[0].link");
        let slow = LAB.replace("up_axis = \"z\"", "up_axis = \"z\"\nsilence_s = 1e9");
        let e = Lab::parse("lab.toml", &slow).unwrap_err();
        assert_eq!((e.field.as_str(), e.line), ("mocap.silence_s", Some(6)), "{e}");
        let far = LAB.replace("up_axis = \"z\"", "up_axis = \"z\"\ntransform = { offset_m = [1e9, 0.0] }");
        assert_eq!(Lab::parse("lab.toml", &far).unwrap_err().field, "mocap.transform.offset_m");
        let flat = format!("battery_low_v = 9.0\n{LAB}");
        assert_eq!(Lab::parse("lab.toml", &flat).unwrap_err().field, "battery_low_v");
        let unknown = LAB.replace("body = 10", "body = 10\nmass = 3");
        assert!(Lab::parse("lab.toml", &unknown).unwrap_err().to_string().contains("mass"));
    }
}
