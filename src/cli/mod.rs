//! The command line of `pushswarm`: every subcommand and argument with its help text and
//! an example. `main.rs` carries them out.

use clap::{Args, Parser, Subcommand};
use pushswarm::launcher::Transport;
use std::path::PathBuf;

mod lab;
pub use lab::{LabCmd, VirtualLabArgs};

const EXIT_CODES: &str = "\
Exit codes: 0 success, 1 the task failed (or a negative answer), 2 bad input (nothing ran),
3 internal error (a role process lost, a port taken, a panic), 130 interrupted (Ctrl-C;
the outputs so far are written, summary.json says \"interrupted\": true).

Logging: RUST_LOG=info (the default for role processes) logs each role's start-up and
shutdown; RUST_LOG=debug more; `pushswarm run` starts its roles at RUST_LOG=warn unless
RUST_LOG is set.";

#[derive(Parser)]
#[command(
    name = "pushswarm",
    version,
    about = "Mobile robots that move objects by pushing them",
    long_about = "Mobile robots that move objects by pushing them: one robot with a planner, a supervisor \
and an MPC (thesis ch. 2), a few robots at optimised contacts (ch. 3), a swarm steered as a density (ch. 4). \
Each robot is an `agent` process; a `coordinator` sets the task; a `simulator` (rapier physics) or a `bridge` \
(real e-pucks and motion capture) provides the bodies; they talk over Zenoh and every run is recorded to MCAP.",
    after_help = "Start here: `pushswarm demo`, then `pushswarm run scenarios/thesis/ch4-ellipse-20.toml`.",
    after_long_help = EXIT_CODES
)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
}

/// How a role process started by hand joins a run.
#[derive(Args, Clone)]
pub struct Bus {
    /// Run name: isolates concurrent runs on one router (`pushswarm/<run>/...`); every
    /// role of a run is started with the same one.
    #[arg(long, value_name = "NAME")]
    pub run: String,
    /// Router endpoint(s) to connect to [default: tcp/127.0.0.1:7447]; repeat for several.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Zenoh JSON5 config file (TLS, access control, ...); the endpoints above are
    /// applied on top. See docs/lab.md.
    #[arg(long, value_name = "FILE", conflicts_with = "pki")]
    pub zenoh_config: Option<PathBuf>,
    /// The lab's PKI (`pushswarm certs`): this role joins over TLS with its own
    /// certificate (DIR/<role>.json5).
    #[arg(long, value_name = "DIR")]
    pub pki: Option<PathBuf>,
    /// Real-time clock (a lab) instead of lockstep (every tick waits for every command).
    #[arg(long)]
    pub realtime: bool,
}

/// The scenario a simulator, bridge or coordinator runs.
#[derive(Args, Clone)]
pub struct ScenarioArgs {
    /// The scenario file (TOML; README: scenario format).
    #[arg(long, value_name = "FILE")]
    pub scenario: PathBuf,
    /// Seed of the run's noise, in place of the scenario's `seed`.
    #[arg(long)]
    pub seed: Option<u64>,
}

#[derive(Subcommand)]
pub enum Cmd {
    /// Run a scenario: a router plus one OS process per robot (or all in one with
    /// --in-process). Writes summary.json, run.mcap and trajectories.svg into --out.
    #[command(after_help = "Examples:
  pushswarm run scenarios/thesis/ch4-ellipse-20.toml
  pushswarm run scenarios/thesis/ch2-s5.toml --transport none --seed 3 --out runs/s5
  pushswarm run scenarios/goto-8.toml --foxglove 127.0.0.1:8765")]
    Run {
        /// The scenario file (TOML; README: scenario format).
        scenario: PathBuf,
        /// Output folder [default: runs/<scenario>-<unix ms>/].
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Seed of the run's noise, in place of the scenario's `seed`.
        #[arg(long)]
        seed: Option<u64>,
        /// Every role in this process, each with its own Zenoh session (one process, same
        /// messages).
        #[arg(long)]
        in_process: bool,
        /// Real-time clock instead of lockstep: ticks at the scenario's rate, late commands
        /// are late.
        #[arg(long)]
        realtime: bool,
        /// `zenoh` (a router and a session per role) or `none` (every core in one
        /// thread through the codec, no router; lockstep only, same outputs).
        #[arg(long, value_enum, default_value_t = Transport::Zenoh)]
        transport: Transport,
        /// Router endpoint to listen on (default: a free TCP port on 127.0.0.1), e.g.
        /// tcp/0.0.0.0:7447 for agents on other hosts.
        #[arg(long, value_name = "ENDPOINT")]
        listen: Option<String>,
        /// Zenoh JSON5 config file for the router and every role (TLS, access control).
        #[arg(long, value_name = "FILE", conflicts_with = "pki")]
        zenoh_config: Option<PathBuf>,
        /// The lab's PKI (`pushswarm certs`): the router and every role over TLS, each
        /// with its own certificate; the router listens on tls/127.0.0.1 (or --listen).
        #[arg(long, value_name = "DIR")]
        pki: Option<PathBuf>,
        /// Allow --listen on an address other hosts reach without --pki: anyone on that
        /// network can then read the run, and join it with the run's key.
        #[arg(long)]
        insecure: bool,
        /// The run's name, the `<run>` of its keys (default: the scenario's name, this
        /// process's id and the time); an agent restarted by hand joins with it.
        #[arg(long, value_name = "NAME")]
        run: Option<String>,
        /// End the run when any role process fails, an agent included (by default a
        /// lost agent loses its robot and the run goes on).
        #[arg(long)]
        fail_fast: bool,
        /// A real lab: `pushswarm bridge` with this lab file in place of the simulator
        /// (real time; docs/lab.md).
        #[arg(long, value_name = "FILE")]
        lab: Option<PathBuf>,
        /// Rehearse the lab: the simulator serves virtual e-puck2s and a NatNet server on
        /// loopback, and the bridge runs in front of it (real time; the lab file and the
        /// latency report land in the output folder).
        #[arg(long)]
        virtual_lab: bool,
        #[command(flatten)]
        realism: VirtualLabArgs,
        /// Serve a live Foxglove view of the run on host:port (e.g. 127.0.0.1:8765):
        /// the 3D scene and every message, on topics without the run's name.
        #[arg(long, value_name = "HOST:PORT")]
        foxglove: Option<String>,
    },
    /// Run a campaign: scenarios x seeds, into results.csv, the tables, a box plot and
    /// report.html (open it in a browser).
    #[command(after_help = "Examples:
  pushswarm campaign scenarios/campaigns/ch2.toml --transport none
  pushswarm campaign scenarios/campaigns/ch4-sim.toml --jobs 1 --out runs/ch4
  pushswarm campaign scenarios/campaigns/ch2.toml --out runs/ch2 --report-only")]
    Campaign {
        /// The campaign file (TOML: name, seeds, scenarios relative to it, multi_process).
        campaign: PathBuf,
        /// Output folder [default: runs/campaign-<file stem>/]; one sub-folder per run.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Runs at a time.
        #[arg(long, default_value_t = 2)]
        jobs: usize,
        /// Run nothing: rebuild results.csv, plots, tables and report.html from the run
        /// folders in the output folder (e.g. of an interrupted campaign).
        #[arg(long)]
        report_only: bool,
        /// `zenoh` (each run over its own router) or `none` (each run's cores in one
        /// thread, no router); results.csv is the same either way.
        #[arg(long, value_enum, default_value_t = Transport::Zenoh)]
        transport: Transport,
    },
    /// Run the built-in demo: eight e-pucks spiral in from a ring and face the box in the
    /// middle (one process per robot; no files needed).
    #[command(after_help = "Examples:
  pushswarm demo
  pushswarm demo --out runs/demo --in-process")]
    Demo {
        /// Output folder [default: runs/demo-<unix ms>/].
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Every role in this process.
        #[arg(long)]
        in_process: bool,
    },
    /// One robot's agent (started by `pushswarm run`, or by hand on a lab host).
    #[command(after_help = "Example:
  pushswarm agent --id 3 --run lab-1 --connect tcp/192.168.1.10:7447")]
    Agent {
        /// The robot's id (its index in the scenario's [[robots]]).
        #[arg(long)]
        id: u32,
        #[command(flatten)]
        bus: Bus,
    },
    /// The physics plant. With --virtual-lab it is the lab instead: every robot a
    /// virtual e-puck2 (TCP) and the scene a NatNet 4.1 server, on the lab file's
    /// addresses, for `pushswarm bridge` to run against; no Zenoh then.
    #[command(after_help = "Examples:
  pushswarm simulator --scenario s.toml --run lab-1 --connect tcp/127.0.0.1:7447
  pushswarm simulator --scenario s.toml --virtual-lab --lab lab.toml")]
    Simulator {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Serve the lab's protocols instead of publishing frames.
        #[arg(long)]
        virtual_lab: bool,
        /// The lab file (default with --virtual-lab: everything on 127.0.0.1, NatNet on
        /// --natnet-port, robot i on port 11001 + i).
        #[arg(long, requires = "virtual_lab", value_name = "FILE")]
        lab: Option<PathBuf>,
        #[command(flatten)]
        realism: VirtualLabArgs,
        /// Virtual lab: write what it measured (frames, commands, the NatNet frame →
        /// wheel command latency) to this JSON file.
        #[arg(long, requires = "virtual_lab", value_name = "FILE")]
        report: Option<PathBuf>,
        /// Virtual lab: stop after this many seconds, whoever comes and goes (default:
        /// 2 s after its last client leaves).
        #[arg(long, requires = "virtual_lab", value_name = "SECONDS")]
        for_s: Option<f64>,
        /// Run name (`pushswarm/<run>/...`); needed unless --virtual-lab.
        #[arg(long, required_unless_present = "virtual_lab", value_name = "NAME")]
        run: Option<String>,
        /// Router endpoint(s) to connect to [default: tcp/127.0.0.1:7447].
        #[arg(long, value_name = "ENDPOINT")]
        connect: Vec<String>,
        /// Zenoh JSON5 config file (TLS, access control).
        #[arg(long, value_name = "FILE", conflicts_with = "pki")]
        zenoh_config: Option<PathBuf>,
        /// The lab's PKI (`pushswarm certs`): joins with the simulator's certificate.
        #[arg(long, value_name = "DIR")]
        pki: Option<PathBuf>,
        /// Real-time clock instead of lockstep.
        #[arg(long)]
        realtime: bool,
    },
    /// Real robots in place of the simulator: reads the motion capture (NatNet), publishes
    /// frames, drives each robot over its link, stops every robot when its commands or
    /// the motion capture stop. Real time.
    #[command(after_help = "Example:
  pushswarm bridge --scenario s.toml --lab lab.toml --run lab-1 --connect tcp/192.168.1.10:7447")]
    Bridge {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// The lab file: motion-capture server, rigid-body ids, robot links (docs/lab.md).
        #[arg(long, value_name = "FILE")]
        lab: PathBuf,
        /// Stamp each command with its motion-capture frame number in LED2's colour, so
        /// the virtual lab can measure the frame → command latency.
        #[arg(long)]
        stamp_frames: bool,
        #[command(flatten)]
        bus: Bus,
    },
    /// The lab, before every run: `pushswarm lab check --lab LAB.toml [--jog]`.
    #[command(subcommand, after_help = "Example:\n  pushswarm lab check --lab lab.toml --jog")]
    Lab(LabCmd),
    /// The e-stop: zero wheel speeds to every robot of a lab file, at once, each over a
    /// link of its own (no bridge, no router, no motion capture needed). An e-puck2
    /// serves one WiFi client at a time: a robot still held by a live bridge does not
    /// answer (stop the bridge, or use this once it is gone). Exit 0 only when every
    /// robot acknowledged.
    #[command(after_help = "Example:
  pushswarm stop --lab lab.toml")]
    Stop {
        /// The lab file (its robots' links).
        #[arg(long, value_name = "FILE")]
        lab: PathBuf,
        /// How long to keep trying each robot, s.
        #[arg(long, value_name = "SECONDS", default_value_t = 3.0)]
        patience_s: f64,
    },
    /// The task layer: targets, the swarm's density, the run's summary.
    #[command(after_help = "Example:
  pushswarm coordinator --scenario s.toml --run lab-1 --connect tcp/192.168.1.10:7447")]
    Coordinator {
        #[command(flatten)]
        scenario: ScenarioArgs,
        #[command(flatten)]
        bus: Bus,
    },
    /// A standalone Zenoh router for lab set-ups (roles on several hosts). Ctrl-C stops it.
    #[command(after_help = "Examples:
  pushswarm router --pki lab-pki --listen tls/0.0.0.0:7447
  pushswarm router --pki lab-pki --listen tls/127.0.0.1:7447 --connect tls/10.0.0.1:7447   # a robot host's")]
    Router {
        /// Endpoint(s) to listen on; repeat for several.
        #[arg(long, default_value = pushswarm::session::DEFAULT_ENDPOINT, value_name = "ENDPOINT")]
        listen: Vec<String>,
        /// Other routers to join (a robot host's router joined to the lab PC's); repeat
        /// for several.
        #[arg(long, value_name = "ENDPOINT")]
        connect: Vec<String>,
        /// Zenoh JSON5 config file (TLS, access control).
        #[arg(long, value_name = "FILE", conflicts_with = "pki")]
        zenoh_config: Option<PathBuf>,
        /// The lab's PKI (`pushswarm certs`): mutual TLS and the access-control list of
        /// DIR/router.json5, with the router's certificate.
        #[arg(long, value_name = "DIR")]
        pki: Option<PathBuf>,
    },
    /// A lab's identities: a CA, one certificate and key per role (router, coordinator,
    /// simulator, bridge, recorder, viewer, agent-0 ... agent-<N-1>), the router's config
    /// (mutual TLS, access control by certificate name) and one client config per role.
    /// Roles use them with --pki DIR.
    #[command(after_help = "Example:
  pushswarm certs --robots 12 --out lab-pki --host 10.0.0.1
  pushswarm run scenarios/goto-8.toml --pki lab-pki")]
    Certs {
        /// Robots of the lab (agent-0 ... agent-<N-1>).
        #[arg(long, value_name = "N")]
        robots: u32,
        /// The folder to write (ca.pem, certs/, <role>.json5).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// A name or address the routers are reached at, besides localhost and
        /// 127.0.0.1 (the lab PC's); repeat for several.
        #[arg(long, value_name = "HOST")]
        host: Vec<String>,
        /// Zenoh's link lease in every config, s: a host cut off for longer is lost
        /// (its robots stopped) and rejoins when it is back.
        #[arg(long, value_name = "SECONDS", default_value_t = 10.0)]
        lease_s: f64,
        /// Replace a PKI already in the folder.
        #[arg(long)]
        force: bool,
    },
    /// Measure the performance figures of the README: the 20-robot runs one process per
    /// robot and in one process side by side, where a tick's time goes, the step
    /// benchmarks. Medians of 3.
    #[command(after_help = "Examples:
  pushswarm bench
  pushswarm bench --quick")]
    Bench {
        /// Folder with goto-20.toml and thesis/ch4-ellipse-20.toml.
        #[arg(long, default_value = "scenarios", value_name = "DIR")]
        scenarios: PathBuf,
        /// One repeat, fewer ticks.
        #[arg(long)]
        quick: bool,
    },
    /// Only the agent coverage-step benchmark.
    #[command(after_help = "Example:\n  pushswarm bench-coverage")]
    BenchCoverage,
    /// Only the LTV MPC step benchmark: clarabel and the condensed dual active-set solver
    /// side by side (step time, solve time, iterations, ratio, and the largest difference
    /// of their inputs on the same QPs).
    #[command(after_help = "Example:\n  pushswarm bench-mpc --json")]
    BenchMpc {
        /// Print a JSON array of objects with `solver`, `horizon`, `median_us`, `p99_us`.
        #[arg(long)]
        json: bool,
    },
    /// Only the team-pushing benchmarks: the force distribution (thesis (3.22), NNLS) per
    /// tick, and the contact placement (3.16)-(3.19).
    #[command(after_help = "Example:\n  pushswarm bench-force-qp")]
    BenchForceQp,
    /// The line-tracking check of thesis §2.4.7: in contact with the box, track a line
    /// that starts beside the robot, with and without the pushing constraint.
    #[command(after_help = "Example:\n  pushswarm line-tracking --offset 0.1 --out runs")]
    LineTracking {
        /// Lateral offset of the line, m.
        #[arg(long, default_value_t = 0.05)]
        offset: f64,
        /// Where to write line-tracking.svg.
        #[arg(long, default_value = "runs", value_name = "DIR")]
        out: PathBuf,
        /// The LTV MPC's QP solver: `clarabel` or `condensed`.
        #[arg(long, default_value = "condensed", value_parser = ["clarabel", "condensed"])]
        mpc_solver: String,
    },
    /// Plan a push scenario without running it: the pushes (side, start, end, points,
    /// preemptive or not) the pushing robot would execute, and the planning time.
    /// Exit 1 when there is no plan.
    #[command(after_help = "Example:\n  pushswarm plan scenarios/thesis/ch2-s5.toml --from 0.4,0.3,0")]
    Plan {
        /// A scenario with `mode = "push"`.
        scenario: PathBuf,
        /// Plan from this object pose `x,y,theta` instead of the scenario's.
        #[arg(long, value_parser = pushswarm::commands::parse_pose, value_name = "X,Y,THETA")]
        from: Option<[f64; 3]>,
        /// The planner, in place of the scenario's `controller.push.planner`.
        #[arg(long, value_enum)]
        planner: Option<Planner>,
    },
    /// Choose contacts for a team scenario (thesis §3.1.6): random candidates, the
    /// compatibility filter, the best by MHD, a local refinement; prints the contacts
    /// and their indices. Exit 1 when no candidate is compatible.
    #[command(after_help = "Example:\n  pushswarm team-select scenarios/thesis/ch3-ellipse-3.toml")]
    TeamSelect {
        /// A scenario with `mode = "team"`.
        scenario: PathBuf,
        /// Random contact sets to draw.
        #[arg(long, default_value_t = 400)]
        candidates: usize,
        /// The MHD's form: "angle" (a distance, smaller is better) or "cosine" (as
        /// printed, (3.7)-(3.8), larger is better).
        #[arg(long, default_value = "angle", value_parser = ["angle", "cosine"])]
        mhd: String,
    },
    /// Place a team scenario's robots for its task (thesis §3.2.1, (3.16)-(3.19)): the
    /// contact angles that give the object the wrench each motion of the task needs with
    /// the least force, the robots apart; a global grid search, then a pattern search from
    /// the best grid points. Prints the optimum and the scenario's own contacts. With
    /// --closed-loop, then a pattern search whose cost is the object's tracking error in
    /// whole runs of the scenario (the plant and the force controller), from the
    /// scenario's own contacts and from the model's optimum. Exit 1 when no placement is
    /// admissible.
    #[command(
        after_help = "Examples:\n  pushswarm team-optimise scenarios/thesis/ch3-bspline-3-guess.toml\n  pushswarm team-optimise scenarios/thesis/ch3-poly-2-guess.toml --closed-loop"
    )]
    TeamOptimise {
        /// A scenario with `mode = "team"`.
        scenario: PathBuf,
        #[command(flatten)]
        placement: pushswarm::commands::PlacementOptions,
    },
    /// Re-run fresh agent and coordinator cores over a recorded run's inputs and compare
    /// their outputs with the recorded ones, byte for byte; prints the first difference.
    /// Needs a lockstep recording (the default of `pushswarm run`): a real-time, lab or
    /// virtual-lab recording is refused (exit 2). Exit 0 when identical, 1 when they differ.
    #[command(after_help = "Example:\n  pushswarm replay runs/goto-8-1700000000000/run.mcap --robot 3")]
    Replay {
        /// The run's recording.
        mcap: PathBuf,
        /// Replay only this robot's agent.
        #[arg(long)]
        robot: Option<u32>,
        /// Replay against this scenario file instead of the recorded scenario (with the
        /// recorded seed), to see where a changed parameter departs from the run.
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
    },
    /// Record a run that another process started (a lab run, roles on several hosts):
    /// run.mcap, and when the run ends summary.json and the plots, as `pushswarm run`
    /// writes them. Ctrl-C stops it and writes what it has (exit 130).
    #[command(
        after_help = "Example:\n  pushswarm record --run lab-1 --connect tcp/192.168.1.10:7447 --out runs/lab-1"
    )]
    Record {
        /// Run name, as the roles were started with.
        #[arg(long, value_name = "NAME")]
        run: String,
        /// Router endpoint(s) to connect to.
        #[arg(long, default_value = pushswarm::session::DEFAULT_ENDPOINT, value_name = "ENDPOINT")]
        connect: Vec<String>,
        /// Zenoh JSON5 config file (TLS, access control).
        #[arg(long, value_name = "FILE", conflicts_with = "pki")]
        zenoh_config: Option<PathBuf>,
        /// The lab's PKI (`pushswarm certs`): joins with the recorder's certificate.
        #[arg(long, value_name = "DIR")]
        pki: Option<PathBuf>,
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Serve a live Foxglove view on host:port (e.g. 127.0.0.1:8765).
        #[arg(long, value_name = "HOST:PORT")]
        foxglove: Option<String>,
    },
    /// Write the JSON Schemas of every message, of the resolved scenario and of the
    /// scenario file into a folder (one `<Name>.json` each).
    #[command(after_help = "Example:\n  pushswarm schema schemas/")]
    Schema {
        /// The folder (created if missing).
        dir: PathBuf,
    },
    /// Print a shell completion script to standard output.
    #[command(after_help = "Examples:
  pushswarm completions bash > ~/.local/share/bash-completion/completions/pushswarm
  pushswarm completions zsh > ~/.zfunc/_pushswarm
  pushswarm completions fish > ~/.config/fish/completions/pushswarm.fish")]
    Completions {
        /// The shell.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
}

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::CommandFactory;

    /// Every subcommand has an example and every argument a help text (`--help` is the
    /// reference a user reads first).
    #[test]
    fn every_subcommand_and_argument_is_explained() {
        let cli = Cli::command();
        cli.clone().debug_assert();
        for sub in cli.get_subcommands().filter(|s| s.get_name() != "help") {
            let after = sub.get_after_help().map(|h| h.to_string()).unwrap_or_default();
            assert!(after.contains("Example"), "`pushswarm {}` has no example", sub.get_name());
            assert!(sub.get_about().is_some(), "`pushswarm {}` has no description", sub.get_name());
            for arg in sub.get_arguments().filter(|a| !["help", "version"].contains(&a.get_id().as_str())) {
                assert!(arg.get_help().is_some(), "`pushswarm {} {}` has no help text", sub.get_name(), arg.get_id());
            }
        }
    }
}

/// `--planner` (`controller.push.planner`).
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Planner {
    Thesis,
    Lattice,
    Auto,
}

impl From<Planner> for protocol::scenario::controller::PushPlanner {
    fn from(p: Planner) -> Self {
        match p {
            Planner::Thesis => Self::Thesis,
            Planner::Lattice => Self::Lattice,
            Planner::Auto => Self::Auto,
        }
    }
}
