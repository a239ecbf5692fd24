//! Exact discretisation of the linearised error dynamics, (2.46)–(2.49).

use crate::error_model::{f, jacobian, Error, Input, RefPoint};
use nalgebra::SMatrix;

/// e[k+1] = A e[k] + B u[k] + c: the discrete model of one step.
#[derive(Clone, Copy, Debug, Default)]
pub struct Step {
    pub a: [[f64; 5]; 5],
    pub b: [[f64; 2]; 5],
    pub c: [f64; 5],
}

/// Linearise (2.38) about (ẽ, ũ, v) and discretise it exactly over `ts`.
///
/// The continuous model is (2.43) written as the first-order Taylor expansion
/// ė ≈ A (e − ẽ) + B_u (u − ũ) + f(ẽ, ũ, v), i.e. A e + B_u u + c with
/// c = f(ẽ, ũ, v) − A ẽ − B_u ũ; c holds the thesis's B_v v plus the remainder that makes
/// the model exact at the linearisation point. (2.47)–(2.49) come from one matrix
/// exponential of the augmented 8×8 system [[A, B_u, c], [0, 0, 0]] · T_s (Van Loan):
/// its top blocks are e^{A T_s}, ∫ e^{Aτ} dτ B_u and ∫ e^{Aτ} dτ c.
pub fn discretize(e: &Error, u: &Input, r: &RefPoint, ts: f64) -> Step {
    let a = jacobian(e, r);
    let fe = f(e, u, r);
    let mut m = SMatrix::<f64, 8, 8>::zeros();
    for i in 0..5 {
        let mut c = fe[i];
        for j in 0..5 {
            m[(i, j)] = a[i][j] * ts;
            c -= a[i][j] * e[j];
        }
        // B_u = [e_4 e_5]: a drives e_v, ε drives e_ω.
        if i == 3 {
            m[(i, 5)] = ts;
            c -= u[0];
        }
        if i == 4 {
            m[(i, 6)] = ts;
            c -= u[1];
        }
        m[(i, 7)] = c * ts;
    }
    let x = m.exp();
    let mut s = Step::default();
    for i in 0..5 {
        for j in 0..5 {
            s.a[i][j] = x[(i, j)];
        }
        s.b[i] = [x[(i, 5)], x[(i, 6)]];
        s.c[i] = x[(i, 7)];
    }
    s
}

/// Apply a discrete step.
pub fn apply(s: &Step, e: &Error, u: &Input) -> Error {
    std::array::from_fn(|i| {
        (0..5).map(|j| s.a[i][j] * e[j]).sum::<f64>() + s.b[i][0] * u[0] + s.b[i][1] * u[1] + s.c[i]
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error_model::integrate;

    #[test]
    fn exact_at_the_linearisation_point_and_close_nearby() {
        let r = RefPoint { x: 0.0, y: 0.0, theta: 0.3, v: 0.05, omega: 0.4, dv: 0.0, domega: 0.0 };
        let e = [0.01, -0.02, 0.2, 0.01, -0.1];
        let u = [0.05, 0.2];
        let ts = 0.1;
        let s = discretize(&e, &u, &r, ts);
        // At (ẽ, ũ) the discrete model follows the nonlinear flow to second order in T_s.
        let (lin, nl) = (apply(&s, &e, &u), (0..100).fold(e, |x, _| integrate(&x, &u, &r, ts / 100.0)));
        for i in 0..5 {
            assert!((lin[i] - nl[i]).abs() < 2e-4, "{i}: {} vs {}", lin[i], nl[i]);
        }
        // A perturbed state: the linear model's error is second order in the perturbation.
        let e2 = [0.012, -0.018, 0.21, 0.012, -0.09];
        let (lin, nl) = (apply(&s, &e2, &u), (0..100).fold(e2, |x, _| integrate(&x, &u, &r, ts / 100.0)));
        for i in 0..5 {
            assert!((lin[i] - nl[i]).abs() < 3e-4, "{i}: {} vs {}", lin[i], nl[i]);
        }
    }

    #[test]
    fn a_pure_integrator_chain_discretises_in_closed_form() {
        // With v_d = ω_d = 0 and ẽ = 0: e_θ' = e_ω, e_ω' = ε → e_θ gains ε T²/2.
        let r = RefPoint::default();
        let s = discretize(&[0.0; 5], &[0.0, 0.0], &r, 0.1);
        assert!((s.b[2][1] - 0.005).abs() < 1e-12 && (s.b[4][1] - 0.1).abs() < 1e-12);
        assert!((s.b[0][0] - 0.005).abs() < 1e-12 && (s.a[0][3] - 0.1).abs() < 1e-12);
    }
}
