//! [`Client`]: one connection to the system running in a namespace.

use crate::error::{Error, Result};
use skillfield_bus::view::StatusView;
use skillfield_bus::{
    Bus, Inbox, MAX_TASK_DIMS, Outbox, SkillInfo, SkillStatus, Status, SystemInfo, Task, TaskTable,
    name, name_str,
};
use skillfield_skill::{Relation, Target};
use std::time::{Duration, Instant};

/// How long a status or task query waits for the arbiter's report (it publishes every few
/// milliseconds with history 1).
const QUERY_WAIT: Duration = Duration::from_secs(2);

/// A connection to the system running in a namespace: its status, its tasks, its skills.
///
/// It holds its subscribers and publisher, so repeated calls are cheap. Opening one does not
/// need a running system; a query finds out whether one runs.
pub struct Client {
    namespace: String,
    bus: Bus,
    status: Inbox<Status>,
    tasks: Inbox<TaskTable>,
    /// The newest task table taken from `tasks`: the arbiter publishes it only when it
    /// changes, so a table this client consumed (waiting for an acknowledgement) is still the
    /// current one until another is pending.
    table: std::cell::Cell<Option<TaskTable>>,
    /// The newest status taken from `status` and when: [`Client::status`] answers with it
    /// while no newer one is pending and it is younger than [`FRESH`].
    seen: std::cell::Cell<Option<(Status, Instant)>>,
    /// The launcher's report (history 1, sent when it changes), and the newest one taken.
    system: Inbox<SystemInfo>,
    system_seen: std::cell::Cell<Option<SystemInfo>>,
    task_out: Outbox<Task>,
    /// The task table's wake-up event, opened by the first [`Client::send_task`] (`None` if
    /// it could not be: then it polls).
    tasks_wake: std::cell::OnceCell<Option<skillfield_bus::EventListener>>,
}

/// A status this young is still the newest when no newer one is pending (the arbiter sends
/// one every 10 ms).
const FRESH: Duration = Duration::from_millis(50);

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client")
            .field("namespace", &self.namespace)
            .finish_non_exhaustive()
    }
}

impl Client {
    /// Connects to namespace `namespace` (e.g. [`skillfield_bus::DEFAULT_NAMESPACE`]).
    pub fn open(namespace: &str) -> Result<Self> {
        Self::open_as(namespace, "client")
    }

    /// Connects as a node named `node` (how the process shows up in iceoryx2's listings).
    pub fn open_as(namespace: &str, node: &str) -> Result<Self> {
        let bus = Bus::open(namespace, node)?;
        Ok(Client {
            namespace: namespace.to_string(),
            status: bus.subscriber::<Status>()?,
            tasks: bus.subscriber::<TaskTable>()?,
            table: std::cell::Cell::new(None),
            seen: std::cell::Cell::new(None),
            system: bus.subscriber::<SystemInfo>()?,
            system_seen: std::cell::Cell::new(None),
            task_out: bus.publisher::<Task>()?,
            tasks_wake: std::cell::OnceCell::new(),
            bus,
        })
    }

    /// The namespace.
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// The bus (for what the client does not wrap).
    pub fn bus(&self) -> &Bus {
        &self.bus
    }

    /// The newest status, `None` if none is there yet.
    pub fn latest_status(&self) -> Result<Option<Status>> {
        let s = self.status.latest()?;
        if let Some(s) = s {
            self.seen.set(Some((s, Instant::now())));
        }
        Ok(s)
    }

    /// Waits up to `timeout` for a status that satisfies `ok`.
    pub fn wait_status(
        &self,
        timeout: Duration,
        mut ok: impl FnMut(&Status) -> bool,
    ) -> Result<Option<Status>> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(s) = self.latest_status()?
                && ok(&s)
            {
                return Ok(Some(s));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The arbiter's status; [`Error::NotRunning`] if no arbiter reports within 2 s.
    /// A client that asks again within 50 ms, with no newer status pending, gets the same one
    /// (it is still the newest) without waiting for the next.
    pub fn status(&self) -> Result<Status> {
        if let Some(s) = self.latest_status()? {
            return Ok(s);
        }
        if let Some((s, at)) = self.seen.get()
            && at.elapsed() < FRESH
        {
            return Ok(s);
        }
        self.wait_status(QUERY_WAIT, |_| true)?
            .ok_or_else(|| self.not_running())
    }

    /// The error for a namespace where no arbiter runs.
    pub fn not_running(&self) -> Error {
        Error::NotRunning(format!(
            "no arbiter is running in namespace `{}`",
            self.namespace
        ))
    }

    /// The report of the namespace's launcher, if one runs.
    /// The client keeps its reader of the report, so only a first call waits (up to 300 ms)
    /// for the launcher to deliver it.
    pub fn launcher(&self) -> Result<Option<SystemInfo>> {
        let deadline = Instant::now() + Duration::from_millis(300);
        let info = loop {
            if let Some(i) = self.system.latest()? {
                self.system_seen.set(Some(i));
                break Some(i);
            }
            if let Some(i) = self.system_seen.get() {
                break Some(i);
            }
            if Instant::now() >= deadline {
                break None;
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        Ok(info.filter(|i| {
            skillfield_bus::process::ProcessId {
                pid: i.launcher_pid,
                start: i.launcher_start,
            }
            .alive()
        }))
    }

    /// The whole picture as `status --json` prints it: arbiter, simulator, command, skills,
    /// launcher, and the robot's base frame (from the launcher's system file).
    pub fn view(&self) -> Result<StatusView> {
        let st = self.status()?;
        let info = self.launcher()?;
        let mut v = StatusView::new(&self.namespace, &st, info.as_ref());
        v.base_frame = info
            .and_then(|i| i.system_file())
            .and_then(|f| skillfield_system::System::load(&f).ok())
            .map(|s| s.base_frame());
        Ok(v)
    }

    /// The running skills' descriptions (their task fields).
    pub fn skill_infos(&self) -> Result<Vec<SkillInfo>> {
        let mut v = Vec::new();
        for s in self.bus.list_skills()? {
            if let Some(i) = self.bus.skill_info(&s)? {
                v.push(i);
            }
        }
        Ok(v)
    }

    /// The arbiter's task table; [`Error::NotRunning`] without an arbiter.
    pub fn tasks(&self) -> Result<TaskTable> {
        let deadline = Instant::now() + Duration::from_millis(500);
        loop {
            if let Some(t) = self.tasks.latest()? {
                self.table.set(Some(t));
                return Ok(t);
            }
            if let Some(t) = self.table.get() {
                return Ok(t);
            }
            if Instant::now() >= deadline {
                return Err(self.not_running());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The fields that have a task, in the table's order.
    pub fn task_fields(&self) -> Result<Vec<String>> {
        let t = self.tasks()?;
        Ok(t.tasks[..t.count as usize]
            .iter()
            .map(|t| name_str(&t.field))
            .collect())
    }

    /// Sets a task after checking it against the running skills' fields ([`check_task`]);
    /// returns the arbiter's first table that holds it.
    pub fn set_task(&self, target: &Target) -> Result<TaskTable> {
        check_task(&self.skill_infos()?, &target.field, &target.values)?;
        self.send_task(&target.field, Some((&target.values, target.relation)))
    }

    /// Clears the task on `field`; [`Error::Invalid`] if none is set there.
    pub fn clear_task(&self, field: &str) -> Result<TaskTable> {
        if field.trim().is_empty() {
            return Err(Error::Invalid("the field name is empty".into()));
        }
        let set = self.task_fields()?;
        if !set.iter().any(|f| f == field) {
            return Err(Error::Invalid(format!(
                "no task is set on field `{}` (tasks set: {})",
                skillfield_population::shorten(field, 60),
                list_or(&set, "none")
            )));
        }
        self.send_task(field, None)
    }

    /// Sends a task request (`None` clears the field's task) without checking it, and waits
    /// until the arbiter's table holds it; returns that table (its `seq` and `origin` say
    /// which table first holds the request). Sent again every 100 ms until acknowledged, for
    /// up to 10 s: connections are made lazily, and an arbiter that got it may die before it
    /// applied it (applying a request twice changes nothing).
    pub fn send_task(&self, field: &str, values: Option<(&[f64], Relation)>) -> Result<TaskTable> {
        let t = task_request(field, values)?;
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut last_sent: Option<Instant> = None;
        while Instant::now() < deadline {
            let due = last_sent.is_none_or(|t| t.elapsed() >= Duration::from_millis(100))
                || self.task_out.subscribers() == 0;
            if due && self.task_out.send(t)? > 0 {
                last_sent = Some(Instant::now());
            }
            while let Some(tab) = self.tasks.next()? {
                self.table.set(Some(tab));
                if tab.last_request == t.request {
                    return Ok(tab);
                }
            }
            // Woken as soon as the arbiter publishes a table (at most 5 ms, for the resend).
            match self
                .tasks_wake
                .get_or_init(|| self.bus.waker::<TaskTable>().ok())
            {
                Some(l) => {
                    skillfield_bus::wait_event(l, Duration::from_millis(5));
                }
                None => std::thread::sleep(Duration::from_millis(5)),
            }
        }
        Err(Error::NotRunning(format!(
            "no arbiter acknowledged the task on `{field}` (is the system running in namespace `{}`?)",
            self.namespace
        )))
    }
}

/// A task request with a request number unique to this process.
fn task_request(field: &str, values: Option<(&[f64], Relation)>) -> Result<Task> {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    let request = (u64::from(std::process::id()) << 32)
        | COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let mut t = Task {
        field: name(field)
            .ok_or_else(|| Error::Invalid(format!("field name `{field}` is too long")))?,
        request,
        ..Task::default()
    };
    match values {
        Some((v, relation)) => {
            if v.len() > MAX_TASK_DIMS {
                return Err(Error::Invalid(format!(
                    "task `{field}`: at most {MAX_TASK_DIMS} values"
                )));
            }
            t.len = v.len() as u32;
            t.values[..v.len()].copy_from_slice(v);
            t.relation = relation.into();
        }
        None => t.clear = true.into(),
    }
    Ok(t)
}

/// `items` joined with ", ", or `empty` when there are none.
pub(crate) fn list_or(items: &[String], empty: &str) -> String {
    if items.is_empty() {
        empty.to_string()
    } else {
        items.join(", ")
    }
}

/// The skills in a status, by name.
pub fn status_skills(s: &Status) -> Vec<(String, &SkillStatus)> {
    s.skills[..s.skill_count as usize]
        .iter()
        .map(|k| (name_str(&k.name), k))
        .collect()
}

/// Checks a task target against the running skills' fields (`infos`, from
/// [`Client::skill_infos`]): a field some skill serves, as many values as it has dimensions,
/// each finite and within the field's range.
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
        return Err(Error::Invalid(format!(
            "no running skill has a task field `{field}` (they have: {})",
            list_or(&have, "none running")
        )));
    };
    if values.len() != f.ndim as usize {
        return Err(Error::Invalid(format!(
            "task `{field}`: {} values for a {}-D field",
            values.len(),
            f.ndim
        )));
    }
    for (k, v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(Error::Invalid(format!(
                "task `{field}`: value {k} ({v}) is not finite"
            )));
        }
        if *v < f.lo[k] || *v > f.hi[k] {
            return Err(Error::Invalid(format!(
                "task `{field}`: value {k} ({v}) is outside the field's range [{}, {}]",
                f.lo[k], f.hi[k]
            )));
        }
    }
    Ok(())
}
