//! The object trajectories of the chapter-3 experiments (thesis §3.1.4: "3 polynomial
//! and 3 sinusoidal" reference trajectories starting at the origin; §3.2.3: b-spline,
//! polynomial and sinusoidal tasks). The thesis gives no formulas; ours, documented:
//!
//! - polynomial: y = Σ cₖ xᵏ over x ∈ [0, L];
//! - sinusoidal: y = A sin(2π x / λ) over x ∈ [0, L];
//! - b-spline: y = Σ cᵢ Nᵢ,₃(x / L), a cubic B-spline function of x on a clamped
//!   uniform knot vector over [0, 1] (so y(0) = c₀, y(L) = cₙ₋₁);
//!
//! laid along `direction` (rad) from the object's start heading (so a push may go
//! along any of the object's axes: the thesis's §3.2 ellipse is pushed broadside),
//! traversed with a smooth time scaling x = L·(3u² − 2u³), u = t/T (at rest at both
//! ends, so the required wrenches of (3.4) are those of a push from rest), and the
//! object's heading either constant (the thesis's "constant orientation") or along the
//! path's tangent.

/// How the object's heading evolves along the path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Heading {
    Constant,
    Tangent,
}

/// The path's shape.
#[derive(Debug, Clone, PartialEq)]
pub enum Path {
    Polynomial { coefficients: Vec<f64> },
    Sinusoidal { amplitude_m: f64, wavelength_m: f64 },
    Bspline { control: Vec<f64> },
}

/// An object trajectory relative to its start pose (x along the start heading).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub path: Path,
    pub length_m: f64,
    pub duration_s: f64,
    pub heading: Heading,
    /// The path's x axis relative to the object's start heading, rad.
    pub direction: f64,
}

/// A B-spline function of degree `p` with knots `t` and control values `c` at `u`:
/// its value, first and second derivatives, by de Boor's algorithm on the control
/// values and on those of its derivatives (a B-spline's derivative is one of degree
/// p − 1 with control values p (cᵢ₊₁ − cᵢ) / (tᵢ₊ₚ₊₁ − tᵢ₊₁)). Hand-written: the curve
/// crates evaluate points, not a function's derivatives.
fn bspline(t: &[f64], c: &[f64], p: usize, u: f64) -> [f64; 3] {
    fn de_boor(t: &[f64], c: &[f64], p: usize, u: f64) -> f64 {
        if c.is_empty() {
            return 0.0;
        }
        let n = c.len();
        // The knot span: t[k] <= u < t[k+1], k in [p, n-1].
        let k = (p..n).rev().find(|&k| t[k] <= u).unwrap_or(p);
        let mut d: Vec<f64> = (0..=p).map(|j| c[j + k - p]).collect();
        for r in 1..=p {
            for j in (r..=p).rev() {
                let i = j + k - p;
                let den = t[i + p + 1 - r] - t[i];
                let a = if den > 0.0 { (u - t[i]) / den } else { 0.0 };
                d[j] = (1.0 - a) * d[j - 1] + a * d[j];
            }
        }
        d[p]
    }
    let deriv = |c: &[f64], p: usize, off: usize| -> Vec<f64> {
        (0..c.len().saturating_sub(1))
            .map(|i| {
                let den = t[off + i + p + 1] - t[off + i + 1];
                if den > 0.0 {
                    p as f64 * (c[i + 1] - c[i]) / den
                } else {
                    0.0
                }
            })
            .collect()
    };
    let d1 = deriv(c, p, 0);
    let d2 = if p >= 2 { deriv(&d1, p - 1, 1) } else { Vec::new() };
    [
        de_boor(t, c, p, u),
        de_boor(&t[1..t.len() - 1], &d1, p - 1, u),
        de_boor(&t[2..t.len() - 2], &d2, p.saturating_sub(2), u),
    ]
}

/// The clamped uniform cubic knot vector over [0, 1] for `n` ≥ 4 control values.
fn clamped_knots(n: usize) -> Vec<f64> {
    let segments = n - 3;
    let mut t = vec![0.0; 4];
    t.extend((1..segments).map(|i| i as f64 / segments as f64));
    t.extend([1.0; 4]);
    t
}

impl Trajectory {
    fn y(&self, x: f64) -> (f64, f64, f64) {
        match &self.path {
            Path::Polynomial { coefficients } => {
                let (mut y, mut dy, mut ddy) = (0.0, 0.0, 0.0);
                for (k, c) in coefficients.iter().enumerate() {
                    let k = k as i32;
                    y += c * x.powi(k);
                    if k >= 1 {
                        dy += c * f64::from(k) * x.powi(k - 1);
                    }
                    if k >= 2 {
                        ddy += c * f64::from(k * (k - 1)) * x.powi(k - 2);
                    }
                }
                (y, dy, ddy)
            }
            Path::Sinusoidal { amplitude_m, wavelength_m } => {
                let w = std::f64::consts::TAU / wavelength_m;
                (amplitude_m * (w * x).sin(), amplitude_m * w * (w * x).cos(), -amplitude_m * w * w * (w * x).sin())
            }
            // Fewer than 4 values make no cubic (the loader refuses them): a constant.
            Path::Bspline { control } if control.len() < 4 => (control.first().copied().unwrap_or(0.0), 0.0, 0.0),
            Path::Bspline { control } => {
                let l = self.length_m;
                let [y, dy, ddy] = bspline(&clamped_knots(control.len()), control, 3, (x / l).clamp(0.0, 1.0));
                (y, dy / l, ddy / (l * l))
            }
        }
    }

    /// Progress x(t) along the path's x and its rate.
    fn progress(&self, t: f64) -> (f64, f64) {
        let u = (t / self.duration_s).clamp(0.0, 1.0);
        let x = self.length_m * (3.0 * u * u - 2.0 * u * u * u);
        let dx = if (0.0..1.0).contains(&u) { self.length_m * 6.0 * u * (1.0 - u) / self.duration_s } else { 0.0 };
        (x, dx)
    }

    /// The pose [x, y, θ] at time `t`, relative to the start pose.
    pub fn pose(&self, t: f64) -> [f64; 3] {
        let (x, _) = self.progress(t);
        let (y, dy, _) = self.y(x);
        // Relative to the path's start, so every path starts at the start pose.
        let y = y - self.y(0.0).0;
        let th = match self.heading {
            Heading::Constant => 0.0,
            Heading::Tangent => dy.atan() - self.y(0.0).1.atan(),
        };
        let (s, c) = self.direction.sin_cos();
        [c * x - s * y, s * x + c * y, th]
    }

    /// The world-frame twist [v_x, v_y, ω] at time `t`, relative to the start frame.
    pub fn twist(&self, t: f64) -> [f64; 3] {
        let (x, dx) = self.progress(t);
        let (_, dy, ddy) = self.y(x);
        let omega = match self.heading {
            Heading::Constant => 0.0,
            Heading::Tangent => ddy * dx / (1.0 + dy * dy),
        };
        let (s, c) = self.direction.sin_cos();
        [c * dx - s * dy * dx, s * dx + c * dy * dx, omega]
    }

    /// The pose and world twist at time `t` for an object that starts at `start`
    /// ([x, y, θ], world): the relative pose and twist carried into the world frame.
    pub fn world(&self, start: [f64; 3], t: f64) -> ([f64; 3], [f64; 3]) {
        let (rel, tw) = (self.pose(t), self.twist(t));
        let (s0, c0) = start[2].sin_cos();
        (
            [start[0] + c0 * rel[0] - s0 * rel[1], start[1] + s0 * rel[0] + c0 * rel[1], start[2] + rel[2]],
            [c0 * tw[0] - s0 * tw[1], s0 * tw[0] + c0 * tw[1], tw[2]],
        )
    }

    /// The body-frame twist at time `t` (what (3.4) takes).
    pub fn body_twist(&self, t: f64) -> [f64; 3] {
        let [vx, vy, w] = self.twist(t);
        let th = self.pose(t)[2];
        let (s, c) = th.sin_cos();
        [c * vx + s * vy, -s * vx + c * vy, w]
    }

    /// `n` body twists sampled over the motion (its interior: the ends are at rest).
    pub fn samples(&self, n: usize) -> Vec<[f64; 3]> {
        (1..=n).map(|k| self.body_twist(self.duration_s * k as f64 / (n + 1) as f64)).collect()
    }

    /// The length of the centre's path, m (l_Γ of (3.2)).
    pub fn path_length(&self) -> f64 {
        let n = 1000;
        let pts: Vec<[f64; 3]> = (0..=n).map(|k| self.pose(self.duration_s * f64::from(k) / f64::from(n))).collect();
        super::metrics::path_length(&pts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn twists_are_the_derivatives_of_the_poses() {
        let trajectories = [
            Trajectory {
                path: Path::Polynomial { coefficients: vec![0.0, 0.2, 0.5, -0.4] },
                length_m: 0.8,
                duration_s: 20.0,
                heading: Heading::Tangent,
                direction: 0.0,
            },
            Trajectory {
                path: Path::Sinusoidal { amplitude_m: 0.1, wavelength_m: 0.6 },
                length_m: 0.9,
                duration_s: 25.0,
                heading: Heading::Constant,
                direction: 0.0,
            },
            Trajectory {
                path: Path::Bspline { control: vec![0.0, 0.1, -0.2, 0.15, 0.3, 0.2] },
                length_m: 1.0,
                duration_s: 30.0,
                heading: Heading::Tangent,
                direction: 1.2,
            },
        ];
        for tr in &trajectories {
            assert_eq!(tr.pose(0.0)[..2], [0.0, 0.0]);
            assert_eq!(tr.twist(0.0), [0.0, 0.0, 0.0]);
            assert_eq!(tr.twist(tr.duration_s), [0.0, 0.0, 0.0]);
            for t in [1.0, 7.3, 12.0, 19.5] {
                let h = 1e-5;
                let (a, b) = (tr.pose(t - h), tr.pose(t + h));
                let v = tr.twist(t);
                for i in 0..3 {
                    assert!(((b[i] - a[i]) / (2.0 * h) - v[i]).abs() < 1e-6, "{:?} t {t} axis {i}", tr.path);
                }
            }
        }
        // A straight line: length L, constant heading, body twist along x only.
        let line = Trajectory {
            path: Path::Polynomial { coefficients: vec![] },
            length_m: 0.5,
            duration_s: 10.0,
            heading: Heading::Tangent,
            direction: 0.0,
        };
        assert!((line.path_length() - 0.5).abs() < 1e-9);
        assert!(line.samples(5).iter().all(|v| v[0] > 0.0 && v[1].abs() < 1e-12 && v[2].abs() < 1e-12));
        // Laid broadside (direction π/2), the same line moves along the object's y.
        let side = Trajectory { direction: std::f64::consts::FRAC_PI_2, ..line };
        assert!(side.samples(5).iter().all(|v| v[1] > 0.0 && v[0].abs() < 1e-12));
        assert!((side.pose(10.0)[1] - 0.5).abs() < 1e-9);
    }

    #[test]
    fn the_bspline_interpolates_its_end_values_and_reproduces_a_line() {
        let tr = |control: Vec<f64>| Trajectory {
            path: Path::Bspline { control },
            length_m: 2.0,
            duration_s: 10.0,
            heading: Heading::Constant,
            direction: 0.0,
        };
        // Clamped: y(0) = c₀, y(L) = cₙ₋₁; the pose is relative to the path's start.
        let curve = tr(vec![0.1, 0.3, -0.1, 0.2, 0.5]);
        assert_eq!((curve.y(0.0).0, curve.y(2.0).0), (0.1, 0.5));
        assert!(curve.pose(0.0)[1].abs() < 1e-12);
        assert!((curve.pose(10.0)[1] - 0.4).abs() < 1e-12);
        // Control values on a line give that line (linear precision): the Greville
        // abscissae of the clamped cubic with 5 values are 0, 1/6, 1/2, 5/6, 1.
        let g = [0.0, 1.0 / 6.0, 0.5, 5.0 / 6.0, 1.0];
        let line = tr(g.iter().map(|u| 0.4 * u).collect());
        for x in [0.1, 0.7, 1.3, 1.9] {
            let (y, dy, ddy) = line.y(x);
            assert!(
                (y - 0.2 * x).abs() < 1e-12 && (dy - 0.2).abs() < 1e-12 && ddy.abs() < 1e-12,
                "x {x}: {y} {dy} {ddy}"
            );
        }
    }
}
