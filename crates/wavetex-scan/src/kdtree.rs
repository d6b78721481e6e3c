//! A static 3-D k-d tree (nearest neighbour, k nearest, radius count).
//!
//! Written here rather than taken from a crate such as `kiddo`: the queries ICP needs are three
//! small functions over a build-once tree, `kiddo` is not in the workspace's dependency set (and
//! would add its own), and this tree stores the points contiguously in leaf order so a query
//! touches few cache lines. Leaves hold up to [`LEAF`] points; splits are at the median of the
//! widest axis, so the depth is `log2(n / LEAF)`.

use nalgebra::Point3;

/// Largest number of points in a leaf.
pub const LEAF: usize = 8;

#[derive(Debug, Clone, Copy)]
enum Node {
    Leaf { start: u32, end: u32 },
    Split { dim: u8, value: f64, right: u32 },
}

/// A k-d tree over a fixed point set; query results are indices into the original slice.
#[derive(Debug, Clone)]
pub struct KdTree {
    nodes: Vec<Node>,
    pts: Vec<[f64; 3]>,
    ids: Vec<u32>,
}

impl KdTree {
    /// Builds the tree over `points` (an empty set gives a tree whose queries return nothing).
    pub fn new(points: &[Point3<f64>]) -> KdTree {
        let mut ids: Vec<u32> = (0..points.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * points.len() / LEAF + 1);
        if !points.is_empty() {
            build(points, &mut ids, 0, &mut nodes);
        }
        let pts = ids
            .iter()
            .map(|&i| {
                let p = points[i as usize];
                [p.x, p.y, p.z]
            })
            .collect();
        KdTree { nodes, pts, ids }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// True when the tree holds no point.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// Nearest point within `max_dist` of `q`: `(index, squared distance)`.
    pub fn nearest(&self, q: &Point3<f64>, max_dist: f64) -> Option<(usize, f64)> {
        if self.nodes.is_empty() {
            return None;
        }
        let q = [q.x, q.y, q.z];
        let mut best = (u32::MAX, max_dist * max_dist);
        self.nearest_in(0, &q, &mut best);
        (best.0 != u32::MAX).then(|| (self.ids[best.0 as usize] as usize, best.1))
    }

    fn nearest_in(&self, node: usize, q: &[f64; 3], best: &mut (u32, f64)) {
        match self.nodes[node] {
            Node::Leaf { start, end } => {
                for k in start..end {
                    let p = &self.pts[k as usize];
                    let d = sq(p[0] - q[0]) + sq(p[1] - q[1]) + sq(p[2] - q[2]);
                    if d < best.1 {
                        *best = (k, d);
                    }
                }
            }
            Node::Split { dim, value, right } => {
                let diff = q[dim as usize] - value;
                let (near, far) = if diff < 0.0 {
                    (node + 1, right as usize)
                } else {
                    (right as usize, node + 1)
                };
                self.nearest_in(near, q, best);
                if diff * diff < best.1 {
                    self.nearest_in(far, q, best);
                }
            }
        }
    }

    /// The `k` nearest points of `q` (nearest first): `(index, squared distance)`, written into
    /// `out` (cleared first).
    pub fn k_nearest(&self, q: &Point3<f64>, k: usize, out: &mut Vec<(usize, f64)>) {
        out.clear();
        if self.nodes.is_empty() || k == 0 {
            return;
        }
        let q = [q.x, q.y, q.z];
        let mut heap: Vec<(f64, u32)> = Vec::with_capacity(k + 1);
        self.knn_in(0, &q, k, &mut heap);
        out.extend(
            heap.iter()
                .map(|&(d, i)| (self.ids[i as usize] as usize, d)),
        );
    }

    fn knn_in(&self, node: usize, q: &[f64; 3], k: usize, best: &mut Vec<(f64, u32)>) {
        match self.nodes[node] {
            Node::Leaf { start, end } => {
                for i in start..end {
                    let p = &self.pts[i as usize];
                    let d = sq(p[0] - q[0]) + sq(p[1] - q[1]) + sq(p[2] - q[2]);
                    if best.len() < k || d < best[best.len() - 1].0 {
                        let pos = best.partition_point(|e| e.0 <= d);
                        best.insert(pos, (d, i));
                        best.truncate(k);
                    }
                }
            }
            Node::Split { dim, value, right } => {
                let diff = q[dim as usize] - value;
                let (near, far) = if diff < 0.0 {
                    (node + 1, right as usize)
                } else {
                    (right as usize, node + 1)
                };
                self.knn_in(near, q, k, best);
                if best.len() < k || diff * diff < best[best.len() - 1].0 {
                    self.knn_in(far, q, k, best);
                }
            }
        }
    }
}

fn sq(x: f64) -> f64 {
    x * x
}

fn build(points: &[Point3<f64>], ids: &mut [u32], offset: usize, nodes: &mut Vec<Node>) {
    if ids.len() <= LEAF {
        nodes.push(Node::Leaf {
            start: offset as u32,
            end: (offset + ids.len()) as u32,
        });
        return;
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for &i in ids.iter() {
        let p = points[i as usize];
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let dim = (0..3)
        .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
        .unwrap_or(0);
    let mid = ids.len() / 2;
    ids.select_nth_unstable_by(mid, |&a, &b| {
        points[a as usize][dim].total_cmp(&points[b as usize][dim])
    });
    let value = points[ids[mid] as usize][dim];
    let me = nodes.len();
    nodes.push(Node::Split {
        dim: dim as u8,
        value,
        right: 0,
    });
    let (left, right) = ids.split_at_mut(mid);
    build(points, left, offset, nodes);
    let r = nodes.len() as u32;
    if let Node::Split { right: slot, .. } = &mut nodes[me] {
        *slot = r;
    }
    build(points, right, offset + mid, nodes);
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn matches_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let pts: Vec<Point3<f64>> = (0..2000)
            .map(|_| Point3::new(rng.random(), rng.random::<f64>() * 0.1, rng.random()))
            .collect();
        let tree = KdTree::new(&pts);
        let mut out = Vec::new();
        for _ in 0..200 {
            let q = Point3::new(rng.random(), rng.random(), rng.random());
            let mut brute: Vec<(usize, f64)> = pts
                .iter()
                .enumerate()
                .map(|(i, p)| (i, (p - q).norm_squared()))
                .collect();
            brute.sort_by(|a, b| a.1.total_cmp(&b.1));
            let (i, d) = tree.nearest(&q, 10.0).expect("a point within 10");
            assert_eq!(d, brute[0].1);
            assert_eq!(pts[i], pts[brute[0].0]);
            tree.k_nearest(&q, 5, &mut out);
            for (a, b) in out.iter().zip(&brute) {
                assert_eq!(a.1, b.1);
            }
            let r = brute[3].1.sqrt() * 0.999;
            assert!(tree.nearest(&q, brute[0].1.sqrt() * 0.999).is_none());
            assert!(tree.nearest(&q, r).is_some());
        }
        assert!(KdTree::new(&[]).nearest(&Point3::origin(), 1.0).is_none());
    }
}
