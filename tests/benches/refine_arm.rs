//! The refinement alone on any arm, offline: the reach skill of a robot file trained on its
//! babbling grid (as `launch` babbles and trains it), and the targets and DNF-selected starts
//! of a `reach` results CSV, refined in a closed loop where the harness plays the
//! simulator (true forward kinematics, clamped to the learned ranges). It separates what the
//! local models and the step do from the processes' timing.
//!
//! `cargo bench -p skillfield-tests --bench refine_arm -- ROBOT SPEC RESULTS.csv [STEPS]`
//! prints, per target, the error at the start and after `STEPS` steps (default 400), and a
//! summary. With `REFINE_FROM_DNF=1` each start is the settled selection of the sparse DNF
//! computed here instead of the logged one. With `REFINE_RESELECT=K` a reach that ends more
//! than 5 mm off is tried again up to K times from another selection of the field, its input
//! cleared within `REFINE_AVOID_RADIUS` grid steps (default 1.5) of the selections and ends
//! tried (the offline counterpart of the arbiter's re-selection on a stall, `stall.rs` of the
//! arbiter, which also re-selects on an oscillation without progress).
#![allow(clippy::unwrap_used)] // a harness: a panic is a failed run
#![allow(clippy::too_many_lines)] // a harness reads as one scenario

use skillfield_client::{quantile, read_csv};
use skillfield_dnf::{DnfParams, Plateau, SparseDnf, superpose};
use skillfield_kinematics::Robot;
use skillfield_launch::{babble_dataset, no_progress};
use skillfield_skill::refine::{RefineOptions, step};
use skillfield_skill::{SkillSpec, train};
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    if args.len() < 3 {
        eprintln!("usage: refine_arm ROBOT SPEC RESULTS.csv [STEPS]");
        return;
    }
    let robot = Robot::load(&args[0]).unwrap();
    let steps: usize = args.get(3).map_or(400, |s| s.parse().unwrap());
    let from_dnf = std::env::var_os("REFINE_FROM_DNF").is_some();
    let env_f = |k: &str, d: f64| std::env::var(k).ok().map_or(d, |v| v.parse().unwrap());
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let reselect = env_f("REFINE_RESELECT", 0.0) as usize;
    let avoid_radius = env_f("REFINE_AVOID_RADIUS", 1.5);
    let ranges = robot.ranges();
    let (skill, hand) = train_reach(&robot, &args[1]);

    let opts = RefineOptions::default();
    let mut finals = Vec::new();
    for row in read_csv(Path::new(&args[2])).unwrap() {
        let target = row.target;
        let logged = row.selected.clone();
        let mut q = if from_dnf {
            let Some(q) = dnf_select(&skill, &target, &[], 0.0) else {
                println!("no peak");
                continue;
            };
            q
        } else {
            logged
        };
        if q.iter().any(|v: &f64| !v.is_finite()) {
            continue;
        }
        let err = |q: &[f64]| {
            let p = robot.hand_position(q).unwrap();
            p.iter()
                .zip(&target)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let start = err(&q);
        let refine = |q: &mut Vec<f64>| {
            let mut at = None;
            for k in 0..steps {
                let p = robot.hand_position(q).unwrap();
                let observed: Vec<f64> = p
                    .iter()
                    .zip(skill.net.fields()[hand].dims())
                    .map(|(v, d)| v.clamp(d.lo, d.hi))
                    .collect();
                let dq = step(&skill, hand, &target, &observed, q, &opts).unwrap();
                for ((v, d), (lo, hi)) in q.iter_mut().zip(&dq).zip(&ranges) {
                    *v = (*v + d).clamp(*lo, *hi);
                }
                if at.is_none() && err(q) <= 1e-3 {
                    at = Some(k + 1);
                }
            }
            at
        };
        let selected = skill.motor().value_to_grid(&q);
        let mut at = refine(&mut q);
        let mut last = err(&q);
        // Re-selection: a reach that stalls short of the target asks the field for another
        // of its solutions, the input cleared around the selections tried.
        let mut avoid = vec![selected, skill.motor().value_to_grid(&q)];
        let mut tries = 0;
        while last > 5e-3 && tries < reselect {
            tries += 1;
            let Some(mut q2) = dnf_select(&skill, &target, &avoid, avoid_radius) else {
                break;
            };
            avoid.push(skill.motor().value_to_grid(&q2));
            let at2 = refine(&mut q2);
            avoid.push(skill.motor().value_to_grid(&q2));
            let e2 = err(&q2);
            if e2 < last {
                (q, last, at) = (q2, e2, at2);
            }
        }
        println!(
            "{:>8} start {:7.1} mm  end {:7.2} mm  1mm at {:>5}  reselections {tries}  q {:?}",
            row.status.as_str(),
            start * 1e3,
            last * 1e3,
            at.map_or("-".into(), |k| k.to_string()),
            q.iter()
                .map(|v| (v * 100.0).round() / 100.0)
                .collect::<Vec<_>>()
        );
        finals.push(last);
    }
    let within = finals.iter().filter(|e| **e <= 5e-3).count();
    println!(
        "{} targets: median {:.2} mm, p95 {:.1} mm, within 5 mm {:.1} %",
        finals.len(),
        quantile(&finals, 0.5) * 1e3,
        quantile(&finals, 0.95) * 1e3,
        100.0 * within as f64 / finals.len() as f64
    );
}

/// The settled selection of the arbiter's field for a hand target: inverse query (Eq. 11),
/// plateau (Eq. 19, priority 1), the sparse DNF (Eq. 12-14) until settled, readout (Eq. 17).
fn dnf_select(
    skill: &skillfield_skill::Skill,
    target: &[f64],
    avoid: &[Vec<f64>],
    radius: f64,
) -> Option<Vec<f64>> {
    let joints = skill.motor();
    let mut resp = skill.query(&[("hand", target)], "joints").unwrap();
    for (i, v) in resp.iter_mut().enumerate() {
        if *v > 0.0 {
            let c = joints.unit_coords(i);
            let near = avoid.iter().any(|a| {
                a.iter()
                    .zip(&c)
                    .all(|(x, &k)| (x - k as f64).abs() <= radius)
            });
            if near {
                *v = 0.0;
            }
        }
    }
    let mut input = vec![0.0; resp.len()];
    superpose(&[(1.0, &resp)], &Plateau::default(), &mut input).unwrap();
    let p = DnfParams::selective();
    let mut dnf = SparseDnf::new(&joints.shape(), p, p.input_threshold()).unwrap();
    dnf.set_input_dense(&input).unwrap();
    dnf.run_until_settled(4000, 1e-5);
    if std::env::var_os("REFINE_DEBUG").is_some() {
        let shape = joints.shape();
        let mut out: Vec<(u32, f32)> = dnf.output_units().collect();
        out.sort_by(|a, b| b.1.total_cmp(&a.1));
        let coord = |i: u32| {
            let mut r = i as usize;
            let mut c = vec![0usize; shape.len()];
            for k in (0..shape.len()).rev() {
                c[k] = r % shape[k];
                r /= shape[k];
            }
            c
        };
        eprintln!("target {target:?}: {} output units", out.len());
        for (i, v) in out.iter().take(12) {
            eprintln!(
                "  {:?} out {v:.3} input {:.3}",
                coord(*i),
                input[*i as usize]
            );
        }
        eprintln!("  readout {:?}", dnf.readout_grid());
    }
    Some(joints.grid_to_value(&dnf.readout_grid()?))
}

/// The reach skill of `spec` trained on `robot`'s babbling grid (10 values per joint over the
/// learned ranges, as `launch` babbles it), with its transposed copy, and the index of its
/// hand field.
fn train_reach(robot: &Robot, spec: &str) -> (skillfield_skill::Skill, usize) {
    let data = babble_dataset(robot, Some(10), None, 0, "grid babbling", &no_progress).unwrap();
    let (spec_file, text) = SkillSpec::load(Path::new(spec)).unwrap();
    let (skill, _) = train(&spec_file, &text, spec, &data, &|_, _| {}).unwrap();
    let skill = skill.with_transpose().unwrap();
    let hand = skill.field("hand").unwrap().0;
    (skill, hand)
}
