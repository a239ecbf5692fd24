//! `pushswarm simulator --virtual-lab`: the plant served over the lab's protocols, no
//! Zenoh. Every robot is a virtual e-puck2 on its lab-file address (a TCP server, one
//! client at a time, as the robot's firmware), and the scene is a NatNet 4.1 server on
//! the lab file's motion-capture address: unicast frames to each client's command
//! socket, or to the multicast group. The logic is [`simulator::VirtualLab`]; this shell
//! owns the sockets, the real-time tick and the end: Ctrl-C, `--for-s`, or every client
//! gone for 2 s after one came (the bridge's DISCONNECT and closed robot links).

use bridge::epuck2::COMMAND_LEN;
use bridge::lab::Link;
use bridge::natnet::{self, Request, Server};
use bridge::Lab;
use protocol::Scenario;
use serde::Serialize;
use simulator::VirtualLab;
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, UdpSocket};

type Error = Box<dyn std::error::Error + Send + Sync>;

/// A unicast client not heard from (keep-alive) for this long is forgotten; long,
/// because some clients never keep alive (new-natnet-client 4.1.2).
const CLIENT_TIMEOUT: Duration = Duration::from_secs(30);
/// The default lab's NatNet port (robot i on this + 1 + i), on 127.0.0.1.
pub const DEFAULT_BASE_PORT: u16 = 11000;
/// How long the virtual lab goes on once its last client has gone.
const IDLE_END: Duration = Duration::from_secs(2);

#[derive(Debug, Clone, Default)]
pub struct Options {
    pub report: Option<PathBuf>,
    pub for_s: Option<f64>,
}

/// What the virtual lab measured, written to `--report` (JSON).
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub frames: u64,
    pub commands: u64,
    pub bad_packets: u64,
    pub natnet_clients: u64,
    /// NatNet frame sent → the first wheel command for it on the robot's socket, ms
    /// (commands stamped by `pushswarm bridge --stamp-frames`).
    pub latency_samples: usize,
    pub latency_median_ms: f64,
    pub latency_p99_ms: f64,
    pub final_time_s: f64,
}

struct Shared {
    lab: VirtualLab,
    t0: Instant,
    /// Unicast NatNet clients: address → last heard.
    clients: BTreeMap<SocketAddr, Instant>,
    ever_clients: u64,
    robot_links: usize,
    idle_since: Option<Instant>,
    frames: u64,
    /// The newest frame sent (what a frame request gets: asking must not step the stream).
    last_frame: Option<Vec<u8>>,
}

impl Shared {
    fn now(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }
    fn report(&self) -> Report {
        let mut l = self.lab.latencies_ms().to_vec();
        let (med, p99) = mechanics::stats::median_p99(&mut l);
        Report {
            frames: self.frames,
            commands: self.lab.commands,
            bad_packets: self.lab.bad_packets,
            natnet_clients: self.ever_clients,
            latency_samples: l.len(),
            latency_median_ms: med,
            latency_p99_ms: p99,
            final_time_s: self.lab.time_s(),
        }
    }
}

fn lock(s: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    s.lock().unwrap_or_else(|p| p.into_inner())
}

/// Serves the lab until its end; returns what it measured.
pub async fn run(scenario: Scenario, lab: Lab, opts: Options) -> Result<Report, Error> {
    let core = VirtualLab::new(&scenario, &lab)?;
    let shared = Arc::new(Mutex::new(Shared {
        lab: core,
        t0: Instant::now(),
        clients: BTreeMap::new(),
        ever_clients: 0,
        robot_links: 0,
        idle_since: None,
        frames: 0,
        last_frame: None,
    }));
    let udp =
        Arc::new(UdpSocket::bind(lab.mocap.server).await.map_err(|e| format!("NatNet {}: {e}", lab.mocap.server))?);
    for (i, r) in lab.robots.iter().enumerate() {
        if let Link::Wifi(addr) = r.link {
            let l = TcpListener::bind(addr).await.map_err(|e| format!("robot {} at {addr}: {e}", r.id))?;
            let robot = scenario.robots.iter().position(|s| s.id == r.id).unwrap_or(i);
            tokio::spawn(serve_robot(l, robot, shared.clone()));
        }
    }
    eprintln!(
        "virtual lab: NatNet on {}, {} e-puck2 robots from {}",
        lab.mocap.server,
        lab.robots.len(),
        lab.robots.first().map(|r| format!("{:?}", r.link)).unwrap_or_default()
    );
    tokio::spawn(serve_natnet(udp.clone(), shared.clone()));
    let multicast = lab.mocap.multicast;
    if let Some(g) = multicast {
        if let std::net::IpAddr::V4(local) = lab.mocap.local {
            let _ = socket2_multicast_if(&udp, local);
        }
        let _ = udp.set_multicast_ttl_v4(if g.ip().is_loopback() { 0 } else { 1 });
    }
    let tick = Duration::from_secs_f64(scenario.time.tick_s);
    let mut interval = tokio::time::interval(tick);
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let started = Instant::now();
    let ctrl_c = super::stop_signal();
    tokio::pin!(ctrl_c);
    let mut last_report = Instant::now();
    loop {
        tokio::select! {
            _ = interval.tick() => {}
            _ = &mut ctrl_c => break,
        }
        let (datagram, to) = {
            let mut g = lock(&shared);
            let now = g.now();
            g.lab.step();
            let d = g.lab.frame(now)?;
            g.last_frame = Some(d.clone());
            g.frames += 1;
            g.clients.retain(|_, t| t.elapsed() < CLIENT_TIMEOUT);
            let idle = g.ever_clients > 0 && g.clients.is_empty() && g.robot_links == 0;
            match (idle, g.idle_since) {
                (true, None) => g.idle_since = Some(Instant::now()),
                (false, _) => g.idle_since = None,
                _ => {}
            }
            let to: Vec<SocketAddr> = match multicast {
                Some(g) => vec![g],
                None => g.clients.keys().copied().collect(),
            };
            (d, to)
        };
        for a in to {
            let _ = udp.send_to(&datagram, a).await;
        }
        let g = lock(&shared);
        if g.idle_since.is_some_and(|t| t.elapsed() >= IDLE_END)
            || opts.for_s.is_some_and(|s| started.elapsed().as_secs_f64() >= s)
        {
            break;
        }
        if last_report.elapsed() >= Duration::from_secs(1) {
            last_report = Instant::now();
            write_report(&opts, &g.report());
        }
    }
    let report = lock(&shared).report();
    write_report(&opts, &report);
    Ok(report)
}

fn write_report(opts: &Options, r: &Report) {
    if let Some(p) = &opts.report {
        if let Ok(text) = serde_json::to_string_pretty(r) {
            let tmp = p.with_extension("json.tmp");
            if std::fs::write(&tmp, text).is_ok() {
                let _ = std::fs::rename(&tmp, p);
            }
        }
    }
}

/// Multicast from the lab's interface (on loopback: 127.0.0.1), so that receivers
/// bound on that interface get the frames.
fn socket2_multicast_if(udp: &UdpSocket, local: std::net::Ipv4Addr) -> std::io::Result<()> {
    let s = socket2::SockRef::from(udp);
    s.set_multicast_if_v4(&local)
}

/// The NatNet command port: CONNECT, keep-alives, MODELDEF and frame requests, string
/// commands. Replies go to the sender's address.
async fn serve_natnet(udp: Arc<UdpSocket>, shared: Arc<Mutex<Shared>>) {
    let mut buf = vec![0u8; 65_536];
    let (info, model) = {
        let g = lock(&shared);
        (g.lab.server().server_info(), g.lab.server().model_def(&g.lab.bodies()))
    };
    let (Ok(info), Ok(model)) = (info, model) else {
        tracing::error!("virtual lab: cannot encode the NatNet handshake");
        return;
    };
    loop {
        let Ok((n, from)) = udp.recv_from(&mut buf).await else { continue };
        let reply = match natnet::parse_request(&buf[..n]) {
            Ok(Request::Connect) => {
                let mut g = lock(&shared);
                if g.clients.insert(from, Instant::now()).is_none() {
                    g.ever_clients += 1;
                }
                Some(info.clone())
            }
            Ok(Request::KeepAlive) => {
                lock(&shared).clients.entry(from).and_modify(|t| *t = Instant::now());
                None
            }
            Ok(Request::Disconnect) => {
                lock(&shared).clients.remove(&from);
                None
            }
            Ok(Request::ModelDef) => Some(model.clone()),
            Ok(Request::Frame) => lock(&shared).last_frame.clone(),
            Ok(Request::Command(c)) => Some(Server::response(&c)),
            Ok(Request::Unknown(_)) => Some(vec![100, 0, 0, 0]),
            Err(_) => None,
        };
        if let Some(r) = reply {
            let _ = udp.send_to(&r, from).await;
        }
    }
}

/// One virtual e-puck2: accepts one client at a time; answers each 21-byte command.
/// A packet that is not a command closes the link, as the firmware resynchronises on
/// a fresh connection.
async fn serve_robot(listener: TcpListener, robot: usize, shared: Arc<Mutex<Shared>>) {
    loop {
        let Ok((mut sock, _)) = listener.accept().await else { continue };
        let _ = sock.set_nodelay(true);
        lock(&shared).robot_links += 1;
        let mut packet = [0u8; COMMAND_LEN];
        loop {
            if sock.read_exact(&mut packet).await.is_err() {
                break;
            }
            let reply = {
                let mut g = lock(&shared);
                let now = g.now();
                g.lab.on_packet(robot, &packet, now)
            };
            match reply {
                Ok(r) => {
                    if sock.write_all(&r).await.is_err() {
                        break;
                    }
                }
                Err(e) => {
                    tracing::warn!("virtual robot {robot}: {e}; closing the link");
                    break;
                }
            }
        }
        lock(&shared).robot_links -= 1;
    }
}
