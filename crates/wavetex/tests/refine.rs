//! Curved refinement of the capture mesh (`--mesh-refine`, `wavetex::refine`): auto refines a
//! decimated mesh of a smooth object and keeps the mesh the images were made from; the file
//! keeps the coarse mesh and the decoder refines it as the encoder did.

mod common;

use common::input_rmse;
use wavetex::model::{Meta, MODEL_FORMAT_DISPLAY, MODEL_FORMAT_REFINED};
use wavetex::synth::{synthesize, Rig, Shape, SynthParams};
use wavetex::{build, BuildParams, MeshRefine, Model, NoProgress};
use wavetex_capture::Capture;
use wavetex_codec::container::Container;

fn params(mesh_refine: MeshRefine) -> BuildParams {
    BuildParams {
        keep: 1.0,
        mesh_refine,
        ..BuildParams::default()
    }
}

fn sections_but_meta(bytes: &[u8]) -> Vec<([u8; 4], Vec<u8>)> {
    let c = Container::from_bytes(bytes).expect("container");
    c.sections
        .into_iter()
        .filter(|s| &s.tag != b"META")
        .map(|s| (s.tag, s.data))
        .collect()
}

fn with_meta(bytes: &[u8], edit: impl Fn(&mut Meta)) -> Vec<u8> {
    let mut c = Container::from_bytes(bytes).expect("container");
    let s = c
        .sections
        .iter_mut()
        .find(|s| &s.tag == b"META")
        .expect("META");
    let mut meta: Meta = serde_json::from_slice(&s.data).expect("META JSON");
    edit(&mut meta);
    s.data = serde_json::to_vec(&meta).expect("META JSON");
    c.to_bytes().expect("bytes")
}

#[test]
fn auto_refines_a_decimated_torus_and_keeps_the_mesh_of_an_exact_blob() {
    // A smooth torus rendered from a fine tessellation, its capture mesh decimated to about
    // 600 triangles: the flat faces cut inside the surface by about a pixel at 128 x 128.
    let dir = tempfile::tempdir().expect("tempdir");
    let p = SynthParams {
        shape: Shape::Torus,
        mesh_faces: Some(600),
        views: 24,
        rig: Rig {
            size: 128,
            ..Rig::default()
        },
        ..SynthParams::default()
    };
    synthesize(dir.path(), &p).expect("synthesize");
    let capture = Capture::open(dir.path()).expect("open");
    let auto = build(&capture, &params(MeshRefine::Auto), &NoProgress).expect("build");
    let choice = auto.report.mesh_refine_auto.expect("auto choice reported");
    eprintln!("decimated torus: {choice:?}");
    assert!(choice.refined, "{choice:?}");
    assert!(choice.refined_mismatch as f64 <= 0.5 * choice.coarse_mismatch as f64);
    assert_eq!(auto.model.meta.format, MODEL_FORMAT_REFINED);
    assert_eq!(auto.model.meta.mesh_refine, 1);
    assert_eq!(auto.report.mesh_refine, 1);
    // The file holds the coarse mesh; the decoder refines it to the encoder's mesh, bit for bit.
    let unrefined = build(&capture, &params(MeshRefine::None), &NoProgress)
        .expect("build")
        .bytes;
    let coarse = Model::from_bytes(&unrefined).expect("decode");
    let decoded = Model::from_bytes(&auto.bytes).expect("decode");
    assert_eq!(
        decoded.mesh.triangles.len(),
        4 * coarse.mesh.triangles.len()
    );
    assert_eq!(decoded.mesh.positions, auto.model.mesh.positions);
    assert_eq!(decoded.mesh.triangles, auto.model.mesh.triangles);
    assert_eq!(
        Container::from_bytes(&auto.bytes).expect("c").get(b"MESH"),
        Container::from_bytes(&unrefined).expect("c").get(b"MESH")
    );
    // And the input views are better for it, at about the same size.
    let (ra, rn) = (
        input_rmse(&decoded, &capture),
        input_rmse(&coarse, &capture),
    );
    eprintln!(
        "input RMSE refined {ra:.3} ({} B), coarse {rn:.3}",
        auto.bytes.len()
    );
    assert!(ra < 0.9 * rn, "refined {ra} against {rn}");

    // A blob rendered from its own mesh: kept, and the file is the unrefined build's.
    let dir = tempfile::tempdir().expect("tempdir");
    let p = SynthParams {
        shape: Shape::Blob,
        views: 24,
        ..SynthParams::default()
    };
    synthesize(dir.path(), &p).expect("synthesize");
    let exact = Capture::open(dir.path()).expect("open");
    let auto = build(&exact, &params(MeshRefine::Auto), &NoProgress).expect("build");
    let choice = auto.report.mesh_refine_auto.expect("auto choice reported");
    eprintln!("exact blob: {choice:?}");
    assert!(!choice.refined, "{choice:?}");
    assert_eq!(auto.model.meta.format, MODEL_FORMAT_DISPLAY);
    let none = build(&exact, &params(MeshRefine::None), &NoProgress).expect("build");
    assert_eq!(
        sections_but_meta(&auto.bytes),
        sections_but_meta(&none.bytes)
    );
}

#[test]
fn the_refined_format_and_the_levels_must_agree() {
    let (_dir, capture) = common::synth_capture(&SynthParams {
        views: 8,
        ..SynthParams::default()
    });
    let b = build(&capture, &params(MeshRefine::Pn), &NoProgress).expect("build");
    assert_eq!(b.model.meta.format, MODEL_FORMAT_REFINED);
    assert!(b.report.mesh_refine_auto.is_none());
    Model::from_bytes(&b.bytes).expect("decodes");
    for (what, bytes) in [
        ("levels 0", with_meta(&b.bytes, |m| m.mesh_refine = 0)),
        ("levels 9", with_meta(&b.bytes, |m| m.mesh_refine = 9)),
        (
            "older format",
            with_meta(&b.bytes, |m| m.format = MODEL_FORMAT_DISPLAY.into()),
        ),
    ] {
        let err = Model::from_bytes(&bytes).expect_err(what);
        let mut msg = err.to_string();
        let mut src = std::error::Error::source(&err);
        while let Some(e) = src {
            msg += &format!(": {e}");
            src = e.source();
        }
        assert!(
            msg.contains("META") && msg.contains("mesh_refine"),
            "{what}: {msg}"
        );
    }
}
