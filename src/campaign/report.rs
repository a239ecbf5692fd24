//! A campaign's report, to read in a browser: `report.md` (the tables, the box plot and a
//! line per run with links to its outputs) and `report.html`, the same rendered by
//! pulldown-cmark with the tables extension and a short stylesheet. Every link is
//! relative to the campaign's folder, so the folder can be moved or served as it is.

use super::{tables, Row};
use std::fmt::Write;
use std::path::Path;

const STYLE: &str = "body{font-family:system-ui,sans-serif;max-width:72rem;margin:2rem auto;padding:0 1rem;color:#222}\
table{border-collapse:collapse;margin:1rem 0;font-size:.9rem}th,td{border:1px solid #ccc;padding:.25rem .5rem;text-align:left}\
th{background:#f3f3f3}tr:nth-child(even) td{background:#fafafa}img{max-width:100%}code{background:#f3f3f3;padding:0 .2rem}";

/// The report's Markdown: what the campaign is, its tables, its figures, its runs.
pub fn markdown(name: &str, campaign_file: Option<&Path>, rows: &[Row]) -> String {
    let mut m = format!("# Campaign {name}\n\n");
    let ok = rows.iter().filter(|r| r.outcome.as_ref().is_ok_and(|o| o.summary.success)).count();
    let _ = writeln!(m, "{ok} of {} runs succeeded.", rows.len());
    if let Some(f) = campaign_file {
        let _ = writeln!(
            m,
            "Run again with `pushswarm campaign {} --out <folder>`; rebuild this report from the run folders with `--report-only`.",
            f.display()
        );
    }
    m += "\nThe data: [results.csv](results.csv) (what the runs did; the same over any transport), \
[timing.csv](timing.csv) (wall-clock figures).\n\n";
    m += "## Tables\n\n";
    m += &tables::table(rows);
    if rows.iter().any(|r| r.outcome.as_ref().is_ok_and(|o| super::metric(o, "compatible").is_some())) {
        m += "\n![δ by the compatibility test's verdict](ch3-delta.svg)\n";
    }
    m += "\n## Time to every target\n\n![box plot of the time to every target by scenario](times.svg)\n\n";
    m += "## Runs\n\n| run | result | simulated [s] | wall [s] | outputs |\n|---|---|---|---|---|\n";
    for r in rows {
        let dir = super::run_dir(&r.scenario, r.seed);
        let (result, sim, wall) = match &r.outcome {
            Ok(o) => {
                let s = &o.summary;
                let word = if s.interrupted {
                    "interrupted"
                } else if s.success {
                    "success"
                } else {
                    "**failure**"
                };
                (
                    format!("{word}: {}", escape(&s.reason)),
                    format!("{:.1}", s.sim_time_s),
                    format!("{:.1}", s.wall_time_s),
                )
            }
            Err(e) => (format!("**not run**: {}", escape(e)), "–".into(), "–".into()),
        };
        let links = if r.outcome.is_ok() {
            format!(
                "[trajectories]({dir}/trajectories.svg) · [summary]({dir}/summary.json) · [recording]({dir}/run.mcap)"
            )
        } else {
            String::new()
        };
        let _ = writeln!(m, "| {} seed {} | {result} | {sim} | {wall} | {links} |", r.scenario, r.seed);
    }
    m += "\nOpen a recording in Foxglove (File → Open local file → run.mcap; layout foxglove/pushswarm-layout.json).\n";
    m
}

/// Keeps a reason's text from breaking its table cell.
fn escape(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// The Markdown rendered as a standalone HTML page.
pub fn html(title: &str, markdown: &str) -> String {
    use pulldown_cmark::{Options, Parser};
    let mut body = String::new();
    pulldown_cmark::html::push_html(&mut body, Parser::new_ext(markdown, Options::ENABLE_TABLES));
    let title: String = title.chars().filter(|c| !matches!(c, '<' | '>' | '&')).collect();
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>Campaign {title}</title><style>{STYLE}</style></head>\n<body>\n{body}</body></html>\n"
    )
}

/// Writes `report.md` and `report.html` into `out`.
pub fn write(out: &Path, name: &str, campaign_file: Option<&Path>, rows: &[Row]) -> Result<(), String> {
    let md = markdown(name, campaign_file, rows);
    std::fs::write(out.join("report.md"), &md).map_err(|e| format!("cannot write report.md: {e}"))?;
    std::fs::write(out.join("report.html"), html(name, &md)).map_err(|e| format!("cannot write report.html: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::launcher::RunOutcome;

    #[test]
    fn the_report_holds_the_tables_figures_and_every_run() {
        let summary = |success: bool, reason: &str| protocol::RunSummary {
            interrupted: false,
            scenario: "s".into(),
            seed: 1,
            success,
            reason: reason.into(),
            sim_time_s: 12.5,
            wall_time_s: 1.0,
            ticks: 250,
            robots: 1,
            processes: Some(1),
            aborted: false,
            targets: Vec::new(),
            metrics: protocol::Metrics { total_time_s: success.then_some(12.5), ..Default::default() },
            run: String::new(),
            agent_events: Vec::new(),
            rejected_by_reason: Default::default(),
        };
        let row =
            |seed: u64, outcome: Result<RunOutcome, String>| Row { scenario: "s".into(), robots: 1, seed, outcome };
        let ok = |s| Ok(RunOutcome { summary: s, out_dir: Default::default(), stats: None, aborted: false });
        let rows = vec![
            row(1, ok(summary(true, "every robot at its goal"))),
            row(2, ok(summary(false, "time limit | 3 s"))),
            row(3, Err("not run".into())),
        ];
        let html = html("demo <x>", &markdown("demo", Some(Path::new("c.toml")), &rows));
        assert!(html.starts_with("<!DOCTYPE html>") && html.contains("<title>Campaign demo x</title>"));
        assert!(html.contains("<table>") && html.contains("<img src=\"times.svg\""), "tables and the box plot");
        assert!(html.contains("1 of 3 runs succeeded"));
        for link in ["s-s1/trajectories.svg", "s-s2/run.mcap", "results.csv"] {
            assert!(html.contains(&format!("href=\"{link}\"")), "no link to {link}");
        }
        assert!(!html.contains("s-s3/run.mcap"), "a run that did not run links nothing");
        assert!(html.contains("time limit | 3 s"), "a reason with a bar stays in its cell");
    }
}
