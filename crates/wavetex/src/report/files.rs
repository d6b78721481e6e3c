//! Atomic file writes and PNG encoding.

use std::path::{Path, PathBuf};

use super::{ReportError, Rgb8Image};

/// Writes `bytes` to `dir/name` atomically ([`wavetex_codec::atomic::write_atomic`]).
pub(crate) fn write_atomic(dir: &Path, name: &str, bytes: &[u8]) -> Result<PathBuf, ReportError> {
    let path = dir.join(name);
    match wavetex_codec::atomic::write_atomic(&path, bytes) {
        Ok(()) => Ok(path),
        Err(cause) => Err(ReportError::Io { path, cause }),
    }
}

/// Encodes `img` as PNG in memory.
pub(crate) fn encode_png(name: &str, img: &Rgb8Image) -> Result<Vec<u8>, ReportError> {
    img.validate(name)?;
    let mut out = Vec::new();
    let encoder = image::codecs::png::PngEncoder::new(&mut out);
    image::ImageEncoder::write_image(
        encoder,
        &img.data,
        img.width,
        img.height,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| ReportError::Encode {
        what: name.to_string(),
        message: e.to_string(),
    })?;
    Ok(out)
}

/// Encodes `img` as PNG and writes it atomically to `dir/name`.
pub(crate) fn write_png(dir: &Path, name: &str, img: &Rgb8Image) -> Result<PathBuf, ReportError> {
    let bytes = encode_png(name, img)?;
    write_atomic(dir, name, &bytes)
}
