//! `build::prepare` + `build::build_prepared` (what `eval` runs for its keeps;
//! `build_prepared_last` for the last one) give the bytes of `build` at every keep, and refuse
//! options other than keep's; `build_file` (what `wavetex
//! build` runs: no encoder side) gives `build`'s bytes and report.

mod common;

use wavetex::build::{build_prepared, build_prepared_last, prepare};
use wavetex::synth::SynthParams;
use wavetex::{build, build_file, BuildParams, NoProgress};

#[test]
fn builds_from_one_preparation_equal_builds_of_their_own() {
    let (_dir, capture) = common::synth_capture(&SynthParams {
        views: 8,
        ..SynthParams::default()
    });
    let base = BuildParams::default();
    let prepared = prepare(&capture, &base, &NoProgress).expect("prepare");
    for keep in [0.5, 2.0, 10.0] {
        let params = BuildParams {
            keep,
            ..base.clone()
        };
        let own = build(&capture, &params, &NoProgress).expect("build");
        let from = build_prepared(&capture, &prepared, &params, &NoProgress).expect("build");
        assert_eq!(own.bytes, from.bytes, "keep {keep}");
        assert!(from.report.seconds.contains_key("unwrap"));
    }
    let other = BuildParams {
        texels_per_pixel: 0.5,
        ..base.clone()
    };
    let Err(err) = build_prepared(&capture, &prepared, &other, &NoProgress) else {
        panic!("other options than keep's accepted");
    };
    assert!(err.to_string().contains("prepare"), "{err}");
    let last = BuildParams {
        keep: 26.0,
        ..base.clone()
    };
    let own = build(&capture, &last, &NoProgress).expect("build");
    let Err(err) = build_prepared_last(
        &capture,
        prepare(&capture, &base, &NoProgress).expect("prepare"),
        &other,
        &NoProgress,
    ) else {
        panic!("other options than keep's accepted by the last build");
    };
    assert!(err.to_string().contains("prepare"), "{err}");
    let from = build_prepared_last(&capture, prepared, &last, &NoProgress).expect("build");
    assert_eq!(own.bytes, from.bytes, "keep 26, the last build");
}

#[test]
fn build_file_gives_the_bytes_and_report_of_build() {
    let (_dir, capture) = common::synth_capture(&SynthParams {
        views: 8,
        ..SynthParams::default()
    });
    for residual_prior in [true, false] {
        let params = BuildParams {
            keep: 2.0,
            residual_prior,
            ..BuildParams::default()
        };
        let full = build(&capture, &params, &NoProgress).expect("build");
        let file = build_file(&capture, &params, &NoProgress).expect("build_file");
        assert_eq!(full.bytes, file.bytes, "residual_prior {residual_prior}");
        assert_eq!(full.report.texels, file.report.texels);
        assert_eq!(full.report.fit, file.report.fit);
        assert_eq!(full.model.meta, file.model.meta);
    }
}
