//! One-shot max training (Eq. 6 and 20) without materialising the weight space.
//!
//! 1. Every sample is encoded on every field (sparse).
//! 2. The row-field activations are bucketed by row unit (a counting sort), so each row knows
//!    the samples that activate it and how strongly.
//! 3. Each sample's column activation is the product of its column-field activations, with
//!    the min of the factors (Eq. 6) as value and the flattened column index as key.
//! 4. Rows are split over threads; each row accumulates `max(w, min(u_r, u_c))` (Eq. 20) over
//!    its samples in a buffer over the columns, then emits its sorted non-zero weights.
//!
//! Memory: the encoded samples plus the non-zero weights (plus one column buffer per thread).

use crate::{NetError, SigmaPi, Weights};
use skillfield_population::SparseActivation;

/// Above this many columns the row accumulator is a sorted list instead of a dense buffer.
const DENSE_COLUMNS: usize = 1 << 24;

/// Sparse column activations of all samples, in one CSR-like block.
struct ColumnActs {
    ptr: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<f32>,
}

pub(crate) fn train_batch<S: AsRef<[f64]>>(
    net: &SigmaPi,
    samples: &[S],
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Weights, NetError> {
    let (rows, ncols) = net.shape();
    let row_field = net.options.row_field;
    let want_len = net.sample_len();

    // Offsets of each field's values inside a sample.
    let mut offsets = Vec::with_capacity(net.fields.len());
    let mut off = 0;
    for f in &net.fields {
        offsets.push(off);
        off += f.ndim();
    }

    // 1-3: encode.
    let mut row_acts: Vec<SparseActivation> = Vec::with_capacity(samples.len());
    let mut colacts = ColumnActs {
        ptr: vec![0],
        cols: Vec::new(),
        vals: Vec::new(),
    };
    let mut per_field: Vec<SparseActivation> = vec![SparseActivation::default(); net.fields.len()];
    for (t, s) in samples.iter().enumerate() {
        let s = s.as_ref();
        if s.len() != want_len {
            return Err(NetError::SampleLength {
                sample: t,
                expected: want_len,
                got: s.len(),
            });
        }
        for (k, f) in net.fields.iter().enumerate() {
            f.encode_into(&s[offsets[k]..offsets[k] + f.ndim()], &mut per_field[k])
                .map_err(|source| NetError::Encode { sample: t, source })?;
        }
        row_acts.push(per_field[row_field].clone());
        push_column_product(net, &per_field, &mut colacts);
    }

    // 2: bucket (sample, activation) by row unit.
    let (bucket_ptr, bucket) = bucket_by_row(rows, &row_acts);
    drop(row_acts);

    // 4: rows in parallel, chunks balanced by the product-unit work of their samples.
    let threads = match net.options.threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
    .clamp(1, rows.max(1));
    let work = |r: usize| -> usize {
        bucket[bucket_ptr[r]..bucket_ptr[r + 1]]
            .iter()
            .map(|&(t, _)| colacts.ptr[t as usize + 1] - colacts.ptr[t as usize])
            .sum()
    };
    let bounds = balanced_bounds(rows, threads, work);

    let done = std::sync::atomic::AtomicUsize::new(0);
    let report = |rows_done: usize| {
        let total = done.fetch_add(rows_done, std::sync::atomic::Ordering::Relaxed) + rows_done;
        progress(total, rows);
    };
    let parts: Vec<(Vec<usize>, Vec<u32>, Vec<f32>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = bounds
            .windows(2)
            .map(|w| {
                let (lo, hi) = (w[0], w[1]);
                let bucket = &bucket;
                let bucket_ptr = &bucket_ptr;
                let colacts = &colacts;
                let report = &report;
                scope.spawn(move || train_rows(lo..hi, ncols, bucket, bucket_ptr, colacts, report))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("training thread panicked"))
            .collect()
    });

    let nnz: usize = parts.iter().map(|p| p.1.len()).sum();
    let mut indptr = Vec::with_capacity(rows + 1);
    indptr.push(0usize);
    let mut indices = Vec::with_capacity(nnz);
    let mut data = Vec::with_capacity(nnz);
    for (lens, cols, vals) in parts {
        for len in lens {
            let last = *indptr.last().expect("indptr starts with 0");
            indptr.push(last + len);
        }
        indices.extend_from_slice(&cols);
        data.extend_from_slice(&vals);
    }
    Ok(Weights::new((rows, ncols), indptr, indices, data))
}

/// Appends one sample's column activation: the product set of its column-field activations,
/// valued by the min of the factors (Eq. 6), keyed by the flattened column index. Iterating
/// the first column field outermost yields ascending column indices.
fn push_column_product(net: &SigmaPi, per_field: &[SparseActivation], out: &mut ColumnActs) {
    let acts: Vec<&SparseActivation> = net.col_fields.iter().map(|&k| &per_field[k]).collect();
    if acts.iter().all(|a| !a.is_empty()) {
        let mut pos = vec![0usize; acts.len()];
        'outer: loop {
            let mut col = 0usize;
            let mut v = f32::INFINITY;
            for (k, a) in acts.iter().enumerate() {
                col += a.indices()[pos[k]] as usize * net.col_strides[k];
                v = v.min(a.values()[pos[k]]);
            }
            out.cols.push(col as u32);
            out.vals.push(v);
            for k in (0..acts.len()).rev() {
                pos[k] += 1;
                if pos[k] < acts[k].len() {
                    continue 'outer;
                }
                pos[k] = 0;
            }
            break;
        }
    }
    out.ptr.push(out.cols.len());
}

/// Trains rows `range`: returns per-row lengths and the concatenated sorted columns and weights.
fn train_rows(
    range: std::ops::Range<usize>,
    ncols: usize,
    bucket: &[(u32, f32)],
    bucket_ptr: &[usize],
    colacts: &ColumnActs,
    report: &(dyn Fn(usize) + Sync),
) -> (Vec<usize>, Vec<u32>, Vec<f32>) {
    let mut lens = Vec::with_capacity(range.len());
    let mut cols_out = Vec::new();
    let mut vals_out = Vec::new();
    let dense = ncols <= DENSE_COLUMNS;
    let mut acc = if dense { vec![0f32; ncols] } else { Vec::new() };
    let mut touched: Vec<u32> = Vec::new();
    let mut list: Vec<(u32, f32)> = Vec::new();
    for r in range {
        for &(t, ur) in &bucket[bucket_ptr[r]..bucket_ptr[r + 1]] {
            let span = colacts.ptr[t as usize]..colacts.ptr[t as usize + 1];
            for (&c, &uc) in colacts.cols[span.clone()].iter().zip(&colacts.vals[span]) {
                // Eq. 6 (min over the fields) and Eq. 20 (max over the samples).
                let net_s = ur.min(uc);
                if dense {
                    let slot = &mut acc[c as usize];
                    if *slot == 0.0 {
                        touched.push(c);
                    }
                    *slot = slot.max(net_s);
                } else {
                    list.push((c, net_s));
                }
            }
        }
        let before = cols_out.len();
        if dense {
            touched.sort_unstable();
            for &c in &touched {
                cols_out.push(c);
                vals_out.push(acc[c as usize]);
                acc[c as usize] = 0.0;
            }
            touched.clear();
        } else {
            list.sort_unstable_by_key(|p| p.0);
            for &(c, v) in &list {
                if cols_out.len() > before && *cols_out.last().expect("non-empty") == c {
                    let last = vals_out.last_mut().expect("parallel");
                    *last = f32::max(*last, v);
                } else {
                    cols_out.push(c);
                    vals_out.push(v);
                }
            }
            list.clear();
        }
        lens.push(cols_out.len() - before);
        if lens.len() % 256 == 0 {
            report(256);
        }
    }
    report(lens.len() % 256);
    (lens, cols_out, vals_out)
}

/// Unit-wise max of two weight matrices of the same shape, and how many weights of `a` grew.
pub(crate) fn merge_max(a: &Weights, b: &Weights) -> (Weights, usize) {
    let rows = a.rows();
    let mut indptr = Vec::with_capacity(rows + 1);
    indptr.push(0usize);
    let mut indices = Vec::with_capacity(a.nnz().max(b.nnz()));
    let mut data = Vec::with_capacity(a.nnz().max(b.nnz()));
    let mut updated = 0;
    for r in 0..rows {
        let ra = a.indptr().outer_inds_sz(r);
        let rb = b.indptr().outer_inds_sz(r);
        let (ca, wa) = (&a.indices()[ra.clone()], &a.data()[ra]);
        let (cb, wb) = (&b.indices()[rb.clone()], &b.data()[rb]);
        let (mut i, mut j) = (0, 0);
        while i < ca.len() || j < cb.len() {
            let take_a = j >= cb.len() || (i < ca.len() && ca[i] < cb[j]);
            let take_b = i >= ca.len() || (j < cb.len() && cb[j] < ca[i]);
            if take_a {
                indices.push(ca[i]);
                data.push(wa[i]);
                i += 1;
            } else if take_b {
                indices.push(cb[j]);
                data.push(wb[j]);
                updated += 1;
                j += 1;
            } else {
                indices.push(ca[i]);
                if wb[j] > wa[i] {
                    updated += 1;
                }
                data.push(wa[i].max(wb[j]));
                i += 1;
                j += 1;
            }
        }
        indptr.push(indices.len());
    }
    (Weights::new(a.shape(), indptr, indices, data), updated)
}

/// Step 2: the (sample, activation) pairs of `row_acts` bucketed by row unit: `bucket[ptr[r]..
/// ptr[r + 1]]` are row `r`'s, in sample order.
fn bucket_by_row(rows: usize, row_acts: &[SparseActivation]) -> (Vec<usize>, Vec<(u32, f32)>) {
    let mut bucket_ptr = vec![0usize; rows + 1];
    for a in row_acts {
        for &r in a.indices() {
            bucket_ptr[r as usize + 1] += 1;
        }
    }
    for r in 0..rows {
        bucket_ptr[r + 1] += bucket_ptr[r];
    }
    let mut fill = bucket_ptr.clone();
    let mut bucket = vec![(0u32, 0f32); bucket_ptr[rows]];
    for (t, a) in row_acts.iter().enumerate() {
        for (r, u) in a.iter() {
            let slot = &mut fill[r as usize];
            bucket[*slot] = (t as u32, u);
            *slot += 1;
        }
    }
    (bucket_ptr, bucket)
}

/// Row ranges for `threads` workers, balanced by `work(row)`: the bounds `0 = b0 < b1 < ... =
/// rows`.
fn balanced_bounds(rows: usize, threads: usize, work: impl Fn(usize) -> usize) -> Vec<usize> {
    let total: usize = (0..rows).map(&work).sum();
    let mut bounds = vec![0usize];
    let mut acc = 0usize;
    for r in 0..rows {
        acc += work(r);
        if bounds.len() < threads && acc * threads >= total * bounds.len() {
            bounds.push(r + 1);
        }
    }
    if *bounds.last().expect("bounds start with 0") != rows {
        bounds.push(rows);
    }
    bounds
}
