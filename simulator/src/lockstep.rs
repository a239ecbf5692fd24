//! The lockstep clock (DESIGN.md §5) as pure logic: after frame k is published, the
//! simulator steps only when every live agent has answered tick k and the coordinator
//! has published its task for tick k + 1, or when the wall-clock timeout passes (then the
//! missing robots hold still). Time is passed in; nothing here reads a clock.
//!
//! A robot that missed a tick's timeout is *silent*: it is not waited for again until
//! its agent answers a tick (or its token comes back). A live token with no agent behind
//! it (a paused process, a stranger's copy of a dead agent's token) then costs one
//! timeout, not one per tick.

use protocol::Reject;
use std::collections::BTreeSet;

#[derive(Debug, Clone)]
pub struct Lockstep {
    tick: u64,
    live: BTreeSet<u32>,
    /// Robots whose agent came up during a tick: waited for from the next frame on (the
    /// frame already out may not have reached them).
    joining: BTreeSet<u32>,
    answered: BTreeSet<u32>,
    /// Live robots not waited for since they missed a timeout.
    silent: BTreeSet<u32>,
    coordinator_done: bool,
    started_at: f64,
    timeout_s: f64,
    /// Ticks that went ahead on the timeout.
    pub timeouts: u64,
    /// Commands that arrived for a tick already stepped.
    pub late: u64,
}

/// What the simulator may do now.
#[derive(Debug, PartialEq)]
pub enum Gate {
    Wait,
    /// Step; the listed live robots did not answer and hold still.
    Step {
        missing: Vec<u32>,
    },
}

impl Lockstep {
    pub fn new(timeout_s: f64) -> Self {
        Self {
            tick: 0,
            live: BTreeSet::new(),
            joining: BTreeSet::new(),
            answered: BTreeSet::new(),
            silent: BTreeSet::new(),
            coordinator_done: false,
            started_at: 0.0,
            timeout_s,
            timeouts: 0,
            late: 0,
        }
    }

    /// Robot `robot`'s agent came up (waited for from the next frame) or went (not
    /// waited for from now on).
    pub fn set_live(&mut self, robot: u32, live: bool) {
        self.silent.remove(&robot);
        if live {
            self.joining.insert(robot);
        } else {
            self.live.remove(&robot);
            self.joining.remove(&robot);
        }
    }

    /// Whether robot `robot` is waited for, or will be from the next frame.
    pub fn is_live(&self, robot: u32) -> bool {
        self.live.contains(&robot) || self.joining.contains(&robot)
    }

    /// Frame `tick` was published at `now`; `excused` robots are not waited for at this
    /// tick (their frame is lost, or their agent is down by the scenario's faults).
    pub fn begin(&mut self, tick: u64, now: f64, excused: impl IntoIterator<Item = u32>) {
        self.live.append(&mut self.joining);
        self.tick = tick;
        self.answered.clear();
        self.answered.extend(excused);
        self.coordinator_done = false;
        self.started_at = now;
    }

    /// A command for tick `seq` from `robot`: it counts for this tick, or is stale (a
    /// tick already stepped), from the future, or a second answer to this tick.
    pub fn command(&mut self, robot: u32, seq: u64) -> Result<(), Reject> {
        if seq < self.tick {
            self.late += 1;
            return Err(Reject::StaleSeq);
        }
        if seq > self.tick {
            return Err(Reject::FutureSeq);
        }
        if !self.answered.insert(robot) {
            return Err(Reject::Conflicting);
        }
        self.silent.remove(&robot);
        Ok(())
    }

    /// The coordinator's acknowledgement of this tick (it names tick + 1).
    pub fn acknowledge(&mut self, seq: u64) -> Result<(), Reject> {
        match seq.cmp(&(self.tick + 1)) {
            std::cmp::Ordering::Less => Err(Reject::StaleSeq),
            std::cmp::Ordering::Greater => Err(Reject::FutureSeq),
            std::cmp::Ordering::Equal => {
                self.coordinator_done = true;
                Ok(())
            }
        }
    }

    /// The tick open now.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Live robots waited for that have not answered this tick.
    pub fn unanswered(&self) -> Vec<u32> {
        self.waited().filter(|r| !self.answered.contains(r)).collect()
    }

    /// Live robots that are not silent.
    fn waited(&self) -> impl Iterator<Item = u32> + '_ {
        self.live.iter().filter(|r| !self.silent.contains(r)).copied()
    }

    /// Live robots not waited for since they missed a timeout.
    pub fn silent(&self) -> &BTreeSet<u32> {
        &self.silent
    }

    /// Whether the coordinator has acknowledged this tick.
    pub fn acknowledged(&self) -> bool {
        self.coordinator_done
    }

    /// Whether tick k may be stepped now without waiting: every live robot answered and
    /// the coordinator acknowledged (no timeout is counted).
    pub fn ready(&self) -> bool {
        self.coordinator_done && self.waited().all(|r| self.answered.contains(&r))
    }

    pub fn gate(&mut self, now: f64) -> Gate {
        if self.ready() {
            return Gate::Step { missing: Vec::new() };
        }
        if now - self.started_at >= self.timeout_s {
            self.timeouts += 1;
            let missing = self.unanswered();
            self.silent.extend(&missing);
            return Gate::Step { missing };
        }
        Gate::Wait
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_when_all_live_answered_and_the_coordinator_spoke() {
        let mut l = Lockstep::new(1.0);
        l.set_live(0, true);
        l.set_live(1, true);
        l.begin(5, 0.0, []);
        assert_eq!(l.gate(0.1), Gate::Wait);
        assert_eq!(l.command(0, 5), Ok(()));
        assert_eq!(l.command(1, 4), Err(Reject::StaleSeq), "a stale command does not count");
        assert_eq!(l.late, 1);
        assert_eq!(l.command(1, 6), Err(Reject::FutureSeq));
        assert_eq!(l.command(0, 5), Err(Reject::Conflicting), "a tick is answered once");
        assert_eq!(l.command(1, 5), Ok(()));
        assert_eq!(l.gate(0.1), Gate::Wait, "the coordinator has not answered");
        assert_eq!(l.acknowledge(5), Err(Reject::StaleSeq));
        assert_eq!(l.acknowledge(7), Err(Reject::FutureSeq));
        assert_eq!(l.gate(0.1), Gate::Wait);
        assert_eq!(l.acknowledge(6), Ok(()));
        assert_eq!(l.gate(0.1), Gate::Step { missing: vec![] });
    }

    #[test]
    fn a_silent_robot_is_left_behind_after_the_timeout() {
        let mut l = Lockstep::new(1.0);
        l.set_live(0, true);
        l.set_live(1, true);
        l.begin(0, 10.0, []);
        l.command(0, 0).unwrap();
        l.acknowledge(1).unwrap();
        assert_eq!(l.gate(10.5), Gate::Wait);
        assert_eq!(l.gate(11.0), Gate::Step { missing: vec![1] });
        assert_eq!(l.timeouts, 1);
        // Silent since: not waited for while its token stays ...
        l.begin(1, 12.0, []);
        l.command(0, 1).unwrap();
        l.acknowledge(2).unwrap();
        assert_eq!(l.gate(12.0), Gate::Step { missing: vec![] }, "a silent robot is not waited for");
        assert!(l.silent().contains(&1));
        // ... until it answers a tick, when it is waited for again.
        l.begin(2, 12.5, []);
        l.command(1, 2).unwrap();
        l.command(0, 2).unwrap();
        l.acknowledge(3).unwrap();
        assert!(l.silent().is_empty());
        assert_eq!(l.gate(12.5), Gate::Step { missing: vec![] });
        l.begin(3, 12.6, []);
        l.command(0, 3).unwrap();
        l.acknowledge(4).unwrap();
        assert_eq!(l.gate(12.6), Gate::Wait, "robot 1 answers again, so it is waited for");
        // A robot that left (liveliness token gone) is not waited for, at once.
        l.set_live(1, false);
        assert_eq!(l.gate(12.6), Gate::Step { missing: vec![] });
        // One that comes back mid-tick is waited for from the next frame, not this one.
        l.begin(4, 13.0, []);
        l.set_live(1, true);
        l.command(0, 4).unwrap();
        l.acknowledge(5).unwrap();
        assert_eq!(l.gate(13.0), Gate::Step { missing: vec![] });
        l.begin(5, 14.0, []);
        l.command(0, 5).unwrap();
        l.acknowledge(6).unwrap();
        assert_eq!(l.gate(14.0), Gate::Wait, "robot 1 is waited for now");
        // An excused robot (its frame lost) is not.
        l.begin(6, 15.0, [1]);
        l.command(0, 6).unwrap();
        l.acknowledge(7).unwrap();
        assert_eq!(l.gate(15.0), Gate::Step { missing: vec![] });
    }
}
