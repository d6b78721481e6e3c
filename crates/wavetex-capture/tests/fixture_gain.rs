//! Fixture tests on `../shared/fixtures` (skipped with a message when `../shared` is absent):
//! the capture opens, and the white-reference gain equals `1 / truth.json filtered_gain` within 0.5%.

use std::path::PathBuf;

use wavetex_capture::{spec::load_views, Capture};

fn shared() -> Option<PathBuf> {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared"));
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipping: ../shared not found");
        None
    }
}

fn check_gain(fixture: &str) {
    let Some(shared) = shared() else { return };
    let dir = shared.join("fixtures").join(fixture);
    let cap = Capture::open(&dir).unwrap();
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    let fg: Vec<f64> = serde_json::from_value(truth["filtered_gain"].clone()).unwrap();
    for c in 0..3 {
        let want = 1.0 / fg[c];
        let rel = (cap.gain[c] - want).abs() / want;
        println!(
            "{fixture}: gain[{c}] = {:.5}, 1/filtered_gain = {want:.5}, rel err {rel:.2e}",
            cap.gain[c]
        );
        assert!(rel <= 0.005, "{fixture}: gain {:?} vs 1/{fg:?}", cap.gain);
    }
    for v in &cap.views {
        assert_eq!(v.unfiltered.width, v.camera.width);
        assert_eq!(v.filtered.as_ref().map(|f| f.height), Some(v.camera.height));
    }
}

#[test]
fn spot36_gain_matches_truth() {
    check_gain("spot-36");
    if let Some(shared) = shared() {
        let cap = Capture::open(&shared.join("fixtures/spot-36")).unwrap();
        assert_eq!(cap.views.len(), 36);
        assert_eq!(cap.image_size(), (128, 128));
        assert_eq!(cap.mesh.triangles.len(), 5856);
    }
}

#[test]
fn spot12_small_gain_matches_truth() {
    check_gain("spot-12-small");
}

#[test]
fn heldout_views_load() {
    let Some(shared) = shared() else { return };
    let views = load_views(&shared.join("fixtures/spot-36/heldout.json")).unwrap();
    assert_eq!(views.len(), 9);
    assert!(views.iter().any(|v| v.name.starts_with("relight")));
    assert!(
        views[0].unfiltered.is_file(),
        "{}",
        views[0].unfiltered.display()
    );
}
