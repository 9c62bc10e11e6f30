//! Superposition of skill responses into the field input (Eq. 19).

use crate::DnfError;

/// The plateau nonlinearity `sigma` of Eq. 19: turns a graded network response into a plateau
/// of uniform activation, `sigma(u) = clamp((u - threshold) / width, 0, 1)`.
///
/// Responses at or below `threshold` give 0, responses at or above `threshold + width` give 1,
/// linear in between (a steep, saturating ramp).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plateau {
    /// Response level below which a unit is not on the manifold (finite, >= 0).
    pub threshold: f32,
    /// Width of the ramp from 0 to the full plateau (finite, > 0). Small values make the
    /// plateau flatter (closer to a step).
    pub width: f32,
}

impl Default for Plateau {
    /// `threshold` 0.2, `width` 0.1: responses >= 0.3 form a full plateau. Sigma-pi responses
    /// on a solution manifold are typically well above 0.3 of their maximum 1, while the
    /// Gaussian tails that leak next to the manifold are below 0.2.
    fn default() -> Self {
        Self {
            threshold: 0.2,
            width: 0.1,
        }
    }
}

impl Plateau {
    /// Evaluates `sigma(u)`.
    #[must_use]
    pub fn apply(&self, u: f32) -> f32 {
        ((u - self.threshold) / self.width).clamp(0.0, 1.0)
    }

    /// Checks the fields.
    ///
    /// # Errors
    /// [`DnfError::InvalidParameter`] if `threshold` is negative or not finite, or `width` is
    /// not finite and > 0.
    pub fn validate(&self) -> Result<(), DnfError> {
        if !(self.threshold.is_finite() && self.threshold >= 0.0) {
            return Err(DnfError::InvalidParameter {
                name: "threshold",
                value: self.threshold,
                reason: "must be finite and >= 0",
            });
        }
        if !(self.width.is_finite() && self.width > 0.0) {
            return Err(DnfError::InvalidParameter {
                name: "width",
                value: self.width,
                reason: "must be finite and > 0",
            });
        }
        Ok(())
    }
}

/// How a set of priorities combines tasks (Sec. III-C).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Regime {
    /// Every priority exceeds the sum of all lower ones (`a_1 > a_2 + a_3 + ...`,
    /// `a_2 > a_3 + ...`, after sorting). A unit on a higher-priority manifold always has a
    /// higher input than any unit that is not, whatever lower-priority manifolds intersect
    /// there: the tasks are strictly ordered, lower tasks are only pursued in the null space of
    /// the higher ones, and the highest plateau is the intersection of the top tasks.
    Strict,
    /// Some priority does not exceed the sum of the lower ones: an intersection of several
    /// lower-priority manifolds can get a higher input than a higher-priority manifold alone
    /// and outvote it (the tasks are traded off by weight).
    Weighted,
}

/// Classifies priorities into a [`Regime`]. Zero priorities are ignored (they contribute
/// nothing); fewer than two non-zero priorities is [`Regime::Strict`].
///
/// # Errors
/// [`DnfError::InvalidPriority`] for a negative, NaN or infinite priority.
pub fn regime(priorities: &[f32]) -> Result<Regime, DnfError> {
    check_priorities(priorities.iter().copied())?;
    Ok(classify(priorities.len(), |i| priorities[i]))
}

/// The priorities `a_k'` of Eq. 19 after normalisation: unchanged if they sum to <= 1,
/// otherwise divided by their sum (so the sum is bounded by 1, as the paper requires).
///
/// # Errors
/// [`DnfError::InvalidPriority`] for a negative, NaN or infinite priority.
pub fn normalized_priorities(priorities: &[f32]) -> Result<Vec<f32>, DnfError> {
    check_priorities(priorities.iter().copied())?;
    let scale = priority_scale(priorities.iter().copied());
    Ok(priorities.iter().map(|&a| a * scale).collect())
}

fn check_priorities(priorities: impl Iterator<Item = f32>) -> Result<(), DnfError> {
    for (index, value) in priorities.enumerate() {
        if !(value.is_finite() && value >= 0.0) {
            return Err(DnfError::InvalidPriority { index, value });
        }
    }
    Ok(())
}

fn priority_scale(priorities: impl Iterator<Item = f32>) -> f32 {
    let sum: f64 = priorities.map(f64::from).sum();
    if sum > 1.0 {
        #[allow(clippy::cast_possible_truncation)]
        let s = (1.0 / sum) as f32;
        s
    } else {
        1.0
    }
}

/// Superposes skill responses into the input of the field (Eq. 19):
/// `out_i = sum_k a_k' * sigma(u_k,i)`, with `sigma` the [`Plateau`] nonlinearity and `a_k'`
/// the priorities normalised as in [`normalized_priorities`] (so `out_i` is in `[0, 1]`).
///
/// Each element of `responses` is `(a_k, u_k)`: the priority of skill `k` and its response on
/// the motor field, one value per unit. Units on several manifolds get the sum of their
/// priorities, so intersections form the highest plateau. Returns the [`Regime`] of the
/// priorities. With no responses `out` is all zero (then the field falls to rest).
///
/// # Errors
/// [`DnfError::InvalidPriority`] for a negative, NaN or infinite priority,
/// [`DnfError::ResponseLength`] if a response is not as long as `out`, or the error of
/// [`Plateau::validate`]. On error `out` is left unchanged.
pub fn superpose(
    responses: &[(f32, &[f32])],
    plateau: &Plateau,
    out: &mut [f32],
) -> Result<Regime, DnfError> {
    plateau.validate()?;
    check_priorities(responses.iter().map(|r| r.0))?;
    for (index, (_, resp)) in responses.iter().enumerate() {
        if resp.len() != out.len() {
            return Err(DnfError::ResponseLength {
                index,
                expected: out.len(),
                got: resp.len(),
            });
        }
    }
    let scale = priority_scale(responses.iter().map(|r| r.0));
    out.fill(0.0);
    let (thr, inv_w) = (plateau.threshold, 1.0 / plateau.width);
    for &(a, resp) in responses {
        let a = a * scale;
        if a == 0.0 {
            continue;
        }
        for (o, &u) in out.iter_mut().zip(resp) {
            *o += a * ((u - thr) * inv_w).clamp(0.0, 1.0);
        }
    }
    Ok(classify(responses.len(), |i| responses[i].0))
}

/// The regime of `n` priorities `priority(0..n)` (already checked), without allocating.
fn classify(n: usize, priority: impl Fn(usize) -> f32) -> Regime {
    // For every non-zero priority, the sum of all strictly-lower-ranked priorities must be
    // smaller. Ranking ties: two equal non-zero priorities make the regime weighted.
    for i in 0..n {
        let a = priority(i);
        if a <= 0.0 {
            continue;
        }
        let mut lower = 0.0f64;
        for j in 0..n {
            let b = priority(j);
            if j != i && b > 0.0 && (b < a || (b == a && j > i)) {
                lower += f64::from(b);
            }
        }
        if lower > 0.0 && f64::from(a) <= lower {
            return Regime::Weighted;
        }
    }
    Regime::Strict
}

/// [`superpose`] of sparse responses: each `u_k` given as its units above zero, `(flat
/// index, value)` in ascending index order (what a skill sends), and `out` the units of the
/// superposition above zero, ascending. Each unit's terms are summed in the order of the
/// responses, as [`superpose`] sums them, so every value equals the dense superposition's bit
/// for bit (a unit absent from a response adds the dense field's `+ 0.0`).
///
/// # Errors
/// As [`superpose`] for the priorities and the plateau; on error `out` is left unchanged.
pub fn superpose_units<T>(
    responses: &[(f32, &[T])],
    plateau: &Plateau,
    out: &mut Vec<(u32, f32)>,
) -> Result<Regime, DnfError>
where
    T: Copy,
    (u32, f32): From<T>,
{
    plateau.validate()?;
    check_priorities(responses.iter().map(|r| r.0))?;
    let scale = priority_scale(responses.iter().map(|r| r.0));
    let (thr, inv_w) = (plateau.threshold, 1.0 / plateau.width);
    out.clear();
    let mut merged: Vec<(u32, f32)> = Vec::new();
    for &(a, resp) in responses {
        let a = a * scale;
        if a == 0.0 {
            continue;
        }
        // Merge this response's plateau into the sum so far (both ascending).
        merged.clear();
        let mut sum = out.iter().copied().peekable();
        for &t in resp {
            let (i, u) = <(u32, f32)>::from(t);
            while let Some(&(j, v)) = sum.peek()
                && j < i
            {
                merged.push((j, v));
                sum.next();
            }
            let term = a * ((u - thr) * inv_w).clamp(0.0, 1.0);
            match sum.peek() {
                Some(&(j, v)) if j == i => {
                    merged.push((i, v + term));
                    sum.next();
                }
                _ if term > 0.0 => merged.push((i, term)),
                _ => {}
            }
        }
        merged.extend(sum);
        std::mem::swap(out, &mut merged);
    }
    Ok(classify(responses.len(), |i| responses[i].0))
}

/// Tilts the input units `input` (`(flat index, value)`, values above zero) of a field of
/// `shape` toward the grid point `centre`: each value gains `share` times the largest value,
/// times `1 - d / D`, with `d` the unit's distance to `centre` in grid steps and `D` the
/// field's diagonal. Units with no input get none (the support is unchanged). Not one of the
/// paper's equations: the weakest preference of an arbiter, below every skill, that of
/// equally good solutions the nearest to the observed posture is selected (see
/// `skillfield_system::ArbiterSection::prefer_near`). `share` 0 leaves the input as it is.
pub fn tilt_toward(input: &mut [(u32, f32)], shape: &[usize], centre: &[f64], share: f32) {
    if share <= 0.0 || shape.len() != centre.len() {
        return;
    }
    let top = input.iter().fold(0.0f32, |m, &(_, v)| m.max(v));
    #[allow(clippy::cast_precision_loss)]
    let diagonal = shape
        .iter()
        .map(|&n| ((n - 1) * (n - 1)) as f64)
        .sum::<f64>()
        .sqrt()
        .max(1.0);
    for (i, v) in input.iter_mut() {
        let mut rem = *i as usize;
        let mut d2 = 0.0f64;
        for (&n, &c) in shape.iter().zip(centre).rev() {
            #[allow(clippy::cast_precision_loss)]
            let x = (rem % n) as f64;
            rem /= n;
            d2 += (x - c) * (x - c);
        }
        #[allow(clippy::cast_possible_truncation)]
        let near = (1.0 - d2.sqrt() / diagonal).max(0.0) as f32;
        *v += share * top * near;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat plateau over a 3-D grid tilted toward one of its corners: the units keep their
    /// set, the unit at the centre gains the whole share of the top, the farthest the least,
    /// and the order follows the distance; share 0 changes nothing.
    #[test]
    fn tilt_toward_favours_the_nearest_unit_of_a_plateau() {
        let shape = [4usize, 5, 6];
        let flat: Vec<(u32, f32)> = (0..120u32)
            .filter(|i| i % 3 != 0)
            .map(|i| (i, 0.7))
            .collect();
        let mut same = flat.clone();
        tilt_toward(&mut same, &shape, &[1.0, 2.0, 3.0], 0.0);
        assert_eq!(same, flat);
        let mut t = flat.clone();
        // The centre is unit (1, 2, 4) = 1 * 30 + 2 * 6 + 4 = 46.
        tilt_toward(&mut t, &shape, &[1.0, 2.0, 4.0], 0.1);
        assert_eq!(
            t.iter().map(|u| u.0).collect::<Vec<_>>(),
            flat.iter().map(|u| u.0).collect::<Vec<_>>()
        );
        let at = |i: u32| t.iter().find(|u| u.0 == i).unwrap().1;
        assert!((at(46) - (0.7 + 0.07)).abs() < 1e-6);
        let best = t
            .iter()
            .fold((0, 0.0f32), |b, &(i, v)| if v > b.1 { (i, v) } else { b });
        assert_eq!(best.0, 46);
        // Farther along one axis, lower.
        assert!(at(46) > at(47) && at(47) > at(43 + 6));
        assert!(t.iter().all(|&(_, v)| (0.7..=0.77 + 1e-6).contains(&v)));
    }
}
