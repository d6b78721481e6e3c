//! Merging aligned scans into one closed surface: TSDF fusion and marching tetrahedra.
//!
//! Every scan is turned back into its range image (the points lie on pixel rays). For each voxel
//! centre and scan: behind the measured depth by more than the truncation band, nothing is
//! learnt; within the band, the signed distance along the ray (clamped to the band) is averaged;
//! a voxel seen through a pixel with no measurement (the sensor saw past the object there) is
//! carved as outside. Voxels nothing said anything about are inside, so the zero level set is
//! closed. The surface is extracted with marching tetrahedra (six tetrahedra per cube around the
//! same diagonal, so neighbouring cubes split their shared faces the same way); vertices on the
//! same grid edge are shared, so the mesh is watertight and has one layer where scans overlap.
//!
//! Where no scan saw the surface (the underside of a turntable object seen from above, the
//! belly between the legs) the unknown-inside rule closes the surface along the boundary of the
//! carved space: a hull that hangs centimetres off the object. Those vertices are known exactly
//! (their grid edge joins an unknown voxel to a carved one, no measurement on either end), so
//! they are then *faired*: moved, with the observed vertices held, to the smoothest surface
//! spanning the hole (discrete membrane: each unseen vertex the mean of its neighbours, Gauss-
//! Seidel in vertex order, so the result does not depend on the thread count). The mesh stays
//! watertight (connectivity is unchanged). Closed components with no observed vertex at all
//! (space no scan looked at, enclosed by carving) are dropped.

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

use crate::error::{Result, ScanError};
use crate::io::{Scan, Sensor};

/// Settings of [`merge`].
#[derive(Debug, Clone, PartialEq)]
pub struct MergeParams {
    /// Voxel size in scene units (0: the scans' median point spacing).
    pub voxel: f64,
    /// Truncation band, in voxels.
    pub truncation: f64,
    /// Empty voxels around the points' bounding box.
    pub padding: usize,
    /// Largest number of voxels.
    pub max_voxels: usize,
    /// Voxels no scan said anything about count as inside (closes unseen regions).
    pub unknown_inside: bool,
    /// Sweeps of membrane fairing over the vertices no scan observed (0: keep the carved hull).
    pub fair_unseen_sweeps: usize,
}

impl Default for MergeParams {
    fn default() -> Self {
        MergeParams {
            voxel: 0.0,
            truncation: 3.0,
            padding: 3,
            max_voxels: 64_000_000,
            unknown_inside: true,
            fair_unseen_sweeps: 2000,
        }
    }
}

/// A triangle mesh (vertices shared, counter-clockwise seen from outside).
#[derive(Debug, Clone, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub positions: Vec<Point3<f64>>,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Edges used by other than exactly two triangles (0 for a watertight mesh).
    pub fn open_edges(&self) -> usize {
        let mut count: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &self.triangles {
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                *count.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        count.values().filter(|&&c| c != 2).count()
    }

    /// Directed edges with no reverse edge of another triangle (0: the surface is closed and
    /// consistently oriented, even where more than two triangles meet at an edge).
    pub fn boundary_edges(&self) -> usize {
        let mut count: HashMap<(u32, u32), i64> = HashMap::new();
        for t in &self.triangles {
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                *count.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
            }
        }
        count.values().map(|c| c.unsigned_abs() as usize).sum()
    }
}

struct DepthMap {
    w: usize,
    h: usize,
    z: Vec<f32>,
}

impl DepthMap {
    fn new(points: &[Point3<f64>], s: &Sensor) -> DepthMap {
        let (w, h) = (s.width as usize, s.height as usize);
        let mut z = vec![f32::NAN; w * h];
        for p in points {
            if p.z <= 0.0 {
                continue;
            }
            let u = (s.fx * p.x / p.z + s.cx).round();
            let v = (s.fy * p.y / p.z + s.cy).round();
            if u < 0.0 || v < 0.0 || u >= w as f64 || v >= h as f64 {
                continue;
            }
            let i = v as usize * w + u as usize;
            if z[i].is_nan() || (p.z as f32) < z[i] {
                z[i] = p.z as f32;
            }
        }
        DepthMap { w, h, z }
    }

    fn at(&self, u: i64, v: i64) -> Option<f32> {
        if u < 0 || v < 0 || u >= self.w as i64 || v >= self.h as i64 {
            return None;
        }
        Some(self.z[v as usize * self.w + u as usize])
    }
}

/// The sensor's pixel footprint at the scans' median depth (a voxel size matching the data).
pub fn pixel_footprint(scans: &[Scan], sensor: &Sensor) -> f64 {
    let mut z: Vec<f64> = scans
        .iter()
        .flat_map(|s| s.points.iter().step_by(16).map(|p| p.z))
        .collect();
    if z.is_empty() {
        return 0.0;
    }
    let mid = z.len() / 2;
    z.select_nth_unstable_by(mid, f64::total_cmp);
    z[mid] / sensor.fx.max(sensor.fy)
}

/// Fuses the scans at `poses` into one closed mesh (`spacing`: the voxel size when
/// `params.voxel` is 0, e.g. [`pixel_footprint`] or [`crate::Alignment::spacing`]).
pub fn merge(
    scans: &[Scan],
    poses: &[Isometry3<f64>],
    sensor: &Sensor,
    spacing: f64,
    params: &MergeParams,
) -> Result<TriMesh> {
    let invalid = |m: String| ScanError::Numerical {
        context: "merge".into(),
        message: m,
    };
    let voxel = if params.voxel > 0.0 {
        params.voxel
    } else {
        spacing
    };
    if !(voxel.is_finite() && voxel > 0.0) {
        return Err(invalid(format!("voxel size {voxel} must be positive")));
    }
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for (s, p) in scans.iter().zip(poses) {
        for q in &s.points {
            let w = p * q;
            lo = lo.inf(&w.coords);
            hi = hi.sup(&w.coords);
        }
    }
    if !lo.x.is_finite() {
        return Err(invalid("no points to merge".into()));
    }
    let pad = params.padding as f64 * voxel;
    lo -= Vector3::repeat(pad);
    hi += Vector3::repeat(pad);
    let dims = ((hi - lo) / voxel).map(|d| d.ceil() as usize + 1);
    let total = dims.x * dims.y * dims.z;
    if total > params.max_voxels {
        return Err(invalid(format!(
            "{} x {} x {} voxels exceed the limit of {}; choose a larger voxel",
            dims.x, dims.y, dims.z, params.max_voxels
        )));
    }
    let depth: Vec<DepthMap> = scans
        .iter()
        .map(|s| DepthMap::new(&s.points, sensor))
        .collect();
    let inv: Vec<Isometry3<f64>> = poses.iter().map(|p| p.inverse()).collect();
    let mu = params.truncation * voxel;
    let (nx, ny) = (dims.x, dims.y);
    let unknown_inside = params.unknown_inside;
    let mut sdf = vec![0.0f32; total];
    let mut measured = vec![false; total];
    sdf.par_chunks_mut(nx * ny)
        .zip(measured.par_chunks_mut(nx * ny))
        .enumerate()
        .for_each(|(k, (slab, seen))| {
            for j in 0..ny {
                for i in 0..nx {
                    let x = Point3::from(lo + Vector3::new(i as f64, j as f64, k as f64) * voxel);
                    let (mut sum, mut wsum, mut carved) = (0.0f64, 0.0f64, false);
                    for (d, t) in depth.iter().zip(&inv) {
                        let c = t * x;
                        if c.z <= 1e-9 {
                            continue;
                        }
                        let uf = sensor.fx * c.x / c.z + sensor.cx;
                        let vf = sensor.fy * c.y / c.z + sensor.cy;
                        let (u, v) = (uf.round() as i64, vf.round() as i64);
                        let Some(z0) = d.at(u, v) else { continue };
                        if z0.is_nan() {
                            // Free space only when no neighbour pixel saw the object either.
                            let near = (-1..=1)
                                .flat_map(|dv| (-1..=1).map(move |du| (du, dv)))
                                .any(|(du, dv)| d.at(u + du, v + dv).is_some_and(|z| !z.is_nan()));
                            if !near {
                                carved = true;
                            }
                            continue;
                        }
                        // Bilinear depth when the four pixels around the projection all measured.
                        let (u0, v0) = (uf.floor() as i64, vf.floor() as i64);
                        let (fu, fv) = (uf - u0 as f64, vf - v0 as f64);
                        let z = match (
                            d.at(u0, v0),
                            d.at(u0 + 1, v0),
                            d.at(u0, v0 + 1),
                            d.at(u0 + 1, v0 + 1),
                        ) {
                            (Some(a), Some(b), Some(cc), Some(dd))
                                if !(a.is_nan() || b.is_nan() || cc.is_nan() || dd.is_nan())
                                    && (a.max(b).max(cc).max(dd) - a.min(b).min(cc).min(dd))
                                        < mu as f32 =>
                            {
                                (a as f64 * (1.0 - fu) + b as f64 * fu) * (1.0 - fv)
                                    + (cc as f64 * (1.0 - fu) + dd as f64 * fu) * fv
                            }
                            _ => z0 as f64,
                        };
                        let along = c.coords.norm() / c.z;
                        let s = (z - c.z) * along;
                        if s < -mu {
                            continue;
                        }

                        sum += (s / mu).min(1.0);
                        wsum += 1.0;
                    }
                    // Within some scan's truncation band (not merely seen as free space).
                    seen[j * nx + i] = !carved && wsum > 0.0 && sum < wsum;
                    slab[j * nx + i] = if carved {
                        1.0
                    } else if wsum > 0.0 {
                        (sum / wsum) as f32
                    } else if unknown_inside {
                        -1.0
                    } else {
                        1.0
                    };
                }
            }
        });
    let (mut mesh, observed) = extract(&sdf, &measured, dims.x, dims.y, dims.z, lo, voxel);
    if unknown_inside && params.fair_unseen_sweeps > 0 {
        mesh = fair_unseen(mesh, &observed, params.fair_unseen_sweeps);
    }
    Ok(mesh)
}

/// Moves the unobserved vertices to the membrane spanning the observed ones (see the module
/// docs) and drops closed components without any observed vertex.
fn fair_unseen(mesh: TriMesh, observed: &[bool], sweeps: usize) -> TriMesh {
    let n = mesh.positions.len();
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n];
    for t in &mesh.triangles {
        for e in 0..3 {
            let (a, b) = (t[e], t[(e + 1) % 3]);
            adj[a as usize].push(b);
            adj[b as usize].push(a);
        }
    }
    for a in &mut adj {
        a.sort_unstable();
        a.dedup();
    }
    // Components (breadth first in vertex order) and whether each has an observed vertex.
    let mut comp = vec![u32::MAX; n];
    let mut anchored = Vec::new();
    for start in 0..n {
        if comp[start] != u32::MAX {
            continue;
        }
        let c = anchored.len() as u32;
        let mut any = false;
        let mut stack = vec![start];
        comp[start] = c;
        while let Some(v) = stack.pop() {
            any |= observed[v];
            for &w in &adj[v] {
                if comp[w as usize] == u32::MAX {
                    comp[w as usize] = c;
                    stack.push(w as usize);
                }
            }
        }
        anchored.push(any);
    }
    let mut positions = mesh.positions;
    let free: Vec<usize> = (0..n)
        .filter(|&v| !observed[v] && anchored[comp[v] as usize] && !adj[v].is_empty())
        .collect();
    for _ in 0..sweeps {
        let mut moved = 0.0f64;
        for &v in &free {
            let mut c = Vector3::zeros();
            for &w in &adj[v] {
                c += positions[w as usize].coords;
            }
            let p = Point3::from(c / adj[v].len() as f64);
            moved = moved.max((p - positions[v]).norm());
            positions[v] = p;
        }
        if moved < 1e-7 {
            break;
        }
    }
    // Drop unanchored components, renumbering the kept vertices in order.
    let mut remap = vec![u32::MAX; n];
    let mut kept = Vec::with_capacity(n);
    for v in 0..n {
        if anchored[comp[v] as usize] {
            remap[v] = kept.len() as u32;
            kept.push(positions[v]);
        }
    }
    let triangles = mesh
        .triangles
        .iter()
        .filter(|t| anchored[comp[t[0] as usize] as usize])
        .map(|t| t.map(|v| remap[v as usize]))
        .collect();
    TriMesh {
        positions: kept,
        triangles,
    }
}

/// Marching tetrahedra on the grid (`value > 0` outside); also whether each vertex lies on a grid
/// edge with a measured voxel at either end (observed by some scan).
fn extract(
    sdf: &[f32],
    measured: &[bool],
    nx: usize,
    ny: usize,
    nz: usize,
    lo: Vector3<f64>,
    voxel: f64,
) -> (TriMesh, Vec<bool>) {
    const CORNER: [[usize; 3]; 8] = [
        [0, 0, 0],
        [1, 0, 0],
        [1, 1, 0],
        [0, 1, 0],
        [0, 0, 1],
        [1, 0, 1],
        [1, 1, 1],
        [0, 1, 1],
    ];
    // Six tetrahedra around the diagonal 0-6.
    const TETS: [[usize; 4]; 6] = [
        [0, 6, 1, 2],
        [0, 6, 2, 3],
        [0, 6, 3, 7],
        [0, 6, 7, 4],
        [0, 6, 4, 5],
        [0, 6, 5, 1],
    ];
    let idx = |i: usize, j: usize, k: usize| (k * ny + j) * nx + i;
    let pos = |g: usize| {
        let i = g % nx;
        let j = (g / nx) % ny;
        let k = g / (nx * ny);
        Point3::from(lo + Vector3::new(i as f64, j as f64, k as f64) * voxel)
    };
    let mut verts: HashMap<(usize, usize), u32> = HashMap::new();
    let mut positions = Vec::new();
    let mut observed = Vec::new();
    let mut triangles = Vec::new();
    let mut vertex = |a: usize, b: usize, positions: &mut Vec<Point3<f64>>| -> u32 {
        let key = (a.min(b), a.max(b));
        *verts.entry(key).or_insert_with(|| {
            let (va, vb) = (sdf[a] as f64, sdf[b] as f64);
            let t = (va / (va - vb)).clamp(0.0, 1.0);
            let p = pos(a) + (pos(b) - pos(a)) * t;
            positions.push(p);
            observed.push(measured[a] || measured[b]);
            (positions.len() - 1) as u32
        })
    };
    for k in 0..nz - 1 {
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let g: [usize; 8] = CORNER.map(|c| idx(i + c[0], j + c[1], k + c[2]));
                let inside = g.map(|x| sdf[x] <= 0.0);
                if inside.iter().all(|&b| b) || inside.iter().all(|&b| !b) {
                    continue;
                }
                for tet in TETS {
                    let t = tet.map(|c| g[c]);
                    let ins: Vec<usize> = t.iter().copied().filter(|&x| sdf[x] <= 0.0).collect();
                    let out: Vec<usize> = t.iter().copied().filter(|&x| sdf[x] > 0.0).collect();
                    let mut tris: Vec<[u32; 3]> = Vec::new();
                    match (ins.len(), out.len()) {
                        (1, 3) => tris.push([
                            vertex(ins[0], out[0], &mut positions),
                            vertex(ins[0], out[1], &mut positions),
                            vertex(ins[0], out[2], &mut positions),
                        ]),
                        (3, 1) => tris.push([
                            vertex(out[0], ins[0], &mut positions),
                            vertex(out[0], ins[1], &mut positions),
                            vertex(out[0], ins[2], &mut positions),
                        ]),
                        (2, 2) => {
                            let a = vertex(ins[0], out[0], &mut positions);
                            let b = vertex(ins[0], out[1], &mut positions);
                            let c = vertex(ins[1], out[1], &mut positions);
                            let d = vertex(ins[1], out[0], &mut positions);
                            tris.push([a, b, c]);
                            tris.push([a, c, d]);
                        }
                        _ => {}
                    }
                    // Orient each triangle's normal from the inside corners to the outside ones.
                    let cin = ins.iter().fold(Vector3::zeros(), |s, &x| s + pos(x).coords)
                        / ins.len().max(1) as f64;
                    let cout = out.iter().fold(Vector3::zeros(), |s, &x| s + pos(x).coords)
                        / out.len().max(1) as f64;
                    for mut tri in tris {
                        let [a, b, c] = tri.map(|v| positions[v as usize]);
                        let n = (b - a).cross(&(c - a));
                        if n.dot(&(cout - cin)) < 0.0 {
                            tri.swap(1, 2);
                        }
                        if tri[0] != tri[1] && tri[1] != tri[2] && tri[0] != tri[2] {
                            triangles.push(tri);
                        }
                    }
                }
            }
        }
    }
    (
        TriMesh {
            positions,
            triangles,
        },
        observed,
    )
}

/// Closest distance from `p` to triangle `(a, b, c)` (Ericson, Real-Time Collision Detection).
pub fn point_triangle_distance(
    p: &Point3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> f64 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.norm();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.norm();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + ab * v)).norm();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.norm();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + ac * w)).norm();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).norm();
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (p - (a + ab * v + ac * w)).norm()
}

/// Distance of each point to the nearest of `triangles` (exact per triangle; candidate triangles
/// from the `candidates` nearest centroids).
pub fn distances_to_mesh(
    points: &[Point3<f64>],
    positions: &[Point3<f64>],
    triangles: &[[u32; 3]],
    candidates: usize,
) -> Vec<f64> {
    let centroids: Vec<Point3<f64>> = triangles
        .iter()
        .map(|t| {
            Point3::from(
                (positions[t[0] as usize].coords
                    + positions[t[1] as usize].coords
                    + positions[t[2] as usize].coords)
                    / 3.0,
            )
        })
        .collect();
    let tree = crate::kdtree::KdTree::new(&centroids);
    points
        .par_iter()
        .map_init(Vec::new, |nb, p| {
            tree.k_nearest(p, candidates, nb);
            nb.iter()
                .map(|&(t, _)| {
                    let [a, b, c] = triangles[t].map(|v| positions[v as usize]);
                    point_triangle_distance(p, &a, &b, &c)
                })
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}
