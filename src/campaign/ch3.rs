//! The chapter-3 campaign's analysis (thesis §3.1.5): Table 3.1 (the compatibility
//! test against the runs' outcomes, with Fisher's exact test), the Wilcoxon rank-sum
//! test of δ by the test's verdict, and Table 3.2 (each index against E over the
//! successful runs, Pearson and Spearman), each with its n, beside the thesis's numbers.

use super::hypothesis::{pearson, rank_sum, spearman, Confusion};
use super::{metric, Row};
use std::fmt::Write;

/// One team run's figures.
struct Team {
    compatible: bool,
    success: bool,
    delta: f64,
    energy: f64,
    indices: [f64; 5],
}

const INDICES: [(&str, &str); 5] = [
    ("I_D", "i_d"),
    ("I_E", "i_e"),
    ("I_G", "i_g"),
    ("MHD (angle)", "mhd"),
    ("MHD (cosine, as printed)", "mhd_cosine"),
];

fn runs(rows: &[Row]) -> Vec<Team> {
    rows.iter()
        .filter_map(|r| r.outcome.as_ref().ok())
        .filter_map(|o| {
            Some(Team {
                compatible: metric(o, "compatible")? > 0.5,
                success: o.summary.success,
                delta: metric(o, "team_delta")?,
                energy: metric(o, "team_energy_n")?,
                indices: INDICES.map(|(_, k)| metric(o, k).unwrap_or(f64::NAN)),
            })
        })
        .collect()
}

/// The figure of δ by the test's verdict (§3.1.5, beside the rank-sum test): one box
/// per verdict over all its runs, the successful ones as dots and the failed ones as red
/// crosses. `None` when the campaign has no judged team runs.
pub fn delta_plot(path: &std::path::Path, rows: &[Row]) -> Option<Result<(), String>> {
    let t = runs(rows);
    if t.is_empty() {
        return None;
    }
    let group = |compatible: bool, label: &str| {
        let of = |success: bool| -> Vec<f64> {
            t.iter().filter(|r| r.compatible == compatible && r.success == success).map(|r| r.delta).collect()
        };
        let boxed: Vec<f64> = t.iter().filter(|r| r.compatible == compatible).map(|r| r.delta).collect();
        super::plot::BoxGroup {
            label: format!("{label} (n = {})", boxed.len()),
            boxed,
            dots: of(true),
            crosses: of(false),
        }
    };
    let groups = [group(false, "test fail"), group(true, "test pass")];
    let caption = "δ (3.2) by the compatibility test's verdict (dots: kept contact; crosses: lost it)";
    Some(super::plot::boxes(path, caption, "δ", &groups).map_err(|e| format!("δ plot: {e}")))
}

/// ch3-tables.md, when the campaign has team runs.
pub fn tables(rows: &[Row]) -> Option<String> {
    let t = runs(rows);
    if t.is_empty() {
        return None;
    }
    let mut c = Confusion::default();
    for r in &t {
        match (r.success, r.compatible) {
            (false, false) => c.failed_incompatible += 1,
            (false, true) => c.failed_compatible += 1,
            (true, false) => c.succeeded_incompatible += 1,
            (true, true) => c.succeeded_compatible += 1,
        }
    }
    let mut s = String::new();
    let _ = writeln!(s, "### Table 3.1: the compatibility test against the outcome (n = {})\n", c.n());
    let _ = writeln!(s, "| manipulation | test fail | test pass | total |\n|---|---|---|---|");
    let _ = writeln!(
        s,
        "| failed | {} | {} | {} |",
        c.failed_incompatible,
        c.failed_compatible,
        c.failed_incompatible + c.failed_compatible
    );
    let _ = writeln!(
        s,
        "| succeeded | {} | {} | {} |",
        c.succeeded_incompatible,
        c.succeeded_compatible,
        c.succeeded_incompatible + c.succeeded_compatible
    );
    let _ = writeln!(
        s,
        "| total | {} | {} | {} |\n",
        c.failed_incompatible + c.succeeded_incompatible,
        c.failed_compatible + c.succeeded_compatible,
        c.n()
    );
    let _ = writeln!(
        s,
        "Accuracy {:.1} % ({}/{}; thesis 89.2 %, 214/240); Fisher's exact test, two-sided: p = {:.3e} (thesis 3.2e-20).\n",
        100.0 * c.accuracy(),
        c.failed_incompatible + c.succeeded_compatible,
        c.n(),
        c.fisher_p()
    );
    let (pass, fail): (Vec<f64>, Vec<f64>) = {
        let pass = t.iter().filter(|r| r.compatible).map(|r| r.delta).collect();
        let fail = t.iter().filter(|r| !r.compatible).map(|r| r.delta).collect();
        (pass, fail)
    };
    let med = |v: &[f64]| {
        let mut v = v.to_vec();
        mechanics::stats::median_p99(&mut v).0
    };
    match rank_sum(&fail, &pass) {
        Some((u, p)) => {
            let _ = writeln!(
                s,
                "Wilcoxon rank-sum test of δ by the test's verdict: n = {} (fail) and {} (pass), median δ {:.3} and {:.3}, U = {u:.0}, p = {p:.3e} (thesis 1.66e-15).\n",
                fail.len(),
                pass.len(),
                med(&fail),
                med(&pass)
            );
        }
        None => {
            let _ = writeln!(s, "Wilcoxon rank-sum test of δ: not computable (a group is empty).\n");
        }
    }
    let ok: Vec<&Team> = t.iter().filter(|r| r.success).collect();
    let _ = writeln!(s, "### Table 3.2: the indices against E over the successful runs (n = {})\n", ok.len());
    let _ = writeln!(s, "| index | Pearson r | p | Spearman ρ | p |\n|---|---|---|---|---|");
    let e: Vec<f64> = ok.iter().map(|r| r.energy).collect();
    for (k, (name, _)) in INDICES.iter().enumerate() {
        let x: Vec<f64> = ok.iter().map(|r| r.indices[k]).collect();
        let finite: Vec<(f64, f64)> =
            x.iter().zip(&e).filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(a, b)| (*a, *b)).collect();
        let (xs, es): (Vec<f64>, Vec<f64>) = finite.iter().copied().unzip();
        let cell = |v: Option<(f64, f64)>| v.map_or("–|–".to_string(), |(r, p)| format!("{r:.4}|{p:.4}"));
        let _ =
            writeln!(s, "| {name} (n = {}) | {} | {} |", xs.len(), cell(pearson(&xs, &es)), cell(spearman(&xs, &es)));
    }
    let _ = writeln!(
        s,
        "\nThesis (n = 38 by its p-values): I_D r = -0.1697, I_E -0.1321, I_G -0.0604, MHD -0.3717 (p = 0.022)."
    );
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(compatible: Option<bool>, success: bool, delta: f64) -> Row {
        let metrics = protocol::Metrics {
            compatible: compatible.map(u8::from),
            team_delta: Some(delta),
            team_energy_n: Some(1.0),
            ..Default::default()
        };
        crate::campaign::test_row("t", 3, success, 10.0, metrics)
    }

    #[test]
    fn delta_is_drawn_by_the_verdict_with_each_outcome_marked() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.svg");
        assert!(delta_plot(&path, &[row(None, true, 0.1)]).is_none(), "no judged team run, no figure");
        let rows = [row(Some(true), true, 0.2), row(Some(true), false, 0.9), row(Some(false), false, 1.5)];
        delta_plot(&path, &rows).unwrap().unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(svg.contains("test fail (n = 1)") && svg.contains("test pass (n = 2)"), "{svg}");
        // One successful run: one dot; the two failed runs are crosses.
        assert_eq!(svg.matches("<circle").count(), 1);
    }
}
