//! The LTV MPC's QP condensed: the errors e₁ … e_p eliminated through the dynamics
//! (2.47), e_{i+1} = A_i e_i + B_i u_i + c_i, so that the QP is over the inputs and the
//! two slacks only (2p + 2 variables, dense), solved by the dual active-set method of
//! [`crate::dual_qp`]. It is the same problem clarabel solves in [`crate::ltv_mpc`]: the
//! condensing reads the very matrices `LtvMpc` writes for clarabel (the cost's Hessian,
//! the constraint rows and their bounds), so the two solutions can be compared on the
//! same problem (`pushswarm bench-mpc`).
//!
//! z = [u; e; s] = T y + t with y = [u; s]: the u and s rows of T are unit rows, the
//! e rows are M, the inputs' effect on the errors, and t holds m, their free response.

use crate::dual_qp::{DualQp, QpError};
use crate::ltv_mpc::LtvMpc;

/// The slacks' least curvature in the condensed cost (see `solve_condensed`).
const SLACK_CURVATURE: f64 = 1.0;

/// Buffers kept between steps.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    /// T, (7p + 2) × (2p + 2), row-major; t.
    t_mat: Vec<f64>,
    t_vec: Vec<f64>,
    /// P t + q.
    pt: Vec<f64>,
    h: Vec<f64>,
    g: Vec<f64>,
    c: Vec<f64>,
    bound: Vec<f64>,
    qp: DualQp,
}

/// A condensed solve's outcome: z = [u; e; s] as clarabel's solution holds it, and the
/// active-set changes it took.
#[derive(Debug, Clone)]
pub struct CondensedSolution {
    pub z: Vec<f64>,
    pub iterations: usize,
}

impl LtvMpc {
    /// Solves the QP of the current step (as the last `step` wrote it) by condensing and
    /// the dual active-set method.
    pub fn solve_condensed(&mut self) -> Result<CondensedSolution, QpError> {
        let p = self.p.horizon;
        let (nz, ny) = (7 * p + 2, 2 * p + 2);
        let w = &mut self.condensed;
        w.t_mat.clear();
        w.t_mat.resize(nz * ny, 0.0);
        w.t_vec.clear();
        w.t_vec.resize(nz, 0.0);
        for i in 0..2 * p {
            w.t_mat[i * ny + i] = 1.0;
        }
        w.t_mat[(7 * p) * ny + 2 * p] = 1.0;
        w.t_mat[(7 * p + 1) * ny + 2 * p + 1] = 1.0;
        // e_{i+1} = A_i e_i + B_i u_i + c_i (the rhs of the dynamics rows holds c_i, and
        // A_0 e_0 for i = 0).
        let dyn0 = self.rows.dynamics;
        for i in 0..p {
            let s = &self.steps[i];
            let row = |k: usize| 2 * p + 5 * i + k; // z row of e_{i+1}, component k
            for k in 0..5 {
                let mut m = self.b[dyn0 + 5 * i + k];
                if i > 0 {
                    for l in 0..5 {
                        let prev = 2 * p + 5 * (i - 1) + l;
                        m += s.a[k][l] * w.t_vec[prev];
                        for col in 0..2 * i {
                            w.t_mat[row(k) * ny + col] += s.a[k][l] * w.t_mat[prev * ny + col];
                        }
                    }
                }
                w.t_vec[row(k)] = m;
                for q in 0..2 {
                    w.t_mat[row(k) * ny + 2 * i + q] += s.b[k][q];
                }
            }
        }
        // Where each row of T is nonzero: u and s rows one entry, e_{j} rows the inputs
        // before step j (columns 0 … 2j − 1).
        let span = |r: usize| -> (usize, usize) {
            if r < 2 * p {
                (r, r + 1)
            } else if r < 7 * p {
                (0, 2 * ((r - 2 * p) / 5 + 1))
            } else {
                (r - 5 * p, r - 5 * p + 1)
            }
        };
        // Cost: H = Tᵀ P T, g = Tᵀ (P t + q), from P's upper triangle entry by entry.
        w.h.clear();
        w.h.resize(ny * ny, 0.0);
        w.pt.clear();
        w.pt.resize(nz, 0.0); // P t + q
        w.pt.copy_from_slice(&self.q);
        let pm = &self.p_mat;
        for col in 0..nz {
            let (c0, c1) = span(col);
            for idx in pm.colptr[col]..pm.colptr[col + 1] {
                let (row, v) = (pm.rowval[idx], pm.nzval[idx]);
                let (r0, r1) = span(row);
                w.pt[row] += v * w.t_vec[col];
                if row != col {
                    w.pt[col] += v * w.t_vec[row];
                }
                for a in r0..r1 {
                    let ta = v * w.t_mat[row * ny + a];
                    if ta == 0.0 {
                        continue;
                    }
                    for b in c0..c1 {
                        let x = ta * w.t_mat[col * ny + b];
                        w.h[a * ny + b] += x;
                        if row != col {
                            w.h[b * ny + a] += x;
                        }
                    }
                }
            }
        }
        // The slacks' curvature: clarabel's 1e-6 puts the unconstrained minimum at
        // s = −slack_weight / 1e-6 = −1e12, where the dual method starts; at SLACK_CURVATURE
        // the change to the cost is below 1e-6 relative while s < 1 (its linear penalty
        // is 1e6 per unit).
        for k in 2 * p..ny {
            w.h[k * ny + k] = w.h[k * ny + k].max(SLACK_CURVATURE);
        }
        w.g.clear();
        w.g.resize(ny, 0.0);
        for r in 0..nz {
            let (r0, r1) = span(r);
            for a in r0..r1 {
                w.g[a] += w.t_mat[r * ny + a] * w.pt[r];
            }
        }
        // Inequality rows: A z ≤ b becomes (A T) y ≤ b − A t.
        let first = self.rows.dynamics + 5 * p;
        let rows = self.rows.total - first;
        w.c.clear();
        w.c.resize(rows * ny, 0.0);
        w.bound.clear();
        w.bound.extend_from_slice(&self.b[first..]);
        let am = &self.a.matrix;
        for col in 0..nz {
            let (c0, c1) = span(col);
            for idx in am.colptr[col]..am.colptr[col + 1] {
                let row = am.rowval[idx];
                if row < first {
                    continue;
                }
                let (r, v) = (row - first, am.nzval[idx]);
                for k in c0..c1 {
                    w.c[r * ny + k] += v * w.t_mat[col * ny + k];
                }
                w.bound[r] -= v * w.t_vec[col];
            }
        }
        // Rows scaled to unit normals, so that "most violated" is a distance.
        for r in 0..rows {
            let norm = w.c[r * ny..(r + 1) * ny].iter().map(|v| v * v).sum::<f64>().sqrt();
            if norm > 0.0 {
                w.c[r * ny..(r + 1) * ny].iter_mut().for_each(|v| *v /= norm);
                w.bound[r] /= norm;
            }
        }
        let sol = w.qp.solve(&w.h, &w.g, &w.c, &w.bound, 1e-9)?;
        let z = (0..nz)
            .map(|r| {
                let (r0, r1) = span(r);
                (r0..r1).map(|k| w.t_mat[r * ny + k] * sol.x[k]).sum::<f64>() + w.t_vec[r]
            })
            .collect();
        Ok(CondensedSolution { z, iterations: sol.iterations })
    }
}

/// The tests' plant: a unicycle state [x, y, θ, v, ω] driven by one 0.1 s step of (v, ω).
#[cfg(test)]
fn drive(x: &mut [f64; 5], v: f64, omega: f64) {
    let mut pose = [x[0], x[1], x[2]];
    mechanics::kinematics::advance_unicycle(&mut pose, v, omega, 0.1, 10);
    x[..3].copy_from_slice(&pose);
    x[3] = v;
    x[4] = omega;
}

/// The bench's problem: an S-curve under the pushing constraint, six obstacles beside it.
#[cfg(test)]
fn bench_problem() -> (crate::reference::Trajectory, Vec<crate::ltv_mpc::DiscObstacle>) {
    let path: Vec<[f64; 2]> =
        (0..=200).map(|i| i as f64 / 200.0).map(|s| [1.2 * s, 0.15 * (std::f64::consts::TAU * s).sin()]).collect();
    let traj = crate::reference::Trajectory::along(&path, 0.05, 0.1, 0.1, false);
    let obstacles = (0..6)
        .map(|k| crate::ltv_mpc::DiscObstacle { center: [0.2 * k as f64, 0.35 - 0.7 * (k % 2) as f64], radius: 0.1 })
        .collect();
    (traj, obstacles)
}

#[cfg(test)]
mod tests {
    use super::{bench_problem, drive};
    use crate::ltv_mpc::{LtvMpc, MpcParams, PushConstraint};

    /// On the bench's problems (an S-curve under the pushing constraint, six obstacles
    /// beside it), the condensed solve and clarabel's agree on the inputs.
    #[test]
    fn the_condensed_solve_matches_clarabels() {
        let (traj, obstacles) = bench_problem();
        let mut mpc = LtvMpc::new(MpcParams { horizon: 15, ..MpcParams::default() });
        let push = PushConstraint { r_plus: 0.21, r_minus: -0.21, y_or: 0.0 };
        let mut x = [0.0, 0.01, 0.0, 0.0, 0.0];
        let mut worst: f64 = 0.0;
        for k in 0..150 {
            let out = mpc.step(&x, &traj, k as f64 * 0.1, Some(push), &obstacles);
            assert!(out.solved);
            let theirs: Vec<[f64; 2]> = mpc.planned_inputs();
            let ours = mpc.solve_condensed().expect("the condensed QP solves");
            for (i, u) in theirs.iter().enumerate() {
                worst = worst.max((ours.z[2 * i] - u[0]).abs()).max((ours.z[2 * i + 1] - u[1]).abs());
            }
            drive(&mut x, out.v, out.omega);
        }
        // Clarabel stops at 1e-6 tolerances; u is in m/s² and rad/s².
        assert!(worst < 1e-3, "largest input difference {worst}");
    }
}

/// Where the two solvers' inputs differ (clarabel stops at 1e-6 tolerances), the
/// condensed solution is the better one: its cost is lower and it violates nothing.
#[cfg(test)]
mod optimality {
    use super::{bench_problem, drive};
    use crate::ltv_mpc::{LtvMpc, MpcParams, PushConstraint};

    fn cost_and_violation(mpc: &LtvMpc, z: &[f64]) -> (f64, f64) {
        let pm = &mpc.p_mat;
        let mut c = 0.0;
        for (col, zc) in z.iter().enumerate() {
            for idx in pm.colptr[col]..pm.colptr[col + 1] {
                let (row, v) = (pm.rowval[idx], pm.nzval[idx]);
                let f = if row == col { 0.5 } else { 1.0 };
                c += f * v * z[row] * zc;
            }
            c += mpc.q[col] * zc;
        }
        let am = &mpc.a.matrix;
        let mut az = vec![0.0; mpc.rows.total];
        for (col, zc) in z.iter().enumerate() {
            for idx in am.colptr[col]..am.colptr[col + 1] {
                az[am.rowval[idx]] += am.nzval[idx] * zc;
            }
        }
        let first = mpc.rows.dynamics + 5 * mpc.p.horizon;
        let viol = az
            .iter()
            .zip(&mpc.b)
            .enumerate()
            .map(|(r, (a, b))| if r < first { (a - b).abs() } else { (a - b).max(0.0) })
            .fold(0.0, f64::max);
        (c, viol)
    }

    #[test]
    fn where_the_solvers_differ_the_condensed_solution_costs_less() {
        let (traj, obstacles) = bench_problem();
        let mut mpc = LtvMpc::new(MpcParams { horizon: 15, ..MpcParams::default() });
        let push = PushConstraint { r_plus: 0.21, r_minus: -0.21, y_or: 0.0 };
        let mut x = [0.0, 0.01, 0.0, 0.0, 0.0];
        let mut differed = 0;
        for k in 0..150 {
            let out = mpc.step(&x, &traj, k as f64 * 0.1, Some(push), &obstacles);
            let theirs = mpc.solver_solution();
            let ours = mpc.solve_condensed().unwrap();
            let worst = theirs.iter().zip(&ours.z).take(30).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            let (ca, va) = cost_and_violation(&mpc, &theirs);
            let (cb, vb) = cost_and_violation(&mpc, &ours.z);
            assert!(vb < 1e-9 && va < 1e-6, "step {k}: violations {va:e} (clarabel), {vb:e} (condensed)");
            if worst > 2e-4 {
                differed += 1;
                assert!(cb < ca, "step {k}: inputs {worst:e} apart, the condensed cost {cb} not below {ca}");
            }
            drive(&mut x, out.v, out.omega);
        }
        assert!(differed > 0, "the solvers never differed: the test checks nothing");
    }
}
