//! `skillfield init`: a robot file, a reach skill, a joint-limit skill and a system for any
//! serial arm in a URDF, sized from its kinematics.
//!
//! What it decides, and how (each written into the files as a comment):
//!
//! - **Learned joints**: the movable joints of the chain that move the hand (the tip, or the
//!   tool point), unless `joints` names them. A joint whose rotation leaves the hand where it
//!   is (a UR's wrist 3 or a Panda's joint 7 without a tool offset) adds a field dimension
//!   that no reach can use, so it is held by default.
//! - **Learned ranges**: the URDF limits, cut to `[-pi, pi]` where they span more than one
//!   turn (a continuous joint, or a UR's +-2 pi, would otherwise spread 10 units over up to
//!   4 pi: steps of 1.4 rad).
//! - **Hand field**: over the workspace, the box of the babbled hand positions (the grid's
//!   and random postures', widened by 3 %). Its spacing follows
//!   the density of the babbled samples in hand space, as in the paper's iCub network: there
//!   the 99th percentile of the distance from a reachable point to the nearest grid sample is
//!   1.2 hand-field steps (measured: 1.23), so that the inverse query (Eq. 11) finds a sample
//!   within the activation's reach of every target. A finer field leaves targets without a
//!   solution; a coarser one only widens the responses, which the refinement (Eq. 18) makes
//!   precise.
//! - **Units per joint**: 10, fewer if the weights would not fit the memory budget. The
//!   weights are estimated from a sample of hand-field rows (the exact non-zero count of
//!   those rows, scaled), at 24 bytes per non-zero weight for the largest process (a skill
//!   building its transposed copy holds three copies of 8 bytes each).
//!
//! Only the dataset side of the robot (its true kinematics) is used here, as `babble` does.

use crate::cache::{Progress, babble_dataset};
use anyhow::{Context, Result, bail};
use rand::{Rng, SeedableRng, rngs::StdRng};
use skillfield_kinematics::{LearnedJoint, Robot, UrdfArm, UrdfJoint, UrdfJointKind, urdf_chain};
use skillfield_population::{Activation, Dim, FieldSpec};
use skillfield_sigmapi::{Given, SampleNet};
use skillfield_skill::{Dataset, RESPONSE_FLOOR, Storage};
use std::collections::{BTreeMap, HashSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Bytes of the largest process per non-zero weight (module docs).
pub const BYTES_PER_WEIGHT: u64 = 24;
/// Motor and hand fields' Gaussian width (grid steps) and cut-off, as the iCub's.
const SIGMA: f64 = 0.65;
const CUTOFF: f64 = 0.01;
/// The paper's iCub network: p99 of the nearest-sample distance over the hand spacing.
const NEAREST_P99_STEPS: f64 = 1.2;
/// Default units per learned joint.
pub const DEFAULT_UNITS: u32 = 10;
/// Most babbled grid postures `init` starts from on its own.
const MAX_POSTURES: f64 = 2e6;
/// Fewest units per joint `init` chooses on its own.
const MIN_UNITS: u32 = 4;
/// Learned joints from which `init` keeps the skills as their samples by default.
pub const SAMPLES_FROM_DOF: usize = 6;
/// Most babbled grid postures of a skill kept as its samples.
const MAX_SAMPLES: u64 = 20_000_000;
/// The hand spacings (mm) tried for a sample-kept reach skill, finest first.
const SAMPLE_SPACINGS_MM: [f64; 10] = [
    60.0, 70.0, 80.0, 90.0, 100.0, 115.0, 130.0, 150.0, 175.0, 200.0,
];
/// Targets, and the oracle's random starts for each, that size a sample-kept hand field.
const SIZING_TARGETS: usize = 48;
const SIZING_STARTS: usize = 16;
/// The share of the oracle's solutions the chosen spacing must hold.
const HELD_GOAL: f64 = 0.96;

/// Units per learned joint: one number for all, or per joint (the others get the default).
#[derive(Debug, Clone, PartialEq)]
pub enum JointUnits {
    /// Every learned joint.
    All(u32),
    /// By URDF joint name.
    Each(Vec<(String, u32)>),
}

/// The hand field's size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HandUnits {
    /// This many units along x, y and z.
    All(u32),
    /// Units along x, y and z.
    Each([u32; 3]),
    /// Unit spacing (m) along every axis.
    Spacing(f64),
}

/// What `init` makes (see the module docs for the defaults).
#[derive(Debug, Clone)]
pub struct InitOptions {
    /// The URDF file.
    pub urdf: PathBuf,
    /// The chain's root link.
    pub root: String,
    /// The chain's tip link.
    pub tip: String,
    /// Directory to write.
    pub out: PathBuf,
    /// A tool point in the tip frame (m).
    pub tip_offset: Option<[f64; 3]>,
    /// The learned joints, in chain order (default: those that move the hand).
    pub joints: Option<Vec<String>>,
    /// Values of held joints (default 0, or the middle of their limits if 0 is outside).
    pub hold: Vec<(String, f64)>,
    /// Units per learned joint (default 10, fewer to fit the budget).
    pub units: Option<JointUnits>,
    /// The hand field (default: from the babbling's sample density).
    pub hand: Option<HandUnits>,
    /// Learned ranges by joint (default: the limits, cut to `[-pi, pi]` where they span more than a turn).
    pub ranges: Vec<(String, (f64, f64))>,
    /// The robot's name (default: the URDF file's stem).
    pub name: Option<String>,
    /// The largest process's memory, training included (bytes).
    pub memory_budget: u64,
    /// How the skills keep their networks (default: [`Storage::Samples`] from 6 learned
    /// joints on, whose weights would not fit; else [`Storage::Weights`]).
    pub storage: Option<Storage>,
    /// Replace `out` if it exists.
    pub force: bool,
}

/// What `init` decided and wrote.
#[derive(Debug, Clone)]
pub struct InitReport {
    /// The robot's name.
    pub name: String,
    /// Learned joints with their units and ranges.
    pub learned: Vec<(String, u32, (f64, f64))>,
    /// Held joints, their values and why.
    pub held: Vec<(String, f64, &'static str)>,
    /// The hand field: units and range per axis.
    pub hand: Vec<(u32, (f64, f64))>,
    /// The hand field's spacing (m, per axis).
    pub spacing: [f64; 3],
    /// The p99 distance (m) of a reachable point to the nearest babbled sample.
    pub nearest_p99: f64,
    /// How the skills keep their networks.
    pub storage: Storage,
    /// A sample-kept reach skill's hand field: of the oracle's solutions for `SIZING_TARGETS` (48) targets,
    /// the share within one grid step of its answer at the chosen spacing.
    pub manifold_held: Option<f64>,
    /// Estimated non-zero weights of the reach skill (0 when it keeps its samples).
    pub weights: u64,
    /// Estimated peak of its largest process (bytes).
    pub peak_bytes: u64,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Commands to run next.
    pub next: Vec<String>,
}

fn flag_err(flag: &str, what: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("--{flag}: {what}")
}

fn number(flag: &str, s: &str) -> Result<f64> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| flag_err(flag, format!("`{s}` is not a number")))?;
    if !v.is_finite() {
        return Err(flag_err(flag, format!("`{s}` is not finite")));
    }
    Ok(v)
}

/// `X,Y,Z` (`--tip-offset`).
pub fn parse_xyz(flag: &str, s: &str) -> Result<[f64; 3]> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| number(flag, p))
        .collect::<Result<_>>()?;
    <[f64; 3]>::try_from(v)
        .map_err(|v| flag_err(flag, format!("{} values, expected X,Y,Z", v.len())))
}

/// `J=V[,J=V...]` (`--hold`).
pub fn parse_assignments(flag: &str, s: &str) -> Result<Vec<(String, f64)>> {
    s.split(',')
        .map(|p| {
            let (j, v) = p
                .split_once('=')
                .ok_or_else(|| flag_err(flag, format!("`{p}`: expected JOINT=VALUE")))?;
            Ok((j.trim().to_string(), number(flag, v)?))
        })
        .collect()
}

/// `J=LO:HI[,...]` (`--range`).
pub fn parse_ranges(flag: &str, s: &str) -> Result<Vec<(String, (f64, f64))>> {
    s.split(',')
        .map(|p| {
            let bad = || flag_err(flag, format!("`{p}`: expected JOINT=LO:HI"));
            let (j, r) = p.split_once('=').ok_or_else(bad)?;
            let (lo, hi) = r.split_once(':').ok_or_else(bad)?;
            let (lo, hi) = (number(flag, lo)?, number(flag, hi)?);
            if lo >= hi {
                return Err(flag_err(flag, format!("`{p}`: LO must be below HI")));
            }
            Ok((j.trim().to_string(), (lo, hi)))
        })
        .collect()
}

fn units_value(flag: &str, s: &str) -> Result<u32> {
    let n: u32 = s
        .trim()
        .parse()
        .map_err(|_| flag_err(flag, format!("`{s}` is not a whole number")))?;
    if n < 2 {
        return Err(flag_err(flag, format!("{n} units: at least 2")));
    }
    Ok(n)
}

/// `N` or `J=N[,...]` (`--units`).
pub fn parse_joint_units(flag: &str, s: &str) -> Result<JointUnits> {
    if !s.contains('=') {
        return Ok(JointUnits::All(units_value(flag, s)?));
    }
    s.split(',')
        .map(|p| {
            let (j, n) = p
                .split_once('=')
                .ok_or_else(|| flag_err(flag, format!("`{p}`: expected JOINT=UNITS")))?;
            Ok((j.trim().to_string(), units_value(flag, n)?))
        })
        .collect::<Result<_>>()
        .map(JointUnits::Each)
}

/// `N`, `X,Y,Z` or a spacing with its unit, `25mm` or `0.025m` (`--hand-units`).
pub fn parse_hand_units(flag: &str, s: &str) -> Result<HandUnits> {
    let t = s.trim();
    let spacing = |v: &str, scale: f64| -> Result<HandUnits> {
        let m = number(flag, v)? * scale;
        if m <= 0.0 {
            return Err(flag_err(flag, format!("spacing `{s}` must be > 0")));
        }
        Ok(HandUnits::Spacing(m))
    };
    if let Some(v) = t.strip_suffix("mm") {
        return spacing(v, 1e-3);
    }
    if let Some(v) = t.strip_suffix('m') {
        return spacing(v, 1.0);
    }
    let v: Vec<u32> = t
        .split(',')
        .map(|p| units_value(flag, p))
        .collect::<Result<_>>()?;
    match v[..] {
        [n] => Ok(HandUnits::All(n)),
        [x, y, z] => Ok(HandUnits::Each([x, y, z])),
        _ => Err(flag_err(
            flag,
            format!("`{s}`: expected N, X,Y,Z or a spacing such as 25mm"),
        )),
    }
}

/// A size in bytes: a number with an optional `K`, `M`, `G` (powers of 1000) or `KiB`,
/// `MiB`, `GiB` suffix (`--memory-budget`).
pub fn parse_bytes(flag: &str, s: &str) -> Result<u64> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let scale: f64 = match unit.trim() {
        "" | "B" => 1.0,
        "K" | "KB" => 1e3,
        "M" | "MB" => 1e6,
        "G" | "GB" => 1e9,
        "KiB" => 1024.0,
        "MiB" => 1024.0 * 1024.0,
        "GiB" => 1024.0 * 1024.0 * 1024.0,
        other => {
            return Err(flag_err(
                flag,
                format!("unit `{other}`: use B, K, M, G, KiB, MiB or GiB"),
            ));
        }
    };
    let v = number(flag, num)? * scale;
    if v < 1.0 {
        return Err(flag_err(flag, format!("`{s}` must be at least one byte")));
    }
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    Ok(v as u64)
}

/// The chain's movable joints that `init` learns and holds, with the reason for each hold.
struct Choice {
    learned: Vec<UrdfJoint>,
    held: Vec<(String, f64, &'static str)>,
}

/// Whether rotating joint `k` (an index into `movable`) moves the hand: at random postures
/// of all movable joints, a turn of +-0.5 rad moves it by more than a micrometre.
fn moves_hand(all: &Robot, k: usize, rng: &mut StdRng) -> Result<bool> {
    let ranges = all.ranges();
    for _ in 0..16 {
        let q: Vec<f64> = ranges
            .iter()
            .map(|(lo, hi)| rng.random_range(*lo..=*hi))
            .collect();
        let p = all.hand_position(&q)?;
        for dq in [-0.5, 0.5] {
            let mut q2 = q.clone();
            q2[k] += dq;
            let p2 = all.hand_position(&q2)?;
            let d: f64 = p
                .iter()
                .zip(&p2)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            if d > 1e-6 {
                return Ok(true);
            }
        }
    }
    Ok(false)
}

fn default_hold((lo, hi): (f64, f64)) -> f64 {
    if (lo..=hi).contains(&0.0) {
        0.0
    } else {
        (lo + hi) / 2.0
    }
}

fn choose_joints(o: &InitOptions, chain: &[UrdfJoint], urdf_text: &str) -> Result<Choice> {
    let movable: Vec<&UrdfJoint> = chain
        .iter()
        .filter(|j| j.kind != UrdfJointKind::Fixed)
        .collect();
    if movable.is_empty() {
        bail!(
            "the chain from `{}` to `{}` has no movable joint",
            o.root,
            o.tip
        );
    }
    let names = || {
        movable
            .iter()
            .map(|j| j.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    for (j, _) in &o.hold {
        if !movable.iter().any(|m| &m.name == j) {
            bail!(
                "--hold: `{j}` is not a movable joint of the chain (it has: {})",
                names()
            );
        }
    }
    let learned_names: Vec<String> = match &o.joints {
        Some(list) => {
            for j in list {
                if !movable.iter().any(|m| &m.name == j) {
                    bail!(
                        "--joints: `{j}` is not a movable joint of the chain (it has: {})",
                        names()
                    );
                }
                if o.hold.iter().any(|(h, _)| h == j) {
                    bail!("--joints and --hold both name `{j}`");
                }
            }
            list.clone()
        }
        None => {
            // Probe with every movable joint learned.
            let arm = UrdfArm {
                name: "probe".into(),
                root: o.root.clone(),
                tip: o.tip.clone(),
                learned: movable
                    .iter()
                    .map(|j| LearnedJoint {
                        joint: j.name.clone(),
                        name: j.name.clone(),
                        range: None,
                    })
                    .collect(),
                hold: BTreeMap::new(),
                tool: o.tip_offset,
            };
            let all = Robot::from_urdf_str(&arm, urdf_text, &o.urdf.display().to_string())?;
            let mut rng = StdRng::seed_from_u64(7);
            let mut out = Vec::new();
            for (k, j) in movable.iter().enumerate() {
                if !o.hold.iter().any(|(h, _)| h == &j.name) && moves_hand(&all, k, &mut rng)? {
                    out.push(j.name.clone());
                }
            }
            out
        }
    };
    let mut held = Vec::new();
    for j in &movable {
        if learned_names.contains(&j.name) {
            continue;
        }
        let given = o.hold.iter().find(|(h, _)| h == &j.name);
        let (v, why) = match given {
            Some((_, v)) => (*v, "--hold"),
            None if o.joints.is_some() => (default_hold(j.limits), "not in --joints"),
            None => (default_hold(j.limits), "it does not move the hand"),
        };
        held.push((j.name.clone(), v, why));
    }
    let mut learned = Vec::new();
    for name in &learned_names {
        if let Some(j) = movable.iter().find(|m| &m.name == name) {
            learned.push((*j).clone());
        }
    }
    Ok(Choice { learned, held })
}

/// Learned ranges: `--range`, or the limits, cut to `[-pi, pi]` where they span more than a
/// turn; each inside the limits.
fn learned_ranges(o: &InitOptions, learned: &[UrdfJoint]) -> Result<Vec<(f64, f64)>> {
    use std::f64::consts::PI;
    for (j, _) in &o.ranges {
        if !learned.iter().any(|l| &l.name == j) {
            bail!("--range: `{j}` is not a learned joint");
        }
    }
    learned
        .iter()
        .map(|j| {
            let (lo, hi) = j.limits;
            match o.ranges.iter().find(|(n, _)| n == &j.name) {
                Some((_, (a, b))) => {
                    if *a < lo - 1e-12 || *b > hi + 1e-12 {
                        bail!(
                            "--range: `{}` {a}:{b} is outside its URDF limits [{lo}, {hi}]",
                            j.name
                        );
                    }
                    Ok((a.max(lo), b.min(hi)))
                }
                // More than one turn: 10 units over up to 4 pi would be steps of 1.4 rad.
                None if hi - lo > 2.0 * PI => Ok((lo.max(-PI), hi.min(PI))),
                None => Ok((lo, hi)),
            }
        })
        .collect()
}

fn units_for(o: &InitOptions, learned: &[UrdfJoint], all: u32) -> Result<Vec<u32>> {
    match &o.units {
        None => Ok(vec![all; learned.len()]),
        Some(JointUnits::All(n)) => Ok(vec![*n; learned.len()]),
        Some(JointUnits::Each(list)) => {
            for (j, _) in list {
                if !learned.iter().any(|l| &l.name == j) {
                    bail!("--units: `{j}` is not a learned joint");
                }
            }
            Ok(learned
                .iter()
                .map(|l| {
                    list.iter()
                        .find(|(n, _)| n == &l.name)
                        .map_or(DEFAULT_UNITS, |(_, u)| *u)
                })
                .collect())
        }
    }
}

fn toml_str(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

fn float(v: f64) -> String {
    // Rust's shortest round-trip form, always with a decimal point (TOML floats).
    let s = format!("{v:?}");
    if s.contains(['.', 'e', 'i', 'N']) {
        s
    } else {
        format!("{s}.0")
    }
}

/// The path of `target` relative to directory `from` (both made absolute).
fn relative(from: &Path, target: &Path) -> Result<PathBuf> {
    let abs = |p: &Path| -> Result<PathBuf> {
        let p = if p.is_absolute() {
            p.to_path_buf()
        } else {
            std::env::current_dir()?.join(p)
        };
        Ok(p.components().fold(PathBuf::new(), |mut acc, c| {
            match c {
                std::path::Component::ParentDir => {
                    acc.pop();
                }
                std::path::Component::CurDir => {}
                other => acc.push(other),
            }
            acc
        }))
    };
    let (from, target) = (abs(from)?, abs(target)?);
    let common = from
        .components()
        .zip(target.components())
        .take_while(|(a, b)| a == b)
        .count();
    let mut out = PathBuf::new();
    for _ in from.components().skip(common) {
        out.push("..");
    }
    for c in target.components().skip(common) {
        out.push(c);
    }
    Ok(out)
}

struct Plan {
    name: String,
    choice: Choice,
    ranges: Vec<(f64, f64)>,
    units: Vec<u32>,
}

fn robot_toml(o: &InitOptions, plan: &Plan, urdf_rel: &Path) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "# {}: the arm read from its URDF (written by `skillfield init`).",
        plan.name
    );
    let _ = writeln!(
        t,
        "#   skillfield fk --robot robot.toml --joints {}",
        vec!["0"; plan.units.len()].join(",")
    );
    let _ = writeln!(t, "name = {}", toml_str(&plan.name));
    let _ = writeln!(t, "convention = \"urdf\"");
    let _ = writeln!(
        t,
        "urdf = {}   # relative to this file",
        toml_str(&urdf_rel.display().to_string())
    );
    let _ = writeln!(t, "root = {}", toml_str(&o.root));
    let _ = writeln!(t, "tip = {}", toml_str(&o.tip));
    if let Some([x, y, z]) = o.tip_offset {
        let _ = writeln!(
            t,
            "tool = [{}, {}, {}]   # the hand: a tool point in the tip frame (m)",
            float(x),
            float(y),
            float(z)
        );
    }
    let _ = writeln!(
        t,
        "# The learned joints, in chain order; `range` is what babbling samples and the motor field"
    );
    let _ = writeln!(t, "# covers (the simulator keeps the URDF limits).");
    let _ = writeln!(t, "learned = [");
    for (j, (lo, hi)) in plan.choice.learned.iter().zip(&plan.ranges) {
        let _ = writeln!(
            t,
            "  {{ joint = {}, range = [{}, {}] }},   # URDF limits [{}, {}]",
            toml_str(&j.name),
            float(*lo),
            float(*hi),
            float(j.limits.0),
            float(j.limits.1)
        );
    }
    let _ = writeln!(t, "]");
    if !plan.choice.held.is_empty() {
        let _ = writeln!(t, "# The other movable joints, held (rad).");
        let _ = writeln!(t, "[hold]");
        for (j, v, why) in &plan.choice.held {
            let _ = writeln!(t, "{} = {}   # {why}", toml_str(j), float(*v));
        }
    }
    t
}

fn field_block(
    t: &mut String,
    name: &str,
    columns: &[String],
    units: &[u32],
    range: &[(f64, f64)],
) {
    let _ = writeln!(t, "[[field]]");
    let _ = writeln!(t, "name = {}", toml_str(name));
    let cols: Vec<String> = columns.iter().map(|c| toml_str(c)).collect();
    let _ = writeln!(t, "columns = [{}]", cols.join(", "));
    let u: Vec<String> = units.iter().map(u32::to_string).collect();
    let _ = writeln!(t, "units = [{}]", u.join(", "));
    let _ = writeln!(t, "sigma = {SIGMA}");
    let _ = writeln!(t, "cutoff = {CUTOFF}");
    let r: Vec<String> = range
        .iter()
        .map(|(a, b)| format!("[{}, {}]", float(*a), float(*b)))
        .collect();
    let _ = writeln!(t, "range = [{}]", r.join(", "));
}

fn motor_block(t: &mut String, header: &str, plan: &Plan) {
    let cols: Vec<String> = plan.choice.learned.iter().map(|j| j.name.clone()).collect();
    let mut f = String::new();
    field_block(&mut f, "joints", &cols, &plan.units, &plan.ranges);
    // The system's [motor] is the same declaration without `[[field]]`.
    let body = f.trim_start_matches("[[field]]\n");
    let _ = write!(t, "{header}\n{body}");
}

struct HandField {
    units: [u32; 3],
    range: [(f64, f64); 3],
    spacing: [f64; 3],
    nearest_p99: f64,
}

/// The workspace box: the grid data's hand positions and 4000 random reachable points (the
/// grid's box misses reaches between its postures), widened by 3 % per side; and the p99
/// distance of 1000 of those points to the nearest grid sample.
fn hand_box(robot: &Robot, grid: &Dataset) -> Result<([(f64, f64); 3], f64)> {
    workspace_box(robot, grid, true)
}

/// [`hand_box`]; without `nearest` the p99 distance is not computed (NaN): at 10^7 grid
/// postures it would cost 10^10 distances.
fn workspace_box(robot: &Robot, grid: &Dataset, nearest: bool) -> Result<([(f64, f64); 3], f64)> {
    let cols = [
        grid.require_column("x")?,
        grid.require_column("y")?,
        grid.require_column("z")?,
    ];
    let pts: Vec<[f64; 3]> = (0..grid.rows())
        .map(|i| {
            let r = grid.row(i);
            [r[cols[0]], r[cols[1]], r[cols[2]]]
        })
        .collect();
    let ranges = robot.ranges();
    let mut rng = StdRng::seed_from_u64(11);
    let reachable: Vec<[f64; 3]> = (0..4000)
        .map(|_| {
            let q: Vec<f64> = ranges
                .iter()
                .map(|(lo, hi)| rng.random_range(*lo..=*hi))
                .collect();
            robot.hand_position(&q)
        })
        .collect::<Result<_, _>>()?;
    let mut b = [(f64::INFINITY, f64::NEG_INFINITY); 3];
    for p in pts.iter().chain(&reachable) {
        for d in 0..3 {
            b[d] = (b[d].0.min(p[d]), b[d].1.max(p[d]));
        }
    }
    let b = b.map(|(lo, hi)| {
        let pad = 0.03 * (hi - lo).max(1e-6);
        (lo - pad, hi + pad)
    });
    if !nearest {
        return Ok((b, f64::NAN));
    }
    let mut nearest: Vec<f64> = reachable[..1000]
        .iter()
        .map(|t| {
            pts.iter()
                .map(|p| (p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2) + (p[2] - t[2]).powi(2))
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
        .collect();
    nearest.sort_by(f64::total_cmp);
    Ok((b, nearest[989]))
}

fn hand_field(o: &InitOptions, robot: &Robot, grid: &Dataset) -> Result<HandField> {
    let (range, nearest_p99) = hand_box(robot, grid)?;
    let extent = range.map(|(a, b)| (b - a).max(1e-6));
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let from_spacing = |s: f64| extent.map(|e| ((e / s).ceil() as u32 + 1).max(2));
    let units = match o.hand {
        Some(HandUnits::All(n)) => [n; 3],
        Some(HandUnits::Each(u)) => u,
        Some(HandUnits::Spacing(s)) => from_spacing(s),
        None => from_spacing(nearest_p99 / NEAREST_P99_STEPS),
    };
    let spacing = [0, 1, 2].map(|d| extent[d] / f64::from(units[d] - 1));
    Ok(HandField {
        units,
        range,
        spacing,
        nearest_p99,
    })
}

/// The reach skill's non-zero weights, estimated: the exact count of 1 row in 16 of the hand
/// field (the weights' rows, Eq. 20: a row holds the union of the motor supports of the
/// samples whose hand activation covers it), scaled to all rows.
fn estimate_weights(motor: &FieldSpec, hand: &FieldSpec, data: &Dataset) -> Result<u64> {
    let names: Vec<String> = motor.dims().iter().map(|d| d.name.clone()).collect();
    let mcols: Vec<usize> = names
        .iter()
        .map(|c| data.require_column(c))
        .collect::<Result<_, _>>()?;
    let hcols: Vec<usize> = ["x", "y", "z"]
        .iter()
        .map(|c| data.require_column(c))
        .collect::<Result<_, _>>()?;
    let stride = 16usize;
    let mut rows: BTreeMap<u32, HashSet<u32>> = BTreeMap::new();
    let mut q = vec![0.0; mcols.len()];
    let mut p = [0.0; 3];
    for i in 0..data.rows() {
        let r = data.row(i);
        for (v, &c) in p.iter_mut().zip(&hcols) {
            *v = r[c];
        }
        let clamp = |spec: &FieldSpec, x: &mut [f64]| {
            for (v, d) in x.iter_mut().zip(spec.dims()) {
                *v = v.clamp(d.lo, d.hi);
            }
        };
        clamp(hand, &mut p);
        let ha = hand.encode(&p)?;
        let sampled: Vec<u32> = ha
            .indices()
            .iter()
            .copied()
            .filter(|h| (*h as usize).is_multiple_of(stride))
            .collect();
        if sampled.is_empty() {
            continue;
        }
        for (v, &c) in q.iter_mut().zip(&mcols) {
            *v = r[c];
        }
        clamp(motor, &mut q);
        let ma = motor.encode(&q)?;
        for h in sampled {
            rows.entry(h)
                .or_default()
                .extend(ma.indices().iter().copied());
        }
    }
    let sampled_nnz: u64 = rows.values().map(|s| s.len() as u64).sum();
    let total_rows = hand.units() as u64;
    let sampled_rows = total_rows.div_ceil(stride as u64);
    Ok(sampled_nnz * total_rows / sampled_rows.max(1))
}

fn reach_spec(plan: &Plan, sized: &Sized) -> String {
    let hand = &sized.hand;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "# {}'s kinematics: the learned joints <-> the hand position (written by `skillfield init`).",
        plan.name
    );
    let (keep, workspace) = match sized.held {
        None => {
            let _ = writeln!(
                t,
                "# Trained on the babbling grid; the inverse query (hand -> joints) is the hot one, so the hand"
            );
            let _ = writeln!(
                t,
                "# field indexes the weights. Estimated {} non-zero weights, {:.2} GB at peak (a skill",
                sized.weights,
                sized.peak as f64 / 1e9
            );
            let _ = writeln!(t, "# process building its transposed copy).");
            (
                "index = \"hand\"",
                format!(
                    ", from the\n# samples' density: a reachable point is at most {:.1} mm from a grid sample (p99), {NEAREST_P99_STEPS} steps.",
                    hand.nearest_p99 * 1e3
                ),
            )
        }
        Some(held) => {
            let n: u64 = plan.units.iter().map(|&u| u64::from(u)).product();
            let _ = writeln!(
                t,
                "# Kept as its {n} babbled grid samples ({:.0} MB with their indices): the weights over {n}",
                sized.store as f64 / 1e6
            );
            let _ = writeln!(
                t,
                "# motor units would not fit. Its local models are fitted to the samples near the posture."
            );
            let workspace = if held.is_nan() {
                "as given.".to_string()
            } else {
                format!(
                    ": the\n# finest tried at which the answer held {:.1} % of the oracle's solutions of {SIZING_TARGETS} targets (goal {:.0} %).",
                    100.0 * held,
                    100.0 * HELD_GOAL
                )
            };
            ("storage = \"samples\"", workspace)
        }
    };
    let _ = writeln!(t, "name = {}", toml_str(&format!("{}_reach", plan.name)));
    let _ = writeln!(
        t,
        "description = {}",
        toml_str(&format!("forward and inverse kinematics of {}", plan.name))
    );
    let _ = writeln!(t, "motor = \"joints\"\n{keep}\n");
    let cols: Vec<String> = plan.choice.learned.iter().map(|j| j.name.clone()).collect();
    field_block(&mut t, "joints", &cols, &plan.units, &plan.ranges);
    let _ = writeln!(t);
    if sized.held.is_some_and(f64::is_nan) {
        let _ = writeln!(
            t,
            "# The workspace (the babbled hand positions' box, widened 3 %); the spacing {workspace}"
        );
    } else {
        let _ = writeln!(
            t,
            "# The workspace (the babbled hand positions' box, widened 3 %); spacing {:.1} / {:.1} / {:.1} mm{workspace}",
            hand.spacing[0] * 1e3,
            hand.spacing[1] * 1e3,
            hand.spacing[2] * 1e3
        );
    }
    let xyz = ["x", "y", "z"].map(String::from);
    field_block(&mut t, "hand", &xyz, &hand.units, &hand.range);
    t
}

fn limits_spec(plan: &Plan, storage: Storage) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "# Every posture of {} <-> its posture quality (1 in the middle of every learned range's",
        plan.name
    );
    let _ = writeln!(
        t,
        "# joint limits, 0 with a joint at a limit; the babbling data's column `quality`). A target"
    );
    let _ = writeln!(
        t,
        "# `quality >= 0.4` prefers postures away from the joint limits (the paper's Exp. 2)."
    );
    let _ = writeln!(
        t,
        "name = {}",
        toml_str(&format!("{}_joint_limits", plan.name))
    );
    let _ = writeln!(
        t,
        "description = \"prefers postures away from the joint limits (posture-quality sensor)\""
    );
    if storage == Storage::Samples {
        let _ = writeln!(
            t,
            "# Kept as its babbled samples: the weights over {} motor units would not fit.",
            plan.units.iter().map(|&u| u64::from(u)).product::<u64>()
        );
        let _ = writeln!(t, "motor = \"joints\"\nstorage = \"samples\"\n");
    } else {
        let _ = writeln!(t, "motor = \"joints\"\n");
    }
    let cols: Vec<String> = plan.choice.learned.iter().map(|j| j.name.clone()).collect();
    field_block(&mut t, "joints", &cols, &plan.units, &plan.ranges);
    let _ = writeln!(t);
    field_block(
        &mut t,
        "quality",
        &["quality".to_string()],
        &[11],
        &[(0.0, 1.0)],
    );
    t
}

fn system_toml(plan: &Plan, grid: u32) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "# {} reaching, written by `skillfield init`: `skillfield launch system.toml`. Missing",
        plan.name
    );
    let _ = writeln!(
        t,
        "# skill files are babbled and trained on first use and cached under .skillfield/cache."
    );
    let _ = writeln!(t, "name = {}", toml_str(&format!("{}_reach", plan.name)));
    let _ = writeln!(
        t,
        "description = {}",
        toml_str(&format!(
            "{} reaching, away from its joint limits where it can",
            plan.name
        ))
    );
    let _ = writeln!(
        t,
        "robot = \"robot.toml\"\nrate_hz = 1000\nstale_ms = 200\n"
    );
    let _ = writeln!(
        t,
        "# The motor field every skill must share (the arbiter refuses a skill whose field differs)."
    );
    motor_block(&mut t, "[motor]", plan);
    let _ = writeln!(
        t,
        "\n# The tuned DNF preset (the paper's literal values do not select; see crates/dnf)."
    );
    // A solution manifold of 3 or more dimensions (6-7 learned joints) is a flat plateau of
    // 10^4 units or more in the field's input: without a tilt its peak forms slowly and
    // broad, and the box kernel's corners are most of the lateral work (docs/seven.md).
    let wide = plan.units.len() >= 6;
    let _ = writeln!(t, "[dnf]\npreset = \"selective\"");
    if wide {
        let _ = writeln!(
            t,
            "edge_floor = 0.001   # lateral pairs below 1e-3 of the kernel's centre left out"
        );
    }
    let _ = writeln!(t, "\n[simulator]\nmax_velocity = 1.5   # rad/s\n");
    let _ = writeln!(
        t,
        "# Damping of the refinement grows with how far the command leads the arm (as the iCub's Exp. 2)."
    );
    let _ = writeln!(t, "[arbiter]\nlead_damping = 0.4");
    if wide {
        let _ = writeln!(
            t,
            "prefer_near = 0.1   # of equally good solutions, the one nearest the arm is selected"
        );
    }
    let _ = writeln!(t);
    let _ = writeln!(
        t,
        "# Reaching has the higher priority (strict: 0.7 > 0.3): the joint-limit skill is pursued in its"
    );
    let _ = writeln!(
        t,
        "# null space, and once the quality is 0.4 it keeps climbing (the paper's Exp. 2)."
    );
    let _ = writeln!(
        t,
        "[[skill]]\nname = \"reach\"\nspec = \"skills/reach.toml\"\npriority = 0.7"
    );
    let _ = writeln!(t, "babble = {{ grid = {grid} }}\n");
    let _ = writeln!(
        t,
        "[[skill]]\nname = \"limits\"\nspec = \"skills/joint_limits.toml\"\npriority = 0.3"
    );
    let _ = writeln!(t, "babble = {{ grid = {grid} }}");
    let _ = writeln!(
        t,
        "task = {{ quality = {{ at_least = [0.4] }} }}\nclimb = true"
    );
    if wide {
        // "Quality at least 0.4" holds most postures: millions of units at 7 joints.
        let _ = writeln!(
            t,
            "within_higher = true   # answers only on the reach skill's units (strict priorities)"
        );
    }
    t
}

#[allow(clippy::cast_precision_loss)]
fn plan_dof(choice: &Choice) -> f64 {
    choice.learned.len() as f64
}

fn motor_spec(plan: &Plan) -> Result<FieldSpec> {
    let dims = plan
        .choice
        .learned
        .iter()
        .zip(&plan.ranges)
        .zip(&plan.units)
        .map(|((j, (lo, hi)), u)| Dim::new(j.name.clone(), *lo, *hi, *u as usize))
        .collect();
    Ok(FieldSpec::new("joints", dims, SIGMA, CUTOFF)?)
}

fn hand_spec(hand: &HandField) -> Result<FieldSpec> {
    let dims = ["x", "y", "z"]
        .iter()
        .enumerate()
        .map(|(d, c)| Dim::new(*c, hand.range[d].0, hand.range[d].1, hand.units[d] as usize))
        .collect();
    Ok(FieldSpec::new("hand", dims, SIGMA, CUTOFF)?)
}

/// The robot of `plan`, its babbling grid, hand field and weight estimate.
struct Sized {
    robot: Robot,
    hand: HandField,
    grid: u32,
    /// Estimated non-zero weights (0 for skills kept as samples).
    weights: u64,
    /// The largest process's peak (bytes): the weights' or the samples' training.
    peak: u64,
    /// Bytes of a samples skill's store (0 for weights).
    store: u64,
    /// Skills kept as samples: the share of the oracle's solutions the reach answer holds
    /// (NaN where `--hand-units` gave the field); `None` for weights.
    held: Option<f64>,
}

fn size(o: &InitOptions, plan: &Plan, urdf_abs: &Path, progress: Progress<'_>) -> Result<Sized> {
    let text = robot_toml(o, plan, urdf_abs);
    let robot = Robot::from_toml_str(
        &text,
        &o.out.join("robot.toml").display().to_string(),
        Path::new("."),
    )?;
    let grid = plan.units.iter().copied().max().unwrap_or(DEFAULT_UNITS);
    let data = babble_dataset(&robot, Some(grid), None, 0, "init", progress)?;
    let hand = hand_field(o, &robot, &data)?;
    let weights = estimate_weights(&motor_spec(plan)?, &hand_spec(&hand)?, &data)?;
    Ok(Sized {
        robot,
        hand,
        grid,
        weights,
        peak: weights * BYTES_PER_WEIGHT,
        store: 0,
        held: None,
    })
}

fn refuse_existing(out: &Path, force: bool) -> Result<()> {
    if out.exists() && !force {
        bail!("{}: exists; give --force to replace it", out.display());
    }
    if out.exists() && !out.is_dir() {
        bail!("{}: exists and is not a directory", out.display());
    }
    Ok(())
}

/// Writes `files` (relative path, text) into `out`: into a sibling staging directory first,
/// which then replaces `out` (nothing half-written is left if a write fails).
fn write_all(out: &Path, files: &[(&str, String)]) -> Result<Vec<PathBuf>> {
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent)
        .with_context(|| format!("{}: cannot create", parent.display()))?;
    let leaf = out
        .file_name()
        .context("--out names no directory")?
        .to_string_lossy()
        .to_string();
    let staging = parent.join(format!(".{leaf}.init-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&staging);
    let result = (|| -> Result<()> {
        for (rel, text) in files {
            let path = staging.join(rel);
            if let Some(d) = path.parent() {
                std::fs::create_dir_all(d)
                    .with_context(|| format!("{}: cannot create", d.display()))?;
            }
            std::fs::write(&path, text)
                .with_context(|| format!("{}: cannot write", path.display()))?;
        }
        if out.exists() {
            let old = parent.join(format!(".{leaf}.old-{}", std::process::id()));
            std::fs::rename(out, &old)
                .with_context(|| format!("{}: cannot replace", out.display()))?;
            std::fs::rename(&staging, out)
                .with_context(|| format!("{}: cannot write", out.display()))?;
            let _ = std::fs::remove_dir_all(&old);
        } else {
            std::fs::rename(&staging, out)
                .with_context(|| format!("{}: cannot write", out.display()))?;
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&staging);
    }
    result?;
    Ok(files.iter().map(|(rel, _)| out.join(rel)).collect())
}

/// The plan with the most units per joint (at most 10, at most about 2 million babbled
/// postures) whose weights fit the memory budget; `--units` as given or refused.
fn fit_units(
    o: &InitOptions,
    name: String,
    choice: &Choice,
    ranges: &[(f64, f64)],
    progress: Progress<'_>,
) -> Result<(Plan, Sized)> {
    let urdf_abs = std::path::absolute(&o.urdf)?;
    // At most about 2 million babbled postures (10 per joint up to 6 joints).
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        clippy::cast_precision_loss
    )]
    let mut all =
        (MAX_POSTURES.powf(1.0 / plan_dof(choice)).floor() as u32).clamp(MIN_UNITS, DEFAULT_UNITS);
    loop {
        let units = units_for(o, &choice.learned, all)?;
        let plan = Plan {
            name: name.clone(),
            choice: Choice {
                learned: choice.learned.clone(),
                held: choice.held.clone(),
            },
            ranges: ranges.to_vec(),
            units,
        };
        let sized = size(o, &plan, &urdf_abs, progress)?;
        let peak = sized.peak;
        if peak <= o.memory_budget {
            return Ok((plan, sized));
        }
        if o.units.is_some() || all <= MIN_UNITS {
            let per_joint: Vec<String> = plan.units.iter().map(u32::to_string).collect();
            let motor: u64 = plan.units.iter().map(|&u| u64::from(u)).product();
            let hand = sized.hand.units;
            bail!(
                "the reach skill would need about {:.1} GB ({} non-zero weights at {BYTES_PER_WEIGHT} bytes; \
                 motor field {} = {motor} units, hand field {} x {} x {}), over --memory-budget {:.1} GB: \
                 give fewer --units, fewer --joints, a coarser --hand-units, or a larger budget",
                peak as f64 / 1e9,
                sized.weights,
                per_joint.join(" x "),
                hand[0],
                hand[1],
                hand[2],
                o.memory_budget as f64 / 1e9
            );
        }
        all -= 1;
    }
}

/// What a sample-kept skill costs: the training's peak (the babbled dataset, the samples
/// gathered from it, the store) and the running skill's store, in bytes, for `n` samples of
/// `dof` joints and 3 hand values.
fn sample_bytes(n: u64, dof: u64, motor_units: u64, hand_units: u64) -> (u64, u64) {
    let store = n * (4 * (dof + 3) + 8) + 4 * (motor_units + hand_units + 2);
    let dataset = n * 8 * (dof + 4);
    let gathered = n * (8 * (dof + 3) + 16);
    (dataset + gathered + store, store)
}

/// The hand field of a sample-kept reach skill: the finest spacing of
/// [`SAMPLE_SPACINGS_MM`] at which the answer (Eq. 11 above [`RESPONSE_FLOOR`]) holds
/// [`HELD_GOAL`] of the solutions of 8 random reachable targets, each solved from 12 random
/// starts by the oracle (damped least squares on the true kinematics, as `babble` uses them:
/// sizing, not control); a solution is held when an answered unit is within one grid step of
/// it. Returns the field and the share held (the best one tried if none reaches the goal).
fn sample_hand_field(
    robot: &Robot,
    motor: &FieldSpec,
    data: &Dataset,
    range: [(f64, f64); 3],
    progress: Progress<'_>,
) -> Result<(HandField, f64)> {
    let dof = motor.ndim();
    let cols: Vec<usize> = motor
        .dims()
        .iter()
        .map(|d| d.name.as_str())
        .chain(["x", "y", "z"])
        .map(|c| data.require_column(c))
        .collect::<Result<_, _>>()?;
    let mut flat = Vec::with_capacity(data.rows() * (dof + 3));
    for i in 0..data.rows() {
        let r = data.row(i);
        flat.extend(cols.iter().map(|&c| r[c]));
    }
    let rows: Vec<&[f64]> = flat.chunks_exact(dof + 3).collect();
    let ranges = robot.ranges();
    let mut rng = StdRng::seed_from_u64(5);
    let oracle = skillfield_kinematics::OracleOptions::default();
    let mut cases = Vec::new();
    while cases.len() < SIZING_TARGETS {
        let q: Vec<f64> = ranges
            .iter()
            .map(|(a, b)| rng.random_range(*a..=*b))
            .collect();
        let target = robot.hand_position(&q)?;
        let mut sols = Vec::new();
        for _ in 0..SIZING_STARTS {
            let start: Vec<f64> = ranges
                .iter()
                .map(|(a, b)| rng.random_range(*a..=*b))
                .collect();
            if let Some(s) =
                skillfield_kinematics::reach_from(robot, target, &start, &ranges, &oracle)?
            {
                sols.push(s);
            }
        }
        if !sols.is_empty() {
            cases.push((target, sols));
        }
    }
    let extent = range.map(|(a, b)| (b - a).max(1e-6));
    let mut best: Option<(HandField, f64)> = None;
    for (k, mm) in SAMPLE_SPACINGS_MM.iter().enumerate() {
        progress(
            "sizing the hand field",
            k as u64,
            SAMPLE_SPACINGS_MM.len() as u64,
        );
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let units = extent.map(|e| ((e / (mm / 1e3)).ceil() as u32 + 1).max(2));
        let spacing = [0, 1, 2].map(|d| extent[d] / f64::from(units[d] - 1));
        let field = HandField {
            units,
            range,
            spacing,
            nearest_p99: f64::NAN,
        };
        let hand = hand_spec(&field)?;
        let mut net = SampleNet::new(vec![motor.clone(), hand.clone()])?;
        net.train(&rows)?;
        let (mut held, mut all) = (0usize, 0usize);
        for (target, sols) in &cases {
            let g = hand.encode(target)?;
            let answer = net.query_above(&[(1, Given::from(&g))], 0, RESPONSE_FLOOR)?;
            for sol in sols {
                all += 1;
                let near = motor
                    .units_near(sol, 1.0)
                    .iter()
                    .any(|&u| answer.get(u) > 0.0);
                held += usize::from(near);
            }
        }
        #[allow(clippy::cast_precision_loss)]
        let share = held as f64 / all.max(1) as f64;
        if best.as_ref().is_none_or(|b| share > b.1) {
            best = Some((field, share));
        }
        if share >= HELD_GOAL {
            break;
        }
    }
    Ok(best.expect("at least one spacing tried"))
}

/// The plan and sizes of skills kept as their samples: every learned joint at its units
/// (default 10), the babbled grid as the samples, the hand field sized by what the answer
/// holds ([`sample_hand_field`]) unless `--hand-units` gives it; refused over the budget.
fn fit_samples(
    o: &InitOptions,
    name: String,
    choice: &Choice,
    ranges: &[(f64, f64)],
    progress: Progress<'_>,
) -> Result<(Plan, Sized)> {
    let units = units_for(o, &choice.learned, DEFAULT_UNITS)?;
    let plan = Plan {
        name,
        choice: Choice {
            learned: choice.learned.clone(),
            held: choice.held.clone(),
        },
        ranges: ranges.to_vec(),
        units,
    };
    let n: u64 = plan.units.iter().map(|&u| u64::from(u)).product();
    let per_joint: Vec<String> = plan.units.iter().map(u32::to_string).collect();
    if n > MAX_SAMPLES {
        bail!(
            "a babbling grid of {} = {n} postures is more than the {MAX_SAMPLES} a skill kept as its \
             samples holds: give fewer --units",
            per_joint.join(" x ")
        );
    }
    let dof = plan.units.len() as u64;
    // The budget with the largest hand field tried, before babbling anything.
    let (peak, _) = sample_bytes(n, dof, n, 64_000);
    if peak > o.memory_budget {
        bail!(
            "the reach skill kept as its samples would need about {:.1} GB to train ({n} babbled \
             postures, motor field {} = {n} units, {} bytes per sample), over --memory-budget {:.1} GB: \
             give fewer --units, fewer --joints, or a larger budget",
            peak as f64 / 1e9,
            per_joint.join(" x "),
            peak / n.max(1),
            o.memory_budget as f64 / 1e9
        );
    }
    let urdf_abs = std::path::absolute(&o.urdf)?;
    let text = robot_toml(o, &plan, &urdf_abs);
    let robot = Robot::from_toml_str(
        &text,
        &o.out.join("robot.toml").display().to_string(),
        Path::new("."),
    )?;
    let grid = plan.units.iter().copied().max().unwrap_or(DEFAULT_UNITS);
    let data = babble_dataset(&robot, Some(grid), None, 0, "init", progress)?;
    let (range, _) = workspace_box(&robot, &data, false)?;
    let (hand, held) = match o.hand {
        None => sample_hand_field(&robot, &motor_spec(&plan)?, &data, range, progress)?,
        Some(_) => (hand_field(o, &robot, &data)?, f64::NAN),
    };
    let hand_units: u64 = hand.units.iter().map(|&u| u64::from(u)).product();
    let (peak, store) = sample_bytes(n, dof, n, hand_units);
    Ok((
        plan,
        Sized {
            robot,
            hand,
            grid,
            weights: 0,
            peak,
            store,
            held: Some(held),
        },
    ))
}

/// Reads the URDF's chain, decides the learned joints, ranges and field sizes (module docs),
/// and writes `robot.toml`, `skills/reach.toml`, `skills/joint_limits.toml` and
/// `system.toml` into `o.out`.
pub fn init(o: &InitOptions, progress: Progress<'_>) -> Result<InitReport> {
    refuse_existing(&o.out, o.force)?;
    let file = o.urdf.display().to_string();
    let text = std::fs::read_to_string(&o.urdf).with_context(|| format!("{file}: cannot read"))?;
    let chain = urdf_chain(&text, &file, &o.root, &o.tip)?;
    let choice = choose_joints(o, &chain, &text)?;
    if choice.learned.is_empty() {
        bail!(
            "no joint of the chain from `{}` to `{}` moves the hand: nothing to learn",
            o.root,
            o.tip
        );
    }
    let ranges = learned_ranges(o, &choice.learned)?;
    let name = match &o.name {
        Some(n) => n.clone(),
        None => o
            .urdf
            .file_stem()
            .map_or_else(|| "arm".to_string(), |s| s.to_string_lossy().to_string()),
    };
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        bail!("--name `{name}`: letters, digits, `_` or `-`");
    }
    let storage = o
        .storage
        .unwrap_or(if choice.learned.len() >= SAMPLES_FROM_DOF {
            Storage::Samples
        } else {
            Storage::Weights
        });
    let (plan, sized) = match storage {
        Storage::Weights => fit_units(o, name.clone(), &choice, &ranges, progress)?,
        Storage::Samples => fit_samples(o, name.clone(), &choice, &ranges, progress)?,
    };
    let peak = sized.peak;
    let urdf_rel = relative(&o.out, &o.urdf)?;
    let reach = reach_spec(&plan, &sized);
    let files = [
        ("robot.toml", robot_toml(o, &plan, &urdf_rel)),
        ("skills/reach.toml", reach),
        ("skills/joint_limits.toml", limits_spec(&plan, storage)),
        ("system.toml", system_toml(&plan, sized.grid)),
    ];
    let written = write_all(&o.out, &files)?;
    drop(sized.robot);
    let dir = o.out.display();
    Ok(InitReport {
        learned: plan
            .choice
            .learned
            .iter()
            .zip(&plan.units)
            .zip(&plan.ranges)
            .map(|((j, u), r)| (j.name.clone(), *u, *r))
            .collect(),
        held: plan.choice.held.clone(),
        hand: (0..3)
            .map(|d| (sized.hand.units[d], sized.hand.range[d]))
            .collect(),
        spacing: sized.hand.spacing,
        nearest_p99: sized.hand.nearest_p99,
        storage,
        manifold_held: sized.held,
        weights: sized.weights,
        peak_bytes: peak,
        files: written,
        next: vec![
            format!("skillfield launch {dir}/system.toml"),
            format!(
                "skillfield babble --robot {dir}/robot.toml --random 200 --seed 1 --targets --out targets.csv"
            ),
            format!(
                "skillfield reach --system {dir}/system.toml --targets targets.csv --out results.csv"
            ),
        ],
        name,
    })
}
