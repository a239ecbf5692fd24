//! `pushswarm simulator --virtual-lab`: the plant served over the lab's protocols, no
//! Zenoh. Every robot is a virtual e-puck2 on its lab-file address (a TCP server, one
//! client at a time, as the robot's firmware), and the scene is a NatNet 4.1 server on
//! the lab file's motion-capture address, as Motive serves it: unicast frames to the
//! address each client's CONNECT came from (its command socket), or frames to the
//! multicast group. The logic is [`simulator::VirtualLab`]; this shell owns the sockets,
//! the two clocks (the plant's tick and the motion capture's rate), the WiFi's delays
//! and the end: Ctrl-C, `--for-s`, or (without `--for-s`) every client gone for 2 s
//! after one came (the bridge's DISCONNECT and closed robot links).
//!
//! A robot client that connects and sends nothing for [`IDLE_ROBOT`] is dropped, so it
//! cannot hold the robot from everyone else; datagrams on the NatNet port that are no
//! NatNet request are counted and logged (rate-limited).

use super::RateLimitedLog;
use bridge::epuck2::COMMAND_LEN;
use bridge::lab::Link;
use bridge::natnet::{self, Request, Server};
use bridge::Lab;
use protocol::Scenario;
use serde::Serialize;
use simulator::virtual_lab::Realism;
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
/// Motive's NatNet command port; the default lab's robot i is on [`DEFAULT_ROBOT_PORT`] + i.
pub const DEFAULT_NATNET_PORT: u16 = natnet::COMMAND_PORT;
pub const DEFAULT_ROBOT_PORT: u16 = 11001;
/// How long the virtual lab goes on once its last client has gone.
const IDLE_END: Duration = Duration::from_secs(2);
/// How often `--report` is rewritten while the lab runs.
const REPORT_EVERY: Duration = Duration::from_millis(200);
/// A robot client silent this long is dropped (the robot serves one client at a time).
pub const IDLE_ROBOT: Duration = Duration::from_secs(3);

#[derive(Debug, Clone, Default)]
pub struct Options {
    pub report: Option<PathBuf>,
    pub for_s: Option<f64>,
    pub realism: Realism,
}

/// What the virtual lab measured, written to `--report` (JSON).
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub frames: u64,
    /// NatNet frames per second asked for, and frames dropped on purpose.
    pub mocap_hz: f64,
    pub dropped_frames: u64,
    pub commands: u64,
    pub bad_packets: u64,
    /// Datagrams on the NatNet port that were no NatNet request.
    pub bad_datagrams: u64,
    /// Robot clients dropped for saying nothing.
    pub idle_robot_clients: u64,
    pub natnet_clients: u64,
    /// NatNet frame sent → the first wheel command for it on the robot's socket, ms
    /// (commands stamped by `pushswarm bridge --stamp-frames`).
    pub latency_samples: usize,
    pub latency_median_ms: f64,
    pub latency_p99_ms: f64,
    pub final_time_s: f64,
    /// Each robot's wheel speeds now, steps/s (a robot keeps its last speeds).
    pub speeds: Vec<[i16; 2]>,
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
    bad_datagrams: u64,
    idle_robot_clients: u64,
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
            mocap_hz: self.lab.realism().mocap_hz,
            dropped_frames: self.lab.dropped_frames,
            commands: self.lab.commands,
            bad_packets: self.lab.bad_packets,
            bad_datagrams: self.bad_datagrams,
            idle_robot_clients: self.idle_robot_clients,
            natnet_clients: self.ever_clients,
            latency_samples: l.len(),
            latency_median_ms: med,
            latency_p99_ms: p99,
            final_time_s: self.lab.time_s(),
            speeds: self.lab.speeds().to_vec(),
        }
    }
}

fn lock(s: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    s.lock().unwrap_or_else(|p| p.into_inner())
}

/// Serves the lab until its end; returns what it measured.
pub async fn run(scenario: Scenario, lab: Lab, opts: Options) -> Result<Report, Error> {
    let core = VirtualLab::new(&scenario, &lab, opts.realism.clone())?;
    let mocap_hz = opts.realism.mocap_hz;
    let shared = Arc::new(Mutex::new(Shared {
        lab: core,
        t0: Instant::now(),
        clients: BTreeMap::new(),
        ever_clients: 0,
        robot_links: 0,
        idle_since: None,
        frames: 0,
        bad_datagrams: 0,
        idle_robot_clients: 0,
        last_frame: None,
    }));
    let udp =
        Arc::new(UdpSocket::bind(lab.mocap.server).await.map_err(|e| format!("NatNet {}: {e}", lab.mocap.server))?);
    let mut robots = Vec::new();
    for (i, r) in lab.robots.iter().enumerate() {
        if let Link::Wifi(addr) = r.link {
            let l = TcpListener::bind(addr).await.map_err(|e| format!("robot {} at {addr}: {e}", r.id))?;
            let robot = scenario.robots.iter().position(|s| s.id == r.id).unwrap_or(i);
            robots.push(format!("{} on {addr}", r.id));
            tokio::spawn(serve_robot(l, robot, shared.clone()));
        }
    }
    let multicast = lab.mocap.multicast;
    eprintln!(
        "virtual lab: NatNet 4.1 on {} ({}, {mocap_hz} Hz); e-puck2 robots {}",
        lab.mocap.server,
        multicast.map_or("unicast to each client's command socket".to_string(), |g| format!("multicast to {g}")),
        robots.join(", ")
    );
    tokio::spawn(serve_natnet(udp.clone(), shared.clone()));
    if let Some(g) = multicast {
        if let std::net::IpAddr::V4(local) = lab.mocap.local {
            let _ = socket2_multicast_if(&udp, local);
        }
        let _ = udp.set_multicast_ttl_v4(if g.ip().is_loopback() { 0 } else { 1 });
    }
    let tick = Duration::from_secs_f64(scenario.time.tick_s);
    let mut plant_clock = tokio::time::interval(tick);
    plant_clock.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut mocap_clock = tokio::time::interval(Duration::from_secs_f64(1.0 / mocap_hz));
    mocap_clock.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let started = Instant::now();
    let ctrl_c = super::stop_signal();
    tokio::pin!(ctrl_c);
    let mut last_report = Instant::now();
    loop {
        let send = tokio::select! {
            _ = plant_clock.tick() => {
                let mut g = lock(&shared);
                let now = g.now();
                g.lab.step(now);
                false
            }
            _ = mocap_clock.tick() => true,
            _ = &mut ctrl_c => break,
        };
        if send {
            let (datagram, to) = {
                let mut g = lock(&shared);
                let now = g.now();
                let d = g.lab.frame(now)?;
                g.clients.retain(|_, t| t.elapsed() < CLIENT_TIMEOUT);
                let idle = g.ever_clients > 0 && g.clients.is_empty() && g.robot_links == 0;
                match (idle, g.idle_since) {
                    (true, None) => g.idle_since = Some(Instant::now()),
                    (false, _) => g.idle_since = None,
                    _ => {}
                }
                if let Some(d) = &d {
                    g.last_frame = Some(d.clone());
                    g.frames += 1;
                }
                let to: Vec<SocketAddr> = match multicast {
                    Some(g) => vec![g],
                    None => g.clients.keys().copied().collect(),
                };
                (d, to)
            };
            if let Some(d) = datagram {
                for a in to {
                    let _ = udp.send_to(&d, a).await;
                }
            }
        }
        let g = lock(&shared);
        let done = match opts.for_s {
            Some(s) => started.elapsed().as_secs_f64() >= s,
            None => g.idle_since.is_some_and(|t| t.elapsed() >= IDLE_END),
        };
        if done {
            break;
        }
        if last_report.elapsed() >= REPORT_EVERY {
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
    let mut bad = RateLimitedLog::new("virtual lab: a datagram on the NatNet port that is no NatNet request");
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
            Ok(Request::Unknown(id)) => {
                lock(&shared).bad_datagrams += 1;
                bad.note(&format!("message id {id} from {from}"));
                Some(vec![100, 0, 0, 0])
            }
            Err(e) => {
                lock(&shared).bad_datagrams += 1;
                bad.note(&format!("{e} ({n} bytes from {from})"));
                None
            }
        };
        if let Some(r) = reply {
            let _ = udp.send_to(&r, from).await;
        }
    }
}

/// One virtual e-puck2: accepts one client at a time; answers each 21-byte command once
/// the WiFi has delivered it. A packet that is not a command closes the link, as the
/// firmware resynchronises on a fresh connection; so does a client silent for
/// [`IDLE_ROBOT`].
async fn serve_robot(listener: TcpListener, robot: usize, shared: Arc<Mutex<Shared>>) {
    loop {
        let Ok((sock, _)) = listener.accept().await else { continue };
        let _ = sock.set_nodelay(true);
        lock(&shared).robot_links += 1;
        let (mut rd, mut wr) = sock.into_split();
        // The air: packets read at once, delivered to the robot when the WiFi says.
        let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<([u8; COMMAND_LEN], Instant)>();
        let s = shared.clone();
        let reader = tokio::spawn(async move {
            let mut packet = [0u8; COMMAND_LEN];
            loop {
                match tokio::time::timeout(IDLE_ROBOT, rd.read_exact(&mut packet)).await {
                    Ok(Ok(_)) => {}
                    Ok(Err(_)) => return,
                    Err(_) => {
                        lock(&s).idle_robot_clients += 1;
                        tracing::warn!("virtual robot {robot}: its client said nothing for {IDLE_ROBOT:?}; dropped");
                        return;
                    }
                }
                let at = {
                    let mut g = lock(&s);
                    let now = g.now();
                    let d = g.lab.wifi_delay_s(robot, now);
                    Instant::now() + Duration::from_secs_f64(d)
                };
                if tx.send((packet, at)).is_err() {
                    return;
                }
            }
        });
        while let Some((packet, at)) = rx.recv().await {
            tokio::time::sleep_until(at.into()).await;
            let reply = {
                let mut g = lock(&shared);
                let now = g.now();
                g.lab.on_packet(robot, &packet, now)
            };
            match reply {
                Ok(r) => {
                    if wr.write_all(&r).await.is_err() {
                        break;
                    }
                }
                Err(e) => {
                    tracing::warn!("virtual robot {robot}: {e}; closing the link");
                    break;
                }
            }
        }
        reader.abort();
        lock(&shared).robot_links -= 1;
    }
}
