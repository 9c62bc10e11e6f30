//! Training from numpy or a CSV file, skill files and queries: `skillfield.Network`.

use crate::errors::{self, Kind};
use numpy::{PyArray1, PyReadonlyArray2};
use numpy::{PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use skillfield_skill::{Dataset, Relation, Skill, SkillSpec};
use std::path::PathBuf;

/// A trained skill: its sigma-pi network over population-coded fields, and where it came
/// from.
#[pyclass(frozen, module = "skillfield._native")]
pub struct Network {
    skill: Skill,
}

/// Trains `spec` (read from `spec_path`) on `data`.
fn train_on(spec_path: &std::path::Path, data: &Dataset) -> PyResult<Network> {
    let (spec, text) = SkillSpec::load(spec_path).map_err(|e| errors::any(Kind::Invalid, e))?;
    let (skill, _) = skillfield_skill::train(
        &spec,
        &text,
        &spec_path.display().to_string(),
        data,
        &|_, _| {},
    )
    .map_err(|e| errors::any(Kind::Invalid, e))?;
    Ok(Network { skill })
}

/// Trains the skill of spec `spec_path` on the rows of `values` (one column per name of
/// `columns`); `source` names the data in errors and in the skill's provenance.
#[pyfunction]
pub fn train_array(
    py: Python<'_>,
    spec_path: PathBuf,
    columns: Vec<String>,
    values: PyReadonlyArray2<'_, f64>,
    source: String,
) -> PyResult<Network> {
    let (rows, cols) = (values.shape()[0], values.shape()[1]);
    if cols != columns.len() {
        return Err(errors::invalid(format!(
            "{source}: {cols} columns of values for {} column names ({})",
            columns.len(),
            columns.join(",")
        )));
    }
    for (k, c) in columns.iter().enumerate() {
        if c.trim().is_empty() {
            return Err(errors::invalid(format!("{source}: column {k} has no name")));
        }
        if columns[..k].contains(c) {
            return Err(errors::invalid(format!(
                "{source}: column `{c}` appears twice"
            )));
        }
    }
    let a = values.as_array();
    let mut data = Dataset::new(columns.clone(), source.clone());
    let mut row = vec![0.0; cols];
    for i in 0..rows {
        for (k, v) in row.iter_mut().enumerate() {
            *v = a[[i, k]];
            if !v.is_finite() {
                return Err(errors::invalid(format!(
                    "{source}: row {i}, column `{}`: {v} is not a finite number",
                    columns[k]
                )));
            }
        }
        data.push_row(&row);
    }
    py.detach(|| train_on(&spec_path, &data))
}

/// Trains the skill of spec `spec_path` on the CSV file `data_path` (as `skillfield train`).
#[pyfunction]
pub fn train_csv(py: Python<'_>, spec_path: PathBuf, data_path: PathBuf) -> PyResult<Network> {
    py.detach(|| {
        let data = Dataset::read_csv(&data_path).map_err(|e| errors::any(Kind::Invalid, e))?;
        train_on(&spec_path, &data)
    })
}

#[pymethods]
impl Network {
    /// Loads a skill file (written by `skillfield train` or [`Network::save`]).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let skill = py
            .detach(|| skillfield_skill::file::load(&path))
            .map_err(|e| errors::any(Kind::Invalid, e))?;
        Ok(Network { skill })
    }

    /// Writes the skill file `path` (atomically: a temporary file, then a rename); returns
    /// its bytes. The CLI and the services load it.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<u64> {
        py.detach(|| skillfield_skill::file::save(&self.skill, &path))
            .map_err(|e| errors::any(Kind::Other, e))
    }

    /// The skill's name (from its spec).
    #[getter]
    fn name(&self) -> String {
        self.skill.meta.name.clone()
    }

    /// The motor field's name.
    #[getter]
    fn motor(&self) -> String {
        self.skill.meta.motor.clone()
    }

    /// Training samples.
    #[getter]
    fn samples(&self) -> u64 {
        self.skill.meta.samples
    }

    /// The content hash of the data it was trained on (columns and values).
    #[getter]
    fn data_hash(&self) -> u64 {
        self.skill.meta.data_hash
    }

    /// Where the data came from.
    #[getter]
    fn data_source(&self) -> String {
        self.skill.meta.data_source.clone()
    }

    /// The fields, in order: dicts with `name`, `columns`, `shape`, `ranges`, `sigma`,
    /// `cutoff`, `hash` (the field spec's stable hash).
    #[getter]
    fn fields<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.skill
            .net
            .fields()
            .iter()
            .map(|f| {
                let d = PyDict::new(py);
                d.set_item("name", f.name())?;
                let cols: Vec<&str> = f.dims().iter().map(|d| d.name.as_str()).collect();
                d.set_item("columns", cols)?;
                d.set_item("shape", f.shape())?;
                let r: Vec<(f64, f64)> = f.dims().iter().map(|d| (d.lo, d.hi)).collect();
                d.set_item("ranges", r)?;
                d.set_item("sigma", f.sigma())?;
                d.set_item("cutoff", f.cutoff())?;
                d.set_item("hash", f.stable_hash())?;
                Ok(d)
            })
            .collect()
    }

    /// Non-zero weights (0 for a network kept as its samples, `storage = "samples"`).
    #[getter]
    fn nnz(&self) -> usize {
        self.skill.net.weights().map_or(0, |n| n.stats().nnz)
    }

    /// How the network is kept: `"weights"` or `"samples"`.
    #[getter]
    fn storage(&self) -> &'static str {
        match self.skill.net.storage() {
            skillfield_skill::Storage::Weights => "weights",
            skillfield_skill::Storage::Samples => "samples",
        }
    }

    /// The weights as compressed sparse rows: `(shape, indptr, indices, values)`.
    #[allow(clippy::type_complexity)] // the CSR triple as numpy takes it
    fn weights<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(
        (usize, usize),
        Bound<'py, PyArray1<u64>>,
        Bound<'py, PyArray1<u32>>,
        Bound<'py, PyArray1<f32>>,
    )> {
        let Some(net) = self.skill.net.weights() else {
            return Err(errors::invalid(format!(
                "`{}` keeps its samples (storage = \"samples\"), not weights",
                self.skill.meta.name
            )));
        };
        let w = net.weights();
        // `to_proper`: offsets from 0 (a sliced matrix may start elsewhere).
        let indptr: Vec<u64> = w.indptr().to_proper().iter().map(|&p| p as u64).collect();
        Ok((
            w.shape(),
            PyArray1::from_vec(py, indptr),
            PyArray1::from_slice(py, w.indices()),
            PyArray1::from_slice(py, w.data()),
        ))
    }

    /// Eq. 11: encodes each given field's value and retrieves field `want`; the activation as
    /// an array in `want`'s shape. `at_least` fields are given as at or above their values.
    #[pyo3(signature = (given, want, at_least=None))]
    fn query<'py>(
        &self,
        py: Python<'py>,
        given: std::collections::BTreeMap<String, Vec<f64>>,
        want: &str,
        at_least: Option<std::collections::BTreeMap<String, Vec<f64>>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let at_least = at_least.unwrap_or_default();
        let mut g: Vec<(&str, &[f64], Relation)> = Vec::new();
        for (n, v) in &given {
            g.push((n.as_str(), v.as_slice(), Relation::Equal));
        }
        for (n, v) in &at_least {
            if given.contains_key(n) {
                return Err(errors::invalid(format!(
                    "field `{n}` is given twice (in given and in at_least)"
                )));
            }
            g.push((n.as_str(), v.as_slice(), Relation::AtLeast));
        }
        if g.iter().any(|(n, _, _)| *n == want) {
            return Err(errors::invalid(format!(
                "want `{want}`: that field is also given"
            )));
        }
        let (_, field) = self
            .skill
            .field(want)
            .map_err(|e| errors::any(Kind::Invalid, e))?;
        let shape = field.shape();
        let act = py
            .detach(|| self.skill.query_targets(&g, want))
            .map_err(|e| errors::any(Kind::Invalid, e))?;
        PyArray1::from_vec(py, act)
            .reshape(shape)
            .map(Bound::into_any)
    }

    fn __repr__(&self) -> String {
        let names: Vec<&str> = self.skill.net.fields().iter().map(|f| f.name()).collect();
        format!(
            "Network(name={:?}, fields={:?}, samples={}, nnz={})",
            self.skill.meta.name,
            names,
            self.skill.meta.samples,
            self.nnz()
        )
    }
}
