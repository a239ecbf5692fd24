//! Hypothesis tests of the chapter-3 campaign (thesis §3.1.4–§3.1.5, Tables 3.1 and
//! 3.2) over statrs: Fisher's exact test on the test × outcome table (summed here: see
//! [`Confusion::fisher_p`]), the Wilcoxon
//! rank-sum test of δ by test result (as Mann–Whitney U, which it is), and Pearson's
//! and Spearman's correlations with their two-sided p-values from Student's t with
//! n − 2 degrees of freedom (MATLAB's `corr`, which the thesis used: it reproduces
//! Table 3.2's p-values, at n = 38).

use statrs::distribution::{ContinuousCDF, StudentsT};
use statrs::function::gamma::ln_gamma;
use statrs::stats_tests::mannwhitneyu::{mannwhitneyu, MannWhitneyUMethod};
use statrs::stats_tests::{fishers_exact, Alternative};

/// A 2 × 2 table, rows the run's outcome (failed, succeeded), columns the test's verdict
/// (incompatible, compatible): [[a, b], [c, d]] as in Table 3.1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Confusion {
    pub failed_incompatible: u64,
    pub failed_compatible: u64,
    pub succeeded_incompatible: u64,
    pub succeeded_compatible: u64,
}

impl Confusion {
    pub fn n(&self) -> u64 {
        self.failed_incompatible + self.failed_compatible + self.succeeded_incompatible + self.succeeded_compatible
    }
    /// The share of runs the test predicted (failed and incompatible, or succeeded and
    /// compatible).
    pub fn accuracy(&self) -> f64 {
        (self.failed_incompatible + self.succeeded_compatible) as f64 / self.n().max(1) as f64
    }
    /// Fisher's exact test, two-sided: the sum of the hypergeometric probabilities of
    /// every table with the same margins that is no more likely than this one (scipy's
    /// and MATLAB's definition), each term in log space from ln Γ.
    ///
    /// Hand-written: statrs 0.19's `fishers_exact` gives −5.3e−14 for Table 3.1, whose p
    /// is 3.2e−20 (its two-sided sum cancels in double precision); the test below holds
    /// both to the exact value.
    pub fn fisher_p(&self) -> f64 {
        let (a, b, c, d) =
            (self.failed_incompatible, self.failed_compatible, self.succeeded_incompatible, self.succeeded_compatible);
        let (r1, c1, n) = (a + b, a + c, a + b + c + d);
        let ln_choose =
            |n: u64, k: u64| ln_gamma(n as f64 + 1.0) - ln_gamma(k as f64 + 1.0) - ln_gamma((n - k) as f64 + 1.0);
        // P(X = x) for the top-left cell, margins fixed.
        let ln_p = |x: u64| ln_choose(c1, x) + ln_choose(n - c1, r1 - x) - ln_choose(n, r1);
        let observed = ln_p(a);
        let (lo, hi) = (r1.saturating_sub(n - c1), r1.min(c1));
        let p: f64 = (lo..=hi).map(ln_p).filter(|l| *l <= observed + 1e-7).map(f64::exp).sum();
        p.min(1.0)
    }

    /// statrs's two-sided Fisher p, for the comparison in the tests.
    pub fn fisher_p_statrs(&self) -> f64 {
        let t =
            [self.failed_incompatible, self.failed_compatible, self.succeeded_incompatible, self.succeeded_compatible];
        fishers_exact(&t, Alternative::TwoSided).unwrap_or(f64::NAN)
    }
}

/// The Wilcoxon rank-sum (Mann–Whitney U) test, two-sided, normal approximation with a
/// continuity correction and ties accounted for (MATLAB's `ranksum` for samples this
/// large). Returns (U of `x`, p).
///
/// Hand-written on statrs's normal distribution: statrs's `mannwhitneyu` takes the p as
/// 2(1 − Φ(|z|)), which is 0 beyond |z| ≈ 8.3 (the campaign's δ gives such z), while
/// 2Φ(−|z|) keeps its digits; the tests hold the two equal where both are exact.
pub fn rank_sum(x: &[f64], y: &[f64]) -> Option<(f64, f64)> {
    let (n1, n2) = (x.len() as f64, y.len() as f64);
    if x.is_empty() || y.is_empty() {
        return None;
    }
    let all: Vec<f64> = x.iter().chain(y).copied().collect();
    let r = ranks(&all);
    let u = r[..x.len()].iter().sum::<f64>() - n1 * (n1 + 1.0) / 2.0;
    let n = n1 + n2;
    let mut sorted = all.clone();
    sorted.sort_by(f64::total_cmp);
    let mut ties = 0.0;
    let mut i = 0;
    while i < sorted.len() {
        let j = sorted[i..].iter().take_while(|v| **v == sorted[i]).count();
        ties += (j as f64).powi(3) - j as f64;
        i += j;
    }
    let sigma = (n1 * n2 / 12.0 * ((n + 1.0) - ties / (n * (n - 1.0)))).sqrt();
    let d = u - n1 * n2 / 2.0;
    let z = (d.abs() - 0.5).max(0.0) / sigma;
    let p = 2.0 * statrs::distribution::Normal::standard().cdf(-z);
    Some((u, p.min(1.0)))
}

/// statrs's Mann–Whitney U test (two-sided, asymptotic, continuity-corrected), for the
/// comparison in the tests.
pub fn rank_sum_statrs(x: &[f64], y: &[f64]) -> Option<(f64, f64)> {
    mannwhitneyu(x, y, MannWhitneyUMethod::AsymptoticInclContinuityCorrection, Alternative::TwoSided).ok()
}

/// Pearson's r and its two-sided p (t = r √((n − 2)/(1 − r²)), n − 2 degrees of freedom).
pub fn pearson(x: &[f64], y: &[f64]) -> Option<(f64, f64)> {
    let n = x.len();
    if n != y.len() || n < 3 {
        return None;
    }
    let (mx, my) = (x.iter().sum::<f64>() / n as f64, y.iter().sum::<f64>() / n as f64);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx).powi(2);
        syy += (b - my).powi(2);
    }
    if sxx == 0.0 || syy == 0.0 {
        return None;
    }
    let r = (sxy / (sxx * syy).sqrt()).clamp(-1.0, 1.0);
    Some((r, correlation_p(r, n)))
}

/// The two-sided p of a correlation r over n pairs (Student's t, n − 2 degrees of freedom).
pub fn correlation_p(r: f64, n: usize) -> f64 {
    if r.abs() >= 1.0 {
        return 0.0;
    }
    let df = n as f64 - 2.0;
    let t = r * (df / (1.0 - r * r)).sqrt();
    match StudentsT::new(0.0, 1.0, df) {
        Ok(d) => 2.0 * (1.0 - d.cdf(t.abs())),
        Err(_) => f64::NAN,
    }
}

/// Ranks with ties averaged (1-based).
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|a, b| v[*a].total_cmp(&v[*b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for k in i..=j {
            r[idx[k]] = avg;
        }
        i = j + 1;
    }
    r
}

/// Spearman's ρ (Pearson's r of the ranks) and its two-sided p by the same t
/// approximation (as scipy's `spearmanr`).
pub fn spearman(x: &[f64], y: &[f64]) -> Option<(f64, f64)> {
    pearson(&ranks(x), &ranks(y))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_3_1_gives_the_thesis_fisher_p_and_accuracy() {
        // Thesis Table 3.1: 181 / 8 / 18 / 33; p = 3.21869e−20 (exact hypergeometric sum).
        let t = Confusion {
            failed_incompatible: 181,
            failed_compatible: 8,
            succeeded_incompatible: 18,
            succeeded_compatible: 33,
        };
        assert_eq!(t.n(), 240);
        assert!((t.accuracy() - 214.0 / 240.0).abs() < 1e-15);
        let p = t.fisher_p();
        assert!((p / 3.21869e-20 - 1.0).abs() < 1e-4, "{p:e}");
        // statrs is off by cancellation here (why fisher_p sums the terms itself).
        assert!((t.fisher_p_statrs() - 3.21869e-20).abs() > 1e-15);
        // On a small table (statrs's doc example) the two agree.
        let small = Confusion {
            failed_incompatible: 3,
            failed_compatible: 5,
            succeeded_incompatible: 4,
            succeeded_compatible: 50,
        };
        assert!((small.fisher_p() - small.fisher_p_statrs()).abs() < 1e-9);
    }

    #[test]
    fn table_3_2_p_values_come_back_at_n_38() {
        // The thesis's r and p (Table 3.2), reproduced by Student's t at n = 38.
        for (r, p) in [(-0.1697, 0.3085), (-0.1321, 0.4293), (-0.0604, 0.7186), (-0.37172, 0.021568)] {
            let got = correlation_p(r, 38);
            assert!((got - p).abs() < 2e-4, "r {r}: p {got} vs {p}");
        }
        // Hand-worked: perfectly linear data, r = 1; and r of a known set.
        let (r, p) = pearson(&[1.0, 2.0, 3.0, 4.0], &[2.0, 4.0, 6.0, 8.0]).unwrap();
        assert!((r - 1.0).abs() < 1e-12 && p == 0.0);
        let (r, _) = pearson(&[1.0, 2.0, 3.0, 4.0, 5.0], &[2.0, 1.0, 4.0, 3.0, 5.0]).unwrap();
        assert!((r - 0.8).abs() < 1e-12, "{r}");
        // Spearman is Pearson on ranks: a monotone but non-linear relation gives 1.
        let (rho, _) = spearman(&[1.0, 2.0, 3.0, 4.0], &[1.0, 8.0, 27.0, 64.0]).unwrap();
        assert!((rho - 1.0).abs() < 1e-12);
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]), vec![3.5, 1.0, 3.5, 2.0]);
    }

    #[test]
    fn rank_sum_separates_shifted_samples_and_not_equal_ones() {
        // scipy.stats.mannwhitneyu([19,22,16,29,24], [20,11,17,12]) gives U = 17
        // (its doc example; p = 0.11 asymptotic with continuity correction).
        let (u, p) = rank_sum(&[19.0, 22.0, 16.0, 29.0, 24.0], &[20.0, 11.0, 17.0, 12.0]).unwrap();
        assert_eq!(u, 17.0);
        assert!((p - 0.1111).abs() < 2e-3, "{p}");
        let a: Vec<f64> = (0..50).map(f64::from).collect();
        let b: Vec<f64> = (0..50).map(|i| f64::from(i) + 40.0).collect();
        assert!(rank_sum(&a, &b).unwrap().1 < 1e-10);
        assert!(rank_sum(&a, &a).unwrap().1 > 0.9);
        // The same as statrs with ties, where its p is not in the far tail.
        let (x, y) = ([1.0, 2.0, 2.0, 3.0, 5.0, 8.0, 8.0], [2.0, 4.0, 6.0, 7.0, 8.0, 9.0, 10.0, 12.0]);
        let (ours, theirs) = (rank_sum(&x, &y).unwrap(), rank_sum_statrs(&x, &y).unwrap());
        assert!((ours.0 - theirs.0).abs() < 1e-12 && (ours.1 - theirs.1).abs() < 1e-9, "{ours:?} vs {theirs:?}");
        // Two fully separated groups of 100: z ≈ 12.2, p ≈ 3e-34 — statrs says 0.
        let a: Vec<f64> = (0..100).map(f64::from).collect();
        let b: Vec<f64> = (0..100).map(|i| f64::from(i) + 1000.0).collect();
        let p = rank_sum(&a, &b).unwrap().1;
        assert!(p > 0.0 && p < 1e-30, "{p:e}");
        assert_eq!(rank_sum_statrs(&a, &b).unwrap().1, 0.0);
    }
}
