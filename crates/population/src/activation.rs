//! Activations of a field's units: sparse (the encoder's output) or dense (`[f32]`).

/// Read access to an activation over a field's units, dense or sparse.
pub trait Activation {
    /// Calls `f(unit, activation)` for every unit with non-zero activation, in ascending unit
    /// order.
    fn for_each_nonzero(&self, f: impl FnMut(usize, f32));
    /// The activation of unit `i` (0 for units not stored).
    fn get(&self, i: usize) -> f32;
    /// Number of units with non-zero activation.
    fn count_nonzero(&self) -> usize;
}

impl Activation for [f32] {
    fn for_each_nonzero(&self, mut f: impl FnMut(usize, f32)) {
        for (i, &a) in self.iter().enumerate() {
            if a != 0.0 {
                f(i, a);
            }
        }
    }
    fn get(&self, i: usize) -> f32 {
        self.as_ref().get(i).copied().unwrap_or(0.0)
    }
    fn count_nonzero(&self) -> usize {
        self.iter().filter(|a| **a != 0.0).count()
    }
}

impl Activation for Vec<f32> {
    fn for_each_nonzero(&self, f: impl FnMut(usize, f32)) {
        self.as_slice().for_each_nonzero(f)
    }
    fn get(&self, i: usize) -> f32 {
        Activation::get(self.as_slice(), i)
    }
    fn count_nonzero(&self) -> usize {
        self.as_slice().count_nonzero()
    }
}

/// A sparse activation: the units with non-zero activation, in ascending order, and their
/// activations.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SparseActivation {
    indices: Vec<u32>,
    values: Vec<f32>,
}

impl SparseActivation {
    /// The units of `dense` whose activation exceeds `threshold`.
    pub fn from_dense(dense: &[f32], threshold: f32) -> Self {
        let mut out = Self::default();
        for (i, &a) in dense.iter().enumerate() {
            if a > threshold {
                out.push_unchecked(i as u32, a);
            }
        }
        out
    }

    /// The activation of `units` (unit, activation), which must be strictly ascending by
    /// unit; `None` where they are not.
    pub fn from_ascending(units: impl IntoIterator<Item = (u32, f32)>) -> Option<Self> {
        let mut out = Self::default();
        for (i, a) in units {
            if out.indices.last().is_some_and(|&l| l >= i) {
                return None;
            }
            out.push_unchecked(i, a);
        }
        Some(out)
    }

    /// Appends a unit; the caller keeps units ascending and unique.
    pub(crate) fn push_unchecked(&mut self, i: u32, a: f32) {
        debug_assert!(self.indices.last().is_none_or(|&l| l < i));
        self.indices.push(i);
        self.values.push(a);
    }

    /// Removes all units, keeping the buffers.
    pub fn clear(&mut self) {
        self.indices.clear();
        self.values.clear();
    }

    /// Active unit indices, ascending.
    pub fn indices(&self) -> &[u32] {
        &self.indices
    }
    /// Activations, parallel to [`SparseActivation::indices`].
    pub fn values(&self) -> &[f32] {
        &self.values
    }
    /// Number of active units.
    pub fn len(&self) -> usize {
        self.indices.len()
    }
    /// True when no unit is active.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
    /// (unit, activation) pairs, ascending by unit.
    pub fn iter(&self) -> impl Iterator<Item = (u32, f32)> + '_ {
        self.indices
            .iter()
            .copied()
            .zip(self.values.iter().copied())
    }
    /// The largest activation (0 when empty).
    pub fn max(&self) -> f32 {
        self.values.iter().copied().fold(0.0, f32::max)
    }
    /// Scales every activation by `k`.
    pub fn scale(&mut self, k: f32) {
        for v in &mut self.values {
            *v *= k;
        }
    }
    /// The dense form over a field of `units` units.
    pub fn to_dense(&self, units: usize) -> Vec<f32> {
        let mut d = vec![0.0; units];
        for (i, a) in self.iter() {
            if let Some(slot) = d.get_mut(i as usize) {
                *slot = a;
            }
        }
        d
    }
}

impl Activation for SparseActivation {
    fn for_each_nonzero(&self, mut f: impl FnMut(usize, f32)) {
        for (i, a) in self.iter() {
            f(i as usize, a);
        }
    }
    fn get(&self, i: usize) -> f32 {
        match u32::try_from(i) {
            Ok(i) => self
                .indices
                .binary_search(&i)
                .map(|k| self.values[k])
                .unwrap_or(0.0),
            Err(_) => 0.0,
        }
    }
    fn count_nonzero(&self) -> usize {
        self.len()
    }
}
