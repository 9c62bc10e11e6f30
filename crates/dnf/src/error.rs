//! Typed errors of the crate.

/// Everything that can go wrong when building or driving a [`crate::Dnf`] or superposing
/// responses with [`crate::superpose`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DnfError {
    /// The grid shape has no dimensions.
    #[error("the field shape is empty: a field needs at least one dimension")]
    EmptyShape,
    /// One dimension of the grid shape has length zero.
    #[error("dimension {dim} of the field shape has length 0")]
    ZeroLengthDimension {
        /// Index of the offending dimension.
        dim: usize,
    },
    /// The product of the grid dimensions does not fit in `usize`.
    #[error("the field shape {shape:?} has more units than fit in usize")]
    ShapeTooLarge {
        /// The requested shape.
        shape: Vec<usize>,
    },
    /// An input, state or output slice does not have one value per unit.
    #[error("slice length mismatch: expected {expected} values (one per unit), got {got}")]
    LengthMismatch {
        /// Number of units of the field.
        expected: usize,
        /// Length of the slice that was passed.
        got: usize,
    },
    /// A parameter is out of its valid range (or NaN).
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Name of the field of the parameter struct.
        name: &'static str,
        /// The rejected value.
        value: f32,
        /// What the valid range is.
        reason: &'static str,
    },
    /// A priority passed to [`crate::superpose`] is negative, NaN or infinite.
    #[error("priority {index} is {value}: priorities must be finite and >= 0")]
    InvalidPriority {
        /// Index of the response in the list.
        index: usize,
        /// The rejected priority.
        value: f32,
    },
    /// A response passed to [`crate::superpose`] does not match the output length.
    #[error("response {index} has {got} values, but the output has {expected}")]
    ResponseLength {
        /// Index of the response in the list.
        index: usize,
        /// Length of the output slice.
        expected: usize,
        /// Length of the response.
        got: usize,
    },
    /// The support floor of a [`crate::SparseDnf`] is negative or not finite.
    #[error("the support floor {0} must be finite and >= 0")]
    Floor(f32),
    /// The edge floor of a [`crate::SparseDnf`] is not in `[0, 1)`.
    #[error(
        "the edge floor {0} must be finite, >= 0 and < 1 (a share of the kernel's centre weight)"
    )]
    EdgeFloor(f32),
    /// A sparse input unit is outside the grid, out of ascending order, negative or not
    /// finite.
    #[error(
        "sparse input unit {index} = {value}: units must ascend inside the grid, with finite values >= 0"
    )]
    SparseInput {
        /// The unit's flat index.
        index: u32,
        /// Its value.
        value: f32,
    },
}
