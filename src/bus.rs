//! Zenoh plumbing shared by the role shells: sessions, publishers, and subscribers that
//! forward raw payloads into one channel per role.

use crate::session::{self, BusOptions};
use std::time::Duration;
use tokio::sync::mpsc::UnboundedSender;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::Session;

pub type Error = Box<dyn std::error::Error + Send + Sync>;

pub async fn client(opts: &BusOptions) -> Result<Session, Error> {
    Ok(session::open(session::client_config(opts)?).await?)
}

pub async fn router(opts: &BusOptions) -> Result<Session, Error> {
    Ok(session::open(session::router_config(opts)?).await?)
}

/// A publisher for lockstep traffic: reliable, never dropped. Not `express`: Zenoh then
/// batches messages only when a link is backed up (adaptive batching, no delay on an idle
/// link), and in a 20-robot run, where twenty commands reach the router within a
/// fraction of a millisecond, that saves a write and a wake-up per message.
pub async fn publisher(s: &Session, key: String) -> Result<zenoh::pubsub::Publisher<'static>, Error> {
    s.declare_publisher(key).congestion_control(CongestionControl::Block).await
}

/// Forwards every sample on `key` as `(key, payload)` into `tx`.
pub async fn forward<T: Send + 'static>(
    s: &Session,
    key: String,
    tx: UnboundedSender<T>,
    wrap: fn(String, Vec<u8>) -> T,
) -> Result<zenoh::pubsub::Subscriber<()>, Error> {
    s.declare_subscriber(key)
        .callback(move |sample| {
            let _ = tx.send(wrap(sample.key_expr().as_str().to_string(), sample.payload().to_bytes().into_owned()));
        })
        .await
}

/// Forwards liveliness changes under `key` as `(key, alive)`, including tokens already up.
pub async fn forward_liveliness<T: Send + 'static>(
    s: &Session,
    key: String,
    tx: UnboundedSender<T>,
    wrap: fn(String, bool) -> T,
) -> Result<zenoh::pubsub::Subscriber<()>, Error> {
    s.liveliness()
        .declare_subscriber(key)
        .history(true)
        .callback(move |sample| {
            let _ = tx.send(wrap(sample.key_expr().as_str().to_string(), sample.kind() == SampleKind::Put));
        })
        .await
}

/// Calls `f` on the shared state with every sample on `key`, on the receiving thread.
pub async fn dispatch<T: Send + 'static>(
    s: &Session,
    key: String,
    state: std::sync::Arc<std::sync::Mutex<T>>,
    f: fn(&mut T, &str, &[u8]),
) -> Result<zenoh::pubsub::Subscriber<()>, Error> {
    s.declare_subscriber(key)
        .callback(move |sample| {
            if let Ok(mut g) = state.lock() {
                f(&mut g, sample.key_expr().as_str(), &sample.payload().to_bytes());
            }
        })
        .await
}

/// Asks the run's coordinator for the scenario, retrying until `patience` runs out.
pub async fn fetch_scenario(s: &Session, key: &str, patience: Duration) -> Result<protocol::Scenario, Error> {
    let deadline = tokio::time::Instant::now() + patience;
    loop {
        let replies = s.get(key).timeout(Duration::from_secs(2)).await?;
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(sample) = reply.result() {
                let bytes = sample.payload().to_bytes();
                return serde_json::from_slice(&bytes)
                    .map_err(|e| format!("scenario from {key} does not decode: {e}").into());
            }
        }
        if tokio::time::Instant::now() > deadline {
            return Err(format!("no coordinator answered {key} within {patience:?}").into());
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}
