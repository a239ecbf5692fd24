//! Pushing physics and geometry for controllers, planners and scenario checks: planar
//! geometry, object outlines, differential-drive kinematics and the single-integrator →
//! unicycle feedback linearization. Pure math: no I/O, no transport.

pub mod friction;
pub mod geometry;
pub mod grasp;
pub mod kinematics;
pub mod shapes;
pub mod stable_push;
pub mod stats;
pub mod timing;

/// A point or vector in the plane.
pub type P2 = [f64; 2];
