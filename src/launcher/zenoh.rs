//! A run over Zenoh: the run's router on loopback (or `--listen`), the recorder on it,
//! every role as an OS process of its own (or all in this process with `--in-process`),
//! and the event loop that records, shows progress and waits for the summary.
//!
//! Faults (DESIGN.md §5): an agent that dies is reported and the run goes on without
//! its robot (`--fail-fast` ends the run instead); an agent with a restart in the
//! scenario's crash schedule is started again at once (it waits for its restart tick).
//! The coordinator or the simulator going before the summary (its liveliness token
//! gone, wherever it ran) ends the run as failed ([`super::watch`]).

use super::watch::{progress_bar, watch, Event};
use super::{free_loopback_endpoint, other, LaunchError, Ran, RunOptions};
use crate::bus;
use crate::recorder::Recorder;
use crate::roles::{agent_node, coordinator_node, simulator_node, Clock};
use crate::session::BusOptions;
use protocol::keys::Keys;
use protocol::Scenario;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

fn scheduled_crash(sc: &Scenario, robot: u32) -> bool {
    sc.faults.crashes.iter().any(|c| c.robot == robot)
}

/// Restarts an agent has left by the scenario's crash schedule.
fn scheduled_restarts(sc: &Scenario, robot: u32) -> usize {
    sc.faults.crashes.iter().filter(|c| c.robot == robot && c.restart_s.is_some()).count()
}

fn role_args(keys_run: &str, endpoint: &str, opts: &RunOptions, realtime: bool) -> Vec<String> {
    let mut a = vec!["--run".into(), keys_run.into(), "--connect".into(), endpoint.into()];
    if let Some(c) = &opts.zenoh_config {
        a.push("--zenoh-config".into());
        a.push(c.display().to_string());
    }
    if let Some(d) = &opts.pki {
        a.push("--pki".into());
        a.push(d.display().to_string());
    }
    if realtime {
        a.push("--realtime".into());
    }
    a
}

/// What provides the bodies: the simulator, a real lab's bridge, or the bridge in front
/// of the simulator's virtual lab.
enum Plant {
    Simulator,
    Lab(PathBuf),
    VirtualLab { lab: PathBuf, report: PathBuf, realism: Vec<String> },
}

/// The virtual lab's command-line flags for `r`.
fn realism_args(r: &simulator::virtual_lab::Realism) -> Vec<String> {
    let mut a: Vec<String> = [
        ("--mocap-hz", r.mocap_hz),
        ("--mocap-noise-m", r.mocap_noise_m),
        ("--mocap-noise-rad", r.mocap_noise_rad),
        ("--mocap-drop", r.mocap_drop),
        ("--wifi-latency-ms", r.wifi_latency_ms),
        ("--wifi-jitter-ms", r.wifi_jitter_ms),
        ("--wifi-loss", r.wifi_loss),
    ]
    .iter()
    .flat_map(|(k, v)| [k.to_string(), format!("{v:?}")])
    .collect();
    for (robot, v) in &r.battery_v {
        a.push("--battery".into());
        a.push(format!("{robot}={v:?}"));
    }
    a
}

impl Plant {
    fn of(opts: &RunOptions, sc: &Scenario, out: &Path) -> Result<Plant, LaunchError> {
        if opts.virtual_lab && opts.lab.is_some() {
            return Err(LaunchError::Input("--virtual-lab and --lab exclude each other".into()));
        }
        if let Some(l) = &opts.lab {
            let lab = bridge::Lab::load(l).map_err(|e| LaunchError::Input(e.to_string()))?;
            lab.check(sc).map_err(LaunchError::Input)?;
            return Ok(Plant::Lab(l.clone()));
        }
        if !opts.virtual_lab {
            if opts.realism != simulator::virtual_lab::Realism::default() || opts.natnet_port.is_some() {
                return Err(LaunchError::Input(
                    "--mocap-*, --wifi-*, --battery and --natnet-port shape the virtual lab: add --virtual-lab".into(),
                ));
            }
            return Ok(Plant::Simulator);
        }
        opts.realism.check().map_err(|e| LaunchError::Input(format!("virtual lab: {e}")))?;
        // Free loopback ports: one UDP for NatNet, one TCP per robot.
        let mut lab = bridge::Lab::loopback(sc, 0);
        let udp = std::net::UdpSocket::bind(("127.0.0.1", opts.natnet_port.unwrap_or(0)))
            .map_err(other("cannot bind the virtual lab's NatNet port"))?;
        lab.mocap.server = udp.local_addr().map_err(other("cannot find a free port"))?;
        let mut held = Vec::new();
        for r in &mut lab.robots {
            let l = std::net::TcpListener::bind("127.0.0.1:0").map_err(other("cannot find a free port"))?;
            r.link = bridge::lab::Link::Wifi(l.local_addr().map_err(other("cannot find a free port"))?);
            held.push(l);
        }
        let path = out.join("lab.toml");
        std::fs::write(&path, lab.to_toml()).map_err(other("cannot write lab.toml"))?;
        Ok(Plant::VirtualLab { lab: path, report: out.join("virtual_lab.json"), realism: realism_args(&opts.realism) })
    }
    fn is_lab(&self) -> bool {
        !matches!(self, Plant::Simulator)
    }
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
        Some(e) => {
            check_listen(e, opts)?;
            e.clone()
        }
        None if opts.pki.is_some() => free_loopback_endpoint()?.replace("tcp/", "tls/"),
        None => free_loopback_endpoint()?,
    };
    if let Some(d) = &opts.pki {
        for role in ["router", "coordinator", "simulator"]
            .iter()
            .map(|r| r.to_string())
            .chain((0..sc.robots.len()).map(|i| format!("agent-{i}")))
        {
            if !crate::pki::config_path(d, &role).is_file() {
                return Err(LaunchError::Input(format!(
                    "--pki {}: no {role}.json5 (`pushswarm certs --robots {}` makes every role's)",
                    d.display(),
                    sc.robots.len()
                )));
            }
        }
    }
    // A run without a PKI has a key of its own: its roles act only on messages tagged
    // with it ([`protocol::auth`]); with a PKI the router's access control decides.
    let secret = match (&opts.pki, &opts.run_key) {
        (Some(_), _) => None,
        (None, Some(k)) => Some(k.clone()),
        (None, None) => Some(protocol::auth::RunKey::generate()),
    };
    let keyed = keys.clone().with_secret(secret.clone());
    let keys = &keyed;
    let bus_opts = BusOptions {
        endpoints: vec![endpoint.clone()],
        config_file: opts.zenoh_config.clone(),
        frame_limit: Some(protocol::keys::frame_bound(sc.robots.len() + sc.objects.len())),
        ..Default::default()
    };
    let identity = |role: &str| match &opts.pki {
        Some(d) => bus_opts.clone().with_pki(d, role),
        None => bus_opts.clone(),
    };
    let out = scenario_copy.parent().unwrap_or(Path::new("."));
    let plant = Plant::of(opts, sc, out)?;
    if plant.is_lab() && opts.in_process {
        return Err(LaunchError::Input(
            "a lab run (--lab, --virtual-lab) runs one process per role; drop --in-process".into(),
        ));
    }
    let realtime = opts.realtime || plant.is_lab();
    let clock = if realtime { Clock::Realtime } else { Clock::Lockstep };

    let router = bus::router(&identity("router")).await.map_err(other("router"))?;
    // The recorder subscribes on the router's own session: every message reaches it
    // without a second hop over loopback TCP (and the router's links carry a quarter
    // fewer messages per tick).
    let rec_session = router.clone();
    let (tx, mut rx) = mpsc::unbounded_channel::<Event>();
    let (stop_roles, stop) = tokio::sync::watch::channel(false);
    let stop_roles = std::sync::Arc::new(stop_roles);
    let env = secret.as_ref().map(|k| k.to_hex());
    let roles_handle = Roles { tx: tx.clone(), stop, running: Default::default(), env };
    // Ctrl-C, SIGTERM or SIGHUP: the roles are stopped (the coordinator publishes its
    // summary so far), and the watch ends as interrupted.
    let signals = crate::roles::on_stop_signal({
        let (tx, stop_roles) = (tx.clone(), stop_roles.clone());
        move || {
            let _ = stop_roles.send(true);
            let _ = tx.send(Event::Stop);
        }
    });
    let _rec_sub = bus::forward(&rec_session, keys, keys.all(), tx.clone(), Event::Sample)
        .await
        .map_err(other("recorder subscription"))?;
    let _alive_sub = bus::forward_liveliness(&rec_session, keys.all_alive(), tx.clone(), Event::Alive)
        .await
        .map_err(other("liveliness subscription"))?;

    let n = sc.robots.len();
    let mut processes;
    let exe = match &opts.exe {
        Some(e) => e.clone(),
        None => std::env::current_exe().map_err(other("cannot find the pushswarm executable"))?,
    };
    let common = role_args(run, &endpoint, opts, realtime);
    if opts.insecure {
        if let Some(k) = &secret {
            let path = out.join("run.key");
            write_secret(&path, &k.to_hex())?;
            eprintln!(
                "--insecure: anyone on the network of {endpoint} can read this run; roles from other hosts join with \
                 {}=$(cat {}) in their environment",
                protocol::auth::ENV,
                path.display()
            );
        }
    }
    if opts.in_process {
        processes = 1;
        spawn_in_process(sc, keys, &identity, clock, &tx).await?;
    } else {
        processes = 3 + n as u32 + u32::from(matches!(plant, Plant::VirtualLab { .. }));
        spawn_processes(&exe, &common, sc, scenario_copy, &plant, &roles_handle)?;
    }
    let mut restarts_left: Vec<usize> =
        (0..n as u32).map(|r| if opts.in_process { 0 } else { scheduled_restarts(sc, r) }).collect();

    let bar = progress_bar(opts.progress, sc)?;
    // Generous wall-clock bound: start-up, plus every tick waiting out its timeout in the
    // worst case would be far more; a hung run is caught by the roles' own timeouts.
    let wall_limit = Duration::from_secs_f64(120.0 + if realtime { 1.5 } else { 10.0 } * sc.time.limit_s);
    let mut ended = 0usize;
    // Coordinator, simulator and one agent per robot, in any layout (and each restart).
    let mut roles = 2 + n + usize::from(matches!(plant, Plant::VirtualLab { .. }));
    let watched = watch(&mut rx, &mut recorder, keys, &bar, wall_limit, TERM_GRACE, |w, t, name, r| {
        ended += 1;
        let agent = name.strip_prefix("agent ").and_then(|i| i.parse::<u32>().ok());
        match (r, agent) {
            // A crash the scenario schedules is no failure, even with --fail-fast.
            (Err(e), Some(id)) if w.summary_at.is_none() && (!opts.fail_fast || scheduled_crash(sc, id)) => {
                super::watch::say(&bar, format!("agent {id} ended: {e}; the run goes on without it"));
                if let Some(left) = restarts_left.get_mut(id as usize).filter(|l| **l > 0) {
                    *left -= 1;
                    spawn_agent(&exe, &common, id, &roles_handle)?;
                    roles += 1;
                    processes += 1;
                }
            }
            (Err(e), _) if w.summary_at.is_none() && opts.fail_fast => return Ok(Some(format!("{name} failed: {e}"))),
            // The coordinator or the simulator: the run ends, after a grace for the
            // summary the coordinator may still send (the simulator lost).
            (Err(e), None) if w.summary_at.is_none() => {
                w.lost.get_or_insert_with(|| (format!("{name} lost at t = {t:.2} s ({e})"), Instant::now()));
            }
            _ => {}
        }
        if ended == roles {
            w.all_ended_at = Some(Instant::now());
        }
        Ok(None)
    })
    .await;
    drop(signals);
    let watched = watched?;
    if watched.failure.is_some() {
        // Interrupted, or lost: stop whatever of the run is still up.
        let _ = stop_roles.send(true);
        roles_handle.ended(TERM_GRACE + Duration::from_secs(1)).await;
    }
    if let Plant::VirtualLab { report, .. } = &plant {
        // The virtual lab ends once the bridge has left; its report is then final.
        let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
        while let Ok(Some(ev)) = tokio::time::timeout_at(deadline, rx.recv()).await {
            if matches!(&ev, Event::RoleEnded(name, _) if name == "virtual lab") {
                break;
            }
        }
        if let Ok(r) = std::fs::read_to_string(report) {
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&r) {
                println!(
                    "virtual lab: NatNet frame -> wheel command on the robot's socket: median {:.1} ms, p99 {:.1} ms ({} commands)",
                    v["latency_median_ms"].as_f64().unwrap_or(f64::NAN),
                    v["latency_p99_ms"].as_f64().unwrap_or(f64::NAN),
                    v["latency_samples"]
                );
            }
        }
    }
    // Let the roles see the summary and leave; children left over are killed on drop.
    // The recorder's subscriptions first: the router then stops routing to them before
    // it closes (closing under them logs data for undeclared key expressions).
    drop(_rec_sub);
    drop(_alive_sub);
    drop(rec_session);
    drop(router);
    Ok(Ran {
        recorder,
        failure: watched.failure,
        wall_s: watched.wall_s,
        processes: Some(processes),
        interrupted: watched.interrupted,
        forged: watched.forged,
    })
}

/// Where the role processes report their ends, and how they are told to stop.
#[derive(Clone)]
struct Roles {
    tx: mpsc::UnboundedSender<Event>,
    /// Set to true: every role process gets SIGTERM (a bridge stops its robots on it),
    /// and SIGKILL if it is still there [`TERM_GRACE`] later.
    stop: tokio::sync::watch::Receiver<bool>,
    /// One clone per role process still running (its waiting task holds it).
    running: std::sync::Arc<()>,
    /// The run's key for the role processes' environment ([`protocol::auth::ENV`]).
    env: Option<String>,
}

impl Roles {
    /// Waits until every role process has ended, at most `limit`.
    async fn ended(&self, limit: Duration) {
        let until = Instant::now() + limit;
        while std::sync::Arc::strong_count(&self.running) > 1 && Instant::now() < until {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
}

/// How long a role process has to leave after SIGTERM.
const TERM_GRACE: Duration = Duration::from_secs(3);

/// Sends SIGTERM to process `pid`.
fn terminate(pid: Option<u32>) {
    #[cfg(unix)]
    if let Some(pid) = pid.and_then(|p| i32::try_from(p).ok()) {
        // SAFETY: kill(2) takes no pointers; the pid is our own child's, which we have
        // not reaped yet (its wait is what this task is doing), so it names that child.
        unsafe {
            libc::kill(pid, libc::SIGTERM);
        }
    }
}

/// Starts one role process, reporting its end into `roles.tx`. Each role is in a
/// process group of its own, so a Ctrl-C on the terminal reaches the launcher alone,
/// which stops the roles itself (and writes the outputs).
fn spawn_role(exe: &Path, name: String, args: Vec<String>, roles: &Roles) -> Result<(), LaunchError> {
    let mut cmd = tokio::process::Command::new(exe);
    cmd.args(&args)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        // The roles' start-up and shutdown lines would tear the progress bar: warnings
        // only, unless the user asked for more.
        .env("RUST_LOG", std::env::var("RUST_LOG").unwrap_or_else(|_| "warn,zenoh=error".into()))
        .kill_on_drop(true);
    match &roles.env {
        Some(k) => cmd.env(protocol::auth::ENV, k),
        None => cmd.env_remove(protocol::auth::ENV),
    };
    #[cfg(unix)]
    cmd.process_group(0);
    let mut child = cmd.spawn().map_err(other(&format!("cannot start {name}")))?;
    let (tx, mut stop, running) = (roles.tx.clone(), roles.stop.clone(), roles.running.clone());
    tokio::spawn(async move {
        let _running = running;
        let ended = tokio::select! {
            s = child.wait() => Some(s),
            _ = stop.wait_for(|s| *s) => None,
        };
        let status = match ended {
            Some(s) => s,
            None => {
                terminate(child.id());
                match tokio::time::timeout(TERM_GRACE, child.wait()).await {
                    Ok(s) => s,
                    Err(_) => {
                        let _ = child.kill().await;
                        child.wait().await
                    }
                }
            }
        };
        let r = match status {
            Ok(s) if s.success() => Ok(()),
            Ok(s) => Err(format!("exited with {s}")),
            Err(e) => Err(e.to_string()),
        };
        let _ = tx.send(Event::RoleEnded(name, r));
    });
    Ok(())
}

fn spawn_agent(exe: &Path, common: &[String], id: u32, roles: &Roles) -> Result<(), LaunchError> {
    let mut args = vec!["agent".into(), "--id".into(), id.to_string()];
    args.extend(common.iter().cloned());
    spawn_role(exe, format!("agent {id}"), args, roles)
}

/// One OS process per role, each reporting its end into `tx`.
fn spawn_processes(
    exe: &Path,
    common: &[String],
    sc: &Scenario,
    scenario_copy: &Path,
    plant: &Plant,
    roles: &Roles,
) -> Result<(), LaunchError> {
    let seed = sc.seed.to_string();
    let file = scenario_copy.display().to_string();
    let base = |role: &str| -> Vec<String> {
        [role, "--scenario", &file, "--seed", &seed].iter().map(|s| s.to_string()).collect()
    };
    let with_bus = |mut a: Vec<String>| {
        a.extend(common.iter().cloned());
        a
    };
    spawn_role(exe, "coordinator".into(), with_bus(base("coordinator")), roles)?;
    match plant {
        Plant::Simulator => spawn_role(exe, "simulator".into(), with_bus(base("simulator")), roles)?,
        Plant::Lab(lab) => {
            let mut a = base("bridge");
            a.extend(["--lab".into(), lab.display().to_string()]);
            spawn_role(exe, "bridge".into(), with_bus(a), roles)?;
        }
        Plant::VirtualLab { lab, report, realism } => {
            let mut a = base("simulator");
            a.extend(["--virtual-lab", "--lab"].map(String::from));
            a.push(lab.display().to_string());
            a.push("--report".into());
            a.push(report.display().to_string());
            a.extend(realism.iter().cloned());
            spawn_role(exe, "virtual lab".into(), a, roles)?;
            let mut a = base("bridge");
            a.extend(["--lab".into(), lab.display().to_string(), "--stamp-frames".into()]);
            spawn_role(exe, "bridge".into(), with_bus(a), roles)?;
        }
    }
    for i in 0..sc.robots.len() as u32 {
        spawn_agent(exe, common, i, roles)?;
    }
    Ok(())
}

async fn spawn_in_process(
    sc: &Scenario,
    keys: &Keys,
    identity: &impl Fn(&str) -> BusOptions,
    clock: Clock,
    tx: &mpsc::UnboundedSender<Event>,
) -> Result<(), LaunchError> {
    let report = |tx: &mpsc::UnboundedSender<Event>, name: String, r: Result<(), String>| {
        let _ = tx.send(Event::RoleEnded(name, r));
    };
    let s = bus::client(&identity("coordinator")).await.map_err(other("coordinator session"))?;
    let (k, scn, t) = (keys.clone(), sc.clone(), tx.clone());
    tokio::spawn(async move {
        report(&t, "coordinator".into(), coordinator_node::run(s, k, scn).await.map(|_| ()).map_err(|e| e.to_string()))
    });
    let s = bus::client(&identity("simulator")).await.map_err(other("simulator session"))?;
    let (k, scn, t) = (keys.clone(), sc.clone(), tx.clone());
    tokio::spawn(async move {
        report(
            &t,
            "simulator".into(),
            simulator_node::run(s, k, scn, clock).await.map(|_| ()).map_err(|e| e.to_string()),
        )
    });
    for i in 0..sc.robots.len() as u32 {
        let (k, t, o, mut restarts) =
            (keys.clone(), tx.clone(), identity(&format!("agent-{i}")), scheduled_restarts(sc, i));
        tokio::spawn(async move {
            // A crash by the schedule ends this session (its token goes); a restart is a
            // fresh agent on a fresh session.
            let r = loop {
                let s = match bus::client(&o).await {
                    Ok(s) => s,
                    Err(e) => break Err(format!("agent session: {e}")),
                };
                match agent_node::run(s, k.clone(), i, clock).await {
                    Ok((agent_node::End::Summary, _)) => break Ok(()),
                    Ok((agent_node::End::Crashed { .. }, _)) if restarts > 0 => restarts -= 1,
                    Ok((agent_node::End::Crashed { time_s }, _)) => {
                        break Err(format!("scheduled crash at t = {time_s:.2} s"))
                    }
                    Ok((agent_node::End::Lost(why) | agent_node::End::Failed(why), _)) => break Err(why),
                    Err(e) => break Err(e.to_string()),
                }
            };
            report(&t, format!("agent {i}"), r)
        });
    }
    Ok(())
}

/// Whether `endpoint` (`tcp/HOST:PORT`, `tls/...`) listens on loopback only.
fn loopback_only(endpoint: &str) -> bool {
    let addr = endpoint.split_once('/').map_or(endpoint, |(_, a)| a);
    let host = addr.rsplit_once(':').map_or(addr, |(h, _)| h).trim_start_matches('[').trim_end_matches(']');
    host == "localhost" || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// `--listen` beyond loopback needs a PKI, or `--insecure` said out loud.
fn check_listen(endpoint: &str, opts: &RunOptions) -> Result<(), LaunchError> {
    if loopback_only(endpoint) || opts.pki.is_some() || opts.insecure || opts.zenoh_config.is_some() {
        return Ok(());
    }
    Err(LaunchError::Input(format!(
        "--listen {endpoint} lets other hosts join the run: give the lab's PKI (--pki DIR, from `pushswarm certs`), \
         or --insecure to run it without one (anyone on that network can then read every message)"
    )))
}

/// Writes a secret readable by this user only.
fn write_secret(path: &Path, text: &str) -> Result<(), LaunchError> {
    std::fs::write(path, text).map_err(other(&format!("cannot write {}", path.display())))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))
            .map_err(other(&format!("cannot restrict {}", path.display())))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn loopback_endpoints_are_told_apart() {
        for e in ["tcp/127.0.0.1:7447", "tls/localhost:1", "tcp/[::1]:7447", "tcp/127.3.2.1:9"] {
            assert!(super::loopback_only(e), "{e}");
        }
        for e in ["tcp/0.0.0.0:7447", "tls/10.0.0.1:7447", "tcp/[::]:7447", "tcp/lab-pc:7447"] {
            assert!(!super::loopback_only(e), "{e}");
        }
    }
}
