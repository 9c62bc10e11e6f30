//! `skillfield train`, `inspect` and `query`: skill files offline.

use crate::progress;
use anyhow::{Context, Result, bail};
use skillfield_population::FieldSpec;
use skillfield_skill::{Dataset, Relation, Skill, SkillSpec, Target, file};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// Options of `skillfield train`.
#[derive(Debug, Clone, clap::Args)]
pub struct TrainArgs {
    /// Skill spec (TOML, e.g. config/skills/icub_kinematics.toml).
    #[arg(long)]
    pub skill: PathBuf,
    /// Training data (CSV with the columns the spec names, e.g. from `skillfield babble`).
    #[arg(long)]
    pub data: PathBuf,
    /// Skill file to write (written atomically).
    #[arg(long)]
    pub out: PathBuf,
}

/// Options of `skillfield inspect`.
#[derive(Debug, Clone, clap::Args)]
pub struct InspectArgs {
    /// Skill file.
    pub file: PathBuf,
}

/// Options of `skillfield query`.
#[derive(Debug, Clone, clap::Args)]
pub struct QueryArgs {
    /// Skill file.
    pub file: PathBuf,
    /// A constrained field and its value, FIELD=v1,v2,... or FIELD>=v1,v2,... (at or above
    /// the values); repeat for several fields.
    #[arg(long, required = true, value_parser = Target::parse, allow_hyphen_values = true)]
    pub given: Vec<Target>,
    /// The field to retrieve.
    #[arg(long)]
    pub want: String,
    /// Draw the retrieved activation into this PNG (2-D slices through the strongest unit).
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// `train`.
pub fn train(args: &TrainArgs, out: &mut dyn Write) -> Result<()> {
    let (spec, text) = SkillSpec::load(&args.skill)?;
    let data = Dataset::read_csv(&args.data)?;
    let bar = progress::Bar::new();
    let start = Instant::now();
    let (skill, report) = skillfield_skill::train(
        &spec,
        &text,
        &args.skill.display().to_string(),
        &data,
        &|done, rows| bar.report("training", done as u64, rows as u64),
    )?;
    drop(bar);
    let took = start.elapsed();
    let bytes = file::save(&skill, &args.out)?;
    writeln!(
        out,
        "skill `{}` trained from {}",
        skill.meta.name,
        data.source()
    )?;
    writeln!(out, "  samples            {}", report.samples)?;
    if let Some(net) = skill.net.weights() {
        let s = net.stats();
        writeln!(out, "  non-zero weights   {}", s.nnz)?;
        writeln!(
            out,
            "  of all possible    {:.4} % of {}",
            100.0 * s.fraction,
            s.possible
        )?;
    } else {
        writeln!(
            out,
            "  kept as            its samples (storage = \"samples\")"
        )?;
    }
    let bytes_kept = skill.net.bytes();
    writeln!(
        out,
        "  network memory     {} bytes ({:.1} MB)",
        bytes_kept,
        bytes_kept as f64 / 1e6
    )?;
    writeln!(out, "  training time      {:.3} s", took.as_secs_f64())?;
    writeln!(
        out,
        "  wrote              {} ({} bytes)",
        args.out.display(),
        bytes
    )?;
    Ok(())
}

fn describe_field(f: &FieldSpec, motor: bool) -> String {
    let dims: Vec<String> = f
        .dims()
        .iter()
        .map(|d| format!("{} [{:.6}, {:.6}] x{}", d.name, d.lo, d.hi, d.units))
        .collect();
    format!(
        "{}{}: {} units, sigma {} grid steps, cut-off {}, hash {:016x}\n      {}",
        f.name(),
        if motor { " (motor)" } else { "" },
        f.units(),
        f.sigma(),
        f.cutoff(),
        f.stable_hash(),
        dims.join("\n      ")
    )
}

/// `inspect`.
pub fn inspect(args: &InspectArgs, out: &mut dyn Write) -> Result<()> {
    let start = Instant::now();
    let skill = file::load(&args.file)?;
    let load = start.elapsed();
    let size = std::fs::metadata(&args.file)
        .with_context(|| format!("{}: cannot stat", args.file.display()))?
        .len();
    let m = &skill.meta;
    writeln!(out, "skill `{}`: {}", m.name, m.description)?;
    writeln!(
        out,
        "  file         {} ({} bytes, format version {}, loaded in {:.3} s)",
        args.file.display(),
        size,
        file::FORMAT_VERSION,
        load.as_secs_f64()
    )?;
    writeln!(out, "  fields")?;
    for f in skill.net.fields() {
        writeln!(out, "    {}", describe_field(f, f.name() == m.motor))?;
    }
    match skill.net.weights() {
        Some(net) => {
            let s = net.stats();
            let row = &net.fields()[net.options().row_field];
            writeln!(
                out,
                "  weights      {} non-zero = {:.4} % of {} possible; {} bytes ({:.1} MB); rows = units of `{}`",
                s.nnz,
                100.0 * s.fraction,
                s.possible,
                s.total_bytes(),
                s.total_bytes() as f64 / 1e6,
                row.name()
            )?;
        }
        None => writeln!(
            out,
            "  samples      {} kept (storage = \"samples\"), {} bytes ({:.1} MB) with their indices",
            skill.net.sample_store().map_or(0, |n| n.samples()),
            skill.net.bytes(),
            skill.net.bytes() as f64 / 1e6
        )?,
    }
    writeln!(
        out,
        "  trained on   {} ({} samples, data hash {:016x}, {:.3} s)",
        m.data_source, m.samples, m.data_hash, m.train_seconds
    )?;
    Ok(())
}

/// Summary of a retrieved activation: its separate regions and their decoded values.
pub fn summarize(field: &FieldSpec, act: &[f32], out: &mut dyn Write) -> Result<()> {
    let active = act.iter().filter(|&&a| a > 0.0).count();
    let max = act.iter().copied().fold(0.0, f32::max);
    let regions = field.regions(act, 0.5);
    writeln!(
        out,
        "field `{}`: {} of {} units active, maximum {:.3}, {} separate region(s) above half the maximum",
        field.name(),
        active,
        field.units(),
        max,
        regions.len()
    )?;
    if regions.is_empty() {
        writeln!(out, "no solution: the query activates nothing")?;
        return Ok(());
    }
    let names: Vec<&str> = field.dims().iter().map(|d| d.name.as_str()).collect();
    writeln!(
        out,
        "{:>6}  {:>5}  {:>6}  decoded value (Eq. 17 over the region): {}",
        "region",
        "units",
        "peak",
        names.join(", ")
    )?;
    let mut order: Vec<usize> = (0..regions.len()).collect();
    let peak = |r: &Vec<usize>| r.iter().map(|&j| act[j]).fold(0.0, f32::max);
    order.sort_by(|a, b| peak(&regions[*b]).total_cmp(&peak(&regions[*a])));
    for (rank, &k) in order.iter().enumerate() {
        let r = &regions[k];
        let mut only = vec![0f32; act.len()];
        for &j in r {
            only[j] = act[j];
        }
        let v = field.readout(&only).context("non-empty region")?;
        let v: Vec<String> = v.iter().map(|x| format!("{x:.4}")).collect();
        writeln!(
            out,
            "{:>6}  {:>5}  {:>6.3}  {}",
            rank + 1,
            r.len(),
            peak(r),
            v.join(", ")
        )?;
    }
    Ok(())
}

/// `query`.
pub fn query(args: &QueryArgs, out: &mut dyn Write) -> Result<()> {
    let skill: Skill = file::load(&args.file)?;
    let given: Vec<(&str, &[f64], Relation)> = args.given.iter().map(Target::as_given).collect();
    if given.iter().any(|(n, _, _)| *n == args.want) {
        bail!("--want {}: that field is also given", args.want);
    }
    let act = skill.query_targets(&given, &args.want)?;
    let (_, field) = skill.field(&args.want)?;
    summarize(field, &act, out)?;
    if let Some(path) = &args.plot {
        let given: Vec<String> = args.given.iter().map(ToString::to_string).collect();
        let title = format!(
            "{}: {} given {}",
            skill.meta.name,
            args.want,
            given.join(" ")
        );
        skillfield_experiments::plot::activation_slices(field, &act, &title, path)?;
        writeln!(out, "wrote {}", path.display())?;
    }
    Ok(())
}
