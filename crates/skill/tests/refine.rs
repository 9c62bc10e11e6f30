//! The refinement step (Eq. 15-18) on the paper's Exp. 1 network, in a closed loop where the
//! test plays the simulator (true forward kinematics of the iCub's right arm).
//!
//! Measurement harness (both methods, several option values): `cargo bench -p
//! skillfield-skill --bench refine` (`-- diagnose` lists the reaches that end farthest).
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

mod common;

use common::refine_loop::*;
use rand::{Rng, SeedableRng, rngs::StdRng};
use skillfield_skill::SkillError;
use skillfield_skill::refine::{Method, RefineOptions, step};

/// Measured (24 targets, seed 7, 60 steps): see the eprintln output; with 200 targets
/// (`measure`, seed 99) median 0.000 mm, p95 0.000 mm, max 0.08 mm, all within 1 mm after at
/// most 24 steps (median 3). The bounds leave room for other seeds.
#[test]
fn jacobian_loop_reaches_random_targets_to_a_millimetre() {
    let s = run(24, 7, 60, TOL, &RefineOptions::default());
    eprintln!("Jacobian: {s:?}");
    assert_eq!(s.no_peak, 0, "{s:?}");
    assert!(s.start_median > 5e-3, "the readout alone is coarse: {s:?}");
    assert!(s.median <= 0.05e-3, "{s:?}");
    assert!(s.p95 <= 1e-3, "{s:?}");
    assert!(s.max <= 3e-3, "{s:?}");
    assert!(s.converged >= 0.95, "{s:?}");
    assert!(s.steps_max.unwrap() <= 40, "{s:?}");
}

/// The same skill kept as its samples: the local models are fitted to the samples near the
/// posture (`SampleNet::local_fit`) instead of read from forward queries of the weights, and
/// the loop still reaches (the bounds are the weights' own, but for the median).
#[test]
fn a_skill_kept_as_samples_refines_to_a_millimetre() {
    let w = samples_world();
    assert!(w.skill.net.sample_store().is_some());
    let reaches: Vec<Reach> = targets(24, 7)
        .iter()
        .filter_map(|t| reach_in(w, t, 60, TOL, &RefineOptions::default()))
        .collect();
    let s = summarize(&reaches);
    eprintln!("samples: {s:?}");
    assert_eq!(reaches.len(), 24, "a peak for every target");
    assert!(s.p95 <= 1e-3, "{s:?}");
    assert!(s.max <= 3e-3, "{s:?}");
    assert!(s.converged >= 0.95, "{s:?}");
}

/// The paper's gradient query (Eq. 18) improves on the readout but does not reach the
/// millimetre: it is limited by the coarse joint grid (measured with 200 targets: median
/// 2.3 mm, p95 12 mm).
#[test]
fn eq18_loop_improves_on_the_readout() {
    let opts = RefineOptions {
        method: Method::Eq18,
        ..RefineOptions::default()
    };
    let s = run(24, 7, 60, TOL, &opts);
    eprintln!("Eq18: {s:?}");
    assert!(s.median <= 0.5 * s.start_median, "{s:?}");
    assert!(s.median <= 6e-3, "{s:?}");
}

#[test]
fn step_is_zero_at_the_target_and_points_downhill() {
    let w = world();
    for method in [Method::Jacobian, Method::Eq18] {
        let opts = RefineOptions {
            method,
            ..RefineOptions::default()
        };
        let mut rng = StdRng::seed_from_u64(3);
        let mut downhill = 0;
        let trials = 10;
        for _ in 0..trials {
            // A posture away from the limits, and a target 1 cm from its hand.
            let q: Vec<f64> = w
                .robot
                .limits()
                .iter()
                .map(|&(lo, hi)| {
                    let m = 0.2 * (hi - lo);
                    rng.random_range(lo + m..=hi - m)
                })
                .collect();
            let hand = w.robot.hand_position(&q).unwrap();
            let at = step(&w.skill, w.hand, &hand, &hand, &q, &opts).unwrap();
            assert!(
                at.iter().all(|v| v.abs() < 1e-9),
                "{method:?}: step at the target {at:?}"
            );
            let dir: [f64; 3] = [rng.random(), rng.random(), rng.random()];
            let n = dist(&dir, &[0.5; 3]);
            let target: Vec<f64> = (0..3)
                .map(|k| hand[k] + 0.01 * (dir[k] - 0.5) / n)
                .collect();
            let dq = step(&w.skill, w.hand, &target, &hand, &q, &opts).unwrap();
            let small: Vec<f64> = q.iter().zip(&dq).map(|(a, b)| a + 0.2 * b).collect();
            let after = dist(&w.robot.hand_position(&small).unwrap(), &target);
            if after < dist(&hand, &target) {
                downhill += 1;
            }
        }
        eprintln!("{method:?}: downhill {downhill}/{trials}");
        let need = if method == Method::Jacobian {
            trials
        } else {
            7
        };
        assert!(downhill >= need, "{method:?}: downhill {downhill}/{trials}");
    }
}

#[test]
fn bad_input_gives_typed_errors() {
    let w = world();
    let o = RefineOptions::default();
    let q = [-0.5, 1.0, 0.5, 1.0];
    let x = [-0.25, 0.2, 0.1];
    let motor = w.skill.field("joints").unwrap().0;
    let err = |r: Result<Vec<f64>, SkillError>| r.unwrap_err();
    assert!(matches!(
        err(step(&w.skill, w.hand, &x[..2], &x, &q, &o)),
        SkillError::RefineInput {
            argument: "target",
            ..
        }
    ));
    assert!(matches!(
        err(step(&w.skill, w.hand, &x, &[f64::NAN, 0.0, 0.0], &q, &o)),
        SkillError::RefineInput {
            argument: "observed",
            ..
        }
    ));
    assert!(matches!(
        err(step(&w.skill, w.hand, &x, &x, &q[..3], &o)),
        SkillError::RefineInput {
            argument: "posture",
            ..
        }
    ));
    assert!(matches!(
        err(step(
            &w.skill,
            w.hand,
            &x,
            &x,
            &[0.0, f64::INFINITY, 0.0, 0.0],
            &o
        )),
        SkillError::RefineInput {
            argument: "posture",
            ..
        }
    ));
    assert!(matches!(
        err(step(&w.skill, motor, &q, &q, &q, &o)),
        SkillError::TaskField { .. }
    ));
    assert!(matches!(
        err(step(&w.skill, 7, &x, &x, &q, &o)),
        SkillError::TaskField { index: 7, .. }
    ));
    let bad = RefineOptions {
        eps: f64::NAN,
        ..RefineOptions::default()
    };
    assert!(matches!(
        err(step(&w.skill, w.hand, &x, &x, &q, &bad)),
        SkillError::RefineOptions { .. }
    ));
}
