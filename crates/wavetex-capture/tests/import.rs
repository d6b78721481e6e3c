//! Camera-pose import (`wavetex_capture::import`): round trips per format (cameras -> transforms.json
//! / COLMAP text / COLMAP binary / Metashape XML -> cameras, equal within 1e-9), a hand-written
//! Metashape file in the real layout (`tests/data/metashape_cameras.xml`) checked against values
//! computed by hand, the whole import on the `spot-12-small` fixture (skipped with a message when
//! `../shared` is absent), and malformed inputs (every truncation of a binary COLMAP model,
//! garbage counts, distortion).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex_capture::import::metashape::{self, ChunkTransform};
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

/// The whole import on the fixture: the fixture's cameras written as transforms.json, as COLMAP
/// text and binary models and as a Metashape cameras XML, imported, opened: cameras equal within
/// 1e-9, lights (given in the camera frame) within 1e-6 (the fixture's matrices carry 9
/// decimals), images identical.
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
    let model_bin = tmp.path().join("sparse_bin");
    std::fs::create_dir_all(&model_bin).unwrap();
    let (cb, ib) = colmap::to_binary(&named);
    std::fs::write(model_bin.join("cameras.bin"), cb).unwrap();
    std::fs::write(model_bin.join("images.bin"), ib).unwrap();
    // Metashape labels without an extension, a chunk transform with a scale.
    let labels: Vec<(String, Camera)> = orig
        .views
        .iter()
        .map(|v| (v.name.clone(), v.camera))
        .collect();
    let chunk = ChunkTransform {
        rotation: Rotation3::from_scaled_axis(Vector3::new(-0.3, 0.8, 0.1)),
        translation: Vector3::new(0.5, 1.0, -4.0),
        scale: 1.7,
    };
    let xml = tmp.path().join("cameras.xml");
    std::fs::write(&xml, metashape::to_xml(&labels, Some(&chunk))).unwrap();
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
        (
            PoseSource::Colmap {
                model: model_bin,
                images: fx.join("unfiltered"),
            },
            false,
        ),
        (
            PoseSource::Metashape {
                file: xml,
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

#[test]
fn colmap_binary_round_trip_within_1e9() {
    let cams = random_cameras(40, 17);
    let (cb, ib) = colmap::to_binary(&cams);
    let intr = colmap::parse_cameras_binary(Path::new("/virtual/cameras.bin"), &cb).unwrap();
    let views = colmap::parse_images_binary(
        Path::new("/virtual/images.bin"),
        &ib,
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
    eprintln!("COLMAP binary round trip: largest camera difference {worst:e}");
}

/// Little-endian bytes of a COLMAP binary model, written by hand (independently of
/// `colmap::to_binary`) so that models other than PINHOLE and 2-D points are covered.
#[derive(Default)]
struct Bin(Vec<u8>);

impl Bin {
    fn u32(mut self, v: u32) -> Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u64(mut self, v: u64) -> Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f64s(mut self, v: &[f64]) -> Self {
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
        self
    }
    fn name(mut self, n: &str) -> Self {
        self.0.extend_from_slice(n.as_bytes());
        self.0.push(0);
        self
    }
}

/// The same three cameras and three images as text and as binary (ids, models, 2-D points).
fn colmap_pair() -> (String, String, Vec<u8>, Vec<u8>) {
    let cams_txt = "# cameras\n3 SIMPLE_PINHOLE 64 48 100.5 32.25 24.75\n\
                    7 OPENCV 640 480 500.125 501.5 320.5 240.25 0 0 0 0\n\
                    9 SIMPLE_RADIAL 33 17 40 16.5 8.5 0\n";
    let cams_bin = Bin::default()
        .u64(3)
        .u32(3)
        .u32(0)
        .u64(64)
        .u64(48)
        .f64s(&[100.5, 32.25, 24.75])
        .u32(7)
        .u32(4)
        .u64(640)
        .u64(480)
        .f64s(&[500.125, 501.5, 320.5, 240.25, 0.0, 0.0, 0.0, 0.0])
        .u32(9)
        .u32(2)
        .u64(33)
        .u64(17)
        .f64s(&[40.0, 16.5, 8.5, 0.0]);
    let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.2, 0.9));
    let qq = q.quaternion();
    let poses = [
        ([1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 4.0], 3u32, "a.png"),
        (
            [qq.w, qq.i, qq.j, qq.k],
            [0.5, -1.25, 3.0],
            7,
            "sub/b c.png",
        ),
        ([0.0, 1.0, 0.0, 0.0], [-2.0, 0.125, 6.5], 9, "d.jpg"),
    ];
    let mut imgs_txt = String::from("# images\n");
    let mut imgs_bin = Bin::default().u64(poses.len() as u64);
    for (k, (q, t, cam, name)) in poses.iter().enumerate() {
        imgs_txt.push_str(&format!(
            "{} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {cam} {name}\n1.5 2.5 -1 3.0 4.0 12\n",
            k + 10,
            q[0],
            q[1],
            q[2],
            q[3],
            t[0],
            t[1],
            t[2]
        ));
        imgs_bin = imgs_bin
            .u32(k as u32 + 10)
            .f64s(q)
            .f64s(t)
            .u32(*cam)
            .name(name)
            .u64(2)
            .f64s(&[1.5, 2.5])
            .u64(u64::MAX)
            .f64s(&[3.0, 4.0])
            .u64(12);
    }
    (cams_txt.to_string(), imgs_txt, cams_bin.0, imgs_bin.0)
}

#[test]
fn colmap_binary_and_text_agree() {
    let (ct, it, cb, ib) = colmap_pair();
    let img = Path::new("/i");
    let text = colmap::parse_images(
        Path::new("images.txt"),
        &it,
        &colmap::parse_cameras(Path::new("cameras.txt"), &ct).unwrap(),
        img,
    )
    .unwrap();
    let bin = colmap::parse_images_binary(
        Path::new("images.bin"),
        &ib,
        &colmap::parse_cameras_binary(Path::new("cameras.bin"), &cb).unwrap(),
        img,
    )
    .unwrap();
    assert_eq!(text.len(), 3);
    assert_eq!(text, bin);
    assert_eq!(bin[1].name, "b c");
    assert_eq!(bin[1].image, Path::new("/i/sub/b c.png"));
    let c = &bin[0].camera;
    assert_eq!(
        (c.width, c.height, c.fx, c.fy, c.cx, c.cy),
        (64, 48, 100.5, 100.5, 31.75, 24.25)
    );

    // `read` picks the text files when they exist, else the binary ones.
    let tmp = tempfile::tempdir().unwrap();
    let e = colmap::read(tmp.path(), img).unwrap_err();
    assert!(e.to_string().contains("no COLMAP model here"), "{e}");
    std::fs::write(tmp.path().join("cameras.bin"), &cb).unwrap();
    std::fs::write(tmp.path().join("images.bin"), &ib).unwrap();
    assert_eq!(colmap::read(tmp.path(), img).unwrap(), bin);
    // A text model beside it wins (here a different one, to tell them apart).
    let (ct2, it2) = colmap::to_text(&random_cameras(2, 3));
    std::fs::write(tmp.path().join("cameras.txt"), ct2).unwrap();
    std::fs::write(tmp.path().join("images.txt"), it2).unwrap();
    assert_eq!(colmap::read(tmp.path(), img).unwrap().len(), 2);
    // Half a text model is an error naming the missing file, not a silent fall-back.
    std::fs::remove_file(tmp.path().join("images.txt")).unwrap();
    let e = colmap::read(tmp.path(), img).unwrap_err();
    assert!(e.to_string().contains("images.txt"), "{e}");
}

fn colmap_bin_err(cams: &[u8], imgs: Option<&[u8]>) -> String {
    let e = match imgs {
        None => colmap::parse_cameras_binary(Path::new("/m/cameras.bin"), cams).map(|_| ()),
        Some(i) => {
            let c = colmap::parse_cameras_binary(Path::new("/m/cameras.bin"), cams).unwrap();
            colmap::parse_images_binary(Path::new("/m/images.bin"), i, &c, Path::new("/i"))
                .map(|_| ())
        }
    }
    .unwrap_err();
    let s = e.to_string();
    let file = if imgs.is_some() {
        "/m/images.bin"
    } else {
        "/m/cameras.bin"
    };
    assert!(s.contains(file), "{s}");
    s
}

#[test]
fn colmap_binary_malformed() {
    let (_, _, cb, ib) = colmap_pair();
    // Every truncation of a small model is an error, never a panic.
    for k in 0..cb.len() {
        let s = colmap_bin_err(&cb[..k], None);
        assert!(s.contains("cannot parse"), "cameras.bin cut at {k}: {s}");
    }
    for k in 0..ib.len() {
        let s = colmap_bin_err(&cb, Some(&ib[..k]));
        assert!(s.contains("cannot parse"), "images.bin cut at {k}: {s}");
    }
    // The field being read is named (a count that fits, then a cut record).
    let mut cut = Bin::default()
        .u64(1)
        .u32(1)
        .u32(4)
        .u64(64)
        .u64(48)
        .f64s(&[100.0, 100.0, 32.0, 24.0, 0.0])
        .0;
    cut.extend_from_slice(&[0, 0, 0]);
    let s = colmap_bin_err(&cut, None);
    assert!(
        s.contains("cameras[0].params[5]: cannot parse: truncated"),
        "{s}"
    );
    // Counts far past the bytes left, and a name without its NUL.
    let s = colmap_bin_err(&Bin::default().u64(1 << 63).0, None);
    assert!(
        s.contains("num_cameras") && s.contains("does not fit"),
        "{s}"
    );
    let s = colmap_bin_err(&cb, Some(&Bin::default().u64(1 << 63).0));
    assert!(
        s.contains("num_reg_images") && s.contains("does not fit"),
        "{s}"
    );
    let head = Bin::default()
        .u64(1)
        .u32(1)
        .f64s(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
        .u32(3);
    let mut no_nul = head.0.clone();
    no_nul.extend_from_slice(b"abcdefghijkl");
    let s = colmap_bin_err(&cb, Some(&no_nul));
    assert!(
        s.contains("images[0].name: cannot parse: truncated") && s.contains("no NUL"),
        "{s}"
    );
    let huge_points = Bin(head.0.clone()).name("a.png").u64(1 << 63);
    let s = colmap_bin_err(&cb, Some(&huge_points.0));
    assert!(
        s.contains("images[0].num_points2D") && s.contains("does not fit"),
        "{s}"
    );
    // Trailing bytes, unknown cameras, models and distortion.
    let mut trailing = ib.clone();
    trailing.push(0);
    let s = colmap_bin_err(&cb, Some(&trailing));
    assert!(s.contains("1 bytes after the last record"), "{s}");
    let unknown_cam = Bin(head.0[..head.0.len() - 4].to_vec())
        .u32(5)
        .name("a.png")
        .u64(0);
    let s = colmap_bin_err(&cb, Some(&unknown_cam.0));
    assert!(s.contains("CAMERA_ID 5 is not in cameras.bin"), "{s}");
    let cam = |model: u32, params: &[f64]| {
        Bin::default()
            .u64(1)
            .u32(1)
            .u32(model)
            .u64(64)
            .u64(48)
            .f64s(params)
            .0
    };
    let s = colmap_bin_err(
        &cam(4, &[100.0, 100.0, 32.0, 24.0, 0.1, 0.0, 0.0, 0.0]),
        None,
    );
    assert!(
        s.contains("cameras[0].params: unsupported")
            && s.contains("model OPENCV")
            && s.contains("= 0.1"),
        "{s}"
    );
    let s = colmap_bin_err(
        &cam(5, &[100.0, 100.0, 32.0, 24.0, 0.0, 0.0, 0.0, 0.0]),
        None,
    );
    assert!(s.contains("fisheye"), "{s}");
    let s = colmap_bin_err(&cam(99, &[0.0; 3]), None);
    assert!(s.contains("unknown camera model id 99"), "{s}");
    let s = colmap_bin_err(&cam(u32::MAX, &[0.0; 3]), None);
    assert!(s.contains("unknown camera model id -1"), "{s}");
    let s = colmap_bin_err(&cam(1, &[100.0, f64::NAN, 32.0, 24.0]), None);
    assert!(
        s.contains("cameras[0].params[1]") && s.contains("not a finite number"),
        "{s}"
    );
    let s = colmap_bin_err(
        &Bin::default()
            .u64(1)
            .u32(1)
            .u32(1)
            .u64(0)
            .u64(48)
            .f64s(&[1.0; 4])
            .0,
        None,
    );
    assert!(s.contains("cameras[0].width"), "{s}");
    // Seeded garbage: errors (or, rarely, a model), never a panic.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..2000 {
        let n = rng.random_range(0..200);
        let mut g: Vec<u8> = (0..n).map(|_| rng.random()).collect();
        // Small counts, so the records are actually walked.
        if g.len() >= 8 {
            g[..8].copy_from_slice(&rng.random_range(0u64..4).to_le_bytes());
        }
        let cams = colmap::parse_cameras_binary(Path::new("g"), &g);
        let _ = colmap::parse_images_binary(
            Path::new("g"),
            &g,
            &cams.unwrap_or_default(),
            Path::new("/i"),
        );
    }
}

/// Cameras -> Metashape XML -> cameras within 1e-9, without a chunk transform and with one
/// (rotation, translation, scale 2.75).
#[test]
fn metashape_round_trip_within_1e9() {
    let cams = random_cameras(40, 23);
    let chunk = ChunkTransform {
        rotation: Rotation3::from_scaled_axis(Vector3::new(0.4, -1.1, 0.7)),
        translation: Vector3::new(3.5, -12.25, 7.0),
        scale: 2.75,
    };
    // Chunk rotations of a half turn and near one, where an iterative nearest-rotation from
    // the identity fails to converge.
    let half_turn = ChunkTransform {
        rotation: Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI),
        translation: Vector3::new(-1.0, 2.0, 0.5),
        scale: 1.0,
    };
    let near_half = ChunkTransform {
        rotation: Rotation3::from_scaled_axis(Vector3::new(0.3, 0.2, -0.9).normalize() * 3.1),
        translation: Vector3::zeros(),
        scale: 0.5,
    };
    for transform in [None, Some(&chunk), Some(&half_turn), Some(&near_half)] {
        let xml = metashape::to_xml(&cams, transform);
        if transform == Some(&chunk) {
            assert!(
                xml.contains("<scale locked=\"false\">2.75</scale>"),
                "{xml}"
            );
        }
        let got = metashape::parse(Path::new("/virtual/cameras.xml"), &xml).unwrap();
        assert!(got.skipped.is_empty());
        assert_eq!(got.cameras.len(), cams.len());
        let mut worst = 0.0f64;
        for ((name, c), (label, d)) in cams.iter().zip(&got.cameras) {
            assert_eq!(label, name);
            let diff = camera_diff(c, d);
            assert!(diff < 1e-9, "{name}: cameras differ by {diff:e}");
            worst = worst.max(diff);
        }
        eprintln!(
            "Metashape round trip (chunk transform {}): largest camera difference {worst:e}",
            transform.is_some()
        );
    }
    // With the transform, the cameras' <transform>s are in chunk coordinates: reading them
    // without it gives other poses (the transform is applied, not ignored).
    let xml = metashape::to_xml(&cams, Some(&chunk));
    let start = xml.find("<components").unwrap();
    let end = xml.find("</components>").unwrap() + "</components>".len();
    let without = format!("{}{}", &xml[..start], &xml[end..]).replace(" component_id=\"0\"", "");
    let got = metashape::parse(Path::new("c.xml"), &without).unwrap();
    assert!(camera_diff(&cams[0].1, &got.cameras[0].1) > 0.1);
}

fn metashape_fixture() -> (PathBuf, String) {
    let f = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/metashape_cameras.xml"
    ));
    let text = std::fs::read_to_string(&f).unwrap();
    (f, text)
}

/// The hand-written file in Metashape's layout (sensor with properties, bands, covariance and an
/// adjusted calibration; a component with a similarity, region and partition; cameras with
/// covariances, orientation, reference; a group; an unaligned and a disabled camera): values
/// checked against those computed by hand.
#[test]
fn metashape_real_layout_by_hand() {
    let (file, text) = metashape_fixture();
    let got = metashape::parse(&file, &text).unwrap();
    let labels: Vec<&str> = got.cameras.iter().map(|(l, _)| l.as_str()).collect();
    assert_eq!(labels, ["IMG_0001", "IMG_0002.JPG", "IMG_0005"]);
    assert_eq!(got.skipped.len(), 2, "{:?}", got.skipped);
    assert!(
        got.skipped[0]
            .contains("metashape_cameras.xml: camera[id=2] (\"IMG_0003\"): skipped: not aligned"),
        "{:?}",
        got.skipped
    );
    assert!(
        got.skipped[1].contains("camera[id=3] (\"IMG_0004\"): skipped: disabled"),
        "{:?}",
        got.skipped
    );
    // Calibration: w 640, h 480, f 800, cx 3.25, cy -2.5, b1 1.5.
    // fx = f + b1 = 801.5, fy = f = 800, cx = 640/2 + 3.25 - 0.5 = 322.75,
    // cy = 480/2 - 2.5 - 0.5 = 237.
    let c = &got.cameras[0].1;
    assert_eq!(
        (c.width, c.height, c.fx, c.fy, c.cx, c.cy),
        (640, 480, 801.5, 800.0, 322.75, 237.0)
    );
    // Component: rotation 90 degrees about z, translation (10, 20, 30), scale 2. Camera 0 sits
    // at (1, 2, 3) in the chunk, unrotated: centre 2 (-2, 1, 3) + (10, 20, 30) = (6, 22, 36).
    assert!((c.center() - Point3::new(6.0, 22.0, 36.0)).norm() < 1e-12);
    // Its optical axis is the chunk's z, the world's z: 5 ahead lands on the principal point,
    // and the camera's x axis (chunk x, world y) to the right.
    let (u, v, z) = c.project(&Point3::new(6.0, 22.0, 41.0)).unwrap();
    assert!((u - 322.75).abs() < 1e-9 && (v - 237.0).abs() < 1e-9 && (z - 5.0).abs() < 1e-12);
    let (u, v, _) = c.project(&Point3::new(6.0, 23.0, 41.0)).unwrap();
    assert!((u - (322.75 + 801.5 / 5.0)).abs() < 1e-9 && (v - 237.0).abs() < 1e-9);
    // Camera 1: at the chunk origin, turned 180 degrees about x: centre (10, 20, 30), looking
    // down the world's -z.
    let c1 = &got.cameras[1].1;
    assert!((c1.center() - Point3::new(10.0, 20.0, 30.0)).norm() < 1e-12);
    let (u, v, z) = c1.project(&Point3::new(10.0, 20.0, 27.0)).unwrap();
    assert!((u - 322.75).abs() < 1e-9 && (v - 237.0).abs() < 1e-9 && (z - 3.0).abs() < 1e-12);
    // Camera 4 (in a group): 90 degrees about y at (-2, 0, 0): centre 2 (0, -2, 0) + (10, 20, 30)
    // = (10, 16, 30); its axis, chunk x, is world y.
    let c4 = &got.cameras[2].1;
    assert!((c4.center() - Point3::new(10.0, 16.0, 30.0)).norm() < 1e-12);
    let (u, v, z) = c4.project(&Point3::new(10.0, 17.0, 30.0)).unwrap();
    assert!((u - 322.75).abs() < 1e-9 && (v - 237.0).abs() < 1e-9 && (z - 1.0).abs() < 1e-12);

    // Reading finds the images: labels with or without an extension, either case, in the
    // images/ folder beside the file by default.
    let tmp = tempfile::tempdir().unwrap();
    let xml = tmp.path().join("cameras.xml");
    std::fs::write(&xml, &text).unwrap();
    assert_eq!(metashape::default_images(&xml), tmp.path());
    let images = tmp.path().join("images");
    std::fs::create_dir(&images).unwrap();
    assert_eq!(metashape::default_images(&xml), images);
    for f in [
        "IMG_0001.jpg",
        "IMG_0002.JPG",
        "IMG_0005.TIF",
        "IMG_0001.png.txt",
    ] {
        std::fs::write(images.join(f), b"").unwrap();
    }
    let (views, skipped) = metashape::read(&xml, &images).unwrap();
    assert_eq!(skipped.len(), 2);
    let names: Vec<&str> = views.iter().map(|v| v.name.as_str()).collect();
    assert_eq!(names, ["IMG_0001", "IMG_0002", "IMG_0005"]);
    assert_eq!(views[0].image, images.join("IMG_0001.jpg"));
    assert_eq!(views[2].image, images.join("IMG_0005.TIF"));
    assert_eq!(views[0].camera, got.cameras[0].1);
    std::fs::remove_file(images.join("IMG_0005.TIF")).unwrap();
    let e = metashape::read(&xml, &images).unwrap_err().to_string();
    assert!(
        e.contains("cameras.xml: camera \"IMG_0005\": image not found")
            && e.contains("IMG_0005 with .png, .jpg"),
        "{e}"
    );
    // Every camera skipped: no views.
    let none = text
        .replace("enabled=\"false\"", "")
        .replace("<camera id=\"", "<camera enabled=\"0\" id=\"");
    std::fs::write(&xml, none).unwrap();
    let e = metashape::read(&xml, &images).unwrap_err().to_string();
    assert!(e.contains("no views"), "{e}");
}

fn metashape_err(text: &str) -> String {
    let e = metashape::parse(Path::new("/x/cameras.xml"), text).unwrap_err();
    let s = e.to_string();
    assert!(s.contains("/x/cameras.xml"), "{s}");
    s
}

#[test]
fn metashape_refusals() {
    let (_, text) = metashape_fixture();
    let edit = |from: &str, to: &str| {
        assert!(text.contains(from), "{from}");
        text.replacen(from, to, 1)
    };
    // Distortion and skew: refused naming the sensor and the field.
    let s = metashape_err(&edit("<k1>0</k1>", "<k1>-0.021</k1>"));
    assert!(
        s.contains("sensor[id=0]/calibration/k1 (line 23): unsupported: distortion k1 = -0.021"),
        "{s}"
    );
    let s = metashape_err(&edit("<b1>1.5</b1>", "<b1>1.5</b1><b2>0.3</b2>"));
    assert!(
        s.contains("sensor[id=0]/calibration/b2") && s.contains("unsupported: skew b2 = 0.3"),
        "{s}"
    );
    let s = metashape_err(&edit("<p1>0</p1>", "<p1>0</p1><p4>1e-5</p4>"));
    assert!(
        s.contains("calibration/p4") && s.contains("p4 = 0.00001"),
        "{s}"
    );
    let s = metashape_err(&edit("type=\"frame\">", "type=\"fisheye\">"));
    assert!(
        s.contains("sensor[id=0]/@type") && s.contains("unsupported"),
        "{s}"
    );
    // Zero skew and distortion are a pinhole camera.
    assert!(metashape::parse(
        Path::new("c"),
        &edit("<k1>0</k1>", "<k1>0</k1><b2>0</b2><k4>0.0</k4>")
    )
    .is_ok());
    // A calibration missing, or only an initial one (used then).
    let initial = edit("class=\"adjusted\"", "class=\"initial\"");
    assert_eq!(
        metashape::parse(Path::new("c"), &initial)
            .unwrap()
            .cameras
            .len(),
        3
    );
    let start = text.find("<calibration").unwrap();
    let end = text.find("</calibration>").unwrap() + "</calibration>".len();
    let s = metashape_err(&format!("{}{}", &text[..start], &text[end..]));
    assert!(
        s.contains("sensor[id=0]/calibration") && s.contains("no calibration"),
        "{s}"
    );
    // Poses.
    let s = metashape_err(&edit(
        "1 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1",
        "1 0 0 1 0 1 0 2 0 0 1 3 0 0 0",
    ));
    assert!(
        s.contains("camera[id=0]/transform (line 55): expected 16 numbers, got 15"),
        "{s}"
    );
    let s = metashape_err(&edit(
        "1 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1",
        "1 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1 7",
    ));
    assert!(s.contains("expected 16 numbers, got more"), "{s}");
    let s = metashape_err(&edit(
        "1 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1",
        "2 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1",
    ));
    assert!(
        s.contains("camera[id=0]/transform") && s.contains("not a rigid pose"),
        "{s}"
    );
    let s = metashape_err(&edit(
        "1 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1",
        "1 0 0 1 0 1 0 2 0 0 1 3 0 0 1 1",
    ));
    assert!(s.contains("last row must be 0 0 0 1"), "{s}");
    let s = metashape_err(&edit("0 0 1 -2 0 1", "0 0 1 nan 0 1"));
    assert!(
        s.contains("camera[id=4]/transform") && s.contains("\"nan\" is not a finite number"),
        "{s}"
    );
    let s = metashape_err(&edit(
        "<scale locked=\"true\">2</scale>",
        "<scale>0</scale>",
    ));
    assert!(
        s.contains("component[id=0]/transform/scale") && s.contains("must be positive"),
        "{s}"
    );
    let s = metashape_err(&edit("0 -1 0 1 0 0 0 0 1", "0 -1 0 1 0 0 0 0 -1"));
    assert!(
        s.contains("component[id=0]/transform/rotation") && s.contains("not a rigid pose"),
        "{s}"
    );
    // References that do not resolve, attributes that do not parse, the document itself.
    let s = metashape_err(&edit(
        "sensor_id=\"0\" component_id=\"0\" label=\"IMG_0001\"",
        "sensor_id=\"7\" component_id=\"0\" label=\"IMG_0001\"",
    ));
    assert!(
        s.contains("camera[id=0]/@sensor_id") && s.contains("sensor 7 is not in <sensors>"),
        "{s}"
    );
    let s = metashape_err(&edit(
        "component_id=\"0\" label=\"IMG_0001\"",
        "component_id=\"4\" label=\"IMG_0001\"",
    ));
    assert!(s.contains("component 4 is not in <components>"), "{s}");
    let s = metashape_err(&edit(
        "\"IMG_0004\" enabled=\"false\"",
        "\"IMG_0004\" enabled=\"maybe\"",
    ));
    assert!(
        s.contains("camera[id=3]/@enabled") && s.contains("\"maybe\""),
        "{s}"
    );
    let s = metashape_err(&edit(
        "<resolution width=\"640\" height=\"480\"/>\n        <property",
        "<resolution width=\"640\" height=\"479\"/>\n        <property",
    ));
    assert!(s.contains("differs from the sensor's 640x479"), "{s}");
    let s = metashape_err(&edit(
        "<calibration type=\"frame\" class=\"adjusted\">\n          <resolution width=\"640\"",
        "<calibration type=\"frame\" class=\"adjusted\">\n          <resolution width=\"-640\"",
    ));
    assert!(
        s.contains("calibration/resolution/@width") && s.contains("\"-640\""),
        "{s}"
    );
    let s = metashape_err(&text[..text.len() / 2]);
    assert!(s.contains("cannot parse"), "{s}");
    let s = metashape_err("<?xml version=\"1.0\"?><cameras/>");
    assert!(s.contains("root element <document>"), "{s}");
    let s = metashape_err("<document><chunk/><chunk/></document>");
    assert!(s.contains("2 chunks"), "{s}");
    let s = metashape_err("<!DOCTYPE d [<!ENTITY a \"aaaa\">]><document/>");
    assert!(s.contains("cannot parse"), "{s}");
    // An old file: the chunk's own <transform>, no components.
    let old = "<document version=\"1.2.0\"><chunk><sensors><sensor id=\"0\"><resolution width=\"4\" height=\"2\"/>\
               <calibration><f>10</f></calibration></sensor></sensors><cameras>\
               <camera id=\"0\" sensor_id=\"0\" label=\"a\"><transform>1 0 0 0 0 1 0 0 0 0 1 1 0 0 0 1</transform></camera>\
               </cameras><transform><translation>0 0 5</translation><scale>3</scale></transform></chunk></document>";
    let got = metashape::parse(Path::new("c"), old).unwrap();
    let c = &got.cameras[0].1;
    assert_eq!((c.fx, c.fy, c.cx, c.cy), (10.0, 10.0, 1.5, 0.5));
    assert!((c.center() - Point3::new(0.0, 0.0, 8.0)).norm() < 1e-12);
}
