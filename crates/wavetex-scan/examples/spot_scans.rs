//! Measures alignment (and calibration, when built) on the shared `spot-scans` fixture:
//! `cargo run --release -p wavetex-scan --example spot_scans [FIXTURE_DIR]`.

use std::path::PathBuf;
use std::time::Instant;

use wavetex_scan::align::{pose_difference, pose_errors_gauge_free};
use wavetex_scan::truth::Truth;
use wavetex_scan::{AlignParams, ScansFile};

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/fixtures/spot-scans"));
    let file = ScansFile::load(&dir.join("scans.json"))?;
    let scans = file.load_scans(&dir)?;
    let truth = Truth::load(&dir.join("truth.json"))?;
    let params = AlignParams::default();
    let t0 = Instant::now();
    let prepared: Vec<_> = scans
        .iter()
        .map(|s| wavetex_scan::align::prepare(s, &params))
        .collect::<Result<_, _>>()?;
    let prep = t0.elapsed().as_secs_f64();
    let result = wavetex_scan::align::align_prepared(&scans, &prepared, &params)?;
    let secs = t0.elapsed().as_secs_f64();
    println!("prepare {prep:.3} s");
    for w in &result.warnings {
        println!("warning: {w}");
    }
    let guesses: Vec<_> = scans.iter().map(|s| s.guess).collect();
    let poses: Vec<_> = result.scans.iter().map(|s| s.pose).collect();
    for (name, set) in [("guess", &guesses), ("aligned", &poses)] {
        let gf = pose_errors_gauge_free(set, &truth.poses);
        let abs: Vec<(f64, f64)> = set
            .iter()
            .zip(&truth.poses)
            .map(|(a, b)| pose_difference(a, b))
            .collect();
        let r: Vec<f64> = gf.iter().map(|e| e.0).collect();
        let t: Vec<f64> = gf.iter().map(|e| e.1).collect();
        let ra: Vec<f64> = abs.iter().map(|e| e.0).collect();
        let ta: Vec<f64> = abs.iter().map(|e| e.1).collect();
        println!(
            "{name}: gauge-free rotation median {:.4} max {:.4} deg, translation median {:.5} max {:.5}; first {:.4} last {:.4} deg",
            median(&r),
            r.iter().cloned().fold(0.0, f64::max),
            median(&t),
            t.iter().cloned().fold(0.0, f64::max),
            r[0],
            r[r.len() - 1]
        );
        println!(
            "{name}: absolute   rotation median {:.4} max {:.4} deg, translation median {:.5} max {:.5}",
            median(&ra),
            ra.iter().cloned().fold(0.0, f64::max),
            median(&ta),
            ta.iter().cloned().fold(0.0, f64::max),
        );
    }
    for (k, s) in result.scans.iter().enumerate() {
        println!(
            "scan {k:2}: rms {:.5} inliers {:.2} moved {:.3} deg {:.4} neighbours {:?}",
            s.rms, s.inlier_fraction, s.moved_deg, s.moved, s.neighbours
        );
    }
    println!(
        "align: {secs:.3} s, {} iterations, spacing {:.4}",
        result.iterations, result.spacing
    );
    Ok(())
}
