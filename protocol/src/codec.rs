//! JSON codec. Decoding rejects malformed input and non-finite numbers with a reason;
//! [`RejectCounter`] ([`crate::reject`]) counts and logs rejections so no bad message
//! panics a process.

use crate::messages::*;
use crate::reports::SimStats;
use crate::summary::RunSummary;
use serde::{de::DeserializeOwned, Serialize};

pub use crate::reject::{Reject, RejectCounter, Rejections};

/// Why a payload was rejected.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DecodeError {
    #[error("malformed JSON: {0}")]
    Malformed(String),
    #[error("invalid field: {0}")]
    Invalid(String),
}

/// Semantic checks beyond the JSON shape: every number finite, ranges sane.
pub trait Validate {
    fn validate(&self) -> Result<(), String>;
}

/// Encodes a message as JSON bytes.
pub fn encode<T: Serialize>(msg: &T) -> Vec<u8> {
    // Serialising plain structs of numbers and strings cannot fail.
    serde_json::to_vec(msg).expect("message types serialise infallibly")
}

/// Decodes and validates a message.
pub fn decode<T: DeserializeOwned + Validate>(bytes: &[u8]) -> Result<T, DecodeError> {
    let msg: T = serde_json::from_slice(bytes).map_err(|e| DecodeError::Malformed(e.to_string()))?;
    msg.validate().map_err(DecodeError::Invalid)?;
    Ok(msg)
}

pub(crate) fn finite(field: &str, v: f64) -> Result<(), String> {
    finite_at(v, || field.to_string())
}

/// Like [`finite`] for a field whose name is built only if it is needed: the frames are
/// validated by every agent every tick, and their names are per robot.
fn finite_at(v: f64, field: impl FnOnce() -> String) -> Result<(), String> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(format!("{} is not finite ({v})", field()))
    }
}

fn pose(field: &dyn Fn() -> String, p: &Pose2) -> Result<(), String> {
    [("x", p.x), ("y", p.y), ("theta", p.theta)]
        .into_iter()
        .try_for_each(|(k, v)| finite_at(v, || format!("{}.{k}", field())))
}

fn twist(field: &dyn Fn() -> String, t: &Twist2) -> Result<(), String> {
    [("vx", t.vx), ("vy", t.vy), ("omega", t.omega)]
        .into_iter()
        .try_for_each(|(k, v)| finite_at(v, || format!("{}.{k}", field())))
}

fn time(t: f64) -> Result<(), String> {
    finite("time_s", t)?;
    if t < 0.0 {
        return Err(format!("time_s is negative ({t})"));
    }
    Ok(())
}

fn beacon(field: &dyn Fn() -> String, b: &Beacon) -> Result<(), String> {
    b.mean.iter().chain(b.covering.iter().flatten()).try_for_each(|v| finite_at(*v, field))
}

impl Validate for WorldFrame {
    fn validate(&self) -> Result<(), String> {
        time(self.time_s)?;
        for (i, r) in self.robots.iter().enumerate() {
            pose(&|| format!("robots[{i}].pose"), &r.pose)?;
            if let Some(b) = &r.beacon {
                beacon(&|| format!("robots[{i}].beacon"), b)?;
            }
            twist(&|| format!("robots[{i}].twist"), &r.twist)?;
            if r.failure.as_ref().is_some_and(|f| f.len() > MAX_REASON_BYTES) {
                return Err(format!("robots[{i}].failure is longer than {MAX_REASON_BYTES} bytes"));
            }
            if let Some(w) = &r.wheels {
                if !w.longitudinal.iter().chain(&w.lateral).all(|v| v.is_finite()) {
                    return Err(format!("robots[{i}].wheels: a slip that is not finite"));
                }
            }
            if r.battery_v.is_some_and(|v| !(0.0..=10.0).contains(&v)) {
                return Err(format!("robots[{i}].battery_v: not a voltage in [0, 10] V"));
            }
        }
        for (i, c) in self.contacts.iter().enumerate() {
            if !c.force.iter().chain(&c.point).all(|v| v.is_finite() && v.abs() <= 1e6) {
                return Err(format!("contacts[{i}]: a force or point that is not finite or beyond 1e6"));
            }
        }
        for (i, o) in self.objects.iter().enumerate() {
            pose(&|| format!("objects[{i}].pose"), &o.pose)?;
            twist(&|| format!("objects[{i}].twist"), &o.twist)?;
        }
        self.density.as_ref().map_or(Ok(()), |d| density_of(self.seq, d))
    }
}

impl Validate for WheelCommand {
    fn validate(&self) -> Result<(), String> {
        time(self.time_s)?;
        finite("left_rad_s", self.left_rad_s)?;
        finite("right_rad_s", self.right_rad_s)?;
        if let Some([l, r]) = self.torque_nm {
            finite("torque_nm[0]", l)?;
            finite("torque_nm[1]", r)?;
        }
        if let Some(b) = &self.beacon {
            beacon(&|| "beacon".into(), b)?;
        }
        reason("failure", &self.failure)
    }
}

fn reason(field: &str, r: &Option<String>) -> Result<(), String> {
    match r {
        Some(r) if r.len() > MAX_REASON_BYTES => Err(format!("{field} is longer than {MAX_REASON_BYTES} bytes")),
        _ => Ok(()),
    }
}

impl Validate for Task {
    fn validate(&self) -> Result<(), String> {
        time(self.time_s)?;
        if let TaskKind::Goto { goals, tolerance_m, heading_tolerance_rad } = &self.kind {
            finite("tolerance_m", *tolerance_m)?;
            finite("heading_tolerance_rad", *heading_tolerance_rad)?;
            if *tolerance_m <= 0.0 {
                return Err("tolerance_m must be positive".into());
            }
            for (i, g) in goals.iter().enumerate() {
                finite_at(g.x, || format!("goals[{i}].x"))?;
                finite_at(g.y, || format!("goals[{i}].y"))?;
                if let Some(t) = g.theta {
                    finite_at(t, || format!("goals[{i}].theta"))?;
                }
            }
        }
        if let TaskKind::Team { start, trajectory, start_s, contacts, .. } = &self.kind {
            start.iter().try_for_each(|v| finite("start", *v))?;
            finite("start_s", *start_s)?;
            for (f, v) in trajectory.numbers() {
                finite(f, v)?;
            }
            for c in contacts {
                c.point
                    .iter()
                    .chain(&c.normal)
                    .chain(std::iter::once(&c.angle))
                    .try_for_each(|v| finite("contacts", *v))?;
            }
        }
        if let TaskKind::Track { start, track, .. } = &self.kind {
            start.iter().try_for_each(|v| finite("start", *v))?;
            track.check()?;
            if let Some((f, v, _)) =
                track.numbers().into_iter().find(|(_, v, pos)| if *pos { *v <= 0.0 } else { *v < 0.0 })
            {
                return Err(format!("{f} is out of range ({v})"));
            }
        }
        if let TaskKind::Push { target, tolerance_m, heading_tolerance_rad, .. } = &self.kind {
            target.iter().try_for_each(|v| finite("target", *v))?;
            for (f, v) in [("tolerance_m", *tolerance_m), ("heading_tolerance_rad", *heading_tolerance_rad)] {
                finite(f, v)?;
                if v <= 0.0 {
                    return Err(format!("{f} must be positive"));
                }
            }
        }
        Ok(())
    }
}

impl Validate for Density {
    fn validate(&self) -> Result<(), String> {
        time(self.time_s)?;
        for (f, v) in [
            ("center[0]", self.center[0]),
            ("center[1]", self.center[1]),
            ("theta", self.theta),
            ("mean[0]", self.mean[0]),
            ("mean[1]", self.mean[1]),
        ] {
            finite(f, v)?;
        }
        for (f, v) in [("sigma_x", self.sigma_x), ("sigma_y", self.sigma_y)] {
            finite(f, v)?;
            if v <= 0.0 {
                return Err(format!("{f} must be positive"));
            }
        }
        Ok(())
    }
}

impl Validate for TaskState {
    fn validate(&self) -> Result<(), String> {
        self.task.validate()?;
        self.density.as_ref().map_or(Ok(()), Validate::validate)
    }
}

impl Validate for Assignment {
    fn validate(&self) -> Result<(), String> {
        time(self.time_s)?;
        let c = &self.contact;
        if c.robot != self.robot {
            return Err(format!("contact of robot {} in robot {}'s assignment", c.robot, self.robot));
        }
        c.point.iter().chain(&c.normal).chain(std::iter::once(&c.angle)).try_for_each(|v| finite("contact", *v))
    }
}

impl Validate for TickAck {
    fn validate(&self) -> Result<(), String> {
        time(self.time_s)?;
        self.density.as_ref().map_or(Ok(()), |d| density_of(self.seq, d))
    }
}

/// A density carried by the message of tick `seq`: valid, and of that tick.
fn density_of(seq: u64, d: &Density) -> Result<(), String> {
    d.validate().map_err(|e| format!("density: {e}"))?;
    match d.seq == seq {
        true => Ok(()),
        false => Err(format!("density.seq {} is not the message's tick {seq}", d.seq)),
    }
}

impl Validate for Targets {
    fn validate(&self) -> Result<(), String> {
        time(self.time_s)?;
        if self.active > self.targets.len() {
            return Err(format!("active {} > {} targets", self.active, self.targets.len()));
        }
        for (i, t) in self.targets.iter().enumerate() {
            pose(&|| format!("targets[{i}].pose"), &t.pose)?;
            finite_at(t.tolerance_m, || format!("targets[{i}].tolerance_m"))?;
        }
        Ok(())
    }
}

impl Validate for AgentStatus {
    fn validate(&self) -> Result<(), String> {
        time(self.time_s)?;
        if let Some(d) = self.goal_distance_m {
            finite("goal_distance_m", d)?;
        }
        reason("detail", &self.detail)
    }
}

impl Validate for RunSummary {
    fn validate(&self) -> Result<(), String> {
        finite("sim_time_s", self.sim_time_s)?;
        for (i, t) in self.targets.iter().enumerate() {
            if let Some(s) = t.reached_at_s {
                finite_at(s, || format!("targets[{i}].reached_at_s"))?;
            }
        }
        Ok(())
    }
}

impl Validate for SimStats {
    fn validate(&self) -> Result<(), String> {
        for (f, v) in [
            ("wall_s", self.wall_s),
            ("ticks_per_s", self.ticks_per_s),
            ("real_time_factor", self.real_time_factor),
            ("round_trip_median_ms", self.round_trip_median_ms),
            ("round_trip_p99_ms", self.round_trip_p99_ms),
            ("step_median_ms", self.step_median_ms),
        ] {
            finite(f, v)?;
        }
        Ok(())
    }
}

impl Validate for serde_json::Value {
    fn validate(&self) -> Result<(), String> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> WorldFrame {
        WorldFrame {
            contacts: Vec::new(),
            density: None,
            seq: 3,
            time_s: 0.15,
            task_version: 1,
            robots: vec![RobotState {
                id: 0,
                pose: Pose2::new(0.1, -0.2, 0.3),
                twist: Twist2 { vx: 0.01, vy: 0.0, omega: -0.5 },
                beacon: Some(Beacon { mean: [0.1, 0.2], degree: 3, covering: Some([0.05, 0.1, 0.5]) }),
                phase: None,
                failure: None,
                wheels: Some(crate::WheelSlip { longitudinal: [0.02, -0.01], lateral: [0.0, 1e-4] }),
                battery_v: None,
            }],
            objects: vec![ObjectState {
                id: 0,
                pose: Pose2::new(1.0 / 3.0, std::f64::consts::PI, -1e-17),
                twist: Twist2::default(),
            }],
        }
    }

    #[test]
    fn frame_round_trips_bit_exact() {
        let f = frame();
        let bytes = encode(&f);
        let back: WorldFrame = decode(&bytes).unwrap();
        assert_eq!(back, f);
        assert_eq!(back.objects[0].pose.x.to_bits(), (1.0f64 / 3.0).to_bits());
        assert_eq!(encode(&back), bytes, "re-encoding gives the same bytes");
    }

    #[test]
    fn command_and_task_round_trip() {
        let c = WheelCommand {
            seq: 9,
            time_s: 0.45,
            robot: 4,
            left_rad_s: 1.25,
            right_rad_s: -6.0,
            torque_nm: None,
            beacon: None,
            phase: Some(Phase::BackOff),
            failure: None,
        };
        assert_eq!(decode::<WheelCommand>(&encode(&c)).unwrap(), c);
        // Phases are snake_case strings on the wire; the failure reason is its own field.
        let json = String::from_utf8(encode(&c)).unwrap();
        assert!(json.contains(r#""phase":"back_off""#) && !json.contains("failure"), "{json}");
        let failed =
            WheelCommand { phase: Some(Phase::Failed), failure: Some("no route to side 2".into()), ..c.clone() };
        assert!(String::from_utf8(encode(&failed))
            .unwrap()
            .contains(r#""phase":"failed","failure":"no route to side 2""#));
        let long = WheelCommand { failure: Some("x".repeat(MAX_REASON_BYTES + 1)), ..failed };
        assert!(long.validate().unwrap_err().contains("failure"));
        assert!(
            decode::<WheelCommand>(
                br#"{"seq":0,"time_s":0,"robot":0,"left_rad_s":0,"right_rad_s":0,"phase":"failed: x"}"#
            )
            .is_err(),
            "a phase outside the enum"
        );
        let t = Task {
            seq: 1,
            time_s: 0.05,
            version: 2,
            kind: TaskKind::Goto {
                goals: vec![RobotGoal { robot: 0, x: 1.0, y: 2.0, theta: Some(0.5) }],
                tolerance_m: 0.02,
                heading_tolerance_rad: 0.1,
            },
        };
        assert_eq!(decode::<Task>(&encode(&t)).unwrap(), t);
    }

    #[test]
    fn malformed_payloads_are_rejected_and_counted() {
        let counter = RejectCounter::default();
        assert!(counter.decode::<WorldFrame>("k", b"not json").is_none());
        assert!(counter.decode::<WorldFrame>("k", b"{\"seq\":1}").is_none());
        assert!(counter
            .decode::<WheelCommand>("k", br#"{"seq":1,"time_s":0,"robot":0,"left_rad_s":"fast","right_rad_s":0}"#)
            .is_none());
        // Out-of-range literals do not sneak in as infinity.
        assert!(counter
            .decode::<WheelCommand>("k", br#"{"seq":1,"time_s":0,"robot":0,"left_rad_s":1e999,"right_rad_s":0}"#)
            .is_none());
        assert!(counter
            .decode::<WheelCommand>("k", br#"{"seq":-1,"time_s":0,"robot":0,"left_rad_s":1,"right_rad_s":0}"#)
            .is_none());
        assert_eq!(counter.count(), 5);
        assert_eq!(counter.by_reason(), Rejections::from([(Reject::Malformed, 5)]));
        let ok =
            counter.decode::<WheelCommand>("k", br#"{"seq":1,"time_s":0,"robot":0,"left_rad_s":1,"right_rad_s":0}"#);
        assert!(ok.is_some());
        assert_eq!(counter.count(), 5);
    }

    #[test]
    fn non_finite_values_fail_validation() {
        let mut f = frame();
        f.robots[0].pose.theta = f64::NAN;
        assert!(f.validate().unwrap_err().contains("robots[0].pose.theta"));
        let mut f = frame();
        f.robots[0].beacon.as_mut().unwrap().covering.as_mut().unwrap()[2] = f64::NAN;
        assert!(f.validate().unwrap_err().contains("robots[0].beacon"));
        let mut f = frame();
        f.time_s = -1.0;
        assert!(f.validate().is_err());
        let c = WheelCommand {
            seq: 0,
            time_s: 0.0,
            robot: 0,
            left_rad_s: f64::INFINITY,
            right_rad_s: 0.0,
            torque_nm: None,
            beacon: None,
            phase: None,
            failure: None,
        };
        assert!(c.validate().is_err());
    }
}
