//! The run summary: what the task was, when each target was reached, and the figures.

use crate::Coordinator;
use protocol::scenario::TaskSpec;
use protocol::Scenario;
use protocol::{Metrics, RunSummary, TargetResult, WorldFrame};

/// The names of a scenario's targets, in the order of [`RunSummary::targets`].
pub fn target_names(sc: &Scenario) -> Vec<String> {
    match &sc.task {
        TaskSpec::Goto { .. } => sc
            .robots
            .iter()
            .map(|r| match r.goal {
                Some(g) => format!("robot {} -> ({:.3}, {:.3})", r.id, g.x, g.y),
                None => format!("robot {}", r.id),
            })
            .collect(),
        TaskSpec::Swarm { targets, object, .. } => {
            targets.iter().map(|t| format!("object {object} -> ({:.3}, {:.3})", t[0], t[1])).collect()
        }
        TaskSpec::Team(t) => vec![format!("object {} along its trajectory", t.object)],
        TaskSpec::Track(t) => vec![format!("robot {} along its path", t.robot)],
        TaskSpec::Push { object, target, .. } => {
            vec![format!("object {object} -> ({:.3}, {:.3}, {:.3})", target[0], target[1], target[2])]
        }
    }
}

impl Coordinator {
    pub(crate) fn summarize(&self, frame: &WorldFrame, success: bool, reason: String, metrics: Metrics) -> RunSummary {
        self.summarize_at(frame.seq, frame.time_s, success, reason, metrics)
    }

    /// The summary at tick `seq`, time `time_s`.
    pub(crate) fn summarize_at(
        &self,
        seq: u64,
        time_s: f64,
        success: bool,
        reason: String,
        metrics: Metrics,
    ) -> RunSummary {
        RunSummary {
            interrupted: false,
            run: self.run.clone(),
            scenario: self.sc.name.clone(),
            seed: self.sc.seed,
            success,
            reason,
            sim_time_s: time_s,
            wall_time_s: 0.0,
            ticks: seq,
            robots: self.sc.robots.len() as u32,
            processes: None,
            aborted: false,
            targets: target_names(&self.sc)
                .into_iter()
                .zip(&self.reached)
                .map(|(name, t)| TargetResult { name, reached_at_s: *t })
                .collect(),
            metrics,
            agent_events: self.events.clone(),
            rejected_by_reason: self.rejects.by_reason(),
        }
    }
}
