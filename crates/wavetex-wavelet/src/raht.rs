//! The region-adaptive hierarchical transform (RAHT) over weighted points in 3-D.
//!
//! RAHT (de Queiroz and Chou, 2016; the attribute transform of MPEG G-PCC) is a Haar transform
//! adapted to an irregular point set: points are ordered along a Morton (Z-order) curve of a
//! `2^bits` grid, and at each of the `3 * bits` levels the two nodes that share a parent cell are
//! merged by a 2 x 2 rotation that depends on their weights,
//!
//! ```text
//! [L]     1        [ sqrt(w1)  sqrt(w2)] [x1]
//! [H] = -------  * [-sqrt(w2)  sqrt(w1)] [x2],     weight(L) = w1 + w2,
//!       sqrt(w1+w2)
//! ```
//!
//! while a node without a partner passes up unchanged. The leaves carry `sqrt(w_i) * x_i`, so the
//! transform is orthonormal in the `w`-weighted norm: an error `e` in the coefficients is an error of
//! `|e|^2 = sum_i w_i |x_i - x'_i|^2` in the signal. Points of weight 0 take no part (they decode to
//! 0), which is how a surface coder makes unobserved samples cost nothing.
//!
//! Data flow: positions + weights -> [`Raht::new`] (the tree, identical on encoder and decoder
//! given identical inputs) -> [`Raht::forward`] on `cols` signals at once (row-major
//! `[point][col]`) -> coefficients `[coefficient][col]`, coarse to fine: row 0 is the DC of the
//! root, then the high-pass coefficients from the last merge to the first, so every
//! coefficient's parent (`Raht::parent`) comes before it -> [`Raht::inverse`].
//!
//! Written here rather than taken from a crate: no maintained Rust crate implements RAHT, and the
//! codec needs its exact tree (parents, scales) for context modelling.

use crate::WaveletError;

mod predict;

/// A parent index meaning "none" (the root's DC and the last merge have no parent).
pub const NO_PARENT: u32 = u32::MAX;

/// Options of [`Raht::new`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RahtParams {
    /// Grid bits per axis (1..=21): the bounding cube of the points is cut into `2^bits` cells per
    /// axis before Morton ordering. Points in one cell are merged first, in input order.
    pub bits: u32,
}

impl Default for RahtParams {
    fn default() -> Self {
        RahtParams { bits: 12 }
    }
}

/// Which merges and leaves of a [`Raht`] an inverse for a subset of the points needs
/// ([`Raht::mask`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RahtMask {
    /// Per merge, in forward order: one of its nodes holds a needed point.
    merges: Vec<bool>,
    /// Per working row (leaf): its point is needed.
    rows: Vec<bool>,
}

#[derive(Debug, Clone, Copy)]
struct Merge {
    /// Working rows of the two nodes (`a` keeps the low-pass, `b` receives the high-pass).
    a: u32,
    b: u32,
    ca: f32,
    cb: f32,
}

/// The transform tree of one point set (see the module documentation).
#[derive(Debug, Clone)]
pub struct Raht {
    n_input: usize,
    /// Working row -> caller's point index (Morton order).
    point: Vec<u32>,
    /// `sqrt(weight)` per working row's leaf.
    sqrt_w: Vec<f32>,
    /// Per working row: its leaf's Morton code (ascending).
    codes: Vec<u64>,
    /// Grid bits per axis of the Morton codes.
    bits: u32,
    /// Per binary level `l` (`0..=3 * bits`): the first merge of level `l` in forward order;
    /// merges before `level_start[0]` join points of one finest cell.
    level_start: Vec<u32>,
    merges: Vec<Merge>,
    /// Working row holding the DC after the forward transform.
    root: u32,
    /// Per coefficient (coarse to fine): its parent coefficient, or [`NO_PARENT`].
    parent: Vec<u32>,
    /// Per coefficient: the octree scale of its merge (0 = finest cells; the DC gets `bits`).
    scale: Vec<u8>,
    /// Per coefficient: the weight of the node it belongs to (sum of leaf weights below it).
    node_weight: Vec<f32>,
    /// Per coefficient: the number of leaves below its node.
    node_count: Vec<u32>,
}

/// Rows `a` and `b` (distinct) of a row-major `[row][cols]` buffer, mutably.
fn row_pair(work: &mut [f32], a: usize, b: usize, cols: usize) -> (&mut [f32], &mut [f32]) {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    let (head, tail) = work.split_at_mut(hi * cols);
    let (rl, rh) = (&mut head[lo * cols..(lo + 1) * cols], &mut tail[..cols]);
    if a < b {
        (rl, rh)
    } else {
        (rh, rl)
    }
}

/// Puts the rows of `data` (`cols` values each) in the order `from`: row `d` receives the old
/// row `from[d]`. `from` must be a permutation; one row of scratch, cycle by cycle.
fn permute_rows(data: &mut [f32], from: &[u32], cols: usize) {
    let mut done = vec![false; from.len()];
    let mut tmp = vec![0.0f32; cols];
    for start in 0..from.len() {
        if done[start] {
            continue;
        }
        tmp.copy_from_slice(&data[start * cols..(start + 1) * cols]);
        let mut d = start;
        loop {
            done[d] = true;
            let s = from[d] as usize;
            if s == start {
                data[d * cols..(d + 1) * cols].copy_from_slice(&tmp);
                break;
            }
            data.copy_within(s * cols..(s + 1) * cols, d * cols);
            d = s;
        }
    }
}

fn spread(v: u64) -> u64 {
    // Spreads the low 21 bits of `v` to every third bit.
    let mut x = v & 0x1f_ffff;
    x = (x | (x << 32)) & 0x1f_0000_0000_ffff;
    x = (x | (x << 16)) & 0x1f_0000_ff00_00ff;
    x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

impl Raht {
    /// Builds the tree of the points with `weight > 0` (weights must be finite and non-negative;
    /// positions finite). `positions.len()` must equal `weights.len()`.
    pub fn new(
        positions: &[[f64; 3]],
        weights: &[f32],
        params: &RahtParams,
    ) -> Result<Self, WaveletError> {
        if positions.len() != weights.len() {
            return Err(WaveletError::InvalidInput(format!(
                "raht: {} positions but {} weights",
                positions.len(),
                weights.len()
            )));
        }
        if !(1..=21).contains(&params.bits) {
            return Err(WaveletError::InvalidInput(format!(
                "raht: grid bits {} outside 1..=21",
                params.bits
            )));
        }
        if positions.len() > u32::MAX as usize - 1 {
            return Err(WaveletError::InvalidInput("raht: too many points".into()));
        }
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let mut used = Vec::new();
        for (i, (p, &w)) in positions.iter().zip(weights).enumerate() {
            if !(w.is_finite() && w >= 0.0 && p.iter().all(|x| x.is_finite())) {
                return Err(WaveletError::InvalidInput(format!(
                    "raht: point {i} has weight {w} or a non-finite position"
                )));
            }
            if w > 0.0 {
                used.push(i as u32);
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
        }
        let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f64, f64::max);
        let cells = (1u64 << params.bits) as f64;
        let scale = if extent > 0.0 {
            (cells - 1.0) / extent
        } else {
            0.0
        };
        let code = |p: &[f64; 3]| -> u64 {
            let mut c = 0u64;
            for k in 0..3 {
                let q = ((p[k] - lo[k]) * scale).floor().clamp(0.0, cells - 1.0) as u64;
                c |= spread(q) << (2 - k);
            }
            c
        };
        let mut order: Vec<(u64, u32)> = used
            .iter()
            .map(|&i| (code(&positions[i as usize]), i))
            .collect();
        order.sort_unstable();
        let n = order.len();
        let point: Vec<u32> = order.iter().map(|&(_, i)| i).collect();
        let codes: Vec<u64> = order.iter().map(|&(c, _)| c).collect();
        let sqrt_w: Vec<f32> = point.iter().map(|&i| weights[i as usize].sqrt()).collect();
        // Active nodes: (code at the current level, weight, working row, last merge producing it).
        let mut nodes: Vec<(u64, f64, u32, u32, u32)> = order
            .iter()
            .enumerate()
            .map(|(r, &(c, i))| (c, f64::from(weights[i as usize]), r as u32, NO_PARENT, 1))
            .collect();
        let mut merges: Vec<Merge> = Vec::with_capacity(n.saturating_sub(1));
        let mut merge_parent: Vec<u32> = Vec::with_capacity(n.saturating_sub(1));
        let mut merge_scale: Vec<u8> = Vec::with_capacity(n.saturating_sub(1));
        let mut merge_weight: Vec<f32> = Vec::with_capacity(n.saturating_sub(1));
        let mut merge_count: Vec<u32> = Vec::with_capacity(n.saturating_sub(1));
        type Node = (u64, f64, u32, u32, u32);
        let mut merge = |x: Node, y: Node, level: u32, merges: &mut Vec<Merge>| -> Node {
            let w = x.1 + y.1;
            let id = merges.len() as u32;
            merges.push(Merge {
                a: x.2,
                b: y.2,
                ca: (x.1 / w).sqrt() as f32,
                cb: (y.1 / w).sqrt() as f32,
            });
            merge_parent.push(NO_PARENT);
            merge_scale.push((level / 3) as u8);
            merge_weight.push(w as f32);
            merge_count.push(x.4 + y.4);
            for child in [x.3, y.3] {
                if child != NO_PARENT {
                    merge_parent[child as usize] = id;
                }
            }
            (x.0, w, x.2, id, x.4 + y.4)
        };
        // Level 0: points in the same cell, merged in order.
        let mut next: Vec<Node> = Vec::with_capacity(n);
        for nd in nodes.drain(..) {
            match next.last_mut() {
                Some(last) if last.0 == nd.0 => *last = merge(*last, nd, 0, &mut merges),
                _ => next.push(nd),
            }
        }
        nodes = next;
        let mut level_start = Vec::with_capacity(3 * params.bits as usize + 1);
        for level in 0..3 * params.bits {
            level_start.push(merges.len() as u32);
            if nodes.len() <= 1 {
                continue;
            }
            let mut next = Vec::with_capacity(nodes.len());
            let mut i = 0;
            while i < nodes.len() {
                let x = nodes[i];
                let px = x.0 >> 1;
                if i + 1 < nodes.len() && nodes[i + 1].0 >> 1 == px {
                    let m = merge(x, nodes[i + 1], level, &mut merges);
                    next.push((px, m.1, m.2, m.3, m.4));
                    i += 2;
                } else {
                    next.push((px, x.1, x.2, x.3, x.4));
                    i += 1;
                }
            }
            nodes = next;
        }
        level_start.push(merges.len() as u32);
        debug_assert!(nodes.len() <= 1);
        let (root, root_merge, root_weight, root_count) = nodes
            .first()
            .map_or((0, NO_PARENT, 0.0, 0), |r| (r.2, r.3, r.1 as f32, r.4));
        // Coefficient order: DC, then merges from last to first.
        let nm = merges.len();
        let coeff_of_merge = |m: u32| -> u32 {
            if m == NO_PARENT {
                NO_PARENT
            } else {
                (nm - m as usize) as u32
            }
        };
        let mut parent = Vec::with_capacity(n);
        let mut scl = Vec::with_capacity(n);
        let mut node_weight = Vec::with_capacity(n);
        let mut node_count = Vec::with_capacity(n);
        if n > 0 {
            parent.push(NO_PARENT);
            scl.push(params.bits as u8);
            node_weight.push(root_weight);
            node_count.push(root_count);
        }
        for m in (0..nm).rev() {
            // The DC's parent-in-tree is the root merge: give the root merge the DC as parent.
            let p = merge_parent[m];
            parent.push(if p == NO_PARENT && m as u32 == root_merge {
                0
            } else {
                coeff_of_merge(p)
            });
            scl.push(merge_scale[m]);
            node_weight.push(merge_weight[m]);
            node_count.push(merge_count[m]);
        }
        Ok(Raht {
            n_input: positions.len(),
            point,
            sqrt_w,
            codes,
            bits: params.bits,
            level_start,
            merges,
            root,
            parent,
            scale: scl,
            node_weight,
            node_count,
        })
    }

    /// Number of coefficients per signal (= points with weight > 0).
    pub fn len(&self) -> usize {
        self.point.len()
    }

    /// True when no point has a positive weight.
    pub fn is_empty(&self) -> bool {
        self.point.is_empty()
    }

    /// Number of input points (all weights).
    pub fn input_len(&self) -> usize {
        self.n_input
    }

    /// Per coefficient, its parent coefficient ([`NO_PARENT`] for the DC); always `< index`.
    pub fn parents(&self) -> &[u32] {
        &self.parent
    }

    /// Per coefficient, the octree scale of its merge (0 = finest).
    pub fn scales(&self) -> &[u8] {
        &self.scale
    }

    /// Per coefficient, the total leaf weight of its node.
    pub fn node_weights(&self) -> &[f32] {
        &self.node_weight
    }

    /// Per coefficient, the number of leaves (points) below its node.
    pub fn node_counts(&self) -> &[u32] {
        &self.node_count
    }

    /// Caller's point index of each leaf in transform order.
    pub fn points(&self) -> &[u32] {
        &self.point
    }

    fn check(&self, len: usize, rows: usize, cols: usize, what: &str) -> Result<(), WaveletError> {
        if rows.checked_mul(cols) != Some(len) {
            return Err(WaveletError::InvalidInput(format!(
                "raht {what}: buffer of {len} values is not {rows} x {cols}"
            )));
        }
        Ok(())
    }

    /// Forward transform of `cols` signals: `input[point * cols + col]` for every input point
    /// (points of weight 0 are ignored) into `[coefficient * cols + col]`, coarse to fine.
    pub fn forward(&self, input: &[f32], cols: usize) -> Result<Vec<f32>, WaveletError> {
        self.check(input.len(), self.n_input, cols, "forward input")?;
        let n = self.len();
        let mut work = vec![0.0f32; n * cols];
        for (r, (&p, &s)) in self.point.iter().zip(&self.sqrt_w).enumerate() {
            let src = &input[p as usize * cols..(p as usize + 1) * cols];
            for (d, &x) in work[r * cols..(r + 1) * cols].iter_mut().zip(src) {
                *d = s * x;
            }
        }
        for m in &self.merges {
            let (ra, rb) = row_pair(&mut work, m.a as usize, m.b as usize, cols);
            for (x, y) in ra.iter_mut().zip(rb.iter_mut()) {
                let (u, v) = (*x, *y);
                *x = m.ca * u + m.cb * v;
                *y = -m.cb * u + m.ca * v;
            }
        }
        let mut out = vec![0.0f32; n * cols];
        if n == 0 {
            return Ok(out);
        }
        let nm = self.merges.len();
        out[..cols]
            .copy_from_slice(&work[self.root as usize * cols..(self.root as usize + 1) * cols]);
        for (k, m) in self.merges.iter().enumerate() {
            let c = nm - k;
            let b = m.b as usize;
            out[c * cols..(c + 1) * cols].copy_from_slice(&work[b * cols..(b + 1) * cols]);
        }
        Ok(out)
    }

    /// [`Raht::forward`] of an input the caller gives up: the same coefficients bit for bit,
    /// with one buffer besides the input while the leaves are gathered and none after (the input
    /// is dropped, and the coefficient rows are put in order in place), where `forward` holds
    /// three (input, working rows, output). For the residual coder, whose buffers are the
    /// largest a build holds.
    pub fn forward_owned(&self, input: Vec<f32>, cols: usize) -> Result<Vec<f32>, WaveletError> {
        self.check(input.len(), self.n_input, cols, "forward input")?;
        let n = self.len();
        if n > 0 && self.merges.len() + 1 != n {
            return self.forward(&input, cols);
        }
        let mut work = vec![0.0f32; n * cols];
        for (r, (&p, &s)) in self.point.iter().zip(&self.sqrt_w).enumerate() {
            let src = &input[p as usize * cols..(p as usize + 1) * cols];
            for (d, &x) in work[r * cols..(r + 1) * cols].iter_mut().zip(src) {
                *d = s * x;
            }
        }
        drop(input);
        for m in &self.merges {
            let (ra, rb) = row_pair(&mut work, m.a as usize, m.b as usize, cols);
            for (x, y) in ra.iter_mut().zip(rb.iter_mut()) {
                let (u, v) = (*x, *y);
                *x = m.ca * u + m.cb * v;
                *y = -m.cb * u + m.ca * v;
            }
        }
        permute_rows(&mut work, &self.coefficient_rows(), cols);
        Ok(work)
    }

    /// [`Raht::inverse`] of coefficients the caller gives up: the same values bit for bit, the
    /// coefficient rows put back in working order in place, so that besides them only the
    /// output is held (`inverse` holds the coefficients, working rows and output).
    pub fn inverse_owned(&self, coeffs: Vec<f32>, cols: usize) -> Result<Vec<f32>, WaveletError> {
        let n = self.len();
        self.check(coeffs.len(), n, cols, "inverse input")?;
        if n > 0 && self.merges.len() + 1 != n {
            return self.inverse(&coeffs, cols);
        }
        let mut work = coeffs;
        // Working row `rows[c]` holds coefficient row `c`.
        let rows = self.coefficient_rows();
        let mut from = vec![0u32; n];
        for (c, &r) in rows.iter().enumerate() {
            from[r as usize] = c as u32;
        }
        permute_rows(&mut work, &from, cols);
        for m in self.merges.iter().rev() {
            let (ra, rb) = row_pair(&mut work, m.a as usize, m.b as usize, cols);
            for (x, y) in ra.iter_mut().zip(rb.iter_mut()) {
                let (l, h) = (*x, *y);
                *x = m.ca * l - m.cb * h;
                *y = m.cb * l + m.ca * h;
            }
        }
        let mut out = vec![0.0f32; self.n_input * cols];
        for (r, (&p, &s)) in self.point.iter().zip(&self.sqrt_w).enumerate() {
            let dst = &mut out[p as usize * cols..(p as usize + 1) * cols];
            let inv = 1.0 / s;
            for (d, &x) in dst.iter_mut().zip(&work[r * cols..(r + 1) * cols]) {
                *d = x * inv;
            }
        }
        Ok(out)
    }

    /// Per coefficient row `c`, the working row it is read from after the merges: the root's
    /// for the DC, merge `k`'s `b` for row `merges - k`.
    fn coefficient_rows(&self) -> Vec<u32> {
        let n = self.len();
        let nm = self.merges.len();
        let mut rows = vec![0u32; n];
        if n == 0 {
            return rows;
        }
        rows[0] = self.root;
        for (k, m) in self.merges.iter().enumerate() {
            rows[nm - k] = m.b;
        }
        rows
    }

    /// Inverse of [`Raht::forward`]: coefficients `[coefficient * cols + col]` to
    /// `[point * cols + col]` for every input point (0 where the weight is 0).
    pub fn inverse(&self, coeffs: &[f32], cols: usize) -> Result<Vec<f32>, WaveletError> {
        self.inverse_where(coeffs, cols, None)
    }

    /// [`Raht::inverse`] for the input points flagged in `needed` (one flag per input point)
    /// alone: the merges whose nodes hold no needed point are skipped, and the other points are
    /// 0. Each needed point's values are bit for bit those of [`Raht::inverse`] (they go through
    /// the same merges in the same order); the work is in proportion to the needed part of the
    /// tree (a renderer's visible patches). [`Raht::mask`] and [`Raht::inverse_with_mask`] do
    /// the same for several calls with one set of points.
    pub fn inverse_masked(
        &self,
        coeffs: &[f32],
        cols: usize,
        needed: &[bool],
    ) -> Result<Vec<f32>, WaveletError> {
        let mask = self.mask(needed)?;
        self.inverse_with_mask(coeffs, cols, &mask)
    }

    /// The merges and points of `needed` (one flag per input point), for
    /// [`Raht::inverse_with_mask`].
    pub fn mask(&self, needed: &[bool]) -> Result<RahtMask, WaveletError> {
        if needed.len() != self.n_input {
            return Err(WaveletError::InvalidInput(format!(
                "raht inverse: {} point flags for {} points",
                needed.len(),
                self.n_input
            )));
        }
        let mut row_needed: Vec<bool> = vec![false; self.len()];
        for (r, &p) in self.point.iter().enumerate() {
            row_needed[r] = needed[p as usize];
        }
        let rows = row_needed.clone();
        let merges = self
            .merges
            .iter()
            .map(|m| {
                let any = row_needed[m.a as usize] || row_needed[m.b as usize];
                row_needed[m.a as usize] = any;
                any
            })
            .collect();
        Ok(RahtMask { merges, rows })
    }

    /// [`Raht::inverse_masked`] with the mask made once by [`Raht::mask`] (of this tree).
    pub fn inverse_with_mask(
        &self,
        coeffs: &[f32],
        cols: usize,
        mask: &RahtMask,
    ) -> Result<Vec<f32>, WaveletError> {
        if mask.merges.len() != self.merges.len() || mask.rows.len() != self.len() {
            return Err(WaveletError::InvalidInput(
                "raht inverse: a mask of another tree".into(),
            ));
        }
        self.inverse_where(coeffs, cols, Some(mask))
    }

    fn inverse_where(
        &self,
        coeffs: &[f32],
        cols: usize,
        mask: Option<&RahtMask>,
    ) -> Result<Vec<f32>, WaveletError> {
        let n = self.len();
        self.check(coeffs.len(), n, cols, "inverse input")?;
        let merge_needed = mask.map(|m| &m.merges);
        let mut work = vec![0.0f32; n * cols];
        let nm = self.merges.len();
        if n > 0 {
            let r = self.root as usize;
            work[r * cols..(r + 1) * cols].copy_from_slice(&coeffs[..cols]);
            for (k, m) in self.merges.iter().enumerate() {
                let c = nm - k;
                let b = m.b as usize;
                work[b * cols..(b + 1) * cols].copy_from_slice(&coeffs[c * cols..(c + 1) * cols]);
            }
        }
        for (k, m) in self.merges.iter().enumerate().rev() {
            if merge_needed.as_ref().is_some_and(|f| !f[k]) {
                continue;
            }
            let (ra, rb) = row_pair(&mut work, m.a as usize, m.b as usize, cols);
            for (x, y) in ra.iter_mut().zip(rb.iter_mut()) {
                let (l, h) = (*x, *y);
                *x = m.ca * l - m.cb * h;
                *y = m.cb * l + m.ca * h;
            }
        }
        let mut out = vec![0.0f32; self.n_input * cols];
        for (r, (&p, &s)) in self.point.iter().zip(&self.sqrt_w).enumerate() {
            if mask.is_some_and(|m| !m.rows[r]) {
                continue;
            }
            let dst = &mut out[p as usize * cols..(p as usize + 1) * cols];
            let inv = 1.0 / s;
            for (d, &x) in dst.iter_mut().zip(&work[r * cols..(r + 1) * cols]) {
                *d = x * inv;
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn cloud(n: usize, seed: u64) -> (Vec<[f64; 3]>, Vec<f32>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let pos = (0..n)
            .map(|_| {
                [
                    rng.random::<f64>(),
                    rng.random::<f64>(),
                    rng.random::<f64>(),
                ]
            })
            .collect();
        let w = (0..n)
            .map(|i| {
                if i % 7 == 3 {
                    0.0
                } else {
                    rng.random_range(0.5..40.0)
                }
            })
            .collect();
        (pos, w)
    }

    #[test]
    fn perfect_reconstruction_and_weighted_parseval() {
        for (n, bits) in [(1usize, 4u32), (2, 1), (57, 3), (1000, 10), (3000, 6)] {
            let (pos, w) = cloud(n, n as u64);
            let t = Raht::new(&pos, &w, &RahtParams { bits }).unwrap();
            assert_eq!(t.len(), w.iter().filter(|&&x| x > 0.0).count());
            let cols = 5;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
            let x: Vec<f32> = (0..n * cols).map(|_| rng.random_range(-1.0..1.0)).collect();
            let c = t.forward(&x, cols).unwrap();
            let y = t.inverse(&c, cols).unwrap();
            let mut e_sig = 0.0f64;
            let mut e_coef = 0.0f64;
            for i in 0..n {
                for k in 0..cols {
                    let v = if w[i] > 0.0 { x[i * cols + k] } else { 0.0 };
                    assert!(
                        (y[i * cols + k] - v).abs() <= 1e-4 + 1e-4 * v.abs(),
                        "n={n} point {i}: {} vs {v}",
                        y[i * cols + k]
                    );
                    e_sig += f64::from(w[i]) * f64::from(v) * f64::from(v);
                }
            }
            for v in &c {
                e_coef += f64::from(*v) * f64::from(*v);
            }
            assert!(
                (e_sig - e_coef).abs() <= 1e-4 * e_sig.max(1.0),
                "Parseval: {e_sig} vs {e_coef}"
            );
            for (i, &p) in t.parents().iter().enumerate() {
                assert!(p == NO_PARENT || (p as usize) < i, "parent {p} of {i}");
            }
        }
    }

    /// The masked inverse gives each needed point bit for bit what the whole inverse gives, and
    /// zeros elsewhere, for masks from none to all points and one made of a spatial region.
    #[test]
    fn masked_inverse_is_the_whole_inverse_on_the_needed_points() {
        let (n, cols) = (2000usize, 3usize);
        let (pos, w) = cloud(n, 21);
        let t = Raht::new(&pos, &w, &RahtParams { bits: 8 }).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let c: Vec<f32> = (0..t.len() * cols)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let whole = t.inverse(&c, cols).unwrap();
        let region: Vec<bool> = pos.iter().map(|p| p[0] < 0.3 && p[1] > 0.5).collect();
        let random: Vec<bool> = (0..n).map(|_| rng.random_bool(0.1)).collect();
        for mask in [vec![false; n], vec![true; n], region, random] {
            let part = t.inverse_masked(&c, cols, &mask).unwrap();
            for i in 0..n {
                for k in 0..cols {
                    let want = if mask[i] { whole[i * cols + k] } else { 0.0 };
                    assert_eq!(part[i * cols + k].to_bits(), want.to_bits(), "point {i}");
                }
            }
        }
        assert!(t.inverse_masked(&c, cols, &[true; 3]).is_err());
    }

    /// The owned forward and inverse give the borrowed ones' values bit for bit (points of
    /// weight 0 included: the cloud has them), and an empty tree gives empty coefficients.
    #[test]
    fn owned_transforms_are_the_borrowed_ones_bit_for_bit() {
        for (n, bits) in [(1usize, 4u32), (2, 1), (57, 3), (3000, 6)] {
            let (pos, w) = cloud(n, 100 + n as u64);
            let t = Raht::new(&pos, &w, &RahtParams { bits }).unwrap();
            let cols = 4;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(n as u64);
            let x: Vec<f32> = (0..n * cols).map(|_| rng.random_range(-1.0..1.0)).collect();
            let c = t.forward(&x, cols).unwrap();
            let bits_of = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits_of(&t.forward_owned(x.clone(), cols).unwrap()),
                bits_of(&c)
            );
            let y = t.inverse(&c, cols).unwrap();
            assert_eq!(
                bits_of(&t.inverse_owned(c.clone(), cols).unwrap()),
                bits_of(&y)
            );
            assert!(t.forward_owned(vec![0.0; 3], cols).is_err());
        }
        let empty = Raht::new(&[[0.0; 3]], &[0.0], &RahtParams::default()).unwrap();
        assert!(empty.forward_owned(vec![1.0, 2.0], 2).unwrap().is_empty());
        assert_eq!(empty.inverse_owned(Vec::new(), 2).unwrap(), vec![0.0, 0.0]);
    }

    #[test]
    fn constant_signal_has_only_a_dc() {
        let (pos, w) = cloud(500, 3);
        let t = Raht::new(&pos, &w, &RahtParams::default()).unwrap();
        let x = vec![0.75f32; 500];
        let c = t.forward(&x, 1).unwrap();
        let total: f64 = w.iter().map(|&x| f64::from(x)).sum();
        assert!((f64::from(c[0]) - 0.75 * total.sqrt()).abs() < 1e-3 * total.sqrt());
        for v in &c[1..] {
            assert!(v.abs() < 1e-4, "high-pass {v}");
        }
    }

    #[test]
    fn rejects_bad_input() {
        assert!(Raht::new(&[[0.0; 3]], &[1.0, 2.0], &RahtParams::default()).is_err());
        assert!(Raht::new(&[[f64::NAN, 0.0, 0.0]], &[1.0], &RahtParams::default()).is_err());
        assert!(Raht::new(&[[0.0; 3]], &[-1.0], &RahtParams::default()).is_err());
        assert!(Raht::new(&[[0.0; 3]], &[1.0], &RahtParams { bits: 0 }).is_err());
        let t = Raht::new(&[[0.0; 3]], &[1.0], &RahtParams::default()).unwrap();
        assert!(t.forward(&[1.0, 2.0, 3.0], 2).is_err());
        let empty = Raht::new(&[[0.0; 3]], &[0.0], &RahtParams::default()).unwrap();
        assert!(empty.is_empty());
        assert_eq!(empty.inverse(&[], 3).unwrap(), vec![0.0; 3]);
    }

    #[test]
    fn same_input_same_tree() {
        let (pos, w) = cloud(800, 11);
        let a = Raht::new(&pos, &w, &RahtParams::default()).unwrap();
        let b = Raht::new(&pos, &w, &RahtParams::default()).unwrap();
        assert_eq!(a.parents(), b.parents());
        assert_eq!(a.points(), b.points());
    }
}
