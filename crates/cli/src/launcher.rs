//! The launcher: starts a system's processes, keeps them alive and reports them.
//!
//! - One system per namespace: the launcher holds the namespace's `launcher` role (a lock
//!   file, see `skillfield_bus::process::RoleLock`), and the arbiter and the simulator hold
//!   theirs, so a second launch, arbiter or simulator is refused naming who runs there.
//! - Supervision: a process whose policy is `restart = "on-failure"` (the default) and that
//!   fails (a non-zero exit, a signal such as kill -9) is started again after a delay that
//!   doubles from 100 ms to 3.2 s; more than [`MAX_RESTARTS`] failures within a minute stop the
//!   system with an error naming the process and its log.
//! - State survives a restart: a restarted simulator starts from the last joint state it
//!   published, a restarted arbiter gets the task table back (the launcher re-sends the tasks
//!   it last saw), a restarted skill comes back under its name with its tasks.
//! - No orphans: every process gets `--launcher PID:START` and stops when the launcher is
//!   gone, however it ended.
//! - The launcher publishes [`SystemInfo`] (its processes, pids and restarts) on `system`.
//!
//! Each process's log (its stderr) goes to the launcher's stderr and to
//! `<cache>/logs/<namespace>-<process>.log`.

use crate::runtime::{cache_dir, ensure_skill, service_command, terminate};
use anyhow::{Context, Result, bail};
use skillfield_bus::process::{ProcessId, RoleLock};
use skillfield_bus::{
    Bus, Inbox, MAX_PROCESSES, Outbox, ProcessKind, ProcessState, ProcessStatus, State, SystemInfo,
    Task, TaskTable, name, now_ns,
};
use skillfield_skill::Target;
use skillfield_system::{Restart, System};
use std::collections::VecDeque;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// More failures than this within [`RESTART_WINDOW`] stop the system.
pub const MAX_RESTARTS: usize = 5;
/// The window of [`MAX_RESTARTS`].
pub const RESTART_WINDOW: Duration = Duration::from_secs(60);
const FIRST_BACKOFF: Duration = Duration::from_millis(100);
const MAX_BACKOFF: Duration = Duration::from_millis(3200);
/// A process that ran this long before failing starts again after the first delay.
const STABLE: Duration = Duration::from_secs(10);

/// How to start one process.
#[derive(Debug, Clone)]
enum Spawn {
    Simulator(skillfield_simulator::Config),
    Arbiter(PathBuf),
    Skill {
        file: PathBuf,
        priority: f32,
        tasks: Vec<Target>,
        climb: bool,
        climb_slope: skillfield_system::ClimbSlope,
    },
    Bridge(skillfield_system::BridgeSection),
}

/// One process of the system.
#[derive(Debug)]
struct Proc {
    kind: ProcessKind,
    name: String,
    spawn: Spawn,
    restart: Restart,
    child: Option<Child>,
    started: Option<Instant>,
    restarts: u32,
    recent: VecDeque<Instant>,
    due: Option<Instant>,
    backoff: Duration,
    log: PathBuf,
}

impl Proc {
    /// How the launcher's messages name it.
    fn role(&self) -> String {
        match self.kind {
            ProcessKind::Skill => format!("skill `{}`", self.name),
            _ => self.name.clone(),
        }
    }

    fn state(&self) -> ProcessState {
        if self.child.is_some() {
            ProcessState::Running
        } else if self.due.is_some() {
            ProcessState::Restarting
        } else {
            ProcessState::Ended
        }
    }
}

/// A running system.
pub struct Launcher {
    namespace: String,
    me: ProcessId,
    procs: Vec<Proc>,
    info_out: Outbox<SystemInfo>,
    tasks_in: Inbox<TaskTable>,
    state_in: Inbox<State>,
    requests: Outbox<Task>,
    system_name: String,
    /// The system file (absolute), announced for recorders and viewers.
    system_file: PathBuf,
    /// The newest task table seen, and the one to give a restarted arbiter.
    table: Option<TaskTable>,
    restore: Option<(TaskTable, Instant, Instant)>,
    state: Option<State>,
    seq: u64,
    last_info: Instant,
    stopping: bool,
    _lock: RoleLock,
    // Dropped last: the ports above belong to it.
    _bus: Bus,
}

/// Where the launcher writes the log of `process` in `namespace` (where `skill start` writes
/// a skill's, too).
pub fn log_path(namespace: &str, process: &str) -> PathBuf {
    cache_dir()
        .join("logs")
        .join(format!("{namespace}-{process}.log"))
}

/// Copies a child's stderr to ours and to its log file, line by line.
fn tee(stderr: std::process::ChildStderr, log: &Path) {
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log);
    std::thread::spawn(move || {
        let mut file = file.ok();
        for line in std::io::BufReader::new(stderr).lines() {
            let Ok(line) = line else { break };
            let _ = writeln!(std::io::stderr().lock(), "{line}");
            if let Some(f) = file.as_mut() {
                let _ = writeln!(f, "{line}");
            }
        }
    });
}

impl Launcher {
    /// Takes the namespace, checks the system (every skill's motor field against the
    /// system's), and starts its processes: simulator, arbiter, skills.
    pub fn start(sys: &System, namespace: &str, log: &mut dyn Write) -> Result<Self> {
        let lock = RoleLock::acquire(
            namespace,
            "launcher",
            &format!("system `{}` from {}", sys.name, sys.file.display()),
        )
        .context("launching (one system per namespace; `skillfield status` shows it)")?;
        if sys.skills.len() > skillfield_bus::MAX_SKILLS {
            bail!(
                "{}: {} skills; a namespace holds at most {} (MAX_SKILLS)",
                sys.file.display(),
                sys.skills.len(),
                skillfield_bus::MAX_SKILLS
            );
        }
        let motor_hash = sys.motor.stable_hash();
        let mut procs = Vec::new();
        let logs = cache_dir().join("logs");
        std::fs::create_dir_all(&logs)
            .with_context(|| format!("{}: cannot create", logs.display()))?;
        let mut add = |kind, name: &str, spawn, restart| {
            procs.push(Proc {
                kind,
                name: name.to_string(),
                spawn,
                restart,
                child: None,
                started: None,
                restarts: 0,
                recent: VecDeque::new(),
                due: None,
                backoff: FIRST_BACKOFF,
                log: log_path(namespace, name),
            });
        };
        add(
            ProcessKind::Simulator,
            "simulator",
            Spawn::Simulator(skillfield_simulator::Config::from_system(sys)),
            sys.simulator.restart,
        );
        add(
            ProcessKind::Arbiter,
            "arbiter",
            Spawn::Arbiter(sys.file.clone()),
            sys.arbiter.restart,
        );
        if let Some(b) = &sys.bridge {
            add(
                ProcessKind::Bridge,
                "bridge",
                Spawn::Bridge(b.clone()),
                b.restart,
            );
        }
        for entry in &sys.skills {
            let file = ensure_skill(sys, entry, log)?;
            let skill = skillfield_skill::file::load(&file)?;
            let hash = skill.motor().stable_hash();
            if hash != motor_hash {
                bail!(
                    "{}: skill `{}` ({}) has motor field `{}` with hash {hash:016x}, the system's `[motor]` `{}` has {motor_hash:016x}: they must be the same field (columns, ranges, units, sigma, cut-off)",
                    sys.file.display(),
                    entry.name,
                    file.display(),
                    skill.motor().name(),
                    sys.motor.name()
                );
            }
            add(
                ProcessKind::Skill,
                &entry.name,
                Spawn::Skill {
                    file,
                    priority: entry.priority,
                    tasks: entry.targets(),
                    climb: entry.climb,
                    climb_slope: entry.climb_slope,
                },
                entry.restart,
            );
        }
        let bus = Bus::open(namespace, "launcher")?;
        let mut l = Self {
            namespace: namespace.to_string(),
            me: ProcessId::this(),
            procs,
            info_out: bus.publisher::<SystemInfo>()?,
            tasks_in: bus.subscriber::<TaskTable>()?,
            state_in: bus.subscriber::<State>()?,
            requests: bus.publisher::<Task>()?,
            system_name: sys.name.clone(),
            system_file: std::path::absolute(&sys.file).unwrap_or_else(|_| sys.file.clone()),
            table: None,
            restore: None,
            state: None,
            seq: 0,
            last_info: Instant::now() - Duration::from_secs(1),
            stopping: false,
            _lock: lock,
            _bus: bus,
        };
        for k in 0..l.procs.len() {
            // Truncate the logs of a previous run.
            let _ = std::fs::File::create(&l.procs[k].log);
            l.spawn(k)?;
        }
        l.publish_info()?;
        Ok(l)
    }

    /// The command line of process `k`.
    fn command(&self, k: usize) -> Result<Command> {
        let p = &self.procs[k];
        let ns = self.namespace.as_str();
        let me = self.me.to_string();
        let mut c = match &p.spawn {
            Spawn::Simulator(cfg) => {
                let mut cfg = cfg.clone();
                // A restarted simulator goes on from where the arm was.
                if let Some(s) = &self.state
                    && p.restarts > 0
                {
                    cfg.initial = Some(s.joints[..s.dof as usize].to_vec());
                }
                let mut c = service_command("simulator")?;
                c.args(["--namespace", ns]).args(cfg.to_args());
                c
            }
            Spawn::Arbiter(file) => {
                let mut c = service_command("arbiter")?;
                c.args(["--namespace", ns, "--system"]).arg(file);
                c
            }
            Spawn::Skill {
                file,
                priority,
                tasks,
                climb,
                climb_slope,
            } => {
                let mut c = crate::runtime::skill_command(ns, file, &p.name, *priority)?;
                for t in tasks {
                    c.arg("--task").arg(t.to_string());
                }
                if *climb {
                    c.arg("--climb");
                }
                if !climb_slope.is_learned() {
                    c.args(["--climb-slope", climb_slope.as_str()]);
                }
                c
            }
            Spawn::Bridge(b) => {
                let exe = std::env::current_exe().context("locating the skillfield binary")?;
                let mut c = Command::new(exe);
                c.args(["bridge", "--namespace", ns]).stdin(Stdio::null());
                if let Some(d) = &b.domain {
                    c.args(["--domain", d]);
                }
                if let Some(h) = &b.host {
                    c.args(["--host", h]);
                }
                for e in &b.listen {
                    c.args(["--listen", e]);
                }
                for e in &b.connect {
                    c.args(["--connect", e]);
                }
                c
            }
        };
        c.arg("--launcher").arg(me);
        c.stdout(Stdio::null()).stderr(Stdio::piped());
        Ok(c)
    }

    fn spawn(&mut self, k: usize) -> Result<()> {
        let mut c = self.command(k)?;
        let p = &mut self.procs[k];
        let mut child = c
            .spawn()
            .with_context(|| format!("starting the {}", p.role()))?;
        if let Some(e) = child.stderr.take() {
            tee(e, &p.log);
        }
        p.child = Some(child);
        p.started = Some(Instant::now());
        p.due = None;
        Ok(())
    }

    /// Looks after the processes: reads the state and the task table, restarts what failed
    /// (and is due), gives a restarted arbiter its tasks back, publishes the report. An error
    /// when a process failed too often (the system should then stop); `Ok(false)` once every
    /// process has ended for good.
    pub fn poll(&mut self, log: &mut dyn Write) -> Result<bool> {
        let now = Instant::now();
        if let Some(s) = self.state_in.latest()? {
            self.state = Some(s);
        }
        if let Some(t) = self.tasks_in.latest()? {
            self.table = Some(t);
        }
        for k in 0..self.procs.len() {
            let p = &mut self.procs[k];
            let Some(child) = p.child.as_mut() else {
                continue;
            };
            let Some(status) = child.try_wait()? else {
                continue;
            };
            p.child = None;
            writeln!(
                log,
                "{} exited: {status} (log: {})",
                p.role(),
                p.log.display()
            )?;
            if self.stopping || status.success() || p.restart == Restart::Never {
                continue;
            }
            if p.started.is_some_and(|t| now.duration_since(t) >= STABLE) {
                p.backoff = FIRST_BACKOFF;
            }
            p.recent.push_back(now);
            while p
                .recent
                .front()
                .is_some_and(|t| now.duration_since(*t) > RESTART_WINDOW)
            {
                p.recent.pop_front();
            }
            if p.recent.len() > MAX_RESTARTS {
                bail!(
                    "the {} failed {} times within {} s; stopping the system (its log: {})",
                    p.role(),
                    p.recent.len(),
                    RESTART_WINDOW.as_secs(),
                    p.log.display()
                );
            }
            p.due = Some(now + p.backoff);
            writeln!(
                log,
                "restarting the {} in {} ms",
                p.role(),
                p.backoff.as_millis()
            )?;
            p.backoff = (p.backoff * 2).min(MAX_BACKOFF);
        }
        for k in 0..self.procs.len() {
            if self.procs[k].due.is_some_and(|d| d <= now) && !self.stopping {
                self.procs[k].restarts += 1;
                self.spawn(k)?;
                if self.procs[k].kind == ProcessKind::Arbiter {
                    // The tasks the dead arbiter held (or those still to restore after an
                    // earlier restart); what is read from now on is the new arbiter's.
                    let want = self.restore.map(|r| r.0).or(self.table);
                    self.table = None;
                    if let Some(t) = want
                        && t.count > 0
                    {
                        self.restore = Some((t, now, now));
                    }
                }
            }
        }
        self.restore_tasks(now, log)?;
        if now.duration_since(self.last_info) >= Duration::from_millis(100) {
            self.publish_info()?;
        }
        Ok(self
            .procs
            .iter()
            .any(|p| p.child.is_some() || p.due.is_some()))
    }

    /// Re-sends the tasks of the table the dead arbiter held until the new one has them all.
    fn restore_tasks(&mut self, now: Instant, log: &mut dyn Write) -> Result<()> {
        let Some((want, since, last_sent)) = self.restore else {
            return Ok(());
        };
        // A field the new arbiter already has a task on (restored, or set since by a user)
        // is left as it is: only missing fields are sent again.
        let missing: Vec<Task> = want.tasks[..want.count as usize]
            .iter()
            .filter(|w| {
                !self.table.as_ref().is_some_and(|t| {
                    t.tasks[..t.count as usize]
                        .iter()
                        .any(|h| h.field == w.field)
                })
            })
            .copied()
            .collect();
        // `table` holds only what the new arbiter published (cleared at the restart).
        if self.table.is_some() && missing.is_empty() {
            writeln!(
                log,
                "the restarted arbiter has its tasks back ({})",
                want.count
            )?;
            self.restore = None;
            return Ok(());
        }
        if now.duration_since(since) > Duration::from_secs(10) {
            writeln!(
                log,
                "warning: the restarted arbiter did not take the tasks back within 10 s"
            )?;
            self.restore = None;
            return Ok(());
        }
        if now.duration_since(last_sent) >= Duration::from_millis(200) || last_sent == since {
            for t in &missing {
                self.requests.send(*t)?;
            }
            self.restore = Some((want, since, now));
        }
        Ok(())
    }

    /// The launcher's report, as it publishes it.
    pub fn info(&self) -> SystemInfo {
        let mut info = SystemInfo {
            seq: self.seq,
            sent_ns: now_ns(),
            name: name(&self.system_name).unwrap_or_default(),
            launcher_pid: self.me.pid,
            launcher_start: self.me.start,
            ..SystemInfo::default()
        };
        info.set_system_file(&self.system_file);
        for (k, p) in self.procs.iter().take(MAX_PROCESSES).enumerate() {
            info.processes[k] = ProcessStatus {
                kind: p.kind.into(),
                state: p.state().into(),
                name: if p.kind == ProcessKind::Skill {
                    name(&p.name).unwrap_or_default()
                } else {
                    Default::default()
                },
                pid: p.child.as_ref().map_or(0, Child::id),
                restarts: p.restarts,
            };
            info.count = (k + 1) as u32;
        }
        info
    }

    fn publish_info(&mut self) -> Result<()> {
        self.seq += 1;
        self.last_info = Instant::now();
        self.info_out.send(self.info())?;
        Ok(())
    }

    /// Stops every process (SIGTERM to all at once, SIGKILL after 3 s) and reaps them.
    pub fn stop(&mut self) {
        self.stopping = true;
        for p in &mut self.procs {
            p.due = None;
            if let Some(c) = &p.child {
                let pid = nix::unistd::Pid::from_raw(c.id() as i32);
                let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM);
            }
        }
        for p in &mut self.procs {
            if let Some(mut c) = p.child.take() {
                terminate(&mut c);
            }
        }
    }
}

impl Drop for Launcher {
    fn drop(&mut self) {
        self.stop();
    }
}
