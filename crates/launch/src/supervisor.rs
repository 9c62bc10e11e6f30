//! The launcher: starts a system's processes, keeps them alive and reports them.
//!
//! - One system per namespace: the launcher holds the namespace's `launcher` role (a lock
//!   file, see `skillfield_bus::process::RoleLock`), and the arbiter and the simulator hold
//!   theirs, so a second launch, arbiter or simulator is refused naming who runs there.
//! - Supervision: a process whose policy is `restart = "on-failure"` (the default) and that
//!   fails (a non-zero exit, a signal such as kill -9) is started again at once, then after a
//!   delay that doubles from 100 ms to 3.2 s on each further failure; more than [`MAX_RESTARTS`] failures within a minute stop the
//!   system with an error naming the process and its log ([`crate::Backoff`]).
//! - State survives a restart: a restarted simulator starts from the last state the simulator
//!   before it published (a thread of the launcher reads every state as it comes), a
//!   restarted arbiter gets the task table back (the launcher re-sends the tasks it last saw),
//!   a restarted skill comes back under its name with its tasks.
//! - Skills added at run time: a start request (`launcher/request`, [`crate::request_start`])
//!   adds a skill, checked against the system's motor field and started and supervised like
//!   the system's own; a stop request ends one and does not start it again.
//! - No orphans: every process gets `--launcher PID:START` and stops when the launcher is
//!   gone, however it ended.
//! - The launcher publishes [`SystemInfo`] (its processes, pids and restarts) on `system`.
//!
//! Each process's log (its stderr) goes to the launcher's stderr and to
//! `<cache>/logs/<namespace>-<process>.log`.

use crate::policy::{Backoff, Decision, RestartPolicy};
use crate::spec::ProcessSpec;
use crate::terminate::{sigterm, terminate};
use anyhow::{Context, Result, bail};
use skillfield_bus::process::{ProcessId, RoleLock};
use skillfield_bus::{
    Bus, Inbox, LaunchAction, LaunchReply, LaunchRequest, MAX_PROCESSES, MAX_SKILLS, Outbox,
    ProcessKind, ProcessState, ProcessStatus, State, SystemInfo, Task, TaskTable, name, name_str,
    now_ns,
};
use skillfield_system::{Restart, SkillEntry, System};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// More failures than this within [`RESTART_WINDOW`] stop the system.
pub const MAX_RESTARTS: usize = 5;
/// The window of [`MAX_RESTARTS`].
pub const RESTART_WINDOW: Duration = Duration::from_secs(60);

/// Where trained skills and logs are cached: `$SKILLFIELD_CACHE`, else `.skillfield/cache`,
/// made absolute against the working directory.
pub fn cache_dir() -> PathBuf {
    let dir = std::env::var_os("SKILLFIELD_CACHE")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(".skillfield/cache"));
    std::path::absolute(&dir).unwrap_or(dir)
}

/// Where the launcher writes the log of `process` in `namespace` (where `skill start` writes
/// a skill's, too).
pub fn log_path(namespace: &str, process: &str) -> PathBuf {
    cache_dir()
        .join("logs")
        .join(format!("{namespace}-{process}.log"))
}

/// One process of the system.
#[derive(Debug)]
struct Proc {
    name: String,
    spec: ProcessSpec,
    restart: Restart,
    child: Option<Child>,
    started: Option<Instant>,
    restarts: u32,
    backoff: Backoff,
    due: Option<Instant>,
    log: PathBuf,
    /// Added at run time by a request (removed from the table once it has ended).
    added: bool,
    /// A stop was requested: it is not started again.
    stopping: bool,
}

impl Proc {
    fn new(name: &str, spec: ProcessSpec, restart: Restart, log: PathBuf) -> Self {
        Self {
            name: name.to_string(),
            spec,
            restart,
            child: None,
            started: None,
            restarts: 0,
            backoff: Backoff::new(RestartPolicy::default()),
            due: None,
            log,
            added: false,
            stopping: false,
        }
    }

    fn kind(&self) -> ProcessKind {
        self.spec.kind()
    }

    /// How the launcher's messages name it.
    fn role(&self) -> String {
        match self.kind() {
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

/// A thread that reads every simulator state as it comes (woken by the state event), so that
/// a restarted simulator resumes from the last state the dead one published, not from the
/// one the launcher's loop happened to see last.
struct StateKeeper {
    latest: Arc<Mutex<Option<State>>>,
    stop: Arc<AtomicBool>,
    /// Counts the thread's reads: [`StateKeeper::fresh`] waits for one more.
    cycles: Arc<std::sync::atomic::AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl StateKeeper {
    fn start(namespace: &str) -> Result<Self> {
        let latest = Arc::new(Mutex::new(None));
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let ns = namespace.to_string();
        let cycles = Arc::new(std::sync::atomic::AtomicU64::new(0));
        let (l, s, c) = (latest.clone(), stop.clone(), cycles.clone());
        let thread = std::thread::spawn(move || {
            let opened = (|| -> Result<_> {
                let bus = Bus::open(&ns, "launcher-state")?;
                let sub = bus.subscriber::<State>()?;
                let wake = bus.waker::<State>()?;
                Ok((bus, sub, wake))
            })();
            let (_bus, sub, wake) = match opened {
                Ok(x) => {
                    let _ = ready_tx.send(Ok(()));
                    x
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            while !s.load(Ordering::Relaxed) {
                skillfield_bus::wait_event(&wake, Duration::from_millis(5));
                if let Ok(Some(st)) = sub.latest()
                    && let Ok(mut g) = l.lock()
                {
                    *g = Some(st);
                }
                c.fetch_add(1, Ordering::Release);
            }
        });
        ready_rx
            .recv()
            .context("the launcher's state reader did not start")??;
        Ok(Self {
            latest,
            stop,
            cycles,
            thread: Some(thread),
        })
    }

    fn latest(&self) -> Option<State> {
        self.latest.lock().ok().and_then(|g| *g)
    }

    /// The newest state once the thread has read the bus again after this call (at most
    /// 50 ms): a state whose wake-up was lost with its dead publisher is read too.
    fn fresh(&self) -> Option<State> {
        let seen = self.cycles.load(Ordering::Acquire);
        let deadline = Instant::now() + Duration::from_millis(50);
        while self.cycles.load(Ordering::Acquire) <= seen && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(1));
        }
        self.latest()
    }
}

impl Drop for StateKeeper {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A running system.
pub struct Launcher {
    namespace: String,
    me: ProcessId,
    procs: Vec<Proc>,
    motor_hash: u64,
    motor_name: String,
    info_out: Outbox<SystemInfo>,
    tasks_in: Inbox<TaskTable>,
    requests: Outbox<Task>,
    launch_in: Inbox<LaunchRequest>,
    launch_out: Outbox<LaunchReply>,
    states: StateKeeper,
    system_name: String,
    /// The system file (absolute), announced for recorders and viewers.
    system_file: PathBuf,
    /// The newest task table seen, and the one to give a restarted arbiter.
    table: Option<TaskTable>,
    restore: Option<(TaskTable, Instant, Instant)>,
    seq: u64,
    last_info: Instant,
    stopping: bool,
    _lock: RoleLock,
    // Dropped last: the ports above belong to it.
    _bus: Bus,
}

/// The skill file of a system's skill, which must exist (a caller trains missing ones first).
fn skill_file(sys: &System, entry: &SkillEntry) -> Result<PathBuf> {
    match &entry.file {
        Some(f) if f.exists() => Ok(f.clone()),
        Some(f) => bail!(
            "{}: skill `{}`: its file {} does not exist",
            sys.file.display(),
            entry.name,
            f.display()
        ),
        None => bail!(
            "{}: skill `{}` has no trained file (train it first)",
            sys.file.display(),
            entry.name
        ),
    }
}

/// Checks that the skill file `file` has the motor field of hash `motor_hash`.
fn check_motor(file: &Path, skill: &str, motor_hash: u64, motor_name: &str) -> Result<()> {
    let loaded = skillfield_skill::file::load(file)?;
    let hash = loaded.motor().stable_hash();
    if hash != motor_hash {
        bail!(
            "skill `{skill}` ({}) has motor field `{}` with hash {hash:016x}, the system's `[motor]` `{motor_name}` has {motor_hash:016x}: they must be the same field (columns, ranges, units, sigma, cut-off)",
            file.display(),
            loaded.motor().name(),
        );
    }
    Ok(())
}

impl Launcher {
    /// Takes the namespace, checks the system (every skill's file exists and has the
    /// system's motor field), and starts its processes: simulator, arbiter, bridge, skills.
    pub fn start(sys: &System, namespace: &str) -> Result<Self> {
        let lock = RoleLock::acquire(
            namespace,
            "launcher",
            &format!("system `{}` from {}", sys.name, sys.file.display()),
        )
        .context("launching (one system per namespace; `skillfield status` shows it)")?;
        if sys.skills.len() > MAX_SKILLS {
            bail!(
                "{}: {} skills; a namespace holds at most {} (MAX_SKILLS)",
                sys.file.display(),
                sys.skills.len(),
                MAX_SKILLS
            );
        }
        let motor_hash = sys.motor.stable_hash();
        let logs = cache_dir().join("logs");
        std::fs::create_dir_all(&logs)
            .with_context(|| format!("{}: cannot create", logs.display()))?;
        let proc =
            |name: &str, spec, restart| Proc::new(name, spec, restart, log_path(namespace, name));
        let mut procs = Vec::new();
        // A ROS 2 robot as the body takes the simulator's place.
        if !sys.ros2.as_ref().is_some_and(|r| r.body) {
            procs.push(proc(
                "simulator",
                ProcessSpec::Simulator(skillfield_simulator::Config::from_system(sys)),
                sys.simulator.restart,
            ));
        }
        procs.push(proc(
            "arbiter",
            ProcessSpec::Arbiter(skillfield_arbiter::Process {
                system: sys.file.clone(),
            }),
            sys.arbiter.restart,
        ));
        if let Some(b) = &sys.bridge {
            procs.push(proc("bridge", ProcessSpec::Bridge(b.clone()), b.restart));
        }
        if let Some(r) = &sys.ros2 {
            let spec = ProcessSpec::Ros2 {
                section: r.clone(),
                system: std::path::absolute(&sys.file).unwrap_or_else(|_| sys.file.clone()),
            };
            procs.push(proc("ros2", spec, r.restart));
        }
        for entry in &sys.skills {
            let file = skill_file(sys, entry)?;
            check_motor(&file, &entry.name, motor_hash, sys.motor.name())
                .with_context(|| sys.file.display().to_string())?;
            let cfg = skillfield_skill_service::Config::from_entry(entry, file);
            procs.push(proc(&entry.name, ProcessSpec::Skill(cfg), entry.restart));
        }
        let bus = Bus::open(namespace, "launcher")?;
        let mut l = Self {
            namespace: namespace.to_string(),
            me: ProcessId::this(),
            procs,
            motor_hash,
            motor_name: sys.motor.name().to_string(),
            info_out: bus.publisher::<SystemInfo>()?,
            tasks_in: bus.subscriber::<TaskTable>()?,
            requests: bus.publisher::<Task>()?,
            launch_in: bus.subscriber::<LaunchRequest>()?,
            launch_out: bus.publisher::<LaunchReply>()?,
            states: StateKeeper::start(namespace)?,
            system_name: sys.name.clone(),
            system_file: std::path::absolute(&sys.file).unwrap_or_else(|_| sys.file.clone()),
            table: None,
            restore: None,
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

    fn spawn(&mut self, k: usize) -> Result<()> {
        let p = &self.procs[k];
        let mut spec = p.spec.clone();
        if let ProcessSpec::Simulator(cfg) = &mut spec
            && p.restarts > 0
            && let Some(s) = self.states.fresh()
        {
            // A restarted simulator goes on from where the arm was.
            cfg.initial = Some(s.joints[..s.dof as usize].to_vec());
        }
        let mut c = spec.command(&self.namespace, Some(self.me))?;
        c.stdout(Stdio::null()).stderr(Stdio::piped());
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

    /// Looks after the processes: takes the task table and the requests, restarts what
    /// failed (and is due), gives a restarted arbiter its tasks back, publishes the report.
    /// An error when a process failed too often (the system should then stop); `Ok(false)`
    /// once every process has ended for good.
    pub fn poll(&mut self, log: &mut dyn Write) -> Result<bool> {
        let now = Instant::now();
        if let Some(t) = self.tasks_in.latest()? {
            self.table = Some(t);
        }
        for k in 0..self.procs.len() {
            self.reap(k, now, log)?;
        }
        // Skills added at run time leave the table once they have ended; requests come after
        // the exits, so a skill that was asked to stop and has exited can be started again.
        self.procs
            .retain(|p| !(p.added && p.state() == ProcessState::Ended));
        while let Some(req) = self.launch_in.next()? {
            let reply = self.on_request(&req, log);
            self.launch_out.send(reply)?;
        }
        for k in 0..self.procs.len() {
            if self.procs[k].due.is_some_and(|d| d <= now) && !self.stopping {
                self.procs[k].restarts += 1;
                self.spawn(k)?;
                if self.procs[k].kind() == ProcessKind::Arbiter {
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

    /// Process `k`: if it has exited, decides (its policy) whether it starts again.
    fn reap(&mut self, k: usize, now: Instant, log: &mut dyn Write) -> Result<()> {
        let p = &mut self.procs[k];
        let Some(child) = p.child.as_mut() else {
            return Ok(());
        };
        let Some(status) = child.try_wait()? else {
            return Ok(());
        };
        p.child = None;
        writeln!(
            log,
            "{} exited: {status} (log: {})",
            p.role(),
            p.log.display()
        )?;
        let ran = p.started.map_or(Duration::ZERO, |t| now.duration_since(t));
        let wanted = self.stopping || p.stopping;
        match p
            .backoff
            .on_exit(p.restart, !status.success(), wanted, ran, now)
        {
            Decision::Done => {}
            // A skill added at run time that keeps failing is given up alone: it is not the
            // system's.
            Decision::GiveUp(n) if p.added => {
                writeln!(
                    log,
                    "the {} failed {n} times within {} s; it is not started again (its log: {})",
                    p.role(),
                    RESTART_WINDOW.as_secs(),
                    p.log.display()
                )?;
            }
            Decision::GiveUp(n) => bail!(
                "the {} failed {n} times within {} s; stopping the system (its log: {})",
                p.role(),
                RESTART_WINDOW.as_secs(),
                p.log.display()
            ),
            Decision::RestartAfter(d) => {
                p.due = Some(now + d);
                writeln!(log, "restarting the {} in {} ms", p.role(), d.as_millis())?;
            }
        }
        Ok(())
    }

    /// Answers one request.
    fn on_request(&mut self, req: &LaunchRequest, log: &mut dyn Write) -> LaunchReply {
        let mut reply = LaunchReply {
            request: req.request,
            launcher_pid: self.me.pid,
            ..LaunchReply::default()
        };
        let skill = name_str(&req.name);
        let result = match req.action.get() {
            Some(LaunchAction::Start) => self.add_skill(&skill, req.text().unwrap_or_default()),
            Some(LaunchAction::Stop) => self.stop_skill(&skill),
            None => Err(anyhow::anyhow!(
                "unknown request (another skillfield version?)"
            )),
        };
        match result {
            Ok((pid, text)) => {
                reply.ok = true.into();
                reply.pid = pid;
                reply.set_text(&text);
                let _ = writeln!(
                    log,
                    "{}",
                    if req.action.get() == Some(LaunchAction::Start) {
                        format!("started skill `{skill}` on request (pid {pid})")
                    } else {
                        format!("stopping skill `{skill}` on request")
                    }
                );
            }
            Err(e) => {
                let why = format!("{e:#}");
                // A stop of a skill it does not supervise is answered, not logged: the
                // requester then asks the skill itself (one on another host, say).
                if req.action.get() != Some(LaunchAction::Stop) {
                    let _ = writeln!(log, "refused a request for skill `{skill}`: {why}");
                }
                reply.set_text(&why);
            }
        }
        reply
    }

    /// Adds skill `skill` from a `[[skill]]` table and starts it: (pid, log file).
    fn add_skill(&mut self, skill: &str, text: &str) -> Result<(u32, String)> {
        let entry =
            SkillEntry::from_toml_str(text, &format!("the start request of skill `{skill}`"))?;
        if entry.name != skill {
            bail!(
                "the request names skill `{skill}`, its table `{}`",
                entry.name
            );
        }
        if let Some(p) = self.procs.iter().find(|p| {
            p.kind() == ProcessKind::Skill && p.name == skill && p.state() != ProcessState::Ended
        }) {
            bail!(
                "skill `{skill}` is already supervised by this launcher ({})",
                if p.child.is_some() {
                    "running"
                } else {
                    "restarting"
                }
            );
        }
        let live = self
            .procs
            .iter()
            .filter(|p| p.kind() == ProcessKind::Skill && p.state() != ProcessState::Ended)
            .count();
        if live >= MAX_SKILLS {
            bail!(
                "the launcher already runs {live} skills, the most a namespace holds (MAX_SKILLS = {MAX_SKILLS})"
            );
        }
        let file = match &entry.file {
            Some(f) if f.is_absolute() && f.exists() => f.clone(),
            Some(f) => bail!(
                "skill file {} does not exist (or is not an absolute path)",
                f.display()
            ),
            None => bail!("the request gives no skill file"),
        };
        check_motor(&file, skill, self.motor_hash, &self.motor_name)?;
        let cfg = skillfield_skill_service::Config::from_entry(&entry, file);
        let mut p = Proc::new(
            skill,
            ProcessSpec::Skill(cfg),
            entry.restart,
            log_path(&self.namespace, skill),
        );
        p.added = true;
        if let Some(parent) = p.log.parent() {
            std::fs::create_dir_all(parent)?;
        }
        std::fs::File::create(&p.log)
            .with_context(|| format!("{}: cannot create", p.log.display()))?;
        // Ended skills leave the table (a system skill of that name is replaced), so that it
        // holds at most the simulator, the arbiter, the bridge, the ROS 2 adapter and
        // MAX_SKILLS skills.
        self.procs
            .retain(|q| !(q.kind() == ProcessKind::Skill && q.state() == ProcessState::Ended));
        self.procs.push(p);
        let k = self.procs.len() - 1;
        if let Err(e) = self.spawn(k) {
            self.procs.pop();
            return Err(e);
        }
        let p = &self.procs[k];
        Ok((
            p.child.as_ref().map_or(0, Child::id),
            p.log.display().to_string(),
        ))
    }

    /// Stops skill `skill` for good (SIGTERM if it runs; no restart): (pid, "").
    fn stop_skill(&mut self, skill: &str) -> Result<(u32, String)> {
        let p = self
            .procs
            .iter_mut()
            .find(|p| {
                p.kind() == ProcessKind::Skill
                    && p.name == skill
                    && p.state() != ProcessState::Ended
            })
            .with_context(|| format!("no skill named `{skill}` is supervised by this launcher"))?;
        p.stopping = true;
        p.due = None;
        let pid = p.child.as_ref().map_or(0, Child::id);
        if pid > 0 {
            sigterm(pid);
        }
        Ok((pid, String::new()))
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
                kind: p.kind().into(),
                state: p.state().into(),
                name: if p.kind() == ProcessKind::Skill {
                    name(&p.name).unwrap_or_default()
                } else {
                    Default::default()
                },
                pid: p.child.as_ref().map_or(0, Child::id),
                restarts: p.restarts,
                flags: match &p.spec {
                    ProcessSpec::Bridge(b) if b.insecure && b.tls_cert.is_none() => {
                        ProcessStatus::INSECURE
                    }
                    _ => 0,
                },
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
                sigterm(c.id());
            }
        }
        for p in &mut self.procs {
            if let Some(mut c) = p.child.take() {
                terminate(&mut c, Duration::from_secs(3));
            }
        }
    }
}

impl Drop for Launcher {
    fn drop(&mut self) {
        self.stop();
    }
}
