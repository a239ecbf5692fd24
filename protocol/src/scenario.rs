//! The scenario file (TOML) and its resolved form.
//!
//! [`load`] parses a file, resolves seeded random placements and checks everything a run
//! needs: every error names the file, the line and the field. The resolved [`Scenario`]
//! is plain JSON-able data; the coordinator serves it to agents on other hosts.

use mechanics::geometry as geo;
use mechanics::shapes;
use mechanics::P2;
use rand::{Rng, SeedableRng};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;
use toml::Spanned;

/// A scenario error: where it is and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    pub file: String,
    pub line: Option<usize>,
    pub field: String,
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{}: field `{}`: {}", self.file, l, self.field, self.message),
            None => write!(f, "{}: field `{}`: {}", self.file, self.field, self.message),
        }
    }
}

impl std::error::Error for ScenarioError {}

// ---------------------------------------------------------------- schema types

/// Simulation and control timing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TimeSpec {
    /// Control tick: one world frame and one command per robot per tick, s.
    pub tick_s: f64,
    /// Physics substep inside a tick, s (1–5 ms).
    pub physics_dt_s: f64,
    /// The run fails when the task is not done by this simulated time, s.
    pub limit_s: f64,
    /// Lockstep: wall-clock time to wait for a missing agent before stepping without it, s.
    pub lockstep_timeout_s: f64,
    /// A robot with no command fresher than this holds still, s.
    pub watchdog_s: f64,
}

impl Default for TimeSpec {
    fn default() -> Self {
        Self { tick_s: 0.05, physics_dt_s: 0.005, limit_s: 60.0, lockstep_timeout_s: 2.0, watchdog_s: 0.25 }
    }
}

impl TimeSpec {
    /// Physics substeps per tick.
    pub fn substeps(&self) -> u32 {
        (self.tick_s / self.physics_dt_s).round().max(1.0) as u32
    }
    /// Ticks before the time limit.
    pub fn max_ticks(&self) -> u64 {
        (self.limit_s / self.tick_s).ceil() as u64
    }
}

/// The rectangular workspace Q.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Arena {
    /// [x_min, x_max], m.
    pub x: [f64; 2],
    /// [y_min, y_max], m.
    pub y: [f64; 2],
    /// Whether the simulator puts walls around the arena.
    #[serde(default = "yes")]
    pub walls: bool,
    /// Friction of walls and obstacles against bodies.
    #[serde(default = "default_wall_friction")]
    pub wall_friction: f64,
}

fn yes() -> bool {
    true
}
fn default_wall_friction() -> f64 {
    0.3
}

impl Arena {
    pub fn contains(&self, p: P2, margin: f64) -> bool {
        p[0] >= self.x[0] + margin
            && p[0] <= self.x[1] - margin
            && p[1] >= self.y[0] + margin
            && p[1] <= self.y[1] - margin
    }
}

/// A static obstacle, in world coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Obstacle {
    Circle {
        center: P2,
        radius: f64,
    },
    Box {
        center: P2,
        size: P2,
        #[serde(default)]
        angle: f64,
    },
    Polygon {
        points: Vec<P2>,
    },
}

impl Obstacle {
    /// The obstacle as a world polygon (circles as 32-gons), for plotting and checks.
    pub fn outline(&self) -> Vec<P2> {
        match self {
            Obstacle::Circle { center, radius } => {
                geo::transform(&shapes::regular_polygon(32, *radius), center[0], center[1], 0.0)
            }
            Obstacle::Box { center, size, angle } => {
                geo::transform(&shapes::rectangle(size[0], size[1]), center[0], center[1], *angle)
            }
            Obstacle::Polygon { points } => {
                let mut p = points.clone();
                if geo::signed_area(&p) < 0.0 {
                    p.reverse();
                }
                p
            }
        }
    }

    fn overlaps_disc(&self, c: P2, r: f64) -> bool {
        match self {
            Obstacle::Circle { center, radius } => geo::dist(*center, c) < radius + r,
            _ => geo::disc_overlaps_polygon(c, r, &self.outline()),
        }
    }

    fn overlaps_polygon(&self, poly: &[P2]) -> bool {
        match self {
            Obstacle::Circle { center, radius } => geo::disc_overlaps_polygon(*center, *radius, poly),
            _ => geo::polygons_overlap(&self.outline(), poly),
        }
    }
}

/// The robot's contact shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Bumper {
    /// The round body itself.
    Round,
    /// A flat plate across the front (thesis ch. 2): `width` across, its front face
    /// `offset` ahead of the axle centre, `thickness` deep.
    Flat {
        width: f64,
        offset: f64,
        #[serde(default = "default_bumper_thickness")]
        thickness: f64,
    },
}

fn default_bumper_thickness() -> f64 {
    0.005
}

/// A differential-drive robot model; the defaults are the e-puck.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct RobotModel {
    pub name: String,
    pub body_radius: f64,
    pub wheel_radius: f64,
    pub axle_length: f64,
    pub steps_per_rev: u32,
    pub max_steps_per_s: u32,
    pub mass: f64,
    pub height: f64,
    /// Coulomb friction between the tyres and the floor: bounds the traction force.
    pub wheel_friction: f64,
    /// Friction between the robot's body or bumper and what it touches.
    pub contact_friction: f64,
    pub bumper: Bumper,
}

impl Default for RobotModel {
    fn default() -> Self {
        Self {
            name: "e-puck".into(),
            body_radius: 0.037,
            wheel_radius: 0.0205,
            axle_length: 0.053,
            steps_per_rev: 1000,
            max_steps_per_s: 1000,
            mass: 0.15,
            height: 0.05,
            wheel_friction: 0.8,
            contact_friction: 0.3,
            bumper: Bumper::Round,
        }
    }
}

impl RobotModel {
    /// Largest wheel angular speed, rad/s.
    pub fn max_wheel_rad_s(&self) -> f64 {
        self.max_steps_per_s as f64 / self.steps_per_rev as f64 * std::f64::consts::TAU
    }
    /// Radius of the disc about the axle centre that holds the body and the bumper.
    pub fn footprint_radius(&self) -> f64 {
        match &self.bumper {
            Bumper::Round => self.body_radius,
            Bumper::Flat { width, offset, .. } => self.body_radius.max(offset.hypot(width / 2.0)),
        }
    }
    pub fn diff_drive(&self) -> mechanics::kinematics::DiffDrive {
        mechanics::kinematics::DiffDrive {
            wheel_radius: self.wheel_radius,
            axle_length: self.axle_length,
            max_wheel_rad_s: self.max_wheel_rad_s(),
        }
    }
}

/// An object outline in its own frame (centred on its centre of mass by the loader).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    Rectangle {
        width: f64,
        height: f64,
    },
    /// Regular polygon of circumradius `radius` (an octagon: `sides = 8`).
    RegularPolygon {
        sides: u32,
        radius: f64,
    },
    /// Ellipse of semi-axes `a` (along the object's x) and `b`.
    Ellipse {
        a: f64,
        b: f64,
    },
    Circle {
        radius: f64,
    },
    /// Non-convex flower: radius between `inner` and `outer`, `petals` lobes.
    Flower {
        petals: u32,
        outer: f64,
        inner: f64,
    },
    /// Any simple polygon, vertices in the object's frame.
    Polygon {
        points: Vec<P2>,
    },
}

impl Shape {
    /// The outline as a CCW polygon centred on its area centroid.
    pub fn outline(&self) -> Vec<P2> {
        let raw = match self {
            Shape::Rectangle { width, height } => shapes::rectangle(*width, *height),
            Shape::RegularPolygon { sides, radius } => shapes::regular_polygon(*sides, *radius),
            Shape::Ellipse { a, b } => shapes::ellipse(*a, *b, 64),
            Shape::Circle { radius } => shapes::regular_polygon(48, *radius),
            Shape::Flower { petals, outer, inner } => shapes::flower(*petals, *outer, *inner, 120),
            Shape::Polygon { points } => points.clone(),
        };
        shapes::centred_ccw(raw)
    }
}

/// A movable object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    #[serde(default)]
    pub name: String,
    pub shape: Shape,
    /// [x, y, θ] of the centre of mass.
    pub pose: [f64; 3],
    pub mass: f64,
    /// Coulomb friction against the floor.
    pub floor_friction: f64,
    /// Friction against robots and other objects.
    #[serde(default = "default_contact_friction")]
    pub contact_friction: f64,
    #[serde(default = "default_object_height")]
    pub height: f64,
    /// How the plant models the floor under the object.
    #[serde(default)]
    pub support: Support,
}

/// The plant's model of an object's floor friction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Support {
    /// A hidden square foot in rapier's contact solver: isotropic μ m g and a largest
    /// torque μ m g c, but force and torque limited independently (a cylinder-shaped
    /// limit surface), so a push off the centre slides the object without turning it
    /// until the torque alone exceeds μ m g c.
    #[default]
    Foot,
    /// Coulomb friction distributed over the footprint: 64 support points of uniform
    /// pressure, each with its own bounded friction force against its own slip, so that
    /// force and torque are coupled as on a real floor (thesis §2.1, the limit surface).
    Distributed,
}

fn default_contact_friction() -> f64 {
    0.3
}
fn default_object_height() -> f64 {
    0.05
}

/// A goal: [x, y] or [x, y, θ].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Goal {
    pub x: f64,
    pub y: f64,
    pub theta: Option<f64>,
}

/// One robot, resolved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RobotSpec {
    pub id: u32,
    pub pose: [f64; 3],
    pub goal: Option<Goal>,
}

/// The task of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum TaskSpec {
    /// Every robot drives to its own goal.
    Goto {
        #[serde(default = "default_tolerance")]
        tolerance_m: f64,
        #[serde(default = "default_heading_tolerance")]
        heading_tolerance_rad: f64,
    },
    /// Swarm pushing (thesis ch. 4): the robots cover a density that the potential field
    /// steers round the object, pushing it through `targets`.
    Swarm {
        /// Object target points, in order.
        targets: Vec<[f64; 2]>,
        /// A target is reached when the object's centre is this close, m.
        #[serde(default = "default_swarm_tolerance")]
        tolerance_m: f64,
        sigma_x: f64,
        sigma_y: f64,
        /// Time step of p_goal = p̄ + u_swarm dt (4.4), s.
        #[serde(default = "default_swarm_dt")]
        dt_s: f64,
        /// Who computes the swarm mean: the coordinator, or every agent by consensus.
        #[serde(default)]
        mean: MeanSource,
        /// Index of the pushed object.
        #[serde(default)]
        object: u32,
        /// Gain of u = k (C_V − p), 1/s.
        #[serde(default = "default_coverage_gain")]
        gain: f64,
        /// Also apply the potential field to each robot, not only to the swarm's mean: a
        /// robot in the repulsive sector (in front of or beside the object, γ_i < γ_lim)
        /// goes round the object by the field instead of following its centroid. Not in
        /// the thesis; off by default.
        #[serde(default)]
        robot_field: bool,
        /// With `robot_field`: the density is steered by the mean of the robots that
        /// cover it (those not going round), not of all robots; with `mean =
        /// "consensus"` the agents estimate it by a weighted average consensus. Not in
        /// the thesis; off by default.
        #[serde(default)]
        covering_mean: bool,
        /// For the metric δ = T / (l / s) of thesis §4.3.2: the path length l, m ...
        delta_path_m: Option<f64>,
        /// ... and the object size s, m.
        delta_object_size_m: Option<f64>,
        /// The run fails early, as stalled, when the object has moved less than 1 cm for
        /// this long, s, counted from the start too (an object the swarm cannot move, or
        /// one pinned against a wall, would otherwise run to the time limit). Off when
        /// absent.
        stall_s: Option<f64>,
    },
    /// Single-robot pushing (thesis ch. 2): robot `robot` moves object `object` to
    /// `target` [x, y, θ] by pushing, planning around the obstacles.
    Push {
        #[serde(default)]
        robot: u32,
        #[serde(default)]
        object: u32,
        target: [f64; 3],
        /// The run succeeds when the behaviour has executed its plan and the object is
        /// this close to the target, m and rad.
        #[serde(default = "default_push_tolerance")]
        tolerance_m: f64,
        #[serde(default = "default_push_heading_tolerance")]
        heading_tolerance_rad: f64,
    },
}

fn default_push_tolerance() -> f64 {
    0.05
}
fn default_push_heading_tolerance() -> f64 {
    0.15
}

/// Who estimates the swarm mean p̄.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MeanSource {
    #[default]
    Coordinator,
    Consensus,
}

fn default_swarm_tolerance() -> f64 {
    0.1
}
fn default_swarm_dt() -> f64 {
    0.1
}
fn default_coverage_gain() -> f64 {
    1.0
}

fn default_tolerance() -> f64 {
    0.02
}
fn default_heading_tolerance() -> f64 {
    0.1
}

/// Parameters of the `goto` behaviour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GotoParams {
    /// Proportional gain of u = k (goal − p_B), 1/s.
    pub gain: f64,
    /// Distance b of the controlled point ahead of the axle, m.
    pub lookahead_m: f64,
    /// Gain of the final turn to the goal heading, 1/s.
    pub turn_gain: f64,
    /// Fraction of the robot's top speed the behaviour may use.
    pub speed_fraction: f64,
}

impl Default for GotoParams {
    fn default() -> Self {
        Self { gain: 2.0, lookahead_m: 0.02, turn_gain: 3.0, speed_fraction: 1.0 }
    }
}

/// Parameters of the single-robot pushing behaviour (thesis ch. 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PushParams {
    /// Robot speed while pushing, m/s.
    pub push_speed: f64,
    /// Robot speed while positioning, m/s.
    pub travel_speed: f64,
    /// Robot speed of the final approach to contact, m/s.
    pub approach_speed: f64,
    /// Stand-off for the approach, m: positioning routes the robot to this distance plus
    /// 4 cm behind the pushing pose (less near a wall) and turns it there to face the
    /// side; the approach drives the rest straight.
    pub safe_distance_m: f64,
    /// Floor friction the controller and planner assume (None: the object's own); the
    /// plant may differ by `noise.friction_mismatch`.
    pub model_floor_friction: Option<f64>,
    /// Bumper–object friction the controller assumes (None: the object's contact friction).
    pub model_contact_friction: Option<f64>,
    /// The planner and the MPC use r_lim± times this (≥ 1): pushes planned right at the
    /// stable-pushing limit slide as soon as tracking errs a little (in the plant the
    /// contact holds from 1.26 r_lim on; simulator test `stable_pushing_…`).
    pub limit_margin: f64,
    /// Horizon of the LTV MPC, steps of `time.tick_s`.
    pub mpc_horizon: usize,
    /// Occupancy grid cell, m.
    pub grid_resolution_m: f64,
    /// Extra clearance kept from obstacles by the planner, m.
    pub clearance_margin_m: f64,
    /// Node expansions of the planner's A* (layer 2) before it gives up. 60 left the
    /// N-shaped Environment 2 unplanned from poses a lost contact leaves (ch2-s6 seed 1:
    /// failed with 60 after 15.5 s of planning, planned with 200 in 7.0 s).
    pub planner_expansions: usize,
    /// Preemptive pushes tried when the planner fails, before the task fails.
    pub preemptive_tries: u32,
    /// Re-plans from where the object ended when it missed the target by more than the
    /// task's tolerance (0 = execute the plan once, as the thesis does).
    pub corrections: u32,
    /// Gain α of the robot's pose filter (agent::pose_filter): the estimate moves this
    /// fraction of the way from the odometry prediction to the motion capture each tick
    /// (1 = use the measurement as it is).
    pub pose_filter_gain: f64,
}

impl Default for PushParams {
    fn default() -> Self {
        Self {
            push_speed: 0.03,
            travel_speed: 0.06,
            approach_speed: 0.02,
            safe_distance_m: 0.06,
            model_floor_friction: None,
            model_contact_friction: None,
            limit_margin: 1.3,
            mpc_horizon: 15,
            grid_resolution_m: 0.02,
            clearance_margin_m: 0.01,
            planner_expansions: 200,
            preemptive_tries: 8,
            corrections: 0,
            pose_filter_gain: 0.25,
        }
    }
}

/// Controller parameters, per behaviour.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSpec {
    pub goto: GotoParams,
    pub push: PushParams,
}

/// Measurement noise and latency of the motion-capture stand-in.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseSpec {
    /// Standard deviation of position noise, m.
    pub pose_std_m: f64,
    /// Standard deviation of heading noise, rad.
    pub pose_std_rad: f64,
    /// Frames are published this many ticks late.
    pub latency_ticks: u32,
    /// The plant's floor friction of every object is its nominal value times
    /// (1 + u), u drawn uniformly from [−m, m] with the run's seed: the controller's
    /// model is off by up to this fraction.
    pub friction_mismatch: f64,
}

/// A resolved scenario: every robot placed, every default filled in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub seed: u64,
    pub time: TimeSpec,
    pub arena: Arena,
    pub obstacles: Vec<Obstacle>,
    pub robot_model: RobotModel,
    pub robots: Vec<RobotSpec>,
    pub objects: Vec<ObjectSpec>,
    pub task: TaskSpec,
    pub controller: ControllerSpec,
    pub noise: NoiseSpec,
}

// ---------------------------------------------------------------- raw file

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    seed: u64,
    time: Option<Spanned<TimeSpec>>,
    arena: Spanned<Arena>,
    #[serde(default)]
    obstacles: Vec<Spanned<Obstacle>>,
    robot_model: Option<Spanned<RobotModel>>,
    #[serde(default)]
    robots: Vec<Spanned<RawRobot>>,
    #[serde(default)]
    swarm: Option<Spanned<RawSwarm>>,
    #[serde(default)]
    objects: Vec<Spanned<ObjectSpec>>,
    task: Spanned<TaskSpec>,
    controller: Option<Spanned<ControllerSpec>>,
    noise: Option<Spanned<NoiseSpec>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    /// [x, y] or [x, y, θ].
    pose: Vec<f64>,
    #[serde(default)]
    goal: Option<Vec<f64>>,
}

/// Robots at seeded random, non-overlapping positions in a region.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSwarm {
    count: u32,
    /// [x_min, x_max, y_min, y_max].
    region: [f64; 4],
    /// Smallest distance between robot centres; default 2.5 body radii.
    min_spacing_m: Option<f64>,
}

struct Ctx<'a> {
    file: &'a str,
    src: &'a str,
}

impl Ctx<'_> {
    fn line(&self, offset: usize) -> usize {
        self.src[..offset.min(self.src.len())].bytes().filter(|&b| b == b'\n').count() + 1
    }
    fn err<T>(
        &self,
        span: Option<std::ops::Range<usize>>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Result<T, ScenarioError> {
        Err(ScenarioError {
            file: self.file.to_string(),
            line: span.map(|s| self.line(s.start)),
            field: field.into(),
            message: message.into(),
        })
    }
    /// Where serde reports "unknown field `x`" against a whole table (it does for the
    /// `mode`-tagged task), the start of the line in that table that sets `x`.
    fn unknown_key_offset(&self, span_start: usize, message: &str) -> Option<usize> {
        let name = message.split("unknown field `").nth(1)?.split('`').next()?;
        let mut offset = self.src[..span_start.min(self.src.len())].rfind('\n').map_or(0, |i| i + 1);
        for (k, line) in self.src[offset..].split_inclusive('\n').enumerate() {
            let t = line.trim();
            if k > 0 && t.starts_with('[') {
                return None;
            }
            if t.contains('=') && t.split('=').next().map(str::trim) == Some(name) {
                return Some(offset);
            }
            offset += line.len();
        }
        None
    }
    /// The dotted key of the line at `offset`: the nearest `[table]` header and the key.
    fn key_at(&self, offset: usize) -> String {
        let before = &self.src[..offset.min(self.src.len())];
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let line = self.src[line_start..].lines().next().unwrap_or("");
        let header = |l: &str| {
            let l = l.split('#').next().unwrap_or("").trim();
            l.starts_with('[').then(|| l.trim_matches(|c| c == '[' || c == ']').trim().to_string())
        };
        if let Some(t) = header(line) {
            return t; // the error is about this table as a whole
        }
        let key = line.split('=').next().unwrap_or("").trim().to_string();
        let table = before[..line_start].lines().rev().find_map(header);
        match (table, key.is_empty()) {
            (Some(t), false) => format!("{t}.{key}"),
            (Some(t), true) => t,
            (None, false) => key,
            (None, true) => "(top level)".into(),
        }
    }
}

/// Loads, resolves and checks a scenario file.
pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
    load_with_seed(path, None)
}

/// [`load`], with the file's seed replaced (random placements follow the seed).
pub fn load_with_seed(path: &Path, seed: Option<u64>) -> Result<Scenario, ScenarioError> {
    let file = path.display().to_string();
    let src = std::fs::read_to_string(path).map_err(|e| ScenarioError {
        file: file.clone(),
        line: None,
        field: "(file)".into(),
        message: format!("cannot read: {e}"),
    })?;
    parse_with_seed(&file, &src, seed)
}

/// Parses, resolves and checks scenario text; `file` names it in errors.
pub fn parse(file: &str, src: &str) -> Result<Scenario, ScenarioError> {
    parse_with_seed(file, src, None)
}

/// [`parse`], with the file's seed replaced.
pub fn parse_with_seed(file: &str, src: &str, seed: Option<u64>) -> Result<Scenario, ScenarioError> {
    let cx = Ctx { file, src };
    let mut raw: RawScenario = match toml::from_str(src) {
        Ok(r) => r,
        Err(e) => {
            let span = e.span().map(|s| cx.unknown_key_offset(s.start, e.message()).map_or(s, |o| o..o));
            let field = span.clone().map_or("(file)".into(), |s| cx.key_at(s.start));
            return cx.err(span, field, e.message().trim().to_string());
        }
    };
    if let Some(seed) = seed {
        raw.seed = seed;
    }
    resolve(&cx, raw)
}

fn positive(cx: &Ctx, span: &std::ops::Range<usize>, field: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        cx.err(Some(span.clone()), field, format!("must be a positive number, got {v}"))
    }
}

fn non_negative(cx: &Ctx, span: &std::ops::Range<usize>, field: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        cx.err(Some(span.clone()), field, format!("must be zero or positive, got {v}"))
    }
}

fn pose3(cx: &Ctx, span: &std::ops::Range<usize>, field: &str, v: &[f64]) -> Result<[f64; 3], ScenarioError> {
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
fn split<T: Default>(t: Option<Spanned<T>>) -> (std::ops::Range<usize>, T) {
    match t {
        Some(t) => (t.span(), t.into_inner()),
        None => (0..0, T::default()),
    }
}

fn resolve(cx: &Ctx, raw: RawScenario) -> Result<Scenario, ScenarioError> {
    // Timing.
    let (ts, time) = split(raw.time);
    positive(cx, &ts, "time.tick_s", time.tick_s)?;
    positive(cx, &ts, "time.limit_s", time.limit_s)?;
    positive(cx, &ts, "time.lockstep_timeout_s", time.lockstep_timeout_s)?;
    positive(cx, &ts, "time.watchdog_s", time.watchdog_s)?;
    if !(0.001..=0.005).contains(&time.physics_dt_s) {
        return cx.err(
            Some(ts),
            "time.physics_dt_s",
            format!("must be between 0.001 and 0.005 s, got {}", time.physics_dt_s),
        );
    }
    let ratio = time.tick_s / time.physics_dt_s;
    if (ratio - ratio.round()).abs() > 1e-6 {
        return cx.err(
            Some(ts),
            "time.tick_s",
            format!("must be a whole number of physics steps ({} / {} = {ratio})", time.tick_s, time.physics_dt_s),
        );
    }

    // Arena.
    let asp = raw.arena.span();
    let arena = raw.arena.into_inner();
    let increasing = |r: [f64; 2]| r[0].partial_cmp(&r[1]) == Some(std::cmp::Ordering::Less);
    if !increasing(arena.x) || !increasing(arena.y) || arena.x.iter().chain(&arena.y).any(|v| !v.is_finite()) {
        return cx.err(
            Some(asp),
            "arena",
            format!("x and y must be [min, max] with min < max, got x = {:?}, y = {:?}", arena.x, arena.y),
        );
    }
    non_negative(cx, &asp, "arena.wall_friction", arena.wall_friction)?;

    // Robot model.
    let (msp, model) = split(raw.robot_model);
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
    let rr = model.footprint_radius();

    // Obstacles.
    let mut obstacles = Vec::new();
    let mut obstacle_spans = Vec::new();
    for (i, o) in raw.obstacles.into_iter().enumerate() {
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

    // Objects.
    let mut objects = Vec::new();
    let mut object_spans = Vec::new();
    for (i, o) in raw.objects.into_iter().enumerate() {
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

    // Robots: explicit ones first, then the seeded swarm.
    let mut robots = Vec::new();
    let mut robot_spans = Vec::new();
    for (i, r) in raw.robots.into_iter().enumerate() {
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
    if let Some(sw) = raw.swarm {
        let sp = sw.span();
        let sw = sw.into_inner();
        let spacing = sw.min_spacing_m.unwrap_or(2.5 * model.body_radius);
        let [x0, x1, y0, y1] = sw.region;
        if !(x0 < x1 && y0 < y1) {
            return cx.err(Some(sp), "swarm.region", "must be [x_min, x_max, y_min, y_max] with min < max");
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(raw.seed);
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

    // Layout: nothing starts inside anything else, everything inside the arena.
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

    // Task and controller.
    let tsp = raw.task.span();
    let task = raw.task.into_inner();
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
            sigma_x,
            sigma_y,
            dt_s,
            object,
            gain,
            robot_field,
            covering_mean,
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
    let (csp, controller) = split(raw.controller);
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
    let (nsp, noise) = split(raw.noise);
    if !(0.0..1.0).contains(&noise.friction_mismatch) {
        return cx.err(Some(nsp), "noise.friction_mismatch", "must be in [0, 1)");
    }
    non_negative(cx, &nsp, "noise.pose_std_m", noise.pose_std_m)?;
    non_negative(cx, &nsp, "noise.pose_std_rad", noise.pose_std_rad)?;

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
    })
}

/// An object's outline placed at its initial pose.
pub fn placed_outline(o: &ObjectSpec) -> Vec<P2> {
    geo::transform(&o.shape.outline(), o.pose[0], o.pose[1], o.pose[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
name = "t"
seed = 3
[arena]
x = [-1.0, 1.0]
y = [-1.0, 1.0]
[task]
mode = "goto"
[[robots]]
pose = [0.0, 0.0, 0.0]
goal = [0.5, 0.5]
[[robots]]
pose = [0.3, 0.0]
goal = [-0.5, 0.5, 1.0]
"#;

    #[test]
    fn a_good_file_resolves_with_defaults() {
        let s = parse("good.toml", GOOD).unwrap();
        assert_eq!(s.robots.len(), 2);
        assert_eq!(s.robots[1].goal.unwrap().theta, Some(1.0));
        assert_eq!(s.robots[0].goal.unwrap().theta, None);
        assert_eq!(s.robot_model.name, "e-puck");
        assert_eq!(s.time.substeps(), 10);
        // JSON round trip (what agents on other hosts receive).
        let back: Scenario = serde_json::from_slice(&serde_json::to_vec(&s).unwrap()).unwrap();
        assert_eq!(back, s);
    }

    fn err(src: &str) -> ScenarioError {
        parse("bad.toml", src).unwrap_err()
    }

    #[test]
    fn type_errors_name_line_and_field() {
        let e = err(&GOOD.replace("y = [-1.0, 1.0]", "y = \"wide\""));
        assert_eq!(e.line, Some(6), "{e}");
        assert_eq!(e.field, "arena.y", "{e}");
        let e = err(&GOOD.replace("seed = 3", "seed = 3\nspeed = 4"));
        assert!(e.message.contains("unknown field `speed`"), "{e}");
        assert_eq!(e.line, Some(4), "{e}");
        // In the task (serde reports the whole [task] table): the key's own line, and
        // the table's name, not the previous header's, comment and all.
        let src =
            GOOD.replace("[task]", "[task]   # what to do").replace("mode = \"goto\"", "mode = \"goto\"\nspeeed = 4");
        let e = err(&src);
        assert!(e.message.contains("unknown field `speeed`"), "{e}");
        assert_eq!((e.line, e.field.as_str()), (Some(9), "task.speeed"), "{e}");
    }

    #[test]
    fn layout_errors_name_the_item() {
        let e = err(&GOOD.replace("pose = [0.3, 0.0]", "pose = [0.05, 0.0]"));
        assert_eq!(e.field, "robots[1].pose");
        assert!(e.message.contains("overlaps robot 0"), "{e}");
        assert_eq!(e.line, Some(12), "the line of the second [[robots]] entry: {e}");
        let e = err(&GOOD.replace("goal = [0.5, 0.5]", "goal = [1.5, 0.5]"));
        assert_eq!(e.field, "robots[0].goal");
        assert!(e.message.contains("outside the arena"), "{e}");
        let obstacle = "[[obstacles]]\nkind = \"circle\"\ncenter = [0.3, 0.05]\nradius = 0.1\n";
        let e = err(&format!("{GOOD}{obstacle}"));
        assert!(e.message.contains("inside obstacle 0"), "{e}");
        let object = "[[objects]]\nshape = { kind = \"rectangle\", width = 0.2, height = 0.2 }\npose = [0.0, 0.05, 0.0]\nmass = 0.5\nfloor_friction = 0.5\n";
        let e = err(&format!("{GOOD}{object}"));
        assert!(e.message.contains("inside object 0"), "{e}");
    }

    #[test]
    fn zero_robots_and_missing_goals_are_errors() {
        let none: String = GOOD.split("[[robots]]").next().unwrap().to_string();
        let e = err(&none);
        assert_eq!(e.field, "robots");
        let e = err(&GOOD.replace("goal = [0.5, 0.5]\n", ""));
        assert_eq!(e.field, "robots[0].goal");
    }

    #[test]
    fn swarm_placement_is_seeded_and_clear() {
        let src = GOOD
            .replace("mode = \"goto\"", "mode = \"goto\"\n[swarm]\ncount = 12\nregion = [-0.9, 0.9, -0.9, 0.9]")
            .replace("[[robots]]", "[[nothing]]");
        // A swarm without goals fails in goto mode: the error names the swarm's robots.
        let src = src.split("[[nothing]]").next().unwrap().to_string();
        let e = err(&src);
        assert_eq!(e.field, "robots[0].goal");
        let too_many = src.replace("count = 12", "count = 5000");
        assert_eq!(err(&too_many).field, "swarm.count");
    }

    #[test]
    fn missing_file_is_a_clear_error() {
        let e = load(Path::new("/nonexistent/x.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/x.toml"));
        assert!(e.message.contains("cannot read"));
    }
}
