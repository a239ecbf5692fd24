//! The `simulator` role's Zenoh shell: subscribes, feeds [`simulator::Simulator`],
//! publishes its frames and its end-of-run report. The run's rules live in the core; the
//! shell keeps the pacing (the lockstep's wait, the real-time tick) and the bound on a
//! run without a summary.
//!
//! Commands are taken in the subscribers' callbacks; the main loop is woken once per
//! tick, when the lockstep gate opens, not once per message. The plant steps under the
//! shared lock (0.3 ms for 20 robots): callbacks wait that long at most, which no
//! transport notices (what closed sessions was a callback blocked for seconds).

use super::{Clock, STARTUP_PATIENCE};
use crate::bus::{self, Error};
use protocol::keys::Keys;
use protocol::{encode, Scenario, SimStats};
use simulator::lockstep::Gate;
use simulator::Simulator;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::Notify;
use zenoh::Session;

/// How long the simulator goes on waiting for a summary once the coordinator went.
const LOSS_GRACE: Duration = Duration::from_secs(1);

/// The core and the shell's clock origin, shared with the callbacks.
struct Shared {
    sim: Simulator,
    started: Instant,
}

impl Shared {
    fn now(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }
}

/// Runs the plant until the coordinator's summary; publishes and returns timing figures.
pub async fn run(s: Session, keys: Keys, scenario: Scenario, clock: Clock) -> Result<SimStats, Error> {
    let shared =
        Arc::new(Mutex::new(Shared { sim: Simulator::new(&scenario, keys.clone(), clock), started: Instant::now() }));
    let wake = Arc::new(Notify::new());
    let sub = |key: String, f: fn(&mut Shared, &str, &[u8]) -> bool| {
        let (t, w, k) = (shared.clone(), wake.clone(), keys.clone());
        let s = &s;
        async move {
            s.declare_subscriber(key)
                .callback(move |sample| {
                    if !bus::authentic(&k, &sample) {
                        return;
                    }
                    let go = t.lock().map(|mut g| f(&mut g, sample.key_expr().as_str(), &sample.payload().to_bytes()));
                    if go.unwrap_or(true) {
                        w.notify_one();
                    }
                })
                .await
        }
    };
    let _cmds = sub(keys.all_cmds(), |g, k, b| {
        let now = g.now();
        g.sim.on_command(k, b, now)
    })
    .await?;
    let _acks = sub(keys.tick(), |g, k, b| g.sim.on_ack(k, b)).await?;
    let _summary = sub(keys.summary(), |g, k, b| g.sim.on_summary(k, b)).await?;
    // Liveliness, each Delete checked with the router ([`bus::Token::Refuted`]).
    let (t, w) = (shared.clone(), wake.clone());
    let _alive = bus::on_liveliness(&s, &keys, move |role, id, up| {
        if let Ok(mut g) = t.lock() {
            g.sim.on_alive(role, id, up);
        }
        w.notify_one();
    })
    .await?;
    let frame_pub = bus::publisher(&s, keys.frame()).await?;
    let stats_pub = bus::publisher(&s, keys.sim_stats()).await?;
    let _token = s.liveliness().declare_token(keys.alive("simulator", "0")).await?;

    // Start-up: every agent and the coordinator live, and tick 0 acknowledged.
    let deadline = tokio::time::Instant::now() + STARTUP_PATIENCE;
    loop {
        let ready = shared.lock().map_err(|_| "poisoned")?.sim.ready();
        match ready {
            Ok(()) => break,
            Err(missing) => {
                if tokio::time::timeout_at(deadline, wake.notified()).await.is_err() {
                    return Err(format!("start-up: {missing}").into());
                }
            }
        }
    }

    let tick_len = Duration::from_secs_f64(scenario.time.tick_s);
    let max_ticks = scenario.time.max_ticks() + 100;
    let timeout = Duration::from_secs_f64(scenario.time.lockstep_timeout_s);
    let mut rtt = Vec::with_capacity(max_ticks.min(1 << 20) as usize);
    let mut step_ms = Vec::with_capacity(rtt.capacity());
    let t0 = Instant::now();
    let mut lost_since: Option<Instant> = None;
    loop {
        // A restart by the crash schedule: the fresh agent is waited for before the
        // frame it answers first goes out.
        let restart_deadline = tokio::time::Instant::now() + STARTUP_PATIENCE;
        loop {
            let awaiting = shared.lock().map_err(|_| "poisoned")?.sim.awaiting();
            if awaiting.is_empty() || clock == Clock::Realtime {
                break;
            }
            if tokio::time::timeout_at(restart_deadline, wake.notified()).await.is_err() {
                tracing::warn!("agents {awaiting:?} did not restart as scheduled; their robots hold still");
                break;
            }
        }
        let (k, frame) = {
            let mut g = shared.lock().map_err(|_| "poisoned")?;
            let now = g.now();
            (g.sim.tick(), g.sim.frame(now))
        };
        bus::put_async(&keys, &frame_pub, encode(&frame)).await?;
        match clock {
            Clock::Lockstep => loop {
                {
                    let mut g = shared.lock().map_err(|_| "poisoned")?;
                    let now = g.now();
                    if g.sim.summary().is_some() {
                        break;
                    }
                    if let Some(why) = g.sim.lost() {
                        // The summary may be a moment behind the coordinator's token.
                        if lost_since.get_or_insert_with(Instant::now).elapsed() >= LOSS_GRACE {
                            return Err(why.into());
                        }
                    }
                    if let Gate::Step { .. } = g.sim.gate(now) {
                        if let Some(r) = g.sim.apply(now) {
                            rtt.push(r * 1e3);
                        }
                        break;
                    }
                }
                let _ = tokio::time::timeout(timeout, wake.notified()).await;
            },
            Clock::Realtime => {
                tokio::time::sleep_until((t0 + tick_len * (k as u32 + 1)).into()).await;
                let mut g = shared.lock().map_err(|_| "poisoned")?;
                if let Some(why) = g.sim.lost() {
                    if lost_since.get_or_insert_with(Instant::now).elapsed() >= LOSS_GRACE {
                        return Err(why.into());
                    }
                }
                let now = g.now();
                g.sim.apply(now);
            }
        }
        let mut g = shared.lock().map_err(|_| "poisoned")?;
        if g.sim.summary().is_some() {
            break;
        }
        if k >= max_ticks {
            return Err(format!("no summary from the coordinator after {k} ticks").into());
        }
        let s0 = Instant::now();
        g.sim.step();
        step_ms.push(s0.elapsed().as_secs_f64() * 1e3);
    }
    let stats = shared.lock().map_err(|_| "poisoned")?.sim.stats(t0.elapsed().as_secs_f64(), &mut rtt, &mut step_ms);
    bus::put_async(&keys, &stats_pub, encode(&stats)).await?;
    Ok(stats)
}
