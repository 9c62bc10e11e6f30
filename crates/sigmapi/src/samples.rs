//! The same max-min network stored as its samples instead of its weights.
//!
//! A two-field network's weight is the largest min-product any sample gives it (Eq. 20):
//! `w_(r,c) = max_p min(e_0(p)_r, e_1(p)_c)`, with `e_m(p)` the encoding of sample `p` on
//! field `m` (Eq. 1-2). A query (Eq. 11) given field 0 is then
//!
//! ```text
//! u_1,c = max_r w_(r,c) g_r = max_p max_r min(e_0(p)_r, e_1(p)_c) g_r
//! ```
//!
//! so it can be answered from the samples whose encoding on the given field touches the given
//! activation `g`, re-encoding them at query time: [`SampleNet`] keeps the samples (as `f32`)
//! and, per field, the samples bucketed by their nearest unit. Memory is `4 x values` per
//! sample plus 8 bytes per sample and 4 per unit of each field's index, whatever the fields'
//! sizes: the weights of a 7-joint network (a sample's encoding touches about 4^7 joint units
//! times 4^3 hand units) would not fit in memory at all.
//!
//! Because multiplying by `g_r >= 0` and rounding are monotone, the maximum over samples of
//! the rounded products equals the rounded product of the maximum: the answers are those of
//! the trained [`crate::SigmaPi`] network on the stored samples, bit for bit (tested).
//!
//! Two queries make it fast where the weights cannot exist:
//! - [`SampleNet::query_above`] answers only the units at or above a floor, exactly: a term
//!   `min(e_0(p)_r, e_1(p)_c) g_r` reaches the floor only where each factor does, so only the
//!   strong units of each sample's encodings are visited (at 7 joints a few dozen of its 4^7).
//!   What a skill sends the arbiter needs no more: Eq. 19's plateau ignores the weak units.
//! - [`SampleNet::local_fit`] is the network's local linear model at a value of one field:
//!   a weighted least-squares fit of the other field over the samples near it, where the
//!   weights' forward query would cost a scan of millions of samples' encodings.

use crate::{Given, NetError};
use nalgebra::{DMatrix, DVector};
use skillfield_population::{FieldSpec, SparseActivation};

/// A two-field max-min network stored as its samples, indexed by each field's nearest unit.
#[derive(Debug, Clone)]
pub struct SampleNet {
    fields: [FieldSpec; 2],
    /// Samples, row-major: the values of field 0, then of field 1, as `f32`.
    values: Vec<f32>,
    /// Per field: sample ids bucketed by their nearest unit (`ptr` has units + 1 entries).
    index: [Bucketed; 2],
}

#[derive(Debug, Clone, Default)]
struct Bucketed {
    ptr: Vec<u32>,
    ids: Vec<u32>,
    /// The farthest any sample lies from its nearest unit in one dimension (grid steps, at
    /// most 1/2; about 0 for samples babbled on the unit centres).
    slack: f64,
}

/// The local linear model of one field as a function of the other ([`SampleNet::local_fit`]),
/// in the fields' own units.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalFit {
    /// The fitted value of the predicted field at the given value.
    pub value: Vec<f64>,
    /// Row-major `m x n` (`m` predicted dimensions, `n` given ones): `slope[k * n + i]` is
    /// d(predicted k) / d(given i).
    pub slope: Vec<f64>,
    /// Samples the fit used.
    pub samples: usize,
}

impl SampleNet {
    /// A network over the two fields with no samples.
    ///
    /// # Errors
    /// [`NetError::Fields`] unless exactly two fields are given.
    pub fn new(fields: Vec<FieldSpec>) -> Result<Self, NetError> {
        let [a, b]: [FieldSpec; 2] = fields
            .try_into()
            .map_err(|f: Vec<FieldSpec>| NetError::Fields(f.len()))?;
        let mut net = Self {
            fields: [a, b],
            values: Vec::new(),
            index: [Bucketed::default(), Bucketed::default()],
        };
        net.reindex();
        Ok(net)
    }

    /// The fields.
    pub fn fields(&self) -> &[FieldSpec] {
        &self.fields
    }

    /// Values per sample (both fields' dimensions).
    pub fn sample_len(&self) -> usize {
        self.fields[0].ndim() + self.fields[1].ndim()
    }

    /// Samples stored.
    pub fn samples(&self) -> usize {
        self.values.len() / self.sample_len()
    }

    /// Sample `p` as stored (rounded to `f32`), field 0's values then field 1's; `None` past
    /// the last sample.
    pub fn sample(&self, p: usize) -> Option<Vec<f64>> {
        let n = self.sample_len();
        self.values
            .get(p * n..(p + 1) * n)
            .map(|s| s.iter().map(|&v| f64::from(v)).collect())
    }

    /// The stored values, row-major (what a skill file keeps).
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// Bytes of the samples and the indices.
    pub fn bytes(&self) -> usize {
        4 * self.values.len()
            + self
                .index
                .iter()
                .map(|b| 4 * (b.ptr.len() + b.ids.len()))
                .sum::<usize>()
    }

    /// Learns `samples` (Eq. 20: the weights they imply are the max over all samples so far).
    /// Each sample is the values of field 0 then field 1, stored as `f32`; every value is
    /// checked as training checks it.
    ///
    /// # Errors
    /// [`NetError::SampleLength`] or [`NetError::Encode`], naming the sample; nothing is
    /// learned then.
    pub fn train<S: AsRef<[f64]>>(&mut self, samples: &[S]) -> Result<(), NetError> {
        self.train_with_progress(samples, &|_, _| {})
    }

    /// [`SampleNet::train`], calling `progress(done, total)` now and then while it checks the
    /// samples.
    ///
    /// # Errors
    /// As [`SampleNet::train`].
    pub fn train_with_progress<S: AsRef<[f64]>>(
        &mut self,
        samples: &[S],
        progress: &dyn Fn(usize, usize),
    ) -> Result<(), NetError> {
        let n = self.sample_len();
        let d0 = self.fields[0].ndim();
        if self.samples() + samples.len() > u32::MAX as usize {
            return Err(NetError::TooManySamples);
        }
        let mut rounded = vec![0.0f64; n];
        let start = self.values.len();
        self.values.reserve(samples.len() * n);
        for (t, s) in samples.iter().enumerate() {
            let s = s.as_ref();
            if s.len() != n {
                self.values.truncate(start);
                return Err(NetError::SampleLength {
                    sample: t,
                    expected: n,
                    got: s.len(),
                });
            }
            for (r, &v) in rounded.iter_mut().zip(s) {
                #[allow(clippy::cast_possible_truncation)] // stored as f32, by design
                let v32 = v as f32;
                *r = f64::from(v32);
            }
            for (f, part) in self.fields.iter().zip([&rounded[..d0], &rounded[d0..]]) {
                if let Err(source) = f.check_value(part) {
                    self.values.truncate(start);
                    return Err(NetError::Encode { sample: t, source });
                }
            }
            #[allow(clippy::cast_possible_truncation)] // stored as f32, by design
            self.values.extend(s.iter().map(|&v| v as f32));
            if t % 65_536 == 0 {
                progress(t, samples.len());
            }
        }
        self.reindex();
        progress(samples.len(), samples.len());
        Ok(())
    }

    /// Rebuilds a network from stored values (row-major, as [`SampleNet::values`] gives them).
    ///
    /// # Errors
    /// [`NetError::Fields`] unless two fields; [`NetError::SampleLength`] when the values are
    /// not whole samples; [`NetError::Encode`] naming a sample that is not finite.
    pub fn from_values(fields: Vec<FieldSpec>, values: Vec<f32>) -> Result<Self, NetError> {
        let mut net = Self::new(fields)?;
        let n = net.sample_len();
        if !values.len().is_multiple_of(n) {
            return Err(NetError::SampleLength {
                sample: values.len() / n,
                expected: n,
                got: values.len() % n,
            });
        }
        if values.len() / n > u32::MAX as usize {
            return Err(NetError::TooManySamples);
        }
        let d0 = net.fields[0].ndim();
        let mut x = vec![0.0f64; n];
        for (t, s) in values.chunks_exact(n).enumerate() {
            for (a, &v) in x.iter_mut().zip(s) {
                *a = f64::from(v);
            }
            for (f, part) in net.fields.iter().zip([&x[..d0], &x[d0..]]) {
                f.check_value(part)
                    .map_err(|source| NetError::Encode { sample: t, source })?;
            }
        }
        net.values = values;
        net.reindex();
        Ok(net)
    }

    fn reindex(&mut self) {
        let n = self.sample_len();
        let d0 = self.fields[0].ndim();
        let count = self.samples();
        let mut x = Vec::with_capacity(n);
        for (k, f) in self.fields.iter().enumerate() {
            let units = f.units();
            let (off, len) = if k == 0 { (0, d0) } else { (d0, n - d0) };
            let mut slack = 0.0f64;
            let nearest: Vec<u32> = (0..count)
                .map(|p| {
                    x.clear();
                    x.extend(
                        self.values[p * n + off..p * n + off + len]
                            .iter()
                            .map(|&v| f64::from(v)),
                    );
                    let (u, off) = nearest_unit(f, &x);
                    slack = slack.max(off);
                    u
                })
                .collect();
            let mut ptr = vec![0u32; units + 1];
            for &u in &nearest {
                ptr[u as usize + 1] += 1;
            }
            for u in 0..units {
                ptr[u + 1] += ptr[u];
            }
            let mut fill = ptr.clone();
            let mut ids = vec![0u32; count];
            for (p, &u) in nearest.iter().enumerate() {
                let slot = &mut fill[u as usize];
                #[allow(clippy::cast_possible_truncation)] // count fits u32 (checked in train)
                {
                    ids[*slot as usize] = p as u32;
                }
                *slot += 1;
            }
            self.index[k] = Bucketed {
                ptr,
                ids,
                slack: slack.min(0.5),
            };
        }
    }

    /// Field `k`'s part of sample `p`, as `f64`, into `out`.
    fn part_into(&self, p: usize, k: usize, out: &mut Vec<f64>) {
        let n = self.sample_len();
        let d0 = self.fields[0].ndim();
        let s = &self.values[p * n..(p + 1) * n];
        let part = if k == 0 { &s[..d0] } else { &s[d0..] };
        out.clear();
        out.extend(part.iter().map(|&v| f64::from(v)));
    }

    /// The one given field of a two-field query, checked.
    fn given_field(&self, given: &[(usize, Given<'_>)], want: usize) -> Result<usize, NetError> {
        for k in given.iter().map(|(k, _)| *k).chain([want]) {
            if k >= 2 {
                return Err(NetError::NoSuchField {
                    index: k,
                    fields: 2,
                });
            }
        }
        let f = match given {
            [] => return Err(NetError::NothingGiven),
            [one] => one.0,
            // Two given: the same field twice, or both fields, the wanted one among them.
            [(a, _), (b, _), ..] if a == b => {
                return Err(NetError::GivenTwice {
                    field: self.fields[*a].name().to_string(),
                });
            }
            [..] => {
                return Err(NetError::WantGiven {
                    field: self.fields[want].name().to_string(),
                });
            }
        };
        if f == want {
            return Err(NetError::WantGiven {
                field: self.fields[want].name().to_string(),
            });
        }
        given[0].1.check(&self.fields[f])?;
        Ok(f)
    }

    /// Eq. 11: the activation of field `want` given the activation of the other field, as
    /// [`crate::SigmaPi::query`] answers it for the same samples.
    ///
    /// # Errors
    /// [`NetError::NothingGiven`], [`NetError::NoSuchField`], [`NetError::WantGiven`], or an
    /// activation that does not fit its field; a field given twice is
    /// [`NetError::GivenTwice`], and both fields given [`NetError::WantGiven`] (a two-field
    /// network has one to give).
    pub fn query(&self, given: &[(usize, Given<'_>)], want: usize) -> Result<Vec<f32>, NetError> {
        let f = self.given_field(given, want)?;
        let (gf, wf) = (&self.fields[f], &self.fields[want]);
        let g = given[0].1.to_dense(gf.units());
        let mut out = vec![0.0f32; wf.units()];
        let strong: Vec<usize> = (0..g.len()).filter(|&i| g[i] > 0.0).collect();
        // The buckets whose samples can touch `g`: within the encoding's radius of its units.
        let cells = touching(gf, &strong, gf.radius());
        let (mut eg, mut ew) = (SparseActivation::default(), SparseActivation::default());
        let (mut xg, mut xw) = (Vec::new(), Vec::new());
        let idx = &self.index[f];
        for cell in cells {
            let (a, b) = (idx.ptr[cell] as usize, idx.ptr[cell + 1] as usize);
            for &p in &idx.ids[a..b] {
                let p = p as usize;
                self.part_into(p, f, &mut xg);
                // Checked when trained: the encodings cannot fail.
                if gf.encode_into(&xg, &mut eg).is_err() {
                    continue;
                }
                let mut any = false;
                for (r, er) in eg.iter() {
                    any |= g[r as usize] > 0.0 && er > 0.0;
                }
                self.part_into(p, want, &mut xw);
                if !any || wf.encode_into(&xw, &mut ew).is_err() {
                    continue;
                }
                for (r, er) in eg.iter() {
                    let gr = g[r as usize];
                    if gr <= 0.0 {
                        continue;
                    }
                    for (c, ec) in ew.iter() {
                        let slot = &mut out[c as usize];
                        *slot = slot.max(er.min(ec) * gr);
                    }
                }
            }
        }
        Ok(out)
    }

    /// Eq. 11 as [`SampleNet::query`], keeping only the units of `want` whose activation is at
    /// least `floor` (in `(0, 1]`): those units and their values are the full answer's, bit
    /// for bit, and nothing below the floor is computed. A term `min(e_g(p)_r, e_w(p)_c) g_r`
    /// reaches the floor only where `g_r`, `e_g(p)_r` and `e_w(p)_c` all do, so only the
    /// given units at or above it, the samples whose encoding reaches it there, and the wanted
    /// units each such sample activates at or above it are visited.
    ///
    /// # Errors
    /// As [`SampleNet::query`]; [`NetError::Floor`] for a floor outside `(0, 1]`.
    pub fn query_above(
        &self,
        given: &[(usize, Given<'_>)],
        want: usize,
        floor: f32,
    ) -> Result<SparseActivation, NetError> {
        let q = self.above(given, want, floor)?;
        let gf = &self.fields[q.f];
        let strong: Vec<usize> = q.g.iter().map(|&(i, _)| i as usize).collect();
        let reach = gf.radius_above(q.enc_floor);
        let cells = touching(gf, &strong, reach);
        // The given units' grid coordinates: a sample farther than `reach` from all of them
        // (Euclidean, in grid steps) reaches none at the floor, and is skipped before its
        // encoding is computed.
        let centres: Vec<Vec<f64>> = strong
            .iter()
            .map(|&i| gf.unit_coords(i).iter().map(|&c| c as f64).collect())
            .collect();
        let reach2 = reach * reach * (1.0 + 1e-9);
        let mut at = vec![0.0f64; gf.ndim()];
        let mut scratch = Scratch::default();
        let mut found: Vec<(u32, f32)> = Vec::new();
        let idx = &self.index[q.f];
        for cell in cells {
            let (a, b) = (idx.ptr[cell] as usize, idx.ptr[cell + 1] as usize);
            for &p in &idx.ids[a..b] {
                let p = p as usize;
                self.part_into(p, q.f, &mut scratch.xg);
                gf.value_to_grid_into(&scratch.xg, &mut at);
                let near = centres.iter().any(|c| {
                    c.iter()
                        .zip(&at)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum::<f64>()
                        <= reach2
                });
                if near {
                    self.sample_above(p, &q, &mut scratch, |_| true, &mut found);
                }
            }
        }
        Ok(max_per_unit(found))
    }

    /// [`SampleNet::query_above`] on the units `within` of `want` only (ascending, each a unit
    /// of the field): the full answer's units at or above `floor` that are in `within`, bit
    /// for bit. Only the samples whose nearest unit lies within the encoding's reach of a unit
    /// of `within` are visited, whatever the given activation: a cheap answer where the given
    /// activation covers most samples (a joint-limit target that most postures meet) but only
    /// a small set of units can matter (those of a higher-priority skill's answer, Eq. 19).
    ///
    /// # Errors
    /// As [`SampleNet::query_above`]; [`NetError::Within`] for a unit of `within` outside the
    /// field or out of order.
    pub fn query_above_within(
        &self,
        given: &[(usize, Given<'_>)],
        want: usize,
        floor: f32,
        within: &[u32],
    ) -> Result<SparseActivation, NetError> {
        let q = self.above(given, want, floor)?;
        let wf = &self.fields[want];
        check_within(wf, within)?;
        if within.is_empty() || q.g.is_empty() {
            return Ok(SparseActivation::default());
        }
        let cells = reaching(
            wf,
            within,
            wf.radius_above(q.enc_floor),
            self.index[want].slack,
        );
        let mut scratch = Scratch::default();
        let mut found: Vec<(u32, f32)> = Vec::new();
        let idx = &self.index[want];
        for cell in cells {
            let (a, b) = (idx.ptr[cell] as usize, idx.ptr[cell + 1] as usize);
            for &p in &idx.ids[a..b] {
                let p = p as usize;
                self.part_into(p, q.f, &mut scratch.xg);
                self.sample_above(
                    p,
                    &q,
                    &mut scratch,
                    |c| within.binary_search(&c).is_ok(),
                    &mut found,
                );
            }
        }
        Ok(max_per_unit(found))
    }

    /// The checked parts of an above-the-floor query: the given field, its units at or above
    /// the floor (ascending) and the floors.
    fn above(
        &self,
        given: &[(usize, Given<'_>)],
        want: usize,
        floor: f32,
    ) -> Result<Above, NetError> {
        if !(floor > 0.0 && floor <= 1.0) {
            return Err(NetError::Floor(floor));
        }
        let f = self.given_field(given, want)?;
        // The given units at or above the floor, ascending.
        let mut g: Vec<(u32, f32)> = Vec::new();
        given[0].1.for_each_nonzero(|i, v| {
            if v >= floor {
                #[allow(clippy::cast_possible_truncation)] // a field's units fit u32
                g.push((i as u32, v));
            }
        });
        g.sort_unstable_by_key(|&(i, _)| i);
        Ok(Above {
            f,
            want,
            g,
            floor,
            // Encodings are compared with the floor before their cast to f32: a hair lower
            // keeps every unit whose f32 value reaches it (the final test is exact).
            enc_floor: f64::from(floor) * (1.0 - 1e-6),
        })
    }

    /// Adds to `found` sample `p`'s terms at or above the floor on the wanted units that
    /// `keep` accepts (its given part already in `s.xg`).
    fn sample_above(
        &self,
        p: usize,
        q: &Above,
        s: &mut Scratch,
        keep: impl Fn(u32) -> bool,
        found: &mut Vec<(u32, f32)>,
    ) {
        let (gf, wf) = (&self.fields[q.f], &self.fields[q.want]);
        let floor = q.floor;
        if gf.encode_above_into(&s.xg, q.enc_floor, &mut s.eg).is_err() {
            return;
        }
        // (encoding, given) of every given unit this sample reaches at the floor.
        s.pairs.clear();
        for (r, er) in s.eg.iter() {
            if er < floor {
                continue;
            }
            if let Ok(k) = q.g.binary_search_by_key(&r, |&(i, _)| i) {
                s.pairs.push((er, q.g[k].1));
            }
        }
        // A wanted unit's term is `min(er, ec) gr <= er gr`: a sample whose best `er gr` is
        // below the floor adds nothing (in f32 as below: exact), and one that does reaches it
        // only at units where `ec >= floor / gr`, so its wanted encoding is walked above that
        // (a hair lower, as `enc_floor`).
        let Some(g_best) = s
            .pairs
            .iter()
            .filter(|&&(er, gr)| er * gr >= floor)
            .map(|&(_, gr)| gr)
            .reduce(f32::max)
        else {
            return;
        };
        let w_floor = (f64::from(floor) / f64::from(g_best)).min(1.0) * (1.0 - 1e-6);
        self.part_into(p, q.want, &mut s.xw);
        if wf
            .encode_above_into(&s.xw, w_floor.max(q.enc_floor), &mut s.ew)
            .is_err()
        {
            return;
        }
        for (c, ec) in s.ew.iter() {
            if !keep(c) {
                continue;
            }
            let v = s
                .pairs
                .iter()
                .fold(0.0f32, |m, &(er, gr)| m.max(er.min(ec) * gr));
            if v >= floor {
                found.push((c, v));
            }
        }
    }

    /// The local linear model of field `1 - field` at value `x` of field `field`: a
    /// least-squares fit `y(x') ~ value + slope (x' - x)` over the samples whose value on
    /// `field` lies within 1.5 grid steps of `x` in every dimension, each weighted by the
    /// field's encoding Gaussian (Eq. 1-2, its `sigma`) of its distance to `x`, tapered to 0
    /// between 1 and 1.5 grid steps in each dimension (a smoothstep) so that the fit moves
    /// continuously with `x` as samples enter and leave the window. It is the
    /// secant of the learned mapping over about a grid step, which is what the refinement
    /// (Eq. 18's local gradient) needs of the forward prediction; it uses only the samples.
    /// `None` where fewer samples than `dims + 1` are near `x` (no association there).
    ///
    /// # Errors
    /// [`NetError::NoSuchField`] for a field other than 0 or 1, or an `x` that does not fit
    /// the field ([`NetError::Encode`] with sample 0).
    pub fn local_fit(&self, field: usize, x: &[f64]) -> Result<Option<LocalFit>, NetError> {
        if field >= 2 {
            return Err(NetError::NoSuchField {
                index: field,
                fields: 2,
            });
        }
        let (gf, other) = (&self.fields[field], 1 - field);
        gf.check_value(x)
            .map_err(|source| NetError::Encode { sample: 0, source })?;
        let at = gf.value_to_grid(x);
        let n = gf.ndim();
        let m = self.fields[other].ndim();
        let inv2s2 = 1.0 / (2.0 * gf.sigma() * gf.sigma());
        let (mut xg, mut xw) = (Vec::new(), Vec::new());
        let mut rows: Vec<(f64, Vec<f64>, Vec<f64>)> = Vec::new(); // weight, dx (grid), y
        let idx = &self.index[field];
        // The buckets within the window of `x` in every dimension (3 per dimension).
        for cell in gf.units_near_grid(&at, FIT_WINDOW) {
            let (a, b) = (idx.ptr[cell] as usize, idx.ptr[cell + 1] as usize);
            for &p in &idx.ids[a..b] {
                self.part_into(p as usize, field, &mut xg);
                let dx: Vec<f64> = gf
                    .value_to_grid(&xg)
                    .iter()
                    .zip(&at)
                    .map(|(p, a)| p - a)
                    .collect();
                let taper: f64 = dx.iter().map(|d| fit_taper(d.abs())).product();
                if taper <= 0.0 {
                    continue;
                }
                let w = taper * (-dx.iter().map(|d| d * d).sum::<f64>() * inv2s2).exp();
                self.part_into(p as usize, other, &mut xw);
                rows.push((w, dx, xw.clone()));
            }
        }
        if rows.len() < n + 1 {
            return Ok(None);
        }
        // Weighted normal equations over [1, dx]: (X^T W X) beta = X^T W Y.
        let mut xtx = DMatrix::<f64>::zeros(n + 1, n + 1);
        let mut xty = DMatrix::<f64>::zeros(n + 1, m);
        let mut row = DVector::<f64>::zeros(n + 1);
        for (w, dx, y) in &rows {
            row[0] = 1.0;
            for (i, d) in dx.iter().enumerate() {
                row[i + 1] = *d;
            }
            xtx.ger(*w, &row, &row, 1.0);
            for (k, yk) in y.iter().enumerate() {
                for i in 0..=n {
                    xty[(i, k)] += w * row[i] * yk;
                }
            }
        }
        // A little ridge on the slopes keeps a direction without spread (a field's border)
        // solvable: its slope is then 0.
        let ridge = 1e-9 * (1.0 + xtx.trace());
        for i in 1..=n {
            xtx[(i, i)] += ridge;
        }
        let Some(chol) = xtx.cholesky() else {
            return Ok(None);
        };
        let beta = chol.solve(&xty);
        let spacing: Vec<f64> = gf.dims().iter().map(|d| d.spacing()).collect();
        let value = (0..m).map(|k| beta[(0, k)]).collect();
        let mut slope = vec![0.0; m * n];
        for k in 0..m {
            for i in 0..n {
                // Per grid step of the given field, to its own units.
                slope[k * n + i] = beta[(i + 1, k)] / spacing[i];
            }
        }
        Ok(Some(LocalFit {
            value,
            slope,
            samples: rows.len(),
        }))
    }
}

/// The local fit's window: samples within this many grid steps of `x` in every dimension.
const FIT_WINDOW: f64 = 1.5;
/// Within this many grid steps (in a dimension) a sample has its full weight in the fit.
const FIT_FLAT: f64 = 1.0;

/// The local fit's taper of a sample `d` grid steps from `x` in one dimension: 1 within one
/// grid step, 0 from 1.5 on, a smoothstep between. Without it the fit jumped where a joint
/// crossed half a grid step: grid-babbled samples sit on the unit centres, so a whole layer
/// of them (0.07 of the centre's Gaussian weight each) entered the window on one side as
/// another left it on the other, and the fit's value moved by millimetres at a still posture.
fn fit_taper(d: f64) -> f64 {
    if d <= FIT_FLAT {
        1.0
    } else if d >= FIT_WINDOW {
        0.0
    } else {
        let t = (FIT_WINDOW - d) / (FIT_WINDOW - FIT_FLAT);
        t * t * (3.0 - 2.0 * t)
    }
}

/// The unit nearest to `x` (each coordinate rounded to the grid and clamped into it), and how
/// far `x` lies from it in the farthest dimension (grid steps).
fn nearest_unit(f: &FieldSpec, x: &[f64]) -> (u32, f64) {
    let mut off = 0.0f64;
    let coords: Vec<usize> = f
        .value_to_grid(x)
        .iter()
        .zip(f.dims())
        .map(|(p, d)| {
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let k = p.round().clamp(0.0, (d.units - 1) as f64) as usize;
            off = off.max((p - k as f64).abs());
            k
        })
        .collect();
    let flat = f.flat_index(&coords).expect("clamped into the grid");
    #[allow(clippy::cast_possible_truncation)] // a field's units fit u32 (FieldSpec checks)
    let flat = flat as u32;
    (flat, off)
}

/// Checks that `within` lists units of field `f` in ascending order, as
/// [`SampleNet::query_above_within`] takes them.
///
/// # Errors
/// [`NetError::Within`] naming the first unit outside the field or out of order.
pub fn check_within(f: &FieldSpec, within: &[u32]) -> Result<(), NetError> {
    let units = f.units();
    let bad = within
        .iter()
        .enumerate()
        .find(|&(k, &u)| u as usize >= units || (k > 0 && within[k - 1] >= u));
    match bad {
        Some((at, &unit)) => Err(NetError::Within {
            field: f.name().to_string(),
            units,
            unit,
            at,
        }),
        None => Ok(()),
    }
}

/// An above-the-floor query, checked ([`SampleNet::query_above`]).
struct Above {
    /// The given field and the wanted one.
    f: usize,
    want: usize,
    /// The given units at or above the floor and their activations, ascending.
    g: Vec<(u32, f32)>,
    floor: f32,
    /// The floor the encodings are compared with (a hair lower).
    enc_floor: f64,
}

/// One query's buffers: a sample's parts and their encodings, and its (encoding, given)
/// pairs.
#[derive(Default)]
struct Scratch {
    xg: Vec<f64>,
    xw: Vec<f64>,
    eg: SparseActivation,
    ew: SparseActivation,
    pairs: Vec<(f32, f32)>,
}

/// The max over samples per unit of `found`, ascending.
fn max_per_unit(mut found: Vec<(u32, f32)>) -> SparseActivation {
    found.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)));
    found.dedup_by_key(|u| u.0);
    SparseActivation::from_ascending(found).expect("sorted and deduplicated")
}

/// The units of `f` whose samples can lie within `radius` grid steps (Euclidean) of one of
/// `units`, ascending. A sample lies within `slack` (at most half a step) of its nearest unit
/// in every dimension, so a sample within `radius` of unit `c` has its nearest unit at an
/// offset `o` from `c` with `sum_d max(0, |o_d| - slack)^2 <= radius^2`: those offsets around
/// every unit, marked in a bitset. At 7 dimensions and a radius of one step that is 939 of the
/// 3^7 box's 2187 offsets for samples anywhere, and 15 (the unit and its 14 direct
/// neighbours) for samples babbled on the unit centres (`slack` about 0).
fn reaching(f: &FieldSpec, units: &[u32], radius: f64, slack: f64) -> Vec<usize> {
    let n = f.ndim();
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let k = (radius + slack).floor().max(0.0) as i64;
    let r2 = radius * radius * (1.0 + 1e-9);
    // The offsets, each as its (dimension, step) pairs off zero.
    let mut offsets: Vec<Vec<(usize, i64)>> = Vec::new();
    let side = (2 * k + 1) as usize;
    let total = side.checked_pow(n as u32).unwrap_or(usize::MAX);
    let mut o = vec![-k; n];
    for _ in 0..total {
        let d2: f64 = o
            .iter()
            .map(|&v| ((v.abs() as f64) - slack).max(0.0).powi(2))
            .sum();
        if d2 <= r2 {
            offsets.push(
                o.iter()
                    .enumerate()
                    .filter(|(_, v)| **v != 0)
                    .map(|(d, &v)| (d, v))
                    .collect(),
            );
        }
        for v in o.iter_mut() {
            if *v < k {
                *v += 1;
                break;
            }
            *v = -k;
        }
    }
    let dims: Vec<i64> = f.dims().iter().map(|d| d.units as i64).collect();
    let strides = f.strides();
    let mut marks = vec![0u64; f.units().div_ceil(64)];
    for &u in units {
        let c = f.unit_coords(u as usize);
        'offset: for off in &offsets {
            let mut at = u as i64;
            for &(d, v) in off {
                let x = c[d] as i64 + v;
                if x < 0 || x >= dims[d] {
                    continue 'offset;
                }
                at += v * strides[d] as i64;
            }
            #[allow(clippy::cast_sign_loss)]
            let at = at as usize;
            marks[at / 64] |= 1 << (at % 64);
        }
    }
    let mut cells = Vec::new();
    for (w, &bits) in marks.iter().enumerate() {
        let mut b = bits;
        while b != 0 {
            cells.push(w * 64 + b.trailing_zeros() as usize);
            b &= b - 1;
        }
    }
    cells
}

/// The units of `f` whose samples can lie within `radius` grid steps (per dimension) of one of
/// `units`: a sample at most `radius` from a unit has its nearest unit at most
/// `floor(radius + 1/2)` from it. Ascending.
fn touching(f: &FieldSpec, units: &[usize], radius: f64) -> Vec<usize> {
    let r = (radius + 0.5).floor();
    let mut mark = std::collections::BTreeSet::new();
    for &i in units {
        let at: Vec<f64> = f.unit_coords(i).iter().map(|&c| c as f64).collect();
        mark.extend(f.units_near_grid(&at, r));
    }
    mark.into_iter().collect()
}
