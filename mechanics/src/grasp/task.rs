//! The object trajectories of the chapter-3 experiments (thesis §3.1.4: "3 polynomial
//! and 3 sinusoidal" reference trajectories starting at the origin; §3.2.3: b-spline,
//! polynomial and sinusoidal tasks). The thesis gives no formulas; ours, documented:
//!
//! - polynomial: y = Σ cₖ xᵏ over x ∈ [0, L];
//! - sinusoidal: y = A sin(2π x / λ) over x ∈ [0, L];
//!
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
}

/// An object trajectory relative to its start pose (x along the start heading).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub path: Path,
    pub length_m: f64,
    pub duration_s: f64,
    pub heading: Heading,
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
        let th = match self.heading {
            Heading::Constant => 0.0,
            Heading::Tangent => dy.atan() - self.y(0.0).1.atan(),
        };
        [x, y, th]
    }

    /// The world-frame twist [v_x, v_y, ω] at time `t`, relative to the start frame.
    pub fn twist(&self, t: f64) -> [f64; 3] {
        let (x, dx) = self.progress(t);
        let (_, dy, ddy) = self.y(x);
        let omega = match self.heading {
            Heading::Constant => 0.0,
            Heading::Tangent => ddy * dx / (1.0 + dy * dy),
        };
        [dx, dy * dx, omega]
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
            },
            Trajectory {
                path: Path::Sinusoidal { amplitude_m: 0.1, wavelength_m: 0.6 },
                length_m: 0.9,
                duration_s: 25.0,
                heading: Heading::Constant,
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
        };
        assert!((line.path_length() - 0.5).abs() < 1e-9);
        assert!(line.samples(5).iter().all(|v| v[0] > 0.0 && v[1].abs() < 1e-12 && v[2].abs() < 1e-12));
    }
}
