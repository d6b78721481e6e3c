//! Light sources: a point light with radiant intensity, or a directional light.

use nalgebra::{Point3, Unit, Vector3};

/// A light of the capture, in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Light {
    /// Point light: irradiance at distance `d` is `intensity / d^2`.
    Point {
        /// World position.
        position: Point3<f64>,
        /// Radiant intensity per channel.
        intensity: [f64; 3],
    },
    /// Directional light; `direction` points from the object toward the light.
    Directional {
        /// Unit direction toward the light.
        direction: Unit<Vector3<f64>>,
        /// Radiant intensity per channel.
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

impl Light {
    /// Position of a point light, `None` for a directional one.
    pub fn position(&self) -> Option<Point3<f64>> {
        match *self {
            Light::Point { position, .. } => Some(position),
            Light::Directional { .. } => None,
        }
    }

    /// A position standing in for the light: the point light's position, or for a directional
    /// light the point at `distance` from `center` along the light direction.
    pub fn position_or_far(&self, center: &Point3<f64>, distance: f64) -> Point3<f64> {
        match *self {
            Light::Point { position, .. } => position,
            Light::Directional { direction, .. } => center + direction.into_inner() * distance,
        }
    }

    /// Per-channel intensity.
    pub fn intensity(&self) -> [f64; 3] {
        match *self {
            Light::Point { intensity, .. } | Light::Directional { intensity, .. } => intensity,
        }
    }
}
