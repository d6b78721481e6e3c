//! The ground truth of a synthetic capture: procedural reflectance parameters over the surface,
//! the turntable cameras and lights, and the effects the method's models cannot represent.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use wavetex_geometry::{Camera, Light};

/// Specular lobe used to render a synthetic capture.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Lobe {
    /// Exactly the method's simplified Torrance–Sparrow model.
    TorranceSparrow,
    /// A GGX microfacet lobe with Schlick's Fresnel term (what real coatings look more like);
    /// `alpha` is the GGX roughness, `f0` the reflectance at normal incidence. The lobe is
    /// scaled so that its peak matches the Torrance–Sparrow lobe of the same texel.
    GgxFresnel { alpha: f64, f0: f64 },
}

/// Procedural diffuse albedo pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pattern {
    /// Smooth colour bands plus a checkerboard in longitude/latitude.
    Checker,
    /// Smooth colour variation only (no edges).
    Smooth,
}

/// Effects outside the method's models; each defaults to off.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Effects {
    /// Specular lobe shape.
    pub lobe: Lobe,
    /// Ambient light as a fraction of the point light's irradiance at the object centre
    /// (an interreflection stand-in), added to the diffuse component.
    pub ambient: f64,
    /// Render cast shadows (the models predict them, so this is on by default).
    pub shadows: bool,
    /// Standard deviation of additive Gaussian sensor noise, in linear units of full scale.
    pub noise: f64,
    /// Write 8-bit PNGs instead of 16-bit.
    pub quantize8: bool,
    /// Exposure multiplier; above 1 makes highlights clip at the top code value (saturation).
    pub exposure: f64,
    /// Fraction of the specular reflection that leaks through the crossed polarizers.
    pub leak: f64,
}

impl Default for Effects {
    fn default() -> Self {
        Self {
            lobe: Lobe::TorranceSparrow,
            ambient: 0.0,
            shadows: true,
            noise: 0.0,
            quantize8: false,
            exposure: 1.0,
            leak: 0.0,
        }
    }
}

/// Reflectance parameters of the synthetic object as functions of the surface point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Materials {
    /// Albedo pattern.
    pub pattern: Pattern,
    /// Specular `K_s` per channel (constant).
    pub ks: [f64; 3],
    /// `sigma` at the bottom and at the top of the object; varies linearly with height.
    pub sigma_range: [f64; 2],
    /// A second coating over a coarse checker of the surface (3 sectors in longitude per half
    /// turn x 4 bands in latitude, independent of the albedo's checker): an object of two
    /// specular materials. `None`: one coating everywhere.
    #[serde(default)]
    pub second_coat: Option<Coat>,
}

/// A specular coating: `K_s` per channel and the lobe width.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Coat {
    /// `K_s` per channel.
    pub ks: [f64; 3],
    /// `sigma` (radians).
    pub sigma: f64,
}

impl Default for Materials {
    fn default() -> Self {
        Self {
            pattern: Pattern::Checker,
            ks: [0.08, 0.08, 0.08],
            sigma_range: [0.12, 0.2],
            second_coat: None,
        }
    }
}

impl Materials {
    /// Diffuse albedo `K_d` at object-space point `p`.
    pub fn kd(&self, p: &Point3<f64>) -> [f64; 3] {
        let r = p.coords.norm().max(1e-12);
        let lat = (p.y / r).clamp(-1.0, 1.0).asin();
        let lon = p.z.atan2(p.x);
        let base = [
            0.45 + 0.25 * (2.0 * lon).cos(),
            0.40 + 0.2 * (3.0 * lat).sin(),
            0.35 + 0.2 * (lon + 2.0 * lat).sin(),
        ];
        match self.pattern {
            Pattern::Smooth => base,
            Pattern::Checker => {
                let cu = ((lon / std::f64::consts::PI * 4.0).floor() as i64).rem_euclid(2);
                let cv = ((lat / std::f64::consts::PI * 6.0).floor() as i64).rem_euclid(2);
                let f = if cu == cv { 1.0 } else { 0.55 };
                base.map(|c| c * f)
            }
        }
    }

    /// `sigma` at `p`: linear in height between the two ends of `sigma_range`, or the second
    /// coat's where it lies.
    pub fn sigma(&self, p: &Point3<f64>) -> f64 {
        if let Some(c) = self.coat_at(p) {
            return c.sigma;
        }
        let t = ((p.y + 0.5) / 1.0).clamp(0.0, 1.0);
        self.sigma_range[0] + t * (self.sigma_range[1] - self.sigma_range[0])
    }

    /// `K_s` at `p`: `ks`, or the second coat's where it lies.
    pub fn ks_at(&self, p: &Point3<f64>) -> [f64; 3] {
        self.coat_at(p).map_or(self.ks, |c| c.ks)
    }

    /// The second coat where it covers `p`.
    fn coat_at(&self, p: &Point3<f64>) -> Option<&Coat> {
        let c = self.second_coat.as_ref()?;
        let r = p.coords.norm().max(1e-12);
        let lat = (p.y / r).clamp(-1.0, 1.0).asin();
        let lon = p.z.atan2(p.x);
        let cu = (lon / std::f64::consts::PI * 3.0).floor() as i64;
        let cv = (lat / std::f64::consts::PI * 4.0).floor() as i64;
        ((cu + cv).rem_euclid(2) == 1).then_some(c)
    }
}

/// Turntable rig: a camera orbiting the object's y axis at fixed elevation, with a point light
/// fixed relative to the camera (the object turns, camera and light stay).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rig {
    /// Image side in pixels (square images).
    pub size: u32,
    /// Camera distance to the turntable axis point at the object centre.
    pub distance: f64,
    /// Camera elevation in degrees.
    pub elevation_deg: f64,
    /// Horizontal field of view in degrees.
    pub fov_deg: f64,
    /// Light position relative to the camera centre, in the camera's (right, up, back) frame.
    pub light_offset: [f64; 3],
    /// Point light radiant intensity (grey).
    pub intensity: f64,
}

impl Default for Rig {
    fn default() -> Self {
        Self {
            size: 96,
            distance: 3.5,
            elevation_deg: 15.0,
            fov_deg: 30.0,
            light_offset: [-1.0, 1.0, -0.3],
            intensity: 16.0,
        }
    }
}

impl Rig {
    /// Camera and light of the view at turntable angle `deg`, with the light turned by a further
    /// `light_extra_deg` around the axis (0 for captured views, 25 for the relit held-out views).
    pub fn view(&self, deg: f64, light_extra_deg: f64) -> (Camera, Light) {
        let el = self.elevation_deg.to_radians();
        let c0 = Point3::new(0.0, self.distance * el.sin(), self.distance * el.cos());
        let target = Point3::new(0.0, 0.0, 0.0);
        let rot = Rotation3::from_axis_angle(&Vector3::y_axis(), deg.to_radians());
        let center = rot * c0;
        let f = (target - center).normalize();
        let r = f.cross(&Vector3::y()).normalize();
        let d = f.cross(&r);
        let m = Matrix3::from_rows(&[r.transpose(), d.transpose(), f.transpose()]);
        // `m` is orthonormal by construction: taken as it is (`UnitQuaternion::from_matrix`
        // searches for the nearest rotation from the identity and stopped there at a half turn,
        // which turned the 180-degree view's camera away from the object).
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
        let t = -(rotation * center.coords);
        let world_to_camera = Isometry3::from_parts(Translation3::from(t), rotation);
        let half = (self.fov_deg.to_radians() / 2.0).tan();
        let fl = f64::from(self.size) / 2.0 / half;
        let cc = (f64::from(self.size) - 1.0) / 2.0;
        let camera = Camera {
            width: self.size,
            height: self.size,
            fx: fl,
            fy: fl,
            cx: cc,
            cy: cc,
            world_to_camera,
        };
        let o = self.light_offset;
        let light_pos = center + r * o[0] - d * o[1] - f * o[2];
        let extra = Rotation3::from_axis_angle(&Vector3::y_axis(), light_extra_deg.to_radians());
        let light = Light::Point {
            position: extra * light_pos,
            intensity: [self.intensity; 3],
        };
        (camera, light)
    }
}

/// GGX normal distribution times Schlick Fresnel, normalised to 1 at the mirror direction and
/// divided by `cos(theta_r)` like the Torrance–Sparrow lobe.
pub fn ggx_lobe(
    alpha_ggx: f64,
    f0: f64,
    n: &Vector3<f64>,
    l: &Vector3<f64>,
    v: &Vector3<f64>,
) -> f64 {
    let h = match wavetex_reflectance::model::unit(&(l + v)) {
        Some(h) => h,
        None => return 0.0,
    };
    let cos_r = n.dot(v);
    if cos_r <= 0.0 || n.dot(l) <= 0.0 {
        return 0.0;
    }
    let nh = n.dot(&h).clamp(0.0, 1.0);
    let a2 = alpha_ggx * alpha_ggx;
    let denom = nh * nh * (a2 - 1.0) + 1.0;
    // D(h) / D(n) for the GGX distribution D = a^2 / (pi (nh^2 (a^2 - 1) + 1)^2): 1 at the peak.
    let d = a2 * a2 / (denom * denom);
    let vh = v.dot(&h).clamp(0.0, 1.0);
    let fresnel = f0 + (1.0 - f0) * (1.0 - vh).powi(5);
    d * fresnel / f0.max(1e-6) / cos_r.max(wavetex_reflectance::model::MIN_COS_R)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every turntable view's camera looks at the target with the look-at basis (right, down,
    /// forward), whatever the angle: the rotation must be the basis itself, also near a half
    /// turn from the identity (the views facing the world's -z are 165 degrees from it at the
    /// default elevation).
    #[test]
    fn rig_cameras_have_the_look_at_rotation_at_every_angle() {
        for rig in [
            Rig::default(),
            Rig {
                elevation_deg: 0.0,
                ..Rig::default()
            },
            Rig {
                elevation_deg: -30.0,
                ..Rig::default()
            },
        ] {
            for k in 0..=720 {
                let deg = f64::from(k) * 0.5;
                let (cam, _) = rig.view(deg, 0.0);
                let center = cam.center();
                let f = (Point3::origin() - center).normalize();
                let r = f.cross(&Vector3::y()).normalize();
                let d = f.cross(&r);
                let got = cam.world_to_camera.rotation.to_rotation_matrix();
                let m = got.matrix();
                for (row, want) in [r, d, f].iter().enumerate() {
                    let err = (m.row(row).transpose() - want).norm();
                    assert!(
                        err < 1e-9,
                        "elevation {}, {deg} deg: row {row} off by {err}",
                        rig.elevation_deg
                    );
                }
                let (u, v, _) = cam.project(&Point3::origin()).expect("target in front");
                let c = (f64::from(cam.width) - 1.0) / 2.0;
                assert!(
                    (u - c).abs() < 1e-6 && (v - c).abs() < 1e-6,
                    "{deg}: {u} {v}"
                );
            }
        }
    }
}
