//! The team task (thesis chapter 3, `mode = "team"`): a few robots at chosen contacts
//! on one object, which must follow a trajectory. This file holds its resolved form,
//! the trajectory's (the formulas are `mechanics::grasp::task`'s), and the loader's
//! placement of the robots at their contacts.
//!
//! The §3.1 procedure (`procedure = "rigid"`): each robot moves as if rigidly attached
//! to the object following the trajectory, open loop with respect to the object (it
//! tracks its own attachment path); the run succeeds when every robot keeps its
//! contact for the whole push.

use mechanics::grasp::task::{Heading, Path, Trajectory};
use mechanics::grasp::Contact;
use mechanics::P2;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::schema::{ObjectSpec, RobotModel, RobotSpec, Shape};

/// The object's path relative to its start pose (x along its start heading).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "path", rename_all = "snake_case", deny_unknown_fields)]
pub enum TrajectorySpec {
    /// y = Σ cₖ xᵏ over x ∈ [0, length_m].
    Polynomial {
        coefficients: Vec<f64>,
        length_m: f64,
        duration_s: f64,
        #[serde(default)]
        heading: HeadingSpec,
        /// The path's x axis from the object's start heading, rad (0: along its x axis).
        #[serde(default)]
        direction_rad: f64,
    },
    /// y = A sin(2π x / λ) over x ∈ [0, length_m].
    Sinusoidal {
        amplitude_m: f64,
        wavelength_m: f64,
        length_m: f64,
        duration_s: f64,
        #[serde(default)]
        heading: HeadingSpec,
        #[serde(default)]
        direction_rad: f64,
    },
    /// y = Σ cᵢ Nᵢ,₃(x / length_m): a cubic B-spline function of x with the control
    /// values `control` (at least 4) on a clamped uniform knot vector.
    Bspline {
        control: Vec<f64>,
        length_m: f64,
        duration_s: f64,
        #[serde(default)]
        heading: HeadingSpec,
        #[serde(default)]
        direction_rad: f64,
    },
}

/// The object's heading along the path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum HeadingSpec {
    #[default]
    Constant,
    Tangent,
}

impl TrajectorySpec {
    pub fn trajectory(&self) -> Trajectory {
        let h = |h: &HeadingSpec| match h {
            HeadingSpec::Constant => Heading::Constant,
            HeadingSpec::Tangent => Heading::Tangent,
        };
        match self {
            TrajectorySpec::Polynomial { coefficients, length_m, duration_s, heading, direction_rad } => Trajectory {
                path: Path::Polynomial { coefficients: coefficients.clone() },
                length_m: *length_m,
                duration_s: *duration_s,
                heading: h(heading),
                direction: *direction_rad,
            },
            TrajectorySpec::Sinusoidal { amplitude_m, wavelength_m, length_m, duration_s, heading, direction_rad } => {
                Trajectory {
                    path: Path::Sinusoidal { amplitude_m: *amplitude_m, wavelength_m: *wavelength_m },
                    length_m: *length_m,
                    duration_s: *duration_s,
                    heading: h(heading),
                    direction: *direction_rad,
                }
            }
            TrajectorySpec::Bspline { control, length_m, duration_s, heading, direction_rad } => Trajectory {
                path: Path::Bspline { control: control.clone() },
                length_m: *length_m,
                duration_s: *duration_s,
                heading: h(heading),
                direction: *direction_rad,
            },
        }
    }

    pub fn duration_s(&self) -> f64 {
        match self {
            TrajectorySpec::Polynomial { duration_s, .. }
            | TrajectorySpec::Sinusoidal { duration_s, .. }
            | TrajectorySpec::Bspline { duration_s, .. } => *duration_s,
        }
    }

    /// Its numbers, for the loader's bounds.
    pub fn numbers(&self) -> Vec<(&'static str, f64)> {
        match self {
            TrajectorySpec::Polynomial { coefficients, length_m, duration_s, direction_rad, .. } => {
                let mut v =
                    vec![("length_m", *length_m), ("duration_s", *duration_s), ("direction_rad", *direction_rad)];
                v.extend(coefficients.iter().map(|c| ("coefficients", *c)));
                v
            }
            TrajectorySpec::Sinusoidal { amplitude_m, wavelength_m, length_m, duration_s, direction_rad, .. } => vec![
                ("amplitude_m", *amplitude_m),
                ("wavelength_m", *wavelength_m),
                ("length_m", *length_m),
                ("duration_s", *duration_s),
                ("direction_rad", *direction_rad),
            ],
            TrajectorySpec::Bspline { control, length_m, duration_s, direction_rad, .. } => {
                let mut v =
                    vec![("length_m", *length_m), ("duration_s", *duration_s), ("direction_rad", *direction_rad)];
                v.extend(control.iter().map(|c| ("control", *c)));
                v
            }
        }
    }
}

/// How the robots push (`procedure`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Procedure {
    /// §3.1: each robot follows its contact's path as if rigidly attached to the
    /// object, open loop with respect to the object.
    #[default]
    Rigid,
    /// §3.2.2: the object's pose error (PD) and the floor's friction (feed-forward) give
    /// the object wrench (3.20)–(3.21), distributed over the contacts inside their
    /// friction cones (3.22)–(3.24); each robot moves by (3.25).
    Force,
}

/// The gains of the force procedure (the thesis gives none): K_P and K_D of (3.20)
/// (diagonal: x, y in N/m and N s/m, θ in N m/rad and N m s/rad), K_PR (1/s) and K_VR
/// (m/s per N) of (3.25).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ForceGains {
    pub kp: [f64; 3],
    pub kd: [f64; 3],
    pub kp_robot: f64,
    pub kv_robot: f64,
}

impl Default for ForceGains {
    fn default() -> Self {
        Self { kp: [20.0, 20.0, 2.0], kd: [4.0, 4.0, 0.4], kp_robot: 5.0, kv_robot: 0.05 }
    }
}

/// The team task, resolved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TeamSpec {
    pub object: u32,
    /// Each robot's contact, as a polar angle about the object's centre of mass in its
    /// frame (rad); robot i at contact i.
    pub contacts: Vec<f64>,
    /// Whether the contacts were drawn at random (by the scenario's seed).
    pub random_contacts: bool,
    pub trajectory: TrajectorySpec,
    /// The push starts at this time (the robots are placed at their contacts), s.
    pub start_s: f64,
    /// A robot has lost its contact when it has been off the object for this long
    /// during the push, s.
    pub loss_s: f64,
    #[serde(default)]
    pub procedure: Procedure,
    #[serde(default)]
    pub gains: ForceGains,
}

/// The object's ellipsoidal limit surface (3.4)/(3.21): its floor friction, mass and
/// the inertia of a uniform lamina of its outline.
pub fn limit_surface(o: &ObjectSpec) -> mechanics::grasp::LimitSurface {
    use mechanics::geometry as geo;
    let outline = o.shape.outline();
    let inertia = o.mass * geo::polar_moment(&outline) / geo::signed_area(&outline);
    mechanics::grasp::LimitSurface::new(o.floor_friction, o.mass, inertia, 9.81)
}

/// The robot–object friction: the plant combines the two materials' by their minimum.
pub fn contact_mu(o: &ObjectSpec, model: &RobotModel) -> f64 {
    o.contact_friction.min(model.contact_friction)
}

/// What the force procedure needs of the object and the team.
pub struct ForceTask<'a> {
    pub contacts: &'a [crate::TeamContact],
    pub start: [f64; 3],
    pub trajectory: &'a TrajectorySpec,
    pub start_s: f64,
    pub gains: ForceGains,
    pub limit_surface: mechanics::grasp::LimitSurface,
    pub contact_mu: f64,
    pub radius: f64,
    /// The most one robot can push with, N ([`grip`]).
    pub max_force_n: f64,
}

/// The most a robot can push with: its wheels' grip on the floor, μ_wheel m g, less 10 %
/// for the robot's own acceleration (the force distribution's bound and the contact
/// placement's).
pub fn grip(model: &RobotModel) -> f64 {
    0.9 * model.wheel_friction * model.mass * 9.81
}

/// The object wrench the force procedure asks for at time `t` and what the contacts
/// give of it: (3.20) with the pose and velocity errors rotated into the body frame (the
/// comparison in (3.22) is with a body wrench), plus the feed-forward (3.21) at the
/// desired body twist; then (3.22)–(3.24) over every contact, each robot's force within
/// its grip (`max_force_n`). Returns each contact's
/// force (object frame, in `task.contacts`' order) and the QP's residual ‖F_o,d − G F_c‖
/// (N). The agents and the coordinator call it on the same frame: deterministic, so all
/// agree without a message.
pub fn force_distribution(object: &crate::ObjectState, task: &ForceTask, t: f64) -> (Vec<P2>, f64) {
    let (xd, vd) = task.trajectory.trajectory().world(task.start, t - task.start_s);
    let o = object.pose;
    let (s, c) = o.theta.sin_cos();
    let e = [xd[0] - o.x, xd[1] - o.y, mechanics::kinematics::wrap_angle(xd[2] - o.theta)];
    let ev = [vd[0] - object.twist.vx, vd[1] - object.twist.vy, vd[2] - object.twist.omega];
    let body = |v: [f64; 3]| [c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]];
    let (eb, evb, vdb) = (body(e), body(ev), body(vd));
    let ff = task.limit_surface.feedforward(vdb, 1e-4); // (3.21)
    let g = &task.gains;
    let wrench: [f64; 3] = std::array::from_fn(|i| g.kp[i] * eb[i] + g.kd[i] * evb[i] + ff[i]); // (3.20)
    let contacts: Vec<Contact> = task.contacts.iter().map(|k| Contact { p: k.point, n: k.normal }).collect();
    mechanics::grasp::control::distribute_within(&contacts, task.contact_mu, wrench, 1e-4, task.max_force_n)
    // (3.22)–(3.24), within each robot's grip
}

impl<'a> ForceTask<'a> {
    /// The force procedure's view of a team task on object `object` of `sc`.
    pub fn of(
        sc: &super::Scenario,
        object: u32,
        start: [f64; 3],
        trajectory: &'a TrajectorySpec,
        start_s: f64,
        contacts: &'a [crate::TeamContact],
        gains: ForceGains,
    ) -> Option<Self> {
        let o = sc.objects.get(object as usize)?;
        Some(ForceTask {
            contacts,
            start,
            trajectory,
            start_s,
            gains,
            limit_surface: limit_surface(o),
            contact_mu: contact_mu(o, &sc.robot_model),
            radius: sc.robot_model.body_radius,
            max_force_n: grip(&sc.robot_model),
        })
    }
}

/// The contact on `shape` at polar angle `theta` (object frame): analytic on ellipses
/// and circles, else on the outline's edge (`None` within 5 mm of a corner).
pub fn contact_on(shape: &Shape, theta: f64) -> Option<Contact> {
    match shape {
        Shape::Ellipse { a, b } => Some(Contact::on_ellipse(*a, *b, theta)),
        Shape::Circle { radius } => Some(Contact::on_ellipse(*radius, *radius, theta)),
        _ => Contact::on_polygon(&shape.outline(), theta, 0.005),
    }
}

/// Where robot i stands at its contact: its centre one body radius (plus `gap`) out
/// along the outward normal, facing the object (world frame, for the object's pose).
pub fn robot_at(c: &Contact, object_pose: [f64; 3], model: &RobotModel, gap: f64) -> [f64; 3] {
    let r = model.body_radius + gap;
    let local: P2 = [c.p[0] - r * c.n[0], c.p[1] - r * c.n[1]];
    let (s, co) = object_pose[2].sin_cos();
    let world = [object_pose[0] + co * local[0] - s * local[1], object_pose[1] + s * local[0] + co * local[1]];
    let heading = (s * c.n[0] + co * c.n[1]).atan2(co * c.n[0] - s * c.n[1]);
    [world[0], world[1], heading]
}

/// How far off its contact the loader places a robot (the agent closes it when the
/// push starts), m: clear of the outline, which for curved shapes is a polygon inside
/// the true boundary.
pub const PLACEMENT_GAP_M: f64 = 0.001;

/// The robots of a team task: one per contact, in order.
pub fn robots(object: &ObjectSpec, contacts: &[f64], model: &RobotModel) -> Option<Vec<RobotSpec>> {
    contacts
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let c = contact_on(&object.shape, *a)?;
            Some(RobotSpec { id: i as u32, pose: robot_at(&c, object.pose, model, PLACEMENT_GAP_M), goal: None })
        })
        .collect()
}

#[cfg(test)]
mod force_tests {
    use super::*;
    use crate::{ObjectState, Pose2, TeamContact, Twist2};
    use std::f64::consts::{FRAC_PI_2, PI};

    /// Two contacts behind the thesis's ellipse (object frame), a straight push along
    /// the object's x from a start pose turned by 90° (so the push goes along world +y).
    fn task_at<'a>(contacts: &'a [TeamContact], trajectory: &'a TrajectorySpec) -> ForceTask<'a> {
        ForceTask {
            contacts,
            start: [0.0, 0.0, FRAC_PI_2],
            trajectory,
            start_s: 0.0,
            gains: ForceGains::default(),
            limit_surface: mechanics::grasp::LimitSurface::new(0.6, 0.3, 0.0072, 9.81),
            contact_mu: 0.2,
            radius: 0.05,
            // The frames, not the grip: near the ellipse's tip the normals are steep, and
            // μ m g along the long axis takes 1.7 N from each robot.
            max_force_n: f64::INFINITY,
        }
    }

    #[test]
    fn the_wrench_is_asked_in_the_object_frame_whatever_its_heading() {
        let contacts: Vec<TeamContact> = [PI - 0.3, PI + 0.3]
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let c = Contact::on_ellipse(0.5, 0.2, *a);
                TeamContact { robot: i as u32, angle: *a, point: c.p, normal: c.n }
            })
            .collect();
        let line = TrajectorySpec::Polynomial {
            coefficients: vec![],
            length_m: 1.0,
            duration_s: 20.0,
            heading: HeadingSpec::Constant,
            direction_rad: 0.0,
        };
        let task = task_at(&contacts, &line);
        let t = 10.0;
        let (x, v) = line.trajectory().world(task.start, t);
        assert!(v[0].abs() < 1e-12 && v[1] > 0.0, "the push goes along world +y: {v:?}");
        // On its reference: only the feed-forward (3.21), μ m g along the object's +x,
        // which the two contacts behind give exactly.
        let on = ObjectState {
            id: 0,
            pose: Pose2 { x: x[0], y: x[1], theta: x[2] },
            twist: Twist2 { vx: v[0], vy: v[1], omega: v[2] },
        };
        let (f, residual) = force_distribution(&on, &task, t);
        let total = [f[0][0] + f[1][0], f[0][1] + f[1][1]];
        let mumg = 0.6 * 0.3 * 9.81;
        assert!(residual < 1e-2, "residual {residual}");
        assert!((total[0] - mumg).abs() < 0.01 * mumg && total[1].abs() < 1e-2, "object-frame total {total:?}");
        // 5 cm behind its reference (world −y, the object's −x): K_P more along its +x.
        let behind = ObjectState { pose: Pose2 { y: x[1] - 0.05, ..on.pose }, ..on };
        let (f, _) = force_distribution(&behind, &task, t);
        let more = f[0][0] + f[1][0] - total[0];
        let kp = ForceGains::default().kp[0];
        assert!((more - kp * 0.05).abs() < 0.02 * kp * 0.05, "{more} N more, K_P e = {}", kp * 0.05);
    }
}
