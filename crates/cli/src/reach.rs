//! `skillfield reach`: reach a list of targets through the running system and record how
//! well each was reached, one [`ReachRow`] per target.

use crate::runtime::{Ns, as_flag};
use anyhow::Result;
use skillfield_client::{ReachOptions, summary, write_csv};
use skillfield_experiments::reach::{ReachRun, read_targets, run};
use std::io::Write;
use std::path::PathBuf;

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

impl ReachArgs {
    /// The options of pursuing each target, checked (the error names the flag).
    pub fn options(&self) -> Result<ReachOptions> {
        let o = ReachOptions {
            timeout: crate::seconds(self.timeout),
            tolerance: self.tolerance,
            settle: self.settle,
            settle_window: crate::seconds(self.settle_window),
        };
        o.check()
            .map_err(|e| as_flag(e, &["timeout", "settle", "settle-window", "tolerance"]))?;
        Ok(o)
    }
}

/// `reach`.
pub fn reach(args: &ReachArgs, out: &mut dyn Write, log: &mut dyn Write) -> Result<()> {
    // Checked in this order: the system and `--without`, the options, the targets.
    let mut r = ReachRun::new(&args.system, Vec::new());
    r.attach = args.attach;
    r.without = args.without.clone();
    r.load_system()?;
    let options = args.options()?;
    r.options = options;
    r.targets = read_targets(&args.targets)?;
    r.targets_source = args.targets.display().to_string();
    r.record = args.record.clone();
    r.namespace = args.ns.namespace.clone();
    let bar = crate::progress::Bar::new();
    let rows = run(&r, log, &|w, d, t| bar.report(w, d, t))?;
    write_csv(&args.out, &rows)?;
    writeln!(
        out,
        "{}; wrote {}",
        summary(&rows, options.tolerance),
        args.out.display()
    )?;
    Ok(())
}
