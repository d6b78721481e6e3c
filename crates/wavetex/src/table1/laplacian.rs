//! Laplacian pyramid per patch sequence (Ma et al.): each patch's block (views x s x s) per
//! component and opponent channel is reduced level by level (binomial 5-tap low-pass
//! `[1 4 6 4 1] / 16` with periodic extension, then every other sample, along every axis that
//! still has dyadic levels left: the view axis up to `max_view_levels`, the patch axes up to
//! `max_spatial_levels`); each level stores its detail `G_l - expand(G_{l+1})` and the top level
//! its low-pass. The pyramid is overcomplete (about 1 + 1/8 + 1/64 of the samples for three
//! halved axes), the largest `keep`% of all its values over the whole model are kept, quantized
//! with the selection threshold as step and entropy coded with [`wavetex_codec::coeff::CoeffCoder`] per class and level.
//! Hand-written: the reduce/expand filters (no library implements them on these blocks).
//!
//! Stream: `u32 n_views`, `u8 components`, `u8 view_levels`, `f32 step`, the class table, then
//! per class `u8 spatial_levels` and per pyramid level (finest detail first, the low-pass last)
//! `u32 length` + its stream.

use wavetex_codec::bytes::{ByteReader, ByteWriter};
use wavetex_codec::quant::Quantizer;
use wavetex_wavelet::{keep_count, select_largest_pooled};

use super::{
    expect_end, flat_coder, gather, read_classes, read_header, read_step, read_stream, scatter,
    write_classes, write_header, write_stream, DecodeInput, Encoded, Residual, Table1Params,
};
use crate::residual::{classes, dyadic_levels, TexelViews};
use crate::Error;

const TAPS: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];

/// Shapes of the pyramid of a `[nv, s, s]` block: level 0 is the block itself, each next level
/// halves the view axis while `l < view_levels` and the patch axes while `l < spatial_levels`.
pub fn level_shapes(nv: usize, s: usize, view_levels: usize, spatial: usize) -> Vec<[usize; 3]> {
    let levels = view_levels.max(spatial);
    let mut out = vec![[nv, s, s]];
    for l in 0..levels {
        let p = out[l];
        let hv = if l < view_levels { p[0] / 2 } else { p[0] };
        let hs = if l < spatial { p[1] / 2 } else { p[1] };
        out.push([hv, hs, hs]);
    }
    out
}

fn index(shape: [usize; 3], i: [usize; 3]) -> usize {
    (i[0] * shape[1] + i[1]) * shape[2] + i[2]
}

/// Low-pass and decimate along `axis` (length even) of a block of `shape`.
fn reduce_axis(x: &[f32], shape: [usize; 3], axis: usize) -> (Vec<f32>, [usize; 3]) {
    let n = shape[axis] as isize;
    let mut out_shape = shape;
    out_shape[axis] = shape[axis] / 2;
    let mut out = vec![0.0f32; out_shape.iter().product()];
    for a in 0..out_shape[0] {
        for b in 0..out_shape[1] {
            for c in 0..out_shape[2] {
                let o = [a, b, c];
                let mut acc = 0.0;
                for (k, w) in TAPS.iter().enumerate() {
                    let mut src = o;
                    let j = (2 * o[axis] as isize + k as isize - 2).rem_euclid(n);
                    src[axis] = j as usize;
                    acc += w * x[index(shape, src)];
                }
                out[index(out_shape, o)] = acc;
            }
        }
    }
    (out, out_shape)
}

/// Upsample by two along `axis` and interpolate (the filter times two, periodic).
fn expand_axis(x: &[f32], shape: [usize; 3], axis: usize) -> (Vec<f32>, [usize; 3]) {
    let mut out_shape = shape;
    out_shape[axis] = shape[axis] * 2;
    let n = out_shape[axis] as isize;
    let mut out = vec![0.0f32; out_shape.iter().product()];
    for a in 0..out_shape[0] {
        for b in 0..out_shape[1] {
            for c in 0..out_shape[2] {
                let o = [a, b, c];
                let mut acc = 0.0;
                for (k, w) in TAPS.iter().enumerate() {
                    let j = (o[axis] as isize + k as isize - 2).rem_euclid(n);
                    if j % 2 == 0 {
                        let mut src = o;
                        src[axis] = (j / 2) as usize;
                        acc += 2.0 * w * x[index(shape, src)];
                    }
                }
                out[index(out_shape, o)] = acc;
            }
        }
    }
    (out, out_shape)
}

fn halved_axes(from: [usize; 3], to: [usize; 3]) -> Vec<usize> {
    (0..3).filter(|&a| to[a] != from[a]).collect()
}

fn reduce(x: &[f32], from: [usize; 3], to: [usize; 3]) -> Vec<f32> {
    let (mut v, mut sh) = (x.to_vec(), from);
    for a in halved_axes(from, to) {
        (v, sh) = reduce_axis(&v, sh, a);
    }
    v
}

fn expand(x: &[f32], from: [usize; 3], to: [usize; 3]) -> Vec<f32> {
    let (mut v, mut sh) = (x.to_vec(), to);
    for a in halved_axes(from, to) {
        (v, sh) = expand_axis(&v, sh, a);
    }
    v
}

/// The pyramid of one block: the details of every level, then the top low-pass.
pub fn analyze(block: &[f32], shapes: &[[usize; 3]]) -> Vec<Vec<f32>> {
    let mut g = block.to_vec();
    let mut out = Vec::with_capacity(shapes.len());
    for l in 0..shapes.len() - 1 {
        let next = reduce(&g, shapes[l], shapes[l + 1]);
        let up = expand(&next, shapes[l], shapes[l + 1]);
        out.push(g.iter().zip(&up).map(|(a, b)| a - b).collect());
        g = next;
    }
    out.push(g);
    out
}

/// The block back from its pyramid ([`analyze`]'s layout).
pub fn synthesize(levels: &[Vec<f32>], shapes: &[[usize; 3]]) -> Vec<f32> {
    let top = shapes.len() - 1;
    let mut g = levels[top].clone();
    for l in (0..top).rev() {
        let up = expand(&g, shapes[l], shapes[l + 1]);
        g = up.iter().zip(&levels[l]).map(|(a, b)| a + b).collect();
    }
    g
}

/// Encodes `res` ([`super::encode`] with [`super::Codec::Laplacian`]).
pub fn encode(res: &Residual<'_>, params: &Table1Params) -> Result<Encoded, Error> {
    let comps = res.components;
    let nv = comps[0].n_views;
    let lv = dyadic_levels(nv, params.max_view_levels);
    let cl = classes(res.atlas);
    // Per class, per level: all its blocks' values, block after block.
    let mut per_class: Vec<(usize, Vec<Vec<f32>>)> = Vec::with_capacity(cl.len());
    for c in &cl {
        let ls = dyadic_levels(c.size, params.max_spatial_levels);
        let shapes = level_shapes(nv, c.size, lv, ls);
        let blocks = gather(res.atlas, c, comps);
        let len = nv * c.size * c.size;
        let mut levels: Vec<Vec<f32>> = vec![Vec::new(); shapes.len()];
        for b in blocks.chunks(len) {
            for (dst, src) in levels.iter_mut().zip(analyze(b, &shapes)) {
                dst.extend_from_slice(&src);
            }
        }
        per_class.push((ls, levels));
    }
    let pooled: Vec<f32> = per_class
        .iter()
        .flat_map(|(_, l)| l.iter().flatten().copied())
        .collect();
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
    let mut w = ByteWriter::default();
    write_header(&mut w, nv, comps.len());
    w.u8(lv as u8);
    w.f32(step);
    write_classes(&mut w, &cl);
    let mut offset = 0;
    for (c, (ls, levels)) in cl.iter().zip(&per_class) {
        w.u8(*ls as u8);
        let shapes = level_shapes(nv, c.size, lv, *ls);
        for (shape, vals) in shapes.iter().zip(levels) {
            write_stream(&mut w, &flat_coder(shape)?, &q[offset..offset + vals.len()])?;
            offset += vals.len();
        }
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
    const WHAT: &str = "Laplacian residual section";
    let mut r = ByteReader::new(bytes, WHAT);
    let n_comp = read_header(&mut r, input, WHAT)?;
    let nv = input.n_views;
    let lv = r.u8("view levels")? as usize;
    if lv > dyadic_levels(nv, 16) {
        return Err(Error::corrupt(format!(
            "{WHAT}: {lv} view levels for {nv} views"
        )));
    }
    let step = read_step(&mut r, WHAT, "step")?;
    let cl = read_classes(&mut r, input.atlas, WHAT)?;
    let quant = Quantizer::with_step(step);
    let mut comps: Vec<TexelViews> = (0..n_comp)
        .map(|_| TexelViews::zeros(nv, input.atlas.texel_count))
        .collect();
    for c in &cl {
        let ls = r.u8("spatial levels")? as usize;
        if ls > dyadic_levels(c.size, 16) {
            return Err(Error::corrupt(format!(
                "{WHAT}: {ls} spatial levels for patches of size {}",
                c.size
            )));
        }
        let shapes = level_shapes(nv, c.size, lv, ls);
        let n_blocks = c.n_patches * n_comp * 3;
        let mut levels = Vec::with_capacity(shapes.len());
        for shape in &shapes {
            let q = read_stream(&mut r, &flat_coder(shape)?, n_blocks, "level")?;
            levels.push(q.iter().map(|&x| quant.dequantize(x)).collect::<Vec<f32>>());
        }
        let mut blocks = Vec::with_capacity(n_blocks * nv * c.size * c.size);
        for b in 0..n_blocks {
            let one: Vec<Vec<f32>> = shapes
                .iter()
                .zip(&levels)
                .map(|(sh, l)| {
                    let len: usize = sh.iter().product();
                    l[b * len..(b + 1) * len].to_vec()
                })
                .collect();
            blocks.extend(synthesize(&one, &shapes));
        }
        scatter(input.atlas, c, &blocks, &mut comps);
    }
    expect_end(&r, WHAT)?;
    Ok(comps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pyramid_reconstructs_exactly_and_reduces_constants_to_constants() {
        let shapes = level_shapes(12, 4, 2, 2);
        assert_eq!(shapes, vec![[12, 4, 4], [6, 2, 2], [3, 1, 1]]);
        let x: Vec<f32> = (0..12 * 16).map(|i| ((i * 29) % 13) as f32 * 0.1).collect();
        let p = analyze(&x, &shapes);
        assert_eq!(p[0].len(), 12 * 16);
        assert_eq!(p[2].len(), 3);
        let y = synthesize(&p, &shapes);
        for (a, b) in x.iter().zip(&y) {
            assert!((a - b).abs() < 1e-5, "{a} {b}");
        }
        // A constant block: every detail is zero, the top holds the constant.
        let c = vec![0.7f32; 12 * 16];
        let p = analyze(&c, &shapes);
        assert!(p[0].iter().chain(&p[1]).all(|d| d.abs() < 1e-6));
        assert!(p[2].iter().all(|v| (v - 0.7).abs() < 1e-6));
    }
}
