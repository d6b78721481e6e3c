//! Robustness of `Model::from_bytes` against damaged `.wtex` files.
//!
//! One small model is built once (shared through a `OnceLock`) and then damaged in many ways:
//! truncation, random bit flips of the whole file (mostly caught by the container CRCs), wrong
//! magic and version, section-table fields that disagree with the file length (with the header
//! CRC recomputed), and *valid-CRC* corruption of each section's payload (decode the container,
//! damage one section, re-serialise with `Container::to_bytes`, which recomputes the CRCs), so
//! that the section decoders themselves see the garbage.
//!
//! Every case must return `Err` or `Ok`, never panic (checked with `catch_unwind`, reporting the
//! case), and must not allocate far more than decoding the intact file does (checked with a
//! counting global allocator; the tests of this file run one at a time so the count is theirs).
//! Error messages must be non-empty and name the part of the file concerned.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::OnceLock;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex::synth::{synthesize, SynthParams};
use wavetex::{build, BuildParams, Model, NoProgress, RenderOptions};
use wavetex_capture::Capture;
use wavetex_codec::container::Container;
use wavetex_codec::CodecError;

// ---------------------------------------------------------------------------------------------
// Counting allocator (`common::counting`), refusing single requests above 1 GiB.

mod common;
use common::counting::{measured, serial, Counting};

#[global_allocator]
static GLOBAL: Counting<{ 1 << 30 }> = Counting;

// ---------------------------------------------------------------------------------------------
// The shared model.

struct Fixture {
    bytes: Vec<u8>,
    /// A captured view, to render models that decode despite the damage.
    view: (
        wavetex_geometry::Camera,
        wavetex_geometry::Light,
        Option<f64>,
    ),
    container: Container,
    /// Peak bytes allocated while decoding the intact file.
    valid_peak: usize,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let tmp = tempfile::tempdir().expect("tempdir");
        let mut p = SynthParams::default();
        p.rig.size = 32;
        p.views = 8;
        p.rings = 8;
        synthesize(tmp.path(), &p).expect("synthesize");
        let cap = Capture::open(tmp.path()).expect("open synthetic capture");
        let built = build(
            &cap,
            &BuildParams {
                keep: 2.0,
                ..BuildParams::default()
            },
            &NoProgress,
        )
        .expect("build");
        let bytes = built.bytes;
        drop(built.model);
        let container = Container::from_bytes(&bytes).expect("the built file parses");
        let (decoded, valid_peak) = measured(|| Model::from_bytes(&bytes));
        decoded.expect("the built file decodes");
        let v = &cap.views[2];
        Fixture {
            bytes,
            view: (v.camera, v.light, v.turntable_deg),
            container,
            valid_peak,
        }
    })
}

// ---------------------------------------------------------------------------------------------
// Running cases.

/// How one damaged file fared.
#[derive(Default)]
struct Tally {
    ok: usize,
    err: usize,
    /// Case descriptions that panicked, with the panic message.
    panics: Vec<String>,
    /// Cases that allocated more than the budget: (description, peak bytes).
    over_budget: Vec<(String, usize)>,
    /// Error messages that were empty or did not name what they should: (case, message).
    bad_messages: Vec<(String, String)>,
    /// Largest peak seen.
    max_peak: usize,
}

impl Tally {
    /// Decodes `bytes`, recording the outcome under `case`. `names` are alternative words of
    /// which the error message must contain one (case-insensitive); empty: only non-empty.
    fn run(
        &mut self,
        fx: &Fixture,
        case: String,
        bytes: &[u8],
        names: &[&str],
    ) -> Option<wavetex::Error> {
        let (res, peak) = measured(|| catch_unwind(AssertUnwindSafe(|| Model::from_bytes(bytes))));
        self.max_peak = self.max_peak.max(peak);
        if peak > budget(fx) {
            let outcome = match &res {
                Ok(Ok(_)) => "decoded".to_string(),
                Ok(Err(e)) => format!("error {e:?}"),
                Err(_) => "panicked".to_string(),
            };
            self.over_budget.push((format!("{case} ({outcome})"), peak));
        }
        match res {
            Err(payload) => {
                self.panics.push(format!(
                    "{case}: decode panicked: {}",
                    panic_message(&*payload)
                ));
                None
            }
            Ok(Ok(model)) => {
                self.ok += 1;
                // A file that decodes must also render: the decoder's checks are all there is.
                let (cam, light, deg) = &fx.view;
                let opts = RenderOptions {
                    samples_per_axis: 1,
                    shadow_resolution: 64,
                    ..RenderOptions::default()
                };
                if let Err(payload) =
                    catch_unwind(AssertUnwindSafe(|| model.render(cam, light, *deg, &opts)))
                {
                    self.panics.push(format!(
                        "{case}: decoded, then render panicked: {}",
                        panic_message(&*payload)
                    ));
                }
                None
            }
            Ok(Err(e)) => {
                self.err += 1;
                let msg = e.to_string();
                let lower = msg.to_lowercase();
                if msg.trim().is_empty()
                    || (!names.is_empty()
                        && !names.iter().any(|n| lower.contains(&n.to_lowercase())))
                {
                    self.bad_messages.push((case, msg));
                }
                Some(e)
            }
        }
    }

    /// Fails on panics and on empty error messages.
    fn assert_no_panic(&self, what: &str) {
        eprintln!(
            "{what}: {} ok, {} err, {} panics, {} over budget, {} unnamed errors, max peak {} B",
            self.ok,
            self.err,
            self.panics.len(),
            self.over_budget.len(),
            self.bad_messages.len(),
            self.max_peak
        );
        assert!(
            self.panics.is_empty(),
            "{what}: {} cases panicked:\n{}",
            self.panics.len(),
            self.panics.join("\n")
        );
        let empty: Vec<&String> = self
            .bad_messages
            .iter()
            .filter(|(_, m)| m.trim().is_empty())
            .map(|(c, _)| c)
            .collect();
        assert!(
            empty.is_empty(),
            "{what}: empty error messages for {empty:?}"
        );
    }

    /// Fails on cases that allocated more than [`budget`].
    fn assert_within_budget(&self, what: &str) {
        assert!(
            self.over_budget.is_empty(),
            "{what}: {} cases allocated more than {} B (intact decode: {} B):\n{}",
            self.over_budget.len(),
            budget(fixture()),
            fixture().valid_peak,
            self.over_budget
                .iter()
                .map(|(c, p)| format!("{c}: {p} B"))
                .collect::<Vec<_>>()
                .join("\n")
        );
    }

    /// Fails on error messages that do not name the part of the file concerned.
    fn assert_messages(&self, what: &str) {
        assert!(
            self.bad_messages.is_empty(),
            "{what}: {} error messages are empty or do not name the damaged part:\n{}",
            self.bad_messages.len(),
            self.bad_messages
                .iter()
                .take(40)
                .map(|(c, m)| format!("{c}: {m:?}"))
                .collect::<Vec<_>>()
                .join("\n")
        );
    }
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_default()
}

/// Most bytes a damaged file (never longer than the intact one) may make the decoder allocate:
/// four times what the intact file needs, plus 1 MiB of slack.
fn budget(fx: &Fixture) -> usize {
    4 * fx.valid_peak + (1 << 20)
}

/// Section tags of a model file.
const TAGS: [&[u8; 4]; 6] = [b"META", b"MESH", b"ATLS", b"COND", b"PARM", b"RESD"];

/// Words naming a part of the file; an error about a damaged file must contain one
/// (case-insensitive). Whole-file damage is caught by the container (header, table, CRCs).
const FILE_PARTS: &[&str] = &["header", "section", "magic", "version", "container"];

/// Words naming a section; an error about a damaged section must contain one. Any section is
/// accepted, not only the damaged one: a damaged mesh may first show as an atlas that does not
/// fit it.
const SECTION_PARTS: &[&str] = &[
    "meta",
    "mesh",
    "atlas",
    "atls",
    "condition",
    "cond",
    "param",
    "parm",
    "residual",
    "resd",
];

/// The file with section `tag`'s payload replaced by `f(payload)`, CRCs recomputed.
fn with_section(fx: &Fixture, tag: &[u8; 4], f: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut c = fx.container.clone();
    let s = c
        .sections
        .iter_mut()
        .find(|s| &s.tag == tag)
        .expect("section present");
    f(&mut s.data);
    c.to_bytes().expect("re-serialise")
}

fn section_len(fx: &Fixture, tag: &[u8; 4]) -> usize {
    fx.container.get(tag).expect("section present").len()
}

/// IEEE CRC-32 (the container's), to rewrite the header CRC after editing the table.
fn crc32(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

fn fix_header_crc(b: &mut [u8]) {
    let n = u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize;
    let end = 12 + 24 * n;
    let crc = crc32(&b[..end]);
    b[end..end + 4].copy_from_slice(&crc.to_le_bytes());
}

// ---------------------------------------------------------------------------------------------
// Whole-file damage.

#[test]
fn intact_file_decodes_and_crc_helper_agrees() {
    let _g = serial();
    let fx = fixture();
    let m = Model::from_bytes(&fx.bytes).expect("intact decode");
    assert_eq!(m.file_bytes, fx.bytes.len());
    let tags: Vec<&str> = m.sections.iter().map(|s| s.0.as_str()).collect();
    assert_eq!(tags, ["META", "MESH", "ATLS", "COND", "PARM", "RESD"]);
    // The local CRC helper reproduces the header CRC, so table edits below really pass it.
    let mut b = fx.bytes.clone();
    fix_header_crc(&mut b);
    assert_eq!(b, fx.bytes);
    assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
}

#[test]
fn truncated_at_64_lengths() {
    let _g = serial();
    let fx = fixture();
    let n = fx.bytes.len();
    let mut t = Tally::default();
    for i in 0..64 {
        let len = i * n / 64;
        if let Some(e) = t.run(
            fx,
            format!("truncated to {len} of {n} bytes"),
            &fx.bytes[..len],
            FILE_PARTS,
        ) {
            // A cut file is reported as truncated (or, below the header, as such), never as Ok.
            assert!(
                matches!(e, wavetex::Error::Codec(CodecError::Truncated { .. })),
                "truncated to {len}: {e}"
            );
        }
    }
    assert_eq!(t.ok, 0, "a truncated file decoded");
    t.assert_no_panic("truncation");
    t.assert_within_budget("truncation");
    t.assert_messages("truncation");
}

#[test]
fn thousand_random_bit_flips() {
    let _g = serial();
    let fx = fixture();
    let mut rng = ChaCha8Rng::seed_from_u64(0x5EED_0001);
    let mut t = Tally::default();
    for k in 0..1000 {
        let bit = rng.random_range(0..fx.bytes.len() * 8);
        let mut b = fx.bytes.clone();
        b[bit / 8] ^= 1 << (bit % 8);
        t.run(
            fx,
            format!("flip {k}: bit {} of byte {}", bit % 8, bit / 8),
            &b,
            FILE_PARTS,
        );
    }
    // Every single-bit flip is caught: by magic, version, flags, or a CRC.
    assert_eq!(t.ok, 0, "a single-bit flip went unnoticed");
    t.assert_no_panic("bit flips");
    t.assert_within_budget("bit flips");
    t.assert_messages("bit flips");
}

#[test]
fn wrong_magic_and_version() {
    let _g = serial();
    let fx = fixture();
    let mut b = fx.bytes.clone();
    b[..4].copy_from_slice(b"WTEY");
    let e = Model::from_bytes(&b).expect_err("wrong magic");
    assert!(
        matches!(e, wavetex::Error::Codec(CodecError::BadMagic { found }) if &found == b"WTEY"),
        "{e}"
    );
    assert!(e.to_string().contains("magic"), "{e}");
    let e = Model::from_bytes(b"PNG\0").expect_err("short, wrong magic");
    assert!(
        matches!(e, wavetex::Error::Codec(CodecError::BadMagic { .. })),
        "{e}"
    );

    for v in [0u16, 2, 0xFFFF] {
        let mut b = fx.bytes.clone();
        b[4..6].copy_from_slice(&v.to_le_bytes());
        fix_header_crc(&mut b);
        let e = Model::from_bytes(&b).expect_err("wrong version");
        assert!(
            matches!(e, wavetex::Error::Codec(CodecError::UnsupportedVersion { found, .. }) if found == v),
            "{e}"
        );
        assert!(e.to_string().contains("version"), "{e}");
    }
}

#[test]
fn crc_mismatch_names_the_section() {
    let _g = serial();
    let fx = fixture();
    // Flip the last byte of each section's payload in place (offsets from the table).
    let c = &fx.container;
    let mut off = 12 + 24 * c.sections.len() + 4;
    for s in &c.sections {
        let tag = wavetex_codec::container::tag_str(&s.tag);
        if s.data.is_empty() {
            continue;
        }
        let mut b = fx.bytes.clone();
        b[off + s.data.len() - 1] ^= 0x10;
        let e = Model::from_bytes(&b).expect_err("CRC mismatch");
        assert!(
            matches!(&e, wavetex::Error::Codec(CodecError::Crc { tag: t, .. }) if *t == tag),
            "{tag}: {e}"
        );
        assert!(e.to_string().contains(&tag), "{e}");
        off += s.data.len();
    }
    let mut b = fx.bytes.clone();
    b[13] ^= 1; // inside the table: header CRC
    let e = Model::from_bytes(&b).expect_err("header CRC");
    assert!(e.to_string().contains("header"), "{e}");
}

#[test]
fn table_sizes_disagreeing_with_the_file() {
    let _g = serial();
    let fx = fixture();
    let n = fx.container.sections.len();
    let file_len = fx.bytes.len() as u64;
    let mut t = Tally::default();
    let mut cases: Vec<(String, Vec<u8>)> = Vec::new();
    for i in 0..n {
        let o = 12 + 24 * i;
        let tag = wavetex_codec::container::tag_str(&fx.container.sections[i].tag);
        let off = u64::from_le_bytes(fx.bytes[o + 4..o + 12].try_into().expect("8 bytes"));
        let len = u64::from_le_bytes(fx.bytes[o + 12..o + 20].try_into().expect("8 bytes"));
        let edits: [(&str, usize, u64); 8] = [
            ("length = u64::MAX", 12, u64::MAX),
            ("length = u32::MAX", 12, u64::from(u32::MAX)),
            ("length one past the file", 12, file_len - off + 1),
            ("length + 1", 12, len + 1),
            ("offset = u64::MAX", 4, u64::MAX),
            ("offset = file length", 4, file_len),
            ("offset inside the header", 4, 0),
            ("offset - 1 (overlap)", 4, off - 1),
        ];
        for (what, field, v) in edits {
            let mut b = fx.bytes.clone();
            b[o + field..o + field + 8].copy_from_slice(&v.to_le_bytes());
            fix_header_crc(&mut b);
            cases.push((format!("table entry {tag}: {what}"), b));
        }
    }
    for count in [0u32, n as u32 + 1, 1025, u32::MAX] {
        let mut b = fx.bytes.clone();
        b[8..12].copy_from_slice(&count.to_le_bytes());
        if 12 + 24 * (count as usize) + 4 <= b.len() {
            fix_header_crc(&mut b);
        }
        cases.push((format!("section count {count}"), b));
    }
    for (case, b) in &cases {
        t.run(fx, case.clone(), b, FILE_PARTS);
    }
    assert_eq!(t.ok, 0, "a file with an inconsistent table decoded");
    t.assert_no_panic("table sizes");
    t.assert_within_budget("table sizes");
    t.assert_messages("table sizes");
}

// ---------------------------------------------------------------------------------------------
// Valid-CRC damage of each section.

/// All valid-CRC damage of section `tag`: truncations, 200 bit flips, u32 fields set to
/// `0xFFFF_FFFF` in the first 64 bytes, and (but for META) the section missing.
fn damage_section(fx: &Fixture, tag: &[u8; 4], seed: u64) -> Tally {
    let name = wavetex_codec::container::tag_str(tag);
    let len = section_len(fx, tag);
    let names = SECTION_PARTS;
    let mut t = Tally::default();
    let mut cuts: Vec<usize> = (0..=8)
        .chain((1..16).map(|i| i * len / 16))
        .chain([len - 1, len - 2, len - 4])
        .collect();
    cuts.retain(|&c| c < len);
    cuts.sort_unstable();
    cuts.dedup();
    for cut in cuts {
        let b = with_section(fx, tag, |d| d.truncate(cut));
        t.run(fx, format!("{name} truncated to {cut} of {len}"), &b, names);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for k in 0..200 {
        let bit = rng.random_range(0..len * 8);
        let b = with_section(fx, tag, |d| d[bit / 8] ^= 1 << (bit % 8));
        t.run(
            fx,
            format!("{name} flip {k}: bit {} of byte {}", bit % 8, bit / 8),
            &b,
            names,
        );
    }
    for o in (0..len.min(64).saturating_sub(3)).step_by(4) {
        let b = with_section(fx, tag, |d| {
            d[o..o + 4].copy_from_slice(&u32::MAX.to_le_bytes())
        });
        t.run(fx, format!("{name} u32 at {o} = 0xFFFFFFFF"), &b, names);
    }
    if tag != b"META" {
        let mut c = fx.container.clone();
        c.sections.retain(|s| &s.tag != tag);
        let b = c.to_bytes().expect("re-serialise");
        t.run(fx, format!("{name} missing"), &b, names);
    }
    t
}

fn seed_of(tag: &[u8; 4]) -> u64 {
    u64::from(u32::from_le_bytes(*tag))
}

/// No panic (in decoding, or in rendering what decoded) and no empty message.
fn check_section(tag: &[u8; 4]) {
    let _g = serial();
    let fx = fixture();
    let t = damage_section(fx, tag, seed_of(tag));
    t.assert_no_panic(&format!(
        "section {}",
        wavetex_codec::container::tag_str(tag)
    ));
}

#[test]
fn section_meta_valid_crc_damage() {
    check_section(b"META");
}

#[test]
fn section_mesh_valid_crc_damage() {
    check_section(b"MESH");
}

#[test]
fn section_atlas_valid_crc_damage() {
    check_section(b"ATLS");
}

#[test]
fn section_conditions_valid_crc_damage() {
    check_section(b"COND");
}

#[test]
fn section_params_valid_crc_damage() {
    check_section(b"PARM");
}

#[test]
fn section_residual_valid_crc_damage() {
    check_section(b"RESD");
}

// Bounded allocation and section names in errors (found by these tests, fixed in `model.rs`,
// `residual.rs` and `sections.rs`).

#[test]
fn valid_crc_damage_allocation_is_bounded() {
    let _g = serial();
    let fx = fixture();
    let mut failures = Vec::new();
    for tag in TAGS {
        let t = damage_section(fx, tag, seed_of(tag));
        if let Err(e) = catch_unwind(AssertUnwindSafe(|| {
            t.assert_within_budget(&wavetex_codec::container::tag_str(tag))
        })) {
            failures.push(panic_message(&*e));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn valid_crc_damage_errors_name_a_section() {
    let _g = serial();
    let fx = fixture();
    let mut failures = Vec::new();
    for tag in TAGS {
        let t = damage_section(fx, tag, seed_of(tag));
        if let Err(e) = catch_unwind(AssertUnwindSafe(|| {
            t.assert_messages(&wavetex_codec::container::tag_str(tag))
        })) {
            failures.push(panic_message(&*e));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The residual's view count (first u32 of RESD) grown, everything else intact: the decoder must
/// refuse it (it disagrees with COND) before allocating views x texels.
#[test]
fn residual_view_count_bounds_allocation() {
    let _g = serial();
    let fx = fixture();
    let nv = u32::from_le_bytes(
        fx.container.get(b"RESD").expect("RESD")[..4]
            .try_into()
            .expect("4 bytes"),
    );
    let mut t = Tally::default();
    for grown in [nv + 1, nv * 2, nv + 1024] {
        let b = with_section(fx, b"RESD", |d| {
            d[..4].copy_from_slice(&grown.to_le_bytes())
        });
        let e = t.run(
            fx,
            format!("RESD n_views {nv} -> {grown}"),
            &b,
            SECTION_PARTS,
        );
        assert!(
            e.is_some(),
            "RESD with {grown} views for {nv} conditions decoded"
        );
    }
    t.assert_no_panic("RESD view count");
    t.assert_messages("RESD view count");
    t.assert_within_budget("RESD view count");
}

/// A longer search for panics (not run by default): per section 5,000 cases of 1 to 4 random
/// byte overwrites; any panicking input is written to `$WAVETEX_CRASH_DIR` (if set) so it can
/// be added to `tests/regression/`.
#[test]
#[ignore = "soak test, ~15 s: cargo test -p wavetex --test robustness soak -- --ignored"]
fn soak_valid_crc_damage() {
    let _g = serial();
    let fx = fixture();
    let crash_dir = std::env::var_os("WAVETEX_CRASH_DIR").map(std::path::PathBuf::from);
    let mut panics = Vec::new();
    for tag in TAGS {
        let name = wavetex_codec::container::tag_str(tag);
        let len = section_len(fx, tag);
        let mut rng = ChaCha8Rng::seed_from_u64(seed_of(tag) ^ 0x50AC);
        for k in 0..5000 {
            let edits: Vec<(usize, u8)> = (0..rng.random_range(1..=4))
                .map(|_| (rng.random_range(0..len), rng.random::<u8>()))
                .collect();
            let b = with_section(fx, tag, |d| edits.iter().for_each(|&(i, v)| d[i] = v));
            let mut t = Tally::default();
            t.run(fx, format!("{name} soak {k}: bytes {edits:?}"), &b, &[]);
            if !t.panics.is_empty() {
                if let Some(dir) = &crash_dir {
                    let _ = std::fs::write(dir.join(format!("{name}-{k}.wtex")), &b);
                }
                panics.extend(t.panics);
            }
        }
    }
    assert!(
        panics.is_empty(),
        "{} panics:\n{}",
        panics.len(),
        panics.join("\n")
    );
}

/// Inputs that once crashed a decoder (`tests/regression/*.wtex`, none so far): each must give
/// `Err` or `Ok`, never a panic.
#[test]
fn regression_inputs_do_not_panic() {
    let _g = serial();
    let fx = fixture();
    let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/regression"));
    let Ok(entries) = std::fs::read_dir(dir) else {
        eprintln!("no {}: no regression inputs", dir.display());
        return;
    };
    let mut files: Vec<std::path::PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "wtex"))
        .collect();
    files.sort();
    let mut t = Tally::default();
    for f in &files {
        let b = std::fs::read(f).expect("read regression input");
        t.run(fx, f.display().to_string(), &b, &[]);
    }
    t.assert_no_panic(&format!("{} regression inputs", files.len()));
}
