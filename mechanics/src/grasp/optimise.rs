//! Task-oriented contact placement, thesis §3.2.1 (3.16)–(3.19): the contact angles Θ
//! that let the robots give the object, along its whole task, the wrench each of its
//! motions needs, with the least force, the robots kept apart.
//!
//! Where this departs from the printed problem, and why:
//!
//! - (3.16)–(3.17) track the object's state through ẋ = R_o G F̂ Λ, a unit mobility
//!   (twist = wrench; the digest's "dimensional gap") without a time step. Under the
//!   quasi-static model the thesis itself uses (the limit surface of (3.4), (3.21)), the
//!   object follows the desired twist v_k exactly when the contacts give the wrench
//!   w(v_k) = (3.21) at v_k, and a wrench error δw moves it by H⁻¹-scaled δw. So the
//!   tracking term here is the wrench residual ‖w(v_k) − G(Θ) F̂ Λ_k‖²_Q, Q = diag(1, 1,
//!   1/γ²) (torque as the force at the radius of gyration γ), and the effort term
//!   ρ‖Λ_k‖² is (3.16)'s ‖Λ‖²_R with R = ρI. With R_o frozen at the desired poses the
//!   problem in Λ decouples per step into the NNLS of (3.22)–(3.24): the inner problem
//!   is convex and solved exactly for every Θ.
//! - (3.18)'s wrap-around row is corrected ([`super::control::spacing_slack`]), and
//!   an angular gap does not keep two discs apart on a non-circular boundary, so the
//!   robots' centres must also be 2r + `clearance_m` apart.
//! - The thesis solves the whole NLP locally from one guess (it lists a global search
//!   as future work). Here the outer problem over Θ (a sorted torus of dimension
//!   n ≤ 4) is searched globally on a grid, then the best few grid points are refined
//!   by a coordinate pattern search, so the result does not depend on a guess.

use super::control::spacing_slack;
use super::{nnls, Contact, LimitSurface, Wrench};
use std::f64::consts::TAU;

/// The weight of a force above `max_force_n` against the wrench residual (see there).
pub const OVERLOAD_WEIGHT: f64 = 10.0;

/// The placement problem for one task.
pub struct Placement<'a> {
    /// The contact at a polar angle (object frame), `None` where there is none.
    pub contact_at: &'a dyn Fn(f64) -> Option<Contact>,
    pub robots: usize,
    /// The robots' radius (their centres sit this far out along the normal), m.
    pub robot_radius: f64,
    /// The robots' centres must be at least 2 r + this apart, m.
    pub clearance_m: f64,
    /// ε of (3.18): the least angle between successive robots, rad.
    pub min_gap_rad: f64,
    pub contact_mu: f64,
    pub limit_surface: LimitSurface,
    /// The task's body twists v_k (the samples of Γ).
    pub twists: &'a [[f64; 3]],
    /// ρ: the effort's weight against the residual (N² per unit Λ²).
    pub effort_weight: f64,
    /// The most one robot can push with (its wheels' grip on the floor), N: every
    /// newton a sample asks of a robot above it costs as [`OVERLOAD_WEIGHT`] newtons of
    /// residual (the thesis's robots are single integrators with no such limit; an
    /// e-puck's wheels slip at about 1.2 N, and a placement that needs more is one the
    /// plant cannot execute).
    pub max_force_n: f64,
    /// Robustness to contacts sliding along the boundary (the robots' contacts do slide,
    /// at μ 0.2): the cost is averaged over each contact moved by ±this, rad (0: off).
    pub slip_rad: f64,
}

/// One placement's cost and what it is made of.
#[derive(Debug, Clone, PartialEq)]
pub struct Placed {
    /// Θ, decreasing, in [0, 2π).
    pub angles: Vec<f64>,
    pub contacts: Vec<Contact>,
    /// (3.16): Σ_k ½‖w_k − G F̂ Λ_k‖²_Q + ½ρ‖Λ_k‖², over the samples' count.
    pub cost: f64,
    /// RMS over the samples of the weighted wrench residual, N.
    pub residual_rms_n: f64,
    /// The largest contact force any sample needs, N.
    pub peak_force_n: f64,
}

/// The best `keep` placements seen so far (memory bounded by `keep`, not by the grid).
struct Best {
    keep: usize,
    found: Vec<Placed>,
    evaluated: usize,
}

impl Best {
    fn offer(&mut self, p: Placed) {
        self.evaluated += 1;
        self.found.push(p);
        if self.found.len() >= 2 * self.keep {
            self.found.sort_by(|a, b| a.cost.total_cmp(&b.cost));
            self.found.truncate(self.keep);
        }
    }
}

/// How many placements the grid search of `robots` robots on `steps` angles evaluates at
/// most: C(steps, robots).
pub fn grid_size(steps: usize, robots: usize) -> f64 {
    (0..robots.min(steps)).map(|i| (steps - i) as f64 / (i + 1) as f64).product()
}

/// Θ as the searches keep it: each angle in [0, 2π), decreasing (a robot that crosses
/// θ = 0 becomes the first: the labels are arbitrary).
pub fn normalised(angles: &[f64]) -> Vec<f64> {
    let mut a: Vec<f64> = angles.iter().map(|x| x.rem_euclid(TAU)).collect();
    a.sort_by(|x, y| y.total_cmp(x));
    a
}

/// The search's outcome.
#[derive(Debug, Clone)]
pub struct Optimum {
    pub best: Placed,
    /// Placements the grid evaluated (after the constraints).
    pub evaluated: usize,
}

impl Placement<'_> {
    /// The contacts at Θ when (3.18) and the clearance hold.
    pub fn admissible(&self, angles: &[f64]) -> Option<Vec<Contact>> {
        if angles.len() != self.robots || spacing_slack(angles, self.min_gap_rad).iter().any(|s| *s < 0.0) {
            return None;
        }
        let contacts: Vec<Contact> = angles.iter().map(|a| (self.contact_at)(*a)).collect::<Option<_>>()?;
        let r = self.robot_radius;
        let centre = |c: &Contact| [c.p[0] - r * c.n[0], c.p[1] - r * c.n[1]];
        for i in 0..contacts.len() {
            for j in i + 1..contacts.len() {
                let (a, b) = (centre(&contacts[i]), centre(&contacts[j]));
                if (a[0] - b[0]).hypot(a[1] - b[1]) < 2.0 * r + self.clearance_m {
                    return None;
                }
            }
        }
        Some(contacts)
    }

    /// (3.16) at Θ, the inner NNLS solved at every sample, plus the overload penalty,
    /// averaged with the same at each contact slid by ±`slip_rad` along the boundary
    /// when that is set; `None` if Θ is not admissible (spacing, clearance).
    pub fn evaluate(&self, angles: &[f64]) -> Option<Placed> {
        let contacts = self.admissible(angles)?;
        let (mut cost, res2, peak) = self.inner(&contacts);
        if self.slip_rad > 0.0 {
            let mut count = 1.0;
            let mut slid = contacts.clone();
            for i in 0..contacts.len() {
                for d in [self.slip_rad, -self.slip_rad] {
                    if let Some(c) = (self.contact_at)(angles[i] + d) {
                        slid[i] = c;
                        cost += self.inner(&slid).0;
                        count += 1.0;
                    }
                }
                slid[i] = contacts[i];
            }
            cost /= count;
        }
        let n = self.twists.len().max(1) as f64;
        Some(Placed { angles: angles.to_vec(), contacts, cost, residual_rms_n: (res2 / n).sqrt(), peak_force_n: peak })
    }

    /// The cost of contacts over the task (per sample), the sum of squared residuals and
    /// the peak force.
    fn inner(&self, contacts: &[Contact]) -> (f64, f64, f64) {
        let g = self.limit_surface.gamma;
        let scale = |w: Wrench| [w[0], w[1], w[2] / g];
        let edges: Vec<[super::P2; 2]> = contacts.iter().map(|c| c.cone_edges(self.contact_mu)).collect();
        let cols: Vec<Wrench> =
            contacts.iter().zip(&edges).flat_map(|(c, e)| [scale(c.wrench(e[0])), scale(c.wrench(e[1]))]).collect();
        let (mut cost, mut res2, mut peak) = (0.0, 0.0, 0.0_f64);
        for v in self.twists {
            let w = scale(self.limit_surface.feedforward(*v, 1e-9));
            let s = nnls::solve(&cols, w, self.effort_weight);
            let effort: f64 = s.lambda.iter().map(|l| l * l).sum();
            cost += 0.5 * s.residual * s.residual + 0.5 * self.effort_weight * effort;
            res2 += s.residual * s.residual;
            for (e, l) in edges.iter().zip(s.lambda.chunks_exact(2)) {
                let (a, b) = (l[0], l[1]);
                let f = [a * e[0][0] + b * e[1][0], a * e[0][1] + b * e[1][1]];
                let f = f[0].hypot(f[1]);
                peak = peak.max(f);
                let over = (f - self.max_force_n).max(0.0);
                cost += 0.5 * OVERLOAD_WEIGHT * over * over;
            }
        }
        (cost / self.twists.len().max(1) as f64, res2, peak)
    }

    /// The global search: every decreasing Θ on a grid of `steps` angles per turn that
    /// meets the constraints, then a pattern search from the best `polish` of them.
    pub fn optimise(&self, steps: usize, polish: usize) -> Option<Optimum> {
        if self.robots == 0 || self.robots > steps {
            return None;
        }
        let grid: Vec<f64> = (0..steps).map(|k| TAU * k as f64 / steps as f64).collect();
        let mut best = Best { keep: polish.max(1), found: Vec::new(), evaluated: 0 };
        let mut angles = vec![0.0; self.robots];
        self.each_decreasing(&grid, 0, steps, &mut angles, &mut best);
        let evaluated = best.evaluated;
        best.found.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        best.found.truncate(best.keep);
        let best = best.found.into_iter().map(|p| self.refine(p)).min_by(|a, b| a.cost.total_cmp(&b.cost))?;
        Some(Optimum { best, evaluated })
    }

    /// Evaluates every strictly decreasing choice of grid angles for positions `k..`,
    /// each below grid index `below`.
    fn each_decreasing(&self, grid: &[f64], k: usize, below: usize, angles: &mut [f64], found: &mut Best) {
        if k == angles.len() {
            if let Some(p) = self.evaluate(angles) {
                found.offer(p);
            }
            return;
        }
        let left = angles.len() - k - 1; // positions still to fill after this one
        for i in (left..below).rev() {
            angles[k] = grid[i];
            self.each_decreasing(grid, k + 1, i, angles, found);
        }
    }

    /// A coordinate pattern search from `start`: steps of 0.1 rad halving to 1e-3,
    /// keeping Θ admissible and decreasing (relabelled when a robot crosses θ = 0).
    pub fn refine(&self, start: Placed) -> Placed {
        let mut best = start;
        let mut step = 0.1;
        while step > 1e-3 {
            let mut moved = false;
            for i in 0..best.angles.len() {
                for d in [step, -step] {
                    let mut a = best.angles.clone();
                    a[i] += d;
                    if let Some(c) = self.evaluate(&normalised(&a)) {
                        if c.cost < best.cost {
                            best = c;
                            moved = true;
                        }
                    }
                }
            }
            if !moved {
                step /= 2.0;
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::super::task::{Heading, Path, Trajectory};
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn ellipse(theta: f64) -> Option<Contact> {
        Some(Contact::on_ellipse(0.5, 0.2, theta))
    }

    fn placement<'a>(twists: &'a [[f64; 3]], robots: usize) -> Placement<'a> {
        Placement {
            contact_at: &ellipse,
            robots,
            robot_radius: 0.05,
            clearance_m: 0.005,
            min_gap_rad: 0.1,
            contact_mu: 0.2,
            limit_surface: LimitSurface::new(0.6, 0.3, 0.0072, 9.81),
            twists,
            effort_weight: 0.01,
            max_force_n: f64::INFINITY,
            slip_rad: 0.0,
        }
    }

    #[test]
    fn a_straight_push_puts_two_robots_behind_symmetrically_with_no_residual() {
        let twists = vec![[0.05, 0.0, 0.0]; 10];
        let p = placement(&twists, 2);
        let o = p.optimise(36, 4).expect("an optimum");
        let [a, b] = [o.best.angles[0], o.best.angles[1]];
        // The effort term shrinks the forces a little: the residual is not exactly 0.
        assert!(o.best.residual_rms_n < 0.01, "{o:?}");
        assert!((a + b - TAU).abs() < 0.02, "symmetric about π: {a} + {b}");
        assert!(a > PI && b < PI, "behind: {a}, {b}");
        // Each robot carries half of μ m g along x, a little more for the normals' tilt
        // at the ellipse's curved end.
        let half = 0.5 * 0.6 * 0.3 * 9.81;
        assert!(o.best.peak_force_n > 0.98 * half && o.best.peak_force_n < 1.2 * half, "{}", o.best.peak_force_n);
    }

    #[test]
    fn the_global_search_beats_every_random_placement_and_the_thesis_guess() {
        // A broadside push along a curve (the thesis's §3.2 set-up pushes the ellipse
        // along its minor axis), heading along the tangent.
        let tr = Trajectory {
            path: Path::Bspline { control: vec![0.0, 0.1, 0.3, 0.2, 0.0] },
            length_m: 1.2,
            duration_s: 30.0,
            heading: Heading::Tangent,
            direction: FRAC_PI_2,
        };
        let twists = tr.samples(30);
        let p = placement(&twists, 3);
        let o = p.optimise(36, 20).expect("an optimum");
        // An independent check of the search: 3000 random admissible placements.
        let mut seed = 12345_u64;
        let mut draw = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * TAU
        };
        let mut tried = 0;
        while tried < 3000 {
            let mut a = [draw(), draw(), draw()];
            a.sort_by(|x, y| y.total_cmp(x));
            if let Some(c) = p.evaluate(&a) {
                tried += 1;
                assert!(o.best.cost <= c.cost + 1e-9, "{:?} beats the optimum {:?}", c.angles, o.best.angles);
            }
        }
        let guess = p.evaluate(&[7.0 * PI / 4.0, 3.0 * PI / 2.0, 5.0 * PI / 4.0]).expect("admissible");
        assert!(o.best.cost < guess.cost, "{} vs the guess's {}", o.best.cost, guess.cost);
        // The robots stay apart.
        assert!(p.admissible(&o.best.angles).is_some());
    }

    #[test]
    fn placements_that_overlap_or_break_the_spacing_are_refused() {
        let twists = vec![[0.05, 0.0, 0.0]];
        let p = placement(&twists, 2);
        // 0.05 rad apart at the ellipse's end: centres far closer than 2r.
        assert!(p.evaluate(&[PI + 0.05, PI]).is_none());
        // Not decreasing.
        assert!(p.evaluate(&[PI, PI + 1.0]).is_none());
        assert!(p.evaluate(&[PI + 0.6, PI - 0.6]).is_some());
        // A robot that can push only half of what the placement needs.
        let weak = Placement { max_force_n: 0.4, ..placement(&twists, 2) };
        let (a, b) = (weak.evaluate(&[PI + 0.6, PI - 0.6]).unwrap(), p.evaluate(&[PI + 0.6, PI - 0.6]).unwrap());
        // Each newton above 0.4 N costs; both contacts are over, the peak one the most.
        let over = a.peak_force_n - 0.4;
        let penalty = 0.5 * OVERLOAD_WEIGHT * over * over;
        assert!(
            a.cost - b.cost >= penalty - 1e-9 && a.cost - b.cost <= 2.0 * penalty + 1e-9,
            "{} vs {}",
            a.cost,
            b.cost
        );
        // Slip robustness: the cost is the mean over the placement and each contact slid
        // by ±0.1 rad; the residual and the peak stay the nominal placement's.
        let robust = Placement { slip_rad: 0.1, ..placement(&twists, 2) };
        let r = robust.evaluate(&[PI + 0.6, PI - 0.6]).unwrap();
        let slid = [[0.6, -0.6], [0.7, -0.6], [0.5, -0.6], [0.6, -0.5], [0.6, -0.7]];
        let mean = slid.iter().map(|d| p.evaluate(&[PI + d[0], PI + d[1]]).unwrap().cost).sum::<f64>() / 5.0;
        assert!((r.cost - mean).abs() < 1e-12, "{} vs {mean}", r.cost);
        assert_eq!((r.residual_rms_n, r.peak_force_n), (b.residual_rms_n, b.peak_force_n));
    }
}
