//! The facade's error type: one enum that wraps each lower crate's error once, plus the facade's
//! own I/O and invalid-option cases. Every variant names the file or option concerned.

use std::path::{Path, PathBuf};

/// Errors of the wavetex pipeline.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or validating a capture failed.
    #[error(transparent)]
    Capture(#[from] wavetex_capture::CaptureError),
    /// Loading or building geometry failed.
    #[error(transparent)]
    Geometry(#[from] wavetex_geometry::GeometryError),
    /// Reading or writing a model file failed.
    #[error(transparent)]
    Codec(#[from] wavetex_codec::CodecError),
    /// A wavelet was unknown or a transform shape invalid.
    #[error(transparent)]
    Wavelet(#[from] wavetex_wavelet::WaveletError),
    /// Reflectance fitting rejected its input.
    #[error(transparent)]
    Fit(#[from] wavetex_reflectance::FitError),
    /// Writing the evaluation report failed.
    #[error(transparent)]
    Report(#[from] crate::report::ReportError),
    /// File-system error on a file the pipeline writes or reads itself.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Encoding an output file failed.
    #[error("{path}: cannot encode: {message}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// An input file or option is invalid.
    #[error("{path}: {field}: {message}")]
    Invalid {
        /// The file (or the option's name for command-line options).
        path: PathBuf,
        /// The field or option.
        field: String,
        /// What is wrong.
        message: String,
    },
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }
    /// An encoding error on `path`.
    pub fn encode(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Error::Encode {
            path: path.as_ref().to_path_buf(),
            message: message.into(),
        }
    }
    /// An invalid field of `path`.
    pub fn invalid(
        path: impl AsRef<Path>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Error::Invalid {
            path: path.as_ref().to_path_buf(),
            field: field.into(),
            message: message.into(),
        }
    }
}
