//! `skillfield margins`: the joint-limit margins of reached and selected postures against the
//! limit, the best margin of any posture that reaches each target exactly (Exp. 2's measure).
//!
//! The limit comes from [`skillfield_kinematics::best_margin`], a constrained optimisation on
//! the robot's true kinematics: an oracle of the evaluation, like `reach`'s error column. No
//! skill and no arbiter uses it.

use anyhow::{Context, Result, bail};
use skillfield_client::{ReachRow, ReachStatus};
use skillfield_kinematics::{OracleOptions, Robot, best_margin};
use std::collections::HashMap;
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

/// A results file's reach and timing, per row where the columns exist.
#[derive(Debug, Default)]
pub struct Timing {
    /// Rows.
    pub rows: usize,
    /// Rows with status `converged`.
    pub converged: usize,
    /// Hand errors (m).
    pub errors: Vec<f64>,
    /// `seconds` (s, including the settle test's window).
    pub seconds: Vec<f64>,
    /// The minimum-time move (s) of each row with `start_<joint>` columns.
    pub min_time: Vec<f64>,
    /// `seconds` / minimum time.
    pub seconds_ratio: Vec<f64>,
    /// `arrived_s` / minimum time.
    pub arrived_ratio: Vec<f64>,
    /// Largest joint distance (rad) between the selection and the final posture.
    pub walk: Vec<f64>,
}

/// Moves shorter than this (s) give no time ratio (the arm hardly had to move).
const SHORTEST_MOVE_S: f64 = 0.02;

/// The reach and timing of `reach`'s rows.
pub fn timing(robot: &Robot, results: &[ReachRow], max_velocity: f64) -> Result<Timing> {
    let largest = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let mut t = Timing {
        rows: results.len(),
        ..Timing::default()
    };
    for r in results {
        let fin = posture_of(robot, r)?;
        if r.status == ReachStatus::Converged {
            t.converged += 1;
        }
        t.errors.push(r.error_m);
        t.seconds.push(r.seconds);
        if r.selected.iter().all(|v| v.is_finite()) {
            t.walk.push(largest(&r.selected, &fin));
        }
        let min = largest(&r.start, &fin) / max_velocity;
        if min.is_finite() {
            t.min_time.push(min);
            if min >= SHORTEST_MOVE_S {
                t.seconds_ratio.push(r.seconds / min);
                t.arrived_ratio.push(r.arrived_s / min);
            }
        }
    }
    Ok(t)
}

/// A row's final posture, checked against the robot's joints (names and order).
fn posture_of(robot: &Robot, r: &ReachRow) -> Result<Vec<f64>> {
    let names = robot.joint_names();
    let have: Vec<&str> = r.joints.iter().map(|(j, _)| j.as_str()).collect();
    if have != names {
        bail!(
            "the results' joints {have:?} are not {}'s learned joints {names:?}",
            robot.name()
        );
    }
    Ok(r.posture())
}

/// The `p`-quantile (0..1, nearest rank) of `v`; NaN when empty.
pub fn quantile(v: &[f64], p: f64) -> f64 {
    let mut v: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let k = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[k]
}

/// The limits of Exp. 2's targets, computed once per distinct target.
pub struct Limits<'a> {
    robot: &'a Robot,
    opts: OracleOptions,
    cache: HashMap<[u64; 3], Option<f64>>,
}

impl<'a> Limits<'a> {
    /// Limits on `robot`.
    pub fn new(robot: &'a Robot) -> Self {
        Self {
            robot,
            opts: OracleOptions::default(),
            cache: HashMap::new(),
        }
    }

    /// The best joint-limit margin of a posture that puts the hand on `target` (within 0.1
    /// mm); `None` if no posture inside the limits reaches it.
    pub fn of(&mut self, target: [f64; 3]) -> Result<Option<f64>> {
        let key = target.map(f64::to_bits);
        if let Some(v) = self.cache.get(&key) {
            return Ok(*v);
        }
        let v = best_margin(self.robot, target, &self.opts)?.map(|b| b.margin);
        self.cache.insert(key, v);
        Ok(v)
    }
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

/// Margins of one results file, per row: (target, limit, reached margin, selected margin);
/// a posture with a NaN (no selection) gives `None`.
pub type Row = ([f64; 3], Option<f64>, Option<f64>, Option<f64>);

/// The margins and limits of `reach`'s rows.
pub fn rows(robot: &Robot, limits: &mut Limits<'_>, results: &[ReachRow]) -> Result<Vec<Row>> {
    let margin = |q: &[f64]| -> Result<Option<f64>> {
        Ok(if q.iter().all(|x| x.is_finite()) {
            Some(robot.limit_margin(q)?)
        } else {
            None
        })
    };
    let mut out = Vec::with_capacity(results.len());
    for r in results {
        let fin = posture_of(robot, r)?;
        out.push((
            r.target,
            limits.of(r.target)?,
            margin(&fin)?,
            margin(&r.selected)?,
        ));
    }
    Ok(out)
}

/// Mean of `a` over the rows where both `a` and `b` exist, and its ratio to the mean of `b`
/// there.
pub fn fraction(pairs: impl Iterator<Item = (Option<f64>, Option<f64>)>) -> (usize, f64, f64) {
    let (mut n, mut sa, mut sb) = (0usize, 0.0, 0.0);
    for (a, b) in pairs {
        if let (Some(a), Some(b)) = (a, b) {
            n += 1;
            sa += a;
            sb += b;
        }
    }
    let mean = if n > 0 { sa / n as f64 } else { f64::NAN };
    (n, mean, if sb > 0.0 { sa / sb } else { f64::NAN })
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
    // The reach and time of the files that have `reach`'s columns for them.
    let mut timed = Vec::new();
    for (p, r) in args.results.iter().zip(&files) {
        timed.push((p, timing(&robot, r, args.max_velocity)?));
    }
    if !timed.is_empty() {
        writeln!(
            out,
            "\nReach and time (minimum-time move: the largest joint distance from `start_<joint>` to the final posture / {} rad/s; `seconds` includes the settle test's window, `arrived_s` is when the hand came within 1 mm of where it ends; walk: the largest joint distance from the selection to the final posture):\n",
            args.max_velocity
        )?;
        writeln!(
            out,
            "| results | converged | median error | p95 error | median seconds | median minimum time | seconds / minimum (median, p90) | arrived / minimum (median, p90) | walk rad (median, p90) |"
        )?;
        writeln!(out, "|---|---|---|---|---|---|---|---|---|")?;
        for (p, t) in &timed {
            let q = |v: &[f64], p: f64| quantile(v, p);
            writeln!(
                out,
                "| {} | {:.0} % | {:.3} mm | {:.3} mm | {:.3} s | {:.3} s | {:.2}, {:.2} | {:.2}, {:.2} | {:.3}, {:.3} |",
                p.display(),
                100.0 * t.converged as f64 / t.rows.max(1) as f64,
                q(&t.errors, 0.5) * 1e3,
                q(&t.errors, 0.95) * 1e3,
                q(&t.seconds, 0.5),
                q(&t.min_time, 0.5),
                q(&t.seconds_ratio, 0.5),
                q(&t.seconds_ratio, 0.9),
                q(&t.arrived_ratio, 0.5),
                q(&t.arrived_ratio, 0.9),
                q(&t.walk, 0.5),
                q(&t.walk, 0.9),
            )?;
        }
    }
    if let Some(path) = &args.out {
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
        if let Some(tp) = &args.targets {
            for (t, l) in targets
                .iter()
                .zip(&lims)
                .take(targets.len() - table.iter().map(|x| x.1.len()).sum::<usize>())
            {
                line(&tp.display().to_string(), *t, &(*t, *l, None, None));
            }
        }
        for (name, rs) in &table {
            for r in rs {
                line(name, r.0, r);
            }
        }
        skillfield_skill::atomic::write_atomic(path, |w| w.write_all(text.as_bytes()))
            .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    Ok(())
}
