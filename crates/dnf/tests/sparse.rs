//! The field restricted to its input's support ([`SparseDnf`]) against the dense field
//! ([`Dnf`]) on the same inputs: synthetic solution manifolds (two straight branches through a
//! 4-D joint grid of 10^4 units, the iCub's size), alone and superposed with a joint-limit-like
//! skill (Eq. 19).
#![allow(clippy::unwrap_used)] // tests: a panic is the failure report

mod common;

use common::{dense, dist, tubes};
use skillfield_dnf::{Dnf, DnfError, DnfParams, Plateau, SparseDnf, superpose};

const SHAPE4: [usize; 4] = [10, 10, 10, 10];
const LEN4: usize = 10_000;

/// Both fields from rest on `input` until settled: their readouts and the units tracked.
fn settle(input: &[(u32, f32)], floor: f32) -> (Option<Vec<f64>>, Option<Vec<f64>>, usize) {
    let p = DnfParams::selective();
    let mut d = Dnf::new(&SHAPE4, p).unwrap();
    d.run_until_settled(&dense(LEN4, input), 3000, 1e-6)
        .unwrap();
    let mut s = SparseDnf::new(&SHAPE4, p, floor).unwrap();
    s.set_input(input.iter().copied()).unwrap();
    s.run_until_settled(3000, 1e-6);
    (d.readout_grid(), s.readout_grid(), s.tracked())
}

/// A joint-limit-like response: 1 in the middle of every joint's range, falling to 0 at the
/// limits (the minimum over the joints of a triangle), dense.
fn limits_like() -> Vec<f32> {
    (0..LEN4)
        .map(|mut i| {
            let mut q = 1.0f32;
            for &n in SHAPE4.iter().rev() {
                let c = (i % n) as f32 / (n - 1) as f32;
                i /= n;
                q = q.min(1.0 - (2.0 * c - 1.0).abs());
            }
            q
        })
        .collect()
}

/// The superposition (Eq. 19, the default plateau) of a two-branch manifold at priority 0.7
/// and the joint-limit-like skill at 0.3, as units above zero.
fn superposed(seed: u64, limits: &[f32]) -> Vec<(u32, f32)> {
    let reach = dense(LEN4, &tubes(&SHAPE4, &[1.0, 1.0], 0.65, seed));
    let mut input = vec![0.0; LEN4];
    superpose(
        &[(0.7, &reach), (0.3, limits)],
        &Plateau::default(),
        &mut input,
    )
    .unwrap();
    input
        .iter()
        .enumerate()
        .filter(|(_, v)| **v > 0.0)
        .map(|(i, &v)| (i as u32, v))
        .collect()
}

/// Over `inputs`, from rest: every pair of readouts within a tenth of a grid step (both at
/// rest counts as agreeing); returns the largest distance and the mean tracked units.
fn agree(inputs: impl Iterator<Item = Vec<(u32, f32)>>, floor: f32) -> (f64, usize) {
    let (mut worst, mut tracked, mut n) = (0.0f64, 0, 0);
    for (k, input) in inputs.enumerate() {
        let (a, b, t) = settle(&input, floor);
        match (&a, &b) {
            (Some(x), Some(y)) => worst = worst.max(dist(x, y)),
            (None, None) => {}
            _ => panic!("input {k}: dense {a:?}, sparse {b:?}"),
        }
        assert!(
            worst <= 0.1,
            "input {k}: dense {a:?}, sparse {b:?} (floor {floor})"
        );
        tracked += t;
        n += 1;
    }
    (worst, tracked / n)
}

#[test]
fn from_rest_it_selects_what_the_dense_field_selects_on_a_manifold() {
    let threshold = DnfParams::selective().input_threshold();
    for floor in [0.0, threshold] {
        let (worst, tracked) = agree((0..30).map(|s| tubes(&SHAPE4, &[1.0, 0.9], 0.65, s)), floor);
        println!("floor {floor}: readouts within {worst:.2e} grid steps, {tracked} units tracked");
    }
    // At the input threshold the field is a small part of the grid.
    let (_, tracked) = agree(
        (0..5).map(|s| tubes(&SHAPE4, &[1.0, 0.9], 0.65, 100 + s)),
        threshold,
    );
    assert!(tracked < LEN4 / 50, "{tracked} units tracked");
}

#[test]
fn from_rest_it_selects_what_the_dense_field_selects_with_a_joint_limit_skill() {
    let limits = limits_like();
    let threshold = DnfParams::selective().input_threshold();
    let (worst, tracked) = agree((0..20).map(|s| superposed(s, &limits)), threshold);
    println!("readouts within {worst:.2e} grid steps, {tracked} units tracked");
    // The joint-limit skill's plateau alone sits at the threshold: not tracked.
    assert!(tracked < LEN4 / 50, "{tracked} units tracked");
}

#[test]
fn tracking_every_unit_it_steps_as_the_dense_field() {
    // An input above zero everywhere: with floor 0 every unit is tracked.
    let mut input = dense(LEN4, &tubes(&SHAPE4, &[1.0, 0.95], 0.65, 7));
    for v in &mut input {
        *v += 0.02;
    }
    let p = DnfParams::selective();
    let mut d = Dnf::new(&SHAPE4, p).unwrap();
    let mut s = SparseDnf::new(&SHAPE4, p, 0.0).unwrap();
    s.set_input_dense(&input).unwrap();
    assert_eq!(s.tracked(), LEN4);
    let mut out = vec![0.0; LEN4];
    for step in 0..400 {
        d.step(&input).unwrap();
        s.step();
        s.output_into(&mut out).unwrap();
        let worst = d
            .output()
            .iter()
            .zip(&out)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-4, "step {step}: outputs differ by {worst}");
    }
    assert!(!s.is_at_rest());
}

#[test]
fn when_the_input_goes_its_peak_decays_as_the_dense_one() {
    let input = tubes(&SHAPE4, &[1.0, 0.9], 0.65, 3);
    let p = DnfParams::selective();
    let mut d = Dnf::new(&SHAPE4, p).unwrap();
    d.run_until_settled(&dense(LEN4, &input), 3000, 1e-6)
        .unwrap();
    let mut s = SparseDnf::new(&SHAPE4, p, p.input_threshold()).unwrap();
    s.set_input(input.iter().copied()).unwrap();
    s.run_until_settled(3000, 1e-6);
    assert!(!s.is_at_rest() && !d.is_at_rest());
    // No input: the active units stay tracked until they decay.
    s.set_input(std::iter::empty()).unwrap();
    assert_eq!(s.tracked(), s.active_len());
    let zero = vec![0.0; LEN4];
    let mut steps = (0, 0);
    while !d.is_at_rest() {
        d.step(&zero).unwrap();
        steps.0 += 1;
    }
    while !s.is_at_rest() {
        s.step();
        steps.1 += 1;
    }
    assert_eq!(steps.0, steps.1, "steps to rest: dense, sparse");
    assert!(s.readout_grid().is_none());
}

#[test]
fn after_a_skill_joins_it_moves_where_the_dense_field_moves() {
    // Settled on the manifold alone, then the joint-limit skill joins (no reset): the peak
    // moves onto the intersection in both.
    let limits = limits_like();
    let p = DnfParams::selective();
    let mut worst = 0.0f64;
    for seed in 0..10 {
        let alone = tubes(&SHAPE4, &[1.0, 1.0], 0.65, seed);
        let both = superposed(seed, &limits);
        let mut d = Dnf::new(&SHAPE4, p).unwrap();
        let mut s = SparseDnf::new(&SHAPE4, p, p.input_threshold()).unwrap();
        d.run_until_settled(&dense(LEN4, &alone), 3000, 1e-6)
            .unwrap();
        s.set_input(alone.iter().copied()).unwrap();
        s.run_until_settled(3000, 1e-6);
        d.run_until_settled(&dense(LEN4, &both), 3000, 1e-6)
            .unwrap();
        s.set_input(both.iter().copied()).unwrap();
        s.run_until_settled(3000, 1e-6);
        let (a, b) = (d.readout_grid().unwrap(), s.readout_grid().unwrap());
        worst = worst.max(dist(&a, &b));
        assert!(
            dist(&a, &b) <= 0.1,
            "seed {seed}: dense {a:?}, sparse {b:?}"
        );
    }
    println!("after the join, readouts within {worst:.2e} grid steps");
}

#[test]
fn bad_input_is_refused_naming_it_and_changes_nothing() {
    let p = DnfParams::selective();
    assert_eq!(
        SparseDnf::new(&SHAPE4, p, f32::NAN)
            .unwrap_err()
            .to_string(),
        DnfError::Floor(f32::NAN).to_string()
    );
    assert!(SparseDnf::new(&SHAPE4, p, -1.0).is_err());
    assert!(SparseDnf::new(&[], p, 0.0).is_err());
    let mut s = SparseDnf::new(&SHAPE4, p, 0.0).unwrap();
    s.set_input([(5, 1.0), (9, 0.5)]).unwrap();
    for bad in [
        vec![(10_000u32, 1.0f32)],
        vec![(5, 1.0), (5, 1.0)],
        vec![(7, 1.0), (6, 1.0)],
        vec![(3, f32::NAN)],
        vec![(3, -0.5)],
    ] {
        let e = s.set_input(bad.clone()).unwrap_err();
        assert!(matches!(e, DnfError::SparseInput { .. }), "{bad:?}: {e}");
        assert_eq!(s.tracked(), 2, "{bad:?} changed the field");
    }
    assert!(matches!(
        s.set_input_dense(&[0.0; 3]),
        Err(DnfError::LengthMismatch { .. })
    ));
    let mut out = vec![0.0; 3];
    assert!(s.output_into(&mut out).is_err());
}

#[test]
fn no_input_is_rest() {
    let mut s = SparseDnf::new(&SHAPE4, DnfParams::selective(), 0.3).unwrap();
    s.set_input(std::iter::empty()).unwrap();
    s.step();
    assert_eq!((s.tracked(), s.edges()), (0, 0));
    assert!(s.is_at_rest() && s.readout_grid().is_none());
}
