//! Context-adaptive coder for many equal-shaped blocks of quantised wavelet coefficients.
//!
//! A *block* is one patch's transform (e.g. 36 x 8 x 8 views x s x s, or a 2-D parameter map),
//! stored row-major (last axis fastest). A per-position *band map* (e.g. from the wavelet plan)
//! groups positions into subbands. Per block, in this order:
//!
//! 1. **block flag** (any coded coefficient nonzero), context = previous block's flag; its
//!    probability is floored so a zero block costs at least 1/32 bit, which bounds how many blocks a
//!    given number of input bytes can describe;
//! 2. per band in increasing id, **band flag**, context = (band, same band nonzero in previous block);
//! 3. in a nonzero band, per position in raster order: **significance**, context = (band, number of
//!    already-nonzero axis neighbours (+-1 along each axis, capped at 3), parent nonzero) where the
//!    parent is the position at half the coordinates when that lies in another band (the Mallat
//!    parent); then for a nonzero coefficient a **sign** (bypass), a **greater-than-one** flag
//!    (context = band x number of axis neighbours and parent with |q| > 1, capped at 3) and, if
//!    set, `|q| - 2` as up to 12 context-coded unary bins (contexts per band and bin) followed by
//!    an adaptive Exp-Golomb escape per band.
//!
//! Positions flagged in an optional *known-zero mask* (e.g. transform positions the decoder knows
//! to be empty) are skipped entirely: they cost no bits and decode as 0. The stream is the raw range
//! coder output with no header: the caller knows the block shape, band map and block count.

use crate::error::{CodecError, Result};
use crate::quant::MAX_INDEX;
use crate::rc::{Context, Decoder, Encoder, ExpGolomb};

/// Largest block (positions per block) the coder accepts.
pub const MAX_BLOCK_LEN: usize = 1 << 24;
/// Blocks per input byte the decoder accepts without a mask: each zero block costs >= 1/32 bit, so
/// 256 per byte is the most a well-formed stream can describe (plus a small constant).
pub const BLOCKS_PER_BYTE: usize = 256;
/// Probability floor of the block flag (in 1/32768): -log2(1 - 703/32768) >= 1/32 bit.
const BLOCK_FLAG_FLOOR: u16 = 703;
const NO_PARENT: u32 = u32::MAX;
/// Context-coded unary bins of `|q| - 2` before the Exp-Golomb escape.
const UNARY: usize = 12;

impl Model {
    /// Codes `v = |q| - 2 >= 0`: up to [`UNARY`] context-coded unary bins, then Exp-Golomb.
    fn encode_mag(&mut self, enc: &mut Encoder, b: usize, v: u32) {
        let ctx = &mut self.unary[b * UNARY..(b + 1) * UNARY];
        for (i, c) in ctx.iter_mut().enumerate() {
            let more = v > i as u32;
            enc.bit(c, more);
            if !more {
                return;
            }
        }
        self.mag[b].encode(enc, v - UNARY as u32);
    }

    fn decode_mag(&mut self, dec: &mut Decoder, b: usize) -> Option<u32> {
        let ctx = &mut self.unary[b * UNARY..(b + 1) * UNARY];
        for (i, c) in ctx.iter_mut().enumerate() {
            if !dec.bit(c) {
                return Some(i as u32);
            }
        }
        self.mag[b]
            .decode(dec)
            .and_then(|v| v.checked_add(UNARY as u32))
    }
}

/// Decoder limits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CoeffParams {
    /// Maximum total number of coefficients (`n_blocks * block_len`) a decode may produce.
    pub max_coeffs: usize,
    /// Code per-block and per-band "all zero" flags (default). `false` codes every position's
    /// significance (kept for measuring what the flags save; both sides must agree).
    pub zero_flags: bool,
}

impl Default for CoeffParams {
    fn default() -> Self {
        CoeffParams {
            max_coeffs: 1 << 28,
            zero_flags: true,
        }
    }
}

/// The coefficient coder for one block shape and band map. Cheap to share across threads.
#[derive(Clone, Debug)]
pub struct CoeffCoder {
    shape: Vec<usize>,
    block_len: usize,
    n_bands: usize,
    band_map: Vec<u8>,
    /// Positions of each band in raster order.
    band_positions: Vec<Vec<u32>>,
    /// Axis neighbours per position, `nbr_start[p]..nbr_start[p+1]` into `nbrs`.
    nbr_start: Vec<u32>,
    nbrs: Vec<u32>,
    parent: Vec<u32>,
    params: CoeffParams,
}

/// Adaptive state shared by encoder and decoder (identical evolution on both sides).
struct Model {
    block: [Context; 2],
    band: Vec<[Context; 2]>,
    sig: Vec<Context>,
    gt1: Vec<Context>,
    unary: Vec<Context>,
    mag: Vec<ExpGolomb>,
    prev_band_nz: Vec<bool>,
    prev_block_nz: bool,
}

impl Model {
    fn new(n_bands: usize) -> Self {
        Model {
            block: [Context::with_floor(BLOCK_FLAG_FLOOR); 2],
            band: vec![[Context::new(); 2]; n_bands],
            sig: vec![Context::new(); n_bands * 8],
            gt1: vec![Context::new(); n_bands * 4],
            unary: vec![Context::new(); n_bands * UNARY],
            mag: vec![ExpGolomb::default(); n_bands],
            prev_band_nz: vec![false; n_bands],
            prev_block_nz: false,
        }
    }
}

impl CoeffCoder {
    /// A coder for blocks of `block_shape` (row-major) whose positions belong to the bands in
    /// `band_map` (one id per position; ids need not be contiguous).
    pub fn new(block_shape: &[usize], band_map: &[u8]) -> Result<Self> {
        Self::with_params(block_shape, band_map, CoeffParams::default())
    }

    /// As [`CoeffCoder::new`] with explicit decoder limits.
    pub fn with_params(
        block_shape: &[usize],
        band_map: &[u8],
        params: CoeffParams,
    ) -> Result<Self> {
        if block_shape.is_empty() || block_shape.contains(&0) {
            return Err(CodecError::invalid(format!(
                "block shape {block_shape:?} has no positions"
            )));
        }
        let mut block_len = 1usize;
        for &d in block_shape {
            block_len = block_len
                .checked_mul(d)
                .filter(|&n| n <= MAX_BLOCK_LEN)
                .ok_or_else(|| {
                    CodecError::limits(format!(
                        "block shape {block_shape:?} exceeds {MAX_BLOCK_LEN} positions"
                    ))
                })?;
        }
        if band_map.len() != block_len {
            return Err(CodecError::invalid(format!(
                "band map has {} entries, block shape {block_shape:?} has {block_len} positions",
                band_map.len()
            )));
        }
        let n_bands = band_map.iter().map(|&b| b as usize + 1).max().unwrap_or(1);
        let mut band_positions = vec![Vec::new(); n_bands];
        for (p, &b) in band_map.iter().enumerate() {
            band_positions[b as usize].push(p as u32);
        }
        // Strides, neighbours and parents.
        let nd = block_shape.len();
        let mut strides = vec![1usize; nd];
        for a in (0..nd.saturating_sub(1)).rev() {
            strides[a] = strides[a + 1] * block_shape[a + 1];
        }
        let mut nbr_start = Vec::with_capacity(block_len + 1);
        let mut nbrs = Vec::with_capacity(block_len * 2 * nd);
        let mut parent = Vec::with_capacity(block_len);
        let mut coord = vec![0usize; nd];
        for p in 0..block_len {
            let mut rem = p;
            for a in 0..nd {
                coord[a] = rem / strides[a];
                rem %= strides[a];
            }
            nbr_start.push(nbrs.len() as u32);
            for a in 0..nd {
                if coord[a] > 0 {
                    nbrs.push((p - strides[a]) as u32);
                }
                if coord[a] + 1 < block_shape[a] {
                    nbrs.push((p + strides[a]) as u32);
                }
            }
            let par: usize = (0..nd).map(|a| (coord[a] / 2) * strides[a]).sum();
            parent.push(if par != p && band_map[par] != band_map[p] {
                par as u32
            } else {
                NO_PARENT
            });
        }
        nbr_start.push(nbrs.len() as u32);
        Ok(CoeffCoder {
            shape: block_shape.to_vec(),
            block_len,
            n_bands,
            band_map: band_map.to_vec(),
            band_positions,
            nbr_start,
            nbrs,
            parent,
            params,
        })
    }

    /// Positions per block.
    pub fn block_len(&self) -> usize {
        self.block_len
    }

    /// The block shape.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Number of band ids (`max id + 1`).
    pub fn n_bands(&self) -> usize {
        self.n_bands
    }

    /// The band id of each position.
    pub fn band_map(&self) -> &[u8] {
        &self.band_map
    }

    /// Number of axis neighbours (and parent) with magnitude > 1, capped at 3.
    #[inline]
    fn big_of(&self, blk: &[i32], p: usize) -> usize {
        let s = self.nbr_start[p] as usize;
        let e = self.nbr_start[p + 1] as usize;
        let par = self.parent[p];
        let pb = (par != NO_PARENT && blk[par as usize].unsigned_abs() > 1) as usize;
        (self.nbrs[s..e]
            .iter()
            .filter(|&&q| blk[q as usize].unsigned_abs() > 1)
            .count()
            + pb)
            .min(3)
    }

    #[inline]
    fn context_of(&self, blk: &[i32], p: usize) -> (usize, usize) {
        let s = self.nbr_start[p] as usize;
        let e = self.nbr_start[p + 1] as usize;
        let n = self.nbrs[s..e]
            .iter()
            .filter(|&&q| blk[q as usize] != 0)
            .count()
            .min(3);
        let par = self.parent[p];
        let ps = (par != NO_PARENT && blk[par as usize] != 0) as usize;
        (n, ps)
    }

    fn check_mask(&self, mask: Option<&[bool]>, n_blocks: usize) -> Result<()> {
        if let Some(m) = mask {
            if m.len() != n_blocks * self.block_len {
                return Err(CodecError::invalid(format!(
                    "known-zero mask has {} entries, expected {} blocks x {}",
                    m.len(),
                    n_blocks,
                    self.block_len
                )));
            }
        }
        Ok(())
    }

    /// Encodes `blocks` (`n_blocks * block_len` values, block after block).
    pub fn encode(&self, blocks: &[i32]) -> Result<Vec<u8>> {
        self.encode_masked(blocks, None)
    }

    /// Encodes with an optional known-zero mask (same length as `blocks`); masked positions must be 0.
    pub fn encode_masked(&self, blocks: &[i32], mask: Option<&[bool]>) -> Result<Vec<u8>> {
        if !blocks.len().is_multiple_of(self.block_len) {
            return Err(CodecError::invalid(format!(
                "{} coefficients is not a multiple of the block length {}",
                blocks.len(),
                self.block_len
            )));
        }
        let n_blocks = blocks.len() / self.block_len;
        self.check_mask(mask, n_blocks)?;
        if let Some(i) = blocks
            .iter()
            .position(|&q| q.unsigned_abs() > MAX_INDEX as u32)
        {
            return Err(CodecError::invalid(format!(
                "coefficient {i} = {} exceeds +-{MAX_INDEX}",
                blocks[i]
            )));
        }
        if let Some(m) = mask {
            if let Some(i) = (0..blocks.len()).find(|&i| m[i] && blocks[i] != 0) {
                return Err(CodecError::invalid(format!(
                    "coefficient {i} is masked known-zero but is {}",
                    blocks[i]
                )));
            }
        }
        let mut enc = Encoder::new();
        let mut md = Model::new(self.n_bands);
        let mut band_nz = vec![false; self.n_bands];
        let mut state = vec![0i32; self.block_len];
        for (bi, blk) in blocks.chunks_exact(self.block_len).enumerate() {
            let bm = mask.map(|m| &m[bi * self.block_len..(bi + 1) * self.block_len]);
            let coded = |p: u32| bm.is_none_or(|m| !m[p as usize]);
            if bm.is_some_and(|m| m.iter().all(|&x| x)) {
                continue;
            }
            let zf = self.params.zero_flags;
            let nz = !zf || blk.iter().any(|&q| q != 0);
            if zf {
                enc.bit(&mut md.block[md.prev_block_nz as usize], nz);
            }
            md.prev_block_nz = nz;
            if !nz {
                md.prev_band_nz.iter_mut().for_each(|b| *b = false);
                continue;
            }
            for (b, pos) in self.band_positions.iter().enumerate() {
                if !pos.iter().any(|&p| coded(p)) {
                    band_nz[b] = false;
                    continue;
                }
                if !zf {
                    band_nz[b] = true;
                    continue;
                }
                let bnz = pos.iter().any(|&p| blk[p as usize] != 0);
                enc.bit(&mut md.band[b][md.prev_band_nz[b] as usize], bnz);
                band_nz[b] = bnz;
            }
            // Coefficient pass: reconstructed state = blk restricted to coded-so-far positions.
            state.fill(0);
            for (b, pos) in self.band_positions.iter().enumerate() {
                if !band_nz[b] {
                    continue;
                }
                for &p in pos {
                    if !coded(p) {
                        continue;
                    }
                    let p = p as usize;
                    let (n, ps) = self.context_of(&state, p);
                    let q = blk[p];
                    enc.bit(&mut md.sig[b * 8 + n * 2 + ps], q != 0);
                    if q != 0 {
                        enc.bypass(q < 0);
                        let m = q.unsigned_abs();
                        enc.bit(&mut md.gt1[b * 4 + self.big_of(&state, p)], m > 1);
                        if m > 1 {
                            md.encode_mag(&mut enc, b, m - 2);
                        }
                        state[p] = q;
                    }
                }
            }
            md.prev_band_nz.copy_from_slice(&band_nz);
        }
        Ok(enc.finish())
    }

    /// Decodes `n_blocks` blocks.
    pub fn decode(&self, data: &[u8], n_blocks: usize) -> Result<Vec<i32>> {
        self.decode_masked(data, n_blocks, None)
    }

    /// Decodes `n_blocks` blocks with the known-zero mask the encoder used.
    ///
    /// Refuses block counts the input cannot justify (see [`BLOCKS_PER_BYTE`]) and totals above
    /// [`CoeffParams::max_coeffs`]; fails when the stream ends early, has trailing bytes or decodes
    /// out-of-range values. Never panics.
    pub fn decode_masked(
        &self,
        data: &[u8],
        n_blocks: usize,
        mask: Option<&[bool]>,
    ) -> Result<Vec<i32>> {
        let total = n_blocks
            .checked_mul(self.block_len)
            .filter(|&t| t <= self.params.max_coeffs)
            .ok_or_else(|| {
                CodecError::limits(format!(
                    "{n_blocks} blocks x {} positions exceeds the cap of {} coefficients",
                    self.block_len, self.params.max_coeffs
                ))
            })?;
        self.check_mask(mask, n_blocks)?;
        // Without flags every position costs a significance decision, >= 0.0031 bits at the
        // adaptive estimate's extreme (P = 71/32768), so at most 2,600 positions per byte.
        let unjustified = if self.params.zero_flags {
            n_blocks > BLOCKS_PER_BYTE * (data.len() + 8)
        } else {
            total > 2600 * (data.len() + 8)
        };
        if mask.is_none() && unjustified {
            return Err(CodecError::limits(format!(
                "{n_blocks} blocks cannot be described by {} bytes of coefficient stream",
                data.len()
            )));
        }
        let mut dec = Decoder::new(data);
        let mut md = Model::new(self.n_bands);
        let mut band_nz = vec![false; self.n_bands];
        let mut out: Vec<i32> = Vec::new();
        for bi in 0..n_blocks {
            let bm = mask.map(|m| &m[bi * self.block_len..(bi + 1) * self.block_len]);
            let coded = |p: u32| bm.is_none_or(|m| !m[p as usize]);
            let start = out.len();
            out.resize(start + self.block_len, 0);
            if bm.is_some_and(|m| m.iter().all(|&x| x)) {
                continue;
            }
            let zf = self.params.zero_flags;
            let nz = !zf || dec.bit(&mut md.block[md.prev_block_nz as usize]);
            md.prev_block_nz = nz;
            if !nz {
                md.prev_band_nz.iter_mut().for_each(|b| *b = false);
            } else {
                for (b, pos) in self.band_positions.iter().enumerate() {
                    if !pos.iter().any(|&p| coded(p)) {
                        band_nz[b] = false;
                        continue;
                    }
                    band_nz[b] = !zf || dec.bit(&mut md.band[b][md.prev_band_nz[b] as usize]);
                }
                let blk = &mut out[start..];
                for (b, pos) in self.band_positions.iter().enumerate() {
                    if !band_nz[b] {
                        continue;
                    }
                    for &p in pos {
                        if !coded(p) {
                            continue;
                        }
                        let p = p as usize;
                        let (n, ps) = self.context_of(blk, p);
                        if dec.bit(&mut md.sig[b * 8 + n * 2 + ps]) {
                            let neg = dec.bypass();
                            let mut m = 1u32;
                            let g = self.big_of(blk, p);
                            if dec.bit(&mut md.gt1[b * 4 + g]) {
                                m = md
                                    .decode_mag(&mut dec, b)
                                    .and_then(|v| v.checked_add(2))
                                    .filter(|&v| v <= MAX_INDEX as u32)
                                    .ok_or_else(|| {
                                        CodecError::corrupt(format!(
                                            "coefficient magnitude in block {bi}"
                                        ))
                                    })?;
                            }
                            blk[p] = if neg { -(m as i32) } else { m as i32 };
                        }
                    }
                }
                md.prev_band_nz.copy_from_slice(&band_nz);
            }
            if dec.overrun() > 0 {
                return Err(CodecError::truncated(
                    format!("coefficient stream in block {bi} of {n_blocks}"),
                    (data.len() + dec.overrun()) as u64,
                    data.len() as u64,
                ));
            }
        }
        if !dec.exact_end() {
            return Err(CodecError::corrupt(format!(
                "coefficient stream: {} trailing bytes after {n_blocks} blocks",
                data.len().saturating_sub(dec.consumed())
            )));
        }
        debug_assert_eq!(out.len(), total);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_shapes() {
        assert!(CoeffCoder::new(&[], &[]).is_err());
        assert!(CoeffCoder::new(&[2, 0], &[]).is_err());
        assert!(CoeffCoder::new(&[2, 2], &[0; 3]).is_err());
        assert!(CoeffCoder::new(&[1 << 13, 1 << 13], &[0; 4]).is_err());
    }

    #[test]
    fn parents_follow_mallat_layout() {
        // 4x4 with two levels: band 0 = [0,1)^2, bands 1..3 level 2, bands 4..6 level 1.
        let mut map = vec![0u8; 16];
        for i in 0..4 {
            for j in 0..4 {
                let lvl1 = i >= 2 || j >= 2;
                map[i * 4 + j] = if lvl1 {
                    4 + (i >= 2) as u8 + 2 * (j >= 2) as u8 - 1
                } else if i == 0 && j == 0 {
                    0
                } else {
                    (i >= 1) as u8 + 2 * (j >= 1) as u8
                };
            }
        }
        let c = CoeffCoder::new(&[4, 4], &map).unwrap();
        assert_eq!(c.parent[3 * 4 + 3], 4 + 1); // (3,3) -> (1,1)
        assert_eq!(c.parent[0], NO_PARENT);
        assert_eq!(c.parent[1], 0); // (0,1) band 2 -> (0,0) band 0
    }
}
