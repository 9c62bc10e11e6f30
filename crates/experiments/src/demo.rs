//! `skillfield demo`: the paper's experiments end to end, on defaults compiled into the binary.
//!
//! 1. Babbles the 10-per-joint grid *through the simulator process* (it is the only process
//!    that knows the kinematics): commands every grid posture and records the state.
//! 2. Trains the three iCub skills (cached under the skill cache, keyed by spec and data).
//! 3. Runs, through `reach` and the multi-process system:
//!    a. random reachable targets (hand positions of seeded random postures, obtained from the
//!    simulator) with the kinematics skill alone;
//!    b. Exp. 1: one point in front of the robot with the shoulder-roll constraint swept;
//!    c. Exp. 2: the targets of (a) through the Exp. 2 system, with and without (`reach
//!    --without limits`) its joint-limit skill.
//! 4. Prints the tables and writes them as CSV and Markdown into the output folder.

use crate::margins::{Limits, Row, fraction, rows};
use crate::reach::{ReachRun, Target};
use anyhow::{Context, Result, bail};
use rand::{Rng, SeedableRng, rngs::StdRng};
use skillfield_bus::{Bus, Command as JointCommand, now_ns};
use skillfield_client::{ReachOptions, ReachRow, ReachStatus, mean, quantile};
use skillfield_launch::{Progress, cache_dir, grid_posture};
use skillfield_skill::{Dataset, SkillSpec};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

const ROBOT: &str = include_str!("../../../config/robots/icub_right_arm.toml");
const KINEMATICS: &str = include_str!("../../../config/skills/icub_kinematics.toml");
const ROLL: &str = include_str!("../../../config/skills/icub_shoulder_roll.toml");
const LIMITS: &str = include_str!("../../../config/skills/icub_joint_limits.toml");
const REACH_SYSTEM: &str = include_str!("../../../config/systems/icub_reach.toml");
const EXP1_SYSTEM: &str = include_str!("../../../config/systems/icub_exp1.toml");
const EXP2_SYSTEM: &str = include_str!("../../../config/systems/icub_exp2.toml");

/// What `skillfield demo` runs.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoOptions {
    /// Folder for the tables, data and pictures.
    pub out: PathBuf,
    /// Random reachable targets of part (a) (and (c)).
    pub targets: usize,
    /// Seed of the random target postures.
    pub seed: u64,
    /// Shoulder-roll values of the Exp. 1 sweep.
    pub sweep: usize,
    /// Give up on a target after this long.
    pub timeout: Duration,
    /// Units per joint of the Fig. 5 joint field (and of the grid babbled for it), 3-24.
    pub fig5_units: u32,
    /// Record each reach run into an MCAP file in this folder.
    pub record: Option<PathBuf>,
    /// The namespace of the runs.
    pub namespace: String,
}

impl Default for DemoOptions {
    fn default() -> Self {
        DemoOptions {
            out: PathBuf::from("skillfield-demo"),
            targets: 50,
            seed: 1,
            sweep: 8,
            timeout: Duration::from_secs(8),
            fig5_units: 20,
            record: None,
            namespace: skillfield_bus::DEFAULT_NAMESPACE.into(),
        }
    }
}

/// The simulator process used to babble: very fast joints, a fast tick.
struct Babbler {
    child: Child,
    bus: Bus,
}

impl Babbler {
    fn start(robot: &Path, namespace: &str) -> Result<Self> {
        let cfg = skillfield_simulator::Config {
            robot: robot.to_path_buf(),
            rate: 20_000.0,
            max_velocity: 100_000.0,
            initial: None,
            realtime: None,
        };
        let child = skillfield_launch::ProcessSpec::Simulator(cfg)
            .command(namespace, None)?
            .stderr(Stdio::null())
            .spawn()
            .context("starting the simulator")?;
        let bus = Bus::open(namespace, "demo-babbler")?;
        Ok(Self { child, bus })
    }

    /// Commands each posture and records what the simulator reports: joints, hand, quality.
    fn record(
        &self,
        postures: &[Vec<f64>],
        names: &[String],
        source: &str,
        progress: Progress<'_>,
    ) -> Result<Dataset> {
        let commands = self.bus.publisher::<JointCommand>()?;
        let states = self.bus.subscriber::<skillfield_bus::State>()?;
        let mut columns = names.to_vec();
        columns.extend(["x", "y", "z", "quality"].map(String::from));
        let mut data = Dataset::new(columns, source);
        let dof = names.len();
        for (i, q) in postures.iter().enumerate() {
            let mut c = JointCommand {
                seq: i as u64 + 1,
                origin: skillfield_bus::incarnation(),
                sent_ns: now_ns(),
                dof: dof as u32,
                ..Default::default()
            };
            c.joints[..dof].copy_from_slice(q);
            let deadline = Instant::now() + Duration::from_secs(5);
            let mut sent_at = Instant::now() - Duration::from_secs(1);
            loop {
                if sent_at.elapsed() > Duration::from_millis(50) {
                    commands.send(c)?;
                    sent_at = Instant::now();
                }
                if let Some(s) = states.latest()?
                    && s.command_seq == c.seq
                    && !s.moving.get()
                {
                    let mut row = s.joints[..dof].to_vec();
                    row.extend_from_slice(&s.hand);
                    row.push(s.quality);
                    data.push_row(&row);
                    break;
                }
                if Instant::now() > deadline {
                    bail!("the simulator did not reach posture {i} within 5 s");
                }
                std::thread::sleep(Duration::from_micros(20));
            }
            if i % 256 == 0 {
                progress("babbling", i as u64, postures.len() as u64);
            }
        }
        progress("babbling", postures.len() as u64, postures.len() as u64);
        Ok(data)
    }
}

impl Drop for Babbler {
    fn drop(&mut self) {
        skillfield_launch::terminate(&mut self.child, Duration::from_secs(3));
    }
}

fn grid(limits: &[(f64, f64)], n: usize) -> Vec<Vec<f64>> {
    (0..(n as u64).pow(limits.len() as u32))
        .map(|i| {
            let mut q = vec![0.0; limits.len()];
            grid_posture(limits, n as u64, i, &mut q);
            q
        })
        .collect()
}

/// Trains `spec_text` on `data` unless a cached file for the same spec and data exists.
fn skill_file(
    spec_text: &str,
    spec_path: &Path,
    data: &Dataset,
    log: &mut dyn Write,
    progress: Progress<'_>,
) -> Result<PathBuf> {
    let spec = SkillSpec::from_toml_str(spec_text, &spec_path.display().to_string())?;
    let key = skillfield_skill::fnv1a(
        spec_text.as_bytes(),
        data.content_hash() ^ u64::from(skillfield_skill::file::FORMAT_VERSION),
    );
    let path = cache_dir().join(format!("{}-demo-{key:016x}.skill", spec.name));
    if path.exists() {
        writeln!(log, "skill `{}`: cached {}", spec.name, path.display())?;
        return Ok(path);
    }
    std::fs::create_dir_all(cache_dir())
        .with_context(|| format!("{}: cannot create", cache_dir().display()))?;
    let (skill, report) =
        skillfield_launch::train_to_file(&spec, spec_text, spec_path, data, &path, progress)?;
    match skill.net.weights() {
        Some(net) => {
            let s = net.stats();
            writeln!(
                log,
                "skill `{}`: trained on {} samples, {} non-zero weights ({:.3} % of all possible), {:.1} MB",
                spec.name,
                report.samples,
                s.nnz,
                100.0 * s.fraction,
                s.total_bytes() as f64 / 1e6
            )?;
        }
        None => writeln!(
            log,
            "skill `{}`: kept as its {} samples, {:.1} MB",
            spec.name,
            report.samples,
            skill.net.bytes() as f64 / 1e6
        )?,
    }
    Ok(path)
}

/// One of the embedded systems (`config/systems/icub_{name}.toml`, `text`) with the demo's
/// robot file and trained skill files (by spec name) filled in, saved to `path`.
fn save_system(
    name: &str,
    text: &str,
    robot: &Path,
    files: &[(&str, &Path)],
    path: &Path,
) -> Result<PathBuf> {
    let origin = PathBuf::from(format!("config/systems/icub_{name}.toml"));
    let mut sys = skillfield_system::System::from_toml_str(text, &origin, Path::new("."))?;
    sys.robot = robot.to_path_buf();
    for e in &mut sys.skills {
        let spec = e
            .spec
            .as_ref()
            .and_then(|s| s.file_stem())
            .map(|s| s.to_os_string());
        if let Some((_, file)) = files
            .iter()
            .find(|(n, _)| spec.as_deref() == Some(std::ffi::OsStr::new(n)))
        {
            e.file = Some(file.to_path_buf());
            e.spec = None;
        }
    }
    sys.save(path)?;
    Ok(path.to_path_buf())
}

/// A joint of a row, named.
fn joint(r: &ReachRow, name: &str) -> Result<f64> {
    r.joint(name)
        .with_context(|| format!("a results row without joint `{name}`"))
}

/// The iCub's learned joints, in the motor field's order.
const JOINTS: [&str; 4] = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"];

/// The tables as they are printed, collected for `results.md`.
struct Report<'a> {
    out: &'a mut dyn Write,
    md: String,
}

impl Report<'_> {
    fn say(&mut self, s: impl AsRef<str>) -> Result<()> {
        writeln!(self.out, "{}", s.as_ref())?;
        self.md.push_str(s.as_ref());
        self.md.push('\n');
        Ok(())
    }
}

/// What the simulator was made to babble.
struct Babbled {
    /// The 10-per-joint grid the skills learn from.
    grid: Dataset,
    /// The random target postures.
    targets: Dataset,
    /// Exp. 1's point.
    front: Dataset,
    /// The Fig. 5 grid.
    fine: Dataset,
}

/// The folder of the demo, absolute (the system files written name the robot and skills by
/// path), with `config/` and the robot file in it.
fn prepare(o: &DemoOptions) -> Result<(PathBuf, PathBuf)> {
    if !(3..=24).contains(&o.fig5_units) {
        bail!("fig5 units {}: between 3 and 24", o.fig5_units);
    }
    let cfg = o.out.join("config");
    std::fs::create_dir_all(&cfg).with_context(|| format!("{}: cannot create", cfg.display()))?;
    let dir = std::fs::canonicalize(&o.out)
        .with_context(|| format!("{}: cannot resolve", o.out.display()))?;
    let robot = dir.join("config").join("icub_right_arm.toml");
    std::fs::write(&robot, ROBOT).with_context(|| format!("{}: cannot write", robot.display()))?;
    Ok((dir, robot))
}

/// 1. Babbles through the simulator: the grid, the random target postures, Exp. 1's point and
///    the Fig. 5 grid.
fn babble(
    o: &DemoOptions,
    robot: &Path,
    lim: &[(f64, f64)],
    log: &mut dyn Write,
    progress: Progress<'_>,
) -> Result<Babbled> {
    let names: Vec<String> = JOINTS.map(String::from).to_vec();
    writeln!(
        log,
        "babbling the 10-per-joint grid through the simulator ..."
    )?;
    let sim = Babbler::start(robot, &o.namespace)?;
    let grid_data = sim.record(&grid(lim, 10), &names, "babbled grid", progress)?;
    let mut rng = StdRng::seed_from_u64(o.seed);
    let postures: Vec<Vec<f64>> = (0..o.targets)
        .map(|_| {
            lim.iter()
                .map(|(lo, hi)| rng.random_range(*lo..=*hi))
                .collect()
        })
        .collect();
    let targets = sim.record(&postures, &names, "random target postures", progress)?;
    let front = sim.record(
        &[vec![-0.9, 0.8, 0.4, 1.3]],
        &names,
        "Exp. 1 point",
        progress,
    )?;
    writeln!(
        log,
        "babbling the {0}-per-joint grid for Fig. 5 ({0}^4 postures) ...",
        o.fig5_units
    )?;
    let t = Instant::now();
    let fine_grid = grid(lim, o.fig5_units as usize);
    let fine = sim.record(&fine_grid, &names, "babbled Fig. 5 grid", progress)?;
    writeln!(
        log,
        "babbled {} postures in {:.1} s",
        fine.rows(),
        t.elapsed().as_secs_f64()
    )?;
    Ok(Babbled {
        grid: grid_data,
        targets,
        front,
        fine,
    })
}

/// 2. Trains (or reuses) the three skills and writes the three systems with them: reach,
///    Exp. 1, Exp. 2.
fn systems(
    cfg: &Path,
    robot: &Path,
    data: &Dataset,
    log: &mut dyn Write,
    progress: Progress<'_>,
) -> Result<[PathBuf; 3]> {
    let mut train = |text: &str, name: &str| {
        skill_file(text, &cfg.join(format!("{name}.toml")), data, log, progress)
    };
    let kin = train(KINEMATICS, "icub_kinematics")?;
    let roll = train(ROLL, "icub_shoulder_roll")?;
    let joint_limits = train(LIMITS, "icub_joint_limits")?;
    let files = [
        ("icub_kinematics", kin.as_path()),
        ("icub_shoulder_roll", roll.as_path()),
        ("icub_joint_limits", joint_limits.as_path()),
    ];
    let save = |name: &str, text: &str| {
        save_system(
            name,
            text,
            robot,
            &files,
            &cfg.join(format!("icub_{name}.toml")),
        )
    };
    Ok([
        save("reach", REACH_SYSTEM)?,
        save("exp1", EXP1_SYSTEM)?,
        save("exp2", EXP2_SYSTEM)?,
    ])
}

/// The hand position of a babbled row.
fn hand(d: &Dataset, i: usize) -> [f64; 3] {
    let r = d.row(i);
    [r[4], r[5], r[6]]
}

/// One reach run of the demo: `system` (without the skills `without`) over `targets`, the
/// results written to `dir/NAME.csv` (and recorded into `record/NAME.mcap`).
struct Runner<'a> {
    o: &'a DemoOptions,
    dir: &'a Path,
    progress: Progress<'a>,
}

impl Runner<'_> {
    fn run(
        &self,
        system: &Path,
        without: &[&str],
        (targets, source): (&[Target], &Path),
        name: &str,
        log: &mut dyn Write,
    ) -> Result<Vec<ReachRow>> {
        let mut r = ReachRun::new(system, targets.to_vec());
        r.targets_source = source.display().to_string();
        r.without = without.iter().map(|w| w.to_string()).collect();
        r.options = ReachOptions {
            timeout: self.o.timeout,
            ..ReachOptions::default()
        };
        r.record = self
            .o
            .record
            .as_ref()
            .map(|d| d.join(format!("{name}.mcap")));
        r.namespace = self.o.namespace.clone();
        let rows = crate::reach::run(&r, log, self.progress)?;
        skillfield_client::write_csv(&self.dir.join(format!("{name}.csv")), &rows)?;
        Ok(rows)
    }
}

/// A targets table with columns `columns` written to `path`, and the same as run targets.
fn targets_file(path: &Path, columns: &[&str], rows: &[Vec<f64>]) -> Result<Vec<Target>> {
    let mut t = Dataset::new(columns.iter().map(|c| c.to_string()).collect(), "targets");
    for r in rows {
        t.push_row(r);
    }
    t.write_csv_atomic(path)?;
    Ok(rows
        .iter()
        .map(|r| {
            let tasks = columns[3..]
                .iter()
                .zip(&r[3..])
                .map(|(c, v)| (c.to_string(), *v))
                .collect();
            ([r[0], r[1], r[2]], tasks)
        })
        .collect())
}

/// The sorted hand errors of some rows.
fn errors(r: &[ReachRow]) -> Vec<f64> {
    r.iter().map(|x| x.error_m).collect()
}

/// The percentage of rows that converged.
fn converged_pct(r: &[ReachRow]) -> f64 {
    let n = r
        .iter()
        .filter(|x| x.status == ReachStatus::Converged)
        .count();
    100.0 * n as f64 / r.len().max(1) as f64
}

/// Table (a): random reachable targets, kinematics alone.
fn table_a(rep: &mut Report<'_>, a: &[ReachRow]) -> Result<()> {
    let ea = errors(a);
    let cycles: Vec<f64> = a.iter().map(|x| x.cycles as f64).collect();
    rep.say("## (a) Reaching random reachable targets (kinematics skill alone)\n")?;
    rep.say("| targets | median error | p95 | max | converged | cycles to converge (median) |")?;
    rep.say("|---|---|---|---|---|---|")?;
    rep.say(format!(
        "| {} | {:.3} mm | {:.3} mm | {:.3} mm | {:.0} % | {:.0} |\n",
        ea.len(),
        quantile(&ea, 0.5) * 1e3,
        quantile(&ea, 0.95) * 1e3,
        quantile(&ea, 1.0) * 1e3,
        converged_pct(a),
        quantile(&cycles, 0.5)
    ))
}

/// Table (b): Exp. 1, the shoulder roll swept at one point.
fn table_b(rep: &mut Report<'_>, b: &[ReachRow]) -> Result<()> {
    rep.say("## (b) Exp. 1: shoulder-roll constraint (priority 0.6) over reaching (0.4)\n")?;
    rep.say("| step | roll target (rad) | roll reached | roll error | reach error | status |")?;
    rep.say("|---|---|---|---|---|---|")?;
    let mut first_fail = None;
    for (i, row) in b.iter().enumerate() {
        let target = row
            .task("shoulder_roll")
            .context("Exp. 1's results have a `task_shoulder_roll` column")?;
        let reached = joint(row, "shoulder_roll")?;
        if row.error_m > 5e-3 && first_fail.is_none() {
            first_fail = Some(i + 1);
        }
        rep.say(format!(
            "| {} | {:.3} | {:.3} | {:.4} | {:.2} mm | {} |",
            i + 1,
            target,
            reached,
            (reached - target).abs(),
            row.error_m * 1e3,
            row.status
        ))?;
    }
    rep.say(format!(
        "\nThe reach first fails (error > 5 mm) at step {}.\n",
        first_fail.map_or("none".to_string(), |s| s.to_string())
    ))
}

/// Fig. 4: the Exp. 1 postures. Drawing needs the links' positions, which only the robot
/// model has: the picture is made after the run, as `fk` would (no process used it).
fn fig4(
    arm: &skillfield_kinematics::Robot,
    b: &[ReachRow],
    point: [f64; 3],
    path: &Path,
) -> Result<()> {
    let mut postures = Vec::new();
    for row in b {
        let q: Vec<f64> = JOINTS
            .iter()
            .map(|n| joint(row, n))
            .collect::<Result<_>>()?;
        let mut points = arm.frame_origins(&q)?;
        points.dedup_by(|x, y| (0..3).all(|k| (x[k] - y[k]).abs() < 1e-9));
        postures.push(crate::plot::Posture {
            points,
            label: format!(
                "roll {:.2} rad: error {:.1} mm",
                row.task("shoulder_roll").unwrap_or(f64::NAN),
                row.error_m * 1e3
            ),
        });
    }
    crate::plot::arm_postures(
        &postures,
        point,
        "Exp. 1: reaching one point while the shoulder roll is held at rising values",
        path,
    )
}

/// Table (c): Exp. 2 with (`c`) and without (`c0`) the joint-limit skill. The margins of the
/// reached postures and of the DNF's selections before the refinement (the paper's measure:
/// it reports the postures the field selects), against the limit: the best margin of any
/// posture that reaches the target (an oracle of the evaluation, on the true kinematics; see
/// `skillfield margins`). Rows without a selection (NaN) are left out of the selection's mean.
fn table_c(
    rep: &mut Report<'_>,
    arm: &skillfield_kinematics::Robot,
    c0: &[ReachRow],
    c: &[ReachRow],
) -> Result<()> {
    let mut limits = Limits::new(arm);
    let (r0, r1) = (rows(arm, &mut limits, c0)?, rows(arm, &mut limits, c)?);
    let reached = |rs: &[Row]| -> Vec<f64> { rs.iter().filter_map(|r| r.2).collect() };
    let selected = |rs: &[Row]| -> Vec<f64> { rs.iter().filter_map(|r| r.3).collect() };
    let (n_lim, mean_limit, _) = fraction(r1.iter().map(|r| (r.1, r.1)));
    rep.say("## (c) Exp. 2: reaching (0.7) with and without the joint-limit skill (0.3)\n")?;
    rep.say(
        "| skills | median reach error | p95 | mean joint-limit margin | of the limit | min margin | mean margin at the selection | of the limit | converged |",
    )?;
    rep.say("|---|---|---|---|---|---|---|---|---|")?;
    for (label, rows_, rs) in [
        ("kinematics alone (0.7)", c0, &r0),
        ("kinematics (0.7) + joint limits (0.3)", c, &r1),
    ] {
        let e = errors(rows_);
        let m = reached(rs);
        let (_, _, reached_of) = fraction(rs.iter().map(|r| (r.2, r.1)));
        let (_, _, selected_of) = fraction(rs.iter().map(|r| (r.3, r.1)));
        rep.say(format!(
            "| {label} | {:.3} mm | {:.3} mm | {:.3} | {:.2} | {:.3} | {:.3} | {:.2} | {:.0} % |",
            quantile(&e, 0.5) * 1e3,
            quantile(&e, 0.95) * 1e3,
            mean(&m),
            reached_of,
            quantile(&m, 0.0),
            mean(&selected(rs)),
            selected_of,
            converged_pct(rows_)
        ))?;
    }
    rep.say(format!(
        "\nThe limit (the best margin of any posture that reaches the target, {n_lim} of {} targets reachable): mean {mean_limit:.3}. Margin ratio (with / without): {:.2} at the reached postures, {:.2} at the DNF's selections.",
        r1.len(),
        mean(&reached(&r1)) / mean(&reached(&r0)),
        mean(&selected(&r1)) / mean(&selected(&r0)),
    ))
}

/// Fig. 5: the joint field for the Exp. 1 point, with and without the joint-limit skill, with
/// the priorities, plateau and quality target of the Exp. 2 system.
fn fig5_section(
    rep: &mut Report<'_>,
    arm: &skillfield_kinematics::Robot,
    exp2_path: &Path,
    fine: &Dataset,
    units: u32,
    point: [f64; 3],
    path: &Path,
) -> Result<()> {
    let exp2 = skillfield_system::System::load(exp2_path)?;
    let entry = |n: &str| {
        exp2.skills
            .iter()
            .find(|e| e.name == n)
            .with_context(|| format!("{}: no skill `{n}`", exp2_path.display()))
    };
    let (reach_e, limits_e) = (entry("reach")?, entry("limits")?);
    let quality = limits_e
        .targets()
        .into_iter()
        .find(|t| t.field == "quality")
        .with_context(|| {
            format!(
                "{}: the limits skill has no quality task",
                exp2_path.display()
            )
        })?;
    let f5 = crate::fig5::build(
        ("config/skills/icub_kinematics.toml (built in)", KINEMATICS),
        ("config/skills/icub_joint_limits.toml (built in)", LIMITS),
        fine,
        units as usize,
        point,
        &quality,
        (reach_e.priority, limits_e.priority),
        &exp2.plateau,
        &exp2.dnf,
        path,
    )?;
    let sel = |q: &Option<Vec<f64>>| {
        q.as_ref()
            .map_or("none (the field stayed at rest)".to_string(), |q| {
                format!(
                    "({}), joint-limit margin {:.3}",
                    q.iter()
                        .map(|v| format!("{v:.2}"))
                        .collect::<Vec<_>>()
                        .join(", "),
                    arm.limit_margin(q).unwrap_or(f64::NAN)
                )
            })
    };
    rep.say(format!(
        "\n## Fig. 5: the joint field ({}^4 units) for the Exp. 1 point\n\nThe kinematics network trained on the {} babbled postures near the target, the joint-limit network on all {}; task `{quality}`. Selected posture (DNF readout, rad): kinematics alone {}; with the joint-limit skill {}.",
        f5.units,
        f5.kinematics_samples,
        fine.rows(),
        sel(&f5.selected[0]),
        sel(&f5.selected[1]),
    ))
}

/// Runs the demo: babbles, trains, runs (a), (b) Exp. 1 and (c) Exp. 2 through the
/// multi-process system, prints the tables on `out` (and writes them with the CSV tables and
/// pictures into the output folder); progress on `log`.
pub fn run(
    o: &DemoOptions,
    out: &mut dyn Write,
    log: &mut dyn Write,
    progress: Progress<'_>,
) -> Result<()> {
    let started = Instant::now();
    let (dir, robot) = prepare(o)?;
    // The robot model: its limits (for the grids and the margins) and, after the runs, the
    // links' positions for Fig. 4. No process uses it.
    let arm = skillfield_kinematics::Robot::load(&robot)?;
    let lim = arm.limits();
    let b = babble(o, &robot, &lim, log, progress)?;
    b.grid.write_csv_atomic(&dir.join("grid.csv"))?;
    let [reach_sys, exp1_sys, exp2_sys] =
        systems(&dir.join("config"), &robot, &b.grid, log, progress)?;
    let runner = Runner {
        o,
        dir: &dir,
        progress,
    };
    // 3a. Random reachable targets, kinematics alone.
    let hands: Vec<Vec<f64>> = (0..b.targets.rows())
        .map(|i| hand(&b.targets, i).to_vec())
        .collect();
    let ta_path = dir.join("a_targets.csv");
    let ta = targets_file(&ta_path, &["x", "y", "z"], &hands)?;
    writeln!(
        log,
        "(a) {} random reachable targets, kinematics skill alone",
        ta.len()
    )?;
    let a = runner.run(&reach_sys, &[], (&ta, &ta_path), "a_reach", log)?;
    // 3b. Exp. 1: one point, the shoulder roll swept over its range.
    let (rlo, rhi) = lim[1];
    let p = hand(&b.front, 0);
    let sweep: Vec<Vec<f64>> = (0..o.sweep)
        .map(|k| {
            let r = rlo + (rhi - rlo) * (k as f64 + 0.5) / o.sweep as f64;
            vec![p[0], p[1], p[2], r]
        })
        .collect();
    let tb_path = dir.join("b_targets.csv");
    let tb = targets_file(&tb_path, &["x", "y", "z", "shoulder_roll"], &sweep)?;
    writeln!(log, "(b) Exp. 1: the shoulder roll swept at one point")?;
    let b_rows = runner.run(&exp1_sys, &[], (&tb, &tb_path), "b_exp1", log)?;
    // 3c. Exp. 2: the targets of (a) with the joint-limit skill, and the same system without
    // it (the reach alone at the same priority).
    writeln!(
        log,
        "(c) Exp. 2: the targets of (a) with the joint-limit skill"
    )?;
    let c = runner.run(&exp2_sys, &[], (&ta, &ta_path), "c_exp2", log)?;
    writeln!(
        log,
        "(c) Exp. 2: the same targets without the joint-limit skill"
    )?;
    let c0 = runner.run(
        &exp2_sys,
        &["limits"],
        (&ta, &ta_path),
        "c_exp2_without_limits",
        log,
    )?;
    // 4. Tables and pictures.
    let mut rep = Report {
        out,
        md: String::new(),
    };
    table_a(&mut rep, &a)?;
    table_b(&mut rep, &b_rows)?;
    let fig4_path = dir.join("fig4_exp1_postures.png");
    fig4(&arm, &b_rows, p, &fig4_path)?;
    writeln!(log, "wrote {}", fig4_path.display())?;
    table_c(&mut rep, &arm, &c0, &c)?;
    let fig5_path = dir.join("fig5_joint_field.png");
    fig5_section(
        &mut rep,
        &arm,
        &exp2_sys,
        &b.fine,
        o.fig5_units,
        p,
        &fig5_path,
    )?;
    writeln!(log, "wrote {}", fig5_path.display())?;
    rep.say(format!(
        "\nWhole demo: {:.0} s.",
        started.elapsed().as_secs_f64()
    ))?;
    let mdp = dir.join("results.md");
    skillfield_skill::atomic::write_atomic(&mdp, |w| w.write_all(rep.md.as_bytes()))
        .with_context(|| format!("{}: cannot write", mdp.display()))?;
    writeln!(
        rep.out,
        "\nwrote {} (and the CSV tables beside it)",
        mdp.display()
    )?;
    Ok(())
}
