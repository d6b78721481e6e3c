//! Development diagnostic: where the input views' error sits.
//! `cargo run --release -p wavetex --example err_where -- CAPTURE_DIR KEEP`
//!
//! Builds at `KEEP` (default options otherwise; `SOLVE=iterations,lambda` and
//! `RSOLVE=iterations,lambda` set the unwrapping and residual solvers), renders every input view
//! over black and splits the squared 8-bit sRGB error over the object mask by the pixel's distance
//! to the mask's edge (0 = an edge pixel, one with a 4-neighbour outside the mask), by the
//! photograph's brightness and by the rendering's coverage: share of the pixels, share of the
//! squared error, RMSE per class. For partly covered pixels, the photograph's linear sum over
//! the rendering's, by coverage and by the side the object lies on. `DUMP=DIR` writes per view
//! photograph | rendering | 4 x difference (grey = 0), 4 x enlarged.

use rayon::prelude::*;
use wavetex::eval::{capture_targets, Target};
use wavetex::io::linear_to_srgb8;
use wavetex::{build, BuildParams, Model, NoProgress, RenderOptions};
use wavetex_capture::Capture;

/// Squared error and sample count per class.
#[derive(Clone, Default)]
struct Classes {
    se: Vec<f64>,
    n: Vec<usize>,
}

impl Classes {
    fn new(k: usize) -> Self {
        Classes {
            se: vec![0.0; k],
            n: vec![0; k],
        }
    }
    fn add(&mut self, k: usize, se: f64) {
        self.se[k] += se;
        self.n[k] += 3;
    }
    fn merge(&mut self, o: &Classes) {
        for k in 0..self.se.len() {
            self.se[k] += o.se[k];
            self.n[k] += o.n[k];
        }
    }
    fn print(&self, names: &[String], tot: f64, ntot: usize) {
        for (k, name) in names.iter().enumerate() {
            println!(
                "{name:28}: {:5.1}% of pixels, {:5.1}% of squared error, RMSE {:.3}",
                100.0 * self.n[k] as f64 / ntot as f64,
                100.0 * self.se[k] / tot,
                (self.se[k] / self.n[k].max(1) as f64).sqrt()
            );
        }
    }
}

/// Photograph and rendering linear sums over partly covered pixels, per class.
#[derive(Clone, Default)]
struct Ratios {
    photo: Vec<f64>,
    render: Vec<f64>,
    n: Vec<usize>,
}

impl Ratios {
    fn new(k: usize) -> Self {
        Ratios {
            photo: vec![0.0; k],
            render: vec![0.0; k],
            n: vec![0; k],
        }
    }
    fn add(&mut self, k: usize, photo: f64, render: f64) {
        self.photo[k] += photo;
        self.render[k] += render;
        self.n[k] += 1;
    }
    fn merge(&mut self, o: &Ratios) {
        for k in 0..self.n.len() {
            self.photo[k] += o.photo[k];
            self.render[k] += o.render[k];
            self.n[k] += o.n[k];
        }
    }
    fn print(&self, names: &[String]) {
        for (k, name) in names.iter().enumerate() {
            println!(
                "{name:28}: {:6} pixels, photograph / rendering (linear sums) {:.3}",
                self.n[k],
                self.photo[k] / self.render[k].max(1e-9)
            );
        }
    }
}

const D: usize = 4;
const B: usize = 4;

#[derive(Clone)]
struct Tally {
    edge: Classes,
    bright: Classes,
    cover: Classes,
    by_cover: Ratios,
    by_side: Ratios,
}

impl Tally {
    fn new() -> Self {
        Tally {
            edge: Classes::new(D),
            bright: Classes::new(B),
            cover: Classes::new(3),
            by_cover: Ratios::new(4),
            by_side: Ratios::new(4),
        }
    }
    fn merge(mut self, o: Tally) -> Self {
        self.edge.merge(&o.edge);
        self.bright.merge(&o.bright);
        self.cover.merge(&o.cover);
        self.by_cover.merge(&o.by_cover);
        self.by_side.merge(&o.by_side);
        self
    }
}

/// Distance of each mask pixel to the mask's edge (4-neighbourhood), capped at `D - 1`.
fn edge_distance(mask: &[bool], w: usize, h: usize) -> Vec<usize> {
    let inside = |x: i64, y: i64| {
        x >= 0
            && y >= 0
            && (x as usize) < w
            && (y as usize) < h
            && mask[y as usize * w + x as usize]
    };
    let mut dist = vec![usize::MAX; w * h];
    for y in 0..h {
        for x in 0..w {
            if !mask[y * w + x] {
                continue;
            }
            let (xi, yi) = (x as i64, y as i64);
            let mut d = D - 1;
            'ring: for k in 0..(D - 1) as i64 {
                for dy in -(k + 1)..=(k + 1) {
                    for dx in -(k + 1)..=(k + 1) {
                        if dx.abs() + dy.abs() == k + 1 && !inside(xi + dx, yi + dy) {
                            d = k as usize;
                            break 'ring;
                        }
                    }
                }
            }
            dist[y * w + x] = d;
        }
    }
    dist
}

fn dump(dir: &str, t: &Target, rgb: &[[f32; 3]], w: usize, h: usize) {
    let up = 4usize;
    let mut img = image::RgbImage::new((3 * w * up) as u32, (h * up) as u32);
    for y in 0..h * up {
        for x in 0..w * up {
            let p = (y / up) * w + x / up;
            let a = rgb[p].map(linear_to_srgb8);
            let b = t.image.data[p].map(linear_to_srgb8);
            let e: [u8; 3] = if t.mask[p] {
                std::array::from_fn(|c| {
                    (128.0 + 4.0 * (f64::from(b[c]) - f64::from(a[c]))).clamp(0.0, 255.0) as u8
                })
            } else {
                [0; 3]
            };
            img.put_pixel(x as u32, y as u32, image::Rgb(b));
            img.put_pixel((x + w * up) as u32, y as u32, image::Rgb(a));
            img.put_pixel((x + 2 * w * up) as u32, y as u32, image::Rgb(e));
        }
    }
    img.save(format!("{dir}/{}.png", t.name)).expect("save");
}

fn tally(model: &Model, t: &Target) -> Tally {
    let r = model.render(
        &t.camera,
        &t.light,
        t.turntable_deg,
        &RenderOptions::default(),
    );
    let (w, h) = (t.image.width as usize, t.image.height as usize);
    if let Ok(d) = std::env::var("DUMP") {
        dump(&d, t, &r.rgb, w, h);
    }
    let dist = edge_distance(&t.mask, w, h);
    let mut out = Tally::new();
    for (p, &d) in dist.iter().enumerate() {
        if !t.mask[p] {
            continue;
        }
        let mut e = 0.0;
        let mut lum = 0.0;
        for c in 0..3 {
            let a = f64::from(linear_to_srgb8(r.rgb[p][c]));
            let b = f64::from(linear_to_srgb8(t.image.data[p][c]));
            e += (a - b) * (a - b);
            lum += b / 3.0;
        }
        out.edge.add(d, e);
        out.bright
            .add(((lum / 256.0) * B as f64).min(B as f64 - 1.0) as usize, e);
        let alpha = r.alpha[p];
        let partly = alpha > 0.0 && alpha < 0.999;
        out.cover.add(
            if alpha <= 0.0 {
                0
            } else if partly {
                1
            } else {
                2
            },
            e,
        );
        if partly {
            let lr = f64::from(r.rgb[p].iter().sum::<f32>());
            let lp = f64::from(t.image.data[p].iter().sum::<f32>());
            out.by_cover.add(((alpha * 4.0) as usize).min(3), lp, lr);
            let (x, y) = (p % w, p / w);
            if x > 0 && y > 0 && x + 1 < w && y + 1 < h {
                let al = |xx: usize, yy: usize| r.alpha[yy * w + xx];
                let gx = al(x + 1, y) - al(x - 1, y);
                let gy = al(x, y + 1) - al(x, y - 1);
                let side = if gx.abs() > gy.abs() {
                    usize::from(gx <= 0.0)
                } else {
                    2 + usize::from(gy <= 0.0)
                };
                out.by_side.add(side, lp, lr);
            }
        }
    }
    out
}

fn solve_env(name: &str, into: &mut wavetex_capture::solve::SolveParams) {
    if let Ok(v) = std::env::var(name) {
        let x: Vec<f32> = v.split(',').map(|s| s.parse().expect(name)).collect();
        into.iterations = x[0] as usize;
        into.lambda = x[1];
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir = std::path::PathBuf::from(&args[1]);
    let keep: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let cap = Capture::open(&dir).expect("open");
    let targets = capture_targets(&cap).expect("targets");
    let mut p = BuildParams {
        keep,
        ..BuildParams::default()
    };
    solve_env("SOLVE", &mut p.unwrap_solve);
    solve_env("RSOLVE", &mut p.residual_solve);
    let built = build(&cap, &p, &NoProgress).expect("build");
    let t = targets
        .par_iter()
        .map(|t| tally(&built.model, t))
        .reduce(Tally::new, Tally::merge);
    let tot: f64 = t.edge.se.iter().sum();
    let ntot: usize = t.edge.n.iter().sum();
    println!(
        "keep {keep}: {} bytes, RMSE {:.3}",
        built.bytes.len(),
        (tot / ntot.max(1) as f64).sqrt()
    );
    let names = |f: &dyn Fn(usize) -> String, k: usize| (0..k).map(f).collect::<Vec<_>>();
    t.edge.print(
        &names(
            &|i| format!("edge distance {i}{}", if i == D - 1 { "+" } else { "" }),
            D,
        ),
        tot,
        ntot,
    );
    t.bright.print(
        &names(
            &|i| format!("brightness {}..{}", i * 256 / B, (i + 1) * 256 / B),
            B,
        ),
        tot,
        ntot,
    );
    t.cover.print(
        &[
            "rendering not covered",
            "rendering partly covered",
            "rendering covered",
        ]
        .map(String::from),
        tot,
        ntot,
    );
    t.by_cover.print(&names(
        &|i| {
            format!(
                "coverage {:.2}..{:.2}",
                i as f64 / 4.0,
                (i + 1) as f64 / 4.0
            )
        },
        4,
    ));
    t.by_side.print(
        &[
            "object to the right",
            "object to the left",
            "object below",
            "object above",
        ]
        .map(String::from),
    );
}
