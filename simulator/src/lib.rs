//! The physical plant (DESIGN.md §6): a rapier3d world with a ground plane in which
//! differential-drive robots push extruded objects. Robots are driven by wheel speeds
//! through tyres with a bounded grip, or, with dynamics, by wheel torques through
//! spinning wheels whose grip follows their normal loads ([`drive`]); objects slide with Coulomb friction over their
//! footprint. The plant is independent of the controllers' models.
//!
//! Also here: the motion-capture stand-in (noise, latency), the lockstep clock logic and
//! the simulator role's core ([`Simulator`]), all pure (no transport, no clock reads).

pub mod bodies;
pub mod drive;
pub mod lockstep;
pub mod mocap;
pub mod plant;
pub mod role;
pub mod traction;
pub mod virtual_lab;

pub use lockstep::Lockstep;
pub use mocap::Mocap;
pub use plant::Plant;
pub use role::Simulator;
pub use virtual_lab::VirtualLab;
