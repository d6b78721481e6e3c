//! `wavetex separation-report`: each separation's diffuse error against a synthetic capture's
//! truth, by viewing angle, and the whole pipeline's input RMSE at equal bytes (issue #17).
//!
//! The truth is the capture's true diffuse reflection per view, as `wavetex synth` writes it
//! (`truth.json`'s `diffuse_images`, a path template with `{name}`: the diffuse layer alone,
//! exposed like the photographs, without noise). For every method the capture is built (at a
//! keep, or at a target size by [`crate::rate`]); the truth images are unwrapped onto that build's
//! atlas with the same least squares (so unwrapping's own error cancels), and the build's
//! separated diffuse ([`crate::build::EncoderSide::diffuse`]) is compared with them over the
//! texel-views the build observed (weight > 0), all channels: RMSE in linear radiance and
//! relative to the RMS of the true diffuse, overall and by viewing angle (the angle between the
//! texel's mesh normal and the direction to the camera; bands split at
//! [`SepReportParams::bands_deg`]). The input RMSE is scored as `eval` scores it (8-bit sRGB over
//! the object masks). A method that cannot run on the capture (a polarizer separation without
//! filtered photographs, colours too close for the dichromatic model) is reported with its
//! error, not fatal.

use std::path::{Path, PathBuf};

use serde::Serialize;
use wavetex_capture::capture::{read_image, ImageSource, View};
use wavetex_capture::source::{ReadParams, Root};
use wavetex_capture::spec::SeparationKind;
use wavetex_capture::unwrap::unwrap_mesh;
use wavetex_capture::Capture;

use crate::build::{build, unwrap_params, BuildParams, Built};
use crate::eval::{capture_targets, score};
use crate::model::RenderOptions;
use crate::progress::{NoProgress, Progress};
use crate::rate::{build_to_target, RateParams, RateTarget};
use crate::separation::Separation;
use crate::Error;

/// Options of [`separation_report`].
#[derive(Debug, Clone)]
pub struct SepReportParams {
    /// The separations compared, in order.
    pub methods: Vec<Separation>,
    /// Build options (their `separation` is replaced by each method in turn).
    pub build: BuildParams,
    /// Build every method to this file size (bytes) instead of at `build.keep`.
    pub target_bytes: Option<usize>,
    /// The size search.
    pub rate: RateParams,
    /// Viewing angles (degrees) where the bands split: below the first, between, above the
    /// second.
    pub bands_deg: [f64; 2],
}

impl Default for SepReportParams {
    fn default() -> Self {
        Self {
            methods: vec![
                Separation::Circular,
                Separation::Linear,
                Separation::Color,
                Separation::Multiview,
            ],
            build: BuildParams::default(),
            target_bytes: None,
            rate: RateParams::default(),
            bands_deg: [60.0, 80.0],
        }
    }
}

/// The diffuse error over one set of texel-views.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BandError {
    /// Lowest viewing angle of the band, degrees.
    pub from_deg: f64,
    /// Highest viewing angle of the band, degrees.
    pub to_deg: f64,
    /// Observed texel-views in the band.
    pub texel_views: usize,
    /// RMSE of the separated diffuse against the truth (linear radiance, all channels).
    pub rmse: f64,
    /// `rmse` over the RMS of the true diffuse in the band.
    pub relative: f64,
}

/// One method's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodReport {
    /// The separation's name.
    pub method: String,
    /// Why the method could not run on this capture (the other fields are then empty).
    pub error: Option<String>,
    /// Diffuse error over every observed texel-view.
    pub all: Option<BandError>,
    /// Diffuse error per viewing-angle band.
    pub bands: Vec<BandError>,
    /// File bytes of the build.
    pub bytes: usize,
    /// Keep percentage of the build.
    pub keep: f64,
    /// Input-view RMSE (8-bit sRGB over the object masks).
    pub input_rmse8: Option<f64>,
    /// With a target size: whether the build is within the search's tolerance of it.
    pub within_tolerance: Option<bool>,
}

/// The report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeparationReport {
    /// The capture folder.
    pub capture: PathBuf,
    /// The capture's separation kind (`mixed` when the views differ).
    pub kind: String,
    /// The target size, when one was asked.
    pub target_bytes: Option<usize>,
    /// Per method, in the order asked.
    pub methods: Vec<MethodReport>,
}

/// The true diffuse images of `capture` named by its `truth.json`.
pub fn truth_diffuse(capture: &Capture) -> Result<Vec<wavetex_capture::ImageRgb>, Error> {
    let file = capture.source.join("truth.json");
    let text = std::fs::read_to_string(&file).map_err(|cause| Error::Io {
        path: file.clone(),
        cause,
    })?;
    let doc: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::invalid(&file, "", format!("invalid JSON: {e}")))?;
    let template = doc
        .get("diffuse_images")
        .and_then(|v| v.as_str())
        .ok_or_else(|| {
            Error::invalid(
                &file,
                "diffuse_images",
                "missing: the capture's true diffuse images are needed (captures written by \
                 `wavetex synth` name them)",
            )
        })?;
    if !template.contains("{name}") {
        return Err(Error::invalid(
            &file,
            "diffuse_images",
            format!("{template:?} has no {{name}} for the view name"),
        ));
    }
    let root = match &capture.root {
        Some(_) => Root::new(&file, &capture.source, false)?,
        None => Root::unconfined(),
    };
    capture
        .views
        .iter()
        .map(|v| {
            let path = capture.source.join(template.replace("{name}", &v.name));
            let img = read_image(
                &file,
                "diffuse_images",
                &path,
                capture.encoding,
                &ReadParams::default(),
                &root,
            )?;
            if img.width != v.camera.width || img.height != v.camera.height {
                return Err(Error::invalid(
                    &path,
                    "diffuse_images",
                    format!(
                        "image is {}x{}, view {} is {}x{}",
                        img.width, img.height, v.name, v.camera.width, v.camera.height
                    ),
                ));
            }
            Ok(img)
        })
        .collect()
}

/// The truth unwrapped onto `built`'s atlas (view-major texel values).
fn truth_texels(
    capture: &Capture,
    truth: &[wavetex_capture::ImageRgb],
    built: &Built,
    params: &BuildParams,
    method: Separation,
) -> Result<wavetex_geometry::TexelViews, Error> {
    // The capture with the truth in place of the crossed-polarizer photographs (gain 1), each
    // with the validity of the image the method's diffuse came from (the filtered photograph
    // for a polarizer separation, else the unfiltered one): unwrapping solves it over exactly the
    // pixels and texels the build solved the separated diffuse over.
    let views: Vec<View> = capture
        .views
        .iter()
        .zip(truth)
        .map(|(v, t)| {
            let v = v.images()?;
            let mut img = t.clone();
            let source = match (&v.filtered, method.needs_filtered()) {
                (Some(f), true) => f,
                _ => &v.unfiltered,
            };
            img.valid.clone_from(&source.valid);
            Ok(View {
                name: v.name.clone(),
                camera: v.camera,
                light: v.light,
                turntable_deg: v.turntable_deg,
                unfiltered: v.unfiltered.clone(),
                separation: SeparationKind::Circular,
                filtered: Some(img),
                parallel: v.parallel.clone(),
                unfiltered_path: PathBuf::new(),
                source: ImageSource::Held,
            })
        })
        .collect::<Result<_, Error>>()?;
    let cap = Capture {
        source: capture.source.clone(),
        encoding: capture.encoding,
        mesh: capture.mesh.clone(),
        gain: [1.0; 3],
        gain_source: wavetex_capture::spec::GainSource::Given([1.0; 3]),
        background: capture.background,
        separation: SeparationKind::Circular,
        analyzer_deg: capture.analyzer_deg,
        views,
        warnings: Vec::new(),
        root: capture.root.clone(),
        max_view_work_bytes: capture.max_view_work_bytes,
        max_texel_view_bytes: capture.max_texel_view_bytes,
        texel_view_room: capture.texel_view_room.clone(),
    };
    let u = unwrap_mesh(&cap, &built.model.mesh, &unwrap_params(params), &|| {})?;
    Ok(u.diffuse)
}

/// Diffuse errors of `built` against `truth` (overall, per band).
fn errors(
    capture: &Capture,
    built: &Built,
    truth: &wavetex_geometry::TexelViews,
    bands: [f64; 2],
) -> (BandError, Vec<BandError>) {
    let atlas = &built.model.atlas;
    let enc = &built.encoder;
    let nt = atlas.texel_count;
    let pos = atlas.texel_positions();
    let nrm = atlas.texel_normals();
    let edges = [0.0, bands[0], bands[1], 90.0];
    // Per band (the last index: all): sum of squared errors, sum of squared truth, count.
    let mut acc = [[0.0f64; 3]; 4];
    for (v, view) in capture.views.iter().enumerate() {
        let c = view.camera.center();
        for t in 0..nt {
            let k = v * nt + t;
            if enc.weight[k] <= 0.0 {
                continue;
            }
            let to_cam = (c - pos[t]).normalize();
            let deg = nrm[t].dot(&to_cam).clamp(-1.0, 1.0).acos().to_degrees();
            let band = if deg < edges[1] {
                0
            } else if deg < edges[2] {
                1
            } else {
                2
            };
            let (d, tr) = (enc.diffuse.data[k], truth.data[k]);
            let (mut se, mut st) = (0.0, 0.0);
            for ch in 0..3 {
                se += (f64::from(d[ch]) - f64::from(tr[ch])).powi(2);
                st += f64::from(tr[ch]).powi(2);
            }
            for b in [band, 3] {
                acc[b][0] += se;
                acc[b][1] += st;
                acc[b][2] += 1.0;
            }
        }
    }
    let make = |a: [f64; 3], from_deg: f64, to_deg: f64| {
        let n = a[2] * 3.0;
        BandError {
            from_deg,
            to_deg,
            texel_views: a[2] as usize,
            rmse: if n > 0.0 { (a[0] / n).sqrt() } else { 0.0 },
            relative: if a[1] > 0.0 {
                (a[0] / a[1]).sqrt()
            } else {
                0.0
            },
        }
    };
    let per: Vec<BandError> = (0..3)
        .map(|b| make(acc[b], edges[b], edges[b + 1]))
        .collect();
    (make(acc[3], 0.0, 90.0), per)
}

/// Builds `capture` with every method of `params` and measures each against the truth of
/// `truth.json` (module doc). `progress` advances once per method.
pub fn separation_report(
    capture: &Capture,
    params: &SepReportParams,
    progress: &dyn Progress,
) -> Result<SeparationReport, Error> {
    let [a, b] = params.bands_deg;
    if !(a.is_finite() && b.is_finite() && 0.0 < a && a < b && b < 90.0) {
        return Err(Error::option(
            "bands",
            format!("need 0 < first < second < 90 degrees, got {a}, {b}"),
        ));
    }
    if params.methods.is_empty() {
        return Err(Error::option("methods", "no separation to compare"));
    }
    let truth = truth_diffuse(capture)?;
    let targets = capture_targets(capture)?;
    let t0 = std::time::Instant::now();
    progress.begin("separations", params.methods.len() as u64);
    let mut methods = Vec::new();
    for &m in &params.methods {
        let bp = BuildParams {
            separation: Some(m),
            ..params.build.clone()
        };
        let result = match params.target_bytes {
            Some(n) => build_to_target(
                capture,
                &bp,
                RateTarget::Bytes(n),
                &params.rate,
                &NoProgress,
            )
            .map(|(b, r)| (b, Some(r.within_tolerance))),
            None => build(capture, &bp, &NoProgress).map(|b| (b, None)),
        };
        let report = match result {
            Err(e) => MethodReport {
                method: m.name().into(),
                error: Some(e.to_string()),
                all: None,
                bands: Vec::new(),
                bytes: 0,
                keep: bp.keep,
                input_rmse8: None,
                within_tolerance: None,
            },
            Ok((built, within)) => {
                let tt = truth_texels(capture, &truth, &built, &bp, m)?;
                let (all, bands) = errors(capture, &built, &tt, params.bands_deg);
                let rmse = score(&built.model, &targets, &RenderOptions::default())?
                    .0
                    .rmse8;
                MethodReport {
                    method: m.name().into(),
                    error: None,
                    all: Some(all),
                    bands,
                    bytes: built.bytes.len(),
                    keep: built.model.meta.keep,
                    input_rmse8: Some(rmse),
                    within_tolerance: within,
                }
            }
        };
        methods.push(report);
        progress.advance(1);
    }
    progress.end("separations", t0.elapsed().as_secs_f64());
    Ok(SeparationReport {
        capture: capture.source.clone(),
        kind: capture
            .uniform_separation()
            .map_or("mixed", |k| k.name())
            .to_string(),
        target_bytes: params.target_bytes,
        methods,
    })
}

impl std::fmt::Display for SeparationReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "capture {} (separation {}){}",
            self.capture.display(),
            self.kind,
            self.target_bytes
                .map(|n| format!(", builds at {n} bytes"))
                .unwrap_or_default()
        )?;
        let head: Vec<String> = self
            .methods
            .iter()
            .find_map(|m| (!m.bands.is_empty()).then_some(&m.bands))
            .map(|b| {
                b.iter()
                    .map(|x| format!("{:.0}-{:.0} deg", x.from_deg, x.to_deg))
                    .collect()
            })
            .unwrap_or_default();
        writeln!(
            f,
            "diffuse RMSE (relative to the true diffuse's RMS; texel-views)\n{:<10} {:>18} {}  {:>8} {:>6} {:>8}",
            "method",
            "all",
            head.iter()
                .map(|h| format!("{h:>18}"))
                .collect::<Vec<_>>()
                .join(" "),
            "bytes",
            "keep",
            "input"
        )?;
        let cell = |b: &BandError| {
            format!(
                "{:>18}",
                format!(
                    "{:.4} ({:.1}%; {})",
                    b.rmse,
                    100.0 * b.relative,
                    b.texel_views
                )
            )
        };
        for m in &self.methods {
            match &m.all {
                None => writeln!(
                    f,
                    "{:<10} refused: {}",
                    m.method,
                    m.error.as_deref().unwrap_or("no result")
                )?,
                Some(all) => {
                    let bands: Vec<String> = m.bands.iter().map(cell).collect();
                    writeln!(
                        f,
                        "{:<10} {} {}  {:>8} {:>6.2} {:>8.3}",
                        m.method,
                        cell(all),
                        bands.join(" "),
                        m.bytes,
                        m.keep,
                        m.input_rmse8.unwrap_or(f64::NAN)
                    )?;
                }
            }
        }
        Ok(())
    }
}

/// Writes `report` as JSON to `path` (atomically).
pub fn write_report(path: &Path, report: &SeparationReport) -> Result<(), Error> {
    crate::io::write_json_atomic(path, report)
}
