//! Tyre model of a differential-drive robot: each wheel pushes on the floor with the
//! force that makes its contact point roll at the commanded rim speed without side slip,
//! bounded by the Coulomb friction circle μ_w N. A robot against a load heavier than its
//! traction therefore stalls and its wheels spin.

/// Per-wheel slip controller state: a PI law on the contact point's slip velocity, so a
/// steady load is carried without steady slip (as a stepper motor holds its speed),
/// saturated by the friction circle with anti-windup.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Wheel {
    integral: [f64; 2],
}

/// Constants of the tyre model for one robot.
#[derive(Debug, Clone, Copy)]
pub struct TyreParams {
    /// Largest friction force per wheel, μ_w m g / 2, N.
    pub max_force: f64,
    /// Proportional gain, N per m/s of slip.
    pub kp: f64,
    /// Integral gain, N per m of accumulated slip.
    pub ki: f64,
}

impl TyreParams {
    /// Gains for a robot of `mass` on two wheels stepped every `dt`: the proportional
    /// part removes half the slip of one wheel's share of the mass per step, the integral
    /// part acts over ten steps.
    pub fn new(mass: f64, wheel_friction: f64, gravity: f64, dt: f64) -> Self {
        let kp = 0.5 * (mass / 2.0) / dt;
        Self { max_force: wheel_friction * mass * gravity / 2.0, kp, ki: kp / (10.0 * dt) }
    }
}

impl Wheel {
    /// The floor's force on the wheel, in the world plane, from the contact point's slip
    /// velocity (its velocity minus the commanded rim velocity), for a step of `dt`.
    pub fn force(&mut self, slip: [f64; 2], p: &TyreParams, dt: f64) -> [f64; 2] {
        let mut f = [0.0; 2];
        let mut trial = [0.0; 2];
        for k in 0..2 {
            trial[k] = self.integral[k] + slip[k] * dt;
            f[k] = -(p.kp * slip[k] + p.ki * trial[k]);
        }
        let m = f[0].hypot(f[1]);
        if m > p.max_force {
            // Sliding: the force sits on the friction circle. Anti-windup by back-
            // calculation: the integral is set to what gives exactly that force, so it
            // never holds more than the grip and a stalled wheel answers a new command at
            // once.
            let k = p.max_force / m;
            let sat = [f[0] * k, f[1] * k];
            for i in 0..2 {
                self.integral[i] = -(sat[i] + p.kp * slip[i]) / p.ki;
            }
            return sat;
        }
        self.integral = trial;
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn force_opposes_slip_and_is_bounded() {
        let p = TyreParams::new(0.15, 0.8, 9.81, 0.005);
        let mut w = Wheel::default();
        let f = w.force([0.01, 0.0], &p, 0.005);
        assert!(f[0] < 0.0 && f[1] == 0.0);
        let mut w = Wheel::default();
        let f = w.force([10.0, 10.0], &p, 0.005);
        assert!((f[0].hypot(f[1]) - p.max_force).abs() < 1e-12);
        assert!((p.max_force - 0.8 * 0.15 * 9.81 / 2.0).abs() < 1e-12);
    }
}
