//! `wavetex eval`: build a capture at several keep ratios and measure each model the way the
//! paper does (Figures 10-12): file bytes, patch-space residual RMSE per component, and image
//! RMSE / PSNR of the renderings against the input views and any held-out views (8-bit sRGB over
//! object pixels). Writes `report.json`, plots, figure grids and `index.html` ([`crate::report`]).
//!
//! Object pixels: [`wavetex_capture::mask`] (the mask file beside each view's image folder, else
//! the mesh's centre-ray silhouette). Pixels that the model covers only partly are composited over
//! black, or over the `background` colour the capture declares: never over the reference photo,
//! which would lend the score the answer at the silhouette.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use wavetex_capture::capture::read_image;
use wavetex_capture::image::ImageRgb;
use wavetex_capture::mask::{object_mask_in, object_masks};
use wavetex_capture::source::Root;
use wavetex_capture::spec::load_views_with;
use wavetex_capture::{Capture, ReadParams};
use wavetex_geometry::{Camera, Light};

use crate::build::{code_residual, is_full_turn, residual_components, BuildParams, Built};
use crate::io::linear_to_srgb8;
use crate::model::{Model, RenderOptions, Rendered, ResidualMode};
use crate::progress::NoProgress;
use crate::report::{masked_squared_error, ComponentRmse, ImageScore, Rgb8Image};
use crate::residual::{decode_residual, TexelViews};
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
    /// How the capture and the held-out views are read (confinement, size caps); the held-out
    /// images are confined to the folder of their views document.
    pub read: ReadParams,
    /// Residual codecs to compare (`--codec`, [`crate::table1`]): per keep, each codes the
    /// build's residual and its model is scored like the build's, one curve per codec in
    /// [`EvalReport::codecs`](crate::report::EvalReport::codecs). Empty (the default): the
    /// evaluation is unchanged.
    pub codecs: Vec<crate::table1::Codec>,
    /// Also code the unwrapped images themselves, without a reflection model (`--raw`, as
    /// Eigen-Texture does), with every codec of `codecs`: curves named `CODEC-raw`, files without
    /// the parameter maps, rendered with the residual alone (a relit view then has nothing to
    /// relight: the renderer's transfer factor of a zero model is zero).
    pub raw: bool,
    /// Basis entries' quantizer step of the basis codecs
    /// ([`crate::table1::Table1Params::basis_step`]).
    pub basis_step: f32,
}

impl Default for EvalParams {
    fn default() -> Self {
        Self {
            keeps: vec![0.4, 2.0, 10.0, 26.0, 50.0, 100.0],
            build: BuildParams::default(),
            heldout: None,
            grid_views: 2,
            reference: Vec::new(),
            read: ReadParams::default(),
            codecs: Vec::new(),
            raw: false,
            basis_step: crate::table1::Table1Params::default().basis_step,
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
    /// Linear RGB a rendering is composited over where it does not cover a pixel fully (the
    /// capture's declared background, else black; never the reference image).
    pub background: [f32; 3],
}

/// The capture's own views as targets, with their object masks ([`wavetex_capture::mask`]).
pub fn capture_targets(capture: &Capture) -> Result<Vec<Target>, Error> {
    let masks = object_masks(capture)?;
    capture
        .views
        .iter()
        .zip(masks)
        .map(|(v, mask)| {
            Ok(Target {
                name: v.name.clone(),
                camera: v.camera,
                light: v.light,
                turntable_deg: v.turntable_deg,
                image: v.images()?.unfiltered.clone(),
                mask,
                background: capture.background,
            })
        })
        .collect()
}

/// Held-out views of `file` as targets (images decoded with the capture's encoding), read with
/// the default [`ReadParams`] (confined to the folder of `file`).
pub fn heldout_targets(file: &Path, capture: &Capture) -> Result<Vec<Target>, Error> {
    heldout_targets_with(file, capture, &ReadParams::default())
}

/// [`heldout_targets`] read with `read`.
pub fn heldout_targets_with(
    file: &Path,
    capture: &Capture,
    read: &ReadParams,
) -> Result<Vec<Target>, Error> {
    let specs = load_views_with(file, read)?;
    let dir = file.parent().unwrap_or(Path::new(""));
    let root = Root::new(file, dir, read.allow_outside_paths)?;
    specs
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            let field = format!("views[{i}].unfiltered");
            let image = read_image(file, &field, &s.unfiltered, capture.encoding, read, &root)?;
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
                mask: object_mask_in(&s.unfiltered, &s.camera, &capture.mesh, root.dir())?,
                background: capture.background,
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

/// Composites a rendering (premultiplied by its coverage) over a uniform linear `background`
/// and converts it to 8-bit sRGB. Over black this is exactly what `wavetex render --black` writes.
pub fn to_rgb8(img: &Rendered, bg: [f32; 3]) -> Rgb8Image {
    let mut data = Vec::with_capacity(img.rgb.len() * 3);
    for (rgb, a) in img.rgb.iter().zip(&img.alpha) {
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
/// pixels, and the number of values summed ([`masked_squared_error`]).
fn target_error(img: &Rgb8Image, t: &Target) -> Result<(f64, usize), Error> {
    Ok(masked_squared_error(
        img,
        &image_rgb8(&t.image),
        Some(&t.mask),
    )?)
}

fn pooled_rmse(se: f64, n: usize) -> f64 {
    if n > 0 {
        (se / n as f64).sqrt()
    } else {
        0.0
    }
}

/// One target rendered and scored: its squared 8-bit error over its object pixels, the number
/// of values summed, and the rendering.
pub struct ViewScore {
    /// Sum of squared 8-bit differences.
    pub squared_error: f64,
    /// Values summed (3 per object pixel).
    pub values: usize,
    /// The rendering, composited over the target's background, 8-bit sRGB.
    pub image: Rgb8Image,
}

/// Renders every target once and scores each ([`ViewScore`]), in target order.
pub fn render_scored(
    model: &Model,
    targets: &[Target],
    opts: &RenderOptions,
) -> Result<Vec<ViewScore>, Error> {
    targets
        .par_iter()
        .map(|t| {
            let r = model.render(&t.camera, &t.light, t.turntable_deg, opts);
            let image = to_rgb8(&r, t.background);
            let (squared_error, values) = target_error(&image, t)?;
            Ok(ViewScore {
                squared_error,
                values,
                image,
            })
        })
        .collect()
}

/// Renders every target and returns the RMSE over all their object pixels, plus the renderings.
pub fn score(
    model: &Model,
    targets: &[Target],
    opts: &RenderOptions,
) -> Result<(ImageScore, Vec<Rgb8Image>), Error> {
    let per_view = render_scored(model, targets, opts)?;
    let (se, n) = per_view.iter().fold((0.0, 0usize), |(s, k), v| {
        (s + v.squared_error, k + v.values)
    });
    Ok((
        ImageScore::from_rmse8(pooled_rmse(se, n)),
        per_view.into_iter().map(|v| v.image).collect(),
    ))
}

/// The resampling floor: the unwrapped observations themselves (diffuse + specular per texel;
/// the decoded model where a texel has no observation in that view) rendered back into each
/// captured view and scored like a model: the floor of a residual taken against the plain
/// unwrapping (`BuildParams::residual_prior` off). The default residual, against a re-solve of
/// each view pulled toward the model, can render below it where the model is good.
pub fn resampling_floor(
    capture: &Capture,
    built: &Built,
    targets: &[Target],
) -> Result<f64, Error> {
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
            target_error(&to_rgb8(&r, t.background), t)
        })
        .try_reduce(|| (0.0, 0), |a, b| Ok((a.0 + b.0, a.1 + b.1)))?;
    Ok(pooled_rmse(se, n))
}

/// RMSE (8-bit linear units, x255) between a decoded and an encoded residual over the observed
/// texel-views (`weight > 0`).
fn component_rmse(dec: &TexelViews, enc: &TexelViews, weight: &[f32]) -> f64 {
    let (mut se, mut n) = (0.0f64, 0usize);
    for (i, &wt) in weight.iter().enumerate() {
        if wt > 0.0 {
            for c in 0..3 {
                let d = f64::from(dec.data[i][c] - enc.data[i][c]) * 255.0;
                se += d * d;
            }
            n += 3;
        }
    }
    pooled_rmse(se, n)
}

/// Patch-space RMSE (8-bit linear units, x255) of the decoded residual against the encoder's,
/// over observed texel-views. For [`ResidualMode::Unfiltered`] both fields hold the RMSE of the
/// coded sum ([`eval`] then measures the components with [`separate_residual_rmse`]).
pub fn residual_rmse(built: &Built) -> ComponentRmse {
    let w = &built.encoder.weight;
    let one = |k: usize| component_rmse(&built.model.residual[k], &built.encoder.residual[k], w);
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

/// RMSE per component of the residual coded with the two components separately (as
/// [`ResidualMode::Separate`] would at `keep`), from `built`'s own residual: what a second build
/// in that mode would report, at the cost of its wavelet stage alone.
pub fn separate_residual_rmse(
    capture: &Capture,
    built: &Built,
    keep: f64,
    build: &BuildParams,
) -> Result<ComponentRmse, Error> {
    let enc = &built.encoder;
    let atlas = &built.model.atlas;
    let comps: Vec<TexelViews> = if build.residual_prior {
        crate::build::model_prior_residual(
            &crate::build::ModelPrior {
                capture,
                mesh: &built.model.mesh,
                atlas,
                decoded: &built.model.params,
                conds: &enc.conditions,
                lit: &enc.lit,
                weight: &enc.weight,
                unwrap: &crate::build::residual_unwrap_params(build),
                operators: &wavetex_capture::ViewOperators::none(),
            },
            ResidualMode::Separate,
            0..enc.conditions.len(),
            &NoProgress,
        )?
    } else {
        let (rd, rs) = residual_components(
            atlas,
            &built.model.params,
            &enc.conditions,
            &enc.lit,
            &enc.diffuse,
            &enc.specular,
            &enc.weight,
            &NoProgress,
        );
        vec![rd, rs]
    };
    let params = BuildParams {
        keep,
        ..build.clone()
    };
    let centers: Vec<_> = enc.conditions.iter().map(|c| c.camera_center).collect();
    let surface_w = crate::surface::surface_weights(atlas, &centers);
    let (bytes, _) = code_residual(
        atlas,
        std::borrow::Cow::Borrowed(&comps),
        &enc.weight,
        &surface_w,
        is_full_turn(capture),
        None,
        &params,
    )?;
    let nv = enc.diffuse.n_views;
    let decoded = match params.layout {
        crate::model::Layout::Patches => decode_residual(atlas, &bytes, &params.wavelet, nv)?,
        crate::model::Layout::Surface => {
            crate::surface::decode_surface(atlas, &bytes, &surface_w, &params.wavelet, nv)?
        }
    };
    Ok(ComponentRmse {
        diffuse: component_rmse(&decoded[0], &comps[0], &enc.weight),
        specular: component_rmse(&decoded[1], &comps[1], &enc.weight),
    })
}

#[cfg(feature = "report")]
pub use run::eval;

/// [`eval`]: builds, scores and writes the report (feature `report`, which brings the plot and
/// figure writers).
#[cfg(feature = "report")]
mod run {
    use std::collections::BTreeMap;

    use serde_json::json;

    use super::*;
    use crate::build::build;
    use crate::progress::Progress;
    use crate::report::{
        write_report, CodecCurve, EvalPoint, EvalReport, ReportFiles, ReportImages, ViewImages,
    };
    use crate::table1::{self, Codec, DecodeInput, Residual, Table1Params};

    /// The views a model is scored on: the capture's own and the held-out ones (with which of
    /// those are relit views).
    struct Targets {
        inputs: Vec<Target>,
        held: Vec<Target>,
        relit: Vec<bool>,
    }

    /// Scores of one rendering pass over every target (each view rendered once).
    struct Pass {
        input: ImageScore,
        heldout: Option<ImageScore>,
        novel: Option<ImageScore>,
        relit: Option<ImageScore>,
        input_images: Vec<Rgb8Image>,
        held_images: Vec<Rgb8Image>,
    }

    fn pick(n: usize, k: usize) -> Vec<usize> {
        if n == 0 || k == 0 {
            return Vec::new();
        }
        let k = k.min(n);
        (0..k).map(|i| i * n / k).collect()
    }

    /// Stage 1: the capture's views and the held-out views (`params.heldout`, else
    /// `heldout.json` in the capture folder, if any; `dir` is the folder or its capture.json).
    fn load_targets(dir: &Path, capture: &Capture, params: &EvalParams) -> Result<Targets, Error> {
        let inputs = capture_targets(capture)?;
        let heldout_file = params.heldout.clone().or_else(|| {
            // `dir` may be the capture folder or its capture.json.
            let folder = if dir.is_file() {
                crate::io::parent_dir(dir)
            } else {
                dir
            };
            Some(folder.join("heldout.json")).filter(|p| p.is_file())
        });
        let held = match &heldout_file {
            Some(f) => heldout_targets_with(f, capture, &params.read)?,
            None => Vec::new(),
        };
        let relit = held.iter().map(|t| is_relit(t, capture)).collect();
        Ok(Targets {
            inputs,
            held,
            relit,
        })
    }

    /// Pools the per-view errors of the views `which` selects; `None` when it selects none.
    fn pool(per_view: &[ViewScore], which: impl Fn(usize) -> bool) -> Option<ImageScore> {
        let mut any = false;
        let (mut se, mut n) = (0.0, 0usize);
        for (_, v) in per_view.iter().enumerate().filter(|(i, _)| which(*i)) {
            any = true;
            se += v.squared_error;
            n += v.values;
        }
        any.then(|| ImageScore::from_rmse8(pooled_rmse(se, n)))
    }

    /// Stage 2 (per keep, and once for the reflection model alone): renders every target once
    /// and scores the input views, all held-out views and their novel and relit subsets.
    fn render_pass(model: &Model, t: &Targets, opts: &RenderOptions) -> Result<Pass, Error> {
        let inputs = render_scored(model, &t.inputs, opts)?;
        let held = render_scored(model, &t.held, opts)?;
        Ok(Pass {
            input: pool(&inputs, |_| true).unwrap_or(ImageScore::from_rmse8(0.0)),
            heldout: pool(&held, |_| true),
            novel: pool(&held, |i| !t.relit[i]),
            relit: pool(&held, |i| t.relit[i]),
            input_images: inputs.into_iter().map(|v| v.image).collect(),
            held_images: held.into_iter().map(|v| v.image).collect(),
        })
    }

    /// The report's capture summary, from the first build.
    fn summary(capture: &Capture, built: &Built, t: &Targets) -> serde_json::Value {
        let relit = t.relit.iter().filter(|&&r| r).count();
        json!({
            "views": capture.views.len(),
            "width": capture.image_size().0,
            "height": capture.image_size().1,
            "triangles": built.model.mesh.triangles.len(),
            "texels": built.report.texels,
            "heldout_views": t.held.len(),
            "heldout_novel_views": t.held.len() - relit,
            "heldout_relit_views": relit,
            "residual_mode": built.model.meta.residual,
            "wavelet": built.model.meta.wavelet,
            "fit": built.report.fit,
        })
    }

    /// Stage 3 (per keep): the point of the curve, with the per-component residual figures
    /// (Figure 11): when the model codes the unfiltered sum, the two components of this build's
    /// residual are coded separately at the same keep (its wavelet stage only).
    fn curve_point(
        capture: &Capture,
        built: &Built,
        keep: f64,
        build_params: &BuildParams,
        pass: &Pass,
        seconds: [f64; 2],
    ) -> Result<EvalPoint, Error> {
        let (residual_rmse, coded) = match built.model.meta.residual {
            ResidualMode::Separate => (residual_rmse(built), None),
            ResidualMode::Unfiltered => (
                separate_residual_rmse(capture, built, keep, build_params)?,
                Some(residual_rmse(built).diffuse),
            ),
        };
        let mut s: BTreeMap<String, f64> = built.report.seconds.clone();
        s.insert("build_total".into(), seconds[0]);
        s.insert("render_and_score".into(), seconds[1]);
        Ok(EvalPoint {
            keep,
            bytes: built.report.bytes as u64,
            ratio: built.report.ratio,
            bits_per_coefficient: built.report.bits_per_coefficient,
            residual_rmse,
            input: pass.input,
            heldout: pass.heldout,
            heldout_novel: pass.novel,
            heldout_relit: pass.relit,
            residual_rmse_coded: coded,
            seconds: s,
            sections: built
                .report
                .sections
                .iter()
                .map(|(t, n)| (t.clone(), *n as u64))
                .collect(),
        })
    }

    /// One codec's point at the keep of `built`: the build's residual coded with `codec`, the
    /// model with the decoded residual scored like the build; `bytes` is the whole file with
    /// that codec's section. [`Codec::WaveletPaper`] is the paper's exact mode instead: a
    /// build of its own with per-triangle patches and the two components coded separately.
    #[allow(clippy::too_many_arguments)]
    fn codec_point(
        capture: &Capture,
        built: &Built,
        build_params: &BuildParams,
        codec: Codec,
        comps: &[TexelViews],
        weights: &[f32],
        targets: &Targets,
        params: &EvalParams,
        raw: bool,
        progress: &dyn Progress,
    ) -> Result<EvalPoint, Error> {
        let opts = RenderOptions::default();
        if codec == Codec::WaveletPaper && !raw {
            let t = std::time::Instant::now();
            let paper = BuildParams {
                layout: crate::model::Layout::Patches,
                residual: ResidualMode::Separate,
                ..build_params.clone()
            };
            let b = build(capture, &paper, progress)?;
            let build_s = t.elapsed().as_secs_f64();
            let t = std::time::Instant::now();
            let pass = render_pass(&b.model, targets, &opts)?;
            let render_s = t.elapsed().as_secs_f64();
            return curve_point(
                capture,
                &b,
                build_params.keep,
                &paper,
                &pass,
                [build_s, render_s],
            );
        }
        let tp = Table1Params {
            basis_step: params.basis_step,
            ..Table1Params::from_build(build_params)
        };
        let kept = table1::coded_kept(capture, built, build_params.fill_reach);
        let t = std::time::Instant::now();
        let enc = table1::encode(
            codec,
            &Residual {
                atlas: &built.model.atlas,
                components: comps,
                surface_weights: weights,
                kept: Some(&kept),
            },
            &tp,
        )?;
        let encode_s = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let decoded = table1::decode(
            codec,
            &enc.bytes,
            &DecodeInput {
                atlas: &built.model.atlas,
                n_views: built.model.conditions.len(),
                surface_weights: weights,
                wavelet: &built.model.meta.wavelet,
                limits: crate::Limits::no_limits(),
            },
        )?;
        let decode_s = t.elapsed().as_secs_f64();
        let section = enc.bytes.len();
        let file = if raw {
            table1::raw_file(&built.bytes, codec, enc.bytes)?
        } else {
            table1::file_with_residual(&built.bytes, codec, enc.bytes)?
        };
        let w = &built.encoder.weight;
        let reference: &[TexelViews] = if raw { comps } else { &built.encoder.residual };
        let rmse: Vec<f64> = decoded
            .iter()
            .zip(reference)
            .map(|(d, e)| component_rmse(d, e, w))
            .collect();
        let mut model = built.model.clone();
        if raw {
            model.params.kd.iter_mut().for_each(|x| *x = [0.0; 3]);
            model.params.ks.iter_mut().for_each(|x| *x = [0.0; 3]);
            model.meta.residual = ResidualMode::Unfiltered;
        }
        model.residual = decoded;
        model.file_bytes = file.len();
        let t = std::time::Instant::now();
        let pass = render_pass(&model, targets, &opts)?;
        let render_s = t.elapsed().as_secs_f64();
        let mut sections: BTreeMap<String, u64> = built
            .report
            .sections
            .iter()
            .map(|(t, n)| (t.clone(), *n as u64))
            .collect();
        sections.insert("RESD".into(), section as u64);
        if raw {
            sections.remove("PARM");
        }
        Ok(EvalPoint {
            keep: build_params.keep,
            bytes: file.len() as u64,
            ratio: built.report.raw_bytes as f64 / file.len() as f64,
            bits_per_coefficient: if enc.stored > 0 {
                section as f64 * 8.0 / enc.stored as f64
            } else {
                0.0
            },
            residual_rmse: ComponentRmse {
                diffuse: rmse[0],
                specular: *rmse.last().unwrap_or(&rmse[0]),
            },
            input: pass.input,
            heldout: pass.heldout,
            heldout_novel: pass.novel,
            heldout_relit: pass.relit,
            residual_rmse_coded: Some(rmse.iter().map(|x| x * x).sum::<f64>().sqrt()),
            seconds: BTreeMap::from([
                ("encode".to_string(), encode_s),
                ("decode".to_string(), decode_s),
                ("render_and_score".to_string(), render_s),
            ]),
            sections,
        })
    }

    /// The codecs of the `--raw` curves: all of `params.codecs` but [`Codec::WaveletPaper`],
    /// which on the images would be [`Codec::WaveletPatches`] again.
    fn raw_codecs(params: &EvalParams) -> impl Iterator<Item = Codec> + '_ {
        params
            .codecs
            .iter()
            .copied()
            .filter(move |&c| params.raw && c != Codec::WaveletPaper)
    }

    /// The renderings of the grid views at one keep (input views, held-out views).
    type GridImages = (f64, Vec<Rgb8Image>, Vec<Rgb8Image>);

    /// Stage 4: the figure grids. The headline keep is 2% when evaluated (the paper's figure),
    /// else the median.
    fn figure_views(
        t: &Targets,
        grid: (&[usize], &[usize]),
        model_only: &Pass,
        per_keep: &[GridImages],
    ) -> Vec<ViewImages> {
        let headline = per_keep
            .iter()
            .position(|k| (k.0 - 2.0).abs() < 1e-9)
            .unwrap_or(per_keep.len() / 2);
        let mut views = Vec::new();
        for (slot, &i) in grid.0.iter().enumerate() {
            views.push(ViewImages {
                name: t.inputs[i].name.clone(),
                input: image_rgb8(&t.inputs[i].image),
                model_only: model_only.input_images[i].clone(),
                wavelet_texture: per_keep[headline].1[slot].clone(),
                per_keep: per_keep
                    .iter()
                    .map(|(k, a, _)| (*k, a[slot].clone()))
                    .collect(),
                mask: t.inputs[i].mask.clone(),
            });
        }
        for (slot, &i) in grid.1.iter().enumerate() {
            views.push(ViewImages {
                name: t.held[i].name.clone(),
                input: image_rgb8(&t.held[i].image),
                model_only: model_only.held_images[i].clone(),
                wavelet_texture: per_keep[headline].2[slot].clone(),
                per_keep: per_keep
                    .iter()
                    .map(|(k, _, b)| (*k, b[slot].clone()))
                    .collect(),
                mask: t.held[i].mask.clone(),
            });
        }
        views
    }

    /// Runs the evaluation of the capture in `dir` and writes the report into `out`: per keep
    /// (ascending) a build, one rendering pass over every view, and its curve point; the
    /// reflection model alone once; then the figure grids and the report files.
    pub fn eval(
        dir: &Path,
        params: &EvalParams,
        out: &Path,
        progress: &dyn Progress,
    ) -> Result<(EvalReport, ReportFiles), Error> {
        let capture = Capture::open_with(dir, &params.read)?;
        let capture_file = capture_json(dir);
        let warnings: Vec<String> = capture
            .warnings
            .iter()
            .map(|w| format!("{}: {w}", capture_file.display()))
            .collect();
        for w in &warnings {
            progress.warn(w);
        }
        let targets = load_targets(dir, &capture, params)?;
        let mut keeps = params.keeps.clone();
        keeps.sort_by(f64::total_cmp);
        keeps.dedup();
        let opts = RenderOptions::default();
        let grid_in = pick(targets.inputs.len(), params.grid_views);
        let grid_held = pick(targets.held.len(), params.grid_views);
        let mut points = Vec::new();
        let mut per_keep: Vec<GridImages> = Vec::new();
        let mut model_only: Option<Pass> = None;
        let mut summary_json = json!({});
        let mut curves: Vec<CodecCurve> = params
            .codecs
            .iter()
            .map(|c| CodecCurve {
                codec: c.name().into(),
                points: Vec::new(),
            })
            .chain(raw_codecs(params).map(|c| CodecCurve {
                codec: format!("{}-raw", c.name()),
                points: Vec::new(),
            }))
            .collect();
        // The mesh and the unwrapped views do not depend on keep: made once, and each keep's
        // build starts from them (the same bytes as a build of its own). Its time is counted in
        // the first keep's build time. The preparation is held beside each build's copy of it
        // (eval holds the unwrapped views twice), except in the last (largest) keep's build,
        // which takes them over.
        let mut base = params.build.clone();
        if !params.codecs.is_empty() || params.raw {
            // Table 1 compares codecs on one residual: every codec of `crate::table1` codes
            // the linear residual, so the build's own does too.
            base.residual_domain = crate::ResidualDomain::Linear;
        }
        let t = std::time::Instant::now();
        let mut prepared = Some(crate::build::prepare(&capture, &base, progress)?);
        let mut prepare_s = t.elapsed().as_secs_f64();
        for (i, &keep) in keeps.iter().enumerate() {
            let t = std::time::Instant::now();
            let build_params = BuildParams {
                keep,
                ..base.clone()
            };
            let built = match prepared.take() {
                Some(p) if i + 1 == keeps.len() => {
                    crate::build::build_prepared_last(&capture, p, &build_params, progress)?
                }
                Some(p) => {
                    let built =
                        crate::build::build_prepared(&capture, &p, &build_params, progress)?;
                    prepared = Some(p);
                    built
                }
                // Taken by the last keep alone.
                None => return Err(Error::option("keep", "eval: the preparation was used up")),
            };
            let build_s = t.elapsed().as_secs_f64() + std::mem::take(&mut prepare_s);
            let t = std::time::Instant::now();
            let pass = render_pass(&built.model, &targets, &opts)?;
            let render_s = t.elapsed().as_secs_f64();
            if model_only.is_none() {
                let no = RenderOptions {
                    residual: false,
                    ..opts.clone()
                };
                model_only = Some(render_pass(&built.model, &targets, &no)?);
                summary_json = summary(&capture, &built, &targets);
            }
            points.push(curve_point(
                &capture,
                &built,
                keep,
                &params.build,
                &pass,
                [build_s, render_s],
            )?);
            if !params.codecs.is_empty() {
                let comps = table1::coded_residual(&capture, &built);
                let raw = if params.raw {
                    table1::raw_components(&capture, &built)
                } else {
                    Vec::new()
                };
                let weights = table1::model_surface_weights(&built.model);
                let runs = params
                    .codecs
                    .iter()
                    .map(|&c| (c, false))
                    .chain(raw_codecs(params).map(|c| (c, true)));
                for (curve, (codec, is_raw)) in curves.iter_mut().zip(runs) {
                    curve.points.push(codec_point(
                        &capture,
                        &built,
                        &build_params,
                        codec,
                        if is_raw { &raw } else { &comps },
                        &weights,
                        &targets,
                        params,
                        is_raw,
                        progress,
                    )?);
                }
            }
            per_keep.push((
                keep,
                grid_in
                    .iter()
                    .map(|&i| pass.input_images[i].clone())
                    .collect(),
                grid_held
                    .iter()
                    .map(|&i| pass.held_images[i].clone())
                    .collect(),
            ));
        }
        let views = match &model_only {
            Some(m) => figure_views(&targets, (&grid_in, &grid_held), m, &per_keep),
            None => Vec::new(),
        };
        let report = EvalReport {
            capture: dir.display().to_string(),
            summary: summary_json,
            warnings,
            model_only: model_only.as_ref().map(|m| m.input),
            model_only_novel: model_only.as_ref().and_then(|m| m.novel),
            model_only_relit: model_only.as_ref().and_then(|m| m.relit),
            points,
            reference: params.reference.clone(),
            codecs: curves,
        };
        let files = write_report(out, &report, &ReportImages { views })?;
        Ok((report, files))
    }
}

/// `capture.json` of a capture folder (or the file itself when given one).
pub fn capture_json(dir: &Path) -> PathBuf {
    if dir.is_file() {
        dir.to_path_buf()
    } else {
        dir.join("capture.json")
    }
}
