//! Routes for the robot alone (positioning, thesis §2.5 S3): A* on the occupancy grid for
//! a disc that must also keep clear of the object, shortened by line-of-sight.

use crate::grid::OccupancyGrid;
use crate::Open;
use mechanics::geometry as geo;
use mechanics::P2;
use std::collections::BinaryHeap;

/// A disc of `radius` placed at `p` is clear of the map and of `keep_out` (a polygon
/// in world coordinates, e.g. the object).
pub fn disc_clear(grid: &OccupancyGrid, keep_out: &[P2], p: P2, radius: f64) -> bool {
    grid.disc_free(p, radius) && (keep_out.is_empty() || !geo::disc_overlaps_polygon(p, radius, keep_out))
}

/// Shortest 8-connected route from `from` to `to` for a disc, then shortened: `None` if
/// the goal cannot be reached. The start may be in contact with `keep_out` (the robot
/// leaves the object's side): cells within `radius` of the start are always allowed.
pub fn route(grid: &OccupancyGrid, keep_out: &[P2], from: P2, to: P2, radius: f64) -> Option<Vec<P2>> {
    let (s, g) = (grid.cell_of(from)?, grid.cell_of(to)?);
    let w = grid.width;
    let idx = |c: (usize, usize)| c.1 * w + c.0;
    let free = |c: (usize, usize)| {
        let p = grid.cell_center(c.0, c.1);
        geo::dist(p, from) <= radius || disc_clear(grid, keep_out, p, radius)
    };
    if !disc_clear(grid, keep_out, to, radius) {
        return None;
    }
    let mut g_cost = vec![f64::INFINITY; w * grid.height];
    let mut parent = vec![usize::MAX; w * grid.height];
    let mut open = BinaryHeap::new();
    g_cost[idx(s)] = 0.0;
    let h = |c: (usize, usize)| geo::dist(grid.cell_center(c.0, c.1), to);
    open.push(Open(h(s), idx(s)));
    while let Some(Open(_, k)) = open.pop() {
        let c = (k % w, k / w);
        if c == g {
            let mut cells = vec![to];
            let mut q = parent[k];
            while q != usize::MAX {
                cells.push(grid.cell_center(q % w, q / w));
                q = parent[q];
            }
            cells.pop(); // the start cell's centre: start from the exact position instead
            cells.push(from);
            cells.reverse();
            return Some(shorten(grid, keep_out, &cells, radius, from));
        }
        for (di, dj) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
            let (ni, nj) = (c.0 as i64 + di, c.1 as i64 + dj);
            if ni < 0 || nj < 0 || ni as usize >= w || nj as usize >= grid.height {
                continue;
            }
            let n = (ni as usize, nj as usize);
            if !free(n) {
                continue;
            }
            let step = grid.resolution * if di != 0 && dj != 0 { std::f64::consts::SQRT_2 } else { 1.0 };
            let ng = g_cost[k] + step;
            if ng < g_cost[idx(n)] {
                g_cost[idx(n)] = ng;
                parent[idx(n)] = k;
                open.push(Open(ng + h(n), idx(n)));
            }
        }
    }
    None
}

/// Drop waypoints while the straight segment between the kept ones stays clear.
fn shorten(grid: &OccupancyGrid, keep_out: &[P2], pts: &[P2], radius: f64, from: P2) -> Vec<P2> {
    let clear = |a: P2, b: P2| {
        let n = (geo::dist(a, b) / (grid.resolution * 0.5)).ceil().max(1.0) as usize;
        (0..=n).all(|k| {
            let t = k as f64 / n as f64;
            let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
            geo::dist(p, from) <= radius || disc_clear(grid, keep_out, p, radius)
        })
    };
    let mut out = vec![pts[0]];
    let mut i = 0;
    while i + 1 < pts.len() {
        let mut j = pts.len() - 1;
        while j > i + 1 && !clear(pts[i], pts[j]) {
            j -= 1;
        }
        out.push(pts[j]);
        i = j;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use mechanics::shapes::rectangle;

    #[test]
    fn routes_around_the_object_and_a_wall() {
        let wall: Vec<P2> = rectangle(0.1, 0.8).iter().map(|p| [p[0], p[1] - 0.2]).collect();
        let g = OccupancyGrid::from_polygons([-1.0, 1.0], [-0.8, 0.8], 0.02, &[wall], true);
        let object: Vec<P2> = rectangle(0.09, 0.09).iter().map(|p| [p[0] - 0.5, p[1]]).collect();
        let r = route(&g, &object, [-0.7, 0.0], [0.5, -0.3], 0.045).expect("a route");
        // Every point and segment clear; it goes over the wall's top (y > 0.2).
        for w in r.windows(2) {
            for k in 0..=20 {
                let t = k as f64 / 20.0;
                let p = [w[0][0] + t * (w[1][0] - w[0][0]), w[0][1] + t * (w[1][1] - w[0][1])];
                assert!(disc_clear(&g, &object, p, 0.045), "{p:?}");
            }
        }
        assert!(r.iter().any(|p| p[1] > 0.2));
        assert_eq!(*r.last().unwrap(), [0.5, -0.3]);
        // A goal inside the wall has no route.
        assert!(route(&g, &object, [-0.7, 0.0], [0.0, -0.3], 0.045).is_none());
    }
}
