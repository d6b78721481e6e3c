//! Diagnostic: the anisotropy of the triangle-patch atlas's maps, per triangle (the ratio of the
//! singular values of the affine map from patch texels to the surface), area-weighted.
//!
//! `cargo run --release -p wavetex --example atlas_aniso -- CAPTURE`; with `BEST=1`, each
//! triangle's least anisotropy over its three corner choices instead (the bound for one
//! triangle per half-square). It also prints the patch-size histogram.

use std::path::Path;

use wavetex_capture::Capture;
use wavetex_geometry::{Atlas, AtlasParams};

fn main() {
    let dir = std::env::args().nth(1).expect("usage: atlas_aniso CAPTURE");
    let cap = Capture::open(Path::new(&dir)).expect("capture");
    let cams = cap.cameras();
    let atlas = Atlas::build(&cap.mesh, &cams, &AtlasParams::default());
    let mut rows: Vec<(f64, f64)> = Vec::new();
    for t in 0..cap.mesh.triangles.len() {
        let slot = atlas.triangle_slot(t);
        let s = atlas.patches[slot.patch as usize].size as f64;
        let pts = cap.mesh.triangle_points(t);
        let a = pts[slot.corners[0] as usize];
        let p = pts[slot.corners[1] as usize];
        let q = pts[slot.corners[2] as usize];
        let aniso =
            |a: nalgebra::Point3<f64>, p: nalgebra::Point3<f64>, q: nalgebra::Point3<f64>| {
                let (e1, e2) = ((p - a) / s, (q - a) / s);
                // Singular values of [e1 e2] from its Gram matrix.
                let (g11, g12, g22) = (e1.dot(&e1), e1.dot(&e2), e2.dot(&e2));
                let tr = g11 + g22;
                let det = (g11 * g22 - g12 * g12).max(0.0);
                let disc = ((tr * tr / 4.0) - det).max(0.0).sqrt();
                let (l1, l2) = (tr / 2.0 + disc, (tr / 2.0 - disc).max(1e-30));
                (l1 / l2).sqrt()
            };
        let an = if std::env::var("BEST").is_ok() {
            aniso(pts[0], pts[1], pts[2])
                .min(aniso(pts[1], pts[2], pts[0]))
                .min(aniso(pts[2], pts[0], pts[1]))
        } else {
            aniso(a, p, q)
        };
        rows.push((an, cap.mesh.triangle_area(t)));
    }
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = rows.iter().map(|r| r.1).sum();
    let mut acc = 0.0;
    let mut marks = vec![0.5, 0.75, 0.9, 0.99];
    print!("{dir}: area-weighted anisotropy (sigma1/sigma2)");
    for (an, w) in &rows {
        acc += w;
        while !marks.is_empty() && acc >= marks[0] * total {
            print!("  p{:.0} {an:.2}", marks[0] * 100.0);
            marks.remove(0);
        }
    }
    println!(
        "; texels {}, joined pairs {} of {} triangles",
        atlas.texel_count,
        atlas.joined_pair_count(),
        cap.mesh.triangles.len()
    );
    println!("  patches by size {:?}", atlas.class_histogram());
}
