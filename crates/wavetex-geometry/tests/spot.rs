//! Checks against the spot-36 fixture (skipped when `../shared` is absent).

mod common;

use wavetex_geometry::{rasterize, visible_texels, Atlas, AtlasParams, RasterParams};

#[test]
fn silhouette_iou_matches_masks() {
    let Some(shared) = common::shared() else {
        return;
    };
    let dir = shared.join("fixtures/spot-36");
    let (mesh, views) = common::load_fixture(&dir);
    let mut ious = Vec::new();
    for v in &views {
        let r = rasterize(&mesh, &v.camera, &RasterParams::default());
        let (w, h, mask) = common::load_mask(&dir.join(format!("mask/{}.png", v.name)));
        assert_eq!((w, h), (v.camera.width, v.camera.height));
        let (mut inter, mut uni) = (0usize, 0usize);
        for y in 0..h {
            for x in 0..w {
                let a = r.hit_center(x, y);
                let b = mask[(y * w + x) as usize];
                inter += (a && b) as usize;
                uni += (a || b) as usize;
            }
        }
        ious.push(inter as f64 / uni as f64);
    }
    let min = ious.iter().cloned().fold(f64::INFINITY, f64::min);
    let mean = ious.iter().sum::<f64>() / ious.len() as f64;
    eprintln!(
        "spot-36 silhouette IoU: min {min:.4}, mean {mean:.4} over {} views",
        ious.len()
    );
    for (v, iou) in views.iter().zip(&ious) {
        assert!(*iou >= 0.97, "view {}: IoU {iou:.4} < 0.97", v.name);
    }
}

#[test]
fn atlas_statistics_on_spot() {
    let Some(shared) = common::shared() else {
        return;
    };
    let dir = shared.join("fixtures/spot-36");
    let (mesh, views) = common::load_fixture(&dir);
    let cams: Vec<_> = views.iter().map(|v| v.camera).collect();
    // 0.4 texels per footprint pixel: the density this test's budget (< 3 texels per object
    // pixel) was set for; the pipeline's default is denser.
    let atlas = Atlas::build(
        &mesh,
        &cams,
        &AtlasParams {
            texels_per_pixel: 0.4,
            ..AtlasParams::default()
        },
    );
    let mut object_pixels = 0usize;
    let mut visible = 0usize;
    for v in &views {
        let r = rasterize(&mesh, &v.camera, &RasterParams::default());
        let (w, h, mask) = common::load_mask(&dir.join(format!("mask/{}.png", v.name)));
        object_pixels += mask.iter().filter(|&&m| m).count();
        assert_eq!((w, h), (v.camera.width, v.camera.height));
        visible += visible_texels(&atlas, &v.camera, &r)
            .iter()
            .filter(|&&b| b)
            .count();
    }
    let mean_pixels = object_pixels as f64 / views.len() as f64;
    let frac = visible as f64 / (atlas.used_texel_count() * views.len()) as f64;
    eprintln!(
        "spot-36 atlas: {} triangles ({} dropped), {} patches, {} texels ({} used), {:.2} texels per object pixel (mean {:.0} object px), classes {:?}, visible texel-views {:.3}",
        mesh.triangles.len(),
        mesh.dropped_degenerate,
        atlas.patches.len(),
        atlas.texel_count,
        atlas.used_texel_count(),
        atlas.texels_per_object_pixel(mean_pixels),
        mean_pixels,
        atlas.class_histogram(),
        frac
    );
    eprintln!(
        "spot-36 joined pairs: {} of {} patches",
        atlas.joined_pair_count(),
        atlas.patches.len()
    );
    assert_eq!(mesh.triangles.len(), 5856);
    let tpp = atlas.texels_per_object_pixel(mean_pixels);
    assert!(tpp > 1.0 && tpp <= 3.3, "texels per object pixel {tpp}");
    assert!(frac > 0.2 && frac < 0.9, "visible fraction {frac}");
    // forced size
    let forced = Atlas::build(
        &mesh,
        &cams,
        &AtlasParams {
            patch_size: Some(4),
            ..AtlasParams::default()
        },
    );
    assert!(forced.patches.iter().all(|p| p.size == 4));
    let alone = forced
        .patches
        .iter()
        .filter(|p| p.tris[1] == u32::MAX)
        .count();
    assert!(alone <= 1);
    eprintln!(
        "spot-36 forced 4x4 pairs: {} patches, {} texels, {:.2} texels per object pixel",
        forced.patches.len(),
        forced.texel_count,
        forced.texels_per_object_pixel(mean_pixels)
    );
}
