//! Reading and writing the `wavetex-scans/1` set (`scans.json` + PLY point clouds), PLY meshes and
//! atomic file output (temporary file in the target folder, fsync, rename).

use std::fs::File;
use std::io::{BufReader, Read, Seek, Write};
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::error::{io_err, Result, ScanError};

/// The format tag of `scans.json`.
pub const SCANS_FORMAT: &str = "wavetex-scans/1";
/// Largest number of points read from one scan.
pub const MAX_POINTS: usize = 20_000_000;

/// Range-sensor intrinsics (OpenCV pinhole).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sensor {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
}

/// One scan's entry in `scans.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScanEntry {
    /// PLY file, relative to the folder of `scans.json`.
    pub file: String,
    /// Turntable reading in degrees.
    pub turntable_deg: f64,
    /// Pose guess (sensor to world, row-major 4x4).
    pub sensor_to_world_guess: [[f64; 4]; 4],
    /// Aligned pose (sensor to world), filled in by alignment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_to_world: Option<[[f64; 4]; 4]>,
    /// Alignment residual of this scan (filled in by alignment).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual: Option<ScanResidual>,
}

/// Per-scan alignment figures written next to `sensor_to_world`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScanResidual {
    /// RMS point-to-plane distance of the scan's inlier correspondences (scene units).
    pub rms: f64,
    /// Fraction of the scan's sampled points with an inlier correspondence in an overlapping scan.
    pub inlier_fraction: f64,
    /// Scans this one was constrained against.
    pub neighbours: Vec<usize>,
    /// Rotation between guess and result, degrees.
    pub moved_deg: f64,
    /// Translation between guess and result, scene units.
    pub moved: f64,
    /// False when the scan failed the convergence checks (see `warnings` of the file).
    pub converged: bool,
}

/// The whole `scans.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScansFile {
    /// Must be [`SCANS_FORMAT`].
    pub format: String,
    /// Range sensor.
    pub sensor: Sensor,
    /// Scans in turntable order.
    pub scans: Vec<ScanEntry>,
    /// Alignment warnings (non-converged scans), filled in by alignment.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// A loaded scan: its points in the sensor frame.
#[derive(Debug, Clone)]
pub struct Scan {
    /// The PLY file.
    pub path: PathBuf,
    /// Points in the sensor frame.
    pub points: Vec<Point3<f64>>,
    /// Pose guess.
    pub guess: Isometry3<f64>,
    /// Turntable reading, degrees.
    pub turntable_deg: f64,
}

impl ScansFile {
    /// Reads and validates `scans.json`.
    pub fn load(path: &Path) -> Result<ScansFile> {
        let bytes = std::fs::read(path).map_err(io_err(path))?;
        let file: ScansFile = serde_json::from_slice(&bytes).map_err(|e| ScanError::Decode {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let invalid = |field: String, message: String| ScanError::Invalid {
            path: path.to_path_buf(),
            field,
            message,
        };
        if file.format != SCANS_FORMAT {
            return Err(invalid(
                "format".into(),
                format!("is {:?}, expected {SCANS_FORMAT:?}", file.format),
            ));
        }
        if file.scans.is_empty() {
            return Err(invalid("scans".into(), "no scan listed".into()));
        }
        for (i, s) in file.scans.iter().enumerate() {
            matrix_to_isometry(&s.sensor_to_world_guess)
                .map_err(|m| invalid(format!("scans[{i}].sensor_to_world_guess"), m))?;
            if !s.turntable_deg.is_finite() {
                return Err(invalid(
                    format!("scans[{i}].turntable_deg"),
                    "must be finite".into(),
                ));
            }
        }
        Ok(file)
    }

    /// Loads every scan's points (relative to `dir`, the folder of `scans.json`).
    pub fn load_scans(&self, dir: &Path) -> Result<Vec<Scan>> {
        use rayon::prelude::*;
        self.scans
            .par_iter()
            .map(|s| {
                let path = dir.join(&s.file);
                let points = read_ply_points(&path)?;
                let guess = matrix_to_isometry(&s.sensor_to_world_guess)
                    .expect("validated by ScansFile::load");
                Ok(Scan {
                    path,
                    points,
                    guess,
                    turntable_deg: s.turntable_deg,
                })
            })
            .collect()
    }
}

/// Converts a row-major rigid 4x4 to an isometry; the message says what is wrong otherwise.
pub fn matrix_to_isometry(m: &[[f64; 4]; 4]) -> std::result::Result<Isometry3<f64>, String> {
    if m.iter().flatten().any(|v| !v.is_finite()) {
        return Err("holds a non-finite value".into());
    }
    if m[3] != [0.0, 0.0, 0.0, 1.0] {
        return Err(format!("last row is {:?}, expected [0, 0, 0, 1]", m[3]));
    }
    let r = Matrix3::new(
        m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
    );
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    if err > 1e-5 || r.determinant() <= 0.0 {
        return Err(format!(
            "rotation is not a proper rotation (max |R^T R - I| = {err:.2e}, det {:.4})",
            r.determinant()
        ));
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(
        Translation3::new(m[0][3], m[1][3], m[2][3]),
        rot,
    ))
}

/// Row-major 4x4 of an isometry.
pub fn isometry_to_matrix(p: &Isometry3<f64>) -> [[f64; 4]; 4] {
    let h = p.to_homogeneous();
    let mut m = [[0.0; 4]; 4];
    for (r, row) in m.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = h[(r, c)];
        }
    }
    m
}

/// Reads the `vertex` element (x, y, z) of an ASCII or binary PLY file.
pub fn read_ply_points(path: &Path) -> Result<Vec<Point3<f64>>> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Encoding, Property};
    let dec = |message: String| ScanError::Decode {
        path: path.to_path_buf(),
        message,
    };
    let file = File::open(path).map_err(io_err(path))?;
    let file_len = file.metadata().map_err(io_err(path))?.len();
    let mut reader = BufReader::new(file);
    let parser = Parser::<DefaultElement>::new();
    let header = parser
        .read_ply_header(&mut reader)
        .map_err(|e| dec(format!("PLY header: {e}")))?;
    let min_bytes: u64 = match header.encoding {
        Encoding::Ascii => 2,
        _ => 1,
    };
    let mut total = 0u64;
    for (name, el) in header.elements.iter() {
        if el.count > MAX_POINTS {
            return Err(dec(format!(
                "element {name:?} has {} entries (limit {MAX_POINTS})",
                el.count
            )));
        }
        total += el.count as u64 * min_bytes * el.properties.len().max(1) as u64;
    }
    if total > file_len {
        return Err(dec(format!(
            "header declares more elements than the {file_len}-byte file can hold"
        )));
    }
    reader.rewind().map_err(io_err(path))?;
    let mut all = Vec::new();
    reader.read_to_end(&mut all).map_err(io_err(path))?;
    let ply = parser
        .read_ply(&mut all.as_slice())
        .map_err(|e| dec(format!("PLY: {e}")))?;
    let Some(verts) = ply.payload.get("vertex") else {
        return Ok(Vec::new());
    };
    let scalar = |p: &Property| -> Option<f64> {
        Some(match *p {
            Property::Float(v) => v as f64,
            Property::Double(v) => v,
            Property::Char(v) => v as f64,
            Property::UChar(v) => v as f64,
            Property::Short(v) => v as f64,
            Property::UShort(v) => v as f64,
            Property::Int(v) => v as f64,
            Property::UInt(v) => v as f64,
            _ => return None,
        })
    };
    let mut points = Vec::with_capacity(verts.len());
    for (i, v) in verts.iter().enumerate() {
        let mut xyz = [0.0; 3];
        for (k, name) in ["x", "y", "z"].iter().enumerate() {
            xyz[k] = v
                .get(*name)
                .and_then(scalar)
                .ok_or_else(|| dec(format!("vertex {i}: missing or non-scalar `{name}`")))?;
            if !xyz[k].is_finite() {
                return Err(dec(format!("vertex {i}: `{name}` is not finite")));
            }
        }
        points.push(Point3::new(xyz[0], xyz[1], xyz[2]));
    }
    Ok(points)
}

/// Writes `bytes` to `path` atomically: a temporary file `.wavetex-tmp-NAME.PID` in the same
/// folder, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    // The workspace's temporary-file prefix (`wavetex_codec::atomic::TEMP_PREFIX`), so that
    // `wavetex_codec::atomic::clean_stale_temps` recognises a leftover of a killed run.
    let tmp = dir.join(format!(".wavetex-tmp-{name}.{}", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        if let Ok(d) = File::open(&dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io_err(path))
}

/// Writes a binary little-endian PLY point cloud (x, y, z as float).
pub fn write_ply_points(path: &Path, points: &[Point3<f64>]) -> Result<()> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        points.len()
    )
    .into_bytes();
    for p in points {
        for c in [p.x, p.y, p.z] {
            out.extend_from_slice(&(c as f32).to_le_bytes());
        }
    }
    write_atomic(path, &out)
}

/// Writes a binary little-endian PLY triangle mesh.
pub fn write_ply_mesh(
    path: &Path,
    positions: &[Point3<f64>],
    triangles: &[[u32; 3]],
) -> Result<()> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        positions.len(),
        triangles.len()
    )
    .into_bytes();
    for p in positions {
        for c in [p.x, p.y, p.z] {
            out.extend_from_slice(&(c as f32).to_le_bytes());
        }
    }
    for t in triangles {
        out.push(3);
        for &v in t {
            out.extend_from_slice(&(v as i32).to_le_bytes());
        }
    }
    write_atomic(path, &out)
}
