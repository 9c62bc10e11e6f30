//! `skillfield reach`: reach a list of targets through the running system and record how
//! well each was reached.

use crate::launcher::Launcher;
use crate::runtime::{Ns, check_task, send_task, skill_infos, status_skills, wait_status};
use anyhow::{Context, Result, bail};
use skillfield_bus::Bus;
use skillfield_skill::atomic::write_atomic;
use skillfield_skill::{Dataset, Relation};
use skillfield_system::System;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Options of `skillfield reach`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReachArgs {
    /// System file (launched for the run unless --attach).
    #[arg(long)]
    pub system: PathBuf,
    /// Targets CSV: columns x,y,z (m), optionally further columns named after other skills'
    /// task fields (e.g. shoulder_roll, quality).
    #[arg(long)]
    pub targets: PathBuf,
    /// Results CSV.
    #[arg(long)]
    pub out: PathBuf,
    /// Use the system already running in the namespace instead of launching one.
    #[arg(long)]
    pub attach: bool,
    /// Launch the system without this skill (by name; repeatable): the same system otherwise,
    /// e.g. Exp. 2 without its joint-limit skill.
    #[arg(long = "without", conflicts_with = "attach")]
    pub without: Vec<String>,
    /// Give up on a target after this many seconds.
    #[arg(long, default_value_t = 10.0)]
    pub timeout: f64,
    /// The hand has settled when it moved less than this (m) over `--settle-window`.
    #[arg(long, default_value_t = 5e-5)]
    pub settle: f64,
    /// Window of the settle test (s).
    #[arg(long, default_value_t = 0.3)]
    pub settle_window: f64,
    /// Record the run's topics into this MCAP file (as `skillfield record` does).
    #[arg(long)]
    pub record: Option<PathBuf>,
    #[command(flatten)]
    pub ns: Ns,
}

/// The hand has arrived when it stays within this (m) of where it ends.
const ARRIVED_M: f64 = 1e-3;

/// The time (s) from which every hand position of `path` (seconds, hand) lies within `tol` of
/// `end`: when the arm arrived, without the settle test's window. 0 when it never left.
fn arrival(path: &[(f64, [f64; 3])], end: &[f64; 3], tol: f64) -> f64 {
    let far = |h: &[f64; 3]| (0..3).map(|k| (h[k] - end[k]).powi(2)).sum::<f64>().sqrt() > tol;
    match path.iter().rposition(|(_, h)| far(h)) {
        Some(k) => path.get(k + 1).map_or(path[k].0, |p| p.0),
        None => 0.0,
    }
}

/// One reached target.
struct Row {
    values: Vec<f64>,
    /// The hand's distance to the target (m), also among `values`.
    error: f64,
    status: &'static str,
}

/// `reach`.
pub fn reach(args: &ReachArgs, ns: &Ns, out: &mut dyn Write, log: &mut dyn Write) -> Result<()> {
    let r = reach_targets(args, ns, out, log);
    // A system reach launched leaves nothing of the namespace behind once it has stopped (an
    // attached one is still running: then nothing is removed).
    let _ = skillfield_bus::remove_if_unused(&ns.namespace);
    r
}

fn reach_targets(
    args: &ReachArgs,
    ns: &Ns,
    out: &mut dyn Write,
    log: &mut dyn Write,
) -> Result<()> {
    let mut sys = System::load(&args.system)?;
    for w in &args.without {
        if !sys.skills.iter().any(|e| e.name == *w) {
            bail!(
                "--without {w}: {} has no skill `{w}` (it has: {})",
                args.system.display(),
                sys.skills
                    .iter()
                    .map(|e| e.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        sys.skills.retain(|e| e.name != *w);
    }
    let targets = Dataset::read_csv(&args.targets)?;
    if targets.rows() == 0 {
        bail!(
            "{}: no targets (the file has a header but no rows)",
            args.targets.display()
        );
    }
    let [cx, cy, cz] = ["x", "y", "z"].map(|c| targets.require_column(c));
    let (cx, cy, cz) = (cx?, cy?, cz?);
    let extra: Vec<(usize, String)> = targets
        .columns()
        .iter()
        .enumerate()
        .filter(|(_, c)| !["x", "y", "z"].contains(&c.as_str()))
        .map(|(k, c)| (k, c.clone()))
        .collect();
    if !(args.timeout > 0.0 && args.settle > 0.0 && args.settle_window > 0.0) {
        bail!("--timeout, --settle and --settle-window must be > 0");
    }
    let bus = Bus::open(&ns.namespace, "reach")?;
    let mut launcher: Option<Launcher> = None;
    if !args.attach {
        if !bus.list_skills()?.is_empty() {
            bail!(
                "namespace `{}` already has a running system; use --attach or another --namespace",
                ns.namespace
            );
        }
        launcher = Some(Launcher::start(&sys, &ns.namespace, log)?);
    }
    if args.attach && wait_status(&bus, Duration::from_secs(2), |_| true)?.is_none() {
        bail!(
            "--attach: no arbiter is running in namespace `{}` (launch the system there first, or leave out --attach)",
            ns.namespace
        );
    }
    let recorder = match &args.record {
        Some(f) => Some(crate::recording::Recorder::start(
            &ns.namespace,
            f,
            Some(&args.system),
        )?),
        None => None,
    };
    let names: Vec<String> = sys.skills.iter().map(|s| s.name.clone()).collect();
    let up = wait_status(&bus, Duration::from_secs(60), |s| {
        s.state_age_ms >= 0.0 && {
            let have = status_skills(s);
            names.iter().all(|n| have.iter().any(|(h, _)| h == n))
        }
    })?;
    if up.is_none() {
        bail!(
            "the system in namespace `{}` did not come up (simulator, arbiter and skills {}) within 60 s",
            ns.namespace,
            names.join(", ")
        );
    }
    // Check every target before moving anything.
    let infos = skill_infos(&bus)?;
    for i in 0..targets.rows() {
        let r = targets.row(i);
        check_task(&infos, "hand", &[r[cx], r[cy], r[cz]])
            .with_context(|| format!("{}: row {}", args.targets.display(), i + 1))?;
        for (k, c) in &extra {
            check_task(&infos, c, &[r[*k]])
                .with_context(|| format!("{}: row {}", args.targets.display(), i + 1))?;
        }
    }
    let joint_names: Vec<String> = sys.motor.dims().iter().map(|d| d.name.clone()).collect();
    let dof = joint_names.len();
    let sub = bus.subscriber::<skillfield_bus::Status>()?;
    // The DNF's selection (Eq. 17 readout of its peak), recorded beside the reached posture:
    // what the field chose before the refinement moved the arm onto the target.
    let selections = bus.slice_subscriber::<skillfield_bus::SelectionHeader>()?;
    let mut selection_buf = Vec::new();
    let mut rows = Vec::with_capacity(targets.rows());
    // The newest status seen: where the arm is when the next target is set.
    let mut newest: Option<skillfield_bus::Status> = up;
    for i in 0..targets.rows() {
        let r = targets.row(i);
        let target = [r[cx], r[cy], r[cz]];
        if let Some(s) = sub.latest()? {
            newest = Some(s);
        }
        // The posture the arm starts this target from (the simulator's state when the target
        // is set): with the final posture it gives the minimum-time move.
        let start_joints: Vec<f64> =
            newest.map_or_else(|| vec![f64::NAN; dof], |s| s.state.joints[..dof].to_vec());
        for (k, c) in &extra {
            send_task(&bus, c, Some((&[r[*k]], Relation::Equal)))?;
        }
        send_task(&bus, "hand", Some((&target, Relation::Equal)))?;
        let start = Instant::now();
        let mut first_commands = None;
        let mut trail: Vec<(Instant, [f64; 3])> = Vec::new();
        // Every hand position of this target (seconds since it was set): when the hand
        // arrived where it ends, without the settle test's window.
        let mut path: Vec<(f64, [f64; 3])> = Vec::new();
        let mut last_solution = start;
        let (status, last) = loop {
            std::thread::sleep(Duration::from_millis(10));
            if let Some(l) = launcher.as_mut()
                && !l.poll(log)?
            {
                bail!("every process of system `{}` has exited", sys.name);
            }
            let s = match sub.latest()? {
                Some(s) => {
                    newest = Some(s);
                    s
                }
                None => {
                    if start.elapsed().as_secs_f64() > args.timeout + 2.0 {
                        match newest {
                            Some(s) => break ("timeout", s),
                            None => bail!("the arbiter stopped reporting status"),
                        }
                    }
                    continue;
                }
            };
            let now = Instant::now();
            first_commands.get_or_insert(s.commands);
            if s.has_solution.get() {
                last_solution = now;
            }
            trail.push((now, s.state.hand));
            path.push((now.duration_since(start).as_secs_f64(), s.state.hand));
            trail.retain(|(t, _)| now.duration_since(*t).as_secs_f64() <= args.settle_window);
            let elapsed = now.duration_since(start).as_secs_f64();
            let spread = trail
                .iter()
                .map(|(_, h)| {
                    let d: f64 = (0..3).map(|k| (h[k] - s.state.hand[k]).powi(2)).sum();
                    d.sqrt()
                })
                .fold(0.0, f64::max);
            let window_full = elapsed > args.settle_window * 1.5;
            if !s.has_solution.get() && now.duration_since(last_solution).as_secs_f64() > 1.0 {
                break ("no-solution", s);
            }
            if window_full && s.has_solution.get() && spread < args.settle && !s.state.moving.get()
            {
                break ("converged", s);
            }
            if elapsed > args.timeout {
                break ("timeout", s);
            }
        };
        let hand = last.state.hand;
        let err = (0..3)
            .map(|k| (hand[k] - target[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        let mut values = target.to_vec();
        values.extend(extra.iter().map(|(k, _)| r[*k]));
        values.extend_from_slice(&last.state.joints[..dof]);
        values.extend_from_slice(&hand);
        values.push(err);
        values.push((last.commands - first_commands.unwrap_or(last.commands)) as f64);
        values.push(start.elapsed().as_secs_f64());
        match selections.latest(&mut selection_buf)? {
            Some(h) if h.has_peak.get() && h.dof as usize == dof => {
                values.extend_from_slice(&h.posture[..dof]);
            }
            _ => values.extend(std::iter::repeat_n(f64::NAN, dof)),
        }
        values.push(arrival(&path, &hand, ARRIVED_M));
        values.extend_from_slice(&start_joints);
        writeln!(
            log,
            "target {}/{}: ({:.4}, {:.4}, {:.4}) -> error {:.2} mm, {status}",
            i + 1,
            targets.rows(),
            target[0],
            target[1],
            target[2],
            err * 1e3
        )?;
        rows.push(Row {
            values,
            error: err,
            status,
        });
    }
    if let Some(r) = recorder {
        let f = r.finish()?;
        writeln!(log, "recorded the run into {}", f.display())?;
    }
    if let Some(mut l) = launcher.take() {
        l.stop();
    }
    let mut header: Vec<String> = ["target_x", "target_y", "target_z"]
        .map(String::from)
        .to_vec();
    header.extend(extra.iter().map(|(_, c)| c.clone()));
    header.extend(joint_names.iter().cloned());
    header.extend(["hand_x", "hand_y", "hand_z", "error_m", "cycles", "seconds"].map(String::from));
    header.extend(joint_names.iter().map(|j| format!("selected_{j}")));
    header.push("arrived_s".into());
    header.extend(joint_names.iter().map(|j| format!("start_{j}")));
    header.push("status".into());
    write_atomic(&args.out, |w| {
        writeln!(w, "{}", header.join(","))?;
        for r in &rows {
            let v: Vec<String> = r.values.iter().map(|x| format!("{x:?}")).collect();
            writeln!(w, "{},{}", v.join(","), r.status)?;
        }
        Ok(())
    })
    .with_context(|| format!("{}: cannot write", args.out.display()))?;
    let converged = rows.iter().filter(|r| r.status == "converged").count();
    let mut errs: Vec<f64> = rows.iter().map(|r| r.error).collect();
    errs.sort_by(f64::total_cmp);
    let median = errs.get(errs.len() / 2).copied().unwrap_or(f64::NAN);
    writeln!(
        out,
        "{} targets: {} converged, median error {:.2} mm, max {:.2} mm; wrote {}",
        rows.len(),
        converged,
        median * 1e3,
        errs.last().copied().unwrap_or(f64::NAN) * 1e3,
        args.out.display()
    )?;
    Ok(())
}
