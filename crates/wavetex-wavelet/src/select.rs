//! Coefficient selection: keep the `k` largest magnitudes (O(n) quickselect, deterministic
//! tie-break by index), over one block, a pooled batch or each block of a batch; or keep by
//! threshold.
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

/// Keep the `k` (clamped to `values.len()`) largest-magnitude values: expected O(n)
/// (`select_nth_unstable_by`, then one scan for the ascending indices).
pub fn select_largest<T: Float>(values: &[T], k: usize) -> Selection {
    let n = values.len();
    let k = k.min(n);
    if k == 0 {
        return Selection {
            indices: Vec::new(),
            threshold: f64::INFINITY,
        };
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
