//! The robot with dynamics (thesis §2.3.1) in the plant: torques drive it as F = m a
//! while its wheels roll, a torque above the grip μ N r spins them, and the frame
//! reports the slip.

use protocol::scenario::parse;
use simulator::Plant;

const G: f64 = 9.81;
const M: f64 = 17.0;
const R: f64 = 0.095;
const IW: f64 = 0.0051;

fn pioneer(mu: f64) -> Plant {
    let src = format!(
        "name = \"dyn\"\n[time]\ntick_s = 0.05\nphysics_dt_s = 0.002\n[arena]\nx = [-5.0, 5.0]\ny = [-5.0, 5.0]\n\
         [robot_model]\nbody_radius = 0.2\nwheel_radius = {R}\naxle_length = 0.34\nmass = {M}\nheight = 0.24\n\
         wheel_friction = {mu}\nmax_steps_per_s = 2000\n[robot_model.dynamics]\n\
         [[robots]]\npose = [-4.0, 0.0, 0.0]\ngoal = [4.0, 0.0]\n[task]\nmode = \"goto\"\n"
    );
    Plant::new(&parse("dyn.toml", &src).unwrap())
}

/// The axle's speed along the heading and the wheels' longitudinal slip after `ticks`
/// ticks of equal torques on both wheels, from rest.
fn drive(mu: f64, tau: f64, ticks: usize) -> (f64, [f64; 2]) {
    let mut p = pioneer(mu);
    for _ in 0..ticks {
        p.set_torque(0, tau, tau);
        p.step();
    }
    let f = p.frame();
    let r = &f.robots[0];
    (r.twist.vx * r.pose.theta.cos() + r.twist.vy * r.pose.theta.sin(), r.wheels.expect("slip reported").longitudinal)
}

/// The static load on the wheels: the caster carries m g d_m / l_ca of the weight
/// (the default dynamics: m_c = 16 kg at d = 0.15 m, caster at 0.2 m).
fn wheel_load() -> f64 {
    let d_m = 16.0 * 0.15 / M;
    (M * G - M * G * d_m / 0.2) / 2.0
}

#[test]
fn below_the_grip_the_wheels_roll_and_f_is_m_a() {
    let tau = 0.3;
    assert!(tau < 0.5 * wheel_load() * R, "the test's torque is below the grip");
    let (v, slip) = drive(0.5, tau, 20);
    // (2.13) at rest: (m + 2 I_w / r²) v̇ = 2 τ / r, for 1 s.
    let a = 2.0 * tau / R / (M + 2.0 * IW / (R * R));
    assert!((v - a * 1.0).abs() < 0.02 * a, "v {v} vs a t {}", a * 1.0);
    assert!(slip.iter().all(|s| s.abs() < 1e-3), "slip {slip:?}");
}

#[test]
fn above_the_grip_the_wheels_spin_and_the_floor_gives_mu_n() {
    let mu = 0.3;
    let grip = mu * wheel_load() * R;
    let (v, slip) = drive(mu, 3.0 * grip, 20);
    // Sliding: each wheel gets μ N (N with the load moved to the caster by the
    // acceleration itself, so a bit less than the static share): a ≤ 2 μ N_static / m.
    let a_max = 2.0 * mu * wheel_load() / M;
    assert!(v < a_max * 1.0 * 1.01, "v {v} above the grip's {}", a_max);
    assert!(v > 0.7 * a_max, "v {v}: the floor gave much less than μ N");
    assert!(slip.iter().all(|s| *s > 0.5), "the wheels should spin: slip {slip:?}");
}

/// Opposite torques turn it about the axle's midpoint, and since its centre of mass is
/// behind the axle the spin pulls the axle back: both as (2.13) integrates (ω̇ from the
/// torque difference, v̇ = −m_c d ω² / (m + 2 I_w / r²)), with the wheels rolling.
#[test]
fn opposite_torques_turn_it_as_2_13_says() {
    let mut p = pioneer(0.5);
    let tau = 0.2;
    for _ in 0..20 {
        p.set_torque(0, -tau, tau);
        p.step();
    }
    let f = p.frame();
    let r = &f.robots[0];
    let v = r.twist.vx * r.pose.theta.cos() + r.twist.vy * r.pose.theta.sin();
    // (2.13) by Euler steps of 1 ms over the same second.
    let (l, mc, d) = (0.17, 16.0, 0.15);
    let d_m = mc * d / M;
    let m_v = M + 2.0 * IW / (R * R);
    let m_w = 0.1307 + M * d_m * d_m + 2.0 * l * l * IW / (R * R);
    let (mut ve, mut we) = (0.0f64, 0.0f64);
    for _ in 0..1000 {
        let vd = -mc * d * we * we / m_v;
        let wd = (l * 2.0 * tau / R + mc * d * we * ve) / m_w;
        ve += 1e-3 * vd;
        we += 1e-3 * wd;
    }
    assert!((r.twist.omega - we).abs() < 0.03 * we, "ω {} vs (2.13) {we}", r.twist.omega);
    assert!(ve < -0.01 && (v - ve).abs() < 0.1 * ve.abs(), "v {v} vs (2.13) {ve}");
    // Rolling, within the tyre model's compliance (the centripetal load on the offset
    // centre of mass is carried by a PI law on the side slip).
    let s = r.wheels.unwrap();
    assert!(s.longitudinal.iter().chain(&s.lateral).all(|v| v.abs() < 0.02), "{s:?}");
}
