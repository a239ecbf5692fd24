//! Bad input gets a named error, never a panic: every numeric value of every scenario file
//! under `scenarios/`, replaced in turn by extreme values, either loads or is rejected
//! with the file, the field and the reason; a file that loads builds every core of a run
//! and a bounded run length.

mod common;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use toml::Value;

/// Extremes a hand or a script might write.
fn extremes() -> Vec<Value> {
    let f = |x: f64| Value::Float(x);
    vec![
        f(0.0),
        f(-1.0),
        f(1e-300),
        f(1e-9),
        f(1e9),
        f(1e300),
        f(-1e300),
        f(f64::NAN),
        f(f64::INFINITY),
        Value::Integer(0),
        Value::Integer(-1),
        Value::Integer(i64::MAX),
    ]
}

/// The paths of every number in `v` (table keys and array indices).
fn numbers(v: &Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        Value::Integer(_) | Value::Float(_) => out.push(path.clone()),
        Value::Table(t) => {
            for (k, x) in t {
                path.push(k.clone());
                numbers(x, path, out);
                path.pop();
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(i.to_string());
                numbers(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn at<'a>(v: &'a mut Value, path: &[String]) -> &'a mut Value {
    path.iter().fold(v, |v, k| match v {
        Value::Table(t) => t.get_mut(k).unwrap(),
        Value::Array(a) => &mut a[k.parse::<usize>().unwrap()],
        _ => unreachable!(),
    })
}

fn scenario_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() && p.file_name().is_some_and(|n| n != "campaigns") {
            scenario_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "toml") {
            out.push(p);
        }
    }
}

#[test]
fn every_mutated_value_loads_or_is_a_named_error() {
    let mut files = Vec::new();
    scenario_files(&common::scenario(""), &mut files);
    files.sort();
    let (mut loaded, mut rejected) = (0usize, 0usize);
    let mut panics = Vec::new();
    for file in &files {
        let doc: Value = toml::from_str(&std::fs::read_to_string(file).unwrap()).unwrap();
        let mut paths = Vec::new();
        numbers(&doc, &mut Vec::new(), &mut paths);
        for path in &paths {
            for x in extremes() {
                let mut d = doc.clone();
                *at(&mut d, path) = x.clone();
                let text = toml::to_string(&d).unwrap();
                let name = format!("{} with {} = {x}", file.display(), path.join("."));
                let outcome =
                    catch_unwind(AssertUnwindSafe(|| match protocol::scenario::parse("mutated.toml", &text) {
                        Ok(sc) => {
                            // A scenario that loads can be run: its cores build, its run is bounded.
                            let keys = protocol::keys::Keys::new("m").unwrap();
                            drop(pushswarm::harness::Harness::new(&sc, keys));
                            assert!(
                                sc.time.max_ticks() <= protocol::scenario::MAX_TICKS,
                                "{} ticks",
                                sc.time.max_ticks()
                            );
                            Ok(())
                        }
                        Err(e) => {
                            assert!(!e.field.is_empty() && !e.message.is_empty(), "an unnamed error: {e}");
                            Err(())
                        }
                    }));
                match outcome {
                    Ok(Ok(())) => loaded += 1,
                    Ok(Err(())) => rejected += 1,
                    Err(p) => {
                        let why = p
                            .downcast_ref::<String>()
                            .cloned()
                            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()));
                        panics.push(format!("{name}: {}", why.unwrap_or_default()));
                    }
                }
            }
        }
    }
    // One example per field.
    let mut seen = std::collections::BTreeSet::new();
    let examples: Vec<&String> = panics
        .iter()
        .filter(|p| seen.insert(p.split(" with ").nth(1).and_then(|r| r.split(" = ").next()).map(str::to_string)))
        .collect();
    assert!(
        panics.is_empty(),
        "{} of {} inputs panicked, e.g.:\n{:#?}",
        panics.len(),
        loaded + rejected + panics.len(),
        examples
    );
    assert!(loaded > 100 && rejected > 1000, "loaded {loaded}, rejected {rejected}");
}
