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

use crate::reach::{ReachArgs, reach};
use crate::runtime::Ns;
use anyhow::{Context, Result, bail};
use rand::{Rng, SeedableRng, rngs::StdRng};
use skillfield_bus::{Bus, Command as JointCommand, now_ns};
use skillfield_client::{ReachRow, ReachStatus};
use skillfield_launch::cache_dir;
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
    #[command(flatten)]
    pub tour: crate::demo::DemoArgs,
    #[command(flatten)]
    pub ns: Ns,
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
    fn record(&self, postures: &[Vec<f64>], names: &[String], source: &str) -> Result<Dataset> {
        let commands = self.bus.publisher::<JointCommand>()?;
        let states = self.bus.subscriber::<skillfield_bus::State>()?;
        let mut columns = names.to_vec();
        columns.extend(["x", "y", "z", "quality"].map(String::from));
        let mut data = Dataset::new(columns, source);
        let bar = crate::progress::bar(postures.len() as u64, "babbling");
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
                bar.set_position(i as u64);
            }
        }
        bar.finish_and_clear();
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
            crate::robot::grid_posture(limits, n as u64, i, &mut q);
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
    let (skill, report) = crate::runtime::train_to_file(&spec, spec_text, spec_path, data, &path)?;
    let s = skill.net.stats();
    writeln!(
        log,
        "skill `{}`: trained on {} samples, {} non-zero weights ({:.3} % of all possible), {:.1} MB",
        spec.name,
        report.samples,
        s.nnz,
        100.0 * s.fraction,
        s.total_bytes() as f64 / 1e6
    )?;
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

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Runs `skillfield demo`.
pub fn run(args: &DemoArgs, out: &mut dyn Write, log: &mut dyn Write) -> Result<()> {
    if args.core {
        return crate::demo::run(&args.tour, out);
    }
    let started = Instant::now();
    let cfg = args.out.join("config");
    std::fs::create_dir_all(&cfg).with_context(|| format!("{}: cannot create", cfg.display()))?;
    // Absolute, since the system files written below name the robot and skills by path.
    let dir = &std::fs::canonicalize(&args.out)
        .with_context(|| format!("{}: cannot resolve", args.out.display()))?;
    let cfg = dir.join("config");
    let robot = cfg.join("icub_right_arm.toml");
    std::fs::write(&robot, ROBOT).with_context(|| format!("{}: cannot write", robot.display()))?;
    // The robot model: its limits (for the grids and the margins) and, after the runs, the
    // links' positions for Fig. 4. No process uses it.
    let arm = skillfield_kinematics::Robot::load(&robot)?;
    let lim = arm.limits();
    let names: Vec<String> = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"]
        .map(String::from)
        .to_vec();
    let ns = &args.ns.namespace;

    // 1. Babble through the simulator: the grid, the random target postures, Exp. 1's point.
    writeln!(
        log,
        "babbling the 10-per-joint grid through the simulator ..."
    )?;
    let (data, targets, front, fine) = {
        let sim = Babbler::start(&robot, ns)?;
        let data = sim.record(&grid(&lim, 10), &names, "babbled grid")?;
        let mut rng = StdRng::seed_from_u64(args.seed);
        let postures: Vec<Vec<f64>> = (0..args.targets)
            .map(|_| {
                lim.iter()
                    .map(|(lo, hi)| rng.random_range(*lo..=*hi))
                    .collect()
            })
            .collect();
        let targets = sim.record(&postures, &names, "random target postures")?;
        let front = sim.record(&[vec![-0.9, 0.8, 0.4, 1.3]], &names, "Exp. 1 point")?;
        writeln!(
            log,
            "babbling the {0}-per-joint grid for Fig. 5 ({0}^4 postures) ...",
            args.fig5_units
        )?;
        let t = Instant::now();
        let fine = sim.record(
            &grid(&lim, args.fig5_units as usize),
            &names,
            "babbled Fig. 5 grid",
        )?;
        writeln!(
            log,
            "babbled {} postures in {:.1} s",
            fine.rows(),
            t.elapsed().as_secs_f64()
        )?;
        (data, targets, front, fine)
    };
    data.write_csv_atomic(&dir.join("grid.csv"))?;

    // 2. Train (or reuse) the three skills.
    let kin = skill_file(KINEMATICS, &cfg.join("icub_kinematics.toml"), &data, log)?;
    let roll = skill_file(ROLL, &cfg.join("icub_shoulder_roll.toml"), &data, log)?;
    let joint_limits = skill_file(LIMITS, &cfg.join("icub_joint_limits.toml"), &data, log)?;
    let files = [
        ("icub_kinematics", kin.as_path()),
        ("icub_shoulder_roll", roll.as_path()),
        ("icub_joint_limits", joint_limits.as_path()),
    ];
    let mut systems = Vec::new();
    for (name, text) in [
        ("reach", REACH_SYSTEM),
        ("exp1", EXP1_SYSTEM),
        ("exp2", EXP2_SYSTEM),
    ] {
        let p = cfg.join(format!("icub_{name}.toml"));
        systems.push(save_system(name, text, &robot, &files, &p)?);
    }
    let run_reach = |system: &Path,
                     without: &[&str],
                     targets: &Path,
                     results: &Path,
                     log: &mut dyn Write|
     -> Result<Vec<ReachRow>> {
        let ra = ReachArgs {
            system: system.to_path_buf(),
            targets: targets.to_path_buf(),
            out: results.to_path_buf(),
            attach: false,
            without: without.iter().map(|w| w.to_string()).collect(),
            timeout: args.timeout,
            tolerance: 1e-3,
            settle: 5e-5,
            settle_window: 0.3,
            record: args.record.as_ref().map(|d| {
                let stem = results.file_stem().unwrap_or_default().to_string_lossy();
                d.join(format!("{stem}.mcap"))
            }),
            ns: args.ns.clone(),
        };
        let mut sink = Vec::new();
        reach(&ra, &args.ns, &mut sink, log)?;
        Ok(skillfield_client::read_csv(results)?)
    };

    // 3a. Random reachable targets, kinematics alone.
    let hand = |d: &Dataset, i: usize| -> [f64; 3] {
        let r = d.row(i);
        [r[4], r[5], r[6]]
    };
    let ta = dir.join("a_targets.csv");
    let mut t = Dataset::new(["x", "y", "z"].map(String::from).to_vec(), "targets");
    for i in 0..targets.rows() {
        t.push_row(&hand(&targets, i));
    }
    t.write_csv_atomic(&ta)?;
    writeln!(
        log,
        "(a) {} random reachable targets, kinematics skill alone",
        targets.rows()
    )?;
    let a = run_reach(&systems[0], &[], &ta, &dir.join("a_reach.csv"), log)?;

    // 3b. Exp. 1: one point, the shoulder roll swept over its range.
    let (rlo, rhi) = lim[1];
    let p = hand(&front, 0);
    let tb = dir.join("b_targets.csv");
    let mut t = Dataset::new(
        ["x", "y", "z", "shoulder_roll"].map(String::from).to_vec(),
        "exp1",
    );
    for k in 0..args.sweep {
        let r = rlo + (rhi - rlo) * (k as f64 + 0.5) / args.sweep as f64;
        t.push_row(&[p[0], p[1], p[2], r]);
    }
    t.write_csv_atomic(&tb)?;
    writeln!(log, "(b) Exp. 1: the shoulder roll swept at one point")?;
    let b = run_reach(&systems[1], &[], &tb, &dir.join("b_exp1.csv"), log)?;

    // 3c. Exp. 2: the targets of (a) with the joint-limit skill.
    writeln!(
        log,
        "(c) Exp. 2: the targets of (a) with the joint-limit skill"
    )?;
    let c = run_reach(&systems[2], &[], &ta, &dir.join("c_exp2.csv"), log)?;
    // The same system without the joint-limit skill: the reach alone at the same priority.
    writeln!(
        log,
        "(c) Exp. 2: the same targets without the joint-limit skill"
    )?;
    let c0 = run_reach(
        &systems[2],
        &["limits"],
        &ta,
        &dir.join("c_exp2_without_limits.csv"),
        log,
    )?;

    // 4. Tables.
    let mut md = String::new();
    let mut say = |s: String, out: &mut dyn Write| -> Result<()> {
        writeln!(out, "{s}")?;
        md.push_str(&s);
        md.push('\n');
        Ok(())
    };
    let errors = |r: &[ReachRow]| -> Result<Vec<f64>> {
        let mut e: Vec<f64> = r.iter().map(|x| x.error_m).collect();
        e.sort_by(f64::total_cmp);
        Ok(e)
    };
    let converged = |r: &[ReachRow]| -> Result<usize> {
        Ok(r.iter()
            .filter(|x| x.status == ReachStatus::Converged)
            .count())
    };
    let ea = errors(&a)?;
    let mut cycles: Vec<f64> = a.iter().map(|x| x.cycles as f64).collect();
    cycles.sort_by(f64::total_cmp);
    say(
        "## (a) Reaching random reachable targets (kinematics skill alone)\n".into(),
        out,
    )?;
    say(
        "| targets | median error | p95 | max | converged | cycles to converge (median) |".into(),
        out,
    )?;
    say("|---|---|---|---|---|---|".into(), out)?;
    say(
        format!(
            "| {} | {:.3} mm | {:.3} mm | {:.3} mm | {:.0} % | {:.0} |\n",
            ea.len(),
            percentile(&ea, 0.5) * 1e3,
            percentile(&ea, 0.95) * 1e3,
            ea.last().copied().unwrap_or(f64::NAN) * 1e3,
            100.0 * converged(&a)? as f64 / ea.len().max(1) as f64,
            percentile(&cycles, 0.5)
        ),
        out,
    )?;

    say(
        "## (b) Exp. 1: shoulder-roll constraint (priority 0.6) over reaching (0.4)\n".into(),
        out,
    )?;
    say(
        "| step | roll target (rad) | roll reached | roll error | reach error | status |".into(),
        out,
    )?;
    say("|---|---|---|---|---|---|".into(), out)?;
    let mut first_fail = None;
    for (i, row) in b.iter().enumerate() {
        let target = row
            .task("shoulder_roll")
            .context("Exp. 1's results have a `task_shoulder_roll` column")?;
        let reached = joint(row, "shoulder_roll")?;
        let err = row.error_m;
        if err > 5e-3 && first_fail.is_none() {
            first_fail = Some(i + 1);
        }
        say(
            format!(
                "| {} | {:.3} | {:.3} | {:.4} | {:.2} mm | {} |",
                i + 1,
                target,
                reached,
                (reached - target).abs(),
                err * 1e3,
                row.status
            ),
            out,
        )?;
    }
    say(
        format!(
            "\nThe reach first fails (error > 5 mm) at step {}.\n",
            first_fail.map_or("none".to_string(), |s| s.to_string())
        ),
        out,
    )?;
    // Fig. 4: the Exp. 1 postures. Drawing needs the links' positions, which only the robot
    // model has: the picture is made here, after the run, as `fk` would (no process used it).
    let mut postures = Vec::new();
    for row in &b {
        let q: Vec<f64> = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"]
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
    let fig4 = dir.join("fig4_exp1_postures.png");
    crate::plot::arm_postures(
        &postures,
        p,
        "Exp. 1: reaching one point while the shoulder roll is held at rising values",
        &fig4,
    )?;
    writeln!(log, "wrote {}", fig4.display())?;

    // The margins of the reached postures and of the DNF's selections before the refinement
    // (the paper's measure: it reports the postures the field selects), against the limit:
    // the best margin of any posture that reaches the target (an oracle of the evaluation,
    // on the true kinematics; see `skillfield margins`). Rows without a selection (NaN) are
    // left out of the selection's mean.
    let mut limits = crate::margins::Limits::new(&arm);
    let (r0, r1) = (
        crate::margins::rows(&arm, &mut limits, &c0)?,
        crate::margins::rows(&arm, &mut limits, &c)?,
    );
    let some = |rs: &[crate::margins::Row], k: usize| -> Vec<f64> {
        rs.iter()
            .filter_map(|r| if k == 2 { r.2 } else { r.3 })
            .collect()
    };
    let (ma, mc) = (some(&r0, 2), some(&r1, 2));
    let (sa, sc) = (some(&r0, 3), some(&r1, 3));
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let (ec0, ec) = (errors(&c0)?, errors(&c)?);
    let (n_lim, mean_limit, _) = crate::margins::fraction(r1.iter().map(|r| (r.1, r.1)));
    say(
        "## (c) Exp. 2: reaching (0.7) with and without the joint-limit skill (0.3)\n".into(),
        out,
    )?;
    say(
        "| skills | median reach error | p95 | mean joint-limit margin | of the limit | min margin | mean margin at the selection | of the limit | converged |"
            .into(),
        out,
    )?;
    say("|---|---|---|---|---|---|---|---|---|".into(), out)?;
    for (label, e, m, sm, rs, r) in [
        ("kinematics alone (0.7)", &ec0, &ma, &sa, &r0, &c0),
        (
            "kinematics (0.7) + joint limits (0.3)",
            &ec,
            &mc,
            &sc,
            &r1,
            &c,
        ),
    ] {
        let (_, _, reached_of) = crate::margins::fraction(rs.iter().map(|r| (r.2, r.1)));
        let (_, _, selected_of) = crate::margins::fraction(rs.iter().map(|r| (r.3, r.1)));
        say(
            format!(
                "| {label} | {:.3} mm | {:.3} mm | {:.3} | {:.2} | {:.3} | {:.3} | {:.2} | {:.0} % |",
                percentile(e, 0.5) * 1e3,
                percentile(e, 0.95) * 1e3,
                mean(m),
                reached_of,
                m.iter().copied().fold(f64::INFINITY, f64::min),
                mean(sm),
                selected_of,
                100.0 * converged(r)? as f64 / e.len().max(1) as f64
            ),
            out,
        )?;
    }
    say(
        format!(
            "\nThe limit (the best margin of any posture that reaches the target, {n_lim} of {} targets reachable): mean {mean_limit:.3}. Margin ratio (with / without): {:.2} at the reached postures, {:.2} at the DNF's selections.",
            r1.len(),
            mean(&mc) / mean(&ma),
            mean(&sc) / mean(&sa),
        ),
        out,
    )?;
    // Fig. 5: the joint field for the Exp. 1 point, with and without the joint-limit skill,
    // with the priorities, plateau and quality target of the Exp. 2 system.
    let exp2 = skillfield_system::System::load(&systems[2])?;
    let entry = |n: &str| {
        exp2.skills
            .iter()
            .find(|e| e.name == n)
            .with_context(|| format!("{}: no skill `{n}`", systems[2].display()))
    };
    let (reach_e, limits_e) = (entry("reach")?, entry("limits")?);
    let quality = limits_e
        .targets()
        .into_iter()
        .find(|t| t.field == "quality")
        .with_context(|| {
            format!(
                "{}: the limits skill has no quality task",
                systems[2].display()
            )
        })?;
    let fig5_path = dir.join("fig5_joint_field.png");
    let f5 = crate::fig5::build(
        ("config/skills/icub_kinematics.toml (built in)", KINEMATICS),
        ("config/skills/icub_joint_limits.toml (built in)", LIMITS),
        &fine,
        args.fig5_units as usize,
        p,
        &quality,
        (reach_e.priority, limits_e.priority),
        &exp2.plateau,
        &exp2.dnf,
        &fig5_path,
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
    say(
        format!(
            "\n## Fig. 5: the joint field ({}^4 units) for the Exp. 1 point\n\nThe kinematics network trained on the {} babbled postures near the target, the joint-limit network on all {}; task `{quality}`. Selected posture (DNF readout, rad): kinematics alone {}; with the joint-limit skill {}.",
            f5.units,
            f5.kinematics_samples,
            fine.rows(),
            sel(&f5.selected[0]),
            sel(&f5.selected[1]),
        ),
        out,
    )?;
    writeln!(log, "wrote {}", fig5_path.display())?;
    say(
        format!("\nWhole demo: {:.0} s.", started.elapsed().as_secs_f64()),
        out,
    )?;

    let mdp = dir.join("results.md");
    skillfield_skill::atomic::write_atomic(&mdp, |w| w.write_all(md.as_bytes()))
        .with_context(|| format!("{}: cannot write", mdp.display()))?;
    writeln!(
        out,
        "\nwrote {} (and the CSV tables beside it)",
        mdp.display()
    )?;
    Ok(())
}
