//! The reach network of an arm with every joint learned, stored as its samples
//! ([`SampleNet`]), offline: what its inverse answer holds of the solution manifold, how large
//! and how fast it is, and how good its local linear model is, on the arm's true kinematics.
//!
//! `cargo bench -p skillfield-tests --bench seven -- ROBOT [TARGETS] [HAND_MM] [FLOOR] [UNITS]`
//! babbles the robot file's learned ranges on a grid of `UNITS` (default 10) values per joint
//! (the motor field's unit centres), stores the samples with a hand field of `HAND_MM`
//! (default 100) mm spacing over the babbled workspace, and for `TARGETS` (default 30) random
//! reachable targets (hand positions of random postures inside the learned ranges, seed 1):
//! - the inverse answer at or above `FLOOR` (default 0.3): its units and query time;
//! - the manifold: the oracle's solutions from 32 random starts (damped least squares inside
//!   the learned ranges, [`reach_from`]), and the share of them within one grid step (in every
//!   joint) of an answered unit;
//! - the local fit at each solution: its slope against the true Jacobian (central
//!   differences), as the relative error of the matrix, and its time.
//!
//! - the selection: the answer alone superposed (Eq. 19, the default plateau) into the
//!   arbiter's field ([`SparseDnf`], the tuned preset, floor at the input threshold) from
//!   rest, stepped as the arbiter steps it: the steps to the first peak and to the arbiter's
//!   "formed" rule (the readout still within 0.01 grid steps for 20 steps, or 500 steps
//!   with a peak), the time per step, the units active then, and the hand error of the
//!   formed selection (the true kinematics at its readout). `SEVEN_TILT=S` tilts the input
//!   toward a random arm posture as the arbiter's `prefer_near = S` does, and
//!   `SEVEN_EDGE_FLOOR=F` sets the field's `edge_floor` (both default 0: off; the systems of
//!   6-7 joints use 0.1 and 0.001).
//!
//! Appends one row to `target/seven-bench.csv`.
#![allow(clippy::unwrap_used)] // a harness: a panic is a failed run
#![allow(clippy::too_many_lines)] // a harness reads as one scenario

use rand::{Rng, SeedableRng};
use skillfield_client::quantile;
use skillfield_dnf::{DnfParams, Plateau, SparseDnf, superpose_units, tilt_toward};
use skillfield_kinematics::{OracleOptions, Robot, reach_from};
use skillfield_launch::grid_posture;
use skillfield_population::{Activation, Dim, FieldSpec, SparseActivation};
use skillfield_sigmapi::{Given, SampleNet};
use std::io::Write;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    if args.is_empty() {
        eprintln!("usage: seven ROBOT [TARGETS] [HAND_MM] [FLOOR] [UNITS]");
        return;
    }
    let robot = Robot::load(&args[0]).unwrap();
    let targets: usize = args.get(1).map_or(30, |s| s.parse().unwrap());
    let hand_mm: f64 = args.get(2).map_or(100.0, |s| s.parse().unwrap());
    let floor: f32 = args.get(3).map_or(0.3, |s| s.parse().unwrap());
    let units: usize = args.get(4).map_or(10, |s| s.parse().unwrap());
    let ranges = robot.ranges();
    let dof = robot.dof();
    let motor = FieldSpec::new(
        "joints",
        robot
            .joint_names()
            .iter()
            .zip(&ranges)
            .map(|(n, &(lo, hi))| Dim::new(*n, lo, hi, units))
            .collect(),
        0.65,
        0.01,
    )
    .unwrap();

    // Babble the grid.
    let t0 = Instant::now();
    let total = units.pow(u32::try_from(dof).unwrap());
    let n = dof + 3;
    let mut flat = Vec::with_capacity(total * n);
    let mut q = vec![0.0; dof];
    for i in 0..total {
        grid_posture(&ranges, units as u64, i as u64, &mut q);
        flat.extend_from_slice(&q);
        flat.extend(robot.hand_position(&q).unwrap());
    }
    let babble_s = t0.elapsed().as_secs_f64();
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for s in flat.chunks_exact(n) {
        for k in 0..3 {
            lo[k] = lo[k].min(s[dof + k]);
            hi[k] = hi[k].max(s[dof + k]);
        }
    }
    let hand_dims: Vec<Dim> = ["x", "y", "z"]
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let pad = 0.03 * (hi[k] - lo[k]);
            let (a, b) = (lo[k] - pad, hi[k] + pad);
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let m = (((b - a) / (hand_mm / 1000.0)).round() as usize + 1).max(2);
            Dim::new(*name, a, b, m)
        })
        .collect();
    let hand = FieldSpec::new("hand", hand_dims, 0.65, 0.01).unwrap();
    let t1 = Instant::now();
    let mut net = SampleNet::new(vec![motor.clone(), hand.clone()]).unwrap();
    let rows: Vec<&[f64]> = flat.chunks_exact(n).collect();
    net.train(&rows).unwrap();
    let train_s = t1.elapsed().as_secs_f64();
    drop(rows);
    drop(flat);
    println!(
        "{}: {dof} joints, {total} grid samples ({babble_s:.1} s babble, {train_s:.1} s store), \
         hand field {:?} ({hand_mm} mm), store {:.0} MB, floor {floor}",
        robot.name(),
        hand.shape(),
        net.bytes() as f64 / 1e6
    );

    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let oracle = OracleOptions::default();
    let (mut q_ms, mut answer_units, mut cover, mut fit_err, mut fit_us) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut solutions, mut covered, mut empty) = (0usize, 0usize, 0usize);
    let (mut peak_steps, mut formed_steps, mut step_us, mut formed_active, mut formed_err) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for t in 0..targets {
        let q: Vec<f64> = ranges
            .iter()
            .map(|&(lo, hi)| rng.random_range(lo..=hi))
            .collect();
        let target = robot.hand_position(&q).unwrap();
        let g = hand.encode(&target).unwrap();
        let t2 = Instant::now();
        let answer = net.query_above(&[(1, Given::from(&g))], 0, floor).unwrap();
        q_ms.push(t2.elapsed().as_secs_f64() * 1e3);
        answer_units.push(answer.len() as f64);
        if answer.is_empty() {
            empty += 1;
        }
        let arm_at: Vec<f64> = ranges
            .iter()
            .map(|&(lo, hi)| rng.random_range(lo..=hi))
            .collect();
        if let Some(sel) = select(&motor, &answer, &arm_at) {
            peak_steps.push(sel.peak as f64);
            formed_steps.push(sel.formed as f64);
            step_us.push(sel.step_us);
            formed_active.push(sel.active as f64);
            let hand = robot.hand_position(&sel.posture).unwrap();
            formed_err.push(dist3(&hand, &target) * 1e3);
            println!(
                "  target {t:>3}: selection: a peak after {} steps, formed after {} ({} units \
                 active, {:.0} us per step), its hand {:.0} mm from the target",
                sel.peak,
                sel.formed,
                sel.active,
                sel.step_us,
                formed_err.last().unwrap()
            );
        }
        // The oracle's solutions from 32 random starts.
        let (mut found, mut near) = (0usize, 0usize);
        for _ in 0..32 {
            let start: Vec<f64> = ranges
                .iter()
                .map(|&(lo, hi)| rng.random_range(lo..=hi))
                .collect();
            let Some(sol) = reach_from(&robot, target, &start, &ranges, &oracle).unwrap() else {
                continue;
            };
            found += 1;
            if within_one_step(&motor, &sol, &answer) {
                near += 1;
            }
            // The local fit at the solution against the true Jacobian.
            let t3 = Instant::now();
            let fit = net.local_fit(0, &sol).unwrap();
            fit_us.push(t3.elapsed().as_secs_f64() * 1e6);
            if let Some(fit) = fit {
                let truth = jacobian(&robot, &sol);
                let (mut num, mut den) = (0.0, 0.0);
                for (a, b) in fit.slope.iter().zip(&truth) {
                    num += (a - b) * (a - b);
                    den += b * b;
                }
                fit_err.push((num / den).sqrt());
            }
        }
        solutions += found;
        covered += near;
        if found > 0 {
            #[allow(clippy::cast_precision_loss)]
            cover.push(near as f64 / found as f64);
        }
        println!(
            "  target {t:>3}: {:>7} units ({:.2} % of the field) in {:>7.1} ms; oracle {found:>2} \
             solutions, {near:>2} within a grid step of the answer",
            answer.len(),
            100.0 * answer.len() as f64 / motor.units() as f64,
            q_ms.last().unwrap()
        );
    }
    #[allow(clippy::cast_precision_loss)]
    let share = covered as f64 / solutions.max(1) as f64;
    let q = |v: &[f64], p: f64| quantile(v, p);
    println!(
        "answer units p50 / p95 / max: {:.0} / {:.0} / {:.0} ({empty} empty); as a message \
         {:.2} MB at p95 (8 B per unit)",
        q(&answer_units, 0.5),
        q(&answer_units, 0.95),
        answer_units.iter().copied().fold(0.0, f64::max),
        q(&answer_units, 0.95) * 8.0 / 1e6
    );
    println!(
        "query p50 / p95: {:.1} / {:.1} ms; solutions within a grid step of the answer: \
         {covered} of {solutions} ({:.1} %), per target p10 {:.2}",
        q(&q_ms, 0.5),
        q(&q_ms, 0.95),
        100.0 * share,
        q(&cover, 0.1)
    );
    println!(
        "local fit: slope error (relative, Frobenius) p50 / p95 {:.3} / {:.3}; time p50 {:.0} us",
        q(&fit_err, 0.5),
        q(&fit_err, 0.95),
        q(&fit_us, 0.5)
    );
    println!(
        "selection: steps to a peak p50 / p95 {:.0} / {:.0}, to formed p50 / p95 {:.0} / {:.0} \
         (at 1000 ticks/s: ms); per step p50 {:.0} us; active when formed p50 {:.0}; hand of \
         the formed selection p50 / p95 {:.0} / {:.0} mm from the target",
        q(&peak_steps, 0.5),
        q(&peak_steps, 0.95),
        q(&formed_steps, 0.5),
        q(&formed_steps, 0.95),
        q(&step_us, 0.5),
        q(&formed_active, 0.5),
        q(&formed_err, 0.5),
        q(&formed_err, 0.95)
    );
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/seven-bench.csv");
    let new = !path.exists();
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .unwrap();
    if new {
        writeln!(
            f,
            "robot,dof,units,hand_mm,floor,samples,store_mb,babble_s,store_s,targets,answer_p50,answer_p95,query_ms_p50,query_ms_p95,solutions,covered,fit_err_p50,fit_us_p50,formed_steps_p50,formed_steps_p95,step_us_p50,formed_err_mm_p50"
        )
        .unwrap();
    }
    writeln!(
        f,
        "{},{dof},{units},{hand_mm},{floor},{total},{:.1},{babble_s:.2},{train_s:.2},{targets},{:.0},{:.0},{:.2},{:.2},{solutions},{covered},{:.4},{:.1},{:.0},{:.0},{:.0},{:.1}",
        robot.name(),
        net.bytes() as f64 / 1e6,
        q(&answer_units, 0.5),
        q(&answer_units, 0.95),
        q(&q_ms, 0.5),
        q(&q_ms, 0.95),
        q(&fit_err, 0.5),
        q(&fit_us, 0.5),
        q(&formed_steps, 0.5),
        q(&formed_steps, 0.95),
        q(&step_us, 0.5),
        q(&formed_err, 0.5)
    )
    .unwrap();
}

/// What one selection from rest came to (see the module doc).
struct Selection {
    peak: usize,
    formed: usize,
    step_us: f64,
    active: usize,
    posture: Vec<f64>,
}

/// The arbiter's rule for a formed peak (services/arbiter: `Forming`).
const STILL_STEP: f64 = 0.01;
const STILL_STEPS: usize = 20;
const MAX_FORMING: usize = 500;

/// Selects on `answer` alone as the arbiter does from rest; `None` if no peak forms in 3000
/// steps.
fn select(motor: &FieldSpec, answer: &SparseActivation, start: &[f64]) -> Option<Selection> {
    let params = DnfParams::selective();
    let units: Vec<(u32, f32)> = answer.iter().collect();
    let mut input = Vec::new();
    superpose_units(&[(1.0, &units[..])], &Plateau::default(), &mut input).unwrap();
    let tilt: f32 = std::env::var("SEVEN_TILT").map_or(0.0, |v| v.parse().unwrap());
    tilt_toward(
        &mut input,
        &motor.shape(),
        &motor.value_to_grid(start),
        tilt,
    );
    let edge_floor: f32 = std::env::var("SEVEN_EDGE_FLOOR").map_or(0.0, |v| v.parse().unwrap());
    let mut f = SparseDnf::new(&motor.shape(), params, params.input_threshold())
        .unwrap()
        .with_edge_floor(edge_floor)
        .unwrap();
    f.set_input(input).unwrap();
    let (mut peak, mut last, mut still, mut with_peak) = (None, None::<Vec<f64>>, 0, 0);
    let t = Instant::now();
    for n in 1..=3000 {
        f.step();
        let Some(r) = f.readout_grid() else {
            (last, still, with_peak) = (None, 0, 0);
            continue;
        };
        peak.get_or_insert(n);
        with_peak += 1;
        let put = last
            .as_ref()
            .is_some_and(|l| l.iter().zip(&r).all(|(a, b)| (a - b).abs() <= STILL_STEP));
        still = if put { still + 1 } else { 0 };
        if still >= STILL_STEPS || with_peak >= MAX_FORMING {
            #[allow(clippy::cast_precision_loss)]
            return Some(Selection {
                peak: peak.unwrap(),
                formed: n,
                step_us: t.elapsed().as_secs_f64() * 1e6 / n as f64,
                active: f.active_len(),
                posture: motor.grid_to_value(&r),
            });
        }
        last = Some(r);
    }
    None
}

fn dist3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// Whether some unit of `answer` is within one grid step of posture `q` in every joint.
fn within_one_step(motor: &FieldSpec, q: &[f64], answer: &SparseActivation) -> bool {
    motor
        .units_near(q, 1.0)
        .iter()
        .any(|&u| answer.get(u) > 0.0)
}

/// The true hand Jacobian (central differences), row-major 3 x dof (an evaluation).
fn jacobian(robot: &Robot, q: &[f64]) -> Vec<f64> {
    let n = q.len();
    let mut j = vec![0.0; 3 * n];
    let h = 1e-6;
    for i in 0..n {
        let (mut a, mut b) = (q.to_vec(), q.to_vec());
        a[i] += h;
        b[i] -= h;
        let (pa, pb) = (
            robot.hand_position(&a).unwrap(),
            robot.hand_position(&b).unwrap(),
        );
        for k in 0..3 {
            j[k * n + i] = (pa[k] - pb[k]) / (2.0 * h);
        }
    }
    j
}
