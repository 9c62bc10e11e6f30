//! The dynamic neural field itself (Eq. 12-14) and its readout (Eq. 17).

use crate::{DnfError, DnfParams};

/// A dynamic neural field over a regular N-D grid of units (Amari dynamics, Eq. 12-14).
///
/// Units are stored row-major (flat index, last dimension fastest). Distances are in grid
/// units (neighbouring units are 1 apart, as in the paper).
///
/// One [`step`](Self::step) is O(units): the Gaussian part of Eq. 14 is applied as one 1-D
/// convolution per dimension (zero padding at the borders), restricted to the bounding box of
/// the active units expanded by the kernel radius (and skipped entirely when no unit is
/// active); the `-w_i` part is global inhibition `w_i * sum_j f(u_j)`. All scratch memory is
/// allocated in [`new`](Self::new): stepping never allocates.
#[derive(Debug, Clone)]
pub struct Dnf {
    params: DnfParams,
    shape: Vec<usize>,
    strides: Vec<usize>,
    len: usize,
    /// Kernel taps 0..=radius (see [`DnfParams::kernel_taps`]).
    kernel: Vec<f32>,
    radius: usize,
    /// Activation `u` (Eq. 12).
    u: Vec<f32>,
    /// Output `f(u)` (Eq. 13), kept in sync with `u`.
    out: Vec<f32>,
    /// Convolution scratch (ping-pong).
    buf_a: Vec<f32>,
    buf_b: Vec<f32>,
    /// Copy of `u` before a step, for [`Dnf::run_until_settled`].
    prev: Vec<f32>,
    /// Candidate values for the implicit inhibition solve.
    prev_scratch: Vec<f32>,
    /// `sum_j f(u_j)`.
    total_out: f32,
    /// Bounding box (inclusive) of units with `f(u) > 0`; meaningful only if `any_positive`.
    box_lo: Vec<usize>,
    box_hi: Vec<usize>,
    any_positive: bool,
    /// The largest change of `u` in the last step (infinite before the first, and after
    /// [`Dnf::reset`] or [`Dnf::set_state`]).
    last_change: f32,
    /// Flat indices of the units with `f(u) > 0` (capacity `len`: filling it never allocates).
    active: Vec<usize>,
    /// Scratch boxes and odometer for the convolution passes.
    src_lo: Vec<usize>,
    src_hi: Vec<usize>,
    dst_lo: Vec<usize>,
    dst_hi: Vec<usize>,
    coord: Vec<usize>,
}

impl Dnf {
    /// Creates a field over a grid of `shape` (row-major, last dimension fastest), at rest
    /// (`u = h` everywhere).
    ///
    /// # Errors
    /// [`DnfError::EmptyShape`], [`DnfError::ZeroLengthDimension`], [`DnfError::ShapeTooLarge`]
    /// or the error of [`DnfParams::validate`].
    pub fn new(shape: &[usize], params: DnfParams) -> Result<Self, DnfError> {
        params.validate()?;
        let (len, strides) = grid(shape, usize::MAX)?;
        let nd = shape.len();
        let kernel = params.kernel_taps();
        let radius = kernel.len() - 1;
        let mut dnf = Self {
            params,
            shape: shape.to_vec(),
            strides,
            len,
            kernel,
            radius,
            u: vec![params.h; len],
            out: vec![0.0; len],
            buf_a: vec![0.0; len],
            buf_b: vec![0.0; len],
            prev: vec![0.0; len],
            prev_scratch: vec![0.0; len],
            total_out: 0.0,
            box_lo: vec![0; nd],
            box_hi: vec![0; nd],
            any_positive: false,
            last_change: f32::INFINITY,
            active: Vec::with_capacity(len),
            src_lo: vec![0; nd],
            src_hi: vec![0; nd],
            dst_lo: vec![0; nd],
            dst_hi: vec![0; nd],
            coord: vec![0; nd],
        };
        dnf.refresh_output();
        Ok(dnf)
    }

    /// The parameters the field was built with.
    #[must_use]
    pub fn params(&self) -> &DnfParams {
        &self.params
    }

    /// The grid shape.
    #[must_use]
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Number of units.
    #[must_use]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: a field has at least one unit.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The activation `u` of every unit (Eq. 12).
    #[must_use]
    pub fn state(&self) -> &[f32] {
        &self.u
    }

    /// The output `f(u)` of every unit (Eq. 13), in `[0, 1]`.
    #[must_use]
    pub fn output(&self) -> &[f32] {
        &self.out
    }

    /// Sum of the output over all units, `sum_j f(u_j)` (what the global inhibition scales).
    #[must_use]
    pub fn total_output(&self) -> f32 {
        self.total_out
    }

    /// Puts the field back at rest: `u = h` everywhere.
    pub fn reset(&mut self) {
        self.u.fill(self.params.h);
        self.refresh_output();
        self.last_change = f32::INFINITY;
    }

    /// The largest change of any unit's `u` in the last [`Dnf::step`]: a field whose input
    /// has not changed since and whose last change is tiny is at its fixed point (to that
    /// change), so another step would leave it where it is (infinite before the first step
    /// and after a reset or [`Dnf::set_state`]).
    #[must_use]
    pub fn last_change(&self) -> f32 {
        self.last_change
    }

    /// Overwrites the activation `u` (for tests and warm starts).
    ///
    /// # Errors
    /// [`DnfError::LengthMismatch`] if `u` does not have one value per unit.
    pub fn set_state(&mut self, u: &[f32]) -> Result<(), DnfError> {
        if u.len() != self.len {
            return Err(DnfError::LengthMismatch {
                expected: self.len,
                got: u.len(),
            });
        }
        self.u.copy_from_slice(u);
        self.refresh_output();
        self.last_change = f32::INFINITY;
        Ok(())
    }

    /// One discrete-time step of Eq. 12:
    /// `u_i += (-u_i + h + g * S_i + sum_j w_ij f(u_j)) / tau`, with `f` the ramp of Eq. 13,
    /// `w_ij = w_e * exp(-d(i,j)^2 / (2 sigma_e^2)) - w_i` (Eq. 14) and `g` the
    /// [`input_gain`](DnfParams::input_gain). All units are updated from the previous state
    /// (Euler step).
    ///
    /// # Errors
    /// [`DnfError::LengthMismatch`] if `input` does not have one value per unit.
    pub fn step(&mut self, input: &[f32]) -> Result<(), DnfError> {
        if input.len() != self.len {
            return Err(DnfError::LengthMismatch {
                expected: self.len,
                got: input.len(),
            });
        }
        let p = self.params;
        let inv_tau = 1.0 / p.tau;
        self.prev.copy_from_slice(&self.u);
        // Global part of Eq. 14: -w_i * sum_j f(u_j); constant over the field.
        let bias = if p.implicit_inhibition {
            p.h
        } else {
            p.h - p.w_i * self.total_out
        };
        let gain = p.input_gain;
        // Gaussian part of Eq. 14, on the previous output (before u changes): scattered from
        // each active unit when they are few, else separable over their bounding box.
        let scatter = self.any_positive && self.scatter_is_cheaper();
        let conv_in_b = if self.any_positive && !scatter {
            Some(self.convolve())
        } else {
            None
        };
        for (u, &s) in self.u.iter_mut().zip(input) {
            *u += (-*u + bias + gain * s) * inv_tau;
        }
        if scatter {
            self.scatter_kernel(p.w_e * inv_tau);
        }
        if let Some(in_b) = conv_in_b {
            let conv = if in_b { &self.buf_b } else { &self.buf_a };
            let scale = p.w_e * inv_tau;
            // dst_lo/hi hold the fully expanded box after `convolve`.
            for_each_row(
                &self.shape,
                &self.strides,
                &self.dst_lo,
                &self.dst_hi,
                &mut self.coord,
                |base| {
                    let lo = base + self.dst_lo[self.shape.len() - 1];
                    let hi = base + self.dst_hi[self.shape.len() - 1];
                    for (u, &c) in self.u[lo..=hi].iter_mut().zip(&conv[lo..=hi]) {
                        *u += scale * c;
                    }
                },
            );
        }
        if p.implicit_inhibition && p.w_i > 0.0 {
            let c = implicit_shift(&self.u, &mut self.prev_scratch, p.w_i * inv_tau);
            if c > 0.0 {
                for u in &mut self.u {
                    *u -= c;
                }
            }
        }
        self.refresh_output();
        self.last_change = largest_change(&self.u, &self.prev);
        Ok(())
    }

    /// Steps with a constant `input` until the largest change of `u` in one step is below
    /// `tol`, or `max_steps` steps were made. Returns the number of steps made.
    ///
    /// # Errors
    /// [`DnfError::LengthMismatch`] if `input` does not have one value per unit.
    pub fn run_until_settled(
        &mut self,
        input: &[f32],
        max_steps: usize,
        tol: f32,
    ) -> Result<usize, DnfError> {
        for n in 1..=max_steps {
            self.step(input)?;
            if self.last_change < tol {
                return Ok(n);
            }
        }
        Ok(max_steps)
    }

    /// True when no unit's output exceeds [`DnfParams::rest_threshold`]: the field holds no
    /// peak, so the caller issues no motor command (Sec. III-C).
    #[must_use]
    pub fn is_at_rest(&self) -> bool {
        let t = self.params.rest_threshold;
        // Only the units with f > 0 (listed by the last refresh) can exceed it (t >= 0).
        !self.active.iter().any(|&i| self.out[i] > t)
    }

    /// Number of units whose output exceeds [`DnfParams::rest_threshold`].
    #[must_use]
    pub fn active_count(&self) -> usize {
        let t = self.params.rest_threshold;
        self.out.iter().filter(|&&f| f > t).count()
    }

    /// Largest output value.
    #[must_use]
    pub fn max_output(&self) -> f32 {
        self.out.iter().copied().fold(0.0, f32::max)
    }

    /// Number of separate active regions: connected components (face-adjacent neighbours) of
    /// the units whose output exceeds half the maximum output (and the rest threshold). 0 at
    /// rest; a selecting field has exactly 1.
    #[must_use]
    pub fn peak_count(&self) -> usize {
        self.peak_regions().len()
    }

    /// The separate active regions (see [`peak_count`](Self::peak_count)), each as the list of
    /// its flat unit indices, largest region first.
    #[must_use]
    pub fn peak_regions(&self) -> Vec<Vec<usize>> {
        let max = self.max_output();
        if max <= self.params.rest_threshold {
            return Vec::new();
        }
        let thr = (0.5 * max).max(self.params.rest_threshold);
        let mut seen = vec![false; self.len];
        let mut regions = Vec::new();
        let mut stack = Vec::new();
        for start in 0..self.len {
            if seen[start] || self.out[start] <= thr {
                continue;
            }
            seen[start] = true;
            stack.push(start);
            let mut region = Vec::new();
            while let Some(i) = stack.pop() {
                region.push(i);
                for d in 0..self.shape.len() {
                    let c = (i / self.strides[d]) % self.shape[d];
                    if c > 0 {
                        let j = i - self.strides[d];
                        if !seen[j] && self.out[j] > thr {
                            seen[j] = true;
                            stack.push(j);
                        }
                    }
                    if c + 1 < self.shape[d] {
                        let j = i + self.strides[d];
                        if !seen[j] && self.out[j] > thr {
                            seen[j] = true;
                            stack.push(j);
                        }
                    }
                }
            }
            region.sort_unstable();
            regions.push(region);
        }
        regions.sort_by_key(|r| std::cmp::Reverse(r.len()));
        regions
    }

    /// Grid coordinates (unit indices per dimension) of a flat index.
    #[must_use]
    pub fn coords_of(&self, index: usize) -> Vec<usize> {
        self.strides
            .iter()
            .zip(&self.shape)
            .map(|(&s, &n)| (index / s) % n)
            .collect()
    }

    /// Flat index of grid coordinates, or `None` if out of the grid or of the wrong dimension.
    #[must_use]
    pub fn index_of(&self, coords: &[usize]) -> Option<usize> {
        if coords.len() != self.shape.len() {
            return None;
        }
        let mut i = 0;
        for ((&c, &n), &s) in coords.iter().zip(&self.shape).zip(&self.strides) {
            if c >= n {
                return None;
            }
            i += c * s;
        }
        Some(i)
    }

    /// Population readout (Eq. 17, normalised): the output-weighted mean position in grid
    /// coordinates, `sum_i f(u_i) c_i / sum_i f(u_i)`, as fractional unit indices per
    /// dimension, over the peak: the units above [`DnfParams::rest_threshold`] linked to the
    /// largest one through units within the kernel's radius of each other; a unit farther
    /// from the peak does not count. `None` at rest.
    ///
    /// Map it to the motor domain with the unit centres: `x_d = lo_d + c_d * spacing_d`.
    #[must_use]
    pub fn readout_grid(&self) -> Option<Vec<f64>> {
        // A unit with f = 0 adds nothing: the units with f > 0, listed by the last refresh in
        // increasing order, give the same sums in the same order as the whole field.
        readout(
            self.active.iter().map(|&i| (i, self.out[i])),
            &self.shape,
            &self.strides,
            self.params.rest_threshold,
            self.params.kernel_radius(),
        )
    }

    /// Recomputes `out = f(u)` (Eq. 13), its sum and the bounding box of units with `f > 0`.
    fn refresh_output(&mut self) {
        let nd = self.shape.len();
        let last = nd - 1;
        let row_len = self.shape[last];
        let mut total = 0.0f32;
        let mut any = false;
        self.active.clear();
        for d in 0..nd {
            self.box_lo[d] = usize::MAX;
            self.box_hi[d] = 0;
            self.coord[d] = 0;
        }
        for (r, (urow, orow)) in self
            .u
            .chunks_exact(row_len)
            .zip(self.out.chunks_exact_mut(row_len))
            .enumerate()
        {
            let mut row_sum = 0.0f32;
            for (o, &u) in orow.iter_mut().zip(urow) {
                // Eq. 13: ramp clamped to [0, 1].
                let f = u.clamp(0.0, 1.0);
                *o = f;
                row_sum += f;
            }
            if row_sum > 0.0 {
                total += row_sum;
                any = true;
                let base = r * row_len;
                self.active.extend(
                    orow.iter()
                        .enumerate()
                        .filter(|(_, f)| **f > 0.0)
                        .map(|(i, _)| base + i),
                );
                let first = orow.iter().position(|&f| f > 0.0).unwrap_or(0);
                let lastp = orow.iter().rposition(|&f| f > 0.0).unwrap_or(row_len - 1);
                self.box_lo[last] = self.box_lo[last].min(first);
                self.box_hi[last] = self.box_hi[last].max(lastp);
                // Row coordinates from the row number.
                let mut rem = r;
                for d in (0..last).rev() {
                    let c = rem % self.shape[d];
                    rem /= self.shape[d];
                    self.box_lo[d] = self.box_lo[d].min(c);
                    self.box_hi[d] = self.box_hi[d].max(c);
                }
            }
        }
        self.total_out = total;
        self.any_positive = any;
    }

    /// Whether scattering the kernel from each active unit, `(2r + 1)^d` updates each, costs
    /// less than the separable passes over the active box expanded by the radius, about
    /// `(2r + 1)` updates per unit of that box and pass. A few scattered active units (a peak
    /// forming while others fade, far apart on a 5-D grid) span nearly the whole field with
    /// their box.
    fn scatter_is_cheaper(&self) -> bool {
        let r = self.radius;
        let width = 2 * r + 1;
        let nd = self.shape.len();
        let boxed: usize = (0..nd)
            .map(|d| {
                (self.box_hi[d] + r).min(self.shape[d] - 1) - self.box_lo[d].saturating_sub(r) + 1
            })
            .product();
        let per_unit = width.saturating_pow(u32::try_from(nd - 1).unwrap_or(u32::MAX));
        self.active.len().saturating_mul(per_unit) < boxed
    }

    /// Adds `scale * sum_j kernel(c - c_j) f(u_j)` over the active units `j` to `u`: the same
    /// Gaussian part of Eq. 14 as [`Dnf::convolve`] (a separable kernel with zero padding),
    /// summed per unit instead of per pass.
    fn scatter_kernel(&mut self, scale: f32) {
        let nd = self.shape.len();
        let r = self.radius;
        // The convolution's scratch boxes, unused on this path: the neighbourhood `lo..=hi`
        // of the active unit at `at`, walked by the odometer `c`.
        let (lo, hi, at, c) = (
            &mut self.src_lo,
            &mut self.src_hi,
            &mut self.dst_lo,
            &mut self.coord,
        );
        for &j in &self.active {
            let f = self.out[j];
            let mut rem = j;
            for d in (0..nd).rev() {
                at[d] = rem % self.shape[d];
                rem /= self.shape[d];
                lo[d] = at[d].saturating_sub(r);
                hi[d] = (at[d] + r).min(self.shape[d] - 1);
            }
            c.copy_from_slice(lo);
            'walk: loop {
                let mut w = scale * f;
                let mut idx = 0usize;
                for d in 0..nd {
                    w *= self.kernel[c[d].abs_diff(at[d])];
                    idx += c[d] * self.strides[d];
                }
                self.u[idx] += w;
                let mut d = nd;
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
    }

    /// Separable Gaussian convolution of `out` restricted to the active bounding box expanded by
    /// the kernel radius. Leaves the expanded box in `dst_lo/dst_hi`; returns true if the result
    /// is in `buf_b`, false if in `buf_a`. Values outside the box are stale (the true value is
    /// 0 there).
    fn convolve(&mut self) -> bool {
        let nd = self.shape.len();
        let r = self.radius;
        self.src_lo.copy_from_slice(&self.box_lo);
        self.src_hi.copy_from_slice(&self.box_hi);
        let mut in_b = false;
        for k in 0..nd {
            self.dst_lo.copy_from_slice(&self.src_lo);
            self.dst_hi.copy_from_slice(&self.src_hi);
            self.dst_lo[k] = self.src_lo[k].saturating_sub(r);
            self.dst_hi[k] = (self.src_hi[k] + r).min(self.shape[k] - 1);
            let (src, dst): (&[f32], &mut [f32]) = if k == 0 {
                (&self.out, &mut self.buf_a)
            } else if k % 2 == 1 {
                (&self.buf_a, &mut self.buf_b)
            } else {
                (&self.buf_b, &mut self.buf_a)
            };
            in_b = k % 2 == 1;
            conv_pass(
                src,
                dst,
                &Pass {
                    shape: &self.shape,
                    strides: &self.strides,
                    kernel: &self.kernel,
                    k,
                    src_lo: &self.src_lo,
                    src_hi: &self.src_hi,
                    dst_lo: &self.dst_lo,
                    dst_hi: &self.dst_hi,
                },
                &mut self.coord,
            );
            self.src_lo.copy_from_slice(&self.dst_lo);
            self.src_hi.copy_from_slice(&self.dst_hi);
        }
        in_b
    }
}

/// Geometry of one 1-D convolution pass along dimension `k`.
struct Pass<'a> {
    shape: &'a [usize],
    strides: &'a [usize],
    kernel: &'a [f32],
    k: usize,
    src_lo: &'a [usize],
    src_hi: &'a [usize],
    dst_lo: &'a [usize],
    dst_hi: &'a [usize],
}

/// Calls `f(base)` for every row (all coordinates but the last) of the box `lo..=hi`, with
/// `base` the flat index of the row's element with last coordinate 0.
fn for_each_row(
    shape: &[usize],
    strides: &[usize],
    lo: &[usize],
    hi: &[usize],
    coord: &mut [usize],
    mut f: impl FnMut(usize),
) {
    let last = shape.len() - 1;
    coord[..last].copy_from_slice(&lo[..last]);
    loop {
        let base: usize = coord[..last]
            .iter()
            .zip(strides)
            .map(|(&c, &s)| c * s)
            .sum();
        f(base);
        // Advance the odometer over dimensions 0..last.
        let mut d = last;
        loop {
            if d == 0 {
                return;
            }
            d -= 1;
            if coord[d] < hi[d] {
                coord[d] += 1;
                break;
            }
            coord[d] = lo[d];
        }
    }
}

/// One 1-D convolution pass along dimension `pass.k` with zero padding: for every unit of the
/// destination box, `dst = sum_j kernel[|c_k - j|] * src(c with c_k = j)` over the `j` of the
/// source box within the kernel radius.
fn conv_pass(src: &[f32], dst: &mut [f32], pass: &Pass<'_>, coord: &mut [usize]) {
    let nd = pass.shape.len();
    let last = nd - 1;
    let k = pass.k;
    let r = pass.kernel.len() - 1;
    let kern = pass.kernel;
    let (lo_l, hi_l) = (pass.dst_lo[last], pass.dst_hi[last]);
    if k < last {
        let stride = pass.strides[k];
        let (slo, shi) = (pass.src_lo[k], pass.src_hi[k]);
        for_each_row(
            pass.shape,
            pass.strides,
            pass.dst_lo,
            pass.dst_hi,
            coord,
            |base| {
                let ck = (base / stride) % pass.shape[k];
                let jlo = ck.saturating_sub(r).max(slo);
                let jhi = (ck + r).min(shi);
                let d = &mut dst[base + lo_l..=base + hi_l];
                d.fill(0.0);
                let row0 = base - ck * stride;
                for j in jlo..=jhi {
                    let w = kern[ck.abs_diff(j)];
                    let sb = row0 + j * stride;
                    for (o, &s) in d.iter_mut().zip(&src[sb + lo_l..=sb + hi_l]) {
                        *o += w * s;
                    }
                }
            },
        );
    } else {
        let (slo, shi) = (pass.src_lo[last], pass.src_hi[last]);
        for_each_row(
            pass.shape,
            pass.strides,
            pass.dst_lo,
            pass.dst_hi,
            coord,
            |base| {
                let srow = &src[base..base + pass.shape[last]];
                for i in lo_l..=hi_l {
                    let jlo = i.saturating_sub(r).max(slo);
                    let jhi = (i + r).min(shi);
                    let mut acc = 0.0f32;
                    for j in jlo..=jhi {
                        acc += kern[i.abs_diff(j)] * srow[j];
                    }
                    dst[base + i] = acc;
                }
            },
        );
    }
}

/// Solves `c = k * sum_i f(a_i - c)` for `c >= 0`, where `a` is the explicit part of the step
/// (`u`, of which only the positive values matter; `scratch` holds at least as many) and
/// `k = w_i / tau`: the backward-Euler global inhibition. The left side minus the right side
/// is strictly increasing in `c`, so the root is unique; a safeguarded Newton iteration over
/// the units with `a_i > 0` finds it.
pub(crate) fn implicit_shift(u: &[f32], scratch: &mut [f32], k: f32) -> f32 {
    // Gather candidates (units that can be active after the step) into scratch.
    let mut n = 0;
    let mut sum0 = 0.0f64;
    for &a in u {
        if a > 0.0 {
            scratch[n] = a;
            n += 1;
            sum0 += f64::from(a.min(1.0));
        }
    }
    if n == 0 {
        return 0.0;
    }
    let cand = &scratch[..n];
    let k = f64::from(k);
    let g = |c: f64| -> (f64, f64) {
        let mut s = 0.0f64;
        let mut ramp = 0usize;
        for &a in cand {
            let v = f64::from(a) - c;
            if v >= 1.0 {
                s += 1.0;
            } else if v > 0.0 {
                s += v;
                ramp += 1;
            }
        }
        #[allow(clippy::cast_precision_loss)]
        let slope = 1.0 + k * ramp as f64;
        (c - k * s, slope)
    };
    // Bracket: g(0) <= 0, g(k * sum0) >= 0.
    let (mut lo, mut hi) = (0.0f64, k * sum0);
    let mut c = 0.0f64;
    for _ in 0..100 {
        let (gv, slope) = g(c);
        if gv.abs() <= 1e-9 * (1.0 + c.abs()) {
            break;
        }
        if gv < 0.0 {
            lo = c;
        } else {
            hi = c;
        }
        let mut next = c - gv / slope;
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if (hi - lo) <= 1e-12 * (1.0 + hi) {
            c = 0.5 * (lo + hi);
            break;
        }
        c = next;
    }
    #[allow(clippy::cast_possible_truncation)]
    let c = c as f32;
    c
}

/// The population readout (Eq. 17, normalised) of the units `(flat index, output)` in
/// ascending index order: the output-weighted mean grid position of the peak, the units above
/// `t` linked to the unit of the largest output (the first of equals) through units at most
/// `reach` grid steps apart in every dimension (the lateral kernel's radius: units that excite
/// each other); `None` if no unit is above `t`.
///
/// The paper reads out "a single-peak activation lying on the solution manifold". A selective
/// field holds one peak, but units above `t` apart from it (the rim of a second hump that has
/// not died yet, or a twin the inhibition cannot tell apart: a grid over a full turn, `-pi`
/// and `pi`, has every posture near the ends twice, with equal input) would pull a mean over
/// the whole field to a posture between them, off the manifold: on the UR5e a selection
/// between two such twins put the hand 1.8 m from its target. Restricted to the peak, the
/// readout of a single peak is unchanged, also where its units above `t` leave a gap
/// narrower than the kernel's reach along a thin manifold.
pub(crate) fn readout(
    units: impl Iterator<Item = (usize, f32)>,
    shape: &[usize],
    strides: &[usize],
    t: f32,
    reach: usize,
) -> Option<Vec<f64>> {
    let nd = shape.len();
    // The units above t: their outputs, and their grid coordinates `nd` apiece (ascending
    // index is the lexicographic order of the coordinates: the first never decreases).
    let mut out: Vec<f32> = Vec::new();
    let mut coords: Vec<usize> = Vec::new();
    for (i, f) in units {
        if f > t {
            out.push(f);
            coords.extend(strides.iter().zip(shape).map(|(&s, &n)| (i / s) % n));
        }
    }
    let at: Vec<&[usize]> = coords.chunks_exact(nd).collect();
    let best = out
        .iter()
        .enumerate()
        .fold(None::<(usize, f32)>, |b, (k, &f)| match b {
            Some((_, bf)) if bf >= f => b,
            _ => Some((k, f)),
        })?
        .0;
    // Flood fill from the largest unit. A linked unit's first coordinate is within `reach` of
    // the unit's, so only that stretch of the sorted list is searched.
    let mut member = vec![false; out.len()];
    member[best] = true;
    let mut queue = vec![best];
    while let Some(k) = queue.pop() {
        let c0 = at[k][0];
        let from = at.partition_point(|c| c[0] + reach < c0);
        for j in from..out.len() {
            if at[j][0] > c0 + reach {
                break;
            }
            if !member[j]
                && at[k]
                    .iter()
                    .zip(at[j])
                    .all(|(a, b)| a.abs_diff(*b) <= reach)
            {
                member[j] = true;
                queue.push(j);
            }
        }
    }
    let mut acc = vec![0.0f64; nd];
    let mut total = 0.0f64;
    for k in (0..out.len()).filter(|&k| member[k]) {
        let w = f64::from(out[k]);
        total += w;
        for (a, &x) in acc.iter_mut().zip(at[k]) {
            #[allow(clippy::cast_precision_loss)]
            let x = x as f64;
            *a += w * x;
        }
    }
    for a in &mut acc {
        *a /= total;
    }
    Some(acc)
}

/// Checks a grid shape (at least one dimension, none empty, at most `max` units) and returns
/// its units and row-major strides.
pub(crate) fn grid(shape: &[usize], max: usize) -> Result<(usize, Vec<usize>), DnfError> {
    if shape.is_empty() {
        return Err(DnfError::EmptyShape);
    }
    if let Some(dim) = shape.iter().position(|&n| n == 0) {
        return Err(DnfError::ZeroLengthDimension { dim });
    }
    let len = shape
        .iter()
        .try_fold(1usize, |acc, &n| acc.checked_mul(n))
        .filter(|&n| n <= max)
        .ok_or_else(|| DnfError::ShapeTooLarge {
            shape: shape.to_vec(),
        })?;
    let mut strides = vec![1usize; shape.len()];
    for d in (0..shape.len() - 1).rev() {
        strides[d] = strides[d + 1] * shape[d + 1];
    }
    Ok((len, strides))
}

/// The largest change of any unit between `before` and `after` (a step's `last_change`).
pub(crate) fn largest_change(after: &[f32], before: &[f32]) -> f32 {
    after
        .iter()
        .zip(before)
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()))
}
