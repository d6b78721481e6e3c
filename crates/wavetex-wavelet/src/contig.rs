//! Kernels that avoid the transposing gather of `kernel`:
//!
//! - [`forward_line`] / [`inverse_line`]: one periodization level on a single *contiguous*
//!   line, vectorised along the line itself. The forward pass splits the (wrap-extended) line
//!   into its even and odd samples so that every filter tap reads a contiguous, shifted slice;
//!   the inverse computes the even and odd outputs (the two polyphase phases) as contiguous
//!   vectors and interleaves them. Same summation order as `kernel::forward_tile` /
//!   `kernel::inverse_tile`, so the results are the same numbers.
//! - [`matrix_runs`]: short *strided* lines (`n` in 2, 4, 8) through the dense level matrix of
//!   `kernel::LineMatrices`, vectorised over runs of adjacent lines (same order as
//!   `kernel::matrix_lines`).

use crate::float::Float;
use crate::kernel::{fill_wrap, wrap, FwdTaps, InvTaps, Run};

/// Scratch elements [`forward_line`] needs for a line of length `n`.
pub(crate) fn fwd_line_scratch_len(n: usize, flen: usize) -> usize {
    n + flen
}

/// Scratch elements [`inverse_line`] needs for a line of length `n`.
pub(crate) fn inv_line_scratch_len(n: usize, flen: usize) -> usize {
    2 * (n / 2 + flen)
}

/// One forward periodization level on the contiguous `line` (even length), in place, Mallat
/// order (`[0, n/2)` low-pass, `[n/2, n)` high-pass). `scratch` at least
/// [`fwd_line_scratch_len`].
#[inline(always)]
pub(crate) fn forward_line<T: Float, const CH: usize>(
    line: &mut [T],
    taps: &FwdTaps<T>,
    scratch: &mut [T],
) {
    let n = line.len();
    let f = taps.len();
    let p = f / 2 - 1;
    let h = n / 2;
    let hr = (n + f - 2) / 2;
    let (ev, rest) = scratch.split_at_mut(hr);
    let od = &mut rest[..hr];
    // ev[u] = ext[2u], od[u] = ext[2u + 1] with ext[e] = line[(e - p) mod n]: wrap-free in the
    // middle (`u0..u1`), by index arithmetic at the ends.
    let u0 = p.div_ceil(2).min(hr);
    let u1 = ((n + p) / 2).clamp(u0, hr);
    let mid = &line[2 * u0 - p..2 * u1 - p];
    for ((e, o), pair) in ev[u0..u1]
        .iter_mut()
        .zip(od[u0..u1].iter_mut())
        .zip(mid.chunks_exact(2))
    {
        *e = pair[0];
        *o = pair[1];
    }
    for u in (0..u0).chain(u1..hr) {
        ev[u] = line[wrap(2 * u, p, n)];
        od[u] = line[wrap(2 * u + 1, p, n)];
    }
    // out[k] = sum_i tap[i] * ext[2k + i]: even taps read `ev[k + i/2]`, odd taps `od[k + i/2]`.
    let (lo_out, hi_out) = line.split_at_mut(h);
    let mut k0 = 0;
    while k0 + CH <= h {
        fwd_block::<T, CH>(ev, od, taps, k0, lo_out, hi_out);
        k0 += CH;
    }
    while k0 + 16 <= h {
        fwd_block::<T, 16>(ev, od, taps, k0, lo_out, hi_out);
        k0 += 16;
    }
    while k0 + 8 <= h {
        fwd_block::<T, 8>(ev, od, taps, k0, lo_out, hi_out);
        k0 += 8;
    }
    while k0 < h {
        fwd_block::<T, 1>(ev, od, taps, k0, lo_out, hi_out);
        k0 += 1;
    }
}

/// Forward outputs `k0..k0 + W` of [`forward_line`] from the even/odd split extended line.
#[inline(always)]
fn fwd_block<T: Float, const W: usize>(
    ev: &[T],
    od: &[T],
    taps: &FwdTaps<T>,
    k0: usize,
    lo_out: &mut [T],
    hi_out: &mut [T],
) {
    let mut al = [T::ZERO; W];
    let mut ah = [T::ZERO; W];
    for i in 0..taps.len() {
        let src = if i % 2 == 0 { ev } else { od };
        let s = &src[k0 + i / 2..k0 + i / 2 + W];
        let (a, b) = (taps.lo[i], taps.hi[i]);
        for j in 0..W {
            al[j] += a * s[j];
            ah[j] += b * s[j];
        }
    }
    lo_out[k0..k0 + W].copy_from_slice(&al);
    hi_out[k0..k0 + W].copy_from_slice(&ah);
}

/// One inverse periodization level on the contiguous `line` (approximation in `[0, n/2)`,
/// detail in `[n/2, n)`), in place. `scratch` at least [`inv_line_scratch_len`].
#[inline(always)]
pub(crate) fn inverse_line<T: Float, const CH: usize>(
    line: &mut [T],
    taps: &InvTaps<T>,
    scratch: &mut [T],
) {
    let n = line.len();
    let h = n / 2;
    let rows = h + taps.flen;
    let (ea, rest) = scratch.split_at_mut(rows);
    let ed = &mut rest[..rows];
    ea[taps.pad..taps.pad + h].copy_from_slice(&line[..h]);
    ed[taps.pad..taps.pad + h].copy_from_slice(&line[h..]);
    fill_wrap(ea, rows, taps.pad, h, 1);
    fill_wrap(ed, rows, taps.pad, h, 1);
    // The inputs are in the scratch now: both phases of each block are interleaved straight
    // into the line.
    let mut m0 = 0;
    while m0 + CH <= h {
        inv_pair::<T, CH>(ea, ed, taps, m0, line);
        m0 += CH;
    }
    while m0 + 16 <= h {
        inv_pair::<T, 16>(ea, ed, taps, m0, line);
        m0 += 16;
    }
    while m0 + 8 <= h {
        inv_pair::<T, 8>(ea, ed, taps, m0, line);
        m0 += 8;
    }
    while m0 < h {
        inv_pair::<T, 1>(ea, ed, taps, m0, line);
        m0 += 1;
    }
}

/// Outputs `2 * m0..2 * (m0 + W)` of [`inverse_line`] (both phases, interleaved into `line`).
#[inline(always)]
fn inv_pair<T: Float, const W: usize>(
    ea: &[T],
    ed: &[T],
    taps: &InvTaps<T>,
    m0: usize,
    line: &mut [T],
) {
    let mut x = [[T::ZERO; W]; 2];
    for (q, xq) in x.iter_mut().enumerate() {
        inv_block::<T, W>(ea, ed, taps, q, 0, m0, xq);
    }
    let out = &mut line[2 * m0..2 * (m0 + W)];
    for j in 0..W {
        out[2 * j] = x[0][j];
        out[2 * j + 1] = x[1][j];
    }
}

/// Phase-`q` outputs `m0..m0 + W` of [`inverse_line`] from the extended coefficients, into
/// `xq[o0..o0 + W]`.
#[inline(always)]
fn inv_block<T: Float, const W: usize>(
    ea: &[T],
    ed: &[T],
    taps: &InvTaps<T>,
    q: usize,
    o0: usize,
    m0: usize,
    xq: &mut [T],
) {
    let mut acc = [T::ZERO; W];
    let b = m0 + taps.base[q];
    for i in 0..taps.flen / 2 {
        let ra = &ea[b - i..b - i + W];
        let rd = &ed[b - i..b - i + W];
        let (x, y) = (taps.lo[q][i], taps.hi[q][i]);
        for j in 0..W {
            acc[j] += x * ra[j];
            acc[j] += y * rd[j];
        }
    }
    xq[o0..o0 + W].copy_from_slice(&acc);
}

/// Apply the `N x N` level matrix `m` (`out[j] = sum_r x[r] * m[r * N + j]`) to `W` adjacent
/// lines of element stride `stride` starting at `base`.
#[inline(always)]
fn matrix_cols<T: Float, const N: usize, const W: usize>(
    data: &mut [T],
    base: usize,
    stride: usize,
    m: &[T],
) {
    let mut x = [[T::ZERO; W]; N];
    for (r, xr) in x.iter_mut().enumerate() {
        let s = base + r * stride;
        xr.copy_from_slice(&data[s..s + W]);
    }
    let mut acc = [[T::ZERO; W]; N];
    for (r, xr) in x.iter().enumerate() {
        let row = &m[r * N..(r + 1) * N];
        for (aj, &mv) in acc.iter_mut().zip(row) {
            for c in 0..W {
                aj[c] += xr[c] * mv;
            }
        }
    }
    for (r, ar) in acc.iter().enumerate() {
        let s = base + r * stride;
        data[s..s + W].copy_from_slice(ar);
    }
}

/// One level on short strided lines (length `N`, element stride `stride`) given as runs of
/// adjacent lines, through the dense level matrix `m` (vectorised across each run).
#[inline(always)]
pub(crate) fn matrix_runs<T: Float, const N: usize>(
    data: &mut [T],
    runs: &[Run],
    stride: usize,
    m: &[T],
) {
    let m = &m[..N * N];
    for r in runs {
        let mut c = 0;
        while c + 8 <= r.len {
            matrix_cols::<T, N, 8>(data, r.base + c, stride, m);
            c += 8;
        }
        while c + 4 <= r.len {
            matrix_cols::<T, N, 4>(data, r.base + c, stride, m);
            c += 4;
        }
        while c < r.len {
            matrix_cols::<T, N, 1>(data, r.base + c, stride, m);
            c += 1;
        }
    }
}
