//! Development diagnostic: what the held-out novel views' error is made of.
//! `cargo run --release -p wavetex --example novel_split -- CAPTURE_DIR MODEL.wtex`
//!
//! Scores the `novel` held-out views (over black, 8-bit sRGB, over the masks) rendered four
//! ways: the model with its residual blended from the two turntable neighbours (what `render`
//! does), the residual of the lower and of the upper neighbour alone (the turntable angle given
//! as that neighbour's), and the reflection model alone. Environment: `STEP` (degrees from a
//! novel view to its neighbours; default 5, the fixtures' halfway views), `DUMP=DIR` (per view
//! and way, `NAME-K.png`: photograph | rendering | 4 x difference, grey = 0). docs/RESULTS.md,
//! "Diffuse observations sharpened across the views".
use wavetex::eval::heldout_targets;
use wavetex::io::linear_to_srgb8;
use wavetex::{Model, RenderOptions};
use wavetex_capture::Capture;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir = std::path::Path::new(&args[1]);
    let capture = Capture::open(dir).expect("capture");
    let model = Model::open(std::path::Path::new(&args[2])).expect("model");
    let step: f64 = std::env::var("STEP")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5.0);
    let targets: Vec<_> = heldout_targets(&dir.join("heldout.json"), &capture)
        .expect("held-out targets")
        .into_iter()
        .filter(|t| t.name.starts_with("novel"))
        .collect();
    let names = ["blend", "lower only", "upper only", "model alone"];
    let mut se = [0.0f64; 4];
    let mut n = 0usize;
    for t in &targets {
        let q = t.turntable_deg;
        let variants = [
            (q, true),
            (q.map(|a| a - step), true),
            (q.map(|a| a + step), true),
            (q, false),
        ];
        for (k, (angle, residual)) in variants.iter().enumerate() {
            let opts = RenderOptions {
                residual: *residual,
                ..RenderOptions::default()
            };
            let r = model.render(&t.camera, &t.light, *angle, &opts);
            if let Ok(d) = std::env::var("DUMP") {
                let (w, h) = (t.camera.width, t.camera.height);
                let mut img = image::RgbImage::new(3 * w, h);
                for y in 0..h {
                    for x in 0..w {
                        let p = (y * w + x) as usize;
                        let a = r.rgb[p].map(linear_to_srgb8);
                        let b = t.image.data[p].map(linear_to_srgb8);
                        let e = [0, 1, 2].map(|c| {
                            (128.0 + 4.0 * (f32::from(a[c]) - f32::from(b[c]))).clamp(0.0, 255.0)
                                as u8
                        });
                        img.put_pixel(x, y, image::Rgb(b));
                        img.put_pixel(x + w, y, image::Rgb(a));
                        img.put_pixel(x + 2 * w, y, image::Rgb(e));
                    }
                }
                img.save(format!("{d}/{}-{k}.png", t.name)).expect("dump");
            }
            for (p, m) in t.mask.iter().enumerate() {
                if !m {
                    continue;
                }
                for c in 0..3 {
                    let v = f64::from(linear_to_srgb8(r.rgb[p][c]));
                    let u = f64::from(linear_to_srgb8(t.image.data[p][c]));
                    se[k] += (v - u) * (v - u);
                }
                if k == 0 {
                    n += 3;
                }
            }
        }
    }
    for k in 0..4 {
        println!("{:>12}: RMSE {:.3}", names[k], (se[k] / n as f64).sqrt());
    }
}
