//! Thesis chapter 3, pushing with a few robots: the statics of a non-prehensile "grasp"
//! (§3.1, §3.2.1). A contact is a point with Coulomb friction on the object's boundary;
//! the grasp matrix maps the contact forces to the object wrench at its centre of mass
//! (3.1), (3.12); the friction cone's two edges bound each force (3.14)–(3.15); the
//! ellipsoidal limit surface gives the wrench a twist needs (3.4), (3.21).
//!
//! Frames: everything here is in the object frame Σ_O (origin at the centre of mass).
//! A wrench is [f_x, f_y, τ]; the torque about the centre of mass is r × f.
//!
//! - [`compat`]: the grasp–task compatibility test of §3.1.2;
//! - [`indices`]: I_D (3.5), I_E, I_G (3.6) and the modified Hausdorff distance (3.7)–(3.8);
//! - [`metrics`]: the effectiveness δ (3.2) and the energy E (3.3) of a run;
//! - [`control`]: the spacing constraint (3.18), the feed-forward (3.21), the force
//!   distribution (3.22)–(3.24) and the robot law (3.25), corrected where printed wrong;
//! - [`task`]: the experiments' object trajectories and their twists;
//! - [`select`]: contact configuration selection, §3.1.6;
//! - [`optimise`]: task-oriented contact placement (3.16)–(3.19), globally;
//! - [`nnls`]: non-negative least squares, for the cone test and the force distribution
//!   (3.22)–(3.24).

pub mod compat;
pub mod control;
pub mod indices;
pub mod metrics;
pub mod nnls;
pub mod optimise;
pub mod select;
pub mod task;

use crate::P2;

/// A wrench on the object at its centre of mass: [f_x, f_y, τ].
pub type Wrench = [f64; 3];

/// One point contact on the object: where (relative to the centre of mass, object frame)
/// and the boundary's inward unit normal there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    pub p: P2,
    pub n: P2,
}

impl Contact {
    /// The contact frame's tangent, t = rot(−90°) n, so that R_c = [t n] (x tangent, z
    /// along the inward normal, as in (3.12)) is a rotation. The cone is symmetric, so
    /// the tangent's sign changes no result.
    pub fn tangent(&self) -> P2 {
        [self.n[1], -self.n[0]]
    }

    /// The wrench of force `f` applied at this contact, thesis (3.1): [f; r × f].
    pub fn wrench(&self, f: P2) -> Wrench {
        [f[0], f[1], self.p[0] * f[1] - self.p[1] * f[0]]
    }

    /// This contact's two columns of the grasp matrix (3.12): the wrenches of a unit
    /// tangential and a unit normal force. (3.12) prints the 3 × 3 planar transform;
    /// a point contact with friction takes its first two columns, G_i ∈ ℝ^{3×2}.
    pub fn grasp_columns(&self) -> [Wrench; 2] {
        [self.wrench(self.tangent()), self.wrench(self.n)]
    }

    /// The friction cone's edges, thesis (3.14): n cos θ̂ ± t sin θ̂, θ̂ = arctan μ (unit
    /// forces). Any force in the cone is a non-negative combination of the two (3.15).
    pub fn cone_edges(&self, mu: f64) -> [P2; 2] {
        let th = mu.atan();
        let (s, c) = th.sin_cos();
        let t = self.tangent();
        [[c * self.n[0] + s * t[0], c * self.n[1] + s * t[1]], [c * self.n[0] - s * t[0], c * self.n[1] - s * t[1]]]
    }

    /// The contact at polar angle `theta` (from the object's x axis, about the centre of
    /// mass) on an ellipse with semi-axes `a` (along x) and `b`, at the radius
    /// r(θ) = ab / √((b cos θ)² + (a sin θ)²), with the inward normal −∇(x²/a² + y²/b²)
    /// normalised (thesis §3.2.1's polar parametrisation of a smooth convex boundary).
    pub fn on_ellipse(a: f64, b: f64, theta: f64) -> Contact {
        let (s, c) = theta.sin_cos();
        let r = a * b / ((b * c).powi(2) + (a * s).powi(2)).sqrt();
        let p = [r * c, r * s];
        let g = [p[0] / (a * a), p[1] / (b * b)];
        let l = g[0].hypot(g[1]);
        Contact { p, n: [-g[0] / l, -g[1] / l] }
    }

    /// The contact at polar angle `theta` on a convex polygon `outline` (object frame,
    /// counter-clockwise, around the centre of mass): where the ray from the centre
    /// crosses the boundary, with that edge's inward normal. `None` within `corner_m` of
    /// a vertex (a contact at a corner has no normal; the thesis excludes them).
    pub fn on_polygon(outline: &[P2], theta: f64, corner_m: f64) -> Option<Contact> {
        let d = [theta.cos(), theta.sin()];
        let m = outline.len();
        for i in 0..m {
            let (a, b) = (outline[i], outline[(i + 1) % m]);
            let e = [b[0] - a[0], b[1] - a[1]];
            let den = d[0] * e[1] - d[1] * e[0];
            if den.abs() < 1e-12 {
                continue;
            }
            // Solve s d = a + u e for s > 0, u ∈ [0, 1].
            let s = (a[0] * e[1] - a[1] * e[0]) / den;
            let u = (a[0] * d[1] - a[1] * d[0]) / den;
            if s > 0.0 && (0.0..=1.0).contains(&u) {
                let len = e[0].hypot(e[1]);
                if u * len < corner_m || (1.0 - u) * len < corner_m {
                    return None;
                }
                // Counter-clockwise outline: the inward normal is the edge turned left.
                return Some(Contact { p: [s * d[0], s * d[1]], n: [-e[1] / len, e[0] / len] });
            }
        }
        None
    }
}

/// The grasp matrix G ∈ ℝ^{3×2n} of (3.1), (3.12), as its 2n columns (each contact's
/// tangential then normal column).
pub fn grasp_matrix(contacts: &[Contact]) -> Vec<Wrench> {
    contacts.iter().flat_map(|c| c.grasp_columns()).collect()
}

/// The ellipsoidal limit surface of an object sliding on a uniform floor, thesis (3.4)
/// with the H of (3.21): H = (μ m g)² diag(1, 1, γ²), γ = √(J / m), i.e. the largest
/// friction force f_max = μ m g and torque m_max = μ m g γ. (Some pushing literature calls
/// H⁻¹ "H"; here H is the matrix of (3.4), the surface is wᵀH⁻¹w = 1.)
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitSurface {
    pub f_max: f64,
    pub gamma: f64,
}

impl LimitSurface {
    pub fn new(mu_floor: f64, mass: f64, inertia: f64, g: f64) -> Self {
        Self { f_max: mu_floor * mass * g, gamma: (inertia / mass).sqrt() }
    }

    /// The wrench the pushers must apply for the object to slide with body twist
    /// v = [v_x, v_y, ω], thesis (3.4): w = Hv / √(vᵀHv), on the surface (|w|_{H⁻¹} = 1).
    /// It is the negative of the floor's friction wrench. With this isotropic H the same
    /// formula holds in the world frame. `None` for a twist too small to have a
    /// direction.
    pub fn wrench(&self, v: [f64; 3]) -> Option<Wrench> {
        let h = [self.f_max.powi(2), self.f_max.powi(2), (self.f_max * self.gamma).powi(2)];
        let hv = [h[0] * v[0], h[1] * v[1], h[2] * v[2]];
        let q = v[0] * hv[0] + v[1] * hv[1] + v[2] * hv[2];
        (q > 1e-18 * self.f_max.powi(2)).then(|| hv.map(|x| x / q.sqrt()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_normal_push_through_the_centre_has_no_torque_and_edges_are_at_arctan_mu() {
        // A unit disc touched at (1, 0): the inward normal is (−1, 0).
        let c = Contact { p: [1.0, 0.0], n: [-1.0, 0.0] };
        assert_eq!(c.wrench(c.n), [-1.0, 0.0, 0.0]);
        let [t, n] = c.grasp_columns();
        // Tangent (0, 1) at r = (1, 0): torque +1.
        assert_eq!(t, [0.0, 1.0, 1.0]);
        assert_eq!(n, [-1.0, 0.0, 0.0]);
        let e = c.cone_edges(0.2);
        for edge in e {
            let cos = edge[0] * c.n[0] + edge[1] * c.n[1];
            assert!((cos.acos() - 0.2f64.atan()).abs() < 1e-12);
            assert!((edge[0].hypot(edge[1]) - 1.0).abs() < 1e-12);
        }
        // (3.14) with μ = 0.2: θ̂ = 0.19740 rad.
        assert!((0.2f64.atan() - 0.19740).abs() < 1e-5);
    }

    #[test]
    fn ellipse_and_polygon_contacts_have_inward_normals() {
        let c = Contact::on_ellipse(0.5, 0.2, 0.0);
        assert_eq!((c.p, c.n), ([0.5, 0.0], [-1.0, 0.0]));
        let c = Contact::on_ellipse(0.5, 0.2, std::f64::consts::FRAC_PI_2);
        assert!((c.p[1] - 0.2).abs() < 1e-12 && (c.n[1] + 1.0).abs() < 1e-12);
        // The normal is orthogonal to the boundary's tangent (numerical derivative).
        let (a, b, th) = (0.5, 0.2, 0.7);
        let (p0, p1) = (Contact::on_ellipse(a, b, th - 1e-6).p, Contact::on_ellipse(a, b, th + 1e-6).p);
        let n = Contact::on_ellipse(a, b, th).n;
        assert!(((p1[0] - p0[0]) * n[0] + (p1[1] - p0[1]) * n[1]).abs() < 1e-9);
        let square = [[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]];
        let c = Contact::on_polygon(&square, 0.3, 0.01).unwrap();
        assert!((c.p[0] - 0.1).abs() < 1e-12 && (c.p[1] - 0.1 * 0.3f64.tan()).abs() < 1e-12);
        assert_eq!(c.n, [-1.0, 0.0]);
        assert!(Contact::on_polygon(&square, std::f64::consts::FRAC_PI_4, 0.01).is_none(), "a corner");
    }

    #[test]
    fn the_limit_surface_wrench_is_mu_m_g_for_a_translation_and_on_the_surface() {
        // Thesis §3.2 object: m 0.3 kg, J 0.0072 kg m², μ 0.6: f_max = 1.7658 N, γ = 0.15492 m.
        let ls = LimitSurface::new(0.6, 0.3, 0.0072, 9.81);
        assert!((ls.f_max - 1.7658).abs() < 1e-4 && (ls.gamma - 0.15492).abs() < 1e-5);
        let w = ls.wrench([0.02, 0.0, 0.0]).unwrap();
        assert!((w[0] - ls.f_max).abs() < 1e-12 && w[1] == 0.0 && w[2] == 0.0);
        // A pure rotation needs the largest torque μ m g γ.
        let w = ls.wrench([0.0, 0.0, -0.3]).unwrap();
        assert!((w[2] + ls.f_max * ls.gamma).abs() < 1e-12);
        // Any twist: wᵀH⁻¹w = 1 and w ∥ Hv (3.4).
        let v = [0.03, -0.01, 0.2];
        let w = ls.wrench(v).unwrap();
        let h = [ls.f_max.powi(2), ls.f_max.powi(2), (ls.f_max * ls.gamma).powi(2)];
        assert!(((0..3).map(|i| w[i] * w[i] / h[i]).sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(ls.wrench([0.0; 3]).is_none());
    }
}
