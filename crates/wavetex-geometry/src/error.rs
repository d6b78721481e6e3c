//! Error types of the geometry crate, classified by cause.

use std::path::PathBuf;

/// Errors from loading or validating meshes and rebuilding atlases.
#[derive(Debug, thiserror::Error)]
pub enum GeometryError {
    /// The mesh file could not be opened or read.
    #[error("{}: cannot read mesh: {cause}", path.display())]
    Io {
        /// File that failed.
        path: PathBuf,
        /// Underlying I/O error (shown in the message, so not chained as a `source`).
        cause: std::io::Error,
    },
    /// The file was read but its contents could not be decoded.
    #[error("{}: cannot decode mesh: {message}", path.display())]
    Decode {
        /// File that failed.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The mesh decoded but is not usable (bad indices, non-finite positions, no valid triangle).
    #[error("{}: invalid mesh: {message}", path.display())]
    InvalidMesh {
        /// File (or `<in-memory mesh>`).
        path: PathBuf,
        /// What is wrong, naming the element (e.g. `face 12`).
        message: String,
    },
    /// The file is larger than the limits this crate accepts.
    #[error("{}: limit exceeded: {message}", path.display())]
    Limit {
        /// File that failed.
        path: PathBuf,
        /// Which limit.
        message: String,
    },
    /// The file format (extension) is not supported.
    #[error("{}: unsupported mesh format (extension {extension:?}); expected .obj or .ply", path.display())]
    Unsupported {
        /// File that failed.
        path: PathBuf,
        /// Its extension, lower-cased.
        extension: String,
    },
    /// An atlas layout does not match the mesh it is applied to.
    #[error("invalid atlas layout: {field}: {message}")]
    InvalidLayout {
        /// Which part of the layout (e.g. `patches[3].tri_a`).
        field: String,
        /// What is wrong.
        message: String,
    },
}

/// Camera validation errors; `field()` names the offending field so callers can add the file and
/// JSON path.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// Width or height is zero.
    #[error("{field}: image size must be positive, got 0")]
    ZeroSize {
        /// `width` or `height`.
        field: &'static str,
    },
    /// A number is NaN or infinite.
    #[error("{field}: value must be finite")]
    NonFinite {
        /// Field name, e.g. `fx` or `world_to_camera`.
        field: &'static str,
    },
    /// Focal length is not positive.
    #[error("{field}: focal length must be positive, got {value}")]
    NonPositiveFocal {
        /// `fx` or `fy`.
        field: &'static str,
        /// Value given.
        value: f64,
    },
    /// `world_to_camera` is not a rigid transform.
    #[error("world_to_camera: not a rigid transform: {reason}")]
    NotRigid {
        /// Why (not orthonormal, det not +1, bad last row).
        reason: String,
    },
}

impl CameraError {
    /// Name of the offending field (`width`, `height`, `fx`, `fy`, `cx`, `cy`, `world_to_camera`).
    pub fn field(&self) -> &'static str {
        match self {
            CameraError::ZeroSize { field }
            | CameraError::NonFinite { field }
            | CameraError::NonPositiveFocal { field, .. } => field,
            CameraError::NotRigid { .. } => "world_to_camera",
        }
    }
}
