//! Property test: a planar convex quad split along a diagonal, seen from a random camera, is
//! covered exactly once inside and never twice (the shared edge leaves no hole or double hit).

use nalgebra::{Point3, Vector3};
use proptest::prelude::*;
use wavetex_geometry::{coverage_counts, Camera, Mesh, RasterParams};

fn inside_convex(poly: &[(f64, f64)], x: f64, y: f64) -> Option<bool> {
    let mut sign = 0.0;
    for k in 0..poly.len() {
        let (ax, ay) = poly[k];
        let (bx, by) = poly[(k + 1) % poly.len()];
        let e = (bx - ax) * (y - ay) - (by - ay) * (x - ax);
        let len = ((bx - ax).powi(2) + (by - ay).powi(2)).sqrt();
        if e.abs() < 1e-6 * len.max(1.0) {
            return None; // on an edge: either answer is fine
        }
        if sign == 0.0 {
            sign = e.signum();
        } else if e.signum() != sign {
            return Some(false);
        }
    }
    Some(true)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
    #[test]
    fn shared_edge_is_watertight(
        a in 0.0f64..std::f64::consts::TAU,
        r0 in 0.4f64..1.2, r1 in 0.4f64..1.2, r2 in 0.4f64..1.2, r3 in 0.4f64..1.2,
        ex in -2.0f64..2.0, ey in -2.0f64..2.0, ez in 1.5f64..4.0,
        n in 1u32..4,
    ) {
        // convex quad: four points at increasing angles in the z = 0 plane
        let ang = [a, a + 1.4, a + 3.0, a + 4.5];
        let rs = [r0, r1, r2, r3];
        let p: Vec<Point3<f64>> = (0..4)
            .map(|k| Point3::new(rs[k] * ang[k].cos(), rs[k] * ang[k].sin(), 0.0))
            .collect();
        let mesh = Mesh::from_triangles(p.clone(), vec![[0, 1, 2], [0, 2, 3]]).unwrap();
        let cam = Camera::look_at(24, 20, 18.0, Point3::new(ex, ey, ez), Point3::origin(), Vector3::y());
        let params = RasterParams { samples_per_axis: n, ..Default::default() };
        let counts = coverage_counts(&mesh, &cam, &params);
        let proj: Vec<(f64, f64)> = p.iter().map(|q| { let (u, v, _) = cam.project(q).unwrap(); (u, v) }).collect();
        // proj may be non-convex only if the camera saw the plane edge-on; skip that
        let quad_ok = (0..4).all(|k| {
            let (ax, ay) = proj[k];
            let (bx, by) = proj[(k + 1) % 4];
            let (cx, cy) = proj[(k + 2) % 4];
            ((bx - ax) * (cy - ay) - (by - ay) * (cx - ax)).abs() > 1e-3
        });
        prop_assume!(quad_ok);
        prop_assert!(counts.iter().sum::<u32>() > 10, "quad in view");
        for y in 0..20u32 {
            for x in 0..24u32 {
                for j in 0..n {
                    for i in 0..n {
                        let idx = ((y * 24 + x) * n * n + j * n + i) as usize;
                        let c = counts[idx];
                        prop_assert!(c <= 1, "double hit at ({x},{y}) sub ({i},{j})");
                        let sx = x as f64 - 0.5 + (i as f64 + 0.5) / n as f64;
                        let sy = y as f64 - 0.5 + (j as f64 + 0.5) / n as f64;
                        if let Some(ins) = inside_convex(&proj, sx, sy) {
                            prop_assert_eq!(c == 1, ins, "sample ({}, {})", sx, sy);
                        }
                    }
                }
            }
        }
    }
}
