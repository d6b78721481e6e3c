//! [`Capture::open`]: parse and validate `capture.json`, load the mesh, decode every image (in
//! parallel) to linear RGB with validity, check image sizes against the cameras and compute the gain.
//! When the decoded images would take more than [`ReadParams::max_held_image_bytes`], each view
//! is decoded, checked and dropped, and its [`View`] keeps only where its files are
//! ([`ImageSource::Files`]); [`View::images`] decodes them again where they are used, so a
//! build holds a few views' images at a time, not the capture's.
//! Every file is read through [`Root::resolve`] (confined to the capture folder unless
//! [`ReadParams::allow_outside_paths`]) under the caps of [`ReadParams`]; the whole-capture
//! checks of [`crate::checks`] run last, so `capture check` refuses what `build` would.

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayon::prelude::*;
use wavetex_geometry::{Camera, Light, Mesh};

use crate::checks::{check_capture, ViewContent, Warning};
use crate::image::ImageRgb;
use crate::separate::white_gain;
use crate::source::{ReadParams, Root};
use crate::spec::{parse_capture_with, Encoding, GainSource, SeparationKind, ViewSpec};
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
    /// The view's separation kind.
    pub separation: SeparationKind,
    /// Filtered image through crossed polarizers (diffuse, scaled by the filters), linear RGB;
    /// `None` for kind `none`.
    pub filtered: Option<ImageRgb>,
    /// Image through parallel linear polarizers (kind `linear`, when given), linear RGB.
    pub parallel: Option<ImageRgb>,
    /// Path of the unfiltered image file (its object mask is found beside it, [`crate::mask`]);
    /// empty for a capture made in memory.
    pub unfiltered_path: PathBuf,
    /// Whether the image fields above hold the images ([`ImageSource::Held`]) or are empty
    /// placeholders for images read again by [`View::images`].
    pub source: ImageSource,
}

/// Where a [`View`]'s images are.
#[derive(Debug, Clone, Default)]
pub enum ImageSource {
    /// Decoded, in the view's image fields.
    #[default]
    Held,
    /// In files, decoded again each time [`View::images`] is called; the view's image fields are
    /// 0 x 0 placeholders (`filtered` and `parallel` are `Some` where the view has them).
    Files(Arc<ViewFiles>),
}

/// What [`View::images`] needs to read a view's images again: the same document, confinement
/// and caps as when the capture was opened.
#[derive(Debug)]
pub struct ViewFiles {
    file: PathBuf,
    index: usize,
    spec: ViewSpec,
    encoding: Encoding,
    params: ReadParams,
    root: Root,
}

impl View {
    /// The view with its images: itself when they are held, else a copy with them decoded from
    /// their files (checked against the camera again, errors naming `views[i].<field>`).
    pub fn images(&self) -> Result<Cow<'_, View>, CaptureError> {
        match &self.source {
            ImageSource::Held => Ok(Cow::Borrowed(self)),
            ImageSource::Files(f) => {
                let (unfiltered, filtered, parallel) = read_view_images_with(
                    &f.file, f.index, &f.spec, f.encoding, &f.params, &f.root,
                )?;
                Ok(Cow::Owned(View {
                    name: self.name.clone(),
                    camera: self.camera,
                    light: self.light,
                    turntable_deg: self.turntable_deg,
                    unfiltered,
                    separation: self.separation,
                    filtered,
                    parallel,
                    unfiltered_path: self.unfiltered_path.clone(),
                    source: ImageSource::Held,
                }))
            }
        }
    }

    /// Whether the image fields hold the images (else [`View::images`] reads them).
    pub fn images_held(&self) -> bool {
        matches!(self.source, ImageSource::Held)
    }
}

/// Bytes that the decoded images of `views` take: per pixel 12 (linear RGB `f32`) and 1
/// (validity) for each image a view has.
pub fn decoded_image_bytes(views: &[ViewSpec]) -> u64 {
    views
        .iter()
        .map(|v| {
            let images = 1 + u64::from(v.filtered.is_some()) + u64::from(v.parallel.is_some());
            u64::from(v.camera.width) * u64::from(v.camera.height) * 13 * images
        })
        .sum()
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
    /// The document's separation kind (each view has its own, [`View::separation`]).
    pub separation: SeparationKind,
    /// Transmission axis of the camera's crossed linear polarizer in the image, degrees from
    /// +x toward +y (`analyzer_deg`; kind `linear`).
    pub analyzer_deg: f64,
    /// Views in capture order.
    pub views: Vec<View>,
    /// What looked wrong but did not stop the capture ([`crate::checks`]), in a fixed order.
    pub warnings: Vec<Warning>,
    /// The folder every file of the capture was confined to (resolved), `None` when outside
    /// paths were allowed or the capture was made in memory. Object masks are confined to it too.
    pub root: Option<PathBuf>,
    /// Most bytes the views being unwrapped or re-solved at one time may take together
    /// ([`crate::ReadParams::max_view_work_bytes`]; `u64::MAX`: one view per worker thread).
    pub max_view_work_bytes: u64,
    /// Most bytes the build's texel-view arrays may take
    /// ([`crate::ReadParams::max_texel_view_bytes`]; `u64::MAX`: unbounded).
    pub max_texel_view_bytes: u64,
    /// Where that limit comes from ([`crate::ReadParams::texel_view_room`]).
    pub texel_view_room: String,
}

/// Reads one image named by field `json_path` of `file`: confined by `root`, capped by
/// `params`; an error about the file also names the field.
pub fn read_image(
    file: &Path,
    json_path: &str,
    path: &Path,
    encoding: Encoding,
    params: &ReadParams,
    root: &Root,
) -> Result<ImageRgb, CaptureError> {
    let real = root.resolve(file, json_path, path)?;
    ImageRgb::read_capped(&real, encoding, params.max_image_bytes).map_err(|e| {
        // Messages name the path as the document gives it.
        let e = match e {
            CaptureError::Io { cause, .. } => CaptureError::Io {
                path: path.to_path_buf(),
                cause,
            },
            CaptureError::Decode { message, .. } => CaptureError::Decode {
                path: path.to_path_buf(),
                message,
            },
            CaptureError::Limit { message, .. } => CaptureError::Limit {
                path: path.to_path_buf(),
                message,
            },
            other => other,
        };
        CaptureError::in_field(file, json_path, e)
    })
}

/// A view's decoded images: unfiltered, and the filtered and parallel ones it has.
pub type ViewImages = (ImageRgb, Option<ImageRgb>, Option<ImageRgb>);

/// Reads the images of a view with the default [`ReadParams`], unconfined (a caller that
/// confines uses [`read_view_images_with`]), and checks their sizes against the camera.
/// `index` is the view's position in `views[]` of `file` (for error paths).
pub fn read_view_images(
    file: &Path,
    index: usize,
    spec: &ViewSpec,
    encoding: Encoding,
) -> Result<ViewImages, CaptureError> {
    read_view_images_with(
        file,
        index,
        spec,
        encoding,
        &ReadParams::default(),
        &Root::unconfined(),
    )
}

/// Reads the images of a view (confined by `root`, capped by `params`) and checks their sizes
/// against the camera. `index` is the view's position in `views[]` of `file` (for error paths).
pub fn read_view_images_with(
    file: &Path,
    index: usize,
    spec: &ViewSpec,
    encoding: Encoding,
    params: &ReadParams,
    root: &Root,
) -> Result<ViewImages, CaptureError> {
    let read = |path: &Path, field: &str| -> Result<ImageRgb, CaptureError> {
        let json_path = format!("views[{index}].{field}");
        let img = read_image(file, &json_path, path, encoding, params, root)?;
        let (w, h) = (spec.camera.width, spec.camera.height);
        if img.width != w || img.height != h {
            return Err(CaptureError::invalid(
                path,
                json_path,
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
    let unfiltered = read(&spec.unfiltered, "unfiltered")?;
    let filtered = spec
        .filtered
        .as_deref()
        .map(|p| read(p, "filtered"))
        .transpose()?;
    let parallel = spec
        .parallel
        .as_deref()
        .map(|p| read(p, "parallel"))
        .transpose()?;
    Ok((unfiltered, filtered, parallel))
}

impl Capture {
    /// Opens the capture in folder `dir` (reading `dir/capture.json`) with the default
    /// [`ReadParams`] (files confined to the folder).
    pub fn open(dir: &Path) -> Result<Capture, CaptureError> {
        Self::open_file(&dir.join("capture.json"))
    }

    /// Opens a capture from the path of its `capture.json` with the default [`ReadParams`].
    pub fn open_file(file: &Path) -> Result<Capture, CaptureError> {
        Self::open_with(file, &ReadParams::default())
    }

    /// Opens a capture from its folder or the path of its `capture.json`, within `params`.
    pub fn open_with(path: &Path, params: &ReadParams) -> Result<Capture, CaptureError> {
        let file = if path.is_dir() {
            path.join("capture.json")
        } else {
            path.to_path_buf()
        };
        let file = file.as_path();
        let spec = parse_capture_with(file, params)?;
        let root = Root::new(file, &spec.dir, params.allow_outside_paths)?;
        let mesh_error = |message: String| {
            CaptureError::in_field(
                file,
                "mesh",
                CaptureError::Mesh {
                    path: spec.mesh.clone(),
                    message,
                },
            )
        };
        let mesh_real = root
            .resolve(file, "mesh", &spec.mesh)
            .map_err(|e| match e {
                CaptureError::InField { inner, .. } => match *inner {
                    CaptureError::Io { cause, .. } => mesh_error(format!("cannot read: {cause}")),
                    other => other,
                },
                other => other,
            })?;
        let mesh = Mesh::load_with(&mesh_real, &params.mesh).map_err(|e| {
            use wavetex_geometry::GeometryError as G;
            match e {
                G::Limit { message, .. } => CaptureError::in_field(
                    file,
                    "mesh",
                    CaptureError::Limit {
                        path: spec.mesh.clone(),
                        message,
                    },
                ),
                G::Io { cause, .. } => mesh_error(format!("cannot read: {cause}")),
                G::Decode { message, .. } => mesh_error(format!("cannot decode: {message}")),
                G::InvalidMesh { message, .. } => mesh_error(message),
                other => mesh_error(other.to_string()),
            }
        })?;
        if mesh.triangles.is_empty() {
            return Err(mesh_error("mesh has no valid triangle".into()));
        }
        // Decode in parallel; collecting in order keeps the first error deterministic. Over the
        // budget, each view is decoded, checked and dropped: at most one view per thread is held.
        // Not read at open at all (`read_images_at_open` off): placeholders where the view
        // names an image, no content known.
        let hold = params.read_images_at_open
            && decoded_image_bytes(&spec.views) <= params.max_held_image_bytes;
        let images: Vec<Result<(ViewImages, Option<ViewContent>), CaptureError>> = spec
            .views
            .par_iter()
            .enumerate()
            .map(|(i, v)| {
                let empty = ImageRgb::new(0, 0);
                if !params.read_images_at_open {
                    let placeholders = (
                        empty.clone(),
                        v.filtered.as_ref().map(|_| empty.clone()),
                        v.parallel.as_ref().map(|_| empty.clone()),
                    );
                    return Ok((placeholders, None));
                }
                let imgs = read_view_images_with(file, i, v, spec.encoding, params, &root)?;
                let content = ViewContent::of(&imgs.0, imgs.1.as_ref(), imgs.2.as_ref());
                if hold {
                    return Ok((imgs, Some(content)));
                }
                let placeholders = (
                    empty.clone(),
                    imgs.1.as_ref().map(|_| empty.clone()),
                    imgs.2.as_ref().map(|_| empty.clone()),
                );
                Ok((placeholders, Some(content)))
            })
            .collect();
        let mut views = Vec::with_capacity(spec.views.len());
        let mut contents = Vec::with_capacity(spec.views.len());
        for (i, (v, imgs)) in spec.views.iter().zip(images).enumerate() {
            let ((unfiltered, filtered, parallel), content) = imgs?;
            contents.push(content);
            let source = if hold {
                ImageSource::Held
            } else {
                ImageSource::Files(Arc::new(ViewFiles {
                    file: file.to_path_buf(),
                    index: i,
                    spec: v.clone(),
                    encoding: spec.encoding,
                    params: params.clone(),
                    root: root.clone(),
                }))
            };
            views.push(View {
                name: v.name.clone(),
                camera: v.camera,
                light: v.light,
                turntable_deg: v.turntable_deg,
                unfiltered,
                separation: v.separation,
                filtered,
                parallel,
                unfiltered_path: v.unfiltered.clone(),
                source,
            });
        }
        let mut white = None;
        let gain = match &spec.gain {
            GainSource::Given(g) => *g,
            GainSource::Unused => [1.0; 3],
            GainSource::WhiteReference {
                unfiltered,
                filtered,
            } => {
                let read = |field: &str, p: &Path| {
                    read_image(file, field, p, spec.encoding, params, &root)
                };
                let (u, f) = rayon::join(
                    || read("white_reference.unfiltered", unfiltered),
                    || read("white_reference.filtered", filtered),
                );
                let (u, f) = (u?, f?);
                let g = white_gain(&u, unfiltered, &f, filtered)?;
                white = Some((u, f));
                g
            }
        };
        let mut warnings = spec.warnings.clone();
        warnings.extend(check_capture(
            file,
            &mesh,
            &views,
            &contents,
            white.as_ref().map(|(u, f)| (u, f)),
        )?);
        Ok(Capture {
            source: spec.dir.clone(),
            encoding: spec.encoding,
            mesh,
            gain,
            gain_source: spec.gain,
            background: spec.background.map(|b| b as f32),
            separation: spec.separation,
            analyzer_deg: spec.analyzer_deg,
            views,
            warnings,
            root: root.dir().map(Path::to_path_buf),
            max_view_work_bytes: params.max_view_work_bytes,
            max_texel_view_bytes: params.max_texel_view_bytes,
            texel_view_room: params.texel_view_room.clone(),
        })
    }

    /// The separation kind shared by every view, or `None` when the views differ.
    pub fn uniform_separation(&self) -> Option<SeparationKind> {
        let first = self.views.first().map_or(self.separation, |v| v.separation);
        self.views
            .iter()
            .all(|v| v.separation == first)
            .then_some(first)
    }

    /// The first view without a filtered photograph (kind `none`), if any.
    pub fn first_unfiltered_only(&self) -> Option<usize> {
        self.views.iter().position(|v| v.filtered.is_none())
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
