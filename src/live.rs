//! The live view (issue 14, item 7): a Foxglove WebSocket server (the `foxglove` SDK)
//! that shows a run while it happens, simulated or in the lab. The recorder hands it
//! what it writes to `run.mcap`: every message of the run on a stable topic (its key
//! without `pushswarm/<run>`: `/frame`, `/task`, `/density`, `/robot/3/status`, ...)
//! and the 3D scene on `/scene` (arena, obstacles, objects, robots, targets, density
//! ellipses, planned paths). The topics do not change from run to run, so the layout in
//! `foxglove/pushswarm-layout.json` works on every run.
//!
//! Messages go out as JSON with their JSON Schema (the scene as `foxglove.SceneUpdate`,
//! which Foxglove's 3D panel renders); the server is started with
//! `pushswarm run --foxglove 127.0.0.1:8765` or `pushswarm record --foxglove ...`, and
//! Foxglove connects to `ws://127.0.0.1:8765`.
//!
//! Two things the SDK's server does not do, done here:
//! - **The protocol's first name.** The SDK (0.30) accepts the WebSocket subprotocol
//!   under its new names only (`foxglove.sdk.v1`, `.v1.1`); Foxglove's own npm client
//!   (`@foxglove/ws-protocol`) and older Foxglove apps offer the same protocol as
//!   `foxglove.websocket.v1`, and were refused (HTTP 400). So the address the user gives
//!   is a front ([`front`]): it renames `foxglove.websocket.v1` to `foxglove.sdk.v1` in
//!   the upgrade request, and back in the answer, then passes the connection through
//!   to the SDK's server on a loopback port, untouched.
//! - **The last message to a late subscriber.** A channel is advertised with its first
//!   message, so a viewer subscribes after it: a topic sent once or rarely (`/summary`,
//!   `/task`, `/scene`, ...; [`LATCHED`]) would stay empty. Its newest message is sent
//!   again to each client that subscribes to it.

use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Context, RawChannel, Schema, WebSocketServerHandle};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// How long the view stays up after the run's end (for the summary to reach viewers).
pub const LINGER: std::time::Duration = std::time::Duration::from_secs(2);

/// Topics whose newest message a late subscriber gets.
pub const LATCHED: &[&str] = &["/summary", "/task", "/scene", "/targets", "/sim_stats", "/scenario"];

/// The subprotocol's old name, and the SDK's name of the same protocol.
const OLD_SUBPROTOCOL: &str = "foxglove.websocket.v1";
const SDK_SUBPROTOCOL: &str = "foxglove.sdk.v1";

type Latest = Arc<Mutex<HashMap<String, (Arc<RawChannel>, Vec<u8>)>>>;

/// Sends a latched topic's newest message to the client that just subscribed.
struct Latcher(Latest);

impl ServerListener for Latcher {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let latest = self.0.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((ch, msg)) = latest.get(channel.topic()) {
            ch.log_to_sink(msg, client.sink_id());
        }
    }
}

pub struct LiveView {
    ctx: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    front: Option<tokio::task::JoinHandle<()>>,
    port: u16,
    channels: HashMap<String, Arc<RawChannel>>,
    latest: Latest,
    root: String,
}

/// Where a live view listens: `host:port` (port 0: any free one).
pub fn parse_addr(s: &str) -> Result<(String, u16), String> {
    let (host, port) = s.rsplit_once(':').ok_or(format!("{s:?}: expected host:port, e.g. 127.0.0.1:8765"))?;
    let port = port.parse::<u16>().map_err(|e| format!("{s:?}: port {port:?}: {e}"))?;
    Ok((host.trim_matches(|c| c == '[' || c == ']').to_string(), port))
}

impl LiveView {
    /// Starts the server for the run whose keys start with `root` (`pushswarm/<run>`).
    pub async fn start(addr: &str, root: &str) -> Result<LiveView, String> {
        let (host, port) = parse_addr(addr)?;
        let listener = tokio::net::TcpListener::bind((host.as_str(), port))
            .await
            .map_err(|e| format!("Foxglove server on {addr}: {e}"))?;
        let port = listener.local_addr().map_err(|e| e.to_string())?.port();
        let ctx = Context::new();
        let latest: Latest = Default::default();
        let server = ctx
            .websocket_server()
            .name(format!("pushswarm {}", root.strip_prefix("pushswarm/").unwrap_or(root)))
            .listener(Arc::new(Latcher(latest.clone())))
            .bind("127.0.0.1", 0)
            .start()
            .await
            .map_err(|e| format!("Foxglove server behind {addr}: {e}"))?;
        let inner = std::net::SocketAddr::from(([127, 0, 0, 1], server.port()));
        let front = tokio::spawn(front(listener, inner));
        Ok(LiveView {
            ctx,
            server: Some(server),
            front: Some(front),
            port,
            channels: HashMap::new(),
            latest,
            root: root.to_string(),
        })
    }

    /// The port it listens on.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// The stable topic of a key (or of a topic that is no key, such as `/scene`).
    pub fn topic(&self, key: &str) -> String {
        match key.strip_prefix(&self.root) {
            Some(rest) if rest.starts_with('/') => rest.to_string(),
            _ if key.starts_with('/') => key.to_string(),
            _ => format!("/{key}"),
        }
    }

    /// Sends one JSON message on `key`'s stable topic, its channel declared with
    /// `schema()` (name, JSON Schema) the first time.
    pub fn log(&mut self, key: &str, schema: impl FnOnce() -> Option<(String, Vec<u8>)>, payload: &[u8]) {
        let topic = self.topic(key);
        let ch = match self.channels.get(&topic) {
            Some(c) => c.clone(),
            None => {
                let mut b = self.ctx.channel_builder(topic.clone()).message_encoding("json");
                if let Some((name, s)) = schema() {
                    b = b.schema(Schema::new(name, "jsonschema", s));
                }
                match b.build_raw() {
                    Ok(c) => {
                        self.channels.insert(topic.clone(), c.clone());
                        c
                    }
                    Err(e) => {
                        tracing::warn!("live view: cannot declare {topic}: {e}");
                        return;
                    }
                }
            }
        };
        if LATCHED.contains(&topic.as_str()) {
            let mut latest = self.latest.lock().unwrap_or_else(|p| p.into_inner());
            latest.insert(topic, (ch.clone(), payload.to_vec()));
        }
        ch.log(payload);
    }

    /// Stops the server (clients are disconnected).
    pub async fn stop(mut self) {
        if let Some(f) = self.front.take() {
            f.abort();
        }
        if let Some(s) = self.server.take() {
            s.stop().wait().await;
        }
    }
}

/// The live view's address: each connection's upgrade request with the protocol's old
/// name renamed for the SDK's server at `inner`, its answer renamed back, then the
/// bytes passed through both ways.
async fn front(listener: tokio::net::TcpListener, inner: std::net::SocketAddr) {
    loop {
        let Ok((client, _)) = listener.accept().await else { continue };
        tokio::spawn(async move {
            if let Err(e) = pass(client, inner).await {
                tracing::debug!("live view: a connection ended: {e}");
            }
        });
    }
}

async fn pass(mut client: tokio::net::TcpStream, inner: std::net::SocketAddr) -> std::io::Result<()> {
    let _ = client.set_nodelay(true);
    let (head, rest) = read_head(&mut client).await?;
    let (head, renamed) = rename_subprotocol(&head, OLD_SUBPROTOCOL, SDK_SUBPROTOCOL, true);
    let mut server = tokio::net::TcpStream::connect(inner).await?;
    let _ = server.set_nodelay(true);
    use tokio::io::AsyncWriteExt;
    server.write_all(head.as_bytes()).await?;
    server.write_all(&rest).await?;
    let (answer, rest) = read_head(&mut server).await?;
    let answer = if renamed { rename_subprotocol(&answer, SDK_SUBPROTOCOL, OLD_SUBPROTOCOL, false).0 } else { answer };
    client.write_all(answer.as_bytes()).await?;
    client.write_all(&rest).await?;
    tokio::io::copy_bidirectional(&mut client, &mut server).await?;
    Ok(())
}

/// An HTTP head (up to and with its blank line) and the bytes read after it.
async fn read_head(s: &mut tokio::net::TcpStream) -> std::io::Result<(String, Vec<u8>)> {
    use tokio::io::AsyncReadExt;
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    loop {
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let rest = buf.split_off(end + 4);
            let head = String::from_utf8(buf).map_err(std::io::Error::other)?;
            return Ok((head, rest));
        }
        if buf.len() > 16 * 1024 {
            return Err(std::io::Error::other("an HTTP head over 16 KiB"));
        }
        let n = s.read(&mut chunk).await?;
        if n == 0 {
            return Err(std::io::Error::other("closed before the end of the HTTP head"));
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// `head` with `from` replaced by `to` in its Sec-WebSocket-Protocol header, and
/// whether it was. A request that offers `to` already is left alone (`only_if_absent`).
fn rename_subprotocol(head: &str, from: &str, to: &str, only_if_absent: bool) -> (String, bool) {
    let mut renamed = false;
    let lines: Vec<String> = head
        .split("\r\n")
        .map(|line| {
            let Some((name, value)) = line.split_once(':') else { return line.to_string() };
            if !name.trim().eq_ignore_ascii_case("sec-websocket-protocol") {
                return line.to_string();
            }
            let offered: Vec<&str> = value.split(',').map(str::trim).collect();
            if !offered.contains(&from) || (only_if_absent && offered.contains(&to)) {
                return line.to_string();
            }
            renamed = true;
            let value: Vec<&str> = offered.iter().map(|p| if *p == from { to } else { p }).collect();
            format!("{name}: {}", value.join(", "))
        })
        .collect();
    (lines.join("\r\n"), renamed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_old_subprotocol_name_is_renamed_in_the_request_and_back_in_the_answer() {
        let req = "GET / HTTP/1.1\r\nHost: x\r\nsec-websocket-protocol: foxglove.websocket.v1\r\n\r\n";
        let (r, renamed) = rename_subprotocol(req, OLD_SUBPROTOCOL, SDK_SUBPROTOCOL, true);
        assert!(renamed && r.contains("sec-websocket-protocol: foxglove.sdk.v1\r\n"), "{r}");
        // A client that offers the SDK's name too gets it as it is.
        let both = req.replace("foxglove.websocket.v1", "foxglove.websocket.v1, foxglove.sdk.v1");
        let (same, renamed) = rename_subprotocol(&both, OLD_SUBPROTOCOL, SDK_SUBPROTOCOL, true);
        assert!(!renamed && same.contains("foxglove.websocket.v1, foxglove.sdk.v1"));
        let answer = "HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n";
        let (a, _) = rename_subprotocol(answer, SDK_SUBPROTOCOL, OLD_SUBPROTOCOL, false);
        assert!(a.contains("Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n"), "{a}");
    }
}
