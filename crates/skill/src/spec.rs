//! Skill specs (`config/skills/*.toml`): which dataset columns a skill's fields read, their
//! ranges, unit counts, sigma and cut-off, and which field is the motor field.
//!
//! ```toml
//! name = "icub_kinematics"
//! motor = "joints"          # the field the skill's response lives on
//! index = "hand"            # optional: the field whose units are the weight rows (the field
//!                           # the hot query constrains); default: the first non-motor field
//! storage = "weights"       # optional: "samples" keeps the babbled samples instead (2 fields;
//!                           # for arms whose weights would not fit, 6 and 7 joints)
//! [[field]]
//! name = "joints"
//! columns = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"]
//! units = [10, 10, 10, 10]
//! sigma = 0.65              # grid steps
//! cutoff = 0.01
//! range = [[-1.667, 0.087], [0.0, 2.806], [-0.646, 1.745], [0.096, 1.850]]  # optional
//! [[field]]
//! name = "hand"
//! columns = ["x", "y", "z"]
//! units = [42, 36, 41]
//! sigma = 0.65
//! cutoff = 0.01             # no range: taken from the data (min and max of each column)
//! ```

use crate::dataset::Dataset;
use crate::error::{SkillError, SpecError};
use serde::{Deserialize, Serialize};
use skillfield_population::{Dim, FieldSpec};
use std::path::Path;

/// One field of a skill spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldDecl {
    /// Field name; tasks and targets refer to fields by name.
    pub name: String,
    /// Dataset columns, one per dimension.
    pub columns: Vec<String>,
    /// Units per dimension.
    pub units: Vec<usize>,
    /// Gaussian width in grid steps.
    pub sigma: f64,
    /// Activation cut-off.
    pub cutoff: f64,
    /// `[lo, hi]` per dimension; absent: the range of each column in the data.
    pub range: Option<Vec<[f64; 2]>>,
}

/// How a skill keeps its network (the spec's `storage`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Storage {
    /// The trained weights (Eq. 20): every query in every direction, memory growing with
    /// the fields' sizes (about 550 weights per motor unit on a 5-joint arm).
    #[default]
    Weights,
    /// The babbled samples (`SampleNet`): memory growing with the samples (4 bytes per value),
    /// the responses answered above a floor and the local models fitted to the samples. For
    /// two-field skills whose weights would not fit (6 and 7 joints learned).
    Samples,
}

/// A skill spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkillSpec {
    /// Skill name.
    pub name: String,
    /// What the skill does, for people.
    #[serde(default)]
    pub description: String,
    /// The motor field: the one the skill's response lives on.
    pub motor: String,
    /// The row field of the weight matrix; default: the first field that is not the motor.
    pub index: Option<String>,
    /// How the trained network is kept (default [`Storage::Weights`]).
    #[serde(default)]
    pub storage: Storage,
    /// The fields, in order.
    #[serde(rename = "field")]
    pub fields: Vec<FieldDecl>,
}

impl SkillSpec {
    /// Reads and checks a spec file.
    pub fn load(path: &Path) -> Result<(Self, String), SpecError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SpecError::Read {
            file: file.clone(),
            source,
        })?;
        let spec = Self::from_toml_str(&text, &file)?;
        Ok((spec, text))
    }

    /// Parses and checks a spec; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, SpecError> {
        let spec: Self = toml::from_str(text).map_err(|e| SpecError::Parse {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        spec.check(file)?;
        Ok(spec)
    }

    fn check(&self, file: &str) -> Result<(), SpecError> {
        let bad = |what: String| {
            Err(SpecError::Invalid {
                file: file.to_string(),
                what,
            })
        };
        if self.name.trim().is_empty() {
            return bad("`name` is empty".into());
        }
        if self.fields.len() < 2 {
            return bad(format!(
                "a skill connects at least 2 fields; {} given",
                self.fields.len()
            ));
        }
        for (k, f) in self.fields.iter().enumerate() {
            if self.fields[..k].iter().any(|g| g.name == f.name) {
                return bad(format!("two fields are named `{}`", f.name));
            }
            if f.columns.is_empty() {
                return bad(format!("field `{}`: no columns", f.name));
            }
            if f.columns.len() != f.units.len() {
                return bad(format!(
                    "field `{}`: {} columns but {} unit counts",
                    f.name,
                    f.columns.len(),
                    f.units.len()
                ));
            }
            if let Some(r) = &f.range
                && r.len() != f.columns.len()
            {
                return bad(format!(
                    "field `{}`: {} columns but {} ranges",
                    f.name,
                    f.columns.len(),
                    r.len()
                ));
            }
        }
        if self.storage == Storage::Samples && self.fields.len() != 2 {
            return bad(format!(
                "`storage = \"samples\"` needs exactly 2 fields; {} given",
                self.fields.len()
            ));
        }
        if self.field_index(&self.motor).is_none() {
            return bad(format!(
                "motor field `{}` is not one of the fields ({})",
                self.motor,
                self.field_names().join(", ")
            ));
        }
        if let Some(i) = &self.index
            && self.field_index(i).is_none()
        {
            return bad(format!(
                "index field `{i}` is not one of the fields ({})",
                self.field_names().join(", ")
            ));
        }
        Ok(())
    }

    /// Field names, in order.
    pub fn field_names(&self) -> Vec<&str> {
        self.fields.iter().map(|f| f.name.as_str()).collect()
    }

    /// Index of field `name`.
    pub fn field_index(&self, name: &str) -> Option<usize> {
        self.fields.iter().position(|f| f.name == name)
    }

    /// Index of the row field of the weight matrix.
    pub fn row_field(&self) -> usize {
        match &self.index {
            Some(i) => self.field_index(i).unwrap_or(0),
            None => self
                .fields
                .iter()
                .position(|f| f.name != self.motor)
                .unwrap_or(0),
        }
    }

    /// The population field specs, with ranges taken from `data` where the spec gives none.
    /// `spec_file` names the spec in errors.
    pub fn field_specs(
        &self,
        data: &Dataset,
        spec_file: &str,
    ) -> Result<Vec<FieldSpec>, SkillError> {
        self.fields
            .iter()
            .map(|f| {
                let mut dims = Vec::with_capacity(f.columns.len());
                for (k, (col, &units)) in f.columns.iter().zip(&f.units).enumerate() {
                    let ci = data
                        .column_index(col)
                        .ok_or_else(|| SkillError::SpecVsData {
                            spec: spec_file.to_string(),
                            field: f.name.clone(),
                            what: format!(
                                "column `{col}` is not in {} (its columns are {})",
                                data.source(),
                                data.columns().join(",")
                            ),
                        })?;
                    let (lo, hi) = match &f.range {
                        Some(r) => (r[k][0], r[k][1]),
                        None => {
                            let (lo, hi) =
                                data.column_range(ci)
                                    .ok_or_else(|| SkillError::SpecVsData {
                                        spec: spec_file.to_string(),
                                        field: f.name.clone(),
                                        what: format!(
                                            "no range given and {} has no rows to take it from",
                                            data.source()
                                        ),
                                    })?;
                            if lo >= hi {
                                return Err(SkillError::SpecVsData {
                                    spec: spec_file.to_string(),
                                    field: f.name.clone(),
                                    what: format!(
                                        "column `{col}` is constant ({lo}) in {}: give a range",
                                        data.source()
                                    ),
                                });
                            }
                            (lo, hi)
                        }
                    };
                    dims.push(Dim::new(col.clone(), lo, hi, units));
                }
                FieldSpec::new(f.name.clone(), dims, f.sigma, f.cutoff).map_err(|source| {
                    SkillError::Field {
                        spec: spec_file.to_string(),
                        source,
                    }
                })
            })
            .collect()
    }
}
