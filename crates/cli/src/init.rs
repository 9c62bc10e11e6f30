//! `init`: a robot file, skills and a system for an arm from its URDF
//! ([`skillfield_launch::init`]).

use anyhow::Result;
use clap::Args;
use skillfield_launch::init::{
    InitOptions, parse_assignments, parse_bytes, parse_hand_units, parse_joint_units, parse_ranges,
    parse_xyz,
};
use skillfield_skill::Storage;
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `init`.
#[derive(Debug, Args)]
pub struct InitArgs {
    /// The arm's URDF (a mesh-free one is enough: only joints and links are read).
    #[arg(long)]
    pub urdf: PathBuf,
    /// The chain's root link (the base frame of hand positions).
    #[arg(long)]
    pub root: String,
    /// The chain's tip link (the hand, unless --tip-offset moves it).
    #[arg(long)]
    pub tip: String,
    /// Directory to write robot.toml, skills/reach.toml, skills/joint_limits.toml and
    /// system.toml into.
    #[arg(long)]
    pub out: PathBuf,
    /// A tool point X,Y,Z (m) in the tip frame; use the `=` form for negative values
    /// (`--tip-offset=0,0,-0.1`).
    #[arg(long, value_name = "X,Y,Z")]
    pub tip_offset: Option<String>,
    /// The learned joints, in chain order (default: every movable joint that moves the hand).
    #[arg(long, value_name = "A,B,...", value_delimiter = ',')]
    pub joints: Option<Vec<String>>,
    /// Values (rad) of joints that are not learned (default 0, or the middle of their limits
    /// where 0 is outside).
    #[arg(long, value_name = "J=V[,J=V...]")]
    pub hold: Option<String>,
    /// Units per learned joint: N for all, or J=N,... (default 10, fewer where the weights
    /// would not fit --memory-budget).
    #[arg(long, value_name = "N|J=N,...")]
    pub units: Option<String>,
    /// The hand field: N units per axis, X,Y,Z units, or a spacing such as 50mm (default:
    /// from the babbled samples' density over the workspace).
    #[arg(long, value_name = "N|X,Y,Z|SPACING")]
    pub hand_units: Option<String>,
    /// Learned ranges J=LO:HI,... (rad): they bound the babbling and the motor field
    /// (default: the URDF limits, cut to [-pi, pi] where they span more than a turn; the
    /// simulator keeps the URDF limits).
    #[arg(long, value_name = "J=LO:HI[,...]", allow_hyphen_values = true)]
    pub range: Option<String>,
    /// The robot's name (default: the URDF file's name).
    #[arg(long)]
    pub name: Option<String>,
    /// Memory of the largest process, training included (e.g. 4GiB, 1500M).
    #[arg(long, default_value = "4GiB")]
    pub memory_budget: String,
    /// How the skills keep their networks: `weights`, or `samples` (the babbled samples; for
    /// arms whose weights would not fit). Default: samples from 6 learned joints on.
    #[arg(long, value_name = "weights|samples")]
    pub storage: Option<String>,
    /// Replace --out if it exists.
    #[arg(long)]
    pub force: bool,
}

impl InitArgs {
    /// The library's options, every value checked (errors name the flag).
    pub fn options(&self) -> Result<InitOptions> {
        Ok(InitOptions {
            urdf: self.urdf.clone(),
            root: self.root.clone(),
            tip: self.tip.clone(),
            out: self.out.clone(),
            tip_offset: self
                .tip_offset
                .as_deref()
                .map(|s| parse_xyz("tip-offset", s))
                .transpose()?,
            joints: self.joints.clone(),
            hold: self
                .hold
                .as_deref()
                .map(|s| parse_assignments("hold", s))
                .transpose()?
                .unwrap_or_default(),
            units: self
                .units
                .as_deref()
                .map(|s| parse_joint_units("units", s))
                .transpose()?,
            hand: self
                .hand_units
                .as_deref()
                .map(|s| parse_hand_units("hand-units", s))
                .transpose()?,
            ranges: self
                .range
                .as_deref()
                .map(|s| parse_ranges("range", s))
                .transpose()?
                .unwrap_or_default(),
            name: self.name.clone(),
            memory_budget: parse_bytes("memory-budget", &self.memory_budget)?,
            storage: match self.storage.as_deref() {
                None => None,
                Some("weights") => Some(Storage::Weights),
                Some("samples") => Some(Storage::Samples),
                Some(other) => anyhow::bail!("--storage `{other}`: `weights` or `samples`"),
            },
            force: self.force,
        })
    }
}

/// `init`: writes the files and says what it chose and what to run next.
pub fn init(args: &InitArgs, out: &mut dyn Write) -> Result<()> {
    let opts = args.options()?;
    let bar = crate::progress::Bar::new();
    let r = skillfield_launch::init::init(&opts, &|w, d, t| bar.report(w, d, t))?;
    writeln!(out, "{}: {} learned joints", r.name, r.learned.len())?;
    for (j, u, (lo, hi)) in &r.learned {
        writeln!(out, "  learned {j}: {u} units over [{lo:.4}, {hi:.4}] rad")?;
    }
    for (j, v, why) in &r.held {
        writeln!(out, "  held    {j} = {v:.4} rad ({why})")?;
    }
    let axes = ["x", "y", "z"];
    for (d, (u, (lo, hi))) in r.hand.iter().enumerate() {
        writeln!(
            out,
            "  hand {}: {u} units over [{lo:.3}, {hi:.3}] m ({:.1} mm apart)",
            axes[d],
            r.spacing[d] * 1e3
        )?;
    }
    match r.storage {
        Storage::Weights => writeln!(
            out,
            "  a reachable point is at most {:.1} mm from a babbled sample (p99); about {:.2e} \
             non-zero weights, {:.2} GB at the largest process's peak",
            r.nearest_p99 * 1e3,
            r.weights as f64,
            r.peak_bytes as f64 / 1e9
        )?,
        Storage::Samples => {
            writeln!(
                out,
                "  the skills keep their babbled samples (storage = \"samples\"), {:.2} GB at the training's peak",
                r.peak_bytes as f64 / 1e9
            )?;
            if let Some(h) = r.manifold_held.filter(|h| h.is_finite()) {
                writeln!(
                    out,
                    "  the hand spacing holds {:.1} % of the oracle's solutions of 16 targets within a grid step",
                    100.0 * h
                )?;
            }
        }
    }
    for f in &r.files {
        writeln!(out, "wrote {}", f.display())?;
    }
    writeln!(out, "next:")?;
    for c in &r.next {
        writeln!(out, "  {c}")?;
    }
    Ok(())
}
