//! Chunked builds: [`crate::build()`] split into stages that separate processes run, for a
//! cluster's batch scheduler (a Slurm job array, a Kubernetes Indexed Job; see `deploy/`), or
//! that one process runs in turn and resumes after an interruption ([`run_all`]).
//!
//! | stage | runs as | reads | writes (in the work folder) |
//! |---|---|---|---|
//! | [`Stage::Unwrap`] | chunk `i/N` of the views | the chunk's photographs | `unwrap-i-of-N.bin` |
//! | [`Stage::Fit`] | one job | every `unwrap-*.bin` | `fit.bin` |
//! | [`Stage::Residual`] | chunk `i/N` of the views | `fit.bin`, the chunk's photographs | `residual-i-of-N.bin` |
//! | [`Stage::Encode`] | one job | `fit.bin`, every `residual-*.bin` | the `.wtex` file |
//!
//! The first process sizes the atlas's triangles from every camera and leaves their classes in
//! `atlas.bin`; the others rebuild the same atlas from it ([`Atlas::from_classes`]).
//!
//! Unwrapping and the residual's re-solve are independent per view and are the two stages that
//! take the time (at 2048² x 72 views, 182 s and 156 s of a 360 s build); the fit (the
//! neighbour interpolation runs over the whole texel graph, the parameter maps' transform over
//! the whole surface) and the residual's coding (its keep threshold is one choice over all
//! coefficients) run once, on the merged data, so the file is byte-identical to a one-shot
//! build's: every stage computes its setup ([`Setup`]: the coded mesh, the atlas, the
//! conditions) the same deterministic way, and the work files carry values bit-exactly
//! ([`workfile`]).
//!
//! Each work file is written to a temporary name and renamed, so a file that is there is whole;
//! its header carries the build's key (the capture file, the coded mesh and the options), so a
//! stage never merges the files of another build. A chunk whose file is there is done:
//! [`run_all`] skips it, which is how an interrupted build resumes.

pub mod workfile;

use std::ops::Range;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use wavetex_capture::unwrap::{unwrap_view_range, Unwrapped, ViewRows};
use wavetex_capture::Capture;
use wavetex_geometry::atlas::{Pairing, TriangleClasses};
use wavetex_geometry::{Atlas, TexelViews};
use wavetex_reflectance::{FitReport, SpecularModel};

use crate::build::{
    decode_parameters, finish, fit_stage, model_prior_residual, FinishInput, FitOutcome,
    FitStageInput, ModelPrior, NormalsReport, Setup,
};
use crate::progress::{Progress, Stages};
use crate::sections::ParamSteps;
use crate::{BuildParams, BuildReport, Error};
use workfile::{Expected, Kind, Reader, Writer};

/// One stage of a chunked build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Unwrap a chunk of the views.
    Unwrap,
    /// Merge the unwrapped chunks, fit and code the reflection model.
    Fit,
    /// The residual of a chunk of the views.
    Residual,
    /// Merge the residual chunks, code them, write the model.
    Encode,
}

impl Stage {
    /// Whether the stage runs per chunk of the views.
    pub fn is_chunked(self) -> bool {
        matches!(self, Stage::Unwrap | Stage::Residual)
    }
}

/// Chunk `index` of `count` (0-based, as Slurm's `SLURM_ARRAY_TASK_ID` and Kubernetes'
/// `JOB_COMPLETION_INDEX` count): views `index * n / count .. (index + 1) * n / count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Chunk {
    /// Which chunk, `0..count`.
    pub index: usize,
    /// How many chunks.
    pub count: usize,
}

impl std::str::FromStr for Chunk {
    type Err = String;
    /// `i/N`, e.g. `0/4`.
    fn from_str(s: &str) -> Result<Chunk, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("{s:?}: expected INDEX/COUNT, e.g. 0/4"))?;
        let index: usize = i
            .trim()
            .parse()
            .map_err(|_| format!("{s:?}: {i:?} is not a chunk index"))?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("{s:?}: {n:?} is not a chunk count"))?;
        if count == 0 || index >= count {
            return Err(format!(
                "{s:?}: the index counts from 0 and must be below the count"
            ));
        }
        Ok(Chunk { index, count })
    }
}

impl Chunk {
    /// The views of this chunk among `n_views`; an error when there are more chunks than views.
    pub fn views(&self, n_views: usize) -> Result<Range<usize>, Error> {
        if self.count > n_views {
            return Err(Error::option(
                "chunk",
                format!(
                    "{} chunks for a capture of {n_views} views: at most one chunk per view",
                    self.count
                ),
            ));
        }
        Ok(self.index * n_views / self.count..(self.index + 1) * n_views / self.count)
    }
    fn file(&self, kind: Kind) -> String {
        format!("{}-{}-of-{}.bin", kind.name(), self.index, self.count)
    }
}

/// What a stage did.
#[derive(Debug)]
pub enum Outcome {
    /// It wrote this work file.
    Wrote(PathBuf),
    /// The merge: the model's bytes and the build's figures (the caller writes the file).
    Model {
        /// The `.wtex` bytes, identical to [`crate::build()`]'s.
        bytes: Vec<u8>,
        /// Figures of the build (the fit's from `fit.bin`; seconds of this process).
        report: Box<BuildReport>,
    },
}

/// What every stage of one build shares: the setup, recomputed in each process the same way,
/// and the work folder.
struct Ctx<'a> {
    capture: &'a Capture,
    params: &'a BuildParams,
    setup: Setup,
    atlas: Atlas,
    work: &'a Path,
    key: u64,
}

impl<'a> Ctx<'a> {
    fn new(
        capture: &'a Capture,
        params: &'a BuildParams,
        work: &'a Path,
        stages: &mut Stages,
        progress: &dyn Progress,
    ) -> Result<Ctx<'a>, Error> {
        if !params.residual_prior {
            return Err(Error::option(
                "plain_residual",
                "a chunked build codes the default residual (against the model's re-solve); \
                 build a plain residual in one process",
            ));
        }
        std::fs::create_dir_all(work).map_err(|e| Error::io(work, e))?;
        let setup = Setup::new(capture, params, stages, progress)?;
        let capture_file = if capture.source.is_dir() {
            capture.source.join("capture.json")
        } else {
            capture.source.clone()
        };
        let capture_json = workfile::read(&capture_file)?;
        let options = format!("{params:?}");
        let key = workfile::fnv1a64(&[
            b"wavetex-work/1",
            env!("CARGO_PKG_VERSION").as_bytes(),
            &capture_json,
            &setup.mesh_bytes,
            options.as_bytes(),
        ]);
        let atlas = stages.run(progress, "atlas", 1, || {
            atlas_of(capture, &setup, work, key)
        })?;
        Ok(Ctx {
            capture,
            params,
            setup,
            atlas,
            work,
            key,
        })
    }
    /// Refuses a build whose merged texel-view arrays (held by the fit and encode stages)
    /// would not fit the memory budget, as a one-shot build is refused
    /// ([`wavetex_capture::unwrap::check_texel_view_budget`]). The chunked stages hold their
    /// chunk's rows only and are not checked.
    fn check_merged_budget(&self) -> Result<(), Error> {
        Ok(wavetex_capture::unwrap::check_texel_view_budget(
            self.capture,
            self.n_texels(),
            &self.setup.unwrap,
        )?)
    }
    fn n_views(&self) -> usize {
        self.capture.views.len()
    }
    fn n_texels(&self) -> usize {
        self.atlas.texel_count
    }
    fn expected(&self, kind: Kind) -> Expected {
        Expected {
            kind,
            key: self.key,
            n_views: self.n_views() as u32,
            n_texels: self.n_texels() as u64,
        }
    }
    fn header(&self, kind: Kind, views: Range<usize>) -> workfile::Header {
        workfile::Header {
            kind,
            key: self.key,
            n_views: self.n_views() as u32,
            n_texels: self.n_texels() as u64,
            views: views.start as u32..views.end as u32,
        }
    }
    fn fit_file(&self) -> PathBuf {
        self.work.join("fit.bin")
    }
    /// Whether `path` is a finished work file of this build (its header, checked).
    fn is_done(&self, path: &Path, kind: Kind) -> bool {
        workfile::read_head(path)
            .is_ok_and(|head| Reader::open(path, &head, &self.expected(kind)).is_ok())
    }
}

/// The build's atlas: rebuilt from the triangle classes of `atlas.bin` in `work` when a process
/// of this build wrote it, else sized from the cameras ([`Setup::atlas`]) and its classes
/// written there for the others (processes that race write the same bytes).
fn atlas_of(capture: &Capture, setup: &Setup, work: &Path, key: u64) -> Result<Atlas, Error> {
    let path = work.join("atlas.bin");
    let n_views = capture.views.len() as u32;
    let expected = Expected {
        kind: Kind::Atlas,
        key,
        n_views,
        n_texels: 0,
    };
    if path.exists() {
        let data = workfile::read(&path)?;
        let mut r = Reader::open(&path, &data, &expected)?;
        let n = r.u64("sizes")?;
        if n > 255 {
            return Err(Error::invalid(&path, "sizes", format!("{n} size classes")));
        }
        let mut sizes = Vec::with_capacity(n as usize);
        for _ in 0..n {
            let s = r.u64("sizes")?;
            sizes.push(
                u32::try_from(s).map_err(|_| Error::invalid(&path, "sizes", format!("{s}")))?,
            );
        }
        let class_of = r.bytes("class_of")?.to_vec();
        let pairing = match r.u8("pairing")? {
            0 => Pairing::Neighbours,
            1 => Pairing::Shape,
            b => return Err(Error::invalid(&path, "pairing", format!("{b}"))),
        };
        r.finish()?;
        let classes = TriangleClasses {
            sizes,
            class_of,
            pairing,
        };
        return Atlas::from_classes(&setup.mesh, &classes)
            .map_err(|e| Error::invalid(&path, "classes", e.to_string()));
    }
    let atlas = setup.atlas(capture);
    if let Some(tc) = atlas.classes() {
        let mut w = Writer::new(&workfile::Header {
            kind: Kind::Atlas,
            key,
            n_views,
            n_texels: 0,
            views: 0..n_views,
        });
        w.u64(tc.sizes.len() as u64);
        for &s in &tc.sizes {
            w.u64(u64::from(s));
        }
        w.bytes(&tc.class_of);
        w.buf.push(match tc.pairing {
            Pairing::Neighbours => 0,
            Pairing::Shape => 1,
        });
        crate::io::write_atomic(&path, &w.buf)?;
    }
    Ok(atlas)
}

/// Runs one stage of the build of `capture` with `params` in the work folder `work` (`chunk`:
/// for the chunked stages, which one). A chunked stage writes its chunk's file; the fit stage
/// `fit.bin`; the encode stage returns the model.
pub fn run_stage(
    capture: &Capture,
    params: &BuildParams,
    work: &Path,
    stage: Stage,
    chunk: Option<Chunk>,
    progress: &dyn Progress,
) -> Result<Outcome, Error> {
    let mut stages = Stages::default();
    let ctx = Ctx::new(capture, params, work, &mut stages, progress)?;
    let chunk_of = |stage: Stage| {
        chunk.ok_or_else(|| {
            Error::option(
                "chunk",
                format!("stage {stage:?} runs per chunk of the views: give --chunk INDEX/COUNT"),
            )
        })
    };
    if !stage.is_chunked() && chunk.is_some() {
        return Err(Error::option(
            "chunk",
            format!("stage {stage:?} runs as one job over all chunks: no --chunk"),
        ));
    }
    if !stage.is_chunked() {
        ctx.check_merged_budget()?;
    }
    match stage {
        Stage::Unwrap => {
            unwrap_chunk(&ctx, chunk_of(stage)?, &mut stages, progress).map(Outcome::Wrote)
        }
        Stage::Fit => fit_merged(&ctx, &mut stages, progress).map(Outcome::Wrote),
        Stage::Residual => {
            residual_chunk(&ctx, chunk_of(stage)?, &mut stages, progress).map(Outcome::Wrote)
        }
        Stage::Encode => encode_merged(&ctx, &mut stages, progress),
    }
}

/// Runs every stage in this process, `chunks` chunks per chunked stage, skipping the work
/// files that are already there (an interrupted build resumes from its finished chunks), and
/// returns the model (`Outcome::Model`) and the work files it found done.
pub fn run_all(
    capture: &Capture,
    params: &BuildParams,
    work: &Path,
    chunks: usize,
    progress: &dyn Progress,
) -> Result<(Outcome, Vec<PathBuf>), Error> {
    let mut stages = Stages::default();
    let ctx = Ctx::new(capture, params, work, &mut stages, progress)?;
    ctx.check_merged_budget()?;
    let mut skipped = Vec::new();
    let all: Vec<Chunk> = (0..chunks)
        .map(|index| Chunk {
            index,
            count: chunks,
        })
        .collect();
    for c in &all {
        let path = work.join(c.file(Kind::Unwrap));
        if ctx.is_done(&path, Kind::Unwrap) {
            skipped.push(path);
        } else {
            unwrap_chunk(&ctx, *c, &mut stages, progress)?;
        }
    }
    if ctx.is_done(&ctx.fit_file(), Kind::Fit) {
        skipped.push(ctx.fit_file());
    } else {
        fit_merged(&ctx, &mut stages, progress)?;
    }
    for c in &all {
        let path = work.join(c.file(Kind::Residual));
        if ctx.is_done(&path, Kind::Residual) {
            skipped.push(path);
        } else {
            residual_chunk(&ctx, *c, &mut stages, progress)?;
        }
    }
    Ok((encode_merged(&ctx, &mut stages, progress)?, skipped))
}

fn unwrap_chunk(
    ctx: &Ctx<'_>,
    chunk: Chunk,
    stages: &mut Stages,
    progress: &dyn Progress,
) -> Result<PathBuf, Error> {
    let views = chunk.views(ctx.n_views())?;
    let rows = stages.run(progress, "unwrap", views.len() as u64, || {
        unwrap_view_range(
            ctx.capture,
            &ctx.setup.mesh,
            &ctx.atlas,
            &ctx.setup.unwrap,
            views.clone(),
            &|| progress.advance(1),
            // A chunk's process ends after its unwrapping: nothing to keep.
            &wavetex_capture::ViewOperators::none(),
        )
    })?;
    let mut w = Writer::new(&ctx.header(Kind::Unwrap, views));
    w.rgbs(&rows.diffuse.data);
    w.rgbs(&rows.unfiltered.data);
    w.f32s(&rows.weight);
    for p in &rows.parallel {
        match p {
            Some(sp) => {
                w.buf.push(1);
                w.rgbs(sp);
            }
            None => w.buf.push(0),
        }
    }
    let path = ctx.work.join(chunk.file(Kind::Unwrap));
    crate::io::write_atomic(&path, &w.buf)?;
    Ok(path)
}

fn read_rows(ctx: &Ctx<'_>, path: &Path, views: Range<usize>) -> Result<ViewRows, Error> {
    let data = workfile::read(path)?;
    let mut r = Reader::open(path, &data, &ctx.expected(Kind::Unwrap))?;
    let nt = ctx.n_texels();
    let n = views.len() * nt;
    let diffuse = r.rgbs(n, "diffuse")?;
    let unfiltered = r.rgbs(n, "unfiltered")?;
    let weight = r.f32s(n, "weight")?;
    let mut parallel = Vec::with_capacity(views.len());
    for _ in views.clone() {
        parallel.push(match r.u8("parallel")? {
            0 => None,
            1 => Some(r.rgbs(nt, "parallel")?),
            b => return Err(Error::invalid(path, "parallel", format!("flag {b}"))),
        });
    }
    r.finish()?;
    let tv = |data| TexelViews {
        n_views: views.len(),
        n_texels: nt,
        data,
    };
    Ok(ViewRows {
        views: views.clone(),
        diffuse: tv(diffuse),
        unfiltered: tv(unfiltered),
        weight,
        parallel,
    })
}

/// The work files of `kind` of this build, in view order, covering every view exactly once;
/// an error naming the views no file holds, or the two files that overlap.
fn chunk_files(ctx: &Ctx<'_>, kind: Kind) -> Result<Vec<(PathBuf, Range<usize>)>, Error> {
    let prefix = format!("{}-", kind.name());
    let entries = std::fs::read_dir(ctx.work).map_err(|e| Error::io(ctx.work, e))?;
    let mut found = Vec::new();
    for e in entries {
        let e = e.map_err(|e| Error::io(ctx.work, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if !(name.starts_with(&prefix) && name.ends_with(".bin")) {
            continue;
        }
        let path = e.path();
        let head = workfile::read_head(&path)?;
        let h = workfile::parse_header(&path, &head)?;
        Reader::open(&path, &head, &ctx.expected(kind))?;
        found.push((path, h.views.start as usize..h.views.end as usize));
    }
    found.sort_by(|a, b| (a.1.start, a.1.end, &a.0).cmp(&(b.1.start, b.1.end, &b.0)));
    let mut next = 0;
    for (i, (path, views)) in found.iter().enumerate() {
        if views.start > next {
            return Err(missing(ctx, kind, next..views.start));
        }
        if views.start < next {
            return Err(Error::invalid(
                path,
                "views",
                format!(
                    "views {}..{} overlap those of {} (chunks of two different counts: remove \
                     the stale files)",
                    views.start,
                    views.end,
                    found[i - 1].0.display()
                ),
            ));
        }
        next = views.end;
    }
    if next < ctx.n_views() {
        return Err(missing(ctx, kind, next..ctx.n_views()));
    }
    Ok(found)
}

fn missing(ctx: &Ctx<'_>, kind: Kind, views: Range<usize>) -> Error {
    Error::invalid(
        ctx.work,
        kind.name(),
        format!(
            "no {} work file holds views {}..{} yet: run --stage {} for every chunk first",
            kind.name(),
            views.start,
            views.end,
            kind.name()
        ),
    )
}

/// What `fit.bin` carries besides the arrays.
#[derive(Debug, Serialize, Deserialize)]
struct FitExtras {
    fit_report: FitReport,
    normal_report: Option<NormalsReport>,
    lobe: SpecularModel,
    steps: ParamSteps,
    #[serde(default)]
    specular_step_auto: Option<crate::specstep::SpecularStepChoice>,
    #[serde(default)]
    back_projection: crate::backproject::BackProjectReport,
}

fn fit_merged(
    ctx: &Ctx<'_>,
    stages: &mut Stages,
    progress: &dyn Progress,
) -> Result<PathBuf, Error> {
    let files = chunk_files(ctx, Kind::Unwrap)?;
    let rows = stages.run(progress, "merge", files.len() as u64, || {
        files
            .iter()
            .map(|(p, v)| {
                let r = read_rows(ctx, p, v.clone());
                progress.advance(1);
                r
            })
            .collect::<Result<Vec<_>, Error>>()
    })?;
    let u = Unwrapped::from_rows(ctx.capture, ctx.atlas.clone(), &ctx.setup.unwrap, rows);
    let fitted = fit_stage(
        FitStageInput {
            capture: ctx.capture,
            setup: &ctx.setup,
            atlas: &u.atlas,
            diffuse: u.diffuse,
            specular: u.specular,
            unfiltered: u.unfiltered,
            weight: u.weight,
        },
        ctx.params,
        stages,
        progress,
    )?;
    let o = &fitted.out;
    let mut w = Writer::new(&ctx.header(Kind::Fit, 0..ctx.n_views()));
    w.bits(&o.lit);
    w.f32s(&o.weight);
    w.bytes(&o.param_bytes);
    match &o.normal_bytes {
        Some(b) => {
            w.buf.push(1);
            w.bytes(b);
        }
        None => w.buf.push(0),
    }
    w.u64(o.normals.len() as u64);
    let flat: Vec<f64> = o.normals.iter().flat_map(|n| [n.x, n.y, n.z]).collect();
    w.f64s(&flat);
    let extras = FitExtras {
        fit_report: o.fit_report.clone(),
        normal_report: o.normal_report.clone(),
        lobe: o.decoded.lobe,
        steps: o.steps,
        specular_step_auto: o.specular_step_auto,
        back_projection: o.back_projection.clone(),
    };
    let json =
        serde_json::to_vec(&extras).map_err(|e| Error::encode(ctx.fit_file(), e.to_string()))?;
    w.bytes(&json);
    crate::io::write_atomic(&ctx.fit_file(), &w.buf)?;
    Ok(ctx.fit_file())
}

/// `fit.bin`, read back into what the fit stage had.
fn read_fit(ctx: &Ctx<'_>) -> Result<FitOutcome, Error> {
    let path = ctx.fit_file();
    let data = workfile::read(&path).map_err(|e| match e {
        Error::Io { cause, .. } if cause.kind() == std::io::ErrorKind::NotFound => Error::invalid(
            &path,
            "fit",
            "not there yet: run --stage fit after every unwrap chunk",
        ),
        e => e,
    })?;
    let mut r = Reader::open(&path, &data, &ctx.expected(Kind::Fit))?;
    let (nv, nt) = (ctx.n_views(), ctx.n_texels());
    let lit = r.bits(nv * nt, "lit")?;
    let weight = r.f32s(nv * nt, "weight")?;
    let param_bytes = r.bytes("parameters")?.to_vec();
    let normal_bytes = match r.u8("normal_map")? {
        0 => None,
        1 => Some(r.bytes("normal_map")?.to_vec()),
        b => return Err(Error::invalid(&path, "normal_map", format!("flag {b}"))),
    };
    let n_normals = r.u64("normals")?;
    if n_normals != 0 && n_normals != nt as u64 {
        return Err(Error::invalid(
            &path,
            "normals",
            format!("{n_normals} normals for {nt} texels"),
        ));
    }
    let flat = r.f64s(n_normals as usize * 3, "normals")?;
    let normals: Vec<Vector3<f64>> = flat
        .chunks_exact(3)
        .map(|c| Vector3::new(c[0], c[1], c[2]))
        .collect();
    let extras: FitExtras = serde_json::from_slice(r.bytes("extras")?)
        .map_err(|e| Error::invalid(&path, "extras", e.to_string()))?;
    r.finish()?;
    let surface_w = ctx.setup.surface_weights(&ctx.atlas, ctx.params);
    let decoded = decode_parameters(
        &ctx.atlas,
        ctx.params,
        &param_bytes,
        &surface_w,
        normals.clone(),
        extras.lobe,
    )?;
    Ok(FitOutcome {
        lit,
        weight,
        normal_bytes,
        normals,
        normal_report: extras.normal_report,
        back_projection: extras.back_projection,
        fit_report: extras.fit_report,
        steps: extras.steps,
        specular_step_auto: extras.specular_step_auto,
        param_bytes,
        decoded,
        surface_w,
    })
}

fn residual_chunk(
    ctx: &Ctx<'_>,
    chunk: Chunk,
    stages: &mut Stages,
    progress: &dyn Progress,
) -> Result<PathBuf, Error> {
    let views = chunk.views(ctx.n_views())?;
    let fit = stages.run(progress, "read fit", 1, || read_fit(ctx))?;
    let comps = stages.run(progress, "residual", views.len() as u64, || {
        model_prior_residual(
            &ModelPrior {
                capture: ctx.capture,
                mesh: &ctx.setup.mesh,
                atlas: &ctx.atlas,
                decoded: &fit.decoded,
                conds: &ctx.setup.conds,
                lit: &fit.lit,
                weight: &fit.weight,
                unwrap: &crate::build::residual_unwrap_params(ctx.params),
                // Each view of the chunk is solved once here: nothing to keep.
                operators: &wavetex_capture::ViewOperators::none(),
            },
            ctx.params.residual,
            views.clone(),
            progress,
        )
    })?;
    let mut w = Writer::new(&ctx.header(Kind::Residual, views));
    w.buf.push(comps.len() as u8);
    for c in &comps {
        w.rgbs(&c.data);
    }
    let path = ctx.work.join(chunk.file(Kind::Residual));
    crate::io::write_atomic(&path, &w.buf)?;
    Ok(path)
}

fn encode_merged(
    ctx: &Ctx<'_>,
    stages: &mut Stages,
    progress: &dyn Progress,
) -> Result<Outcome, Error> {
    let fit = stages.run(progress, "read fit", 1, || read_fit(ctx))?;
    let files = chunk_files(ctx, Kind::Residual)?;
    let (nv, nt) = (ctx.n_views(), ctx.n_texels());
    let n_comps = match ctx.params.residual {
        crate::ResidualMode::Separate => 2,
        crate::ResidualMode::Unfiltered => 1,
    };
    let mut residual: Vec<TexelViews> = (0..n_comps).map(|_| TexelViews::zeros(nv, nt)).collect();
    stages.run(
        progress,
        "merge",
        files.len() as u64,
        || -> Result<(), Error> {
            for (path, views) in &files {
                let data = workfile::read(path)?;
                let mut r = Reader::open(path, &data, &ctx.expected(Kind::Residual))?;
                let k = r.u8("components")?;
                if usize::from(k) != n_comps {
                    return Err(Error::invalid(
                        path,
                        "components",
                        format!("{k} residual components, this build codes {n_comps}"),
                    ));
                }
                for comp in residual.iter_mut() {
                    let values = r.rgbs(views.len() * nt, "residual")?;
                    comp.data[views.start * nt..views.end * nt].copy_from_slice(&values);
                }
                r.finish()?;
                progress.advance(1);
            }
            Ok(())
        },
    )?;
    let (bytes, _model, report) = finish(
        FinishInput {
            capture: ctx.capture,
            setup: &ctx.setup,
            atlas: &ctx.atlas,
            fit: &fit,
            residual: std::borrow::Cow::Owned(residual),
        },
        ctx.params,
        stages,
        progress,
    )?;
    Ok(Outcome::Model {
        bytes,
        report: Box::new(report),
    })
}
