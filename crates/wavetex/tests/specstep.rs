//! The specular maps' steps no finer than the fit's precision (`--specular-step auto`,
//! `wavetex::specstep`): coarser on a noisy 8-bit capture, where it saves parameter bytes at
//! about the same input error; untouched on a clean one, whose file stays byte for byte the
//! file of the steps tied to keep. Built with every texel's own specular fit
//! (`SpecularSharing::Texel`): the shared materials of the default leave the fitted texels no
//! noise to code.

mod common;

use common::input_rmse;
use wavetex::specstep::SpecularStep;
use wavetex::synth::{Effects, Rig, SynthParams};
use wavetex::{build, BuildParams, Model, NoProgress};
use wavetex_capture::Capture;

fn params(specular_step: SpecularStep) -> BuildParams {
    let mut p = BuildParams {
        keep: 1.0,
        specular_step,
        ..BuildParams::default()
    };
    p.fit.specular_sharing = wavetex::SpecularSharing::Texel;
    p
}

fn section(m: &Model, tag: &str) -> usize {
    m.sections.iter().find(|s| s.0 == tag).map_or(0, |s| s.1)
}

fn capture(effects: Effects) -> (tempfile::TempDir, Capture) {
    common::synth_capture(&SynthParams {
        views: 24,
        rig: Rig {
            size: 96,
            ..Rig::default()
        },
        effects,
        seed: 3,
        ..SynthParams::default()
    })
}

#[test]
fn noisy_photographs_coarsen_the_specular_steps_and_clean_ones_do_not() {
    let (_dir, noisy) = capture(Effects {
        noise: 0.01,
        quantize8: true,
        ..Effects::default()
    });
    let auto = build(&noisy, &params(SpecularStep::Auto), &NoProgress).expect("build");
    let fixed = build(&noisy, &params(SpecularStep::Factor(1.0)), &NoProgress).expect("build");
    let choice = auto
        .report
        .specular_step_auto
        .expect("auto choice reported");
    eprintln!("noisy: {choice:?}");
    assert!(choice.factor > 1.5, "{choice:?}");
    assert!(fixed.report.specular_step_auto.is_none());
    let (pa, pf) = (section(&auto.model, "PARM"), section(&fixed.model, "PARM"));
    let (ra, rf) = (
        input_rmse(&auto.model, &noisy),
        input_rmse(&fixed.model, &noisy),
    );
    eprintln!(
        "noisy: PARM {pa} against {pf} B, file {} against {} B, input RMSE {ra:.3} against {rf:.3}",
        auto.bytes.len(),
        fixed.bytes.len()
    );
    assert!((pa as f64) < 0.85 * pf as f64, "PARM {pa} against {pf}");
    assert!(auto.bytes.len() < fixed.bytes.len());
    assert!(ra < 1.01 * rf, "input RMSE {ra} against {rf}");
    // The choice is part of the build's determinism.
    let again = build(&noisy, &params(SpecularStep::Auto), &NoProgress).expect("build");
    assert_eq!(again.bytes, auto.bytes);

    let (_dir, clean) = capture(Effects::default());
    let auto = build(&clean, &params(SpecularStep::Auto), &NoProgress).expect("build");
    let choice = auto
        .report
        .specular_step_auto
        .expect("auto choice reported");
    eprintln!("clean: {choice:?}");
    assert_eq!(choice.factor, 1.0, "{choice:?}");
    assert!(choice.ks_se * wavetex::specstep::SE_MULTIPLE < f64::from(choice.keep_step));
    let fixed = build(&clean, &params(SpecularStep::Factor(1.0)), &NoProgress).expect("build");
    assert_eq!(auto.bytes, fixed.bytes);
}
