//! The refinement's measurement harness: the reach-error distribution of both methods
//! (Eq. 18's gradient query and the Jacobian loop) for several option values, and the time per
//! step, on the paper's Exp. 1 network in a closed loop where the harness plays the simulator.
//!
//! `cargo bench -p skillfield-skill --bench refine` (environment: see `measure`);
//! `... -- diagnose` lists the reaches of the closed-loop test that end more than 0.01 mm off.
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // a harness: a panic is a failed run

#[path = "../tests/common/refine_loop.rs"]
mod refine_loop;

use refine_loop::*;
use skillfield_skill::refine::{Method, RefineOptions, step};
use std::time::Instant;

fn main() {
    if std::env::args().any(|a| a == "diagnose") {
        diagnose();
    } else {
        measure();
    }
}

/// Prints the reach-error distribution of both methods for several option values, and the
/// time per step.
fn measure() {
    let env = |k: &str, d: u64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let n = env("REFINE_N", 40) as usize;
    let seed = env("REFINE_SEED", 11);
    let steps = env("REFINE_STEPS", 100) as usize;
    let base = RefineOptions::default();
    let mut variants: Vec<(String, RefineOptions)> = vec![("default".into(), base.clone())];
    if std::env::var_os("REFINE_SWEEP").is_some() {
        for eps in [0.5, 0.75, 1.0] {
            for jacobian_gain in [0.5, 0.7, 1.0] {
                for max_step in [0.3, 0.5] {
                    variants.push((
                        format!("e{eps} g{jacobian_gain} m{max_step}"),
                        RefineOptions {
                            eps,
                            jacobian_gain,
                            max_step,
                            ..base.clone()
                        },
                    ));
                }
            }
        }
    } else {
        for eps in [0.1, 0.25, 0.5, 1.0] {
            variants.push((
                format!("eps {eps}"),
                RefineOptions {
                    eps,
                    ..base.clone()
                },
            ));
        }
        for jacobian_gain in [0.5, 1.0] {
            variants.push((
                format!("jac gain {jacobian_gain}"),
                RefineOptions {
                    jacobian_gain,
                    ..base.clone()
                },
            ));
        }
        for max_step in [0.1, 1.0] {
            variants.push((
                format!("max_step {max_step}"),
                RefineOptions {
                    max_step,
                    ..base.clone()
                },
            ));
        }
        for lambda in [0.0, 0.5] {
            variants.push((
                format!("lambda {lambda}"),
                RefineOptions {
                    lambda,
                    ..base.clone()
                },
            ));
        }
        variants.push((
            "no limits".into(),
            RefineOptions {
                respect_limits: false,
                ..base.clone()
            },
        ));
        for eq18_gain in [1.0, 3.0, 10.0, 30.0] {
            variants.push((
                format!("eq18 gain {eq18_gain}"),
                RefineOptions {
                    method: Method::Eq18,
                    eq18_gain,
                    ..base.clone()
                },
            ));
        }
    }
    world();
    println!(
        "{n} targets (seed {seed}), {steps} steps, converged = error <= {} mm",
        TOL * 1e3
    );
    println!(
        "{:<18} {:>8} {:>8} {:>8} {:>8} {:>6} {:>6} {:>6} {:>8} {:>7}",
        "variant",
        "start mm",
        "med mm",
        "p95 mm",
        "max mm",
        "conv%",
        "st med",
        "st max",
        "us/step",
        "no peak"
    );
    for (name, o) in &variants {
        let t = Instant::now();
        let s = run(n, seed, steps, TOL, o);
        let us = t.elapsed().as_secs_f64() * 1e6 / (n * steps) as f64;
        println!(
            "{:<18} {:>8.2} {:>8.3} {:>8.3} {:>8.3} {:>6.0} {:>6} {:>6} {:>8.0} {:>7}",
            name,
            s.start_median * 1e3,
            s.median * 1e3,
            s.p95 * 1e3,
            s.max * 1e3,
            s.converged * 100.0,
            s.steps_median.map_or("-".into(), |v| v.to_string()),
            s.steps_max.map_or("-".into(), |v| v.to_string()),
            us,
            s.no_peak,
        );
    }
    // Time of the step alone (no DNF, no kinematics).
    let w = world();
    let q = [-0.5, 1.0, 0.5, 1.0];
    let hand = w.robot.hand_position(&q).unwrap();
    let target = [hand[0] + 0.01, hand[1], hand[2]];
    for method in [Method::Jacobian, Method::Eq18] {
        let o = RefineOptions {
            method,
            ..base.clone()
        };
        let reps = 200;
        let t = Instant::now();
        for _ in 0..reps {
            std::hint::black_box(step(&w.skill, w.hand, &target, &hand, &q, &o).unwrap());
        }
        println!(
            "{method:?}: {:.0} us per step",
            t.elapsed().as_secs_f64() * 1e6 / reps as f64
        );
    }
}

/// Lists the reaches (default options, the targets of the closed-loop test) that end more
/// than 0.01 mm from the target, with the final posture relative to the joint ranges.
fn diagnose() {
    let w = world();
    let o = RefineOptions::default();
    let lim = w.robot.limits();
    for (i, t) in targets(24, 7).iter().enumerate() {
        let mut q = dnf_start(t).unwrap();
        let mut errs = Vec::new();
        for _ in 0..60 {
            let hand = w.robot.hand_position(&q).unwrap();
            errs.push(dist(&hand, t));
            let dq = step(&w.skill, w.hand, t, &hand, &q, &o).unwrap();
            let next: Vec<f64> = q.iter().zip(&dq).map(|(a, b)| a + b).collect();
            q = w.robot.clamp(&next);
        }
        let e = dist(&w.robot.hand_position(&q).unwrap(), t);
        if e > 1e-5 {
            let rel: Vec<String> = q
                .iter()
                .zip(&lim)
                .map(|(v, (lo, hi))| format!("{:.3}", (v - lo) / (hi - lo)))
                .collect();
            println!(
                "target {i} {t:?}: final {:.4} mm, q rel {rel:?}, errs {:?}",
                e * 1e3,
                errs.iter()
                    .step_by(6)
                    .map(|e| (e * 1e4).round() / 10.0)
                    .collect::<Vec<_>>()
            );
        }
    }
}
