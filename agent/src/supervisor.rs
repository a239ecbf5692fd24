//! The supervision FSM of thesis §2.5 (Fig. 2.24, Algorithm 4): its states and the
//! plan it executes. The behaviour that runs it against the world is [`crate::solo`].

use planner::cubic::Pose;
use std::collections::VecDeque;

/// The FSM's states (Fig. 2.24b), plus the two ends of a task: a wire type, since the
/// simulator relays the phase to the coordinator in the next frame.
pub use protocol::Phase;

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

/// What the behaviour observed, as Algorithm 4 branches on it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// S2 produced a plan of `pushes` pushes (none: the object is already at the target).
    Planned { pushes: usize },
    /// S2 failed, preemptive pushes included (§2.5).
    PlanFailed,
    /// S3: the robot stands too close to the object to turn or drive round it.
    TooClose,
    /// S3: no room to stand off in front of the side, and the side too far to approach
    /// from where the robot is; or no route to the stand-off pose.
    NoRoom,
    /// S3: the route to the stand-off pose is driven.
    RouteDriven,
    /// S3: facing the side to push.
    Facing,
    /// S4: at the contact pose.
    Touching,
    /// S5: the push's time ran out with the robot short of its path's end (the object
    /// jammed against a wall or a corner and held the robot).
    PushEndedShort,
    /// S5: the push reached its path's end; the plan says what comes next.
    PushEnded(AfterPush),
    /// S5: the object is not where the robot's pose says, for long enough.
    ContactLost,
    /// S6: backed off. `pushes_left`: the plan has more; `correct`: none left, the object
    /// missed the target and a correction is allowed.
    BackedOff { pushes_left: bool, correct: bool },
}

/// What the behaviour does on an event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// Stay where it is (the event does not apply to the phase).
    Stay,
    /// Route to the stand-off pose of the next push's side (S3).
    Position,
    /// Turn in place to face the side (S3).
    TurnToSide,
    /// Close in to contact (S4).
    Approach,
    /// Start the next push (S5).
    Push,
    /// Back away from the object (S6); `side_change` counts a change of side.
    BackOff { side_change: bool },
    /// Drop the rest of the plan and plan again from where the object is (S2).
    Replan,
    /// Plan again to correct a missed target (S2), using up one correction.
    Correct,
    /// The plan is executed.
    Finish,
    /// Give up.
    Fail,
}

/// The transitions of Algorithm 4 (Fig. 2.24b): the phase and action that follow `event`
/// in `phase`. Pure: the behaviour ([`crate::solo`]) observes, this decides, the behaviour
/// carries the action out.
///
/// Departures from the printed algorithm, each for a failure the plant showed: a push
/// that ends short of its path re-plans instead of going on from the wrong pose; a robot
/// too close to the object backs off before it positions; and a plan executed outside
/// the tolerance is corrected (re-planned) up to `corrections` times.
pub fn transition(phase: Phase, event: Event) -> (Phase, Action) {
    use Action as A;
    use Event as E;
    use Phase as P;
    match (phase, event) {
        (P::Planning, E::Planned { pushes: 0 }) => (P::Done, A::Finish),
        (P::Planning, E::Planned { .. }) => (P::Positioning, A::Position),
        (P::Planning, E::PlanFailed) => (P::Failed, A::Fail),
        (P::Positioning, E::TooClose) => (P::BackOff, A::BackOff { side_change: false }),
        (P::Positioning, E::NoRoom) => (P::Failed, A::Fail),
        (P::Positioning, E::RouteDriven) => (P::Positioning, A::TurnToSide),
        (P::Positioning, E::Facing) => (P::Approach, A::Approach),
        (P::Approach, E::Touching) => (P::Pushing, A::Push),
        (P::Pushing, E::PushEndedShort | E::ContactLost) => (P::Planning, A::Replan),
        (P::Pushing, E::PushEnded(AfterPush::PushOn)) => (P::Pushing, A::Push),
        (P::Pushing, E::PushEnded(AfterPush::ChangeSide)) => (P::BackOff, A::BackOff { side_change: true }),
        (P::Pushing, E::PushEnded(AfterPush::Finish)) => (P::BackOff, A::BackOff { side_change: false }),
        (P::BackOff, E::BackedOff { pushes_left: true, .. }) => (P::Positioning, A::Position),
        (P::BackOff, E::BackedOff { correct: true, .. }) => (P::Planning, A::Correct),
        (P::BackOff, E::BackedOff { .. }) => (P::Done, A::Finish),
        (p, _) => (p, A::Stay),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seg(side: usize) -> Segment {
        Segment { side, path: vec![[0.0, 0.0], [0.1, 0.0]], start: [0.0, 0.0, 0.0], preemptive: false }
    }

    /// Runs `events` from `start`; returns every (phase, action) on the way.
    fn run(start: Phase, events: &[Event]) -> Vec<(Phase, Action)> {
        let mut p = start;
        events
            .iter()
            .map(|e| {
                let (next, a) = transition(p, *e);
                p = next;
                (next, a)
            })
            .collect()
    }

    #[test]
    fn a_two_sided_plan_pushes_changes_side_and_finishes() {
        use Action as A;
        use Event as E;
        let steps = run(
            Phase::Planning,
            &[
                E::Planned { pushes: 3 },
                E::RouteDriven,
                E::Facing,
                E::Touching,
                E::PushEnded(AfterPush::PushOn),
                E::PushEnded(AfterPush::ChangeSide),
                E::BackedOff { pushes_left: true, correct: false },
                E::RouteDriven,
                E::Facing,
                E::Touching,
                E::PushEnded(AfterPush::Finish),
                E::BackedOff { pushes_left: false, correct: false },
            ],
        );
        let phases: Vec<Phase> = steps.iter().map(|s| s.0).collect();
        use Phase::*;
        assert_eq!(
            phases,
            [
                Positioning,
                Positioning,
                Approach,
                Pushing,
                Pushing,
                BackOff,
                Positioning,
                Positioning,
                Approach,
                Pushing,
                BackOff,
                Done
            ]
        );
        assert_eq!(steps[5].1, A::BackOff { side_change: true }, "the side change is counted");
        assert_eq!(steps[10].1, A::BackOff { side_change: false }, "the last back-off is not a side change");
        assert_eq!(steps[11].1, A::Finish);
    }

    #[test]
    fn a_lost_contact_or_a_short_push_replans() {
        for e in [Event::ContactLost, Event::PushEndedShort] {
            assert_eq!(transition(Phase::Pushing, e), (Phase::Planning, Action::Replan), "{e:?}");
            // Outside a push neither applies.
            assert_eq!(transition(Phase::Approach, e), (Phase::Approach, Action::Stay), "{e:?}");
        }
        // The re-plan goes on like a first plan.
        let steps = run(Phase::Pushing, &[Event::ContactLost, Event::Planned { pushes: 1 }, Event::RouteDriven]);
        assert_eq!(steps.last().unwrap(), &(Phase::Positioning, Action::TurnToSide));
    }

    #[test]
    fn no_room_to_position_or_a_failed_plan_is_a_failure() {
        assert_eq!(transition(Phase::Positioning, Event::NoRoom), (Phase::Failed, Action::Fail));
        // Planning failed after its preemptive pushes (they are tried inside S2).
        assert_eq!(transition(Phase::Planning, Event::PlanFailed), (Phase::Failed, Action::Fail));
        // A failure is final: nothing moves the FSM on.
        for e in [Event::Planned { pushes: 2 }, Event::Touching, Event::BackedOff { pushes_left: true, correct: true }]
        {
            assert_eq!(transition(Phase::Failed, e), (Phase::Failed, Action::Stay));
        }
        // Too close to the object to position: back off first, then position.
        let steps = run(
            Phase::Positioning,
            &[Event::TooClose, Event::BackedOff { pushes_left: true, correct: false }, Event::RouteDriven],
        );
        assert_eq!(
            steps.iter().map(|s| s.0).collect::<Vec<_>>(),
            [Phase::BackOff, Phase::Positioning, Phase::Positioning]
        );
    }

    #[test]
    fn an_object_at_the_target_or_a_miss_with_corrections() {
        assert_eq!(transition(Phase::Planning, Event::Planned { pushes: 0 }), (Phase::Done, Action::Finish));
        let miss = Event::BackedOff { pushes_left: false, correct: true };
        assert_eq!(transition(Phase::BackOff, miss), (Phase::Planning, Action::Correct));
        let out_of_corrections = Event::BackedOff { pushes_left: false, correct: false };
        assert_eq!(transition(Phase::BackOff, out_of_corrections), (Phase::Done, Action::Finish));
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
