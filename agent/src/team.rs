//! The team behaviour (thesis ch. 3), the §3.1.4 procedure: each robot moves as if
//! rigidly attached to the object following its trajectory, open loop with respect to
//! the object (as the thesis's agents did, and its robots in §3.1.6, which tracked their
//! own references relative to the object's path). The robot's reference is its centre's
//! place at its contact, carried along the object's desired motion; it tracks it through
//! the single-integrator → unicycle feedback linearization about the point b ahead
//! (thesis §3.2.2), with the reference's velocity fed forward. For this procedure the
//! agent takes b = the bumper's radius: the point it tracks is its contact itself (the thesis's agents were
//! spheres moving their centres; with b at the bumper's front, a diff-drive robot's
//! contact follows the object's turning as theirs did; measured on the §3.1 campaign,
//! where b = 2 cm lost more contacts on the turning trajectories).

use mechanics::grasp::control;
use mechanics::kinematics::{feedback_linearize, DiffDrive};
use protocol::scenario::team::ForceTask;
use protocol::scenario::TrajectorySpec;
use protocol::{AgentState, ObjectState, Pose2, TeamContact};

/// Where robot `c` should be at time `t` (s, run time): the position and velocity of its
/// point `b` ahead of its centre (b = 0: the centre), and its heading (facing its
/// contact), from the object's start pose and trajectory. The heading turns with the
/// object, so the point's velocity has the rotation's part b ω (−sin h, cos h).
pub fn reference(
    c: &TeamContact,
    start: [f64; 3],
    trajectory: &TrajectorySpec,
    start_s: f64,
    (radius, b): (f64, f64),
    t: f64,
) -> ([f64; 2], [f64; 2], f64) {
    let (x, tw) = trajectory.trajectory().world(start, (t - start_s).max(0.0));
    let v = [tw[0], tw[1]];
    let (s, co) = x[2].sin_cos();
    let q = [c.point[0] - radius * c.normal[0], c.point[1] - radius * c.normal[1]];
    let rq = [co * q[0] - s * q[1], s * q[0] + co * q[1]];
    let p = [x[0] + rq[0], x[1] + rq[1]];
    let pv = [v[0] - tw[2] * rq[1], v[1] + tw[2] * rq[0]];
    let heading = (s * c.normal[0] + co * c.normal[1]).atan2(co * c.normal[0] - s * c.normal[1]);
    let (hs, hc) = heading.sin_cos();
    ([p[0] + b * hc, p[1] + b * hs], [pv[0] - b * tw[2] * hs, pv[1] + b * tw[2] * hc], heading)
}

/// Wheel speeds that track the reference: u = v_B,ref + k (p_B,ref − p_B) for the point
/// B at `b` ahead of the axle, through the feedback linearization. Before the push the
/// robot holds still at its contact.
#[allow(clippy::too_many_arguments)]
pub fn rigid_step(
    me: &Pose2,
    c: &TeamContact,
    start: [f64; 3],
    trajectory: &TrajectorySpec,
    start_s: f64,
    radius: f64,
    t: f64,
    (k, b): (f64, f64),
    drive: &DiffDrive,
) -> ((f64, f64), AgentState, f64) {
    let (pb_ref, v, _) = reference(c, start, trajectory, start_s, (radius, b), t);
    let (s, co) = me.theta.sin_cos();
    let pb = [me.x + b * co, me.y + b * s];
    let err = (pb_ref[0] - pb[0]).hypot(pb_ref[1] - pb[1]);
    if t < start_s {
        return ((0.0, 0.0), AgentState::Holding, err);
    }
    let u = [v[0] + k * (pb_ref[0] - pb[0]), v[1] + k * (pb_ref[1] - pb[1])];
    let (lin, ang) = feedback_linearize(me.theta, u, b);
    (drive.wheels(lin, ang), AgentState::Tracking, err)
}

/// The force procedure, thesis §3.2.2, for robot `me_id` at `me`: the contact forces of
/// [`protocol::scenario::team::force_distribution`], then the robot's law (3.25), u = K_PR (p* − p) + K_VR R_o f
/// (the contact's own force block, [`control::robot_command`]), tracked through the
/// feedback linearization about the point b ahead (the P term acts on that point, with
/// p*'s own point b along the contact's normal, so the robot keeps facing its contact).
///
/// Two choices the thesis leaves open, both measured on `scenarios/thesis/ch3-*.toml`:
/// p* is the robot's place at its contact on the object's *desired* pose (on the current
/// pose, the P term only keeps the robot on a lagging object and nothing corrects the
/// lag), and u adds p*'s own velocity along the desired motion, which (3.25) lacks
/// (without it a robot trails its place by |v|/K_PR). Returns the wheel speeds and the
/// state.
pub fn force_step(
    me_id: u32,
    me: &Pose2,
    object: &ObjectState,
    task: &ForceTask,
    t: f64,
    b: f64,
    drive: &DiffDrive,
) -> ((f64, f64), AgentState) {
    if t < task.start_s {
        return ((0.0, 0.0), AgentState::Holding);
    }
    let Some(i) = task.contacts.iter().position(|k| k.robot == me_id) else {
        return ((0.0, 0.0), AgentState::NoGoal);
    };
    let (forces, _) = protocol::scenario::team::force_distribution(object, task, t);
    let k = &task.contacts[i];
    let (pb_star, v, _) = reference(k, task.start, task.trajectory, task.start_s, (task.radius, b), t);
    let (ms, mc) = me.theta.sin_cos();
    let pb = [me.x + b * mc, me.y + b * ms];
    let g = &task.gains;
    let u = control::robot_command(pb_star, pb, object.pose.theta, forces[i], g.kp_robot, g.kv_robot); // (3.25)
    let (lin, ang) = feedback_linearize(me.theta, [u[0] + v[0], u[1] + v[1]], b);
    (drive.wheels(lin, ang), AgentState::Tracking)
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::scenario::HeadingSpec;

    #[test]
    fn the_reference_rides_rigidly_with_the_object() {
        // An object at (1, 0) facing +y, a contact behind it (object frame (−0.1, 0),
        // inward normal +x): the robot's place is 0.037 m further back, facing +y.
        let c = TeamContact { robot: 0, angle: std::f64::consts::PI, point: [-0.1, 0.0], normal: [1.0, 0.0] };
        let tr = TrajectorySpec::Polynomial {
            coefficients: vec![],
            length_m: 1.0,
            duration_s: 10.0,
            heading: HeadingSpec::Constant,
            direction_rad: 0.0,
        };
        let start = [1.0, 0.0, std::f64::consts::FRAC_PI_2];
        let (p, v, h) = reference(&c, start, &tr, 2.0, (0.037, 0.0), 0.0);
        assert!((p[0] - 1.0).abs() < 1e-12 && (p[1] + 0.137).abs() < 1e-12 && v == [0.0, 0.0], "{p:?} {v:?}");
        assert!((h - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // Halfway, the object has moved 0.5 m along its x (world +y) at its peak speed.
        let (p, v, _) = reference(&c, start, &tr, 2.0, (0.037, 0.0), 7.0);
        assert!((p[1] - (0.5 - 0.137)).abs() < 1e-9 && v[0].abs() < 1e-12 && (v[1] - 0.15).abs() < 1e-9, "{p:?} {v:?}");
    }

    #[test]
    fn the_tracked_points_velocity_is_its_derivative_on_a_turning_push() {
        let c = TeamContact { robot: 0, angle: 2.8, point: [-0.24, 0.05], normal: [0.98, -0.2] };
        let tr = TrajectorySpec::Polynomial {
            coefficients: vec![0.0, 0.0, 0.5],
            length_m: 0.8,
            duration_s: 20.0,
            heading: HeadingSpec::Tangent,
            direction_rad: 0.3,
        };
        let start = [0.2, -0.1, 0.4];
        for b in [0.0, 0.05] {
            for t in [3.0, 9.0, 15.0] {
                let h = 1e-5;
                let (a, _, _) = reference(&c, start, &tr, 1.0, (0.05, b), t - h);
                let (z, _, _) = reference(&c, start, &tr, 1.0, (0.05, b), t + h);
                let (_, v, _) = reference(&c, start, &tr, 1.0, (0.05, b), t);
                for i in 0..2 {
                    let d = (z[i] - a[i]) / (2.0 * h);
                    assert!((d - v[i]).abs() < 1e-6, "b {b} t {t} axis {i}: {d} vs {}", v[i]);
                }
            }
        }
    }
}
