//! The subcommands of `pushswarm` that are more than a call into the launcher or a
//! role: planning a push, replaying a recording, writing the schemas, serving the
//! virtual lab. Each returns the process's exit code ([`crate::exit`]): 0 success, 1 a
//! negative result (no plan, a replay that differs), 2 bad input, 3 another error.

use crate::exit::bad_input;
use std::path::Path;
use std::process::ExitCode;

/// `pushswarm simulator --virtual-lab`: serves the lab (a lab file's addresses, or
/// the default loopback lab) until its clients leave, Ctrl-C or `--for-s`.
pub async fn virtual_lab(
    sc: protocol::Scenario,
    lab: Option<&Path>,
    natnet_port: Option<u16>,
    opts: crate::roles::virtual_lab_node::Options,
) -> ExitCode {
    use crate::roles::virtual_lab_node::{DEFAULT_NATNET_PORT, DEFAULT_ROBOT_PORT};
    let mut lab = match lab {
        Some(p) => match bridge::Lab::load(p) {
            Ok(l) => l,
            Err(e) => return bad_input(e),
        },
        None => {
            let mut l = bridge::Lab::loopback(&sc, DEFAULT_NATNET_PORT);
            for r in &mut l.robots {
                let port = DEFAULT_ROBOT_PORT + r.id as u16;
                r.link = bridge::lab::Link::Wifi(std::net::SocketAddr::from(([127, 0, 0, 1], port)));
            }
            l
        }
    };
    if let Some(p) = natnet_port {
        lab.mocap.server.set_port(p);
    }
    if let Err(e) = opts.realism.check() {
        return bad_input(format!("virtual lab: {e}"));
    }
    match crate::roles::virtual_lab_node::run(sc, lab, opts).await {
        Ok(r) => {
            println!(
                "virtual lab: {} frames, {} commands; NatNet frame -> wheel command latency: median {:.1} ms, p99 {:.1} ms ({} samples)",
                r.frames, r.commands, r.latency_median_ms, r.latency_p99_ms, r.latency_samples
            );
            ExitCode::SUCCESS
        }
        Err(e) => bad_input(e),
    }
}

pub fn parse_pose(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> =
        s.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|e| e.to_string())?;
    match v[..] {
        [x, y, t] if v.iter().all(|x| x.is_finite()) => Ok([x, y, t]),
        _ => Err(format!("expected x,y,theta (three finite numbers), got {s:?}")),
    }
}

pub fn plan(
    path: &Path,
    from: Option<[f64; 3]>,
    planner: Option<protocol::scenario::controller::PushPlanner>,
) -> ExitCode {
    let mut sc = match protocol::scenario::load(path) {
        Ok(s) => s,
        Err(e) => return bad_input(e),
    };
    if let Some(p) = planner {
        sc.controller.push.planner = p;
    }
    let protocol::scenario::TaskSpec::Push { robot, object, target, tolerance_m, heading_tolerance_rad } = sc.task
    else {
        return bad_input(format!("{}: not a push scenario (task.mode must be \"push\")", path.display()));
    };
    let stopwatch = mechanics::timing::Stopwatch::new(Some(crate::wall_clock));
    let mut solo = match agent::solo::Solo::new(robot, object, &sc, (tolerance_m, heading_tolerance_rad), stopwatch) {
        Ok(s) => s,
        Err(e) => return bad_input(e),
    };
    let from = from.unwrap_or(sc.objects[object as usize].pose);
    let (plan, took) = stopwatch.time(|| solo.debug_plan(from, target));
    match plan {
        Ok(plan) => {
            println!("planned in {took:.2} s: {} pushes", plan.len());
            for seg in plan {
                println!(
                    "  side {} from {:.3?} to {:.3?}, {} points{}",
                    seg.side,
                    seg.start,
                    seg.path.last().copied().unwrap_or_default(),
                    seg.path.len(),
                    if seg.preemptive { ", preemptive" } else { "" }
                );
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            println!("no plan after {took:.2} s: {e}");
            ExitCode::from(1)
        }
    }
}

pub fn replay(mcap: &Path, robot: Option<u32>, scenario: Option<&Path>) -> ExitCode {
    let scenario = match scenario.map(protocol::scenario::load).transpose() {
        Ok(s) => s,
        Err(e) => return bad_input(e),
    };
    match crate::replay::replay(mcap, &crate::replay::ReplayOptions { robot, scenario }) {
        Ok(r) => {
            println!(
                "{} outputs compared, {} differ, {} recorded but not replayed, {} replayed after the recording ended",
                r.compared, r.differing, r.missing, r.unrecorded
            );
            match (&r.first, r.identical()) {
                (None, true) => {
                    println!("identical");
                    ExitCode::SUCCESS
                }
                (Some(d), _) => {
                    println!("first difference: {d}");
                    ExitCode::from(1)
                }
                (None, false) => ExitCode::from(1),
            }
        }
        Err(e) => bad_input(e),
    }
}

pub fn write_schemas(dir: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for (name, schema) in protocol::schemas::all() {
        let text = serde_json::to_string_pretty(&schema).map_err(std::io::Error::other)?;
        std::fs::write(dir.join(format!("{name}.json")), text)?;
    }
    Ok(())
}

/// `pushswarm team-select SCENARIO`: thesis §3.1.6 for a team scenario's object, robots
/// and trajectory: `candidates` random configurations (seeded by the scenario), the
/// compatible ones, the best by MHD, refined; prints the chosen contacts (polar angles)
/// with the test's verdict and the indices, and the scenario's own configuration beside.
pub fn team_select(path: &Path, candidates: usize, form: &str) -> ExitCode {
    use mechanics::grasp::indices::{composed_quality, dexterity, extension, MhdForm};
    use mechanics::grasp::select::Problem;
    use protocol::scenario::{team, TaskSpec};
    let sc = match protocol::scenario::load(path) {
        Ok(s) => s,
        Err(e) => return bad_input(e),
    };
    let TaskSpec::Team(t) = &sc.task else {
        return bad_input(format!("{}: not a team scenario (task.mode must be \"team\")", path.display()));
    };
    let mhd_form = match form {
        "angle" => MhdForm::Angle,
        "cosine" => MhdForm::Cosine,
        other => return bad_input(format!("--mhd {other:?}: \"angle\" or \"cosine\"")),
    };
    let o = &sc.objects[t.object as usize];
    let ls = team::limit_surface(o);
    let tr = t.trajectory.trajectory();
    let twists = tr.samples(40);
    let v0 = tr.body_twist(0.05 * tr.duration_s);
    let contact_at = |a: f64| team::contact_on(&o.shape, a);
    let p = Problem {
        contact_at: &contact_at,
        robots: t.contacts.len(),
        robot_radius: sc.robot_model.body_radius,
        contact_mu: team::contact_mu(o, &sc.robot_model),
        limit_surface: ls,
        twists: &twists,
        initial_velocity: [v0[0], v0[1]],
        mhd_form,
    };
    let describe = |name: &str, c: &mechanics::grasp::select::Candidate| {
        println!(
            "{name}: contacts {:?} rad, compatible {}, MHD ({form}) {:.4}, I_D {:.3}, I_E {:.5} m², I_G {:.4}",
            c.angles.iter().map(|a| (a * 1e4).round() / 1e4).collect::<Vec<_>>(),
            c.compatible,
            c.mhd,
            composed_quality(&c.contacts),
            extension(&c.contacts),
            dexterity(&c.contacts, ls.gamma)
        );
    };
    match p.evaluate(&t.contacts) {
        Some(c) => describe("scenario's configuration", &c),
        None => println!(
            "scenario's configuration: filtered out (overlap, a corner, or a contact facing away from the push)"
        ),
    }
    let mut state = sc.seed ^ 0x5e1e_c7ed;
    let mut draw = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let t0 = std::time::Instant::now();
    let chosen = p.select(candidates, &mut draw);
    let took = t0.elapsed().as_secs_f64();
    match chosen {
        Some(c) => {
            describe(&format!("selected from {candidates} candidates in {took:.2} s"), &c);
            ExitCode::SUCCESS
        }
        None => {
            println!("no compatible configuration among {candidates} candidates ({took:.2} s)");
            ExitCode::from(1)
        }
    }
}

/// `pushswarm team-optimise`'s options (its `--help` is these fields' docs).
#[derive(Debug, Clone, clap::Args)]
pub struct PlacementOptions {
    /// Grid angles per turn (36: every 10°).
    #[arg(long, default_value_t = 36)]
    pub grid: usize,
    /// How many of the best grid placements the pattern search refines.
    #[arg(long, default_value_t = 20)]
    pub polish: usize,
    /// ρ, the force effort's weight against the wrench residual.
    #[arg(long, default_value_t = 0.01)]
    pub effort: f64,
    /// The robots' centres at least 2 r + this apart, m.
    #[arg(long, default_value_t = 0.005)]
    pub clearance_m: f64,
    /// The cost is averaged over each contact slid by ± this along the boundary, rad
    /// (robustness to the contacts' sliding; 0, the default, turns it off).
    #[arg(long, default_value_t = 0.0)]
    pub slip_rad: f64,
    /// ε of (3.18): the least angle between successive robots, rad (0: the clearance
    /// alone keeps them apart).
    #[arg(long, default_value_t = 0.0)]
    pub min_gap_rad: f64,
    /// Then refine against the plant: a pattern search over whole runs (the
    /// transport-free harness), cost the mean RMS position error over
    /// --closed-loop-seeds, a lost contact costing 1 m.
    #[arg(long)]
    pub closed_loop: bool,
    /// The seeds of the closed-loop runs (they draw the scenario's pose noise, and its
    /// friction mismatch where it has one); keep them apart from the seeds the
    /// placement is judged on.
    #[arg(long, value_delimiter = ',', default_value = "101,102,103,104", requires = "closed_loop")]
    pub closed_loop_seeds: Vec<u64>,
}

/// `pushswarm team-optimise`: thesis §3.2.1's task-oriented placement (3.16)–(3.19) for
/// a team scenario's object, task and number of robots, by the global search of
/// `mechanics::grasp::optimise`; prints the optimum beside the scenario's own contacts,
/// then, with `closed_loop`, the placement against the plant ([`crate::closed_loop`]).
pub fn team_optimise(path: &Path, opts: &PlacementOptions) -> ExitCode {
    use mechanics::grasp::optimise::{Placed, Placement};
    let PlacementOptions { grid, polish, effort, clearance_m, slip_rad, min_gap_rad, .. } = *opts;
    let seeds = &opts.closed_loop_seeds;
    if opts.closed_loop && (seeds.is_empty() || seeds.len() > 20) {
        return bad_input(format!("--closed-loop-seeds: {} seeds; give 1 to 20", seeds.len()));
    }
    use protocol::scenario::{team, TaskSpec};
    let sc = match protocol::scenario::load(path) {
        Ok(s) => s,
        Err(e) => return bad_input(e),
    };
    let TaskSpec::Team(t) = &sc.task else {
        return bad_input(format!("{}: not a team scenario (task.mode must be \"team\")", path.display()));
    };
    if !(4..=720).contains(&grid) || !(1..=1000).contains(&polish) {
        return bad_input(format!("--grid {grid} must be in 4..=720 and --polish {polish} in 1..=1000"));
    }
    let effort_ok = effort.is_finite() && effort > 0.0 && effort <= 1e3;
    let clearance_ok = clearance_m.is_finite() && (0.0..=1.0).contains(&clearance_m);
    let slip_ok = slip_rad.is_finite() && (0.0..=1.0).contains(&slip_rad);
    let gap_ok = min_gap_rad.is_finite() && (0.0..=std::f64::consts::PI).contains(&min_gap_rad);
    if !(effort_ok && clearance_ok && slip_ok && gap_ok) {
        return bad_input(format!(
            "--effort {effort} must be in (0, 1000], --clearance-m {clearance_m} in [0, 1], --slip-rad {slip_rad} in [0, 1] and --min-gap-rad {min_gap_rad} in [0, π]"
        ));
    }
    let n = t.contacts.len();
    let size = mechanics::grasp::optimise::grid_size(grid, n);
    if n > 4 || size > 5e6 {
        return bad_input(format!(
            "{n} robots on a grid of {grid}: {size:.3e} placements; the global search takes at most 4 robots and 5e6 placements (use a coarser --grid)"
        ));
    }
    let o = &sc.objects[t.object as usize];
    let twists = t.trajectory.trajectory().samples(40);
    let contact_at = |a: f64| team::contact_on(&o.shape, a);
    let p = Placement {
        contact_at: &contact_at,
        robots: t.contacts.len(),
        robot_radius: sc.robot_model.body_radius,
        clearance_m,
        min_gap_rad,
        contact_mu: team::contact_mu(o, &sc.robot_model),
        limit_surface: team::limit_surface(o),
        twists: &twists,
        effort_weight: effort,
        max_force_n: team::grip(&sc.robot_model),
        slip_rad,
    };
    let describe = |name: &str, c: &Placed| {
        println!(
            "{name}: contacts {:?} rad, cost {:.5}, wrench residual RMS {:.4} N, peak contact force {:.3} N",
            c.angles.iter().map(|a| (a * 1e4).round() / 1e4).collect::<Vec<_>>(),
            c.cost,
            c.residual_rms_n,
            c.peak_force_n
        );
    };
    let own = mechanics::grasp::optimise::normalised(&t.contacts);
    match p.evaluate(&own) {
        Some(c) => describe("scenario's contacts", &c),
        None => println!("scenario's contacts: not admissible (robots closer than 2r + {clearance_m} m)"),
    }
    let t0 = std::time::Instant::now();
    let found = p.optimise(grid, polish);
    let took = t0.elapsed().as_secs_f64();
    match found {
        Some(o) => {
            describe(&format!("optimum ({} grid placements, {polish} refined, {took:.2} s)", o.evaluated), &o.best);
            if !opts.closed_loop {
                return ExitCode::SUCCESS;
            }
            closed_loop_placement(path, seeds, &own, &o.best.angles, &|a| p.admissible(a).is_some())
        }
        None => {
            println!("no admissible placement of {} robots ({took:.2} s)", t.contacts.len());
            ExitCode::from(1)
        }
    }
}

/// `team-optimise --closed-loop`: the pattern search over whole runs from the scenario's
/// own contacts and from the model's optimum (`closed_loop`).
fn closed_loop_placement(
    path: &Path,
    seeds: &[u64],
    own: &[f64],
    model: &[f64],
    admissible: &dyn Fn(&[f64]) -> bool,
) -> ExitCode {
    let src = match std::fs::read_to_string(path) {
        Ok(s) => s,
        Err(e) => return bad_input(format!("{}: {e}", path.display())),
    };
    let file = path.display().to_string();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let cl = match crate::closed_loop::ClosedLoop::new(&src, &file, seeds, threads) {
        Ok(cl) => cl,
        Err(e) => return bad_input(e),
    };
    let t0 = std::time::Instant::now();
    let Some(out) = cl.search(&[own.to_vec(), model.to_vec()], 0.2, 0.025, admissible) else {
        println!("closed loop: neither start is admissible");
        return ExitCode::from(1);
    };
    let took = t0.elapsed().as_secs_f64();
    let show = |a: &[f64]| a.iter().map(|x| (x * 1e4).round() / 1e4).collect::<Vec<_>>();
    for (name, s) in ["scenario's contacts", "model's optimum"].iter().zip(&out.starts) {
        match s {
            Some(s) => println!(
                "closed loop, {name}: contacts {:?} rad, tracking RMS {:.4} m (mean of seeds {seeds:?}), {} runs failed",
                show(&s.angles),
                s.cost,
                s.failed
            ),
            None => println!("closed loop, {name}: not admissible, not a start"),
        }
    }
    println!(
        "closed-loop optimum ({} runs, {took:.1} s): contacts {:?} rad, tracking RMS {:.4} m (mean of seeds {seeds:?}), {} runs failed",
        out.runs,
        show(&out.best.angles),
        out.best.cost,
        out.best.failed
    );
    ExitCode::SUCCESS
}

/// `pushswarm stop --lab`: zero speeds to every robot of the lab over its own links; a
/// line per robot; exit 0 only when all acknowledged, 1 otherwise.
pub fn stop(lab: &bridge::Lab, patience: std::time::Duration) -> ExitCode {
    let results = crate::roles::direct::stop_all(lab, patience);
    let mut all = true;
    for (robot, r) in &results {
        match r {
            Ok((_, t)) => println!("robot {robot}: stopped (acknowledged in {:.0} ms)", t.as_secs_f64() * 1e3),
            Err(e) => {
                all = false;
                println!("robot {robot}: NOT STOPPED: {e}");
            }
        }
    }
    if all {
        println!("every robot ({}) stopped", results.len());
        ExitCode::SUCCESS
    } else {
        println!("some robots did not acknowledge: stop them by hand (their power switch)");
        ExitCode::from(1)
    }
}
