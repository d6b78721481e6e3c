//! `wavetex fit CAPTURE --dump OUT`: the reflectance parameter maps as PNG sheets, and the
//! model-only figures of the capture.
//!
//! [`fit_dump`] runs [`build`](crate::build()) with [`FitDumpParams::build`], lays every atlas
//! patch out on one sheet ([`sheet_layout`]: rows of one size class each, largest class first, a
//! 1-texel gutter around every patch; a pure function of the atlas, so deterministic) and writes,
//! from the FITTED (pre-coding) parameters:
//!
//! - `kd.png`: `K_d` as 8-bit sRGB, clamped to `[0, 1]`;
//! - `ks.png`: `K_s` times [`MapRanges::ks_scale`] (the 99th percentile of the per-texel largest
//!   channel maps to white), 8-bit linear codes, clamped;
//! - `sigma.png`: grey, [`MapRanges::sigma_min`] (black) to [`MapRanges::sigma_max`] (white);
//! - `status.png`: one colour per [`TexelStatus`] ([`status_color`]); unused texels black;
//! - with a normal map (`BuildParams::normals` not `Mesh`): `normals.png`, the decoded normals in
//!   tangent space as normal-map tools show them (`(x, y, z) -> ((x + 1) / 2, ...)` in the frame
//!   `t, b, m` of [`crate::surface::tangent_frame`]; the mesh normal is `(128, 128, 255)`), and
//!   `normals_refined.png`, white where the normal is more than [`REFINED_DEG`] from the mesh's;
//! - `summary.json`: the [`FitSummary`].
//!
//! Gutters and unused texels are black in every map. Each texel is drawn as a
//! [`FitDumpParams::scale`]-pixel square.
//!
//! The figures ([`PatchRmse`], [`FitSummary::image_model_only`]) use the DECODED parameters, as
//! the renderer does: patch-space model-only RMSE per component over observed texel-views, and
//! the model-only rendering scored against the input views ([`crate::eval::score`], residual
//! off; 8-bit sRGB over object pixels).

use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;
use wavetex_capture::Capture;
use wavetex_geometry::Atlas;
use wavetex_reflectance::{rmse, FitReport, Parameters, TexelStatus};

use crate::build::{build, BuildParams, Built};
use crate::eval::{capture_targets, score};
use crate::io::{srgb_encode, write_json_atomic, write_png_atomic, PngDepth};
use crate::model::{lit_mask, model_texels, RenderOptions};
use crate::progress::NoProgress;
use crate::report::ImageScore;
use crate::Error;

/// `normals_refined.png` marks texels whose normal is farther than this from the mesh normal
/// (degrees; the normal map's quantizer alone moves a mesh normal by far less).
pub const REFINED_DEG: f64 = 0.5;

/// Largest sheet accepted, in pixels (width x height).
pub const MAX_SHEET_PIXELS: u64 = 1 << 28;

/// Options of [`fit_dump`].
#[derive(Debug, Clone, PartialEq)]
pub struct FitDumpParams {
    /// Build options (the figures depend on `keep` through the parameter quantizer steps).
    pub build: BuildParams,
    /// Pixels per texel side in the PNGs (at least 1).
    pub scale: u32,
}

impl Default for FitDumpParams {
    fn default() -> Self {
        Self {
            build: BuildParams::default(),
            scale: 2,
        }
    }
}

/// Where each patch lies on the sheet, in texels.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Sheet {
    /// Sheet width in texels (gutters included).
    pub width: u32,
    /// Sheet height in texels (gutters included).
    pub height: u32,
    /// Top-left texel `(x, y)` of each patch, in atlas patch order.
    #[serde(skip)]
    pub origins: Vec<(u32, u32)>,
}

/// Packs the atlas patches into rows: patches sorted by size (largest first, then by patch
/// index), a new row when the size class changes or the row is full; one texel of gutter
/// around every patch. The width is about the square root of the padded area.
pub fn sheet_layout(atlas: &Atlas) -> Sheet {
    let mut order: Vec<usize> = (0..atlas.patches.len()).collect();
    order.sort_by_key(|&i| (std::cmp::Reverse(atlas.patches[i].size), i));
    let area: u64 = atlas
        .patches
        .iter()
        .map(|p| u64::from(p.size + 1).pow(2))
        .sum();
    let max_s = atlas.patches.iter().map(|p| p.size).max().unwrap_or(0);
    let width = ((area as f64).sqrt().ceil() as u32 + 1).max(max_s + 2);
    let mut origins = vec![(0u32, 0u32); atlas.patches.len()];
    let (mut x, mut y, mut row_h) = (1u32, 1u32, 0u32);
    let mut row_class = None;
    for i in order {
        let s = atlas.patches[i].size;
        if row_class.is_some_and(|c| c != s) || x + s + 1 > width {
            y += row_h + 1;
            x = 1;
            row_h = 0;
        }
        row_class = Some(s);
        origins[i] = (x, y);
        x += s + 1;
        row_h = row_h.max(s);
    }
    Sheet {
        width,
        height: y + row_h + 1,
        origins,
    }
}

/// Colour of a texel status in `status.png`.
pub fn status_color(s: TexelStatus) -> [u8; 3] {
    match s {
        TexelStatus::Fitted => [0, 200, 0],
        TexelStatus::Interpolated => [255, 200, 0],
        TexelStatus::DiffuseOnly => [0, 110, 255],
        TexelStatus::Unobserved => [230, 0, 0],
    }
}

/// Texel counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct TexelCounts {
    /// Texels of the atlas.
    pub total: usize,
    /// Texels belonging to a triangle.
    pub used: usize,
    /// Used texels per status.
    pub fitted: usize,
    /// Used texels whose `K_s`, `sigma` were interpolated.
    pub interpolated: usize,
    /// Used texels with `K_d` only.
    pub diffuse_only: usize,
    /// Used texels with too few observations for `K_d`.
    pub unobserved: usize,
    /// Observed texel-views (weight > 0), the count behind [`PatchRmse`].
    pub observed_texel_views: usize,
}

/// Value ranges of the fitted maps over used texels.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct MapRanges {
    /// Smallest `K_d` per channel.
    pub kd_min: [f32; 3],
    /// Largest `K_d` per channel.
    pub kd_max: [f32; 3],
    /// Smallest `K_s` per channel.
    pub ks_min: [f32; 3],
    /// Largest `K_s` per channel.
    pub ks_max: [f32; 3],
    /// 99th percentile (nearest rank) of the per-texel largest `K_s` channel.
    pub ks_p99: f32,
    /// `ks.png` code = `clamp(K_s * ks_scale, 0, 1) * 255` (`1 / ks_p99`, or 1 when that is 0).
    pub ks_scale: f32,
    /// `sigma` drawn black in `sigma.png` (radians).
    pub sigma_min: f32,
    /// `sigma` drawn white in `sigma.png` (radians).
    pub sigma_max: f32,
}

/// Patch-space RMSE of the model alone against the unwrapped observations, over observed
/// texel-views; each entry is `[r, g, b, all]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct PatchRmse {
    /// Diffuse model vs. observed diffuse, 8-bit linear units (x255).
    pub diffuse_linear8: [f64; 4],
    /// Specular model vs. observed specular, 8-bit linear units (x255).
    pub specular_linear8: [f64; 4],
    /// Diffuse + specular vs. their observed sum, 8-bit linear units.
    pub total_linear8: [f64; 4],
    /// Diffuse, both sides sRGB-encoded (clamped to `[0, 1]`, not rounded), x255.
    pub diffuse_srgb8: [f64; 4],
    /// Specular, both sides sRGB-encoded (clamped, not rounded), x255.
    pub specular_srgb8: [f64; 4],
}

/// Everything [`fit_dump`] measured; written as `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct FitSummary {
    /// The capture folder.
    pub capture: String,
    /// Keep percentage of the build (sets the parameter quantizer steps).
    pub keep: f64,
    /// Pixels per texel side.
    pub scale: u32,
    /// Sheet size in texels.
    pub sheet: Sheet,
    /// Sheet size in pixels (`sheet * scale`).
    pub width_px: u32,
    /// Sheet size in pixels.
    pub height_px: u32,
    /// The reflectance fit report.
    pub fit: FitReport,
    /// The normal stage's report (absent with the mesh normals).
    pub normals: Option<crate::normalmap::NormalsReport>,
    /// Texel counts.
    pub texels: TexelCounts,
    /// Value ranges of the fitted maps.
    pub maps: MapRanges,
    /// Patch-space model-only RMSE with the decoded parameters (as rendered).
    pub patch_rmse: PatchRmse,
    /// The same with the fitted (pre-coding) parameters: the difference to [`Self::patch_rmse`]
    /// is the cost of coding the parameter maps.
    pub patch_rmse_fitted: PatchRmse,
    /// Model-only rendering against the input views (8-bit sRGB, object pixels).
    pub image_model_only: ImageScore,
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
}

fn srgb(x: f32) -> f32 {
    srgb_encode(f64::from(x).clamp(0.0, 1.0)) as f32
}

fn scaled(v: &[[f32; 3]], k: f32) -> Vec<[f32; 3]> {
    v.iter().map(|p| p.map(|x| x * k)).collect()
}

fn encoded(v: &[[f32; 3]]) -> Vec<[f32; 3]> {
    v.iter().map(|p| p.map(srgb)).collect()
}

fn to_err(e: wavetex_reflectance::FitError) -> Error {
    Error::Fit(e)
}

/// Patch-space model-only RMSE of `params` over every view of the build.
fn patch_rmse(built: &Built, params: &Parameters, lit: &[Vec<bool>]) -> Result<PatchRmse, Error> {
    let m = &built.model;
    type Pair = (Vec<[f32; 3]>, Vec<[f32; 3]>);
    let per_view: Vec<Pair> = m
        .conditions
        .par_iter()
        .zip(lit)
        .map(|(c, l)| model_texels(&m.atlas, params, c, l))
        .collect();
    let mut pd = Vec::with_capacity(built.encoder.diffuse.data.len());
    let mut ps = Vec::with_capacity(pd.capacity());
    for (d, s) in per_view {
        pd.extend(d);
        ps.extend(s);
    }
    let enc = &built.encoder;
    let sum = |a: &[[f32; 3]], b: &[[f32; 3]]| -> Vec<[f32; 3]> {
        a.iter()
            .zip(b)
            .map(|(x, y)| [x[0] + y[0], x[1] + y[1], x[2] + y[2]])
            .collect()
    };
    let w = &enc.weight;
    let (od, os) = (&enc.diffuse.data, &enc.specular.data);
    let lin = |p: &[[f32; 3]], o: &[[f32; 3]]| -> Result<[f64; 4], Error> {
        rmse(&scaled(p, 255.0), &scaled(o, 255.0), w).map_err(to_err)
    };
    let enc8 = |p: &[[f32; 3]], o: &[[f32; 3]]| -> Result<[f64; 4], Error> {
        Ok(rmse(&encoded(p), &encoded(o), w)
            .map_err(to_err)?
            .map(|x| x * 255.0))
    };
    Ok(PatchRmse {
        diffuse_linear8: lin(&pd, od)?,
        specular_linear8: lin(&ps, os)?,
        total_linear8: lin(&sum(&pd, &ps), &sum(od, os))?,
        diffuse_srgb8: enc8(&pd, od)?,
        specular_srgb8: enc8(&ps, os)?,
    })
}

fn map_ranges(atlas: &Atlas, p: &Parameters) -> MapRanges {
    let used: Vec<usize> = (0..atlas.texel_count)
        .filter(|&t| atlas.is_texel_used(t))
        .collect();
    if used.is_empty() {
        return MapRanges {
            ks_scale: 1.0,
            ..MapRanges::default()
        };
    }
    let fold = |v: &[[f32; 3]]| {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for &t in &used {
            for c in 0..3 {
                lo[c] = lo[c].min(v[t][c]);
                hi[c] = hi[c].max(v[t][c]);
            }
        }
        (lo, hi)
    };
    let (kd_min, kd_max) = fold(&p.kd);
    let (ks_min, ks_max) = fold(&p.ks);
    let mut peak: Vec<f32> = used
        .iter()
        .map(|&t| p.ks[t][0].max(p.ks[t][1]).max(p.ks[t][2]))
        .collect();
    peak.sort_by(f32::total_cmp);
    let rank = ((0.99 * peak.len() as f64).ceil() as usize).clamp(1, peak.len()) - 1;
    let ks_p99 = peak[rank];
    let (mut sigma_min, mut sigma_max) = (f32::INFINITY, f32::NEG_INFINITY);
    for &t in &used {
        sigma_min = sigma_min.min(p.sigma[t]);
        sigma_max = sigma_max.max(p.sigma[t]);
    }
    MapRanges {
        kd_min,
        kd_max,
        ks_min,
        ks_max,
        ks_p99,
        ks_scale: if ks_p99 > 0.0 { 1.0 / ks_p99 } else { 1.0 },
        sigma_min,
        sigma_max,
    }
}

fn texel_counts(atlas: &Atlas, p: &Parameters, weight: &[f32]) -> TexelCounts {
    let mut c = TexelCounts {
        total: atlas.texel_count,
        observed_texel_views: weight.iter().filter(|&&w| w > 0.0).count(),
        ..TexelCounts::default()
    };
    for t in (0..atlas.texel_count).filter(|&t| atlas.is_texel_used(t)) {
        c.used += 1;
        match p.status.get(t) {
            Some(TexelStatus::Fitted) => c.fitted += 1,
            Some(TexelStatus::Interpolated) => c.interpolated += 1,
            Some(TexelStatus::DiffuseOnly) => c.diffuse_only += 1,
            Some(TexelStatus::Unobserved) | None => c.unobserved += 1,
        }
    }
    c
}

/// Draws one map: `pixel(texel)` gives the `channels` codes of a used texel.
fn draw(
    atlas: &Atlas,
    sheet: &Sheet,
    scale: u32,
    channels: usize,
    pixel: impl Fn(usize) -> [u16; 3],
) -> Vec<u16> {
    let (w, h) = (
        (sheet.width * scale) as usize,
        (sheet.height * scale) as usize,
    );
    let mut codes = vec![0u16; w * h * channels];
    let k = scale as usize;
    for (p, &(ox, oy)) in atlas.patches.iter().zip(&sheet.origins) {
        let s = p.size as usize;
        for j in 0..s {
            for i in 0..s {
                let t = p.first_texel + j * s + i;
                if !atlas.is_texel_used(t) {
                    continue;
                }
                let px = pixel(t);
                let (x0, y0) = ((ox as usize + i) * k, (oy as usize + j) * k);
                for y in y0..y0 + k {
                    for x in x0..x0 + k {
                        let o = (y * w + x) * channels;
                        codes[o..o + channels].copy_from_slice(&px[..channels]);
                    }
                }
            }
        }
    }
    codes
}

fn code8(x: f64) -> u16 {
    (x.clamp(0.0, 1.0) * 255.0).round() as u16
}

/// Builds `capture`, writes the parameter maps and `summary.json` into `out` (created if
/// missing) and returns the summary.
pub fn fit_dump(
    capture: &Capture,
    out: &Path,
    params: &FitDumpParams,
) -> Result<FitSummary, Error> {
    if params.scale == 0 {
        return Err(Error::option("scale", "must be at least 1"));
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let built = build(capture, &params.build, &NoProgress)?;
    let m = &built.model;
    let atlas = &m.atlas;
    let fitted = &built.encoder.fitted;
    let sheet = sheet_layout(atlas);
    let (wpx, hpx) = (
        u64::from(sheet.width) * u64::from(params.scale),
        u64::from(sheet.height) * u64::from(params.scale),
    );
    if wpx * hpx > MAX_SHEET_PIXELS || wpx > u64::from(u32::MAX) || hpx > u64::from(u32::MAX) {
        return Err(Error::invalid(
            "scale",
            "scale",
            format!("the sheet would be {wpx}x{hpx} pixels (limit {MAX_SHEET_PIXELS} pixels)"),
        ));
    }
    let (wpx, hpx) = (wpx as u32, hpx as u32);
    let maps = map_ranges(atlas, fitted);
    let texels = texel_counts(atlas, fitted, &built.encoder.weight);

    // Maps, from the fitted parameters.
    let kd = draw(atlas, &sheet, params.scale, 3, |t| {
        fitted.kd[t].map(|x| code8(srgb_encode(f64::from(x).clamp(0.0, 1.0))))
    });
    let ks = draw(atlas, &sheet, params.scale, 3, |t| {
        fitted.ks[t].map(|x| code8(f64::from(x * maps.ks_scale)))
    });
    let range = f64::from(maps.sigma_max - maps.sigma_min);
    let sigma = draw(atlas, &sheet, params.scale, 1, |t| {
        let g = if range > 0.0 {
            code8(f64::from(fitted.sigma[t] - maps.sigma_min) / range)
        } else {
            0
        };
        [g, g, g]
    });
    let status = draw(atlas, &sheet, params.scale, 3, |t| {
        let c = fitted.status.get(t).map_or([0; 3], |&s| status_color(s));
        c.map(u16::from)
    });
    let mut files = Vec::new();
    for (name, ch, codes) in [
        ("kd.png", 3u8, &kd),
        ("ks.png", 3, &ks),
        ("sigma.png", 1, &sigma),
        ("status.png", 3, &status),
    ] {
        write_png_atomic(&out.join(name), wpx, hpx, ch, PngDepth::Eight, codes)?;
        files.push(name.to_string());
    }
    if fitted.normals.len() == atlas.texel_count {
        // The normal map as the file holds it, in tangent space (the frame of the NRML section).
        let mesh = atlas.texel_normals();
        let tangent = draw(atlas, &sheet, params.scale, 3, |t| {
            let (tu, tv) = crate::surface::tangent_frame(&mesh[t]);
            let n = fitted.normals[t];
            [n.dot(&tu), n.dot(&tv), n.dot(&mesh[t])].map(|x| code8(0.5 * (x + 1.0)))
        });
        let changed = draw(atlas, &sheet, params.scale, 1, |t| {
            let deg = fitted.normals[t]
                .dot(&mesh[t])
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees();
            let g = if deg > REFINED_DEG { 255 } else { 0 };
            [g, g, g]
        });
        for (name, ch, codes) in [
            ("normals.png", 3u8, &tangent),
            ("normals_refined.png", 1, &changed),
        ] {
            write_png_atomic(&out.join(name), wpx, hpx, ch, PngDepth::Eight, codes)?;
            files.push(name.to_string());
        }
    }

    // Figures, with the decoded parameters (as the renderer uses them).
    let lit: Vec<Vec<bool>> = m
        .conditions
        .par_iter()
        .map(|c| lit_mask(&m.mesh, atlas, &c.light, params.build.shadow_resolution))
        .collect();
    let patch = patch_rmse(&built, &m.params, &lit)?;
    let patch_fitted = patch_rmse(&built, fitted, &lit)?;
    let targets = capture_targets(capture)?;
    let model_only = RenderOptions {
        residual: false,
        ..RenderOptions::default()
    };
    let (image_model_only, _) = score(m, &targets, &model_only)?;
    files.push("summary.json".into());
    let summary = FitSummary {
        capture: capture.source.display().to_string(),
        keep: params.build.keep,
        scale: params.scale,
        sheet,
        width_px: wpx,
        height_px: hpx,
        fit: built.report.fit.clone(),
        normals: built.report.normals.clone(),
        texels,
        maps,
        patch_rmse: patch,
        patch_rmse_fitted: patch_fitted,
        image_model_only,
        files,
    };
    write_json_atomic(&out.join("summary.json"), &summary)?;
    Ok(summary)
}
