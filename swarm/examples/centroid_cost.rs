//! The cost of one cell's centroid by slabs and by the adaptive quadrature, by the cell's
//! distance from the density's centre and its size (σ = 0.1 m, as in the ch4 scenarios):
//!     cargo run --release -p swarm --example centroid_cost
use std::hint::black_box;
use std::time::Instant;
use swarm::centroid::{adaptive_moments, moments};
use swarm::density::Gaussian;

fn time(f: impl Fn() -> f64) -> f64 {
    let n = 2000;
    let t = Instant::now();
    let mut acc = 0.0;
    for _ in 0..n {
        acc += f();
    }
    black_box(acc);
    t.elapsed().as_secs_f64() / n as f64 * 1e6
}

fn main() {
    let g = Gaussian { center: [0.0, 0.0], sigma_x: 0.1, sigma_y: 0.1, theta: 0.0 };
    println!("distance [m] | size [m] | slabs [µs] | adaptive [µs] | ratio");
    for d in [0.0, 0.1, 0.3, 0.6, 1.0, 2.0, 4.0] {
        for s in [0.2, 0.5, 1.0] {
            let poly = vec![[d - 0.1, -0.1], [d - 0.1 + s, -0.13], [d + s, s * 0.8], [d - 0.05, s * 0.9]];
            let a = time(|| moments(black_box(&poly), &g).mx);
            let b = time(|| adaptive_moments(black_box(&poly), &g).mx);
            println!("{d:4} | {s:3} | {a:6.2} | {b:6.2} | {:5.1}", b / a);
        }
    }
}
