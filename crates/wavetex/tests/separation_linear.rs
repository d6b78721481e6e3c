//! Linear and circular polarizers on the same synthetic scene (issue #17): `synth --filter`
//! writes captures whose `separation` kind and images read back as declared, and on a sphere
//! (a grazing-view band at its rim) `--separation linear`, which undoes the diffuse reflection's
//! Fresnel polarization, recovers the true diffuse better than treating the crossed linear
//! photographs as circular ones; circular polarizers make that error vanish at grazing views.

use wavetex::polarization::Filter;
use wavetex::sepreport::{separation_report, MethodReport, SepReportParams};
use wavetex::synth::{synthesize, Shape, SynthParams};
use wavetex::{build, BuildParams, NoProgress, Separation};
use wavetex_capture::spec::SeparationKind;
use wavetex_capture::Capture;

fn scene(filter: Filter, parallel: bool) -> SynthParams {
    let mut p = SynthParams {
        shape: Shape::Sphere,
        rings: 12,
        views: 8,
        heldout: false,
        filter,
        parallel,
        seed: 3,
        ..SynthParams::default()
    };
    p.rig.size = 40;
    p
}

fn report(cap: &Capture) -> Vec<MethodReport> {
    separation_report(
        cap,
        &SepReportParams {
            methods: vec![Separation::Circular, Separation::Linear],
            ..SepReportParams::default()
        },
        &NoProgress,
    )
    .expect("report")
    .methods
}

#[test]
fn synth_filters_round_trip_through_the_capture_format() {
    let tmp = tempfile::tempdir().unwrap();
    for (filter, parallel, kind) in [
        (Filter::Circular, false, SeparationKind::Circular),
        (Filter::Linear, true, SeparationKind::Linear),
        (Filter::None, false, SeparationKind::None),
    ] {
        let dir = tmp.path().join(filter.name());
        synthesize(&dir, &scene(filter, parallel)).expect("synthesize");
        let cap = Capture::open(&dir).expect("open");
        assert_eq!(cap.separation, kind);
        assert_eq!(cap.uniform_separation(), Some(kind));
        for v in &cap.views {
            assert_eq!(v.separation, kind);
            assert_eq!(v.filtered.is_some(), kind != SeparationKind::None);
            assert_eq!(v.parallel.is_some(), parallel);
        }
        let text = std::fs::read_to_string(dir.join("capture.json")).unwrap();
        // The default kind is not written: a circular capture reads as it always did.
        assert_eq!(
            text.contains("\"separation\""),
            kind != SeparationKind::Circular
        );
        if kind == SeparationKind::None {
            // No filtered photographs: the polarizer separations are refused, naming the field.
            let e = build(&cap, &BuildParams::default(), &NoProgress).unwrap_err();
            assert!(e.to_string().contains("--separation color"), "{e}");
            let e = build(
                &cap,
                &BuildParams {
                    separation: Some(Separation::Linear),
                    ..BuildParams::default()
                },
                &NoProgress,
            )
            .unwrap_err();
            assert!(e.to_string().contains("views[0].filtered"), "{e}");
        }
    }
}

#[test]
fn linear_separation_beats_treating_linear_filters_as_circular() {
    let tmp = tempfile::tempdir().unwrap();
    let lin_dir = tmp.path().join("linear");
    let circ_dir = tmp.path().join("circular");
    synthesize(&lin_dir, &scene(Filter::Linear, false)).expect("synthesize");
    synthesize(&circ_dir, &scene(Filter::Circular, false)).expect("synthesize");
    let lin = report(&Capture::open(&lin_dir).expect("open"));
    let circ = report(&Capture::open(&circ_dir).expect("open"));
    let (as_circular, linear) = (&lin[0], &lin[1]);
    let all = |m: &MethodReport| m.all.expect("ran").rmse;
    let grazing = |m: &MethodReport| m.bands[2];
    eprintln!(
        "linear filters: as circular {:.4} (>80: {:.4}), linear {:.4} (>80: {:.4}); circular filters {:.4} (>80: {:.4})",
        all(as_circular),
        grazing(as_circular).rmse,
        all(linear),
        grazing(linear).rmse,
        all(&circ[0]),
        grazing(&circ[0]).rmse
    );
    assert!(grazing(as_circular).texel_views > 100, "no grazing band");
    assert!(all(linear) < 0.5 * all(as_circular));
    assert!(grazing(linear).rmse < grazing(as_circular).rmse);
    // Circular filters pass the polarized part of the diffuse: nearly no error at grazing views,
    // far below the crossed linear filters' (the paper's argument).
    assert!(grazing(&circ[0]).rmse < 0.1 * grazing(as_circular).rmse);
    // The error of the plain crossed-linear split grows toward grazing views.
    assert!(as_circular.bands[0].relative < as_circular.bands[2].relative);
}

#[test]
fn the_parallel_image_gives_the_same_split_in_the_ideal_model() {
    let tmp = tempfile::tempdir().unwrap();
    let one = tmp.path().join("one");
    let two = tmp.path().join("two");
    synthesize(&one, &scene(Filter::Linear, false)).expect("synthesize");
    synthesize(&two, &scene(Filter::Linear, true)).expect("synthesize");
    let params = BuildParams {
        separation: Some(Separation::Linear),
        ..BuildParams::default()
    };
    let cap_one = Capture::open(&one).unwrap();
    let cap_two = Capture::open(&two).unwrap();
    // The scene's unfiltered photographs clip where a bright checker channel plus its highlight
    // passes 1 (the filtered and parallel ones, through t ~ 0.7, mostly do not): the case that
    // made the two forms differ by 0.54 while unwrapping let the clipped codes into observed
    // texel-views. Saturated pixels carry no measurement in either form.
    let saturated: usize = cap_one
        .views
        .iter()
        .map(|v| v.unfiltered.valid.iter().filter(|&&ok| !ok).count())
        .sum();
    assert!(
        saturated > 50,
        "{saturated} saturated pixels: the scene no longer clips"
    );
    let a = build(&cap_one, &params, &NoProgress).expect("build");
    let b = build(&cap_two, &params, &NoProgress).expect("build");
    // gain/2 (I_par - I_crossed) = I_unfiltered - gain I_crossed without noise: the same
    // specular up to the 16-bit quantization of three images.
    let (mut se, mut ss, mut n) = (0.0f64, 0.0f64, 0usize);
    for k in 0..a.encoder.weight.len() {
        if a.encoder.weight[k] <= 0.0 || b.encoder.weight[k] <= 0.0 {
            continue;
        }
        for c in 0..3 {
            let (x, y) = (a.encoder.specular.data[k][c], b.encoder.specular.data[k][c]);
            se += f64::from(x - y).powi(2);
            ss += f64::from(x).powi(2);
            n += 1;
        }
    }
    assert!(n > 1000);
    let rel = (se / ss).sqrt();
    assert!(
        rel < 0.02,
        "two-image specular differs by {rel:.4} (relative)"
    );
}

/// Saturated pixels carry no measurement: the texel-views unwrapping keeps as observed in a
/// capture whose unfiltered photographs clip hold what the same scene photographed at half the
/// exposure (nothing clipped) holds, doubled, not the clipped codes spread by the bilinear start
/// and the least squares into the neighbouring texels. Measured on the one-image specular
/// (`unfiltered - gain * filtered`, the small part, where clipping shows): before the masks of
/// `unwrap::view_masks` 0.293 (least squares) and 0.090 (bilinear) relative to the truth's RMS.
#[test]
fn clipped_pixels_do_not_leak_into_observed_texel_views() {
    use wavetex_capture::{UnwrapMethod, UnwrapParams};
    let tmp = tempfile::tempdir().unwrap();
    let mut caps = Vec::new();
    for (name, exposure) in [("full", 1.0), ("half", 0.5)] {
        let dir = tmp.path().join(name);
        let mut p = scene(Filter::Linear, false);
        p.effects.exposure = exposure;
        synthesize(&dir, &p).expect("synthesize");
        caps.push(Capture::open(&dir).expect("open"));
    }
    let saturated = |cap: &Capture| -> usize {
        cap.views
            .iter()
            .map(|v| v.unfiltered.valid.iter().filter(|&&ok| !ok).count())
            .sum()
    };
    let (sat_full, sat_half) = (saturated(&caps[0]), saturated(&caps[1]));
    assert!(
        sat_full > 50 && sat_half == 0,
        "{sat_full} / {sat_half} saturated pixels"
    );
    // Bilinear: a texel's value is its four pixels, so an untainted one is exact up to the
    // 16-bit quantization. Least squares: the rows next to clipped pixels are dropped at full
    // exposure and kept at half, so the texels there lean more on their start (measured 0.053).
    for (method, tolerance) in [
        (UnwrapMethod::Bilinear, 0.01),
        (UnwrapMethod::LeastSquares, 0.1),
    ] {
        let params = UnwrapParams {
            method,
            ..UnwrapParams::default()
        };
        let full = wavetex_capture::unwrap(&caps[0], &params).expect("unwrap");
        let half = wavetex_capture::unwrap(&caps[1], &params).expect("unwrap");
        assert_eq!(full.atlas.texel_count, half.atlas.texel_count);
        let (mut se, mut ss, mut n) = (0.0f64, 0.0f64, 0usize);
        for k in 0..full.weight.len() {
            if full.weight[k] <= 0.0 {
                continue;
            }
            assert!(
                half.weight[k] > 0.0,
                "texel-view {k} observed only where it clips"
            );
            for c in 0..3 {
                let x = full.unfiltered.data[k][c] - full.diffuse.data[k][c];
                let y = 2.0 * (half.unfiltered.data[k][c] - half.diffuse.data[k][c]);
                se += f64::from(x - y).powi(2);
                ss += f64::from(y).powi(2);
                n += 1;
            }
        }
        assert!(n > 1000);
        let rel = (se / ss).sqrt();
        eprintln!("{method:?}: observed specular against twice the half-exposure one: {rel:.4}");
        assert!(rel < tolerance, "{method:?}: relative difference {rel:.4}");
    }
}
