//! `wavetex scan cameras`: capture cameras from aligned scans, a calibration and the camera's
//! mount on the range sensor (the paper's section 2.4), and its errors naming the field.

use std::path::Path;
use std::process::{Command, Output};

use nalgebra::{Isometry3, Vector3};
use serde_json::{json, Value};
use wavetex_scan::calibrate::{Calibration, Intrinsics};
use wavetex_scan::io::{isometry_to_matrix, ScanEntry, ScansFile, Sensor, SCANS_FORMAT};
use wavetex_scan::synth::true_pose;

const BIN: &str = env!("CARGO_BIN_EXE_wavetex");

fn wavetex(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run wavetex")
}

fn write(path: &Path, v: &Value) {
    std::fs::write(path, serde_json::to_vec_pretty(v).expect("json")).expect("write");
}

fn degs() -> Vec<f64> {
    (0..12).map(|k| 30.0 * f64::from(k)).collect()
}

fn aligned(missing: Option<usize>) -> ScansFile {
    ScansFile {
        format: SCANS_FORMAT.into(),
        sensor: Sensor {
            width: 200,
            height: 200,
            fx: 348.7,
            fy: 348.7,
            cx: 99.5,
            cy: 99.5,
        },
        scans: degs()
            .iter()
            .enumerate()
            .map(|(k, &d)| {
                let m = isometry_to_matrix(&true_pose(d));
                ScanEntry {
                    file: format!("scans/scan{k:03}.ply"),
                    turntable_deg: d,
                    sensor_to_world_guess: m,
                    sensor_to_world: (missing != Some(k)).then_some(m),
                    residual: None,
                }
            })
            .collect(),
        warnings: Vec::new(),
    }
}

fn calibration(k1: f64) -> Calibration {
    Calibration {
        camera: Intrinsics {
            width: 64,
            height: 48,
            fx: 80.0,
            fy: 81.0,
            cx: 31.5,
            cy: 23.25,
            k1,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
        },
        rmse_px: 0.05,
        images: Vec::new(),
        warnings: Vec::new(),
    }
}

fn mount() -> Isometry3<f64> {
    Isometry3::new(
        Vector3::new(0.1, -0.02, 0.01),
        Vector3::new(0.0, 0.03, 0.01),
    )
}

fn capture(with_deg_1: bool) -> Value {
    let view = |name: &str, deg: Option<f64>| {
        let mut v = json!({
            "name": name,
            "light": {"type": "point", "position": [1.0, 2.0, 3.0], "intensity": [1.0, 1.0, 1.0]},
            "unfiltered": format!("unfiltered/{name}.png"),
            "filtered": format!("filtered/{name}.png"),
        });
        if let Some(d) = deg {
            v["turntable_deg"] = json!(d);
        }
        v
    };
    json!({
        "format": "wavetex-capture/1",
        "mesh": "mesh.obj",
        "encoding": "srgb",
        "white_reference": {"unfiltered": "white/u.png", "filtered": "white/f.png"},
        "views": [
            view("000", Some(30.0)),
            view("001", with_deg_1.then_some(45.0)),
            view("002", Some(200.0)),
        ],
    })
}

struct Files {
    dir: tempfile::TempDir,
}

impl Files {
    fn new() -> Files {
        let dir = tempfile::tempdir().expect("tempdir");
        let f = Files { dir };
        write(
            &f.path("aligned.json"),
            &serde_json::to_value(aligned(None)).expect("aligned"),
        );
        write(
            &f.path("camera.json"),
            &serde_json::to_value(calibration(0.0)).expect("calibration"),
        );
        write(
            &f.path("mount.json"),
            &json!({"camera_from_sensor": isometry_to_matrix(&mount())}),
        );
        std::fs::create_dir(f.path("cap")).expect("capture dir");
        write(&f.path("cap/capture.json"), &capture(true));
        f
    }

    fn path(&self, name: &str) -> std::path::PathBuf {
        self.dir.path().join(name)
    }

    fn run(&self, extra: &[&str]) -> Output {
        let p = |n: &str| self.path(n).to_string_lossy().into_owned();
        let (a, c, m, cap, o) = (
            p("aligned.json"),
            p("camera.json"),
            p("mount.json"),
            p("cap"),
            p("out.json"),
        );
        let mut args = vec![
            "scan",
            "cameras",
            &a,
            "--calibration",
            &c,
            "--mount",
            &m,
            "--capture",
            &cap,
            "-o",
            &o,
        ];
        args.extend_from_slice(extra);
        wavetex(&args)
    }
}

#[test]
fn view_cameras_are_the_library_ones_and_the_rest_is_kept() {
    let f = Files::new();
    let out = f.run(&[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let written: Value =
        serde_json::from_slice(&std::fs::read(f.path("out.json")).expect("output")).expect("json");
    let poses: Vec<_> = degs().iter().map(|&d| true_pose(d)).collect();
    let want = wavetex_scan::relate::capture_cameras(
        &poses,
        &degs(),
        &mount(),
        &calibration(0.0).camera,
        &[30.0, 45.0, 200.0],
    )
    .expect("cameras");
    let views = written["views"].as_array().expect("views");
    assert_eq!(views.len(), 3);
    for (v, w) in views.iter().zip(&want) {
        let cam = &v["camera"];
        assert_eq!(cam["width"], 64);
        assert_eq!(cam["height"], 48);
        for (k, x) in [("fx", w.fx), ("fy", w.fy), ("cx", w.cx), ("cy", w.cy)] {
            assert_eq!(cam[k].as_f64(), Some(x), "{k}");
        }
        let m: [[f64; 4]; 4] =
            serde_json::from_value(cam["world_to_camera"].clone()).expect("matrix");
        let e = isometry_to_matrix(&w.world_to_camera);
        for (a, b) in m.iter().flatten().zip(e.iter().flatten()) {
            assert!((a - b).abs() <= 1e-12, "{m:?} against {e:?}");
        }
        // A camera the capture reader accepts.
        wavetex_geometry::Camera::new(64, 48, w.fx, w.fy, w.cx, w.cy, m).expect("valid camera");
    }
    // View 0 sits at a scanned reading (30 degrees): the aligned pose itself, through the mount.
    let at_scan = mount() * true_pose(30.0).inverse();
    let (r, t) = wavetex_scan::align::pose_difference(&want[0].world_to_camera, &at_scan);
    assert!(r < 1e-9 && t < 1e-12, "{r} {t}");
    // Everything else as read.
    let input = capture(true);
    for k in ["format", "mesh", "encoding", "white_reference"] {
        assert_eq!(written[k], input[k], "{k}");
    }
    for (v, i) in views.iter().zip(input["views"].as_array().expect("views")) {
        for k in ["name", "light", "unfiltered", "filtered", "turntable_deg"] {
            assert_eq!(v[k], i[k], "{k}");
        }
    }
}

#[test]
fn bad_inputs_are_errors_naming_the_field() {
    let stderr = |o: &Output| String::from_utf8_lossy(&o.stderr).into_owned();
    // A scan without an aligned pose.
    let f = Files::new();
    write(
        &f.path("aligned.json"),
        &serde_json::to_value(aligned(Some(3))).expect("aligned"),
    );
    let o = f.run(&[]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("scans[3].sensor_to_world"),
        "{}",
        stderr(&o)
    );
    assert!(!f.path("out.json").exists());
    // A view without its turntable reading.
    let f = Files::new();
    write(&f.path("cap/capture.json"), &capture(false));
    let o = f.run(&[]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("views[1].turntable_deg"),
        "{}",
        stderr(&o)
    );
    // A mount file without the transform, and one that is not rigid.
    let f = Files::new();
    write(&f.path("mount.json"), &json!({"pose": 1}));
    let o = f.run(&[]);
    assert!(
        stderr(&o).contains("camera_from_sensor missing"),
        "{}",
        stderr(&o)
    );
    let mut m = isometry_to_matrix(&mount());
    m[0][0] = 2.0;
    write(&f.path("mount.json"), &json!({ "camera_from_sensor": m }));
    let o = f.run(&[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("camera_from_sensor"), "{}", stderr(&o));
    // A calibration with lens distortion: refused unless the photographs are undistorted.
    let f = Files::new();
    write(
        &f.path("camera.json"),
        &serde_json::to_value(calibration(-0.08)).expect("calibration"),
    );
    let o = f.run(&[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--undistorted"), "{}", stderr(&o));
    let o = f.run(&["--undistorted"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Not a calibration at all.
    let f = Files::new();
    write(&f.path("camera.json"), &json!({"fx": 1}));
    let o = f.run(&[]);
    assert!(stderr(&o).contains("not a calibration"), "{}", stderr(&o));
}
