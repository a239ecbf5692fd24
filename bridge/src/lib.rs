//! Real robots in the lab (DESIGN.md §1): the robots' and the motion capture's wire
//! protocols as pure encoders and decoders, shared by the bridge's links and the
//! simulator's virtual lab; the lab file; and the bridge role's core ([`Bridge`]):
//! motion-capture frames to world frames, agents' commands to wheel speeds, with the
//! safety stops. No socket, no clock here: the shells in the `pushswarm` crate own them.

pub mod epuck2;
pub mod lab;
pub mod natnet;
pub mod role;
pub mod sercom;

pub use lab::Lab;
pub use role::{Bridge, Stop, Wheels};
