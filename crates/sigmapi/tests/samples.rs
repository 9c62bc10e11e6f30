//! The sample store ([`SampleNet`]) answers every query as the trained weights
//! ([`SigmaPi`]) do, bit for bit: a 4-joint arm in 3-D on the iCub's field sizes (10 units per
//! joint), inverse and forward, on babbled random postures.
#![allow(clippy::unwrap_used)] // tests: a panic is the failure report

use rand::{Rng, SeedableRng};
use skillfield_population::{Dim, FieldSpec};
use skillfield_sigmapi::{Given, NetError, NetworkOptions, SampleNet, SigmaPi};

/// A 4-joint arm's hand (a made-up chain of three links: smooth and redundant).
fn hand(q: &[f64]) -> [f64; 3] {
    let (s0, c0) = q[0].sin_cos();
    let r = 0.15 * q[1].cos() + 0.12 * (q[1] + q[3]).cos();
    let z = 0.15 * q[1].sin() + 0.12 * (q[1] + q[3]).sin();
    let (s2, c2) = q[2].sin_cos();
    [r * c0 - 0.05 * s2, r * s0 + 0.05 * c2, z]
}

fn fields() -> (FieldSpec, FieldSpec) {
    let joints = FieldSpec::new(
        "joints",
        vec![
            Dim::new("q0", -1.6, 0.1, 10),
            Dim::new("q1", 0.0, 2.8, 10),
            Dim::new("q2", -0.6, 1.7, 10),
            Dim::new("q3", 0.1, 1.85, 10),
        ],
        0.65,
        0.01,
    )
    .unwrap();
    let h = FieldSpec::new(
        "hand",
        vec![
            Dim::new("x", -0.3, 0.3, 13),
            Dim::new("y", -0.3, 0.3, 13),
            Dim::new("z", -0.3, 0.3, 13),
        ],
        0.65,
        0.01,
    )
    .unwrap();
    (joints, h)
}

fn babble(n: usize, seed: u64, joints: &FieldSpec) -> Vec<Vec<f64>> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let q: Vec<f64> = joints
                .dims()
                .iter()
                .map(|d| rng.random_range(d.lo..d.hi))
                .collect();
            let mut s = q.clone();
            s.extend(hand(&q));
            s
        })
        .collect()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn the_sample_store_answers_as_the_trained_weights_bit_for_bit() {
    let (joints, h) = fields();
    let samples = babble(10_000, 5, &joints);
    let mut net = SigmaPi::new(
        vec![joints.clone(), h.clone()],
        NetworkOptions {
            row_field: 1,
            ..NetworkOptions::default()
        },
    )
    .unwrap();
    net.train(&samples).unwrap();
    let mut store = SampleNet::new(vec![joints.clone(), h.clone()]).unwrap();
    // Learned in two batches: the same as one.
    store.train(&samples[..4000]).unwrap();
    store.train(&samples[4000..]).unwrap();
    assert_eq!(store.samples(), 10_000);
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    let mut nonzero = 0;
    for k in 0..40 {
        // Inverse: a reachable hand position (and a few off the babbled set).
        let q: Vec<f64> = joints
            .dims()
            .iter()
            .map(|d| rng.random_range(d.lo..d.hi))
            .collect();
        let target = hand(&q);
        let g = h.encode(&target).unwrap();
        let want = net.query(&[(1, Given::from(&g))], 0).unwrap();
        let got = store.query(&[(1, Given::from(&g))], 0).unwrap();
        assert_eq!(bits(&got), bits(&want), "inverse query {k}");
        nonzero += want.iter().filter(|v| **v > 0.0).count();
        // Forward: the posture, given dense.
        let gj = joints.encode(&q).unwrap().to_dense(joints.units());
        let want = net.query(&[(0, Given::from(&gj))], 1).unwrap();
        let got = store.query(&[(0, Given::from(&gj))], 1).unwrap();
        assert_eq!(bits(&got), bits(&want), "forward query {k}");
    }
    assert!(
        nonzero > 40 * 50,
        "the inverse answers are manifolds ({nonzero} units)"
    );
    // An activation far from every sample: nothing, in both.
    let far = h.encode(&[0.3, -0.3, -0.3]).unwrap();
    assert_eq!(
        bits(&store.query(&[(1, Given::from(&far))], 0).unwrap()),
        bits(&net.query(&[(1, Given::from(&far))], 0).unwrap())
    );
    // Memory: the samples and two indices, not the weights.
    assert!(store.bytes() < net.stats().total_bytes() / 4);
}

#[test]
fn bad_input_is_refused_naming_it() {
    let (joints, h) = fields();
    assert_eq!(
        SampleNet::new(vec![joints.clone()]).unwrap_err(),
        NetError::Fields(1)
    );
    let mut store = SampleNet::new(vec![joints.clone(), h.clone()]).unwrap();
    let e = store.train(&[vec![0.0; 7], vec![0.0; 6]]).unwrap_err();
    assert!(matches!(e, NetError::SampleLength { sample: 1, .. }), "{e}");
    let e = store
        .train(&[vec![0.0, 1.0, 0.0, 1.0, f64::NAN, 0.0, 0.0]])
        .unwrap_err();
    assert!(matches!(e, NetError::Encode { sample: 0, .. }), "{e}");
    assert_eq!(store.samples(), 0, "nothing learned from a bad batch");
    let g = h.encode(&[0.0, 0.0, 0.0]).unwrap();
    assert!(matches!(store.query(&[], 0), Err(NetError::NothingGiven)));
    assert!(matches!(
        store.query(&[(1, Given::from(&g))], 1),
        Err(NetError::WantGiven { .. })
    ));
    assert!(matches!(
        store.query(&[(2, Given::from(&g))], 0),
        Err(NetError::NoSuchField { .. })
    ));
    // The hand's activation given as the joints': too few units for that field? No: more.
    assert!(matches!(
        store.query(
            &[(
                1,
                Given::from(&joints.encode(&[0.0, 1.0, 0.5, 1.0]).unwrap())
            )],
            0
        ),
        Err(NetError::ActivationLength { .. })
    ));
}
