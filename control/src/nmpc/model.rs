//! The robot of thesis §2.3.1: a differential drive with dynamics (2.13), Euler-discretised
//! as (2.18), and the floor's forces on its wheels, (2.23)–(2.28), that the wheel-slip
//! constraints (2.31)–(2.33) bound, with their partial derivatives for the NMPC.
//!
//! Where this departs from the printed equations, and why:
//!
//! - (2.13) needs I_r about the axle's midpoint (the moment balance about that point);
//!   the datasheet's I_r = 0.1307 kg m² is smaller than m_c d² = 0.36 kg m², so it can
//!   only be about the centre of mass: the model uses I_r + m d_m² (parallel axes, d_m
//!   the whole robot's centre of mass behind the axle).
//! - (2.24) gives the lateral force as m ω̇ Δ; the centre of mass's lateral acceleration
//!   is v ω − d_m ω̇, and on a curve the centripetal v ω is the larger part, so the
//!   model uses m (v ω − d_m ω̇).
//! - (2.23) and (2.25) split the longitudinal forces through the body's balance; each
//!   wheel's own balance, I_w Ω̇ = τ − r F_u, gives them exactly under rolling, and sums
//!   to (2.23) with (2.13)'s terms: the model uses it.
//! - (2.27)–(2.28) take moments with arm h − r and a caster ahead of the axle; the floor
//!   forces act at the floor and the Pioneer's caster is behind the axle, so the arm is
//!   the centre of mass's height h and forward acceleration loads the caster.

/// The robot's physical parameters (the scenario's `robot_model` with its `dynamics`),
/// SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotParams {
    /// m_r, kg.
    pub mass: f64,
    /// m_c, kg.
    pub body_mass: f64,
    /// I_r about the centre of mass, kg m².
    pub inertia: f64,
    pub wheel_inertia: f64,
    /// l: half the wheel separation, m.
    pub half_axle: f64,
    pub wheel_radius: f64,
    /// d: the body's centre of mass behind the axle, m.
    pub com_offset: f64,
    pub com_height: f64,
    pub caster_offset: f64,
    pub gravity: f64,
}

impl RobotParams {
    /// The Pioneer 3-DX of §2.3.4 (L = 0.17 m taken as l, half the wheel separation);
    /// the caster's offset is an estimate (the thesis does not give it).
    pub fn pioneer_3dx() -> Self {
        Self {
            mass: 17.0,
            body_mass: 16.0,
            inertia: 0.1307,
            wheel_inertia: 0.0051,
            half_axle: 0.17,
            wheel_radius: 0.095,
            com_offset: 0.15,
            com_height: 0.12,
            caster_offset: 0.2,
            gravity: 9.81,
        }
    }
}

/// State q = [x, y, θ, v, ω] and input u = [τ_R, τ_L].
pub type Q = [f64; 5];
pub type U = [f64; 2];

/// A value and its partials with respect to (v, ω, τ_R, τ_L): the wheel forces depend
/// on the state and input only through these four. Hand-written rather than a dual-number
/// crate: eight expressions, linear or quadratic, evaluated in the solver's inner loop
/// without allocation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Local {
    pub val: f64,
    pub d: [f64; 4],
}

impl Local {
    fn var(val: f64, i: usize) -> Self {
        let mut d = [0.0; 4];
        d[i] = 1.0;
        Self { val, d }
    }
    fn konst(val: f64) -> Self {
        Self { val, d: [0.0; 4] }
    }
    fn lin(terms: &[(f64, Local)], c: f64) -> Self {
        let mut out = Self::konst(c);
        for (k, t) in terms {
            out.val += k * t.val;
            for i in 0..4 {
                out.d[i] += k * t.d[i];
            }
        }
        out
    }
    fn mul(a: Local, b: Local) -> Self {
        let mut d = [0.0; 4];
        for (i, di) in d.iter_mut().enumerate() {
            *di = a.d[i] * b.val + a.val * b.d[i];
        }
        Self { val: a.val * b.val, d }
    }
}

/// The floor's forces on the robot at one instant (rolling wheels), N.
#[derive(Debug, Clone, Copy, Default)]
pub struct WheelForces {
    /// Longitudinal force on the left and right tyres.
    pub f_ul: Local,
    pub f_ur: Local,
    /// The lateral force on both tyres together.
    pub f_w: Local,
    /// Normal loads: left, right, caster.
    pub n_l: Local,
    pub n_r: Local,
    pub n_ca: Local,
}

/// The model with its constants worked out.
#[derive(Debug, Clone, Copy)]
pub struct Model {
    pub p: RobotParams,
    /// m + 2 I_w / r², and the inertia about the axle plus 2 l² I_w / r² (2.13).
    m_v: f64,
    m_w: f64,
    /// m_c d, the body's first moment about the axle.
    first_moment: f64,
    /// The whole robot's centre of mass behind the axle, m.
    d_m: f64,
}

impl Model {
    pub fn new(p: RobotParams) -> Self {
        let first_moment = p.body_mass * p.com_offset;
        let d_m = first_moment / p.mass;
        let iw_r2 = p.wheel_inertia / (p.wheel_radius * p.wheel_radius);
        let i_axle = p.inertia + p.mass * d_m * d_m;
        Self { p, m_v: p.mass + 2.0 * iw_r2, m_w: i_axle + 2.0 * p.half_axle * p.half_axle * iw_r2, first_moment, d_m }
    }

    /// (2.13): [v̇, ω̇] as functions of (v, ω, τ_R, τ_L).
    fn accelerations(&self, v: Local, w: Local, tr: Local, tl: Local) -> (Local, Local) {
        let r = self.p.wheel_radius;
        let l = self.p.half_axle;
        // (2.13): (m + 2 I_w/r²) v̇ = (τ_R + τ_L)/r − m_c d ω²
        let vdot = Local::lin(&[(1.0 / (r * self.m_v), tr), (1.0 / (r * self.m_v), tl)], 0.0);
        let vdot = Local::lin(&[(1.0, vdot), (-self.first_moment / self.m_v, Local::mul(w, w))], 0.0);
        // (2.13): (I + 2 l² I_w/r²) ω̇ = l (τ_R − τ_L)/r + m_c ω v d
        let wdot = Local::lin(
            &[(l / (r * self.m_w), tr), (-l / (r * self.m_w), tl), (self.first_moment / self.m_w, Local::mul(w, v))],
            0.0,
        );
        (vdot, wdot)
    }

    /// ẋ = f(q, u), (2.13).
    pub fn f(&self, q: &Q, u: &U) -> Q {
        let (vd, wd) =
            self.accelerations(Local::konst(q[3]), Local::konst(q[4]), Local::konst(u[0]), Local::konst(u[1]));
        [q[2].cos() * q[3], q[2].sin() * q[3], q[4], vd.val, wd.val]
    }

    /// (2.18): q_{k+1} = q_k + T f(q_k, u_k).
    pub fn step(&self, q: &Q, u: &U, ts: f64) -> Q {
        let f = self.f(q, u);
        std::array::from_fn(|i| q[i] + ts * f[i])
    }

    /// ∂f/∂q and ∂f/∂u at (q, u).
    pub fn jacobians(&self, q: &Q) -> ([[f64; 5]; 5], [[f64; 2]; 5]) {
        let (s, c) = q[2].sin_cos();
        let (v, w) = (q[3], q[4]);
        let r = self.p.wheel_radius;
        let l = self.p.half_axle;
        let cv = self.first_moment / self.m_v;
        let cw = self.first_moment / self.m_w;
        let fq = [
            [0.0, 0.0, -s * v, c, 0.0],
            [0.0, 0.0, c * v, s, 0.0],
            [0.0, 0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, 0.0, -2.0 * cv * w],
            [0.0, 0.0, 0.0, cw * w, cw * v],
        ];
        let a = 1.0 / (r * self.m_v);
        let b = l / (r * self.m_w);
        let fu = [[0.0; 2], [0.0; 2], [0.0; 2], [a, a], [b, -b]];
        (fq, fu)
    }

    /// The floor's forces for the robot at speeds (v, ω) under torques u, with the
    /// wheels rolling: (2.23)–(2.28) as the module's notes say.
    pub fn wheel_forces(&self, v: f64, w: f64, u: &U) -> WheelForces {
        let p = &self.p;
        let (v, w, tr, tl) = (Local::var(v, 0), Local::var(w, 1), Local::var(u[0], 2), Local::var(u[1], 3));
        let (vdot, wdot) = self.accelerations(v, w, tr, tl);
        let (r, l, iw) = (p.wheel_radius, p.half_axle, p.wheel_inertia);
        // Each wheel: I_w Ω̇ = τ − r F_u, Ω̇ = (v̇ ± l ω̇)/r (2.23).
        let k = iw / (r * r);
        let f_ur = Local::lin(&[(1.0 / r, tr), (-k, vdot), (-k * l, wdot)], 0.0);
        let f_ul = Local::lin(&[(1.0 / r, tl), (-k, vdot), (k * l, wdot)], 0.0);
        // The centre of mass's accelerations, along and across the heading (2.24).
        let vw = Local::mul(v, w);
        let a_x = Local::lin(&[(1.0, vdot), (self.d_m, Local::mul(w, w))], 0.0);
        let a_y = Local::lin(&[(1.0, vw), (-self.d_m, wdot)], 0.0);
        let f_w = Local::lin(&[(p.mass, a_y)], 0.0);
        // Normal loads on three supports (2.26)–(2.28).
        let mg = p.mass * p.gravity;
        let n_ca = Local::lin(&[(p.mass * p.com_height / p.caster_offset, a_x)], mg * self.d_m / p.caster_offset);
        let roll = p.mass * p.com_height / (2.0 * l);
        let n_r = Local::lin(&[(-0.5, n_ca), (roll, a_y)], 0.5 * mg);
        let n_l = Local::lin(&[(-0.5, n_ca), (-roll, a_y)], 0.5 * mg);
        WheelForces { f_ul, f_ur, f_w, n_l, n_r, n_ca }
    }

    /// (2.31)–(2.33) at (v, ω, u) as g ≤ 0, scaled by m g: [(F_uL² + F_w² − μ² N_L²)/(m g)²,
    /// the same on the right, −N_L/(m g), −N_R/(m g), −N_ca/(m g)].
    pub fn slip_rows(&self, v: f64, w: f64, u: &U, mu: f64) -> [Local; 5] {
        let f = self.wheel_forces(v, w, u);
        let mg = self.p.mass * self.p.gravity;
        let s2 = 1.0 / (mg * mg);
        let circle = |fu: Local, n: Local| {
            Local::lin(
                &[(s2, Local::mul(fu, fu)), (s2, Local::mul(f.f_w, f.f_w)), (-s2 * mu * mu, Local::mul(n, n))],
                0.0,
            )
        };
        [
            circle(f.f_ul, f.n_l),                  // (2.31)
            circle(f.f_ur, f.n_r),                  // (2.32)
            Local::lin(&[(-1.0 / mg, f.n_l)], 0.0), // (2.33)
            Local::lin(&[(-1.0 / mg, f.n_r)], 0.0),
            Local::lin(&[(-1.0 / mg, f.n_ca)], 0.0),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pioneer() -> RobotParams {
        RobotParams::pioneer_3dx()
    }

    /// At rest the supports carry the weight in the lever ratio, and a torque pair drives
    /// the robot forward at F = m a with the wheels' inertia added.
    #[test]
    fn statics_and_straight_acceleration() {
        let m = Model::new(pioneer());
        let f = m.wheel_forces(0.0, 0.0, &[0.0, 0.0]);
        let mg = 17.0 * 9.81;
        let d_m = 16.0 * 0.15 / 17.0;
        assert!((f.n_ca.val - mg * d_m / 0.2).abs() < 1e-9);
        assert!((f.n_l.val + f.n_r.val + f.n_ca.val - mg).abs() < 1e-9);
        assert!((f.n_l.val - f.n_r.val).abs() < 1e-12);
        let tau = 0.5;
        let qd = m.f(&[0.0; 5], &[tau, tau]);
        let expect = 2.0 * tau / 0.095 / (17.0 + 2.0 * 0.0051 / 0.095f64.powi(2));
        assert!((qd[3] - expect).abs() < 1e-12 && qd[4].abs() < 1e-12);
        let f = m.wheel_forces(0.0, 0.0, &[tau, tau]);
        // The floor's two forces accelerate the mass: F = m a.
        assert!((f.f_ul.val + f.f_ur.val - 17.0 * expect).abs() < 1e-9);
        // Forward acceleration moves load onto the rear caster.
        assert!(f.n_ca.val > mg * d_m / 0.2);
    }

    /// Turning left at speed: the lateral force is the centripetal m v ω and the outer
    /// (right) wheel carries more load.
    #[test]
    fn a_curve_loads_the_outer_wheel() {
        let m = Model::new(pioneer());
        // Torques that hold v and ω steady: v̇ = 0 needs τ_R + τ_L = r m_c d ω².
        let (v, w) = (0.5, 1.0);
        let sum = 0.095 * 16.0 * 0.15 * w * w;
        let diff = -0.095 * 16.0 * 0.15 * w * v / 0.17;
        let u = [(sum + diff) / 2.0, (sum - diff) / 2.0];
        let qd = m.f(&[0.0, 0.0, 0.0, v, w], &u);
        assert!(qd[3].abs() < 1e-12 && qd[4].abs() < 1e-12, "{qd:?}");
        let f = m.wheel_forces(v, w, &u);
        assert!((f.f_w.val - 17.0 * v * w).abs() < 1e-9);
        assert!(f.n_r.val > f.n_l.val);
    }

    /// The hand-written partials agree with central differences.
    #[test]
    fn partials_match_finite_differences() {
        let m = Model::new(pioneer());
        let x = [0.4, -0.7, 1.1, 0.3];
        let rows = |x: [f64; 4]| m.slip_rows(x[0], x[1], &[x[2], x[3]], 0.5).map(|l| l.val);
        let at = m.slip_rows(x[0], x[1], &[x[2], x[3]], 0.5);
        for i in 0..4 {
            let h = 1e-6;
            let (mut a, mut b) = (x, x);
            a[i] += h;
            b[i] -= h;
            let (ra, rb) = (rows(a), rows(b));
            for k in 0..5 {
                let fd = (ra[k] - rb[k]) / (2.0 * h);
                assert!((fd - at[k].d[i]).abs() < 1e-6 * (1.0 + fd.abs()), "row {k} var {i}: {fd} vs {}", at[k].d[i]);
            }
        }
        let q = [0.1, 0.2, 0.7, 0.4, -0.3];
        let u = [0.8, -0.2];
        let (fq, fu) = m.jacobians(&q);
        for j in 0..5 {
            let h = 1e-6;
            let (mut a, mut b) = (q, q);
            a[j] += h;
            b[j] -= h;
            let (fa, fb) = (m.f(&a, &u), m.f(&b, &u));
            for i in 0..5 {
                let fd = (fa[i] - fb[i]) / (2.0 * h);
                assert!((fd - fq[i][j]).abs() < 1e-6, "df{i}/dq{j}");
            }
        }
        for j in 0..2 {
            let h = 1e-6;
            let (mut a, mut b) = (u, u);
            a[j] += h;
            b[j] -= h;
            let (fa, fb) = (m.f(&q, &a), m.f(&q, &b));
            for i in 0..5 {
                let fd = (fa[i] - fb[i]) / (2.0 * h);
                assert!((fd - fu[i][j]).abs() < 1e-6, "df{i}/du{j}");
            }
        }
    }
}
