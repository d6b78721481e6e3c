//! The views' operators kept between the solves of a build ([`wavetex_capture::operators`]):
//! they change the time of a build, never its bytes.

mod common;

use common::synth_capture;
use wavetex::synth::SynthParams;
use wavetex::{build, BuildParams, NoProgress};
use wavetex_capture::unwrap::{solve_with_prior, unwrap_mesh_with, ViewPrior};
use wavetex_capture::{Capture, ReadParams, ViewOperators};

#[test]
fn kept_operators_change_no_byte_of_the_model() {
    let (dir, capture) = synth_capture(&SynthParams {
        views: 12,
        ..SynthParams::default()
    });
    let params = BuildParams {
        keep: 2.0,
        ..BuildParams::default()
    };
    let kept = build(&capture, &params, &NoProgress).expect("build");
    let n = capture.views.len() as u64;
    let rounds = kept.report.back_projection.rounds as u64;
    assert!(rounds > 0, "the default runs the back-projection");
    // Each view's operator built once, by the unwrapping, and reused by every round of the
    // back-projection and by the residual's re-solve.
    assert_eq!(kept.report.view_operators.built, n);
    assert_eq!(kept.report.view_operators.reused, n * (rounds + 1));
    // Views in flight one at a time under a budget of a byte: nothing kept, the same file.
    let tight = Capture::open_with(
        dir.path(),
        &ReadParams {
            max_view_work_bytes: 1,
            ..ReadParams::default()
        },
    )
    .expect("open");
    let rebuilt = build(&tight, &params, &NoProgress).expect("build");
    assert_eq!(rebuilt.report.view_operators.reused, 0);
    assert_eq!(rebuilt.report.view_operators.built, n * (rounds + 2));
    assert!(kept.bytes == rebuilt.bytes, "the files differ");
}

#[test]
fn a_kept_operator_solves_as_a_fresh_one() {
    let (_dir, capture) = synth_capture(&SynthParams {
        views: 8,
        ..SynthParams::default()
    });
    let params = wavetex_capture::UnwrapParams::default();
    let ops = ViewOperators::new(capture.views.len(), u64::MAX);
    let unwrapped =
        unwrap_mesh_with(&capture, &capture.mesh, &params, &|| {}, &ops).expect("unwrap");
    assert_eq!(ops.counts(), (capture.views.len() as u64, 0));
    assert!(ops.kept_bytes() > 0);
    let nt = unwrapped.atlas.texel_count;
    for v in [0, capture.views.len() - 1] {
        let prior: Vec<[f32; 3]> = unwrapped.unfiltered.view(v).to_vec();
        let halved: Vec<[f32; 3]> = prior.iter().map(|p| p.map(|c| 0.5 * c)).collect();
        let solve = |ops: &ViewOperators| {
            solve_with_prior(
                &capture,
                &capture.mesh,
                &unwrapped.atlas,
                v,
                ViewPrior {
                    diffuse: Some(&halved),
                    unfiltered: &halved,
                },
                &params,
                ops,
            )
            .expect("solve")
        };
        let with = solve(&ops);
        let without = solve(&ViewOperators::none());
        assert_eq!(with.1.len(), nt);
        assert!(
            with == without,
            "view {v}: the kept operator solved otherwise"
        );
    }
    assert_eq!(ops.counts().1, 2);
}
