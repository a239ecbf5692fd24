//! The `agent` role: one robot's behaviour over the bus.

use super::{Clock, STARTUP_PATIENCE};
use crate::bus::{self, Error};
use agent::Agent;
use protocol::keys::Keys;
use protocol::{encode, RejectCounter, Task, WorldFrame};
use zenoh::Session;

enum Msg {
    Frame(String, Vec<u8>),
    Task(String, Vec<u8>),
    Summary,
}

/// Runs robot `id`'s agent until the run's summary arrives; returns the ticks it answered.
pub async fn run(s: Session, keys: Keys, id: u32, clock: Clock) -> Result<u64, Error> {
    let scenario = bus::fetch_scenario(&s, &keys.scenario(), STARTUP_PATIENCE).await?;
    if id as usize >= scenario.robots.len() {
        return Err(format!("robot {id} is not in scenario {:?}, which has {} robots", scenario.name, scenario.robots.len()).into());
    }
    let mut agent = Agent::new(id, &scenario);
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let _frames = bus::forward(&s, keys.frame(), tx.clone(), Msg::Frame).await?;
    let _tasks = bus::forward(&s, keys.task(), tx.clone(), Msg::Task).await?;
    let _summary = bus::forward(&s, keys.summary(), tx, |_, _| Msg::Summary).await?;
    let cmd = bus::publisher(&s, keys.cmd(id)).await?;
    let status = bus::publisher(&s, keys.status(id)).await?;
    let _alive = s.liveliness().declare_token(keys.alive("agent", &id.to_string())).await?;

    let rejects = RejectCounter::default();
    let mut task: Option<Task> = None;
    let mut pending: Option<WorldFrame> = None;
    let mut answered = 0u64;
    'run: while let Some(first) = rx.recv().await {
        // Take everything queued, so a real-time agent acts on the newest frame.
        let mut next = Some(first);
        while let Some(m) = next.take().or_else(|| rx.try_recv().ok()) {
            match m {
                Msg::Frame(k, b) => {
                    if let Some(f) = rejects.decode::<WorldFrame>(&k, &b) {
                        if pending.as_ref().is_none_or(|p| f.seq > p.seq) {
                            pending = Some(f);
                        }
                    }
                }
                Msg::Task(k, b) => {
                    if let Some(t) = rejects.decode::<Task>(&k, &b) {
                        if task.as_ref().is_none_or(|old| t.seq >= old.seq) {
                            task = Some(t);
                        }
                    }
                }
                Msg::Summary => break 'run,
            }
        }
        // Lockstep: frame k is answered under the task valid from tick k (computed by the
        // coordinator from frame k − 1), so every run sees the same inputs.
        if let (Some(f), Some(t)) = (&pending, &task) {
            if clock == Clock::Realtime || t.seq >= f.seq {
                let (c, st) = agent.step(f, t, rejects.count());
                cmd.put(encode(&c)).await?;
                status.put(encode(&st)).await?;
                pending = None;
                answered += 1;
            }
        }
    }
    Ok(answered)
}
