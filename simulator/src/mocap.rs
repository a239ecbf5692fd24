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

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{Pose2, RobotState};

    fn truth(seq: u64) -> WorldFrame {
        WorldFrame {
            contacts: Vec::new(),
            density: None,
            seq,
            time_s: seq as f64 * 0.05,
            task_version: 0,
            robots: vec![RobotState::at(0, Pose2::new(seq as f64, 0.0, 0.0))],
            objects: vec![],
        }
    }

    fn noise(latency_ticks: u32, std: f64) -> NoiseSpec {
        NoiseSpec { pose_std_m: std, pose_std_rad: std, latency_ticks, friction_mismatch: 0.0 }
    }

    #[test]
    fn frames_come_latency_ticks_late_stamped_now() {
        let mut m = Mocap::new(&noise(2, 0.0), 1);
        let seen: Vec<(u64, f64)> = (0..6).map(|k| m.observe(truth(k))).map(|f| (f.seq, f.robots[0].pose.x)).collect();
        // While the queue fills, the first frame repeats; then each pose is two ticks old.
        assert_eq!(seen, vec![(0, 0.0), (1, 0.0), (2, 0.0), (3, 1.0), (4, 2.0), (5, 3.0)]);
        let mut none = Mocap::new(&noise(0, 0.0), 1);
        assert_eq!(none.observe(truth(4)).robots[0].pose.x, 4.0, "no latency: the truth");
    }

    #[test]
    fn pose_noise_is_seeded() {
        let run = |seed| {
            let mut m = Mocap::new(&noise(0, 0.01), seed);
            (0..20).map(|k| m.observe(truth(k)).robots[0].pose).collect::<Vec<_>>()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
        let off: Vec<f64> = run(3).iter().enumerate().map(|(k, p)| p.x - k as f64).collect();
        let sd = (off.iter().map(|d| d * d).sum::<f64>() / off.len() as f64).sqrt();
        assert!(sd > 0.003 && sd < 0.03, "about the 1 cm asked for: {sd}");
    }
}
