//! Helpers shared by the facade's integration tests (each test binary that needs them declares
//! `mod common;`).

#![allow(dead_code)]

pub mod counting;

use wavetex::synth::{synthesize, SynthParams};
use wavetex::{Model, RenderOptions};
use wavetex_capture::Capture;

/// A capture synthesized with `p` into a temporary folder (kept while the guard lives).
pub fn synth_capture(p: &SynthParams) -> (tempfile::TempDir, Capture) {
    let dir = tempfile::tempdir().expect("tempdir");
    synthesize(dir.path(), p).expect("synthesize");
    let capture = Capture::open(dir.path()).expect("open");
    (dir, capture)
}

/// `m`'s 8-bit RMSE over the input views' object pixels, as `eval` scores them.
pub fn input_rmse(m: &Model, capture: &Capture) -> f64 {
    let inputs = wavetex::eval::capture_targets(capture).expect("targets");
    wavetex::eval::score(m, &inputs, &RenderOptions::default())
        .expect("score")
        .0
        .rmse8
}
