//! Tucker decomposition (N-mode SVD, TensorTextures; higher-order orthogonal iteration) of each
//! residual component as one tensor over (views x texels x opponent colour), over the whole
//! atlas ([`super::Codec::Tucker`]) or one per patch size class ([`super::Codec::TuckerClass`]): `X ~ G x1 U1 x2 U2 x3 U3` with orthonormal factors `U1` (`nv x r1`), `U2`
//! (`nt x r2`), `U3` (`3 x r3`) and a core `G` (`r1 x r2 x r3`).
//!
//! Ranks by rate–distortion: for every `(r1, r3)` the optimal texel factor for the leading mode-1
//! and mode-3 eigenvectors is the top eigenvectors of the Gram matrix of the tensor projected
//! on them, whose eigenvalues give the energy captured for each `r2` ([`choose_ranks`]); the
//! ranks that capture the most energy with `nv r1 + nt r2 + 3 r3 + r1 r2 r3` numbers within the
//! budget (`keep`% of the component's values) are taken, then refined by `hooi_sweeps` sweeps of
//! higher-order orthogonal iteration.
//!
//! Scaling: every pass streams over the texels and holds only Gram matrices of at most
//! `3 nv x 3 nv` and the factors, so memory is the data plus `nt x 3 nv` (the projection);
//! a capture that does not fit in memory would stream the same passes from disk in texel chunks
//! (Wang et al.'s out-of-core approximation does this with blocks of the tensor). Time is
//! `O(nt nv^2)` per pass. Partial sums run over fixed texel chunks added in order, so results do
//! not depend on the thread count.
//!
//! Quantization as a file stores it: factor entries with `basis_step / sqrt(rows)`, the core as
//! a least-squares fit against the *quantized* factors with step `step_ratio` x the RMS core
//! entry of the weakest kept texel component. Stream: `u32 n_views`, `u8 components`, `f32
//! basis_step`, then per component and tensor `u32 r1, r2, r3`, `f32 step` and four length-prefixed
//! [`wavetex_codec::coeff::CoeffCoder`] streams (`U1` columns, `U2` columns, `U3` columns, core).

use nalgebra::DMatrix;
use rayon::prelude::*;
use wavetex_codec::bytes::{ByteReader, ByteWriter};

use super::{
    expect_end, flat_coder, quantize, quantize_one, read_header, read_step, read_stream,
    row_band_coder, top_eigen, write_header, write_stream, DecodeInput, Encoded, Residual,
    Table1Params,
};
use crate::residual::{classes, from_opponent, to_opponent, TexelViews};
use crate::Error;

/// Texels per partial sum (fixed, so sums do not depend on the thread count).
const CHUNK: usize = 1024;
/// HOOI sweeps after the rank choice.
const HOOI_SWEEPS: usize = 2;

/// One component as `x[(t * nv + v) * 3 + c]`, opponent colour.
fn tensor(comp: &TexelViews) -> Vec<f64> {
    let (nv, nt) = (comp.n_views, comp.n_texels);
    let mut x = vec![0.0; nt * nv * 3];
    x.par_chunks_mut(nv * 3).enumerate().for_each(|(t, dst)| {
        for v in 0..nv {
            let o = to_opponent(comp.data[v * nt + t]);
            for c in 0..3 {
                dst[v * 3 + c] = f64::from(o[c]);
            }
        }
    });
    x
}

/// Sum over texels of `f(t, slice of texel t)` (matrices of one shape), chunked and added in
/// order.
fn texel_sum(
    x: &[f64],
    per_texel: usize,
    shape: (usize, usize),
    f: impl Fn(usize, &[f64], &mut DMatrix<f64>) + Sync,
) -> DMatrix<f64> {
    let parts: Vec<DMatrix<f64>> = x
        .par_chunks(per_texel * CHUNK)
        .enumerate()
        .map(|(ci, chunk)| {
            let mut acc = DMatrix::zeros(shape.0, shape.1);
            for (i, xt) in chunk.chunks(per_texel).enumerate() {
                f(ci * CHUNK + i, xt, &mut acc);
            }
            acc
        })
        .collect();
    parts
        .into_iter()
        .fold(DMatrix::zeros(shape.0, shape.1), |a, b| a + b)
}

/// Texel `t`'s `nv x 3` matrix.
fn texel_matrix(xt: &[f64], nv: usize) -> DMatrix<f64> {
    DMatrix::from_fn(nv, 3, |v, c| xt[v * 3 + c])
}

/// Per texel `U1^T X_t U3` flattened (`i * r3 + k`): the tensor projected on the view and colour
/// factors, `nt x (r1 r3)` row-major.
fn project13(x: &[f64], nv: usize, u1: &DMatrix<f64>, u3: &DMatrix<f64>) -> Vec<f64> {
    let (r1, r3) = (u1.ncols(), u3.ncols());
    let mut y = vec![0.0; (x.len() / (nv * 3)) * r1 * r3];
    y.par_chunks_mut(r1 * r3)
        .zip(x.par_chunks(nv * 3))
        .for_each(|(dst, xt)| {
            let p = u1.transpose() * texel_matrix(xt, nv) * u3;
            for i in 0..r1 {
                for k in 0..r3 {
                    dst[i * r3 + k] = p[(i, k)];
                }
            }
        });
    y
}

/// The texel factor for `y` (`nt x m`, row-major): its top `r2` left singular vectors, from the
/// eigen-decomposition of `y^T y`; also returns all eigenvalues (descending).
fn texel_factor(y: &[f64], m: usize, r2: usize) -> (DMatrix<f64>, Vec<f64>) {
    let g = texel_sum(y, m, (m, m), |_, yt, acc| {
        for a in 0..m {
            for b in 0..m {
                acc[(a, b)] += yt[a] * yt[b];
            }
        }
    });
    let (lambda, v) = top_eigen(g);
    let nt = y.len() / m.max(1);
    let mut u2 = DMatrix::zeros(nt, r2);
    for j in 0..r2 {
        let s = lambda[j].sqrt();
        if s <= 0.0 {
            continue;
        }
        for t in 0..nt {
            let mut acc = 0.0;
            for a in 0..m {
                acc += y[t * m + a] * v[(a, j)];
            }
            u2[(t, j)] = acc / s;
        }
    }
    (u2, lambda)
}

/// `W[v][j][c] = sum_t P[j, t] x[t, v, c]` for `p` given as its transpose (`nt x r2`).
fn contract_texels(x: &[f64], nv: usize, pt: &DMatrix<f64>) -> DMatrix<f64> {
    let r2 = pt.ncols();
    // Rows v * 3 + c, columns j.
    texel_sum(x, nv * 3, (nv * 3, r2), |t, xt, acc| {
        for j in 0..r2 {
            let w = pt[(t, j)];
            if w != 0.0 {
                for (vc, &val) in xt.iter().enumerate() {
                    acc[(vc, j)] += w * val;
                }
            }
        }
    })
}

/// Rank choice of the module documentation: `(r1, r2, r3)` and the energy they capture, or
/// `None` when not even rank 1 fits `budget` numbers.
pub fn choose_ranks(
    gram_y: &DMatrix<f64>,
    nv: usize,
    nt: usize,
    budget: f64,
) -> Option<(usize, usize, usize, f64)> {
    let mut best: Option<(usize, usize, usize, f64, usize)> = None;
    for r1 in 1..=nv {
        for r3 in 1..=3 {
            let cols: Vec<usize> = (0..r1)
                .flat_map(|i| (0..r3).map(move |k| i * 3 + k))
                .collect();
            let sub = DMatrix::from_fn(cols.len(), cols.len(), |a, b| gram_y[(cols[a], cols[b])]);
            let (lambda, _) = top_eigen(sub);
            let mut e = 0.0;
            for r2 in 1..=(r1 * r3).min(nt) {
                e += lambda[r2 - 1];
                if r1 > r2 * r3 || r3 > r1 * r2 {
                    continue;
                }
                let cost = nv * r1 + nt * r2 + 3 * r3 + r1 * r2 * r3;
                if cost as f64 > budget {
                    break;
                }
                let better = match best {
                    None => true,
                    Some((.., be, bc)) => e > be * (1.0 + 1e-12) || (e >= be && cost < bc),
                };
                if better {
                    best = Some((r1, r2, r3, e, cost));
                }
            }
        }
    }
    best.map(|(a, b, c, e, _)| (a, b, c, e))
}

/// Top `r` eigenvectors of `m m^T`.
fn left_factor(m: &DMatrix<f64>, r: usize) -> DMatrix<f64> {
    let (_, v) = top_eigen(m * m.transpose());
    v.columns(0, r).into_owned()
}

/// `(U^T U)^-1 U^T` (the least-squares inverse of a quantized factor).
fn pinv(u: &DMatrix<f64>) -> DMatrix<f64> {
    let g = u.transpose() * u;
    let inv = g
        .try_inverse()
        .unwrap_or_else(|| DMatrix::identity(u.ncols(), u.ncols()));
    inv * u.transpose()
}

fn quantize_matrix(m: &DMatrix<f64>, step: f64) -> (Vec<i32>, DMatrix<f64>) {
    // Column after column (one coder block per column).
    let (q, d) = quantize(m.as_slice(), step);
    (q, DMatrix::from_vec(m.nrows(), m.ncols(), d))
}

struct Coded {
    ranks: [usize; 3],
    step: f32,
    u1: Vec<i32>,
    u2: Vec<i32>,
    u3: Vec<i32>,
    core: Vec<i32>,
}

fn encode_component(comp: &TexelViews, params: &Table1Params) -> Coded {
    let (nv, nt) = (comp.n_views, comp.n_texels);
    let x = tensor(comp);
    let g1 = texel_sum(&x, nv * 3, (nv, nv), |_, xt, acc| {
        let m = texel_matrix(xt, nv);
        *acc += &m * m.transpose();
    });
    let g3 = texel_sum(&x, nv * 3, (3, 3), |_, xt, acc| {
        let m = texel_matrix(xt, nv);
        *acc += m.transpose() * &m;
    });
    let (_, u1f) = top_eigen(g1);
    let (_, u3f) = top_eigen(g3);
    let y = project13(&x, nv, &u1f, &u3f);
    let gy = texel_sum(&y, nv * 3, (nv * 3, nv * 3), |_, yt, acc| {
        for a in 0..nv * 3 {
            for b in 0..nv * 3 {
                acc[(a, b)] += yt[a] * yt[b];
            }
        }
    });
    drop(y);
    let budget = params.keep / 100.0 * (nv * nt * 3) as f64;
    let Some((r1, r2, r3, _)) = choose_ranks(&gy, nv, nt, budget) else {
        return Coded {
            ranks: [0; 3],
            step: params.min_step,
            u1: Vec::new(),
            u2: Vec::new(),
            u3: Vec::new(),
            core: Vec::new(),
        };
    };
    let mut u1 = u1f.columns(0, r1).into_owned();
    let mut u3 = u3f.columns(0, r3).into_owned();
    let (mut u2, mut lambda) = texel_factor(&project13(&x, nv, &u1, &u3), r1 * r3, r2);
    for _ in 0..HOOI_SWEEPS {
        // W[v,c][j] = sum_t U2[t,j] x[t,v,c]; then the view and colour factors from it.
        let w = contract_texels(&x, nv, &u2);
        let m1 = DMatrix::from_fn(nv, r2 * r3, |v, jk| {
            let (j, k) = (jk / r3, jk % r3);
            (0..3).map(|c| w[(v * 3 + c, j)] * u3[(c, k)]).sum()
        });
        u1 = left_factor(&m1, r1);
        let m3 = DMatrix::from_fn(3, r1 * r2, |c, ij| {
            let (i, j) = (ij / r2, ij % r2);
            (0..nv).map(|v| u1[(v, i)] * w[(v * 3 + c, j)]).sum()
        });
        u3 = left_factor(&m3, r3);
        (u2, lambda) = texel_factor(&project13(&x, nv, &u1, &u3), r1 * r3, r2);
    }
    let bs = f64::from(params.basis_step);
    let (q1, u1q) = quantize_matrix(&u1, bs / (nv as f64).sqrt());
    let (q2, u2q) = quantize_matrix(&u2, bs / (nt as f64).sqrt());
    let (q3, u3q) = quantize_matrix(&u3, bs / 3f64.sqrt());
    // Core: least squares against the quantized factors.
    let p2t = pinv(&u2q).transpose();
    let w = contract_texels(&x, nv, &p2t);
    let (p1, p3) = (pinv(&u1q), pinv(&u3q));
    let weakest = lambda[r2 - 1].max(0.0);
    let step = ((weakest / (r1 * r3) as f64).sqrt() * params.step_ratio)
        .max(f64::from(params.min_step)) as f32;
    let mut core = vec![0i32; r1 * r2 * r3];
    for i in 0..r1 {
        for j in 0..r2 {
            for k in 0..r3 {
                let mut acc = 0.0;
                for v in 0..nv {
                    for c in 0..3 {
                        acc += p1[(i, v)] * p3[(k, c)] * w[(v * 3 + c, j)];
                    }
                }
                core[(i * r2 + j) * r3 + k] = quantize_one(acc, f64::from(step));
            }
        }
    }
    Coded {
        ranks: [r1, r2, r3],
        step,
        u1: q1,
        u2: q2,
        u3: q3,
        core,
    }
}

/// Texel ranges that form one tensor each: the whole atlas, or each patch size class (a class's
/// patches are consecutive in the atlas, so their texels are one range).
fn texel_ranges(atlas: &wavetex_geometry::Atlas, per_class: bool) -> Vec<std::ops::Range<usize>> {
    if !per_class {
        return std::iter::once(0..atlas.texel_count).collect();
    }
    classes(atlas)
        .iter()
        .map(|c| {
            let start = atlas.patches[c.first_patch].first_texel;
            start..start + c.n_patches * c.size * c.size
        })
        .collect()
}

/// The values of `range`'s texels.
fn sub_views(comp: &TexelViews, range: &std::ops::Range<usize>) -> TexelViews {
    let (nv, nt) = (comp.n_views, comp.n_texels);
    let mut out = TexelViews::zeros(nv, range.len());
    for v in 0..nv {
        out.data[v * range.len()..(v + 1) * range.len()]
            .copy_from_slice(&comp.data[v * nt + range.start..v * nt + range.end]);
    }
    out
}

/// Encodes `res` ([`super::encode`] with [`super::Codec::Tucker`], `per_class` false, or
/// [`super::Codec::TuckerClass`]: one tensor per patch size class, each with `keep`% of its own
/// values as budget).
pub fn encode(
    res: &Residual<'_>,
    params: &Table1Params,
    per_class: bool,
) -> Result<Encoded, Error> {
    let comps = res.components;
    let nv = comps[0].n_views;
    let ranges = texel_ranges(res.atlas, per_class);
    let mut w = ByteWriter::default();
    write_header(&mut w, nv, comps.len());
    w.f32(params.basis_step);
    let mut stored = 0;
    let mut ranks = Vec::new();
    let mut step = params.min_step;
    for comp in comps {
        let coded: Vec<Coded> = ranges
            .iter()
            .map(|rg| encode_component(&sub_views(comp, rg), params))
            .collect();
        for (rg, c) in ranges.iter().zip(coded) {
            let [r1, r2, r3] = c.ranks;
            for r in c.ranks {
                w.u32(r as u32);
            }
            w.f32(c.step);
            step = c.step;
            if r1 > 0 {
                write_stream(&mut w, &flat_coder(&[nv])?, &c.u1)?;
                write_stream(&mut w, &flat_coder(&[rg.len()])?, &c.u2)?;
                write_stream(&mut w, &flat_coder(&[3])?, &c.u3)?;
                write_stream(&mut w, &row_band_coder(&[r1, r2, r3])?, &c.core)?;
            }
            stored += c.u1.len() + c.u2.len() + c.u3.len() + c.core.len();
            ranks.extend(c.ranks);
        }
    }
    Ok(Encoded {
        bytes: w.0,
        stored,
        step,
        ranks,
    })
}

/// Decodes one tensor of `nt` texels: per texel its values in every view (`None`: rank 0).
fn decode_tensor(
    r: &mut ByteReader<'_>,
    nv: usize,
    nt: usize,
    bs: f64,
    what: &str,
) -> Result<Option<Vec<Vec<[f32; 3]>>>, Error> {
    let r1 = r.u32("r1")? as usize;
    let r2 = r.u32("r2")? as usize;
    let r3 = r.u32("r3")? as usize;
    let step = f64::from(read_step(r, what, "step")?);
    if r1 == 0 && r2 == 0 && r3 == 0 {
        return Ok(None);
    }
    if r1 == 0 || r1 > nv || r3 == 0 || r3 > 3 || r2 == 0 || r2 > (r1 * r3).min(nt) {
        return Err(Error::corrupt(format!(
            "{what}: ranks {r1} x {r2} x {r3} for {nv} views x {nt} texels x 3"
        )));
    }
    let q1 = read_stream(r, &flat_coder(&[nv])?, r1, "U1")?;
    let q2 = read_stream(r, &flat_coder(&[nt])?, r2, "U2")?;
    let q3 = read_stream(r, &flat_coder(&[3])?, r3, "U3")?;
    let core = read_stream(r, &row_band_coder(&[r1, r2, r3])?, 1, "core")?;
    let deq = |q: &[i32], rows: usize, cols: usize| {
        let s = bs / (rows as f64).sqrt();
        DMatrix::from_iterator(rows, cols, q.iter().map(|&x| f64::from(x) * s))
    };
    let (u1, u2, u3) = (deq(&q1, nv, r1), deq(&q2, nt, r2), deq(&q3, 3, r3));
    // H[v, c][j] = sum_ik G[i,j,k] U1[v,i] U3[c,k].
    let mut h = DMatrix::zeros(nv * 3, r2);
    for v in 0..nv {
        for c in 0..3 {
            for j in 0..r2 {
                let mut acc = 0.0;
                for i in 0..r1 {
                    for k in 0..r3 {
                        acc += f64::from(core[(i * r2 + j) * r3 + k]) * u1[(v, i)] * u3[(c, k)];
                    }
                }
                h[(v * 3 + c, j)] = acc * step;
            }
        }
    }
    Ok(Some(
        (0..nt)
            .into_par_iter()
            .map(|t| {
                (0..nv)
                    .map(|v| {
                        let o = std::array::from_fn(|c| {
                            (0..r2).map(|j| u2[(t, j)] * h[(v * 3 + c, j)]).sum::<f64>() as f32
                        });
                        from_opponent(o)
                    })
                    .collect()
            })
            .collect(),
    ))
}

/// Decodes [`encode`]'s bytes (`per_class` as they were encoded).
pub fn decode(
    bytes: &[u8],
    input: &DecodeInput<'_>,
    per_class: bool,
) -> Result<Vec<TexelViews>, Error> {
    const WHAT: &str = "Tucker residual section";
    let mut r = ByteReader::new(bytes, WHAT);
    let n_comp = read_header(&mut r, input, WHAT)?;
    let bs = f64::from(read_step(&mut r, WHAT, "basis step")?);
    let (nv, nt) = (input.n_views, input.atlas.texel_count);
    let ranges = texel_ranges(input.atlas, per_class);
    let mut out = Vec::with_capacity(n_comp);
    for _ in 0..n_comp {
        let mut comp = TexelViews::zeros(nv, nt);
        for rg in &ranges {
            if let Some(texels) = decode_tensor(&mut r, nv, rg.len(), bs, WHAT)? {
                for (t, col) in texels.into_iter().enumerate() {
                    for (v, x) in col.into_iter().enumerate() {
                        comp.data[v * nt + rg.start + t] = x;
                    }
                }
            }
        }
        out.push(comp);
    }
    expect_end(&r, WHAT)?;
    Ok(out)
}
