//! Message types on the bus. SI units, angles in radians, world frame x right, y up,
//! θ counter-clockwise. Every message carries the tick `seq` and the simulation (or lab)
//! time `time_s` it refers to; none holds a wall-clock field, so two runs compare byte
//! for byte.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A planar pose.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

impl Pose2 {
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }
}

/// A planar twist in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct Twist2 {
    pub vx: f64,
    pub vy: f64,
    pub omega: f64,
}

/// A robot's consensus broadcast to its Voronoi neighbours (thesis §4.4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Beacon {
    /// Its estimate of the mean of all robot positions [x, y], m.
    pub mean: [f64; 2],
    /// Its neighbour count (for the Metropolis weights).
    pub degree: u32,
    /// With the covering mean: its estimates of the averages over all robots of
    /// w·(x − o_x), w·(y − o_y) and w, where w is a robot's covering weight (1 behind the
    /// object, 0 going round) and o the object's centre in the frame it answered.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covering: Option<[f64; 3]>,
}

impl Beacon {
    /// The estimate as one vector [x̄, ȳ, mean w·(x − o_x), mean w·(y − o_y), w̄] (zeros without the
    /// covering mean), as `swarm::consensus` tracks it.
    pub fn estimate(&self) -> [f64; 5] {
        let c = self.covering.unwrap_or_default();
        [self.mean[0], self.mean[1], c[0], c[1], c[2]]
    }
}

/// The phases of single-robot pushing: the supervision FSM of thesis §2.5 (Fig. 2.24b,
/// Algorithm 4), plus the two ends of a task. On the wire as snake_case strings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// S1: waiting for a target.
    Idle,
    /// S2: computing the plan (synchronous: one step).
    Planning,
    /// S3: driving to a safe pose facing the next pushing side, the object an obstacle.
    Positioning,
    /// S4: closing in to contact.
    Approach,
    /// S5: pushing along the planned path under the pushing constraint.
    Pushing,
    /// S6: backing away from the object before a side change (or at the end).
    BackOff,
    /// The plan is executed.
    Done,
    /// The behaviour gave up (planner failure after the preemptive pushes, no room or
    /// no route to a side); the reason travels beside it.
    Failed,
}

impl Phase {
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Idle => "idle",
            Phase::Planning => "planning",
            Phase::Positioning => "positioning",
            Phase::Approach => "approach",
            Phase::Pushing => "pushing",
            Phase::BackOff => "back_off",
            Phase::Done => "done",
            Phase::Failed => "failed",
        }
    }
}

/// The behaviour an agent runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Behaviour {
    Idle,
    Goto,
    Coverage,
    Solo,
    Team,
    Track,
}

/// The state of an agent's behaviour. On the wire as snake_case strings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum AgentState {
    /// No task, or holding still.
    Idle,
    /// The task is over.
    Done,
    /// A push task for another robot.
    NotThePusher,
    /// The frame does not hold this robot.
    NotInFrame,
    /// A goto task without a goal for this robot.
    NoGoal,
    /// A swarm task whose object is not in the frame.
    NoObject,
    /// Goto: driving to the goal point.
    Driving,
    /// Goto: turning to the goal heading.
    Turning,
    /// Goto: at the goal.
    Arrived,
    /// Coverage: following the Voronoi cell's centroid.
    Covering,
    /// Coverage: going round the object (the per-robot field).
    GoingRound,
    /// Coverage: outside the arena (no cell).
    Outside,
    /// Team pushing: at its contact, waiting for the push to start.
    Holding,
    /// Team pushing: following its attachment point's path.
    Tracking,
    /// Single-robot pushing, by supervisor phase (idle and done are shared above).
    Planning,
    Positioning,
    Approach,
    Pushing,
    BackOff,
    Failed,
}

impl From<Phase> for AgentState {
    fn from(p: Phase) -> Self {
        match p {
            Phase::Idle => AgentState::Idle,
            Phase::Planning => AgentState::Planning,
            Phase::Positioning => AgentState::Positioning,
            Phase::Approach => AgentState::Approach,
            Phase::Pushing => AgentState::Pushing,
            Phase::BackOff => AgentState::BackOff,
            Phase::Done => AgentState::Done,
            Phase::Failed => AgentState::Failed,
        }
    }
}

/// How far ahead of the newest tick a role has seen a message's `seq` may be before it
/// is "far in the future" and rejected (no process of the run sends such a tick).
pub const MAX_SEQ_AHEAD: u64 = 100;

/// The longest failure reason carried on the wire, bytes.
pub const MAX_REASON_BYTES: usize = 256;

/// One robot in a world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RobotState {
    pub id: u32,
    pub pose: Pose2,
    pub twist: Twist2,
    /// What the robot broadcast with its previous command, relayed like a radio
    /// beacon; absent if none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beacon: Option<Beacon>,
    /// The phase its behaviour reported with its previous command, relayed so that the
    /// coordinator judges completion from the frame, in step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase: Option<Phase>,
    /// With phase `failed`: why, relayed likewise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
    /// Its wheels' slip, from a plant that models wheel dynamics (absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wheels: Option<WheelSlip>,
    /// Its battery's voltage as its last sensor packet read it, V (the bridge, in a
    /// lab; absent from the simulator and for links that do not read it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub battery_v: Option<f64>,
}

/// Each driven wheel's slip, [left, right] (thesis Figs. 2.12–2.13), m/s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
pub struct WheelSlip {
    /// The rim's speed minus the axle's speed along the heading at that wheel.
    pub longitudinal: [f64; 2],
    /// The tyre's contact velocity across the heading.
    pub lateral: [f64; 2],
}

impl RobotState {
    /// Robot `id` standing at `pose`, with nothing to relay.
    pub fn at(id: u32, pose: Pose2) -> Self {
        Self {
            id,
            pose,
            twist: Twist2::default(),
            beacon: None,
            phase: None,
            failure: None,
            wheels: None,
            battery_v: None,
        }
    }
}

/// One movable object in a world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ObjectState {
    pub id: u32,
    pub pose: Pose2,
    pub twist: Twist2,
}

impl ObjectState {
    /// Object `id` at rest at `pose`.
    pub fn at(id: u32, pose: Pose2) -> Self {
        Self { id, pose, twist: Twist2::default() }
    }
}

/// Every body's pose and velocity at tick `seq`, like one motion-capture frame.
/// Key: `pushswarm/<run>/frame`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct WorldFrame {
    pub seq: u64,
    pub time_s: f64,
    /// Lockstep: the version of the coordinator's task in force at this tick; agents
    /// answer the frame under exactly that task. 0 in real-time mode.
    pub task_version: u64,
    pub robots: Vec<RobotState>,
    pub objects: Vec<ObjectState>,
    /// Each robot's force on each object it touched over the last tick (the simulator's
    /// measurement, for thesis (3.3)'s E; a lab has no such sensor and sends none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub contacts: Vec<ContactForce>,
    /// Lockstep: the coordinator's density of this tick, relayed from its acknowledgement
    /// ([`TickAck::density`]), so that an agent has every input of the tick in one message.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<Density>,
}

/// A robot's force on an object over one tick, world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ContactForce {
    pub robot: u32,
    pub object: u32,
    /// N.
    pub force: [f64; 2],
    /// Where it acts (the contact points weighted by their normal impulses), m.
    pub point: [f64; 2],
}

impl WorldFrame {
    pub fn robot(&self, id: u32) -> Option<&RobotState> {
        // Frames list robots in id order, so the index is usually the id.
        match self.robots.get(id as usize) {
            Some(r) if r.id == id => Some(r),
            _ => self.robots.iter().find(|r| r.id == id),
        }
    }
}

/// Wheel angular speeds for one robot, answering frame `seq`.
/// Key: `pushswarm/<run>/robot/<id>/cmd`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct WheelCommand {
    pub seq: u64,
    pub time_s: f64,
    pub robot: u32,
    /// Left wheel angular speed, rad/s (positive drives the robot forward).
    pub left_rad_s: f64,
    /// Right wheel angular speed, rad/s.
    pub right_rad_s: f64,
    /// Wheel torques [left, right], N m, for a robot with dynamics
    /// ([`crate::scenario::Dynamics`]): when present they drive the wheels and the speeds
    /// are ignored.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_nm: Option<[f64; 2]>,
    /// A broadcast for the neighbours, relayed in the next frame (see [`RobotState`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beacon: Option<Beacon>,
    /// The behaviour's phase, relayed in the next frame (see [`RobotState`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase: Option<Phase>,
    /// With phase `failed`: why (at most [`MAX_REASON_BYTES`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

/// A goal for one robot in a `goto` task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RobotGoal {
    pub robot: u32,
    pub x: f64,
    pub y: f64,
    /// Heading to turn to once at the goal point; `None` leaves the heading free.
    pub theta: Option<f64>,
}

/// The swarm's density and coverage parameters (thesis §4.2): declared once, for the
/// scenario's `[task]` (where the file lists them flat), the task message and the
/// agent's coverage step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SwarmParams {
    /// σ_x and σ_y of the task density (4.2), m; σ_x lies along the direction law.
    pub sigma_x: f64,
    pub sigma_y: f64,
    /// Time step of p_goal = p̄ + u_swarm dt (4.4), s.
    pub dt_s: f64,
    /// Gain of u = k (C_V − p), 1/s.
    pub gain: f64,
    /// Robots in the object's repulsive sector go round it (the scenario's
    /// `task.robot_field`).
    pub robot_field: bool,
    /// The density follows the mean of the robots covering it, not of all robots (the
    /// scenario's `task.covering_mean`).
    pub covering_mean: bool,
}

/// What the robots are asked to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum TaskKind {
    /// Hold still.
    Idle,
    /// Drive each robot to its goal (position within `tolerance_m`, heading within
    /// `heading_tolerance_rad` when a heading is given).
    Goto { goals: Vec<RobotGoal>, tolerance_m: f64, heading_tolerance_rad: f64 },
    /// Swarm pushing (thesis ch. 4): every robot does Voronoi coverage of the density;
    /// the object goes through `targets` in order.
    Swarm {
        object: u32,
        targets: Vec<[f64; 2]>,
        /// Index of the target being pushed to.
        active: usize,
        tolerance_m: f64,
        /// Enclosing radius of the object, for the potential field.
        r_man: f64,
        /// Agents estimate the swarm mean by consensus and make their own density.
        consensus: bool,
        params: SwarmParams,
    },
    /// Single-robot pushing (thesis ch. 2): robot `robot` plans, positions, approaches,
    /// pushes and changes sides until object `object` is at `target` [x, y, θ], within
    /// `tolerance_m` and `heading_tolerance_rad`.
    Push { robot: u32, object: u32, target: [f64; 3], tolerance_m: f64, heading_tolerance_rad: f64 },
    /// Team pushing (thesis ch. 3): each robot at its contact moves object `object` along
    /// `trajectory` from pose `start` (world), the push starting at `start_s`.
    Team {
        object: u32,
        start: [f64; 3],
        trajectory: crate::scenario::TrajectorySpec,
        start_s: f64,
        contacts: Vec<TeamContact>,
        #[serde(default)]
        procedure: crate::scenario::Procedure,
        #[serde(default)]
        gains: crate::scenario::ForceGains,
    },
    /// Trajectory tracking (thesis §2.3.4): robot `robot` follows `track`'s path from
    /// pose `start` (world).
    Track { robot: u32, start: [f64; 3], track: crate::scenario::TrackSpec },
    /// The run is over: stop.
    Done,
}

/// A robot's contact in a team task, in the object's frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TeamContact {
    pub robot: u32,
    /// Polar angle about the centre of mass, rad.
    pub angle: f64,
    pub point: [f64; 2],
    /// Inward unit normal.
    pub normal: [f64; 2],
}

/// One robot's part in a team task: its contact, under task `version` (published with
/// each team task, for the robot and for observers; the task itself carries every
/// contact, since each agent solves the whole force distribution). Key:
/// `pushswarm/<run>/assign/<robot>`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Assignment {
    /// The task's seq and version this assignment belongs to.
    pub seq: u64,
    pub time_s: f64,
    pub version: u64,
    pub robot: u32,
    pub contact: TeamContact,
}

impl Task {
    /// The assignments a team task makes, one per robot (none for other tasks).
    pub fn assignments(&self) -> Vec<Assignment> {
        match &self.kind {
            TaskKind::Team { contacts, .. } => contacts
                .iter()
                .map(|c| Assignment {
                    seq: self.seq,
                    time_s: self.time_s,
                    version: self.version,
                    robot: c.robot,
                    contact: *c,
                })
                .collect(),
            _ => Vec::new(),
        }
    }
}

/// The coordinator's task: computed from frame `seq - 1`, valid from tick `seq` on.
/// Published when it changes (a new `version`) and once a second as a heartbeat.
/// Key: `pushswarm/<run>/task`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Task {
    pub seq: u64,
    pub time_s: f64,
    /// Increases by one each time the task changes; starts at 1.
    pub version: u64,
    pub kind: TaskKind,
}

/// The coordinator has processed frame `seq - 1`; tick `seq` runs under task
/// `task_version`. The simulator's lockstep waits for it. Key: `pushswarm/<run>/tick`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TickAck {
    pub seq: u64,
    pub time_s: f64,
    pub task_version: u64,
    /// The density of tick `seq` (a swarm task with the coordinator's mean), which the
    /// simulator relays in frame `seq` ([`WorldFrame::density`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<Density>,
}

/// What an agent that joins late needs (a restarted agent, one on a host that came up
/// late): the task in force and the newest density, as the coordinator last published
/// them. Served by the coordinator's queryable `pushswarm/<run>/state`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TaskState {
    pub task: Task,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<Density>,
}

/// The task density of tick `seq`, thesis (4.2)–(4.4): computed by the coordinator
/// from frame `seq − 1`. Key: `pushswarm/<run>/density`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Density {
    pub seq: u64,
    pub time_s: f64,
    /// p_goal.
    pub center: [f64; 2],
    pub sigma_x: f64,
    pub sigma_y: f64,
    /// Θ: σ_x lies along this angle.
    pub theta: f64,
    /// The swarm mean p̄ it was made from.
    pub mean: [f64; 2],
}

/// An object target pose with its tolerance. Key: `pushswarm/<run>/targets`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Target {
    pub object: u32,
    pub pose: Pose2,
    pub tolerance_m: f64,
    /// Orientation tolerance; `None` when the heading does not matter.
    pub tolerance_rad: Option<f64>,
}

/// The list of targets and which one is active.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Targets {
    pub seq: u64,
    pub time_s: f64,
    pub targets: Vec<Target>,
    /// Index of the active target; equal to `targets.len()` when all are reached.
    pub active: usize,
}

/// An agent's report of itself for frame `seq`. Key: `pushswarm/<run>/robot/<id>/status`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct AgentStatus {
    pub seq: u64,
    pub time_s: f64,
    pub robot: u32,
    /// Behaviour running.
    pub behaviour: Behaviour,
    /// State of the behaviour's state machine.
    pub state: AgentState,
    /// What the behaviour is doing or why it failed, in words.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
    /// Distance to the behaviour's goal, metres, when it has one.
    pub goal_distance_m: Option<f64>,
    /// Messages this agent rejected so far (bad payloads, messages that do not fit the run).
    pub rejected_messages: u64,
    /// The same by reason.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub rejected_by_reason: crate::Rejections,
    /// Figures of a pushing behaviour, when it has them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub report: Option<crate::PushReport>,
}
