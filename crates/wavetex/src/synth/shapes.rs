//! Procedural meshes for synthetic captures: a UV sphere, a torus and a bumpy blob.
//!
//! Each generator returns vertex positions and counter-clockwise (outward-facing) triangles, ready
//! for [`wavetex_geometry::Mesh::from_triangles`]. Object space: centred at the origin, radius
//! about 0.5, the turntable axis is +y.

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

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
}

impl std::str::FromStr for Shape {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "sphere" => Ok(Shape::Sphere),
            "torus" => Ok(Shape::Torus),
            "blob" => Ok(Shape::Blob),
            other => Err(format!(
                "unknown shape {other:?} (expected sphere, torus or blob)"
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
        Shape::Blob => uv_sphere(rings, segments, |theta, phi| {
            0.5 + 0.04 * (3.0 * phi).sin() * (2.0 * theta).sin()
                + 0.02 * (5.0 * phi + 1.0).cos() * (3.0 * theta).sin()
        }),
        Shape::Torus => torus(rings, segments, 0.35, 0.15),
    }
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
        // Closed: every undirected edge is shared by exactly two triangles.
        for shape in [Shape::Sphere, Shape::Torus, Shape::Blob] {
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
}
