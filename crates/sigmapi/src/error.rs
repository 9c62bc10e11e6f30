use skillfield_population::EncodeError;
use thiserror::Error;

/// Errors of building, training and querying a sigma-pi network.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum NetError {
    /// A network needs at least two fields.
    #[error("a sigma-pi network connects at least 2 fields; {got} given")]
    TooFewFields {
        /// Fields given.
        got: usize,
    },
    /// Two fields share a name.
    #[error("two fields are named `{name}`")]
    DuplicateField {
        /// The repeated name.
        name: String,
    },
    /// A field index out of range.
    #[error("field index {index} out of range: the network has {fields} fields")]
    NoSuchField {
        /// The index given.
        index: usize,
        /// Fields of the network.
        fields: usize,
    },
    /// [`crate::Layout::Both`] on a network of more than two fields.
    #[error("a transposed copy needs a 2-field network; this one has {got} fields")]
    TransposeNeedsTwoFields {
        /// Fields of the network.
        got: usize,
    },
    /// The flattened column space exceeds 32-bit indices.
    #[error("the column fields have {columns} units together; at most 2^32 - 1 are supported")]
    TooManyColumns {
        /// Product of the column fields' unit counts.
        columns: u64,
    },
    /// Stored weights of the wrong shape.
    #[error("weight matrix has shape {got:?}; the fields imply {expected:?} (CSR)")]
    WeightShape {
        /// Shape the fields imply.
        expected: (usize, usize),
        /// Shape found.
        got: (usize, usize),
    },
    /// A stored weight outside (0, 1].
    #[error("stored weight {weight} is outside (0, 1]")]
    WeightRange {
        /// The weight found.
        weight: f32,
    },
    /// A training sample of the wrong length.
    #[error("sample {sample}: {got} values, the fields need {expected}")]
    SampleLength {
        /// Sample index (0-based).
        sample: usize,
        /// Values a sample needs.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A training sample that cannot be encoded (NaN, infinite).
    #[error("sample {sample}")]
    Encode {
        /// Sample index (0-based).
        sample: usize,
        /// What is wrong with it.
        source: EncodeError,
    },
    /// A query without any constrained field.
    #[error("a query needs at least one given field")]
    NothingGiven,
    /// A field given twice in one query.
    #[error("field `{field}` is given twice")]
    GivenTwice {
        /// Field name.
        field: String,
    },
    /// The wanted field is also given.
    #[error("field `{field}` is both given and wanted")]
    WantGiven {
        /// Field name.
        field: String,
    },
    /// An activation of the wrong size.
    #[error("field `{field}`: activation has {got} units, the field has {expected}")]
    ActivationLength {
        /// Field name.
        field: String,
        /// Units of the field.
        expected: usize,
        /// Units given.
        got: usize,
    },
    /// A NaN or infinite activation.
    #[error("field `{field}`: activation of unit {unit} is not finite")]
    BadActivation {
        /// Field name.
        field: String,
        /// The unit.
        unit: usize,
    },
    /// A sample store holds exactly two fields.
    #[error("a sample store connects exactly 2 fields; {0} given")]
    Fields(usize),
    /// More samples than a sample store indexes (`u32::MAX`).
    #[error("more than 4294967295 samples")]
    TooManySamples,
    /// A query floor outside `(0, 1]`.
    #[error("a query floor must be in (0, 1], not {0}")]
    Floor(f32),
    /// The units a query is to answer on are not ascending units of the wanted field.
    #[error(
        "field `{field}` ({units} units): the units to answer on must be ascending and below {units}; unit {unit} at position {at} is not"
    )]
    Within {
        /// The wanted field.
        field: String,
        /// Its units.
        units: usize,
        /// The first offending unit.
        unit: u32,
        /// Its position in the list.
        at: usize,
    },
}
