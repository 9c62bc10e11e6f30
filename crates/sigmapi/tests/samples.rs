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

/// A posture drawn uniformly from the joints' ranges.
fn random_posture(rng: &mut impl Rng, joints: &FieldSpec) -> Vec<f64> {
    joints
        .dims()
        .iter()
        .map(|d| rng.random_range(d.lo..d.hi))
        .collect()
}

/// A sample: posture `q` and its hand position.
fn sample_of(q: Vec<f64>) -> Vec<f64> {
    let h = hand(&q);
    let mut s = q;
    s.extend(h);
    s
}

fn babble(n: usize, seed: u64, joints: &FieldSpec) -> Vec<Vec<f64>> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| sample_of(random_posture(&mut rng, joints)))
        .collect()
}

/// One sample on each joint unit's centre (the 10-per-joint grid).
fn grid_samples(joints: &FieldSpec) -> Vec<Vec<f64>> {
    (0..joints.units())
        .map(|u| sample_of(joints.centre(u)))
        .collect()
}

/// The weights the samples train (Eq. 20), the hand field indexing them.
fn trained_weights(joints: &FieldSpec, hand: &FieldSpec, samples: &[Vec<f64>]) -> SigmaPi {
    let mut net = SigmaPi::new(
        vec![joints.clone(), hand.clone()],
        NetworkOptions {
            row_field: 1,
            ..NetworkOptions::default()
        },
    )
    .unwrap();
    net.train(samples).unwrap();
    net
}

/// The store's samples as it keeps them (rounded to f32).
fn stored(store: &SampleNet) -> Vec<Vec<f64>> {
    (0..store.samples())
        .map(|p| store.sample(p).unwrap())
        .collect()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn the_sample_store_answers_as_the_trained_weights_bit_for_bit() {
    let (joints, h) = fields();
    let samples = babble(10_000, 5, &joints);
    let mut store = SampleNet::new(vec![joints.clone(), h.clone()]).unwrap();
    // Learned in two batches: the same as one.
    store.train(&samples[..4000]).unwrap();
    store.train(&samples[4000..]).unwrap();
    assert_eq!(store.samples(), 10_000);
    // The weights of the samples as stored (f32).
    let net = trained_weights(&joints, &h, &stored(&store));
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    let mut nonzero = 0;
    for k in 0..40 {
        // Inverse: a reachable hand position (and a few off the babbled set).
        let q = random_posture(&mut rng, &joints);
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

/// The iCub's right arm (config/robots/icub_right_arm.toml) on the kinematics skill's fields
/// (config/skills/icub_kinematics.toml: 10^4 joint units on the iKin limits, a 42 x 36 x 41
/// hand field over the babbled workspace), babbled on the 10-per-joint grid as the demo does:
/// the sample store's inverse answers equal the trained network's.
#[test]
fn on_the_icub_grid_the_sample_store_answers_as_the_kinematics_network() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/robots/icub_right_arm.toml"
    );
    let robot = skillfield_kinematics::Robot::load(path).unwrap();
    let limits = robot.limits();
    let joints = FieldSpec::new(
        "joints",
        ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"]
            .iter()
            .zip(&limits)
            .map(|(n, &(lo, hi))| Dim::new(*n, lo, hi, 10))
            .collect(),
        0.65,
        0.01,
    )
    .unwrap();
    let mut samples = Vec::new();
    let dims = joints.dims().to_vec();
    for i in 0..10_000usize {
        let q: Vec<f64> = (0..4)
            .map(|d| {
                let k = (i / 10usize.pow(3 - d as u32)) % 10;
                dims[d].lo + k as f64 * dims[d].spacing()
            })
            .collect();
        let mut s = q.clone();
        s.extend(robot.hand_position(&q).unwrap());
        samples.push(s);
    }
    let span = |k: usize| {
        let v = samples.iter().map(|s| s[4 + k]);
        (
            v.clone().fold(f64::INFINITY, f64::min),
            v.fold(f64::NEG_INFINITY, f64::max),
        )
    };
    let (x, y, z) = (span(0), span(1), span(2));
    let hand = FieldSpec::new(
        "hand",
        vec![
            Dim::new("x", x.0, x.1, 42),
            Dim::new("y", y.0, y.1, 36),
            Dim::new("z", z.0, z.1, 41),
        ],
        0.65,
        0.01,
    )
    .unwrap();
    let mut store = SampleNet::new(vec![joints, hand.clone()]).unwrap();
    store.train(&samples).unwrap();
    let net = trained_weights(&store.fields()[0].clone(), &hand, &stored(&store));
    for (k, s) in samples.iter().enumerate().step_by(499) {
        let g = hand.encode(&s[4..]).unwrap();
        let want = net.query(&[(1, Given::from(&g))], 0).unwrap();
        let got = store.query(&[(1, Given::from(&g))], 0).unwrap();
        assert!(want.iter().any(|v| *v > 0.1), "target {k} has an answer");
        assert_eq!(bits(&got), bits(&want), "target {k}");
    }
}

/// Above a floor the answer is the full answer's units at or above it, bit for bit, for
/// inverse and forward queries; nothing below it.
#[test]
fn the_answer_above_a_floor_is_the_full_answer_cut_there() {
    let (joints, h) = fields();
    let mut store = SampleNet::new(vec![joints.clone(), h.clone()]).unwrap();
    store.train(&babble(10_000, 5, &joints)).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(21);
    let mut kept = 0;
    for k in 0..20 {
        let q = random_posture(&mut rng, &joints);
        let gh = h.encode(&hand(&q)).unwrap();
        let gj = joints.encode(&q).unwrap();
        for (given, want) in [((1, &gh), 0), ((0, &gj), 1)] {
            let full = store
                .query(&[(given.0, Given::from(given.1))], want)
                .unwrap();
            for floor in [0.05f32, 0.3, 0.6] {
                let above = store
                    .query_above(&[(given.0, Given::from(given.1))], want, floor)
                    .unwrap();
                let cut: Vec<(u32, u32)> = full
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| **v >= floor)
                    .map(|(i, v)| (i as u32, v.to_bits()))
                    .collect();
                let got: Vec<(u32, u32)> = above.iter().map(|(i, v)| (i, v.to_bits())).collect();
                assert_eq!(got, cut, "query {k}, field {want} given, floor {floor}");
                kept += got.len();
            }
        }
    }
    assert!(kept > 1000, "the cut answers hold units ({kept})");
    let g = h.encode(&[0.0, 0.0, 0.1]).unwrap();
    for bad in [0.0f32, -0.1, 1.5, f32::NAN] {
        assert!(matches!(
            store.query_above(&[(1, Given::from(&g))], 0, bad),
            Err(NetError::Floor(_))
        ));
    }
}

/// On a set of units the answer is the answer above the floor on those units, bit for bit,
/// whatever the set (a random share of the field, or one answer's units as a higher-priority
/// skill's); a set out of order or outside the field is refused.
#[test]
fn the_answer_within_a_set_of_units_is_the_answer_above_the_floor_there() {
    let (joints, h) = fields();
    // Samples anywhere, and samples on the joint units' centres (the 10-per-joint grid, where
    // only a unit's direct neighbours' samples can reach it).
    for (k, samples) in [babble(10_000, 5, &joints), grid_samples(&joints)]
        .iter()
        .enumerate()
    {
        let mut store = SampleNet::new(vec![joints.clone(), h.clone()]).unwrap();
        store.train(samples).unwrap();
        answers_within(&store, &joints, &h, 22 + k as u64);
    }
}

fn answers_within(store: &SampleNet, joints: &FieldSpec, h: &FieldSpec, seed: u64) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut kept = 0;
    for k in 0..10 {
        let q = random_posture(&mut rng, joints);
        let gh = h.encode(&hand(&q)).unwrap();
        let gj = joints.encode(&q).unwrap();
        // Another target's answer: the units a higher-priority skill would answer on.
        let q2 = random_posture(&mut rng, joints);
        let other = store
            .query_above(&[(1, Given::from(&h.encode(&hand(&q2)).unwrap()))], 0, 0.3)
            .unwrap();
        for (given, want) in [((1, &gh), 0), ((0, &gj), 1)] {
            let units = store.fields()[want].units();
            let share: Vec<u32> = (0..units as u32).filter(|_| rng.random_bool(0.3)).collect();
            let answer: Vec<u32> = if want == 0 {
                other.iter().map(|(i, _)| i).collect()
            } else {
                (0..units as u32).step_by(7).collect()
            };
            for within in [&share, &answer] {
                for floor in [0.05f32, 0.3, 0.6] {
                    let g = [(given.0, Given::from(given.1))];
                    let above = store.query_above(&g, want, floor).unwrap();
                    let cut: Vec<(u32, u32)> = above
                        .iter()
                        .filter(|(i, _)| within.binary_search(i).is_ok())
                        .map(|(i, v)| (i, v.to_bits()))
                        .collect();
                    let got: Vec<(u32, u32)> = store
                        .query_above_within(&g, want, floor, within)
                        .unwrap()
                        .iter()
                        .map(|(i, v)| (i, v.to_bits()))
                        .collect();
                    assert_eq!(got, cut, "query {k}, field {want} given, floor {floor}");
                    kept += got.len();
                }
            }
        }
    }
    assert!(kept > 1000, "the answers on the sets hold units ({kept})");
    let g = h.encode(&[0.0, 0.0, 0.1]).unwrap();
    let units = joints.units() as u32;
    for (bad, at) in [(vec![3u32, 2], 1), (vec![1, 1], 1), (vec![0, units], 1)] {
        match store.query_above_within(&[(1, Given::from(&g))], 0, 0.3, &bad) {
            Err(NetError::Within { at: a, .. }) => assert_eq!(a, at, "{bad:?}"),
            other => panic!("{bad:?}: {other:?}"),
        }
    }
    assert!(
        store
            .query_above_within(&[(1, Given::from(&g))], 0, 0.3, &[])
            .unwrap()
            .is_empty()
    );
}

/// The local fit recovers a linear mapping exactly, also at a border and between units, and
/// has nothing to say where no samples are.
#[test]
fn the_local_fit_is_the_slope_of_the_samples() {
    let x = FieldSpec::new(
        "x",
        vec![Dim::new("a", -1.0, 1.0, 9), Dim::new("b", 0.0, 4.0, 9)],
        0.65,
        0.01,
    )
    .unwrap();
    let y = FieldSpec::new(
        "y",
        vec![
            Dim::new("u", -10.0, 10.0, 11),
            Dim::new("v", -10.0, 10.0, 11),
            Dim::new("w", -10.0, 10.0, 11),
        ],
        0.65,
        0.01,
    )
    .unwrap();
    let map = |p: &[f64]| [2.0 * p[0] - 0.5 * p[1] + 1.0, 0.25 * p[1], -3.0 * p[0]];
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let samples: Vec<Vec<f64>> = (0..4000)
        .map(|_| {
            let p = [rng.random_range(-1.0..1.0), rng.random_range(0.0..4.0)];
            let mut s = p.to_vec();
            s.extend(map(&p));
            s
        })
        .collect();
    let mut store = SampleNet::new(vec![x.clone(), y]).unwrap();
    store.train(&samples).unwrap();
    for at in [[0.1, 1.3], [-1.0, 0.0], [0.99, 3.9], [0.0, 2.0]] {
        let fit = store.local_fit(0, &at).unwrap().expect("samples near");
        let want = map(&at);
        for (g, w) in fit.value.iter().zip(want) {
            assert!((g - w).abs() < 1e-4, "{at:?}: {:?}", fit.value);
        }
        let slope = [2.0, -0.5, 0.0, 0.25, -3.0, 0.0];
        for (g, w) in fit.slope.iter().zip(slope) {
            assert!((g - w).abs() < 1e-4, "{at:?}: slope {:?}", fit.slope);
        }
        assert!(fit.samples > 100);
    }
    // Field 1 -> field 0 works as well (the map is not invertible: any fit is fine), and an
    // empty store has no fit.
    assert!(store.local_fit(1, &[1.0, 0.5, 0.0]).unwrap().is_some());
    let empty = SampleNet::new(vec![x, store.fields()[1].clone()]).unwrap();
    assert_eq!(empty.local_fit(0, &[0.0, 1.0]).unwrap(), None);
    assert!(matches!(
        empty.local_fit(2, &[0.0]),
        Err(NetError::NoSuchField { .. })
    ));
    assert!(matches!(
        empty.local_fit(0, &[f64::NAN, 1.0]),
        Err(NetError::Encode { .. })
    ));
}

/// The local fit moves continuously with the posture: grid-babbled samples enter and leave
/// its window as a joint crosses half a grid step, and a fit whose value jumped there would
/// make the refinement (which carries the observation by the fit's prediction) chase a few
/// millimetres back and forth at a still posture.
#[test]
fn the_local_fit_is_continuous_where_samples_enter_its_window() {
    let (joints, h) = fields();
    let mut store = SampleNet::new(vec![joints.clone(), h]).unwrap();
    store.train(&grid_samples(&joints)).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let eps = 1e-7;
    let mut worst = 0.0f64;
    for _ in 0..40 {
        // A posture with joint `k` just below and just above a half-step boundary.
        let mut g = joints.value_to_grid(&random_posture(&mut rng, &joints));
        let k = rng.random_range(0..joints.ndim());
        g[k] = g[k].floor().clamp(1.0, 7.0) + 0.5;
        let fit_at = |d: f64| {
            let mut x = g.clone();
            x[k] += d;
            store
                .local_fit(0, &joints.grid_to_value(&x))
                .unwrap()
                .expect("samples near")
        };
        let (below, above) = (fit_at(-eps), fit_at(eps));
        for (a, b) in below.value.iter().zip(&above.value) {
            worst = worst.max((a - b).abs());
        }
        for (a, b) in below.slope.iter().zip(&above.slope) {
            assert!((a - b).abs() < 1e-4, "slope jumps at {g:?}: {a} / {b}");
        }
    }
    // 1e-7 grid steps of a hand that moves at most ~0.1 m per grid step.
    assert!(
        worst < 1e-6,
        "the fit's value jumps by {worst} m across a boundary"
    );
}

/// A store rebuilt from its values answers as the original; values that are not whole
/// samples, or not finite, are refused naming the sample.
#[test]
fn a_store_rebuilt_from_its_values_is_the_same() {
    let (joints, h) = fields();
    let mut store = SampleNet::new(vec![joints.clone(), h.clone()]).unwrap();
    store.train(&babble(2000, 8, &joints)).unwrap();
    let back =
        SampleNet::from_values(vec![joints.clone(), h.clone()], store.values().to_vec()).unwrap();
    let g = h.encode(&hand(&[-0.5, 1.0, 0.5, 1.0])).unwrap();
    assert_eq!(
        bits(&back.query(&[(1, Given::from(&g))], 0).unwrap()),
        bits(&store.query(&[(1, Given::from(&g))], 0).unwrap())
    );
    assert_eq!(back.bytes(), store.bytes());
    let mut v = store.values().to_vec();
    v.pop();
    assert!(matches!(
        SampleNet::from_values(vec![joints.clone(), h.clone()], v),
        Err(NetError::SampleLength { .. })
    ));
    let mut v = store.values().to_vec();
    v[7 * 5 + 2] = f32::NAN;
    assert!(matches!(
        SampleNet::from_values(vec![joints, h], v),
        Err(NetError::Encode { sample: 5, .. })
    ));
}
