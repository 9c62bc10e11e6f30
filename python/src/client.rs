//! `skillfield.Client`'s Rust side: one [`skillfield_client::Client`].

use crate::errors::{self, Kind};
use pyo3::prelude::*;
use skillfield_bus::view::StatusView;
use skillfield_client::{Client, ReachOptions, Reacher, SkillStart, Supervisor};
use skillfield_skill::{Relation, Target};
use std::path::PathBuf;
use std::time::Duration;

/// A relation as Python spells it: `"="` or `">="`.
pub(crate) fn relation(s: &str) -> PyResult<Relation> {
    match s {
        "=" | "==" => Ok(Relation::Equal),
        ">=" => Ok(Relation::AtLeast),
        other => Err(errors::invalid(format!(
            "relation `{}`: \"=\" (the field at these values) or \">=\" (at or above them)",
            skillfield_population::shorten(other, 60)
        ))),
    }
}

/// Seconds as a duration; a bad number is refused naming `what`.
pub(crate) fn seconds(what: &str, s: f64) -> PyResult<Duration> {
    if s == f64::INFINITY {
        return Ok(Duration::MAX);
    }
    Duration::try_from_secs_f64(s)
        .ok()
        .filter(|d| !d.is_zero())
        .ok_or_else(|| errors::invalid(format!("{what} must be a number of seconds > 0, not {s}")))
}

/// A connection to the system running in a namespace (`skillfield.Client` wraps it).
#[pyclass(unsendable, module = "skillfield._native")]
pub struct NativeClient {
    client: Client,
}

#[pymethods]
impl NativeClient {
    /// Connects to namespace `namespace` (no system needs to run yet).
    #[new]
    fn new(namespace: &str) -> PyResult<Self> {
        let client = Client::open_as(namespace, "python").map_err(errors::client)?;
        Ok(Self { client })
    }

    /// The namespace.
    #[getter]
    fn namespace(&self) -> String {
        self.client.namespace().to_string()
    }

    /// What `skillfield status --json` prints, as JSON text.
    fn status_json(&self) -> PyResult<String> {
        let v = self.client.view().map_err(errors::client)?;
        serde_json::to_string(&v).map_err(|e| errors::any(Kind::Other, e))
    }

    /// The `skills` of `skillfield skill list --json`, as JSON text.
    fn skills_json(&self) -> PyResult<String> {
        let st = self.client.status().map_err(errors::client)?;
        let v = StatusView::new(self.client.namespace(), &st, None);
        serde_json::to_string(&v.skills).map_err(|e| errors::any(Kind::Other, e))
    }

    /// The fields that have a task now.
    fn task_fields(&self) -> PyResult<Vec<String>> {
        self.client.task_fields().map_err(errors::client)
    }

    /// Sets a task after checking it against the running skills' task fields.
    fn set_task(&self, field: &str, values: Vec<f64>, relation: &str) -> PyResult<()> {
        let target = Target {
            field: field.to_string(),
            values,
            relation: self::relation(relation)?,
        };
        self.client
            .set_task(&target)
            .map(|_| ())
            .map_err(errors::client)
    }

    /// Clears the task on `field`.
    fn clear_task(&self, field: &str) -> PyResult<()> {
        self.client
            .clear_task(field)
            .map(|_| ())
            .map_err(errors::client)
    }

    /// Starts a skill file and waits until the arbiter has taken it in (through the launcher
    /// where one runs); returns what `skill start` reports, as JSON text.
    #[pyo3(signature = (path, name, priority, tasks, climb, climb_slope, restart, timeout))]
    #[allow(clippy::too_many_arguments)] // the options of `skill start`, one by one
    fn start_skill(
        &self,
        path: PathBuf,
        name: Option<String>,
        priority: f32,
        tasks: Vec<String>,
        climb: bool,
        climb_slope: &str,
        restart: Option<&str>,
        timeout: f64,
    ) -> PyResult<String> {
        let tasks = tasks
            .iter()
            .map(|t| Target::parse(t).map_err(|e| errors::invalid(format!("task {t}: {e}"))))
            .collect::<PyResult<Vec<_>>>()?;
        let start = SkillStart {
            file: path,
            name,
            priority,
            tasks,
            climb,
            climb_slope: climb_slope
                .parse()
                .map_err(|e| errors::invalid(format!("climb_slope: {e}")))?,
            // Not offered to Python yet: a skill started from Python answers on its field.
            within_higher: false,
            restart: restart
                .map(str::parse)
                .transpose()
                .map_err(|e| errors::invalid(format!("restart: {e}")))?,
            timeout: seconds("timeout", timeout)?,
        };
        let s = self.client.start_skill(&start).map_err(errors::client)?;
        let doc = serde_json::json!({
            "name": s.name,
            "pid": s.pid,
            "log": s.log.display().to_string(),
            "supervisor": match s.supervisor {
                Supervisor::Launcher(pid) => serde_json::json!({"launcher": pid}),
                Supervisor::Nobody => serde_json::Value::Null,
            },
            "restart": s.restart.as_str(),
            "state": s.state,
        });
        Ok(doc.to_string())
    }

    /// Stops a running skill and waits until it is gone.
    fn stop_skill(&self, name: &str) -> PyResult<()> {
        self.client.stop_skill(name).map_err(errors::client)
    }

    /// The running skills' names as the bus lists them.
    fn skill_names(&self) -> PyResult<Vec<String>> {
        self.client.bus().list_skills().map_err(errors::bus)
    }

    /// The system file of the namespace's launcher, if one runs.
    fn system_file(&self) -> PyResult<Option<String>> {
        let info = self.client.launcher().map_err(errors::client)?;
        Ok(info
            .and_then(|i| i.system_file())
            .map(|p| p.display().to_string()))
    }

    /// Sets the hand task `target` (and the 1-D `tasks` first), follows the system until the
    /// target ends and returns its result row (`reach`'s CSV columns), as JSON text.
    #[pyo3(signature = (target, tasks, joints, timeout, tolerance, settle, settle_window))]
    #[allow(clippy::too_many_arguments)] // the options of `reach`, one by one
    fn reach(
        &self,
        py: Python<'_>,
        target: Vec<f64>,
        tasks: Vec<(String, f64)>,
        joints: Option<Vec<String>>,
        timeout: f64,
        tolerance: f64,
        settle: f64,
        settle_window: f64,
    ) -> PyResult<String> {
        let target: [f64; 3] = target.as_slice().try_into().map_err(|_| {
            errors::invalid(format!(
                "target: 3 values (x, y, z in metres), not {}",
                target.len()
            ))
        })?;
        let infos = self.client.skill_infos().map_err(errors::client)?;
        skillfield_client::check_task(&infos, "hand", &target).map_err(errors::client)?;
        for (f, v) in &tasks {
            skillfield_client::check_task(&infos, f, &[*v]).map_err(errors::client)?;
        }
        let joints = match joints {
            Some(j) => j,
            None => self.joint_names()?,
        };
        let options = ReachOptions {
            timeout: seconds("timeout", timeout)?,
            tolerance,
            settle,
            settle_window: seconds("settle_window", settle_window)?,
        };
        let mut reacher = Reacher::new(&self.client, joints, options).map_err(errors::client)?;
        // Ctrl-C in the interpreter ends the wait (checked every 10 ms).
        let mut between = || -> skillfield_client::Result<()> {
            py.check_signals()
                .map_err(|e| skillfield_client::Error::Failed(format!("interrupted: {e}")))
        };
        let row = reacher
            .pursue(target, &tasks, &mut between)
            .map_err(errors::client)?;
        serde_json::to_string(&row).map_err(|e| errors::any(Kind::Other, e))
    }
}

impl NativeClient {
    /// The motor field's joints from the launcher's system file.
    fn joint_names(&self) -> PyResult<Vec<String>> {
        let Some(file) = self.system_file()? else {
            return Err(errors::invalid(format!(
                "no launcher runs in namespace `{}` to name the joints: give joints=[...] (the motor field's columns)",
                self.client.namespace()
            )));
        };
        let sys = skillfield_system::System::load(std::path::Path::new(&file))
            .map_err(|e| errors::any(Kind::Invalid, e))?;
        Ok(sys.motor.dims().iter().map(|d| d.name.clone()).collect())
    }
}
