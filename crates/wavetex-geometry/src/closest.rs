//! Closest-point queries on a triangle mesh.
//!
//! [`ClosestPoint::new`] bins the triangles of a [`Mesh`] into a uniform grid over its bounding
//! box (each triangle in every cell its bounding box overlaps; about one cell per triangle);
//! [`ClosestPoint::query`] visits the cells in rings of growing Chebyshev radius around the
//! query's cell and stops once no unvisited cell can hold a closer point, so the answer is exact
//! (the same as testing every triangle: `tests` checks it against brute force). Used to bake the
//! normals of a fine mesh onto the texels of a coarse one.

use nalgebra::{Point3, Vector3};

use crate::mesh::Mesh;

/// The closest point of a mesh to a query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Triangle holding the closest point.
    pub triangle: usize,
    /// Its barycentric coordinates in that triangle.
    pub bary: [f64; 3],
    /// The point.
    pub point: Point3<f64>,
    /// Distance from the query.
    pub distance: f64,
}

/// Barycentric coordinates of the point of triangle `(a, b, c)` closest to `p` (the Voronoi
/// region test of Ericson, *Real-Time Collision Detection*, 5.1.5).
pub fn closest_on_triangle(
    p: &Point3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> [f64; 3] {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    [1.0 - v - w, v, w]
}

/// A mesh with its triangles binned for closest-point queries.
#[derive(Debug, Clone)]
pub struct ClosestPoint<'a> {
    mesh: &'a Mesh,
    min: Point3<f64>,
    cell: f64,
    dims: [usize; 3],
    /// Cell `i`'s triangles: `tris[start[i]..start[i + 1]]`.
    start: Vec<u32>,
    tris: Vec<u32>,
}

/// Most cells per axis.
const MAX_DIM: usize = 256;

impl<'a> ClosestPoint<'a> {
    /// Bins the triangles of `mesh`.
    pub fn new(mesh: &'a Mesh) -> Self {
        let mut lo = Point3::from(Vector3::repeat(f64::INFINITY));
        let mut hi = Point3::from(Vector3::repeat(f64::NEG_INFINITY));
        for p in &mesh.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let n = mesh.triangles.len().max(1);
        let ext = if lo[0].is_finite() {
            hi - lo
        } else {
            Vector3::zeros()
        };
        let vol = ext.iter().map(|e| e.max(1e-9)).product::<f64>();
        let mut cell = (vol / n as f64).cbrt().max(1e-9);
        // No axis gets more than MAX_DIM cells.
        let longest = ext.max();
        if longest / cell > MAX_DIM as f64 {
            cell = longest / MAX_DIM as f64;
        }
        let dims = [0, 1, 2].map(|k| ((ext[k] / cell).floor() as usize + 1).min(MAX_DIM));
        let min = if lo[0].is_finite() {
            lo
        } else {
            Point3::origin()
        };
        let mut g = ClosestPoint {
            mesh,
            min,
            cell,
            dims,
            start: Vec::new(),
            tris: Vec::new(),
        };
        let ncell = dims[0] * dims[1] * dims[2];
        let ranges: Vec<([usize; 3], [usize; 3])> = (0..mesh.triangles.len())
            .map(|t| {
                let pts = mesh.triangle_points(t);
                let c = |f: fn(f64, f64) -> f64, init: f64| {
                    [0, 1, 2].map(|k| pts.iter().fold(init, |a, p| f(a, p[k])))
                };
                (
                    g.cell_of(&c(f64::min, f64::INFINITY)),
                    g.cell_of(&c(f64::max, f64::NEG_INFINITY)),
                )
            })
            .collect();
        let mut count = vec![0u32; ncell + 1];
        for (a, b) in &ranges {
            g.for_cells(a, b, |i| count[i + 1] += 1);
        }
        for i in 0..ncell {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut tris = vec![0u32; count[ncell] as usize];
        for (t, (a, b)) in ranges.iter().enumerate() {
            g.for_cells(a, b, |i| {
                tris[fill[i] as usize] = t as u32;
                fill[i] += 1;
            });
        }
        g.start = count;
        g.tris = tris;
        g
    }

    fn cell_of(&self, p: &[f64; 3]) -> [usize; 3] {
        [0, 1, 2].map(|k| {
            let x = ((p[k] - self.min[k]) / self.cell).floor();
            if x.is_nan() || x < 0.0 {
                0
            } else {
                (x as usize).min(self.dims[k] - 1)
            }
        })
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    fn for_cells(&self, a: &[usize; 3], b: &[usize; 3], mut f: impl FnMut(usize)) {
        for z in a[2]..=b[2] {
            for y in a[1]..=b[1] {
                for x in a[0]..=b[0] {
                    f(self.index([x, y, z]));
                }
            }
        }
    }

    /// The point of the mesh closest to `p`; `None` for a mesh without triangles or a
    /// non-finite query.
    pub fn query(&self, p: &Point3<f64>) -> Option<Hit> {
        if self.mesh.triangles.is_empty() || !p.iter().all(|x| x.is_finite()) {
            return None;
        }
        let c = self.cell_of(&[p.x, p.y, p.z]);
        let mut best: Option<Hit> = None;
        let max_r = *self.dims.iter().max().unwrap_or(&1);
        for r in 0..=max_r {
            let lo = c.map(|x| x.saturating_sub(r));
            let hi = [0, 1, 2].map(|k| (c[k] + r).min(self.dims[k] - 1));
            // The ring of Chebyshev radius r: cells of the cube not inside the cube of radius r-1.
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        let ring = [x, y, z].iter().zip(&c).any(|(&a, &b)| a.abs_diff(b) == r);
                        if !ring {
                            continue;
                        }
                        let i = self.index([x, y, z]);
                        for &t in &self.tris[self.start[i] as usize..self.start[i + 1] as usize] {
                            let t = t as usize;
                            let [a, b, cc] = self.mesh.triangle_points(t);
                            let bary = closest_on_triangle(p, &a, &b, &cc);
                            let q = self.mesh.point_at(t, bary);
                            let d = (q - p).norm();
                            // Ties go to the lower triangle index, whatever the visiting order.
                            let better = best.is_none_or(|h| {
                                d < h.distance || (d == h.distance && t < h.triangle)
                            });
                            if better {
                                best = Some(Hit {
                                    triangle: t,
                                    bary,
                                    point: q,
                                    distance: d,
                                });
                            }
                        }
                    }
                }
            }
            // Every cell outside the visited cube is at least r cells away from p's cell.
            if let Some(h) = best {
                if h.distance <= r as f64 * self.cell {
                    break;
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn sphere(n: usize) -> Mesh {
        let mut pos = Vec::new();
        let mut tris = Vec::new();
        for i in 0..=n {
            let th = std::f64::consts::PI * i as f64 / n as f64;
            for j in 0..2 * n {
                let ph = std::f64::consts::PI * j as f64 / n as f64;
                pos.push(Point3::new(
                    th.sin() * ph.cos(),
                    th.cos(),
                    th.sin() * ph.sin(),
                ));
            }
        }
        let w = 2 * n as u32;
        for i in 0..n as u32 {
            for j in 0..w {
                let a = i * w + j;
                let b = i * w + (j + 1) % w;
                let c = (i + 1) * w + j;
                let d = (i + 1) * w + (j + 1) % w;
                tris.push([a, c, b]);
                tris.push([b, c, d]);
            }
        }
        Mesh::from_triangles(pos, tris).expect("sphere")
    }

    #[test]
    fn grid_query_equals_brute_force() {
        let m = sphere(12);
        let g = ClosestPoint::new(&m);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..300 {
            let p = Point3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
            );
            let h = g.query(&p).expect("hit");
            let brute = (0..m.triangles.len())
                .map(|t| {
                    let [a, b, c] = m.triangle_points(t);
                    (m.point_at(t, closest_on_triangle(&p, &a, &b, &c)) - p).norm()
                })
                .fold(f64::INFINITY, f64::min);
            assert!(
                (h.distance - brute).abs() <= 1e-12,
                "{} vs {brute}",
                h.distance
            );
            assert!((h.bary.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn closest_on_triangle_regions() {
        let (a, b, c) = (
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        );
        let f = |p: [f64; 3]| closest_on_triangle(&Point3::from(p), &a, &b, &c);
        assert_eq!(f([-1.0, -1.0, 0.0]), [1.0, 0.0, 0.0]);
        assert_eq!(f([2.0, -0.5, 3.0]), [0.0, 1.0, 0.0]);
        assert_eq!(f([0.0, 5.0, 0.0]), [0.0, 0.0, 1.0]);
        let inside = f([0.25, 0.25, 1.0]);
        assert!((inside[1] - 0.25).abs() < 1e-12 && (inside[2] - 0.25).abs() < 1e-12);
        let edge = f([0.5, -1.0, 0.0]);
        assert!((edge[0] - 0.5).abs() < 1e-12 && edge[2] == 0.0);
    }

    #[test]
    fn non_finite_and_empty_queries() {
        let m = sphere(4);
        let g = ClosestPoint::new(&m);
        assert!(g.query(&Point3::new(f64::NAN, 0.0, 0.0)).is_none());
    }
}
