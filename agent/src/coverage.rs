//! The `coverage` behaviour (thesis §4.2.1): the robot computes its own Voronoi cell from
//! its neighbours' positions in the frame, clipped to the arena Q, the weighted centroid
//! C_V of the density over it (4.1)–(4.3), and moves as a single integrator with
//! u = −k (p − C_V), saturated, through the feedback-linearization layer. In consensus
//! mode it also estimates the swarm mean and makes the density itself (4.4).

use crate::goto::drive_to;
use mechanics::kinematics::DiffDrive;
use mechanics::P2;
use protocol::{AgentState, Density, Pose2, SwarmParams, WorldFrame};
use swarm::centroid::centroid;
use swarm::consensus::{self, Beacon, Consensus};
use swarm::density::Gaussian;
use swarm::potential::{self, Field};
use swarm::voronoi::{cell_into, Cell, Workspace};

/// What one coverage step is asked: the task's parameters, the object and the active
/// target (none once every target is reached), and the object's enclosing radius.
#[derive(Debug, Clone, Copy)]
pub struct SwarmStep<'a> {
    pub params: &'a SwarmParams,
    pub object: u32,
    pub target: Option<[f64; 2]>,
    pub r_man: f64,
}

/// How far ahead along the per-robot field a robot going round the object aims, m: with
/// a gain of 2 /s or more it asks for 0.2 m/s or more, above the e-puck's top speed.
const ROUND_STEP_M: f64 = 0.1;

pub struct CoverageOutput {
    pub wheels: (f64, f64),
    pub state: AgentState,
    /// Distance to the cell's centroid.
    pub distance: Option<f64>,
    /// The broadcast for the neighbours (consensus mode).
    pub beacon: Option<protocol::Beacon>,
}

pub struct Coverage {
    drive: DiffDrive,
    lookahead: f64,
    arena: [f64; 4],
    /// The arena shrunk by the robot's footprint: where its centre can go.
    reachable: [f64; 4],
    /// The arena's diagonal: no two robots are further apart.
    spread: f64,
    points: Vec<P2>,
    ws: Workspace,
    cell: Cell,
    /// Tracks the average of [`consensus::covering_signal`] (its last three entries
    /// stay 0 without the covering mean).
    consensus: Consensus<5>,
    /// The neighbours' consensus beacons of this tick (kept to reuse its allocation).
    neighbours: Vec<Beacon<5>>,
}

impl Coverage {
    pub fn new(drive: DiffDrive, lookahead: f64, arena: [f64; 4], radius: f64) -> Self {
        let m = radius + 0.005;
        Self {
            drive,
            lookahead,
            arena,
            reachable: [arena[0] + m, arena[1] - m, arena[2] + m, arena[3] - m],
            spread: (arena[1] - arena[0]).hypot(arena[3] - arena[2]),
            points: Vec::new(),
            ws: Workspace::default(),
            cell: Cell::default(),
            consensus: Consensus::default(),
            neighbours: Vec::new(),
        }
    }

    /// One tick for robot `me` (its index in the frame). `density` is the coordinator's;
    /// with `None` the agent runs consensus and makes its own.
    pub fn step(
        &mut self,
        me: usize,
        frame: &WorldFrame,
        task: &SwarmStep<'_>,
        density: Option<&Density>,
    ) -> CoverageOutput {
        let p = task.params;
        self.points.clear();
        self.points.extend(frame.robots.iter().map(|r| [r.pose.x, r.pose.y]));
        cell_into(me, &self.points, self.arena, &mut self.ws, &mut self.cell);
        let pose: &Pose2 = &frame.robots[me].pose;
        let here = [pose.x, pose.y];
        let p_o = frame.objects.iter().find(|o| o.id == task.object).map(|o| [o.pose.x, o.pose.y]);
        let field = Field::thesis(task.r_man);
        // The direction law (4.5), once: the per-robot field, the covering weight and the
        // density all take it.
        let v_des = p_o.zip(task.target).map(|(p_o, t)| potential::direction(t, p_o));
        // In the repulsive sector the per-robot field takes the robot round the object.
        let round = match (p.robot_field, p_o, v_des) {
            (true, Some(p_o), Some(v)) => potential::u_robot(here, p_o, v, &field),
            _ => None,
        };
        let (g, beacon) = match density {
            Some(d) => (Gaussian { center: d.center, sigma_x: d.sigma_x, sigma_y: d.sigma_y, theta: d.theta }, None),
            None => {
                self.neighbours.clear();
                self.neighbours.extend(
                    self.cell
                        .neighbours
                        .iter()
                        .filter_map(|&j| frame.robots.get(j).and_then(|r| r.beacon))
                        .map(|b| Beacon { estimate: b.estimate(), degree: b.degree as usize }),
                );
                let degree = self.cell.neighbours.len();
                let signal = match (p_o, v_des) {
                    (Some(p_o), Some(v)) => consensus::robot_signal(here, p_o, v, &field, p.covering_mean),
                    // No object or no target: nothing to cover, the origin does not matter.
                    _ => consensus::covering_signal(here, 0.0, here),
                };
                let est = self.consensus.step(signal, degree, &self.neighbours);
                let Some(p_o) = p_o else {
                    return CoverageOutput {
                        wheels: (0.0, 0.0),
                        state: AgentState::NoObject,
                        distance: None,
                        beacon: None,
                    };
                };
                let mean = consensus::steering_mean(&est, frame.robots.len(), p.covering_mean, p_o, self.spread);
                let (u, _) = potential::u_swarm(mean, p_o, v_des.unwrap_or([0.0, 0.0]), &field);
                let beacon = protocol::Beacon {
                    mean: [est[0], est[1]],
                    degree: degree as u32,
                    covering: p.covering_mean.then_some([est[2], est[3], est[4]]),
                };
                (potential::density(mean, p_o, u, p.dt_s, p.sigma_x, p.sigma_y), Some(beacon))
            }
        };
        // The centroid of a cell far from a narrow density sits on the cell's boundary
        // nearest to it, often on the arena's edge, where the robot's centre cannot go:
        // chasing it there pins the robot to the wall. Aim at the nearest reachable point.
        let r = &self.reachable;
        let c = centroid(&self.cell.polygon, &g).unwrap_or(here); // no cell or no mass: stay, inside Q
        let mut goal = [c[0].clamp(r[0], r[1]), c[1].clamp(r[2], r[3])];
        let mut state = AgentState::Covering;
        if let Some(u) = round {
            // A carrot one step of travel ahead along the field.
            let (gx, gy) = (here[0] + ROUND_STEP_M * u[0], here[1] + ROUND_STEP_M * u[1]);
            goal = [gx.clamp(r[0], r[1]), gy.clamp(r[2], r[3])];
            state = AgentState::GoingRound;
        }
        let wheels = drive_to(pose, goal, p.gain, self.drive.max_speed(), self.lookahead, &self.drive);
        let d = (goal[0] - here[0]).hypot(goal[1] - here[1]);
        CoverageOutput {
            wheels,
            state: if self.cell.polygon.is_empty() { AgentState::Outside } else { state },
            distance: Some(d),
            beacon,
        }
    }
}
