//! Evaluation report writer: the files of `wavetex eval` / `wavetex demo`.
//!
//! The pipeline measures a capture at several keep ratios and hands the results here as an
//! [`EvalReport`] (numbers, one [`EvalPoint`] per keep ratio) plus [`ReportImages`] (rendered
//! views as [`Rgb8Image`]s). [`write_report`] turns them into a folder that a person can read
//! offline:
//!
//! - `report.json`: the [`EvalReport`], pretty JSON; its key names are a stable contract;
//! - `residual_rmse.{png,svg}`: patch-space residual RMSE per component vs keep % on a log axis
//!   (the paper's Figure 11);
//! - `psnr_bytes.{png,svg}`: image PSNR against the input and held-out views vs file bytes, with
//!   any [`ReferencePoint`] curves (e.g. a video codec) and the reflection-model-only level;
//! - `fig10_NAME.png` per view: reflection model only | Wavelet-Texture | input (Figure 10);
//! - `fig12_NAME.png` per view: the view across the keep ratios, labelled with keep % and bytes
//!   (Figure 12);
//! - `index.html`: one self-contained page with the headline figures, every plot and grid, and a
//!   table of all points with every field.
//!
//! Every file is written atomically (`wavetex_codec::atomic`: a `.wavetex-tmp*` file in the same
//! folder, fsync, rename). Text in the
//! PNGs is drawn with DejaVu Sans embedded from the `dejavu` crate (see `font.rs`), so no
//! system fonts are needed.
//!
//! Image metrics used by the pipeline live here too: [`rmse8`] / [`try_rmse8`] (8-bit RGB RMSE,
//! optionally over a mask of object pixels) and [`psnr_from_rmse8`].
//!
//! Modules: `metrics` (images and scores), and with the `report` feature `font` (embedded
//! font), `plots` (charts), `grids` (figure image grids), `html` (index page), `files` (atomic
//! writes, PNG encoding). Without the feature the report's types and metrics remain.

#[cfg(feature = "report")]
mod files;
#[cfg(feature = "report")]
mod font;
#[cfg(feature = "report")]
mod grids;
#[cfg(feature = "report")]
mod html;
mod metrics;
#[cfg(feature = "report")]
mod plots;

use std::collections::BTreeMap;
#[cfg(feature = "report")]
use std::path::Path;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

pub use metrics::{
    masked_squared_error, psnr_from_rmse8, rmse8, try_rmse8, Rgb8Image, PSNR_CAP_DB,
};

/// Everything measured on one capture: the content of `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Capture folder path or name.
    pub capture: String,
    /// Free-form capture summary (views, image size, texels, ...).
    pub summary: serde_json::Value,
    /// The capture's warnings (`wavetex_capture::Warning`, as `FILE: FIELD: MESSAGE`), the
    /// same that `capture check` prints; empty when there are none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// The reflection model alone (no residual) scored against the input views.
    pub model_only: Option<ImageScore>,
    /// The reflection model alone against the held-out novel views.
    #[serde(default)]
    pub model_only_novel: Option<ImageScore>,
    /// The reflection model alone against the held-out relit views.
    #[serde(default)]
    pub model_only_relit: Option<ImageScore>,
    /// One point per keep ratio, ascending keep.
    pub points: Vec<EvalPoint>,
    /// Optional external rate/distortion curves (e.g. a video codec), drawn on the PSNR plot.
    #[serde(default)]
    pub reference: Vec<ReferencePoint>,
    /// One curve per residual codec of `eval --codec` (`crate::table1`), each point coding the
    /// residual of the build at that keep; absent without `--codec`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub codecs: Vec<CodecCurve>,
}

/// The rate–distortion curve of one residual codec (`eval --codec`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CodecCurve {
    /// Codec name (`crate::table1::Codec::name`).
    pub codec: String,
    /// One point per keep, ascending: `bytes` is the whole file with that codec's residual
    /// section; `residual_rmse` both fields the RMSE of the coded residual (8-bit linear units,
    /// observed texel-views); `sections["RESD"]` the codec's section.
    pub points: Vec<EvalPoint>,
}

/// The measurements at one keep ratio.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalPoint {
    /// Percentage of wavelet coefficients kept.
    pub keep: f64,
    /// Size of the `.wtex` file in bytes.
    pub bytes: u64,
    /// Compression ratio: raw 8-bit unfiltered image bytes / file bytes.
    pub ratio: f64,
    /// Coded bits per kept coefficient.
    pub bits_per_coefficient: f64,
    /// Patch-space residual RMSE per component, 8-bit units (Figure 11).
    pub residual_rmse: ComponentRmse,
    /// Rendered views vs the input views (8-bit sRGB, object pixels).
    pub input: ImageScore,
    /// Rendered views vs held-out views; `None` (JSON `null`) when there are none.
    pub heldout: Option<ImageScore>,
    /// Held-out views at new camera positions (novel views).
    #[serde(default)]
    pub heldout_novel: Option<ImageScore>,
    /// Held-out views at a captured camera position under a moved light (relit views).
    #[serde(default)]
    pub heldout_relit: Option<ImageScore>,
    /// RMSE (8-bit linear units) of the residual as coded by this model (for the unfiltered
    /// mode: the sum of both components); `residual_rmse` is always per component.
    #[serde(default)]
    pub residual_rmse_coded: Option<f64>,
    /// Wall time per pipeline stage in seconds.
    #[serde(default)]
    pub seconds: BTreeMap<String, f64>,
    /// Bytes per `.wtex` file section.
    #[serde(default)]
    pub sections: BTreeMap<String, u64>,
}

/// Residual RMSE of the diffuse and specular components, 8-bit units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ComponentRmse {
    /// Diffuse component.
    pub diffuse: f64,
    /// Specular component.
    pub specular: f64,
}

/// An image-space score: RMSE in 8-bit units and the PSNR derived from it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImageScore {
    /// RMSE over object pixels and RGB channels, 8-bit units.
    pub rmse8: f64,
    /// `psnr_from_rmse8(rmse8)` in dB.
    pub psnr: f64,
}

impl ImageScore {
    /// Score from an 8-bit RMSE, PSNR via [`psnr_from_rmse8`].
    pub fn from_rmse8(rmse8: f64) -> Self {
        Self {
            rmse8,
            psnr: psnr_from_rmse8(rmse8),
        }
    }
}

/// One point of an external rate/distortion curve; points sharing a `label` form one curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferencePoint {
    /// Curve name, e.g. `"AV1"`.
    pub label: String,
    /// Encoded size in bytes.
    pub bytes: u64,
    /// Image RMSE in 8-bit units.
    pub rmse8: f64,
}

/// The images of one view for the figure grids. For a held-out view `input` is the ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewImages {
    /// View name, used in file names (sanitised) and labels.
    pub name: String,
    /// The captured (or held-out ground-truth) image.
    pub input: Rgb8Image,
    /// The reflection model alone.
    pub model_only: Rgb8Image,
    /// Wavelet-Texture rendering at the headline keep ratio.
    pub wavelet_texture: Rgb8Image,
    /// Wavelet-Texture renderings per keep ratio (percent, image), in display order.
    pub per_keep: Vec<(f64, Rgb8Image)>,
    /// The object pixels (row-major) each panel's RMSE is taken over; empty: every pixel.
    pub mask: Vec<bool>,
}

/// All views for the figure grids.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReportImages {
    /// One entry per view shown; may be empty (then no grids are written).
    pub views: Vec<ViewImages>,
}

/// The files [`write_report`] wrote.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReportFiles {
    /// `report.json`.
    pub json: PathBuf,
    /// Plot files: PNG and SVG of each plot.
    pub plots: Vec<PathBuf>,
    /// Figure grids, `fig10_*.png` and `fig12_*.png`.
    pub grids: Vec<PathBuf>,
    /// `index.html`.
    pub index: PathBuf,
}

impl ReportFiles {
    /// Every path written, in write order.
    pub fn all(&self) -> Vec<PathBuf> {
        let mut v = vec![self.json.clone()];
        v.extend(self.plots.iter().cloned());
        v.extend(self.grids.iter().cloned());
        v.push(self.index.clone());
        v
    }
}

/// Errors of the report writer, by cause.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Creating, writing or renaming a file failed.
    #[error("I/O error on {}: {cause}", path.display())]
    Io {
        /// The file or folder concerned.
        path: PathBuf,
        /// The underlying error (shown in the message, so not chained as a `source`).
        cause: std::io::Error,
    },
    /// Drawing a plot or figure failed.
    #[error("plotting failed ({what})")]
    Plot {
        /// What was being drawn and why it failed.
        what: String,
    },
    /// Encoding an image or the JSON failed.
    #[error("encoding {what} failed: {message}")]
    Encode {
        /// The file being encoded.
        what: String,
        /// The encoder's message.
        message: String,
    },
    /// An input image or mask is inconsistent (buffer length, size mismatch, empty).
    #[error("invalid input {what}: {message}")]
    InvalidInput {
        /// Which input, e.g. `views[0].input`.
        what: String,
        /// What is wrong with it.
        message: String,
    },
    /// A figure would exceed the pixel limit.
    #[error("figure {what} too large: {pixels} pixels (limit {limit})")]
    Limit {
        /// Which figure.
        what: String,
        /// Pixels it would have.
        pixels: u64,
        /// The limit.
        limit: u64,
    },
}

/// Write the whole report into `dir` (created if missing): `report.json`, both plots as PNG and
/// SVG, the Figure 10 and 12 grids of every view in `images`, and `index.html`.
///
/// Existing files of the same names are replaced atomically; other files in `dir` are left alone.
/// (Feature `report`.)
#[cfg(feature = "report")]
pub fn write_report(
    dir: &Path,
    report: &EvalReport,
    images: &ReportImages,
) -> Result<ReportFiles, ReportError> {
    std::fs::create_dir_all(dir).map_err(|cause| ReportError::Io {
        path: dir.to_path_buf(),
        cause,
    })?;
    let mut files = ReportFiles::default();

    let json = serde_json::to_string_pretty(report).map_err(|e| ReportError::Encode {
        what: "report.json".into(),
        message: e.to_string(),
    })?;
    files.json = files::write_atomic(dir, "report.json", json.as_bytes())?;

    for plot in plots::render_plots(report)? {
        files
            .plots
            .push(files::write_png(dir, &plot.png_name, &plot.png)?);
        files.plots.push(files::write_atomic(
            dir,
            &plot.svg_name,
            plot.svg.as_bytes(),
        )?);
    }

    let names = grids::unique_names(images.views.iter().map(|v| v.name.as_str()));
    let mut grid_entries = Vec::with_capacity(images.views.len());
    for (i, (view, stem)) in images.views.iter().zip(&names).enumerate() {
        let fig10 = grids::fig10(view, i)?;
        let fig10_name = format!("fig10_{stem}.png");
        files
            .grids
            .push(files::write_png(dir, &fig10_name, &fig10)?);
        let fig12_name = if view.per_keep.is_empty() {
            None
        } else {
            let fig12 = grids::fig12(view, i, &report.points)?;
            let name = format!("fig12_{stem}.png");
            files.grids.push(files::write_png(dir, &name, &fig12)?);
            Some(name)
        };
        grid_entries.push(html::GridEntry {
            view: view.name.clone(),
            fig10: fig10_name,
            fig12: fig12_name,
        });
    }

    let plot_names: Vec<&str> = files
        .plots
        .iter()
        .filter_map(|p| p.file_name().and_then(|n| n.to_str()))
        .collect();
    let page = html::index_html(report, &plot_names, &grid_entries);
    files.index = files::write_atomic(dir, "index.html", page.as_bytes())?;
    Ok(files)
}
