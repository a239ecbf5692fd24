//! The track task (thesis §2.3.4): judged from the frames against the same reference the
//! robot's controller follows. The run ends when the reference has ended and the robot
//! has had 2 s to settle (or at the time limit); it succeeds when the robot ends within
//! the task's tolerance of the path's end. Reported: the robot's tracking errors and its
//! wheels' slip (RMS and max) from the reference's start on, and the NMPC's solve times.

use crate::{Coordinator, CoordinatorStep};
use control::reference::Trajectory;
use mechanics::kinematics::wrap_angle;
use protocol::scenario::{TaskSpec, TrackSpec};
use protocol::{Metrics, WorldFrame};

/// Time the robot has after the reference's end to reach it, s.
pub const SETTLE_S: f64 = 2.0;

/// The reference of a track task from the robot's start pose, sampled every `dt` (the
/// agent's controller and the coordinator's judge build the same one).
pub fn reference(t: &TrackSpec, start: [f64; 3], dt: f64) -> Trajectory {
    Trajectory::along(&t.polyline(start), t.speed_m_s, t.accel_m_s2, dt, false)
}

/// Where a track task's path starts: the task's `start`, or its robot's start pose.
pub fn path_start(t: &TrackSpec, sc: &protocol::Scenario) -> [f64; 3] {
    t.start.unwrap_or_else(|| sc.robots.get(t.robot as usize).map_or([0.0; 3], |r| r.pose))
}

/// RMS and max of a series of magnitudes, kept as running sums.
#[derive(Debug, Clone, Copy, Default)]
struct Spread {
    n: u64,
    sum2: f64,
    max: f64,
    last: f64,
}

impl Spread {
    fn push(&mut self, v: f64) {
        self.n += 1;
        self.sum2 += v * v;
        self.max = self.max.max(v);
        self.last = v;
    }
    fn rms(&self) -> Option<f64> {
        (self.n > 0).then(|| (self.sum2 / self.n as f64).sqrt())
    }
    fn max(&self) -> Option<f64> {
        (self.n > 0).then_some(self.max)
    }
    fn last(&self) -> Option<f64> {
        (self.n > 0).then_some(self.last)
    }
}

/// What the tracked ticks gave so far.
#[derive(Debug, Clone, Default)]
pub(crate) struct TrackWatch {
    reference: Option<Trajectory>,
    /// The robot's position and heading errors.
    position: Spread,
    heading: Spread,
    /// Its wheels' longitudinal and lateral slip (two samples a tick).
    slip_long: Spread,
    slip_lat: Spread,
    /// The pushed object: its lateral offset in the robot's frame at the start, the
    /// change of it (thesis Fig. 2.21) and its distance across its reference (the
    /// robot's, moved by that offset).
    object_offset0: Option<[f64; 2]>,
    object_lateral: Spread,
    object_path: Spread,
}

/// `o` in the frame of a robot at `r`.
fn in_frame(r: &protocol::Pose2, o: &protocol::Pose2) -> [f64; 2] {
    let (s, c) = r.theta.sin_cos();
    let (dx, dy) = (o.x - r.x, o.y - r.y);
    [c * dx + s * dy, -s * dx + c * dy]
}

impl Coordinator {
    pub(crate) fn track_spec(&self) -> &TrackSpec {
        match &self.sc.task {
            TaskSpec::Track(t) => t,
            _ => unreachable!("track scenario"),
        }
    }

    /// The path's start: the task's, or the robot's start pose.
    pub(crate) fn track_start(&self) -> [f64; 3] {
        path_start(self.track_spec(), &self.sc)
    }

    pub(crate) fn step_track(&mut self, frame: &WorldFrame, out_of_time: bool) -> CoordinatorStep {
        let t = self.track_spec().clone();
        let start = self.track_start();
        let dt = self.sc.time.tick_s;
        let w = self.track.get_or_insert_with(TrackWatch::default);
        let reference = w.reference.get_or_insert_with(|| reference(&t, start, dt)).clone();
        let me = frame.robot(t.robot);
        let tau = frame.time_s - t.start_s;
        if let (Some(r), true) = (me, tau >= 0.0) {
            let d = reference.at(tau);
            w.position.push((r.pose.x - d.x).hypot(r.pose.y - d.y));
            w.heading.push(wrap_angle(r.pose.theta - d.theta).abs());
            if let Some(s) = &r.wheels {
                for k in 0..2 {
                    w.slip_long.push(s.longitudinal[k].abs());
                    w.slip_lat.push(s.lateral[k].abs());
                }
            }
        }
        if let (Some(oid), Some(r)) = (t.object, me) {
            if let Some(o) = frame.objects.iter().find(|o| o.id == oid) {
                let rel = in_frame(&r.pose, &o.pose);
                let off0 = *w.object_offset0.get_or_insert(rel);
                if tau >= 0.0 {
                    // Across its reference: the robot's, moved by the start's offset.
                    let d = reference.at(tau);
                    let (s, c) = d.theta.sin_cos();
                    let want = [d.x + c * off0[0] - s * off0[1], d.y + s * off0[0] + c * off0[1]];
                    let e = (-s * (o.pose.x - want[0]) + c * (o.pose.y - want[1])).abs();
                    w.object_lateral.push((rel[1] - off0[1]).abs());
                    w.object_path.push(e);
                }
            }
        }
        let lost = !self.in_service(t.robot, frame.time_s);
        let over = tau >= reference.duration() + SETTLE_S;
        if !(over || lost || out_of_time) {
            let kind = self.current.clone();
            return self.advance(frame, kind, None);
        }
        let end = reference.end();
        let final_err = me.map_or(f64::INFINITY, |r| (r.pose.x - end.x).hypot(r.pose.y - end.y));
        let within = final_err <= t.tolerance_m;
        let success = over && within && !lost;
        if success {
            self.reached[0] = Some(frame.time_s);
        }
        let reason = if lost {
            format!("robot {}, the tracking robot, lost at t = {:.2} s", t.robot, frame.time_s)
        } else if !over {
            format!("time limit {} s", self.sc.time.limit_s)
        } else if within {
            "trajectory tracked to its end".to_string()
        } else {
            format!("the robot ended {final_err:.3} m from the path's end (tolerance {} m)", t.tolerance_m)
        };
        let w = self.track.clone().unwrap_or_default();
        let metrics = Metrics {
            final_position_error_m: Some(final_err),
            total_time_s: Some(frame.time_s),
            tracking_rms_m: w.position.rms(),
            tracking_max_m: w.position.max(),
            tracking_rms_rad: w.heading.rms(),
            tracking_max_rad: w.heading.max(),
            slip_longitudinal_rms_m_s: w.slip_long.rms(),
            slip_longitudinal_max_m_s: w.slip_long.max(),
            slip_lateral_rms_m_s: w.slip_lat.rms(),
            slip_lateral_max_m_s: w.slip_lat.max(),
            object_lateral_rms_m: w.object_lateral.rms(),
            object_lateral_max_m: w.object_lateral.max(),
            object_path_rms_m: w.object_path.rms(),
            object_final_path_error_m: w.object_path.last(),
            report: self.report.clone(),
            ..Metrics::default()
        };
        let summary = self.summarize(frame, success, reason, metrics);
        self.end(frame, summary)
    }
}
