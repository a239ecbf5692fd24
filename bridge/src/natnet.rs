//! OptiTrack NatNet 4.1 (what Motive streams): the messages the bridge's motion-capture
//! client and the simulator's stand-in server exchange, over the `natnet` crate's
//! encoders and decoders, plus what the crate leaves to its users: the axes (Motive
//! streams Y-up by default, without saying so), quaternions safe for every client, and
//! the server's side of the handshake.
//!
//! Unicast, as Motive does it: a client sends CONNECT (and keep-alives) from its command
//! socket, and the server sends SERVERINFO and then every frame to that socket's
//! address. Multicast: frames go to the group (239.255.42.99:1511 by default).

use crate::lab::UpAxis;
use natnet::{
    ConnectionInfo, DataSet, Decoder, FrameOfData, Message, MessageHeader, ModelDef, ParsePolicy, PlannedBody,
    RigidBodyDef, ServerInfo, SyntheticServer, Version,
};
use protocol::Pose2;

pub use natnet::{HEADER_LEN, NAT_FRAMEOFDATA, NAT_MODELDEF, NAT_SERVERINFO};

/// The protocol version served and expected.
pub const VERSION: Version = Version::V4_1;
/// Motive's command port, data port and multicast group.
pub const COMMAND_PORT: u16 = 1510;
pub const DATA_PORT: u16 = 1511;
pub const MULTICAST_GROUP: [u8; 4] = [239, 255, 42, 99];
/// The stand-in's clock: frame timestamps in these ticks per second.
const CLOCK_HZ: u64 = 1_000_000;

/// One rigid body of a frame, in our frame (x right, y up the floor, θ counter-clockwise
/// about the vertical).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    pub id: i32,
    pub pose: Pose2,
    /// Height above the floor, m.
    pub z: f64,
    pub tracked: bool,
}

/// One frame of the motion capture.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub number: i32,
    /// Motive's software timestamp, s.
    pub time_s: f64,
    pub bodies: Vec<Body>,
}

/// Why a datagram is not what was expected.
#[derive(Debug, thiserror::Error)]
pub enum NatNetError {
    #[error("NatNet: {0}")]
    Codec(#[from] natnet::Error),
    #[error("NatNet: message {0} where a frame was expected")]
    NotAFrame(u16),
}

/// Motive's position and quaternion ([x, y, z, w]) of `pose` at height `z`. Y-up maps
/// our (x, y, z) to Motive's (x, z, −y), so a turn θ about our vertical is a turn θ
/// about Motive's +Y. The quaternion is normalised in f64 and scaled so that, in f32,
/// its norm does not exceed 1: clients that take asin(2(wy − xz)) (new-natnet-client)
/// fail on a rounding past 1 at a heading of ±90°.
pub fn to_motive(pose: Pose2, z: f64, up: UpAxis) -> ([f32; 3], [f32; 4]) {
    let (s, c) = (0.5 * pose.theta).sin_cos();
    let (pos, q) = match up {
        UpAxis::Y => ([pose.x, z, -pose.y], [0.0, s, 0.0, c]),
        UpAxis::Z => ([pose.x, pose.y, z], [0.0, 0.0, s, c]),
    };
    let mut q32 = q.map(|v| v as f32);
    while q32.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>() > 1.0 {
        q32 = q32.map(|v| v * (1.0 - f32::EPSILON));
    }
    (pos.map(|v| v as f32), q32)
}

/// Our pose and height from Motive's position and quaternion: the heading is the yaw
/// about the up axis (the body's forward axis, Motive's +X, projected on the floor).
pub fn from_motive(p: [f32; 3], q: [f32; 4], up: UpAxis) -> (Pose2, f64) {
    let [x, y, z, w] = q.map(f64::from);
    let p = p.map(f64::from);
    // The body's +X axis in Motive's frame: first column of the rotation matrix.
    let fx = [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)];
    match up {
        UpAxis::Y => (Pose2::new(p[0], -p[2], (-fx[2]).atan2(fx[0])), p[1]),
        UpAxis::Z => (Pose2::new(p[0], p[1], fx[1].atan2(fx[0])), p[2]),
    }
}

/// The client's CONNECT, as the vendor's SDK sends it: a 270-byte options block that
/// asks for bitstream 4.1.
pub fn connect_request() -> Vec<u8> {
    match natnet::command::connect_request_with(natnet::command::ConnectOptions::requesting(VERSION)) {
        Ok(r) => r.as_bytes().to_vec(),
        Err(_) => vec![0, 0, 0, 0],
    }
}

/// The client's request for the model definitions (id 4, empty).
pub fn model_def_request() -> [u8; HEADER_LEN] {
    [natnet::NAT_REQUEST_MODELDEF as u8, 0, 0, 0]
}

/// The client's keep-alive (id 10, empty).
pub fn keepalive_request() -> [u8; HEADER_LEN] {
    natnet::command::keepalive_datagram()
}

/// The client's goodbye (id 9, empty).
pub fn disconnect_request() -> [u8; HEADER_LEN] {
    natnet::command::disconnect_datagram()
}

/// What a client sent to the server's command port.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    Connect,
    KeepAlive,
    Disconnect,
    ModelDef,
    Frame,
    /// A string command (id 2).
    Command(String),
    Unknown(u16),
}

/// Reads a client's datagram; the declared payload size is not trusted (clients differ).
pub fn parse_request(d: &[u8]) -> Result<Request, NatNetError> {
    let h = MessageHeader::parse(d)?;
    let payload = &d[HEADER_LEN.min(d.len())..];
    Ok(match h.message_id {
        natnet::NAT_CONNECT => Request::Connect,
        natnet::NAT_KEEPALIVE => Request::KeepAlive,
        natnet::NAT_DISCONNECT => Request::Disconnect,
        natnet::NAT_REQUEST_MODELDEF => Request::ModelDef,
        natnet::NAT_REQUEST_FRAMEOFDATA => Request::Frame,
        natnet::NAT_REQUEST => {
            let text = payload.split(|b| *b == 0).next().unwrap_or_default();
            Request::Command(String::from_utf8_lossy(text).into_owned())
        }
        id => Request::Unknown(id),
    })
}

/// The stand-in server's messages.
pub struct Server {
    info: ServerInfo,
    synth: SyntheticServer,
    up: UpAxis,
}

impl Server {
    pub fn new(up: UpAxis, multicast: Option<std::net::SocketAddrV4>) -> Self {
        let info = ServerInfo {
            application_name: "pushswarm virtual lab".into(),
            server_version: Version::new(3, 1, 0, 0),
            protocol_version: VERSION,
            high_res_clock_frequency: CLOCK_HZ,
            connection: ConnectionInfo {
                data_port: multicast.map_or(DATA_PORT, |g| g.port()),
                multicast: multicast.is_some(),
                multicast_group: multicast.map_or(MULTICAST_GROUP, |g| g.ip().octets()),
            },
        };
        Self { info, synth: SyntheticServer::new(VERSION, CLOCK_HZ), up }
    }

    pub fn server_info(&self) -> Result<Vec<u8>, NatNetError> {
        Ok(self.info.to_datagram()?)
    }

    /// One rigid body per (name, id), no markers.
    pub fn model_def(&self, bodies: &[(String, i32)]) -> Result<Vec<u8>, NatNetError> {
        let datasets = bodies
            .iter()
            .map(|(name, id)| {
                DataSet::RigidBody(RigidBodyDef {
                    name: name.clone(),
                    id: *id,
                    parent_id: -1,
                    offset: [0.0; 3],
                    tail: 0i32.to_le_bytes().to_vec(),
                })
            })
            .collect();
        Ok(ModelDef { datasets }.to_datagram(VERSION)?)
    }

    pub fn frame(&self, f: &Frame) -> Result<Vec<u8>, NatNetError> {
        let planned: Vec<PlannedBody> = f
            .bodies
            .iter()
            .map(|b| {
                let (p, q) = to_motive(b.pose, b.z, self.up);
                PlannedBody { tracking_valid: b.tracked, ..PlannedBody::tracked(b.id, p, q) }
            })
            .collect();
        Ok(self.synth.datagram(f.number, f.time_s, &planned)?)
    }

    /// The answer to a string command: Motive's form for the bitstream query, else 0.
    pub fn response(command: &str) -> Vec<u8> {
        if command.to_ascii_lowercase().starts_with("bitstream") {
            natnet::command::CommandResponse::value_datagram("Bitstream,4.1")
        } else {
            natnet::command::CommandResponse::status_datagram(0)
        }
    }
}

/// Decodes FRAMEOFDATA datagrams into frames in our axes.
pub struct Client {
    decoder: Decoder,
    up: UpAxis,
}

impl Client {
    pub fn new(up: UpAxis) -> Self {
        // Compatible: a third-party server may leave out the trailing zero.
        let decoder = Decoder::new(VERSION).map(|d| d.with_policy(ParsePolicy::Compatible));
        Self { decoder: decoder.expect("4.1 is a supported NatNet version"), up }
    }

    /// The message id of a datagram, if it has a header.
    pub fn message_id(d: &[u8]) -> Option<u16> {
        MessageHeader::parse(d).ok().map(|h| h.message_id)
    }

    /// The server's SERVERINFO, if `d` is one.
    pub fn server_info(&self, d: &[u8]) -> Option<ServerInfo> {
        match self.decoder.parse(d).ok()?.into_message() {
            Message::ServerInfo(s) => Some(s),
            _ => None,
        }
    }

    /// The rigid bodies' (name, id) of a MODELDEF, if `d` is one.
    pub fn model_def(&self, d: &[u8]) -> Option<Vec<(String, i32)>> {
        match self.decoder.parse(d).ok()?.into_message() {
            Message::ModelDef(m) => Some(
                m.datasets
                    .iter()
                    .filter_map(|ds| match ds {
                        DataSet::RigidBody(rb) => Some((rb.name.clone(), rb.id)),
                        _ => None,
                    })
                    .collect(),
            ),
            _ => None,
        }
    }

    pub fn frame(&self, d: &[u8]) -> Result<Frame, NatNetError> {
        let f: FrameOfData = match self.decoder.parse(d)?.into_message() {
            Message::FrameOfData(f) => *f,
            Message::ServerInfo(_) => return Err(NatNetError::NotAFrame(natnet::NAT_SERVERINFO)),
            Message::ModelDef(_) => return Err(NatNetError::NotAFrame(natnet::NAT_MODELDEF)),
            Message::Other { id, .. } => return Err(NatNetError::NotAFrame(id)),
            _ => return Err(NatNetError::NotAFrame(u16::MAX)),
        };
        let mut bodies = Vec::with_capacity(f.rigid_bodies.len());
        for rb in &f.rigid_bodies {
            // A body with a non-finite pose counts as untracked (its robot stops; the
            // others go on), rather than the whole frame being refused.
            let tracked = rb.tracking_valid() && rb.position.iter().chain(&rb.orientation).all(|v| v.is_finite());
            let (pose, z) =
                if tracked { from_motive(rb.position, rb.orientation, self.up) } else { (Pose2::default(), 0.0) };
            bodies.push(Body { id: rb.id, pose, z, tracked });
        }
        Ok(Frame { number: f.frame_number, time_s: f.timing.timestamp, bodies })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Pose2, b: Pose2) {
        let dth = (a.theta - b.theta + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        assert!((a.x - b.x).abs() < 1e-6 && (a.y - b.y).abs() < 1e-6 && dth.abs() < 1e-6, "{a:?} vs {b:?}");
    }

    #[test]
    fn axes_map_both_ways_and_y_up_is_motives_convention() {
        // Y-up: a robot at our (1, 2) facing our +y (θ = π/2) is at Motive (1, z, −2), and
        // its forward axis (Motive's +X of the body) points along Motive's −Z.
        let (p, q) = to_motive(Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2), 0.02, UpAxis::Y);
        assert_eq!(p, [1.0, 0.02, -2.0]);
        let [x, y, z, w] = q.map(f64::from);
        let forward = [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)];
        assert!((forward[2] + 1.0).abs() < 1e-6 && forward[0].abs() < 1e-6, "{forward:?}");
        for up in [UpAxis::Y, UpAxis::Z] {
            let right = std::f64::consts::FRAC_PI_2;
            for th in [-3.1, -right, -0.3, 0.0, 0.7, right, 3.1] {
                let pose = Pose2::new(-0.4, 0.9, th);
                let (p, q) = to_motive(pose, 0.0, up);
                close(from_motive(p, q, up).0, pose);
                // The guard that keeps asin(2(wy − xz)) in its domain in every client.
                let n: f64 = q.iter().map(|v| f64::from(*v).powi(2)).sum();
                assert!(n <= 1.0, "{up:?} {th}: |q|² = {n}");
            }
        }
    }

    #[test]
    fn a_frame_round_trips_with_its_tracking_flags() {
        let server = Server::new(UpAxis::Y, None);
        let frame = Frame {
            number: 42,
            time_s: 1.25,
            bodies: vec![
                Body { id: 1, pose: Pose2::new(0.1, -0.2, 0.3), z: 0.0, tracked: true },
                Body { id: 2, pose: Pose2::default(), z: 0.0, tracked: false },
            ],
        };
        let d = server.frame(&frame).unwrap();
        let back = Client::new(UpAxis::Y).frame(&d).unwrap();
        let names = [("epuck_0".to_string(), 1), ("box".to_string(), 101)];
        let model = server.model_def(&names).unwrap();
        assert_eq!(Client::new(UpAxis::Y).model_def(&model).unwrap(), names.to_vec());
        assert_eq!(Client::new(UpAxis::Y).model_def(&d), None);
        assert_eq!((back.number, back.time_s, back.bodies.len()), (42, 1.25, 2));
        close(back.bodies[0].pose, frame.bodies[0].pose);
        assert!(back.bodies[0].tracked && !back.bodies[1].tracked);
        // Read with the wrong axes, the pose is not ours: the convention matters.
        let wrong = Client::new(UpAxis::Z).frame(&d).unwrap();
        assert!((wrong.bodies[0].pose.y - frame.bodies[0].pose.y).abs() > 0.1);
        // Truncated or foreign datagrams are errors, not panics.
        for n in [0, 3, 10, d.len() - 1] {
            assert!(Client::new(UpAxis::Y).frame(&d[..n]).is_err(), "{n} bytes");
        }
        assert!(matches!(Client::new(UpAxis::Y).frame(&server.server_info().unwrap()), Err(NatNetError::NotAFrame(1))));
    }

    #[test]
    fn requests_from_the_clients_we_know() {
        // natnet 0.3.0's CONNECT, a vendor keep-alive, the crate's DISCONNECT, a string command.
        assert_eq!(parse_request(b"\x00\x00\x05\x00Ping\x00").unwrap(), Request::Connect);
        assert_eq!(parse_request(&[10, 0, 1, 0, 0]).unwrap(), Request::KeepAlive);
        assert_eq!(parse_request(&[9, 0, 0, 0]).unwrap(), Request::Disconnect);
        assert_eq!(parse_request(b"\x02\x00\x0a\x00Bitstream\x00").unwrap(), Request::Command("Bitstream".into()));
        assert!(parse_request(&[4]).is_err());
    }
}
