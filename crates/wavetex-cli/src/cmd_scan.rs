//! Geometry acquisition commands (all work in `wavetex_scan`; this module parses and prints):
//! `wavetex scan align SCANS_DIR -o aligned.json`, `wavetex scan merge SCANS_DIR --poses
//! aligned.json -o mesh.ply`, `wavetex mesh simplify IN -o OUT --faces N` and
//! `wavetex calibrate calib.json -o camera.json`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use wavetex_scan::align::{aligned_file, AlignParams};
use wavetex_scan::calibrate::{calibrate, undistort_image, CalibParams};
use wavetex_scan::io::{write_atomic, ScansFile};

/// `wavetex scan ...`.
#[derive(Debug, Subcommand)]
pub enum ScanCommand {
    /// Align range scans (ICP from each scan's guess, then all overlapping pairs jointly) and
    /// write scans.json's schema with `sensor_to_world` and per-scan residuals.
    Align(AlignArgs),
    /// Fuse aligned scans into one watertight mesh (TSDF + marching tetrahedra), written as PLY.
    Merge(MergeArgs),
    /// Cameras of a capture's views from the aligned scans, the colour camera's calibration and
    /// its mount on the range sensor (the paper's section 2.4): writes capture.json with every
    /// `views[i].camera` filled in from the view's `turntable_deg`.
    Cameras(CamerasArgs),
}

/// `wavetex scan cameras`.
#[derive(Debug, Args)]
pub struct CamerasArgs {
    /// Aligned scans: the output of `wavetex scan align` (scans.json's schema with
    /// `sensor_to_world` filled in).
    pub aligned: PathBuf,
    /// The colour camera's calibration: the output of `wavetex calibrate` (its fx, fy, cx, cy,
    /// width and height become every view's intrinsics).
    #[arg(long)]
    pub calibration: PathBuf,
    /// The colour camera's pose relative to the range sensor: a JSON file
    /// `{"camera_from_sensor": [[r00, r01, r02, tx], ..., [0, 0, 0, 1]]}` (row-major, rigid,
    /// sensor coordinates to camera coordinates; docs/GEOMETRY.md says how to measure it).
    #[arg(long)]
    pub mount: PathBuf,
    /// The capture whose views get cameras (a folder holding capture.json, or the file); every
    /// view needs its `turntable_deg`, in the scans' turntable readings.
    #[arg(long)]
    pub capture: PathBuf,
    /// Output capture.json: the input with each `views[i].camera` replaced, all else as read.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Accept a calibration with lens distortion: the capture's photographs are then undistorted
    /// with it already (`wavetex calibrate --undistort`, or `calibrate::undistort_image`), as
    /// capture cameras have none.
    #[arg(long)]
    pub undistorted: bool,
}

/// `wavetex mesh ...`.
#[derive(Debug, Subcommand)]
pub enum MeshCommand {
    /// Simplify a mesh to about N triangles (quadric-error edge collapse, meshoptimizer):
    /// topology kept, open borders locked, vertices kept on the input surface.
    Simplify(SimplifyArgs),
}

/// `wavetex mesh simplify`.
#[derive(Debug, Args)]
pub struct SimplifyArgs {
    /// Input mesh (OBJ or PLY).
    pub input: PathBuf,
    /// Output mesh: OBJ when the name ends in .obj, otherwise binary PLY.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Target number of triangles.
    #[arg(long, default_value_t = wavetex_scan::simplify::SimplifyParams::default().faces)]
    pub faces: usize,
    /// Let open-border vertices move (by default they stay, keeping an open mesh's outline).
    #[arg(long)]
    pub free_border: bool,
}

pub fn mesh_run(cmd: MeshCommand) -> anyhow::Result<()> {
    match cmd {
        MeshCommand::Simplify(a) => simplify_cmd(a),
    }
}

fn simplify_cmd(a: SimplifyArgs) -> anyhow::Result<()> {
    use wavetex_scan::simplify::{simplify, SimplifyParams};
    let input = wavetex_geometry::Mesh::load(&a.input)?;
    let mesh = wavetex_scan::merge::TriMesh {
        positions: input.positions.clone(),
        triangles: input.triangles.clone(),
    };
    let params = SimplifyParams {
        faces: a.faces,
        lock_border: !a.free_border,
        ..SimplifyParams::default()
    };
    let out = simplify(&mesh, &params, &a.input)?;
    let is_obj = a
        .output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    if is_obj {
        let m = wavetex_geometry::Mesh::from_triangles(
            out.mesh.positions.clone(),
            out.mesh.triangles.clone(),
        )
        .with_context(|| format!("{}: simplified mesh", a.input.display()))?;
        wavetex::io::write_obj_atomic(&a.output, &m)?;
    } else {
        wavetex_scan::io::write_ply_mesh(&a.output, &out.mesh.positions, &out.mesh.triangles)?;
    }
    println!(
        "{} -> {} triangles ({} vertices, {} boundary edges, {} edges not shared by exactly two triangles, error {:.5}) -> {}",
        mesh.triangles.len(),
        out.mesh.triangles.len(),
        out.mesh.positions.len(),
        out.mesh.boundary_edges(),
        out.mesh.open_edges(),
        out.error,
        a.output.display()
    );
    Ok(())
}

/// `wavetex scan merge`.
#[derive(Debug, Args)]
pub struct MergeArgs {
    /// Scan folder (holding scans.json) or the scans.json file.
    pub scans: PathBuf,
    /// Aligned poses (the output of `wavetex scan align`).
    #[arg(long)]
    pub poses: PathBuf,
    /// Output mesh (binary PLY).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Voxel size in scene units (default: the sensor's pixel footprint at the median depth).
    #[arg(long)]
    pub voxel: Option<f64>,
}

/// `wavetex scan align`.
#[derive(Debug, Args)]
pub struct AlignArgs {
    /// Scan folder (holding scans.json) or the scans.json file.
    pub scans: PathBuf,
    /// Output JSON (scans.json's schema).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Points sampled per scan as correspondence sources.
    #[arg(long, default_value_t = AlignParams::default().samples_per_scan)]
    pub samples: usize,
    /// Exit with an error when a scan did not converge (default: warn and keep its guess).
    #[arg(long)]
    pub strict: bool,
}

/// `wavetex calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Calibration set (calib.json: checkerboard and image list).
    pub calib: PathBuf,
    /// Output camera JSON (intrinsics, distortion, RMSE, per-image results).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also write each calibration image undistorted (same fx, fy, cx, cy) into this folder.
    #[arg(long)]
    pub undistort: Option<PathBuf>,
    /// Hold the tangential distortion (p1, p2) at 0, for a lens known to have none (they trade
    /// off against the principal point).
    #[arg(long)]
    pub no_tangential: bool,
}

fn scans_json(p: &Path) -> PathBuf {
    if p.is_dir() {
        p.join("scans.json")
    } else {
        p.to_path_buf()
    }
}

pub fn run(cmd: ScanCommand) -> anyhow::Result<()> {
    match cmd {
        ScanCommand::Align(a) => align_cmd(a),
        ScanCommand::Merge(a) => merge_cmd(a),
        ScanCommand::Cameras(a) => cameras_cmd(a),
    }
}

/// The aligned poses (`sensor_to_world`) and turntable readings of an aligned scans file, each
/// missing or invalid pose an error naming its field.
fn aligned_poses(
    path: &Path,
    aligned: &ScansFile,
) -> anyhow::Result<(Vec<nalgebra::Isometry3<f64>>, Vec<f64>)> {
    let mut poses = Vec::with_capacity(aligned.scans.len());
    for (k, e) in aligned.scans.iter().enumerate() {
        let m = e.sensor_to_world.with_context(|| {
            format!(
                "{}: scans[{k}].sensor_to_world missing (run `wavetex scan align`)",
                path.display()
            )
        })?;
        let p = wavetex_scan::io::matrix_to_isometry(&m).map_err(|msg| {
            anyhow::anyhow!("{}: scans[{k}].sensor_to_world: {msg}", path.display())
        })?;
        if e.residual.as_ref().is_some_and(|r| !r.converged) {
            eprintln!(
                "warning: scan {k} ({}) did not converge in the alignment; its guess is used",
                e.file
            );
        }
        poses.push(p);
    }
    Ok((
        poses,
        aligned.scans.iter().map(|e| e.turntable_deg).collect(),
    ))
}

/// A JSON file's value, errors naming the file.
fn read_json(path: &Path) -> anyhow::Result<serde_json::Value> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_slice(&bytes).with_context(|| format!("{}: not valid JSON", path.display()))
}

fn cameras_cmd(a: CamerasArgs) -> anyhow::Result<()> {
    let aligned = ScansFile::load(&a.aligned)?;
    let (poses, degs) = aligned_poses(&a.aligned, &aligned)?;
    let cal: wavetex_scan::calibrate::Calibration =
        serde_json::from_value(read_json(&a.calibration)?).with_context(|| {
            format!(
                "{}: not a calibration (the output of `wavetex calibrate`)",
                a.calibration.display()
            )
        })?;
    let intr = cal.camera;
    let distorted = [intr.k1, intr.k2, intr.p1, intr.p2]
        .iter()
        .any(|&v| v != 0.0);
    if distorted && !a.undistorted {
        anyhow::bail!(
            "{}: the camera has lens distortion (k1 {}, k2 {}, p1 {}, p2 {}) and capture cameras have \
             none: undistort the capture's photographs with this calibration (`wavetex calibrate \
             --undistort`) and pass --undistorted",
            a.calibration.display(),
            intr.k1,
            intr.k2,
            intr.p1,
            intr.p2
        );
    }
    let mount = read_json(&a.mount)?;
    let m: [[f64; 4]; 4] = serde_json::from_value(
        mount
            .get("camera_from_sensor")
            .cloned()
            .with_context(|| format!("{}: camera_from_sensor missing", a.mount.display()))?,
    )
    .with_context(|| {
        format!(
            "{}: camera_from_sensor: a 4 x 4 array of numbers",
            a.mount.display()
        )
    })?;
    let camera_from_sensor = wavetex_scan::io::matrix_to_isometry(&m)
        .map_err(|msg| anyhow::anyhow!("{}: camera_from_sensor: {msg}", a.mount.display()))?;
    let capture_json = wavetex::eval::capture_json(&a.capture);
    let mut capture = read_json(&capture_json)?;
    let views = capture
        .get_mut("views")
        .and_then(|v| v.as_array_mut())
        .with_context(|| format!("{}: views[] missing", capture_json.display()))?;
    let mut view_degs = Vec::with_capacity(views.len());
    for (i, v) in views.iter().enumerate() {
        let d = v
            .get("turntable_deg")
            .and_then(serde_json::Value::as_f64)
            .filter(|d| d.is_finite())
            .with_context(|| {
                format!(
                    "{}: views[{i}].turntable_deg: a finite number is needed to place the view's camera",
                    capture_json.display()
                )
            })?;
        view_degs.push(d);
    }
    let cams = wavetex_scan::relate::capture_cameras(
        &poses,
        &degs,
        &camera_from_sensor,
        &intr,
        &view_degs,
    )?;
    for (v, c) in views.iter_mut().zip(&cams) {
        v["camera"] = serde_json::json!({
            "width": c.width,
            "height": c.height,
            "fx": c.fx,
            "fy": c.fy,
            "cx": c.cx,
            "cy": c.cy,
            "world_to_camera": wavetex_scan::io::isometry_to_matrix(&c.world_to_camera),
        });
    }
    let n = cams.len();
    write_atomic(&a.output, &serde_json::to_vec_pretty(&capture)?)?;
    println!(
        "{n} view cameras ({}x{}, fx {:.2}) from {} aligned scans -> {}",
        intr.width,
        intr.height,
        intr.fx,
        poses.len(),
        a.output.display()
    );
    Ok(())
}

fn align_cmd(a: AlignArgs) -> anyhow::Result<()> {
    let path = scans_json(&a.scans);
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let file = ScansFile::load(&path)?;
    let scans = file.load_scans(&dir)?;
    let params = AlignParams {
        samples_per_scan: a.samples,
        ..AlignParams::default()
    };
    let result = wavetex_scan::align(&scans, &params)?;
    for (k, s) in result.scans.iter().enumerate() {
        println!(
            "scan {k:3} {}: rms {:.5}, inliers {:.0}%, moved {:.3} deg / {:.4}, {}",
            file.scans[k].file,
            s.rms,
            100.0 * s.inlier_fraction,
            s.moved_deg,
            s.moved,
            if s.converged { "ok" } else { "NOT CONVERGED" }
        );
    }
    for w in &result.warnings {
        eprintln!("warning: {w}");
    }
    let out = aligned_file(&file, &result);
    let bytes = serde_json::to_vec_pretty(&out)?;
    write_atomic(&a.output, &bytes)?;
    println!(
        "{} scans aligned in {} iterations -> {}",
        result.scans.iter().filter(|s| s.converged).count(),
        result.iterations,
        a.output.display()
    );
    if a.strict && !result.warnings.is_empty() {
        anyhow::bail!("{} scan(s) did not converge", result.warnings.len());
    }
    Ok(())
}

fn merge_cmd(a: MergeArgs) -> anyhow::Result<()> {
    use wavetex_scan::merge::{merge, pixel_footprint, MergeParams};
    let path = scans_json(&a.scans);
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let file = ScansFile::load(&path)?;
    let scans = file.load_scans(&dir)?;
    let aligned = ScansFile::load(&a.poses)?;
    if aligned.scans.len() != scans.len() {
        anyhow::bail!(
            "{}: {} scans, but {} lists {}",
            a.poses.display(),
            aligned.scans.len(),
            path.display(),
            scans.len()
        );
    }
    let (poses, _) = aligned_poses(&a.poses, &aligned)?;
    let params = MergeParams {
        voxel: a.voxel.unwrap_or(0.0),
        ..MergeParams::default()
    };
    let mesh = merge(
        &scans,
        &poses,
        &file.sensor,
        pixel_footprint(&scans, &file.sensor),
        &params,
    )?;
    wavetex_scan::io::write_ply_mesh(&a.output, &mesh.positions, &mesh.triangles)?;
    println!(
        "{} vertices, {} triangles ({} open edges) -> {}",
        mesh.positions.len(),
        mesh.triangles.len(),
        mesh.open_edges(),
        a.output.display()
    );
    Ok(())
}

pub fn calibrate_cmd(a: CalibrateArgs) -> anyhow::Result<()> {
    let params = CalibParams {
        tangential: !a.no_tangential,
        ..CalibParams::default()
    };
    let cal = calibrate(&a.calib, &params)?;
    for w in &cal.warnings {
        eprintln!("warning: {w}");
    }
    let c = &cal.camera;
    println!(
        "fx {:.3} fy {:.3} cx {:.3} cy {:.3} k1 {:.5} k2 {:.5} p1 {:.6} p2 {:.6}",
        c.fx, c.fy, c.cx, c.cy, c.k1, c.k2, c.p1, c.p2
    );
    println!(
        "reprojection RMSE {:.4} px over {} of {} images",
        cal.rmse_px,
        cal.images.iter().filter(|i| i.found).count(),
        cal.images.len()
    );
    write_atomic(&a.output, &serde_json::to_vec_pretty(&cal)?)?;
    if let Some(out) = &a.undistort {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let dir = a.calib.parent().map(Path::to_path_buf).unwrap_or_default();
        for im in &cal.images {
            let src = dir.join(&im.file);
            let img = image::open(&src).with_context(|| format!("reading {}", src.display()))?;
            let name = Path::new(&im.file)
                .file_name()
                .context("image path has no file name")?;
            let dst = out.join(name);
            let mut bytes = Vec::new();
            undistort_image(&img, c)
                .write_to(
                    &mut std::io::Cursor::new(&mut bytes),
                    image::ImageFormat::Png,
                )
                .with_context(|| format!("encoding {}", dst.display()))?;
            write_atomic(&dst, &bytes)?;
        }
        println!("undistorted images -> {}", out.display());
    }
    println!("camera -> {}", a.output.display());
    Ok(())
}
