//! `skillfield margins`: the joint-limit margins of reached and selected postures against the
//! limit, the best margin of any posture that reaches each target exactly (Exp. 2's measure).
//!
//! The limit comes from [`skillfield_kinematics::best_margin`], a constrained optimisation on
//! the robot's true kinematics: an oracle of the evaluation, like `reach`'s error column. No
//! skill and no arbiter uses it.

use anyhow::{Context, Result, bail};
use skillfield_client::{ReachRow, quantile};
use skillfield_experiments::margins::{Limits, Row, fraction, rows, timing};
use skillfield_kinematics::Robot;
use std::io::Write;
use std::path::PathBuf;

/// Options of `skillfield margins`.
#[derive(Debug, Clone, clap::Args)]
pub struct MarginsArgs {
    /// Robot file (its true kinematics and limits).
    #[arg(long, default_value = "config/robots/icub_right_arm.toml")]
    pub robot: PathBuf,
    /// A results CSV written by `reach` (repeatable): its reached (`<joint>`) and selected
    /// (`selected_<joint>`) postures are compared with the limit of each row's target.
    #[arg(long = "results")]
    pub results: Vec<PathBuf>,
    /// A targets CSV (columns `x,y,z`, or `target_x,target_y,target_z`): the limit per target,
    /// without results.
    #[arg(long)]
    pub targets: Option<PathBuf>,
    /// Write one row per target and results row: file, target, limit, reached and selected
    /// margin (NaN where there is none).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The arm's joint speed limit (rad/s; the systems' `[simulator] max_velocity`): the
    /// minimum-time move of a target is its largest joint distance from `start_<joint>` to
    /// the final posture over it.
    #[arg(long, default_value_t = 1.5)]
    pub max_velocity: f64,
}

/// The targets of a targets CSV (`x,y,z`, as `reach` takes them) or of a results CSV of
/// `reach` (`target_x,target_y,target_z`).
fn read_targets(path: &std::path::Path) -> Result<Vec<[f64; 3]>> {
    let header = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    if header
        .lines()
        .next()
        .is_some_and(|h| h.split(',').any(|c| c.trim() == "target_x"))
    {
        return Ok(skillfield_client::read_csv(path)?
            .iter()
            .map(|r| r.target)
            .collect());
    }
    let d = skillfield_skill::Dataset::read_csv(path)?;
    let cols = [
        d.require_column("x")?,
        d.require_column("y")?,
        d.require_column("z")?,
    ];
    Ok((0..d.rows()).map(|i| cols.map(|c| d.row(i)[c])).collect())
}

/// `skillfield margins`.
pub fn margins(args: &MarginsArgs, out: &mut dyn Write) -> Result<()> {
    if args.results.is_empty() && args.targets.is_none() {
        bail!("give --results (CSV files written by `reach`) or --targets (a targets CSV)");
    }
    let robot = Robot::load(&args.robot)?;
    let mut limits = Limits::new(&robot);
    let mut table: Vec<(String, Vec<Row>)> = Vec::new();
    let mut targets: Vec<[f64; 3]> = Vec::new();
    if let Some(t) = &args.targets {
        targets.extend(read_targets(t)?);
    }
    let files: Vec<Vec<ReachRow>> = args
        .results
        .iter()
        .map(|p| skillfield_client::read_csv(p))
        .collect::<Result<_, _>>()?;
    for (p, r) in args.results.iter().zip(&files) {
        let rs = rows(&robot, &mut limits, r).with_context(|| p.display().to_string())?;
        targets.extend(rs.iter().map(|x| x.0));
        table.push((p.display().to_string(), rs));
    }
    if targets.is_empty() {
        let files: Vec<String> = args
            .targets
            .iter()
            .chain(&args.results)
            .map(|p| p.display().to_string())
            .collect();
        bail!("no targets: {} hold no rows", files.join(", "));
    }
    let mut lims = Vec::new();
    for t in &targets {
        lims.push(limits.of(*t)?);
    }
    let reachable: Vec<f64> = lims.iter().flatten().copied().collect();
    let mean_limit = if reachable.is_empty() {
        "none (no target is reachable)".to_string()
    } else {
        format!(
            "{:.3}",
            reachable.iter().sum::<f64>() / reachable.len() as f64
        )
    };
    writeln!(
        out,
        "targets: {} ({} reachable within 0.1 mm inside the limits); mean limit {mean_limit} (the best joint-limit margin of any posture that reaches the target, by constrained optimisation on {}'s true kinematics)",
        targets.len(),
        reachable.len(),
        robot.name()
    )?;
    if !table.is_empty() {
        writeln!(
            out,
            "\n| results | rows | mean margin reached | of the limit | mean margin at the selection | of the limit |"
        )?;
        writeln!(out, "|---|---|---|---|---|---|")?;
        for (name, rs) in &table {
            let (_, reached, rf) = fraction(rs.iter().map(|r| (r.2, r.1)));
            let (_, selected, sf) = fraction(rs.iter().map(|r| (r.3, r.1)));
            writeln!(
                out,
                "| {name} | {} | {reached:.3} | {rf:.2} | {selected:.3} | {sf:.2} |",
                rs.len()
            )?;
        }
    }
    if !(args.max_velocity.is_finite() && args.max_velocity > 0.0) {
        bail!("--max-velocity must be > 0");
    }
    timing_table(&robot, &args.results, &files, args.max_velocity, out)?;
    if let Some(path) = &args.out {
        let without_results = targets.len() - table.iter().map(|x| x.1.len()).sum::<usize>();
        let given = args
            .targets
            .as_ref()
            .map(|tp| (tp, &targets[..without_results], &lims[..without_results]));
        write_rows(path, given, &table)?;
    }
    Ok(())
}

/// The reach and time of the results files that have `reach`'s columns for them.
fn timing_table(
    robot: &Robot,
    paths: &[PathBuf],
    files: &[Vec<ReachRow>],
    max_velocity: f64,
    out: &mut dyn Write,
) -> Result<()> {
    // The reach and time of the files that have `reach`'s columns for them.
    let mut timed = Vec::new();
    for (p, r) in paths.iter().zip(files) {
        timed.push((p, timing(robot, r, max_velocity)?));
    }
    if !timed.is_empty() {
        writeln!(
            out,
            "\nReach and time (minimum-time move: the largest joint distance from `start_<joint>` to the final posture / {} rad/s; `seconds` includes the settle test's window, `arrived_s` is when the hand came within 1 mm of where it ends; walk: the largest joint distance from the selection to the final posture):\n",
            max_velocity
        )?;
        writeln!(
            out,
            "| results | converged | median error | p95 error | median seconds | median minimum time | seconds / minimum (median, p90) | arrived / minimum (median, p90) | walk rad (median, p90) |"
        )?;
        writeln!(out, "|---|---|---|---|---|---|---|---|---|")?;
        for (p, t) in &timed {
            writeln!(
                out,
                "| {} | {:.0} % | {:.3} mm | {:.3} mm | {:.3} s | {:.3} s | {:.2}, {:.2} | {:.2}, {:.2} | {:.3}, {:.3} |",
                p.display(),
                100.0 * t.converged as f64 / t.rows.max(1) as f64,
                quantile(&t.errors, 0.5) * 1e3,
                quantile(&t.errors, 0.95) * 1e3,
                quantile(&t.seconds, 0.5),
                quantile(&t.min_time, 0.5),
                quantile(&t.seconds_ratio, 0.5),
                quantile(&t.seconds_ratio, 0.9),
                quantile(&t.arrived_ratio, 0.5),
                quantile(&t.arrived_ratio, 0.9),
                quantile(&t.walk, 0.5),
                quantile(&t.walk, 0.9),
            )?;
        }
    }
    Ok(())
}

/// The targets of `--targets` (their file, the targets, their limits).
type Given<'a> = (&'a PathBuf, &'a [[f64; 3]], &'a [Option<f64>]);

/// `--out`: one row per target (of `--targets`, with their limits) and per results row.
fn write_rows(
    path: &std::path::Path,
    given: Option<Given<'_>>,
    table: &[(String, Vec<Row>)],
) -> Result<()> {
    let fmt = |v: Option<f64>| v.map_or("NaN".to_string(), |v| format!("{v:.6}"));
    let mut text = String::from("file,target_x,target_y,target_z,limit,reached,selected\n");
    let mut line = |file: &str, t: [f64; 3], r: &Row| {
        text.push_str(&format!(
            "{file},{},{},{},{},{},{}\n",
            t[0],
            t[1],
            t[2],
            fmt(r.1),
            fmt(r.2),
            fmt(r.3)
        ));
    };
    if let Some((tp, targets, lims)) = given {
        for (t, l) in targets.iter().zip(lims) {
            line(&tp.display().to_string(), *t, &(*t, *l, None, None));
        }
    }
    for (name, rs) in table {
        for r in rs {
            line(name, r.0, r);
        }
    }
    skillfield_skill::atomic::write_atomic(path, |w| w.write_all(text.as_bytes()))
        .with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(())
}
