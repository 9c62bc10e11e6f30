//! Sparse max-min sigma-pi networks over population-coded fields.
//!
//! A network connects `n >= 2` fields ([`FieldSpec`]s). It has one weight per combination
//! `s = (s_1, ..., s_n)` of one unit from each field (Eq. 7-8), of which only the non-zero ones
//! are stored. Training is one-shot and Hebbian with the max operator (Eq. 6 and 20):
//!
//! ```text
//! net_s = min_m u_{m, s_m}            w_s <- max(w_s, net_s)
//! ```
//!
//! and a query (Eq. 11) constrains any subset `Q` of the fields and retrieves the others:
//!
//! ```text
//! u_{j,i} = max over s with s_j = i of  w_s * min_{m in Q} u_{m, s_m}
//! ```
//!
//! The same network answers in every direction: joints -> hand (forward) and hand -> every
//! posture that reaches it (inverse: the *solution manifold*). Nothing is averaged, so
//! elbow-up and elbow-down solutions both survive.
//!
//! # Storage layout
//!
//! The weights are an `sprs` CSR matrix ([`CsMatI<f32, u32, usize>`]):
//! - rows are the units of one *row field* (chosen in [`NetworkOptions::row_field`]);
//! - columns are the flattened units of all other fields, in field order, row-major (the first
//!   of the other fields varies slowest): `col = sum_m s_m * stride_m`;
//! - the value is `w_s`, in `(0, 1]`; absent entries are zero weights.
//!
//! A query whose constraints include the row field touches only the rows of its active units:
//! its cost is proportional to the weights of those rows, not to the network. Pick as row field
//! the field that is constrained in the hot query (for a kinematics skill, the hand field, so
//! that the inverse query is fast). For a two-field network, [`Layout::Both`] also keeps the
//! transposed copy (CSC), so that queries constraining the other field are fast too, at twice
//! the memory. Any other query scans all weights once.
//!
//! Training never materialises the full weight space: samples are encoded sparsely, grouped by
//! active row unit, and each row is accumulated in a buffer over the columns and then
//! compressed; memory is proportional to the non-zero weights plus the encoded samples.
//!
//! ```
//! use skillfield_population::{Dim, FieldSpec};
//! use skillfield_sigmapi::{Given, NetworkOptions, SigmaPi};
//! let x = FieldSpec::new("x", vec![Dim::new("x", -2.0, 2.0, 41)], 0.65, 1e-3)?;
//! let y = FieldSpec::new("y", vec![Dim::new("y", 0.0, 4.0, 41)], 0.65, 1e-3)?;
//! let mut net = SigmaPi::new(vec![x.clone(), y.clone()], NetworkOptions::default())?;
//! let samples: Vec<[f64; 2]> = (0..=400).map(|k| { let v = -2.0 + k as f64 / 100.0; [v, v * v] }).collect();
//! net.train(&samples)?;
//! let q = y.encode(&[1.0])?;
//! let xs = net.query(&[(1, Given::from(&q))], 0)?;   // both x = -1 and x = +1 light up
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod error;
mod samples;
mod train;

pub use error::NetError;
pub use samples::{LocalFit, SampleNet, check_within};
pub use sprs::CsMatI;

use skillfield_population::{FieldSpec, SparseActivation};

/// The weight matrix type: CSR, `f32` weights, `u32` column indices.
pub type Weights = CsMatI<f32, u32, usize>;

/// Which compressed copies of the weights a network keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Layout {
    /// Only the CSR matrix (rows = units of the row field). Least memory.
    #[default]
    RowsOnly,
    /// CSR plus its transpose (CSC); only for two-field networks. Fast queries in both
    /// directions at twice the memory.
    Both,
}

/// Construction options of a [`SigmaPi`] network.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NetworkOptions {
    /// Index of the field whose units are the rows of the weight matrix (default 0).
    pub row_field: usize,
    /// Which copies of the weights to keep (default [`Layout::RowsOnly`]).
    pub layout: Layout,
    /// Training threads; 0 means one per available core (default 0).
    pub threads: usize,
}

impl Default for NetworkOptions {
    fn default() -> Self {
        Self {
            row_field: 0,
            layout: Layout::RowsOnly,
            threads: 0,
        }
    }
}

/// An activation given to a query: sparse (as [`FieldSpec::encode`] makes it) or dense.
#[derive(Debug, Clone, Copy)]
pub enum Given<'a> {
    /// Sparse: ascending unit indices and their activations.
    Sparse(&'a SparseActivation),
    /// Dense: one activation per unit of the field.
    Dense(&'a [f32]),
}

impl<'a> From<&'a SparseActivation> for Given<'a> {
    fn from(a: &'a SparseActivation) -> Self {
        Given::Sparse(a)
    }
}
impl<'a> From<&'a [f32]> for Given<'a> {
    fn from(a: &'a [f32]) -> Self {
        Given::Dense(a)
    }
}
impl<'a> From<&'a Vec<f32>> for Given<'a> {
    fn from(a: &'a Vec<f32>) -> Self {
        Given::Dense(a.as_slice())
    }
}

impl Given<'_> {
    fn for_each_nonzero(&self, mut f: impl FnMut(usize, f32)) {
        match self {
            Given::Sparse(s) => s.iter().for_each(|(i, a)| f(i as usize, a)),
            Given::Dense(d) => {
                for (i, &a) in d.iter().enumerate() {
                    if a > 0.0 {
                        f(i, a)
                    }
                }
            }
        }
    }
    fn to_dense(self, units: usize) -> Vec<f32> {
        match self {
            Given::Sparse(s) => s.to_dense(units),
            Given::Dense(d) => d.to_vec(),
        }
    }
    /// Checks that the activation fits a field of `units` units and has no NaN.
    fn check(&self, field: &FieldSpec) -> Result<(), NetError> {
        let units = field.units();
        let bad = |i: usize| NetError::BadActivation {
            field: field.name().to_string(),
            unit: i,
        };
        match self {
            Given::Sparse(s) => {
                if let Some(&last) = s.indices().last()
                    && last as usize >= units
                {
                    return Err(NetError::ActivationLength {
                        field: field.name().to_string(),
                        expected: units,
                        got: last as usize + 1,
                    });
                }
                if let Some(k) = s.values().iter().position(|a| !a.is_finite()) {
                    return Err(bad(s.indices()[k] as usize));
                }
            }
            Given::Dense(d) => {
                if d.len() != units {
                    return Err(NetError::ActivationLength {
                        field: field.name().to_string(),
                        expected: units,
                        got: d.len(),
                    });
                }
                if let Some(k) = d.iter().position(|a| !a.is_finite()) {
                    return Err(bad(k));
                }
            }
        }
        Ok(())
    }
}

/// Size statistics of a network's weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stats {
    /// Stored (non-zero) weights.
    pub nnz: usize,
    /// All possible weights: the product of the fields' unit counts.
    pub possible: u128,
    /// `nnz / possible`.
    pub fraction: f64,
    /// Bytes of the CSR matrix (index pointers, column indices, weights).
    pub weight_bytes: usize,
    /// Bytes of the transposed copy ([`Layout::Both`]), else 0.
    pub transpose_bytes: usize,
}

impl Stats {
    /// All bytes held for the weights.
    pub fn total_bytes(&self) -> usize {
        self.weight_bytes + self.transpose_bytes
    }
}

/// What one call of [`SigmaPi::train`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrainReport {
    /// Samples used.
    pub samples: usize,
    /// Non-zero weights before the call.
    pub nnz_before: usize,
    /// Non-zero weights after the call.
    pub nnz_after: usize,
    /// Weights that grew (new or larger); 0 means the data taught the network nothing new.
    pub updated: usize,
}

/// A sparse max-min sigma-pi network (module docs describe the model and the layout).
#[derive(Debug, Clone)]
pub struct SigmaPi {
    fields: Vec<FieldSpec>,
    options: NetworkOptions,
    /// The fields other than the row field, in field order: the column fields.
    col_fields: Vec<usize>,
    /// Stride of each column field in the flattened column index (parallel to `col_fields`).
    col_strides: Vec<usize>,
    weights: Weights,
    transpose: Option<Weights>,
}

impl SigmaPi {
    /// An empty (untrained) network over `fields`.
    pub fn new(fields: Vec<FieldSpec>, options: NetworkOptions) -> Result<Self, NetError> {
        let empty = Weights::empty(sprs::CompressedStorage::CSR, 0);
        let mut net = Self::with_weights_unchecked(fields, options, empty)?;
        let (rows, cols) = net.shape();
        net.weights = Weights::new((rows, cols), vec![0; rows + 1], vec![], vec![]);
        net.rebuild_transpose();
        Ok(net)
    }

    /// A network from stored weights (e.g. read from a skill file). The matrix must have the
    /// shape the fields and options imply, sorted column indices and weights in `(0, 1]`.
    pub fn from_weights(
        fields: Vec<FieldSpec>,
        options: NetworkOptions,
        weights: Weights,
    ) -> Result<Self, NetError> {
        let mut net = Self::with_weights_unchecked(fields, options, weights)?;
        let shape = net.shape();
        if !net.weights.is_csr() || net.weights.shape() != shape {
            return Err(NetError::WeightShape {
                expected: shape,
                got: net.weights.shape(),
            });
        }
        if let Some(w) = net
            .weights
            .data()
            .iter()
            .find(|w| !(**w > 0.0 && **w <= 1.0))
        {
            return Err(NetError::WeightRange { weight: *w });
        }
        net.rebuild_transpose();
        Ok(net)
    }

    fn with_weights_unchecked(
        fields: Vec<FieldSpec>,
        options: NetworkOptions,
        weights: Weights,
    ) -> Result<Self, NetError> {
        if fields.len() < 2 {
            return Err(NetError::TooFewFields { got: fields.len() });
        }
        for (k, f) in fields.iter().enumerate() {
            if fields[..k].iter().any(|g| g.name() == f.name()) {
                return Err(NetError::DuplicateField {
                    name: f.name().to_string(),
                });
            }
        }
        if options.row_field >= fields.len() {
            return Err(NetError::NoSuchField {
                index: options.row_field,
                fields: fields.len(),
            });
        }
        if options.layout == Layout::Both && fields.len() != 2 {
            return Err(NetError::TransposeNeedsTwoFields { got: fields.len() });
        }
        let col_fields: Vec<usize> = (0..fields.len())
            .filter(|&k| k != options.row_field)
            .collect();
        let mut col_strides = vec![1usize; col_fields.len()];
        let mut cols: u64 = 1;
        for (pos, &k) in col_fields.iter().enumerate().rev() {
            col_strides[pos] = cols as usize;
            cols = cols.saturating_mul(fields[k].units() as u64);
        }
        if cols > u32::MAX as u64 {
            return Err(NetError::TooManyColumns { columns: cols });
        }
        Ok(Self {
            fields,
            options,
            col_fields,
            col_strides,
            weights,
            transpose: None,
        })
    }

    fn rebuild_transpose(&mut self) {
        self.transpose =
            (self.options.layout == Layout::Both).then(|| self.weights.to_other_storage());
    }

    /// The fields, in order.
    pub fn fields(&self) -> &[FieldSpec] {
        &self.fields
    }
    /// The construction options.
    pub fn options(&self) -> &NetworkOptions {
        &self.options
    }
    /// Index of the field named `name`.
    pub fn field_index(&self, name: &str) -> Option<usize> {
        self.fields.iter().position(|f| f.name() == name)
    }
    /// (rows, columns) of the weight matrix.
    pub fn shape(&self) -> (usize, usize) {
        let rows = self.fields[self.options.row_field].units();
        let cols = self
            .col_fields
            .iter()
            .map(|&k| self.fields[k].units())
            .product();
        (rows, cols)
    }
    /// The CSR weight matrix (layout in the module docs).
    pub fn weights(&self) -> &Weights {
        &self.weights
    }
    /// The weight matrix, taking the network apart (no copy of the weights).
    pub fn into_weights(self) -> Weights {
        self.weights
    }
    /// The total number of values in one training sample: the sum of the fields' dimensions.
    pub fn sample_len(&self) -> usize {
        self.fields.iter().map(|f| f.ndim()).sum()
    }

    /// Weight `w_s` for one unit per field (`units[k]` is a unit of field `k`); 0 when absent.
    pub fn weight(&self, units: &[usize]) -> f32 {
        if units.len() != self.fields.len()
            || units.iter().zip(&self.fields).any(|(&u, f)| u >= f.units())
        {
            return 0.0;
        }
        let col: usize = self
            .col_fields
            .iter()
            .zip(&self.col_strides)
            .map(|(&k, &st)| units[k] * st)
            .sum();
        self.weights
            .get(units[self.options.row_field], col)
            .copied()
            .unwrap_or(0.0)
    }

    /// Size statistics.
    pub fn stats(&self) -> Stats {
        let bytes = |m: &Weights| {
            m.indptr().len() * size_of::<usize>()
                + std::mem::size_of_val(m.indices())
                + std::mem::size_of_val(m.data())
        };
        let possible: u128 = self.fields.iter().map(|f| f.units() as u128).product();
        let nnz = self.weights.nnz();
        Stats {
            nnz,
            possible,
            fraction: nnz as f64 / possible as f64,
            weight_bytes: bytes(&self.weights),
            transpose_bytes: self.transpose.as_ref().map_or(0, bytes),
        }
    }

    /// One-shot max training (Eq. 6 and 20) on `samples`; each sample holds the values of all
    /// fields in field order (`sample_len` numbers, e.g. `[theta1, theta2, x, y]`).
    ///
    /// For every sample every field is encoded (Eq. 1-2) and every weight whose units are all
    /// active is raised to `min_m u_{m, s_m}` if that is larger. Training is order independent
    /// and idempotent: the same samples in any order, once or many times, give bitwise the same
    /// weights.
    pub fn train<S: AsRef<[f64]>>(&mut self, samples: &[S]) -> Result<TrainReport, NetError> {
        self.train_with_progress(samples, &|_, _| {})
    }

    /// [`SigmaPi::train`], calling `progress(rows_done, rows)` as rows of the weight matrix
    /// are learned (from the training threads).
    pub fn train_with_progress<S: AsRef<[f64]>>(
        &mut self,
        samples: &[S],
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<TrainReport, NetError> {
        let batch = train::train_batch(self, samples, progress)?;
        let nnz_before = self.weights.nnz();
        let (merged, updated) = if nnz_before == 0 {
            let n = batch.nnz();
            (batch, n)
        } else {
            train::merge_max(&self.weights, &batch)
        };
        self.weights = merged;
        self.rebuild_transpose();
        Ok(TrainReport {
            samples: samples.len(),
            nnz_before,
            nnz_after: self.weights.nnz(),
            updated,
        })
    }

    fn check_query(&self, given: &[(usize, Given<'_>)], want: usize) -> Result<(), NetError> {
        let n = self.fields.len();
        if given.is_empty() {
            return Err(NetError::NothingGiven);
        }
        for (k, (f, act)) in given.iter().enumerate() {
            if *f >= n {
                return Err(NetError::NoSuchField {
                    index: *f,
                    fields: n,
                });
            }
            if given[..k].iter().any(|(g, _)| g == f) {
                return Err(NetError::GivenTwice {
                    field: self.fields[*f].name().to_string(),
                });
            }
            act.check(&self.fields[*f])?;
        }
        if want >= n {
            return Err(NetError::NoSuchField {
                index: want,
                fields: n,
            });
        }
        if given.iter().any(|(f, _)| *f == want) {
            return Err(NetError::WantGiven {
                field: self.fields[want].name().to_string(),
            });
        }
        Ok(())
    }

    /// Eq. 11: retrieves the activation of field `want` given activations of the fields in
    /// `given` (pairs of field index and activation). Returns one activation per unit of
    /// `want`, in `[0, 1]`.
    pub fn query(&self, given: &[(usize, Given<'_>)], want: usize) -> Result<Vec<f32>, NetError> {
        let mut out = vec![0.0; self.fields.get(want).map_or(0, FieldSpec::units)];
        self.query_into(given, want, &mut out)?;
        Ok(out)
    }

    /// [`SigmaPi::query`] into `out` (length: units of `want`), which it overwrites.
    pub fn query_into(
        &self,
        given: &[(usize, Given<'_>)],
        want: usize,
        out: &mut [f32],
    ) -> Result<(), NetError> {
        self.check_query(given, want)?;
        let want_units = self.fields[want].units();
        if out.len() != want_units {
            return Err(NetError::ActivationLength {
                field: self.fields[want].name().to_string(),
                expected: want_units,
                got: out.len(),
            });
        }
        out.fill(0.0);
        let row = self.options.row_field;
        let n = self.fields.len();

        // Fast paths for two-field networks: one field given, the other wanted.
        if n == 2 && given.len() == 1 {
            let (f, act) = given[0];
            if f == row {
                // Rows of the active units: out[c] = max(out[c], w * u_r).
                act.for_each_nonzero(|r, ur| {
                    let range = self.weights.indptr().outer_inds_sz(r);
                    let cols = &self.weights.indices()[range.clone()];
                    let ws = &self.weights.data()[range];
                    for (&c, &w) in cols.iter().zip(ws) {
                        let slot = &mut out[c as usize];
                        *slot = slot.max(w * ur);
                    }
                });
                return Ok(());
            }
            if let Some(t) = &self.transpose {
                act.for_each_nonzero(|c, uc| {
                    let range = t.indptr().outer_inds_sz(c);
                    let rows = &t.indices()[range.clone()];
                    let ws = &t.data()[range];
                    for (&r, &w) in rows.iter().zip(ws) {
                        let slot = &mut out[r as usize];
                        *slot = slot.max(w * uc);
                    }
                });
                return Ok(());
            }
        }

        // General path. Column-field constraints are looked up per weight, so make them dense.
        let col_given: Vec<(usize, Vec<f32>)> = given
            .iter()
            .filter(|(f, _)| *f != row)
            .map(|(f, act)| {
                let pos = self.col_pos(*f);
                (pos, act.to_dense(self.fields[*f].units()))
            })
            .collect();
        let want_pos = (want != row).then(|| self.col_pos(want));
        let col_units: Vec<usize> = self
            .col_fields
            .iter()
            .map(|&k| self.fields[k].units())
            .collect();
        let unit_of =
            |c: usize, pos: usize| -> usize { (c / self.col_strides[pos]) % col_units[pos] };
        let mut visit_row = |r: usize, ur: f32| {
            let range = self.weights.indptr().outer_inds_sz(r);
            let cols = &self.weights.indices()[range.clone()];
            let ws = &self.weights.data()[range];
            'weights: for (&c, &w) in cols.iter().zip(ws) {
                let c = c as usize;
                let mut g = ur;
                for (pos, dense) in &col_given {
                    g = g.min(dense[unit_of(c, *pos)]);
                    if g <= 0.0 {
                        continue 'weights;
                    }
                }
                let target = match want_pos {
                    Some(p) => unit_of(c, p),
                    None => r,
                };
                let slot = &mut out[target];
                *slot = slot.max(w * g);
            }
        };
        match given.iter().find(|(f, _)| *f == row) {
            Some((_, act)) => act.for_each_nonzero(&mut visit_row),
            // The row field is free: scan every row (`u_r` does not enter the min).
            None => (0..self.shape().0).for_each(|r| visit_row(r, f32::INFINITY)),
        }
        Ok(())
    }

    /// Eq. 18, the gradient query used to refine a motor command.
    ///
    /// `target` and `observed` are activations of field `field` (e.g. the hand field at the
    /// target `x*` and at the observed hand position `x`); their difference
    /// `du_x = u_x(x*) - u_x(x)` is signed, and Eq. 11 is defined for non-negative activations,
    /// so each part is queried on its own: the result on field `want` is
    ///
    /// ```text
    /// du_want,i = gate_i * (Q_i(u_x(x*)) - Q_i(u_x(x)))
    /// ```
    ///
    /// where `Q` is the Eq. 11 query given `field` and `gate` is the DNF output on `want` (the
    /// selected solution). Units of the selected peak that are more strongly associated with the
    /// target than with the observed value get a positive change; moving the readout (Eq. 17)
    /// along it is a gradient step toward the target.
    pub fn gradient(
        &self,
        field: usize,
        target: Given<'_>,
        observed: Given<'_>,
        want: usize,
        gate: &[f32],
    ) -> Result<Vec<f32>, NetError> {
        let mut toward = self.query(&[(field, target)], want)?;
        let from = self.query(&[(field, observed)], want)?;
        if gate.len() != toward.len() {
            return Err(NetError::ActivationLength {
                field: self.fields[want].name().to_string(),
                expected: toward.len(),
                got: gate.len(),
            });
        }
        for ((t, f), g) in toward.iter_mut().zip(&from).zip(gate) {
            *t = g * (*t - f);
        }
        Ok(toward)
    }

    /// Position of field `f` among the column fields.
    fn col_pos(&self, f: usize) -> usize {
        self.col_fields
            .iter()
            .position(|&k| k == f)
            .expect("field is a column field")
    }
}
