//! Thesis §2.4.7 constraint validation (Fig. 2.23), against the rapier plant: in contact
//! with the box, tracking a line that starts 5 cm to either side, the pushing constraint
//! (2.57) keeps the line contact and brings the box onto the line; without it the
//! contact is lost.

use pushswarm::line_tracking::run;

#[test]
fn the_pushing_constraint_keeps_the_contact_on_either_side() {
    for offset in [0.05, -0.05] {
        let on = run(offset, true);
        assert!(on.max_contact_slip_m < 0.01, "{offset}: contact slipped {} m", on.max_contact_slip_m);
        assert!(on.final_line_error_m < 0.01, "{offset}: box {} m off the line", on.final_line_error_m);
        let off = run(offset, false);
        assert!(
            off.max_contact_slip_m > 3.0 * on.max_contact_slip_m && off.max_contact_slip_m > 0.02,
            "{offset}: without (2.57) the slip is {} m (with: {} m)",
            off.max_contact_slip_m,
            on.max_contact_slip_m
        );
    }
}

/// The condensed solver (issue 16, item 4) leaves the check's results unchanged within
/// 1 mm: the same QP, solved to a tighter tolerance than clarabel's.
#[test]
fn the_condensed_solver_tracks_the_line_as_clarabel_does() {
    use control::ltv_mpc::QpSolver;
    for constrained in [true, false] {
        let a = pushswarm::line_tracking::run_with(0.05, constrained, QpSolver::Clarabel);
        let b = pushswarm::line_tracking::run_with(0.05, constrained, QpSolver::Condensed);
        for (x, y, what) in [
            (a.max_contact_slip_m, b.max_contact_slip_m, "contact slip"),
            (a.final_line_error_m, b.final_line_error_m, "box off the line"),
        ] {
            assert!((x - y).abs() < 1e-3, "constrained {constrained}: {what} {x} (clarabel) vs {y} (condensed)");
        }
        let path = a.object.iter().zip(&b.object).map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1])).fold(0.0, f64::max);
        assert!(path < 1e-3, "constrained {constrained}: the box's paths differ by {path} m");
    }
}
