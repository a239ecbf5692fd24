//! The track task (thesis §2.3.4's case studies, `mode = "track"`): one robot follows a
//! reference path made of straight and circular pieces, starting from its start pose,
//! at a trapezoidal speed profile; the reference starts moving at `start_s`. Objects in
//! the scenario are in its way as the plant has them (case study II pushes a box that
//! the controller does not model).

use mechanics::P2;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// One piece of the path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Piece {
    /// Straight ahead, m.
    Line { length_m: f64 },
    /// A circular arc of `radius_m` turning by `turn_rad` (positive: to the left).
    Arc { radius_m: f64, turn_rad: f64 },
}

/// The task, as the scenario file gives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TrackSpec {
    #[serde(default)]
    pub robot: u32,
    /// The path's start pose [x, y, θ]; absent: the robot's start pose (the §2.4.6 line
    /// cases start the robot off it).
    #[serde(default)]
    pub start: Option<[f64; 3]>,
    /// An object the robot pushes along (its motion relative to the robot is reported,
    /// and the contact-force MPC models its contact).
    #[serde(default)]
    pub object: Option<u32>,
    pub path: Vec<Piece>,
    /// Cruise speed along the path, m/s.
    pub speed_m_s: f64,
    /// Acceleration of the speed profile at both ends, m/s².
    #[serde(default = "default_accel")]
    pub accel_m_s2: f64,
    /// The reference starts moving at this time, s.
    #[serde(default = "default_start")]
    pub start_s: f64,
    /// The run succeeds when the robot ends this close to the path's end, m.
    #[serde(default = "default_tolerance")]
    pub tolerance_m: f64,
}

fn default_accel() -> f64 {
    0.3
}
fn default_start() -> f64 {
    1.0
}
fn default_tolerance() -> f64 {
    0.05
}

/// Spacing of the samples of an arc, m.
const SAMPLE_M: f64 = 0.01;
/// The longest path and the most pieces a task may have (its samples are allocated).
pub const MAX_LENGTH_M: f64 = 1000.0;
pub const MAX_PIECES: usize = 1000;
/// The longest a path may take at its speed profile, s (its reference is sampled per tick).
pub const MAX_DURATION_S: f64 = 1e5;

impl TrackSpec {
    /// The path sampled every centimetre or so, from `start` [x, y, θ].
    pub fn polyline(&self, start: [f64; 3]) -> Vec<P2> {
        let (mut x, mut y, mut th) = (start[0], start[1], start[2]);
        let mut pts = vec![[x, y]];
        for piece in &self.path {
            match *piece {
                Piece::Line { length_m } => {
                    let n = (length_m / SAMPLE_M).ceil().max(1.0) as usize;
                    let step = length_m / n as f64;
                    for _ in 0..n {
                        x += step * th.cos();
                        y += step * th.sin();
                        pts.push([x, y]);
                    }
                }
                Piece::Arc { radius_m, turn_rad } => {
                    let n = (radius_m * turn_rad.abs() / SAMPLE_M).ceil().max(1.0) as usize;
                    let dth = turn_rad / n as f64;
                    let chord = 2.0 * radius_m * (dth.abs() / 2.0).sin();
                    for _ in 0..n {
                        let mid = th + dth / 2.0;
                        x += chord * mid.cos();
                        y += chord * mid.sin();
                        th += dth;
                        pts.push([x, y]);
                    }
                }
            }
        }
        pts
    }

    /// How long the speed profile takes along the path (trapezoidal: `accel_m_s2` at both
    /// ends, cruising at `speed_m_s`), s.
    pub fn duration_s(&self) -> f64 {
        let (l, v, a) = (self.length_m(), self.speed_m_s, self.accel_m_s2);
        let t_acc = (v / a).min((l / a).sqrt());
        let d_acc = 0.5 * a * t_acc * t_acc;
        2.0 * t_acc + ((l - 2.0 * d_acc) / (a * t_acc).max(1e-300)).max(0.0)
    }

    /// The path's length, m.
    pub fn length_m(&self) -> f64 {
        self.path
            .iter()
            .map(|p| match *p {
                Piece::Line { length_m } => length_m,
                Piece::Arc { radius_m, turn_rad } => radius_m * turn_rad.abs(),
            })
            .sum()
    }

    /// Whether its sizes are within [`MAX_LENGTH_M`] and [`MAX_PIECES`] and its numbers
    /// finite (before anything samples it).
    pub fn check(&self) -> Result<(), String> {
        if let Some((f, _, _)) = self.numbers().into_iter().find(|(_, v, _)| !v.is_finite()) {
            return Err(format!("{f} is not finite"));
        }
        if self.path.is_empty() || self.path.len() > MAX_PIECES {
            return Err(format!("task.path has {} pieces (1 to {MAX_PIECES})", self.path.len()));
        }
        if self.length_m() > MAX_LENGTH_M {
            return Err(format!("task.path is {} m long, at most {MAX_LENGTH_M}", self.length_m()));
        }
        if !(self.speed_m_s > 0.0 && self.accel_m_s2 > 0.0) || self.duration_s() > MAX_DURATION_S {
            return Err(format!(
                "task.speed_m_s and task.accel_m_s2 make the path take {:.3e} s, at most {MAX_DURATION_S:e}",
                self.duration_s()
            ));
        }
        Ok(())
    }

    /// Its numbers, for the loader's bounds: (field, value, must be positive).
    pub fn numbers(&self) -> Vec<(String, f64, bool)> {
        let mut v: Vec<(String, f64, bool)> =
            self.start.iter().flatten().map(|x| ("task.start".to_string(), x.abs(), false)).collect();
        v.extend([
            ("task.speed_m_s".to_string(), self.speed_m_s, true),
            ("task.accel_m_s2".to_string(), self.accel_m_s2, true),
            ("task.start_s".to_string(), self.start_s, false),
            ("task.tolerance_m".to_string(), self.tolerance_m, true),
        ]);
        for (i, p) in self.path.iter().enumerate() {
            match *p {
                Piece::Line { length_m } => v.push((format!("task.path[{i}].length_m"), length_m, true)),
                Piece::Arc { radius_m, turn_rad } => {
                    v.push((format!("task.path[{i}].radius_m"), radius_m, true));
                    v.push((format!("task.path[{i}].turn_rad"), turn_rad.abs(), true));
                }
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A line, a half turn left of radius 0.5 and a line back: the path ends 1 m to the
    /// left of its start, heading back, and is as long as its pieces.
    #[test]
    fn pieces_join_into_a_path() {
        let t = TrackSpec {
            robot: 0,
            start: None,
            object: None,
            path: vec![
                Piece::Line { length_m: 1.0 },
                Piece::Arc { radius_m: 0.5, turn_rad: std::f64::consts::PI },
                Piece::Line { length_m: 1.0 },
            ],
            speed_m_s: 0.2,
            accel_m_s2: 0.3,
            start_s: 1.0,
            tolerance_m: 0.05,
        };
        let p = t.polyline([0.0, 0.0, 0.0]);
        let end = p[p.len() - 1];
        assert!(end[0].abs() < 1e-9 && (end[1] - 1.0).abs() < 1e-9, "{end:?}");
        let len: f64 = p.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
        // Chords fall short of the arc by under 1e-4 of its length at 1 cm samples.
        assert!((len - t.length_m()).abs() < 1e-3 && (t.length_m() - (2.0 + 0.5 * std::f64::consts::PI)).abs() < 1e-12);
    }
}
