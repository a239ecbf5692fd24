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

/// Running sums over the tracked ticks.
#[derive(Debug, Clone, Default)]
pub(crate) struct TrackWatch {
    reference: Option<Trajectory>,
    ticks: u64,
    pos2: f64,
    pos_max: f64,
    rot2: f64,
    rot_max: f64,
    /// Wheel slip samples (two wheels per tick) and their sums.
    slips: u64,
    long2: f64,
    long_max: f64,
    lat2: f64,
    lat_max: f64,
    /// The pushed object: its lateral offset in the robot's frame at the start, and the
    /// sums of its change (thesis Fig. 2.21) and of its distance across its reference (the
    /// robot's, moved by that offset).
    object_offset0: Option<[f64; 2]>,
    obj_ticks: u64,
    obj_lat2: f64,
    obj_lat_max: f64,
    obj_err2: f64,
    obj_err_last: f64,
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
            let e = (r.pose.x - d.x).hypot(r.pose.y - d.y);
            let h = wrap_angle(r.pose.theta - d.theta).abs();
            w.ticks += 1;
            w.pos2 += e * e;
            w.pos_max = w.pos_max.max(e);
            w.rot2 += h * h;
            w.rot_max = w.rot_max.max(h);
            if let Some(s) = &r.wheels {
                for k in 0..2 {
                    let (l, a) = (s.longitudinal[k].abs(), s.lateral[k].abs());
                    w.slips += 1;
                    w.long2 += l * l;
                    w.long_max = w.long_max.max(l);
                    w.lat2 += a * a;
                    w.lat_max = w.lat_max.max(a);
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
                    let lat = (rel[1] - off0[1]).abs();
                    w.obj_ticks += 1;
                    w.obj_lat2 += lat * lat;
                    w.obj_lat_max = w.obj_lat_max.max(lat);
                    w.obj_err2 += e * e;
                    w.obj_err_last = e;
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
        let rms = |s: f64, n: u64| (n > 0).then(|| (s / n as f64).sqrt());
        let metrics = Metrics {
            final_position_error_m: Some(final_err),
            total_time_s: Some(frame.time_s),
            tracking_rms_m: rms(w.pos2, w.ticks),
            tracking_max_m: (w.ticks > 0).then_some(w.pos_max),
            tracking_rms_rad: rms(w.rot2, w.ticks),
            tracking_max_rad: (w.ticks > 0).then_some(w.rot_max),
            slip_longitudinal_rms_m_s: rms(w.long2, w.slips),
            slip_longitudinal_max_m_s: (w.slips > 0).then_some(w.long_max),
            slip_lateral_rms_m_s: rms(w.lat2, w.slips),
            slip_lateral_max_m_s: (w.slips > 0).then_some(w.lat_max),
            object_lateral_rms_m: rms(w.obj_lat2, w.obj_ticks),
            object_lateral_max_m: (w.obj_ticks > 0).then_some(w.obj_lat_max),
            object_path_rms_m: rms(w.obj_err2, w.obj_ticks),
            object_final_path_error_m: (w.obj_ticks > 0).then_some(w.obj_err_last),
            report: self.report.clone(),
            ..Metrics::default()
        };
        let summary = self.summarize(frame, success, reason, metrics);
        self.end(frame, summary)
    }
}
