//! The campaign's box plot (thesis Fig. 4.8).

use super::{metric, Row};
use crate::launcher::RunOutcome;
use plotters::prelude::*;
use std::path::Path;

fn quartiles(v: &mut [f64]) -> [f64; 5] {
    use mechanics::stats::quantile;
    [quantile(v, 0.0), quantile(v, 0.25), quantile(v, 0.5), quantile(v, 0.75), quantile(v, 1.0)]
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
    let ymax = rows.iter().filter_map(|r| r.outcome.as_ref().ok()).map(time).fold(1.0, f64::max) * 1.1;
    let width = (120 + 70 * names.len() as u32).max(500);
    let root = SVGBackend::new(path, (width, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let labels = names.clone();
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{title}: time to reach every target"), ("sans-serif", 18))
        .margin(15)
        .x_label_area_size(110)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.5f64..(names.len() as f64 - 0.5), 0.0..ymax)?;
    chart
        .configure_mesh()
        .x_labels(names.len())
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .x_label_style(("sans-serif", 11).into_font().transform(FontTransform::Rotate90))
        .y_desc("time [s]")
        .draw()?;
    for (i, n) in names.iter().enumerate() {
        let x = i as f64;
        let mut ok: Vec<f64> = rows
            .iter()
            .filter(|r| &r.scenario == n)
            .filter_map(|r| r.outcome.as_ref().ok())
            .filter(|o| o.summary.success)
            .map(time)
            .collect();
        let failed: Vec<f64> = rows
            .iter()
            .filter(|r| &r.scenario == n)
            .filter_map(|r| r.outcome.as_ref().ok())
            .filter(|o| !o.summary.success)
            .map(time)
            .collect();
        if !ok.is_empty() {
            let pts = ok.clone();
            let [lo, q1, med, q3, hi] = quartiles(&mut ok);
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
            chart.draw_series(pts.iter().map(|&y| Circle::new((x, y), 3, BLACK.filled())))?;
        }
        chart.draw_series(failed.iter().map(|&y| Cross::new((x, y), 6, RED.stroke_width(2))))?;
    }
    root.present()?;
    Ok(())
}
