//! Reading a fixture's `truth.json` (exact scan poses and calibration), for measuring results.

use std::path::Path;

use nalgebra::Isometry3;
use serde::Deserialize;

use crate::error::{io_err, Result, ScanError};
use crate::io::matrix_to_isometry;

#[derive(Debug, Deserialize)]
struct TruthScan {
    sensor_to_world: [[f64; 4]; 4],
}

/// The calibration part of `truth.json`.
#[derive(Debug, Clone, Deserialize)]
pub struct TruthCalibration {
    /// Focal length x.
    pub fx: f64,
    /// Focal length y.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
    /// Radial k1.
    pub k1: f64,
    /// Radial k2.
    pub k2: f64,
}

#[derive(Debug, Deserialize)]
struct TruthFile {
    scans: Vec<TruthScan>,
    calibration: Option<TruthCalibration>,
}

/// Exact poses and calibration of a fixture.
#[derive(Debug, Clone)]
pub struct Truth {
    /// Sensor-to-world per scan.
    pub poses: Vec<Isometry3<f64>>,
    /// Camera truth, when present.
    pub calibration: Option<TruthCalibration>,
}

impl Truth {
    /// Reads `truth.json`.
    pub fn load(path: &Path) -> Result<Truth> {
        let bytes = std::fs::read(path).map_err(io_err(path))?;
        let t: TruthFile = serde_json::from_slice(&bytes).map_err(|e| ScanError::Decode {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let poses = t
            .scans
            .iter()
            .enumerate()
            .map(|(i, s)| {
                matrix_to_isometry(&s.sensor_to_world).map_err(|message| ScanError::Invalid {
                    path: path.to_path_buf(),
                    field: format!("scans[{i}].sensor_to_world"),
                    message,
                })
            })
            .collect::<Result<_>>()?;
        Ok(Truth {
            poses,
            calibration: t.calibration,
        })
    }
}
