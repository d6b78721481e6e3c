//! Shared helpers for the integration tests: synthetic meshes and the spot fixture.
#![allow(dead_code)]

use std::path::PathBuf;

use nalgebra::{Point3, Vector3};
use wavetex_geometry::{Camera, Mesh};

/// Axis-aligned cube `[-h, h]^3` around `c`, outward counter-clockwise winding.
pub fn cube(c: Point3<f64>, h: f64) -> Mesh {
    let mut p = Vec::new();
    for k in 0..8 {
        let s = |b: usize| if k & b != 0 { h } else { -h };
        p.push(c + Vector3::new(s(1), s(2), s(4)));
    }
    // faces as quads (outward): -x, +x, -y, +y, -z, +z
    let quads = [
        [0, 4, 6, 2],
        [1, 3, 7, 5],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 2, 3, 1],
        [4, 5, 7, 6],
    ];
    let mut t = Vec::new();
    for q in quads {
        t.push([q[0], q[1], q[2]]);
        t.push([q[0], q[2], q[3]]);
    }
    Mesh::from_triangles(p, t).expect("cube")
}

/// Closed UV sphere (single pole vertices), outward counter-clockwise winding.
pub fn uv_sphere(c: Point3<f64>, r: f64, segments: u32, rings: u32) -> Mesh {
    let mut p = vec![c + Vector3::new(0.0, 0.0, r)];
    for i in 1..rings {
        let th = std::f64::consts::PI * i as f64 / rings as f64;
        for j in 0..segments {
            let ph = 2.0 * std::f64::consts::PI * j as f64 / segments as f64;
            p.push(c + r * Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()));
        }
    }
    p.push(c + Vector3::new(0.0, 0.0, -r));
    let south = (p.len() - 1) as u32;
    let ring = |i: u32, j: u32| 1 + (i - 1) * segments + (j % segments);
    let mut t = Vec::new();
    for j in 0..segments {
        t.push([0, ring(1, j), ring(1, j + 1)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            let (a, b, cc, d) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j),
                ring(i + 1, j + 1),
            );
            t.push([a, cc, d]);
            t.push([a, d, b]);
        }
    }
    for j in 0..segments {
        t.push([south, ring(rings - 1, j + 1), ring(rings - 1, j)]);
    }
    Mesh::from_triangles(p, t).expect("sphere")
}

/// `../shared` relative to the workspace root, if present.
pub fn shared() -> Option<PathBuf> {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared"));
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipping: ../shared not found");
        None
    }
}

/// A view of a fixture: name, camera.
pub struct View {
    pub name: String,
    pub camera: Camera,
}

/// Reads a fixture's `capture.json` views and its mesh.
pub fn load_fixture(dir: &std::path::Path) -> (Mesh, Vec<View>) {
    let text = std::fs::read_to_string(dir.join("capture.json")).expect("capture.json");
    let json: serde_json::Value = serde_json::from_str(&text).expect("json");
    let mesh = Mesh::load(&dir.join(json["mesh"].as_str().expect("mesh"))).expect("mesh load");
    let mut views = Vec::new();
    for v in json["views"].as_array().expect("views") {
        let c = &v["camera"];
        let f = |k: &str| c[k].as_f64().expect(k);
        let mut m = [[0.0; 4]; 4];
        for (r, row) in c["world_to_camera"]
            .as_array()
            .expect("w2c")
            .iter()
            .enumerate()
        {
            for (k, x) in row.as_array().expect("row").iter().enumerate() {
                m[r][k] = x.as_f64().expect("num");
            }
        }
        let camera = Camera::new(
            f("width") as u32,
            f("height") as u32,
            f("fx"),
            f("fy"),
            f("cx"),
            f("cy"),
            m,
        )
        .expect("camera");
        views.push(View {
            name: v["name"].as_str().expect("name").to_string(),
            camera,
        });
    }
    (mesh, views)
}

/// Decodes a mask PNG as booleans (> 127), row-major.
pub fn load_mask(path: &std::path::Path) -> (u32, u32, Vec<bool>) {
    let img = image::open(path).expect("mask").to_luma8();
    let (w, h) = img.dimensions();
    (w, h, img.pixels().map(|p| p.0[0] > 127).collect())
}
