//! Atlas allocation at a fixed texel budget: for each statistic of a triangle's per-view
//! footprints (`max`, the rule and the default; `mean` over the views that see it;
//! `pN`, the power mean), bisect the density to `TARGET` texels per object pixel (default 3) and
//! print the round trip (8-bit sRGB RMSE over the masks).
//! `STATS=max,mean TARGET=3 [CLASSES=1,2,3] [ITERS=16 LAMBDA=0.02] cargo run --release -p
//! wavetex-capture --example rtalloc [-- DIR]`
use std::path::PathBuf;
use wavetex_capture::mask::object_masks;
use wavetex_capture::roundtrip::round_trip;
use wavetex_capture::unwrap::unwrap_with_atlas;
use wavetex_capture::{Capture, UnwrapParams};
use wavetex_geometry::atlas::plan_layout;
use wavetex_geometry::raster::{rasterize, RasterParams};
use wavetex_geometry::Atlas;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/fixtures/spot-36"));
    let cap = Capture::open(&dir)?;
    let masks = object_masks(&cap)?;
    let mean_px = masks
        .iter()
        .map(|m| m.iter().filter(|&&b| b).count() as f64)
        .sum::<f64>()
        / masks.len() as f64;
    let nt = cap.mesh.triangles.len();
    let rp = RasterParams {
        samples_per_axis: 2,
        ..RasterParams::default()
    };
    let per_view: Vec<Vec<f64>> = cap
        .cameras()
        .iter()
        .map(|cam| {
            let r = rasterize(&cap.mesh, cam, &rp);
            let mut c = vec![0.0; nt];
            for (&t, &f) in r.triangles().iter().zip(r.front_facing()) {
                if t != u32::MAX && f {
                    c[t as usize] += 0.25;
                }
            }
            c
        })
        .collect();
    let target: f64 = std::env::var("TARGET")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3.0);
    let stats: Vec<String> = std::env::var("STATS")
        .unwrap_or("max,p4,p2,mean".into())
        .split(',')
        .map(String::from)
        .collect();
    let mut p = UnwrapParams::default();
    if let Ok(c) = std::env::var("CLASSES") {
        p.atlas.classes = c.split(',').map(|x| x.parse().unwrap()).collect();
    }
    if let Ok(c) = std::env::var("ITERS") {
        p.solve.iterations = c.parse().unwrap();
    }
    if let Ok(c) = std::env::var("LAMBDA") {
        p.solve.lambda = c.parse().unwrap();
    }
    for st in stats {
        let fp: Vec<f64> = (0..nt)
            .map(|t| {
                let vals: Vec<f64> = per_view.iter().map(|v| v[t]).collect();
                let vis: Vec<f64> = vals.iter().copied().filter(|&x| x > 0.0).collect();
                if vis.is_empty() {
                    return 0.0;
                }
                match st.as_str() {
                    "max" => vis.iter().copied().fold(0.0, f64::max),
                    "mean" => vis.iter().sum::<f64>() / vis.len() as f64,
                    "meanall" => vals.iter().sum::<f64>() / vals.len() as f64 * 4.0,
                    s if s.starts_with('p') => {
                        let q: f64 = s[1..].parse().unwrap();
                        (vis.iter().map(|x| x.powf(q)).sum::<f64>() / vis.len() as f64)
                            .powf(1.0 / q)
                    }
                    other => panic!("unknown statistic {other}: use max, mean, meanall or pN"),
                }
            })
            .collect();
        // bisect density
        let (mut lo, mut hi) = (0.01f64, 5.0f64);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            let mut ap = p.atlas.clone();
            ap.texels_per_pixel = mid;
            let l = plan_layout(&cap.mesh, &fp, &ap);
            let tex: u64 = l.patches.iter().map(|q| (q.size * q.size) as u64).sum();
            if tex as f64 / mean_px <= target {
                lo = mid
            } else {
                hi = mid
            }
        }
        let mut ap = p.atlas.clone();
        ap.texels_per_pixel = lo;
        let l = plan_layout(&cap.mesh, &fp, &ap);
        let atlas = Atlas::from_layout(&cap.mesh, &l)?;
        let hist = atlas.class_histogram();
        let u = unwrap_with_atlas(&cap, atlas, &p).expect("unwrap");
        let rt = round_trip(&cap, &u, &masks).expect("round trip");
        println!(
            "{st:>8} density {lo:.3} tpp {:.3} rmse {:.3} classes {hist:?}",
            rt.texels_per_object_pixel, rt.rmse_srgb8
        );
    }
    Ok(())
}
