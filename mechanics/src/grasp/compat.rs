//! The grasp–task compatibility test, thesis §3.1.2: a configuration can do a task when
//! every wrench the task needs lies in the cone of wrenches its contacts can apply,
//! W_des ⊂ W_grasp.
//!
//! - W_grasp, the four steps of §3.1.2: each contact's two friction-cone edges (3.14),
//!   their unit forces' wrenches, plus each cone's bisector (the normal), conically
//!   combined. The bisector adds nothing to the cone (it is a positive combination of the
//!   edges); it matters only for the MHD, which takes the generators as a set.
//! - W_des: the limit-surface wrench (3.4) of every sampled twist of the task. "The
//!   combination of all the wrenches" is left open by the text; a convex cone contains the
//!   cone of the samples iff it contains every sample, so the test checks each sample.
//!
//! Torques are divided by a length (we use the limit surface's γ = √(J/m)) so that the
//! generators are comparable with forces; the test does not depend on it (a positive
//! diagonal scaling maps cones to cones), the MHD does.

use super::nnls;
use super::{Contact, LimitSurface, Wrench};

/// Relative residual under which a wrench counts as inside the cone.
pub const TOLERANCE: f64 = 1e-6;

/// The torque of `w` divided by `length`.
pub fn scaled(w: Wrench, length: f64) -> Wrench {
    [w[0], w[1], w[2] / length]
}

/// The generators of W_grasp: for each contact its two unit edge wrenches and, with
/// `bisectors`, the wrench of its unit normal; torques divided by `length`.
pub fn grasp_wrenches(contacts: &[Contact], mu: f64, length: f64, bisectors: bool) -> Vec<Wrench> {
    let mut out = Vec::with_capacity(contacts.len() * 3);
    for c in contacts {
        for e in c.cone_edges(mu) {
            out.push(scaled(c.wrench(e), length));
        }
        if bisectors {
            out.push(scaled(c.wrench(c.n), length));
        }
    }
    out
}

/// W_des: the wrench (3.4) of each body twist [v_x, v_y, ω] (twists too small to have a
/// direction are left out), torques divided by `length`.
pub fn task_wrenches(ls: &LimitSurface, body_twists: &[[f64; 3]], length: f64) -> Vec<Wrench> {
    body_twists.iter().filter_map(|v| ls.wrench(*v)).map(|w| scaled(w, length)).collect()
}

/// How far `w` is from the cone of `generators`: the least-squares residual of its best
/// non-negative combination over ‖w‖ (0 inside, up to 1).
pub fn relative_residual(generators: &[Wrench], w: Wrench) -> f64 {
    let norm = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
    if norm == 0.0 {
        return 0.0;
    }
    nnls::solve(generators, w, 0.0).residual / norm
}

/// The test of §3.1.2: every task wrench inside the grasp's cone.
pub fn compatible(generators: &[Wrench], task: &[Wrench]) -> bool {
    task.iter().all(|w| relative_residual(generators, *w) <= TOLERANCE)
}

/// A continuous form of the test (ours, not the thesis's): the worst relative residual
/// over the task's wrenches, 0 for a compatible grasp; what a refinement can descend.
pub fn worst_residual(generators: &[Wrench], task: &[Wrench]) -> f64 {
    task.iter().map(|w| relative_residual(generators, *w)).fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc(theta: f64) -> Contact {
        let (s, c) = theta.sin_cos();
        Contact { p: [0.1 * c, 0.1 * s], n: [-c, -s] }
    }

    #[test]
    fn pushing_from_behind_can_translate_but_not_pull() {
        // One contact behind a disc (at θ = π), μ = 0.2: it can push along +x, with a
        // little sideways force, and never along −x.
        let ls = LimitSurface::new(0.5, 0.2, 0.2 * 0.1 * 0.1 / 2.0, 9.81);
        let g = grasp_wrenches(&[disc(std::f64::consts::PI)], 0.2, ls.gamma, true);
        assert!(compatible(&g, &task_wrenches(&ls, &[[0.05, 0.0, 0.0]], ls.gamma)));
        assert!(!compatible(&g, &task_wrenches(&ls, &[[-0.05, 0.0, 0.0]], ls.gamma)));
        // A sideways slide needs 90° of cone; μ = 0.2 gives 11.3°.
        assert!(!compatible(&g, &task_wrenches(&ls, &[[0.0, 0.05, 0.0]], ls.gamma)));
        // A rotation needs a torque a force through the centre cannot give alone, but the
        // edge's friction can: it is outside (the torque of w is μmgγ, far beyond what
        // the cone's 11° of tangential force gives at 0.1 m for that force).
        assert!(!compatible(&g, &task_wrenches(&ls, &[[0.0, 0.0, 0.5]], ls.gamma)));
        assert!(worst_residual(&g, &task_wrenches(&ls, &[[-0.05, 0.0, 0.0]], ls.gamma)) > 0.99);
    }

    #[test]
    fn three_contacts_around_the_disc_can_do_any_translation_and_the_scale_does_not_matter() {
        let ls = LimitSurface::new(0.5, 0.2, 0.001, 9.81);
        let contacts: Vec<Contact> = (0..3).map(|i| disc(std::f64::consts::TAU * f64::from(i) / 3.0)).collect();
        let twists: Vec<[f64; 3]> =
            (0..12).map(|k| f64::from(k) * 0.5).map(|a| [0.05 * a.cos(), 0.05 * a.sin(), 0.0]).collect();
        for length in [ls.gamma, 1.0, 0.01] {
            let g = grasp_wrenches(&contacts, 0.3, length, false);
            assert!(compatible(&g, &task_wrenches(&ls, &twists, length)), "length {length}");
        }
        // With frictionless contacts through the centre, rotation is impossible.
        let g = grasp_wrenches(&contacts, 0.0, ls.gamma, false);
        assert!(!compatible(&g, &task_wrenches(&ls, &[[0.0, 0.0, 1.0]], ls.gamma)));
    }
}
