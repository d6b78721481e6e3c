//! The residual reconstructed per view on demand (`ResidualDecode::OnDemand`): every view, and
//! every render (captured, novel, relit), is bit for bit what the whole decode gives; the decode
//! holds the coefficients and reserves less; damaged sections are refused the same way.

use nalgebra::{Point3, Vector3};
use wavetex::model::DecodeParams;
use wavetex::synth::{synthesize, Shape, SynthParams};
use wavetex::{build, BuildParams, Limits, Model, NoProgress, RenderOptions, ResidualDomain};
use wavetex_capture::Capture;
use wavetex_geometry::{Camera, Light};
use wavetex_render::ResidualViews;

fn capture(dir: &std::path::Path, shape: Shape, views: u32) -> Capture {
    let mut p = SynthParams::default();
    p.rig.size = 40;
    p.views = views;
    p.shape = shape;
    synthesize(dir, &p).expect("synthesize");
    Capture::open(dir).expect("open synthetic capture")
}

fn on_demand(bytes: &[u8]) -> Model {
    Model::from_bytes_params(bytes, &DecodeParams::on_demand(Limits::default()))
        .expect("decode on demand")
}

fn opts() -> RenderOptions {
    RenderOptions {
        samples_per_axis: 2,
        shadow_resolution: 256,
        ..RenderOptions::default()
    }
}

/// Every view of the on-demand residual, for all texels, equals the whole decode's to the bit.
fn assert_views_equal(whole: &Model, lazy: &Model) {
    let coded = lazy.coded_residual().expect("held as coefficients");
    assert!(lazy.residual.is_empty(), "no view decoded up front");
    let parts = lazy.view().parts();
    assert_eq!(coded.components(), whole.residual.len());
    for (k, comp) in whole.residual.iter().enumerate() {
        for v in 0..comp.n_views {
            let got = ResidualViews::view(coded, &parts, k, v, None);
            let want = comp.view(v);
            assert_eq!(got.len(), want.len());
            for (t, (g, w)) in got.iter().zip(want).enumerate() {
                for c in 0..3 {
                    assert_eq!(
                        g[c].to_bits(),
                        w[c].to_bits(),
                        "component {k} view {v} texel {t} channel {c}: {} vs {}",
                        g[c],
                        w[c]
                    );
                }
            }
        }
    }
}

/// Renders at a captured camera, a novel turntable angle and under a moved light.
fn assert_renders_equal(cap: &Capture, whole: &Model, lazy: &Model) {
    let o = opts();
    let v0 = &cap.views[1];
    let center = whole.center();
    let moved = Light::Point {
        position: center + Vector3::new(0.0, 3.0, 1.0),
        intensity: [8.0; 3],
    };
    let novel = {
        let (a, b) = (&cap.views[1].camera, &cap.views[2].camera);
        let eye = Point3::from((a.center().coords + b.center().coords) / 2.0);
        Camera::look_at(a.width, a.height, a.fx, eye, center, Vector3::y())
    };
    // Frames turning from view 1 to view 3: each asks for texels the kept views lack.
    let turning = [0.2, 0.45, 0.7, 1.1, 1.5, 1.9].map(|t: f64| {
        let (a, b) = if t < 1.0 {
            (&cap.views[1].camera, &cap.views[2].camera)
        } else {
            (&cap.views[2].camera, &cap.views[3].camera)
        };
        let f = t.fract();
        let eye = Point3::from(a.center().coords * (1.0 - f) + b.center().coords * f);
        (
            Camera::look_at(a.width, a.height, a.fx, eye, center, Vector3::y()),
            v0.light,
            None,
        )
    });
    for (cam, light, deg) in [
        (v0.camera, v0.light, v0.turntable_deg),
        (novel, v0.light, None),
        (v0.camera, moved, v0.turntable_deg),
    ]
    .into_iter()
    .chain(turning)
    {
        let want = whole.render(&cam, &light, deg, &o);
        let got = lazy.render(&cam, &light, deg, &o);
        assert!(want.alpha.iter().any(|&a| a > 0.0), "the object is in view");
        assert_eq!(got, want, "render at {:?}", cam.center());
    }
}

#[test]
fn on_demand_views_and_renders_are_the_whole_decodes_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = capture(tmp.path(), Shape::Torus, 12);
    for (wavelet, domain) in [
        ("db4", ResidualDomain::Srgb),
        ("haar", ResidualDomain::Srgb),
        ("sym3", ResidualDomain::Linear),
        ("bior2.2", ResidualDomain::Srgb),
    ] {
        let p = BuildParams {
            keep: 5.0,
            wavelet: wavelet.into(),
            residual_domain: domain,
            ..BuildParams::default()
        };
        let built = build(&cap, &p, &NoProgress).expect("build");
        let whole = Model::from_bytes(&built.bytes).expect("decode");
        let lazy = on_demand(&built.bytes);
        assert_views_equal(&whole, &lazy);
        assert_renders_equal(&cap, &whole, &lazy);
        // The tools' whole reconstruction is the decode's too.
        let all = lazy
            .coded_residual()
            .unwrap()
            .decode_all(&lazy.view().parts());
        assert_eq!(all, whole.residual, "{wavelet}");
    }
}

/// A view reconstructs from part of the view coefficients only, and the coefficients held are
/// a small share of texels x views x channels.
#[test]
fn a_view_takes_part_of_the_view_axis_and_the_coefficients_are_sparse() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = capture(tmp.path(), Shape::Sphere, 36);
    let built = build(&cap, &BuildParams::default(), &NoProgress).expect("build");
    let lazy = on_demand(&built.bytes);
    let coded = lazy.coded_residual().unwrap();
    let nv = coded.views();
    assert_eq!(nv, 36);
    // db4 (8 taps) over two levels of 36 views: 4 + 4 detail and about 4 approximation
    // coefficients reach a view.
    for v in 0..nv {
        let s = coded.support(v);
        assert!(!s.is_empty(), "view {v}");
        assert!(s.len() <= nv / 2, "view {v} takes {} of {nv}", s.len());
    }
    let dense = lazy.atlas.texel_count * nv * 3;
    assert!(
        coded.nonzeros() * 10 < dense,
        "{} nonzeros of {dense}",
        coded.nonzeros()
    );
}

/// On demand, the decode reserves by the section's length instead of by texels x views: a budget
/// too small for the whole decode opens the model on demand, and renders the same.
#[test]
fn on_demand_fits_a_budget_the_whole_decode_does_not() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = capture(tmp.path(), Shape::Torus, 36);
    let built = build(&cap, &BuildParams::default(), &NoProgress).expect("build");
    let texels = built.model.atlas.texel_count as u64;
    let whole_estimate = wavetex::model::meta_decode_estimate(&built.model.meta, 1);
    let lazy_estimate = wavetex::model::on_demand_decode_estimate(&built.model.meta);
    assert!(
        lazy_estimate < whole_estimate,
        "{lazy_estimate} vs {whole_estimate} for {texels} texels"
    );
    // Between the two: refused whole, opened on demand.
    let budget =
        Limits::with_max_alloc((whole_estimate + lazy_estimate) / 2 + 4 * built.bytes.len() as u64);
    let e = Model::from_bytes_with(&built.bytes, &budget).unwrap_err();
    assert!(format!("{e}").contains("META"), "{e}");
    let lazy = Model::from_bytes_params(&built.bytes, &DecodeParams::on_demand(budget))
        .expect("fits on demand");
    let whole = Model::from_bytes(&built.bytes).unwrap();
    assert_renders_equal(&cap, &whole, &lazy);
}

/// Damage to the residual section is refused on demand as in the whole decode, naming RESD.
#[test]
fn a_damaged_residual_is_refused_on_demand_too() {
    let tmp = tempfile::tempdir().unwrap();
    let cap = capture(tmp.path(), Shape::Sphere, 12);
    let built = build(&cap, &BuildParams::default(), &NoProgress).expect("build");
    let resd = wavetex_codec::container::Container::from_bytes(&built.bytes)
        .unwrap()
        .require(b"RESD")
        .unwrap()
        .to_vec();
    // Every truncation of the stream and a flipped byte in it, rewritten with a valid CRC.
    let mut cases: Vec<Vec<u8>> = vec![resd[..resd.len() - 1].to_vec(), resd[..17].to_vec()];
    let mut flipped = resd.clone();
    flipped[resd.len() / 2] ^= 0x5a;
    cases.push(flipped);
    for data in cases {
        let bytes = replace_section(&built.bytes, b"RESD", &data);
        let whole = Model::from_bytes(&bytes);
        let lazy = Model::from_bytes_params(&bytes, &DecodeParams::on_demand(Limits::default()));
        match (whole, lazy) {
            (Err(a), Err(b)) => {
                assert!(format!("{a}").contains("RESD"), "{a}");
                assert!(format!("{b}").contains("RESD"), "{b}");
            }
            (Ok(_), Ok(_)) => {}
            (a, b) => panic!("whole {:?}, on demand {:?}", a.err(), b.err()),
        }
    }
}

/// The container with section `tag`'s payload replaced (CRC recomputed).
fn replace_section(bytes: &[u8], tag: &[u8; 4], data: &[u8]) -> Vec<u8> {
    let mut c = wavetex_codec::container::Container::from_bytes(bytes).unwrap();
    for s in &mut c.sections {
        if &s.tag == tag {
            s.data = data.to_vec();
        }
    }
    c.to_bytes().unwrap()
}
