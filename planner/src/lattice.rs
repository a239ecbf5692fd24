//! Beyond the thesis's §2.2: a search over the object's whole pose and the pushing side
//! (a hybrid A*, after Dolgov et al., "Path planning for autonomous vehicles in unknown
//! semi-structured environments", 2010), for rooms where layer 1's single object path
//! leaves layer 2 no stable pushes (corridors, several obstacles, a target orientation
//! against the way in).
//!
//! - Nodes are (object pose, side); poses are continuous, and a node is pruned when a
//!   cheaper one holds its cell of (x, y, θ, side).
//! - Edges are pushes of one arc of the robot, at a curvature that keeps the contact
//!   sticking ((2.3)–(2.8): inside the side's r_lim±), with the object carried rigidly;
//!   or side changes at one pose, where the robot can drive round the object.
//! - Costs are (2.9)–(2.10)'s: the robot's path length, plus the side change's way round.
//! - The heuristic is the object's shortest path on the grid (a disc of its inscribed
//!   radius), or the turn left at the tightest curvature, whichever is longer.
//! - Near the target, each node tries an analytic shot: the shortest stable cubic
//!   (2.2)–(2.8) from its pushing pose to the target's, which ends the plan at the exact
//!   target pose.
//!
//! Deterministic (no sampling), so a start pose a few millimetres off gives the same
//! answer unless a lattice cell boundary is crossed. Pure: no clock, no I/O.

use crate::cubic::{shortest_stable, Pose};
use crate::grid::OccupancyGrid;
use crate::push_plan::Pusher;
use crate::{Open, PlanError};
use mechanics::geometry as geo;
use mechanics::kinematics::wrap_angle;
use mechanics::P2;
use std::collections::{BinaryHeap, HashMap};
use std::f64::consts::PI;

/// The search's resolution and budget. How the defaults were chosen: the cell is the
/// agent's map resolution (2 cm) and the orientation bin 10°; a primitive (4 cm) turns the
/// object by at most a bin at the e-puck's r_lim (19 cm); curvatures stop at 0.8 of the
/// limit for the tracker's margin; the goal region (1 cm, 0.05 rad) is a fifth and a
/// third of the thesis's task tolerances (5 cm, 0.15 rad). The weight alone was set by
/// trial, on the L-shaped corridor of this module's tests (1.5 left one of 16 target
/// orientations unplanned within the budget, 2.5 planned all), before the rooms of
/// `scenarios/ch2-clutter/` that judge it were written.
#[derive(Clone, Debug)]
pub struct LatticeParams {
    /// The robot's path length of one push primitive, m.
    pub step_m: f64,
    /// Curvatures tried per primitive, as fractions of the side's limits (1/r_lim+ for
    /// positive, 1/|r_lim−| for negative): kept under 1 so the contact sticks with margin.
    pub curvature_fractions: Vec<f64>,
    /// Cell of the pruning lattice in x and y, m.
    pub cell_m: f64,
    /// Orientation bins of the pruning lattice.
    pub heading_bins: usize,
    /// Extra cost of a side change, m: among plans of near-equal length, fewer changes.
    pub side_change_m: f64,
    /// Node expansions before giving up.
    pub max_expansions: usize,
    /// A plan may end this close to the target (position, m; orientation, rad) where no
    /// analytic shot reaches it exactly.
    pub goal_m: f64,
    pub goal_rad: f64,
    /// Analytic shots are tried from nodes this close to the target, m.
    pub shot_within_m: f64,
    /// Analytic shots before giving up on them (each is one SQP).
    pub max_shots: usize,
    /// Weighted A*: f = g + weight · h (1 is optimal at the lattice's resolution).
    pub weight: f64,
    /// Samples of (2.7) in each shot's SQP.
    pub curvature_samples: usize,
}

impl Default for LatticeParams {
    fn default() -> Self {
        LatticeParams {
            step_m: 0.04,
            curvature_fractions: vec![-0.8, -0.4, 0.0, 0.4, 0.8],
            cell_m: 0.02,
            heading_bins: 36,
            side_change_m: 0.05,
            max_expansions: 40_000,
            goal_m: 0.01,
            goal_rad: 0.05,
            shot_within_m: 0.5,
            max_shots: 5000,
            weight: 2.5,
            curvature_samples: 12,
        }
    }
}

/// One push of a lattice plan: the robot's path on one side, every ≤ 1 cm.
#[derive(Clone, Debug)]
pub struct LatticePush {
    pub side: usize,
    pub robot: Vec<Pose>,
    /// Object poses at the push's start and end.
    pub from: Pose,
    pub to: Pose,
}

#[derive(Clone, Debug)]
pub struct LatticePlan {
    pub pushes: Vec<LatticePush>,
    pub side_changes: usize,
    /// Robot path length plus side changes' way round, m.
    pub cost: f64,
    pub expanded: usize,
}

#[derive(Clone, Debug)]
enum Edge {
    Start,
    /// The robot's poses along the push, from the parent's pushing pose on.
    Push(Vec<Pose>),
    SideChange,
}

#[derive(Clone, Debug)]
struct Node {
    pose: Pose,
    side: Option<usize>,
    g: f64,
    parent: Option<usize>,
    edge: Edge,
}

/// A robot's arc of curvature `kappa` and length `len` from `r`, every ≤ 1 cm, `r` excluded.
fn arc(r: Pose, kappa: f64, len: f64) -> Vec<Pose> {
    let n = ((len / 0.01).ceil() as usize).max(1);
    (1..=n)
        .map(|k| {
            let s = len * k as f64 / n as f64;
            let th = r[2] + kappa * s;
            if kappa.abs() < 1e-9 {
                [r[0] + s * r[2].cos(), r[1] + s * r[2].sin(), r[2]]
            } else {
                [r[0] + (th.sin() - r[2].sin()) / kappa, r[1] - (th.cos() - r[2].cos()) / kappa, wrap_angle(th)]
            }
        })
        .collect()
}

/// The object's shortest distance to `goal` over the grid, per cell (8-connected, a disc
/// of `radius` must fit): the search's heuristic. Infinite where it cannot go.
fn distance_field(grid: &OccupancyGrid, goal: P2, radius: f64) -> Vec<f64> {
    let (w, h) = (grid.width, grid.height);
    let mut d = vec![f64::INFINITY; w * h];
    let Some(g) = grid.cell_of(goal) else { return d };
    let free: Vec<bool> = (0..w * h).map(|k| grid.disc_free(grid.cell_center(k % w, k / w), radius)).collect();
    let mut open = BinaryHeap::new();
    d[g.1 * w + g.0] = 0.0;
    open.push(Open(0.0, g.1 * w + g.0));
    while let Some(Open(c, k)) = open.pop() {
        if c > d[k] {
            continue;
        }
        let (i, j) = ((k % w) as i64, (k / w) as i64);
        for (di, dj) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
            let (ni, nj) = (i + di, j + dj);
            if ni < 0 || nj < 0 || ni as usize >= w || nj as usize >= h {
                continue;
            }
            let n = nj as usize * w + ni as usize;
            if !free[n] {
                continue;
            }
            let step = grid.resolution * if di != 0 && dj != 0 { std::f64::consts::SQRT_2 } else { 1.0 };
            if c + step < d[n] {
                d[n] = c + step;
                open.push(Open(c + step, n));
            }
        }
    }
    d
}

/// The search over (object pose, side) from `start` to `target` (object poses).
pub fn search(
    grid: &OccupancyGrid,
    pusher: &Pusher,
    start: Pose,
    target: Pose,
    p: &LatticeParams,
) -> Result<LatticePlan, PlanError> {
    let sides = pusher.sides.len();
    if sides == 0 {
        return Err(PlanError::NoPushSequence { expanded: 0 });
    }
    let inradius = (0..pusher.outline.len())
        .map(|k| geo::dist_to_segment([0.0, 0.0], pusher.outline[k], pusher.outline[(k + 1) % pusher.outline.len()]))
        .fold(f64::INFINITY, f64::min);
    let circumradius = pusher.outline.iter().map(|q| geo::norm(*q)).fold(0.0, f64::max);
    let field = distance_field(grid, [target[0], target[1]], inradius);
    let field_at = |q: Pose| grid.cell_of([q[0], q[1]]).map_or(f64::INFINITY, |(i, j)| field[j * grid.width + i]);
    if !field_at(start).is_finite() {
        return Err(PlanError::Disconnected);
    }
    // The tightest curvature any side allows: a lower bound on the path a turn needs.
    let kappa_max = pusher.sides.iter().map(|s| (1.0 / s.limits.plus).max(-1.0 / s.limits.minus)).fold(0.0, f64::max);
    let h = |q: Pose| {
        let turn = wrap_angle(target[2] - q[2]).abs() / kappa_max.max(1e-6);
        field_at(q).max(turn)
    };
    let key = |q: Pose, side: Option<usize>| {
        let b = ((wrap_angle(q[2]) + PI) / (2.0 * PI) * p.heading_bins as f64).floor() as i64;
        (
            (q[0] / p.cell_m).floor() as i64,
            (q[1] / p.cell_m).floor() as i64,
            b.rem_euclid(p.heading_bins as i64),
            side.map_or(-1, |s| s as i64),
        )
    };
    // The robot at its pushing pose on side s, with room behind to come in (§2.5).
    let can_stand = |q: Pose, s: usize| {
        let r = pusher.robot_pose(q, s);
        let behind = [r[0] - pusher.approach_m * r[2].cos(), r[1] - pusher.approach_m * r[2].sin()];
        grid.disc_free([r[0], r[1]], pusher.robot_radius) && grid.disc_free(behind, pusher.robot_radius)
    };
    // A side change needs a way round: the circle the robot drives about the object, free
    // from one pushing pose's bearing to the other's, one way or the other. Its length.
    let way_round = |q: Pose, a: usize, b: usize| -> Option<f64> {
        let ring = circumradius + pusher.robot_radius + 0.01;
        let bearing = |s: usize| {
            let r = pusher.robot_pose(q, s);
            (r[1] - q[1]).atan2(r[0] - q[0])
        };
        let (ba, bb) = (bearing(a), bearing(b));
        let ccw = (bb - ba).rem_euclid(2.0 * PI);
        let free = |from: f64, sweep: f64| {
            let n = ((sweep.abs() * ring / 0.01).ceil() as usize).max(2);
            (0..=n).all(|k| {
                let t = from + sweep * k as f64 / n as f64;
                grid.disc_free([q[0] + ring * t.cos(), q[1] + ring * t.sin()], pusher.robot_radius)
            })
        };
        [ccw, ccw - 2.0 * PI]
            .into_iter()
            .filter(|&sw| free(ba, sw))
            .map(|sw| sw.abs() * ring + 2.0 * pusher.axle_to_bumper)
            .reduce(f64::min)
    };
    let sweep_free = |poses: &[Pose], s: usize| {
        poses.iter().all(|r| {
            grid.disc_free([r[0], r[1]], pusher.robot_radius)
                && !grid.polygon_collides(&pusher.outline, pusher.object_pose(*r, s))
        })
    };
    let mut nodes = vec![Node { pose: start, side: None, g: 0.0, parent: None, edge: Edge::Start }];
    let mut best: HashMap<(i64, i64, i64, i64), f64> = HashMap::new();
    let mut open = BinaryHeap::from([Open(p.weight * h(start), 0)]);
    let (mut expanded, mut shots) = (0, 0);
    while let Some(Open(_, id)) = open.pop() {
        let q = nodes[id].clone();
        if best.get(&key(q.pose, q.side)).is_some_and(|&g| g < q.g - 1e-12) {
            continue;
        }
        expanded += 1;
        if expanded > p.max_expansions {
            break;
        }
        if let Some(s) = q.side {
            // Within the goal region: the plan ends here.
            let there = geo::dist([q.pose[0], q.pose[1]], [target[0], target[1]]) <= p.goal_m
                && wrap_angle(q.pose[2] - target[2]).abs() <= p.goal_rad;
            if there {
                return Ok(assemble(&nodes, id, pusher, expanded));
            }
            // The analytic shot to the exact target pose, where one can work: the
            // target's pushing pose ahead of the robot, turned by under π/2.
            let (r0, r1) = (pusher.robot_pose(q.pose, s), pusher.robot_pose(target, s));
            let (dx, dy) = (r1[0] - r0[0], r1[1] - r0[1]);
            let ahead = dx * r0[2].cos() + dy * r0[2].sin();
            let aside = -dx * r0[2].sin() + dy * r0[2].cos();
            let plausible = ahead > 0.02 && aside.abs() < ahead && wrap_angle(r1[2] - r0[2]).abs() < PI / 2.0;
            let near = geo::dist([q.pose[0], q.pose[1]], [target[0], target[1]]) <= p.shot_within_m;
            if near && plausible && shots < p.max_shots {
                shots += 1;
                if let Some(c) = shortest_stable(r0, r1, &pusher.sides[s].limits, p.curvature_samples) {
                    let n = ((c.length() / 0.01).ceil() as usize).max(4);
                    let poses: Vec<Pose> = c.poses(n).into_iter().skip(1).collect();
                    if sweep_free(&poses, s) {
                        let g = q.g + c.length();
                        nodes.push(Node { pose: target, side: Some(s), g, parent: Some(id), edge: Edge::Push(poses) });
                        return Ok(assemble(&nodes, nodes.len() - 1, pusher, expanded));
                    }
                }
            }
        }
        let mut push = |nodes: &mut Vec<Node>, open: &mut BinaryHeap<Open>, n: Node| {
            let k = key(n.pose, n.side);
            if best.get(&k).is_some_and(|&g| g <= n.g) {
                return;
            }
            best.insert(k, n.g);
            let f = n.g + p.weight * h(n.pose);
            if f.is_finite() {
                nodes.push(n);
                open.push(Open(f, nodes.len() - 1));
            }
        };
        match q.side {
            None => {
                for s in (0..sides).filter(|&s| can_stand(q.pose, s)) {
                    push(
                        &mut nodes,
                        &mut open,
                        Node { pose: q.pose, side: Some(s), g: q.g, parent: Some(id), edge: Edge::SideChange },
                    );
                }
            }
            Some(s) => {
                let lim = &pusher.sides[s].limits;
                let r0 = pusher.robot_pose(q.pose, s);
                for &f in &p.curvature_fractions {
                    let kappa = if f >= 0.0 { f / lim.plus } else { -f / lim.minus };
                    let poses = arc(r0, kappa, p.step_m);
                    if !sweep_free(&poses, s) {
                        continue;
                    }
                    let end = pusher.object_pose(*poses.last().expect("an arc has poses"), s);
                    push(
                        &mut nodes,
                        &mut open,
                        Node { pose: end, side: Some(s), g: q.g + p.step_m, parent: Some(id), edge: Edge::Push(poses) },
                    );
                }
                // A side change, only after a push (two in a row are one).
                if matches!(q.edge, Edge::Push(_)) {
                    for b in (0..sides).filter(|&b| b != s && can_stand(q.pose, b)) {
                        if let Some(d) = way_round(q.pose, s, b) {
                            let g = q.g + d + p.side_change_m;
                            push(
                                &mut nodes,
                                &mut open,
                                Node { pose: q.pose, side: Some(b), g, parent: Some(id), edge: Edge::SideChange },
                            );
                        }
                    }
                }
            }
        }
    }
    Err(PlanError::NoPushSequence { expanded })
}

/// The plan from the start to node `leaf`: consecutive arcs on one side make one push.
fn assemble(nodes: &[Node], leaf: usize, pusher: &Pusher, expanded: usize) -> LatticePlan {
    let mut chain = Vec::new();
    let mut k = leaf;
    while let Some(parent) = nodes[k].parent {
        chain.push((parent, k));
        k = parent;
    }
    chain.reverse();
    let mut pushes: Vec<LatticePush> = Vec::new();
    let mut side_changes = 0;
    let mut last_was_push = false;
    for (parent, k) in chain {
        let n = &nodes[k];
        match &n.edge {
            Edge::Push(poses) => {
                let s = n.side.expect("a push has a side");
                if last_was_push {
                    let cur = pushes.last_mut().expect("a push before");
                    cur.robot.extend_from_slice(poses);
                    cur.to = n.pose;
                } else {
                    let from = nodes[parent].pose;
                    let mut robot = vec![pusher.robot_pose(from, s)];
                    robot.extend_from_slice(poses);
                    pushes.push(LatticePush { side: s, robot, from, to: n.pose });
                }
                last_was_push = true;
            }
            Edge::SideChange => {
                if nodes[parent].side.is_some() {
                    side_changes += 1;
                }
                last_was_push = false;
            }
            Edge::Start => {}
        }
    }
    LatticePlan { pushes, side_changes, cost: nodes[leaf].g, expanded }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mechanics::shapes::rectangle;
    use mechanics::stable_push::LimitSurface;

    fn pusher() -> Pusher {
        let sq = rectangle(0.09, 0.09);
        let ls = LimitSurface::of_footprint(&sq, 0.2, 0.4);
        Pusher::new(&sq, &ls, 0.07, 0.05, 0.5, 0.037)
    }

    /// Every push sticks (its curvature inside the side's limits), the sweep is clear, the
    /// pushes meet end to start, and the last ends at the target.
    fn check(plan: &LatticePlan, g: &OccupancyGrid, p: &Pusher, start: Pose, target: Pose) {
        assert!(geo::dist([plan.pushes[0].from[0], plan.pushes[0].from[1]], [start[0], start[1]]) < 1e-9);
        for (k, push) in plan.pushes.iter().enumerate() {
            for r in &push.robot {
                assert!(g.disc_free([r[0], r[1]], p.robot_radius), "push {k}: robot at {r:?}");
                assert!(!g.polygon_collides(&p.outline, p.object_pose(*r, push.side)), "push {k}: object at {r:?}");
            }
            let lim = &p.sides[push.side].limits;
            for w in push.robot.windows(2) {
                let ds = geo::dist([w[0][0], w[0][1]], [w[1][0], w[1][1]]);
                if ds > 1e-6 {
                    let kappa = wrap_angle(w[1][2] - w[0][2]) / ds;
                    assert!(lim.allows_curvature(kappa * 0.98), "push {k}: curvature {kappa}");
                }
            }
            let end = p.object_pose(*push.robot.last().unwrap(), push.side);
            for i in 0..3 {
                assert!(wrap_angle(end[i] - push.to[i]).abs() < 1e-6, "push {k} ends at {end:?}, not {:?}", push.to);
            }
        }
        for w in plan.pushes.windows(2) {
            for i in 0..3 {
                assert!(wrap_angle(w[0].to[i] - w[1].from[i]).abs() < 1e-6);
            }
        }
        let end = plan.pushes.last().unwrap().to;
        let lp = LatticeParams::default();
        assert!(geo::dist([end[0], end[1]], [target[0], target[1]]) <= lp.goal_m + 1e-9, "{end:?}");
        assert!(wrap_angle(end[2] - target[2]).abs() <= lp.goal_rad + 1e-9, "{end:?}");
    }

    /// An L-shaped corridor 0.3 m wide (in along x, then up along y) into a 0.9 m room
    /// with a small obstacle, and `more` obstacles.
    fn corridor(more: &[Vec<P2>]) -> OccupancyGrid {
        let mut walls = vec![
            vec![[-0.2, -0.2], [0.9, -0.2], [0.9, 1.4], [-0.2, 1.4]],
            vec![[1.2, -0.6], [1.8, -0.6], [1.8, 0.5], [1.2, 0.5]],
            vec![[1.55, 1.15], [1.65, 1.15], [1.65, 1.25], [1.55, 1.25]],
        ];
        walls.extend_from_slice(more);
        OccupancyGrid::from_polygons([-0.2, 1.8], [-0.5, 1.4], 0.02, &walls, true)
    }

    #[test]
    fn turns_a_corridor_corner_to_every_orientation() {
        let g = corridor(&[]);
        let p = pusher();
        let start = [0.1, -0.35, 0.0];
        for k in 0..16 {
            let target = [1.3, 0.9, -PI + k as f64 * PI / 8.0];
            let plan = search(&g, &p, start, target, &LatticeParams::default())
                .unwrap_or_else(|e| panic!("target θ = {:.2}: {e}", target[2]));
            check(&plan, &g, &p, start, target);
        }
    }

    #[test]
    fn a_target_it_cannot_reach_is_refused() {
        // The corridor's exit walled off.
        let g = corridor(&[vec![[0.9, 0.2], [1.2, 0.2], [1.2, 0.3], [0.9, 0.3]]]);
        let e = search(&g, &pusher(), [0.1, -0.35, 0.0], [1.3, 0.9, 0.0], &LatticeParams::default()).unwrap_err();
        assert_eq!(e, PlanError::Disconnected);
    }
}
