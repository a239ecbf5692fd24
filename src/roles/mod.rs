//! The thin shells: each role's pure logic driven by Zenoh messages.

pub mod agent_node;
pub mod coordinator_node;
pub mod simulator_node;

/// How the simulator paces ticks (DESIGN.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// Step when every live agent has answered (deterministic, as fast as possible).
    Lockstep,
    /// Step at the tick rate of the wall clock; agents act on the newest frame.
    Realtime,
}

/// How long roles wait for each other at start-up.
pub const STARTUP_PATIENCE: std::time::Duration = std::time::Duration::from_secs(60);
