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
    /// The mesh could not be loaded or has no usable triangle.
    #[error("{}: mesh: {message}", path.display())]
    Mesh {
        /// The mesh file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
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
            CaptureError::Mesh { .. } => "mesh",
        }
    }
}
