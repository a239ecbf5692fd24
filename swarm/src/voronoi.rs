//! A robot's own Voronoi cell, clipped to the rectangular arena Q (thesis §4.2.1, step
//! 1 of Lloyd's algorithm), computed locally from the neighbours' positions.
//!
//! The arena rectangle is clipped by the bisector half-plane of each other robot in
//! order of distance; once the next robot is farther than twice the cell's radius about
//! its generator, no farther robot can cut the cell, so a large frame costs a sort, not
//! a clip per robot. Edges remember which bisector made them: those robots are the
//! Voronoi neighbours (for consensus).

use crate::P2;

/// A convex cell and the robots whose bisectors bound it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Cell {
    /// Counter-clockwise vertices; empty if the robot's cell misses Q.
    pub polygon: Vec<P2>,
    pub neighbours: Vec<usize>,
}

/// Reusable buffers, so an agent's per-tick cell allocates nothing once warm.
#[derive(Debug, Default)]
pub struct Workspace {
    order: Vec<(f64, usize)>,
    a: Vec<(P2, Option<usize>)>,
    b: Vec<(P2, Option<usize>)>,
}

/// Clips `poly` to {q : n·q ≤ c}; the new edge carries `label`.
fn clip(poly: &[(P2, Option<usize>)], n: P2, c: f64, label: usize, out: &mut Vec<(P2, Option<usize>)>) {
    out.clear();
    let len = poly.len();
    for k in 0..len {
        let (p, lp) = poly[k];
        let (q, _) = poly[(k + 1) % len];
        let dp = n[0] * p[0] + n[1] * p[1] - c;
        let dq = n[0] * q[0] + n[1] * q[1] - c;
        let cut = |t: f64| [p[0] + (q[0] - p[0]) * t, p[1] + (q[1] - p[1]) * t];
        if dp <= 0.0 {
            out.push((p, lp));
            if dq > 0.0 {
                out.push((cut(dp / (dp - dq)), Some(label)));
            }
        } else if dq <= 0.0 {
            out.push((cut(dp / (dp - dq)), lp));
        }
    }
}

/// The Voronoi cell of `points[i]` within the arena `[x_min, x_max, y_min, y_max]`.
pub fn cell(i: usize, points: &[P2], arena: [f64; 4], ws: &mut Workspace) -> Cell {
    let mut out = Cell::default();
    cell_into(i, points, arena, ws, &mut out);
    out
}

/// [`cell`] into a caller's buffers.
pub fn cell_into(i: usize, points: &[P2], arena: [f64; 4], ws: &mut Workspace, out: &mut Cell) {
    let p = points[i];
    let [x0, x1, y0, y1] = arena;
    ws.a.clear();
    ws.a.extend([([x0, y0], None), ([x1, y0], None), ([x1, y1], None), ([x0, y1], None)]);
    ws.order.clear();
    ws.order
        .extend(points.iter().enumerate().filter(|(j, _)| *j != i).map(|(j, q)| ((q[0] - p[0]).hypot(q[1] - p[1]), j)));
    ws.order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let radius =
        |poly: &[(P2, Option<usize>)]| poly.iter().map(|(v, _)| (v[0] - p[0]).hypot(v[1] - p[1])).fold(0.0, f64::max);
    let mut r = radius(&ws.a);
    for k in 0..ws.order.len() {
        let (d, j) = ws.order[k];
        if d > 2.0 * r {
            break;
        }
        if d < 1e-12 {
            continue; // coincident robots: no bisector; they share the cell
        }
        let q = points[j];
        let n = [q[0] - p[0], q[1] - p[1]];
        let m = [(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0];
        clip(&ws.a, n, n[0] * m[0] + n[1] * m[1], j, &mut ws.b);
        std::mem::swap(&mut ws.a, &mut ws.b);
        if ws.a.len() < 3 {
            break;
        }
        r = radius(&ws.a);
    }
    out.polygon.clear();
    out.neighbours.clear();
    if ws.a.len() < 3 {
        return;
    }
    let len = ws.a.len();
    for k in 0..len {
        let (v, label) = ws.a[k];
        out.polygon.push(v);
        let w = ws.a[(k + 1) % len].0;
        if let Some(j) = label {
            if (w[0] - v[0]).hypot(w[1] - v[1]) > 1e-12 && !out.neighbours.contains(&j) {
                out.neighbours.push(j);
            }
        }
    }
    out.neighbours.sort_unstable();
}

#[cfg(test)]
mod tests {
    use super::*;
    use mechanics::geometry::signed_area;

    const Q: [f64; 4] = [-1.0, 1.0, -1.0, 1.0];

    #[test]
    fn four_robots_in_quadrants_get_the_quadrants() {
        let pts = [[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]];
        let mut ws = Workspace::default();
        for i in 0..4 {
            let c = cell(i, &pts, Q, &mut ws);
            assert!((signed_area(&c.polygon) - 1.0).abs() < 1e-12, "{c:?}");
            // Quadrant neighbours share an edge; the diagonal one only a corner.
            assert_eq!(c.neighbours.len(), 2, "{c:?}");
            assert!(!c.neighbours.contains(&((i + 2) % 4)));
        }
    }

    #[test]
    fn cells_tile_the_arena() {
        // A pseudo-random cloud: the cells' areas add up to Q's.
        let pts: Vec<P2> = (0..40)
            .map(|k| {
                let t = k as f64 * 2.399_963;
                let r = 0.9 * ((k as f64 + 0.5) / 40.0).sqrt();
                [r * t.cos(), r * t.sin()]
            })
            .collect();
        let mut ws = Workspace::default();
        let total: f64 = (0..pts.len()).map(|i| signed_area(&cell(i, &pts, Q, &mut ws).polygon)).sum();
        assert!((total - 4.0).abs() < 1e-9, "{total}");
        // Symmetric neighbour relation.
        let cells: Vec<Cell> = (0..pts.len()).map(|i| cell(i, &pts, Q, &mut ws)).collect();
        for (i, c) in cells.iter().enumerate() {
            for &j in &c.neighbours {
                assert!(cells[j].neighbours.contains(&i), "{i} -> {j} not mutual");
            }
        }
    }

    #[test]
    fn coincident_and_outside_robots_give_no_nan() {
        let pts = [[0.2, 0.2], [0.2, 0.2], [-0.5, 0.0]];
        let mut ws = Workspace::default();
        let c = cell(0, &pts, Q, &mut ws);
        assert!(c.polygon.iter().all(|v| v[0].is_finite() && v[1].is_finite()));
        assert!(signed_area(&c.polygon) > 0.0);
        // A robot far outside Q, with another inside between it and Q: its cell misses Q.
        let pts = [[5.0, 0.0], [0.0, 0.0]];
        let c = cell(0, &pts, Q, &mut ws);
        assert!(c.polygon.is_empty());
        let c = cell(1, &pts, Q, &mut ws);
        assert!((signed_area(&c.polygon) - 4.0).abs() < 1e-12);
    }
}
