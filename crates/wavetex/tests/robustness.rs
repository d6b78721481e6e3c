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

use std::alloc::{GlobalAlloc, Layout, System};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, MutexGuard, OnceLock};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex::synth::{synthesize, SynthParams};
use wavetex::{build, BuildParams, Model, NoProgress};
use wavetex_capture::Capture;
use wavetex_codec::container::Container;
use wavetex_codec::CodecError;

// ---------------------------------------------------------------------------------------------
// Counting allocator: live bytes and the peak of live bytes since the last reset.

struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
/// Requests above this are refused (the process aborts with "memory allocation of N bytes
/// failed"), so that a decoder that trusts a huge size cannot take the shared machine down.
const HARD_CAP: usize = 1 << 30;

fn note_alloc(size: usize) {
    let live = LIVE.fetch_add(size, Ordering::Relaxed) + size;
    PEAK.fetch_max(live, Ordering::Relaxed);
}

// SAFETY: forwards to `System`, only counting sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > HARD_CAP {
            return std::ptr::null_mut();
        }
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            note_alloc(layout.size());
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > HARD_CAP {
            return std::ptr::null_mut();
        }
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            note_alloc(layout.size());
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > HARD_CAP {
            return std::ptr::null_mut();
        }
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
            note_alloc(new_size);
        }
        p
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Runs `f` and returns its result with the peak of live bytes above the level at the start.
fn measured<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let base = LIVE.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let out = f();
    (out, PEAK.load(Ordering::Relaxed).saturating_sub(base))
}

/// The tests of this file run one at a time: the allocation count is global.
fn serial() -> MutexGuard<'static, ()> {
    static SERIAL: Mutex<()> = Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

// ---------------------------------------------------------------------------------------------
// The shared model.

struct Fixture {
    bytes: Vec<u8>,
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
        let built = build(&cap, &BuildParams { keep: 2.0, ..BuildParams::default() }, &NoProgress).expect("build");
        let bytes = built.bytes;
        drop(built.model);
        let container = Container::from_bytes(&bytes).expect("the built file parses");
        let (decoded, valid_peak) = measured(|| Model::from_bytes(&bytes));
        decoded.expect("the built file decodes");
        Fixture { bytes, container, valid_peak }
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
    fn run(&mut self, fx: &Fixture, case: String, bytes: &[u8], names: &[&str]) -> Option<wavetex::Error> {
        let (res, peak) = measured(|| catch_unwind(AssertUnwindSafe(|| Model::from_bytes(bytes))));
        self.max_peak = self.max_peak.max(peak);
        if peak > budget(fx) {
            self.over_budget.push((case.clone(), peak));
        }
        match res {
            Err(payload) => {
                let msg = payload
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                self.panics.push(format!("{case}: {msg}"));
                None
            }
            Ok(Ok(_)) => {
                self.ok += 1;
                None
            }
            Ok(Err(e)) => {
                self.err += 1;
                let msg = e.to_string();
                let lower = msg.to_lowercase();
                if msg.trim().is_empty() || (!names.is_empty() && !names.iter().any(|n| lower.contains(&n.to_lowercase()))) {
                    self.bad_messages.push((case, msg));
                }
                Some(e)
            }
        }
    }

    /// Fails on panics and over-budget allocations (message checks are separate).
    fn assert_no_panic_no_blowup(&self, what: &str) {
        eprintln!(
            "{what}: {} ok, {} err, {} panics, {} over budget, max peak {} B",
            self.ok,
            self.err,
            self.panics.len(),
            self.over_budget.len(),
            self.max_peak
        );
        assert!(self.panics.is_empty(), "{what}: {} cases panicked:\n{}", self.panics.len(), self.panics.join("\n"));
        assert!(
            self.over_budget.is_empty(),
            "{what}: {} cases allocated more than {} B (intact decode: {} B):\n{}",
            self.over_budget.len(),
            budget(fixture()),
            fixture().valid_peak,
            self.over_budget.iter().map(|(c, p)| format!("{c}: {p} B")).collect::<Vec<_>>().join("\n")
        );
    }

    fn assert_messages(&self, what: &str) {
        assert!(
            self.bad_messages.is_empty(),
            "{what}: {} error messages are empty or do not name the damaged part:\n{}",
            self.bad_messages.len(),
            self.bad_messages.iter().take(40).map(|(c, m)| format!("{c}: {m:?}")).collect::<Vec<_>>().join("\n")
        );
    }
}

/// Most bytes a damaged file (never longer than the intact one) may make the decoder allocate:
/// four times what the intact file needs, plus 1 MiB of slack.
fn budget(fx: &Fixture) -> usize {
    4 * fx.valid_peak + (1 << 20)
}

/// Section tags of a model file and words an error about each must contain (one of).
const SECTIONS: [(&[u8; 4], &[&str]); 6] = [
    (b"META", &["meta"]),
    (b"MESH", &["mesh"]),
    (b"ATLS", &["atlas", "atls"]),
    (b"COND", &["condition", "cond"]),
    (b"PARM", &["param", "parm"]),
    (b"RESD", &["residual", "resd"]),
];

/// The file with section `tag`'s payload replaced by `f(payload)`, CRCs recomputed.
fn with_section(fx: &Fixture, tag: &[u8; 4], f: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut c = fx.container.clone();
    let s = c.sections.iter_mut().find(|s| &s.tag == tag).expect("section present");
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
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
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
        if let Some(e) = t.run(fx, format!("truncated to {len} of {n} bytes"), &fx.bytes[..len], &[]) {
            // A cut file is reported as truncated (or, below the header, as such), never as Ok.
            assert!(matches!(e, wavetex::Error::Codec(CodecError::Truncated { .. })), "truncated to {len}: {e}");
        }
    }
    assert_eq!(t.ok, 0, "a truncated file decoded");
    t.assert_no_panic_no_blowup("truncation");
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
        t.run(fx, format!("flip {k}: bit {} of byte {}", bit % 8, bit / 8), &b, &[]);
    }
    // Every single-bit flip is caught: by magic, version, flags, or a CRC.
    assert_eq!(t.ok, 0, "a single-bit flip went unnoticed");
    t.assert_no_panic_no_blowup("bit flips");
    t.assert_messages("bit flips");
}

#[test]
fn wrong_magic_and_version() {
    let _g = serial();
    let fx = fixture();
    let mut b = fx.bytes.clone();
    b[..4].copy_from_slice(b"WTEY");
    let e = Model::from_bytes(&b).expect_err("wrong magic");
    assert!(matches!(e, wavetex::Error::Codec(CodecError::BadMagic { found }) if &found == b"WTEY"), "{e}");
    assert!(e.to_string().contains("magic"), "{e}");
    let e = Model::from_bytes(b"PNG\0").expect_err("short, wrong magic");
    assert!(matches!(e, wavetex::Error::Codec(CodecError::BadMagic { .. })), "{e}");

    for v in [0u16, 2, 0xFFFF] {
        let mut b = fx.bytes.clone();
        b[4..6].copy_from_slice(&v.to_le_bytes());
        fix_header_crc(&mut b);
        let e = Model::from_bytes(&b).expect_err("wrong version");
        assert!(matches!(e, wavetex::Error::Codec(CodecError::UnsupportedVersion { found, .. }) if found == v), "{e}");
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
        assert!(matches!(&e, wavetex::Error::Codec(CodecError::Crc { tag: t, .. }) if *t == tag), "{tag}: {e}");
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
        t.run(fx, case.clone(), b, &[]);
    }
    assert_eq!(t.ok, 0, "a file with an inconsistent table decoded");
    t.assert_no_panic_no_blowup("table sizes");
    t.assert_messages("table sizes");
}

// ---------------------------------------------------------------------------------------------
// Valid-CRC damage of each section.

/// All valid-CRC damage of section `tag`: truncations, 200 bit flips, u32 fields set to
/// `0xFFFF_FFFF` in the first 64 bytes; then a missing and an empty section.
fn damage_section(fx: &Fixture, tag: &[u8; 4], names: &[&str], seed: u64) -> Tally {
    let name = wavetex_codec::container::tag_str(tag);
    let len = section_len(fx, tag);
    let mut t = Tally::default();
    let mut cuts: Vec<usize> = (0..=8).chain((1..16).map(|i| i * len / 16)).chain([len - 1, len - 2, len - 4]).collect();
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
        t.run(fx, format!("{name} flip {k}: bit {} of byte {}", bit % 8, bit / 8), &b, names);
    }
    for o in (0..len.min(64).saturating_sub(3)).step_by(4) {
        let b = with_section(fx, tag, |d| d[o..o + 4].copy_from_slice(&u32::MAX.to_le_bytes()));
        t.run(fx, format!("{name} u32 at {o} = 0xFFFFFFFF"), &b, names);
    }
    let mut c = fx.container.clone();
    if tag != b"META" {
        c.sections.retain(|s| &s.tag != tag);
        let b = c.to_bytes().expect("re-serialise");
        t.run(fx, format!("{name} missing"), &b, names);
    }
    t
}

fn check_section(tag: &[u8; 4], seed: u64) {
    let _g = serial();
    let fx = fixture();
    let names = SECTIONS.iter().find(|s| s.0 == tag).map(|s| s.1).unwrap_or(&[]);
    let t = damage_section(fx, tag, names, seed);
    let what = format!("section {}", wavetex_codec::container::tag_str(tag));
    t.assert_no_panic_no_blowup(&what);
    t.assert_messages(&what);
}

#[test]
fn section_meta_valid_crc_damage() {
    check_section(b"META", 11);
}

#[test]
fn section_mesh_valid_crc_damage() {
    check_section(b"MESH", 12);
}

#[test]
fn section_atlas_valid_crc_damage() {
    check_section(b"ATLS", 13);
}

#[test]
fn section_conditions_valid_crc_damage() {
    check_section(b"COND", 14);
}

#[test]
fn section_params_valid_crc_damage() {
    check_section(b"PARM", 15);
}

#[test]
fn section_residual_valid_crc_damage() {
    check_section(b"RESD", 16);
}
