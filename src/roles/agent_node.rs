//! The `agent` role's Zenoh shell: decodes frames, tasks and densities into the agent's
//! [`agent::inbox::Inbox`], answers each frame it makes ready through
//! [`agent::Agent::answer`], and publishes the command and status.
//!
//! The behaviour runs inside the subscribers' callbacks: a frame is answered on the
//! thread that received it, without a hop through another runtime, which matters when
//! twenty such processes share two cores. The exception is a behaviour that may think
//! for seconds in one tick (single-robot pushing plans inside a step): its frames go to
//! a worker thread, so that Zenoh's own threads never block (a blocked callback let
//! sessions' transports close while a plan was computed).

use super::{Clock, STARTUP_PATIENCE};
use crate::bus::{self, Error};
use agent::inbox::Inbox;
use agent::{Agent, Answer};
use protocol::keys::Keys;
use protocol::{encode, Density, RejectCounter, RunSummary, Task, WorldFrame};
use std::sync::{Arc, Mutex};
use zenoh::pubsub::Publisher;
use zenoh::{Session, Wait};

struct State {
    agent: Arc<Mutex<Agent>>,
    /// The worker thread for slow steps, fed (frame, task, rejected count).
    slow: std::sync::mpsc::Sender<(WorldFrame, Task, u64)>,
    inbox: Inbox,
    answered: u64,
    cmd: Publisher<'static>,
    status: Publisher<'static>,
    rejects: RejectCounter,
    error: Option<String>,
}

impl State {
    fn on_frame(&mut self, key: &str, bytes: &[u8]) {
        if let Some(f) = self.rejects.decode::<WorldFrame>(key, bytes) {
            self.inbox.frame(f);
            self.act();
        }
    }

    fn on_task(&mut self, key: &str, bytes: &[u8]) {
        if let Some(t) = self.rejects.decode::<Task>(key, bytes) {
            self.inbox.task(t);
            self.act();
        }
    }

    fn on_density(&mut self, key: &str, bytes: &[u8]) {
        if let Some(d) = self.rejects.decode::<Density>(key, bytes) {
            self.inbox.density(d);
            self.act();
        }
    }

    fn act(&mut self) {
        let rejected = self.rejects.count();
        let Some(r) = self.inbox.take() else { return };
        if Agent::may_think_long(r.task) {
            let job = (r.frame, r.task.clone(), rejected);
            if self.slow.send(job).is_err() {
                self.error.get_or_insert_with(|| "the agent's worker thread is gone".into());
            }
            return;
        }
        let answer = match self.agent.lock() {
            Ok(mut a) => a.answer(&r.frame, r.task, r.density, rejected),
            Err(_) => {
                self.error.get_or_insert_with(|| "agent poisoned".into());
                return;
            }
        };
        self.publish(answer);
    }

    fn publish(&mut self, a: Answer) {
        self.answered += 1;
        let mut r = self.cmd.put(encode(&a.cmd)).wait();
        if let (Ok(()), Some(st)) = (&r, &a.status) {
            r = self.status.put(encode(st)).wait();
        }
        if let Err(e) = r {
            self.error.get_or_insert_with(|| format!("cannot publish: {e}"));
        }
    }
}

/// Runs robot `id`'s agent until the run's summary arrives; returns the ticks it answered.
pub async fn run(s: Session, keys: Keys, id: u32, clock: Clock) -> Result<u64, Error> {
    let scenario = bus::fetch_scenario(&s, &keys.scenario(), STARTUP_PATIENCE).await?;
    if id as usize >= scenario.robots.len() {
        return Err(format!(
            "robot {id} is not in scenario {:?}, which has {} robots",
            scenario.name,
            scenario.robots.len()
        )
        .into());
    }
    let mut agent = Agent::new(id, &scenario);
    agent.time_with(crate::wall_clock);
    let agent = Arc::new(Mutex::new(agent));
    let (slow_tx, slow_rx) = std::sync::mpsc::channel::<(WorldFrame, Task, u64)>();
    let state = Arc::new(Mutex::new(State {
        agent: agent.clone(),
        slow: slow_tx,
        inbox: Inbox::new(clock),
        answered: 0,
        cmd: bus::publisher(&s, keys.cmd(id)).await?,
        status: bus::publisher(&s, keys.status(id)).await?,
        rejects: RejectCounter::default(),
        error: None,
    }));
    let worker_state = state.clone();
    std::thread::Builder::new().name(format!("agent-{id}-worker")).spawn(move || {
        while let Ok((f, t, rejected)) = slow_rx.recv() {
            let answer = match agent.lock() {
                Ok(mut a) => a.answer(&f, &t, None, rejected),
                Err(_) => break,
            };
            match worker_state.lock() {
                Ok(mut g) => g.publish(answer),
                Err(_) => break,
            }
        }
    })?;
    let (done_tx, mut done_rx) = tokio::sync::mpsc::unbounded_channel::<()>();
    let _frames = bus::dispatch(&s, keys.frame(), state.clone(), State::on_frame).await?;
    let _tasks = bus::dispatch(&s, keys.task(), state.clone(), State::on_task).await?;
    let _densities = bus::dispatch(&s, keys.density(), state.clone(), State::on_density).await?;
    // Only a summary that decodes ends the agent.
    let summary_state = state.clone();
    let _summary = s
        .declare_subscriber(keys.summary())
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            let ok = summary_state
                .lock()
                .ok()
                .and_then(|g| g.rejects.decode::<RunSummary>(key, &sample.payload().to_bytes()))
                .is_some();
            if ok {
                let _ = done_tx.send(());
            }
        })
        .await?;
    let _alive = s.liveliness().declare_token(keys.alive("agent", &id.to_string())).await?;
    done_rx.recv().await;
    let g = state.lock().map_err(|_| "agent state poisoned")?;
    match &g.error {
        Some(e) => Err(e.clone().into()),
        None => Ok(g.answered),
    }
}
