//! The surface layout (view-axis DWT x RAHT over texel positions) on a synthetic capture: exact
//! reconstruction at full rate, parameter maps within their quantizer steps, damaged streams
//! refused, and both layouts decodable from their files.

use std::sync::OnceLock;

use rand::{Rng, SeedableRng};
use wavetex::residual::TexelViews;
use wavetex::surface::{
    decode_params_surface, decode_surface, encode_params_surface, encode_surface, surface_weights,
    MapParams, SurfaceParams, PARAM_CHANNELS,
};
use wavetex::synth::{synthesize, SynthParams};
use wavetex::{build, BuildParams, Built, Layout, Model, NoProgress};
use wavetex_capture::Capture;

fn built() -> &'static (tempfile::TempDir, Capture, Built) {
    static C: OnceLock<(tempfile::TempDir, Capture, Built)> = OnceLock::new();
    C.get_or_init(|| {
        let tmp = tempfile::tempdir().expect("tempdir");
        let mut p = SynthParams::default();
        p.rig.size = 64;
        p.views = 16;
        p.rings = 10;
        synthesize(tmp.path(), &p).expect("synthesize");
        let cap = Capture::open(tmp.path()).expect("open");
        let b = build(&cap, &BuildParams::default(), &NoProgress).expect("build");
        (tmp, cap, b)
    })
}

fn weights(model: &Model) -> Vec<f32> {
    let centers: Vec<_> = model.conditions.iter().map(|c| c.camera_center).collect();
    surface_weights(&model.atlas, &centers)
}

#[test]
fn the_default_build_uses_the_surface_layout() {
    let (_, _, b) = built();
    assert_eq!(b.model.meta.layout, Layout::Surface);
}

#[test]
fn full_rate_reconstructs_every_weighted_texel_view() {
    let (_, _, b) = built();
    let m = &b.model;
    let w = weights(m);
    let nt = m.atlas.texel_count;
    let nv = m.conditions.len();
    assert!(w.contains(&0.0), "some texels face no camera");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    for n_comp in [1usize, 2] {
        let comps: Vec<TexelViews> = (0..n_comp)
            .map(|_| {
                let mut tv = TexelViews::zeros(nv, nt);
                for x in &mut tv.data {
                    *x = std::array::from_fn(|_| rng.random_range(-0.2f32..0.2));
                }
                tv
            })
            .collect();
        let refs: Vec<&TexelViews> = comps.iter().collect();
        let params = SurfaceParams {
            keep_percent: 100.0,
            ..SurfaceParams::default()
        };
        let (bytes, stats) = encode_surface(&m.atlas, &refs, &w, &params).expect("encode");
        assert_eq!(
            stats.coefficients,
            w.iter().filter(|&&x| x > 0.0).count() * nv * 3 * n_comp
        );
        let dec = decode_surface(&m.atlas, &bytes, &w, &params.wavelet, nv).expect("decode");
        assert_eq!(dec.len(), n_comp);
        let mut worst = 0.0f32;
        for (a, b) in comps.iter().zip(&dec) {
            for v in 0..nv {
                for (t, &wt) in w.iter().enumerate().take(nt) {
                    let (x, y) = (a.get(v, t), b.get(v, t));
                    for c in 0..3 {
                        if wt > 0.0 {
                            worst = worst.max((x[c] - y[c]).abs());
                        } else {
                            assert_eq!(y[c], 0.0, "texel {t} faces no camera and decodes to 0");
                        }
                    }
                }
            }
        }
        // Step 1e-4 per coefficient; a texel of the smallest weight sees it amplified.
        assert!(worst < 2e-3, "{n_comp} components: worst error {worst}");
        // A thinned stream decodes too, and is smaller.
        let (small, _) = encode_surface(
            &m.atlas,
            &refs,
            &w,
            &SurfaceParams {
                keep_percent: 2.0,
                ..SurfaceParams::default()
            },
        )
        .expect("encode");
        assert!(small.len() * 4 < bytes.len());
        decode_surface(&m.atlas, &small, &w, &params.wavelet, nv).expect("decode thinned");
    }
}

#[test]
fn parameter_maps_decode_within_their_steps() {
    let (_, _, b) = built();
    let m = &b.model;
    let w = weights(m);
    let f = &b.encoder.fitted;
    let steps = [1e-3f32; PARAM_CHANNELS];
    let bytes =
        encode_params_surface(&m.atlas, f, &w, &steps, &MapParams::default()).expect("encode");
    let d = decode_params_surface(&m.atlas, &bytes, &w).expect("decode");
    let mut worst_kd = 0.0f32;
    let mut worst_ks = 0.0f32;
    let mut worst_sigma = 0.0f32;
    for t in 0..m.atlas.texel_count {
        if !m.atlas.is_texel_used(t) {
            continue;
        }
        for c in 0..3 {
            worst_kd = worst_kd.max((f.kd[t][c].max(0.0).sqrt() - d.kd[t][c].sqrt()).abs());
            worst_ks = worst_ks.max((f.ks[t][c].max(0.0) - d.ks[t][c]).abs());
        }
        worst_sigma = worst_sigma.max((f.sigma[t].max(1e-3) - d.sigma[t]).abs());
    }
    // The lightest texels carry a hundredth of the mean weight: their error is up to
    // step * sqrt(100) per coefficient path.
    assert!(worst_kd < 0.03, "sqrt(K_d) error {worst_kd}");
    assert!(worst_ks < 0.03, "K_s error {worst_ks}");
    assert!(worst_sigma < 0.03, "sigma error {worst_sigma}");
    // Coarser steps, fewer bytes.
    let coarse = encode_params_surface(
        &m.atlas,
        f,
        &w,
        &[0.05; PARAM_CHANNELS],
        &MapParams::default(),
    )
    .unwrap();
    assert!(coarse.len() * 3 < bytes.len());
    assert!(encode_params_surface(
        &m.atlas,
        f,
        &w,
        &[0.0; PARAM_CHANNELS],
        &MapParams::default()
    )
    .is_err());
}

#[test]
fn damaged_surface_streams_are_refused_without_panic() {
    let (_, _, b) = built();
    let m = &b.model;
    let w = weights(m);
    let nv = m.conditions.len();
    let resd = {
        let comps: Vec<&TexelViews> = b.encoder.residual.iter().collect();
        encode_surface(&m.atlas, &comps, &w, &SurfaceParams::default())
            .expect("encode")
            .0
    };
    for cut in [0usize, 3, 8, 15, resd.len() / 2, resd.len() - 1] {
        assert!(
            decode_surface(&m.atlas, &resd[..cut], &w, "db4", nv).is_err(),
            "truncated at {cut}"
        );
    }
    assert!(decode_surface(&m.atlas, &resd, &w, "db4", nv + 1).is_err());
    let mut bad = resd.clone();
    bad[6] = 30; // grid bits
    assert!(decode_surface(&m.atlas, &bad, &w, "db4", nv).is_err());
    let mut bad = resd.clone();
    bad[11] ^= 1; // coded texel count
    assert!(decode_surface(&m.atlas, &bad, &w, "db4", nv).is_err());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for _ in 0..50 {
        let mut x = resd.clone();
        let i = rng.random_range(15..x.len());
        x[i] = rng.random();
        let _ = decode_surface(&m.atlas, &x, &w, "db4", nv);
    }
}

#[test]
fn both_layouts_round_trip_through_their_files() {
    let (_, cap, b) = built();
    let patches = build(
        cap,
        &BuildParams {
            layout: Layout::Patches,
            ..BuildParams::default()
        },
        &NoProgress,
    )
    .expect("build patches");
    for (layout, bytes) in [
        (Layout::Surface, &b.bytes),
        (Layout::Patches, &patches.bytes),
    ] {
        let m = Model::from_bytes(bytes).expect("decode");
        assert_eq!(m.meta.layout, layout);
        assert_eq!(m.residual[0].data.len(), b.model.residual[0].data.len());
    }
    assert_ne!(patches.bytes, b.bytes);
    // The build's own model is what the file decodes to.
    let again = Model::from_bytes(&b.bytes).expect("decode");
    assert_eq!(again.residual, b.model.residual);
    assert_eq!(again.params.kd, b.model.params.kd);
}

#[test]
fn rate_control_hits_byte_and_rmse_targets() {
    use wavetex::rate::{build_to_target, RateParams, RateTarget};
    let (_, cap, b) = built();
    let base = BuildParams::default();
    let want = b.bytes.len() * 7 / 10;
    let (got, report) = build_to_target(
        cap,
        &base,
        RateTarget::Bytes(want),
        &RateParams::default(),
        &NoProgress,
    )
    .expect("rate control");
    let miss = got.bytes.len() as f64 / want as f64 - 1.0;
    assert!(report.within_tolerance && miss.abs() <= 0.03, "{report:?}");
    assert_eq!(report.chosen.bytes, got.bytes.len());
    assert!(report.chosen.keep < base.keep);
    // An RMSE target between the keep-2 build and a much coarser one.
    let targets = wavetex::eval::capture_targets(cap).expect("targets");
    let opts = wavetex::RenderOptions::default();
    let at2 = wavetex::eval::score(&b.model, &targets, &opts)
        .expect("score")
        .0
        .rmse8;
    let want = at2 * 1.15;
    let (got, report) = build_to_target(
        cap,
        &base,
        RateTarget::Rmse(want),
        &RateParams::default(),
        &NoProgress,
    )
    .expect("rate control");
    let r = wavetex::eval::score(&got.model, &targets, &opts)
        .expect("score")
        .0
        .rmse8;
    assert!(
        (r / want - 1.0).abs() <= 0.03,
        "rmse {r} for target {want}: {report:?}"
    );
    assert!(got.bytes.len() < b.bytes.len());
    assert!(build_to_target(
        cap,
        &base,
        RateTarget::Rmse(-1.0),
        &RateParams::default(),
        &NoProgress
    )
    .is_err());
}

/// Sum of squared residual values over the observed texel-views.
fn residual_energy(b: &Built) -> f64 {
    let w = &b.encoder.weight;
    b.encoder
        .residual
        .iter()
        .flat_map(|r| r.data.iter().zip(w))
        .filter(|(_, &wt)| wt > 0.0)
        .map(|(x, _)| x.iter().map(|&c| f64::from(c) * f64::from(c)).sum::<f64>())
        .sum()
}

#[test]
fn the_model_prior_residual_has_less_energy_and_renders_the_input_views_better() {
    let (_, cap, _) = built();
    let targets = wavetex::eval::capture_targets(cap).expect("targets");
    let run = |prior: bool| {
        let b = build(
            cap,
            &BuildParams {
                keep: 0.35,
                residual_prior: prior,
                ..BuildParams::default()
            },
            &NoProgress,
        )
        .expect("build");
        let (s, _) = wavetex::eval::score(&b.model, &targets, &wavetex::RenderOptions::default())
            .expect("score");
        (residual_energy(&b), s.rmse8, b)
    };
    let (e_plain, rmse_plain, plain) = run(false);
    let (e_prior, rmse_prior, prior) = run(true);
    // Same model, same parameter maps: only the residual's definition differs.
    assert_eq!(plain.model.params.kd, prior.model.params.kd);
    assert!(
        e_prior < 0.9 * e_plain,
        "residual energy: prior {e_prior} vs plain {e_plain}"
    );
    assert!(
        rmse_prior < rmse_plain,
        "input RMSE at keep 0.35: prior {rmse_prior} vs plain {rmse_plain}"
    );
}

#[test]
fn rate_distortion_quantization_beats_both_plain_selections() {
    // The build's own residual (before coding): the three ways of quantizing it at one step.
    let (_, _, b) = built();
    let m = &b.model;
    let w = weights(m);
    let nv = m.conditions.len();
    let comps: Vec<&TexelViews> = b.encoder.residual.iter().collect();
    // Weighted squared error over the texel-views, the norm the transform is orthonormal in.
    let sse = |bytes: &[u8]| -> f64 {
        let dec = decode_surface(&m.atlas, bytes, &w, "db4", nv).expect("decode");
        let mut e = 0.0f64;
        for (a, d) in comps.iter().zip(&dec) {
            for v in 0..nv {
                for (t, &wt) in w.iter().enumerate() {
                    let (x, y) = (a.get(v, t), d.get(v, t));
                    for c in 0..3 {
                        e += f64::from(wt) * f64::from(x[c] - y[c]).powi(2);
                    }
                }
            }
        }
        e
    };
    let run = |lambda: f64| {
        let (bytes, st) = encode_surface(
            &m.atlas,
            &comps,
            &w,
            &SurfaceParams {
                keep_percent: 2.0,
                rdo_lambda: lambda,
                ..SurfaceParams::default()
            },
        )
        .expect("encode");
        let e = sse(&bytes);
        eprintln!(
            "lambda {lambda}: {} bytes, {} nonzero of {}, weighted SSE {e:.5}",
            bytes.len(),
            st.kept,
            st.coefficients
        );
        (bytes.len(), st, e)
    };
    let (top_bytes, top, top_e) = run(0.0);
    let (round_bytes, round, round_e) = run(1e-9);
    let (rdo_bytes, rdo, rdo_e) = run(SurfaceParams::default().rdo_lambda);
    // One step for all three: the keep% threshold.
    assert_eq!(top.step, round.step);
    assert_eq!(top.step, rdo.step);
    // The paper's selection keeps at most keep% of the coefficients.
    assert!(top.kept <= (0.02 * top.coefficients as f64).ceil() as usize);
    // Rounding every coefficient keeps more and errs less, at more bytes; the rate term gives
    // back bytes for a little of that error, and stays below the selection's error.
    assert!(round.kept > top.kept && round_e < top_e && round_bytes > top_bytes);
    assert!(rdo_bytes < round_bytes, "{rdo_bytes} vs {round_bytes}");
    assert!(
        rdo_e >= round_e && rdo_e < top_e,
        "{rdo_e} vs {round_e} / {top_e}"
    );
    // At the default lambda the trade beats the selection's in its own units (squared steps
    // per bit, against the weighted error divided by step^2).
    let lambda = SurfaceParams::default().rdo_lambda;
    let step2 = f64::from(top.step).powi(2);
    let j = |e: f64, bytes: usize| e / step2 + lambda * 8.0 * bytes as f64;
    assert!(
        j(rdo_e, rdo_bytes) < j(top_e, top_bytes),
        "{} vs {}",
        j(rdo_e, rdo_bytes),
        j(top_e, top_bytes)
    );
}

/// The parameter maps with the predictive RAHT: the section flags it, decodes to maps as close
/// to the fit as the plain transform's (the same steps), is smaller on the fitted maps of this
/// capture at the build's steps, and the plain section (`predictive: false`, the files before
/// the prediction) still decodes. A mask naming a column that does not exist is refused.
#[test]
fn predictive_parameter_maps_are_smaller_and_decode() {
    let (_, _, b) = built();
    let m = &b.model;
    let w = weights(m);
    let f = &b.encoder.fitted;
    let steps = wavetex::sections::ParamSteps::for_keep(2.0).surface_channel_steps();
    let code = |predictive| {
        let map = MapParams {
            predictive,
            ..MapParams::default()
        };
        let bytes = encode_params_surface(&m.atlas, f, &w, &steps, &map).expect("encode");
        let d = decode_params_surface(&m.atlas, &bytes, &w).expect("decode");
        let mut se = 0.0f64;
        let mut n = 0usize;
        for t in (0..m.atlas.texel_count).filter(|&t| m.atlas.is_texel_used(t)) {
            for c in 0..3 {
                let e =
                    f64::from(f.kd[t][c].max(0.0).sqrt() - d.kd[t][c].sqrt()) / f64::from(steps[0]);
                se += e * e;
                n += 1;
            }
        }
        (bytes, (se / n as f64).sqrt())
    };
    let (plain, plain_err) = code(false);
    let (pred, pred_err) = code(true);
    assert_eq!(plain[0] & wavetex::surface::PREDICTIVE_FLAG, 0);
    assert_ne!(pred[0] & wavetex::surface::PREDICTIVE_FLAG, 0);
    assert_ne!(pred[1], 0, "some column predictive");
    assert!(
        pred.len() < plain.len(),
        "predictive {} B, plain {} B",
        pred.len(),
        plain.len()
    );
    // Error in steps: rounding either way, so the same within a margin.
    assert!(
        pred_err < 1.25 * plain_err + 0.05,
        "sqrt(K_d) RMS error {pred_err} steps against {plain_err}"
    );
    let mut bad = pred.clone();
    bad[1] = 0x80;
    assert!(decode_params_surface(&m.atlas, &bad, &w).is_err());
    bad[1] = 0;
    assert!(decode_params_surface(&m.atlas, &bad, &w).is_err());
}

/// Residual streams with and without the tree coder's sibling contexts: the flag in the header
/// byte says which, both decode, and with plain rounding (`rdo_lambda` 0, the same indices either
/// way) they decode to the same values. Streams without the flag are those of earlier files.
#[test]
fn sibling_contexts_are_flagged_and_decode_like_the_plain_stream() {
    let (_, _, b) = built();
    let m = &b.model;
    let w = weights(m);
    let (nt, nv) = (m.atlas.texel_count, m.conditions.len());
    // A smooth residual over the views (neighbouring views alike), as real ones are.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
    let amp: Vec<[f32; 3]> = (0..nt)
        .map(|_| std::array::from_fn(|_| rng.random_range(-0.2f32..0.2)))
        .collect();
    let mut tv = TexelViews::zeros(nv, nt);
    for v in 0..nv {
        let phase = (v as f32 / nv as f32 * std::f32::consts::TAU).cos();
        for (x, a) in tv.view_mut(v).iter_mut().zip(&amp) {
            *x = a.map(|a| a * (0.6 + 0.4 * phase));
        }
    }
    let code = |siblings: bool| {
        encode_surface(
            &m.atlas,
            &[&tv],
            &w,
            &SurfaceParams {
                keep_percent: 10.0,
                rdo_lambda: 0.0,
                sibling_contexts: siblings,
                ..SurfaceParams::default()
            },
        )
        .expect("encode")
        .0
    };
    let (plain, sib) = (code(false), code(true));
    // u32 views, u8 view levels, u8 components, then the grid byte.
    assert_eq!(plain[6] & wavetex::surface::SIBLING_FLAG, 0);
    assert_eq!(
        sib[6] & wavetex::surface::SIBLING_FLAG,
        wavetex::surface::SIBLING_FLAG
    );
    assert_eq!(plain[6], sib[6] & !wavetex::surface::SIBLING_FLAG);
    assert_ne!(plain, sib);
    let a = decode_surface(&m.atlas, &plain, &w, "db4", nv).expect("plain");
    let c = decode_surface(&m.atlas, &sib, &w, "db4", nv).expect("siblings");
    assert_eq!(a, c);
    // A stream read with the other setting is refused or is not the matrix.
    let mut wrong = sib.clone();
    wrong[6] &= !wavetex::surface::SIBLING_FLAG;
    if let Ok(x) = decode_surface(&m.atlas, &wrong, &w, "db4", nv) {
        assert_ne!(x, c);
    }
}

/// Weighted squared error of `dec` against `orig` over the observed texel-views, and their count.
fn observed_error(orig: &[TexelViews], dec: &[TexelViews], observed: &[f32]) -> (f64, usize) {
    let (mut se, mut n) = (0.0f64, 0usize);
    for (a, b) in orig.iter().zip(dec) {
        for (i, (x, y)) in a.data.iter().zip(&b.data).enumerate() {
            if observed[i] > 0.0 {
                for c in 0..3 {
                    se += f64::from(x[c] - y[c]).powi(2);
                }
                n += 3;
            }
        }
    }
    (se, n)
}

#[test]
fn texel_views_near_an_observed_view_keep_their_fill() {
    // One texel, 8 views, observed at 2 and 3 only.
    let mut w = vec![0.0f32; 8];
    w[2] = 1.0;
    w[3] = 0.5;
    let k = wavetex::build::refill_kept(&w, 8, 2, false);
    assert_eq!(k, [true, true, true, true, true, true, false, false]);
    let k = wavetex::build::refill_kept(&w, 8, 1, false);
    assert_eq!(k, [false, true, true, true, true, false, false, false]);
    // Around the turn: observed at 7 keeps 0 and 1.
    let mut w = vec![0.0f32; 8];
    w[7] = 1.0;
    let k = wavetex::build::refill_kept(&w, 8, 2, true);
    assert_eq!(k, [true, true, false, false, false, true, true, true]);
    let k = wavetex::build::refill_kept(&w, 8, 2, false);
    assert_eq!(k, [false, false, false, false, false, true, true, true]);
    // Two texels, view-major: texel 1 never observed.
    let w = [1.0f32, 0.0, 0.0, 0.0, 0.0, 0.0];
    let k = wavetex::build::refill_kept(&w, 3, 1, false);
    assert_eq!(k, [true, false, true, false, false, false]);
}

#[test]
fn refilling_unobserved_texel_views_codes_the_observed_ones_better() {
    let (_, _, b) = built();
    let m = &b.model;
    let w = weights(m);
    let nv = m.conditions.len();
    let observed = &b.encoder.weight;
    let unseen = observed.iter().filter(|&&x| x <= 0.0).count();
    assert!(
        unseen * 5 > observed.len(),
        "a turntable hides a good part of the texel-views ({unseen} of {})",
        observed.len()
    );
    let mut filled = b.encoder.residual.clone();
    for r in &mut filled {
        wavetex::build::fill_unobserved(r, observed, true);
    }
    let refs: Vec<&TexelViews> = filled.iter().collect();
    let kept = wavetex::build::refill_kept(observed, nv, 2, true);
    let code = |passes: usize, keep: f64, mask: Option<&[bool]>| {
        let params = SurfaceParams {
            keep_percent: keep,
            fill_passes: passes,
            ..SurfaceParams::default()
        };
        let (bytes, _) =
            wavetex::surface::encode_surface_observed(&m.atlas, &refs, &w, mask, &params)
                .expect("encode");
        let dec = decode_surface(&m.atlas, &bytes, &w, &params.wavelet, nv).expect("decode");
        let (se, n) = observed_error(&filled, &dec, observed);
        (bytes.len(), (se / n as f64).sqrt())
    };
    // Told that every texel-view was seen, the refill has nothing to change.
    let all = vec![true; observed.len()];
    let plain = encode_surface(
        &m.atlas,
        &refs,
        &w,
        &SurfaceParams {
            keep_percent: 2.0,
            ..SurfaceParams::default()
        },
    )
    .expect("encode")
    .0;
    let (b_all, _) = code(3, 2.0, Some(&all));
    assert_eq!(b_all, plain.len(), "nothing unobserved: the same stream");
    for keep in [1.0, 3.0] {
        let (b0, e0) = code(0, keep, Some(&kept));
        let (b3, e3) = code(3, keep, Some(&kept));
        eprintln!("keep {keep}: {b0} B at {e0:.6} -> {b3} B at {e3:.6}");
        // Fewer bytes for the same error or less error for the same bytes: the error falls
        // and the bytes do not rise by more than the error falls.
        assert!(e3 < e0 * 0.99, "keep {keep}: error {e0} -> {e3}");
        assert!(
            (b3 as f64) < b0 as f64 * (1.0 + (1.0 - e3 / e0)),
            "keep {keep}: {b0} -> {b3} B, error {e0} -> {e3}"
        );
    }
    // A mask of the wrong size is refused, not read out of bounds.
    let err = wavetex::surface::encode_surface_observed(
        &m.atlas,
        &refs,
        &w,
        Some(&kept[1..]),
        &SurfaceParams::default(),
    )
    .expect_err("short mask");
    assert!(err.to_string().contains("texel-views for"), "{err}");
}
