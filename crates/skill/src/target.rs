//! Task targets: what a task asks of a skill's field.
//!
//! A target is written `FIELD=v1,v2,...` (the field at these values: a hand position, a joint
//! angle) or `FIELD>=v1,v2,...` (at least these values in every dimension: a posture quality of
//! at least 0.4). The CLI (`task set`, `query`), the skill service's `--task` and the system
//! files all use this one parser.

use std::fmt;

pub use skillfield_population::Relation;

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
    pub fn parse(text: &str) -> Result<Self, String> {
        // Messages show at most 60 characters of the text.
        let shown = skillfield_population::shorten(text, 60);
        let s = shown.as_str();
        let (name, values) = text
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
                let x = v.parse::<f64>().map_err(|_| {
                    format!(
                        "`{s}`: `{}` is not a number",
                        skillfield_population::shorten(v, 24)
                    )
                })?;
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
}
