//! Errors of the capture reader, classified by cause. Every variant names the file it is about,
//! and, where the cause is a field of a JSON document, the JSON path of that field.

use std::path::PathBuf;

/// Why a capture could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// A file could not be opened or read.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error (shown in the message, so not chained as a `source`).
        cause: std::io::Error,
    },
    /// A file was read but its contents could not be decoded (bad JSON syntax, corrupt image).
    #[error("{}: cannot decode: {message}", path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A value is present but invalid (wrong size, non-finite, out of range, missing).
    #[error("{}: {json_path}: {message}", file.display())]
    Invalid {
        /// The file holding the value (the JSON document, or the image whose size is wrong).
        file: PathBuf,
        /// JSON path of the field, e.g. `views[3].camera.fx`.
        json_path: String,
        /// What is wrong with it.
        message: String,
    },
    /// A value names something this reader does not support (unknown format, light type, pixel layout).
    #[error("{}: {json_path}: unsupported: {message}", file.display())]
    Unsupported {
        /// The file.
        file: PathBuf,
        /// JSON path of the field (empty when the cause is the file itself).
        json_path: String,
        /// What is unsupported.
        message: String,
    },
    /// A file exceeds a size limit of this reader (image larger than `MAX_IMAGE_SIDE`).
    #[error("{}: limit exceeded: {message}", path.display())]
    Limit {
        /// The file.
        path: PathBuf,
        /// Which limit.
        message: String,
    },
    /// A file named by a JSON field lies outside the capture folder (after resolving symlinks)
    /// and outside paths are not allowed.
    #[error(
        "{}: {json_path}: {} lies outside the capture folder {} (it resolves to {}); \
         pass --allow-outside-paths (ReadParams::allow_outside_paths) to read it",
        file.display(), path.display(), root.display(), resolved.display()
    )]
    Outside {
        /// The JSON document.
        file: PathBuf,
        /// JSON path of the field naming the file, e.g. `views[3].filtered`.
        json_path: String,
        /// The path as the document gives it (joined to its folder).
        path: PathBuf,
        /// Where it resolves to.
        resolved: PathBuf,
        /// The capture folder, resolved.
        root: PathBuf,
    },
    /// An error about a file, with the JSON field of the document that named the file.
    #[error("{}: {json_path}: {inner}", file.display())]
    InField {
        /// The JSON document.
        file: PathBuf,
        /// JSON path of the field, e.g. `views[3].unfiltered`.
        json_path: String,
        /// The error about the file itself (shown in the message, so not chained).
        inner: Box<CaptureError>,
    },
    /// The build's arrays of one value per texel and view would not fit the memory budget
    /// ([`crate::unwrap::check_texel_view_budget`]): refused before any view is unwrapped.
    #[error(
        "{}: the atlas has {texels} texels for {views} views ({:.2} M texel-views): the build's \
         arrays of one value per texel and view would take about {} at its peak \
         ({per} bytes each), over the {} this build may give them ({room}). Raise --memory, \
         simplify the mesh (`wavetex mesh simplify`) or coarsen the atlas \
         (--texels-per-pixel, now {texels_per_pixel})",
        capture.display(), *texels as f64 * *views as f64 / 1e6, human_bytes(*estimate),
        human_bytes(*budget)
    )]
    OverBudget {
        /// The capture's folder.
        capture: PathBuf,
        /// Texels of the atlas.
        texels: usize,
        /// Views of the capture.
        views: usize,
        /// Bytes per texel-view of the estimate ([`crate::unwrap::TEXEL_VIEW_PEAK_BYTES`]).
        per: u64,
        /// The estimated peak of those arrays, bytes.
        estimate: u64,
        /// What the budget leaves them ([`crate::ReadParams::max_texel_view_bytes`]).
        budget: u64,
        /// The atlas density the texel count came from.
        texels_per_pixel: f64,
        /// Where the budget comes from ([`crate::ReadParams::texel_view_room`]).
        room: String,
    },
    /// The mesh could not be loaded or has no usable triangle.
    #[error("{}: mesh: {message}", path.display())]
    Mesh {
        /// The mesh file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// `bytes` in binary units with three significant digits (`327 KiB`, `70.2 MiB`, `12.3 GiB`).
pub fn human_bytes(bytes: u64) -> String {
    let units = ["bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = bytes as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    match u {
        0 => format!("{bytes} bytes"),
        _ if v >= 100.0 => format!("{v:.0} {}", units[u]),
        _ if v >= 10.0 => format!("{v:.1} {}", units[u]),
        _ => format!("{v:.2} {}", units[u]),
    }
}

impl CaptureError {
    /// Shorthand for [`CaptureError::Invalid`].
    pub(crate) fn invalid(
        file: &std::path::Path,
        json_path: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        CaptureError::Invalid {
            file: file.to_path_buf(),
            json_path: json_path.into(),
            message: message.into(),
        }
    }

    /// `inner`, with the JSON field of `file` that named the file it is about.
    pub fn in_field(file: &std::path::Path, json_path: impl Into<String>, inner: Self) -> Self {
        CaptureError::InField {
            file: file.to_path_buf(),
            json_path: json_path.into(),
            inner: Box::new(inner),
        }
    }

    /// The JSON path of the field the error is about, when it names one.
    pub fn json_path(&self) -> Option<&str> {
        match self {
            CaptureError::Invalid { json_path, .. }
            | CaptureError::Unsupported { json_path, .. }
            | CaptureError::Outside { json_path, .. }
            | CaptureError::InField { json_path, .. } => Some(json_path),
            _ => None,
        }
    }

    /// Shorthand for [`CaptureError::Unsupported`].
    pub(crate) fn unsupported(
        file: &std::path::Path,
        json_path: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        CaptureError::Unsupported {
            file: file.to_path_buf(),
            json_path: json_path.into(),
            message: message.into(),
        }
    }

    /// A short name of the error class, for tests and machine-readable reports.
    pub fn kind(&self) -> &'static str {
        match self {
            CaptureError::Io { .. } => "io",
            CaptureError::Decode { .. } => "decode",
            CaptureError::Invalid { .. } => "invalid",
            CaptureError::Unsupported { .. } => "unsupported",
            CaptureError::Limit { .. } => "limit",
            CaptureError::Outside { .. } => "outside",
            CaptureError::InField { inner, .. } => inner.kind(),
            CaptureError::Mesh { .. } => "mesh",
            CaptureError::OverBudget { .. } => "over-budget",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::human_bytes;

    #[test]
    fn byte_counts_read_in_binary_units() {
        assert_eq!(human_bytes(0), "0 bytes");
        assert_eq!(human_bytes(1023), "1023 bytes");
        assert_eq!(human_bytes(1024), "1.00 KiB");
        assert_eq!(human_bytes(327_040), "319 KiB");
        assert_eq!(human_bytes(73_600_000), "70.2 MiB");
        assert_eq!(human_bytes(13 << 30), "13.0 GiB");
        assert_eq!(human_bytes(u64::MAX), "16.0 EiB");
    }
}
