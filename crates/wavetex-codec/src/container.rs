//! The `.wtex` container: magic, version, a CRC-protected section table, and sections.
//!
//! Layout (all integers little-endian; see `docs/FORMAT.md`):
//!
//! ```text
//! 0   4  magic "WTEX"
//! 4   2  version (u16) = 1
//! 6   2  flags (u16) = 0
//! 8   4  section count N (u32)
//! 12  24*N section table: tag [4] | offset u64 | length u64 | crc32 u32
//! ..  4  CRC-32 of bytes 0 .. 12 + 24*N (header and table)
//! ..     section payloads (contiguous, in table order, when written by this crate)
//! ```
//!
//! The first section is `META`, UTF-8 JSON. Other payloads are opaque bytes to the container;
//! [`compress`] / [`decompress_bounded`] offer zstd for generic sections.

use crate::bytes::ByteReader;
use crate::error::{CodecError, Result};
use std::io::Read;
use std::path::Path;

/// File magic.
pub const MAGIC: [u8; 4] = *b"WTEX";
/// The container version this build writes and reads.
pub const VERSION: u16 = 1;
/// Tag of the mandatory first (JSON metadata) section.
pub const META: [u8; 4] = *b"META";
/// Most sections a file may have.
pub const MAX_SECTIONS: usize = 1024;
const HEADER_LEN: usize = 12;
const ENTRY_LEN: usize = 24;

/// One tagged section.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Section {
    /// Four-byte tag, e.g. `*b"MESH"`.
    pub tag: [u8; 4],
    /// Payload bytes.
    pub data: Vec<u8>,
}

/// A `.wtex` file in memory.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Container {
    /// Sections in file order; the first must be `META`.
    pub sections: Vec<Section>,
}

/// Human-readable form of a tag (non-printable bytes escaped).
pub fn tag_str(tag: &[u8; 4]) -> String {
    tag.iter()
        .flat_map(|&b| std::ascii::escape_default(b))
        .map(char::from)
        .collect()
}

impl Container {
    /// A container whose first section is `META` holding `meta` serialised as JSON.
    pub fn with_meta(meta: &serde_json::Value) -> Result<Self> {
        let data =
            serde_json::to_vec(meta).map_err(|e| CodecError::invalid(format!("META JSON: {e}")))?;
        Ok(Container {
            sections: vec![Section { tag: META, data }],
        })
    }

    /// Appends a section.
    pub fn push(&mut self, tag: [u8; 4], data: Vec<u8>) {
        self.sections.push(Section { tag, data });
    }

    /// The payload of the section with `tag`, if present.
    pub fn get(&self, tag: &[u8; 4]) -> Option<&[u8]> {
        self.sections
            .iter()
            .find(|s| &s.tag == tag)
            .map(|s| s.data.as_slice())
    }

    /// The payload of `tag`, or a [`CodecError::Corrupt`] naming the missing section.
    pub fn require(&self, tag: &[u8; 4]) -> Result<&[u8]> {
        self.get(tag)
            .ok_or_else(|| CodecError::corrupt(format!("missing section {}", tag_str(tag))))
    }

    /// The parsed `META` JSON.
    pub fn meta(&self) -> Result<serde_json::Value> {
        let m = self.require(&META)?;
        serde_json::from_slice(m).map_err(|e| CodecError::corrupt(format!("META JSON: {e}")))
    }

    fn validate(&self) -> Result<()> {
        if self.sections.first().map(|s| s.tag) != Some(META) {
            return Err(CodecError::invalid("the first section must be META"));
        }
        if self.sections.len() > MAX_SECTIONS {
            return Err(CodecError::limits(format!(
                "{} sections > {MAX_SECTIONS}",
                self.sections.len()
            )));
        }
        for (i, s) in self.sections.iter().enumerate() {
            if self.sections[..i].iter().any(|t| t.tag == s.tag) {
                return Err(CodecError::invalid(format!(
                    "duplicate section {}",
                    tag_str(&s.tag)
                )));
            }
        }
        Ok(())
    }

    /// Serialises the container.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        self.validate()?;
        let n = self.sections.len();
        let table_end = HEADER_LEN + ENTRY_LEN * n + 4;
        let total: usize = table_end + self.sections.iter().map(|s| s.data.len()).sum::<usize>();
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
        out.extend_from_slice(&(n as u32).to_le_bytes());
        let mut offset = table_end as u64;
        for s in &self.sections {
            out.extend_from_slice(&s.tag);
            out.extend_from_slice(&offset.to_le_bytes());
            out.extend_from_slice(&(s.data.len() as u64).to_le_bytes());
            out.extend_from_slice(&crc32fast::hash(&s.data).to_le_bytes());
            offset += s.data.len() as u64;
        }
        let hcrc = crc32fast::hash(&out);
        out.extend_from_slice(&hcrc.to_le_bytes());
        for s in &self.sections {
            out.extend_from_slice(&s.data);
        }
        debug_assert_eq!(out.len(), total);
        Ok(out)
    }

    /// Parses and fully verifies a container: magic, version, table bounds, header CRC, sections
    /// inside the file and non-overlapping, unique tags, `META` first, section CRCs. Allocation is
    /// bounded by the input length.
    pub fn from_bytes(b: &[u8]) -> Result<Self> {
        let avail = b.len() as u64;
        if b.len() < HEADER_LEN {
            if b.len() >= 4 && b[..4] != MAGIC {
                return Err(CodecError::BadMagic {
                    found: [b[0], b[1], b[2], b[3]],
                });
            }
            return Err(CodecError::truncated(
                "container header",
                HEADER_LEN as u64,
                avail,
            ));
        }
        let magic = [b[0], b[1], b[2], b[3]];
        if magic != MAGIC {
            return Err(CodecError::BadMagic { found: magic });
        }
        let mut header = ByteReader::new(&b[4..HEADER_LEN], "container header");
        let version = header.u16("version")?;
        if version != VERSION {
            return Err(CodecError::UnsupportedVersion {
                found: version,
                supported: VERSION,
            });
        }
        let flags = header.u16("flags")?;
        if flags != 0 {
            return Err(CodecError::corrupt(format!(
                "header flags = {flags:#06x} (no flags are defined)"
            )));
        }
        let n = header.u32("section count")? as usize;
        if n > MAX_SECTIONS {
            return Err(CodecError::limits(format!(
                "section count {n} > {MAX_SECTIONS}"
            )));
        }
        let table_end = HEADER_LEN + ENTRY_LEN * n + 4;
        if b.len() < table_end {
            return Err(CodecError::truncated(
                format!("section table ({n} sections)"),
                table_end as u64,
                avail,
            ));
        }
        let stored = ByteReader::new(&b[table_end - 4..table_end], "section table").u32("crc")?;
        let computed = crc32fast::hash(&b[..table_end - 4]);
        if stored != computed {
            return Err(CodecError::Crc {
                tag: "header".into(),
                stored,
                computed,
            });
        }
        let mut entries: Vec<([u8; 4], u64, u64, u32)> = Vec::with_capacity(n);
        let mut table = ByteReader::new(&b[HEADER_LEN..table_end - 4], "section table");
        for _ in 0..n {
            let t = table.take(4, "tag")?;
            let tag = [t[0], t[1], t[2], t[3]];
            let off = table.u64("offset")?;
            let len = table.u64("length")?;
            let crc = table.u32("crc")?;
            let end = off.checked_add(len).ok_or_else(|| {
                CodecError::corrupt(format!("section {} offset+length overflows", tag_str(&tag)))
            })?;
            if off < table_end as u64 {
                return Err(CodecError::corrupt(format!(
                    "section {} starts at {off}, inside the header (ends at {table_end})",
                    tag_str(&tag)
                )));
            }
            if end > avail {
                return Err(CodecError::truncated(
                    format!("section {}", tag_str(&tag)),
                    end,
                    avail,
                ));
            }
            if entries.iter().any(|e| e.0 == tag) {
                return Err(CodecError::corrupt(format!(
                    "duplicate section {}",
                    tag_str(&tag)
                )));
            }
            entries.push((tag, off, len, crc));
        }
        if entries.first().map(|e| e.0) != Some(META) {
            return Err(CodecError::corrupt("the first section is not META"));
        }
        let mut spans: Vec<(u64, u64)> = entries.iter().map(|e| (e.1, e.1 + e.2)).collect();
        spans.sort_unstable();
        if spans.windows(2).any(|w| w[1].0 < w[0].1) {
            return Err(CodecError::corrupt("sections overlap"));
        }
        let mut sections = Vec::with_capacity(n);
        for (tag, off, len, crc) in entries {
            // In bounds: checked against the file length above.
            let data = &b[off as usize..(off + len) as usize];
            let computed = crc32fast::hash(data);
            if computed != crc {
                return Err(CodecError::Crc {
                    tag: tag_str(&tag),
                    stored: crc,
                    computed,
                });
            }
            sections.push(Section {
                tag,
                data: data.to_vec(),
            });
        }
        Ok(Container { sections })
    }

    /// Writes the container atomically ([`crate::atomic::write_atomic`]).
    pub fn write_atomic(&self, path: &Path) -> Result<()> {
        let bytes = self.to_bytes()?;
        crate::atomic::write_atomic(path, &bytes).map_err(|cause| CodecError::Io {
            path: path.to_path_buf(),
            cause,
        })
    }

    /// Reads and verifies a container file.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|cause| CodecError::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::from_bytes(&bytes)
    }
}

/// zstd-compresses a generic section (level 19).
pub fn compress(data: &[u8]) -> Result<Vec<u8>> {
    zstd::bulk::compress(data, 19).map_err(|e| CodecError::invalid(format!("zstd: {e}")))
}

/// Decompresses zstd data, refusing output longer than `max_len` bytes. The output buffer grows
/// with the data actually decoded, never to `max_len` up front.
pub fn decompress_bounded(data: &[u8], max_len: usize) -> Result<Vec<u8>> {
    let dec = zstd::stream::read::Decoder::new(data)
        .map_err(|e| CodecError::corrupt(format!("zstd: {e}")))?;
    let mut out = Vec::new();
    dec.take(max_len as u64 + 1)
        .read_to_end(&mut out)
        .map_err(|e| CodecError::corrupt(format!("zstd stream: {e}")))?;
    if out.len() > max_len {
        return Err(CodecError::limits(format!(
            "zstd section decompresses to more than {max_len} bytes"
        )));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Container {
        let mut c =
            Container::with_meta(&serde_json::json!({"keep": 2.0, "wavelet": "db4"})).unwrap();
        c.push(*b"MESH", vec![1, 2, 3]);
        c.push(*b"RESD", (0..=255).collect());
        c.push(*b"EMPT", vec![]);
        c
    }

    #[test]
    fn round_trip() {
        let c = sample();
        let b = c.to_bytes().unwrap();
        let d = Container::from_bytes(&b).unwrap();
        assert_eq!(c, d);
        assert_eq!(d.meta().unwrap()["wavelet"], "db4");
        assert_eq!(d.get(b"MESH"), Some(&[1u8, 2, 3][..]));
    }

    #[test]
    fn specific_errors() {
        let b = sample().to_bytes().unwrap();
        let mut x = b.clone();
        x[0] = b'X';
        assert!(matches!(
            Container::from_bytes(&x),
            Err(CodecError::BadMagic { .. })
        ));
        let mut x = b.clone();
        x[4] = 9;
        assert!(matches!(
            Container::from_bytes(&x),
            Err(CodecError::UnsupportedVersion { found: 9, .. })
        ));
        let mut x = b.clone();
        let last = x.len() - 1;
        x[last] ^= 1;
        assert!(
            matches!(Container::from_bytes(&x), Err(CodecError::Crc { ref tag, .. }) if tag == "RESD")
        );
        let mut x = b.clone();
        x[13] ^= 1; // META tag byte, caught by the header CRC
        assert!(
            matches!(Container::from_bytes(&x), Err(CodecError::Crc { ref tag, .. }) if tag == "header")
        );
        assert!(matches!(
            Container::from_bytes(&b[..b.len() - 1]),
            Err(CodecError::Truncated { .. })
        ));
        let mut dup = sample();
        dup.push(*b"MESH", vec![]);
        assert!(dup.to_bytes().is_err());
    }

    #[test]
    fn zstd_bounded() {
        let data = vec![7u8; 100_000];
        let z = compress(&data).unwrap();
        assert_eq!(decompress_bounded(&z, 100_000).unwrap(), data);
        assert!(matches!(
            decompress_bounded(&z, 99_999),
            Err(CodecError::Limits { .. })
        ));
        assert!(decompress_bounded(&z[..z.len() / 2], 100_000).is_err());
    }

    #[test]
    fn atomic_write_and_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.wtex");
        let c = sample();
        c.write_atomic(&p).unwrap();
        assert_eq!(Container::read(&p).unwrap(), c);
        let missing = dir.path().join("none.wtex");
        assert!(matches!(
            Container::read(&missing),
            Err(CodecError::Io { .. })
        ));
    }
}
