//! The `solo` behaviour (thesis ch. 2): one robot moves an object to a target pose by
//! itself. It plans (RRT* + A* over pushes, [`planner`]), then runs the supervision FSM
//! ([`crate::supervisor`], §2.5): position at a safe distance from the side to push, approach
//! to contact, push along each planned path under the LTV MPC with the pushing
//! constraint ([`control::ltv_mpc`], §2.4.7), back off and change sides, and recover
//! from planner failures with preemptive random-curvature pushes and from a lost
//! contact by re-planning.

//!
//! Along its seams: [`planning`] (S2 and its recovery), [`phases`] (the FSM's phases,
//! their transitions decided by [`crate::supervisor::transition`]), [`motion`] (turns and
//! MPC tracking within a phase).

mod motion;
mod phases;
mod planning;

use crate::pose_filter::PoseFilter;
use crate::quantize;
use crate::supervisor::{Phase, Plan, Segment};
use control::ltv_mpc::{DiscObstacle, LtvMpc, MpcParams};
use control::reference::Trajectory;
use mechanics::geometry as geo;
use mechanics::kinematics::DiffDrive;
use mechanics::stable_push::LimitSurface;
use mechanics::timing::Stopwatch;
use mechanics::P2;
use planner::cubic::Pose;
use planner::grid::OccupancyGrid;
use planner::push_plan::Pusher;
use planner::PlanError;
use protocol::scenario::{Bumper, PushParams, Scenario};
use protocol::{PushReport, WorldFrame};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Length of a preemptive push, m.
const PREEMPTIVE_LENGTH_M: f64 = 0.15;
/// Spacing of the waypoints Γ handed from RRT* to the A* layer, m.
const WAYPOINT_SPACING_M: f64 = 0.1;
/// A push whose robot ends farther than this from its path's end did not happen as
/// planned, m.
const SHORT_OF_END_M: f64 = 0.03;
/// The contact counts as lost when the object is this far from where the robot's pose
/// says it should be, for `LOST_TICKS` ticks in a row.
const LOST_DISTANCE_M: f64 = 0.03;
const LOST_ANGLE_RAD: f64 = 0.35;
const LOST_TICKS: u32 = 10;

/// What the robot is doing within a phase.
#[derive(Clone, Debug)]
enum Motion {
    /// Turn in place to a heading.
    Turn(f64),
    /// Follow a trajectory with the MPC (time along it in `t`).
    Track {
        traj: Trajectory,
        t: f64,
    },
    Hold,
}

/// The contact-force constraint's constants (§2.4.6): the bumper, the object's limit
/// surface and the contact's friction.
struct ForcePush {
    width: f64,
    ls: LimitSurface,
    mu: f64,
}

pub struct SoloOutput {
    pub wheels: (f64, f64),
    pub phase: Phase,
    /// Distance of the object from its target, m.
    pub distance: Option<f64>,
}

pub struct Solo {
    robot: u32,
    object: u32,
    p: PushParams,
    drive: DiffDrive,
    steps_per_rev: u32,
    dt: f64,
    body_radius: f64,
    /// Radius about the axle centre that holds the body and the flat bumper.
    footprint_radius: f64,
    circumradius: f64,
    pusher: Pusher,
    grid: OccupancyGrid,
    cells: Vec<P2>,
    mpc: LtvMpc,
    rng: ChaCha8Rng,
    phase: Phase,
    plan: Plan,
    current: Option<Segment>,
    motion: Motion,
    /// A route waiting for the turn in place that precedes it.
    pre_turn: Option<(f64, Trajectory)>,
    /// Velocities commanded at the previous step (the MPC's velocity state).
    cmd: (f64, f64),
    /// The robot's pose estimate from the noisy motion capture and `cmd`.
    pose: PoseFilter,
    target: Option<[f64; 3]>,
    tolerance: (f64, f64),
    corrections_left: u32,
    lost: u32,
    obstacles: Vec<DiscObstacle>,
    /// With `controller.push.contact = "forces"`: what (2.53) is built from.
    forces: Option<ForcePush>,
    solve_ms: Vec<f64>,
    stopwatch: Stopwatch,
    pub report: PushReport,
    /// Why it failed, or what it is doing, for the status message.
    pub detail: String,
}

impl Solo {
    /// The behaviour of robot `robot` pushing object `object` of the scenario.
    /// Planning and MPC solve times go through `stopwatch` (0 when it is off).
    pub fn new(
        robot: u32,
        object: u32,
        sc: &Scenario,
        tolerance: (f64, f64),
        stopwatch: Stopwatch,
    ) -> Result<Self, String> {
        let o = sc.objects.get(object as usize).ok_or_else(|| format!("no object {object}"))?;
        let Bumper::Flat { width, offset, .. } = sc.robot_model.bumper else {
            return Err("single-robot pushing needs a flat bumper".into());
        };
        let p = sc.controller.push.clone();
        let outline = o.shape.outline();
        let mu_floor = p.model_floor_friction.unwrap_or(o.floor_friction);
        let mu_contact = p.model_contact_friction.unwrap_or(o.contact_friction.min(sc.robot_model.contact_friction));
        let ls = LimitSurface::of_footprint(&outline, o.mass, mu_floor);
        let body_radius = sc.robot_model.body_radius;
        let mut pusher = Pusher::new(&outline, &ls, width, offset, mu_contact, body_radius + p.clearance_margin_m);
        pusher.approach_m = p.safe_distance_m;
        for side in &mut pusher.sides {
            side.limits.plus *= p.limit_margin;
            side.limits.minus *= p.limit_margin;
        }
        let polys: Vec<Vec<P2>> = sc.obstacles.iter().map(|ob| ob.outline()).collect();
        let grid = OccupancyGrid::from_polygons(sc.arena.x, sc.arena.y, p.grid_resolution_m, &polys, sc.arena.walls);
        let cells = grid.occupied_centres();
        let drive = sc.robot_model.diff_drive();
        let mut mpc = LtvMpc::new(MpcParams {
            horizon: p.mpc_horizon,
            ts: sc.time.tick_s,
            wheel_speed_max: drive.max_speed() * 0.9,
            axle_length: drive.axle_length,
            solver: match p.solver() {
                protocol::scenario::MpcSolver::Clarabel => control::ltv_mpc::QpSolver::Clarabel,
                protocol::scenario::MpcSolver::Condensed => control::ltv_mpc::QpSolver::Condensed,
            },
            contact_forces: p.contact == protocol::scenario::PushContact::Forces,
            ..MpcParams::default()
        });
        mpc.set_stopwatch(stopwatch);
        let forces =
            (p.contact == protocol::scenario::PushContact::Forces).then_some(ForcePush { width, ls, mu: mu_contact });
        Ok(Solo {
            forces,
            stopwatch,
            robot,
            object,
            drive,
            steps_per_rev: sc.robot_model.steps_per_rev,
            dt: sc.time.tick_s,
            body_radius,
            footprint_radius: sc.robot_model.footprint_radius(),
            circumradius: geo::enclosing_circle(&pusher.outline).1,
            pusher,
            grid,
            cells,
            mpc,
            rng: ChaCha8Rng::seed_from_u64(sc.seed ^ (0x501 + robot as u64)),
            phase: Phase::Idle,
            plan: Plan::default(),
            current: None,
            motion: Motion::Hold,
            pre_turn: None,
            cmd: (0.0, 0.0),
            pose: PoseFilter::new(p.pose_filter_gain),
            target: None,
            tolerance,
            corrections_left: p.corrections,
            lost: 0,
            obstacles: Vec::with_capacity(16),
            solve_ms: Vec::new(),
            report: PushReport::default(),
            detail: String::new(),
            p,
        })
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// One control period: the wheel speeds answering `frame` for the task of pushing
    /// the object to `target`.
    pub fn step(&mut self, frame: &WorldFrame, target: [f64; 3]) -> SoloOutput {
        let (Some(me), Some(obj)) = (frame.robot(self.robot), frame.objects.iter().find(|o| o.id == self.object))
        else {
            self.detail = "robot or object missing from the frame".into();
            return self.output((0.0, 0.0), None);
        };
        let r: Pose = self.pose.update([me.pose.x, me.pose.y, me.pose.theta], self.cmd, self.dt);
        let o: Pose = [obj.pose.x, obj.pose.y, obj.pose.theta];
        let distance = Some(geo::dist([o[0], o[1]], [target[0], target[1]]));
        if self.target != Some(target) {
            self.target = Some(target);
            self.phase = Phase::Planning;
        }
        if self.phase == Phase::Idle {
            self.phase = Phase::Planning;
        }
        if self.phase == Phase::Planning {
            self.plan_and_start(r, o, target);
        }
        let vw = match self.phase {
            Phase::Done | Phase::Failed | Phase::Idle | Phase::Planning => (0.0, 0.0),
            _ => {
                let vw = self.drive_motion(r, o);
                if self.motion_finished(r) {
                    self.next(r, o, target);
                }
                vw
            }
        };
        let wheels =
            self.command_wheels(if matches!(self.phase, Phase::Done | Phase::Failed) { (0.0, 0.0) } else { vw });
        self.output(wheels, distance)
    }

    fn output(&self, wheels: (f64, f64), distance: Option<f64>) -> SoloOutput {
        SoloOutput { wheels, phase: self.phase, distance }
    }

    /// Wheel speeds for (v, ω), saturated and quantised; remembers what was commanded.
    fn command_wheels(&mut self, (v, w): (f64, f64)) -> (f64, f64) {
        let (l, r) = self.drive.wheels(v, w);
        let (l, r) = self.drive.saturate(l, r);
        let (l, r) = (quantize(l, self.steps_per_rev), quantize(r, self.steps_per_rev));
        self.cmd = self.drive.unicycle(l, r);
        (l, r)
    }

    fn update_report(&mut self) {
        if self.solve_ms.is_empty() {
            return;
        }
        let mut v = self.solve_ms.clone();
        (self.report.mpc_solve_median_ms, self.report.mpc_solve_p99_ms) = mechanics::stats::median_p99(&mut v);
        self.report.mpc_solve_max_ms = v[v.len() - 1];
    }

    /// The plan the behaviour would make from object pose `o` (for inspection).
    pub fn debug_plan(&mut self, o: Pose, target: [f64; 3]) -> Result<Vec<Segment>, PlanError> {
        self.plan_with_recovery(o, target)
    }
}
