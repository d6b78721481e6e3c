//! `docs/FORMAT.md` is true of a real file: a model built from a synthetic capture and written
//! to disk is parsed here by hand, with nothing but the byte layout the document gives
//! (container header and table, `COND`, the `PARM` and `RESD` headers, the block-image headers
//! inside `PARM`), and every length is checked to add up.

use wavetex::synth::{synthesize, SynthParams};
use wavetex::{build, BuildParams, Layout, Model, NoProgress};
use wavetex_capture::Capture;

fn u16_at(b: &[u8], o: usize) -> u16 {
    u16::from_le_bytes([b[o], b[o + 1]])
}
fn u32_at(b: &[u8], o: usize) -> u32 {
    u32::from_le_bytes(b[o..o + 4].try_into().unwrap())
}
fn u64_at(b: &[u8], o: usize) -> u64 {
    u64::from_le_bytes(b[o..o + 8].try_into().unwrap())
}
fn f32_at(b: &[u8], o: usize) -> f32 {
    f32::from_le_bytes(b[o..o + 4].try_into().unwrap())
}

/// Section 5: `channels u8`, per channel `step f32, length u32`, then the streams. Returns the
/// channel count after checking that the lengths add up to the stream.
fn block_image_channels(s: &[u8]) -> usize {
    let ch = s[0] as usize;
    let mut total = 1 + 8 * ch;
    for c in 0..ch {
        let step = f32_at(s, 1 + 8 * c);
        assert!(step.is_finite() && step > 0.0, "channel {c} step {step}");
        total += u32_at(s, 1 + 8 * c + 4) as usize;
    }
    assert_eq!(total, s.len(), "block image lengths add up");
    ch
}

fn trailing_zeros_min(n: usize, max: u32) -> u8 {
    n.trailing_zeros().min(max) as u8
}

/// A small synthetic capture (40 x 40, 12 views) in a temporary folder.
fn small_capture() -> (tempfile::TempDir, Capture) {
    let tmp = tempfile::tempdir().unwrap();
    let mut p = SynthParams::default();
    p.rig.size = 40;
    p.views = 12;
    p.rings = 8;
    synthesize(&tmp.path().join("cap"), &p).unwrap();
    let cap = Capture::open(&tmp.path().join("cap")).unwrap();
    (tmp, cap)
}

#[test]
fn a_built_file_decodes_by_the_documented_layout() {
    let (tmp, cap) = small_capture();
    // Sections 8 (the `patches` layout) are checked here, section 9 (`surface`) below.
    let built = build(
        &cap,
        &BuildParams {
            layout: Layout::Patches,
            ..BuildParams::default()
        },
        &NoProgress,
    )
    .unwrap();
    let path = tmp.path().join("m.wtex");
    wavetex::io::write_atomic(&path, &built.bytes).unwrap();
    let b = std::fs::read(&path).unwrap();
    let model = Model::from_bytes(&b).unwrap();

    // 1. Container.
    assert_eq!(&b[0..4], b"WTEX");
    assert_eq!(u16_at(&b, 4), 1, "version");
    assert_eq!(u16_at(&b, 6), 0, "flags");
    let n = u32_at(&b, 8) as usize;
    let table_end = 12 + 24 * n;
    assert_eq!(
        u32_at(&b, table_end),
        crc32fast::hash(&b[..table_end]),
        "header CRC"
    );
    let mut sections = Vec::new();
    let mut next = table_end + 4;
    for i in 0..n {
        let o = 12 + 24 * i;
        let tag = std::str::from_utf8(&b[o..o + 4]).unwrap().to_string();
        let (off, len) = (u64_at(&b, o + 4) as usize, u64_at(&b, o + 12) as usize);
        assert_eq!(off, next, "payloads contiguous in table order");
        let payload = &b[off..off + len];
        assert_eq!(u32_at(&b, o + 20), crc32fast::hash(payload), "{tag} CRC");
        next = off + len;
        sections.push((tag, payload));
    }
    assert_eq!(next, b.len());
    let tags: Vec<&str> = sections.iter().map(|s| s.0.as_str()).collect();
    assert_eq!(tags, ["META", "MESH", "ATLS", "COND", "PARM", "RESD"]);
    let get = |t: &str| sections.iter().find(|s| s.0 == t).unwrap().1;

    // META is JSON with the documented keys.
    let meta: serde_json::Value = serde_json::from_slice(get("META")).unwrap();
    assert_eq!(meta["format"], "wavetex-model/5");
    assert_eq!(meta["residual_domain"], "srgb");
    assert_eq!(meta["shadow_resolution"], 1024);
    assert!((meta["display_pedestal"].as_f64().unwrap() - 0.15).abs() < 1e-6);
    assert_eq!(meta["layout"], "patches");
    let views = meta["views"].as_u64().unwrap() as usize;
    assert_eq!(views, cap.views.len());

    // COND: zstd; raw u32 count, then 41 bytes per view.
    let cond = wavetex_codec::container::decompress_bounded(get("COND"), 1 << 20).unwrap();
    let cond = cond.as_slice();
    assert_eq!(u32_at(cond, 0) as usize, views);
    assert_eq!(cond.len(), 4 + 41 * views);

    // ATLS, class-coded: byte 3 (shape pairing), varint class count, ascending sizes; every
    // patch of the decoded atlas has one of them.
    let atls = get("ATLS");
    assert_eq!(atls[0], 3, "class-coded atlas stream, shape pairing");
    let n_sizes = atls[1] as usize;
    assert!((1..128).contains(&n_sizes), "one-byte varint class count");
    let sizes: Vec<u32> = atls[2..2 + n_sizes].iter().map(|&x| u32::from(x)).collect();
    assert!(
        sizes.windows(2).all(|w| w[0] < w[1]),
        "ascending sizes {sizes:?}"
    );
    assert!(model.atlas.patches.iter().all(|p| sizes.contains(&p.size)));

    // The size classes: runs of consecutive patches of one size, in atlas order.
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for patch in &model.atlas.patches {
        let s = patch.size as usize;
        match runs.last_mut() {
            Some(r) if r.0 == s => r.1 += 1,
            _ => runs.push((s, 1)),
        }
    }

    // PARM: u32 C, C pairs (means length, blocks length), then per class means + blocks.
    let parm = get("PARM");
    let c = u32_at(parm, 0) as usize;
    assert_eq!(c, runs.len(), "PARM class count");
    let mut o = 4 + 8 * c;
    for k in 0..c {
        let (ml, bl) = (
            u32_at(parm, 4 + 8 * k) as usize,
            u32_at(parm, 8 + 8 * k) as usize,
        );
        assert_eq!(block_image_channels(&parm[o..o + ml]), 7, "means channels");
        o += ml;
        assert_eq!(block_image_channels(&parm[o..o + bl]), 7, "blocks channels");
        o += bl;
    }
    assert_eq!(o, parm.len(), "PARM lengths add up");

    // RESD: u32 views, u8 view_levels, u8 components, f32 step, u32 class_count, per class
    // u32 size, u8 spatial_levels, u32 patches, u32 byte_length, then the streams.
    let resd = get("RESD");
    assert_eq!(u32_at(resd, 0) as usize, views);
    assert_eq!(resd[4], trailing_zeros_min(views, 3), "view levels");
    assert_eq!(
        resd[5], 1,
        "the unfiltered residual by default: one component"
    );
    assert!(f32_at(resd, 6) > 0.0, "step");
    let classes = u32_at(resd, 10) as usize;
    assert_eq!(classes, runs.len(), "RESD class count");
    let mut o = 14;
    let mut streams = 0usize;
    for &(size, count) in &runs {
        assert_eq!(u32_at(resd, o) as usize, size);
        assert_eq!(resd[o + 4], trailing_zeros_min(size, 2), "spatial levels");
        assert_eq!(u32_at(resd, o + 5) as usize, count);
        streams += u32_at(resd, o + 9) as usize;
        o += 13;
    }
    assert_eq!(o + streams, resd.len(), "RESD lengths add up");
}

/// Section 9: the headers of `PARM` and `RESD` in the default `surface` layout, and the coded
/// texel count against the weights the document defines (texels some camera centre faces with
/// cosine > 0.05), recomputed here from the decoded atlas and `COND`.
#[test]
fn the_surface_layout_headers_are_as_documented() {
    let (_tmp, cap) = small_capture();
    let built = build(&cap, &BuildParams::default(), &NoProgress).unwrap();
    let model = Model::from_bytes(&built.bytes).unwrap();
    assert_eq!(model.meta.layout, Layout::Surface);
    let get = |t: &str| {
        let c = wavetex_codec::container::Container::from_bytes(&built.bytes).unwrap();
        c.sections
            .iter()
            .find(|s| wavetex_codec::container::tag_str(&s.tag) == t)
            .unwrap()
            .data
            .clone()
    };
    let views = cap.views.len();
    // Weights by the document's rule.
    let atlas = &model.atlas;
    let (pos, nrm) = (atlas.texel_positions(), atlas.texel_normals());
    let coded = (0..atlas.texel_count)
        .filter(|&t| {
            atlas.is_texel_used(t)
                && model.conditions.iter().any(|c| {
                    let d = c.camera_center - pos[t];
                    nrm[t].dot(&d) / d.norm() > 0.05
                })
        })
        .count();
    // RESD: u32 views, u8 view_levels, u8 components, u8 grid_bits (bit 0x80: sibling
    // contexts, on in the default build), f32 step, u32 coded_texels.
    let resd = get("RESD");
    assert_eq!(u32_at(&resd, 0) as usize, views);
    assert_eq!(resd[4], trailing_zeros_min(views, 3), "view levels");
    assert_eq!(resd[5], 1, "one component");
    assert_eq!(resd[6] & 0x80, 0x80, "sibling contexts");
    assert!((1..=21).contains(&(resd[6] & 0x7f)), "grid bits");
    assert!(f32_at(&resd, 7) > 0.0, "step");
    assert_eq!(u32_at(&resd, 11) as usize, coded, "coded texels");
    // PARM: u8 grid_bits (bit 0x80: a u8 mask of the predictive columns follows), 7 f32 steps,
    // then the tree stream. The default build predicts.
    let parm = get("PARM");
    let (mask, at) = map_header(&parm, 7);
    assert_ne!(mask, 0, "the default build predicts some column");
    for k in 0..7 {
        assert!(f32_at(&parm, at + 4 * k) > 0.0, "step {k}");
    }
    assert!(parm.len() > at + 28);
}

/// A map section's header: `u8 grid_bits` in 1..=21, with bit 0x80 meaning a nonzero `u8` mask
/// of at most `columns` bits follows. Returns the mask (0 without the bit) and the offset after
/// the header.
fn map_header(data: &[u8], columns: u32) -> (u8, usize) {
    assert!((1..=21).contains(&(data[0] & 0x7f)), "grid bits");
    if data[0] & 0x80 == 0 {
        return (0, 1);
    }
    let mask = data[1];
    assert!(
        mask != 0 && u32::from(mask) >> columns == 0,
        "mask {mask:#x}"
    );
    (mask, 2)
}

#[test]
fn a_normal_map_file_is_as_documented() {
    let (tmp, cap) = small_capture();
    // The capture's own mesh as the "fine" mesh: every texel bakes its own normal.
    let built = build(
        &cap,
        &BuildParams {
            normals: wavetex::NormalSource::Baked(tmp.path().join("cap/mesh.obj")),
            ..BuildParams::default()
        },
        &NoProgress,
    )
    .unwrap();
    let c = wavetex_codec::container::Container::from_bytes(&built.bytes).unwrap();
    let tags: Vec<String> = c
        .sections
        .iter()
        .map(|s| wavetex_codec::container::tag_str(&s.tag))
        .collect();
    assert_eq!(
        tags,
        ["META", "MESH", "ATLS", "COND", "PARM", "NRML", "RESD"]
    );
    let meta: serde_json::Value = serde_json::from_slice(&c.sections[0].data).unwrap();
    assert_eq!(meta["format"], "wavetex-model/5");
    assert_eq!(meta["normal_map"], true);
    assert_eq!(meta["layout"], "surface");
    // NRML: u8 grid_bits [u8 mask], f32 step, then the tree stream.
    let nrml = &c.sections[5].data;
    let (_, at) = map_header(nrml, 2);
    assert_eq!(
        f32_at(nrml, at),
        BuildParams::default().effective_normal_step(),
        "step"
    );
    // The decoder's normals are the documented reconstruction from the slopes.
    let model = Model::from_bytes(&built.bytes).unwrap();
    let mesh = model.atlas.texel_normals();
    for t in (0..model.atlas.texel_count).filter(|&t| model.atlas.is_texel_used(t)) {
        let n = model.params.normals[t];
        assert!((n.norm() - 1.0).abs() < 1e-9);
        // Baked from the capture's own (unquantized) mesh: within a few degrees of the
        // decoded mesh's normal.
        assert!(n.dot(&mesh[t]) > 0.99, "texel {t}");
    }
}
