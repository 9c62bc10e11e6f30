//! The paper's behaviours: Fig. 3 (y = x^2 keeps both roots) and a redundant planar arm whose
//! inverse query keeps elbow-up and elbow-down while averaging them would miss the target.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use skillfield_population::{Activation, Dim, FieldSpec, SparseActivation};
use skillfield_sigmapi::{Given, Layout, NetworkOptions, SigmaPi};
use std::f64::consts::PI;

fn regions(spec: &FieldSpec, act: &[f32], frac: f32) -> Vec<Vec<usize>> {
    spec.regions(act, frac)
}

#[test]
fn fig3_query_y_equals_1_retrieves_both_roots() {
    let x = FieldSpec::new("x", vec![Dim::new("x", -2.0, 2.0, 21)], 0.65, 1e-3).unwrap();
    let y = FieldSpec::new("y", vec![Dim::new("y", 0.0, 4.0, 21)], 0.65, 1e-3).unwrap();
    let mut net = SigmaPi::new(vec![x.clone(), y.clone()], NetworkOptions::default()).unwrap();
    let samples: Vec<[f64; 2]> = (0..=400)
        .map(|k| {
            let v = -2.0 + k as f64 * 0.01;
            [v, v * v]
        })
        .collect();
    net.train(&samples).unwrap();

    let q = y.encode(&[1.0]).unwrap();
    let ax = net.query(&[(1, Given::from(&q))], 0).unwrap();
    let step = x.dims()[0].spacing();

    let regs = regions(&x, &ax, 0.5);
    assert_eq!(regs.len(), 2, "two separate maxima expected: {ax:?}");
    let mut peaks: Vec<f64> = regs
        .iter()
        .map(|r| {
            let j = *r.iter().max_by(|a, b| ax[**a].total_cmp(&ax[**b])).unwrap();
            x.centre(j)[0]
        })
        .collect();
    peaks.sort_by(f64::total_cmp);
    assert!(
        (peaks[0] + 1.0).abs() <= step,
        "left maximum at {}",
        peaks[0]
    );
    assert!(
        (peaks[1] - 1.0).abs() <= step,
        "right maximum at {}",
        peaks[1]
    );
    let at_zero = ax[x.flat_index(&[10]).unwrap()];
    assert!(at_zero < 0.01, "activation at x = 0 is {at_zero}");
    let max = ax.iter().copied().fold(0.0, f32::max);
    assert!(max > 0.9, "the roots are learned strongly: max {max}");

    // The forward direction of the same network: x = 1.5 -> y = 2.25.
    let px = x.encode(&[1.5]).unwrap();
    let ay = net.query(&[(0, Given::from(&px))], 1).unwrap();
    let yhat = y.readout(&ay).unwrap()[0];
    assert!(
        (yhat - 2.25).abs() <= y.dims()[0].spacing(),
        "forward: {yhat}"
    );
}

const L1: f64 = 1.0;
const L2: f64 = 0.8;

fn fk(q: &[f64]) -> [f64; 2] {
    [
        L1 * q[0].cos() + L2 * (q[0] + q[1]).cos(),
        L1 * q[0].sin() + L2 * (q[0] + q[1]).sin(),
    ]
}

struct Arm {
    joints: FieldSpec,
    hand: FieldSpec,
    net: SigmaPi,
}

/// A planar 2-link arm learned from a regular joint grid (the test computes the samples).
fn planar_arm(layout: Layout) -> Arm {
    let joints = FieldSpec::new(
        "joints",
        vec![
            Dim::new("q1", -PI / 2.0, PI, 31),
            Dim::new("q2", -0.95 * PI, 0.95 * PI, 31),
        ],
        0.65,
        1e-2,
    )
    .unwrap();
    let reach = L1 + L2;
    let hand = FieldSpec::new(
        "hand",
        vec![
            Dim::new("x", -reach, reach, 37),
            Dim::new("y", -reach, reach, 37),
        ],
        0.65,
        1e-2,
    )
    .unwrap();
    let mut samples = Vec::new();
    let n = 121;
    for i in 0..n {
        for k in 0..n {
            let d = joints.dims();
            let q1 = d[0].lo + (d[0].hi - d[0].lo) * i as f64 / (n - 1) as f64;
            let q2 = d[1].lo + (d[1].hi - d[1].lo) * k as f64 / (n - 1) as f64;
            let p = fk(&[q1, q2]);
            samples.push([q1, q2, p[0], p[1]]);
        }
    }
    let options = NetworkOptions {
        row_field: 1,
        layout,
        threads: 0,
    };
    let mut net = SigmaPi::new(vec![joints.clone(), hand.clone()], options).unwrap();
    net.train(&samples).unwrap();
    Arm { joints, hand, net }
}

/// Analytic inverse kinematics, the ground truth: (elbow-down, elbow-up).
fn ik(p: [f64; 2]) -> ([f64; 2], [f64; 2]) {
    let c2 = (p[0] * p[0] + p[1] * p[1] - L1 * L1 - L2 * L2) / (2.0 * L1 * L2);
    let q2 = c2.clamp(-1.0, 1.0).acos();
    let sol = |q2: f64| {
        let q1 = p[1].atan2(p[0]) - (L2 * q2.sin()).atan2(L1 + L2 * q2.cos());
        [q1, q2]
    };
    (sol(q2), sol(-q2))
}

/// The strongest activation among units within `radius` grid steps of posture `q`.
fn peak_near(spec: &FieldSpec, act: &[f32], q: [f64; 2], radius: f64) -> f32 {
    let g = spec.value_to_grid(&q);
    (0..act.len())
        .filter(|&j| {
            let c = spec.unit_coords(j);
            c.iter()
                .zip(&g)
                .all(|(ci, gi)| (*ci as f64 - gi).abs() <= radius)
        })
        .map(|j| act[j])
        .fold(0.0, f32::max)
}

#[test]
fn planar_arm_inverse_keeps_both_elbows_and_averaging_is_wrong() {
    let arm = planar_arm(Layout::RowsOnly);
    let step = arm.hand.dims()[0].spacing();
    for target in [[1.0, 0.9], [0.3, 1.2], [-0.6, 0.9]] {
        let (down, up) = ik(target);
        let q = arm.hand.encode(&target).unwrap();
        let aq = arm
            .net
            .query(
                &[(arm.net.field_index("hand").unwrap(), Given::from(&q))],
                0,
            )
            .unwrap();
        let max = aq.iter().copied().fold(0.0, f32::max);
        // Both analytic solutions sit on strongly active units (within one grid step).
        for (name, sol) in [("elbow-down", down), ("elbow-up", up)] {
            let a = peak_near(&arm.joints, &aq, sol, 1.0);
            assert!(
                a >= 0.7 * max,
                "{name} {sol:?} for {target:?}: {a} vs max {max}"
            );
        }
        // ... in two separate regions of the solution manifold.
        let regs = regions(&arm.joints, &aq, 0.5);
        let region_of = |sol: [f64; 2]| {
            let g = arm.joints.value_to_grid(&sol);
            let near = arm
                .joints
                .flat_index(&[g[0].round() as usize, g[1].round() as usize])
                .unwrap();
            regs.iter().position(|r| {
                r.iter().any(|&j| {
                    let c = arm.joints.unit_coords(j);
                    let n = arm.joints.unit_coords(near);
                    c[0].abs_diff(n[0]) <= 1 && c[1].abs_diff(n[1]) <= 1
                })
            })
        };
        let (rd, ru) = (region_of(down), region_of(up));
        assert!(
            rd.is_some() && ru.is_some(),
            "both solutions are in active regions"
        );
        assert_ne!(
            rd, ru,
            "elbow-up and elbow-down are separate regions for {target:?}"
        );

        // Reading out each region on its own reaches the target; averaging them does not.
        for r in [rd.unwrap(), ru.unwrap()] {
            let mut only = vec![0f32; aq.len()];
            for &j in &regs[r] {
                only[j] = aq[j];
            }
            let p = fk(&arm.joints.readout(&only).unwrap());
            let err = ((p[0] - target[0]).powi(2) + (p[1] - target[1]).powi(2)).sqrt();
            eprintln!("target {target:?}: one branch read out, error {err:.3}");
            assert!(err < 2.0 * step, "one branch read out: error {err}");
        }
        let mean = arm.joints.readout(&aq).unwrap();
        let p = fk(&mean);
        let err = ((p[0] - target[0]).powi(2) + (p[1] - target[1]).powi(2)).sqrt();
        eprintln!("target {target:?}: averaged posture {mean:?} lands {err:.3} away");
        assert!(
            err > 0.25,
            "averaging both branches lands {err} from {target:?}; it should be far"
        );
    }
}

#[test]
fn planar_arm_forward_query_decodes_the_true_hand_position() {
    let arm = planar_arm(Layout::Both);
    let step = arm.hand.dims()[0].spacing();
    for q in [[0.3, 0.5], [1.2, -1.0], [2.5, 2.0], [-1.0, 0.1], [0.0, 2.8]] {
        let aq = arm.joints.encode(&q).unwrap();
        let ah = arm.net.query(&[(0, Given::from(&aq))], 1).unwrap();
        let p = arm.hand.readout(&ah).unwrap();
        let truth = fk(&q);
        for d in 0..2 {
            assert!(
                (p[d] - truth[d]).abs() <= step,
                "posture {q:?}: decoded {p:?}, true {truth:?}"
            );
        }
    }
}

#[test]
fn both_layouts_answer_every_query_identically() {
    let rows = planar_arm(Layout::RowsOnly);
    let both = planar_arm(Layout::Both);
    assert_eq!(rows.net.weights(), both.net.weights());
    let q = rows.joints.encode(&[0.7, -0.4]).unwrap();
    let h = rows.hand.encode(&[0.5, 1.1]).unwrap();
    assert_eq!(
        rows.net.query(&[(0, Given::from(&q))], 1).unwrap(),
        both.net.query(&[(0, Given::from(&q))], 1).unwrap()
    );
    assert_eq!(
        rows.net.query(&[(1, Given::from(&h))], 0).unwrap(),
        both.net.query(&[(1, Given::from(&h))], 0).unwrap()
    );
    let s = both.net.stats();
    assert!(s.transpose_bytes > 0 && rows.net.stats().transpose_bytes == 0);
}

#[test]
fn gradient_query_points_from_the_observed_toward_the_target() {
    let arm = planar_arm(Layout::RowsOnly);
    let target = [0.9, 0.9];
    let (down, _) = ik(target);
    // The arm sits at a posture near the elbow-down solution; the gate is a bump there.
    let current = [down[0] + 0.25, down[1] - 0.2];
    let gate_act: SparseActivation = arm.joints.encode(&[down[0] + 0.1, down[1] - 0.1]).unwrap();
    let gate = gate_act.to_dense(arm.joints.units());
    let ut = arm.hand.encode(&target).unwrap();
    let uo = arm.hand.encode(&fk(&current)).unwrap();
    let d = arm
        .net
        .gradient(1, Given::from(&ut), Given::from(&uo), 0, &gate)
        .unwrap();
    // Moving the gate's readout along the change moves the posture toward the solution.
    let g0 = arm.joints.readout(&gate).unwrap();
    let moved: Vec<f32> = gate
        .iter()
        .zip(&d)
        .map(|(g, dd)| (g + dd).max(0.0))
        .collect();
    let g1 = arm.joints.readout(&moved).unwrap();
    let dist = |a: &[f64], b: &[f64]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    assert!(
        dist(&g1, &down) < dist(&g0, &down),
        "gradient step {g0:?} -> {g1:?} should approach {down:?}"
    );
    assert!(
        d.iter().zip(&gate).all(|(dd, g)| *g != 0.0 || *dd == 0.0),
        "gated"
    );
    assert!(d.count_nonzero() > 0);
}
