//! Measures calibration on the shared `spot-scans` fixture:
//! `cargo run --release -p wavetex-scan --example calib_fixture [FIXTURE_DIR]`.

use std::path::PathBuf;

use wavetex_scan::calibrate::{calibrate, CalibParams};
use wavetex_scan::truth::Truth;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/fixtures/spot-scans"));
    let mut params = CalibParams::default();
    // Optional: symmetric_half undistorted_rounds (to compare refinement settings); environment:
    // NO_TANGENTIAL, MIN_CORNERS, JUNCTION_RADIUS (also the border margin - 1), SUBPIX_HALF,
    // SUBPIX_SIGMA (the gradient refinement's window and blur), ITER.
    let a: Vec<String> = std::env::args().skip(2).collect();
    if a.len() >= 2 {
        params.symmetric_half = a[0].parse()?;
        params.undistorted_rounds = a[1].parse()?;
    }
    if std::env::var_os("NO_TANGENTIAL").is_some() {
        params.tangential = false;
    }
    if let Ok(v) = std::env::var("MIN_CORNERS") {
        params.min_corners = v.parse()?;
    }
    if let Ok(v) = std::env::var("JUNCTION_RADIUS") {
        params.junction_radius = v.parse()?;
    }
    if let Ok(v) = std::env::var("SUBPIX_HALF") {
        params.subpix_half = v.parse()?;
    }
    if let Ok(v) = std::env::var("SUBPIX_SIGMA") {
        params.subpix_sigma = v.parse()?;
    }
    if let Ok(v) = std::env::var("ITER") {
        params.max_iterations = v.parse()?;
    }
    let cal = calibrate(&dir.join("calib.json"), &params)?;
    for w in &cal.warnings {
        println!("warning: {w}");
    }
    let c = &cal.camera;
    println!(
        "fx {:.4} fy {:.4} cx {:.4} cy {:.4} k1 {:.5} k2 {:.5} p1 {:.6} p2 {:.6} rmse {:.4} px, {} boards",
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        c.k1,
        c.k2,
        c.p1,
        c.p2,
        cal.rmse_px,
        cal.images.iter().filter(|i| i.found).count()
    );
    if let Some(t) = Truth::load(&dir.join("truth.json"))?.calibration {
        println!(
            "error: fx {:+.4}% fy {:+.4}% cx {:+.4} px cy {:+.4} px k1 {:+.5} k2 {:+.5}",
            100.0 * (c.fx - t.fx) / t.fx,
            100.0 * (c.fy - t.fy) / t.fy,
            c.cx - t.cx,
            c.cy - t.cy,
            c.k1 - t.k1,
            c.k2 - t.k2
        );
    }
    Ok(())
}
