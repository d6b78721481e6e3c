//! The residual of a model for any condition: blended from the nearest captured conditions
//! ([`crate::residual_weights`]) and, where the light moved relative to the camera, transferred
//! by the change of diffuse shading ([`transfer_factors`]).
//!
//! Under the captured light the residual applies as is. Under another light only its
//! diffuse-like part transfers: scaled by the ratio of the new to the captured diffuse shading
//! (clamped to `[0, 4]`), and faded out where the captured view's model had a highlight (there
//! the residual mostly corrects the specular lobe, which moved with the light).

use std::borrow::Cow;
use std::sync::OnceLock;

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
        .map(|((d, dk), sk)| transfer_factor(d, [luma(dk), luma(sk)]))
        .collect()
}

/// [`transfer_factors`] of one texel, from the lumas of the captured diffuse and specular
/// models.
fn transfer_factor(diffuse: &[f32; 3], captured: [f32; 2]) -> f32 {
    let (a, [b, spec]) = (luma(diffuse), captured);
    let ratio = if b > 1e-6 {
        (a / b).clamp(0.0, 4.0)
    } else {
        0.0
    };
    let diffuse_share = b / (b + 4.0 * spec + 1e-6);
    ratio * diffuse_share
}

/// What relighting reads of the captured conditions, kept per view once computed: per texel
/// the lumas of the captured diffuse and specular models (with the captured light's cast
/// shadows). A viewer dragging under a moved light asks for the same two neighbours' values
/// frame after frame; with this cache they cost their shadow tests and shading once
/// (docs/RESULTS.md, "Viewer frames: shadow tests at the texels alone"). The values are those
/// [`add_residual`] computes without it, bit for bit.
///
/// It belongs to one model (the renderer's [`ModelView::captured`]) whose parts stay as they
/// are, and to the shadow parameters it first saw: asked with others, or for a model whose
/// values would pass [`CapturedShading::MAX_BYTES`], it answers nothing and the renderer
/// computes as without it.
#[derive(Debug, Default)]
pub struct CapturedShading {
    views: OnceLock<(ShadowParams, Vec<CapturedLumas>)>,
}

/// One captured view's `[diffuse, specular]` lumas per texel, once computed.
type CapturedLumas = OnceLock<Vec<[f32; 2]>>;

impl CapturedShading {
    /// Most bytes the cache holds (8 per texel and captured view).
    pub const MAX_BYTES: usize = 64 << 20;

    /// An empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// The captured lumas of `view`, computed now if not yet.
    fn get<R: ResidualViews + ?Sized>(
        &self,
        model: &ModelView<'_, R>,
        view: usize,
        shadow: &ShadowParams,
    ) -> Option<&[[f32; 2]]> {
        let (nt, nv) = (model.atlas.texel_count, model.conditions.len());
        if nt.saturating_mul(nv).saturating_mul(8) > Self::MAX_BYTES {
            return None;
        }
        let (params, views) = self
            .views
            .get_or_init(|| (shadow.clone(), (0..nv).map(|_| OnceLock::new()).collect()));
        if params != shadow || views.len() != nv {
            return None;
        }
        let slot = views.get(view)?;
        Some(slot.get_or_init(|| {
            let captured = &model.conditions[view];
            let lit = lit_mask_where(model.mesh, model.atlas, &captured.light, shadow, None);
            let (dk, sk) = model_texels(model.atlas, model.params, captured, &lit);
            dk.iter()
                .zip(&sk)
                .map(|(d, s)| [luma(d), luma(s)])
                .collect()
        }))
    }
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
            if let Some(c) = model.captured.and_then(|c| c.get(model, view, shadow)) {
                return diffuse
                    .iter()
                    .zip(c)
                    .map(|(d, &c)| transfer_factor(d, c))
                    .collect();
            }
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
