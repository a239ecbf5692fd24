//! Occupancy grid of the map, its Euclidean distance transform (clearance), and
//! collision tests of footprints against it (parry2d for the exact polygon–cell test).

use mechanics::geometry as geo;
use mechanics::P2;
use parry2d_f64::math::{Pose, Vector};
use parry2d_f64::query;
use parry2d_f64::shape::{ConvexPolygon, Cuboid};

#[derive(Clone, Debug)]
pub struct OccupancyGrid {
    /// Lower-left corner of cell (0, 0), m.
    pub origin: P2,
    /// Cell side, m.
    pub resolution: f64,
    pub width: usize,
    pub height: usize,
    occupied: Vec<bool>,
    /// Distance from each cell's centre to the nearest occupied cell's centre, m.
    clearance: Vec<f64>,
}

impl OccupancyGrid {
    /// Rasterise the rectangle `x` × `y` at `resolution`: a cell is occupied when its
    /// square overlaps one of the polygons; with `walls` the ring of cells just outside
    /// the rectangle is occupied too (the grid gets a one-cell border).
    pub fn from_polygons(x: [f64; 2], y: [f64; 2], resolution: f64, obstacles: &[Vec<P2>], walls: bool) -> Self {
        let border = if walls { 1 } else { 0 };
        let width = ((x[1] - x[0]) / resolution).ceil() as usize + 2 * border;
        let height = ((y[1] - y[0]) / resolution).ceil() as usize + 2 * border;
        let origin = [x[0] - border as f64 * resolution, y[0] - border as f64 * resolution];
        let mut g = OccupancyGrid {
            origin,
            resolution,
            width,
            height,
            occupied: vec![false; width * height],
            clearance: vec![0.0; width * height],
        };
        for j in 0..height {
            for i in 0..width {
                let on_border = walls && (i == 0 || j == 0 || i + 1 == width || j + 1 == height);
                let sq = g.cell_square(i, j);
                let hit = on_border || obstacles.iter().any(|p| geo::polygons_overlap(&sq, p));
                g.occupied[j * width + i] = hit;
            }
        }
        g.compute_clearance();
        g
    }

    fn cell_square(&self, i: usize, j: usize) -> Vec<P2> {
        let (x0, y0) = (self.origin[0] + i as f64 * self.resolution, self.origin[1] + j as f64 * self.resolution);
        let r = self.resolution;
        vec![[x0, y0], [x0 + r, y0], [x0 + r, y0 + r], [x0, y0 + r]]
    }

    pub fn cell_center(&self, i: usize, j: usize) -> P2 {
        [self.origin[0] + (i as f64 + 0.5) * self.resolution, self.origin[1] + (j as f64 + 0.5) * self.resolution]
    }

    /// The cell holding a point, if inside the grid.
    pub fn cell_of(&self, p: P2) -> Option<(usize, usize)> {
        let i = ((p[0] - self.origin[0]) / self.resolution).floor();
        let j = ((p[1] - self.origin[1]) / self.resolution).floor();
        (i >= 0.0 && j >= 0.0 && (i as usize) < self.width && (j as usize) < self.height)
            .then_some((i as usize, j as usize))
    }

    pub fn is_occupied(&self, i: usize, j: usize) -> bool {
        self.occupied[j * self.width + i]
    }

    /// Occupied cell centres (for controllers that treat cells as disc obstacles).
    pub fn occupied_centres(&self) -> Vec<P2> {
        (0..self.height)
            .flat_map(|j| (0..self.width).map(move |i| (i, j)))
            .filter(|&(i, j)| self.is_occupied(i, j))
            .map(|(i, j)| self.cell_center(i, j))
            .collect()
    }

    /// A lower bound on the distance from `p` to the occupied region, m (0 outside the
    /// grid or in an occupied cell). Exact to within one cell diagonal.
    pub fn clearance(&self, p: P2) -> f64 {
        match self.cell_of(p) {
            Some((i, j)) if !self.is_occupied(i, j) => {
                (self.clearance[j * self.width + i] - self.resolution * std::f64::consts::SQRT_2).max(0.0)
            }
            _ => 0.0,
        }
    }

    /// Whether a disc is free of occupied cells (conservative by one cell diagonal).
    pub fn disc_free(&self, c: P2, r: f64) -> bool {
        self.clearance(c) >= r
    }

    /// Whether a convex polygon placed at (x, y, θ) overlaps an occupied cell: the
    /// clearance decides the clear cases, parry's exact test the rest.
    pub fn polygon_collides(&self, outline: &[P2], pose: [f64; 3]) -> bool {
        let reach = outline.iter().map(|p| geo::norm(*p)).fold(0.0, f64::max);
        let c = [pose[0], pose[1]];
        let Some((ci, cj)) = self.cell_of(c) else { return true };
        if self.is_occupied(ci, cj) {
            return true;
        }
        if self.clearance(c) > reach {
            return false;
        }
        let pts: Vec<Vector> = outline.iter().map(|p| Vector::new(p[0], p[1])).collect();
        let Some(poly) = ConvexPolygon::from_convex_hull(&pts) else { return true };
        let at = Pose::new(Vector::new(pose[0], pose[1]), pose[2]);
        let half = self.resolution / 2.0;
        let cell = Cuboid::new(Vector::new(half, half));
        let span = (reach / self.resolution).ceil() as isize + 1;
        for dj in -span..=span {
            for di in -span..=span {
                let (i, j) = (ci as isize + di, cj as isize + dj);
                if i < 0 || j < 0 || i as usize >= self.width || j as usize >= self.height {
                    return true; // the footprint leaves the map
                }
                let (i, j) = (i as usize, j as usize);
                if !self.is_occupied(i, j) {
                    continue;
                }
                let cc = self.cell_center(i, j);
                let cell_at = Pose::new(Vector::new(cc[0], cc[1]), 0.0);
                if query::intersection_test(&at, &poly, &cell_at, &cell).map_or(true, |h| h.intersecting) {
                    return true;
                }
            }
        }
        false
    }

    /// Exact Euclidean distance transform of the occupied cells' centres
    /// (Felzenszwalb–Huttenlocher, one pass over rows and one over columns).
    fn compute_clearance(&mut self) {
        let (w, h) = (self.width, self.height);
        let inf = 1e20;
        let mut d2: Vec<f64> = self.occupied.iter().map(|&o| if o { 0.0 } else { inf }).collect();
        let mut f = vec![0.0; w.max(h)];
        let mut out = vec![0.0; w.max(h)];
        for j in 0..h {
            f[..w].copy_from_slice(&d2[j * w..(j + 1) * w]);
            edt_1d(&f[..w], &mut out[..w]);
            d2[j * w..(j + 1) * w].copy_from_slice(&out[..w]);
        }
        for i in 0..w {
            for j in 0..h {
                f[j] = d2[j * w + i];
            }
            edt_1d(&f[..h], &mut out[..h]);
            for j in 0..h {
                d2[j * w + i] = out[j];
            }
        }
        let r = self.resolution;
        self.clearance = d2.iter().map(|&v| if v >= inf { 1e6 } else { v.sqrt() * r }).collect();
    }
}

/// 1-D squared distance transform of a sampled function (lower envelope of parabolas).
fn edt_1d(f: &[f64], d: &mut [f64]) {
    let n = f.len();
    let mut v = vec![0usize; n];
    let mut z = vec![0.0; n + 1];
    let mut k = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    let inf = 1e20;
    for q in 1..n {
        loop {
            let p = v[k];
            let s = if f[q] >= inf && f[p] >= inf {
                f64::INFINITY
            } else {
                ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64))
            };
            if s <= z[k] && k > 0 {
                k -= 1;
                continue;
            }
            if s <= z[k] {
                v[0] = q;
                z[1] = f64::INFINITY;
                break;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        *dq = if f[p] >= inf { inf } else { (q as f64 - p as f64).powi(2) + f[p] };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mechanics::shapes::{rectangle, regular_polygon};

    fn moved(p: &[P2], dx: f64, dy: f64) -> Vec<P2> {
        p.iter().map(|q| [q[0] + dx, q[1] + dy]).collect()
    }

    #[test]
    fn clearance_matches_brute_force() {
        let obstacles = vec![moved(&rectangle(0.2, 0.4), 0.3, 0.1), moved(&regular_polygon(12, 0.1), -0.4, -0.3)];
        let g = OccupancyGrid::from_polygons([-1.0, 1.0], [-0.8, 0.8], 0.02, &obstacles, true);
        let occ = g.occupied_centres();
        for (i, j) in [(5, 7), (40, 40), (80, 20), (60, 70), (33, 12)] {
            if g.is_occupied(i, j) {
                continue;
            }
            let c = g.cell_center(i, j);
            let brute = occ.iter().map(|o| geo::dist(*o, c)).fold(f64::INFINITY, f64::min);
            assert!((g.clearance[j * g.width + i] - brute).abs() < 1e-9, "({i},{j})");
        }
    }

    #[test]
    fn polygon_collision_against_a_box() {
        let obstacles = vec![moved(&rectangle(0.2, 0.2), 0.0, 0.0)];
        let g = OccupancyGrid::from_polygons([-1.0, 1.0], [-1.0, 1.0], 0.01, &obstacles, true);
        let sq = rectangle(0.09, 0.09);
        assert!(g.polygon_collides(&sq, [0.0, 0.0, 0.0],));
        assert!(g.polygon_collides(&sq, [0.14, 0.0, 0.0]), "overlaps by 0.5 cm");
        assert!(!g.polygon_collides(&sq, [0.165, 0.0, 0.0]), "2 cm clear");
        // Rotated by 45° its half-diagonal 6.4 cm reaches the box from 0.165.
        assert!(g.polygon_collides(&sq, [0.155, 0.0, std::f64::consts::FRAC_PI_4]));
        // Off the map.
        assert!(g.polygon_collides(&sq, [0.98, 0.0, 0.0]));
    }
}
