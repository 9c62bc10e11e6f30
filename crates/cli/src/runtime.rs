//! The running system from the command line: `launch`, `skill start|stop|list`,
//! `task set|clear`, `status`, and the hidden `service` command that runs one process.
//!
//! Every command takes `--namespace` (default [`DEFAULT_NAMESPACE`]): commands of one user
//! meet without the flag, and tests and parallel runs use their own.

use crate::robot::babble_dataset;
use crate::view::StatusView;
use anyhow::{Context, Result, bail};
use skillfield_bus::{
    Bus, DEFAULT_NAMESPACE, MAX_TASK_DIMS, SkillInfo, SkillState, Status, StopRequest, Task,
    TaskTable, Wake, name, name_str, wait_once,
};
use skillfield_kinematics::Robot;
use skillfield_launch::{
    Launcher, cache_dir, launcher_info, request_start, request_stop, terminate,
};
use skillfield_skill::{Relation, SkillSpec, Target, file};
use skillfield_system::{SkillEntry, System};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// `--namespace`, shared by every runtime command.
#[derive(Debug, Clone, clap::Args)]
pub struct Ns {
    /// Namespace of the running system (processes of one system share it).
    #[arg(long, default_value = DEFAULT_NAMESPACE, global = true)]
    pub namespace: String,
}

/// The hidden `service` command: runs one process of the system in the foreground.
#[derive(Debug, clap::Subcommand)]
pub enum Service {
    /// The simulator.
    Simulator(skillfield_simulator::Args),
    /// The arbiter.
    Arbiter(skillfield_arbiter::Args),
    /// One skill.
    Skill(skillfield_skill_service::Args),
}

/// Runs a service in this process.
pub fn service(s: &Service) -> Result<()> {
    match s {
        Service::Simulator(a) => skillfield_simulator::run(a),
        Service::Arbiter(a) => skillfield_arbiter::run(a),
        Service::Skill(a) => skillfield_skill_service::run(a),
    }
}

/// Gives every skill of `sys` its trained file ([`ensure_skill`]: trained first where it is
/// missing), as the launcher needs them.
pub fn resolve_skills(sys: &mut System, log: &mut dyn Write) -> Result<()> {
    for k in 0..sys.skills.len() {
        let file = ensure_skill(sys, &sys.skills[k], log)?;
        sys.skills[k].file = Some(file);
    }
    Ok(())
}

/// The skill file of a system's skill: given, or cached under a name keyed by the spec, the
/// robot and the babbling parameters; trained (babbling the robot) when missing.
pub fn ensure_skill(sys: &System, entry: &SkillEntry, log: &mut dyn Write) -> Result<PathBuf> {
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
    let (grid, random, seed) = match &entry.babble {
        Some(b) if b.grid.is_some() || b.random.is_some() => (b.grid, b.random, b.seed),
        _ => (Some(10), None, 0),
    };
    let key = skillfield_skill::fnv1a(
        // The file format is part of the key: a newer format is trained anew, not read from
        // an older file.
        format!(
            "{grid:?}/{random:?}/{seed}/v{}",
            skillfield_skill::file::FORMAT_VERSION
        )
        .as_bytes(),
        skillfield_skill::fnv1a(
            &robot_text,
            skillfield_skill::fnv1a(text.as_bytes(), skillfield_skill::FNV_OFFSET),
        ),
    );
    let path = match &entry.file {
        Some(f) => f.clone(),
        None => cache_dir().join(format!("{}-{key:016x}.skill", spec.name)),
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
    let data = babble_dataset(&robot, grid, random, seed, &sys.robot.display().to_string())?;
    train_to_file(&spec, &text, spec_path, &data, &path)?;
    Ok(path)
}

/// Trains `spec` on `data` with a progress bar and saves the skill file to `path`.
pub fn train_to_file(
    spec: &SkillSpec,
    text: &str,
    spec_path: &Path,
    data: &skillfield_skill::Dataset,
    path: &Path,
) -> Result<(skillfield_skill::Skill, skillfield_sigmapi::TrainReport)> {
    let bar = crate::progress::bar(0, "training");
    let trained = skillfield_skill::train(
        spec,
        text,
        &spec_path.display().to_string(),
        data,
        &|done, rows| {
            bar.set_length(rows as u64);
            bar.set_position(done as u64);
        },
    )?;
    bar.finish_and_clear();
    file::save(&trained.0, path)?;
    Ok(trained)
}

/// Waits until the arbiter's status satisfies `ok`, up to `timeout`.
pub fn wait_status(
    bus: &Bus,
    timeout: Duration,
    mut ok: impl FnMut(&Status) -> bool,
) -> Result<Option<Status>> {
    let sub = bus.subscriber::<Status>()?;
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Some(s) = sub.latest()?
            && ok(&s)
        {
            return Ok(Some(s));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(None)
}

/// The skills in a status, by name.
pub fn status_skills(s: &Status) -> Vec<(String, &skillfield_bus::SkillStatus)> {
    s.skills[..s.skill_count as usize]
        .iter()
        .map(|k| (name_str(&k.name), k))
        .collect()
}

/// Options of `skillfield launch`.
#[derive(Debug, Clone, clap::Args)]
pub struct LaunchArgs {
    /// System file (e.g. config/systems/icub_reach.toml).
    pub system: PathBuf,
    #[command(flatten)]
    pub ns: Ns,
}

/// `launch`: runs the system until Ctrl-C or SIGTERM.
pub fn launch(args: &LaunchArgs, ns: &Ns, log: &mut dyn Write) -> Result<()> {
    let r = run_launched(args, ns, log);
    // Once every process of the namespace has ended, nothing of it is left behind (a refused
    // launch removes nothing: the running system's processes are alive).
    let _ = skillfield_bus::remove_if_unused(&ns.namespace);
    r
}

fn run_launched(args: &LaunchArgs, ns: &Ns, log: &mut dyn Write) -> Result<()> {
    let mut sys = System::load(&args.system)?;
    resolve_skills(&mut sys, log)?;
    let mut launcher = Launcher::start(&sys, &ns.namespace)?;
    let bus = Bus::open(&ns.namespace, "launch")?;
    let names: Vec<String> = sys.skills.iter().map(|s| s.name.clone()).collect();
    let deadline = Instant::now() + Duration::from_secs(30);
    let sub = bus.subscriber::<Status>()?;
    let up = loop {
        if !launcher.poll(log)? {
            bail!("every process of system `{}` has exited", sys.name);
        }
        if let Some(s) = sub.latest()? {
            let have = status_skills(&s);
            if names.iter().all(|n| have.iter().any(|(h, _)| h == n)) {
                break true;
            }
        }
        if Instant::now() > deadline {
            break false;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    if up {
        writeln!(
            log,
            "system `{}` running in namespace `{}`: simulator, arbiter, skills {}; Ctrl-C stops it",
            sys.name,
            ns.namespace,
            names.join(", ")
        )?;
    } else {
        writeln!(log, "warning: not every skill joined within 30 s")?;
    }
    let ws = bus.wait_set()?;
    let _tick = ws
        .attach_interval(Duration::from_millis(10))
        .context("attaching the tick")?;
    loop {
        if wait_once(&ws, Duration::from_millis(100), |_| {})? == Wake::Stop {
            break;
        }
        match launcher.poll(log) {
            Ok(true) => {}
            Ok(false) => {
                writeln!(log, "every process has exited")?;
                return Ok(());
            }
            Err(e) => {
                launcher.stop();
                return Err(e);
            }
        }
    }
    writeln!(log, "stopping")?;
    launcher.stop();
    Ok(())
}

/// `skill`: a subcommand and the namespace.
#[derive(Debug, clap::Args)]
pub struct SkillArgs {
    /// What to do.
    #[command(subcommand)]
    pub cmd: SkillCmd,
    #[command(flatten)]
    pub ns: Ns,
}

/// `task`: a subcommand and the namespace.
#[derive(Debug, clap::Args)]
pub struct TaskArgs {
    /// What to do.
    #[command(subcommand)]
    pub cmd: TaskCmd,
    #[command(flatten)]
    pub ns: Ns,
}

/// `skill` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum SkillCmd {
    /// Start a skill process in the background; returns once the arbiter has taken it in.
    Start(SkillStartArgs),
    /// Stop a running skill.
    Stop {
        /// The skill's name.
        name: String,
    },
    /// List the skills the arbiter sees.
    List {
        /// Print one JSON document (`{"namespace": ..., "skills": [...]}`) instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// Options of `skill start`.
#[derive(Debug, Clone, clap::Args)]
pub struct SkillStartArgs {
    /// Skill file.
    pub file: PathBuf,
    /// Priority a_k of Eq. 19.
    #[arg(long, default_value_t = 1.0)]
    pub priority: f32,
    /// Name (default: the skill's own).
    #[arg(long)]
    pub name: Option<String>,
    /// A default task FIELD=v1,v2,... (or FIELD>=v1,v2,...) for this skill.
    #[arg(long = "task", value_parser = Target::parse, allow_hyphen_values = true)]
    pub tasks: Vec<Target>,
    /// An at-least target, once met, keeps steering the skill's refinement toward the top of
    /// its field (a system file's `climb = true`).
    #[arg(long)]
    pub climb: bool,
    /// Where a climbing target's slope comes from: `learned` or `observed` (a system file's
    /// `climb_slope`).
    #[arg(long, default_value = "learned")]
    pub climb_slope: skillfield_system::ClimbSlope,
    /// In a launched system, what its launcher does when the skill fails: `on-failure`
    /// (start it again, as the system's own skills) or `never`. Without a launcher nobody
    /// restarts it, and only `never` is accepted.
    #[arg(long)]
    pub restart: Option<skillfield_system::Restart>,
    /// How long to wait for the arbiter to take the skill in (s).
    #[arg(long, default_value_t = 20.0)]
    pub timeout: f64,
}

/// Where `skill start` writes the log of skill `name` in `namespace`.
fn skill_log(namespace: &str, name: &str) -> PathBuf {
    skillfield_launch::log_path(namespace, name)
}

/// Who started a skill for `skill start`, and how to undo it.
enum Starter {
    /// The namespace's launcher supervises it.
    Launcher(skillfield_launch::Started),
    /// This command spawned it.
    Spawned(std::process::Child, PathBuf),
}

impl Starter {
    fn pid(&self) -> u32 {
        match self {
            Starter::Launcher(s) => s.pid,
            Starter::Spawned(c, _) => c.id(),
        }
    }

    fn log(&self) -> &Path {
        match self {
            Starter::Launcher(s) => &s.log,
            Starter::Spawned(_, log) => log,
        }
    }

    /// Stops what was started (a start that timed out or was refused).
    fn undo(&mut self, bus: &Bus, name: &str) {
        match self {
            Starter::Launcher(_) => {
                let _ = request_stop(bus, name, Duration::from_secs(5));
            }
            Starter::Spawned(c, _) => {
                terminate(c, Duration::from_secs(3));
            }
        }
    }

    /// Whether the skill has ended before joining (its exit, if known).
    fn ended(&mut self, bus: &Bus, name: &str) -> Result<Option<String>> {
        match self {
            Starter::Spawned(c, _) => Ok(c.try_wait()?.map(|st| st.to_string())),
            Starter::Launcher(started) => {
                // The launcher restarts a failing skill: one restart before joining says it
                // failed.
                let info = launcher_info(bus)?;
                let me = info.as_ref().and_then(|i| {
                    i.processes[..i.count as usize]
                        .iter()
                        .find(|p| name_str(&p.name) == name)
                        .copied()
                });
                Ok(match me {
                    None => Some("ended (the launcher no longer lists it)".into()),
                    Some(p) if p.restarts > 0 || p.pid != started.pid => {
                        Some("failed (the launcher is restarting it)".into())
                    }
                    Some(_) => None,
                })
            }
        }
    }
}

/// Checks `skill start`'s options and gives the skill's name.
fn check_start(a: &SkillStartArgs) -> Result<String> {
    if !(a.priority.is_finite() && a.priority >= 0.0) {
        bail!(
            "--priority {}: a priority must be a finite number >= 0",
            crate::short(&a.priority.to_string())
        );
    }
    if !(a.timeout.is_finite() && a.timeout > 0.0) {
        bail!("--timeout must be a number of seconds > 0");
    }
    let skill = file::load(&a.file)?;
    let name_s = a.name.clone().unwrap_or_else(|| skill.meta.name.clone());
    skillfield_bus::check_skill_name(&name_s)?;
    Ok(name_s)
}

/// The skill `skill start` asks for, as a system file's `[[skill]]` table.
fn start_entry(a: &SkillStartArgs, name_s: &str) -> skillfield_system::SkillEntry {
    let mut e = skillfield_system::SkillEntry {
        name: name_s.to_string(),
        spec: None,
        file: Some(std::path::absolute(&a.file).unwrap_or_else(|_| a.file.clone())),
        priority: a.priority,
        babble: None,
        task: Default::default(),
        restart: a.restart.unwrap_or_default(),
        climb: a.climb,
        climb_slope: a.climb_slope,
    };
    e.set_targets(&a.tasks);
    e
}

/// Starts the skill: through the namespace's launcher where one runs (supervised like the
/// system's own skills), else as a process of its own (the `skillfield` binary).
fn start_process(bus: &Bus, a: &SkillStartArgs, name_s: &str, ns: &Ns) -> Result<Starter> {
    let entry = start_entry(a, name_s);
    if launcher_info(bus)?.is_some() {
        let started = request_start(bus, &entry, Duration::from_secs(30)).with_context(|| {
            format!("starting skill `{name_s}` in namespace `{}`", ns.namespace)
        })?;
        return Ok(Starter::Launcher(started));
    }
    if entry.restart != skillfield_system::Restart::Never && a.restart.is_some() {
        bail!(
            "--restart on-failure: no launcher runs in namespace `{}` to restart the skill (launch the system with `skillfield launch`, or leave out --restart)",
            ns.namespace
        );
    }
    let log_path = skill_log(&ns.namespace, name_s);
    if let Some(logs) = log_path.parent() {
        std::fs::create_dir_all(logs)
            .with_context(|| format!("{}: cannot create", logs.display()))?;
    }
    let log_file = std::fs::File::create(&log_path)
        .with_context(|| format!("{}: cannot create", log_path.display()))?;
    let cfg = skillfield_skill_service::Config::from_entry(&entry, a.file.clone());
    let mut c = skillfield_launch::ProcessSpec::Skill(cfg).command(&ns.namespace, None)?;
    {
        use std::os::unix::process::CommandExt;
        c.process_group(0);
    }
    c.stdout(log_file.try_clone()?).stderr(log_file);
    let child = c.spawn().context("starting the skill process")?;
    Ok(Starter::Spawned(child, log_path))
}

/// `skill start`: starts the skill and waits until the arbiter has taken it in.
fn skill_start(bus: &Bus, a: &SkillStartArgs, ns: &Ns, out: &mut dyn Write) -> Result<()> {
    let name_s = check_start(a)?;
    // One start of a name at a time (two would share the log and race for the name).
    let _starting = skillfield_bus::process::RoleLock::acquire(
        &ns.namespace,
        &format!("start-{name_s}"),
        &format!("skill start of `{name_s}`"),
    )?;
    let running = bus.list_skills()?;
    if running.contains(&name_s) {
        bail!(
            "a skill named `{name_s}` is already running in namespace `{}`",
            ns.namespace
        );
    }
    if running.len() >= skillfield_bus::MAX_SKILLS {
        bail!(
            "namespace `{}` already runs {} skills, the most it holds (MAX_SKILLS = {}); stop one first",
            ns.namespace,
            running.len(),
            skillfield_bus::MAX_SKILLS
        );
    }
    let mut starter = start_process(bus, a, &name_s, ns)?;
    let deadline = Instant::now() + Duration::from_secs_f64(a.timeout.max(0.1));
    let sub = bus.subscriber::<Status>()?;
    loop {
        if let Some(how) = starter.ended(bus, &name_s)? {
            starter.undo(bus, &name_s);
            let text = std::fs::read_to_string(starter.log()).unwrap_or_default();
            bail!(
                "skill `{name_s}` {how} before joining; its log ({}):\n{}",
                starter.log().display(),
                text.trim_end()
            );
        }
        if let Some(s) = sub.latest()?
            && let Some((_, k)) = status_skills(&s).into_iter().find(|(n, _)| *n == name_s)
        {
            if k.state.get() == Some(SkillState::Refused) {
                starter.undo(bus, &name_s);
                bail!(
                    "the arbiter refused skill `{name_s}`: its motor field (hash {:016x}) does not match the arbiter's ({:016x}); the skill was stopped",
                    k.field_hash,
                    s.field_hash
                );
            }
            if k.age_ms < 1000.0 {
                writeln!(
                    out,
                    "skill `{name_s}` joined (pid {}, priority {}, {}); {}; log: {}",
                    starter.pid(),
                    a.priority,
                    crate::view::describe(k.state.get()),
                    match &starter {
                        Starter::Launcher(l) => format!(
                            "supervised by the launcher (pid {}, restart {}): it stops with the launcher",
                            l.launcher_pid,
                            a.restart.unwrap_or_default().as_str()
                        ),
                        Starter::Spawned(..) => "no launcher runs here: nobody restarts it".into(),
                    },
                    starter.log().display(),
                )?;
                return Ok(());
            }
        }
        if Instant::now() > deadline {
            starter.undo(bus, &name_s);
            bail!(
                "skill `{name_s}` did not join within {} s and was stopped; is an arbiter running in namespace `{}`? log: {}",
                a.timeout,
                ns.namespace,
                starter.log().display()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `skill stop`: through the launcher if it supervises the skill (it is then not started
/// again), else over the bus (a skill started without a launcher, or on another host).
fn skill_stop(bus: &Bus, n: &str, ns: &Ns, out: &mut dyn Write) -> Result<()> {
    skillfield_bus::check_skill_name(n)?;
    let by_launcher =
        launcher_info(bus)?.is_some() && request_stop(bus, n, Duration::from_secs(5))?;
    if !by_launcher {
        match bus.stop_skill(n)? {
            StopRequest::Delivered => {}
            StopRequest::NoSuchSkill => bail!(
                "no skill named `{n}` is running in namespace `{}`",
                ns.namespace
            ),
            StopRequest::NobodyListens => bail!(
                "skill `{n}` is registered in namespace `{}` but its process no longer listens: it has exited or died (see its log, {}); the arbiter removes what a dead one left within a second",
                ns.namespace,
                skill_log(&ns.namespace, n).display()
            ),
        }
    }
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut asked = Instant::now();
    while bus.list_skills()?.iter().any(|s| s == n) {
        if Instant::now() > deadline {
            bail!("skill `{n}` was asked to stop but is still running after 5 s");
        }
        // A skill on another host gets the request through the bridges, where a message
        // can be lost: ask again every second while it is still listed (a second request to
        // a skill already stopping changes nothing).
        if !by_launcher && asked.elapsed() >= Duration::from_secs(1) {
            let _ = bus.stop_skill(n)?;
            asked = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    writeln!(out, "skill `{n}` stopped")?;
    Ok(())
}

/// `skill start|stop|list`.
pub fn skill(cmd: &SkillCmd, ns: &Ns, out: &mut dyn Write) -> Result<()> {
    let bus = Bus::open(&ns.namespace, "cli")?;
    match cmd {
        SkillCmd::Start(a) => skill_start(&bus, a, ns, out),
        SkillCmd::Stop { name: n } => skill_stop(&bus, n, ns, out),
        SkillCmd::List { json } => {
            let st = wait_status(&bus, Duration::from_secs(2), |_| true)?.with_context(|| {
                format!("no arbiter is running in namespace `{}`", ns.namespace)
            })?;
            let v = StatusView::new(&ns.namespace, &st, None);
            if *json {
                #[derive(serde::Serialize)]
                struct List<'a> {
                    namespace: &'a str,
                    skills: &'a [crate::view::SkillView],
                }
                let list = List {
                    namespace: &v.namespace,
                    skills: &v.skills,
                };
                writeln!(out, "{}", serde_json::to_string_pretty(&list)?)?;
                Ok(())
            } else {
                print_skills(&v, out)
            }
        }
    }
}

fn print_skills(v: &StatusView, out: &mut dyn Write) -> Result<()> {
    writeln!(
        out,
        "{:<20} {:>8} {:>9} {:>9} {:>10}  {:<26} host",
        "skill", "priority", "rate/s", "age ms", "task err", "state"
    )?;
    for k in &v.skills {
        writeln!(
            out,
            "{:<20} {:>8.3} {:>9.1} {:>9.1} {:>10.5}  {:<26} {}",
            k.name,
            k.priority,
            k.rate_hz,
            k.age_ms.unwrap_or(f32::INFINITY),
            k.task_error,
            k.description,
            k.host
        )?;
    }
    Ok(())
}

/// `task` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum TaskCmd {
    /// Set a task target: FIELD=v1,v2,... (the field at these values) or FIELD>=v1,v2,...
    /// (at or above them, e.g. quality>=0.4)
    Set {
        /// FIELD=v1,v2,... or FIELD>=v1,v2,...
        #[arg(value_parser = Target::parse, allow_hyphen_values = true)]
        task: Target,
    },
    /// Clear the task on a field.
    Clear {
        /// The field.
        field: String,
    },
}

/// Running skills' descriptions (one service listing and one read per skill: fetch them once
/// and check every target against them).
pub fn skill_infos(bus: &Bus) -> Result<Vec<SkillInfo>> {
    let mut v = Vec::new();
    for s in bus.list_skills()? {
        if let Some(i) = bus.skill_info(&s)? {
            v.push(i);
        }
    }
    Ok(v)
}

/// Checks a task target against the running skills' fields (`infos`, from [`skill_infos`]).
pub fn check_task(infos: &[SkillInfo], field: &str, values: &[f64]) -> Result<()> {
    let found = infos.iter().find_map(|i| {
        i.fields[..i.field_count as usize]
            .iter()
            .find(|f| name_str(&f.name) == field)
    });
    let Some(f) = found else {
        let mut have: Vec<String> = infos
            .iter()
            .flat_map(|i| {
                i.fields[..i.field_count as usize]
                    .iter()
                    .map(|f| name_str(&f.name))
            })
            .collect();
        have.sort();
        have.dedup();
        bail!(
            "no running skill has a task field `{field}` (they have: {})",
            if have.is_empty() {
                "none running".to_string()
            } else {
                have.join(", ")
            }
        );
    };
    if values.len() != f.ndim as usize {
        bail!(
            "task `{field}`: {} values for a {}-D field",
            values.len(),
            f.ndim
        );
    }
    for (k, v) in values.iter().enumerate() {
        if !v.is_finite() {
            bail!("task `{field}`: value {k} ({v}) is not finite");
        }
        if *v < f.lo[k] || *v > f.hi[k] {
            bail!(
                "task `{field}`: value {k} ({v}) is outside the field's range [{}, {}]",
                f.lo[k],
                f.hi[k]
            );
        }
    }
    Ok(())
}

/// The arbiter's task table (it republishes it with history 1), if an arbiter runs.
fn current_tasks(bus: &Bus) -> Result<Option<TaskTable>> {
    let sub = bus.subscriber::<TaskTable>()?;
    let deadline = Instant::now() + Duration::from_millis(500);
    while Instant::now() < deadline {
        if let Some(t) = sub.latest()? {
            return Ok(Some(t));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(None)
}

/// Sends a task request to the arbiter and waits for it to be in the table; returns that
/// table (its `seq` and `origin` say which table first holds the request). `values` is `None`
/// to clear the task.
pub fn send_task(bus: &Bus, field: &str, values: Option<(&[f64], Relation)>) -> Result<TaskTable> {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    let request = ((std::process::id() as u64) << 32)
        | COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let mut t = Task {
        field: name(field).with_context(|| format!("field name `{field}` is too long"))?,
        request,
        ..Task::default()
    };
    match values {
        Some((v, relation)) => {
            if v.len() > MAX_TASK_DIMS {
                bail!("task `{field}`: at most {MAX_TASK_DIMS} values");
            }
            t.len = v.len() as u32;
            t.values[..v.len()].copy_from_slice(v);
            t.relation = relation.into();
        }
        None => t.clear = true.into(),
    }
    let out = bus.publisher::<Task>()?;
    let table = bus.subscriber::<TaskTable>()?;
    // Up to 10 s: an arbiter that restarts after repeated failures may wait 3.2 s to start.
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut last_sent: Option<Instant> = None;
    while Instant::now() < deadline {
        // Sent again until acknowledged: connections are made lazily, and an arbiter that
        // got it may die before applying it (its successor gets it from a repeat; applying a
        // request twice changes nothing).
        let due = last_sent.is_none_or(|t| t.elapsed() >= Duration::from_millis(100))
            || out.subscribers() == 0;
        if due && out.send(t)? > 0 {
            last_sent = Some(Instant::now());
        }
        while let Some(tab) = table.next()? {
            if tab.last_request == request {
                return Ok(tab);
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    bail!("no arbiter acknowledged the task (is the system running in this namespace?)")
}

/// `task set|clear`.
pub fn task(cmd: &TaskCmd, ns: &Ns, out: &mut dyn Write) -> Result<()> {
    let bus = Bus::open(&ns.namespace, "cli")?;
    match cmd {
        TaskCmd::Set { task } => {
            check_task(&skill_infos(&bus)?, &task.field, &task.values)?;
            send_task(&bus, &task.field, Some((&task.values, task.relation)))?;
            writeln!(out, "task set: {task}")?;
        }
        TaskCmd::Clear { field } => {
            if field.trim().is_empty() {
                bail!("task clear: the field name is empty");
            }
            let shown = crate::short(field);
            let table = current_tasks(&bus)?.with_context(|| {
                format!("no arbiter is running in namespace `{}`", ns.namespace)
            })?;
            let set: Vec<String> = table.tasks[..table.count as usize]
                .iter()
                .map(|t| name_str(&t.field))
                .collect();
            if !set.iter().any(|f| f == field) {
                bail!(
                    "no task is set on field `{shown}` (tasks set: {})",
                    if set.is_empty() {
                        "none".to_string()
                    } else {
                        set.join(", ")
                    }
                );
            }
            send_task(&bus, field, None)?;
            writeln!(out, "task `{shown}` cleared")?;
        }
    }
    Ok(())
}

/// Options of `skillfield status`.
#[derive(Debug, Clone, clap::Args)]
pub struct StatusArgs {
    /// Print one JSON document (the arbiter, the simulator state, the command, the skills)
    /// instead of text.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub ns: Ns,
}

/// `status`.
pub fn status(args: &StatusArgs, out: &mut dyn Write) -> Result<()> {
    let ns = &args.ns;
    let bus = Bus::open(&ns.namespace, "cli")?;
    let st = wait_status(&bus, Duration::from_secs(2), |_| true)?
        .with_context(|| format!("no arbiter is running in namespace `{}`", ns.namespace))?;
    let info = launcher_info(&bus)?;
    let v = StatusView::new(&ns.namespace, &st, info.as_ref());
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
        return Ok(());
    }
    let round = |x: &[f64]| {
        x.iter()
            .map(|v| (v * 1e4).round() / 1e4)
            .collect::<Vec<_>>()
    };
    let a = &v.arbiter;
    writeln!(
        out,
        "arbiter: {:.0} ticks/s, motor field hash {}, {} ({} commands so far), priorities {}",
        a.rate_hz,
        a.field_hash,
        if a.solution {
            "solution: commanding"
        } else {
            "no solution: no command"
        },
        a.commands,
        a.regime
    )?;
    match &v.simulator {
        Some(s) => writeln!(
            out,
            "simulator: state {} ({:.1} ms old), joints {:?}, hand ({:.4}, {:.4}, {:.4}) m, quality {:.3}, {}",
            s.seq,
            s.age_ms,
            round(&s.joints),
            s.hand[0],
            s.hand[1],
            s.hand[2],
            s.quality,
            if s.moving { "moving" } else { "still" }
        )?,
        None => writeln!(out, "simulator: no state seen")?,
    }
    if let Some(c) = &v.command {
        writeln!(out, "selection: command {:?}", round(c))?;
    }
    match &v.launcher {
        Some(l) => {
            let procs: Vec<String> = l
                .processes
                .iter()
                .map(|p| {
                    format!(
                        "{} {}{}",
                        p.name,
                        p.state,
                        if p.restarts > 0 {
                            format!(" ({} restarts)", p.restarts)
                        } else {
                            String::new()
                        }
                    )
                })
                .collect();
            writeln!(
                out,
                "launcher: pid {}, system `{}`: {}",
                l.pid,
                l.system,
                procs.join(", ")
            )?;
        }
        None => writeln!(out, "launcher: none reports (processes started by hand)")?,
    }
    print_skills(&v, out)
}
