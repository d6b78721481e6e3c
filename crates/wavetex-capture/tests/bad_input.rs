//! Table-driven malformed-capture test: a small valid synthetic capture is written to a temporary
//! folder, one thing is broken per case, and `Capture::open` must return the right error kind with a
//! message naming the file and the JSON path or field. Never a panic.

use std::path::Path;

use serde_json::{json, Value};
use wavetex_capture::{Capture, CaptureError};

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

fn view(name: &str) -> Value {
    json!({
        "name": name,
        "camera": {"width": W, "height": H, "fx": 20.0, "fy": 20.0, "cx": 7.5, "cy": 7.5,
            "world_to_camera": [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 5.0], [0.0, 0.0, 0.0, 1.0]]},
        "light": {"type": "point", "position": [0.0, 0.0, -5.0], "intensity": [10.0, 10.0, 10.0]},
        "unfiltered": format!("unfiltered/{name}.png"),
        "filtered": format!("filtered/{name}.png"),
        "turntable_deg": 0.0
    })
}

/// Writes a valid capture into `dir` and returns its JSON.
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
    png(&dir.join("white/unfiltered.png"), 8, 8, [200, 200, 200]);
    png(&dir.join("white/filtered.png"), 8, 8, [150, 160, 140]);
    json!({
        "format": "wavetex-capture/1",
        "mesh": "mesh.obj",
        "encoding": "srgb",
        "white_reference": {"unfiltered": "white/unfiltered.png", "filtered": "white/filtered.png"},
        "views": [view("000"), view("001")]
    })
}

fn write_json(dir: &Path, v: &Value) {
    std::fs::write(
        dir.join("capture.json"),
        serde_json::to_string_pretty(v).unwrap(),
    )
    .unwrap();
}

type Mutate = fn(&Path, &mut Value);

struct Case {
    name: &'static str,
    mutate: Mutate,
    /// Raw JSON text replacement applied after serialization (for tokens serde_json cannot write).
    raw: Option<(&'static str, &'static str)>,
    kind: &'static str,
    /// Substrings the message must contain (file and field).
    mentions: &'static [&'static str],
}

fn cases() -> Vec<Case> {
    vec![
        // View names become output file names (`render` writes NAME.png into -o).
        Case {
            name: "name climbing out",
            mutate: |_, v| v["views"][1]["name"] = json!("../../x"),
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "views[1].name", "../../x"],
        },
        Case {
            name: "absolute name",
            mutate: |_, v| v["views"][0]["name"] = json!("/abs"),
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "views[0].name", "/abs"],
        },
        Case {
            name: "name with a separator",
            mutate: |_, v| v["views"][0]["name"] = json!("a/b"),
            raw: None,
            kind: "invalid",
            mentions: &["views[0].name", "a/b"],
        },
        Case {
            name: "name with NUL",
            mutate: |_, v| v["views"][1]["name"] = json!("a\u{0}b"),
            raw: None,
            kind: "invalid",
            mentions: &["views[1].name", "NUL"],
        },
        Case {
            name: "name ..",
            mutate: |_, v| v["views"][1]["name"] = json!(".."),
            raw: None,
            kind: "invalid",
            mentions: &["views[1].name"],
        },
        // Files outside the capture folder.
        Case {
            name: "image path climbing out",
            mutate: |d, v| {
                let outside = d.join("../outside-001.png");
                png(&outside, W, H, [1, 2, 3]);
                v["views"][1]["filtered"] = json!("../outside-001.png");
            },
            raw: None,
            kind: "outside",
            mentions: &[
                "capture.json",
                "views[1].filtered",
                "outside the capture folder",
            ],
        },
        Case {
            name: "absolute mesh path",
            mutate: |d, v| {
                let outside = d.join("../outside-mesh.obj");
                std::fs::write(&outside, CUBE_OBJ).unwrap();
                v["mesh"] = json!(outside.canonicalize().unwrap());
            },
            raw: None,
            kind: "outside",
            mentions: &["capture.json", "mesh", "outside the capture folder"],
        },
        Case {
            name: "white reference symlinked out",
            mutate: |d, _| {
                let outside = d.join("../outside-white.png");
                png(&outside, 8, 8, [200, 200, 200]);
                std::fs::remove_file(d.join("white/filtered.png")).unwrap();
                std::os::unix::fs::symlink(
                    outside.canonicalize().unwrap(),
                    d.join("white/filtered.png"),
                )
                .unwrap();
            },
            raw: None,
            kind: "outside",
            mentions: &["capture.json", "white_reference.filtered"],
        },
        Case {
            name: "mesh symlinked to /dev/zero",
            mutate: |d, _| {
                std::fs::remove_file(d.join("mesh.obj")).unwrap();
                std::os::unix::fs::symlink("/dev/zero", d.join("mesh.obj")).unwrap();
            },
            raw: None,
            kind: "outside",
            mentions: &["capture.json", "mesh", "/dev/zero"],
        },
        Case {
            name: "image that is a folder",
            mutate: |_, v| v["views"][0]["unfiltered"] = json!("white"),
            raw: None,
            kind: "io",
            mentions: &["views[0].unfiltered", "not a regular file (a folder)"],
        },
        // Requested sizes, refused before anything is allocated.
        Case {
            name: "huge view",
            mutate: |_, v| {
                v["views"][0]["camera"]["width"] = json!(32768);
                v["views"][0]["camera"]["height"] = json!(32768);
            },
            raw: None,
            kind: "limit",
            mentions: &["capture.json", "views[0].camera", "1073741824", "268435456"],
        },
        Case {
            name: "more views than a model holds",
            mutate: |_, v| {
                let one = v["views"][0].clone();
                let views: Vec<Value> = (0..65_537)
                    .map(|i| {
                        let mut w = one.clone();
                        w["name"] = json!(format!("v{i}"));
                        w
                    })
                    .collect();
                v["views"] = Value::Array(views);
            },
            raw: None,
            kind: "limit",
            mentions: &["capture.json", "65537 views", "65536"],
        },
        Case {
            name: "one face of 200,000 vertices",
            mutate: |d, _| {
                let n = 200_000;
                let mut obj = String::with_capacity(n * 40);
                for k in 0..n {
                    let a = k as f64 / n as f64 * std::f64::consts::TAU;
                    obj.push_str(&format!("v {:.6} {:.6} 0\n", 0.5 * a.cos(), 0.5 * a.sin()));
                }
                obj.push('f');
                for k in 1..=n {
                    obj.push_str(&format!(" {k}"));
                }
                obj.push('\n');
                std::fs::write(d.join("mesh.obj"), obj).unwrap();
            },
            raw: None,
            kind: "limit",
            mentions: &["mesh", "face 0", "200000 vertices", "1024"],
        },
        // What the build would refuse later, refused here with the field.
        Case {
            name: "translation of 1e300",
            mutate: |_, v| v["views"][1]["camera"]["world_to_camera"][0][3] = json!(1e300),
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "views[1].camera.world_to_camera", "f32"],
        },
        Case {
            name: "light intensity beyond f32",
            mutate: |_, v| v["views"][0]["light"]["intensity"] = json!([1e300, 1.0, 1.0]),
            raw: None,
            kind: "invalid",
            mentions: &["views[0].light.intensity[0]", "f32"],
        },
        Case {
            name: "vertex at 1e30",
            mutate: |d, _| {
                std::fs::write(
                    d.join("mesh.obj"),
                    format!("{CUBE_OBJ}v 1e30 1e30 1e30\nf 1 2 9\n"),
                )
                .unwrap()
            },
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "mesh", "quantisation", "vertex 8"],
        },
        Case {
            name: "every image black",
            mutate: |d, _| {
                for n in ["000", "001"] {
                    png(&d.join(format!("unfiltered/{n}.png")), W, H, [0, 0, 0]);
                }
            },
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "views", "nothing usable"],
        },
        Case {
            name: "every light dark",
            mutate: |_, v| {
                for k in 0..2 {
                    v["views"][k]["light"]["intensity"] = json!(0.0);
                }
            },
            raw: None,
            kind: "invalid",
            mentions: &["views", "nothing usable"],
        },
        Case {
            name: "negative background",
            mutate: |_, v| v["background"] = json!([0.1, -0.2, 0.0]),
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "background[1]", "negative"],
        },
        Case {
            name: "background of two channels",
            mutate: |_, v| v["background"] = json!([0.1, 0.2]),
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "background", "3 numbers"],
        },
        Case {
            name: "unknown format",
            mutate: |_, v| v["format"] = json!("wavetex-capture/9"),
            raw: None,
            kind: "unsupported",
            mentions: &["capture.json", "format", "wavetex-capture/9"],
        },
        Case {
            name: "missing image",
            mutate: |d, _| std::fs::remove_file(d.join("filtered/001.png")).unwrap(),
            raw: None,
            kind: "io",
            mentions: &["filtered/001.png", "views[1].filtered", "capture.json"],
        },
        Case {
            name: "unreadable image",
            mutate: |d, _| {
                std::fs::write(d.join("unfiltered/000.png"), b"\x89PNG\r\n\x1a\nbroken").unwrap()
            },
            raw: None,
            kind: "decode",
            mentions: &["unfiltered/000.png", "views[0].unfiltered", "capture.json"],
        },
        Case {
            name: "image size differs from camera",
            mutate: |d, _| png(&d.join("unfiltered/001.png"), W + 1, H, [1, 2, 3]),
            raw: None,
            kind: "invalid",
            mentions: &["unfiltered/001.png", "views[1].unfiltered", "17x16"],
        },
        Case {
            name: "non-rigid world_to_camera",
            mutate: |_, v| v["views"][1]["camera"]["world_to_camera"][0][0] = json!(2.0),
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "views[1].camera.world_to_camera", "rigid"],
        },
        Case {
            name: "bad last row of world_to_camera",
            mutate: |_, v| v["views"][0]["camera"]["world_to_camera"][3][2] = json!(0.5),
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "views[0].camera.world_to_camera[3][2]"],
        },
        Case {
            name: "non-finite world_to_camera (NaN token)",
            mutate: |_, v| v["views"][0]["camera"]["world_to_camera"][1][3] = json!(12345.25),
            raw: Some(("12345.25", "NaN")),
            kind: "invalid",
            mentions: &[
                "capture.json",
                "views[0].camera.world_to_camera[1][3]",
                "finite",
            ],
        },
        Case {
            name: "non-finite world_to_camera (overflow)",
            mutate: |_, v| v["views"][1]["camera"]["world_to_camera"][2][3] = json!(12345.25),
            raw: Some(("12345.25", "1e999")),
            kind: "invalid",
            mentions: &[
                "capture.json",
                "views[1].camera.world_to_camera[2][3]",
                "finite",
            ],
        },
        Case {
            name: "non-positive focal length",
            mutate: |_, v| v["views"][1]["camera"]["fx"] = json!(-2.0),
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "views[1].camera.fx", "positive", "-2"],
        },
        Case {
            name: "zero fy",
            mutate: |_, v| v["views"][0]["camera"]["fy"] = json!(0.0),
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "views[0].camera.fy"],
        },
        Case {
            name: "unknown light type",
            mutate: |_, v| v["views"][0]["light"]["type"] = json!("spot"),
            raw: None,
            kind: "unsupported",
            mentions: &["capture.json", "views[0].light.type", "spot"],
        },
        Case {
            name: "neither white_reference nor filtered_gain",
            mutate: |_, v| {
                v.as_object_mut().unwrap().remove("white_reference");
            },
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "white_reference", "filtered_gain"],
        },
        Case {
            name: "white reference with a zero channel",
            mutate: |d, _| png(&d.join("white/filtered.png"), 8, 8, [150, 0, 140]),
            raw: None,
            kind: "invalid",
            mentions: &["white/filtered.png", "white_reference", "channel g"],
        },
        Case {
            name: "non-positive filtered_gain",
            mutate: |_, v| {
                v.as_object_mut().unwrap().remove("white_reference");
                v["filtered_gain"] = json!([1.0, 0.0, 1.0]);
            },
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "filtered_gain[1]"],
        },
        Case {
            name: "mesh with no valid triangle",
            mutate: |d, _| {
                std::fs::write(d.join("mesh.obj"), "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n").unwrap()
            },
            raw: None,
            kind: "mesh",
            mentions: &["mesh.obj"],
        },
        Case {
            name: "missing mesh",
            mutate: |d, _| std::fs::remove_file(d.join("mesh.obj")).unwrap(),
            raw: None,
            kind: "mesh",
            mentions: &["mesh.obj"],
        },
        Case {
            name: "empty views",
            mutate: |_, v| v["views"] = json!([]),
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "views", "no views"],
        },
        Case {
            name: "missing camera field",
            mutate: |_, v| {
                v["views"][1]["camera"]
                    .as_object_mut()
                    .unwrap()
                    .remove("cx");
            },
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "views[1].camera", "cx"],
        },
        Case {
            name: "wrong matrix shape",
            mutate: |_, v| v["views"][0]["camera"]["world_to_camera"] = json!([[1.0, 0.0, 0.0]]),
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "views[0].camera.world_to_camera"],
        },
        Case {
            name: "point light without position",
            mutate: |_, v| {
                v["views"][1]["light"]
                    .as_object_mut()
                    .unwrap()
                    .remove("position");
            },
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "views[1].light.position"],
        },
        Case {
            name: "duplicate view name",
            mutate: |_, v| v["views"][1]["name"] = json!("000"),
            raw: None,
            kind: "invalid",
            mentions: &["capture.json", "views[1].name"],
        },
        Case {
            name: "unknown encoding",
            mutate: |_, v| v["encoding"] = json!("log"),
            raw: None,
            kind: "unsupported",
            mentions: &["capture.json", "encoding"],
        },
        Case {
            name: "syntax error",
            mutate: |_, _| {},
            raw: Some(("\"views\"", "\"views\" ::")),
            kind: "decode",
            mentions: &["capture.json", "line"],
        },
        Case {
            name: "missing capture.json",
            mutate: |d, _| std::fs::create_dir_all(d.join("capture.json.d")).unwrap(),
            raw: Some(("", "")),
            kind: "io",
            mentions: &["capture.json"],
        },
    ]
}

#[test]
fn valid_synthetic_capture_opens() {
    let dir = tempfile::tempdir().unwrap();
    let v = write_valid(dir.path());
    write_json(dir.path(), &v);
    let c = Capture::open(dir.path()).unwrap();
    assert_eq!(c.views.len(), 2);
    assert_eq!(c.mesh.triangles.len(), 12);
    assert_eq!(c.image_size(), (W, H));
    assert_eq!(c.background, [0.0; 3], "black when not declared");
    assert!(c.views[1].unfiltered_path.ends_with("unfiltered/001.png"));
    // gain = mean(white unfiltered) / mean(white filtered), in linear units.
    let lin = |v: f64| wavetex_capture::image::srgb_to_linear(v / 255.0);
    let want = [
        lin(200.0) / lin(150.0),
        lin(200.0) / lin(160.0),
        lin(200.0) / lin(140.0),
    ];
    for k in 0..3 {
        assert!(
            (c.gain[k] - want[k]).abs() <= 1e-5 + 1e-5 * want[k],
            "{:?} vs {want:?}",
            c.gain
        );
    }
}

#[test]
fn a_declared_background_is_read() {
    let dir = tempfile::tempdir().unwrap();
    let mut v = write_valid(dir.path());
    v["background"] = json!([0.25, 0.5, 0.0]);
    write_json(dir.path(), &v);
    let c = Capture::open(dir.path()).unwrap();
    assert_eq!(c.background, [0.25, 0.5, 0.0]);
}

#[test]
fn every_bad_input_is_reported_with_file_and_field() {
    let mut failures = Vec::new();
    for case in cases() {
        let dir = tempfile::tempdir().unwrap();
        let mut v = write_valid(dir.path());
        (case.mutate)(dir.path(), &mut v);
        let mut text = serde_json::to_string_pretty(&v).unwrap();
        match case.raw {
            Some(("", "")) => {
                // Case with no capture.json at all.
                text.clear();
            }
            Some((from, to)) => {
                assert!(
                    text.contains(from),
                    "{}: pattern {from:?} not in JSON",
                    case.name
                );
                text = text.replacen(from, to, 1);
            }
            None => {}
        }
        if !text.is_empty() {
            std::fs::write(dir.path().join("capture.json"), text).unwrap();
        }
        let got: Result<Capture, CaptureError> = Capture::open(dir.path());
        match got {
            Ok(_) => failures.push(format!("{}: opened without error", case.name)),
            Err(e) => {
                let msg = e.to_string();
                if e.kind() != case.kind {
                    failures.push(format!(
                        "{}: kind {} (want {}): {msg}",
                        case.name,
                        e.kind(),
                        case.kind
                    ));
                }
                for m in case.mentions {
                    if !msg.contains(m) {
                        failures.push(format!("{}: message lacks {m:?}: {msg}", case.name));
                    }
                }
            }
        }
    }
    assert!(failures.is_empty(), "failures:\n{}", failures.join("\n"));
}
