//! Contact configuration selection, thesis §3.1.6: random candidates → the
//! compatibility filter → the best by MHD → a local refinement (3.9)–(3.10).
//!
//! A configuration is the contacts' polar angles on the object (sorted, about the
//! centre of mass). Filters, as §3.1.4–§3.1.6 list them: (a) no two robots overlap,
//! (b) every inward normal within ±π/2 of the initial velocity, (c) the task's wrenches
//! inside the grasp's cone. The refinement of (3.9)–(3.10) maximises the MHD under the
//! same constraints; the thesis gives neither solver nor parametrisation: ours is a
//! coordinate search on the angles, shrinking its step, that accepts a move only when
//! every constraint still holds (the Boolean test makes the problem non-smooth).

use super::compat::{compatible, grasp_wrenches, task_wrenches};
use super::indices::{mhd, MhdForm};
use super::{Contact, LimitSurface, Wrench};
use crate::P2;

/// What the selection knows of the task and the robots.
pub struct Problem<'a> {
    /// The contact at a polar angle (`None` where there is none, e.g. a corner).
    pub contact_at: &'a dyn Fn(f64) -> Option<Contact>,
    pub robots: usize,
    /// Robot radius, m: robots stand at contact + radius × outward normal.
    pub robot_radius: f64,
    pub contact_mu: f64,
    pub limit_surface: LimitSurface,
    /// The task's body twists and its initial translational velocity direction.
    pub twists: &'a [[f64; 3]],
    pub initial_velocity: P2,
    pub mhd_form: MhdForm,
}

/// A candidate with what the selection computed of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub angles: Vec<f64>,
    pub contacts: Vec<Contact>,
    pub compatible: bool,
    pub mhd: f64,
}

impl Problem<'_> {
    fn task(&self) -> Vec<Wrench> {
        task_wrenches(&self.limit_surface, self.twists, self.limit_surface.gamma)
    }

    /// The contacts of `angles` if they pass filters (a) and (b).
    pub fn admissible(&self, angles: &[f64]) -> Option<Vec<Contact>> {
        let contacts: Vec<Contact> = angles.iter().map(|a| (self.contact_at)(*a)).collect::<Option<_>>()?;
        let centre = |c: &Contact| [c.p[0] - self.robot_radius * c.n[0], c.p[1] - self.robot_radius * c.n[1]];
        for (i, a) in contacts.iter().enumerate() {
            if a.n[0] * self.initial_velocity[0] + a.n[1] * self.initial_velocity[1] <= 0.0 {
                return None;
            }
            for b in &contacts[i + 1..] {
                let (p, q) = (centre(a), centre(b));
                if (p[0] - q[0]).hypot(p[1] - q[1]) < 2.0 * self.robot_radius {
                    return None;
                }
            }
        }
        Some(contacts)
    }

    /// Evaluates `angles`: filters (a), (b), then the test (c) and the MHD.
    pub fn evaluate(&self, angles: &[f64]) -> Option<Candidate> {
        let contacts = self.admissible(angles)?;
        let g = grasp_wrenches(&contacts, self.contact_mu, self.limit_surface.gamma, true);
        let task = self.task();
        Some(Candidate {
            angles: angles.to_vec(),
            compatible: compatible(&g, &task),
            mhd: mhd(&g, &task, self.mhd_form),
            contacts,
        })
    }

    /// The better of two candidates for the form's direction (cosine: larger is better,
    /// as (3.9) maximises it; angle: a distance, smaller is better).
    fn better(&self, a: &Candidate, b: &Candidate) -> bool {
        match self.mhd_form {
            MhdForm::Cosine => a.mhd > b.mhd,
            MhdForm::Angle => a.mhd < b.mhd,
        }
    }

    /// §3.1.6: `k` random sorted configurations that pass filters (a) and (b) (angles
    /// from `draw`, uniform in [0, 1); at most 1000 `k` draws), the compatible ones, the
    /// best by MHD, refined. `None` when no candidate is compatible.
    pub fn select(&self, k: usize, draw: &mut dyn FnMut() -> f64) -> Option<Candidate> {
        let mut best: Option<Candidate> = None;
        let mut admitted = 0;
        for _ in 0..1000 * k {
            if admitted == k {
                break;
            }
            let mut a: Vec<f64> = (0..self.robots).map(|_| draw() * std::f64::consts::TAU).collect();
            a.sort_by(f64::total_cmp);
            let Some(c) = self.evaluate(&a) else { continue };
            admitted += 1;
            if let Some(c) = Some(c).filter(|c| c.compatible) {
                if best.as_ref().is_none_or(|b| self.better(&c, b)) {
                    best = Some(c);
                }
            }
        }
        best.map(|b| self.refine(b))
    }

    /// (3.9)–(3.10): a coordinate search from `start`, steps 0.2 rad halving to 0.005.
    pub fn refine(&self, start: Candidate) -> Candidate {
        let mut best = start;
        let mut step = 0.2;
        while step > 0.005 {
            let mut moved = false;
            for i in 0..best.angles.len() {
                for d in [step, -step] {
                    let mut a = best.angles.clone();
                    a[i] = (a[i] + d).rem_euclid(std::f64::consts::TAU);
                    if let Some(c) = self.evaluate(&a).filter(|c| c.compatible) {
                        if self.better(&c, &best) {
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

    fn problem<'a>(
        contact_at: &'a dyn Fn(f64) -> Option<Contact>,
        twists: &'a [[f64; 3]],
        form: MhdForm,
    ) -> Problem<'a> {
        Problem {
            contact_at,
            robots: 3,
            robot_radius: 0.05,
            contact_mu: 0.2,
            limit_surface: LimitSurface::new(0.6, 0.3, 0.0072, 9.81),
            twists,
            initial_velocity: [1.0, 0.0],
            mhd_form: form,
        }
    }

    #[test]
    fn the_selection_on_the_thesis_ellipse_is_compatible_behind_the_object_and_refinement_never_worsens() {
        // The thesis §3.2 ellipse (semi-axes 0.5, 0.2), pushed along a sinusoid at
        // constant orientation.
        let ellipse = |t: f64| Some(Contact::on_ellipse(0.5, 0.2, t));
        let tr = Trajectory {
            path: Path::Sinusoidal { amplitude_m: 0.15, wavelength_m: 1.5 },
            length_m: 1.5,
            duration_s: 30.0,
            heading: Heading::Constant,
            direction: 0.0,
        };
        let twists = tr.samples(40);
        for form in [MhdForm::Cosine, MhdForm::Angle] {
            let p = problem(&ellipse, &twists, form);
            let mut seed = 12345u64;
            let mut draw = move || {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (seed >> 11) as f64 / (1u64 << 53) as f64
            };
            let c = p.select(400, &mut draw).expect("a compatible configuration");
            assert!(c.compatible);
            // Filter (b): every contact behind the object (inward normal along +x).
            assert!(c.contacts.iter().all(|k| k.n[0] > 0.0), "{:?}", c.angles);
            // Refinement never makes it worse than the best random candidate: check the
            // start of a refinement against its end.
            let start = p.evaluate(&c.angles).unwrap();
            let refined = p.refine(start.clone());
            assert!(!p.better(&start, &refined));
        }
        // Pushing from the front is filtered out.
        let p = problem(&ellipse, &twists, MhdForm::Angle);
        assert!(p.evaluate(&[0.0, 0.3, -0.3]).is_none());
    }
}
