//! A capture whose decoded images exceed `ReadParams::max_held_image_bytes` holds none: each
//! view is decoded, checked and dropped when opened, and decoded again by `View::images` where
//! it is used. It must give the same images, the same warnings and the same unwrapping as a
//! capture that holds them, and a file broken after the capture was opened must give an error
//! naming the view's field, not a panic.

use std::path::Path;

use serde_json::json;
use wavetex_capture::{unwrap, Capture, CaptureError, ReadParams, UnwrapParams};

const W: u32 = 16;

const CUBE_OBJ: &str = "v -0.5 -0.5 -0.5\nv 0.5 -0.5 -0.5\nv 0.5 0.5 -0.5\nv -0.5 0.5 -0.5\n\
v -0.5 -0.5 0.5\nv 0.5 -0.5 0.5\nv 0.5 0.5 0.5\nv -0.5 0.5 0.5\n\
f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

fn png(path: &Path, w: u32, rgb: impl Fn(u32, u32) -> [u8; 3]) {
    std::fs::create_dir_all(path.parent().expect("parent")).expect("mkdir");
    image::RgbImage::from_fn(w, w, |x, y| image::Rgb(rgb(x, y)))
        .save(path)
        .expect("png");
}

/// Three views of a cube; view 2's filtered photograph is all black (a warning).
fn write_capture(dir: &Path) {
    std::fs::write(dir.join("mesh.obj"), CUBE_OBJ).expect("mesh");
    let mut views = Vec::new();
    for k in 0..3u32 {
        let name = format!("{k:03}");
        png(&dir.join(format!("unfiltered/{name}.png")), W, |x, y| {
            [(40 + 5 * x + k) as u8, (30 + 7 * y) as u8, 90]
        });
        png(&dir.join(format!("filtered/{name}.png")), W, |x, y| {
            if k == 2 {
                [0, 0, 0]
            } else {
                [(20 + 2 * x) as u8, (15 + 3 * y) as u8, 40]
            }
        });
        let a = f64::from(k) * 0.4;
        let (s, c) = a.sin_cos();
        views.push(json!({
            "name": name,
            "camera": {"width": W, "height": W, "fx": 20.0, "fy": 20.0, "cx": 7.5, "cy": 7.5,
                "world_to_camera": [[c, 0.0, -s, 0.0], [0.0, 1.0, 0.0, 0.0], [s, 0.0, c, 4.0], [0.0, 0.0, 0.0, 1.0]]},
            "light": {"type": "point", "position": [0.0, 1.0, -5.0], "intensity": [10.0, 10.0, 10.0]},
            "unfiltered": format!("unfiltered/{name}.png"),
            "filtered": format!("filtered/{name}.png"),
            "turntable_deg": f64::from(k) * 0.4_f64.to_degrees()
        }));
    }
    let doc = json!({
        "format": "wavetex-capture/1",
        "mesh": "mesh.obj",
        "encoding": "srgb",
        "filtered_gain": [2.0, 2.0, 2.0],
        "views": views
    });
    std::fs::write(
        dir.join("capture.json"),
        serde_json::to_string_pretty(&doc).expect("json"),
    )
    .expect("write capture.json");
}

fn streamed(dir: &Path) -> Result<Capture, CaptureError> {
    Capture::open_with(
        dir,
        &ReadParams {
            max_held_image_bytes: 0,
            ..ReadParams::default()
        },
    )
}

#[test]
fn images_read_where_used_equal_the_held_ones() {
    let tmp = tempfile::tempdir().expect("tempdir");
    write_capture(tmp.path());
    let held = Capture::open(tmp.path()).expect("open");
    let lazy = streamed(tmp.path()).expect("open streamed");
    assert!(lazy.views.iter().all(|v| !v.images_held()));
    for (h, l) in held.views.iter().zip(&lazy.views) {
        assert!(l.unfiltered.is_empty(), "nothing held");
        assert!(
            l.filtered.is_some(),
            "the view still says it has a filtered image"
        );
        let got = l.images().expect("images");
        assert_eq!(got.unfiltered, h.unfiltered);
        assert_eq!(got.filtered, h.filtered);
        assert!(got.images_held());
    }
    // The checks ran on every image while it was decoded: the black filtered image is reported.
    assert!(
        lazy.warnings
            .iter()
            .any(|w| w.field == "views[2].filtered" && w.message.contains("all black")),
        "{:?}",
        lazy.warnings
    );
    assert_eq!(held.warnings, lazy.warnings);
    // A budget the images fit in holds them.
    let roomy = Capture::open_with(
        tmp.path(),
        &ReadParams {
            max_held_image_bytes: 3 * 2 * u64::from(W * W) * 13,
            ..ReadParams::default()
        },
    )
    .expect("open with room");
    assert!(roomy.views.iter().all(|v| v.images_held()));
    // Unwrapping reads each view as it goes and gets the same values.
    let (a, b) = (
        unwrap(&held, &UnwrapParams::default()).expect("unwrap held"),
        unwrap(&lazy, &UnwrapParams::default()).expect("unwrap streamed"),
    );
    assert_eq!(a.unfiltered.data, b.unfiltered.data);
    assert_eq!(a.diffuse.data, b.diffuse.data);
    assert_eq!(a.weight, b.weight);
    assert!(a.weight.iter().any(|&w| w > 0.0), "something was observed");
}

#[test]
fn an_image_broken_after_opening_is_an_error_naming_its_field() {
    let tmp = tempfile::tempdir().expect("tempdir");
    write_capture(tmp.path());
    let lazy = streamed(tmp.path()).expect("open streamed");
    // Replaced by an image of the wrong size, then by one that is not an image.
    png(&tmp.path().join("unfiltered/001.png"), W / 2, |_, _| {
        [1, 2, 3]
    });
    let e = unwrap(&lazy, &UnwrapParams::default()).expect_err("wrong size");
    let text = e.to_string();
    assert!(text.contains("views[1].unfiltered"), "{text}");
    assert!(text.contains("8x8"), "{text}");
    std::fs::write(tmp.path().join("filtered/002.png"), b"not a png").expect("overwrite");
    let e = lazy.views[2].images().expect_err("not an image");
    let text = e.to_string();
    assert!(text.contains("views[2].filtered"), "{text}");
}

#[test]
fn a_capture_not_read_at_open_unwraps_the_same_and_reports_a_broken_image_when_used() {
    let tmp = tempfile::tempdir().expect("tempdir");
    write_capture(tmp.path());
    let held = Capture::open(tmp.path()).expect("open");
    let deferred = Capture::open_with(
        tmp.path(),
        &ReadParams {
            read_images_at_open: false,
            ..ReadParams::default()
        },
    )
    .expect("open without reading the images");
    assert!(deferred.views.iter().all(|v| !v.images_held()));
    assert!(deferred.views.iter().all(|v| v.filtered.is_some()));
    // No content checks: the black filtered image of view 2 is not reported at open.
    assert!(
        !deferred
            .warnings
            .iter()
            .any(|w| w.field == "views[2].filtered"),
        "{:?}",
        deferred.warnings
    );
    let (a, b) = (
        unwrap(&held, &UnwrapParams::default()).expect("unwrap held"),
        unwrap(&deferred, &UnwrapParams::default()).expect("unwrap deferred"),
    );
    assert_eq!(a.unfiltered.data, b.unfiltered.data);
    assert_eq!(a.weight, b.weight);
    // A damaged image is not seen at open, and is an error naming its field where it is used.
    std::fs::write(tmp.path().join("unfiltered/001.png"), b"not a png").expect("overwrite");
    let deferred = Capture::open_with(
        tmp.path(),
        &ReadParams {
            read_images_at_open: false,
            ..ReadParams::default()
        },
    )
    .expect("opens: the image is not read");
    let e = unwrap(&deferred, &UnwrapParams::default()).expect_err("damaged image");
    assert!(e.to_string().contains("views[1].unfiltered"), "{e}");
    assert!(
        Capture::open(tmp.path()).is_err(),
        "read at open, it is refused"
    );
}

#[test]
fn views_in_flight_follow_the_budget_and_do_not_change_the_unwrapping() {
    use wavetex_capture::unwrap::{view_work_bytes, views_in_flight, VIEW_BYTES_PER_SAMPLE};
    let tmp = tempfile::tempdir().expect("tempdir");
    write_capture(tmp.path());
    let spa = UnwrapParams::default().samples_per_axis;
    let open = |bytes: u64| {
        Capture::open_with(
            tmp.path(),
            &ReadParams {
                max_view_work_bytes: bytes,
                ..ReadParams::default()
            },
        )
        .expect("open")
    };
    let roomy = open(u64::MAX);
    let per_view = view_work_bytes(&roomy.views[0], spa);
    // Held images add nothing; the sub-samples do.
    assert_eq!(
        per_view,
        u64::from(W * W) * u64::from(spa * spa) * VIEW_BYTES_PER_SAMPLE
    );
    let threads = rayon::current_num_threads();
    assert_eq!(views_in_flight(&roomy, 0..3, spa), threads);
    let tight = open(per_view);
    assert_eq!(views_in_flight(&tight, 0..3, spa), 1);
    // Less than one view's worth still runs one.
    assert_eq!(views_in_flight(&open(1), 0..3, spa), 1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .expect("pool");
    pool.install(|| {
        assert_eq!(views_in_flight(&open(2 * per_view), 0..3, spa), 2);
        let (a, b) = (
            unwrap(&roomy, &UnwrapParams::default()).expect("unwrap"),
            unwrap(&tight, &UnwrapParams::default()).expect("unwrap one at a time"),
        );
        assert_eq!(a.unfiltered.data, b.unfiltered.data);
        assert_eq!(a.diffuse.data, b.diffuse.data);
        assert_eq!(a.weight, b.weight);
    });
}
