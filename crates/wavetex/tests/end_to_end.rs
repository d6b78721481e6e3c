//! End to end on synthetic captures made by `wavetex synth` (no ../shared needed): parameter
//! recovery, the keep-100 round trip, the eval report and the reduced demo.

use std::sync::OnceLock;

use wavetex::eval::{capture_targets, eval, score, EvalParams};
use wavetex::synth::{synthesize, Pattern, SynthParams};
use wavetex::{build, BuildParams, NoProgress, RenderOptions};
use wavetex_capture::Capture;

/// A capture rendered with exactly the method's models (Torrance–Sparrow lobe, cast shadows,
/// no ambient, no noise), smooth albedo.
fn exact_capture() -> &'static (tempfile::TempDir, Capture) {
    static C: OnceLock<(tempfile::TempDir, Capture)> = OnceLock::new();
    C.get_or_init(|| {
        let tmp = tempfile::tempdir().expect("tempdir");
        let mut p = SynthParams::default();
        p.rig.size = 96;
        p.views = 24;
        p.rings = 12;
        p.materials.pattern = Pattern::Smooth;
        // No pixel at the top code value (saturation is an effect of its own).
        p.rig.intensity = 10.0;
        synthesize(tmp.path(), &p).expect("synthesize");
        let cap = Capture::open(tmp.path()).expect("open");
        (tmp, cap)
    })
}

fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn parameters_are_recovered_and_the_residual_is_near_zero() {
    let (_tmp, cap) = exact_capture();
    let built = build(
        cap,
        &BuildParams {
            keep: 100.0,
            ..BuildParams::default()
        },
        &NoProgress,
    )
    .expect("build");
    let atlas = &built.model.atlas;
    let fitted = &built.encoder.fitted;
    let truth = wavetex::synth::Materials {
        pattern: Pattern::Smooth,
        ..SynthParams::default().materials
    };
    let (mut kd_err, mut ks_err, mut sg_err) = (Vec::new(), Vec::new(), Vec::new());
    for t in 0..atlas.texel_count {
        if !atlas.is_texel_used(t) {
            continue;
        }
        let p = atlas.texel_position(t);
        match fitted.status[t] {
            wavetex_reflectance::TexelStatus::Fitted => {
                let kd = truth.kd(&p);
                for ((&f, &k), (&fs, &ks)) in fitted.kd[t]
                    .iter()
                    .zip(&kd)
                    .zip(fitted.ks[t].iter().zip(&truth.ks))
                {
                    kd_err.push((f64::from(f) - k).abs() / k);
                    ks_err.push((f64::from(fs) - ks).abs() / ks);
                }
                sg_err.push((f64::from(fitted.sigma[t]) - truth.sigma(&p)).abs() / truth.sigma(&p));
            }
            wavetex_reflectance::TexelStatus::Interpolated
            | wavetex_reflectance::TexelStatus::DiffuseOnly => {
                let kd = truth.kd(&p);
                for (&f, &k) in fitted.kd[t].iter().zip(&kd) {
                    kd_err.push((f64::from(f) - k).abs() / k);
                }
            }
            wavetex_reflectance::TexelStatus::Unobserved => {}
        }
    }
    assert!(
        sg_err.len() > 100,
        "only {} texels with a fitted highlight",
        sg_err.len()
    );
    let (kd50, kd90) = (percentile(kd_err.clone(), 0.5), percentile(kd_err, 0.9));
    let (ks50, ks90) = (percentile(ks_err.clone(), 0.5), percentile(ks_err, 0.9));
    let (sg50, sg90) = (percentile(sg_err.clone(), 0.5), percentile(sg_err, 0.9));
    eprintln!("K_d rel. error median {kd50:.4} p90 {kd90:.4}; K_s {ks50:.4} / {ks90:.4}; sigma {sg50:.4} / {sg90:.4}");
    // The reflectance issue's tolerances (1% K_d, 5% K_s and sigma), here after rendering,
    // resampling and unwrapping real images rather than on exact texel data: required of the
    // median texel. The 90th percentile is held to twice that for K_d and sigma; K_s, whose
    // estimate follows the highlight's peak that resampling blurs most, to three times
    // (measured when written: K_d 0.36% / 1.8%, K_s 2.5% / 10.4%, sigma 1.0% / 3.4%).
    assert!(kd50 < 0.01 && kd90 < 0.02, "K_d {kd50} {kd90}");
    assert!(ks50 < 0.05 && ks90 < 0.15, "K_s {ks50} {ks90}");
    assert!(sg50 < 0.05 && sg90 < 0.10, "sigma {sg50} {sg90}");
    // The residual of an exactly modelled capture is near zero: what is left is resampling
    // (silhouette texels, highlight peaks): under 7.5% of the observations' RMS (measured when
    // written: 5.0%).
    let r = &built.encoder.residual[0];
    let (d, sp) = (&built.encoder.diffuse, &built.encoder.specular);
    let (mut se, mut so, mut n) = (0.0f64, 0.0f64, 0usize);
    for (i, &w) in built.encoder.weight.iter().enumerate() {
        if w > 0.0 {
            for c in 0..3 {
                se += f64::from(r.data[i][c]).powi(2);
                so += f64::from(d.data[i][c] + sp.data[i][c]).powi(2);
            }
            n += 3;
        }
    }
    let (rms, obs) = ((se / n as f64).sqrt(), (so / n as f64).sqrt());
    eprintln!("residual RMS {rms:.5}, observations RMS {obs:.5} (linear, full scale 1)");
    assert!(
        rms < 0.075 * obs,
        "residual RMS {rms} vs observations {obs}"
    );
}

#[test]
fn keep_100_reproduces_the_unwrapped_views() {
    let (_tmp, cap) = exact_capture();
    let built = build(
        cap,
        &BuildParams {
            keep: 100.0,
            ..BuildParams::default()
        },
        &NoProgress,
    )
    .expect("build");
    // Decoded residual equals the encoder's within the quantization step (filled entries aside).
    let step = built.report.residual.step;
    let (dec, enc) = (&built.model.residual[0], &built.encoder.residual[0]);
    // The surface layout's transform is orthonormal in the norm that weights a texel by its
    // surface weight `ws` (how squarely the cameras see it): a texel's error is the
    // coefficients' quantization noise divided by sqrt(ws). Texels no camera faces (ws = 0)
    // carry no residual at all; the unwrap may still see a few of them at grazing angles.
    let m = &built.model;
    let centers: Vec<_> = m.conditions.iter().map(|c| c.camera_center).collect();
    let ws = wavetex::surface::surface_weights(&m.atlas, &centers);
    let nt = m.atlas.texel_count;
    let mut worst = 0.0f32;
    let (mut observed, mut dropped) = (0usize, 0usize);
    for (i, &w) in built.encoder.weight.iter().enumerate() {
        if w > 0.0 {
            observed += 1;
            let wt = ws[i % nt];
            if wt == 0.0 {
                dropped += 1;
                continue;
            }
            for c in 0..3 {
                let e = (dec.data[i][c] - enc.data[i][c]).abs();
                worst = worst.max(e * wt.min(1.0).sqrt());
            }
        }
    }
    eprintln!(
        "keep 100: worst weighted residual error {worst:.2e}, step {step:.2e}, {dropped} of \
         {observed} observed texel-views face no camera centre"
    );
    // Orthonormal colour basis and transform: the error of a value is bounded by the
    // quantization noise of the coefficients it depends on, a few steps at most.
    assert!(worst <= 4.0 * step, "worst {worst} vs step {step}");
    assert!(
        dropped * 100 <= observed,
        "{dropped} of {observed} texel-views dropped"
    );
    // Rendering the input views reproduces them at least to the resampling floor (what the plain
    // unwrapped texels render to). The default residual is taken against a re-solve of each view
    // pulled toward the model, which fits the photo better than the plain unwrapping where the
    // model is good: measured 0.60 against a floor of 1.36 here.
    let targets = capture_targets(cap).expect("targets");
    let (s, _) = score(&built.model, &targets, &RenderOptions::default()).expect("score");
    let floor = wavetex::eval::resampling_floor(cap, &built, &targets).expect("floor");
    eprintln!(
        "keep 100: rendered RMSE {:.3}, resampling floor {floor:.3}",
        s.rmse8
    );
    assert!(
        s.rmse8 <= floor + 0.1,
        "rendered {} vs floor {floor}",
        s.rmse8
    );
}

#[test]
fn eval_report_is_monotone_and_parses() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut p = SynthParams::default();
    p.rig.size = 40;
    p.views = 12;
    p.rings = 8;
    synthesize(&tmp.path().join("cap"), &p).expect("synthesize");
    let ep = EvalParams {
        keeps: vec![1.0, 5.0, 25.0, 100.0],
        ..EvalParams::default()
    };
    let (report, files) = eval(
        &tmp.path().join("cap"),
        &ep,
        &tmp.path().join("report"),
        &NoProgress,
    )
    .expect("eval");
    for f in files.all() {
        assert!(
            std::fs::metadata(&f).map(|m| m.len() > 0).unwrap_or(false),
            "{} missing",
            f.display()
        );
    }
    let text = std::fs::read_to_string(&files.json).expect("report.json");
    let back: wavetex::report::EvalReport = serde_json::from_str(&text).expect("parse report.json");
    assert_eq!(back.points.len(), 4);
    for w in report.points.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        assert!(
            b.residual_rmse.diffuse <= a.residual_rmse.diffuse + 1e-9,
            "diffuse residual grew: {a:?} -> {b:?}"
        );
        assert!(
            b.residual_rmse.specular <= a.residual_rmse.specular + 1e-9,
            "specular residual grew"
        );
        assert!(
            b.input.rmse8 <= a.input.rmse8 + 0.05,
            "image error grew with keep"
        );
        assert!(b.bytes > a.bytes);
    }
    assert!(
        report.points[0].heldout.is_some(),
        "synthetic captures carry held-out views"
    );
}

#[test]
fn reduced_demo_writes_a_parsable_report() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = wavetex::demo::demo(
        tmp.path(),
        &wavetex::demo::DemoParams::reduced(),
        &NoProgress,
    )
    .expect("demo");
    let text = std::fs::read_to_string(out.report_dir.join("report.json")).expect("report.json");
    let r: wavetex::report::EvalReport = serde_json::from_str(&text).expect("parse");
    assert!(!r.points.is_empty());
    assert!(out.report_dir.join("index.html").is_file());
    assert!(r
        .model_only
        .is_some_and(|m| m.rmse8 > r.points.last().map_or(0.0, |p| p.input.rmse8)));
}

#[test]
fn synth_is_deterministic_for_a_seed() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut p = SynthParams::default();
    p.rig.size = 24;
    p.views = 4;
    p.rings = 6;
    p.effects.noise = 0.01;
    let files = |dir: &std::path::Path| -> Vec<(String, Vec<u8>)> {
        let mut out = Vec::new();
        for sub in [
            "",
            "unfiltered",
            "filtered",
            "mask",
            "white",
            "heldout/unfiltered",
        ] {
            let d = dir.join(sub);
            let mut names: Vec<_> = std::fs::read_dir(&d)
                .expect("dir")
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.is_file())
                .collect();
            names.sort();
            for f in names {
                out.push((
                    f.strip_prefix(dir).unwrap().display().to_string(),
                    std::fs::read(&f).unwrap(),
                ));
            }
        }
        out
    };
    synthesize(&tmp.path().join("a"), &p).expect("a");
    synthesize(&tmp.path().join("b"), &p).expect("b");
    let (a, b) = (files(&tmp.path().join("a")), files(&tmp.path().join("b")));
    assert!(a.len() > 10);
    assert_eq!(a, b, "same seed, different files");
    p.seed = 2;
    synthesize(&tmp.path().join("c"), &p).expect("c");
    let c = files(&tmp.path().join("c"));
    let differ = a.iter().zip(&c).filter(|(x, y)| x.1 != y.1).count();
    assert!(differ > 0, "another seed must change the noisy images");
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tmp.path().join("a/truth.json")).unwrap()).unwrap();
    assert!(truth["kd_vertices"]
        .as_array()
        .is_some_and(|v| !v.is_empty()));
}
