//! Harness: the field restricted to its input's support ([`SparseDnf`]) against the dense
//! field ([`Dnf`]) on 4- to 7-joint grids of 10 units per joint (10^4 to 10^7 units), with
//! manifold-shaped inputs: the solution manifold of a 3-D hand target is (joints - 3)-
//! dimensional, here two flat patches of that dimension (half-width 3 grid steps, random
//! orientation and place; levels 1.0 and 0.9) with the fields' population-code tuning
//! (sigma 0.65 grid steps, cut below 0.01).
//!
//! `cargo bench -p skillfield-dnf --bench sparse` prints, per size: the input's units and the
//! units above the input threshold (the tracked set), the graph's edges, the time to set the
//! input (tracked set and graph), the time per step while the peak forms and once settled,
//! the steps to settle, a new answer to the settled field (its set plus the first step; the
//! first of six, then the median), the dense step for comparison (at 10^7 units the dense
//! field needs 7 x 40 MB), and the distance of the two readouts (grid steps) once both
//! settled. Writes
//! `target/dnf-sparse-bench.csv`.
#![allow(clippy::unwrap_used)] // a harness: a panic is a failed run
#![allow(clippy::too_many_lines)] // a harness reads as one scenario

use rand::{Rng, SeedableRng};
use skillfield_dnf::{Dnf, DnfParams, Plateau, SparseDnf, superpose_units, tilt_toward};
use std::io::Write;
use std::time::Instant;

/// Two flat patches of dimension `k` through the grid `shape`: units above zero, ascending.
fn patches(shape: &[usize], k: usize, seed: u64) -> Vec<(u32, f32)> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let nd = shape.len();
    let sigma = 0.65f64;
    let cut2 = 2.0 * sigma * sigma * 100f64.ln(); // distance^2 where the tuning is 0.01
    let mut bases = Vec::new();
    for level in [1.0f32, 0.9] {
        let centre: Vec<f64> = shape
            .iter()
            .map(|&n| rng.random_range(3.0..(n as f64 - 4.0)))
            .collect();
        // k orthonormal directions (Gram-Schmidt on random vectors).
        let mut dirs: Vec<Vec<f64>> = Vec::new();
        while dirs.len() < k {
            let mut v: Vec<f64> = (0..nd).map(|_| rng.random_range(-1.0..1.0)).collect();
            for d in &dirs {
                let dot: f64 = v.iter().zip(d).map(|(a, b)| a * b).sum();
                for (x, y) in v.iter_mut().zip(d) {
                    *x -= dot * y;
                }
            }
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm > 0.1 {
                dirs.push(v.iter().map(|x| x / norm).collect());
            }
        }
        bases.push((level, centre, dirs));
    }
    let len: usize = shape.iter().product();
    let mut out = Vec::new();
    let mut c = vec![0usize; nd];
    for i in 0..len {
        let mut rem = i;
        for d in (0..nd).rev() {
            c[d] = rem % shape[d];
            rem /= shape[d];
        }
        let mut best = 0.0f32;
        for (level, centre, dirs) in &bases {
            let rel: Vec<f64> = c.iter().zip(centre).map(|(&x, y)| x as f64 - y).collect();
            let mut d2: f64 = rel.iter().map(|x| x * x).sum();
            let mut outside = 0.0f64;
            for dir in dirs {
                let t: f64 = rel.iter().zip(dir).map(|(a, b)| a * b).sum();
                d2 -= t * t;
                outside += (t.abs() - 3.0).max(0.0).powi(2);
            }
            let d2 = d2.max(0.0) + outside;
            if d2 <= cut2 {
                best = best.max(level * (-d2 / (2.0 * sigma * sigma)).exp() as f32);
            }
        }
        if best >= 0.01 {
            out.push((i as u32, best));
        }
    }
    out
}

/// The input as the arbiter superposes a reach answer (Eq. 19's plateau: every unit at or
/// above the plateau's threshold at the full level) tilted toward a grid point as
/// `[arbiter] prefer_near = 0.1` tilts it: a flat top of thousands of units that rise
/// together from rest, so hundreds become active in the same step and their rows are built
/// in it. Returns the longest step while the peak forms, the rows built in it, and the
/// units active after it.
fn plateau_forming(
    shape: &[usize],
    p: DnfParams,
    floor: f32,
    edge: f32,
    input: &[(u32, f32)],
) -> (f64, u64, usize) {
    let mut flat = Vec::new();
    superpose_units(&[(1.0, input)], &Plateau::default(), &mut flat).unwrap();
    let centre: Vec<f64> = shape.iter().map(|&n| n as f64 / 2.0).collect();
    tilt_toward(&mut flat, shape, &centre, 0.1);
    let mut s = SparseDnf::new(shape, p, floor)
        .unwrap()
        .with_edge_floor(edge)
        .unwrap();
    s.set_input(flat.iter().copied()).unwrap();
    let mut longest = (0.0, 0, 0);
    for _ in 0..300 {
        let rows = s.rows_built();
        let t = Instant::now();
        s.step();
        let ms = t.elapsed().as_secs_f64() * 1e3;
        if ms > longest.0 {
            longest = (ms, s.rows_built() - rows, s.active_len());
        }
    }
    longest
}

/// The middle of `v` once sorted.
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The dense field's step (median of 5) on `input`, and the distance of its settled readout
/// from the sparse field's `s` (grid steps).
fn dense(shape: &[usize], p: DnfParams, input: &[(u32, f32)], s: &SparseDnf) -> (f64, String) {
    let len: usize = shape.iter().product();
    let mut d = Dnf::new(shape, p).unwrap();
    let mut dense_in = vec![0.0f32; len];
    for &(i, v) in input {
        dense_in[i as usize] = v;
    }
    let mut dense_steps = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        d.step(&dense_in).unwrap();
        dense_steps.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let step_ms = median(&mut dense_steps);
    d.run_until_settled(&dense_in, 3000, 1e-6).unwrap();
    let agree = match (d.readout_grid(), s.readout_grid()) {
        (Some(a), Some(b)) => {
            let e = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f64>()
                .sqrt();
            format!("{e:.1e}")
        }
        (a, b) => format!("{} / {}", a.is_some(), b.is_some()),
    };
    (step_ms, agree)
}

fn main() {
    let p = DnfParams::selective();
    let floor = p.input_threshold();
    let mut rows = Vec::new();
    println!(
        "{:>6} {:>6} {:>9} {:>9} {:>9} {:>7} {:>9} {:>8} {:>11} {:>11} {:>7} {:>9} {:>8} {:>9} {:>9} {:>26}",
        "joints",
        "edge",
        "units",
        "input",
        "tracked",
        "active",
        "edges",
        "set ms",
        "step ms(p)",
        "step ms(s)",
        "steps",
        "new ms 1st",
        "new ms",
        "dense ms",
        "readout",
        "plateau: longest ms, rows"
    );
    // The systems of 6 and more learned joints leave out the lateral pairs below 1e-3 of the
    // kernel's centre (`[dnf] edge_floor`): those sizes again with it.
    let sizes = (4..=7).map(|nd| (nd, 0.0f32)).chain([(6, 1e-3), (7, 1e-3)]);
    for (nd, edge_floor) in sizes {
        let shape = vec![10usize; nd];
        let len: usize = shape.iter().product();
        let input = patches(&shape, nd - 3, 11 + nd as u64);
        let above = input.iter().filter(|(_, v)| *v > floor).count();
        // The input as a response message would carry it: 8 bytes per unit above zero.
        let runs = input
            .iter()
            .enumerate()
            .filter(|(k, (i, _))| *k == 0 || input[k - 1].0 + 1 != *i)
            .count();
        println!(
            "  {nd} joints: a response of this input is {:.2} MB as units, {:.2} MB as runs",
            8.0 * input.len() as f64 / 1e6,
            (4.0 * input.len() as f64 + 8.0 * runs as f64) / 1e6
        );
        let mut s = SparseDnf::new(&shape, p, floor)
            .unwrap()
            .with_edge_floor(edge_floor)
            .unwrap();
        let t = Instant::now();
        s.set_input(input.iter().copied()).unwrap();
        let set_ms = t.elapsed().as_secs_f64() * 1e3;
        // Steps while the peak forms, then settled.
        let mut forming = Vec::new();
        let mut steps = 0;
        let mut ever_active = std::collections::BTreeSet::new();
        let mut max_active = 0;
        while steps < 3000 {
            let t = Instant::now();
            s.step();
            max_active = max_active.max(s.active_len());
            ever_active.extend(s.output_units().map(|(i, _)| i));
            forming.push(t.elapsed().as_secs_f64() * 1e3);
            steps += 1;
            if s.last_change() < 1e-6 {
                break;
            }
        }
        let mut settled = Vec::new();
        for _ in 0..200 {
            let t = Instant::now();
            s.step();
            settled.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let (fm, sm) = (median(&mut forming), median(&mut settled));
        // A new answer to the settled field, as the arbiter meets it when a skill re-answers:
        // the values a few per cent off (units cross the floor, so the tracked set changes and
        // the active units' rows are built again) and the faintest units gone; the time to set
        // it plus the first step, alternating with the first input.
        let changed: Vec<(u32, f32)> = input
            .iter()
            .filter(|(_, v)| *v >= 0.02)
            .map(|&(i, v)| (i, v * (1.0 + 0.05 * (i as f32).sin())))
            .collect();
        let mut renew = Vec::new();
        for k in 0..6 {
            let next = if k % 2 == 0 { &changed } else { &input };
            let t = Instant::now();
            s.set_input(next.iter().copied()).unwrap();
            s.step();
            renew.push(t.elapsed().as_secs_f64() * 1e3);
            s.run_until_settled(3000, 1e-6);
        }
        // The first apart: a change that would keep the tracked set from the second answer on
        // shows as a first slower than the median.
        let first_new = renew[0];
        let nm = median(&mut renew);
        let plateau = plateau_forming(&shape, p, floor, edge_floor, &input);
        // The dense field (no edge floor): a few steps for the time, then settled for the
        // readout; measured once per size.
        let (dm, agree) = if edge_floor == 0.0 {
            dense(&shape, p, &input, &s)
        } else {
            (f64::NAN, "-".to_string())
        };
        println!(
            "{nd:>6} {edge_floor:>6} {len:>9} {:>9} {:>9} {:>7} {:>9} {set_ms:>8.1} {fm:>11.3} {sm:>11.3} {steps:>7} {first_new:>9.2} {nm:>8.2} {dm:>9.2} {agree:>9} {:>14.2} {:>5} of {:>5}",
            input.len(),
            s.tracked(),
            ever_active.len(),
            s.edges(),
            plateau.0,
            plateau.1,
            plateau.2,
        );
        assert!(s.tracked() >= above);
        rows.push(format!(
            "{nd},{edge_floor},{len},{},{},{},{},{max_active},{},{set_ms:.2},{fm:.4},{sm:.4},{steps},{first_new:.3},{nm:.3},{dm:.3},{agree},{:.3},{},{}",
            input.len(),
            above,
            s.tracked(),
            ever_active.len(),
            s.edges(),
            plateau.0,
            plateau.1,
            plateau.2
        ));
    }
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/dnf-sparse-bench.csv");
    let mut f = std::fs::File::create(&path).unwrap();
    writeln!(f, "joints,edge_floor,units,input_units,above_threshold,tracked,ever_active,max_active,edges,set_ms,step_forming_ms,step_settled_ms,steps_to_settle,new_answer_first_ms,new_answer_ms,dense_step_ms,readout_distance,plateau_longest_step_ms,plateau_rows_in_it,plateau_active_after_it").unwrap();
    for r in rows {
        writeln!(f, "{r}").unwrap();
    }
    println!("wrote {}", path.display());
}
