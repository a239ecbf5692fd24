//! The `coordinator` role: serves the scenario and the task state (for agents that join
//! late), acknowledges each tick with the task version in force, publishes the task when
//! it changes, judges completion and publishes the summary. Frames are handled in the
//! subscriber's callback; every message goes into the core as bytes, and the core
//! decodes, checks and counts.
//!
//! After the start, an agent's liveliness token going or coming back is a loss or a
//! rejoin, listed in the summary; the simulator's going ends the run as failed.

use super::STARTUP_PATIENCE;
use crate::bus::{self, Error};
use coordinator::{Coordinator, CoordinatorStep};
use protocol::keys::Keys;
use protocol::{encode, Density, RunSummary, Scenario, TaskState};
use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use zenoh::pubsub::Publisher;
use zenoh::Session;

struct State {
    c: Coordinator,
    keys: Keys,
    task: Publisher<'static>,
    tick: Publisher<'static>,
    density: Publisher<'static>,
    summary: Publisher<'static>,
    /// `assign/<id>`, one per robot (team tasks' assignments).
    assign: Vec<Publisher<'static>>,
    /// The newest density published (for the `state` queryable).
    last_density: Option<Density>,
    last_seq: u64,
    done: Option<tokio::sync::mpsc::UnboundedSender<Result<RunSummary, String>>>,
}

impl State {
    /// Publishes a team task's assignments, each on its robot's `assign/<id>`.
    fn put_assignments(&self, t: &protocol::Task) -> zenoh::Result<()> {
        for a in t.assignments() {
            if let Some(p) = self.assign.get(a.robot as usize) {
                bus::put(&self.keys, p, encode(&a))?;
            }
        }
        Ok(())
    }

    fn on_status(&mut self, key: &str, bytes: &[u8]) {
        self.c.on_status(key, bytes);
    }

    fn on_frame(&mut self, key: &str, bytes: &[u8]) {
        if let Some(step) = self.c.on_frame(key, bytes) {
            self.publish(step);
        }
    }

    fn publish(&mut self, step: CoordinatorStep) {
        // Order matters: the summary before the ack, so the simulator stops on it; the
        // task before the ack, so agents hold it before the frame that needs it.
        let mut r = Ok(());
        if let Some(s) = &step.summary {
            r = r.and(bus::put(&self.keys, &self.summary, encode(s)));
        }
        if let Some(t) = &step.task {
            r = r.and(bus::put(&self.keys, &self.task, encode(t)));
            r = r.and(self.put_assignments(t));
        }
        if let Some(d) = &step.ack.density {
            r = r.and(bus::put(&self.keys, &self.density, encode(d)));
            self.last_density = Some(d.clone());
        }
        r = r.and(bus::put(&self.keys, &self.tick, encode(&step.ack)));
        self.last_seq = step.ack.seq;
        self.finish(r.map_err(|e| format!("cannot publish: {e}")), step.summary);
    }

    fn finish(&mut self, r: Result<(), String>, summary: Option<RunSummary>) {
        let outcome = match (r, summary) {
            (Err(e), _) => Some(Err(e)),
            (Ok(()), Some(s)) => Some(Ok(s)),
            (Ok(()), None) => None,
        };
        if let Some(o) = outcome {
            if let Some(tx) = self.done.take() {
                let _ = tx.send(o);
            }
        }
    }

    fn task_state(&self) -> TaskState {
        TaskState { task: self.c.task(self.last_seq), density: self.last_density.clone() }
    }
}

pub async fn run(s: Session, keys: Keys, scenario: Scenario) -> Result<RunSummary, Error> {
    let n = scenario.robots.len();
    let scenario_json = serde_json::to_vec(&scenario)?;
    let k = keys.clone();
    let _serve = s
        .declare_queryable(keys.scenario())
        .callback(move |q| {
            if let Err(e) = bus::reply(&k, &q, scenario_json.clone()) {
                tracing::warn!("cannot answer a scenario query: {e}");
            }
        })
        .await?;
    let (done_tx, mut done_rx) = tokio::sync::mpsc::unbounded_channel();
    let mut assign = Vec::with_capacity(n);
    for id in 0..n {
        assign.push(bus::publisher(&s, keys.assign(id as u32)).await?);
    }
    let state = Arc::new(Mutex::new(State {
        c: Coordinator::new(scenario).with_run(keys.run()),
        keys: keys.clone(),
        task: bus::publisher(&s, keys.task()).await?,
        tick: bus::publisher(&s, keys.tick()).await?,
        density: bus::publisher(&s, keys.density()).await?,
        summary: bus::publisher(&s, keys.summary()).await?,
        assign,
        last_density: None,
        last_seq: 0,
        done: Some(done_tx),
    }));
    let st = state.clone();
    let _serve_state = s
        .declare_queryable(keys.state())
        .callback(move |q| {
            let reply = st.lock().map(|g| (encode(&g.task_state()), g.keys.clone()));
            if let Ok((bytes, k)) = reply {
                if let Err(e) = bus::reply(&k, &q, bytes) {
                    tracing::warn!("cannot answer a state query: {e}");
                }
            }
        })
        .await?;
    let _frames = bus::dispatch(&s, &keys, keys.frame(), state.clone(), State::on_frame).await?;
    let _statuses = bus::dispatch(&s, &keys, keys.all_statuses(), state.clone(), State::on_status).await?;
    let (tx, mut alive) = tokio::sync::mpsc::unbounded_channel();
    // A Delete the router refutes changes nothing (a stranger's copy of a token).
    let _alive = bus::forward_liveliness(&s, keys.all_alive(), tx, |k, t| (k, t)).await?;
    let _token = s.liveliness().declare_token(keys.alive("coordinator", "0")).await?;

    // Start when every agent and the simulator are up, so nobody misses the first task.
    let mut agents = BTreeSet::new();
    let mut simulator = false;
    let deadline = tokio::time::Instant::now() + STARTUP_PATIENCE;
    while agents.len() < n || !simulator {
        match tokio::time::timeout_at(deadline, alive.recv()).await {
            Ok(Some((_, bus::Token::Refuted))) => {}
            Ok(Some((k, t))) => match (keys.parse_alive(&k), t == bus::Token::Up) {
                (Some(("agent", id)), up) => {
                    if up {
                        agents.insert(id.to_string());
                    } else {
                        agents.remove(id);
                    }
                }
                (Some(("simulator", "0")), up) => simulator = up,
                _ => {}
            },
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
    {
        let mut g = state.lock().map_err(|_| "coordinator state poisoned")?;
        let task = g.c.initial_task();
        bus::put(&g.keys, &g.task, encode(&task))?;
        g.put_assignments(&task)?;
        let ack = g.c.initial_ack();
        if let Some(d) = &ack.density {
            bus::put(&g.keys, &g.density, encode(d))?;
            g.last_density = Some(d.clone());
        }
        bus::put(&g.keys, &g.tick, encode(&ack))?;
    }
    // Stopped from outside (SIGTERM from the launcher, Ctrl-C): the summary so far.
    let stop = super::stop_signal();
    tokio::pin!(stop);
    let mut stopped = false;
    loop {
        tokio::select! {
            () = &mut stop, if !stopped => {
                stopped = true;
                let mut g = state.lock().map_err(|_| "coordinator state poisoned")?;
                let Some(s) = g.c.interrupted() else { continue };
                bus::put(&g.keys, &g.summary, encode(&s)).map_err(|e| format!("cannot publish: {e}"))?;
                return Err(format!("stopped: {}", s.reason).into());
            }
            r = done_rx.recv() => return match r {
                Some(Ok(summary)) => Ok(summary),
                Some(Err(e)) => Err(e.into()),
                None => Err("bus closed before the run ended".into()),
            },
            Some((k, t)) = alive.recv() => {
                if t == bus::Token::Refuted {
                    continue;
                }
                let up = t == bus::Token::Up;
                let mut g = state.lock().map_err(|_| "coordinator state poisoned")?;
                match keys.parse_alive(&k) {
                    Some(("agent", id)) => {
                        if let Ok(id) = id.parse::<u32>() {
                            g.c.on_agent(id, up);
                        }
                    }
                    Some(("simulator", "0")) if !up => {
                        if let Some(s) = g.c.simulator_lost() {
                            let r = bus::put(&g.keys, &g.summary, encode(&s)).map_err(|e| format!("cannot publish: {e}"));
                            g.finish(r, Some(s));
                        }
                    }
                    _ => {}
                }
            }
        }
    }
}
