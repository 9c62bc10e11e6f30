//! Starting and stopping skills of the running system: through the namespace's launcher where
//! one runs (supervised like the system's own skills), else as a process of their own.

use crate::client::{Client, status_skills};
use crate::error::{Error, Result};
use skillfield_bus::view::describe;
use skillfield_bus::{MAX_SKILLS, SkillState, StopRequest, name_str};
use skillfield_launch::{Started, launcher_info, request_start, request_stop, terminate};
use skillfield_skill::Target;
use skillfield_system::{ClimbSlope, Restart, SkillEntry};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A skill to start ([`Client::start_skill`]), as `skill start` takes it.
#[derive(Debug, Clone, PartialEq)]
pub struct SkillStart {
    /// The trained skill file.
    pub file: PathBuf,
    /// Its name (default: the skill's own).
    pub name: Option<String>,
    /// Priority a_k of Eq. 19.
    pub priority: f32,
    /// Default tasks of this skill.
    pub tasks: Vec<Target>,
    /// An at-least target, once met, keeps steering the refinement up its field.
    pub climb: bool,
    /// Where a climbing target's slope comes from.
    pub climb_slope: ClimbSlope,
    /// It answers only on the units of the skills above its priority (`--within-higher`).
    pub within_higher: bool,
    /// What the launcher does when it fails; `None`: its default (`on-failure`) where a
    /// launcher runs. Without a launcher only `never` (or `None`) is accepted.
    pub restart: Option<Restart>,
    /// How long to wait for the arbiter to take it in.
    pub timeout: Duration,
}

impl SkillStart {
    /// Starting `file` with the defaults: priority 1, no tasks, 20 s to join.
    pub fn new(file: impl Into<PathBuf>) -> Self {
        SkillStart {
            file: file.into(),
            name: None,
            priority: 1.0,
            tasks: Vec::new(),
            climb: false,
            climb_slope: ClimbSlope::default(),
            within_higher: false,
            restart: None,
            timeout: Duration::from_secs(20),
        }
    }

    /// The skill as a system file's `[[skill]]` table, named `name`.
    fn entry(&self, name: &str) -> SkillEntry {
        let mut e = SkillEntry {
            name: name.to_string(),
            spec: None,
            file: Some(std::path::absolute(&self.file).unwrap_or_else(|_| self.file.clone())),
            priority: self.priority,
            babble: None,
            task: Default::default(),
            restart: self.restart.unwrap_or_default(),
            climb: self.climb,
            climb_slope: self.climb_slope,
            within_higher: self.within_higher,
        };
        e.set_targets(&self.tasks);
        e
    }
}

/// Who runs a started skill.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Supervisor {
    /// The namespace's launcher (pid): it restarts it by its policy and stops it with itself.
    Launcher(u32),
    /// Nobody: it was spawned as a process of its own, and nobody restarts it.
    Nobody,
}

/// A skill that joined the system.
#[derive(Debug, Clone, PartialEq)]
pub struct StartedSkill {
    /// Its name.
    pub name: String,
    /// Its process id.
    pub pid: u32,
    /// Its log file.
    pub log: PathBuf,
    /// Who supervises it.
    pub supervisor: Supervisor,
    /// Its restart policy (what the launcher applies).
    pub restart: Restart,
    /// How the arbiter describes its state when it joined.
    pub state: &'static str,
}

/// What started a skill, and how to undo it.
enum Starter {
    Launcher(Started),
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
    fn undo(&mut self, client: &Client, name: &str) {
        match self {
            Starter::Launcher(_) => {
                let _ = request_stop(client.bus(), name, Duration::from_secs(5));
            }
            Starter::Spawned(c, _) => {
                terminate(c, Duration::from_secs(3));
            }
        }
    }

    /// Whether the skill has ended before joining (how, if so).
    fn ended(&mut self, client: &Client, name: &str) -> Result<Option<String>> {
        match self {
            Starter::Spawned(c, _) => Ok(c
                .try_wait()
                .map_err(|source| Error::Io {
                    path: format!("skill process {}", c.id()),
                    source,
                })?
                .map(|st| st.to_string())),
            Starter::Launcher(started) => {
                // The launcher restarts a failing skill: a restart before joining says it
                // failed.
                let info = launcher_info(client.bus())?;
                let me = info.as_ref().and_then(|i| {
                    i.processes[..i.count as usize]
                        .iter()
                        .find(|p| name_str(&p.name) == name)
                        .copied()
                });
                Ok(match me {
                    // The launcher's listing can lag behind a start (or not come within its
                    // wait on a loaded machine): unlisted counts as ended only once the
                    // process is gone.
                    None if skillfield_bus::process::pid_runs(started.pid) => None,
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

impl Client {
    /// Starts a skill and waits until the arbiter has taken it in: through the namespace's
    /// launcher where one runs, else as a process of its own (the `skillfield` binary). A skill
    /// that fails, is refused or does not join in time is stopped again, and the error says
    /// why (with its log where it ended).
    pub fn start_skill(&self, start: &SkillStart) -> Result<StartedSkill> {
        let name = self.check_start(start)?;
        // One start of a name at a time (two would share the log and race for the name).
        let _starting = skillfield_bus::process::RoleLock::acquire(
            self.namespace(),
            &format!("start-{name}"),
            &format!("skill start of `{name}`"),
        )?;
        let running = self.bus().list_skills()?;
        if running.contains(&name) {
            return Err(Error::Invalid(format!(
                "a skill named `{name}` is already running in namespace `{}`",
                self.namespace()
            )));
        }
        if running.len() >= MAX_SKILLS {
            return Err(Error::Refused(format!(
                "namespace `{}` already runs {} skills, the most it holds (MAX_SKILLS = {MAX_SKILLS}); stop one first",
                self.namespace(),
                running.len()
            )));
        }
        let mut starter = self.spawn_skill(start, &name)?;
        let r = self.wait_joined(start, &name, &mut starter);
        if r.is_err() {
            starter.undo(self, &name);
        }
        r
    }

    /// Checks the options and gives the skill's name.
    fn check_start(&self, a: &SkillStart) -> Result<String> {
        if !(a.priority.is_finite() && a.priority >= 0.0) {
            return Err(Error::Invalid(format!(
                "priority {}: a priority must be a finite number >= 0",
                skillfield_population::shorten(&a.priority.to_string(), 60)
            )));
        }
        if a.timeout.is_zero() {
            return Err(Error::Invalid(
                "timeout must be a number of seconds > 0".into(),
            ));
        }
        // Loaded whole: a file that is not a trained skill is refused here, before a process
        // starts.
        let skill = skillfield_skill::file::load(&a.file)?;
        let name = a.name.clone().unwrap_or(skill.meta.name);
        skillfield_bus::check_skill_name(&name)?;
        Ok(name)
    }

    /// Starts the process: through the launcher, or spawned.
    fn spawn_skill(&self, a: &SkillStart, name: &str) -> Result<Starter> {
        let entry = a.entry(name);
        if launcher_info(self.bus())?.is_some() {
            let started =
                request_start(self.bus(), &entry, Duration::from_secs(30)).map_err(|e| {
                    Error::Refused(format!(
                        "starting skill `{name}` in namespace `{}`: {e:#}",
                        self.namespace()
                    ))
                })?;
            return Ok(Starter::Launcher(started));
        }
        if a.restart.is_some_and(|r| r != Restart::Never) {
            return Err(Error::Invalid(format!(
                "restart on-failure: no launcher runs in namespace `{}` to restart the skill (launch the system with `skillfield launch`, or leave out the restart policy)",
                self.namespace()
            )));
        }
        let log_path = skillfield_launch::log_path(self.namespace(), name);
        let io = |path: &Path| {
            let path = path.display().to_string();
            move |source| Error::Io { path, source }
        };
        if let Some(logs) = log_path.parent() {
            std::fs::create_dir_all(logs).map_err(io(logs))?;
        }
        let log_file = std::fs::File::create(&log_path).map_err(io(&log_path))?;
        let cfg = skillfield_skill_service::Config::from_entry(&entry, a.file.clone());
        let mut c = skillfield_launch::ProcessSpec::Skill(cfg).command(self.namespace(), None)?;
        {
            use std::os::unix::process::CommandExt;
            c.process_group(0);
        }
        let out = log_file.try_clone().map_err(io(&log_path))?;
        c.stdout(out).stderr(log_file);
        let child = c.spawn().map_err(|source| Error::Io {
            path: "the skill process".into(),
            source,
        })?;
        Ok(Starter::Spawned(child, log_path))
    }

    /// Waits until the arbiter lists the skill as alive, or it fails, is refused or times
    /// out.
    fn wait_joined(&self, a: &SkillStart, name: &str, st: &mut Starter) -> Result<StartedSkill> {
        let deadline = Instant::now() + a.timeout;
        loop {
            if let Some(how) = st.ended(self, name)? {
                let text = std::fs::read_to_string(st.log()).unwrap_or_default();
                return Err(Error::Failed(format!(
                    "skill `{name}` {how} before joining; its log ({}):\n{}",
                    st.log().display(),
                    text.trim_end()
                )));
            }
            if let Some(s) = self.latest_status()?
                && let Some((_, k)) = status_skills(&s).into_iter().find(|(n, _)| n == name)
            {
                if k.state.get() == Some(SkillState::Refused) {
                    return Err(Error::Refused(format!(
                        "the arbiter refused skill `{name}`: its motor field (hash {:016x}) does not match the arbiter's ({:016x}); the skill was stopped",
                        k.field_hash, s.field_hash
                    )));
                }
                if k.age_ms < 1000.0 {
                    return Ok(StartedSkill {
                        name: name.to_string(),
                        pid: st.pid(),
                        log: st.log().to_path_buf(),
                        supervisor: match st {
                            Starter::Launcher(l) => Supervisor::Launcher(l.launcher_pid),
                            Starter::Spawned(..) => Supervisor::Nobody,
                        },
                        restart: a.restart.unwrap_or_default(),
                        state: describe(k.state.get()),
                    });
                }
            }
            if Instant::now() > deadline {
                return Err(Error::Timeout(format!(
                    "skill `{name}` did not join within {} s and was stopped; is an arbiter running in namespace `{}`? log: {}",
                    a.timeout.as_secs_f64(),
                    self.namespace(),
                    st.log().display()
                )));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Stops a running skill and waits until it is gone: through the launcher if it
    /// supervises the skill (it is then not started again), else over the bus (a skill
    /// started without a launcher, or on another host).
    pub fn stop_skill(&self, name: &str) -> Result<()> {
        skillfield_bus::check_skill_name(name)?;
        let bus = self.bus();
        let by_launcher =
            launcher_info(bus)?.is_some() && request_stop(bus, name, Duration::from_secs(5))?;
        if !by_launcher {
            self.ask_to_stop(name)?;
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut asked = Instant::now();
        while bus.list_skills()?.iter().any(|s| s == name) {
            if Instant::now() > deadline {
                return Err(Error::Timeout(format!(
                    "skill `{name}` was asked to stop but is still running after 5 s"
                )));
            }
            // A skill on another host gets the request through the bridges, where a message
            // can be lost: ask again every second while it is still listed (a second request
            // to a skill already stopping changes nothing).
            if !by_launcher && asked.elapsed() >= Duration::from_secs(1) {
                let _ = bus.stop_skill(name)?;
                asked = Instant::now();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(())
    }

    /// Sends the skill its stop request over the bus.
    fn ask_to_stop(&self, name: &str) -> Result<()> {
        match self.bus().stop_skill(name)? {
            StopRequest::Delivered => Ok(()),
            StopRequest::NoSuchSkill => Err(Error::Invalid(format!(
                "no skill named `{name}` is running in namespace `{}`",
                self.namespace()
            ))),
            StopRequest::NobodyListens => Err(Error::Failed(format!(
                "skill `{name}` is registered in namespace `{}` but its process no longer listens: it has exited or died (see its log, {}); the arbiter removes what a dead one left within a second",
                self.namespace(),
                skillfield_launch::log_path(self.namespace(), name).display()
            ))),
        }
    }
}
