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
