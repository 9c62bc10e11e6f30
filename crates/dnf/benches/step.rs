//! Criterion benchmarks: one DNF step (Eq. 12) on 10^4 and 20^4 units, and Eq. 19
//! superposition of three responses on 10^4 units.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use skillfield_dnf::{Dnf, DnfParams, Plateau, superpose};
use std::hint::black_box;

/// A manifold-like input: a 2-D plane through the 4-D grid (n^2 units) at 0.5 plus a second,
/// weaker plane at 0.4. The field is settled first, so a peak has formed.
fn realistic(n: usize) -> (Dnf, Vec<f32>) {
    let shape = [n, n, n, n];
    let mut dnf = Dnf::new(&shape, DnfParams::selective()).expect("valid shape");
    let mut input = vec![0.0f32; dnf.len()];
    for (i, x) in input.iter_mut().enumerate() {
        let c = dnf.coords_of(i);
        if c[0] == n / 4 && c[1] == n / 3 {
            *x = 0.5;
        } else if c[0] == 3 * n / 4 && c[2] == n / 2 {
            *x = 0.4;
        }
    }
    dnf.run_until_settled(&input, 3000, 1e-5)
        .expect("lengths match");
    (dnf, input)
}

fn bench_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("dnf_step");
    for n in [10usize, 20] {
        let (mut dnf, input) = realistic(n);
        g.bench_function(BenchmarkId::new("settled_peak", n * n * n * n), |b| {
            b.iter(|| dnf.step(black_box(&input)).expect("lengths match"));
        });
        // Worst case: every unit active (the convolution covers the whole grid).
        let shape = [n, n, n, n];
        let mut full = Dnf::new(&shape, DnfParams::paper()).expect("valid shape");
        let ones = vec![1.0f32; full.len()];
        for _ in 0..50 {
            full.step(&ones).expect("lengths match");
        }
        g.bench_function(BenchmarkId::new("fully_active", n * n * n * n), |b| {
            b.iter(|| full.step(black_box(&ones)).expect("lengths match"));
        });
        // Rest: no unit active, the convolution is skipped.
        let mut rest = Dnf::new(&shape, DnfParams::selective()).expect("valid shape");
        let zero = vec![0.0f32; rest.len()];
        g.bench_function(BenchmarkId::new("at_rest", n * n * n * n), |b| {
            b.iter(|| rest.step(black_box(&zero)).expect("lengths match"));
        });
    }
    g.finish();
}

fn bench_superpose(c: &mut Criterion) {
    let n = 10_000;
    let r: Vec<Vec<f32>> = (0..3)
        .map(|k| (0..n).map(|i| ((i * (k + 3)) % 17) as f32 / 16.0).collect())
        .collect();
    let mut out = vec![0.0f32; n];
    let plateau = Plateau::default();
    c.bench_function("superpose_3x10000", |b| {
        b.iter(|| {
            superpose(
                black_box(&[
                    (0.5, r[0].as_slice()),
                    (0.3, r[1].as_slice()),
                    (0.2, r[2].as_slice()),
                ]),
                &plateau,
                &mut out,
            )
            .expect("valid")
        });
    });
}

criterion_group!(benches, bench_step, bench_superpose);
criterion_main!(benches);
