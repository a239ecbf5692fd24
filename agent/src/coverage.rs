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

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{Beacon as WireBeacon, ObjectState, RobotState};

    const ARENA: [f64; 4] = [-2.0, 2.0, -2.0, 2.0];

    fn coverage() -> Coverage {
        let epuck = protocol::scenario::RobotModel::default();
        Coverage::new(epuck.diff_drive(), 0.02, ARENA, epuck.body_radius)
    }

    /// Robots at `poses` (x, y, θ), the object at the origin.
    fn frame(poses: &[[f64; 3]], beacons: &[Option<WireBeacon>]) -> WorldFrame {
        WorldFrame {
            contacts: Vec::new(),
            density: None,
            seq: 1,
            time_s: 0.05,
            task_version: 1,
            robots: poses
                .iter()
                .enumerate()
                .map(|(i, p)| RobotState {
                    beacon: beacons.get(i).copied().flatten(),
                    ..RobotState::at(i as u32, Pose2::new(p[0], p[1], p[2]))
                })
                .collect(),
            objects: vec![ObjectState::at(0, Pose2::new(0.0, 0.0, 0.0))],
        }
    }

    fn params(robot_field: bool) -> SwarmParams {
        SwarmParams { sigma_x: 0.1, sigma_y: 0.075, dt_s: 0.4, gain: 6.0, robot_field, covering_mean: false }
    }

    /// The coordinator's density, centred at `c`.
    fn density(c: [f64; 2]) -> Density {
        Density { seq: 1, time_s: 0.05, center: c, sigma_x: 0.1, sigma_y: 0.1, theta: 0.0, mean: [0.0, 0.0] }
    }

    #[test]
    fn a_robot_behind_the_object_covers_the_density_ahead_of_it() {
        let p = params(true);
        // Target along +x: the robot at (−0.5, 0) is behind the object, the density
        // between them; two more robots well away.
        let step = SwarmStep { params: &p, object: 0, target: Some([1.5, 0.0]), r_man: 0.25 };
        let f = frame(&[[-0.5, 0.0, 0.0], [-1.5, 1.5, 0.0], [-1.5, -1.5, 0.0]], &[]);
        let out = coverage().step(0, &f, &step, Some(&density([-0.3, 0.0])));
        assert_eq!(out.state, AgentState::Covering);
        assert!(out.beacon.is_none(), "the coordinator's density: no consensus beacon");
        let (l, r) = out.wheels;
        assert!(l > 0.0 && r > 0.0, "drives forward, towards the density: {:?}", out.wheels);
        let d = out.distance.unwrap();
        assert!(d > 0.05 && d < 0.5, "its cell's centroid lies towards the density: {d}");
    }

    #[test]
    fn a_robot_in_front_of_the_object_goes_round_it_with_the_robot_field() {
        // Between the object and the target: the repulsive sector.
        let f = frame(&[[0.5, 0.0, 0.0], [-1.5, 1.5, 0.0], [-1.5, -1.5, 0.0]], &[]);
        let d = density([-0.3, 0.0]);
        let with = params(true);
        let step = SwarmStep { params: &with, object: 0, target: Some([1.5, 0.0]), r_man: 0.25 };
        let out = coverage().step(0, &f, &step, Some(&d));
        assert_eq!(out.state, AgentState::GoingRound);
        assert!((out.distance.unwrap() - ROUND_STEP_M).abs() < 1e-9, "a carrot one step along the field");
        // Without the per-robot field it follows its centroid like any other robot.
        let without = params(false);
        let out = coverage().step(0, &f, &SwarmStep { params: &without, ..step }, Some(&d));
        assert_eq!(out.state, AgentState::Covering);
    }

    #[test]
    fn a_robot_outside_the_arena_has_no_cell() {
        let p = params(false);
        let step = SwarmStep { params: &p, object: 0, target: Some([1.5, 0.0]), r_man: 0.25 };
        // Far outside, with another robot between it and the arena: its cell misses Q.
        let f = frame(&[[5.0, 0.0, 0.0], [0.0, 0.5, 0.0]], &[]);
        let out = coverage().step(0, &f, &step, Some(&density([0.0, 0.0])));
        assert_eq!(out.state, AgentState::Outside);
        // Just outside, nearer than the others: its cell still holds part of Q.
        let f = frame(&[[2.1, 0.0, 0.0], [0.0, 0.5, 0.0]], &[]);
        assert_eq!(coverage().step(0, &f, &step, Some(&density([0.0, 0.0]))).state, AgentState::Covering);
    }

    #[test]
    fn with_consensus_the_agent_makes_its_own_density_from_its_estimate() {
        let p = params(false);
        let step = SwarmStep { params: &p, object: 0, target: Some([1.5, 0.0]), r_man: 0.25 };
        let poses = [[-0.5, 0.0, 0.0], [-0.6, 0.4, 0.0], [-0.6, -0.4, 0.0]];
        let mut cov = coverage();
        // First tick, no beacons yet: the estimate is the robot's own position.
        let out = cov.step(0, &frame(&poses, &[]), &step, None);
        let b = out.beacon.expect("consensus mode broadcasts a beacon");
        assert_eq!(b.mean, [-0.5, 0.0]);
        assert_eq!(b.degree, 2, "both others are Voronoi neighbours");
        assert!(b.covering.is_none(), "no covering entries without the covering mean");
        // Second tick, the neighbours' beacons relayed: the estimate moves towards their
        // estimates by the Metropolis weights, 1 / (1 + max degree) each.
        let nb = |m: [f64; 2]| Some(WireBeacon { mean: m, degree: 2, covering: None });
        let f = frame(&poses, &[None, nb([-0.6, 0.4]), nb([-0.6, -0.4])]);
        let b = cov.step(0, &f, &step, None).beacon.unwrap();
        let w = 1.0 / 3.0;
        let want = [-0.5 + w * (-0.1) * 2.0, 0.0];
        assert!((b.mean[0] - want[0]).abs() < 1e-12 && b.mean[1].abs() < 1e-12, "{:?} vs {want:?}", b.mean);
    }
}
