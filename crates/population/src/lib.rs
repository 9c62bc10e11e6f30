//! Population-coded neural fields.
//!
//! A *field* covers a box domain of dimension `d` with a regular grid of receptive-field units
//! (`t = n_1 x ... x n_d` units). A value `x` activates unit `j` with a Gaussian of its distance
//! to the unit centre `m_j`, measured in grid steps (Eq. 1-2 of Hemion, Joublin and Rohlfing,
//! "Integration of sensorimotor mappings by making use of redundancies"):
//!
//! ```text
//! u_j = exp(-|(x - m_j) / s|^2 / (2 sigma^2))          s = grid spacing per dimension
//! ```
//!
//! Activations below the field's cut-off are zero, which keeps every encoding sparse: a value
//! activates only a few units around it, whatever the size of the field. A manifold (a set of
//! allowed values) is encoded by giving the allowed units activation 1 ([`FieldSpec::encode_mask`]).
//!
//! Units are numbered row-major: dimension 0 varies slowest, the last dimension fastest. Unit
//! centres lie on the grid `lo + k * (hi - lo) / (n - 1)`, `k = 0..n`, so the range end points are
//! unit centres.
//!
//! ```
//! use skillfield_population::{Dim, FieldSpec};
//! let spec = FieldSpec::new("y", vec![Dim::new("y", 0.0, 4.0, 21)], 0.65, 1e-3)?;
//! let act = spec.encode(&[1.0])?;          // sparse: only units near y = 1
//! let back = spec.decode(&act).unwrap();   // exact inverse of the encoding
//! assert!((back[0] - 1.0).abs() < 1e-4);
//! let mean = spec.readout(&act).unwrap();  // Eq. 17, the activation-weighted mean of centres
//! assert!((mean[0] - 1.0).abs() < 0.05);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod activation;
mod error;
mod hash;
mod relation;

pub use activation::{Activation, SparseActivation};
pub use error::{EncodeError, SpecError};
pub use hash::{FNV_OFFSET, fnv1a};
pub use relation::Relation;

/// `text` for an error message: at most `max` characters, a longer text cut with its length in
/// bytes said (`abc... (10005 bytes)`), so that a 10 kB argument is not echoed back in full.
/// (Shared by every crate's messages; this is the lowest crate they all use.)
pub fn shorten(text: &str, max: usize) -> String {
    if text.chars().count() <= max {
        text.to_string()
    } else {
        let head: String = text.chars().take(max).collect();
        format!("{head}... ({} bytes)", text.len())
    }
}

use serde::{Deserialize, Serialize};

/// One dimension of a field: a closed range covered by `units` evenly spaced unit centres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dim {
    /// Name of the dimension (for a dataset-backed field, the column it reads).
    pub name: String,
    /// Lower end of the range; the first unit centre.
    pub lo: f64,
    /// Upper end of the range; the last unit centre.
    pub hi: f64,
    /// Number of units along this dimension (at least 2).
    pub units: usize,
}

impl Dim {
    /// A dimension named `name` over `[lo, hi]` with `units` units. Validated by [`FieldSpec::new`].
    pub fn new(name: impl Into<String>, lo: f64, hi: f64, units: usize) -> Self {
        Self {
            name: name.into(),
            lo,
            hi,
            units,
        }
    }

    /// Distance between neighbouring unit centres.
    pub fn spacing(&self) -> f64 {
        (self.hi - self.lo) / (self.units - 1) as f64
    }
}

/// The serialised form of a [`FieldSpec`]; deserialising validates it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFieldSpec {
    name: String,
    dims: Vec<Dim>,
    sigma: f64,
    cutoff: f64,
}

impl TryFrom<RawFieldSpec> for FieldSpec {
    type Error = SpecError;
    fn try_from(raw: RawFieldSpec) -> Result<Self, SpecError> {
        FieldSpec::new(raw.name, raw.dims, raw.sigma, raw.cutoff)
    }
}

/// A validated field specification: name, per-dimension ranges and unit counts, the tuning
/// width `sigma` (in grid steps) and the activation cut-off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawFieldSpec")]
pub struct FieldSpec {
    name: String,
    dims: Vec<Dim>,
    sigma: f64,
    cutoff: f64,
    #[serde(skip)]
    strides: Vec<usize>,
}

impl FieldSpec {
    /// Validates and builds a field spec.
    ///
    /// `sigma` is the Gaussian width in grid steps (Eq. 2; the paper's `nu` is folded into the
    /// grid spacing). `cutoff` in `(0, 1)`: activations below it are zero.
    pub fn new(
        name: impl Into<String>,
        dims: Vec<Dim>,
        sigma: f64,
        cutoff: f64,
    ) -> Result<Self, SpecError> {
        let name = name.into();
        if name.trim().is_empty() {
            return Err(SpecError::EmptyName);
        }
        if dims.is_empty() {
            return Err(SpecError::NoDimensions { field: name });
        }
        let mut total: usize = 1;
        for d in &dims {
            if d.units < 2 {
                return Err(SpecError::TooFewUnits {
                    field: name,
                    dim: d.name.clone(),
                    units: d.units,
                });
            }
            if !(d.lo.is_finite() && d.hi.is_finite() && d.lo < d.hi) {
                return Err(SpecError::BadRange {
                    field: name,
                    dim: d.name.clone(),
                    lo: d.lo,
                    hi: d.hi,
                });
            }
            total = match total.checked_mul(d.units) {
                Some(t) if t <= u32::MAX as usize => t,
                _ => return Err(SpecError::TooManyUnits { field: name }),
            };
        }
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(SpecError::BadSigma { field: name, sigma });
        }
        if !(cutoff.is_finite() && cutoff > 0.0 && cutoff < 1.0) {
            return Err(SpecError::BadCutoff {
                field: name,
                cutoff,
            });
        }
        let mut strides = vec![1usize; dims.len()];
        for k in (0..dims.len().saturating_sub(1)).rev() {
            strides[k] = strides[k + 1] * dims[k + 1].units;
        }
        Ok(Self {
            name,
            dims,
            sigma,
            cutoff,
            strides,
        })
    }

    /// The field's name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The dimensions, in order.
    pub fn dims(&self) -> &[Dim] {
        &self.dims
    }
    /// Number of dimensions `d`.
    pub fn ndim(&self) -> usize {
        self.dims.len()
    }
    /// Gaussian width in grid steps.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }
    /// Activation cut-off.
    pub fn cutoff(&self) -> f64 {
        self.cutoff
    }
    /// Unit counts per dimension.
    pub fn shape(&self) -> Vec<usize> {
        self.dims.iter().map(|d| d.units).collect()
    }
    /// Total number of units `t`.
    pub fn units(&self) -> usize {
        self.dims.iter().map(|d| d.units).product()
    }
    /// Row-major strides of the flat unit index.
    pub fn strides(&self) -> &[usize] {
        &self.strides
    }

    /// A stable 64-bit hash of the spec (name, dimensions, sigma, cut-off): the same spec gives
    /// the same hash in every process, build and platform. Processes use it to check that they
    /// agree on a field before exchanging activations over it.
    pub fn stable_hash(&self) -> u64 {
        hash::field_hash(self)
    }

    /// Radius, in grid steps, beyond which the Gaussian falls below the cut-off.
    pub fn radius(&self) -> f64 {
        self.radius_above(self.cutoff)
    }

    /// The distance (grid steps) within which an encoding is at least `floor` (or the
    /// cut-off, whichever is higher).
    pub fn radius_above(&self, floor: f64) -> f64 {
        self.sigma * (2.0 * (1.0 / floor.max(self.cutoff)).ln()).sqrt()
    }

    /// The units within `steps` grid steps of value `x` in every dimension (a box in grid
    /// coordinates, clipped to the grid), ascending: e.g. whether a posture lies within one
    /// grid step of an active unit.
    pub fn units_near(&self, x: &[f64], steps: f64) -> Vec<usize> {
        self.units_near_grid(&self.value_to_grid(x), steps)
    }

    /// [`FieldSpec::units_near`] of a point given in grid coordinates (unit indices as
    /// `f64`: a unit's own coordinates give the box around it exactly).
    pub fn units_near_grid(&self, g: &[f64], steps: f64) -> Vec<usize> {
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let axes: Vec<(usize, usize)> = g
            .iter()
            .zip(&self.dims)
            .map(|(&p, d)| {
                let top = (d.units - 1) as f64;
                let (a, b) = ((p - steps).ceil().max(0.0), (p + steps).floor().min(top));
                (a as usize, b as usize)
            })
            .collect();
        let mut out = Vec::new();
        if axes.iter().any(|(a, b)| a > b) {
            return out;
        }
        let mut c: Vec<usize> = axes.iter().map(|a| a.0).collect();
        loop {
            out.push(c.iter().zip(&self.strides).map(|(k, s)| k * s).sum());
            let mut d = c.len();
            loop {
                if d == 0 {
                    return out;
                }
                d -= 1;
                if c[d] < axes[d].1 {
                    c[d] += 1;
                    break;
                }
                c[d] = axes[d].0;
            }
        }
    }

    /// Grid coordinates (unit indices) of flat unit `flat`.
    pub fn unit_coords(&self, flat: usize) -> Vec<usize> {
        let mut rest = flat;
        self.strides
            .iter()
            .map(|&st| {
                let c = rest / st;
                rest %= st;
                c
            })
            .collect()
    }

    /// Flat index of the unit at grid coordinates `coords`, or `None` outside the grid.
    pub fn flat_index(&self, coords: &[usize]) -> Option<usize> {
        if coords.len() != self.ndim() {
            return None;
        }
        let mut flat = 0;
        for ((c, st), d) in coords.iter().zip(&self.strides).zip(&self.dims) {
            if *c >= d.units {
                return None;
            }
            flat += c * st;
        }
        Some(flat)
    }

    /// The centre `m_j` of flat unit `flat`.
    pub fn centre(&self, flat: usize) -> Vec<f64> {
        let mut out = vec![0.0; self.ndim()];
        self.centre_into(flat, &mut out);
        out
    }

    /// Writes the centre of flat unit `flat` into `out` (length `ndim`).
    pub fn centre_into(&self, flat: usize, out: &mut [f64]) {
        let mut rest = flat;
        for ((o, st), d) in out.iter_mut().zip(&self.strides).zip(&self.dims) {
            let c = rest / st;
            rest %= st;
            *o = d.lo + c as f64 * d.spacing();
        }
    }

    /// Converts fractional grid coordinates to a value in the field's domain.
    pub fn grid_to_value(&self, grid: &[f64]) -> Vec<f64> {
        grid.iter()
            .zip(&self.dims)
            .map(|(g, d)| d.lo + g * d.spacing())
            .collect()
    }

    /// Converts a value to fractional grid coordinates.
    pub fn value_to_grid(&self, value: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; value.len().min(self.dims.len())];
        self.value_to_grid_into(value, &mut out);
        out
    }

    /// [`FieldSpec::value_to_grid`] into `out` (as many coordinates as both have), for a loop
    /// over many values.
    pub fn value_to_grid_into(&self, value: &[f64], out: &mut [f64]) {
        for ((o, v), d) in out.iter_mut().zip(value).zip(&self.dims) {
            *o = (v - d.lo) / d.spacing();
        }
    }

    /// Checks that `x` is a value of this field: one finite component per dimension.
    ///
    /// # Errors
    /// [`EncodeError::WrongDimension`] or [`EncodeError::NotFinite`], naming the field (and
    /// the dimension).
    pub fn check_value(&self, x: &[f64]) -> Result<(), EncodeError> {
        if x.len() != self.ndim() {
            return Err(EncodeError::WrongDimension {
                field: self.name.clone(),
                expected: self.ndim(),
                got: x.len(),
            });
        }
        for (v, d) in x.iter().zip(&self.dims) {
            if !v.is_finite() {
                return Err(EncodeError::NotFinite {
                    field: self.name.clone(),
                    dim: d.name.clone(),
                    value: *v,
                });
            }
        }
        Ok(())
    }

    /// Encodes value `x` (Eq. 1-2) as a sparse activation holding only the units at or above
    /// the cut-off. A value outside the domain activates the border units it is near (or none).
    pub fn encode(&self, x: &[f64]) -> Result<SparseActivation, EncodeError> {
        let mut out = SparseActivation::default();
        self.encode_into(x, &mut out)?;
        Ok(out)
    }

    /// [`FieldSpec::encode`] into an existing activation, reusing its buffers.
    pub fn encode_into(&self, x: &[f64], out: &mut SparseActivation) -> Result<(), EncodeError> {
        self.encode_above_into(x, self.cutoff, out)
    }

    /// [`FieldSpec::encode_into`] keeping only the units at or above `floor` (or the cut-off,
    /// whichever is higher): each kept unit's value is the one [`FieldSpec::encode`] gives it,
    /// bit for bit. At 7 dimensions a value activates about 4^7 units above the usual cut-off
    /// and a few dozen above 0.3: what a query that only needs the strong units saves.
    pub fn encode_above_into(
        &self,
        x: &[f64],
        floor: f64,
        out: &mut SparseActivation,
    ) -> Result<(), EncodeError> {
        self.check_value(x)?;
        out.clear();
        let keep = floor.max(self.cutoff);
        let r = self.radius();
        let inv2s2 = 1.0 / (2.0 * self.sigma * self.sigma);
        // Per dimension: the units within the radius and their 1-D Gaussian factors. The field
        // Gaussian is the product of these (Eq. 2 with a diagonal metric). The lists live in a
        // buffer of the thread's: an inverse query encodes 10^4-10^5 samples.
        AXES.with_borrow_mut(|axes| {
            axes.clear();
            for (v, d) in x.iter().zip(&self.dims) {
                let p = (v - d.lo) / d.spacing();
                let lo = (p - r).ceil().max(0.0);
                let hi = (p + r).floor().min((d.units - 1) as f64);
                if lo <= hi {
                    for k in lo as usize..=hi as usize {
                        let g = (-(p - k as f64).powi(2) * inv2s2).exp();
                        if g >= keep {
                            axes.units.push((k, g));
                        }
                    }
                }
                if !axes.end_axis() {
                    return;
                }
            }
            self.push_products(axes, keep, out);
        });
        Ok(())
    }

    /// Encodes a set of values as the unit-wise maximum of their encodings, e.g. samples along a
    /// manifold.
    pub fn encode_union<'a>(
        &self,
        values: impl IntoIterator<Item = &'a [f64]>,
    ) -> Result<SparseActivation, EncodeError> {
        let mut dense = vec![0f32; self.units()];
        let mut one = SparseActivation::default();
        for v in values {
            self.encode_into(v, &mut one)?;
            for (i, a) in one.iter() {
                let slot = &mut dense[i as usize];
                *slot = slot.max(a);
            }
        }
        Ok(SparseActivation::from_dense(&dense, 0.0))
    }

    /// Encodes the one-sided target "at least `x`" (in every dimension): the union of the
    /// encodings (Eq. 1-2) of every value in the box `[x, hi]`. A unit whose centre is in the
    /// box gets 1; any other unit the Gaussian of its distance to the box, cut off as in
    /// [`FieldSpec::encode`]. A posture-quality skill queried with "quality at least 0.4"
    /// activates every posture whose quality is 0.4 or more, not only those near 0.4.
    ///
    /// # Errors
    /// As [`FieldSpec::encode`] for a value of the wrong size or not finite.
    pub fn encode_at_least(&self, x: &[f64]) -> Result<SparseActivation, EncodeError> {
        self.check_value(x)?;
        let inv2s2 = 1.0 / (2.0 * self.sigma * self.sigma);
        // Per dimension: the 1-D factor of every unit at or above the cut-off (the box is a
        // product of intervals, so the distance to it is separable in grid units).
        let mut axes = Axes::default();
        for (v, d) in x.iter().zip(&self.dims) {
            let p = (v - d.lo) / d.spacing();
            axes.units.extend(
                (0..d.units)
                    .map(|k| {
                        let gap = (p - k as f64).max(0.0);
                        (k, (-gap * gap * inv2s2).exp())
                    })
                    .filter(|&(_, g)| g >= self.cutoff),
            );
            axes.end_axis();
        }
        let mut out = SparseActivation::default();
        self.push_products(&axes, self.cutoff, &mut out);
        Ok(out)
    }

    /// Appends to `out` every unit whose product of per-dimension factors (`axes[k]`: the
    /// units of dimension `k` with their factor) is at or above the cut-off. An odometer over
    /// the lists, dimension 0 outermost, so flat indices come out sorted; nothing if a list is
    /// empty.
    /// Pushes every product of one factor per axis that is at least `keep`, in row-major
    /// order. Depth first over the axes: a partial product below `keep` ends its branch (the
    /// factors are at most 1), so at 7 dimensions only the strong units' branches are walked,
    /// not all 4^7 combinations. The products are formed in axis order, as a plain loop would.
    fn push_products(&self, axes: &Axes, keep: f64, out: &mut SparseActivation) {
        if (0..axes.ends.len()).any(|k| axes.axis(k).is_empty()) {
            return;
        }
        self.products_from(axes, 0, 1.0, 0, keep, out);
    }

    fn products_from(
        &self,
        axes: &Axes,
        k: usize,
        g: f64,
        flat: usize,
        keep: f64,
        out: &mut SparseActivation,
    ) {
        if k == axes.ends.len() {
            #[allow(clippy::cast_possible_truncation)] // a field's units fit u32 (checked in new)
            out.push_unchecked(flat as u32, g as f32);
            return;
        }
        for &(unit, gk) in axes.axis(k) {
            let p = g * gk;
            if p >= keep {
                self.products_from(axes, k + 1, p, flat + unit * self.strides[k], keep, out);
            }
        }
    }

    /// Encodes a manifold or mask constraint: every unit whose centre satisfies `allowed` gets
    /// activation 1, all others 0 (Section III-A: "giving a high activation value to all those
    /// units of which the receptive fields coincide with parts of the actual manifold").
    pub fn encode_mask(&self, mut allowed: impl FnMut(&[f64]) -> bool) -> SparseActivation {
        let mut out = SparseActivation::default();
        let mut c = vec![0.0; self.ndim()];
        for j in 0..self.units() {
            self.centre_into(j, &mut c);
            if allowed(&c) {
                out.push_unchecked(j as u32, 1.0);
            }
        }
        out
    }

    /// Population readout, Eq. 17 normalised: the activation-weighted mean of the unit centres,
    /// `sum_j u_j m_j / sum_j u_j`. `None` when the activation is zero everywhere.
    ///
    /// This is the readout for any activation (a DNF peak, a manifold). Near the border of the
    /// domain the Gaussian is one-sided, which biases it inwards by up to about a quarter of a
    /// grid step; [`FieldSpec::decode`] inverts a single encoded value exactly.
    pub fn readout<A: Activation + ?Sized>(&self, act: &A) -> Option<Vec<f64>> {
        let mut sum = vec![0.0; self.ndim()];
        let mut total = 0.0;
        let mut c = vec![0.0; self.ndim()];
        act.for_each_nonzero(|j, a| {
            if a > 0.0 {
                self.centre_into(j, &mut c);
                for (s, ci) in sum.iter_mut().zip(&c) {
                    *s += a as f64 * ci;
                }
                total += a as f64;
            }
        });
        if total <= 0.0 {
            return None;
        }
        Some(sum.into_iter().map(|s| s / total).collect())
    }

    /// Separate regions of an activation: the face-connected groups of units whose activation
    /// is at least `frac` of the maximum (e.g. 0.5: above half the maximum). Each region lists
    /// its units ascending; regions are ordered by their first unit. Empty for a zero
    /// activation. A solution manifold through a coarse grid falls apart into several such
    /// regions; elbow-up and elbow-down are two of them.
    pub fn regions(&self, act: &[f32], frac: f32) -> Vec<Vec<usize>> {
        let max = act.iter().copied().fold(0.0, f32::max);
        if max <= 0.0 || act.len() != self.units() {
            return Vec::new();
        }
        let on: Vec<bool> = act.iter().map(|&a| a >= frac * max).collect();
        let mut seen = vec![false; act.len()];
        let mut out = Vec::new();
        let mut stack = Vec::new();
        for start in 0..act.len() {
            if !on[start] || seen[start] {
                continue;
            }
            seen[start] = true;
            stack.push(start);
            let mut region = Vec::new();
            while let Some(j) = stack.pop() {
                region.push(j);
                let mut rest = j;
                for (&st, d) in self.strides.iter().zip(&self.dims) {
                    let c = rest / st;
                    rest %= st;
                    let mut visit = |n: usize| {
                        if on[n] && !seen[n] {
                            seen[n] = true;
                            stack.push(n);
                        }
                    };
                    if c > 0 {
                        visit(j - st);
                    }
                    if c + 1 < d.units {
                        visit(j + st);
                    }
                }
            }
            region.sort_unstable();
            out.push(region);
        }
        out
    }

    /// Decodes a single encoded value: the exact inverse of [`FieldSpec::encode`].
    ///
    /// Takes the most active unit and, per dimension, one active neighbour; since the width is
    /// known, the log-ratio of two Gaussian samples gives the offset of the value from the unit
    /// centre: `delta = sigma^2 * ln(u_{k+1} / u_k) + 1/2`. `None` for a zero activation. For an
    /// activation that is not one encoded value (a manifold, a DNF peak) use
    /// [`FieldSpec::readout`].
    pub fn decode<A: Activation + ?Sized>(&self, act: &A) -> Option<Vec<f64>> {
        let mut best: Option<(usize, f32)> = None;
        act.for_each_nonzero(|j, a| {
            if a > 0.0 && best.is_none_or(|(_, b)| a > b) {
                best = Some((j, a));
            }
        });
        let (j, a) = best?;
        let coords = self.unit_coords(j);
        let s2 = self.sigma * self.sigma;
        let mut grid = Vec::with_capacity(self.ndim());
        for (k, d) in self.dims.iter().enumerate() {
            let c = coords[k];
            let up = if c + 1 < d.units {
                act.get(j + self.strides[k])
            } else {
                0.0
            };
            let down = if c > 0 {
                act.get(j - self.strides[k])
            } else {
                0.0
            };
            let delta = if up > 0.0 && up >= down {
                s2 * (up as f64 / a as f64).ln() + 0.5
            } else if down > 0.0 {
                -(s2 * (down as f64 / a as f64).ln() + 0.5)
            } else {
                0.0
            };
            grid.push(c as f64 + delta);
        }
        Some(self.grid_to_value(&grid))
    }
}

/// Per-dimension unit lists for [`FieldSpec::push_products`]: every dimension's units with
/// their 1-D factor, one after the other in `units`, dimension `k` ending at `ends[k]`.
#[derive(Debug, Default)]
struct Axes {
    units: Vec<(usize, f64)>,
    ends: Vec<usize>,
}

impl Axes {
    fn clear(&mut self) {
        self.units.clear();
        self.ends.clear();
    }

    /// Ends the dimension whose units were pushed last; false if it has none.
    fn end_axis(&mut self) -> bool {
        let start = self.ends.last().copied().unwrap_or(0);
        self.ends.push(self.units.len());
        self.units.len() > start
    }

    /// Dimension `k`'s units.
    fn axis(&self, k: usize) -> &[(usize, f64)] {
        let start = if k == 0 { 0 } else { self.ends[k - 1] };
        &self.units[start..self.ends[k]]
    }
}

thread_local! {
    /// [`FieldSpec::encode_above_into`]'s lists, kept between calls.
    static AXES: std::cell::RefCell<Axes> = std::cell::RefCell::new(Axes::default());
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize) -> FieldSpec {
        FieldSpec::new("x", vec![Dim::new("x", -2.0, 2.0, n)], 0.65, 1e-3).unwrap()
    }

    #[test]
    fn at_least_is_the_union_of_the_encodings_above_the_value() {
        let f = FieldSpec::new(
            "q",
            vec![Dim::new("a", 0.0, 1.0, 11), Dim::new("b", 0.0, 1.0, 6)],
            0.65,
            1e-2,
        )
        .unwrap();
        let x = [0.43, 0.5];
        let got = f.encode_at_least(&x).unwrap().to_dense(f.units());
        // The union over a fine sampling of the box [x, hi].
        let mut pts = Vec::new();
        for i in 0..=200 {
            for j in 0..=100 {
                pts.push(vec![
                    x[0] + (1.0 - x[0]) * i as f64 / 200.0,
                    x[1] + (1.0 - x[1]) * j as f64 / 100.0,
                ]);
            }
        }
        let union = f
            .encode_union(pts.iter().map(Vec::as_slice))
            .unwrap()
            .to_dense(f.units());
        for (j, (a, b)) in got.iter().zip(&union).enumerate() {
            assert!((a - b).abs() < 1e-3, "unit {j}: {a} vs {b}");
        }
        // Units with both centres in the box are fully on, those far below are off.
        assert_eq!(got[f.flat_index(&[5, 3]).unwrap()], 1.0);
        assert_eq!(got[f.flat_index(&[10, 5]).unwrap()], 1.0);
        assert_eq!(got[f.flat_index(&[1, 4]).unwrap()], 0.0);
        assert!(f.encode_at_least(&[f64::NAN, 0.0]).is_err());
    }

    #[test]
    fn centres_span_the_range_end_points() {
        let f = line(5);
        let cs: Vec<f64> = (0..5).map(|j| f.centre(j)[0]).collect();
        assert_eq!(cs, vec![-2.0, -1.0, 0.0, 1.0, 2.0]);
    }

    #[test]
    fn flat_index_is_row_major_and_round_trips() {
        let f = FieldSpec::new(
            "q",
            vec![Dim::new("a", 0.0, 1.0, 3), Dim::new("b", 0.0, 1.0, 4)],
            0.6,
            1e-3,
        )
        .unwrap();
        assert_eq!(f.strides(), &[4, 1]);
        for j in 0..f.units() {
            assert_eq!(f.flat_index(&f.unit_coords(j)), Some(j));
        }
        assert_eq!(f.flat_index(&[1, 2]), Some(6));
        assert_eq!(f.flat_index(&[3, 0]), None);
        assert_eq!(f.centre(6), vec![0.5, 2.0 / 3.0]);
    }

    #[test]
    fn encoding_is_sparse_sorted_and_peaks_at_the_value() {
        let f = line(41);
        let a = f.encode(&[0.3]).unwrap();
        assert!(a.len() < 10, "{} units active", a.len());
        assert!(a.indices().windows(2).all(|w| w[0] < w[1]));
        assert!(
            a.values()
                .iter()
                .all(|&v| v as f64 >= f.cutoff() && v <= 1.0)
        );
        let (jmax, _) = a.iter().max_by(|x, y| x.1.total_cmp(&y.1)).unwrap();
        assert!((f.centre(jmax as usize)[0] - 0.3).abs() <= 0.05);
    }

    #[test]
    fn encoding_matches_eq_2_unit_by_unit() {
        let f = FieldSpec::new(
            "h",
            vec![Dim::new("x", 0.0, 1.0, 11), Dim::new("y", -1.0, 1.0, 5)],
            0.7,
            1e-3,
        )
        .unwrap();
        let x = [0.43, 0.2];
        let a = f.encode(&x).unwrap();
        let dense = a.to_dense(f.units());
        for (j, &got) in dense.iter().enumerate() {
            let m = f.centre(j);
            let d2: f64 = m
                .iter()
                .zip(&x)
                .zip(f.dims())
                .map(|((mi, xi), d)| ((xi - mi) / d.spacing()).powi(2))
                .sum();
            let want = (-d2 / (2.0 * 0.7 * 0.7)).exp();
            let want = if want >= 1e-3 { want } else { 0.0 };
            assert!(
                (got as f64 - want).abs() < 1e-6,
                "unit {j}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn far_outside_the_domain_encodes_to_nothing_and_nan_is_refused() {
        let f = line(11);
        assert!(f.encode(&[10.0]).unwrap().is_empty());
        assert!(matches!(
            f.encode(&[f64::NAN]),
            Err(EncodeError::NotFinite { .. })
        ));
        assert!(matches!(
            f.encode(&[0.0, 1.0]),
            Err(EncodeError::WrongDimension {
                expected: 1,
                got: 2,
                ..
            })
        ));
    }

    #[test]
    fn regions_are_face_connected_groups_above_the_fraction() {
        let f = FieldSpec::new(
            "q",
            vec![Dim::new("a", 0.0, 1.0, 4), Dim::new("b", 0.0, 1.0, 4)],
            0.6,
            1e-3,
        )
        .unwrap();
        // Two blobs touching only diagonally stay separate; a weak unit does not count.
        let mut act = vec![0f32; 16];
        for (c, a) in [([0, 0], 1.0), ([0, 1], 0.8), ([1, 2], 0.9), ([3, 3], 0.2)] {
            act[f.flat_index(&c).unwrap()] = a;
        }
        assert_eq!(f.regions(&act, 0.5), vec![vec![0, 1], vec![6]]);
        assert_eq!(f.regions(&act, 0.1).len(), 3);
        assert!(f.regions(&[0.0; 16], 0.5).is_empty());
    }

    #[test]
    fn the_units_near_a_value_are_a_clipped_box() {
        let f = FieldSpec::new(
            "f",
            vec![Dim::new("a", 0.0, 9.0, 10), Dim::new("b", 0.0, 4.0, 5)],
            0.65,
            0.01,
        )
        .unwrap();
        // (2.5, 0.2): a in 1.5..=3.5 -> 2, 3; b in -0.8..=1.2 -> 0, 1.
        assert_eq!(f.units_near(&[2.5, 0.2], 1.0), vec![10, 11, 15, 16]);
        assert_eq!(f.units_near(&[9.0, 4.0], 0.0), vec![49]);
        assert!(f.units_near(&[20.0, 2.0], 1.0).is_empty());
    }

    #[test]
    fn mask_and_union_encode_manifolds() {
        let f = FieldSpec::new(
            "q",
            vec![Dim::new("a", 0.0, 1.0, 5), Dim::new("b", 0.0, 1.0, 5)],
            0.6,
            1e-3,
        )
        .unwrap();
        let m = f.encode_mask(|c| (c[0] - 0.5).abs() < 1e-9);
        assert_eq!(m.len(), 5);
        assert!(m.values().iter().all(|&v| v == 1.0));
        let pts: Vec<[f64; 2]> = (0..5).map(|k| [0.5, k as f64 / 4.0]).collect();
        let u = f.encode_union(pts.iter().map(|p| &p[..])).unwrap();
        for j in m.indices() {
            assert!((u.get(*j as usize) - 1.0).abs() < 1e-6);
        }
    }
}
