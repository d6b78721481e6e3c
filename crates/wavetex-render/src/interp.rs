//! Which captured views' residuals to use for a new rendering condition, and with what weights.
//!
//! The residual is only known for the captured conditions. For any other condition it is blended
//! from the nearest captured ones: the two turntable neighbours when every captured view and the
//! query carry `turntable_deg` (linear in angle, wrapping around 360 degrees), otherwise the two
//! captured conditions nearest by view direction plus light direction (inverse-distance
//! weights). A condition equal to a captured one gets that view's residual alone.

use nalgebra::{Point3, Vector3};
use wavetex_geometry::Light;

/// A rendering condition as the interpolation sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Condition {
    /// Camera centre (world).
    pub camera_center: Point3<f64>,
    /// Light of the condition.
    pub light: Light,
    /// Turntable angle in degrees, if known.
    pub turntable_deg: Option<f64>,
}

/// Weights over captured views: `(view index, weight)`, weights summing to 1, at most two.
pub type ViewWeights = Vec<(usize, f32)>;

fn light_dir(light: &Light, center: &Point3<f64>) -> Vector3<f64> {
    let (l, _) = light.incident(center);
    l
}

/// Interpolation weights of `query` over `captured` (empty `captured` gives no weights).
/// `object_center` is where directions are measured from (the mesh's bounding-sphere centre).
pub fn residual_weights(
    captured: &[Condition],
    query: &Condition,
    object_center: &Point3<f64>,
) -> ViewWeights {
    if captured.is_empty() {
        return Vec::new();
    }
    if let (Some(q), true) = (
        query.turntable_deg,
        captured.iter().all(|c| c.turntable_deg.is_some()),
    ) {
        if let Some(w) = turntable_weights(captured, q) {
            return w;
        }
    }
    let dir = |c: &Condition| {
        let v = (c.camera_center - object_center).normalize();
        let l = light_dir(&c.light, object_center);
        (v, l)
    };
    let (qv, ql) = dir(query);
    let mut d: Vec<(f64, usize)> = captured
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let (v, l) = dir(c);
            (qv.angle(&v) + ql.angle(&l), i)
        })
        .collect();
    d.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    if d[0].0 < 1e-9 || d.len() == 1 {
        return vec![(d[0].1, 1.0)];
    }
    let (w0, w1) = (1.0 / d[0].0, 1.0 / d[1].0);
    let s = w0 + w1;
    vec![(d[0].1, (w0 / s) as f32), (d[1].1, (w1 / s) as f32)]
}

/// Linear interpolation between the two captured turntable angles around `q` (circularly).
fn turntable_weights(captured: &[Condition], q: f64) -> Option<ViewWeights> {
    let norm = |a: f64| a.rem_euclid(360.0);
    let q = norm(q);
    // Nearest captured angle at or below q (going backwards) and above q (going forwards).
    let mut below: Option<(f64, usize)> = None;
    let mut above: Option<(f64, usize)> = None;
    for (i, c) in captured.iter().enumerate() {
        let a = norm(c.turntable_deg?);
        let back = norm(q - a); // distance going backwards from q to a
        let fwd = norm(a - q);
        if back < 1e-9 || fwd < 1e-9 {
            return Some(vec![(i, 1.0)]);
        }
        if below.is_none_or(|(d, _)| back < d) {
            below = Some((back, i));
        }
        if above.is_none_or(|(d, _)| fwd < d) {
            above = Some((fwd, i));
        }
    }
    let ((db, ib), (da, ia)) = (below?, above?);
    if ib == ia {
        return Some(vec![(ib, 1.0)]);
    }
    let wb = da / (da + db);
    Some(vec![(ib, wb as f32), (ia, (1.0 - wb) as f32)])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cond(deg: f64) -> Condition {
        let r = deg.to_radians();
        Condition {
            camera_center: Point3::new(3.0 * r.sin(), 0.5, 3.0 * r.cos()),
            light: Light::Point {
                position: Point3::new(3.0 * r.sin() - 1.0, 1.5, 3.0 * r.cos()),
                intensity: [1.0; 3],
            },
            turntable_deg: Some(deg),
        }
    }

    #[test]
    fn turntable_halfway_and_wraparound() {
        let caps: Vec<_> = (0..36).map(|k| cond(10.0 * k as f64)).collect();
        let w = residual_weights(&caps, &cond(5.0), &Point3::origin());
        assert_eq!(w.len(), 2);
        assert_eq!((w[0].0, w[1].0), (0, 1));
        assert!((w[0].1 - 0.5).abs() < 1e-6 && (w[1].1 - 0.5).abs() < 1e-6);
        let w = residual_weights(&caps, &cond(357.5), &Point3::origin());
        assert_eq!((w[0].0, w[1].0), (35, 0));
        assert!((w[0].1 - 0.25).abs() < 1e-6, "{w:?}");
        let w = residual_weights(&caps, &cond(120.0), &Point3::origin());
        assert_eq!(w, vec![(12, 1.0)]);
    }

    #[test]
    fn direction_fallback_prefers_nearest() {
        let caps: Vec<_> = (0..12)
            .map(|k| Condition {
                turntable_deg: None,
                ..cond(30.0 * k as f64)
            })
            .collect();
        let q = Condition {
            turntable_deg: None,
            ..cond(40.0)
        };
        let w = residual_weights(&caps, &q, &Point3::origin());
        assert_eq!(w.len(), 2);
        assert_eq!(w[0].0, 1, "{w:?}");
        assert_eq!(w[1].0, 2, "{w:?}");
        assert!(w[0].1 > w[1].1);
        assert!(((w[0].1 + w[1].1) - 1.0).abs() < 1e-6);
        let exact = Condition {
            turntable_deg: None,
            ..cond(60.0)
        };
        assert_eq!(
            residual_weights(&caps, &exact, &Point3::origin()),
            vec![(2, 1.0)]
        );
    }
}
