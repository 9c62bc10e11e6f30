//! Task targets: what a task asks of a skill's field.
//!
//! A target is written `FIELD=v1,v2,...` (the field at these values: a hand position, a joint
//! angle) or `FIELD>=v1,v2,...` (at least these values in every dimension: a posture quality of
//! at least 0.4). The CLI (`task set`, `query`), the skill service's `--task` and the system
//! files all use this one parser.

use std::fmt;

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
    /// The wire code (the bus's task messages carry it as a `u32`).
    #[must_use]
    pub fn code(self) -> u32 {
        match self {
            Self::Equal => 0,
            Self::AtLeast => 1,
        }
    }

    /// The relation of a wire code, `None` for an unknown one.
    #[must_use]
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(Self::Equal),
            1 => Some(Self::AtLeast),
            _ => None,
        }
    }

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

/// A target on one field.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    /// The field's name.
    pub field: String,
    /// One value per dimension of the field (finite).
    pub values: Vec<f64>,
    /// How the values constrain the field.
    pub relation: Relation,
}

impl Target {
    /// The target as one entry of [`crate::Skill::query_targets`]'s `given`.
    #[must_use]
    pub fn as_given(&self) -> (&str, &[f64], Relation) {
        (self.field.as_str(), self.values.as_slice(), self.relation)
    }

    /// Parses `FIELD=v1,v2,...` or `FIELD>=v1,v2,...`; the message names the text and what
    /// is wrong with it.
    ///
    /// # Errors
    /// A missing operator, an empty field name, a value that is not a finite number.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (name, values) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}`: expected FIELD=v1,v2,... or FIELD>=v1,v2,..."))?;
        let (name, relation) = match name.strip_suffix('>') {
            Some(n) => (n, Relation::AtLeast),
            None => (name, Relation::Equal),
        };
        let name = name.trim();
        if name.is_empty() {
            return Err(format!("`{s}`: the field name is empty"));
        }
        let values = values
            .split(',')
            .map(|v| {
                let v = v.trim();
                let x = v
                    .parse::<f64>()
                    .map_err(|_| format!("`{s}`: `{v}` is not a number"))?;
                if x.is_finite() {
                    Ok(x)
                } else {
                    Err(format!("`{s}`: {x} is not finite"))
                }
            })
            .collect::<Result<_, _>>()?;
        Ok(Self {
            field: name.to_string(),
            values,
            relation,
        })
    }
}

impl fmt::Display for Target {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}{}", self.field, self.relation.symbol())?;
        for (k, v) in self.values.iter().enumerate() {
            if k > 0 {
                f.write_str(",")?;
            }
            write!(f, "{v}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_both_relations_and_prints_them_back() {
        let t = Target::parse("hand=0.1, -0.2,0.3").unwrap();
        assert_eq!(t.field, "hand");
        assert_eq!(t.values, vec![0.1, -0.2, 0.3]);
        assert_eq!(t.relation, Relation::Equal);
        assert_eq!(Target::parse(&t.to_string()).unwrap(), t);
        let q = Target::parse("quality>=0.4").unwrap();
        assert_eq!(
            (q.field.as_str(), q.relation),
            ("quality", Relation::AtLeast)
        );
        assert_eq!(q.to_string(), "quality>=0.4");
        for code in [0, 1] {
            assert_eq!(Relation::from_code(code).unwrap().code(), code);
        }
        assert_eq!(Relation::from_code(2), None);
    }

    #[test]
    fn bad_targets_say_what_is_wrong() {
        for (s, says) in [
            ("hand", "expected FIELD=v1"),
            ("=1", "field name is empty"),
            (">=1", "field name is empty"),
            ("hand=1,x", "`x` is not a number"),
            ("hand=1,inf", "not finite"),
            ("hand=", "`` is not a number"),
        ] {
            let e = Target::parse(s).unwrap_err();
            assert!(e.contains(says), "{s}: {e}");
        }
    }

    #[test]
    fn at_least_steers_only_where_the_target_is_not_met() {
        let r = Relation::AtLeast;
        assert_eq!(r.steer_to(&[0.4, 0.4], &[0.2, 0.7]), vec![0.4, 0.7]);
        assert_eq!(Relation::Equal.steer_to(&[0.4], &[0.7]), vec![0.4]);
    }
}
