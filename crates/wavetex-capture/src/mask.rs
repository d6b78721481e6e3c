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
use wavetex_geometry::{rasterize, Camera, Mesh, RasterParams};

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
    let r = rasterize(
        mesh,
        camera,
        &RasterParams {
            samples_per_axis: 1,
            ..RasterParams::default()
        },
    );
    (0..camera.height)
        .flat_map(|y| (0..camera.width).map(move |x| (x, y)))
        .map(|(x, y)| r.hit_center(x, y))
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
}
