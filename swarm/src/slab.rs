//! Moments of the task density over a convex cell, thesis (4.1)–(4.3), by slabs: whitened,
//! the Gaussian is the standard normal e^(−|v|²/2), which separates in any orthonormal
//! frame. In a frame whose x-axis points from the Gaussian's centre to the cell's nearest
//! point, the cell is a union of slabs x ∈ [x_k, x_k+1] between its vertices, each bounded
//! by two lines y_lo(x) ≤ y ≤ y_hi(x); the y-integral is exact (the normal CDF Φ and
//! density), the x-integral an 8-point Gauss–Legendre rule on panels graded to the weight.
//!
//! Hand-written because no crate integrates a Gaussian over a polygon; it replaces the
//! two-dimensional adaptive quadrature ([`crate::centroid::adaptive_moments`], kept as the
//! reference it is tested against) for speed: a far cell's weight is a boundary layer of
//! thickness σ²/D along its nearest edge, which triangles resolve only by the hundred,
//! while one direction treated exactly leaves a 1-D layer that geometric panels resolve in
//! a few. Weights are relative to the cell's largest, as there, so a cell 10 m from the
//! density still has a finite centroid.

use crate::centroid::Moments;
use crate::density::Gaussian;
use crate::P2;
use mechanics::geometry as geo;

/// Gauss–Legendre, 8 points on [−1, 1]: nodes (positive half) and weights.
const GL_X: [f64; 4] =
    [0.183_434_642_495_649_8, 0.525_532_409_916_329, 0.796_666_477_413_626_7, 0.960_289_856_497_536_3];
const GL_W: [f64; 4] =
    [0.362_683_783_378_362, 0.313_706_645_877_887_3, 0.222_381_034_453_374_5, 0.101_228_536_290_376_3];

/// Weights below e^−CUT of the cell's largest are left out (e^−40 ≈ 4e−18).
const CUT: f64 = 40.0;

/// Panel width where the weight is a Gaussian of unit scale (near the peak).
const NEAR_PANEL: f64 = 2.0;

/// Beyond |y| = BAND the normal's tail is below e^−40: Φ is 0 or 1 there.
const BAND: f64 = 9.0;

/// The width of the panel that starts at `x` in slab `sl`. Graded to the weight: width
/// 1/D at the nearest point of a far cell (D > 1), doubling away from it (the weight
/// falls by e^−D per 1/D there), at most NEAR_PANEL; and no wider than 1/|m| where a bounding
/// line y = y0 + m (x − x0) crosses the band |y| ≤ BAND, where Φ(y(x)) turns from 0 to 1
/// over 1/|m| in x. A panel ends where a line enters the band.
fn panel(x: f64, xref: f64, sl: &Slab) -> f64 {
    let mut w = if xref > 1.0 { (x - xref + 1.0 / xref).clamp(1.0 / xref, NEAR_PANEL) } else { NEAR_PANEL };
    for (y0, m) in [sl.lo, sl.hi] {
        if m.abs() * w <= NEAR_PANEL {
            continue;
        }
        let (e0, e1) = (sl.x0 + (-BAND - y0) / m, sl.x0 + (BAND - y0) / m);
        let (enter, leave) = (e0.min(e1), e0.max(e1));
        // (A panel to a band's edge closer than 1e-12 would not advance x: go on into it.)
        if x < enter - 1e-12 * (1.0 + x.abs()) {
            w = w.min(enter - x);
        } else if x < leave {
            w = w.min(NEAR_PANEL / m.abs());
        }
    }
    // A line steep enough to leave no room would stall the sweep: a floor relative to x.
    w.max(1e-12 * (1.0 + x.abs()))
}

/// Vertices a cell may have here (a Voronoi cell clipped to the arena has far fewer);
/// a larger cell returns `None` and the caller falls back.
pub const MAX_VERTICES: usize = 64;

/// 1 − Φ(y), accurate in the upper tail.
fn phi_c(y: f64) -> f64 {
    0.5 * libm::erfc(y * std::f64::consts::FRAC_1_SQRT_2)
}

/// Φ(hi) − Φ(lo) for lo ≤ hi, without cancellation: by erfc in either tail, by erf near
/// the centre (where a narrow interval is a difference of two small, accurate values).
fn normal_mass(lo: f64, hi: f64) -> f64 {
    if lo >= 0.5 {
        phi_c(lo) - phi_c(hi)
    } else if hi <= -0.5 {
        phi_c(-hi) - phi_c(-lo)
    } else {
        let r = std::f64::consts::FRAC_1_SQRT_2;
        0.5 * (libm::erf(hi * r) - libm::erf(lo * r))
    }
}

/// e^(−lo²/2) − e^(−hi²/2) (= √(2π) ∫ y φ(y) dy over [lo, hi]), without cancellation.
/// Factored at the end nearer 0, so that the factor's exponent is never positive.
fn normal_moment(lo: f64, hi: f64) -> f64 {
    if lo.abs() <= hi.abs() {
        -(-lo * lo / 2.0).exp() * (-(hi - lo) * (hi + lo) / 2.0).exp_m1()
    } else {
        (-hi * hi / 2.0).exp() * (-(lo - hi) * (lo + hi) / 2.0).exp_m1()
    }
}

/// A slab [x0, x1] of the cell and its two bounding lines y = y0 + m (x − x0).
#[derive(Clone, Copy, Default)]
struct Slab {
    x0: f64,
    x1: f64,
    lo: (f64, f64),
    hi: (f64, f64),
}

/// The moments of `g` over the convex polygon `poly` (either winding), scaled by
/// exp(+min exponent over the cell) as [`crate::centroid::adaptive_moments`]'s are.
/// `None` when the polygon has more than [`MAX_VERTICES`] vertices or is not convex.
pub fn moments(poly: &[P2], g: &Gaussian) -> Option<Moments> {
    integrate(poly, g).map(|(m, _)| m)
}

/// [`moments`] and the exponent they are scaled by (the cell's smallest).
fn integrate(poly: &[P2], g: &Gaussian) -> Option<(Moments, f64)> {
    let n = poly.len();
    if n > MAX_VERTICES {
        return None;
    }
    if n < 3 {
        return Some((Moments::default(), 0.0));
    }
    // Whitening: B = L Lᵀ (Cholesky), v = √2 Lᵀ (q − c) makes the exponent |v|²/2.
    let f = g.form();
    let l11 = f.a.sqrt();
    let l21 = f.b / l11;
    let l22 = (f.c - l21 * l21).sqrt();
    let s = std::f64::consts::SQRT_2;
    let mut v = [[0.0; 2]; MAX_VERTICES];
    for (vi, q) in v.iter_mut().zip(poly) {
        let (dx, dy) = (q[0] - f.center[0], q[1] - f.center[1]);
        *vi = [s * (l11 * dx + l21 * dy), s * l22 * dy];
    }
    let v = &mut v[..n];
    // Non-finite input (or a Cholesky factor lost to an extreme σ ratio) and non-convex
    // cells go to the caller's fallback.
    if v.iter().any(|p| !(p[0].is_finite() && p[1].is_finite())) {
        return None;
    }
    // A cell without area has no centroid (as the adaptive quadrature finds).
    let extent = v.iter().fold(0.0f64, |e, q| e.max((q[0] - v[0][0]).abs()).max((q[1] - v[0][1]).abs()));
    if 2.0 * geo::signed_area(v).abs() <= 1e-14 * extent * extent {
        return Some((Moments::default(), 0.0));
    }
    if !geo::is_convex(v) {
        return None;
    }
    // The frame: x along the direction to the nearest point (any, if the centre is inside).
    let (d, axis) = nearest(v);
    let (ux, uy) = (axis, [-axis[1], axis[0]]);
    for p in v.iter_mut() {
        *p = [p[0] * ux[0] + p[1] * ux[1], p[0] * uy[0] + p[1] * uy[1]];
    }
    let xref = d;
    let reach = (xref * xref + 2.0 * CUT).sqrt();
    let (mut m0, mut mx, mut my) = (0.0, 0.0, 0.0);
    let mut slabs = [Slab::default(); MAX_VERTICES];
    let k = slabs_of(v, &mut slabs)?;
    for sl in &slabs[..k] {
        let (a, b) = (sl.x0.max(-reach), sl.x1.min(reach));
        if a >= b {
            continue;
        }
        let mut x = a;
        while x < b {
            let x1 = (x + panel(x, xref, sl)).min(b);
            let (mid, half) = ((x + x1) / 2.0, (x1 - x) / 2.0);
            for (t, wt) in GL_X.iter().zip(GL_W) {
                for xn in [mid - half * t, mid + half * t] {
                    let weight = (-(xn - xref) * (xn + xref) / 2.0).exp() * wt * half;
                    let ylo = sl.lo.0 + sl.lo.1 * (xn - sl.x0);
                    let yhi = sl.hi.0 + sl.hi.1 * (xn - sl.x0);
                    if ylo < -BAND && yhi > BAND {
                        // The whole normal: Φ = 1 and no y-moment, to e^−40.
                        m0 += weight;
                        mx += weight * xn;
                        continue;
                    }
                    let mass = normal_mass(ylo, yhi);
                    m0 += weight * mass;
                    mx += weight * mass * xn;
                    my += weight * normal_moment(ylo, yhi);
                }
            }
            x = x1;
        }
    }
    let my = my / (2.0 * std::f64::consts::PI).sqrt();
    if m0.is_nan() || m0 <= 0.0 {
        return Some((Moments::default(), 0.0));
    }
    // Back to the plane: v = x ux + y uy, q = c + L⁻ᵀ v / √2; dq = dv / (2 det L).
    let (cx, cy) = (mx / m0, my / m0);
    let (vx, vy) = (cx * ux[0] + cy * uy[0], cx * ux[1] + cy * uy[1]);
    let dy = vy / (s * l22);
    let dx = (vx / s - l21 * dy) / l11;
    let mass = (2.0 * std::f64::consts::PI).sqrt() * m0 / (2.0 * l11 * l22);
    let c = [f.center[0] + dx, f.center[1] + dy];
    Some((Moments { mass, mx: mass * c[0], my: mass * c[1] }, xref * xref / 2.0))
}

/// The distance from the origin to the convex polygon `v` and the unit direction to its
/// nearest point ((0, [1, 0]) when the origin is inside).
fn nearest(v: &[P2]) -> (f64, P2) {
    if geo::contains(v, [0.0, 0.0]) {
        return (0.0, [1.0, 0.0]);
    }
    let n = v.len();
    let mut best = (f64::INFINITY, [1.0, 0.0]);
    for i in 0..n {
        let c = geo::closest_on_segment([0.0, 0.0], v[i], v[(i + 1) % n]);
        let d = geo::norm(c);
        if d < best.0 {
            best = (d, if d > 0.0 { [c[0] / d, c[1] / d] } else { [1.0, 0.0] });
        }
    }
    best
}

/// The slabs of a convex polygon between its vertices' x, each with its lower and upper
/// edge; returns how many were written, `None` if a slab is not crossed by exactly two
/// edges (a star polygon turns one way at every vertex but is not convex).
fn slabs_of(v: &[P2], out: &mut [Slab; MAX_VERTICES]) -> Option<usize> {
    let n = v.len();
    let mut xs = [0.0; MAX_VERTICES];
    for (x, p) in xs.iter_mut().zip(v) {
        *x = p[0];
    }
    let xs = &mut xs[..n];
    xs.sort_unstable_by(f64::total_cmp);
    let mut k = 0;
    for j in 0..n - 1 {
        let (x0, x1) = (xs[j], xs[j + 1]);
        if x1 - x0 <= 1e-15 * (1.0 + x0.abs()) {
            continue;
        }
        let xm = (x0 + x1) / 2.0;
        // The two edges that cross x = xm.
        let mut lines = [(0.0, 0.0); 2];
        let mut found = 0;
        for i in 0..n {
            let (p, q) = (v[i], v[(i + 1) % n]);
            if (p[0] - xm) * (q[0] - xm) < 0.0 {
                if found == 2 {
                    return None;
                }
                let m = (q[1] - p[1]) / (q[0] - p[0]);
                lines[found] = (p[1] + m * (x0 - p[0]), m);
                found += 1;
            }
        }
        if found < 2 {
            return None;
        }
        let at = |l: (f64, f64)| l.0 + l.1 * (xm - x0);
        let (lo, hi) = if at(lines[0]) <= at(lines[1]) { (lines[0], lines[1]) } else { (lines[1], lines[0]) };
        out[k] = Slab { x0, x1, lo, hi };
        k += 1;
    }
    Some(k)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against 20-digit references computed another way (`scripts/centroid_reference.py`:
    /// in the plane's own coordinates, the y-integral closed, the x-integral by tanh-sinh
    /// quadrature): 24 cells through the peak, beside it and up to 4 m away, 5 cm to 3 m
    /// across. A wrong frame, slab or panel grading moves a centroid by millimetres.
    #[test]
    fn matches_independent_references() {
        let text = include_str!("../tests/centroid_reference.csv");
        let (mut worst_c, mut worst_m) = (0.0f64, 0.0f64);
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>().unwrap();
            let g = Gaussian { center: [num(4), num(5)], sigma_x: num(1), sigma_y: num(2), theta: num(3) };
            let poly: Vec<P2> = f[9]
                .split(' ')
                .map(|v| {
                    let (x, y) = v.split_once(':').unwrap();
                    [x.parse().unwrap(), y.parse().unwrap()]
                })
                .collect();
            let (m, shift) = integrate(&poly, &g).unwrap();
            let c = [m.mx / m.mass, m.my / m.mass];
            let e = (c[0] - num(7)).hypot(c[1] - num(8));
            let log_mass = m.mass.ln() - shift;
            let de = (log_mass - num(6)).abs();
            worst_c = worst_c.max(e);
            worst_m = worst_m.max(de);
            // The far references' masses are good to about 2e-9 (case 7 at exponent 780:
            // 2.2e-9 off with the script's 400 pieces, 2e-11 with 1200); their centroids
            // and the near cells' masses to better than 1e-10.
            assert!(
                e < 1e-10 && de < 5e-9,
                "case {}: centroid {c:?} off by {e:e} m, log mass {log_mass} vs {}",
                f[0],
                f[6]
            );
        }
        eprintln!("largest centroid error {worst_c:.1e} m, log-mass error {worst_m:.1e}");
    }

    /// What the slabs refuse goes to the fallback, and a cell without area has no mass.
    #[test]
    fn refuses_what_it_cannot_integrate() {
        let g = Gaussian { center: [0.0, 0.0], sigma_x: 1.0, sigma_y: 1.0, theta: 0.0 };
        // A pentagram turns one way at every vertex but crosses itself.
        let star: Vec<P2> = (0..5)
            .map(|k| {
                let a = k as f64 * 4.0 * std::f64::consts::PI / 5.0;
                [0.5 * a.cos(), 0.5 * a.sin()]
            })
            .collect();
        assert!(moments(&star, &g).is_none());
        assert!(moments(&[[0.0, 0.0], [f64::NAN, 1.0], [1.0, 1.0]], &g).is_none());
        // σ ratio 1e8: the Cholesky factor is lost to cancellation at some angles.
        for k in 0..200 {
            let g = Gaussian { center: [0.0, 0.0], sigma_x: 1e-3, sigma_y: 1e5, theta: k as f64 * 0.0157 };
            if let Some(m) = moments(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], &g) {
                assert!(m.mass.is_finite() && m.mx.is_finite() && m.my.is_finite(), "θ {}: {m:?}", g.theta);
            }
        }
        let g = Gaussian { center: [0.0, 0.0], sigma_x: 0.1, sigma_y: 0.07, theta: 0.4 };
        let collinear = [[0.3, 0.1], [0.7, 0.5], [1.1, 0.9], [0.5, 0.3]];
        assert_eq!(moments(&collinear, &g), Some(Moments::default()));
        assert!(crate::centroid::centroid(&collinear, &g).is_none());
    }

    #[test]
    fn the_rule_and_the_tails() {
        // Gauss–Legendre 8 integrates degree 15 exactly: ∫ x¹⁴ = 2/15 on [−1, 1].
        let (mut s, mut w) = (0.0, 0.0);
        for (x, wt) in GL_X.iter().zip(GL_W) {
            s += 2.0 * wt * x.powi(14);
            w += 2.0 * wt;
        }
        assert!((s - 2.0 / 15.0).abs() < 1e-15 && (w - 2.0).abs() < 1e-15, "{s} {w}");
        // Φ(1) − Φ(−1) = 0.682689492137086; far in the tail, relative accuracy.
        assert!((normal_mass(-1.0, 1.0) - 0.682_689_492_137_086).abs() < 1e-15);
        // Q(10) − Q(11) = 7.619853024160526e−24 − 1.910659574498e−28.
        let tail = normal_mass(10.0, 11.0);
        assert!((tail / 7.619_661_958_203e-24 - 1.0).abs() < 1e-11, "{tail:e}");
        assert!((normal_mass(-11.0, -10.0) - tail).abs() < 1e-36);
        // A narrow interval keeps its relative accuracy: Φ' = φ(0) = 1/√(2π).
        let narrow = normal_mass(1e-7, 2e-7) / 1e-7;
        assert!((narrow * (2.0 * std::f64::consts::PI).sqrt() - 1.0).abs() < 1e-12, "{narrow}");
        assert!((normal_moment(1.0, 1.0 + 1e-9) / (1e-9 * (-0.5f64).exp()) - 1.0).abs() < 1e-6);
        // Far apart, either end nearer 0: finite, the nearer end's density.
        assert!((normal_moment(-50.0, 3.0) + (-4.5f64).exp()).abs() < 1e-18);
        assert!((normal_moment(-3.0, 50.0) - (-4.5f64).exp()).abs() < 1e-18);
    }
}
