//! The schema registry: every scenario file under `scenarios/` validates against the
//! generated scenario-file schema, and files the loader rejects for their shape fail it.

mod common;

use std::path::{Path, PathBuf};

fn file_validator() -> jsonschema::Validator {
    let schema = serde_json::to_value(protocol::scenario::file_schema()).unwrap();
    jsonschema::validator_for(&schema).expect("the scenario-file schema is a valid JSON Schema")
}

fn toml_as_json(text: &str) -> serde_json::Value {
    serde_json::to_value(toml::from_str::<toml::Value>(text).unwrap()).unwrap()
}

fn scenario_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n != "campaigns") {
                scenario_files(&p, out);
            }
        } else if p.extension().is_some_and(|x| x == "toml") {
            out.push(p);
        }
    }
}

#[test]
fn every_scenario_file_validates_against_the_file_schema() {
    let v = file_validator();
    let mut files = Vec::new();
    scenario_files(&common::scenario(""), &mut files);
    assert!(files.len() >= 30, "found only {} scenario files", files.len());
    for f in &files {
        let doc = toml_as_json(&std::fs::read_to_string(f).unwrap());
        let errors: Vec<String> = v.iter_errors(&doc).map(|e| format!("{} at {}", e, e.instance_path)).collect();
        assert!(errors.is_empty(), "{}: {errors:?}", f.display());
        // And the loader takes it: the schema and the loader agree on these files.
        protocol::scenario::load(f).unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn misshapen_files_fail_the_schema_as_they_fail_the_loader() {
    let v = file_validator();
    let good = std::fs::read_to_string(common::scenario("goto-8.toml")).unwrap();
    assert!(v.is_valid(&toml_as_json(&good)));
    let bad = [
        good.replacen("[arena]", "speed = 3\n[arena]", 1), // unknown top-level key
        good.replacen("mode = \"goto\"", "mode = \"dance\"", 1), // unknown task mode
        good.replacen("limit_s = 40", "limit_s = \"long\"", 1), // wrong type
        good.replacen("mode = \"goto\"", "mode = \"goto\"\nsigma = 1", 1), // unknown task key
    ];
    for (i, b) in bad.iter().enumerate() {
        assert_ne!(b, &good, "case {i} changed nothing");
        assert!(!v.is_valid(&toml_as_json(b)), "case {i} passes the schema");
        assert!(protocol::scenario::parse("bad.toml", b).is_err(), "case {i} passes the loader");
    }
}

#[test]
fn the_registry_names_every_message() {
    let names: Vec<&str> = protocol::schemas::all().into_iter().map(|(n, _)| n).collect();
    for n in ["WorldFrame", "WheelCommand", "Task", "TickAck", "Density", "AgentStatus", "RunSummary", "SimStats"] {
        assert!(names.contains(&n), "{n} missing from {names:?}");
    }
    assert!(names.contains(&"ScenarioFile") && names.contains(&"Scenario"));
}
