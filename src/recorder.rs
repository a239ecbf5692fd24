//! The recorder: every message of a run into one MCAP file (topic = key expression,
//! `json` messages with `jsonschema` schemas generated from the protocol types), plus a
//! Foxglove scene channel. Chunks are flushed at least once a second so a killed run
//! leaves a readable file.

use crate::scene;
use mechanics::P2;
use protocol::scenario::Scenario;
use protocol::Reject;
use protocol::{AgentStatus, RunSummary, SimStats, Task, WorldFrame};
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
    /// Frames that carry contact forces: the frame's time and, per robot, the magnitude
    /// of its force on any object, N (team runs: what `forces.svg` plots).
    pub contact_forces: Vec<(f64, Vec<f64>)>,
    /// Track runs, per frame from the reference's start (what `tracking.svg`, `slip.svg`
    /// and `object.svg` plot).
    pub track: Vec<TrackSample>,
}

/// One frame of a track run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackSample {
    pub t: f64,
    /// The robot's distance from its reference point, m.
    pub error: f64,
    /// Its wheels' longitudinal slip [left, right], m/s.
    pub slip: [f64; 2],
    /// The pushed object's centre across the robot's heading, in the robot's frame, m
    /// (thesis Fig. 2.21).
    pub object_y: Option<f64>,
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
    Assign,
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
        r if r.starts_with("assign/") => Kind::Assign,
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
        Kind::Assign => "Assignment",
        Kind::Other => return None,
    };
    let s = protocol::schemas::message(short)?;
    Some((protocol::schemas::name(short), serde_json::to_vec(&s).ok()?))
}

/// The scene channel's schema, for the live view.
fn scene_schema() -> Option<(String, Vec<u8>)> {
    Some((scene::SCHEMA_NAME.to_string(), serde_json::to_vec(&scene::schema()).ok()?))
}

/// A message the recorder took in, decoded once.
enum Decoded {
    Frame(WorldFrame),
    Task(Task),
    Density(protocol::Density),
    Status(AgentStatus),
    Summary(Box<RunSummary>),
    SimStats(Box<SimStats>),
    /// Only its time is needed.
    Stamped(f64),
}

pub struct Recorder {
    /// Track runs: the robot, the reference's start time and the reference; the pushed
    /// object.
    track_reference: Option<(u32, f64, control::reference::Trajectory)>,
    track_object: Option<u32>,
    w: mcap::Writer<BufWriter<File>>,
    root: String,
    schemas: HashMap<Kind, u16>,
    channels: HashMap<String, u16>,
    seqs: HashMap<u16, u32>,
    scene: u16,
    scenario: Scenario,
    outlines: Vec<Vec<P2>>,
    last_flush: Instant,
    /// The newest task (the progress bar reads its targets).
    pub last_task: Option<protocol::TaskKind>,
    /// Each robot's newest state (the progress bar counts those `Arrived`), and the
    /// pushes its newest report counts.
    pub states: Vec<Option<protocol::AgentState>>,
    pub pushes: u32,
    pub trajectories: Trajectories,
    pub summary: Option<RunSummary>,
    pub stats: Option<SimStats>,
    pub frames: u64,
    pub last_frame_time_s: f64,
    /// When each target of a swarm task was reached, as its tasks told: what a summary
    /// the coordinator could not write (it was lost) keeps.
    pub reached: Vec<Option<f64>>,
    /// The ticks of the frames recorded (a recorder may join a run at any tick).
    frame_seqs: protocol::SeqWindow,
    pub rejected: protocol::RejectCounter,
    /// The live view, fed what the file gets (and the static scene again every second,
    /// for viewers that connect late).
    live: Option<crate::live::LiveView>,
    static_scene: Vec<u8>,
    goals: Option<Vec<u8>>,
    last_static: Instant,
}

fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// How a recorded run was paced (the `run` metadata's `clock`).
pub const CLOCK_LOCKSTEP: &str = "lockstep";
pub const CLOCK_REALTIME: &str = "realtime";
pub const CLOCK_UNKNOWN: &str = "unknown";

impl Recorder {
    /// A recording of `scenario` at `path`; `clock` says how the run was paced
    /// ([`CLOCK_LOCKSTEP`], [`CLOCK_REALTIME`], or [`CLOCK_UNKNOWN`] for `pushswarm
    /// record`, which joins a run it did not start), kept in the file's metadata for
    /// `pushswarm replay`.
    /// The recorded run's robots.
    pub fn robots(&self) -> usize {
        self.scenario.robots.len()
    }

    pub fn create(path: &Path, root: &str, scenario: &Scenario, clock: &str) -> Result<Self, Error> {
        let file = BufWriter::new(File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?);
        let mut w = mcap::WriteOptions::new()
            .profile("pushswarm")
            .library(concat!("pushswarm ", env!("CARGO_PKG_VERSION")))
            .create(file)?;
        let mut meta = BTreeMap::new();
        meta.insert("json".to_string(), serde_json::to_string(scenario)?);
        w.write_metadata(&mcap::records::Metadata { name: "scenario".into(), metadata: meta })?;
        let clock_meta = BTreeMap::from([("clock".to_string(), clock.to_string())]);
        w.write_metadata(&mcap::records::Metadata { name: "run".into(), metadata: clock_meta })?;
        let scene_schema = w.add_schema(scene::SCHEMA_NAME, "jsonschema", &serde_json::to_vec(&scene::schema())?)?;
        let scene = w.add_channel(scene_schema, scene::TOPIC, "json", &BTreeMap::new())?;
        // A track run: the reference its robot follows, to plot its errors against.
        let track_reference = match &scenario.task {
            protocol::scenario::TaskSpec::Track(t) => {
                let start = coordinator::track::path_start(t, scenario);
                Some((t.robot, t.start_s, coordinator::track::reference(t, start, scenario.time.tick_s)))
            }
            _ => None,
        };
        let references = track_reference
            .as_ref()
            .map(|(_, _, tr)| vec![tr.points.iter().map(|p| [p.x, p.y]).collect()])
            .unwrap_or_default();
        let track_object = match &scenario.task {
            protocol::scenario::TaskSpec::Track(t) => t.object,
            _ => None,
        };
        let mut r = Self {
            track_reference,
            track_object,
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
                references,
                contact_forces: Vec::new(),
                track: Vec::new(),
            },
            summary: None,
            stats: None,
            frames: 0,
            last_frame_time_s: 0.0,
            reached: vec![None; coordinator::target_names(scenario).len()],
            frame_seqs: Default::default(),
            states: vec![None; scenario.robots.len()],
            pushes: 0,
            rejected: Default::default(),
            live: None,
            static_scene: serde_json::to_vec(&scene::static_scene(scenario))?,
            goals: None,
            last_static: Instant::now(),
        };
        let stat = r.static_scene.clone();
        r.write(scene, 0, &stat)?;
        Ok(r)
    }

    /// Feeds a live view from now on.
    pub fn attach_live(&mut self, live: crate::live::LiveView) {
        self.live = Some(live);
        self.live_static();
    }

    /// The live view, to stop it at the run's end.
    pub fn take_live(&mut self) -> Option<crate::live::LiveView> {
        self.live.take()
    }

    fn live_static(&mut self) {
        if let Some(l) = &mut self.live {
            for s in std::iter::once(&self.static_scene).chain(&self.goals) {
                l.log(scene::TOPIC, scene_schema, s);
            }
        }
        self.last_static = Instant::now();
    }

    /// One scene message into the file and the live view.
    fn scene_out(&mut self, t: u64, s: &impl serde::Serialize) -> Result<(), Error> {
        let bytes = serde_json::to_vec(s)?;
        self.write(self.scene, t, &bytes)?;
        if let Some(l) = &mut self.live {
            l.log(scene::TOPIC, scene_schema, &bytes);
        }
        Ok(())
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

    /// The message decoded as its key's type, if it is one of this run's: a frame of the
    /// next tick (a stray of an old or a far tick is not), the first summary and of this
    /// run, the simulator's first report. What is not is counted, not recorded, so
    /// `run.mcap` holds the run as its roles saw it.
    fn admit(&mut self, key: &str, kind: Kind, payload: &[u8]) -> Option<Decoded> {
        let r = &self.rejected;
        let seqs = &mut self.frame_seqs;
        Some(match kind {
            Kind::Frame => {
                let f = r.decode::<WorldFrame>(key, payload)?;
                if let Err(why) = seqs.admit(f.seq) {
                    r.reject(key, why);
                    return None;
                }
                Decoded::Frame(f)
            }
            Kind::Cmd => Decoded::Stamped(r.decode::<protocol::WheelCommand>(key, payload)?.time_s),
            Kind::Tick => Decoded::Stamped(r.decode::<protocol::TickAck>(key, payload)?.time_s),
            Kind::Targets => Decoded::Stamped(r.decode::<protocol::Targets>(key, payload)?.time_s),
            Kind::Task => Decoded::Task(r.decode(key, payload)?),
            Kind::Density => Decoded::Density(r.decode(key, payload)?),
            Kind::Status => Decoded::Status(r.decode(key, payload)?),
            Kind::Assign => Decoded::Stamped(r.decode::<protocol::Assignment>(key, payload)?.time_s),
            Kind::Summary => {
                let s: RunSummary = r.decode(key, payload)?;
                if self.summary.is_some() || self.root.strip_prefix("pushswarm/") != Some(s.run.as_str()) {
                    r.reject(key, Reject::OtherRun);
                    return None;
                }
                Decoded::Summary(Box::new(s))
            }
            Kind::SimStats if self.stats.is_some() => return None,
            Kind::SimStats => Decoded::SimStats(Box::new(r.decode(key, payload)?)),
            Kind::Other => {
                r.reject(key, Reject::Malformed);
                return None;
            }
        })
    }

    /// Records one message of the run ([`Recorder::admit`]), with the scene, plots and
    /// progress it feeds.
    pub fn record(&mut self, key: &str, payload: &[u8]) -> Result<(), Error> {
        let kind = kind_of(&self.root, key);
        let Some(msg) = self.admit(key, kind, payload) else { return Ok(()) };
        let time_s = match &msg {
            Decoded::Frame(f) => f.time_s,
            Decoded::Task(t) => t.time_s,
            Decoded::Density(d) => d.time_s,
            Decoded::Status(s) => s.time_s,
            Decoded::Stamped(t) => *t,
            Decoded::Summary(_) | Decoded::SimStats(_) => self.last_frame_time_s,
        };
        let t = ns(time_s);
        let ch = self.channel(key, kind)?;
        self.write(ch, t, payload)?;
        if let Some(l) = &mut self.live {
            l.log(key, || schema(kind), payload);
        }
        match msg {
            Decoded::Frame(f) => {
                self.frames += 1;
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
                if matches!(self.scenario.task, protocol::scenario::TaskSpec::Team(_)) {
                    let mut per_robot = vec![0.0; self.scenario.robots.len()];
                    for c in &f.contacts {
                        if let Some(v) = per_robot.get_mut(c.robot as usize) {
                            *v += c.force[0].hypot(c.force[1]);
                        }
                    }
                    self.trajectories.contact_forces.push((f.time_s, per_robot));
                }
                if let Some((robot, start_s, reference)) = &self.track_reference {
                    if let (Some(r), true) = (f.robot(*robot), f.time_s >= *start_s) {
                        let d = reference.at(f.time_s - start_s);
                        let slip = r.wheels.map_or([0.0; 2], |w| w.longitudinal);
                        let object_y =
                            self.track_object.and_then(|id| f.objects.iter().find(|o| o.id == id)).map(|o| {
                                let (s, c) = r.pose.theta.sin_cos();
                                -s * (o.pose.x - r.pose.x) + c * (o.pose.y - r.pose.y)
                            });
                        let error = (r.pose.x - d.x).hypot(r.pose.y - d.y);
                        self.trajectories.track.push(TrackSample { t: f.time_s, error, slip, object_y });
                    }
                }
                let s = scene::bodies(&self.scenario, &self.outlines, &f);
                self.scene_out(t, &s)?;
            }
            Decoded::Task(task) => {
                if let protocol::TaskKind::Swarm { active, .. } = &task.kind {
                    // A task is computed from frame seq − 1: the target was reached there.
                    let at = task.seq.saturating_sub(1) as f64 * self.scenario.time.tick_s;
                    for r in self.reached.iter_mut().take(*active).filter(|r| r.is_none()) {
                        *r = Some(at);
                    }
                }
                if self.last_task.as_ref() != Some(&task.kind) {
                    if let Some(g) = scene::goals(&task.kind, task.time_s) {
                        self.goals = Some(serde_json::to_vec(&g)?);
                        self.scene_out(t, &g)?;
                    }
                    self.last_task = Some(task.kind);
                }
            }
            Decoded::Density(d) => {
                self.scene_out(t, &scene::density(&d))?;
            }
            Decoded::Status(s) => {
                if let Some(st) = self.states.get_mut(s.robot as usize) {
                    *st = Some(s.state);
                }
                if let Some(r) = &s.report {
                    self.pushes = self.pushes.max(r.pushes);
                }
                if let Some(plan) = s.report.map(|r| r.plan).filter(|p| !p.is_empty()) {
                    if self.trajectories.references.last() != Some(&plan) {
                        self.scene_out(t, &scene::plan(s.robot, &plan, s.time_s))?;
                        self.trajectories.references.push(plan);
                    }
                }
            }
            Decoded::Summary(s) => self.summary = Some(*s),
            Decoded::SimStats(s) => self.stats = Some(*s),
            Decoded::Stamped(_) => {}
        }
        if self.last_flush.elapsed() >= Duration::from_secs(1) {
            self.flush()?;
        }
        if self.live.is_some() && self.last_static.elapsed() >= Duration::from_secs(1) {
            self.live_static();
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
