//! `pushswarm bench`: the performance figures of the README, measured here and now.
//! Medians over repeats; the machine is shared and noisy, so ratios matter more than
//! absolute numbers.

use crate::launcher::{self, RunOptions};
use simulator::Plant;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A scenario text with `n` robots on a grid, for plant benchmarks.
pub fn grid_scenario(n: usize) -> String {
    let side = (n as f64).sqrt().ceil() as usize;
    let spacing = 0.12;
    let half = side as f64 * spacing / 2.0 + 0.2;
    let mut s = format!(
        "name = \"grid-{n}\"\n[arena]\nx = [{}, {}]\ny = [{}, {}]\n[task]\nmode = \"goto\"\n",
        -half, half, -half, half
    );
    for i in 0..n {
        let (r, c) = (i / side, i % side);
        let x = -half + 0.2 + spacing * (c as f64 + 0.5);
        let y = -half + 0.2 + spacing * (r as f64 + 0.5);
        s += &format!(
            "[[robots]]\npose = [{x}, {y}, {}]\ngoal = [{x}, {y}]\n",
            (i as f64 * 0.7) % std::f64::consts::TAU
        );
    }
    s
}

fn median(mut v: Vec<f64>) -> f64 {
    mechanics::stats::median(&mut v)
}

/// Median wall time of one plant tick (all substeps) with `n` robots driving in circles.
pub fn plant_tick_ms(n: usize, ticks: usize) -> f64 {
    let sc = protocol::scenario::parse("bench", &grid_scenario(n)).expect("bench scenario");
    let mut p = Plant::new(&sc);
    let mut t = Vec::with_capacity(ticks);
    for k in 0..ticks {
        for r in 0..n as u32 {
            let w = 2.0 + ((r as usize + k) % 7) as f64 * 0.3;
            p.set_command(r, w, 0.6 * w);
        }
        let s = Instant::now();
        p.step();
        t.push(s.elapsed().as_secs_f64() * 1e3);
    }
    median(t)
}

/// A scenario text with `n` robots gathered on a sunflower spiral (about 0.1 m apart) in a
/// 6 m x 6 m arena: the outer robots' cells reach the walls, as in a swarm run.
pub fn cluster_scenario(n: usize) -> String {
    let mut s = "name = \"cluster\"\n[arena]\nx = [-3.0, 3.0]\ny = [-3.0, 3.0]\n[task]\nmode = \"goto\"\n".to_string();
    for k in 0..n {
        let r = 0.055 * (k as f64 + 0.5).sqrt();
        let t = k as f64 * 2.399_963;
        let (x, y) = (r * t.cos(), r * t.sin());
        s += &format!("[[robots]]\npose = [{x}, {y}, {t}]\ngoal = [{x}, {y}]\n");
    }
    s
}

/// Median wall time of one agent's coverage step (Voronoi cell + weighted centroid +
/// feedback linearization) with `n` robots in the frame: a swarm gathered round a density.
pub fn coverage_step_us(n: usize, repeats: usize) -> f64 {
    use agent::coverage::{Coverage, SwarmStep};
    let sc = protocol::scenario::parse("bench", &cluster_scenario(n)).expect("bench scenario");
    let half = sc.arena.x[1];
    let mut cov =
        Coverage::new(sc.robot_model.diff_drive(), 0.02, [-half, half, -half, half], sc.robot_model.body_radius);
    let f = {
        let mut p = Plant::new(&sc);
        p.step();
        p.frame()
    };
    let d = protocol::Density {
        seq: 0,
        time_s: 0.0,
        center: [0.05, 0.02],
        sigma_x: 0.1,
        sigma_y: 0.075,
        theta: 0.4,
        mean: [0.0, 0.0],
    };
    let swarm = protocol::SwarmParams {
        sigma_x: 0.1,
        sigma_y: 0.075,
        dt_s: 0.1,
        gain: 1.0,
        robot_field: false,
        covering_mean: false,
    };
    let params = SwarmStep { params: &swarm, object: 0, target: None, r_man: 0.25 };
    let mut t = Vec::with_capacity(repeats);
    for k in 0..repeats {
        let me = (k * 7919) % n;
        let s = Instant::now();
        std::hint::black_box(cov.step(me, &f, &params, Some(&d)));
        t.push(s.elapsed().as_secs_f64() * 1e6);
    }
    median(t)
}

/// Lockstep figures of a whole run: (ticks/s, real-time factor, round trip median ms,
/// round trip p99 ms), medians over `repeats` runs.
pub async fn lockstep(
    scenario: &Path,
    in_process: bool,
    transport: crate::Transport,
    repeats: usize,
    exe: Option<PathBuf>,
    tmp: &Path,
) -> Result<[f64; 4], String> {
    let mut rows = Vec::new();
    for i in 0..repeats {
        let out = tmp.join(format!(
            "{}-{transport:?}-{}-{i}",
            if in_process { "inproc" } else { "multiproc" },
            scenario.file_stem().and_then(|s| s.to_str()).unwrap_or("run")
        ));
        let o = launcher::run(RunOptions {
            scenario: scenario.to_path_buf(),
            out: Some(out),
            in_process,
            transport,
            exe: exe.clone(),
            ..Default::default()
        })
        .await
        .map_err(|e| e.to_string())?;
        let s = o.stats.ok_or("no simulator stats")?;
        if !o.summary.success {
            return Err(format!("benchmark run failed: {}", o.summary.reason));
        }
        rows.push([s.ticks_per_s, s.real_time_factor, s.round_trip_median_ms, s.round_trip_p99_ms]);
    }
    let col = |k: usize| median(rows.iter().map(|r| r[k]).collect());
    Ok([col(0), col(1), col(2), col(3)])
}

/// Runs every benchmark and prints the README's performance table.
pub async fn all(scenarios: &Path, quick: bool) -> Result<String, String> {
    let mut out = String::from("| benchmark | median |\n|---|---|\n");
    for &(n, ticks) in &[(20usize, 200usize), (100, 100), (1000, if quick { 10 } else { 30 })] {
        let ms = plant_tick_ms(n, ticks);
        out += &format!(
            "| plant tick (10 substeps of 5 ms), {n} robots | {ms:.3} ms ({:.1} µs per robot) |\n",
            ms * 1e3 / n as f64
        );
        eprintln!("plant {n}: {ms:.3} ms");
    }
    for n in [8usize, 20, 100, 1000] {
        let us = coverage_step_us(n, if quick { 50 } else { 400 });
        out += &format!("| agent coverage step (cell + centroid), {n} robots in the frame | {us:.1} µs |\n");
        eprintln!("coverage {n}: {us:.1} µs");
    }
    for horizon in [15usize, 30] {
        let (med, p99) = mpc_step_us(horizon, if quick { 100 } else { 1000 });
        out += &format!(
            "| LTV MPC step (predict + linearise + update + clarabel solve), horizon {horizon} | {med:.0} µs (p99 {p99:.0} µs) |\n"
        );
        eprintln!("mpc p={horizon}: {med:.0} µs (p99 {p99:.0})");
    }
    let tmp = std::env::temp_dir().join(format!("pushswarm-bench-{}", std::process::id()));
    let repeats = if quick { 1 } else { 3 };
    out += &layouts_table(scenarios, repeats, &tmp).await?;
    let [_, _, rtt1, p991] =
        lockstep(&scenarios.join("goto-1.toml"), false, crate::Transport::Zenoh, repeats, None, &tmp).await?;
    out += &format!("\ngoto-1 lockstep, multi-process: frame → command round trip (sim → router → agent → router → sim): {rtt1:.2} ms (p99 {p991:.2} ms)\n");
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(out)
}

/// The 20-robot runs in every layout, side by side in one table: real-time factor and
/// frame → every command (medians of `repeats` runs each, from this one invocation), and
/// the multi-process run's ratio to the in-process one.
async fn layouts_table(scenarios: &Path, repeats: usize, tmp: &Path) -> Result<String, String> {
    use crate::Transport;
    let layouts = [(true, Transport::None), (true, Transport::Zenoh), (false, Transport::Zenoh)];
    let mut t = String::from(
        "\n| 20 robots, lockstep | no transport (the harness: 1 thread) | in-process (1 OS process, 23 Zenoh sessions) | multi-process (23 OS processes) | multi-process / in-process |\n|---|---|---|---|---|\n",
    );
    for file in ["goto-20.toml", "thesis/ch4-ellipse-20.toml"] {
        let path = scenarios.join(file);
        let mut cols = Vec::new();
        for (in_process, transport) in layouts {
            let r = lockstep(&path, in_process, transport, repeats, None, tmp).await?;
            eprintln!("{file} {transport:?} in-process {in_process}: {:.1}x, rtt {:.2} ms", r[1], r[2]);
            cols.push(r);
        }
        let name = file.trim_end_matches(".toml").rsplit('/').next().unwrap_or(file);
        t += &format!(
            "| {name}: real-time factor | {:.1}x | {:.1}x | {:.1}x | {:.2} |\n",
            cols[0][1],
            cols[1][1],
            cols[2][1],
            cols[2][1] / cols[1][1]
        );
        t += &format!(
            "| {name}: frame → every command, median (p99) | {:.2} ms ({:.2}) | {:.2} ms ({:.2}) | {:.2} ms ({:.2}) | {:.2} |\n",
            cols[0][2],
            cols[0][3],
            cols[1][2],
            cols[1][3],
            cols[2][2],
            cols[2][3],
            cols[2][2] / cols[1][2]
        );
    }
    Ok(t)
}

/// Median and p99 wall time of one LTV MPC step (µs): a robot pushing along an S-curve
/// under the pushing constraint (2.57) with six disc obstacles beside the path (2.61),
/// the plant a unicycle integrating the commands.
pub fn mpc_step_us(horizon: usize, steps: usize) -> (f64, f64) {
    let m = mpc_step(horizon, steps);
    (m.step_median_us, m.step_p99_us)
}

/// What one LTV MPC step costs with each solver, and the QP's part of it.
pub struct MpcBench {
    /// clarabel: the whole step, median and p99, µs.
    pub step_median_us: f64,
    pub step_p99_us: f64,
    /// The QP solve alone (clarabel's `solve`), median.
    pub solve_median_us: f64,
    /// Interior-point iterations, median.
    pub iterations_median: f64,
    /// The condensed dual active-set solver: the whole step, median and p99, µs.
    pub condensed_step_median_us: f64,
    pub condensed_step_p99_us: f64,
    /// Its QP solve (condensing included), median, µs.
    pub condensed_solve_median_us: f64,
    /// Active-set changes, median.
    pub condensed_iterations_median: f64,
    /// The largest difference between the two solvers' inputs u_0 … u_{p−1} on the same
    /// QPs (clarabel's controller's, re-solved condensed), m/s² or rad/s².
    pub max_input_difference: f64,
}

/// [`mpc_step_us`] with the solvers' shares: one controller per solver, each driving
/// its own copy of the plant along the same S-curve; clarabel's QPs are also re-solved
/// by the condensed solver to compare their solutions on the same problems.
pub fn mpc_step(horizon: usize, steps: usize) -> MpcBench {
    use control::ltv_mpc::{DiscObstacle, LtvMpc, MpcParams, PushConstraint, QpSolver};
    use control::reference::Trajectory;
    let path: Vec<[f64; 2]> =
        (0..=400).map(|i| i as f64 / 400.0).map(|s| [1.2 * s, 0.15 * (std::f64::consts::TAU * s).sin()]).collect();
    let traj = Trajectory::along(&path, 0.05, 0.1, 0.1, false);
    let obstacles: Vec<DiscObstacle> =
        (0..6).map(|k| DiscObstacle { center: [0.2 * k as f64, 0.35 - 0.7 * (k % 2) as f64], radius: 0.1 }).collect();
    let push = PushConstraint { r_plus: 0.21, r_minus: -0.21, y_or: 0.0 };
    let mut max_diff: f64 = 0.0;
    let mut run = |solver: QpSolver, compare: bool| {
        let mut mpc = LtvMpc::new(MpcParams { horizon, solver, ..MpcParams::default() });
        mpc.set_stopwatch(mechanics::timing::Stopwatch::new(Some(crate::wall_clock)));
        let mut x = [0.0, 0.01, 0.0, 0.0, 0.0];
        let (mut times, mut solve, mut iters) =
            (Vec::with_capacity(steps), Vec::with_capacity(steps), Vec::with_capacity(steps));
        for k in 0..steps {
            let t = (k as f64 * 0.1) % traj.duration();
            if k > 0 && t < 0.1 {
                x = [0.0, 0.01, 0.0, 0.0, 0.0];
                mpc.reset();
            }
            let s = Instant::now();
            let out = mpc.step(&x, &traj, t, Some(push), &obstacles);
            times.push(s.elapsed().as_secs_f64() * 1e6);
            solve.push(out.solve_time_s * 1e6);
            iters.push(f64::from(out.iterations));
            if compare && out.solved {
                let u = mpc.planned_inputs();
                if let Ok(c) = mpc.solve_condensed() {
                    for (i, ui) in u.iter().enumerate() {
                        max_diff = max_diff.max((c.z[2 * i] - ui[0]).abs()).max((c.z[2 * i + 1] - ui[1]).abs());
                    }
                } else {
                    max_diff = f64::INFINITY;
                }
            }
            let mut pose = [x[0], x[1], x[2]];
            mechanics::kinematics::advance_unicycle(&mut pose, out.v, out.omega, 0.1, 10);
            x[..3].copy_from_slice(&pose);
            x[3] = out.v;
            x[4] = out.omega;
        }
        let (step_median, step_p99) = mechanics::stats::median_p99(&mut times);
        let (solve_median, _) = mechanics::stats::median_p99(&mut solve);
        (step_median, step_p99, solve_median, mechanics::stats::median(&mut iters))
    };
    let a = run(QpSolver::Clarabel, true);
    let b = run(QpSolver::Condensed, false);
    MpcBench {
        step_median_us: a.0,
        step_p99_us: a.1,
        solve_median_us: a.2,
        iterations_median: a.3,
        condensed_step_median_us: b.0,
        condensed_step_p99_us: b.1,
        condensed_solve_median_us: b.2,
        condensed_iterations_median: b.3,
        max_input_difference: max_diff,
    }
}

/// The per-tick force distribution of thesis (3.22)–(3.24) for `contacts` robots on the
/// thesis's ellipse (semi-axes 0.5, 0.2, μ_c 0.2) for a desired wrench that changes every
/// step, as the controller calls it: unbounded (`max_force` infinite: NNLS over the
/// friction-cone edges, with the ridge that makes it unique), or with each robot's force
/// within `max_force` N (the NNLS's answer when it is within, else clarabel), the wrench
/// scaled by `scale`. Returns (median, p99) in µs over `steps` solves.
pub fn force_qp_us(contacts: usize, steps: usize, max_force: f64, scale: f64) -> (f64, f64) {
    use mechanics::grasp::{control, Contact};
    let angles: Vec<f64> = (0..contacts).map(|i| 3.6 + 1.5 * i as f64 / contacts.max(1) as f64).collect();
    let cs: Vec<Contact> = angles.iter().map(|a| Contact::on_ellipse(0.5, 0.2, *a)).collect();
    let mut times = Vec::with_capacity(steps);
    let mut sink = 0.0;
    for k in 0..steps {
        let t = k as f64 * 0.01;
        let w = [1.5 + 0.3 * t.sin(), 0.4 * (0.7 * t).cos(), 0.05 * (1.3 * t).sin()].map(|v| scale * v);
        let t0 = std::time::Instant::now();
        let (_, residual) = control::distribute_within(&cs, 0.2, w, 1e-4, max_force);
        times.push(t0.elapsed().as_secs_f64() * 1e6);
        sink += residual;
    }
    std::hint::black_box(sink);
    mechanics::stats::median_p99(&mut times)
}

/// The contact placement (3.16)–(3.19) of `mechanics::grasp::optimise` for `robots`
/// robots on the thesis's ellipse, broadside along the b-spline of
/// `scenarios/thesis/ch3-bspline-3-guess.toml` (40 samples, a 10° grid, 20 refined):
/// the median and the largest of `runs` solve times, s, and the placements evaluated.
pub fn placement_s(robots: usize, runs: usize) -> (f64, f64, usize) {
    use mechanics::grasp::optimise::Placement;
    use mechanics::grasp::task::{Heading, Path, Trajectory};
    use mechanics::grasp::{Contact, LimitSurface};
    let tr = Trajectory {
        path: Path::Bspline { control: vec![0.0, 0.05, 0.2, 0.25, 0.15] },
        length_m: 1.2,
        duration_s: 40.0,
        heading: Heading::Constant,
        direction: std::f64::consts::FRAC_PI_2,
    };
    let twists = tr.samples(40);
    let at = |a: f64| Some(Contact::on_ellipse(0.5, 0.2, a));
    let p = Placement {
        contact_at: &at,
        robots,
        robot_radius: 0.05,
        clearance_m: 0.005,
        min_gap_rad: 0.0,
        contact_mu: 0.2,
        limit_surface: LimitSurface::new(0.6, 0.3, 0.3 * (0.25 + 0.04) / 4.0, 9.81),
        twists: &twists,
        effort_weight: 0.01,
        max_force_n: 1.1,
        slip_rad: 0.0,
    };
    let mut times = Vec::with_capacity(runs);
    let mut evaluated = 0;
    for _ in 0..runs {
        let t0 = std::time::Instant::now();
        evaluated = std::hint::black_box(p.optimise(36, 20)).map_or(0, |o| o.evaluated);
        times.push(t0.elapsed().as_secs_f64());
    }
    let max = times.iter().copied().fold(0.0, f64::max);
    (mechanics::stats::median(&mut times), max, evaluated)
}
