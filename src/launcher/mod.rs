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
    /// Serve a live Foxglove view of the run on this `host:port` (e.g. 127.0.0.1:8765).
    pub foxglove: Option<String>,
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub summary: RunSummary,
    pub out_dir: PathBuf,
    pub stats: Option<SimStats>,
}

/// Why a run could not be carried out (as opposed to a task that failed).
#[derive(Debug)]
pub enum LaunchError {
    Scenario(ScenarioError),
    Other(String),
}

impl std::fmt::Display for LaunchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LaunchError::Scenario(e) => write!(f, "{e}"),
            LaunchError::Other(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for LaunchError {}

impl From<String> for LaunchError {
    fn from(s: String) -> Self {
        LaunchError::Other(s)
    }
}

fn other<E: std::fmt::Display>(what: &str) -> impl FnOnce(E) -> LaunchError + '_ {
    move |e| LaunchError::Other(format!("{what}: {e}"))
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
    processes: u32,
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
    let run = opts.run.clone().unwrap_or_else(|| run_name(&sc.name));
    let keys = Keys::new(&run)?;
    let mut recorder = Recorder::create(&out.join("run.mcap"), keys.root(), &sc).map_err(other("recorder"))?;
    attach_live(&mut recorder, opts.foxglove.as_deref(), keys.root()).await?;
    let mut ran = match opts.transport {
        Transport::Zenoh => zenoh::run(&opts, &sc, &keys, &scenario_copy, recorder).await?,
        Transport::None => {
            if opts.realtime {
                return Err(LaunchError::Other("--transport none runs lockstep only; drop --realtime".into()));
            }
            let (sc, keys) = (sc.clone(), keys.clone());
            tokio::task::spawn_blocking(move || harness(&sc, &keys, recorder))
                .await
                .map_err(other("the harness thread"))??
        }
    };
    if let Some(l) = ran.recorder.take_live() {
        l.stop().await;
    }
    outputs::write(&sc, &run, &out, ran)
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

/// `--transport none`: the harness in this thread, every message into the recorder.
fn harness(sc: &protocol::Scenario, keys: &Keys, mut recorder: Recorder) -> Result<Ran, LaunchError> {
    let t0 = Instant::now();
    let result = crate::harness::Harness::new(sc, keys.clone())
        .run(&mut |k, b| recorder.record(k, b).map_err(|e| format!("recording: {e}")));
    // As over Zenoh: from the first frame to the summary (the simulator's own figure).
    let wall_s = result.as_ref().map_or_else(|_| t0.elapsed().as_secs_f64(), |s| s.wall_s);
    Ok(Ran { recorder, failure: result.err(), wall_s, processes: 1 })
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
