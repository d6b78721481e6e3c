//! The viewer's server in a thread on port 0: the page, the info, a render that decodes and
//! equals `Model::render` of the same camera, and clean 4xx answers to bad requests.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::OnceLock;

use wavetex::synth::{synthesize, Rig, SynthParams};
use wavetex::{build, BuildParams, Model, NoProgress};
use wavetex_capture::Capture;
use wavetex_viewer::{Mode, Server, StopHandle, Viewer, ViewerParams};

struct Fixture {
    _dir: tempfile::TempDir,
    model: Model,
    first: (wavetex_geometry::Camera, wavetex_geometry::Light),
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = SynthParams {
            views: 12,
            rig: Rig {
                size: 48,
                ..Rig::default()
            },
            heldout: false,
            ..SynthParams::default()
        };
        synthesize(dir.path(), &p).expect("synthesize");
        let capture = Capture::open(dir.path()).expect("open");
        let built = build(&capture, &BuildParams::default(), &NoProgress).expect("build");
        let model = Model::from_bytes(&built.bytes).expect("decode");
        let v = &capture.views[0];
        Fixture {
            first: (v.camera, v.light),
            _dir: dir,
            model,
        }
    })
}

/// A running server and its stop handle; stopped on drop.
struct Running {
    port: u16,
    stop: StopHandle,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop.stop();
        if let Some(t) = self.thread.take() {
            t.join().expect("server thread");
        }
    }
}

fn start(base: Option<(wavetex_geometry::Camera, wavetex_geometry::Light)>) -> (Running, Viewer) {
    let f = fixture();
    let params = ViewerParams {
        size: Some((96, 80)),
        ..ViewerParams::default()
    };
    // One viewer serves, an identical one computes the expected images in the test.
    let serving =
        Viewer::new(f.model.clone(), "synth.wtex".into(), base, params.clone()).expect("viewer");
    let expected = Viewer::new(f.model.clone(), "synth.wtex".into(), base, params).expect("viewer");
    let server = Server::bind(serving, 0).expect("bind");
    let url = server.url();
    let port = server.addr().port();
    assert!(url.starts_with("http://127.0.0.1:"), "{url}");
    assert_ne!(port, 0);
    let stop = server.stop_handle();
    let thread = std::thread::spawn(move || server.serve());
    (
        Running {
            port,
            stop,
            thread: Some(thread),
        },
        expected,
    )
}

/// Status, headers and body of one raw HTTP/1.1 request. Hand-written over a socket (a dozen
/// lines) rather than a client crate, so the test can also send malformed requests.
fn raw(port: u16, request: &str) -> (u16, String, Vec<u8>) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).expect("connect");
    s.write_all(request.as_bytes()).expect("send");
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).expect("read");
    let split = buf
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("header end");
    let head = String::from_utf8_lossy(&buf[..split]).into_owned();
    let status: u16 = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .expect("status");
    (status, head, buf[split + 4..].to_vec())
}

fn get(port: u16, path: &str) -> (u16, String, Vec<u8>) {
    raw(
        port,
        &format!("GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"),
    )
}

/// 8-bit sRGB over black of a rendering, as the viewer's PNG should hold it.
fn srgb8(img: &wavetex::Rendered) -> Vec<u8> {
    img.rgb
        .iter()
        .flat_map(|c| {
            c.map(|v| {
                (wavetex::io::srgb_encode(f64::from(v).clamp(0.0, 1.0)) * 255.0).round() as u8
            })
        })
        .collect()
}

fn rmse(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    let s: f64 = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum();
    (s / a.len() as f64).sqrt()
}

#[test]
fn page_info_and_renders_match_the_renderer() {
    let f = fixture();
    let (run, expected) = start(Some(f.first));
    let (status, head, page) = get(run.port, "/");
    assert_eq!(status, 200, "{head}");
    let page = String::from_utf8(page).expect("utf-8");
    assert!(page.contains("<canvas") || page.contains("<img id=\"view\""));
    assert!(
        !page.contains("/*INFO*/null"),
        "the page's data was not filled in"
    );
    assert!(page.contains(&format!("\"bytes\":{}", f.model.file_bytes)));

    let (status, _, info) = get(run.port, "/info.json");
    assert_eq!(status, 200);
    let info: serde_json::Value = serde_json::from_slice(&info).expect("json");
    assert_eq!(info["views"], 12);
    assert_eq!(info["captured"].as_array().map(Vec::len), Some(12));
    // The first captured view sits at azimuth 0 of the turntable.
    let az0 = info["captured"][0]["azimuth"].as_f64().expect("azimuth");
    assert!(!(1e-6..=360.0 - 1e-6).contains(&az0), "{az0}");

    let d = expected.defaults();
    for (query, q) in [
        (String::new(), d),
        (
            "az=75&el=35&dist=".to_string() + &format!("{}", d.distance * 0.8) + "&laz=-40&lel=30",
            wavetex_viewer::ViewQuery {
                azimuth: 75.0,
                elevation: 35.0,
                distance: d.distance * 0.8,
                light_azimuth: -40.0,
                light_elevation: 30.0,
                ..d
            },
        ),
        (
            "az=200&mode=model&w=64&h=48".into(),
            wavetex_viewer::ViewQuery {
                azimuth: 200.0,
                mode: Mode::Model,
                width: 64,
                height: 48,
                ..d
            },
        ),
        (
            "az=30&mode=specular".into(),
            wavetex_viewer::ViewQuery {
                azimuth: 30.0,
                mode: Mode::Specular,
                ..d
            },
        ),
    ] {
        let (status, head, png) = get(run.port, &format!("/render.png?{query}"));
        assert_eq!(
            status,
            200,
            "{query}: {head} {}",
            String::from_utf8_lossy(&png)
        );
        assert!(
            head.to_ascii_lowercase()
                .contains("content-type: image/png"),
            "{head}"
        );
        let got = image::load_from_memory(&png)
            .expect("PNG decodes")
            .to_rgb8();
        assert_eq!((got.width(), got.height()), (q.width, q.height), "{query}");
        // Expected: Model::render, what `wavetex render` draws (all faces, every sub-sample
        // shaded), or the component, for the same camera and light.
        let (camera, light, deg) = expected.condition(&q);
        assert_eq!((camera.width, camera.height), (q.width, q.height));
        let want = if matches!(q.mode, Mode::Full | Mode::Model) {
            let opts = wavetex::RenderOptions {
                cull_back_faces: false,
                ..expected.render_options(q.mode)
            };
            f.model.render(&camera, &light, deg, &opts)
        } else {
            expected.render(&q)
        };
        let e = rmse(got.as_raw(), &srgb8(&want));
        assert!(e <= 1.0, "{query}: RMSE {e} against Model::render");
        // Not a blank image: the object covers part of the frame.
        assert!(
            want.alpha.iter().filter(|&&a| a > 0.5).count() > 100,
            "{query}"
        );
    }
    // The residual changes the image: full and model differ.
    let full = expected.render(&d);
    let alone = expected.render(&wavetex_viewer::ViewQuery {
        mode: Mode::Model,
        ..d
    });
    assert!(rmse(&srgb8(&full), &srgb8(&alone)) > 0.05);
    drop(run);
}

#[test]
fn default_camera_without_the_capture_frames_the_object() {
    let (run, expected) = start(None);
    let (status, _, png) = get(run.port, "/render.png?az=120");
    assert_eq!(status, 200);
    let got = image::load_from_memory(&png).expect("PNG").to_rgb8();
    let q = wavetex_viewer::ViewQuery {
        azimuth: 120.0,
        ..expected.defaults()
    };
    let want = expected.render(&q);
    assert!(rmse(got.as_raw(), &srgb8(&want)) <= 1.0);
    // The framing camera sees all of the object: no covered pixel on the border.
    let (w, h) = (q.width as usize, q.height as usize);
    let covered = want.alpha.iter().filter(|&&a| a > 0.0).count();
    assert!(covered > w * h / 10, "{covered} of {}", w * h);
    for x in 0..w {
        assert_eq!(want.alpha[x], 0.0);
        assert_eq!(want.alpha[(h - 1) * w + x], 0.0);
    }
}

#[test]
fn bad_requests_get_clear_errors() {
    let (run, _) = start(Some(fixture().first));
    let p = run.port;
    for (path, status, says) in [
        ("/render.png?az=abc", 400, "az: \"abc\" is not a number"),
        ("/render.png?el=95", 400, "el: \"95\" is not in [-89, 89]"),
        ("/render.png?dist=0", 400, "dist: must be positive"),
        ("/render.png?dist=-1", 400, "dist"),
        ("/render.png?lel=NaN", 400, "lel"),
        ("/render.png?az=inf", 400, "az"),
        (
            "/render.png?mode=x-ray",
            400,
            "mode: \"x-ray\" is not one of full, model",
        ),
        ("/render.png?w=0", 400, "w: \"0\" is not a size"),
        ("/render.png?w=8192&h=8192", 400, "over the viewer's limit"),
        ("/render.png?az=1&az=2", 400, "az: given twice"),
        ("/render.png?zoom=2", 400, "unknown parameter \"zoom\""),
        ("/nothing", 404, "not found"),
    ] {
        let (got, head, body) = get(p, path);
        let body = String::from_utf8_lossy(&body);
        assert_eq!(got, status, "{path}: {head}\n{body}");
        assert!(body.contains(says), "{path}: {body}");
    }
    let long = format!("/render.png?az={}", "1".repeat(3000));
    let (got, _, body) = get(p, &long);
    assert_eq!(got, 414, "{}", String::from_utf8_lossy(&body));
    // Another Host (DNS rebinding), another method, a body.
    let (got, _, _) = raw(
        p,
        "GET / HTTP/1.1\r\nHost: evil.example:80\r\nConnection: close\r\n\r\n",
    );
    assert_eq!(got, 403);
    let (got, _, _) = raw(
        p,
        &format!("DELETE / HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nConnection: close\r\n\r\n"),
    );
    assert_eq!(got, 405);
    let (got, _, _) = raw(
        p,
        &format!(
            "POST /render.png HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nContent-Length: 5\r\n\
             Connection: close\r\n\r\nhello"
        ),
    );
    assert_eq!(got, 405);
    // Garbage does not take the server down: it still answers.
    let mut s = TcpStream::connect(("127.0.0.1", p)).expect("connect");
    let _ = s.write_all(b"\x00\x01\x02 not http at all\r\n\r\n");
    drop(s);
    let (got, _, _) = get(p, "/info.json");
    assert_eq!(got, 200);
    drop(run);
}
