//! Behaviour of the tuned preset: selection, rest, tracking, noise, in 1-D, 2-D and 4-D.
#![allow(clippy::unwrap_used)] // test helpers: a panic is the failure report

mod common;

use common::{active_units, ball, dist, steps_to_rest, units_where};
use rand::{Rng, SeedableRng, rngs::StdRng};
use skillfield_dnf::{Dnf, DnfParams};

/// Steps allowed for settling; the slowest case measured settles in about 700.
const SETTLE: usize = 1500;
/// Removal of the input must bring the field to rest within this many steps (measured: <= 16).
const REST_STEPS: usize = 40;

/// Runs two equal-size plateaus `strong` (level 0.5) and `weak` (level 0.4) and checks that one
/// localized peak forms on the strong one only.
fn two_plateaus(shape: &[usize], strong: &[usize], weak: &[usize], max_active: usize) {
    assert_eq!(strong.len(), weak.len());
    let mut dnf = Dnf::new(shape, DnfParams::selective()).unwrap();
    let mut input = vec![0.0; dnf.len()];
    for &i in strong {
        input[i] = 0.5;
    }
    for &i in weak {
        input[i] = 0.4;
    }
    dnf.run_until_settled(&input, SETTLE, 1e-5).unwrap();
    let active = active_units(&dnf);
    assert!(!active.is_empty(), "no peak formed");
    assert_eq!(dnf.peak_count(), 1, "expected exactly one active region");
    for i in &active {
        assert!(
            strong.contains(i),
            "unit {i} is active but not on the strong plateau"
        );
    }
    // Localized: far fewer active units than the plateau has.
    assert!(
        active.len() <= max_active,
        "{} active units, at most {max_active} allowed (plateau has {})",
        active.len(),
        strong.len()
    );
    // Removing the input brings the field back to rest.
    let k = steps_to_rest(&mut dnf, 10 * REST_STEPS);
    assert!(k <= REST_STEPS, "took {k} steps to rest");
}

#[test]
fn one_peak_on_stronger_plateau_1d() {
    let dnf = Dnf::new(&[40], DnfParams::selective()).unwrap();
    let a = units_where(&dnf, |c| (24..36).contains(&c[0]));
    let b = units_where(&dnf, |c| (4..16).contains(&c[0]));
    // 12-unit plateaus: at most a third may be active (measured: 4).
    two_plateaus(&[40], &a, &b, 4);
    two_plateaus(&[40], &b, &a, 4);
}

#[test]
fn one_peak_on_stronger_plateau_2d() {
    let dnf = Dnf::new(&[20, 20], DnfParams::selective()).unwrap();
    // Two lines of 16 units (manifold-like) and two 6x6 squares.
    let a = units_where(&dnf, |c| c[0] == 14 && (2..18).contains(&c[1]));
    let b = units_where(&dnf, |c| c[0] == 5 && (2..18).contains(&c[1]));
    two_plateaus(&[20, 20], &a, &b, 5);
    two_plateaus(&[20, 20], &b, &a, 5);
    let a = units_where(&dnf, |c| {
        (12..18).contains(&c[0]) && (12..18).contains(&c[1])
    });
    let b = units_where(&dnf, |c| (2..8).contains(&c[0]) && (2..8).contains(&c[1]));
    two_plateaus(&[20, 20], &a, &b, 9);
}

#[test]
fn one_peak_on_stronger_plateau_4d() {
    let shape = [10, 10, 10, 10];
    let dnf = Dnf::new(&shape, DnfParams::selective()).unwrap();
    // Two 2-D planes of 100 units each.
    let a = units_where(&dnf, |c| c[0] == 7 && c[1] == 7);
    let b = units_where(&dnf, |c| c[0] == 2 && c[1] == 2);
    two_plateaus(&shape, &a, &b, 16);
    two_plateaus(&shape, &b, &a, 16);
}

#[test]
fn one_localized_peak_on_a_large_hyperplane_4d() {
    // A single 3-D hyperplane of 1000 units at 0.5: the peak covers a handful of units.
    let mut dnf = Dnf::new(&[10, 10, 10, 10], DnfParams::selective()).unwrap();
    let plane = units_where(&dnf, |c| c[2] == 4);
    let mut input = vec![0.0; dnf.len()];
    for &i in &plane {
        input[i] = 0.5;
    }
    dnf.run_until_settled(&input, SETTLE, 1e-5).unwrap();
    let active = active_units(&dnf);
    assert_eq!(dnf.peak_count(), 1);
    assert!(
        !active.is_empty() && active.len() <= 20,
        "{} active",
        active.len()
    );
    assert!(active.iter().all(|i| plane.contains(i)));
}

#[test]
fn no_input_no_peak() {
    for shape in [vec![40], vec![20, 20], vec![10, 10, 10, 10]] {
        let mut dnf = Dnf::new(&shape, DnfParams::selective()).unwrap();
        let zero = vec![0.0; dnf.len()];
        for _ in 0..300 {
            dnf.step(&zero).unwrap();
            assert!(dnf.is_at_rest());
        }
        assert_eq!(dnf.peak_count(), 0);
        assert!(dnf.readout_grid().is_none());
        // u relaxes to h exactly.
        assert!(
            dnf.state()
                .iter()
                .all(|&u| (u - dnf.params().h).abs() < 1e-4)
        );
        // Sub-threshold input (below -h / gain) does not form a peak either.
        let weak = vec![0.25; dnf.len()];
        dnf.run_until_settled(&weak, 500, 1e-6).unwrap();
        assert!(dnf.is_at_rest());
    }
}

/// A ball of input (radius 1.5, level 0.5) moves along dimension 0 by 0.02 units per step over
/// 4 units; the readout must follow within `lag` units and the peak must never vanish or split.
fn follows_moving_bump(shape: &[usize], lag: f64) {
    let mut dnf = Dnf::new(shape, DnfParams::selective()).unwrap();
    let nd = shape.len();
    let mut input = vec![0.0; dnf.len()];
    let mut centre = vec![2.5; nd];
    ball(&dnf, &centre, 1.5, 0.5, &mut input);
    dnf.run_until_settled(&input, SETTLE, 1e-5).unwrap();
    let speed = 0.02;
    for s in 0..=200 {
        centre[0] = 2.5 + speed * f64::from(s);
        ball(&dnf, &centre, 1.5, 0.5, &mut input);
        dnf.step(&input).unwrap();
        let r = dnf
            .readout_grid()
            .expect("the peak vanished while the input moved");
        assert!(
            dist(&r, &centre) <= lag,
            "step {s}: readout {r:?} is {} from the input centre {centre:?}",
            dist(&r, &centre)
        );
        assert_eq!(dnf.peak_count(), 1);
    }
    // After the input stops, the peak catches up.
    dnf.run_until_settled(&input, SETTLE, 1e-5).unwrap();
    let r = dnf.readout_grid().unwrap();
    assert!(
        dist(&r, &centre) <= 1.0,
        "settled readout {r:?} vs {centre:?}"
    );
}

// Tolerances: the input is a discrete ball on the grid, so the input's own centre of mass
// jumps by up to ~0.5 unit; the peak sticks to its units until the input has moved on (the
// hysteresis that makes it noise-robust). Measured max lag: 1.2 (1-D), 1.5 (2-D), 1.2 (4-D).
#[test]
fn peak_follows_moving_input_1d() {
    follows_moving_bump(&[40], 2.0);
}

#[test]
fn peak_follows_moving_input_2d() {
    follows_moving_bump(&[20, 20], 2.0);
}

#[test]
fn peak_follows_moving_input_4d() {
    follows_moving_bump(&[10, 10, 10, 10], 2.0);
}

/// Two balls (levels 0.5 and 0.4); fresh uniform noise in [-0.05, 0.05] on every unit every step
/// for 400 steps. The readout stays within `tol` of the noise-free location and no unit above
/// half the maximum output is farther than 2.5 units from it (no second peak).
fn stable_under_noise(shape: &[usize], tol: f64, check_regions: bool) {
    let mut dnf = Dnf::new(shape, DnfParams::selective()).unwrap();
    let nd = shape.len();
    let n = dnf.len();
    let far = shape[0] as f64 - 4.0;
    let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
    ball(&dnf, &vec![far; nd], 1.5, 0.5, &mut a);
    ball(&dnf, &vec![2.0; nd], 1.5, 0.4, &mut b);
    let base: Vec<f32> = a.iter().zip(&b).map(|(x, y)| x + y).collect();
    dnf.run_until_settled(&base, SETTLE, 1e-5).unwrap();
    let clean = dnf.readout_grid().unwrap();
    assert!(dist(&clean, &vec![far; nd]) < 1.0, "clean peak {clean:?}");
    let mut rng = StdRng::seed_from_u64(7);
    let mut noisy = vec![0.0; n];
    for s in 0..400 {
        for (o, &x) in noisy.iter_mut().zip(&base) {
            *o = x + rng.random_range(-0.05f32..0.05);
        }
        dnf.step(&noisy).unwrap();
        let r = dnf.readout_grid().expect("peak lost under noise");
        assert!(
            dist(&r, &clean) <= tol,
            "step {s}: readout {r:?} vs clean {clean:?}"
        );
        let half = 0.5 * dnf.max_output();
        for (i, &f) in dnf.output().iter().enumerate() {
            if f > half {
                let c: Vec<f64> = dnf.coords_of(i).iter().map(|&x| x as f64).collect();
                assert!(dist(&c, &clean) <= 2.5, "step {s}: second peak at {c:?}");
            }
        }
        if check_regions {
            assert_eq!(dnf.peak_count(), 1, "step {s}");
        }
    }
}

// Tolerance 1.0 unit (measured max deviation: 0.0 in 1-D and 2-D, 0.5 in 4-D, where the peak
// spans the 2^4 neighbours of the ball centre and noise shifts weight between them). In 4-D the
// half-maximum set of that small peak can momentarily fall apart into diagonal pieces, so
// there the "no second peak" check is the distance check only.
#[test]
fn peak_stable_under_noise_1d() {
    stable_under_noise(&[40], 1.0, true);
}

#[test]
fn peak_stable_under_noise_2d() {
    stable_under_noise(&[20, 20], 1.0, true);
}

#[test]
fn peak_stable_under_noise_4d() {
    stable_under_noise(&[10, 10, 10, 10], 1.0, false);
}

#[test]
fn noise_alone_gives_no_peak() {
    let mut dnf = Dnf::new(&[10, 10, 10, 10], DnfParams::selective()).unwrap();
    let mut rng = StdRng::seed_from_u64(3);
    let mut noisy = vec![0.0; dnf.len()];
    for _ in 0..300 {
        for o in &mut noisy {
            *o = rng.random_range(0.0f32..0.1);
        }
        dnf.step(&noisy).unwrap();
        assert!(dnf.is_at_rest());
    }
}
