//! The diffuse observations back-projected toward the model ([`wavetex::backproject`]): on a
//! synthetic capture whose checker albedo is finer than one view resolves, the reflection model
//! alone reproduces the input views better and the held-out novel views get better too; with
//! sensor noise, the gate keeps the novel views from getting worse.

mod common;

use common::synth_capture;
use wavetex::eval::{capture_targets, heldout_targets, score};
use wavetex::synth::SynthParams;
use wavetex::{build, BuildParams, NoProgress, RenderOptions};
use wavetex_capture::Capture;

/// Input-view RMSE of the reflection model alone, and novel-view RMSE of the whole model
/// (8-bit sRGB over the masks, as `eval` scores), for a build with `rounds` rounds.
fn scores(dir: &std::path::Path, capture: &Capture, rounds: usize) -> (f64, f64, usize) {
    let params = BuildParams {
        keep: 2.0,
        back_projection: Some(rounds),
        ..BuildParams::default()
    };
    let built = build(capture, &params, &NoProgress).expect("build");
    assert_eq!(built.report.back_projection.rounds, rounds);
    let inputs = capture_targets(capture).expect("targets");
    let alone = RenderOptions {
        residual: false,
        ..RenderOptions::default()
    };
    let model_alone = score(&built.model, &inputs, &alone).expect("score").0.rmse8;
    let novel: Vec<_> = heldout_targets(&dir.join("heldout.json"), capture)
        .expect("held-out views")
        .into_iter()
        .filter(|t| t.name.starts_with("novel"))
        .collect();
    assert!(!novel.is_empty());
    let novel = score(&built.model, &novel, &RenderOptions::default())
        .expect("score")
        .0
        .rmse8;
    (model_alone, novel, built.bytes.len())
}

#[test]
fn back_projection_sharpens_the_albedo_and_the_novel_views() {
    let (dir, capture) = synth_capture(&SynthParams {
        views: 24,
        ..SynthParams::default()
    });
    let (alone0, novel0, bytes0) = scores(dir.path(), &capture, 0);
    let (alone2, novel2, bytes2) = scores(dir.path(), &capture, 2);
    eprintln!(
        "model alone {alone0:.3} -> {alone2:.3}, novel {novel0:.3} -> {novel2:.3}, \
         bytes {bytes0} -> {bytes2}"
    );
    assert!(
        alone2 < 0.97 * alone0,
        "model alone on the input views: {alone0:.3} -> {alone2:.3}"
    );
    assert!(novel2 < novel0, "novel views: {novel0:.3} -> {novel2:.3}");
}

#[test]
fn with_sensor_noise_the_gate_keeps_the_novel_views() {
    let mut p = SynthParams {
        views: 24,
        seed: 5,
        ..SynthParams::default()
    };
    p.effects.noise = 0.02;
    p.effects.quantize8 = true;
    let (dir, capture) = synth_capture(&p);
    let (_, novel0, bytes0) = scores(dir.path(), &capture, 0);
    let (_, novel2, bytes2) = scores(dir.path(), &capture, 2);
    eprintln!("novel {novel0:.3} -> {novel2:.3}, bytes {bytes0} -> {bytes2}");
    assert!(
        novel2 <= novel0 * 1.005,
        "novel views: {novel0:.3} -> {novel2:.3}"
    );
    assert!(
        (bytes2 as f64) < 1.05 * bytes0 as f64,
        "bytes: {bytes0} -> {bytes2}"
    );
}

/// Crossed linear polarizers: the diffuse is the Fresnel-corrected split, not a photograph's,
/// so no round runs, the report says why, and the file is the one `--back-projection 0` writes.
#[test]
fn a_linear_capture_runs_no_round_and_says_why() {
    let mut p = SynthParams {
        views: 8,
        heldout: false,
        filter: wavetex::polarization::Filter::Linear,
        ..SynthParams::default()
    };
    p.rig.size = 48;
    let (_dir, capture) = synth_capture(&p);
    let default = build(&capture, &BuildParams::default(), &NoProgress).expect("build");
    let bp = &default.report.back_projection;
    assert_eq!(bp.rounds, 0);
    let why = bp.skipped.as_deref().expect("a reason");
    assert!(why.contains("linear"), "{why}");
    let off = BuildParams {
        back_projection: Some(0),
        ..BuildParams::default()
    };
    let none = build(&capture, &off, &NoProgress).expect("build");
    assert_eq!(default.bytes, none.bytes);
}
