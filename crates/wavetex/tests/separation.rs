//! The separations without polarizers (`--separation color|multiview`) on a synthetic capture
//! with known diffuse and specular layers.
//!
//! The synthetic capture's filtered images are its rendered diffuse layer alone (no leakage, no
//! noise), so the circular separation's unwrapped diffuse is the true diffuse in texel space; the
//! unfiltered-only separations must come close to it over the observed, lit texel-views, and
//! their builds must be byte-identical whatever the thread count.

use wavetex::synth::{synthesize, SynthParams};
use wavetex::{build, BuildParams, Built, NoProgress, Separation};
use wavetex_capture::Capture;

fn capture(dir: &std::path::Path) -> Capture {
    let mut p = SynthParams::default();
    p.rig.size = 40;
    p.views = 16;
    p.rings = 10;
    p.heldout = false;
    p.seed = 7;
    p.materials.ks = [0.3, 0.3, 0.3];
    // Highlights this strong clip at exposure 1, and texel-views next to clipped pixels are
    // unobserved (`wavetex_capture::unwrap`, "Saturated pixels"): expose so that they do not.
    p.effects.exposure = 0.5;
    synthesize(dir, &p).expect("synthesize");
    Capture::open(dir).expect("open synthetic capture")
}

fn built(cap: &Capture, separation: Separation) -> Built {
    build(
        cap,
        &BuildParams {
            keep: 2.0,
            separation: Some(separation),
            ..BuildParams::default()
        },
        &NoProgress,
    )
    .expect("build")
}

/// RMSE of `a`'s diffuse against `truth`'s over texel-views observed and lit, relative to the
/// RMS of the true diffuse there; and the same for the specular, relative to the diffuse's RMS.
fn errors(a: &Built, truth: &Built) -> (f64, f64) {
    let (ea, et) = (&a.encoder, &truth.encoder);
    let mut err_d = 0.0;
    let mut err_s = 0.0;
    let mut sum = 0.0;
    let mut n = 0usize;
    for k in 0..et.diffuse.data.len() {
        if et.weight[k] <= 0.0 || !et.lit[k] {
            continue;
        }
        for c in 0..3 {
            let t = f64::from(et.diffuse.data[k][c]);
            err_d += (f64::from(ea.diffuse.data[k][c]) - t).powi(2);
            err_s +=
                (f64::from(ea.specular.data[k][c]) - f64::from(et.specular.data[k][c])).powi(2);
            sum += t * t;
            n += 1;
        }
    }
    assert!(n > 1000, "too few observed texel-views: {n}");
    ((err_d / sum).sqrt(), (err_s / sum).sqrt())
}

#[test]
fn unfiltered_separations_recover_the_diffuse() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = capture(dir.path());
    let truth = built(&cap, Separation::Circular);
    // Not separating at all (every unfiltered value called diffuse) errs by the specular's RMS;
    // the capture's highlights must make that large enough to tell a separation from none.
    let et = &truth.encoder;
    let (mut none, mut sum) = (0.0, 0.0);
    for k in 0..et.diffuse.data.len() {
        if et.weight[k] > 0.0 && et.lit[k] {
            for c in 0..3 {
                none += f64::from(et.specular.data[k][c]).powi(2);
                sum += f64::from(et.diffuse.data[k][c]).powi(2);
            }
        }
    }
    let none = (none / sum).sqrt();
    eprintln!("no separation: relative diffuse RMSE {none:.4}");
    assert!(
        none > 0.1,
        "the capture's highlights are too weak to test: {none:.4}"
    );
    // Each separation must remove at least a quarter of that error (measured: multiview 0.080,
    // color 0.072 against 0.206 for none; at exposure 1, before clipped texel-views were
    // unobserved, 0.090 and 0.095 against 0.146; the rest is mostly Lambertian shading with the mesh's
    // normals, which the circular split does not need).
    let bound = 0.75 * none;
    for method in [Separation::Multiview, Separation::Color] {
        let b = built(&cap, method);
        // The unwrapped observations are the same in every build: only the split differs.
        assert_eq!(
            b.encoder.weight, truth.encoder.weight,
            "{method:?}: weights"
        );
        let (ed, es) = errors(&b, &truth);
        eprintln!("{method:?}: relative diffuse RMSE {ed:.4}, specular {es:.4}");
        assert!(
            ed < bound,
            "{method:?}: relative diffuse RMSE {ed:.4} >= {bound:.4}"
        );
        assert!(
            es < bound,
            "{method:?}: relative specular RMSE {es:.4} >= {bound:.4}"
        );
        // diffuse + specular is the unfiltered observation, as in the circular split.
        for k in (0..b.encoder.diffuse.data.len()).step_by(97) {
            for c in 0..3 {
                let sum_b = b.encoder.diffuse.data[k][c] + b.encoder.specular.data[k][c];
                let sum_t = truth.encoder.diffuse.data[k][c] + truth.encoder.specular.data[k][c];
                assert!((sum_b - sum_t).abs() < 1e-4, "{method:?}: texel-view {k}");
            }
        }
    }
}

#[test]
fn unfiltered_separations_are_deterministic_across_thread_counts() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = capture(dir.path());
    for method in [Separation::Multiview, Separation::Color] {
        let files: Vec<Vec<u8>> = [1, 3]
            .iter()
            .map(|&n| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .expect("pool")
                    .install(|| built(&cap, method).bytes)
            })
            .collect();
        assert!(
            files[0] == files[1],
            "{method:?}: files differ between 1 and 3 threads"
        );
    }
}
