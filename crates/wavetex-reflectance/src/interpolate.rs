//! Filling texels without their own estimate from estimated texels nearby on the surface,
//! through the [`TexelGraph`] (so across patch borders, never through the atlas layout).
//!
//! Breadth-first rings from the known set: every texel of ring `k` gets the inverse-distance
//! weighted mean of its neighbours in rings `< k` (Jacobi style, so the result does not depend on
//! the processing order). Texels no known texel reaches get the per-component median of the known
//! values. Deterministic.

use nalgebra::Point3;

use crate::input::TexelGraph;

/// Fills `values[t]` for every `t` with `!known[t]`. Returns the number of texels that were not
/// reachable and got the global median (0 when nothing is known: values stay untouched then).
pub(crate) fn fill<const K: usize>(
    graph: &TexelGraph,
    positions: &[Point3<f64>],
    known: &[bool],
    values: &mut [[f64; K]],
) -> usize {
    let n = known.len();
    let mut assigned = known.to_vec();
    let mut frontier: Vec<usize> = (0..n).filter(|&t| known[t]).collect();
    if frontier.is_empty() {
        return 0;
    }
    let mut in_ring = vec![false; n];
    let mut ring: Vec<usize> = Vec::new();
    let mut new_vals: Vec<[f64; K]> = Vec::new();
    while !frontier.is_empty() {
        ring.clear();
        for &f in &frontier {
            for &u in graph.of(f) {
                let u = u as usize;
                if !assigned[u] && !in_ring[u] {
                    in_ring[u] = true;
                    ring.push(u);
                }
            }
        }
        ring.sort_unstable();
        new_vals.clear();
        let mut next = Vec::with_capacity(ring.len());
        for &u in &ring {
            let mut acc = [0.0f64; K];
            let mut wsum = 0.0;
            for &v in graph.of(u) {
                let v = v as usize;
                if !assigned[v] {
                    continue;
                }
                let d = (positions[u] - positions[v]).norm();
                let w = if d.is_finite() && d > 1e-12 {
                    1.0 / d
                } else {
                    1e12
                };
                for k in 0..K {
                    acc[k] += w * values[v][k];
                }
                wsum += w;
            }
            if wsum > 0.0 {
                for a in acc.iter_mut() {
                    *a /= wsum;
                }
                new_vals.push(acc);
                next.push(u);
            } else {
                // Reached only through an asymmetric edge: leave it for the median fallback.
                new_vals.push([f64::NAN; K]);
            }
        }
        for (&u, val) in ring.iter().zip(&new_vals) {
            in_ring[u] = false;
            if !val[0].is_nan() {
                values[u] = *val;
                assigned[u] = true;
            }
        }
        frontier = next;
    }
    let unreached: Vec<usize> = (0..n).filter(|&t| !assigned[t]).collect();
    if !unreached.is_empty() {
        let mut med = [0.0f64; K];
        for (k, m) in med.iter_mut().enumerate() {
            let mut col: Vec<f64> = (0..n).filter(|&t| known[t]).map(|t| values[t][k]).collect();
            col.sort_by(f64::total_cmp);
            *m = col[col.len() / 2];
        }
        for &t in &unreached {
            values[t] = med;
        }
    }
    unreached.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chain_fills_from_both_ends_and_median_for_islands() {
        // 0 - 1 - 2 - 3 - 4, plus isolated 5.
        let offsets = [0u32, 1, 3, 5, 7, 8, 8];
        let neighbors = [1u32, 0, 2, 1, 3, 2, 4, 3];
        let g = TexelGraph {
            offsets: &offsets,
            neighbors: &neighbors,
        };
        let pos: Vec<Point3<f64>> = (0..6).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        let known = [true, false, false, false, true, false];
        let mut v = [[1.0], [0.0], [0.0], [0.0], [3.0], [0.0]];
        let unreached = fill(&g, &pos, &known, &mut v);
        assert_eq!(unreached, 1);
        assert_eq!(v[1], [1.0]);
        assert_eq!(v[3], [3.0]);
        assert_eq!(v[2], [2.0]);
        assert_eq!(v[5], [3.0]); // median of {1, 3} (upper)
    }

    #[test]
    fn follows_the_surface_graph_not_the_index_order() {
        // Surface chain 0 - 3 - 1 - 4 - 2 (index order is not surface order).
        let offsets = [0u32, 1, 3, 4, 6, 8];
        let neighbors = [3u32, 3, 4, 4, 0, 1, 1, 2];
        let g = TexelGraph {
            offsets: &offsets,
            neighbors: &neighbors,
        };
        let along = [0.0, 2.0, 4.0, 1.0, 3.0]; // position along the chain
        let pos: Vec<Point3<f64>> = along.iter().map(|&x| Point3::new(x, 0.0, 0.0)).collect();
        let known = [true, false, true, false, false];
        let mut v = [[1.0], [0.0], [5.0], [0.0], [0.0]];
        assert_eq!(fill(&g, &pos, &known, &mut v), 0);
        assert_eq!(v[3], [1.0]);
        assert_eq!(v[4], [5.0]);
        assert_eq!(v[1], [3.0]);
    }
}
