//! Diagnostic: the time of one shadow map on one core, for a mesh and a point light.
//!
//! `cargo run --release -p wavetex-geometry --example shadow_time -- MESH.obj X Y Z [RES] [CULL]`
use std::time::Instant;

use nalgebra::Point3;
use wavetex_geometry::{Light, Mesh, ShadowMap, ShadowParams};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let mesh = Mesh::load(std::path::Path::new(&a[1])).expect("mesh");
    let p = |i: usize| a[i].parse::<f64>().expect("number");
    let light = Light::Point {
        position: Point3::new(p(2), p(3), p(4)),
        intensity: [1.0; 3],
    };
    let res: u32 = a.get(5).map_or(1024, |s| s.parse().expect("res"));
    let cull = a.get(6).is_some_and(|s| s == "1");
    let params = ShadowParams {
        resolution: res,
        cull_back_faces: cull,
        ..ShadowParams::default()
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    one.install(|| {
        let reps: usize = std::env::var("REPS").map_or(200, |s| s.parse().expect("REPS"));
        let mut times: Vec<f64> = (0..reps)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(ShadowMap::build(&mesh, &light, &params).resolution());
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        times.sort_by(f64::total_cmp);
        println!(
            "{} triangles, map {res}, cull {cull}: {:.3} ms per map (min), {:.3} ms (median)",
            mesh.triangles.len(),
            times[0],
            times[reps / 2],
        );
    });
}
