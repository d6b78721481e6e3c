//! `wavetex build`, `wavetex render` and `wavetex inspect`.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};
use wavetex::model::{DecodeParams, Model};
use wavetex::sequence::{PlannedView, SequenceParams};
use wavetex::{BuildParams, RenderOptions, ResidualMode};
use wavetex_capture::spec::load_views_with;
use wavetex_capture::Capture;

use crate::progress::Bars;

/// Which residual to code.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ResidualArg {
    /// Diffuse and specular residuals separately (the paper).
    Separate,
    /// Their sum, the unfiltered image's residual.
    Unfiltered,
}

impl From<ResidualArg> for ResidualMode {
    fn from(a: ResidualArg) -> Self {
        match a {
            ResidualArg::Separate => ResidualMode::Separate,
            ResidualArg::Unfiltered => ResidualMode::Unfiltered,
        }
    }
}

/// The units the residual is coded in.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum DomainArg {
    /// sRGB-encoded differences against the model's own value: the quantizer is uniform in the
    /// units images are scored and seen in (`wavetex-model/5`).
    Srgb,
    /// Linear radiance, as the photographs are unwrapped (the files of earlier versions).
    Linear,
}

/// How the residual is coded (`build` and `eval`).
#[derive(Debug, Args)]
pub struct DomainArgs {
    /// Units the residual is coded in.
    #[arg(long, value_enum, default_value = "srgb")]
    pub residual_domain: DomainArg,
    /// With --residual-domain srgb: a linear pedestal under the model's value (0 to 1); it
    /// caps how much more a dark texel-view weighs than a bright one.
    #[arg(long, default_value_t = wavetex::BuildParams::default().display_pedestal)]
    pub display_pedestal: f32,
    /// Rate-distortion trade of the residual's quantization (layout surface), in squared
    /// quantizer steps per bit: every coefficient is rounded to the step that --keep sets, and
    /// each is lowered by one where the bits it saves are worth more; 0 keeps exactly the --keep%
    /// largest coefficients (the paper's selection).
    #[arg(long, default_value_t = wavetex::BuildParams::default().rdo_lambda)]
    pub rdo_lambda: f64,
    /// Quantizer steps of the specular maps (K_s, sigma): `auto` makes them no finer than the
    /// fit's standard error of K_s allows (coarser on noisy photographs, the steps tied to
    /// --keep otherwise), or a factor (1/16 to 64) times the steps tied to --keep.
    #[arg(long, value_name = "auto|FACTOR", default_value = "auto", value_parser = parse_specular_step)]
    pub specular_step: wavetex::specstep::SpecularStep,
}

/// `--specular-step`: `auto` or a factor in [1/16, 64].
fn parse_specular_step(s: &str) -> Result<wavetex::specstep::SpecularStep, String> {
    if s == "auto" {
        return Ok(wavetex::specstep::SpecularStep::Auto);
    }
    match s.parse::<f32>() {
        Ok(f) if f.is_finite() && (1.0 / 16.0..=64.0).contains(&f) => {
            Ok(wavetex::specstep::SpecularStep::Factor(f))
        }
        _ => Err(format!("`auto` or a factor in [1/16, 64], got `{s}`")),
    }
}

impl DomainArgs {
    /// Sets the residual domain of `p`.
    pub fn apply(&self, p: &mut BuildParams) -> anyhow::Result<()> {
        if !(0.0..=1.0).contains(&self.display_pedestal) {
            anyhow::bail!(
                "--display-pedestal: must be in [0, 1], got {}",
                self.display_pedestal
            );
        }
        p.residual_domain = match self.residual_domain {
            DomainArg::Srgb => wavetex::ResidualDomain::Srgb,
            DomainArg::Linear => wavetex::ResidualDomain::Linear,
        };
        p.display_pedestal = self.display_pedestal;
        if !(self.rdo_lambda.is_finite() && (0.0..=100.0).contains(&self.rdo_lambda)) {
            anyhow::bail!("--rdo-lambda: must be in [0, 100], got {}", self.rdo_lambda);
        }
        p.rdo_lambda = self.rdo_lambda;
        p.specular_step = self.specular_step;
        Ok(())
    }
}

/// How the residual and the parameter maps are transformed.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LayoutArg {
    /// One transform over the whole surface (view-axis DWT x RAHT over texel positions).
    Surface,
    /// The paper's per-triangle patches: one 3-D DWT block per patch.
    Patches,
}

impl From<LayoutArg> for wavetex::Layout {
    fn from(a: LayoutArg) -> Self {
        match a {
            LayoutArg::Surface => wavetex::Layout::Surface,
            LayoutArg::Patches => wavetex::Layout::Patches,
        }
    }
}

/// Where the shading normals come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum NormalsArg {
    /// The photometric estimate when it claims shape the mesh lacks (median deviation of 1.25
    /// degrees or more) and predicts held-out views better than the mesh normals (by 10%), or
    /// predicts them much better (by 20%) whatever its deviation; else the mesh's normals.
    Auto,
    /// The mesh's interpolated normals (the paper's model).
    Mesh,
    /// Estimated per texel from the diffuse photographs (photometric stereo with the known
    /// lights) and stored in the file as a normal map.
    Photometric,
}

/// Whether the capture mesh is refined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MeshRefineArg {
    /// Refined where the views' object masks say the refined outline is the object's (a
    /// decimated mesh of a smooth object); without masks, not refined.
    Auto,
    /// The mesh as it is.
    None,
    /// Every triangle split in four, the new vertices on curves through the mesh's normals
    /// (PN triangles), so flat faces follow the curved surface they cut.
    Pn,
}

/// Which directions of the normal the photometric estimate refines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum NormalRefineArg {
    /// Those in which the texel's lights vary (`NormalParams::constrained`).
    Varied,
    /// All, with weak regularization (`NormalParams::default`).
    All,
}

/// Which specular lobe to fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SpecularArg {
    /// The paper's simplified Torrance-Sparrow lobe.
    Ts,
    /// GGX with Smith shadowing and Schlick's Fresnel (the lobe of most renderers).
    Ggx,
}

/// Where the specular lobe's `K_s`, `sigma` come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SpecularMapArg {
    /// A few materials shared by the texels, as many as cross-validation across the views
    /// supports.
    Materials,
    /// The materials' lobe widths, each texel's own K_s on its material's lobe (more bytes;
    /// where a texel's normal is wrong its K_s makes up for part of it).
    TexelKs,
    /// Every texel's own fit (the paper's).
    Texel,
}

/// How diffuse and specular reflection are separated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SeparationArg {
    /// The filtered photographs (crossed circular polarizers) are the diffuse (the paper's).
    Circular,
    /// Crossed linear polarizers (Shibata's; two-image form with parallel photographs),
    /// corrected for the diffuse's Fresnel polarization (--diffuse-ior).
    Linear,
    /// Dichromatic model from the unfiltered photographs and the light's colour (Sato).
    Color,
    /// From the unfiltered photographs' least bright views per texel (Nishino).
    Multiview,
}

/// The shading options (separation, normals, specular lobe) shared by `build`, `eval` and `fit`.
#[derive(Debug, Args)]
pub struct ShadingArgs {
    /// Diffuse/specular separation: the polarizers' (default: the capture's `separation` kind),
    /// or from the unfiltered photographs alone.
    #[arg(long, value_enum)]
    pub separation: Option<SeparationArg>,
    /// With --separation linear: refractive index of the surface for the correction of the
    /// diffuse reflection's Fresnel polarization; 0 for Shibata's plain split.
    #[arg(long, default_value_t = wavetex::polarization::DEFAULT_IOR)]
    pub diffuse_ior: f64,
    /// Specular lobe fitted and stored in the file.
    #[arg(long, value_enum, default_value = "ts")]
    pub specular: SpecularArg,
    /// The specular maps: a few materials shared by the texels (each lobe fitted to all of a
    /// material's observations, their number chosen by cross-validation between the two halves
    /// of the views), or every texel's own fit from the one to three views that saw its
    /// highlight.
    #[arg(long, value_enum, default_value = "materials")]
    pub specular_map: SpecularMapArg,
    /// Shading normals: the mesh's, estimated per texel from the photographs (for a mesh
    /// coarser than the object: scans, decimated or photogrammetry meshes), or the estimate
    /// where a check says the mesh is coarser than the object (auto).
    #[arg(long, value_enum, default_value = "auto")]
    pub normals: NormalsArg,
    /// Which directions the photometric estimate refines: only those in which a texel's lights
    /// vary (on a turntable, the normal keeps the mesh's tilt along the axis, where a coat or
    /// light between parts would bias it), or all (a Lambertian surface lit from several
    /// elevations).
    #[arg(long, value_enum, default_value = "varied")]
    pub normal_refine: NormalRefineArg,
    /// Quantizer step of the normal map, in slope units (0.02 is about 1.1 degrees); by default
    /// 0.08 at keep 2, scaled with the keep as the parameter maps' steps are, at most 0.16.
    #[arg(long)]
    pub normal_step: Option<f32>,
    /// Bake the shading normals from this finer mesh of the object (OBJ or PLY, in the
    /// capture's frame) into the file's normal map; the capture's mesh stays the file's mesh.
    #[arg(long, value_name = "MESH", conflicts_with = "normals")]
    pub normals_from: Option<PathBuf>,
    /// With `--normals photometric` or `auto`: refractive index of a clear coat over the
    /// diffuse layer (plastics, paints, glazes: about 1.5), whose Fresnel fall-off would
    /// otherwise tilt the estimated normals; 0 for a bare surface.
    #[arg(long, default_value_t = 0.0)]
    pub coat_ior: f64,
    /// Keep the photometric normals as estimated from the diffuse photographs, instead of
    /// refining them from the highlights on the shared specular lobes and refitting (the
    /// default where the build takes photometric normals: better relit views and smaller
    /// files on a mesh coarser than the object).
    #[arg(long)]
    pub no_highlight_normals: bool,
    /// Rounds of back-projection of the diffuse observations toward the fitted model, each
    /// followed by a refit: texture detail that every view agrees on is restored in K_d, noise
    /// and what differs from view to view is not (default 2 in the surface layout, 0 with
    /// `--layout patches`, the paper's fit; 0 keeps the observations as unwrapped). Only
    /// with the circular polarizers' separation.
    #[arg(long, value_name = "ROUNDS", value_parser = clap::value_parser!(u32).range(0..=8))]
    pub back_projection: Option<u32>,
    /// Refine the capture mesh after decoding (the file keeps the coarse mesh and the number
    /// of levels).
    #[arg(long, value_enum, default_value = "auto")]
    pub mesh_refine: MeshRefineArg,
}

impl ShadingArgs {
    /// Sets the normal options of `p`.
    pub fn apply(&self, p: &mut BuildParams) -> anyhow::Result<()> {
        if let Some(step) = self.normal_step {
            if !(step.is_finite() && step > 0.0 && step <= 1.0) {
                anyhow::bail!("--normal-step: must be in (0, 1], got {step}");
            }
        }
        p.normals = match (&self.normals_from, self.normals) {
            (Some(path), _) => wavetex::NormalSource::Baked(path.clone()),
            (None, NormalsArg::Auto) => wavetex::NormalSource::Auto,
            (None, NormalsArg::Mesh) => wavetex::NormalSource::Mesh,
            (None, NormalsArg::Photometric) => wavetex::NormalSource::Photometric,
        };
        p.normal_step = self.normal_step;
        p.mesh_refine = match self.mesh_refine {
            MeshRefineArg::Auto => wavetex::MeshRefine::Auto,
            MeshRefineArg::None => wavetex::MeshRefine::None,
            MeshRefineArg::Pn => wavetex::MeshRefine::Pn,
        };
        p.separation = self.separation.map(|s| match s {
            SeparationArg::Circular => wavetex::Separation::Circular,
            SeparationArg::Linear => wavetex::Separation::Linear,
            SeparationArg::Color => wavetex::Separation::Color,
            SeparationArg::Multiview => wavetex::Separation::Multiview,
        });
        if !(self.diffuse_ior == 0.0 || (self.diffuse_ior > 1.0 && self.diffuse_ior <= 4.0)) {
            anyhow::bail!(
                "--diffuse-ior: 0 (no correction) or a refractive index in (1, 4], got {}",
                self.diffuse_ior
            );
        }
        p.separation_params.linear_ior = self.diffuse_ior;
        if !(self.coat_ior == 0.0 || (1.0..=4.0).contains(&self.coat_ior)) {
            anyhow::bail!(
                "--coat-ior: 0 (no coat) or a refractive index in [1, 4], got {}",
                self.coat_ior
            );
        }
        p.normal_estimate = match self.normal_refine {
            NormalRefineArg::Varied => wavetex::NormalParams::constrained(),
            NormalRefineArg::All => wavetex::NormalParams::default(),
        };
        p.normal_estimate.fresnel_ior = self.coat_ior;
        if self.no_highlight_normals {
            p.highlight_normals = None;
        }
        p.back_projection = self.back_projection.map(|r| r as usize);
        p.fit.specular = match self.specular {
            SpecularArg::Ts => wavetex::SpecularModel::TorranceSparrow,
            SpecularArg::Ggx => wavetex::SpecularModel::Ggx,
        };
        p.fit.specular_sharing = match self.specular_map {
            SpecularMapArg::Materials => wavetex::SpecularSharing::Materials,
            SpecularMapArg::TexelKs => wavetex::SpecularSharing::TexelKs,
            SpecularMapArg::Texel => wavetex::SpecularSharing::Texel,
        };
        Ok(())
    }
}

/// One line on the shared specular materials: each one's `K_s` (channel mean), `sigma` and
/// texels, and the cross-validated error per count tried.
pub fn describe_materials(m: &wavetex::MaterialsReport) -> String {
    let list: Vec<String> = m
        .materials
        .iter()
        .map(|x| {
            format!(
                "K_s {:.3} sigma {:.3} ({} texels)",
                (x.ks[0] + x.ks[1] + x.ks[2]) / 3.0,
                x.sigma,
                x.texels
            )
        })
        .collect();
    let cv: Vec<String> = m.cv_rms.iter().map(|e| format!("{e:.5}")).collect();
    format!(
        "{} material{} shared by the fitted texels{}: {}; cross-validated error for 1, 2, .. \
         materials {} (--specular-map texel keeps every texel's own fit)",
        m.materials.len(),
        if m.materials.len() == 1 { "" } else { "s" },
        if m.texel_ks {
            " (lobe widths; each texel's own K_s)"
        } else {
            ""
        },
        list.join(", "),
        cv.join(" ")
    )
}

/// The memory budget of a command that reads a capture whole (build, eval, fit,
/// separation-report), and where its large arrays may spill (flattened into their arguments).
#[derive(Debug, Clone, Args)]
pub struct MemoryArgs {
    /// Memory budget (e.g. 8G, 512M; default: half the machine's memory, at most three
    /// quarters of the memory limit of the process's control group, as a container or a batch
    /// job sets it). When the decoded images would take more than a quarter of it, each view is
    /// decoded where it is used instead of all being held; when the views being unwrapped at
    /// once would take more than half, fewer run at once than there are threads; large arrays
    /// past half of it go to scratch files (--scratch). The results are the same. With
    /// --no-spill, a run whose arrays of one value per texel and view would take more than
    /// three quarters of it (about 80 bytes per texel-view) is refused once the atlas is laid
    /// out.
    #[arg(long, value_name = "BYTES", value_parser = wavetex::memory::parse_bytes)]
    pub memory: Option<u64>,
    /// Folder for the scratch files that hold the large arrays once those on the heap pass
    /// half the memory budget (default: the folder the output is written in). Each is an
    /// unnamed file whose disk space is reserved when it is made; none is left behind, however
    /// the command ends. The output is the same byte for byte.
    #[arg(long, value_name = "DIR")]
    pub scratch: Option<PathBuf>,
    /// Never spill to scratch files: a run whose texel-view arrays would pass three quarters
    /// of the memory budget is refused instead.
    #[arg(long, conflicts_with = "scratch")]
    pub no_spill: bool,
}

impl MemoryArgs {
    /// How the capture is read: the confinement options of `read`, and the images held and
    /// the texel-view arrays allowed within the memory budget. Unless `--no-spill`, this turns
    /// spilling on first ([`crate::spill::enable`]: large blocks past half the budget go to
    /// scratch files in `--scratch`, else in `default_scratch`), and the arrays
    /// may then take the folder's free space besides; where spilling cannot start, the memory
    /// bound applies and its refusal says why.
    pub fn read_params(
        &self,
        read: &crate::cmd_capture::ReadArgs,
        default_scratch: &std::path::Path,
    ) -> wavetex_capture::ReadParams {
        let budget = self.memory.unwrap_or_else(wavetex::memory::default_budget);
        let in_memory = wavetex::memory::texel_view_bytes(budget);
        let (max_texel_view_bytes, texel_view_room) = match self.spill_to(budget, default_scratch) {
            Ok(Some((dir, free))) => (
                in_memory.saturating_add(free),
                format!(
                    "three quarters of --memory, and the {} free for scratch files in {}",
                    wavetex_capture::human_bytes(free),
                    dir.display()
                ),
            ),
            Ok(None) => (
                in_memory,
                "three quarters of --memory; --no-spill".to_string(),
            ),
            Err((dir, e)) => (
                in_memory,
                format!(
                    "three quarters of --memory; no scratch files in {}: {e}",
                    dir.display()
                ),
            ),
        };
        wavetex_capture::ReadParams {
            max_held_image_bytes: wavetex::memory::held_image_bytes(budget),
            max_view_work_bytes: wavetex::memory::view_work_bytes(budget),
            max_texel_view_bytes,
            texel_view_room,
            ..read.params()
        }
    }

    /// Turns spilling on for `budget` unless `--no-spill`: the scratch folder and its free
    /// bytes, `None` with `--no-spill`, or the folder and why it cannot hold scratch files
    /// (said only if the run is then refused: most runs never spill).
    fn spill_to(
        &self,
        budget: u64,
        default_scratch: &std::path::Path,
    ) -> Result<Option<(PathBuf, u64)>, (PathBuf, std::io::Error)> {
        if self.no_spill {
            return Ok(None);
        }
        let dir = self
            .scratch
            .clone()
            .unwrap_or_else(|| default_scratch.to_path_buf());
        match crate::spill::enable(&dir, budget / 2) {
            Ok(()) => {
                let free = crate::spill::free_bytes(&dir).unwrap_or(0);
                Ok(Some((dir, free)))
            }
            Err(e) => Err((dir, e)),
        }
    }
}

/// `wavetex build`.
#[derive(Debug, Args)]
pub struct BuildArgs {
    /// Capture folder (holding capture.json).
    pub capture: PathBuf,
    /// Output model file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Percentage of residual wavelet coefficients to keep.
    #[arg(long, default_value_t = 2.0)]
    pub keep: f64,
    /// Wavelet.
    #[arg(long, default_value = "db4", long_help = wavetex_wavelet::WAVELET_NAMES)]
    pub wavelet: String,
    /// Force one patch size (texels per square side) for every triangle pair.
    #[arg(long)]
    pub patch_size: Option<u32>,
    /// Atlas density: texels per pixel of each triangle's largest footprint in the views
    /// (fewer texels: a smaller model and less memory, coarser detail).
    #[arg(long, default_value_t = wavetex::BuildParams::default().texels_per_pixel)]
    pub texels_per_pixel: f64,
    /// Residual components to code.
    #[arg(long, value_enum, default_value = "unfiltered")]
    pub residual: ResidualArg,
    #[command(flatten)]
    pub domain: DomainArgs,
    /// Transform layout of the residual and the parameter maps.
    #[arg(long, value_enum, default_value = "surface")]
    pub layout: LayoutArg,
    /// Take the residual against the plain unwrapping of each view instead of against a re-solve
    /// pulled toward the decoded reflection model (the default, smaller at equal quality).
    #[arg(long)]
    pub plain_residual: bool,
    /// Code the fitted `sigma` of texels whose specular lobe is too weak to code, instead of the
    /// mean `sigma` of the others (the default: smaller, with better input views).
    #[arg(long)]
    pub keep_weak_sigma: bool,
    /// Code the parameter and normal maps with the plain surface transform (as files before
    /// the prediction, which older versions read) instead of predicting each octree level's
    /// detail from the level above (the default, smaller at equal quality).
    #[arg(long)]
    pub no_map_prediction: bool,
    #[command(flatten)]
    pub normals: ShadingArgs,
    /// Choose the keep that gives this input-view RMSE (8-bit sRGB over the object pixels, as
    /// `eval` scores it), within 3%; replaces --keep.
    #[arg(long, conflicts_with = "target_bytes")]
    pub target_rmse: Option<f64>,
    /// Choose the keep that gives a file of this many bytes, within 3%; replaces --keep.
    #[arg(long)]
    pub target_bytes: Option<usize>,
    /// Print nothing but errors (no progress bars, no summary, no warnings).
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub read: crate::cmd_capture::ReadArgs,
    #[command(flatten)]
    pub memory: MemoryArgs,
    #[command(flatten)]
    pub chunked: crate::cmd_chunked::ChunkedArgs,
}

impl BuildArgs {
    /// How the capture is read: [`MemoryArgs::read_params`] with the scratch files beside the
    /// output by default.
    pub fn open_params(&self) -> wavetex_capture::ReadParams {
        self.memory
            .read_params(&self.read, wavetex::io::parent_dir(&self.output))
    }

    /// The pipeline options these arguments select.
    pub fn params(&self) -> anyhow::Result<BuildParams> {
        if !(self.keep > 0.0 && self.keep <= 100.0) {
            anyhow::bail!("--keep: must be in (0, 100], got {}", self.keep);
        }
        if !(self.texels_per_pixel.is_finite()
            && self.texels_per_pixel > 0.0
            && self.texels_per_pixel <= 64.0)
        {
            anyhow::bail!(
                "--texels-per-pixel: must be in (0, 64], got {}",
                self.texels_per_pixel
            );
        }
        if let Some(s) = self.patch_size {
            if !(2..=256).contains(&s) {
                anyhow::bail!("--patch-size: must be in 2..=256, got {s}");
            }
        }
        wavetex_wavelet::Wavelet::from_name(&self.wavelet)
            .with_context(|| format!("--wavelet {}", self.wavelet))?;
        let mut p = BuildParams {
            keep: self.keep,
            wavelet: self.wavelet.clone(),
            patch_size: self.patch_size,
            texels_per_pixel: self.texels_per_pixel,
            layout: self.layout.into(),
            residual_prior: !self.plain_residual,
            flatten_weak_sigma: !self.keep_weak_sigma,
            map_prediction: !self.no_map_prediction,
            ..BuildParams::default()
        };
        p.residual = self.residual.into();
        self.domain.apply(&mut p)?;
        self.normals.apply(&mut p)?;
        Ok(p)
    }
}

pub fn build(args: BuildArgs) -> anyhow::Result<()> {
    let params = args.params()?;
    if args.chunked.work.is_some() {
        return crate::cmd_chunked::build(&args, &params);
    }
    let bars = Bars::new(args.quiet);
    let t = std::time::Instant::now();
    let capture = Capture::open_with(&args.capture, &args.open_params())?;
    if !args.quiet {
        crate::cmd_capture::print_warnings(&args.capture, &capture.warnings);
        eprintln!("  {:<12} {:>8.2} s", "read", t.elapsed().as_secs_f64());
        print_memory_plan(&capture);
    }
    wavetex::io::clean_stale_temps(wavetex::io::parent_dir(&args.output))?;
    let target = match (args.target_rmse, args.target_bytes) {
        (Some(r), _) => Some(wavetex::rate::RateTarget::Rmse(r)),
        (None, Some(b)) => Some(wavetex::rate::RateTarget::Bytes(b)),
        (None, None) => None,
    };
    let (built, keep) = match target {
        None => (wavetex::build_file(&capture, &params, &bars)?, params.keep),
        Some(target) => {
            let (built, report) = wavetex::rate::build_to_target(
                &capture,
                &params,
                target,
                &wavetex::rate::RateParams::default(),
                &bars,
            )?;
            let c = report.chosen;
            if !args.quiet {
                eprintln!(
                    "  rate control: keep {:.4}% after {} builds: {} bytes{}{}",
                    c.keep,
                    report.probes.len(),
                    c.bytes,
                    c.rmse
                        .map_or(String::new(), |r| format!(", input RMSE {r:.3}")),
                    if report.within_tolerance {
                        String::new()
                    } else {
                        " (target not reached within 3%: closest build kept)".into()
                    }
                );
            }
            (wavetex::BuiltFile::from(built), c.keep)
        }
    };
    wavetex::io::write_atomic(&args.output, &built.bytes)?;
    if args.quiet {
        return Ok(());
    }
    print_build_summary(&args.output, &built.report, keep);
    print_spill_summary();
    Ok(())
}

/// What went to scratch files, when anything did ([`crate::spill::stats`]).
pub fn print_spill_summary() {
    let s = crate::spill::stats();
    if s.blocks > 0 || s.refused > 0 {
        eprintln!(
            "  scratch: {} blocks spilled to files, at most {} at once{}",
            s.blocks,
            wavetex_capture::human_bytes(s.spilled_peak),
            if s.refused > 0 {
                format!(
                    "; {} blocks held in memory (no scratch file could be made)",
                    s.refused
                )
            } else {
                String::new()
            }
        );
    }
}

/// How the build keeps within its memory budget, when it has to: images decoded where used,
/// fewer views in flight than threads.
pub fn print_memory_plan(capture: &Capture) {
    if capture.views.iter().any(|v| !v.images_held()) {
        eprintln!(
            "  images: decoded where used (they take more than a quarter of the memory budget)"
        );
    }
    let spa = wavetex_capture::unwrap::UnwrapParams::default().samples_per_axis;
    let n = wavetex_capture::unwrap::views_in_flight(capture, 0..capture.views.len(), spa);
    let threads = rayon::current_num_threads();
    if n < threads {
        eprintln!(
            "  views in flight: {n} of {threads} threads (each takes about {} MB while unwrapped; \
             half the memory budget is theirs)",
            capture
                .views
                .iter()
                .map(|v| wavetex_capture::unwrap::view_work_bytes(v, spa))
                .max()
                .unwrap_or(0)
                >> 20
        );
    }
}

/// The summary `build` prints of the model it wrote.
pub fn print_build_summary(output: &std::path::Path, r: &wavetex::BuildReport, keep: f64) {
    println!("model {}:", output.display());
    for (tag, n) in &r.sections {
        println!("  {tag}  {n:>9} bytes");
    }
    println!(
        "  total {:>9} bytes  (raw 8-bit unfiltered images: {} bytes, ratio {:.1}:1)",
        r.bytes, r.raw_bytes, r.ratio
    );
    println!(
        "  residual: {} of {} coefficients kept ({}%), {:.2} bits per kept coefficient",
        r.residual.kept, r.residual.coefficients, keep, r.bits_per_coefficient
    );
    println!(
        "  texels {}: {} fitted, {} interpolated, {} unobserved",
        r.texels, r.fit.fitted, r.fit.interpolated, r.fit.unobserved
    );
    if let Some(m) = &r.fit.materials {
        println!("  specular: {}", describe_materials(m));
    }
    if let Some(a) = &r.mesh_refine_auto {
        if a.views_with_masks == 0 {
            println!(
                "  mesh (auto): no object masks to compare outlines with: not refined \
                 (--mesh-refine pn refines)"
            );
        } else {
            println!(
                "  mesh (auto): refined outline disagrees with the masks on {} pixels, the \
                 mesh's on {} (of {} where they differ): {}",
                a.refined_mismatch,
                a.coarse_mismatch,
                a.differing_pixels,
                if a.refined {
                    "refined (PN, 4x triangles)"
                } else {
                    "kept"
                }
            );
        }
    } else if r.mesh_refine > 0 {
        println!("  mesh: refined (PN, 4x triangles)");
    }
    if let Some(c) = &r.specular_step_auto {
        if c.factor > 1.0 {
            println!(
                "  specular steps (auto): {:.2}x those of --keep, no finer than the fit's K_s \
                 standard error ({:.4}) allows",
                c.factor, c.ks_se
            );
        }
    }
    let bp = &r.back_projection;
    if let Some(why) = &bp.skipped {
        println!("  diffuse back-projection: not run ({why})");
    } else if let (Some(g), Some(p)) = (bp.mean_gain.last(), bp.passed.last()) {
        println!(
            "  diffuse back-projected toward the model: {} rounds, last round's gain {:.2} on \
             average, above 0.5 on {:.1}% of texels (--back-projection 0 keeps the unwrapped \
             observations)",
            bp.rounds,
            g,
            100.0 * p
        );
    }
    if let Some(n) = &r.normals {
        if let Some(a) = &n.auto {
            let holdout = a.holdout.map_or(String::new(), |h| {
                format!(
                    ", held-out views predicted with {:.3} of the mesh normals' error",
                    h.ratio()
                )
            });
            println!(
                "  normals (auto): estimate {:.2} deg from the mesh (median){holdout}: {}",
                a.deviation_median_deg,
                if a.photometric {
                    "estimate taken"
                } else {
                    "mesh normals kept"
                }
            );
        }
        let mapped = n.auto.as_ref().is_none_or(|a| a.photometric);
        match &n.estimate {
            _ if !mapped => {}
            Some(e) => println!(
                "  normals: photometric, {:.1}% of texels refined (median {:.1} deg from the mesh), \
                 {:.1}% fell back to the mesh normal, {} unobserved",
                100.0 * e.fraction_refined,
                e.deviation_median_deg,
                100.0 * e.fraction_fallback,
                e.unobserved
            ),
            None => println!(
                "  normals: baked into {} texels ({} kept the mesh normal), median distance to \
                 the fine mesh {:.2}% of the object's radius",
                n.baked,
                n.kept_mesh,
                100.0 * n.median_distance
            ),
        }
        if let Some(h) = &n.highlights {
            println!(
                "  normals: {} texels refined from their highlights on the shared lobes (change \
                 median {:.1} deg, p90 {:.1}; specular RMS {:.4} -> {:.4}), {} neighbours took \
                 their correction (--no-highlight-normals keeps the diffuse estimate)",
                h.searched,
                h.change_median_deg,
                h.change_p90_deg,
                h.rms_before,
                h.rms_after,
                h.filled
            );
        }
    }
}

/// Output image format.
#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum FormatArg {
    /// 8-bit sRGB PNG with alpha.
    Png8,
    /// 16-bit sRGB PNG with alpha.
    Png16,
    /// Linear float OpenEXR (RGBA).
    Exr,
}

/// `wavetex render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Model file.
    pub model: PathBuf,
    /// The views: a JSON file with a `views[]` array in the capture schema (capture.json,
    /// heldout.json), or a capture folder (its capture.json).
    #[arg(long)]
    pub views: PathBuf,
    /// Output folder.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value_t = FormatArg::Png8)]
    pub format: FormatArg,
    /// Render the reflection model alone.
    #[arg(long)]
    pub no_residual: bool,
    /// Composite over black instead of leaving the background transparent.
    #[arg(long)]
    pub black: bool,
    /// Render N views around the turntable instead of the listed ones: the first listed view's
    /// camera (distance, elevation, intrinsics) turned by 360/N degrees per frame about the
    /// axis recovered from the model's captured cameras; named orbit_000, orbit_001, ...
    #[arg(long, value_name = "N")]
    pub orbit: Option<u32>,
    /// Image size WIDTHxHEIGHT (e.g. 512x512); the intrinsics are scaled (same field of view).
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Light azimuth in degrees about the turntable axis, measured from each view's camera
    /// azimuth (0: on the camera's side; positive: the way the capture turns). Default: the
    /// view's own light's.
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    pub light_azimuth: Option<f64>,
    /// Light elevation in degrees above the turntable plane through the object centre
    /// (positive: toward the image top). Default: the view's own light's.
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    pub light_elevation: Option<f64>,
    /// Also encode the frames, in order, into this MP4 file (H.264 through ffmpeg, which must be
    /// on PATH).
    #[arg(long, value_name = "FILE")]
    pub mp4: Option<PathBuf>,
    /// Frames per second of the MP4.
    #[arg(long, default_value_t = 24, value_parser = clap::value_parser!(u32).range(1..=240))]
    pub fps: u32,
    /// Antialiasing: sub-samples per pixel axis.
    #[arg(long, default_value_t = RenderOptions::default().samples_per_axis,
          value_parser = clap::value_parser!(u32).range(1..=8))]
    pub samples: u32,
    /// Refuse views of more pixels than this. A view is rasterized in strips of at most 64 MiB
    /// of sub-samples, but its image is held whole (16 bytes per pixel, and the encoded file).
    #[arg(long, default_value_t = RENDER_MAX_VIEW_PIXELS)]
    pub max_view_pixels: u64,
    /// Most memory decoding the model may take (as `inspect --max-memory`). The residual's views
    /// are reconstructed as the frames need them; a sequence that needs at least half of the
    /// captured views decodes the residual whole when that fits this budget.
    #[arg(long, value_parser = wavetex::memory::parse_bytes, default_value = "1G")]
    pub max_memory: u64,
    /// Print nothing but errors.
    #[arg(long)]
    pub quiet: bool,
}

/// Default of `render --max-view-pixels`: 2^23 (e.g. 4096 x 2048).
pub const RENDER_MAX_VIEW_PIXELS: u64 = 1 << 23;

/// Parses `--size`: `512x512` (also `512X512`).
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let t = s.trim();
    let (w, h) = t
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?} is not WIDTHxHEIGHT (e.g. 512x512)"))?;
    let dim = |d: &str| -> Result<u32, String> {
        match d.trim().parse::<u32>() {
            Ok(v) if (1..=65_536).contains(&v) => Ok(v),
            _ => Err(format!("{s:?}: {d:?} is not a size from 1 to 65536")),
        }
    };
    Ok((dim(w)?, dim(h)?))
}

/// A views document given as a capture folder means its capture.json (said on standard error
/// unless `quiet`).
fn views_file(path: &std::path::Path, quiet: bool) -> anyhow::Result<PathBuf> {
    if path.is_dir() {
        let file = path.join("capture.json");
        if !file.is_file() {
            anyhow::bail!(
                "--views {}: a folder without a capture.json; give a views document \
                 (capture.json, heldout.json) or a capture folder",
                path.display()
            );
        }
        if !quiet {
            eprintln!(
                "--views {} is a folder: rendering the views of {}",
                path.display(),
                file.display()
            );
        }
        return Ok(file);
    }
    Ok(path.to_path_buf())
}

/// ffmpeg on PATH, or an error saying what to do.
fn find_ffmpeg() -> anyhow::Result<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .map(|d| d.join("ffmpeg"))
        .find(|p| p.is_file())
        .ok_or_else(|| {
            anyhow::anyhow!(
                "--mp4: ffmpeg is not on PATH (install it, e.g. `apt-get install ffmpeg`, or \
                 leave out --mp4 and encode the frames yourself); nothing was rendered"
            )
        })
}

pub fn render(args: RenderArgs) -> anyhow::Result<()> {
    let ffmpeg = match &args.mp4 {
        Some(_) if args.format == FormatArg::Exr => {
            anyhow::bail!("--mp4: needs PNG frames (--format png8 or png16), not exr")
        }
        Some(_) => Some(find_ffmpeg()?),
        None => None,
    };
    // The views document's names were checked as file names when it was read, its view sizes
    // against the limit before anything is allocated.
    let read = wavetex_capture::ReadParams {
        max_view_pixels: args.max_view_pixels,
        ..wavetex_capture::ReadParams::default()
    };
    let views_path = views_file(&args.views, args.quiet)?;
    let listed: Vec<PlannedView> = load_views_with(&views_path, &read)?
        .into_iter()
        .map(|v| PlannedView {
            name: v.name,
            camera: v.camera,
            light: v.light,
            turntable_deg: v.turntable_deg,
        })
        .collect();
    // Few frames: the residual's views are reconstructed as the frames need them; a sequence
    // that needs most of them decodes it whole when that fits the budget.
    let frames = if args.no_residual {
        0
    } else {
        args.orbit.map_or(listed.len(), |n| n as usize)
    };
    let model = Model::open_params(
        &args.model,
        &DecodeParams::for_rendering(limits_for(args.max_memory), frames),
    )
    .with_context(|| format!("reading model {}", args.model.display()))?;
    let params = SequenceParams {
        orbit: args.orbit,
        size: args.size,
        light_azimuth: args.light_azimuth,
        light_elevation: args.light_elevation,
    };
    let views = wavetex::sequence::plan_views(&model, &listed, &params, &views_path)?;
    // Resized and orbit views are checked against the same pixel limit as listed ones.
    if let Some(v) = views
        .iter()
        .find(|v| v.camera.pixel_count() as u64 > args.max_view_pixels)
    {
        anyhow::bail!(
            "--size: {}x{} is {} pixels, over --max-view-pixels {}",
            v.camera.width,
            v.camera.height,
            v.camera.pixel_count(),
            args.max_view_pixels
        );
    }
    let mut out = wavetex::io::OutputDir::open(&args.output)?;
    let result = render_into(&model, &views, &args, &mut out).and_then(|frames| {
        match (&args.mp4, &ffmpeg) {
            (Some(mp4), Some(ffmpeg)) => encode_mp4(ffmpeg, &frames, mp4, args.fps, args.quiet),
            _ => Ok(()),
        }
    });
    match result {
        Ok(()) => {
            let format = match args.format {
                FormatArg::Png8 => "png8",
                FormatArg::Png16 => "png16",
                FormatArg::Exr => "exr",
            };
            out.finish(serde_json::json!({
                "format": "wavetex-render/1",
                "model": args.model.display().to_string(),
                "model_bytes": model.file_bytes,
                "views": views_path.display().to_string(),
                "options": {
                    "format": format,
                    "residual": !args.no_residual,
                    "black": args.black,
                    "samples_per_axis": args.samples,
                    "orbit": args.orbit,
                    "size": args.size.map(|(w, h)| format!("{w}x{h}")),
                    "light_azimuth_deg": args.light_azimuth,
                    "light_elevation_deg": args.light_elevation,
                    "mp4": args.mp4.as_ref().map(|p| p.display().to_string()),
                },
            }))?;
            Ok(())
        }
        Err(e) => {
            out.abandon();
            Err(e)
        }
    }
}

/// Renders every view into `out` (one file per view, written atomically); the files in order.
fn render_into(
    model: &Model,
    views: &[PlannedView],
    args: &RenderArgs,
    out: &mut wavetex::io::OutputDir,
) -> anyhow::Result<Vec<PathBuf>> {
    use std::io::Write;
    let opts = RenderOptions {
        residual: !args.no_residual,
        samples_per_axis: args.samples,
        ..RenderOptions::default()
    };
    let ext = if args.format == FormatArg::Exr {
        "exr"
    } else {
        "png"
    };
    let mut files = Vec::with_capacity(views.len());
    for (i, v) in views.iter().enumerate() {
        let t = std::time::Instant::now();
        let img = model.render(&v.camera, &v.light, v.turntable_deg, &opts);
        let path = out.file(
            &format!("views[{i}].name"),
            &v.name,
            ext,
            |path| match args.format {
                FormatArg::Png8 => wavetex::io::write_rendered_png(path, &img, false, args.black),
                FormatArg::Png16 => wavetex::io::write_rendered_png(path, &img, true, args.black),
                FormatArg::Exr => wavetex::io::write_rendered_exr(path, &img, args.black),
            },
        )?;
        if !args.quiet {
            writeln!(
                std::io::stdout().lock(),
                "{} ({:.0} ms)",
                path.display(),
                t.elapsed().as_secs_f64() * 1000.0
            )?;
        }
        files.push(path);
    }
    Ok(files)
}

/// Encodes `frames` (PNG files, in order) into `mp4` with ffmpeg (H.264, yuv420p, even
/// dimensions), written atomically: ffmpeg writes into a temporary folder, the bytes then go
/// through the workspace's atomic writer.
fn encode_mp4(
    ffmpeg: &std::path::Path,
    frames: &[PathBuf],
    mp4: &std::path::Path,
    fps: u32,
    quiet: bool,
) -> anyhow::Result<()> {
    let tmp = tempfile::tempdir().context("--mp4: a temporary folder")?;
    // Numbered links (copies where a link fails) so ffmpeg reads any frame names in order.
    for (k, f) in frames.iter().enumerate() {
        let link = tmp.path().join(format!("{k:06}.png"));
        if std::fs::hard_link(f, &link).is_err() {
            std::fs::copy(f, &link)
                .with_context(|| format!("--mp4: copying {} for ffmpeg", f.display()))?;
        }
    }
    let target = tmp.path().join("out.mp4");
    let run = std::process::Command::new(ffmpeg)
        .args(["-nostdin", "-y", "-loglevel", "error", "-framerate"])
        .arg(fps.to_string())
        .arg("-i")
        .arg(tmp.path().join("%06d.png"))
        .args([
            "-vf",
            "pad=ceil(iw/2)*2:ceil(ih/2)*2",
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
        ])
        .arg(&target)
        .output()
        .with_context(|| format!("--mp4: running {}", ffmpeg.display()))?;
    if !run.status.success() {
        anyhow::bail!(
            "--mp4: ffmpeg failed ({}): {}",
            run.status,
            String::from_utf8_lossy(&run.stderr).trim()
        );
    }
    let bytes =
        std::fs::read(&target).with_context(|| format!("--mp4: reading {}", target.display()))?;
    wavetex::io::write_atomic(mp4, &bytes)?;
    if !quiet {
        println!(
            "{} ({} frames, {} bytes)",
            mp4.display(),
            frames.len(),
            bytes.len()
        );
    }
    Ok(())
}

/// `wavetex export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Model file.
    pub model: PathBuf,
    /// Output glTF binary (.glb).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Factor from K_d to the base colour (pi: K_d = albedo / pi in consistent units).
    #[arg(long, default_value_t = std::f64::consts::PI)]
    pub albedo_scale: f64,
    /// Also write the parameter maps as linear float OpenEXR images in the same texture layout
    /// into this folder: kd.exr, ks.exr, sigma.exr and, with a normal map, normal.exr.
    #[arg(long, value_name = "DIR")]
    pub maps: Option<PathBuf>,
    /// Most memory decoding the model may take (as `inspect --max-memory`).
    #[arg(long, value_parser = wavetex::memory::parse_bytes, default_value = "1G")]
    pub max_memory: u64,
    /// Print nothing but errors.
    #[arg(long)]
    pub quiet: bool,
}

pub fn export(args: ExportArgs) -> anyhow::Result<()> {
    let model = Model::open_params(
        &args.model,
        &DecodeParams::on_demand(limits_for(args.max_memory)),
    )
    .with_context(|| format!("reading model {}", args.model.display()))?;
    let r = wavetex::export::export_glb(
        &model,
        &args.output,
        &wavetex::export::ExportParams {
            albedo_scale: args.albedo_scale,
        },
    )
    .with_context(|| format!("writing {}", args.output.display()))?;
    let maps = match &args.maps {
        Some(dir) => wavetex::export::write_maps(&model, dir)
            .with_context(|| format!("writing the parameter maps into {}", dir.display()))?,
        None => Vec::new(),
    };
    if !args.quiet {
        for m in &maps {
            println!("wrote {}", m.display());
        }
        println!(
            "wrote {} ({} bytes): {} triangles ({} unjoined pairs split), {} x {} textures{}; base colour clipped at 1 on {:.1}% of texels",
            args.output.display(),
            r.bytes,
            r.triangles,
            r.split_pairs,
            r.texture_width,
            r.texture_height,
            if r.normal_map {
                " (with a normal map)"
            } else {
                ""
            },
            100.0 * r.clipped_fraction
        );
    }
    Ok(())
}

/// `wavetex inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// Model file.
    pub model: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Most memory decoding the model may take: bytes, or a number with K, M or G (powers of
    /// 1024). A file whose header asks for more is refused, naming the section.
    #[arg(long, value_parser = wavetex::memory::parse_bytes, default_value = "1G")]
    pub max_memory: u64,
}

/// The decoder limits for a `--max-memory` value.
pub fn limits_for(max_memory: u64) -> wavetex::Limits {
    wavetex::Limits::with_max_alloc(max_memory)
}

pub fn inspect(args: InspectArgs) -> anyhow::Result<()> {
    let model = Model::open_params(
        &args.model,
        &DecodeParams::on_demand(limits_for(args.max_memory)),
    )
    .with_context(|| format!("reading model {}", args.model.display()))?;
    let sections: Vec<_> = model
        .sections
        .iter()
        .map(|(t, n)| serde_json::json!({"tag": t, "bytes": n}))
        .collect();
    if args.json {
        let v = serde_json::json!({
            "file": args.model.display().to_string(),
            "bytes": model.file_bytes,
            "sections": sections,
            "meta": model.meta,
            "triangles": model.mesh.triangles.len(),
            "vertices": model.mesh.positions.len(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!("{}: {} bytes", args.model.display(), model.file_bytes);
    for (t, n) in &model.sections {
        println!("  {t}  {n:>9} bytes");
    }
    let m = &model.meta;
    println!(
        "  wavelet {}, keep {}%, residual {}, layout {}, patch size {}, specular {}, {}",
        m.wavelet,
        m.keep,
        match m.residual {
            ResidualMode::Unfiltered => "unfiltered (one component)",
            ResidualMode::Separate => "diffuse and specular",
        },
        m.layout,
        m.patch_size
            .map_or("by footprint".to_string(), |s| format!("{s} x {s}")),
        match m.specular {
            wavetex::SpecularModel::TorranceSparrow => "Torrance-Sparrow",
            wavetex::SpecularModel::Ggx => "GGX",
        },
        if m.normal_map {
            "normal map"
        } else {
            "mesh normals"
        }
    );
    let refined = if m.mesh_refine > 0 {
        format!(
            " (the file's mesh refined {} on PN curves)",
            match m.mesh_refine {
                1 => "once".to_string(),
                n => format!("{n} times"),
            }
        )
    } else {
        String::new()
    };
    println!(
        "  {} views of {} x {}, {} texels, {} triangles{refined}",
        m.views,
        m.width,
        m.height,
        m.texels,
        model.mesh.triangles.len()
    );
    Ok(())
}
