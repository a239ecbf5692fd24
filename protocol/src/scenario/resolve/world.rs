//! What a run is made of: timing, arena, robot model, obstacles, objects, the robots
//! (listed or a seeded swarm) and their layout.

use super::{at_most, non_negative, pose3, positive, split, within, Result, World};
use crate::scenario::placed_outline;
use crate::scenario::raw::{RawRobot, RawSwarm};
use crate::scenario::schema::*;
use crate::scenario::source::Ctx;
use mechanics::geometry as geo;
use rand::{Rng, SeedableRng};
use std::ops::Range;
use toml::Spanned;
/// `[time]`: every duration positive and below its bound ([`TimeSpec`]'s docs), and a
/// tick a whole number (one or more) of physics steps.
pub(super) fn time(cx: &Ctx, t: Option<Spanned<TimeSpec>>) -> Result<TimeSpec> {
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
pub(super) fn arena(cx: &Ctx, a: Spanned<Arena>) -> Result<Arena> {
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
pub(super) fn robot_model(cx: &Ctx, m: Option<Spanned<RobotModel>>) -> Result<RobotModel> {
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
    if let Some(d) = &model.dynamics {
        for (f, v) in [
            ("robot_model.dynamics.body_mass", d.body_mass),
            ("robot_model.dynamics.inertia", d.inertia),
            ("robot_model.dynamics.wheel_inertia", d.wheel_inertia),
            ("robot_model.dynamics.com_height", d.com_height),
            ("robot_model.dynamics.caster_offset", d.caster_offset),
            ("robot_model.dynamics.max_torque", d.max_torque),
            ("robot_model.dynamics.speed_gain", d.speed_gain),
        ] {
            positive(cx, &msp, f, v)?;
        }
        non_negative(cx, &msp, "robot_model.dynamics.com_offset", d.com_offset)?;
        if d.body_mass >= model.mass {
            return cx.err(
                Some(msp.clone()),
                "robot_model.dynamics.body_mass",
                "must be below robot_model.mass (the wheels weigh something)",
            );
        }
        if d.com_offset >= d.caster_offset {
            return cx.err(
                Some(msp.clone()),
                "robot_model.dynamics.com_offset",
                "must be below caster_offset (the robot would tip back)",
            );
        }
    }

    Ok(model)
}

/// `[[obstacles]]`: sizes positive, polygons enclosing an area.
pub(super) fn obstacles(cx: &Ctx, raw: Vec<Spanned<Obstacle>>) -> Result<(Vec<Obstacle>, Vec<Range<usize>>)> {
    let mut obstacles = Vec::new();
    let mut obstacle_spans = Vec::new();
    for (i, o) in raw.into_iter().enumerate() {
        let sp = o.span();
        let o = o.into_inner();
        let f = format!("obstacles[{i}]");
        if i >= MAX_OBSTACLES {
            return cx.err(Some(sp), f, format!("at most {MAX_OBSTACLES} obstacles"));
        }
        match &o {
            Obstacle::Circle { radius, .. } => positive(cx, &sp, &format!("{f}.radius"), *radius)?,
            Obstacle::Box { size, .. } => {
                positive(cx, &sp, &format!("{f}.size[0]"), size[0])?;
                positive(cx, &sp, &format!("{f}.size[1]"), size[1])?;
            }
            Obstacle::Polygon { points } => {
                at_most(cx, &sp, &format!("{f}.points"), points.len(), MAX_POLYGON_POINTS)?;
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
pub(super) fn objects(cx: &Ctx, raw: Vec<Spanned<ObjectSpec>>) -> Result<(Vec<ObjectSpec>, Vec<Range<usize>>)> {
    let mut objects = Vec::new();
    let mut object_spans = Vec::new();
    for (i, o) in raw.into_iter().enumerate() {
        let sp = o.span();
        let o = o.into_inner();
        let f = format!("objects[{i}]");
        if i >= MAX_OBJECTS {
            return cx.err(Some(sp), f, format!("at most {MAX_OBJECTS} objects"));
        }
        let parts = match &o.shape {
            Shape::Polygon { points } => points.len(),
            Shape::RegularPolygon { sides, .. } => *sides as usize,
            Shape::Flower { petals, .. } => *petals as usize,
            _ => 0,
        };
        at_most(cx, &sp, &format!("{f}.shape"), parts, MAX_POLYGON_POINTS)?;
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
pub(super) fn robots(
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
        if i >= MAX_ROBOTS as usize {
            return cx.err(Some(sp), format!("robots[{i}]"), format!("at most {MAX_ROBOTS} robots"));
        }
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
        if sw.count as usize + robots.len() > MAX_ROBOTS as usize {
            return cx.err(
                Some(sp),
                "swarm.count",
                format!("at most {MAX_ROBOTS} robots in all, got {} listed and {} more", robots.len(), sw.count),
            );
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
pub(super) fn layout(cx: &Ctx, w: &World) -> Result<()> {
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
