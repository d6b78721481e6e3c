//! Curved refinement of a coarse mesh: every triangle split in four, the new vertex of each edge
//! placed on the cubic curve that PN triangles (Vlachos et al. 2001, "Curved PN triangles")
//! give that edge from its two end points and their normals.
//!
//! Meshes of real objects are decimated: their flat triangles cut inside a convex surface and
//! outside a concave one, by up to the sagitta of each edge. At a few hundred pixels across, that
//! is a pixel or more, and every view then sees a texel at a slightly wrong place; the texture's
//! edges and highlights no longer line up between views, which is what the residual has to pay
//! for. The PN edge curve through `p0, p1` with normals `n0, n1` has its middle at
//!
//! `m = (p0 + p1) / 2 - ((p1 - p0) . n0 n0 + (p0 - p1) . n1 n1) / 8`,
//!
//! on the sphere or cylinder through both ends when those are one (exact to second order), and
//! on the edge where the two normals are the plane's. Old vertices stay where they are
//! (interpolating, so a surface that is already right keeps its vertices).
//!
//! Rules, all deterministic (the decoder refines the decoded mesh the same way, to the bit):
//! - positions are welded by exact value first, so a seam that split a vertex gets one normal
//!   and one edge point;
//! - an edge keeps its straight midpoint where it is a boundary or non-manifold edge, or where
//!   its two faces meet at more than [`RefineParams::crease_deg`] (a crease: the curve would bulge
//!   across it);
//! - the normals at a smooth edge's ends are those of its sheet: the area-weighted sum of the
//!   end's faces that lie within the crease angle of the edge's two faces, so the diagonal of a
//!   flat face bounded by creases (a cube's side) stays straight;
//! - new vertices are appended in the order triangles first reach their edges; triangle `t`
//!   becomes `4t .. 4t + 3`: the corners at its vertices 0, 1, 2, then the middle one.

use std::collections::HashMap;

use nalgebra::{Point3, Vector3};

use crate::mesh::Mesh;
use crate::GeometryError;

/// Options of [`refine_pn`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineParams {
    /// Levels of refinement (each splits every triangle in four).
    pub levels: u32,
    /// Largest angle between the faces of an edge, in degrees, that still gets the curved point.
    pub crease_deg: f64,
}

/// The defaults are part of the `.wtex` format (`wavetex-model/6`: a decoder refines the decoded
/// mesh with them, docs/FORMAT.md "Refined mesh"); changing them changes what old files decode to.
impl Default for RefineParams {
    fn default() -> Self {
        RefineParams {
            levels: 1,
            crease_deg: 50.0,
        }
    }
}

/// Most levels [`refine_pn`] accepts (each multiplies the triangle count by 4).
pub const MAX_REFINE_LEVELS: u32 = 3;

/// The mesh refined `params.levels` times (module doc). Level 0 returns a copy.
pub fn refine_pn(mesh: &Mesh, params: &RefineParams) -> Result<Mesh, GeometryError> {
    if params.levels > MAX_REFINE_LEVELS {
        return Err(GeometryError::Limit {
            path: "<refined mesh>".into(),
            message: format!(
                "{} refinement levels, at most {MAX_REFINE_LEVELS}",
                params.levels
            ),
        });
    }
    let mut m = mesh.clone();
    for _ in 0..params.levels {
        m = refine_once(&m, params.crease_deg)?;
    }
    Ok(m)
}

fn pos_key(p: &Point3<f64>) -> [u64; 3] {
    // `+ 0.0` folds -0.0 into 0.0, so the two zeros weld.
    [
        (p.x + 0.0).to_bits(),
        (p.y + 0.0).to_bits(),
        (p.z + 0.0).to_bits(),
    ]
}

fn refine_once(mesh: &Mesh, crease_deg: f64) -> Result<Mesh, GeometryError> {
    let nv = mesh.positions.len();
    // Weld by position: `weld[v]` is the first vertex at v's position.
    let mut first: HashMap<[u64; 3], u32> = HashMap::with_capacity(nv);
    let weld: Vec<u32> = (0..nv)
        .map(|v| *first.entry(pos_key(&mesh.positions[v])).or_insert(v as u32))
        .collect();
    drop(first);
    let face_normals: Vec<Vector3<f64>> = mesh
        .triangles
        .iter()
        .map(|tri| {
            let [a, b, c] = tri.map(|v| mesh.positions[v as usize]);
            (b - a).cross(&(c - a))
        })
        .collect();
    // Faces around each welded vertex, in triangle order (CSR).
    let mut start = vec![0u32; nv + 1];
    for tri in &mesh.triangles {
        for &v in tri {
            start[weld[v as usize] as usize + 1] += 1;
        }
    }
    for i in 0..nv {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut around = vec![0u32; start[nv] as usize];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for &v in tri {
            let w = weld[v as usize] as usize;
            around[fill[w] as usize] = t as u32;
            fill[w] += 1;
        }
    }
    drop(fill);
    let cos_crease = crease_deg.to_radians().cos();
    // The normal at welded vertex `v` of the smooth sheet whose direction is `r` (unit): the
    // area-weighted sum of v's faces within the crease angle of `r`, so a vertex on a crease or
    // a corner gets, for each sheet, that sheet's normal.
    let sheet_normal = |v: u32, r: &Vector3<f64>| {
        let mut n = Vector3::zeros();
        for &f in &around[start[v as usize] as usize..start[v as usize + 1] as usize] {
            let w = &face_normals[f as usize];
            let len = w.norm();
            if len > 0.0 && w.dot(r) >= cos_crease * len {
                n += w;
            }
        }
        let len = n.norm();
        if len > 0.0 && len.is_finite() {
            n / len
        } else {
            *r
        }
    };
    // Faces of each welded edge (at most two are kept; more marks it non-manifold).
    let edge_key = |a: u32, b: u32| {
        let (a, b) = (weld[a as usize], weld[b as usize]);
        (a.min(b), a.max(b))
    };
    let mut faces: HashMap<(u32, u32), (u32, u32, u8)> =
        HashMap::with_capacity(mesh.triangles.len() * 3 / 2 + 1);
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for k in 0..3 {
            let e =
                faces
                    .entry(edge_key(tri[k], tri[(k + 1) % 3]))
                    .or_insert((t as u32, u32::MAX, 0));
            if e.2 == 1 {
                e.1 = t as u32;
            }
            e.2 = e.2.saturating_add(1);
        }
    }
    let mut positions = mesh.positions.clone();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::with_capacity(faces.len());
    let mut triangles = Vec::with_capacity(mesh.triangles.len() * 4);
    for tri in &mesh.triangles {
        let mut m = [0u32; 3];
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            let key = edge_key(a, b);
            m[k] = match mid.get(&key) {
                Some(&i) => i,
                None => {
                    // From the welded ends in key order, so both sides compute the same point.
                    let (p0, p1) = (
                        mesh.positions[key.0 as usize],
                        mesh.positions[key.1 as usize],
                    );
                    let straight = Point3::from((p0.coords + p1.coords) * 0.5);
                    let (f0, f1, count) = faces[&key];
                    let sheet = if count == 2 {
                        let (a0, a1) = (&face_normals[f0 as usize], &face_normals[f1 as usize]);
                        let d = a0.norm() * a1.norm();
                        (d > 0.0 && a0.dot(a1) >= cos_crease * d)
                            .then(|| (a0 / a0.norm() + a1 / a1.norm()).normalize())
                    } else {
                        None
                    };
                    let q = if let Some(r) = sheet {
                        let (n0, n1) = (sheet_normal(key.0, &r), sheet_normal(key.1, &r));
                        let d = p1 - p0;
                        straight - (n0 * d.dot(&n0) - n1 * d.dot(&n1)) * 0.125
                    } else {
                        straight
                    };
                    if positions.len() >= u32::MAX as usize {
                        return Err(GeometryError::Limit {
                            path: "<refined mesh>".into(),
                            message: "more than 2^32 vertices".into(),
                        });
                    }
                    let i = positions.len() as u32;
                    positions.push(q);
                    mid.insert(key, i);
                    i
                }
            };
        }
        let [a, b, c] = *tri;
        let [ab, bc, ca] = m;
        triangles.push([a, ab, ca]);
        triangles.push([ab, b, bc]);
        triangles.push([ca, bc, c]);
        triangles.push([ab, bc, ca]);
    }
    Mesh::from_triangles(positions, triangles)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An octahedron's vertices on the unit sphere, refined: the new vertices lie closer to the
    /// sphere than the straight midpoints (`|m| = 0.707`).
    #[test]
    fn octahedron_points_move_toward_the_sphere() {
        let p = vec![
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(-1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, -1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(0.0, 0.0, -1.0),
        ];
        let t = vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        let m = Mesh::from_triangles(p, t).unwrap();
        let r = refine_pn(
            &m,
            &RefineParams {
                crease_deg: 120.0,
                ..RefineParams::default()
            },
        )
        .unwrap();
        assert_eq!(r.triangles.len(), 32);
        assert_eq!(r.positions.len(), 6 + 12);
        for q in &r.positions[6..] {
            let len = q.coords.norm();
            assert!(len > 0.8 && len < 1.0, "{len}");
        }
        assert!(r.is_closed_outward());
    }
}
