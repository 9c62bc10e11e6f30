//! Exp. 2 at the selection (Eq. 19 superposition and the DNF, Eq. 12-14), in-process and
//! deterministic: with the joint-limit skill the field selects postures further from the joint
//! limits than with the kinematics skill alone, and still on the reach manifold; and the
//! refinement's local model matches the true Jacobian. The skills are
//! trained from the repository's specs on the 10-per-joint grid, with the priorities, plateau,
//! DNF and quality task of `config/systems/icub_exp2.toml`; the grid comes from
//! `skillfield babble`. (The test plays the simulator where it checks the selected postures:
//! it evaluates the robot's kinematics.)
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // test helpers may unwrap: a panic is a test failure

use skillfield_dnf::{Dnf, SparseDnf, superpose, superpose_units};
use skillfield_kinematics::Robot;
use skillfield_skill::refine::{RefineOptions, local_model};
use skillfield_skill::{Dataset, SkillSpec, train};
use skillfield_system::System;
use skillfield_tests::{TempDir, expect_success, repo, skillfield};
use std::time::Duration;

/// The robot and its 10-per-joint grid (joints, hand, quality) from `skillfield babble`.
fn grid_data() -> (Robot, Dataset) {
    let robot_file = repo("config/robots/icub_right_arm.toml");
    let dir = TempDir::new("exp2-grid");
    let csv = dir.join("grid.csv");
    expect_success(
        skillfield()
            .args(["babble", "--robot"])
            .arg(&robot_file)
            .args(["--grid", "10", "--out"])
            .arg(&csv),
        Duration::from_secs(120),
    );
    (
        Robot::load(&robot_file).unwrap(),
        Dataset::read_csv(&csv).unwrap(),
    )
}

/// Posture `k` of a fixed low-discrepancy set spread over the joint space (5 % from the limits).
fn spread(k: usize, limits: &[(f64, f64)]) -> Vec<f64> {
    (0..4)
        .map(|d| {
            let f = ((k as f64 + 0.5) * [0.618_034, 0.754_878, 0.569_840, 0.832_462][d]).fract();
            let (lo, hi) = limits[d];
            lo + (hi - lo) * (0.05 + 0.9 * f)
        })
        .collect()
}

#[test]
fn the_joint_limit_skill_moves_the_selection_away_from_the_limits() {
    let (robot, data) = grid_data();
    let limits = robot.limits();
    let sys = System::load(&repo("config/systems/icub_exp2.toml")).unwrap();
    let skill = |name: &str| {
        let e = sys.skills.iter().find(|e| e.name == name).unwrap();
        let path = e.spec.clone().unwrap();
        let (spec, text) = SkillSpec::load(&path).unwrap();
        let (s, _) = train(&spec, &text, "spec", &data, &|_, _| ()).unwrap();
        (s, e.priority, e.targets())
    };
    let (kin, a_reach, _) = skill("reach");
    let (lim, a_lim, tasks) = skill("limits");
    let quality = &tasks[0];
    let rl = lim.query_targets(&[quality.as_given()], "joints").unwrap();
    let joints = kin.motor().clone();
    // Targets: the hands of postures spread over the joint space (a fixed low-discrepancy set).
    let (mut without, mut with) = (Vec::new(), Vec::new());
    // The arbiter's sparse superposition and field against the dense ones on the same
    // trained responses: the largest readout distance (grid steps).
    let mut sparse_worst = 0.0f64;
    let units_of = |r: &[f32]| -> Vec<(u32, f32)> {
        r.iter()
            .enumerate()
            .filter(|(_, v)| **v > 0.0)
            .map(|(i, &v)| (i as u32, v))
            .collect()
    };
    for k in 0..16 {
        let hand = robot.hand_position(&spread(k, &limits)).unwrap();
        let rk = kin.query(&[("hand", hand.as_slice())], "joints").unwrap();
        for (responses, out) in [
            (vec![(a_reach, rk.as_slice())], &mut without),
            (
                vec![(a_reach, rk.as_slice()), (a_lim, rl.as_slice())],
                &mut with,
            ),
        ] {
            let mut input = vec![0f32; joints.units()];
            superpose(&responses, &sys.plateau, &mut input).unwrap();
            let mut dnf = Dnf::new(&joints.shape(), sys.dnf).unwrap();
            dnf.run_until_settled(&input, 3000, 1e-5).unwrap();
            let grid = dnf.readout_grid().expect("a peak");
            let sel = joints.grid_to_value(&grid);
            // Sparse: the responses' units, superposed (bit for bit the dense input), and the
            // field on the input's support (the arbiter's default floor).
            let units: Vec<Vec<(u32, f32)>> = responses.iter().map(|(_, r)| units_of(r)).collect();
            let sparse_in: Vec<(f32, &[(u32, f32)])> = responses
                .iter()
                .zip(&units)
                .map(|((a, _), u)| (*a, u.as_slice()))
                .collect();
            let mut sparse_input = Vec::new();
            superpose_units(&sparse_in, &sys.plateau, &mut sparse_input).unwrap();
            assert_eq!(
                sparse_input,
                units_of(&input),
                "target {k}: the superposition"
            );
            let mut field =
                SparseDnf::new(&joints.shape(), sys.dnf, sys.dnf.input_threshold()).unwrap();
            field.set_input(sparse_input).unwrap();
            field.run_until_settled(3000, 1e-5);
            let sparse_grid = field.readout_grid().expect("a sparse peak");
            let d = grid
                .iter()
                .zip(&sparse_grid)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(
                d <= 0.1,
                "target {k}: dense {grid:?}, sparse {sparse_grid:?}"
            );
            sparse_worst = sparse_worst.max(d);
            let reached = robot.hand_position(&sel).unwrap();
            let err = (0..3)
                .map(|i| (reached[i] - hand[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            out.push((robot.limit_margin(&sel).unwrap(), err));
        }
    }
    let mean =
        |v: &[(f64, f64)], f: fn(&(f64, f64)) -> f64| v.iter().map(f).sum::<f64>() / v.len() as f64;
    let (m0, m1) = (mean(&without, |x| x.0), mean(&with, |x| x.0));
    let (e0, e1) = (mean(&without, |x| x.1), mean(&with, |x| x.1));
    eprintln!("selection margin {m0:.3} -> {m1:.3}, hand error {e0:.4} -> {e1:.4} m");
    eprintln!("sparse field: readouts within {sparse_worst:.2e} grid steps of the dense field");
    assert!(m1 > 1.3 * m0, "margin {m0:.3} -> {m1:.3}");
    // Still on the reach manifold (as coarsely as the 10-unit grid resolves it).
    assert!(
        e1 < 0.04 && e1 < 2.0 * e0 + 0.01,
        "hand error {e0:.4} -> {e1:.4} m"
    );
}

/// The kinematics skill's local model (the finite-difference Jacobian of its network's forward
/// readout, `skillfield_skill::refine`) against the true Jacobian, both in grid coordinates,
/// over spread postures: the refinement's long walks in Exp. 2 are not a wrong model.
#[test]
fn the_local_model_matches_the_true_jacobian() {
    let (robot, data) = grid_data();
    let limits = robot.limits();
    let (spec, text) = SkillSpec::load(&repo("config/skills/icub_kinematics.toml")).unwrap();
    let (kin, _) = train(&spec, &text, "spec", &data, &|_, _| ()).unwrap();
    let kin = kin.with_transpose().unwrap();
    let (hand_index, hand) = kin.field("hand").unwrap();
    let hand = hand.clone();
    let motor = kin.motor().clone();
    let (mut cos, mut ratio) = (Vec::new(), Vec::new());
    for k in 0..200 {
        let q = spread(k, &limits);
        let x = robot.hand_position(&q).unwrap();
        let model = local_model(&kin, hand_index, &x, &x, &q, &RefineOptions::default()).unwrap();
        let mut truth = [0.0; 12];
        for i in 0..4 {
            let h = 1e-6;
            let mut qp = q.clone();
            qp[i] += h;
            let xp = robot.hand_position(&qp).unwrap();
            for r in 0..3 {
                truth[r * 4 + i] =
                    (xp[r] - x[r]) / h * motor.dims()[i].spacing() / hand.dims()[r].spacing();
            }
        }
        let dot: f64 = truth.iter().zip(&model.jacobian).map(|(a, b)| a * b).sum();
        let (nt, nm) = (
            truth.iter().map(|a| a * a).sum::<f64>().sqrt(),
            model.jacobian.iter().map(|a| a * a).sum::<f64>().sqrt(),
        );
        cos.push(dot / (nt * nm));
        ratio.push(nm / nt);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let worst = cos.iter().copied().fold(1.0, f64::min);
    eprintln!(
        "model vs true Jacobian: cosine mean {:.3} (worst {worst:.3}), norm ratio mean {:.3}",
        mean(&cos),
        mean(&ratio)
    );
    assert!(
        mean(&cos) > 0.98 && worst > 0.9,
        "cosine {:.3}, worst {worst:.3}",
        mean(&cos)
    );
    assert!(
        (0.75..1.1).contains(&mean(&ratio)),
        "norm ratio {:.3}",
        mean(&ratio)
    );
}
