//! The one schema registry: a JSON Schema for every message on the bus, the resolved
//! scenario and the scenario file, generated from the types themselves (`schemars`).
//! `pushswarm schema DIR` writes them; the recorder embeds the messages' ones in MCAP.

use crate::*;
use schemars::{schema_for, Schema};

/// The name of a message's schema (`pushswarm.WorldFrame`, ...), as recorded in MCAP.
pub fn name(short: &str) -> String {
    format!("pushswarm.{short}")
}

/// Every message type on the bus, by short name.
pub fn messages() -> Vec<(&'static str, Schema)> {
    vec![
        ("WorldFrame", schema_for!(WorldFrame)),
        ("WheelCommand", schema_for!(WheelCommand)),
        ("Task", schema_for!(Task)),
        ("TickAck", schema_for!(TickAck)),
        ("Density", schema_for!(Density)),
        ("Targets", schema_for!(Targets)),
        ("AgentStatus", schema_for!(AgentStatus)),
        ("RunSummary", schema_for!(RunSummary)),
        ("SimStats", schema_for!(SimStats)),
    ]
}

/// Every schema: the messages, the resolved scenario (what the coordinator serves) and
/// the scenario file (what a user writes, TOML read as JSON).
pub fn all() -> Vec<(&'static str, Schema)> {
    let mut v = messages();
    v.push(("Scenario", schema_for!(Scenario)));
    v.push(("ScenarioFile", scenario::file_schema()));
    v
}
