//! The fuzz targets, shared by the AFL++ binaries (`src/bin/afl_*.rs`, built with `cargo afl`)
//! and the coverage-free mutation harness (`src/bin/mutate.rs`, plain cargo).
//!
//! - [`model`]: `Model::from_bytes_with` on the input with its container CRCs recomputed first
//!   ([`fix_crcs`]), so that mutations reach the section decoders instead of stopping at a CRC
//!   mismatch; a model that decodes is also shaded for its first captured condition.
//! - [`capture`]: `capture.json` reading and validation (`wavetex_capture::spec::parse_capture`).
//! - [`mesh`]: the OBJ and PLY readers (`wavetex_geometry::Mesh::load`).
//!
//! The path-based readers get the input through a file in a per-process temporary folder.

use std::path::PathBuf;
use std::sync::OnceLock;

use wavetex::{Limits, Model, RenderOptions};

/// The input with every in-range section CRC and the header CRC recomputed (unchanged when it is
/// not a container with a readable table).
pub fn fix_crcs(data: &[u8]) -> Vec<u8> {
    let mut b = data.to_vec();
    if b.len() < 16 || &b[..4] != b"WTEX" {
        return b;
    }
    let n = u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize;
    if n > 1024 {
        return b;
    }
    let end = 12 + 24 * n;
    if b.len() < end + 4 {
        return b;
    }
    for i in 0..n {
        let e = 12 + 24 * i;
        let off = u64::from_le_bytes(b[e + 4..e + 12].try_into().unwrap_or([0; 8]));
        let len = u64::from_le_bytes(b[e + 12..e + 20].try_into().unwrap_or([0; 8]));
        let Some(stop) = off.checked_add(len) else {
            continue;
        };
        if stop <= b.len() as u64 {
            let crc = crc32fast::hash(&b[off as usize..stop as usize]);
            b[e + 20..e + 24].copy_from_slice(&crc.to_le_bytes());
        }
    }
    let crc = crc32fast::hash(&b[..end]);
    b[end..end + 4].copy_from_slice(&crc.to_le_bytes());
    b
}

/// What one model decode gave (for the mutation harness's outcome signatures).
pub enum Outcome {
    /// Decoded (and shaded).
    Decoded,
    /// A clean error, with its `{:#}` message.
    Refused(String),
}

/// Decodes `data` (CRCs fixed) under `limits`; a decoded model is shaded for its first condition.
pub fn model(data: &[u8], limits: &Limits) -> Outcome {
    let bytes = fix_crcs(data);
    match Model::from_bytes_with(&bytes, limits) {
        Ok(m) => {
            if let Some(c) = m.conditions.first() {
                let opts = RenderOptions {
                    samples_per_axis: 1,
                    shadow_resolution: 16,
                    ..RenderOptions::default()
                };
                let v = m.texel_values(c, &opts);
                assert_eq!(v.len(), m.atlas.texel_count);
            }
            Outcome::Decoded
        }
        Err(e) => {
            let mut s = e.to_string();
            let mut src = std::error::Error::source(&e);
            while let Some(x) = src {
                s.push_str(": ");
                s.push_str(&x.to_string());
                src = x.source();
            }
            assert!(!s.trim().is_empty(), "empty error message");
            Outcome::Refused(s)
        }
    }
}

fn scratch() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let base = std::env::var_os("WAVETEX_FUZZ_TMP")
            .map(PathBuf::from)
            .unwrap_or_else(std::env::temp_dir);
        let d = base.join(format!("wavetex-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("scratch folder");
        d
    })
}

/// Parses `data` as a `capture.json` (paths in it resolve inside a scratch folder).
pub fn capture(data: &[u8]) -> Result<(), String> {
    let p = scratch().join("capture.json");
    std::fs::write(&p, data).map_err(|e| e.to_string())?;
    wavetex_capture::spec::parse_capture(&p)
        .map(|_| ())
        .map_err(|e| {
            let s = e.to_string();
            assert!(!s.trim().is_empty(), "empty error message");
            s
        })
}

/// Reads `data` as a mesh file with extension `ext` (`"obj"` or `"ply"`).
pub fn mesh(data: &[u8], ext: &str) -> Result<(), String> {
    let p = scratch().join(format!("mesh.{ext}"));
    std::fs::write(&p, data).map_err(|e| e.to_string())?;
    wavetex_geometry::Mesh::load(&p).map(|_| ()).map_err(|e| {
        let s = e.to_string();
        assert!(!s.trim().is_empty(), "empty error message");
        s
    })
}

/// The limits the fuzz targets decode under: the default, or `WAVETEX_FUZZ_MAX_MEMORY` bytes.
pub fn limits() -> Limits {
    match std::env::var("WAVETEX_FUZZ_MAX_MEMORY")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        Some(b) => Limits::with_max_alloc(b),
        None => Limits::default(),
    }
}
