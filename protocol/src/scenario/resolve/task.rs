//! What a run is asked to do and how: the task (its targets checked against the world),
//! the controllers' parameters and the motion capture's noise.

use super::{at_most, non_negative, positive, split, Result, World};
use crate::scenario::raw::RawTask;
use crate::scenario::schema::*;
use crate::scenario::source::Ctx;
use mechanics::geometry as geo;
use toml::Spanned;
/// `[task]`: its values in range, and what it names (robots, objects, goals, targets)
/// there and reachable.
pub(super) fn task(cx: &Ctx, raw: Spanned<RawTask>, w: &World) -> Result<TaskSpec> {
    let (arena, obstacles, objects, robots, model) = (w.arena, w.obstacles, w.objects, w.robots, w.model);
    let robot_spans = w.robot_spans;
    let tsp = raw.span();
    let task = raw.into_inner().resolve();
    match &task {
        TaskSpec::Goto { tolerance_m, heading_tolerance_rad } => {
            positive(cx, &tsp, "task.tolerance_m", *tolerance_m)?;
            positive(cx, &tsp, "task.heading_tolerance_rad", *heading_tolerance_rad)?;
            if let Some(i) = robots.iter().position(|r| r.goal.is_none()) {
                return cx.err(
                    Some(robot_spans[i].clone()),
                    format!("robots[{i}].goal"),
                    "mode \"goto\" needs a goal for every robot",
                );
            }
        }
        TaskSpec::Swarm {
            targets,
            tolerance_m,
            object,
            params: crate::messages::SwarmParams { sigma_x, sigma_y, dt_s, gain, robot_field, covering_mean },
            stall_s,
            ..
        } => {
            if let Some(s) = stall_s {
                positive(cx, &tsp, "task.stall_s", *s)?;
            }
            if *covering_mean && !*robot_field {
                return cx.err(
                    Some(tsp),
                    "task.covering_mean",
                    "needs robot_field = true (the robots going round are the per-robot field's)",
                );
            }
            positive(cx, &tsp, "task.tolerance_m", *tolerance_m)?;
            positive(cx, &tsp, "task.sigma_x", *sigma_x)?;
            positive(cx, &tsp, "task.sigma_y", *sigma_y)?;
            positive(cx, &tsp, "task.dt_s", *dt_s)?;
            positive(cx, &tsp, "task.gain", *gain)?;
            if targets.is_empty() {
                return cx.err(Some(tsp), "task.targets", "a swarm task needs at least one target");
            }
            at_most(cx, &tsp, "task.targets", targets.len(), MAX_TARGETS)?;
            let Some(o) = objects.get(*object as usize) else {
                return cx.err(
                    Some(tsp),
                    "task.object",
                    format!("there is no object {object} ({} objects)", objects.len()),
                );
            };
            let r_man = mechanics::geometry::enclosing_circle(&o.shape.outline()).1;
            if let Some(i) = targets.iter().position(|t| !arena.contains(*t, r_man)) {
                return cx.err(
                    Some(tsp),
                    format!("task.targets[{i}]"),
                    format!("target {:?} is outside the arena for an object of radius {r_man:.3} m", targets[i]),
                );
            }
            let inside = targets
                .iter()
                .enumerate()
                .find_map(|(i, t)| obstacles.iter().position(|ob| ob.overlaps_disc(*t, 0.0)).map(|j| (i, j)));
            if let Some((i, j)) = inside {
                return cx.err(
                    Some(tsp),
                    format!("task.targets[{i}]"),
                    format!("target {:?} is inside obstacle {j}", targets[i]),
                );
            }
        }
        TaskSpec::Push { .. } => {} // checked below
        TaskSpec::Track(t) => {
            for (f, v, pos) in t.numbers() {
                if pos {
                    positive(cx, &tsp, &f, v)?;
                } else {
                    non_negative(cx, &tsp, &f, v)?;
                }
            }
            if let Err(e) = t.check() {
                return cx.err(Some(tsp), "task.path", e);
            }
            if t.robot as usize >= robots.len() {
                return cx.err(
                    Some(tsp),
                    "task.robot",
                    format!("there is no robot {} ({} robots)", t.robot, robots.len()),
                );
            }
            if let Some(o) = t.object {
                if o as usize >= objects.len() {
                    return cx.err(
                        Some(tsp),
                        "task.object",
                        format!("there is no object {o} ({} objects)", objects.len()),
                    );
                }
            }
            let end = t.start_s + t.duration_s();
            if end > w.time_limit_s {
                return cx.err(
                    Some(tsp),
                    "task.speed_m_s",
                    format!("the path takes until at least {end:.1} s, after time.limit_s = {} s", w.time_limit_s),
                );
            }
        }
        TaskSpec::Team(t) => {
            non_negative(cx, &tsp, "task.start_s", t.start_s)?;
            let g = &t.gains;
            let named = g.kp.iter().map(|v| ("kp", v)).chain(g.kd.iter().map(|v| ("kd", v)));
            for (name, v) in named.chain([("kp_robot", &g.kp_robot), ("kv_robot", &g.kv_robot)]) {
                super::within(cx, &tsp, &format!("task.gains.{name}"), *v, 0.0, MAX_MAGNITUDE)?;
            }
            positive(cx, &tsp, "task.loss_s", t.loss_s)?;
            check_trajectory(cx, &tsp, &t.trajectory)?;
            let end = t.start_s + t.trajectory.duration_s();
            if end > w.time_limit_s {
                return cx.err(
                    Some(tsp),
                    "task.trajectory.duration_s",
                    format!("the push ends at {end} s, after time.limit_s = {} s", w.time_limit_s),
                );
            }
        }
    }
    if let TaskSpec::Push { robot, object, target, tolerance_m, heading_tolerance_rad } = &task {
        positive(cx, &tsp, "task.tolerance_m", *tolerance_m)?;
        positive(cx, &tsp, "task.heading_tolerance_rad", *heading_tolerance_rad)?;
        if *robot as usize >= robots.len() {
            return cx.err(Some(tsp), "task.robot", format!("there is no robot {robot} ({} robots)", robots.len()));
        }
        let Some(o) = objects.get(*object as usize) else {
            return cx.err(
                Some(tsp),
                "task.object",
                format!("there is no object {object} ({} objects)", objects.len()),
            );
        };
        if !matches!(model.bumper, Bumper::Flat { .. }) {
            return cx.err(Some(tsp), "task", "mode \"push\" needs a robot_model with a flat bumper");
        }
        let placed = geo::transform(&o.shape.outline(), target[0], target[1], target[2]);
        if placed.iter().any(|p| !arena.contains(*p, 0.0)) {
            return cx.err(Some(tsp), "task.target", format!("target {target:?} puts the object outside the arena"));
        }
        if let Some(j) = obstacles.iter().position(|ob| ob.overlaps_polygon(&placed)) {
            return cx.err(Some(tsp), "task.target", format!("target {target:?} puts the object inside obstacle {j}"));
        }
    }
    Ok(task)
}

/// `[controller]`: gains positive, fractions in range.
pub(super) fn controller(cx: &Ctx, c: Option<Spanned<ControllerSpec>>) -> Result<ControllerSpec> {
    let (csp, mut controller) = split(c);
    let g = &controller.goto;
    positive(cx, &csp, "controller.goto.gain", g.gain)?;
    positive(cx, &csp, "controller.goto.lookahead_m", g.lookahead_m)?;
    positive(cx, &csp, "controller.goto.turn_gain", g.turn_gain)?;
    if !(g.speed_fraction > 0.0 && g.speed_fraction <= 1.0) {
        return cx.err(Some(csp), "controller.goto.speed_fraction", "must be in (0, 1]");
    }
    let pp = &controller.push;
    positive(cx, &csp, "controller.push.push_speed", pp.push_speed)?;
    positive(cx, &csp, "controller.push.travel_speed", pp.travel_speed)?;
    positive(cx, &csp, "controller.push.approach_speed", pp.approach_speed)?;
    positive(cx, &csp, "controller.push.safe_distance_m", pp.safe_distance_m)?;
    positive(cx, &csp, "controller.push.grid_resolution_m", pp.grid_resolution_m)?;
    non_negative(cx, &csp, "controller.push.clearance_margin_m", pp.clearance_margin_m)?;
    if !(pp.pose_filter_gain > 0.0 && pp.pose_filter_gain <= 1.0) {
        return cx.err(Some(csp), "controller.push.pose_filter_gain", "must be in (0, 1]");
    }
    if pp.limit_margin < 1.0 {
        return cx.err(Some(csp), "controller.push.limit_margin", "must be at least 1");
    }
    if pp.planner_expansions == 0 {
        return cx.err(Some(csp), "controller.push.planner_expansions", "must be at least 1");
    }
    if pp.mpc_horizon < 2 {
        return cx.err(Some(csp), "controller.push.mpc_horizon", "must be at least 2");
    }
    if pp.contact == PushContact::Forces && pp.mpc_solver == Some(MpcSolver::Condensed) {
        return cx.err(Some(csp.clone()), "controller.push.contact", "\"forces\" runs on mpc_solver = \"clarabel\"");
    }
    // The solver in force, named in the resolved scenario (what goes on the wire, into the
    // recording and to agents of older builds, which know no unset solver).
    controller.push.mpc_solver = Some(controller.push.solver());
    let tp = &controller.track;
    if let Some(mu) = tp.model_wheel_friction {
        positive(cx, &csp, "controller.track.model_wheel_friction", mu)?;
    }
    if !(2..=100).contains(&tp.horizon) {
        return cx.err(Some(csp), "controller.track.horizon", "must be in [2, 100]");
    }
    if tp.control_horizon < 1 || tp.control_horizon > tp.horizon {
        return cx.err(Some(csp), "controller.track.control_horizon", "must be in [1, horizon]");
    }
    for (i, q) in tp.q.iter().flatten().enumerate() {
        non_negative(cx, &csp, &format!("controller.track.q[{i}]"), *q)?;
    }
    if let Some(t) = tp.terminal_scale {
        non_negative(cx, &csp, "controller.track.terminal_scale", t)?;
    }
    positive(cx, &csp, "controller.track.position_limit_m", tp.position_limit_m)?;
    positive(cx, &csp, "controller.track.wheel_speed_max_rad_s", tp.wheel_speed_max_rad_s)?;
    Ok(controller)
}

/// `[noise]`: standard deviations not negative, the friction mismatch below 1.
pub(super) fn noise(cx: &Ctx, n: Option<Spanned<NoiseSpec>>) -> Result<NoiseSpec> {
    let (nsp, noise) = split(n);
    if !(0.0..1.0).contains(&noise.friction_mismatch) {
        return cx.err(Some(nsp), "noise.friction_mismatch", "must be in [0, 1)");
    }
    non_negative(cx, &nsp, "noise.pose_std_m", noise.pose_std_m)?;
    non_negative(cx, &nsp, "noise.pose_std_rad", noise.pose_std_rad)?;

    Ok(noise)
}

/// A team trajectory's numbers bounded and its shape well-formed (before anything
/// samples it: the loader draws random contacts from its twists).
pub(super) fn check_trajectory(
    cx: &Ctx,
    tsp: &std::ops::Range<usize>,
    trajectory: &crate::scenario::TrajectorySpec,
) -> Result<()> {
    let tsp = tsp.clone();
    for (f, v) in trajectory.numbers() {
        let field = format!("task.trajectory.{f}");
        match f {
            "coefficients" | "amplitude_m" | "control" => {
                super::within(cx, &tsp, &field, v, -MAX_MAGNITUDE, MAX_MAGNITUDE)?
            }
            "direction_rad" => super::within(cx, &tsp, &field, v, -std::f64::consts::TAU, std::f64::consts::TAU)?,
            _ => positive(cx, &tsp, &field, v)?,
        }
    }
    if let crate::scenario::TrajectorySpec::Bspline { control, .. } = &trajectory {
        if control.len() < 4 {
            return cx.err(
                Some(tsp),
                "task.trajectory.control",
                format!("a cubic b-spline needs at least 4 control values, not {}", control.len()),
            );
        }
    }
    Ok(())
}

/// Mode "team": robot i at contact i of the object, the contacts given or drawn by the
/// seed (sorted uniform polar angles that pass the §3.1.4 filters: no two robots
/// overlap, every inward normal within ±π/2 of the push's initial velocity).
pub(super) fn team_robots(
    cx: &Ctx,
    tsp: &std::ops::Range<usize>,
    (object, n, contacts, trajectory): (u32, u32, Option<Vec<f64>>, crate::scenario::TrajectorySpec),
    seed: u64,
    model: &RobotModel,
    objects: &[ObjectSpec],
) -> Result<(Vec<RobotSpec>, Vec<f64>)> {
    use crate::scenario::team;
    use rand::{Rng, SeedableRng};
    check_trajectory(cx, tsp, &trajectory)?;
    if !(1..=8).contains(&n) {
        return cx.err(Some(tsp.clone()), "task.robots", format!("must be 1 to 8, got {n}"));
    }
    let Some(o) = objects.get(object as usize) else {
        return cx.err(
            Some(tsp.clone()),
            "task.object",
            format!("there is no object {object} ({} objects)", objects.len()),
        );
    };
    let r = model.body_radius;
    let overlap = |angles: &[f64]| -> Option<bool> {
        let poses: Vec<[f64; 3]> = angles
            .iter()
            .map(|a| team::contact_on(&o.shape, *a).map(|c| team::robot_at(&c, [0.0; 3], model, 0.0)))
            .collect::<Option<_>>()?;
        Some(
            poses
                .iter()
                .enumerate()
                .any(|(i, p)| poses[i + 1..].iter().any(|q| (p[0] - q[0]).hypot(p[1] - q[1]) < 2.0 * r)),
        )
    };
    let angles = match contacts {
        Some(c) => {
            if c.len() != n as usize {
                return cx.err(Some(tsp.clone()), "task.contacts", format!("{} contacts for {n} robots", c.len()));
            }
            if let Some(a) = c.iter().find(|a| !a.is_finite()) {
                return cx.err(Some(tsp.clone()), "task.contacts", format!("{a} is not an angle"));
            }
            match overlap(&c) {
                None => return cx.err(Some(tsp.clone()), "task.contacts", "a contact is at a corner of the object"),
                Some(true) => {
                    return cx.err(Some(tsp.clone()), "task.contacts", "two robots overlap at these contacts")
                }
                Some(false) => c,
            }
        }
        None => {
            let v0 = trajectory.trajectory().body_twist(0.05 * trajectory.duration_s());
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x7ea3_c0a7);
            let mut found = None;
            for _ in 0..20_000 {
                let mut a: Vec<f64> = (0..n).map(|_| rng.gen::<f64>() * std::f64::consts::TAU).collect();
                a.sort_by(f64::total_cmp);
                let behind = a
                    .iter()
                    .all(|x| team::contact_on(&o.shape, *x).is_some_and(|c| c.n[0] * v0[0] + c.n[1] * v0[1] > 0.0));
                if behind && overlap(&a) == Some(false) {
                    found = Some(a);
                    break;
                }
            }
            match found {
                Some(a) => a,
                None => {
                    return cx.err(
                        Some(tsp.clone()),
                        "task.contacts",
                        format!("no {n} contacts behind the object without overlap in 20000 draws"),
                    )
                }
            }
        }
    };
    match team::robots(o, &angles, model) {
        Some(robots) => Ok((robots, angles)),
        None => cx.err(Some(tsp.clone()), "task.contacts", "a contact is at a corner of the object"),
    }
}
