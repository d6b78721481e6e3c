//! Polarization separation (circular polarizers): the per-channel gain that makes a filtered image
//! comparable to an unfiltered one, and the split `I_d = gain * I_filtered`,
//! `I_s = I_unfiltered - I_d` (signed: noise and filter leakage make some specular values negative;
//! they are counted, not clamped).

use std::path::Path;

use crate::image::ImageRgb;
use crate::CaptureError;

/// Per-channel mean over the valid pixels of `img`, or `None` without a valid pixel.
pub fn valid_mean(img: &ImageRgb) -> Option<[f64; 3]> {
    let mut s = [0.0f64; 3];
    let mut n = 0usize;
    for (p, &ok) in img.data.iter().zip(&img.valid) {
        if ok {
            for c in 0..3 {
                s[c] += f64::from(p[c]);
            }
            n += 1;
        }
    }
    (n > 0).then(|| s.map(|v| v / n as f64))
}

/// Gain from a white reference: `mean(unfiltered[c]) / mean(filtered[c])` over valid pixels.
/// A channel with zero mean (or no valid pixel) in either image is an error naming that image.
pub fn white_gain(
    unfiltered: &ImageRgb,
    unfiltered_path: &Path,
    filtered: &ImageRgb,
    filtered_path: &Path,
) -> Result<[f64; 3], CaptureError> {
    let mean = |img: &ImageRgb, path: &Path| -> Result<[f64; 3], CaptureError> {
        let m = valid_mean(img).ok_or_else(|| {
            CaptureError::invalid(
                path,
                "white_reference",
                "white reference has no valid (unsaturated) pixel",
            )
        })?;
        for (c, &v) in m.iter().enumerate() {
            if v.is_nan() || v <= 0.0 {
                return Err(CaptureError::invalid(
                    path,
                    "white_reference",
                    format!(
                        "white reference channel {} has mean {v}; it must be positive",
                        ["r", "g", "b"][c]
                    ),
                ));
            }
        }
        Ok(m)
    };
    let u = mean(unfiltered, unfiltered_path)?;
    let f = mean(filtered, filtered_path)?;
    Ok([u[0] / f[0], u[1] / f[1], u[2] / f[2]])
}

/// Diffuse part of a filtered observation: `gain * filtered`.
#[inline]
pub fn diffuse(gain: [f32; 3], filtered: [f32; 3]) -> [f32; 3] {
    [
        gain[0] * filtered[0],
        gain[1] * filtered[1],
        gain[2] * filtered[2],
    ]
}

/// Specular part: `unfiltered - diffuse` (signed).
#[inline]
pub fn specular(unfiltered: [f32; 3], diffuse: [f32; 3]) -> [f32; 3] {
    [
        unfiltered[0] - diffuse[0],
        unfiltered[1] - diffuse[1],
        unfiltered[2] - diffuse[2],
    ]
}

/// Per-pixel separation of a pair of view images.
#[derive(Debug, Clone, PartialEq)]
pub struct Separated {
    /// `gain * filtered`.
    pub diffuse: ImageRgb,
    /// `unfiltered - diffuse`, signed; validity is the AND of both inputs'.
    pub specular: ImageRgb,
    /// Number of valid (pixel, channel) values with negative specular.
    pub negative: usize,
    /// Number of valid (pixel, channel) values.
    pub total: usize,
}

/// Separates one view pixel by pixel (the images must have the same size).
pub fn separate_images(
    unfiltered: &ImageRgb,
    filtered: &ImageRgb,
    gain: [f32; 3],
) -> Option<Separated> {
    if unfiltered.width != filtered.width || unfiltered.height != filtered.height {
        return None;
    }
    let mut d = filtered.clone();
    let mut s = unfiltered.clone();
    let (mut negative, mut total) = (0, 0);
    for i in 0..d.data.len() {
        d.data[i] = diffuse(gain, filtered.data[i]);
        s.data[i] = specular(unfiltered.data[i], d.data[i]);
        let ok = unfiltered.valid[i] && filtered.valid[i];
        s.valid[i] = ok;
        if ok {
            total += 3;
            negative += s.data[i].iter().filter(|&&v| v < 0.0).count();
        }
    }
    Some(Separated {
        diffuse: d,
        specular: s,
        negative,
        total,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gain_is_ratio_of_means_and_separation_is_signed() {
        let mut u = ImageRgb::new(2, 1);
        let mut f = ImageRgb::new(2, 1);
        u.data = vec![[0.8, 0.6, 0.4], [0.4, 0.2, 0.2]];
        f.data = vec![[0.4, 0.2, 0.1], [0.2, 0.2, 0.2]];
        f.valid[1] = true;
        let g = white_gain(&u, Path::new("u"), &f, Path::new("f")).unwrap();
        let want = [0.6 / 0.3, 0.4 / 0.2, 0.3 / 0.15];
        for c in 0..3 {
            assert!((g[c] - want[c]).abs() < 1e-6 * want[c]);
        }
        let s = separate_images(&u, &f, [2.0, 2.0, 2.0]).unwrap();
        assert_eq!(s.total, 6);
        // pixel 0: [0.8-0.8, 0.6-0.4, 0.4-0.2] = [0, +, +]; pixel 1: [0.4-0.4, 0.2-0.4, 0.2-0.4] = [0, -, -]
        assert_eq!(s.negative, 2);
        let mut z = f.clone();
        z.data = vec![[0.1, 0.0, 0.1]; 2];
        let e = white_gain(&u, Path::new("u"), &z, Path::new("white/f.png")).unwrap_err();
        assert!(e.to_string().contains("white/f.png"), "{e}");
    }
}
