//! Hostile captures that need the reading options ([`ReadParams`]) or are accepted with
//! warnings: outside paths allowed explicitly, size caps, FIFOs and devices, the warnings of
//! `wavetex_capture::checks` and duplicate JSON keys. (Refusals under the default options are
//! in `bad_input.rs`.)

use std::path::Path;

use serde_json::{json, Value};
use wavetex_capture::spec::load_views_with;
use wavetex_capture::{Capture, ReadParams};

const W: u32 = 16;
const H: u32 = 16;

const CUBE_OBJ: &str = "v -0.5 -0.5 -0.5\nv 0.5 -0.5 -0.5\nv 0.5 0.5 -0.5\nv -0.5 0.5 -0.5\n\
v -0.5 -0.5 0.5\nv 0.5 -0.5 0.5\nv 0.5 0.5 0.5\nv -0.5 0.5 0.5\n\
f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

fn png(path: &Path, w: u32, h: u32, rgb: [u8; 3]) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    image::RgbImage::from_pixel(w, h, image::Rgb(rgb))
        .save(path)
        .unwrap();
}

fn view(name: &str, z: f64) -> Value {
    json!({
        "name": name,
        "camera": {"width": W, "height": H, "fx": 20.0, "fy": 20.0, "cx": 7.5, "cy": 7.5,
            "world_to_camera": [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, z], [0.0, 0.0, 0.0, 1.0]]},
        "light": {"type": "point", "position": [0.0, 0.0, -5.0], "intensity": [10.0, 10.0, 10.0]},
        "unfiltered": format!("unfiltered/{name}.png"),
        "filtered": format!("filtered/{name}.png"),
    })
}

/// A valid two-view capture in `dir` (white reference as large as the views), its JSON.
fn write_valid(dir: &Path) -> Value {
    std::fs::write(dir.join("mesh.obj"), CUBE_OBJ).unwrap();
    for n in ["000", "001"] {
        png(
            &dir.join(format!("unfiltered/{n}.png")),
            W,
            H,
            [120, 110, 100],
        );
        png(&dir.join(format!("filtered/{n}.png")), W, H, [60, 50, 40]);
    }
    png(&dir.join("white/unfiltered.png"), W, H, [200, 200, 200]);
    png(&dir.join("white/filtered.png"), W, H, [150, 160, 140]);
    json!({
        "format": "wavetex-capture/1",
        "mesh": "mesh.obj",
        "white_reference": {"unfiltered": "white/unfiltered.png", "filtered": "white/filtered.png"},
        "views": [view("000", 5.0), view("001", 6.0)]
    })
}

fn write_json(dir: &Path, v: &Value) {
    std::fs::write(
        dir.join("capture.json"),
        serde_json::to_string_pretty(v).unwrap(),
    )
    .unwrap();
}

/// A capture folder inside a fresh temporary folder (so `..` of the capture is ours too).
fn capture_dir() -> (tempfile::TempDir, std::path::PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let cap = tmp.path().join("cap");
    std::fs::create_dir(&cap).unwrap();
    (tmp, cap)
}

fn warnings_of(c: &Capture) -> Vec<String> {
    c.warnings.iter().map(|w| w.to_string()).collect()
}

#[test]
fn a_valid_capture_has_no_warning_and_is_confined_to_its_folder() {
    let (_tmp, cap) = capture_dir();
    let v = write_valid(&cap);
    write_json(&cap, &v);
    let c = Capture::open(&cap).unwrap();
    assert!(c.warnings.is_empty(), "{:?}", warnings_of(&c));
    assert_eq!(c.root, Some(cap.canonicalize().unwrap()));
}

#[test]
fn outside_paths_are_read_only_when_allowed() {
    let (tmp, cap) = capture_dir();
    let mut v = write_valid(&cap);
    png(&tmp.path().join("elsewhere.png"), W, H, [60, 50, 40]);
    std::fs::write(tmp.path().join("mesh.obj"), CUBE_OBJ).unwrap();
    v["views"][1]["filtered"] = json!("../elsewhere.png");
    v["mesh"] = json!(tmp.path().join("mesh.obj"));
    write_json(&cap, &v);
    let e = Capture::open(&cap).unwrap_err();
    assert_eq!(e.kind(), "outside", "{e}");
    assert_eq!(e.json_path(), Some("mesh"), "{e}");
    let allowed = ReadParams {
        allow_outside_paths: true,
        ..ReadParams::default()
    };
    let c = Capture::open_with(&cap, &allowed).unwrap();
    assert_eq!(c.root, None);
    assert_eq!(c.views.len(), 2);
}

#[test]
fn devices_fifos_and_folders_are_refused_even_when_outside_paths_are_allowed() {
    let (_tmp, cap) = capture_dir();
    let mut v = write_valid(&cap);
    let allowed = ReadParams {
        allow_outside_paths: true,
        ..ReadParams::default()
    };
    v["mesh"] = json!("/dev/zero.obj");
    std::os::unix::fs::symlink("/dev/zero", cap.join("zero.obj")).unwrap();
    v["mesh"] = json!("zero.obj");
    write_json(&cap, &v);
    let e = Capture::open_with(&cap, &allowed).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("mesh") && msg.contains("not a regular file (a character device)"),
        "{msg}"
    );
    // A FIFO would block a plain open: it is refused from its type.
    let fifo = cap.join("fifo.png");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|s| s.success());
    if made {
        let mut v = write_valid(&cap);
        v["views"][0]["unfiltered"] = json!("fifo.png");
        write_json(&cap, &v);
        let e = Capture::open_with(&cap, &allowed).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("views[0].unfiltered") && msg.contains("a FIFO"),
            "{msg}"
        );
    } else {
        eprintln!("mkfifo not available: FIFO case skipped");
    }
}

#[test]
fn files_over_the_caps_are_refused_with_the_cap_in_the_message() {
    let (_tmp, cap) = capture_dir();
    let v = write_valid(&cap);
    write_json(&cap, &v);
    let image_cap = ReadParams {
        max_image_bytes: 40,
        ..ReadParams::default()
    };
    let e = Capture::open_with(&cap, &image_cap).unwrap_err();
    assert_eq!(e.kind(), "limit", "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("views[0].unfiltered") && msg.contains("cap of 40 bytes"),
        "{msg}"
    );
    let mut mesh_cap = ReadParams::default();
    mesh_cap.mesh.max_file_bytes = 100;
    let e = Capture::open_with(&cap, &mesh_cap).unwrap_err();
    assert_eq!(e.kind(), "limit", "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("mesh") && msg.contains("cap of 100 bytes"),
        "{msg}"
    );
    let json_cap = ReadParams {
        max_json_bytes: 64,
        ..ReadParams::default()
    };
    let e = Capture::open_with(&cap, &json_cap).unwrap_err();
    assert!(e.to_string().contains("cap of 64 bytes"), "{e}");
    let pixels = ReadParams {
        max_total_pixels: u64::from(W * H) + 1,
        ..ReadParams::default()
    };
    let e = Capture::open_with(&cap, &pixels).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("views[1].camera") && msg.contains("257"),
        "{msg}"
    );
}

#[test]
fn a_views_document_with_a_bad_name_is_refused() {
    let (_tmp, cap) = capture_dir();
    for bad in ["../../x", "/abs", "a/b", "x\0y"] {
        let mut second = view("001", 6.0);
        second["name"] = json!(bad);
        let doc = json!({"views": [view("000", 5.0), second]});
        let file = cap.join("heldout.json");
        std::fs::write(&file, doc.to_string()).unwrap();
        let e = load_views_with(&file, &ReadParams::default()).unwrap_err();
        assert_eq!(e.json_path(), Some("views[1].name"), "{bad:?}: {e}");
    }
}

#[test]
fn nonsense_that_is_accepted_is_warned_about_with_its_field() {
    type Mutate = fn(&Path, &mut Value);
    let cases: Vec<(&str, Mutate, &str, &str)> = vec![
        (
            "all-black image",
            |d, _| png(&d.join("unfiltered/001.png"), W, H, [0, 0, 0]),
            "views[1].unfiltered",
            "all black",
        ),
        (
            "all-saturated image",
            |d, _| png(&d.join("filtered/000.png"), W, H, [255, 255, 255]),
            "views[0].filtered",
            "all saturated",
        ),
        (
            "zero light intensity",
            |_, v| v["views"][0]["light"]["intensity"] = json!(0.0),
            "views[0].light.intensity",
            "zero",
        ),
        (
            "camera inside the object",
            |_, v| v["views"][1]["camera"]["world_to_camera"][2][3] = json!(0.1),
            "views[1].camera.world_to_camera",
            "inside the object's bounding sphere",
        ),
        (
            "light at the object centre",
            |_, v| v["views"][0]["light"]["position"] = json!([0.0, 0.0, 0.0]),
            "views[0].light.position",
            "at the object's centre",
        ),
        (
            "a single view",
            |_, v| {
                let one = v["views"][0].clone();
                v["views"] = json!([one]);
            },
            "views",
            "a single view",
        ),
        (
            "white reference smaller than the views",
            |d, _| png(&d.join("white/unfiltered.png"), 4, 4, [200, 200, 200]),
            "white_reference.unfiltered",
            "smaller than the views",
        ),
        (
            "a vertex far from the rest",
            |d, _| {
                // Stretches x alone: the triangles spanning x collapse, the x = +-0.5 faces stay.
                // (The sliver to it is dropped as degenerate; the vertex stays in the mesh.)
                std::fs::write(
                    d.join("mesh.obj"),
                    format!("{CUBE_OBJ}v 1e30 0 0\nf 1 2 9\n"),
                )
                .unwrap()
            },
            "mesh",
            "collapse under the model's position quantisation",
        ),
    ];
    for (name, mutate, field, text) in cases {
        let (_tmp, cap) = capture_dir();
        let mut v = write_valid(&cap);
        mutate(&cap, &mut v);
        write_json(&cap, &v);
        let c = Capture::open(&cap).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(
            c.warnings
                .iter()
                .any(|w| w.field == field && w.message.contains(text)),
            "{name}: no warning on {field} with {text:?}: {:?}",
            warnings_of(&c)
        );
    }
}

#[test]
fn duplicate_json_keys_are_warned_about_with_their_path() {
    let (_tmp, cap) = capture_dir();
    let v = write_valid(&cap);
    let text = serde_json::to_string_pretty(&v).unwrap();
    // A second `mesh` at the top and a second `fx` in view 1's camera.
    let text = text.replacen(
        "\"mesh\": \"mesh.obj\",",
        "\"mesh\": \"x.obj\", \"mesh\": \"mesh.obj\",",
        1,
    );
    let k = text.rfind("\"fx\": 20.0,").unwrap();
    let text = format!("{}\"fx\": 1.0, {}", &text[..k], &text[k..]);
    std::fs::write(cap.join("capture.json"), text).unwrap();
    let c = Capture::open(&cap).unwrap();
    let dups: Vec<&str> = c
        .warnings
        .iter()
        .filter(|w| w.message.contains("duplicate key"))
        .map(|w| w.field.as_str())
        .collect();
    assert_eq!(dups, vec!["mesh", "views[1].camera.fx"]);
    // The last value is the one used.
    assert_eq!(c.views[1].camera.fx, 20.0);
}

#[test]
fn a_mask_outside_the_capture_folder_is_refused_unless_allowed() {
    use wavetex_capture::mask::object_masks;
    let (tmp, cap) = capture_dir();
    let mut v = write_valid(&cap);
    // Images at the capture's root: their masks would be `../mask/NAME` (outside).
    for (k, n) in ["000", "001"].iter().enumerate() {
        std::fs::rename(
            cap.join(format!("unfiltered/{n}.png")),
            cap.join(format!("{n}.png")),
        )
        .unwrap();
        v["views"][k]["unfiltered"] = json!(format!("{n}.png"));
        png(
            &tmp.path().join(format!("mask/{n}.png")),
            W,
            H,
            [255, 255, 255],
        );
    }
    write_json(&cap, &v);
    let c = Capture::open(&cap).unwrap();
    let e = object_masks(&c).unwrap_err();
    assert_eq!(e.kind(), "outside", "{e}");
    assert!(e.to_string().contains("mask"), "{e}");
    let allowed = ReadParams {
        allow_outside_paths: true,
        ..ReadParams::default()
    };
    let c = Capture::open_with(&cap, &allowed).unwrap();
    let masks = object_masks(&c).unwrap();
    assert!(masks.iter().all(|m| m.iter().all(|&b| b)));
}
