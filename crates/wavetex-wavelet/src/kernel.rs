//! Periodization line kernels shared by the 1-D transform and the in-place fast path.
//!
//! A *tile* is a set of up to `cols` parallel lines of one array, all of length `n` along the
//! transformed axis (element stride `stride`). Lines are described by [`Run`]s: `len` lines whose
//! starting offsets are `base, base + 1, ..`. The kernel gathers the tile into a transposed
//! scratch (`row = position along the axis`, `column = line`), with the periodic wrap resolved by
//! index arithmetic while gathering, so the convolution loops are wrap-free and vectorise over the
//! columns; results go to a second scratch and are scattered back in Mallat order
//! (`[0, n/2)` low-pass, `[n/2, n)` high-pass).

use crate::float::Float;

/// `len` consecutive lines starting at offset `base`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Run {
    pub base: usize,
    pub len: usize,
}

/// Forward filters in correlation form for the periodization kernel.
#[derive(Debug, Clone)]
pub(crate) struct FwdTaps<T> {
    /// `dec_lo` reversed.
    pub lo: Vec<T>,
    /// `dec_hi` reversed.
    pub hi: Vec<T>,
}

impl<T: Float> FwdTaps<T> {
    pub fn new(dec_lo: &[f64], dec_hi: &[f64]) -> Self {
        FwdTaps {
            lo: dec_lo.iter().rev().map(|&v| T::from_f64(v)).collect(),
            hi: dec_hi.iter().rev().map(|&v| T::from_f64(v)).collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.lo.len()
    }
}

/// Inverse filters split into the two output phases (polyphase form).
#[derive(Debug, Clone)]
pub(crate) struct InvTaps<T> {
    /// `lo[q][i]` multiplies the approximation at row `m + base[q] - i` for output `2m + q`.
    pub lo: [Vec<T>; 2],
    /// Same for the detail.
    pub hi: [Vec<T>; 2],
    /// Row offsets per phase, in the extended (padded by `pad` rows) coefficient scratch.
    pub base: [usize; 2],
    /// Rows of padding in front of the coefficients in the extended scratch.
    pub pad: usize,
    /// Full filter length.
    pub flen: usize,
}

impl<T: Float> InvTaps<T> {
    pub fn new(rec_lo: &[f64], rec_hi: &[f64]) -> Self {
        let f = rec_lo.len();
        let half = f / 2;
        let s = half - 1;
        let pad = half;
        let mut lo: [Vec<T>; 2] = [Vec::new(), Vec::new()];
        let mut hi: [Vec<T>; 2] = [Vec::new(), Vec::new()];
        let mut base = [0usize; 2];
        for q in 0..2 {
            // x[2m+q] = sum_i rec[2i+p] c[m + e_q - i]  (derived from the transpose of the
            // forward map o[k] = sum_j dec[j] x[(F/2 + 2k - j) mod n]).
            let p = (q + s) & 1;
            let e = (q + s - p) / 2;
            lo[q] = (0..half).map(|i| T::from_f64(rec_lo[2 * i + p])).collect();
            hi[q] = (0..half).map(|i| T::from_f64(rec_hi[2 * i + p])).collect();
            base[q] = e + pad;
        }
        InvTaps {
            lo,
            hi,
            base,
            pad,
            flen: f,
        }
    }
}

/// Scratch elements the forward kernel needs for `cols` lines of length `n`.
pub(crate) fn fwd_scratch_len(n: usize, flen: usize, cols: usize) -> usize {
    (n + flen) * cols + n * cols
}

/// Scratch elements the inverse kernel needs for `cols` lines of length `n`.
pub(crate) fn inv_scratch_len(n: usize, flen: usize, cols: usize) -> usize {
    2 * (n / 2 + flen) * cols + n * cols
}

/// `(e - p) mod n` for non-negative `e` and any `p`.
#[inline(always)]
pub(crate) fn wrap(e: usize, p: usize, n: usize) -> usize {
    // No division (this runs per wrap row of every line): `e - p` is within a few periods.
    let mut v = e;
    while v < p {
        v += n;
    }
    v -= p;
    while v >= n {
        v -= n;
    }
    v
}

/// The lines of one tile: runs of consecutive offsets, or one offset per line.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Lines<'a> {
    /// Long runs: each row is gathered with one `copy_from_slice` per run.
    Runs(&'a [Run]),
    /// Short runs: each row is gathered element by element from these line offsets.
    Cols(&'a [usize]),
}

impl Lines<'_> {
    /// Copy rows `src0..src0 + nrows` of every line into scratch rows `dst0..` (transposed:
    /// one scratch row holds one position of all `cols` lines).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn gather<T: Float>(
        &self,
        data: &[T],
        stride: usize,
        src0: usize,
        nrows: usize,
        dst: &mut [T],
        dst0: usize,
        cols: usize,
    ) {
        match *self {
            Lines::Runs(runs) => {
                for r in 0..nrows {
                    let d = &mut dst[(dst0 + r) * cols..(dst0 + r + 1) * cols];
                    gather_row(data, runs, (src0 + r) * stride, d);
                }
            }
            Lines::Cols(bases) => {
                // Line by line: contiguous (or strided) reads, strided writes into L1 scratch.
                let d = &mut dst[dst0 * cols..(dst0 + nrows) * cols];
                if stride == 1 {
                    for (c, &b) in bases.iter().enumerate() {
                        let line = &data[b + src0..b + src0 + nrows];
                        for (r, v) in line.iter().enumerate() {
                            d[r * cols + c] = *v;
                        }
                    }
                } else {
                    for (c, &b) in bases.iter().enumerate() {
                        let start = b + src0 * stride;
                        let line = &data[start..start + (nrows - 1) * stride + 1];
                        for (r, v) in line.iter().step_by(stride).enumerate() {
                            d[r * cols + c] = *v;
                        }
                    }
                }
            }
        }
    }

    /// Inverse of [`Lines::gather`] for rows `0..nrows` from scratch rows `0..nrows`.
    #[inline(always)]
    fn scatter<T: Float>(
        &self,
        data: &mut [T],
        stride: usize,
        nrows: usize,
        src: &[T],
        cols: usize,
    ) {
        match *self {
            Lines::Runs(runs) => {
                for r in 0..nrows {
                    scatter_row(data, runs, r * stride, &src[r * cols..(r + 1) * cols]);
                }
            }
            Lines::Cols(bases) => {
                let s = &src[..nrows * cols];
                if stride == 1 {
                    for (c, &b) in bases.iter().enumerate() {
                        for (r, v) in data[b..b + nrows].iter_mut().enumerate() {
                            *v = s[r * cols + c];
                        }
                    }
                } else {
                    for (c, &b) in bases.iter().enumerate() {
                        let line = &mut data[b..b + (nrows - 1) * stride + 1];
                        for (r, v) in line.iter_mut().step_by(stride).enumerate() {
                            *v = s[r * cols + c];
                        }
                    }
                }
            }
        }
    }
}

/// Fill the wrap-around rows of a transposed scratch whose rows `p..p + n` hold one period:
/// row `e` gets period row `(e - p) mod n`.
#[inline(always)]
pub(crate) fn fill_wrap<T: Float>(ext: &mut [T], rows: usize, p: usize, n: usize, cols: usize) {
    for e in (0..p).chain(p + n..rows) {
        let src = wrap(e, p, n) + p;
        // Element loop, not `copy_within`: rows are short (often one element).
        for c in 0..cols {
            ext[e * cols + c] = ext[src * cols + c];
        }
    }
}

/// Tiles whose runs are shorter than this on average use [`Lines::Cols`] (a `memcpy` call per
/// short run costs more than the copy; single-line runs are the transpose of the contiguous axis).
pub(crate) const SHORT_RUN: usize = 16;

#[inline(always)]
fn gather_row<T: Float>(data: &[T], runs: &[Run], row_off: usize, dst: &mut [T]) {
    let mut c = 0;
    for r in runs {
        let s = r.base + row_off;
        dst[c..c + r.len].copy_from_slice(&data[s..s + r.len]);
        c += r.len;
    }
}

#[inline(always)]
fn scatter_row<T: Float>(data: &mut [T], runs: &[Run], row_off: usize, src: &[T]) {
    let mut c = 0;
    for r in runs {
        let s = r.base + row_off;
        data[s..s + r.len].copy_from_slice(&src[c..c + r.len]);
        c += r.len;
    }
}

/// `acc += a * x; acc += b * y` elementwise, in that order (no fused multiply-add: identical
/// results on every target and in the chunked path).
#[inline(always)]
fn axpy2_same<T: Float>(acc: &mut [T], a: T, x: &[T], b: T, y: &[T]) {
    for ((o, &v), &w) in acc.iter_mut().zip(x).zip(y) {
        *o += a * v;
        *o += b * w;
    }
}

#[inline(always)]
fn axpy2<T: Float>(acc_lo: &mut [T], acc_hi: &mut [T], a: T, b: T, x: &[T]) {
    for ((o, h), &v) in acc_lo.iter_mut().zip(acc_hi.iter_mut()).zip(x) {
        *o += a * v;
        *h += b * v;
    }
}

/// Column chunk for register accumulators: 32 lanes of `f32` or 16 of `f64` (four AVX2 or two
/// AVX-512 registers per accumulator).
pub(crate) const fn chunk<T>() -> usize {
    if std::mem::size_of::<T>() <= 4 {
        32
    } else {
        16
    }
}

/// One forward periodization level on a tile of lines, in place (Mallat order along the axis).
/// `n` must be even and `cols` the total length of `runs`; `scratch` at least
/// [`fwd_scratch_len`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn forward_tile<T: Float, const CH: usize>(
    data: &mut [T],
    lines: Lines<'_>,
    cols: usize,
    n: usize,
    stride: usize,
    taps: &FwdTaps<T>,
    scratch: &mut [T],
) {
    let f = taps.len();
    let p = f / 2 - 1;
    let rows = n + f - 2;
    let h = n / 2;
    let (ext, rest) = scratch.split_at_mut(rows * cols);
    let out = &mut rest[..n * cols];
    lines.gather(data, stride, 0, n, ext, p, cols);
    fill_wrap(ext, rows, p, n, cols);
    let (out_lo, out_hi) = out.split_at_mut(h * cols);
    // Full chunks of CH columns: register accumulators.
    let full = cols - cols % CH;
    for c0 in (0..full).step_by(CH) {
        for k in 0..h {
            let mut al = [T::ZERO; CH];
            let mut ah = [T::ZERO; CH];
            for i in 0..f {
                let s = (2 * k + i) * cols + c0;
                let row = &ext[s..s + CH];
                let (a, b) = (taps.lo[i], taps.hi[i]);
                for j in 0..CH {
                    al[j] += a * row[j];
                    ah[j] += b * row[j];
                }
            }
            out_lo[k * cols + c0..k * cols + c0 + CH].copy_from_slice(&al);
            out_hi[k * cols + c0..k * cols + c0 + CH].copy_from_slice(&ah);
        }
    }
    // Remaining columns (same summation order).
    if full < cols {
        for k in 0..h {
            let ol = &mut out_lo[k * cols + full..(k + 1) * cols];
            let oh = &mut out_hi[k * cols + full..(k + 1) * cols];
            ol.fill(T::ZERO);
            oh.fill(T::ZERO);
            for i in 0..f {
                let row = &ext[(2 * k + i) * cols + full..(2 * k + i + 1) * cols];
                axpy2(ol, oh, taps.lo[i], taps.hi[i], row);
            }
        }
    }
    lines.scatter(data, stride, n, out, cols);
}

/// One inverse periodization level on a tile of lines, in place: rows `[0, n/2)` hold the
/// approximation and `[n/2, n)` the detail; on return the lines hold the reconstruction.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn inverse_tile<T: Float, const CH: usize>(
    data: &mut [T],
    lines: Lines<'_>,
    cols: usize,
    n: usize,
    stride: usize,
    taps: &InvTaps<T>,
    scratch: &mut [T],
) {
    let h = n / 2;
    let rows = h + taps.flen;
    let half = taps.flen / 2;
    let (ea, rest) = scratch.split_at_mut(rows * cols);
    let (ed, rest) = rest.split_at_mut(rows * cols);
    let out = &mut rest[..n * cols];
    lines.gather(data, stride, 0, h, ea, taps.pad, cols);
    lines.gather(data, stride, h, h, ed, taps.pad, cols);
    fill_wrap(ea, rows, taps.pad, h, cols);
    fill_wrap(ed, rows, taps.pad, h, cols);
    let full = cols - cols % CH;
    for c0 in (0..full).step_by(CH) {
        for m in 0..h {
            for q in 0..2 {
                let mut acc = [T::ZERO; CH];
                let b = m + taps.base[q];
                for i in 0..half {
                    let s = (b - i) * cols + c0;
                    let ra = &ea[s..s + CH];
                    let rd = &ed[s..s + CH];
                    let (x, y) = (taps.lo[q][i], taps.hi[q][i]);
                    for j in 0..CH {
                        acc[j] += x * ra[j];
                        acc[j] += y * rd[j];
                    }
                }
                let o = (2 * m + q) * cols + c0;
                out[o..o + CH].copy_from_slice(&acc);
            }
        }
    }
    if full < cols {
        for m in 0..h {
            for q in 0..2 {
                let o = &mut out[(2 * m + q) * cols + full..(2 * m + q + 1) * cols];
                o.fill(T::ZERO);
                let b = m + taps.base[q];
                for i in 0..half {
                    let r = b - i;
                    axpy2_same(
                        o,
                        taps.lo[q][i],
                        &ea[r * cols + full..(r + 1) * cols],
                        taps.hi[q][i],
                        &ed[r * cols + full..(r + 1) * cols],
                    );
                }
            }
        }
    }
    lines.scatter(data, stride, n, out, cols);
}

/// `base + ((e - p) mod n) * stride` for `e - p` in `[-n, 2n)`, without a division.
#[inline(always)]
fn row_at(e: usize, p: usize, n: usize) -> usize {
    if e < p {
        e + n - p
    } else if e - p >= n {
        e - p - n
    } else {
        e - p
    }
}

/// Forward level on one run of `cols` adjacent lines, reading the input rows in place (no
/// gather; needs `n >= filter_len`). Same summation order as [`forward_tile`]. Columns are
/// independent lines: each chunk of `CH` columns is transformed into an `n x CH` scratch (L1)
/// and written back before the next.
#[inline(always)]
pub(crate) fn forward_direct<T: Float, const CH: usize>(
    data: &mut [T],
    run: Run,
    n: usize,
    stride: usize,
    taps: &FwdTaps<T>,
    scratch: &mut [T],
) {
    let (cols, mut c) = (run.len, 0);
    while c + CH <= cols {
        forward_direct_cols::<T, CH>(data, run.base + c, n, stride, taps, scratch);
        c += CH;
    }
    while c + 8 <= cols {
        forward_direct_cols::<T, 8>(data, run.base + c, n, stride, taps, scratch);
        c += 8;
    }
    while c + 4 <= cols {
        forward_direct_cols::<T, 4>(data, run.base + c, n, stride, taps, scratch);
        c += 4;
    }
    while c < cols {
        forward_direct_cols::<T, 1>(data, run.base + c, n, stride, taps, scratch);
        c += 1;
    }
}

/// [`forward_direct`] on the `W` adjacent lines starting at offset `base`.
#[inline(always)]
fn forward_direct_cols<T: Float, const W: usize>(
    data: &mut [T],
    base: usize,
    n: usize,
    stride: usize,
    taps: &FwdTaps<T>,
    scratch: &mut [T],
) {
    let f = taps.len();
    let p = f / 2 - 1;
    let h = n / 2;
    let out = &mut scratch[..n * W];
    let (out_lo, out_hi) = out.split_at_mut(h * W);
    for k in 0..h {
        let mut al = [T::ZERO; W];
        let mut ah = [T::ZERO; W];
        for i in 0..f {
            let s = base + row_at(2 * k + i, p, n) * stride;
            let row = &data[s..s + W];
            let (a, b) = (taps.lo[i], taps.hi[i]);
            for j in 0..W {
                al[j] += a * row[j];
                ah[j] += b * row[j];
            }
        }
        out_lo[k * W..(k + 1) * W].copy_from_slice(&al);
        out_hi[k * W..(k + 1) * W].copy_from_slice(&ah);
    }
    for k in 0..n {
        let d = base + k * stride;
        data[d..d + W].copy_from_slice(&out[k * W..(k + 1) * W]);
    }
}

/// Inverse level on one run of adjacent lines, reading the coefficient rows in place (needs
/// `n / 2 >= filter_len`). Same summation order as [`inverse_tile`]; chunked like
/// [`forward_direct`].
#[inline(always)]
pub(crate) fn inverse_direct<T: Float, const CH: usize>(
    data: &mut [T],
    run: Run,
    n: usize,
    stride: usize,
    taps: &InvTaps<T>,
    scratch: &mut [T],
) {
    let (cols, mut c) = (run.len, 0);
    while c + CH <= cols {
        inverse_direct_cols::<T, CH>(data, run.base + c, n, stride, taps, scratch);
        c += CH;
    }
    while c + 8 <= cols {
        inverse_direct_cols::<T, 8>(data, run.base + c, n, stride, taps, scratch);
        c += 8;
    }
    while c + 4 <= cols {
        inverse_direct_cols::<T, 4>(data, run.base + c, n, stride, taps, scratch);
        c += 4;
    }
    while c < cols {
        inverse_direct_cols::<T, 1>(data, run.base + c, n, stride, taps, scratch);
        c += 1;
    }
}

/// [`inverse_direct`] on the `W` adjacent lines starting at offset `base`.
#[inline(always)]
fn inverse_direct_cols<T: Float, const W: usize>(
    data: &mut [T],
    base: usize,
    n: usize,
    stride: usize,
    taps: &InvTaps<T>,
    scratch: &mut [T],
) {
    let h = n / 2;
    let half = taps.flen / 2;
    let out = &mut scratch[..n * W];
    let ra = |u: usize| base + row_at(u, taps.pad, h) * stride;
    let rd = |u: usize| base + (h + row_at(u, taps.pad, h)) * stride;
    for m in 0..h {
        for q in 0..2 {
            let mut acc = [T::ZERO; W];
            let b = m + taps.base[q];
            for i in 0..half {
                let (sa, sd) = (ra(b - i), rd(b - i));
                let xa = &data[sa..sa + W];
                let xd = &data[sd..sd + W];
                let (x, y) = (taps.lo[q][i], taps.hi[q][i]);
                for j in 0..W {
                    acc[j] += x * xa[j];
                    acc[j] += y * xd[j];
                }
            }
            let o = (2 * m + q) * W;
            out[o..o + W].copy_from_slice(&acc);
        }
    }
    for k in 0..n {
        let d = base + k * stride;
        data[d..d + W].copy_from_slice(&out[k * W..(k + 1) * W]);
    }
}

/// Dense `n x n` matrices of one periodization level (forward and inverse) for short
/// contiguous lines: `out[j] = sum_r x[r] * m[r * n + j]`. Row `r` is the transform of the unit
/// vector `e_r`, computed in `f64` with the tile kernels (wrapped taps pre-summed).
#[derive(Debug, Clone, Default)]
pub(crate) struct LineMatrices<T> {
    pub fwd: Vec<T>,
    pub inv: Vec<T>,
}

impl<T: Float> LineMatrices<T> {
    pub fn new(n: usize, fwd: &FwdTaps<f64>, inv: &InvTaps<f64>) -> Self {
        let f = fwd.len();
        let mut scratch = vec![0.0; fwd_scratch_len(n, f, 1).max(inv_scratch_len(n, f, 1))];
        let runs = [Run { base: 0, len: 1 }];
        let mut fm = Vec::with_capacity(n * n);
        let mut im = Vec::with_capacity(n * n);
        for r in 0..n {
            let mut e = vec![0.0; n];
            e[r] = 1.0;
            let mut g = e.clone();
            forward_tile::<f64, 1>(&mut e, Lines::Runs(&runs), 1, n, 1, fwd, &mut scratch);
            inverse_tile::<f64, 1>(&mut g, Lines::Runs(&runs), 1, n, 1, inv, &mut scratch);
            fm.extend(e.iter().map(|&v| T::from_f64(v)));
            im.extend(g.iter().map(|&v| T::from_f64(v)));
        }
        LineMatrices { fwd: fm, inv: im }
    }
}

/// Apply an `N x N` level matrix to contiguous lines of length `N` starting at `bases`
/// (contiguous reads and writes, vectorised along the line).
#[inline(always)]
pub(crate) fn matrix_lines<T: Float, const N: usize>(data: &mut [T], bases: &[usize], m: &[T]) {
    let m = &m[..N * N];
    for &b in bases {
        let line = &mut data[b..b + N];
        let mut x = [T::ZERO; N];
        x.copy_from_slice(line);
        let mut acc = [T::ZERO; N];
        for (r, &xr) in x.iter().enumerate() {
            let row = &m[r * N..(r + 1) * N];
            for j in 0..N {
                acc[j] += xr * row[j];
            }
        }
        line.copy_from_slice(&acc);
    }
}
