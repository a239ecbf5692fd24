//! Configuration indices of thesis §3.1.3: the composed quality I_D (3.5), the
//! extension I_E, the grasp dexterity I_G (3.6), and the modified Hausdorff distance
//! between the grasp's and the task's wrench sets (3.7)–(3.8).

use super::{grasp_matrix, Contact, Wrench};

/// I_D, thesis (3.5), as printed: (2π/n)ⁿ Πᵢ |min_{j≠i} ∠(cᵢ, cⱼ) − ∠(nᵢ, cᵢ)|⁻¹, with cᵢ
/// the unit vector from contact i to the centre of mass. As printed it is 1 for contacts
/// evenly spread with normals through the centre and larger otherwise, so lower is
/// better, and it is unbounded where a contact's nearest neighbour angle equals its
/// normal's angle off centre (infinite then). Implemented verbatim, since the thesis's
/// correlation (Table 3.2) was computed with it.
pub fn composed_quality(contacts: &[Contact]) -> f64 {
    let n = contacts.len();
    if n < 2 {
        return f64::NAN;
    }
    let unit = |v: [f64; 2]| {
        let l = v[0].hypot(v[1]);
        [v[0] / l, v[1] / l]
    };
    let angle = |a: [f64; 2], b: [f64; 2]| (a[0] * b[0] + a[1] * b[1]).clamp(-1.0, 1.0).acos();
    let c: Vec<[f64; 2]> = contacts.iter().map(|k| unit([-k.p[0], -k.p[1]])).collect();
    let mut prod = (std::f64::consts::TAU / n as f64).powi(n as i32);
    for i in 0..n {
        let nearest = (0..n).filter(|j| *j != i).map(|j| angle(c[i], c[j])).fold(f64::INFINITY, f64::min);
        prod /= (nearest - angle(contacts[i].n, c[i])).abs();
    }
    prod
}

/// I_E: the area of the polygon of the contact points (taken in angular order about the
/// centre of mass); 0 for two contacts. Larger is better.
pub fn extension(contacts: &[Contact]) -> f64 {
    let mut p: Vec<[f64; 2]> = contacts.iter().map(|c| c.p).collect();
    p.sort_by(|a, b| a[1].atan2(a[0]).total_cmp(&b[1].atan2(b[0])));
    let m = p.len();
    if m < 3 {
        return 0.0;
    }
    0.5 * (0..m).map(|i| p[i][0] * p[(i + 1) % m][1] - p[(i + 1) % m][0] * p[i][1]).sum::<f64>().abs()
}

/// I_G, thesis (3.6): σ_min(G) / σ_max(G), with the torque row of G divided by
/// `length` (Kim et al.'s index is non-dimensional; torque in N m against force in N
/// would make it depend on the unit of length; we use γ = √(J/m)). It depends on the
/// contact positions only: GGᵀ = [[n I₂, s], [sᵀ, q]] with s = Σ rᵢ^⊥ and q = Σ‖rᵢ‖²,
/// whatever the normals.
pub fn dexterity(contacts: &[Contact], length: f64) -> f64 {
    let g = grasp_matrix(contacts);
    let mut m = [[0.0; 3]; 3];
    for col in &g {
        let c = [col[0], col[1], col[2] / length];
        for (r, row) in m.iter_mut().enumerate() {
            for (k, v) in row.iter_mut().enumerate() {
                *v += c[r] * c[k];
            }
        }
    }
    let ev = symmetric_eigenvalues(m);
    let (lo, hi) = (ev.iter().copied().fold(f64::INFINITY, f64::min), ev.iter().copied().fold(0.0, f64::max));
    (lo.max(0.0) / hi).sqrt()
}

/// Eigenvalues of a symmetric 3 × 3 matrix by cyclic Jacobi rotations.
fn symmetric_eigenvalues(mut a: [[f64; 3]; 3]) -> [f64; 3] {
    for _ in 0..50 {
        let off = a[0][1].powi(2) + a[0][2].powi(2) + a[1][2].powi(2);
        if off < 1e-30 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let th = 0.5 * (2.0 * a[p][q]).atan2(a[q][q] - a[p][p]);
            let (s, c) = th.sin_cos();
            let mut b = a;
            for k in 0..3 {
                b[k][p] = c * a[k][p] - s * a[k][q];
                b[k][q] = s * a[k][p] + c * a[k][q];
            }
            let mut d = b;
            for k in 0..3 {
                d[p][k] = c * b[p][k] - s * b[q][k];
                d[q][k] = s * b[p][k] + c * b[q][k];
            }
            a = d;
        }
    }
    [a[0][0], a[1][1], a[2][2]]
}

/// Which distance the modified Hausdorff distance uses between a wrench and a set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MhdForm {
    /// As printed, (3.7)–(3.8): d(a, B) = max_b cos∠(a, b), the larger of the two mean
    /// similarities. Close to 1 for nearly every grasp (a grasp's generators point
    /// everywhere the task's wrenches do), the optimistic direction of a similarity.
    Cosine,
    /// Dubuisson and Jain's form with an angle as the distance: d(a, B) = min_b ∠(a, b)
    /// in rad, the larger (worse) of the two mean distances. Its values (0.1–0.2 rad
    /// for sensible grasps) are of the order of the thesis's case study (MHD = 0.254),
    /// which the printed form cannot give.
    Angle,
}

/// MHD(A, B) of (3.8) with the distance of `form`.
pub fn mhd(a: &[Wrench], b: &[Wrench], form: MhdForm) -> f64 {
    let norm = |w: &Wrench| (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
    let cos =
        |x: &Wrench, y: &Wrench| ((x[0] * y[0] + x[1] * y[1] + x[2] * y[2]) / (norm(x) * norm(y))).clamp(-1.0, 1.0);
    let one_way = |from: &[Wrench], to: &[Wrench]| -> f64 {
        let d = |x: &Wrench| match form {
            MhdForm::Cosine => to.iter().map(|y| cos(x, y)).fold(f64::NEG_INFINITY, f64::max),
            MhdForm::Angle => to.iter().map(|y| cos(x, y).acos()).fold(f64::INFINITY, f64::min),
        };
        from.iter().map(d).sum::<f64>() / from.len() as f64
    };
    if a.is_empty() || b.is_empty() {
        return f64::NAN;
    }
    one_way(a, b).max(one_way(b, a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI, TAU};

    fn disc(theta: f64, tilt: f64) -> Contact {
        let (s, c) = theta.sin_cos();
        let (st, ct) = tilt.sin_cos();
        Contact { p: [0.1 * c, 0.1 * s], n: [-(c * ct - s * st), -(s * ct + c * st)] }
    }

    #[test]
    fn composed_quality_is_one_for_an_even_spread_through_the_centre() {
        let even: Vec<Contact> = (0..3).map(|i| disc(TAU * f64::from(i) / 3.0, 0.0)).collect();
        assert!((composed_quality(&even) - 1.0).abs() < 1e-6, "{}", composed_quality(&even));
        // Bunched contacts: nearest angles 0.5 rad instead of 2.09 → (2.094/0.5)^3 = 73.5.
        let bunched = [disc(0.0, 0.0), disc(0.5, 0.0), disc(1.0, 0.0)];
        let want = (TAU / 3.0).powi(3) / (0.5f64 * 0.5 * 0.5);
        assert!((composed_quality(&bunched) - want).abs() < 1e-6 * want, "{}", composed_quality(&bunched));
        // A normal tilted off the centre changes it (by |α − β|).
        let tilted = [disc(0.0, 0.2), disc(TAU / 3.0, 0.0), disc(2.0 * TAU / 3.0, 0.0)];
        let want = (TAU / 3.0).powi(3) / ((TAU / 3.0 - 0.2) * (TAU / 3.0) * (TAU / 3.0));
        assert!((composed_quality(&tilted) - want).abs() < 1e-6 * want);
    }

    #[test]
    fn extension_is_the_contact_polygons_area() {
        let sq: Vec<Contact> = (0..4).map(|i| disc(FRAC_PI_2 * f64::from(i), 0.0)).collect();
        assert!((extension(&sq) - 0.02).abs() < 1e-12); // a square of diagonal 0.2 m
        assert_eq!(extension(&sq[..2]), 0.0);
    }

    #[test]
    fn dexterity_matches_its_closed_form_and_ignores_normals() {
        // Three contacts evenly on a disc of radius r = 0.1, torque scaled by ℓ = 0.1:
        // s = 0, q = 3 r²/ℓ² = 3, eigenvalues n = 3 (twice) and q = 3: I_G = 1.
        let even: Vec<Contact> = (0..3).map(|i| disc(TAU * f64::from(i) / 3.0, 0.0)).collect();
        assert!((dexterity(&even, 0.1) - 1.0).abs() < 1e-9);
        // ℓ = 1: q = 0.03, I_G = √(0.03/3) = 0.1.
        assert!((dexterity(&even, 1.0) - 0.1).abs() < 1e-9);
        let tilted: Vec<Contact> = (0..3).map(|i| disc(TAU * f64::from(i) / 3.0, 0.3)).collect();
        assert!((dexterity(&tilted, 1.0) - 0.1).abs() < 1e-9);
        // The digest's oracle for the thesis's 3-robot Θ* on semi-axes (0.5, 0.2), ℓ = 1:
        // σ = (0.30084, 1.73205, 1.76834), I_G = 0.17013.
        let c: Vec<Contact> = [(0.0833, -0.1972), (-0.0179, -0.1999), (-0.3299, -0.1503)]
            .iter()
            .map(|&(x, y)| Contact { p: [x, y], n: [0.0, 1.0] })
            .collect();
        assert!((dexterity(&c, 1.0) - 0.17013).abs() < 2e-4, "{}", dexterity(&c, 1.0));
        assert!((extension(&c) - 0.00293).abs() < 2e-5);
    }

    #[test]
    fn the_two_mhd_forms_differ_as_documented() {
        let a = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let b = [[1.0, 0.0, 0.0]];
        // Cosine: A→B mean (1 + 0)/2 = 0.5, B→A 1; the max is 1 (optimistic).
        assert!((mhd(&a, &b, MhdForm::Cosine) - 1.0).abs() < 1e-12);
        // Angle: A→B mean (0 + π/2)/2 = π/4, B→A 0; the max is π/4 (the worse direction).
        assert!((mhd(&a, &b, MhdForm::Angle) - PI / 4.0).abs() < 1e-12);
        // Identical sets: cosine 1, angle 0.
        assert!((mhd(&a, &a, MhdForm::Cosine) - 1.0).abs() < 1e-12 && mhd(&a, &a, MhdForm::Angle).abs() < 1e-7);
    }
}
