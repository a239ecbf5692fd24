//! The transport-free harness (DESIGN.md §3, `--transport none`): the coordinator, every
//! agent and the simulator as cores in one thread, in lockstep, with no Zenoh and no
//! async runtime. Each message is encoded once, handed to the sink under its wire key
//! (the recorder writes it into `run.mcap`), and decoded by each core that subscribes to
//! that key, so the bytes are the wire's and the frames are those of a Zenoh run with
//! the same seed, byte for byte.
//!
//! A tick, in the order the Zenoh roles see it: the simulator's frame k; the
//! coordinator's summary, task, density of k + 1 and acknowledgement; every agent's
//! command and status for frame k; the simulator's step. The harness reads the wall
//! clock only for the timing figures of `sim_stats`.

use agent::inbox::Inbox;
use agent::Agent;
use coordinator::Coordinator;
use protocol::keys::Keys;
use protocol::{encode, AgentStatus, Clock, Density, RejectCounter, Scenario, SimStats, Task, WorldFrame};
use simulator::lockstep::Gate;
use simulator::Simulator;
use std::time::Instant;

/// Where the harness's messages go: `(key, payload)` in publication order.
pub type Sink<'a> = dyn FnMut(&str, &[u8]) -> Result<(), String> + 'a;

struct AgentCore {
    id: u32,
    /// Its command and status keys (built once, not per tick).
    cmd_key: String,
    status_key: String,
    agent: Agent,
    inbox: Inbox,
    rejects: RejectCounter,
}

/// One run's cores and their wiring.
pub struct Harness {
    keys: Keys,
    sim: Simulator,
    coordinator: Coordinator,
    coordinator_rejects: RejectCounter,
    agents: Vec<AgentCore>,
    max_ticks: u64,
}

impl Harness {
    pub fn new(sc: &Scenario, keys: Keys) -> Self {
        let agents = (0..sc.robots.len() as u32)
            .map(|id| AgentCore {
                id,
                cmd_key: keys.cmd(id),
                status_key: keys.status(id),
                agent: {
                    let mut a = Agent::new(id, sc);
                    a.time_with(crate::wall_clock);
                    a
                },
                inbox: Inbox::new(Clock::Lockstep),
                rejects: RejectCounter::default(),
            })
            .collect();
        Self {
            sim: Simulator::new(sc, keys.clone(), Clock::Lockstep),
            keys,
            coordinator: Coordinator::new(sc.clone()),
            coordinator_rejects: RejectCounter::default(),
            agents,
            max_ticks: sc.time.max_ticks() + 100,
        }
    }

    fn tasks(&mut self, key: &str, bytes: &[u8]) {
        for a in &mut self.agents {
            if let Some(t) = a.rejects.decode::<Task>(key, bytes) {
                a.inbox.task(t);
            }
        }
    }

    fn densities(&mut self, key: &str, bytes: &[u8]) {
        for a in &mut self.agents {
            if let Some(d) = a.rejects.decode::<Density>(key, bytes) {
                a.inbox.density(d);
            }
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
        let bytes = encode(&self.coordinator.initial_task());
        sink(&task_key, &bytes)?;
        self.tasks(&task_key, &bytes);
        if let Some(d) = self.coordinator.initial_density() {
            let bytes = encode(&d);
            sink(&density_key, &bytes)?;
            self.densities(&density_key, &bytes);
        }
        let bytes = encode(&self.coordinator.initial_ack());
        sink(&tick_key, &bytes)?;
        self.sim.on_ack(&tick_key, &bytes);
        self.sim.ready().map_err(|e| format!("start-up: {e}"))?;

        let mut rtt = Vec::new();
        let mut step_ms = Vec::new();
        let t0 = Instant::now();
        loop {
            let tick = self.sim.tick();
            let frame = encode(&self.sim.frame(now()));
            sink(&frame_key, &frame)?;
            if let Some(f) = self.coordinator_rejects.decode::<WorldFrame>(&frame_key, &frame) {
                let step = self.coordinator.step(&f);
                if let Some(s) = &step.summary {
                    let bytes = encode(s);
                    sink(&k.summary(), &bytes)?;
                    self.sim.on_summary(&k.summary(), &bytes);
                }
                if let Some(t) = &step.task {
                    let bytes = encode(t);
                    sink(&task_key, &bytes)?;
                    self.tasks(&task_key, &bytes);
                }
                if let Some(d) = &step.density {
                    let bytes = encode(d);
                    sink(&density_key, &bytes)?;
                    self.densities(&density_key, &bytes);
                }
                let bytes = encode(&step.ack);
                sink(&tick_key, &bytes)?;
                self.sim.on_ack(&tick_key, &bytes);
            }
            for i in 0..self.agents.len() {
                let a = &mut self.agents[i];
                let Some(f) = a.rejects.decode::<WorldFrame>(&frame_key, &frame) else { continue };
                a.inbox.frame(f);
                let rejected = a.rejects.count();
                let Some(r) = a.inbox.take() else { continue };
                let answer = a.agent.answer(&r.frame, r.task, r.density, rejected);
                let cmd = encode(&answer.cmd);
                sink(&a.cmd_key, &cmd)?;
                self.sim.on_command(&a.cmd_key, &cmd, now());
                if let Some(st) = &answer.status {
                    let bytes = encode(st);
                    sink(&a.status_key, &bytes)?;
                    if let Some(st) = self.coordinator_rejects.decode::<AgentStatus>(&a.status_key, &bytes) {
                        self.coordinator.on_status(&st);
                    }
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
