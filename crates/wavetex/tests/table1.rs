//! The Table 1 codecs (`wavetex::table1`) on a small synthetic capture: each round-trips at full
//! rank / all coefficients to within its quantizer, decodes from its bytes and the model's other
//! sections alone, refuses truncated and damaged bytes with an error, and trades bytes for error.

use std::sync::OnceLock;

use rand::{Rng, SeedableRng};
use wavetex::residual::TexelViews;
use wavetex::synth::{synthesize, SynthParams};
use wavetex::table1::{
    coded_kept, coded_residual, decode, encode, file_with_residual, model_surface_weights,
    squared_error, Codec, DecodeInput, Residual, Table1Params,
};
use wavetex::{build, BuildParams, Built, Limits, Model, NoProgress};
use wavetex_capture::Capture;

fn built() -> &'static (tempfile::TempDir, Capture, Built) {
    static C: OnceLock<(tempfile::TempDir, Capture, Built)> = OnceLock::new();
    C.get_or_init(|| {
        let tmp = tempfile::tempdir().expect("tempdir");
        let mut p = SynthParams::default();
        p.rig.size = 48;
        p.views = 8;
        p.rings = 8;
        synthesize(tmp.path(), &p).expect("synthesize");
        let cap = Capture::open(tmp.path()).expect("open");
        // The Table 1 codecs code the linear residual (`eval --codec` builds so too).
        let p = BuildParams {
            residual_domain: wavetex::ResidualDomain::Linear,
            ..BuildParams::default()
        };
        let b = build(&cap, &p, &NoProgress).expect("build");
        (tmp, cap, b)
    })
}

/// The codecs of this module's own (the wrapped wavelets are checked against the build).
const OWN: [Codec; 6] = [
    Codec::Pca,
    Codec::PcaClass,
    Codec::Tucker,
    Codec::TuckerClass,
    Codec::Dct,
    Codec::Laplacian,
];

fn input<'a>(model: &'a Model, weights: &'a [f32]) -> DecodeInput<'a> {
    DecodeInput {
        atlas: &model.atlas,
        n_views: model.conditions.len(),
        surface_weights: weights,
        wavelet: &model.meta.wavelet,
        limits: Limits::default(),
    }
}

fn rmse(a: &[TexelViews], b: &[TexelViews]) -> f64 {
    let (mut se, mut n) = (0.0, 0);
    for (x, y) in a.iter().zip(b) {
        let (s, k) = squared_error(x, y, None);
        se += s;
        n += k;
    }
    (se / n as f64).sqrt()
}

fn random_components(model: &Model, n_comp: usize, seed: u64) -> Vec<TexelViews> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (nv, nt) = (model.conditions.len(), model.atlas.texel_count);
    (0..n_comp)
        .map(|_| {
            let mut tv = TexelViews::zeros(nv, nt);
            for x in &mut tv.data {
                *x = std::array::from_fn(|_| rng.random_range(-0.2f32..0.2));
            }
            tv
        })
        .collect()
}

/// Parameters that keep everything: all coefficients, full rank, a basis stored to 1e-6, a fine
/// coefficient step (the basis codecs' step follows their weakest component, which on random
/// data is strong).
fn full() -> Table1Params {
    Table1Params {
        keep: 1000.0,
        step_ratio: 1e-3,
        basis_step: 1e-6,
        min_step: 1e-5,
        ..Table1Params::default()
    }
}

#[test]
fn every_codec_round_trips_at_full_rate_within_its_quantizer() {
    let (_, _, b) = built();
    let m = &b.model;
    let w = model_surface_weights(m);
    for n_comp in [1, 2] {
        let comps = random_components(m, n_comp, 7 + n_comp as u64);
        let res = Residual {
            atlas: &m.atlas,
            components: &comps,
            surface_weights: &w,
            kept: None,
        };
        let variants = OWN
            .into_iter()
            .map(|c| (c, false))
            .chain([(Codec::Pca, true), (Codec::PcaClass, true)]);
        for (codec, pca_means) in variants {
            let p = Table1Params {
                pca_means,
                ..full()
            };
            let e = encode(codec, &res, &p).expect("encode");
            let d = decode(codec, &e.bytes, &input(m, &w)).expect("decode");
            assert_eq!(d.len(), n_comp);
            let err = rmse(&d, &comps);
            // Orthonormal codecs (DCT, PCA, Tucker with a basis exact to 1e-6): each stored
            // number is within step / 2, so the RMS error is at most step / 2 per coefficient,
            // times (1 + sqrt(rank / d)) for PCA's mean and coefficients: under one step. The
            // Laplacian pyramid adds one step / 2 per level (its expand has unit max-norm gain).
            let bound = match codec {
                Codec::Laplacian => 4.0 * e.step as f64,
                _ => e.step as f64,
            };
            assert!(
                err <= bound,
                "{codec} with {n_comp} components: RMSE {err} above {bound} (step {})",
                e.step
            );
            // Not trivially small data: the error is far below the values themselves.
            assert!(err < 0.01 * 0.115, "{codec}: {err}");
        }
    }
}

#[test]
fn the_wrapped_wavelet_codes_exactly_the_builds_residual_section() {
    let (_, cap, b) = built();
    let comps = coded_residual(cap, b);
    let w = model_surface_weights(&b.model);
    let kept = coded_kept(cap, b, BuildParams::default().fill_reach);
    let res = Residual {
        atlas: &b.model.atlas,
        components: &comps,
        surface_weights: &w,
        kept: Some(&kept),
    };
    let e = encode(
        Codec::Wavelet,
        &res,
        &Table1Params::from_build(&BuildParams::default()),
    )
    .expect("encode");
    let c = wavetex_codec::container::Container::from_bytes(&b.bytes).expect("container");
    assert_eq!(c.get(b"RESD").expect("RESD"), e.bytes.as_slice());
    let d = decode(Codec::Wavelet, &e.bytes, &input(&b.model, &w)).expect("decode");
    assert_eq!(d, b.model.residual);
    // The whole file with that section is the build's file, but for the codec's name.
    let file = file_with_residual(&b.bytes, Codec::Wavelet, e.bytes).expect("file");
    let model = Model::from_bytes(&file).expect("decodes as a model");
    assert_eq!(model.residual, b.model.residual);
    assert!(file.len() > b.bytes.len() && file.len() < b.bytes.len() + 40);
}

#[test]
fn each_decoder_needs_only_its_bytes_and_the_models_other_sections() {
    let (_, cap, b) = built();
    let comps = coded_residual(cap, b);
    let w = model_surface_weights(&b.model);
    let res = Residual {
        atlas: &b.model.atlas,
        components: &comps,
        surface_weights: &w,
        kept: None,
    };
    for codec in Codec::ALL {
        let e = encode(codec, &res, &Table1Params::default()).expect("encode");
        // A fresh decode of a file holding this codec's section: the atlas and views come from
        // that file's own sections.
        let file = file_with_residual(&b.bytes, Codec::Wavelet, e.bytes.clone()).expect("file");
        let c = wavetex_codec::container::Container::from_bytes(&file).expect("container");
        let section = c.get(b"RESD").expect("RESD").to_vec();
        let mut fresh = Model::from_bytes(&b.bytes).expect("model");
        fresh.residual.clear();
        let fw = model_surface_weights(&fresh);
        let d = decode(codec, &section, &input(&fresh, &fw)).expect("decode");
        let again = decode(codec, &section, &input(&b.model, &w)).expect("decode");
        assert_eq!(d, again, "{codec}: the decode depends only on the bytes");
        assert_eq!(d.len(), comps.len());
        assert!(d[0].data.iter().all(|x| x.iter().all(|v| v.is_finite())));
    }
}

#[test]
fn more_bytes_buy_less_error_for_every_codec() {
    let (_, cap, b) = built();
    let comps = coded_residual(cap, b);
    let w = model_surface_weights(&b.model);
    let res = Residual {
        atlas: &b.model.atlas,
        components: &comps,
        surface_weights: &w,
        kept: None,
    };
    for codec in Codec::ALL {
        let mut last: Option<(usize, f64)> = None;
        let keeps: &[f64] = if codec.stores_bases() {
            &[5.0, 30.0, 120.0]
        } else {
            &[0.5, 5.0, 50.0]
        };
        for &keep in keeps {
            let p = Table1Params {
                keep,
                ..Table1Params::default()
            };
            let e = encode(codec, &res, &p).expect("encode");
            let d = decode(codec, &e.bytes, &input(&b.model, &w)).expect("decode");
            let err = rmse(&d, &comps);
            if let Some((bytes, prev)) = last {
                assert!(e.bytes.len() > bytes, "{codec} at keep {keep}: bytes");
                assert!(
                    err < prev,
                    "{codec} at keep {keep}: RMSE {err} not below {prev}"
                );
            }
            last = Some((e.bytes.len(), err));
        }
    }
}

#[test]
fn truncated_or_damaged_bytes_are_errors_not_panics() {
    let (_, cap, b) = built();
    let comps = coded_residual(cap, b);
    let w = model_surface_weights(&b.model);
    let res = Residual {
        atlas: &b.model.atlas,
        components: &comps,
        surface_weights: &w,
        kept: None,
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    for codec in Codec::ALL {
        let e = encode(codec, &res, &Table1Params::default()).expect("encode");
        let n = e.bytes.len();
        for cut in [0, 1, 4, n / 2, n - 1] {
            assert!(
                decode(codec, &e.bytes[..cut], &input(&b.model, &w)).is_err(),
                "{codec}: {cut} of {n} bytes decoded"
            );
        }
        // Another view count than the model's: refused.
        let mut other = input(&b.model, &w);
        other.n_views += 1;
        assert!(decode(codec, &e.bytes, &other).is_err(), "{codec}: views");
        // A budget below the decode's estimate: refused before decoding.
        let mut poor = input(&b.model, &w);
        poor.limits = Limits::with_max_alloc(1 << 10);
        assert!(decode(codec, &e.bytes, &poor).is_err(), "{codec}: limits");
        // Random damage: an error or a decode, never a panic.
        for _ in 0..40 {
            let mut bad = e.bytes.clone();
            for _ in 0..3 {
                let i = rng.random_range(0..n);
                bad[i] ^= 1 << rng.random_range(0..8);
            }
            let _ = decode(codec, &bad, &input(&b.model, &w));
        }
        if !matches!(
            codec,
            Codec::Wavelet | Codec::WaveletPatches | Codec::WaveletPaper
        ) {
            let mut long = e.bytes.clone();
            long.push(0);
            assert!(
                decode(codec, &long, &input(&b.model, &w)).is_err(),
                "{codec}: a trailing byte"
            );
        }
    }
}

#[test]
fn the_bytes_do_not_depend_on_the_thread_count() {
    let (_, cap, b) = built();
    let comps = coded_residual(cap, b);
    let w = model_surface_weights(&b.model);
    let res = Residual {
        atlas: &b.model.atlas,
        components: &comps,
        surface_weights: &w,
        kept: None,
    };
    let run = |threads: usize| -> Vec<Vec<u8>> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            Codec::ALL
                .iter()
                .map(|&c| {
                    encode(c, &res, &Table1Params::default())
                        .expect("encode")
                        .bytes
                })
                .collect()
        })
    };
    let (one, three) = (run(1), run(3));
    for (c, (a, b)) in Codec::ALL.iter().zip(one.iter().zip(&three)) {
        assert_eq!(a, b, "{c}");
    }
}

#[test]
fn codec_names_parse_and_unknown_ones_are_refused() {
    let list = Codec::parse_list("wavelet, pca,tucker,pca").expect("list");
    assert_eq!(list, vec![Codec::Wavelet, Codec::Pca, Codec::Tucker]);
    for c in Codec::ALL {
        assert_eq!(Codec::parse(c.name()).expect("name"), c);
    }
    let e = Codec::parse_list("wavelet,jpeg").expect_err("jpeg");
    assert!(e.to_string().contains("jpeg"), "{e}");
    assert!(Codec::parse_list("").is_err());
}

#[test]
fn eval_draws_one_curve_per_codec_and_the_wavelet_curve_is_the_builds() {
    let (tmp, _, _) = built();
    let out = tempfile::tempdir().expect("tempdir");
    let params = wavetex::eval::EvalParams {
        keeps: vec![2.0, 10.0],
        codecs: vec![Codec::Wavelet, Codec::Pca, Codec::Tucker, Codec::Dct],
        ..wavetex::eval::EvalParams::default()
    };
    let (report, files) =
        wavetex::eval::eval(tmp.path(), &params, out.path(), &NoProgress).expect("eval");
    assert_eq!(report.codecs.len(), 4);
    let names: Vec<&str> = report.codecs.iter().map(|c| c.codec.as_str()).collect();
    assert_eq!(names, ["wavelet", "pca", "tucker", "dct"]);
    for c in &report.codecs {
        assert_eq!(c.points.len(), 2, "{}", c.codec);
        assert!(c.points[1].bytes > c.points[0].bytes, "{}", c.codec);
        for p in &c.points {
            assert!(p.heldout_novel.is_some() && p.heldout_relit.is_some());
            assert!(p.input.rmse8.is_finite() && p.input.rmse8 > 0.0);
        }
    }
    // The wavelet codec codes the build's own residual: the same renderings, the same file but
    // for the codec's name in the metadata.
    for (w, p) in report.codecs[0].points.iter().zip(&report.points) {
        assert_eq!(w.input, p.input);
        assert_eq!(w.heldout, p.heldout);
        assert!(w.bytes > p.bytes && w.bytes < p.bytes + 40);
    }
    let plots: Vec<String> = files
        .plots
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for stem in ["codecs_psnr_input", "codecs_rmse_heldout"] {
        assert!(plots.contains(&format!("{stem}.png")), "{plots:?}");
    }
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&files.json).expect("json")).expect("parse");
    assert_eq!(json["codecs"].as_array().map(Vec::len), Some(4));
    // Without --codec the report is as before: no codec curves, the two plots.
    let out2 = tempfile::tempdir().expect("tempdir");
    let plain = wavetex::eval::EvalParams {
        keeps: vec![2.0],
        ..wavetex::eval::EvalParams::default()
    };
    let (r2, f2) = wavetex::eval::eval(tmp.path(), &plain, out2.path(), &NoProgress).expect("eval");
    assert!(r2.codecs.is_empty());
    assert_eq!(f2.plots.len(), 4);
    let j2: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&f2.json).expect("json")).expect("parse");
    assert!(j2.get("codecs").is_none());
}

#[test]
fn raw_curves_code_the_images_without_a_model_and_cannot_relight() {
    let (tmp, _, _) = built();
    let out = tempfile::tempdir().expect("tempdir");
    let params = wavetex::eval::EvalParams {
        keeps: vec![10.0, 100.0],
        codecs: vec![Codec::Dct],
        raw: true,
        ..wavetex::eval::EvalParams::default()
    };
    let (report, _) =
        wavetex::eval::eval(tmp.path(), &params, out.path(), &NoProgress).expect("eval");
    let names: Vec<&str> = report.codecs.iter().map(|c| c.codec.as_str()).collect();
    assert_eq!(names, ["dct", "dct-raw"]);
    let (model, raw) = (&report.codecs[0].points, &report.codecs[1].points);
    assert!(model.iter().all(|p| p.sections.contains_key("PARM")));
    assert!(raw.iter().all(|p| !p.sections.contains_key("PARM")));
    // The images alone: better with more coefficients, and with all of them the uncoded
    // images' rendering (texels a view did not observe show their fill along the view axis, not
    // a model).
    let (_, cap, b) = built();
    let targets = wavetex::eval::capture_targets(cap).expect("targets");
    let mut m = b.model.clone();
    m.params.kd.iter_mut().for_each(|x| *x = [0.0; 3]);
    m.params.ks.iter_mut().for_each(|x| *x = [0.0; 3]);
    m.residual = wavetex::table1::raw_components(cap, b);
    let (uncoded, _) = wavetex::eval::score(&m, &targets, &Default::default()).expect("score");
    assert!(raw[1].input.rmse8 < raw[0].input.rmse8);
    assert!(
        (raw[1].input.rmse8 - uncoded.rmse8).abs() < 0.02 * uncoded.rmse8,
        "{} vs {}",
        raw[1].input.rmse8,
        uncoded.rmse8
    );
    // ...but a moved light has no model to move: the relit views are far worse.
    for (m, r) in model.iter().zip(raw) {
        let (mr, rr) = (
            m.heldout_relit.expect("relit"),
            r.heldout_relit.expect("relit"),
        );
        assert!(rr.rmse8 > 2.0 * mr.rmse8, "{} vs {}", rr.rmse8, mr.rmse8);
    }
}

/// The basis-step measurement of `docs/TABLE1.md` on `../shared/fixtures/spot-36` (printed; run
/// with `cargo test --release -p wavetex --test table1 basis_step -- --ignored --nocapture`):
/// the residual of the keep-1 build coded by PCA and Tucker at numbers-keep 2 with each basis
/// step. A coarser basis step stores fewer bytes and never less error.
#[test]
#[ignore = "a measurement on ../shared/fixtures/spot-36 (a few seconds in release)"]
fn basis_step_trades_bytes_for_error_on_spot36() {
    let shared = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared"));
    let dir = shared.join("fixtures/spot-36");
    if !dir.is_dir() {
        eprintln!("skipping: ../shared not found");
        return;
    }
    let cap = Capture::open(&dir).expect("open spot-36");
    let params = BuildParams {
        keep: 1.0,
        ..BuildParams::default()
    };
    let b = build(&cap, &params, &NoProgress).expect("build");
    let comps = coded_residual(&cap, &b);
    let w = model_surface_weights(&b.model);
    let res = Residual {
        atlas: &b.model.atlas,
        components: &comps,
        surface_weights: &w,
        kept: None,
    };
    for codec in [Codec::Pca, Codec::Tucker] {
        let mut last: Option<(usize, f64)> = None;
        for basis_step in [1.0 / 64.0, 1.0 / 16.0, 0.25, 0.5, 1.0, 2.0] {
            let p = Table1Params {
                keep: 2.0,
                basis_step,
                ..Table1Params::default()
            };
            let e = encode(codec, &res, &p).expect("encode");
            let d = decode(codec, &e.bytes, &input(&b.model, &w)).expect("decode");
            let (se, n) = squared_error(&d[0], &comps[0], Some(&b.encoder.weight));
            let rmse = (se / n as f64).sqrt() * 255.0;
            println!(
                "{codec} basis step {basis_step}: {} bytes, residual RMSE {rmse:.3}",
                e.bytes.len()
            );
            if let Some((bytes, prev)) = last {
                assert!(e.bytes.len() < bytes, "{codec} {basis_step}: bytes");
                assert!(rmse >= prev - 2e-3, "{codec} {basis_step}: {rmse} < {prev}");
            }
            last = Some((e.bytes.len(), rmse));
        }
    }
}
