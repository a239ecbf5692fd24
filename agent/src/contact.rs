//! A flat bumper's line contact with an object, measured from their poses: what the
//! pushing constraints of the LTV MPC ((2.53) and (2.57)) are built from.

use mechanics::P2;
use protocol::Pose2;

/// The measured contact in the robot's frame: the object's centre and heading, and the
/// y-range where the side facing the bumper overlaps it (none when it does not).
pub struct Measured {
    pub p_or: [f64; 2],
    pub theta_or: f64,
    pub y: [f64; 2],
}

/// The line contact of a bumper `bumper_width` wide across the front of a robot at `me`
/// with the object of `outline` at `o`.
pub fn measure(outline: &[P2], bumper_width: f64, me: &Pose2, o: &Pose2) -> Option<Measured> {
    let (s, c) = me.theta.sin_cos();
    let to_robot = |q: P2| {
        let (dx, dy) = (q[0] - me.x, q[1] - me.y);
        [c * dx + s * dy, -s * dx + c * dy]
    };
    // Vertex i in the robot's frame, without building the placed polygon (every tick).
    let sc = o.theta.sin_cos();
    let pt = |i: usize| to_robot(mechanics::geometry::place(outline[i], o.x, o.y, sc));
    // The edge whose outward normal points most nearly back at the robot (−x).
    let n = outline.len();
    if n == 0 {
        return None;
    }
    let (mut best, mut best_dot) = (0, f64::INFINITY);
    for i in 0..n {
        let (a, b) = (pt(i), pt((i + 1) % n));
        let len = (b[0] - a[0]).hypot(b[1] - a[1]).max(1e-12);
        // Counter-clockwise outline: outward normal = edge direction turned right.
        let nx = (b[1] - a[1]) / len;
        if nx < best_dot {
            best_dot = nx;
            best = i;
        }
    }
    let (a, b) = (pt(best), pt((best + 1) % n));
    let half = bumper_width / 2.0;
    let lo = a[1].min(b[1]).max(-half);
    let hi = a[1].max(b[1]).min(half);
    (hi > lo).then(|| Measured {
        p_or: to_robot([o.x, o.y]),
        theta_or: mechanics::kinematics::wrap_angle(o.theta - me.theta),
        y: [lo, hi],
    })
}
