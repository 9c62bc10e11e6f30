use thiserror::Error;

/// A field spec that cannot describe a field.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SpecError {
    /// The field has no name.
    #[error("field spec: the field name is empty")]
    EmptyName,
    /// The field has no dimensions.
    #[error("field `{field}`: no dimensions given")]
    NoDimensions {
        /// Field name.
        field: String,
    },
    /// A dimension has fewer than two units, so no grid spacing exists.
    #[error("field `{field}`, dimension `{dim}`: {units} units; at least 2 are needed")]
    TooFewUnits {
        /// Field name.
        field: String,
        /// Dimension name.
        dim: String,
        /// The unit count given.
        units: usize,
    },
    /// A range that is empty, inverted, infinite or NaN.
    #[error("field `{field}`, dimension `{dim}`: range [{lo}, {hi}] must be finite with lo < hi")]
    BadRange {
        /// Field name.
        field: String,
        /// Dimension name.
        dim: String,
        /// Lower end given.
        lo: f64,
        /// Upper end given.
        hi: f64,
    },
    /// Sigma must be finite and positive.
    #[error("field `{field}`: sigma {sigma} must be finite and > 0 (grid steps)")]
    BadSigma {
        /// Field name.
        field: String,
        /// The sigma given.
        sigma: f64,
    },
    /// The cut-off must lie in (0, 1).
    #[error("field `{field}`: cutoff {cutoff} must lie in (0, 1)")]
    BadCutoff {
        /// Field name.
        field: String,
        /// The cut-off given.
        cutoff: f64,
    },
    /// More units than a 32-bit unit index can address.
    #[error("field `{field}`: more than 2^32 - 1 units")]
    TooManyUnits {
        /// Field name.
        field: String,
    },
}

/// A value that cannot be encoded on a field.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// The value has the wrong number of components.
    #[error("field `{field}`: value has {got} components, the field has {expected} dimensions")]
    WrongDimension {
        /// Field name.
        field: String,
        /// Dimensions of the field.
        expected: usize,
        /// Components given.
        got: usize,
    },
    /// A component is NaN or infinite.
    #[error("field `{field}`, dimension `{dim}`: value {value} is not finite")]
    NotFinite {
        /// Field name.
        field: String,
        /// Dimension name.
        dim: String,
        /// The value given.
        value: f64,
    },
}
