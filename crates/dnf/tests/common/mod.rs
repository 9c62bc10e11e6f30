//! Helpers shared by the integration tests.
#![allow(clippy::unwrap_used)] // test helpers: a panic is the failure report
#![allow(dead_code)]

use skillfield_dnf::Dnf;

/// Euclidean distance of two points in grid coordinates.
pub fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Input that is `level` on units within `radius` (grid units) of `centre`, 0 elsewhere.
pub fn ball(dnf: &Dnf, centre: &[f64], radius: f64, level: f32, out: &mut [f32]) {
    for (i, o) in out.iter_mut().enumerate() {
        let c: Vec<f64> = dnf.coords_of(i).iter().map(|&x| x as f64).collect();
        *o = if dist(&c, centre) <= radius {
            level
        } else {
            0.0
        };
    }
}

/// Units whose coordinates satisfy `pred`.
pub fn units_where(dnf: &Dnf, pred: impl Fn(&[usize]) -> bool) -> Vec<usize> {
    (0..dnf.len())
        .filter(|&i| pred(&dnf.coords_of(i)))
        .collect()
}

/// Units whose output exceeds the rest threshold.
pub fn active_units(dnf: &Dnf) -> Vec<usize> {
    let t = dnf.params().rest_threshold;
    (0..dnf.len()).filter(|&i| dnf.output()[i] > t).collect()
}

/// Steps of zero input until the field is at rest (at most `max`).
pub fn steps_to_rest(dnf: &mut Dnf, max: usize) -> usize {
    let zero = vec![0.0; dnf.len()];
    let mut k = 0;
    while !dnf.is_at_rest() && k < max {
        dnf.step(&zero).unwrap();
        k += 1;
    }
    k
}

/// A synthetic solution manifold on a grid of `shape` (the kind of input a reach skill's
/// response gives: thin tubes through the joint space): `levels.len()` straight branches
/// between random points of the grid, each a population code of tuning width `sigma` (grid
/// units, cut below 0.01 as the fields' encodings cut) around its line, at its level. Returns
/// the units above zero, ascending, as `(flat index, value)`. Deterministic in `seed`.
pub fn tubes(shape: &[usize], levels: &[f32], sigma: f64, seed: u64) -> Vec<(u32, f32)> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let nd = shape.len();
    let mut strides = vec![1usize; nd];
    for d in (0..nd - 1).rev() {
        strides[d] = strides[d + 1] * shape[d + 1];
    }
    let reach = (sigma * (2.0 * 100f64.ln()).sqrt()).floor() as usize;
    let mut values: std::collections::BTreeMap<u32, f32> = std::collections::BTreeMap::new();
    for &level in levels {
        let a: Vec<f64> = shape
            .iter()
            .map(|&n| rng.random_range(0.0..(n - 1) as f64))
            .collect();
        let b: Vec<f64> = shape
            .iter()
            .map(|&n| rng.random_range(0.0..(n - 1) as f64))
            .collect();
        let len = dist(&a, &b);
        let samples = (len / 0.25).ceil().max(1.0) as usize;
        for k in 0..=samples {
            let t = k as f64 / samples as f64;
            let p: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + t * (y - x)).collect();
            let lo: Vec<usize> = p
                .iter()
                .map(|&x| (x.round() as usize).saturating_sub(reach))
                .collect();
            let hi: Vec<usize> = p
                .iter()
                .zip(shape)
                .map(|(&x, &n)| (x.round() as usize + reach).min(n - 1))
                .collect();
            let mut c = lo.clone();
            'walk: loop {
                let d2: f64 = c
                    .iter()
                    .zip(&p)
                    .map(|(&ci, &pi)| (ci as f64 - pi).powi(2))
                    .sum();
                let v = (-d2 / (2.0 * sigma * sigma)).exp();
                if v >= 0.01 {
                    let i: usize = c.iter().zip(&strides).map(|(&ci, &s)| ci * s).sum();
                    let e = values.entry(i as u32).or_insert(0.0);
                    *e = e.max(level * v as f32);
                }
                let mut d = nd;
                loop {
                    if d == 0 {
                        break 'walk;
                    }
                    d -= 1;
                    if c[d] < hi[d] {
                        c[d] += 1;
                        break;
                    }
                    c[d] = lo[d];
                }
            }
        }
    }
    values.into_iter().collect()
}

/// The dense field of sparse units.
pub fn dense(len: usize, units: &[(u32, f32)]) -> Vec<f32> {
    let mut v = vec![0.0; len];
    for &(i, x) in units {
        v[i as usize] = x;
    }
    v
}
