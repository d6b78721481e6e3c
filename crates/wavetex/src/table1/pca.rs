//! PCA of the patch sequences (Eigen-Texture): each patch's image in each view, per residual
//! component, is one sample vector of `d = 3 s^2` values (opponent colour x texels), expanded in
//! the top eigenvectors of the samples' second-moment matrix, either per patch
//! ([`Grouping::Patch`], the Eigen-Texture method) or shared by all patches of a size class
//! ([`Grouping::Class`]). With [`Table1Params::pca_means`] each patch's samples are first centred
//! on its mean over the views, and the means are stored.
//!
//! Ranks by rate–distortion over the whole model: an eigenvector of eigenvalue `lambda` removes
//! `lambda` of squared error and costs `d` basis entries plus one coefficient per sample of its
//! group; the components with the largest `lambda / cost` are taken until the numbers stored
//! (means included) reach `keep`% of the residual's values.
//!
//! Quantization as a file stores it: means and coefficients with one step (the RMS coefficient of
//! the weakest kept component times `step_ratio`, at least `min_step`), basis entries with
//! `basis_step / sqrt(d)`; the coefficients are least-squares fits against the *quantized* basis
//! and means, so the decoder's reconstruction is what the encoder optimized. Eigen-decomposition:
//! nalgebra's `SymmetricEigen`, of the `nv x nv` Gram matrix of a patch (or the `d x d`
//! covariance of a class when that is smaller).
//!
//! Stream: `u32 n_views`, `u8 components`, `f32 step`, `f32 basis_step`, `u8 means`, the class
//! table, then per class length-prefixed [`CoeffCoder`] streams: ranks (one per group and
//! component), means if stored (`[3, s, s]` per patch and component), basis vectors (`[3, s, s]`), coefficients (`[nv]`
//! per patch, component and basis vector).

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use wavetex_codec::bytes::{ByteReader, ByteWriter};
use wavetex_codec::coeff::CoeffCoder;

use super::{
    expect_end, flat_coder, gather, quantize, quantize_one, read_classes, read_header, read_step,
    read_stream, scatter, top_eigen, write_classes, write_header, write_stream, DecodeInput,
    Encoded, Residual, Table1Params,
};
use crate::residual::{classes, Class, TexelViews};
use crate::Error;

/// Means of a unit's patches: (index `patch * components + component` in the class, mean).
type Means = Vec<(usize, DVector<f64>)>;

/// Which patches share a basis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Grouping {
    /// Each patch its own (Eigen-Texture).
    Patch,
    /// All patches of a size class one.
    Class,
}

/// Groups of a class: ranges of its patch indices (local to the class).
fn groups(c: &Class, g: Grouping) -> Vec<std::ops::Range<usize>> {
    match g {
        Grouping::Patch => (0..c.n_patches).map(|p| p..p + 1).collect(),
        Grouping::Class => std::iter::once(0..c.n_patches).collect(),
    }
}

fn channel_coder(size: usize) -> Result<CoeffCoder, Error> {
    let shape = [3, size, size];
    let s2 = size * size;
    let map: Vec<u8> = (0..3 * s2).map(|i| (i / s2) as u8).collect();
    Ok(CoeffCoder::new(&shape, &map)?)
}

/// One group and component: centred samples (rows: patch-major, then view) and eigen pairs.
struct Unit {
    class: usize,
    /// Patches (class-local) of the group.
    patches: std::ops::Range<usize>,
    comp: usize,
    /// Centred samples, `n x d`.
    xc: DMatrix<f64>,
    /// Eigenvalues, descending, and whether they came from the Gram (`n x n`) matrix.
    lambda: Vec<f64>,
    vecs: DMatrix<f64>,
    gram: bool,
}

impl Unit {
    /// The `j`-th unit basis vector (length `d`).
    fn basis(&self, j: usize) -> DVector<f64> {
        if self.gram {
            let v = self.xc.transpose() * self.vecs.column(j);
            let n = v.norm();
            if n > 0.0 {
                v / n
            } else {
                v
            }
        } else {
            self.vecs.column(j).into_owned()
        }
    }
}

/// Sample matrix of patches `range` (class-local) of component `k` from the class's gathered
/// blocks (`[patch][comp][channel][view][texel]`): rows patch-major then view, columns
/// `channel * s^2 + texel`.
fn samples(
    blocks: &[f32],
    c: &Class,
    n_comp: usize,
    nv: usize,
    k: usize,
    range: std::ops::Range<usize>,
) -> DMatrix<f64> {
    let s2 = c.size * c.size;
    let block = nv * s2;
    let per_patch = n_comp * 3 * block;
    let d = 3 * s2;
    let rows = range.len() * nv;
    let p0 = range.start;
    DMatrix::from_fn(rows, d, |r, col| {
        let (p, v) = (p0 + r / nv, r % nv);
        let (ch, t) = (col / s2, col % s2);
        f64::from(blocks[p * per_patch + (k * 3 + ch) * block + v * s2 + t])
    })
}

/// Encodes `res` ([`super::encode`] with [`super::Codec::Pca`] or [`super::Codec::PcaClass`]).
pub fn encode(
    res: &Residual<'_>,
    params: &Table1Params,
    grouping: Grouping,
) -> Result<Encoded, Error> {
    let comps = res.components;
    let nv = comps[0].n_views;
    let n_comp = comps.len();
    let cl = classes(res.atlas);
    // Means per (class, patch, comp) and the units.
    let mut means: Vec<Vec<DVector<f64>>> = Vec::with_capacity(cl.len());
    let mut units: Vec<Unit> = Vec::new();
    for (ci, c) in cl.iter().enumerate() {
        let blocks = gather(res.atlas, c, comps);
        let d = 3 * c.size * c.size;
        let mut cm = vec![DVector::zeros(d); c.n_patches * n_comp];
        let class_units: Vec<(Unit, Means)> = groups(c, grouping)
            .into_iter()
            .flat_map(|g| (0..n_comp).map(move |k| (g.clone(), k)))
            .collect::<Vec<_>>()
            .into_par_iter()
            .map(|(g, k)| {
                let mut x = samples(&blocks, c, n_comp, nv, k, g.clone());
                let mut ms = Vec::with_capacity(g.len());
                for (i, p) in g.clone().enumerate().filter(|_| params.pca_means) {
                    let rows = x.rows(i * nv, nv);
                    let m: DVector<f64> = rows.row_mean().transpose();
                    for r in 0..nv {
                        for col in 0..d {
                            x[(i * nv + r, col)] -= m[col];
                        }
                    }
                    ms.push((p * n_comp + k, m));
                }
                let n = x.nrows();
                let gram = n <= d;
                let m = if gram {
                    &x * x.transpose()
                } else {
                    x.transpose() * &x
                };
                let (lambda, vecs) = top_eigen(m);
                // Centring removes one dimension per patch.
                let max_rank = if params.pca_means { n - g.len() } else { n }.min(d);
                let lambda = lambda.into_iter().take(max_rank).collect();
                (
                    Unit {
                        class: ci,
                        patches: g,
                        comp: k,
                        xc: x,
                        lambda,
                        vecs,
                        gram,
                    },
                    ms,
                )
            })
            .collect();
        for (u, ms) in class_units {
            for (i, m) in ms {
                cm[i] = m;
            }
            units.push(u);
        }
        means.push(cm);
    }
    // Rate–distortion: the numbers budget, means first, then components by lambda / cost.
    let total_values = (nv * res.atlas.texel_count * 3 * n_comp) as f64;
    let mean_numbers: usize = if params.pca_means {
        cl.iter()
            .map(|c| c.n_patches * n_comp * 3 * c.size * c.size)
            .sum()
    } else {
        0
    };
    let mut budget = params.keep / 100.0 * total_values - mean_numbers as f64;
    let mut cands: Vec<(f64, usize, usize, usize)> = Vec::new();
    for (ui, u) in units.iter().enumerate() {
        let d = 3 * cl[u.class].size * cl[u.class].size;
        let cost = d + u.patches.len() * nv;
        for (j, &l) in u.lambda.iter().enumerate() {
            if l > 0.0 {
                cands.push((l / cost as f64, ui, j, cost));
            }
        }
    }
    cands.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut ranks = vec![0usize; units.len()];
    let mut weakest = f64::INFINITY;
    let mut first_left = None;
    for &(_, ui, j, cost) in &cands {
        // Components of a unit are taken in order (their cost is equal, lambda descending).
        if j == ranks[ui] && cost as f64 <= budget {
            budget -= cost as f64;
            ranks[ui] += 1;
            weakest = weakest.min(units[ui].lambda[j] / units[ui].xc.nrows() as f64);
        } else if first_left.is_none() {
            first_left = Some(units[ui].lambda[j] / units[ui].xc.nrows() as f64);
        }
    }
    let reference = if weakest.is_finite() {
        weakest
    } else {
        first_left.unwrap_or(0.0)
    };
    // The RMS coefficient of the weakest kept component: its eigenvalue per sample.
    let step = (reference.sqrt() * params.step_ratio).max(f64::from(params.min_step)) as f32;
    let step64 = f64::from(step);
    // Quantize means, bases, then fit and quantize coefficients, unit by unit.
    struct Coded {
        basis_q: Vec<i32>,
        coeff_q: Vec<Vec<i32>>,
    }
    let mut mean_q: Vec<Vec<i32>> = Vec::with_capacity(cl.len());
    let mut mean_d: Vec<Vec<DVector<f64>>> = Vec::with_capacity(cl.len());
    for cm in &means {
        let mut qs = Vec::new();
        let mut ds = Vec::new();
        for m in cm {
            let (q, d) = quantize(m.as_slice(), step64);
            qs.extend(q);
            ds.push(DVector::from_vec(d));
        }
        mean_q.push(qs);
        mean_d.push(ds);
    }
    let coded: Vec<Coded> = units
        .par_iter()
        .zip(&ranks)
        .map(|(u, &r)| {
            let c = &cl[u.class];
            let d = 3 * c.size * c.size;
            let bstep = f64::from(params.basis_step) / (d as f64).sqrt();
            let mut basis_q = Vec::with_capacity(r * d);
            let mut b = DMatrix::zeros(d, r);
            for j in 0..r {
                let (q, v) = quantize(u.basis(j).as_slice(), bstep);
                basis_q.extend(q);
                b.set_column(j, &DVector::from_vec(v));
            }
            // Least squares against the quantized basis: (B^T B)^-1 B^T (x - m_q).
            let gram = b.transpose() * &b;
            let inv = gram
                .clone()
                .try_inverse()
                .unwrap_or_else(|| DMatrix::identity(r, r));
            let mut coeff_q = Vec::with_capacity(u.patches.len());
            for (i, p) in u.patches.clone().enumerate() {
                let m = &mean_d[u.class][p * n_comp + u.comp];
                let m_orig = &means[u.class][p * n_comp + u.comp];
                // Samples re-centred on the quantized mean: x - m_q = xc + (m - m_q).
                let shift = m_orig - m;
                let mut q = vec![0i32; r * nv];
                if r > 0 {
                    for v in 0..nv {
                        let x = u.xc.row(i * nv + v).transpose() + &shift;
                        let c = &inv * (b.transpose() * x);
                        for j in 0..r {
                            q[j * nv + v] = quantize_one(c[j], step64);
                        }
                    }
                }
                coeff_q.push(q);
            }
            Coded { basis_q, coeff_q }
        })
        .collect();
    // Streams per class.
    let mut w = ByteWriter::default();
    write_header(&mut w, nv, n_comp);
    w.f32(step);
    w.f32(params.basis_step);
    w.u8(u8::from(params.pca_means));
    write_classes(&mut w, &cl);
    let mut stored = 0usize;
    let mut ui = 0usize;
    for (ci, c) in cl.iter().enumerate() {
        let n_units = groups(c, grouping).len() * n_comp;
        let range = ui..ui + n_units;
        ui += n_units;
        let rank_q: Vec<i32> = ranks[range.clone()].iter().map(|&r| r as i32).collect();
        write_stream(&mut w, &flat_coder(&[1])?, &rank_q)?;
        if params.pca_means {
            write_stream(&mut w, &channel_coder(c.size)?, &mean_q[ci])?;
        }
        let basis: Vec<i32> = coded[range.clone()]
            .iter()
            .flat_map(|k| k.basis_q.iter().copied())
            .collect();
        write_stream(&mut w, &channel_coder(c.size)?, &basis)?;
        // Coefficients: patch-major, then component, then basis vector.
        let mut coeffs = Vec::new();
        for p in 0..c.n_patches {
            for k in 0..n_comp {
                let (u, i) = match grouping {
                    Grouping::Patch => (p * n_comp + k, 0),
                    Grouping::Class => (k, p),
                };
                coeffs.extend_from_slice(&coded[range.start + u].coeff_q[i]);
            }
        }
        write_stream(&mut w, &flat_coder(&[nv])?, &coeffs)?;
        if params.pca_means {
            stored += mean_q[ci].len();
        }
        stored += basis.len() + coeffs.len();
    }
    Ok(Encoded {
        bytes: w.0,
        stored,
        step,
        ranks: vec![ranks.iter().sum()],
    })
}

/// Decodes [`encode`]'s bytes.
pub fn decode(
    bytes: &[u8],
    input: &DecodeInput<'_>,
    grouping: Grouping,
) -> Result<Vec<TexelViews>, Error> {
    const WHAT: &str = "PCA residual section";
    let mut r = ByteReader::new(bytes, WHAT);
    let n_comp = read_header(&mut r, input, WHAT)?;
    let step = f64::from(read_step(&mut r, WHAT, "step")?);
    let basis_step = f64::from(read_step(&mut r, WHAT, "basis step")?);
    let with_means = match r.u8("means")? {
        0 => false,
        1 => true,
        x => return Err(Error::corrupt(format!("{WHAT}: means flag {x}"))),
    };
    let cl = read_classes(&mut r, input.atlas, WHAT)?;
    let nv = input.n_views;
    let mut comps: Vec<TexelViews> = (0..n_comp)
        .map(|_| TexelViews::zeros(nv, input.atlas.texel_count))
        .collect();
    for c in &cl {
        let gs = groups(c, grouping);
        let d = 3 * c.size * c.size;
        let s2 = c.size * c.size;
        let ranks = read_stream(&mut r, &flat_coder(&[1])?, gs.len() * n_comp, "ranks")?;
        // Rank of group g, component k; bounded by the group's sample count and d.
        let mut rank = vec![0usize; ranks.len()];
        for (gi, g) in gs.iter().enumerate() {
            for k in 0..n_comp {
                let x = ranks[gi * n_comp + k];
                let max = (g.len() * nv).min(d);
                if x < 0 || x as usize > max {
                    return Err(Error::corrupt(format!(
                        "{WHAT}: rank {x} for a group of {} samples of {d} values",
                        g.len() * nv
                    )));
                }
                rank[gi * n_comp + k] = x as usize;
            }
        }
        let means = if with_means {
            read_stream(
                &mut r,
                &channel_coder(c.size)?,
                c.n_patches * n_comp,
                "means",
            )?
        } else {
            vec![0; c.n_patches * n_comp * d]
        };
        let total_rank: usize = rank.iter().sum();
        let basis = read_stream(&mut r, &channel_coder(c.size)?, total_rank, "basis")?;
        let per_patch_coeffs: usize = gs
            .iter()
            .enumerate()
            .map(|(gi, g)| g.len() * (0..n_comp).map(|k| rank[gi * n_comp + k]).sum::<usize>())
            .sum();
        let coeffs = read_stream(
            &mut r,
            &flat_coder(&[nv])?,
            per_patch_coeffs,
            "coefficients",
        )?;
        // Basis offsets per unit (group-major, then component).
        let mut basis_off = vec![0usize; rank.len() + 1];
        for i in 0..rank.len() {
            basis_off[i + 1] = basis_off[i] + rank[i] * d;
        }
        let bstep = basis_step / (d as f64).sqrt();
        let block = nv * s2;
        let per_patch = n_comp * 3 * block;
        let mut blocks = vec![0.0f32; c.n_patches * per_patch];
        let mut co = 0usize;
        for p in 0..c.n_patches {
            let gi = gs.iter().position(|g| g.contains(&p)).unwrap_or(0);
            for k in 0..n_comp {
                let ui = gi * n_comp + k;
                let rk = rank[ui];
                let m = &means[(p * n_comp + k) * d..(p * n_comp + k + 1) * d];
                let b = &basis[basis_off[ui]..basis_off[ui + 1]];
                let cf = &coeffs[co..co + rk * nv];
                co += rk * nv;
                for v in 0..nv {
                    for e in 0..d {
                        let mut x = f64::from(m[e]) * step;
                        for j in 0..rk {
                            x += f64::from(cf[j * nv + v]) * step * f64::from(b[j * d + e]) * bstep;
                        }
                        let (ch, t) = (e / s2, e % s2);
                        blocks[p * per_patch + (k * 3 + ch) * block + v * s2 + t] = x as f32;
                    }
                }
            }
        }
        scatter(input.atlas, c, &blocks, &mut comps);
    }
    expect_end(&r, WHAT)?;
    Ok(comps)
}
