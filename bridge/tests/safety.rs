//! The bridge core on scripted inputs: frames from the motion capture, commands from
//! agents, the clock passed in. Each safety stop fires within its limit and not
//! before, and only for the robots it concerns; speeds are clamped per model; world
//! frames come at the scenario's tick whatever the motion capture's rate.

use bridge::lab::{Lab, Link, Model};
use bridge::natnet::{Body, Frame};
use bridge::{Bridge, Stop};
use protocol::keys::Keys;
use protocol::{encode, Pose2, Reject, Scenario, TickAck, WheelCommand, WorldFrame};

/// A motion-capture frame at `t`, and the world frame if one is due.
fn feed(b: &mut Bridge, f: &Frame, t: f64) -> Option<WorldFrame> {
    b.on_mocap(f, t);
    match b.next_frame_at() {
        Some(due) if t >= due - 1e-9 => b.frame(t),
        _ => None,
    }
}

const SCENARIO: &str = r#"
name = "two"
seed = 1
[time]
tick_s = 0.05
physics_dt_s = 0.005
limit_s = 30
watchdog_s = 0.25
[arena]
x = [-1.0, 1.0]
y = [-1.0, 1.0]
[robot_model]
max_steps_per_s = 1200
[task]
mode = "goto"
tolerance_m = 0.02
heading_tolerance_rad = 0.1
[[robots]]
pose = [-0.5, -0.3, 0.0]
goal = [0.5, 0.4]
[[robots]]
pose = [0.5, -0.3, 0.0]
goal = [-0.5, 0.4]
"#;

fn setup() -> (Bridge, Keys) {
    let sc: Scenario = protocol::scenario::parse("two.toml", SCENARIO).unwrap();
    let mut lab = Lab::loopback(&sc, 20_000);
    lab.robots[1].model = Model::Epuck;
    lab.robots[1].link = Link::Serial { device: "/dev/null".into(), baud: 115_200 };
    let keys = Keys::new("t").unwrap();
    let mut b = Bridge::new(&sc, &lab, keys.clone()).unwrap();
    for i in ["0", "1"] {
        b.on_alive("agent", i, true, 0.0);
    }
    b.on_alive("coordinator", "0", true, 0.0);
    b.on_ack(&keys.tick(), &encode(&TickAck { seq: 0, time_s: 0.0, task_version: 0, density: None }));
    (b, keys)
}

fn mocap(n: i32, t: f64, tracked: [bool; 2]) -> Frame {
    let body = |id: i32, x: f64, tr: bool| Body { id, pose: Pose2::new(x, 0.1 * t, 0.0), z: 0.0, tracked: tr };
    Frame { number: n, time_s: t, bodies: vec![body(1, -0.5, tracked[0]), body(2, 0.5, tracked[1])] }
}

fn command(keys: &Keys, robot: u32, seq: u64, w: f64) -> (String, Vec<u8>) {
    let c = WheelCommand {
        seq,
        time_s: 0.0,
        robot,
        left_rad_s: w,
        right_rad_s: w,
        torque_nm: None,
        beacon: None,
        phase: None,
        failure: None,
    };
    (keys.cmd(robot), encode(&c))
}

/// Each instant's stops of both robots.
type Trace = Vec<(f64, [Option<Stop>; 2])>;

/// Runs motion-capture frames every 10 ms (ticks × 10 ms) and both agents' commands
/// with each world frame (every 50 ms) while `commanding(t)`; returns each instant's
/// stops and the time of the last command.
fn drive(
    b: &mut Bridge,
    keys: &Keys,
    ticks: std::ops::Range<i32>,
    tracked: impl Fn(f64) -> [bool; 2],
    mocap_on: impl Fn(f64) -> bool,
    commanding: impl Fn(f64) -> bool,
) -> (Trace, f64) {
    let mut out = Vec::new();
    let mut last_cmd = 0.0;
    for k in ticks {
        let t = f64::from(k) * 0.01;
        let f = if mocap_on(t) {
            feed(b, &mocap(k, t, tracked(t)), t)
        } else {
            match b.next_frame_at() {
                Some(due) if t >= due - 1e-9 => b.frame(t),
                _ => None,
            }
        };
        if let Some(f) = f.filter(|_| commanding(t)) {
            for r in 0..2 {
                let (key, bytes) = command(keys, r, f.seq, 3.0);
                assert_eq!(b.on_command(&key, &bytes, t), Some(r));
            }
            last_cmd = t;
        }
        let w = b.wheels(t);
        out.push((t, [w[0].stop, w[1].stop]));
    }
    (out, last_cmd)
}

fn first_stop(trace: &[(f64, [Option<Stop>; 2])], robot: usize, after: f64) -> Option<(f64, Stop)> {
    trace.iter().find(|(t, s)| *t > after && s[robot].is_some()).map(|(t, s)| (*t, s[robot].unwrap()))
}

#[test]
fn nothing_moves_before_the_run_and_its_first_commands() {
    let (mut b, _) = setup();
    assert!(b.ready().is_err(), "no body seen yet");
    assert!(feed(&mut b, &mocap(0, 0.0, [true, true]), 0.0).is_none(), "frames wait for the start");
    assert!(b.frame(0.0).is_none() && b.next_frame_at().is_none());
    assert!(b.ready().is_ok());
    for w in b.wheels(0.01) {
        assert_eq!((w.left_steps_s, w.right_steps_s, w.stop), (0, 0, Some(Stop::Watchdog)));
    }
}

#[test]
fn the_watchdog_stops_a_robot_whose_commands_stop_within_watchdog_s() {
    let (mut b, keys) = setup();
    b.on_mocap(&mocap(0, 0.0, [true, true]), 0.0);
    b.start(0.0);
    let (trace, last) = drive(&mut b, &keys, 0..200, |_| [true, true], |_| true, |t| t < 1.0);
    // Moving while commanded, clamped to each model's firmware limit: 3 rad/s is 477
    // steps/s, under both.
    let (_, moving) = trace.iter().find(|(t, _)| (0.5..0.51).contains(t)).unwrap();
    assert_eq!(*moving, [None, None]);
    for r in 0..2 {
        let (t, why) = first_stop(&trace, r, 0.5).unwrap();
        assert_eq!(why, Stop::Watchdog);
        // watchdog_s = 0.25 after the last command.
        assert!(t > last + 0.25 - 0.011 && t <= last + 0.25 + 0.011, "robot {r} stopped at {t} (last command {last})");
    }
    assert_eq!(b.stops().get("watchdog"), Some(&2));
}

#[test]
fn a_silent_motion_capture_stops_every_robot_within_silence_s() {
    let (mut b, keys) = setup();
    b.on_mocap(&mocap(0, 0.0, [true, true]), 0.0);
    b.start(0.0);
    // Frames stop at 1 s; the agents would keep commanding (they answer frames, so
    // here they cannot), and the silence is what stops the robots first only if it
    // is shorter than the watchdog: check the reason at the first stop.
    let (trace, _) = drive(&mut b, &keys, 0..200, |_| [true, true], |t| t < 1.0, |_| true);
    for r in 0..2 {
        let (t, why) = first_stop(&trace, r, 0.5).unwrap();
        assert_eq!(why, Stop::MocapSilent, "robot {r}");
        assert!(t > 0.99 + 0.25 - 0.011 && t <= 0.99 + 0.25 + 0.011, "robot {r} stopped at {t}");
    }
}

#[test]
fn a_lost_body_stops_its_robot_only() {
    let (mut b, keys) = setup();
    b.on_mocap(&mocap(0, 0.0, [true, true]), 0.0);
    b.start(0.0);
    let (trace, _) = drive(&mut b, &keys, 0..200, |t| [t < 1.0, true], |_| true, |_| true);
    let (t, why) = first_stop(&trace, 0, 0.5).unwrap();
    assert_eq!(why, Stop::BodyLost);
    assert!(t > 0.99 + 0.25 - 0.011 && t <= 0.99 + 0.25 + 0.011, "stopped at {t}");
    assert_eq!(first_stop(&trace, 1, 0.0), None, "robot 1 keeps going");
    // The lost robot stays in the frames, at its last pose, still.
    let f = feed(&mut b, &mocap(200, 2.0, [false, true]), 2.0).unwrap();
    assert_eq!(f.robots[0].twist.vx, 0.0);
    assert!((f.robots[1].twist.vy - 0.1).abs() < 1e-9, "velocity by differences: {:?}", f.robots[1].twist);
}

#[test]
fn speeds_are_clamped_to_each_models_limit_and_bad_commands_are_counted() {
    let (mut b, keys) = setup();
    b.on_mocap(&mocap(0, 0.0, [true, true]), 0.0);
    b.start(0.0);
    let f = feed(&mut b, &mocap(1, 0.01, [true, true]), 0.01).unwrap();
    for r in 0..2 {
        let (k, bytes) = command(&keys, r, f.seq, 100.0);
        b.on_command(&k, &bytes, 0.01).unwrap();
    }
    let w = b.wheels(0.02);
    // e-puck2: 1100 (its firmware's MOTOR_SPEED_LIMIT); e-puck: 1000; the scenario allows 1200.
    assert_eq!((w[0].left_steps_s, w[1].left_steps_s), (1100, 1000));
    assert_eq!(w[0].mocap_frame, Some(1));
    // Answer to a frame not yet sent, again to the same frame, on another robot's key.
    let (k, bytes) = command(&keys, 0, f.seq + 5, 1.0);
    assert_eq!(b.on_command(&k, &bytes, 0.02), None);
    let (k, bytes) = command(&keys, 0, f.seq, 1.0);
    assert_eq!(b.on_command(&k, &bytes, 0.02), None);
    let (_, bytes) = command(&keys, 0, f.seq, 1.0);
    assert_eq!(b.on_command(&keys.cmd(1), &bytes, 0.02), None);
    assert_eq!(b.on_command(&keys.cmd(0), b"{not json", 0.02), None);
    let s = b.stats(1.0);
    assert_eq!(s.rejected_messages, 4);
    for why in [Reject::FutureSeq, Reject::StaleSeq, Reject::WrongKey, Reject::Malformed] {
        assert_eq!(s.rejected_by_reason.get(&why), Some(&1), "{why:?}: {:?}", s.rejected_by_reason);
    }
    b.shut_down();
    assert!(b.wheels(0.03).iter().all(|w| w.left_steps_s == 0 && w.stop == Some(Stop::Shutdown)));
}

#[test]
fn the_largest_scenario_speed_limit_still_clamps_at_the_firmware() {
    // The loader refuses more than 1e6 steps/s; at that bound the firmware's limit rules.
    let src = SCENARIO.replace("max_steps_per_s = 1200", "max_steps_per_s = 1000000");
    let sc: Scenario = protocol::scenario::parse("two.toml", &src).unwrap();
    assert!(protocol::scenario::parse("two.toml", &SCENARIO.replace("= 1200", "= 4294967295")).is_err());
    let lab = Lab::loopback(&sc, 20_000);
    let keys = Keys::new("t").unwrap();
    let mut b = Bridge::new(&sc, &lab, keys.clone()).unwrap();
    b.on_mocap(&mocap(0, 0.0, [true, true]), 0.0);
    b.start(0.0);
    for i in ["0", "1"] {
        b.on_alive("agent", i, true, 0.0);
    }
    let f = feed(&mut b, &mocap(1, 0.01, [true, true]), 0.01).unwrap();
    let (k, bytes) = command(&keys, 0, f.seq, 100.0);
    b.on_command(&k, &bytes, 0.01).unwrap();
    // Clamped at the e-puck2 firmware's 1100.
    assert_eq!(b.wheels(0.02)[0].left_steps_s, 1100);
}

#[test]
fn a_non_finite_timestamp_is_counted_not_used() {
    let (mut b, _) = setup();
    let mut f = mocap(0, 0.0, [true, true]);
    f.time_s = f64::NAN;
    b.on_mocap(&f, 0.0);
    assert_eq!(b.stats(1.0).dropped_frames, 1);
    assert_eq!(b.unseen(), (vec![0, 1], vec![]), "nothing taken from it");
}

/// A Gaussian sample, by Box–Muller on a tiny LCG (the test's own noise).
fn noise(state: &mut u64) -> f64 {
    let mut u = || {
        *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let (u1, u2) = (u(), u());
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[test]
fn world_frames_come_at_the_tick_whatever_the_mocap_rate_with_velocities_over_a_tick() {
    // Robot 1 drives at 0.1 m/s along y; Motive jitters every position by 0.2 mm.
    for hz in [60.0, 120.0, 240.0, 360.0] {
        let (mut b, _) = setup();
        let mut rng = 7u64;
        let mut frames = Vec::new();
        let mut raw_vy = Vec::new();
        let mut last_y: Option<(f64, f64)> = None;
        b.start(0.0);
        let n = (4.0 * hz) as i32;
        for k in 0..n {
            let t = f64::from(k) / hz;
            let mut f = mocap(k, t, [true, true]);
            for body in &mut f.bodies {
                body.pose.x += 0.0002 * noise(&mut rng);
                body.pose.y += 0.0002 * noise(&mut rng);
            }
            let y = f.bodies[1].pose.y;
            if let Some((t0, y0)) = last_y {
                raw_vy.push((y - y0) / (t - t0));
            }
            last_y = Some((t, y));
            if let Some(w) = feed(&mut b, &f, t) {
                frames.push(w);
            }
        }
        // 4 s at a 50 ms tick: 80 frames (give or take the last), numbered in order,
        // 50 ms apart to within one motion-capture period.
        assert!((79..=81).contains(&frames.len()), "{hz} Hz: {} frames", frames.len());
        for w in frames.windows(2) {
            assert_eq!(w[1].seq, w[0].seq + 1, "{hz} Hz");
            let gap = w[1].time_s - w[0].time_s;
            assert!((gap - 0.05).abs() <= 1.0 / hz + 1e-9, "{hz} Hz: frames {gap} s apart");
        }
        // The velocity is 0.1 m/s within the jitter averaged over a tick, however fast
        // the stream: the frame-to-frame difference is far noisier at high rates.
        let vy: Vec<f64> = frames.iter().skip(2).map(|f| f.robots[1].twist.vy).collect();
        let sd = |v: &[f64]| (v.iter().map(|x| (x - 0.1).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        assert!(sd(&vy) < 0.01, "{hz} Hz: velocity off by {} m/s RMS", sd(&vy));
        if hz >= 240.0 {
            assert!(sd(&raw_vy) > 5.0 * sd(&vy), "{hz} Hz: raw {} vs {}", sd(&raw_vy), sd(&vy));
        }
    }
}

#[test]
fn a_late_world_frame_does_not_bring_a_burst() {
    let (mut b, _) = setup();
    b.start(0.0);
    feed(&mut b, &mocap(0, 0.0, [true, true]), 0.0).unwrap();
    // The shell wakes 0.31 s late: one frame, and the next due on the tick after.
    let f = b.frame(0.31).unwrap();
    assert_eq!(f.seq, 1);
    let next = b.next_frame_at().unwrap();
    assert!((next - 0.35).abs() < 1e-9, "next frame due at {next}");
    // Numbered in order all the same.
    assert_eq!(b.frame(0.35).unwrap().seq, 2);
}

#[test]
fn the_lab_transform_takes_motives_floor_to_the_arena() {
    let sc: Scenario = protocol::scenario::parse("two.toml", SCENARIO).unwrap();
    let mut lab = Lab::loopback(&sc, 20_000);
    lab.mocap.transform = bridge::lab::Transform2 { offset_m: [0.5, 0.25], rotation_rad: std::f64::consts::FRAC_PI_2 };
    let mut b = Bridge::new(&sc, &lab, Keys::new("t").unwrap()).unwrap();
    b.start(0.0);
    // Body 1 at Motive's (-0.5, 0) facing +x: turned a quarter, then shifted.
    let f = feed(&mut b, &mocap(0, 0.0, [true, true]), 0.0).unwrap();
    let p = f.robots[0].pose;
    assert!((p.x - 0.5).abs() < 1e-9 && (p.y - (0.25 - 0.5)).abs() < 1e-9, "{p:?}");
    assert!((p.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
}

#[test]
fn losing_the_coordinator_stops_every_robot_at_once_and_ends_the_run_after_watchdog_s() {
    let (mut b, keys) = setup();
    b.start(0.0);
    let (_, last) = drive(&mut b, &keys, 0..100, |_| [true, true], |_| true, |_| true);
    assert!(b.wheels(last).iter().all(|w| w.stop.is_none()), "driving before");
    b.on_alive("coordinator", "0", false, 1.0);
    assert!(b.wheels(1.0).iter().all(|w| w.stop == Some(Stop::CoordinatorLost) && w.left_steps_s == 0));
    assert_eq!(b.lost(1.2), None, "its summary may still come within watchdog_s");
    assert!(b.lost(1.26).unwrap().contains("coordinator lost at t = 1.00 s"));
    assert_eq!(b.stops().get("coordinator_lost"), Some(&2));
}

#[test]
fn a_battery_that_reads_low_for_a_second_stops_its_robot_for_the_run() {
    let (mut b, keys) = setup();
    b.start(0.0);
    drive(&mut b, &keys, 0..50, |_| [true, true], |_| true, |_| true);
    // A dip under load (0.5 s) is not a flat battery.
    for k in 0..5 {
        assert!(!b.on_battery(0, 3.3, 0.5 + 0.1 * f64::from(k)));
    }
    b.on_battery(0, 3.9, 1.0);
    // Then low for good.
    let stopped: Vec<bool> = (0..12).map(|k| b.on_battery(0, 3.4, 1.1 + 0.1 * f64::from(k))).collect();
    assert_eq!(stopped.iter().filter(|s| **s).count(), 1, "stopped once: {stopped:?}");
    assert!(stopped[10] && !stopped[9], "after a second below: {stopped:?}");
    b.on_battery(0, 4.0, 2.5);
    let w = b.wheels(2.5);
    assert_eq!((w[0].stop, w[1].stop), (Some(Stop::BatteryLow), Some(Stop::MocapSilent)));
    assert_eq!(b.stats(3.0).battery_low, vec![protocol::BatteryStop { robot: 0, battery_v: 4.0, threshold_v: 3.5 }]);
    // No reading (the firmware's 0) is ignored.
    assert!(!b.on_battery(1, 0.0, 2.6));
}
