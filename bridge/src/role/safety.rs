//! Every robot's wheels, the safety rules applied ([`Stop`]), and the batteries.

use super::Bridge;
use std::collections::{BTreeMap, BTreeSet};

/// Why a robot is sent zero wheel speeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stop {
    /// Its agent has not commanded it yet, or its commands stopped (the watchdog).
    Watchdog,
    /// Its rigid body is untracked or absent.
    BodyLost,
    /// No motion-capture frame for `mocap.silence_s`.
    MocapSilent,
    /// Its battery read low (latched for the run).
    BatteryLow,
    /// The coordinator went before its summary.
    CoordinatorLost,
    /// The bridge is shutting down.
    Shutdown,
}

impl Stop {
    pub fn as_str(self) -> &'static str {
        match self {
            Stop::Watchdog => "watchdog",
            Stop::BodyLost => "body_lost",
            Stop::MocapSilent => "mocap_silent",
            Stop::BatteryLow => "battery_low",
            Stop::CoordinatorLost => "coordinator_lost",
            Stop::Shutdown => "shutdown",
        }
    }
}

/// What one robot's wheels are to do now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wheels {
    pub robot: u32,
    pub left_steps_s: i16,
    pub right_steps_s: i16,
    pub stop: Option<Stop>,
    /// The motion-capture frame number the command answers (for latency stamps).
    pub mocap_frame: Option<i32>,
}

/// Battery readings below this are no readings, V.
pub const NO_BATTERY_READING_V: f64 = 1.0;

/// Each robot's newest battery reading (V), since when it has read low, and whether it
/// was stopped for it.
#[derive(Debug, Clone)]
pub(super) struct Batteries {
    pub(super) low_v: f64,
    pub(super) reading: Vec<Option<f64>>,
    low_since: Vec<Option<f64>>,
    pub(super) low: Vec<bool>,
}

impl Batteries {
    pub(super) fn new(robots: usize, low_v: f64) -> Self {
        Self { low_v, reading: vec![None; robots], low_since: vec![None; robots], low: vec![false; robots] }
    }
}

impl Bridge {
    /// A battery reading of robot `robot` (V) at `now`; true when it stops the robot
    /// (once). A reading under [`NO_BATTERY_READING_V`] is no reading (a robot cannot
    /// run on it: the firmware sent no measurement) and is ignored.
    pub fn on_battery(&mut self, robot: u32, volts: f64, now: f64) -> bool {
        let r = robot as usize;
        let b = &mut self.battery;
        if r >= b.reading.len() || !volts.is_finite() || volts < NO_BATTERY_READING_V {
            return false;
        }
        b.reading[r] = Some(volts);
        if volts < b.low_v {
            let since = *b.low_since[r].get_or_insert(now);
            if now - since >= crate::lab::BATTERY_LOW_FOR_S && !b.low[r] {
                b.low[r] = true;
                return true;
            }
        } else {
            b.low_since[r] = None;
        }
        false
    }

    /// The low-battery threshold, V.
    pub fn battery_low_v(&self) -> f64 {
        self.battery.low_v
    }

    /// The robots stopped for a low battery, with their last reading (V).
    pub fn battery_low(&self) -> Vec<(u32, f64)> {
        let b = &self.battery;
        (0..b.reading.len()).filter(|r| b.low[*r]).map(|r| (r as u32, b.reading[r].unwrap_or(0.0))).collect()
    }

    /// From now on every robot gets zero speeds.
    pub fn shut_down(&mut self) {
        self.shutdown = true;
    }

    /// Every robot's wheels at `now`, the safety rules applied.
    pub fn wheels(&mut self, now: f64) -> Vec<Wheels> {
        let stale: BTreeSet<u32> = self.watchdog.stale(now).collect();
        let silent = self.last_mocap_at.is_none_or(|t| now - t > self.silence_s);
        let mut out = Vec::with_capacity(self.cmds.len());
        for r in 0..self.cmds.len() {
            let body_lost = self.tracked_at[r].is_none_or(|t| now - t > self.lost_body_s);
            let stop = if self.shutdown {
                Some(Stop::Shutdown)
            } else if self.coordinator_lost_at.is_some() && self.summary.is_none() {
                Some(Stop::CoordinatorLost)
            } else if self.battery.low[r] {
                Some(Stop::BatteryLow)
            } else if silent {
                Some(Stop::MocapSilent)
            } else if body_lost {
                Some(Stop::BodyLost)
            } else if stale.contains(&(r as u32)) || self.cmds[r].is_none() {
                Some(Stop::Watchdog)
            } else {
                None
            };
            if let (Some(s), None) = (stop, self.stopped[r]) {
                *self.stops.entry(s.as_str()).or_default() += 1;
            }
            self.stopped[r] = stop;
            let (l, rr, seq) = match (stop, self.cmds[r]) {
                (None, Some(c)) => c,
                (_, c) => (0.0, 0.0, c.map_or(u64::MAX, |c| c.2)),
            };
            let steps = |w: f64| crate::epuck2::steps_per_s(w, self.steps_per_rev, self.limit[r]);
            let mocap_frame = self.mocap_of_seq.iter().find(|(s, _)| *s == seq).map(|(_, n)| *n);
            out.push(Wheels { robot: r as u32, left_steps_s: steps(l), right_steps_s: steps(rr), stop, mocap_frame });
        }
        out
    }

    /// Safety stops by reason so far.
    pub fn stops(&self) -> &BTreeMap<&'static str, u64> {
        &self.stops
    }
}
