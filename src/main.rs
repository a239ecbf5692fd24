//! `pushswarm`: the launcher CLI, and every role as a subcommand so one robot's agent can
//! run on another host. The command line is in [`cli`]; the exit codes in
//! [`pushswarm::exit`].

mod cli;

use clap::{CommandFactory, Parser};
use cli::{Bus, Cli, Cmd, LabCmd};
use protocol::keys::Keys;
use pushswarm::bench_cmds;
use pushswarm::commands;
use pushswarm::exit;
use pushswarm::launcher::{self, LaunchError, RunOptions};
use pushswarm::roles::{agent_node, coordinator_node, simulator_node, Clock};
use pushswarm::session::BusOptions;
use std::process::ExitCode;

fn runtime_with(workers: usize) -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(workers).enable_all().build().expect("tokio runtime")
}

fn runtime() -> tokio::runtime::Runtime {
    runtime_with(2)
}

/// The bus options of a role started by hand, its Zenoh config checked (a bad file is
/// bad input, exit 2, not a lost role).
fn bus_opts(b: &Bus, role: &str) -> Result<BusOptions, ExitCode> {
    let endpoints = match (&b.pki, b.connect.is_empty()) {
        (_, false) => b.connect.clone(),
        (Some(_), true) => vec![pushswarm::session::DEFAULT_ENDPOINT.replace("tcp/", "tls/")],
        (None, true) => vec![pushswarm::session::DEFAULT_ENDPOINT.to_string()],
    };
    let opts =
        with_pki(BusOptions { endpoints, config_file: b.zenoh_config.clone(), ..Default::default() }, &b.pki, role)?;
    pushswarm::session::client_config(&opts).map_err(exit::bad_input)?;
    keys_of(b).map_err(exit::bad_input)?;
    Ok(opts)
}

/// `opts` with identity `role` of the PKI in `pki`, if one is given (its config must be there).
fn with_pki(opts: BusOptions, pki: &Option<std::path::PathBuf>, role: &str) -> Result<BusOptions, ExitCode> {
    let Some(dir) = pki else { return Ok(opts) };
    let file = pushswarm::pki::config_path(dir, role);
    if !file.is_file() {
        return Err(exit::bad_input(format!(
            "--pki {}: no {} (made by `pushswarm certs`, with enough --robots?)",
            dir.display(),
            file.display()
        )));
    }
    Ok(opts.with_pki(dir, role))
}

/// The run's keys, with the run's key from the environment ([`protocol::auth::ENV`]).
fn keys_of(b: &Bus) -> Result<Keys, String> {
    let secret = protocol::auth::RunKey::from_env()?;
    if secret.is_none() && b.pki.is_none() {
        tracing::warn!(
            "run {}: no --pki and no {}: this role trusts any session that reaches its router",
            b.run,
            protocol::auth::ENV
        );
    }
    Ok(Keys::new(&b.run)?.with_secret(secret))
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

/// A run's table and exit code ([`pushswarm::exit`]).
fn finished(r: Result<launcher::RunOutcome, LaunchError>) -> ExitCode {
    match r {
        Ok(o) => {
            println!("{}", launcher::table(&o));
            if o.summary.interrupted {
                eprintln!("interrupted: the outputs so far are in {}", o.out_dir.display());
            }
            ExitCode::from(o.exit_code())
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

fn load(path: &std::path::Path, seed: Option<u64>) -> Result<protocol::Scenario, ExitCode> {
    protocol::scenario::load_with_seed(path, seed).map_err(exit::bad_input)
}

/// A scenario role's input, checked before it starts: its scenario and its bus.
fn role_inputs(
    scenario: &cli::ScenarioArgs,
    bus: &Bus,
    role: &str,
) -> Result<(protocol::Scenario, BusOptions), ExitCode> {
    Ok((load(&scenario.scenario, scenario.seed)?, bus_opts(bus, role)?))
}

/// A role process: logs its start and its end (info), and exits 0 or 3 (a role's input
/// was checked before). One worker thread is plenty beside Zenoh's own.
fn role<F, T>(what: &str, details: String, f: F) -> ExitCode
where
    F: std::future::Future<Output = Result<T, pushswarm::bus::Error>>,
{
    tracing::info!("{what}: starting, {details} (pid {})", std::process::id());
    match runtime_with(1).block_on(f) {
        Ok(_) => {
            tracing::info!("{what}: ended");
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::info!("{what}: ended with an error");
            exit::internal(format!("{what}: {e}"))
        }
    }
}

/// Whether this process runs all of Zenoh's work on one thread
/// ([`pushswarm::session::ZENOH_RUNTIME`]): role processes, the launcher of a
/// multi-process run and the bench. The launcher of in-process runs and campaigns keeps
/// Zenoh's default runtimes: with every session of a run (two runs in a campaign) on one
/// thread, one in-process run of 135 lost the simulator's final report (cause not
/// established), which the default runtimes have not shown over many campaigns.
fn one_zenoh_thread(cmd: &Cmd) -> bool {
    match cmd {
        Cmd::Run { in_process, .. } | Cmd::Demo { in_process, .. } => !in_process,
        Cmd::Campaign { .. } => false,
        // A router routes for a whole lab: on one thread, closing a dead robot host's
        // link stalled every other link for about 2 s, past a 1 s lease.
        Cmd::Router { .. } => false,
        _ => true,
    }
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,zenoh=warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    // Before any thread starts (none reads the environment yet: the tracing subscriber
    // and the parser start none).
    if one_zenoh_thread(&cli.cmd) {
        pushswarm::session::use_one_zenoh_thread();
    }
    // A panic anywhere on this thread is an internal error (exit 3), not Rust's 101; the
    // default hook has printed where it was.
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| dispatch(cli.cmd))) {
        Ok(code) => code,
        Err(_) => ExitCode::from(exit::INTERNAL),
    }
}

fn dispatch(cmd: Cmd) -> ExitCode {
    match cmd {
        Cmd::Run {
            scenario,
            out,
            seed,
            in_process,
            realtime,
            transport,
            listen,
            zenoh_config,
            pki,
            insecure,
            run,
            fail_fast,
            lab,
            virtual_lab,
            realism,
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
            pki,
            insecure,
            run_key: None,
            progress: true,
            exe: None,
            run,
            fail_fast,
            lab,
            virtual_lab,
            realism: realism.realism(),
            natnet_port: realism.natnet_port,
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
                Err(e) => exit::internal(e),
            }
        }
        Cmd::Agent { id, bus } => {
            let opts = match bus_opts(&bus, &format!("agent-{id}")) {
                Ok(o) => o,
                Err(c) => return c,
            };
            role(&format!("agent {id}"), format!("run {} via {:?}", bus.run, opts.endpoints), async {
                let keys = keys_of(&bus)?;
                let s = pushswarm::bus::client(&opts).await?;
                match agent_node::run(s, keys, id, clock(&bus)).await? {
                    (agent_node::End::Summary, _) => Ok(()),
                    (agent_node::End::Crashed { time_s }, _) => {
                        Err(format!("scheduled crash at t = {time_s:.2} s").into())
                    }
                    (agent_node::End::Lost(why) | agent_node::End::Failed(why), _) => Err(why.into()),
                }
            })
        }
        Cmd::Simulator { scenario, virtual_lab: true, lab, realism, report, for_s, .. } => {
            let natnet_port = realism.natnet_port;
            match load(&scenario.scenario, scenario.seed) {
                Ok(sc) => {
                    tracing::info!("virtual lab: starting (pid {})", std::process::id());
                    let opts =
                        pushswarm::roles::virtual_lab_node::Options { report, for_s, realism: realism.realism() };
                    let code = runtime().block_on(commands::virtual_lab(sc, lab.as_deref(), natnet_port, opts));
                    tracing::info!("virtual lab: ended");
                    code
                }
                Err(c) => c,
            }
        }
        Cmd::Simulator { run: None, .. } => exit::bad_input("simulator: --run is required (or --virtual-lab)"),
        Cmd::Simulator { scenario, run: Some(run), connect, zenoh_config, pki, realtime, .. } => {
            let bus = Bus { run, connect, zenoh_config, pki, realtime };
            let (sc, opts) = match role_inputs(&scenario, &bus, "simulator") {
                Ok(x) => x,
                Err(c) => return c,
            };
            role("simulator", format!("run {} ({}) via {:?}", bus.run, sc.name, opts.endpoints), async {
                let keys = keys_of(&bus)?;
                let s = pushswarm::bus::client(&opts).await?;
                simulator_node::run(s, keys, sc, clock(&bus)).await
            })
        }
        Cmd::Bridge { scenario, lab, stamp_frames, bus } => {
            let (sc, opts) = match role_inputs(&scenario, &bus, "bridge") {
                Ok(x) => x,
                Err(c) => return c,
            };
            let lab = match bridge::Lab::load(&lab) {
                Ok(l) => l,
                Err(e) => return exit::bad_input(e),
            };
            // Bad input is told before anything starts (the guardian's child would only repeat it).
            let checked =
                Keys::new(&bus.run).map_err(|e| e.to_string()).and_then(|k| bridge::Bridge::new(&sc, &lab, k));
            if let Err(e) = checked {
                return exit::bad_input(e);
            }
            if std::env::var_os(pushswarm::roles::guardian::ENV).is_none() {
                // This process is the guardian; the bridge proper runs in the link process.
                return pushswarm::roles::guardian::guard(&lab);
            }
            pushswarm::roles::guardian::beat_if_guarded();
            role("bridge", format!("run {} ({}) via {:?}", bus.run, sc.name, opts.endpoints), async {
                let keys = keys_of(&bus)?;
                let s = pushswarm::bus::client(&opts).await?;
                let o = pushswarm::roles::bridge_node::Options { stamp_frames };
                pushswarm::roles::bridge_node::run(s, keys, sc, lab, o).await
            })
        }
        Cmd::Lab(LabCmd::Check { lab, jog }) => {
            let lab = match bridge::Lab::load(&lab) {
                Ok(l) => l,
                Err(e) => return exit::bad_input(e),
            };
            match pushswarm::lab_check::run(&lab, jog) {
                Ok(check) => {
                    print!("{}", check.table());
                    if check.problems().is_empty() {
                        ExitCode::SUCCESS
                    } else {
                        ExitCode::from(1)
                    }
                }
                Err(e) => exit::internal(e),
            }
        }
        Cmd::Stop { lab, patience_s } => {
            let lab = match bridge::Lab::load(&lab) {
                Ok(l) => l,
                Err(e) => return exit::bad_input(e),
            };
            if !(patience_s.is_finite() && (0.05..=60.0).contains(&patience_s)) {
                return exit::bad_input(format!("--patience-s {patience_s} is outside [0.05, 60]"));
            }
            commands::stop(&lab, std::time::Duration::from_secs_f64(patience_s))
        }
        Cmd::Coordinator { scenario, bus } => {
            let (sc, opts) = match role_inputs(&scenario, &bus, "coordinator") {
                Ok(x) => x,
                Err(c) => return c,
            };
            role("coordinator", format!("run {} ({}) via {:?}", bus.run, sc.name, opts.endpoints), async {
                let keys = keys_of(&bus)?;
                let s = pushswarm::bus::client(&opts).await?;
                let r = coordinator_node::run(s.clone(), keys, sc).await;
                // Closed, not dropped: what was put (the summary) is sent first.
                let _ = s.close().await;
                if let Ok(summary) = &r {
                    let verdict = if summary.success { "SUCCESS" } else { "FAILURE" };
                    tracing::info!("coordinator: {verdict} ({}) at t = {:.2} s", summary.reason, summary.sim_time_s);
                }
                r
            })
        }
        Cmd::Router { listen, connect, zenoh_config, pki } => {
            let opts = BusOptions {
                endpoints: listen.clone(),
                config_file: zenoh_config,
                router_connect: connect,
                ..Default::default()
            };
            let opts = match with_pki(opts, &pki, "router") {
                Ok(o) => o,
                Err(c) => return c,
            };
            if let Err(e) = pushswarm::session::router_config(&opts) {
                return exit::bad_input(e);
            }
            role("router", format!("listening on {listen:?}"), async {
                let _r = pushswarm::bus::router(&opts).await?;
                eprintln!("router listening on {listen:?}; Ctrl-C stops it");
                pushswarm::roles::stop_signal().await;
                Ok(())
            })
        }
        Cmd::Bench { scenarios, quick } => match runtime().block_on(pushswarm::bench::all(&scenarios, quick)) {
            Ok(table) => {
                println!("{table}");
                ExitCode::SUCCESS
            }
            Err(e) => exit::internal(e),
        },
        Cmd::Campaign { campaign, out, jobs, report_only, transport } => {
            if let Err(e) = pushswarm::campaign::check(&campaign) {
                return exit::bad_input(e);
            }
            let out = out.unwrap_or_else(|| pushswarm::campaign::default_out(&campaign));
            let rows = if report_only {
                pushswarm::campaign::report(&campaign, &out)
            } else {
                runtime().block_on(pushswarm::campaign::run(&campaign, &out, jobs, transport))
            };
            match rows {
                Ok(rows) => {
                    println!("{}", pushswarm::campaign::table(&rows));
                    println!("results: {0}/report.html, {0}/results.csv, {0}/times.svg", out.display());
                    if pushswarm::campaign::interrupted(&rows) {
                        eprintln!("interrupted: the runs that ended are in {}", out.display());
                        ExitCode::from(exit::INTERRUPTED)
                    } else {
                        exit::task(rows.iter().all(|r| r.outcome.as_ref().is_ok_and(|o| o.summary.success)))
                    }
                }
                Err(e) => exit::internal(e),
            }
        }
        Cmd::BenchCoverage => bench_cmds::coverage(),
        Cmd::LineTracking { offset, out, mpc_solver } => {
            bench_cmds::line_tracking(offset, &out, mpc_solver == "condensed")
        }
        Cmd::BenchForceQp => bench_cmds::force_qp(),
        Cmd::BenchMpc { json } => bench_cmds::mpc(json),
        Cmd::Plan { scenario, from, planner } => commands::plan(&scenario, from, planner.map(Into::into)),
        Cmd::TeamSelect { scenario, candidates, mhd } => commands::team_select(&scenario, candidates, &mhd),
        Cmd::TeamOptimise { scenario, placement } => commands::team_optimise(&scenario, &placement),
        Cmd::Certs { robots, out, host, lease_s, force } => {
            match pushswarm::pki::generate(&pushswarm::pki::CertsOptions {
                robots,
                out: out.clone(),
                hosts: host,
                lease_s,
                force,
            }) {
                Ok(files) => {
                    println!(
                        "wrote {} files in {}: ca.pem, certs/, router.json5 and one <role>.json5 per role",
                        files.len(),
                        out.display()
                    );
                    println!("keep certs/*.key private; a host needs ca.pem, its roles' certs and configs");
                    ExitCode::SUCCESS
                }
                Err(e) => exit::bad_input(e),
            }
        }
        Cmd::Record { run, connect, zenoh_config, pki, out, foxglove } => {
            let bus = match with_pki(
                BusOptions { endpoints: connect, config_file: zenoh_config, ..Default::default() },
                &pki,
                "recorder",
            ) {
                Ok(b) => b,
                Err(c) => return c,
            };
            let opts = launcher::RecordOptions { run, bus, out, progress: true, foxglove };
            finished(runtime().block_on(launcher::record(opts)))
        }
        Cmd::Replay { mcap, robot, scenario } => commands::replay(&mcap, robot, scenario.as_deref()),
        Cmd::Schema { dir } => match commands::write_schemas(&dir) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => exit::internal(format!("{}: {e}", dir.display())),
        },
        Cmd::Completions { shell } => {
            let mut script = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "pushswarm", &mut script);
            match std::io::Write::write_all(&mut std::io::stdout(), &script) {
                Ok(()) => ExitCode::SUCCESS,
                // A closed pipe (`| head`) is the reader's choice, no error.
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
                Err(e) => exit::internal(e),
            }
        }
    }
}
