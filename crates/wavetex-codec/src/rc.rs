//! Adaptive binary range coder (LZMA-style carry propagation) and binarisations on top of it.
//!
//! Why hand-written rather than `constriction`: the coefficient coder needs hundreds of adaptive
//! *binary* contexts updated after every bit (CABAC/EBCOT style); a binary coder with shift-based
//! probability updates is ~150 lines, has no per-symbol model construction cost, and its exact
//! behaviour on garbage input (zeros past the end, counted overrun) is under our control.
//!
//! Probabilities are 15-bit estimates of P(bit = 0) mixed from two adaptive states with different
//! speeds (shift 4 and shift 7), as in VVC. The encoder keeps a 33-bit `low` with a cache byte and
//! a pending-0xFF counter to propagate carries (the LZMA scheme); the first, always-zero byte is
//! dropped, so the decoder starts from 4 bytes. The decoder returns zeros past the end of its input
//! and counts the bytes it invented ([`Decoder::overrun`]); callers check it.

const PROB_BITS: u32 = 15;
const PROB_ONE: u32 = 1 << PROB_BITS;
const TOP: u32 = 1 << 24;
const FAST: u32 = 4;
const SLOW: u32 = 7;

/// One adaptive binary context: two probability estimates of a zero bit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Context {
    fast: u16,
    slow: u16,
    /// Lower bound of P(0) and P(1) in 1/32768 units (0 = none beyond the update rule).
    floor: u16,
}

impl Default for Context {
    fn default() -> Self {
        Self::new()
    }
}

impl Context {
    /// A context starting at P(0) = 1/2.
    pub const fn new() -> Self {
        Context {
            fast: (PROB_ONE / 2) as u16,
            slow: (PROB_ONE / 2) as u16,
            floor: 0,
        }
    }

    /// A context whose estimate is clamped to `[floor, 32768 - floor]` (in 1/32768 units), so every
    /// bit coded with it costs at least `-log2(1 - floor / 32768)` bits. Used where a lower bound on
    /// the cost per symbol is needed to bound the decoder's output by its input length.
    pub const fn with_floor(floor: u16) -> Self {
        let mut c = Self::new();
        c.floor = floor;
        c
    }

    #[inline]
    fn p0(&self) -> u32 {
        let p = (self.fast as u32 + self.slow as u32) >> 1;
        let f = self.floor as u32;
        p.clamp(f.max(1), PROB_ONE - f.max(1))
    }

    #[inline]
    fn update(&mut self, bit: bool) {
        if bit {
            self.fast -= self.fast >> FAST;
            self.slow -= self.slow >> SLOW;
        } else {
            self.fast += ((PROB_ONE - self.fast as u32) >> FAST) as u16;
            self.slow += ((PROB_ONE - self.slow as u32) >> SLOW) as u16;
        }
    }

    /// Estimated cost in bits of coding `bit` with this context now (for rate estimates).
    pub fn cost(&self, bit: bool) -> f64 {
        let p0 = self.p0() as f64 / PROB_ONE as f64;
        let p = if bit { 1.0 - p0 } else { p0 };
        -p.log2()
    }
}

/// Range encoder writing into a byte vector.
#[derive(Debug)]
pub struct Encoder {
    low: u64,
    range: u32,
    cache: u8,
    cache_size: u64,
    out: Vec<u8>,
    first: bool,
}

impl Default for Encoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Encoder {
    /// An empty encoder.
    pub fn new() -> Self {
        Encoder {
            low: 0,
            range: u32::MAX,
            cache: 0,
            cache_size: 1,
            out: Vec::new(),
            first: true,
        }
    }

    fn push(&mut self, b: u8) {
        // The LZMA scheme always emits a leading zero byte; drop it.
        if self.first {
            self.first = false;
        } else {
            self.out.push(b);
        }
    }

    fn shift_low(&mut self) {
        if (self.low as u32) < 0xFF00_0000 || (self.low >> 32) != 0 {
            let carry = (self.low >> 32) as u8;
            let mut temp = self.cache;
            loop {
                self.push(temp.wrapping_add(carry));
                temp = 0xFF;
                self.cache_size -= 1;
                if self.cache_size == 0 {
                    break;
                }
            }
            self.cache = ((self.low >> 24) & 0xFF) as u8;
        }
        self.cache_size += 1;
        self.low = (self.low & 0x00FF_FFFF) << 8;
    }

    #[inline]
    fn normalize(&mut self) {
        while self.range < TOP {
            self.range <<= 8;
            self.shift_low();
        }
    }

    /// Codes one bit with an adaptive context and updates it.
    #[inline]
    pub fn bit(&mut self, ctx: &mut Context, bit: bool) {
        let bound = (self.range >> PROB_BITS) * ctx.p0();
        if bit {
            self.low += bound as u64;
            self.range -= bound;
        } else {
            self.range = bound;
        }
        ctx.update(bit);
        self.normalize();
    }

    /// Codes one equiprobable bit (bypass).
    #[inline]
    pub fn bypass(&mut self, bit: bool) {
        self.range >>= 1;
        if bit {
            self.low += self.range as u64;
        }
        self.normalize();
    }

    /// Codes the low `n` bits of `v` (most significant first) as bypass bits; `n <= 32`.
    pub fn bypass_bits(&mut self, v: u32, n: u32) {
        for i in (0..n).rev() {
            self.bypass((v >> i) & 1 == 1);
        }
    }

    /// Bytes written so far (excluding what is still buffered).
    pub fn len(&self) -> usize {
        self.out.len()
    }

    /// True when nothing has been written yet.
    pub fn is_empty(&self) -> bool {
        self.out.is_empty()
    }

    /// Flushes and returns the coded bytes. The decoder reads exactly these bytes.
    pub fn finish(mut self) -> Vec<u8> {
        for _ in 0..5 {
            self.shift_low();
        }
        self.out
    }
}

/// Range decoder over a byte slice. Never panics; past the end it reads zeros and counts them.
#[derive(Debug)]
pub struct Decoder<'a> {
    data: &'a [u8],
    pos: usize,
    overrun: usize,
    range: u32,
    code: u32,
}

impl<'a> Decoder<'a> {
    /// Starts decoding `data` (as produced by [`Encoder::finish`]).
    pub fn new(data: &'a [u8]) -> Self {
        let mut d = Decoder {
            data,
            pos: 0,
            overrun: 0,
            range: u32::MAX,
            code: 0,
        };
        for _ in 0..4 {
            d.code = (d.code << 8) | d.next_byte() as u32;
        }
        d
    }

    #[inline]
    fn next_byte(&mut self) -> u8 {
        match self.data.get(self.pos) {
            Some(&b) => {
                self.pos += 1;
                b
            }
            None => {
                self.overrun += 1;
                0
            }
        }
    }

    #[inline]
    fn normalize(&mut self) {
        while self.range < TOP {
            self.range <<= 8;
            self.code = (self.code << 8) | self.next_byte() as u32;
        }
    }

    /// Decodes one bit with an adaptive context and updates it.
    #[inline]
    pub fn bit(&mut self, ctx: &mut Context) -> bool {
        let bound = (self.range >> PROB_BITS) * ctx.p0();
        let bit = if self.code < bound {
            self.range = bound;
            false
        } else {
            self.code -= bound;
            self.range -= bound;
            true
        };
        ctx.update(bit);
        self.normalize();
        bit
    }

    /// Decodes one bypass bit.
    #[inline]
    pub fn bypass(&mut self) -> bool {
        self.range >>= 1;
        let bit = if self.code >= self.range {
            self.code -= self.range;
            true
        } else {
            false
        };
        self.normalize();
        bit
    }

    /// Decodes `n <= 32` bypass bits, most significant first.
    pub fn bypass_bits(&mut self, n: u32) -> u32 {
        let mut v = 0u32;
        for _ in 0..n {
            v = (v << 1) | self.bypass() as u32;
        }
        v
    }

    /// Bytes the decoder had to invent past the end of its input (0 for a well-formed stream).
    pub fn overrun(&self) -> usize {
        self.overrun
    }

    /// Bytes of input consumed so far.
    pub fn consumed(&self) -> usize {
        self.pos
    }

    /// True when the whole input was consumed and nothing was invented: the state a decoder of a
    /// well-formed stream ends in.
    pub fn exact_end(&self) -> bool {
        self.overrun == 0 && self.pos == self.data.len()
    }
}

/// Maximum prefix length of the adaptive Exp-Golomb code (values up to `2^32 - 2`).
pub const EG_MAX_PREFIX: usize = 32;

/// Contexts of an adaptive Exp-Golomb code: one per unary prefix position; suffix bits bypass.
#[derive(Clone, Debug)]
pub struct ExpGolomb {
    prefix: [Context; EG_MAX_PREFIX],
}

impl Default for ExpGolomb {
    fn default() -> Self {
        ExpGolomb {
            prefix: [Context::new(); EG_MAX_PREFIX],
        }
    }
}

impl ExpGolomb {
    /// Codes `v` (`v <= u32::MAX - 1`): the bit length `k` of `v + 1` as a context-coded unary
    /// prefix (`k - 1` ones then a zero), then the `k - 1` bits of `v + 1` below its top bit, bypass.
    pub fn encode(&mut self, enc: &mut Encoder, v: u32) {
        let x = v.saturating_add(1) as u64;
        let k = 64 - x.leading_zeros() as usize; // 1..=32
        for i in 0..k - 1 {
            enc.bit(&mut self.prefix[i], true);
        }
        if k - 1 < EG_MAX_PREFIX {
            enc.bit(&mut self.prefix[k - 1], false);
        }
        enc.bypass_bits((x as u32) & ((1u64 << (k - 1)) - 1) as u32, (k - 1) as u32);
    }

    /// Decodes a value; `None` when the prefix exceeds [`EG_MAX_PREFIX`] (garbage).
    pub fn decode(&mut self, dec: &mut Decoder) -> Option<u32> {
        let mut k = 1usize;
        while k <= EG_MAX_PREFIX && dec.bit(&mut self.prefix[k - 1]) {
            k += 1;
        }
        if k > EG_MAX_PREFIX {
            return None;
        }
        let suffix = dec.bypass_bits((k - 1) as u32) as u64;
        let x = (1u64 << (k - 1)) | suffix;
        u32::try_from(x - 1).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn round_trip_mixed_bits() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let bits: Vec<(usize, bool)> = (0..20_000)
            .map(|i| (i % 3, rng.random_bool(if i % 3 == 0 { 0.05 } else { 0.6 })))
            .collect();
        let values: Vec<u32> = (0..2000).map(|_| rng.random_range(0..5000u32)).collect();
        let mut enc = Encoder::new();
        let mut ctx = [Context::new(); 3];
        let mut eg = ExpGolomb::default();
        for &(c, b) in &bits {
            enc.bit(&mut ctx[c], b);
            enc.bypass(b);
        }
        for &v in &values {
            eg.encode(&mut enc, v);
        }
        eg.encode(&mut enc, u32::MAX - 1);
        let data = enc.finish();
        let mut dec = Decoder::new(&data);
        let mut ctx = [Context::new(); 3];
        let mut eg = ExpGolomb::default();
        for &(c, b) in &bits {
            assert_eq!(dec.bit(&mut ctx[c]), b);
            assert_eq!(dec.bypass(), b);
        }
        for &v in &values {
            assert_eq!(eg.decode(&mut dec), Some(v));
        }
        assert_eq!(eg.decode(&mut dec), Some(u32::MAX - 1));
        assert!(dec.exact_end(), "pos {} of {}", dec.consumed(), data.len());
    }

    #[test]
    fn skewed_bits_compress_near_entropy() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let n = 100_000;
        let p1 = 0.02f64;
        let mut enc = Encoder::new();
        let mut ctx = Context::new();
        for _ in 0..n {
            enc.bit(&mut ctx, rng.random_bool(p1));
        }
        let bytes = enc.finish().len() as f64;
        let h = -(p1 * p1.log2() + (1.0 - p1) * (1.0 - p1).log2());
        let ideal = n as f64 * h / 8.0;
        assert!(bytes < ideal * 1.10 + 16.0, "{bytes} vs ideal {ideal}");
    }

    #[test]
    fn floor_bounds_cost() {
        let mut ctx = Context::with_floor(700);
        let mut enc = Encoder::new();
        for _ in 0..10_000 {
            enc.bit(&mut ctx, false);
        }
        assert!(ctx.cost(false) >= -(1.0 - 700.0 / 32768.0f64).log2() - 1e-12);
        // 10,000 bits at >= 0.0311 bits each: at least 38 bytes.
        assert!(enc.finish().len() >= 38);
    }

    #[test]
    fn garbage_never_panics_and_terminates() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for len in 0..64 {
            let data: Vec<u8> = (0..len).map(|_| rng.random()).collect();
            let mut dec = Decoder::new(&data);
            let mut eg = ExpGolomb::default();
            for _ in 0..100 {
                let _ = eg.decode(&mut dec);
            }
            assert!(dec.consumed() <= data.len());
        }
    }
}
