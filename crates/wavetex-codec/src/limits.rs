//! Decoder limits: how much a model file may make its decoder allocate.
//!
//! Every decoder in this workspace first bounds what a file asks for by what the file's byte length
//! can justify (a mesh stream holds at most [`crate::mesh::PER_BYTE`] triangles per byte, a
//! coefficient stream at most [`crate::coeff::BLOCKS_PER_BYTE`] blocks per byte, and so on: see
//! `docs/FORMAT.md`, "Decoder limits"). That is not enough on its own: the atlas's texel count is
//! fixed by the geometry (up to 256 x 256 texels per patch) and a residual of all-zero columns is
//! almost free to code, so a file of a few kilobytes can honestly describe gigabytes of decoded
//! data. [`Limits`] is the caller's budget on top of that (like `image::Limits`): decoders estimate
//! their peak memory from the header before allocating and refuse with
//! [`CodecError::MemoryLimit`] (naming what asked and the limit) when it is above
//! [`Limits::max_alloc`]. [`Limits::reserve`] takes an estimate out of the budget, so that the
//! sections of one file share it.

use crate::error::{CodecError, Result};

/// Default [`Limits::max_alloc`]: 1 GiB.
pub const DEFAULT_MAX_ALLOC: u64 = 1 << 30;
/// Default [`Limits::max_texels`]: 2^26 (a 4 GiB residual at one view already).
pub const DEFAULT_MAX_TEXELS: u64 = 1 << 26;
/// Default [`Limits::max_views`]: 2^16, the most a conditions section may hold.
pub const DEFAULT_MAX_VIEWS: u64 = 1 << 16;

/// What a decode may allocate. `Default` is the budget for untrusted files; see
/// [`Limits::no_limits`] for files the caller made itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Most bytes the decode may hold at its peak (estimated from the header before
    /// allocating). Default [`DEFAULT_MAX_ALLOC`].
    pub max_alloc: u64,
    /// Most texels a model's atlas may have. Default [`DEFAULT_MAX_TEXELS`].
    pub max_texels: u64,
    /// Most captured views a model may have. Default [`DEFAULT_MAX_VIEWS`].
    pub max_views: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_alloc: DEFAULT_MAX_ALLOC,
            max_texels: DEFAULT_MAX_TEXELS,
            max_views: DEFAULT_MAX_VIEWS,
        }
    }
}

impl Limits {
    /// No caller limit (the format's own bounds still apply): for files this process wrote.
    pub fn no_limits() -> Self {
        Limits {
            max_alloc: u64::MAX,
            max_texels: u64::MAX,
            max_views: u64::MAX,
        }
    }

    /// The default limits with a memory budget of `bytes`.
    pub fn with_max_alloc(bytes: u64) -> Self {
        Limits {
            max_alloc: bytes,
            ..Limits::default()
        }
    }

    /// Fails with [`CodecError::MemoryLimit`] when `bytes` (the estimated peak of `what`) is above
    /// the budget left; otherwise takes it out of the budget.
    pub fn reserve(&mut self, what: impl Into<String>, bytes: u64) -> Result<()> {
        if bytes > self.max_alloc {
            return Err(CodecError::MemoryLimit {
                what: what.into(),
                needed: bytes,
                limit: self.max_alloc,
            });
        }
        self.max_alloc -= bytes;
        Ok(())
    }

    /// Like [`Limits::reserve`] but leaves the budget as it is (for an estimate that a later
    /// reservation covers).
    pub fn check(&self, what: impl Into<String>, bytes: u64) -> Result<()> {
        let mut budget = *self;
        budget.reserve(what, bytes)
    }

    /// Fails with [`CodecError::Limits`] when `count` (of `what`) is above `limit`, the field
    /// `field` of these limits.
    pub fn check_count(what: &str, count: u64, limit: u64, field: &str) -> Result<()> {
        if count > limit {
            return Err(CodecError::limits(format!(
                "{what}: {count} is above the limit of {limit} (Limits::{field})"
            )));
        }
        Ok(())
    }
}

/// `bytes` for a message: `"9,210,691,584 bytes (8.58 GiB)"`.
pub fn human_bytes(bytes: u64) -> String {
    let mut digits = bytes.to_string();
    let mut i = digits.len();
    while i > 3 {
        i -= 3;
        digits.insert(i, ',');
    }
    const UNITS: [(&str, f64); 3] = [
        ("GiB", 1024.0 * 1024.0 * 1024.0),
        ("MiB", 1024.0 * 1024.0),
        ("KiB", 1024.0),
    ];
    match UNITS.iter().find(|(_, u)| bytes as f64 >= *u) {
        Some((name, u)) => format!("{digits} bytes ({:.2} {name})", bytes as f64 / u),
        None => format!("{digits} bytes"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reserve_takes_from_the_budget_and_refuses_above_it() {
        let mut l = Limits::with_max_alloc(1000);
        l.reserve("a", 600).unwrap();
        assert_eq!(l.max_alloc, 400);
        l.check("b", 400).unwrap();
        assert_eq!(l.max_alloc, 400, "check leaves the budget");
        let e = l.reserve("the residual", 401).unwrap_err();
        assert!(
            matches!(
                e,
                CodecError::MemoryLimit {
                    needed: 401,
                    limit: 400,
                    ..
                }
            ),
            "{e:?}"
        );
        let msg = e.to_string();
        assert!(msg.contains("the residual") && msg.contains("401") && msg.contains("400"));
        assert_eq!(l.max_alloc, 400, "a refused reservation takes nothing");
        let mut n = Limits::no_limits();
        n.reserve("huge", u64::MAX / 2).unwrap();
    }

    #[test]
    fn counts_and_messages() {
        assert!(Limits::check_count("texels", 10, 10, "max_texels").is_ok());
        let e = Limits::check_count("texels", 11, 10, "max_texels").unwrap_err();
        assert!(e.to_string().contains("max_texels"), "{e}");
        assert_eq!(human_bytes(999), "999 bytes");
        assert_eq!(human_bytes(9_210_691_584), "9,210,691,584 bytes (8.58 GiB)");
        assert_eq!(human_bytes(1 << 20), "1,048,576 bytes (1.00 MiB)");
    }
}
