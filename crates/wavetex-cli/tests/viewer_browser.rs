//! `wavetex view` in a headless browser: start the viewer, load its page in headless Chromium,
//! take a screenshot and compare the image region with `wavetex render` of the same camera
//! (RMSE at most 1.0, 8-bit). Skips with a message where no `chromium` / `chromium-browser` is
//! on PATH (`apt-get install chromium` installs one on Debian).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_wavetex");

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn ok(args: &[&str]) {
    let out = Command::new(BIN).args(args).output().expect("run wavetex");
    assert!(
        out.status.success(),
        "wavetex {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn browser() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    ["chromium", "chromium-browser"].iter().find_map(|name| {
        std::env::split_paths(&path)
            .map(|d| d.join(name))
            .find(|p| p.is_file())
    })
}

/// The viewer process, killed on drop.
struct Viewer(Child);

impl Drop for Viewer {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn headless_browser_matches_render() {
    let Some(chromium) = browser() else {
        eprintln!(
            "skipping the viewer's browser test: no chromium or chromium-browser on PATH \
             (apt-get install chromium)"
        );
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let cap = dir.path().join("cap");
    let model = dir.path().join("model.wtex");
    ok(&[
        "synth",
        s(&cap),
        "--views",
        "12",
        "--size",
        "64",
        "--seed",
        "5",
    ]);
    ok(&["build", s(&cap), "-o", s(&model), "--quiet"]);
    let (w, h) = (160u32, 160u32);
    let size = format!("{w}x{h}");

    let mut child = Command::new(BIN)
        .args([
            "view",
            s(&model),
            "--views",
            s(&cap),
            "--port",
            "0",
            "--size",
            &size,
            "--samples",
            "2",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start the viewer");
    let stdout = child.stdout.take().expect("stdout");
    let viewer = Viewer(child);
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .expect("read URL");
    let url = line
        .split_whitespace()
        .find(|t| t.starts_with("http://127.0.0.1:"))
        .unwrap_or_else(|| panic!("no URL in {line:?}"))
        .to_string();

    // Frame 1 of a 4-view orbit is the base camera turned by 90 degrees.
    let renders = dir.path().join("renders");
    ok(&[
        "render",
        s(&model),
        "--views",
        s(&cap),
        "--orbit",
        "4",
        "--size",
        &size,
        "--samples",
        "2",
        "--black",
        "-o",
        s(&renders),
        "--quiet",
    ]);
    let want = image::open(renders.join("orbit_001.png"))
        .expect("render")
        .to_rgb8();

    let shot = dir.path().join("shot.png");
    let profile = dir.path().join("profile");
    let out = Command::new(&chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--force-device-scale-factor=1",
            "--force-color-profile=srgb",
            "--virtual-time-budget=20000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--window-size={},{}", w + 320, h + 200))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("{url}?az=90"))
        .output()
        .expect("run chromium");
    assert!(
        shot.is_file(),
        "chromium wrote no screenshot: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    drop(viewer);
    let got = image::open(&shot).expect("screenshot").to_rgb8();
    assert!(
        got.width() >= w && got.height() >= h,
        "{:?}",
        got.dimensions()
    );
    let (mut se, mut n) = (0.0f64, 0usize);
    for y in 0..h {
        for x in 0..w {
            let (a, b) = (got.get_pixel(x, y).0, want.get_pixel(x, y).0);
            for c in 0..3 {
                se += (f64::from(a[c]) - f64::from(b[c])).powi(2);
                n += 1;
            }
        }
    }
    let e = (se / n as f64).sqrt();
    eprintln!(
        "viewer in headless {} vs wavetex render: RMSE {e:.4} (8-bit, {w}x{h})",
        chromium.display()
    );
    // The object is in the frame (not two black images).
    let lit = want
        .pixels()
        .filter(|p| p.0.iter().any(|&c| c > 20))
        .count();
    assert!(lit > (w * h / 20) as usize, "{lit} lit pixels");
    assert!(
        e <= 1.0,
        "RMSE {e} between the browser's image and wavetex render"
    );
}
