//! `skillfield fk` and `skillfield babble`: the robot's true kinematics, offline.
//!
//! These two commands play the simulator's part outside the running system: they are the only
//! commands that evaluate the forward kinematics. Skills learn from the datasets they write.

use anyhow::{Context, Result, bail};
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
    /// A regular grid of this many values per joint, the ends of the learned ranges
    /// included (N^joints postures).
    #[arg(long, value_parser = clap::value_parser!(u32).range(2..))]
    pub grid: Option<u32>,
    /// This many postures drawn uniformly inside the learned ranges (the joint limits unless
    /// the robot file narrows them).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub random: Option<u64>,
    /// Seed of the random postures.
    #[arg(long, default_value_t = 0, requires = "random")]
    pub seed: u64,
    /// Output CSV: the joints by name, then x,y,z (m) and quality.
    #[arg(long)]
    pub out: PathBuf,
    /// Write only the hand positions (x,y,z): reachable targets for `reach --targets`.
    #[arg(long)]
    pub targets: bool,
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

/// `babble`: sample postures, record joints, hand position and posture quality.
pub fn babble(args: &BabbleArgs, log: &mut dyn Write) -> Result<()> {
    let robot = Robot::load(&args.robot)?;
    let bar = crate::progress::Bar::new();
    let data = skillfield_launch::babble_dataset(
        &robot,
        args.grid,
        args.random,
        args.seed,
        &args.out.display().to_string(),
        &|w, d, t| bar.report(w, d, t),
    )?;
    let data = if args.targets {
        let cols = [
            data.require_column("x")?,
            data.require_column("y")?,
            data.require_column("z")?,
        ];
        let mut hand = skillfield_skill::Dataset::new(
            ["x", "y", "z"].map(String::from).to_vec(),
            data.source(),
        );
        for i in 0..data.rows() {
            let r = data.row(i);
            hand.push_row(&cols.map(|c| r[c]));
        }
        hand
    } else {
        data
    };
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
