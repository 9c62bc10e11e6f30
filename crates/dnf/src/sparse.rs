//! A dynamic neural field restricted to the support of its input (Eq. 12-14 on a subset of
//! the grid), for motor fields too large to step densely (10^6-10^7 units at 6-7 joints).
//!
//! [`SparseDnf`] tracks only the units whose input exceeds its *floor*, and those that
//! were active (`f(u) > 0`) when the input last changed; every other unit is taken to be at
//! rest with output 0 and is never stepped. Among the tracked units the dynamics are those of
//! [`crate::Dnf`]: the same Euler step of Eq. 12, the same ramp output (Eq. 13), and the same
//! kernel of Eq. 14, whose Gaussian part is the product of the same 1-D taps over the same
//! box radius (so between two tracked units the weight is exactly the dense field's) and
//! whose global part is one sum (implicit, as in the tuned preset, or explicit). The lateral
//! excitation is scattered from the active units along a neighbour graph over the tracked
//! units, built when the tracked set changes.
//!
//! What it changes against the dense field: a unit outside the tracked set cannot become
//! active. In the dense field a unit with little or no input next to a peak can be lifted
//! above threshold by its neighbours (the peak's rim); here it is not, so a peak is at most
//! as wide as the input's support and its readout can differ where the rim is lopsided. And a
//! unit that joins the tracked set starts at rest (`u = h`), where the dense field's unit had
//! relaxed toward its own input. From rest with a constant input (how the arbiter selects
//! after a new target) the two agree when the selected peak lies where the input exceeds the
//! floor: with the tuned preset a peak is 3-5 units, on the input's plateau, and over 30
//! random two-branch manifolds in 4-D, with and without a joint-limit-like skill superposed,
//! the readouts agreed within 1e-5 grid steps at every floor tried up to 0.69, while the
//! field tracked 0.7-1 % of the units at the input threshold (tests/sparse.rs).

use crate::field::{grid, implicit_shift, largest_change, readout};
use crate::{DnfError, DnfParams};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A neighbour table is kept when there is an edge floor and the kernel's box, less the
/// pairs below it, holds at most this many offsets (953 at 7 joints with the systems' floor
/// of 1e-3; the whole box of radius 2 is 78 125 there, where the range search is the faster).
const MAX_OFFSETS: usize = 4096;

/// A change of the tracked set keeps the built rows when fewer than one unit in this many of
/// the new set joined it ([`SparseDnf::set_input`]).
const JOINED_FEW: usize = 8;

/// The offsets of a unit's neighbours within the kernel's box (the unit itself included),
/// those whose weight reaches the edge floor, in row-major (lexicographic) order.
#[derive(Debug, Clone)]
struct Offsets {
    /// Per offset, its `nd` coordinates (each in `-radius..=radius`).
    delta: Vec<i8>,
    /// Per offset, its flat offset (what it adds to a unit's flat index, inside the grid).
    flat: Vec<isize>,
    /// Per offset, the product of the kernel taps, multiplied in dimension order as the
    /// range search multiplies them (so a row built from the table is the search's row).
    weight: Vec<f32>,
}

/// A multiplicative hash of a flat index (the position map's keys are distinct `u32`s).
#[derive(Debug, Default, Clone, Copy)]
struct IndexHasher(u64);

impl Hasher for IndexHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 << 8 | u64::from(b)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }

    fn write_u32(&mut self, i: u32) {
        let h = u64::from(i).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        self.0 = h ^ (h >> 29);
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

/// A dynamic neural field over the support of its input (see the module doc).
#[derive(Debug, Clone)]
pub struct SparseDnf {
    params: DnfParams,
    shape: Vec<usize>,
    strides: Vec<usize>,
    len: usize,
    kernel: Vec<f32>,
    radius: usize,
    floor: f32,
    /// Neighbours whose weight is below this are left out of the graph (0: none).
    min_weight: f32,
    /// Tracked units: ascending flat indices.
    units: Vec<u32>,
    /// Their input, activation `u` (Eq. 12) and output `f(u)` (Eq. 13).
    input: Vec<f32>,
    u: Vec<f32>,
    out: Vec<f32>,
    /// Neighbour graph over the tracked units, built row by row as units first become
    /// active (the unit itself included): the neighbours of unit `k` are
    /// `nbr[row[k].0..row[k].1]` (positions in `units`), with the product of the kernel taps
    /// `nbr_w`; `row[k].0 == usize::MAX` until built.
    row: Vec<(usize, usize)>,
    nbr: Vec<u32>,
    nbr_w: Vec<f32>,
    /// Positions of the tracked units with `f(u) > 0`.
    active: Vec<u32>,
    total_out: f32,
    last_change: f32,
    /// Scratch: the lateral sums, `u` before the step, the inhibition solve, and a new
    /// tracked set.
    lateral: Vec<f32>,
    prev: Vec<f32>,
    scratch: Vec<f32>,
    next_units: Vec<u32>,
    next_input: Vec<f32>,
    coord: Vec<usize>,
    /// The neighbour offsets, when there are few enough to look each one up
    /// ([`MAX_OFFSETS`]); `None`: rows come from the range search.
    offsets: Option<Offsets>,
    /// The position in `units` of each tracked unit (for the table's lookups), built at the
    /// first row after the tracked set changed; empty until then.
    position: HashMap<u32, u32, BuildHasherDefault<IndexHasher>>,
    /// Rows built since the field was made.
    rows_built: u64,
}

impl SparseDnf {
    /// A field over a grid of `shape` (row-major, last dimension fastest) that tracks the
    /// units whose input exceeds `floor` (0: every unit with input), at rest, with no input.
    /// [`DnfParams::input_threshold`] is the natural floor: a unit below it cannot rise
    /// above threshold on its input alone, only as the rim of a neighbour's peak.
    ///
    /// # Errors
    /// As [`crate::Dnf::new`]; [`DnfError::Floor`] for a negative or non-finite floor, and
    /// [`DnfError::ShapeTooLarge`] for more than `u32::MAX` units.
    pub fn new(shape: &[usize], params: DnfParams, floor: f32) -> Result<Self, DnfError> {
        params.validate()?;
        let (len, strides) = grid(shape, u32::MAX as usize)?;
        if !(floor.is_finite() && floor >= 0.0) {
            return Err(DnfError::Floor(floor));
        }
        let nd = shape.len();
        let kernel = params.kernel_taps();
        let radius = kernel.len() - 1;
        Ok(Self {
            params,
            shape: shape.to_vec(),
            strides,
            len,
            kernel,
            radius,
            floor,
            min_weight: 0.0,
            units: Vec::new(),
            input: Vec::new(),
            u: Vec::new(),
            out: Vec::new(),
            row: Vec::new(),
            nbr: Vec::new(),
            nbr_w: Vec::new(),
            active: Vec::new(),
            total_out: 0.0,
            last_change: f32::INFINITY,
            lateral: Vec::new(),
            prev: Vec::new(),
            scratch: Vec::new(),
            next_units: Vec::new(),
            next_input: Vec::new(),
            coord: vec![0; nd],
            offsets: None,
            position: HashMap::default(),
            rows_built: 0,
        }
        .with_offsets())
    }

    /// Enumerates the neighbour offsets under the current edge floor as the range search
    /// visits them in a box with every unit tracked (the same order, the same products,
    /// the same pruning), and keeps them if there are at most [`MAX_OFFSETS`].
    fn with_offsets(mut self) -> Self {
        fn walk(
            f: &SparseDnf,
            d: usize,
            w: f32,
            at: &mut Vec<i8>,
            out: &mut Offsets,
            cap: usize,
        ) -> bool {
            let nd = f.shape.len();
            let r = i8::try_from(f.radius).unwrap_or(i8::MAX);
            for o in -r..=r {
                let wc = w * f.kernel[usize::from(o.unsigned_abs())];
                let rest = nd - d - 1;
                if f.min_weight > 0.0
                    && wc * f.kernel[0].powi(i32::try_from(rest).unwrap_or(i32::MAX)) < f.min_weight
                {
                    continue;
                }
                at.push(o);
                if d + 1 == nd {
                    if out.weight.len() == cap {
                        return false;
                    }
                    out.delta.extend_from_slice(at);
                    out.flat.push(
                        at.iter()
                            .zip(&f.strides)
                            .map(|(&o, &st)| isize::from(o) * st.cast_signed())
                            .sum(),
                    );
                    out.weight.push(wc);
                } else if !walk(f, d + 1, wc, at, out, cap) {
                    return false;
                }
                at.pop();
            }
            true
        }
        self.offsets = None;
        // Without an edge floor the whole box is looked up, most of it empty at the
        // support's sparsity (at 5 joints the search's 58 neighbours a row against 3125
        // offsets: 4x slower in the sparse bench), so the table is kept for the systems
        // that set a floor.
        if self.min_weight == 0.0
            || self.radius > usize::from(i8::MAX.unsigned_abs())
            || self.shape.is_empty()
        {
            return self;
        }
        let mut out = Offsets {
            delta: Vec::new(),
            flat: Vec::new(),
            weight: Vec::new(),
        };
        if walk(&self, 0, 1.0, &mut Vec::new(), &mut out, MAX_OFFSETS) {
            self.offsets = Some(out);
        }
        self
    }

    /// Leaves out of the lateral excitation (Eq. 14) every pair of units whose kernel weight
    /// is below `relative` times the centre weight (0, the default: none, the dense field's
    /// box kernel exactly). The box of radius `r` holds `(2r + 1)^d` neighbours, most of them
    /// in its corners where the product of the taps is tiny: with the tuned preset (radius
    /// 2) at 1e-3 a unit keeps 485 of 15625 neighbours at 6 joints and 953 of 78125 at 7,
    /// and the weight left out is a few per cent of the kernel's sum. This changes the
    /// dynamics (slightly less excitation, more so in more dimensions), so it is a choice
    /// of the system, not a default; it applies from the next change of the tracked set.
    ///
    /// # Errors
    /// [`DnfError::EdgeFloor`] for a negative, non-finite or at least 1 `relative`.
    pub fn with_edge_floor(mut self, relative: f32) -> Result<Self, DnfError> {
        if !(relative.is_finite() && (0.0..1.0).contains(&relative)) {
            return Err(DnfError::EdgeFloor(relative));
        }
        let centre = self.kernel[0].powi(i32::try_from(self.shape.len()).unwrap_or(i32::MAX));
        self.min_weight = relative * centre;
        // Rows carry over changes of the tracked set: those built under another floor go.
        self.row.fill((usize::MAX, 0));
        self.nbr.clear();
        self.nbr_w.clear();
        Ok(self.with_offsets())
    }

    /// The grid shape.
    #[must_use]
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Units of the whole grid.
    #[must_use]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: a field has at least one unit.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The parameters the field was built with.
    #[must_use]
    pub fn params(&self) -> &DnfParams {
        &self.params
    }

    /// Units tracked now.
    #[must_use]
    pub fn tracked(&self) -> usize {
        self.units.len()
    }

    /// Edges of the neighbour graph built so far (each unit's own included): a unit's row is
    /// built when it first becomes active; when the tracked set changes the rows of the
    /// active units that stay are kept if few units joined (fewer than one in 8), and all
    /// are dropped otherwise.
    #[must_use]
    pub fn edges(&self) -> usize {
        self.nbr.len()
    }

    /// Neighbour rows built since the field was made (a row is built when its unit first
    /// becomes active after a change of the tracked set that dropped the rows): what a
    /// step's cost follows.
    #[must_use]
    pub fn rows_built(&self) -> u64 {
        self.rows_built
    }

    /// Units whose output is above zero.
    #[must_use]
    pub fn active_len(&self) -> usize {
        self.active.len()
    }

    /// Sets the input from a dense field (one value per grid unit).
    ///
    /// # Errors
    /// [`DnfError::LengthMismatch`] if `input` does not have one value per unit.
    pub fn set_input_dense(&mut self, input: &[f32]) -> Result<(), DnfError> {
        if input.len() != self.len {
            return Err(DnfError::LengthMismatch {
                expected: self.len,
                got: input.len(),
            });
        }
        #[allow(clippy::cast_possible_truncation)] // len fits u32 (checked in new)
        self.set_input(
            input
                .iter()
                .enumerate()
                .filter(|(_, v)| **v > 0.0)
                .map(|(i, &v)| (i as u32, v)),
        )
    }

    /// Sets the input from its units above zero, `(flat index, value)` in ascending index
    /// order (others are 0). The tracked set becomes the units with input above the floor
    /// and those active now; a unit that joins starts at rest, one that leaves is at rest.
    /// When the set is unchanged only the input values change (no graph rebuild).
    ///
    /// # Errors
    /// [`DnfError::SparseInput`] for an index outside the grid, out of order, or a value
    /// that is not finite.
    pub fn set_input(
        &mut self,
        input: impl IntoIterator<Item = (u32, f32)>,
    ) -> Result<(), DnfError> {
        self.next_units.clear();
        self.next_input.clear();
        let mut active = self
            .active
            .iter()
            .map(|&k| self.units[k as usize])
            .peekable();
        let mut last: Option<u32> = None;
        for (i, v) in input {
            if i as usize >= self.len || last.is_some_and(|l| i <= l) || !v.is_finite() || v < 0.0 {
                return Err(DnfError::SparseInput { index: i, value: v });
            }
            last = Some(i);
            // Active units below `i` that have no input stay tracked with input 0.
            while let Some(&a) = active.peek()
                && a < i
            {
                self.next_units.push(a);
                self.next_input.push(0.0);
                active.next();
            }
            let is_active = active.peek() == Some(&i);
            if is_active {
                active.next();
            }
            if v > self.floor || is_active {
                self.next_units.push(i);
                self.next_input.push(v);
            }
        }
        for a in active {
            self.next_units.push(a);
            self.next_input.push(0.0);
        }
        if self.next_units == self.units {
            std::mem::swap(&mut self.input, &mut self.next_input);
            return Ok(());
        }
        // A new tracked set: carry `u` over for the units that stay, and note where each
        // old unit is in the new set.
        let mut u = Vec::with_capacity(self.next_units.len());
        let mut new_of_old = vec![u32::MAX; self.units.len()];
        let mut joined: Vec<(u32, u32)> = Vec::new();
        let mut old = 0;
        for (k, &i) in self.next_units.iter().enumerate() {
            while old < self.units.len() && self.units[old] < i {
                old += 1;
            }
            if old < self.units.len() && self.units[old] == i {
                u.push(self.u[old]);
                #[allow(clippy::cast_possible_truncation)] // positions fit u32 (len does)
                {
                    new_of_old[old] = k as u32;
                }
            } else {
                u.push(self.params.h);
                #[allow(clippy::cast_possible_truncation)] // positions fit u32 (len does)
                joined.push((i, k as u32));
            }
        }
        // A new answer (many units joining) drops every row; a change that only a few units
        // join (a lower skill's answer on a higher one's units) keeps them.
        if joined.len() * JOINED_FEW > self.next_units.len() {
            self.row = vec![(usize::MAX, 0); self.next_units.len()];
            self.nbr.clear();
            self.nbr_w.clear();
        } else {
            self.carry_rows(&new_of_old, self.next_units.len(), &joined);
        }
        std::mem::swap(&mut self.units, &mut self.next_units);
        std::mem::swap(&mut self.input, &mut self.next_input);
        self.u = u;
        self.out = vec![0.0; self.units.len()];
        self.lateral = vec![0.0; self.units.len()];
        self.prev = vec![0.0; self.units.len()];
        self.scratch = vec![0.0; self.units.len()];
        self.position.clear();
        self.refresh_output();
        self.last_change = f32::INFINITY;
        Ok(())
    }

    /// The built rows of the units that stay in a new tracked set, at their new positions
    /// (`new_of_old[old position]`, `u32::MAX` for a unit that left), with the units that
    /// left taken out and those that `joined` (`(flat index, new position)`, ascending) within
    /// the kernel's box put in: the row a new build would give (tested). A lower skill's
    /// answer on the units of a higher one changes the tracked set that way while a peak
    /// stands, and the step after it would otherwise build every active unit's row again.
    /// Only the active units' rows are kept: a step needs only these, and each costs a copy
    /// and, with units joining, a range search over them.
    fn carry_rows(&mut self, new_of_old: &[u32], len: usize, joined: &[(u32, u32)]) {
        let joined_flat: Vec<u32> = joined.iter().map(|j| j.0).collect();
        let (mut found, mut found_w) = (Vec::new(), Vec::new());
        let mut coord = std::mem::take(&mut self.coord);
        let mut row = vec![(usize::MAX, 0); len];
        let mut nbr = Vec::with_capacity(self.nbr.len());
        let mut nbr_w = Vec::with_capacity(self.nbr.len());
        for (o, (&(a, b), &k)) in self.row.iter().zip(new_of_old).enumerate() {
            if a == usize::MAX || k == u32::MAX || self.out[o] <= 0.0 {
                continue;
            }
            found.clear();
            found_w.clear();
            if !joined.is_empty() {
                self.coords_into(self.units[o], &mut coord);
                self.search_into(&joined_flat, &coord, &mut found, &mut found_w);
            }
            // Both lists ascend in the new positions: merged, the row is in row-major order.
            let start = nbr.len();
            let mut f = 0;
            for (&i, &w) in self.nbr[a..b].iter().zip(&self.nbr_w[a..b]) {
                let at = new_of_old[i as usize];
                if at == u32::MAX {
                    continue;
                }
                while f < found.len() && joined[found[f] as usize].1 < at {
                    nbr.push(joined[found[f] as usize].1);
                    nbr_w.push(found_w[f]);
                    f += 1;
                }
                nbr.push(at);
                nbr_w.push(w);
            }
            for (&j, &w) in found[f..].iter().zip(&found_w[f..]) {
                nbr.push(joined[j as usize].1);
                nbr_w.push(w);
            }
            row[k as usize] = (start, nbr.len());
        }
        self.coord = coord;
        self.row = row;
        self.nbr = nbr;
        self.nbr_w = nbr_w;
    }

    /// Puts every unit back at rest (`u = h`); the input stays.
    pub fn reset(&mut self) {
        self.u.fill(self.params.h);
        self.refresh_output();
        self.last_change = f32::INFINITY;
    }

    /// One Euler step of Eq. 12 over the tracked units, with the input last set: as
    /// [`crate::Dnf::step`], the lateral excitation taken from the output before the step.
    pub fn step(&mut self) {
        let p = self.params;
        let inv_tau = 1.0 / p.tau;
        let bias = if p.implicit_inhibition {
            p.h
        } else {
            p.h - p.w_i * self.total_out
        };
        // Gaussian part of Eq. 14, scattered from the active units along the graph.
        self.lateral.fill(0.0);
        for k in 0..self.active.len() {
            let j = self.active[k] as usize;
            if self.row[j].0 == usize::MAX {
                self.build_row(j);
            }
            let f = self.out[j];
            let (a, b) = self.row[j];
            for (&i, &w) in self.nbr[a..b].iter().zip(&self.nbr_w[a..b]) {
                self.lateral[i as usize] += w * f;
            }
        }
        let scale = p.w_e * inv_tau;
        self.prev.copy_from_slice(&self.u);
        for ((u, &s), &l) in self.u.iter_mut().zip(&self.input).zip(&self.lateral) {
            *u += (-*u + bias + p.input_gain * s) * inv_tau;
            *u += scale * l;
        }
        if p.implicit_inhibition && p.w_i > 0.0 {
            let c = implicit_shift(&self.u, &mut self.scratch, p.w_i * inv_tau);
            if c > 0.0 {
                for u in &mut self.u {
                    *u -= c;
                }
            }
        }
        self.refresh_output();
        self.last_change = largest_change(&self.u, &self.prev);
        // The rows of the units now active (the next step scatters from them, and the
        // readout's flood fill walks them): built here, the readout need not build any.
        for k in 0..self.active.len() {
            let j = self.active[k] as usize;
            if self.row[j].0 == usize::MAX {
                self.build_row(j);
            }
        }
    }

    /// Steps until the largest change of `u` in one step is below `tol`, or `max_steps`
    /// steps were made; returns the steps made.
    pub fn run_until_settled(&mut self, max_steps: usize, tol: f32) -> usize {
        for n in 1..=max_steps {
            self.step();
            if self.last_change < tol {
                return n;
            }
        }
        max_steps
    }

    /// The largest change of a tracked unit's `u` in the last step (infinite before the first
    /// step and after a change of the tracked set or a reset).
    #[must_use]
    pub fn last_change(&self) -> f32 {
        self.last_change
    }

    /// `sum_j f(u_j)`.
    #[must_use]
    pub fn total_output(&self) -> f32 {
        self.total_out
    }

    /// Largest output value.
    #[must_use]
    pub fn max_output(&self) -> f32 {
        self.active
            .iter()
            .map(|&k| self.out[k as usize])
            .fold(0.0, f32::max)
    }

    /// True when no unit's output exceeds [`DnfParams::rest_threshold`].
    #[must_use]
    pub fn is_at_rest(&self) -> bool {
        let t = self.params.rest_threshold;
        !self.active.iter().any(|&k| self.out[k as usize] > t)
    }

    /// The units with output above zero, `(flat index, f(u))`, ascending.
    pub fn output_units(&self) -> impl Iterator<Item = (u32, f32)> + '_ {
        self.active
            .iter()
            .map(|&k| (self.units[k as usize], self.out[k as usize]))
    }

    /// The output of every grid unit (0 off the tracked set) into `out`.
    ///
    /// # Errors
    /// [`DnfError::LengthMismatch`] if `out` does not have one value per unit.
    pub fn output_into(&self, out: &mut [f32]) -> Result<(), DnfError> {
        if out.len() != self.len {
            return Err(DnfError::LengthMismatch {
                expected: self.len,
                got: out.len(),
            });
        }
        out.fill(0.0);
        for (i, f) in self.output_units() {
            out[i as usize] = f;
        }
        Ok(())
    }

    /// Population readout (Eq. 17, normalised) in grid coordinates, as
    /// [`crate::Dnf::readout_grid`]; `None` at rest.
    ///
    /// The peak is found along the neighbour graph (every tracked unit within the kernel's
    /// radius is a unit's neighbour, and a unit above the threshold is tracked and active),
    /// so its cost follows the peak's units and their neighbours, not the square of the
    /// active units: at 6 joints a forming field has thousands of active units, and the
    /// generic search over them took three quarters of the arbiter's tick. The result is the
    /// generic readout's, bit for bit (the same first-of-equals start, the same members, and
    /// the same sums in ascending order); a unit above the threshold whose row is not built
    /// yet (right after [`Self::set_input`] or [`Self::reset`], before a step) falls back to
    /// the generic search.
    #[must_use]
    pub fn readout_grid(&self) -> Option<Vec<f64>> {
        match self.peak_members() {
            Some(members) => self.mean_grid(&members?),
            None => readout(
                self.output_units().map(|(i, f)| (i as usize, f)),
                &self.shape,
                &self.strides,
                self.params.rest_threshold,
                self.params.kernel_radius(),
            ),
        }
    }

    /// The positions (ascending) of the peak's units: those above the rest threshold linked
    /// to the largest (the first of equals) along the graph; `Some(None)` at rest, `None` if
    /// a unit it reaches has no row yet.
    fn peak_members(&self) -> Option<Option<Vec<usize>>> {
        let t = self.params.rest_threshold;
        let mut best: Option<(usize, f32)> = None;
        for &k in &self.active {
            let f = self.out[k as usize];
            if f > t && best.is_none_or(|(_, b)| f > b) {
                best = Some((k as usize, f));
            }
        }
        let Some((best, _)) = best else {
            return Some(None);
        };
        let mut member = vec![false; self.units.len()];
        member[best] = true;
        let mut members = vec![best];
        let mut queue = vec![best];
        while let Some(k) = queue.pop() {
            let (a, b) = self.row[k];
            if a == usize::MAX {
                return None;
            }
            for &i in &self.nbr[a..b] {
                let i = i as usize;
                if !member[i] && self.out[i] > t {
                    member[i] = true;
                    members.push(i);
                    queue.push(i);
                }
            }
        }
        members.sort_unstable();
        Some(Some(members))
    }

    /// The output-weighted mean grid position of the tracked units at `members` (ascending),
    /// summed as the generic readout sums them.
    fn mean_grid(&self, members: &[usize]) -> Option<Vec<f64>> {
        let nd = self.shape.len();
        let mut acc = vec![0.0f64; nd];
        let mut total = 0.0f64;
        for &k in members {
            let w = f64::from(self.out[k]);
            let i = self.units[k] as usize;
            total += w;
            for ((a, &s), &n) in acc.iter_mut().zip(&self.strides).zip(&self.shape) {
                #[allow(clippy::cast_precision_loss)]
                let x = ((i / s) % n) as f64;
                *a += w * x;
            }
        }
        for a in &mut acc {
            *a /= total;
        }
        Some(acc)
    }

    fn refresh_output(&mut self) {
        self.active.clear();
        let mut total = 0.0f32;
        for (k, (o, &u)) in self.out.iter_mut().zip(&self.u).enumerate() {
            // Eq. 13: ramp clamped to [0, 1].
            let f = u.clamp(0.0, 1.0);
            *o = f;
            if f > 0.0 {
                total += f;
                #[allow(clippy::cast_possible_truncation)] // positions fit u32 (len does)
                self.active.push(k as u32);
            }
        }
        self.total_out = total;
    }

    /// The neighbour row of tracked unit `k`: the tracked units within the kernel's box
    /// radius, with the product of the taps, in row-major order. With a neighbour table
    /// ([`Offsets`]) each offset is looked up in the tracked units' positions; without one,
    /// a recursive range search over the sorted units (row-major order is lexicographic in
    /// the coordinates), one dimension at a time, that skips every empty sub-box. Both give
    /// the same row (tested).
    fn build_row(&mut self, k: usize) {
        let mut coord = std::mem::take(&mut self.coord);
        self.coords_into(self.units[k], &mut coord);
        let start = self.nbr.len();
        if self.offsets.is_some() {
            self.table_row(self.units[k] as usize, &coord);
        } else {
            let (mut nbr, mut nbr_w) = (
                std::mem::take(&mut self.nbr),
                std::mem::take(&mut self.nbr_w),
            );
            self.search_into(&self.units, &coord, &mut nbr, &mut nbr_w);
            (self.nbr, self.nbr_w) = (nbr, nbr_w);
        }
        self.row[k] = (start, self.nbr.len());
        self.coord = coord;
        self.rows_built += 1;
    }

    /// The grid coordinates of the unit at flat index `flat`, into `coord`.
    fn coords_into(&self, flat: u32, coord: &mut [usize]) {
        let mut rem = flat as usize;
        for d in (0..self.shape.len()).rev() {
            coord[d] = rem % self.shape[d];
            rem /= self.shape[d];
        }
    }

    /// Appends to `out` and `out_w` the neighbours of the unit at `at` among `set`
    /// (ascending flat indices): their positions in `set` and weights, by the range search.
    fn search_into(&self, set: &[u32], at: &[usize], out: &mut Vec<u32>, out_w: &mut Vec<f32>) {
        Search {
            shape: &self.shape,
            strides: &self.strides,
            kernel: &self.kernel,
            radius: self.radius,
            min_weight: self.min_weight,
            set,
            out,
            out_w,
        }
        .run(0, set.len(), 0, 0, 1.0, at);
    }

    /// The row of the unit at flat index `unit` (coordinates `at`) from the neighbour table:
    /// each offset inside the grid whose unit is tracked, in the table's (row-major) order.
    fn table_row(&mut self, unit: usize, at: &[usize]) {
        let Some(t) = self.offsets.as_ref() else {
            return;
        };
        if self.position.is_empty() {
            self.position.reserve(self.units.len());
            for (k, &i) in self.units.iter().enumerate() {
                #[allow(clippy::cast_possible_truncation)] // positions fit u32 (len does)
                self.position.insert(i, k as u32);
            }
        }
        let nd = self.shape.len();
        let r = self.radius;
        let inside = at
            .iter()
            .zip(&self.shape)
            .all(|(&c, &n)| c >= r && c + r < n);
        for ((delta, &w), &o) in t.delta.chunks_exact(nd).zip(&t.weight).zip(&t.flat) {
            // A unit a radius from every border has its whole box inside the grid.
            if !inside
                && at
                    .iter()
                    .zip(delta)
                    .zip(&self.shape)
                    .any(|((&c, &o), &n)| c.wrapping_add_signed(isize::from(o)) >= n)
            {
                continue;
            }
            #[allow(clippy::cast_possible_truncation)] // inside the grid: below len, a u32
            let flat = unit.wrapping_add_signed(o) as u32;
            if let Some(&p) = self.position.get(&flat) {
                self.nbr.push(p);
                self.nbr_w.push(w);
            }
        }
    }
}

/// The range search over a set of units (ascending flat indices) for the neighbours of one
/// unit: the positions in the set of those within the kernel's box radius, with the product
/// of the taps, in row-major order (row-major order is lexicographic in the coordinates, so
/// each dimension narrows a range of the set, and every empty sub-box is skipped).
struct Search<'a> {
    shape: &'a [usize],
    strides: &'a [usize],
    kernel: &'a [f32],
    radius: usize,
    min_weight: f32,
    set: &'a [u32],
    out: &'a mut Vec<u32>,
    out_w: &'a mut Vec<f32>,
}

impl Search<'_> {
    /// Adds the units among `set[lo..hi]` (those whose coordinates before `d` are the
    /// query's neighbours, flat offset `base`) within the radius of `at` in dimensions
    /// `d..`, with weight `w` times their taps.
    fn run(&mut self, lo: usize, hi: usize, d: usize, base: usize, w: f32, at: &[usize]) {
        let r = self.radius;
        let first = at[d].saturating_sub(r);
        let last = (at[d] + r).min(self.shape[d] - 1);
        let mut from = lo;
        for c in first..=last {
            let start = base + c * self.strides[d];
            let end = start + self.strides[d];
            let a = from + self.set[from..hi].partition_point(|&v| (v as usize) < start);
            let b = a + self.set[a..hi].partition_point(|&v| (v as usize) < end);
            from = b;
            if a == b {
                continue;
            }
            let wc = w * self.kernel[c.abs_diff(at[d])];
            // The remaining dimensions can only shrink the weight (the centre tap is the
            // largest): a sub-box already below the edge floor holds no neighbour.
            let rest = self.shape.len() - d - 1;
            if self.min_weight > 0.0
                && wc * self.kernel[0].powi(i32::try_from(rest).unwrap_or(i32::MAX))
                    < self.min_weight
            {
                continue;
            }
            if d + 1 == self.shape.len() {
                #[allow(clippy::cast_possible_truncation)] // positions fit u32
                self.out.push(a as u32);
                self.out_w.push(wc);
            } else {
                self.run(a, b, d + 1, start, wc, at);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests: a panic is the failure report
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Flat-topped humps of random place and nearly equal height on a 5-D grid (units above
    /// zero, ascending): several peaks form and compete, and while they do many units are
    /// active at once.
    fn humps(shape: &[usize], n: usize, seed: u64) -> Vec<(u32, f32)> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let centres: Vec<(Vec<f32>, f32)> = (0..n)
            .map(|_| {
                let c = shape
                    .iter()
                    .map(|&m| rng.random_range(0.0..m as f32))
                    .collect();
                (c, rng.random_range(0.9..1.0))
            })
            .collect();
        let len: usize = shape.iter().product();
        let mut out = Vec::new();
        for i in 0..len {
            let mut rem = i;
            let mut c = vec![0f32; shape.len()];
            for d in (0..shape.len()).rev() {
                c[d] = (rem % shape[d]) as f32;
                rem /= shape[d];
            }
            let v = centres
                .iter()
                .map(|(m, h)| {
                    let d2: f32 = m.iter().zip(&c).map(|(a, b)| (a - b) * (a - b)).sum();
                    h * (2.0 * (-d2 / 6.0).exp()).min(1.0)
                })
                .fold(0.0, f32::max);
            if v > 0.01 {
                out.push((u32::try_from(i).unwrap(), v));
            }
        }
        out
    }

    /// The graph's flood fill gives the generic readout bit for bit, at every step of
    /// forming peaks (many active units, several humps apart), after a change of input
    /// (rows dropped: the generic fallback) and at rest.
    #[test]
    fn graph_readout_is_the_generic_readout() {
        let shape = [8, 7, 6, 8, 7];
        let mut checked = 0;
        for seed in 0..6 {
            let mut f = SparseDnf::new(&shape, DnfParams::selective(), 0.05).unwrap();
            assert!(f.readout_grid().is_none());
            for phase in 0..2 {
                f.set_input(humps(&shape, 3 + phase, seed * 10 + phase as u64))
                    .unwrap();
                for _ in 0..120 {
                    let generic = readout(
                        f.output_units().map(|(i, o)| (i as usize, o)),
                        &f.shape,
                        &f.strides,
                        f.params.rest_threshold,
                        f.params.kernel_radius(),
                    );
                    assert_eq!(f.readout_grid(), generic, "seed {seed} phase {phase}");
                    checked += usize::from(generic.is_some() && f.active_len() > 50);
                    f.step();
                }
            }
        }
        // The comparison covered fields with many active units, not only single peaks.
        assert!(checked > 100, "{checked}");
    }

    /// The rows looked up in the neighbour table are the range search's rows, entry for
    /// entry (the same neighbours in the same order, the same weights bit for bit), and the
    /// field steps the same: on grids whose sides are near the kernel's box (most units at
    /// a border), at edge floors from 1e-5 to 1e-2, through changes of the tracked set.
    #[test]
    fn table_rows_are_the_range_search_rows() {
        let mut compared = 0usize;
        for (shape, edge) in [
            (vec![8usize, 7, 6, 8, 7], 1e-3f32),
            (vec![6, 5, 7, 6, 5, 4], 1e-3),
            (vec![9, 8, 3, 7], 1e-5),
            (vec![5, 6, 5, 4, 6, 5, 4], 1e-2),
        ] {
            let p = DnfParams::selective();
            let table = SparseDnf::new(&shape, p, 0.05)
                .unwrap()
                .with_edge_floor(edge)
                .unwrap();
            assert!(table.offsets.is_some(), "{shape:?} at {edge}: no table");
            let mut search = table.clone();
            search.offsets = None;
            let mut fields = [table, search];
            for phase in 0..3u64 {
                let input = humps(&shape, 2 + phase as usize, 7 * phase + shape.len() as u64);
                for f in &mut fields {
                    f.set_input(input.iter().copied()).unwrap();
                }
                for _ in 0..60 {
                    for f in &mut fields {
                        f.step();
                    }
                    let [a, b] = &fields;
                    assert_eq!(a.units, b.units);
                    for k in 0..a.units.len() {
                        let (ra, rb) = (row_bits(a, k), row_bits(b, k));
                        assert_eq!(ra, rb, "{shape:?} row {k}");
                        compared += ra.map_or(0, |(n, _)| n.len());
                    }
                    assert_eq!(u_bits(a), u_bits(b), "{shape:?}: the fields stepped apart");
                }
                assert!(fields[0].rows_built() > 0);
            }
        }
        assert!(compared > 100_000, "{compared}");
    }

    /// Unit `k`'s row, if built: its neighbours' positions and their weights' bits.
    fn row_bits(f: &SparseDnf, k: usize) -> Option<(Vec<u32>, Vec<u32>)> {
        let (a, b) = f.row[k];
        (a != usize::MAX).then(|| {
            let w = f.nbr_w[a..b].iter().map(|w| w.to_bits()).collect();
            (f.nbr[a..b].to_vec(), w)
        })
    }

    /// The bits of every tracked unit's `u`.
    fn u_bits(f: &SparseDnf) -> Vec<u32> {
        f.u.iter().map(|u| u.to_bits()).collect()
    }

    /// Every built row of `f` is the row a new build gives now (the same neighbours in the
    /// same order, the same weights bit for bit); returns the edges compared.
    fn rows_are_new_builds(f: &SparseDnf) -> usize {
        let mut fresh = f.clone();
        fresh.row.fill((usize::MAX, 0));
        fresh.nbr.clear();
        fresh.nbr_w.clear();
        fresh.position.clear();
        let mut compared = 0;
        for k in 0..f.units.len() {
            let Some(kept) = row_bits(f, k) else {
                continue;
            };
            fresh.build_row(k);
            compared += kept.0.len();
            assert_eq!(Some(kept), row_bits(&fresh, k), "row {k}");
        }
        compared
    }

    /// Rows kept over a change of the tracked set are the rows a new build gives, and the
    /// field steps bit for bit as one that drops every row at each change: with the range
    /// search and with the neighbour table, through a new input (rows dropped), inputs that
    /// shrink (units leave) and one that a few units join.
    #[test]
    fn carried_rows_change_nothing() {
        let p = DnfParams::selective();
        let (mut carried, mut carried_joined, mut compared) = (0, 0, 0);
        for (shape, edge) in [
            (vec![8usize, 7, 6, 8, 7], 0.0f32),
            (vec![8, 7, 6, 8, 7], 1e-3),
        ] {
            let mut a = SparseDnf::new(&shape, p, 0.05).unwrap();
            if edge > 0.0 {
                a = a.with_edge_floor(edge).unwrap();
                assert!(a.offsets.is_some());
            }
            let mut b = a.clone();
            for seed in 0..3u64 {
                let whole = humps(&shape, 3, seed + 40);
                for phase in 0..4usize {
                    // Phase 0: a new input; 1: the same thinned (units only leave); 2: a few
                    // join again; 3: thinned more.
                    let keep = |i: usize| match phase {
                        0 => !i.is_multiple_of(11),
                        1 => !i.is_multiple_of(11) && !i.is_multiple_of(3),
                        2 => !i.is_multiple_of(3),
                        _ => !i.is_multiple_of(3) && !i.is_multiple_of(4),
                    };
                    let input: Vec<(u32, f32)> = whole
                        .iter()
                        .copied()
                        .filter(|(i, _)| keep(*i as usize))
                        .collect();
                    let rows_before = a.rows_built();
                    a.set_input(input.iter().copied()).unwrap();
                    b.set_input(input.iter().copied()).unwrap();
                    assert_eq!(a.units, b.units);
                    if phase > 0 {
                        let kept = a.row.iter().filter(|r| r.0 != usize::MAX).count();
                        carried += kept;
                        if phase == 2 {
                            carried_joined += kept;
                        }
                    }
                    b.row.fill((usize::MAX, 0));
                    b.nbr.clear();
                    b.nbr_w.clear();
                    for step in 0..40 {
                        a.step();
                        b.step();
                        assert_eq!(
                            u_bits(&a),
                            u_bits(&b),
                            "{shape:?} seed {seed} phase {phase} step {step}"
                        );
                        assert_eq!(a.readout_grid(), b.readout_grid());
                        if step % 13 == 0 {
                            compared += rows_are_new_builds(&a);
                        }
                    }
                    if phase == 0 {
                        assert!(a.rows_built() > rows_before, "a new input builds rows");
                    }
                }
            }
        }
        // Only active units' rows are kept: a few hundred a change here.
        assert!(carried > 500, "rows kept over a change: {carried}");
        assert!(
            carried_joined > 100,
            "kept as units joined: {carried_joined}"
        );
        assert!(compared > 100_000, "{compared}");
    }

    /// The table holds the pairs at or above the edge floor and no other: at 7 joints with
    /// the systems' floor of 1e-3 that is 953 of the box's 78 125, and with no floor there
    /// is no table (the range search is used).
    #[test]
    fn the_table_keeps_the_pairs_above_the_edge_floor() {
        let p = DnfParams::selective();
        let shape = [10usize; 7];
        let f = SparseDnf::new(&shape, p, 0.05).unwrap();
        assert!(f.offsets.is_none(), "no floor: the range search");
        let f = f.with_edge_floor(1e-3).unwrap();
        let t = f.offsets.as_ref().unwrap();
        assert_eq!(t.weight.len(), 953);
        assert!(t.weight.iter().all(|&w| w >= f.min_weight));
        assert_eq!(t.delta.len(), 953 * 7);
        let centre = t
            .delta
            .chunks_exact(7)
            .position(|o| o.iter().all(|&x| x == 0));
        assert!(centre.is_some(), "a unit is its own neighbour");
    }
}
