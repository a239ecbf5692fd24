//! pushswarm: mobile robots that move objects by pushing them.
//!
//! This crate is the launcher and the thin shells around the pure role logic of the
//! workspace crates (DESIGN.md §3): each shell subscribes, calls `step`, publishes.

pub mod bench;
pub mod bench_cmds;
pub mod bus;
pub mod campaign;
pub mod closed_loop;
pub mod commands;
pub mod exit;
pub mod harness;
pub mod lab_check;
pub mod launcher;
pub mod line_tracking;
pub mod live;
pub mod pki;
pub mod plot;
pub mod recorder;
pub mod replay;
pub mod roles;
pub mod scene;
pub mod session;

pub use launcher::{run, RunOptions, RunOutcome, Transport};

/// The shells' clock for the cores' timing counters ([`mechanics::timing`]): seconds
/// since this process first read it.
pub fn wall_clock() -> f64 {
    static ORIGIN: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
    ORIGIN.get_or_init(std::time::Instant::now).elapsed().as_secs_f64()
}
