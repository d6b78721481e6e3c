//! Development diagnostic: where a model's view error sits.
//! `cargo run --release -p wavetex --example error_split -- CAPTURE_DIR MODEL.wtex`
//!
//! Renders every input view over black (as `surface_diag` scores: 8-bit sRGB over the object
//! masks) and splits the squared error by pixel class: mask pixels the rendering does not cover
//! at all, the one-pixel ring inside the mask's edge (covered; split again into fully and
//! partly covered pixels), other partly covered pixels, and the interior.
//! Environment: `HELDOUT=PREFIX` (the held-out views whose names start with it, e.g. `novel`,
//! instead of the input views), `SPP=N` (sub-samples per pixel axis of the rendering; default 4),
//! `BLUR=SIGMA` (the rendering's coverage blurred by a Gaussian of `SIGMA` pixels, its colour
//! kept: a wider pixel filter than the box at the silhouette). docs/RESULTS.md, "Where the
//! input-view error sits".
use wavetex::eval::{capture_targets, heldout_targets};
use wavetex::io::linear_to_srgb8;
use wavetex::{Model, RenderOptions};
use wavetex_capture::Capture;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let capture = Capture::open(std::path::Path::new(&args[1])).expect("capture");
    let model = Model::open(std::path::Path::new(&args[2])).expect("model");
    let targets = match std::env::var("HELDOUT") {
        Ok(prefix) => heldout_targets(
            &std::path::Path::new(&args[1]).join("heldout.json"),
            &capture,
        )
        .expect("held-out targets")
        .into_iter()
        .filter(|t| t.name.starts_with(&prefix))
        .collect(),
        Err(_) => capture_targets(&capture).expect("targets"),
    };
    let names = ["uncovered", "edge ring", "partial", "interior"];
    let mut se = [0.0f64; 4];
    let mut n = [0usize; 4];
    // Ring pixels: [full coverage, partial] x (squared error, signed error, count, alpha sum).
    let mut ring_stats = [[0.0f64; 4]; 2];
    for t in &targets {
        let opts = RenderOptions {
            samples_per_axis: std::env::var("SPP")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(4),
            ..RenderOptions::default()
        };
        let mut r = model.render(&t.camera, &t.light, t.turntable_deg, &opts);
        let (w, h) = (t.camera.width as usize, t.camera.height as usize);
        if let Some(sigma) = std::env::var("BLUR")
            .ok()
            .and_then(|s| s.parse::<f32>().ok())
        {
            blur_coverage(&mut r.rgb, &mut r.alpha, w, h, sigma);
        }
        for y in 0..h {
            for x in 0..w {
                let p = y * w + x;
                if !t.mask[p] {
                    continue;
                }
                let ring = [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
                    .iter()
                    .any(|&(dx, dy)| {
                        let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                        xx < 0
                            || yy < 0
                            || xx >= w as i64
                            || yy >= h as i64
                            || !t.mask[yy as usize * w + xx as usize]
                    });
                let a = r.alpha[p];
                let class = if a <= 0.0 {
                    0
                } else if ring {
                    1
                } else if a < 0.999 {
                    2
                } else {
                    3
                };
                for c in 0..3 {
                    let v = f64::from(linear_to_srgb8(r.rgb[p][c]));
                    let u = f64::from(linear_to_srgb8(t.image.data[p][c]));
                    se[class] += (v - u) * (v - u);
                    if class == 1 {
                        let k = usize::from(a < 0.999);
                        ring_stats[k][0] += (v - u) * (v - u);
                        ring_stats[k][1] += v - u;
                        ring_stats[k][2] += 1.0;
                        ring_stats[k][3] += f64::from(a);
                    }
                }
                n[class] += 1;
            }
        }
    }
    for (k, s) in ring_stats.iter().enumerate() {
        println!(
            "ring {}: {} px, mean alpha {:.3}, mean signed error {:+.2}, own RMSE {:.2}",
            ["full coverage", "partial coverage"][k],
            s[2] / 3.0,
            s[3] / s[2].max(1.0),
            s[1] / s[2].max(1.0),
            (s[0] / s[2].max(1.0)).sqrt()
        );
    }
    let tot: f64 = se.iter().sum();
    let np: usize = n.iter().sum();
    println!(
        "total RMSE {:.3} over {} pixels",
        (tot / (3 * np) as f64).sqrt(),
        np
    );
    for k in 0..4 {
        println!(
            "{:>10}: {:>7} px ({:5.2}%), {:5.1}% of the squared error, own RMSE {:6.2}, RMSE without it {:.3}",
            names[k],
            n[k],
            100.0 * n[k] as f64 / np as f64,
            100.0 * se[k] / tot,
            (se[k] / (3 * n[k].max(1)) as f64).sqrt(),
            ((tot - se[k]) / (3 * (np - n[k])) as f64).sqrt()
        );
    }
}

/// The coverage blurred by a Gaussian of `sigma` pixels, the colour kept: `rgb / alpha` times the
/// blurred coverage (uncovered pixels take their covered neighbours' mean colour).
fn blur_coverage(rgb: &mut [[f32; 3]], alpha: &mut [f32], w: usize, h: usize, sigma: f32) {
    let rad = (3.0 * sigma).ceil() as i64;
    let k: Vec<f32> = (-rad..=rad)
        .map(|d| (-(d * d) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let ks: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| v / ks).collect();
    // One pass along x (`dx` 1) or y: every pixel the kernel's mean of its clamped neighbours.
    let pass = |src: &[f32], dx: i64| -> Vec<f32> {
        let mut out = vec![0.0f32; w * h];
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let mut acc = 0.0;
                for (i, kv) in k.iter().enumerate() {
                    let d = i as i64 - rad;
                    let xx = (x + d * dx).clamp(0, w as i64 - 1);
                    let yy = (y + d * (1 - dx)).clamp(0, h as i64 - 1);
                    acc += kv * src[(yy * w as i64 + xx) as usize];
                }
                out[(y * w as i64 + x) as usize] = acc;
            }
        }
        out
    };
    let blur = |src: &[f32]| pass(&pass(src, 1), 0);
    let ab = blur(alpha);
    // Colour per pixel: rgb / alpha, filled outward from covered pixels by blurred means.
    let mut col = vec![[0.0f32; 3]; w * h];
    let mut planes: Vec<Vec<f32>> = (0..3).map(|c| rgb.iter().map(|p| p[c]).collect()).collect();
    for plane in planes.iter_mut() {
        *plane = blur(plane);
    }
    for p in 0..w * h {
        for c in 0..3 {
            col[p][c] = if alpha[p] > 0.05 {
                rgb[p][c] / alpha[p]
            } else if ab[p] > 1e-6 {
                planes[c][p] / ab[p]
            } else {
                0.0
            };
        }
    }
    for p in 0..w * h {
        for c in 0..3 {
            rgb[p][c] = col[p][c] * ab[p];
        }
        alpha[p] = ab[p];
    }
}
