//! Chapter 2's NMPC (§2.3) and contact-force MPC (§2.4.6) through the whole runtime, in
//! the harness, on the thesis scenarios:
//!
//! - case studies I and II: with the wheel-slip constraints the wheels' longitudinal slip
//!   is a fraction of what it is without them, and the path is still tracked;
//! - case study III (the controller assumes μ 0.7 on a floor of 0.4): the constraint
//!   still cuts the slip;
//! - the line from a 0.2 m and a 0.5 m offset: the contact-force constraint keeps the
//!   box's lateral motion on the bumper below the unconstrained run's, and the box ends
//!   on its line;
//! - a misshapen track task is refused with the file, line and field.

mod common;

use common::{run_in, scenario, Layout};

fn m(o: &pushswarm::RunOutcome, k: &str) -> f64 {
    o.summary.metrics.get(k).unwrap_or_else(|| panic!("no {k} in {:?}", o.summary.metrics))
}

async fn run(name: &str) -> pushswarm::RunOutcome {
    let tmp = tempfile::tempdir().unwrap();
    run_in(&scenario(&format!("thesis/{name}.toml")), tmp.path(), Layout::Harness).await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_slip_constraint_cuts_wheel_slip() {
    for (case, factor) in [("track", 0.2), ("box", 0.5), ("mu", 0.5)] {
        let with = run(&format!("ch2-nmpc-{case}")).await;
        let without = run(&format!("ch2-nmpc-{case}-free")).await;
        for o in [&with, &without] {
            assert!(o.summary.success, "{case}: {}", o.summary.reason);
            assert!(m(o, "tracking_rms_m") < 0.03, "{case}: tracking {}", m(o, "tracking_rms_m"));
        }
        let (a, b) = (m(&with, "slip_longitudinal_rms_m_s"), m(&without, "slip_longitudinal_rms_m_s"));
        assert!(a < factor * b, "{case}: slip RMS {a} with the constraint, {b} without");
        let (a, b) = (m(&with, "slip_longitudinal_max_m_s"), m(&without, "slip_longitudinal_max_m_s"));
        assert!(a < 0.5 * b, "{case}: slip max {a} with the constraint, {b} without");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn contact_forces_keep_the_box_on_the_bumper() {
    for phi in ["02", "05"] {
        let with = run(&format!("ch2-forces-line-{phi}")).await;
        let without = run(&format!("ch2-forces-line-{phi}-free")).await;
        let (a, b) = (m(&with, "object_lateral_max_m"), m(&without, "object_lateral_max_m"));
        assert!(a < 0.5 * b, "φ = 0.{phi}: the box moved {a} m across the bumper with the constraint, {b} without");
        assert!(a < 0.05, "φ = 0.{phi}: {a}");
        let end = m(&with, "object_final_path_error_m");
        assert!(end < 0.03, "φ = 0.{phi}: the box ended {end} m off its line");
        assert!(with.summary.success, "{}", with.summary.reason);
    }
}

#[test]
fn misshapen_track_tasks_are_refused_with_file_line_and_field() {
    let src = std::fs::read_to_string(scenario("thesis/ch2-nmpc-track.toml")).unwrap();
    for (from, to, field) in [
        ("speed_m_s = 0.3", "speed_m_s = -0.3", "task.speed_m_s"),
        ("length_m = 1.2 },", "length_m = 1e5 },", "task.path"),
        ("radius_m = 0.4,", "radius_m = 0.0,", "task.path[3].radius_m"),
        // A crawl of a profile would sample ~10¹⁰ reference points: refused.
        ("accel_m_s2 = 0.5", "accel_m_s2 = 1e-15", "task.path"),
        ("slip_constraint = true", "slip_constraint = true\ncontact = \"forces\"", "controller.track.contact"),
        ("[robot_model.dynamics]", "[robot_model.dynamics]\nbody_mass = 20.0", "robot_model.dynamics.body_mass"),
    ] {
        assert!(src.contains(from), "{from}");
        let bad = src.replacen(from, to, 1);
        let e = protocol::scenario::parse("bad.toml", &bad).expect_err(to).to_string();
        assert!(e.contains("bad.toml:") && e.contains(field), "{to}: {e}");
    }
    let no_dynamics = src.replace("[robot_model.dynamics]", "[unused]");
    assert!(protocol::scenario::parse("bad.toml", &no_dynamics).is_err());
    let without = {
        let i = src.find("[robot_model.dynamics]").unwrap();
        let j = src[i..].find("\n\n").unwrap();
        format!("{}{}", &src[..i], &src[i + j..])
    };
    let e = protocol::scenario::parse("bad.toml", &without).expect_err("no dynamics").to_string();
    assert!(e.contains("controller.track.controller"), "{e}");
}

/// The complete manipulation of §2.4.6 with (2.53) in the MPC: the object at
/// (1.65, 0.15, π) within the thesis's result (0.04 m and 1.8°).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_complete_manipulation_beats_the_thesis() {
    let o = run("ch2-forces-manipulation").await;
    assert!(o.summary.success, "{}", o.summary.reason);
    let (p, r) = (m(&o, "final_position_error_m"), m(&o, "final_orientation_error_rad"));
    assert!(p < 0.04 && r < 1.8f64.to_radians(), "{p} m, {r} rad");
    assert!(m(&o, "pushes") >= 2.0 && m(&o, "side_changes") >= 1.0, "{:?}", o.summary.metrics);
}
