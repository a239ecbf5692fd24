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
    /// A router's other routers to connect to (a robot host's router joined to the lab
    /// PC's); a client's are `endpoints`.
    pub router_connect: Vec<String>,
    /// The lab's PKI (`pushswarm certs`) and this process's identity in it: the config
    /// file is `DIR/<role>.json5`, its certificates those under `DIR`.
    pub pki: Option<(std::path::PathBuf, String)>,
    /// A router's bound on frames, bytes (its run's scenario's; default the largest
    /// scenario's).
    pub frame_limit: Option<usize>,
}

impl BusOptions {
    pub fn loopback(endpoint: &str) -> Self {
        Self { endpoints: vec![endpoint.to_string()], ..Default::default() }
    }

    /// Joins with identity `role` of the PKI in `dir`.
    pub fn with_pki(mut self, dir: &Path, role: &str) -> Self {
        self.config_file = Some(crate::pki::config_path(dir, role));
        self.pki = Some((dir.to_path_buf(), role.to_string()));
        self
    }
}

fn base(opts: &BusOptions) -> Result<zenoh::Config, String> {
    let mut c = match &opts.config_file {
        Some(p) => load(p)?,
        None => zenoh::Config::default(),
    };
    if let Some((dir, role)) = &opts.pki {
        // The certificates where this host keeps the PKI's folder, whatever its path
        // was where the configs were made.
        for (key, path) in crate::pki::tls_paths(dir, role) {
            set(&mut c, key, &serde_json::to_string(&path.display().to_string()).map_err(|e| e.to_string())?)?;
        }
    }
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
    set(&mut c, "connect/endpoints", &serde_json::to_string(&opts.router_connect).map_err(|e| e.to_string())?)?;
    set(
        &mut c,
        "low_pass_filter",
        &serde_json::to_string(&low_pass_filter(opts.frame_limit)).map_err(|e| e.to_string())?,
    )?;
    set(&mut c, "qos/network", &serde_json::to_string(&no_blocking_egress()).map_err(|e| e.to_string())?)?;
    Ok(c)
}

/// The router drops, rather than waits for, a message that a session's full queue
/// cannot take: one subscriber that stops reading (a stranger's, a stalled process)
/// must not hold every other session's traffic back, which a blocking put across the
/// router does (each tick waiting out `wait_before_close` for it). The roles' own
/// links never fill their queues in a run; a role that stalls that long loses the
/// messages it did not read, and the lockstep times out for its robot alone.
pub fn no_blocking_egress() -> serde_json::Value {
    serde_json::json!([{
        "id": "no-blocking-egress",
        "messages": ["put", "delete"],
        "flows": ["egress"],
        "key_exprs": ["pushswarm/**"],
        "overwrite": { "congestion_control": "drop" },
    }])
}

/// Zenoh's low-pass filter for a run's router: every message larger than its key ever
/// carries ([`protocol::keys::PAYLOAD_LIMITS`]; frames `frame_limit`) is dropped on the
/// way in, before it is routed, so a stranger's large messages fill no role's queue.
pub fn low_pass_filter(frame_limit: Option<usize>) -> serde_json::Value {
    let mut rules: Vec<serde_json::Value> = protocol::keys::PAYLOAD_LIMITS
        .iter()
        .map(|(kind, limit)| {
            let limit = match *kind {
                "frame" | "sim_stats" => frame_limit.unwrap_or(*limit),
                _ => *limit,
            };
            let messages = if ["scenario", "state"].contains(kind) { vec!["reply"] } else { vec!["put"] };
            serde_json::json!({
                "id": format!("size-{}", kind.replace("/*", "")),
                "messages": messages,
                "flows": ["ingress"],
                "key_exprs": [format!("pushswarm/*/{kind}")],
                "size_limit": limit,
            })
        })
        .collect();
    // A query names what it asks for and carries nothing.
    rules.push(serde_json::json!({
        "id": "size-query", "messages": ["query"], "flows": ["ingress"], "key_exprs": ["pushswarm/**"], "size_limit": 1024,
    }));
    serde_json::Value::Array(rules)
}

/// How long a role started before its router (a lab's hosts started together) keeps
/// trying to reach it before it gives up with exit 3 ([`crate::bus::client`]).
pub const ROUTER_PATIENCE: std::time::Duration = std::time::Duration::from_secs(30);

/// Whether nothing listens yet at any of `endpoints` (TCP or TLS, `proto/host:port`):
/// opening a session then fails for a reason waiting can mend, unlike a refused
/// certificate (Zenoh's error does not tell the two apart; a TCP connect does).
pub async fn router_not_up(endpoints: &[String]) -> bool {
    let mut any = false;
    for e in endpoints {
        let Some(addr) = e.strip_prefix("tcp/").or_else(|| e.strip_prefix("tls/")) else { return false };
        let addr = addr.split('#').next().unwrap_or(addr);
        any = true;
        let probe = tokio::time::timeout(std::time::Duration::from_secs(1), tokio::net::TcpStream::connect(addr));
        if let Ok(Ok(_)) = probe.await {
            return false;
        }
    }
    any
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
