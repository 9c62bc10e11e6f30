//! Trained skill files for a system: given, or cached under a key of what they were trained
//! from, and trained (babbling the robot) where missing.
//!
//! Babbling here samples the robot's true kinematics offline: the data a skill learns from,
//! as the paper's motor babbling produces it; no skill or arbiter evaluates them at run time.

use crate::supervisor::cache_dir;
use anyhow::{Context, Result, bail};
use rand::{Rng, SeedableRng, rngs::StdRng};
use skillfield_kinematics::Robot;
use skillfield_skill::{Dataset, Skill, SkillSpec, file};
use skillfield_system::{SkillEntry, System};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Reports progress: `(what, done, total)`, e.g. `("babbling", 4096, 10000)`; `total` may
/// grow as it becomes known. Called from several threads while training.
pub type Progress<'a> = &'a (dyn Fn(&str, u64, u64) + Sync);

/// A [`Progress`] that reports nothing.
pub fn no_progress(_: &str, _: u64, _: u64) {}

/// Posture `i` (row-major, the last joint fastest) of the regular grid of `n` values per
/// joint between `limits`, into `q`; the end points are the limits exactly.
pub fn grid_posture(limits: &[(f64, f64)], n: u64, i: u64, q: &mut [f64]) {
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

/// Samples postures of `robot` inside its learned ranges (a grid of `grid` values per joint, ends included, or `random`
/// uniform postures from `seed`) and records joints, hand position and posture quality.
pub fn babble_dataset(
    robot: &Robot,
    grid: Option<u32>,
    random: Option<u64>,
    seed: u64,
    source: &str,
    progress: Progress<'_>,
) -> Result<Dataset> {
    let limits = robot.ranges();
    let dof = robot.dof();
    let mut columns: Vec<String> = robot.joint_names().iter().map(|s| s.to_string()).collect();
    columns.extend(["x", "y", "z", "quality"].map(String::from));
    let mut data = Dataset::new(columns, source);
    let total: u64 = match (grid, random) {
        (Some(n), _) => u64::from(n)
            .checked_pow(dof as u32)
            .filter(|&t| t <= 100_000_000)
            .with_context(|| format!("grid {n}: {n}^{dof} postures is too many"))?,
        (None, Some(n)) => n,
        (None, None) => bail!("give a grid size or a number of random postures"),
    };
    let mut rng = StdRng::seed_from_u64(seed);
    let mut q = vec![0.0; dof];
    let mut row = Vec::with_capacity(dof + 4);
    for i in 0..total {
        match grid {
            Some(n) => grid_posture(&limits, u64::from(n), i, &mut q),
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
            progress("babbling", i, total);
        }
    }
    progress("babbling", total, total);
    Ok(data)
}

/// Trains `spec` (its text `text`, read from `spec_path`) on `data` and saves the skill file
/// to `path`.
pub fn train_to_file(
    spec: &SkillSpec,
    text: &str,
    spec_path: &Path,
    data: &Dataset,
    path: &Path,
    progress: Progress<'_>,
) -> Result<(Skill, skillfield_sigmapi::TrainReport)> {
    let trained = skillfield_skill::train(
        spec,
        text,
        &spec_path.display().to_string(),
        data,
        &|done, rows| progress("training", done as u64, rows as u64),
    )?;
    file::save(&trained.0, path)?;
    Ok(trained)
}

/// Gives every skill of `sys` its trained file ([`ensure_skill`]: trained first where it is
/// missing), as the launcher needs them.
pub fn resolve_skills(sys: &mut System, log: &mut dyn Write, progress: Progress<'_>) -> Result<()> {
    for k in 0..sys.skills.len() {
        let file = ensure_skill(sys, &sys.skills[k], log, progress)?;
        sys.skills[k].file = Some(file);
    }
    Ok(())
}

/// The cache key of a skill trained from `spec_text` on `robot_text`'s robot babbled with
/// these parameters. The file format is part of it: a newer format is trained anew, not read
/// from an older file.
fn cache_key(spec_text: &str, robot_text: &[u8], babble: (Option<u32>, Option<u64>, u64)) -> u64 {
    let (grid, random, seed) = babble;
    skillfield_skill::fnv1a(
        format!("{grid:?}/{random:?}/{seed}/v{}", file::FORMAT_VERSION).as_bytes(),
        skillfield_skill::fnv1a(
            robot_text,
            skillfield_skill::fnv1a(spec_text.as_bytes(), skillfield_skill::FNV_OFFSET),
        ),
    )
}

/// The skill file of a system's skill: given, or cached under a name keyed by the spec, the
/// robot and the babbling parameters; trained (babbling the robot) when missing.
pub fn ensure_skill(
    sys: &System,
    entry: &SkillEntry,
    log: &mut dyn Write,
    progress: Progress<'_>,
) -> Result<PathBuf> {
    ensure_skill_in(&cache_dir(), sys, entry, log, progress)
}

/// [`ensure_skill`] with the cache in `cache` instead of [`cache_dir`] (a harness that
/// trains into the cache of the processes it starts).
///
/// # Errors
/// As [`ensure_skill`].
pub fn ensure_skill_in(
    cache: &Path,
    sys: &System,
    entry: &SkillEntry,
    log: &mut dyn Write,
    progress: Progress<'_>,
) -> Result<PathBuf> {
    if let Some(f) = &entry.file
        && f.exists()
    {
        return Ok(f.clone());
    }
    let spec_path = entry.spec.as_ref().with_context(|| {
        format!(
            "{}: skill `{}`: file {} is missing and no spec is given to train it",
            sys.file.display(),
            entry.name,
            entry
                .file
                .as_ref()
                .map_or(String::new(), |f| f.display().to_string())
        )
    })?;
    let (spec, text) = SkillSpec::load(spec_path)?;
    let robot_text = std::fs::read(&sys.robot)
        .with_context(|| format!("{}: cannot read", sys.robot.display()))?;
    let babble = match &entry.babble {
        Some(b) if b.grid.is_some() || b.random.is_some() => (b.grid, b.random, b.seed),
        _ => (Some(10), None, 0),
    };
    let path = match &entry.file {
        Some(f) => f.clone(),
        None => {
            let key = cache_key(&text, &robot_text, babble);
            cache.join(format!("{}-{key:016x}.skill", spec.name))
        }
    };
    if path.exists() {
        return Ok(path);
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    writeln!(
        log,
        "skill `{}`: no trained file yet; babbling {} and training {} into {}",
        entry.name,
        sys.robot.display(),
        spec_path.display(),
        path.display()
    )?;
    let robot = Robot::load(&sys.robot)?;
    let (grid, random, seed) = babble;
    let source = sys.robot.display().to_string();
    let data = babble_dataset(&robot, grid, random, seed, &source, progress)?;
    train_to_file(&spec, &text, spec_path, &data, &path, progress)?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_ends_on_the_limits_and_runs_the_last_joint_fastest() {
        let lim = [(-1.0, 1.0), (0.0, 2.0)];
        let mut q = [0.0; 2];
        grid_posture(&lim, 3, 0, &mut q);
        assert_eq!(q, [-1.0, 0.0]);
        grid_posture(&lim, 3, 1, &mut q);
        assert_eq!(q, [-1.0, 1.0]);
        grid_posture(&lim, 3, 8, &mut q);
        assert_eq!(q, [1.0, 2.0]);
    }

    #[test]
    fn the_cache_key_changes_with_every_input() {
        let k = cache_key("spec", b"robot", (Some(10), None, 0));
        assert_eq!(k, cache_key("spec", b"robot", (Some(10), None, 0)));
        assert_ne!(k, cache_key("spec2", b"robot", (Some(10), None, 0)));
        assert_ne!(k, cache_key("spec", b"robot2", (Some(10), None, 0)));
        assert_ne!(k, cache_key("spec", b"robot", (Some(11), None, 0)));
        assert_ne!(k, cache_key("spec", b"robot", (None, Some(10), 0)));
        assert_ne!(k, cache_key("spec", b"robot", (None, Some(10), 1)));
    }
}
