//! The plant reports each robot's contact force on each object (thesis ch. 3's E, (3.3),
//! is measured from them): a robot pushing a box at a steady speed applies the floor's
//! friction μ m g along the push, at the box's face; a robot sliding along the face
//! drags the box sideways by contact friction, bounded by μ_c times the normal force;
//! a robot that does not touch the box reports nothing.

use protocol::scenario::parse;
use simulator::Plant;

const G: f64 = 9.81;

fn plant(heading: f64, contact_mu: f64) -> Plant {
    let src = format!(
        r#"name = "contacts"
[time]
tick_s = 0.05
physics_dt_s = 0.002
[arena]
x = [-3.0, 3.0]
y = [-3.0, 3.0]
[robot_model]
contact_friction = {contact_mu}
[task]
mode = "goto"
[[robots]]
pose = [-0.3, 0.0, {heading}]
goal = [1.0, 0.0]
[[robots]]
pose = [0.0, 1.0, 0.0]
goal = [0.0, 1.0]
[[objects]]
shape = {{ kind = "rectangle", width = 0.1, height = 0.3 }}
pose = [0.0, 0.0, 0.0]
mass = 0.2
floor_friction = 0.4
contact_friction = {contact_mu}
"#
    );
    Plant::new(&parse("contacts.toml", &src).unwrap())
}

/// Pushes for `ticks` and returns the mean contact force of robot 0 on the object over
/// the last `last` ticks, the contact point's largest distance from the box's rear face
/// in those ticks, and whether robot 1 ever reported a contact.
fn push(p: &mut Plant, ticks: usize, last: usize) -> ([f64; 2], f64, bool) {
    let (mut f, mut off, mut k, mut other) = ([0.0; 2], 0.0f64, 0.0, false);
    for t in 0..ticks {
        p.set_command(0, 4.0, 4.0);
        p.step();
        other |= p.contact_forces().iter().any(|c| c.robot == 1);
        if t >= ticks - last {
            if let Some(c) = p.contact_forces().iter().find(|c| c.robot == 0 && c.object == 0) {
                f = [f[0] + c.force[0], f[1] + c.force[1]];
                // The face in the box's frame: x = −0.05.
                let b = p.frame().objects[0].pose;
                let (s, co) = b.theta.sin_cos();
                let local_x = co * (c.point[0] - b.x) + s * (c.point[1] - b.y);
                off = off.max((local_x + 0.05).abs());
                k += 1.0;
            }
        }
    }
    assert!(k > 0.9 * last as f64, "robot 0 touched the box in {k} of the last {last} ticks");
    ([f[0] / k, f[1] / k], off, other)
}

#[test]
fn a_steady_push_applies_mu_m_g_at_the_face() {
    let mut p = plant(0.0, 0.3);
    let (f, off, other) = push(&mut p, 160, 40);
    let mumg = 0.4 * 0.2 * G;
    assert!((f[0] - mumg).abs() < 0.1 * mumg, "force {f:?}, μ m g = {mumg:.3} N");
    assert!(f[1].abs() < 0.05 * mumg, "sideways {f:?}");
    // On the box's rear face, where the robot's front touches it.
    assert!(off < 0.005, "contact {off:.4} m off the face");
    assert!(!other, "robot 1 never touches the box");
    // Frames carry them (what the coordinator's E and a recording use).
    let frame = p.frame();
    assert_eq!(frame.contacts.len(), 1);
    assert_eq!(frame.contacts[0].force, p.contact_forces()[0].force);
    assert!(protocol::decode::<protocol::WorldFrame>(&protocol::encode(&frame)).is_ok());
}

/// Over ticks 60–90 of a push at `heading`: per tick, in the box's frame, the normal and
/// tangential contact force and the robot's sliding velocity along the face.
fn slide(heading: f64, mu: f64) -> Vec<(f64, f64, f64)> {
    let mut p = plant(heading, mu);
    let mut out = Vec::new();
    for t in 0..90 {
        p.set_command(0, 4.0, 4.0);
        p.step();
        let f = p.frame();
        let Some(c) = p.contact_forces().iter().find(|c| c.robot == 0 && c.object == 0) else { continue };
        if t < 60 {
            continue;
        }
        let (b, bt, r) = (f.objects[0].pose, f.objects[0].twist, f.robots[0].twist);
        let (s, co) = b.theta.sin_cos();
        let normal = co * c.force[0] + s * c.force[1];
        let tangential = -s * c.force[0] + co * c.force[1];
        // The box's velocity at the contact point, and the robot's relative to it.
        let (px, py) = (c.point[0] - b.x, c.point[1] - b.y);
        let rel = [r.vx - (bt.vx - bt.omega * py), r.vy - (bt.vy + bt.omega * px)];
        out.push((normal, tangential, -s * rel[0] + co * rel[1]));
    }
    assert!(out.len() > 20, "in contact for {} of 30 ticks", out.len());
    out
}

#[test]
fn sliding_along_the_face_drags_the_box_by_contact_friction() {
    // Heading 25° into a face normal to the box's x: the robot slides along the face.
    let ticks = slide(0.44, 0.3);
    let mut slipping = 0;
    for &(normal, tangential, sliding) in &ticks {
        assert!(normal > 0.1, "pushing: {normal}");
        // Coulomb: never more than μ_c f_n ...
        assert!(tangential.abs() <= 1.1 * 0.3 * normal, "|f_t| {tangential} > μ f_n {}", 0.3 * normal);
        // ... and exactly that, along the robot's slide, while it slips.
        if sliding.abs() > 0.01 {
            slipping += 1;
            assert!(tangential * sliding > 0.0, "friction {tangential} along the slide {sliding}");
            assert!(tangential.abs() >= 0.85 * 0.3 * normal, "|f_t| {tangential} vs μ f_n {}", 0.3 * normal);
        }
    }
    assert!(slipping >= 10, "the robot slipped along the face in {slipping} of {} ticks", ticks.len());
    // Frictionless contacts: no tangential force.
    for (normal, tangential, _) in slide(0.44, 0.0) {
        assert!(tangential.abs() < 0.03 * normal, "{tangential} vs {normal}");
    }
}
