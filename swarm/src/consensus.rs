//! Dynamic average consensus for the swarm mean (thesis §4.4): each agent tracks the
//! mean of all robot positions from its own position and its Voronoi neighbours'
//! estimates only,
//!   x_i(k) = x_i(k−1) + Σ_j w_ij (x_j(k−1) − x_i(k−1)) + p_i(k) − p_i(k−1),
//! with Metropolis weights w_ij = 1 / (1 + max(deg_i, deg_j)), which are symmetric, so
//! the average of the estimates stays the average of the positions.
//!
//! The same recursion tracks any per-robot signal. For the covering mean (ours) each
//! agent tracks r_i = [x, y, w·(x − o_x), w·(y − o_y), w] with w_i its covering weight (1
//! behind the object, 0 while the per-robot field takes it round,
//! `potential::covering_weight`) and o the object's centre, which every agent sees in
//! the frame: the covering robots' mean is then a ratio of the weighted averages
//! ([`steering_mean`]). Positions relative to the object keep the weighted entries small:
//! when a robot's weight changes by Δw, its own estimate of the weighted sum jumps by
//! Δw·(p − o), a few decimetres, not by Δw times its position in the arena. The origin
//! moves with the object, so each tick adds (w̄_i − w_i)·Δo to agent i's weighted
//! entries; these average to zero over the agents (the average still tracks the signals'
//! exactly) and are a few millimetres per tick at most (the object moves about 6 mm a
//! tick at the e-puck's top speed).

use crate::potential::{self, Field};
use crate::P2;

/// One agent's estimator of the average of a D-dimensional signal.
#[derive(Debug, Clone, PartialEq)]
pub struct Consensus<const D: usize> {
    pub estimate: Option<[f64; D]>,
    last_signal: [f64; D],
}

impl<const D: usize> Default for Consensus<D> {
    fn default() -> Self {
        Self { estimate: None, last_signal: [0.0; D] }
    }
}

/// A neighbour's broadcast: its estimate of the previous tick and its degree then.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beacon<const D: usize> {
    pub estimate: [f64; D],
    pub degree: usize,
}

impl<const D: usize> Consensus<D> {
    /// Advances with this tick's own signal and the neighbours' beacons.
    pub fn step(&mut self, signal: [f64; D], degree: usize, neighbours: &[Beacon<D>]) -> [f64; D] {
        let x = match self.estimate {
            None => signal,
            Some(x) => {
                let mut nx: [f64; D] = std::array::from_fn(|k| x[k] + signal[k] - self.last_signal[k]);
                for b in neighbours {
                    let w = 1.0 / (1.0 + degree.max(b.degree) as f64);
                    for k in 0..D {
                        nx[k] += w * (b.estimate[k] - x[k]);
                    }
                }
                nx
            }
        };
        self.estimate = Some(x);
        self.last_signal = signal;
        x
    }
}

/// The signal r_i = [x, y, w·(x − o_x), w·(y − o_y), w] of robot `p` with covering weight
/// `w` (`potential::covering_weight`), relative to the object's centre `o`.
pub fn covering_signal(p: P2, w: f64, o: P2) -> [f64; 5] {
    [p[0], p[1], w * (p[0] - o[0]), w * (p[1] - o[1]), w]
}

/// Robot `p`'s [`covering_signal`] for the object at `p_o` pushed along `v_des`: its
/// covering weight with the covering mean, 0 without. The agents track its average and
/// the coordinator computes it exactly, from this one definition.
pub fn robot_signal(p: P2, p_o: P2, v_des: P2, field: &Field, covering: bool) -> [f64; 5] {
    let w = if covering { potential::covering_weight(p, p_o, v_des, field, potential::COVER_BAND_RAD) } else { 0.0 };
    covering_signal(p, w, p_o)
}

/// The mean the swarm steers by, from an estimate of [`covering_signal`]'s average over
/// `n` robots made relative to `o`. With the covering mean: the covering robots' mean
/// with all robots' mean counted as one more covering robot, (Σ_cov p + x̄) / (n_cov + 1),
/// continuous as robots join and leave and all robots' mean when none covers. Without
/// it, all robots' mean.
///
/// A dynamic consensus estimate is not always a possible average: after a robot leaves,
/// the estimated share w̄ = n_cov / n of the agents near it passes near or below 0, and
/// the ratio then multiplies the weighted entries' error by up to n. So the estimate is
/// first made consistent: the first moment about the mean, M = mean w·(p − x̄), of a
/// swarm inside a region of diameter `spread` satisfies |M| ≤ max(w̄, 0)·spread, and an
/// estimate outside that disc is projected onto it. The true average never is, so the
/// coordinator's exact mean is the same (up to rounding), and an agent that estimates
/// that nobody covers steers by all robots' mean.
pub fn steering_mean(estimate: &[f64; 5], n: usize, covering: bool, o: P2, spread: f64) -> P2 {
    let mean = [estimate[0], estimate[1]];
    if !covering {
        return mean;
    }
    // (Σ w p + x̄) / (Σ w + 1) = x̄ + M / (w̄ + 1/n).
    let share = estimate[4].max(0.0);
    let d = share + 1.0 / n.max(1) as f64;
    let m = [estimate[2] - estimate[4] * (mean[0] - o[0]), estimate[3] - estimate[4] * (mean[1] - o[1])];
    let (norm, lim) = (m[0].hypot(m[1]), share * spread);
    let k = if norm > lim { lim / norm } else { 1.0 };
    [mean[0] + k * m[0] / d, mean[1] + k * m[1] / d]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Five agents on a line graph, moving: the estimates track the true mean.
    #[test]
    fn estimates_converge_to_the_moving_mean() {
        let n = 5;
        let mut agents = vec![Consensus::<2>::default(); n];
        let deg = |i: usize| if i == 0 || i == n - 1 { 1 } else { 2 };
        let mut prev: Vec<Beacon<2>> = Vec::new();
        let mut err = 0.0;
        for k in 0..400 {
            let t = k as f64 * 0.05;
            let pos: Vec<P2> = (0..n).map(|i| [i as f64 + 0.1 * t, (i * i) as f64 * 0.1]).collect();
            let mut next: Vec<Beacon<2>> = Vec::new();
            for i in 0..n {
                let nb: Vec<Beacon<2>> = if prev.is_empty() {
                    vec![]
                } else {
                    [i.wrapping_sub(1), i + 1].iter().filter(|&&j| j < n).map(|&j| prev[j]).collect()
                };
                let x = agents[i].step(pos[i], deg(i), &nb);
                next.push(Beacon { estimate: x, degree: deg(i) });
            }
            let mean =
                [pos.iter().map(|p| p[0]).sum::<f64>() / n as f64, pos.iter().map(|p| p[1]).sum::<f64>() / n as f64];
            err = next.iter().map(|b| (b.estimate[0] - mean[0]).hypot(b.estimate[1] - mean[1])).fold(0.0, f64::max);
            // The average of the estimates is the true mean at every tick.
            let avg = [
                next.iter().map(|b| b.estimate[0]).sum::<f64>() / n as f64,
                next.iter().map(|b| b.estimate[1]).sum::<f64>() / n as f64,
            ];
            assert!((avg[0] - mean[0]).abs() < 1e-9 && (avg[1] - mean[1]).abs() < 1e-9);
            prev = next;
        }
        assert!(err < 1e-3, "estimates within 1 mm of the mean: {err}");
    }

    /// Six agents on a ring; robots 0–2 cover, then robot 2 goes round (w drops to 0):
    /// every agent's steering mean tracks (Σ_cov p + x̄) / (n_cov + 1), and is all
    /// robots' mean when none covers.
    #[test]
    fn the_weighted_estimates_track_the_covering_mean() {
        const O: P2 = [0.3, -0.2];
        let n = 6;
        let mut agents = vec![Consensus::<5>::default(); n];
        let mut prev: Vec<Beacon<5>> = Vec::new();
        let pos: Vec<P2> = (0..n).map(|i| [(i as f64).cos(), (i as f64).sin()]).collect();
        let steer = |prev: &[Beacon<5>], covering: bool| -> Vec<P2> {
            prev.iter().map(|b| steering_mean(&b.estimate, n, covering, O, 2.0)).collect()
        };
        let run = |agents: &mut Vec<Consensus<5>>, prev: &mut Vec<Beacon<5>>, covers: &dyn Fn(usize) -> bool| {
            for _ in 0..300 {
                let next: Vec<Beacon<5>> = (0..n)
                    .map(|i| {
                        let nb: Vec<Beacon<5>> =
                            if prev.is_empty() { vec![] } else { vec![prev[(i + n - 1) % n], prev[(i + 1) % n]] };
                        Beacon {
                            estimate: agents[i].step(
                                covering_signal(pos[i], if covers(i) { 1.0 } else { 0.0 }, O),
                                2,
                                &nb,
                            ),
                            degree: 2,
                        }
                    })
                    .collect();
                *prev = next;
            }
        };
        let close = |a: P2, b: P2| (a[0] - b[0]).hypot(a[1] - b[1]) < 1e-6;
        let all = [pos.iter().map(|p| p[0]).sum::<f64>() / 6.0, pos.iter().map(|p| p[1]).sum::<f64>() / 6.0];
        let want = |k: usize| -> P2 {
            let s = (0..k).fold(all, |a, i| [a[0] + pos[i][0], a[1] + pos[i][1]]);
            [s[0] / (k + 1) as f64, s[1] / (k + 1) as f64]
        };
        run(&mut agents, &mut prev, &|i| i < 3);
        let want3 = want(3);
        assert!(steer(&prev, true).iter().all(|&m| close(m, want3)), "{:?} vs {want3:?}", steer(&prev, true));
        assert!(steer(&prev, false).iter().all(|&m| close(m, all)));
        run(&mut agents, &mut prev, &|i| i < 2);
        let want = want(2);
        assert!(steer(&prev, true).iter().all(|&m| close(m, want)), "after robot 2 leaves: {:?}", steer(&prev, true));
        run(&mut agents, &mut prev, &|_| false);
        assert!(steer(&prev, true).iter().all(|&m| close(m, all)), "none covers: all robots' mean");
    }

    /// Estimates no swarm could have: a negative share steers by all robots' mean, a
    /// small share cannot pull the mean further than `spread` from it, and an exact
    /// average is left as it is.
    #[test]
    fn an_impossible_estimate_is_made_consistent() {
        let (o, n, spread) = ([1.0, 2.0], 12, 2.0);
        let mean = [1.5, 2.5];
        // After a robot left: its own share −0.3 and its weighted entries −0.3·(p − o).
        let est = [mean[0], mean[1], -0.3 * 0.4, -0.3 * -0.3, -0.3];
        assert_eq!(steering_mean(&est, n, true, o, spread), mean);
        // Share 0.05 (less than one robot of 12) with weighted entries of a whole robot.
        let est = [mean[0], mean[1], 1.0, 0.0, 0.05];
        let s = steering_mean(&est, n, true, o, spread);
        let off = (s[0] - mean[0]).hypot(s[1] - mean[1]);
        assert!(off <= 0.05 * spread / (0.05 + 1.0 / 12.0) + 1e-12, "{s:?}");
        // The exact average of three robots behind o (two covering) and their mean.
        let pos = [[0.5, 2.0], [0.6, 2.2], [1.9, 2.0]];
        let w = [1.0, 1.0, 0.0];
        let mut avg = [0.0; 5];
        for (p, w) in pos.iter().zip(w) {
            let r = covering_signal(*p, w, o);
            for k in 0..5 {
                avg[k] += r[k] / 3.0;
            }
        }
        let xbar = [(0.5 + 0.6 + 1.9) / 3.0, 6.2 / 3.0];
        let want = [(0.5 + 0.6 + xbar[0]) / 3.0, (2.0 + 2.2 + xbar[1]) / 3.0];
        let s = steering_mean(&avg, 3, true, o, spread);
        assert!((s[0] - want[0]).abs() < 1e-12 && (s[1] - want[1]).abs() < 1e-12, "{s:?} vs {want:?}");
    }
}
