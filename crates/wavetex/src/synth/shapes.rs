//! Procedural meshes for synthetic captures: a UV sphere, a torus, a bumpy blob and a blob with
//! fine bumps; and the decimated mesh a capture can be given instead of the rendered one
//! ([`capture_mesh`]: `wavetex synth --mesh-faces N`).
//!
//! Each generator returns vertex positions and counter-clockwise (outward-facing) triangles, ready
//! for [`wavetex_geometry::Mesh::from_triangles`]. Object space: centred at the origin, radius
//! about 0.5, the turntable axis is +y.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};
use wavetex_geometry::{GeometryError, Mesh};

/// The procedural shapes `wavetex synth` can make.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// A UV sphere of radius 0.5.
    Sphere,
    /// A torus (major radius 0.35, minor 0.15) standing on the turntable, its axis along x.
    Torus,
    /// A sphere with smooth low-frequency bumps (radius 0.5 +- 0.06).
    Blob,
    /// The blob with fine bumps on top (16 lobes around, 12 from pole to pole, +- 0.012: up to
    /// about 20 degrees of normal tilt): geometric detail that a mesh of a few thousand
    /// triangles cannot follow.
    Bumpy,
}

impl std::str::FromStr for Shape {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "sphere" => Ok(Shape::Sphere),
            "torus" => Ok(Shape::Torus),
            "blob" => Ok(Shape::Blob),
            "bumpy" => Ok(Shape::Bumpy),
            other => Err(format!(
                "unknown shape {other:?} (expected sphere, torus, blob or bumpy)"
            )),
        }
    }
}

/// Vertex positions and triangles of a procedural mesh.
pub type MeshData = (Vec<Point3<f64>>, Vec<[u32; 3]>);

/// Builds `shape` with about `2 * rings * segments` triangles.
pub fn generate(shape: Shape, rings: u32, segments: u32) -> MeshData {
    let rings = rings.max(3);
    let segments = segments.max(3);
    match shape {
        Shape::Sphere => uv_sphere(rings, segments, |_, _| 0.5),
        Shape::Blob => uv_sphere(rings, segments, blob_radius),
        Shape::Bumpy => uv_sphere(rings, segments, |theta, phi| {
            blob_radius(theta, phi) + 0.012 * (16.0 * phi).sin() * (12.0 * theta).sin()
        }),
        Shape::Torus => torus(rings, segments, 0.35, 0.15),
    }
}

fn blob_radius(theta: f64, phi: f64) -> f64 {
    0.5 + 0.04 * (3.0 * phi).sin() * (2.0 * theta).sin()
        + 0.02 * (5.0 * phi + 1.0).cos() * (3.0 * theta).sin()
}

/// Tessellation (rings) to render with when the capture gets a mesh of `mesh_faces` triangles:
/// at least 64 rings (the fine bumps of [`Shape::Bumpy`] need 8 segments per lobe) and at least
/// 8 x `mesh_faces` triangles, so the rendered surface is finer than the written mesh.
pub fn render_rings(rings: u32, mesh_faces: Option<u32>) -> u32 {
    match mesh_faces {
        None => rings,
        Some(n) => {
            let need = (2.0 * f64::from(n)).sqrt().ceil() as u32;
            rings.max(64).max(need)
        }
    }
}

/// The mesh a capture is given, and what the images were rendered from.
#[derive(Debug, Clone)]
pub struct CaptureMesh {
    /// The mesh written as the capture's `mesh.obj`.
    pub mesh: Mesh,
    /// Triangles of the rendered (fine) surface.
    pub fine_faces: usize,
    /// With a decimated mesh: the fine surface's normal at every vertex of `mesh` (its vertices
    /// are a subset of the fine mesh's), in `mesh` order.
    pub fine_normals: Option<Vec<Vector3<f64>>>,
}

/// `fine` itself when `faces` is `None`; otherwise `fine` simplified (meshoptimizer's
/// edge-collapse simplification, topology preserved, no error bound so the target is reached)
/// to about `faces` triangles, with the fine vertex normals of the vertices it kept.
/// Deterministic. Errors when the simplified mesh is unusable (fewer than 4 triangles).
pub fn capture_mesh(fine: &Mesh, faces: Option<u32>) -> Result<CaptureMesh, GeometryError> {
    let fine_faces = fine.triangles.len();
    let Some(target) = faces else {
        return Ok(CaptureMesh {
            mesh: fine.clone(),
            fine_faces,
            fine_normals: None,
        });
    };
    let target = (target.max(4) as usize).min(fine_faces);
    let flat: Vec<u32> = fine.triangles.iter().flatten().copied().collect();
    let verts: Vec<[f32; 3]> = fine
        .positions
        .iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect();
    let bytes: Vec<u8> = verts
        .iter()
        .flat_map(|v| v.iter().flat_map(|c| c.to_le_bytes()))
        .collect();
    let adapter =
        meshopt::VertexDataAdapter::new(&bytes, 12, 0).map_err(|e| GeometryError::InvalidMesh {
            path: "<synthetic mesh>".into(),
            message: format!("meshopt vertex adapter: {e}"),
        })?;
    let simplified = meshopt::simplify(
        &flat,
        &adapter,
        target * 3,
        1.0,
        meshopt::SimplifyOptions::None,
        None,
    );
    // Keep the used vertices in first-use order.
    let mut remap = vec![u32::MAX; fine.positions.len()];
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut tris = Vec::with_capacity(simplified.len() / 3);
    for tri in simplified.chunks_exact(3) {
        let mut out = [0u32; 3];
        for (k, &i) in tri.iter().enumerate() {
            let i = i as usize;
            if remap[i] == u32::MAX {
                remap[i] = positions.len() as u32;
                positions.push(fine.positions[i]);
                normals.push(fine.normals[i]);
            }
            out[k] = remap[i];
        }
        tris.push(out);
    }
    if tris.len() < 4 {
        return Err(GeometryError::InvalidMesh {
            path: "<synthetic mesh>".into(),
            message: format!(
                "simplifying {fine_faces} triangles toward {target} left {}",
                tris.len()
            ),
        });
    }
    let mesh = Mesh::from_triangles(positions, tris)?;
    Ok(CaptureMesh {
        mesh,
        fine_faces,
        fine_normals: Some(normals),
    })
}

/// A UV sphere whose radius may vary with the polar angle `theta` (0 at +y) and azimuth `phi`.
fn uv_sphere(rings: u32, segments: u32, radius: impl Fn(f64, f64) -> f64) -> MeshData {
    use std::f64::consts::PI;
    let mut pos = Vec::new();
    pos.push(Point3::new(0.0, radius(0.0, 0.0), 0.0));
    for r in 1..rings {
        let theta = PI * f64::from(r) / f64::from(rings);
        for s in 0..segments {
            let phi = 2.0 * PI * f64::from(s) / f64::from(segments);
            let rad = radius(theta, phi);
            pos.push(Point3::new(
                rad * theta.sin() * phi.cos(),
                rad * theta.cos(),
                -rad * theta.sin() * phi.sin(),
            ));
        }
    }
    let south = pos.len() as u32;
    pos.push(Point3::new(0.0, -radius(PI, 0.0), 0.0));
    let ring = |r: u32, s: u32| 1 + (r - 1) * segments + (s % segments);
    let mut tris = Vec::new();
    for s in 0..segments {
        tris.push([0, ring(1, s), ring(1, s + 1)]);
    }
    for r in 1..rings - 1 {
        for s in 0..segments {
            let (a, b) = (ring(r, s), ring(r, s + 1));
            let (c, d) = (ring(r + 1, s), ring(r + 1, s + 1));
            tris.push([a, c, d]);
            tris.push([a, d, b]);
        }
    }
    for s in 0..segments {
        tris.push([south, ring(rings - 1, s + 1), ring(rings - 1, s)]);
    }
    (pos, tris)
}

/// A torus around the x axis (so it stands upright on a turntable spinning about y).
fn torus(rings: u32, segments: u32, major: f64, minor: f64) -> MeshData {
    use std::f64::consts::PI;
    let mut pos = Vec::new();
    for i in 0..segments {
        let u = 2.0 * PI * f64::from(i) / f64::from(segments);
        for j in 0..rings {
            let v = 2.0 * PI * f64::from(j) / f64::from(rings);
            let r = major + minor * v.cos();
            pos.push(Point3::new(minor * v.sin(), r * u.cos(), r * u.sin()));
        }
    }
    let idx = |i: u32, j: u32| (i % segments) * rings + (j % rings);
    let mut tris = Vec::new();
    for i in 0..segments {
        for j in 0..rings {
            let (a, b) = (idx(i, j), idx(i + 1, j));
            let (c, d) = (idx(i, j + 1), idx(i + 1, j + 1));
            tris.push([a, b, d]);
            tris.push([a, d, c]);
        }
    }
    (pos, tris)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Signed volume by the divergence theorem: positive for outward-facing triangles.
    fn volume(m: &MeshData) -> f64 {
        m.1.iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| m.0[i as usize].coords);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn shapes_are_closed_and_outward() {
        use std::f64::consts::PI;
        let sphere = generate(Shape::Sphere, 48, 96);
        let v = volume(&sphere);
        let exact = 4.0 / 3.0 * PI * 0.125;
        assert!(
            (v - exact).abs() / exact < 0.01,
            "sphere volume {v} vs {exact}"
        );
        let torus = generate(Shape::Torus, 48, 96);
        let v = volume(&torus);
        let exact = 2.0 * PI * PI * 0.35 * 0.15 * 0.15;
        assert!(
            (v - exact).abs() / exact < 0.01,
            "torus volume {v} vs {exact}"
        );
        assert!(volume(&generate(Shape::Blob, 24, 48)) > 0.0);
        assert!(volume(&generate(Shape::Bumpy, 64, 128)) > 0.0);
        // Closed: every undirected edge is shared by exactly two triangles.
        for shape in [Shape::Sphere, Shape::Torus, Shape::Blob, Shape::Bumpy] {
            let (_, tris) = generate(shape, 8, 12);
            let mut edges = std::collections::BTreeMap::new();
            for t in &tris {
                for k in 0..3 {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
                }
            }
            assert!(edges.values().all(|&n| n == 2), "{shape:?} is not closed");
        }
    }

    #[test]
    fn decimated_mesh_is_coarser_and_keeps_fine_normals() {
        let rings = render_rings(16, Some(1500));
        assert!(rings >= 64);
        let (pos, tris) = generate(Shape::Bumpy, rings, rings * 2);
        let fine = Mesh::from_triangles(pos, tris).unwrap();
        assert!(fine.triangles.len() >= 8 * 1500);
        let cm = capture_mesh(&fine, Some(1500)).unwrap();
        let n = cm.mesh.triangles.len();
        assert!((1200..=1500).contains(&n), "{n} triangles");
        let fine_n = cm.fine_normals.as_ref().unwrap();
        assert_eq!(fine_n.len(), cm.mesh.positions.len());
        // Every kept vertex is a fine vertex, with the fine normal; the coarse mesh's own
        // normals differ from them by the bumps (the detail it lost).
        let mut dev = Vec::new();
        for (k, p) in cm.mesh.positions.iter().enumerate() {
            let i = fine.positions.iter().position(|q| q == p).unwrap();
            assert_eq!(fine.normals[i], fine_n[k]);
            dev.push(cm.mesh.normals[k].angle(&fine_n[k]).to_degrees());
        }
        dev.sort_by(f64::total_cmp);
        let med = dev[dev.len() / 2];
        assert!(med > 3.0, "median coarse-vs-fine normal angle {med} deg");
        // Without a target the fine mesh is the capture's.
        let same = capture_mesh(&fine, None).unwrap();
        assert_eq!(same.mesh.triangles.len(), fine.triangles.len());
        assert!(same.fine_normals.is_none());
    }
}
