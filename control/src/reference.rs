//! Desired trajectories ξ_d(t) for the MPC: a planar path with a trapezoidal speed
//! profile, sampled at the controller's period.

use crate::error_model::RefPoint;
use mechanics::kinematics::wrap_angle;

/// A time-parameterised reference, sampled every `dt`; past its end it holds the last
/// pose at rest.
#[derive(Clone, Debug)]
pub struct Trajectory {
    pub dt: f64,
    pub points: Vec<RefPoint>,
}

impl Trajectory {
    /// Follow a polyline (dense samples of a smooth path, at least 2 points) forwards
    /// (`reverse = false`, heading along the path) or backwards, at `speed` m/s with
    /// acceleration `accel` m/s² at both ends.
    pub fn along(path: &[[f64; 2]], speed: f64, accel: f64, dt: f64, reverse: bool) -> Trajectory {
        assert!(path.len() >= 2 && speed > 0.0 && accel > 0.0 && dt > 0.0);
        // Arc length and heading of every sample.
        let mut s = vec![0.0; path.len()];
        for i in 1..path.len() {
            s[i] = s[i - 1] + (path[i][0] - path[i - 1][0]).hypot(path[i][1] - path[i - 1][1]);
        }
        let total = *s.last().unwrap();
        let tangent = |i: usize| {
            let (a, b) = if i + 1 < path.len() { (path[i], path[i + 1]) } else { (path[i - 1], path[i]) };
            (b[1] - a[1]).atan2(b[0] - a[0])
        };
        // Headings unwrapped along the path, so that curvature is their derivative.
        let mut heading: Vec<f64> = (0..path.len()).map(tangent).collect();
        for i in 1..heading.len() {
            heading[i] = heading[i - 1] + wrap_angle(heading[i] - heading[i - 1]);
        }
        // Trapezoidal profile s(t).
        let t_acc = (speed / accel).min((total / accel).sqrt());
        let v_top = accel * t_acc;
        let d_acc = 0.5 * accel * t_acc * t_acc;
        let t_cruise = ((total - 2.0 * d_acc) / v_top.max(1e-12)).max(0.0);
        let t_end = 2.0 * t_acc + t_cruise;
        let profile = |t: f64| -> (f64, f64, f64) {
            if t < 0.0 {
                (0.0, 0.0, 0.0)
            } else if t < t_acc {
                (0.5 * accel * t * t, accel * t, accel)
            } else if t < t_acc + t_cruise {
                (d_acc + v_top * (t - t_acc), v_top, 0.0)
            } else if t < t_end {
                let r = t_end - t;
                (total - 0.5 * accel * r * r, accel * r, -accel)
            } else {
                (total, 0.0, 0.0)
            }
        };
        let n = (t_end / dt).ceil() as usize + 1;
        let mut points = Vec::with_capacity(n);
        let mut j = 0;
        for k in 0..n {
            let (sk, v, a) = profile(k as f64 * dt);
            while j + 2 < s.len() && s[j + 1] < sk {
                j += 1;
            }
            let seg = (s[j + 1] - s[j]).max(1e-12);
            let w = ((sk - s[j]) / seg).clamp(0.0, 1.0);
            let x = path[j][0] + w * (path[j + 1][0] - path[j][0]);
            let y = path[j][1] + w * (path[j + 1][1] - path[j][1]);
            // Curvature from the heading's change along s (central difference).
            let (i0, i1) = (j.saturating_sub(1), (j + 2).min(path.len() - 1));
            let kappa = (heading[i1] - heading[i0]) / (s[i1] - s[i0]).max(1e-12);
            let th = heading[j] + w * (heading[j + 1] - heading[j]);
            let (th, sign) = if reverse { (th + std::f64::consts::PI, -1.0) } else { (th, 1.0) };
            points.push(RefPoint {
                x,
                y,
                theta: wrap_angle(th),
                v: sign * v,
                omega: v * kappa,
                dv: sign * a,
                domega: a * kappa,
            });
        }
        Trajectory { dt, points }
    }

    /// Duration of the motion, s.
    pub fn duration(&self) -> f64 {
        (self.points.len() - 1) as f64 * self.dt
    }

    /// The reference at time t (clamped to the ends; at rest after the end).
    pub fn at(&self, t: f64) -> RefPoint {
        let k = (t / self.dt).floor();
        if k < 0.0 {
            return RefPoint { v: 0.0, omega: 0.0, dv: 0.0, domega: 0.0, ..self.points[0] };
        }
        if k + 1.0 >= self.points.len() as f64 {
            let last = *self.points.last().unwrap();
            return RefPoint { v: 0.0, omega: 0.0, dv: 0.0, domega: 0.0, ..last };
        }
        let w = t / self.dt - k;
        let k = k as usize;
        let (a, b) = (self.points[k], self.points[k + 1]);
        let l = |p: f64, q: f64| p + w * (q - p);
        RefPoint {
            x: l(a.x, b.x),
            y: l(a.y, b.y),
            theta: a.theta + w * wrap_angle(b.theta - a.theta),
            v: l(a.v, b.v),
            omega: l(a.omega, b.omega),
            dv: l(a.dv, b.dv),
            domega: l(a.domega, b.domega),
        }
    }

    /// The final pose.
    pub fn end(&self) -> RefPoint {
        self.at(f64::INFINITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_straight_line_is_covered_at_the_given_speed() {
        let path: Vec<[f64; 2]> = (0..=100).map(|i| [i as f64 * 0.01, 0.0]).collect();
        let t = Trajectory::along(&path, 0.05, 0.1, 0.1, false);
        let end = t.end();
        assert!((end.x - 1.0).abs() < 1e-9 && end.v == 0.0);
        // 0.5 s ramps at each end (1.25 cm each), 19.5 s of cruise: 20.5 s in all.
        assert!((t.duration() - 20.5).abs() < 0.11, "{}", t.duration());
        assert!((t.at(10.0).v - 0.05).abs() < 1e-12 && t.at(10.0).omega.abs() < 1e-12);
    }

    #[test]
    fn a_circle_has_its_curvature() {
        let r = 0.4;
        let path: Vec<[f64; 2]> = (0..=400)
            .map(|i| (i as f64 / 400.0) * std::f64::consts::PI)
            .map(|a| [r * a.sin(), r - r * a.cos()])
            .collect();
        let t = Trajectory::along(&path, 0.04, 0.1, 0.1, false);
        let mid = t.at(t.duration() / 2.0);
        assert!((mid.omega / mid.v - 1.0 / r).abs() < 0.01, "{}", mid.omega / mid.v);
        let rev = Trajectory::along(&path, 0.04, 0.1, 0.1, true);
        let m = rev.at(rev.duration() / 2.0);
        assert!(m.v < 0.0 && (m.theta - wrap_angle(mid.theta + std::f64::consts::PI)).abs() < 1e-9);
    }
}
