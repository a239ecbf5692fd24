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

use foxglove::{Context, RawChannel, Schema, WebSocketServerHandle};
use std::collections::HashMap;
use std::sync::Arc;

pub struct LiveView {
    ctx: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    channels: HashMap<String, Arc<RawChannel>>,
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
        let ctx = Context::new();
        let server = ctx
            .websocket_server()
            .name(format!("pushswarm {}", root.strip_prefix("pushswarm/").unwrap_or(root)))
            .bind(host, port)
            .start()
            .await
            .map_err(|e| format!("Foxglove server on {addr}: {e}"))?;
        Ok(LiveView { ctx, server: Some(server), channels: HashMap::new(), root: root.to_string() })
    }

    /// The port it listens on.
    pub fn port(&self) -> u16 {
        self.server.as_ref().map_or(0, |s| s.port())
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
                        self.channels.insert(topic, c.clone());
                        c
                    }
                    Err(e) => {
                        tracing::warn!("live view: cannot declare {topic}: {e}");
                        return;
                    }
                }
            }
        };
        ch.log(payload);
    }

    /// Stops the server (clients are disconnected).
    pub async fn stop(mut self) {
        if let Some(s) = self.server.take() {
            s.stop().wait().await;
        }
    }
}
