//! Timing counters that a shell turns on (DESIGN.md §3): a core never reads a clock
//! itself; it times its work through a [`Stopwatch`] whose clock the shell hands in.
//! Off (the default), every duration is 0, so a core's outputs depend on its inputs
//! alone: replays, harness runs and tests are deterministic whatever they time.

/// A clock: seconds since any fixed origin.
pub type WallClock = fn() -> f64;

/// Times work with the shell's clock, if it gave one.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stopwatch {
    clock: Option<WallClock>,
}

impl Stopwatch {
    /// A stopwatch on `clock`; `None` is off.
    pub fn new(clock: Option<WallClock>) -> Self {
        Self { clock }
    }

    /// Runs `f`; returns its result and how long it took, s (0 when off).
    pub fn time<R>(&self, f: impl FnOnce() -> R) -> (R, f64) {
        match self.clock {
            Some(c) => {
                let t0 = c();
                let r = f();
                (r, (c() - t0).max(0.0))
            }
            None => (f(), 0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ticking() -> f64 {
        use std::sync::atomic::{AtomicU64, Ordering};
        static T: AtomicU64 = AtomicU64::new(0);
        T.fetch_add(1, Ordering::Relaxed) as f64 * 0.5
    }

    #[test]
    fn off_it_times_nothing_on_it_reads_the_given_clock() {
        let (r, t) = Stopwatch::default().time(|| 7);
        assert_eq!((r, t), (7, 0.0));
        let (r, t) = Stopwatch::new(Some(ticking)).time(|| "done");
        assert_eq!((r, t), ("done", 0.5), "one tick of the given clock between start and end");
    }
}
