//! Zenoh session set-up (DESIGN.md §4): one router, every role a client of it,
//! multicast scouting off, endpoints explicit. A Zenoh config file can be passed
//! through for lab set-ups (TLS, ACL); the explicit endpoints are applied on top.

use std::path::Path;

/// The default router endpoint on loopback.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Zenoh's runtimes in a role process (and the launcher of a multi-process run): every
/// Zenoh task (receiving, sending, accepting, the session's own work) on one worker thread. A role answers each message
/// in the subscriber's callback and publishes from there; with sending on the same thread
/// the send task runs right after the callback returns instead of waking a thread of its
/// own, and a router forwards what it reads without waking another. With twenty role
/// processes on two cores those wake-ups were most of what a tick cost (docs/performance.md).
/// What it costs: a `put` that finds a link's send queue full waits for the send task,
/// which now runs on the waiting thread, so it waits out Zenoh's `wait_before_close` (5 s)
/// and the link is closed: a consumer that stops reading is dropped after a 5 s stall of
/// its process (for the router, of the run) where before only its link stalled. A run's
/// messages are far below a queue's 16 batches of 64 KB per tick, so this takes a process
/// that has stopped reading. Work that may take seconds goes to a thread of its own (the
/// agent's slow steps), so that a callback does not hold the thread past Zenoh's lease.
pub const ZENOH_RUNTIME: &str =
    "(rx: (worker_threads: 1), tx: (handover: rx), app: (handover: rx), acc: (handover: rx), net: (handover: rx))";

/// Gives this process [`ZENOH_RUNTIME`] unless the `ZENOH_RUNTIME` variable is set already
/// (the user's choice wins; role processes inherit it). Only for `main`, before any thread
/// starts: Zenoh reads the variable when it first starts its runtimes, and setting the
/// environment beside other threads is unsound.
pub fn use_one_zenoh_thread() {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        std::env::set_var("ZENOH_RUNTIME", ZENOH_RUNTIME);
    }
}

/// Where and how a process joins the bus.
#[derive(Debug, Clone, Default)]
pub struct BusOptions {
    /// Endpoints: listened on by a router, connected to by a client.
    pub endpoints: Vec<String>,
    /// A Zenoh JSON5 config file to start from.
    pub config_file: Option<std::path::PathBuf>,
}

impl BusOptions {
    pub fn loopback(endpoint: &str) -> Self {
        Self { endpoints: vec![endpoint.to_string()], config_file: None }
    }
}

fn base(opts: &BusOptions) -> Result<zenoh::Config, String> {
    let mut c = match &opts.config_file {
        Some(p) => load(p)?,
        None => zenoh::Config::default(),
    };
    set(&mut c, "scouting/multicast/enabled", "false")?;
    // A run is a closed system of one router and its clients: no gossip scouting.
    set(&mut c, "scouting/gossip/enabled", "false")?;
    Ok(c)
}

/// Checks that a Zenoh config file reads and parses (before anything starts with it).
pub fn check_config(p: &Path) -> Result<(), String> {
    load(p).map(|_| ())
}

fn load(p: &Path) -> Result<zenoh::Config, String> {
    zenoh::Config::from_file(p).map_err(|e| format!("zenoh config {}: {e}", p.display()))
}

fn set(c: &mut zenoh::Config, key: &str, json5: &str) -> Result<(), String> {
    c.insert_json5(key, json5).map_err(|e| format!("zenoh config {key} = {json5}: {e}"))
}

fn endpoint_list(eps: &[String]) -> Result<String, String> {
    if eps.is_empty() {
        return Err("no Zenoh endpoint given".into());
    }
    serde_json::to_string(eps).map_err(|e| e.to_string())
}

/// Config of the run's router, listening on `opts.endpoints`.
pub fn router_config(opts: &BusOptions) -> Result<zenoh::Config, String> {
    let mut c = base(opts)?;
    set(&mut c, "mode", "\"router\"")?;
    set(&mut c, "listen/endpoints", &endpoint_list(&opts.endpoints)?)?;
    // Routers keep no connect list of their own.
    set(&mut c, "connect/endpoints", "[]")?;
    Ok(c)
}

/// Config of a role: a client of the router at `opts.endpoints`.
pub fn client_config(opts: &BusOptions) -> Result<zenoh::Config, String> {
    let mut c = base(opts)?;
    set(&mut c, "mode", "\"client\"")?;
    set(&mut c, "connect/endpoints", &endpoint_list(&opts.endpoints)?)?;
    set(&mut c, "listen/endpoints", "[]")?;
    Ok(c)
}

/// Opens a session with a readable error.
pub async fn open(config: zenoh::Config) -> Result<zenoh::Session, String> {
    zenoh::open(config).await.map_err(|e| format!("cannot open Zenoh session: {e}"))
}
