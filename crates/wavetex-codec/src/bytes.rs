//! The one little-endian byte reader and writer of the workspace: every `.wtex` section (the
//! container, the mesh stream, the parameter maps, the residual) is read through [`ByteReader`],
//! which checks bounds and reports a truncated structure as [`CodecError::Truncated`] instead of
//! panicking.

use crate::{CodecError, Result};

/// A bounds-checked little-endian reader over a byte slice.
#[derive(Debug, Clone)]
pub struct ByteReader<'a> {
    data: &'a [u8],
    pos: usize,
    what: &'a str,
}

impl<'a> ByteReader<'a> {
    /// A reader at the start of `data`; `what` names the structure in errors.
    pub fn new(data: &'a [u8], what: &'a str) -> Self {
        Self { data, pos: 0, what }
    }

    /// Bytes read so far.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    /// The next `n` bytes. `field` names what they hold (may be empty).
    pub fn take(&mut self, n: usize, field: &str) -> Result<&'a [u8]> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| {
                let what = if field.is_empty() {
                    self.what.to_string()
                } else {
                    format!("{} {field}", self.what)
                };
                CodecError::truncated(
                    what,
                    (self.pos as u64).saturating_add(n as u64),
                    self.data.len() as u64,
                )
            })?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, field: &str) -> Result<[u8; N]> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N, field)?);
        Ok(a)
    }

    /// One byte.
    pub fn u8(&mut self, field: &str) -> Result<u8> {
        Ok(self.take(1, field)?[0])
    }

    /// A little-endian `u16`.
    pub fn u16(&mut self, field: &str) -> Result<u16> {
        Ok(u16::from_le_bytes(self.array(field)?))
    }

    /// A little-endian `u32`.
    pub fn u32(&mut self, field: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.array(field)?))
    }

    /// A little-endian `u64`.
    pub fn u64(&mut self, field: &str) -> Result<u64> {
        Ok(u64::from_le_bytes(self.array(field)?))
    }

    /// A little-endian IEEE 754 `f32`.
    pub fn f32(&mut self, field: &str) -> Result<f32> {
        Ok(f32::from_bits(self.u32(field)?))
    }
}

/// Appends little-endian values to a byte vector (the writing side of [`ByteReader`]).
#[derive(Debug, Clone, Default)]
pub struct ByteWriter(pub Vec<u8>);

impl ByteWriter {
    /// One byte.
    pub fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    /// A little-endian `u16`.
    pub fn u16(&mut self, v: u16) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    /// A little-endian `u32`.
    pub fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    /// A little-endian `u64`.
    pub fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    /// A little-endian IEEE 754 `f32`.
    pub fn f32(&mut self, v: f32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    /// Raw bytes.
    pub fn bytes(&mut self, b: &[u8]) {
        self.0.extend_from_slice(b);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_reads_back_little_endian() {
        let mut w = ByteWriter::default();
        w.u8(7);
        w.u16(0x0102);
        w.u32(0x0304_0506);
        w.u64(u64::MAX - 1);
        w.f32(-1.5);
        assert_eq!(&w.0[1..3], &[0x02, 0x01]);
        let mut r = ByteReader::new(&w.0, "test");
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.u16("b").unwrap(), 0x0102);
        assert_eq!(r.u32("c").unwrap(), 0x0304_0506);
        assert_eq!(r.u64("d").unwrap(), u64::MAX - 1);
        assert_eq!(r.f32("e").unwrap(), -1.5);
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn a_short_read_is_truncated_naming_the_field() {
        let mut r = ByteReader::new(&[1, 2, 3], "block");
        r.u8("flag").unwrap();
        match r.u32("length") {
            Err(CodecError::Truncated {
                what,
                needed,
                available,
            }) => {
                assert_eq!((what.as_str(), needed, available), ("block length", 5, 3));
            }
            other => panic!("expected Truncated, got {other:?}"),
        }
        // A failed read consumes nothing.
        assert_eq!(r.position(), 1);
    }
}
