//! How a target value constrains a field: at the value, or at or above it.

/// How a target constrains its field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Relation {
    /// The field at the given value (Eq. 1-2: one encoded value).
    #[default]
    Equal,
    /// The field at or above the given value in every dimension: the union of the encodings
    /// of every value in the box `[value, hi]` (see `FieldSpec::encode_at_least`).
    AtLeast,
}

impl Relation {
    /// The operator as written: `=` or `>=`.
    #[must_use]
    pub fn symbol(self) -> &'static str {
        match self {
            Self::Equal => "=",
            Self::AtLeast => ">=",
        }
    }

    /// The value a refinement step steers to from `observed`: the target itself for
    /// [`Relation::Equal`]; for [`Relation::AtLeast`] the observed value raised to the target
    /// where it is below (so a target already met asks for no motion).
    #[must_use]
    pub fn steer_to(self, target: &[f64], observed: &[f64]) -> Vec<f64> {
        match self {
            Self::Equal => target.to_vec(),
            Self::AtLeast => target
                .iter()
                .zip(observed)
                .map(|(t, o)| t.max(*o))
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_least_steers_only_where_the_target_is_not_met() {
        let r = Relation::AtLeast;
        assert_eq!(r.steer_to(&[0.4, 0.4], &[0.2, 0.7]), vec![0.4, 0.7]);
        assert_eq!(Relation::Equal.steer_to(&[0.4], &[0.7]), vec![0.4]);
    }
}
