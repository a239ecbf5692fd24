//! Torque-driven wheels for a robot with dynamics (thesis §2.3.1, the Pioneer 3-DX):
//! each wheel spins under its motor's torque and the floor's reaction, I_w Ω̇ = τ − r F_u,
//! and the floor pushes each tyre with the force that keeps it rolling, bounded by the
//! Coulomb friction circle μ_w N on that wheel's normal load. The normal loads come from
//! the body's weight and its measured acceleration on three supports (the two wheels
//! and a caster that carries no horizontal force): ask a wheel for more than μ_w N r of
//! torque and it spins; below that, it rolls.

use protocol::scenario::{Dynamics, RobotModel};
use protocol::WheelSlip;

/// The motors' no-load speed over the robot's rated wheel speed (`max_steps_per_s`): an
/// estimate, as the thesis gives neither.
pub const NO_LOAD_FACTOR: f64 = 1.25;

/// The constants of one robot's drive.
#[derive(Debug, Clone, Copy)]
pub struct DriveParams {
    pub mass: f64,
    pub wheel_radius: f64,
    pub half_axle: f64,
    pub wheel_inertia: f64,
    pub mu: f64,
    /// The whole robot's centre of mass behind the axle, m.
    pub com_back: f64,
    /// Its moment of inertia about the centre of mass, kg m².
    pub inertia: f64,
    pub com_height: f64,
    pub caster_offset: f64,
    pub max_torque: f64,
    /// The motors' no-load speed: the torque they can give in the direction of motion
    /// falls linearly to zero there (a DC motor's envelope), rad/s.
    pub no_load_speed: f64,
    pub speed_gain: f64,
    pub gravity: f64,
}

impl DriveParams {
    pub fn new(m: &RobotModel, d: &Dynamics, gravity: f64) -> Self {
        Self {
            mass: m.mass,
            wheel_radius: m.wheel_radius,
            half_axle: m.axle_length / 2.0,
            wheel_inertia: d.wheel_inertia,
            mu: m.wheel_friction,
            com_back: d.body_mass * d.com_offset / m.mass,
            inertia: d.inertia,
            com_height: d.com_height,
            caster_offset: d.caster_offset,
            max_torque: d.max_torque,
            no_load_speed: NO_LOAD_FACTOR * m.max_wheel_rad_s(),
            speed_gain: d.speed_gain,
            gravity,
        }
    }

    /// Normal loads [left, right, caster], N, for the centre of mass accelerating by
    /// (a_x, a_y) in the body frame (x forward, y left): vertical balance and the pitch and
    /// roll moments about the floor (a three-legged table is statically determinate).
    /// A support that would pull is set to zero (the robot does not tip in this model).
    pub fn loads(&self, a_x: f64, a_y: f64) -> [f64; 3] {
        let mg = self.mass * self.gravity;
        let n_ca = (self.mass * (self.gravity * self.com_back + a_x * self.com_height) / self.caster_offset).max(0.0);
        let roll = self.mass * a_y * self.com_height / (2.0 * self.half_axle);
        let wheels = (mg - n_ca).max(0.0);
        [(0.5 * wheels - roll).max(0.0), (0.5 * wheels + roll).max(0.0), n_ca]
    }
}

/// What drives the wheels this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// Motor torques [left, right], N m.
    Torque([f64; 2]),
    /// Wheel speeds [left, right], rad/s, held by the motor controller's speed loop.
    Speed([f64; 2]),
}

/// One robot's wheels: their spin and the last substep's slip.
#[derive(Debug, Clone, Copy)]
pub struct DrivenWheels {
    /// Ω [left, right], rad/s.
    pub spin: [f64; 2],
    pub slip: WheelSlip,
    pub drive: Drive,
}

impl Default for DrivenWheels {
    fn default() -> Self {
        Self { spin: [0.0; 2], slip: WheelSlip::default(), drive: Drive::Speed([0.0; 2]) }
    }
}

/// A wheel's contact velocity, split along the heading and across it, m/s.
#[derive(Debug, Clone, Copy)]
pub struct ContactVelocity {
    pub along: f64,
    pub across: f64,
}

impl DrivenWheels {
    /// The floor's force on each tyre for one substep of `dt`, [along, across] the
    /// heading (body frame), from each wheel's contact velocity and the normal loads;
    /// advances the wheels' spin. Wheel 0 is the left one.
    ///
    /// The forces are the ones that leave no slip at either wheel after the substep: one
    /// 4 × 4 solve of the body's mobility at the two contacts (mass m and inertia I about
    /// the centre of mass, d_m behind the axle) plus each rim's (I_w / r²), with the
    /// motors' torques; then each wheel's force is bounded by its friction circle μ N
    /// (a wheel asked for more slides, at μ N). Forces from elsewhere (the bumper's
    /// contacts) act between substeps and the next solve takes up the slip they caused.
    pub fn step(&mut self, p: &DriveParams, contact: [ContactVelocity; 2], loads: [f64; 3], dt: f64) -> [[f64; 2]; 2] {
        let r = p.wheel_radius;
        let mut tau = [0.0; 2];
        for (k, t) in tau.iter_mut().enumerate() {
            let asked = match self.drive {
                Drive::Torque(t) => t[k],
                Drive::Speed(w) => p.speed_gain * (w[k] - self.spin[k]),
            };
            // The motor's envelope: full torque at rest, none along the spin at no-load
            // speed, full braking torque always.
            let hi = (p.max_torque * (1.0 - self.spin[k] / p.no_load_speed)).min(p.max_torque);
            let lo = (-p.max_torque * (1.0 + self.spin[k] / p.no_load_speed)).max(-p.max_torque);
            // Beyond twice the no-load speed either way (a wheel the floor spun up) the
            // envelope is empty: the motor brakes with all it has.
            *t = if lo <= hi { asked.clamp(lo, hi) } else { -p.max_torque * self.spin[k].signum() };
        }
        // Unknowns J = [along_L, across_L, along_R, across_R] (impulses on the body); the
        // constraint velocities c = contact velocity − rim velocity.
        let arm = [[p.com_back, p.half_axle], [p.com_back, -p.half_axle]];
        // r × e for e along (1, 0) and across (0, 1): −r_y and r_x.
        let lever = |i: usize| -> f64 {
            let (w, dir) = (i / 2, i % 2);
            if dir == 0 {
                -arm[w][1]
            } else {
                arm[w][0]
            }
        };
        let mut a = nalgebra::Matrix4::<f64>::zeros();
        let mut b = nalgebra::Vector4::<f64>::zeros();
        for i in 0..4 {
            for j in 0..4 {
                let same_dir = f64::from(u8::from(i % 2 == j % 2));
                a[(i, j)] = same_dir / p.mass + lever(i) * lever(j) / p.inertia;
            }
            let w = i / 2;
            if i % 2 == 0 {
                // The rim: an impulse J on the body is −J r on the wheel.
                a[(i, i)] += r * r / p.wheel_inertia;
                let slip = r * self.spin[w] - contact[w].along;
                b[i] = slip + r * tau[w] * dt / p.wheel_inertia;
            } else {
                // Both tyres sit on the axle line, so their side velocities are one
                // velocity: a tiny compliance per tyre (10⁻³ of the body's) splits the
                // side force evenly instead of leaving the split undetermined.
                a[(i, i)] += 1e-3 / p.mass;
                b[i] = -contact[w].across;
            }
        }
        let j = a.lu().solve(&b).unwrap_or_else(nalgebra::Vector4::zeros);
        let mut out = [[0.0; 2]; 2];
        for w in 0..2 {
            let (mut f_u, mut f_w) = (j[2 * w] / dt, j[2 * w + 1] / dt);
            let limit = p.mu * loads[w];
            let mag = f_u.hypot(f_w);
            if mag > limit {
                // Sliding: the force sits on the friction circle.
                let s = if mag > 0.0 { limit / mag } else { 0.0 };
                f_u *= s;
                f_w *= s;
            }
            // The slip at the substep's start (rim and contact at the same instant).
            self.slip.longitudinal[w] = r * self.spin[w] - contact[w].along;
            self.slip.lateral[w] = contact[w].across;
            // I_w Ω̇ = τ − r F_u.
            self.spin[w] += dt * (tau[w] - r * f_u) / p.wheel_inertia;
            out[w] = [f_u, f_w];
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pioneer() -> DriveParams {
        let m = RobotModel {
            mass: 17.0,
            wheel_radius: 0.095,
            axle_length: 0.34,
            wheel_friction: 0.5,
            max_steps_per_s: 2000,
            ..RobotModel::default()
        };
        DriveParams::new(&m, &Dynamics::default(), 9.81)
    }

    /// A rigid body in its own frame (no heading change), pushed by the two tyres.
    struct Body {
        u: f64,
        lat: f64,
        w: f64,
    }

    impl Body {
        fn contacts(&self, p: &DriveParams) -> [ContactVelocity; 2] {
            [p.half_axle, -p.half_axle]
                .map(|y| ContactVelocity { along: self.u - self.w * y, across: self.lat + self.w * p.com_back })
        }
        fn push(&mut self, p: &DriveParams, f: [[f64; 2]; 2], dt: f64) {
            let arm = [[p.com_back, p.half_axle], [p.com_back, -p.half_axle]];
            for (k, [fu, fw]) in f.into_iter().enumerate() {
                self.u += dt * fu / p.mass;
                self.lat += dt * fw / p.mass;
                self.w += dt * (arm[k][0] * fw - arm[k][1] * fu) / p.inertia;
            }
        }
    }

    /// Stepped until it settles: below μ N r of torque the rims keep up with the ground
    /// (no slip, and F = m a with (2.13)'s acceleration); above it the wheels spin and
    /// the floor gives exactly μ N.
    #[test]
    fn a_torque_above_mu_n_r_spins_the_wheel_below_it_rolls() {
        let p = pioneer();
        let loads = p.loads(0.0, 0.0);
        let n = loads[0];
        let grip = p.mu * n * p.wheel_radius;
        for (tau, spins) in [(0.5 * grip, false), (1.5 * grip, true)] {
            let mut w = DrivenWheels { drive: Drive::Torque([tau, tau]), ..DrivenWheels::default() };
            let mut b = Body { u: 0.0, lat: 0.0, w: 0.0 };
            let dt = 0.001;
            let mut f = [[0.0; 2]; 2];
            for _ in 0..200 {
                f = w.step(&p, b.contacts(&p), loads, dt);
                b.push(&p, f, dt);
            }
            let slip = w.slip.longitudinal[0];
            assert!(b.w.abs() < 1e-9 && b.lat.abs() < 1e-9, "a straight push turned it: {} {}", b.w, b.lat);
            if spins {
                assert!((f[0][0] - p.mu * n).abs() < 1e-9, "sliding force {} vs μN {}", f[0][0], p.mu * n);
                assert!(slip > 0.05, "slip {slip}");
            } else {
                // (2.13): (m + 2 I_w/r²) v̇ = 2τ/r, and the floor's pair gives m v̇.
                let a = 2.0 * tau / p.wheel_radius / (p.mass + 2.0 * p.wheel_inertia / p.wheel_radius.powi(2));
                assert!(
                    (f[0][0] - p.mass * a / 2.0).abs() < 1e-6 * a,
                    "rolling force {} vs {}",
                    f[0][0],
                    p.mass * a / 2.0
                );
                assert!(slip.abs() < 1e-6, "slip {slip}");
            }
        }
    }

    /// An antisymmetric disturbance (one wheel's rim ahead of the other's) dies out: the
    /// coupled solve does not feed the yaw mode.
    #[test]
    fn a_yaw_disturbance_dies_out() {
        let p = pioneer();
        let loads = p.loads(0.0, 0.0);
        let mut w = DrivenWheels { spin: [3.0, 3.02], drive: Drive::Torque([0.0; 2]), ..DrivenWheels::default() };
        let mut b = Body { u: 3.0 * p.wheel_radius, lat: 0.0, w: 0.0 };
        for _ in 0..2000 {
            let f = w.step(&p, b.contacts(&p), loads, 0.002);
            b.push(&p, f, 0.002);
        }
        let s = w.slip;
        assert!(s.longitudinal.iter().chain(&s.lateral).all(|v| v.abs() < 1e-6), "{s:?}");
    }

    /// A spinning wheel cannot be driven past the motor's no-load speed.
    #[test]
    fn the_motor_envelope_caps_the_spin() {
        let p = pioneer();
        let mut w = DrivenWheels { drive: Drive::Torque([p.max_torque; 2]), ..DrivenWheels::default() };
        let c = ContactVelocity { along: 0.0, across: 0.0 };
        for _ in 0..20_000 {
            w.step(&p, [c, c], [0.0; 3], 0.001); // no load: nothing holds the wheel back
        }
        assert!(w.spin[0] <= p.no_load_speed && w.spin[0] > 0.99 * p.no_load_speed, "{}", w.spin[0]);
    }

    /// A wheel spun past twice the no-load speed does not panic the envelope: the motor
    /// brakes it.
    #[test]
    fn an_overspun_wheel_is_braked() {
        let p = pioneer();
        let mut w = DrivenWheels {
            spin: [3.0 * p.no_load_speed, -3.0 * p.no_load_speed],
            drive: Drive::Torque([p.max_torque, -p.max_torque]),
            ..DrivenWheels::default()
        };
        let c = ContactVelocity { along: 0.0, across: 0.0 };
        let before = w.spin;
        w.step(&p, [c, c], [0.0; 3], 0.001);
        assert!(w.spin[0] < before[0] && w.spin[1] > before[1], "{:?} -> {:?}", before, w.spin);
    }

    /// The supports carry the weight; braking (a_x < 0) unloads the rear caster onto the
    /// wheels, a left turn's centripetal acceleration loads the right wheel.
    #[test]
    fn normal_loads_balance_weight_and_moments() {
        let p = pioneer();
        let mg = p.mass * p.gravity;
        for (ax, ay) in [(0.0, 0.0), (-1.0, 0.0), (0.5, 1.0)] {
            let n = p.loads(ax, ay);
            assert!((n.iter().sum::<f64>() - mg).abs() < 1e-9);
            // Pitch about the wheels' line and roll about the centre line.
            let pitch = n[2] * p.caster_offset - p.mass * (p.gravity * p.com_back + ax * p.com_height);
            let roll = (n[1] - n[0]) * p.half_axle - p.mass * ay * p.com_height;
            assert!(pitch.abs() < 1e-9 && roll.abs() < 1e-9);
        }
        assert!(p.loads(-1.0, 0.0)[2] < p.loads(0.0, 0.0)[2]);
        let n = p.loads(0.0, 1.0);
        assert!(n[1] > n[0]);
    }
}
