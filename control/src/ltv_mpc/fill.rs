//! Writing one step's values into the LTV MPC's QP: the dynamics (2.47), the input and
//! rate bounds (2.50c–e), the wheel-speed rows, the pushing constraint (2.57) and the
//! obstacle half-planes (2.59)–(2.61).

use super::{u_col, DiscObstacle, LtvMpc, PushConstraint, WHEEL_SIGNS};
use crate::error_model::State;

impl LtvMpc {
    /// Write this step's values into A, b and q.
    pub(super) fn fill(&mut self, push: Option<PushConstraint>, obstacles: &[DiscObstacle], state: &State) {
        let h = self.p.horizon;
        let r = &self.rows;
        // Dynamics: e_{i+1} − A_i e_i − B_i u_i = c_i (+ A_0 e_0 for i = 0).
        for i in 0..h {
            let s = &self.steps[i];
            let row = r.dynamics + 5 * i;
            for k in 0..5 {
                let mut rhs = s.c[k];
                if i == 0 {
                    rhs += (0..5).map(|j| s.a[k][j] * self.e_pred[0][j]).sum::<f64>();
                }
                self.b[row + k] = rhs;
            }
            if i > 0 {
                for (q, &slot) in self.slots.a[i - 1].iter().enumerate() {
                    self.a.set(slot, -s.a[q / 5][q % 5]);
                }
            }
            for (q, &slot) in self.slots.b[i].iter().enumerate() {
                self.a.set(slot, -s.b[q / 2][q % 2]);
            }
        }
        // Input and rate bounds (2.50c–e).
        for i in 0..h {
            for k in 0..2 {
                self.b[r.input + 4 * i + 2 * k] = self.p.u_max[k];
                self.b[r.input + 4 * i + 2 * k + 1] = self.p.u_max[k];
                let prev = if i == 0 { self.u_prev[k] } else { 0.0 };
                self.b[r.rate + 4 * i + 2 * k] = self.p.du_max[k] + prev;
                self.b[r.rate + 4 * i + 2 * k + 1] = self.p.du_max[k] - prev;
            }
        }
        let half = self.p.axle_length / 2.0;
        for j in 1..=h {
            let rf = &self.refs[j];
            for (q, (sv, sw)) in WHEEL_SIGNS.into_iter().enumerate() {
                self.b[r.wheel + 4 * (j - 1) + q] = self.p.wheel_speed_max - sv * rf.v - sw * half * rf.omega;
            }
            // (2.57): −k+ e_v + e_ω ≤ k+ v_d − ω_d and k− e_v − e_ω ≤ −k− v_d + ω_d.
            let row = r.push + 2 * (j - 1);
            let sl = self.slots.push[j - 1];
            match push {
                Some(pc) => {
                    let kp = 1.0 / (pc.r_plus + pc.y_or);
                    let km = 1.0 / (pc.r_minus + pc.y_or);
                    self.a.set(sl[0], -kp);
                    self.a.set(sl[1], 1.0);
                    self.a.set(sl[2], km);
                    self.a.set(sl[3], -1.0);
                    self.b[row] = kp * rf.v - rf.omega;
                    self.b[row + 1] = -km * rf.v + rf.omega;
                }
                None => {
                    sl.iter().for_each(|&s| self.a.set(s, 0.0));
                    self.b[row] = 1.0;
                    self.b[row + 1] = 1.0;
                }
            }
        }
        // Obstacles (2.59)–(2.61): the nearest M discs, each a half-plane through the
        // point q_i of its circle closest to the robot, normal q_i − p_0.
        let p0 = [state[0], state[1]];
        self.nearest.clear();
        for (k, o) in obstacles.iter().enumerate() {
            let d = (p0[0] - o.center[0]).hypot(p0[1] - o.center[1]) - o.radius;
            self.nearest.push((d, k));
        }
        let m_obs = self.p.max_obstacles;
        let take = self.nearest.len().min(m_obs);
        if take > 0 && self.nearest.len() > m_obs {
            self.nearest.select_nth_unstable_by(take - 1, |a, b| a.0.total_cmp(&b.0));
        }
        for m in 0..m_obs {
            let half_plane = (m < take).then(|| {
                let o = obstacles[self.nearest[m].1];
                let (dx, dy) = (p0[0] - o.center[0], p0[1] - o.center[1]);
                let d = dx.hypot(dy).max(1e-9);
                let qi = [o.center[0] + o.radius * dx / d, o.center[1] + o.radius * dy / d];
                // (2.60)'s normal q_i − p_0, taken as a unit vector from the centre: the
                // same half-plane while the robot is outside, but it does not vanish
                // (and let the robot in) when the robot reaches the circle.
                let n = [-dx / d, -dy / d];
                (n, n[0] * qi[0] + n[1] * qi[1])
            });
            for j in 1..=h {
                let row = r.obs + m_obs * (j - 1) + m;
                let sl = self.slots.obs[m_obs * (j - 1) + m];
                match half_plane {
                    // n·(p_d + R(θ_d) e_xy) ≤ n·q  (2.61)
                    Some((n, bc)) => {
                        let rf = &self.refs[j];
                        let (s, c) = rf.theta.sin_cos();
                        self.a.set(sl[0], n[0] * c + n[1] * s);
                        self.a.set(sl[1], -n[0] * s + n[1] * c);
                        self.b[row] = bc - n[0] * rf.x - n[1] * rf.y;
                    }
                    None => {
                        self.a.set(sl[0], 0.0);
                        self.a.set(sl[1], 0.0);
                        self.b[row] = 1.0;
                    }
                }
            }
        }
        // (2.53) (contact-force mode): the rigid twist minus D f_c within ± the slack.
        if self.p.contact_forces {
            let rows = self.force.map(|fc| fc.rows());
            for i in 0..h {
                let (se, sf) = (self.slots.force_e[i], self.slots.force_f[i]);
                let row = r.force + 6 * i;
                match &rows {
                    Some(fr) => {
                        let rf = &self.refs[i + 1];
                        for c in 0..3 {
                            let rigid = fr.a_v[c] * rf.v + fr.a_w[c] * rf.omega;
                            for (k, sign) in [(0usize, 1.0f64), (1, -1.0)] {
                                let q = 2 * c + k;
                                self.a.set(se[2 * q], sign * fr.a_v[c]);
                                self.a.set(se[2 * q + 1], sign * fr.a_w[c]);
                                for m in 0..4 {
                                    self.a.set(sf[4 * q + m], -sign * fr.d[c][m]);
                                }
                                self.b[row + q] = -sign * rigid;
                            }
                        }
                    }
                    None => {
                        se.iter().chain(sf.iter()).for_each(|&s| self.a.set(s, 0.0));
                        (0..6).for_each(|q| self.b[row + q] = 1.0);
                    }
                }
            }
        }
        // Δu of the first step is measured from the previous input.
        for k in 0..2 {
            self.q[u_col(0, k)] = -2.0 * self.p.r_du[k] * self.u_prev[k];
        }
    }
}
