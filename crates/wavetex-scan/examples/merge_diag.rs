//! Where are the merged surface's far vertices? Merges `spot-scans` at the true poses and
//! classifies each vertex by its distance to `reference.obj` and to the nearest scan point:
//! `cargo run --release -p wavetex-scan --example merge_diag [DIR] [OUT.csv]`.

use std::io::Write;
use std::path::PathBuf;

use wavetex_scan::kdtree::KdTree;
use wavetex_scan::merge::{distances_to_mesh, merge, pixel_footprint, MergeParams};
use wavetex_scan::ScansFile;

fn pct(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q) as usize]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/fixtures/spot-scans"));
    let file = ScansFile::load(&dir.join("scans.json"))?;
    let scans = file.load_scans(&dir)?;
    let truth = wavetex_scan::truth::Truth::load(&dir.join("truth.json"))?;
    let spacing = pixel_footprint(&scans, &file.sensor);
    let mut params = MergeParams::default();
    if let Ok(v) = std::env::var("VOXEL") {
        params.voxel = v.parse()?;
    }
    if let Ok(v) = std::env::var("TRUNC") {
        params.truncation = v.parse()?;
    }
    let mesh = merge(&scans, &truth.poses, &file.sensor, spacing, &params)?;
    let reference = wavetex_geometry::Mesh::load(&dir.join("reference.obj"))?;
    let d = distances_to_mesh(
        &mesh.positions,
        &reference.positions,
        &reference.triangles,
        24,
    );
    let world: Vec<_> = scans
        .iter()
        .zip(&truth.poses)
        .flat_map(|(s, p)| s.points.iter().map(move |q| p * q))
        .collect();
    let tree = KdTree::new(&world);
    let near: Vec<f64> = mesh
        .positions
        .iter()
        .map(|p| tree.nearest(p, 1.0).map_or(1.0, |(_, d)| d.sqrt()))
        .collect();
    println!(
        "spacing {spacing:.5}, {} vertices, {} triangles, open edges {}",
        mesh.positions.len(),
        mesh.triangles.len(),
        mesh.open_edges()
    );
    println!(
        "all: median {:.5} p95 {:.5} max {:.5}",
        pct(&d, 0.5),
        pct(&d, 0.95),
        pct(&d, 1.0)
    );
    for lim in [1.0, 2.0, 3.0] {
        let obs: Vec<f64> = d
            .iter()
            .zip(&near)
            .filter(|(_, &n)| n < lim * spacing)
            .map(|(&x, _)| x)
            .collect();
        println!(
            "vertices within {lim} spacings of a scan point: {} ({:.1}%): median {:.5} p95 {:.5} max {:.5}",
            obs.len(),
            100.0 * obs.len() as f64 / d.len() as f64,
            pct(&obs, 0.5),
            pct(&obs, 0.95),
            pct(&obs, 1.0)
        );
    }
    // How much of the reference surface did any scan see? Points spread over its triangles by
    // area (a fixed lattice of barycentric coordinates per triangle, so no RNG).
    let mut samples = Vec::new();
    let total_area: f64 = reference
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| reference.positions[v as usize]);
            0.5 * (b - a).cross(&(c - a)).norm()
        })
        .sum();
    for t in &reference.triangles {
        let [a, b, c] = t.map(|v| reference.positions[v as usize]);
        let area = 0.5 * (b - a).cross(&(c - a)).norm();
        let k = ((area / total_area * 400_000.0).sqrt().ceil() as usize).max(1);
        for i in 0..k {
            for j in 0..k - i {
                let (u, v) = (
                    (i as f64 + 1.0 / 3.0) / k as f64,
                    (j as f64 + 1.0 / 3.0) / k as f64,
                );
                samples.push((
                    a + (b - a) * u + (c - a) * v,
                    area / (k * (k + 1) / 2) as f64,
                ));
            }
        }
    }
    for lim in [3.0, 5.0, 9.0] {
        let unseen: f64 = samples
            .iter()
            .filter(|(p, _)| tree.nearest(p, lim * 1e-3).is_none())
            .map(|(_, a)| a)
            .sum();
        println!(
            "reference area farther than {lim} mm from every scan point: {:.1}%",
            100.0 * unseen / total_area
        );
    }
    let far: Vec<usize> = (0..d.len()).filter(|&i| d[i] > 0.003).collect();
    let far_unseen = far.iter().filter(|&&i| near[i] > 2.0 * spacing).count();
    println!(
        "far (> 3 mm): {} ({:.1}%), of which {} farther than 2 spacings from any scan point",
        far.len(),
        100.0 * far.len() as f64 / d.len() as f64,
        far_unseen
    );
    // Height of the far vertices (world y up) against all vertices.
    let (ylo, yhi) = mesh
        .positions
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.y), b.max(p.y)));
    let bins = 10;
    for b in 0..bins {
        let y0 = ylo + (yhi - ylo) * b as f64 / bins as f64;
        let y1 = ylo + (yhi - ylo) * (b + 1) as f64 / bins as f64;
        let all = mesh
            .positions
            .iter()
            .filter(|p| p.y >= y0 && p.y < y1)
            .count();
        let f = far
            .iter()
            .filter(|&&i| mesh.positions[i].y >= y0 && mesh.positions[i].y < y1)
            .count();
        println!("y [{y0:+.3}, {y1:+.3}): {all} vertices, {f} far");
    }
    if let Some(out) = std::env::args().nth(2) {
        let mut w = std::io::BufWriter::new(std::fs::File::create(out)?);
        writeln!(w, "x,y,z,dref,dscan")?;
        for (i, p) in mesh.positions.iter().enumerate() {
            writeln!(w, "{},{},{},{},{}", p.x, p.y, p.z, d[i], near[i])?;
        }
    }
    Ok(())
}
