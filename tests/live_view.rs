//! The live view (issue 14, item 7): `pushswarm run --foxglove` serves a Foxglove
//! WebSocket server while the run goes; a plain WebSocket client (the Foxglove protocol,
//! `foxglove.sdk.v1`) sees every topic the shipped layout uses advertised under a name
//! without the run's, subscribes, and receives the frames and the 3D scene as JSON; and
//! Foxglove's own npm client (`@foxglove/ws-protocol`, its default subprotocol
//! `foxglove.websocket.v1`), joining seconds late, still gets the task and the scene sent
//! before it came, and the summary.

use futures_util::{SinkExt, StreamExt};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

/// Every `"/topic"` a layout's panels name (the 3D panel's topics, plot paths, raw messages).
fn layout_topics(layout: &serde_json::Value) -> Vec<String> {
    let mut out = Vec::new();
    for panel in layout["configById"].as_object().unwrap().values() {
        if let Some(t) = panel["topics"].as_object() {
            out.extend(t.keys().cloned());
        }
        for p in panel["paths"].as_array().into_iter().flatten() {
            out.push(p["value"].as_str().unwrap().split('.').next().unwrap().to_string());
        }
        if let Some(t) = panel["topicPath"].as_str() {
            out.push(t.to_string());
        }
    }
    out.sort();
    out.dedup();
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_foxglove_client_sees_the_run_live_on_the_layouts_topics() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let layout: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("foxglove/pushswarm-layout.json")).unwrap()).unwrap();
    let wanted = layout_topics(&layout);
    assert!(wanted.contains(&"/scene".to_string()) && wanted.len() >= 4, "{wanted:?}");

    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let tmp = tempfile::tempdir().unwrap();
    let mut run = tokio::process::Command::new(env!("CARGO_BIN_EXE_pushswarm"))
        .args([
            "run",
            "--realtime",
            "--in-process",
            "--run",
            "live-1",
            "--foxglove",
            &format!("127.0.0.1:{port}"),
            "--out",
        ])
        .arg(tmp.path().join("run"))
        .arg(root.join("scenarios/lab/ch4-real-short.toml"))
        .stdout(std::process::Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .unwrap();
    // Foxglove's own client, late: the task and the scene went out before it came.
    let node_modules = std::env::var_os("PUSHSWARM_ORACLE_NODE_MODULES")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| root.join("target/lab-node/node_modules"));
    assert!(
        node_modules.join("@foxglove/ws-protocol").exists(),
        "{} has no @foxglove/ws-protocol: run scripts/test, which installs it",
        node_modules.display()
    );
    let late = {
        let (root, node_modules) = (root.to_path_buf(), node_modules.clone());
        tokio::spawn(async move {
            tokio::time::sleep(Duration::from_secs(4)).await;
            tokio::process::Command::new("node")
                .arg(root.join("tests/oracles/foxglove_client.js"))
                .args([&format!("ws://127.0.0.1:{port}"), "90", "/task", "/scene", "/frame", "/summary"])
                .env("NODE_PATH", &node_modules)
                .output()
                .await
                .unwrap()
        })
    };
    let mut req = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
    req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let t0 = Instant::now();
    let mut ws = loop {
        match tokio_tungstenite::connect_async(req.clone()).await {
            Ok((ws, _)) => break ws,
            Err(e) => {
                assert!(t0.elapsed() < Duration::from_secs(30), "no live view on {port}: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }
    };
    let mut channels: BTreeMap<String, (u64, String)> = BTreeMap::new();
    let mut subscribed: BTreeMap<u32, String> = BTreeMap::new();
    let mut received: BTreeMap<String, serde_json::Value> = BTreeMap::new();
    while let Ok(Some(Ok(msg))) = tokio::time::timeout(Duration::from_secs(60), ws.next()).await {
        match msg {
            Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap();
                if v["op"] == "advertise" {
                    let mut subs = Vec::new();
                    for c in v["channels"].as_array().unwrap() {
                        let topic = c["topic"].as_str().unwrap().to_string();
                        let id = c["id"].as_u64().unwrap();
                        channels.insert(topic.clone(), (id, c["schemaName"].as_str().unwrap_or("").to_string()));
                        if ["/frame", "/scene"].contains(&topic.as_str()) {
                            let sub = subscribed.len() as u32 + 1;
                            subscribed.insert(sub, topic);
                            subs.push(serde_json::json!({"id": sub, "channelId": id}));
                        }
                    }
                    if !subs.is_empty() {
                        let m = serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string();
                        ws.send(Message::Text(m.into())).await.unwrap();
                    }
                }
            }
            Message::Binary(b) if b.first() == Some(&1) && b.len() > 13 => {
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                let v: serde_json::Value = serde_json::from_slice(&b[13..]).unwrap();
                received.insert(subscribed[&sub].clone(), v);
            }
            Message::Close(_) => break,
            _ => {}
        }
        if channels.contains_key("/summary") && received.len() == 2 {
            break;
        }
    }
    let _ = tokio::time::timeout(Duration::from_secs(30), run.wait()).await;
    let out = tokio::time::timeout(Duration::from_secs(120), late).await.expect("the npm client ends").unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "@foxglove/ws-protocol: {}\n{text}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let of = |t: &str| lines.iter().find(|l| l["topic"] == t).map(|l| l["message"].clone());
    assert_eq!(lines.last().unwrap()["protocol"], "foxglove.websocket.v1", "{text}");
    let task: protocol::Task =
        serde_json::from_value(of("/task").expect("the task, sent before the client came")).unwrap();
    assert!(task.version >= 1, "{task:?}");
    let summary: protocol::RunSummary = serde_json::from_value(of("/summary").expect("the summary")).unwrap();
    assert!(summary.success, "{summary:?}");
    assert!(of("/scene").unwrap()["entities"].as_array().is_some_and(|e| !e.is_empty()));
    for t in &wanted {
        assert!(channels.contains_key(t), "the layout's {t} is not advertised: {:?}", channels.keys());
    }
    assert!(channels.keys().all(|t| !t.contains("live-1") && !t.contains("pushswarm/")), "{:?}", channels.keys());
    assert_eq!(channels["/scene"].1, "foxglove.SceneUpdate");
    assert_eq!(channels["/frame"].1, protocol::schemas::name("WorldFrame"));
    let frame: protocol::WorldFrame = serde_json::from_value(received["/frame"].clone()).unwrap();
    assert_eq!((frame.robots.len(), frame.objects.len()), (5, 1));
    let ids: Vec<&str> =
        received["/scene"]["entities"].as_array().unwrap().iter().map(|e| e["id"].as_str().unwrap()).collect();
    assert!(
        !ids.is_empty()
            && ids
                .iter()
                .all(|i| ["arena", "goals", "density", "robots", "objects"].contains(i) || i.starts_with("plan/")),
        "{ids:?}"
    );
}
