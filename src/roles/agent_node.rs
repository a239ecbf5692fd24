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
//!
//! A lockstep frame carries its tick's density, so an agent wakes once per tick for its
//! inputs; a real-time agent takes the newest density from its own key.
//!
//! Joining: the agent subscribes, then asks the coordinator for the task in force and
//! the newest density (`state`), then declares its liveliness token; the simulator waits
//! for it from the next frame on, so an agent started late or restarted is answering
//! within a tick of its token. It ends on the run's summary, on its scheduled crash
//! (`[faults]`), or when the coordinator or the simulator stays gone for
//! [`REJOIN_PATIENCE`]; gone for less (this agent paused, or its host cut off), it holds
//! and goes on when they are back.

use super::{Clock, STARTUP_PATIENCE};
use crate::bus::{self, Error};
use agent::inbox::{Arrival, Inbox};
use agent::{Agent, Answer};
use protocol::keys::Keys;
use protocol::{encode, Density, RejectCounter, RunSummary, Task, TaskState, WorldFrame};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::mpsc::UnboundedSender;
use zenoh::pubsub::Publisher;
use zenoh::Session;

/// How long an agent holds after the coordinator or the simulator went (as the agent sees
/// it: its own link may be what is down) before it ends as lost; at a run's normal end
/// the summary comes first.
pub const REJOIN_PATIENCE: Duration = Duration::from_secs(30);

/// Which of the coordinator and the simulator the agent cannot see.
#[derive(Default)]
struct Gone([bool; 2]);

impl Gone {
    fn any(&self) -> bool {
        self.0[0] || self.0[1]
    }
    fn why(&self) -> String {
        match self.0 {
            [true, true] => "coordinator and simulator lost".into(),
            [true, false] => "coordinator lost".into(),
            _ => "simulator lost".into(),
        }
    }
}

/// Why an agent's run ended.
#[derive(Debug)]
pub enum End {
    /// The run's summary came.
    Summary,
    /// The scenario's crash schedule stopped this agent at `time_s`.
    Crashed {
        time_s: f64,
    },
    /// A role the run needs went.
    Lost(String),
    Failed(String),
}

struct State {
    agent: Arc<Mutex<Agent>>,
    /// The worker thread for slow steps, fed frame and task.
    slow: std::sync::mpsc::Sender<(WorldFrame, Task)>,
    inbox: Inbox,
    answered: u64,
    cmd: Publisher<'static>,
    status: Publisher<'static>,
    rejects: Arc<RejectCounter>,
    done: UnboundedSender<End>,
    keys: Keys,
}

impl State {
    fn on_frame(&mut self, key: &str, bytes: &[u8]) {
        let Some(f) = self.rejects.decode::<WorldFrame>(key, bytes) else { return };
        let t = f.time_s;
        match self.inbox.frame(f) {
            Ok(Arrival::Queued) => self.act(),
            Ok(Arrival::Lost) => {}
            Ok(Arrival::Down) => {
                if self.inbox.has_answered() {
                    let _ = self.done.send(End::Crashed { time_s: t });
                }
            }
            Err(why) => self.rejects.reject(key, why),
        }
    }

    fn on_task(&mut self, key: &str, bytes: &[u8]) {
        if let Some(t) = self.rejects.decode::<Task>(key, bytes) {
            match self.inbox.task(t) {
                Ok(()) => self.act(),
                Err(why) => self.rejects.reject(key, why),
            }
        }
    }

    fn on_density(&mut self, key: &str, bytes: &[u8]) {
        if let Some(d) = self.rejects.decode::<Density>(key, bytes) {
            match self.inbox.density(d) {
                Ok(()) => self.act(),
                Err(why) => self.rejects.reject(key, why),
            }
        }
    }

    fn act(&mut self) {
        let Some(r) = self.inbox.take() else { return };
        if Agent::may_think_long(r.task) {
            let job = (r.frame, r.task.clone());
            if self.slow.send(job).is_err() {
                let _ = self.done.send(End::Failed("the agent's worker thread is gone".into()));
            }
            return;
        }
        let answer = match self.agent.lock() {
            Ok(mut a) => a.answer(&r.frame, r.task, r.density, &self.rejects),
            Err(_) => {
                let _ = self.done.send(End::Failed("agent poisoned".into()));
                return;
            }
        };
        self.publish(answer);
    }

    fn publish(&mut self, a: Answer) {
        self.answered += 1;
        let mut r = bus::put(&self.keys, &self.cmd, encode(&a.cmd));
        if let (Ok(()), Some(st)) = (&r, &a.status) {
            r = bus::put(&self.keys, &self.status, encode(st));
        }
        if let Err(e) = r {
            let _ = self.done.send(End::Failed(format!("cannot publish: {e}")));
        }
    }
}

/// Asks the coordinator for the task in force and the newest density; `None` if it
/// does not answer within a few seconds (the task heartbeat then brings the task).
async fn fetch_state(s: &Session, keys: &Keys, rejects: &RejectCounter) -> Option<TaskState> {
    let bytes = bus::get_authentic(s, keys, &keys.state(), Duration::from_secs(5)).await.ok()??;
    rejects.decode::<TaskState>(&keys.state(), &bytes)
}

/// Runs robot `id`'s agent until the run ends for it; returns why, with the ticks it
/// answered.
pub async fn run(s: Session, keys: Keys, id: u32, clock: Clock) -> Result<(End, u64), Error> {
    let scenario = bus::fetch_scenario(&s, &keys, STARTUP_PATIENCE).await?;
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
    let rejects = Arc::new(RejectCounter::default());
    let (done_tx, mut done_rx) = tokio::sync::mpsc::unbounded_channel::<End>();
    let (slow_tx, slow_rx) = std::sync::mpsc::channel::<(WorldFrame, Task)>();
    let state = Arc::new(Mutex::new(State {
        agent: agent.clone(),
        slow: slow_tx,
        inbox: Inbox::for_robot(clock, id, &scenario),
        answered: 0,
        cmd: bus::publisher(&s, keys.cmd(id)).await?,
        status: bus::publisher(&s, keys.status(id)).await?,
        rejects: rejects.clone(),
        done: done_tx.clone(),
        keys: keys.clone(),
    }));
    let (worker_state, worker_rejects) = (state.clone(), rejects.clone());
    std::thread::Builder::new().name(format!("agent-{id}-worker")).spawn(move || {
        while let Ok((f, t)) = slow_rx.recv() {
            let answer = match agent.lock() {
                Ok(mut a) => a.answer(&f, &t, None, &worker_rejects),
                Err(_) => break,
            };
            match worker_state.lock() {
                Ok(mut g) => g.publish(answer),
                Err(_) => break,
            }
        }
    })?;
    let _frames = bus::dispatch(&s, &keys, keys.frame(), state.clone(), State::on_frame).await?;
    let _tasks = bus::dispatch(&s, &keys, keys.task(), state.clone(), State::on_task).await?;
    // Lockstep frames carry their tick's density; only a real-time agent listens for it.
    let _densities = match clock {
        Clock::Realtime => Some(bus::dispatch(&s, &keys, keys.density(), state.clone(), State::on_density).await?),
        Clock::Lockstep => None,
    };
    // Only a summary of this run that decodes ends the agent.
    let (summary_rejects, summary_done, run, k) =
        (rejects.clone(), done_tx.clone(), keys.run().to_string(), keys.clone());
    let _summary = s
        .declare_subscriber(keys.summary())
        .callback(move |sample| {
            if !bus::authentic(&k, &sample) {
                return;
            }
            let key = sample.key_expr().as_str();
            if let Some(sm) = summary_rejects.decode::<RunSummary>(key, &sample.payload().to_bytes()) {
                if sm.run == run {
                    let _ = summary_done.send(End::Summary);
                } else {
                    summary_rejects.reject(key, protocol::Reject::OtherRun);
                }
            }
        })
        .await?;
    // The coordinator and the simulator: while either is gone the agent holds (its robot
    // is stopped by the world's side); back within [`REJOIN_PATIENCE`], it goes on.
    let (lost_tx, mut lost_rx) = tokio::sync::mpsc::unbounded_channel::<(String, bus::Token)>();
    let _alive = bus::forward_liveliness(&s, keys.all_alive(), lost_tx, |k, t| (k, t)).await?;
    if let Some(st) = fetch_state(&s, &keys, &rejects).await {
        let mut g = state.lock().map_err(|_| "agent state poisoned")?;
        let _ = g.inbox.task(st.task);
        if let Some(d) = st.density {
            let _ = g.inbox.density(d);
        }
    }
    let _token = s.liveliness().declare_token(keys.alive("agent", &id.to_string())).await?;

    // The coordinator or the simulator gone: which, and when the agent gives up.
    let mut gone = Gone::default();
    let give_up = tokio::time::sleep(Duration::from_secs(u64::from(u32::MAX)));
    tokio::pin!(give_up);
    let end = loop {
        tokio::select! {
            e = done_rx.recv() => break e.unwrap_or(End::Failed("the agent's channel closed".into())),
            Some((k, t)) = lost_rx.recv() => {
                let role = match keys.parse_alive(&k) {
                    Some(("coordinator", "0")) => 0,
                    Some(("simulator", "0")) => 1,
                    _ => continue,
                };
                let was = gone.any();
                match t {
                    bus::Token::Up => gone.0[role] = false,
                    bus::Token::Down => gone.0[role] = true,
                    bus::Token::Refuted => continue,
                }
                match (was, gone.any()) {
                    (false, true) => {
                        tracing::warn!("agent {id}: {}; holding for up to {REJOIN_PATIENCE:?}", gone.why());
                        give_up.as_mut().reset(tokio::time::Instant::now() + REJOIN_PATIENCE);
                    }
                    (true, false) => tracing::info!("agent {id}: the coordinator and the simulator are back"),
                    _ => {}
                }
            }
            () = &mut give_up, if gone.any() => break End::Lost(gone.why()),
        }
    };
    let answered = state.lock().map_err(|_| "agent state poisoned")?.answered;
    match end {
        End::Failed(e) => Err(e.into()),
        end => Ok((end, answered)),
    }
}
