//! Lossy coding of multi-channel `f32` block images (parameter maps such as `K_d`, `K_s`, `sigma`
//! per patch): per block and channel a 2-D (or N-D) periodization DWT with the wavelet engine's
//! [`Plan`], uniform quantisation with a per-channel step, and [`CoeffCoder`] per channel.
//!
//! Value layout: `[block][channel][position]`, i.e. `n_blocks * channels * block_len` values.
//! Stream layout: `channels: u8`, then per channel `step: f32 LE` and `length: u32 LE`, then the
//! channels' coefficient streams in order. The wavelet, block shape and levels are not stored: the
//! caller records them (in `META`) and passes the same [`ImageParams`] to decode.

use crate::coeff::CoeffCoder;
use crate::error::{CodecError, Result};
use crate::quant::Quantizer;
use rayon::prelude::*;
use wavetex_wavelet::{Plan, Wavelet};

/// Shape and transform of a block image.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ImageParams {
    /// PyWavelets name of the wavelet (e.g. `"db2"`).
    pub wavelet: String,
    /// Block shape, row-major (e.g. `[8, 8]`).
    pub block_shape: Vec<usize>,
    /// Periodization levels per axis (each `block_shape[d]` divisible by `2^levels[d]`).
    pub levels: Vec<usize>,
    /// Channels per block (1..=255).
    pub channels: usize,
}

impl Default for ImageParams {
    fn default() -> Self {
        ImageParams {
            wavelet: "db1".into(),
            block_shape: vec![8, 8],
            levels: vec![3, 3],
            channels: 1,
        }
    }
}

/// A prepared encoder/decoder for one [`ImageParams`].
#[derive(Clone, Debug)]
pub struct ImageCodec {
    params: ImageParams,
    plan: Plan<f32>,
    coder: CoeffCoder,
}

impl ImageCodec {
    /// Plans the transform and the coefficient coder.
    pub fn new(params: &ImageParams) -> Result<Self> {
        if params.channels == 0 || params.channels > 255 {
            return Err(CodecError::invalid(format!(
                "channels = {} (must be 1..=255)",
                params.channels
            )));
        }
        let w = Wavelet::from_name(&params.wavelet)
            .map_err(|e| CodecError::invalid(format!("wavelet {:?}: {e}", params.wavelet)))?;
        let plan = Plan::<f32>::new(&w, &params.block_shape, &params.levels)
            .map_err(|e| CodecError::invalid(format!("transform plan: {e}")))?;
        let band_map = plan
            .band_map()
            .map_err(|e| CodecError::invalid(format!("band map: {e}")))?;
        let coder = CoeffCoder::new(&params.block_shape, &band_map)?;
        Ok(ImageCodec {
            params: params.clone(),
            plan,
            coder,
        })
    }

    /// Positions per block and channel.
    pub fn block_len(&self) -> usize {
        self.coder.block_len()
    }

    /// Encodes `values` (`n_blocks * channels * block_len`) with one quantiser step per channel.
    pub fn encode(&self, values: &[f32], steps: &[f32]) -> Result<Vec<u8>> {
        let ch = self.params.channels;
        let bl = self.block_len();
        if steps.len() != ch {
            return Err(CodecError::invalid(format!(
                "{} steps for {ch} channels",
                steps.len()
            )));
        }
        if let Some(s) = steps.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
            return Err(CodecError::invalid(format!(
                "quantiser step {s} (must be finite and > 0)"
            )));
        }
        if !values.len().is_multiple_of(ch * bl) {
            return Err(CodecError::invalid(format!(
                "{} values is not a multiple of channels x block length = {}",
                values.len(),
                ch * bl
            )));
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(CodecError::invalid("non-finite value in block image"));
        }
        let n_blocks = values.len() / (ch * bl);
        let streams: Vec<Result<Vec<u8>>> = (0..ch)
            .into_par_iter()
            .map(|c| {
                let mut buf = Vec::with_capacity(n_blocks * bl);
                for b in 0..n_blocks {
                    let s = (b * ch + c) * bl;
                    buf.extend_from_slice(&values[s..s + bl]);
                }
                self.plan
                    .forward_batch(&mut buf)
                    .map_err(|e| CodecError::invalid(format!("transform: {e}")))?;
                let q = Quantizer::with_step(steps[c]).quantize_all(&buf);
                self.coder.encode(&q)
            })
            .collect();
        let mut out = vec![ch as u8];
        let mut bodies = Vec::with_capacity(ch);
        for (c, s) in streams.into_iter().enumerate() {
            let s = s?;
            out.extend_from_slice(&steps[c].to_le_bytes());
            out.extend_from_slice(&(s.len() as u32).to_le_bytes());
            bodies.push(s);
        }
        for b in bodies {
            out.extend_from_slice(&b);
        }
        Ok(out)
    }

    /// Decodes `n_blocks` blocks (returns `n_blocks * channels * block_len` values).
    pub fn decode(&self, data: &[u8], n_blocks: usize) -> Result<Vec<f32>> {
        let ch = self.params.channels;
        let bl = self.block_len();
        let head = 1 + 8 * ch;
        if data.len() < head {
            return Err(CodecError::truncated(
                "block image header",
                head as u64,
                data.len() as u64,
            ));
        }
        if data[0] as usize != ch {
            return Err(CodecError::corrupt(format!(
                "block image has {} channels, expected {ch}",
                data[0]
            )));
        }
        let mut parts = Vec::with_capacity(ch);
        let mut off = head;
        let mut header = crate::bytes::ByteReader::new(&data[1..head], "block image header");
        for c in 0..ch {
            let step = header.f32("step")?;
            let len = header.u32("length")? as usize;
            if !(step.is_finite() && step > 0.0) {
                return Err(CodecError::corrupt(format!(
                    "block image channel {c} step {step}"
                )));
            }
            let end = off
                .checked_add(len)
                .filter(|&e| e <= data.len())
                .ok_or_else(|| {
                    CodecError::truncated(
                        format!("block image channel {c}"),
                        (off as u64).saturating_add(len as u64),
                        data.len() as u64,
                    )
                })?;
            parts.push((step, &data[off..end]));
            off = end;
        }
        if off != data.len() {
            return Err(CodecError::corrupt(format!(
                "block image: {} trailing bytes",
                data.len() - off
            )));
        }
        let planes: Vec<Result<Vec<f32>>> = parts
            .into_par_iter()
            .map(|(step, bytes)| {
                let q = self.coder.decode(bytes, n_blocks)?;
                let mut v = Quantizer::with_step(step).dequantize_all(&q);
                self.plan
                    .inverse_batch(&mut v)
                    .map_err(|e| CodecError::corrupt(format!("inverse transform: {e}")))?;
                Ok(v)
            })
            .collect();
        let planes: Vec<Vec<f32>> = planes.into_iter().collect::<Result<_>>()?;
        let mut out = vec![0f32; n_blocks * ch * bl];
        for (c, p) in planes.iter().enumerate() {
            for b in 0..n_blocks {
                let d = (b * ch + c) * bl;
                out[d..d + bl].copy_from_slice(&p[b * bl..(b + 1) * bl]);
            }
        }
        Ok(out)
    }
}

/// One-shot [`ImageCodec::encode`].
pub fn encode_blocks_f32(values: &[f32], params: &ImageParams, steps: &[f32]) -> Result<Vec<u8>> {
    ImageCodec::new(params)?.encode(values, steps)
}

/// One-shot [`ImageCodec::decode`].
pub fn decode_blocks_f32(data: &[u8], params: &ImageParams, n_blocks: usize) -> Result<Vec<f32>> {
    ImageCodec::new(params)?.decode(data, n_blocks)
}
