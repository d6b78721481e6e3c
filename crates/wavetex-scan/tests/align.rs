//! Alignment: targets on seeded synthetic scans (fresh clone) and on the shared `spot-scans`
//! fixture (skipped when `../shared` is absent), bad input, determinism, output schema.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use wavetex_scan::align::{pose_errors_gauge_free, AlignParams};
use wavetex_scan::io::{write_ply_points, ScansFile};
use wavetex_scan::synth::{turntable_scans, SynthParams};
use wavetex_scan::truth::Truth;
use wavetex_scan::{align, ScanError};

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

/// Asserts the alignment targets; returns (median deg, max deg, median translation).
fn check_targets(
    poses: &[Isometry3<f64>],
    truth: &[Isometry3<f64>],
    what: &str,
) -> (f64, f64, f64) {
    let e = pose_errors_gauge_free(poses, truth);
    let rot: Vec<f64> = e.iter().map(|x| x.0).collect();
    let tr: Vec<f64> = e.iter().map(|x| x.1).collect();
    let (med, max, tmed) = (
        median(&rot),
        rot.iter().cloned().fold(0.0, f64::max),
        median(&tr),
    );
    println!("{what}: rotation median {med:.4} max {max:.4} deg, translation median {tmed:.5}, first {:.4} last {:.4}", rot[0], rot[rot.len() - 1]);
    assert!(
        med <= 0.03,
        "{what}: median rotation error {med} deg > 0.03"
    );
    assert!(max <= 0.05, "{what}: max rotation error {max} deg > 0.05");
    assert!(
        tmed <= 0.001,
        "{what}: median translation error {tmed} > 0.001"
    );
    assert!(
        rot[rot.len() - 1] <= rot[0] + 0.01,
        "{what}: drift: last scan {} deg vs first {} deg",
        rot[rot.len() - 1],
        rot[0]
    );
    (med, max, tmed)
}

#[test]
fn synthetic_turntable_meets_targets() {
    let (scans, truth, _) = turntable_scans(&SynthParams::default());
    let before = pose_errors_gauge_free(&scans.iter().map(|s| s.guess).collect::<Vec<_>>(), &truth);
    assert!(
        median(&before.iter().map(|e| e.0).collect::<Vec<_>>()) > 0.5,
        "guesses must start off"
    );
    let result = align(&scans, &AlignParams::default()).expect("aligns");
    assert!(result.warnings.is_empty(), "{:?}", result.warnings);
    assert!(result.scans.iter().all(|s| s.converged));
    let poses: Vec<_> = result.scans.iter().map(|s| s.pose).collect();
    check_targets(&poses, &truth, "synthetic");
    for s in &result.scans {
        // Noise sigma 0.002 along the ray: the point-to-plane RMS is of that order.
        assert!(s.rms > 0.0005 && s.rms < 0.004, "rms {}", s.rms);
        assert!(s.neighbours.len() >= 2);
    }
}

#[test]
fn same_result_on_one_and_two_threads() {
    let params = SynthParams {
        scans: 6,
        resolution: 70,
        ..SynthParams::default()
    };
    let (scans, _, _) = turntable_scans(&params);
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
            .install(|| align(&scans, &AlignParams::default()).expect("aligns"))
    };
    let (a, b) = (run(1), run(2));
    for (x, y) in a.scans.iter().zip(&b.scans) {
        assert_eq!(x.pose, y.pose);
        assert_eq!(x.rms, y.rms);
    }
}

#[test]
fn wrong_guess_by_30_degrees_is_reported() {
    let params = SynthParams {
        resolution: 80,
        ..SynthParams::default()
    };
    let (mut scans, truth, _) = turntable_scans(&params);
    let bad = 5;
    let turn = Isometry3::rotation(Vector3::y() * 30f64.to_radians());
    scans[bad].guess = turn * scans[bad].guess;
    let result = align(&scans, &AlignParams::default()).expect("aligns the others");
    assert!(!result.scans[bad].converged);
    assert!(
        result
            .warnings
            .iter()
            .any(|w| w.contains("scan 5") && w.contains("scan005.ply")),
        "{:?}",
        result.warnings
    );
    // The others are still aligned (checked without the bad scan).
    for (k, s) in result.scans.iter().enumerate() {
        if k != bad {
            assert!(s.converged, "scan {k}: {:?}", result.warnings);
        }
    }
    let idx: Vec<usize> = (0..scans.len()).filter(|&k| k != bad).collect();
    let poses: Vec<_> = idx.iter().map(|&k| result.scans[k].pose).collect();
    let tr: Vec<_> = idx.iter().map(|&k| truth[k]).collect();
    let e = pose_errors_gauge_free(&poses, &tr);
    assert!(e.iter().all(|x| x.0 < 0.1), "{e:?}");
}

#[test]
fn scan_without_overlap_is_an_error_naming_it() {
    let params = SynthParams {
        scans: 6,
        resolution: 60,
        ..SynthParams::default()
    };
    let (mut scans, _, _) = turntable_scans(&params);
    scans[2].guess = Isometry3::translation(5.0, 0.0, 0.0) * scans[2].guess;
    match align(&scans, &AlignParams::default()) {
        Err(ScanError::NoOverlap { index, file, .. }) => {
            assert_eq!(index, 2);
            assert!(file.ends_with("scan002.ply"));
        }
        other => panic!("expected NoOverlap, got {other:?}"),
    }
}

fn write_set(
    dir: &Path,
    clouds: &[Vec<nalgebra::Point3<f64>>],
    guesses: &[Isometry3<f64>],
) -> PathBuf {
    let mut scans = Vec::new();
    for (k, (c, g)) in clouds.iter().zip(guesses).enumerate() {
        let name = format!("scan{k:03}.ply");
        write_ply_points(&dir.join(&name), c).expect("writes");
        scans.push(serde_json::json!({
            "file": name,
            "turntable_deg": 60.0 * k as f64,
            "sensor_to_world_guess": wavetex_scan::io::isometry_to_matrix(g),
        }));
    }
    let json = serde_json::json!({
        "format": "wavetex-scans/1",
        "sensor": {"width": 60, "height": 60, "fx": 105.0, "fy": 105.0, "cx": 29.5, "cy": 29.5},
        "scans": scans,
    });
    let path = dir.join("scans.json");
    std::fs::write(&path, serde_json::to_vec_pretty(&json).expect("json")).expect("writes");
    path
}

#[test]
fn empty_ply_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let params = SynthParams {
        scans: 3,
        resolution: 50,
        ..SynthParams::default()
    };
    let (scans, _, _) = turntable_scans(&params);
    let mut clouds: Vec<_> = scans.iter().map(|s| s.points.clone()).collect();
    clouds[1].clear();
    let guesses: Vec<_> = scans.iter().map(|s| s.guess).collect();
    let path = write_set(dir.path(), &clouds, &guesses);
    let file = ScansFile::load(&path).expect("loads");
    let loaded = file.load_scans(dir.path()).expect("reads");
    let err = align(&loaded, &AlignParams::default()).expect_err("empty scan");
    assert!(matches!(err, ScanError::TooFewPoints { points: 0, .. }));
    assert!(err.to_string().contains("scan001.ply"), "{err}");
}

#[test]
fn scans_json_errors_name_the_field() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("scans.json");
    let mut bad = UnitQuaternion::identity().to_rotation_matrix().into_inner();
    bad[(0, 0)] = 2.0;
    let m = [
        [bad[(0, 0)], 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let json = serde_json::json!({
        "format": "wavetex-scans/1",
        "sensor": {"width": 1, "height": 1, "fx": 1.0, "fy": 1.0, "cx": 0.0, "cy": 0.0},
        "scans": [{"file": "a.ply", "turntable_deg": 0.0, "sensor_to_world_guess": m}],
    });
    std::fs::write(&path, json.to_string()).expect("writes");
    let err = ScansFile::load(&path).expect_err("not rigid");
    assert!(
        err.to_string().contains("scans[0].sensor_to_world_guess"),
        "{err}"
    );
    assert!(err.to_string().contains("scans.json"), "{err}");
}

fn shared() -> Option<PathBuf> {
    let dir = shared_root().join("fixtures/spot-scans");
    if dir.join("scans.json").exists() {
        Some(dir)
    } else {
        eprintln!(
            "skipped: {} not found (shared fixtures absent)",
            dir.display()
        );
        None
    }
}

#[test]
fn spot_scans_fixture_meets_targets() {
    let Some(dir) = shared() else { return };
    let file = ScansFile::load(&dir.join("scans.json")).expect("loads");
    let scans = file.load_scans(&dir).expect("reads");
    let truth = Truth::load(&dir.join("truth.json")).expect("truth");
    let result = align(&scans, &AlignParams::default()).expect("aligns");
    assert!(result.warnings.is_empty(), "{:?}", result.warnings);
    let poses: Vec<_> = result.scans.iter().map(|s| s.pose).collect();
    check_targets(&poses, &truth.poses, "spot-scans");
}

/// The shared fixtures: `$WAVETEX_SHARED` when set, otherwise `../shared` beside the repository.
fn shared_root() -> std::path::PathBuf {
    std::env::var_os("WAVETEX_SHARED")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared"))
}
