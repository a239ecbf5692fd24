//! The LTV MPC of thesis §2.4.5 with the linear constraints of §2.4.7, solved by clarabel:
//! cost (2.52), input and rate bounds (2.50c–e), the pushing constraint (2.57) and the
//! convex obstacle constraint (2.59)–(2.61), run as the feedback loop of Algorithm 3.
//!
//! The QP is built once (sparse, states kept as variables with the discrete dynamics as
//! equality rows) and only its values change from step to step, written in place into
//! the solver (clarabel's data updating), so a step allocates nothing on our side.
//!
//! Variables z = [u_0 … u_{p−1}, e_1 … e_p, s_push, s_obs]. The two slacks soften the
//! pushing and obstacle rows with an exact (linear) penalty: when the hard problem is
//! feasible its solution is returned; when noise makes it infeasible the controller
//! still acts, violating the constraints as little as it can.

mod fill;
pub mod forces;

use crate::discretize::{discretize, Step};
use crate::error_model::{error, integrate, Error, Input, RefPoint, State};
use crate::qp_pattern::{Compiled, Pattern};
use crate::reference::Trajectory;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};

/// Parameters of the controller. Defaults: the thesis's weights (§2.4.5: Q = diag(15, 20,
/// 5, 1, 1), P = 50 Q, R_u = diag(0.1, 0.1), R_Δu = diag(0.1, 0.1)), T_s = 0.1 s, with
/// the position weights of Q taken per dm² (×100 per m²): with them per m², an e-puck at
/// 5 cm/s corrects a lateral offset with a time constant of about √(5/20)/0.05 = 10 s
/// (measured: 5 cm → 1.3 cm over a 1 m line), too slow for a 1.5 m arena.
#[derive(Clone, Debug)]
pub struct MpcParams {
    pub horizon: usize,
    pub ts: f64,
    pub q: [f64; 5],
    /// P = terminal_scale · Q.
    pub terminal_scale: f64,
    pub r_u: [f64; 2],
    pub r_du: [f64; 2],
    /// Bounds on u = [a, ε] (2.50c), m/s², rad/s².
    pub u_max: [f64; 2],
    /// Bounds on Δu per step (2.50d–e).
    pub du_max: [f64; 2],
    /// Largest wheel rim speed, m/s: |v| + |ω| L/2 ≤ this at every predicted step.
    pub wheel_speed_max: f64,
    pub axle_length: f64,
    /// Obstacle rows per step (the nearest obstacles are used).
    pub max_obstacles: usize,
    /// Linear penalty of the slacks.
    pub slack_weight: f64,
    /// Which solver takes the QP.
    pub solver: QpSolver,
    /// Hold the contact forces in the decision variable (thesis §2.4.6, [`forces`]):
    /// the pushing constraint is then (2.53), set by [`LtvMpc::set_force_constraint`].
    /// clarabel only.
    pub contact_forces: bool,
    /// R_u's weight on each contact force (the thesis's 0.001), per N².
    pub r_force: f64,
}

/// The QP solver of a step: the same problem either way.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum QpSolver {
    /// clarabel's interior point on the sparse QP (states as variables).
    #[default]
    Clarabel,
    /// The states eliminated, the dense QP by the dual active-set method
    /// ([`crate::condensed`]).
    Condensed,
}

impl Default for MpcParams {
    fn default() -> Self {
        MpcParams {
            horizon: 30,
            ts: 0.1,
            q: [1500.0, 2000.0, 5.0, 1.0, 1.0],
            terminal_scale: 50.0,
            r_u: [0.1, 0.1],
            r_du: [0.1, 0.1],
            u_max: [0.5, 8.0],
            du_max: [0.5, 8.0],
            wheel_speed_max: 0.12,
            axle_length: 0.053,
            max_obstacles: 6,
            slack_weight: 1e6,
            solver: QpSolver::Clarabel,
            contact_forces: false,
            r_force: 0.001,
        }
    }
}

/// The pushing constraint (2.57): r_lim± of the contact and the object's lateral
/// position y_or in the robot's frame, held constant over the horizon as in the thesis.
#[derive(Clone, Copy, Debug)]
pub struct PushConstraint {
    pub r_plus: f64,
    pub r_minus: f64,
    pub y_or: f64,
}

/// An obstacle as a disc the robot's centre must stay out of: centre o and radius δ
/// (obstacle size plus the robot's radius plus a margin), (2.58).
#[derive(Clone, Copy, Debug)]
pub struct DiscObstacle {
    pub center: [f64; 2],
    pub radius: f64,
}

/// What one step produced.
#[derive(Clone, Copy, Debug)]
pub struct MpcOutput {
    /// The velocities to command now: (v, ω) + T_s u[0] (Algorithm 3, line 6).
    pub v: f64,
    pub omega: f64,
    pub status: SolverStatus,
    /// Whether the QP was solved (otherwise the robot brakes).
    pub solved: bool,
    /// clarabel: interior-point iterations; condensed: active-set changes (not
    /// comparable counts).
    pub iterations: u32,
    /// Wall time of the QP solve alone, s (0 unless a stopwatch is set): clarabel's
    /// `solve` without its data updates; the condensed solver's condensing and solve.
    pub solve_time_s: f64,
    /// Largest slack used (0 when every constraint held).
    pub slack: f64,
}

/// Where the variable-dependent values of A live.
struct Slots {
    /// −A_i for i = 1..p (row block i, columns of e_i), 25 each.
    a: Vec<[usize; 25]>,
    /// −B_i, 10 each.
    b: Vec<[usize; 10]>,
    /// (2.57) rows: coefficients of e_v and e_ω in the two rows of each step.
    push: Vec<[usize; 4]>,
    /// Obstacle rows: coefficients of e_x, e_y per step and obstacle.
    obs: Vec<[usize; 2]>,
    /// (2.53) rows per step: coefficients of (e_v, e_ω) in its six rows, and of f_c.
    force_e: Vec<[usize; 12]>,
    force_f: Vec<[usize; 24]>,
}

/// Row offsets of the constraint blocks.
pub(crate) struct Rows {
    pub(crate) dynamics: usize,
    input: usize,
    rate: usize,
    wheel: usize,
    push: usize,
    obs: usize,
    slack: usize,
    /// (2.53)'s six rows per step and f_c ≥ 0 (contact-force mode; empty otherwise).
    force: usize,
    force_pos: usize,
    pub(crate) total: usize,
}

pub struct LtvMpc {
    pub(crate) p: MpcParams,
    solver: DefaultSolver<f64>,
    pub(crate) a: Compiled,
    /// The cost's Hessian (upper triangle), for the condensed solver.
    pub(crate) p_mat: CscMatrix<f64>,
    slots: Slots,
    pub(crate) rows: Rows,
    pub(crate) b: Vec<f64>,
    pub(crate) q: Vec<f64>,
    /// Previous solution's inputs (for the prediction and Δu).
    u_plan: Vec<Input>,
    u_prev: Input,
    e_pred: Vec<Error>,
    pub(crate) refs: Vec<RefPoint>,
    pub(crate) steps: Vec<Step>,
    /// The condensed solver's workspace and its last solution z.
    pub(crate) condensed: crate::condensed::Workspace,
    last_z: Vec<f64>,
    /// Obstacle scratch: (distance, index) to pick the nearest ones.
    nearest: Vec<(f64, usize)>,
    /// Times the solve when the shell turned it on.
    stopwatch: mechanics::timing::Stopwatch,
    /// The contact-force constraint of the coming steps (contact-force mode), and the
    /// last solution's first forces.
    force: Option<forces::ForceConstraint>,
    last_forces: Option<[f64; 4]>,
}

/// Signs (s_v, s_ω) of the four rows ±v ± ω L/2 ≤ v_max that bound both wheels' speeds.
const WHEEL_SIGNS: [(f64, f64); 4] = [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)];

/// Variable indices.
pub(crate) fn u_col(i: usize, k: usize) -> usize {
    2 * i + k
}
pub(crate) fn e_col(p: usize, j: usize, k: usize) -> usize {
    2 * p + 5 * (j - 1) + k // j = 1..=p
}
/// f_c of step i (after the slacks: the condensed solver's layout is unchanged).
pub(crate) fn f_col(p: usize, i: usize, m: usize) -> usize {
    7 * p + 2 + 4 * i + m
}

impl LtvMpc {
    /// Times each QP solve (`MpcOutput::solve_time_s`) with the shell's clock; without
    /// it the solve times are 0.
    pub fn set_stopwatch(&mut self, s: mechanics::timing::Stopwatch) {
        self.stopwatch = s;
    }

    pub fn new(p: MpcParams) -> Self {
        assert!(p.horizon >= 2 && p.ts > 0.0);
        assert!(!(p.contact_forces && p.solver == QpSolver::Condensed), "the contact-force MPC runs on clarabel");
        let h = p.horizon;
        let nf = if p.contact_forces { 4 * h } else { 0 };
        let n = 7 * h + 2 + nf;
        let (s_push, s_obs) = (7 * h, 7 * h + 1);
        let m_obs = p.max_obstacles;
        let mut r = Rows {
            dynamics: 0,
            input: 5 * h,
            rate: 0,
            wheel: 0,
            push: 0,
            obs: 0,
            slack: 0,
            force: 0,
            force_pos: 0,
            total: 0,
        };
        r.rate = r.input + 4 * h;
        r.wheel = r.rate + 4 * h;
        r.push = r.wheel + 4 * h;
        r.obs = r.push + 2 * h;
        r.slack = r.obs + m_obs * h;
        r.force = r.slack + 2;
        r.force_pos = r.force + if p.contact_forces { 6 * h } else { 0 };
        r.total = r.force_pos + nf;

        // Constraint matrix pattern.
        let mut pat = Pattern::new(r.total, n);
        let mut fixed: Vec<(usize, f64)> = Vec::new();
        let mut slots = Slots {
            a: Vec::new(),
            b: Vec::new(),
            push: Vec::new(),
            obs: Vec::new(),
            force_e: Vec::new(),
            force_f: Vec::new(),
        };
        for i in 0..h {
            let row = r.dynamics + 5 * i;
            for k in 0..5 {
                fixed.push((pat.add(row + k, e_col(h, i + 1, k)), 1.0));
            }
            if i > 0 {
                slots.a.push(std::array::from_fn(|q| pat.add(row + q / 5, e_col(h, i, q % 5))));
            }
            slots.b.push(std::array::from_fn(|q| pat.add(row + q / 2, u_col(i, q % 2))));
        }
        for i in 0..h {
            for k in 0..2 {
                fixed.push((pat.add(r.input + 4 * i + 2 * k, u_col(i, k)), 1.0));
                fixed.push((pat.add(r.input + 4 * i + 2 * k + 1, u_col(i, k)), -1.0));
                let (up, down) = (r.rate + 4 * i + 2 * k, r.rate + 4 * i + 2 * k + 1);
                fixed.push((pat.add(up, u_col(i, k)), 1.0));
                fixed.push((pat.add(down, u_col(i, k)), -1.0));
                if i > 0 {
                    fixed.push((pat.add(up, u_col(i - 1, k)), -1.0));
                    fixed.push((pat.add(down, u_col(i - 1, k)), 1.0));
                }
            }
        }
        let half = p.axle_length / 2.0;
        for j in 1..=h {
            for (q, (sv, sw)) in WHEEL_SIGNS.into_iter().enumerate() {
                let row = r.wheel + 4 * (j - 1) + q;
                fixed.push((pat.add(row, e_col(h, j, 3)), sv));
                fixed.push((pat.add(row, e_col(h, j, 4)), sw * half));
            }
            let row = r.push + 2 * (j - 1);
            slots.push.push([
                pat.add(row, e_col(h, j, 3)),
                pat.add(row, e_col(h, j, 4)),
                pat.add(row + 1, e_col(h, j, 3)),
                pat.add(row + 1, e_col(h, j, 4)),
            ]);
            fixed.push((pat.add(row, s_push), -1.0));
            fixed.push((pat.add(row + 1, s_push), -1.0));
            for m in 0..m_obs {
                let row = r.obs + m_obs * (j - 1) + m;
                slots.obs.push([pat.add(row, e_col(h, j, 0)), pat.add(row, e_col(h, j, 1))]);
                fixed.push((pat.add(row, s_obs), -1.0));
            }
        }
        fixed.push((pat.add(r.slack, s_push), -1.0));
        fixed.push((pat.add(r.slack + 1, s_obs), -1.0));
        if p.contact_forces {
            for i in 0..h {
                let row = r.force + 6 * i;
                // (2.53) on the velocities after u_i (e_{i+1}) and f_c of step i.
                slots.force_e.push(std::array::from_fn(|q| pat.add(row + q / 2, e_col(h, i + 1, 3 + q % 2))));
                slots.force_f.push(std::array::from_fn(|q| pat.add(row + q / 4, f_col(h, i, q % 4))));
                for k in 0..6 {
                    fixed.push((pat.add(row + k, s_push), -1.0));
                }
                for m in 0..4 {
                    fixed.push((pat.add(r.force_pos + 4 * i + m, f_col(h, i, m)), -1.0));
                }
            }
        }
        let mut a = pat.compile();
        for (slot, v) in fixed {
            a.set(slot, v);
        }

        // Cost (2.52), upper triangle of the Hessian of ½ zᵀ P z.
        let mut ppat = Pattern::new(n, n);
        let mut pvals = Vec::new();
        for i in 0..h {
            for k in 0..2 {
                let rate_terms = if i + 1 < h { 2.0 } else { 1.0 };
                pvals.push((ppat.add(u_col(i, k), u_col(i, k)), 2.0 * (p.r_u[k] + rate_terms * p.r_du[k])));
                if i + 1 < h {
                    pvals.push((ppat.add(u_col(i, k), u_col(i + 1, k)), -2.0 * p.r_du[k]));
                }
            }
        }
        for j in 1..=h {
            let w = if j == h { p.terminal_scale } else { 1.0 };
            for k in 0..5 {
                pvals.push((ppat.add(e_col(h, j, k), e_col(h, j, k)), 2.0 * w * p.q[k]));
            }
        }
        pvals.push((ppat.add(s_push, s_push), 1e-6));
        pvals.push((ppat.add(s_obs, s_obs), 1e-6));
        for c in 7 * h + 2..n {
            pvals.push((ppat.add(c, c), 2.0 * p.r_force));
        }
        let mut pm = ppat.compile();
        for (slot, v) in pvals {
            pm.set(slot, v);
        }

        let mut q = vec![0.0; n];
        q[s_push] = p.slack_weight;
        q[s_obs] = p.slack_weight;
        let b = vec![0.0; r.total];
        let cones = [ZeroConeT(5 * h), NonnegativeConeT(r.total - 5 * h)];
        let solver = DefaultSolver::new(&pm.matrix, &q, &a.matrix, &b, &cones, settings())
            .expect("the MPC's QP is well formed by construction");
        LtvMpc {
            p_mat: pm.matrix.clone(),
            condensed: crate::condensed::Workspace::default(),
            last_z: Vec::new(),
            u_plan: vec![[0.0; 2]; h],
            u_prev: [0.0; 2],
            e_pred: vec![[0.0; 5]; h + 1],
            refs: vec![RefPoint::default(); h + 1],
            steps: vec![Step::default(); h],
            nearest: Vec::with_capacity(64),
            stopwatch: mechanics::timing::Stopwatch::default(),
            force: None,
            last_forces: None,
            p,
            solver,
            a,
            slots,
            rows: r,
            b,
            q,
        }
    }

    pub fn params(&self) -> &MpcParams {
        &self.p
    }

    /// The contact-force constraint (2.53) for the coming steps (contact-force mode);
    /// `None` while not pushing.
    pub fn set_force_constraint(&mut self, fc: Option<forces::ForceConstraint>) {
        self.force = fc;
    }

    /// The contact forces f_c of the last solution's first step (contact-force mode), N.
    pub fn planned_forces(&self) -> Option<[f64; 4]> {
        self.last_forces
    }

    /// Forget the previous plan (a new trajectory, or the robot was stopped).
    pub fn reset(&mut self) {
        self.u_plan.iter_mut().for_each(|u| *u = [0.0; 2]);
        self.u_prev = [0.0; 2];
    }

    /// One step of Algorithm 3. `state` holds the measured pose and the velocities
    /// commanded at the previous step; `t` is the time along `traj`.
    pub fn step(
        &mut self,
        state: &State,
        traj: &Trajectory,
        t: f64,
        push: Option<PushConstraint>,
        obstacles: &[DiscObstacle],
    ) -> MpcOutput {
        let h = self.p.horizon;
        let ts = self.p.ts;
        for i in 0..=h {
            self.refs[i] = traj.at(t + i as f64 * ts);
        }
        // Prediction ẽ (line 3): the previous plan shifted by one step.
        self.u_plan.rotate_left(1);
        self.u_plan[h - 1] = self.u_plan[h - 2];
        self.e_pred[0] = error(state, &self.refs[0]);
        for i in 0..h {
            self.e_pred[i + 1] = integrate(&self.e_pred[i], &self.u_plan[i], &self.refs[i], ts);
        }
        // Linearise and discretise (line 4).
        for i in 0..h {
            self.steps[i] = discretize(&self.e_pred[i], &self.u_plan[i], &self.refs[i], ts);
        }
        self.fill(push, obstacles, state);
        // QP (line 5).
        let (status, iterations, solve_time_s, x) = match self.p.solver {
            QpSolver::Clarabel => {
                let ok = self.solver.update_A(&self.a.matrix.nzval).is_ok()
                    && self.solver.update_b(&self.b).is_ok()
                    && self.solver.update_q(&self.q).is_ok();
                assert!(ok, "clarabel refused a data update: presolve must be off");
                // Timed here: clarabel's own `solve_time` includes the one-off setup.
                let solver = &mut self.solver;
                let ((), t) = self.stopwatch.time(|| solver.solve());
                let sol = &self.solver.solution;
                (sol.status, sol.iterations, t, None)
            }
            QpSolver::Condensed => {
                let stopwatch = self.stopwatch;
                let (r, t) = stopwatch.time(|| self.solve_condensed());
                match r {
                    Ok(c) => {
                        self.last_z.clone_from(&c.z);
                        (SolverStatus::Solved, c.iterations as u32, t, Some(c.z))
                    }
                    Err(e) => {
                        self.last_z.clear();
                        let status = match e {
                            crate::dual_qp::QpError::Infeasible => SolverStatus::PrimalInfeasible,
                            _ => SolverStatus::NumericalError,
                        };
                        (status, 0, t, None)
                    }
                }
            }
        };
        let sol_x: &[f64] = x.as_deref().unwrap_or(&self.solver.solution.x);
        let solved = matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved);
        let u0 = if solved {
            for i in 0..h {
                self.u_plan[i] = [sol_x[u_col(i, 0)], sol_x[u_col(i, 1)]];
            }
            self.u_plan[0]
        } else {
            // Brake within the bounds and forget the plan.
            self.u_plan.iter_mut().for_each(|u| *u = [0.0; 2]);
            [
                (-state[3] / ts).clamp(-self.p.u_max[0], self.p.u_max[0]),
                (-state[4] / ts).clamp(-self.p.u_max[1], self.p.u_max[1]),
            ]
        };
        self.u_prev = u0;
        self.last_forces = (solved && self.p.contact_forces && self.force.is_some())
            .then(|| std::array::from_fn(|m| sol_x[f_col(h, 0, m)]));
        let slack = if solved { sol_x[7 * h].max(sol_x[7 * h + 1]).max(0.0) } else { 0.0 };
        MpcOutput {
            v: state[3] + ts * u0[0],
            omega: state[4] + ts * u0[1],
            status,
            solved,
            iterations,
            solve_time_s,
            slack,
        }
    }

    /// The last solution's inputs u_0 … u_{p−1} (the plan the next step shifts).
    pub fn planned_inputs(&self) -> Vec<Input> {
        self.u_plan.clone()
    }

    /// clarabel's last solution z (tests compare it with the condensed solver's).
    #[cfg(test)]
    pub(crate) fn solver_solution(&self) -> Vec<f64> {
        self.solver.solution.x.clone()
    }

    /// The predicted errors of the last step (ẽ, before the QP).
    pub fn predicted(&self) -> &[Error] {
        &self.e_pred
    }
}

fn settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(60)
        // A control step needs a good solution, not eight digits of one.
        .tol_gap_abs(1e-6)
        .tol_gap_rel(1e-6)
        .tol_feas(1e-6)
        // Iterative refinement of each KKT solve costs 40 % of a step (bench-mpc: 1277 →
        // 741 µs at horizon 15, same 12 iterations) and the static regularisation it
        // corrects (1e-8) is far below what a 0.1 s control step can notice.
        .iterative_refinement_enable(false)
        .build()
        .expect("valid clarabel settings")
}

impl LtvMpc {
    /// The QP's constraint matrix (for inspection).
    pub fn constraint_matrix(&self) -> &CscMatrix<f64> {
        &self.a.matrix
    }

    /// The last solution's planned errors e_1 … e_p (in the QP's linear model).
    pub fn planned_errors(&self) -> Vec<Error> {
        let h = self.p.horizon;
        let x = match self.p.solver {
            QpSolver::Clarabel => &self.solver.solution.x,
            QpSolver::Condensed => &self.last_z,
        };
        if x.len() < 7 * h {
            return Vec::new();
        }
        (1..=h).map(|j| std::array::from_fn(|k| x[e_col(h, j, k)])).collect()
    }

    /// The reference points of the last step, r_0 … r_p.
    pub fn horizon_refs(&self) -> &[RefPoint] {
        &self.refs
    }
}
