//! The resolved scenario's types: what a run is made of, every default filled in. The
//! file's own shape (the same names, a few flat where these nest) is [`super::raw`].

pub use super::controller::*;
use super::faults::FaultsSpec;
use crate::messages::SwarmParams;
use mechanics::geometry as geo;
use mechanics::shapes;
use mechanics::P2;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The longest control tick, s.
pub const MAX_TICK_S: f64 = 1.0;
/// The longest simulated run, s (a day).
pub const MAX_LIMIT_S: f64 = 86_400.0;
/// The longest wall-clock wait (lockstep timeout, watchdog), s.
pub const MAX_WAIT_S: f64 = 3_600.0;
/// The most ticks a run can have: [`MAX_LIMIT_S`] at the shortest tick (1 ms).
pub const MAX_TICKS: u64 = 86_400_000;
/// The most robots in a scenario (the plant steps 1000 robots in about 10 ms).
pub const MAX_ROBOTS: u32 = 1_000;
/// The most objects in a scenario.
pub const MAX_OBJECTS: usize = 100;
/// The most obstacles in a scenario.
pub const MAX_OBSTACLES: usize = 500;
/// The most points of one polygon (an obstacle's or an object's), and the most sides or
/// petals of a regular polygon or a flower.
pub const MAX_POLYGON_POINTS: usize = 256;
/// The most targets of a swarm task (each is in the task message of every tick).
pub const MAX_TARGETS: usize = 500;
/// The largest coordinate or size anywhere in a scenario, m.
pub const MAX_COORD_M: f64 = 1_000.0;
/// The largest value of any other positive or non-negative number of a scenario (a size,
/// a mass, a friction coefficient, a gain, a speed, a noise level), in its SI unit.
pub const MAX_MAGNITUDE: f64 = 1e6;
/// The most cells of the single-robot planner's occupancy grid over the arena (a
/// 2000 × 2000 grid).
pub const MAX_GRID_CELLS: u64 = 4_000_000;

/// Simulation and control timing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TimeSpec {
    /// Control tick: one world frame and one command per robot per tick, s; a whole
    /// number (one or more) of physics steps, at most [`MAX_TICK_S`].
    pub tick_s: f64,
    /// Physics substep inside a tick, s (1–5 ms).
    pub physics_dt_s: f64,
    /// The run fails when the task is not done by this simulated time, s (at most
    /// [`MAX_LIMIT_S`]).
    pub limit_s: f64,
    /// Lockstep: wall-clock time to wait for a missing agent before stepping without it,
    /// s (at most [`MAX_WAIT_S`]).
    pub lockstep_timeout_s: f64,
    /// A robot with no command fresher than this holds still, s (at most [`MAX_WAIT_S`]).
    /// In a lab it is also the grace after the coordinator goes: every robot stops at
    /// once, and the run ends as failed when no summary has come within it.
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

    pub(super) fn overlaps_disc(&self, c: P2, r: f64) -> bool {
        match self {
            Obstacle::Circle { center, radius } => geo::dist(*center, c) < radius + r,
            _ => geo::disc_overlaps_polygon(c, r, &self.outline()),
        }
    }

    pub(super) fn overlaps_polygon(&self, poly: &[P2]) -> bool {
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
    /// Rigid-body dynamics with torque-driven wheels (thesis §2.3.1, the Pioneer 3-DX).
    /// Absent: the wheels follow their commanded speeds up to the tyres' grip (e-puck).
    pub dynamics: Option<Dynamics>,
}

/// A differential drive with dynamics, thesis (2.13) and §2.3.4: torque on each wheel,
/// the floor's force on each tyre bounded by μ_w times that wheel's normal load (from
/// the body's weight and accelerations on three supports: two wheels and a caster).
/// The robot's `mass` is m_r, `wheel_radius` r, `axle_length` 2l.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Dynamics {
    /// m_c: the body without the wheels, kg.
    pub body_mass: f64,
    /// I_r: the robot's moment of inertia about the vertical through its centre of mass,
    /// kg m² (the datasheet's 0.1307 is smaller than m_c d², so it cannot be about the
    /// axle).
    pub inertia: f64,
    /// I_w: a wheel's moment of inertia about its axle, kg m².
    pub wheel_inertia: f64,
    /// d: the centre of mass behind the axle, m.
    pub com_offset: f64,
    /// h: the centre of mass above the floor, m.
    pub com_height: f64,
    /// The caster's contact behind the axle, m.
    pub caster_offset: f64,
    /// The motors' largest torque per wheel, N m.
    pub max_torque: f64,
    /// Gain of the motor controller's wheel-speed loop, used when a command carries
    /// speeds instead of torques (N m per rad/s).
    pub speed_gain: f64,
}

impl Default for Dynamics {
    /// The Pioneer 3-DX of thesis §2.3.4 (m_c, I_r, I_w, d); the caster's offset, the
    /// torque limit and the speed loop's gain are not in the thesis (estimates).
    fn default() -> Self {
        Self {
            body_mass: 16.0,
            inertia: 0.1307,
            wheel_inertia: 0.0051,
            com_offset: 0.15,
            com_height: 0.12,
            caster_offset: 0.2,
            max_torque: 4.0,
            speed_gain: 2.0,
        }
    }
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
            dynamics: None,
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

/// The task of the run, resolved (the file's form is [`super::raw::RawTask`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum TaskSpec {
    /// Every robot drives to its own goal.
    Goto { tolerance_m: f64, heading_tolerance_rad: f64 },
    /// Swarm pushing (thesis ch. 4): the robots cover a density that the potential field
    /// steers round the object, pushing it through `targets`.
    Swarm {
        /// Object target points, in order.
        targets: Vec<[f64; 2]>,
        /// A target is reached when the object's centre is this close, m.
        tolerance_m: f64,
        /// Who computes the swarm mean: the coordinator, or every agent by consensus.
        mean: MeanSource,
        /// Index of the pushed object.
        object: u32,
        /// The density and coverage parameters, as the task message carries them.
        params: SwarmParams,
        /// For the metric δ = T / (l / s) of thesis §4.3.2: the path length l, m ...
        delta_path_m: Option<f64>,
        /// ... and the object size s, m.
        delta_object_size_m: Option<f64>,
        /// The run fails early, as stalled, when the object has moved less than 1 cm for
        /// this long, s, counted from the start too. Off when absent.
        stall_s: Option<f64>,
    },
    /// Single-robot pushing (thesis ch. 2): robot `robot` moves object `object` to
    /// `target` [x, y, θ] by pushing, planning around the obstacles.
    Push {
        robot: u32,
        object: u32,
        target: [f64; 3],
        /// The run succeeds when the behaviour has executed its plan and the object is
        /// this close to the target, m and rad.
        tolerance_m: f64,
        heading_tolerance_rad: f64,
    },
    /// Team pushing (thesis ch. 3): see [`super::team`].
    Team(super::team::TeamSpec),
    /// Trajectory tracking by a robot with dynamics (thesis §2.3.4): see [`super::track`].
    Track(super::track::TrackSpec),
}

/// Who estimates the swarm mean p̄.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MeanSource {
    #[default]
    Coordinator,
    Consensus,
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
    #[serde(default)]
    pub faults: FaultsSpec,
}
