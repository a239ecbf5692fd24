//! Dynamic average consensus for the swarm mean (thesis §4.4): each agent tracks the
//! mean of all robot positions from its own position and its Voronoi neighbours'
//! estimates only,
//!   x_i(k) = x_i(k−1) + Σ_j w_ij (x_j(k−1) − x_i(k−1)) + p_i(k) − p_i(k−1),
//! with Metropolis weights w_ij = 1 / (1 + max(deg_i, deg_j)), which are symmetric, so
//! the average of the estimates stays the average of the positions.

use crate::P2;

/// One agent's estimator.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Consensus {
    pub estimate: Option<P2>,
    last_position: P2,
}

/// A neighbour's broadcast: its estimate of the previous tick and its degree then.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beacon {
    pub estimate: P2,
    pub degree: usize,
}

impl Consensus {
    /// Advances with this tick's own position and the neighbours' beacons.
    pub fn step(&mut self, position: P2, degree: usize, neighbours: &[Beacon]) -> P2 {
        let x = match self.estimate {
            None => position,
            Some(x) => {
                let mut nx = [x[0] + position[0] - self.last_position[0], x[1] + position[1] - self.last_position[1]];
                for b in neighbours {
                    let w = 1.0 / (1.0 + degree.max(b.degree) as f64);
                    nx[0] += w * (b.estimate[0] - x[0]);
                    nx[1] += w * (b.estimate[1] - x[1]);
                }
                nx
            }
        };
        self.estimate = Some(x);
        self.last_position = position;
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Five agents on a line graph, moving: the estimates track the true mean.
    #[test]
    fn estimates_converge_to_the_moving_mean() {
        let n = 5;
        let mut agents = vec![Consensus::default(); n];
        let deg = |i: usize| if i == 0 || i == n - 1 { 1 } else { 2 };
        let mut prev: Vec<Beacon> = Vec::new();
        let mut err = 0.0;
        for k in 0..400 {
            let t = k as f64 * 0.05;
            let pos: Vec<P2> = (0..n).map(|i| [i as f64 + 0.1 * t, (i * i) as f64 * 0.1]).collect();
            let mut next = Vec::new();
            for i in 0..n {
                let nb: Vec<Beacon> = if prev.is_empty() {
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
}
