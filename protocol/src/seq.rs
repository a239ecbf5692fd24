//! The ticks a role takes in from a stream that only moves forward (the simulator's
//! frames): one already seen is stale, one more than [`MAX_SEQ_AHEAD`] ahead of the
//! newest is refused as from the future, unless [`SeqWindow::FUTURE_STREAK`] such ticks
//! come in a row, one apart, when the run is taken to have moved on while this role was
//! cut off. Shared by the agents' inbox, the coordinator and the recorder.

use crate::codec::Reject;
use crate::messages::MAX_SEQ_AHEAD;

#[derive(Debug, Clone, Default)]
pub struct SeqWindow {
    newest: Option<u64>,
    /// Ticks far ahead in a row: the last one and how many.
    streak: Option<(u64, u32)>,
    /// The first tick too must be within [`MAX_SEQ_AHEAD`] of 0 (a role that is there
    /// from the start, as the coordinator is).
    from_start: bool,
}

impl SeqWindow {
    /// Consecutive ticks far ahead after which they are taken as the run's.
    pub const FUTURE_STREAK: u32 = 3;

    /// A window for a role that may join at any tick.
    pub fn joining() -> Self {
        Self::default()
    }

    /// A window for a role that is there from tick 0.
    pub fn from_start() -> Self {
        Self { from_start: true, ..Self::default() }
    }

    /// Takes tick `seq` in, or says why not.
    pub fn admit(&mut self, seq: u64) -> Result<(), Reject> {
        let floor = match (self.newest, self.from_start) {
            (Some(k), _) if seq <= k => return Err(Reject::StaleSeq),
            (Some(k), _) => Some(k),
            (None, true) => Some(0),
            (None, false) => None,
        };
        if floor.is_some_and(|k| seq > k.saturating_add(MAX_SEQ_AHEAD)) {
            let n = match self.streak {
                Some((s, n)) if seq == s.saturating_add(1) => n + 1,
                _ => 1,
            };
            self.streak = Some((seq, n));
            if n < Self::FUTURE_STREAK {
                return Err(Reject::FutureSeq);
            }
        }
        self.streak = None;
        self.newest = Some(seq);
        Ok(())
    }

    /// The newest tick taken in.
    pub fn newest(&self) -> Option<u64> {
        self.newest
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stale_and_far_ticks_are_refused_until_a_streak_shows_the_run_moved_on() {
        let mut w = SeqWindow::joining();
        assert_eq!(w.admit(500), Ok(()), "a joining role takes any first tick");
        assert_eq!(w.admit(500), Err(Reject::StaleSeq));
        assert_eq!(w.admit(10), Err(Reject::StaleSeq));
        assert_eq!(w.admit(502), Ok(()), "a gap within the window");
        let far = 502 + MAX_SEQ_AHEAD + 1;
        assert_eq!(w.admit(far), Err(Reject::FutureSeq));
        assert_eq!(w.admit(far + 5), Err(Reject::FutureSeq), "not one apart: the streak starts again");
        assert_eq!(w.admit(far + 6), Err(Reject::FutureSeq));
        assert_eq!(w.admit(far + 7), Ok(()), "three in a row");
        assert_eq!(w.newest(), Some(far + 7));
        // No overflow at the end of the range.
        assert_eq!(w.admit(u64::MAX), Err(Reject::FutureSeq));
        let mut start = SeqWindow::from_start();
        assert_eq!(start.admit(MAX_SEQ_AHEAD + 1), Err(Reject::FutureSeq), "a stray before the first frame");
        assert_eq!(start.admit(0), Ok(()));
    }
}
