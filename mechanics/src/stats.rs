//! Sample statistics, one definition each for every report of the project: timing
//! figures (MPC solve times, round trips, benchmarks), run metrics and campaign tables.
//!
//! The median is the middle sample, or the mean of the middle two of an even count (the
//! 50 % quantile of [`quantile`]); percentiles for tails (p99) are by nearest rank, so a
//! p99 is always a sample that occurred.

/// The median of `v` (sorts `v` in place; infinite values sort last, so they count as
/// the largest); NaN for no samples.
pub fn median(v: &mut [f64]) -> f64 {
    quantile(v, 0.5)
}

/// The `q`-quantile of `v` by linear interpolation between the sorted samples (R's
/// type 7; sorts `v` in place); NaN for no samples.
pub fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let x = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x.fract());
    let j = (i + 1).min(v.len() - 1);
    if f == 0.0 {
        v[i]
    } else {
        v[i] + (v[j] - v[i]) * f
    }
}

/// The `q`-percentile by nearest rank on the sorted samples (sorts `v` in place); NaN
/// for no samples.
pub fn nearest_rank(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize]
}

/// The [`median`] and the nearest-rank 99th percentile of `v` (sorts `v` in place);
/// (0, 0) for no samples, as the timing reports print them.
pub fn median_p99(v: &mut [f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    (median(v), nearest_rank(v, 0.99))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_median_for_odd_and_even_counts() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5, "the mean of the middle two");
        assert!(median(&mut []).is_nan());
        assert_eq!(median(&mut [1.0, f64::INFINITY, 2.0]), 2.0, "infinite values sort last");
        assert_eq!(median(&mut [1.0, f64::INFINITY]), f64::INFINITY);
    }

    #[test]
    fn quantiles_interpolate_and_percentiles_are_samples() {
        let mut v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(median_p99(&mut v), (50.5, 99.0));
        assert_eq!(v[0], 1.0, "sorted in place");
        assert_eq!(quantile(&mut [1.0, 2.0, 3.0, 4.0, 5.0], 0.25), 2.0);
        assert_eq!(quantile(&mut [0.0, 10.0], 0.3), 3.0);
        assert_eq!(median_p99(&mut [3.0]), (3.0, 3.0));
        assert_eq!(median_p99(&mut []), (0.0, 0.0));
    }
}
