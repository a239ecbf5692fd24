//! A dense strictly convex QP solver, min ½ xᵀ G x + aᵀ x subject to C x ≤ b, by the
//! dual active-set method of Goldfarb and Idnani (A numerically stable dual method for
//! solving strictly convex quadratic programs, Math. Programming 27, 1983): start at
//! the unconstrained minimum, add the most violated constraint, take primal and dual
//! steps, drop constraints whose multipliers would turn negative; the factors
//! J = L⁻ᵀ Q and R of the active normals are updated by Givens rotations, never
//! refactored.
//!
//! Hand-written, for the condensed MPC ([`crate::condensed`]): a few dozen variables,
//! a few hundred rows of which a handful are active, where an interior-point method
//! pays for every row at every iteration. The Rust port of quadprog that implements the
//! same method is GPL-2.0, which this MIT/Apache project cannot take; clarabel (the
//! reference solver here) is general and sparse.

/// The solver's failures.
#[derive(Debug, Clone, PartialEq)]
pub enum QpError {
    /// G is not positive definite (its Cholesky factorisation failed at this pivot).
    NotPositiveDefinite(usize),
    /// The constraints admit no point.
    Infeasible,
    /// More active-set changes than the limit.
    IterationLimit,
    /// G, a, C or b holds a NaN or an infinity.
    NotFinite,
}

/// A solution: x, the multipliers of the constraints (0 when inactive) and the number
/// of active-set changes it took.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    pub x: Vec<f64>,
    pub multipliers: Vec<f64>,
    pub iterations: usize,
}

/// Reusable workspace: its buffers keep their capacity from solve to solve (a solve
/// allocates its result and one n-vector).
#[derive(Debug, Clone, Default)]
pub struct DualQp {
    n: usize,
    /// J, n × n, row-major.
    j: Vec<f64>,
    /// R, upper triangular, n × n, row-major (the first q columns used).
    r: Vec<f64>,
    active: Vec<usize>,
    u: Vec<f64>,
    d: Vec<f64>,
    z: Vec<f64>,
    rr: Vec<f64>,
    x: Vec<f64>,
    np: Vec<f64>,
}

impl DualQp {
    /// Solves min ½ xᵀ G x + aᵀ x, C x ≤ b, with G (n × n) and C (m × n) row-major.
    /// `tol` is the largest violation accepted, in the constraints' units.
    pub fn solve(&mut self, g: &[f64], a: &[f64], c: &[f64], b: &[f64], tol: f64) -> Result<QpSolution, QpError> {
        let n = a.len();
        let m = b.len();
        assert!(g.len() == n * n && c.len() == m * n, "G is {} for n = {n}, C {} for m = {m}", g.len(), c.len());
        if [g, a, c, b].iter().any(|v| v.iter().any(|x| !x.is_finite())) {
            return Err(QpError::NotFinite);
        }
        self.reset(n);
        self.factor(g)?;
        // x = −G⁻¹ a = −J Jᵀ a.
        let jta: Vec<f64> = (0..n).map(|i| (0..n).map(|k| self.j[k * n + i] * a[k]).sum()).collect();
        for r in 0..n {
            self.x[r] = -(0..n).map(|i| self.j[r * n + i] * jta[i]).sum::<f64>();
        }
        let limit = 10 * (n + m) + 50;
        let mut iterations = 0;
        loop {
            // Step 1: the most violated constraint (in the ≥ form −cᵀx ≥ −b).
            let mut worst = (0.0, usize::MAX);
            for k in 0..m {
                if self.active.contains(&k) {
                    continue;
                }
                let s = b[k] - dot(&c[k * n..(k + 1) * n], &self.x);
                if s < -tol && s < worst.0 {
                    worst = (s, k);
                }
            }
            if worst.1 == usize::MAX {
                let mut multipliers = vec![0.0; m];
                for (i, &k) in self.active.iter().enumerate() {
                    multipliers[k] = self.u[i];
                }
                return Ok(QpSolution { x: self.x.clone(), multipliers, iterations });
            }
            let p = worst.1;
            for i in 0..n {
                self.np[i] = -c[p * n + i];
            }
            let mut u_p = 0.0;
            // Step 2: steps towards satisfying p.
            loop {
                iterations += 1;
                if iterations > limit {
                    return Err(QpError::IterationLimit);
                }
                let q = self.active.len();
                // d = Jᵀ n_p; z = J₂ d₂; r = R⁻¹ d₁.
                for i in 0..n {
                    self.d[i] = (0..n).map(|k| self.j[k * n + i] * self.np[k]).sum();
                }
                for row in 0..n {
                    self.z[row] = (q..n).map(|i| self.j[row * n + i] * self.d[i]).sum();
                }
                for i in (0..q).rev() {
                    let s: f64 = (i + 1..q).map(|k| self.r[i * n + k] * self.rr[k]).sum();
                    self.rr[i] = (self.d[i] - s) / self.r[i * n + i];
                }
                // Partial step: the first active multiplier to reach 0.
                let mut t1 = (f64::INFINITY, usize::MAX);
                for i in 0..q {
                    if self.rr[i] > 0.0 {
                        let t = self.u[i] / self.rr[i];
                        if t < t1.0 {
                            t1 = (t, i);
                        }
                    }
                }
                // Full step: p satisfied. zᵀn_p = ‖d₂‖², computed so that rounding
                // cannot make it negative, and judged against ‖d‖².
                let zn: f64 = self.d[q..].iter().map(|v| v * v).sum();
                let dd: f64 = self.d.iter().map(|v| v * v).sum();
                let t2 = if zn > 1e-14 * dd {
                    let s = dot(&self.np, &self.x) + b[p];
                    -s / zn
                } else {
                    f64::INFINITY
                };
                let t = t1.0.min(t2);
                if !t.is_finite() {
                    return Err(QpError::Infeasible);
                }
                if t2.is_finite() {
                    for i in 0..n {
                        self.x[i] += t * self.z[i];
                    }
                }
                for i in 0..q {
                    // Rounding must not leave a multiplier below 0 (a negative t1 next).
                    self.u[i] = (self.u[i] - t * self.rr[i]).max(0.0);
                }
                u_p += t;
                if t2.is_finite() && t2 <= t1.0 {
                    self.add(p, u_p);
                    break;
                }
                self.drop(t1.1);
            }
        }
    }

    fn reset(&mut self, n: usize) {
        self.n = n;
        for v in [&mut self.j, &mut self.r] {
            v.clear();
            v.resize(n * n, 0.0);
        }
        for v in [&mut self.d, &mut self.z, &mut self.rr, &mut self.x, &mut self.np] {
            v.clear();
            v.resize(n, 0.0);
        }
        self.active.clear();
        self.u.clear();
    }

    /// J = L⁻ᵀ from the Cholesky factor L of G.
    fn factor(&mut self, g: &[f64]) -> Result<(), QpError> {
        let n = self.n;
        // L (lower, row-major) into r's storage for the moment.
        let l = &mut self.r;
        for i in 0..n {
            for k in 0..=i {
                let s: f64 = (0..k).map(|m| l[i * n + m] * l[k * n + m]).sum();
                if i == k {
                    let v = g[i * n + i] - s;
                    if v <= 0.0 || !v.is_finite() {
                        return Err(QpError::NotPositiveDefinite(i));
                    }
                    l[i * n + i] = v.sqrt();
                } else {
                    l[i * n + k] = (g[i * n + k] - s) / l[k * n + k];
                }
            }
        }
        // L⁻¹ by forward substitution, column by column, then J = (L⁻¹)ᵀ.
        for col in 0..n {
            for i in col..n {
                let rhs = if i == col { 1.0 } else { 0.0 };
                let s: f64 = (col..i).map(|m| self.r[i * n + m] * self.j[col * n + m]).sum();
                // j[col][i] holds (L⁻¹)[i][col] = J[col][i].
                self.j[col * n + i] = (rhs - s) / self.r[i * n + i];
            }
        }
        self.r.iter_mut().for_each(|v| *v = 0.0);
        Ok(())
    }

    /// Adds constraint `k` (normal in `np`, d = Jᵀ n_p current) with multiplier `u`:
    /// rotates d₂ onto its first entry, J's columns with it, and appends [d₁; δ] to R.
    fn add(&mut self, k: usize, u: f64) {
        let (n, q) = (self.n, self.active.len());
        for i in (q + 1..n).rev() {
            let (a, b) = (self.d[i - 1], self.d[i]);
            if b == 0.0 {
                continue;
            }
            let h = a.hypot(b);
            let (c, s) = (a / h, b / h);
            self.d[i - 1] = h;
            self.d[i] = 0.0;
            for row in 0..n {
                let (x, y) = (self.j[row * n + i - 1], self.j[row * n + i]);
                self.j[row * n + i - 1] = c * x + s * y;
                self.j[row * n + i] = -s * x + c * y;
            }
        }
        for i in 0..=q {
            self.r[i * n + q] = self.d[i];
        }
        self.active.push(k);
        self.u.push(u);
    }

    /// Drops the `i`-th active constraint: removes its column of R and restores R's
    /// triangle by Givens rotations, J's columns with them.
    fn drop(&mut self, i: usize) {
        let (n, q) = (self.n, self.active.len());
        for col in i..q - 1 {
            for row in 0..n {
                self.r[row * n + col] = self.r[row * n + col + 1];
            }
        }
        for row in 0..n {
            self.r[row * n + q - 1] = 0.0;
        }
        for k in i..q - 1 {
            let (a, b) = (self.r[k * n + k], self.r[(k + 1) * n + k]);
            if b == 0.0 {
                continue;
            }
            let h = a.hypot(b);
            let (c, s) = (a / h, b / h);
            for col in k..q - 1 {
                let (x, y) = (self.r[k * n + col], self.r[(k + 1) * n + col]);
                self.r[k * n + col] = c * x + s * y;
                self.r[(k + 1) * n + col] = -s * x + c * y;
            }
            for row in 0..n {
                let (x, y) = (self.j[row * n + k], self.j[row * n + k + 1]);
                self.j[row * n + k] = c * x + s * y;
                self.j[row * n + k + 1] = -s * x + c * y;
            }
        }
        self.active.remove(i);
        self.u.remove(i);
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hand_worked_problem() {
        // min ½(x² + y²) + x s.t. x + 2y ≥ 1, i.e. −x − 2y ≤ −1: x = −0.6, y = 0.8.
        let s = DualQp::default().solve(&[1.0, 0.0, 0.0, 1.0], &[1.0, 0.0], &[-1.0, -2.0], &[-1.0], 1e-12).unwrap();
        assert!((s.x[0] + 0.6).abs() < 1e-12 && (s.x[1] - 0.8).abs() < 1e-12, "{s:?}");
        // The multiplier: ∇f = (0.4, 0.8) = λ (1, 2) → λ = 0.4.
        assert!((s.multipliers[0] - 0.4).abs() < 1e-12);
        // Unconstrained optimum feasible: no iteration.
        let s = DualQp::default().solve(&[2.0, 0.0, 0.0, 2.0], &[-2.0, 0.0], &[1.0, 1.0], &[5.0], 1e-12).unwrap();
        assert!((s.x[0] - 1.0).abs() < 1e-12 && s.x[1].abs() < 1e-12 && s.iterations == 0, "{s:?}");
    }

    #[test]
    fn infeasible_and_indefinite_problems_are_errors() {
        // x ≤ −1 and −x ≤ −1 (x ≥ 1).
        let e = DualQp::default().solve(&[1.0], &[0.0], &[1.0, -1.0], &[-1.0, -1.0], 1e-12);
        assert_eq!(e, Err(QpError::Infeasible));
        let e = DualQp::default().solve(&[1.0, 2.0, 2.0, 1.0], &[0.0, 0.0], &[], &[], 1e-12);
        assert_eq!(e, Err(QpError::NotPositiveDefinite(1)));
        // A NaN anywhere is an error, not a NaN "solution".
        let e = DualQp::default().solve(&[1.0], &[0.0], &[1.0], &[f64::NAN], 1e-12);
        assert_eq!(e, Err(QpError::NotFinite));
    }

    /// Random strictly convex QPs with many constraints, checked against the KKT
    /// conditions: feasibility, multipliers ≥ 0, complementarity, stationarity.
    #[test]
    fn random_problems_meet_the_kkt_conditions() {
        let mut seed = 7_u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let mut qp = DualQp::default();
        for case in 0..200 {
            let n = 2 + case % 12;
            let m = 3 * n;
            let f: Vec<f64> = (0..n * n).map(|_| rnd()).collect();
            // G = FᵀF + I.
            let mut g = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    g[i * n + j] =
                        (0..n).map(|k| f[k * n + i] * f[k * n + j]).sum::<f64>() + if i == j { 1.0 } else { 0.0 };
                }
            }
            let a: Vec<f64> = (0..n).map(|_| 3.0 * rnd()).collect();
            let c: Vec<f64> = (0..m * n).map(|_| rnd()).collect();
            // Feasible by construction: x = 0 satisfies every row with margin.
            let b: Vec<f64> = (0..m).map(|_| 0.1 + rnd().abs()).collect();
            let s = qp.solve(&g, &a, &c, &b, 1e-10).unwrap_or_else(|e| panic!("case {case}: {e:?}"));
            for k in 0..m {
                let ax = dot(&c[k * n..(k + 1) * n], &s.x);
                assert!(ax <= b[k] + 1e-8, "case {case}: row {k} violated by {}", ax - b[k]);
                assert!(s.multipliers[k] >= -1e-10, "case {case}: λ{k} = {}", s.multipliers[k]);
                assert!(s.multipliers[k] * (b[k] - ax) < 1e-8, "case {case}: complementarity at {k}");
            }
            for i in 0..n {
                let grad = dot(&g[i * n..(i + 1) * n], &s.x) + a[i];
                let ct: f64 = (0..m).map(|k| c[k * n + i] * s.multipliers[k]).sum();
                assert!((grad + ct).abs() < 1e-7, "case {case}: stationarity {i}: {}", grad + ct);
            }
        }
    }
}
