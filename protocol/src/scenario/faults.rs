//! `[faults]`: the scenario's seeded fault injection (DESIGN.md §5): its type, the
//! draws every role makes from it, and its check.

use super::resolve::{split, Result};
use super::schema::MAX_LIMIT_S;
use super::source::Ctx;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use toml::Spanned;

/// `[faults]`: seeded fault injection (DESIGN.md §5), so that fault runs are
/// reproducible in the harness, in one process and one process per robot alike. Every
/// draw is a function of (seed, robot, tick), not of a generator's state, so no two
/// roles need to agree on an order of draws ([`FaultsSpec::drops_command`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FaultsSpec {
    /// Seeds the draws; default the scenario's seed.
    pub seed: Option<u64>,
    /// Probability that a robot's command for a tick is lost on the radio link, in
    /// [0, 1): the robot keeps its last command, as a real radio link does.
    pub drop_commands: f64,
    /// Probability that a robot's agent misses a frame, in [0, 1): it does not answer
    /// that tick, and its robot keeps its last command.
    pub drop_frames: f64,
    /// Extra ticks before a command reaches its robot (at most [`MAX_DELAY_TICKS`]).
    pub command_delay_ticks: u32,
    /// Scheduled agent crashes, each with an optional restart.
    #[serde(rename = "crash")]
    pub crashes: Vec<Crash>,
}

/// The longest command delay a scenario may ask for, ticks.
pub const MAX_DELAY_TICKS: u32 = 1000;

/// One scheduled crash: robot `robot`'s agent dies at the first frame at or after `at_s`
/// and, with `restart_s`, a fresh agent takes over from the first frame at or after it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Crash {
    pub robot: u32,
    /// Simulated time of the crash, s.
    pub at_s: f64,
    /// Simulated time of the restart, s (after `at_s`); none: the agent stays down.
    #[serde(default)]
    pub restart_s: Option<f64>,
}

impl FaultsSpec {
    /// Whether any fault is asked for.
    pub fn any(&self) -> bool {
        self.drop_commands > 0.0 || self.drop_frames > 0.0 || self.command_delay_ticks > 0 || !self.crashes.is_empty()
    }

    /// Whether robot `robot`'s command answering tick `seq` is lost.
    pub fn drops_command(&self, scenario_seed: u64, robot: u32, seq: u64) -> bool {
        self.draw(scenario_seed, 1, robot, seq) < self.drop_commands
    }

    /// Whether robot `robot`'s agent misses frame `seq`.
    pub fn drops_frame(&self, scenario_seed: u64, robot: u32, seq: u64) -> bool {
        self.draw(scenario_seed, 2, robot, seq) < self.drop_frames
    }

    /// Whether robot `robot`'s agent is down (crashed, not yet restarted) at `time_s`.
    pub fn down(&self, robot: u32, time_s: f64) -> bool {
        self.crashes.iter().any(|c| c.robot == robot && time_s >= c.at_s && c.restart_s.is_none_or(|r| time_s < r))
    }

    /// Whether the tick at `time_s` is robot `robot`'s restart: its agent was down at
    /// the tick before and is up at this one.
    pub fn restarts(&self, robot: u32, time_s: f64, tick_s: f64) -> bool {
        self.down(robot, time_s - tick_s) && !self.down(robot, time_s)
    }

    /// A uniform draw in [0, 1) from (seed, stream, robot, tick): SplitMix64's finaliser
    /// over the four mixed together. Hand-written because it must be a pure function of
    /// its inputs (a seeded generator would make each draw depend on the draws before
    /// it, so on the order in which roles happen to draw).
    fn draw(&self, scenario_seed: u64, stream: u64, robot: u32, seq: u64) -> f64 {
        let seed = self.seed.unwrap_or(scenario_seed);
        let mut z = seed
            ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (u64::from(robot) << 40)
            ^ seq.wrapping_mul(0xD1B5_4A32_D192_ED03);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `[faults]`: probabilities in [0, 1), a bounded delay, crashes of robots the scenario
/// has, at times within a run's bound, each restart after its crash.
pub(super) fn check(cx: &Ctx, f: Option<Spanned<FaultsSpec>>, robots: usize) -> Result<FaultsSpec> {
    let (sp, f) = split(f);
    for (field, p) in [("faults.drop_commands", f.drop_commands), ("faults.drop_frames", f.drop_frames)] {
        if !(0.0..1.0).contains(&p) {
            return cx.err(Some(sp.clone()), field, format!("must be a probability in [0, 1), got {p}"));
        }
    }
    if f.command_delay_ticks > MAX_DELAY_TICKS {
        return cx.err(Some(sp.clone()), "faults.command_delay_ticks", format!("must be at most {MAX_DELAY_TICKS}"));
    }
    for (i, c) in f.crashes.iter().enumerate() {
        let field = |name: &str| format!("faults.crash[{i}].{name}");
        if c.robot as usize >= robots {
            return cx.err(Some(sp.clone()), field("robot"), format!("the scenario has {robots} robots"));
        }
        if !(c.at_s.is_finite() && c.at_s >= 0.0 && c.at_s <= MAX_LIMIT_S) {
            return cx.err(Some(sp.clone()), field("at_s"), format!("must be in [0, {MAX_LIMIT_S}] s, got {}", c.at_s));
        }
        if let Some(r) = c.restart_s {
            if !(r.is_finite() && r > c.at_s && r <= MAX_LIMIT_S) {
                return cx.err(
                    Some(sp.clone()),
                    field("restart_s"),
                    format!("must be after at_s and at most {MAX_LIMIT_S} s, got {r}"),
                );
            }
        }
    }
    Ok(f)
}
