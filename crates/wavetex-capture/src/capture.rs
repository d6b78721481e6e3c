//! [`Capture::open`]: parse and validate `capture.json`, load the mesh, decode every image (in
//! parallel) to linear RGB with validity, check image sizes against the cameras and compute the gain.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use wavetex_geometry::{Camera, Light, Mesh};

use crate::image::ImageRgb;
use crate::separate::white_gain;
use crate::spec::{parse_capture, Encoding, GainSource, ViewSpec};
use crate::CaptureError;

/// One view of a capture with its decoded images.
#[derive(Debug, Clone)]
pub struct View {
    /// View name.
    pub name: String,
    /// Camera.
    pub camera: Camera,
    /// Light.
    pub light: Light,
    /// Turntable angle in degrees, if given.
    pub turntable_deg: Option<f64>,
    /// Unfiltered image (diffuse + specular), linear RGB.
    pub unfiltered: ImageRgb,
    /// Filtered image (diffuse, scaled by the filters), linear RGB.
    pub filtered: ImageRgb,
    /// Path of the unfiltered image file (its object mask is found beside it, [`crate::mask`]);
    /// empty for a capture made in memory.
    pub unfiltered_path: PathBuf,
}

/// A capture, read and validated.
#[derive(Debug, Clone)]
pub struct Capture {
    /// The capture folder.
    pub source: PathBuf,
    /// Integer pixel encoding declared by the capture.
    pub encoding: Encoding,
    /// Object mesh in world coordinates.
    pub mesh: Mesh,
    /// Per-channel gain: `I_d = gain * I_filtered`.
    pub gain: [f64; 3],
    /// Where the gain came from.
    pub gain_source: GainSource,
    /// Linear RGB behind the object (`capture.json`'s optional `background`, else black).
    pub background: [f32; 3],
    /// Views in capture order.
    pub views: Vec<View>,
}

/// Reads both images of a view and checks their sizes against the camera.
/// `index` is the view's position in `views[]` of `file` (for error paths).
pub fn read_view_images(
    file: &Path,
    index: usize,
    spec: &ViewSpec,
    encoding: Encoding,
) -> Result<(ImageRgb, ImageRgb), CaptureError> {
    let read = |path: &Path, field: &str| -> Result<ImageRgb, CaptureError> {
        let img = ImageRgb::read(path, encoding)?;
        let (w, h) = (spec.camera.width, spec.camera.height);
        if img.width != w || img.height != h {
            return Err(CaptureError::invalid(
                path,
                format!("views[{index}].{field}"),
                format!(
                    "image is {}x{} but views[{index}].camera is {w}x{h} (in {})",
                    img.width,
                    img.height,
                    file.display()
                ),
            ));
        }
        Ok(img)
    };
    Ok((
        read(&spec.unfiltered, "unfiltered")?,
        read(&spec.filtered, "filtered")?,
    ))
}

impl Capture {
    /// Opens the capture in folder `dir` (reading `dir/capture.json`).
    pub fn open(dir: &Path) -> Result<Capture, CaptureError> {
        Self::open_file(&dir.join("capture.json"))
    }

    /// Opens a capture from the path of its `capture.json`.
    pub fn open_file(file: &Path) -> Result<Capture, CaptureError> {
        let spec = parse_capture(file)?;
        let mesh = Mesh::load(&spec.mesh).map_err(|e| CaptureError::Mesh {
            path: spec.mesh.clone(),
            message: e.to_string(),
        })?;
        if mesh.triangles.is_empty() {
            return Err(CaptureError::Mesh {
                path: spec.mesh.clone(),
                message: "mesh has no valid triangle".into(),
            });
        }
        // Decode in parallel; collecting in order keeps the first error deterministic.
        let images: Vec<Result<(ImageRgb, ImageRgb), CaptureError>> = spec
            .views
            .par_iter()
            .enumerate()
            .map(|(i, v)| read_view_images(file, i, v, spec.encoding))
            .collect();
        let mut views = Vec::with_capacity(spec.views.len());
        for (v, imgs) in spec.views.iter().zip(images) {
            let (unfiltered, filtered) = imgs?;
            views.push(View {
                name: v.name.clone(),
                camera: v.camera,
                light: v.light,
                turntable_deg: v.turntable_deg,
                unfiltered,
                filtered,
                unfiltered_path: v.unfiltered.clone(),
            });
        }
        let gain = match &spec.gain {
            GainSource::Given(g) => *g,
            GainSource::WhiteReference {
                unfiltered,
                filtered,
            } => {
                let (u, f) = rayon::join(
                    || ImageRgb::read(unfiltered, spec.encoding),
                    || ImageRgb::read(filtered, spec.encoding),
                );
                white_gain(&u?, unfiltered, &f?, filtered)?
            }
        };
        Ok(Capture {
            source: spec.dir.clone(),
            encoding: spec.encoding,
            mesh,
            gain,
            gain_source: spec.gain,
            background: spec.background.map(|b| b as f32),
            views,
        })
    }

    /// Gain as `f32`.
    pub fn gain_f32(&self) -> [f32; 3] {
        self.gain.map(|g| g as f32)
    }

    /// Cameras of all views, in order.
    pub fn cameras(&self) -> Vec<Camera> {
        self.views.iter().map(|v| v.camera).collect()
    }

    /// Width and height of the first view (all views are checked against their own camera).
    pub fn image_size(&self) -> (u32, u32) {
        self.views
            .first()
            .map(|v| (v.camera.width, v.camera.height))
            .unwrap_or((0, 0))
    }
}
