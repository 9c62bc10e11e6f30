//! Training properties (Eq. 6 and 20): order independence, idempotence, weights in [0, 1],
//! agreement with a brute-force dense implementation of the definitions, and typed errors.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use proptest::prelude::*;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng, rngs::StdRng};
use skillfield_population::{Dim, FieldSpec};
use skillfield_sigmapi::{Given, Layout, NetError, NetworkOptions, SigmaPi};

fn field(name: &str, dims: &[(f64, f64, usize)], sigma: f64) -> FieldSpec {
    let dims = dims
        .iter()
        .enumerate()
        .map(|(k, &(lo, hi, n))| Dim::new(format!("{name}{k}"), lo, hi, n))
        .collect();
    FieldSpec::new(name, dims, sigma, 1e-2).unwrap()
}

/// Three fields (2-D, 1-D, 1-D) and samples of a smooth relation between them.
fn three_fields() -> (Vec<FieldSpec>, Vec<[f64; 4]>) {
    let a = field("a", &[(0.0, 1.0, 6), (0.0, 1.0, 5)], 0.6);
    let b = field("b", &[(-1.0, 1.0, 7)], 0.7);
    let c = field("c", &[(0.0, 2.0, 4)], 0.6);
    let mut rng = StdRng::seed_from_u64(7);
    let samples = (0..300)
        .map(|_| {
            let (x, y): (f64, f64) = (rng.random(), rng.random());
            [x, y, (x - y).clamp(-1.0, 1.0), x + y]
        })
        .collect();
    (vec![a, b, c], samples)
}

fn planar_samples() -> (Vec<FieldSpec>, Vec<[f64; 4]>) {
    let j = field("joints", &[(-1.5, 1.5, 12), (0.0, 2.5, 11)], 0.65);
    let h = field("hand", &[(-2.0, 2.0, 17), (-2.0, 2.0, 17)], 0.65);
    let mut rng = StdRng::seed_from_u64(11);
    let samples = (0..2000)
        .map(|_| {
            let q1: f64 = rng.random_range(-1.5..1.5);
            let q2: f64 = rng.random_range(0.0..2.5);
            let x = q1.cos() + (q1 + q2).cos();
            let y = q1.sin() + (q1 + q2).sin();
            [q1, q2, x.clamp(-2.0, 2.0), y.clamp(-2.0, 2.0)]
        })
        .collect();
    (vec![j, h], samples)
}

#[test]
fn shuffled_samples_give_bitwise_identical_weights() {
    let (fields, mut samples) = planar_samples();
    let mut a = SigmaPi::new(fields.clone(), NetworkOptions::default()).unwrap();
    a.train(&samples).unwrap();
    samples.shuffle(&mut StdRng::seed_from_u64(3));
    let mut b = SigmaPi::new(fields.clone(), NetworkOptions::default()).unwrap();
    b.train(&samples).unwrap();
    assert!(a.stats().nnz > 0);
    assert_eq!(a.weights(), b.weights());

    // Batches in any split, and any number of threads, give the same weights as one batch.
    let mut c = SigmaPi::new(
        fields,
        NetworkOptions {
            threads: 1,
            ..NetworkOptions::default()
        },
    )
    .unwrap();
    let (first, second) = samples.split_at(777);
    c.train(second).unwrap();
    c.train(first).unwrap();
    assert_eq!(a.weights(), c.weights());
}

#[test]
fn training_the_same_data_again_changes_nothing() {
    let (fields, samples) = planar_samples();
    let mut net = SigmaPi::new(fields, NetworkOptions::default()).unwrap();
    let first = net.train(&samples).unwrap();
    assert_eq!(first.nnz_before, 0);
    assert_eq!(first.updated, first.nnz_after);
    let before = net.weights().clone();
    let again = net.train(&samples).unwrap();
    assert_eq!(again.updated, 0, "nothing new to learn");
    assert_eq!(again.nnz_before, again.nnz_after);
    assert_eq!(&before, net.weights());
    // A subset is also already known.
    assert_eq!(net.train(&samples[..100]).unwrap().updated, 0);
}

#[test]
fn weights_stay_in_the_unit_interval_and_samples_saturate_their_units() {
    let (fields, samples) = planar_samples();
    let mut net = SigmaPi::new(fields.clone(), NetworkOptions::default()).unwrap();
    net.train(&samples).unwrap();
    assert!(net.weights().data().iter().all(|&w| w > 0.0 && w <= 1.0));
    // The weight of a sample's nearest units is at least the min of their activations.
    for s in samples.iter().take(50) {
        let ja = fields[0].encode(&s[..2]).unwrap();
        let ha = fields[1].encode(&s[2..]).unwrap();
        let (jt, jv) = ja.iter().max_by(|x, y| x.1.total_cmp(&y.1)).unwrap();
        let (ht, hv) = ha.iter().max_by(|x, y| x.1.total_cmp(&y.1)).unwrap();
        assert!(net.weight(&[jt as usize, ht as usize]) >= jv.min(hv));
    }
}

/// Brute force over the full weight space: w_s = max_t min_m u_{m,s_m}(t) (Eq. 6, 20).
fn dense_weights(fields: &[FieldSpec], samples: &[[f64; 4]]) -> Vec<f32> {
    let sizes: Vec<usize> = fields.iter().map(FieldSpec::units).collect();
    let total: usize = sizes.iter().product();
    let mut w = vec![0f32; total];
    for s in samples {
        let acts = [
            fields[0].encode(&s[0..2]).unwrap().to_dense(sizes[0]),
            fields[1].encode(&s[2..3]).unwrap().to_dense(sizes[1]),
            fields[2].encode(&s[3..4]).unwrap().to_dense(sizes[2]),
        ];
        for (flat, wf) in w.iter_mut().enumerate() {
            let s2 = flat % sizes[2];
            let s1 = (flat / sizes[2]) % sizes[1];
            let s0 = flat / (sizes[1] * sizes[2]);
            let net = acts[0][s0].min(acts[1][s1]).min(acts[2][s2]);
            *wf = wf.max(net);
        }
    }
    w
}

#[test]
fn three_field_training_and_queries_match_brute_force() {
    let (fields, samples) = three_fields();
    let dense = dense_weights(&fields, &samples);
    let sizes: Vec<usize> = fields.iter().map(FieldSpec::units).collect();
    for row_field in 0..3 {
        let options = NetworkOptions {
            row_field,
            ..NetworkOptions::default()
        };
        let mut net = SigmaPi::new(fields.clone(), options).unwrap();
        net.train(&samples).unwrap();
        let mut nnz = 0;
        for (flat, &want) in dense.iter().enumerate() {
            let s = [
                flat / (sizes[1] * sizes[2]),
                (flat / sizes[2]) % sizes[1],
                flat % sizes[2],
            ];
            assert_eq!(net.weight(&s), want, "row field {row_field}, units {s:?}");
            nnz += (want > 0.0) as usize;
        }
        assert_eq!(net.stats().nnz, nnz);

        // Eq. 11 by brute force, for every choice of given fields and wanted field.
        let probe = [0.3, 0.6, -0.2, 0.9];
        let acts = [
            fields[0].encode(&probe[0..2]).unwrap(),
            fields[1].encode(&probe[2..3]).unwrap(),
            fields[2].encode(&probe[3..4]).unwrap(),
        ];
        let dense_acts: Vec<Vec<f32>> = acts
            .iter()
            .zip(&sizes)
            .map(|(a, &n)| a.to_dense(n))
            .collect();
        let cases: [(&[usize], usize); 9] = [
            (&[0], 1),
            (&[0], 2),
            (&[1], 0),
            (&[1], 2),
            (&[2], 0),
            (&[2], 1),
            (&[0, 1], 2),
            (&[1, 2], 0),
            (&[0, 2], 1),
        ];
        for (given, want) in cases {
            let mut expect = vec![0f32; sizes[want]];
            for (flat, &w) in dense.iter().enumerate() {
                let s = [
                    flat / (sizes[1] * sizes[2]),
                    (flat / sizes[2]) % sizes[1],
                    flat % sizes[2],
                ];
                let g = given
                    .iter()
                    .map(|&m| dense_acts[m][s[m]])
                    .fold(f32::INFINITY, f32::min);
                expect[s[want]] = expect[s[want]].max(w * g);
            }
            let g: Vec<(usize, Given<'_>)> =
                given.iter().map(|&m| (m, Given::from(&acts[m]))).collect();
            let got = net.query(&g, want).unwrap();
            assert_eq!(got, expect, "row {row_field}: given {given:?} want {want}");
            assert!(expect.iter().any(|&a| a > 0.0), "non-trivial case");
        }
    }
}

#[test]
fn bad_input_is_refused_with_typed_errors() {
    let (fields, _) = planar_samples();
    let mut net = SigmaPi::new(fields.clone(), NetworkOptions::default()).unwrap();
    assert_eq!(
        net.train(&[[0.0, 1.0, 0.5]]).unwrap_err(),
        NetError::SampleLength {
            sample: 0,
            expected: 4,
            got: 3
        }
    );
    let e = net
        .train(&[[0.0, 1.0, 0.5, 0.5], [0.0, f64::NAN, 0.5, 0.5]])
        .unwrap_err();
    assert!(matches!(e, NetError::Encode { sample: 1, .. }), "{e:?}");
    // What failed, then why (the cause is the error's source, printed once in a chain).
    assert!(e.to_string().contains("sample 1"), "{e}");
    let cause = std::error::Error::source(&e).unwrap().to_string();
    assert!(
        cause.contains("joints") && !e.to_string().contains(&cause),
        "{cause}"
    );
    assert_eq!(
        net.stats().nnz,
        0,
        "a refused batch leaves the network untouched"
    );

    let a = fields[0].encode(&[0.0, 1.0]).unwrap();
    assert_eq!(net.query(&[], 1).unwrap_err(), NetError::NothingGiven);
    assert!(matches!(
        net.query(&[(0, Given::from(&a))], 0),
        Err(NetError::WantGiven { .. })
    ));
    assert!(matches!(
        net.query(&[(0, Given::from(&a)), (0, Given::from(&a))], 1),
        Err(NetError::GivenTwice { .. })
    ));
    assert!(matches!(
        net.query(&[(5, Given::from(&a))], 1),
        Err(NetError::NoSuchField { index: 5, .. })
    ));
    let short = vec![0.5f32; 3];
    assert!(matches!(
        net.query(&[(0, Given::from(&short))], 1),
        Err(NetError::ActivationLength {
            expected: 132,
            got: 3,
            ..
        })
    ));
    let mut nan = vec![0f32; 132];
    nan[4] = f32::NAN;
    assert!(matches!(
        net.query(&[(0, Given::from(&nan))], 1),
        Err(NetError::BadActivation { unit: 4, .. })
    ));
    assert!(matches!(
        SigmaPi::new(vec![fields[0].clone()], NetworkOptions::default()),
        Err(NetError::TooFewFields { got: 1 })
    ));
    assert!(matches!(
        SigmaPi::new(
            vec![fields[0].clone(), fields[0].clone()],
            NetworkOptions::default()
        ),
        Err(NetError::DuplicateField { .. })
    ));
    let (three, _) = three_fields();
    let both = NetworkOptions {
        layout: Layout::Both,
        ..NetworkOptions::default()
    };
    assert!(matches!(
        SigmaPi::new(three, both),
        Err(NetError::TransposeNeedsTwoFields { got: 3 })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Queries return activations in [0, 1], and a stronger constraint never retrieves more
    /// (max-min is monotone in its inputs).
    #[test]
    fn queries_are_bounded_and_monotone(x in -1.4f64..1.4, y in 0.1f64..2.4, k in 0.1f32..1.0) {
        let (fields, samples) = planar_samples();
        let mut net = SigmaPi::new(fields.clone(), NetworkOptions::default()).unwrap();
        net.train(&samples).unwrap();
        let a = fields[0].encode(&[x, y]).unwrap();
        let mut weaker = a.clone();
        weaker.scale(k);
        let full = net.query(&[(0, Given::from(&a))], 1).unwrap();
        let part = net.query(&[(0, Given::from(&weaker))], 1).unwrap();
        prop_assert!(full.iter().all(|v| (0.0..=1.0).contains(v)));
        prop_assert!(full.iter().zip(&part).all(|(f, p)| p <= f));
    }
}
