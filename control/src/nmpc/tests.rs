use super::model::RobotParams;
use super::*;

fn shooting<'a>(p: &'a NmpcParams, model: &'a Model, reference: &'a [Q]) -> Shooting<'a> {
    Shooting { p, model, q0: [0.0, 0.05, 0.1, 0.3, 0.2], reference, ws: RefCell::new(Rollout { q: Vec::new() }) }
}

fn line(p: &NmpcParams, t0: f64, speed: f64) -> Vec<Q> {
    (1..=p.horizon).map(|k| [speed * (t0 + k as f64 * p.ts), 0.0, 0.0, speed, 0.0]).collect()
}

/// The adjoint sweep's gradients (cost, and dᵀ F₁) agree with central differences.
#[test]
fn gradients_match_finite_differences() {
    let p = NmpcParams::default();
    let model = Model::new(RobotParams::pioneer_3dx());
    let reference: Vec<Q> = (1..=p.horizon).map(|k| [0.05 * k as f64, 0.02 * k as f64, 0.3, 0.5, 0.4]).collect();
    let s = shooting(&p, &model, &reference);
    let z: Vec<f64> = (0..2 * p.control_horizon).map(|i| 0.3 * ((i as f64) * 1.7).sin() + 0.2).collect();
    let n1 = p.horizon * rows_per_step(&p);
    let d: Vec<f64> = (0..n1).map(|i| ((i as f64) * 0.37).cos()).collect();
    let mut g = vec![0.0; z.len()];
    s.cost_gradient(&z, &mut g);
    let mut gc = vec![0.0; z.len()];
    s.constraints_adjoint(&z, &d, &mut gc);
    let dot = |z: &[f64]| {
        let mut out = vec![0.0; n1];
        s.constraints(z, &mut out);
        out.iter().zip(&d).map(|(a, b)| a * b).sum::<f64>()
    };
    for i in 0..z.len() {
        let h = 1e-6;
        let (mut a, mut b) = (z.clone(), z.clone());
        a[i] += h;
        b[i] -= h;
        let fd = (s.cost(&a) - s.cost(&b)) / (2.0 * h);
        assert!((fd - g[i]).abs() < 1e-5 * (1.0 + fd.abs()), "cost z{i}: {fd} vs {}", g[i]);
        let fd = (dot(&a) - dot(&b)) / (2.0 * h);
        assert!((fd - gc[i]).abs() < 1e-5 * (1.0 + fd.abs()), "constraints z{i}: {fd} vs {}", gc[i]);
    }
}

/// On its own model, from a 0.2 m lateral offset, the controller joins a 0.3 m/s line.
#[test]
fn joins_a_line_on_its_own_model() {
    let p = NmpcParams::default();
    let robot = RobotParams::pioneer_3dx();
    let mut c = Nmpc::new(p.clone(), robot);
    let mut q: Q = [0.0, 0.2, 0.0, 0.0, 0.0];
    for k in 0..100 {
        let t = k as f64 * p.ts;
        let out = c.step(&q, &line(&p, t, 0.3)).unwrap();
        assert!(out.torque.iter().all(|v| v.abs() <= p.max_torque + 1e-9));
        for _ in 0..10 {
            q = c.model().step(&q, &out.torque, p.ts / 10.0);
        }
    }
    let t = 100.0 * p.ts;
    assert!(q[1].abs() < 0.02, "lateral error {}", q[1]);
    assert!((q[0] - 0.3 * t).abs() < 0.05, "along-track error {}", q[0] - 0.3 * t);
}

/// A reference that leaps ahead asks for more than the floor gives: unconstrained, the
/// first move exceeds the friction circle; constrained, the circle holds (within the
/// solver's tolerance).
#[test]
fn the_slip_constraint_bounds_the_wheel_forces() {
    let robot = RobotParams::pioneer_3dx();
    let reference = |p: &NmpcParams| -> Vec<Q> {
        (1..=p.horizon).map(|k| [0.5 * k as f64 * p.ts + 0.4, 0.3, 0.5, 1.0, 0.5]).collect()
    };
    let worst = |slip: bool| {
        let p = NmpcParams { slip_constraint: slip, ..NmpcParams::default() };
        let mut c = Nmpc::new(p.clone(), robot);
        let out = c.step(&[0.0; 5], &reference(&p)).unwrap();
        let rows = c.model().slip_rows(0.0, 0.0, &out.torque, p.mu);
        rows[0].val.max(rows[1].val)
    };
    let (with, without) = (worst(true), worst(false));
    assert!(without > 0.01, "unconstrained friction-circle row {without}");
    assert!(with < 1e-3, "constrained friction-circle row {with}");
}
