//! The thin shells: each role's pure logic driven by Zenoh messages.

pub mod agent_node;
pub mod coordinator_node;
pub mod simulator_node;

pub use protocol::Clock;

/// How long roles wait for each other at start-up.
pub const STARTUP_PATIENCE: std::time::Duration = std::time::Duration::from_secs(60);
