//! Determinism: the same capture and options give byte-identical `.wtex` files whatever the
//! rayon thread count, and the same rendered pixels.
//!
//! One small synthetic capture is built in a pool of 1 thread, twice in a pool of 2 threads and
//! once in a pool of 3 threads; the files must be identical byte for byte, and a view rendered
//! from each decoded model (in its pool) must be identical bit for bit.

use wavetex::synth::{synthesize, SynthParams};
use wavetex::{build, BuildParams, Model, NoProgress, RenderOptions, Rendered};
use wavetex_capture::Capture;

fn small_capture(dir: &std::path::Path) -> Capture {
    let mut p = SynthParams::default();
    p.rig.size = 32;
    p.views = 8;
    p.rings = 8;
    synthesize(dir, &p).expect("synthesize");
    Capture::open(dir).expect("open synthetic capture")
}

fn pool(n: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .expect("rayon pool")
}

/// Builds `cap` in `pool` and renders view 3 (with the residual) and a novel light from the
/// decoded file, also in `pool`.
fn build_and_render(pool: &rayon::ThreadPool, cap: &Capture) -> (Vec<u8>, Vec<Rendered>) {
    pool.install(|| {
        let built = build(
            cap,
            &BuildParams {
                keep: 2.0,
                ..BuildParams::default()
            },
            &NoProgress,
        )
        .expect("build");
        let model = Model::from_bytes(&built.bytes).expect("decode");
        let v = &cap.views[3];
        let opts = RenderOptions {
            shadow_resolution: 256,
            ..RenderOptions::default()
        };
        let a = model.render(&v.camera, &v.light, v.turntable_deg, &opts);
        let w = &cap.views[5];
        let b = model.render(&w.camera, &v.light, Some(17.0), &opts);
        (built.bytes, vec![a, b])
    })
}

/// First index where two byte strings differ, for the failure message.
fn first_difference(a: &[u8], b: &[u8]) -> Option<usize> {
    a.iter()
        .zip(b)
        .position(|(x, y)| x != y)
        .or((a.len() != b.len()).then(|| a.len().min(b.len())))
}

fn assert_same_bytes(what: &str, a: &[u8], b: &[u8]) {
    assert!(
        a == b,
        "{what}: files differ ({} vs {} bytes, first difference at byte {:?})",
        a.len(),
        b.len(),
        first_difference(a, b)
    );
}

/// Bit-exact comparison (NaN-safe, unlike `PartialEq` on `f32`).
fn assert_same_pixels(what: &str, a: &Rendered, b: &Rendered) {
    assert_eq!(
        (a.width, a.height),
        (b.width, b.height),
        "{what}: image size"
    );
    assert_eq!(a.rgb.len(), b.rgb.len(), "{what}: pixel count");
    let bits = |r: &Rendered| -> Vec<u32> {
        r.rgb
            .iter()
            .flat_map(|p| p.iter().map(|x| x.to_bits()))
            .chain(r.alpha.iter().map(|x| x.to_bits()))
            .collect()
    };
    let (x, y) = (bits(a), bits(b));
    let diff = x.iter().zip(&y).filter(|(p, q)| p != q).count();
    assert_eq!(diff, 0, "{what}: {diff} of {} values differ", x.len());
}

#[test]
fn same_file_and_pixels_with_1_2_and_3_threads() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let cap = small_capture(tmp.path());
    let (p1, p2, p3) = (pool(1), pool(2), pool(3));
    let (b1, r1) = build_and_render(&p1, &cap);
    let (b2, r2) = build_and_render(&p2, &cap);
    let (b2again, r2again) = build_and_render(&p2, &cap);
    let (b3, r3) = build_and_render(&p3, &cap);
    assert!(b1.len() > 100, "a real file was built ({} bytes)", b1.len());
    // Renders are not trivially empty (so equality below means something).
    assert!(
        r1[0].alpha.iter().any(|&a| a > 0.5),
        "view 3 covers some pixels"
    );
    assert!(
        r1[0].rgb.iter().any(|p| p.iter().any(|&x| x > 0.0)),
        "view 3 has some light"
    );

    assert_same_bytes("same pool (2 threads), two builds", &b2, &b2again);
    assert_same_bytes("1 vs 2 threads", &b1, &b2);
    assert_same_bytes("1 vs 3 threads", &b1, &b3);
    for (k, name) in ["captured view 3", "novel view"].iter().enumerate() {
        assert_same_pixels(&format!("{name}, same pool twice"), &r2[k], &r2again[k]);
        assert_same_pixels(&format!("{name}, 1 vs 2 threads"), &r1[k], &r2[k]);
        assert_same_pixels(&format!("{name}, 1 vs 3 threads"), &r1[k], &r3[k]);
    }
}

#[test]
fn same_file_from_a_fresh_read_of_the_capture() {
    // Re-opening the capture folder (a second, independent `Capture`) changes nothing.
    let tmp = tempfile::tempdir().expect("tempdir");
    let cap_a = small_capture(tmp.path());
    let cap_b = Capture::open(tmp.path()).expect("reopen");
    let p = pool(2);
    let params = BuildParams {
        keep: 2.0,
        ..BuildParams::default()
    };
    let a = p
        .install(|| build(&cap_a, &params, &NoProgress))
        .expect("build a");
    let b = p
        .install(|| build(&cap_b, &params, &NoProgress))
        .expect("build b");
    assert_same_bytes("two reads of one capture", &a.bytes, &b.bytes);
}

#[test]
fn folder_name_only_reaches_the_metadata_summary() {
    // The same synthetic capture written to two folders: every binary section is identical, and
    // META differs at most in `summary.capture` (the source path, recorded on purpose).
    let (ta, tb) = (
        tempfile::tempdir().expect("tempdir"),
        tempfile::tempdir().expect("tempdir"),
    );
    let (cap_a, cap_b) = (small_capture(ta.path()), small_capture(tb.path()));
    let p = pool(2);
    let params = BuildParams {
        keep: 2.0,
        ..BuildParams::default()
    };
    let a = p
        .install(|| build(&cap_a, &params, &NoProgress))
        .expect("build a");
    let b = p
        .install(|| build(&cap_b, &params, &NoProgress))
        .expect("build b");
    let ca = wavetex_codec::container::Container::from_bytes(&a.bytes).expect("container a");
    let cb = wavetex_codec::container::Container::from_bytes(&b.bytes).expect("container b");
    assert_eq!(ca.sections.len(), cb.sections.len());
    for (x, y) in ca.sections.iter().zip(&cb.sections).skip(1) {
        assert_eq!(x.tag, y.tag);
        assert_same_bytes(&wavetex_codec::container::tag_str(&x.tag), &x.data, &y.data);
    }
    let (mut ma, mut mb) = (ca.meta().expect("meta a"), cb.meta().expect("meta b"));
    for m in [&mut ma, &mut mb] {
        if let Some(s) = m.get_mut("summary").and_then(|s| s.as_object_mut()) {
            s.remove("capture");
        }
    }
    assert_eq!(ma, mb, "META differs beyond summary.capture");
}

#[test]
fn same_file_when_the_images_are_decoded_where_used() {
    // A capture opened with no room for held images (each view decoded again by unwrapping and
    // by the residual's re-solve, `View::images`) builds the same file as one holding them.
    let tmp = tempfile::tempdir().expect("tempdir");
    let held = small_capture(tmp.path());
    let streamed = Capture::open_with(
        tmp.path(),
        &wavetex_capture::ReadParams {
            max_held_image_bytes: 0,
            ..wavetex_capture::ReadParams::default()
        },
    )
    .expect("open without held images");
    assert!(held.views.iter().all(|v| v.images_held()));
    assert!(streamed.views.iter().all(|v| !v.images_held()));
    assert!(
        streamed.views.iter().all(|v| v.unfiltered.is_empty()),
        "nothing is held"
    );
    assert_eq!(held.warnings, streamed.warnings, "the same checks ran");
    let p = pool(2);
    for residual_prior in [true, false] {
        let params = BuildParams {
            keep: 2.0,
            residual_prior,
            ..BuildParams::default()
        };
        let a = p
            .install(|| build(&held, &params, &NoProgress))
            .expect("build held");
        let b = p
            .install(|| build(&streamed, &params, &NoProgress))
            .expect("build streamed");
        assert_same_bytes(
            &format!("held vs decoded where used (residual prior {residual_prior})"),
            &a.bytes,
            &b.bytes,
        );
    }
}
