//! Stable pushing with a flat bumper on one side of a polygon: the ellipsoidal limit
//! surface (thesis (2.42)) and the curvature-radius limits r_lim+ and r_lim− of the
//! robot's motion that keep the line contact sticking (thesis §2.1.1, Fig. 2.1–2.2).
//!
//! The Lynch–Mason construction asks which rotation centres (ICRs) of the pusher–object
//! pair can be produced by contact forces inside the friction cones of the two ends of
//! the line contact. With the ellipsoidal limit surface the answer is exact rather than
//! graphical: a rotation about an ICR needs the wrench w = H⁻¹ ẋ_o, and the contact can
//! supply exactly the wrenches of its composite friction cone. The robot's ICRs lie on
//! its axle line (Fig. 2.2), so the set is an interval of turning radii, bounded by
//! r_lim− < 0 (clockwise) and r_lim+ > 0 (counter-clockwise).

use crate::friction::mean_support_distance;
use crate::geometry::{centroid, dist, dot, norm, sub};
use crate::P2;

/// Gravity, m/s².
const G: f64 = 9.81;

/// Ellipsoidal limit surface S(w) = ½ wᵀ H w with H = diag(1/f², 1/f², 1/m²),
/// f = μ m g the largest sliding force and m = μ m g c the largest friction torque about
/// the centre of friction, c the mean support distance (Lee & Cutkosky; thesis (2.42)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LimitSurface {
    /// Largest floor friction force, N.
    pub f_max: f64,
    /// Largest floor friction torque, N m.
    pub m_max: f64,
}

impl LimitSurface {
    /// For a footprint of uniform pressure: c from [`mean_support_distance`].
    pub fn of_footprint(outline: &[P2], mass: f64, floor_friction: f64) -> Self {
        let f_max = floor_friction * mass * G;
        LimitSurface { f_max, m_max: f_max * mean_support_distance(outline) }
    }

    /// The support's c = m_max / f_max, m.
    pub fn c(&self) -> f64 {
        self.m_max / self.f_max
    }

    /// Object twist (ẋ, ẏ, θ̇) ∝ H w for a wrench (Fx, Fy, M) about the centre of friction,
    /// thesis (2.42). The scale of the twist depends on the contact rate; the direction
    /// is what the quasi-static model predicts.
    pub fn twist(&self, w: [f64; 3]) -> [f64; 3] {
        let (f2, m2) = (self.f_max * self.f_max, self.m_max * self.m_max);
        [w[0] / f2, w[1] / f2, w[2] / m2]
    }

    /// The matrix H of (2.42).
    pub fn h(&self) -> [[f64; 3]; 3] {
        let (f2, m2) = (self.f_max * self.f_max, self.m_max * self.m_max);
        [[1.0 / f2, 0.0, 0.0], [0.0, 1.0 / f2, 0.0], [0.0, 0.0, 1.0 / m2]]
    }
}

/// A robot with a flat bumper in line contact with one side of an object.
#[derive(Clone, Copy, Debug)]
pub struct LineContact {
    /// Distance a from the object's centre of friction to the pushed side's line, m.
    pub side_distance: f64,
    /// Offset of the contact's centre along the side from the foot of the perpendicular
    /// through the centre of friction (positive to the robot's left), m.
    pub lateral_offset: f64,
    /// Half-length h of the contact segment: half the shorter of bumper and side, m.
    pub half_width: f64,
    /// Distance from the robot's axle to its bumper face, m.
    pub axle_to_bumper: f64,
    /// Bumper–object friction coefficient μ_c.
    pub friction: f64,
}

impl LineContact {
    /// The contact of a bumper of `bumper_width` centred on side `side` (from vertex
    /// `side` to `side + 1` of a counter-clockwise outline), pushing towards the inside.
    pub fn on_side(outline: &[P2], side: usize, bumper_width: f64, axle_to_bumper: f64, friction: f64) -> Self {
        let (a, b) = (outline[side], outline[(side + 1) % outline.len()]);
        let c = centroid(outline);
        let len = dist(a, b);
        let t = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
        // Counter-clockwise outline: the outward normal is the edge direction turned right.
        let n = [t[1], -t[0]];
        let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        let rel = sub(mid, c);
        // The robot faces −n; its left is ẑ × heading.
        let heading = [-n[0], -n[1]];
        let left = [-heading[1], heading[0]];
        LineContact {
            side_distance: dot(rel, n),
            lateral_offset: dot(rel, left),
            half_width: len.min(bumper_width) / 2.0,
            axle_to_bumper,
            friction,
        }
    }
}

/// Turning-radius limits of the robot while the contact sticks (thesis §2.1.1): the robot
/// may follow a curve of signed radius R (positive = counter-clockwise, R = v/ω) only if
/// R ≥ `plus` or R ≤ `minus`; straight pushing is always stable when the contact's
/// centre lies within the bumper.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvatureLimits {
    /// r_lim+ > 0, m.
    pub plus: f64,
    /// r_lim− < 0, m.
    pub minus: f64,
}

impl CurvatureLimits {
    /// Whether a signed curvature κ = 1/R (1/m) keeps the contact sticking.
    pub fn allows_curvature(&self, kappa: f64) -> bool {
        kappa * self.plus <= 1.0 && kappa * self.minus <= 1.0
    }
}

/// r_lim± for a line contact and a limit surface (thesis §2.1.1, Fig. 2.2).
///
/// Frame: centre of friction at the origin, push along +x, the side on x = −a, the
/// contact centre at (−a, y_m), the axle at (−a − d, y_m). A rotation ω about the ICR
/// (−a − d, y_m + R) gives the object the twist ω (y_m + R, a + d, 1), which needs the
/// wrench w ∝ H⁻¹ twist ∝ (y_m + R, a + d, c²) (for ω > 0). The contact's forces at
/// y ∈ [y_m − h, y_m + h] inside the cone of half-angle atan μ produce exactly the
/// wrenches with Fx > 0, |Fy| ≤ μ Fx and |M + a Fy + y_m Fx| ≤ h Fx. With
/// F = y_m + R and K = c² + a (a + d) this is F ≥ (a + d)/μ and F ≥ K / (h − y_m);
/// clockwise turns mirror it with h + y_m.
pub fn curvature_limits(contact: &LineContact, ls: &LimitSurface) -> Option<CurvatureLimits> {
    let LineContact { side_distance: a, lateral_offset: ym, half_width: h, axle_to_bumper: d, friction: mu } = *contact;
    if ym.abs() >= h || mu <= 0.0 {
        return None; // the push line misses the contact: no stable push at all
    }
    let c = ls.c();
    let k = c * c + a * (a + d);
    let cone = (a + d) / mu;
    let plus = cone.max(k / (h - ym)) - ym;
    let minus = -cone.max(k / (h + ym)) - ym;
    Some(CurvatureLimits { plus, minus })
}

/// The wrench a rotation about ICR needs, and whether the contact can supply it: the
/// direct test behind [`curvature_limits`], kept for checking it.
pub fn sticks(contact: &LineContact, ls: &LimitSurface, radius: f64) -> bool {
    let LineContact { side_distance: a, lateral_offset: ym, half_width: h, axle_to_bumper: d, friction: mu } = *contact;
    let omega = radius.signum();
    // Object twist for a rotation ω about the ICR (−a − d, y_m + R).
    let icr = [-a - d, ym + radius];
    let v = [omega * -(-icr[1]), omega * -icr[0]];
    let w = [v[0] * ls.f_max * ls.f_max, v[1] * ls.f_max * ls.f_max, omega * ls.m_max * ls.m_max];
    let scale = norm([w[0], w[1]]).max(w[2].abs());
    let (fx, fy, m) = (w[0] / scale, w[1] / scale, w[2] / scale);
    fx > 0.0 && fy.abs() <= mu * fx + 1e-12 && (m + a * fy + ym * fx).abs() <= h * fx + 1e-12
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::rectangle;

    /// The thesis's set-up: a 9 cm square box, 0.2 kg, e-puck bumper 6 cm ahead of the axle.
    fn square_case() -> (LineContact, LimitSurface) {
        let square = rectangle(0.09, 0.09);
        let ls = LimitSurface::of_footprint(&square, 0.2, 0.4);
        (LineContact::on_side(&square, 0, 0.08, 0.06, 0.5), ls)
    }

    #[test]
    fn limit_surface_of_a_square() {
        let (_, ls) = square_case();
        assert!((ls.f_max - 0.4 * 0.2 * 9.81).abs() < 1e-12);
        // c of a square of side s: s (√2 + ln(1 + √2)) / 6 = 0.034432 m for s = 0.09.
        assert!((ls.c() - 0.034432).abs() < 1e-5, "{}", ls.c());
        let t = ls.twist([ls.f_max, 0.0, 0.0]);
        assert!((t[0] * ls.f_max - 1.0).abs() < 1e-12 && t[1] == 0.0 && t[2] == 0.0);
    }

    #[test]
    fn contact_geometry_of_a_square_side() {
        let (lc, _) = square_case();
        assert!((lc.side_distance - 0.045).abs() < 1e-12);
        assert!(lc.lateral_offset.abs() < 1e-12);
        assert!((lc.half_width - 0.04).abs() < 1e-12);
    }

    #[test]
    fn hand_checked_limits_of_the_square() {
        // Worked by hand: a = 0.045, d = 0.06, h = 0.04, μ = 0.5, c = 0.034432.
        // Cone bound (a + d)/μ = 0.21 m; moment bound (c² + a (a + d))/h
        // = (0.0011856 + 0.004725)/0.04 = 0.14776 m. The cone bound governs: ±0.21 m.
        let (lc, ls) = square_case();
        let lim = curvature_limits(&lc, &ls).unwrap();
        assert!((lim.plus - 0.21).abs() < 1e-9, "{lim:?}");
        assert!((lim.minus + 0.21).abs() < 1e-9, "{lim:?}");
        // With a slipperier bumper the cone bound grows, with a grippier one the moment
        // bound takes over: μ = 1 → (a + d) = 0.105 < 0.14776.
        let grippy = LineContact { friction: 1.0, ..lc };
        let lim = curvature_limits(&grippy, &ls).unwrap();
        assert!((lim.plus - 0.147764).abs() < 1e-5, "{lim:?}");
    }

    #[test]
    fn limits_agree_with_the_direct_wrench_test() {
        let (lc, ls) = square_case();
        for ym in [-0.02, -0.005, 0.0, 0.01, 0.03] {
            let c = LineContact { lateral_offset: ym, friction: 0.8, ..lc };
            let lim = curvature_limits(&c, &ls).unwrap();
            for r in [lim.plus * 1.001, lim.plus * 2.0, 50.0, lim.minus * 1.001, lim.minus * 3.0, -50.0] {
                assert!(sticks(&c, &ls, r), "ym {ym} r {r} {lim:?}");
            }
            for r in [lim.plus * 0.99, lim.plus * 0.5, lim.minus * 0.99, lim.minus * 0.3] {
                assert!(!sticks(&c, &ls, r), "ym {ym} r {r} {lim:?}");
            }
        }
    }

    #[test]
    fn an_offset_contact_turns_more_easily_away_from_its_side() {
        // Contact left of the centre line (y_m > 0): the push alone turns the object
        // clockwise, so the robot may turn right more tightly than left.
        let (lc, ls) = square_case();
        let c = LineContact { lateral_offset: 0.015, friction: 1.0, ..lc };
        let lim = curvature_limits(&c, &ls).unwrap();
        assert!(lim.plus > -lim.minus, "{lim:?}");
        // Hand-worked: K = 0.0059106; plus = K/0.025 − 0.015, minus = −K/0.055 − 0.015.
        assert!((lim.plus - 0.221424).abs() < 1e-5 && (lim.minus + 0.122465).abs() < 1e-5, "{lim:?}");
        assert!(curvature_limits(&LineContact { lateral_offset: 0.05, ..lc }, &ls).is_none());
    }
}
