//! A Python skill on the skill service's loop: [`run_skill`] hands a `PySkill` to
//! `skillfield_skill_service::serve`, the loop every Rust skill runs, so the arbiter sees the
//! same announce, info, header (name, motor field hash, priority, sequence numbers), stale
//! limit and stop request. Each tick calls the Python object back with the GIL; its array is
//! read in place (a float32 C-contiguous array is not copied: the encoder reads it into
//! shared memory, as it reads a Rust skill's response).

use crate::errors::{self, Kind};
use numpy::PyUntypedArrayMethods;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArrayDyn};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use skillfield_bus::{
    FieldInfo, MAX_DOF, MAX_FIELDS, MAX_TASK_DIMS, ResponseFlags, ResponseHeader, SkillInfo, State,
    TaskTable, name, now_ns,
};
use skillfield_population::FieldSpec;
use skillfield_skill::Relation;
use skillfield_skill_service::{Field, Responder, Serve, response_header, serve};
use std::path::PathBuf;

/// The motor field every skill of a system shares: its shape, ranges and unit centres
/// (`Skill.motor` in Python).
#[pyclass(frozen, module = "skillfield._native")]
#[derive(Debug, Clone)]
pub struct MotorField {
    spec: FieldSpec,
}

#[pymethods]
impl MotorField {
    /// The field's name (e.g. `joints`).
    #[getter]
    fn name(&self) -> String {
        self.spec.name().to_string()
    }
    /// Its columns: the joints, in order.
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.spec.dims().iter().map(|d| d.name.clone()).collect()
    }
    /// Units along each joint.
    #[getter]
    fn shape(&self) -> Vec<usize> {
        self.spec.shape()
    }
    /// Units in all (the length of a response).
    #[getter]
    fn units(&self) -> usize {
        self.spec.units()
    }
    /// `(lo, hi)` of each joint (rad): the first and the last unit centre.
    #[getter]
    fn ranges(&self) -> Vec<(f64, f64)> {
        self.spec.dims().iter().map(|d| (d.lo, d.hi)).collect()
    }
    /// Tuning width in grid steps.
    #[getter]
    fn sigma(&self) -> f64 {
        self.spec.sigma()
    }
    /// The field spec's stable hash (the arbiter refuses a skill whose hash differs).
    #[getter]
    fn hash(&self) -> u64 {
        self.spec.stable_hash()
    }
    /// The centre of every unit (rad), an `(units, joints)` array in the field's row-major
    /// order: row `k` is the posture unit `k` of a response stands for.
    fn centers<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.spec.ndim();
        let mut v = vec![0.0; self.spec.units() * n];
        for (k, row) in v.chunks_exact_mut(n).enumerate() {
            self.spec.centre_into(k, row);
        }
        let a = numpy::ndarray::Array2::from_shape_vec((self.spec.units(), n), v)
            .map_err(|e| errors::any(Kind::Other, e))?;
        Ok(numpy::IntoPyArray::into_pyarray(a, py))
    }
    /// Postures (rad, `(..., joints)`) in grid coordinates (unit steps from the first unit).
    fn to_grid<'py>(
        &self,
        py: Python<'py>,
        posture: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = posture
            .as_slice()
            .map_err(|e| errors::invalid(e.to_string()))?;
        self.spec
            .check_value(p)
            .map_err(|e| errors::invalid(e.to_string()))?;
        Ok(PyArray1::from_vec(py, self.spec.value_to_grid(p)))
    }
    fn __repr__(&self) -> String {
        format!(
            "MotorField(name={:?}, columns={:?}, shape={:?}, hash={:016x})",
            self.spec.name(),
            self.columns(),
            self.spec.shape(),
            self.spec.stable_hash()
        )
    }
}

/// The motor field of a system file, or (`system` None) of the system the launcher of
/// `namespace` runs.
#[pyfunction]
#[pyo3(signature = (system=None, namespace=None))]
pub fn motor_field(system: Option<PathBuf>, namespace: Option<&str>) -> PyResult<MotorField> {
    let file = match (system, namespace) {
        (Some(s), _) => s,
        (None, Some(ns)) => {
            let bus = skillfield_bus::Bus::open(ns, "python").map_err(errors::bus)?;
            let info = skillfield_launch::launcher_info(&bus);
            drop(bus);
            // Nothing may run there: leave no node counter behind.
            let _ = skillfield_bus::remove_if_unused(ns);
            let info = info.map_err(|e| errors::any(Kind::Other, e))?;
            info.and_then(|i| i.system_file()).ok_or_else(|| {
                errors::raise(
                    Kind::NotRunning,
                    format!("no launcher runs in namespace `{ns}` to tell its motor field: give system=PATH (the system file)"),
                )
            })?
        }
        (None, None) => return Err(errors::invalid("give system=PATH or namespace=NS")),
    };
    let sys = skillfield_system::System::load(&file).map_err(|e| errors::any(Kind::Invalid, e))?;
    Ok(MotorField { spec: sys.motor })
}

/// A local model from Python: the jacobian (task units per radian) and the error.
type Model<'py> = (PyReadonlyArray2<'py, f64>, PyReadonlyArray1<'py, f64>);
/// What `_sf_tick` answers with a response: the array and the local model, if any.
type Answer<'py> = (PyReadonlyArrayDyn<'py, f32>, Option<Model<'py>>);

/// A Python skill as the loop drives it.
struct PySkill {
    /// The Python `skillfield.Skill` (its `_sf_tick` is called each tick).
    object: Py<PyAny>,
    name: String,
    motor: FieldSpec,
    /// Its task fields: name and `(lo, hi)` per dimension.
    fields: Vec<(String, Vec<(f64, f64)>)>,
    header: ResponseHeader,
    table: Option<TaskTable>,
    targets: Vec<Option<(Vec<f64>, Relation)>>,
    state: Option<State>,
    /// All zeros: the response before the first state.
    zeros: Vec<f32>,
    /// The exception that stopped it (raised again by [`run_skill`]).
    error: Option<PyErr>,
}

impl PySkill {
    /// Takes the targets of its task fields from the newest table; a change counts a new
    /// target set (the arbiter then selects again).
    fn update_targets(&mut self) {
        let Some(table) = self.table.take() else {
            return;
        };
        self.header.tasks_seq = table.seq;
        self.header.tasks_origin = table.origin;
        let new: Vec<Option<(Vec<f64>, Relation)>> = self
            .fields
            .iter()
            .map(|(f, _)| {
                table.task(f).and_then(|t| {
                    t.relation
                        .get()
                        .map(|r| (t.values[..(t.len as usize).min(MAX_TASK_DIMS)].to_vec(), r))
                })
            })
            .collect();
        if new != self.targets {
            self.targets = new;
            self.header.targets_seq += 1;
        }
    }

    /// Calls `_sf_tick` and publishes what it answers.
    fn tick(
        &mut self,
        py: Python<'_>,
        s: &State,
        publish: &mut dyn FnMut(&mut ResponseHeader, Field<'_>) -> anyhow::Result<()>,
    ) -> PyResult<anyhow::Result<()>> {
        let dof = (s.dof as usize).min(MAX_DOF);
        let tasks = PyDict::new(py);
        for ((f, _), t) in self.fields.iter().zip(&self.targets) {
            if let Some((v, r)) = t {
                let rel = match r {
                    Relation::Equal => "=",
                    Relation::AtLeast => ">=",
                };
                tasks.set_item(f, (PyArray1::from_slice(py, v), rel))?;
            }
        }
        let answer = self.object.bind(py).call_method1(
            "_sf_tick",
            (
                PyArray1::from_slice(py, &s.joints[..dof]),
                PyArray1::from_slice(py, &s.hand),
                s.quality,
                s.seq,
                s.moving.get(),
                tasks,
            ),
        )?;
        let h = &mut self.header;
        h.flags = ResponseFlags::new(false, false);
        h.task_error = 0.0;
        h.task_dims = 0;
        h.command_seq = 0;
        h.command_origin = 0;
        h.state_seq = s.seq;
        h.state_origin = s.origin;
        if answer.is_none() {
            h.seq += 1;
            h.sent_ns = now_ns();
            return Ok(publish(h, Field::Dense(&self.zeros)));
        }
        let (response, model): Answer<'_> = answer.extract()?;
        let values = response
            .as_slice()
            .map_err(|e| errors::invalid(format!("respond(): {e}")))?;
        check_response(&self.motor, response.shape(), values)?;
        let mut model_rows = 0;
        if let Some((j, e)) = model {
            model_rows = self.model(j, e)?;
        }
        let h = &mut self.header;
        h.flags = ResponseFlags::new(true, model_rows > 0);
        h.task_dims = model_rows as u32;
        h.seq += 1;
        h.sent_ns = now_ns();
        Ok(publish(h, Field::Dense(values)))
    }

    /// Takes a local model (task units per radian, task units) into the header, in motor grid
    /// coordinates; returns its rows.
    fn model(
        &mut self,
        j: PyReadonlyArray2<'_, f64>,
        e: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<usize> {
        let n = self.motor.ndim();
        let (m, cols) = (j.shape()[0], j.shape()[1]);
        if cols != n || e.len() != m || m == 0 || m > MAX_TASK_DIMS {
            return Err(errors::invalid(format!(
                "local_model(): a jacobian of shape (m, {n}) and an error of length m, 1 <= m <= {MAX_TASK_DIMS}; got {:?} and {}",
                j.shape(),
                e.len()
            )));
        }
        let j = j.as_array();
        let e = e.as_array();
        if j.iter().chain(e.iter()).any(|v| !v.is_finite()) {
            return Err(errors::invalid(
                "local_model(): the jacobian and the error must be finite",
            ));
        }
        let h = &mut self.header;
        let mut err2 = 0.0;
        for k in 0..m {
            h.error[k] = e[k] as f32;
            err2 += e[k] * e[k];
            for (i, d) in self.motor.dims().iter().enumerate() {
                // Per radian to per grid step of the motor field.
                h.jacobian[k][i] = (j[[k, i]] * d.spacing()) as f32;
            }
        }
        h.task_error = err2.sqrt() as f32;
        Ok(m)
    }
}

/// A response must have the motor field's units (flat or in its shape), finite and >= 0.
fn check_response(motor: &FieldSpec, shape: &[usize], values: &[f32]) -> PyResult<()> {
    let flat = shape.len() == 1 && shape[0] == motor.units();
    if !(flat || shape == motor.shape().as_slice()) {
        return Err(errors::invalid(format!(
            "respond() returned an array of shape {shape:?}; the motor field `{}` has {} units: shape ({},) or {:?}",
            motor.name(),
            motor.units(),
            motor.units(),
            motor.shape()
        )));
    }
    if let Some((k, v)) = values
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
    {
        return Err(errors::invalid(format!(
            "respond() returned {v} at unit {k} of the motor field `{}`: activations must be finite and >= 0",
            motor.name()
        )));
    }
    Ok(())
}

impl Responder for PySkill {
    fn name(&self) -> &str {
        &self.name
    }
    fn units(&self) -> usize {
        self.motor.units()
    }
    fn info(&self) -> anyhow::Result<SkillInfo> {
        let mut info = SkillInfo {
            name: name(&self.name).ok_or_else(|| anyhow::anyhow!("skill name too long"))?,
            field_hash: self.header.field_hash,
            pid: std::process::id(),
            ..SkillInfo::default()
        };
        for (k, (f, ranges)) in self.fields.iter().take(MAX_FIELDS).enumerate() {
            let mut fi = FieldInfo {
                name: name(f).unwrap_or_default(),
                ndim: ranges.len().min(MAX_TASK_DIMS) as u32,
                ..FieldInfo::default()
            };
            for (d, (lo, hi)) in ranges.iter().take(MAX_TASK_DIMS).enumerate() {
                fi.lo[d] = *lo;
                fi.hi[d] = *hi;
            }
            info.fields[k] = fi;
            info.field_count = (k + 1) as u32;
        }
        Ok(info)
    }
    fn on_tasks(&mut self, table: TaskTable) {
        self.table = Some(table);
    }
    fn on_state(&mut self, s: State) {
        self.state = Some(s);
    }
    fn on_command(&mut self, _command: Option<(&[f64], u64, u64)>) {}
    fn respond(
        &mut self,
        publish: &mut dyn FnMut(&mut ResponseHeader, Field<'_>) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        self.update_targets();
        let Some(s) = self.state else {
            // No state yet: alive, contributing nothing.
            let h = &mut self.header;
            h.flags = ResponseFlags::new(false, false);
            h.seq += 1;
            h.sent_ns = now_ns();
            return publish(h, Field::Dense(&self.zeros));
        };
        match Python::attach(|py| self.tick(py, &s, publish)) {
            Ok(r) => r,
            Err(e) => {
                self.error = Some(e);
                anyhow::bail!("the Python skill `{}` raised an exception", self.name)
            }
        }
    }
}

/// Runs Python skill `skill` (a `skillfield.Skill`) on the bus of `namespace` until SIGINT,
/// SIGTERM or a stop request; returns the responses it published. The loop runs without the
/// GIL and takes it for each call into Python.
#[pyfunction]
#[pyo3(signature = (skill, namespace, name, priority, motor, task_fields, rate_hz))]
pub fn run_skill(
    py: Python<'_>,
    skill: Py<PyAny>,
    namespace: &str,
    name: &str,
    priority: f32,
    motor: &MotorField,
    task_fields: Vec<(String, Vec<(f64, f64)>)>,
    rate_hz: f64,
) -> PyResult<u64> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(errors::invalid(format!(
            "rate_hz {rate_hz}: responses per second, finite and > 0"
        )));
    }
    if task_fields.len() > MAX_FIELDS {
        return Err(errors::invalid(format!(
            "task_fields: at most {MAX_FIELDS} fields, not {}",
            task_fields.len()
        )));
    }
    for (f, ranges) in &task_fields {
        let bad = ranges.is_empty()
            || ranges.len() > MAX_TASK_DIMS
            || ranges
                .iter()
                .any(|(lo, hi)| !(lo.is_finite() && hi.is_finite() && lo < hi));
        if bad || skillfield_bus::name(f).is_none() {
            return Err(errors::invalid(format!(
                "task_fields[{f:?}]: a name of at most 31 bytes and 1 to {MAX_TASK_DIMS} finite ranges (lo, hi) with lo < hi, not {ranges:?}"
            )));
        }
    }
    let header =
        response_header(name, &motor.spec, priority).map_err(|e| errors::any(Kind::Invalid, e))?;
    let mut node = PySkill {
        object: skill,
        name: name.to_string(),
        motor: motor.spec.clone(),
        targets: vec![None; task_fields.len()],
        fields: task_fields,
        header,
        table: None,
        state: None,
        zeros: vec![0.0; motor.spec.units()],
        error: None,
    };
    let opts = Serve {
        namespace: namespace.to_string(),
        rate: rate_hz,
        launcher: None,
        origin: "a Python skill".into(),
    };
    let r = py.detach(|| serve(&opts, &mut node));
    let _ = skillfield_bus::remove_if_unused(namespace);
    if let Some(e) = node.error.take() {
        return Err(e);
    }
    r.map_err(|e| errors::any(Kind::Other, e))
}
