//! Resolution of a scenario file: each stage a named check over what the file says,
//! in the order a run needs them. Every error names the file, the line and the field.
//!
//! The stages along their seams: [`world`] what the run is made of (timing, arena,
//! robot model, obstacles, objects, robots and the seeded swarm, their layout), [`task`]
//! what it is asked to do and how (task, controller, noise); the `[faults]` check lives
//! with its type in [`super::faults`]. Here: the number checks they share, and the order.

mod task;
mod world;

use task::{controller, noise, task};
use world::{arena, layout, objects, obstacles, robot_model, robots, time};

use super::raw::RawScenario;
use super::schema::*;
use super::source::Ctx;
use super::ScenarioError;
use std::ops::Range;
use toml::Spanned;

pub(super) type Result<T> = std::result::Result<T, ScenarioError>;

/// A list of `len` entries holds at most `max`.
pub(super) fn at_most(cx: &Ctx, span: &Range<usize>, field: &str, len: usize, max: usize) -> Result<()> {
    if len > max {
        return cx.err(Some(span.clone()), field, format!("at most {max} entries, got {len}"));
    }
    Ok(())
}

pub(super) fn positive(cx: &Ctx, span: &Range<usize>, field: &str, v: f64) -> Result<()> {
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
pub(super) fn within(cx: &Ctx, span: &Range<usize>, field: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        cx.err(Some(span.clone()), field, format!("must be between {lo} and {hi}, got {v}"))
    }
}

pub(super) fn non_negative(cx: &Ctx, span: &Range<usize>, field: &str, v: f64) -> Result<()> {
    if v > MAX_MAGNITUDE {
        return cx.err(Some(span.clone()), field, format!("must be at most {MAX_MAGNITUDE:e}, got {v}"));
    }
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        cx.err(Some(span.clone()), field, format!("must be zero or positive, got {v}"))
    }
}

pub(super) fn pose3(cx: &Ctx, span: &Range<usize>, field: &str, v: &[f64]) -> Result<[f64; 3]> {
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
pub(super) fn split<T: Default>(t: Option<Spanned<T>>) -> (Range<usize>, T) {
    match t {
        Some(t) => (t.span(), t.into_inner()),
        None => (0..0, T::default()),
    }
}

/// What the checks after placement look at.
pub(super) struct World<'a> {
    arena: &'a Arena,
    model: &'a RobotModel,
    obstacles: &'a [Obstacle],
    objects: &'a [ObjectSpec],
    robots: &'a [RobotSpec],
    robot_spans: &'a [Range<usize>],
    object_spans: &'a [Range<usize>],
    time_limit_s: f64,
}

pub(super) fn resolve(cx: &Ctx, raw: RawScenario) -> Result<Scenario> {
    let time = time(cx, raw.time)?;
    let arena = arena(cx, raw.arena)?;
    let model = robot_model(cx, raw.robot_model)?;
    let (obstacles, _) = obstacles(cx, raw.obstacles)?;
    let (objects, object_spans) = objects(cx, raw.objects)?;
    let team = match raw.task.get_ref() {
        super::raw::RawTask::Team { object, robots, contacts, trajectory, .. } => {
            Some((*object, *robots, contacts.clone(), trajectory.clone()))
        }
        _ => None,
    };
    let (robots, robot_spans, team_contacts) = match team {
        Some(t) => {
            if let Some(r) = raw.robots.first() {
                return cx.err(
                    Some(r.span()),
                    "robots",
                    "mode \"team\" places its robots at their contacts; leave out [[robots]]",
                );
            }
            if let Some(s) = &raw.swarm {
                return cx.err(
                    Some(s.span()),
                    "swarm",
                    "mode \"team\" places its robots at their contacts; leave out [swarm]",
                );
            }
            let (r, c) = task::team_robots(cx, &raw.task.span(), t, raw.seed, &model, &objects)?;
            let spans = vec![raw.task.span(); r.len()];
            (r, spans, Some(c))
        }
        None => {
            let (r, s) = robots(cx, raw.robots, raw.swarm, raw.seed, &model, &arena, &obstacles, &objects)?;
            (r, s, None)
        }
    };
    let w = World {
        arena: &arena,
        model: &model,
        obstacles: &obstacles,
        objects: &objects,
        robots: &robots,
        robot_spans: &robot_spans,
        object_spans: &object_spans,
        time_limit_s: time.limit_s,
    };
    layout(cx, &w)?;
    let mut task = task(cx, raw.task, &w)?;
    if let (TaskSpec::Team(t), Some(c)) = (&mut task, team_contacts) {
        t.contacts = c;
    }
    let (csp, controller) = match raw.controller {
        Some(c) => (Some(c.span()), controller(cx, Some(c))?),
        None => (None, controller(cx, None)?),
    };
    if let (TaskSpec::Push { object, .. }, PushContact::Forces) = (&task, controller.push.contact) {
        if objects.get(*object as usize).is_some_and(|o| o.floor_friction <= 0.0) {
            return cx.err(
                csp,
                "controller.push.contact",
                "\"forces\" needs the object's floor_friction above 0 (its limit surface)",
            );
        }
    }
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
    if let TaskSpec::Track(t) = &task {
        let tc = &controller.track;
        if tc.contact != ContactModel::None && t.object.is_none() {
            return cx.err(
                csp,
                "controller.track.contact",
                "a pushing constraint needs task.object, the pushed object",
            );
        }
        if tc.controller == TrackController::Nmpc && model.dynamics.is_none() {
            return cx.err(
                csp,
                "controller.track.controller",
                "\"nmpc\" commands torques: it needs robot_model.dynamics (or take \"ltv_mpc\")",
            );
        }
        if tc.contact != ContactModel::None && !matches!(model.bumper, Bumper::Flat { .. }) {
            return cx.err(csp, "controller.track.contact", "a pushing constraint needs a flat bumper");
        }
        if let (ContactModel::Forces, Some(o)) = (tc.contact, t.object.and_then(|o| objects.get(o as usize))) {
            if o.floor_friction <= 0.0 {
                return cx.err(
                    csp,
                    "controller.track.contact",
                    "\"forces\" needs the object's floor_friction above 0 (its limit surface)",
                );
            }
        }
        if tc.contact != ContactModel::None && tc.controller != TrackController::LtvMpc {
            return cx.err(csp, "controller.track.contact", "is the LTV MPC's: set controller = \"ltv_mpc\"");
        }
    }
    let noise = noise(cx, raw.noise)?;
    let faults = super::faults::check(cx, raw.faults, robots.len())?;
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
