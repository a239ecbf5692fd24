//! Layer 1 of the planner (thesis §2.2.1): RRT* over the object's position on the
//! occupancy grid, with the cost (2.1) C(Γ) = λ1 L(Γ) + λ2 / min_{p∈Γ} d(p, O).
//!
//! The object's position is planned without its orientation, so a position is valid
//! when the disc of the object's circumradius (plus a margin) is free: every
//! orientation fits there. (2.1) is not additive, so each node carries the pair (length,
//! minimum clearance) of its tree path; parents are chosen and rewired by the cost of
//! the pair, and a rewire propagates to the subtree.

use crate::grid::OccupancyGrid;
use crate::PlanError;
use mechanics::geometry::dist;
use mechanics::P2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

#[derive(Clone, Debug)]
pub struct RrtParams {
    /// Weight of the length in (2.1), 1/m.
    pub lambda_length: f64,
    /// Weight of the inverse clearance in (2.1), m.
    pub lambda_clearance: f64,
    /// Radius that must be free around the object's centre, m.
    pub radius: f64,
    /// Longest edge, m.
    pub step: f64,
    /// Probability of sampling the goal.
    pub goal_bias: f64,
    pub max_iterations: usize,
    /// Stop once the best cost improved by less than this fraction over `patience`
    /// iterations (the thesis's "terminate when the best path has been found").
    pub convergence: f64,
    pub patience: usize,
    pub seed: u64,
}

impl Default for RrtParams {
    fn default() -> Self {
        RrtParams {
            lambda_length: 1.0,
            lambda_clearance: 0.01,
            radius: 0.07,
            step: 0.15,
            goal_bias: 0.05,
            max_iterations: 6000,
            convergence: 1e-3,
            patience: 1500,
            seed: 1,
        }
    }
}

#[derive(Clone, Copy, Debug)]
struct Node {
    p: P2,
    parent: usize,
    length: f64,
    clearance: f64,
}

/// The path found, start first, with its cost terms.
#[derive(Clone, Debug)]
pub struct RrtPath {
    pub points: Vec<P2>,
    pub length: f64,
    pub min_clearance: f64,
    pub cost: f64,
    pub iterations: usize,
}

/// Plan the object's position from `start` to `goal`.
pub fn plan(grid: &OccupancyGrid, start: P2, goal: P2, p: &RrtParams) -> Result<RrtPath, PlanError> {
    // The start may be closer to an obstacle than the disc allows (an object pushed
    // along a wall): paths may leave it through its escape zone, within `radius` of it,
    // where only the cells themselves must be free; the A* layer checks the footprint
    // exactly. The goal must be clear.
    if grid.clearance(start) <= 0.0 {
        return Err(PlanError::InCollision { which: "start", x: start[0], y: start[1] });
    }
    if !grid.disc_free(goal, p.radius) {
        return Err(PlanError::InCollision { which: "goal", x: goal[0], y: goal[1] });
    }
    let edge_clearance = |a: P2, b: P2, radius: f64| edge_clearance(grid, a, b, radius, start);
    if !connected(grid, start, goal, p.radius.min(grid.clearance(start))) {
        return Err(PlanError::Disconnected);
    }
    let cost = |length: f64, clearance: f64| p.lambda_length * length + p.lambda_clearance / clearance.max(1e-6);
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    let mut nodes = vec![Node { p: start, parent: usize::MAX, length: 0.0, clearance: f64::INFINITY }];
    let mut children: Vec<Vec<usize>> = vec![Vec::new()];
    let (lo, hi) = (
        grid.origin,
        [grid.origin[0] + grid.width as f64 * grid.resolution, grid.origin[1] + grid.height as f64 * grid.resolution],
    );
    let mut best: Option<(usize, f64)> = None; // node joined to the goal, cost
    let mut last_improvement = (0usize, f64::INFINITY);
    let mut it = 0;
    while it < p.max_iterations {
        it += 1;
        let sample = if rng.gen::<f64>() < p.goal_bias {
            goal
        } else {
            [rng.gen_range(lo[0]..hi[0]), rng.gen_range(lo[1]..hi[1])]
        };
        let near_idx = nearest(&nodes, sample);
        let from = nodes[near_idx].p;
        let d = dist(from, sample);
        let new = if d > p.step { lerp(from, sample, p.step / d) } else { sample };
        if edge_clearance(from, new, p.radius).is_none() {
            continue;
        }
        // Choose the parent among the near nodes by (2.1).
        let n = nodes.len() as f64;
        let r_near = (2.0 * p.step * (n.ln() / n).sqrt() * 3.0).clamp(p.step * 0.5, p.step * 2.0);
        let near: Vec<usize> = (0..nodes.len()).filter(|&k| dist(nodes[k].p, new) <= r_near).collect();
        let mut parent = None;
        let mut best_pair = (0.0, 0.0);
        let mut best_c = f64::INFINITY;
        for &k in near.iter().chain(std::iter::once(&near_idx)) {
            let Some(ec) = edge_clearance(nodes[k].p, new, p.radius) else { continue };
            let (l, c) = (nodes[k].length + dist(nodes[k].p, new), nodes[k].clearance.min(ec));
            let cc = cost(l, c);
            if cc < best_c {
                best_c = cc;
                best_pair = (l, c);
                parent = Some(k);
            }
        }
        let Some(parent) = parent else { continue };
        let id = nodes.len();
        nodes.push(Node { p: new, parent, length: best_pair.0, clearance: best_pair.1 });
        children.push(Vec::new());
        children[parent].push(id);
        // Rewire the near nodes through the new one when that lowers their cost.
        for &k in &near {
            if k == parent || k == 0 {
                continue;
            }
            let Some(ec) = edge_clearance(new, nodes[k].p, p.radius) else { continue };
            let (l, c) = (nodes[id].length + dist(new, nodes[k].p), nodes[id].clearance.min(ec));
            if cost(l, c) + 1e-12 < cost(nodes[k].length, nodes[k].clearance) && !is_ancestor(&nodes, k, id) {
                let old = nodes[k].parent;
                children[old].retain(|&x| x != k);
                children[id].push(k);
                nodes[k].parent = id;
                nodes[k].length = l;
                nodes[k].clearance = c;
                propagate(&mut nodes, &children, &edge_clearance, k, p.radius);
            }
        }
        // Try to reach the goal from the new node; track the best goal connection.
        if dist(new, goal) <= p.step {
            if let Some(ec) = edge_clearance(new, goal, p.radius) {
                let c = cost(nodes[id].length + dist(new, goal), nodes[id].clearance.min(ec));
                if best.is_none_or(|(_, bc)| c < bc) {
                    best = Some((id, c));
                }
            }
        }
        // Costs of the goal connection change with rewiring: re-evaluate the best one.
        if let Some((b, _)) = best {
            let ec = edge_clearance(nodes[b].p, goal, p.radius).unwrap_or(0.0);
            let c = cost(nodes[b].length + dist(nodes[b].p, goal), nodes[b].clearance.min(ec));
            best = Some((b, c));
            if c < last_improvement.1 * (1.0 - p.convergence) {
                last_improvement = (it, c);
            } else if it - last_improvement.0 >= p.patience {
                break;
            }
        }
    }
    let Some((b, c)) = best else { return Err(PlanError::NoPath { iterations: it }) };
    let mut points = vec![goal];
    let mut k = b;
    while k != usize::MAX {
        points.push(nodes[k].p);
        k = nodes[k].parent;
    }
    points.reverse();
    let length = points.windows(2).map(|w| dist(w[0], w[1])).sum();
    let min_clearance =
        points.windows(2).map(|w| edge_clearance(w[0], w[1], p.radius).unwrap_or(0.0)).fold(f64::INFINITY, f64::min);
    Ok(RrtPath { points, length, min_clearance, cost: c, iterations: it })
}

/// Resample a path every `spacing` metres (the waypoints γ of layer 2).
pub fn densify(points: &[P2], spacing: f64) -> Vec<P2> {
    let mut out = vec![points[0]];
    for w in points.windows(2) {
        let d = dist(w[0], w[1]);
        let n = (d / spacing).ceil().max(1.0) as usize;
        for k in 1..=n {
            out.push(lerp(w[0], w[1], k as f64 / n as f64));
        }
    }
    out
}

fn lerp(a: P2, b: P2, t: f64) -> P2 {
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
}

fn nearest(nodes: &[Node], q: P2) -> usize {
    let mut best = (0, f64::INFINITY);
    for (k, n) in nodes.iter().enumerate() {
        let d = (n.p[0] - q[0]).powi(2) + (n.p[1] - q[1]).powi(2);
        if d < best.1 {
            best = (k, d);
        }
    }
    best.0
}

/// The smallest clearance along a straight edge, or None if the disc hits the map.
/// Within `radius` of `start` (its escape zone) only the cells must be free, and those
/// samples do not count towards the clearance.
fn edge_clearance(grid: &OccupancyGrid, a: P2, b: P2, radius: f64, start: P2) -> Option<f64> {
    let n = (dist(a, b) / (grid.resolution * 0.5)).ceil().max(1.0) as usize;
    let mut min = f64::INFINITY;
    for k in 0..=n {
        let q = lerp(a, b, k as f64 / n as f64);
        let c = grid.clearance(q);
        if dist(q, start) < radius {
            if c <= 0.0 {
                return None;
            }
            continue;
        }
        if c < radius {
            return None;
        }
        min = min.min(c);
    }
    Some(min)
}

fn is_ancestor(nodes: &[Node], a: usize, mut k: usize) -> bool {
    while k != usize::MAX {
        if k == a {
            return true;
        }
        k = nodes[k].parent;
    }
    false
}

/// Recompute (length, clearance) of a rewired node's subtree.
fn propagate(
    nodes: &mut [Node],
    children: &[Vec<usize>],
    edge_clearance: &dyn Fn(P2, P2, f64) -> Option<f64>,
    root: usize,
    radius: f64,
) {
    let mut queue = VecDeque::from(children[root].clone());
    while let Some(k) = queue.pop_front() {
        let par = nodes[k].parent;
        let ec = edge_clearance(nodes[par].p, nodes[k].p, radius).unwrap_or(0.0);
        nodes[k].length = nodes[par].length + dist(nodes[par].p, nodes[k].p);
        nodes[k].clearance = nodes[par].clearance.min(ec);
        queue.extend(children[k].iter().copied());
    }
}

/// Whether start and goal are joined by free cells (flood fill): a blocked map fails at
/// once, with a clear reason, instead of running RRT* to its iteration cap.
fn connected(grid: &OccupancyGrid, start: P2, goal: P2, radius: f64) -> bool {
    let (Some(s), Some(g)) = (grid.cell_of(start), grid.cell_of(goal)) else { return false };
    let free = |i: usize, j: usize| grid.clearance(grid.cell_center(i, j)) >= radius;
    let mut seen = vec![false; grid.width * grid.height];
    let mut queue = VecDeque::from([s]);
    seen[s.1 * grid.width + s.0] = true;
    while let Some((i, j)) = queue.pop_front() {
        if (i, j) == g {
            return true;
        }
        for (di, dj) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
            let (ni, nj) = (i as i64 + di, j as i64 + dj);
            if ni < 0 || nj < 0 || ni as usize >= grid.width || nj as usize >= grid.height {
                continue;
            }
            let (ni, nj) = (ni as usize, nj as usize);
            if !seen[nj * grid.width + ni] && (free(ni, nj) || (ni, nj) == g) {
                seen[nj * grid.width + ni] = true;
                queue.push_back((ni, nj));
            }
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use mechanics::shapes::rectangle;

    fn moved(p: &[P2], dx: f64, dy: f64) -> Vec<P2> {
        p.iter().map(|q| [q[0] + dx, q[1] + dy]).collect()
    }

    /// A wall across the middle of a 2 m × 1 m room with a 0.25 m gap at the top.
    fn passage(gap: f64) -> OccupancyGrid {
        let wall_len = 1.0 - gap;
        let wall = moved(&rectangle(0.1, wall_len), 0.0, -0.5 + wall_len / 2.0);
        OccupancyGrid::from_polygons([-1.0, 1.0], [-0.5, 0.5], 0.02, &[wall], true)
    }

    #[test]
    fn finds_a_path_through_a_passage() {
        let g = passage(0.25);
        let r = plan(&g, [-0.7, -0.3], [0.7, -0.3], &RrtParams::default()).expect("a path");
        // It must go up through the gap (y > 0.25 − 0.125 near x = 0) and stay clear.
        let through = r.points.windows(2).any(|w| (w[0][0] < 0.0) != (w[1][0] < 0.0) && w[0][1].min(w[1][1]) > 0.2);
        assert!(through, "{:?}", r.points);
        assert!(r.min_clearance >= 0.07);
        for w in r.points.windows(2) {
            assert!(edge_clearance(&g, w[0], w[1], 0.07, r.points[0]).is_some());
        }
        // Straight-line lower bound: down-up detour is at least 1.4 + 2 · 0.5.
        assert!(r.length > 1.9 && r.length < 3.2, "{}", r.length);
    }

    #[test]
    fn a_blocked_map_fails_clearly_and_fast() {
        let g = passage(0.1); // gap narrower than the object
        let e = plan(&g, [-0.7, -0.3], [0.7, -0.3], &RrtParams::default()).unwrap_err();
        assert_eq!(e, PlanError::Disconnected);
        let e = plan(&g, [0.0, -0.3], [0.7, -0.3], &RrtParams::default()).unwrap_err();
        assert!(matches!(e, PlanError::InCollision { which: "start", .. }));
        let e = plan(&g, [0.7, -0.3], [0.0, -0.3], &RrtParams::default()).unwrap_err();
        assert!(matches!(e, PlanError::InCollision { which: "goal", .. }));
    }

    #[test]
    fn the_clearance_weight_moves_the_path_away_from_walls() {
        let g = passage(0.4);
        let base = RrtParams { seed: 3, ..RrtParams::default() };
        let short = plan(&g, [-0.7, -0.3], [0.7, -0.3], &RrtParams { lambda_clearance: 0.0, ..base.clone() }).unwrap();
        let safe = plan(&g, [-0.7, -0.3], [0.7, -0.3], &RrtParams { lambda_clearance: 0.05, ..base }).unwrap();
        assert!(safe.min_clearance >= short.min_clearance, "{} vs {}", safe.min_clearance, short.min_clearance);
    }

    #[test]
    fn an_object_against_a_wall_can_leave_it() {
        // 4 cm from the bottom wall: closer than the 7 cm disc allows, not in the wall.
        let g = passage(0.25);
        let start = [-0.7, -0.46];
        assert!(!g.disc_free(start, 0.07));
        let r = plan(&g, start, [0.7, -0.3], &RrtParams::default()).expect("a way out along the escape zone");
        assert!(r.min_clearance >= 0.07, "{}", r.min_clearance);
    }

    #[test]
    fn same_seed_same_path() {
        let g = passage(0.25);
        let a = plan(&g, [-0.7, -0.3], [0.7, -0.3], &RrtParams::default()).unwrap();
        let b = plan(&g, [-0.7, -0.3], [0.7, -0.3], &RrtParams::default()).unwrap();
        assert_eq!(a.points, b.points);
    }
}
