//! The capture's separation kind (`separation`: circular, linear, none; per capture and per
//! view): which images each kind needs, the errors naming the field, and documents without the
//! field reading as before.

use std::path::Path;

use serde_json::{json, Value};
use wavetex_capture::spec::{parse_capture, GainSource, SeparationKind};

fn view(name: &str) -> Value {
    json!({
        "name": name,
        "camera": {"width": 8, "height": 8, "fx": 10.0, "fy": 10.0, "cx": 3.5, "cy": 3.5,
                   "world_to_camera": [[1,0,0,0],[0,1,0,0],[0,0,1,3],[0,0,0,1]]},
        "light": {"type": "point", "position": [0.0, 1.0, -3.0]},
        "unfiltered": format!("unfiltered/{name}.png"),
        "filtered": format!("filtered/{name}.png"),
    })
}

fn doc(views: Vec<Value>) -> Value {
    json!({
        "format": "wavetex-capture/1",
        "mesh": "mesh.obj",
        "white_reference": {"unfiltered": "white/u.png", "filtered": "white/f.png"},
        "views": views,
    })
}

fn parse(dir: &Path, d: &Value) -> Result<wavetex_capture::spec::CaptureSpec, String> {
    let f = dir.join("capture.json");
    std::fs::write(&f, serde_json::to_string_pretty(d).unwrap()).unwrap();
    parse_capture(&f).map_err(|e| e.to_string())
}

fn refused(dir: &Path, d: &Value, field: &str, words: &[&str]) {
    let e = parse(dir, d).expect_err("accepted");
    assert!(
        e.contains("capture.json") && e.contains(field),
        "{field} not named: {e}"
    );
    for w in words {
        assert!(e.contains(w), "{w:?} not in: {e}");
    }
}

#[test]
fn a_document_without_separation_reads_as_circular() {
    let tmp = tempfile::tempdir().unwrap();
    let s = parse(tmp.path(), &doc(vec![view("000"), view("001")])).unwrap();
    assert_eq!(s.separation, SeparationKind::Circular);
    assert_eq!(s.analyzer_deg, 0.0);
    for v in &s.views {
        assert_eq!(v.separation, SeparationKind::Circular);
        assert!(v
            .filtered
            .as_ref()
            .unwrap()
            .ends_with(format!("filtered/{}.png", v.name)));
        assert!(v.parallel.is_none());
    }
}

#[test]
fn each_kind_needs_its_images_and_errors_name_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // circular without a filtered photo
    let mut d = doc(vec![view("000"), view("001"), view("002"), view("003")]);
    d["views"][3].as_object_mut().unwrap().remove("filtered");
    refused(
        dir,
        &d,
        "views[3].filtered",
        &["missing", "\"circular\"", "--separation color"],
    );
    // linear likewise, declared per view
    d["views"][3]["separation"] = json!("linear");
    refused(
        dir,
        &d,
        "views[3].filtered",
        &["views[3].separation", "\"linear\""],
    );
    // none: no filtered photo, and one given is refused
    d["views"][3]["separation"] = json!("none");
    let s = parse(dir, &d).unwrap();
    assert_eq!(s.views[3].separation, SeparationKind::None);
    assert!(s.views[3].filtered.is_none());
    assert_eq!(s.views[0].separation, SeparationKind::Circular);
    let mut d = doc(vec![view("000")]);
    d["separation"] = json!("none");
    refused(dir, &d, "views[0].filtered", &["\"none\"", "remove it"]);
    // parallel only with linear
    let mut d = doc(vec![view("000")]);
    d["views"][0]["parallel"] = json!("parallel/000.png");
    refused(
        dir,
        &d,
        "views[0].parallel",
        &["\"linear\"", "\"circular\""],
    );
    d["separation"] = json!("linear");
    let s = parse(dir, &d).unwrap();
    assert_eq!(s.separation, SeparationKind::Linear);
    assert!(s.views[0]
        .parallel
        .as_ref()
        .unwrap()
        .ends_with("parallel/000.png"));
    d["views"][0]["parallel"] = json!("");
    refused(dir, &d, "views[0].parallel", &["empty path"]);
    // unknown kinds
    let mut d = doc(vec![view("000"), view("001"), view("002")]);
    d["separation"] = json!("elliptical");
    refused(dir, &d, "separation", &["\"elliptical\"", "\"linear\""]);
    let mut d = doc(vec![view("000"), view("001"), view("002")]);
    d["views"][2]["separation"] = json!("Linear");
    refused(dir, &d, "views[2].separation", &["\"Linear\""]);
    // analyzer_deg belongs to linear captures, and must be finite
    let mut d = doc(vec![view("000")]);
    d["analyzer_deg"] = json!(30.0);
    refused(dir, &d, "analyzer_deg", &["\"linear\""]);
    d["separation"] = json!("linear");
    assert_eq!(parse(dir, &d).unwrap().analyzer_deg, 30.0);
    let text = serde_json::to_string(&d).unwrap().replace("30.0", "NaN");
    std::fs::write(dir.join("capture.json"), text).unwrap();
    let e = parse_capture(&dir.join("capture.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("analyzer_deg"), "{e}");
}

#[test]
fn only_a_capture_without_filtered_photos_may_omit_the_gain() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let mut v = view("000");
    v.as_object_mut().unwrap().remove("filtered");
    let mut d = doc(vec![v]);
    d.as_object_mut().unwrap().remove("white_reference");
    d["separation"] = json!("none");
    let s = parse(dir, &d).unwrap();
    assert_eq!(s.gain, GainSource::Unused);
    assert_eq!(s.separation, SeparationKind::None);
    // One filtered view needs the gain again.
    let mut d2 = d.clone();
    d2["views"] = json!([d["views"][0].clone(), view("001")]);
    d2["views"][1]["separation"] = json!("circular");
    refused(dir, &d2, "white_reference", &["neither", "\"none\""]);
}
