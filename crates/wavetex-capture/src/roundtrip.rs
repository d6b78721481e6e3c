//! Round-trip measurement: render each view's unwrapped unfiltered texels back through the
//! [`wavetex_geometry::SampleMatrix`] (plus, for uncovered parts of pixels, the background the unwrapping fitted
//! against: the declared one for [`Silhouette::Known`], else the input image itself, a
//! resampling diagnostic, not a model score) and compare with
//! the input over object pixels, as RMSE in 8-bit sRGB units (unrounded). This is the resampling
//! floor that later compression sits on.

use rayon::prelude::*;

use crate::CaptureError;

use crate::capture::Capture;
use crate::image::{linear_to_srgb, ImageRgb};
use crate::unwrap::{view_operator, Silhouette, Unwrapped};

/// Round-trip error of one view.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewRoundTrip {
    /// View name.
    pub name: String,
    /// RMSE over the view's object pixels, 8-bit sRGB units.
    pub rmse_srgb8: f64,
    /// Object pixels compared.
    pub object_pixels: usize,
}

/// Round-trip error of a whole capture.
#[derive(Debug, Clone, PartialEq)]
pub struct RoundTrip {
    /// Per view.
    pub views: Vec<ViewRoundTrip>,
    /// RMSE pooled over all views' object pixels and channels, 8-bit sRGB units.
    pub rmse_srgb8: f64,
    /// Mean object pixels per view (from the masks).
    pub mean_object_pixels: f64,
    /// Atlas texels divided by the mean object pixels per view.
    pub texels_per_object_pixel: f64,
}

/// Renders view `view` of the unwrapped unfiltered atlas back into its camera, over the
/// background the unwrapping used where pixels are not fully covered (see the module doc).
pub fn render_unfiltered(
    capture: &Capture,
    unwrapped: &Unwrapped,
    view: usize,
) -> Result<ImageRgb, CaptureError> {
    let v = capture.views[view].images()?;
    let (_, a) = view_operator(
        &capture.mesh,
        &unwrapped.atlas,
        &v.camera,
        unwrapped.params.samples_per_axis,
    );
    let texels = unwrapped.unfiltered.view(view);
    let mut out = v.unfiltered.clone();
    a.apply(texels, &mut out.data);
    let declared = match unwrapped.params.silhouette {
        Silhouette::Known(g) => Some(g),
        _ => None,
    };
    for (p, o) in out.data.iter_mut().enumerate() {
        let bgw = 1.0 - a.coverage(p);
        let bg = declared.unwrap_or(v.unfiltered.data[p]);
        for c in 0..3 {
            o[c] += bgw * bg[c];
        }
    }
    Ok(out)
}

/// Measures the round trip of every view over `masks` (one per view, `width * height`).
pub fn round_trip(
    capture: &Capture,
    unwrapped: &Unwrapped,
    masks: &[Vec<bool>],
) -> Result<RoundTrip, CaptureError> {
    let per: Vec<Result<(ViewRoundTrip, f64, usize), CaptureError>> = (0..capture.views.len())
        .into_par_iter()
        .map(|i| {
            let v = capture.views[i].images()?;
            let r = render_unfiltered(capture, unwrapped, i)?;
            let empty = Vec::new();
            let mask = masks.get(i).unwrap_or(&empty);
            let (mut se, mut n) = (0.0f64, 0usize);
            for p in 0..r.len() {
                if !mask.get(p).copied().unwrap_or(false) || !v.unfiltered.valid[p] {
                    continue;
                }
                for c in 0..3 {
                    let d = 255.0
                        * (linear_to_srgb(f64::from(r.data[p][c]))
                            - linear_to_srgb(f64::from(v.unfiltered.data[p][c])));
                    se += d * d;
                }
                n += 1;
            }
            let rmse = if n > 0 {
                (se / (3 * n) as f64).sqrt()
            } else {
                0.0
            };
            Ok((
                ViewRoundTrip {
                    name: v.name.clone(),
                    rmse_srgb8: rmse,
                    object_pixels: n,
                },
                se,
                n,
            ))
        })
        .collect();
    let per = per.into_iter().collect::<Result<Vec<_>, _>>()?;
    let se: f64 = per.iter().map(|p| p.1).sum();
    let n: usize = per.iter().map(|p| p.2).sum();
    let mask_px: f64 = masks
        .iter()
        .map(|m| m.iter().filter(|&&b| b).count() as f64)
        .sum::<f64>()
        / masks.len().max(1) as f64;
    Ok(RoundTrip {
        views: per.into_iter().map(|p| p.0).collect(),
        rmse_srgb8: if n > 0 {
            (se / (3 * n) as f64).sqrt()
        } else {
            0.0
        },
        mean_object_pixels: mask_px,
        texels_per_object_pixel: if mask_px > 0.0 {
            unwrapped.atlas.texels_per_object_pixel(mask_px)
        } else {
            0.0
        },
    })
}
