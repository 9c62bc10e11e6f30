//! Property tests: encode/readout round trips anywhere in the domain, and bad specs refused.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use proptest::prelude::*;
use skillfield_population::{Dim, FieldSpec, SpecError};

/// A 1- to 3-D field with 5..30 units per dimension, sigma in [0.55, 1.0] grid steps.
fn field() -> impl Strategy<Value = FieldSpec> {
    (
        prop::collection::vec((-5.0f64..5.0, 0.1f64..10.0, 5usize..30), 1..=3),
        0.55f64..1.0,
        prop::sample::select(vec![1e-3, 1e-2]),
    )
        .prop_map(|(dims, sigma, cutoff)| {
            let dims = dims
                .into_iter()
                .enumerate()
                .map(|(k, (lo, w, n))| Dim::new(format!("d{k}"), lo, lo + w, n))
                .collect();
            FieldSpec::new("f", dims, sigma, cutoff).unwrap()
        })
}

/// A field and a point inside its domain, as fractions of each range.
fn field_and_point() -> impl Strategy<Value = (FieldSpec, Vec<f64>)> {
    field().prop_flat_map(|f| {
        let n = f.ndim();
        (Just(f), prop::collection::vec(0.0f64..=1.0, n))
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    /// decode(encode(x)) == x to a thousandth of a grid step, borders included.
    #[test]
    fn decode_inverts_encode_everywhere((f, frac) in field_and_point()) {
        let x: Vec<f64> = frac.iter().zip(f.dims()).map(|(t, d)| d.lo + t * (d.hi - d.lo)).collect();
        let back = f.decode(&f.encode(&x).unwrap()).unwrap();
        for ((b, xi), d) in back.iter().zip(&x).zip(f.dims()) {
            prop_assert!(((b - xi) / d.spacing()).abs() < 1e-3, "{b} vs {xi}");
        }
    }

    /// The Eq. 17 readout of an encoded value is within 0.05 grid steps of it wherever the
    /// Gaussian is not cut by the border (one radius inside). At the border the one-sided
    /// Gaussian pulls it inwards, by at most the mean of a half-Gaussian, sigma * sqrt(2 / pi)
    /// ~ 0.8 sigma grid steps (this is why `decode` exists).
    #[test]
    fn readout_of_an_encoded_value_returns_it((f, frac) in field_and_point()) {
        let x: Vec<f64> = frac.iter().zip(f.dims()).map(|(t, d)| d.lo + t * (d.hi - d.lo)).collect();
        let r = f.readout(&f.encode(&x).unwrap()).unwrap();
        for ((ri, xi), d) in r.iter().zip(&x).zip(f.dims()) {
            let err = ((ri - xi) / d.spacing()).abs();
            let p = (xi - d.lo) / d.spacing();
            let inside = p >= f.radius() && p <= (d.units - 1) as f64 - f.radius();
            let tol = if inside { 0.05 } else { 0.8 * f.sigma() };
            prop_assert!(err < tol, "error {err} grid steps at grid position {p} (inside: {inside})");
        }
    }

    /// Activations lie in [cutoff, 1].
    /// Encoding above a floor keeps the units of the full encoding at or above it, with the
    /// same values bit for bit (a unit within rounding of the floor may fall either side: the
    /// floor is compared before the cast to f32).
    #[test]
    fn encoding_above_a_floor_is_the_encoding_cut((f, frac) in field_and_point(), floor in 0.0f64..0.9) {
        let x: Vec<f64> = frac.iter().zip(f.dims()).map(|(t, d)| d.lo + t * (d.hi - d.lo)).collect();
        let full: Vec<(u32, f32)> = f.encode(&x).unwrap().iter().collect();
        let mut above = skillfield_population::SparseActivation::default();
        f.encode_above_into(&x, floor, &mut above).unwrap();
        let keep = floor.max(f.cutoff());
        let near = |v: f32| (f64::from(v) - keep).abs() < 1e-6;
        for (i, v) in above.iter() {
            prop_assert!(full.contains(&(i, v)), "unit {i} = {v} is not the full encoding's");
            prop_assert!(f64::from(v) >= keep || near(v), "unit {i} = {v} below {keep}");
        }
        for &(i, v) in &full {
            if f64::from(v) >= keep && !near(v) {
                prop_assert!(above.iter().any(|u| u == (i, v)), "unit {i} = {v} missing");
            }
        }
    }

    #[test]
    fn activations_are_in_range((f, frac) in field_and_point()) {
        let x: Vec<f64> = frac.iter().zip(f.dims()).map(|(t, d)| d.lo + t * (d.hi - d.lo)).collect();
        let a = f.encode(&x).unwrap();
        prop_assert!(!a.is_empty());
        for &v in a.values() {
            prop_assert!(v as f64 >= f.cutoff() * (1.0 - 1e-6) && v <= 1.0);
        }
    }

    /// Zero or one unit is refused with a typed error naming the dimension.
    #[test]
    fn too_few_units_are_refused(n in 0usize..2) {
        let e = FieldSpec::new("f", vec![Dim::new("a", 0.0, 1.0, n)], 0.6, 1e-3).unwrap_err();
        prop_assert_eq!(e, SpecError::TooFewUnits { field: "f".into(), dim: "a".into(), units: n });
    }

    /// Empty, inverted and non-finite ranges are refused.
    #[test]
    fn bad_ranges_are_refused(lo in -10.0f64..10.0, shrink in 0.0f64..5.0, which in 0usize..4) {
        let (lo, hi) = match which {
            0 => (lo, lo),
            1 => (lo, lo - shrink - 1e-9),
            2 => (f64::NAN, lo),
            _ => (lo, f64::INFINITY),
        };
        let e = FieldSpec::new("f", vec![Dim::new("a", lo, hi, 5)], 0.6, 1e-3).unwrap_err();
        let is_bad_range = matches!(e, SpecError::BadRange { .. });
        prop_assert!(is_bad_range, "{:?}", e);
    }

    /// Sigma <= 0 or NaN is refused.
    #[test]
    fn bad_sigma_is_refused(s in prop_oneof![Just(f64::NAN), Just(0.0), -10.0f64..0.0]) {
        let e = FieldSpec::new("f", vec![Dim::new("a", 0.0, 1.0, 5)], s, 1e-3).unwrap_err();
        let is_bad_sigma = matches!(e, SpecError::BadSigma { .. });
        prop_assert!(is_bad_sigma, "{:?}", e);
    }
}

#[test]
fn other_bad_specs_are_refused() {
    let d = || vec![Dim::new("a", 0.0, 1.0, 5)];
    assert_eq!(
        FieldSpec::new(" ", d(), 0.6, 1e-3),
        Err(SpecError::EmptyName)
    );
    assert!(matches!(
        FieldSpec::new("f", vec![], 0.6, 1e-3),
        Err(SpecError::NoDimensions { .. })
    ));
    for c in [0.0, 1.0, -0.1, f64::NAN] {
        assert!(matches!(
            FieldSpec::new("f", d(), 0.6, c),
            Err(SpecError::BadCutoff { .. })
        ));
    }
    let huge = vec![
        Dim::new("a", 0.0, 1.0, 70_000),
        Dim::new("b", 0.0, 1.0, 70_000),
    ];
    assert!(matches!(
        FieldSpec::new("f", huge, 0.6, 1e-3),
        Err(SpecError::TooManyUnits { .. })
    ));
    let msg = FieldSpec::new("joints", vec![Dim::new("elbow", 1.0, 0.0, 5)], 0.6, 1e-3)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("joints") && msg.contains("elbow"), "{msg}");
}
