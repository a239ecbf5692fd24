//! Watching a run on the bus, whoever started it: every message into the recorder,
//! progress on the console, and the run's end, that is the summary with the simulator's
//! report, or the coordinator or the simulator gone (a failed run within
//! [`LOSS_GRACE`]), or no result within the wall-clock bound. `pushswarm run` adds the
//! roles it started ([`Event::RoleEnded`]); `pushswarm record` watches a run started
//! elsewhere.

use super::{other, LaunchError};
use crate::recorder::Recorder;
use indicatif::{ProgressBar, ProgressStyle};
use protocol::keys::Keys;
use protocol::Scenario;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// What the watch loop hears.
pub(super) enum Event {
    /// A message, and whether it is authentic ([`crate::bus::authentic`]).
    Sample(String, Vec<u8>, bool),
    Alive(String, crate::bus::Token),
    /// A role this process started ended.
    RoleEnded(String, Result<(), String>),
    /// The user stopped the watch (Ctrl-C).
    Stop,
}

/// How long a watch waits for a summary after the coordinator or the simulator went
/// (at a normal end the summary is already on its way).
pub(super) const LOSS_GRACE: Duration = Duration::from_secs(3);

/// What the watch refused: messages without the run's tag, by key kind, and liveliness
/// tokens no role of the run declares (another id, a role the run does not have, or a
/// Delete the router refuted).
#[derive(Debug, Default, Clone)]
pub(super) struct Forgeries {
    pub messages: std::collections::BTreeMap<String, u64>,
    pub tokens: std::collections::BTreeMap<String, u64>,
}

impl Forgeries {
    fn note(map: &mut std::collections::BTreeMap<String, u64>, what: String) {
        let n = map.entry(what.clone()).or_default();
        *n += 1;
        if *n == 1 {
            tracing::warn!("refused a forged {what} (counted in the run's verdict)");
        }
    }

    /// The verdict's words, if anything was refused.
    pub fn verdict(&self) -> Option<String> {
        let list = |m: &std::collections::BTreeMap<String, u64>| {
            m.iter().map(|(k, n)| format!("{k} {n}")).collect::<Vec<_>>().join(", ")
        };
        let (m, t): (u64, u64) = (self.messages.values().sum(), self.tokens.values().sum());
        match (m, t) {
            (0, 0) => None,
            (m, 0) => Some(format!("{m} forged messages refused ({})", list(&self.messages))),
            (0, t) => Some(format!("{t} forged liveliness tokens refused ({})", list(&self.tokens))),
            (m, t) => Some(format!(
                "{m} forged messages ({}) and {t} forged liveliness tokens ({}) refused",
                list(&self.messages),
                list(&self.tokens)
            )),
        }
    }
}

/// A message for the console: above the progress bar, or on stderr when there is none
/// (not a terminal), so that a lost agent is reported in any console.
pub(super) fn say(bar: &ProgressBar, msg: String) {
    if bar.is_hidden() {
        eprintln!("{msg}");
    } else {
        bar.println(msg);
    }
}

/// Where a run stands, as the watch has seen it.
#[derive(Default)]
pub(super) struct Watch {
    pub forged: Forgeries,
    pub first_frame: Option<Instant>,
    pub summary_at: Option<Instant>,
    /// The coordinator or the simulator went, why, and when.
    pub lost: Option<(String, Instant)>,
    /// Every role this process started has ended.
    pub all_ended_at: Option<Instant>,
    /// The user stopped the run (its roles are told to stop) and until when the watch
    /// waits for the coordinator's summary so far.
    pub stopped_until: Option<Instant>,
}

impl Watch {
    /// When to stop waiting for the next event.
    fn wait_until(&self, deadline: Instant) -> Instant {
        if let (None, Some(t)) = (self.summary_at, self.stopped_until) {
            return t;
        }
        match (self.summary_at, self.all_ended_at, &self.lost) {
            (None, _, Some((_, t))) => *t + LOSS_GRACE,
            // After the summary, wait for the simulator's report (its timing and the true
            // final poses): it follows at once, but a loaded machine (a test suite, a
            // campaign) can hold it for seconds; once every role has ended, briefly.
            (Some(t), None, _) => t + Duration::from_secs(30),
            (Some(t), Some(e), _) => (t + Duration::from_secs(30)).min(e + Duration::from_secs(2)),
            // Every role has ended: the summary they published may still be in flight
            // (under load it can arrive after the roles' ends).
            (None, Some(t), None) => t + Duration::from_secs(5),
            (None, None, None) => deadline,
        }
    }
}

/// The console's progress bar for a run of `sc` (hidden when `show` is off), in the
/// task's terms: a swarm run counts targets reached, a goto run robots at their goals;
/// a push, team or track run shows its phase and figures alone.
pub(super) fn progress_bar(show: bool, sc: &Scenario) -> Result<ProgressBar, LaunchError> {
    use protocol::scenario::TaskSpec;
    let (len, template) = match &sc.task {
        TaskSpec::Swarm { targets, .. } => (targets.len() as u64, "{spinner} [{bar:20}] {pos}/{len} targets  {msg}"),
        TaskSpec::Goto { .. } => (sc.robots.len() as u64, "{spinner} [{bar:20}] {pos}/{len} at goal  {msg}"),
        _ => (0, "{spinner} {msg}"),
    };
    let bar = if show { ProgressBar::new(len) } else { ProgressBar::hidden() };
    bar.set_style(ProgressStyle::with_template(template).map_err(other("progress"))?.progress_chars("=> "));
    Ok(bar)
}

/// Every 10th frame: the bar's position and message from what `recorder` has seen
/// (`first`: when the run's first frame came, for the speed).
pub(super) fn show_progress(bar: &ProgressBar, recorder: &Recorder, first: Instant) {
    if !recorder.frames.is_multiple_of(10) || bar.is_hidden() {
        return;
    }
    let t = recorder.last_frame_time_s;
    let speed = t / first.elapsed().as_secs_f64().max(1e-6);
    let object = |id: u32| recorder.trajectories.objects.get(id as usize).and_then(|o| o.last().copied());
    let task = match &recorder.last_task {
        Some(protocol::TaskKind::Swarm { object: id, targets, active, .. }) => {
            bar.set_position(*active as u64);
            match (object(*id), targets.get(*active)) {
                (Some(o), Some(g)) => {
                    format!("object {:.2} m from target {}, ", (o[0] - g[0]).hypot(o[1] - g[1]), active + 1)
                }
                _ => String::new(),
            }
        }
        Some(protocol::TaskKind::Push { robot, object: id, target, .. }) => {
            let phase = recorder.states.get(*robot as usize).copied().flatten();
            let phase = phase.map_or("starting".to_string(), |p| format!("{p:?}").to_lowercase());
            let error = object(*id).map_or(String::new(), |o| {
                let (d, a) = mechanics::kinematics::pose_error(o, *target);
                format!(", object {d:.3} m / {:.1} deg from the target", a.to_degrees())
            });
            format!("{phase}, push {}{error}, ", recorder.pushes)
        }
        Some(protocol::TaskKind::Goto { .. }) => {
            let arrived = recorder.states.iter().filter(|s| **s == Some(protocol::AgentState::Arrived)).count();
            bar.set_position(arrived as u64);
            String::new()
        }
        _ => String::new(),
    };
    bar.set_message(format!("{task}t = {t:.1} s, {speed:.1}x real time"));
    bar.tick();
}

/// Records and watches until the run ends; `role_ended` hears the ends of the roles the
/// caller started (with the time of the last frame) and may end the watch with a
/// failure.
pub(super) async fn watch(
    rx: &mut mpsc::UnboundedReceiver<Event>,
    recorder: &mut Recorder,
    keys: &Keys,
    bar: &ProgressBar,
    wall_limit: Duration,
    stop_grace: Duration,
    mut role_ended: impl FnMut(&mut Watch, f64, String, Result<(), String>) -> Result<Option<String>, LaunchError>,
) -> Result<Watched, LaunchError> {
    let deadline = Instant::now() + wall_limit;
    let mut w = Watch::default();
    let mut interrupted = false;
    let failure = loop {
        let ev = match tokio::time::timeout_at(w.wait_until(deadline).into(), rx.recv()).await {
            Ok(Some(ev)) => ev,
            Ok(None) => break None,
            Err(_) => {
                break match (&w.summary_at, &w.lost, &w.all_ended_at) {
                    (Some(_), _, _) => None,
                    _ if interrupted => {
                        Some(format!("interrupted by the user at t = {:.2} s", recorder.last_frame_time_s))
                    }
                    (None, Some((why, _)), _) => Some(why.clone()),
                    (None, None, Some(_)) => Some("every role ended without a summary".into()),
                    (None, None, None) => Some(format!("no result within {wall_limit:?}")),
                }
            }
        };
        match ev {
            Event::Sample(k, _, false) => {
                let kind = k.strip_prefix(keys.root()).unwrap_or(&k).trim_start_matches('/').to_string();
                Forgeries::note(&mut w.forged.messages, kind);
            }
            Event::Sample(k, b, true) => {
                let frames = recorder.frames;
                recorder.record(&k, &b).map_err(other("recording"))?;
                if recorder.frames != frames {
                    let first = *w.first_frame.get_or_insert_with(Instant::now);
                    show_progress(bar, recorder, first);
                }
                if recorder.summary.is_some() && w.summary_at.is_none() {
                    w.summary_at = Some(Instant::now());
                }
                if w.summary_at.is_some() && recorder.stats.is_some() {
                    break None;
                }
            }
            Event::Alive(k, token) => {
                let t = recorder.last_frame_time_s;
                let running = w.first_frame.is_some() && w.summary_at.is_none();
                let robots = recorder.robots();
                let ours = match keys.parse_alive(&k) {
                    Some(("coordinator" | "simulator", "0")) => true,
                    Some(("agent", id)) => id.parse::<usize>().is_ok_and(|i| i < robots && i.to_string() == id),
                    _ => false,
                };
                let what = k.strip_prefix(keys.root()).unwrap_or(&k).trim_start_matches('/').to_string();
                if !ours || token == crate::bus::Token::Refuted {
                    Forgeries::note(&mut w.forged.tokens, what);
                    continue;
                }
                let up = token == crate::bus::Token::Up;
                match keys.parse_alive(&k) {
                    Some((role @ ("coordinator" | "simulator"), _)) if !up && running && w.lost.is_none() => {
                        w.lost = Some((format!("{role} lost at t = {t:.2} s"), Instant::now()));
                    }
                    Some(("agent", id)) if running => {
                        say(bar, format!("agent {id} {} at t = {t:.2} s", if up { "up" } else { "lost" }));
                    }
                    _ => {}
                }
            }
            Event::RoleEnded(name, r) => {
                if let Some(f) = role_ended(&mut w, recorder.last_frame_time_s, name, r)? {
                    break Some(f);
                }
            }
            // Stopped by the user: the roles were told to stop, and the coordinator's
            // summary so far (its targets and metrics) is worth a moment's wait.
            Event::Stop if w.summary_at.is_none() && !interrupted => {
                interrupted = true;
                if stop_grace.is_zero() {
                    break Some(format!("interrupted by the user at t = {:.2} s", recorder.last_frame_time_s));
                }
                w.stopped_until = Some(Instant::now() + stop_grace);
            }
            Event::Stop if w.summary_at.is_none() => {}
            Event::Stop => break None,
        }
    };
    bar.finish_and_clear();
    let wall_s = match (w.first_frame, w.summary_at) {
        (Some(a), Some(b)) => (b - a).as_secs_f64(),
        (Some(a), None) => a.elapsed().as_secs_f64(),
        _ => 0.0,
    };
    Ok(Watched { failure, wall_s, interrupted, forged: w.forged })
}

/// How a watch ended.
pub(super) struct Watched {
    /// Why the run failed, if it did.
    pub failure: Option<String>,
    /// From the first frame to the summary, s.
    pub wall_s: f64,
    /// Stopped by the user ([`Event::Stop`]) before the summary.
    pub interrupted: bool,
    /// What was refused as forged.
    pub forged: Forgeries,
}
