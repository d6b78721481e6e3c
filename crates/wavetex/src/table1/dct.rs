//! 3-D DCT per patch (the transform MPEG codes blocks with), with the wavelet's selection: each
//! patch's block (views x s x s) per component and opponent channel goes through an orthonormal
//! DCT-II along each axis (hand-written as a matrix product per axis: the axes are at most a few
//! dozen samples long), the largest `keep`% coefficients over the whole model are kept,
//! quantized with the selection threshold as step and entropy coded per size class with
//! [`CoeffCoder`] (bands: octaves of the view frequency x octaves of the spatial frequency).
//!
//! Stream: `u32 n_views`, `u8 components`, `f32 step`, the class table (`u32 count`, per class
//! `u32 size`, `u32 patches`), then per class `u32 length` + its coefficient stream.

use rayon::prelude::*;
use wavetex_codec::bytes::{ByteReader, ByteWriter};
use wavetex_codec::coeff::CoeffCoder;
use wavetex_codec::quant::Quantizer;
use wavetex_wavelet::{keep_count, select_largest_pooled};

use super::{
    expect_end, gather, read_classes, read_header, read_step, read_stream, scatter, write_classes,
    write_header, write_stream, DecodeInput, Encoded, Residual, Table1Params,
};
use crate::residual::{classes, TexelViews};
use crate::Error;

/// The orthonormal DCT-II matrix of length `n`: `m[k * n + i]`.
pub fn dct_matrix(n: usize) -> Vec<f64> {
    let mut m = vec![0.0; n * n];
    for k in 0..n {
        let a = if k == 0 {
            (1.0 / n as f64).sqrt()
        } else {
            (2.0 / n as f64).sqrt()
        };
        for i in 0..n {
            m[k * n + i] =
                a * (std::f64::consts::PI * (i as f64 + 0.5) * k as f64 / n as f64).cos();
        }
    }
    m
}

/// Applies `m` (or its transpose, the inverse) along `axis` of the row-major block of `shape`.
fn along_axis(block: &mut [f32], shape: [usize; 3], axis: usize, m: &[f64], inverse: bool) {
    let n = shape[axis];
    let stride: usize = shape[axis + 1..].iter().product();
    let outer: usize = shape[..axis].iter().product();
    let mut line = vec![0.0f64; n];
    for o in 0..outer {
        for s in 0..stride {
            let base = o * n * stride + s;
            for (i, l) in line.iter_mut().enumerate() {
                *l = f64::from(block[base + i * stride]);
            }
            for k in 0..n {
                let mut acc = 0.0;
                for (i, l) in line.iter().enumerate() {
                    acc += l * if inverse { m[i * n + k] } else { m[k * n + i] };
                }
                block[base + k * stride] = acc as f32;
            }
        }
    }
}

/// The 3-D DCT (or its inverse) of every block of `shape` in `blocks`.
pub fn transform(blocks: &mut [f32], shape: [usize; 3], inverse: bool) {
    let mats: Vec<Vec<f64>> = shape.iter().map(|&n| dct_matrix(n)).collect();
    let len: usize = shape.iter().product();
    blocks.par_chunks_mut(len).for_each(|b| {
        for (axis, m) in mats.iter().enumerate() {
            along_axis(b, shape, axis, m, inverse);
        }
    });
}

fn octave(f: usize) -> usize {
    (usize::BITS - f.leading_zeros()) as usize
}

/// Band of each position of a `shape` block: octave of the view frequency x 16 + octave sum of
/// the two spatial frequencies (capped at 15).
fn band_map(shape: [usize; 3]) -> Vec<u8> {
    let mut out = Vec::with_capacity(shape.iter().product());
    for fv in 0..shape[0] {
        for fy in 0..shape[1] {
            for fx in 0..shape[2] {
                let b = octave(fv).min(15) * 16 + (octave(fy) + octave(fx)).min(15);
                out.push(b as u8);
            }
        }
    }
    out
}

fn coder(nv: usize, size: usize) -> Result<CoeffCoder, Error> {
    let shape = [nv, size, size];
    Ok(CoeffCoder::new(&shape, &band_map(shape))?)
}

/// Encodes `res` ([`super::encode`] with [`super::Codec::Dct`]).
pub fn encode(res: &Residual<'_>, params: &Table1Params) -> Result<Encoded, Error> {
    let comps = res.components;
    let nv = comps[0].n_views;
    let cl = classes(res.atlas);
    let mut coeffs: Vec<Vec<f32>> = Vec::with_capacity(cl.len());
    for c in &cl {
        let mut b = gather(res.atlas, c, comps);
        transform(&mut b, [nv, c.size, c.size], false);
        coeffs.push(b);
    }
    let pooled: Vec<f32> = coeffs.iter().flatten().copied().collect();
    let k = keep_count(params.keep.min(100.0) / 100.0, pooled.len());
    let sel = select_largest_pooled(&pooled, k);
    let threshold = if sel.is_empty() {
        1.0
    } else {
        sel.threshold as f32
    };
    let step = (threshold * params.step_ratio as f32).max(params.min_step);
    let quant = Quantizer::with_step(step);
    let mut q = vec![0i32; pooled.len()];
    for &i in &sel.indices {
        q[i] = quant.quantize(pooled[i]);
    }
    drop(pooled);
    let mut w = ByteWriter::default();
    write_header(&mut w, nv, comps.len());
    w.f32(step);
    write_classes(&mut w, &cl);
    let mut offset = 0;
    for (c, b) in cl.iter().zip(&coeffs) {
        write_stream(&mut w, &coder(nv, c.size)?, &q[offset..offset + b.len()])?;
        offset += b.len();
    }
    Ok(Encoded {
        stored: q.iter().filter(|&&x| x != 0).count(),
        bytes: w.0,
        step,
        ranks: Vec::new(),
    })
}

/// Decodes [`encode`]'s bytes.
pub fn decode(bytes: &[u8], input: &DecodeInput<'_>) -> Result<Vec<TexelViews>, Error> {
    const WHAT: &str = "DCT residual section";
    let mut r = ByteReader::new(bytes, WHAT);
    let n_comp = read_header(&mut r, input, WHAT)?;
    let step = read_step(&mut r, WHAT, "step")?;
    let cl = read_classes(&mut r, input.atlas, WHAT)?;
    let nv = input.n_views;
    let quant = Quantizer::with_step(step);
    let mut comps: Vec<TexelViews> = (0..n_comp)
        .map(|_| TexelViews::zeros(nv, input.atlas.texel_count))
        .collect();
    for c in &cl {
        let q = read_stream(
            &mut r,
            &coder(nv, c.size)?,
            c.n_patches * n_comp * 3,
            "class",
        )?;
        let mut b: Vec<f32> = q.iter().map(|&x| quant.dequantize(x)).collect();
        transform(&mut b, [nv, c.size, c.size], true);
        scatter(input.atlas, c, &b, &mut comps);
    }
    expect_end(&r, WHAT)?;
    Ok(comps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dct_is_orthonormal_and_inverts() {
        for n in [1, 3, 8, 36] {
            let m = dct_matrix(n);
            for a in 0..n {
                for b in 0..n {
                    let dot: f64 = (0..n).map(|i| m[a * n + i] * m[b * n + i]).sum();
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!((dot - want).abs() < 1e-12, "n {n} rows {a} {b}: {dot}");
                }
            }
        }
        let shape = [6, 4, 4];
        let x: Vec<f32> = (0..2 * 96).map(|i| ((i * 37) % 11) as f32 - 5.0).collect();
        let mut y = x.clone();
        transform(&mut y, shape, false);
        let e0: f32 = x.iter().map(|v| v * v).sum();
        let e1: f32 = y.iter().map(|v| v * v).sum();
        assert!((e0 - e1).abs() < 1e-3 * e0, "{e0} {e1}");
        transform(&mut y, shape, true);
        for (a, b) in x.iter().zip(&y) {
            assert!((a - b).abs() < 1e-4, "{a} {b}");
        }
    }
}
