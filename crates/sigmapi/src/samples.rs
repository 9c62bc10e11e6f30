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
//! activation `g`, re-encoding them at query time: [`SampleNet`] keeps the samples (`f64`, as
//! they were babbled) and, per field, the samples bucketed by their nearest unit. Memory is
//! `8 x values` per sample plus 8 bytes per sample and 4 per unit of each field's index,
//! whatever the fields' sizes: the weights of a 7-joint network (a sample's encoding touches
//! about 4^7 joint units times 4^3 hand units) would not fit in memory at all.
//!
//! Because multiplying by `g_r >= 0` and rounding are monotone, the maximum over samples of
//! the rounded products equals the rounded product of the maximum: the answers are the
//! trained [`crate::SigmaPi`] network's bit for bit (tested).

use crate::{Given, NetError};
use skillfield_population::{FieldSpec, SparseActivation};

/// A two-field max-min network stored as its samples, indexed by each field's nearest unit.
#[derive(Debug, Clone)]
pub struct SampleNet {
    fields: [FieldSpec; 2],
    /// Samples, row-major: the values of field 0, then of field 1.
    values: Vec<f64>,
    /// Per field: sample ids bucketed by their nearest unit (`ptr` has units + 1 entries).
    index: [Bucketed; 2],
}

#[derive(Debug, Clone, Default)]
struct Bucketed {
    ptr: Vec<u32>,
    ids: Vec<u32>,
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

    /// Bytes of the samples and the indices.
    pub fn bytes(&self) -> usize {
        8 * self.values.len()
            + self
                .index
                .iter()
                .map(|b| 4 * (b.ptr.len() + b.ids.len()))
                .sum::<usize>()
    }

    /// Learns `samples` (Eq. 20: the weights they imply are the max over all samples so far).
    /// Each sample is the values of field 0 then field 1; every value is checked as training
    /// checks it.
    ///
    /// # Errors
    /// [`NetError::SampleLength`] or [`NetError::Encode`], naming the sample; nothing is
    /// learned then.
    pub fn train<S: AsRef<[f64]>>(&mut self, samples: &[S]) -> Result<(), NetError> {
        let n = self.sample_len();
        let d0 = self.fields[0].ndim();
        for (t, s) in samples.iter().enumerate() {
            let s = s.as_ref();
            if s.len() != n {
                return Err(NetError::SampleLength {
                    sample: t,
                    expected: n,
                    got: s.len(),
                });
            }
            for (f, part) in self.fields.iter().zip([&s[..d0], &s[d0..]]) {
                f.check_value(part)
                    .map_err(|source| NetError::Encode { sample: t, source })?;
            }
        }
        if self.samples() + samples.len() > u32::MAX as usize {
            return Err(NetError::TooManySamples);
        }
        for s in samples {
            self.values.extend_from_slice(s.as_ref());
        }
        self.reindex();
        Ok(())
    }

    fn reindex(&mut self) {
        let n = self.sample_len();
        let d0 = self.fields[0].ndim();
        let count = self.samples();
        for (k, f) in self.fields.iter().enumerate() {
            let units = f.units();
            let (off, len) = if k == 0 { (0, d0) } else { (d0, n - d0) };
            let nearest: Vec<u32> = (0..count)
                .map(|p| nearest_unit(f, &self.values[p * n + off..p * n + off + len]))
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
            self.index[k] = Bucketed { ptr, ids };
        }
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
        for k in given.iter().map(|(k, _)| *k).chain([want]) {
            if k >= 2 {
                return Err(NetError::NoSuchField {
                    index: k,
                    fields: 2,
                });
            }
        }
        let (f, act) = match given {
            [] => return Err(NetError::NothingGiven),
            [one] => *one,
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
        act.check(&self.fields[f])?;
        let (gf, wf) = (&self.fields[f], &self.fields[want]);
        let g = act.to_dense(gf.units());
        let mut out = vec![0.0f32; wf.units()];
        let n = self.sample_len();
        let d0 = self.fields[0].ndim();
        let part = |p: usize, k: usize| -> &[f64] {
            let s = &self.values[p * n..(p + 1) * n];
            if k == 0 { &s[..d0] } else { &s[d0..] }
        };
        // The buckets whose samples can touch `g`: within the encoding's radius of its units.
        let cells = touching(gf, &g);
        let (mut eg, mut ew) = (SparseActivation::default(), SparseActivation::default());
        let idx = &self.index[f];
        for cell in cells {
            let (a, b) = (idx.ptr[cell] as usize, idx.ptr[cell + 1] as usize);
            for &p in &idx.ids[a..b] {
                let p = p as usize;
                // Checked when trained: the encodings cannot fail.
                if gf.encode_into(part(p, f), &mut eg).is_err() {
                    continue;
                }
                let mut any = false;
                for (r, er) in eg.iter() {
                    any |= g[r as usize] > 0.0 && er > 0.0;
                }
                if !any || wf.encode_into(part(p, want), &mut ew).is_err() {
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
}

/// The unit nearest to `x` (each coordinate rounded to the grid and clamped into it).
fn nearest_unit(f: &FieldSpec, x: &[f64]) -> u32 {
    let coords: Vec<usize> = f
        .value_to_grid(x)
        .iter()
        .zip(f.dims())
        .map(|(p, d)| {
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let k = p.round().clamp(0.0, (d.units - 1) as f64) as usize;
            k
        })
        .collect();
    let flat = f.flat_index(&coords).expect("clamped into the grid");
    #[allow(clippy::cast_possible_truncation)] // a field's units fit u32 (FieldSpec checks)
    let flat = flat as u32;
    flat
}

/// The units of `f` within the encoding's radius (rounded up, per dimension) of a unit where
/// `g > 0`, ascending: a sample whose nearest unit is elsewhere activates no unit of `g`.
fn touching(f: &FieldSpec, g: &[f32]) -> Vec<usize> {
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let r = f.radius().ceil() as usize;
    let dims: Vec<usize> = f.dims().iter().map(|d| d.units).collect();
    let mut mark = std::collections::BTreeSet::new();
    for (i, &v) in g.iter().enumerate() {
        if v <= 0.0 {
            continue;
        }
        let at = f.unit_coords(i);
        let lo: Vec<usize> = at.iter().map(|&a| a.saturating_sub(r)).collect();
        let hi: Vec<usize> = at
            .iter()
            .zip(&dims)
            .map(|(&a, &n)| (a + r).min(n - 1))
            .collect();
        // An odometer over the box lo..=hi.
        let mut c = lo.clone();
        'walk: loop {
            mark.insert(f.flat_index(&c).expect("inside the grid"));
            let mut d = c.len();
            loop {
                if d == 0 {
                    break 'walk;
                }
                d -= 1;
                if c[d] < hi[d] {
                    c[d] += 1;
                    break;
                }
                c[d] = lo[d];
            }
        }
    }
    mark.into_iter().collect()
}
