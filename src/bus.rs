//! Zenoh plumbing shared by the role shells: sessions, publishers, and subscribers that
//! forward raw payloads into one channel per role.
//!
//! What a role may trust (DESIGN.md §5) is decided here, before any core sees a message:
//! in a run with a key ([`protocol::auth`]) every put and reply carries its tag and a
//! message without the right one is dropped ([`FORGED`]); a liveliness token's going
//! counts only when the router no longer holds the token ([`Token::Refuted`]).

use crate::session::{self, BusOptions};
use protocol::keys::Keys;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tokio::sync::mpsc::UnboundedSender;
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

pub type Error = Box<dyn std::error::Error + Send + Sync>;

/// Messages this process dropped for want of the run's tag (a keyed run's forgeries).
pub static FORGED: AtomicU64 = AtomicU64::new(0);

/// Counts a dropped forgery; logs the first ten and then each time the count doubles.
fn forged(key: &str) {
    let n = FORGED.fetch_add(1, Ordering::Relaxed) + 1;
    if n <= 10 || n.is_power_of_two() {
        tracing::warn!(key, forged_total = n, "dropped a message without the run's tag (forged)");
    }
}

/// A role's session with its router; while nothing listens there yet, it waits for it
/// up to [`session::ROUTER_PATIENCE`] (a refused certificate fails at once).
pub async fn client(opts: &BusOptions) -> Result<Session, Error> {
    let config = session::client_config(opts)?;
    let deadline = tokio::time::Instant::now() + session::ROUTER_PATIENCE;
    let endpoints = match opts.endpoints.is_empty() {
        true => vec![session::DEFAULT_ENDPOINT.to_string()],
        false => opts.endpoints.clone(),
    };
    // Opened first (the usual case: the router is up); only a failure probes the
    // router's port. A port that answers gets one more try (the router may have come up
    // between the two); a second failure with the port up is a refusal.
    let mut said = false;
    let mut up_before = false;
    loop {
        let e = match session::open(config.clone()).await {
            Ok(s) => return Ok(s),
            Err(e) => e,
        };
        let up = !session::router_not_up(&endpoints).await;
        if (up && up_before) || tokio::time::Instant::now() >= deadline {
            return Err(e.into());
        }
        up_before = up;
        if !up {
            if !said {
                tracing::info!("waiting for the router at {endpoints:?}");
                said = true;
            }
            tokio::time::sleep(std::time::Duration::from_millis(500)).await;
        }
    }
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

/// The tag of `bytes` on `key` as an attachment, in a keyed run.
fn attachment(keys: &Keys, key: &str, bytes: &[u8]) -> Option<zenoh::bytes::ZBytes> {
    keys.tag(key, bytes).map(|t| zenoh::bytes::ZBytes::from(t.to_vec()))
}

/// Publishes `bytes` on `p`, tagged in a keyed run; blocks while the link is backed up.
pub fn put(keys: &Keys, p: &zenoh::pubsub::Publisher<'static>, bytes: Vec<u8>) -> zenoh::Result<()> {
    let tag = attachment(keys, p.key_expr().as_str(), &bytes);
    p.put(bytes).attachment(tag).wait()
}

/// [`put`], awaited.
pub async fn put_async(keys: &Keys, p: &zenoh::pubsub::Publisher<'static>, bytes: Vec<u8>) -> zenoh::Result<()> {
    let tag = attachment(keys, p.key_expr().as_str(), &bytes);
    p.put(bytes).attachment(tag).await
}

/// Answers query `q` with `bytes`, tagged in a keyed run.
pub fn reply(keys: &Keys, q: &zenoh::query::Query, bytes: Vec<u8>) -> zenoh::Result<()> {
    let tag = attachment(keys, q.key_expr().as_str(), &bytes);
    q.reply(q.key_expr().clone(), bytes).attachment(tag).wait()
}

/// Whether `sample` may be acted on ([`Keys::authentic`]); a forgery is counted.
pub fn authentic(keys: &Keys, sample: &Sample) -> bool {
    let key = sample.key_expr().as_str();
    if !keys.keyed() {
        return true;
    }
    let tag = sample.attachment().map(|a| a.to_bytes());
    let ok = keys.authentic(key, &sample.payload().to_bytes(), tag.as_deref());
    if !ok {
        forged(key);
    }
    ok
}

/// Forwards every sample on `key` as `(key, payload, authentic)` into `tx`: the
/// recorder keeps the forgeries' count and names them in the run's verdict.
pub async fn forward<T: Send + 'static>(
    s: &Session,
    keys: &Keys,
    key: String,
    tx: UnboundedSender<T>,
    wrap: fn(String, Vec<u8>, bool) -> T,
) -> Result<zenoh::pubsub::Subscriber<()>, Error> {
    let keys = keys.clone();
    s.declare_subscriber(key)
        .callback(move |sample| {
            let ok = authentic(&keys, &sample);
            let _ = tx.send(wrap(sample.key_expr().as_str().to_string(), sample.payload().to_bytes().into_owned(), ok));
        })
        .await
}

/// A liveliness change, as a role may act on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Token {
    Up,
    /// Gone, and the router holds no token of that key.
    Down,
    /// A Delete that the router refutes: a token of that key is still held (a stranger
    /// declared and undeclared one, or the holder came back at once).
    Refuted,
}

/// How long a role asks the router whether a token that went is still held.
const CONFIRM: Duration = Duration::from_millis(1000);

/// Whether the router holds a liveliness token on `key`.
pub async fn token_held(s: &Session, key: &str) -> bool {
    let Ok(replies) = s.liveliness().get(key).timeout(CONFIRM).await else { return false };
    while let Ok(r) = replies.recv_async().await {
        if r.result().is_ok() {
            return true;
        }
    }
    false
}

/// Forwards liveliness changes under `key` as `(key, change)`, including tokens already
/// up, in order. Each Delete is checked with the router first ([`Token::Refuted`]), so
/// a stranger's undeclared copy of a role's token does not end the run.
pub async fn forward_liveliness<T: Send + 'static>(
    s: &Session,
    key: String,
    tx: UnboundedSender<T>,
    wrap: fn(String, Token) -> T,
) -> Result<zenoh::pubsub::Subscriber<()>, Error> {
    let (raw_tx, mut raw) = tokio::sync::mpsc::unbounded_channel::<(String, bool)>();
    let session = s.clone();
    tokio::spawn(async move {
        while let Some((k, up)) = raw.recv().await {
            let change = match up {
                true => Token::Up,
                false if token_held(&session, &k).await => Token::Refuted,
                false => Token::Down,
            };
            if tx.send(wrap(k, change)).is_err() {
                break;
            }
        }
    });
    s.liveliness()
        .declare_subscriber(key)
        .history(true)
        .callback(move |sample| {
            let _ = raw_tx.send((sample.key_expr().as_str().to_string(), sample.kind() == SampleKind::Put));
        })
        .await
}

/// Calls `f(role, id, up)` on every change of the run's liveliness tokens, in order,
/// a Delete the router refutes left out; for as long as the returned guards live.
pub async fn on_liveliness(
    s: &Session,
    keys: &Keys,
    mut f: impl FnMut(&str, &str, bool) + Send + 'static,
) -> Result<(zenoh::pubsub::Subscriber<()>, crate::roles::AbortOnDrop), Error> {
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let sub = forward_liveliness(s, keys.all_alive(), tx, |k, t| (k, t)).await?;
    let k = keys.clone();
    let apply = tokio::spawn(async move {
        while let Some((key, token)) = rx.recv().await {
            if let (Some((role, id)), false) = (k.parse_alive(&key), token == Token::Refuted) {
                f(role, id, token == Token::Up);
            }
        }
    });
    Ok((sub, crate::roles::AbortOnDrop(apply)))
}

/// Calls `f` on the shared state with every authentic sample on `key`, on the receiving
/// thread.
pub async fn dispatch<T: Send + 'static>(
    s: &Session,
    keys: &Keys,
    key: String,
    state: std::sync::Arc<std::sync::Mutex<T>>,
    f: fn(&mut T, &str, &[u8]),
) -> Result<zenoh::pubsub::Subscriber<()>, Error> {
    let keys = keys.clone();
    s.declare_subscriber(key)
        .callback(move |sample| {
            if !authentic(&keys, &sample) {
                return;
            }
            if let Ok(mut g) = state.lock() {
                f(&mut g, sample.key_expr().as_str(), &sample.payload().to_bytes());
            }
        })
        .await
}

/// The first authentic reply to a query on `key`, waiting at most `timeout`.
pub async fn get_authentic(s: &Session, keys: &Keys, key: &str, timeout: Duration) -> Result<Option<Vec<u8>>, Error> {
    let replies = s.get(key).timeout(timeout).await?;
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            if authentic(keys, sample) {
                return Ok(Some(sample.payload().to_bytes().into_owned()));
            }
        }
    }
    Ok(None)
}

/// Asks the run's coordinator for the scenario, retrying until `patience` runs out.
pub async fn fetch_scenario(s: &Session, keys: &Keys, patience: Duration) -> Result<protocol::Scenario, Error> {
    let key = keys.scenario();
    let deadline = tokio::time::Instant::now() + patience;
    loop {
        if let Some(bytes) = get_authentic(s, keys, &key, Duration::from_secs(2)).await? {
            if bytes.len() > protocol::keys::max_payload(&key) {
                return Err(
                    format!("the scenario from {key} is larger than any scenario ({} bytes)", bytes.len()).into()
                );
            }
            return serde_json::from_slice(&bytes)
                .map_err(|e| format!("scenario from {key} does not decode: {e}").into());
        }
        if tokio::time::Instant::now() > deadline {
            return Err(format!("no coordinator answered {key} within {patience:?}").into());
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}
