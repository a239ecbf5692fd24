//! A run over Zenoh: the run's router on loopback (or `--listen`), a recorder session,
//! every role as an OS process of its own (or all in this process with `--in-process`),
//! and the event loop that records, shows progress and waits for the summary.

use super::{free_loopback_endpoint, other, LaunchError, Ran, RunOptions};
use crate::bus;
use crate::recorder::Recorder;
use crate::roles::{agent_node, coordinator_node, simulator_node, Clock};
use crate::session::BusOptions;
use indicatif::{ProgressBar, ProgressStyle};
use protocol::keys::Keys;
use protocol::Scenario;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

enum Event {
    Sample(String, Vec<u8>),
    RoleEnded(String, Result<(), String>),
}

fn role_args(keys_run: &str, endpoint: &str, zcfg: &Option<PathBuf>, realtime: bool) -> Vec<String> {
    let mut a = vec!["--run".into(), keys_run.into(), "--connect".into(), endpoint.into()];
    if let Some(c) = zcfg {
        a.push("--zenoh-config".into());
        a.push(c.display().to_string());
    }
    if realtime {
        a.push("--realtime".into());
    }
    a
}

/// Starts the router and the roles, records until the summary and the simulator's report.
pub(super) async fn run(
    opts: &RunOptions,
    sc: &Scenario,
    keys: &Keys,
    scenario_copy: &Path,
    mut recorder: Recorder,
) -> Result<Ran, LaunchError> {
    let run = keys.run();
    let endpoint = match &opts.listen {
        Some(e) => e.clone(),
        None => free_loopback_endpoint()?,
    };
    let bus_opts = BusOptions { endpoints: vec![endpoint.clone()], config_file: opts.zenoh_config.clone() };
    let clock = if opts.realtime { Clock::Realtime } else { Clock::Lockstep };

    let router = bus::router(&bus_opts).await.map_err(other("router"))?;
    let rec_session = bus::client(&bus_opts).await.map_err(other("recorder session"))?;
    let (tx, mut rx) = mpsc::unbounded_channel::<Event>();
    let _rec_sub = bus::forward(&rec_session, keys.all(), tx.clone(), Event::Sample)
        .await
        .map_err(other("recorder subscription"))?;

    let n = sc.robots.len();
    let processes;
    if opts.in_process {
        processes = 1;
        spawn_in_process(sc, keys, &bus_opts, clock, &tx).await?;
    } else {
        processes = 3 + n as u32;
        let exe = match &opts.exe {
            Some(e) => e.clone(),
            None => std::env::current_exe().map_err(other("cannot find the pushswarm executable"))?,
        };
        spawn_processes(&exe, run, &endpoint, opts, sc, scenario_copy, &tx)?;
    }
    drop(tx);

    let bar = if opts.progress { ProgressBar::new(sc.time.max_ticks()) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{bar:30}] {pos}/{len} ticks  {msg}")
            .map_err(other("progress"))?
            .progress_chars("=> "),
    );

    // Generous wall-clock bound: start-up, plus every tick waiting out its timeout in the
    // worst case would be far more; a hung run is caught by the roles' own timeouts.
    let wall_limit = Duration::from_secs_f64(120.0 + if opts.realtime { 1.5 } else { 10.0 } * sc.time.limit_s);
    let deadline = tokio::time::Instant::now() + wall_limit;
    let mut first_frame: Option<Instant> = None;
    let mut summary_at: Option<Instant> = None;
    let mut failure: Option<String> = None;
    let mut ended = 0usize;
    let mut all_ended_at: Option<Instant> = None;
    // Coordinator, simulator and one agent per robot, in any layout.
    let roles = 2 + n;
    loop {
        let wait = match (summary_at, all_ended_at) {
            // After the summary, wait for the simulator's report (its timing and the true
            // final poses): it follows at once, but a loaded machine (a test suite, a
            // campaign) can hold it for seconds; once every role has ended, briefly.
            (Some(t), None) => tokio::time::Instant::from(t + Duration::from_secs(30)),
            (Some(t), Some(e)) => {
                tokio::time::Instant::from((t + Duration::from_secs(30)).min(e + Duration::from_secs(2)))
            }
            // Every role has ended: the summary they published may still be in flight
            // (under load it can arrive after the roles' ends).
            (None, Some(t)) => tokio::time::Instant::from(t + Duration::from_secs(5)),
            (None, None) => deadline,
        };
        let ev = match tokio::time::timeout_at(wait, rx.recv()).await {
            Ok(Some(ev)) => ev,
            Ok(None) => break,
            Err(_) => {
                if summary_at.is_none() {
                    failure = Some(if all_ended_at.is_some() {
                        "every role ended without a summary".into()
                    } else {
                        format!("no result within {wall_limit:?}")
                    });
                }
                break;
            }
        };
        match ev {
            Event::Sample(k, b) => {
                let is_frame = k.ends_with("/frame");
                recorder.record(&k, &b).map_err(other("recording"))?;
                if is_frame {
                    first_frame.get_or_insert_with(Instant::now);
                    if recorder.frames.is_multiple_of(10) {
                        bar.set_position(recorder.frames);
                        let el = first_frame.map_or(0.0, |t| t.elapsed().as_secs_f64()).max(1e-6);
                        let at_goal = recorder.arrived.iter().filter(|a| **a).count();
                        bar.set_message(format!(
                            "t = {:.1} s, {:.0} ticks/s, {at_goal}/{n} at goal",
                            recorder.last_frame_time_s,
                            recorder.frames as f64 / el
                        ));
                    }
                }
                if recorder.summary.is_some() && summary_at.is_none() {
                    summary_at = Some(Instant::now());
                }
                if summary_at.is_some() && recorder.stats.is_some() {
                    break;
                }
            }
            Event::RoleEnded(name, r) => {
                ended += 1;
                if let Err(e) = r {
                    if summary_at.is_none() {
                        failure = Some(format!("{name} failed: {e}"));
                        break;
                    }
                }
                if ended == roles {
                    all_ended_at = Some(Instant::now());
                }
            }
        }
    }
    bar.finish_and_clear();
    let wall_s = match (first_frame, summary_at) {
        (Some(a), Some(b)) => (b - a).as_secs_f64(),
        _ => 0.0,
    };
    // Let the roles see the summary and leave; children left over are killed on drop.
    drop(rec_session);
    drop(router);
    Ok(Ran { recorder, failure, wall_s, processes })
}

/// One OS process per role, each reporting its end into `tx`.
fn spawn_processes(
    exe: &Path,
    run: &str,
    endpoint: &str,
    opts: &RunOptions,
    sc: &Scenario,
    scenario_copy: &Path,
    tx: &mpsc::UnboundedSender<Event>,
) -> Result<(), LaunchError> {
    let common = role_args(run, endpoint, &opts.zenoh_config, opts.realtime);
    let seed = sc.seed.to_string();
    let file = scenario_copy.display().to_string();
    let mut specs: Vec<(String, Vec<String>)> = vec![
        (
            "coordinator".into(),
            ["coordinator", "--scenario", &file, "--seed", &seed].iter().map(|s| s.to_string()).collect(),
        ),
        (
            "simulator".into(),
            ["simulator", "--scenario", &file, "--seed", &seed].iter().map(|s| s.to_string()).collect(),
        ),
    ];
    for i in 0..sc.robots.len() {
        specs.push((format!("agent {i}"), vec!["agent".into(), "--id".into(), i.to_string()]));
    }
    for (name, mut args) in specs {
        args.extend(common.iter().cloned());
        let mut child = tokio::process::Command::new(exe)
            .args(&args)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            // Fewer Zenoh threads per process: 20 processes share 2 cores.
            .env("ZENOH_RUNTIME", std::env::var("ZENOH_RUNTIME").unwrap_or_else(|_| "(rx: (worker_threads: 1))".into()))
            .kill_on_drop(true)
            .spawn()
            .map_err(other(&format!("cannot start {name}")))?;
        let tx = tx.clone();
        tokio::spawn(async move {
            let r = match child.wait().await {
                Ok(s) if s.success() => Ok(()),
                Ok(s) => Err(format!("exited with {s}")),
                Err(e) => Err(e.to_string()),
            };
            let _ = tx.send(Event::RoleEnded(name, r));
        });
    }
    Ok(())
}

async fn spawn_in_process(
    sc: &Scenario,
    keys: &Keys,
    bus_opts: &BusOptions,
    clock: Clock,
    tx: &mpsc::UnboundedSender<Event>,
) -> Result<(), LaunchError> {
    let report = |tx: &mpsc::UnboundedSender<Event>, name: String, r: Result<(), String>| {
        let _ = tx.send(Event::RoleEnded(name, r));
    };
    let s = bus::client(bus_opts).await.map_err(other("coordinator session"))?;
    let (k, scn, t) = (keys.clone(), sc.clone(), tx.clone());
    tokio::spawn(async move {
        report(&t, "coordinator".into(), coordinator_node::run(s, k, scn).await.map(|_| ()).map_err(|e| e.to_string()))
    });
    let s = bus::client(bus_opts).await.map_err(other("simulator session"))?;
    let (k, scn, t) = (keys.clone(), sc.clone(), tx.clone());
    tokio::spawn(async move {
        report(
            &t,
            "simulator".into(),
            simulator_node::run(s, k, scn, clock).await.map(|_| ()).map_err(|e| e.to_string()),
        )
    });
    for i in 0..sc.robots.len() as u32 {
        let s = bus::client(bus_opts).await.map_err(other("agent session"))?;
        let (k, t) = (keys.clone(), tx.clone());
        tokio::spawn(async move {
            report(
                &t,
                format!("agent {i}"),
                agent_node::run(s, k, i, clock).await.map(|_| ()).map_err(|e| e.to_string()),
            )
        });
    }
    Ok(())
}
