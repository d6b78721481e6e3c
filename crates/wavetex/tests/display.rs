//! The display-domain residual (`ResidualDomain::Srgb`, `wavetex-model/5`): the decoder's
//! reference values are the encoder's, so a fine build gives back the encoder's linear residual;
//! the format and its keys are checked.

use wavetex::synth::{synthesize, Shape, SynthParams};
use wavetex::{build, BuildParams, NoProgress, ResidualDomain};
use wavetex_capture::Capture;

fn torus_capture(dir: &std::path::Path) -> Capture {
    let mut p = SynthParams::default();
    p.rig.size = 40;
    p.views = 12;
    p.shape = Shape::Torus;
    synthesize(dir, &p).expect("synthesize");
    Capture::open(dir).expect("open synthetic capture")
}

fn params(domain: ResidualDomain, keep: f64) -> BuildParams {
    BuildParams {
        keep,
        residual_domain: domain,
        ..BuildParams::default()
    }
}

#[test]
fn a_fine_display_build_gives_back_the_linear_residual() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = torus_capture(tmp.path());
    let mut p = params(ResidualDomain::Srgb, 100.0);
    p.step_ratio = 1e-3;
    let built = build(&cap, &p, &NoProgress).expect("build");
    assert_eq!(built.model.meta.format, "wavetex-model/5");
    assert_eq!(built.model.meta.residual_domain, ResidualDomain::Srgb);
    let enc = &built.encoder;
    let (dec, orig) = (&built.model.residual[0], &enc.residual[0]);
    let mut worst = 0.0f32;
    let mut n = 0usize;
    for ((d, o), w) in dec.data.iter().zip(&orig.data).zip(&enc.weight) {
        if *w > 0.0 {
            n += 1;
            for c in 0..3 {
                worst = worst.max((d[c] - o[c]).abs());
            }
        }
    }
    assert!(n > 1000, "{n} observed texel-views");
    // A mismatch of the reference at one texel-view (a shadow edge, a condition rounded
    // differently) shows as an error of the size of the residual there, not of the step.
    assert!(worst < 2e-3, "largest linear error {worst}");
}

#[test]
fn the_display_domain_is_written_as_format_5_and_linear_as_before() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = torus_capture(tmp.path());
    let lin = build(&cap, &params(ResidualDomain::Linear, 2.0), &NoProgress).unwrap();
    assert_eq!(lin.model.meta.format, "wavetex-model/3");
    let meta = String::from_utf8_lossy(&lin.bytes);
    assert!(
        !meta.contains("residual_domain"),
        "a linear file names no domain"
    );
    let srgb = build(&cap, &params(ResidualDomain::Srgb, 2.0), &NoProgress).unwrap();
    assert_eq!(srgb.model.meta.shadow_resolution, Some(1024));
    // Decoding again gives the same model.
    let again = wavetex::Model::from_bytes(&srgb.bytes).unwrap();
    assert_eq!(again.residual[0].data, srgb.model.residual[0].data);
}

/// `bytes` with META edited by `f` (the CRCs rewritten by the container).
fn with_meta(bytes: &[u8], f: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let c = wavetex_codec::container::Container::from_bytes(bytes).unwrap();
    let mut meta = c.meta().unwrap();
    f(&mut meta);
    let mut out = wavetex_codec::container::Container::with_meta(&meta).unwrap();
    for s in c.sections.iter().skip(1) {
        out.push(s.tag, s.data.clone());
    }
    out.to_bytes().unwrap()
}

#[test]
fn inconsistent_display_keys_are_refused_naming_meta() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = torus_capture(tmp.path());
    let srgb = build(&cap, &params(ResidualDomain::Srgb, 2.0), &NoProgress).unwrap();
    let lin = build(&cap, &params(ResidualDomain::Linear, 2.0), &NoProgress).unwrap();
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (
            with_meta(&srgb.bytes, |m| {
                m.as_object_mut().unwrap().remove("shadow_resolution");
            }),
            "shadow_resolution",
        ),
        (
            with_meta(&srgb.bytes, |m| m["shadow_resolution"] = 1_000_000.into()),
            "shadow_resolution",
        ),
        (
            with_meta(&srgb.bytes, |m| m["display_pedestal"] = (-1.0).into()),
            "display_pedestal",
        ),
        (
            with_meta(&srgb.bytes, |m| m["format"] = "wavetex-model/4".into()),
            "residual_domain",
        ),
        (
            with_meta(&lin.bytes, |m| m["format"] = "wavetex-model/5".into()),
            "residual_domain",
        ),
    ];
    for (bytes, word) in cases {
        let e = wavetex::Model::from_bytes(&bytes).unwrap_err();
        let mut err = e.to_string();
        let mut source = std::error::Error::source(&e);
        while let Some(s) = source {
            err.push_str(&format!(": {s}"));
            source = s.source();
        }
        assert!(err.contains("META") && err.contains(word), "{err}");
    }
}
