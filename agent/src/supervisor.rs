//! The supervision FSM of thesis §2.5 (Fig. 2.24, Algorithm 4): its states and the
//! plan it executes. The behaviour that runs it against the world is [`crate::solo`].

use planner::cubic::Pose;
use std::collections::VecDeque;

/// The FSM's states (Fig. 2.24b), plus the two ends of a task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// S1: waiting for a target.
    Idle,
    /// S2: computing the plan (synchronous: one step).
    Planning,
    /// S3: driving to a safe pose facing the next pushing side, the object an obstacle.
    Positioning,
    /// S4: closing in to contact.
    Approach,
    /// S5: pushing along the planned path under the pushing constraint.
    Pushing,
    /// S6: backing away from the object before a side change (or at the end).
    BackOff,
    /// The plan is executed.
    Done,
    /// Planning failed, preemptive pushes included.
    Failed,
}

impl Phase {
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Idle => "idle",
            Phase::Planning => "planning",
            Phase::Positioning => "positioning",
            Phase::Approach => "approach",
            Phase::Pushing => "pushing",
            Phase::BackOff => "back_off",
            Phase::Done => "done",
            Phase::Failed => "failed",
        }
    }
}

/// One push of the plan: the robot's path while in contact on `side`.
#[derive(Clone, Debug)]
pub struct Segment {
    pub side: usize,
    /// Dense robot path, from its pushing pose at the start to the one at the end.
    pub path: Vec<[f64; 2]>,
    /// Robot pose at the start of the push (pushing pose).
    pub start: Pose,
    /// Whether this is a preemptive push (planner failure recovery, §2.5).
    pub preemptive: bool,
}

/// Where the FSM goes after a push (Algorithm 4, lines 9–16).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AfterPush {
    /// The next push is on the same side: push on.
    PushOn,
    /// The next push is on another side: back off, then position for it.
    ChangeSide,
    /// No pushes left: back off and finish.
    Finish,
}

/// The queue of pushes left.
#[derive(Clone, Debug, Default)]
pub struct Plan {
    pub pending: VecDeque<Segment>,
}

impl Plan {
    /// After finishing a push on `side`: what comes next.
    pub fn after_push(&self, side: usize) -> AfterPush {
        match self.pending.front() {
            None => AfterPush::Finish,
            Some(next) if next.side == side => AfterPush::PushOn,
            Some(_) => AfterPush::ChangeSide,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seg(side: usize) -> Segment {
        Segment { side, path: vec![[0.0, 0.0], [0.1, 0.0]], start: [0.0, 0.0, 0.0], preemptive: false }
    }

    #[test]
    fn side_change_path_of_algorithm_4() {
        let mut plan = Plan { pending: [seg(1), seg(1), seg(3)].into() };
        let first = plan.pending.pop_front().unwrap();
        assert_eq!(plan.after_push(first.side), AfterPush::PushOn);
        let second = plan.pending.pop_front().unwrap();
        assert_eq!(plan.after_push(second.side), AfterPush::ChangeSide);
        let third = plan.pending.pop_front().unwrap();
        assert_eq!(plan.after_push(third.side), AfterPush::Finish);
    }
}
