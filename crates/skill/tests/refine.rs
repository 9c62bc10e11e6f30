//! The refinement step (Eq. 15-18) on the paper's Exp. 1 network, in a closed loop where the
//! test plays the simulator (true forward kinematics of the iCub's right arm).
//!
//! Measurement harness (both methods, several option values):
//! `cargo test --release -p skillfield-skill --test refine -- --ignored --nocapture`
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use rand::{Rng, SeedableRng, rngs::StdRng};
use skillfield_dnf::{Dnf, DnfParams, Plateau, superpose};
use skillfield_kinematics::Robot;
use skillfield_skill::refine::{Method, RefineOptions, step};
use skillfield_skill::{Dataset, Skill, SkillError, SkillSpec, train};
use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Instant;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

struct World {
    robot: Robot,
    skill: Skill,
    hand: usize,
}

/// The iCub arm, and the Exp. 1 skill trained on the 10-per-joint babbling grid (limits
/// included), with the transposed copy for fast forward queries. Trained once per binary.
fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| {
        let robot = Robot::load(root().join("config/robots/icub_right_arm.toml")).unwrap();
        let mut data = Dataset::new(
            [
                "shoulder_pitch",
                "shoulder_roll",
                "shoulder_yaw",
                "elbow",
                "x",
                "y",
                "z",
                "quality",
            ]
            .map(String::from)
            .to_vec(),
            "grid babbling",
        );
        let lim = robot.limits();
        for i in 0..10_000usize {
            let idx = [i / 1000, (i / 100) % 10, (i / 10) % 10, i % 10];
            let q: Vec<f64> = idx
                .iter()
                .zip(&lim)
                .map(|(&k, &(lo, hi))| lo + (hi - lo) * k as f64 / 9.0)
                .collect();
            let p = robot.hand_position(&q).unwrap();
            let quality = robot.quality(&q).unwrap();
            data.push_row(&[q[0], q[1], q[2], q[3], p[0], p[1], p[2], quality]);
        }
        let file = root().join("config/skills/icub_kinematics.toml");
        let (spec, text) = SkillSpec::load(&file).unwrap();
        let (skill, _) = train(&spec, &text, "icub_kinematics.toml", &data, &|_, _| {}).unwrap();
        let skill = skill.with_transpose().unwrap();
        let hand = skill.field("hand").unwrap().0;
        World { robot, skill, hand }
    })
}

/// Seeded reachable targets: hand positions of random postures inside the limits.
fn targets(n: usize, seed: u64) -> Vec<[f64; 3]> {
    let w = world();
    let mut rng = StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let q: Vec<f64> = w
                .robot
                .limits()
                .iter()
                .map(|&(lo, hi)| rng.random_range(lo..=hi))
                .collect();
            w.robot.hand_position(&q).unwrap()
        })
        .collect()
}

/// The DNF-selected posture for a hand target: inverse query (Eq. 11), plateau (Eq. 19,
/// priority 1), selective DNF (Eq. 12-14), readout (Eq. 17). `None` if no peak forms.
fn dnf_start(target: &[f64; 3]) -> Option<Vec<f64>> {
    let w = world();
    let joints = w.skill.motor();
    let resp = w.skill.query(&[("hand", &target[..])], "joints").unwrap();
    let mut input = vec![0.0; resp.len()];
    superpose(&[(1.0, &resp)], &Plateau::default(), &mut input).unwrap();
    let mut dnf = Dnf::new(&joints.shape(), DnfParams::selective()).unwrap();
    dnf.run_until_settled(&input, 2000, 1e-5).unwrap();
    Some(joints.grid_to_value(&dnf.readout_grid()?))
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// One closed-loop reach.
struct Reach {
    /// Hand error at the DNF readout (m).
    start: f64,
    /// Hand error after the last step (m).
    last: f64,
    /// First step after which the error was <= `tol` (None: never).
    converged_at: Option<usize>,
}

/// Plays the simulator: observe the true hand, step, clamp into the limits; `steps` times.
fn reach(target: &[f64; 3], steps: usize, tol: f64, opts: &RefineOptions) -> Option<Reach> {
    let w = world();
    let mut q = dnf_start(target)?;
    let start = dist(&w.robot.hand_position(&q).unwrap(), target);
    let mut converged_at = (start <= tol).then_some(0);
    let mut last = start;
    for k in 1..=steps {
        let hand = w.robot.hand_position(&q).unwrap();
        let dq = step(&w.skill, w.hand, target, &hand, &q, opts).unwrap();
        let next: Vec<f64> = q.iter().zip(&dq).map(|(a, b)| a + b).collect();
        q = w.robot.clamp(&next);
        last = dist(&w.robot.hand_position(&q).unwrap(), target);
        if converged_at.is_none() && last <= tol {
            converged_at = Some(k);
        }
    }
    Some(Reach {
        start,
        last,
        converged_at,
    })
}

/// Distribution of a batch of reaches.
#[derive(Debug)]
struct Summary {
    start_median: f64,
    median: f64,
    p95: f64,
    max: f64,
    converged: f64,
    steps_median: Option<usize>,
    steps_max: Option<usize>,
    no_peak: usize,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    // Nearest rank.
    let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[k - 1]
}

fn summarize(reaches: &[Reach]) -> Summary {
    let mut last: Vec<f64> = reaches.iter().map(|r| r.last).collect();
    last.sort_by(f64::total_cmp);
    let mut start: Vec<f64> = reaches.iter().map(|r| r.start).collect();
    start.sort_by(f64::total_cmp);
    let mut steps: Vec<usize> = reaches.iter().filter_map(|r| r.converged_at).collect();
    steps.sort_unstable();
    Summary {
        start_median: quantile(&start, 0.5),
        median: quantile(&last, 0.5),
        p95: quantile(&last, 0.95),
        max: *last.last().unwrap(),
        converged: steps.len() as f64 / reaches.len() as f64,
        steps_median: (!steps.is_empty()).then(|| steps[(steps.len() - 1) / 2]),
        steps_max: steps.last().copied(),
        no_peak: 0,
    }
}

/// Reaches `n` seeded targets; targets for which the DNF forms no peak (the field rests:
/// no command) are counted in `no_peak` and left out of the distribution.
fn run(n: usize, seed: u64, steps: usize, tol: f64, opts: &RefineOptions) -> Summary {
    let ts = targets(n, seed);
    let reaches: Vec<Reach> = ts
        .iter()
        .filter_map(|t| reach(t, steps, tol, opts))
        .collect();
    let mut s = summarize(&reaches);
    s.no_peak = n - reaches.len();
    s
}

const TOL: f64 = 1e-3;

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

/// Prints the reach-error distribution of both methods for several option values, and the
/// time per step.
#[test]
#[ignore = "measurement harness: run with --ignored --nocapture"]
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
#[test]
#[ignore = "diagnostics: run with --ignored --nocapture"]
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
