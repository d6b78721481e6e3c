//! What per-texel normals buy, before they are wired into the file.
//!
//! `cargo run --release -p wavetex --example normals_diag -- CAPTURE_DIR [CAPTURE_DIR ...]`
//!
//! Per capture: unwrap (the public `wavetex_capture::unwrap::unwrap`, the build's atlas
//! settings), cast-shadow masks per view as `build` computes them, then `K_d` fitted three
//! ways — with the mesh normals (`wavetex_reflectance::fit`), jointly with estimated normals
//! (`estimate_normals`), and `fit` again given the estimated normals — and the diffuse model's
//! RMSE in texel space over the observed texel-views (weighted by the unwrap's weights), in
//! linear radiance and in 8-bit sRGB codes. "in-sample" fits and scores all views; "held-out"
//! fits the even views and scores the odd ones (the model must predict views it did not see).
//! Also: the angle between estimated and mesh normals, the fraction refined and the times.
//! With a `wavetex synth --mesh-faces` capture, the estimated normals are also compared with the
//! fine normals of `truth.json` interpolated per texel over the coarse triangles (a smooth proxy:
//! the fine surface between the kept vertices is not in the truth file).

use std::path::Path;
use std::time::Instant;

use nalgebra::Vector3;
use rayon::prelude::*;
use wavetex::model::lit_mask;
use wavetex::BuildParams;
use wavetex_capture::unwrap::{unwrap, UnwrapParams, Unwrapped};
use wavetex_capture::Capture;
use wavetex_geometry::{Atlas, AtlasParams};
use wavetex_reflectance::{
    estimate_normals, fit, lambert, FitInput, FitParams, NormalInput, NormalParams,
    ShadingGeometry, TexelGraph, ViewCondition,
};

/// Diffuse RMSE `[linear, 8-bit sRGB]` over texel-views of `views` with weight > 0.
#[allow(clippy::too_many_arguments)]
fn diffuse_rmse(
    atlas: &Atlas,
    normals: &[Vector3<f64>],
    kd: &[[f32; 3]],
    conds: &[ViewCondition],
    observed: &[[f32; 3]],
    weight: &[f32],
    lit: &[bool],
    views: &[usize],
) -> [f64; 2] {
    let nt = atlas.texel_count;
    let pos = atlas.texel_positions();
    let srgb8 = |x: f64| 255.0 * wavetex::io::srgb_encode(x.clamp(0.0, 1.0));
    let sums: Vec<[f64; 3]> = views
        .par_iter()
        .map(|&v| {
            let mut acc = [0.0f64; 3];
            for t in 0..nt {
                let i = v * nt + t;
                let w = weight[i] as f64;
                if w.is_nan() || w <= 0.0 {
                    continue;
                }
                let pred = match ShadingGeometry::at(
                    &pos[t],
                    &normals[t],
                    &conds[v].camera_center,
                    &conds[v].light,
                ) {
                    Some((g, e)) if lit[i] => lambert(kd[t].map(f64::from), e, g.cos_i),
                    _ => [0.0; 3],
                };
                for c in 0..3 {
                    let o = observed[i][c] as f64;
                    let d = pred[c] - o;
                    let d8 = srgb8(pred[c]) - srgb8(o);
                    acc[0] += w * d * d;
                    acc[1] += w * d8 * d8;
                }
                acc[2] += 3.0 * w;
            }
            acc
        })
        .collect();
    let s = sums
        .iter()
        .fold([0.0; 3], |a, b| [a[0] + b[0], a[1] + b[1], a[2] + b[2]]);
    [(s[0] / s[2]).sqrt(), (s[1] / s[2]).sqrt()]
}

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.normalize()
        .dot(&b.normalize())
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

fn pct(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

/// Per-texel normal of the rendered surface from `truth.json`'s `fine_normal_vertices`,
/// interpolated with the texel's barycentrics on the capture mesh.
fn truth_normals(dir: &Path, cap: &Capture, atlas: &Atlas) -> Option<Vec<Vector3<f64>>> {
    let text = std::fs::read_to_string(dir.join("truth.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let fine: Vec<Vector3<f64>> = v
        .get("fine_normal_vertices")?
        .as_array()?
        .iter()
        .map(|n| {
            let a = n.as_array()?;
            Some(Vector3::new(a[0].as_f64()?, a[1].as_f64()?, a[2].as_f64()?))
        })
        .collect::<Option<_>>()?;
    if fine.len() != cap.mesh.positions.len() {
        return None;
    }
    // Each texel lies on a triangle of the capture mesh: find it as the closest triangle
    // (brute force) and interpolate the fine vertex normals with its barycentrics.
    let pos = atlas.texel_positions();
    let mesh = &cap.mesh;
    let out: Vec<Vector3<f64>> = pos
        .par_iter()
        .map(|p| {
            let mut best = (f64::INFINITY, Vector3::zeros());
            for (ti, tri) in mesh.triangles.iter().enumerate() {
                let [a, b, c] = mesh.triangle_points(ti);
                let (u, w, d2) = closest_bary(p, &a, &b, &c);
                if d2 < best.0 {
                    let n = fine[tri[0] as usize] * (1.0 - u - w)
                        + fine[tri[1] as usize] * u
                        + fine[tri[2] as usize] * w;
                    best = (d2, n);
                }
            }
            best.1
        })
        .collect();
    Some(out)
}

/// Barycentrics `(u, w)` of the closest point of triangle `abc` to `p` (clamped to the
/// triangle) and the squared distance.
fn closest_bary(
    p: &nalgebra::Point3<f64>,
    a: &nalgebra::Point3<f64>,
    b: &nalgebra::Point3<f64>,
    c: &nalgebra::Point3<f64>,
) -> (f64, f64, f64) {
    let (e1, e2, d) = (b - a, c - a, p - a);
    let (d11, d12, d22) = (e1.dot(&e1), e1.dot(&e2), e2.dot(&e2));
    let (d1p, d2p) = (e1.dot(&d), e2.dot(&d));
    let det = d11 * d22 - d12 * d12;
    if det.abs() < 1e-300 {
        return (0.0, 0.0, d.norm_squared());
    }
    let mut u = (d22 * d1p - d12 * d2p) / det;
    let mut w = (d11 * d2p - d12 * d1p) / det;
    u = u.clamp(0.0, 1.0);
    w = w.clamp(0.0, 1.0);
    if u + w > 1.0 {
        let s = u + w;
        u /= s;
        w /= s;
    }
    let q = a + e1 * u + e2 * w;
    (u, w, (p - q).norm_squared())
}

fn run(dir: &Path) {
    let t0 = Instant::now();
    let cap = Capture::open(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let bp = BuildParams::default();
    let up = UnwrapParams {
        atlas: AtlasParams {
            patch_size: bp.patch_size,
            texels_per_pixel: bp.texels_per_pixel,
            ..AtlasParams::default()
        },
        solve: bp.unwrap_solve,
        ..UnwrapParams::default()
    };
    let u: Unwrapped = unwrap(&cap, &up).expect("unwrap");
    let t_unwrap = t0.elapsed().as_secs_f64();
    let atlas = &u.atlas;
    let nt = atlas.texel_count;
    let nv = cap.views.len();
    let diffuse: Vec<[f32; 3]> = (0..nv * nt)
        .map(|i| u.diffuse.get(i / nt, i % nt))
        .collect();
    let specular: Vec<[f32; 3]> = (0..nv * nt)
        .map(|i| u.specular.get(i / nt, i % nt))
        .collect();
    let weight: Vec<f32> = (0..nv * nt).map(|i| u.weight_at(i / nt, i % nt)).collect();
    let conds: Vec<ViewCondition> = cap
        .views
        .iter()
        .map(|v| ViewCondition {
            camera_center: v.camera.center(),
            light: v.light,
        })
        .collect();
    let lit: Vec<bool> = cap
        .views
        .par_iter()
        .map(|v| lit_mask(&cap.mesh, atlas, &v.light, bp.shadow_resolution))
        .collect::<Vec<_>>()
        .concat();
    let graph = atlas.texel_graph();
    let tg = TexelGraph {
        offsets: &graph.offsets,
        neighbors: &graph.neighbors,
    };
    let mesh_n = atlas.texel_normals();
    let truth = truth_normals(dir, &cap, atlas);
    println!(
        "== {} ({nv} views, {nt} texels, {} triangles; unwrap {t_unwrap:.2} s)",
        dir.display(),
        cap.mesh.triangles.len()
    );
    let all: Vec<usize> = (0..nv).collect();
    let even: Vec<usize> = (0..nv).step_by(2).collect();
    let odd: Vec<usize> = (1..nv).step_by(2).collect();
    for (label, fit_views, score_views) in [
        ("in-sample", &all, &all),
        ("held-out (fit even, score odd)", &even, &odd),
    ] {
        // Zero weight outside the fitted views.
        let mut w_fit = weight.clone();
        for v in 0..nv {
            if !fit_views.contains(&v) {
                w_fit[v * nt..(v + 1) * nt]
                    .iter_mut()
                    .for_each(|w| *w = 0.0);
            }
        }
        let input = FitInput {
            positions: atlas.texel_positions(),
            normals: mesh_n,
            views: &conds,
            diffuse: &diffuse,
            specular: &specular,
            weight: &w_fit,
            lit: &lit,
            graph: tg,
        };
        let t = Instant::now();
        let (p_mesh, _) = fit(&input, &FitParams::default()).expect("fit");
        let t_fit = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (est, rep) = estimate_normals(
            &NormalInput::from_fit_input(&input),
            &NormalParams::default(),
        )
        .expect("normals");
        let t_norm = t.elapsed().as_secs_f64();
        let (p_refit, _) = fit(
            &FitInput {
                normals: &est.normals,
                ..input
            },
            &FitParams::default(),
        )
        .expect("fit");
        let score = |n: &[Vector3<f64>], kd: &[[f32; 3]]| {
            diffuse_rmse(atlas, n, kd, &conds, &diffuse, &weight, &lit, score_views)
        };
        let r_mesh = score(mesh_n, &p_mesh.kd);
        let r_est = score(&est.normals, &est.kd);
        let r_refit = score(&est.normals, &p_refit.kd);
        println!("-- {label}");
        println!(
            "   diffuse RMSE linear / 8-bit sRGB: mesh normals {:.5} / {:.3} | estimated (joint K_d) {:.5} / {:.3} | fit() given estimated {:.5} / {:.3}",
            r_mesh[0], r_mesh[1], r_est[0], r_est[1], r_refit[0], r_refit[1]
        );
        println!(
            "   normals: refined {:.1}% fallback {:.1}% (ill-conditioned {}, too few {}, rejected {}) unobserved {}; angle to mesh median {:.2} p90 {:.2} deg; rounds {} stop {:?}",
            100.0 * rep.fraction_refined,
            100.0 * rep.fraction_fallback,
            rep.ill_conditioned,
            rep.too_few,
            rep.rejected,
            rep.unobserved,
            rep.deviation_median_deg,
            rep.deviation_p90_deg,
            rep.rounds,
            rep.stop
        );
        println!("   time: fit {t_fit:.2} s, estimate_normals {t_norm:.2} s");
        if let Some(tn) = &truth {
            let refined: Vec<usize> = (0..nt)
                .filter(|&t| est.status[t] == wavetex_reflectance::NormalStatus::Refined)
                .collect();
            let e_est: Vec<f64> = refined
                .iter()
                .map(|&t| angle_deg(&est.normals[t], &tn[t]))
                .collect();
            let e_mesh: Vec<f64> = refined
                .iter()
                .map(|&t| angle_deg(&mesh_n[t], &tn[t]))
                .collect();
            println!(
                "   vs fine vertex normals interpolated over the coarse triangles (smooth: misses the bumps between kept vertices; refined texels): estimated median {:.2} p90 {:.2} deg | mesh median {:.2} p90 {:.2} deg",
                pct(e_est.clone(), 0.5),
                pct(e_est, 0.9),
                pct(e_mesh.clone(), 0.5),
                pct(e_mesh, 0.9)
            );
        }
    }
}

fn main() {
    let dirs: Vec<String> = std::env::args().skip(1).collect();
    if dirs.is_empty() {
        eprintln!("usage: normals_diag CAPTURE_DIR [CAPTURE_DIR ...]");
        std::process::exit(2);
    }
    for d in dirs {
        run(Path::new(&d));
    }
}
