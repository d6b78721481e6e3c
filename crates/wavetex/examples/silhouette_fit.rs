//! Prototype, not in the pipeline: move a capture mesh's vertices along their normals until its
//! silhouettes match the object masks.
//! `cargo run --release -p wavetex --example silhouette_fit -- CAPTURE OUT.obj [iterations]`
//!
//! Per iteration and view, each vertex whose normal is within `GRAZE` (cosine, default 0.5) of
//! the view's grazing direction and whose outline in the mesh's silhouette lies within a pixel
//! of it is measured: along its normal's image direction, the distance from the mesh's outline
//! to the mask's (searched within `R` pixels, default 4), in world units; the mean over the views
//! (vertices unmeasured take half their neighbours' mean), smoothed once over the neighbours,
//! times `GAMMA` (default 0.7), moves the vertex. `REFINE=1` measures the outline of the mesh
//! refined once on PN curves (at its coarse vertices) instead. Prints the pixels whose centre
//! ray disagrees with the masks per iteration. docs/RESULTS.md ("Where the input-view error
//! sits") has what it gave.
use nalgebra::Point3;
use rayon::prelude::*;
use wavetex_capture::mask::{object_mask_in, silhouette};
use wavetex_capture::Capture;
use wavetex_geometry::Mesh;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let capture = Capture::open(std::path::Path::new(&args[1])).expect("capture");
    let iters: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(6);
    let radius: f64 = std::env::var("R")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4.0);
    let gamma: f64 = std::env::var("GAMMA")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.7);
    let grazing: f64 = std::env::var("GRAZE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.5);
    let mut mesh = capture.mesh.clone();
    let masks: Vec<Vec<bool>> = capture
        .views
        .iter()
        .map(|v| object_mask_in(&v.unfiltered_path, &v.camera, &mesh, None).expect("mask"))
        .collect();
    let nbrs = {
        let mut n: Vec<Vec<u32>> = vec![Vec::new(); mesh.positions.len()];
        for t in &mesh.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if !n[a as usize].contains(&b) {
                    n[a as usize].push(b);
                }
                if !n[b as usize].contains(&a) {
                    n[b as usize].push(a);
                }
            }
        }
        n
    };
    let through_refine = std::env::var("REFINE").is_ok();
    let n_coarse = mesh.positions.len();
    for it in 0..=iters {
        let shape = if through_refine {
            wavetex::refine::refined_mesh(&mesh, 1).expect("refine")
        } else {
            mesh.clone()
        };
        // Per view: the silhouette, and per vertex the offset the view asks for.
        let per_view: Vec<(u64, Vec<(u32, f64)>)> = capture
            .views
            .par_iter()
            .zip(&masks)
            .map(|(v, m)| {
                let cam = &v.camera;
                let s = silhouette(&shape, cam);
                let (w, h) = (cam.width as i64, cam.height as i64);
                let mismatch = s.iter().zip(m).filter(|(a, b)| a != b).count() as u64;
                let at = |img: &[bool], x: f64, y: f64| -> bool {
                    let (xi, yi) = (x.round() as i64, y.round() as i64);
                    xi >= 0 && yi >= 0 && xi < w && yi < h && img[(yi * w + xi) as usize]
                };
                let center = cam.center();
                let mut out = Vec::new();
                for (i, (p, n)) in shape
                    .positions
                    .iter()
                    .zip(&shape.normals)
                    .enumerate()
                    .take(n_coarse)
                {
                    let d = (p - center).normalize();
                    let nd = n.dot(&d);
                    if nd.abs() > grazing {
                        continue;
                    }
                    let Some((u, vv, _)) = cam.project(p) else {
                        continue;
                    };
                    let eps = 1e-3 * (p - center).norm();
                    let Some((u2, v2, _)) = cam.project(&(p + n * eps)) else {
                        continue;
                    };
                    let (du, dv) = (u2 - u, v2 - vv);
                    let g = (du * du + dv * dv).sqrt() / eps; // pixels per unit along n
                    if g < 1e-9 {
                        continue;
                    }
                    let (ux, uy) = (du / (g * eps), dv / (g * eps));
                    // Outward crossing (inside -> outside) nearest to 0 of each image along the ray.
                    let crossing = |img: &[bool]| -> Option<f64> {
                        let step = 0.25;
                        let mut best: Option<f64> = None;
                        let mut t = -radius;
                        let mut prev = at(img, u + ux * t, vv + uy * t);
                        while t < radius {
                            let t2 = t + step;
                            let cur = at(img, u + ux * t2, vv + uy * t2);
                            if prev && !cur {
                                let c = t + 0.5 * step;
                                if best.is_none_or(|b: f64| c.abs() < b.abs()) {
                                    best = Some(c);
                                }
                            }
                            prev = cur;
                            t = t2;
                        }
                        best
                    };
                    let (Some(ts), Some(tm)) = (crossing(&s), crossing(m)) else {
                        continue;
                    };
                    // Only where the mesh's own outline is at the vertex (within a pixel).
                    if ts.abs() > 1.0 {
                        continue;
                    }
                    out.push((i as u32, (tm - ts) / g));
                }
                (mismatch, out)
            })
            .collect();
        let mismatch: u64 = per_view.iter().map(|p| p.0).sum();
        println!("iteration {it}: {mismatch} pixels disagree with the masks");
        if it == iters {
            break;
        }
        let nv = mesh.positions.len();
        let mut sum = vec![0.0f64; nv];
        let mut cnt = vec![0u32; nv];
        for (_, o) in &per_view {
            for &(i, d) in o {
                sum[i as usize] += d;
                cnt[i as usize] += 1;
            }
        }
        let mut delta: Vec<Option<f64>> = (0..nv)
            .map(|i| (cnt[i] > 0).then(|| sum[i] / cnt[i] as f64))
            .collect();
        // Vertices no view measured take their neighbours' mean (a few rings).
        for _ in 0..3 {
            let prev = delta.clone();
            for i in 0..nv {
                if prev[i].is_none() {
                    let vals: Vec<f64> = nbrs[i].iter().filter_map(|&j| prev[j as usize]).collect();
                    if !vals.is_empty() {
                        delta[i] = Some(0.5 * vals.iter().sum::<f64>() / vals.len() as f64);
                    }
                }
            }
        }
        // One smoothing pass.
        let d0: Vec<f64> = delta.iter().map(|d| d.unwrap_or(0.0)).collect();
        let d1: Vec<f64> = (0..nv)
            .map(|i| {
                let s: f64 = nbrs[i].iter().map(|&j| d0[j as usize]).sum();
                if nbrs[i].is_empty() {
                    d0[i]
                } else {
                    0.5 * d0[i] + 0.5 * s / nbrs[i].len() as f64
                }
            })
            .collect();
        let positions: Vec<Point3<f64>> = mesh
            .positions
            .iter()
            .zip(&mesh.normals)
            .zip(&d1)
            .map(|((p, n), d)| p + n * (gamma * d))
            .collect();
        let moved: Vec<f64> = d1.iter().map(|d| (gamma * d).abs()).collect();
        let mean = moved.iter().sum::<f64>() / nv as f64;
        let max = moved.iter().cloned().fold(0.0, f64::max);
        println!(
            "  moved mean {mean:.5} max {max:.5} ({} vertices measured)",
            cnt.iter().filter(|&&c| c > 0).count()
        );
        mesh = Mesh::from_triangles(positions, mesh.triangles.clone()).expect("mesh");
    }
    wavetex::io::write_obj_atomic(std::path::Path::new(&args[2]), &mesh).expect("write");
}
