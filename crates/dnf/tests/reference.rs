//! The separable, bounding-box step equals a brute-force O(t^2) evaluation of Eq. 12-14.
#![allow(clippy::unwrap_used)] // test helpers: a panic is the failure report

use proptest::prelude::*;
use rand::{Rng, SeedableRng, rngs::StdRng};
use skillfield_dnf::{Dnf, DnfError, DnfParams};

/// Brute force: `u_i + (-u_i + h + g S_i + sum_j w_ij f(u_j)) / tau` with
/// `w_ij = w_e * prod_d g[|i_d - j_d|] - w_i` (the Gaussian of the Euclidean distance,
/// truncated per dimension at the kernel radius like the separable step).
fn brute_step(dnf: &Dnf, input: &[f32]) -> Vec<f32> {
    let p = *dnf.params();
    let taps = p.kernel_taps();
    let r = p.kernel_radius();
    let u = dnf.state();
    let f: Vec<f64> = u.iter().map(|&x| f64::from(x.clamp(0.0, 1.0))).collect();
    (0..dnf.len())
        .map(|i| {
            let ci = dnf.coords_of(i);
            let mut lateral = 0.0f64;
            for (j, &fj) in f.iter().enumerate() {
                let cj = dnf.coords_of(j);
                let mut g = 1.0f64;
                for (a, b) in ci.iter().zip(&cj) {
                    let d = a.abs_diff(*b);
                    g *= if d <= r { f64::from(taps[d]) } else { 0.0 };
                }
                lateral += (f64::from(p.w_e) * g - f64::from(p.w_i)) * fj;
            }
            let ui = f64::from(u[i]);
            let du =
                (-ui + f64::from(p.h) + f64::from(p.input_gain) * f64::from(input[i]) + lateral)
                    / f64::from(p.tau);
            #[allow(clippy::cast_possible_truncation)]
            let v = (ui + du) as f32;
            v
        })
        .collect()
}

fn random_case(shape: &[usize], seed: u64, active_fraction: f32) -> (Vec<f32>, Vec<f32>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let n: usize = shape.iter().product();
    // States in [-0.5, 1.5] on a random subset, below 0 elsewhere (f = 0 there).
    let u = (0..n)
        .map(|_| {
            if rng.random::<f32>() < active_fraction {
                rng.random_range(-0.5f32..1.5)
            } else {
                rng.random_range(-1.0f32..-0.01)
            }
        })
        .collect();
    let s = (0..n).map(|_| rng.random::<f32>()).collect();
    (u, s)
}

fn check(shape: &[usize], params: DnfParams, seed: u64, active_fraction: f32) {
    let mut dnf = Dnf::new(shape, params).unwrap();
    let (u, s) = random_case(shape, seed, active_fraction);
    dnf.set_state(&u).unwrap();
    let expected = brute_step(&dnf, &s);
    dnf.step(&s).unwrap();
    for (i, (a, b)) in dnf.state().iter().zip(&expected).enumerate() {
        // 1e-5: f32 sums of at most a few hundred terms of magnitude <= w_e vs an f64 reference.
        assert!(
            (a - b).abs() <= 1e-5,
            "unit {i}: separable {a} vs brute force {b}"
        );
    }
}

#[test]
fn separable_step_equals_brute_force_literal_params() {
    for (seed, frac) in [(1, 1.0), (2, 0.3), (3, 0.05), (4, 0.0)] {
        check(&[5, 6, 4], DnfParams::default(), seed, frac);
        check(&[7, 9], DnfParams::default(), seed, frac);
        check(&[11], DnfParams::default(), seed, frac);
    }
}

#[test]
fn separable_step_equals_brute_force_wide_normalised_kernel() {
    // A wider kernel (radius 4) exercises the bounding-box clipping at the borders.
    let params = DnfParams {
        sigma_e: 1.3,
        normalize_kernel: true,
        w_e: 2.0,
        w_i: 0.05,
        input_gain: 2.0,
        ..DnfParams::default()
    };
    for (seed, frac) in [(5, 1.0), (6, 0.2), (7, 0.02)] {
        check(&[6, 5, 7], params, seed, frac);
        check(&[3, 4, 3, 5], params, seed, frac);
    }
}

#[test]
fn implicit_inhibition_solves_the_backward_euler_equation() {
    // With implicit inhibition the new state satisfies
    // u' = u + (-u + h + g S + w_e (K * f(u)) - w_i sum f(u')) / tau.
    let sel = DnfParams::selective();
    let explicit = DnfParams {
        implicit_inhibition: false,
        w_i: 0.0,
        ..sel
    };
    for seed in 10..14 {
        let shape = [6, 5, 7];
        let (u, s) = random_case(&shape, seed, 0.5);
        let mut a = Dnf::new(&shape, sel).unwrap();
        let mut b = Dnf::new(&shape, explicit).unwrap();
        a.set_state(&u).unwrap();
        b.set_state(&u).unwrap();
        a.step(&s).unwrap();
        b.step(&s).unwrap();
        let total_new: f32 = a.output().iter().sum();
        let shift = sel.w_i * total_new / sel.tau;
        for (x, y) in a.state().iter().zip(b.state()) {
            assert!((x - (y - shift)).abs() <= 1e-4, "{x} vs {}", y - shift);
        }
    }
}

#[test]
fn construction_and_length_errors() {
    assert_eq!(
        Dnf::new(&[], DnfParams::default()).err(),
        Some(DnfError::EmptyShape)
    );
    assert_eq!(
        Dnf::new(&[4, 0, 3], DnfParams::default()).err(),
        Some(DnfError::ZeroLengthDimension { dim: 1 })
    );
    assert!(matches!(
        Dnf::new(&[usize::MAX, 4], DnfParams::default()),
        Err(DnfError::ShapeTooLarge { .. })
    ));
    let mut dnf = Dnf::new(&[4, 3], DnfParams::default()).unwrap();
    assert_eq!(
        dnf.step(&[0.0; 5]),
        Err(DnfError::LengthMismatch {
            expected: 12,
            got: 5
        })
    );
    assert!(dnf.set_state(&[0.0; 13]).is_err());
    for (name, p) in [
        (
            "tau",
            DnfParams {
                tau: 0.0,
                ..DnfParams::default()
            },
        ),
        (
            "tau",
            DnfParams {
                tau: f32::NAN,
                ..DnfParams::default()
            },
        ),
        (
            "sigma_e",
            DnfParams {
                sigma_e: -1.0,
                ..DnfParams::default()
            },
        ),
        (
            "w_i",
            DnfParams {
                w_i: -0.1,
                ..DnfParams::default()
            },
        ),
        (
            "h",
            DnfParams {
                h: f32::INFINITY,
                ..DnfParams::default()
            },
        ),
        (
            "rest_threshold",
            DnfParams {
                rest_threshold: 1.0,
                ..DnfParams::default()
            },
        ),
    ] {
        match Dnf::new(&[3], p) {
            Err(DnfError::InvalidParameter { name: got, .. }) => assert_eq!(got, name),
            other => panic!("{name}: expected InvalidParameter, got {other:?}"),
        }
    }
    assert!(DnfParams::default().validate().is_ok());
    assert!(DnfParams::selective().validate().is_ok());
}

#[test]
fn readout_is_the_output_weighted_mean() {
    let mut dnf = Dnf::new(&[5, 5], DnfParams::default()).unwrap();
    let mut u = vec![-1.0; 25];
    u[dnf.index_of(&[1, 2]).unwrap()] = 1.0;
    u[dnf.index_of(&[2, 3]).unwrap()] = 0.5;
    dnf.set_state(&u).unwrap();
    let r = dnf.readout_grid().unwrap();
    assert!((r[0] - (1.0 + 1.0) / 1.5).abs() < 1e-9);
    assert!((r[1] - (2.0 + 1.5) / 1.5).abs() < 1e-9);
    assert_eq!(dnf.peak_count(), 1); // 0.5 is not above half the max (0.5)
    dnf.reset();
    assert!(dnf.readout_grid().is_none());
}

#[test]
fn readout_takes_the_peak_of_the_largest_unit_only() {
    // The kernel reaches 2 grid steps (sigma_e 0.6, 3 sigmas).
    let p = DnfParams::default();
    assert_eq!(p.kernel_radius(), 2);
    let mut dnf = Dnf::new(&[9, 5], p).unwrap();
    let mut u = vec![-1.0; 45];
    // Two humps five steps apart: the mean over both (row 4.7) is on neither.
    u[dnf.index_of(&[6, 2]).unwrap()] = 1.0;
    u[dnf.index_of(&[7, 2]).unwrap()] = 1.0;
    u[dnf.index_of(&[1, 2]).unwrap()] = 0.9;
    dnf.set_state(&u).unwrap();
    let r = dnf.readout_grid().unwrap();
    assert!((r[0] - 6.5).abs() < 1e-9, "{r:?}");
    assert!((r[1] - 2.0).abs() < 1e-9, "{r:?}");
    // A gap within the kernel's reach (a thin manifold) is one peak.
    u[dnf.index_of(&[1, 2]).unwrap()] = -1.0;
    u[dnf.index_of(&[4, 2]).unwrap()] = 1.0;
    dnf.set_state(&u).unwrap();
    let r = dnf.readout_grid().unwrap();
    assert!((r[0] - 17.0 / 3.0).abs() < 1e-9, "{r:?}");
    // Equal twins (a grid over a full turn has each posture near -pi and pi twice): the
    // first one, whole.
    u[dnf.index_of(&[4, 2]).unwrap()] = -1.0;
    u[dnf.index_of(&[0, 2]).unwrap()] = 1.0;
    u[dnf.index_of(&[1, 2]).unwrap()] = 1.0;
    dnf.set_state(&u).unwrap();
    let r = dnf.readout_grid().unwrap();
    assert!((r[0] - 0.5).abs() < 1e-9, "{r:?}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn output_bounded_state_finite(
        seed in 0u64..1000,
        dims in prop::sample::select(vec![vec![30usize], vec![9, 8], vec![4, 5, 3, 4]]),
        selective in any::<bool>(),
    ) {
        let params = if selective { DnfParams::selective() } else { DnfParams::default() };
        let mut dnf = Dnf::new(&dims, params).unwrap();
        let mut rng = StdRng::seed_from_u64(seed);
        let mut input = vec![0.0f32; dnf.len()];
        for _ in 0..60 {
            for x in &mut input {
                *x = rng.random::<f32>();
            }
            dnf.step(&input).unwrap();
            prop_assert!(dnf.output().iter().all(|&f| (0.0..=1.0).contains(&f)));
            prop_assert!(dnf.state().iter().all(|u| u.is_finite()));
        }
    }
}

#[test]
fn few_scattered_active_units_step_as_the_brute_force() {
    // Three active units in far corners of a 4-D grid: their bounding box is the whole field,
    // so the step scatters the kernel from each of them (the other path of the same Eq. 14).
    let shape = [6, 5, 6, 5];
    let selective_explicit = DnfParams {
        implicit_inhibition: false,
        ..DnfParams::selective()
    };
    for params in [DnfParams::default(), selective_explicit] {
        let mut dnf = Dnf::new(&shape, params).unwrap();
        let n: usize = shape.iter().product();
        let mut u = vec![-0.5f32; n];
        for (k, i) in [0, n / 2 + 3, n - 1].into_iter().enumerate() {
            u[i] = 0.3 + 0.4 * k as f32;
        }
        dnf.set_state(&u).unwrap();
        let s: Vec<f32> = (0..n).map(|i| ((i * 7) % 11) as f32 / 11.0).collect();
        let expected = brute_step(&dnf, &s);
        dnf.step(&s).unwrap();
        for (i, (a, b)) in dnf.state().iter().zip(&expected).enumerate() {
            assert!(
                (a - b).abs() <= 1e-5,
                "unit {i}: scattered {a} vs brute force {b}"
            );
        }
    }
}
