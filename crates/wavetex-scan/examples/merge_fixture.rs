//! Aligns and merges the shared `spot-scans` fixture and measures the surface against
//! `reference.obj`: `cargo run --release -p wavetex-scan --example merge_fixture [DIR] [VOXEL]`
//! (`OUT=mesh.ply` also writes the merged mesh, in the truth frame).

use std::path::{Path, PathBuf};
use std::time::Instant;

use wavetex_scan::merge::{distances_to_mesh, merge, MergeParams};
use wavetex_scan::{align, AlignParams, ScansFile};

fn pct(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q) as usize]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/fixtures/spot-scans"));
    let voxel: f64 = std::env::args()
        .nth(2)
        .map(|v| v.parse())
        .transpose()?
        .unwrap_or(0.0);
    let file = ScansFile::load(&dir.join("scans.json"))?;
    let scans = file.load_scans(&dir)?;
    let result = align(&scans, &AlignParams::default())?;
    // Measured in the reference's frame: the aligned set moved by its best fit to the truth poses
    // (the absolute frame is not observable from the scans; see align's docs).
    let truth = wavetex_scan::truth::Truth::load(&dir.join("truth.json"))?;
    let aligned: Vec<_> = result.scans.iter().map(|s| s.pose).collect();
    let g = wavetex_scan::align::best_fit_gauge(&aligned, &truth.poses);
    let poses: Vec<_> = if std::env::var_os("TRUTH_POSES").is_some() {
        truth.poses.clone()
    } else {
        aligned.iter().map(|p| g * p).collect()
    };
    let t0 = Instant::now();
    let mut params = MergeParams {
        voxel,
        ..MergeParams::default()
    };
    if let Some(t) = std::env::args().nth(3) {
        params.truncation = t.parse()?;
    }

    let mesh = merge(&scans, &poses, &file.sensor, result.spacing, &params)?;
    let secs = t0.elapsed().as_secs_f64();
    if let Some(out) = std::env::var_os("OUT") {
        wavetex_scan::io::write_ply_mesh(Path::new(&out), &mesh.positions, &mesh.triangles)?;
    }
    let reference = wavetex_geometry::Mesh::load(&dir.join("reference.obj"))?;
    let d = distances_to_mesh(
        &mesh.positions,
        &reference.positions,
        &reference.triangles,
        24,
    );
    let back = distances_to_mesh(&reference.positions, &mesh.positions, &mesh.triangles, 24);
    println!(
        "merge: {} vertices, {} triangles, open edges {}, {secs:.2} s",
        mesh.positions.len(),
        mesh.triangles.len(),
        mesh.open_edges()
    );
    println!(
        "merged -> reference: median {:.5} p95 {:.5} max {:.5}",
        pct(&d, 0.5),
        pct(&d, 0.95),
        pct(&d, 1.0)
    );
    println!(
        "reference -> merged: median {:.5} p95 {:.5} max {:.5}",
        pct(&back, 0.5),
        pct(&back, 0.95),
        pct(&back, 1.0)
    );
    Ok(())
}
