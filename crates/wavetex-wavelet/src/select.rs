//! Coefficient selection: keep the `k` largest magnitudes (O(n): radix select on large inputs,
//! quickselect on small ones; deterministic tie-break by index), over one block, a pooled
//! batch or each block of a batch; or keep by threshold.
//!
//! Order used everywhere: larger `|v|` first, equal magnitudes by smaller index first
//! (`f64::total_cmp` on the magnitude, so a NaN ranks above every number).

use std::cmp::Ordering;

use rayon::prelude::*;

use crate::float::Float;

/// The kept coefficients of a selection.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Kept positions, ascending.
    pub indices: Vec<usize>,
    /// Smallest kept magnitude (`f64::INFINITY` when nothing is kept). For
    /// [`keep_by_threshold`], the threshold itself.
    pub threshold: f64,
}

impl Selection {
    /// Number of kept coefficients.
    pub fn len(&self) -> usize {
        self.indices.len()
    }

    /// Whether nothing is kept.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
}

/// `ceil(fraction * n)` clamped to `[0, n]`, robust to float fuzz: a product within `1e-9`
/// (relative) of an integer counts as that integer (`keep_count(0.02, 100) == 2`). A NaN or
/// non-positive fraction keeps nothing.
pub fn keep_count(fraction: f64, n: usize) -> usize {
    if fraction.is_nan() || fraction <= 0.0 {
        return 0;
    }
    if fraction >= 1.0 {
        return n;
    }
    let x = fraction * n as f64;
    let r = x.round();
    let k = if (x - r).abs() <= 1e-9 * r.max(1.0) {
        r
    } else {
        x.ceil()
    };
    (k as usize).min(n)
}

#[inline]
fn rank<T: Float>(values: &[T], a: usize, b: usize) -> Ordering {
    values[b]
        .abs()
        .to_f64()
        .total_cmp(&values[a].abs().to_f64())
        .then(a.cmp(&b))
}

/// Sizes from which [`select_largest`] selects by radix (`select_by_radix`) instead of by
/// quickselect over an index permutation: the permutation is 8 bytes per value (twice an `f32`
/// coefficient array; 150 MB for the 19 M residual coefficients of a 512 x 512, 36-view
/// capture, the largest allocation of its build), the radix select's histograms 512 KiB in all.
/// Below it, clearing the histograms would cost more than the quickselect.
pub const RADIX_SELECT_MIN_LEN: usize = 1 << 16;

/// Keep the `k` (clamped to `values.len()`) largest-magnitude values: O(n), by radix over the
/// magnitudes' ordering keys for `n >= RADIX_SELECT_MIN_LEN`, by quickselect
/// (`select_nth_unstable_by`) below; then one scan for the ascending indices. Both give the
/// same selection (the module's order).
pub fn select_largest<T: Float>(values: &[T], k: usize) -> Selection {
    let n = values.len();
    let k = k.min(n);
    if k == 0 {
        return Selection {
            indices: Vec::new(),
            threshold: f64::INFINITY,
        };
    }
    if n >= RADIX_SELECT_MIN_LEN {
        return select_by_radix(values, k);
    }
    let mut order: Vec<usize> = (0..n).collect();
    let (_, &mut pivot, _) = order.select_nth_unstable_by(k - 1, |&a, &b| rank(values, a, b));
    // Everything ranking at or before the pivot is kept: |v| > t, or |v| == t and index <= pivot.
    let indices: Vec<usize> = (0..n)
        .filter(|&i| rank(values, i, pivot) != Ordering::Greater)
        .collect();
    Selection {
        indices,
        threshold: values[pivot].abs().to_f64(),
    }
}

/// The magnitude's key in the module's order as an unsigned integer: `f64::total_cmp` of
/// `|v|` is the order of these keys (the same bit manipulation as `total_cmp`, its sign bit
/// flipped so that the keys compare as `u64`).
#[inline(always)]
fn magnitude_key<T: Float>(v: T) -> u64 {
    let b = v.abs().to_f64().to_bits() as i64;
    let ordered = b ^ ((((b >> 63) as u64) >> 1) as i64);
    (ordered as u64) ^ (1 << 63)
}

/// [`select_largest`] without an index permutation, for `0 < k <= n`: the `k`-th largest key
/// is found 16 bits at a time (four histogram passes, each over the values whose key has the
/// digits found so far), then one scan keeps every value above it and, of the values equal to
/// it, the first ones by index: the quickselect's tie rule.
fn select_by_radix<T: Float>(values: &[T], k: usize) -> Selection {
    const BINS: usize = 1 << 16;
    let mut hist = vec![0usize; BINS];
    let (mut prefix, mut mask, mut need) = (0u64, 0u64, k);
    for shift in [48u32, 32, 16, 0] {
        hist.fill(0);
        for &v in values {
            let key = magnitude_key(v);
            if key & mask == prefix {
                hist[((key >> shift) as usize) & (BINS - 1)] += 1;
            }
        }
        // The digit, from the top, at which the count of larger values reaches `need`.
        let mut above = 0usize;
        for d in (0..BINS).rev() {
            if above + hist[d] >= need {
                prefix |= (d as u64) << shift;
                need -= above;
                break;
            }
            above += hist[d];
        }
        mask |= ((BINS - 1) as u64) << shift;
    }
    // `prefix` is the k-th largest key; `need` values equal to it are kept.
    let mut indices = Vec::with_capacity(k);
    let mut threshold = f64::INFINITY;
    for (i, &v) in values.iter().enumerate() {
        let key = magnitude_key(v);
        if key > prefix {
            indices.push(i);
        } else if key == prefix && need > 0 {
            indices.push(i);
            need -= 1;
            threshold = v.abs().to_f64();
        }
    }
    debug_assert_eq!(indices.len(), k);
    Selection { indices, threshold }
}

/// Keep the `k` largest magnitudes of a whole batch treated as one pool; indices are positions
/// in `values` (`block * block_len + offset`). Deterministic (single quickselect).
pub fn select_largest_pooled<T: Float>(values: &[T], k: usize) -> Selection {
    select_largest(values, k)
}

/// Keep the `k` largest magnitudes of each `block_len`-element block separately (in parallel;
/// the result is the same for any thread count). Indices are local to each block; a trailing
/// partial block is treated as a block of its own. `block_len == 0` gives no selections.
pub fn select_largest_per_block<T: Float>(
    values: &[T],
    block_len: usize,
    k: usize,
) -> Vec<Selection> {
    if block_len == 0 {
        return Vec::new();
    }
    values
        .par_chunks(block_len)
        .map(|b| select_largest(b, k))
        .collect()
}

/// Keep every value with `|v| >= threshold` (a NaN threshold keeps nothing).
pub fn keep_by_threshold<T: Float>(values: &[T], threshold: f64) -> Selection {
    let indices = values
        .iter()
        .enumerate()
        .filter(|(_, v)| v.abs().to_f64() >= threshold)
        .map(|(i, _)| i)
        .collect();
    Selection { indices, threshold }
}

/// Set every value not in `sel` to zero (indices outside `values` are ignored).
pub fn zero_all_but<T: Float>(values: &mut [T], sel: &Selection) {
    let mut next = sel.indices.iter().copied().peekable();
    for (i, v) in values.iter_mut().enumerate() {
        while next.peek().is_some_and(|&j| j < i) {
            next.next();
        }
        if next.peek() == Some(&i) {
            next.next();
        } else {
            *v = T::ZERO;
        }
    }
}
