//! The residual of a model for any condition: blended from the nearest captured conditions
//! ([`crate::residual_weights`]) and, where the light moved relative to the camera, transferred
//! by the change of diffuse shading ([`transfer_factors`]).
//!
//! Under the captured light the residual applies as is. Under another light only its
//! diffuse-like part transfers: scaled by the ratio of the new to the captured diffuse shading
//! (clamped to `[0, 4]`), and faded out where the captured view's model had a highlight (there
//! the residual mostly corrects the specular lobe, which moved with the light).

use std::borrow::Cow;

use nalgebra::Point3;
use wavetex_geometry::{Light, ShadowParams};

use crate::interp::{residual_weights, Condition};
use crate::texels::{lit_mask_where, model_texels};
use crate::view::{ModelParts, ModelView};

/// The residual of a model as the renderer reads it: per component and captured view, one value
/// per texel of the model's atlas. A decoder that holds every view borrows them; one that
/// reconstructs views on demand (the facade's `CodedResidual`) computes the view asked for, and
/// only the texels asked for.
pub trait ResidualViews {
    /// Residual components (1: the unfiltered residual; 2: diffuse and specular).
    fn components(&self) -> usize;

    /// Values of component `comp` in captured view `view`, one per texel. With `texels`, only
    /// the flagged texels must be right (the others may be 0): a renderer passes the texels of
    /// the patches its camera sees. `model` is the rest of the model (a residual coded relative
    /// to the model's own values needs them).
    fn view(
        &self,
        model: &ModelParts<'_>,
        comp: usize,
        view: usize,
        texels: Option<&[bool]>,
    ) -> Cow<'_, [[f32; 3]]>;
}

impl ResidualViews for [wavetex_geometry::TexelViews] {
    fn components(&self) -> usize {
        self.len()
    }

    fn view(
        &self,
        _model: &ModelParts<'_>,
        comp: usize,
        view: usize,
        _texels: Option<&[bool]>,
    ) -> Cow<'_, [[f32; 3]]> {
        Cow::Borrowed(self[comp].view(view))
    }
}

impl ResidualViews for Vec<wavetex_geometry::TexelViews> {
    fn components(&self) -> usize {
        self.len()
    }

    fn view(
        &self,
        model: &ModelParts<'_>,
        comp: usize,
        view: usize,
        texels: Option<&[bool]>,
    ) -> Cow<'_, [[f32; 3]]> {
        self.as_slice().view(model, comp, view, texels)
    }
}

/// Mean of the three channels.
pub fn luma(c: &[f32; 3]) -> f32 {
    (c[0] + c[1] + c[2]) / 3.0
}

/// Whether two conditions light the object the same way relative to their cameras: the angle
/// between the light and view directions (seen from the object centre) differs by under half
/// a degree. A turntable's new angle keeps it (camera and light turn together); a moved light
/// changes it.
pub fn same_light_geometry(a: &Condition, b: &Condition, center: &Point3<f64>) -> bool {
    let rel = |c: &Condition| {
        let (l, _) = c.light.incident(center);
        let v = (c.camera_center - center).normalize();
        l.angle(&v)
    };
    let same_kind = matches!(
        (&a.light, &b.light),
        (Light::Point { .. }, Light::Point { .. })
            | (Light::Directional { .. }, Light::Directional { .. })
    );
    same_kind && (rel(a) - rel(b)).abs() < 0.5f64.to_radians()
}

/// Per texel: the factor the captured residual is scaled by under the new light, from the new
/// diffuse model `diffuse` and the captured condition's diffuse and specular models.
pub fn transfer_factors(
    diffuse: &[[f32; 3]],
    captured_diffuse: &[[f32; 3]],
    captured_specular: &[[f32; 3]],
) -> Vec<f32> {
    diffuse
        .iter()
        .zip(captured_diffuse)
        .zip(captured_specular)
        .map(|((d, dk), sk)| {
            let (a, b) = (luma(d), luma(dk));
            let spec = luma(sk);
            let ratio = if b > 1e-6 {
                (a / b).clamp(0.0, 4.0)
            } else {
                0.0
            };
            let diffuse_share = b / (b + 4.0 * spec + 1e-6);
            ratio * diffuse_share
        })
        .collect()
}

/// Adds the model's residual for `cond` to `out` (one value per texel); `diffuse` is the
/// diffuse model under `cond`, `shadow` the parameters of the captured conditions' shadow
/// maps when a transfer is needed. With `texels`, only the flagged texels of `out` must be
/// right (the residual of the others may be left out).
pub fn add_residual<R: ResidualViews + ?Sized>(
    model: &ModelView<'_, R>,
    cond: &Condition,
    diffuse: &[[f32; 3]],
    shadow: &ShadowParams,
    texels: Option<&[bool]>,
    out: &mut [[f32; 3]],
) {
    let nt = model.atlas.texel_count;
    let center = model.center();
    let parts = model.parts();
    for (view, w) in residual_weights(model.conditions, cond, &center) {
        let captured = &model.conditions[view];
        let relit = !same_light_geometry(captured, cond, &center);
        let transfer: Option<Vec<f32>> = relit.then(|| {
            let lit_k = lit_mask_where(model.mesh, model.atlas, &captured.light, shadow, texels);
            let (dk, sk) = model_texels(model.atlas, model.params, captured, &lit_k);
            transfer_factors(diffuse, &dk, &sk)
        });
        for comp in 0..model.residual.components() {
            let r = model.residual.view(&parts, comp, view, texels);
            for t in 0..nt.min(out.len()).min(r.len()) {
                let k = w * transfer.as_ref().map_or(1.0, |f| f[t]);
                for c in 0..3 {
                    out[t][c] += k * r[t][c];
                }
            }
        }
    }
}
