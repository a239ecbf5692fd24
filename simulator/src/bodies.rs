//! Builds the rapier world of a scenario: ground, walls, obstacles, robots, objects.
//!
//! World frame: x right, y up on the floor, z up out of it. Every body is locked against
//! tilt; robots float (their weight is carried by the tyre model), objects rest on the
//! ground on a hidden foot sized so that floor friction is isotropic Coulomb friction
//! with the footprint's frictional torque (see [`object`]).

use mechanics::geometry as geo;
use mechanics::P2;
use protocol::scenario::{Bumper, ObjectSpec, Obstacle, RobotModel, Scenario, Support};
use rapier3d_f64::prelude::*;
use std::f64::consts::FRAC_PI_2;

/// Gravity, m/s².
pub const GRAVITY: f64 = 9.81;
/// Half-thickness of an object's support foot, m.
const FOOT_RADIUS: f64 = 0.002;

pub const GROUND: Group = Group::GROUP_1;
pub const ROBOTS: Group = Group::GROUP_2;
pub const OBJECTS: Group = Group::GROUP_3;
pub const FEET_GROUP: Group = Group::GROUP_4;
pub const STATIC: Group = Group::GROUP_5;

fn groups(member: Group, filter: Group) -> InteractionGroups {
    InteractionGroups::new(member, filter, InteractionTestMode::And)
}

/// Collision filter of bodies that push and get pushed.
fn solid_filter() -> Group {
    ROBOTS | OBJECTS | STATIC
}

/// A vertical prism over a convex outline, from z = 0 to `height`.
fn prism(outline: &[P2], height: f64) -> Option<ColliderBuilder> {
    let pts: Vec<Vector> =
        outline.iter().flat_map(|p| [Vector::new(p[0], p[1], 0.0), Vector::new(p[0], p[1], height)]).collect();
    ColliderBuilder::convex_hull(&pts)
}

/// Convex pieces of a simple polygon: itself if convex, else its ear-clipping triangles.
fn convex_pieces(outline: &[P2]) -> Vec<Vec<P2>> {
    if geo::is_convex(outline) {
        vec![outline.to_vec()]
    } else {
        geo::triangulate(outline).iter().map(|t| vec![outline[t[0]], outline[t[1]], outline[t[2]]]).collect()
    }
}

fn yaw_pose(x: f64, y: f64, z: f64, theta: f64) -> Pose {
    Pose::from_parts(Vector::new(x, y, z), Rotation::from_rotation_z(theta))
}

/// Yaw of a tilt-locked body.
pub fn yaw(r: &Rotation) -> f64 {
    (2.0 * (r.w * r.z + r.x * r.y)).atan2(1.0 - 2.0 * (r.y * r.y + r.z * r.z))
}

pub fn ground(world: &mut PhysicsWorld, sc: &Scenario) {
    let (w, h) = (sc.arena.x[1] - sc.arena.x[0], sc.arena.y[1] - sc.arena.y[0]);
    let cx = (sc.arena.x[0] + sc.arena.x[1]) / 2.0;
    let cy = (sc.arena.y[0] + sc.arena.y[1]) / 2.0;
    let body = world.bodies.insert(RigidBodyBuilder::fixed().translation(Vector::new(cx, cy, -0.5)));
    // Friction 1 combined by product with each foot's: the object's floor friction.
    let c = ColliderBuilder::cuboid(w / 2.0 + 1.0, h / 2.0 + 1.0, 0.5)
        .friction(1.0)
        .friction_combine_rule(CoefficientCombineRule::Multiply)
        .collision_groups(groups(GROUND, FEET_GROUP));
    world.colliders.insert_with_parent(c, body, &mut world.bodies);
}

fn static_collider(c: ColliderBuilder, friction: f64) -> ColliderBuilder {
    c.friction(friction)
        .friction_combine_rule(CoefficientCombineRule::Min)
        .collision_groups(groups(STATIC, ROBOTS | OBJECTS))
}

pub fn walls_and_obstacles(world: &mut PhysicsWorld, sc: &Scenario) {
    let mu = sc.arena.wall_friction;
    let fixed = world.bodies.insert(RigidBodyBuilder::fixed());
    let wall_h = 0.1;
    if sc.arena.walls {
        let [x0, x1] = sc.arena.x;
        let [y0, y1] = sc.arena.y;
        let t = 0.05;
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let (hw, hh) = ((x1 - x0) / 2.0 + t, (y1 - y0) / 2.0 + t);
        for (x, y, ex, ey) in [
            (cx, y0 - t / 2.0, hw, t / 2.0),
            (cx, y1 + t / 2.0, hw, t / 2.0),
            (x0 - t / 2.0, cy, t / 2.0, hh),
            (x1 + t / 2.0, cy, t / 2.0, hh),
        ] {
            let c = ColliderBuilder::cuboid(ex, ey, wall_h / 2.0).translation(Vector::new(x, y, wall_h / 2.0));
            world.colliders.insert_with_parent(static_collider(c, mu), fixed, &mut world.bodies);
        }
    }
    for o in &sc.obstacles {
        let pieces: Vec<ColliderBuilder> = match o {
            Obstacle::Circle { center, radius } => vec![ColliderBuilder::cylinder(wall_h / 2.0, *radius).position(
                Pose::from_parts(Vector::new(center[0], center[1], wall_h / 2.0), Rotation::from_rotation_x(FRAC_PI_2)),
            )],
            Obstacle::Box { center, size, angle } => {
                vec![ColliderBuilder::cuboid(size[0] / 2.0, size[1] / 2.0, wall_h / 2.0).position(yaw_pose(
                    center[0],
                    center[1],
                    wall_h / 2.0,
                    *angle,
                ))]
            }
            Obstacle::Polygon { .. } => convex_pieces(&o.outline()).iter().filter_map(|p| prism(p, wall_h)).collect(),
        };
        for c in pieces {
            world.colliders.insert_with_parent(static_collider(c, mu), fixed, &mut world.bodies);
        }
    }
}

/// A robot: a tilt-locked floating cylinder (plus a flat bumper if the model has one).
pub fn robot(world: &mut PhysicsWorld, m: &RobotModel, pose: [f64; 3]) -> RigidBodyHandle {
    let mut rb = RigidBodyBuilder::dynamic()
        .pose(yaw_pose(pose[0], pose[1], 0.0, pose[2]))
        .locked_axes(LockedAxes::TRANSLATION_LOCKED_Z | LockedAxes::ROTATION_LOCKED_X | LockedAxes::ROTATION_LOCKED_Y)
        .gravity_scale(0.0)
        .can_sleep(false);
    let lift = 0.001; // clear of the floor: the tyre model carries the robot
    let body_h = m.height - lift;
    // With dynamics the mass sits where the datasheet puts it (behind the axle, with its
    // own inertia) and the colliders carry none.
    let share = match &m.dynamics {
        Some(d) => {
            let back = d.body_mass * d.com_offset / m.mass;
            let com = Vector::new(-back, 0.0, lift + body_h / 2.0);
            rb = rb.additional_mass_properties(MassProperties::new(com, m.mass, Vector::new(1.0, 1.0, d.inertia)));
            0.0
        }
        None => 1.0,
    };
    let h = world.bodies.insert(rb);
    let contact = |c: ColliderBuilder| {
        c.friction(m.contact_friction)
            .friction_combine_rule(CoefficientCombineRule::Min)
            .collision_groups(groups(ROBOTS, solid_filter()))
    };
    let mut bumper_mass = 0.0;
    if let Bumper::Flat { width, offset, thickness } = &m.bumper {
        bumper_mass = 0.1 * m.mass * share;
        let c = ColliderBuilder::cuboid(thickness / 2.0, width / 2.0, body_h / 2.0)
            .translation(Vector::new(offset - thickness / 2.0, 0.0, lift + body_h / 2.0))
            .mass(bumper_mass);
        world.colliders.insert_with_parent(contact(c), h, &mut world.bodies);
    }
    // A ball, not a cylinder: every body sits at the same height and is tilt-locked, so
    // the ball's horizontal section is the robot's disc, and ball contacts are analytic
    // (cylinder contacts go through GJK/EPA, which let robots sink into wall corners).
    let body = ColliderBuilder::ball(m.body_radius)
        .translation(Vector::new(0.0, 0.0, lift + body_h / 2.0))
        .mass((m.mass - bumper_mass) * share);
    world.colliders.insert_with_parent(contact(body), h, &mut world.bodies);
    h
}

/// An object: a tilt-locked prism resting on the ground on its foot.
pub fn object(world: &mut PhysicsWorld, o: &ObjectSpec) -> RigidBodyHandle {
    let outline = o.shape.outline();
    let rb = RigidBodyBuilder::dynamic()
        .pose(yaw_pose(o.pose[0], o.pose[1], 0.0, o.pose[2]))
        .locked_axes(LockedAxes::ROTATION_LOCKED_X | LockedAxes::ROTATION_LOCKED_Y)
        .can_sleep(false);
    let h = world.bodies.insert(rb);
    let area = geo::signed_area(&outline);
    for piece in convex_pieces(&outline) {
        let share = geo::signed_area(&piece) / area;
        if let Some(c) = prism(&piece, o.height) {
            let c = c
                .mass(o.mass * share)
                .friction(o.contact_friction)
                .friction_combine_rule(CoefficientCombineRule::Min)
                .collision_groups(groups(OBJECTS, solid_filter()));
            world.colliders.insert_with_parent(c, h, &mut world.bodies);
        }
    }
    // The foot: a thin square whose four corners carry the weight. By symmetry the
    // solver's friction centre is the centre of mass, so sliding friction is μ m g in
    // every direction; its half-diagonal is the footprint's mean distance c from the
    // centre, so the largest friction torque is μ m g c, as for uniform pressure.
    let c = mechanics::friction::mean_support_distance(&outline);
    let half = c / std::f64::consts::SQRT_2;
    // With distributed support the plant applies the floor friction itself
    // (`support_points`): the foot only carries the weight, frictionless.
    let mu = match o.support {
        Support::Foot => o.floor_friction,
        Support::Distributed => 0.0,
    };
    let foot = ColliderBuilder::cuboid(half, half, FOOT_RADIUS)
        .translation(Vector::new(0.0, 0.0, FOOT_RADIUS))
        .density(0.0)
        .friction(mu)
        .friction_combine_rule(CoefficientCombineRule::Multiply)
        .collision_groups(groups(FEET_GROUP, GROUND));
    world.colliders.insert_with_parent(foot, h, &mut world.bodies);
    h
}

/// Support points of an object with distributed floor friction: the centres of the
/// cells of a 16 × 16 grid over its bounding box that fall inside the outline, relative
/// to the centre of mass (the outline's centroid), each carrying an equal share of the
/// weight.
pub fn support_points(o: &ObjectSpec) -> Vec<P2> {
    let outline = o.shape.outline();
    let c = geo::centroid(&outline);
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &outline {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let n = 16;
    let mut pts = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let p = [
                lo[0] + (i as f64 + 0.5) / n as f64 * (hi[0] - lo[0]),
                lo[1] + (j as f64 + 0.5) / n as f64 * (hi[1] - lo[1]),
            ];
            if geo::contains(&outline, p) {
                pts.push([p[0] - c[0], p[1] - c[1]]);
            }
        }
    }
    pts
}
