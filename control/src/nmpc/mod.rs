//! NMPC with wheel-slip avoidance, thesis §2.3.2: problem (2.14) over the inputs alone
//! (the recursive elimination the thesis takes from [42]: z = (u(0), …, u(M−1)), the
//! states predicted by (2.18), u(i) = u(M−1) for i ≥ M), cost (2.15) on the error (2.16)
//! with W = W_N = 0, and the constraints (2.19) and (2.31)–(2.33) at every step of the
//! horizon. Each step is solved by optimization_engine's augmented Lagrangian method
//! with PANOC inner solves, the torques boxed by the motors' limit, warm-started from the
//! previous step's solution shifted by one and its multipliers.
//!
//! Gradients are exact: the cost's and ∇(dᵀ F₁) by one backward (adjoint) sweep through
//! the Euler rollout, with the model's hand-written partials ([`model`]).

pub mod model;

use model::{Model, Q, U};
use optimization_engine::alm::{AlmCache, AlmFactory, AlmOptimizer, AlmProblem, NO_JACOBIAN_MAPPING, NO_MAPPING};
use optimization_engine::constraints::Rectangle;
use optimization_engine::panoc::PANOCCache;
use optimization_engine::SolverError;
use std::cell::RefCell;

/// Rows of G per step: 5 for (2.31)–(2.33) when on, 4 for the position box (2.19a–d) and
/// 4 for the wheel speeds (2.19e–h).
const SLIP_ROWS: usize = 5;
const STATE_ROWS: usize = 8;

/// Parameters of the controller. Defaults: §2.3.4's (Q = diag(2.5, 5, 0.25, 0.05, 0.05),
/// P = 4 Q, x_lim = y_lim = 10 m, Ω_lim = 4π rad/s, μ = 0.5, N = 15, M = 6, T_s = 0.1 s).
#[derive(Debug, Clone, PartialEq)]
pub struct NmpcParams {
    pub horizon: usize,
    pub control_horizon: usize,
    pub ts: f64,
    pub q: [f64; 5],
    /// P = terminal_scale · Q.
    pub terminal_scale: f64,
    /// The wheels' friction the controller assumes (μ of (2.31)–(2.32)).
    pub mu: f64,
    /// Whether (2.31)–(2.33) are imposed (the thesis runs with and without).
    pub slip_constraint: bool,
    pub position_limit: f64,
    pub wheel_speed_max: f64,
    pub max_torque: f64,
    /// PANOC's and the ALM's tolerances (the constraint rows are dimensionless).
    pub tolerance: f64,
    pub max_outer_iterations: usize,
    pub max_inner_iterations: usize,
}

impl Default for NmpcParams {
    fn default() -> Self {
        let q = [2.5, 5.0, 0.25, 0.05, 0.05];
        Self {
            horizon: 15,
            control_horizon: 6,
            ts: 0.1,
            q,
            terminal_scale: 4.0,
            mu: 0.5,
            slip_constraint: true,
            position_limit: 10.0,
            wheel_speed_max: 4.0 * std::f64::consts::PI,
            max_torque: 4.0,
            tolerance: 1e-4,
            max_outer_iterations: 20,
            max_inner_iterations: 300,
        }
    }
}

/// One step's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct NmpcOutput {
    /// u(0) = [τ_R, τ_L], N m.
    pub torque: U,
    /// The solver converged (within its iteration limits); otherwise `torque` is its
    /// last iterate, still inside the torque box.
    pub solved: bool,
    /// ALM outer and PANOC inner iterations.
    pub outer_iterations: usize,
    pub inner_iterations: usize,
    pub cost: f64,
    /// The ALM's ‖Δy‖ / c at the end (optimization_engine's measure of how far F₁(z) is
    /// from C, the constraints holding).
    pub infeasibility: f64,
}

/// The rollout's buffers (interior mutability: the solver's callbacks take `&self`).
struct Rollout {
    q: Vec<Q>,
}

pub struct Nmpc {
    p: NmpcParams,
    model: Model,
    cache: AlmCache,
    z: Vec<f64>,
    multipliers: Option<Vec<f64>>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    c_upper: Vec<f64>,
    y_lower: Vec<f64>,
    y_upper: Vec<f64>,
}

impl Nmpc {
    pub fn new(p: NmpcParams, robot: model::RobotParams) -> Self {
        assert!(p.horizon >= 2 && p.control_horizon >= 1 && p.control_horizon <= p.horizon);
        let nz = 2 * p.control_horizon;
        let n1 = p.horizon * rows_per_step(&p);
        let cache = AlmCache::new(PANOCCache::new(nz, p.tolerance, 8), n1, 0);
        Self {
            model: Model::new(robot),
            cache,
            z: vec![0.0; nz],
            multipliers: None,
            lower: vec![-p.max_torque; nz],
            upper: vec![p.max_torque; nz],
            c_upper: vec![0.0; n1],
            y_lower: vec![0.0; n1],
            y_upper: vec![1e12; n1],
            p,
        }
    }

    pub fn params(&self) -> &NmpcParams {
        &self.p
    }

    /// Forgets the warm start (a new trajectory).
    pub fn reset(&mut self) {
        self.z.iter_mut().for_each(|v| *v = 0.0);
        self.multipliers = None;
    }

    /// One control period from the measured state `q0` = [x, y, θ, v, ω] (v, ω of the
    /// axle's midpoint) towards `reference`, the desired states at steps 1 … N.
    pub fn step(&mut self, q0: &Q, reference: &[Q]) -> Result<NmpcOutput, String> {
        let p = &self.p;
        if reference.len() != p.horizon {
            return Err(format!("the reference has {} states, the horizon is {}", reference.len(), p.horizon));
        }
        if q0.iter().chain(reference.iter().flatten()).any(|v| !v.is_finite()) {
            return Err("non-finite state or reference".into());
        }
        // Warm start: the previous inputs one step on.
        let m = p.control_horizon;
        self.z.copy_within(2.., 0);
        if m > 1 {
            let (a, b) = (self.z[2 * m - 4], self.z[2 * m - 3]);
            self.z[2 * m - 2] = a;
            self.z[2 * m - 1] = b;
        }
        let problem =
            Shooting { p, model: &self.model, q0: *q0, reference, ws: RefCell::new(Rollout { q: Vec::new() }) };
        let n1 = self.c_upper.len();
        let set_c = Rectangle::new(None, Some(&self.c_upper));
        let set_y = Rectangle::new(Some(&self.y_lower), Some(&self.y_upper));
        let bounds = Rectangle::new(Some(&self.lower), Some(&self.upper));
        let f = |z: &[f64], c: &mut f64| -> Result<(), SolverError> {
            *c = problem.cost(z);
            Ok(())
        };
        let df = |z: &[f64], g: &mut [f64]| -> Result<(), SolverError> {
            problem.cost_gradient(z, g);
            Ok(())
        };
        let f1 = |z: &[f64], out: &mut [f64]| -> Result<(), SolverError> {
            problem.constraints(z, out);
            Ok(())
        };
        let jf1t = |z: &[f64], d: &[f64], out: &mut [f64]| -> Result<(), SolverError> {
            problem.constraints_adjoint(z, d, out);
            Ok(())
        };
        let factory = AlmFactory::new(f, df, Some(f1), Some(jf1t), NO_MAPPING, NO_JACOBIAN_MAPPING, Some(set_c), 0);
        let alm = AlmProblem::new(
            bounds,
            Some(set_c),
            Some(set_y),
            |z: &[f64], xi: &[f64], c: &mut f64| factory.psi(z, xi, c),
            |z: &[f64], xi: &[f64], g: &mut [f64]| factory.d_psi(z, xi, g),
            Some(f1),
            NO_MAPPING,
            n1,
            0,
        );
        let mut opt = AlmOptimizer::new(&mut self.cache, alm)
            .with_max_outer_iterations(p.max_outer_iterations)
            .with_max_inner_iterations(p.max_inner_iterations)
            .with_delta_tolerance(p.tolerance)
            .with_epsilon_tolerance(p.tolerance)
            .with_initial_penalty(10.0);
        if let Some(y) = &self.multipliers {
            opt = opt.with_initial_lagrange_multipliers(y);
        }
        let status = opt.solve(&mut self.z).map_err(|e| format!("NMPC solve: {e:?}"))?;
        self.multipliers = status.lagrange_multipliers().clone();
        let solved = status.exit_status() == optimization_engine::core::ExitStatus::Converged;
        if self.z.iter().any(|v| !v.is_finite()) {
            self.reset();
            return Err("the NMPC's solution is not finite".into());
        }
        Ok(NmpcOutput {
            torque: [self.z[0], self.z[1]],
            solved,
            outer_iterations: status.num_outer_iterations(),
            inner_iterations: status.num_inner_iterations(),
            cost: status.cost(),
            infeasibility: status.delta_y_norm_over_c(),
        })
    }

    /// The states the last solution predicts, q(0) … q(N).
    pub fn predict(&self, q0: &Q) -> Vec<Q> {
        let mut q = vec![*q0];
        for k in 0..self.p.horizon {
            let u = input(&self.z, k, self.p.control_horizon);
            q.push(self.model.step(&q[k], &u, self.p.ts));
        }
        q
    }

    pub fn model(&self) -> &Model {
        &self.model
    }
}

fn rows_per_step(p: &NmpcParams) -> usize {
    STATE_ROWS + if p.slip_constraint { SLIP_ROWS } else { 0 }
}

/// u(k) from z: the last control move is held beyond the control horizon.
fn input(z: &[f64], k: usize, m: usize) -> U {
    let i = k.min(m - 1);
    [z[2 * i], z[2 * i + 1]]
}

/// The single-shooting problem of one step.
struct Shooting<'a> {
    p: &'a NmpcParams,
    model: &'a Model,
    q0: Q,
    reference: &'a [Q],
    ws: RefCell<Rollout>,
}

impl Shooting<'_> {
    fn rollout(&self, z: &[f64]) {
        let mut ws = self.ws.borrow_mut();
        ws.q.clear();
        ws.q.push(self.q0);
        for k in 0..self.p.horizon {
            let u = input(z, k, self.p.control_horizon);
            let next = self.model.step(&ws.q[k], &u, self.p.ts);
            ws.q.push(next);
        }
    }

    /// (2.16)–(2.17): e = R(θ)(q̂ − q_ref), with the heading error wrapped.
    fn error(q: &Q, r: &Q) -> [f64; 5] {
        let (s, c) = q[2].sin_cos();
        let (dx, dy) = (q[0] - r[0], q[1] - r[1]);
        let dth = mechanics::kinematics::wrap_angle(q[2] - r[2]);
        [c * dx + s * dy, -s * dx + c * dy, dth, q[3] - r[3], q[4] - r[4]]
    }

    fn weight(&self, k: usize) -> [f64; 5] {
        let s = if k == self.p.horizon { self.p.terminal_scale } else { 1.0 };
        self.p.q.map(|v| v * s)
    }

    /// (2.15) with W = W_N = 0.
    fn cost(&self, z: &[f64]) -> f64 {
        self.rollout(z);
        let ws = self.ws.borrow();
        (1..=self.p.horizon)
            .map(|k| {
                let e = Self::error(&ws.q[k], &self.reference[k - 1]);
                let w = self.weight(k);
                (0..5).map(|i| w[i] * e[i] * e[i]).sum::<f64>()
            })
            .sum()
    }

    fn cost_gradient(&self, z: &[f64], g: &mut [f64]) {
        self.rollout(z);
        self.adjoint(
            z,
            |k, q, _u| {
                if k == 0 {
                    return ([0.0; 5], [0.0; 2]);
                }
                let e = Self::error(q, &self.reference[k - 1]);
                let w = self.weight(k);
                let (s, c) = q[2].sin_cos();
                let a: [f64; 5] = std::array::from_fn(|i| 2.0 * w[i] * e[i]);
                // ∂e/∂q: e_x = c Δx + s Δy, e_y = −s Δx + c Δy, ∂e_x/∂θ = e_y, ∂e_y/∂θ = −e_x.
                let gq = [a[0] * c - a[1] * s, a[0] * s + a[1] * c, a[0] * e[1] - a[1] * e[0] + a[2], a[3], a[4]];
                (gq, [0.0; 2])
            },
            g,
        );
    }

    /// F₁(z): per step k, (2.31)–(2.33) at (q_k, u_k), then (2.19) at q_{k+1}; each row
    /// dimensionless, ≤ 0 when it holds.
    fn constraints(&self, z: &[f64], out: &mut [f64]) {
        self.rollout(z);
        let ws = self.ws.borrow();
        let n = rows_per_step(self.p);
        for k in 0..self.p.horizon {
            let row = &mut out[k * n..(k + 1) * n];
            let mut i = 0;
            if self.p.slip_constraint {
                let (q, u) = (&ws.q[k], input(z, k, self.p.control_horizon));
                for r in self.model.slip_rows(q[3], q[4], &u, self.p.mu) {
                    row[i] = r.val;
                    i += 1;
                }
            }
            let s = self.state_rows(&ws.q[k + 1]);
            row[i..].copy_from_slice(&s.map(|(v, _)| v));
        }
    }

    /// (2.19a–h) at q, with their gradients in q.
    fn state_rows(&self, q: &Q) -> [(f64, [f64; 5]); STATE_ROWS] {
        let lim = self.p.position_limit;
        let om = self.p.wheel_speed_max;
        let (l, r) = (self.model.p.half_axle, self.model.p.wheel_radius);
        let wr = (q[3] + l * q[4]) / r;
        let wl = (q[3] - l * q[4]) / r;
        let dwr = [0.0, 0.0, 0.0, 1.0 / (r * om), l / (r * om)];
        let dwl = [0.0, 0.0, 0.0, 1.0 / (r * om), -l / (r * om)];
        let neg = |d: [f64; 5]| d.map(|v| -v);
        let ex = |i: usize, s: f64| {
            let mut d = [0.0; 5];
            d[i] = s / lim;
            d
        };
        [
            (q[0] / lim - 1.0, ex(0, 1.0)), // (2.19a–b)
            (-q[0] / lim - 1.0, ex(0, -1.0)),
            (q[1] / lim - 1.0, ex(1, 1.0)), // (2.19c–d)
            (-q[1] / lim - 1.0, ex(1, -1.0)),
            (wr / om - 1.0, dwr), // (2.19e–f)
            (-wr / om - 1.0, neg(dwr)),
            (wl / om - 1.0, dwl), // (2.19g–h)
            (-wl / om - 1.0, neg(dwl)),
        ]
    }

    /// ∇(dᵀ F₁(z)).
    fn constraints_adjoint(&self, z: &[f64], d: &[f64], g: &mut [f64]) {
        self.rollout(z);
        let n = rows_per_step(self.p);
        let slip = if self.p.slip_constraint { SLIP_ROWS } else { 0 };
        self.adjoint(
            z,
            |k, q, u| {
                let mut gq = [0.0; 5];
                let mut gu = [0.0; 2];
                if k < self.p.horizon && slip > 0 {
                    let rows = self.model.slip_rows(q[3], q[4], u, self.p.mu);
                    for (j, r) in rows.iter().enumerate() {
                        let w = d[k * n + j];
                        gq[3] += w * r.d[0];
                        gq[4] += w * r.d[1];
                        gu[0] += w * r.d[2];
                        gu[1] += w * r.d[3];
                    }
                }
                if k > 0 {
                    for (j, (_, dq)) in self.state_rows(q).iter().enumerate() {
                        let w = d[(k - 1) * n + slip + j];
                        for i in 0..5 {
                            gq[i] += w * dq[i];
                        }
                    }
                }
                (gq, gu)
            },
            g,
        );
    }

    /// The gradient in z of Σ_k h_k(q_k, u_k), with `local(k, q_k, u_k)` giving h_k's
    /// partials (k = 0 … N; u_N is unused), by the backward sweep λ_N = ∂h_N/∂q,
    /// λ_k = ∂h_k/∂q + (I + T ∂f/∂q)ᵀ λ_{k+1}, ∂/∂u_k = ∂h_k/∂u + T (∂f/∂u)ᵀ λ_{k+1}.
    /// The rollout must be current.
    fn adjoint(&self, z: &[f64], local: impl Fn(usize, &Q, &U) -> ([f64; 5], [f64; 2]), g: &mut [f64]) {
        let ws = self.ws.borrow();
        let (nh, m, ts) = (self.p.horizon, self.p.control_horizon, self.p.ts);
        g.iter_mut().for_each(|v| *v = 0.0);
        let last = input(z, nh - 1, m);
        let mut lambda = local(nh, &ws.q[nh], &last).0;
        for k in (0..nh).rev() {
            let u = input(z, k, m);
            let (gq, mut gu) = local(k, &ws.q[k], &u);
            let (fq, fu) = self.model.jacobians(&ws.q[k]);
            for (j, gj) in gu.iter_mut().enumerate() {
                *gj += ts * (0..5).map(|i| fu[i][j] * lambda[i]).sum::<f64>();
            }
            let i = k.min(m - 1);
            g[2 * i] += gu[0];
            g[2 * i + 1] += gu[1];
            let mut next = gq;
            for (j, nj) in next.iter_mut().enumerate() {
                *nj += lambda[j] + ts * (0..5).map(|i| fq[i][j] * lambda[i]).sum::<f64>();
            }
            lambda = next;
        }
    }
}

#[cfg(test)]
mod tests;
