//! Mesh simplification for the capture mesh: quadric-error edge collapse (Garland-Heckbert)
//! through meshoptimizer (`meshopt`, already a workspace dependency of the codec and `synth`),
//! which keeps the topology (a watertight mesh stays watertight), keeps open borders in place
//! when asked (`lock_border`: the silhouette of an open scan), and reports the error it reached.
//! Vertices are kept at input positions (no relocation), so every output vertex lies on the
//! input surface.

use std::path::Path;

use nalgebra::Point3;

use crate::error::{Result, ScanError};
use crate::merge::TriMesh;

/// Settings of [`simplify`].
#[derive(Debug, Clone, PartialEq)]
pub struct SimplifyParams {
    /// Target number of triangles.
    pub faces: usize,
    /// Keep vertices on open borders in place (no effect on a closed mesh).
    pub lock_border: bool,
    /// Largest error allowed, relative to the mesh's extent (1: unbounded, the target decides).
    pub max_error: f32,
}

impl Default for SimplifyParams {
    fn default() -> Self {
        SimplifyParams {
            faces: 5000,
            lock_border: true,
            max_error: 1.0,
        }
    }
}

/// A simplified mesh and the error meshoptimizer reports.
#[derive(Debug, Clone, PartialEq)]
pub struct Simplified {
    /// The mesh (only the vertices still used, in first-use order).
    pub mesh: TriMesh,
    /// Quadric error reached, in scene units (meshoptimizer's relative error times the extent).
    pub error: f64,
}

/// Simplifies `mesh` to about `params.faces` triangles. `source` (the input file) names the
/// input in errors.
pub fn simplify(mesh: &TriMesh, params: &SimplifyParams, source: &Path) -> Result<Simplified> {
    let invalid = |field: &str, message: String| ScanError::Invalid {
        path: source.to_path_buf(),
        field: field.into(),
        message,
    };
    if params.faces < 4 {
        return Err(invalid(
            "faces",
            format!("{}: at least 4 triangles are needed", params.faces),
        ));
    }
    if !(params.max_error.is_finite() && params.max_error > 0.0) {
        return Err(invalid(
            "max_error",
            format!("{} must be positive", params.max_error),
        ));
    }
    if mesh.triangles.is_empty() {
        return Err(invalid("triangles", "the mesh has no triangles".into()));
    }
    let n = mesh.positions.len();
    if let Some(t) = mesh
        .triangles
        .iter()
        .find(|t| t.iter().any(|&v| v as usize >= n))
    {
        return Err(invalid(
            "triangles",
            format!("triangle {t:?} names a vertex past the {n} vertices"),
        ));
    }
    // Vertices at the same position (marching tetrahedra makes them where the distance is exactly
    // zero at a grid point) are welded first: meshoptimizer takes coincident vertices for an
    // attribute seam and may collapse the two sides differently, opening cracks.
    let mut weld: std::collections::HashMap<[u32; 3], u32> = std::collections::HashMap::new();
    let mut verts: Vec<[f32; 3]> = Vec::new();
    let mut source_of: Vec<usize> = Vec::new();
    let index: Vec<u32> = mesh
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let v = [p.x as f32, p.y as f32, p.z as f32];
            *weld.entry(v.map(f32::to_bits)).or_insert_with(|| {
                verts.push(v);
                source_of.push(i);
                (verts.len() - 1) as u32
            })
        })
        .collect();
    let flat: Vec<u32> = mesh
        .triangles
        .iter()
        .map(|t| t.map(|v| index[v as usize]))
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .flatten()
        .collect();
    let mut options = meshopt::SimplifyOptions::None;
    if params.lock_border {
        options |= meshopt::SimplifyOptions::LockBorder;
    }
    let mut rel_error = 0.0f32;
    let out = meshopt::simplify_decoder(
        &flat,
        &verts,
        params.faces.min(flat.len() / 3) * 3,
        params.max_error,
        options,
        Some(&mut rel_error),
    );
    let mut remap = vec![u32::MAX; verts.len()];
    let mut positions: Vec<Point3<f64>> = Vec::new();
    let mut triangles = Vec::with_capacity(out.len() / 3);
    for tri in out.chunks_exact(3) {
        let mut t = [0u32; 3];
        for (k, &v) in tri.iter().enumerate() {
            let v = v as usize;
            if remap[v] == u32::MAX {
                remap[v] = positions.len() as u32;
                positions.push(mesh.positions[source_of[v]]);
            }
            t[k] = remap[v];
        }
        triangles.push(t);
    }
    if triangles.len() < 4 {
        return Err(invalid(
            "faces",
            format!(
                "simplifying {} triangles toward {} left {}",
                mesh.triangles.len(),
                params.faces,
                triangles.len()
            ),
        ));
    }
    let scale = meshopt::simplify_scale_decoder(&verts) as f64;
    Ok(Simplified {
        mesh: TriMesh {
            positions,
            triangles,
        },
        error: rel_error as f64 * scale,
    })
}
