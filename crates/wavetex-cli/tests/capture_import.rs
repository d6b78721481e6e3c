//! `wavetex capture import` end to end on `../shared/fixtures/spot-12-small` (skipped with a
//! message when `../shared` is absent): the fixture's cameras as a COLMAP text model and as a
//! transforms.json, imported with `--copy`, equal the fixture's within 1e-9 and pass
//! `capture check`; a distorted COLMAP camera is refused naming the file, line and model.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use wavetex_capture::import::{colmap, transforms, Camera};
use wavetex_capture::Capture;

const BIN: &str = env!("CARGO_BIN_EXE_wavetex");

fn wavetex(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run wavetex")
}

fn shared() -> Option<PathBuf> {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared"));
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipping: ../shared not found");
        None
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn import_colmap_and_transforms() {
    let Some(shared) = shared() else { return };
    let fx = shared.join("fixtures/spot-12-small");
    let orig = Capture::open(&fx).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    // COLMAP layout: project/sparse/0, project/images.
    let proj = tmp.path().join("project");
    let model = proj.join("sparse/0");
    std::fs::create_dir_all(&model).unwrap();
    std::fs::create_dir_all(proj.join("images")).unwrap();
    let mut named: Vec<(String, Camera)> = Vec::new();
    for v in &orig.views {
        let n = format!("{}.png", v.name);
        std::fs::copy(fx.join("unfiltered").join(&n), proj.join("images").join(&n)).unwrap();
        named.push((n, v.camera));
    }
    let (ct, it) = colmap::to_text(&named);
    std::fs::write(model.join("cameras.txt"), ct).unwrap();
    std::fs::write(model.join("images.txt"), it).unwrap();
    let tf = proj.join("transforms.json");
    let rel: Vec<(String, Camera)> = named
        .iter()
        .map(|(n, c)| (format!("images/{n}"), *c))
        .collect();
    std::fs::write(&tf, transforms::to_json(&rel).to_string()).unwrap();

    let (mesh, filtered) = (fx.join("mesh.obj"), fx.join("filtered"));
    let (wu, wf) = (
        fx.join("white/unfiltered.png"),
        fx.join("white/filtered.png"),
    );
    let common = [
        "--mesh",
        s(&mesh),
        "--light-position=-1.1,1.9,3.0",
        "--light-intensity",
        "21.888",
        "--filtered-dir",
        s(&filtered),
        "--white-unfiltered",
        s(&wu),
        "--white-filtered",
        s(&wf),
        "--copy",
    ];
    for (k, src) in [["--colmap", s(&model)], ["--transforms", s(&tf)]]
        .iter()
        .enumerate()
    {
        let out = tmp.path().join(format!("cap{k}"));
        let mut args = vec!["capture", "import", src[0], src[1]];
        args.extend(common);
        args.extend(["-o", s(&out)]);
        let o = wavetex(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{args:?}: {err}");
        assert!(String::from_utf8_lossy(&o.stdout).contains("(12 views, 27 files copied)"));
        let o = wavetex(&["capture", "check", s(&out), "--json"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let cap = Capture::open(&out).unwrap();
        for (a, b) in orig.views.iter().zip(&cap.views) {
            let d = (a.camera.world_to_camera.to_homogeneous()
                - b.camera.world_to_camera.to_homogeneous())
            .abs()
            .max()
            .max((a.camera.cx - b.camera.cx).abs())
            .max((a.camera.fx - b.camera.fx).abs());
            assert!(d < 1e-9, "{}: {d:e}", a.name);
            assert_eq!(a.unfiltered.data, b.unfiltered.data);
        }
    }

    // A distorted camera: refused, naming the file, the line and the model.
    std::fs::write(
        model.join("cameras.txt"),
        "# cameras\n1 OPENCV 64 64 119.4 119.4 32 32 -0.02 0 0 0\n",
    )
    .unwrap();
    let mut args = vec!["capture", "import", "--colmap", s(&model)];
    args.extend(common);
    let bad = tmp.path().join("bad");
    args.extend(["-o", s(&bad)]);
    let o = wavetex(&args);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("cameras.txt: line 2: unsupported") && err.contains("model OPENCV"),
        "{err}"
    );
    assert!(!bad.join("capture.json").exists());
}
