//! `skillfield fk` and `skillfield babble`: the robot's true kinematics, offline.
//!
//! These two commands play the simulator's part outside the running system: they are the only
//! commands that evaluate the forward kinematics. Skills learn from the datasets they write.

use crate::progress;
use anyhow::{Context, Result, bail};
use rand::{Rng, SeedableRng, rngs::StdRng};
use skillfield_kinematics::Robot;
use skillfield_skill::Dataset;
use std::io::Write;
use std::path::PathBuf;

/// Options of `skillfield fk`.
#[derive(Debug, Clone, clap::Args)]
pub struct FkArgs {
    /// Robot file (TOML, e.g. config/robots/icub_right_arm.toml).
    #[arg(long)]
    pub robot: PathBuf,
    /// CSV of postures: a header of the robot's learned joint names in chain order (radians).
    #[arg(long, conflicts_with = "joints", required_unless_present = "joints")]
    pub input: Option<PathBuf>,
    /// One posture: the learned joints' values in chain order, "v1,v2,..." (radians).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub joints: Option<Vec<f64>>,
}

/// Options of `skillfield babble`.
#[derive(Debug, Clone, clap::Args)]
#[command(group(clap::ArgGroup::new("mode").required(true).args(["grid", "random"])))]
pub struct BabbleArgs {
    /// Robot file (TOML).
    #[arg(long)]
    pub robot: PathBuf,
    /// A regular grid of this many values per joint, limits included (N^joints postures).
    #[arg(long, value_parser = clap::value_parser!(u32).range(2..))]
    pub grid: Option<u32>,
    /// This many postures drawn uniformly inside the joint limits.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub random: Option<u64>,
    /// Seed of the random postures.
    #[arg(long, default_value_t = 0, requires = "random")]
    pub seed: u64,
    /// Output CSV: the joints by name, then x,y,z (m) and quality.
    #[arg(long)]
    pub out: PathBuf,
}

/// `fk`: joints in, joints plus hand position out, as CSV on stdout.
pub fn fk(args: &FkArgs, out: &mut dyn Write) -> Result<()> {
    let robot = Robot::load(&args.robot)?;
    let names: Vec<String> = robot.joint_names().iter().map(|s| s.to_string()).collect();
    let postures = match (&args.input, &args.joints) {
        (Some(path), _) => {
            let data = Dataset::read_csv(path)?;
            if data.columns() != names.as_slice() {
                let missing: Vec<&String> = names
                    .iter()
                    .filter(|n| !data.columns().contains(n))
                    .collect();
                let unknown: Vec<&String> = data
                    .columns()
                    .iter()
                    .filter(|c| !names.contains(c))
                    .collect();
                let mut why = Vec::new();
                if !missing.is_empty() {
                    why.push(format!("missing columns {missing:?}"));
                }
                if !unknown.is_empty() {
                    why.push(format!("unknown columns {unknown:?}"));
                }
                if why.is_empty() {
                    why.push("columns out of chain order".into());
                }
                bail!(
                    "{}: line 1: {}; the header must be the robot's learned joints in chain order: {}",
                    path.display(),
                    why.join(", "),
                    names.join(",")
                );
            }
            data
        }
        (None, Some(q)) => {
            let mut d = Dataset::new(names.clone(), "--joints");
            if q.len() != names.len() {
                bail!(
                    "--joints: {} values given, {} has {} learned joints ({})",
                    q.len(),
                    robot.name(),
                    names.len(),
                    names.join(",")
                );
            }
            if let Some((k, v)) = q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                bail!("--joints: {} = {v} is not finite", names[k]);
            }
            d.push_row(q);
            d
        }
        (None, None) => bail!("give --input FILE or --joints v1,v2,..."),
    };
    writeln!(out, "{},x,y,z", names.join(","))?;
    for i in 0..postures.rows() {
        let q = postures.row(i);
        let p = robot
            .hand_position(q)
            .with_context(|| format!("{}: row {}", postures.source(), i + 1))?;
        let joints: Vec<String> = q.iter().map(|v| format!("{v:?}")).collect();
        writeln!(
            out,
            "{},{:.15},{:.15},{:.15}",
            joints.join(","),
            p[0],
            p[1],
            p[2]
        )?;
    }
    Ok(())
}

/// Posture `i` (row-major, the last joint fastest) of the regular grid of `n` values per
/// joint between `limits`, into `q`; the end points are the limits exactly.
pub(crate) fn grid_posture(limits: &[(f64, f64)], n: u64, i: u64, q: &mut [f64]) {
    let mut rest = i;
    for k in (0..limits.len()).rev() {
        let idx = rest % n;
        rest /= n;
        let (lo, hi) = limits[k];
        q[k] = if idx + 1 == n {
            hi
        } else {
            lo + (hi - lo) * idx as f64 / (n - 1) as f64
        };
    }
}

/// Samples postures of `robot` (a grid of `grid` values per joint, limits included, or `random`
/// uniform postures from `seed`) and records joints, hand position and posture quality.
pub fn babble_dataset(
    robot: &Robot,
    grid: Option<u32>,
    random: Option<u64>,
    seed: u64,
    source: &str,
) -> Result<Dataset> {
    let limits = robot.limits();
    let dof = robot.dof();
    let mut columns: Vec<String> = robot.joint_names().iter().map(|s| s.to_string()).collect();
    columns.extend(["x", "y", "z", "quality"].map(String::from));
    let mut data = Dataset::new(columns, source);
    let total: u64 = match (grid, random) {
        (Some(n), _) => (n as u64)
            .checked_pow(dof as u32)
            .filter(|&t| t <= 100_000_000)
            .with_context(|| format!("grid {n}: {n}^{dof} postures is too many"))?,
        (None, Some(n)) => n,
        (None, None) => bail!("give a grid size or a number of random postures"),
    };
    let bar = progress::bar(total, "babbling");
    let mut rng = StdRng::seed_from_u64(seed);
    let mut q = vec![0.0; dof];
    let mut row = Vec::with_capacity(dof + 4);
    for i in 0..total {
        match grid {
            Some(n) => grid_posture(&limits, n as u64, i, &mut q),
            None => {
                for (v, (lo, hi)) in q.iter_mut().zip(&limits) {
                    *v = rng.random_range(*lo..=*hi);
                }
            }
        }
        let p = robot.hand_position(&q)?;
        row.clear();
        row.extend_from_slice(&q);
        row.extend_from_slice(&p);
        row.push(robot.quality(&q)?);
        data.push_row(&row);
        if i % 1024 == 0 {
            bar.set_position(i);
        }
    }
    bar.finish_and_clear();
    Ok(data)
}

/// `babble`: sample postures, record joints, hand position and posture quality.
pub fn babble(args: &BabbleArgs, log: &mut dyn Write) -> Result<()> {
    let robot = Robot::load(&args.robot)?;
    let data = babble_dataset(
        &robot,
        args.grid,
        args.random,
        args.seed,
        &args.out.display().to_string(),
    )?;
    data.write_csv_atomic(&args.out)?;
    writeln!(
        log,
        "babbled {} postures of {} ({}) into {}",
        data.rows(),
        robot.name(),
        match args.grid {
            Some(n) => format!("grid of {n} per joint"),
            None => format!("uniform random, seed {}", args.seed),
        },
        args.out.display()
    )?;
    Ok(())
}
