//! The running system from the command line: `launch`, `skill start|stop|list`,
//! `task set|clear`, `status`, and the hidden `service` command that runs one process.
//!
//! Every command takes `--namespace` (default [`DEFAULT_NAMESPACE`]): commands of one user
//! meet without the flag, and tests and parallel runs use their own.

use crate::view::StatusView;
use anyhow::{Context, Result, bail};
use skillfield_bus::{Bus, DEFAULT_NAMESPACE, Status, Wake, wait_once};
use skillfield_client::{Client, SkillStart, Supervisor};
use skillfield_launch::Launcher;
use skillfield_skill::Target;
use skillfield_system::System;
use std::io::Write;
use std::path::PathBuf;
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
    /// The ROS 2 adapter (as `skillfield ros2`).
    Ros2(Box<skillfield_ros2::Args>),
}

/// Runs a service in this process.
pub fn service(s: &Service) -> Result<()> {
    match s {
        Service::Simulator(a) => skillfield_simulator::run(a),
        Service::Arbiter(a) => skillfield_arbiter::run(a),
        Service::Skill(a) => skillfield_skill_service::run(a),
        Service::Ros2(a) => crate::ros2(a),
    }
}

/// Every skill of `sys` with its trained file, trained where it is missing (a progress bar
/// on stderr meanwhile).
pub fn resolve_skills(sys: &mut System, log: &mut dyn Write) -> Result<()> {
    let bar = crate::progress::Bar::new();
    skillfield_launch::resolve_skills(sys, log, &|w, d, t| bar.report(w, d, t))
}

/// Options of `skillfield launch`.
#[derive(Debug, Clone, clap::Args)]
pub struct LaunchArgs {
    /// System file (e.g. config/systems/icub_reach.toml).
    pub system: PathBuf,
    #[command(flatten)]
    pub ns: Ns,
}

/// `launch`: runs the system until Ctrl-C or SIGTERM (what is left of the namespace once
/// every process has ended is removed by [`crate::run`], as after every command).
pub fn launch(args: &LaunchArgs, ns: &Ns, log: &mut dyn Write) -> Result<()> {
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
            let have = skillfield_client::status_skills(&s);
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
            "system `{}` running in namespace `{}`: {}, arbiter, skills {}; Ctrl-C stops it",
            sys.name,
            ns.namespace,
            if sys.ros2.as_ref().is_some_and(|r| r.body) {
                "a ROS 2 robot as the body"
            } else {
                "simulator"
            },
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
    /// Answer only on the units the highest-priority skill above this one answers on (a
    /// system file's `within_higher = true`; strict priorities only).
    #[arg(long)]
    pub within_higher: bool,
    /// In a launched system, what its launcher does when the skill fails: `on-failure`
    /// (start it again, as the system's own skills) or `never`. Without a launcher nobody
    /// restarts it, and only `never` is accepted.
    #[arg(long)]
    pub restart: Option<skillfield_system::Restart>,
    /// How long to wait for the arbiter to take the skill in (s).
    #[arg(long, default_value_t = 20.0)]
    pub timeout: f64,
}

/// A client's error about one of `options` as the command line names it (`--priority ...`).
pub fn as_flag(e: skillfield_client::Error, options: &[&str]) -> anyhow::Error {
    match e {
        skillfield_client::Error::Invalid(m)
            if options
                .iter()
                .any(|o| m.strip_prefix(o).is_some_and(|r| r.starts_with([' ', ':']))) =>
        {
            anyhow::anyhow!("--{m}")
        }
        e => e.into(),
    }
}

impl SkillStartArgs {
    /// The start as the client takes it.
    fn to_start(&self) -> Result<SkillStart> {
        Ok(SkillStart {
            file: self.file.clone(),
            name: self.name.clone(),
            priority: self.priority,
            tasks: self.tasks.clone(),
            climb: self.climb,
            climb_slope: self.climb_slope,
            within_higher: self.within_higher,
            restart: self.restart,
            timeout: crate::seconds(self.timeout),
        })
    }
}

/// `skill start`: starts the skill and waits until the arbiter has taken it in.
fn skill_start(client: &Client, a: &SkillStartArgs, out: &mut dyn Write) -> Result<()> {
    let s = client
        .start_skill(&a.to_start()?)
        .map_err(|e| as_flag(e, &["priority", "restart", "timeout"]))?;
    writeln!(
        out,
        "skill `{}` joined (pid {}, priority {}, {}); {}; log: {}",
        s.name,
        s.pid,
        a.priority,
        s.state,
        match s.supervisor {
            Supervisor::Launcher(pid) => format!(
                "supervised by the launcher (pid {pid}, restart {}): it stops with the launcher",
                s.restart.as_str()
            ),
            Supervisor::Nobody => "no launcher runs here: nobody restarts it".into(),
        },
        s.log.display(),
    )?;
    Ok(())
}

/// `skill start|stop|list`.
pub fn skill(cmd: &SkillCmd, ns: &Ns, out: &mut dyn Write) -> Result<()> {
    let client = Client::open_as(&ns.namespace, "cli")?;
    match cmd {
        SkillCmd::Start(a) => skill_start(&client, a, out),
        SkillCmd::Stop { name: n } => {
            client.stop_skill(n)?;
            writeln!(out, "skill `{n}` stopped")?;
            Ok(())
        }
        SkillCmd::List { json } => {
            let st = client.status()?;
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

/// `task set|clear`.
pub fn task(cmd: &TaskCmd, ns: &Ns, out: &mut dyn Write) -> Result<()> {
    let client = Client::open_as(&ns.namespace, "cli")?;
    match cmd {
        TaskCmd::Set { task } => {
            client.set_task(task)?;
            writeln!(out, "task set: {task}")?;
        }
        TaskCmd::Clear { field } => {
            client
                .clear_task(field)
                .map_err(|e| anyhow::Error::new(e).context("task clear"))?;
            writeln!(out, "task `{}` cleared", crate::short(field))?;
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
    let v = Client::open_as(&args.ns.namespace, "cli")?.view()?;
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
        "arbiter: {:.0} ticks/s, motor field hash {}, {} ({} commands so far), priorities {}{}",
        a.rate_hz,
        a.field_hash,
        if a.solution {
            "solution: commanding"
        } else {
            "no solution: no command"
        },
        a.commands,
        a.regime,
        match (a.reselections, a.searching) {
            (0, false) => String::new(),
            (0, true) => ", pursuing the target".into(),
            (n, true) => format!(", pursuing the target ({n} re-selections)"),
            (n, false) => format!(", {n} re-selections"),
        }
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
            for p in &l.processes {
                if let Some(w) = &p.warning {
                    writeln!(out, "warning: {}: {w}", p.name)?;
                }
            }
        }
        None => writeln!(out, "launcher: none reports (processes started by hand)")?,
    }
    print_skills(&v, out)
}
