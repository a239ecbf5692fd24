//! The team task (thesis ch. 3): the configuration judged before the push (the
//! compatibility test of §3.1.2 and the indices of §3.1.3), the push watched frame by
//! frame (contact kept, the object's tracking), and the run's metrics measured from the
//! frames' poses and the plant's contact forces: δ (3.2), E (3.3).
//!
//! Contact-loss rule (the thesis's success is "contact maintained for the whole push"):
//! a robot has lost its contact when, during the push, its disc has been more than
//! [`GAP_M`] off the object's outline for `loss_s`. Geometric, not by force: a robot
//! the push does not need (one at the side on a straight push) rides along touching
//! with no force, and keeps its contact. The run goes on to the trajectory's end either
//! way, so δ and E are measured over the whole push. Under the force procedure (§3.2)
//! a robot is also not counted off while the force QP gives it less than [`NEEDED_N`]:
//! its law (3.25) then only tracks its place, and nothing asks it to touch.

use crate::{Coordinator, CoordinatorStep};
use mechanics::geometry as geo;
use mechanics::grasp::compat::{compatible, grasp_wrenches, task_wrenches};
use mechanics::grasp::indices::{composed_quality, dexterity, extension, mhd, MhdForm};
use mechanics::grasp::metrics;
use mechanics::kinematics::wrap_angle;
use mechanics::P2;
use protocol::scenario::team::{force_distribution, ForceTask};
use protocol::scenario::{team, Procedure, TaskSpec, TeamSpec};
use protocol::{Metrics, TaskKind, TeamContact, WorldFrame};

/// Below this a contact force counts as none, N.
const TOUCH_N: f64 = 1e-3;
/// Force procedure: a robot the QP asks for less than this is not needed, N.
const NEEDED_N: f64 = 0.02;
/// A robot further than this from the object's outline is not touching it, m.
pub const GAP_M: f64 = 0.01;

/// What the coordinator follows of a team run.
#[derive(Debug, Default)]
pub(crate) struct TeamWatch {
    judged: Metrics,
    last_touch: Vec<f64>,
    lost_at: Vec<Option<f64>>,
    object: Vec<[f64; 3]>,
    robots: Vec<Vec<P2>>,
    forces: Vec<Vec<P2>>,
    points: Vec<Vec<P2>>,
    errors: Vec<(f64, f64)>,
    peak_n: f64,
    /// Force procedure: the QP's residual and solve time (µs) per frame.
    residuals: Vec<f64>,
    qp_us: Vec<f64>,
}

fn spec(sc: &protocol::Scenario) -> &TeamSpec {
    match &sc.task {
        TaskSpec::Team(t) => t,
        _ => unreachable!("team scenario"),
    }
}

impl Coordinator {
    /// The task message of a team scenario.
    pub(crate) fn team_kind(&self) -> TaskKind {
        let t = spec(&self.sc);
        let o = &self.sc.objects[t.object as usize];
        let contacts = t
            .contacts
            .iter()
            .enumerate()
            .filter_map(|(i, a)| {
                team::contact_on(&o.shape, *a).map(|c| TeamContact {
                    robot: i as u32,
                    angle: *a,
                    point: c.p,
                    normal: c.n,
                })
            })
            .collect();
        TaskKind::Team {
            object: t.object,
            start: o.pose,
            trajectory: t.trajectory.clone(),
            start_s: t.start_s,
            contacts,
            procedure: t.procedure,
            gains: t.gains,
        }
    }

    /// The compatibility test's verdict and the indices of the scenario's configuration.
    pub(crate) fn team_judge(&self) -> TeamWatch {
        let t = spec(&self.sc);
        let o = &self.sc.objects[t.object as usize];
        let contacts: Vec<_> = t.contacts.iter().filter_map(|a| team::contact_on(&o.shape, *a)).collect();
        let ls = team::limit_surface(o);
        let mu = team::contact_mu(o, &self.sc.robot_model);
        let g = grasp_wrenches(&contacts, mu, ls.gamma, true);
        let w = task_wrenches(&ls, &t.trajectory.trajectory().samples(40), ls.gamma);
        let n = contacts.len();
        TeamWatch {
            judged: Metrics {
                compatible: Some(u8::from(compatible(&g, &w))),
                i_d: Some(composed_quality(&contacts)),
                i_e: Some(extension(&contacts)),
                i_g: Some(dexterity(&contacts, ls.gamma)),
                mhd: Some(mhd(&g, &w, MhdForm::Angle)),
                mhd_cosine: Some(mhd(&g, &w, MhdForm::Cosine)),
                ..Metrics::default()
            },
            last_touch: vec![t.start_s; n],
            lost_at: vec![None; n],
            robots: vec![Vec::new(); n],
            forces: vec![Vec::new(); n],
            points: vec![Vec::new(); n],
            ..TeamWatch::default()
        }
    }

    pub(crate) fn step_team(&mut self, frame: &WorldFrame, out_of_time: bool) -> CoordinatorStep {
        let t = spec(&self.sc).clone();
        let tr = t.trajectory.trajectory();
        let end = t.start_s + tr.duration_s;
        let o = frame.objects.iter().find(|o| o.id == t.object);
        let watch = self.team.get_or_insert_with(Default::default);
        if let (Some(o), true) = (o, frame.time_s >= t.start_s && frame.time_s <= end) {
            let pose = [o.pose.x, o.pose.y, o.pose.theta];
            watch.object.push(pose);
            let (want, _) = tr.world(self.sc.objects[t.object as usize].pose, frame.time_s - t.start_s);
            watch.errors.push(((pose[0] - want[0]).hypot(pose[1] - want[1]), wrap_angle(pose[2] - want[2]).abs()));
            let outline =
                geo::transform(&self.sc.objects[t.object as usize].shape.outline(), pose[0], pose[1], pose[2]);
            let radius = self.sc.robot_model.body_radius;
            // Force procedure: the forces the agents' QP asks of each robot, this frame.
            let asked: Option<Vec<(u32, P2)>> = (t.procedure == Procedure::Force).then(|| {
                let TaskKind::Team { contacts, .. } = &self.current else { return Vec::new() };
                let start = self.sc.objects[t.object as usize].pose;
                let Some(task) = ForceTask::of(&self.sc, t.object, start, &t.trajectory, t.start_s, contacts, t.gains)
                else {
                    return Vec::new();
                };
                let t0 = std::time::Instant::now();
                let (forces, residual) = force_distribution(o, &task, frame.time_s);
                watch.qp_us.push(t0.elapsed().as_secs_f64() * 1e6);
                watch.residuals.push(residual);
                contacts.iter().map(|c| c.robot).zip(forces).collect()
            });
            for (i, r) in frame.robots.iter().enumerate().take(watch.robots.len()) {
                watch.robots[i].push([r.pose.x, r.pose.y]);
                let centre = [r.pose.x, r.pose.y];
                let gap = if geo::contains(&outline, centre) {
                    0.0
                } else {
                    geo::dist_to_boundary(&outline, centre) - radius
                };
                // Under the force procedure a robot the QP gives no force is not pushing
                // by design: being off the object then is no loss.
                let idle =
                    asked.as_ref().is_some_and(|f| f.iter().any(|(id, f)| *id == r.id && f[0].hypot(f[1]) < NEEDED_N));
                if gap <= GAP_M || idle {
                    watch.last_touch[i] = frame.time_s;
                }
                let c = frame.contacts.iter().find(|c| c.robot == r.id && c.object == t.object);
                let touching = c.filter(|c| c.force[0].hypot(c.force[1]) > TOUCH_N);
                match touching {
                    Some(c) => {
                        watch.forces[i].push(c.force);
                        watch.points[i].push(c.point);
                        watch.peak_n = watch.peak_n.max(c.force[0].hypot(c.force[1]));
                    }
                    None => {
                        let (s, co) = r.pose.theta.sin_cos();
                        let rr = self.sc.robot_model.body_radius;
                        watch.forces[i].push([0.0; 2]);
                        watch.points[i].push([r.pose.x + rr * co, r.pose.y + rr * s]);
                    }
                }
                if frame.time_s - watch.last_touch[i] > t.loss_s && watch.lost_at[i].is_none() {
                    watch.lost_at[i] = Some(frame.time_s);
                }
            }
        }
        if frame.time_s < end + 0.5 && !out_of_time {
            let kind = self.current.clone();
            return self.advance(frame, kind, None);
        }
        let w = self.team.take().unwrap_or_default();
        let losses: Vec<(usize, f64)> = w.lost_at.iter().enumerate().filter_map(|(i, l)| l.map(|l| (i, l))).collect();
        let success = losses.is_empty() && !w.object.is_empty();
        if success {
            self.reached[0] = Some(frame.time_s);
        }
        let reason = match losses.first() {
            Some((i, at)) => format!("robot {i} lost its contact at t = {at:.2} s ({} robots lost it)", losses.len()),
            None if w.object.is_empty() => "the object was not in the frames".to_string(),
            None => "every robot kept its contact for the whole push".to_string(),
        };
        let qp_us = (!w.qp_us.is_empty()).then(|| mechanics::stats::median_p99(&mut w.qp_us.clone()));
        let n = w.errors.len().max(1) as f64;
        let rms = |f: fn(&(f64, f64)) -> f64| (w.errors.iter().map(|e| f(e).powi(2)).sum::<f64>() / n).sqrt();
        let max = |f: fn(&(f64, f64)) -> f64| w.errors.iter().map(f).fold(0.0, f64::max);
        // The forces of step k → k+1 are those the frame after it reports.
        let forces: Vec<Vec<P2>> = w.forces.iter().map(|f| f.iter().skip(1).copied().collect()).collect();
        let metrics = Metrics {
            team_delta: Some(metrics::effectiveness(&w.object, &w.robots, tr.path_length())),
            team_energy_n: Some(metrics::energy(&forces, &w.points)),
            contact_losses: Some(losses.len() as u32),
            tracking_rms_m: Some(rms(|e| e.0)),
            tracking_max_m: Some(max(|e| e.0)),
            tracking_rms_rad: Some(rms(|e| e.1)),
            tracking_max_rad: Some(max(|e| e.1)),
            peak_contact_force_n: Some(w.peak_n),
            qp_residual_rms_n: (!w.residuals.is_empty())
                .then(|| (w.residuals.iter().map(|r| r * r).sum::<f64>() / w.residuals.len() as f64).sqrt()),
            qp_residual_max_n: (!w.residuals.is_empty()).then(|| w.residuals.iter().copied().fold(0.0, f64::max)),
            force_qp_median_us: qp_us.map(|m| m.0),
            force_qp_p99_us: qp_us.map(|m| m.1),
            total_time_s: Some(frame.time_s),
            ..w.judged
        };
        let summary = self.summarize(frame, success, reason, metrics);
        self.end(frame, summary)
    }
}
