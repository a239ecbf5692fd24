//! The thin shells: each role's pure logic driven by Zenoh messages.

pub mod agent_node;
pub mod bridge_node;
pub mod coordinator_node;
pub mod direct;
pub mod guardian;
pub mod links;
pub mod simulator_node;
pub mod virtual_lab_node;

pub use protocol::Clock;

/// How long roles wait for each other at start-up.
pub const STARTUP_PATIENCE: std::time::Duration = std::time::Duration::from_secs(60);

/// Resolves on Ctrl-C (SIGINT), SIGTERM or SIGHUP (a lost terminal): what the bridge and
/// the virtual lab stop on.
pub async fn stop_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match (signal(SignalKind::terminate()), signal(SignalKind::hangup())) {
            (Ok(mut term), Ok(mut hup)) => tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
                _ = hup.recv() => {}
            },
            _ => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// Calls `f` once on [`stop_signal`], until the returned guard is dropped: how the
/// launcher, `record` and a campaign hear Ctrl-C.
pub fn on_stop_signal(f: impl FnOnce() + Send + 'static) -> StopGuard {
    StopGuard(tokio::spawn(async move {
        stop_signal().await;
        f();
    }))
}

/// Aborts its task when dropped (a role's helper task ends with the role).
pub struct AbortOnDrop(pub tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Stops listening for [`stop_signal`] when dropped.
pub struct StopGuard(tokio::task::JoinHandle<()>);

impl Drop for StopGuard {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// A warning for bad input that may come at a high rate (a foreign NatNet sender, a
/// garbled link): the first one logged with its reason, then at most one line every
/// [`RateLimitedLog::EVERY`] with how many came meanwhile. Counting stays with the core.
pub struct RateLimitedLog {
    what: &'static str,
    last: Option<std::time::Instant>,
    since: u64,
}

impl RateLimitedLog {
    pub const EVERY: std::time::Duration = std::time::Duration::from_secs(5);

    pub fn new(what: &'static str) -> Self {
        Self { what, last: None, since: 0 }
    }

    /// One more bad input, and why.
    pub fn note(&mut self, why: &str) {
        self.since += 1;
        if self.last.is_none_or(|t| t.elapsed() >= Self::EVERY) {
            tracing::warn!("{} ({} since the last report): {why}", self.what, self.since);
            self.last = Some(std::time::Instant::now());
            self.since = 0;
        }
    }
}

/// The socket a NatNet client reads a multicast stream on (`mocap.multicast`), joined to
/// the group on `mocap.local`'s interface; `None` for a unicast lab (frames come on the
/// command socket). Bound to the group's port on every address with SO_REUSEADDR, so
/// that other NatNet clients on the host (Motive's own PC) can share it. Blocking; the
/// bridge makes it non-blocking for tokio, `lab check` reads it with a timeout.
pub fn natnet_group_socket(m: &bridge::lab::MocapSpec) -> Result<Option<std::net::UdpSocket>, String> {
    let g = match m.multicast {
        Some(std::net::SocketAddr::V4(g)) => g,
        Some(g) => return Err(format!("NatNet multicast {g}: IPv4 groups only")),
        None => return Ok(None),
    };
    let bind = || -> std::io::Result<std::net::UdpSocket> {
        let sock = socket2::Socket::new(socket2::Domain::IPV4, socket2::Type::DGRAM, Some(socket2::Protocol::UDP))?;
        sock.set_reuse_address(true)?;
        sock.bind(&std::net::SocketAddr::from(([0, 0, 0, 0], g.port())).into())?;
        Ok(sock.into())
    };
    let s = bind().map_err(|e| format!("NatNet multicast {g}: {e}"))?;
    let iface = match m.local {
        std::net::IpAddr::V4(ip) => ip,
        _ => std::net::Ipv4Addr::UNSPECIFIED,
    };
    s.join_multicast_v4(g.ip(), &iface).map_err(|e| format!("joining {g}: {e}"))?;
    Ok(Some(s))
}
