//! Coverage-free mutation harness for the model decoder (plain cargo, stable toolchain):
//!
//! ```text
//! cargo run --release --bin mutate -- CORPUS_DIR ITERATIONS [SEED] [CRASH_DIR]
//! ```
//!
//! Mutates the `.wtex` files of `CORPUS_DIR` with a seeded RNG (ChaCha8): truncation, bit flips,
//! byte overwrites, ranges set to 0x00 / 0xFF / random bytes, interesting `u32`/`u64` values
//! written at random offsets, varint-sized values written into one section's payload, splices of
//! two files; and in 30% of the cases a section-aware mutation (one section decoded, its zstd
//! payload decompressed, mutated, recompressed; or a `META` count set to an interesting value).
//! The target recomputes the container CRCs of every input (`fix_crcs`), so the section decoders
//! see the damage. A mutant whose outcome (decoded, or the
//! error message with its digits blanked) has not been seen before joins the corpus: the only
//! "guidance" this harness has. Every decode runs under `catch_unwind` and a counting allocator:
//! the report gives executions, time, distinct outcomes, the slowest decode and the largest
//! per-decode peak of live heap bytes; panicking inputs are written to `CRASH_DIR`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::collections::HashSet;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex_fuzz::{fix_crcs, model, Outcome};

struct Counting;
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

fn note(size: usize) {
    let live = LIVE.fetch_add(size, Ordering::Relaxed) + size;
    PEAK.fetch_max(live, Ordering::Relaxed);
}

// SAFETY: forwards to `System`, only counting sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(l) };
        if !p.is_null() {
            note(l.size());
        }
        p
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(l) };
        if !p.is_null() {
            note(l.size());
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, l: Layout) {
        unsafe { System.dealloc(ptr, l) };
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
    }
    unsafe fn realloc(&self, ptr: *mut u8, l: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, l, new_size) };
        if !p.is_null() {
            LIVE.fetch_sub(l.size(), Ordering::Relaxed);
            note(new_size);
        }
        p
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const INTERESTING: [u64; 12] = [
    0,
    1,
    0x7f,
    0xff,
    0xffff,
    0x1_0000,
    0x7fff_ffff,
    0xffff_ffff,
    0x1_0000_0000,
    u64::MAX,
    256,
    65_536,
];

fn mutate(rng: &mut ChaCha8Rng, a: &[u8], b: &[u8]) -> Vec<u8> {
    let mut x = a.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        if x.is_empty() {
            break;
        }
        let n = x.len();
        match rng.random_range(0..9) {
            0 => x.truncate(rng.random_range(0..n)),
            1 | 2 => {
                let bit = rng.random_range(0..n * 8);
                x[bit / 8] ^= 1 << (bit % 8);
            }
            3 => x[rng.random_range(0..n)] = rng.random(),
            4 => {
                let s = rng.random_range(0..n);
                let e = (s + rng.random_range(1..=64)).min(n);
                let v: u8 = match rng.random_range(0..3) {
                    0 => 0,
                    1 => 0xff,
                    _ => rng.random(),
                };
                x[s..e].iter_mut().for_each(|c| *c = v);
            }
            5 | 6 => {
                let v = INTERESTING[rng.random_range(0..INTERESTING.len())];
                let w = if rng.random_bool(0.5) { 4 } else { 8 };
                if n >= w {
                    let o = rng.random_range(0..=n - w);
                    x[o..o + w].copy_from_slice(&v.to_le_bytes()[..w]);
                }
            }
            7 => {
                // Splice: a prefix of this file and a suffix of another.
                let cut = rng.random_range(0..n);
                let from = rng.random_range(0..b.len().max(1));
                x.truncate(cut);
                x.extend_from_slice(b.get(from..).unwrap_or(&[]));
            }
            _ => {
                // A LEB128 varint (the atlas layout's unit) of a large value at a random offset.
                let mut v: u64 = 1 << rng.random_range(7..40);
                let o = rng.random_range(0..n);
                let mut k = o;
                while k < n {
                    let byte = (v & 0x7f) as u8;
                    v >>= 7;
                    x[k] = if v == 0 { byte } else { byte | 0x80 };
                    k += 1;
                    if v == 0 {
                        break;
                    }
                }
            }
        }
    }
    x
}

/// A section-aware mutation: one section of the container decoded (zstd sections decompressed),
/// mutated with [`mutate`]'s byte mutators (or, for `META`, a count set to an interesting value),
/// recompressed and re-serialised with fresh CRCs. Falls back to [`mutate`] when `a` is not a
/// readable container.
fn mutate_section(rng: &mut ChaCha8Rng, a: &[u8], b: &[u8]) -> Vec<u8> {
    use wavetex_codec::container::{compress, decompress_bounded, Container};
    let Ok(mut c) = Container::from_bytes(&fix_crcs(a)) else {
        return mutate(rng, a, b);
    };
    let i = rng.random_range(0..c.sections.len());
    let tag = c.sections[i].tag;
    let data = &mut c.sections[i].data;
    if &tag == b"META" {
        if let Ok(mut v) = serde_json::from_slice::<serde_json::Value>(data) {
            let key = ["texels", "views", "width", "height", "keep", "patch_size"]
                [rng.random_range(0..6)];
            let val = INTERESTING[rng.random_range(0..INTERESTING.len())];
            v[key] = serde_json::json!(val);
            *data = serde_json::to_vec(&v).unwrap_or_default();
        }
    } else if &tag == b"ATLS" || &tag == b"COND" {
        if let Ok(raw) = decompress_bounded(data, 1 << 24) {
            let m = mutate(rng, &raw, &raw);
            *data = compress(&m).unwrap_or_default();
        }
    } else {
        *data = mutate(rng, data, data);
    }
    c.to_bytes().unwrap_or_else(|_| a.to_vec())
}

/// The outcome with numbers blanked (decimal, and words of 8 hex digits such as CRCs), so that
/// counts do not make every message new.
fn signature(o: &Outcome) -> String {
    match o {
        Outcome::Decoded => "decoded".into(),
        Outcome::Refused(m) => m
            .split(' ')
            .map(|w| {
                if w.len() >= 8 && w.chars().all(|c| c.is_ascii_hexdigit() || c == ',') {
                    "#".to_string()
                } else {
                    w.chars()
                        .map(|c| if c.is_ascii_digit() { '#' } else { c })
                        .collect()
                }
            })
            .collect::<Vec<_>>()
            .join(" "),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: mutate CORPUS_DIR ITERATIONS [SEED] [CRASH_DIR]");
        std::process::exit(2);
    }
    let dir = PathBuf::from(&args[1]);
    let iters: u64 = args[2].parse().expect("ITERATIONS: a number");
    let seed: u64 = args
        .get(3)
        .map_or(1, |s| s.parse().expect("SEED: a number"));
    let crash_dir = args.get(4).map(PathBuf::from);
    let mut corpus: Vec<Vec<u8>> = std::fs::read_dir(&dir)
        .expect("corpus folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "wtex"))
        .map(|p| std::fs::read(p).expect("read seed"))
        .collect();
    assert!(!corpus.is_empty(), "no .wtex seeds in {}", dir.display());
    let seeds = corpus.len();
    let limits = wavetex_fuzz::limits();
    // Quiet panics: they are counted and reported here.
    std::panic::set_hook(Box::new(|_| {}));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut seen: HashSet<String> = HashSet::new();
    let (mut ok, mut err, mut panics, mut slow) = (0u64, 0u64, 0u64, 0u64);
    let mut slowest = (Duration::ZERO, 0usize);
    let mut max_peak = (0usize, 0usize);
    let start = Instant::now();
    for k in 0..iters {
        let a = &corpus[rng.random_range(0..corpus.len())];
        let b = &corpus[rng.random_range(0..corpus.len())];
        let input = if rng.random_bool(0.3) {
            mutate_section(&mut rng, a, b)
        } else {
            mutate(&mut rng, a, b)
        };
        let base = LIVE.load(Ordering::Relaxed);
        PEAK.store(base, Ordering::Relaxed);
        let t = Instant::now();
        let res = catch_unwind(AssertUnwindSafe(|| model(&input, &limits)));
        let dt = t.elapsed();
        let peak = PEAK.load(Ordering::Relaxed).saturating_sub(base);
        if peak > max_peak.0 {
            max_peak = (peak, input.len());
        }
        if dt > slowest.0 {
            slowest = (dt, input.len());
        }
        if dt > Duration::from_secs(1) {
            slow += 1;
        }
        match res {
            Ok(o) => {
                match o {
                    Outcome::Decoded => ok += 1,
                    Outcome::Refused(_) => err += 1,
                }
                if seen.insert(signature(&o)) && corpus.len() < 4096 {
                    corpus.push(input);
                }
            }
            Err(_) => {
                panics += 1;
                if let Some(d) = &crash_dir {
                    let _ = std::fs::create_dir_all(d);
                    let _ = std::fs::write(d.join(format!("crash-{seed}-{k}.wtex")), &input);
                }
            }
        }
        if (k + 1) % 100_000 == 0 {
            eprintln!(
                "{} execs, {:.0} s, {} outcomes, {} panics",
                k + 1,
                start.elapsed().as_secs_f64(),
                seen.len(),
                panics
            );
        }
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "{iters} decodes in {secs:.1} s ({:.0}/s), seed {seed}, {seeds} seed files, corpus {}: \
         {ok} decoded, {err} clean errors, {panics} panics, {slow} over 1 s; {} distinct outcomes; \
         slowest {:.1} ms ({} B input); largest decode peak {} B ({} B input)",
        iters as f64 / secs,
        corpus.len(),
        seen.len(),
        slowest.0.as_secs_f64() * 1000.0,
        slowest.1,
        max_peak.0,
        max_peak.1
    );
    if panics > 0 {
        std::process::exit(1);
    }
}
