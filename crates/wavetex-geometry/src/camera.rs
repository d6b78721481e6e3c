//! Pinhole camera in the OpenCV convention (x right, y down, z forward; the centre of the top-left
//! pixel is (0, 0)): pixel `(u, v) = (fx X/Z + cx, fy Y/Z + cy)` for camera coordinates `(X, Y, Z)`.
//! Pixel `(x, y)` covers `[x - 0.5, x + 0.5) x [y - 0.5, y + 0.5)`.

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3,
};

use crate::error::CameraError;

/// Intrinsics and pose of one view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length in pixels along x.
    pub fx: f64,
    /// Focal length in pixels along y.
    pub fy: f64,
    /// Principal point x (pixel coordinates, pixel centres at integers).
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
    /// Rigid transform from world to camera coordinates.
    pub world_to_camera: Isometry3<f64>,
}

/// Tolerance on orthonormality of the rotation part of `world_to_camera`.
pub const RIGID_TOLERANCE: f64 = 1e-6;

impl Camera {
    /// Validates and builds a camera from the capture's fields (`world_to_camera` row-major 4x4).
    pub fn new(
        width: u32,
        height: u32,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        world_to_camera: [[f64; 4]; 4],
    ) -> Result<Camera, CameraError> {
        if width == 0 {
            return Err(CameraError::ZeroSize { field: "width" });
        }
        if height == 0 {
            return Err(CameraError::ZeroSize { field: "height" });
        }
        for (field, v) in [("fx", fx), ("fy", fy), ("cx", cx), ("cy", cy)] {
            if !v.is_finite() {
                return Err(CameraError::NonFinite { field });
            }
        }
        for (field, v) in [("fx", fx), ("fy", fy)] {
            if v <= 0.0 {
                return Err(CameraError::NonPositiveFocal { field, value: v });
            }
        }
        if world_to_camera.iter().flatten().any(|v| !v.is_finite()) {
            return Err(CameraError::NonFinite {
                field: "world_to_camera",
            });
        }
        let m = &world_to_camera;
        if m[3] != [0.0, 0.0, 0.0, 1.0] {
            return Err(CameraError::NotRigid {
                reason: format!("last row is {:?}, expected [0, 0, 0, 1]", m[3]),
            });
        }
        let r = Matrix3::new(
            m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
        );
        let err = (r.transpose() * r - Matrix3::identity()).abs().max();
        if err > RIGID_TOLERANCE {
            return Err(CameraError::NotRigid {
                reason: format!("rotation is not orthonormal (max |R^T R - I| = {err:.3e})"),
            });
        }
        let det = r.determinant();
        if det <= 0.0 {
            return Err(CameraError::NotRigid {
                reason: format!("rotation has determinant {det:.6}, expected +1"),
            });
        }
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        let t = Translation3::new(m[0][3], m[1][3], m[2][3]);
        Ok(Camera {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            world_to_camera: Isometry3::from_parts(t, rot),
        })
    }

    /// Camera centre in world coordinates.
    pub fn center(&self) -> Point3<f64> {
        self.world_to_camera.inverse() * Point3::origin()
    }

    /// World point in camera coordinates.
    pub fn to_camera(&self, p: &Point3<f64>) -> Point3<f64> {
        self.world_to_camera * p
    }

    /// Projects a world point: `(u, v, Z)` with `Z` the depth along the optical axis, or `None`
    /// when the point is not in front of the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let c = self.world_to_camera * p;
        if c.z <= 1e-12 {
            return None;
        }
        Some((
            self.fx * c.x / c.z + self.cx,
            self.fy * c.y / c.z + self.cy,
            c.z,
        ))
    }

    /// Unit direction (world coordinates) of the ray through pixel coordinates `(u, v)`.
    pub fn ray_direction(&self, u: f64, v: f64) -> Unit<Vector3<f64>> {
        let d = self.ray_direction_camera(u, v);
        Unit::new_normalize(self.world_to_camera.rotation.inverse() * d)
    }

    /// Direction (camera coordinates, `Z = 1`, not normalised) of the ray through `(u, v)`.
    pub fn ray_direction_camera(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }

    /// Whether pixel coordinates `(u, v)` fall inside the image (pixel `x` covers `[x-0.5, x+0.5)`).
    pub fn contains(&self, u: f64, v: f64) -> bool {
        u >= -0.5 && v >= -0.5 && u < self.width as f64 - 0.5 && v < self.height as f64 - 0.5
    }

    /// Number of pixels.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Camera at `eye` looking at `target` (world `up` hint), for synthetic tests and shadow maps.
    pub fn look_at(
        width: u32,
        height: u32,
        f: f64,
        eye: Point3<f64>,
        target: Point3<f64>,
        up: Vector3<f64>,
    ) -> Camera {
        let z = (target - eye).normalize();
        let mut x = z.cross(&(-up));
        if x.norm() < 1e-9 {
            x = z.cross(&Vector3::x());
            if x.norm() < 1e-9 {
                x = z.cross(&Vector3::y());
            }
        }
        let x = x.normalize();
        let y = z.cross(&x);
        // Rows of R are the camera axes in world coordinates.
        let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        let t = -(rot * eye.coords);
        Camera {
            width,
            height,
            fx: f,
            fy: f,
            cx: (width as f64 - 1.0) * 0.5,
            cy: (height as f64 - 1.0) * 0.5,
            world_to_camera: Isometry3::from_parts(Translation3::from(t), rot),
        }
    }
}
