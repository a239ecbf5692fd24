//! The only contract between pushswarm processes (DESIGN.md §4): message types, key
//! expressions, the JSON codec with its rejection counters, the
//! scenario file schema and the run summary.
//!
//! Nothing here knows about physics or control; every process depends on this crate.

pub mod auth;
pub mod codec;
pub mod keys;
pub mod messages;
pub mod reject;
pub mod reports;
pub mod scenario;
pub mod schemas;
pub mod seq;
pub mod summary;
pub mod watchdog;

pub use codec::{decode, encode, DecodeError, Reject, RejectCounter, Rejections, Validate};
pub use messages::*;
pub use reports::*;
pub use scenario::Scenario;
pub use seq::SeqWindow;
pub use summary::{AgentEvent, AgentEventKind, Metrics, RunSummary, TargetResult, WALL_CLOCK_METRICS};
pub use watchdog::Watchdog;

/// How a run is paced (DESIGN.md §6); every role of a run uses the same.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// The simulator steps when every live agent has answered (deterministic, as fast
    /// as possible); agents answer each frame under the task version it names.
    Lockstep,
    /// The simulator steps at the tick rate of the wall clock; agents act on the newest
    /// frame under the newest task.
    Realtime,
}

/// Wire-protocol version; bump it when a message changes shape.
pub const PROTOCOL_VERSION: u32 = 4;
