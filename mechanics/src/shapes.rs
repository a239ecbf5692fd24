//! Object outlines: every shape of a scenario as a CCW polygon centred on its area
//! centroid (the centre of mass of a uniform prism).

use crate::geometry::{centroid, dist, signed_area};
use crate::P2;
use std::f64::consts::TAU;

/// Moves a CCW-or-CW polygon so its area centroid is the origin, and makes it CCW.
pub fn centred_ccw(mut poly: Vec<P2>) -> Vec<P2> {
    if signed_area(&poly) < 0.0 {
        poly.reverse();
    }
    let c = centroid(&poly);
    poly.iter().map(|p| [p[0] - c[0], p[1] - c[1]]).collect()
}

pub fn rectangle(width: f64, height: f64) -> Vec<P2> {
    let (w, h) = (width / 2.0, height / 2.0);
    vec![[-w, -h], [w, -h], [w, h], [-w, h]]
}

/// Regular polygon with circumradius `radius`, a vertex at angle π/n so that one side
/// faces each axis direction for even n.
pub fn regular_polygon(sides: u32, radius: f64) -> Vec<P2> {
    let n = sides as f64;
    (0..sides)
        .map(|i| {
            let a = TAU * (i as f64 + 0.5) / n;
            [radius * a.cos(), radius * a.sin()]
        })
        .collect()
}

/// Ellipse with semi-axes `a` (along x) and `b`, as `n` vertices.
pub fn ellipse(a: f64, b: f64, n: usize) -> Vec<P2> {
    (0..n)
        .map(|i| {
            let t = TAU * i as f64 / n as f64;
            [a * t.cos(), b * t.sin()]
        })
        .collect()
}

/// A flower outline (the thesis's non-convex shape, Fig. 4.7): radius oscillating
/// between `inner` and `outer` with `petals` lobes, sampled at `n` vertices.
pub fn flower(petals: u32, outer: f64, inner: f64, n: usize) -> Vec<P2> {
    let (mid, amp) = ((outer + inner) / 2.0, (outer - inner) / 2.0);
    (0..n)
        .map(|i| {
            let t = TAU * i as f64 / n as f64;
            let r = mid + amp * (petals as f64 * t).cos();
            [r * t.cos(), r * t.sin()]
        })
        .collect()
}

/// Radius of the circle about the origin that encloses the outline.
pub fn bounding_radius(poly: &[P2]) -> f64 {
    poly.iter().map(|p| dist(*p, [0.0, 0.0])).fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::is_convex;

    #[test]
    fn outlines_have_the_expected_area() {
        let r = centred_ccw(rectangle(0.4, 0.2));
        assert!((signed_area(&r) - 0.08).abs() < 1e-12);
        let oct = regular_polygon(8, 0.25);
        // Area of a regular n-gon: n R² sin(2π/n) / 2.
        let expect = 8.0 * 0.0625 * (TAU / 8.0).sin() / 2.0;
        assert!((signed_area(&oct) - expect).abs() < 1e-12);
        let e = ellipse(0.3, 0.2, 256);
        assert!((signed_area(&e) - std::f64::consts::PI * 0.06).abs() < 1e-3);
        let f = centred_ccw(flower(5, 0.25, 0.15, 200));
        assert!(!is_convex(&f));
        assert!((bounding_radius(&f) - 0.25).abs() < 1e-3);
        // A CW input comes out CCW.
        let mut cw = rectangle(1.0, 1.0);
        cw.reverse();
        assert!(signed_area(&centred_ccw(cw)) > 0.0);
    }
}
