//! The quality metrics of a pushing run, thesis §3.1.1, from sampled poses and forces.

use crate::P2;

/// The effectiveness δ, thesis (3.2): the agents' path lengths in the object frame over
/// the length of the object's trajectory, δ = (1/l_Γ) Σᵢ ∫ ‖vᵢ^O‖ dt, discretised as
/// Σᵢ Σₖ ‖qᵢ(k+1) − qᵢ(k)‖ with qᵢ = R(θ_o)ᵀ(pᵢ − p_o). `object[k]` is [x, y, θ] at sample
/// k, `agents[i][k]` agent i's position; l_Γ the object's path length (of its centre).
/// 0 when nothing slides; dimensionless.
pub fn effectiveness(object: &[[f64; 3]], agents: &[Vec<P2>], path_length: f64) -> f64 {
    let rel = |o: [f64; 3], p: P2| {
        let (s, c) = o[2].sin_cos();
        let d = [p[0] - o[0], p[1] - o[1]];
        [c * d[0] + s * d[1], -s * d[0] + c * d[1]]
    };
    let mut total = 0.0;
    for a in agents {
        for k in 1..a.len().min(object.len()) {
            let (q0, q1) = (rel(object[k - 1], a[k - 1]), rel(object[k], a[k]));
            total += (q1[0] - q0[0]).hypot(q1[1] - q0[1]);
        }
    }
    total / path_length
}

/// The object's path length, Σ ‖p_o(k+1) − p_o(k)‖.
pub fn path_length(object: &[[f64; 3]]) -> f64 {
    object.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum()
}

/// The energy E, thesis (3.3): the work of each contact force along its contact point's
/// path, over that path's length, summed over the contacts (a mean tangential force, N).
/// `forces[i][k]` is contact i's force on the object over step k → k+1 (world frame) and
/// `points[i][k]` its contact point at sample k. A contact that never moves adds nothing.
pub fn energy(forces: &[Vec<P2>], points: &[Vec<P2>]) -> f64 {
    let mut e = 0.0;
    for (f, p) in forces.iter().zip(points) {
        let (mut work, mut len) = (0.0, 0.0);
        for k in 1..p.len().min(f.len() + 1) {
            let d = [p[k][0] - p[k - 1][0], p[k][1] - p[k - 1][1]];
            work += f[k - 1][0] * d[0] + f[k - 1][1] * d[1];
            len += d[0].hypot(d[1]);
        }
        if len > 0.0 {
            e += work / len;
        }
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_agent_riding_with_the_object_has_zero_delta_and_one_sliding_round_it_has_its_path() {
        // The object turns a quarter circle about its centre while moving 1 m along x.
        let n = 100;
        let object: Vec<[f64; 3]> =
            (0..=n).map(|k| f64::from(k) / f64::from(n)).map(|s| [s, 0.0, s * std::f64::consts::FRAC_PI_2]).collect();
        let riding: Vec<P2> = object
            .iter()
            .map(|o| {
                let (s, c) = o[2].sin_cos();
                [o[0] + 0.1 * c, o[1] + 0.1 * s]
            })
            .collect();
        // An agent that stays still in the world: in the object frame it travels.
        let still: Vec<P2> = vec![[-0.2, 0.0]; object.len()];
        let l = path_length(&object);
        assert!((l - 1.0).abs() < 1e-12);
        assert!(effectiveness(&object, std::slice::from_ref(&riding), l) < 1e-12);
        let d = effectiveness(&object, &[still], l);
        assert!(d > 1.0, "{d}");
    }

    #[test]
    fn energy_is_the_mean_tangential_force() {
        // A constant 2 N along the motion for 1 m, and a contact pushing sideways (no work).
        let p: Vec<P2> = (0..=10).map(|k| [f64::from(k) * 0.1, 0.0]).collect();
        let along = vec![[2.0, 0.0]; 10];
        let across = vec![[0.0, 3.0]; 10];
        assert!((energy(std::slice::from_ref(&along), std::slice::from_ref(&p)) - 2.0).abs() < 1e-12);
        assert!(energy(&[across], std::slice::from_ref(&p)).abs() < 1e-12);
        assert!((energy(&[along.clone(), along], &[p.clone(), p]) - 4.0).abs() < 1e-12);
    }
}
