//! The LTV MPC against the unicycle it models: tracking, and its constraints over the
//! horizon in the QP's solution.

use control::error_model::{state, RefPoint};
use control::ltv_mpc::{DiscObstacle, LtvMpc, MpcParams, PushConstraint, QpSolver};
use control::reference::Trajectory;

fn line(len: f64) -> Vec<[f64; 2]> {
    (0..=200).map(|i| [len * i as f64 / 200.0, 0.0]).collect()
}

/// Unicycle (2.36) driven by the commanded velocities over one period.
fn advance(x: &mut [f64; 5], v: f64, w: f64, dt: f64) {
    let mut pose = [x[0], x[1], x[2]];
    mechanics::kinematics::advance_unicycle(&mut pose, v, w, dt, 20);
    x[..3].copy_from_slice(&pose);
    x[3] = v;
    x[4] = w;
}

#[test]
fn tracks_a_line_from_a_lateral_offset() {
    for (offset, solver) in [(0.05, QpSolver::Clarabel), (-0.05, QpSolver::Clarabel), (0.05, QpSolver::Condensed)] {
        let traj = Trajectory::along(&line(1.0), 0.05, 0.1, 0.1, false);
        let mut mpc = LtvMpc::new(MpcParams { solver, ..MpcParams::default() });
        let mut x = [0.0, offset, 0.0, 0.0, 0.0];
        let mut t = 0.0;
        while t < traj.duration() + 3.0 {
            let out = mpc.step(&x, &traj, t, None, &[]);
            assert!(out.solved, "{:?}", out.status);
            advance(&mut x, out.v, out.omega, 0.1);
            t += 0.1;
        }
        assert!((x[0] - 1.0).abs() < 0.01 && x[1].abs() < 0.005, "offset {offset}: ended at {x:?}");
    }
}

#[test]
fn constraints_hold_over_the_horizon() {
    constraints_hold_with(QpSolver::Clarabel);
    constraints_hold_with(QpSolver::Condensed);
}

fn constraints_hold_with(solver: QpSolver) {
    // A line with a lateral offset under the pushing constraint: the correction must not
    // turn tighter than r_lim, and wheel speeds stay within bounds, at every step of the
    // horizon of every solution.
    let p = MpcParams { solver, ..MpcParams::default() };
    let traj = Trajectory::along(&line(1.0), 0.05, 0.1, 0.1, false);
    let mut mpc = LtvMpc::new(p.clone());
    let pc = PushConstraint { r_plus: 0.3, r_minus: -0.3, y_or: 0.0 };
    let mut x = [0.0, 0.06, 0.0, 0.0, 0.0];
    let mut t = 0.0;
    let mut worst_push = f64::NEG_INFINITY;
    let mut worst_wheel = f64::NEG_INFINITY;
    while t < 8.0 {
        let out = mpc.step(&x, &traj, t, Some(pc), &[]);
        assert!(out.solved && out.slack < 1e-6, "{:?} slack {}", out.status, out.slack);
        let refs = mpc.horizon_refs().to_vec();
        for (j, e) in mpc.planned_errors().iter().enumerate() {
            let r = &refs[j + 1];
            let (v, w) = (e[3] + r.v, e[4] + r.omega);
            // (2.55)–(2.56): ω ≤ v / r+ and ω ≥ v / r−.
            worst_push = worst_push.max(w - v / pc.r_plus).max(v / pc.r_minus - w);
            worst_wheel = worst_wheel.max(v.abs() + w.abs() * p.axle_length / 2.0 - p.wheel_speed_max);
        }
        advance(&mut x, out.v, out.omega, 0.1);
        t += 0.1;
    }
    assert!(worst_push < 1e-6, "pushing constraint violated by {worst_push}");
    assert!(worst_wheel < 1e-6, "wheel bound violated by {worst_wheel}");
    assert!(x[1].abs() < 0.02, "the offset is still corrected: {x:?}");
}

#[test]
fn the_pushing_constraint_slows_the_correction() {
    // Without it the robot turns sharply back to the line; with it the turn is bounded.
    let traj = Trajectory::along(&line(1.0), 0.05, 0.1, 0.1, false);
    let mut peak = [0.0f64; 2];
    let mut worst = f64::NEG_INFINITY;
    for (k, pc) in [None, Some(PushConstraint { r_plus: 0.5, r_minus: -0.5, y_or: 0.0 })].into_iter().enumerate() {
        let mut mpc = LtvMpc::new(MpcParams::default());
        let mut x = [0.0, 0.08, 0.0, 0.0, 0.0];
        for i in 0..100 {
            let out = mpc.step(&x, &traj, i as f64 * 0.1, pc, &[]);
            if out.v > 0.01 {
                peak[k] = peak[k].max((out.omega / out.v).abs());
            }
            if pc.is_some() {
                worst = worst.max(out.omega.abs() - out.v / 0.5);
            }
            advance(&mut x, out.v, out.omega, 0.1);
        }
    }
    assert!(peak[1] <= 1.0 / 0.5 + 0.05 && worst < 1e-3, "constrained curvature {} ({worst})", peak[1]);
    assert!(peak[0] > 2.0 * peak[1], "unconstrained {} vs constrained {}", peak[0], peak[1]);
}

#[test]
fn keeps_out_of_an_obstacle_on_the_path() {
    // One disc grazing the line (the robot must swerve) and one on it (the convex
    // approximation (2.60) is a wall across the path: the robot stops in front of it).
    let cases = [([0.5, -0.07], true), ([0.5, 0.0], false)];
    for ((center, passes), solver) in cases.iter().flat_map(|c| [(*c, QpSolver::Clarabel), (*c, QpSolver::Condensed)]) {
        let traj = Trajectory::along(&line(1.0), 0.05, 0.1, 0.1, false);
        let obs = [DiscObstacle { center, radius: 0.1 }];
        let mut mpc = LtvMpc::new(MpcParams { solver, ..MpcParams::default() });
        let mut x = [0.0, 0.0, 0.0, 0.0, 0.0];
        let mut closest = f64::INFINITY;
        for i in 0..300 {
            let out = mpc.step(&x, &traj, i as f64 * 0.1, None, &obs);
            assert!(out.solved, "{:?}", out.status);
            advance(&mut x, out.v, out.omega, 0.1);
            closest = closest.min((x[0] - center[0]).hypot(x[1] - center[1]));
        }
        assert!(closest > 0.1 - 2e-3, "{solver:?}: entered the obstacle at {center:?}: {closest}");
        assert_eq!(x[0] > 0.9, passes, "{solver:?}, {center:?}: ended at {x:?}");
    }
}

#[test]
fn state_of_zero_error_is_the_reference() {
    let r = RefPoint { x: 1.0, y: 2.0, theta: 0.5, v: 0.1, omega: 0.2, ..Default::default() };
    assert_eq!(state(&[0.0; 5], &r), [1.0, 2.0, 0.5, 0.1, 0.2]);
}
