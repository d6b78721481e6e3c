//! Checks of a capture as a whole, once its files are read ([`check_capture`], run by
//! [`crate::Capture::open`], so `capture check` and `build` apply the same ones): errors where
//! the build would fail later or nothing usable remains, [`Warning`]s for what is accepted but
//! looks like a mistake.
//!
//! Errors: the mesh does not survive the model's position quantisation (a vertex far from the
//! rest stretches the bounding box until every triangle collapses; checked at 16 bits per axis,
//! the finest the model codes); no view can be used (every unfiltered image all black or all
//! saturated, or every light of zero intensity).
//!
//! Warnings: an all-black or all-saturated image, a light channel of zero intensity, a camera
//! inside the object's bounding sphere, a point light inside it (or at its centre), a white
//! reference smaller than the views, more than 1% of the triangles lost to quantisation (and,
//! from [`crate::spec`], a single view and duplicate JSON keys).

use serde::Serialize;
use wavetex_geometry::{Light, Mesh};

use crate::capture::View;
use crate::image::ImageRgb;
use crate::CaptureError;

/// Something accepted that looks like a mistake, with the JSON path of the field it is about.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Warning {
    /// JSON path, e.g. `views[3].unfiltered` (`views` for the document's views as a whole).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

/// Bits per axis of the finest mesh quantisation the model codes.
pub const FINEST_MESH_BITS: u8 = 16;

/// Share of triangles that may collapse under quantisation before a warning.
const COLLAPSE_WARN: f64 = 0.01;

/// What an image holds: `Black` when every pixel is valid and zero, `Saturated` when no pixel
/// is valid, else `Usable`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageContent {
    /// Some valid pixel is above zero.
    Usable,
    /// Every valid pixel is zero.
    Black,
    /// No valid pixel (all saturated or non-finite).
    Saturated,
}

/// Classifies `img` (see [`ImageContent`]).
pub fn image_content(img: &ImageRgb) -> ImageContent {
    let mut any_valid = false;
    for (p, &ok) in img.data.iter().zip(&img.valid) {
        if ok {
            any_valid = true;
            if p.iter().any(|&c| c > 0.0) {
                return ImageContent::Usable;
            }
        }
    }
    if any_valid {
        ImageContent::Black
    } else {
        ImageContent::Saturated
    }
}

/// What each image of a view holds ([`image_content`]): the checks' input, so that a capture
/// whose images are not held ([`crate::capture::ImageSource::Files`]) is checked as it is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ViewContent {
    /// The unfiltered image.
    pub unfiltered: ImageContent,
    /// The filtered image, when the view has one.
    pub filtered: Option<ImageContent>,
    /// The parallel-polarizer image, when the view has one.
    pub parallel: Option<ImageContent>,
}

impl ViewContent {
    /// Classifies a view's images.
    pub fn of(
        unfiltered: &ImageRgb,
        filtered: Option<&ImageRgb>,
        parallel: Option<&ImageRgb>,
    ) -> ViewContent {
        ViewContent {
            unfiltered: image_content(unfiltered),
            filtered: filtered.map(image_content),
            parallel: parallel.map(image_content),
        }
    }
}

fn content_warning(field: String, content: ImageContent) -> Option<Warning> {
    let message = match content {
        ImageContent::Usable => return None,
        ImageContent::Black => "all black: it carries no measurement of the object",
        ImageContent::Saturated => {
            "all saturated (every pixel at the top code value): it carries no measurement"
        }
    };
    Some(Warning {
        field,
        message: message.into(),
    })
}

/// Errors and warnings of the mesh under the model's finest position quantisation.
fn check_mesh_quantisation(
    file: &std::path::Path,
    mesh: &Mesh,
) -> Result<Option<Warning>, CaptureError> {
    let pos: Vec<[f32; 3]> = mesh
        .positions
        .iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect();
    let q = wavetex_codec::mesh::quantized_positions(
        &pos,
        &wavetex_codec::mesh::MeshParams {
            position_bits: FINEST_MESH_BITS,
        },
    )
    .map_err(|e| {
        CaptureError::invalid(
            file,
            "mesh",
            format!("the model cannot store the mesh: {e} (positions are stored as f32)"),
        )
    })?;
    let q: Vec<_> = q
        .iter()
        .map(|p| nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
        .collect();
    let n = mesh.triangles.len();
    let kept = Mesh::from_triangles(q, mesh.triangles.clone()).map_or(0, |m| m.triangles.len());
    let lost = n - kept.min(n);
    if lost == 0 || (lost as f64) <= COLLAPSE_WARN * n as f64 {
        return Ok(None);
    }
    let (v, p) = farthest_from_median(mesh);
    let what = format!(
        "{lost} of {n} triangles collapse under the model's position quantisation \
         ({FINEST_MESH_BITS} bits per axis over the bounding box); the vertex farthest from \
         the rest is vertex {v} at ({:e}, {:e}, {:e})",
        p.x, p.y, p.z
    );
    if kept == 0 {
        Err(CaptureError::invalid(
            file,
            "mesh",
            format!("no triangle survives: {what}"),
        ))
    } else {
        Ok(Some(Warning {
            field: "mesh".into(),
            message: what,
        }))
    }
}

/// The vertex (index, position) farthest from the per-axis median of the vertices.
fn farthest_from_median(mesh: &Mesh) -> (usize, nalgebra::Point3<f64>) {
    let mut med = [0.0; 3];
    for (a, m) in med.iter_mut().enumerate() {
        let mut xs: Vec<f64> = mesh.positions.iter().map(|p| p[a]).collect();
        let k = xs.len() / 2;
        if !xs.is_empty() {
            xs.select_nth_unstable_by(k, f64::total_cmp);
            *m = xs[k];
        }
    }
    let med = nalgebra::Point3::new(med[0], med[1], med[2]);
    mesh.positions
        .iter()
        .enumerate()
        .max_by(|a, b| (a.1 - med).norm().total_cmp(&(b.1 - med).norm()))
        .map(|(i, p)| (i, *p))
        .unwrap_or((0, med))
}

/// The checks of the module doc on a capture's mesh, views (`contents`: what each view's images
/// hold, in view order; `None` for a view not read yet) and white reference (`white`: the two white-reference images when the
/// capture has them). `file` is the `capture.json`.
pub fn check_capture(
    file: &std::path::Path,
    mesh: &Mesh,
    views: &[View],
    contents: &[Option<ViewContent>],
    white: Option<(&ImageRgb, &ImageRgb)>,
) -> Result<Vec<Warning>, CaptureError> {
    let mut out = Vec::new();
    if let Some(w) = check_mesh_quantisation(file, mesh)? {
        out.push(w);
    }
    let (centre, radius) = mesh.bounding_sphere();
    let mut usable = 0usize;
    for (i, (v, content)) in views.iter().zip(contents).enumerate() {
        let p = format!("views[{i}]");
        let lit = v.light.intensity().iter().any(|&x| x > 0.0);
        // A view whose images were not read at open (`ReadParams::read_images_at_open` off)
        // counts as usable: its content is not known.
        let un = content.and_then(|c| content_warning(format!("{p}.unfiltered"), c.unfiltered));
        if un.is_none() && lit {
            usable += 1;
        }
        out.extend(un);
        if let Some(c) = content {
            if let Some(f) = c.filtered {
                out.extend(content_warning(format!("{p}.filtered"), f));
            }
            if let Some(f) = c.parallel {
                out.extend(content_warning(format!("{p}.parallel"), f));
            }
        }
        let intensity = v.light.intensity();
        if let Some(k) = intensity.iter().position(|&x| x == 0.0) {
            out.push(Warning {
                field: format!("{p}.light.intensity"),
                message: if lit {
                    format!("channel {k} is zero: that channel of the reflectance cannot be fitted")
                } else {
                    "zero: the view is dark, nothing of it can be fitted".into()
                },
            });
        }
        let d = (v.camera.center() - centre).norm();
        if d <= radius {
            out.push(Warning {
                field: format!("{p}.camera.world_to_camera"),
                message: format!(
                    "the camera centre is inside the object's bounding sphere ({d:.4} from its \
                     centre, radius {radius:.4})"
                ),
            });
        }
        if let Light::Point { position, .. } = v.light {
            let d = (position - centre).norm();
            if d <= 1e-3 * radius {
                out.push(Warning {
                    field: format!("{p}.light.position"),
                    message: "the point light is at the object's centre".into(),
                });
            } else if d <= radius {
                out.push(Warning {
                    field: format!("{p}.light.position"),
                    message: format!(
                        "the point light is inside the object's bounding sphere ({d:.4} from \
                         its centre, radius {radius:.4})"
                    ),
                });
            }
        }
    }
    if usable == 0 {
        return Err(CaptureError::invalid(
            file,
            "views",
            "nothing usable: every view's unfiltered image is all black or all saturated, or \
             its light has zero intensity",
        ));
    }
    if let (Some((wu, wf)), Some(v)) = (white, views.first()) {
        let (w, h) = (v.camera.width, v.camera.height);
        for (field, img) in [
            ("white_reference.unfiltered", wu),
            ("white_reference.filtered", wf),
        ] {
            if u64::from(img.width) * u64::from(img.height) < u64::from(w) * u64::from(h) {
                out.push(Warning {
                    field: field.into(),
                    message: format!(
                        "{} x {} is smaller than the views ({w} x {h}): the gain rests on few \
                         pixels",
                        img.width, img.height
                    ),
                });
            }
            out.extend(content_warning(field.into(), image_content(img)));
        }
    }
    Ok(out)
}
