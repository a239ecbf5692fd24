//! The exit codes of every `pushswarm` subcommand, in one place (README: exit codes).
//!
//! | code | meaning |
//! |------|---------|
//! | 0    | success: the task was done (a run), or the command did what it says |
//! | 1    | the task failed: the run ended on its own and the coordinator said "failure" (a time limit, an object lost), or a negative answer (no plan, no admissible placement, a replay that differs, a campaign with a failed run) |
//! | 2    | bad input: a scenario, campaign, lab or Zenoh config file, or flags that cannot be carried out as given; nothing ran |
//! | 3    | internal error: the run could not be carried out for a reason that is not its input (a role process died under `--fail-fast` or the coordinator or simulator was lost, a port taken, a disk full, a panic) |
//! | 130  | interrupted: Ctrl-C (SIGINT) or SIGTERM; the outputs the run had are written and its summary says `"interrupted": true` |

use std::process::ExitCode;

/// Success.
pub const SUCCESS: u8 = 0;
/// The task failed (or a negative answer).
pub const TASK_FAILED: u8 = 1;
/// Bad input: nothing ran.
pub const BAD_INPUT: u8 = 2;
/// The run could not be carried out for a reason that is not its input.
pub const INTERNAL: u8 = 3;
/// Stopped by Ctrl-C or SIGTERM (128 + SIGINT, the shells' convention).
pub const INTERRUPTED: u8 = 130;

/// Prints `error: ...` and gives exit code 2.
pub fn bad_input(e: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(BAD_INPUT)
}

/// Prints `error: ...` and gives exit code 3.
pub fn internal(e: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(INTERNAL)
}

/// 0 when `ok`, else 1.
pub fn task(ok: bool) -> ExitCode {
    ExitCode::from(if ok { SUCCESS } else { TASK_FAILED })
}
