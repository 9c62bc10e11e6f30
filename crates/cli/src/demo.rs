//! `skillfield demo`: the paper's experiments end to end, or (`--core`) the model-core tour
//! (the work is done by `skillfield-experiments`).

use crate::runtime::Ns;
use anyhow::Result;
use skillfield_experiments::demo::DemoOptions;
use std::io::Write;
use std::path::PathBuf;

/// Options of `skillfield demo`.
#[derive(Debug, Clone, clap::Args)]
pub struct DemoArgs {
    /// Folder for the tables, data and pictures.
    #[arg(long, default_value = "skillfield-demo")]
    pub out: PathBuf,
    /// Random reachable targets of part (a) (and (c)).
    #[arg(long, default_value_t = 50)]
    pub targets: usize,
    /// Seed of the random target postures.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Shoulder-roll values of the Exp. 1 sweep.
    #[arg(long, default_value_t = 8)]
    pub sweep: usize,
    /// Give up on a target after this many seconds.
    #[arg(long, default_value_t = 8.0)]
    pub timeout: f64,
    /// Units per joint of the Fig. 5 joint field (and of the grid babbled for it).
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(3..=24))]
    pub fig5_units: u32,
    /// Only print the model-core tour (Fig. 3, the planar arm, the DNF), no processes.
    #[arg(long)]
    pub core: bool,
    /// Record each reach run into an MCAP file in this folder (a_reach.mcap, b_exp1.mcap, ...).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Hand target of the planar-arm part of `--core`, "x,y" in metres (the arm reaches 1.8 m).
    #[arg(long, default_value = "1.0,0.9", value_parser = parse_point, allow_hyphen_values = true)]
    pub target: [f64; 2],
    #[command(flatten)]
    pub ns: Ns,
}

fn parse_point(s: &str) -> Result<[f64; 2], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{s}`: {e}; expected two numbers \"x,y\""))?;
    match v.as_slice() {
        [x, y] if x.is_finite() && y.is_finite() => Ok([*x, *y]),
        _ => Err(format!("`{s}`: expected two finite numbers \"x,y\"")),
    }
}

/// `demo`.
pub fn demo(args: &DemoArgs, out: &mut dyn Write, log: &mut dyn Write) -> Result<()> {
    if args.core {
        return skillfield_experiments::tour::run(args.target, out);
    }
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        anyhow::bail!("--timeout must be a number of seconds > 0");
    }
    let o = DemoOptions {
        out: args.out.clone(),
        targets: args.targets,
        seed: args.seed,
        sweep: args.sweep,
        timeout: crate::seconds(args.timeout),
        fig5_units: args.fig5_units,
        record: args.record.clone(),
        namespace: args.ns.namespace.clone(),
    };
    let bar = crate::progress::Bar::new();
    skillfield_experiments::demo::run(&o, out, log, &|w, d, t| bar.report(w, d, t))
}
