//! `eval`'s held-out views are read like a capture: their images are confined to the folder of
//! their views document (after resolving symlinks) unless outside paths are allowed, and a
//! missing one names its field.

use serde_json::json;
use wavetex::eval::heldout_targets_with;
use wavetex::synth::{synthesize, SynthParams};
use wavetex_capture::{Capture, CaptureError, ReadParams};

#[test]
fn heldout_images_outside_their_folder_need_permission() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("cap");
    let mut p = SynthParams::default();
    p.rig.size = 24;
    p.views = 6;
    p.rings = 6;
    synthesize(&dir, &p).expect("synthesize");
    let cap = Capture::open(&dir).expect("open");
    let file = dir.join("heldout.json");
    let mut doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    let held = heldout_targets_with(&file, &cap, &ReadParams::default()).expect("as synthesized");
    assert!(!held.is_empty());
    // Move the first held-out image out of the capture and point at it.
    let name = doc["views"][0]["unfiltered"].as_str().unwrap().to_string();
    let outside = tmp.path().join("outside.png");
    std::fs::rename(dir.join(&name), &outside).unwrap();
    doc["views"][0]["unfiltered"] = json!("../outside.png");
    std::fs::write(&file, doc.to_string()).unwrap();
    let e = heldout_targets_with(&file, &cap, &ReadParams::default()).unwrap_err();
    let msg = e.to_string();
    match &e {
        wavetex::Error::Capture(c @ CaptureError::Outside { .. }) => {
            assert_eq!(c.json_path(), Some("views[0].unfiltered"))
        }
        other => panic!("expected an outside-path error, got {other}"),
    }
    assert!(msg.contains("heldout.json"), "{msg}");
    let allowed = ReadParams {
        allow_outside_paths: true,
        ..ReadParams::default()
    };
    let again = heldout_targets_with(&file, &cap, &allowed).expect("allowed");
    assert_eq!(again.len(), held.len());
    assert_eq!(again[0].image, held[0].image);
    // A missing image names its field and the file.
    std::fs::remove_file(&outside).unwrap();
    let msg = heldout_targets_with(&file, &cap, &allowed)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("views[0].unfiltered") && msg.contains("outside.png"),
        "{msg}"
    );
}
