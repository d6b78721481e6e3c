//! COLMAP text models (`cameras.txt`, `images.txt`; the binary `.bin` files are not read:
//! `colmap model_converter --output_type TXT` writes the text form).
//!
//! `cameras.txt`: `CAMERA_ID MODEL WIDTH HEIGHT PARAMS...`. `PINHOLE` (`fx fy cx cy`) and
//! `SIMPLE_PINHOLE` (`f cx cy`) are read; `SIMPLE_RADIAL`, `RADIAL`, `OPENCV`, `FULL_OPENCV` and
//! `FOV` only when every distortion parameter is zero (else an error naming the file, line and
//! model); fisheye models are refused (their projection is not a pinhole even without
//! distortion). `images.txt`: per image one line `IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME`
//! (world-to-camera rotation as a unit quaternion, translation; OpenCV camera axes, as wavetex)
//! followed by one line of 2-D points (ignored, may be empty); `#` lines are comments.
//!
//! Conversion: the pose is taken as it is; `cx = cx_colmap - 0.5`, `cy = cy_colmap - 0.5`
//! (COLMAP puts the centre of the first pixel at 0.5, wavetex at 0). Quaternions are
//! normalized; one whose norm is further than [`QUAT_TOL`] from 1 is refused.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use wavetex_geometry::Camera;

use super::{check_unique, view_name, ImportError, PoseView};

/// Largest accepted deviation of a quaternion's norm from 1.
pub const QUAT_TOL: f64 = 1e-3;

/// Largest `cameras.txt` / `images.txt` read (bytes).
pub const MAX_BYTES: u64 = 1 << 30;

/// Intrinsics of one COLMAP camera (pixel centres already moved to wavetex's convention).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Focal length x.
    pub fx: f64,
    /// Focal length y.
    pub fy: f64,
    /// Principal point x (wavetex convention).
    pub cx: f64,
    /// Principal point y (wavetex convention).
    pub cy: f64,
}

fn read_text(file: &Path) -> Result<String, ImportError> {
    let meta = std::fs::metadata(file).map_err(|e| ImportError::io(file, e))?;
    if meta.len() > MAX_BYTES {
        return Err(ImportError::invalid(
            file,
            "",
            format!("{} bytes, over the limit of {MAX_BYTES}", meta.len()),
        ));
    }
    std::fs::read_to_string(file).map_err(|e| ImportError::io(file, e))
}

/// Reads `model/cameras.txt` and `model/images.txt`; image names are relative to `images`.
pub fn read(model: &Path, images: &Path) -> Result<Vec<PoseView>, ImportError> {
    let cam_file = model.join("cameras.txt");
    let img_file = model.join("images.txt");
    let cams = parse_cameras(&cam_file, &read_text(&cam_file)?)?;
    parse_images(&img_file, &read_text(&img_file)?, &cams, images)
}

fn numbers(file: &Path, line: usize, toks: &[&str], what: &str) -> Result<Vec<f64>, ImportError> {
    toks.iter()
        .map(|t| match t.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            _ => Err(ImportError::parse(
                file,
                format!("line {line}"),
                format!("{what}: {t:?} is not a finite number"),
            )),
        })
        .collect()
}

/// Parses the text of a `cameras.txt` named `file`: camera id to intrinsics.
pub fn parse_cameras(file: &Path, text: &str) -> Result<HashMap<u64, Intrinsics>, ImportError> {
    let mut out = HashMap::new();
    for (k, line) in text.lines().enumerate() {
        let n = k + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let at = format!("line {n}");
        let toks: Vec<&str> = line.split_whitespace().collect();
        if toks.len() < 4 {
            return Err(ImportError::parse(
                file,
                &at,
                "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS...",
            ));
        }
        let id: u64 = toks[0].parse().map_err(|_| {
            ImportError::parse(
                file,
                &at,
                format!("CAMERA_ID {:?} is not an integer", toks[0]),
            )
        })?;
        let model = toks[1];
        let side = |t: &str, what: &str| -> Result<u32, ImportError> {
            match t.parse::<u32>() {
                Ok(v) if (1..=crate::spec::MAX_IMAGE_SIDE).contains(&v) => Ok(v),
                _ => Err(ImportError::invalid(
                    file,
                    &at,
                    format!(
                        "{what} {t:?} is not a whole number in 1..={}",
                        crate::spec::MAX_IMAGE_SIDE
                    ),
                )),
            }
        };
        let width = side(toks[2], "WIDTH")?;
        let height = side(toks[3], "HEIGHT")?;
        let p = numbers(file, n, &toks[4..], "PARAMS")?;
        // (number of parameters, index of the first distortion parameter, f shared by x and y)
        let (count, dist_from, single_f) = match model {
            "SIMPLE_PINHOLE" => (3, 3, true),
            "PINHOLE" => (4, 4, false),
            "SIMPLE_RADIAL" => (4, 3, true),
            "RADIAL" => (5, 3, true),
            "OPENCV" => (8, 4, false),
            "FULL_OPENCV" => (12, 4, false),
            "FOV" => (5, 4, false),
            "SIMPLE_RADIAL_FISHEYE"
            | "RADIAL_FISHEYE"
            | "OPENCV_FISHEYE"
            | "THIN_PRISM_FISHEYE"
            | "RAD_TAN_THIN_PRISM_FISHEYE" => {
                return Err(ImportError::unsupported(
                    file,
                    &at,
                    format!(
                        "camera {id}: model {model} is a fisheye projection; undistort the \
                         images to a PINHOLE model first (colmap image_undistorter)"
                    ),
                ))
            }
            other => {
                return Err(ImportError::unsupported(
                    file,
                    &at,
                    format!("camera {id}: unknown camera model {other:?}"),
                ))
            }
        };
        if p.len() != count {
            return Err(ImportError::parse(
                file,
                &at,
                format!(
                    "camera {id}: model {model} takes {count} parameters, got {}",
                    p.len()
                ),
            ));
        }
        if let Some(k) = (dist_from..count).find(|&k| p[k] != 0.0) {
            return Err(ImportError::unsupported(
                file,
                &at,
                format!(
                    "camera {id}: model {model} has distortion parameter {} = {} (not zero); \
                     distorted images are not imported: undistort them to a PINHOLE model \
                     first (colmap image_undistorter)",
                    k - dist_from + 1,
                    p[k]
                ),
            ));
        }
        let (fx, fy, cx, cy) = if single_f {
            (p[0], p[0], p[1], p[2])
        } else {
            (p[0], p[1], p[2], p[3])
        };
        if !(fx > 0.0 && fy > 0.0) {
            return Err(ImportError::invalid(
                file,
                &at,
                format!("camera {id}: focal length must be positive, got {fx}, {fy}"),
            ));
        }
        let intr = Intrinsics {
            width,
            height,
            fx,
            fy,
            cx: cx - 0.5,
            cy: cy - 0.5,
        };
        if out.insert(id, intr).is_some() {
            return Err(ImportError::invalid(
                file,
                &at,
                format!("camera {id} defined twice"),
            ));
        }
    }
    Ok(out)
}

/// Parses the text of an `images.txt` named `file` with the cameras `cams`.
pub fn parse_images(
    file: &Path,
    text: &str,
    cams: &HashMap<u64, Intrinsics>,
    images: &Path,
) -> Result<Vec<PoseView>, ImportError> {
    let mut views = Vec::new();
    let mut lines = text.lines().enumerate();
    while let Some((k, line)) = lines.next() {
        let n = k + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let at = format!("line {n}");
        let toks: Vec<&str> = line.split_whitespace().collect();
        if toks.len() < 10 {
            return Err(ImportError::parse(
                file,
                &at,
                "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME",
            ));
        }
        let v = numbers(file, n, &toks[1..8], "QW QX QY QZ TX TY TZ")?;
        let q = Quaternion::new(v[0], v[1], v[2], v[3]);
        let norm = q.norm();
        if (norm - 1.0).abs() > QUAT_TOL {
            return Err(ImportError::invalid(
                file,
                &at,
                format!(
                    "QW QX QY QZ = {} {} {} {} is not a unit quaternion (norm {norm})",
                    v[0], v[1], v[2], v[3]
                ),
            ));
        }
        let cam_id: u64 = toks[8].parse().map_err(|_| {
            ImportError::parse(
                file,
                &at,
                format!("CAMERA_ID {:?} is not an integer", toks[8]),
            )
        })?;
        let intr = cams.get(&cam_id).ok_or_else(|| {
            ImportError::invalid(
                file,
                &at,
                format!("CAMERA_ID {cam_id} is not in cameras.txt"),
            )
        })?;
        // A NAME may hold spaces: it is the rest of the line.
        let name = toks[9..].join(" ");
        let image = images.join(&name);
        let view = view_name(file, &at, &image)?;
        views.push(PoseView {
            name: view,
            image,
            camera: Camera {
                width: intr.width,
                height: intr.height,
                fx: intr.fx,
                fy: intr.fy,
                cx: intr.cx,
                cy: intr.cy,
                world_to_camera: Isometry3::from_parts(
                    Translation3::new(v[4], v[5], v[6]),
                    UnitQuaternion::from_quaternion(q),
                ),
            },
        });
        // The 2-D points line that follows every image line.
        lines.next();
    }
    check_unique(file, &views)?;
    Ok(views)
}

/// A COLMAP text model (`cameras.txt`, `images.txt`) for `views` (`NAME`, camera): one PINHOLE
/// camera per view, no 2-D points; the inverse of [`parse_cameras`] and [`parse_images`].
pub fn to_text(views: &[(String, Camera)]) -> (String, String) {
    let mut cams = String::from("# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n");
    let mut imgs = String::from("# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n");
    for (i, (name, c)) in views.iter().enumerate() {
        let id = i + 1;
        let _ = writeln!(
            cams,
            "{id} PINHOLE {} {} {:?} {:?} {:?} {:?}",
            c.width,
            c.height,
            c.fx,
            c.fy,
            c.cx + 0.5,
            c.cy + 0.5
        );
        let q = c.world_to_camera.rotation.quaternion();
        let t = c.world_to_camera.translation.vector;
        let _ = writeln!(
            imgs,
            "{id} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {id} {name}\n",
            q.w, q.i, q.j, q.k, t.x, t.y, t.z
        );
    }
    (cams, imgs)
}
