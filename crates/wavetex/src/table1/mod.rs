//! The paper's Table 1, measured: the residual codecs the paper compares the wavelet with, each
//! coding the *same* residual the wavelet codes (the components a build codes, after the same
//! model, on the same atlas texels, unobserved texel-views filled the same way) into bytes that
//! hold everything the decoder needs (bases, means, ranks, quantizer steps), and decoding from
//! those bytes alone.
//!
//! | codec | what it stores | module |
//! |---|---|---|
//! | [`Codec::Wavelet`] | the default surface transform (`crate::surface`, unchanged) | wrapped |
//! | [`Codec::WaveletPatches`] | the paper's per-patch 3-D DWT (`crate::residual`, unchanged) | wrapped |
//! | [`Codec::WaveletPaper`] | the same, in `eval` on a build in the paper's exact mode | wrapped |
//! | [`Codec::Pca`] | per patch (Eigen-Texture): mean, top eigenvectors, coefficients | [`pca`] |
//! | [`Codec::PcaClass`] | per patch mean, one basis per size class | [`pca`] |
//! | [`Codec::Tucker`] | N-mode SVD of (views x texels x colour): three factors and a core | [`tucker`] |
//! | [`Codec::TuckerClass`] | the same per patch size class | [`tucker`] |
//! | [`Codec::Dct`] | 3-D DCT per patch, the largest `keep`% coefficients (as the wavelet) | [`dct`] |
//! | [`Codec::Laplacian`] | Laplacian pyramid per patch sequence, the largest `keep`% | [`laplacian`] |
//!
//! The rate knob is [`Table1Params::keep`]: for the selection codecs (wavelets, DCT, Laplacian)
//! the percentage of transform coefficients kept; for the basis codecs (PCA, Tucker) the numbers
//! stored (basis entries, means, coefficients, core) as a percentage of the residual's values,
//! spent by rate–distortion (the ranks that capture the most energy for that count); above 100
//! is allowed there, since a full-rank basis costs more numbers than the data.
//!
//! All codecs but the wrapped wavelets work in the residual's orthonormal opponent colour basis
//! (`crate::residual`), so that their L2 error is the residual's. Every quantized integer is
//! entropy coded with [`CoeffCoder`] (context-adaptive binary range coding), and every stream is
//! length-prefixed; decoders check every count they read against the atlas, the expected view
//! count and [`Limits`] before allocating.

pub mod dct;
pub mod laplacian;
pub mod pca;
pub mod tucker;

use nalgebra::DMatrix;
use serde::Serialize;
use wavetex_codec::bytes::{ByteReader, ByteWriter};
use wavetex_codec::coeff::CoeffCoder;
use wavetex_codec::Limits;
use wavetex_geometry::Atlas;

use crate::model::decode_estimate;
use crate::residual::{
    classes, decode_residual, encode_residual, Class, ResidualParams, TexelViews,
};
use crate::surface::{decode_surface, encode_surface_observed, SurfaceParams};
use crate::Error;

/// One of the compared residual codecs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Codec {
    /// The default wavelet codec (surface layout), exactly as `build` codes it.
    Wavelet,
    /// The paper's layout: one 3-D DWT block per patch (`--layout patches`), on the same residual
    /// as the others.
    WaveletPatches,
    /// The paper's exact mode: [`Codec::WaveletPatches`] on the components coded separately.
    /// `eval` gives it a build of its own (per-triangle patches for the parameter maps too,
    /// diffuse and specular residuals); [`encode`] codes whatever components it is given, as
    /// [`Codec::WaveletPatches`] does.
    WaveletPaper,
    /// PCA per patch (Eigen-Texture).
    Pca,
    /// PCA with one basis per patch size class.
    PcaClass,
    /// Tucker / N-mode SVD over (views x texels x colour), global.
    Tucker,
    /// Tucker, one tensor per patch size class.
    TuckerClass,
    /// 3-D DCT per patch.
    Dct,
    /// Laplacian pyramid per patch sequence.
    Laplacian,
}

impl Codec {
    /// Every codec, in the order the report lists them.
    pub const ALL: [Codec; 9] = [
        Codec::Wavelet,
        Codec::WaveletPatches,
        Codec::WaveletPaper,
        Codec::Pca,
        Codec::PcaClass,
        Codec::Tucker,
        Codec::TuckerClass,
        Codec::Dct,
        Codec::Laplacian,
    ];

    /// The codec's name on the command line and in the report.
    pub fn name(self) -> &'static str {
        match self {
            Codec::Wavelet => "wavelet",
            Codec::WaveletPatches => "wavelet-patches",
            Codec::WaveletPaper => "wavelet-paper",
            Codec::Pca => "pca",
            Codec::PcaClass => "pca-class",
            Codec::Tucker => "tucker",
            Codec::TuckerClass => "tucker-class",
            Codec::Dct => "dct",
            Codec::Laplacian => "laplacian",
        }
    }

    /// Parses one name ([`Codec::name`]).
    pub fn parse(name: &str) -> Result<Codec, Error> {
        Codec::ALL
            .into_iter()
            .find(|c| c.name() == name.trim())
            .ok_or_else(|| {
                let names: Vec<&str> = Codec::ALL.iter().map(|c| c.name()).collect();
                Error::option(
                    "--codec",
                    format!("unknown codec {name:?} (one of {})", names.join(", ")),
                )
            })
    }

    /// Parses a comma-separated list, without duplicates, in the order given.
    pub fn parse_list(list: &str) -> Result<Vec<Codec>, Error> {
        let mut out = Vec::new();
        for name in list.split(',').filter(|s| !s.trim().is_empty()) {
            let c = Codec::parse(name)?;
            if !out.contains(&c) {
                out.push(c);
            }
        }
        if out.is_empty() {
            return Err(Error::option("--codec", "no codec named"));
        }
        Ok(out)
    }

    /// Whether the codec stores bases (its `keep` counts stored numbers, not coefficients).
    pub fn stores_bases(self) -> bool {
        matches!(
            self,
            Codec::Pca | Codec::PcaClass | Codec::Tucker | Codec::TuckerClass
        )
    }
}

impl std::fmt::Display for Codec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Options of [`encode`]; `Default` matches `BuildParams::default()` where the two overlap.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1Params {
    /// The rate knob (see the module documentation), in percent.
    pub keep: f64,
    /// Coefficient quantizer step relative to each codec's threshold (the selection threshold for
    /// the selection codecs, the RMS coefficient of the weakest kept component for the basis
    /// codecs).
    pub step_ratio: f64,
    /// Smallest coefficient quantizer step (linear radiance units).
    pub min_step: f32,
    /// Quantizer step of a unit basis vector's entries, times the square root of its length
    /// (so every basis vector is stored to the same relative precision). Coarse by default:
    /// the coefficients are refitted to the quantized basis, and on spot-36 (keep 2) going from
    /// 1/64 to 1 cut PCA's section from 21.3 to 8.5 KB and Tucker's from 36.3 to 7.7 KB for
    /// +1.3% and +2.1% residual RMSE (`docs/TABLE1.md`).
    pub basis_step: f32,
    /// Wavelet of the wrapped wavelet codecs.
    pub wavelet: String,
    /// Grid bits of the surface layout ([`SurfaceParams::grid_bits`]).
    pub grid_bits: u32,
    /// Rounding offset of the surface layout's quantizer ([`SurfaceParams::rounding`]).
    pub rounding: f32,
    /// The surface layout's rate-distortion optimized quantization ([`SurfaceParams::rdo_lambda`];
    /// 0: the wrapped wavelet codec stores exactly the `keep`% largest coefficients, as the
    /// paper's Table 1 compares codecs by the values they store).
    pub rdo_lambda: f64,
    /// Passes of the surface layout's refill of unobserved texel-views
    /// ([`SurfaceParams::fill_passes`]; with [`Residual::kept`] only).
    pub fill_passes: usize,
    /// PCA: centre each patch's samples on its mean over the views and store the means
    /// (`false`, the default: an uncentred expansion, whose first eigenvector plays the mean's
    /// part and competes for the budget like the others; measured better at low rates, where the
    /// means alone would cost `1 / views` of the values).
    pub pca_means: bool,
    /// Most pyramid / wavelet levels along the view axis.
    pub max_view_levels: usize,
    /// Most pyramid levels along each patch axis.
    pub max_spatial_levels: usize,
}

impl Default for Table1Params {
    fn default() -> Self {
        let s = SurfaceParams::default();
        Self {
            keep: 2.0,
            step_ratio: 1.0,
            min_step: 1e-4,
            basis_step: 1.0,
            wavelet: s.wavelet,
            grid_bits: s.grid_bits,
            rounding: s.rounding,
            rdo_lambda: s.rdo_lambda,
            fill_passes: s.fill_passes,
            pca_means: false,
            max_view_levels: 3,
            max_spatial_levels: 2,
        }
    }
}

impl Table1Params {
    /// The options of a build with `build` at its keep.
    pub fn from_build(build: &crate::BuildParams) -> Self {
        Self {
            keep: build.keep,
            step_ratio: build.step_ratio,
            wavelet: build.wavelet.clone(),
            grid_bits: build.surface_grid_bits,
            rounding: build.residual_rounding,
            rdo_lambda: build.rdo_lambda,
            fill_passes: build.fill_passes,
            ..Self::default()
        }
    }
}

/// What every codec codes: residual components (1 or 2, same shape, unobserved texel-views
/// already filled) on the texels of `atlas`.
#[derive(Debug, Clone, Copy)]
pub struct Residual<'a> {
    /// The atlas.
    pub atlas: &'a Atlas,
    /// The components.
    pub components: &'a [TexelViews],
    /// Surface-transform weights (`crate::surface::surface_weights`; [`Codec::Wavelet`] only).
    pub surface_weights: &'a [f32],
    /// The texel-views whose values must be coded ([`coded_kept`]; [`Codec::Wavelet`] refills the
    /// others as a build does, `None`: every texel-view counts).
    pub kept: Option<&'a [bool]>,
}

/// What a decoder knows besides the codec's bytes (all of it from the model's other sections).
#[derive(Debug, Clone, Copy)]
pub struct DecodeInput<'a> {
    /// The atlas (rebuilt from the mesh and the atlas section).
    pub atlas: &'a Atlas,
    /// Captured views (from the conditions section).
    pub n_views: usize,
    /// Surface-transform weights (from the camera centres; [`Codec::Wavelet`] only).
    pub surface_weights: &'a [f32],
    /// Wavelet name (from the metadata; the wrapped wavelet codecs only).
    pub wavelet: &'a str,
    /// Memory budget of the decode.
    pub limits: Limits,
}

/// The output of [`encode`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Encoded {
    /// The codec's section: everything its decoder needs.
    #[serde(skip)]
    pub bytes: Vec<u8>,
    /// Numbers stored (nonzero coefficients for selection codecs; basis entries, means,
    /// coefficients and core entries for basis codecs).
    pub stored: usize,
    /// The coefficient quantizer step.
    pub step: f32,
    /// The ranks chosen (basis codecs; per unit for PCA: their sum), empty for the others.
    pub ranks: Vec<usize>,
}

/// Encodes `res` with `codec` at `params`.
pub fn encode(codec: Codec, res: &Residual<'_>, params: &Table1Params) -> Result<Encoded, Error> {
    check_components(res.atlas, res.components)?;
    let refs: Vec<&TexelViews> = res.components.iter().collect();
    match codec {
        Codec::Wavelet => {
            let (bytes, st) = encode_surface_observed(
                res.atlas,
                &refs,
                res.surface_weights,
                res.kept,
                &SurfaceParams {
                    wavelet: params.wavelet.clone(),
                    keep_percent: params.keep.min(100.0),
                    step_ratio: params.step_ratio,
                    grid_bits: params.grid_bits,
                    rounding: params.rounding,
                    max_view_levels: params.max_view_levels,
                    min_step: params.min_step,
                    rdo_lambda: params.rdo_lambda,
                    sibling_contexts: true,
                    fill_passes: params.fill_passes,
                    ..SurfaceParams::default()
                },
            )?;
            Ok(Encoded {
                bytes,
                stored: st.kept,
                step: st.step,
                ranks: Vec::new(),
            })
        }
        Codec::WaveletPatches | Codec::WaveletPaper => {
            let (bytes, st) = encode_residual(
                res.atlas,
                &refs,
                &ResidualParams {
                    wavelet: params.wavelet.clone(),
                    keep_percent: params.keep.min(100.0),
                    step_ratio: params.step_ratio,
                    max_view_levels: params.max_view_levels,
                    max_spatial_levels: params.max_spatial_levels,
                    min_step: params.min_step,
                },
            )?;
            Ok(Encoded {
                bytes,
                stored: st.kept,
                step: st.step,
                ranks: Vec::new(),
            })
        }
        Codec::Pca => pca::encode(res, params, pca::Grouping::Patch),
        Codec::PcaClass => pca::encode(res, params, pca::Grouping::Class),
        Codec::Tucker => tucker::encode(res, params, false),
        Codec::TuckerClass => tucker::encode(res, params, true),
        Codec::Dct => dct::encode(res, params),
        Codec::Laplacian => laplacian::encode(res, params),
    }
}

/// Decodes the bytes [`encode`] wrote with `codec`, from them and `input` alone.
pub fn decode(
    codec: Codec,
    bytes: &[u8],
    input: &DecodeInput<'_>,
) -> Result<Vec<TexelViews>, Error> {
    match codec {
        Codec::Wavelet => {
            check_budget(input, 2)?;
            decode_surface(
                input.atlas,
                bytes,
                input.surface_weights,
                input.wavelet,
                input.n_views,
            )
        }
        Codec::WaveletPatches | Codec::WaveletPaper => {
            check_budget(input, 2)?;
            decode_residual(input.atlas, bytes, input.wavelet, input.n_views)
        }
        Codec::Pca => pca::decode(bytes, input, pca::Grouping::Patch),
        Codec::PcaClass => pca::decode(bytes, input, pca::Grouping::Class),
        Codec::Tucker => tucker::decode(bytes, input, false),
        Codec::TuckerClass => tucker::decode(bytes, input, true),
        Codec::Dct => dct::decode(bytes, input),
        Codec::Laplacian => laplacian::decode(bytes, input),
    }
}

fn check_components(atlas: &Atlas, comps: &[TexelViews]) -> Result<(), Error> {
    let bad = |m: String| Error::option("table1 residual", m);
    if !(1..=2).contains(&comps.len()) {
        return Err(bad(format!("{} components (expected 1 or 2)", comps.len())));
    }
    let nv = comps[0].n_views;
    if nv == 0 {
        return Err(bad("no views".into()));
    }
    for c in comps {
        if c.n_views != nv || c.n_texels != atlas.texel_count || c.data.len() != nv * c.n_texels {
            return Err(bad(format!(
                "a component of {} views x {} texels ({} values), expected {nv} x {}",
                c.n_views,
                c.n_texels,
                c.data.len(),
                atlas.texel_count
            )));
        }
    }
    Ok(())
}

/// Refuses a decode of `n_comp` components whose estimated peak exceeds `input.limits`.
fn check_budget(input: &DecodeInput<'_>, n_comp: usize) -> Result<(), Error> {
    Limits::check_count(
        "table1 residual: views",
        input.n_views as u64,
        input.limits.max_views,
        "max_views",
    )?;
    input.limits.check(
        "table1 residual section",
        decode_estimate(
            input.atlas.texel_count as u64,
            input.n_views as u64,
            n_comp as u64,
        ),
    )?;
    Ok(())
}

/// The header every codec of this module starts with: `u32 n_views`, `u8 components`.
fn write_header(w: &mut ByteWriter, nv: usize, n_comp: usize) {
    w.u32(nv as u32);
    w.u8(n_comp as u8);
}

/// Reads and checks [`write_header`]'s fields; returns the component count.
fn read_header(
    r: &mut ByteReader<'_>,
    input: &DecodeInput<'_>,
    what: &str,
) -> Result<usize, Error> {
    let nv = r.u32("views")? as usize;
    let n_comp = r.u8("components")? as usize;
    if nv != input.n_views {
        return Err(Error::corrupt(format!(
            "{what}: {nv} views, the model has {}",
            input.n_views
        )));
    }
    if !(1..=2).contains(&n_comp) {
        return Err(Error::corrupt(format!(
            "{what}: {n_comp} components (expected 1 or 2)"
        )));
    }
    check_budget(input, n_comp)?;
    Ok(n_comp)
}

/// Reads a quantizer step: finite and positive.
fn read_step(r: &mut ByteReader<'_>, what: &str, field: &str) -> Result<f32, Error> {
    let s = r.f32(field)?;
    if !(s.is_finite() && s > 0.0) {
        return Err(Error::corrupt(format!("{what}: {field} {s}")));
    }
    Ok(s)
}

/// Entropy codes `q` (blocks of `coder`'s shape) as `u32 length` + the coder's stream.
fn write_stream(w: &mut ByteWriter, coder: &CoeffCoder, q: &[i32]) -> Result<(), Error> {
    let bytes = coder.encode(q)?;
    w.u32(bytes.len() as u32);
    w.bytes(&bytes);
    Ok(())
}

/// Reads a stream of [`write_stream`] holding `n_blocks` blocks.
fn read_stream(
    r: &mut ByteReader<'_>,
    coder: &CoeffCoder,
    n_blocks: usize,
    field: &str,
) -> Result<Vec<i32>, Error> {
    let len = r.u32(field)? as usize;
    let data = r.take(len, field)?;
    if n_blocks == 0 {
        return Ok(Vec::new());
    }
    Ok(coder.decode(data, n_blocks)?)
}

/// A coder for blocks of `shape` whose positions all lie in one band.
fn flat_coder(shape: &[usize]) -> Result<CoeffCoder, Error> {
    let n: usize = shape.iter().product();
    Ok(CoeffCoder::new(shape, &vec![0u8; n])?)
}

/// A coder for blocks of `shape` whose band is the index along the first axis (capped at 255).
fn row_band_coder(shape: &[usize]) -> Result<CoeffCoder, Error> {
    let rows = shape[0];
    let per_row: usize = shape[1..].iter().product();
    let map: Vec<u8> = (0..rows * per_row)
        .map(|i| (i / per_row).min(255) as u8)
        .collect();
    Ok(CoeffCoder::new(shape, &map)?)
}

/// Eigen-decomposition of a symmetric matrix, eigenvalues descending (negative ones, from
/// rounding, clamped to 0) with their unit eigenvectors as columns (nalgebra's
/// `SymmetricEigen`; ties keep nalgebra's order, which is deterministic).
fn top_eigen(m: DMatrix<f64>) -> (Vec<f64>, DMatrix<f64>) {
    let n = m.nrows();
    let e = nalgebra::SymmetricEigen::new(m);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| {
        e.eigenvalues[b]
            .total_cmp(&e.eigenvalues[a])
            .then(a.cmp(&b))
    });
    let vals = order.iter().map(|&i| e.eigenvalues[i].max(0.0)).collect();
    let vecs = DMatrix::from_fn(n, n, |r, c| e.eigenvectors[(r, order[c])]);
    (vals, vecs)
}

/// Quantizes one value with `step` (round to nearest, clamped to the coder's range).
fn quantize_one(x: f64, step: f64) -> i32 {
    let m = (x / step).round();
    let lim = f64::from(wavetex_codec::quant::MAX_INDEX);
    if m.is_finite() {
        m.clamp(-lim, lim) as i32
    } else {
        0
    }
}

/// Quantizes `v` with `step` (round to nearest), returning indices and the dequantized values.
fn quantize(v: &[f64], step: f64) -> (Vec<i32>, Vec<f64>) {
    let q: Vec<i32> = v.iter().map(|&x| quantize_one(x, step)).collect();
    let d = q.iter().map(|&i| f64::from(i) * step).collect();
    (q, d)
}

/// The blocks of one class, in the opponent basis: `[patch][component][channel][view][row][col]`
/// (the layout `crate::residual` uses).
fn gather(atlas: &Atlas, class: &Class, comps: &[TexelViews]) -> Vec<f32> {
    let refs: Vec<&TexelViews> = comps.iter().collect();
    crate::residual::gather_class(atlas, class, &refs)
}

/// The inverse of [`gather`].
fn scatter(atlas: &Atlas, class: &Class, blocks: &[f32], comps: &mut [TexelViews]) {
    crate::residual::scatter_class(atlas, class, blocks, comps)
}

/// Refuses bytes left after a section's last stream.
fn expect_end(r: &ByteReader<'_>, what: &str) -> Result<(), Error> {
    match r.remaining() {
        0 => Ok(()),
        n => Err(Error::corrupt(format!("{what}: {n} trailing bytes"))),
    }
}

/// Reads the class table `u32 count`, per class `u32 size`, `u32 patches` and checks it against
/// the atlas.
fn read_classes(r: &mut ByteReader<'_>, atlas: &Atlas, what: &str) -> Result<Vec<Class>, Error> {
    let n = r.u32("class count")? as usize;
    let cl = classes(atlas);
    if n != cl.len() {
        return Err(Error::corrupt(format!(
            "{what}: {n} size classes, the atlas has {}",
            cl.len()
        )));
    }
    for c in &cl {
        let size = r.u32("class size")? as usize;
        let np = r.u32("class patches")? as usize;
        if size != c.size || np != c.n_patches {
            return Err(Error::corrupt(format!(
                "{what}: class of size {size} x {np} patches, the atlas has {} x {}",
                c.size, c.n_patches
            )));
        }
    }
    Ok(cl)
}

fn write_classes(w: &mut ByteWriter, cl: &[Class]) {
    w.u32(cl.len() as u32);
    for c in cl {
        w.u32(c.size as u32);
        w.u32(c.n_patches as u32);
    }
}

/// Squared error of `dec` against `enc` over the texel-views where `weight > 0`, and the number
/// of values compared (for tests and the eval's residual figures).
pub fn squared_error(dec: &TexelViews, enc: &TexelViews, weight: Option<&[f32]>) -> (f64, usize) {
    let (mut se, mut n) = (0.0f64, 0usize);
    for (i, (a, b)) in dec.data.iter().zip(&enc.data).enumerate() {
        if weight.is_some_and(|w| w[i] <= 0.0) {
            continue;
        }
        for c in 0..3 {
            let d = f64::from(a[c] - b[c]);
            se += d * d;
        }
        n += 3;
    }
    (se, n)
}

/// The residual components exactly as `build` hands them to its wavelet coder: the build's
/// residual with unobserved texel-views filled along the view axis (circularly for a full
/// turntable turn), see `crate::build::code_residual`.
pub fn coded_residual(capture: &wavetex_capture::Capture, built: &crate::Built) -> Vec<TexelViews> {
    let circular = crate::build::is_full_turn(capture);
    let mut filled = built.encoder.residual.clone();
    for r in &mut filled {
        crate::build::fill_unobserved(r, &built.encoder.weight, circular);
    }
    filled
}

/// The texel-views of `built` whose residual its build coded as they are (observed, or within
/// `reach` views of an observed one: `crate::build::refill_kept`); the surface codec refills
/// the others.
pub fn coded_kept(
    capture: &wavetex_capture::Capture,
    built: &crate::Built,
    reach: usize,
) -> Vec<bool> {
    let enc = &built.encoder;
    crate::build::refill_kept(
        &enc.weight,
        enc.diffuse.n_views,
        reach,
        crate::build::is_full_turn(capture),
    )
}

/// The unwrapped photographs themselves as one component (diffuse + specular per texel-view,
/// unobserved ones filled as [`coded_residual`] fills): what `eval --raw` codes without a model,
/// as Eigen-Texture does.
pub fn raw_components(capture: &wavetex_capture::Capture, built: &crate::Built) -> Vec<TexelViews> {
    let enc = &built.encoder;
    let mut sum = enc.diffuse.clone();
    for (a, b) in sum.data.iter_mut().zip(&enc.specular.data) {
        for c in 0..3 {
            a[c] += b[c];
        }
    }
    crate::build::fill_unobserved(&mut sum, &enc.weight, crate::build::is_full_turn(capture));
    vec![sum]
}

/// The surface-transform weights of `model`, from its camera centres (what its decoder uses).
pub fn model_surface_weights(model: &crate::Model) -> Vec<f32> {
    let centers: Vec<_> = model.conditions.iter().map(|c| c.camera_center).collect();
    crate::surface::surface_weights(&model.atlas, &centers)
}

/// The bytes of the `.wtex` file `file` with its residual section replaced by `section` (the
/// codec's) and the codec named in the metadata summary (`residual_codec`): the file a user of
/// that codec would store.
pub fn file_with_residual(file: &[u8], codec: Codec, section: Vec<u8>) -> Result<Vec<u8>, Error> {
    replace_residual(file, codec, section, false)
}

/// [`file_with_residual`] without the parameter maps (`PARM`): the file of a codec that codes
/// the images themselves (`eval --raw`); its size is what such a user stores.
pub fn raw_file(file: &[u8], codec: Codec, section: Vec<u8>) -> Result<Vec<u8>, Error> {
    replace_residual(file, codec, section, true)
}

fn replace_residual(
    file: &[u8],
    codec: Codec,
    section: Vec<u8>,
    drop_params: bool,
) -> Result<Vec<u8>, Error> {
    use crate::model::tags;
    use wavetex_codec::container::{Container, META};
    let mut c = Container::from_bytes(file)?;
    if drop_params {
        c.sections.retain(|s| s.tag != tags::PARAMS);
    }
    let mut meta = c.meta()?;
    if let Some(s) = meta.get_mut("summary").and_then(|s| s.as_object_mut()) {
        s.insert("residual_codec".into(), codec.name().into());
    }
    let meta_bytes = serde_json::to_vec(&meta).map_err(|e| Error::encode("META", e.to_string()))?;
    let mut section = Some(section);
    for s in &mut c.sections {
        if s.tag == META {
            s.data = meta_bytes.clone();
        } else if s.tag == tags::RESIDUAL {
            if let Some(d) = section.take() {
                s.data = d;
            }
        }
    }
    if section.is_some() {
        return Err(Error::corrupt("model file: no RESD section"));
    }
    Ok(c.to_bytes()?)
}
