//! Simplification: about the asked number of triangles, still watertight, close to the input
//! surface both ways (a Hausdorff-type bound), on a seeded synthetic merge; bad input refused.

use std::path::Path;

use wavetex_scan::merge::{distances_to_mesh, merge, MergeParams, TriMesh};
use wavetex_scan::simplify::{simplify, SimplifyParams};
use wavetex_scan::synth::{turntable_scans, SynthParams};

fn centroids(m: &TriMesh) -> Vec<nalgebra::Point3<f64>> {
    m.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| m.positions[v as usize].coords);
            nalgebra::Point3::from((a + b + c) / 3.0)
        })
        .collect()
}

#[test]
fn simplified_merge_keeps_the_shape() {
    let params = SynthParams {
        resolution: 90,
        ..SynthParams::default()
    };
    let (scans, truth, sensor) = turntable_scans(&params);
    let fine = merge(&scans, &truth, &sensor, 0.02, &MergeParams::default()).expect("merges");
    let faces = 2000;
    let out = simplify(
        &fine,
        &SimplifyParams {
            faces,
            ..SimplifyParams::default()
        },
        Path::new("synthetic"),
    )
    .expect("simplifies");
    let n = out.mesh.triangles.len();
    assert!(
        n as f64 >= 0.9 * faces as f64 && n <= faces,
        "{n} triangles for {faces}"
    );
    // Closed and consistently oriented (meshoptimizer may pinch a few edges to four triangles,
    // which stays closed; `open_edges` counts those too).
    assert_eq!(out.mesh.boundary_edges(), 0, "no longer closed");
    let pinched = out.mesh.open_edges();
    println!("edges not used by exactly two triangles: {pinched}");
    let edges = 3 * out.mesh.triangles.len() / 2;
    assert!(pinched * 100 <= edges, "{pinched} pinched edges of {edges}");
    // Every used vertex index is in range and no triangle is degenerate.
    for t in &out.mesh.triangles {
        assert!(t.iter().all(|&v| (v as usize) < out.mesh.positions.len()));
        assert!(t[0] != t[1] && t[1] != t[2] && t[0] != t[2]);
    }
    // Input vertices to the simplified surface, and simplified triangle centres to the input.
    let to_coarse = distances_to_mesh(
        &fine.positions,
        &out.mesh.positions,
        &out.mesh.triangles,
        24,
    );
    let to_fine = distances_to_mesh(&centroids(&out.mesh), &fine.positions, &fine.triangles, 24);
    let h = to_coarse
        .iter()
        .chain(&to_fine)
        .fold(0.0f64, |a, &b| a.max(b));
    let mean = to_coarse.iter().sum::<f64>() / to_coarse.len() as f64;
    println!(
        "simplified {} -> {n} triangles, reported error {:.5}, Hausdorff-type {h:.5}, mean {mean:.5}",
        fine.triangles.len(),
        out.error
    );
    // The object is about 1.6 across, the voxel 0.02; measured at 2,000
    // triangles: largest distance 0.038 (on the bumps' crests), mean 0.003.
    assert!(h <= 0.04, "distance {h}");
    assert!(mean <= 0.004, "mean distance {mean}");
    // Deterministic.
    let again = simplify(
        &fine,
        &SimplifyParams {
            faces,
            ..SimplifyParams::default()
        },
        Path::new("synthetic"),
    )
    .expect("simplifies");
    assert_eq!(again, out);
}

#[test]
fn bad_simplify_input_is_refused() {
    let quad = TriMesh {
        positions: vec![
            nalgebra::Point3::new(0.0, 0.0, 0.0),
            nalgebra::Point3::new(1.0, 0.0, 0.0),
            nalgebra::Point3::new(0.0, 1.0, 0.0),
        ],
        triangles: vec![[0, 1, 2]],
    };
    let p = Path::new("in.obj");
    let e = simplify(
        &quad,
        &SimplifyParams {
            faces: 2,
            ..SimplifyParams::default()
        },
        p,
    )
    .expect_err("2 faces")
    .to_string();
    assert!(e.contains("in.obj") && e.contains("faces"), "{e}");
    let empty = TriMesh {
        positions: vec![],
        triangles: vec![],
    };
    let e = simplify(&empty, &SimplifyParams::default(), p)
        .expect_err("empty")
        .to_string();
    assert!(e.contains("in.obj") && e.contains("no triangles"), "{e}");
    let bad = TriMesh {
        triangles: vec![[0, 1, 7]],
        ..quad
    };
    let e = simplify(&bad, &SimplifyParams::default(), p)
        .expect_err("index out of range")
        .to_string();
    assert!(e.contains("past the 3 vertices"), "{e}");
}
