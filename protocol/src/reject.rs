//! Why a message was rejected and how rejections are counted: [`Reject`] on the wire,
//! [`RejectCounter`] shared by a role's subscribers (no bad message panics a process).

use crate::codec::{decode, DecodeError, Validate};
use schemars::JsonSchema;
use serde::{de::DeserializeOwned, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};

/// Why a message was rejected: it did not decode, or it decoded but does not fit the
/// run (DESIGN.md §4). On the wire (`rejected_by_reason` in `sim_stats`, the agents'
/// status and the summary) as snake_case names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, serde::Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Reject {
    /// Not JSON of the message's shape (empty, binary, truncated, wrong types, too large
    /// a number).
    Malformed,
    /// Decodes but fails validation (a non-finite number, a negative time, too long a
    /// reason).
    Invalid,
    /// Names a robot the scenario does not have.
    UnknownRobot,
    /// Names another robot than its key (`robot/3/cmd` carrying robot 5's command).
    WrongKey,
    /// A tick already answered or stepped (a duplicate, a late answer).
    StaleSeq,
    /// A tick far ahead of the run's (no process of the run sends it).
    FutureSeq,
    /// A task version the coordinator cannot have published by now, or an older one.
    UnknownTaskVersion,
    /// A second, different copy of a task version or a density already held.
    Conflicting,
    /// A summary of another run.
    OtherRun,
    /// Larger than any message its key carries ([`crate::keys::max_payload`]): dropped
    /// undecoded.
    TooLarge,
}

impl Reject {
    pub const ALL: [Reject; 10] = [
        Reject::Malformed,
        Reject::Invalid,
        Reject::UnknownRobot,
        Reject::WrongKey,
        Reject::StaleSeq,
        Reject::FutureSeq,
        Reject::UnknownTaskVersion,
        Reject::Conflicting,
        Reject::OtherRun,
        Reject::TooLarge,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Reject::Malformed => "malformed",
            Reject::Invalid => "invalid",
            Reject::UnknownRobot => "unknown_robot",
            Reject::WrongKey => "wrong_key",
            Reject::StaleSeq => "stale_seq",
            Reject::FutureSeq => "future_seq",
            Reject::UnknownTaskVersion => "unknown_task_version",
            Reject::Conflicting => "conflicting",
            Reject::OtherRun => "other_run",
            Reject::TooLarge => "too_large",
        }
    }
}

/// Rejections by reason, as reported on the wire (reasons with a zero count left out).
pub type Rejections = std::collections::BTreeMap<Reject, u64>;

/// Counts rejected messages by reason; shared between a role's subscribers (lock-free,
/// no allocation on the hot path).
#[derive(Debug, Default)]
pub struct RejectCounter {
    counts: [AtomicU64; Reject::ALL.len()],
}

impl RejectCounter {
    /// Decodes `bytes`; on failure logs the key and reason, counts it and returns `None`.
    /// A payload larger than its key ever carries is not decoded.
    pub fn decode<T: DeserializeOwned + Validate>(&self, key: &str, bytes: &[u8]) -> Option<T> {
        let max = crate::keys::max_payload(key);
        if bytes.len() > max {
            self.count_as(key, Reject::TooLarge, &format!("{} bytes, at most {max}", bytes.len()));
            return None;
        }
        match decode(bytes) {
            Ok(m) => Some(m),
            Err(e) => {
                let why = match e {
                    DecodeError::Malformed(_) => Reject::Malformed,
                    DecodeError::Invalid(_) => Reject::Invalid,
                };
                self.count_as(key, why, &e.to_string());
                None
            }
        }
    }

    /// A run summary, if it decodes and is run `run`'s (another run's is rejected).
    pub fn decode_summary(&self, key: &str, bytes: &[u8], run: &str) -> Option<crate::RunSummary> {
        let s = self.decode::<crate::RunSummary>(key, bytes)?;
        if s.run != run {
            self.reject(key, Reject::OtherRun);
            return None;
        }
        Some(s)
    }

    /// Counts and logs a message that decoded but does not fit the run.
    pub fn reject(&self, key: &str, why: Reject) {
        self.count_as(key, why, why.as_str());
    }

    /// Counts; logs the first ten of a reason, then each time its count doubles (a flood
    /// of bad messages is counted in full but logged a few dozen times).
    fn count_as(&self, key: &str, why: Reject, detail: &str) {
        let n = self.counts[why as usize].fetch_add(1, Ordering::Relaxed) + 1;
        if n <= 10 || n.is_power_of_two() {
            tracing::warn!(key, reason = why.as_str(), detail, of_this_reason = n, "rejected message");
        }
    }

    /// Every rejection so far.
    pub fn count(&self) -> u64 {
        self.counts.iter().map(|c| c.load(Ordering::Relaxed)).sum()
    }

    /// Rejections so far by reason.
    pub fn by_reason(&self) -> Rejections {
        Reject::ALL
            .iter()
            .map(|r| (*r, self.counts[*r as usize].load(Ordering::Relaxed)))
            .filter(|(_, n)| *n > 0)
            .collect()
    }
}
