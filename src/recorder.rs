//! The recorder: every message of a run into one MCAP file (topic = key expression,
//! `json` messages with `jsonschema` schemas generated from the protocol types), plus a
//! Foxglove scene channel. Chunks are flushed at least once a second so a killed run
//! leaves a readable file.

use crate::scene;
use mechanics::P2;
use protocol::scenario::Scenario;
use protocol::{AgentStatus, RunSummary, SimStats, Task, WorldFrame};
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::time::{Duration, Instant};

type Error = Box<dyn std::error::Error + Send + Sync>;

/// What a run looked like, for plots and the console.
#[derive(Debug, Default, Clone)]
pub struct Trajectories {
    /// Per robot, its position at every frame.
    pub robots: Vec<Vec<P2>>,
    /// Per object, its pose [x, y, θ] at every frame.
    pub objects: Vec<Vec<[f64; 3]>>,
    /// Planned object paths announced by pushing behaviours, in order (re-plans too).
    pub references: Vec<Vec<P2>>,
}

/// The kinds of message on the bus, by key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Kind {
    Frame,
    Task,
    Targets,
    Tick,
    Density,
    Summary,
    SimStats,
    Cmd,
    Status,
    Other,
}

fn kind_of(root: &str, key: &str) -> Kind {
    let Some(rest) = key.strip_prefix(root).and_then(|r| r.strip_prefix('/')) else { return Kind::Other };
    match rest {
        "frame" => Kind::Frame,
        "task" => Kind::Task,
        "targets" => Kind::Targets,
        "tick" => Kind::Tick,
        "density" => Kind::Density,
        "summary" => Kind::Summary,
        "sim_stats" => Kind::SimStats,
        r if r.starts_with("robot/") && r.ends_with("/cmd") => Kind::Cmd,
        r if r.starts_with("robot/") && r.ends_with("/status") => Kind::Status,
        _ => Kind::Other,
    }
}

/// The registry's name and schema of a kind of message.
fn schema(kind: Kind) -> Option<(String, Vec<u8>)> {
    let short = match kind {
        Kind::Frame => "WorldFrame",
        Kind::Task => "Task",
        Kind::Targets => "Targets",
        Kind::Tick => "TickAck",
        Kind::Density => "Density",
        Kind::Summary => "RunSummary",
        Kind::SimStats => "SimStats",
        Kind::Cmd => "WheelCommand",
        Kind::Status => "AgentStatus",
        Kind::Other => return None,
    };
    let s = protocol::schemas::message(short)?;
    Some((protocol::schemas::name(short), serde_json::to_vec(&s).ok()?))
}

#[derive(Deserialize)]
struct Stamp {
    time_s: Option<f64>,
}

pub struct Recorder {
    w: mcap::Writer<BufWriter<File>>,
    root: String,
    schemas: HashMap<Kind, u16>,
    channels: HashMap<String, u16>,
    seqs: HashMap<u16, u32>,
    scene: u16,
    scenario: Scenario,
    outlines: Vec<Vec<P2>>,
    last_flush: Instant,
    last_task: Option<protocol::TaskKind>,
    pub trajectories: Trajectories,
    pub summary: Option<RunSummary>,
    pub stats: Option<SimStats>,
    pub frames: u64,
    pub last_frame_time_s: f64,
    /// The tick of the last frame recorded.
    last_seq: Option<u64>,
    /// Robots whose newest status says they are done (`arrived`).
    pub arrived: Vec<bool>,
    pub rejected: protocol::RejectCounter,
}

fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

impl Recorder {
    pub fn create(path: &Path, root: &str, scenario: &Scenario) -> Result<Self, Error> {
        let file = BufWriter::new(File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?);
        let mut w = mcap::WriteOptions::new()
            .profile("pushswarm")
            .library(concat!("pushswarm ", env!("CARGO_PKG_VERSION")))
            .create(file)?;
        let mut meta = BTreeMap::new();
        meta.insert("json".to_string(), serde_json::to_string(scenario)?);
        w.write_metadata(&mcap::records::Metadata { name: "scenario".into(), metadata: meta })?;
        let scene_schema = w.add_schema(scene::SCHEMA_NAME, "jsonschema", &serde_json::to_vec(&scene::schema())?)?;
        let scene = w.add_channel(scene_schema, scene::TOPIC, "json", &BTreeMap::new())?;
        let mut r = Self {
            w,
            root: root.to_string(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            seqs: HashMap::new(),
            scene,
            outlines: scenario.objects.iter().map(|o| o.shape.outline()).collect(),
            scenario: scenario.clone(),
            last_flush: Instant::now(),
            last_task: None,
            trajectories: Trajectories {
                robots: vec![Vec::new(); scenario.robots.len()],
                objects: vec![Vec::new(); scenario.objects.len()],
                references: Vec::new(),
            },
            summary: None,
            stats: None,
            frames: 0,
            last_frame_time_s: 0.0,
            last_seq: None,
            arrived: vec![false; scenario.robots.len()],
            rejected: Default::default(),
        };
        let stat = serde_json::to_vec(&scene::static_scene(scenario))?;
        r.write(scene, 0, &stat)?;
        Ok(r)
    }

    fn write(&mut self, channel: u16, t: u64, data: &[u8]) -> Result<(), Error> {
        let seq = self.seqs.entry(channel).or_insert(0);
        *seq += 1;
        let header = mcap::records::MessageHeader { channel_id: channel, sequence: *seq, log_time: t, publish_time: t };
        self.w.write_to_known_channel(&header, data)?;
        Ok(())
    }

    fn channel(&mut self, key: &str, kind: Kind) -> Result<u16, Error> {
        if let Some(c) = self.channels.get(key) {
            return Ok(*c);
        }
        let schema_id = match self.schemas.get(&kind) {
            Some(s) => *s,
            None => {
                let id = match schema(kind) {
                    Some((name, data)) => self.w.add_schema(&name, "jsonschema", &data)?,
                    None => 0,
                };
                self.schemas.insert(kind, id);
                id
            }
        };
        let c = self.w.add_channel(schema_id, key, "json", &BTreeMap::new())?;
        self.channels.insert(key.to_string(), c);
        Ok(c)
    }

    /// Whether a message is one of this run's: it decodes as its key's type; a frame is
    /// the next tick (a stray of an old or a far tick is not), a summary is this run's
    /// and the first, the simulator's report the first. What does not is counted, not
    /// recorded, so `run.mcap` holds the run as its roles saw it.
    fn fits(&self, key: &str, kind: Kind, payload: &[u8], frame: &Option<WorldFrame>) -> bool {
        let r = &self.rejected;
        match kind {
            Kind::Frame => match (frame, self.last_seq) {
                (None, _) => false,
                (Some(f), Some(k)) if f.seq != k + 1 => {
                    r.reject(key, if f.seq <= k { protocol::Reject::StaleSeq } else { protocol::Reject::FutureSeq });
                    false
                }
                _ => true,
            },
            Kind::Cmd => r.decode::<protocol::WheelCommand>(key, payload).is_some(),
            Kind::Tick => r.decode::<protocol::TickAck>(key, payload).is_some(),
            Kind::Targets => r.decode::<protocol::Targets>(key, payload).is_some(),
            Kind::Task => r.decode::<Task>(key, payload).is_some(),
            Kind::Density => r.decode::<protocol::Density>(key, payload).is_some(),
            Kind::Status => r.decode::<AgentStatus>(key, payload).is_some(),
            Kind::Summary => match r.decode::<RunSummary>(key, payload) {
                Some(s) if self.summary.is_none() && self.root.strip_prefix("pushswarm/") == Some(s.run.as_str()) => {
                    true
                }
                Some(_) => {
                    r.reject(key, protocol::Reject::OtherRun);
                    false
                }
                None => false,
            },
            Kind::SimStats => self.stats.is_none() && r.decode::<SimStats>(key, payload).is_some(),
            Kind::Other => {
                r.reject(key, protocol::Reject::Malformed);
                false
            }
        }
    }

    /// Records one message of the run ([`Recorder::fits`]); decodes the ones the scene,
    /// plots and progress need.
    pub fn record(&mut self, key: &str, payload: &[u8]) -> Result<(), Error> {
        let kind = kind_of(&self.root, key);
        // Frames are decoded once, for their time and the scene; the rest only for their stamp.
        let frame = if kind == Kind::Frame { self.rejected.decode::<WorldFrame>(key, payload) } else { None };
        if !self.fits(key, kind, payload, &frame) {
            return Ok(());
        }
        let t = match &frame {
            Some(f) => ns(f.time_s),
            None => serde_json::from_slice::<Stamp>(payload)
                .ok()
                .and_then(|s| s.time_s)
                .map_or(ns(self.last_frame_time_s), ns),
        };
        let ch = self.channel(key, kind)?;
        self.write(ch, t, payload)?;
        match kind {
            Kind::Frame => {
                if let Some(f) = frame {
                    self.frames += 1;
                    self.last_seq = Some(f.seq);
                    self.last_frame_time_s = f.time_s;
                    for r in &f.robots {
                        if let Some(tr) = self.trajectories.robots.get_mut(r.id as usize) {
                            tr.push([r.pose.x, r.pose.y]);
                        }
                    }
                    for o in &f.objects {
                        if let Some(tr) = self.trajectories.objects.get_mut(o.id as usize) {
                            tr.push([o.pose.x, o.pose.y, o.pose.theta]);
                        }
                    }
                    let s = serde_json::to_vec(&scene::bodies(&self.scenario, &self.outlines, &f))?;
                    self.write(self.scene, t, &s)?;
                }
            }
            Kind::Task => {
                if let Some(task) = self.rejected.decode::<Task>(key, payload) {
                    if self.last_task.as_ref() != Some(&task.kind) {
                        if let Some(g) = scene::goals(&task.kind, task.time_s) {
                            self.write(self.scene, t, &serde_json::to_vec(&g)?)?;
                        }
                        self.last_task = Some(task.kind);
                    }
                }
            }
            Kind::Density => {
                if let Some(d) = self.rejected.decode::<protocol::Density>(key, payload) {
                    let s = serde_json::to_vec(&scene::density(&d))?;
                    self.write(self.scene, t, &s)?;
                }
            }
            Kind::Status => {
                if let Some(s) = self.rejected.decode::<AgentStatus>(key, payload) {
                    if let Some(a) = self.arrived.get_mut(s.robot as usize) {
                        *a = s.state == protocol::AgentState::Arrived;
                    }
                    if let Some(plan) = s.report.map(|r| r.plan).filter(|p| !p.is_empty()) {
                        if self.trajectories.references.last() != Some(&plan) {
                            self.trajectories.references.push(plan);
                        }
                    }
                }
            }
            Kind::Summary => self.summary = self.rejected.decode(key, payload),
            Kind::SimStats => self.stats = self.rejected.decode(key, payload),
            _ => {}
        }
        if self.last_flush.elapsed() >= Duration::from_secs(1) {
            self.flush()?;
        }
        Ok(())
    }

    /// Ends the current chunk and flushes it to disk.
    pub fn flush(&mut self) -> Result<(), Error> {
        self.w.flush()?;
        self.last_flush = Instant::now();
        Ok(())
    }

    /// Writes the summary section; the file is complete.
    pub fn finish(mut self) -> Result<(Trajectories, Option<RunSummary>, Option<SimStats>), Error> {
        self.w.finish()?;
        Ok((std::mem::take(&mut self.trajectories), self.summary.take(), self.stats.take()))
    }
}

/// Reads the payloads of one topic from an MCAP file, in file order.
pub fn read_topic(path: &Path, topic_suffix: &str) -> Result<Vec<Vec<u8>>, Error> {
    let bytes = std::fs::read(path)?;
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes)? {
        let m = m?;
        if m.channel.topic.ends_with(topic_suffix) {
            out.push(m.data.into_owned());
        }
    }
    Ok(out)
}
