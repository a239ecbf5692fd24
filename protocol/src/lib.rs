//! The only contract between pushswarm processes (DESIGN.md §4): message types, key
//! expressions, the JSON codec with its rejection counters, Zenoh session set-up, the
//! scenario file schema and the run summary.
//!
//! Nothing here knows about physics or control; every process depends on this crate.

pub mod codec;
pub mod keys;
pub mod messages;
pub mod scenario;
pub mod session;
pub mod summary;

pub use codec::{decode, encode, DecodeError, RejectCounter, Validate};
pub use messages::*;
pub use scenario::Scenario;
pub use summary::{RunSummary, TargetResult};

/// Wire-protocol version; bump it when a message changes shape.
pub const PROTOCOL_VERSION: u32 = 1;
