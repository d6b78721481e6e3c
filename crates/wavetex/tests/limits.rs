//! Decoder [`Limits`]: decompression and allocation bombs are refused from the header, before the
//! memory they ask for is allocated, with an error naming the section and the limit; normal models
//! decode, and the decode's peak memory (measured with a counting allocator) stays within
//! [`wavetex::model::decode_estimate`] plus the mesh's estimate, so the budget check is an upper
//! bound and not a guess.
//!
//! The bombs re-encode a real small model's sections with the CRCs recomputed
//! (`Container::to_bytes`): the atlas layout's size runs set to 256 x 256 texels per patch with
//! the metadata agreeing (the 28 KB file of issue 18 asked for 9.2 GB this way), or disagreeing, or
//! the metadata alone claiming huge counts.

use std::sync::OnceLock;
use std::time::Instant;

use wavetex::model::{decode_estimate, meta_decode_estimate, Meta};
use wavetex::synth::{synthesize, SynthParams};
use wavetex::{build, BuildParams, Layout, Limits, Model, NoProgress, ResidualMode};
use wavetex_capture::Capture;
use wavetex_codec::container::{compress, decompress_bounded, Container};
use wavetex_codec::CodecError;

// ---------------------------------------------------------------------------------------------
// Counting allocator (`common::counting`), refusing single requests above 2 GiB.

mod common;
use common::counting::{measured, serial, Counting};

#[global_allocator]
static GLOBAL: Counting<{ 2 << 30 }> = Counting;

// ---------------------------------------------------------------------------------------------
// Models.

fn synth_model(layout: Layout, residual: ResidualMode, views: u32) -> Vec<u8> {
    synth_model_sized(layout, residual, views, 32, 8)
}

/// A synthetic model: `size` x `size` views, a sphere-like mesh of `rings` rings.
fn synth_model_sized(
    layout: Layout,
    residual: ResidualMode,
    views: u32,
    size: u32,
    rings: u32,
) -> Vec<u8> {
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut p = SynthParams::default();
    p.rig.size = size;
    p.views = views;
    p.rings = rings;
    synthesize(tmp.path(), &p).expect("synthesize");
    let cap = Capture::open(tmp.path()).expect("open synthetic capture");
    build(
        &cap,
        &BuildParams {
            keep: 2.0,
            layout,
            residual,
            ..BuildParams::default()
        },
        &NoProgress,
    )
    .expect("build")
    .bytes
}

/// The default model (surface layout, unfiltered residual, 8 views), built once.
fn model() -> &'static [u8] {
    static M: OnceLock<Vec<u8>> = OnceLock::new();
    M.get_or_init(|| synth_model(Layout::Surface, ResidualMode::Unfiltered, 8))
}

fn meta_of(c: &Container) -> Meta {
    serde_json::from_slice(c.get(b"META").expect("META")).expect("META JSON")
}

fn set_meta(c: &mut Container, meta: &Meta) {
    let s = c
        .sections
        .iter_mut()
        .find(|s| &s.tag == b"META")
        .expect("META");
    s.data = serde_json::to_vec(meta).expect("META JSON");
}

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

fn get_varint(b: &[u8], pos: &mut usize) -> u64 {
    let mut v = 0u64;
    let mut shift = 0;
    loop {
        let x = b[*pos];
        *pos += 1;
        v |= u64::from(x & 0x7f) << shift;
        if x & 0x80 == 0 {
            return v;
        }
        shift += 7;
    }
}

/// The model with every size run of its (run-coded) atlas layout set to `size` (the patches themselves, gaps
/// and partners, unchanged), recompressed, CRCs recomputed; the metadata's texel count set to
/// the new total when `meta_agrees`. Returns the file and the new texel count.
fn atlas_bomb(bytes: &[u8], size: u64, meta_agrees: bool) -> (Vec<u8>, u64) {
    // The writer codes the atlas by its triangles' classes; the bomb rewrites the run-coded form
    // (which readers still accept) of the same layout.
    let model = Model::from_bytes(bytes).expect("the model decodes");
    // The run-coded form has no corner rule; the bomb only needs the patch sizes.
    let mut layout = model.atlas.layout();
    layout.pairing = wavetex_geometry::Pairing::Neighbours;
    let runs = wavetex::sections::encode_atlas(&model.mesh, &layout).expect("runs");
    let mut c = Container::from_bytes(bytes).expect("container");
    let atls = c
        .sections
        .iter_mut()
        .find(|s| &s.tag == b"ATLS")
        .expect("ATLS");
    atls.data = runs;
    let raw = decompress_bounded(&atls.data, 1 << 24).expect("ATLS raw");
    let mut pos = 0;
    let n_runs = get_varint(&raw, &mut pos);
    let mut out = Vec::new();
    put_varint(&mut out, n_runs);
    let mut texels = 0u64;
    for _ in 0..n_runs {
        let _old = get_varint(&raw, &mut pos);
        let n = get_varint(&raw, &mut pos);
        put_varint(&mut out, size);
        put_varint(&mut out, n);
        texels += n * size * size;
    }
    out.extend_from_slice(&raw[pos..]);
    atls.data = compress(&out).expect("zstd");
    if meta_agrees {
        let mut meta = meta_of(&c);
        meta.texels = texels as usize;
        set_meta(&mut c, &meta);
    }
    (c.to_bytes().expect("re-serialise"), texels)
}

/// The error chain as `anyhow` would print it with `{:#}`.
fn chain(e: &wavetex::Error) -> String {
    let mut s = e.to_string();
    let mut src = std::error::Error::source(e);
    while let Some(x) = src {
        s.push_str(": ");
        s.push_str(&x.to_string());
        src = x.source();
    }
    s
}

fn inner_codec(e: &wavetex::Error) -> Option<&CodecError> {
    match e {
        wavetex::Error::Section { source, .. } => inner_codec(source),
        wavetex::Error::Codec(c) => Some(c),
        _ => None,
    }
}

// ---------------------------------------------------------------------------------------------

/// The reproduction of issue 18, item 1: the atlas's patches grown to 256 x 256 texels and the
/// metadata agreeing. Refused from the metadata's counts with the estimate and the limit in the
/// message, before the atlas (or the mesh) is allocated.
#[test]
fn atlas_bomb_with_agreeing_metadata_is_refused_before_allocating() {
    let _g = serial();
    let bytes = model();
    let (bomb, texels) = atlas_bomb(bytes, 256, true);
    assert!(bomb.len() < 64 << 10, "a small file: {} bytes", bomb.len());
    let meta = meta_of(&Container::from_bytes(&bomb).expect("container"));
    assert_eq!(meta.texels as u64, texels, "the metadata agrees");
    let need = meta_decode_estimate(&meta, 1);
    assert!(need > Limits::default().max_alloc, "the bomb asks {need} B");
    let t = Instant::now();
    let (res, peak) = measured(|| Model::from_bytes(&bomb));
    let dt = t.elapsed();
    let e = res.expect_err("the bomb decoded");
    let msg = chain(&e);
    eprintln!(
        "bomb of {} bytes, {texels} texels: refused in {dt:?}, peak {peak} B: {msg}",
        bomb.len()
    );
    assert!(
        matches!(inner_codec(&e), Some(CodecError::MemoryLimit { needed, limit, .. })
            if *needed == need && *limit == Limits::default().max_alloc),
        "{msg}"
    );
    assert!(msg.starts_with("META section"), "{msg}");
    assert!(msg.contains(&texels.to_string()), "{msg}");
    assert!(
        msg.contains("1,073,741,824 bytes"),
        "names the limit: {msg}"
    );
    assert!(msg.contains("--max-memory"), "names the option: {msg}");
    // Refused from the header: nothing proportional to the texels was allocated.
    assert!(
        peak < 4 * bomb.len() + (1 << 20),
        "peak {peak} B for a {} B file",
        bomb.len()
    );
}

/// The same atlas with the metadata keeping the true count: the atlas decoder sums its size runs
/// and refuses before reading a patch; and a texel count above `max_texels` is refused by name
/// even with an unlimited memory budget.
#[test]
fn atlas_bomb_with_disagreeing_metadata_and_texel_limit() {
    let _g = serial();
    let bytes = model();
    let (bomb, texels) = atlas_bomb(bytes, 256, false);
    let (res, peak) = measured(|| Model::from_bytes(&bomb));
    let e = res.expect_err("the bomb decoded");
    let msg = chain(&e);
    assert!(msg.starts_with("ATLS section"), "{msg}");
    assert!(msg.contains(&format!("{texels} texels")), "{msg}");
    assert!(peak < 8 << 20, "peak {peak} B");

    let (bomb, texels) = atlas_bomb(bytes, 256, true);
    let limits = Limits {
        max_texels: texels - 1,
        ..Limits::no_limits()
    };
    let (res, peak) = measured(|| Model::from_bytes_with(&bomb, &limits));
    let e = res.expect_err("decoded above max_texels");
    let msg = chain(&e);
    assert!(
        matches!(inner_codec(&e), Some(CodecError::Limits { .. })),
        "{msg}"
    );
    assert!(
        msg.contains("max_texels") && msg.starts_with("META"),
        "{msg}"
    );
    assert!(peak < 8 << 20, "peak {peak} B");
}

/// Metadata claiming more views than the format or the caller allows, or views whose residual
/// would not fit the budget: refused from META alone.
#[test]
fn metadata_view_and_component_claims_are_bounded() {
    let _g = serial();
    let bytes = model();
    let mut c = Container::from_bytes(bytes).expect("container");
    let mut meta = meta_of(&c);
    meta.views = 1 << 20;
    set_meta(&mut c, &meta);
    let b = c.to_bytes().expect("bytes");
    let e = Model::from_bytes(&b).expect_err("2^20 views");
    let msg = chain(&e);
    assert!(msg.contains("views") && msg.contains("max_views"), "{msg}");

    let limits = Limits {
        max_views: 4,
        ..Limits::default()
    };
    let e = Model::from_bytes_with(bytes, &limits).expect_err("8 views above max_views 4");
    assert!(chain(&e).contains("max_views"), "{}", chain(&e));

    // The residual header's component count must be the one the metadata (and the budget) has.
    let mut c = Container::from_bytes(bytes).expect("container");
    let resd = c
        .sections
        .iter_mut()
        .find(|s| &s.tag == b"RESD")
        .expect("RESD");
    assert_eq!(resd.data[5], 1, "unfiltered: one component");
    resd.data[5] = 2;
    let b = c.to_bytes().expect("bytes");
    let e = Model::from_bytes(&b).expect_err("2 components for unfiltered");
    let msg = chain(&e);
    assert!(
        msg.starts_with("RESD section") && msg.contains("2 components"),
        "{msg}"
    );
}

/// A normal model decodes with the default limits and with a budget just above its estimate, and
/// is refused, naming the budget, just below it; the measured peak of every layout and residual
/// mode stays under the estimate (so refusals never hit a file that would have fitted) and
/// within a small factor of it (so the estimate is not so loose that it refuses fitting files).
#[test]
fn normal_models_decode_within_their_estimate() {
    let _g = serial();
    for (layout, residual, views, size, rings) in [
        (Layout::Surface, ResidualMode::Unfiltered, 8, 32, 8),
        (Layout::Surface, ResidualMode::Separate, 16, 32, 8),
        (Layout::Patches, ResidualMode::Unfiltered, 8, 32, 8),
        (Layout::Patches, ResidualMode::Separate, 16, 32, 8),
        (Layout::Surface, ResidualMode::Separate, 12, 96, 16),
        (Layout::Patches, ResidualMode::Separate, 12, 96, 16),
    ] {
        let bytes = synth_model_sized(layout, residual, views, size, rings);
        let c = Container::from_bytes(&bytes).expect("container");
        let meta = meta_of(&c);
        let comps = if residual == ResidualMode::Separate {
            2
        } else {
            1
        };
        let model_est = meta_decode_estimate(&meta, comps);
        let (res, peak) = measured(|| Model::from_bytes(&bytes));
        let m = res.expect("a normal model decodes");
        let mesh_est = wavetex_codec::mesh::decode_estimate(
            m.mesh.positions.len() as u64,
            m.mesh.triangles.len() as u64,
        );
        let est = model_est + mesh_est;
        let file = 2 * bytes.len() as u64;
        eprintln!(
            "{layout} {residual:?}: {} texels x {views} views, {} B file: peak {peak} B, \
             estimate {est} B (model {model_est} + mesh {mesh_est}), ratio {:.2}",
            meta.texels,
            bytes.len(),
            est as f64 / peak as f64
        );
        assert!(
            (peak as u64) <= est + file,
            "{layout} {residual:?}: peak {peak} B above the estimate {est} B"
        );
        assert!(
            est <= 8 * peak as u64 + (8 << 20),
            "{layout} {residual:?}: estimate {est} B far above the peak {peak} B"
        );
        drop(m);
        Model::from_bytes_with(&bytes, &Limits::with_max_alloc(est))
            .expect("decodes at its estimate");
        let e = Model::from_bytes_with(&bytes, &Limits::with_max_alloc(model_est - 1))
            .expect_err("refused below its estimate");
        let msg = chain(&e);
        assert!(
            matches!(inner_codec(&e), Some(CodecError::MemoryLimit { .. })),
            "{msg}"
        );
        assert!(msg.starts_with("META section"), "{msg}");
        // The mesh's share comes out of the same budget.
        let e = Model::from_bytes_with(&bytes, &Limits::with_max_alloc(model_est + mesh_est / 2))
            .expect_err("refused without room for the mesh");
        assert!(chain(&e).starts_with("MESH section"), "{}", chain(&e));
    }
}

/// On demand (what `render` and `view` decode), the measured peak of decoding and reconstructing
/// a captured view stays under the on-demand estimate plus what the residual section reserved,
/// and, where the residual outweighs the decode's fixed costs, below the whole decode's peak.
/// (The small model's whole residual is 115 KB, 1,202 texels x 8 views, against 0.7-0.9 MB of
/// everything else; since shadow tests hold no whole map, session 21, its whole decode measures
/// 677-943 KB by thread scheduling, against 749 KB on demand, so that comparison says nothing.)
#[test]
fn on_demand_decodes_and_a_view_stay_within_their_estimate() {
    let _g = serial();
    for (views, size, rings) in [(8, 32, 8), (24, 96, 16)] {
        let bytes = synth_model_sized(
            Layout::Surface,
            ResidualMode::Unfiltered,
            views,
            size,
            rings,
        );
        let meta = meta_of(&Container::from_bytes(&bytes).expect("container"));
        let (_, whole_peak) = measured(|| Model::from_bytes(&bytes).expect("decode"));
        let params = wavetex::model::DecodeParams::on_demand(Limits::default());
        let opts = wavetex::RenderOptions {
            shadow_resolution: 256,
            ..wavetex::RenderOptions::default()
        };
        let (res, peak) = measured(|| {
            let m = Model::from_bytes_params(&bytes, &params).expect("decode on demand");
            let n = m.texel_values(&m.conditions[1], &opts).len();
            (m, n)
        });
        let (m, n) = res;
        assert_eq!(n, meta.texels);
        let coded = m.coded_residual().expect("on demand");
        let mesh_est = wavetex_codec::mesh::decode_estimate(
            m.mesh.positions.len() as u64,
            m.mesh.triangles.len() as u64,
        );
        let est =
            wavetex::model::on_demand_decode_estimate(&meta) + coded.reserved_bytes() + mesh_est;
        eprintln!(
            "on demand: {} texels x {views} views, {} B file: peak {peak} B (whole decode \
             {whole_peak} B), estimate {est} B",
            meta.texels,
            bytes.len()
        );
        assert!(
            (peak as u64) <= est + 2 * bytes.len() as u64,
            "peak {peak} B above the estimate {est} B"
        );
        if meta.texels * views as usize >= 100_000 {
            assert!(
                peak < whole_peak,
                "on demand {peak} B, whole {whole_peak} B"
            );
        }
    }
}

/// `Model::open_with` refuses a file larger than the budget before reading it.
#[test]
fn open_refuses_a_file_larger_than_the_budget() {
    let _g = serial();
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("m.wtex");
    std::fs::write(&p, model()).expect("write");
    Model::open_with(&p, &Limits::default()).expect("opens");
    let e = Model::open_with(&p, &Limits::with_max_alloc(1000)).expect_err("refused");
    let msg = chain(&e);
    assert!(
        msg.contains("m.wtex") && msg.contains("memory limit"),
        "{msg}"
    );
}

/// The inputs kept in `tests/regression/` (decoder bombs and what fuzzing found): each is refused
/// with a clean error naming a section, without allocating what it asks for.
#[test]
fn regression_inputs_are_refused_cleanly() {
    let _g = serial();
    let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/regression"));
    let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(dir)
        .expect("tests/regression")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "wtex"))
        .collect();
    files.sort();
    assert!(
        !files.is_empty(),
        "no regression inputs in {}",
        dir.display()
    );
    for f in &files {
        let b = std::fs::read(f).expect("read regression input");
        let (res, peak) = measured(|| {
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| Model::from_bytes(&b)))
        });
        let res = res.unwrap_or_else(|_| panic!("{}: decode panicked", f.display()));
        let e = match res {
            Ok(_) => panic!("{}: decoded", f.display()),
            Err(e) => e,
        };
        let msg = chain(&e);
        assert!(
            matches!(e, wavetex::Error::Section { .. }) || msg.contains("section"),
            "{}: {msg}",
            f.display()
        );
        assert!(
            peak < 4 * b.len() + (16 << 20),
            "{}: peak {peak} B",
            f.display()
        );
    }
}

/// Atlas bombs that fit the budget: the metadata's reservation passes, so the atlas is built, but
/// the peak stays under the estimate, and the parameter and residual decoders refuse streams too
/// short for the texels (per-byte bounds) before decoding them in full.
#[test]
fn atlas_bombs_within_the_budget_stay_under_their_estimate() {
    let _g = serial();
    let bytes = model();
    let views = meta_of(&Container::from_bytes(bytes).expect("container")).views as u64;
    for size in [4u64, 16, 48] {
        let (bomb, texels) = atlas_bomb(bytes, size, true);
        let est = decode_estimate(texels, views, 1);
        assert!(est <= Limits::default().max_alloc, "size {size}: {est} B");
        let (res, peak) = measured(|| Model::from_bytes(&bomb));
        let msg = match res {
            Ok(_) => "decoded".to_string(),
            Err(e) => chain(&e),
        };
        eprintln!(
            "patches of {size} x {size}: {texels} texels, estimate {est} B, peak {peak} B: {msg}"
        );
        assert!(
            peak as u64 <= est,
            "size {size}: peak {peak} B above the estimate {est} B"
        );
        assert!(
            msg.starts_with("PARM section") || msg.starts_with("RESD section"),
            "size {size}: {msg}"
        );
    }
}
