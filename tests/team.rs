//! Team pushing (thesis ch. 3) through the whole runtime, in the harness: robots placed
//! at their contacts by the loader, the rigid-attachment procedure of §3.1 in the agents,
//! the coordinator's verdict and metrics from the plant's contact forces.
//!
//! - a straight push by three robots behind the ellipse keeps every contact, tracks the
//!   path to millimetres, and costs E = μ m g (3.3): the floor's friction, measured;
//! - a configuration the test calls incompatible (the campaign's ellipse-line, seed 2)
//!   does lose a contact;
//! - random contacts follow the seed and the §3.1.4 filters;
//! - misshapen team tasks are refused with the file, line and field.

mod common;

use common::{run_in, scenario, topic, Layout};
use protocol::scenario::{parse, TaskSpec};

fn m(o: &pushswarm::RunOutcome, k: &str) -> f64 {
    o.summary.metrics.get(k).unwrap_or_else(|| panic!("no {k} in {:?}", o.summary.metrics))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_straight_push_keeps_every_contact_and_costs_mu_m_g() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run_in(&scenario("ch3-compat/ellipse-line.toml"), tmp.path(), Layout::Harness).await;
    assert!(o.summary.success, "{:?}", o.summary.reason);
    assert_eq!(m(&o, "compatible"), 1.0);
    assert_eq!(m(&o, "contact_losses"), 0.0);
    assert!(m(&o, "tracking_rms_m") < 0.005, "{}", m(&o, "tracking_rms_m"));
    // E (3.3) is the contacts' mean tangential force: on a straight push at a steady
    // speed, the floor's friction μ m g = 0.4 × 0.3 kg × 9.81.
    let mumg = 0.4 * 0.3 * 9.81;
    assert!(
        (m(&o, "team_energy_n") - mumg).abs() < 0.05 * mumg,
        "E = {} N, μ m g = {mumg:.3} N",
        m(&o, "team_energy_n")
    );
    // Nobody slid round the object much: δ (3.2) well under the path's length.
    assert!(m(&o, "team_delta") < 0.3, "{}", m(&o, "team_delta"));
    // The frames carry the contact forces the coordinator measured E from.
    let frames = topic(&o, "/frame");
    let with_contacts = frames
        .iter()
        .filter(|b| protocol::decode::<protocol::WorldFrame>(b).is_ok_and(|f| !f.contacts.is_empty()))
        .count();
    assert!(with_contacts > frames.len() / 2, "{with_contacts} of {} frames", frames.len());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_incompatible_configuration_loses_its_contact() {
    let tmp = tempfile::tempdir().unwrap();
    let src =
        std::fs::read_to_string(scenario("ch3-compat/ellipse-line.toml")).unwrap().replace("seed = 1", "seed = 2");
    let p = tmp.path().join("ellipse-line-2.toml");
    std::fs::write(&p, src).unwrap();
    let o = run_in(&p, tmp.path(), Layout::Harness).await;
    assert_eq!(m(&o, "compatible"), 0.0);
    assert!(!o.summary.success && m(&o, "contact_losses") >= 1.0, "{}", o.summary.reason);
    assert!(o.summary.reason.contains("lost its contact"), "{}", o.summary.reason);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn random_contacts_follow_the_seed_and_the_filters() {
    let src = std::fs::read_to_string(scenario("ch3-compat/hexagon-sine-high.toml")).unwrap();
    let contacts = |seed: u64| {
        let sc = protocol::scenario::parse_with_seed("x.toml", &src, Some(seed)).unwrap();
        let TaskSpec::Team(t) = &sc.task else { panic!("a team task") };
        assert!(t.random_contacts);
        (t.contacts.clone(), sc)
    };
    let (a, sc) = contacts(3);
    assert_eq!(a, contacts(3).0);
    assert_ne!(a, contacts(4).0);
    // Every contact faces the initial push (its inward normal within ±90° of the
    // object's velocity early in the push); every robot is clear of the object.
    let o = &sc.objects[0];
    let TaskSpec::Team(t) = &sc.task else { unreachable!() };
    let v0 = t.trajectory.trajectory().body_twist(0.05 * t.trajectory.duration_s());
    for (i, angle) in a.iter().enumerate() {
        let c = protocol::scenario::team::contact_on(&o.shape, *angle).unwrap();
        assert!(c.n[0] * v0[0] + c.n[1] * v0[1] > 0.0, "contact {i} at {angle}: normal {:?}, v0 {v0:?}", c.n);
        let r = sc.robots[i].pose;
        assert!(!mechanics::geometry::disc_overlaps_polygon(
            [r[0], r[1]],
            sc.robot_model.body_radius,
            &o.shape.outline()
        ));
    }
}

#[test]
fn misshapen_team_tasks_are_refused_with_their_field() {
    let src = std::fs::read_to_string(scenario("ch3-compat/square-line.toml")).unwrap();
    let bad = |from: &str, to: &str, field: &str| {
        let s = src.replace(from, to);
        assert_ne!(s, src, "{from}");
        let e = parse("bad.toml", &s).unwrap_err();
        assert_eq!(e.field, field, "{e}");
        assert!(e.line.is_some(), "{e}");
    };
    let spline = std::fs::read_to_string(scenario("thesis/ch3-bspline-3-guess.toml")).unwrap();
    for (from, to, field) in [
        ("control = [0.0, 0.05, 0.2, 0.25, 0.15]", "control = [0.0, 0.05, 0.2]", "task.trajectory.control"),
        ("direction_rad = 1.5708", "direction_rad = 9.0", "task.trajectory.direction_rad"),
        ("\nprocedure = \"force\"", "\nprocedure = \"force\"\ngains = { kp_robot = -1.0 }", "task.gains.kp_robot"),
    ] {
        let s = spline.replace(from, to);
        assert_ne!(s, spline, "{from}");
        let e = parse("bad.toml", &s).unwrap_err();
        assert_eq!(e.field, field, "{e}");
        assert!(e.line.is_some(), "{e}");
        // The same with the contacts drawn by the seed (the loader samples the
        // trajectory for its filters before anything else reads it).
        let drawn = s.replace("contacts = [5.4978, 4.7124, 3.9270]\n", "");
        assert_ne!(drawn, s);
        let e = parse("bad.toml", &drawn).unwrap_err();
        assert_eq!(e.field, field, "drawn contacts: {e}");
    }
    bad("robots = 3", "robots = 3\ncontacts = [3.0, 3.2]", "task.contacts");
    bad("robots = 3", "robots = 3\ncontacts = [3.0, 3.05, 3.1]", "task.contacts");
    bad("robots = 3", "robots = 12", "task.robots");
    bad("duration_s = 30.0", "duration_s = 300.0", "task.trajectory.duration_s");
    bad("length_m = 0.8", "length_m = -1.0", "task.trajectory.length_m");
    bad("[task]", "[[robots]]\npose = [0.5, 0.5]\n\n[task]", "robots");
}

/// Thesis §3.2 in the plant: on the three-robot b-spline task, the §3.2 force controller
/// from the optimised contacts (`pushswarm team-optimise` on the guess file) tracks the
/// object far better than from the thesis's initial guess [7π/4, 3π/2, 5π/4], and the
/// force QP meets the wrench it is asked for (its residual is what the guess cannot give).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn optimised_contacts_track_the_bspline_better_than_the_thesis_guess() {
    let tmp = tempfile::tempdir().unwrap();
    let guess = run_in(&scenario("thesis/ch3-bspline-3-guess.toml"), &tmp.path().join("g"), Layout::Harness).await;
    let opt = run_in(&scenario("thesis/ch3-bspline-3-opt.toml"), &tmp.path().join("o"), Layout::Harness).await;
    for o in [&guess, &opt] {
        assert!(o.summary.success, "{:?}", o.summary.reason);
        assert!(m(o, "force_qp_median_us") > 0.0 && m(o, "force_qp_p99_us") >= m(o, "force_qp_median_us"));
    }
    let (g, p) = (m(&guess, "tracking_rms_m"), m(&opt, "tracking_rms_m"));
    assert!(p < 0.5 * g, "RMS position error: optimised {p:.4} m, guess {g:.4} m");
    assert!(p < 0.03, "optimised RMS {p:.4} m");
    let (gr, pr) = (m(&guess, "qp_residual_rms_n"), m(&opt, "qp_residual_rms_n"));
    assert!(pr < 0.2 * gr && pr < 0.1, "QP residual: optimised {pr:.3} N, guess {gr:.3} N");
}

/// `team-optimise --closed-loop` checked on a seed it did not see: on the two-robot
/// polynomial, the contacts it placed against the plant (seeds 101–104) track the object
/// at least twice as well as the initial guess and the model's optimum (3.16) on the
/// file's seed 1, and keep their contacts.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn contacts_placed_against_the_plant_track_the_polynomial_better_on_an_unseen_seed() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str, dir: &str| {
        let (path, out) = (scenario(&format!("thesis/{name}.toml")), tmp.path().join(dir));
        async move { run_in(&path, &out, Layout::Harness).await }
    };
    let guess = run("ch3-poly-2-guess", "g").await;
    let model = run("ch3-poly-2-opt", "o").await;
    let placed = run("ch3-poly-2-loop", "l").await;
    for o in [&guess, &model, &placed] {
        assert!(o.summary.success && m(o, "contact_losses") == 0.0, "{:?}", o.summary.reason);
    }
    let (g, o, l) = (m(&guess, "tracking_rms_m"), m(&model, "tracking_rms_m"), m(&placed, "tracking_rms_m"));
    assert!(l < 0.5 * g && l < 0.5 * o, "RMS position error: placed {l:.4} m, guess {g:.4} m, model {o:.4} m");
}

/// The coordinator publishes each robot's assignment on `assign/<id>` with the team task,
/// over real Zenoh sessions: the recording holds one per robot, each the task's contact
/// for that robot.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_robot_gets_its_assignment_on_its_own_key() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run_in(&scenario("thesis/ch3-plywood-2-opt.toml"), tmp.path(), Layout::InProcess).await;
    assert!(o.summary.success, "{:?}", o.summary.reason);
    let task = topic(&o, "/task")
        .iter()
        .find_map(|b| protocol::decode::<protocol::Task>(b).ok())
        .expect("a task in the recording");
    let protocol::TaskKind::Team { contacts, .. } = &task.kind else { panic!("not a team task: {task:?}") };
    assert_eq!(contacts.len(), 2);
    for c in contacts {
        let got: Vec<protocol::Assignment> = topic(&o, &format!("/assign/{}", c.robot))
            .iter()
            .map(|b| protocol::decode::<protocol::Assignment>(b).expect("an assignment"))
            .collect();
        assert!(!got.is_empty(), "no assignment for robot {}", c.robot);
        assert!(got.iter().all(|a| a.robot == c.robot && a.contact == *c && a.version == task.version), "{got:?}");
    }
}
