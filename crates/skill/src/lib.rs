//! Skills: a trained sigma-pi network plus what it was trained from.
//!
//! - [`SkillSpec`]: the TOML spec of a skill (fields, dataset columns, units, sigma, cut-off,
//!   the motor field).
//! - [`Dataset`]: numeric CSV tables (babbling output).
//! - [`train`]: one-shot training of a skill from a spec and a dataset (Eq. 6, 20).
//! - [`mod@file`]: skill files, the one module that encodes skills (bincode, with magic number,
//!   format version and checksum, written atomically).
//! - [`refine`]: the local refinement step of a motor command (Eq. 15-18).
//! - [`Target`]: task targets (`FIELD=v` or `FIELD>=v`) and how they are encoded.
//!
//! Skills learn from samples only: nothing here knows the robot's kinematics.

pub mod atomic;
pub mod dataset;
mod error;
pub mod file;
pub mod refine;
pub mod spec;
pub mod target;

pub use dataset::Dataset;
pub use error::{DataError, FileError, SkillError, SpecError};
pub use spec::{FieldDecl, SkillSpec, Storage};
pub use target::{Relation, Target};

use serde::{Deserialize, Serialize};
/// FNV-1a, re-exported for cache keys and ids (defined with the field-spec hash).
pub use skillfield_population::{FNV_OFFSET, fnv1a};
use skillfield_population::{FieldSpec, SparseActivation};
use skillfield_sigmapi::{
    Given, Layout, NetError, NetworkOptions, SampleNet, SigmaPi, TrainReport, check_within,
};
use std::time::Instant;

/// Where a skill came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkillMeta {
    /// Skill name (from the spec).
    pub name: String,
    /// What it does (from the spec).
    pub description: String,
    /// The motor field's name.
    pub motor: String,
    /// Dataset columns of each field, in field order.
    pub columns: Vec<Vec<String>>,
    /// The spec file's text, as trained.
    pub spec_toml: String,
    /// Training samples used.
    pub samples: u64,
    /// The dataset trained on (its path as given).
    pub data_source: String,
    /// [`Dataset::content_hash`] of that dataset.
    pub data_hash: u64,
    /// Training time in seconds.
    pub train_seconds: f64,
}

/// The floor above which a skill kept as its samples answers ([`Skill::respond`]): the DNF
/// input's full plateau (Eq. 19's default ramp reaches 1 at 0.3), so every unit it leaves out
/// would have added less than a full plateau.
pub const RESPONSE_FLOOR: f32 = 0.3;

/// A trained skill.
#[derive(Debug, Clone)]
pub struct Skill {
    /// Provenance.
    pub meta: SkillMeta,
    /// The network.
    pub net: Network,
}

/// A skill's network as it is kept ([`Storage`]).
#[derive(Debug, Clone)]
pub enum Network {
    /// The trained weights.
    Weights(SigmaPi),
    /// The babbled samples (a two-field network).
    Samples(SampleNet),
}

impl Network {
    /// The fields, in order.
    pub fn fields(&self) -> &[FieldSpec] {
        match self {
            Self::Weights(n) => n.fields(),
            Self::Samples(n) => n.fields(),
        }
    }

    /// Index of field `name`.
    pub fn field_index(&self, name: &str) -> Option<usize> {
        self.fields().iter().position(|f| f.name() == name)
    }

    /// How it is kept.
    pub fn storage(&self) -> Storage {
        match self {
            Self::Weights(_) => Storage::Weights,
            Self::Samples(_) => Storage::Samples,
        }
    }

    /// The trained weights, where it keeps them.
    pub fn weights(&self) -> Option<&SigmaPi> {
        match self {
            Self::Weights(n) => Some(n),
            Self::Samples(_) => None,
        }
    }

    /// The samples, where it keeps them.
    pub fn sample_store(&self) -> Option<&SampleNet> {
        match self {
            Self::Weights(_) => None,
            Self::Samples(n) => Some(n),
        }
    }

    /// Bytes of what it keeps (weights with their indices, or samples with theirs).
    pub fn bytes(&self) -> usize {
        match self {
            Self::Weights(n) => n.stats().total_bytes(),
            Self::Samples(n) => n.bytes(),
        }
    }

    /// Eq. 11: the activation of field `want` given others (every unit, dense).
    ///
    /// # Errors
    /// As [`SigmaPi::query`] and [`SampleNet::query`].
    pub fn query(&self, given: &[(usize, Given<'_>)], want: usize) -> Result<Vec<f32>, NetError> {
        match self {
            Self::Weights(n) => n.query(given, want),
            Self::Samples(n) => n.query(given, want),
        }
    }
}

/// Trains a skill from `spec` (whose text is `spec_text`, read from `spec_file`) on `data`.
/// `progress(rows_done, rows)` is called from the training threads as rows of the weight
/// matrix are learned.
pub fn train(
    spec: &SkillSpec,
    spec_text: &str,
    spec_file: &str,
    data: &Dataset,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(Skill, TrainReport), SkillError> {
    let fields = spec.field_specs(data, spec_file)?;
    // Dataset column of every value of a sample, in field order.
    let mut cols = Vec::new();
    for f in &spec.fields {
        for c in &f.columns {
            cols.push(data.require_column(c)?);
        }
    }
    let net_err = |source| SkillError::Net {
        skill: spec.name.clone(),
        source,
    };
    let start = Instant::now();
    let total = data.rows();
    // One flat buffer and a slice per sample: at 10^7 samples a Vec each would add 24 bytes
    // and an allocation per sample.
    let mut flat = Vec::with_capacity(total * cols.len());
    for i in 0..total {
        let row = data.row(i);
        flat.extend(cols.iter().map(|&c| row[c]));
    }
    let samples: Vec<&[f64]> = flat.chunks_exact(cols.len().max(1)).collect();
    let (net, report) = match spec.storage {
        Storage::Weights => {
            let options = NetworkOptions {
                row_field: spec.row_field(),
                layout: Layout::RowsOnly,
                threads: 0,
            };
            let mut net = SigmaPi::new(fields, options).map_err(net_err)?;
            let report = net
                .train_with_progress(&samples, progress)
                .map_err(net_err)?;
            (Network::Weights(net), report)
        }
        Storage::Samples => {
            let mut net = SampleNet::new(fields).map_err(net_err)?;
            net.train_with_progress(&samples, progress)
                .map_err(net_err)?;
            // No weights: every sample is kept.
            let report = TrainReport {
                samples: total,
                nnz_before: 0,
                nnz_after: 0,
                updated: total,
            };
            (Network::Samples(net), report)
        }
    };
    let meta = SkillMeta {
        name: spec.name.clone(),
        description: spec.description.clone(),
        motor: spec.motor.clone(),
        columns: spec.fields.iter().map(|f| f.columns.clone()).collect(),
        spec_toml: spec_text.to_string(),
        samples: total as u64,
        data_source: data.source().to_string(),
        data_hash: data.content_hash(),
        train_seconds: start.elapsed().as_secs_f64(),
    };
    Ok((Skill { meta, net }, report))
}

impl Skill {
    /// Field `name`: its index and spec, or an error listing the fields.
    pub fn field(&self, name: &str) -> Result<(usize, &FieldSpec), SkillError> {
        self.net
            .field_index(name)
            .map(|k| (k, &self.net.fields()[k]))
            .ok_or_else(|| SkillError::NoSuchField {
                skill: self.meta.name.clone(),
                field: name.to_string(),
                have: self
                    .net
                    .fields()
                    .iter()
                    .map(|f| f.name().to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// The motor field's spec.
    pub fn motor(&self) -> &FieldSpec {
        let k = self
            .net
            .field_index(&self.meta.motor)
            .expect("checked when the skill was built or loaded");
        &self.net.fields()[k]
    }

    /// Eq. 11 by field names: encodes each given value on its field and retrieves field
    /// `want` (one activation per unit).
    pub fn query(&self, given: &[(&str, &[f64])], want: &str) -> Result<Vec<f32>, SkillError> {
        let given: Vec<(&str, &[f64], Relation)> = given
            .iter()
            .map(|(n, v)| (*n, *v, Relation::Equal))
            .collect();
        self.query_targets(&given, want)
    }

    /// The response of the skill to its targets on field `want` (Eq. 11) as its non-zero
    /// units: every unit for a skill kept as weights, the units at or above
    /// [`RESPONSE_FLOOR`] for one kept as its samples (whose motor field may hold 10^7 units;
    /// the answer is exact there, `SampleNet::query_above`).
    pub fn respond(
        &self,
        given: &[(&str, &[f64], Relation)],
        want: &str,
    ) -> Result<SparseActivation, SkillError> {
        self.respond_on(given, want, None)
    }

    /// [`Skill::respond`] on the units `within` of field `want` only (ascending): the full
    /// response's units there, as exactly (for a skill kept as its samples only the samples
    /// near those units are visited, `SampleNet::query_above_within`). A lower-priority
    /// skill answers so on a higher-priority skill's units, the only ones where its term of
    /// Eq. 19 can decide the selection under strict priorities.
    pub fn respond_within(
        &self,
        given: &[(&str, &[f64], Relation)],
        want: &str,
        within: &[u32],
    ) -> Result<SparseActivation, SkillError> {
        self.respond_on(given, want, Some(within))
    }

    fn respond_on(
        &self,
        given: &[(&str, &[f64], Relation)],
        want: &str,
        within: Option<&[u32]>,
    ) -> Result<SparseActivation, SkillError> {
        let net_error = |source| SkillError::Net {
            skill: self.meta.name.clone(),
            source,
        };
        match &self.net {
            Network::Weights(_) => {
                let all = SparseActivation::from_dense(&self.query_targets(given, want)?, 0.0);
                let Some(within) = within else {
                    return Ok(all);
                };
                check_within(self.field(want)?.1, within).map_err(net_error)?;
                let kept = all.iter().filter(|(i, _)| within.binary_search(i).is_ok());
                Ok(SparseActivation::from_ascending(kept).expect("a subset of ascending units"))
            }
            Network::Samples(net) => {
                let acts = self.encode_targets(given)?;
                let (w, _) = self.field(want)?;
                let g: Vec<(usize, Given<'_>)> =
                    acts.iter().map(|(k, a)| (*k, Given::from(a))).collect();
                match within {
                    None => net.query_above(&g, w, RESPONSE_FLOOR),
                    Some(within) => net.query_above_within(&g, w, RESPONSE_FLOOR, within),
                }
                .map_err(net_error)
            }
        }
    }

    fn encode_targets(
        &self,
        given: &[(&str, &[f64], Relation)],
    ) -> Result<Vec<(usize, SparseActivation)>, SkillError> {
        let mut acts = Vec::with_capacity(given.len());
        for (name, value, relation) in given {
            let (k, f) = self.field(name)?;
            let a = match relation {
                Relation::Equal => f.encode(value),
                Relation::AtLeast => f.encode_at_least(value),
            }
            .map_err(|source| SkillError::Encode {
                skill: self.meta.name.clone(),
                source,
            })?;
            acts.push((k, a));
        }
        Ok(acts)
    }

    /// [`Skill::query`] with a [`Relation`] per given field: an [`Relation::AtLeast`] target
    /// is encoded as the union of every value at or above it.
    pub fn query_targets(
        &self,
        given: &[(&str, &[f64], Relation)],
        want: &str,
    ) -> Result<Vec<f32>, SkillError> {
        let acts = self.encode_targets(given)?;
        let (w, _) = self.field(want)?;
        let g: Vec<(usize, Given<'_>)> = acts.iter().map(|(k, a)| (*k, Given::from(a))).collect();
        self.net.query(&g, w).map_err(|source| SkillError::Net {
            skill: self.meta.name.clone(),
            source,
        })
    }
}
