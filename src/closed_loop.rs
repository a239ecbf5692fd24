//! Contact placement checked against the plant (`pushswarm team-optimise --closed-loop`):
//! a pattern search over the contact angles Θ whose cost is the object's tracking error
//! in whole runs of the scenario, through the transport-free harness (the plant, the
//! agents' force controller and the coordinator's judgement, as `pushswarm run
//! --transport none` runs them).
//!
//! Why: (3.16) scores a placement by the quasi-static force balance along the task, and
//! in our plant that model does not rank placements as the closed loop does. On the
//! two-robot polynomial task its optimum tracks no better than the initial guess, while
//! placements it penalises (one robot needs 1.3 N at one sample, above the grip) track
//! three times better, because the force controller's corrections, the contacts'
//! sliding and the wheels' grip decide the error there, and the model sees none of them.
//! The thesis's optimiser starts from its initial guess and descends; this one starts
//! from the scenario's own contacts and from the model's optimum, and keeps the better.
//!
//! The cost of Θ is the mean over `seeds` of each run's RMS position error (m), a run that
//! loses a contact, does not end or panics counting as 1 m. The seeds draw the scenario's
//! pose noise (and its friction mismatch, where it has one); choose them apart from the
//! seeds a placement is then
//! judged on (the default, 101–104, is not among the campaigns' 1–5).

use mechanics::grasp::optimise::normalised;
use protocol::keys::Keys;
use protocol::scenario::{self, Scenario};
use std::collections::HashMap;

/// One placement's closed-loop cost.
#[derive(Debug, Clone, PartialEq)]
pub struct Scored {
    /// Θ, decreasing, in [0, 2π).
    pub angles: Vec<f64>,
    /// Mean over the seeds of the RMS position error, a failed run counting as 1, m.
    pub cost: f64,
    /// Runs of this placement that lost a contact or did not end.
    pub failed: usize,
}

/// The search's set-up.
pub struct ClosedLoop<'a> {
    /// The scenario file, parsed once (each run rewrites its contacts), and its name
    /// (for the loader's messages).
    doc: toml::Table,
    file: &'a str,
    seeds: &'a [u64],
    /// Threads running candidates at once.
    threads: usize,
}

/// The search's outcome and what it cost.
pub struct Outcome {
    pub best: Scored,
    /// Each start's own cost, in the order given (`None`: not admissible, not searched).
    pub starts: Vec<Option<Scored>>,
    pub runs: usize,
}

impl<'a> ClosedLoop<'a> {
    /// The search over the scenario file `src` (named `file`), each placement run with
    /// every seed of `seeds`, `threads` runs at a time.
    pub fn new(src: &str, file: &'a str, seeds: &'a [u64], threads: usize) -> Result<Self, String> {
        let doc = toml::from_str(src).map_err(|e| format!("{file}: {e}"))?;
        Ok(Self { doc, file, seeds, threads })
    }

    /// The scenario with the robots at Θ, for `seed`.
    fn scenario(&self, angles: &[f64], seed: u64) -> Result<Scenario, String> {
        let mut doc = self.doc.clone();
        let task = doc.get_mut("task").and_then(|t| t.as_table_mut()).ok_or("no [task] table")?;
        let rounded = angles.iter().map(|a| toml::Value::Float((a * 1e4).round() / 1e4)).collect();
        task.insert("contacts".into(), toml::Value::Array(rounded));
        let src = toml::to_string(&doc).map_err(|e| e.to_string())?;
        scenario::parse_with_seed(self.file, &src, Some(seed)).map_err(|e| e.to_string())
    }

    /// One run's RMS position error, or `None` when it lost a contact or did not end.
    fn run(&self, angles: &[f64], seed: u64) -> Option<f64> {
        let sc = self.scenario(angles, seed).ok()?;
        let keys = Keys::new("closed-loop").ok()?;
        let summary_key = keys.summary();
        let mut summary = None;
        let ran = crate::harness::Harness::new(&sc, keys).run(&mut |k, b| {
            if k == summary_key {
                summary = protocol::decode::<protocol::RunSummary>(b).ok();
            }
            Ok(())
        });
        let s = summary.filter(|_| ran.is_ok())?;
        let m = &s.metrics;
        (s.success && m.contact_losses == Some(0)).then_some(m.tracking_rms_m).flatten()
    }

    /// Θ's cost over the seeds. A run that panics is a failed run, not the search's end.
    fn score(&self, angles: &[f64]) -> Scored {
        let (mut sum, mut failed) = (0.0, 0);
        for &seed in self.seeds {
            let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.run(angles, seed)));
            match ran.ok().flatten() {
                Some(rms) => sum += rms,
                None => {
                    sum += 1.0;
                    failed += 1;
                }
            }
        }
        Scored { angles: angles.to_vec(), cost: sum / self.seeds.len().max(1) as f64, failed }
    }

    /// Scores every candidate, `threads` at a time, each placement once (a cache keyed
    /// by Θ to 1e-4 rad); returns them in order.
    fn score_all(&self, cands: &[Vec<f64>], cache: &mut HashMap<Vec<i64>, Scored>) -> Vec<Scored> {
        let key = |a: &[f64]| a.iter().map(|x| (x * 1e4).round() as i64).collect::<Vec<_>>();
        let todo: Vec<&Vec<f64>> = {
            let mut seen = std::collections::HashSet::new();
            cands.iter().filter(|c| !cache.contains_key(&key(c)) && seen.insert(key(c))).collect()
        };
        let threads = self.threads.max(1);
        let chunk = todo.len().div_ceil(threads).max(1);
        let done: Vec<Scored> = std::thread::scope(|s| {
            let handles: Vec<_> = todo
                .chunks(chunk)
                .map(|part| s.spawn(move || part.iter().map(|c| self.score(c)).collect::<Vec<_>>()))
                .collect();
            handles.into_iter().flat_map(|h| h.join().expect("a closed-loop worker panicked outside a run")).collect()
        });
        for d in done {
            cache.insert(key(&d.angles), d);
        }
        cands.iter().map(|c| cache[&key(c)].clone()).collect()
    }

    /// The pattern search: from each start, poll every angle ± the step (in parallel),
    /// move to the best improvement, else halve the step, from `step` down to `min_step`
    /// (rad). Θ stays decreasing (relabelled when a robot crosses θ = 0) and
    /// `admissible` (the robots fit: the model's clearance and spacing).
    pub fn search(
        &self,
        starts: &[Vec<f64>],
        step: f64,
        min_step: f64,
        admissible: &dyn Fn(&[f64]) -> bool,
    ) -> Option<Outcome> {
        let mut cache = HashMap::new();
        let starts: Vec<Option<Vec<f64>>> =
            starts.iter().map(|s| Some(normalised(s)).filter(|s| admissible(s))).collect();
        let kept: Vec<Vec<f64>> = starts.iter().flatten().cloned().collect();
        let mut scored = self.score_all(&kept, &mut cache).into_iter();
        let starts: Vec<Option<Scored>> = starts.iter().map(|s| s.as_ref().and_then(|_| scored.next())).collect();
        let mut best: Option<Scored> = None;
        for start in starts.iter().flatten() {
            let mut here = start.clone();
            let mut h = step;
            while h >= min_step {
                let polls: Vec<Vec<f64>> = (0..here.angles.len())
                    .flat_map(|i| [h, -h].map(|d| (i, d)))
                    .map(|(i, d)| {
                        let mut a = here.angles.clone();
                        a[i] += d;
                        normalised(&a)
                    })
                    .filter(|a| admissible(a))
                    .collect();
                let better = self
                    .score_all(&polls, &mut cache)
                    .into_iter()
                    .filter(|c| c.cost < here.cost)
                    .min_by(|a, b| a.cost.total_cmp(&b.cost));
                match better {
                    Some(c) => here = c,
                    None => h /= 2.0,
                }
            }
            if best.as_ref().is_none_or(|b| here.cost < b.cost) {
                best = Some(here);
            }
        }
        let runs = cache.len() * self.seeds.len();
        best.map(|best| Outcome { best, starts, runs })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCENARIO: &str = include_str!("../scenarios/thesis/ch3-poly-2-guess.toml");

    #[test]
    fn a_placement_is_scored_by_the_runs_it_gives() {
        let cl = ClosedLoop::new(SCENARIO, "ch3-poly-2-guess.toml", &[101], 1).unwrap();
        // The scenario as written and the same contacts through the search's rewrite: the
        // same resolved scenario, seed included, so the same run.
        let own = protocol::scenario::parse_with_seed("ch3-poly-2-guess.toml", SCENARIO, Some(101)).unwrap();
        let protocol::scenario::TaskSpec::Team(t) = &own.task else { panic!("a team task") };
        assert_eq!(own, cl.scenario(&t.contacts, 101).unwrap());
        assert_ne!(own, cl.scenario(&t.contacts, 102).unwrap(), "the seed is the search's");
        let guess = cl.score(&t.contacts);
        assert_eq!(guess.failed, 0);
        assert!(guess.cost > 0.001 && guess.cost < 0.1, "{guess:?}");
        // Both robots on the object's far side: they cannot push it along its path.
        let wrong = cl.score(&[1.2, 0.6]);
        assert!(wrong.cost > 5.0 * guess.cost, "{wrong:?} against {guess:?}");
        // Overlapping robots are refused by the loader: a failed run, not a panic.
        assert_eq!(cl.score(&[5.5, 5.5]).failed, 1);
    }

    #[test]
    fn the_search_descends_from_its_admissible_starts() {
        let cl = ClosedLoop::new(SCENARIO, "ch3-poly-2-guess.toml", &[101], 2).unwrap();
        // Robots more than a radian apart only, so the second start is refused.
        let apart = |a: &[f64]| (a[0] - a[1]).abs() > 1.0;
        let (guess, close) = (vec![5.4978, 3.927], vec![5.0, 4.5]);
        let out = cl.search(&[guess.clone(), close], 0.2, 0.1, &apart).expect("the guess is admissible");
        let start = out.starts[0].clone().expect("the guess is a start");
        assert!(out.starts[1].is_none(), "{:?}", out.starts[1]);
        assert_eq!(start.angles, guess);
        // The polynomial's valley is near θ₁ 5.9 rad, three times better than the guess
        // (scripts/ch3_plant_grid.py): steps of 0.2 rad reach it.
        assert!(out.best.cost < 0.5 * start.cost, "{:?} from {start:?}", out.best);
        assert!(apart(&out.best.angles) && out.best.angles[0] > out.best.angles[1]);
        assert!(out.runs >= 5, "{} runs", out.runs);
    }
}
