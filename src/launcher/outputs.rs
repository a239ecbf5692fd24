//! A run's outputs, whatever carried it: `run.mcap` closed, `summary.json` completed with
//! the launcher's figures and the plant's true final poses, `trajectories.svg` (and
//! `forces.svg` for a team run), and the console's closing table.

use super::{other, LaunchError, Ran, RunOutcome};
use protocol::{RunSummary, Scenario, SimStats};
use std::path::Path;

/// Closes the recording and writes the outputs of a run that ended.
pub(super) fn write(sc: &Scenario, run: &str, out: &Path, mut ran: Ran) -> Result<RunOutcome, LaunchError> {
    let (frames, last_t) = (ran.recorder.frames, ran.recorder.last_frame_time_s);
    let reached = std::mem::take(&mut ran.recorder.reached);
    let (trajectories, summary, stats) = ran.recorder.finish().map_err(other("finishing run.mcap"))?;
    // Lost (and not stopped by the user): without the coordinator's word, or with its
    // word that a role it needs went (its targets and metrics of that moment): exit 3.
    let aborted = !ran.interrupted && summary.as_ref().is_none_or(|s| s.aborted);
    let mut summary = match (summary, ran.failure) {
        // The coordinator's word on the task stands; a role that failed after it is
        // only logged.
        (Some(s), None) => s,
        (Some(s), Some(f)) if s.success => {
            tracing::warn!("run {run}: {f} (after the summary)");
            s
        }
        (Some(mut s), Some(f)) => {
            s.reason = format!("{}; {f}", s.reason);
            s
        }
        (None, f) => {
            let why = f.unwrap_or_else(|| "no summary".into());
            eprintln!("run {run} failed: {why}");
            failed_summary(sc, run, why, frames, last_t, reached)
        }
    };
    if let Some(v) = ran.forged.verdict() {
        eprintln!("run {run}: {v}");
        summary.reason = format!("{}; {v}", summary.reason);
    }
    summary.wall_time_s = ran.wall_s;
    if ran.interrupted && !summary.success {
        // The coordinator's summary so far (its targets and metrics), or the launcher's.
        summary.reason = format!("interrupted by the user at t = {:.2} s", summary.sim_time_s);
    }
    summary.interrupted = ran.interrupted;
    summary.processes = ran.processes;
    if let Some(s) = &stats {
        // A lab's bridge stopped robots for a low battery: the verdict names them.
        for b in &s.battery_low {
            summary.reason = format!(
                "{}; robot {} stopped: battery {:.2} V below {:.2} V",
                summary.reason, b.robot, b.battery_v, b.threshold_v
            );
        }
        summary.metrics.simulator = Some(s.clone());
        true_push_errors(sc, s, &mut summary);
    }
    let json = serde_json::to_string_pretty(&summary).map_err(other("summary"))?;
    std::fs::write(out.join("summary.json"), json).map_err(other("cannot write summary.json"))?;
    crate::plot::trajectories_svg(&out.join("trajectories.svg"), sc, &trajectories).map_err(other("plot"))?;
    if !trajectories.track.is_empty() {
        crate::plot::track_svgs(out, sc, &trajectories).map_err(other("plot"))?;
    }
    if !trajectories.contact_forces.is_empty() {
        crate::plot::forces_svg(&out.join("forces.svg"), sc, &trajectories).map_err(other("plot"))?;
    }
    Ok(RunOutcome { summary, out_dir: out.to_path_buf(), stats, aborted })
}

/// The summary the launcher writes when the coordinator wrote none (it was lost, or the
/// run could not start): failed, with the reason, how far the run got and the targets
/// its recording saw reached.
fn failed_summary(
    sc: &Scenario,
    run: &str,
    reason: String,
    frames: u64,
    last_t: f64,
    reached: Vec<Option<f64>>,
) -> RunSummary {
    RunSummary {
        interrupted: false,
        run: run.to_string(),
        scenario: sc.name.clone(),
        seed: sc.seed,
        success: false,
        reason,
        sim_time_s: last_t,
        wall_time_s: 0.0,
        ticks: frames.saturating_sub(1),
        robots: sc.robots.len() as u32,
        processes: None,
        aborted: true,
        targets: coordinator::target_names(sc)
            .into_iter()
            .zip(reached)
            .map(|(name, reached_at_s)| protocol::TargetResult { name, reached_at_s })
            .collect(),
        metrics: Default::default(),
        agent_events: Vec::new(),
        rejected_by_reason: Default::default(),
    }
}

/// A push task's final errors from the plant's true object pose, the coordinator's (from
/// the noisy motion capture, one frame) kept as `measured_final_*`.
fn true_push_errors(sc: &Scenario, stats: &SimStats, summary: &mut RunSummary) {
    let protocol::scenario::TaskSpec::Push { object, target, .. } = &sc.task else { return };
    let Some(o) = stats.final_objects.get(*object as usize) else { return };
    let m = &mut summary.metrics;
    m.measured_final_position_error_m = m.final_position_error_m.take();
    m.measured_final_orientation_error_rad = m.final_orientation_error_rad.take();
    let (pos, rot) = mechanics::kinematics::pose_error([o.x, o.y, o.theta], *target);
    m.final_position_error_m = Some(pos);
    m.final_orientation_error_rad = Some(rot);
}

/// The console's closing table.
pub fn table(o: &RunOutcome) -> String {
    let s = &o.summary;
    let mut t = String::new();
    let row = |t: &mut String, k: &str, v: String| t.push_str(&format!("  {k:<12} {v}\n"));
    row(&mut t, "scenario", format!("{} (seed {})", s.scenario, s.seed));
    let result = match (s.interrupted, s.success) {
        (true, _) => "INTERRUPTED",
        (false, true) => "SUCCESS",
        (false, false) => "FAILURE",
    };
    row(&mut t, "result", format!("{result} ({})", s.reason));
    let reached = s.targets.iter().filter(|t| t.reached_at_s.is_some()).count();
    row(&mut t, "targets", format!("{reached}/{} reached", s.targets.len()));
    row(&mut t, "time", format!("{:.2} s simulated in {:.2} s wall, {} ticks", s.sim_time_s, s.wall_time_s, s.ticks));
    let processes = s.processes.map_or("an unknown number of".to_string(), |p| p.to_string());
    row(&mut t, "robots", format!("{} in {processes} OS processes", s.robots));
    if let Some(st) = &o.stats {
        row(&mut t, "speed", format!("{:.0} ticks/s, {:.1}x real time", st.ticks_per_s, st.real_time_factor));
    }
    // Lockstep only: in real time nothing waits for every command of a tick.
    if let Some(st) = o.stats.as_ref().filter(|st| st.round_trip_p99_ms > 0.0) {
        row(
            &mut t,
            "round trip",
            format!(
                "median {:.2} ms, p99 {:.2} ms (frame -> every command)",
                st.round_trip_median_ms, st.round_trip_p99_ms
            ),
        );
    }
    if let Some(e) = s.metrics.final_position_error_max_m {
        row(&mut t, "final error", format!("max {:.4} m", e));
    }
    row(&mut t, "outputs", format!("{}/{{summary.json, run.mcap, trajectories.svg}}", o.out_dir.display()));
    t
}
