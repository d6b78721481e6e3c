//! Normal maps: the `NRML` codec (slopes over the mesh normal, RAHT, tree coder) round-trips
//! within its step and refuses damaged streams; on a capture whose images come from a finer
//! surface than its mesh (`synth --mesh-faces`), baking the fine mesh's normals
//! (`--normals-from`) and estimating them from the photographs (`--normals photometric`) both
//! make the reflection model alone and the relit views better than the mesh normals; files with
//! a normal map are `wavetex-model/4`, and a `/4` file without its `NRML` section is refused.

use std::sync::OnceLock;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use wavetex::eval::{heldout_targets, is_relit, score, Target};
use wavetex::model::{MODEL_FORMAT, MODEL_FORMAT_DISPLAY, MODEL_FORMAT_MESH_NORMALS};
use wavetex::surface::{
    decode_normals_surface, encode_normals_surface, normal_from_slopes, normal_slopes,
    surface_weights, MapParams,
};
use wavetex::synth::{synthesize, Shape, SynthParams};
use wavetex::{build, BuildParams, Built, Model, NoProgress, NormalSource, RenderOptions};
use wavetex_capture::Capture;

struct Fixture {
    dir: tempfile::TempDir,
    capture: Capture,
    mesh_normals: Built,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = SynthParams {
            shape: Shape::Bumpy,
            mesh_faces: Some(400),
            views: 24,
            ..SynthParams::default()
        };
        synthesize(dir.path(), &p).expect("synthesize");
        let capture = Capture::open(dir.path()).expect("open");
        let mesh_normals =
            build(&capture, &params(NormalSource::Mesh), &NoProgress).expect("build");
        Fixture {
            dir,
            capture,
            mesh_normals,
        }
    })
}

fn params(normals: NormalSource) -> BuildParams {
    BuildParams {
        keep: 1.0,
        normals,
        ..BuildParams::default()
    }
}

fn weights(m: &Model) -> Vec<f32> {
    let c: Vec<_> = m.conditions.iter().map(|c| c.camera_center).collect();
    surface_weights(&m.atlas, &c)
}

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.dot(b).clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn slopes_invert_and_stay_in_the_tangent_plane() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for _ in 0..500 {
        let m = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize();
        let s = [rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5)];
        let n = normal_from_slopes(&m, s);
        assert!((n.norm() - 1.0).abs() < 1e-12);
        assert!(n.dot(&m) > 0.0);
        let back = normal_slopes(&m, &n);
        assert!(
            (back[0] - s[0]).abs() < 1e-9 && (back[1] - s[1]).abs() < 1e-9,
            "{s:?} {back:?}"
        );
    }
    // The mesh normal itself has zero slopes; a normal facing away codes as the mesh normal.
    let m = Vector3::new(0.0, 0.0, 1.0);
    assert_eq!(normal_slopes(&m, &m), [0.0, 0.0]);
    assert_eq!(normal_slopes(&m, &-m), [0.0, 0.0]);
}

#[test]
fn normal_map_round_trips_within_its_step() {
    let f = fixture();
    let m = &f.mesh_normals.model;
    let w = weights(m);
    let mesh = m.atlas.texel_normals();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let normals: Vec<Vector3<f64>> = mesh
        .iter()
        .map(|n| {
            normal_from_slopes(
                n,
                [rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3)],
            )
        })
        .collect();
    let fine = encode_normals_surface(&m.atlas, &normals, &w, 1e-3, &MapParams::default())
        .expect("encode");
    let dec = decode_normals_surface(&m.atlas, &fine, &w).expect("decode");
    let mut worst = 0.0f64;
    for t in 0..m.atlas.texel_count {
        if m.atlas.is_texel_used(t) {
            worst = worst.max(angle_deg(&dec[t], &normals[t]));
        }
    }
    // A step of 1e-3 slope units is 0.06 degrees; the lightest texels carry a hundredth of the
    // mean weight, so their error may reach ten steps.
    assert!(worst < 1.0, "worst angle {worst} deg");
    // Coarser steps, fewer bytes; a zero step is refused.
    let coarse = encode_normals_surface(&m.atlas, &normals, &w, 0.05, &MapParams::default())
        .expect("encode");
    assert!(
        coarse.len() * 2 < fine.len(),
        "{} vs {}",
        coarse.len(),
        fine.len()
    );
    assert!(encode_normals_surface(&m.atlas, &normals, &w, 0.0, &MapParams::default()).is_err());
    // A step so fine that the slopes leave the coder's range: the error names the map.
    let err = encode_normals_surface(&m.atlas, &normals, &w, 1e-12, &MapParams::default())
        .expect_err("slopes beyond the coder's range")
        .to_string();
    assert!(
        err.contains("normal map (NRML)") && err.contains("slope"),
        "{err}"
    );
    assert!(
        encode_normals_surface(&m.atlas, &normals[1..], &w, 0.01, &MapParams::default()).is_err()
    );
    // The mesh normals cost next to nothing and decode exactly.
    let flat =
        encode_normals_surface(&m.atlas, mesh, &w, 0.01, &MapParams::default()).expect("encode");
    assert!(flat.len() < 64, "{} bytes for the mesh normals", flat.len());
    let dec = decode_normals_surface(&m.atlas, &flat, &w).expect("decode");
    for t in (0..m.atlas.texel_count).filter(|&t| m.atlas.is_texel_used(t)) {
        assert!(angle_deg(&dec[t], &mesh[t]) < 1e-5, "texel {t}");
    }
    // Damaged streams: an error, never a panic.
    for cut in [0usize, 1, 4, fine.len() / 2, fine.len() - 1] {
        assert!(
            decode_normals_surface(&m.atlas, &fine[..cut], &w).is_err(),
            "cut {cut}"
        );
    }
    let mut bad = fine.clone();
    bad[0] = 40;
    assert!(decode_normals_surface(&m.atlas, &bad, &w).is_err());
    let mut bad = fine.clone();
    bad[1..5].copy_from_slice(&f32::NAN.to_le_bytes());
    assert!(decode_normals_surface(&m.atlas, &bad, &w).is_err());
}

fn relit_and_model_only(f: &Fixture, m: &Model) -> (f64, f64) {
    let held = heldout_targets(&f.dir.path().join("heldout.json"), &f.capture).expect("heldout");
    let relit: Vec<Target> = held
        .into_iter()
        .filter(|t| is_relit(t, &f.capture))
        .collect();
    assert!(!relit.is_empty(), "the synthetic capture has relit views");
    let inputs = wavetex::eval::capture_targets(&f.capture).expect("targets");
    let (r, _) = score(m, &relit, &RenderOptions::default()).expect("score");
    let no_residual = RenderOptions {
        residual: false,
        ..RenderOptions::default()
    };
    let (mo, _) = score(m, &inputs, &no_residual).expect("score");
    (r.rmse8, mo.rmse8)
}

#[test]
fn fine_normals_beat_the_mesh_normals_on_a_coarse_mesh() {
    let f = fixture();
    // The default residual is in display units (`/5`), with or without a normal map.
    assert_eq!(f.mesh_normals.model.meta.format, MODEL_FORMAT_DISPLAY);
    assert!(!f.mesh_normals.model.meta.normal_map);
    assert!(f.mesh_normals.model.params.normals.is_empty());
    let (relit_mesh, alone_mesh) = relit_and_model_only(f, &f.mesh_normals.model);
    let fine = f.dir.path().join("fine.obj");
    assert!(
        fine.exists(),
        "synth --mesh-faces writes the rendered surface"
    );
    for source in [NormalSource::Baked(fine), NormalSource::Photometric] {
        let b = build(&f.capture, &params(source.clone()), &NoProgress).expect("build");
        assert_eq!(b.model.meta.format, MODEL_FORMAT_DISPLAY);
        assert!(b.model.meta.normal_map);
        assert!(b.model.sections.iter().any(|s| s.0 == "NRML"));
        assert_eq!(b.model.params.normals.len(), b.model.atlas.texel_count);
        let report = b.report.normals.as_ref().expect("normal report");
        match &source {
            NormalSource::Baked(_) => {
                assert!(
                    report.baked * 10 > b.model.atlas.texel_count * 9,
                    "{report:?}"
                );
                assert!(report.median_distance < 0.01, "{report:?}");
            }
            _ => assert!(report.estimate.as_ref().expect("estimate").fraction_refined > 0.5),
        }
        // The file decodes to the normals the build continued with.
        let again = Model::from_bytes(&b.bytes).expect("decode");
        assert_eq!(again.params.normals, b.model.params.normals);
        let (relit, alone) = relit_and_model_only(f, &b.model);
        eprintln!(
            "{source:?}: relit {relit:.2} (mesh normals {relit_mesh:.2}), model alone \
             {alone:.2} ({alone_mesh:.2})"
        );
        assert!(
            relit < relit_mesh - 1.0,
            "{source:?}: relit {relit} vs {relit_mesh}"
        );
        assert!(
            alone < alone_mesh - 1.0,
            "{source:?}: model {alone} vs {alone_mesh}"
        );
    }
}

/// The container's sections other than `META` (whose JSON records the options asked for).
fn sections_but_meta(bytes: &[u8]) -> Vec<([u8; 4], Vec<u8>)> {
    let c = wavetex_codec::container::Container::from_bytes(bytes).expect("container");
    c.sections
        .into_iter()
        .filter(|s| &s.tag != b"META")
        .map(|s| (s.tag, s.data))
        .collect()
}

fn auto_of(b: &Built) -> wavetex::AutoChoice {
    b.report
        .normals
        .as_ref()
        .and_then(|n| n.auto)
        .expect("auto choice reported")
}

#[test]
fn auto_normals_are_estimated_on_a_coarse_mesh_and_the_mesh_normals_kept_on_the_exact_one() {
    // The coarse fixture: the estimate is taken, and the file is the photometric build's.
    let f = fixture();
    let auto = build(&f.capture, &params(NormalSource::Auto), &NoProgress).expect("build");
    let choice = auto_of(&auto);
    eprintln!("coarse mesh: {choice:?}");
    assert!(choice.photometric, "{choice:?}");
    assert!(choice.deviation_median_deg >= wavetex::normalmap::AUTO_MIN_DEVIATION_DEG);
    let photometric =
        build(&f.capture, &params(NormalSource::Photometric), &NoProgress).expect("build");
    assert_eq!(
        sections_but_meta(&auto.bytes),
        sections_but_meta(&photometric.bytes)
    );

    // A smooth object rendered from its own mesh: the mesh normals stay, and the file is the
    // mesh-normal build's. (Bumpy's images always carry detail finer than its mesh.)
    let dir = tempfile::tempdir().expect("tempdir");
    let p = SynthParams {
        shape: Shape::Blob,
        views: 24,
        ..SynthParams::default()
    };
    synthesize(dir.path(), &p).expect("synthesize");
    let exact = Capture::open(dir.path()).expect("open");
    let auto = build(&exact, &params(NormalSource::Auto), &NoProgress).expect("build");
    let choice = auto_of(&auto);
    eprintln!("exact mesh: {choice:?}");
    assert!(!choice.photometric, "{choice:?}");
    assert!(!auto.model.meta.normal_map);
    let mesh = build(&exact, &params(NormalSource::Mesh), &NoProgress).expect("build");
    assert_eq!(
        sections_but_meta(&auto.bytes),
        sections_but_meta(&mesh.bytes)
    );

    // In the patch layout, auto keeps the mesh normals (a normal map needs the surface layout).
    let patches = BuildParams {
        layout: wavetex::Layout::Patches,
        ..params(NormalSource::Auto)
    };
    let b = build(&f.capture, &patches, &NoProgress).expect("auto in the patch layout");
    assert!(!b.model.meta.normal_map);
}

#[test]
fn a_normal_map_file_without_its_section_is_refused() {
    let f = fixture();
    let fine = f.dir.path().join("fine.obj");
    let b = build(&f.capture, &params(NormalSource::Baked(fine)), &NoProgress).expect("build");
    let mut c = wavetex_codec::container::Container::from_bytes(&b.bytes).expect("container");
    c.sections.retain(|s| &s.tag != b"NRML");
    let err = Model::from_bytes(&c.to_bytes().expect("bytes")).unwrap_err();
    assert!(format!("{err:#}").contains("NRML"), "{err:#}");
}

#[test]
fn normal_sources_need_the_surface_layout_and_a_mesh_in_the_capture_frame() {
    let f = fixture();
    let p = BuildParams {
        layout: wavetex::Layout::Patches,
        ..params(NormalSource::Photometric)
    };
    let err = build(&f.capture, &p, &NoProgress).unwrap_err();
    assert!(err.to_string().contains("normals"), "{err}");
    // A fine mesh moved out of the capture's frame is refused with the measured distance.
    let moved = f.dir.path().join("moved.obj");
    let mut mesh = wavetex_geometry::Mesh::load(&f.dir.path().join("fine.obj")).expect("load");
    for p in &mut mesh.positions {
        p.x += 0.4;
    }
    wavetex::io::write_obj_atomic(&moved, &mesh).expect("write");
    let err = build(&f.capture, &params(NormalSource::Baked(moved)), &NoProgress).unwrap_err();
    assert!(err.to_string().contains("capture's frame"), "{err}");
    let missing = f.dir.path().join("missing.obj");
    let err = build(
        &f.capture,
        &params(NormalSource::Baked(missing)),
        &NoProgress,
    )
    .unwrap_err();
    assert!(err.to_string().contains("missing.obj"), "{err}");
}

#[test]
fn fit_dump_writes_the_normal_map() {
    let f = fixture();
    let out = tempfile::tempdir().expect("tempdir");
    let mut p = wavetex::fitdump::FitDumpParams::default();
    p.build.normals = NormalSource::Baked(f.dir.path().join("fine.obj"));
    let s = wavetex::fitdump::fit_dump(&f.capture, out.path(), &p).expect("dump");
    assert!(s.files.iter().any(|n| n == "normals.png"), "{:?}", s.files);
    let img = image::open(out.path().join("normals.png"))
        .expect("png")
        .to_rgb8();
    let refined = image::open(out.path().join("normals_refined.png"))
        .expect("png")
        .to_luma8();
    // Tangent space: every drawn texel faces outward (blue above half); the bumps of the fine
    // surface tilt most texels visibly.
    let (mut drawn, mut outward, mut marked) = (0usize, 0usize, 0usize);
    for (px, r) in img.pixels().zip(refined.pixels()) {
        if px.0 == [0, 0, 0] {
            continue; // gutter or unused texel
        }
        drawn += 1;
        outward += usize::from(px.0[2] > 128);
        marked += usize::from(r.0[0] == 255);
    }
    assert!(drawn > 0 && outward == drawn, "{outward} of {drawn}");
    assert!(marked * 2 > drawn, "{marked} of {drawn} texels refined");
    // Without a normal map there is none to draw (the default, `auto`, makes one on this
    // coarse mesh).
    let out2 = tempfile::tempdir().expect("tempdir");
    let mut p = wavetex::fitdump::FitDumpParams::default();
    p.build.normals = NormalSource::Mesh;
    let s = wavetex::fitdump::fit_dump(&f.capture, out2.path(), &p).expect("dump");
    assert!(!s.files.iter().any(|n| n.starts_with("normals")));
}

#[test]
fn the_ggx_lobe_is_stored_and_decoded() {
    let f = fixture();
    let mut p = params(NormalSource::Mesh);
    p.fit.specular = wavetex::SpecularModel::Ggx;
    // A linear residual, so that the file is the oldest format with another lobe.
    p.residual_domain = wavetex::ResidualDomain::Linear;
    let b = build(&f.capture, &p, &NoProgress).expect("build");
    assert_eq!(b.model.meta.format, MODEL_FORMAT, "another lobe needs /4");
    assert_eq!(b.model.meta.specular, wavetex::SpecularModel::Ggx);
    assert!(!b.model.meta.normal_map);
    let m = Model::from_bytes(&b.bytes).expect("decode");
    assert_eq!(m.params.lobe, wavetex::SpecularModel::Ggx);
    assert!(m.params.normals.is_empty());
    // The lobe changes the rendering: the same parameters shaded as Torrance-Sparrow differ.
    let cond = &m.conditions[0];
    let opts = RenderOptions {
        residual: false,
        ..RenderOptions::default()
    };
    let ggx = m.texel_values(cond, &opts);
    let mut ts = m.clone();
    ts.params.lobe = wavetex::SpecularModel::TorranceSparrow;
    assert_ne!(ggx, ts.texel_values(cond, &opts));
    // The same file relabelled as wavetex-model/3 (which has only Torrance-Sparrow) is refused.
    let c = wavetex_codec::container::Container::from_bytes(&b.bytes).expect("container");
    let mut meta = c.meta().expect("meta");
    meta["format"] = serde_json::json!(MODEL_FORMAT_MESH_NORMALS);
    let mut relabelled = wavetex_codec::container::Container::with_meta(&meta).expect("meta");
    for s in c.sections.iter().skip(1) {
        relabelled.push(s.tag, s.data.clone());
    }
    let err = Model::from_bytes(&relabelled.to_bytes().expect("bytes")).unwrap_err();
    assert!(format!("{err:#}").contains("META"), "{err:#}");
}

/// On the coarse fixture the photometric normals are refined from the highlights by default:
/// over the fitted texels they come closer to the fine surface's normals (baked into the same
/// atlas) than the diffuse estimate alone, and the relit views are better; the file decodes to
/// the refined normals.
#[test]
fn highlights_bring_the_photometric_normals_toward_the_fine_surface() {
    let f = fixture();
    let with = build(&f.capture, &params(NormalSource::Photometric), &NoProgress).expect("build");
    let report = with.report.normals.as_ref().expect("normal report");
    let h = report.highlights.expect("highlight refinement ran");
    assert!(h.searched > 100, "{h:?}");
    assert!(h.rms_after < h.rms_before, "{h:?}");
    assert_eq!(
        report.bytes,
        with.model
            .sections
            .iter()
            .find(|s| s.0 == "NRML")
            .unwrap()
            .1
    );
    let again = Model::from_bytes(&with.bytes).expect("decode");
    assert_eq!(again.params.normals, with.model.params.normals);
    let without = build(
        &f.capture,
        &BuildParams {
            highlight_normals: None,
            ..params(NormalSource::Photometric)
        },
        &NoProgress,
    )
    .expect("build");
    assert!(without
        .report
        .normals
        .as_ref()
        .unwrap()
        .highlights
        .is_none());
    let fine = build(
        &f.capture,
        &params(NormalSource::Baked(f.dir.path().join("fine.obj"))),
        &NoProgress,
    )
    .expect("build");
    // Baked normals are not refined: the user gave the surface.
    assert!(fine.report.normals.as_ref().unwrap().highlights.is_none());
    let truth = &fine.model.params.normals;
    let median_error = |m: &Model| {
        let mut a: Vec<f64> = (0..m.atlas.texel_count)
            .filter(|&t| with.encoder.fitted.status[t] == wavetex_reflectance::TexelStatus::Fitted)
            .map(|t| angle_deg(&m.params.normals[t], &truth[t]))
            .collect();
        a.sort_by(f64::total_cmp);
        a[a.len() / 2]
    };
    let (e_with, e_without) = (median_error(&with.model), median_error(&without.model));
    let (relit_with, _) = relit_and_model_only(f, &with.model);
    let (relit_without, _) = relit_and_model_only(f, &without.model);
    eprintln!(
        "median angle to the fine normals {e_with:.2} (diffuse estimate {e_without:.2}) deg; \
         relit {relit_with:.3} ({relit_without:.3}); {h:?}"
    );
    assert!(e_with < e_without, "{e_with} vs {e_without}");
    assert!(
        relit_with < relit_without,
        "{relit_with} vs {relit_without}"
    );
}
