//! The launcher: one command runs a scenario. It prepares the run (scenario, output
//! folder, recorder), runs it over Zenoh (a router, every role as one OS process each or
//! all in this process; [`zenoh`]) or through the transport-free harness
//! (`--transport none`), and writes `summary.json`, `run.mcap` and the plots
//! ([`outputs`]).

mod outputs;
mod record;
mod watch;
mod zenoh;

use crate::recorder::Recorder;
use protocol::keys::Keys;
use protocol::scenario::{self, ScenarioError};
use protocol::{RunSummary, SimStats};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use outputs::table;
pub use record::{record, RecordOptions};

/// What carries a run's messages.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Transport {
    /// A Zenoh router on loopback and one session per role.
    #[default]
    Zenoh,
    /// No transport: every core in one thread, through the codec (lockstep only).
    None,
}

/// How to run a scenario.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    pub scenario: PathBuf,
    /// Output folder; default `runs/<scenario>-<unix ms>/`.
    pub out: Option<PathBuf>,
    pub seed: Option<u64>,
    /// Every role in this process (each still with its own Zenoh session).
    pub in_process: bool,
    pub realtime: bool,
    pub transport: Transport,
    /// Router endpoint; default a free TCP port on 127.0.0.1.
    pub listen: Option<String>,
    /// Zenoh config file passed to the router and every role.
    pub zenoh_config: Option<PathBuf>,
    /// The lab's PKI (`pushswarm certs`): the router and every role with its own
    /// certificate, over TLS.
    pub pki: Option<PathBuf>,
    /// `--listen` on an address other hosts reach, without a PKI.
    pub insecure: bool,
    /// The run's key ([`protocol::auth`]); default a fresh one (none with a PKI). A
    /// caller that starts roles of its own (a test, a script) passes the key it gives
    /// them.
    pub run_key: Option<protocol::auth::RunKey>,
    pub progress: bool,
    /// The `pushswarm` binary to start roles with; default this executable.
    pub exe: Option<PathBuf>,
    /// The run's name (the `<run>` of its keys); default the scenario's name with this
    /// process's id and the time.
    pub run: Option<String>,
    /// End the run when any role process fails, an agent included (the default is to
    /// report a lost agent and go on without its robot).
    pub fail_fast: bool,
    /// A real lab: `pushswarm bridge` with this lab file instead of the simulator (real
    /// time; the robots and the motion capture must be up).
    pub lab: Option<PathBuf>,
    /// A virtual lab: the simulator serving the lab's protocols on loopback
    /// (`lab.toml` and `virtual_lab.json` in the output folder) and the bridge in
    /// front of it, in real time.
    pub virtual_lab: bool,
    /// How much the virtual lab is like a real one (its motion-capture rate and flaws,
    /// the WiFi, the batteries).
    pub realism: simulator::virtual_lab::Realism,
    /// The virtual lab's NatNet command port (default: a free one).
    pub natnet_port: Option<u16>,
    /// Serve a live Foxglove view of the run on this `host:port` (e.g. 127.0.0.1:8765).
    pub foxglove: Option<String>,
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub summary: RunSummary,
    /// The run ended without the coordinator's word, and not by the user (a role lost,
    /// no result in time): exit code 3.
    pub aborted: bool,
    pub out_dir: PathBuf,
    pub stats: Option<SimStats>,
}

/// Why a run could not be carried out (as opposed to a task that failed): its input
/// (exit code 2) or something else (exit code 3; [`crate::exit`]).
#[derive(Debug)]
pub enum LaunchError {
    /// The scenario file.
    Scenario(ScenarioError),
    /// Other input: flags that exclude each other, a lab or Zenoh config file.
    Input(String),
    /// Not the input: a router that cannot listen, a role lost, a file that cannot be
    /// written.
    Internal(String),
}

impl LaunchError {
    /// The process's exit code for this error ([`crate::exit`]).
    pub fn exit_code(&self) -> u8 {
        match self {
            LaunchError::Scenario(_) | LaunchError::Input(_) => crate::exit::BAD_INPUT,
            LaunchError::Internal(_) => crate::exit::INTERNAL,
        }
    }
}

impl RunOutcome {
    /// The process's exit code ([`crate::exit`]): 0 the task done, 1 it failed, 3 the run
    /// was lost, 130 interrupted.
    pub fn exit_code(&self) -> u8 {
        use crate::exit::*;
        match (self.summary.interrupted, self.aborted, self.summary.success) {
            (true, _, _) => INTERRUPTED,
            (false, true, _) => INTERNAL,
            (false, false, true) => SUCCESS,
            (false, false, false) => TASK_FAILED,
        }
    }
}

impl std::fmt::Display for LaunchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LaunchError::Scenario(e) => write!(f, "{e}"),
            LaunchError::Input(e) | LaunchError::Internal(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for LaunchError {}

impl From<String> for LaunchError {
    fn from(s: String) -> Self {
        LaunchError::Internal(s)
    }
}

fn other<E: std::fmt::Display>(what: &str) -> impl FnOnce(E) -> LaunchError + '_ {
    move |e| LaunchError::Internal(format!("{what}: {e}"))
}

/// A free TCP port on loopback (the OS picks it; we release it for the router).
pub fn free_loopback_endpoint() -> Result<String, LaunchError> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").map_err(other("cannot find a free port"))?;
    let port = l.local_addr().map_err(other("cannot find a free port"))?.port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

fn unix_ms() -> u128 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis())
}

/// The default output folder of a run: `runs/<scenario>-<unix ms>/`.
pub fn default_out(scenario: &str) -> PathBuf {
    PathBuf::from("runs").join(format!("{scenario}-{}", unix_ms()))
}

fn run_name(name: &str) -> String {
    let clean: String =
        name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect();
    format!("{clean}-{}-{}", std::process::id(), unix_ms() % 1_000_000_000)
}

/// What a transport hands back to the outputs stage.
struct Ran {
    recorder: Recorder,
    /// Why the run could not be completed, if it could not (the outputs are written all
    /// the same, with a failed summary when the coordinator wrote none).
    failure: Option<String>,
    /// Wall time from the first frame to the summary, s.
    wall_s: f64,
    /// `None` where it cannot be known (`pushswarm record`).
    processes: Option<u32>,
    /// The user stopped the run before its end.
    interrupted: bool,
    /// What the watch refused as forged.
    forged: watch::Forgeries,
}

/// Runs a scenario to its end.
pub async fn run(opts: RunOptions) -> Result<RunOutcome, LaunchError> {
    let sc = scenario::load_with_seed(&opts.scenario, opts.seed).map_err(LaunchError::Scenario)?;
    let out = opts.out.clone().unwrap_or_else(|| default_out(&sc.name));
    std::fs::create_dir_all(&out).map_err(other(&format!("cannot create {}", out.display())))?;
    let scenario_copy = out.join("scenario.toml");
    if opts.scenario.canonicalize().ok() != scenario_copy.canonicalize().ok() {
        std::fs::copy(&opts.scenario, &scenario_copy).map_err(other("cannot copy the scenario"))?;
    }
    // The rest of the input, before anything starts: a bad file is exit 2, not a lost run.
    if let Some(c) = &opts.zenoh_config {
        crate::session::check_config(c).map_err(LaunchError::Input)?;
    }
    if let Some(a) = &opts.foxglove {
        crate::live::parse_addr(a).map_err(LaunchError::Input)?;
    }
    let run = opts.run.clone().unwrap_or_else(|| run_name(&sc.name));
    let keys = Keys::new(&run).map_err(LaunchError::Input)?;
    let lab = opts.lab.is_some() || opts.virtual_lab;
    let clock = if (opts.realtime || lab) && opts.transport != Transport::None {
        crate::recorder::CLOCK_REALTIME
    } else {
        crate::recorder::CLOCK_LOCKSTEP
    };
    let mut recorder = Recorder::create(&out.join("run.mcap"), keys.root(), &sc, clock).map_err(other("recorder"))?;
    attach_live(&mut recorder, opts.foxglove.as_deref(), keys.root()).await?;
    tracing::debug!(
        "run {run}: starting {} ({} robots, seed {}, {:?} transport{}), outputs in {}",
        sc.name,
        sc.robots.len(),
        sc.seed,
        opts.transport,
        if opts.in_process { ", in one process" } else { "" },
        out.display()
    );
    let mut ran = match opts.transport {
        Transport::Zenoh => zenoh::run(&opts, &sc, &keys, &scenario_copy, recorder).await?,
        Transport::None => {
            if opts.realtime {
                return Err(LaunchError::Input("--transport none runs lockstep only; drop --realtime".into()));
            }
            let (sc, keys, progress) = (sc.clone(), keys.clone(), opts.progress);
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            let signals = crate::roles::on_stop_signal({
                let stop = stop.clone();
                move || stop.store(true, std::sync::atomic::Ordering::Relaxed)
            });
            let ran = tokio::task::spawn_blocking(move || harness(&sc, &keys, recorder, progress, &stop))
                .await
                .map_err(other("the harness thread"))?;
            drop(signals);
            ran?
        }
    };
    if let Some(l) = ran.recorder.take_live() {
        // Viewers subscribe to a topic after its first message advertises it: the view
        // stays a moment so that they get the summary too.
        tokio::time::sleep(crate::live::LINGER).await;
        l.stop().await;
    }
    let outcome = outputs::write(&sc, &run, &out, ran)?;
    tracing::debug!("run {run}: ended, {}", outcome.summary.reason);
    Ok(outcome)
}

/// Starts a live Foxglove view on `addr`, if given, fed by the recorder.
async fn attach_live(recorder: &mut Recorder, addr: Option<&str>, root: &str) -> Result<(), LaunchError> {
    if let Some(addr) = addr {
        let live = crate::live::LiveView::start(addr, root).await?;
        eprintln!(
            "live view: open Foxglove on ws://{}:{} (layout: foxglove/pushswarm-layout.json)",
            crate::live::parse_addr(addr)?.0,
            live.port()
        );
        recorder.attach_live(live);
    }
    Ok(())
}

/// What the harness's sink says when the user stopped the run.
const INTERRUPTED: &str = "interrupted by the user";

/// `--transport none`: the harness in this thread, every message into the recorder,
/// the progress bar fed from it; `stop` (Ctrl-C) ends the run at the next frame.
fn harness(
    sc: &protocol::Scenario,
    keys: &Keys,
    mut recorder: Recorder,
    progress: bool,
    stop: &std::sync::atomic::AtomicBool,
) -> Result<Ran, LaunchError> {
    let t0 = Instant::now();
    let bar = watch::progress_bar(progress, sc)?;
    let result = crate::harness::Harness::new(sc, keys.clone()).run(&mut |k, b| {
        let frames = recorder.frames;
        recorder.record(k, b).map_err(|e| format!("recording: {e}"))?;
        if recorder.frames != frames {
            if stop.load(std::sync::atomic::Ordering::Relaxed) {
                return Err(format!("{INTERRUPTED} at t = {:.2} s", recorder.last_frame_time_s));
            }
            watch::show_progress(&bar, &recorder, t0);
        }
        Ok(())
    });
    bar.finish_and_clear();
    // As over Zenoh: from the first frame to the summary (the simulator's own figure).
    let wall_s = result.as_ref().map_or_else(|_| t0.elapsed().as_secs_f64(), |s| s.wall_s);
    let interrupted = result.is_err() && stop.load(std::sync::atomic::Ordering::Relaxed);
    Ok(Ran { recorder, failure: result.err(), wall_s, processes: Some(1), interrupted, forged: Default::default() })
}

/// The demo scenario, embedded so `pushswarm demo` needs no files.
pub const DEMO_SCENARIO: &str = include_str!("../../scenarios/demo.toml");

/// Writes the embedded demo scenario into `dir` and returns its path.
pub fn write_demo(dir: &Path) -> Result<PathBuf, LaunchError> {
    std::fs::create_dir_all(dir).map_err(other("cannot create the output folder"))?;
    let p = dir.join("scenario.toml");
    std::fs::write(&p, DEMO_SCENARIO).map_err(other("cannot write the demo scenario"))?;
    Ok(p)
}
