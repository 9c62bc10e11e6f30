//! `skillfield demo --core`: the model core at work, printed as tables.
//!
//! 1. Fig. 3 of the paper: a network learns `y = x^2` on `[-2, 2]`; the query `y = 1` retrieves
//!    both roots.
//! 2. A redundant planar 2-link arm learned from a joint grid: the inverse query of a hand
//!    position keeps elbow-up and elbow-down; averaging them (what a function approximator
//!    does) misses the target; the dynamic neural field selects one branch.
//! 3. Skill combination (Eq. 19): a second response that prefers one elbow sign makes the
//!    field select the posture that satisfies both.
//!
//! The planar arm's forward kinematics here plays the part the simulator plays in the full
//! system: it makes the training samples and checks where a selected posture puts the hand.
//! The network and the field never call it.

use anyhow::{Context, Result};
use skillfield_dnf::{Dnf, DnfParams, Plateau, superpose};
use skillfield_population::{Dim, FieldSpec};
use skillfield_sigmapi::{Given, NetworkOptions, SigmaPi};
use std::f64::consts::PI;
use std::io::Write;
use std::time::Instant;

/// Runs the tour, writing its tables to `out`; `target` is the planar arm's hand target.
pub fn run(target: [f64; 2], out: &mut dyn Write) -> Result<()> {
    fig3(out)?;
    planar(target, out)?;
    Ok(())
}

fn bar(a: f32, width: usize) -> String {
    "#".repeat((a.clamp(0.0, 1.0) * width as f32).round() as usize)
}

/// Fig. 3: y = x^2, query y = 1.
fn fig3(out: &mut dyn Write) -> Result<()> {
    let x = FieldSpec::new("x", vec![Dim::new("x", -2.0, 2.0, 21)], 0.65, 1e-3)?;
    let y = FieldSpec::new("y", vec![Dim::new("y", 0.0, 4.0, 21)], 0.65, 1e-3)?;
    let mut net = SigmaPi::new(vec![x.clone(), y.clone()], NetworkOptions::default())?;
    let samples: Vec<[f64; 2]> = (0..=400)
        .map(|k| {
            let v = -2.0 + k as f64 * 0.01;
            [v, v * v]
        })
        .collect();
    net.train(&samples)?;
    let q = y.encode(&[1.0])?;
    let ax = net.query(&[(1, Given::from(&q))], 0)?;

    writeln!(
        out,
        "== Fig. 3: y = x^2 on [-2, 2] ({} x units, {} y units, {} samples); query y = 1",
        x.units(),
        y.units(),
        samples.len()
    )?;
    writeln!(
        out,
        "{:>7}  {:>6}  retrieved activation of x (Eq. 11)",
        "x", "u_x"
    )?;
    for (j, &a) in ax.iter().enumerate() {
        writeln!(out, "{:>7.2}  {:>6.3}  {}", x.centre(j)[0], a, bar(a, 40))?;
    }
    let regions = x.regions(&ax, 0.5);
    let maxima: Vec<String> = regions
        .iter()
        .map(|r| {
            let best = r.iter().copied().max_by(|a, b| ax[*a].total_cmp(&ax[*b]));
            best.map_or_else(String::new, |j| {
                format!("x = {:+.2} (u = {:.2})", x.centre(j)[0], ax[j])
            })
        })
        .collect();
    writeln!(
        out,
        "{} separate maxima: {}; activation at x = 0: {:.3}\n",
        regions.len(),
        maxima.join(", "),
        ax[10]
    )?;
    Ok(())
}

const L1: f64 = 1.0;
const L2: f64 = 0.8;

/// The planar arm's true forward kinematics (the demo's stand-in for the simulator).
fn fk(q: &[f64]) -> [f64; 2] {
    [
        L1 * q[0].cos() + L2 * (q[0] + q[1]).cos(),
        L1 * q[0].sin() + L2 * (q[0] + q[1]).sin(),
    ]
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn fmt_q(q: &[f64]) -> String {
    format!("({:+.3}, {:+.3})", q[0], q[1])
}

/// Runs the field on `input` until it settles; returns the selected posture, if any.
fn select(joints: &FieldSpec, input: &[f32]) -> Result<(Option<Vec<f64>>, usize, usize)> {
    let mut field = Dnf::new(&joints.shape(), DnfParams::selective())?;
    let steps = field.run_until_settled(input, 2000, 1e-5)?;
    let peaks = field.peak_count();
    let posture = field.readout_grid().map(|g| joints.grid_to_value(&g));
    Ok((posture, peaks, steps))
}

/// The planar arm's network, trained on a 121x121 joint grid (its forward kinematics make the
/// samples).
fn train_planar(out: &mut dyn Write) -> Result<(FieldSpec, FieldSpec, SigmaPi)> {
    let reach = L1 + L2;
    let joints = FieldSpec::new(
        "joints",
        vec![
            Dim::new("q1", -PI / 2.0, PI, 31),
            Dim::new("q2", -0.95 * PI, 0.95 * PI, 31),
        ],
        0.65,
        1e-2,
    )?;
    let hand = FieldSpec::new(
        "hand",
        vec![
            Dim::new("x", -reach, reach, 37),
            Dim::new("y", -reach, reach, 37),
        ],
        0.65,
        1e-2,
    )?;
    let n = 121;
    let mut samples = Vec::with_capacity(n * n);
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
        ..NetworkOptions::default()
    };
    let mut net = SigmaPi::new(vec![joints.clone(), hand.clone()], options)?;
    let t = Instant::now();
    net.train(&samples)?;
    let took = t.elapsed();
    let s = net.stats();
    writeln!(
        out,
        "== Planar 2-link arm (l1 = {L1} m, l2 = {L2} m): joints {}x{} units, hand {}x{} units",
        31, 31, 37, 37
    )?;
    writeln!(
        out,
        "trained on {} grid postures in {:.1} ms: {} non-zero weights = {:.2} % of {}, {:.1} KB",
        samples.len(),
        took.as_secs_f64() * 1e3,
        s.nnz,
        100.0 * s.fraction,
        s.possible,
        s.total_bytes() as f64 / 1e3
    )?;
    Ok((joints, hand, net))
}

fn planar(target: [f64; 2], out: &mut dyn Write) -> Result<()> {
    let (joints, hand, net) = train_planar(out)?;
    let ut = hand
        .encode(&target)
        .with_context(|| format!("encoding target {target:?}"))?;
    let response = net.query(&[(1, Given::from(&ut))], 0)?;
    let active = response.iter().filter(|&&a| a > 0.0).count();
    let regions = joints.regions(&response, 0.5);
    writeln!(
        out,
        "inverse query of hand ({:+.2}, {:+.2}): {} joint units active, {} separate regions above half the maximum",
        target[0],
        target[1],
        active,
        regions.len()
    )?;
    if regions.is_empty() {
        writeln!(out, "the target is out of reach: no solution, no command\n")?;
        return Ok(());
    }
    writeln!(
        out,
        "{:>8}  {:>6}  {:>18}  {:>18}  {:>9}",
        "region", "units", "posture (rad)", "hand (m)", "error (m)"
    )?;
    for (k, r) in regions.iter().enumerate() {
        let mut only = vec![0f32; response.len()];
        for &j in r {
            only[j] = response[j];
        }
        let q = joints.readout(&only).context("non-empty region")?;
        let p = fk(&q);
        writeln!(
            out,
            "{:>8}  {:>6}  {:>18}  {:>18}  {:>9.3}",
            k + 1,
            r.len(),
            fmt_q(&q),
            fmt_q(&p),
            dist(p, target)
        )?;
    }
    let mean = joints.readout(&response).context("non-empty response")?;
    let p = fk(&mean);
    writeln!(
        out,
        "{:>8}  {:>6}  {:>18}  {:>18}  {:>9.3}   <- averaging the branches misses",
        "average",
        active,
        fmt_q(&mean),
        fmt_q(&p),
        dist(p, target)
    )?;

    combine(&joints, &response, target, out)
}

/// The field selects one branch of `response` (Eq. 12-14 with the tuned preset; Eq. 19 with
/// one skill), then with a second response that prefers one elbow sign.
fn combine(
    joints: &FieldSpec,
    response: &[f32],
    target: [f64; 2],
    out: &mut dyn Write,
) -> Result<()> {
    let plateau = Plateau::default();
    let mut input = vec![0f32; response.len()];
    superpose(&[(1.0, response)], &plateau, &mut input)?;
    let (q, peaks, steps) = select(joints, &input)?;
    match q {
        Some(q) => {
            let p = fk(&q);
            writeln!(
                out,
                "dynamic neural field: {peaks} peak after {steps} steps at {} -> hand {}, error {:.3} m",
                fmt_q(&q),
                fmt_q(&p),
                dist(p, target)
            )?;
        }
        None => writeln!(
            out,
            "dynamic neural field: at rest after {steps} steps (no command)"
        )?,
    }

    // Skill combination: a second response that prefers one elbow sign (a mask on q2).
    writeln!(
        out,
        "\n== Skill combination (Eq. 19): reach (priority 0.6) + an elbow preference (priority 0.4)"
    )?;
    writeln!(
        out,
        "{:>12}  {:>8}  {:>18}  {:>9}  {:>6}",
        "preference", "regime", "selected (rad)", "error (m)", "peaks"
    )?;
    for (name, sign) in [("q2 > 0", 1.0), ("q2 < 0", -1.0)] {
        let mask = joints
            .encode_mask(|c| sign * c[1] > 0.1)
            .to_dense(joints.units());
        let regime = superpose(&[(0.6, response), (0.4, &mask)], &plateau, &mut input)?;
        let (q, peaks, _) = select(joints, &input)?;
        let (sel, err) = match &q {
            Some(q) => (fmt_q(q), format!("{:.3}", dist(fk(q), target))),
            None => ("none".into(), "-".into()),
        };
        writeln!(
            out,
            "{name:>12}  {:>8}  {sel:>18}  {err:>9}  {peaks:>6}",
            format!("{regime:?}")
        )?;
    }
    writeln!(out)?;
    Ok(())
}
