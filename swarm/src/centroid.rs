//! Mass and weighted centroid of a convex cell under the density, thesis (4.1)–(4.3):
//! C_V = ∫_V q φ(q) dq / ∫_V φ(q) dq. [`centroid`] integrates by slabs ([`crate::slab`]);
//! [`adaptive_moments`] is the independent reference it is tested against: the cell is
//! fanned into triangles, each integrated with the 7-point degree-5 Dunavant rule and split
//! in four where the rule and its refinement disagree (adaptive, so the Gaussian's peak
//! gets the points). Weights are scaled by exp(+min exponent over the cell), which leaves
//! the centroid unchanged and keeps far-away cells from underflowing to 0/0.

use crate::density::{Form, Gaussian};
use crate::P2;

/// Dunavant's degree-5 rule on the reference triangle: barycentric points and weights.
const RULE: [([f64; 3], f64); 7] = [
    ([1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0], 0.225),
    ([0.059_715_871_789_770, 0.470_142_064_105_115, 0.470_142_064_105_115], 0.132_394_152_788_506),
    ([0.470_142_064_105_115, 0.059_715_871_789_770, 0.470_142_064_105_115], 0.132_394_152_788_506),
    ([0.470_142_064_105_115, 0.470_142_064_105_115, 0.059_715_871_789_770], 0.132_394_152_788_506),
    ([0.797_426_985_353_087, 0.101_286_507_323_456, 0.101_286_507_323_456], 0.125_939_180_544_827),
    ([0.101_286_507_323_456, 0.797_426_985_353_087, 0.101_286_507_323_456], 0.125_939_180_544_827),
    ([0.101_286_507_323_456, 0.101_286_507_323_456, 0.797_426_985_353_087], 0.125_939_180_544_827),
];

/// ∫ φ, ∫ x φ, ∫ y φ over a region (scaled weights).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Moments {
    pub mass: f64,
    pub mx: f64,
    pub my: f64,
}

impl Moments {
    fn add(&mut self, o: Moments) {
        self.mass += o.mass;
        self.mx += o.mx;
        self.my += o.my;
    }
}

fn area(t: &[P2; 3]) -> f64 {
    ((t[1][0] - t[0][0]) * (t[2][1] - t[0][1]) - (t[2][0] - t[0][0]) * (t[1][1] - t[0][1])).abs() / 2.0
}

fn rule(t: &[P2; 3], w: &impl Fn(P2) -> f64) -> Moments {
    let a = area(t);
    let mut m = Moments::default();
    for (b, wt) in RULE {
        let q = [b[0] * t[0][0] + b[1] * t[1][0] + b[2] * t[2][0], b[0] * t[0][1] + b[1] * t[1][1] + b[2] * t[2][1]];
        let f = w(q) * wt * a;
        m.mass += f;
        m.mx += f * q[0];
        m.my += f * q[1];
    }
    m
}

fn mid(a: P2, b: P2) -> P2 {
    [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0]
}

fn max_edge(t: &[P2; 3]) -> f64 {
    let e = |a: P2, b: P2| (a[0] - b[0]).hypot(a[1] - b[1]);
    e(t[0], t[1]).max(e(t[1], t[2])).max(e(t[2], t[0]))
}

/// The integrand's scale: its largest-weight point is what quadrature must resolve.
struct Scale<'a> {
    f: &'a Form,
    shift: f64,
    /// Triangles bigger than this, where the density is not negligible, are split
    /// whatever the error estimate says: a rule can miss a narrow peak entirely.
    h: f64,
}

fn adaptive(t: &[P2; 3], coarse: Moments, w: &impl Fn(P2) -> f64, sc: &Scale, tol: f64, depth: u32, out: &mut Moments) {
    let (ab, bc, ca) = (mid(t[0], t[1]), mid(t[1], t[2]), mid(t[2], t[0]));
    let kids = [[t[0], ab, ca], [ab, t[1], bc], [ca, bc, t[2]], [ab, bc, ca]];
    let parts = kids.map(|k| rule(&k, w));
    let mut fine = Moments::default();
    for p in parts {
        fine.add(p);
    }
    let err = (fine.mass - coarse.mass).abs() + (fine.mx - coarse.mx).abs() + (fine.my - coarse.my).abs();
    let unresolved = max_edge(t) > sc.h && min_exponent(t, sc.f) - sc.shift < NEGLIGIBLE;
    if depth == 0 || (err <= tol && !unresolved) {
        out.add(fine);
        return;
    }
    for (k, p) in kids.iter().zip(parts) {
        adaptive(k, p, w, sc, tol / 4.0, depth - 1, out);
    }
}

/// Smallest density exponent over a convex polygon: 0 at the centre if inside, else the
/// minimum over its edges (a 1-D quadratic on each).
fn min_exponent(poly: &[P2], g: &Form) -> f64 {
    if mechanics::geometry::contains(poly, g.center) {
        return 0.0;
    }
    let n = poly.len();
    let mut best = f64::INFINITY;
    for i in 0..n {
        let (p, q) = (poly[i], poly[(i + 1) % n]);
        let (e0, e1, em) = (g.exponent(p), g.exponent(q), g.exponent(mid(p, q)));
        // E(t) = e0 + βt + αt² through the three samples.
        let alpha = 2.0 * (e0 + e1 - 2.0 * em);
        let beta = e1 - e0 - alpha;
        let t = if alpha > 0.0 { (-beta / (2.0 * alpha)).clamp(0.0, 1.0) } else { 0.0 };
        best = best.min(e0 + beta * t + alpha * t * t).min(e0).min(e1);
    }
    best
}

/// Weights below exp(−NEGLIGIBLE) of the cell's largest are left out: the relative error
/// is below e^−25 ≈ 1e−11 times the ratio of the cell's area to the resolved region's.
const NEGLIGIBLE: f64 = 25.0;

/// The quadrature's error target relative to the cell's mass (as the first pass of the
/// rule estimates it), and its floor per unit area. The centroid is then within 10 nm on
/// the axis-aligned cells of `centroid_tolerance`, but up to 0.3 µm off on skewed ones
/// (`slabs_agree_with_the_adaptive_quadrature`): four orders below the motion capture's
/// 1 mm, which is all a robot can follow.
const REL_TOL: f64 = 1e-4;
const ABS_TOL: f64 = 1e-9;

/// Clips a convex polygon to an axis-aligned box.
fn clip_box(poly: &[P2], lo: P2, hi: P2) -> Vec<P2> {
    let mut cur = poly.to_vec();
    // (axis, bound, keep below?)
    for (k, b, below) in [(0, hi[0], true), (0, lo[0], false), (1, hi[1], true), (1, lo[1], false)] {
        let inside = |p: &P2| if below { p[k] <= b } else { p[k] >= b };
        let mut next = Vec::with_capacity(cur.len() + 2);
        for i in 0..cur.len() {
            let (p, q) = (cur[i], cur[(i + 1) % cur.len()]);
            if inside(&p) {
                next.push(p);
            }
            if inside(&p) != inside(&q) {
                let t = (b - p[k]) / (q[k] - p[k]);
                next.push([p[0] + (q[0] - p[0]) * t, p[1] + (q[1] - p[1]) * t]);
            }
        }
        cur = next;
        if cur.len() < 3 {
            return Vec::new();
        }
    }
    cur
}

/// Moments of the density over a convex polygon (vertices in order, either winding), by
/// slabs ([`crate::slab`]); by [`adaptive_moments`] for a polygon the slabs do not take
/// (not convex, or of more than [`crate::slab::MAX_VERTICES`] vertices).
pub fn moments(poly: &[P2], g: &Gaussian) -> Moments {
    crate::slab::moments(poly, g).unwrap_or_else(|| adaptive_moments(poly, g))
}

/// Moments of the density over a convex polygon by adaptive triangle quadrature: the
/// reference the slabs are checked against, and their fallback.
pub fn adaptive_moments(poly: &[P2], g: &Gaussian) -> Moments {
    let mut m = Moments::default();
    if poly.len() < 3 {
        return m;
    }
    let f = g.form();
    let shift = min_exponent(poly, &f);
    // Only the part of the cell inside the box round the ellipse {exponent ≤ shift + 25}
    // carries weight: integrate that.
    let (a, b, c) = (f.a, f.b, f.c);
    let det = a * c - b * b;
    let level = shift + NEGLIGIBLE;
    let (hx, hy) = ((level * c / det).sqrt(), (level * a / det).sqrt());
    let clipped;
    let poly = if hx.is_finite() && hy.is_finite() {
        clipped = clip_box(poly, [g.center[0] - hx, g.center[1] - hy], [g.center[0] + hx, g.center[1] + hy]);
        if clipped.len() < 3 {
            return m;
        }
        &clipped[..]
    } else {
        poly
    };
    let w = |q: P2| (shift - f.exponent(q)).exp();
    let sc = Scale { f: &f, shift, h: 2.0 * g.sigma_x.min(g.sigma_y) };
    let fan = |i: usize| [poly[0], poly[i], poly[i + 1]];
    let (mut area_sum, mut mass) = (0.0, 0.0);
    for i in 1..poly.len() - 1 {
        area_sum += area(&fan(i));
        mass += rule(&fan(i), &w).mass;
    }
    // A millionth of the cell's mass as the rule first estimates it, never finer than a
    // billionth of its largest possible mass (weight ≤ 1): where that estimate missed the
    // peak, the floor and the forced splits still resolve it.
    let tol = (REL_TOL * mass).max(ABS_TOL * area_sum.max(1e-12));
    for i in 1..poly.len() - 1 {
        let t = fan(i);
        let coarse = rule(&t, &w);
        adaptive(&t, coarse, &w, &sc, tol, 12, &mut m);
    }
    m
}

/// The weighted centroid C_V of a convex cell, thesis (4.1); `None` for a cell without
/// area.
pub fn centroid(poly: &[P2], g: &Gaussian) -> Option<P2> {
    let m = moments(poly, g);
    (m.mass > 0.0 && m.mass.is_finite()).then(|| [m.mx / m.mass, m.my / m.mass])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, s: f64) -> Vec<P2> {
        vec![[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]]
    }

    #[test]
    fn uniform_density_gives_the_area_centroid() {
        let g = Gaussian { center: [0.0, 0.0], sigma_x: 1e6, sigma_y: 1e6, theta: 0.3 };
        let c = centroid(&square(1.0, 2.0, 0.5), &g).unwrap();
        assert!((c[0] - 1.25).abs() < 1e-12 && (c[1] - 2.25).abs() < 1e-12, "{c:?}");
        let tri = vec![[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]];
        let c = centroid(&tri, &g).unwrap();
        assert!((c[0] - 1.0).abs() < 1e-12 && (c[1] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_gaussian_over_a_large_cell_gives_its_mean() {
        let g = Gaussian { center: [0.3, -0.2], sigma_x: 0.1, sigma_y: 0.05, theta: 0.9 };
        let c = centroid(&square(-3.0, -3.0, 6.0), &g).unwrap();
        assert!((c[0] - 0.3).abs() < 1e-9 && (c[1] + 0.2).abs() < 1e-9, "{c:?}: {:e}", (c[0] - 0.3).hypot(c[1] + 0.2));
        // Its mass is the Gaussian's integral π/√det B.
        let (a, b, cc) = g.b();
        let m = moments(&square(-3.0, -3.0, 6.0), &g).mass;
        let want = std::f64::consts::PI / (a * cc - b * b).sqrt();
        assert!((m - want).abs() < 1e-8 * m, "{m} vs {want}: {:e}", (m - want).abs() / m);
    }

    /// A cell cut by Q: the half-plane x ≥ 0 of an axis-aligned Gaussian centred at 0.
    /// Its centroid is at x = σ√(2/π) (half-normal mean), y = 0.
    #[test]
    fn a_cell_cut_through_the_peak() {
        let s = 0.1;
        let g = Gaussian { center: [0.0, 0.0], sigma_x: s, sigma_y: 0.2, theta: 0.0 };
        let c = centroid(&[[0.0, -2.0], [2.0, -2.0], [2.0, 2.0], [0.0, 2.0]], &g).unwrap();
        assert!((c[0] - s * (2.0 / std::f64::consts::PI).sqrt()).abs() < 1e-9, "{c:?}");
        assert!(c[1].abs() < 1e-9, "{c:?}");
    }

    /// Against an independent method: a fine midpoint sum over a far, off-centre triangle.
    #[test]
    fn agrees_with_brute_force_and_survives_far_cells() {
        let g = Gaussian { center: [0.0, 0.0], sigma_x: 0.1, sigma_y: 0.1, theta: 0.0 };
        let tri = vec![[0.2, 0.1], [0.6, 0.2], [0.3, 0.5]];
        let c = centroid(&tri, &g).unwrap();
        let (mut m, mut mx, mut my) = (0.0, 0.0, 0.0);
        let n = 2000;
        for i in 0..n {
            for j in 0..n {
                let q = [0.2 + 0.4 * (i as f64 + 0.5) / n as f64, 0.1 + 0.4 * (j as f64 + 0.5) / n as f64];
                if mechanics::geometry::contains(&tri, q) {
                    let w = g.value(q);
                    m += w;
                    mx += w * q[0];
                    my += w * q[1];
                }
            }
        }
        assert!((c[0] - mx / m).abs() < 2e-4 && (c[1] - my / m).abs() < 2e-4, "{c:?} vs {:?}", [mx / m, my / m]);
        // 10 m away (exponent 5000): still a finite centroid inside the triangle.
        let far = Gaussian { center: [-10.0, 0.0], ..g };
        let c = centroid(&tri, &far).unwrap();
        assert!(
            mechanics::geometry::contains(&tri, c) || mechanics::geometry::dist_to_boundary(&tri, c) < 1e-9,
            "{c:?}"
        );
        assert!(c[0] < 0.25, "pulled to the near corner: {c:?}");
    }

    /// The tolerance against an independent reference: on an axis-aligned rectangle an
    /// axis-aligned Gaussian separates, and each axis's centroid is a ratio of 1-D
    /// integrals (composite Simpson, 200 000 intervals). Near the peak and 1 m away.
    #[test]
    fn centroid_tolerance() {
        let simpson = |lo: f64, hi: f64, s: f64| {
            // Weights relative to the end nearest the centre (0), as the quadrature's shift.
            let near = if lo > 0.0 {
                lo
            } else if hi < 0.0 {
                hi
            } else {
                0.0
            };
            let f = |x: f64| (-(x * x - near * near) / (2.0 * s * s)).exp();
            let n = 200_000;
            let h = (hi - lo) / n as f64;
            let (mut m, mut mx) = (0.0, 0.0);
            for i in 0..=n {
                let x = lo + i as f64 * h;
                let w = if i == 0 || i == n {
                    1.0
                } else if i % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                m += w * f(x);
                mx += w * f(x) * x;
            }
            mx / m
        };
        let g = Gaussian { center: [0.0, 0.0], sigma_x: 0.1, sigma_y: 0.075, theta: 0.0 };
        for (x0, x1, y0, y1) in [(0.05, 0.9, -0.4, 0.3), (-0.3, 0.02, -0.01, 0.5), (1.0, 1.6, 0.2, 0.7)] {
            let cell = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
            let want = [simpson(x0, x1, 0.1), simpson(y0, y1, 0.075)];
            let m = adaptive_moments(&cell, &g);
            for (method, c) in [("slabs", centroid(&cell, &g).unwrap()), ("adaptive", [m.mx / m.mass, m.my / m.mass])] {
                let e = (c[0] - want[0]).hypot(c[1] - want[1]);
                assert!(e < 1e-8, "{method}: cell x {x0}..{x1}, y {y0}..{y1}: {c:?} vs {want:?} ({e:e} m)");
            }
        }
    }

    /// The slabs against the adaptive quadrature on 400 cells of every kind a swarm run
    /// makes: through the peak, beside it, metres away; a few centimetres to metres
    /// across; round and elongated, rotated Gaussians. Within the adaptive quadrature's
    /// own accuracy (the slabs are checked to 1e-10 against independent references in
    /// `slab::tests`); a wrong frame, slab or panel grading moves a centroid by
    /// millimetres.
    #[test]
    fn slabs_agree_with_the_adaptive_quadrature() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut rnd = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut worst = (0.0f64, 0.0f64);
        for case in 0..400 {
            let g = Gaussian {
                center: [rnd() - 0.5, rnd() - 0.5],
                sigma_x: 0.03 + 0.3 * rnd(),
                sigma_y: 0.03 + 0.3 * rnd(),
                theta: 6.3 * rnd(),
            };
            // A convex polygon: points on an ellipse at sorted random angles.
            let (dist, size) = ([0.0, 0.1, 0.3, 0.6, 1.5, 4.0][case % 6], [0.05, 0.3, 1.0, 3.0][(case / 6) % 4]);
            let at = 6.3 * rnd();
            let c = [g.center[0] + dist * at.cos(), g.center[1] + dist * at.sin()];
            let mut angles: Vec<f64> = (0..3 + case % 7).map(|_| std::f64::consts::TAU * rnd()).collect();
            angles.sort_by(f64::total_cmp);
            let (rx, ry, rot) = (size * (0.3 + rnd()), size * (0.3 + rnd()), rnd());
            let poly: Vec<P2> = angles
                .iter()
                .map(|a| {
                    let (x, y) = (rx * a.cos(), ry * a.sin());
                    [c[0] + x * rot.cos() - y * rot.sin(), c[1] + x * rot.sin() + y * rot.cos()]
                })
                .collect();
            let (m, r) = (moments(&poly, &g), adaptive_moments(&poly, &g));
            let (a, b) = ([m.mx / m.mass, m.my / m.mass], [r.mx / r.mass, r.my / r.mass]);
            let e = (a[0] - b[0]).hypot(a[1] - b[1]);
            let rel = (m.mass / r.mass - 1.0).abs();
            worst = (worst.0.max(e), worst.1.max(rel));
            assert!(
                e < 5e-7 && rel < 1e-5,
                "case {case}: {poly:?} {g:?}: slabs {a:?} {:e}, adaptive {b:?} {:e}",
                m.mass,
                r.mass
            );
        }
        eprintln!("largest centroid difference {:.1e} m, mass {:.1e}", worst.0, worst.1);
    }
}
