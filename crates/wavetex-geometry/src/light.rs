//! Light sources: a point light with radiant intensity, or a directional light.

use nalgebra::{Point3, Unit, Vector3};

/// A light of the capture, in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Light {
    /// Point light: irradiance at distance `d` is `intensity / d^2`.
    Point {
        position: Point3<f64>,
        intensity: [f64; 3],
    },
    /// Directional light; `direction` points from the object toward the light.
    Directional {
        direction: Unit<Vector3<f64>>,
        intensity: [f64; 3],
    },
}

impl Light {
    /// Unit vector from `p` toward the light and the irradiance `E` (per channel) that a surface
    /// facing the light head-on receives at `p`.
    pub fn incident(&self, p: &Point3<f64>) -> (Vector3<f64>, [f64; 3]) {
        match *self {
            Light::Point {
                position,
                intensity,
            } => {
                let d = position - p;
                let d2 = d.norm_squared().max(1e-300);
                let inv = 1.0 / d2;
                (
                    d / d2.sqrt(),
                    [intensity[0] * inv, intensity[1] * inv, intensity[2] * inv],
                )
            }
            Light::Directional {
                direction,
                intensity,
            } => (direction.into_inner(), intensity),
        }
    }
}
