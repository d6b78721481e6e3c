//! Camera-pose import (`wavetex_capture::import`): round trips per format (cameras -> transforms.json
//! / COLMAP text -> cameras, equal within 1e-9), the whole import on the `spot-12-small` fixture
//! (skipped with a message when `../shared` is absent), and malformed inputs.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex_capture::import::{
    colmap, import, transforms, ImportError, ImportParams, LightFrame, Pairing, PoseSource,
};
use wavetex_capture::Capture;
use wavetex_geometry::{Camera, Light};

fn shared() -> Option<PathBuf> {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared"));
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipping: ../shared not found");
        None
    }
}

/// Random cameras (seeded): random rotations, translations, intrinsics.
fn random_cameras(n: usize, seed: u64) -> Vec<(String, Camera)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            let axis = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let rot = UnitQuaternion::from_scaled_axis(axis * rng.random_range(0.1..3.0));
            let t = Translation3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(1.0..5.0),
            );
            let width = rng.random_range(16..2000);
            let height = rng.random_range(16..2000);
            (
                format!("img_{i:03}.png"),
                Camera {
                    width,
                    height,
                    fx: rng.random_range(50.0..3000.0),
                    fy: rng.random_range(50.0..3000.0),
                    cx: rng.random_range(0.0..f64::from(width)),
                    cy: rng.random_range(0.0..f64::from(height)),
                    world_to_camera: Isometry3::from_parts(t, rot),
                },
            )
        })
        .collect()
}

/// Largest absolute difference of intrinsics and world-to-camera matrices.
fn camera_diff(a: &Camera, b: &Camera) -> f64 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let intr = [
        (a.fx - b.fx).abs(),
        (a.fy - b.fy).abs(),
        (a.cx - b.cx).abs(),
        (a.cy - b.cy).abs(),
    ];
    let m = (a.world_to_camera.to_homogeneous() - b.world_to_camera.to_homogeneous())
        .abs()
        .max();
    intr.into_iter().fold(m, f64::max)
}

#[test]
fn transforms_round_trip_within_1e9() {
    let cams = random_cameras(40, 7);
    let text = serde_json::to_string_pretty(&transforms::to_json(&cams)).unwrap();
    let file = Path::new("/virtual/transforms.json");
    let views = transforms::parse(file, Path::new("/virtual"), &text).unwrap();
    assert_eq!(views.len(), cams.len());
    let mut worst = 0.0f64;
    for ((name, c), v) in cams.iter().zip(&views) {
        assert_eq!(v.image, Path::new("/virtual").join(name));
        assert_eq!(format!("{}.png", v.name), *name);
        let d = camera_diff(c, &v.camera);
        assert!(d < 1e-9, "{name}: cameras differ by {d:e}");
        worst = worst.max(d);
    }
    eprintln!("transforms.json round trip: largest camera difference {worst:e}");
}

#[test]
fn colmap_round_trip_within_1e9() {
    let cams = random_cameras(40, 11);
    let (ct, it) = colmap::to_text(&cams);
    let cf = Path::new("/virtual/cameras.txt");
    let intr = colmap::parse_cameras(cf, &ct).unwrap();
    let views = colmap::parse_images(
        Path::new("/virtual/images.txt"),
        &it,
        &intr,
        Path::new("/img"),
    )
    .unwrap();
    assert_eq!(views.len(), cams.len());
    let mut worst = 0.0f64;
    for ((name, c), v) in cams.iter().zip(&views) {
        assert_eq!(v.image, Path::new("/img").join(name));
        let d = camera_diff(c, &v.camera);
        assert!(d < 1e-9, "{name}: cameras differ by {d:e}");
        worst = worst.max(d);
    }
    eprintln!("COLMAP round trip: largest camera difference {worst:e}");
}

/// The OpenGL camera-to-world of transforms.json: a camera at (0, 0, 5) with identity rotation
/// looks along -z toward the origin, which must project to the principal point in front of it.
#[test]
fn transforms_opengl_convention() {
    let text = r#"{"fl_x": 100, "w": 64, "h": 48, "frames": [{"file_path": "a.png",
        "transform_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,5],[0,0,0,1]]}]}"#;
    let v = transforms::parse(Path::new("t.json"), Path::new(""), text).unwrap();
    let c = &v[0].camera;
    assert_eq!((c.fx, c.fy, c.cx, c.cy), (100.0, 100.0, 31.5, 23.5));
    let (u, w, z) = c.project(&Point3::origin()).unwrap();
    assert!((u - 31.5).abs() < 1e-12 && (w - 23.5).abs() < 1e-12 && (z - 5.0).abs() < 1e-12);
    // World +y (OpenGL up) lands above the centre: a smaller image row.
    let (_, up, _) = c.project(&Point3::new(0.0, 1.0, 0.0)).unwrap();
    assert!(up < 23.5, "row {up}");
    assert!((c.center() - Point3::new(0.0, 0.0, 5.0)).norm() < 1e-12);
}

#[test]
fn transforms_camera_angle_fallback() {
    let a: f64 = 0.69111120; // the NeRF synthetic scenes' camera_angle_x
    let text = format!(
        r#"{{"camera_angle_x": {a}, "w": 800, "h": 600, "frames": [{{"file_path": "./train/r_0",
        "transform_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]]}}]}}"#
    );
    let v = transforms::parse(Path::new("t.json"), Path::new("/d"), &text).unwrap();
    let f = 400.0 / (a / 2.0).tan();
    assert!((v[0].camera.fx - f).abs() < 1e-9 && (v[0].camera.fy - f).abs() < 1e-9);
    assert_eq!(v[0].image, Path::new("/d/./train/r_0.png"));
    assert_eq!(v[0].name, "r_0");
}

fn transforms_err(text: &str) -> String {
    let e = transforms::parse(Path::new("/x/transforms.json"), Path::new("/x"), text).unwrap_err();
    let s = e.to_string();
    assert!(s.contains("/x/transforms.json"), "{s}");
    s
}

const POSE: &str = "[[1,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]]";

#[test]
fn transforms_malformed() {
    let s = transforms_err(r#"{"fl_x": 10}"#);
    assert!(s.contains("frames: missing field"), "{s}");
    let s = transforms_err(r#"{"fl_x": 10, "w": 4, "h": 4, "frames": [{"file_path": "a.png"}]}"#);
    assert!(
        s.contains("frames[0].transform_matrix: missing field"),
        "{s}"
    );
    let s = transforms_err(&format!(
        r#"{{"w": 4, "h": 4, "frames": [{{"file_path": "a.png", "transform_matrix": {POSE}}}]}}"#
    ));
    assert!(
        s.contains("frames[0].fl_x") && s.contains("camera_angle_x"),
        "{s}"
    );
    let s = transforms_err(
        r#"{"fl_x": 10, "w": 4, "h": 4, "frames": [{"file_path": "a.png", "transform_matrix": [[2,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]]}]}"#,
    );
    assert!(
        s.contains("frames[0].transform_matrix: not a rigid pose"),
        "{s}"
    );
    let s = transforms_err(
        r#"{"fl_x": 10, "w": 4, "h": 4, "frames": [{"file_path": "a.png", "transform_matrix": [[1,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]]}]}"#,
    );
    assert!(
        s.contains("frames[0].transform_matrix[0]: expected 4 numbers"),
        "{s}"
    );
    let s = transforms_err(&format!(
        r#"{{"fl_x": 10, "w": 4, "h": 4, "k1": 0.01, "frames": [{{"file_path": "a.png", "transform_matrix": {POSE}}}]}}"#
    ));
    assert!(s.contains("k1: unsupported: distortion k1 = 0.01"), "{s}");
    let s = transforms_err(&format!(
        r#"{{"fl_x": 10, "w": 4, "h": 4, "frames": [{{"file_path": "a.png", "p2": -0.5, "transform_matrix": {POSE}}}]}}"#
    ));
    assert!(s.contains("frames[0].p2: unsupported"), "{s}");
    let s = transforms_err(&format!(
        r#"{{"camera_model": "OPENCV_FISHEYE", "fl_x": 10, "w": 4, "h": 4, "frames": [{{"file_path": "a.png", "transform_matrix": {POSE}}}]}}"#
    ));
    assert!(s.contains("camera_model: unsupported"), "{s}");
    let s = transforms_err(&format!(
        r#"{{"fl_x": -3, "w": 4, "h": 4, "frames": [{{"file_path": "a.png", "transform_matrix": {POSE}}}]}}"#
    ));
    assert!(s.contains("focal length must be positive"), "{s}");
    let s = transforms_err(&format!(
        r#"{{"fl_x": 3, "w": 4, "h": 4, "frames": [{{"file_path": "a.png", "transform_matrix": {POSE}}}, {{"file_path": "b/a.jpg", "transform_matrix": {POSE}}}]}}"#
    ));
    assert!(s.contains("\"a\"") && s.contains("unique"), "{s}");
    let s = transforms_err("{\"frames\": [");
    assert!(s.contains("line 1: cannot parse"), "{s}");
    // Zero distortion is a pinhole camera.
    let ok = format!(
        r#"{{"camera_model": "OPENCV", "fl_x": 10, "w": 4, "h": 4, "k1": 0, "p1": 0.0, "frames": [{{"file_path": "a.png", "transform_matrix": {POSE}}}]}}"#
    );
    assert!(transforms::parse(Path::new("t"), Path::new(""), &ok).is_ok());
}

fn colmap_cam_err(text: &str) -> String {
    let e = colmap::parse_cameras(Path::new("/m/cameras.txt"), text).unwrap_err();
    let s = e.to_string();
    assert!(s.contains("/m/cameras.txt"), "{s}");
    s
}

const CAMS: &str = "# comment\n1 PINHOLE 64 48 100 100 32 24\n2 SIMPLE_RADIAL 64 48 100 32 24 0\n";

fn colmap_img_err(text: &str) -> String {
    let cams = colmap::parse_cameras(Path::new("c"), CAMS).unwrap();
    let e =
        colmap::parse_images(Path::new("/m/images.txt"), text, &cams, Path::new("/i")).unwrap_err();
    let s = e.to_string();
    assert!(s.contains("/m/images.txt"), "{s}");
    s
}

#[test]
fn colmap_malformed() {
    let s = colmap_cam_err("# c\n1 OPENCV 64 48 100 100 32 24 0.1 0 0 0\n");
    assert!(
        s.contains("line 2: unsupported") && s.contains("OPENCV") && s.contains("= 0.1"),
        "{s}"
    );
    let s = colmap_cam_err("3 SIMPLE_RADIAL 64 48 100 32 24 -0.02\n");
    assert!(s.contains("line 1") && s.contains("SIMPLE_RADIAL"), "{s}");
    let s = colmap_cam_err("3 OPENCV_FISHEYE 64 48 100 100 32 24 0 0 0 0\n");
    assert!(s.contains("fisheye"), "{s}");
    let s = colmap_cam_err("3 PINHOLE 64 48 100 100 32\n");
    assert!(
        s.contains("line 1: cannot parse") && s.contains("takes 4 parameters"),
        "{s}"
    );
    let s = colmap_cam_err("3 PINHOLE 64 0 100 100 32 24\n");
    assert!(s.contains("HEIGHT"), "{s}");
    let s = colmap_cam_err("3 PINHOLE 64 48 100 nan 32 24\n");
    assert!(s.contains("not a finite number"), "{s}");
    let s = colmap_cam_err("3 WEIRD 64 48 1\n");
    assert!(s.contains("unknown camera model"), "{s}");
    // Zero distortion reads as a pinhole.
    let c = colmap::parse_cameras(Path::new("c"), CAMS).unwrap();
    assert_eq!(
        (c[&2].fx, c[&2].fy, c[&2].cx, c[&2].cy),
        (100.0, 100.0, 31.5, 23.5)
    );

    let s = colmap_img_err("1 0 0 0 0 0 0 1 1 a.png\n\n");
    assert!(
        s.contains("line 1") && s.contains("not a unit quaternion"),
        "{s}"
    );
    let s = colmap_img_err("# x\n1 1 1 1 1 0 0 1 1 a.png\n\n");
    assert!(s.contains("line 2") && s.contains("norm 2"), "{s}");
    let s = colmap_img_err("1 1 0 0 0 0 0 1 9 a.png\n\n");
    assert!(s.contains("CAMERA_ID 9 is not in cameras.txt"), "{s}");
    let s = colmap_img_err("1 1 0 0 0 0 0 1\n");
    assert!(s.contains("line 1: cannot parse"), "{s}");
    let s = colmap_img_err("1 1 0 0 0 x 0 1 1 a.png\n");
    assert!(s.contains("\"x\" is not a finite number"), "{s}");
    // The points line after each image line is skipped, even when it is empty.
    let cams = colmap::parse_cameras(Path::new("c"), CAMS).unwrap();
    let v = colmap::parse_images(
        Path::new("i"),
        "1 1 0 0 0 0 0 1 1 a.png\n\n2 1 0 0 0 0 0 2 2 sub dir/b c.png\n1.0 2.0 -1\n",
        &cams,
        Path::new("/i"),
    )
    .unwrap();
    assert_eq!(v.len(), 2);
    assert_eq!(v[1].image, Path::new("/i/sub dir/b c.png"));
    assert_eq!(v[1].name, "b c");
}

#[test]
fn pairing_rules() {
    let p = Pairing {
        filtered_dir: None,
        rename: Some(("_u".into(), "_f".into())),
    };
    assert_eq!(
        p.filtered(Path::new("/a/x_u_u.png")).unwrap(),
        Path::new("/a/x_u_f.png")
    );
    assert!(p.filtered(Path::new("/a/x.png")).is_err());
    let p = Pairing {
        filtered_dir: Some("/f".into()),
        rename: None,
    };
    assert_eq!(
        p.filtered(Path::new("/a/x.png")).unwrap(),
        Path::new("/f/x.png")
    );
    let p = Pairing {
        filtered_dir: Some("/a".into()),
        rename: None,
    };
    assert!(p.filtered(Path::new("/a/x.png")).is_err());
    assert!(Pairing::default().filtered(Path::new("/a/x.png")).is_err());
}

/// The whole import on the fixture: the fixture's cameras written as transforms.json and as a
/// COLMAP model, imported, opened: cameras equal within 1e-9, lights (given in the camera frame)
/// within 1e-6 (the fixture's matrices carry 9 decimals), images identical.
#[test]
fn fixture_import_round_trip() {
    let Some(shared) = shared() else { return };
    let fx = shared.join("fixtures/spot-12-small");
    let orig = Capture::open(&fx).unwrap();
    let cams: Vec<(String, Camera)> = orig
        .views
        .iter()
        .map(|v| {
            (
                fx.join("unfiltered")
                    .join(format!("{}.png", v.name))
                    .to_string_lossy()
                    .into_owned(),
                v.camera,
            )
        })
        .collect();
    // The fixture's light is fixed to the camera: take it in view 0's camera frame.
    let Light::Point {
        position,
        intensity,
    } = orig.views[0].light
    else {
        panic!("fixture light is not a point light")
    };
    let light = Light::Point {
        position: orig.views[0].camera.to_camera(&position),
        intensity,
    };
    let tmp = tempfile::tempdir().unwrap();
    let tf = tmp.path().join("transforms.json");
    std::fs::write(
        &tf,
        serde_json::to_string(&transforms::to_json(&cams)).unwrap(),
    )
    .unwrap();
    let model = tmp.path().join("sparse");
    std::fs::create_dir_all(&model).unwrap();
    let named: Vec<(String, Camera)> = orig
        .views
        .iter()
        .map(|v| (format!("{}.png", v.name), v.camera))
        .collect();
    let (ct, it) = colmap::to_text(&named);
    std::fs::write(model.join("cameras.txt"), ct).unwrap();
    std::fs::write(model.join("images.txt"), it).unwrap();
    let base = ImportParams {
        mesh: Some(fx.join("mesh.obj")),
        light: Some(light),
        light_frame: LightFrame::Camera,
        pairing: Pairing {
            filtered_dir: Some(fx.join("filtered")),
            rename: None,
        },
        white_reference: Some((
            fx.join("white/unfiltered.png"),
            fx.join("white/filtered.png"),
        )),
        ..ImportParams::default()
    };
    let sources = [
        (PoseSource::Transforms(tf), true),
        (
            PoseSource::Colmap {
                model,
                images: fx.join("unfiltered"),
            },
            false,
        ),
    ];
    for (k, (src, copy)) in sources.iter().enumerate() {
        let out = tmp.path().join(format!("cap{k}"));
        let params = ImportParams {
            copy_files: *copy,
            allow_outside_paths: !*copy,
            ..base.clone()
        };
        let got = import(src, &out, &params).unwrap();
        assert_eq!(got.capture_json, out.join("capture.json"));
        assert_eq!(got.copied.len(), if *copy { 1 + 2 + 2 * 12 } else { 0 });
        let cap = &got.capture;
        let mut worst = 0.0f64;
        assert_eq!(cap.views.len(), orig.views.len());
        for (a, b) in orig.views.iter().zip(&cap.views) {
            assert_eq!(a.name, b.name);
            let d = camera_diff(&a.camera, &b.camera);
            assert!(d < 1e-9, "{src:?} {}: cameras differ by {d:e}", a.name);
            worst = worst.max(d);
            let (Light::Point { position: pa, .. }, Light::Point { position: pb, .. }) =
                (a.light, b.light)
            else {
                panic!("lights")
            };
            assert!((pa - pb).norm() < 1e-6, "{}: light {pa} vs {pb}", a.name);
            assert_eq!(a.unfiltered.data, b.unfiltered.data);
            assert_eq!(
                a.filtered.as_ref().map(|i| &i.data),
                b.filtered.as_ref().map(|i| &i.data)
            );
        }
        assert_eq!(cap.gain, orig.gain);
        eprintln!("fixture import {k}: largest camera difference {worst:e}");
        // The copied capture opens on its own, confined to its folder.
        if *copy {
            Capture::open(&out).unwrap();
        }
    }
    // Files outside the capture folder, not copied, need allow_outside_paths.
    let e = import(
        &sources[1].0,
        &tmp.path().join("cap_outside"),
        &ImportParams {
            allow_outside_paths: false,
            ..base.clone()
        },
    )
    .unwrap_err();
    assert!(matches!(e, ImportError::Outside { .. }), "{e}");
    assert!(
        e.to_string()
            .contains("mesh.obj: lies outside the capture folder")
            && e.to_string().contains("--copy"),
        "{e}"
    );
    // Poses and files already inside the capture folder: relative paths, neither copy nor
    // outside paths needed.
    let inside = tmp.path().join("inside");
    for sub in ["unfiltered", "filtered", "white"] {
        std::fs::create_dir_all(inside.join(sub)).unwrap();
        for e in std::fs::read_dir(fx.join(sub)).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), inside.join(sub).join(e.file_name())).unwrap();
        }
    }
    std::fs::copy(fx.join("mesh.obj"), inside.join("mesh.obj")).unwrap();
    let rel: Vec<(String, Camera)> = named
        .iter()
        .map(|(n, c)| (format!("unfiltered/{n}"), *c))
        .collect();
    let tf = inside.join("transforms.json");
    std::fs::write(
        &tf,
        serde_json::to_string(&transforms::to_json(&rel)).unwrap(),
    )
    .unwrap();
    let params = ImportParams {
        mesh: Some(inside.join("mesh.obj")),
        pairing: Pairing {
            filtered_dir: Some(inside.join("filtered")),
            rename: None,
        },
        white_reference: Some((
            inside.join("white/unfiltered.png"),
            inside.join("white/filtered.png"),
        )),
        ..base.clone()
    };
    let got = import(&PoseSource::Transforms(tf), &inside, &params).unwrap();
    assert!(got.copied.is_empty());
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&got.capture_json).unwrap()).unwrap();
    assert_eq!(doc["mesh"], "mesh.obj");
    assert_eq!(doc["views"][0]["unfiltered"], "unfiltered/000.png");
    assert_eq!(doc["views"][0]["filtered"], "filtered/000.png");
    assert_eq!(doc["white_reference"]["filtered"], "white/filtered.png");
    assert_eq!(got.capture.views.len(), orig.views.len());
}

#[test]
fn import_options_checked_before_reading() {
    let tmp = tempfile::tempdir().unwrap();
    let src = PoseSource::Transforms(tmp.path().join("missing.json"));
    let e = import(&src, tmp.path(), &ImportParams::default()).unwrap_err();
    assert!(e.to_string().contains("no mesh"), "{e}");
    let p = ImportParams {
        mesh: Some("m.obj".into()),
        light: Some(Light::Point {
            position: Point3::new(0.0, 0.0, 0.0),
            intensity: [1.0; 3],
        }),
        filtered_gain: Some([1.0; 3]),
        ..ImportParams::default()
    };
    let e = import(&src, tmp.path(), &p).unwrap_err();
    assert!(
        matches!(e, ImportError::Io { .. }) && e.to_string().contains("missing.json"),
        "{e}"
    );
}
