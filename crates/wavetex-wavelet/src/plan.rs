//! The codec's fast path: in-place multilevel N-D periodization transform in Mallat layout.
//!
//! After `L` levels along an axis of length `n`, positions `[0, n >> L)` hold the
//! approximation, then the detail of level `L` `[n >> L, n >> (L-1))`, ..., and the detail of
//! level 1 `[n/2, n)`. Level `l` transforms, along every axis with at least `l` levels, the
//! current all-low-pass box (each axis `d` at extent `n_d >> min(l - 1, L_d)`), which is
//! exactly PyWavelets' `wavedecn` with periodization, laid out in place.
//!
//! A [`Plan`] precomputes, for each (level, axis) pass, the lines to transform and a kernel
//! family (`Method`), all working in cache on one block at a time:
//! - contiguous lines (`stride == 1`): `n` in 2, 4, 8, 16 through a dense `n x n` level
//!   matrix; longer lines one by one, vectorised along the line (`contig`);
//! - strided lines: `n` in 2, 4, 8 through the level matrix across runs of adjacent lines;
//!   `n / 2 >= filter_len` read in place by the direct kernels (`kernel`), columns of a run in
//!   register-sized chunks; anything else in tiles gathered transposed into the [`Scratch`].
//!
//! On x86-64 the same code is also compiled for AVX2 and AVX-512F and picked at run time (no
//! FMA, same summation order in every path, so the result is bit-identical on every CPU; a
//! unit test checks every path). Blocks of a batch are independent: the result does not
//! depend on the thread count.

use rayon::prelude::*;

use crate::contig;
use crate::error::WaveletError;
use crate::float::Float;
use crate::kernel::{self, FwdTaps, InvTaps, LineMatrices, Lines, Run, SHORT_RUN};
use crate::wavelet::{max_dyadic_levels, Wavelet};

/// Maximum number of lines gathered into one scratch tile (long contiguous runs).
const TILE: usize = 256;

/// Runs at least this long on average get a tile each (no gather, see `forward_direct`).
const LONG_RUN: usize = 32;

/// Tile width for transposing gathers (lines with short runs, e.g. the contiguous last axis).
const TILE_TRANSPOSE: usize = 32;

/// One axis pass of one level: `tiles` of lines of length `n` with element stride `stride`.
#[derive(Debug, Clone)]
struct Step<T> {
    n: usize,
    stride: usize,
    runs: Vec<Run>,
    /// Offset of every line (for [`Lines::Cols`] tiles).
    bases: Vec<usize>,
    /// `(first run, end run, first line, columns)` per tile.
    tiles: Vec<(usize, usize, usize, usize)>,
    /// How the lines are transformed.
    method: Method<T>,
}

/// The kernel family of one [`Step`].
#[derive(Debug, Clone)]
enum Method<T> {
    /// Tiles of lines (`kernel`: in-place direct kernels or transposing gathers).
    Tiles,
    /// Short contiguous lines (`stride == 1`, `n` in 2, 4, 8, 16): dense level matrices.
    Matrix(LineMatrices<T>),
    /// Short strided lines (`n` in 2, 4, 8): dense level matrices across runs of lines.
    MatrixRuns(LineMatrices<T>),
    /// Longer contiguous lines, one at a time, vectorised along the line (`contig`).
    Line,
    /// Strided lines with `n / 2 >= filter_len`: every run of adjacent lines read in place by
    /// the direct kernels, whatever its length.
    Direct,
}

impl<T> Step<T> {
    #[inline]
    fn lines(&self, (r0, r1, c0, cols): (usize, usize, usize, usize)) -> (Lines<'_>, usize) {
        if (r1 - r0) * SHORT_RUN > cols {
            (Lines::Cols(&self.bases[c0..c0 + cols]), cols)
        } else {
            (Lines::Runs(&self.runs[r0..r1]), cols)
        }
    }
}

/// Reusable scratch memory for [`Plan::forward`] / [`Plan::inverse`] (one per thread).
#[derive(Debug, Clone, Default)]
pub struct Scratch<T> {
    buf: Vec<T>,
}

impl<T: Float> Scratch<T> {
    /// Scratch sized for `plan` (no further allocation when used with it).
    pub fn new(plan: &Plan<T>) -> Self {
        Scratch {
            buf: vec![T::ZERO; plan.scratch_len],
        }
    }
}

/// A precomputed in-place multilevel transform of blocks of one shape.
#[derive(Debug, Clone)]
pub struct Plan<T> {
    wavelet: Wavelet,
    shape: Vec<usize>,
    levels: Vec<usize>,
    block_len: usize,
    fwd: FwdTaps<T>,
    inv: InvTaps<T>,
    /// Forward passes in execution order (the inverse runs them backwards).
    steps: Vec<Step<T>>,
    scratch_len: usize,
}

impl<T: Float> Plan<T> {
    /// Plan the transform of a row-major block of `shape`, with `levels[d]` periodization levels
    /// along axis `d` (0 = untouched). Each transformed `shape[d]` must be divisible by
    /// `2^levels[d]` ([`max_dyadic_levels`]).
    pub fn new(
        wavelet: &Wavelet,
        shape: &[usize],
        levels: &[usize],
    ) -> Result<Plan<T>, WaveletError> {
        if shape.len() != levels.len() {
            return Err(WaveletError::InvalidInput(format!(
                "shape has {} axes but {} level counts were given",
                shape.len(),
                levels.len()
            )));
        }
        let block_len = shape.iter().try_fold(1usize, |a, &b| {
            a.checked_mul(b)
                .ok_or_else(|| WaveletError::Limit(format!("shape {shape:?} overflows usize")))
        })?;
        for (axis, (&len, &l)) in shape.iter().zip(levels).enumerate() {
            let max = max_dyadic_levels(len);
            if l > 0 && (len == 0 || l > max) {
                return Err(WaveletError::NotDivisible {
                    axis,
                    len,
                    levels: l,
                    max,
                });
            }
        }
        let nd = shape.len();
        let mut strides = vec![1usize; nd];
        for d in (0..nd.saturating_sub(1)).rev() {
            strides[d] = strides[d + 1] * shape[d + 1];
        }
        let flen = wavelet.filter_len();
        let max_l = levels.iter().copied().max().unwrap_or(0);
        let fwd64 = FwdTaps::<f64>::new(wavelet.dec_lo(), wavelet.dec_hi());
        let inv64 = InvTaps::<f64>::new(wavelet.rec_lo(), wavelet.rec_hi());
        let mut steps = Vec::new();
        let mut scratch_len = 0;
        for l in 1..=max_l {
            let ext: Vec<usize> = shape
                .iter()
                .zip(levels)
                .map(|(&n, &ld)| n >> (l - 1).min(ld))
                .collect();
            for (a, _) in levels.iter().enumerate().filter(|(_, &la)| la >= l) {
                let mut step = make_step(&ext, &strides, a);
                step.method = match (step.stride, step.n) {
                    (1, 2 | 4 | 8 | 16) => {
                        Method::Matrix(LineMatrices::new(step.n, &fwd64, &inv64))
                    }
                    (1, _) => Method::Line,
                    (_, 2 | 4 | 8) => Method::MatrixRuns(LineMatrices::new(step.n, &fwd64, &inv64)),
                    (_, n) if n / 2 >= flen => Method::Direct,
                    _ => Method::Tiles,
                };
                let cols_max = step.tiles.iter().map(|t| t.3).max().unwrap_or(0);
                scratch_len = scratch_len
                    .max(kernel::fwd_scratch_len(step.n, flen, cols_max))
                    .max(kernel::inv_scratch_len(step.n, flen, cols_max))
                    .max(contig::fwd_line_scratch_len(step.n, flen))
                    .max(contig::inv_line_scratch_len(step.n, flen));
                steps.push(step);
            }
        }
        Ok(Plan {
            wavelet: *wavelet,
            shape: shape.to_vec(),
            levels: levels.to_vec(),
            block_len,
            fwd: FwdTaps::new(wavelet.dec_lo(), wavelet.dec_hi()),
            inv: InvTaps::new(wavelet.rec_lo(), wavelet.rec_hi()),
            steps,
            scratch_len,
        })
    }

    /// Block shape.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Levels per axis.
    pub fn levels(&self) -> &[usize] {
        &self.levels
    }

    /// Elements per block.
    pub fn block_len(&self) -> usize {
        self.block_len
    }

    /// The wavelet.
    pub fn wavelet(&self) -> &Wavelet {
        &self.wavelet
    }

    fn check(&self, len: usize, what: &str) -> Result<(), WaveletError> {
        if len != self.block_len {
            return Err(WaveletError::InvalidInput(format!(
                "{what}: buffer has {len} elements, block shape {:?} needs {}",
                self.shape, self.block_len
            )));
        }
        Ok(())
    }

    /// Forward transform of one block in place.
    pub fn forward(&self, data: &mut [T], scratch: &mut Scratch<T>) -> Result<(), WaveletError> {
        self.check(data.len(), "forward")?;
        self.forward_block(data, scratch);
        Ok(())
    }

    /// Inverse transform of one block in place.
    pub fn inverse(&self, data: &mut [T], scratch: &mut Scratch<T>) -> Result<(), WaveletError> {
        self.check(data.len(), "inverse")?;
        self.inverse_block(data, scratch);
        Ok(())
    }

    fn ensure(&self, scratch: &mut Scratch<T>) {
        if scratch.buf.len() < self.scratch_len {
            scratch.buf.resize(self.scratch_len, T::ZERO);
        }
    }

    fn forward_block(&self, data: &mut [T], scratch: &mut Scratch<T>) {
        self.ensure(scratch);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F (checked just above).
            unsafe { self.forward_avx512(data, &mut scratch.buf) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { self.forward_avx2(data, &mut scratch.buf) };
            return;
        }
        if kernel::chunk::<T>() == 32 {
            self.forward_generic::<32>(data, &mut scratch.buf);
        } else {
            self.forward_generic::<16>(data, &mut scratch.buf);
        }
    }

    fn inverse_block(&self, data: &mut [T], scratch: &mut Scratch<T>) {
        self.ensure(scratch);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F (checked just above).
            unsafe { self.inverse_avx512(data, &mut scratch.buf) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { self.inverse_avx2(data, &mut scratch.buf) };
            return;
        }
        if kernel::chunk::<T>() == 32 {
            self.inverse_generic::<32>(data, &mut scratch.buf);
        } else {
            self.inverse_generic::<16>(data, &mut scratch.buf);
        }
    }

    /// The same code compiled for AVX2 (wider vectors; no FMA, so results are bit-identical to
    /// the generic path).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn forward_avx2(&self, data: &mut [T], buf: &mut [T]) {
        if kernel::chunk::<T>() == 32 {
            self.forward_generic::<32>(data, buf);
        } else {
            self.forward_generic::<16>(data, buf);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn inverse_avx2(&self, data: &mut [T], buf: &mut [T]) {
        if kernel::chunk::<T>() == 32 {
            self.inverse_generic::<32>(data, buf);
        } else {
            self.inverse_generic::<16>(data, buf);
        }
    }

    /// The same code compiled for AVX-512F (no FMA either: bit-identical results).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn forward_avx512(&self, data: &mut [T], buf: &mut [T]) {
        if kernel::chunk::<T>() == 32 {
            self.forward_generic::<64>(data, buf);
        } else {
            self.forward_generic::<32>(data, buf);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn inverse_avx512(&self, data: &mut [T], buf: &mut [T]) {
        if kernel::chunk::<T>() == 32 {
            self.inverse_generic::<64>(data, buf);
        } else {
            self.inverse_generic::<32>(data, buf);
        }
    }

    /// Forward passes with register-accumulator chunks of `CH` columns (a multiple of the
    /// vector width; any `CH` gives the same numbers).
    #[inline(always)]
    fn forward_generic<const CH: usize>(&self, data: &mut [T], buf: &mut [T]) {
        for s in &self.steps {
            match &s.method {
                Method::Matrix(m) => {
                    matrix_pass(data, &s.bases, s.n, &m.fwd);
                    continue;
                }
                Method::MatrixRuns(m) => {
                    matrix_runs_pass(data, &s.runs, s.stride, s.n, &m.fwd);
                    continue;
                }
                Method::Line => {
                    for &b in &s.bases {
                        let line = &mut data[b..b + s.n];
                        contig::forward_line::<T, CH>(line, &self.fwd, buf);
                    }
                    continue;
                }
                Method::Direct => {
                    for &run in &s.runs {
                        kernel::forward_direct::<T, CH>(data, run, s.n, s.stride, &self.fwd, buf);
                    }
                    continue;
                }
                Method::Tiles => {}
            }
            for &tile in &s.tiles {
                let (lines, cols) = s.lines(tile);
                if let (Lines::Runs(&[run]), true) = (lines, s.n >= self.fwd.len()) {
                    kernel::forward_direct::<T, CH>(data, run, s.n, s.stride, &self.fwd, buf);
                } else {
                    kernel::forward_tile::<T, CH>(data, lines, cols, s.n, s.stride, &self.fwd, buf);
                }
            }
        }
    }

    /// Inverse passes, chunks as in [`Plan::forward_generic`].
    #[inline(always)]
    fn inverse_generic<const CH: usize>(&self, data: &mut [T], buf: &mut [T]) {
        for s in self.steps.iter().rev() {
            match &s.method {
                Method::Matrix(m) => {
                    matrix_pass(data, &s.bases, s.n, &m.inv);
                    continue;
                }
                Method::MatrixRuns(m) => {
                    matrix_runs_pass(data, &s.runs, s.stride, s.n, &m.inv);
                    continue;
                }
                Method::Line => {
                    for &b in &s.bases {
                        let line = &mut data[b..b + s.n];
                        contig::inverse_line::<T, CH>(line, &self.inv, buf);
                    }
                    continue;
                }
                Method::Direct => {
                    for &run in &s.runs {
                        kernel::inverse_direct::<T, CH>(data, run, s.n, s.stride, &self.inv, buf);
                    }
                    continue;
                }
                Method::Tiles => {}
            }
            for &tile in &s.tiles {
                let (lines, cols) = s.lines(tile);
                if let (Lines::Runs(&[run]), true) = (lines, s.n / 2 >= self.inv.flen) {
                    kernel::inverse_direct::<T, CH>(data, run, s.n, s.stride, &self.inv, buf);
                } else {
                    kernel::inverse_tile::<T, CH>(data, lines, cols, s.n, s.stride, &self.inv, buf);
                }
            }
        }
    }

    fn batch(&self, data: &mut [T], inverse: bool) -> Result<(), WaveletError> {
        if self.block_len == 0 || !data.len().is_multiple_of(self.block_len) {
            return Err(WaveletError::InvalidInput(format!(
                "batch of {} elements is not a whole number of {}-element blocks",
                data.len(),
                self.block_len
            )));
        }
        let blocks = data.len() / self.block_len;
        // A few chunks per thread for load balance; one scratch per chunk (not per block).
        let per = blocks.div_ceil(rayon::current_num_threads() * 4).max(1);
        data.par_chunks_mut(per * self.block_len).for_each(|chunk| {
            let mut scratch = Scratch::new(self);
            for b in chunk.chunks_exact_mut(self.block_len) {
                if inverse {
                    self.inverse_block(b, &mut scratch);
                } else {
                    self.forward_block(b, &mut scratch);
                }
            }
        });
        Ok(())
    }

    /// Forward transform of every block of a batch (contiguous equal-shaped blocks) in parallel.
    /// The result does not depend on the thread count (blocks are independent).
    pub fn forward_batch(&self, data: &mut [T]) -> Result<(), WaveletError> {
        self.batch(data, false)
    }

    /// Inverse of [`Plan::forward_batch`].
    pub fn inverse_batch(&self, data: &mut [T]) -> Result<(), WaveletError> {
        self.batch(data, true)
    }

    /// Axes transformed at level `l` (those with at least `l` levels): helper for band numbering.
    fn active_axes(&self, l: usize) -> Vec<usize> {
        (0..self.shape.len())
            .filter(|&d| self.levels[d] >= l)
            .collect()
    }

    /// Number of distinct band ids [`Plan::band_map`] uses: `1 + sum_l (2^{k_l} - 1)`, `k_l` the
    /// number of axes transformed at level `l`.
    pub fn band_count(&self) -> usize {
        let max_l = self.levels.iter().copied().max().unwrap_or(0);
        1 + (1..=max_l)
            .map(|l| (1usize << self.active_axes(l).len()) - 1)
            .sum::<usize>()
    }

    /// Sub-band id of every coefficient position of a block (row-major, `block_len` entries).
    ///
    /// Numbering: `0` is the coarsest all-low-pass band. Then levels from the coarsest
    /// (`max(levels)`) to level 1; within a level, the bands in PyWavelets key order: with the
    /// `k` axes transformed at that level (ascending) read as bits (first axis most significant,
    /// `a` = 0, `d` = 1), key value `v` in `1..2^k` gets id `1 + (bands of coarser levels) + v - 1`.
    /// Errors with [`WaveletError::Limit`] when more than 256 bands would be needed.
    pub fn band_map(&self) -> Result<Vec<u8>, WaveletError> {
        let count = self.band_count();
        if count > 256 {
            return Err(WaveletError::Limit(format!(
                "{count} sub-bands do not fit a u8 band id"
            )));
        }
        let nd = self.shape.len();
        let max_l = self.levels.iter().copied().max().unwrap_or(0);
        // offset[l] = first id of level l.
        let mut offset = vec![0usize; max_l + 2];
        let mut next = 1;
        for l in (1..=max_l).rev() {
            offset[l] = next;
            next += (1usize << self.active_axes(l).len()) - 1;
        }
        // Per axis and position: level at which the position left the approximation
        // (usize::MAX when it never did).
        let exit: Vec<Vec<usize>> = (0..nd)
            .map(|d| {
                let n = self.shape[d];
                let ld = self.levels[d];
                (0..n)
                    .map(|p| {
                        if p < n >> ld {
                            usize::MAX
                        } else {
                            (1..=ld).find(|&j| p >= n >> j).unwrap_or(usize::MAX)
                        }
                    })
                    .collect()
            })
            .collect();
        let mut map = vec![0u8; self.block_len];
        let mut idx = vec![0usize; nd];
        for m in map.iter_mut() {
            let l = (0..nd).map(|d| exit[d][idx[d]]).min().unwrap_or(usize::MAX);
            if l != usize::MAX {
                let mut key = 0usize;
                for d in 0..nd {
                    if self.levels[d] >= l {
                        key = (key << 1) | usize::from(exit[d][idx[d]] == l);
                    }
                }
                *m = (offset[l] + key - 1) as u8;
            }
            for d in (0..nd).rev() {
                idx[d] += 1;
                if idx[d] < self.shape[d] {
                    break;
                }
                idx[d] = 0;
            }
        }
        Ok(map)
    }
}

/// One level on short contiguous lines through the dense level matrix `m`.
#[inline(always)]
fn matrix_pass<T: Float>(data: &mut [T], bases: &[usize], n: usize, m: &[T]) {
    match n {
        2 => kernel::matrix_lines::<T, 2>(data, bases, m),
        4 => kernel::matrix_lines::<T, 4>(data, bases, m),
        8 => kernel::matrix_lines::<T, 8>(data, bases, m),
        _ => kernel::matrix_lines::<T, 16>(data, bases, m),
    }
}

/// One level on short strided lines through the dense level matrix `m`.
#[inline(always)]
fn matrix_runs_pass<T: Float>(data: &mut [T], runs: &[Run], stride: usize, n: usize, m: &[T]) {
    match n {
        2 => contig::matrix_runs::<T, 2>(data, runs, stride, m),
        4 => contig::matrix_runs::<T, 4>(data, runs, stride, m),
        _ => contig::matrix_runs::<T, 8>(data, runs, stride, m),
    }
}

/// Lines along axis `a` of the box `ext` (inside an array with `strides`), grouped into runs of
/// consecutive offsets and split into tiles of at most [`TILE`] lines.
fn make_step<T>(ext: &[usize], strides: &[usize], a: usize) -> Step<T> {
    let nd = ext.len();
    let mut bases = Vec::new();
    let others: Vec<usize> = (0..nd).filter(|&d| d != a).collect();
    let count: usize = others.iter().map(|&d| ext[d]).product();
    let mut idx = vec![0usize; others.len()];
    for _ in 0..count {
        bases.push(
            others
                .iter()
                .zip(&idx)
                .map(|(&d, &i)| i * strides[d])
                .sum::<usize>(),
        );
        for j in (0..others.len()).rev() {
            idx[j] += 1;
            if idx[j] < ext[others[j]] {
                break;
            }
            idx[j] = 0;
        }
    }
    // Group into runs of consecutive offsets, never longer than a tile.
    let mut runs: Vec<Run> = Vec::new();
    for &b in &bases {
        match runs.last_mut() {
            Some(r) if r.base + r.len == b && r.len < TILE => r.len += 1,
            _ => runs.push(Run { base: b, len: 1 }),
        }
    }
    // Short runs mean a transposing gather (line by line): keep such tiles narrow so the
    // scratch stays in L1 and its rows do not alias the same cache sets.
    // Long runs: one run per tile, read in place by the direct kernels.
    let tile = if runs.len() * SHORT_RUN > bases.len() {
        TILE_TRANSPOSE
    } else if runs.len() * LONG_RUN <= bases.len() {
        1
    } else {
        TILE
    };
    let mut tiles = Vec::new();
    let mut start = 0;
    let mut first_line = 0;
    let mut cols = 0;
    for (i, r) in runs.iter().enumerate() {
        if cols > 0 && cols + r.len > tile {
            tiles.push((start, i, first_line, cols));
            start = i;
            first_line += cols;
            cols = 0;
        }
        cols += r.len;
    }
    if cols > 0 {
        tiles.push((start, runs.len(), first_line, cols));
    }
    Step {
        n: ext[a],
        stride: strides[a],
        runs,
        bases,
        tiles,
        method: Method::Tiles,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every instruction-set path and chunk width gives the same bits (no FMA, same summation
    /// order everywhere), forward and inverse, on shapes that use every [`Method`].
    fn same_bits_on_every_path<T: Float>(to_bits: fn(T) -> u64) {
        let w = Wavelet::from_name("db4").unwrap();
        for (shape, levels) in [
            (vec![36usize, 8, 8], vec![2usize, 2, 2]),
            (vec![64, 16, 40], vec![2, 3, 1]),
            (vec![6, 20, 64], vec![1, 2, 3]),
        ] {
            let plan = Plan::<T>::new(&w, &shape, &levels).unwrap();
            let x: Vec<T> = (0..plan.block_len())
                .map(|i| T::from_f64(((i * 7919 + 13) % 1009) as f64 / 504.5 - 1.0))
                .collect();
            let mut buf = vec![T::ZERO; plan.scratch_len];
            let run = |f: &dyn Fn(&mut [T], &mut [T]), inv: bool, buf: &mut [T]| {
                let mut d = x.clone();
                if inv {
                    plan.forward_generic::<16>(&mut d, buf);
                }
                f(&mut d, buf);
                d.iter().map(|&v| to_bits(v)).collect::<Vec<_>>()
            };
            for inv in [false, true] {
                let go = |d: &mut [T], b: &mut [T], ch: usize| match (inv, ch) {
                    (false, 8) => plan.forward_generic::<8>(d, b),
                    (false, _) => plan.forward_generic::<64>(d, b),
                    (true, 8) => plan.inverse_generic::<8>(d, b),
                    (true, _) => plan.inverse_generic::<64>(d, b),
                };
                let base = run(&|d, b| go(d, b, 8), inv, &mut buf);
                assert_eq!(base, run(&|d, b| go(d, b, 64), inv, &mut buf), "{shape:?}");
                #[cfg(target_arch = "x86_64")]
                for (feature, detected) in [
                    ("avx2", std::arch::is_x86_feature_detected!("avx2")),
                    ("avx512f", std::arch::is_x86_feature_detected!("avx512f")),
                ] {
                    if !detected {
                        eprintln!("{feature} not available: path not checked");
                        continue;
                    }
                    let got = run(
                        // SAFETY: the feature was detected just above.
                        &|d, b| unsafe {
                            match (feature, inv) {
                                ("avx2", false) => plan.forward_avx2(d, b),
                                ("avx2", true) => plan.inverse_avx2(d, b),
                                (_, false) => plan.forward_avx512(d, b),
                                (_, true) => plan.inverse_avx512(d, b),
                            }
                        },
                        inv,
                        &mut buf,
                    );
                    assert_eq!(base, got, "{feature} {shape:?} inverse={inv}");
                }
            }
        }
    }

    #[test]
    fn every_path_gives_the_same_bits_f32() {
        same_bits_on_every_path::<f32>(|v| u64::from(v.to_bits()));
    }

    #[test]
    fn every_path_gives_the_same_bits_f64() {
        same_bits_on_every_path::<f64>(f64::to_bits);
    }
}
