//! The `track` behaviour (thesis §2.3.4 and §2.4.6): a robot follows its task's
//! reference path, by the NMPC with wheel-slip avoidance ([`control::nmpc`], torques
//! out, for a robot with dynamics) or by the LTV MPC of §2.4 ([`control::ltv_mpc`],
//! wheel speeds out) with, while it pushes an object, the contact-force constraint
//! (2.53) or the curvature constraint (2.57) built from the object's measured pose.

use control::ltv_mpc::forces::ForceConstraint;
use control::ltv_mpc::{LtvMpc, MpcParams, PushConstraint};
use control::nmpc::model::RobotParams;
use control::nmpc::{Nmpc, NmpcParams};
use control::reference::Trajectory;
use mechanics::kinematics::DiffDrive;
use mechanics::stable_push::{curvature_limits, LimitSurface, LineContact};
use mechanics::timing::Stopwatch;
use mechanics::P2;
use protocol::scenario::{Bumper, ContactModel, Scenario, TrackController, TrackSpec};
use protocol::{AgentState, ObjectState, PushReport, RobotState};

/// What one step commands.
pub struct TrackOutput {
    /// Wheel torques [left, right], N m (the NMPC), or none.
    pub torque: Option<[f64; 2]>,
    /// Wheel speeds (left, right), rad/s (the LTV MPC).
    pub wheels: (f64, f64),
    pub state: AgentState,
    /// Distance from the reference point now, m.
    pub error: f64,
    /// The NMPC's outcome this step.
    pub nmpc: Option<control::nmpc::NmpcOutput>,
}

/// The pushed object as the LTV MPC's constraints need it.
struct Pushed {
    id: u32,
    outline: Vec<P2>,
    ls: LimitSurface,
    mu: f64,
    bumper_width: f64,
    bumper_offset: f64,
    model: ContactModel,
}

enum Controller {
    Nmpc(Box<Nmpc>),
    Ltv { mpc: Box<LtvMpc>, cmd: (f64, f64), drive: DiffDrive, pushed: Option<Pushed> },
}

pub struct Tracker {
    controller: Controller,
    reference: Trajectory,
    start_s: f64,
    horizon: usize,
    ts: f64,
    window: Vec<[f64; 5]>,
    solve_ms: Vec<f64>,
    stopwatch: Stopwatch,
    report: PushReport,
}

impl Tracker {
    /// The controller for `track` from the path's start `start`, with the scenario's
    /// robot and `[controller.track]`.
    pub fn new(sc: &Scenario, track: &TrackSpec, start: [f64; 3], stopwatch: Stopwatch) -> Result<Self, String> {
        let m = &sc.robot_model;
        let c = &sc.controller.track;
        let controller = match c.controller {
            TrackController::Nmpc => {
                let d = m.dynamics.as_ref().ok_or("the NMPC needs robot_model.dynamics")?;
                let robot = RobotParams {
                    mass: m.mass,
                    body_mass: d.body_mass,
                    inertia: d.inertia,
                    wheel_inertia: d.wheel_inertia,
                    half_axle: m.axle_length / 2.0,
                    wheel_radius: m.wheel_radius,
                    com_offset: d.com_offset,
                    com_height: d.com_height,
                    caster_offset: d.caster_offset,
                    gravity: 9.81,
                };
                let def = NmpcParams::default();
                let p = NmpcParams {
                    horizon: c.horizon,
                    control_horizon: c.control_horizon,
                    ts: sc.time.tick_s,
                    q: c.q.unwrap_or(def.q),
                    terminal_scale: c.terminal_scale.unwrap_or(def.terminal_scale),
                    mu: c.model_wheel_friction.unwrap_or(m.wheel_friction),
                    slip_constraint: c.slip_constraint,
                    position_limit: c.position_limit_m,
                    wheel_speed_max: c.wheel_speed_max_rad_s,
                    max_torque: d.max_torque,
                    ..def
                };
                Controller::Nmpc(Box::new(Nmpc::new(p, robot)))
            }
            TrackController::LtvMpc => {
                let drive = m.diff_drive();
                let mut mpc = LtvMpc::new(MpcParams {
                    horizon: c.horizon,
                    ts: sc.time.tick_s,
                    q: c.q.unwrap_or([15.0, 20.0, 5.0, 1.0, 1.0]),
                    terminal_scale: c.terminal_scale.unwrap_or(50.0),
                    wheel_speed_max: drive.max_speed() * 0.9,
                    axle_length: drive.axle_length,
                    contact_forces: c.contact == ContactModel::Forces,
                    ..MpcParams::default()
                });
                mpc.set_stopwatch(stopwatch);
                let pushed = match (track.object, &m.bumper, c.contact) {
                    (Some(id), Bumper::Flat { width, offset, .. }, model) if model != ContactModel::None => {
                        let o = sc.objects.get(id as usize).ok_or("no such object")?;
                        let outline = o.shape.outline();
                        Some(Pushed {
                            id,
                            ls: LimitSurface::of_footprint(&outline, o.mass, o.floor_friction),
                            outline,
                            mu: o.contact_friction.min(m.contact_friction),
                            bumper_width: *width,
                            bumper_offset: *offset,
                            model,
                        })
                    }
                    _ => None,
                };
                Controller::Ltv { mpc: Box::new(mpc), cmd: (0.0, 0.0), drive, pushed }
            }
        };
        Ok(Self {
            controller,
            window: Vec::with_capacity(c.horizon),
            horizon: c.horizon,
            ts: sc.time.tick_s,
            // The reference the coordinator judges against (`coordinator::track::reference`).
            reference: Trajectory::along(
                &track.polyline(start),
                track.speed_m_s,
                track.accel_m_s2,
                sc.time.tick_s,
                false,
            ),
            start_s: track.start_s,
            solve_ms: Vec::new(),
            stopwatch,
            report: PushReport::default(),
        })
    }

    /// The MPC's steps, failures and solve times so far.
    pub fn report(&self) -> PushReport {
        let mut r = self.report.clone();
        if !self.solve_ms.is_empty() {
            let mut v = self.solve_ms.clone();
            (r.mpc_solve_median_ms, r.mpc_solve_p99_ms) = mechanics::stats::median_p99(&mut v);
            r.mpc_solve_max_ms = v[v.len() - 1];
        }
        r
    }

    /// One control period at time `t` from the robot's state in the frame (and the
    /// frame's objects, for a pushing constraint).
    pub fn step(&mut self, me: &RobotState, objects: &[ObjectState], t: f64) -> TrackOutput {
        let th = me.pose.theta;
        let tau = t - self.start_s;
        let now = self.reference.at(tau);
        let error = (me.pose.x - now.x).hypot(me.pose.y - now.y);
        let state = if tau < 0.0 {
            AgentState::Holding
        } else if tau > self.reference.duration() {
            AgentState::Arrived
        } else {
            AgentState::Tracking
        };
        self.report.mpc_steps += 1;
        match &mut self.controller {
            Controller::Nmpc(nmpc) => {
                let v = me.twist.vx * th.cos() + me.twist.vy * th.sin();
                let q0 = [me.pose.x, me.pose.y, th, v, me.twist.omega];
                self.window.clear();
                for k in 1..=self.horizon {
                    let r = self.reference.at(tau + k as f64 * self.ts);
                    self.window.push([r.x, r.y, r.theta, r.v, r.omega]);
                }
                let (out, secs) = self.stopwatch.time(|| nmpc.step(&q0, &self.window));
                self.solve_ms.push(secs * 1e3);
                let out = match out {
                    Ok(o) => o,
                    Err(_) => {
                        self.report.mpc_failures += 1;
                        return TrackOutput { torque: Some([0.0; 2]), wheels: (0.0, 0.0), state, error, nmpc: None };
                    }
                };
                if !out.solved {
                    self.report.mpc_failures += 1;
                }
                // The NMPC's input is [τ_R, τ_L].
                TrackOutput {
                    torque: Some([out.torque[1], out.torque[0]]),
                    wheels: (0.0, 0.0),
                    state,
                    error,
                    nmpc: Some(out),
                }
            }
            Controller::Ltv { mpc, cmd, drive, pushed } => {
                let x = [me.pose.x, me.pose.y, th, cmd.0, cmd.1];
                let object = pushed.as_ref().and_then(|p| objects.iter().find(|o| o.id == p.id).map(|o| (p, o)));
                let contact =
                    object.and_then(|(p, o)| crate::contact::measure(&p.outline, p.bumper_width, &me.pose, &o.pose));
                let mut curvature = None;
                match (object, contact) {
                    (Some((p, _)), Some(c)) if p.model == ContactModel::Forces => {
                        mpc.set_force_constraint(Some(ForceConstraint {
                            p_or: c.p_or,
                            theta_or: c.theta_or,
                            contacts: [[p.bumper_offset, c.y[0]], [p.bumper_offset, c.y[1]]],
                            mu: p.mu,
                            f_max: p.ls.f_max,
                            m_max: p.ls.m_max,
                            speed: now.v.abs().max(0.05),
                        }))
                    }
                    (Some((p, _)), Some(c)) => {
                        mpc.set_force_constraint(None);
                        let lc = LineContact {
                            side_distance: c.p_or[0] - p.bumper_offset,
                            lateral_offset: 0.5 * (c.y[0] + c.y[1]) - c.p_or[1],
                            half_width: 0.5 * (c.y[1] - c.y[0]),
                            axle_to_bumper: p.bumper_offset,
                            friction: p.mu,
                        };
                        curvature = curvature_limits(&lc, &p.ls).map(|l| PushConstraint {
                            r_plus: l.plus,
                            r_minus: l.minus,
                            y_or: 0.0,
                        });
                    }
                    _ => mpc.set_force_constraint(None),
                }
                let out = mpc.step(&x, &self.reference, tau, curvature, &[]);
                self.solve_ms.push(out.solve_time_s * 1e3);
                if !out.solved {
                    self.report.mpc_failures += 1;
                }
                let (l, r) = drive.wheels(out.v, out.omega);
                let (l, r) = drive.saturate(l, r);
                *cmd = drive.unicycle(l, r);
                TrackOutput { torque: None, wheels: (l, r), state, error, nmpc: None }
            }
        }
    }
}
