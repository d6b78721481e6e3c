//! Pinhole camera in the OpenCV convention (x right, y down, z forward; the centre of the top-left
//! pixel is (0, 0)): pixel `(u, v) = (fx X/Z + cx, fy Y/Z + cy)` for camera coordinates `(X, Y, Z)`.

use nalgebra::{Isometry3, Point3};

/// Intrinsics and pose of one view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Rigid transform from world to camera coordinates.
    pub world_to_camera: Isometry3<f64>,
}

impl Camera {
    /// Camera centre in world coordinates.
    pub fn center(&self) -> Point3<f64> {
        self.world_to_camera.inverse() * Point3::origin()
    }

    /// Projects a world point: `(u, v, Z)` with `Z` the depth along the optical axis, or `None`
    /// when the point is not in front of the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let c = self.world_to_camera * p;
        if c.z <= 1e-12 {
            return None;
        }
        Some((self.fx * c.x / c.z + self.cx, self.fy * c.y / c.z + self.cy, c.z))
    }
}
