//! `eval`'s input-view RMSE is an honest score: it equals an independent scoring of what
//! `wavetex render --black` writes, over the masks in the capture folder, within 0.02. (Before the
//! fix, eval composited partly covered pixels over the reference photo itself.)
//!
//! The scoring here reads only files: the rendered PNGs, the capture's photos and its
//! `mask/NAME.png` files, so it shares no code with `eval`.

use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_wavetex");

fn run(args: &[&str]) {
    let out = Command::new(BIN).args(args).output().expect("run wavetex");
    assert!(
        out.status.success(),
        "wavetex {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Pooled 8-bit RMSE of the renders in `renders/NAME.png` against the views' photos over the
/// views' `mask/NAME.png` (object where the mask is at least half scale).
fn independent_rmse(capture: &Path, renders: &Path) -> f64 {
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(capture.join("capture.json")).unwrap())
            .unwrap();
    let (mut se, mut n) = (0.0f64, 0usize);
    for v in json["views"].as_array().unwrap() {
        let name = v["name"].as_str().unwrap();
        let photo = image::open(capture.join(v["unfiltered"].as_str().unwrap()))
            .unwrap()
            .to_rgb8();
        let mask = image::open(capture.join("mask").join(format!("{name}.png")))
            .unwrap()
            .to_luma8();
        let render = image::open(renders.join(format!("{name}.png")))
            .unwrap()
            .to_rgb8();
        assert_eq!(render.dimensions(), photo.dimensions(), "view {name}");
        for (p, m) in mask.pixels().enumerate() {
            if m.0[0] < 128 {
                continue;
            }
            let (x, y) = (p as u32 % photo.width(), p as u32 / photo.width());
            for c in 0..3 {
                let d =
                    f64::from(render.get_pixel(x, y).0[c]) - f64::from(photo.get_pixel(x, y).0[c]);
                se += d * d;
                n += 1;
            }
        }
    }
    assert!(n > 0, "no object pixel in {}", capture.display());
    (se / n as f64).sqrt()
}

/// Builds at `keep`, renders every captured view over black, evaluates at the same keep and
/// returns (eval's input RMSE, the independent RMSE).
fn both_scores(capture: &Path, keep: &str, work: &Path) -> (f64, f64) {
    let model = work.join("model.wtex");
    let renders = work.join("renders");
    let report = work.join("report");
    run(&[
        "build",
        s(capture),
        "-o",
        s(&model),
        "--keep",
        keep,
        "--quiet",
    ]);
    run(&[
        "render",
        s(&model),
        "--views",
        s(&capture.join("capture.json")),
        "-o",
        s(&renders),
        "--black",
    ]);
    run(&[
        "eval",
        s(capture),
        "--keep",
        keep,
        "-o",
        s(&report),
        "--quiet",
    ]);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("report.json")).unwrap())
            .unwrap();
    let eval_rmse = r["points"][0]["input"]["rmse8"].as_f64().expect("rmse8");
    (eval_rmse, independent_rmse(capture, &renders))
}

#[test]
fn eval_scores_a_synthetic_capture_like_render_black() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = tmp.path().join("cap");
    // 8-bit photos so both scorings read the same code values.
    run(&[
        "synth",
        s(&cap),
        "--views",
        "8",
        "--size",
        "40",
        "--eight-bit",
        "--ambient",
        "0.05",
    ]);
    let (e, i) = both_scores(&cap, "5", tmp.path());
    eprintln!("synthetic: eval {e:.4}, independent {i:.4}");
    assert!(
        e > 0.0 && (e - i).abs() <= 0.02,
        "eval {e} vs independent {i}"
    );
}

#[test]
fn eval_scores_spot36_like_render_black() {
    let spot = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/fixtures/spot-36"
    ));
    if !spot.join("capture.json").is_file() {
        eprintln!(
            "skipping: {} not found (the project's shared fixtures sit in ../shared)",
            spot.display()
        );
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (e, i) = both_scores(&spot, "1.15", tmp.path());
    eprintln!("spot-36 keep 1.15: eval {e:.4}, independent {i:.4}");
    assert!(
        e > 0.0 && (e - i).abs() <= 0.02,
        "eval {e} vs independent {i}"
    );
}
