//! A decoded Wavelet-Texture model ([`Model`]) and rendering it for any camera and light.
//!
//! [`Model::from_bytes`] reads the container, decodes the mesh, rebuilds the atlas from its
//! layout, decodes the parameter maps, the captured conditions and the residual; with
//! [`Model::from_bytes_with`] the caller sets the [`Limits`] (memory budget, texels, views) that
//! are checked against the header before anything is allocated ([`decode_estimate`]).
//! Rendering is [`wavetex_render`]'s: [`Model::view`] lends the decoded parts to it as a
//! [`ModelView`], and [`Model::texel_values`] / [`Model::render`] delegate to that view (per-texel
//! model shading with cast shadows, the residual blended from the nearest captured conditions,
//! rasterization with sub-pixel coverage).

use std::path::Path;
use std::sync::Arc;

use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use wavetex_codec::container::Container;
use wavetex_codec::mesh::decode_mesh_with;
use wavetex_codec::Limits;
use wavetex_geometry::{Atlas, Camera, Light, Mesh, ShadowMap};
use wavetex_reflectance::{Parameters, SpecularModel};
use wavetex_render::{Condition, ModelView, ResidualViews};

use crate::display::{
    from_display, reference_texels, ResidualDomain, Shadows, REFERENCE_VIEWS_IN_FLIGHT,
};
use crate::ondemand::{CodedResidual, DisplayParams, ON_DEMAND_BYTES_PER_TEXEL};
use crate::residual::{decode_residual, TexelViews};
use crate::sections::{decode_atlas_with, decode_conditions, decode_params, MAX_VIEWS};
use crate::surface::{
    decode_normals_surface, decode_params_surface, decode_surface, surface_weights,
};
use crate::Error;

/// Section tags of a model file.
pub mod tags {
    /// Quantized mesh.
    pub const MESH: [u8; 4] = *b"MESH";
    /// Atlas layout.
    pub const ATLAS: [u8; 4] = *b"ATLS";
    /// Captured conditions.
    pub const COND: [u8; 4] = *b"COND";
    /// Reflectance parameter maps.
    pub const PARAMS: [u8; 4] = *b"PARM";
    /// Residual coefficients.
    pub const RESIDUAL: [u8; 4] = *b"RESD";
    /// Normal map (photometric normals; `wavetex-model/4` only).
    pub const NORMALS: [u8; 4] = *b"NRML";
}

/// Value of the `format` key of the metadata of a model with a normal map (`NRML`) or a lobe
/// other than Torrance–Sparrow (`Meta::normal_map`, `Meta::specular`): older decoders refuse it
/// instead of shading it wrongly.
pub const MODEL_FORMAT: &str = "wavetex-model/4";
/// The format of a model with the mesh normals and the Torrance–Sparrow lobe: unchanged from
/// before, so such files stay readable by older decoders.
pub const MODEL_FORMAT_MESH_NORMALS: &str = "wavetex-model/3";
/// The format of a model whose residual is coded in display units (`Meta::residual_domain`
/// `srgb`, [`crate::display`]); otherwise as [`MODEL_FORMAT`]. Older decoders refuse it instead
/// of adding display-unit values to linear radiance.
pub const MODEL_FORMAT_DISPLAY: &str = "wavetex-model/5";

/// The format of a model whose mesh is refined after decoding (`Meta::mesh_refine` above 0,
/// [`crate::refine`]); otherwise as [`MODEL_FORMAT_DISPLAY`] or [`MODEL_FORMAT`] (any residual
/// domain). Older decoders refuse it instead of shading the coarse mesh.
pub const MODEL_FORMAT_REFINED: &str = "wavetex-model/6";

/// The `format` a model with these properties is written as: the oldest that holds it.
pub fn format_for(
    normal_map: bool,
    lobe: SpecularModel,
    domain: ResidualDomain,
    mesh_refine: u32,
) -> &'static str {
    if mesh_refine > 0 {
        MODEL_FORMAT_REFINED
    } else if domain != ResidualDomain::Linear {
        MODEL_FORMAT_DISPLAY
    } else if normal_map || lobe != SpecularModel::TorranceSparrow {
        MODEL_FORMAT
    } else {
        MODEL_FORMAT_MESH_NORMALS
    }
}

/// Bytes the decoder reserves per triangle of a refined mesh (positions, normals, triangles and
/// the refinement's edge tables, with room).
pub const REFINED_BYTES_PER_TRIANGLE: u64 = 128;

/// Largest shadow-map resolution a file may ask the decoder for (`Meta::shadow_resolution`:
/// a map of `r x r` `f32`, 64 MiB at the limit).
pub const MAX_SHADOW_RESOLUTION: u32 = 4096;

/// Which residual the file codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResidualMode {
    /// Diffuse and specular residuals separately (the paper's choice).
    Separate,
    /// Their sum, the residual of the unfiltered image.
    Unfiltered,
}

/// How the residual and the parameter maps are transformed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// The paper's per-triangle patches: one 3-D DWT block per patch (views x s x s), parameter
    /// maps per patch. Files without a `layout` key use it.
    #[default]
    Patches,
    /// One transform over the whole surface ([`crate::surface`]): a view-axis DWT per texel and a
    /// RAHT over the texel positions, for the residual and the parameter maps.
    Surface,
}

impl std::fmt::Display for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Layout::Patches => "patches",
            Layout::Surface => "surface",
        })
    }
}

/// The `META` section: what the decoder needs besides the binary sections, and a summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// Wavelet of the residual and the parameter maps.
    pub wavelet: String,
    /// Percentage of residual coefficients kept.
    pub keep: f64,
    /// Forced patch size, if any.
    pub patch_size: Option<u32>,
    /// Residual components.
    pub residual: ResidualMode,
    /// Transform layout of the residual and the parameter maps.
    #[serde(default)]
    pub layout: Layout,
    /// The specular lobe of `PARM`'s `K_s`, `sigma` (`wavetex-model/4`; `/3` files are
    /// Torrance–Sparrow).
    #[serde(default)]
    pub specular: SpecularModel,
    /// Whether the file holds a normal map (`NRML`; `wavetex-model/4` and `/5`).
    #[serde(default)]
    pub normal_map: bool,
    /// The units of `RESD` ([`crate::display`]; `wavetex-model/5` only, absent = linear).
    #[serde(default, skip_serializing_if = "ResidualDomain::is_linear")]
    pub residual_domain: ResidualDomain,
    /// Shadow-map resolution of the display domain's reference values (with
    /// `residual_domain: srgb`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shadow_resolution: Option<u32>,
    /// Pedestal of the display domain ([`crate::display::to_display`]; with
    /// `residual_domain: srgb`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub display_pedestal: Option<f32>,
    /// Levels of PN refinement of the decoded mesh before anything uses it ([`crate::refine`];
    /// `wavetex-model/6` only, absent = 0).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub mesh_refine: u32,
    /// Texel count of the atlas.
    pub texels: usize,
    /// Captured views.
    pub views: usize,
    /// Image size of the capture.
    pub width: u32,
    /// Image size of the capture.
    pub height: u32,
    /// Free-form summary of the source capture and the build options.
    pub summary: serde_json::Value,
}

fn is_zero(x: &u32) -> bool {
    *x == 0
}

pub use wavetex_render::{
    lit_mask, model_texels, render_texel_values, render_texel_values_interactive, CapturedShading,
    RenderOptions, Rendered,
};

/// A decoded model.
#[derive(Debug, Clone)]
pub struct Model {
    /// Metadata.
    pub meta: Meta,
    /// The (quantized) mesh.
    pub mesh: Mesh,
    /// The atlas.
    pub atlas: Atlas,
    /// Decoded reflectance parameters.
    pub params: Parameters,
    /// The captured conditions, in view order.
    pub conditions: Vec<Condition>,
    /// Decoded residual components (one for [`ResidualMode::Unfiltered`], diffuse and specular
    /// for [`ResidualMode::Separate`]); empty when the model was opened with
    /// [`ResidualDecode::OnDemand`] and its residual is reconstructed per view instead
    /// ([`Model::coded_residual`]).
    pub residual: Vec<TexelViews>,
    /// The residual as its coefficients, reconstructed per view ([`ResidualDecode::OnDemand`]).
    coded: Option<Arc<CodedResidual>>,
    /// Bytes per section, in file order (tag, bytes).
    pub sections: Vec<(String, usize)>,
    /// File size in bytes.
    pub file_bytes: usize,
}

/// Peak bytes a decode holds per atlas texel, besides the residual: the atlas (triangle,
/// barycentrics, position and normal: 76), the surface weights (4), the parameters (29; 53 with
/// a normal map) and the
/// parameter decoders' transient state (RAHT tree, coefficients, values), with headroom. Measured
/// by `tests/limits.rs` with a counting allocator, which also checks that the estimate holds.
pub const DECODE_BYTES_PER_TEXEL: u64 = 512;
/// Peak bytes a decode holds per texel, view and residual component: the decoded residual (3
/// `f32`) and up to three transient copies in the decoders (quantised values, coefficients,
/// transformed rows).
pub const DECODE_BYTES_PER_TEXEL_VIEW: u64 = 64;
/// Fixed overhead of a decode (coder contexts, plans, tables).
pub const DECODE_BYTES_FIXED: u64 = 4 << 20;

/// Estimated peak bytes of decoding a model of `texels` atlas texels, `views` captured views and
/// `components` residual components, besides the mesh
/// ([`wavetex_codec::mesh::decode_estimate`]) and the file itself. [`Model::from_bytes_with`]
/// refuses a file whose estimate is above [`Limits::max_alloc`] before it allocates anything
/// that depends on these counts.
pub fn decode_estimate(texels: u64, views: u64, components: u64) -> u64 {
    let per_texel = views
        .saturating_mul(components)
        .saturating_mul(DECODE_BYTES_PER_TEXEL_VIEW)
        .saturating_add(DECODE_BYTES_PER_TEXEL);
    texels
        .saturating_mul(per_texel)
        .saturating_add(DECODE_BYTES_FIXED)
}

/// How much of the residual a decode reconstructs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ResidualDecode {
    /// Every view of every texel ([`Model::residual`]): what evaluation, the codecs' comparisons
    /// and tools that read the residual itself need.
    #[default]
    Whole,
    /// The coefficients alone; each view is reconstructed when a rendering asks for it, for the
    /// texels of the patches it sees ([`crate::ondemand`]). Memory in proportion to the file
    /// instead of texels x views; renders are the same bit for bit. Models of the patch layout,
    /// and models of more than [`crate::ondemand::MAX_ON_DEMAND_VIEWS`] views, are decoded
    /// whole.
    OnDemand,
    /// For rendering `frames` views: whole when they would reconstruct most captured views
    /// anyway (each frame blends up to two: `2 x frames >= views`) and the whole decode fits the
    /// budget, which is faster then (a view reconstructed alone repeats work that neighbouring
    /// views share); otherwise on demand. 0 frames (no residual drawn) is on demand.
    ForRendering {
        /// Views to be rendered.
        frames: usize,
    },
}

/// Options of [`Model::open_params`] and [`Model::from_bytes_params`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecodeParams {
    /// Memory budget and count limits, checked before allocating.
    pub limits: Limits,
    /// How much of the residual to reconstruct.
    pub residual: ResidualDecode,
}

impl DecodeParams {
    /// Residual views on demand, within `limits`.
    pub fn on_demand(limits: Limits) -> Self {
        DecodeParams {
            limits,
            residual: ResidualDecode::OnDemand,
        }
    }

    /// A decode for rendering `frames` views within `limits` ([`ResidualDecode::ForRendering`]).
    pub fn for_rendering(limits: Limits, frames: usize) -> Self {
        DecodeParams {
            limits,
            residual: ResidualDecode::ForRendering { frames },
        }
    }
}

impl Model {
    /// Reads a model file with the default [`Limits`].
    pub fn open(path: &Path) -> Result<Model, Error> {
        Self::open_with(path, &Limits::default())
    }

    /// Reads a model file, refusing one larger than half of `limits.max_alloc` before reading it
    /// (the bytes are held twice), then decodes it with [`Model::from_bytes_with`].
    pub fn open_with(path: &Path, limits: &Limits) -> Result<Model, Error> {
        Self::open_params(
            path,
            &DecodeParams {
                limits: *limits,
                ..DecodeParams::default()
            },
        )
    }

    /// [`Model::open_with`] with the [`DecodeParams`] of [`Model::from_bytes_params`].
    pub fn open_params(path: &Path, params: &DecodeParams) -> Result<Model, Error> {
        let limits = &params.limits;
        let len = std::fs::metadata(path)
            .map_err(|e| Error::io(path, e))?
            .len();
        // The file is held twice (as read, and as the container's sections).
        limits
            .check(
                format!("{}: a file of {len} bytes", path.display()),
                len.saturating_mul(2),
            )
            .map_err(Error::Codec)?;
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_bytes_params(&bytes, params)
    }

    /// Decodes a model from the bytes of a `.wtex` file with the default [`Limits`]
    /// ([`Model::from_bytes_with`]).
    pub fn from_bytes(bytes: &[u8]) -> Result<Model, Error> {
        Self::from_bytes_with(bytes, &Limits::default())
    }

    /// Decodes a model from the bytes of a `.wtex` file. Every size the file declares is first
    /// bounded by what its byte length can justify (in each section decoder) and then by
    /// `limits`: the metadata's texel, view and component counts give the decode's peak memory
    /// ([`decode_estimate`]), refused above [`Limits::max_alloc`] before the mesh is decoded; the
    /// mesh's own estimate comes out of the same budget. A refusal is an [`Error::Section`]
    /// naming the section and holding a [`CodecError::MemoryLimit`] or [`CodecError::Limits`]
    /// that states the limit.
    ///
    /// [`CodecError::MemoryLimit`]: wavetex_codec::CodecError::MemoryLimit
    /// [`CodecError::Limits`]: wavetex_codec::CodecError::Limits
    pub fn from_bytes_with(bytes: &[u8], limits: &Limits) -> Result<Model, Error> {
        Self::from_bytes_params(
            bytes,
            &DecodeParams {
                limits: *limits,
                ..DecodeParams::default()
            },
        )
    }

    /// [`Model::from_bytes_with`], with the residual decoded whole or on demand
    /// ([`ResidualDecode`]). On demand, the budget covers the coefficients (by the section's
    /// length) and one view's reconstruction instead of every texel-view.
    pub fn from_bytes_params(bytes: &[u8], params: &DecodeParams) -> Result<Model, Error> {
        let mut budget = params.limits;
        let c = Container::from_bytes(bytes)?;
        let meta: Meta = serde_json::from_value(c.meta()?).map_err(|e| {
            Error::Codec(wavetex_codec::CodecError::Corrupt {
                what: format!("META section: {e}"),
            })
        })?;
        let refined_format = meta.format == MODEL_FORMAT_REFINED;
        if refined_format != (meta.mesh_refine > 0)
            || meta.mesh_refine > wavetex_geometry::MAX_REFINE_LEVELS
        {
            return Err(section_error(
                "META",
                Error::corrupt(format!(
                    "format {:?} with mesh_refine {}: a refined mesh is {MODEL_FORMAT_REFINED:?}'s, \
                     and only its, with 1 to {} levels",
                    meta.format,
                    meta.mesh_refine,
                    wavetex_geometry::MAX_REFINE_LEVELS
                )),
            ));
        }
        if !refined_format
            && (meta.format == MODEL_FORMAT_DISPLAY)
                != (meta.residual_domain != ResidualDomain::Linear)
        {
            return Err(section_error(
                "META",
                Error::corrupt(format!(
                    "format {:?} with residual_domain {}: the display domain is \
                     {MODEL_FORMAT_DISPLAY:?}'s, and only its",
                    meta.format, meta.residual_domain
                )),
            ));
        }
        let has_normals = match meta.format.as_str() {
            MODEL_FORMAT | MODEL_FORMAT_DISPLAY | MODEL_FORMAT_REFINED => meta.normal_map,
            MODEL_FORMAT_MESH_NORMALS => {
                if meta.normal_map || meta.specular != SpecularModel::TorranceSparrow {
                    return Err(section_error(
                        "META",
                        Error::corrupt(format!(
                            "a {MODEL_FORMAT_MESH_NORMALS:?} file has neither a normal map nor \
                             another lobe than Torrance-Sparrow"
                        )),
                    ));
                }
                false
            }
            _ => {
                return Err(Error::Codec(wavetex_codec::CodecError::Corrupt {
                    what: format!(
                        "META section: format {:?}, expected {MODEL_FORMAT_REFINED:?}, \
                         {MODEL_FORMAT_DISPLAY:?}, {MODEL_FORMAT:?} or \
                         {MODEL_FORMAT_MESH_NORMALS:?}",
                        meta.format
                    ),
                }))
            }
        };
        if has_normals && meta.layout != Layout::Surface {
            return Err(section_error(
                "META",
                Error::corrupt("a normal map needs the surface layout"),
            ));
        }
        wavetex_wavelet::Wavelet::from_name(&meta.wavelet)
            .map_err(|e| section_error("META", Error::from(e)))?;
        let components: u64 = match meta.residual {
            ResidualMode::Separate => 2,
            ResidualMode::Unfiltered => 1,
        };
        let on_demand = meta.layout == Layout::Surface
            && CodedResidual::supports_views(meta.views)
            && match params.residual {
                ResidualDecode::Whole => false,
                ResidualDecode::OnDemand => true,
                ResidualDecode::ForRendering { frames } => {
                    frames.saturating_mul(2) < meta.views
                        || meta_decode_estimate(&meta, components) > budget.max_alloc
                }
            };
        reserve_for_meta(&meta, components, on_demand, &mut budget)
            .map_err(|e| section_error("META", Error::Codec(e)))?;
        let m = decode_mesh_with(c.require(&tags::MESH)?, &mut budget)
            .map_err(|e| section_error("MESH", e.into()))?;
        let mesh = mesh_from_decoded(&m).map_err(|e| section_error("MESH", e))?;
        drop(m);
        let mesh = if meta.mesh_refine > 0 {
            budget
                .reserve(
                    "refined mesh",
                    (mesh.triangles.len() as u64)
                        .saturating_mul(REFINED_BYTES_PER_TRIANGLE)
                        .saturating_mul(1u64 << (2 * meta.mesh_refine)),
                )
                .map_err(|e| section_error("MESH", Error::Codec(e)))?;
            crate::refine::refined_mesh(&mesh, meta.mesh_refine)
                .map_err(|e| section_error("MESH", e))?
        } else {
            mesh
        };
        let atlas = decode_atlas_with(&mesh, c.require(&tags::ATLAS)?, meta.texels, &budget)
            .map_err(|e| section_error("ATLS", e))?;
        let conditions =
            decode_conditions(c.require(&tags::COND)?).map_err(|e| section_error("COND", e))?;
        if conditions.len() != meta.views {
            return Err(section_error(
                "COND",
                Error::corrupt(format!(
                    "{} views, the metadata says {}",
                    conditions.len(),
                    meta.views
                )),
            ));
        }
        let resd = c.require(&tags::RESIDUAL)?;
        // The residual's component count (byte 5 of both layouts' headers) decides its memory:
        // it must be the one reserved for.
        if let Some(&n) = resd.get(5) {
            if u64::from(n) != components {
                return Err(section_error(
                    "RESD",
                    Error::corrupt(format!(
                        "{n} components, the metadata says {:?}",
                        meta.residual
                    )),
                ));
            }
        }
        let weights = (meta.layout == Layout::Surface).then(|| {
            let centers: Vec<Point3<f64>> = conditions.iter().map(|c| c.camera_center).collect();
            surface_weights(&atlas, &centers)
        });
        let mut params = match &weights {
            None => decode_params(&atlas, c.require(&tags::PARAMS)?, &meta.wavelet),
            Some(w) => decode_params_surface(&atlas, c.require(&tags::PARAMS)?, w),
        }
        .map_err(|e| section_error("PARM", e))?;
        params.lobe = meta.specular;
        if let (true, Some(w)) = (has_normals, &weights) {
            params.normals = decode_normals_surface(&atlas, c.require(&tags::NORMALS)?, w)
                .map_err(|e| section_error("NRML", e))?;
        }
        let display = if meta.residual_domain == ResidualDomain::Srgb {
            let shadow_resolution = meta
                .shadow_resolution
                .filter(|r| (1..=MAX_SHADOW_RESOLUTION).contains(r))
                .ok_or_else(|| {
                    section_error(
                        "META",
                        Error::corrupt(format!(
                            "residual_domain srgb needs a shadow_resolution of 1 to \
                             {MAX_SHADOW_RESOLUTION}, the file gives {:?}",
                            meta.shadow_resolution
                        )),
                    )
                })?;
            if meta.residual != ResidualMode::Unfiltered {
                return Err(section_error(
                    "META",
                    Error::corrupt("residual_domain srgb codes the unfiltered residual only"),
                ));
            }
            let pedestal = meta
                .display_pedestal
                .filter(|p| (0.0..=1.0).contains(p))
                .ok_or_else(|| {
                    section_error(
                        "META",
                        Error::corrupt(format!(
                            "residual_domain srgb needs a display_pedestal in [0, 1], the file \
                             gives {:?}",
                            meta.display_pedestal
                        )),
                    )
                })?;
            Some(DisplayParams {
                shadow_resolution,
                pedestal,
            })
        } else {
            None
        };
        let (residual, coded) = match (&weights, on_demand) {
            (Some(w), true) => {
                let coded = CodedResidual::decode(
                    &atlas,
                    resd,
                    w,
                    &meta.wavelet,
                    conditions.len(),
                    display,
                    &mut budget,
                )
                .map_err(|e| section_error("RESD", e))?;
                (Vec::new(), Some(Arc::new(coded)))
            }
            _ => {
                let mut residual = match &weights {
                    None => decode_residual(&atlas, resd, &meta.wavelet, conditions.len()),
                    Some(w) => decode_surface(&atlas, resd, w, &meta.wavelet, conditions.len()),
                }
                .map_err(|e| section_error("RESD", e))?;
                if residual.len() as u64 != components {
                    return Err(section_error(
                        "RESD",
                        Error::corrupt(format!(
                            "{} components, the metadata says {:?}",
                            residual.len(),
                            meta.residual
                        )),
                    ));
                }
                if let Some(d) = display {
                    let reference = reference_texels(
                        &mesh,
                        &atlas,
                        &params,
                        &conditions,
                        Shadows::Compute(d.shadow_resolution),
                    );
                    for r in &mut residual {
                        from_display(r, &reference, d.pedestal);
                    }
                }
                (residual, None)
            }
        };
        let sections = c
            .sections
            .iter()
            .map(|s| (wavetex_codec::container::tag_str(&s.tag), s.data.len()))
            .collect();
        Ok(Model {
            meta,
            mesh,
            atlas,
            params,
            conditions,
            residual,
            coded,
            sections,
            file_bytes: bytes.len(),
        })
    }

    /// The residual held as coefficients and reconstructed per view, when the model was opened
    /// with [`ResidualDecode::OnDemand`] (and its layout allows it).
    pub fn coded_residual(&self) -> Option<&CodedResidual> {
        self.coded.as_deref()
    }

    /// The decoded parts as the renderer reads them; the residual is the decoded views or the
    /// on-demand reconstruction, whichever the model holds.
    pub fn view(&self) -> ModelView<'_, dyn ResidualViews + Sync + '_> {
        let residual: &(dyn ResidualViews + Sync) = match &self.coded {
            Some(c) => c.as_ref(),
            None => &self.residual,
        };
        ModelView {
            mesh: &self.mesh,
            atlas: &self.atlas,
            params: &self.params,
            conditions: &self.conditions,
            residual,
            captured: None,
        }
    }

    /// [`Model::view`] keeping the captured conditions' shading in `cache` for relighting
    /// ([`CapturedShading`]: for a caller that renders the model, unchanged, many times).
    pub fn view_cached<'a>(
        &'a self,
        cache: &'a CapturedShading,
    ) -> ModelView<'a, dyn ResidualViews + Sync + 'a> {
        ModelView {
            captured: Some(cache),
            ..self.view()
        }
    }

    /// Centre of the object (directions for residual interpolation are measured from here).
    pub fn center(&self) -> Point3<f64> {
        self.view().center()
    }

    /// Per texel: in cast shadow or not under `light`.
    pub fn lit_mask(&self, light: &Light, resolution: u32) -> Vec<bool> {
        self.view().lit_mask(light, resolution)
    }

    /// Texel radiance (diffuse + specular model, plus the blended residual when asked) for a
    /// condition ([`ModelView::texel_values`]).
    pub fn texel_values(&self, cond: &Condition, opts: &RenderOptions) -> Vec<[f32; 3]> {
        self.view().texel_values(cond, opts)
    }

    /// Renders the model for `camera` under `light` ([`ModelView::render`]).
    pub fn render(
        &self,
        camera: &Camera,
        light: &Light,
        turntable_deg: Option<f64>,
        opts: &RenderOptions,
    ) -> Rendered {
        self.view().render(camera, light, turntable_deg, opts)
    }

    /// Renders the model for interactive display ([`ModelView::render_interactive`]: the
    /// coverage of [`Model::render`], each pixel inside one triangle shaded once).
    pub fn render_interactive(
        &self,
        camera: &Camera,
        light: &Light,
        turntable_deg: Option<f64>,
        opts: &RenderOptions,
    ) -> Rendered {
        self.view()
            .render_interactive(camera, light, turntable_deg, opts)
    }
}

/// Checks the metadata's counts against `budget` and reserves the decode's estimated memory.
fn reserve_for_meta(
    meta: &Meta,
    components: u64,
    on_demand: bool,
    budget: &mut Limits,
) -> Result<(), wavetex_codec::CodecError> {
    let (texels, views) = (meta.texels as u64, meta.views as u64);
    Limits::check_count("texels", texels, budget.max_texels, "max_texels")?;
    Limits::check_count("views", views, budget.max_views, "max_views")?;
    Limits::check_count("views", views, MAX_VIEWS as u64, "the format's MAX_VIEWS")?;
    let estimate = if on_demand {
        on_demand_decode_estimate(meta)
    } else {
        meta_decode_estimate(meta, components)
    };
    budget.reserve(
        format!("a model of {texels} texels, {views} views and {components} residual components"),
        estimate,
    )
}

/// The decode's estimated peak for the counts of `meta` with the residual reconstructed on
/// demand ([`ResidualDecode::OnDemand`]), besides what the residual section's length decides
/// (reserved when it is read): per texel the decoded parts and [`ON_DEMAND_BYTES_PER_TEXEL`],
/// and the shadow map of the display domain's reference (one view at a time).
pub fn on_demand_decode_estimate(meta: &Meta) -> u64 {
    decode_estimate(meta.texels as u64, 0, 0)
        .saturating_add((meta.texels as u64).saturating_mul(ON_DEMAND_BYTES_PER_TEXEL))
        .saturating_add(reference_shadow_map_bytes(meta))
}

/// [`decode_estimate`] for the counts of `meta`, plus, for a residual in display units
/// ([`crate::display`]), the shadow maps its reference values are computed with
/// ([`REFERENCE_VIEWS_IN_FLIGHT`] at a time); the reference values themselves fit in the
/// residual decoder's transient share.
pub fn meta_decode_estimate(meta: &Meta, components: u64) -> u64 {
    decode_estimate(meta.texels as u64, meta.views as u64, components).saturating_add(
        (REFERENCE_VIEWS_IN_FLIGHT as u64).saturating_mul(reference_shadow_map_bytes(meta)),
    )
}

/// [`meta_decode_estimate`] of the whole decode ([`ResidualDecode::Whole`]) with the residual
/// components `meta` declares.
pub fn whole_decode_estimate(meta: &Meta) -> u64 {
    let components = match meta.residual {
        ResidualMode::Separate => 2,
        ResidualMode::Unfiltered => 1,
    };
    meta_decode_estimate(meta, components)
}

/// Bytes of one view's shadow tests of the display domain's reference values (0 for a linear
/// residual): [`ShadowMap::lit_points_bytes`] for every texel, with at most two triangles per
/// texel (a patch holds one or two triangles and at least one texel).
fn reference_shadow_map_bytes(meta: &Meta) -> u64 {
    if meta.residual_domain == ResidualDomain::Linear {
        return 0;
    }
    let r = meta
        .shadow_resolution
        .unwrap_or(0)
        .min(MAX_SHADOW_RESOLUTION);
    ShadowMap::lit_points_bytes(r, meta.texels, meta.texels.saturating_mul(2))
}

/// Names the section whose decoder failed, so a user learns which part of the file is damaged.
fn section_error(tag: &str, e: Error) -> Error {
    Error::Section {
        tag: tag.to_string(),
        source: Box::new(e),
    }
}

/// Rebuilds a geometry mesh from a decoded mesh stream.
pub fn mesh_from_decoded(m: &wavetex_codec::mesh::DecodedMesh) -> Result<Mesh, Error> {
    let pos = m
        .positions
        .iter()
        .map(|p| Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
        .collect();
    Ok(Mesh::from_triangles(pos, m.triangles.clone())?)
}
