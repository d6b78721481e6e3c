//! 8-bit RGB images and the image scores of the report (RMSE, PSNR).

use super::ReportError;

/// PSNR reported for a zero (or vanishingly small) RMSE, in dB: identical images would give an
/// infinite PSNR, which JSON cannot carry, so [`psnr_from_rmse8`] caps at this value.
pub const PSNR_CAP_DB: f64 = 99.0;

/// An 8-bit RGB image, rows top to bottom, `data.len() == width * height * 3`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Rgb8Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Interleaved RGB bytes.
    pub data: Vec<u8>,
}

impl Rgb8Image {
    /// An image filled with one colour.
    pub fn filled(width: u32, height: u32, rgb: [u8; 3]) -> Self {
        let n = width as usize * height as usize;
        let mut data = Vec::with_capacity(n * 3);
        for _ in 0..n {
            data.extend_from_slice(&rgb);
        }
        Self {
            width,
            height,
            data,
        }
    }

    /// Number of pixels, `width * height`.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Checks that `data` holds exactly `width * height` RGB pixels.
    pub fn validate(&self, what: &str) -> Result<(), ReportError> {
        let expected = (self.width as u64) * (self.height as u64) * 3;
        if self.data.len() as u64 != expected {
            return Err(ReportError::InvalidInput {
                what: what.to_string(),
                message: format!(
                    "{}x{} RGB needs {expected} bytes, data has {}",
                    self.width,
                    self.height,
                    self.data.len()
                ),
            });
        }
        Ok(())
    }
}

/// The workspace's one masked image error: the sum of squared 8-bit differences between two
/// images over the RGB channels of the pixels where `mask` is true (every pixel without a
/// mask; `mask.len() == width * height`, row-major), and the number of values summed. Pooling
/// several views is adding their sums and counts; [`try_rmse8`] is the square root of the ratio.
///
/// Errors when the images differ in size, a buffer length is wrong or the mask length is wrong.
pub fn masked_squared_error(
    a: &Rgb8Image,
    b: &Rgb8Image,
    mask: Option<&[bool]>,
) -> Result<(f64, usize), ReportError> {
    a.validate("rmse8 image a")?;
    b.validate("rmse8 image b")?;
    if a.width != b.width || a.height != b.height {
        return Err(ReportError::InvalidInput {
            what: "rmse8 images".into(),
            message: format!(
                "sizes differ: {}x{} vs {}x{}",
                a.width, a.height, b.width, b.height
            ),
        });
    }
    if let Some(m) = mask {
        if m.len() != a.pixel_count() {
            return Err(ReportError::InvalidInput {
                what: "rmse8 mask".into(),
                message: format!("{} entries for {} pixels", m.len(), a.pixel_count()),
            });
        }
    }
    let mut sum = 0u64;
    let mut count = 0usize;
    for (i, (pa, pb)) in a
        .data
        .chunks_exact(3)
        .zip(b.data.chunks_exact(3))
        .enumerate()
    {
        if mask.is_some_and(|m| !m[i]) {
            continue;
        }
        for c in 0..3 {
            let d = i64::from(pa[c]) - i64::from(pb[c]);
            sum += (d * d) as u64;
        }
        count += 3;
    }
    Ok((sum as f64, count))
}

/// RMSE between two images over RGB channels in 8-bit units, restricted to pixels where
/// `mask` is true when given ([`masked_squared_error`]).
///
/// Errors when the images differ in size, a buffer length is wrong, the mask length is wrong,
/// or no pixel is selected.
pub fn try_rmse8(a: &Rgb8Image, b: &Rgb8Image, mask: Option<&[bool]>) -> Result<f64, ReportError> {
    let (sum, count) = masked_squared_error(a, b, mask)?;
    if count == 0 {
        return Err(ReportError::InvalidInput {
            what: "rmse8 mask".into(),
            message: "no pixel selected".into(),
        });
    }
    Ok((sum / count as f64).sqrt())
}

/// RMSE between two images in 8-bit units (see [`try_rmse8`]); returns `f64::NAN` where
/// [`try_rmse8`] would return an error (size mismatch, bad mask, no pixel selected).
pub fn rmse8(a: &Rgb8Image, b: &Rgb8Image, mask: Option<&[bool]>) -> f64 {
    try_rmse8(a, b, mask).unwrap_or(f64::NAN)
}

/// PSNR in dB of an 8-bit RMSE: `20 log10(255 / rmse)`, capped at [`PSNR_CAP_DB`] (so an RMSE
/// of 0 gives 99 dB); NaN stays NaN and a negative RMSE is treated as 0.
pub fn psnr_from_rmse8(rmse: f64) -> f64 {
    if rmse.is_nan() {
        return f64::NAN;
    }
    if rmse <= 0.0 {
        return PSNR_CAP_DB;
    }
    (20.0 * (255.0 / rmse).log10()).min(PSNR_CAP_DB)
}
