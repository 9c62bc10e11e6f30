//! Paper-scale benchmark: a 10x10x10x10 joint field, a 42x36x41 hand field and 10^4 training
//! samples on a 10-per-joint grid, as in the paper's Exp. 1, on two datasets: the iCub's right
//! arm (`config/robots/icub_right_arm.toml`, the benchmark plays the robot) and a smooth
//! synthetic 4-D -> 3-D map (a made-up 4-joint arm).
//!
//! `cargo bench -p skillfield-sigmapi --bench paper_scale` prints the weight statistics
//! first, then criterion's timings.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use criterion::{Criterion, criterion_group, criterion_main};
use skillfield_population::{Dim, FieldSpec};
use skillfield_sigmapi::{Given, Layout, NetworkOptions, SigmaPi};
use std::hint::black_box;
use std::time::Instant;

const SIGMA: f64 = 0.65;
const CUTOFF: f64 = 0.01;
/// Joint ranges (rad) of the same size as the iCub's shoulder and elbow limits.
const RANGES: [(f64, f64); 4] = [
    (-1.667, 0.087),
    (0.0, 2.806),
    (-0.646, 1.745),
    (0.096, 1.850),
];

/// A smooth synthetic arm: three shoulder rotations, an upper arm, an elbow and a forearm.
fn synthetic_hand(q: &[f64]) -> [f64; 3] {
    let (l1, l2) = (0.152, 0.137);
    // Forearm in the upper-arm frame after the elbow rotation about y.
    let f = [l2 * q[3].sin(), 0.0, -l1 - l2 * q[3].cos()];
    // Shoulder yaw about z, roll about x, pitch about y.
    let (s, c) = q[2].sin_cos();
    let p = [c * f[0] - s * f[1], s * f[0] + c * f[1], f[2]];
    let (s, c) = q[1].sin_cos();
    let p = [p[0], c * p[1] - s * p[2], s * p[1] + c * p[2]];
    let (s, c) = q[0].sin_cos();
    [c * p[0] + s * p[2], p[1], -s * p[0] + c * p[2]]
}

/// The grid postures of `ranges`, 10 per joint, with the hand positions of `hand`.
fn dataset(
    ranges: [(f64, f64); 4],
    hand: &dyn Fn(&[f64]) -> [f64; 3],
) -> (FieldSpec, FieldSpec, Vec<[f64; 7]>) {
    let mut samples = Vec::with_capacity(10_000);
    for i in 0..10_000usize {
        let idx = [i / 1000, (i / 100) % 10, (i / 10) % 10, i % 10];
        let q: Vec<f64> = idx
            .iter()
            .zip(ranges)
            .map(|(&k, (lo, hi))| lo + (hi - lo) * k as f64 / 9.0)
            .collect();
        let p = hand(&q);
        samples.push([q[0], q[1], q[2], q[3], p[0], p[1], p[2]]);
    }
    let joints = FieldSpec::new(
        "joints",
        ranges
            .iter()
            .zip(["q0", "q1", "q2", "q3"])
            .map(|(&(lo, hi), n)| Dim::new(n, lo, hi, 10))
            .collect(),
        SIGMA,
        CUTOFF,
    )
    .expect("joint field");
    let units = [42, 36, 41];
    let dims = (0..3)
        .map(|d| {
            let lo = samples
                .iter()
                .map(|s| s[4 + d])
                .fold(f64::INFINITY, f64::min);
            let hi = samples
                .iter()
                .map(|s| s[4 + d])
                .fold(f64::NEG_INFINITY, f64::max);
            Dim::new(["x", "y", "z"][d], lo, hi, units[d])
        })
        .collect();
    let hand = FieldSpec::new("hand", dims, SIGMA, CUTOFF).expect("hand field");
    (joints, hand, samples)
}

fn network(joints: &FieldSpec, hand: &FieldSpec, layout: Layout) -> SigmaPi {
    let options = NetworkOptions {
        row_field: 1,
        layout,
        threads: 0,
    };
    SigmaPi::new(vec![joints.clone(), hand.clone()], options).expect("network")
}

fn paper_scale(
    c: &mut Criterion,
    label: &str,
    ranges: [(f64, f64); 4],
    arm: &dyn Fn(&[f64]) -> [f64; 3],
) {
    let (joints, hand, samples) = dataset(ranges, arm);
    let mut rows_only = network(&joints, &hand, Layout::RowsOnly);
    let t = Instant::now();
    rows_only.train(&samples).expect("train");
    let once = t.elapsed();
    let mut both = network(&joints, &hand, Layout::Both);
    both.train(&samples).expect("train");
    let s = rows_only.stats();
    let sb = both.stats();
    eprintln!(
        "paper scale ({label}): {} samples, {} non-zero weights of {} = {:.3} %, \
         CSR {:.1} MB, CSR+CSC {:.1} MB, one training run {:.2} s",
        samples.len(),
        s.nnz,
        s.possible,
        100.0 * s.fraction,
        s.total_bytes() as f64 / 1e6,
        sb.total_bytes() as f64 / 1e6,
        once.as_secs_f64()
    );

    // A reachable target between the grid postures, and an observed hand position nearby.
    let posture = [-0.8, 1.2, 0.5, 1.0];
    let target = arm(&posture);
    let ut = hand.encode(&target).expect("encode");
    let inv = rows_only.query(&[(1, Given::from(&ut))], 0).expect("query");
    let active = inv.iter().filter(|&&a| a > 0.0).count();
    eprintln!("inverse query ({label}): {active} joint units active for hand {target:?}");
    let uq = joints.encode(&posture).expect("encode");

    let mut g = c.benchmark_group(format!("sigmapi_paper_scale_{label}"));
    g.sample_size(10);
    g.bench_function("train_10k_samples", |b| {
        b.iter(|| {
            let mut net = network(&joints, &hand, Layout::RowsOnly);
            net.train(black_box(&samples)).expect("train");
            net
        })
    });
    g.finish();

    let mut g = c.benchmark_group(format!("sigmapi_paper_scale_queries_{label}"));
    let mut out = vec![0f32; joints.units()];
    g.bench_function("inverse_query_hand_to_joints", |b| {
        b.iter(|| {
            rows_only
                .query_into(&[(1, Given::from(black_box(&ut)))], 0, &mut out)
                .expect("query")
        })
    });
    let mut hand_out = vec![0f32; hand.units()];
    g.bench_function("forward_query_joints_to_hand_csc", |b| {
        b.iter(|| {
            both.query_into(&[(0, Given::from(black_box(&uq)))], 1, &mut hand_out)
                .expect("query")
        })
    });
    g.sample_size(20);
    g.bench_function("forward_query_joints_to_hand_scan", |b| {
        b.iter(|| {
            rows_only
                .query_into(&[(0, Given::from(black_box(&uq)))], 1, &mut hand_out)
                .expect("query")
        })
    });
    let observed = hand
        .encode(&arm(&[-0.75, 1.15, 0.55, 1.05]))
        .expect("encode");
    let gate = joints
        .encode(&posture)
        .expect("encode")
        .to_dense(joints.units());
    g.bench_function("gradient_query_eq18", |b| {
        b.iter(|| {
            rows_only
                .gradient(
                    1,
                    Given::from(&ut),
                    Given::from(&observed),
                    0,
                    black_box(&gate),
                )
                .expect("gradient")
        })
    });
    g.finish();
}

fn icub(c: &mut Criterion) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/robots/icub_right_arm.toml"
    );
    let robot = skillfield_kinematics::Robot::load(path).expect("iCub robot file");
    let l = robot.limits();
    let ranges = [l[0], l[1], l[2], l[3]];
    paper_scale(c, "icub", ranges, &|q| {
        robot.hand_position(q).expect("posture")
    });
}

fn synthetic(c: &mut Criterion) {
    paper_scale(c, "synthetic", RANGES, &synthetic_hand);
}

criterion_group!(benches, icub, synthetic);
criterion_main!(benches);
