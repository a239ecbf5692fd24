//! The `bridge` role's shell: the motion capture (a NatNet client), the robot links and
//! Zenoh around [`bridge::Bridge`]. On the bus it stands where the simulator stands (its
//! liveliness token is the simulator's): it publishes `frame` at the scenario's tick from
//! the newest motion-capture poses (whatever Motive's rate) and `sim_stats` at the end,
//! and takes every agent's `robot/<id>/cmd`.
//!
//! NatNet: CONNECT from the client's command socket to Motive's command port, again
//! every second until SERVERINFO comes, and whenever frames stop for a second (Motive
//! restarted); a keep-alive every second; unicast frames arrive on that socket, or
//! multicast frames on a socket joined to the group.
//!
//! Safety (the core's rules): every robot's wheels are re-evaluated on each command,
//! each frame and every [`SAFETY_PERIOD`]; on the run's end, Ctrl-C, a lost coordinator
//! or any error the bridge shuts the robots down (zero speeds sent on every link)
//! before it exits.

use super::links::{self, LinkState};
use super::STARTUP_PATIENCE;
use crate::bus::{self, Error};
use bridge::epuck2::{self, Command, Request};
use bridge::lab::Link;
use bridge::natnet::{self, Client};
use bridge::{Bridge, Lab, Wheels};
use protocol::keys::Keys;
use protocol::{encode, Scenario, SimStats};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;
use tokio::sync::{watch, Notify};
use zenoh::Session;

pub const SAFETY_PERIOD: Duration = Duration::from_millis(20);
/// A motion capture that has not answered at all (no SERVERINFO, no frame) by then ends
/// the start-up with a reason, instead of waiting out [`STARTUP_PATIENCE`].
pub const MOCAP_PATIENCE: Duration = Duration::from_secs(10);

#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Stamp each command with its motion-capture frame number in LED2's colour (for
    /// the virtual lab's latency figure; LED2 flickers on a real robot).
    pub stamp_frames: bool,
}

struct Shared {
    core: Bridge,
    links: Vec<watch::Sender<Command>>,
    /// Each link's state: the core vouches for its command until a deadline.
    states: Vec<Arc<LinkState>>,
    /// The run has ended: the motion-capture client publishes nothing more and leaves.
    stopping: bool,
    t0: Instant,
    stamp: bool,
    frame_pub: Option<Arc<zenoh::pubsub::Publisher<'static>>>,
    /// The NatNet command socket and the server, for the DISCONNECT at the end.
    natnet: Option<(Arc<UdpSocket>, std::net::SocketAddr)>,
    /// The motion capture has answered (SERVERINFO or a frame).
    natnet_answered: bool,
}

impl Shared {
    fn now(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }
    /// Sends every robot's wheels to its link (only what changed goes out at once).
    fn drive(&mut self, only: Option<u32>) {
        let now = self.now();
        let fresh = links::now_ms() + links::DEADLINE.as_millis() as u64;
        for w in self.core.wheels(now) {
            if only.is_some_and(|r| r != w.robot) {
                continue;
            }
            let c = command(&w, self.stamp);
            if let Some(l) = self.links.get(w.robot as usize) {
                l.send_if_modified(|old| std::mem::replace(old, c) != c);
            }
            if let Some(st) = self.states.get(w.robot as usize) {
                st.fresh_until_ms.store(fresh, std::sync::atomic::Ordering::Relaxed);
            }
        }
    }

    /// Feeds each link's newest battery reading to the core.
    fn batteries(&mut self) {
        let now = self.now();
        for (r, st) in self.states.iter().enumerate() {
            if let Some(v) = st.take_battery() {
                if self.core.on_battery(r as u32, v, now) {
                    tracing::warn!(
                        "robot {r}: battery {v:.2} V below {:.2} V; stopped for the rest of the run",
                        self.core.battery_low_v()
                    );
                }
            }
        }
    }
}

fn command(w: &Wheels, stamp: bool) -> Command {
    let mut c = Command {
        request: Request { image: false, sensors: true },
        left_steps_s: w.left_steps_s,
        right_steps_s: w.right_steps_s,
        ..Command::default()
    };
    if let (true, Some(n)) = (stamp, w.mocap_frame) {
        c.rgb[0] = epuck2::latency_stamp(n);
    }
    c
}

fn lock(s: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    s.lock().unwrap_or_else(|p| p.into_inner())
}

/// Runs the bridge until the coordinator's summary (or a failure); returns its report.
pub async fn run(s: Session, keys: Keys, scenario: Scenario, lab: Lab, opts: Options) -> Result<SimStats, Error> {
    let core = Bridge::new(&scenario, &lab, keys.clone())?;
    let mut senders = Vec::new();
    let mut tasks = Vec::new();
    let mut states = Vec::new();
    for r in &scenario.robots {
        let l = lab.robots.iter().find(|l| l.id == r.id).ok_or("robot not in the lab")?;
        let (tx, rx) = watch::channel(Command::stop());
        let st = Arc::new(LinkState::default());
        match &l.link {
            Link::Wifi(addr) => tasks.push(tokio::spawn(links::wifi(r.id, *addr, rx, st.clone()))),
            Link::Serial { device, baud } => {
                let (id, device, baud, model, st) = (r.id, device.clone(), *baud, l.model, st.clone());
                tasks.push(tokio::task::spawn_blocking(move || links::serial(id, device, baud, model, rx, st)));
            }
        }
        senders.push(tx);
        states.push(st);
    }
    let shared = Arc::new(Mutex::new(Shared {
        core,
        links: senders,
        states: states.clone(),
        stopping: false,
        t0: Instant::now(),
        stamp: opts.stamp_frames,
        frame_pub: None,
        natnet: None,
        natnet_answered: false,
    }));
    let result = serve(&s, &keys, &scenario, &lab, shared.clone()).await;
    // Whatever ended the run: every robot stopped, the stop sent, the links closed.
    {
        let mut g = lock(&shared);
        g.stopping = true;
        g.core.shut_down();
        g.drive(None);
        g.links.clear();
    }
    for t in tasks {
        let _ = tokio::time::timeout(Duration::from_secs(2), t).await;
    }
    let sent: u64 = states.iter().map(|s| s.sent.load(std::sync::atomic::Ordering::Relaxed)).sum();
    let natnet = lock(&shared).natnet.clone();
    if let Some((sock, server)) = natnet {
        let _ = sock.send_to(&natnet::disconnect_request(), server).await;
    }
    let stats = {
        let g = lock(&shared);
        let stops = g.core.stops().clone();
        let batteries: Vec<String> = g
            .states
            .iter()
            .enumerate()
            .filter_map(|(r, st)| {
                let mv = st.battery_mv.load(std::sync::atomic::Ordering::Relaxed);
                (mv > 0).then(|| format!("{r}: {:.2} V", f64::from(mv) / 1000.0))
            })
            .collect();
        eprintln!(
            "bridge: {} motion-capture frames, {sent} robot packets, safety stops {stops:?}, batteries [{}]",
            g.core.mocap_frames(),
            batteries.join(", ")
        );
        g.core.stats(g.now())
    };
    let stats_pub = bus::publisher(&s, keys.sim_stats()).await?;
    result?;
    bus::put_async(&keys, &stats_pub, encode(&stats)).await?;
    Ok(stats)
}

async fn serve(
    s: &Session,
    keys: &Keys,
    scenario: &Scenario,
    lab: &Lab,
    shared: Arc<Mutex<Shared>>,
) -> Result<(), Error> {
    let wake = Arc::new(Notify::new());
    let (t, w, k) = (shared.clone(), wake.clone(), keys.clone());
    let _cmds = s
        .declare_subscriber(keys.all_cmds())
        .callback(move |sample| {
            if !bus::authentic(&k, &sample) {
                return;
            }
            let mut g = lock(&t);
            let now = g.now();
            if let Some(r) = g.core.on_command(sample.key_expr().as_str(), &sample.payload().to_bytes(), now) {
                g.drive(Some(r));
            }
            drop(g);
            w.notify_one();
        })
        .await?;
    let (t, w, k) = (shared.clone(), wake.clone(), keys.clone());
    let _acks = s
        .declare_subscriber(keys.tick())
        .callback(move |sample| {
            if !bus::authentic(&k, &sample) {
                return;
            }
            lock(&t).core.on_ack(sample.key_expr().as_str(), &sample.payload().to_bytes());
            w.notify_one();
        })
        .await?;
    let (t, w, k) = (shared.clone(), wake.clone(), keys.clone());
    let _summary = s
        .declare_subscriber(keys.summary())
        .callback(move |sample| {
            if !bus::authentic(&k, &sample) {
                return;
            }
            lock(&t).core.on_summary(sample.key_expr().as_str(), &sample.payload().to_bytes());
            w.notify_one();
        })
        .await?;
    // Liveliness, each Delete checked with the router ([`bus::Token::Refuted`]).
    let (t, w) = (shared.clone(), wake.clone());
    let _alive = bus::on_liveliness(s, keys, move |role, id, up| {
        let mut g = lock(&t);
        let now = g.now();
        g.core.on_alive(role, id, up, now);
        drop(g);
        w.notify_one();
    })
    .await?;
    // Real time: a frame a slow subscriber cannot take is dropped (the next one
    // supersedes it), never waited for: the safety loop must not stall behind it.
    let frame_pub =
        s.declare_publisher(keys.frame()).congestion_control(zenoh::qos::CongestionControl::Drop).express(true).await?;
    lock(&shared).frame_pub = Some(Arc::new(frame_pub));
    let mocap = tokio::spawn(mocap_client(lab.clone(), shared.clone(), wake.clone()));
    let _token = s.liveliness().declare_token(keys.alive("simulator", "0")).await?;
    let ctrl_c = super::stop_signal();
    tokio::pin!(ctrl_c);

    let started_up = Instant::now();
    let deadline = started_up + STARTUP_PATIENCE;
    let mut told = Instant::now();
    loop {
        let (ready, answered) = {
            let g = lock(&shared);
            (g.core.ready(), g.natnet_answered)
        };
        if !answered && started_up.elapsed() >= MOCAP_PATIENCE {
            return Err(format!(
                "the motion capture at {} has not answered in {:.0} s (no SERVERINFO, no frame): is Motive \
                 streaming (Broadcast Frame Data on), is mocap.server its address and command port, is \
                 mocap.local this host's address toward it, does a firewall drop UDP?",
                lab.mocap.server,
                MOCAP_PATIENCE.as_secs_f64()
            )
            .into());
        }
        match ready {
            Ok(()) => break,
            Err(missing) if Instant::now() >= deadline => return Err(format!("start-up: {missing}").into()),
            Err(missing) => tokio::select! {
                _ = async {}, if told.elapsed() >= Duration::from_secs(5) => {
                    eprintln!("bridge: waiting: {missing}");
                    told = Instant::now();
                }
                _ = wake.notified() => {}
                _ = tokio::time::sleep(Duration::from_millis(100)) => {}
                _ = &mut ctrl_c => return Err("stopped by Ctrl-C during start-up".into()),
            },
        }
        if mocap.is_finished() {
            return Err("the motion-capture client ended".into());
        }
    }
    {
        let mut g = lock(&shared);
        let now = g.now();
        g.core.start(now);
    }
    let limit = Duration::from_secs_f64(scenario.time.limit_s + 30.0);
    let started = Instant::now();
    let mut safety = tokio::time::interval(SAFETY_PERIOD);
    let frame_pub = lock(&shared).frame_pub.clone();
    loop {
        let due = {
            let g = lock(&shared);
            let now = g.now();
            g.core.next_frame_at().map_or(Duration::ZERO, |t| Duration::from_secs_f64((t - now).max(0.0)))
        };
        tokio::select! {
            _ = safety.tick() => {}
            _ = wake.notified() => {}
            _ = tokio::time::sleep(due) => {}
            _ = &mut ctrl_c => return Err("stopped by Ctrl-C".into()),
        }
        // A world frame when its tick is due: encoded under the lock, published after it
        // (a put never holds the safety loop).
        let out = {
            let mut g = lock(&shared);
            g.batteries();
            let now = g.now();
            let frame = match g.core.next_frame_at() {
                Some(t) if now >= t => g.core.frame(now),
                _ => None,
            };
            g.drive(None);
            if g.core.summary().is_some() {
                return Ok(());
            }
            if let Some(why) = g.core.lost(now) {
                return Err(why.into());
            }
            frame.map(|f| encode(&f))
        };
        if let (Some(bytes), Some(p)) = (out, &frame_pub) {
            let _ = bus::put_async(keys, p, bytes).await;
        }
        if started.elapsed() >= limit {
            return Err(format!("no summary from the coordinator after {:.0} s", limit.as_secs_f64()).into());
        }
        if mocap.is_finished() {
            return Err("the motion-capture client ended".into());
        }
    }
}

/// The NatNet client: connects, keeps alive, decodes frames into the core (the safety
/// loop publishes world frames at the tick).
async fn mocap_client(lab: Lab, shared: Arc<Mutex<Shared>>, wake: Arc<Notify>) -> Result<(), String> {
    let m = &lab.mocap;
    let cmd = UdpSocket::bind((m.local, 0)).await.map_err(|e| format!("NatNet socket on {}: {e}", m.local))?;
    let cmd = Arc::new(cmd);
    lock(&shared).natnet = Some((cmd.clone(), m.server));
    let data = match super::natnet_group_socket(m)? {
        Some(s) => {
            s.set_nonblocking(true).map_err(|e| format!("NatNet multicast: {e}"))?;
            Some(UdpSocket::from_std(s).map_err(|e| format!("NatNet multicast: {e}"))?)
        }
        None => None,
    };
    let client = Client::new(m.up_axis);
    let connect = natnet::connect_request();
    let keepalive = natnet::keepalive_request();
    let mut buf = vec![0u8; 65_536];
    let mut dbuf = vec![0u8; 65_536];
    let mut connected = false;
    let mut last_frame = Instant::now();
    let mut last_sent = Instant::now() - Duration::from_secs(10);
    let mut warned = false;
    let mut bad = super::RateLimitedLog::new("bridge: a NatNet datagram that is not a frame");
    loop {
        if lock(&shared).stopping {
            return Ok(());
        }
        if last_sent.elapsed() >= Duration::from_secs(1) {
            let msg =
                if connected && last_frame.elapsed() < Duration::from_secs(1) { &keepalive[..] } else { &connect[..] };
            let _ = cmd.send_to(msg, m.server).await;
            last_sent = Instant::now();
            if !connected && !warned && last_frame.elapsed() > Duration::from_secs(5) {
                tracing::warn!("no SERVERINFO from the motion capture at {} yet", m.server);
                warned = true;
            }
        }
        let got = tokio::select! {
            r = cmd.recv_from(&mut buf) => r.ok().map(|(n, _)| (n, false)),
            r = async { match &data { Some(d) => d.recv_from(&mut dbuf).await.ok().map(|(n, _)| n), None => std::future::pending().await } } => r.map(|n| (n, true)),
            _ = tokio::time::sleep(Duration::from_millis(200)) => None,
        };
        let Some((n, on_data)) = got else { continue };
        let d = if on_data { &dbuf[..n] } else { &buf[..n] };
        match Client::message_id(d) {
            Some(natnet::NAT_SERVERINFO) => {
                if let Some(info) = client.server_info(d) {
                    connected = true;
                    lock(&shared).natnet_answered = true;
                    if info.protocol_version.major != 4 || info.protocol_version.minor != 1 {
                        tracing::error!(
                            "the motion capture streams NatNet {:?}; the bridge decodes 4.1: set Motive's bitstream to 4.1",
                            info.protocol_version
                        );
                    }
                }
            }
            Some(natnet::NAT_FRAMEOFDATA) => match client.frame(d) {
                Ok(f) => {
                    last_frame = Instant::now();
                    connected = true;
                    let mut g = lock(&shared);
                    g.natnet_answered = true;
                    let now = g.now();
                    g.core.on_mocap(&f, now);
                    if !g.core.started() {
                        // Before the start nothing publishes frames: wake the start-up wait.
                        wake.notify_one();
                    }
                }
                Err(e) => {
                    bad.note(&e.to_string());
                    lock(&shared).core.on_bad_mocap();
                }
            },
            _ => {}
        }
        if connected && last_frame.elapsed() > Duration::from_secs(1) {
            connected = false;
        }
    }
}
