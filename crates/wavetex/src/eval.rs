//! `wavetex eval`: build a capture at several keep ratios and measure each model the way the
//! paper does (Figures 10-12): file bytes, patch-space residual RMSE per component, and image
//! RMSE / PSNR of the renderings against the input views and any held-out views (8-bit sRGB over
//! object pixels). Writes `report.json`, plots, figure grids and `index.html` ([`crate::report`]).
//!
//! Object pixels: the capture's `mask/NAME.png` beside each view's image folder when present
//! (255 = the ray through the pixel centre hits the object), otherwise the centre-sample
//! silhouette of the capture's mesh. Silhouette pixels that the model covers only partly are
//! composited over the reference image's own background (the model describes the object only).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde_json::json;
use wavetex_capture::image::ImageRgb;
use wavetex_capture::spec::load_views;
use wavetex_capture::Capture;
use wavetex_geometry::{rasterize, Camera, Light, Mesh, RasterParams};

use crate::build::{build, BuildParams, Built};
use crate::io::linear_to_srgb8;
use crate::model::{Model, RenderOptions, Rendered, ResidualMode};
use crate::progress::Progress;
use crate::report::{
    write_report, ComponentRmse, EvalPoint, EvalReport, ImageScore, ReportFiles, ReportImages,
    Rgb8Image, ViewImages,
};
use crate::Error;

/// Options of [`eval`].
#[derive(Debug, Clone, PartialEq)]
pub struct EvalParams {
    /// Keep percentages, evaluated in ascending order.
    pub keeps: Vec<f64>,
    /// Build options (their `keep` is replaced by each of `keeps`).
    pub build: BuildParams,
    /// Held-out views (`heldout.json`); `None` looks for `heldout.json` in the capture folder.
    pub heldout: Option<PathBuf>,
    /// How many views the figure grids show (input views and held-out views each).
    pub grid_views: usize,
    /// External rate/distortion points drawn next to ours (e.g. a video codec's).
    pub reference: Vec<crate::report::ReferencePoint>,
}

impl Default for EvalParams {
    fn default() -> Self {
        Self {
            keeps: vec![0.4, 2.0, 10.0, 26.0, 50.0, 100.0],
            build: BuildParams::default(),
            heldout: None,
            grid_views: 2,
            reference: Vec::new(),
        }
    }
}

/// A reference view to score against.
#[derive(Debug, Clone)]
pub struct Target {
    /// View name.
    pub name: String,
    /// Camera.
    pub camera: Camera,
    /// Light.
    pub light: Light,
    /// Turntable angle.
    pub turntable_deg: Option<f64>,
    /// The reference image (linear).
    pub image: ImageRgb,
    /// Object pixels.
    pub mask: Vec<bool>,
}

fn mask_path(image: &Path) -> Option<PathBuf> {
    let name = image.file_name()?;
    let dir = image.parent()?.parent()?;
    Some(dir.join("mask").join(name))
}

/// The object mask of a view: the mask file beside its image folder, or the mesh silhouette.
pub fn object_mask(image_path: &Path, camera: &Camera, mesh: &Mesh) -> Result<Vec<bool>, Error> {
    if let Some(p) = mask_path(image_path).filter(|p| p.is_file()) {
        let img = image::open(&p)
            .map_err(|e| Error::invalid(&p, "mask", format!("cannot decode: {e}")))?
            .to_luma8();
        if img.width() != camera.width || img.height() != camera.height {
            return Err(Error::invalid(
                &p,
                "mask",
                format!(
                    "{}x{} but the camera is {}x{}",
                    img.width(),
                    img.height(),
                    camera.width,
                    camera.height
                ),
            ));
        }
        return Ok(img.pixels().map(|px| px.0[0] > 127).collect());
    }
    let r = rasterize(
        mesh,
        camera,
        &RasterParams {
            samples_per_axis: 1,
            ..RasterParams::default()
        },
    );
    Ok((0..camera.height)
        .flat_map(|y| (0..camera.width).map(move |x| (x, y)))
        .map(|(x, y)| r.hit_center(x, y))
        .collect())
}

/// The capture's own views as targets.
pub fn input_targets(
    capture: &Capture,
    unfiltered_paths: &[PathBuf],
) -> Result<Vec<Target>, Error> {
    capture
        .views
        .iter()
        .zip(unfiltered_paths)
        .map(|(v, path)| {
            Ok(Target {
                name: v.name.clone(),
                camera: v.camera,
                light: v.light,
                turntable_deg: v.turntable_deg,
                image: v.unfiltered.clone(),
                mask: object_mask(path, &v.camera, &capture.mesh)?,
            })
        })
        .collect()
}

/// The capture's own views as targets, with the object masks found beside their images
/// (`capture.json` is read again for the image paths; without it, the mesh silhouette).
pub fn capture_targets(capture: &Capture) -> Result<Vec<Target>, Error> {
    input_targets(capture, &unfiltered_paths(capture)?)
}

/// Unfiltered image paths of the capture's views (for the object masks beside them), or empty
/// paths (mesh silhouette) when the capture has no readable `capture.json`.
fn unfiltered_paths(capture: &Capture) -> Result<Vec<PathBuf>, Error> {
    let file = capture.source.join("capture.json");
    if file.is_file() {
        let spec = wavetex_capture::spec::parse_capture(&file)?;
        if spec.views.len() == capture.views.len() {
            return Ok(spec.views.into_iter().map(|v| v.unfiltered).collect());
        }
    }
    Ok(vec![PathBuf::new(); capture.views.len()])
}

/// Held-out views of `file` as targets (images decoded with the capture's encoding).
pub fn heldout_targets(file: &Path, capture: &Capture) -> Result<Vec<Target>, Error> {
    let specs = load_views(file)?;
    specs
        .par_iter()
        .map(|s| {
            let image = ImageRgb::read(&s.unfiltered, capture.encoding)?;
            if image.width != s.camera.width || image.height != s.camera.height {
                return Err(Error::invalid(
                    &s.unfiltered,
                    "unfiltered",
                    "image size differs from its camera",
                ));
            }
            Ok(Target {
                name: s.name.clone(),
                camera: s.camera,
                light: s.light,
                turntable_deg: s.turntable_deg,
                image,
                mask: object_mask(&s.unfiltered, &s.camera, &capture.mesh)?,
            })
        })
        .collect()
}

/// Whether a held-out target is a relit view: its camera centre is that of a captured view
/// (within 1e-6 of the object's scale) and only the light moved. Otherwise it is a novel view.
pub fn is_relit(target: &Target, capture: &Capture) -> bool {
    let (_, r) = capture.mesh.bounding_sphere();
    let c = target.camera.center();
    capture
        .views
        .iter()
        .any(|v| (v.camera.center() - c).norm() <= 1e-6 * r.max(1.0))
}

/// Composites a rendering over the reference's background and converts both to 8-bit sRGB.
pub fn to_rgb8(img: &Rendered, background: &ImageRgb) -> Rgb8Image {
    let mut data = Vec::with_capacity(img.rgb.len() * 3);
    for (p, (rgb, a)) in img.rgb.iter().zip(&img.alpha).enumerate() {
        let bg = background.data.get(p).copied().unwrap_or([0.0; 3]);
        for c in 0..3 {
            data.push(linear_to_srgb8(rgb[c] + (1.0 - a) * bg[c]));
        }
    }
    Rgb8Image {
        width: img.width,
        height: img.height,
        data,
    }
}

/// A linear image in 8-bit sRGB.
pub fn image_rgb8(img: &ImageRgb) -> Rgb8Image {
    Rgb8Image {
        width: img.width,
        height: img.height,
        data: img
            .data
            .iter()
            .flat_map(|px| px.map(linear_to_srgb8))
            .collect(),
    }
}

/// Sum of squared 8-bit differences between `img` and the target's image over its object
/// pixels, and the number of values summed.
fn masked_squared_error(img: &Rgb8Image, t: &Target) -> (f64, usize) {
    let reference = image_rgb8(&t.image);
    let mut se = 0.0;
    let mut n = 0usize;
    for (p, &m) in t.mask.iter().enumerate() {
        if m {
            for c in 0..3 {
                let d = f64::from(img.data[p * 3 + c]) - f64::from(reference.data[p * 3 + c]);
                se += d * d;
            }
            n += 3;
        }
    }
    (se, n)
}

/// Renders every target and returns the RMSE over all their object pixels, plus the renderings.
pub fn score(
    model: &Model,
    targets: &[Target],
    opts: &RenderOptions,
) -> (ImageScore, Vec<Rgb8Image>) {
    let results: Vec<(f64, usize, Rgb8Image)> = targets
        .par_iter()
        .map(|t| {
            let r = model.render(&t.camera, &t.light, t.turntable_deg, opts);
            let img = to_rgb8(&r, &t.image);
            let (se, n) = masked_squared_error(&img, t);
            (se, n, img)
        })
        .collect();
    let (se, n) = results
        .iter()
        .fold((0.0, 0usize), |(s, k), r| (s + r.0, k + r.1));
    let rmse = if n > 0 { (se / n as f64).sqrt() } else { 0.0 };
    (
        ImageScore::from_rmse8(rmse),
        results.into_iter().map(|r| r.2).collect(),
    )
}

/// The resampling floor: the unwrapped observations themselves (diffuse + specular per texel;
/// the decoded model where a texel has no observation in that view) rendered back into each
/// captured view and scored like a model. Compression sits on top of it.
pub fn resampling_floor(capture: &Capture, built: &Built, targets: &[Target]) -> f64 {
    let enc = &built.encoder;
    let nt = built.model.atlas.texel_count;
    let model_only = RenderOptions {
        residual: false,
        ..RenderOptions::default()
    };
    let (se, n) = targets
        .par_iter()
        .enumerate()
        .take(capture.views.len())
        .map(|(k, t)| {
            let model = built
                .model
                .texel_values(&built.model.conditions[k], &model_only);
            let values: Vec<[f32; 3]> = (0..nt)
                .map(|t| {
                    if enc.weight[k * nt + t] > 0.0 {
                        let (d, s) = (enc.diffuse.get(k, t), enc.specular.get(k, t));
                        [d[0] + s[0], d[1] + s[1], d[2] + s[2]]
                    } else {
                        model[t]
                    }
                })
                .collect();
            let r = crate::model::render_texel_values(
                &built.model.mesh,
                &built.model.atlas,
                &t.camera,
                &values,
                4,
            );
            masked_squared_error(&to_rgb8(&r, &t.image), t)
        })
        .reduce(|| (0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    if n > 0 {
        (se / n as f64).sqrt()
    } else {
        0.0
    }
}

/// Patch-space RMSE (8-bit linear units, x255) of the decoded residual against the encoder's,
/// over observed texel-views. For [`ResidualMode::Unfiltered`] both fields hold the RMSE of the
/// coded sum ([`eval`] then measures the components with a separate build).
pub fn residual_rmse(built: &Built) -> ComponentRmse {
    let w = &built.encoder.weight;
    let one = |k: usize| -> f64 {
        let (dec, enc) = (&built.model.residual[k], &built.encoder.residual[k]);
        let (mut se, mut n) = (0.0f64, 0usize);
        for (i, &wt) in w.iter().enumerate() {
            if wt > 0.0 {
                for c in 0..3 {
                    let d = f64::from(dec.data[i][c] - enc.data[i][c]) * 255.0;
                    se += d * d;
                }
                n += 3;
            }
        }
        if n > 0 {
            (se / n as f64).sqrt()
        } else {
            0.0
        }
    };
    match built.model.meta.residual {
        ResidualMode::Separate => ComponentRmse {
            diffuse: one(0),
            specular: one(1),
        },
        ResidualMode::Unfiltered => {
            let x = one(0);
            ComponentRmse {
                diffuse: x,
                specular: x,
            }
        }
    }
}

fn pick(n: usize, k: usize) -> Vec<usize> {
    if n == 0 || k == 0 {
        return Vec::new();
    }
    let k = k.min(n);
    (0..k).map(|i| i * n / k).collect()
}

/// Runs the evaluation of the capture in `dir` and writes the report into `out`.
pub fn eval(
    dir: &Path,
    params: &EvalParams,
    out: &Path,
    progress: &dyn Progress,
) -> Result<(EvalReport, ReportFiles), Error> {
    let capture = Capture::open(dir)?;
    let inputs = capture_targets(&capture)?;
    let heldout_file = params
        .heldout
        .clone()
        .or_else(|| Some(dir.join("heldout.json")).filter(|p| p.is_file()));
    let held = match &heldout_file {
        Some(f) => heldout_targets(f, &capture)?,
        None => Vec::new(),
    };
    let mut keeps = params.keeps.clone();
    keeps.sort_by(f64::total_cmp);
    keeps.dedup();
    let opts = RenderOptions::default();
    let relit: Vec<bool> = held.iter().map(|t| is_relit(t, &capture)).collect();
    let novel_t: Vec<Target> = held
        .iter()
        .zip(&relit)
        .filter(|(_, &r)| !r)
        .map(|(t, _)| t.clone())
        .collect();
    let relit_t: Vec<Target> = held
        .iter()
        .zip(&relit)
        .filter(|(_, &r)| r)
        .map(|(t, _)| t.clone())
        .collect();
    let score_opt =
        |m: &Model, t: &[Target], o: &RenderOptions| (!t.is_empty()).then(|| score(m, t, o).0);
    let grid_in = pick(inputs.len(), params.grid_views);
    let grid_held = pick(held.len(), params.grid_views);
    let mut points = Vec::new();
    let mut per_keep_imgs: Vec<(f64, Vec<Rgb8Image>, Vec<Rgb8Image>)> = Vec::new();
    let mut model_only = None;
    let mut model_only_novel = None;
    let mut model_only_relit = None;
    let mut model_only_imgs: (Vec<Rgb8Image>, Vec<Rgb8Image>) = (Vec::new(), Vec::new());
    let mut summary = json!({});
    for &keep in &keeps {
        let t = std::time::Instant::now();
        let built = build(
            &capture,
            &BuildParams {
                keep,
                ..params.build.clone()
            },
            progress,
        )?;
        let build_s = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let (input, imgs) = score(&built.model, &inputs, &opts);
        let (heldout, himgs) = if held.is_empty() {
            (None, Vec::new())
        } else {
            let (s, i) = score(&built.model, &held, &opts);
            (Some(s), i)
        };
        let heldout_novel = score_opt(&built.model, &novel_t, &opts);
        let heldout_relit = score_opt(&built.model, &relit_t, &opts);
        let render_s = t.elapsed().as_secs_f64();
        if model_only.is_none() {
            let no = RenderOptions {
                residual: false,
                ..opts.clone()
            };
            let (s, i) = score(&built.model, &inputs, &no);
            let (_, hi) = score(&built.model, &held, &no);
            model_only = Some(s);
            model_only_novel = score_opt(&built.model, &novel_t, &no);
            model_only_relit = score_opt(&built.model, &relit_t, &no);
            model_only_imgs = (i, hi);
            summary = json!({
                "views": capture.views.len(),
                "width": capture.image_size().0,
                "height": capture.image_size().1,
                "triangles": built.model.mesh.triangles.len(),
                "texels": built.report.texels,
                "heldout_views": held.len(),
                "heldout_novel_views": novel_t.len(),
                "heldout_relit_views": relit_t.len(),
                "residual_mode": built.model.meta.residual,
                "wavelet": built.model.meta.wavelet,
                "fit": built.report.fit,
            });
        }
        // Figure 11 is per component: when the model codes the unfiltered sum, a build that codes
        // the components separately (same keep) provides the per-component figures.
        let (residual_rmse, coded) = match built.model.meta.residual {
            ResidualMode::Separate => (residual_rmse(&built), None),
            ResidualMode::Unfiltered => {
                let sep = BuildParams {
                    keep,
                    residual: ResidualMode::Separate,
                    ..params.build.clone()
                };
                let sep = build(&capture, &sep, progress)?;
                (residual_rmse(&sep), Some(residual_rmse(&built).diffuse))
            }
        };
        let mut seconds: BTreeMap<String, f64> = built.report.seconds.clone();
        seconds.insert("build_total".into(), build_s);
        seconds.insert("render_and_score".into(), render_s);
        points.push(EvalPoint {
            keep,
            bytes: built.report.bytes as u64,
            ratio: built.report.ratio,
            bits_per_coefficient: built.report.bits_per_coefficient,
            residual_rmse,
            input,
            heldout,
            heldout_novel,
            heldout_relit,
            residual_rmse_coded: coded,
            seconds,
            sections: built
                .report
                .sections
                .iter()
                .map(|(t, n)| (t.clone(), *n as u64))
                .collect(),
        });
        per_keep_imgs.push((
            keep,
            grid_in.iter().map(|&i| imgs[i].clone()).collect(),
            grid_held.iter().map(|&i| himgs[i].clone()).collect(),
        ));
    }
    // Figure grids: the headline keep is 2% when evaluated (the paper's figure), else the median.
    let headline = keeps
        .iter()
        .position(|&k| (k - 2.0).abs() < 1e-9)
        .unwrap_or(keeps.len() / 2);
    let mut views = Vec::new();
    for (slot, &i) in grid_in.iter().enumerate() {
        views.push(ViewImages {
            name: inputs[i].name.clone(),
            input: image_rgb8(&inputs[i].image),
            model_only: model_only_imgs.0[i].clone(),
            wavelet_texture: per_keep_imgs[headline].1[slot].clone(),
            per_keep: per_keep_imgs
                .iter()
                .map(|(k, a, _)| (*k, a[slot].clone()))
                .collect(),
        });
    }
    for (slot, &i) in grid_held.iter().enumerate() {
        views.push(ViewImages {
            name: held[i].name.clone(),
            input: image_rgb8(&held[i].image),
            model_only: model_only_imgs.1[i].clone(),
            wavelet_texture: per_keep_imgs[headline].2[slot].clone(),
            per_keep: per_keep_imgs
                .iter()
                .map(|(k, _, b)| (*k, b[slot].clone()))
                .collect(),
        });
    }
    let report = EvalReport {
        capture: dir.display().to_string(),
        summary,
        model_only,
        model_only_novel,
        model_only_relit,
        points,
        reference: params.reference.clone(),
    };
    let files = write_report(out, &report, &ReportImages { views })?;
    Ok((report, files))
}

/// `capture.json` of a capture folder (or the file itself when given one).
pub fn capture_json(dir: &Path) -> PathBuf {
    if dir.is_file() {
        dir.to_path_buf()
    } else {
        dir.join("capture.json")
    }
}
