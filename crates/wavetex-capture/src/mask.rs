//! The one place that finds a view's object mask (the pixels that are scored and measured).
//!
//! A view whose image is `DIR/IMAGE` has its mask at `DIR/../mask/IMAGE` (for a capture laid out
//! as `unfiltered/000.png`, that is `mask/000.png`; for held-out views in `heldout/unfiltered/`,
//! `heldout/mask/`). A mask pixel is object when its first channel is at least half scale
//! (255 = the ray through the pixel centre hits the object). Without a mask file, the object
//! pixels are those whose centre ray hits the mesh (a one-sample silhouette), the same rule.
//! `eval`, `capture check`, the round-trip measurement, `fit --dump` and the tests all use
//! [`object_mask`] / [`object_masks`], so they score over the same pixels.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use wavetex_geometry::{rasterize_depth, Camera, Mesh, RasterParams};

use crate::capture::Capture;
use crate::image::ImageRgb;
use crate::spec::Encoding;
use crate::CaptureError;

/// Where the mask of the view whose image is `image` lives: `<image dir>/../mask/<image file>`.
/// `None` when the path has no file name or no grandparent folder.
pub fn mask_path(image: &Path) -> Option<PathBuf> {
    let name = image.file_name()?;
    let dir = image.parent()?.parent()?;
    Some(dir.join("mask").join(name))
}

/// Reads an object mask (any image; a pixel is object when its first channel is >= half scale).
/// Errors name the mask file when it cannot be decoded or its size is not `width x height`.
pub fn read_mask(path: &Path, width: u32, height: u32) -> Result<Vec<bool>, CaptureError> {
    let img = ImageRgb::read(path, Encoding::Linear)?;
    if img.width != width || img.height != height {
        return Err(CaptureError::invalid(
            path,
            "mask",
            format!(
                "mask is {}x{}, expected {width}x{height} (the view's camera)",
                img.width, img.height
            ),
        ));
    }
    Ok(img.data.iter().map(|p| p[0] >= 0.5).collect())
}

/// The pixels of `camera` whose centre ray hits `mesh`, row-major.
pub fn silhouette(mesh: &Mesh, camera: &Camera) -> Vec<bool> {
    silhouette_of(mesh, false, camera)
}

/// [`silhouette`], told whether `mesh` is closed and outward ([`Mesh::is_closed_outward`]):
/// then, from a camera outside its bounding sphere, only the triangles facing the camera are
/// drawn (the first surface a ray meets there faces it, and the rasterizer leaves no sample of
/// a closed mesh's silhouette uncovered), about half of them, and the pixels are the same.
pub fn silhouette_of(mesh: &Mesh, closed_outward: bool, camera: &Camera) -> Vec<bool> {
    let (centre, radius) = mesh.bounding_sphere();
    let outside = (camera.center() - centre).norm() > radius;
    // The depth buffer alone (background at infinite depth): the samples of `rasterize`
    // without its other buffers and triangle planes.
    rasterize_depth(
        mesh,
        camera,
        &RasterParams {
            samples_per_axis: 1,
            cull_back_faces: closed_outward && outside,
            ..RasterParams::default()
        },
    )
    .into_iter()
    .map(f32::is_finite)
    .collect()
}

/// The object mask of the view whose image is `image` (see the module doc): its mask file when
/// present, otherwise the mesh silhouette. Unconfined: see [`object_mask_in`].
pub fn object_mask(image: &Path, camera: &Camera, mesh: &Mesh) -> Result<Vec<bool>, CaptureError> {
    object_mask_in(image, camera, mesh, None)
}

/// [`object_mask`] with the mask file confined to the folder `root` (resolved; `None`: no
/// confinement): a mask that resolves outside it is refused, as every file a capture reads.
pub fn object_mask_in(
    image: &Path,
    camera: &Camera,
    mesh: &Mesh,
    root: Option<&Path>,
) -> Result<Vec<bool>, CaptureError> {
    match mask_path(image).filter(|p| p.is_file()) {
        Some(p) => {
            if let Some(root) = root {
                let resolved = p.canonicalize().map_err(|cause| CaptureError::Io {
                    path: p.clone(),
                    cause,
                })?;
                if !resolved.starts_with(root) {
                    return Err(CaptureError::Outside {
                        file: image.to_path_buf(),
                        json_path: "mask".into(),
                        path: p,
                        resolved,
                        root: root.to_path_buf(),
                    });
                }
                // What was checked is what is read.
                return read_mask(&resolved, camera.width, camera.height);
            }
            read_mask(&p, camera.width, camera.height)
        }
        None => Ok(silhouette(mesh, camera)),
    }
}

/// Object masks of every view of `capture`, in view order.
pub fn object_masks(capture: &Capture) -> Result<Vec<Vec<bool>>, CaptureError> {
    capture
        .views
        .par_iter()
        .map(|v| {
            object_mask_in(
                &v.unfiltered_path,
                &v.camera,
                &capture.mesh,
                capture.root.as_deref(),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mask_sits_beside_the_image_folder() {
        assert_eq!(
            mask_path(Path::new("/c/unfiltered/000.png")),
            Some(PathBuf::from("/c/mask/000.png"))
        );
        assert_eq!(
            mask_path(Path::new("/c/heldout/unfiltered/novel3.png")),
            Some(PathBuf::from("/c/heldout/mask/novel3.png"))
        );
        assert_eq!(mask_path(Path::new("x.png")), None);
    }

    #[test]
    fn a_mask_of_the_wrong_size_is_an_error_naming_the_file() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("m.png");
        image::GrayImage::from_pixel(4, 3, image::Luma([255u8]))
            .save(&p)
            .unwrap();
        let e = read_mask(&p, 4, 4).unwrap_err().to_string();
        assert!(e.contains("m.png") && e.contains("4x3"), "{e}");
        let ok = read_mask(&p, 4, 3).unwrap();
        assert!(ok.iter().all(|&b| b));
    }

    /// A closed outward mesh: its front faces alone give the same silhouette from outside, and
    /// from inside its bounding sphere every triangle is drawn as before.
    #[test]
    fn the_front_faces_of_a_closed_mesh_give_its_silhouette() {
        use nalgebra::{Point3, Vector3};
        let (seg, rings) = (24u32, 12u32);
        // Rows 1..rings of a bumpy sphere (some rays cross it more than twice), and one
        // vertex at each pole.
        let mut pos = vec![Point3::new(0.0, 1.0, 0.0), Point3::new(0.0, -1.0, 0.0)];
        for r in 1..rings {
            let th = std::f64::consts::PI * f64::from(r) / f64::from(rings);
            for k in 0..seg {
                let ph = 2.0 * std::f64::consts::PI * f64::from(k) / f64::from(seg);
                let rad = 1.0 + 0.3 * (3.0 * ph).sin() * th.sin();
                pos.push(Point3::new(
                    rad * th.sin() * ph.cos(),
                    rad * th.cos(),
                    rad * th.sin() * ph.sin(),
                ));
            }
        }
        let at = |r: u32, k: u32| 2 + (r - 1) * seg + k % seg;
        let mut tris = Vec::new();
        for k in 0..seg {
            tris.push([0, at(1, k + 1), at(1, k)]);
            tris.push([1, at(rings - 1, k), at(rings - 1, k + 1)]);
        }
        for r in 1..rings - 1 {
            for k in 0..seg {
                let (a, b) = (at(r, k), at(r, k + 1));
                let (c, d) = (at(r + 1, k), at(r + 1, k + 1));
                tris.push([a, b, d]);
                tris.push([a, d, c]);
            }
        }
        let mesh = Mesh::from_triangles(pos, tris).unwrap();
        assert!(mesh.is_closed_outward());
        let mut hits = 0;
        for (k, eye) in [
            Point3::new(3.0, 0.4, 0.5),
            Point3::new(-0.5, 2.5, 1.5),
            Point3::new(0.2, -0.3, -2.8),
            Point3::new(0.1, 0.1, 0.2),
        ]
        .into_iter()
        .enumerate()
        {
            let cam = Camera::look_at(61, 47, 40.0, eye, Point3::origin(), Vector3::y());
            let all = silhouette(&mesh, &cam);
            assert_eq!(silhouette_of(&mesh, true, &cam), all, "camera {k}");
            hits += all.iter().filter(|&&h| h).count();
        }
        assert!(hits > 1000, "{hits} pixels hit");
    }
}
