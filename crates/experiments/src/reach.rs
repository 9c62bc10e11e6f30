//! A reach run: a system (launched for the run, or the one running) pursues a list of
//! targets, one [`ReachRow`] per target; what `skillfield reach` and the demo do.
//!
//! Messages name the options as `reach`'s flags (`--attach`, `--without`).

use crate::recorder::Recorder;
use anyhow::{Context, Result, bail};
use skillfield_client::{Client, ReachOptions, ReachRow, Reacher, check_task, status_skills};
use skillfield_launch::{Launcher, Progress};
use skillfield_skill::Dataset;
use skillfield_system::System;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A reach run.
#[derive(Debug, Clone)]
pub struct ReachRun {
    /// The system file (launched for the run unless `attach`).
    pub system: PathBuf,
    /// The targets.
    pub targets: Vec<Target>,
    /// Where the targets come from (rows in errors are counted in it).
    pub targets_source: String,
    /// Use the system already running in the namespace.
    pub attach: bool,
    /// Launch the system without these skills (by name).
    pub without: Vec<String>,
    /// How each target is pursued and judged.
    pub options: ReachOptions,
    /// Record the run's topics into this MCAP file.
    pub record: Option<PathBuf>,
    /// The namespace.
    pub namespace: String,
}

impl ReachRun {
    /// A run of `system` over `targets` in the default namespace, with the default options:
    /// launched for the run, not recorded.
    pub fn new(system: impl Into<PathBuf>, targets: Vec<Target>) -> Self {
        ReachRun {
            system: system.into(),
            targets,
            targets_source: "the targets".into(),
            attach: false,
            without: Vec::new(),
            options: ReachOptions::default(),
            record: None,
            namespace: skillfield_bus::DEFAULT_NAMESPACE.into(),
        }
    }
}

/// One target: the hand's position and the other task fields' targets (name, value).
pub type Target = ([f64; 3], Vec<(String, f64)>);

/// A targets CSV: the hand's `x,y,z` and the other task columns (named after task fields),
/// per row.
pub fn read_targets(path: &Path) -> Result<Vec<Target>> {
    let targets = Dataset::read_csv(path)?;
    if targets.rows() == 0 {
        bail!(
            "{}: no targets (the file has a header but no rows)",
            path.display()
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

/// Waits until the system runs: with `--attach`, the arbiter and a simulator (the skills
/// named in the system file that do not run are named at once, and the run goes on with
/// those that do); a system this command launched, every skill of it too.
fn wait_up(
    args: &ReachRun,
    client: &Client,
    sys: &System,
    log: &mut dyn Write,
) -> Result<skillfield_bus::Status> {
    let names: Vec<String> = sys.skills.iter().map(|s| s.name.clone()).collect();
    let all_there = |s: &skillfield_bus::Status| {
        let have = status_skills(s);
        names.iter().all(|n| have.iter().any(|(h, _)| h == n))
    };
    let simulated = |s: &skillfield_bus::Status| s.state_age_ms >= 0.0;
    if !args.attach {
        return client
            .wait_status(Duration::from_secs(60), |s| simulated(s) && all_there(s))?
            .with_context(|| {
                format!(
                    "the system in namespace `{}` did not come up (simulator, arbiter and skills {}) within 60 s",
                    args.namespace,
                    names.join(", ")
                )
            });
    }
    let up = client
        .wait_status(Duration::from_secs(10), simulated)?
        .with_context(|| {
            format!(
                "--attach: the arbiter in namespace `{}` sees no simulator within 10 s",
                args.namespace
            )
        })?;
    // Skills start in parallel: give the named ones a moment to be listed before saying
    // which are missing.
    let up = client
        .wait_status(Duration::from_secs(2), all_there)?
        .unwrap_or(up);
    let have: Vec<String> = status_skills(&up).into_iter().map(|(n, _)| n).collect();
    let missing: Vec<String> = names
        .iter()
        .filter(|n| !have.contains(n))
        .map(|m| format!("`{m}`"))
        .collect();
    if !missing.is_empty() {
        let one = missing.len() == 1;
        writeln!(
            log,
            "warning: {} names skill{} {} that {} not running in namespace `{}`; pursuing the targets with the skills that run: {}",
            args.system.display(),
            if one { "" } else { "s" },
            missing.join(", "),
            if one { "is" } else { "are" },
            args.namespace,
            if have.is_empty() {
                "none".to_string()
            } else {
                have.join(", ")
            }
        )?;
    }
    Ok(up)
}

/// The system file, without the skills of `--without`.
fn load_system(args: &ReachRun) -> Result<System> {
    args.load_system()
}

impl ReachRun {
    /// The system file, without the skills of `without` (an unknown one is refused, naming
    /// the skills the file has).
    pub fn load_system(&self) -> Result<System> {
        let args = self;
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
        Ok(sys)
    }
}

/// The system to reach with: the running one (`--attach`), or one launched for the run.
fn start_system(
    args: &ReachRun,
    client: &Client,
    sys: &mut System,
    log: &mut dyn Write,
    progress: Progress<'_>,
) -> Result<Option<Launcher>> {
    let ns = &args.namespace;
    if args.attach {
        if client
            .wait_status(Duration::from_secs(2), |_| true)?
            .is_none()
        {
            bail!(
                "--attach: no arbiter is running in namespace `{ns}` (launch the system there first, or leave out --attach)"
            );
        }
        return Ok(None);
    }
    if !client.bus().list_skills()?.is_empty() {
        bail!("namespace `{ns}` already has a running system; use --attach or another --namespace");
    }
    skillfield_launch::resolve_skills(sys, log, progress)?;
    Ok(Some(Launcher::start(sys, ns)?))
}

/// Runs `run`: every target pursued in turn, a line per target on `log`; the rows once all
/// are done. A system launched for the run is stopped at the end, and nothing of its
/// namespace is left behind.
pub fn run(args: &ReachRun, log: &mut dyn Write, progress: Progress<'_>) -> Result<Vec<ReachRow>> {
    let r = run_targets(args, log, progress);
    // An attached system is still running: then nothing is removed.
    let _ = skillfield_bus::remove_if_unused(&args.namespace);
    r
}

/// Refuses what would stop the run half-way: no targets, rows whose columns are not unique,
/// bad options.
fn check_run(args: &ReachRun, sys: &System) -> Result<Vec<String>> {
    args.options.check()?;
    let Some(first) = args.targets.first() else {
        bail!("{}: no targets", args.targets_source);
    };
    // The rows' columns must be unique (a joint named like another column, say): refused
    // before anything starts or moves.
    let joints: Vec<String> = sys.motor.dims().iter().map(|d| d.name.clone()).collect();
    let tasks: Vec<String> = first.1.iter().map(|(c, _)| c.clone()).collect();
    ReachRow::template(&joints, &tasks)
        .check()
        .with_context(|| format!("{}: the results cannot be written", args.system.display()))?;
    Ok(joints)
}

fn run_targets(
    args: &ReachRun,
    log: &mut dyn Write,
    progress: Progress<'_>,
) -> Result<Vec<ReachRow>> {
    let mut sys = load_system(args)?;
    let joints = check_run(args, &sys)?;
    let client = Client::open_as(&args.namespace, "reach")?;
    let mut launcher = start_system(args, &client, &mut sys, log, progress)?;
    let recorder = match &args.record {
        Some(f) => Some(Recorder::start(&args.namespace, f, Some(&args.system))?),
        None => None,
    };
    let up = wait_up(args, &client, &sys, log)?;
    // Check every target before moving anything.
    let infos = client.skill_infos()?;
    for (i, (t, tasks)) in args.targets.iter().enumerate() {
        let row = || format!("{}: row {}", args.targets_source, i + 1);
        check_task(&infos, "hand", t).with_context(row)?;
        for (c, v) in tasks {
            check_task(&infos, c, &[*v]).with_context(row)?;
        }
    }
    let mut reacher = Reacher::new(&client, joints, args.options)?;
    reacher.seen(up);
    let mut rows = Vec::with_capacity(args.targets.len());
    for (i, (target, tasks)) in args.targets.iter().enumerate() {
        let mut supervise = || -> skillfield_client::Result<()> {
            match launcher.as_mut().map(|l| l.poll(&mut *log)) {
                Some(Ok(false)) => {
                    Err(anyhow::anyhow!("every process of system `{}` has exited", sys.name).into())
                }
                Some(Err(e)) => Err(e.into()),
                _ => Ok(()),
            }
        };
        let row = reacher.pursue(*target, tasks, &mut supervise)?;
        writeln!(
            log,
            "target {}/{}: ({:.4}, {:.4}, {:.4}) -> error {:.2} mm, {}",
            i + 1,
            args.targets.len(),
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
    if let Some(mut l) = launcher.take() {
        l.stop();
    }
    Ok(rows)
}
