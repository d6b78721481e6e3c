//! The work folder's files: what one stage of a chunked build hands to the next.
//!
//! Every file starts with the same header, little-endian:
//!
//! | bytes | field |
//! |---|---|
//! | 4 | magic `WTWK` |
//! | 2 | format version (1) |
//! | 1 | kind: 1 unwrap, 2 fit, 3 residual, 4 atlas |
//! | 1 | reserved (0) |
//! | 8 | build key: FNV-1a 64 of the capture file, the coded mesh and the build options |
//! | 4 | views of the capture |
//! | 8 | texels of the atlas |
//! | 4 + 4 | the views this file holds, `start..end` |
//!
//! and a payload by kind (arrays of `f32` triples for texel-view values, view-major over the
//! file's views). A reader checks every field against what its own setup computed before it
//! takes a value, and every length against the bytes that are there before it allocates: a file
//! of another build, a truncated one or a corrupt one is an error naming the file and the field,
//! never a wrong model.

use std::ops::Range;
use std::path::Path;

use crate::Error;

const MAGIC: &[u8; 4] = b"WTWK";
const VERSION: u16 = 1;
/// Header bytes.
pub const HEADER_LEN: usize = 4 + 2 + 1 + 1 + 8 + 4 + 8 + 4 + 4;

/// What a work file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A range of views unwrapped: diffuse, unfiltered, weight and the parallel-polarizer
    /// specular of the views that have one.
    Unwrap = 1,
    /// The fit stage's result: lit masks, weights, coded parameter and normal maps.
    Fit = 2,
    /// A range of views' residual components.
    Residual = 3,
    /// The atlas's triangle classes, so that the later processes need not size the triangles
    /// from every camera again (15 s at 2048² x 72 views). Its texels field is 0.
    Atlas = 4,
}

impl Kind {
    fn from_u8(b: u8) -> Option<Kind> {
        match b {
            1 => Some(Kind::Unwrap),
            2 => Some(Kind::Fit),
            3 => Some(Kind::Residual),
            4 => Some(Kind::Atlas),
            _ => None,
        }
    }
    /// The stage's name, as the command line spells it.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Unwrap => "unwrap",
            Kind::Fit => "fit",
            Kind::Residual => "residual",
            Kind::Atlas => "atlas",
        }
    }
}

/// A work file's header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// What the file holds.
    pub kind: Kind,
    /// The build it belongs to.
    pub key: u64,
    /// Views of the capture.
    pub n_views: u32,
    /// Texels of the atlas.
    pub n_texels: u64,
    /// The views the file holds.
    pub views: Range<u32>,
}

/// FNV-1a, 64 bits, over `parts` (each length-prefixed, so that the split between parts
/// counts): the build key. Written here rather than taken from a crate because it is six lines
/// and its value must never change between versions of a dependency (work files outlive a
/// process).
pub fn fnv1a64(parts: &[&[u8]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    for p in parts {
        eat(&(p.len() as u64).to_le_bytes());
        eat(p);
    }
    h
}

/// Appends little-endian values to a buffer.
#[derive(Debug, Default)]
pub struct Writer {
    /// The bytes so far.
    pub buf: Vec<u8>,
}

impl Writer {
    /// A writer that starts with `header`.
    pub fn new(header: &Header) -> Writer {
        let mut w = Writer::default();
        w.buf.extend_from_slice(MAGIC);
        w.buf.extend_from_slice(&VERSION.to_le_bytes());
        w.buf.push(header.kind as u8);
        w.buf.push(0);
        w.u64(header.key);
        w.u32(header.n_views);
        w.u64(header.n_texels);
        w.u32(header.views.start);
        w.u32(header.views.end);
        w
    }
    /// One `u32`.
    pub fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// One `u64`.
    pub fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A length-prefixed byte string.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u64(b.len() as u64);
        self.buf.extend_from_slice(b);
    }
    /// `f32` values, bit-exact (no length: the reader knows it from the header).
    pub fn f32s(&mut self, v: &[f32]) {
        self.buf.reserve(v.len() * 4);
        for x in v {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }
    /// RGB triples of `f32`.
    pub fn rgbs(&mut self, v: &[[f32; 3]]) {
        self.buf.reserve(v.len() * 12);
        for x in v {
            for c in x {
                self.buf.extend_from_slice(&c.to_le_bytes());
            }
        }
    }
    /// `f64` values, bit-exact.
    pub fn f64s(&mut self, v: &[f64]) {
        self.buf.reserve(v.len() * 8);
        for x in v {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }
    /// Booleans, one bit each (LSB first), padded to whole bytes.
    pub fn bits(&mut self, v: &[bool]) {
        for chunk in v.chunks(8) {
            let mut b = 0u8;
            for (i, &x) in chunk.iter().enumerate() {
                b |= u8::from(x) << i;
            }
            self.buf.push(b);
        }
    }
}

/// Reads a work file's bytes, every length checked against what is left.
#[derive(Debug)]
pub struct Reader<'a> {
    path: &'a Path,
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// Checks the header of `data` (read from `path`) against `expected` and returns a reader
    /// at the payload.
    pub fn open(path: &'a Path, data: &'a [u8], expected: &Expected) -> Result<Reader<'a>, Error> {
        let header = parse_header(path, data)?;
        expected.check(path, &header)?;
        Ok(Reader {
            path,
            data,
            pos: HEADER_LEN,
        })
    }

    fn take(&mut self, n: usize, field: &str) -> Result<&'a [u8], Error> {
        let left = self.data.len() - self.pos;
        if n > left {
            return Err(Error::invalid(
                self.path,
                field,
                format!("truncated: needs {n} more bytes, {left} are left"),
            ));
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    /// One `u64`.
    pub fn u64(&mut self, field: &str) -> Result<u64, Error> {
        let b = self.take(8, field)?;
        Ok(u64::from_le_bytes(b.try_into().expect("8 bytes")))
    }
    /// A length-prefixed byte string.
    pub fn bytes(&mut self, field: &str) -> Result<&'a [u8], Error> {
        let n = self.u64(field)?;
        let n = usize::try_from(n).map_err(|_| Error::invalid(self.path, field, "length"))?;
        self.take(n, field)
    }
    /// `n` `f32` values.
    pub fn f32s(&mut self, n: usize, field: &str) -> Result<Vec<f32>, Error> {
        let b = self.take(n.saturating_mul(4), field)?;
        Ok(b.chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect())
    }
    /// `n` RGB triples.
    pub fn rgbs(&mut self, n: usize, field: &str) -> Result<Vec<[f32; 3]>, Error> {
        let b = self.take(n.saturating_mul(12), field)?;
        Ok(b.chunks_exact(12)
            .map(|c| {
                std::array::from_fn(|k| {
                    f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().expect("4 bytes"))
                })
            })
            .collect())
    }
    /// `n` `f64` values.
    pub fn f64s(&mut self, n: usize, field: &str) -> Result<Vec<f64>, Error> {
        let b = self.take(n.saturating_mul(8), field)?;
        Ok(b.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect())
    }
    /// `n` booleans, as [`Writer::bits`] packed them.
    pub fn bits(&mut self, n: usize, field: &str) -> Result<Vec<bool>, Error> {
        let b = self.take(n.div_ceil(8), field)?;
        Ok((0..n).map(|i| b[i / 8] >> (i % 8) & 1 == 1).collect())
    }
    /// One byte.
    pub fn u8(&mut self, field: &str) -> Result<u8, Error> {
        Ok(self.take(1, field)?[0])
    }
    /// Fails unless every byte was read.
    pub fn finish(self) -> Result<(), Error> {
        let left = self.data.len() - self.pos;
        if left != 0 {
            return Err(Error::invalid(
                self.path,
                "payload",
                format!("{left} bytes after the end of the data"),
            ));
        }
        Ok(())
    }
}

/// What a reader expects of a header: its own build's key and sizes.
#[derive(Debug, Clone)]
pub struct Expected {
    /// The kind asked for.
    pub kind: Kind,
    /// This build's key.
    pub key: u64,
    /// Views of the capture.
    pub n_views: u32,
    /// Texels of the atlas.
    pub n_texels: u64,
}

impl Expected {
    fn check(&self, path: &Path, h: &Header) -> Result<(), Error> {
        if h.kind != self.kind {
            return Err(Error::invalid(
                path,
                "kind",
                format!("holds {}, expected {}", h.kind.name(), self.kind.name()),
            ));
        }
        if h.key != self.key {
            return Err(Error::invalid(
                path,
                "key",
                "written by a build of another capture or with other options (a work folder \
                 serves one build: remove the file, or use another --work folder)",
            ));
        }
        if h.n_views != self.n_views || h.n_texels != self.n_texels {
            return Err(Error::invalid(
                path,
                "size",
                format!(
                    "{} views x {} texels, this build has {} x {}",
                    h.n_views, h.n_texels, self.n_views, self.n_texels
                ),
            ));
        }
        if h.views.start >= h.views.end || h.views.end > h.n_views {
            return Err(Error::invalid(
                path,
                "views",
                format!(
                    "{}..{} is not a range of the {} views",
                    h.views.start, h.views.end, h.n_views
                ),
            ));
        }
        Ok(())
    }
}

/// Parses the header of `data` (read from `path`).
pub fn parse_header(path: &Path, data: &[u8]) -> Result<Header, Error> {
    if data.len() < HEADER_LEN {
        return Err(Error::invalid(
            path,
            "header",
            format!("truncated: {} bytes, a header has {HEADER_LEN}", data.len()),
        ));
    }
    if &data[..4] != MAGIC {
        return Err(Error::invalid(path, "magic", "not a wavetex work file"));
    }
    let u32_at = |o: usize| u32::from_le_bytes(data[o..o + 4].try_into().expect("4 bytes"));
    let u64_at = |o: usize| u64::from_le_bytes(data[o..o + 8].try_into().expect("8 bytes"));
    let version = u16::from_le_bytes([data[4], data[5]]);
    if version != VERSION {
        return Err(Error::invalid(
            path,
            "version",
            format!("format version {version}, this wavetex reads {VERSION}"),
        ));
    }
    let kind = Kind::from_u8(data[6])
        .ok_or_else(|| Error::invalid(path, "kind", format!("unknown kind {}", data[6])))?;
    Ok(Header {
        kind,
        key: u64_at(8),
        n_views: u32_at(16),
        n_texels: u64_at(20),
        views: u32_at(28)..u32_at(32),
    })
}

/// Reads the first [`HEADER_LEN`] bytes of `path` (fewer when the file is shorter).
pub fn read_head(path: &Path) -> Result<Vec<u8>, Error> {
    use std::io::Read;
    let mut head = Vec::with_capacity(HEADER_LEN);
    std::fs::File::open(path)
        .and_then(|f| f.take(HEADER_LEN as u64).read_to_end(&mut head))
        .map_err(|e| Error::io(path, e))?;
    Ok(head)
}

/// Reads `path` whole, the error naming it.
pub fn read(path: &Path) -> Result<Vec<u8>, Error> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Header {
        Header {
            kind: Kind::Residual,
            key: 0x1234_5678_9abc_def0,
            n_views: 8,
            n_texels: 5,
            views: 2..4,
        }
    }

    fn expected() -> Expected {
        Expected {
            kind: Kind::Residual,
            key: 0x1234_5678_9abc_def0,
            n_views: 8,
            n_texels: 5,
        }
    }

    #[test]
    fn values_round_trip_bit_exactly() {
        let mut w = Writer::new(&header());
        let rgb = vec![[1.5f32, -0.0, f32::MIN_POSITIVE], [3.0, 1e-30, -7.25]];
        let bits = vec![true, false, true, true, false, false, false, true, true];
        w.rgbs(&rgb);
        w.bits(&bits);
        w.f64s(&[std::f64::consts::PI]);
        w.bytes(b"abc");
        let p = Path::new("x.bin");
        assert_eq!(parse_header(p, &w.buf).expect("header"), header());
        let mut r = Reader::open(p, &w.buf, &expected()).expect("open");
        let back = r.rgbs(2, "rgb").expect("rgb");
        assert_eq!(
            back.iter()
                .flatten()
                .map(|x| x.to_bits())
                .collect::<Vec<_>>(),
            rgb.iter()
                .flatten()
                .map(|x| x.to_bits())
                .collect::<Vec<_>>()
        );
        assert_eq!(r.bits(9, "bits").expect("bits"), bits);
        assert_eq!(r.f64s(1, "f64").expect("f64"), vec![std::f64::consts::PI]);
        assert_eq!(r.bytes("b").expect("bytes"), b"abc");
        r.finish().expect("all read");
    }

    #[test]
    fn another_build_or_a_truncated_file_is_an_error_naming_the_field() {
        let mut w = Writer::new(&header());
        w.rgbs(&[[1.0; 3]; 4]);
        let p = Path::new("residual-0-of-2.bin");
        let mut other = expected();
        other.key ^= 1;
        let e = Reader::open(p, &w.buf, &other).unwrap_err().to_string();
        assert!(
            e.contains("residual-0-of-2.bin") && e.contains("key"),
            "{e}"
        );
        let mut kind = expected();
        kind.kind = Kind::Unwrap;
        let e = Reader::open(p, &w.buf, &kind).unwrap_err().to_string();
        assert!(e.contains("kind"), "{e}");
        // Every truncation fails cleanly: in the header or where the payload runs out.
        for n in 0..w.buf.len() {
            let cut = &w.buf[..n];
            let r = Reader::open(p, cut, &expected()).and_then(|mut r| r.rgbs(4, "residual"));
            assert!(r.is_err(), "truncated to {n} bytes was accepted");
        }
        // A length field that claims more than is there does not allocate it.
        let mut huge = Writer::new(&header());
        huge.u64(u64::MAX);
        let mut r = Reader::open(p, &huge.buf, &expected()).expect("header");
        let e = r.bytes("param_bytes").unwrap_err().to_string();
        assert!(e.contains("param_bytes"), "{e}");
        // Trailing bytes are an error too.
        let mut long = w.buf.clone();
        long.push(0);
        let mut r = Reader::open(p, &long, &expected()).expect("header");
        r.rgbs(4, "residual").expect("values");
        assert!(r.finish().is_err());
    }

    #[test]
    fn the_key_depends_on_every_part_and_on_where_they_split() {
        let a = fnv1a64(&[b"ab", b"c"]);
        assert_ne!(a, fnv1a64(&[b"a", b"bc"]));
        assert_ne!(a, fnv1a64(&[b"ab", b"d"]));
        assert_eq!(a, fnv1a64(&[b"ab", b"c"]));
    }
}
