//! Floor friction of a pushed object under uniform pressure.

use crate::geometry::{centroid, dist, signed_area, triangulate};
use crate::P2;

/// Mean distance c of a polygonal support area from its centroid, c = (1/A) ∫ |r| dA:
/// the lever arm of the largest friction torque μ m g c under uniform pressure, and the
/// c of the ellipsoidal limit surface (thesis §2.1.1; Lee & Cutkosky). Triangulated
/// quadrature: each triangle split into 4^4 pieces, 3-point rule on each (|r| is smooth
/// away from the centroid and continuous at it).
pub fn mean_support_distance(outline: &[P2]) -> f64 {
    let c = centroid(outline);
    let mut integral = 0.0;
    for t in triangulate(outline) {
        integral += quad(&[outline[t[0]], outline[t[1]], outline[t[2]]], c, 4);
    }
    integral / signed_area(outline)
}

fn mid(a: P2, b: P2) -> P2 {
    [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0]
}

fn quad(t: &[P2; 3], c: P2, depth: u32) -> f64 {
    if depth == 0 {
        // Edge-midpoint rule: exact for quadratics.
        let a = signed_area(t);
        let f = |p: P2| dist(p, c);
        return a * (f(mid(t[0], t[1])) + f(mid(t[1], t[2])) + f(mid(t[2], t[0]))) / 3.0;
    }
    let (ab, bc, ca) = (mid(t[0], t[1]), mid(t[1], t[2]), mid(t[2], t[0]));
    quad(&[t[0], ab, ca], c, depth - 1)
        + quad(&[ab, t[1], bc], c, depth - 1)
        + quad(&[ca, bc, t[2]], c, depth - 1)
        + quad(&[ab, bc, ca], c, depth - 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::{rectangle, regular_polygon};

    #[test]
    fn mean_distance_of_a_disc_and_a_square() {
        // Disc: (1/πR²) ∫ r · 2πr dr = 2R/3.
        let disc = regular_polygon(720, 1.0);
        assert!((mean_support_distance(&disc) - 2.0 / 3.0).abs() < 1e-4);
        // Square of side a: a (√2 + ln(1 + √2)) / 6.
        let a = 0.09;
        let expect = a * (2f64.sqrt() + (1.0 + 2f64.sqrt()).ln()) / 6.0;
        let got = mean_support_distance(&rectangle(a, a));
        assert!((got - expect).abs() < 1e-5 * a, "{got} vs {expect}");
    }
}
