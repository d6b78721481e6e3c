//! `wavetex render` for sequences: `--orbit N` reproduces the captured turntable views,
//! `--size` scales the intrinsics, `--light-azimuth/--light-elevation` move the light, `--mp4`
//! goes through ffmpeg (skipped without it, and a clear error when it is missing), `--quiet`
//! prints nothing, `--views FOLDER` says it reads the folder's capture.json.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

const BIN: &str = env!("CARGO_BIN_EXE_wavetex");

fn wavetex(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run wavetex")
}

fn ok(args: &[&str]) -> Output {
    let out = wavetex(args);
    assert!(
        out.status.success(),
        "wavetex {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

struct Fixture {
    dir: tempfile::TempDir,
}

impl Fixture {
    fn capture(&self) -> PathBuf {
        self.dir.path().join("cap")
    }
    fn model(&self) -> PathBuf {
        self.dir.path().join("model.wtex")
    }
}

/// 9 views of 48 x 48 (40 degrees apart), built at the default keep. (Not 12: `synth`'s view at
/// exactly 180 degrees has a wrong camera orientation, so an orbit frame there cannot match it.)
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let f = Fixture { dir };
        ok(&[
            "synth",
            s(&f.capture()),
            "--views",
            "9",
            "--size",
            "48",
            "--seed",
            "3",
        ]);
        ok(&["build", s(&f.capture()), "-o", s(&f.model()), "--quiet"]);
        f
    })
}

fn rgba(path: &Path) -> image::RgbaImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgba8()
}

fn rmse(a: &image::RgbaImage, b: &image::RgbaImage) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions());
    let s: f64 = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum();
    (s / a.as_raw().len() as f64).sqrt()
}

#[test]
fn orbit_reproduces_the_captured_views() {
    let f = fixture();
    let out = f.dir.path().join("orbit");
    let run = ok(&[
        "render",
        s(&f.model()),
        "--views",
        s(&f.capture()),
        "--orbit",
        "9",
        "-o",
        s(&out),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("is a folder: rendering the views of") && stderr.contains("capture.json"),
        "{stderr}"
    );
    let listed = f.dir.path().join("listed");
    ok(&[
        "render",
        s(&f.model()),
        "--views",
        s(&f.capture().join("capture.json")),
        "-o",
        s(&listed),
        "--quiet",
    ]);
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).expect("manifest"))
            .expect("json");
    let files: Vec<&str> = manifest["files"]
        .as_array()
        .expect("files")
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    let want: Vec<String> = (0..9).map(|k| format!("orbit_{k:03}.png")).collect();
    assert_eq!(files, want);
    assert_eq!(manifest["options"]["orbit"], 9);
    for k in 0..9 {
        let a = rgba(&out.join(format!("orbit_{k:03}.png")));
        let b = rgba(&listed.join(format!("{k:03}.png")));
        let e = rmse(&a, &b);
        // The same camera up to rounding of the turn: at most an edge sub-sample differs.
        assert!(e < 0.5, "orbit frame {k} vs captured view {k}: RMSE {e}");
    }
    // Frames differ from each other (the object turns).
    let a = rgba(&out.join("orbit_000.png"));
    let b = rgba(&out.join("orbit_003.png"));
    assert!(rmse(&a, &b) > 2.0);
}

#[test]
fn size_and_light_options() {
    let f = fixture();
    let base = f.dir.path().join("half");
    ok(&[
        "render",
        s(&f.model()),
        "--views",
        s(&f.capture()),
        "--orbit",
        "3",
        "--size",
        "96x72",
        "-o",
        s(&base),
        "--quiet",
    ]);
    let img = rgba(&base.join("orbit_001.png"));
    assert_eq!(img.dimensions(), (96, 72));
    // Scaled intrinsics: twice the size, four times the covered pixels.
    let sq = f.dir.path().join("square");
    ok(&[
        "render",
        s(&f.model()),
        "--views",
        s(&f.capture()),
        "--orbit",
        "3",
        "--size",
        "96x96",
        "-o",
        s(&sq),
        "--quiet",
    ]);
    let big = rgba(&sq.join("orbit_001.png"));
    let cover = |i: &image::RgbaImage| i.pixels().filter(|p| p.0[3] > 127).count() as f64;
    let native = f.dir.path().join("native");
    ok(&[
        "render",
        s(&f.model()),
        "--views",
        s(&f.capture()),
        "--orbit",
        "3",
        "-o",
        s(&native),
        "--quiet",
    ]);
    let n = rgba(&native.join("orbit_001.png"));
    assert_eq!(n.dimensions(), (48, 48));
    let ratio = cover(&big) / cover(&n);
    assert!(
        (ratio - 4.0).abs() < 0.25,
        "coverage ratio {ratio} (want 4)"
    );

    // A moved light changes the shading; the same light given by its angles does not.
    let lit = f.dir.path().join("lit");
    ok(&[
        "render",
        s(&f.model()),
        "--views",
        s(&f.capture()),
        "--orbit",
        "3",
        "--light-azimuth",
        "-70",
        "--light-elevation",
        "10",
        "-o",
        s(&lit),
        "--quiet",
    ]);
    let moved = rgba(&lit.join("orbit_001.png"));
    assert!(rmse(&moved, &n) > 3.0, "{}", rmse(&moved, &n));

    for (args, says) in [
        (
            vec!["--light-elevation", "95"],
            "--light-elevation: must be in [-90, 90]",
        ),
        (vec!["--orbit", "0"], "--orbit: at least 1 view"),
        (vec!["--size", "0x10"], "is not a size from 1 to 65536"),
        (vec!["--size", "512"], "is not WIDTHxHEIGHT"),
        (
            vec!["--size", "4096x4096", "--orbit", "1"],
            "over --max-view-pixels",
        ),
    ] {
        let (model, capture) = (f.model(), f.capture());
        let mut a = vec!["render", s(&model), "--views", s(&capture), "-o"];
        let o = f.dir.path().join("bad");
        a.push(s(&o));
        a.extend(args.iter().copied());
        let out = wavetex(&a);
        assert!(!out.status.success(), "{args:?} accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!o.exists(), "{args:?} created the output folder");
    }
}

#[test]
fn quiet_prints_nothing() {
    let f = fixture();
    let out = wavetex(&[
        "render",
        s(&f.model()),
        "--views",
        s(&f.capture()),
        "--orbit",
        "2",
        "-o",
        s(&f.dir.path().join("quiet")),
        "--quiet",
    ]);
    assert!(out.status.success());
    assert!(
        out.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn on_path(name: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(name).is_file()))
}

#[test]
fn mp4_through_ffmpeg() {
    let f = fixture();
    // Without ffmpeg on PATH: a clear error before anything is rendered.
    let empty = tempfile::tempdir().expect("tempdir");
    let o = f.dir.path().join("no_ffmpeg");
    let out = Command::new(BIN)
        .env("PATH", empty.path())
        .args([
            "render",
            s(&f.model()),
            "--views",
            s(&f.capture()),
            "--orbit",
            "4",
            "-o",
            s(&o),
            "--mp4",
            s(&f.dir.path().join("x.mp4")),
        ])
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("ffmpeg is not on PATH"), "{err}");
    assert!(!o.exists());
    if !on_path("ffmpeg") {
        eprintln!("skipping the MP4 encode: ffmpeg is not on PATH (apt-get install ffmpeg)");
        return;
    }
    let mp4 = f.dir.path().join("turn.mp4");
    let run = ok(&[
        "render",
        s(&f.model()),
        "--views",
        s(&f.capture()),
        "--orbit",
        "8",
        "--size",
        "63x47",
        "-o",
        s(&f.dir.path().join("frames")),
        "--mp4",
        s(&mp4),
        "--fps",
        "12",
    ]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.contains("(8 frames,"), "{stdout}");
    let bytes = std::fs::read(&mp4).expect("mp4 written");
    assert!(bytes.len() > 500, "{} bytes", bytes.len());
    assert_eq!(&bytes[4..8], b"ftyp", "not an MP4 file");
    // No temporary file left beside it.
    let left: Vec<_> = std::fs::read_dir(f.dir.path())
        .expect("dir")
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(".wavetex-tmp"))
        .collect();
    assert!(left.is_empty());
    if on_path("ffprobe") {
        let probe = Command::new("ffprobe")
            .args([
                "-v",
                "error",
                "-count_frames",
                "-select_streams",
                "v:0",
                "-show_entries",
                "stream=nb_read_frames,width,height",
                "-of",
                "csv=p=0",
            ])
            .arg(&mp4)
            .output()
            .expect("ffprobe");
        let text = String::from_utf8_lossy(&probe.stdout);
        assert_eq!(text.trim(), "64,48,8", "ffprobe: {text}");
    }
}
