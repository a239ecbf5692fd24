//! The `simulator` role: the plant and the motion-capture stand-in, paced by the
//! lockstep clock or the wall clock.

use super::{Clock, STARTUP_PATIENCE};
use crate::bus::{self, Error};
use protocol::keys::Keys;
use protocol::{encode, RejectCounter, Scenario, SimStats, Task, WheelCommand};
use simulator::lockstep::{Gate, Lockstep, Watchdog};
use simulator::{Mocap, Plant};
use std::collections::BTreeSet;
use std::time::{Duration, Instant};
use zenoh::Session;

enum Msg {
    Cmd(String, Vec<u8>),
    Task(String, Vec<u8>),
    Summary,
    Alive(String, bool),
}

/// Median and 99th percentile of a sample (sorts it).
pub fn median_p99(v: &mut [f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.99))
}

struct State {
    plant: Plant,
    lockstep: Lockstep,
    watchdog: Watchdog,
    rejects: RejectCounter,
    answered: Vec<bool>,
    last_answer: Instant,
    summary: bool,
    coordinator_up: bool,
    first_task: bool,
    agents: BTreeSet<u32>,
}

impl State {
    fn handle(&mut self, keys: &Keys, m: Msg, clock: Clock, started: Instant) {
        match m {
            Msg::Cmd(k, b) => {
                let Some(c) = self.rejects.decode::<WheelCommand>(&k, &b) else { return };
                if keys.parse_robot(&k).map(|(id, _)| id) != Some(c.robot) {
                    tracing::warn!(key = %k, robot = c.robot, "command names another robot: rejected");
                    return;
                }
                match clock {
                    Clock::Lockstep => {
                        if self.lockstep.command(c.robot, c.seq) {
                            self.plant.set_command(c.robot, c.left_rad_s, c.right_rad_s);
                            if let Some(a) = self.answered.get_mut(c.robot as usize) {
                                *a = true;
                            }
                            self.last_answer = Instant::now();
                        }
                    }
                    Clock::Realtime => {
                        self.plant.set_command(c.robot, c.left_rad_s, c.right_rad_s);
                        self.watchdog.fed(c.robot, started.elapsed().as_secs_f64());
                    }
                }
            }
            Msg::Task(k, b) => {
                if let Some(t) = self.rejects.decode::<Task>(&k, &b) {
                    self.first_task = true;
                    self.lockstep.task(t.seq);
                }
            }
            Msg::Summary => self.summary = true,
            Msg::Alive(k, up) => match keys.parse_alive(&k) {
                Some(("agent", id)) => {
                    if let Ok(id) = id.parse::<u32>() {
                        self.lockstep.set_live(id, up);
                        if up {
                            self.agents.insert(id);
                        } else {
                            self.agents.remove(&id);
                        }
                    }
                }
                Some(("coordinator", _)) => self.coordinator_up = up,
                _ => {}
            },
        }
    }
}

/// Runs the plant until the coordinator's summary; publishes and returns timing figures.
pub async fn run(s: Session, keys: Keys, scenario: Scenario, clock: Clock) -> Result<SimStats, Error> {
    let n = scenario.robots.len();
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let _cmds = bus::forward(&s, keys.all_cmds(), tx.clone(), Msg::Cmd).await?;
    let _tasks = bus::forward(&s, keys.task(), tx.clone(), Msg::Task).await?;
    let _summary = bus::forward(&s, keys.summary(), tx.clone(), |_, _| Msg::Summary).await?;
    let _alive = bus::forward_liveliness(&s, keys.all_alive(), tx, Msg::Alive).await?;
    let frame_pub = bus::publisher(&s, keys.frame()).await?;
    let stats_pub = bus::publisher(&s, keys.sim_stats()).await?;
    let _token = s.liveliness().declare_token(keys.alive("simulator", "0")).await?;

    let mut st = State {
        plant: Plant::new(&scenario),
        lockstep: Lockstep::new(scenario.time.lockstep_timeout_s),
        watchdog: Watchdog::new(n, scenario.time.watchdog_s),
        rejects: RejectCounter::default(),
        answered: vec![false; n],
        last_answer: Instant::now(),
        summary: false,
        coordinator_up: false,
        first_task: false,
        agents: BTreeSet::new(),
    };
    let mut mocap = Mocap::new(&scenario.noise, scenario.seed);
    let started = Instant::now();

    // Start-up: every agent and the coordinator live, and the task for tick 0 out.
    let deadline = tokio::time::Instant::now() + STARTUP_PATIENCE;
    while st.agents.len() < n || !st.coordinator_up || !st.first_task {
        match tokio::time::timeout_at(deadline, rx.recv()).await {
            Ok(Some(m)) => st.handle(&keys, m, clock, started),
            Ok(None) => return Err("bus closed during start-up".into()),
            Err(_) => {
                let missing: Vec<u32> = (0..n as u32).filter(|i| !st.agents.contains(i)).collect();
                return Err(format!(
                    "start-up: agents {missing:?} not live, coordinator {}, first task {}",
                    st.coordinator_up, st.first_task
                )
                .into());
            }
        }
    }

    let tick = Duration::from_secs_f64(scenario.time.tick_s);
    let max_ticks = scenario.time.max_ticks() + 100;
    let mut rtt = Vec::with_capacity(max_ticks.min(1 << 20) as usize);
    let mut step_ms = Vec::with_capacity(rtt.capacity());
    let t0 = Instant::now();
    loop {
        let k = st.plant.tick();
        let frame = mocap.observe(st.plant.frame());
        let published = Instant::now();
        frame_pub.put(encode(&frame)).await?;
        match clock {
            Clock::Lockstep => {
                st.lockstep.begin(k, started.elapsed().as_secs_f64());
                st.answered.iter_mut().for_each(|a| *a = false);
                loop {
                    match st.lockstep.gate(started.elapsed().as_secs_f64()) {
                        Gate::Step { .. } => break,
                        Gate::Wait => {
                            let wait = Duration::from_secs_f64(scenario.time.lockstep_timeout_s);
                            match tokio::time::timeout(wait, rx.recv()).await {
                                Ok(Some(m)) => st.handle(&keys, m, clock, started),
                                Ok(None) => return Err("bus closed".into()),
                                Err(_) => {}
                            }
                            if st.summary {
                                break;
                            }
                        }
                    }
                }
                // Robots that did not answer this tick hold still.
                for r in 0..n {
                    if !st.answered[r] {
                        st.plant.hold(r as u32);
                    }
                }
                if st.answered.iter().all(|a| *a) {
                    rtt.push((st.last_answer - published).as_secs_f64() * 1e3);
                }
            }
            Clock::Realtime => {
                let next = t0 + tick * (k as u32 + 1);
                while let Ok(m) = tokio::time::timeout_at(next.into(), rx.recv()).await {
                    match m {
                        Some(m) => st.handle(&keys, m, clock, started),
                        None => return Err("bus closed".into()),
                    }
                }
                let now = started.elapsed().as_secs_f64();
                let stale: Vec<u32> = st.watchdog.stale(now).collect();
                for r in stale {
                    st.plant.hold(r);
                }
            }
        }
        // Drain what arrived with the last answer (the summary may be among it).
        while let Ok(m) = rx.try_recv() {
            st.handle(&keys, m, clock, started);
        }
        if st.summary {
            break;
        }
        if k >= max_ticks {
            return Err(format!("no summary from the coordinator after {k} ticks").into());
        }
        let s0 = Instant::now();
        st.plant.step();
        step_ms.push(s0.elapsed().as_secs_f64() * 1e3);
    }
    let wall = t0.elapsed().as_secs_f64();
    let ticks = st.plant.tick();
    let (rtt_med, rtt_p99) = median_p99(&mut rtt);
    let (step_med, _) = median_p99(&mut step_ms);
    let stats = SimStats {
        ticks,
        wall_s: wall,
        ticks_per_s: ticks as f64 / wall.max(1e-9),
        real_time_factor: st.plant.time_s() / wall.max(1e-9),
        round_trip_median_ms: rtt_med,
        round_trip_p99_ms: rtt_p99,
        step_median_ms: step_med,
        lockstep_timeouts: st.lockstep.timeouts,
        late_commands: st.lockstep.late,
        rejected_messages: st.rejects.count(),
    };
    stats_pub.put(encode(&stats)).await?;
    Ok(stats)
}
