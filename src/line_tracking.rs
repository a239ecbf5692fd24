//! The line-tracking check of thesis §2.4.7 (Fig. 2.20–2.23): an e-puck in contact with
//! the 9 cm box tracks a straight line that starts beside it, with and without the
//! pushing constraint (2.57), against the rapier plant. `pushswarm line-tracking`.

use control::ltv_mpc::{LtvMpc, MpcParams, PushConstraint, QpSolver};
use control::reference::Trajectory;
use mechanics::kinematics::wrap_angle;
use mechanics::stable_push::{curvature_limits, LimitSurface, LineContact};
use plotters::prelude::*;
use simulator::Plant;
use std::path::Path;

/// One run's outcome.
#[derive(Debug, Clone)]
pub struct LineRun {
    pub offset_m: f64,
    pub constrained: bool,
    /// Largest |y| of the box in the robot's frame (the contact's lateral slip), m.
    pub max_contact_slip_m: f64,
    /// Largest |angle| between the robot's heading and the box's side normal, rad.
    pub max_contact_angle_rad: f64,
    /// The box's distance from the line at the end, m.
    pub final_line_error_m: f64,
    pub robot: Vec<[f64; 2]>,
    pub object: Vec<[f64; 2]>,
}

fn scenario() -> protocol::Scenario {
    let src = "name = \"line-tracking\"\n[time]\ntick_s = 0.1\nphysics_dt_s = 0.005\n[arena]\nx = [-0.3, 1.5]\ny = [-0.5, 0.5]\n\
        [robot_model]\nbumper = { kind = \"flat\", width = 0.07, offset = 0.05, thickness = 0.01 }\ncontact_friction = 0.5\n\
        [[robots]]\npose = [0.0, 0.0, 0.0]\ngoal = [1.0, 0.0]\n\
        [[objects]]\nshape = { kind = \"rectangle\", width = 0.09, height = 0.09 }\npose = [0.112, 0.0, 0.0]\n\
        mass = 0.05\nfloor_friction = 0.3\ncontact_friction = 0.5\nsupport = \"distributed\"\n\
        [task]\nmode = \"goto\"\n";
    protocol::scenario::parse("line-tracking", src).expect("built-in scenario")
}

/// Track the line y = `offset` (the robot starts on y = 0 with the box in front) for
/// 1.2 m at 3 cm/s, with or without (2.57), on the default solver (the condensed one).
pub fn run(offset: f64, constrained: bool) -> LineRun {
    run_with(offset, constrained, QpSolver::Condensed)
}

/// [`run`] with the LTV MPC's QP taken by `solver`.
pub fn run_with(offset: f64, constrained: bool, solver: QpSolver) -> LineRun {
    let sc = scenario();
    let mut plant = Plant::new(&sc);
    let drive = sc.robot_model.diff_drive();
    let outline = sc.objects[0].shape.outline();
    let ls = LimitSurface::of_footprint(&outline, sc.objects[0].mass, sc.objects[0].floor_friction);
    let lim = curvature_limits(&LineContact::on_side(&outline, 3, 0.07, 0.05, 0.5), &ls).expect("a stable side");
    let margin = 1.5;
    let mut mpc = LtvMpc::new(MpcParams {
        ts: sc.time.tick_s,
        wheel_speed_max: drive.max_speed() * 0.9,
        axle_length: drive.axle_length,
        solver,
        ..MpcParams::default()
    });
    // Close the 1.7 cm gap to the box first, straight.
    let (l, r) = drive.wheels(0.02, 0.0);
    for _ in 0..10 {
        plant.set_command(0, l, r);
        plant.step();
    }
    let f = plant.frame();
    let x0 = f.robots[0].pose.x;
    let line: Vec<[f64; 2]> = (0..=120).map(|i| [x0 + 0.01 * i as f64, offset]).collect();
    let traj = Trajectory::along(&line, 0.03, 0.1, sc.time.tick_s, false);
    let mut cmd = (0.0, 0.0);
    let (mut slip, mut angle) = (0.0f64, 0.0f64);
    let (mut robot, mut object) = (Vec::new(), Vec::new());
    let steps = ((traj.duration() + 3.0) / sc.time.tick_s) as usize;
    for k in 0..steps {
        let f = plant.frame();
        let (rp, op) = (&f.robots[0].pose, &f.objects[0].pose);
        let (s, c) = rp.theta.sin_cos();
        let y_or = -s * (op.x - rp.x) + c * (op.y - rp.y);
        slip = slip.max(y_or.abs());
        angle = angle.max(wrap_angle(op.theta - rp.theta).abs());
        robot.push([rp.x, rp.y]);
        object.push([op.x, op.y]);
        let push =
            constrained.then_some(PushConstraint { r_plus: lim.plus * margin, r_minus: lim.minus * margin, y_or });
        let out = mpc.step(&[rp.x, rp.y, rp.theta, cmd.0, cmd.1], &traj, k as f64 * sc.time.tick_s, push, &[]);
        let (l, r) = drive.wheels(out.v, out.omega);
        let (l, r) = drive.saturate(l, r);
        cmd = drive.unicycle(l, r);
        plant.set_command(0, l, r);
        plant.step();
    }
    let f = plant.frame();
    LineRun {
        offset_m: offset,
        constrained,
        max_contact_slip_m: slip,
        max_contact_angle_rad: angle,
        final_line_error_m: (f.objects[0].pose.y - offset).abs(),
        robot,
        object,
    }
}

/// The four runs of the check: offsets ±`offset`, with and without (2.57).
pub fn all(offset: f64, solver: QpSolver) -> Vec<LineRun> {
    let mut v = Vec::new();
    for constrained in [true, false] {
        for o in [offset, -offset] {
            v.push(run_with(o, constrained, solver));
        }
    }
    v
}

pub fn table(runs: &[LineRun]) -> String {
    let mut t = String::from(
        "| line offset [m] | pushing constraint (2.57) | largest contact slip |y_or| [m] | largest box–robot angle [rad] | box off the line at the end [m] |\n|---|---|---|---|---|\n",
    );
    for r in runs {
        t += &format!(
            "| {:+.2} | {} | {:.4} | {:.3} | {:.4} |\n",
            r.offset_m,
            if r.constrained { "on" } else { "off" },
            r.max_contact_slip_m,
            r.max_contact_angle_rad,
            r.final_line_error_m
        );
    }
    t
}

/// Fig. 2.20-style plot: robot (thin) and box (thick) paths, constrained runs in blue,
/// unconstrained in red, the lines dashed grey.
pub fn svg(path: &Path, runs: &[LineRun]) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::new(path, (900, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Line tracking in contact (thesis §2.4.7): with (blue) and without (red) the pushing constraint",
            ("sans-serif", 16),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(-0.05..1.45, -0.12..0.12)?;
    chart.configure_mesh().x_desc("x [m]").y_desc("y [m]").draw()?;
    for r in runs {
        let c = if r.constrained { BLUE } else { RED };
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, r.offset_m), (1.4, r.offset_m)],
            RGBColor(150, 150, 150).stroke_width(1),
        )))?;
        chart.draw_series(std::iter::once(PathElement::new(
            r.robot.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(),
            c.mix(0.5).stroke_width(1),
        )))?;
        chart.draw_series(std::iter::once(PathElement::new(
            r.object.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(),
            c.stroke_width(2),
        )))?;
    }
    root.present()?;
    Ok(())
}
