//! The evaluation oracle's time per target and its mean best margin on the iCub arm: 100
//! hand positions of uniform random postures inside the limits (seed 100).
//!
//! `cargo bench -p skillfield-kinematics --bench oracle [-- TARGETS SEED]`
#![allow(clippy::unwrap_used)] // a harness: a panic is a failed run

use rand::{Rng, SeedableRng, rngs::StdRng};
use skillfield_kinematics::{OracleOptions, Robot, best_margin};
use std::path::Path;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let n: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(100);
    let seed: u64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(100);
    let arm = Robot::load(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/robots/icub_right_arm.toml"),
    )
    .unwrap();
    let opts = OracleOptions::default();
    let mut rng = StdRng::seed_from_u64(seed);
    let (mut sum, mut sum_gen, mut times) = (0.0, 0.0, Vec::with_capacity(n));
    for _ in 0..n {
        let q0: Vec<f64> = arm
            .limits()
            .iter()
            .map(|(lo, hi)| rng.random_range(*lo..=*hi))
            .collect();
        let p = arm.hand_position(&q0).unwrap();
        let start = Instant::now();
        let got = best_margin(&arm, p, &opts).unwrap().unwrap();
        times.push(start.elapsed().as_secs_f64());
        sum += got.margin;
        sum_gen += arm.limit_margin(&q0).unwrap();
    }
    times.sort_by(f64::total_cmp);
    println!(
        "iCub, {n} targets (seed {seed}): mean best margin {:.5} (generating postures {:.5}); \
         {:.2} ms per target (slowest {:.2} ms)",
        sum / n as f64,
        sum_gen / n as f64,
        times.iter().sum::<f64>() / n as f64 * 1e3,
        times[n - 1] * 1e3
    );
}
