//! The bridge's robot links: each robot's newest wheel command goes out over its link,
//! at once when it changes and at least every [`RESEND`] (so a robot that missed a
//! packet, or one just reconnected, gets it again); never faster than one packet per
//! [`MIN_GAP`] (the e-puck2's WiFi task runs every 10 ms). A link that drops is
//! reopened every [`RETRY`] until the bridge ends. When the bridge drops its sender the
//! link sends the last command (the bridge's stop) and closes.
//!
//! - e-puck2 over WiFi: TCP to the robot's port, the 21-byte command packet; a reader
//!   drains every reply (sensor packets, images, acknowledgements): the firmware keeps
//!   streaming answers to the last command, so replies are not counted one per command.
//! - e-puck / e-puck2 over a serial device (a bound rfcomm tty, USB): one advanced
//!   sercom exchange per packet (set speed, read encoders or every sensor).

use bridge::epuck2::{self, Command};
use bridge::lab::Model;
use bridge::sercom;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicI32, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::watch;

pub const RESEND: Duration = Duration::from_millis(100);
pub const MIN_GAP: Duration = Duration::from_millis(10);
pub const RETRY: Duration = Duration::from_millis(500);
/// A link sends zero speeds on its own when the bridge's core has not confirmed the
/// command for this long (the core's safety loop stalled: a blocked transport, a bug).
pub const DEADLINE: Duration = Duration::from_millis(300);
/// A WiFi robot that has sent nothing for this long, while being commanded, is
/// reconnected (a wedged firmware or a half-open connection takes writes silently).
pub const SILENT_ROBOT: Duration = Duration::from_secs(1);
/// How long the final stop waits for the robot's acknowledgement.
pub const STOP_ACK: Duration = Duration::from_millis(300);

/// Milliseconds since this process's first call.
pub fn now_ms() -> u64 {
    static ORIGIN: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    ORIGIN.get_or_init(Instant::now).elapsed().as_millis() as u64
}

/// What a link has seen, shared with the bridge.
#[derive(Debug, Default)]
pub struct LinkState {
    pub sent: AtomicU64,
    pub sensor_packets: AtomicU64,
    pub acks: AtomicU64,
    pub connects: AtomicU64,
    pub left_steps: AtomicI32,
    pub right_steps: AtomicI32,
    /// The bridge's core vouches for the current command until then ([`now_ms`]).
    pub fresh_until_ms: AtomicU64,
    /// When the robot last sent anything ([`now_ms`]).
    pub last_rx_ms: AtomicU64,
    /// The newest battery reading, mV, and whether the bridge has taken it.
    pub battery_mv: std::sync::atomic::AtomicU32,
    pub battery_new: std::sync::atomic::AtomicBool,
}

impl LinkState {
    /// A new battery reading (V), if one came since the last call.
    pub fn take_battery(&self) -> Option<f64> {
        self.battery_new
            .swap(false, Ordering::Relaxed)
            .then(|| f64::from(self.battery_mv.load(Ordering::Relaxed)) / 1000.0)
    }

    fn set_battery(&self, volts: f64) {
        self.battery_mv.store((volts * 1000.0).round().clamp(0.0, 10_000.0) as u32, Ordering::Relaxed);
        self.battery_new.store(true, Ordering::Relaxed);
    }

    /// The command to send now: the bridge's, or zero speeds once it is stale.
    fn guarded(&self, c: Command) -> Command {
        if now_ms() > self.fresh_until_ms.load(Ordering::Relaxed) {
            Command { left_steps_s: 0, right_steps_s: 0, ..c }
        } else {
            c
        }
    }
}

/// Drives one e-puck2 over WiFi until `rx`'s sender is dropped.
pub async fn wifi(robot: u32, addr: SocketAddr, mut rx: watch::Receiver<Command>, state: Arc<LinkState>) {
    loop {
        let sock = match tokio::time::timeout(Duration::from_secs(1), tokio::net::TcpStream::connect(addr)).await {
            Ok(Ok(s)) => s,
            other => {
                tracing::warn!("robot {robot} at {addr}: cannot connect ({other:?}); retrying");
                if closed_within(&mut rx, RETRY).await {
                    return;
                }
                continue;
            }
        };
        state.connects.fetch_add(1, Ordering::Relaxed);
        state.last_rx_ms.store(now_ms(), Ordering::Relaxed);
        let _ = sock.set_nodelay(true);
        let (mut rd, mut wr) = sock.into_split();
        let st = state.clone();
        let reader = tokio::spawn(async move {
            let mut id = [0u8; 1];
            let mut sensors = vec![0u8; epuck2::SENSORS_LEN];
            let mut image = vec![0u8; epuck2::IMAGE_LEN];
            loop {
                if rd.read_exact(&mut id).await.is_err() {
                    return;
                }
                st.last_rx_ms.store(now_ms(), Ordering::Relaxed);
                let ok = match id[0] {
                    epuck2::SENSORS_ID => {
                        let r = rd.read_exact(&mut sensors).await.is_ok();
                        if let Ok(s) = epuck2::Sensors::decode(&sensors) {
                            st.sensor_packets.fetch_add(1, Ordering::Relaxed);
                            st.left_steps.store(s.left_steps.into(), Ordering::Relaxed);
                            st.right_steps.store(s.right_steps.into(), Ordering::Relaxed);
                            st.set_battery(s.battery_v());
                        }
                        r
                    }
                    epuck2::IMAGE_ID => rd.read_exact(&mut image).await.is_ok(),
                    epuck2::ACK_ID => {
                        st.acks.fetch_add(1, Ordering::Relaxed);
                        true
                    }
                    other => {
                        tracing::warn!("robot {robot}: unknown reply id {other:#04x}; reconnecting");
                        false
                    }
                };
                if !ok {
                    return;
                }
            }
        });
        let mut last_write = Instant::now() - MIN_GAP;
        let ended = loop {
            let closing = tokio::select! {
                r = rx.changed() => r.is_err(),
                _ = tokio::time::sleep(RESEND) => false,
            };
            let gap = MIN_GAP.saturating_sub(last_write.elapsed());
            if !gap.is_zero() && !closing {
                tokio::time::sleep(gap).await;
            }
            let c = *rx.borrow_and_update();
            // The final command is the bridge's stop, whatever the deadline says.
            let c = if closing { c } else { state.guarded(c) };
            let acks = state.acks.load(Ordering::Relaxed);
            if wr.write_all(&c.encode()).await.is_err() || reader.is_finished() {
                break false;
            }
            state.sent.fetch_add(1, Ordering::Relaxed);
            last_write = Instant::now();
            if closing {
                // Wait for the robot's acknowledgement of the stop before closing, so the
                // close does not reset the connection with the stop still unsent.
                let t0 = Instant::now();
                while state.acks.load(Ordering::Relaxed) == acks && t0.elapsed() < STOP_ACK && !reader.is_finished() {
                    tokio::time::sleep(Duration::from_millis(5)).await;
                }
                break true;
            }
            if now_ms().saturating_sub(state.last_rx_ms.load(Ordering::Relaxed)) > SILENT_ROBOT.as_millis() as u64 {
                tracing::warn!("robot {robot} at {addr}: no reply for {SILENT_ROBOT:?}; reconnecting");
                break false;
            }
        };
        let _ = wr.shutdown().await;
        reader.abort();
        if ended {
            return;
        }
        tracing::warn!("robot {robot} at {addr}: link lost; reconnecting");
        if closed_within(&mut rx, RETRY).await {
            return;
        }
    }
}

/// Waits `d`; true when the sender went meanwhile (the bridge is done).
async fn closed_within(rx: &mut watch::Receiver<Command>, d: Duration) -> bool {
    tokio::time::sleep(d).await;
    rx.has_changed().is_err()
}

/// Drives one robot over a serial device until `rx`'s sender is dropped; blocking
/// (the `serialport` crate), so it runs on a thread of its own.
pub fn serial(
    robot: u32,
    device: String,
    baud: u32,
    model: Model,
    rx: watch::Receiver<Command>,
    state: Arc<LinkState>,
) {
    use std::io::{Read, Write};
    let mut rx = rx;
    loop {
        let port = serialport::new(&device, baud).timeout(Duration::from_millis(500)).open();
        let mut port = match port {
            Ok(p) => p,
            Err(e) => {
                tracing::warn!("robot {robot} on {device}: {e}; retrying");
                std::thread::sleep(RETRY);
                if rx.has_changed().is_err() {
                    return;
                }
                continue;
            }
        };
        state.connects.fetch_add(1, Ordering::Relaxed);
        // As GCtronic's drivers do: end any half-typed ASCII line, drop its answer.
        let _ = port.write_all(b"\r");
        std::thread::sleep(Duration::from_millis(50));
        let _ = port.clear(serialport::ClearBuffer::Input);
        let mut reply = vec![0u8; sercom::reply_len(model)];
        let mut last = Instant::now() - RESEND;
        loop {
            let closing = rx.has_changed().is_err();
            let changed = rx.has_changed().unwrap_or(false);
            if !(closing || changed || last.elapsed() >= RESEND) {
                std::thread::sleep(Duration::from_millis(2));
                continue;
            }
            let c = *rx.borrow_and_update();
            let c = if closing { c } else { state.guarded(c) };
            let ok = port
                .write_all(&sercom::exchange(model, c.left_steps_s, c.right_steps_s))
                .and_then(|_| port.read_exact(&mut reply));
            if let Err(e) = ok {
                tracing::warn!("robot {robot} on {device}: {e}; reopening");
                break;
            }
            state.sent.fetch_add(1, Ordering::Relaxed);
            if let Some([l, r]) = sercom::encoders(model, &reply) {
                state.sensor_packets.fetch_add(1, Ordering::Relaxed);
                state.left_steps.store(l.into(), Ordering::Relaxed);
                state.right_steps.store(r.into(), Ordering::Relaxed);
            }
            last = Instant::now();
            if closing {
                return;
            }
            std::thread::sleep(MIN_GAP);
        }
        std::thread::sleep(RETRY);
        if rx.has_changed().is_err() {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_the_core_stopped_vouching_for_goes_out_as_zero_speeds() {
        let st = LinkState::default();
        let c = Command { left_steps_s: 300, right_steps_s: -300, ..Command::default() };
        st.fresh_until_ms.store(now_ms() + 10_000, Ordering::Relaxed);
        assert_eq!(st.guarded(c), c);
        // The core's safety loop stalled: its deadline passed.
        st.fresh_until_ms.store(0, Ordering::Relaxed);
        std::thread::sleep(Duration::from_millis(2));
        let g = st.guarded(c);
        assert_eq!((g.left_steps_s, g.right_steps_s, g.request), (0, 0, c.request));
    }
}
