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
