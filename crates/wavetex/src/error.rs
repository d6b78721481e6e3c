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
    /// A separation without polarizers could not be made.
    #[error(transparent)]
    Separation(#[from] crate::separation::SeparationError),
    /// Writing the evaluation report failed.
    #[error(transparent)]
    Report(#[from] crate::report::ReportError),
    /// File-system error on a file the pipeline writes or reads itself.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause (shown in the message, so not chained as a `source`).
        cause: std::io::Error,
    },
    /// Encoding an output file failed.
    #[error("{path}: cannot encode: {message}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A field of an input file is invalid.
    #[error("{}: {field}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The field or option.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// An option (a field of a `Params` struct, a command-line option) is invalid.
    #[error("option {name}: {message}")]
    BadOption {
        /// The option's name.
        name: String,
        /// What is wrong.
        message: String,
    },
    /// A model file's section could not be decoded: the section's tag, and why.
    #[error("{tag} section")]
    Section {
        /// The section's four-character tag, e.g. `PARM`.
        tag: String,
        /// The cause, from the crate that decoded the section.
        #[source]
        source: Box<Error>,
    },
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<Path>, cause: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            cause,
        }
    }
    /// An encoding error on `path`.
    pub fn encode(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Error::Encode {
            path: path.as_ref().to_path_buf(),
            message: message.into(),
        }
    }
    /// An invalid option.
    pub fn option(name: impl Into<String>, message: impl Into<String>) -> Self {
        Error::BadOption {
            name: name.into(),
            message: message.into(),
        }
    }
    /// A corrupt model file: `what` is not as the format requires.
    pub fn corrupt(what: impl Into<String>) -> Self {
        Error::Codec(wavetex_codec::CodecError::Corrupt { what: what.into() })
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
