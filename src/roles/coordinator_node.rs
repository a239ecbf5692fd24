//! The `coordinator` role: serves the scenario, publishes the task each tick, judges
//! completion and publishes the summary.

use super::STARTUP_PATIENCE;
use crate::bus::{self, Error};
use coordinator::Coordinator;
use protocol::keys::Keys;
use protocol::{encode, RejectCounter, RunSummary, Scenario, WorldFrame};
use std::collections::BTreeSet;
use zenoh::{Session, Wait};

enum Msg {
    Frame(String, Vec<u8>),
    Alive(String, bool),
}

pub async fn run(s: Session, keys: Keys, scenario: Scenario) -> Result<RunSummary, Error> {
    let n = scenario.robots.len();
    let scenario_json = serde_json::to_vec(&scenario)?;
    let _serve = s
        .declare_queryable(keys.scenario())
        .callback(move |q| {
            let key = q.key_expr().clone();
            if let Err(e) = q.reply(key, scenario_json.clone()).wait() {
                tracing::warn!("cannot answer a scenario query: {e}");
            }
        })
        .await?;
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let _frames = bus::forward(&s, keys.frame(), tx.clone(), Msg::Frame).await?;
    let _alive = bus::forward_liveliness(&s, keys.all_alive(), tx, Msg::Alive).await?;
    let task_pub = bus::publisher(&s, keys.task()).await?;
    let summary_pub = bus::publisher(&s, keys.summary()).await?;
    let _token = s.liveliness().declare_token(keys.alive("coordinator", "0")).await?;

    let mut c = Coordinator::new(scenario);
    // Start when every agent and the simulator are up, so nobody misses the first task.
    let mut agents = BTreeSet::new();
    let mut simulator = false;
    let deadline = tokio::time::Instant::now() + STARTUP_PATIENCE;
    while agents.len() < n || !simulator {
        match tokio::time::timeout_at(deadline, rx.recv()).await {
            Ok(Some(Msg::Alive(k, up))) => match keys.parse_alive(&k) {
                Some(("agent", id)) => {
                    if up {
                        agents.insert(id.to_string());
                    } else {
                        agents.remove(id);
                    }
                }
                Some(("simulator", _)) => simulator = up,
                _ => {}
            },
            Ok(Some(Msg::Frame(..))) => {}
            Ok(None) => return Err("bus closed during start-up".into()),
            Err(_) => {
                return Err(format!(
                    "start-up: {} of {n} agents and {} simulator came up within {STARTUP_PATIENCE:?}",
                    agents.len(),
                    if simulator { "the" } else { "no" }
                )
                .into())
            }
        }
    }
    task_pub.put(encode(&c.initial_task())).await?;
    let rejects = RejectCounter::default();
    while let Some(m) = rx.recv().await {
        let Msg::Frame(k, b) = m else { continue };
        let Some(frame) = rejects.decode::<WorldFrame>(&k, &b) else { continue };
        let step = c.step(&frame);
        // The summary goes out before the next task: the simulator stops on it and
        // steps no further.
        if let Some(summary) = step.summary {
            summary_pub.put(encode(&summary)).await?;
            task_pub.put(encode(&step.task)).await?;
            return Ok(summary);
        }
        task_pub.put(encode(&step.task)).await?;
    }
    Err("bus closed before the run ended".into())
}
