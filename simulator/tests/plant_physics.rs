//! The plant is right: floor friction is μ m g in every direction, traction is bounded,
//! and a robot with no command holds still.

use protocol::scenario::parse;
use simulator::Plant;

const G: f64 = 9.81;

fn scenario(body: &str) -> protocol::Scenario {
    let src = format!(
        "name = \"physics\"\n[time]\ntick_s = 0.05\nphysics_dt_s = 0.002\n[arena]\nx = [-3.0, 3.0]\ny = [-3.0, 3.0]\n[task]\nmode = \"goto\"\n{body}"
    );
    parse("physics.toml", &src).unwrap()
}

fn sliding_box(theta: f64, shape: &str) -> String {
    format!(
        "[[robots]]\npose = [-2.5, -2.5, 0.0]\ngoal = [-2.5, -2.5]\n[[objects]]\nshape = {shape}\npose = [0.0, 0.0, {theta}]\nmass = 0.5\nfloor_friction = 0.4\n"
    )
}

/// Friction force from the deceleration of a sliding object, for a launch direction.
fn friction_force(theta: f64, dir: f64, shape: &str) -> f64 {
    let mut p = Plant::new(&scenario(&sliding_box(theta, shape)));
    // Let the feet settle on the ground.
    for _ in 0..4 {
        p.step();
    }
    let v0 = 0.8;
    p.set_object_velocity(0, v0 * dir.cos(), v0 * dir.sin(), 0.0);
    p.step();
    let a = p.frame().objects[0].twist;
    p.step();
    let b = p.frame().objects[0].twist;
    // Direction is kept (no spurious torque or sideways drift).
    let along = |t: protocol::Twist2| t.vx * dir.cos() + t.vy * dir.sin();
    let across = |t: protocol::Twist2| -t.vx * dir.sin() + t.vy * dir.cos();
    // The friction force is opposite the slip, within 0.02 rad, and does not spin it.
    let (dl, dc) = (along(a) - along(b), across(a) - across(b));
    assert!(dc.atan2(dl).abs() < 0.02, "friction {:.4} rad off the slip direction", dc.atan2(dl));
    assert!(b.omega.abs() < 1e-2, "spun: {b:?}");
    0.5 * dl.hypot(dc) / 0.05
}

#[test]
fn sliding_friction_is_mu_m_g_in_every_direction() {
    let expect = 0.4 * 0.5 * G;
    for shape in [
        "{ kind = \"rectangle\", width = 0.3, height = 0.1 }",
        "{ kind = \"regular_polygon\", sides = 8, radius = 0.25 }",
        "{ kind = \"ellipse\", a = 0.3, b = 0.15 }",
        "{ kind = \"flower\", petals = 5, outer = 0.25, inner = 0.15 }",
    ] {
        for theta in [0.0, 0.3] {
            for k in 0..8 {
                let dir = k as f64 * std::f64::consts::TAU / 8.0 + 0.1;
                let f = friction_force(theta, dir, shape);
                assert!(
                    (f - expect).abs() < 0.02 * expect,
                    "{shape} θ={theta} dir={dir:.2}: friction {f:.4} N vs μmg {expect:.4} N"
                );
            }
        }
    }
}

#[test]
fn a_constant_push_accelerates_by_the_net_force() {
    let mut p = Plant::new(&scenario(&sliding_box(0.0, "{ kind = \"rectangle\", width = 0.2, height = 0.2 }")));
    for _ in 0..4 {
        p.step();
    }
    let (m, mu, f) = (0.5, 0.4, 3.0);
    for _ in 0..10 {
        p.push_object(0, 0.0, f);
        p.step();
    }
    let v1 = p.frame().objects[0].twist.vy;
    for _ in 0..10 {
        p.push_object(0, 0.0, f);
        p.step();
    }
    let v2 = p.frame().objects[0].twist.vy;
    let a = (v2 - v1) / 0.5;
    let expect = (f - mu * m * G) / m;
    assert!((a - expect).abs() < 0.02 * expect, "a = {a} vs {expect}");
    // A push below μ m g does not move a resting object.
    let mut p = Plant::new(&scenario(&sliding_box(0.0, "{ kind = \"rectangle\", width = 0.2, height = 0.2 }")));
    for _ in 0..20 {
        p.push_object(0, 0.9 * mu * m * G, 0.0);
        p.step();
    }
    assert!(p.frame().objects[0].pose.x.abs() < 1e-3, "static friction held: {:?}", p.frame().objects[0].pose);
}

/// Robots side by side at x = -0.3 facing +x, a wide heavy box in front of them.
fn pushers(n: usize) -> (protocol::Scenario, f64) {
    let mut body = String::new();
    for i in 0..n {
        let y = (i as f64 - (n as f64 - 1.0) / 2.0) * 0.08;
        body += &format!("[[robots]]\npose = [-0.3, {y}, 0.0]\ngoal = [0.5, {y}]\n");
    }
    // μ_o m g = 0.5 · 0.5 · 9.81 = 2.45 N; one e-puck's grip: 0.8 · 0.15 · 9.81 = 1.18 N.
    body += "[[objects]]\nshape = { kind = \"rectangle\", width = 0.1, height = 0.45 }\npose = [-0.2, 0.0, 0.0]\nmass = 0.5\nfloor_friction = 0.5\ncontact_friction = 0.6\n";
    let sc = scenario(&body);
    let grip = sc.robot_model.wheel_friction * sc.robot_model.mass * G;
    (sc, grip)
}

fn push_for(n: usize, seconds: f64) -> (f64, Vec<f64>) {
    let (sc, grip) = pushers(n);
    assert!(n as f64 * grip > 0.5 * 0.5 * G || n == 1);
    let mut p = Plant::new(&sc);
    let w = sc.robot_model.max_wheel_rad_s();
    for _ in 0..(seconds / 0.05) as usize {
        for r in 0..n as u32 {
            p.set_command(r, w, w);
        }
        p.step();
    }
    let f = p.frame();
    (f.objects[0].pose.x + 0.2, f.robots.iter().map(|r| r.pose.x + 0.3).collect())
}

#[test]
fn one_robot_stalls_where_five_push() {
    let (moved1, robot1) = push_for(1, 3.0);
    assert!(moved1 < 0.005, "one e-puck moved a box heavier than its grip by {moved1} m");
    assert!(robot1[0] < 0.08, "the lone robot stalled at the box: {robot1:?}");
    let (moved5, _) = push_for(5, 3.0);
    assert!(moved5 > 0.15, "five e-pucks moved the box only {moved5} m");
}

#[test]
fn a_free_robot_drives_at_its_wheel_speed_and_brakes_when_held() {
    let (sc, _) = pushers(1);
    let mut p = Plant::new(&sc);
    let w = 3.0;
    for _ in 0..20 {
        p.set_command(0, -w, -w); // backwards, away from the box
        p.step();
    }
    let v = p.frame().robots[0].twist.vx;
    assert!((v + w * sc.robot_model.wheel_radius).abs() < 1e-3, "speed {v}");
    // Spin in place: ω = r (ω_r − ω_l) / L.
    for _ in 0..20 {
        p.set_command(0, -w, w);
        p.step();
    }
    let om = p.frame().robots[0].twist.omega;
    let expect = sc.robot_model.wheel_radius * 2.0 * w / sc.robot_model.axle_length;
    assert!((om - expect).abs() < 0.01 * expect, "ω {om} vs {expect}");
    p.hold(0);
    for _ in 0..4 {
        p.step();
    }
    let t = p.frame().robots[0].twist;
    assert!(t.vx.abs() < 1e-4 && t.vy.abs() < 1e-4 && t.omega.abs() < 1e-3, "held robot still moves: {t:?}");
}

#[test]
fn the_plant_is_deterministic() {
    let (moved_a, ra) = push_for(5, 1.0);
    let (moved_b, rb) = push_for(5, 1.0);
    assert_eq!(moved_a.to_bits(), moved_b.to_bits());
    assert_eq!(ra, rb);
}

/// A robot that stalls against a wall and is then told to back off does back off: the
/// tyre model keeps no memory of the stall beyond its grip.
#[test]
fn a_stalled_robot_backs_off_the_wall() {
    let sc = scenario("[[robots]]\npose = [2.9, 0.0, 0.0]\ngoal = [2.0, 0.0]\n");
    let mut p = Plant::new(&sc);
    let w = sc.robot_model.max_wheel_rad_s();
    for _ in 0..60 {
        p.set_command(0, w, w); // into the wall at x = 3
        p.step();
    }
    let x_stalled = p.frame().robots[0].pose.x;
    assert!(x_stalled < 3.0 - 0.03, "held by the wall: {x_stalled}");
    for _ in 0..20 {
        p.set_command(0, -w, -w);
        p.step();
    }
    let f = p.frame();
    assert!(f.robots[0].pose.x < x_stalled - 0.1, "backed off only to {} from {x_stalled}", f.robots[0].pose.x);
}

/// A flat front bumper is where the robot touches: driving into a fixed box, the robot
/// stops with its bumper face, not its round body, on the box.
#[test]
fn the_flat_bumper_makes_the_contact() {
    let body = |bumper: &str| {
        format!(
            "[robot_model]\nbumper = {bumper}\n[[robots]]\npose = [0.0, 0.0, 0.0]\ngoal = [0.5, 0.0]\n[[obstacles]]\nkind = \"box\"\ncenter = [0.25, 0.0]\nsize = [0.1, 0.3]\n"
        )
    };
    for (bumper, reach) in [("{ kind = \"flat\", width = 0.06, offset = 0.06 }", 0.06), ("{ kind = \"round\" }", 0.037)]
    {
        let sc = scenario(&body(bumper));
        let mut p = Plant::new(&sc);
        let w = sc.robot_model.max_wheel_rad_s();
        for _ in 0..60 {
            p.set_command(0, w, w);
            p.step();
        }
        let x = p.frame().robots[0].pose.x;
        assert!((x - (0.2 - reach)).abs() < 0.003, "{bumper}: stopped at {x}, expected {}", 0.2 - reach);
    }
}

/// Stable pushing in the plant (thesis §2.1.1): a robot with a flat bumper in line
/// contact with a box, turning at radius R, carries the box round with it when R is
/// beyond the stable-pushing limit and loses the line contact well inside it. Returns
/// the box's rotation relative to the robot after 0.2 m of travel.
fn relative_turn(radius: f64) -> f64 {
    let sc = scenario(
        "[robot_model]\nbumper = { kind = \"flat\", width = 0.07, offset = 0.05, thickness = 0.01 }\ncontact_friction = 0.5\n\
         [[robots]]\npose = [0.0, 0.0, 0.0]\ngoal = [0.5, 0.0]\n\
         [[objects]]\nshape = { kind = \"rectangle\", width = 0.09, height = 0.09 }\npose = [0.112, 0.0, 0.0]\nmass = 0.05\nfloor_friction = 0.3\ncontact_friction = 0.5\nsupport = \"distributed\"\n",
    );
    let mut p = Plant::new(&sc);
    let drive = sc.robot_model.diff_drive();
    let v = 0.03;
    // Close the 1.7 cm gap straight, then turn.
    let (l, r) = drive.wheels(v, 0.0);
    for _ in 0..(1.0 / sc.time.tick_s) as usize {
        p.set_command(0, l, r);
        p.step();
    }
    let f = p.frame();
    let start = mechanics::kinematics::wrap_angle(f.objects[0].pose.theta - f.robots[0].pose.theta);
    let (l, r) = drive.wheels(v, v / radius);
    let steps = (0.2 / v / sc.time.tick_s) as usize;
    for _ in 0..steps {
        p.set_command(0, l, r);
        p.step();
    }
    let f = p.frame();
    mechanics::kinematics::wrap_angle(f.objects[0].pose.theta - f.robots[0].pose.theta - start)
}

#[test]
fn stable_pushing_turns_the_box_with_the_robot() {
    // r_lim = (a + d)/μ = (0.045 + 0.05)/0.5 = 0.19 m for this pair (mechanics::stable_push).
    // Measured while writing this: 0.000 rad at R = 1, 0.5, 0.3, 0.28, 0.26, 0.24, −0.3;
    // −0.065 at 0.22, −0.21 at 0.2; −2.08 at 0.1 (the box left behind).
    for r in [1.0, 0.5, 0.3, -0.3] {
        let rel = relative_turn(r);
        assert!(rel.abs() < 0.02, "R = {r}: the box turned {rel} rad relative to the robot");
    }
    let rel = relative_turn(0.1);
    assert!(rel.abs() > 0.5, "R = 0.1 m, half of r_lim, kept the contact ({rel} rad)");
}

/// Distributed support: sliding friction μ m g and, spinning, the torque μ m g c of
/// uniform pressure (c the mean distance from the centre).
#[test]
fn distributed_support_slides_and_spins_with_coulomb_friction() {
    let sc = scenario(
        "[[robots]]\npose = [-2.5, -2.5, 0.0]\ngoal = [-2.5, -2.5]\n[[objects]]\nshape = { kind = \"rectangle\", width = 0.09, height = 0.09 }\npose = [0.0, 0.0, 0.0]\nmass = 0.05\nfloor_friction = 0.3\nsupport = \"distributed\"\n",
    );
    let mut p = Plant::new(&sc);
    p.step();
    p.set_object_velocity(0, 0.0, 0.0, 20.0);
    p.step();
    let w1 = p.frame().objects[0].twist.omega;
    p.step();
    let w2 = p.frame().objects[0].twist.omega;
    let inertia = 0.05 * (0.09f64.powi(2) * 2.0) / 12.0;
    let torque = inertia * (w1 - w2) / sc.time.tick_s;
    // Measured 0.00481 N m vs 0.00507: the 16 × 16 support grid and the elements' finite
    // stiffness give 5 % less.
    assert!((torque / (0.3 * 0.05 * 9.81 * 0.034433) - 1.0).abs() < 0.07, "torque {torque}");
    p.set_object_velocity(0, 0.5, 0.0, 0.0);
    p.step();
    let v1 = p.frame().objects[0].twist.vx;
    p.step();
    let v2 = p.frame().objects[0].twist.vx;
    let force = 0.05 * (v1 - v2) / sc.time.tick_s;
    assert!((force / (0.3 * 0.05 * 9.81) - 1.0).abs() < 0.01, "force {force}");
}
