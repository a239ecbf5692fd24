//! The transport-free harness (DESIGN.md §3, `--transport none`): the coordinator, every
//! agent and the simulator as cores in one thread, in lockstep, with no Zenoh and no
//! async runtime. Each message is encoded once, handed to the sink under its wire key
//! (the recorder writes it into `run.mcap`), and decoded by each core that subscribes to
//! that key, so the bytes are the wire's and the frames are those of a Zenoh run with
//! the same seed, byte for byte.
//!
//! A tick, in the order the Zenoh roles see it: the simulator's frame k; the
//! coordinator's summary, task and acknowledgement (with the density of k + 1, which
//! the simulator relays in frame k + 1: agents take it there); every agent's
//! command and status for frame k; the simulator's step. The harness reads the wall
//! clock only for the timing figures of `sim_stats`.
//!
//! The scenario's crash schedule (`[faults]`) is played as over Zenoh: an agent that
//! meets its crash in a frame is dropped (its liveliness "token" goes, for the simulator
//! and the coordinator); at its restart tick a fresh agent core takes over, with the
//! task state the coordinator's `state` queryable would serve.

use agent::inbox::{Arrival, Inbox};
use agent::Agent;
use coordinator::Coordinator;
use protocol::keys::Keys;
use protocol::{encode, Clock, Density, RejectCounter, Scenario, SimStats, Task, TaskState, WorldFrame};
use simulator::lockstep::Gate;
use simulator::Simulator;
use std::time::Instant;

/// Where the harness's messages go: `(key, payload)` in publication order.
pub type Sink<'a> = dyn FnMut(&str, &[u8]) -> Result<(), String> + 'a;

struct AgentCore {
    agent: Agent,
    inbox: Inbox,
    rejects: RejectCounter,
}

impl AgentCore {
    fn new(id: u32, sc: &Scenario) -> Self {
        let mut agent = Agent::new(id, sc);
        agent.time_with(crate::wall_clock);
        Self { agent, inbox: Inbox::for_robot(Clock::Lockstep, id, sc), rejects: RejectCounter::default() }
    }
}

/// One robot's agent (none while it is down) and its keys (built once, not per tick).
struct Slot {
    id: u32,
    cmd_key: String,
    status_key: String,
    core: Option<AgentCore>,
}

/// One run's cores and their wiring.
pub struct Harness {
    sc: Scenario,
    keys: Keys,
    sim: Simulator,
    coordinator: Coordinator,
    agents: Vec<Slot>,
    max_ticks: u64,
    /// The newest acknowledged tick and density (the coordinator's task state).
    last_ack: u64,
    last_density: Option<Density>,
}

impl Harness {
    pub fn new(sc: &Scenario, keys: Keys) -> Self {
        let agents = (0..sc.robots.len() as u32)
            .map(|id| Slot {
                id,
                cmd_key: keys.cmd(id),
                status_key: keys.status(id),
                core: Some(AgentCore::new(id, sc)),
            })
            .collect();
        Self {
            sim: Simulator::new(sc, keys.clone(), Clock::Lockstep),
            coordinator: Coordinator::new(sc.clone()).with_run(keys.run()),
            sc: sc.clone(),
            keys,
            agents,
            max_ticks: sc.time.max_ticks() + 100,
            last_ack: 0,
            last_density: None,
        }
    }

    fn tasks(&mut self, key: &str, bytes: &[u8]) {
        for c in self.agents.iter_mut().filter_map(|a| a.core.as_mut()) {
            if let Some(t) = c.rejects.decode::<Task>(key, bytes) {
                if let Err(why) = c.inbox.task(t) {
                    c.rejects.reject(key, why);
                }
            }
        }
    }

    /// Agents whose restart by the crash schedule falls on this tick come up, with the
    /// coordinator's task state (as its `state` queryable would serve it).
    fn restarts(&mut self) {
        let (t, tick_s) = (self.sim.time_s(), self.sc.time.tick_s);
        for i in 0..self.agents.len() {
            let id = self.agents[i].id;
            if self.agents[i].core.is_some() || !self.sc.faults.restarts(id, t, tick_s) {
                continue;
            }
            let mut core = AgentCore::new(id, &self.sc);
            let state =
                encode(&TaskState { task: self.coordinator.task(self.last_ack), density: self.last_density.clone() });
            if let Some(st) = core.rejects.decode::<TaskState>(&self.keys.state(), &state) {
                let _ = core.inbox.task(st.task);
                if let Some(d) = st.density {
                    let _ = core.inbox.density(d);
                }
            }
            self.agents[i].core = Some(core);
            self.sim.on_alive("agent", &id.to_string(), true);
            self.coordinator.on_agent(id, true);
        }
    }

    /// Runs to the coordinator's summary; every message goes through `sink`.
    pub fn run(mut self, sink: &mut Sink<'_>) -> Result<SimStats, String> {
        let started = Instant::now();
        let now = || started.elapsed().as_secs_f64();
        for a in &self.agents {
            self.sim.on_alive("agent", &a.id.to_string(), true);
        }
        self.sim.on_alive("coordinator", "0", true);
        let k = self.keys.clone();
        let (task_key, density_key, tick_key, frame_key) = (k.task(), k.density(), k.tick(), k.frame());
        let task = self.coordinator.initial_task();
        let bytes = encode(&task);
        sink(&task_key, &bytes)?;
        self.tasks(&task_key, &bytes);
        for a in task.assignments() {
            sink(&k.assign(a.robot), &encode(&a))?;
        }
        // The density of each tick reaches the agents in its frame (the simulator relays
        // the acknowledgement's); its own key is for recorders and real-time agents.
        let ack = self.coordinator.initial_ack();
        if let Some(d) = &ack.density {
            sink(&density_key, &encode(d))?;
            self.last_density = Some(d.clone());
        }
        let bytes = encode(&ack);
        sink(&tick_key, &bytes)?;
        self.sim.on_ack(&tick_key, &bytes);
        self.sim.ready().map_err(|e| format!("start-up: {e}"))?;

        let mut rtt = Vec::new();
        let mut step_ms = Vec::new();
        let t0 = Instant::now();
        loop {
            self.restarts();
            let tick = self.sim.tick();
            let frame = encode(&self.sim.frame(now()));
            sink(&frame_key, &frame)?;
            if let Some(step) = self.coordinator.on_frame(&frame_key, &frame) {
                if let Some(s) = &step.summary {
                    let bytes = encode(s);
                    sink(&k.summary(), &bytes)?;
                    self.sim.on_summary(&k.summary(), &bytes);
                }
                if let Some(t) = &step.task {
                    let bytes = encode(t);
                    sink(&task_key, &bytes)?;
                    self.tasks(&task_key, &bytes);
                    for a in t.assignments() {
                        sink(&k.assign(a.robot), &encode(&a))?;
                    }
                }
                if let Some(d) = &step.ack.density {
                    sink(&density_key, &encode(d))?;
                    self.last_density = Some(d.clone());
                }
                let bytes = encode(&step.ack);
                sink(&tick_key, &bytes)?;
                self.sim.on_ack(&tick_key, &bytes);
                self.last_ack = step.ack.seq;
            }
            for i in 0..self.agents.len() {
                let a = &mut self.agents[i];
                let Some(c) = a.core.as_mut() else { continue };
                let Some(f) = c.rejects.decode::<WorldFrame>(&frame_key, &frame) else { continue };
                match c.inbox.frame(f) {
                    Ok(Arrival::Queued) => {}
                    Ok(Arrival::Lost) => continue,
                    Ok(Arrival::Down) => {
                        if c.inbox.has_answered() {
                            a.core = None;
                            let id = a.id;
                            self.sim.on_alive("agent", &id.to_string(), false);
                            self.coordinator.on_agent(id, false);
                        }
                        continue;
                    }
                    Err(why) => {
                        c.rejects.reject(&frame_key, why);
                        continue;
                    }
                }
                let Some(r) = c.inbox.take() else { continue };
                let answer = c.agent.answer(&r.frame, r.task, r.density, &c.rejects);
                let cmd = encode(&answer.cmd);
                sink(&a.cmd_key, &cmd)?;
                self.sim.on_command(&a.cmd_key, &cmd, now());
                if let Some(st) = &answer.status {
                    let bytes = encode(st);
                    sink(&a.status_key, &bytes)?;
                    self.coordinator.on_status(&a.status_key, &bytes);
                }
            }
            if self.sim.summary().is_some() {
                break;
            }
            match self.sim.gate(now()) {
                Gate::Step { missing } if missing.is_empty() => {}
                // In one thread every input of a tick is in before its gate is asked:
                // a core that did not answer is a fault of the run, not a late message.
                Gate::Step { missing } => return Err(format!("tick {tick}: agents {missing:?} did not answer")),
                Gate::Wait => return Err(format!("tick {tick}: {}", self.sim.waiting_for())),
            }
            if let Some(r) = self.sim.apply(now()) {
                rtt.push(r * 1e3);
            }
            if tick >= self.max_ticks {
                return Err(format!("no summary from the coordinator after {tick} ticks"));
            }
            let s0 = Instant::now();
            self.sim.step();
            step_ms.push(s0.elapsed().as_secs_f64() * 1e3);
        }
        let stats = self.sim.stats(t0.elapsed().as_secs_f64(), &mut rtt, &mut step_ms);
        sink(&k.sim_stats(), &encode(&stats))?;
        Ok(stats)
    }
}
