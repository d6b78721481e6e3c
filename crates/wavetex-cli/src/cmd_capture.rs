//! `wavetex capture check DIR [--json] [--dump OUT] [--patch-size N] [--allow-outside-paths]`:
//! validates a capture (every check `build` makes, `wavetex_capture::checks`), unwraps it onto
//! the atlas and prints a summary and the warnings (text, or one JSON object with `--json`).
//! All the work is in `wavetex_capture` (`summary`, `dump`); this module only formats. Also the
//! capture-reading options every command that reads a capture takes ([`ReadArgs`]), and
//! `wavetex capture import`: camera poses of COLMAP (text or binary model), Agisoft Metashape
//! (cameras XML) or nerfstudio / instant-ngp (`transforms.json`) to a `capture.json` (the work
//! is in `wavetex_capture::import`).

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{ArgGroup, Args, Subcommand, ValueEnum};
use wavetex_capture::import::{
    directional_light, import, metashape, point_light, ImportParams, LightFrame, Pairing,
    PoseSource,
};
use wavetex_capture::mask::object_masks;
use wavetex_capture::roundtrip::round_trip;
use wavetex_capture::{dump, summary, unwrap, Capture, ReadParams, UnwrapParams, Warning};

/// How a capture is read (flattened into every command that reads one).
#[derive(Debug, Clone, Args)]
pub struct ReadArgs {
    /// Read images, masks, the white reference and the mesh also from outside the capture
    /// folder (after resolving symlinks); refused by default.
    #[arg(long)]
    pub allow_outside_paths: bool,
}

impl ReadArgs {
    /// The capture-reading options these arguments select.
    pub fn params(&self) -> ReadParams {
        ReadParams {
            allow_outside_paths: self.allow_outside_paths,
            ..ReadParams::default()
        }
    }
}

/// Prints the warnings of a capture to stderr, one line each, naming its `capture.json`.
pub fn print_warnings(capture: &Path, warnings: &[Warning]) {
    let file = wavetex::eval::capture_json(capture);
    for w in warnings {
        eprintln!("warning: {}: {w}", file.display());
    }
}

/// Views written by `--dump`.
const DUMP_VIEWS: usize = 3;

#[derive(Debug, Subcommand)]
pub enum CaptureCommand {
    /// Validate a capture and print a summary.
    Check {
        /// Capture folder (holding capture.json).
        dir: PathBuf,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
        /// Write unwrapped atlases and re-renderings of a few views as PNGs here.
        #[arg(long)]
        dump: Option<PathBuf>,
        /// Force one patch size (texels per square side) for every triangle pair.
        #[arg(long, value_parser = clap::value_parser!(u32).range(2..=256))]
        patch_size: Option<u32>,
        #[command(flatten)]
        read: ReadArgs,
    },
    /// Write a capture.json from the camera poses of COLMAP, Metashape or nerfstudio /
    /// instant-ngp.
    Import(Box<ImportArgs>),
}

/// The frame of `--light-position` / `--light-direction`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LightFrameArg {
    /// World coordinates (the mesh's frame): one light for every view.
    World,
    /// Camera coordinates (OpenCV axes: x right, y down, z forward): a light moving with the
    /// camera, as on a turntable where the object turns.
    Camera,
}

/// `wavetex capture import`.
#[derive(Debug, Args)]
#[command(group(ArgGroup::new("source").required(true).args(["transforms", "colmap", "metashape"])))]
#[command(group(ArgGroup::new("light").required(true).args(["light_position", "light_direction"])))]
#[command(group(ArgGroup::new("pair").required(true).multiple(true).args(["filtered_dir", "filtered_rename"])))]
#[command(group(ArgGroup::new("gain").required(true).args(["white_unfiltered", "filtered_gain"])))]
pub struct ImportArgs {
    /// nerfstudio / instant-ngp transforms.json (OpenGL camera-to-world per frame).
    #[arg(long, value_name = "FILE")]
    pub transforms: Option<PathBuf>,
    /// COLMAP model folder: cameras.txt and images.txt, or, when those are absent,
    /// cameras.bin and images.bin.
    #[arg(long, value_name = "DIR")]
    pub colmap: Option<PathBuf>,
    /// Agisoft Metashape cameras XML (File > Export > Export Cameras); disabled and unaligned
    /// cameras are skipped with a warning.
    #[arg(long, value_name = "FILE")]
    pub metashape: Option<PathBuf>,
    /// Folder of the images, with --colmap (default: the first of DIR/images, DIR/../images,
    /// DIR/../../images that exists) or --metashape (default: FILE's folder's images/ when it
    /// exists, else FILE's folder; camera labels are tried as they are, then with .png .jpg
    /// .jpeg .tif .tiff .exr appended).
    #[arg(long, value_name = "DIR", conflicts_with = "transforms")]
    pub images: Option<PathBuf>,
    /// Object mesh (OBJ or PLY) in the frame of the poses.
    #[arg(long, value_name = "FILE")]
    pub mesh: PathBuf,
    /// Point light position X,Y,Z (frame: --light-frame).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_triple, allow_hyphen_values = true)]
    pub light_position: Option<[f64; 3]>,
    /// Directional light: direction X,Y,Z toward the light (frame: --light-frame).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_triple, allow_hyphen_values = true)]
    pub light_direction: Option<[f64; 3]>,
    /// Light intensity R,G,B (or one number for all three).
    #[arg(long, value_name = "R,G,B", value_parser = parse_triple, default_value = "1")]
    pub light_intensity: [f64; 3],
    /// Frame of the light's position or direction.
    #[arg(long, value_enum, default_value_t = LightFrameArg::World)]
    pub light_frame: LightFrameArg,
    /// Folder of the filtered (cross-polarized) images, named as the unfiltered ones.
    #[arg(long, value_name = "DIR")]
    pub filtered_dir: Option<PathBuf>,
    /// File-name rule FROM=TO: the filtered image's name is the unfiltered one's with its last
    /// FROM replaced by TO (e.g. `_u=_f`); combines with --filtered-dir.
    #[arg(long, value_name = "FROM=TO", value_parser = parse_rename)]
    pub filtered_rename: Option<(String, String)>,
    /// White-reference image without filters (with --white-filtered).
    #[arg(long, value_name = "FILE", requires = "white_filtered")]
    pub white_unfiltered: Option<PathBuf>,
    /// White-reference image through the filters.
    #[arg(long, value_name = "FILE", requires = "white_unfiltered")]
    pub white_filtered: Option<PathBuf>,
    /// Diffuse gain R,G,B instead of a white reference.
    #[arg(long, value_name = "R,G,B", value_parser = parse_triple)]
    pub filtered_gain: Option<[f64; 3]>,
    /// Pixel encoding of the integer images.
    #[arg(long, value_parser = ["srgb", "linear"], default_value = "srgb")]
    pub encoding: String,
    /// Copy the mesh and images into the capture folder (default: capture.json names them by
    /// relative paths).
    #[arg(long)]
    pub copy: bool,
    /// Capture folder to write capture.json into (created if missing).
    #[arg(short, long, value_name = "CAPTURE_DIR")]
    pub out: PathBuf,
    #[command(flatten)]
    pub read: ReadArgs,
}

/// `X,Y,Z` (or one number for all three) as three finite numbers.
fn parse_triple(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("{t:?} is not a finite number"))
        })
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x] => Ok([*x; 3]),
        [x, y, z] => Ok([*x, *y, *z]),
        _ => Err(format!(
            "expected 3 comma-separated numbers, got {}",
            v.len()
        )),
    }
}

/// `FROM=TO` with a non-empty FROM.
fn parse_rename(s: &str) -> Result<(String, String), String> {
    match s.split_once('=') {
        Some((from, to)) if !from.is_empty() => Ok((from.into(), to.into())),
        _ => Err("expected FROM=TO with a non-empty FROM".into()),
    }
}

fn import_cmd(a: ImportArgs) -> anyhow::Result<()> {
    let source = match (a.transforms, a.colmap, a.metashape) {
        (Some(t), _, _) => PoseSource::Transforms(t),
        (None, None, Some(file)) => {
            let images = a.images.unwrap_or_else(|| metashape::default_images(&file));
            PoseSource::Metashape { file, images }
        }
        (None, Some(model), _) => {
            let images = match a.images {
                Some(i) => i,
                None => ["images", "../images", "../../images"]
                    .iter()
                    .map(|r| model.join(r))
                    .find(|p| p.is_dir())
                    .ok_or_else(|| {
                        anyhow::anyhow!(
                            "{}: no images folder found beside the model (images, ../images, \
                             ../../images); give --images DIR",
                            model.display()
                        )
                    })?,
            };
            PoseSource::Colmap { model, images }
        }
        (None, None, None) => {
            anyhow::bail!("give --transforms FILE, --colmap DIR or --metashape FILE")
        }
    };
    let light = match (a.light_position, a.light_direction) {
        (Some(p), _) => point_light(p, a.light_intensity),
        (None, Some(d)) => directional_light(d, a.light_intensity)
            .ok_or_else(|| anyhow::anyhow!("--light-direction: zero direction"))?,
        (None, None) => anyhow::bail!("give --light-position X,Y,Z or --light-direction X,Y,Z"),
    };
    if a.light_intensity.iter().any(|&x| x < 0.0) {
        anyhow::bail!("--light-intensity: must not be negative");
    }
    if let Some(g) = a.filtered_gain {
        if g.iter().any(|&x| x <= 0.0) {
            anyhow::bail!("--filtered-gain: must be positive");
        }
    }
    let params = ImportParams {
        mesh: Some(a.mesh),
        light: Some(light),
        light_frame: match a.light_frame {
            LightFrameArg::World => LightFrame::World,
            LightFrameArg::Camera => LightFrame::Camera,
        },
        pairing: Pairing {
            filtered_dir: a.filtered_dir,
            rename: a.filtered_rename,
        },
        white_reference: a.white_unfiltered.zip(a.white_filtered),
        filtered_gain: a.filtered_gain,
        encoding: a.encoding,
        copy_files: a.copy,
        allow_outside_paths: a.read.allow_outside_paths,
    };
    let got = import(&source, &a.out, &params)?;
    for s in &got.skipped {
        eprintln!("warning: {s}");
    }
    print_warnings(&got.capture_json, &got.capture.warnings);
    println!(
        "wrote {} ({} views{})",
        got.capture_json.display(),
        got.capture.views.len(),
        if got.copied.is_empty() {
            String::new()
        } else {
            format!(", {} files copied", got.copied.len())
        }
    );
    Ok(())
}

pub fn run(cmd: CaptureCommand) -> anyhow::Result<()> {
    match cmd {
        CaptureCommand::Import(a) => import_cmd(*a),
        CaptureCommand::Check {
            dir,
            json,
            dump: dump_dir,
            patch_size,
            read,
        } => {
            let capture = Capture::open_with(&dir, &read.params())?;
            if !json {
                print_warnings(&dir, &capture.warnings);
            }
            // The atlas settings of `build` (and `fit`), so the counts agree with theirs.
            let build = wavetex::BuildParams {
                patch_size,
                ..wavetex::BuildParams::default()
            };
            let params: UnwrapParams = wavetex::build::unwrap_params(&build);
            let unwrapped = unwrap(&capture, &params)?;
            let masks = object_masks(&capture)?;
            let rt = round_trip(&capture, &unwrapped, &masks)?;
            let s = summary::summarize(&capture, &unwrapped, rt.mean_object_pixels);
            // A model's atlas is built on the mesh as the file codes it (positions quantized,
            // refined where `--mesh-refine auto` refines it), whose triangle footprints, and so
            // patch sizes, can differ: the texel count that `build`, `fit` and `inspect` report.
            let coded = wavetex::build::model_mesh(
                &capture,
                &build,
                wavetex::build::auto_mesh_bits(&capture),
            )?;
            let model_texels =
                wavetex_geometry::Atlas::build(&coded.mesh, &capture.cameras(), &params.atlas)
                    .texel_count;
            if json {
                let mut v = serde_json::to_value(&s)?;
                if let Some(o) = v.as_object_mut() {
                    o.insert("model_texels".into(), model_texels.into());
                    o.insert("round_trip_rmse_srgb8".into(), rt.rmse_srgb8.into());
                    o.insert("warnings".into(), serde_json::to_value(&capture.warnings)?);
                }
                println!("{}", serde_json::to_string(&v)?);
            } else {
                println!("{s}");
                println!(
                    "texels (model)              {model_texels} (the atlas on the mesh as a \
                     model file codes it: what build, fit and inspect count)"
                );
                println!(
                    "round-trip RMSE             {:.3} (8-bit sRGB, object pixels)",
                    rt.rmse_srgb8
                );
            }
            if let Some(out) = dump_dir {
                wavetex::io::clean_stale_temps(&out)?;
                let files = dump::dump(&capture, &unwrapped, &out, DUMP_VIEWS)
                    .with_context(|| format!("writing dump to {}", out.display()))?;
                if !json {
                    println!("wrote {} files to {}", files.len(), out.display());
                }
            }
            Ok(())
        }
    }
}
