//! Harness: the sample store ([`SampleNet`]) against the trained weights ([`SigmaPi`]): memory
//! and inverse-query time, on a 4-joint arm (the iCub's field sizes) and a 7-joint arm (10
//! units per joint: 10^7 joint units), both in 3-D with a 20^3 hand field.
//!
//! `cargo bench -p skillfield-sigmapi --bench samples` prints, per arm and number of babbled
//! samples: the bytes of each storage (the weights only where they were trained: at 7 joints
//! one sample makes about 4^7 x 4^3 weights), the median time of an inverse query over 5
//! reachable targets, and the units of the answer. Writes `target/sigmapi-samples-bench.csv`.
#![allow(clippy::unwrap_used)] // a harness: a panic is a failed run
#![allow(clippy::too_many_lines)] // a harness reads as one scenario

use rand::{Rng, SeedableRng};
use skillfield_population::{Dim, FieldSpec};
use skillfield_sigmapi::{Given, NetworkOptions, SampleNet, SigmaPi};
use std::io::Write;
use std::time::Instant;

/// The hand of a serial arm whose joints alternate about z and y, links of 0.4 / joints m.
fn hand(q: &[f64]) -> [f64; 3] {
    let link = 0.4 / q.len() as f64;
    // Rotation as a 3x3 matrix, applied as the chain goes.
    let mut r = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut p = [0.0f64; 3];
    for (k, &a) in q.iter().enumerate() {
        let (s, c) = a.sin_cos();
        let m = if k % 2 == 0 {
            [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        } else {
            [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
        };
        let mut n = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                n[i][j] = (0..3).map(|l| r[i][l] * m[l][j]).sum();
            }
        }
        r = n;
        for i in 0..3 {
            p[i] += link * r[i][0];
        }
    }
    p
}

fn fields(dof: usize) -> (FieldSpec, FieldSpec) {
    let joints = FieldSpec::new(
        "joints",
        (0..dof)
            .map(|k| Dim::new(format!("q{k}"), -1.5, 1.5, 10))
            .collect(),
        0.65,
        0.01,
    )
    .unwrap();
    let h = FieldSpec::new(
        "hand",
        vec![
            Dim::new("x", -0.4, 0.4, 20),
            Dim::new("y", -0.4, 0.4, 20),
            Dim::new("z", -0.4, 0.4, 20),
        ],
        0.65,
        0.01,
    )
    .unwrap();
    (joints, h)
}

/// `n` random postures of the `dof`-joint arm (seed 3) with their hands: samples of the
/// joints then the hand.
fn babble(dof: usize, n: usize) -> Vec<Vec<f64>> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    (0..n)
        .map(|_| {
            let q: Vec<f64> = (0..dof).map(|_| rng.random_range(-1.5..1.5)).collect();
            let mut s = q.clone();
            s.extend(hand(&q));
            s
        })
        .collect()
}

fn main() {
    let mut rows = Vec::new();
    println!(
        "{:>6} {:>9} {:>12} {:>12} {:>12} {:>12} {:>10}",
        "joints", "samples", "store MB", "weights MB", "store ms", "weights ms", "answer"
    );
    for (dof, sizes, train_weights) in [
        (4usize, vec![10_000usize, 100_000], true),
        (7, vec![10_000, 100_000, 10_000_000], false),
    ] {
        let (joints, h) = fields(dof);
        for n in sizes {
            let samples = babble(dof, n);
            let mut store = SampleNet::new(vec![joints.clone(), h.clone()]).unwrap();
            store.train(&samples).unwrap();
            let targets: Vec<[f64; 3]> = samples
                .iter()
                .take(5)
                .map(|s| [s[dof], s[dof + 1], s[dof + 2]])
                .collect();
            drop(samples);
            let big = n >= 1_000_000;
            let mut times = Vec::new();
            let mut answer = 0;
            if !big {
                for t in &targets {
                    let g = h.encode(t).unwrap();
                    let t0 = Instant::now();
                    let out = store.query(&[(1, Given::from(&g))], 0).unwrap();
                    times.push(t0.elapsed().as_secs_f64() * 1e3);
                    answer = out.iter().filter(|v| **v > 0.0).count();
                }
            }
            let (weights_mb, weights_ms) = if train_weights {
                // The same samples again (dropped above while the store was queried alone).
                let samples = babble(dof, n);
                let mut net = SigmaPi::new(
                    vec![joints.clone(), h.clone()],
                    NetworkOptions {
                        row_field: 1,
                        ..NetworkOptions::default()
                    },
                )
                .unwrap();
                net.train(&samples).unwrap();
                let mut wt = Vec::new();
                for t in &targets {
                    let g = h.encode(t).unwrap();
                    let t0 = Instant::now();
                    let _ = net.query(&[(1, Given::from(&g))], 0).unwrap();
                    wt.push(t0.elapsed().as_secs_f64() * 1e3);
                }
                wt.sort_by(f64::total_cmp);
                (
                    format!("{:.1}", net.stats().total_bytes() as f64 / 1e6),
                    format!("{:.2}", wt[wt.len() / 2]),
                )
            } else {
                ("not trained".to_string(), "-".to_string())
            };
            times.sort_by(f64::total_cmp);
            let store_ms = if times.is_empty() {
                "not run".to_string()
            } else {
                format!("{:.2}", times[times.len() / 2])
            };
            println!(
                "{dof:>6} {n:>9} {:>12.1} {weights_mb:>12} {store_ms:>12} {weights_ms:>12} {answer:>10}",
                store.bytes() as f64 / 1e6
            );
            rows.push(format!(
                "{dof},{n},{:.1},{weights_mb},{store_ms},{weights_ms},{answer}",
                store.bytes() as f64 / 1e6
            ));
        }
    }
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../target/sigmapi-samples-bench.csv");
    let mut f = std::fs::File::create(&path).unwrap();
    writeln!(
        f,
        "joints,samples,store_mb,weights_mb,store_query_ms,weights_query_ms,answer_units"
    )
    .unwrap();
    for r in rows {
        writeln!(f, "{r}").unwrap();
    }
    println!("wrote {}", path.display());
}
