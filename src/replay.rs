//! `pushswarm replay RUN.mcap`: re-runs fresh agent and coordinator cores over the
//! inputs a run recorded and compares their outputs with the recorded ones, byte for
//! byte (copper-rs's resimulation and dora-rs's recorded-input tests are the models).
//!
//! Each agent gets the recorded frames, tasks and densities in file order through its
//! own [`Inbox`], so it answers each frame under the inputs that frame named whatever
//! order the recorder saw them in; its commands are compared with the recorded ones of
//! the same robot and tick, its statuses likewise. The coordinator gets the recorded
//! frames and statuses; its acknowledgements, tasks, densities and summary are compared.
//!
//! Wall-clock figures differ between any two runs and are blanked on both sides before
//! comparing: a status's planning and MPC solve times, and the summary's metrics named
//! in [`protocol::WALL_CLOCK_METRICS`]. An output that the recording does not hold
//! because the run ended (an answer to the final frame, sent as the recorder closed) is
//! counted, not a difference.

use agent::inbox::{Arrival, Inbox};
use agent::Agent;
use coordinator::Coordinator;
use protocol::keys::Keys;
use protocol::{decode, encode, AgentStatus, Clock, RunSummary, Scenario, Task, TickAck, WorldFrame};
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;

/// Which cores to re-run.
#[derive(Debug, Clone, Default)]
pub struct ReplayOptions {
    /// Only this robot's agent (and not the coordinator).
    pub robot: Option<u32>,
    /// Replay against this scenario instead of the recorded one (a changed parameter:
    /// where does the run depart from the recording?).
    pub scenario: Option<Scenario>,
}

/// The first output that differs.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    /// The tick of the frame the output answers.
    pub tick: u64,
    /// `agent N` or `coordinator`.
    pub role: String,
    pub topic: String,
    pub recorded: String,
    pub replayed: String,
}

impl std::fmt::Display for Difference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "tick {}: {} on {}\n  recorded: {}\n  replayed: {}",
            self.tick, self.role, self.topic, self.recorded, self.replayed
        )
    }
}

/// What a replay found.
#[derive(Debug, Clone, Default)]
pub struct ReplayReport {
    /// Outputs compared with a recorded one.
    pub compared: u64,
    /// Outputs that differed.
    pub differing: u64,
    /// Replayed outputs the recording does not hold (the run ended first).
    pub unrecorded: u64,
    /// Recorded outputs that the replay did not produce.
    pub missing: u64,
    /// The earliest difference by tick.
    pub first: Option<Difference>,
}

impl ReplayReport {
    pub fn identical(&self) -> bool {
        self.differing == 0 && self.missing == 0
    }

    /// Keeps `d` if it is the earliest difference so far.
    fn earliest(&mut self, d: Difference) {
        if self.first.as_ref().is_none_or(|f| d.tick < f.tick) {
            self.first = Some(d);
        }
    }

    /// A recorded output the replay did not produce.
    fn not_replayed(&mut self, tick: u64, role: &str, topic: &str, recorded: &[u8], replayed: &str) {
        self.missing += 1;
        self.earliest(Difference {
            tick,
            role: role.into(),
            topic: topic.into(),
            recorded: String::from_utf8_lossy(recorded).into(),
            replayed: replayed.into(),
        });
    }

    fn compare(&mut self, tick: u64, role: &str, topic: &str, recorded: Option<Vec<u8>>, replayed: &[u8]) {
        match recorded {
            None => self.unrecorded += 1,
            Some(r) => {
                self.compared += 1;
                if r != replayed {
                    self.differing += 1;
                    self.earliest(Difference {
                        tick,
                        role: role.into(),
                        topic: topic.into(),
                        recorded: String::from_utf8_lossy(&r).into(),
                        replayed: String::from_utf8_lossy(replayed).into(),
                    });
                }
            }
        }
    }
}

/// One message of a recording.
struct Recorded {
    topic: String,
    data: Vec<u8>,
}

/// The scenario and messages of a recording, and the run's keys.
fn read(path: &Path) -> Result<(Scenario, Keys, Vec<Recorded>), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let err = |e: mcap::McapError| format!("{}: {e}", path.display());
    let summary =
        mcap::Summary::read(&bytes).map_err(err)?.ok_or_else(|| format!("{}: no summary section", path.display()))?;
    let mut scenario = None;
    for idx in summary.metadata_indexes.iter().filter(|i| i.name == "scenario") {
        let m = mcap::read::metadata(&bytes, idx).map_err(err)?;
        if let Some(json) = m.metadata.get("json") {
            scenario = Some(serde_json::from_str::<Scenario>(json).map_err(|e| format!("recorded scenario: {e}"))?);
        }
    }
    let scenario = scenario.ok_or_else(|| format!("{}: no recorded scenario", path.display()))?;
    for idx in summary.metadata_indexes.iter().filter(|i| i.name == "run") {
        let m = mcap::read::metadata(&bytes, idx).map_err(err)?;
        if m.metadata.get("clock").map(String::as_str) == Some(crate::recorder::CLOCK_REALTIME) {
            return Err(format!(
                "{}: recorded in real time (a lab, a virtual lab or --realtime run): replay needs a lockstep \
                 recording, where every agent answered every tick; in real time agents act on the newest \
                 frame, so there is no tick-by-tick input to replay",
                path.display()
            ));
        }
    }
    let mut msgs = Vec::new();
    for m in mcap::MessageStream::new(&bytes).map_err(err)? {
        let m = m.map_err(err)?;
        msgs.push(Recorded { topic: m.channel.topic.clone(), data: m.data.into_owned() });
    }
    let run = msgs
        .iter()
        .find_map(|m| m.topic.strip_suffix("/frame").and_then(|r| r.strip_prefix("pushswarm/")))
        .ok_or_else(|| format!("{}: no frames recorded", path.display()))?;
    Ok((scenario, Keys::new(run)?, msgs))
}

/// A status with what the transport decides blanked: its wall-clock figures, and the
/// count of messages the live agent rejected (a replay sees only what was recorded).
fn timeless_status(bytes: &[u8]) -> Vec<u8> {
    match decode::<AgentStatus>(bytes) {
        Ok(mut s) => {
            if let Some(r) = &mut s.report {
                r.blank_wall_clock();
            }
            s.rejected_messages = 0;
            s.rejected_by_reason.clear();
            encode(&s)
        }
        Err(_) => bytes.to_vec(),
    }
}

/// A summary with what the transport decides blanked: the launcher's fields, and the
/// pushing robot's report, which is the newest status the coordinator had heard when the
/// run ended (statuses are not in the lockstep: over Zenoh their arrival against the
/// frames varies).
fn timeless_summary(bytes: &[u8]) -> Vec<u8> {
    match decode::<RunSummary>(bytes) {
        Ok(mut s) => {
            s.metrics.report = None;
            s.metrics.force_qp_median_us = None;
            s.metrics.force_qp_p99_us = None;
            // Liveliness and strays are not recorded: the replay cannot see them.
            s.agent_events.clear();
            s.rejected_by_reason.clear();
            s.wall_time_s = 0.0;
            s.processes = None;
            encode(&s)
        }
        Err(_) => bytes.to_vec(),
    }
}

/// A message's top-level integer field `name` (its tick, whatever its type).
fn field_u64(bytes: &[u8], name: &str) -> Option<u64> {
    serde_json::from_slice::<serde_json::Value>(bytes).ok().and_then(|v| v[name].as_u64())
}

/// Replays the recording at `path`.
pub fn replay(path: &Path, opts: &ReplayOptions) -> Result<ReplayReport, String> {
    let (recorded_sc, keys, msgs) = read(path)?;
    let sc = match opts.scenario.clone() {
        Some(mut s) => {
            s.seed = recorded_sc.seed;
            s
        }
        None => recorded_sc,
    };
    let n = sc.robots.len() as u32;
    let robots: Vec<u32> = match opts.robot {
        Some(r) if r < n => vec![r],
        Some(r) => return Err(format!("robot {r} is not in the recorded scenario ({n} robots)")),
        None => (0..n).collect(),
    };
    let mut report = ReplayReport::default();

    // Recorded outputs, by (robot, tick) for agents and in order for the coordinator.
    let mut cmds: BTreeMap<(u32, u64), Vec<u8>> = BTreeMap::new();
    let mut statuses: BTreeMap<(u32, u64), Vec<u8>> = BTreeMap::new();
    let mut acks: BTreeMap<u64, Vec<u8>> = BTreeMap::new();
    let mut densities: BTreeMap<u64, Vec<u8>> = BTreeMap::new();
    let mut tasks: VecDeque<Vec<u8>> = VecDeque::new();
    let mut summary: Option<Vec<u8>> = None;
    for m in &msgs {
        let seq = || field_u64(&m.data, "seq");
        if let Some((id, leaf)) = keys.parse_robot(&m.topic) {
            if let Some(s) = seq() {
                match leaf {
                    "cmd" => cmds.insert((id, s), m.data.clone()),
                    "status" => statuses.insert((id, s), timeless_status(&m.data)),
                    _ => None,
                };
            }
        } else if m.topic == keys.tick() {
            seq().map(|s| acks.insert(s, m.data.clone()));
        } else if m.topic == keys.density() {
            seq().map(|s| densities.insert(s, m.data.clone()));
        } else if m.topic == keys.task() {
            tasks.push_back(m.data.clone());
        } else if m.topic == keys.summary() {
            summary.get_or_insert_with(|| timeless_summary(&m.data));
        }
    }

    // Agents: every recorded input a lockstep agent takes, in file order (the frames,
    // which carry their density, and the tasks).
    for &id in &robots {
        let mut agent = Agent::new(id, &sc);
        let mut inbox = Inbox::for_robot(Clock::Lockstep, id, &sc);
        let role = format!("agent {id}");
        let none = protocol::RejectCounter::default();
        for m in &msgs {
            if m.topic == keys.frame() {
                match decode::<WorldFrame>(&m.data).map(|f| inbox.frame(f)) {
                    Ok(Ok(Arrival::Queued)) => {}
                    // A crash by the schedule: the agent that restarts is a fresh one.
                    Ok(Ok(Arrival::Down)) if inbox.has_answered() => {
                        agent = Agent::new(id, &sc);
                        continue;
                    }
                    _ => continue,
                }
            } else if m.topic == keys.task() {
                if let Ok(t) = decode::<Task>(&m.data) {
                    let _ = inbox.task(t);
                }
            } else {
                continue;
            }
            if let Some(r) = inbox.take() {
                let a = agent.answer(&r.frame, r.task, r.density, &none);
                let tick = a.cmd.seq;
                report.compare(tick, &role, &keys.cmd(id), cmds.remove(&(id, tick)), &encode(&a.cmd));
                if let Some(st) = &a.status {
                    let mine = timeless_status(&encode(st));
                    report.compare(tick, &role, &keys.status(id), statuses.remove(&(id, tick)), &mine);
                }
            }
        }
        let left = cmds.range((id, 0)..=(id, u64::MAX)).map(|(k, c)| (k, c, keys.cmd(id), "(no command)"));
        let left_st = statuses.range((id, 0)..=(id, u64::MAX)).map(|(k, c)| (k, c, keys.status(id), "(no status)"));
        for ((_, tick), recorded, topic, replayed) in left.chain(left_st) {
            report.not_replayed(*tick, &role, &topic, recorded, replayed);
        }
    }
    if opts.robot.is_some() {
        return Ok(report);
    }

    // The coordinator: the recorded frames and statuses.
    let mut c = Coordinator::new(sc.clone()).with_run(keys.run());
    let role = "coordinator";
    let mut next_task = |report: &mut ReplayReport, tick: u64, t: &Task| {
        report.compare(tick, role, &keys.task(), tasks.pop_front(), &encode(t));
    };
    next_task(&mut report, 0, &c.initial_task());
    if let Some(d) = c.initial_density() {
        report.compare(0, role, &keys.density(), densities.remove(&0), &encode(&d));
    }
    report.compare(0, role, &keys.tick(), acks.remove(&0), &encode(&c.initial_ack()));
    for m in &msgs {
        if keys.parse_robot(&m.topic).is_some_and(|(_, leaf)| leaf == "status") {
            c.on_status(&m.topic, &m.data);
            continue;
        }
        if m.topic != keys.frame() {
            continue;
        }
        let Ok(f) = decode::<WorldFrame>(&m.data) else { continue };
        let Some(step) = c.on_frame(&m.topic, &m.data) else { continue };
        if let Some(s) = &step.summary {
            report.compare(f.seq, role, &keys.summary(), summary.take(), &timeless_summary(&encode(s)));
        }
        if let Some(t) = &step.task {
            next_task(&mut report, f.seq, t);
        }
        if let Some(d) = &step.ack.density {
            report.compare(f.seq, role, &keys.density(), densities.remove(&d.seq), &encode(d));
        }
        let ack: &TickAck = &step.ack;
        report.compare(f.seq, role, &keys.tick(), acks.remove(&ack.seq), &encode(ack));
    }
    // What the coordinator published and the replay did not.
    for (tick, a) in &acks {
        report.not_replayed(*tick, role, &keys.tick(), a, "(no acknowledgement)");
    }
    for (tick, d) in &densities {
        report.not_replayed(*tick, role, &keys.density(), d, "(no density)");
    }
    for t in &tasks {
        report.not_replayed(field_u64(t, "seq").unwrap_or(0), role, &keys.task(), t, "(no task)");
    }
    if let Some(s) = &summary {
        let tick = field_u64(s, "ticks");
        report.not_replayed(tick.unwrap_or(0), role, &keys.summary(), s, "(no summary)");
    }
    Ok(report)
}
