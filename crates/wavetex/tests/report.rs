//! Tests of the evaluation report writer (`wavetex::report`).
//!
//! The reports written here use MADE-UP TEST INPUTS: the numbers in `made_up_report` are not
//! measurements of anything, they only exercise the writer. Images are generated from a seeded
//! RNG.

use std::collections::BTreeMap;
use std::path::Path;

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex::report::{
    psnr_from_rmse8, rmse8, try_rmse8, write_report, ComponentRmse, EvalPoint, EvalReport,
    ImageScore, ReferencePoint, ReportError, ReportImages, Rgb8Image, ViewImages, PSNR_CAP_DB,
};

/// MADE-UP TEST INPUT: plausible-looking numbers, not measurements.
fn made_up_report() -> EvalReport {
    let keeps = [0.4, 2.0, 10.0, 26.0, 50.0, 100.0];
    let points = keeps
        .iter()
        .enumerate()
        .map(|(i, &keep)| {
            let bytes = 2_000 + 9_000 * i as u64 * (i as u64 + 1);
            let input_rmse = 9.0 / (1.0 + i as f64);
            EvalPoint {
                keep,
                bytes,
                ratio: 4_000_000.0 / bytes as f64,
                bits_per_coefficient: 3.0 + 0.25 * i as f64,
                residual_rmse: ComponentRmse {
                    diffuse: 6.0 / (1.0 + i as f64),
                    specular: 11.0 / (1.0 + 2.0 * i as f64),
                },
                input: ImageScore::from_rmse8(input_rmse),
                heldout: if i % 2 == 0 {
                    Some(ImageScore::from_rmse8(input_rmse * 1.3))
                } else {
                    None
                },
                heldout_novel: None,
                heldout_relit: None,
                residual_rmse_coded: Some(1.0 / (1.0 + i as f64)),
                seconds: BTreeMap::from([
                    ("build".to_string(), 1.5 + i as f64),
                    ("render".to_string(), 0.25),
                ]),
                sections: BTreeMap::from([
                    ("header".to_string(), 64),
                    ("coefficients".to_string(), bytes - 64),
                ]),
            }
        })
        .collect();
    EvalReport {
        capture: "made-up/test-capture <&>".into(),
        summary: serde_json::json!({"views": 12, "image": [64, 48], "note": "TEST INPUT"}),
        warnings: vec!["made-up/capture.json: views[3].filtered: a <warning> for the test".into()],
        model_only: Some(ImageScore::from_rmse8(14.0)),
        model_only_novel: None,
        model_only_relit: None,
        points,
        reference: vec![
            ReferencePoint {
                label: "made-up codec".into(),
                bytes: 5_000,
                rmse8: 12.0,
            },
            ReferencePoint {
                label: "made-up codec".into(),
                bytes: 60_000,
                rmse8: 4.0,
            },
        ],
        codecs: vec![],
    }
}

/// A smooth gradient with seeded noise.
fn gen_image(rng: &mut ChaCha8Rng, w: u32, h: u32) -> Rgb8Image {
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let base = [x * 255 / w.max(1), y * 255 / h.max(1), 128];
            for b in base {
                let n: i32 = rng.random_range(-20..=20);
                data.push((b as i32 + n).clamp(0, 255) as u8);
            }
        }
    }
    Rgb8Image {
        width: w,
        height: h,
        data,
    }
}

fn made_up_images(seed: u64, w: u32, h: u32, keeps: &[f64]) -> ReportImages {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let views = ["view 0", "heldout/7"]
        .iter()
        .map(|name| ViewImages {
            name: name.to_string(),
            input: gen_image(&mut rng, w, h),
            model_only: gen_image(&mut rng, w, h),
            wavelet_texture: gen_image(&mut rng, w, h),
            per_keep: keeps
                .iter()
                .map(|&k| (k, gen_image(&mut rng, w, h)))
                .collect(),
            mask: Vec::new(),
        })
        .collect();
    ReportImages { views }
}

fn decode_png(path: &Path) -> image::RgbImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{} does not decode: {e}", path.display()))
        .to_rgb8()
}

#[test]
fn writes_every_file_and_json_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("nested").join("report");
    let report = made_up_report();
    let keeps: Vec<f64> = report.points.iter().map(|p| p.keep).collect();
    let images = made_up_images(7, 64, 48, &keeps);
    let files = write_report(&out, &report, &images).unwrap();

    assert_eq!(files.plots.len(), 4);
    assert_eq!(files.grids.len(), 4, "fig10 and fig12 for two views");
    for path in files.all() {
        assert!(
            path.starts_with(&out),
            "{} outside the report dir",
            path.display()
        );
        let meta = std::fs::metadata(&path).unwrap();
        assert!(meta.len() > 0, "{} is empty", path.display());
        if path.extension().is_some_and(|e| e == "png") {
            let img = decode_png(&path);
            assert!(img.width() >= 256 && img.height() >= 100);
        }
    }
    for name in [
        "residual_rmse.png",
        "residual_rmse.svg",
        "psnr_bytes.png",
        "psnr_bytes.svg",
    ] {
        assert!(out.join(name).is_file(), "{name} missing");
    }
    let plot = decode_png(&out.join("residual_rmse.png"));
    assert_eq!((plot.width(), plot.height()), (900, 560));
    let svg = std::fs::read_to_string(out.join("psnr_bytes.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("made-up codec"));

    // No temporary left behind.
    for entry in std::fs::read_dir(&out).unwrap() {
        let name = entry.unwrap().file_name();
        assert!(
            !name.to_string_lossy().starts_with(".wavetex-tmp"),
            "{name:?} left behind"
        );
    }

    let text = std::fs::read_to_string(&files.json).unwrap();
    let back: EvalReport = serde_json::from_str(&text).unwrap();
    assert_eq!(back, report);
    // Stable key names of the public contract.
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let p0 = &v["points"][0];
    for key in [
        "keep",
        "bytes",
        "ratio",
        "bits_per_coefficient",
        "residual_rmse",
        "input",
        "heldout",
        "seconds",
        "sections",
    ] {
        assert!(p0.get(key).is_some(), "points[0].{key} missing");
    }
    assert!(p0["residual_rmse"]["diffuse"].is_f64());
    assert!(p0["input"]["psnr"].is_f64());
    assert!(v["points"][1]["heldout"].is_null());

    let html = std::fs::read_to_string(&files.index).unwrap();
    for path in files.plots.iter().chain(&files.grids) {
        let name = path.file_name().unwrap().to_str().unwrap();
        assert!(
            html.contains(&format!("\"{name}\"")),
            "index.html lacks {name}"
        );
    }
    assert!(html.contains("report.json"));
    assert!(
        html.contains("made-up/test-capture &lt;&amp;&gt;"),
        "capture not escaped"
    );
    assert!(!html.contains("test-capture <&>"));
    assert!(
        html.contains("views[3].filtered: a &lt;warning&gt; for the test"),
        "capture warning missing or not escaped"
    );
    assert_eq!(v["warnings"][0], report.warnings[0].as_str());
    // Every point appears in the table with its byte count.
    for p in &report.points {
        assert!(html.contains(&format!("<td>{}</td>", p.bytes)));
    }
}

#[test]
fn grids_upscale_by_integer_factor_and_keep_pixels() {
    // Each source image is one distinctive colour (unequal channels, so anti-aliased black
    // text on white can never produce it); nearest upscaling by 2 must yield exactly 4 output
    // pixels per source pixel of that colour.
    let w = 128;
    let h = 96;
    let colours: [[u8; 3]; 5] = [
        [1, 2, 3],
        [200, 10, 30],
        [5, 150, 60],
        [90, 20, 240],
        [7, 8, 9],
    ];
    let view = ViewImages {
        name: "solid".into(),
        model_only: Rgb8Image::filled(w, h, colours[0]),
        wavelet_texture: Rgb8Image::filled(w, h, colours[1]),
        input: Rgb8Image::filled(w, h, colours[2]),
        per_keep: vec![
            (2.0, Rgb8Image::filled(w, h, colours[3])),
            (50.0, Rgb8Image::filled(w, h, colours[4])),
        ],
        mask: Vec::new(),
    };
    let report = made_up_report();
    let dir = tempfile::tempdir().unwrap();
    let files = write_report(dir.path(), &report, &ReportImages { views: vec![view] }).unwrap();
    let count = |img: &image::RgbImage, c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
    let expected = (w * h * 4) as usize;

    let fig10 = decode_png(&dir.path().join("fig10_solid.png"));
    for c in &colours[..3] {
        assert_eq!(count(&fig10, *c), expected, "colour {c:?} in fig10");
    }
    let fig12 = decode_png(&dir.path().join("fig12_solid.png"));
    for c in &colours[2..] {
        assert_eq!(count(&fig12, *c), expected, "colour {c:?} in fig12");
    }
    // The fourth panel: |Wavelet-Texture - input| x 4, clamped.
    let diff = std::array::from_fn(|c| {
        ((u32::from(colours[1][c].abs_diff(colours[2][c])) * 4).min(255)) as u8
    });
    assert_eq!(count(&fig10, diff), expected, "difference panel {diff:?}");
    assert!(fig10.width() >= 4 * 256);
    assert_eq!(files.grids.len(), 2);
}

#[test]
fn output_is_deterministic() {
    let report = made_up_report();
    let images = made_up_images(11, 40, 40, &[2.0, 10.0]);
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let fa = write_report(a.path(), &report, &images).unwrap();
    // Write twice into b: replacing existing files must work too.
    write_report(b.path(), &report, &images).unwrap();
    let fb = write_report(b.path(), &report, &images).unwrap();
    assert_eq!(fa.all().len(), fb.all().len());
    for (pa, pb) in fa.all().iter().zip(fb.all()) {
        assert_eq!(pa.file_name(), pb.file_name());
        assert_eq!(std::fs::read(pa).unwrap(), std::fs::read(&pb).unwrap());
    }
}

#[test]
fn empty_report_still_writes_plots_and_page() {
    let report = EvalReport {
        capture: "empty".into(),
        summary: serde_json::Value::Null,
        warnings: vec![],
        model_only: None,
        model_only_novel: None,
        model_only_relit: None,
        points: vec![],
        reference: vec![],
        codecs: vec![],
    };
    let dir = tempfile::tempdir().unwrap();
    let files = write_report(dir.path(), &report, &ReportImages::default()).unwrap();
    assert_eq!(files.plots.len(), 4);
    assert!(files.grids.is_empty());
    for p in files.all() {
        assert!(std::fs::metadata(&p).unwrap().len() > 0);
    }
}

#[test]
fn non_finite_and_zero_values_do_not_break_plots() {
    let mut report = made_up_report();
    report.points[0].keep = 0.0; // cannot sit on a log axis
    report.points[1].residual_rmse.specular = f64::INFINITY;
    report.points[2].input = ImageScore::from_rmse8(0.0); // 99 dB cap
    report.points[3].bytes = 0;
    let dir = tempfile::tempdir().unwrap();
    // JSON cannot hold infinity; the writer must still not panic and report the files.
    let files = write_report(dir.path(), &report, &ReportImages::default()).unwrap();
    assert!(decode_png(&files.plots[0]).width() == 900);
}

#[test]
fn bad_image_buffers_are_errors_not_panics() {
    let report = made_up_report();
    let mut images = made_up_images(3, 32, 32, &[2.0]);
    images.views[0].input.data.truncate(10);
    let dir = tempfile::tempdir().unwrap();
    match write_report(dir.path(), &report, &images) {
        Err(ReportError::InvalidInput { what, .. }) => assert!(what.contains("views[0]"), "{what}"),
        other => panic!("expected InvalidInput, got {other:?}"),
    }
    let mut images = made_up_images(3, 32, 32, &[2.0]);
    images.views[1].per_keep[0].1 = Rgb8Image {
        width: 0,
        height: 0,
        data: vec![],
    };
    assert!(matches!(
        write_report(dir.path(), &report, &images),
        Err(ReportError::InvalidInput { .. })
    ));
}

#[test]
fn view_names_are_sanitised_and_unique() {
    let report = made_up_report();
    let mut images = made_up_images(5, 16, 16, &[]);
    images.views[0].name = "../../escape me".into();
    images.views[1].name = "../../escape_me".into();
    let dir = tempfile::tempdir().unwrap();
    let files = write_report(dir.path(), &report, &images).unwrap();
    let names: Vec<String> = files
        .grids
        .iter()
        .map(|p| {
            assert_eq!(p.parent().unwrap(), dir.path());
            p.file_name().unwrap().to_string_lossy().into_owned()
        })
        .collect();
    // No per-keep images: only fig10 per view.
    assert_eq!(
        names,
        ["fig10_______escape_me.png", "fig10_______escape_me_2.png"]
    );
}

#[test]
fn rmse_on_known_images() {
    let a = Rgb8Image::filled(4, 3, [10, 20, 30]);
    let b = Rgb8Image::filled(4, 3, [13, 24, 30]);
    // Per pixel squared errors 9 + 16 + 0 over 3 channels: sqrt(25 / 3).
    let expected = (25.0f64 / 3.0).sqrt();
    assert!((rmse8(&a, &b, None) - expected).abs() <= 1e-12 * expected);
    assert_eq!(rmse8(&a, &a, None), 0.0);

    // One pixel differs by 255 in every channel, masked in or out.
    let mut c = a.clone();
    c.data[0..3].copy_from_slice(&[255, 255, 255]);
    let d = [245.0f64, 235.0, 225.0];
    let one = ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) / 36.0).sqrt();
    assert!((rmse8(&a, &c, None) - one).abs() <= 1e-12 * one);
    let mut mask = vec![true; 12];
    mask[0] = false;
    assert_eq!(rmse8(&a, &c, Some(&mask)), 0.0);
    let mut only = vec![false; 12];
    only[0] = true;
    let only_rmse = ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) / 3.0).sqrt();
    assert!((rmse8(&a, &c, Some(&only)) - only_rmse).abs() <= 1e-12 * only_rmse);
}

#[test]
fn rmse_rejects_inconsistent_inputs() {
    let a = Rgb8Image::filled(4, 3, [0, 0, 0]);
    let b = Rgb8Image::filled(3, 4, [0, 0, 0]);
    assert!(rmse8(&a, &b, None).is_nan());
    assert!(try_rmse8(&a, &b, None).is_err());
    assert!(try_rmse8(&a, &a, Some(&[true; 5])).is_err());
    assert!(try_rmse8(&a, &a, Some(&[false; 12])).is_err(), "empty mask");
    let bad = Rgb8Image {
        width: 4,
        height: 3,
        data: vec![0; 35],
    };
    assert!(try_rmse8(&a, &bad, None).is_err());
}

#[test]
fn psnr_values() {
    let tol = |x: f64, y: f64| (x - y).abs() <= 1e-9 + 1e-12 * y.abs();
    assert!(tol(psnr_from_rmse8(255.0), 0.0));
    assert!(tol(psnr_from_rmse8(25.5), 20.0));
    assert!(tol(psnr_from_rmse8(2.55), 40.0));
    assert_eq!(psnr_from_rmse8(0.0), PSNR_CAP_DB);
    assert_eq!(psnr_from_rmse8(1e-300), PSNR_CAP_DB);
    assert!(psnr_from_rmse8(f64::NAN).is_nan());
    let s = ImageScore::from_rmse8(25.5);
    assert!(tol(s.psnr, 20.0) && s.rmse8 == 25.5);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// rmse8 equals a direct floating-point evaluation and is symmetric.
    #[test]
    fn rmse_matches_direct_formula(seed in any::<u64>(), w in 1u32..12, h in 1u32..12) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let a = gen_image(&mut rng, w, h);
        let b = gen_image(&mut rng, w, h);
        let mask: Vec<bool> = (0..w * h).map(|_| rng.random_bool(0.7)).collect();
        let mut sum = 0.0f64;
        let mut n = 0usize;
        for (i, &selected) in mask.iter().enumerate() {
            if !selected {
                continue;
            }
            for c in 0..3 {
                let d = f64::from(a.data[i * 3 + c]) - f64::from(b.data[i * 3 + c]);
                sum += d * d;
                n += 1;
            }
        }
        let got = rmse8(&a, &b, Some(&mask));
        if n == 0 {
            prop_assert!(got.is_nan());
        } else {
            let want = (sum / n as f64).sqrt();
            prop_assert!((got - want).abs() <= 1e-12 + 1e-12 * want);
            prop_assert_eq!(got, rmse8(&b, &a, Some(&mask)));
        }
    }
}

/// The PSNR plot draws the novel and the relit views as two curves (not one held-out curve)
/// when the report has them apart, and labels every point of the input curve with its keep.
#[test]
fn the_psnr_plot_splits_novel_and_relit_views_and_labels_the_keeps() {
    let dir = tempfile::tempdir().unwrap();
    let mut report = made_up_report();
    for p in &mut report.points {
        p.heldout_novel = Some(ImageScore::from_rmse8(p.input.rmse8 * 1.2));
        p.heldout_relit = Some(ImageScore::from_rmse8(p.input.rmse8 * 1.8));
    }
    let keeps: Vec<f64> = report.points.iter().map(|p| p.keep).collect();
    let images = made_up_images(3, 64, 48, &keeps);
    write_report(dir.path(), &report, &images).unwrap();
    let svg = std::fs::read_to_string(dir.path().join("psnr_bytes.svg")).unwrap();
    assert!(svg.contains("vs novel views"), "no novel curve");
    assert!(svg.contains("vs relit views"), "no relit curve");
    assert!(
        !svg.contains("vs held-out views"),
        "the views are not split"
    );
    for label in [
        "keep 0.40%",
        "keep 2.0%",
        "keep 10%",
        "keep 26%",
        "keep 50%",
        "keep 100%",
    ] {
        assert!(svg.contains(label), "{label} missing");
    }
    // The table lists them apart too.
    let html = std::fs::read_to_string(dir.path().join("index.html")).unwrap();
    assert!(html.contains("<th>novel RMSE (8-bit)</th><th>relit RMSE (8-bit)</th>"));
    let first = &report.points[0];
    for s in [first.heldout_novel, first.heldout_relit] {
        let want = format!("<td>{:.3}</td>", s.unwrap().rmse8);
        assert!(html.contains(&want), "{want} not in the table");
    }
    // A report without the split keeps one held-out curve.
    let dir = tempfile::tempdir().unwrap();
    write_report(dir.path(), &made_up_report(), &images).unwrap();
    let svg = std::fs::read_to_string(dir.path().join("psnr_bytes.svg")).unwrap();
    assert!(svg.contains("vs held-out views") && !svg.contains("vs relit views"));
}
