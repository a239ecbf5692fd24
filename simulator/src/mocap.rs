//! Motion-capture stand-in: what the robots see of the plant, with seeded Gaussian pose
//! noise and a latency of whole ticks.

use protocol::scenario::NoiseSpec;
use protocol::WorldFrame;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

pub struct Mocap {
    rng: ChaCha8Rng,
    std_m: f64,
    std_rad: f64,
    delay: VecDeque<WorldFrame>,
    latency: usize,
}

impl Mocap {
    pub fn new(noise: &NoiseSpec, seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x6d_6f63_6170),
            std_m: noise.pose_std_m,
            std_rad: noise.pose_std_rad,
            delay: VecDeque::new(),
            latency: noise.latency_ticks as usize,
        }
    }

    fn gauss(&mut self) -> f64 {
        // Box–Muller on two uniforms in (0, 1].
        use rand::Rng;
        let u1: f64 = 1.0 - self.rng.gen::<f64>();
        let u2: f64 = self.rng.gen::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Observes the true frame; returns the frame published now: `latency` ticks old,
    /// stamped with the tick it is published at, poses noised.
    pub fn observe(&mut self, truth: WorldFrame) -> WorldFrame {
        let (seq, time_s) = (truth.seq, truth.time_s);
        self.delay.push_back(truth);
        let mut f = if self.delay.len() > self.latency {
            self.delay.pop_front().unwrap()
        } else {
            self.delay.front().cloned().unwrap()
        };
        f.seq = seq;
        f.time_s = time_s;
        if self.std_m > 0.0 || self.std_rad > 0.0 {
            let poses = f.robots.iter_mut().map(|r| &mut r.pose).chain(f.objects.iter_mut().map(|o| &mut o.pose));
            for p in poses {
                let (dx, dy, dt) = (self.gauss() * self.std_m, self.gauss() * self.std_m, self.gauss() * self.std_rad);
                p.x += dx;
                p.y += dy;
                p.theta = mechanics::kinematics::wrap_angle(p.theta + dt);
            }
        }
        f
    }
}
