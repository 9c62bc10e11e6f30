//! Skill combination (Eq. 19): superposition, regimes, and what the field selects.
#![allow(clippy::unwrap_used)] // test helpers: a panic is the failure report

mod common;

use approx::assert_relative_eq;
use common::active_units;
use skillfield_dnf::{
    Dnf, DnfError, DnfParams, Plateau, Regime, normalized_priorities, regime, superpose,
};

/// A manifold response: 1 on the units where `pred` holds, 0 elsewhere.
fn manifold(dnf: &Dnf, pred: impl Fn(&[usize]) -> bool) -> Vec<f32> {
    (0..dnf.len())
        .map(|i| if pred(&dnf.coords_of(i)) { 1.0 } else { 0.0 })
        .collect()
}

/// Superposes, settles the field, and returns (regime, active units).
fn select(dnf: &mut Dnf, responses: &[(f32, &[f32])]) -> (Regime, Vec<usize>) {
    let mut s = vec![0.0; dnf.len()];
    let reg = superpose(responses, &Plateau::default(), &mut s).unwrap();
    dnf.reset();
    dnf.run_until_settled(&s, 1500, 1e-5).unwrap();
    assert_eq!(dnf.peak_count(), 1, "expected one peak");
    (reg, active_units(dnf))
}

#[test]
fn three_level_landscape_selects_the_intersection_2d() {
    let mut dnf = Dnf::new(&[20, 20], DnfParams::selective()).unwrap();
    let m1 = manifold(&dnf, |c| c[0] == 5);
    let m2 = manifold(&dnf, |c| c[1] == 12);
    let (reg, active) = select(&mut dnf, &[(0.6, &m1), (0.4, &m2)]);
    assert_eq!(reg, Regime::Strict);
    // The intersection (5, 12) is the strongest unit of the peak.
    let best = dnf.index_of(&[5, 12]).unwrap();
    assert!(active.contains(&best));
    let max = dnf.max_output();
    assert_relative_eq!(dnf.output()[best], max, epsilon = 1e-6);
    // The readout is within one unit of the intersection (the peak may lean along row 5).
    let r = dnf.readout_grid().unwrap();
    assert!(
        (r[0] - 5.0).abs() < 0.5 && (r[1] - 12.0).abs() <= 1.0,
        "{r:?}"
    );
}

#[test]
fn three_level_landscape_selects_the_intersection_4d() {
    let mut dnf = Dnf::new(&[10, 10, 10, 10], DnfParams::selective()).unwrap();
    // Two hyperplanes of 1000 units; their intersection is a plane of 100 units.
    let m1 = manifold(&dnf, |c| c[0] == 2);
    let m2 = manifold(&dnf, |c| c[1] == 7);
    let (_, active) = select(&mut dnf, &[(0.6, &m1), (0.4, &m2)]);
    assert!(!active.is_empty() && active.len() <= 20);
    for i in active {
        let c = dnf.coords_of(i);
        assert!(
            c[0] == 2 && c[1] == 7,
            "active unit {c:?} is off the intersection"
        );
    }
}

#[test]
fn disjoint_manifolds_higher_priority_wins() {
    let mut dnf = Dnf::new(&[20, 20], DnfParams::selective()).unwrap();
    let row5 = manifold(&dnf, |c| c[0] == 5);
    let row14 = manifold(&dnf, |c| c[0] == 14);
    for (a5, a14, winner) in [(0.6, 0.4, 5), (0.4, 0.6, 14)] {
        let (_, active) = select(&mut dnf, &[(a5, &row5), (a14, &row14)]);
        assert!(active.iter().all(|&i| dnf.coords_of(i)[0] == winner));
    }
    let mut dnf = Dnf::new(&[10, 10, 10, 10], DnfParams::selective()).unwrap();
    let m1 = manifold(&dnf, |c| c[0] == 2);
    let m2 = manifold(&dnf, |c| c[0] == 7);
    let (_, active) = select(&mut dnf, &[(0.4, &m1), (0.6, &m2)]);
    assert!(active.iter().all(|&i| dnf.coords_of(i)[0] == 7));
}

#[test]
fn strict_priority_beats_intersection_of_lower_ones() {
    // a1 = 0.5 > a2 + a3 = 0.45: manifold 1 alone (0.5) beats the intersection of 2 and 3
    // (0.45), which does not touch manifold 1.
    let mut dnf = Dnf::new(&[20, 20], DnfParams::selective()).unwrap();
    let m1 = manifold(&dnf, |c| c[0] == 5);
    let m2 = manifold(&dnf, |c| c[1] == 12 && c[0] >= 8);
    let m3 = manifold(&dnf, |c| c[0] == 15);
    let (reg, active) = select(&mut dnf, &[(0.5, &m1), (0.3, &m2), (0.15, &m3)]);
    assert_eq!(reg, Regime::Strict);
    assert!(active.iter().all(|&i| dnf.coords_of(i)[0] == 5));

    let mut dnf = Dnf::new(&[10, 10, 10, 10], DnfParams::selective()).unwrap();
    let m1 = manifold(&dnf, |c| c[0] == 2);
    let m2 = manifold(&dnf, |c| c[0] == 7);
    let m3 = manifold(&dnf, |c| c[1] == 5 && c[0] >= 5);
    let (reg, active) = select(&mut dnf, &[(0.5, &m1), (0.3, &m2), (0.15, &m3)]);
    assert_eq!(reg, Regime::Strict);
    assert!(active.iter().all(|&i| dnf.coords_of(i)[0] == 2));
}

#[test]
fn weighted_regime_intersection_of_lower_ones_beats_top() {
    // a1 = 0.4 < a2 + a3 = 0.6: the intersection of 2 and 3 (0.6) outvotes manifold 1 (0.4).
    let mut dnf = Dnf::new(&[20, 20], DnfParams::selective()).unwrap();
    let m1 = manifold(&dnf, |c| c[0] == 5);
    let m2 = manifold(&dnf, |c| c[1] == 12 && c[0] >= 8);
    let m3 = manifold(&dnf, |c| c[0] == 15);
    let (reg, active) = select(&mut dnf, &[(0.4, &m1), (0.3, &m2), (0.3, &m3)]);
    assert_eq!(reg, Regime::Weighted);
    let x = dnf.index_of(&[15, 12]).unwrap();
    assert!(active.contains(&x));
    assert!(active.iter().all(|&i| dnf.coords_of(i)[0] != 5));

    let mut dnf = Dnf::new(&[10, 10, 10, 10], DnfParams::selective()).unwrap();
    let m1 = manifold(&dnf, |c| c[0] == 2);
    let m2 = manifold(&dnf, |c| c[0] == 7);
    let m3 = manifold(&dnf, |c| c[1] == 5 && c[0] >= 5);
    let (reg, active) = select(&mut dnf, &[(0.4, &m1), (0.3, &m2), (0.3, &m3)]);
    assert_eq!(reg, Regime::Weighted);
    for i in active {
        let c = dnf.coords_of(i);
        assert!(c[0] == 7 && c[1] == 5, "{c:?}");
    }
}

#[test]
fn priorities_are_normalised() {
    let a = normalized_priorities(&[3.0, 1.0]).unwrap();
    assert_relative_eq!(a[0], 0.75, epsilon = 1e-6);
    assert_relative_eq!(a[1], 0.25, epsilon = 1e-6);
    // A sum <= 1 is left as is.
    assert_eq!(normalized_priorities(&[0.5, 0.3]).unwrap(), vec![0.5, 0.3]);
    // In superpose: an intersection of two full plateaus with priorities 2 and 2 is 1.0.
    let r1 = [1.0, 1.0, 0.0];
    let r2 = [1.0, 0.0, 1.0];
    let mut out = [0.0; 3];
    superpose(&[(2.0, &r1), (2.0, &r2)], &Plateau::default(), &mut out).unwrap();
    assert_relative_eq!(out[0], 1.0, epsilon = 1e-6);
    assert_relative_eq!(out[1], 0.5, epsilon = 1e-6);
    assert_relative_eq!(out[2], 0.5, epsilon = 1e-6);
}

#[test]
fn plateau_turns_graded_responses_into_uniform_levels() {
    let p = Plateau::default();
    assert_eq!(p.apply(0.0), 0.0);
    assert_eq!(p.apply(p.threshold), 0.0);
    assert_eq!(p.apply(p.threshold + p.width), 1.0);
    assert_eq!(p.apply(0.9), 1.0);
    let resp = [0.1, 0.25, 0.5, 1.0];
    let mut out = [0.0; 4];
    superpose(&[(0.6, &resp)], &p, &mut out).unwrap();
    assert_relative_eq!(out[0], 0.0);
    assert_relative_eq!(out[1], 0.3, epsilon = 1e-6);
    assert_relative_eq!(out[2], 0.6, epsilon = 1e-6);
    assert_relative_eq!(out[3], 0.6, epsilon = 1e-6);
}

#[test]
fn regime_classification() {
    assert_eq!(regime(&[0.5, 0.3, 0.15]).unwrap(), Regime::Strict);
    assert_eq!(regime(&[0.15, 0.5, 0.3]).unwrap(), Regime::Strict);
    assert_eq!(regime(&[0.4, 0.3, 0.3]).unwrap(), Regime::Weighted);
    assert_eq!(regime(&[0.5, 0.5]).unwrap(), Regime::Weighted);
    // a1 > a2 + a3 but a2 = a3: the lower two are weighted against each other.
    assert_eq!(regime(&[0.6, 0.2, 0.2]).unwrap(), Regime::Weighted);
    assert_eq!(regime(&[0.7]).unwrap(), Regime::Strict);
    assert_eq!(regime(&[0.7, 0.0]).unwrap(), Regime::Strict);
    // superpose reports the same regime, also for unnormalised priorities.
    let r = [1.0f32; 2];
    let mut out = [0.0; 2];
    let reg = superpose(
        &[(4.0, &r), (3.0, &r), (3.0, &r)],
        &Plateau::default(),
        &mut out,
    );
    assert_eq!(reg.unwrap(), Regime::Weighted);
    let reg = superpose(
        &[(5.0, &r), (3.0, &r), (1.0, &r)],
        &Plateau::default(),
        &mut out,
    );
    assert_eq!(reg.unwrap(), Regime::Strict);
}

#[test]
fn bad_superposition_inputs_are_typed_errors() {
    let r = [0.5f32; 4];
    let short = [0.5f32; 3];
    let mut out = [0.0; 4];
    let p = Plateau::default();
    assert_eq!(
        superpose(&[(0.5, &r), (-0.1, &r)], &p, &mut out),
        Err(DnfError::InvalidPriority {
            index: 1,
            value: -0.1
        })
    );
    assert!(matches!(
        superpose(&[(f32::NAN, &r)], &p, &mut out),
        Err(DnfError::InvalidPriority { index: 0, .. })
    ));
    assert_eq!(
        superpose(&[(0.5, &r), (0.2, &short)], &p, &mut out),
        Err(DnfError::ResponseLength {
            index: 1,
            expected: 4,
            got: 3
        })
    );
    let bad = Plateau {
        threshold: 0.2,
        width: 0.0,
    };
    assert!(matches!(
        superpose(&[(0.5, &r)], &bad, &mut out),
        Err(DnfError::InvalidParameter { name: "width", .. })
    ));
    assert!(regime(&[0.5, f32::INFINITY]).is_err());
    // No responses: all-zero input.
    out.fill(9.0);
    assert_eq!(superpose(&[], &p, &mut out).unwrap(), Regime::Strict);
    assert!(out.iter().all(|&x| x == 0.0));
}

#[test]
fn the_sparse_superposition_equals_the_dense_one_bit_for_bit() {
    use rand::{Rng, SeedableRng};
    use skillfield_dnf::superpose_units;
    let mut rng = rand::rngs::StdRng::seed_from_u64(23);
    let len = 2000;
    for case in 0..200 {
        let k = rng.random_range(0..5);
        let responses: Vec<(f32, Vec<(u32, f32)>)> = (0..k)
            .map(|_| {
                let density = rng.random_range(0.0..1.0);
                let mut units = Vec::new();
                for i in 0..len as u32 {
                    if rng.random_bool(density) {
                        units.push((i, rng.random_range(1e-6f32..1.0)));
                    }
                }
                // Priorities that sum below and above 1, with zeros.
                (rng.random_range(0..4) as f32 * 0.3, units)
            })
            .collect();
        let dense: Vec<Vec<f32>> = responses
            .iter()
            .map(|(_, u)| {
                let mut d = vec![0.0; len];
                for &(i, v) in u {
                    d[i as usize] = v;
                }
                d
            })
            .collect();
        let dense_in: Vec<(f32, &[f32])> = responses
            .iter()
            .zip(&dense)
            .map(|((a, _), d)| (*a, d.as_slice()))
            .collect();
        let sparse_in: Vec<(f32, &[(u32, f32)])> =
            responses.iter().map(|(a, u)| (*a, u.as_slice())).collect();
        let plateau = Plateau::default();
        let mut want = vec![0.0; len];
        let r1 = superpose(&dense_in, &plateau, &mut want).unwrap();
        let mut got = Vec::new();
        let r2 = superpose_units(&sparse_in, &plateau, &mut got).unwrap();
        assert_eq!(r1, r2, "case {case}: regime");
        let expected: Vec<(u32, u32)> = want
            .iter()
            .enumerate()
            .filter(|(_, v)| **v != 0.0)
            .map(|(i, v)| (i as u32, v.to_bits()))
            .collect();
        let got: Vec<(u32, u32)> = got.iter().map(|&(i, v)| (i, v.to_bits())).collect();
        assert_eq!(got, expected, "case {case}");
    }
}
