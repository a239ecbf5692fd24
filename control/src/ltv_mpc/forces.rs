//! The pushing constraint with contact forces, thesis §2.4.6: the decision variable holds
//! the line contact's four friction-cone edge forces f_c (2.39) at every step (2.51),
//! each ≥ 0, and the rigid-contact condition (2.53) ties them to the robot's motion: the
//! twist the object would have if it moved rigidly with the robot equals H G f_c, the
//! twist the limit surface (2.42) gives the contact wrench (2.40).
//!
//! Where this departs from the printed equations, and why:
//!
//! - (2.41) is G for a square of side 2s pushed at its face's ends, in the world frame.
//!   Here G is built for the measured contact: its two end points and the object's
//!   centre in the robot's frame, each edge at ±θ_μ (2.34) about the bumper's normal,
//!   the wrench about the object's centre in the object's frame, where H is diagonal.
//! - H gives the twist's direction, not its scale (the contact rate sets that): H is
//!   used as k H with k = v_ref f_max, so that f_c is in newtons at the push speed. As
//!   f_c ≥ 0 is free in magnitude, (2.53) says that the robot's motion lies in the motion
//!   cone of the contact, whatever k is; k only scales the forces' small cost.
//! - (2.53) holds p_or and the relative heading at their measured values over the
//!   horizon (the thesis linearises about them at each step). In the robot's frame the
//!   rigid twist (v − ω p_y, ω p_x, ω) is linear in the error state (e_v, e_ω), so the
//!   rows are exact, not a linearisation, given those two.
//! - The equality is written as the two inequalities the thesis describes, softened by
//!   the pushing slack of the QP (its exact penalty keeps it hard when it is feasible).

/// The contact's geometry and mechanics for one step, measured in the robot's frame
/// (x forward, along the bumper's normal into the object).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceConstraint {
    /// The object's centre in the robot's frame, m.
    pub p_or: [f64; 2],
    /// The object's heading minus the robot's, rad.
    pub theta_or: f64,
    /// The line contact's two end points in the robot's frame, m.
    pub contacts: [[f64; 2]; 2],
    /// Robot–object friction μ (θ_μ = atan μ, (2.34)).
    pub mu: f64,
    /// The limit surface's largest force and torque, N and N m.
    pub f_max: f64,
    pub m_max: f64,
    /// The push speed that scales H (see the module's notes), m/s.
    pub speed: f64,
}

/// (2.53)'s coefficients for one step: the object-frame rigid twist is
/// A_v (v_d + e_v) + A_ω (ω_d + e_ω), and k H G f_c is D f_c.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceRows {
    pub a_v: [f64; 3],
    pub a_w: [f64; 3],
    pub d: [[f64; 4]; 3],
}

impl ForceConstraint {
    pub fn rows(&self) -> ForceRows {
        let (s, c) = self.theta_or.sin_cos();
        let [px, py] = self.p_or;
        // R(−θ_or) takes the robot frame to the object's: [c a + s b, −s a + c b].
        let a_v = [c, -s, 0.0];
        let a_w = [-c * py + s * px, s * py + c * px, 1.0];
        let th = self.mu.atan();
        // A frictionless floor (f_max = 0) has no limit surface: the loader refuses it for
        // this constraint, and here it gives zero rows rather than NaN.
        let (f, m) = (self.f_max.max(1e-12), self.m_max.max(1e-12));
        let k = self.speed * f;
        let h = [k / (f * f), k / (f * f), k / (m * m)];
        let mut d = [[0.0; 4]; 3];
        // f_c = [f_1R, f_1L, f_2R, f_2L] (2.39): right edge at −θ_μ, left at +θ_μ.
        for (i, pt) in self.contacts.iter().enumerate() {
            for (j, ang) in [-th, th].into_iter().enumerate() {
                let (fy, fx) = ang.sin_cos();
                let arm = [pt[0] - px, pt[1] - py];
                let torque = arm[0] * fy - arm[1] * fx;
                let w = [c * fx + s * fy, -s * fx + c * fy, torque];
                for r in 0..3 {
                    d[r][2 * i + j] = h[r] * w[r];
                }
            }
        }
        ForceRows { a_v, a_w, d }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mechanics::stable_push::{curvature_limits, LimitSurface, LineContact};

    /// The smallest slack that lets the robot move at (v, ω): max over the three rows of
    /// |A_v v + A_ω ω − D f| minimised over f ≥ 0, by a fine search (four forces, each on
    /// a grid, is too many: the rows are linear, so solve the 3 × 4 system's best f ≥ 0
    /// by projected gradient).
    fn residual(fc: &ForceConstraint, v: f64, w: f64) -> f64 {
        let r = fc.rows();
        let target: [f64; 3] = std::array::from_fn(|i| r.a_v[i] * v + r.a_w[i] * w);
        let mut f = [0.1; 4];
        let mut step = 1e-3;
        let res = |f: &[f64; 4]| -> [f64; 3] {
            std::array::from_fn(|i| target[i] - (0..4).map(|m| r.d[i][m] * f[m]).sum::<f64>())
        };
        let norm2 = |e: [f64; 3]| e.iter().map(|x| x * x).sum::<f64>();
        for _ in 0..200_000 {
            let e = res(&f);
            let g: [f64; 4] = std::array::from_fn(|m| -2.0 * (0..3).map(|i| r.d[i][m] * e[i]).sum::<f64>());
            let trial: [f64; 4] = std::array::from_fn(|m| (f[m] - step * g[m]).max(0.0));
            if norm2(res(&trial)) <= norm2(e) {
                f = trial;
                step *= 1.2;
            } else {
                step *= 0.5;
            }
        }
        norm2(res(&f)).sqrt()
    }

    /// The force form admits exactly the turns the curvature limits r_lim± of §2.1.1
    /// admit (the same motion cone, two formulations): a radius a little beyond r_lim+
    /// needs no slack, one a little inside it does.
    #[test]
    fn the_motion_cone_matches_the_curvature_limits() {
        let square = mechanics::shapes::rectangle(0.25, 0.25);
        let ls = LimitSurface::of_footprint(&square, 3.0, 0.3);
        let (half, mu, bumper) = (0.1, 0.5, 0.24);
        let lc = LineContact {
            side_distance: 0.125,
            lateral_offset: 0.0,
            half_width: half,
            axle_to_bumper: bumper,
            friction: mu,
        };
        let lim = curvature_limits(&lc, &ls).unwrap();
        let fc = ForceConstraint {
            p_or: [bumper + 0.125, 0.0],
            theta_or: 0.0,
            contacts: [[bumper, -half], [bumper, half]],
            mu,
            f_max: ls.f_max,
            m_max: ls.m_max,
            speed: 0.3,
        };
        let v = 0.3;
        assert!(residual(&fc, v, 0.0) < 1e-6, "a straight push is in the cone");
        let scale = residual(&fc, v, v / (0.5 * lim.plus)).max(1e-3);
        assert!(residual(&fc, v, v / (1.05 * lim.plus)) < 1e-4 * scale, "just outside r_lim+");
        assert!(residual(&fc, v, v / (0.95 * lim.plus)) > 1e-3 * scale, "just inside r_lim+");
        assert!(residual(&fc, v, v / (1.05 * lim.minus)) < 1e-4 * scale, "just outside r_lim-");
        assert!(residual(&fc, v, v / (0.95 * lim.minus)) > 1e-3 * scale, "just inside r_lim-");
    }

    /// The QP's (2.53) rows say what [`ForceConstraint::rows`] says: on a push along a
    /// gentle curve, every step of the solution has its rigid twist equal to D f_c within
    /// the slack, and f_c ≥ 0 (a mis-placed slot breaks the equality).
    #[test]
    fn the_qp_rows_hold_the_rigid_contact_condition() {
        use crate::ltv_mpc::{e_col, f_col, LtvMpc, MpcParams};
        use crate::reference::Trajectory;
        let square = mechanics::shapes::rectangle(0.09, 0.09);
        let ls = LimitSurface::of_footprint(&square, 0.05, 0.3);
        let fc = ForceConstraint {
            p_or: [0.095, 0.004],
            theta_or: 0.02,
            contacts: [[0.05, -0.035], [0.05, 0.035]],
            mu: 0.5,
            f_max: ls.f_max,
            m_max: ls.m_max,
            speed: 0.03,
        };
        let path: Vec<[f64; 2]> = (0..=100).map(|i| i as f64 * 0.005).map(|x| [x, 0.3 * x * x]).collect();
        let traj = Trajectory::along(&path, 0.03, 0.1, 0.1, false);
        let h = 15;
        let mut mpc = LtvMpc::new(MpcParams { horizon: h, contact_forces: true, ..MpcParams::default() });
        mpc.set_force_constraint(Some(fc));
        let out = mpc.step(&[0.0, 0.002, 0.0, 0.03, 0.0], &traj, 1.0, None, &[]);
        assert!(out.solved);
        let z = mpc.solver_solution();
        let r = fc.rows();
        let slack = z[7 * h];
        assert!(slack.abs() < 1e-6, "a gentle push should need no slack: {slack}");
        for i in 0..h {
            let rf = &mpc.refs[i + 1];
            let (v, w) = (rf.v + z[e_col(h, i + 1, 3)], rf.omega + z[e_col(h, i + 1, 4)]);
            let f: [f64; 4] = std::array::from_fn(|m| z[f_col(h, i, m)]);
            assert!(f.iter().all(|x| *x > -1e-6), "step {i}: f_c {f:?}");
            for c in 0..3 {
                let rigid = r.a_v[c] * v + r.a_w[c] * w;
                let given: f64 = (0..4).map(|m| r.d[c][m] * f[m]).sum();
                assert!((rigid - given).abs() <= slack.max(0.0) + 1e-6, "step {i}, row {c}: {rigid} vs {given}");
            }
        }
        assert!(mpc.planned_forces().is_some_and(|f| f.iter().sum::<f64>() > 0.0), "the box is pushed");
    }
}
