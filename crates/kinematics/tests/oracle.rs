//! The evaluation oracle (`best_margin`) against closed forms, brute force and random search.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use nalgebra::{Matrix3, Vector3};
use skillfield_kinematics::{OracleOptions, Robot, best_margin};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config/robots")
        .join(name)
}

/// SplitMix64: a small seeded generator (no `rand` dependency).
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// A uniformly random posture inside the limits.
    fn posture(&mut self, robot: &Robot) -> Vec<f64> {
        robot
            .limits()
            .iter()
            .map(|(lo, hi)| lo + (hi - lo) * self.uniform())
            .collect()
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (Vector3::from(a) - Vector3::from(b)).norm()
}

/// Signed limit margin: like `Robot::limit_margin` but negative outside the limits.
fn signed_margin(q: &[f64], limits: &[(f64, f64)]) -> f64 {
    q.iter()
        .zip(limits)
        .map(|(v, (lo, hi))| (v - lo).min(hi - v) / (hi - lo))
        .fold(f64::INFINITY, f64::min)
}

/// `a` plus a multiple of 2 pi, the one with the best signed margin in `[lo, hi]`.
fn wrap_into(a: f64, lo: f64, hi: f64) -> f64 {
    [a - 2.0 * PI, a, a + 2.0 * PI]
        .into_iter()
        .max_by(|x, y| {
            let m = |v: f64| (v - lo).min(hi - v);
            m(*x).total_cmp(&m(*y))
        })
        .unwrap()
}

/// Both inverse-kinematics branches of a planar 2-link arm with links `l1`, `l2` for the
/// point `(x, y)`: `(q1, q2)` with `q1` not yet wrapped; empty when out of reach.
fn two_link_ik(l1: f64, l2: f64, x: f64, y: f64) -> Vec<(f64, f64)> {
    let c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
    if !(-1.0..=1.0).contains(&c2) {
        return Vec::new();
    }
    let a = c2.acos();
    [a, -a]
        .into_iter()
        .map(|q2| {
            let q1 = y.atan2(x) - (l2 * q2.sin()).atan2(l1 + l2 * q2.cos());
            (q1, q2)
        })
        .collect()
}

#[test]
fn planar_2link_margin_is_the_better_closed_form_branch() {
    let arm = Robot::load(config("planar_2link.toml")).unwrap();
    let lim = arm.limits();
    let opts = OracleOptions::default();
    let mut rng = Rng(2);
    let (mut checked, mut unreachable, mut worst) = (0, 0, 0.0f64);
    for _ in 0..60 {
        // Points in a disc of radius 1.9 m: the annulus 0.2..1.8 m is the reach.
        let (r, a) = (1.9 * rng.uniform().sqrt(), 2.0 * PI * rng.uniform());
        let (x, y) = (r * a.cos(), r * a.sin());
        let best = two_link_ik(1.0, 0.8, x, y)
            .into_iter()
            .map(|(q1, q2)| {
                let q = [wrap_into(q1, lim[0].0, lim[0].1), q2];
                signed_margin(&q, &lim)
            })
            .fold(f64::NEG_INFINITY, f64::max);
        // Skip the edges: within 1 mm of the reach or within 0.1 % of a limit.
        if (r - 1.8).abs() < 1e-3 || (r - 0.2).abs() < 1e-3 || best.abs() < 1e-3 {
            continue;
        }
        let got = best_margin(&arm, [x, y, 0.0], &opts).unwrap();
        if best < 0.0 {
            assert!(
                got.is_none(),
                "({x}, {y}): no branch in limits, got {got:?}"
            );
            unreachable += 1;
            continue;
        }
        let got = got.unwrap_or_else(|| panic!("({x}, {y}) reachable with margin {best}"));
        assert!(got.hand_error < 1e-4, "{got:?}");
        assert!(
            dist(arm.hand_position(&got.q).unwrap(), [x, y, 0.0]) < 1e-4,
            "{got:?}"
        );
        assert_eq!(got.margin, arm.limit_margin(&got.q).unwrap());
        assert!(
            (got.margin - best).abs() < 1e-3,
            "({x}, {y}): oracle {} vs closed form {best}",
            got.margin
        );
        worst = worst.max((got.margin - best).abs());
        checked += 1;
    }
    eprintln!(
        "planar 2-link: {checked} reachable targets, largest |oracle - closed form| {worst:.2e}; \
         {unreachable} out of limits"
    );
    assert!(checked >= 20 && unreachable >= 5, "{checked} {unreachable}");
}

/// Brute force for the planar 3-link arm (links 0.5, 0.4, 0.3): a dense scan of the first
/// joint, the other two from the 2-link closed form (both branches).
fn three_link_brute_force(lim: &[(f64, f64)], x: f64, y: f64, samples: usize) -> f64 {
    let mut best = f64::NEG_INFINITY;
    for k in 0..=samples {
        let q1 = lim[0].0 + (lim[0].1 - lim[0].0) * k as f64 / samples as f64;
        // The wrist target in the frame of link 1.
        let (wx, wy) = (x - 0.5 * q1.cos(), y - 0.5 * q1.sin());
        let (s, c) = q1.sin_cos();
        let (u, v) = (c * wx + s * wy, -s * wx + c * wy);
        for (q2, q3) in two_link_ik(0.4, 0.3, u, v) {
            let q = [q1, wrap_into(q2, lim[1].0, lim[1].1), q3];
            best = best.max(signed_margin(&q, lim));
        }
    }
    best
}

#[test]
fn planar_3link_margin_matches_a_brute_force_scan_of_the_self_motion() {
    let arm = Robot::load(config("planar_3link.toml")).unwrap();
    let lim = arm.limits();
    let opts = OracleOptions::default();
    let mut rng = Rng(3);
    let mut worst = 0.0f64;
    for _ in 0..12 {
        let q = rng.posture(&arm);
        let p = arm.hand_position(&q).unwrap();
        let brute = three_link_brute_force(&lim, p[0], p[1], 400_000);
        let got = best_margin(&arm, p, &opts).unwrap().unwrap();
        assert!(got.hand_error < 1e-4, "{got:?}");
        assert!(dist(arm.hand_position(&got.q).unwrap(), p) < 1e-4);
        assert!(
            (got.margin - brute).abs() < 1e-3,
            "{p:?}: oracle {} vs brute force {brute}",
            got.margin
        );
        worst = worst.max((got.margin - brute).abs());
    }
    eprintln!("planar 3-link: largest |oracle - brute force| over 12 targets {worst:.2e}");
}

/// An independent local solver: damped least squares with a finite-difference Jacobian,
/// clamped into the limits. `Some(posture)` when it reaches the target within 1e-9 m.
fn local_dls(robot: &Robot, target: [f64; 3], mut q: Vec<f64>) -> Option<Vec<f64>> {
    let t = Vector3::from(target);
    for _ in 0..300 {
        let p = Vector3::from(robot.hand_position(&q).unwrap());
        let e = t - p;
        if e.norm() < 1e-9 {
            return Some(q);
        }
        let cols: Vec<Vector3<f64>> = (0..q.len())
            .map(|i| {
                let mut a = q.clone();
                a[i] += 1e-7;
                (Vector3::from(robot.hand_position(&a).unwrap()) - p) / 1e-7
            })
            .collect();
        let mut jjt = Matrix3::identity() * 1e-6;
        for c in &cols {
            jjt += c * c.transpose();
        }
        let y = jjt.try_inverse()? * e;
        for (v, c) in q.iter_mut().zip(&cols) {
            *v += c.dot(&y);
        }
        q = robot.clamp(&q);
    }
    None
}

fn icub() -> Robot {
    Robot::load(config("icub_right_arm.toml")).unwrap()
}

#[test]
fn icub_margin_beats_the_generating_posture_and_random_local_search() {
    let arm = icub();
    let opts = OracleOptions::default();
    let mut rng = Rng(11);
    let mut random_found = 0;
    for n in 0..10 {
        let q0 = rng.posture(&arm);
        let p = arm.hand_position(&q0).unwrap();
        let m0 = arm.limit_margin(&q0).unwrap();
        let got = best_margin(&arm, p, &opts).unwrap().unwrap();
        assert!(got.hand_error < 1e-4, "target {n}: {got:?}");
        assert!(dist(arm.hand_position(&got.q).unwrap(), p) < 1e-4);
        assert_eq!(got.margin, arm.limit_margin(&got.q).unwrap());
        assert!(
            got.margin >= m0 - 1e-6,
            "target {n}: oracle {} below the generating posture's {m0}",
            got.margin
        );
        let mut best_random = f64::NEG_INFINITY;
        for _ in 0..300 {
            if let Some(q) = local_dls(&arm, p, rng.posture(&arm)) {
                best_random = best_random.max(arm.limit_margin(&q).unwrap());
                random_found += 1;
            }
        }
        assert!(
            got.margin >= best_random - 1e-6,
            "target {n}: oracle {} below random local search's {best_random}",
            got.margin
        );
        eprintln!(
            "iCub target {n}: oracle {:.6}, generating posture {m0:.6}, best of random local \
             search {best_random:.6}, {}/{} starts reached",
            got.margin, got.starts_reached, got.starts
        );
    }
    assert!(
        random_found > 1000,
        "random local search found only {random_found}"
    );
}

/// Hand position and finite-difference Jacobian columns.
fn fd_jacobian(robot: &Robot, q: &[f64]) -> (Vector3<f64>, Vec<Vector3<f64>>) {
    let p = Vector3::from(robot.hand_position(q).unwrap());
    let cols = (0..q.len())
        .map(|i| {
            let mut a = q.to_vec();
            a[i] += 1e-7;
            (Vector3::from(robot.hand_position(&a).unwrap()) - p) / 1e-7
        })
        .collect();
    (p, cols)
}

/// Newton (minimum-norm steps, no limits) back onto the solution curve of `target`.
fn onto_curve(robot: &Robot, target: &Vector3<f64>, q: &mut [f64]) -> bool {
    for _ in 0..30 {
        let (p, cols) = fd_jacobian(robot, q);
        let e = target - p;
        if e.norm() < 1e-12 {
            return true;
        }
        let mut jjt = Matrix3::zeros();
        for c in &cols {
            jjt += c * c.transpose();
        }
        let Some(inv) = jjt.try_inverse() else {
            return false;
        };
        let y = inv * e;
        for (v, c) in q.iter_mut().zip(&cols) {
            *v += c.dot(&y);
        }
    }
    false
}

/// The unit tangent of the solution curve of a 4-joint arm: the null vector of the 3x4
/// Jacobian, by signed 3x3 minors (the generalised cross product).
fn curve_tangent(cols: &[Vector3<f64>]) -> [f64; 4] {
    let mut t = [0.0; 4];
    for (i, ti) in t.iter_mut().enumerate() {
        let m: Vec<Vector3<f64>> = (0..4).filter(|&k| k != i).map(|k| cols[k]).collect();
        let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
        *ti = sign * Matrix3::from_columns(&m).determinant();
    }
    let n = t.iter().map(|v| v * v).sum::<f64>().sqrt();
    t.map(|v| v / n)
}

/// Brute force for the iCub arm (4 joints, 3-D target: the reaching postures form curves):
/// from reaching postures found by random local search, trace every piece of the solution
/// curve inside the limits by continuation (steps of `h` rad along the tangent, Newton back
/// onto the curve), in both directions until it leaves the limits or closes; the best margin
/// seen on the way. Returns it and how many pieces were traced.
fn icub_trace_best(robot: &Robot, target: [f64; 3], rng: &mut Rng, h: f64) -> (f64, usize) {
    let lim = robot.limits();
    let t = Vector3::from(target);
    let mut traced: Vec<Vec<f64>> = Vec::new();
    let (mut best, mut pieces) = (f64::NEG_INFINITY, 0);
    for _ in 0..200 {
        let Some(seed) = local_dls(robot, target, rng.posture(robot)) else {
            continue;
        };
        let near = |q: &[f64]| {
            q.iter()
                .zip(&seed)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                < (5.0 * h).powi(2)
        };
        if traced.iter().any(|q| near(q)) {
            continue;
        }
        pieces += 1;
        for dir in [1.0, -1.0] {
            let mut q = seed.clone();
            let mut prev: Option<[f64; 4]> = None;
            for step in 0..200_000 {
                let m = signed_margin(&q, &lim);
                if m < 0.0 {
                    break;
                }
                best = best.max(m);
                traced.push(q.clone());
                if step > 10 && near(&q) {
                    break; // a closed curve, back at the seed
                }
                let (_, cols) = fd_jacobian(robot, &q);
                let mut tan = curve_tangent(&cols);
                let sign = match prev {
                    None => dir,
                    Some(p) => p.iter().zip(&tan).map(|(a, b)| a * b).sum::<f64>().signum(),
                };
                tan = tan.map(|v| v * sign);
                for (v, d) in q.iter_mut().zip(&tan) {
                    *v += h * d;
                }
                assert!(onto_curve(robot, &t, &mut q), "tracing lost the curve");
                prev = Some(tan);
            }
        }
    }
    (best, pieces)
}

#[test]
fn icub_margin_matches_tracing_the_solution_curves() {
    let arm = icub();
    let opts = OracleOptions::default();
    let mut rng = Rng(5);
    let mut worst = 0.0f64;
    for n in 0..6 {
        let p = arm.hand_position(&rng.posture(&arm)).unwrap();
        let got = best_margin(&arm, p, &opts).unwrap().unwrap();
        let (traced, pieces) = icub_trace_best(&arm, p, &mut rng, 2e-4);
        eprintln!(
            "iCub target {n}: oracle {:.6}, traced {traced:.6} ({pieces} curve pieces)",
            got.margin
        );
        assert!(
            got.margin >= traced - 1e-6,
            "target {n}: oracle {} below the traced curve's {traced}",
            got.margin
        );
        assert!(
            got.margin - traced < 1e-3,
            "target {n}: oracle {} far above the traced curve's {traced}",
            got.margin
        );
        worst = worst.max((got.margin - traced).abs());
    }
    eprintln!("iCub: largest |oracle - traced| over 6 targets {worst:.2e}");
}

#[test]
fn pruning_does_not_change_the_icub_margin() {
    let arm = icub();
    let pruned = OracleOptions::default();
    let full = OracleOptions {
        prune: false,
        ..OracleOptions::default()
    };
    let mut rng = Rng(7);
    for _ in 0..20 {
        let p = arm.hand_position(&rng.posture(&arm)).unwrap();
        let a = best_margin(&arm, p, &pruned).unwrap().unwrap();
        let b = best_margin(&arm, p, &full).unwrap().unwrap();
        assert!((a.margin - b.margin).abs() < 1e-5, "{p:?}: {a:?} vs {b:?}");
    }
}

#[test]
fn unreachable_targets_give_none() {
    let arm = icub();
    let opts = OracleOptions::default();
    let p = arm.hand_position(&[-0.8, 1.0, 0.5, 1.0]).unwrap();
    assert!(best_margin(&arm, p, &opts).unwrap().is_some());
    for far in [
        [p[0] + 2.0, p[1], p[2]],
        [2.0, 0.0, 0.0],
        [0.0, 0.0, -2.0],
        [f64::NAN, 0.0, 0.0],
    ] {
        assert!(best_margin(&arm, far, &opts).unwrap().is_none(), "{far:?}");
    }
    // The planar arm cannot leave its plane, nor reach its base.
    let planar = Robot::load(config("planar_2link.toml")).unwrap();
    assert!(
        best_margin(&planar, [1.0, 0.5, 0.0], &opts)
            .unwrap()
            .is_some()
    );
    assert!(
        best_margin(&planar, [1.0, 0.5, 0.01], &opts)
            .unwrap()
            .is_none()
    );
    assert!(
        best_margin(&planar, [0.05, 0.0, 0.0], &opts)
            .unwrap()
            .is_none()
    );
}

/// Over 100 random targets the oracle's mean margin is above the generating postures' (each
/// target's limit is at least its generating posture's margin, and on average clearly more:
/// the oracle searches the whole solution set). Its time per target is measured by
/// `cargo bench -p skillfield-kinematics --bench oracle`.
#[test]
fn icub_mean_best_margin_over_100_random_targets_beats_the_generating_postures() {
    let arm = icub();
    let opts = OracleOptions::default();
    let mut rng = Rng(100);
    let (mut sum, mut sum_gen) = (0.0, 0.0);
    for _ in 0..100 {
        let q0 = rng.posture(&arm);
        let p = arm.hand_position(&q0).unwrap();
        let m0 = arm.limit_margin(&q0).unwrap();
        let got = best_margin(&arm, p, &opts).unwrap().unwrap();
        assert!(got.margin >= m0 - 1e-6 && got.hand_error < 1e-4, "{got:?}");
        sum += got.margin;
        sum_gen += m0;
    }
    let (mean, mean_gen) = (sum / 100.0, sum_gen / 100.0);
    eprintln!(
        "iCub, 100 targets (seed 100): mean best margin {mean:.5}, generating postures {mean_gen:.5}"
    );
    // Measured: 0.180 against 0.093 (seed 100); a random posture is rarely the best of its
    // solution set.
    assert!(
        mean > 1.3 * mean_gen,
        "mean best margin {mean} is not clearly above the generating postures' {mean_gen}"
    );
}

/// One solve from a start: on the 7-joint Panda with a tool point, most random starts reach a
/// random reachable target inside the learned ranges, and every posture returned does reach it
/// and stays inside the box; a box or start of the wrong size is refused.
#[test]
fn reach_from_a_start_returns_only_reaching_postures_inside_the_box() {
    let robot = Robot::load(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/arms/panda7/robot.toml"),
    )
    .unwrap();
    let ranges = robot.ranges();
    let opts = OracleOptions::default();
    let mut rng = Rng(11);
    let (mut tried, mut reached) = (0, 0);
    for _ in 0..10 {
        let target = robot.hand_position(&rng.posture(&robot)).unwrap();
        for _ in 0..8 {
            tried += 1;
            let start = rng.posture(&robot);
            if let Some(q) =
                skillfield_kinematics::reach_from(&robot, target, &start, &ranges, &opts).unwrap()
            {
                reached += 1;
                assert!(dist(robot.hand_position(&q).unwrap(), target) <= opts.reach_tolerance);
                for (v, (lo, hi)) in q.iter().zip(&ranges) {
                    assert!(*v >= *lo && *v <= *hi, "{v} outside [{lo}, {hi}]");
                }
            }
        }
    }
    assert!(reached * 2 > tried, "{reached} of {tried} starts reached");
    assert!(
        skillfield_kinematics::reach_from(&robot, [0.3, 0.0, 0.5], &[0.0; 6], &ranges, &opts)
            .is_err()
    );
    assert!(
        skillfield_kinematics::reach_from(&robot, [0.3, 0.0, 0.5], &[0.0; 7], &ranges[..6], &opts)
            .is_err()
    );
}
