//! SVG plots of a run: robot and object trajectories over the arena.

use crate::recorder::Trajectories;
use mechanics::geometry::transform;
use plotters::prelude::*;
use protocol::scenario::Scenario;
use std::path::Path;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// At most this many points per path: a 30 000-tick run would otherwise make a
/// multi-megabyte SVG of sub-pixel segments.
const MAX_POINTS: usize = 1500;

fn thin<T: Copy>(path: &[T]) -> Vec<T> {
    let step = path.len().div_ceil(MAX_POINTS).max(1);
    let mut v: Vec<T> = path.iter().step_by(step).copied().collect();
    if let Some(last) = path.last() {
        if !(path.len() - 1).is_multiple_of(step) {
            v.push(*last);
        }
    }
    v
}

/// Trajectory plot (thesis Fig. 4.10 style): arena, obstacles, robot paths from start
/// (circle) to end (filled), goals (crosses), swarm targets (circles of the tolerance),
/// and on top the objects at start (light), along the way (faint) and at the end (dark)
/// with their centre paths.
pub fn trajectories_svg(path: &Path, sc: &Scenario, tr: &Trajectories) -> Result<(), Error> {
    let [x0, x1] = sc.arena.x;
    let [y0, y1] = sc.arena.y;
    let width = 900u32;
    let height = ((width as f64 - 80.0) * (y1 - y0) / (x1 - x0) + 90.0).clamp(200.0, 2000.0) as u32;
    let root = SVGBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{} (seed {})", sc.name, sc.seed), ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart.configure_mesh().x_desc("x [m]").y_desc("y [m]").light_line_style(WHITE.mix(0.0)).draw()?;
    let grey = RGBColor(120, 120, 120);
    for o in &sc.obstacles {
        let pts: Vec<(f64, f64)> = o.outline().iter().map(|p| (p[0], p[1])).collect();
        chart.draw_series(std::iter::once(Polygon::new(pts, grey.mix(0.6).filled())))?;
    }
    if let protocol::scenario::TaskSpec::Push { object, target, .. } = &sc.task {
        if let Some(o) = sc.objects.get(*object as usize) {
            let mut pts: Vec<(f64, f64)> =
                transform(&o.shape.outline(), target[0], target[1], target[2]).iter().map(|p| (p[0], p[1])).collect();
            pts.push(pts[0]);
            chart.draw_series(std::iter::once(PathElement::new(pts, BLACK.stroke_width(1))))?;
        }
    }
    for (i, r) in sc.robots.iter().enumerate() {
        let c = Palette99::pick(i).to_rgba();
        let path = thin(tr.robots.get(i).map_or(&[][..], |p| &p[..]));
        chart.draw_series(std::iter::once(PathElement::new(
            path.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(),
            c.stroke_width(2),
        )))?;
        chart.draw_series(std::iter::once(Circle::new((r.pose[0], r.pose[1]), 4, c.stroke_width(1))))?;
        if let Some(p) = path.last() {
            chart.draw_series(std::iter::once(Circle::new((p[0], p[1]), 4, c.filled())))?;
        }
        if let Some(g) = r.goal {
            chart.draw_series(std::iter::once(Cross::new((g.x, g.y), 5, BLACK.stroke_width(1))))?;
        }
    }
    // Swarm targets: the circles the object's centre must enter.
    if let protocol::scenario::TaskSpec::Swarm { targets, tolerance_m, .. } = &sc.task {
        for t in targets {
            let circle = mechanics::shapes::ellipse(*tolerance_m, *tolerance_m, 36);
            let ring: Vec<(f64, f64)> =
                circle.iter().chain(circle.first()).map(|p| (t[0] + p[0], t[1] + p[1])).collect();
            chart.draw_series(std::iter::once(PathElement::new(ring, BLACK.stroke_width(1))))?;
        }
    }
    // Objects last, over the robots' paths.
    for (i, o) in sc.objects.iter().enumerate() {
        let out = o.shape.outline();
        let path = thin(tr.objects.get(i).map_or(&[][..], |p| &p[..]));
        let draw = |pose: [f64; 3], alpha: f64, chart: &mut ChartContext<_, _>| -> Result<(), Error> {
            let mut pts: Vec<(f64, f64)> =
                transform(&out, pose[0], pose[1], pose[2]).iter().map(|p| (p[0], p[1])).collect();
            pts.push(pts[0]);
            chart.draw_series(std::iter::once(PathElement::new(pts, RED.mix(alpha).stroke_width(2))))?;
            Ok(())
        };
        draw(o.pose, 0.3, &mut chart)?;
        // The object along its path, faintly, as in Fig. 4.10.
        for pose in path.iter().step_by(path.len().div_ceil(25).max(1)) {
            draw(*pose, 0.15, &mut chart)?;
        }
        if let Some(last) = path.last() {
            draw(*last, 1.0, &mut chart)?;
        }
        chart.draw_series(std::iter::once(PathElement::new(
            path.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(),
            RED.stroke_width(3),
        )))?;
    }
    // Planned object paths (thesis Fig. 2.27–2.30: the reference in orange),
    // over the object's actual path; a team task's reference is its trajectory.
    let orange = RGBColor(255, 140, 0);
    if let protocol::scenario::TaskSpec::Team(t) = &sc.task {
        if let Some(o) = sc.objects.get(t.object as usize) {
            let tr = t.trajectory.trajectory();
            let n = 200;
            let pts: Vec<(f64, f64)> = (0..=n)
                .map(|k| {
                    let (x, _) = tr.world(o.pose, tr.duration_s * f64::from(k) / f64::from(n));
                    (x[0], x[1])
                })
                .collect();
            chart.draw_series(std::iter::once(PathElement::new(pts, orange.stroke_width(2))))?;
        }
    }
    for r in &tr.references {
        chart.draw_series(std::iter::once(PathElement::new(
            r.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(),
            orange.stroke_width(2),
        )))?;
    }
    root.present()?;
    Ok(())
}

/// Lines over time on one chart: `(label, points)` each.
pub fn time_series_svg(
    path: &Path,
    title: &str,
    y_desc: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<(), Error> {
    let t_end = series.iter().flat_map(|(_, p)| p.last().map(|q| q.0)).fold(1e-3, f64::max);
    let (lo, hi) = series
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.1))
        .fold((0.0f64, 1e-6f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let pad = 0.05 * (hi - lo);
    let root = SVGBackend::new(path, (900, 400)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))?;
    chart.configure_mesh().x_desc("t [s]").y_desc(y_desc).draw()?;
    for (i, (label, pts)) in series.iter().enumerate() {
        let c = Palette99::pick(i).to_rgba();
        chart
            .draw_series(std::iter::once(PathElement::new(thin(pts), c.stroke_width(2))))?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], c.stroke_width(2)));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}

/// A track run's figures: the tracking error over time (thesis Figs. 2.10, 2.14, 2.16) in
/// `tracking.svg`, each wheel's longitudinal slip (Figs. 2.12–2.13, 2.15, 2.17) in
/// `slip.svg`, and with a pushed object its centre across the robot's heading (Fig. 2.21)
/// in `object.svg`.
pub fn track_svgs(dir: &Path, sc: &Scenario, tr: &Trajectories) -> Result<(), Error> {
    let title = |what: &str| format!("{} (seed {}): {what}", sc.name, sc.seed);
    let err: Vec<(f64, f64)> = tr.track.iter().map(|s| (s.t, s.error)).collect();
    time_series_svg(&dir.join("tracking.svg"), &title("position error"), "error [m]", &[("robot".into(), err)])?;
    let object: Vec<(f64, f64)> = tr.track.iter().filter_map(|s| s.object_y.map(|y| (s.t, y))).collect();
    if !object.is_empty() {
        time_series_svg(
            &dir.join("object.svg"),
            &title("object across the robot's heading"),
            "y in the robot's frame [m]",
            &[("object".into(), object)],
        )?;
    }
    let wheel = |k: usize| tr.track.iter().map(|s| (s.t, s.slip[k])).collect::<Vec<_>>();
    time_series_svg(
        &dir.join("slip.svg"),
        &title("rim speed minus axle speed"),
        "slip [m/s]",
        &[("left wheel".into(), wheel(0)), ("right wheel".into(), wheel(1))],
    )
}

/// Contact forces over time (thesis Figs. 3.13–3.17, bottom): each robot's force on the
/// object, N, from the plant's contact forces in the frames.
pub fn forces_svg(path: &Path, sc: &Scenario, tr: &Trajectories) -> Result<(), Error> {
    let series = thin(&tr.contact_forces.iter().map(|(t, _)| *t).enumerate().collect::<Vec<_>>());
    let t_end = tr.contact_forces.last().map_or(1.0, |(t, _)| t.max(1e-3));
    let f_max = tr.contact_forces.iter().flat_map(|(_, f)| f.iter().copied()).fold(0.1, f64::max) * 1.1;
    let root = SVGBackend::new(path, (900, 400)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{} (seed {}): contact forces", sc.name, sc.seed), ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_end, 0.0..f_max)?;
    chart.configure_mesh().x_desc("t [s]").y_desc("|f| [N]").draw()?;
    for i in 0..sc.robots.len() {
        let c = Palette99::pick(i).to_rgba();
        let pts: Vec<(f64, f64)> =
            series.iter().filter_map(|(k, t)| tr.contact_forces[*k].1.get(i).map(|f| (*t, *f))).collect();
        chart
            .draw_series(std::iter::once(PathElement::new(pts, c.stroke_width(2))))?
            .label(format!("robot {i}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], c.stroke_width(2)));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}
