//! Planar polygon geometry. Polygons are vertex lists, counter-clockwise unless noted.

use crate::P2;

pub fn sub(a: P2, b: P2) -> P2 {
    [a[0] - b[0], a[1] - b[1]]
}
pub fn dot(a: P2, b: P2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
pub fn cross(a: P2, b: P2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}
pub fn norm(a: P2) -> f64 {
    a[0].hypot(a[1])
}
pub fn dist(a: P2, b: P2) -> f64 {
    norm(sub(a, b))
}

/// Signed area (positive when counter-clockwise), shoelace formula.
pub fn signed_area(poly: &[P2]) -> f64 {
    let n = poly.len();
    (0..n).map(|i| cross(poly[i], poly[(i + 1) % n])).sum::<f64>() / 2.0
}

/// Area centroid of a simple polygon.
pub fn centroid(poly: &[P2]) -> P2 {
    let n = poly.len();
    let a = signed_area(poly);
    let (mut cx, mut cy) = (0.0, 0.0);
    for i in 0..n {
        let (p, q) = (poly[i], poly[(i + 1) % n]);
        let c = cross(p, q);
        cx += (p[0] + q[0]) * c;
        cy += (p[1] + q[1]) * c;
    }
    [cx / (6.0 * a), cy / (6.0 * a)]
}

/// Polar moment of area about the origin, ∫ (x² + y²) dA, of a simple CCW polygon.
pub fn polar_moment(poly: &[P2]) -> f64 {
    let n = poly.len();
    let mut j = 0.0;
    for i in 0..n {
        let (p, q) = (poly[i], poly[(i + 1) % n]);
        let c = cross(p, q);
        j += c * (p[0] * p[0] + p[0] * q[0] + q[0] * q[0] + p[1] * p[1] + p[1] * q[1] + q[1] * q[1]);
    }
    j / 12.0
}

/// Even-odd point-in-polygon test.
pub fn contains(poly: &[P2], p: P2) -> bool {
    let n = poly.len();
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0] {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// The point of the segment `a`–`b` nearest to `p`.
pub fn closest_on_segment(p: P2, a: P2, b: P2) -> P2 {
    let ab = sub(b, a);
    let l2 = dot(ab, ab);
    let t = if l2 > 0.0 { (dot(sub(p, a), ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
    [a[0] + t * ab[0], a[1] + t * ab[1]]
}

/// Distance from `p` to the segment `a`–`b`.
pub fn dist_to_segment(p: P2, a: P2, b: P2) -> f64 {
    dist(p, closest_on_segment(p, a, b))
}

/// Distance from `p` to the polygon's boundary.
pub fn dist_to_boundary(poly: &[P2], p: P2) -> f64 {
    let n = poly.len();
    (0..n).map(|i| dist_to_segment(p, poly[i], poly[(i + 1) % n])).fold(f64::INFINITY, f64::min)
}

/// Whether a disc of radius `r` at `c` overlaps the polygon (boundary contact excluded).
pub fn disc_overlaps_polygon(c: P2, r: f64, poly: &[P2]) -> bool {
    contains(poly, c) || dist_to_boundary(poly, c) < r
}

fn segments_cross(a: P2, b: P2, c: P2, d: P2) -> bool {
    let d1 = cross(sub(b, a), sub(c, a));
    let d2 = cross(sub(b, a), sub(d, a));
    let d3 = cross(sub(d, c), sub(a, c));
    let d4 = cross(sub(d, c), sub(b, c));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// Whether two simple polygons overlap (proper edge crossings or containment).
pub fn polygons_overlap(p: &[P2], q: &[P2]) -> bool {
    let (n, m) = (p.len(), q.len());
    for i in 0..n {
        for j in 0..m {
            if segments_cross(p[i], p[(i + 1) % n], q[j], q[(j + 1) % m]) {
                return true;
            }
        }
    }
    contains(q, p[0]) || contains(p, q[0])
}

/// Places a local outline at pose (x, y, θ).
pub fn transform(poly: &[P2], x: f64, y: f64, theta: f64) -> Vec<P2> {
    let sc = theta.sin_cos();
    poly.iter().map(|p| place(*p, x, y, sc)).collect()
}

/// One point of a body-frame polygon placed at (`x`, `y`) turned by the angle whose
/// (sin, cos) is `sin_cos` ([`transform`] point by point, for loops that need no polygon).
pub fn place(p: P2, x: f64, y: f64, (s, c): (f64, f64)) -> P2 {
    [x + c * p[0] - s * p[1], y + s * p[0] + c * p[1]]
}

/// Whether the polygon is convex (collinear vertices allowed).
pub fn is_convex(poly: &[P2]) -> bool {
    let n = poly.len();
    let mut sign = 0.0;
    for i in 0..n {
        let c = cross(sub(poly[(i + 1) % n], poly[i]), sub(poly[(i + 2) % n], poly[(i + 1) % n]));
        if c.abs() < 1e-15 {
            continue;
        }
        if sign == 0.0 {
            sign = c.signum();
        } else if c.signum() != sign {
            return false;
        }
    }
    true
}

/// Smallest enclosing circle of a point set (centre, radius): Welzl's incremental
/// construction; outlines have at most a few hundred points.
pub fn enclosing_circle(points: &[P2]) -> (P2, f64) {
    let inside = |c: P2, r: f64, p: P2| dist(c, p) <= r * (1.0 + 1e-12) + 1e-15;
    let from2 = |a: P2, b: P2| ([(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0], dist(a, b) / 2.0);
    let from3 = |a: P2, b: P2, c: P2| {
        let (bx, by, cx, cy) = (b[0] - a[0], b[1] - a[1], c[0] - a[0], c[1] - a[1]);
        let d = 2.0 * (bx * cy - by * cx);
        if d.abs() < 1e-18 {
            // Collinear: the circle on the widest pair.
            let cands = [from2(a, b), from2(a, c), from2(b, c)];
            return cands.into_iter().fold(([0.0, 0.0], -1.0), |m, x| if x.1 > m.1 { x } else { m });
        }
        let ux = (cy * (bx * bx + by * by) - by * (cx * cx + cy * cy)) / d;
        let uy = (bx * (cx * cx + cy * cy) - cx * (bx * bx + by * by)) / d;
        ([a[0] + ux, a[1] + uy], ux.hypot(uy))
    };
    let mut c = match points.first() {
        Some(p) => (*p, 0.0),
        None => return ([0.0, 0.0], 0.0),
    };
    for i in 1..points.len() {
        if inside(c.0, c.1, points[i]) {
            continue;
        }
        c = (points[i], 0.0);
        for j in 0..i {
            if inside(c.0, c.1, points[j]) {
                continue;
            }
            c = from2(points[i], points[j]);
            for k in 0..j {
                if !inside(c.0, c.1, points[k]) {
                    c = from3(points[i], points[j], points[k]);
                }
            }
        }
    }
    c
}

/// Convex hull (Andrew's monotone chain), CCW, without collinear points.
pub fn convex_hull(points: &[P2]) -> Vec<P2> {
    let mut pts = points.to_vec();
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let mut hull: Vec<P2> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &P2>> =
            if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(sub(hull[hull.len() - 1], hull[hull.len() - 2]), sub(p, hull[hull.len() - 1])) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Ear-clipping triangulation of a simple CCW polygon; returns vertex index triples.
pub fn triangulate(poly: &[P2]) -> Vec<[usize; 3]> {
    let mut idx: Vec<usize> = (0..poly.len()).collect();
    let mut tris = Vec::with_capacity(poly.len().saturating_sub(2));
    let mut guard = 0;
    while idx.len() > 3 && guard < 10 * poly.len() * poly.len() {
        guard += 1;
        let n = idx.len();
        let mut clipped = false;
        for k in 0..n {
            let (ia, ib, ic) = (idx[(k + n - 1) % n], idx[k], idx[(k + 1) % n]);
            let (a, b, c) = (poly[ia], poly[ib], poly[ic]);
            if cross(sub(b, a), sub(c, b)) <= 0.0 {
                continue; // reflex or flat corner: not an ear
            }
            let tri = [a, b, c];
            let blocked = idx.iter().any(|&j| {
                // A vertex inside the ear, or on its diagonal, makes the cut invalid.
                let q = poly[j];
                let coincident = tri.iter().any(|v| dist(*v, q) < 1e-12);
                j != ia && j != ib && j != ic && !coincident && (contains(&tri, q) || dist_to_boundary(&tri, q) < 1e-12)
            });
            if !blocked {
                tris.push([ia, ib, ic]);
                idx.remove(k);
                clipped = true;
                break;
            }
        }
        if !clipped {
            break; // degenerate input: stop rather than loop
        }
    }
    if idx.len() == 3 {
        tris.push([idx[0], idx[1], idx[2]]);
    }
    tris
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Vec<P2> {
        vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
    }

    #[test]
    fn area_centroid_moment_of_a_square() {
        let s = square();
        assert!((signed_area(&s) - 4.0).abs() < 1e-12);
        let c = centroid(&s);
        assert!((c[0] - 1.0).abs() < 1e-12 && (c[1] - 1.0).abs() < 1e-12);
        // Centred 2x2 square: J = a^4/6 = 16/6.
        let centred = transform(&s, -1.0, -1.0, 0.0);
        assert!((polar_moment(&centred) - 16.0 / 6.0).abs() < 1e-12);
    }

    #[test]
    fn containment_and_overlap() {
        let s = square();
        assert!(contains(&s, [1.0, 1.0]));
        assert!(!contains(&s, [3.0, 1.0]));
        assert!(disc_overlaps_polygon([2.05, 1.0], 0.1, &s));
        assert!(!disc_overlaps_polygon([2.15, 1.0], 0.1, &s));
        let t = transform(&s, 1.0, 1.0, 0.3);
        assert!(polygons_overlap(&s, &t));
        let far = transform(&s, 5.0, 0.0, 0.0);
        assert!(!polygons_overlap(&s, &far));
        let inner = vec![[0.5, 0.5], [1.0, 0.5], [1.0, 1.0]];
        assert!(polygons_overlap(&s, &inner));
    }

    #[test]
    fn enclosing_circles() {
        let (c, r) = enclosing_circle(&square());
        assert!((c[0] - 1.0).abs() < 1e-12 && (c[1] - 1.0).abs() < 1e-12 && (r - 2f64.sqrt()).abs() < 1e-12);
        // An obtuse triangle: the circle on its longest side.
        let (c, r) = enclosing_circle(&[[0.0, 0.0], [4.0, 0.0], [2.0, 0.5]]);
        assert!((c[0] - 2.0).abs() < 1e-12 && c[1].abs() < 1e-12 && (r - 2.0).abs() < 1e-12);
        let pts: Vec<P2> = (0..50).map(|k| [(k as f64 * 1.7).sin() * 3.0, (k as f64 * 0.9).cos() * 2.0]).collect();
        let (c, r) = enclosing_circle(&pts);
        assert!(pts.iter().all(|p| dist(*p, c) <= r + 1e-9));
    }

    #[test]
    fn triangulation_covers_a_non_convex_polygon() {
        // An L shape of area 3.
        let l = vec![[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]];
        assert!(!is_convex(&l));
        let tris = triangulate(&l);
        assert_eq!(tris.len(), 4);
        let total: f64 = tris.iter().map(|t| signed_area(&[l[t[0]], l[t[1]], l[t[2]]])).sum();
        assert!((total - 3.0).abs() < 1e-12);
        assert!(tris.iter().all(|t| signed_area(&[l[t[0]], l[t[1]], l[t[2]]]) > 0.0));
    }
}
