//! The second-order unicycle (2.35)–(2.36) and its error about a reference, (2.37)–(2.38),
//! with the Jacobians of (2.45).

use mechanics::kinematics::wrap_angle;

/// Robot state ξ = [x, y, θ, v, ω] (2.35).
pub type State = [f64; 5];
/// Error e = [e_x, e_y, e_θ, e_v, e_ω] in the reference's frame (2.37).
pub type Error = [f64; 5];
/// Input u = [a, ε], linear and angular acceleration (2.44).
pub type Input = [f64; 2];

/// A point of the desired trajectory ξ_d with the measured disturbance
/// v = [v_d, ω_d, v̇_d, ω̇_d] of (2.44).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RefPoint {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub v: f64,
    pub omega: f64,
    pub dv: f64,
    pub domega: f64,
}

/// Error of a state about a reference point, (2.37): position and heading rotated into
/// the reference's frame, heading wrapped to (−π, π].
pub fn error(xi: &State, r: &RefPoint) -> Error {
    let (s, c) = r.theta.sin_cos();
    let (dx, dy) = (xi[0] - r.x, xi[1] - r.y);
    [c * dx + s * dy, -s * dx + c * dy, wrap_angle(xi[2] - r.theta), xi[3] - r.v, xi[4] - r.omega]
}

/// The state an error stands for, the inverse of [`error`].
pub fn state(e: &Error, r: &RefPoint) -> State {
    let (s, c) = r.theta.sin_cos();
    [r.x + c * e[0] - s * e[1], r.y + s * e[0] + c * e[1], r.theta + e[2], r.v + e[3], r.omega + e[4]]
}

/// Error dynamics ė = f(e, u, v), (2.38).
pub fn f(e: &Error, u: &Input, r: &RefPoint) -> Error {
    let (s, c) = e[2].sin_cos();
    let v = e[3] + r.v;
    [c * v - r.v + e[1] * r.omega, s * v - e[0] * r.omega, e[4], u[0] - r.dv, u[1] - r.domega]
}

/// A = ∂f/∂e at (ẽ, v), (2.45). B_u = ∂f/∂u is constant: rows 3 and 4 of the identity.
pub fn jacobian(e: &Error, r: &RefPoint) -> [[f64; 5]; 5] {
    let (s, c) = e[2].sin_cos();
    let v = e[3] + r.v;
    [[0.0, r.omega, -s * v, c, 0.0], [-r.omega, 0.0, c * v, s, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0], [0.0; 5], [0.0; 5]]
}

/// One step of the error dynamics by classical Runge–Kutta, input and reference held
/// over the step (used for the prediction ẽ of Algorithm 3).
pub fn integrate(e: &Error, u: &Input, r: &RefPoint, dt: f64) -> Error {
    let add = |a: &Error, b: &Error, k: f64| -> Error { std::array::from_fn(|i| a[i] + k * b[i]) };
    let k1 = f(e, u, r);
    let k2 = f(&add(e, &k1, dt / 2.0), u, r);
    let k3 = f(&add(e, &k2, dt / 2.0), u, r);
    let k4 = f(&add(e, &k3, dt), u, r);
    std::array::from_fn(|i| e[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference() -> RefPoint {
        RefPoint { x: 0.3, y: -0.2, theta: 0.7, v: 0.05, omega: 0.2, dv: 0.01, domega: -0.03 }
    }

    #[test]
    fn error_and_state_are_inverse() {
        let r = reference();
        let xi = [0.35, -0.18, 0.9, 0.04, 0.1];
        let back = state(&error(&xi, &r), &r);
        for i in 0..5 {
            assert!((back[i] - xi[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let r = reference();
        let e = [0.02, -0.01, 0.3, 0.01, -0.05];
        let u = [0.0, 0.0];
        let a = jacobian(&e, &r);
        for j in 0..5 {
            let h = 1e-6;
            let mut ep = e;
            ep[j] += h;
            let mut em = e;
            em[j] -= h;
            let (fp, fm) = (f(&ep, &u, &r), f(&em, &u, &r));
            for i in 0..5 {
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                assert!((fd - a[i][j]).abs() < 1e-7, "A[{i}][{j}] = {} vs {fd}", a[i][j]);
            }
        }
    }

    #[test]
    fn error_dynamics_agree_with_the_unicycle() {
        // Integrate (2.36) and the reference separately, compare with (2.38).
        let r = reference();
        let xi: State = [0.35, -0.18, 0.9, 0.04, 0.1];
        let u = [0.02, 0.1];
        let dt = 1e-6;
        let xi2 = [
            xi[0] + dt * xi[2].cos() * xi[3],
            xi[1] + dt * xi[2].sin() * xi[3],
            xi[2] + dt * xi[4],
            xi[3] + dt * u[0],
            xi[4] + dt * u[1],
        ];
        let (s, c) = r.theta.sin_cos();
        let r2 = RefPoint {
            x: r.x + dt * c * r.v,
            y: r.y + dt * s * r.v,
            theta: r.theta + dt * r.omega,
            v: r.v + dt * r.dv,
            omega: r.omega + dt * r.domega,
            ..r
        };
        let (e1, e2) = (error(&xi, &r), error(&xi2, &r2));
        let de = f(&e1, &u, &r);
        for i in 0..5 {
            assert!(((e2[i] - e1[i]) / dt - de[i]).abs() < 1e-5, "{i}: {} vs {}", (e2[i] - e1[i]) / dt, de[i]);
        }
    }
}
