//! The campaign's box plots: times by scenario (thesis Fig. 4.8), and δ by the
//! compatibility test's verdict (§3.1.5).

use super::{metric, Row};
use crate::launcher::RunOutcome;
use plotters::prelude::*;
use std::path::Path;

fn quartiles(v: &mut [f64]) -> [f64; 5] {
    use mechanics::stats::quantile;
    [quantile(v, 0.0), quantile(v, 0.25), quantile(v, 0.5), quantile(v, 0.75), quantile(v, 1.0)]
}

/// One box of a box plot: the values it summarises, and the points drawn over it (black
/// dots, red crosses).
pub struct BoxGroup {
    pub label: String,
    pub boxed: Vec<f64>,
    pub dots: Vec<f64>,
    pub crosses: Vec<f64>,
}

/// Box plot of the time to reach every target per scenario; failed runs drawn as red
/// crosses at their time limit.
pub fn box_plot(path: &Path, title: &str, rows: &[Row]) -> Result<(), Box<dyn std::error::Error>> {
    let mut names: Vec<String> = Vec::new();
    for r in rows {
        if !names.contains(&r.scenario) {
            names.push(r.scenario.clone());
        }
    }
    let time = |o: &RunOutcome| metric(o, "total_time_s").unwrap_or(o.summary.sim_time_s);
    let groups: Vec<BoxGroup> = names
        .into_iter()
        .map(|n| {
            let runs = || rows.iter().filter(|r| r.scenario == n).filter_map(|r| r.outcome.as_ref().ok());
            let ok: Vec<f64> = runs().filter(|o| o.summary.success).map(time).collect();
            let crosses = runs().filter(|o| !o.summary.success).map(time).collect();
            BoxGroup { label: n, boxed: ok.clone(), dots: ok, crosses }
        })
        .collect();
    boxes(path, &format!("{title}: time to reach every target"), "time [s]", &groups)
}

/// A box plot of `groups` side by side (quartiles and whiskers to the extremes), each
/// group's points over its box.
pub fn boxes(path: &Path, caption: &str, y_desc: &str, groups: &[BoxGroup]) -> Result<(), Box<dyn std::error::Error>> {
    let all = || groups.iter().flat_map(|g| g.boxed.iter().chain(&g.dots).chain(&g.crosses));
    let ymax = all().copied().fold(1.0, f64::max) * 1.1;
    let width = (120 + 70 * groups.len() as u32).max(500);
    let root = SVGBackend::new(path, (width, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let labels: Vec<String> = groups.iter().map(|g| g.label.clone()).collect();
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 18))
        .margin(15)
        .x_label_area_size(110)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.5f64..(groups.len() as f64 - 0.5), 0.0..ymax)?;
    chart
        .configure_mesh()
        .x_labels(groups.len())
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .x_label_style(("sans-serif", 11).into_font().transform(FontTransform::Rotate90))
        .y_desc(y_desc)
        .draw()?;
    for (i, g) in groups.iter().enumerate() {
        let x = i as f64;
        if !g.boxed.is_empty() {
            let [lo, q1, med, q3, hi] = quartiles(&mut g.boxed.clone());
            let blue = RGBColor(40, 90, 200);
            chart
                .draw_series(std::iter::once(Rectangle::new([(x - 0.3, q1), (x + 0.3, q3)], blue.mix(0.3).filled())))?;
            chart.draw_series(std::iter::once(Rectangle::new([(x - 0.3, q1), (x + 0.3, q3)], blue.stroke_width(1))))?;
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x - 0.3, med), (x + 0.3, med)],
                blue.stroke_width(3),
            )))?;
            chart.draw_series(std::iter::once(PathElement::new(vec![(x, lo), (x, q1)], blue.stroke_width(1))))?;
            chart.draw_series(std::iter::once(PathElement::new(vec![(x, q3), (x, hi)], blue.stroke_width(1))))?;
        }
        chart.draw_series(g.dots.iter().map(|&y| Circle::new((x, y), 3, BLACK.filled())))?;
        chart.draw_series(g.crosses.iter().map(|&y| Cross::new((x, y), 6, RED.stroke_width(2))))?;
    }
    root.present()?;
    Ok(())
}
