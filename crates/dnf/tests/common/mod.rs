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
