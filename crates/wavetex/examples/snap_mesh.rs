//! Diagnostic: how far a coarse mesh lies from a finer one, and the coarse mesh's topology
//! subdivided and snapped onto the finer surface (an upper bound for refining a coarse mesh's
//! positions from the photographs).
//!
//! `cargo run --release -p wavetex --example snap_mesh -- COARSE.obj FINE.obj LEVELS OUT.obj`

use std::collections::HashMap;
use std::path::Path;

use nalgebra::Point3;
use wavetex_geometry::{ClosestPoint, Mesh};

fn subdivide(mesh: &Mesh) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    let mut pos = mesh.positions.clone();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
    let mut tris = Vec::with_capacity(mesh.triangles.len() * 4);
    let mut edge = |a: u32, b: u32, pos: &mut Vec<Point3<f64>>| -> u32 {
        let key = (a.min(b), a.max(b));
        *mid.entry(key).or_insert_with(|| {
            let p = nalgebra::center(&pos[a as usize], &pos[b as usize]);
            pos.push(p);
            (pos.len() - 1) as u32
        })
    };
    for &[a, b, c] in &mesh.triangles {
        let ab = edge(a, b, &mut pos);
        let bc = edge(b, c, &mut pos);
        let ca = edge(c, a, &mut pos);
        tris.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    (pos, tris)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 5 {
        eprintln!("usage: snap_mesh COARSE.obj FINE.obj LEVELS OUT.obj");
        std::process::exit(2);
    }
    let coarse = Mesh::load(Path::new(&args[1])).expect("coarse mesh");
    let fine = Mesh::load(Path::new(&args[2])).expect("fine mesh");
    let levels: usize = args[3].parse().expect("levels");
    let cp = ClosestPoint::new(&fine);
    let (_, r) = fine.bounding_sphere();
    // Distances of the coarse surface (triangle centroids and vertices) to the fine one.
    let mut d: Vec<f64> = coarse
        .positions
        .iter()
        .chain(
            (0..coarse.triangles.len())
                .map(|t| {
                    let [a, b, c] = coarse.triangle_points(t);
                    Point3::from((a.coords + b.coords + c.coords) / 3.0)
                })
                .collect::<Vec<_>>()
                .iter(),
        )
        .map(|p| cp.query(p).map_or(f64::NAN, |h| h.distance))
        .collect();
    d.sort_by(|a, b| a.total_cmp(b));
    let q = |f: f64| d[((d.len() - 1) as f64 * f) as usize];
    println!(
        "coarse -> fine distance, in bounding radii: median {:.5}, p90 {:.5}, max {:.5} (radius {r:.4})",
        q(0.5) / r,
        q(0.9) / r,
        q(1.0) / r
    );
    let mut m = coarse.clone();
    for _ in 0..levels {
        let (p, t) = subdivide(&m);
        m = Mesh::from_triangles(p, t).expect("subdivided mesh");
    }
    let snapped: Vec<Point3<f64>> = m
        .positions
        .iter()
        .map(|p| cp.query(p).map_or(*p, |h| h.point))
        .collect();
    let out = Mesh::from_triangles(snapped, m.triangles.clone()).expect("snapped mesh");
    println!("{} triangles written", out.triangles.len());
    for (name, mesh) in [("coarse", &coarse), ("snapped", &out)] {
        let mut ang: Vec<f64> = Vec::new();
        for t in 0..mesh.triangles.len() {
            for b in [
                [1.0 / 3.0; 3],
                [0.6, 0.2, 0.2],
                [0.2, 0.6, 0.2],
                [0.2, 0.2, 0.6],
            ] {
                let p = mesh.point_at(t, b);
                let n = mesh.normal_at(t, b);
                if let Some(h) = cp.query(&p) {
                    let nf = fine.normal_at(h.triangle, h.bary);
                    ang.push(n.dot(&nf).clamp(-1.0, 1.0).acos().to_degrees());
                }
            }
        }
        ang.sort_by(|a, b| a.total_cmp(b));
        let q = |f: f64| ang[((ang.len() - 1) as f64 * f) as usize];
        println!(
            "{name}: shading-normal angle to the fine mesh's, degrees: median {:.2}, p90 {:.2}, p99 {:.2}",
            q(0.5),
            q(0.9),
            q(0.99)
        );
    }
    wavetex::io::write_obj_atomic(Path::new(&args[4]), &out).expect("write");
}
