//! The bridge core on scripted inputs: frames from the motion capture, commands from
//! agents, the clock passed in. Each safety stop fires within its limit and not
//! before, and only for the robots it concerns; speeds are clamped per model.

use bridge::lab::{Lab, Link, Model};
use bridge::natnet::{Body, Frame};
use bridge::{Bridge, Stop};
use protocol::keys::Keys;
use protocol::{encode, Pose2, Reject, Scenario, TickAck, WheelCommand};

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

/// Runs frames every 10 ms from `from` to `to` (s) and both agents' commands with
/// each frame while `commanding(t)`; returns the first time each robot was stopped
/// for `why`, and the bridge.
fn drive(
    b: &mut Bridge,
    keys: &Keys,
    ticks: std::ops::Range<i32>,
    tracked: impl Fn(f64) -> [bool; 2],
    mocap_on: impl Fn(f64) -> bool,
    commanding: impl Fn(f64) -> bool,
) -> Vec<(f64, [Option<Stop>; 2])> {
    let mut out = Vec::new();
    for k in ticks {
        let t = f64::from(k) * 0.01;
        if mocap_on(t) {
            if let Some(f) = b.on_mocap(&mocap(k, t, tracked(t)), t) {
                if commanding(t) {
                    for r in 0..2 {
                        let (key, bytes) = command(keys, r, f.seq, 3.0);
                        assert_eq!(b.on_command(&key, &bytes, t), Some(r));
                    }
                }
            }
        }
        let w = b.wheels(t);
        out.push((t, [w[0].stop, w[1].stop]));
    }
    out
}

fn first_stop(trace: &[(f64, [Option<Stop>; 2])], robot: usize, after: f64) -> Option<(f64, Stop)> {
    trace.iter().find(|(t, s)| *t > after && s[robot].is_some()).map(|(t, s)| (*t, s[robot].unwrap()))
}

#[test]
fn nothing_moves_before_the_run_and_its_first_commands() {
    let (mut b, _) = setup();
    assert!(b.ready().is_err(), "no body seen yet");
    assert!(b.on_mocap(&mocap(0, 0.0, [true, true]), 0.0).is_none(), "frames wait for the start");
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
    let trace = drive(&mut b, &keys, 0..200, |_| [true, true], |_| true, |t| t < 1.0);
    // Moving while commanded, clamped to each model's firmware limit: 3 rad/s is 477
    // steps/s, under both.
    let (_, moving) = trace.iter().find(|(t, _)| (0.5..0.51).contains(t)).unwrap();
    assert_eq!(*moving, [None, None]);
    for r in 0..2 {
        let (t, why) = first_stop(&trace, r, 0.5).unwrap();
        assert_eq!(why, Stop::Watchdog);
        // Last command at t ≈ 0.99 s; watchdog_s = 0.25.
        assert!(t > 0.99 + 0.25 - 0.011 && t <= 0.99 + 0.25 + 0.011, "robot {r} stopped at {t}");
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
    let trace = drive(&mut b, &keys, 0..200, |_| [true, true], |t| t < 1.0, |_| true);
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
    let trace = drive(&mut b, &keys, 0..200, |t| [t < 1.0, true], |_| true, |_| true);
    let (t, why) = first_stop(&trace, 0, 0.5).unwrap();
    assert_eq!(why, Stop::BodyLost);
    assert!(t > 0.99 + 0.25 - 0.011 && t <= 0.99 + 0.25 + 0.011, "stopped at {t}");
    assert_eq!(first_stop(&trace, 1, 0.0), None, "robot 1 keeps going");
    // The lost robot stays in the frames, at its last pose, still.
    let f = b.on_mocap(&mocap(300, 3.0, [false, true]), 3.0).unwrap();
    assert_eq!(f.robots[0].twist.vx, 0.0);
    assert!((f.robots[1].twist.vy - 0.1).abs() < 1e-9, "velocity by differences: {:?}", f.robots[1].twist);
}

#[test]
fn speeds_are_clamped_to_each_models_limit_and_bad_commands_are_counted() {
    let (mut b, keys) = setup();
    b.on_mocap(&mocap(0, 0.0, [true, true]), 0.0);
    b.start(0.0);
    let f = b.on_mocap(&mocap(1, 0.01, [true, true]), 0.01).unwrap();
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
    let f = b.on_mocap(&mocap(1, 0.01, [true, true]), 0.01).unwrap();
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
    assert!(b.on_mocap(&f, 0.0).is_none());
    assert_eq!(b.stats(1.0).dropped_frames, 1);
}
