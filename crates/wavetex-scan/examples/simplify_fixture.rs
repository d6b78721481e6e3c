//! Simplifies a merged mesh and measures it against the input and `reference.obj`:
//! `cargo run --release -p wavetex-scan --example simplify_fixture -- MERGED.ply FIXTURE_DIR [FACES]`
//! (the merged mesh from `OUT=merged.ply merge_fixture`, in the truth frame).

use std::path::Path;

use wavetex_scan::merge::{distances_to_mesh, TriMesh};
use wavetex_scan::simplify::{simplify, SimplifyParams};

fn pct(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q) as usize]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(input), Some(dir)) = (args.get(1), args.get(2)) else {
        return Err("usage: simplify_fixture MERGED.ply FIXTURE_DIR [FACES]".into());
    };
    let faces: usize = args.get(3).map(|f| f.parse()).transpose()?.unwrap_or(5000);
    let m = wavetex_geometry::Mesh::load(Path::new(input))?;
    let fine = TriMesh {
        positions: m.positions.clone(),
        triangles: m.triangles.clone(),
    };
    let t0 = std::time::Instant::now();
    let out = simplify(
        &fine,
        &SimplifyParams {
            faces,
            ..SimplifyParams::default()
        },
        Path::new(input),
    )?;
    let secs = t0.elapsed().as_secs_f64();
    let c = &out.mesh;
    println!(
        "{} -> {} triangles in {secs:.2} s, boundary edges {}, edges not used twice {}, error {:.5}",
        fine.triangles.len(),
        c.triangles.len(),
        c.boundary_edges(),
        c.open_edges(),
        out.error
    );
    let to_coarse = distances_to_mesh(&fine.positions, &c.positions, &c.triangles, 24);
    println!(
        "input vertices -> simplified: median {:.5} p95 {:.5} max {:.5}",
        pct(&to_coarse, 0.5),
        pct(&to_coarse, 0.95),
        pct(&to_coarse, 1.0)
    );
    let reference = wavetex_geometry::Mesh::load(&Path::new(dir).join("reference.obj"))?;
    let back = distances_to_mesh(&reference.positions, &c.positions, &c.triangles, 24);
    println!(
        "reference vertices -> simplified: median {:.5} p95 {:.5} max {:.5}",
        pct(&back, 0.5),
        pct(&back, 0.95),
        pct(&back, 1.0)
    );
    if let Some(o) = std::env::var_os("OUT") {
        wavetex_scan::io::write_ply_mesh(Path::new(&o), &c.positions, &c.triangles)?;
    }
    Ok(())
}
