//! The one schema registry: a JSON Schema for every message on the bus, the resolved
//! scenario and the scenario file, generated from the types themselves (`schemars`).
//! `pushswarm schema DIR` writes them; the recorder embeds the messages' ones in MCAP.

use crate::*;
use schemars::{schema_for, Schema};

/// The name of a message's schema (`pushswarm.WorldFrame`, ...), as recorded in MCAP.
pub fn name(short: &str) -> String {
    format!("pushswarm.{short}")
}

/// The short names of every message type on the bus.
pub const MESSAGES: [&str; 11] = [
    "WorldFrame",
    "WheelCommand",
    "Task",
    "TickAck",
    "Density",
    "Targets",
    "AgentStatus",
    "RunSummary",
    "SimStats",
    "TaskState",
    "Assignment",
];

/// The schema of the message type named `short` (one of [`MESSAGES`]).
pub fn message(short: &str) -> Option<Schema> {
    Some(match short {
        "WorldFrame" => schema_for!(WorldFrame),
        "WheelCommand" => schema_for!(WheelCommand),
        "Task" => schema_for!(Task),
        "TickAck" => schema_for!(TickAck),
        "Density" => schema_for!(Density),
        "Targets" => schema_for!(Targets),
        "AgentStatus" => schema_for!(AgentStatus),
        "RunSummary" => schema_for!(RunSummary),
        "SimStats" => schema_for!(SimStats),
        "TaskState" => schema_for!(TaskState),
        "Assignment" => schema_for!(Assignment),
        _ => return None,
    })
}

/// Every message type on the bus, by short name.
pub fn messages() -> Vec<(&'static str, Schema)> {
    MESSAGES.iter().filter_map(|n| Some((*n, message(n)?))).collect()
}

/// Every schema: the messages, the resolved scenario (what the coordinator serves) and
/// the scenario file (what a user writes, TOML read as JSON).
pub fn all() -> Vec<(&'static str, Schema)> {
    let mut v = messages();
    v.push(("Scenario", schema_for!(Scenario)));
    v.push(("ScenarioFile", scenario::file_schema()));
    v
}
