//! What the whole-scenario tests share: scenario paths and rewrites, running a scenario
//! in a layout, and reading a run's recorded topics.
#![allow(dead_code)]

use pushswarm::{run, RunOptions, RunOutcome, Transport};
use std::path::{Path, PathBuf};

/// A scenario file under `scenarios/`.
pub fn scenario(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(rel)
}

/// Where a run's roles live.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// No transport: every core in the test's thread.
    Harness,
    /// Zenoh, every role in this process with its own session.
    InProcess,
    /// Zenoh, one OS process per role.
    MultiProcess,
}

pub fn options(path: &Path, out: &Path, layout: Layout) -> RunOptions {
    RunOptions {
        scenario: path.to_path_buf(),
        out: Some(out.to_path_buf()),
        in_process: layout != Layout::MultiProcess,
        transport: if layout == Layout::Harness { Transport::None } else { Transport::Zenoh },
        exe: Some(PathBuf::from(env!("CARGO_BIN_EXE_pushswarm"))),
        ..Default::default()
    }
}

/// Runs `path` in `layout` into `out`; panics with the error if it cannot run.
pub async fn run_in(path: &Path, out: &Path, layout: Layout) -> RunOutcome {
    run(options(path, out, layout)).await.unwrap_or_else(|e| panic!("{} ({layout:?}): {e}", path.display()))
}

/// The payloads of one topic of a run's recording, in file order.
pub fn topic(o: &RunOutcome, suffix: &str) -> Vec<Vec<u8>> {
    pushswarm::recorder::read_topic(&o.out_dir.join("run.mcap"), suffix).unwrap()
}

/// Writes a copy of `rel` into `dir` with whole lines replaced: each `(prefix, line)`
/// replaces every line that starts with `prefix`. Returns the copy's path.
pub fn rewrite(rel: &str, dir: &Path, replace: &[(&str, &str)]) -> PathBuf {
    let src = std::fs::read_to_string(scenario(rel)).unwrap();
    let mut hits = vec![0; replace.len()];
    let out: Vec<String> = src
        .lines()
        .map(|l| match replace.iter().position(|(p, _)| l.starts_with(p)) {
            Some(i) => {
                hits[i] += 1;
                replace[i].1.to_string()
            }
            None => l.to_string(),
        })
        .collect();
    for (i, n) in hits.iter().enumerate() {
        assert!(*n > 0, "{rel} has no line starting with {:?}", replace[i].0);
    }
    let name = Path::new(rel).file_name().unwrap();
    let p = dir.join(name);
    std::fs::write(&p, out.join("\n")).unwrap();
    p
}

/// A chapter-4 scenario cut to its first target (2, 2) with the given swarm-mean source.
pub fn first_target(rel: &str, dir: &Path, mean: &str) -> PathBuf {
    let mean = format!("mean = \"{mean}\"");
    rewrite(rel, dir, &[("targets =", "targets = [[2.0, 2.0]]"), ("limit_s =", "limit_s = 300.0"), ("mean =", &mean)])
}
