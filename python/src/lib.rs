//! `skillfield._native`: the Rust half of the Python package `skillfield`.
//!
//! The package's Python modules (`python/skillfield/`) give the API its shape (keyword
//! arguments, dicts, the `Skill` base class, `launch` as a context manager); this module is
//! what they call, a thin layer over the crates the CLI uses:
//!
//! - [`client::NativeClient`]: `skillfield_client::Client` (status, skills, tasks, starting and
//!   stopping skills, reaching a target).
//! - [`skill::run_skill`]: a Python skill on the skill service's own loop
//!   (`skillfield_skill_service::serve`), called back with the GIL for each response.
//! - [`train::Network`]: training (`skillfield_skill::train`), skill files and queries.
//!
//! Errors become the exception classes of `skillfield.errors`, carrying the message the CLI
//! prints.

use pyo3::prelude::*;

pub mod client;
mod errors;
pub mod skill;
pub mod train;

/// The module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<client::NativeClient>()?;
    m.add_class::<skill::MotorField>()?;
    m.add_class::<train::Network>()?;
    m.add_function(wrap_pyfunction!(skill::run_skill, m)?)?;
    m.add_function(wrap_pyfunction!(skill::motor_field, m)?)?;
    m.add_function(wrap_pyfunction!(train::train_array, m)?)?;
    m.add_function(wrap_pyfunction!(train::train_csv, m)?)?;
    m.add_function(wrap_pyfunction!(skillfield_exe, m)?)?;
    m.add_function(wrap_pyfunction!(remove_if_unused, m)?)?;
    m.add("DEFAULT_NAMESPACE", skillfield_bus::DEFAULT_NAMESPACE)?;
    Ok(())
}

/// The `skillfield` binary that runs the system's processes (`$SKILLFIELD_BIN`, else the
/// first on `PATH`), as the launcher finds it.
#[pyfunction]
fn skillfield_exe() -> PyResult<String> {
    skillfield_launch::skillfield_exe()
        .map(|p| p.display().to_string())
        .map_err(|e| errors::raise(errors::Kind::NotRunning, format!("{e:#}")))
}

/// Removes what is left of namespace `namespace` once nothing runs in it (iceoryx2 leaves a
/// node counter behind); returns whether it did.
#[pyfunction]
fn remove_if_unused(namespace: &str) -> PyResult<bool> {
    skillfield_bus::remove_if_unused(namespace).map_err(errors::bus)
}
