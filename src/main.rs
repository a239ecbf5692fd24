//! `pushswarm`: the launcher CLI, and every role as a subcommand so one robot's agent can
//! run on another host.

use clap::{Args, Parser, Subcommand};
use protocol::keys::Keys;
use pushswarm::bench_cmds;
use pushswarm::commands::{self, fail};
use pushswarm::launcher::{self, LaunchError, RunOptions, Transport};
use pushswarm::roles::{agent_node, coordinator_node, simulator_node, Clock};
use pushswarm::session::BusOptions;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "pushswarm", version, about = "Mobile robots that move objects by pushing them")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Args, Clone)]
struct Bus {
    /// Run name: isolates concurrent runs on one router (`pushswarm/<run>/...`).
    #[arg(long)]
    run: String,
    /// Router endpoint(s) to connect to [default: tcp/127.0.0.1:7447].
    #[arg(long)]
    connect: Vec<String>,
    /// Zenoh JSON5 config file (TLS, ACL, ...); the endpoints above are applied on top.
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
    /// Real-time clock instead of lockstep.
    #[arg(long)]
    realtime: bool,
}

/// The scenario a simulator or coordinator runs.
#[derive(Args, Clone)]
struct ScenarioArgs {
    #[arg(long)]
    scenario: PathBuf,
    #[arg(long)]
    seed: Option<u64>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario: a router plus one OS process per robot (or all in one with --in-process).
    Run {
        scenario: PathBuf,
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        seed: Option<u64>,
        #[arg(long)]
        in_process: bool,
        #[arg(long)]
        realtime: bool,
        /// `zenoh` (a router and a session per role) or `none` (every core in one
        /// thread through the codec, no router; lockstep only, same outputs).
        #[arg(long, value_enum, default_value_t = Transport::Zenoh)]
        transport: Transport,
        /// Router endpoint to listen on (default: a free TCP port on 127.0.0.1).
        #[arg(long)]
        listen: Option<String>,
        #[arg(long)]
        zenoh_config: Option<PathBuf>,
        /// The run's name, the `<run>` of its keys (default: the scenario's name, this
        /// process's id and the time); an agent restarted by hand joins with it.
        #[arg(long)]
        run: Option<String>,
        /// End the run when any role process fails, an agent included (by default a
        /// lost agent loses its robot and the run goes on).
        #[arg(long)]
        fail_fast: bool,
        /// A real lab: `pushswarm bridge` with this lab file in place of the simulator
        /// (real time).
        #[arg(long)]
        lab: Option<PathBuf>,
        /// Rehearse the lab: the simulator serves virtual e-puck2s and a NatNet server on
        /// loopback, and the bridge runs in front of it (real time; the lab file and the
        /// latency report land in the output folder).
        #[arg(long)]
        virtual_lab: bool,
        /// Serve a live Foxglove view of the run on host:port (e.g. 127.0.0.1:8765):
        /// the 3D scene and every message, on topics without the run's name.
        #[arg(long)]
        foxglove: Option<String>,
    },
    /// Run a campaign: scenarios x seeds, into results.csv, a box plot and a table.
    Campaign {
        campaign: PathBuf,
        #[arg(long)]
        out: Option<PathBuf>,
        /// Runs at a time.
        #[arg(long, default_value_t = 2)]
        jobs: usize,
        /// Run nothing: rebuild results.csv, plots and tables from the run folders in
        /// the output folder (e.g. of an interrupted campaign).
        #[arg(long)]
        report_only: bool,
        /// `zenoh` (each run over its own router) or `none` (each run's cores in one
        /// thread, no router); results.csv is the same either way.
        #[arg(long, value_enum, default_value_t = Transport::Zenoh)]
        transport: Transport,
    },
    /// Run the built-in demo scenario.
    Demo {
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        in_process: bool,
    },
    /// One robot's agent.
    Agent {
        #[arg(long)]
        id: u32,
        #[command(flatten)]
        bus: Bus,
    },
    /// The physics plant. With --virtual-lab it is the lab instead: every robot a
    /// virtual e-puck2 (TCP) and the scene a NatNet 4.1 server, on the lab file's
    /// addresses, for `pushswarm bridge` to run against; no Zenoh then.
    ///
    /// Example: `pushswarm simulator --scenario s.toml --virtual-lab --lab lab.toml`
    Simulator {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Serve the lab's protocols instead of publishing frames.
        #[arg(long)]
        virtual_lab: bool,
        /// The lab file (default with --virtual-lab: everything on 127.0.0.1, NatNet on
        /// port 11000, robot i on port 11001 + i).
        #[arg(long, requires = "virtual_lab")]
        lab: Option<PathBuf>,
        /// Virtual lab: write what it measured (frames, commands, the NatNet frame →
        /// wheel command latency) to this JSON file.
        #[arg(long, requires = "virtual_lab")]
        report: Option<PathBuf>,
        /// Virtual lab: stop after this many seconds (default: when its clients leave).
        #[arg(long, requires = "virtual_lab")]
        for_s: Option<f64>,
        /// Run name (`pushswarm/<run>/...`); needed unless --virtual-lab.
        #[arg(long, required_unless_present = "virtual_lab")]
        run: Option<String>,
        /// Router endpoint(s) to connect to [default: tcp/127.0.0.1:7447].
        #[arg(long)]
        connect: Vec<String>,
        #[arg(long)]
        zenoh_config: Option<PathBuf>,
        /// Real-time clock instead of lockstep.
        #[arg(long)]
        realtime: bool,
    },
    /// Real robots in place of the simulator: reads the motion capture (NatNet), publishes
    /// frames, drives each robot over its link, stops every robot when its commands or
    /// the motion capture stop. Real time.
    ///
    /// Example: `pushswarm bridge --scenario s.toml --lab lab.toml --run lab-1 --connect tcp/192.168.1.10:7447`
    Bridge {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// The lab file: motion-capture server, rigid-body ids, robot links.
        #[arg(long)]
        lab: PathBuf,
        /// Stamp each command with its motion-capture frame number in LED2's colour, so
        /// the virtual lab can measure the frame → command latency.
        #[arg(long)]
        stamp_frames: bool,
        #[command(flatten)]
        bus: Bus,
    },
    /// The task layer.
    Coordinator {
        #[command(flatten)]
        scenario: ScenarioArgs,
        #[command(flatten)]
        bus: Bus,
    },
    /// A standalone Zenoh router for lab set-ups (roles on several hosts).
    Router {
        #[arg(long, default_value = pushswarm::session::DEFAULT_ENDPOINT)]
        listen: Vec<String>,
        #[arg(long)]
        zenoh_config: Option<PathBuf>,
    },
    /// Measure the performance figures of the README.
    Bench {
        /// Folder with goto-20.toml.
        #[arg(long, default_value = "scenarios")]
        scenarios: PathBuf,
        /// One repeat, fewer ticks.
        #[arg(long)]
        quick: bool,
    },
    /// Only the agent coverage-step benchmark.
    BenchCoverage,
    /// Only the LTV MPC step benchmark: clarabel and the condensed dual active-set solver
    /// side by side (step time, solve time, iterations, ratio, and the largest difference
    /// of their inputs on the same QPs).
    ///
    /// Example: `pushswarm bench-mpc --json`
    BenchMpc {
        /// Print a JSON array of objects with `solver`, `horizon`, `median_us`, `p99_us`.
        #[arg(long)]
        json: bool,
    },
    /// Only the team-pushing benchmarks: the force distribution (thesis (3.22), NNLS) per
    /// tick, and the contact placement (3.16)-(3.19).
    BenchForceQp,
    /// The line-tracking check of thesis §2.4.7: in contact with the box, track a line
    /// that starts beside the robot, with and without the pushing constraint.
    LineTracking {
        /// Lateral offset of the line, m.
        #[arg(long, default_value_t = 0.05)]
        offset: f64,
        /// Where to write line-tracking.svg.
        #[arg(long, default_value = "runs")]
        out: PathBuf,
        /// The LTV MPC's QP solver: `clarabel` (default) or `condensed`.
        #[arg(long, default_value = "clarabel", value_parser = ["clarabel", "condensed"])]
        mpc_solver: String,
    },
    /// Plan a push scenario without running it: the pushes (side, start, end, points,
    /// preemptive or not) the pushing robot would execute, and the planning time.
    ///
    /// Example: `pushswarm plan scenarios/thesis/ch2-s5.toml --from 0.4,0.3,0`
    Plan {
        /// A scenario with `mode = "push"`.
        scenario: PathBuf,
        /// Plan from this object pose `x,y,theta` instead of the scenario's.
        #[arg(long, value_parser = commands::parse_pose)]
        from: Option<[f64; 3]>,
    },
    /// Choose contacts for a team scenario (thesis §3.1.6): random candidates, the
    /// compatibility filter, the best by MHD, a local refinement; prints the contacts
    /// and their indices. Exit 1 when no candidate is compatible.
    ///
    /// Example: `pushswarm team-select scenarios/thesis/ch3-ellipse-3.toml`
    TeamSelect {
        scenario: PathBuf,
        #[arg(long, default_value_t = 400)]
        candidates: usize,
        /// The MHD's form: "angle" (a distance, smaller is better) or "cosine" (as
        /// printed, (3.7)-(3.8), larger is better).
        #[arg(long, default_value = "angle")]
        mhd: String,
    },
    /// Place a team scenario's robots for its task (thesis §3.2.1, (3.16)-(3.19)): the
    /// contact angles that give the object the wrench each motion of the task needs with
    /// the least force, the robots apart; a global grid search, then a pattern search from
    /// the best grid points. Prints the optimum and the scenario's own contacts. Exit 1
    /// when no placement is admissible.
    ///
    /// Example: `pushswarm team-optimise scenarios/thesis/ch3-bspline-3-guess.toml`
    TeamOptimise {
        scenario: PathBuf,
        /// Grid angles per turn (36: every 10°).
        #[arg(long, default_value_t = 36)]
        grid: usize,
        /// How many of the best grid placements the pattern search refines.
        #[arg(long, default_value_t = 20)]
        polish: usize,
        /// ρ, the force effort's weight against the wrench residual.
        #[arg(long, default_value_t = 0.01)]
        effort: f64,
        /// The robots' centres at least 2 r + this apart, m.
        #[arg(long, default_value_t = 0.005)]
        clearance_m: f64,
        /// The cost is averaged over each contact slid by ± this along the boundary, rad
        /// (robustness to the contacts' sliding; 0, the default, turns it off).
        #[arg(long, default_value_t = 0.0)]
        slip_rad: f64,
        /// ε of (3.18): the least angle between successive robots, rad (0: the clearance
        /// alone keeps them apart).
        #[arg(long, default_value_t = 0.0)]
        min_gap_rad: f64,
    },
    /// Re-run fresh agent and coordinator cores over a recorded run's inputs and compare
    /// their outputs with the recorded ones, byte for byte; prints the first difference.
    /// Exit 0 when identical, 1 when they differ.
    ///
    /// Example: `pushswarm replay runs/goto-8-1700000000000/run.mcap --robot 3`
    Replay {
        /// The run's recording.
        mcap: PathBuf,
        /// Replay only this robot's agent.
        #[arg(long)]
        robot: Option<u32>,
        /// Replay against this scenario file instead of the recorded scenario (with the
        /// recorded seed), to see where a changed parameter departs from the run.
        #[arg(long)]
        scenario: Option<PathBuf>,
    },
    /// Record a run that another process started (a lab run, roles on several hosts):
    /// run.mcap, and when the run ends summary.json and the plots, as `pushswarm run`
    /// writes them. Ctrl-C stops it and writes what it has.
    ///
    /// Example: `pushswarm record --run lab-1 --connect tcp/192.168.1.10:7447 --out runs/lab-1`
    Record {
        /// Run name, as the roles were started with.
        #[arg(long)]
        run: String,
        /// Router endpoint(s) to connect to.
        #[arg(long, default_value = pushswarm::session::DEFAULT_ENDPOINT)]
        connect: Vec<String>,
        /// Zenoh JSON5 config file (TLS, ACL, ...).
        #[arg(long)]
        zenoh_config: Option<PathBuf>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Serve a live Foxglove view on host:port (e.g. 127.0.0.1:8765).
        #[arg(long)]
        foxglove: Option<String>,
    },
    /// Write the JSON Schemas of every message, of the resolved scenario and of the
    /// scenario file into a folder (one `<Name>.json` each).
    ///
    /// Example: `pushswarm schema schemas/`
    Schema { dir: PathBuf },
}

fn runtime_with(workers: usize) -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(workers).enable_all().build().expect("tokio runtime")
}

fn runtime() -> tokio::runtime::Runtime {
    runtime_with(2)
}

fn bus_opts(b: &Bus) -> BusOptions {
    let endpoints =
        if b.connect.is_empty() { vec![pushswarm::session::DEFAULT_ENDPOINT.to_string()] } else { b.connect.clone() };
    BusOptions { endpoints, config_file: b.zenoh_config.clone() }
}

fn clock(b: &Bus) -> Clock {
    if b.realtime {
        Clock::Realtime
    } else {
        Clock::Lockstep
    }
}

fn run_scenario(opts: RunOptions) -> ExitCode {
    finished(runtime().block_on(launcher::run(opts)))
}

/// A run's table and exit code: 0 on success, 1 when the task failed, 2 when it could
/// not be carried out.
fn finished(r: Result<launcher::RunOutcome, LaunchError>) -> ExitCode {
    match r {
        Ok(o) => {
            println!("{}", launcher::table(&o));
            if o.summary.success {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(LaunchError::Scenario(e)) => fail(e),
        Err(e) => fail(e),
    }
}

fn load(path: &std::path::Path, seed: Option<u64>) -> Result<protocol::Scenario, ExitCode> {
    protocol::scenario::load_with_seed(path, seed).map_err(fail)
}

/// A role process: one worker thread is plenty beside Zenoh's own.
fn role<F, T>(f: F) -> ExitCode
where
    F: std::future::Future<Output = Result<T, pushswarm::bus::Error>>,
{
    match runtime_with(1).block_on(f) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => fail(e),
    }
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn,zenoh=error".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().cmd {
        Cmd::Run {
            scenario,
            out,
            seed,
            in_process,
            realtime,
            transport,
            listen,
            zenoh_config,
            run,
            fail_fast,
            lab,
            virtual_lab,
            foxglove,
        } => run_scenario(RunOptions {
            scenario,
            out,
            seed,
            in_process,
            realtime,
            transport,
            listen,
            zenoh_config,
            progress: true,
            exe: None,
            run,
            fail_fast,
            lab,
            virtual_lab,
            foxglove,
        }),
        Cmd::Demo { out, in_process } => {
            let out = out.unwrap_or_else(|| launcher::default_out("demo"));
            match launcher::write_demo(&out) {
                Ok(path) => run_scenario(RunOptions {
                    scenario: path,
                    out: Some(out),
                    in_process,
                    progress: true,
                    ..Default::default()
                }),
                Err(e) => fail(e),
            }
        }
        Cmd::Agent { id, bus } => role(async {
            let keys = Keys::new(&bus.run)?;
            let s = pushswarm::bus::client(&bus_opts(&bus)).await?;
            match agent_node::run(s, keys, id, clock(&bus)).await? {
                (agent_node::End::Summary, _) => Ok(()),
                (agent_node::End::Crashed { time_s }, _) => {
                    Err(format!("agent {id}: scheduled crash at t = {time_s:.2} s").into())
                }
                (agent_node::End::Lost(why) | agent_node::End::Failed(why), _) => Err(why.into()),
            }
        }),
        Cmd::Simulator { scenario, virtual_lab: true, lab, report, for_s, .. } => {
            match load(&scenario.scenario, scenario.seed) {
                Ok(sc) => runtime().block_on(commands::virtual_lab(sc, lab.as_deref(), report, for_s)),
                Err(c) => c,
            }
        }
        Cmd::Simulator { run: None, .. } => fail("simulator: --run is required (or --virtual-lab)"),
        Cmd::Simulator { scenario, run: Some(run), connect, zenoh_config, realtime, .. } => {
            match load(&scenario.scenario, scenario.seed) {
                Ok(sc) => role(async {
                    let bus = Bus { run, connect, zenoh_config, realtime };
                    let keys = Keys::new(&bus.run)?;
                    let s = pushswarm::bus::client(&bus_opts(&bus)).await?;
                    simulator_node::run(s, keys, sc, clock(&bus)).await
                }),
                Err(c) => c,
            }
        }
        Cmd::Bridge { scenario, lab, stamp_frames, bus } => match load(&scenario.scenario, scenario.seed) {
            Ok(sc) => {
                let lab = match bridge::Lab::load(&lab) {
                    Ok(l) => l,
                    Err(e) => return fail(e),
                };
                role(async {
                    let keys = Keys::new(&bus.run)?;
                    let s = pushswarm::bus::client(&bus_opts(&bus)).await?;
                    let opts = pushswarm::roles::bridge_node::Options { stamp_frames };
                    pushswarm::roles::bridge_node::run(s, keys, sc, lab, opts).await
                })
            }
            Err(c) => c,
        },
        Cmd::Coordinator { scenario, bus } => match load(&scenario.scenario, scenario.seed) {
            Ok(sc) => role(async {
                let keys = Keys::new(&bus.run)?;
                let s = pushswarm::bus::client(&bus_opts(&bus)).await?;
                coordinator_node::run(s, keys, sc).await
            }),
            Err(c) => c,
        },
        Cmd::Router { listen, zenoh_config } => role(async {
            let _r =
                pushswarm::bus::router(&BusOptions { endpoints: listen.clone(), config_file: zenoh_config }).await?;
            eprintln!("router listening on {listen:?}; Ctrl-C stops it");
            tokio::signal::ctrl_c().await?;
            Ok(())
        }),
        Cmd::Bench { scenarios, quick } => match runtime().block_on(pushswarm::bench::all(&scenarios, quick)) {
            Ok(table) => {
                println!("{table}");
                ExitCode::SUCCESS
            }
            Err(e) => fail(e),
        },
        Cmd::Campaign { campaign, out, jobs, report_only, transport } => {
            let out = out.unwrap_or_else(|| pushswarm::campaign::default_out(&campaign));
            let rows = if report_only {
                pushswarm::campaign::report(&campaign, &out)
            } else {
                runtime().block_on(pushswarm::campaign::run(&campaign, &out, jobs, transport))
            };
            match rows {
                Ok(rows) => {
                    println!("{}", pushswarm::campaign::table(&rows));
                    println!("results: {}/results.csv, {}/times.svg", out.display(), out.display());
                    if rows.iter().all(|r| r.outcome.as_ref().is_ok_and(|o| o.summary.success)) {
                        ExitCode::SUCCESS
                    } else {
                        ExitCode::from(1)
                    }
                }
                Err(e) => fail(e),
            }
        }
        Cmd::BenchCoverage => bench_cmds::coverage(),
        Cmd::LineTracking { offset, out, mpc_solver } => {
            bench_cmds::line_tracking(offset, &out, mpc_solver == "condensed")
        }
        Cmd::BenchForceQp => bench_cmds::force_qp(),
        Cmd::BenchMpc { json } => bench_cmds::mpc(json),
        Cmd::Plan { scenario, from } => commands::plan(&scenario, from),
        Cmd::TeamSelect { scenario, candidates, mhd } => commands::team_select(&scenario, candidates, &mhd),
        Cmd::TeamOptimise { scenario, grid, polish, effort, clearance_m, slip_rad, min_gap_rad } => {
            commands::team_optimise(&scenario, grid, polish, effort, clearance_m, slip_rad, min_gap_rad)
        }
        Cmd::Record { run, connect, zenoh_config, out, foxglove } => {
            let opts = launcher::RecordOptions {
                run,
                bus: BusOptions { endpoints: connect, config_file: zenoh_config },
                out,
                progress: true,
                foxglove,
            };
            finished(runtime().block_on(launcher::record(opts)))
        }
        Cmd::Replay { mcap, robot, scenario } => commands::replay(&mcap, robot, scenario.as_deref()),
        Cmd::Schema { dir } => {
            if let Err(e) = commands::write_schemas(&dir) {
                return fail(e);
            }
            ExitCode::SUCCESS
        }
    }
}
