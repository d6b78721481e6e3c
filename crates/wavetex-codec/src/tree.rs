//! Context-adaptive coder for a matrix of quantised coefficients whose rows and columns each form
//! a tree: rows are, e.g., the surface coefficients of a RAHT (coarse to fine, each with a parent
//! row), columns the view-axis wavelet coefficients times colour channels (each with a parent
//! column, the same position one view level coarser).
//!
//! Values are `q[row * cols + col]`. The stream codes column by column, in column order, and in
//! each column row by row, so a coefficient's row parent and column parent are always decoded
//! before it (both must have smaller indices; [`TreeCoder::new`] checks). Per column:
//!
//! 1. a **column flag** (any nonzero), context = column class;
//! 2. per row, **significance** with context (column class, row class, the row parent's magnitude
//!    capped at 2, the column parent's magnitude capped at 2, and the neighbourhood: the previous
//!    row's significance, plus, with [`TreeCoder::with_sibling_contexts`], the magnitude of the
//!    same row in the *sibling* column, the previous column when it has the same class; the
//!    neighbourhood term is that sum capped at 2);
//! 3. for a nonzero value, its **sign** (bypass; with sibling contexts, context = column class x
//!    the signs of the sibling and of the column parent), a **greater-than-one** flag (context =
//!    column class x row class x parent magnitude x sibling magnitude capped at 2), then
//!    `|q| - 2` as up to 10 context-coded unary bins (per column class x sibling magnitude) and
//!    an adaptive Exp-Golomb escape (per column class).
//!
//! Without sibling contexts the sibling counts as 0 everywhere and the sign is bypass-coded: the
//! stream of files written before them.
//!
//! The stream is the raw range-coder output with no header: the caller knows the shape (from the
//! geometry the decoder rebuilds). The decoder checks that it consumed its input exactly and never
//! allocates more than `rows * cols` values, which the caller bounds.

use crate::error::{CodecError, Result};
use crate::quant::MAX_INDEX;
use crate::rc::{Context, Decoder, Encoder, ExpGolomb};

/// "No parent" in [`TreeShape`]'s parent arrays.
pub const NO_PARENT: u32 = u32::MAX;
/// Row classes the coder distinguishes (larger classes are clamped).
pub const ROW_CLASSES: usize = 16;
/// Column classes the coder distinguishes (larger classes are rejected).
pub const COL_CLASSES: usize = 64;
const UNARY: usize = 10;
const SIG_PER: usize = 3 * 3 * 3;
const SIGN_PER: usize = 9;
/// Most coded positions (significance bins) one byte of a tree-coder stream can hold: each costs
/// at least `-log2(1 - 71/32768)` = 0.0031 bits.
pub const SIG_BINS_PER_BYTE: usize = 2600;

/// The two trees of a coefficient matrix.
#[derive(Debug, Clone, Copy)]
pub struct TreeShape<'a> {
    /// Per row: its parent row (`< row`) or [`NO_PARENT`].
    pub row_parent: &'a [u32],
    /// Per row: its context class (e.g. the octree scale), clamped to `ROW_CLASSES - 1`.
    pub row_class: &'a [u8],
    /// Per column: its parent column (`< col`) or [`NO_PARENT`].
    pub col_parent: &'a [u32],
    /// Per column: its context class (`< COL_CLASSES`).
    pub col_class: &'a [u8],
}

/// The coder for one [`TreeShape`].
#[derive(Debug, Clone)]
pub struct TreeCoder {
    siblings: bool,
    row_parent: Vec<u32>,
    row_class: Vec<u8>,
    col_parent: Vec<u32>,
    col_class: Vec<u8>,
}

struct Model {
    col: Vec<Context>,
    sig: Vec<Context>,
    gt1: Vec<Context>,
    sign: Vec<Context>,
    unary: Vec<Context>,
    mag: Vec<ExpGolomb>,
}

impl Model {
    fn new() -> Self {
        Model {
            col: vec![Context::new(); COL_CLASSES],
            sig: vec![Context::new(); COL_CLASSES * ROW_CLASSES * SIG_PER],
            gt1: vec![Context::new(); COL_CLASSES * ROW_CLASSES * 9],
            sign: vec![Context::new(); COL_CLASSES * SIGN_PER],
            unary: vec![Context::new(); COL_CLASSES * 3 * UNARY],
            mag: vec![ExpGolomb::default(); COL_CLASSES],
        }
    }
}

/// `v` rounded to the nearest index (half away from zero), clamped to [`MAX_INDEX`]; 0 for a
/// non-finite value.
fn round_index(v: f32) -> i32 {
    if !v.is_finite() {
        return 0;
    }
    let a = (v.abs() + 0.5).floor().min(MAX_INDEX as f32) as i32;
    if v < 0.0 {
        -a
    } else {
        a
    }
}

fn cap(q: i32) -> usize {
    (q.unsigned_abs() as usize).min(2)
}

/// 0 for zero, 1 for positive, 2 for negative.
fn sign3(q: i32) -> usize {
    match q.signum() {
        1 => 1,
        -1 => 2,
        _ => 0,
    }
}

/// The contexts of one coefficient ([`TreeCoder::contexts`]).
#[derive(Clone, Copy)]
struct Ctxs {
    sig: usize,
    gt1: usize,
    /// First of the `UNARY` unary contexts.
    unary: usize,
    /// `None`: bypass-coded.
    sign: Option<usize>,
}

impl TreeCoder {
    /// Checks the trees (lengths, parents before children, classes in range).
    pub fn new(shape: &TreeShape<'_>) -> Result<Self> {
        let rows = shape.row_parent.len();
        let cols = shape.col_parent.len();
        if shape.row_class.len() != rows || shape.col_class.len() != cols {
            return Err(CodecError::invalid(format!(
                "tree coder: {rows} row parents but {} row classes, {cols} column parents but {} \
                 column classes",
                shape.row_class.len(),
                shape.col_class.len()
            )));
        }
        for (i, &p) in shape.row_parent.iter().enumerate() {
            if p != NO_PARENT && p as usize >= i {
                return Err(CodecError::invalid(format!(
                    "tree coder: row {i} has parent {p} (must come before it)"
                )));
            }
        }
        for (i, &p) in shape.col_parent.iter().enumerate() {
            if p != NO_PARENT && p as usize >= i {
                return Err(CodecError::invalid(format!(
                    "tree coder: column {i} has parent {p} (must come before it)"
                )));
            }
        }
        if let Some(c) = shape.col_class.iter().find(|&&c| c as usize >= COL_CLASSES) {
            return Err(CodecError::invalid(format!(
                "tree coder: column class {c} (at most {})",
                COL_CLASSES - 1
            )));
        }
        Ok(TreeCoder {
            siblings: false,
            row_parent: shape.row_parent.to_vec(),
            row_class: shape
                .row_class
                .iter()
                .map(|&c| c.min(ROW_CLASSES as u8 - 1))
                .collect(),
            col_parent: shape.col_parent.to_vec(),
            col_class: shape.col_class.to_vec(),
        })
    }

    /// The same coder with the sibling column in its contexts (`on`) or without it (the
    /// streams of earlier files): see the module documentation. The stream depends on it, so the
    /// decoder must be made the same way as the encoder.
    ///
    /// The columns of a view band are the view-axis coefficients of neighbouring view positions,
    /// and a texel that needs a coefficient at one position usually needs one at the next, often
    /// of the same sign: the sibling's value enters the significance, sign, greater-than-one and
    /// unary contexts (docs/RESULTS.md, "Sibling contexts in the residual coder" has the
    /// measurements).
    pub fn with_sibling_contexts(mut self, on: bool) -> Self {
        self.siblings = on;
        self
    }

    /// Whether [`TreeCoder::with_sibling_contexts`] is on.
    pub fn sibling_contexts(&self) -> bool {
        self.siblings
    }

    /// Rows of the matrix.
    pub fn rows(&self) -> usize {
        self.row_parent.len()
    }

    /// Columns of the matrix.
    pub fn cols(&self) -> usize {
        self.col_parent.len()
    }

    /// The sibling column of `c` (the previous column, when it has the same class), if
    /// sibling contexts are on.
    #[inline]
    fn sibling(&self, c: usize) -> Option<usize> {
        (self.siblings && c > 0 && self.col_class[c - 1] == self.col_class[c]).then(|| c - 1)
    }

    /// The contexts of row `r` in column `c`, from the values that decide them: the row
    /// parent's (in the same column; `None` without a parent), the column parent's (in the same
    /// row; `None` without one), whether the previous row of the column is nonzero, and the
    /// sibling column's value in the same row (0 without a sibling).
    #[inline]
    fn contexts(
        &self,
        r: usize,
        c: usize,
        row_parent: Option<i32>,
        col_parent: Option<i32>,
        prev_nonzero: bool,
        sibling: i32,
    ) -> Ctxs {
        let cc = self.col_class[c] as usize;
        let rc = self.row_class[r] as usize;
        let pc = row_parent.map_or(1, cap);
        let vc = col_parent.map_or(1, cap);
        let sc = cap(sibling);
        let nc = (usize::from(prev_nonzero) + sc).min(2);
        Ctxs {
            sig: (cc * ROW_CLASSES + rc) * SIG_PER + (pc * 3 + vc) * 3 + nc,
            gt1: ((cc * ROW_CLASSES + rc) * 3 + pc) * 3 + sc,
            unary: (cc * 3 + sc) * UNARY,
            sign: self
                .siblings
                .then(|| cc * SIGN_PER + sign3(sibling) * 3 + sign3(col_parent.unwrap_or(0))),
        }
    }

    /// [`TreeCoder::contexts`] read from the whole matrix `q` (the encoder's view).
    #[inline]
    fn contexts_in(&self, q: &[i32], r: usize, c: usize, cols: usize) -> Ctxs {
        let rp = self.row_parent[r];
        let cp = self.col_parent[c];
        self.contexts(
            r,
            c,
            (rp != NO_PARENT).then(|| q[rp as usize * cols + c]),
            (cp != NO_PARENT).then(|| q[r * cols + cp as usize]),
            r > 0 && q[(r - 1) * cols + c] != 0,
            self.sibling(c).map_or(0, |s| q[r * cols + s]),
        )
    }

    /// Codes `q[row * cols + col]`; magnitudes must not exceed [`MAX_INDEX`].
    pub fn encode(&self, q: &[i32]) -> Result<Vec<u8>> {
        self.check_len(q.len())?;
        if let Some(v) = q.iter().find(|v| v.unsigned_abs() > MAX_INDEX as u32) {
            return Err(CodecError::invalid(format!(
                "tree coder: value {v} beyond the largest index {MAX_INDEX}"
            )));
        }
        let mut q = q.to_vec();
        Ok(self.code(&mut q, None))
    }

    /// Quantises `x` (values in quantiser steps: the reconstruction of index `k` is `k`) and codes
    /// it, choosing each index by rate and distortion as HEVC encoders' RDOQ does: per value, in
    /// coding order, the rounded index `k` and `k - 1` toward zero are compared by
    /// `(x - k)^2 + lambda * bits`, the bits estimated from the adaptive contexts' state at that
    /// point of the stream (greedy: the choice's effect on later contexts is not looked ahead).
    /// `lambda` is in squared steps per bit; 0 gives plain rounding. The stream is what
    /// [`TreeCoder::decode`] reads; the chosen indices are returned with it. Non-finite values
    /// code as 0.
    pub fn encode_rdo(&self, x: &[f32], lambda: f64) -> Result<(Vec<u8>, Vec<i32>)> {
        self.check_len(x.len())?;
        let mut q: Vec<i32> = x.iter().map(|&v| round_index(v)).collect();
        let stream = self.code(&mut q, Some((x, lambda.max(0.0))));
        Ok((stream, q))
    }

    fn check_len(&self, n: usize) -> Result<()> {
        let (rows, cols) = (self.rows(), self.cols());
        if rows.checked_mul(cols) != Some(n) {
            return Err(CodecError::invalid(format!(
                "tree coder: {n} values for {rows} x {cols}"
            )));
        }
        Ok(())
    }

    /// Bits of coding magnitude `a >= 1` with sign `neg` at the contexts' present state.
    fn magnitude_cost(m: &Model, x: &Ctxs, neg: bool, a: u32) -> f64 {
        let sign = x.sign.map_or(1.0, |s| m.sign[s].cost(neg));
        let mut bits = m.sig[x.sig].cost(true) + sign + m.gt1[x.gt1].cost(a > 1);
        if a > 1 {
            let rest = a - 2;
            for (i, ctx) in m.unary[x.unary..x.unary + UNARY].iter().enumerate() {
                let more = rest > i as u32;
                bits += ctx.cost(more);
                if !more {
                    return bits;
                }
            }
            // The Exp-Golomb escape at about one bit per prefix and suffix bit.
            let k = 32 - (rest - UNARY as u32 + 1).leading_zeros();
            bits += f64::from(2 * k - 1);
        }
        bits
    }

    /// The coding loop of [`TreeCoder::encode`] and [`TreeCoder::encode_rdo`] (with the values
    /// and lambda): `q` holds the indices to code and, with `rdo`, receives the chosen ones.
    fn code(&self, q: &mut [i32], rdo: Option<(&[f32], f64)>) -> Vec<u8> {
        let (rows, cols) = (self.rows(), self.cols());
        let mut m = Model::new();
        let mut enc = Encoder::new();
        for c in 0..cols {
            let cc = self.col_class[c] as usize;
            let any = (0..rows).any(|r| q[r * cols + c] != 0);
            enc.bit(&mut m.col[cc], any);
            if !any {
                continue;
            }
            for r in 0..rows {
                let i = r * cols + c;
                let cx = self.contexts_in(q, r, c, cols);
                if let Some((x, lambda)) = rdo {
                    let k = q[i].unsigned_abs();
                    if k >= 1 && k <= UNARY as u32 + 2 {
                        let ax = f64::from(x[i].abs());
                        let neg = x[i] < 0.0;
                        let j = |a: u32| -> f64 {
                            let d = ax - f64::from(a);
                            let bits = if a == 0 {
                                m.sig[cx.sig].cost(false)
                            } else {
                                Self::magnitude_cost(&m, &cx, neg, a)
                            };
                            d * d + lambda * bits
                        };
                        if j(k - 1) < j(k) {
                            let a = (k - 1) as i32;
                            q[i] = if x[i] < 0.0 { -a } else { a };
                        }
                    }
                }
                let v = q[i];
                enc.bit(&mut m.sig[cx.sig], v != 0);
                if v == 0 {
                    continue;
                }
                match cx.sign {
                    Some(s) => enc.bit(&mut m.sign[s], v < 0),
                    None => enc.bypass(v < 0),
                }
                let a = v.unsigned_abs();
                enc.bit(&mut m.gt1[cx.gt1], a > 1);
                if a > 1 {
                    let rest = a - 2;
                    let un = &mut m.unary[cx.unary..cx.unary + UNARY];
                    let mut done = false;
                    for (i, ctx) in un.iter_mut().enumerate() {
                        let more = rest > i as u32;
                        enc.bit(ctx, more);
                        if !more {
                            done = true;
                            break;
                        }
                    }
                    if !done {
                        m.mag[cc].encode(&mut enc, rest - UNARY as u32);
                    }
                }
            }
        }
        enc.finish()
    }

    /// Decodes a stream written by [`TreeCoder::encode`] for the same shape into the whole
    /// matrix, `q[row * cols + col]`.
    pub fn decode(&self, data: &[u8]) -> Result<Vec<i32>> {
        let (rows, cols) = (self.rows(), self.cols());
        let n = rows
            .checked_mul(cols)
            .ok_or_else(|| CodecError::limits("tree coder: rows x columns overflow"))?;
        let mut sink = Dense {
            q: vec![0i32; n],
            cols,
        };
        self.decode_into(data, &mut sink)?;
        Ok(sink.q)
    }

    /// Decodes the same stream as [`TreeCoder::decode`] into its nonzero values alone, column by
    /// column: memory in proportion to the nonzeros (at most `8 * (data.len() + 8)`, since each
    /// costs at least its bypass-coded sign bit; more is refused as a damaged stream) plus two
    /// columns, instead of the whole matrix.
    pub fn decode_sparse(&self, data: &[u8]) -> Result<SparseColumns> {
        let mut sink = SparseColumns {
            rows: self.rows(),
            cols: self.cols(),
            ptr: vec![0; self.cols() + 1],
            filled: 0,
            row: Vec::new(),
            value: Vec::new(),
            max_nonzeros: data.len().saturating_add(8).saturating_mul(8),
        };
        self.decode_into(data, &mut sink)?;
        let len = sink.row.len();
        for p in &mut sink.ptr[sink.filled..] {
            *p = len;
        }
        sink.filled = sink.cols;
        Ok(sink)
    }

    /// The decoding loop: column by column, each decoded into a buffer of one value per row
    /// (its column parent loaded from `sink`), then handed to `sink`.
    fn decode_into<S: ColumnSink>(&self, data: &[u8], sink: &mut S) -> Result<()> {
        let (rows, cols) = (self.rows(), self.cols());
        let mut m = Model::new();
        let mut dec = Decoder::new(data);
        // Every row of a nonzero column codes a significance bin, and no bin costs less than
        // 0.0031 bits (the adaptive estimate's extreme, P = 71/32768), so the stream's length
        // bounds the rows it can describe: checked before each nonzero column is decoded, which
        // bounds the decoding time by the input length.
        let max_bins = SIG_BINS_PER_BYTE.saturating_mul(data.len().saturating_add(8));
        let mut bins = 0usize;
        let mut cur = Vec::new();
        let mut par = Vec::new();
        let mut sib: Vec<i32> = Vec::new();
        let mut last: Option<usize> = None;
        for c in 0..cols {
            let cc = self.col_class[c] as usize;
            if !dec.bit(&mut m.col[cc]) {
                continue;
            }
            bins = bins.saturating_add(rows);
            if bins > max_bins {
                return Err(CodecError::limits(format!(
                    "tree coder stream: column {c} makes {bins} coded positions; {} bytes hold at \
                     most {max_bins}",
                    data.len()
                )));
            }
            if cur.len() != rows {
                cur = vec![0i32; rows];
                par = vec![0i32; rows];
            }
            // The sibling column: the previous one when it was decoded (the buffer still holds
            // it), zeros when it had no nonzero.
            let sibling = self.sibling(c).is_some();
            if sibling && sib.len() != rows {
                sib = vec![0i32; rows];
            }
            if sibling && last == Some(c - 1) {
                std::mem::swap(&mut sib, &mut cur);
            } else if sibling {
                sib.fill(0);
            }
            cur.fill(0);
            let cp = self.col_parent[c];
            if cp != NO_PARENT {
                sink.load(cp as usize, &mut par);
            }
            for r in 0..rows {
                let rp = self.row_parent[r];
                let cx = self.contexts(
                    r,
                    c,
                    (rp != NO_PARENT).then(|| cur[rp as usize]),
                    (cp != NO_PARENT).then(|| par[r]),
                    r > 0 && cur[r - 1] != 0,
                    if sibling { sib[r] } else { 0 },
                );
                if !dec.bit(&mut m.sig[cx.sig]) {
                    continue;
                }
                let neg = match cx.sign {
                    Some(s) => dec.bit(&mut m.sign[s]),
                    None => dec.bypass(),
                };
                let mut a: u32 = 1;
                if dec.bit(&mut m.gt1[cx.gt1]) {
                    let un = &mut m.unary[cx.unary..cx.unary + UNARY];
                    let mut rest = UNARY as u32;
                    for (i, ctx) in un.iter_mut().enumerate() {
                        if !dec.bit(ctx) {
                            rest = i as u32;
                            break;
                        }
                    }
                    if rest == UNARY as u32 {
                        rest = m.mag[cc]
                            .decode(&mut dec)
                            .and_then(|x| x.checked_add(UNARY as u32))
                            .ok_or_else(|| {
                                CodecError::corrupt("tree coder stream: magnitude code too long")
                            })?;
                    }
                    a = rest
                        .checked_add(2)
                        .filter(|&x| x <= MAX_INDEX as u32)
                        .ok_or_else(|| {
                            CodecError::corrupt("tree coder stream: magnitude out of range")
                        })?;
                }
                cur[r] = if neg { -(a as i32) } else { a as i32 };
            }
            if dec.overrun() > 0 {
                return Err(CodecError::truncated(
                    "tree coder stream",
                    (data.len() + dec.overrun()) as u64,
                    data.len() as u64,
                ));
            }
            sink.store(c, &cur)?;
            last = Some(c);
        }
        if !dec.exact_end() {
            return Err(CodecError::corrupt(format!(
                "tree coder stream: {} of {} bytes used",
                dec.consumed(),
                data.len()
            )));
        }
        Ok(())
    }
}

/// Where [`TreeCoder`]'s decoding loop puts each decoded column, and finds a column parent.
trait ColumnSink {
    /// Column `c` (one value per row), stored in increasing column order; columns without a
    /// nonzero are never stored.
    fn store(&mut self, c: usize, col: &[i32]) -> Result<()>;
    /// Fills `out` (one value per row) with column `c`, which comes before every column not yet
    /// stored (zeros if it was never stored).
    fn load(&self, c: usize, out: &mut [i32]);
}

/// The whole matrix, row-major.
struct Dense {
    q: Vec<i32>,
    cols: usize,
}

impl ColumnSink for Dense {
    fn store(&mut self, c: usize, col: &[i32]) -> Result<()> {
        for (r, &v) in col.iter().enumerate() {
            self.q[r * self.cols + c] = v;
        }
        Ok(())
    }

    fn load(&self, c: usize, out: &mut [i32]) {
        for (r, o) in out.iter_mut().enumerate() {
            *o = self.q[r * self.cols + c];
        }
    }
}

/// The nonzero values of a coefficient matrix, column by column (compressed sparse columns), as
/// [`TreeCoder::decode_sparse`] gives them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SparseColumns {
    rows: usize,
    cols: usize,
    /// Column `c`'s entries are `ptr[c]..ptr[c + 1]` of `row` and `value`.
    ptr: Vec<usize>,
    /// Columns whose `ptr` entries are final (all of them once decoded).
    filled: usize,
    row: Vec<u32>,
    value: Vec<i32>,
    max_nonzeros: usize,
}

impl SparseColumns {
    /// Rows of the matrix.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns of the matrix.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Nonzero values held.
    pub fn nonzeros(&self) -> usize {
        self.row.len()
    }

    /// Bytes the values take (for memory estimates).
    pub fn heap_bytes(&self) -> usize {
        self.ptr.len() * std::mem::size_of::<usize>() + self.row.len() * 8
    }

    /// Column `c`'s nonzeros: their rows (increasing) and values. Empty beyond the last column.
    pub fn column(&self, c: usize) -> (&[u32], &[i32]) {
        if c >= self.filled {
            return (&[], &[]);
        }
        let (a, b) = (self.ptr[c], self.ptr[c + 1]);
        (&self.row[a..b], &self.value[a..b])
    }

    /// The whole matrix, row-major (what [`TreeCoder::decode`] gives).
    pub fn to_dense(&self) -> Vec<i32> {
        let mut q = vec![0i32; self.rows * self.cols];
        for c in 0..self.cols {
            let (rows, values) = self.column(c);
            for (&r, &v) in rows.iter().zip(values) {
                q[r as usize * self.cols + c] = v;
            }
        }
        q
    }
}

impl ColumnSink for SparseColumns {
    fn store(&mut self, c: usize, col: &[i32]) -> Result<()> {
        let len = self.row.len();
        for p in &mut self.ptr[self.filled..=c] {
            *p = len;
        }
        for (r, &v) in col.iter().enumerate() {
            if v != 0 {
                self.row.push(r as u32);
                self.value.push(v);
            }
        }
        if self.row.len() > self.max_nonzeros {
            return Err(CodecError::limits(format!(
                "tree coder stream: {} nonzero values by column {c}, more than its length can \
                 code ({})",
                self.row.len(),
                self.max_nonzeros
            )));
        }
        self.ptr[c + 1] = self.row.len();
        self.filled = c + 1;
        Ok(())
    }

    fn load(&self, c: usize, out: &mut [i32]) {
        out.fill(0);
        let (rows, values) = self.column(c);
        for (&r, &v) in rows.iter().zip(values) {
            out[r as usize] = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn shape(rows: usize, cols: usize) -> (Vec<u32>, Vec<u8>, Vec<u32>, Vec<u8>) {
        let rp = (0..rows)
            .map(|r| if r == 0 { NO_PARENT } else { (r / 2) as u32 })
            .collect();
        let rc = (0..rows)
            .map(|r| (usize::BITS - r.leading_zeros()) as u8)
            .collect();
        let cp = (0..cols)
            .map(|c| if c < 3 { NO_PARENT } else { (c - 3) as u32 })
            .collect();
        let cc = (0..cols).map(|c| (c % 12) as u8).collect();
        (rp, rc, cp, cc)
    }

    /// The coder of [`shape`].
    fn coder(rows: usize, cols: usize) -> TreeCoder {
        let (rp, rc, cp, cc) = shape(rows, cols);
        TreeCoder::new(&TreeShape {
            row_parent: &rp,
            row_class: &rc,
            col_parent: &cp,
            col_class: &cc,
        })
        .unwrap()
    }

    #[test]
    fn round_trip_sparse_and_dense() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for (rows, cols, density) in [
            (1usize, 1usize, 1.0f64),
            (300, 9, 0.05),
            (1000, 24, 0.3),
            (50, 6, 0.0),
        ] {
            let coder = coder(rows, cols);
            let q: Vec<i32> = (0..rows * cols)
                .map(|_| {
                    if rng.random_bool(density) {
                        let m = if rng.random_bool(0.1) {
                            rng.random_range(1..100_000)
                        } else {
                            rng.random_range(1..4)
                        };
                        if rng.random_bool(0.5) {
                            -m
                        } else {
                            m
                        }
                    } else {
                        0
                    }
                })
                .collect();
            let bytes = coder.encode(&q).unwrap();
            assert_eq!(coder.decode(&bytes).unwrap(), q);
            // The sparse decoder reads the same values, and holds only the nonzeros.
            let sparse = coder.decode_sparse(&bytes).unwrap();
            assert_eq!(sparse.to_dense(), q);
            assert_eq!(sparse.nonzeros(), q.iter().filter(|&&v| v != 0).count());
            for c in 0..cols {
                let (r, v) = sparse.column(c);
                assert!(r.windows(2).all(|w| w[0] < w[1]), "rows increase");
                assert!(v.iter().all(|&x| x != 0));
            }
            // Truncation and trailing garbage are errors, never panics.
            if bytes.len() > 2 {
                assert!(coder.decode(&bytes[..bytes.len() / 2]).is_err());
                assert!(coder.decode_sparse(&bytes[..bytes.len() / 2]).is_err());
            }
            let mut long = bytes.clone();
            long.extend_from_slice(&[0x55; 16]);
            assert!(coder.decode(&long).is_err());
            assert!(coder.decode_sparse(&long).is_err());
        }
    }

    /// The per-byte bound holds for the cheapest valid stream (one long column of zeros but one)
    /// and refuses a stream too short for the rows it would have to describe.
    #[test]
    fn rows_per_byte_bound() {
        let rows = 1_000_000;
        let rp: Vec<u32> = (0..rows)
            .map(|r| if r == 0 { NO_PARENT } else { (r - 1) as u32 })
            .collect();
        let rc = vec![0u8; rows];
        let coder = TreeCoder::new(&TreeShape {
            row_parent: &rp,
            row_class: &rc,
            col_parent: &[NO_PARENT],
            col_class: &[0],
        })
        .unwrap();
        let mut q = vec![0i32; rows];
        q[rows / 2] = 1;
        let bytes = coder.encode(&q).unwrap();
        assert!(
            rows <= SIG_BINS_PER_BYTE * (bytes.len() + 8),
            "{rows} rows in {} bytes: the bound would refuse a valid stream",
            bytes.len()
        );
        assert_eq!(coder.decode(&bytes).unwrap(), q);
        let e = coder.decode(&bytes[..8]).unwrap_err();
        assert!(matches!(e, CodecError::Limits { .. }), "{e}");
        assert!(e.to_string().contains("8 bytes"), "{e}");
    }

    /// FNV-1a of a stream, for the golden test below.
    fn fnv(bytes: &[u8]) -> u64 {
        bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
            (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
        })
    }

    /// A matrix whose columns come in runs of one class (as a view band's columns do) and whose
    /// neighbouring columns of a run share their significant rows, with whole-zero columns
    /// between some of them.
    fn banded(rows: usize, cols: usize, seed: u64) -> (TreeCoder, Vec<i32>) {
        let (rp, rc, _, _) = shape(rows, cols);
        let cp: Vec<u32> = (0..cols)
            .map(|c| if c < 4 { NO_PARENT } else { (c / 2) as u32 })
            .collect();
        let cc: Vec<u8> = (0..cols).map(|c| (c / 4).min(63) as u8).collect();
        let coder = TreeCoder::new(&TreeShape {
            row_parent: &rp,
            row_class: &rc,
            col_parent: &cp,
            col_class: &cc,
        })
        .unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let active: Vec<bool> = (0..rows).map(|_| rng.random_bool(0.1)).collect();
        let mut q = vec![0i32; rows * cols];
        for c in 0..cols {
            if c % 5 == 3 {
                continue; // a column without a nonzero
            }
            for r in 0..rows {
                let p = if active[r] { 0.9 } else { 0.005 };
                if rng.random_bool(p) {
                    let m = if rng.random_bool(0.2) {
                        rng.random_range(2..40)
                    } else {
                        1
                    };
                    q[r * cols + c] = if rng.random_bool(0.5) { -m } else { m };
                }
            }
        }
        (coder, q)
    }

    #[test]
    fn sibling_contexts_round_trip_and_pay_on_banded_columns() {
        for (rows, cols, seed) in [
            (3000usize, 16usize, 3u64),
            (2000, 24, 4),
            (60, 8, 6),
            (1, 8, 5),
        ] {
            let (plain, mut q) = banded(rows, cols, seed);
            // Most nonzeros of a row share its sign, as neighbouring view coefficients do.
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed + 100);
            for row in q.chunks_mut(cols) {
                let neg = rng.random_bool(0.5);
                for v in row.iter_mut().filter(|v| **v != 0) {
                    let m = v.abs();
                    *v = if neg != rng.random_bool(0.15) { -m } else { m };
                }
            }
            let sib = plain.clone().with_sibling_contexts(true);
            assert!(sib.sibling_contexts() && !plain.sibling_contexts());
            let a = plain.encode(&q).unwrap();
            let b = sib.encode(&q).unwrap();
            assert_eq!(sib.decode(&b).unwrap(), q);
            assert_eq!(sib.decode_sparse(&b).unwrap().to_dense(), q);
            assert_eq!(plain.decode(&a).unwrap(), q);
            if rows > 1000 {
                assert!(
                    b.len() * 100 < a.len() * 95,
                    "{rows} x {cols}: {} bytes with sibling contexts, {} without",
                    b.len(),
                    a.len()
                );
                // A stream read with the other setting is not the matrix (or not a stream).
                assert_ne!(plain.decode(&b).ok(), Some(q.clone()));
            }
            // The rate-distortion path codes what it returns, with either setting.
            let x: Vec<f32> = q.iter().map(|&v| v as f32 * 1.1).collect();
            let (s, k) = sib.encode_rdo(&x, 0.2).unwrap();
            assert_eq!(sib.decode(&s).unwrap(), k);
            assert_eq!(sib.decode_sparse(&s).unwrap().to_dense(), k);
        }
    }

    /// Without sibling contexts the stream is the one files written before them hold: these
    /// lengths and hashes were printed by the coder of commit cdfa26a, before the change.
    const GOLDEN_BANDED: (usize, u64) = (974, 0xec2b_1738_96ec_b6a4);
    const GOLDEN_PLAIN: (usize, u64) = (471, 0x8f50_9847_4cfc_43ae);

    #[test]
    fn streams_without_sibling_contexts_are_unchanged() {
        let (banded_coder, q) = banded(700, 16, 11);
        let bytes = banded_coder.encode(&q).unwrap();
        let (_, q2) = banded(300, 12, 12);
        let bytes2 = coder(300, 12).encode(&q2).unwrap();
        assert_eq!((bytes.len(), fnv(&bytes)), GOLDEN_BANDED);
        assert_eq!((bytes2.len(), fnv(&bytes2)), GOLDEN_PLAIN);
    }

    #[test]
    fn garbage_never_panics() {
        let coder = coder(200, 6);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(77);
        for len in [0usize, 1, 4, 13, 200, 4000] {
            let junk: Vec<u8> = (0..len).map(|_| rng.random()).collect();
            let dense = coder.decode(&junk);
            let sparse = coder.decode_sparse(&junk);
            // Both decoders accept and refuse the same streams, with the same values.
            match (dense, sparse) {
                (Ok(q), Ok(s)) => assert_eq!(s.to_dense(), q),
                (Err(_), Err(_)) => {}
                (d, s) => panic!("dense {:?} but sparse {:?}", d.is_ok(), s.is_ok()),
            }
        }
    }

    #[test]
    fn rejects_bad_shapes() {
        let bad_parent = [NO_PARENT, 1];
        assert!(TreeCoder::new(&TreeShape {
            row_parent: &bad_parent,
            row_class: &[0, 0],
            col_parent: &[NO_PARENT],
            col_class: &[0],
        })
        .is_err());
        assert!(TreeCoder::new(&TreeShape {
            row_parent: &[NO_PARENT],
            row_class: &[0],
            col_parent: &[NO_PARENT],
            col_class: &[64],
        })
        .is_err());
    }

    #[test]
    fn rdo_rounds_at_zero_lambda_and_trades_bits_for_distortion() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let (rows, cols) = (600, 12);
        let coder = coder(rows, cols);
        // Laplacian values of scale 0.8 steps: most round to 0 or +-1, as wavelet details do.
        let x: Vec<f32> = (0..rows * cols)
            .map(|_| {
                let u: f32 = rng.random_range(-1.0..1.0);
                -u.signum() * (1.0 - u.abs()).max(1e-6).ln() * 0.8
            })
            .collect();
        let dist = |q: &[i32]| -> f64 {
            x.iter()
                .zip(q)
                .map(|(&v, &k)| (f64::from(v) - f64::from(k)).powi(2))
                .sum()
        };
        let plain: Vec<i32> = x.iter().map(|&v| round_index(v)).collect();
        let (s0, q0) = coder.encode_rdo(&x, 0.0).unwrap();
        assert_eq!(q0, plain, "lambda 0 is rounding");
        assert_eq!(s0, coder.encode(&plain).unwrap());
        let (mut prev_len, mut prev_d) = (s0.len(), dist(&q0));
        for lambda in [0.05, 0.2, 1.0] {
            let (s, q) = coder.encode_rdo(&x, lambda).unwrap();
            assert_eq!(
                coder.decode(&s).unwrap(),
                q,
                "lambda {lambda}: the stream holds q"
            );
            for (k, (&a, &b)) in plain.iter().zip(&q).enumerate() {
                assert!(
                    b == a || (b.signum() * a.signum() >= 0 && a.abs() - b.abs() == 1),
                    "lambda {lambda}, value {k}: {a} -> {b} (one step toward zero at most)"
                );
            }
            let d = dist(&q);
            assert!(
                s.len() <= prev_len && d >= prev_d,
                "lambda {lambda}: {prev_len} -> {} bytes, distortion {prev_d} -> {d}",
                s.len()
            );
            // The trade is worth it at its own lambda: lower cost than rounding's.
            let j = |d: f64, bytes: usize| d + lambda * 8.0 * bytes as f64;
            assert!(
                j(d, s.len()) < j(dist(&plain), s0.len()),
                "lambda {lambda}: cost {} vs rounding's {}",
                j(d, s.len()),
                j(dist(&plain), s0.len())
            );
            (prev_len, prev_d) = (s.len(), d);
        }
        assert!(prev_len * 10 < s0.len() * 9, "{prev_len} vs {}", s0.len());
    }
}
