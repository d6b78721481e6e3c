//! Calibration on a synthetic board set (checks the detector against an exact forward model):
//! `cargo run --release -p wavetex-scan --example calib_synth`.

use wavetex_scan::calibrate::{calibrate, CalibParams, CalibSet, Checkerboard, Intrinsics};
use wavetex_scan::synth::{board_image, board_poses};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = tempfile::tempdir()?;
    let cam = Intrinsics {
        width: 320,
        height: 240,
        fx: 439.6,
        fy: 439.6,
        cx: 159.5,
        cy: 119.5,
        k1: -0.08,
        k2: 0.01,
        p1: 0.0,
        p2: 0.0,
    };
    let board = Checkerboard {
        inner_corners: [9, 6],
        square_m: 0.035,
    };
    let spread: f64 = std::env::var("SPREAD")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.15);
    let mut images = Vec::new();
    for (k, pose) in board_poses(20, &board, spread, 3).iter().enumerate() {
        let name = format!("b{k:02}.png");
        board_image(&cam, pose, &board, 4, 0.005, k as u64).save(dir.path().join(&name))?;
        images.push(name);
    }
    let set = CalibSet {
        checkerboard: board,
        images,
    };
    std::fs::write(dir.path().join("calib.json"), serde_json::to_vec(&set)?)?;
    // Optional: symmetric_half undistorted_rounds; environment: SUBPIX_SIGMA (the gradient
    // refinement's blur).
    let mut params = CalibParams::default();
    let a: Vec<String> = std::env::args().skip(1).collect();
    if a.len() >= 2 {
        params.symmetric_half = a[0].parse()?;
        params.undistorted_rounds = a[1].parse()?;
    }
    if let Ok(v) = std::env::var("SUBPIX_SIGMA") {
        params.subpix_sigma = v.parse()?;
    }
    let cal = calibrate(&dir.path().join("calib.json"), &params)?;
    for w in &cal.warnings {
        println!("warning: {w}");
    }
    let c = &cal.camera;
    println!(
        "fx {:+.4}% cx {:+.4} cy {:+.4} k1 {:+.5} k2 {:+.5} rmse {:.4}",
        100.0 * (c.fx - cam.fx) / cam.fx,
        c.cx - cam.cx,
        c.cy - cam.cy,
        c.k1 - cam.k1,
        c.k2 - cam.k2,
        cal.rmse_px
    );
    Ok(())
}
