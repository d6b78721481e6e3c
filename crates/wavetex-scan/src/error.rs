//! Error type of the scan crate, classified by cause; every variant names the file (and the field
//! or scan/image) it is about.

use std::path::PathBuf;

/// Errors from reading scans and calibration sets, aligning and calibrating.
#[derive(Debug, thiserror::Error)]
pub enum ScanError {
    /// A file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// File that failed.
        path: PathBuf,
        /// Underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A file was read but could not be decoded (JSON syntax, PLY, PNG).
    #[error("{}: cannot decode: {message}", path.display())]
    Decode {
        /// File that failed.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A field holds an unusable value.
    #[error("{}: {field}: {message}", path.display())]
    Invalid {
        /// File that holds the field.
        path: PathBuf,
        /// JSON path of the field (e.g. `scans[3].sensor_to_world_guess`).
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A scan holds no points (or too few to estimate normals).
    #[error("{}: scan has {points} points; at least {needed} are needed", path.display())]
    TooFewPoints {
        /// The scan's PLY file.
        path: PathBuf,
        /// Points read.
        points: usize,
        /// Minimum accepted.
        needed: usize,
    },
    /// A scan overlaps no other scan at its guessed pose, so it cannot be aligned.
    #[error("scan {index} ({}): overlaps no other scan at its guessed pose (best overlap {best_overlap:.1}% of its points)", file.display())]
    NoOverlap {
        /// Index of the scan in scans.json.
        index: usize,
        /// The scan's file.
        file: PathBuf,
        /// Largest fraction of its points near another scan, in percent.
        best_overlap: f64,
    },
    /// Too few calibration images had a detected board.
    #[error("{}: boards found in {found} of {total} images; at least {needed} are needed", path.display())]
    TooFewBoards {
        /// The calibration set (calib.json).
        path: PathBuf,
        /// Images with a detected board.
        found: usize,
        /// Images listed.
        total: usize,
        /// Minimum accepted.
        needed: usize,
    },
    /// A numerical step failed (singular system, non-finite result).
    #[error("{context}: {message}")]
    Numerical {
        /// Which step (e.g. `calibration: closed form`).
        context: String,
        /// What happened.
        message: String,
    },
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, ScanError>;

pub(crate) fn io_err(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> ScanError + '_ {
    move |source| ScanError::Io {
        path: path.to_path_buf(),
        source,
    }
}
