//! Corner accuracy on the shared `spot-scans` boards: detected corners against the truth
//! projections (truth intrinsics and board poses from `truth.json`), per image and by radius:
//! `cargo run --release -p wavetex-scan --example calib_diag [FIXTURE_DIR]`.

use std::path::PathBuf;

use nalgebra::{Matrix4, Vector3, Vector4};
use wavetex_scan::calibrate::{detect_board, CalibParams, CalibSet, Gray, Intrinsics};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/fixtures/spot-scans"));
    let set = CalibSet::load(&dir.join("calib.json"))?;
    let truth: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("truth.json"))?)?;
    let c = &truth["calibration"];
    let f = |k: &str| c[k].as_f64().unwrap_or(0.0);
    let cam = Intrinsics {
        width: f("width") as u32,
        height: f("height") as u32,
        fx: f("fx"),
        fy: f("fy"),
        cx: f("cx"),
        cy: f("cy"),
        k1: f("k1"),
        k2: f("k2"),
        p1: 0.0,
        p2: 0.0,
    };
    let [cols, rows] = set.checkerboard.inner_corners;
    let sq = set.checkerboard.square_m;
    let params = CalibParams::default();
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    let mut radial = [(0.0f64, 0usize); 6];
    for (k, file) in set.images.iter().enumerate() {
        let m = &c["boards"][k]["board_to_camera"];
        let mut t = Matrix4::zeros();
        for i in 0..4 {
            for j in 0..4 {
                t[(i, j)] = m[i][j].as_f64().unwrap_or(0.0);
            }
        }
        let img = image::open(dir.join(file))?;
        let g = Gray::from_image(&img);
        let Ok(det) = detect_board(&g, &set.checkerboard, &params) else {
            println!("{file}: not found");
            continue;
        };
        // Truth projections of both frame conventions; keep the one that matches.
        let mut best = (f64::MAX, Vec::new(), "");
        for (name, ox, oy) in [
            ("corner", 0.0, 0.0),
            ("centre", (cols - 1) as f64 / 2.0, (rows - 1) as f64 / 2.0),
        ] {
            let proj: Vec<(f64, f64)> = (0..rows)
                .flat_map(|j| (0..cols).map(move |i| (i, j)))
                .map(|(i, j)| {
                    let p = t * Vector4::new((i as f64 - ox) * sq, (j as f64 - oy) * sq, 0.0, 1.0);
                    cam.project(&Vector3::new(p.x, p.y, p.z))
                })
                .collect();
            let res: Vec<(f64, f64)> = det
                .pixels
                .iter()
                .map(|q| {
                    let (u, v) = proj
                        .iter()
                        .min_by(|a, b| {
                            let da = (a.0 - q.x).powi(2) + (a.1 - q.y).powi(2);
                            let db = (b.0 - q.x).powi(2) + (b.1 - q.y).powi(2);
                            da.total_cmp(&db)
                        })
                        .copied()
                        .unwrap_or((0.0, 0.0));
                    (q.x - u, q.y - v)
                })
                .collect();
            let rms =
                (res.iter().map(|r| r.0 * r.0 + r.1 * r.1).sum::<f64>() / res.len() as f64).sqrt();
            if rms < best.0 {
                best = (rms, res, name);
            }
        }
        let (rms, res, name) = best;
        let mx = res.iter().map(|r| r.0).sum::<f64>() / res.len() as f64;
        let my = res.iter().map(|r| r.1).sum::<f64>() / res.len() as f64;
        println!(
            "{file}: {} corners ({name} frame), rms {rms:.4} px, mean ({mx:+.4}, {my:+.4})",
            res.len()
        );
        for (q, r) in det.pixels.iter().zip(&res) {
            sx += r.0;
            sy += r.1;
            n += 1;
            let (dx, dy) = (q.x - cam.cx, q.y - cam.cy);
            let rad = (dx * dx + dy * dy).sqrt();
            let radial_err = (r.0 * dx + r.1 * dy) / rad.max(1e-9);
            let b = ((rad / 40.0) as usize).min(5);
            radial[b].0 += radial_err;
            radial[b].1 += 1;
        }
    }
    println!(
        "all: mean ({:+.4}, {:+.4}) px over {n} corners",
        sx / n as f64,
        sy / n as f64
    );
    for (b, (s, k)) in radial.iter().enumerate() {
        println!(
            "radius {}-{} px: mean radial error {:+.4} px ({k})",
            b * 40,
            b * 40 + 40,
            s / (*k).max(1) as f64
        );
    }
    Ok(())
}
