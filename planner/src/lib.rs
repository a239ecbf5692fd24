//! The two-layer pushing planner of thesis §2.2: an occupancy grid of the map, RRT* over
//! the object's position (layer 1, (2.1)), cubic pushing paths whose tangent lengths are
//! chosen by SQP under the stable-pushing curvature limits ((2.2)–(2.8)), and A* over
//! (object pose, pushing side) nodes that strings pushes and side changes together
//! (layer 2, Algorithms 1–2, (2.9)–(2.11)). Pure and seeded: no clock, no I/O.

pub mod cubic;
pub mod grid;
pub mod lattice;
pub mod push_plan;
pub mod route;
pub mod rrt_star;

use std::cmp::Ordering;

/// An entry of an A* open list: (f, id), ordered so that `BinaryHeap` pops the lowest f
/// first (ties: the lowest id, for determinism).
#[derive(PartialEq)]
pub(crate) struct Open(pub f64, pub usize);
impl Eq for Open {}
impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

/// Why planning failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("the {which} pose ({x:.3}, {y:.3}) is in collision with the map")]
    InCollision { which: &'static str, x: f64, y: f64 },
    #[error("no collision-free path for the object exists on the map (start and goal are not connected)")]
    Disconnected,
    #[error("RRT* found no path in {iterations} iterations")]
    NoPath { iterations: usize },
    #[error("no sequence of stable pushes reaches the target along the path ({expanded} nodes expanded)")]
    NoPushSequence { expanded: usize },
}
