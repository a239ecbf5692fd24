//! Non-negative least squares, min ‖Aλ − b‖² + ε‖λ‖² subject to λ ≥ 0, by Lawson and
//! Hanson's active-set method (Solving Least Squares Problems, 1974, ch. 23). Here it
//! answers two questions of chapter 3: whether a wrench lies in the cone of a grasp's
//! edge wrenches (zero residual, §3.1.2), and which contact forces inside their friction
//! cones best give a desired wrench (3.22)–(3.24), where ε is the Tikhonov term that
//! makes the 3 × 2n problem's solution unique.
//!
//! Hand-written: A has 3 rows and at most a few dozen columns, so each passive-set
//! solve is a tiny dense system; the `nnls` crate would bring ndarray for that, and a
//! general QP solver is slower and not exactly zero on the active bounds.

/// A solution: the multipliers and the residual ‖Aλ − b‖ (without the ε term).
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    pub lambda: Vec<f64>,
    pub residual: f64,
}

/// Solves min ‖Aλ − b‖² + ε‖λ‖², λ ≥ 0, for A given by its columns (each of b's length).
pub fn solve(columns: &[[f64; 3]], b: [f64; 3], ridge: f64) -> Solution {
    let k = columns.len();
    let m = 3;
    // The ridge as extra rows: [A; √ε I] λ ≈ [b; 0].
    let rows = m + if ridge > 0.0 { k } else { 0 };
    let col = |j: usize, i: usize| -> f64 {
        if i < m {
            columns[j][i]
        } else if i - m == j {
            ridge.sqrt()
        } else {
            0.0
        }
    };
    let rhs = |i: usize| if i < m { b[i] } else { 0.0 };
    let mut x = vec![0.0; k];
    let mut passive = vec![false; k];
    let scale = columns.iter().flat_map(|c| c.iter()).fold(0.0f64, |a, v| a.max(v.abs())).max(1e-300);
    let tol = 1e-12 * scale * (1.0 + b.iter().fold(0.0f64, |a, v| a.max(v.abs())));
    let residual_vec =
        |x: &[f64]| -> Vec<f64> { (0..rows).map(|i| rhs(i) - (0..k).map(|j| col(j, i) * x[j]).sum::<f64>()).collect() };
    for _outer in 0..3 * k + 10 {
        let r = residual_vec(&x);
        let w: Vec<f64> = (0..k).map(|j| (0..rows).map(|i| col(j, i) * r[i]).sum()).collect();
        let Some((j, wj)) = (0..k).filter(|j| !passive[*j]).map(|j| (j, w[j])).max_by(|a, b| a.1.total_cmp(&b.1))
        else {
            break;
        };
        if wj <= tol {
            break;
        }
        passive[j] = true;
        for _inner in 0..3 * k + 10 {
            let p: Vec<usize> = (0..k).filter(|j| passive[*j]).collect();
            let s = least_squares(&p, rows, &col, &rhs);
            let mut z = vec![0.0; k];
            for (idx, &j) in p.iter().enumerate() {
                z[j] = s[idx];
            }
            if p.iter().all(|&j| z[j] > 0.0) {
                x = z;
                break;
            }
            let alpha = p
                .iter()
                .filter(|&&j| z[j] <= 0.0)
                .map(|&j| x[j] / (x[j] - z[j]))
                .fold(f64::INFINITY, f64::min)
                .clamp(0.0, 1.0);
            for j in 0..k {
                x[j] += alpha * (z[j] - x[j]);
                if passive[j] && x[j] <= tol {
                    passive[j] = false;
                    x[j] = 0.0;
                }
            }
        }
    }
    let r: f64 = (0..m).map(|i| (b[i] - (0..k).map(|j| columns[j][i] * x[j]).sum::<f64>()).powi(2)).sum();
    Solution { lambda: x, residual: r.sqrt() }
}

/// Unconstrained least squares on the columns `p` by the normal equations (the systems
/// here are at most a few columns wide after the ridge rows make them well posed).
fn least_squares(p: &[usize], rows: usize, col: &dyn Fn(usize, usize) -> f64, rhs: &dyn Fn(usize) -> f64) -> Vec<f64> {
    let n = p.len();
    let mut a = vec![vec![0.0; n + 1]; n];
    for (r, &jr) in p.iter().enumerate() {
        for (c, &jc) in p.iter().enumerate() {
            a[r][c] = (0..rows).map(|i| col(jr, i) * col(jc, i)).sum();
        }
        a[r][r] += 1e-14;
        a[r][n] = (0..rows).map(|i| col(jr, i) * rhs(i)).sum();
    }
    // Gaussian elimination with partial pivoting.
    for c in 0..n {
        let piv = (c..n).max_by(|x, y| a[*x][c].abs().total_cmp(&a[*y][c].abs())).unwrap_or(c);
        a.swap(c, piv);
        let d = a[c][c];
        if d.abs() < 1e-300 {
            continue;
        }
        let pivot_row = a[c].clone();
        for row in a.iter_mut().skip(c + 1) {
            let f = row[c] / d;
            for (v, p) in row.iter_mut().zip(&pivot_row).skip(c) {
                *v -= f * p;
            }
        }
    }
    let mut s = vec![0.0; n];
    for r in (0..n).rev() {
        let v = a[r][n] - (r + 1..n).map(|c| a[r][c] * s[c]).sum::<f64>();
        s[r] = if a[r][r].abs() < 1e-300 { 0.0 } else { v / a[r][r] };
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_vector_in_the_cone_is_met_exactly_and_one_outside_is_not() {
        let cols = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let s = solve(&cols, [2.0, 3.0, 0.5], 0.0);
        assert!(s.residual < 1e-12);
        assert!((s.lambda[0] - 2.0).abs() < 1e-12 && (s.lambda[2] - 0.5).abs() < 1e-12);
        // Negative x: the best is λ0 = 0, residual 1.
        let s = solve(&cols, [-1.0, 3.0, 0.0], 0.0);
        assert!((s.residual - 1.0).abs() < 1e-12 && s.lambda[0] == 0.0, "{s:?}");
    }

    #[test]
    fn matches_a_brute_force_over_active_sets() {
        // 3 × 5, against the best of every subset's unconstrained solution that is ≥ 0.
        let cols = [[1.0, 0.2, -0.3], [-0.5, 1.0, 0.1], [0.3, -0.7, 1.0], [-1.0, -0.2, 0.4], [0.2, 0.9, -1.0]];
        for b in [[0.3, -0.4, 0.8], [-2.0, 0.1, 0.0], [0.0, 0.0, -1.0], [1.0, 1.0, 1.0]] {
            let s = solve(&cols, b, 0.0);
            assert!(s.lambda.iter().all(|l| *l >= 0.0));
            let mut best = f64::INFINITY;
            for mask in 1u32..32 {
                let p: Vec<usize> = (0..5).filter(|j| mask & (1 << j) != 0).collect();
                if p.len() > 3 {
                    continue;
                }
                let col = |j: usize, i: usize| cols[j][i];
                let rhs = |i: usize| b[i];
                let z = least_squares(&p, 3, &col, &rhs);
                if z.iter().all(|v| *v >= -1e-12) {
                    let mut x = [0.0; 5];
                    for (i, &j) in p.iter().enumerate() {
                        x[j] = z[i];
                    }
                    let r: f64 = (0..3).map(|i| (b[i] - (0..5).map(|j| cols[j][i] * x[j]).sum::<f64>()).powi(2)).sum();
                    best = best.min(r.sqrt());
                }
            }
            assert!(
                (s.residual - best.min(b.iter().map(|v| v * v).sum::<f64>().sqrt())).abs() < 1e-9,
                "{b:?}: {s:?} vs {best}"
            );
        }
    }

    #[test]
    fn the_ridge_makes_the_split_even() {
        // Two identical columns: any split of 1 fits; the ridge picks 0.5 / 0.5.
        let s = solve(&[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]], [1.0, 0.0, 0.0], 1e-6);
        assert!((s.lambda[0] - s.lambda[1]).abs() < 1e-9 && (s.lambda[0] - 0.5).abs() < 1e-5, "{s:?}");
    }
}
