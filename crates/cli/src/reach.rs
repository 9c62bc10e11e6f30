//! `skillfield reach`: reach a list of targets through the running system and record how
//! well each was reached, one [`ReachRow`] per target.

use crate::runtime::{
    Ns, check_task, resolve_skills, send_task, skill_infos, status_skills, wait_status,
};
use anyhow::{Context, Result, bail};
use skillfield_bus::{Bus, SelectionHeader, SliceInbox, Status, TaskTable, now_ns};
use skillfield_client::{ReachRow, ReachStatus, write_csv};
use skillfield_launch::Launcher;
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
    /// Results CSV (one row per target; the columns are described in README, "reach").
    #[arg(long)]
    pub out: PathBuf,
    /// Use the system already running in the namespace instead of launching one (its skills,
    /// whichever run: a skill of the system file that does not is named at once).
    #[arg(long)]
    pub attach: bool,
    /// Launch the system without this skill (by name; repeatable): the same system otherwise,
    /// e.g. Exp. 2 without its joint-limit skill.
    #[arg(long = "without", conflicts_with = "attach")]
    pub without: Vec<String>,
    /// Give up on a target after this many seconds (status `timeout`).
    #[arg(long, default_value_t = 10.0)]
    pub timeout: f64,
    /// A settled hand within this distance of the target (m) has status `converged`, farther
    /// `missed` (default 1 mm).
    #[arg(long, default_value_t = 1e-3, allow_hyphen_values = true)]
    pub tolerance: f64,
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

/// The commands an arbiter issued while a target was pursued, across its restarts: each
/// arbiter counts its commands from 0 under its own origin.
#[derive(Debug, Default)]
struct Cycles {
    last: Option<(u64, u64)>,
    total: u64,
}

impl Cycles {
    /// Takes a status's (origin, commands).
    fn see(&mut self, origin: u64, commands: u64) {
        self.total += match self.last {
            Some((o, c)) if o == origin => commands.saturating_sub(c),
            // A restarted arbiter: every command it issued was for this target (the first
            // status only sets the mark).
            Some(_) => commands,
            None => 0,
        };
        self.last = Some((origin, commands));
    }
}

/// When the first command for a target came: the arbiter's first selection whose
/// superposition answered the task table that first held the target (or any selection of an
/// arbiter that started since).
fn first_command(s: &Status, set_ns: u64, table: &TaskTable) -> Option<f64> {
    let answered = s.origin != table.origin || s.selection_tasks_seq >= table.seq;
    (s.selection_ns > 0 && s.selection_ns >= set_ns && answered)
        .then(|| (s.selection_ns - set_ns) as f64 * 1e-9)
}

/// What pursuing one target needs from the run.
struct Run<'a> {
    args: &'a ReachArgs,
    bus: &'a Bus,
    launcher: Option<Launcher>,
    status: skillfield_bus::Inbox<Status>,
    selections: SliceInbox<SelectionHeader>,
    selection_buf: Vec<f32>,
    joint_names: Vec<String>,
    system_name: String,
    /// The newest status seen: where the arm is when the next target is set.
    newest: Option<Status>,
}

impl Run<'_> {
    /// Sets the target (`tasks`, then the hand) and follows the system until the hand settles,
    /// the target times out or no solution forms.
    fn pursue(
        &mut self,
        target: [f64; 3],
        tasks: &[(String, f64)],
        log: &mut dyn Write,
    ) -> Result<ReachRow> {
        let args = self.args;
        let dof = self.joint_names.len();
        if let Some(s) = self.status.latest()? {
            self.newest = Some(s);
        }
        // The posture the arm starts this target from (the simulator's state when the target
        // is set): with the final posture it gives the minimum-time move.
        let start_joints: Vec<f64> = self
            .newest
            .map_or_else(|| vec![f64::NAN; dof], |s| s.state.joints[..dof].to_vec());
        for (c, v) in tasks {
            send_task(self.bus, c, Some((&[*v], Relation::Equal)))?;
        }
        let set_ns = now_ns();
        let start = Instant::now();
        let table = send_task(self.bus, "hand", Some((&target, Relation::Equal)))?;
        let mut cycles = Cycles::default();
        let mut first: Option<f64> = None;
        let mut trail: Vec<(Instant, [f64; 3])> = Vec::new();
        // Every hand position of this target (seconds since it was set): when the hand
        // arrived where it ends, without the settle test's window.
        let mut path: Vec<(f64, [f64; 3])> = Vec::new();
        let mut last_solution = start;
        let (status, last) = loop {
            std::thread::sleep(Duration::from_millis(10));
            if let Some(l) = self.launcher.as_mut()
                && !l.poll(log)?
            {
                bail!("every process of system `{}` has exited", self.system_name);
            }
            let s = match self.status.latest()? {
                Some(s) => {
                    self.newest = Some(s);
                    s
                }
                None => {
                    if start.elapsed().as_secs_f64() > args.timeout + 2.0 {
                        match self.newest {
                            Some(s) => break (ReachStatus::Timeout, s),
                            None => bail!("the arbiter stopped reporting status"),
                        }
                    }
                    continue;
                }
            };
            let now = Instant::now();
            // A restarted arbiter (another origin) starts without a peak: the second without
            // a solution counts from its first status.
            if cycles.last.is_some_and(|(o, _)| o != s.origin) {
                last_solution = now;
            }
            // The arbiter commands the arm: it has a solution and has issued commands since
            // the status before (the same arbiter). A hand that is still while nothing is
            // commanded (an arbiter that restarts, a field that forms a new peak) has not
            // settled on anything.
            let commanding = s.has_solution.get()
                && cycles
                    .last
                    .is_some_and(|(o, c)| o == s.origin && s.commands > c);
            cycles.see(s.origin, s.commands);
            // A skill that has just started (after a restart) and whose local model is not
            // ready: the refinement has not had its say yet.
            let pending = status_skills(&s).iter().any(|(_, k)| {
                k.model_pending.get() && k.state.get() == Some(skillfield_bus::SkillState::Active)
            });
            if !commanding || pending {
                trail.clear();
            }
            if first.is_none() {
                first = first_command(&s, set_ns, &table);
            }
            if s.has_solution.get() {
                last_solution = now;
            }
            trail.push((now, s.state.hand));
            let elapsed = now.duration_since(start).as_secs_f64();
            path.push((elapsed, s.state.hand));
            trail.retain(|(t, _)| now.duration_since(*t).as_secs_f64() <= args.settle_window);
            let spread = trail
                .iter()
                .map(|(_, h)| {
                    (0..3)
                        .map(|k| (h[k] - s.state.hand[k]).powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .fold(0.0, f64::max);
            // Full: the hand has been followed for the whole window while commanded.
            let window_full = trail.first().is_some_and(|(t, _)| {
                now.duration_since(*t).as_secs_f64() >= args.settle_window * 0.9
            }) && elapsed > args.settle_window * 1.5;
            if !s.has_solution.get() && now.duration_since(last_solution).as_secs_f64() > 1.0 {
                break (ReachStatus::NoSolution, s);
            }
            if window_full && s.has_solution.get() && spread < args.settle && !s.state.moving.get()
            {
                let err = distance(&s.state.hand, &target);
                break (ReachStatus::settled(err, args.tolerance), s);
            }
            if elapsed > args.timeout {
                break (ReachStatus::Timeout, s);
            }
        };
        let hand = last.state.hand;
        let selected = match self.selections.latest(&mut self.selection_buf)? {
            Some(h) if h.has_peak.get() && h.dof as usize == dof => h.posture[..dof].to_vec(),
            _ => vec![f64::NAN; dof],
        };
        Ok(ReachRow {
            target,
            tasks: tasks.to_vec(),
            joints: self
                .joint_names
                .iter()
                .cloned()
                .zip(last.state.joints[..dof].iter().copied())
                .collect(),
            hand,
            error_m: distance(&hand, &target),
            status,
            cycles: cycles.total,
            set_unix_s: set_ns as f64 * 1e-9,
            seconds: start.elapsed().as_secs_f64(),
            arrived_s: arrival(&path, &hand, ARRIVED_M),
            first_command_s: first.unwrap_or(f64::NAN),
            selected,
            start: start_joints,
        })
    }
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

/// `reach`.
pub fn reach(args: &ReachArgs, ns: &Ns, out: &mut dyn Write, log: &mut dyn Write) -> Result<()> {
    let r = reach_targets(args, ns, out, log);
    // A system reach launched leaves nothing of the namespace behind once it has stopped (an
    // attached one is still running: then nothing is removed).
    let _ = skillfield_bus::remove_if_unused(&ns.namespace);
    r
}

/// One target: the hand's position and the other task fields' targets (name, value).
type Target = ([f64; 3], Vec<(String, f64)>);

/// The targets file: the hand's `x,y,z` and the other task columns, per row.
fn read_targets(args: &ReachArgs) -> Result<Vec<Target>> {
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
    Ok((0..targets.rows())
        .map(|i| {
            let r = targets.row(i);
            let tasks = extra.iter().map(|(k, c)| (c.clone(), r[*k])).collect();
            ([r[cx], r[cy], r[cz]], tasks)
        })
        .collect())
}

fn check_args(args: &ReachArgs) -> Result<()> {
    if !(args.timeout > 0.0 && args.settle > 0.0 && args.settle_window > 0.0) {
        bail!("--timeout, --settle and --settle-window must be > 0");
    }
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        bail!(
            "--tolerance {}: a distance in metres, finite and >= 0 (default 0.001, 1 mm)",
            crate::short(&args.tolerance.to_string())
        );
    }
    Ok(())
}

/// Waits until the system runs: with `--attach`, the arbiter and a simulator (the skills
/// named in the system file that do not run are named at once, and the run goes on with
/// those that do); a system this command launched, every skill of it too.
fn wait_up(args: &ReachArgs, bus: &Bus, sys: &System, log: &mut dyn Write) -> Result<Status> {
    let names: Vec<String> = sys.skills.iter().map(|s| s.name.clone()).collect();
    let all_there = |s: &Status| {
        let have = status_skills(s);
        names.iter().all(|n| have.iter().any(|(h, _)| h == n))
    };
    let simulated = |s: &Status| s.state_age_ms >= 0.0;
    if !args.attach {
        return wait_status(bus, Duration::from_secs(60), |s| simulated(s) && all_there(s))?
            .with_context(|| {
                format!(
                    "the system in namespace `{}` did not come up (simulator, arbiter and skills {}) within 60 s",
                    args.ns.namespace,
                    names.join(", ")
                )
            });
    }
    let up = wait_status(bus, Duration::from_secs(10), simulated)?.with_context(|| {
        format!(
            "--attach: the arbiter in namespace `{}` sees no simulator within 10 s",
            args.ns.namespace
        )
    })?;
    // Skills start in parallel: give the named ones a moment to be listed before saying
    // which are missing.
    let up = wait_status(bus, Duration::from_secs(2), all_there)?.unwrap_or(up);
    let have: Vec<String> = status_skills(&up).into_iter().map(|(n, _)| n).collect();
    let missing: Vec<&String> = names.iter().filter(|n| !have.contains(n)).collect();
    if !missing.is_empty() {
        writeln!(
            log,
            "warning: {} names skill{} {} that {} not running in namespace `{}`; pursuing the targets with the skills that run: {}",
            args.system.display(),
            if missing.len() == 1 { "" } else { "s" },
            missing
                .iter()
                .map(|m| format!("`{m}`"))
                .collect::<Vec<_>>()
                .join(", "),
            if missing.len() == 1 { "is" } else { "are" },
            args.ns.namespace,
            if have.is_empty() {
                "none".to_string()
            } else {
                have.join(", ")
            }
        )?;
    }
    Ok(up)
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
    check_args(args)?;
    let targets = read_targets(args)?;
    // The rows' columns must be unique (a joint named like another column, say): refused
    // before anything starts or moves.
    let joints: Vec<String> = sys.motor.dims().iter().map(|d| d.name.clone()).collect();
    let tasks: Vec<String> = targets[0].1.iter().map(|(c, _)| c.clone()).collect();
    ReachRow::template(&joints, &tasks)
        .check()
        .with_context(|| format!("{}: the results cannot be written", args.system.display()))?;
    let bus = Bus::open(&ns.namespace, "reach")?;
    let mut launcher: Option<Launcher> = None;
    if args.attach {
        if wait_status(&bus, Duration::from_secs(2), |_| true)?.is_none() {
            bail!(
                "--attach: no arbiter is running in namespace `{}` (launch the system there first, or leave out --attach)",
                ns.namespace
            );
        }
    } else {
        if !bus.list_skills()?.is_empty() {
            bail!(
                "namespace `{}` already has a running system; use --attach or another --namespace",
                ns.namespace
            );
        }
        resolve_skills(&mut sys, log)?;
        launcher = Some(Launcher::start(&sys, &ns.namespace)?);
    }
    let recorder = match &args.record {
        Some(f) => Some(crate::recording::Recorder::start(
            &ns.namespace,
            f,
            Some(&args.system),
        )?),
        None => None,
    };
    let up = wait_up(args, &bus, &sys, log)?;
    // Check every target before moving anything.
    let infos = skill_infos(&bus)?;
    for (i, (t, tasks)) in targets.iter().enumerate() {
        let row = || format!("{}: row {}", args.targets.display(), i + 1);
        check_task(&infos, "hand", t).with_context(row)?;
        for (c, v) in tasks {
            check_task(&infos, c, &[*v]).with_context(row)?;
        }
    }
    let mut run = Run {
        args,
        bus: &bus,
        launcher,
        status: bus.subscriber::<Status>()?,
        // The DNF's selection (Eq. 17 readout of its peak), recorded beside the reached
        // posture: what the field chose before the refinement moved the arm onto the target.
        selections: bus.slice_subscriber::<SelectionHeader>()?,
        selection_buf: Vec::new(),
        joint_names: sys.motor.dims().iter().map(|d| d.name.clone()).collect(),
        system_name: sys.name.clone(),
        newest: Some(up),
    };
    let mut rows = Vec::with_capacity(targets.len());
    for (i, (target, tasks)) in targets.iter().enumerate() {
        let row = run.pursue(*target, tasks, log)?;
        writeln!(
            log,
            "target {}/{}: ({:.4}, {:.4}, {:.4}) -> error {:.2} mm, {}",
            i + 1,
            targets.len(),
            target[0],
            target[1],
            target[2],
            row.error_m * 1e3,
            row.status
        )?;
        rows.push(row);
    }
    if let Some(r) = recorder {
        let f = r.finish()?;
        writeln!(log, "recorded the run into {}", f.display())?;
    }
    if let Some(mut l) = run.launcher.take() {
        l.stop();
    }
    write_csv(&args.out, &rows)?;
    writeln!(
        out,
        "{}; wrote {}",
        summary(&rows, args.tolerance),
        args.out.display()
    )?;
    Ok(())
}

/// `N targets: a converged, b missed, c timeout, d no-solution (within T mm); median error
/// ..., max ...`.
pub fn summary(rows: &[ReachRow], tolerance: f64) -> String {
    let counts: Vec<String> = ReachStatus::ALL
        .iter()
        .map(|s| format!("{} {s}", rows.iter().filter(|r| r.status == *s).count()))
        .collect();
    let mut errs: Vec<f64> = rows.iter().map(|r| r.error_m).collect();
    errs.sort_by(f64::total_cmp);
    let median = errs.get(errs.len() / 2).copied().unwrap_or(f64::NAN);
    format!(
        "{} targets: {} (converged: within {} mm), median error {:.2} mm, max {:.2} mm",
        rows.len(),
        counts.join(", "),
        tolerance * 1e3,
        median * 1e3,
        errs.last().copied().unwrap_or(f64::NAN) * 1e3,
    )
}
