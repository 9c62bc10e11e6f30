//! Statistics of results, defined once for the CLI, the demo, the tests and the benches.

/// The `p`-quantile (0..1) of `v` by nearest rank: the smallest value with at least a
/// fraction `p` of the values at or below it (`p = 0.5` of 50 values: the 25th; `p = 1`: the
/// largest). Values that are not finite (NaN for "none") are left out; NaN when none is left.
pub fn quantile(v: &[f64], p: f64) -> f64 {
    let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let k = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[k]
}

/// The mean of the finite values of `v`; NaN when there are none.
pub fn mean(v: &[f64]) -> f64 {
    let (n, s) = v
        .iter()
        .filter(|x| x.is_finite())
        .fold((0usize, 0.0), |(n, s), x| (n + 1, s + x));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn nearest_rank() {
        let v: Vec<f64> = (1..=50).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), 25.0);
        assert_eq!(quantile(&v, 0.95), 48.0);
        assert_eq!(quantile(&v, 1.0), 50.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&[3.0, f64::NAN, 1.0], 1.0), 3.0);
        assert!(quantile(&[f64::NAN], 0.5).is_nan());
        assert!(quantile(&[], 0.5).is_nan());
        assert_eq!(mean(&[1.0, f64::NAN, 3.0]), 2.0);
        assert!(mean(&[]).is_nan());
    }

    proptest! {
        #[test]
        fn at_least_p_of_the_values_are_at_or_below_it(
            v in proptest::collection::vec(-1e6f64..1e6, 1..200),
            p in 0.0f64..=1.0,
        ) {
            let q = quantile(&v, p);
            let below = v.iter().filter(|x| **x <= q).count() as f64;
            prop_assert!(below >= p * v.len() as f64 - 1e-9);
            prop_assert!(v.contains(&q));
            // And it is the smallest such value.
            let strictly = v.iter().filter(|x| **x < q).count() as f64;
            prop_assert!(strictly < p * v.len() as f64 || strictly == 0.0);
        }
    }
}
