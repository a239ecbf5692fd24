//! The pieces of thesis §3.2 (task-oriented contact optimisation and force-distributing
//! control) that are pure formulas, with the printed equations' slips corrected:
//!
//! - (3.18): the robots' angular spacing constraint DΘ + Θ̄ ⪰ ε, with the wrap-around
//!   row of D fixed;
//! - (3.21): the friction feed-forward f_μ(v_d), with the desired velocity throughout;
//! - (3.22)–(3.24): the contact forces inside their friction cones that best give a
//!   desired object wrench (NNLS over the cones' edges), and the same with each robot's
//!   force bounded by what its wheels can push with (a second-order cone program);
//! - (3.25): each robot's velocity command, with the contact's own force block.

use super::nnls;
use super::{Contact, LimitSurface, Wrench};
use crate::P2;

/// The spacing constraints of (3.18) for sorted angles Θ (decreasing, as every Θ the
/// thesis reports is): rows i < n are θᵢ − θᵢ₊₁ ≥ εᵢ; the wrap-around row is
/// θₙ − θ₁ + 2π ≥ εₙ. (3.18) prints the last row of D as [1 0 … 0 −1], i.e.
/// θ₁ − θₙ + 2π ≥ ε, which any decreasing Θ meets and which, for two robots, repeats
/// row 1: the robots could overlap across the wrap. Returns each row's slack (≥ 0 when
/// the constraint holds).
pub fn spacing_slack(theta: &[f64], eps: f64) -> Vec<f64> {
    let n = theta.len();
    let mut out: Vec<f64> = (0..n.saturating_sub(1)).map(|i| theta[i] - theta[i + 1] - eps).collect();
    if n >= 2 {
        out.push(theta[n - 1] - theta[0] + std::f64::consts::TAU - eps);
    }
    out
}

/// The row as printed, for the tests that show the difference.
pub fn spacing_slack_as_printed(theta: &[f64], eps: f64) -> Vec<f64> {
    let n = theta.len();
    let mut out: Vec<f64> = (0..n.saturating_sub(1)).map(|i| theta[i] - theta[i + 1] - eps).collect();
    if n >= 2 {
        out.push(theta[0] - theta[n - 1] + std::f64::consts::TAU - eps);
    }
    out
}

impl LimitSurface {
    /// The friction feed-forward of (3.21): the wrench that keeps the object sliding at
    /// the desired twist v_d = [v_x, v_y, ω], μ m g / √(v_x² + v_y² + (γω)²) · [v_x, v_y,
    /// γ²ω], i.e. (3.4) at v_d. (3.21) prints the actual velocity in the numerator and the
    /// desired one in the denominator; the text says "sliding with velocity v_o,d", and
    /// only the desired components make it a point of the limit surface. Zero below
    /// `v_min` (the formula has no direction at rest).
    pub fn feedforward(&self, v_desired: [f64; 3], v_min: f64) -> Wrench {
        let [vx, vy, w] = v_desired;
        let norm = (vx * vx + vy * vy + (self.gamma * w).powi(2)).sqrt();
        if norm < v_min {
            return [0.0; 3];
        }
        let k = self.f_max / norm;
        [k * vx, k * vy, k * self.gamma * self.gamma * w]
    }
}

/// The contact forces of (3.22)–(3.24): min ½‖F_d − G F_c‖² over F_c = F̂_c Λ, Λ ≥ 0,
/// plus ½ε‖Λ‖² (the 3 × 2n problem has many minimisers; the Tikhonov term picks the
/// least effort, as R does in (3.16)). Returns each contact's force (object frame) and
/// the residual ‖F_d − G F_c‖ (what Fig. 3.15 plots).
pub fn distribute(contacts: &[Contact], mu: f64, desired: Wrench, ridge: f64) -> (Vec<P2>, f64) {
    let cones = Cones::new(contacts, mu);
    let s = nnls::solve(&cones.cols, desired, ridge);
    (cones.forces(&s.lambda), s.residual)
}

/// Each contact's friction-cone edges and their wrenches, the columns of G F̂ in (3.22).
struct Cones {
    edges: Vec<[P2; 2]>,
    cols: Vec<Wrench>,
}

impl Cones {
    fn new(contacts: &[Contact], mu: f64) -> Self {
        let edges: Vec<[P2; 2]> = contacts.iter().map(|c| c.cone_edges(mu)).collect();
        let cols = contacts.iter().zip(&edges).flat_map(|(c, e)| [c.wrench(e[0]), c.wrench(e[1])]).collect();
        Self { edges, cols }
    }

    /// Each contact's force (object frame) for the edge multipliers Λ.
    fn forces(&self, lambda: &[f64]) -> Vec<P2> {
        self.edges
            .iter()
            .enumerate()
            .map(|(i, e)| {
                let (a, b) = (lambda[2 * i], lambda[2 * i + 1]);
                [a * e[0][0] + b * e[1][0], a * e[0][1] + b * e[1][1]]
            })
            .collect()
    }

    /// ‖F_d − G F̂ Λ‖.
    fn residual(&self, lambda: &[f64], desired: Wrench) -> f64 {
        let given: Wrench = std::array::from_fn(|r| self.cols.iter().zip(lambda).map(|(c, l)| c[r] * l).sum::<f64>());
        (0..3).map(|r| (desired[r] - given[r]).powi(2)).sum::<f64>().sqrt()
    }
}

/// (3.22)–(3.24) with each contact's force held within `max_force` (N): min ½‖F_d −
/// G F̂ Λ‖² + ½ε‖Λ‖² over Λ ⪰ 0 with ‖F̂ᵢ Λᵢ‖ ≤ f_max at every contact i, a second-order
/// cone program solved by clarabel. Returns what [`distribute`] returns, and is
/// [`distribute`] when that is within the bound (or `max_force` is infinite).
///
/// Departs from the printed problem, which has no bound: the thesis's robots are
/// velocity-commanded points that give any force, while an e-puck's wheels slip at
/// about 1.2 N. Unbounded, the QP may ask one robot for more than it can give; that
/// robot then gives its grip and the torque the others were to balance it with goes
/// unmet. Bounded, the others take what it cannot give, as far as the cones and the
/// torque allow (`the_grip_bound_moves_force_to_the_robot_that_has_some_left`).
pub fn distribute_within(contacts: &[Contact], mu: f64, desired: Wrench, ridge: f64, max_force: f64) -> (Vec<P2>, f64) {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT, SolverStatus,
    };
    // The unbounded solution, when it is within the bound, is the bounded one too (the
    // same objective on a smaller set that still holds it): the cone program only runs
    // when a robot is asked for more than its grip.
    let cones = Cones::new(contacts, mu);
    let free = nnls::solve(&cones.cols, desired, ridge);
    let free_forces = cones.forces(&free.lambda);
    let norm = |f: &P2| f[0].hypot(f[1]);
    if !max_force.is_finite() || free_forces.iter().all(|f| norm(f) <= max_force) {
        return (free_forces, free.residual);
    }
    let (edges, cols) = (&cones.edges, &cones.cols);
    let k = cols.len();
    // P = AᵀA + εI (upper triangle), q = −Aᵀ F_d.
    let p_rows: Vec<Vec<f64>> = (0..k)
        .map(|i| {
            (0..k)
                .map(|j| {
                    if j < i {
                        0.0
                    } else {
                        (0..3).map(|r| cols[i][r] * cols[j][r]).sum::<f64>() + if i == j { ridge } else { 0.0 }
                    }
                })
                .collect()
        })
        .collect();
    let q: Vec<f64> = cols.iter().map(|c| -(0..3).map(|r| c[r] * desired[r]).sum::<f64>()).collect();
    // Rows: −Λ + s = 0, s ⪰ 0; then per contact (f_max, F̂ᵢ Λᵢ) in the cone ‖(fx, fy)‖ ≤ f_max.
    let mut a_rows: Vec<Vec<f64>> = Vec::with_capacity(k + 3 * contacts.len());
    let mut b = Vec::with_capacity(k + 3 * contacts.len());
    for j in 0..k {
        let mut row = vec![0.0; k];
        row[j] = -1.0;
        a_rows.push(row);
        b.push(0.0);
    }
    for (i, e) in edges.iter().enumerate() {
        a_rows.push(vec![0.0; k]);
        b.push(max_force);
        for (along0, along1) in e[0].iter().zip(&e[1]) {
            let mut row = vec![0.0; k];
            row[2 * i] = -along0;
            row[2 * i + 1] = -along1;
            a_rows.push(row);
            b.push(0.0);
        }
    }
    let mut kinds = vec![NonnegativeConeT(k)];
    kinds.extend(contacts.iter().map(|_| SecondOrderConeT(3)));
    let settings = DefaultSettingsBuilder::default().verbose(false).build().expect("valid clarabel settings");
    let p_mat = CscMatrix::from(p_rows.iter().map(|r| r.iter()));
    let a_mat = CscMatrix::from(a_rows.iter().map(|r| r.iter()));
    let solved = match DefaultSolver::new(&p_mat, &q, &a_mat, &b, &kinds, settings) {
        Ok(mut solver) => {
            solver.solve();
            matches!(solver.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved)
                .then(|| solver.solution.x.iter().map(|v| v.max(0.0)).collect::<Vec<f64>>())
        }
        Err(_) => None,
    };
    // Should the solver fail: the unbounded forces, each cut to the grip (inside its cone
    // and the bound, what the plant would give of them).
    let lambda = solved.unwrap_or_else(|| {
        let cut: Vec<f64> = free_forces.iter().map(|f| (max_force / norm(f)).min(1.0)).collect();
        free.lambda.iter().enumerate().map(|(j, l)| l * cut[j / 2]).collect()
    });
    (cones.forces(&lambda), cones.residual(&lambda, desired))
}

/// Robot i's velocity command, (3.25) as the text means it: u = K_P (p* − p) + K_V
/// R(θ_o) f, the force it must give (object frame) turned into the world. (3.25) prints
/// R_o G(Θ) F_ci, a 3 × 2n matrix times a 2-vector; the force block of contact i's
/// columns of G is R_ci, and R_ci times F_ci in contact coordinates is the object-frame
/// force `f_object` taken here.
pub fn robot_command(p_star: P2, p: P2, object_theta: f64, f_object: P2, kp: f64, kv: f64) -> P2 {
    let (s, c) = object_theta.sin_cos();
    let f = [c * f_object[0] - s * f_object[1], s * f_object[0] + c * f_object[1]];
    [kp * (p_star[0] - p[0]) + kv * f[0], kp * (p_star[1] - p[1]) + kv * f[1]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{PI, TAU};

    #[test]
    fn the_wrap_around_row_catches_what_the_printed_one_misses() {
        // The thesis's 3-robot optimum: spaced by 0.489 and 1.054 rad, 3.827 across the wrap.
        let theta = [5.112, 4.623, 3.569];
        assert!(spacing_slack(&theta, 0.45).iter().all(|s| *s >= 0.0));
        // Two robots 0.1 rad apart across the wrap (θ = 0.05 and 6.23): they overlap.
        let close = [6.23, 0.05];
        // Sorted decreasing means the second is θ₂ = 0.05: gap θ₁ − θ₂ = 6.18, wrap gap 0.10.
        let fixed = spacing_slack(&close, 0.3);
        let printed = spacing_slack_as_printed(&close, 0.3);
        assert!(fixed[1] < 0.0, "the corrected row sees the 0.1 rad gap: {fixed:?}");
        assert!(printed.iter().all(|s| *s >= 0.0), "the printed row does not: {printed:?}");
        assert!((fixed[1] - (0.05 - 6.23 + TAU - 0.3)).abs() < 1e-12);
    }

    #[test]
    fn the_feedforward_is_a_limit_surface_point_of_the_desired_twist() {
        let ls = LimitSurface::new(0.6, 0.3, 0.0072, 9.81);
        let vd = [0.05, 0.02, 0.1];
        let (a, b) = (ls.feedforward(vd, 1e-6), ls.wrench(vd).unwrap());
        assert!((0..3).all(|i| (a[i] - b[i]).abs() < 1e-12), "{a:?} vs {b:?}");
        // As printed, with an actual velocity 20 % higher in the numerator: off the surface.
        let va = vd.map(|v| 1.2 * v);
        let norm = (vd[0].powi(2) + vd[1].powi(2) + (ls.gamma * vd[2]).powi(2)).sqrt();
        let printed = [ls.f_max * va[0] / norm, ls.f_max * va[1] / norm, ls.f_max * ls.gamma.powi(2) * va[2] / norm];
        let h = [ls.f_max.powi(2), ls.f_max.powi(2), (ls.f_max * ls.gamma).powi(2)];
        let on = |w: [f64; 3]| (0..3).map(|i| w[i] * w[i] / h[i]).sum::<f64>();
        assert!((on(ls.feedforward(vd, 1e-6)) - 1.0).abs() < 1e-12);
        assert!((on(printed) - 1.44).abs() < 1e-9);
        assert_eq!(ls.feedforward([0.0; 3], 1e-6), [0.0; 3]);
    }

    #[test]
    fn distributed_forces_stay_in_their_cones_and_meet_a_feasible_wrench() {
        // Two contacts behind the thesis's ellipse push it straight on.
        let cs = [Contact::on_ellipse(0.5, 0.2, PI - 0.3), Contact::on_ellipse(0.5, 0.2, PI + 0.3)];
        let (f, r) = distribute(&cs, 0.2, [1.0, 0.0, 0.0], 1e-6);
        assert!(r < 1e-3, "residual {r}");
        for (c, fi) in cs.iter().zip(&f) {
            let fn_ = fi[0] * c.n[0] + fi[1] * c.n[1];
            let t = c.tangent();
            let ft = fi[0] * t[0] + fi[1] * t[1];
            assert!(fn_ > 0.0 && ft.abs() <= 0.2 * fn_ + 1e-9, "outside its cone: {fi:?}");
        }
        // Pulling is impossible: the best is no force at all, residual ‖F_d‖.
        let (f, r) = distribute(&cs, 0.2, [-1.0, 0.0, 0.0], 1e-6);
        assert!((r - 1.0).abs() < 1e-6 && f.iter().all(|v| v[0].abs() < 1e-9 && v[1].abs() < 1e-9));
    }

    #[test]
    fn the_grip_bound_moves_force_to_the_robot_that_has_some_left() {
        // Two contacts behind the ellipse, a push that wants 2 N forward and a turn: the
        // unbounded distribution asks one robot for more than 1.2 N.
        let cs = [Contact::on_ellipse(0.5, 0.2, PI - 0.3), Contact::on_ellipse(0.5, 0.2, PI + 0.3)];
        let want = [2.2, 0.0, 0.05];
        let (free, r_free) = distribute(&cs, 0.2, want, 1e-6);
        let norm = |f: &P2| f[0].hypot(f[1]);
        assert!(free.iter().any(|f| norm(f) > 1.2) && r_free < 1e-3, "{free:?} {r_free}");
        let (held, r_held) = distribute_within(&cs, 0.2, want, 1e-6, 1.2);
        for (c, f) in cs.iter().zip(&held) {
            let t = c.tangent();
            let (fn_, ft) = (f[0] * c.n[0] + f[1] * c.n[1], f[0] * t[0] + f[1] * t[1]);
            assert!(norm(f) <= 1.2 + 1e-6, "over the grip: {held:?}");
            assert!(fn_ > 0.0 && ft.abs() <= 0.2 * fn_ + 1e-6, "outside its cone: {f:?}");
        }
        // Within the bound it is the best there is: no better than unbounded, and no
        // worse than the unbounded forces each cut to the grip (what the plant does).
        assert!(r_held >= r_free - 1e-9);
        let cut: Vec<P2> = free
            .iter()
            .map(|f| if norm(f) > 1.2 { [f[0] * 1.2 / norm(f), f[1] * 1.2 / norm(f)] } else { *f })
            .collect();
        let given = |fs: &[P2]| -> Wrench {
            let mut w = [0.0; 3];
            for (c, f) in cs.iter().zip(fs) {
                let wi = c.wrench(*f);
                (0..3).for_each(|r| w[r] += wi[r]);
            }
            w
        };
        let res = |fs: &[P2]| (0..3).map(|r| (want[r] - given(fs)[r]).powi(2)).sum::<f64>().sqrt();
        assert!((res(&held) - r_held).abs() < 1e-9);
        assert!(r_held < res(&cut) - 1e-3, "bounded {r_held} against cut {}", res(&cut));
        // A wrench within the grip is the unbounded one's, and no bound is the NNLS itself.
        let within = [1.0, 0.0, 0.0];
        assert_eq!(distribute_within(&cs, 0.2, within, 1e-6, 1.2), distribute(&cs, 0.2, within, 1e-6));
        assert_eq!(distribute_within(&cs, 0.2, want, 1e-6, f64::INFINITY), distribute(&cs, 0.2, want, 1e-6));
        // No feasible force pair does better: 200 000 random pairs inside the cones and
        // the grip (a simple LCG: the crate has no random numbers).
        let objective = |fs: &[P2]| 0.5 * res(fs).powi(2);
        let best = objective(&held);
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut unit = || {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..200_000 {
            let fs: Vec<P2> = cs
                .iter()
                .map(|c| {
                    let e = c.cone_edges(0.2);
                    let (a, b) = (1.25 * unit(), 1.25 * unit());
                    [a * e[0][0] + b * e[1][0], a * e[0][1] + b * e[1][1]]
                })
                .collect();
            if fs.iter().all(|f| norm(f) <= 1.2) {
                assert!(objective(&fs) >= best - 1e-6, "{fs:?} beats {held:?}");
            }
        }
    }

    #[test]
    fn the_robot_command_turns_the_contact_force_into_the_world() {
        // Object turned 90°: an object-frame force along +x is world +y.
        let u = robot_command([1.0, 0.0], [0.9, 0.0], PI / 2.0, [2.0, 0.0], 1.0, 0.5);
        assert!((u[0] - 0.1).abs() < 1e-12 && (u[1] - 1.0).abs() < 1e-12, "{u:?}");
    }
}
