//! The real-time watchdog (DESIGN.md §6): a robot whose commands stop for
//! `time.watchdog_s` holds still. One rule for the simulator and the bridge, whose
//! safety stops send zero wheel speeds to the real robot when it fires.

/// Real-time mode: a robot whose newest command is older than the timeout holds still.
#[derive(Debug, Clone)]
pub struct Watchdog {
    last: Vec<Option<f64>>,
    timeout_s: f64,
}

impl Watchdog {
    pub fn new(robots: usize, timeout_s: f64) -> Self {
        Self { last: vec![None; robots], timeout_s }
    }

    pub fn timeout_s(&self) -> f64 {
        self.timeout_s
    }

    pub fn fed(&mut self, robot: u32, now: f64) {
        if let Some(t) = self.last.get_mut(robot as usize) {
            *t = Some(now);
        }
    }

    /// Robots to hold still at `now`: never commanded, or silent for longer than the timeout.
    pub fn stale(&self, now: f64) -> impl Iterator<Item = u32> + '_ {
        self.last
            .iter()
            .enumerate()
            .filter(move |(_, t)| t.is_none_or(|t| now - t > self.timeout_s))
            .map(|(i, _)| i as u32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stale_robots_are_named() {
        let mut w = Watchdog::new(3, 0.25);
        w.fed(0, 1.0);
        w.fed(1, 0.5);
        assert_eq!(w.stale(1.1).collect::<Vec<_>>(), vec![1, 2]);
        w.fed(7, 1.0); // unknown robot: ignored
        assert_eq!(w.stale(1.3).collect::<Vec<_>>(), vec![0, 1, 2]);
    }
}
