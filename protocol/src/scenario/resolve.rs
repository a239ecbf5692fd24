//! Resolution of a scenario file: each stage a named check over what the file says,
//! in the order a run needs them (timing, arena, robot model, obstacles, objects, robots
//! and the seeded swarm, layout, task, controller, noise). Every error names the file,
//! the line and the field.

use super::raw::{RawRobot, RawScenario, RawSwarm, RawTask};
use super::schema::*;
use super::source::Ctx;
use super::{placed_outline, ScenarioError};
use mechanics::geometry as geo;
use rand::{Rng, SeedableRng};
use std::ops::Range;
use toml::Spanned;

type Result<T> = std::result::Result<T, ScenarioError>;

fn positive(cx: &Ctx, span: &Range<usize>, field: &str, v: f64) -> Result<()> {
    if v > MAX_MAGNITUDE {
        return cx.err(Some(span.clone()), field, format!("must be at most {MAX_MAGNITUDE:e}, got {v}"));
    }
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        cx.err(Some(span.clone()), field, format!("must be a positive number, got {v}"))
    }
}

/// `v` finite and within [lo, hi].
fn within(cx: &Ctx, span: &Range<usize>, field: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        cx.err(Some(span.clone()), field, format!("must be between {lo} and {hi}, got {v}"))
    }
}

fn non_negative(cx: &Ctx, span: &Range<usize>, field: &str, v: f64) -> Result<()> {
    if v > MAX_MAGNITUDE {
        return cx.err(Some(span.clone()), field, format!("must be at most {MAX_MAGNITUDE:e}, got {v}"));
    }
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        cx.err(Some(span.clone()), field, format!("must be zero or positive, got {v}"))
    }
}

fn pose3(cx: &Ctx, span: &Range<usize>, field: &str, v: &[f64]) -> Result<[f64; 3]> {
    if !(2..=3).contains(&v.len()) || v.iter().any(|x| !x.is_finite()) {
        return cx.err(
            Some(span.clone()),
            field,
            format!("must be [x, y] or [x, y, theta] of finite numbers, got {v:?}"),
        );
    }
    Ok([v[0], v[1], v.get(2).copied().unwrap_or(0.0)])
}

/// A table's span and value; an absent table is its defaults (which are valid).
fn split<T: Default>(t: Option<Spanned<T>>) -> (Range<usize>, T) {
    match t {
        Some(t) => (t.span(), t.into_inner()),
        None => (0..0, T::default()),
    }
}

/// What the checks after placement look at.
struct World<'a> {
    arena: &'a Arena,
    model: &'a RobotModel,
    obstacles: &'a [Obstacle],
    objects: &'a [ObjectSpec],
    robots: &'a [RobotSpec],
    robot_spans: &'a [Range<usize>],
    object_spans: &'a [Range<usize>],
}

pub(super) fn resolve(cx: &Ctx, raw: RawScenario) -> Result<Scenario> {
    let time = time(cx, raw.time)?;
    let arena = arena(cx, raw.arena)?;
    let model = robot_model(cx, raw.robot_model)?;
    let (obstacles, _) = obstacles(cx, raw.obstacles)?;
    let (objects, object_spans) = objects(cx, raw.objects)?;
    let (robots, robot_spans) = robots(cx, raw.robots, raw.swarm, raw.seed, &model, &arena, &obstacles, &objects)?;
    let w = World {
        arena: &arena,
        model: &model,
        obstacles: &obstacles,
        objects: &objects,
        robots: &robots,
        robot_spans: &robot_spans,
        object_spans: &object_spans,
    };
    layout(cx, &w)?;
    let task = task(cx, raw.task, &w)?;
    let (csp, controller) = match raw.controller {
        Some(c) => (Some(c.span()), controller(cx, Some(c))?),
        None => (None, controller(cx, None)?),
    };
    if let TaskSpec::Push { .. } = task {
        // The planner's occupancy grid covers the arena at this resolution.
        let res = controller.push.grid_resolution_m;
        let cells = ((arena.x[1] - arena.x[0]) / res).ceil() * ((arena.y[1] - arena.y[0]) / res).ceil();
        if cells > MAX_GRID_CELLS as f64 {
            return cx.err(
                csp,
                "controller.push.grid_resolution_m",
                format!("makes a grid of {cells:.0} cells over the arena; at most {MAX_GRID_CELLS}"),
            );
        }
    }
    let noise = noise(cx, raw.noise)?;
    let faults = faults(cx, raw.faults, robots.len())?;
    Ok(Scenario {
        name: raw.name,
        description: raw.description,
        seed: raw.seed,
        time,
        arena,
        obstacles,
        robot_model: model,
        robots,
        objects,
        task,
        controller,
        noise,
        faults,
    })
}

/// `[time]`: every duration positive and below its bound ([`TimeSpec`]'s docs), and a
/// tick a whole number (one or more) of physics steps.
fn time(cx: &Ctx, t: Option<Spanned<TimeSpec>>) -> Result<TimeSpec> {
    let (ts, time) = split(t);
    positive(cx, &ts, "time.tick_s", time.tick_s)?;
    positive(cx, &ts, "time.limit_s", time.limit_s)?;
    positive(cx, &ts, "time.lockstep_timeout_s", time.lockstep_timeout_s)?;
    positive(cx, &ts, "time.watchdog_s", time.watchdog_s)?;
    within(cx, &ts, "time.tick_s", time.tick_s, 0.001, MAX_TICK_S)?;
    within(cx, &ts, "time.limit_s", time.limit_s, 0.0, MAX_LIMIT_S)?;
    within(cx, &ts, "time.lockstep_timeout_s", time.lockstep_timeout_s, 0.0, MAX_WAIT_S)?;
    within(cx, &ts, "time.watchdog_s", time.watchdog_s, 0.0, MAX_WAIT_S)?;
    if !(0.001..=0.005).contains(&time.physics_dt_s) {
        return cx.err(
            Some(ts),
            "time.physics_dt_s",
            format!("must be between 0.001 and 0.005 s, got {}", time.physics_dt_s),
        );
    }
    let ratio = time.tick_s / time.physics_dt_s;
    if ratio.round() < 1.0 || (ratio - ratio.round()).abs() > 1e-6 {
        return cx.err(
            Some(ts),
            "time.tick_s",
            format!("must be a whole number of physics steps ({} / {} = {ratio})", time.tick_s, time.physics_dt_s),
        );
    }

    Ok(time)
}

/// `[arena]`: an increasing, finite rectangle.
fn arena(cx: &Ctx, a: Spanned<Arena>) -> Result<Arena> {
    let asp = a.span();
    let arena = a.into_inner();
    let increasing = |r: [f64; 2]| r[0].partial_cmp(&r[1]) == Some(std::cmp::Ordering::Less);
    if !increasing(arena.x) || !increasing(arena.y) || arena.x.iter().chain(&arena.y).any(|v| !v.is_finite()) {
        return cx.err(
            Some(asp),
            "arena",
            format!("x and y must be [min, max] with min < max, got x = {:?}, y = {:?}", arena.x, arena.y),
        );
    }
    non_negative(cx, &asp, "arena.wall_friction", arena.wall_friction)?;

    Ok(arena)
}

/// `[robot_model]`: sizes positive, frictions not negative.
fn robot_model(cx: &Ctx, m: Option<Spanned<RobotModel>>) -> Result<RobotModel> {
    let (msp, model) = split(m);
    for (f, v) in [
        ("robot_model.body_radius", model.body_radius),
        ("robot_model.wheel_radius", model.wheel_radius),
        ("robot_model.axle_length", model.axle_length),
        ("robot_model.mass", model.mass),
        ("robot_model.height", model.height),
        ("robot_model.steps_per_rev", model.steps_per_rev as f64),
        ("robot_model.max_steps_per_s", model.max_steps_per_s as f64),
    ] {
        positive(cx, &msp, f, v)?;
    }
    non_negative(cx, &msp, "robot_model.wheel_friction", model.wheel_friction)?;
    non_negative(cx, &msp, "robot_model.contact_friction", model.contact_friction)?;
    if let Bumper::Flat { width, offset, thickness } = &model.bumper {
        positive(cx, &msp, "robot_model.bumper.width", *width)?;
        positive(cx, &msp, "robot_model.bumper.offset", *offset)?;
        positive(cx, &msp, "robot_model.bumper.thickness", *thickness)?;
    }

    Ok(model)
}

/// `[[obstacles]]`: sizes positive, polygons enclosing an area.
fn obstacles(cx: &Ctx, raw: Vec<Spanned<Obstacle>>) -> Result<(Vec<Obstacle>, Vec<Range<usize>>)> {
    let mut obstacles = Vec::new();
    let mut obstacle_spans = Vec::new();
    for (i, o) in raw.into_iter().enumerate() {
        let sp = o.span();
        let o = o.into_inner();
        let f = format!("obstacles[{i}]");
        match &o {
            Obstacle::Circle { radius, .. } => positive(cx, &sp, &format!("{f}.radius"), *radius)?,
            Obstacle::Box { size, .. } => {
                positive(cx, &sp, &format!("{f}.size[0]"), size[0])?;
                positive(cx, &sp, &format!("{f}.size[1]"), size[1])?;
            }
            Obstacle::Polygon { points } => {
                if points.len() < 3 || geo::signed_area(points).abs() < 1e-12 {
                    return cx.err(
                        Some(sp),
                        format!("{f}.points"),
                        "a polygon needs at least 3 points enclosing an area",
                    );
                }
            }
        }
        obstacles.push(o);
        obstacle_spans.push(sp);
    }

    Ok((obstacles, obstacle_spans))
}

/// `[[objects]]`: physical values in range, shapes not degenerate.
fn objects(cx: &Ctx, raw: Vec<Spanned<ObjectSpec>>) -> Result<(Vec<ObjectSpec>, Vec<Range<usize>>)> {
    let mut objects = Vec::new();
    let mut object_spans = Vec::new();
    for (i, o) in raw.into_iter().enumerate() {
        let sp = o.span();
        let o = o.into_inner();
        let f = format!("objects[{i}]");
        positive(cx, &sp, &format!("{f}.mass"), o.mass)?;
        positive(cx, &sp, &format!("{f}.height"), o.height)?;
        non_negative(cx, &sp, &format!("{f}.floor_friction"), o.floor_friction)?;
        non_negative(cx, &sp, &format!("{f}.contact_friction"), o.contact_friction)?;
        if o.pose.iter().any(|v| !v.is_finite()) {
            return cx.err(Some(sp), format!("{f}.pose"), "must be finite");
        }
        let ok = match &o.shape {
            Shape::Rectangle { width, height } => *width > 0.0 && *height > 0.0,
            Shape::RegularPolygon { sides, radius } => *sides >= 3 && *radius > 0.0,
            Shape::Ellipse { a, b } => *a > 0.0 && *b > 0.0,
            Shape::Circle { radius } => *radius > 0.0,
            Shape::Flower { petals, outer, inner } => *petals >= 2 && *outer > *inner && *inner > 0.0,
            Shape::Polygon { points } => points.len() >= 3 && geo::signed_area(points).abs() > 1e-12,
        };
        if !ok {
            return cx.err(Some(sp), format!("{f}.shape"), format!("degenerate shape {:?}", o.shape));
        }
        objects.push(o);
        object_spans.push(sp);
    }

    Ok((objects, object_spans))
}

/// `[[robots]]` in order, then the `[swarm]`'s robots at seeded random positions clear of
/// each other, the objects, the obstacles and the walls.
#[allow(clippy::too_many_arguments)]
fn robots(
    cx: &Ctx,
    listed: Vec<Spanned<RawRobot>>,
    swarm: Option<Spanned<RawSwarm>>,
    seed: u64,
    model: &RobotModel,
    arena: &Arena,
    obstacles: &[Obstacle],
    objects: &[ObjectSpec],
) -> Result<(Vec<RobotSpec>, Vec<Range<usize>>)> {
    let rr = model.footprint_radius();
    let mut robots = Vec::new();
    let mut robot_spans = Vec::new();
    for (i, r) in listed.into_iter().enumerate() {
        let sp = r.span();
        let r = r.into_inner();
        let pose = pose3(cx, &sp, &format!("robots[{i}].pose"), &r.pose)?;
        let goal = match &r.goal {
            None => None,
            Some(g) => {
                let g3 = pose3(cx, &sp, &format!("robots[{i}].goal"), g)?;
                Some(Goal { x: g3[0], y: g3[1], theta: (g.len() == 3).then_some(g3[2]) })
            }
        };
        robots.push(RobotSpec { id: i as u32, pose, goal });
        robot_spans.push(sp);
    }
    if let Some(sw) = swarm {
        let sp = sw.span();
        let sw = sw.into_inner();
        let spacing = sw.min_spacing_m.unwrap_or(2.5 * model.body_radius);
        let [x0, x1, y0, y1] = sw.region;
        if !(x0 < x1 && y0 < y1) || sw.region.iter().any(|v| !v.is_finite()) {
            return cx.err(
                Some(sp),
                "swarm.region",
                "must be [x_min, x_max, y_min, y_max] of finite numbers with min < max",
            );
        }
        if sw.count > MAX_ROBOTS {
            return cx.err(Some(sp), "swarm.count", format!("at most {MAX_ROBOTS} robots, got {}", sw.count));
        }
        if let Some(s) = sw.min_spacing_m {
            within(cx, &sp, "swarm.min_spacing_m", s, 0.0, MAX_COORD_M)?;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut placed = 0;
        // Give up after this many misses in a row: the region is full.
        let mut misses = 0u32;
        while placed < sw.count {
            misses += 1;
            if misses > 20_000 {
                return cx.err(
                    Some(sp),
                    "swarm.count",
                    format!(
                        "cannot place {} robots {spacing} m apart in region {:?} clear of objects and obstacles",
                        sw.count, sw.region
                    ),
                );
            }
            let p = [rng.gen_range(x0..x1), rng.gen_range(y0..y1)];
            let clear =
                robots.iter().all(|r: &RobotSpec| geo::dist([r.pose[0], r.pose[1]], p) >= spacing.max(2.0 * rr))
                    && obstacles.iter().all(|o| !o.overlaps_disc(p, rr))
                    && objects.iter().all(|o| !geo::disc_overlaps_polygon(p, rr, &placed_outline(o)))
                    && arena.contains(p, rr);
            if clear {
                let theta = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
                robots.push(RobotSpec { id: robots.len() as u32, pose: [p[0], p[1], theta], goal: None });
                robot_spans.push(sp.clone());
                placed += 1;
                misses = 0;
            }
        }
    }
    if robots.is_empty() {
        return cx.err(None, "robots", "the scenario has no robots: add [[robots]] entries or a [swarm]");
    }

    Ok((robots, robot_spans))
}

/// Nothing starts inside anything else, everything (goals too) inside the arena.
fn layout(cx: &Ctx, w: &World) -> Result<()> {
    let (arena, obstacles, objects, robots) = (w.arena, w.obstacles, w.objects, w.robots);
    let (robot_spans, object_spans) = (w.robot_spans, w.object_spans);
    let rr = w.model.footprint_radius();
    for (i, r) in robots.iter().enumerate() {
        let p = [r.pose[0], r.pose[1]];
        let sp = Some(robot_spans[i].clone());
        let f = format!("robots[{i}].pose");
        if !arena.contains(p, rr) {
            return cx.err(sp, f, format!("robot {i} at {p:?} is not inside the arena (footprint radius {rr} m)"));
        }
        if let Some(j) = robots[..i].iter().position(|q| geo::dist([q.pose[0], q.pose[1]], p) < 2.0 * rr) {
            return cx.err(sp, f, format!("robot {i} at {p:?} overlaps robot {j}"));
        }
        if let Some(j) = obstacles.iter().position(|o| o.overlaps_disc(p, rr)) {
            return cx.err(sp, f, format!("robot {i} at {p:?} starts inside obstacle {j}"));
        }
        if let Some(j) = objects.iter().position(|o| geo::disc_overlaps_polygon(p, rr, &placed_outline(o))) {
            return cx.err(sp, f, format!("robot {i} at {p:?} starts inside object {j}"));
        }
        if let Some(g) = &r.goal {
            let gp = [g.x, g.y];
            let f = format!("robots[{i}].goal");
            if !arena.contains(gp, rr) {
                return cx.err(
                    Some(robot_spans[i].clone()),
                    f,
                    format!("goal {gp:?} of robot {i} is outside the arena (footprint radius {rr} m)"),
                );
            }
            if let Some(j) = obstacles.iter().position(|o| o.overlaps_disc(gp, rr)) {
                return cx.err(
                    Some(robot_spans[i].clone()),
                    f,
                    format!("goal {gp:?} of robot {i} is inside obstacle {j}"),
                );
            }
        }
    }
    for (i, o) in objects.iter().enumerate() {
        let poly = placed_outline(o);
        let sp = Some(object_spans[i].clone());
        let f = format!("objects[{i}].pose");
        if poly.iter().any(|p| !arena.contains(*p, 0.0)) {
            return cx.err(sp, f, format!("object {i} is not inside the arena"));
        }
        if let Some(j) = objects[..i].iter().position(|q| geo::polygons_overlap(&placed_outline(q), &poly)) {
            return cx.err(sp, f, format!("object {i} overlaps object {j}"));
        }
        if let Some(j) = obstacles.iter().position(|ob| ob.overlaps_polygon(&poly)) {
            return cx.err(sp, f, format!("object {i} starts inside obstacle {j}"));
        }
    }

    Ok(())
}

/// `[task]`: its values in range, and what it names (robots, objects, goals, targets)
/// there and reachable.
fn task(cx: &Ctx, raw: Spanned<RawTask>, w: &World) -> Result<TaskSpec> {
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
fn controller(cx: &Ctx, c: Option<Spanned<ControllerSpec>>) -> Result<ControllerSpec> {
    let (csp, controller) = split(c);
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
    Ok(controller)
}

/// `[noise]`: standard deviations not negative, the friction mismatch below 1.
fn noise(cx: &Ctx, n: Option<Spanned<NoiseSpec>>) -> Result<NoiseSpec> {
    let (nsp, noise) = split(n);
    if !(0.0..1.0).contains(&noise.friction_mismatch) {
        return cx.err(Some(nsp), "noise.friction_mismatch", "must be in [0, 1)");
    }
    non_negative(cx, &nsp, "noise.pose_std_m", noise.pose_std_m)?;
    non_negative(cx, &nsp, "noise.pose_std_rad", noise.pose_std_rad)?;

    Ok(noise)
}

/// `[faults]`: probabilities in [0, 1), a bounded delay, crashes of robots the scenario
/// has, at times within a run's bound, each restart after its crash.
fn faults(cx: &Ctx, f: Option<Spanned<FaultsSpec>>, robots: usize) -> Result<FaultsSpec> {
    let (sp, f) = split(f);
    for (field, p) in [("faults.drop_commands", f.drop_commands), ("faults.drop_frames", f.drop_frames)] {
        if !(0.0..1.0).contains(&p) {
            return cx.err(Some(sp.clone()), field, format!("must be a probability in [0, 1), got {p}"));
        }
    }
    if f.command_delay_ticks > MAX_DELAY_TICKS {
        return cx.err(Some(sp.clone()), "faults.command_delay_ticks", format!("must be at most {MAX_DELAY_TICKS}"));
    }
    for (i, c) in f.crashes.iter().enumerate() {
        let field = |name: &str| format!("faults.crash[{i}].{name}");
        if c.robot as usize >= robots {
            return cx.err(Some(sp.clone()), field("robot"), format!("the scenario has {robots} robots"));
        }
        if !(c.at_s.is_finite() && c.at_s >= 0.0 && c.at_s <= MAX_LIMIT_S) {
            return cx.err(Some(sp.clone()), field("at_s"), format!("must be in [0, {MAX_LIMIT_S}] s, got {}", c.at_s));
        }
        if let Some(r) = c.restart_s {
            if !(r.is_finite() && r > c.at_s && r <= MAX_LIMIT_S) {
                return cx.err(
                    Some(sp.clone()),
                    field("restart_s"),
                    format!("must be after at_s and at most {MAX_LIMIT_S} s, got {r}"),
                );
            }
        }
    }
    Ok(f)
}
