//! The scenario file's own shape (TOML), as serde reads it: source positions kept
//! ([`Spanned`]) so that every check names the line, and every default the file may
//! leave out. [`file_schema`] is its JSON Schema (`pushswarm schema`), which every file
//! under `scenarios/` validates against.

use super::faults::FaultsSpec;
use super::schema::*;
use schemars::JsonSchema;
use serde::Deserialize;
use toml::Spanned;

/// A scenario file.
#[derive(Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "pushswarm scenario file")]
pub struct RawScenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Seeds every random draw of the run (placements, noise, planners).
    #[serde(default)]
    pub seed: u64,
    #[schemars(with = "Option<TimeSpec>")]
    pub time: Option<Spanned<TimeSpec>>,
    #[schemars(with = "Arena")]
    pub arena: Spanned<Arena>,
    #[serde(default)]
    #[schemars(with = "Vec<Obstacle>")]
    pub obstacles: Vec<Spanned<Obstacle>>,
    #[schemars(with = "Option<RobotModel>")]
    pub robot_model: Option<Spanned<RobotModel>>,
    #[serde(default)]
    #[schemars(with = "Vec<RawRobot>")]
    pub robots: Vec<Spanned<RawRobot>>,
    #[serde(default)]
    #[schemars(with = "Option<RawSwarm>")]
    pub swarm: Option<Spanned<RawSwarm>>,
    #[serde(default)]
    #[schemars(with = "Vec<ObjectSpec>")]
    pub objects: Vec<Spanned<ObjectSpec>>,
    #[schemars(with = "RawTask")]
    pub task: Spanned<RawTask>,
    #[schemars(with = "Option<ControllerSpec>")]
    pub controller: Option<Spanned<ControllerSpec>>,
    #[schemars(with = "Option<NoiseSpec>")]
    pub noise: Option<Spanned<NoiseSpec>>,
    #[schemars(with = "Option<FaultsSpec>")]
    pub faults: Option<Spanned<FaultsSpec>>,
}

/// One `[[robots]]` entry.
#[derive(Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawRobot {
    /// [x, y] or [x, y, θ].
    pub pose: Vec<f64>,
    /// [x, y] or [x, y, θ]; a goto task needs one per robot.
    #[serde(default)]
    pub goal: Option<Vec<f64>>,
}

/// `[swarm]`: robots at seeded random, non-overlapping positions in a region.
#[derive(Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawSwarm {
    pub count: u32,
    /// [x_min, x_max, y_min, y_max].
    pub region: [f64; 4],
    /// Smallest distance between robot centres; default 2.5 body radii.
    pub min_spacing_m: Option<f64>,
}

/// The `[task]` table as the file spells it: the swarm's parameters flat beside the
/// rest (resolved into [`TaskSpec`], whose swarm variant nests them in [`SwarmParams`]).
#[derive(Debug, Clone, PartialEq, Deserialize, JsonSchema)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum RawTask {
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
        /// Who computes the swarm mean: the coordinator, or every agent by consensus.
        #[serde(default)]
        mean: MeanSource,
        /// Index of the pushed object.
        #[serde(default)]
        object: u32,
        sigma_x: f64,
        sigma_y: f64,
        /// Time step of p_goal = p̄ + u_swarm dt (4.4), s.
        #[serde(default = "default_swarm_dt")]
        dt_s: f64,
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
    /// Trajectory tracking (thesis §2.3.4): see [`super::track`].
    Track(super::track::TrackSpec),
    /// Team pushing (thesis ch. 3): `robots` robots at contacts on object `object` (polar
    /// angles about its centre, rad; drawn at random by the seed when left out), placed
    /// there by the loader, push it along `trajectory`.
    Team {
        #[serde(default)]
        object: u32,
        robots: u32,
        contacts: Option<Vec<f64>>,
        trajectory: super::team::TrajectorySpec,
        /// The push starts at this time, s.
        #[serde(default = "default_team_start")]
        start_s: f64,
        /// Contact lost after this long off the object, s.
        #[serde(default = "default_team_loss")]
        loss_s: f64,
        /// "rigid" (§3.1, the default) or "force" (§3.2's controller).
        #[serde(default)]
        procedure: super::team::Procedure,
        #[serde(default)]
        gains: super::team::ForceGains,
    },
}

fn default_team_start() -> f64 {
    1.0
}
fn default_team_loss() -> f64 {
    0.5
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
fn default_push_tolerance() -> f64 {
    0.05
}
fn default_push_heading_tolerance() -> f64 {
    0.15
}

impl RawTask {
    /// The resolved task: the swarm's parameters gathered into [`SwarmParams`].
    pub fn resolve(self) -> TaskSpec {
        match self {
            RawTask::Goto { tolerance_m, heading_tolerance_rad } => {
                TaskSpec::Goto { tolerance_m, heading_tolerance_rad }
            }
            RawTask::Swarm {
                targets,
                tolerance_m,
                mean,
                object,
                sigma_x,
                sigma_y,
                dt_s,
                gain,
                robot_field,
                covering_mean,
                delta_path_m,
                delta_object_size_m,
                stall_s,
            } => TaskSpec::Swarm {
                targets,
                tolerance_m,
                mean,
                object,
                params: crate::messages::SwarmParams { sigma_x, sigma_y, dt_s, gain, robot_field, covering_mean },
                delta_path_m,
                delta_object_size_m,
                stall_s,
            },
            RawTask::Team { object, contacts, trajectory, start_s, loss_s, procedure, gains, .. } => {
                TaskSpec::Team(super::team::TeamSpec {
                    object,
                    random_contacts: contacts.is_none(),
                    contacts: contacts.unwrap_or_default(),
                    trajectory,
                    start_s,
                    loss_s,
                    procedure,
                    gains,
                })
            }
            RawTask::Track(t) => TaskSpec::Track(t),
            RawTask::Push { robot, object, target, tolerance_m, heading_tolerance_rad } => {
                TaskSpec::Push { robot, object, target, tolerance_m, heading_tolerance_rad }
            }
        }
    }
}

/// The JSON Schema of a scenario file (its TOML read as JSON).
pub fn file_schema() -> schemars::Schema {
    schemars::schema_for!(RawScenario)
}
