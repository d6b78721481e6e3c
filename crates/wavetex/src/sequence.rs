//! The views `wavetex render` draws: listed views as given, or an orbit of `N` cameras around
//! the turntable ([`SequenceParams`]), resized and relit on request.
//!
//! The turntable is recovered from the model's captured camera centres
//! ([`wavetex_render::Turntable`], whose module documents the azimuth and elevation
//! conventions). An orbit keeps the first listed view's camera (distance, elevation,
//! intrinsics) and turns it by `360 k / N` degrees, `k = 0..N`; its light turns with it unless
//! `light_azimuth` / `light_elevation` place one (relative to each frame's camera azimuth, so a
//! sequence shows the object turning under a fixed studio light).

use wavetex_geometry::{Camera, Light};
use wavetex_render::{resize_camera, Turntable};

use crate::model::Model;
use crate::Error;

/// A view to render.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedView {
    /// Output name (file stem).
    pub name: String,
    /// Camera.
    pub camera: Camera,
    /// Light.
    pub light: Light,
    /// Turntable angle (for the residual interpolation), if known.
    pub turntable_deg: Option<f64>,
}

/// How to derive the rendered views from the listed ones.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SequenceParams {
    /// `Some(N)`: `N` views around the turntable from the first listed view.
    pub orbit: Option<u32>,
    /// Image size `(width, height)`, intrinsics scaled.
    pub size: Option<(u32, u32)>,
    /// Light azimuth in degrees from the camera's azimuth (default: the view's own light's).
    pub light_azimuth: Option<f64>,
    /// Light elevation in degrees above the turntable plane (default: the view's own light's).
    pub light_elevation: Option<f64>,
}

/// Most views of an orbit.
pub const MAX_ORBIT: u32 = 100_000;

impl Model {
    /// The model's turntable ([`Turntable::estimate`] over the captured conditions), oriented
    /// by `first_camera`'s image up.
    pub fn turntable(&self, first_camera: &Camera) -> Turntable {
        Turntable::estimate(&self.conditions, first_camera, &self.center())
    }
}

/// Name of orbit frame `k` of `n`: `orbit_000`, zero-padded to the width of `n - 1` (at least
/// three digits), so the names sort in frame order (and ffmpeg's `%0Nd` pattern reads them).
pub fn orbit_name(k: u32, n: u32) -> String {
    format!("orbit_{k:0w$}", w = orbit_digits(n))
}

/// Digits of the frame numbers of an orbit of `n` frames.
pub fn orbit_digits(n: u32) -> usize {
    n.saturating_sub(1).max(1).to_string().len().max(3)
}

/// The views to render from `listed` (not empty; `(name, camera, light, turntable_deg)` as
/// read from a views document) under `params`. `source` names the document in errors.
pub fn plan_views(
    model: &Model,
    listed: &[PlannedView],
    params: &SequenceParams,
    source: &std::path::Path,
) -> Result<Vec<PlannedView>, Error> {
    let Some(first) = listed.first() else {
        return Err(Error::invalid(source, "views", "no views"));
    };
    for (opt, v) in [
        ("--light-azimuth", params.light_azimuth),
        ("--light-elevation", params.light_elevation),
    ] {
        if let Some(x) = v {
            if !x.is_finite() {
                return Err(Error::option(opt, format!("not a number: {x}")));
            }
        }
    }
    if let Some(e) = params.light_elevation {
        if !(-90.0..=90.0).contains(&e) {
            return Err(Error::option(
                "--light-elevation",
                format!("must be in [-90, 90] degrees, got {e}"),
            ));
        }
    }
    if let Some((w, h)) = params.size {
        if w == 0 || h == 0 {
            return Err(Error::option(
                "--size",
                format!("width and height must be positive, got {w}x{h}"),
            ));
        }
    }
    let turntable = model.turntable(&first.camera);
    let mut out: Vec<PlannedView> = match params.orbit {
        None => listed.to_vec(),
        Some(0) => return Err(Error::option("--orbit", "at least 1 view")),
        Some(n) if n > MAX_ORBIT => {
            return Err(Error::option(
                "--orbit",
                format!("at most {MAX_ORBIT} views, got {n}"),
            ))
        }
        Some(n) => {
            let a0 = turntable.azimuth(&first.camera.center());
            (0..n)
                .map(|k| {
                    let deg = 360.0 * f64::from(k) / f64::from(n);
                    PlannedView {
                        name: orbit_name(k, n),
                        camera: turntable.orbit_camera(&first.camera, deg),
                        light: turntable.orbit_light(&first.light, deg),
                        turntable_deg: turntable.turntable_deg(a0 + deg),
                    }
                })
                .collect()
        }
    };
    for v in &mut out {
        if let Some((w, h)) = params.size {
            v.camera = resize_camera(&v.camera, w, h);
        }
        if params.light_azimuth.is_some() || params.light_elevation.is_some() {
            let centre = v.camera.center();
            let (a, e) = turntable.light_angles(&v.light, &centre);
            v.light = turntable.light_at(
                &v.light,
                turntable.azimuth(&centre),
                params.light_azimuth.unwrap_or(a),
                params.light_elevation.unwrap_or(e),
            );
        }
    }
    Ok(out)
}
