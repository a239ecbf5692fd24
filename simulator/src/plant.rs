//! The plant: one rapier world stepped in physics substeps inside each control tick.

use crate::bodies::{self, GRAVITY};
use crate::drive::{ContactVelocity, Drive, DriveParams, DrivenWheels};
use crate::traction::{TyreParams, Wheel};
use protocol::scenario::{ObjectSpec, Scenario};
use protocol::{ObjectState, Pose2, RobotState, Twist2, WorldFrame};
use rand::{Rng, SeedableRng};
use rapier3d_f64::prelude::*;

struct RobotBody {
    handle: RigidBodyHandle,
    wheels: [Wheel; 2],
    /// Commanded wheel angular speeds (left, right), rad/s, already clamped.
    cmd: [f64; 2],
    /// This substep's tyre forces (world, N) and the velocity before it.
    traction: [f64; 2],
    v_before: [f64; 2],
    /// A robot with dynamics: its wheels, and its centre of mass's last acceleration
    /// (world), for the normal loads.
    driven: DrivenWheels,
    accel: [f64; 2],
}

/// Floor friction spread over an object's footprint (`Support::Distributed`): every
/// support point is a friction element like a tyre with its rim at rest.
struct Support {
    points: Vec<[f64; 2]>,
    elements: Vec<Wheel>,
    params: TyreParams,
}

/// A robot's force on an object over the last tick, from rapier's contact pairs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactForce {
    pub robot: u32,
    pub object: u32,
    /// The force the robot applies on the object, world frame, N: the solver's normal
    /// and friction impulses over the tick's substeps, over the tick's length.
    pub force: [f64; 2],
    /// Where, world frame: the contact points weighted by their normal impulses.
    pub point: [f64; 2],
}

/// Impulses summed over a tick's substeps: force × s, point × impulse, impulse.
#[derive(Debug, Clone, Copy, Default)]
struct Accrued {
    impulse: [f64; 2],
    moment: [f64; 2],
    weight: f64,
}

/// The physical plant of a scenario.
pub struct Plant {
    world: PhysicsWorld,
    robots: Vec<RobotBody>,
    objects: Vec<RigidBodyHandle>,
    supports: Vec<Option<Support>>,
    /// Test forces on objects, re-applied every substep.
    external: Vec<[f64; 2]>,
    tyre: TyreParams,
    /// Torque-driven wheels when the robot model has dynamics.
    drive: Option<DriveParams>,
    half_axle: f64,
    wheel_radius: f64,
    max_wheel: f64,
    substeps: u32,
    dt: f64,
    tick: u64,
    tick_s: f64,
    /// Robot × object impulses of the tick being stepped, and the last tick's forces.
    accrued: Vec<Accrued>,
    contacts: Vec<ContactForce>,
}

impl Plant {
    pub fn new(sc: &Scenario) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -GRAVITY);
        let p = &mut world.integration_parameters;
        p.dt = sc.time.physics_dt_s;
        // Centimetre-scale bodies: scale the solver's tolerances to them.
        p.length_unit = 0.1;
        // One friction constraint at the manifold's centre plus a twist constraint per
        // manifold. Per-point Coulomb friction is biased here: rapier projects each point's
        // 2x2 solve onto the friction disc, which skews the force away from the slip
        // direction when the point is off the centre of mass (measured: up to 17 % low).
        p.friction_model = FrictionModel::Simplified;
        p.num_solver_iterations = 8;
        bodies::ground(&mut world, sc);
        bodies::walls_and_obstacles(&mut world, sc);
        let robots = sc
            .robots
            .iter()
            .map(|r| RobotBody {
                handle: bodies::robot(&mut world, &sc.robot_model, r.pose),
                wheels: Default::default(),
                cmd: [0.0; 2],
                traction: [0.0; 2],
                v_before: [0.0; 2],
                driven: DrivenWheels::default(),
                accel: [0.0; 2],
            })
            .collect();
        // Model mismatch: the plant's floor friction is off the nominal by a seeded factor.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(sc.seed ^ 0x5eed_f10e);
        let m = sc.noise.friction_mismatch;
        let specs: Vec<ObjectSpec> = sc
            .objects
            .iter()
            .map(|o| {
                let factor = if m > 0.0 { 1.0 + rng.gen_range(-m..=m) } else { 1.0 };
                ObjectSpec { floor_friction: o.floor_friction * factor, ..o.clone() }
            })
            .collect();
        let objects = specs.iter().map(|o| bodies::object(&mut world, o)).collect();
        let supports = specs
            .iter()
            .map(|o| {
                (o.support == protocol::scenario::Support::Distributed).then(|| {
                    let points = bodies::support_points(o);
                    let share = o.mass / points.len() as f64;
                    // TyreParams are per wheel of a two-wheeled body: pass twice the share.
                    let params = TyreParams::new(2.0 * share, o.floor_friction, GRAVITY, sc.time.physics_dt_s);
                    Support { elements: vec![Wheel::default(); points.len()], points, params }
                })
            })
            .collect();
        let m = &sc.robot_model;
        Self {
            world,
            robots,
            objects,
            supports,
            external: vec![[0.0; 2]; sc.objects.len()],
            tyre: TyreParams::new(m.mass, m.wheel_friction, GRAVITY, sc.time.physics_dt_s),
            drive: m.dynamics.as_ref().map(|d| DriveParams::new(m, d, GRAVITY)),
            half_axle: m.axle_length / 2.0,
            wheel_radius: m.wheel_radius,
            max_wheel: m.max_wheel_rad_s(),
            substeps: sc.time.substeps(),
            dt: sc.time.physics_dt_s,
            tick: 0,
            tick_s: sc.time.tick_s,
            accrued: vec![Accrued::default(); sc.robots.len() * sc.objects.len()],
            contacts: Vec::new(),
        }
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    pub fn time_s(&self) -> f64 {
        self.tick as f64 * self.tick_s
    }

    /// Sets a robot's wheel speeds (rad/s), clamped to the motors' limit. Unknown robots
    /// and non-finite speeds are ignored (the codec has already rejected them).
    pub fn set_command(&mut self, robot: u32, left: f64, right: f64) {
        if let Some(r) = self.robots.get_mut(robot as usize) {
            if left.is_finite() && right.is_finite() {
                r.cmd = [left.clamp(-self.max_wheel, self.max_wheel), right.clamp(-self.max_wheel, self.max_wheel)];
                r.driven.drive = Drive::Speed(r.cmd);
            }
        }
    }

    /// Sets a robot with dynamics' wheel torques (N m, clamped to its motors' limit in
    /// the drive). A robot without dynamics ignores torques and holds still.
    pub fn set_torque(&mut self, robot: u32, left: f64, right: f64) {
        if self.drive.is_none() {
            self.hold(robot);
            return;
        }
        if let Some(r) = self.robots.get_mut(robot as usize) {
            if left.is_finite() && right.is_finite() {
                r.driven.drive = Drive::Torque([left, right]);
            }
        }
    }

    /// The robot holds still: wheels commanded to zero (the tyres brake it).
    pub fn hold(&mut self, robot: u32) {
        self.set_command(robot, 0.0, 0.0);
    }

    /// Advances one control tick.
    pub fn step(&mut self) {
        self.accrued.iter_mut().for_each(|a| *a = Accrued::default());
        for _ in 0..self.substeps {
            self.apply_traction();
            self.apply_support_friction();
            self.world.step();
            self.accrue_contacts();
            self.measure_accelerations();
        }
        self.tick += 1;
        let n_obj = self.objects.len();
        self.contacts = self
            .accrued
            .iter()
            .enumerate()
            .filter(|(_, a)| a.weight > 0.0)
            .map(|(i, a)| ContactForce {
                robot: (i / n_obj) as u32,
                object: (i % n_obj) as u32,
                force: a.impulse.map(|j| j / self.tick_s),
                point: a.moment.map(|m| m / a.weight),
            })
            .collect();
    }

    /// Adds this substep's robot–object contact impulses. rapier's contact pairs say which
    /// objects a robot touches and where (points weighted by their normal impulses), but
    /// not the friction impulse in full: it writes back the normal impulse summed over its
    /// internal solver substeps and only the last one's friction. So the impulse comes from
    /// the robot's momentum: the only horizontal forces on a robot are its tyre forces
    /// (this plant's) and its contacts, hence J = m Δv − F_tyre dt is exactly what its
    /// contacts gave it, and −J what it gave them. A robot touching several bodies at
    /// once (an object and a wall, two objects) has J split by their normal impulses.
    fn accrue_contacts(&mut self) {
        let n_obj = self.objects.len();
        if n_obj == 0 {
            return;
        }
        for (r, robot) in self.robots.iter().enumerate() {
            let rb = &self.world.bodies[robot.handle];
            let v = rb.linvel();
            let m = rb.mass();
            let j = [
                m * (v.x - robot.v_before[0]) - robot.traction[0] * self.dt,
                m * (v.y - robot.v_before[1]) - robot.traction[1] * self.dt,
            ];
            // Normal impulses by what the robot touches: objects (by index) and the rest.
            let mut on_object = vec![(0.0, [0.0; 2]); n_obj];
            let mut total = 0.0;
            for &c1 in rb.colliders() {
                for pair in self.world.contact_pairs_with(c1) {
                    let other = if pair.collider1 == c1 { pair.collider2 } else { pair.collider1 };
                    let parent = self.world.colliders.get(other).and_then(|c| c.parent());
                    let object = parent.and_then(|h| self.objects.iter().position(|o| *o == h));
                    for man in pair.solver_manifolds() {
                        for p in man.points.iter().filter(|p| p.data.impulse > 0.0) {
                            total += p.data.impulse;
                            if let Some(o) = object {
                                let at = self.world.colliders[pair.collider1].position().transform_point(p.local_p1);
                                let e = &mut on_object[o];
                                e.0 += p.data.impulse;
                                e.1 = [e.1[0] + p.data.impulse * at.x, e.1[1] + p.data.impulse * at.y];
                            }
                        }
                    }
                }
            }
            for (o, (jn, moment)) in on_object.into_iter().enumerate().filter(|(_, e)| e.0 > 0.0) {
                let share = jn / total;
                let acc = &mut self.accrued[r * n_obj + o];
                acc.impulse = [acc.impulse[0] - share * j[0], acc.impulse[1] - share * j[1]];
                acc.moment = [acc.moment[0] + moment[0], acc.moment[1] + moment[1]];
                acc.weight += jn;
            }
        }
    }

    /// Each robot's force on each object it touched during the last tick.
    pub fn contact_forces(&self) -> &[ContactForce] {
        &self.contacts
    }

    fn measure_accelerations(&mut self) {
        for r in &mut self.robots {
            let v = self.world.bodies[r.handle].linvel();
            r.accel = [(v.x - r.v_before[0]) / self.dt, (v.y - r.v_before[1]) / self.dt];
        }
    }

    fn apply_traction(&mut self) {
        if let Some(p) = self.drive {
            return self.apply_drive(&p);
        }
        for r in &mut self.robots {
            let rb = &mut self.world.bodies[r.handle];
            rb.reset_forces(false);
            rb.reset_torques(false);
            let pos = rb.translation();
            let th = bodies::yaw(rb.rotation());
            let (s, c) = th.sin_cos();
            let fwd = [c, s];
            let v = rb.linvel();
            r.v_before = [v.x, v.y];
            r.traction = [0.0; 2];
            for (k, side) in [(0usize, 1.0f64), (1, -1.0)] {
                // Left wheel at +y of the body, right wheel at −y.
                let at = Vector::new(pos.x - s * side * self.half_axle, pos.y + c * side * self.half_axle, 0.0);
                let v = rb.velocity_at_point(at);
                let rim = self.wheel_radius * r.cmd[k];
                let slip = [v.x - rim * fwd[0], v.y - rim * fwd[1]];
                let f = r.wheels[k].force(slip, &self.tyre, self.dt);
                r.traction = [r.traction[0] + f[0], r.traction[1] + f[1]];
                rb.add_force_at_point(Vector::new(f[0], f[1], 0.0), at, true);
            }
        }
    }

    /// Torque-driven wheels ([`crate::drive`]): normal loads from the last substep's
    /// acceleration, each tyre's force at its contact under the axle.
    fn apply_drive(&mut self, p: &DriveParams) {
        for r in &mut self.robots {
            let rb = &mut self.world.bodies[r.handle];
            rb.reset_forces(false);
            rb.reset_torques(false);
            let pos = rb.translation();
            let (s, c) = bodies::yaw(rb.rotation()).sin_cos();
            let v = rb.linvel();
            r.v_before = [v.x, v.y];
            let a_body = [c * r.accel[0] + s * r.accel[1], -s * r.accel[0] + c * r.accel[1]];
            let loads = p.loads(a_body[0], a_body[1]);
            let at: [Vector; 2] = [1.0f64, -1.0]
                .map(|side| Vector::new(pos.x - s * side * p.half_axle, pos.y + c * side * p.half_axle, 0.0));
            let contact = at.map(|pt| {
                let u = rb.velocity_at_point(pt);
                ContactVelocity { along: c * u.x + s * u.y, across: -s * u.x + c * u.y }
            });
            let f = r.driven.step(p, contact, loads, self.dt);
            r.traction = [0.0; 2];
            for k in 0..2 {
                let world = [c * f[k][0] - s * f[k][1], s * f[k][0] + c * f[k][1]];
                r.traction = [r.traction[0] + world[0], r.traction[1] + world[1]];
                rb.add_force_at_point(Vector::new(world[0], world[1], 0.0), at[k], true);
            }
        }
    }

    /// Distributed floor friction: each support point's friction opposes its own slip,
    /// bounded by μ times its share of the weight (Coulomb friction over the footprint).
    fn apply_support_friction(&mut self) {
        for (k, sup) in self.supports.iter_mut().enumerate() {
            let Some(sup) = sup else { continue };
            let rb = &mut self.world.bodies[self.objects[k]];
            rb.reset_forces(false);
            rb.reset_torques(false);
            let ext = self.external[k];
            rb.add_force(Vector::new(ext[0], ext[1], 0.0), true);
            let pos = rb.translation();
            let th = bodies::yaw(rb.rotation());
            let (s, c) = th.sin_cos();
            for (p, e) in sup.points.iter().zip(sup.elements.iter_mut()) {
                let at = Vector::new(pos.x + c * p[0] - s * p[1], pos.y + s * p[0] + c * p[1], 0.0);
                let v = rb.velocity_at_point(at);
                let f = e.force([v.x, v.y], &sup.params, self.dt);
                rb.add_force_at_point(Vector::new(f[0], f[1], 0.0), at, true);
            }
        }
    }

    fn state(&self, h: RigidBodyHandle) -> (Pose2, Twist2) {
        let rb = &self.world.bodies[h];
        let t = rb.translation();
        let v = rb.linvel();
        (Pose2::new(t.x, t.y, bodies::yaw(rb.rotation())), Twist2 { vx: v.x, vy: v.y, omega: rb.angvel().z })
    }

    /// The true state of every body now.
    pub fn frame(&self) -> WorldFrame {
        WorldFrame {
            contacts: self
                .contacts
                .iter()
                .map(|c| protocol::ContactForce { robot: c.robot, object: c.object, force: c.force, point: c.point })
                .collect(),
            seq: self.tick,
            time_s: self.time_s(),
            task_version: 0,
            density: None,
            robots: self
                .robots
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    let (pose, mut twist) = self.state(r.handle);
                    let mut wheels = None;
                    if self.drive.is_some() {
                        // The axle's midpoint (the body's origin), not the centre of mass.
                        let rb = &self.world.bodies[r.handle];
                        let v = rb.velocity_at_point(rb.translation());
                        (twist.vx, twist.vy) = (v.x, v.y);
                        wheels = Some(r.driven.slip);
                    }
                    RobotState { twist, wheels, ..RobotState::at(i as u32, pose) }
                })
                .collect(),
            objects: self
                .objects
                .iter()
                .enumerate()
                .map(|(i, h)| {
                    let (pose, twist) = self.state(*h);
                    ObjectState { id: i as u32, pose, twist }
                })
                .collect(),
        }
    }

    /// Sets an object's planar velocity (tests and experiments).
    pub fn set_object_velocity(&mut self, object: usize, vx: f64, vy: f64, omega: f64) {
        let rb = &mut self.world.bodies[self.objects[object]];
        rb.set_linvel(Vector::new(vx, vy, 0.0), true);
        rb.set_angvel(Vector::new(0.0, 0.0, omega), true);
    }

    /// Applies a constant planar force at an object's centre for the coming ticks.
    pub fn push_object(&mut self, object: usize, fx: f64, fy: f64) {
        self.external[object] = [fx, fy];
        let rb = &mut self.world.bodies[self.objects[object]];
        rb.reset_forces(false);
        rb.add_force(Vector::new(fx, fy, 0.0), true);
    }
}
