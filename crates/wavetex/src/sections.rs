//! The model file's sections besides the residual: `MESH` (the codec's mesh stream), `ATLS` (the
//! atlas layout), `COND` (the captured conditions the residual belongs to) and `PARM` (the
//! reflectance parameter maps, coded lossily per patch with the wavelet machinery).
//!
//! Every decoder here checks sizes against what it read before allocating, and reports a
//! [`wavetex_codec::CodecError`] naming the section.

use nalgebra::{Point3, Unit, Vector3};
use wavetex_codec::container::{compress, decompress_bounded};
use wavetex_codec::image::{ImageCodec, ImageParams};
use wavetex_codec::rc::{Context, Decoder, Encoder};
use wavetex_codec::Limits;
use wavetex_geometry::{Atlas, AtlasLayout, Light, Mesh, Pairing, PatchLayout, TriangleClasses};
use wavetex_reflectance::{Parameters, TexelStatus};
use wavetex_render::Condition;

use crate::residual::{classes, dyadic_levels};
use crate::Error;
use wavetex_codec::bytes::ByteReader;

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

fn get_varint(r: &mut ByteReader<'_>) -> Result<u64, Error> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let b = r.u8("")?;
        v |= u64::from(b & 0x7f) << shift;
        if b & 0x80 == 0 {
            return Ok(v);
        }
    }
    Err(Error::corrupt("atlas section: varint longer than 64 bits"))
}

/// Codes the atlas layout: per run of equal patch sizes `(size, count)`, then per patch the
/// gap to the previous `A` triangle and how to find `B` (0..=2: across that edge of `A`;
/// 3: none; 4: explicit index follows). zstd on top. The stream has no corner rule, so it holds
/// [`Pairing::Neighbours`] layouts only (the writer emits [`encode_atlas_classes`]).
pub fn encode_atlas(mesh: &Mesh, layout: &AtlasLayout) -> Result<Vec<u8>, Error> {
    if layout.pairing != Pairing::Neighbours {
        return Err(Error::option(
            "atlas",
            "the run-coded atlas stream holds neighbour-paired layouts only; code the classes",
        ));
    }
    let nbrs = mesh.triangle_neighbors();
    let mut raw = Vec::new();
    let mut runs: Vec<(u32, u64)> = Vec::new();
    for p in &layout.patches {
        match runs.last_mut() {
            Some((s, n)) if *s == p.size => *n += 1,
            _ => runs.push((p.size, 1)),
        }
    }
    put_varint(&mut raw, runs.len() as u64);
    for (s, n) in &runs {
        put_varint(&mut raw, u64::from(*s));
        put_varint(&mut raw, *n);
    }
    let mut prev: i64 = -1;
    let mut prev_size = 0;
    for p in &layout.patches {
        if p.size != prev_size {
            prev = -1;
            prev_size = p.size;
        }
        let a = i64::from(p.tri_a);
        // Zig-zag the gap: patches are sorted by A within a size, but keep it general.
        let gap = a - prev - 1;
        put_varint(&mut raw, ((gap << 1) ^ (gap >> 63)) as u64);
        prev = a;
        let code = if p.tri_b == u32::MAX {
            3
        } else {
            match nbrs
                .get(p.tri_a as usize)
                .and_then(|n| n.iter().position(|&x| x == p.tri_b))
            {
                Some(k) => k as u64,
                None => 4,
            }
        };
        put_varint(&mut raw, code);
        if code == 4 {
            put_varint(&mut raw, u64::from(p.tri_b));
        }
    }
    Ok(compress(&raw)?)
}

/// Decodes and validates an atlas layout for `mesh` with the default [`Limits`]
/// ([`decode_atlas_with`]).
pub fn decode_atlas(mesh: &Mesh, data: &[u8], expected_texels: usize) -> Result<Atlas, Error> {
    decode_atlas_with(mesh, data, expected_texels, &Limits::default())
}

/// Decodes and validates an atlas layout for `mesh`. Its texel count, summed over the size runs
/// before any patch is read, must be `expected_texels` (from the metadata, whose memory the
/// caller has reserved) and at most `limits.max_texels`; the raw layout may not decompress to more
/// than the mesh's triangles justify.
pub fn decode_atlas_with(
    mesh: &Mesh,
    data: &[u8],
    expected_texels: usize,
    limits: &Limits,
) -> Result<Atlas, Error> {
    match data.first() {
        Some(&ATLAS_CLASSES) => decode_atlas_classes(
            mesh,
            &data[1..],
            Pairing::Neighbours,
            expected_texels,
            limits,
        ),
        Some(&ATLAS_CLASSES_SHAPE) => {
            decode_atlas_classes(mesh, &data[1..], Pairing::Shape, expected_texels, limits)
        }
        _ => decode_atlas_runs(mesh, data, expected_texels, limits),
    }
}

/// First byte of a class-coded atlas stream ([`encode_atlas_classes`]) paired by
/// [`Pairing::Neighbours`]; a run-coded stream ([`encode_atlas`]) is a zstd frame, whose first
/// byte is `0x28`.
pub const ATLAS_CLASSES: u8 = 2;
/// First byte of a class-coded atlas stream paired by [`Pairing::Shape`] (what the writer emits).
pub const ATLAS_CLASSES_SHAPE: u8 = 3;
/// Largest contexts index of the class coder's distance bins.
const CLASS_DIST_CTX: usize = 6;

/// Per triangle the class of its most recently coded neighbour (the largest index below it), or
/// `None`: the class coder's prediction, available to the decoder in the same order.
fn class_prediction(nbrs: &[[u32; 3]], class_of: &[u8], t: usize) -> Option<u8> {
    nbrs[t]
        .iter()
        .filter(|&&n| n != u32::MAX && (n as usize) < t)
        .max()
        .map(|&n| class_of[n as usize])
}

/// Adaptive contexts of the class coder: per predicted class (or none) an "equal" bin, a
/// direction bin and distance bins.
struct ClassContexts {
    ctx: Vec<[Context; 2 + CLASS_DIST_CTX]>,
}

impl ClassContexts {
    fn new(n_sizes: usize) -> Self {
        ClassContexts {
            ctx: vec![[Context::new(); 2 + CLASS_DIST_CTX]; n_sizes + 1],
        }
    }
}

/// Codes the atlas as its triangles' size classes (`wavetex_geometry::atlas::pair_layout` rebuilds
/// the pairing from them): `u8 3` ([`Pairing::Shape`]; `2` for [`Pairing::Neighbours`]), varint
/// class count, varint sizes, then per triangle in index
/// order its class, range-coded against the class of its most recently coded neighbour (equal?
/// larger? then the distance in unary). A layout is about 1 bit per triangle instead of the run
/// coder's 3 (spot-36: ATLS 2,227 -> see docs/RESULTS.md).
pub fn encode_atlas_classes(mesh: &Mesh, tc: &TriangleClasses) -> Result<Vec<u8>, Error> {
    Atlas::check_classes(mesh, tc)?;
    let n = tc.sizes.len();
    let nbrs = mesh.triangle_neighbors();
    let mut out = vec![match tc.pairing {
        Pairing::Neighbours => ATLAS_CLASSES,
        Pairing::Shape => ATLAS_CLASSES_SHAPE,
    }];
    put_varint(&mut out, n as u64);
    for &s in &tc.sizes {
        put_varint(&mut out, u64::from(s));
    }
    let mut cx = ClassContexts::new(n);
    let mut enc = Encoder::new();
    for (t, &c) in tc.class_of.iter().enumerate() {
        let pred = class_prediction(&nbrs, &tc.class_of, t);
        let ctx = &mut cx.ctx[pred.map_or(n, usize::from)];
        match pred {
            Some(p) => {
                enc.bit(&mut ctx[0], c == p);
                if c != p {
                    enc.bit(&mut ctx[1], c > p);
                    let (dist, room) = if c > p {
                        (c - p - 1, n as u8 - 1 - p - 1)
                    } else {
                        (p - c - 1, p - 1)
                    };
                    unary(&mut enc, ctx, dist, room);
                }
            }
            None => unary(&mut enc, ctx, c, n as u8 - 1),
        }
    }
    out.extend_from_slice(&enc.finish());
    Ok(out)
}

/// `v` in unary over at most `room` bins (no terminator when `v == room`), bins from index 2.
fn unary(enc: &mut Encoder, ctx: &mut [Context], v: u8, room: u8) {
    for k in 0..room {
        let more = k < v;
        enc.bit(&mut ctx[2 + usize::from(k).min(CLASS_DIST_CTX - 1)], more);
        if !more {
            break;
        }
    }
}

fn read_unary(dec: &mut Decoder<'_>, ctx: &mut [Context], room: u8) -> u8 {
    let mut v = 0u8;
    while v < room && dec.bit(&mut ctx[2 + usize::from(v).min(CLASS_DIST_CTX - 1)]) {
        v += 1;
    }
    v
}

/// Decodes a class-coded atlas ([`encode_atlas_classes`], without its first byte, which told
/// `pairing`); the paired layout's texel count is checked against `limits.max_texels` and the
/// metadata before the atlas is built.
fn decode_atlas_classes(
    mesh: &Mesh,
    data: &[u8],
    pairing: Pairing,
    expected_texels: usize,
    limits: &Limits,
) -> Result<Atlas, Error> {
    let nt = mesh.triangles.len();
    let mut r = ByteReader::new(data, "atlas section");
    let n = get_varint(&mut r)? as usize;
    if n == 0 || n > usize::from(u8::MAX) {
        return Err(Error::corrupt(format!("atlas section: {n} size classes")));
    }
    let mut sizes = Vec::with_capacity(n);
    for _ in 0..n {
        let s = get_varint(&mut r)?;
        if s == 0 || s > u64::from(wavetex_geometry::atlas::MAX_PATCH_SIZE) {
            return Err(Error::corrupt(format!("atlas section: class size {s}")));
        }
        sizes.push(s as u32);
    }
    let nbrs = mesh.triangle_neighbors();
    let mut dec = Decoder::new(&data[r.position()..]);
    let mut cx = ClassContexts::new(n);
    let mut class_of = vec![0u8; nt];
    for t in 0..nt {
        let pred = class_prediction(&nbrs, &class_of, t);
        let ctx = &mut cx.ctx[pred.map_or(n, usize::from)];
        class_of[t] = match pred {
            Some(p) => {
                if dec.bit(&mut ctx[0]) {
                    p
                } else if dec.bit(&mut ctx[1]) {
                    p + 1 + read_unary(&mut dec, ctx, (n as u8).saturating_sub(p + 2))
                } else {
                    p.saturating_sub(1 + read_unary(&mut dec, ctx, p.saturating_sub(1)))
                }
            }
            None => read_unary(&mut dec, ctx, n as u8 - 1),
        };
        // A corrupt stream can ask for a step past either end: refused, never wrapped.
        if usize::from(class_of[t]) >= n {
            return Err(Error::corrupt(format!(
                "atlas section: triangle {t} has class {} of {n}",
                class_of[t]
            )));
        }
        if dec.overrun() > 8 {
            return Err(Error::corrupt("atlas section: class stream truncated"));
        }
    }
    let tc = TriangleClasses {
        sizes,
        class_of,
        pairing,
    };
    Atlas::check_classes(mesh, &tc)?;
    let layout = wavetex_geometry::atlas::pair_layout(mesh, &tc);
    let texels = layout
        .patches
        .iter()
        .map(|p| u64::from(p.size) * u64::from(p.size))
        .sum::<u64>();
    check_atlas_texels(texels, expected_texels, limits)?;
    Ok(Atlas::from_classes(mesh, &tc)?)
}

/// An atlas's texel count against the caller's limit and the metadata, before it is built.
fn check_atlas_texels(texels: u64, expected_texels: usize, limits: &Limits) -> Result<(), Error> {
    Limits::check_count(
        "atlas section: texels",
        texels,
        limits.max_texels,
        "max_texels",
    )?;
    if texels != expected_texels as u64 {
        return Err(Error::corrupt(format!(
            "atlas section: {texels} texels, the metadata says {expected_texels}"
        )));
    }
    Ok(())
}

/// Decodes a run-coded atlas ([`encode_atlas`]).
fn decode_atlas_runs(
    mesh: &Mesh,
    data: &[u8],
    expected_texels: usize,
    limits: &Limits,
) -> Result<Atlas, Error> {
    let nt = mesh.triangles.len();
    // Each patch costs at most 24 bytes raw (the varints of its gap, partner code and partner);
    // a mesh has at most `nt` patches. `nt` triangles were decoded within the caller's budget,
    // at more bytes each than this buffer takes.
    let max_raw = 16 + nt.saturating_mul(24);
    let raw = decompress_bounded(data, max_raw)?;
    let nbrs = mesh.triangle_neighbors();
    let mut r = ByteReader::new(&raw, "atlas section");
    let n_runs = get_varint(&mut r)? as usize;
    if n_runs > nt {
        return Err(Error::corrupt(format!(
            "atlas section: {n_runs} size runs for {nt} triangles"
        )));
    }
    let mut runs = Vec::with_capacity(n_runs);
    let mut total = 0usize;
    let mut texels = 0u64;
    for _ in 0..n_runs {
        let s = get_varint(&mut r)?;
        let n = get_varint(&mut r)? as usize;
        total = total.saturating_add(n);
        if s > u64::from(wavetex_geometry::atlas::MAX_PATCH_SIZE) || total > nt {
            return Err(Error::corrupt(format!(
                "atlas section: run of {n} patches of size {s}"
            )));
        }
        texels = texels.saturating_add((n as u64).saturating_mul(s * s));
        runs.push((s as u32, n));
    }
    // The texel count is known from the runs alone: checked before the patches are read.
    check_atlas_texels(texels, expected_texels, limits)?;
    let mut patches = Vec::with_capacity(total);
    for (size, n) in runs {
        let mut prev: i64 = -1;
        for _ in 0..n {
            let z = get_varint(&mut r)?;
            let gap = ((z >> 1) as i64) ^ -((z & 1) as i64);
            let a = prev + 1 + gap;
            if a < 0 || a as usize >= nt {
                return Err(Error::corrupt(format!(
                    "atlas section: triangle {a} of {nt}"
                )));
            }
            prev = a;
            let tri_a = a as u32;
            let tri_b = match get_varint(&mut r)? {
                k @ 0..=2 => nbrs[tri_a as usize][k as usize],
                3 => u32::MAX,
                4 => get_varint(&mut r)? as u32,
                k => return Err(Error::corrupt(format!("atlas section: partner code {k}"))),
            };
            patches.push(PatchLayout { size, tri_a, tri_b });
        }
    }
    Ok(Atlas::from_layout(
        mesh,
        &AtlasLayout {
            patches,
            pairing: Pairing::Neighbours,
        },
    )?)
}

/// Codes the captured conditions: per view the camera centre, the light and the turntable angle
/// (`f32`; NaN for none), zstd on top.
pub fn encode_conditions(conds: &[Condition]) -> Result<Vec<u8>, Error> {
    Ok(compress(&encode_conditions_raw(conds))?)
}

/// Most views a conditions section may declare.
pub const MAX_VIEWS: usize = 1 << 16;

fn encode_conditions_raw(conds: &[Condition]) -> Vec<u8> {
    let mut out = Vec::with_capacity(4 + conds.len() * 45);
    out.extend_from_slice(&(conds.len() as u32).to_le_bytes());
    let f = |out: &mut Vec<u8>, v: f64| out.extend_from_slice(&(v as f32).to_le_bytes());
    for c in conds {
        for k in 0..3 {
            f(&mut out, c.camera_center[k]);
        }
        let (kind, v, i) = match c.light {
            Light::Point {
                position,
                intensity,
            } => (0u8, position.coords, intensity),
            Light::Directional {
                direction,
                intensity,
            } => (1u8, direction.into_inner(), intensity),
        };
        out.push(kind);
        for k in 0..3 {
            f(&mut out, v[k]);
        }
        for x in i {
            f(&mut out, x);
        }
        f(&mut out, c.turntable_deg.unwrap_or(f64::NAN));
    }
    out
}

/// Decodes the captured conditions.
pub fn decode_conditions(data: &[u8]) -> Result<Vec<Condition>, Error> {
    let raw = decompress_bounded(data, 4 + MAX_VIEWS * 41)?;
    let data = &raw[..];
    let mut r = ByteReader::new(data, "conditions section");
    let n = r.u32("")? as usize;
    const PER_VIEW: usize = 12 + 1 + 12 + 12 + 4;
    if n.saturating_mul(PER_VIEW) != data.len() - 4 {
        return Err(Error::corrupt(format!(
            "conditions section: {n} views in {} bytes",
            data.len()
        )));
    }
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let v3 = |r: &mut ByteReader<'_>| -> Result<Vector3<f64>, Error> {
            Ok(Vector3::new(
                f64::from(r.f32("")?),
                f64::from(r.f32("")?),
                f64::from(r.f32("")?),
            ))
        };
        let c = v3(&mut r)?;
        let kind = r.u8("")?;
        let v = v3(&mut r)?;
        let i = v3(&mut r)?;
        let deg = r.f32("")?;
        if !(c
            .iter()
            .chain(v.iter())
            .chain(i.iter())
            .all(|x| x.is_finite()))
        {
            return Err(Error::corrupt(format!(
                "conditions section: view {k} is not finite"
            )));
        }
        let intensity = [i.x, i.y, i.z];
        let light = match kind {
            0 => Light::Point {
                position: Point3::from(v),
                intensity,
            },
            1 => Light::Directional {
                direction: Unit::try_new(v, 1e-12).ok_or_else(|| {
                    Error::corrupt(format!(
                        "conditions section: view {k}: zero light direction"
                    ))
                })?,
                intensity,
            },
            other => {
                return Err(Error::corrupt(format!(
                    "conditions section: view {k}: light type {other}"
                )))
            }
        };
        out.push(Condition {
            camera_center: Point3::from(c),
            light,
            turntable_deg: deg.is_finite().then_some(f64::from(deg)),
        });
    }
    Ok(out)
}

/// Quantizer steps of the parameter maps for a given keep percentage: `K_d` (coded as
/// `sqrt(K_d)`, closer to perceptual uniformity), `K_s` and `sigma`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ParamSteps {
    /// Step of `sqrt(K_d)` per channel.
    pub kd: f32,
    /// Step of `K_s` per channel.
    pub ks: f32,
    /// Step of `sigma` (radians).
    pub sigma: f32,
    /// Code per-texel detail of `K_s` and `sigma` (otherwise one value per patch).
    pub specular_detail: bool,
}

impl ParamSteps {
    /// The factor of the steps at `keep` (percent) over those at keep 2: `sqrt(2 / keep)`,
    /// within `[0.25, 4]` (keep floored at 0.05).
    pub fn keep_factor(keep: f64) -> f32 {
        (2.0 / keep.max(0.05)).sqrt().clamp(0.25, 4.0) as f32
    }

    /// Steps tied to `keep` (percent): finer parameters when more residual is kept.
    pub fn for_keep(keep: f64) -> Self {
        let f = Self::keep_factor(keep);
        Self {
            kd: 0.012 * f,
            ks: 0.01 * f,
            sigma: 0.02 * f,
            specular_detail: false,
        }
    }

    /// Per coded channel: `sqrt(K_d)` luma, chroma (twice coarser: the eye and the sRGB error
    /// are less sensitive to it), `K_s` RGB, `sigma`.
    pub fn channel_steps(&self) -> [f32; PARAM_CHANNELS] {
        [
            self.kd,
            2.0 * self.kd,
            2.0 * self.kd,
            self.ks,
            self.ks,
            self.ks,
            self.sigma,
        ]
    }

    /// Per channel of the surface codec ([`crate::surface::PARAM_CHANNELS`]): `sqrt(K_d)` luma and
    /// chroma as [`Self::channel_steps`], then `K_s` in the same opponent basis (luma at the `K_s`
    /// step, chroma twice coarser), `sigma`. A dielectric's highlight has the light's colour, so
    /// the chroma of `K_s` is mostly fitting noise: coded in RGB the three channels cost three times
    /// the luma. Measured on spot-36 (`surface_diag`, keep 0.35): PARM 23,086 -> 19,193 bytes
    /// with the input views at 4.94 -> 4.84 RMSE.
    pub fn surface_channel_steps(&self) -> [f32; PARAM_CHANNELS] {
        [
            self.kd,
            2.0 * self.kd,
            2.0 * self.kd,
            self.ks,
            2.0 * self.ks,
            2.0 * self.ks,
            self.sigma,
        ]
    }
}

const PARAM_CHANNELS: usize = 7;
/// Levels of the 1-D transform over the patch means of a class.
const DC_LEVELS: usize = 4;

fn param_codec(wavelet: &str, shape: Vec<usize>, levels: Vec<usize>) -> Result<ImageCodec, Error> {
    Ok(ImageCodec::new(&ImageParams {
        wavelet: wavelet.to_string(),
        block_shape: shape,
        levels,
        channels: PARAM_CHANNELS,
    })?)
}

/// The 7 coded channels of a texel: `sqrt(K_d)` in the opponent basis of the residual codec
/// (luma, two chroma), `K_s` RGB, `sigma`.
fn param_channels(p: &Parameters, g: usize) -> [f32; PARAM_CHANNELS] {
    let q = crate::residual::to_opponent(p.kd[g].map(|x| x.max(0.0).sqrt()));
    [
        q[0], q[1], q[2], p.ks[g][0], p.ks[g][1], p.ks[g][2], p.sigma[g],
    ]
}

fn set_param_channels(p: &mut Parameters, g: usize, v: &[f32; PARAM_CHANNELS]) {
    let q = crate::residual::from_opponent([v[0], v[1], v[2]]);
    p.kd[g] = q.map(|x| {
        let x = x.max(0.0);
        x * x
    });
    p.ks[g] = [v[3].max(0.0), v[4].max(0.0), v[5].max(0.0)];
    p.sigma[g] = v[6].max(1e-3);
}

/// Codes the parameter maps per size class: the patch means of each channel as a 1-D signal
/// over the class's patches (neighbouring patches in atlas order are mostly neighbours on the
/// mesh, so their means correlate), and each patch's deviation from its means as a 2-D block.
/// Stream: `u32 class count`, per class `u32 means length, u32 blocks length`, then the streams.
pub fn encode_params(
    atlas: &Atlas,
    params: &Parameters,
    steps: &ParamSteps,
    wavelet: &str,
) -> Result<Vec<u8>, Error> {
    let mut heads = Vec::new();
    let mut body = Vec::new();
    let runs = classes(atlas);
    let st = steps.channel_steps();
    for class in &runs {
        let (size, first, count) = (class.size, class.first_patch, class.n_patches);
        let s2 = size * size;
        let l = dyadic_levels(size, 3);
        let blocks_codec = param_codec(wavelet, vec![size, size], vec![l, l])?;
        let n_pad = count.div_ceil(1 << DC_LEVELS) << DC_LEVELS;
        let means_codec = param_codec("db1", vec![n_pad], vec![DC_LEVELS])?;
        let mut values = vec![0.0f32; count * PARAM_CHANNELS * s2];
        let mut means = vec![0.0f32; PARAM_CHANNELS * n_pad];
        for i in 0..count {
            let patch = &atlas.patches[first + i];
            let dst = &mut values[i * PARAM_CHANNELS * s2..(i + 1) * PARAM_CHANNELS * s2];
            for t in 0..s2 {
                let v = param_channels(params, patch.first_texel + t);
                for c in 0..PARAM_CHANNELS {
                    dst[c * s2 + t] = v[c];
                }
            }
            for c in 0..PARAM_CHANNELS {
                let m = dst[c * s2..(c + 1) * s2].iter().sum::<f32>() / s2 as f32;
                means[c * n_pad + i] = m;
            }
        }
        // Pad the means by repeating the last one (cheap to code), then code and decode them so
        // the blocks are coded against the means the decoder will have.
        for c in 0..PARAM_CHANNELS {
            let last = means[c * n_pad + count - 1];
            means[c * n_pad + count..(c + 1) * n_pad]
                .iter_mut()
                .for_each(|m| *m = last);
        }
        let mean_steps: Vec<f32> = st.iter().map(|x| x * 0.5).collect();
        let mean_bytes = means_codec.encode(&means, &mean_steps)?;
        let dec_means = means_codec.decode(&mean_bytes, 1)?;
        for i in 0..count {
            let dst = &mut values[i * PARAM_CHANNELS * s2..(i + 1) * PARAM_CHANNELS * s2];
            for c in 0..PARAM_CHANNELS {
                let m = dec_means[c * n_pad + i];
                // K_s and sigma are coded per patch only: fitted per texel they are mostly
                // noise around a smooth lobe, and their detail cost more than it returned.
                let keep_detail = c < 3 || steps.specular_detail;
                dst[c * s2..(c + 1) * s2]
                    .iter_mut()
                    .for_each(|x| *x = if keep_detail { *x - m } else { 0.0 });
            }
        }
        let block_bytes = blocks_codec.encode(&values, &st)?;
        heads.extend_from_slice(&(mean_bytes.len() as u32).to_le_bytes());
        heads.extend_from_slice(&(block_bytes.len() as u32).to_le_bytes());
        body.extend_from_slice(&mean_bytes);
        body.extend_from_slice(&block_bytes);
    }
    let mut out = (runs.len() as u32).to_le_bytes().to_vec();
    out.extend_from_slice(&heads);
    out.extend_from_slice(&body);
    Ok(out)
}

/// Decodes the parameter maps. `sigma` is kept positive (the model needs it).
pub fn decode_params(atlas: &Atlas, data: &[u8], wavelet: &str) -> Result<Parameters, Error> {
    let runs = classes(atlas);
    let mut r = ByteReader::new(data, "parameter section");
    let n = r.u32("")? as usize;
    if n != runs.len() {
        return Err(Error::corrupt(format!(
            "parameter section: {n} classes, the atlas has {}",
            runs.len()
        )));
    }
    let mut lens = Vec::with_capacity(n);
    for _ in 0..n {
        lens.push((r.u32("")? as usize, r.u32("")? as usize));
    }
    let nt = atlas.texel_count;
    let mut p = Parameters {
        kd: vec![[0.0; 3]; nt],
        ks: vec![[0.0; 3]; nt],
        sigma: vec![0.1; nt],
        status: vec![TexelStatus::Fitted; nt],
        normals: Vec::new(),
        lobe: Default::default(),
    };
    for (class, (mean_len, block_len)) in runs.iter().zip(lens) {
        let (size, first, count) = (class.size, class.first_patch, class.n_patches);
        let l = dyadic_levels(size, 3);
        let blocks_codec = param_codec(wavelet, vec![size, size], vec![l, l])?;
        let n_pad = count.div_ceil(1 << DC_LEVELS) << DC_LEVELS;
        let means_codec = param_codec("db1", vec![n_pad], vec![DC_LEVELS])?;
        let means = means_codec.decode(r.take(mean_len, "")?, 1)?;
        let values = blocks_codec.decode(r.take(block_len, "")?, count)?;
        let s2 = size * size;
        for i in 0..count {
            let patch = &atlas.patches[first + i];
            let src = &values[i * PARAM_CHANNELS * s2..(i + 1) * PARAM_CHANNELS * s2];
            for t in 0..s2 {
                let v: [f32; PARAM_CHANNELS] =
                    std::array::from_fn(|c| src[c * s2 + t] + means[c * n_pad + i]);
                set_param_channels(&mut p, patch.first_texel + t, &v);
            }
        }
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A `n x n` grid of quads split into triangles (a connected open surface).
    fn grid(n: u32) -> Mesh {
        let mut pos = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                pos.push(Point3::new(f64::from(i), f64::from(j), 0.0));
            }
        }
        let mut tris = Vec::new();
        let id = |i: u32, j: u32| j * (n + 1) + i;
        for j in 0..n {
            for i in 0..n {
                tris.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                tris.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        Mesh::from_triangles(pos, tris).expect("grid mesh")
    }

    fn texels(layout: &AtlasLayout) -> usize {
        layout
            .patches
            .iter()
            .map(|p| (p.size * p.size) as usize)
            .sum()
    }

    #[test]
    fn class_coded_atlases_round_trip_and_are_smaller_than_runs() {
        let mesh = grid(24);
        let nt = mesh.triangles.len();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for n_sizes in [1usize, 2, 5, 9] {
            let sizes: Vec<u32> = [1, 2, 3, 4, 5, 6, 8, 12, 16][..n_sizes].to_vec();
            // Spatially coherent classes (bands of the grid) with some noise.
            let class_of: Vec<u8> = (0..nt)
                .map(|t| {
                    let band = (t * n_sizes / nt) as u8;
                    if rng.random_range(0.0..1.0) < 0.1 {
                        rng.random_range(0..n_sizes as u8)
                    } else {
                        band
                    }
                })
                .collect();
            // The default pairing round-trips through its own first byte; the run coder, which
            // has no corner rule, refuses it.
            let shape = TriangleClasses {
                sizes: sizes.clone(),
                class_of: class_of.clone(),
                pairing: Pairing::Shape,
            };
            let bytes = encode_atlas_classes(&mesh, &shape).expect("encode");
            assert_eq!(bytes[0], ATLAS_CLASSES_SHAPE);
            let layout = wavetex_geometry::atlas::pair_layout(&mesh, &shape);
            let atlas = decode_atlas(&mesh, &bytes, texels(&layout)).expect("decode");
            assert_eq!(atlas.layout(), layout, "{n_sizes} classes, shape pairing");
            assert_eq!(atlas.classes(), Some(&shape));
            assert!(encode_atlas(&mesh, &layout).is_err());
            let tc = TriangleClasses {
                sizes,
                class_of,
                pairing: Pairing::Neighbours,
            };
            let layout = wavetex_geometry::atlas::pair_layout(&mesh, &tc);
            let bytes = encode_atlas_classes(&mesh, &tc).expect("encode");
            assert_eq!(bytes[0], ATLAS_CLASSES);
            let atlas = decode_atlas(&mesh, &bytes, texels(&layout)).expect("decode");
            assert_eq!(atlas.layout(), layout, "{n_sizes} classes");
            assert_eq!(atlas.classes(), Some(&tc));
            let runs = encode_atlas(&mesh, &layout).expect("runs");
            assert!(
                bytes.len() < runs.len(),
                "{n_sizes} classes: {} vs {} bytes",
                bytes.len(),
                runs.len()
            );
            // The run-coded stream still decodes to the same layout.
            let old = decode_atlas(&mesh, &runs, texels(&layout)).expect("runs decode");
            assert_eq!(old.layout(), layout);
        }
    }

    #[test]
    fn damaged_class_streams_are_refused() {
        let mesh = grid(16);
        let nt = mesh.triangles.len();
        let tc = TriangleClasses {
            sizes: vec![2, 4, 8],
            class_of: (0..nt).map(|t| (t % 3) as u8).collect(),
            pairing: Pairing::Shape,
        };
        let layout = wavetex_geometry::atlas::pair_layout(&mesh, &tc);
        let bytes = encode_atlas_classes(&mesh, &tc).expect("encode");
        let n = texels(&layout);
        // Wrong texel count, truncation, bad class lists.
        assert!(decode_atlas(&mesh, &bytes, n + 1).is_err());
        assert!(decode_atlas(&mesh, &bytes[..bytes.len() / 2], n).is_err());
        assert!(decode_atlas(&mesh, &[ATLAS_CLASSES, 0], n).is_err());
        assert!(decode_atlas(&mesh, &[ATLAS_CLASSES, 2, 4, 2], n).is_err());
        assert!(decode_atlas(&mesh, &[ATLAS_CLASSES, 1, 0], n).is_err());
        // A bomb: every triangle in 256 x 256 patches, the metadata agreeing. Refused by the
        // texel limit from the classes alone (a few bytes), before any atlas is allocated.
        let bomb = TriangleClasses {
            sizes: vec![256],
            class_of: vec![0; nt],
            pairing: Pairing::Shape,
        };
        let bl = wavetex_geometry::atlas::pair_layout(&mesh, &bomb);
        let bb = encode_atlas_classes(&mesh, &bomb).expect("encode bomb");
        assert!(bb.len() < 64, "bomb stream {} bytes", bb.len());
        let limits = Limits {
            max_texels: 1 << 20,
            ..Limits::default()
        };
        let e = decode_atlas_with(&mesh, &bb, texels(&bl), &limits).unwrap_err();
        assert!(e.to_string().contains("max_texels"), "{e}");
    }
}
