//! The colour camera relative to the range sensor (the paper's section 2.4): cameras for the
//! turntable views of a capture from the aligned scans.
//!
//! The object turns with the turntable; the range sensor and the colour camera stand still,
//! rigidly mounted to each other. With the aligned poses `sensor_to_world(theta_k)` of the scans
//! (world = the object's frame) and the camera's pose relative to the sensor
//! (`camera_from_sensor`, which the user provides, e.g. from a checkerboard seen by both), the
//! camera of a view at turntable angle `theta` is
//! `world_to_camera(theta) = camera_from_sensor * sensor_to_world(theta)^-1`, where
//! `sensor_to_world(theta)` is the aligned pose when a scan was taken at that angle and otherwise
//! the first scan's pose turned about the turntable axis fitted to all aligned poses.

use nalgebra::{DMatrix, DVector, Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::error::{Result, ScanError};

/// The turntable's axis in the world (object) frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurntableAxis {
    /// A point on the axis.
    pub point: Point3<f64>,
    /// Unit direction: turning by `+theta` degrees is a right-handed rotation about it.
    pub direction: Vector3<f64>,
    /// Reading of the reference pose.
    pub reference_deg: f64,
    /// The reference pose (sensor to world at `reference_deg`).
    pub reference: Isometry3<f64>,
}

impl TurntableAxis {
    /// Sensor-to-world pose at turntable reading `deg`.
    pub fn pose_at(&self, deg: f64) -> Isometry3<f64> {
        let rot = UnitQuaternion::from_scaled_axis(
            self.direction * (deg - self.reference_deg).to_radians(),
        );
        let o = self.point.coords;
        let turn = Isometry3::from_parts(Translation3::from(o - rot * o), rot);
        turn * self.reference
    }
}

/// Fits the turntable axis to aligned poses and their readings (degrees). Needs two poses at
/// readings that differ by neither 0 nor 180 degrees.
pub fn fit_turntable(poses: &[Isometry3<f64>], degs: &[f64]) -> Result<TurntableAxis> {
    let bad = |m: &str| ScanError::Numerical {
        context: "turntable axis".into(),
        message: m.into(),
    };
    if poses.len() != degs.len() || poses.len() < 2 {
        return Err(bad("needs at least two poses with readings"));
    }
    let p0 = poses[0];
    let mut axis = Vector3::zeros();
    let mut used = Vec::new();
    for k in 1..poses.len() {
        let d = (degs[k] - degs[0]).rem_euclid(360.0);
        let q = poses[k].rotation * p0.rotation.inverse();
        let Some((a, angle)) = q.axis_angle() else {
            continue;
        };
        if angle.sin().abs() < 0.2 {
            continue;
        }
        let a = if d < 180.0 {
            a.into_inner()
        } else {
            -a.into_inner()
        };
        axis += a * angle.sin().abs();
        used.push(k);
    }
    if used.is_empty() || axis.norm() < 1e-9 {
        return Err(bad("no pair of poses turned by a usable angle"));
    }
    let a = axis.normalize();
    // (I - Q_k) o = t_k - Q_k t_0 for a rotation about the line through o; a . o = 0 fixes o.
    let mut m = DMatrix::<f64>::zeros(3 * used.len() + 1, 3);
    let mut rhs = DVector::<f64>::zeros(3 * used.len() + 1);
    for (r, &k) in used.iter().enumerate() {
        let q = UnitQuaternion::from_scaled_axis(a * (degs[k] - degs[0]).to_radians());
        let qm = q.to_rotation_matrix().into_inner();
        let i_q = nalgebra::Matrix3::identity() - qm;
        let c = poses[k].translation.vector - q * p0.translation.vector;
        m.view_mut((3 * r, 0), (3, 3)).copy_from(&i_q);
        rhs.rows_mut(3 * r, 3).copy_from(&c);
    }
    let last = 3 * used.len();
    for c in 0..3 {
        m[(last, c)] = a[c];
    }
    let o = m.clone().svd(true, true).solve(&rhs, 1e-12).map_err(bad)?;
    Ok(TurntableAxis {
        point: Point3::new(o[0], o[1], o[2]),
        direction: a,
        reference_deg: degs[0],
        reference: p0,
    })
}

/// `world_to_camera` of the colour camera for each view reading in `view_degs`: the aligned pose
/// when a scan has that reading (within 1e-6 degrees), else the fitted turntable axis.
pub fn view_cameras(
    poses: &[Isometry3<f64>],
    degs: &[f64],
    camera_from_sensor: &Isometry3<f64>,
    view_degs: &[f64],
) -> Result<Vec<Isometry3<f64>>> {
    let axis = fit_turntable(poses, degs)?;
    Ok(view_degs
        .iter()
        .map(|&v| {
            let s2w = degs
                .iter()
                .position(|&d| (d - v).abs() < 1e-6)
                .map(|k| poses[k])
                .unwrap_or_else(|| axis.pose_at(v));
            camera_from_sensor * s2w.inverse()
        })
        .collect())
}

/// Capture cameras (`wavetex_geometry::Camera`: undistorted pinhole with the calibrated fx, fy,
/// cx, cy) for each view reading; see [`view_cameras`].
pub fn capture_cameras(
    poses: &[Isometry3<f64>],
    degs: &[f64],
    camera_from_sensor: &Isometry3<f64>,
    intrinsics: &crate::calibrate::Intrinsics,
    view_degs: &[f64],
) -> Result<Vec<wavetex_geometry::Camera>> {
    view_cameras(poses, degs, camera_from_sensor, view_degs)?
        .iter()
        .enumerate()
        .map(|(k, w2c)| {
            let i = intrinsics;
            wavetex_geometry::Camera::new(
                i.width,
                i.height,
                i.fx,
                i.fy,
                i.cx,
                i.cy,
                crate::io::isometry_to_matrix(w2c),
            )
            .map_err(|e| ScanError::Numerical {
                context: format!("camera of view {k}"),
                message: e.to_string(),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::true_pose;

    #[test]
    fn axis_and_views_from_turntable_poses() {
        let degs: Vec<f64> = (0..12).map(|k| 30.0 * k as f64).collect();
        let poses: Vec<_> = degs.iter().map(|&d| true_pose(d)).collect();
        let axis = fit_turntable(&poses, &degs).expect("fits");
        assert!(
            (axis.direction - Vector3::y()).norm() < 1e-9,
            "{:?}",
            axis.direction
        );
        assert!(axis.point.coords.norm() < 1e-9);
        for d in [15.0, 45.0, 200.0] {
            let (r, t) = crate::align::pose_difference(&axis.pose_at(d), &true_pose(d));
            assert!(r < 1e-7 && t < 1e-9, "{d}: {r} {t}");
        }
        let mount = Isometry3::translation(0.1, 0.0, 0.0);
        let cams = view_cameras(&poses, &degs, &mount, &[30.0, 45.0]).expect("cameras");
        let expect = mount * true_pose(45.0).inverse();
        let (r, t) = crate::align::pose_difference(&cams[1], &expect);
        assert!(r < 1e-7 && t < 1e-9);
        assert_eq!(cams[0], mount * poses[1].inverse());
        assert!(fit_turntable(&poses[..1], &degs[..1]).is_err());
        let intr = crate::calibrate::Intrinsics {
            width: 64,
            height: 48,
            fx: 80.0,
            fy: 80.0,
            cx: 31.5,
            cy: 23.5,
            k1: 0.0,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
        };
        let models = capture_cameras(&poses, &degs, &mount, &intr, &[45.0]).expect("cameras");
        // The sensor looks at the object's centre; the camera sits 0.1 to its right.
        let (u, v, _) = models[0].project(&Point3::origin()).expect("in front");
        let d = (0.35f64.powi(2) + 0.75f64.powi(2) + 3.3f64.powi(2)).sqrt();
        assert!(
            (u - 31.5 - 80.0 * 0.1 / d).abs() < 1e-6 && (v - 23.5).abs() < 1e-6,
            "{u} {v}"
        );
    }
}
