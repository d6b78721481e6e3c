//! Atlas layout, texel geometry, texel graph and sampling operator on self-made meshes.
#![allow(clippy::needless_range_loop)]

mod common;

use common::{cube, uv_sphere};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wavetex_geometry::{
    atlas::texel_in_a, bilinear_gather, rasterize, visible_texels, Atlas, AtlasLayout, AtlasParams,
    Camera, GeometryError, Mesh, PatchLayout, RasterParams, SampleMatrix, TexelGraph,
};

fn ring_cameras(n: usize, size: u32, f: f64) -> Vec<Camera> {
    (0..n)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            Camera::look_at(
                size,
                size,
                f,
                Point3::new(3.0 * a.cos(), 0.8, 3.0 * a.sin()),
                Point3::origin(),
                Vector3::y(),
            )
        })
        .collect()
}

/// The view's raster at 4 x 4 sub-samples and its sample matrix.
fn view_matrix(
    mesh: &Mesh,
    cam: &Camera,
    atlas: &Atlas,
) -> (wavetex_geometry::Raster, SampleMatrix) {
    let raster = rasterize(
        mesh,
        cam,
        &RasterParams {
            samples_per_axis: 4,
            ..Default::default()
        },
    );
    let m = SampleMatrix::build(atlas, &raster);
    (raster, m)
}

/// Constant texels render to coverage times the constant.
fn assert_constant_renders_to_coverage(atlas: &Atlas, m: &SampleMatrix) {
    let ones = vec![[1.0f32, 2.0, 3.0]; atlas.texel_count];
    let mut out = vec![[0.0f32; 3]; m.rows()];
    m.apply(&ones, &mut out);
    for p in 0..m.rows() {
        for c in 0..3 {
            let want = m.coverage(p) * (c as f32 + 1.0);
            assert!((out[p][c] - want).abs() <= 1e-5 + 1e-5 * want);
        }
    }
}

/// Number of texels reached from texel 0 through the graph (depth-first).
fn reached_from_zero(g: &TexelGraph, n: usize) -> usize {
    let mut seen = vec![false; n];
    let mut stack = vec![0usize];
    seen[0] = true;
    while let Some(t) = stack.pop() {
        for &m in g.neighbors_of(t) {
            if !seen[m as usize] {
                seen[m as usize] = true;
                stack.push(m as usize);
            }
        }
    }
    seen.iter().filter(|&&s| s).count()
}

fn sphere_atlas() -> (Mesh, Vec<Camera>, Atlas) {
    let mesh = uv_sphere(Point3::origin(), 1.0, 16, 8);
    let cams = ring_cameras(6, 48, 50.0);
    let atlas = Atlas::build(
        &mesh,
        &cams,
        &AtlasParams {
            texels_per_pixel: 1.0,
            ..Default::default()
        },
    );
    (mesh, cams, atlas)
}

#[test]
fn every_triangle_in_exactly_one_patch_and_texels_on_their_triangle() {
    let (mesh, _, atlas) = sphere_atlas();
    let mut seen = vec![0; mesh.triangles.len()];
    let mut next = 0usize;
    for p in &atlas.patches {
        assert_eq!(p.first_texel, next, "texels contiguous, patch by patch");
        next += (p.size * p.size) as usize;
        for &t in &p.tris {
            if t != u32::MAX {
                seen[t as usize] += 1;
            }
        }
    }
    assert_eq!(next, atlas.texel_count);
    assert!(seen.iter().all(|&c| c == 1));
    assert!(
        atlas.class_histogram().len() > 1,
        "sizes vary with the footprint"
    );
    for p in &atlas.patches {
        let s = p.size;
        for j in 0..s {
            for i in 0..s {
                let t = p.first_texel + (j * s + i) as usize;
                let owner = if texel_in_a(i, j, s) {
                    p.tris[0]
                } else {
                    p.tris[1]
                };
                assert_eq!(atlas.texel_triangle(t), owner);
                if owner == u32::MAX {
                    continue;
                }
                let b = atlas.texel_barycentric(t);
                assert!(b.iter().all(|&v| v >= -1e-12), "{b:?}");
                assert!((b.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                let q = mesh.point_at(owner as usize, b);
                assert!((q - atlas.texel_position(t)).norm() < 1e-12);
                assert!((atlas.texel_normal(t).norm() - 1.0).abs() < 1e-12);
                // the point lies on the triangle's plane
                let [a, _, _] = mesh.triangle_points(owner as usize);
                let n = mesh.face_normal(owner as usize);
                assert!((atlas.texel_position(t) - a).dot(&n).abs() < 1e-12);
            }
        }
    }
    // texel counts: A gets s(s+1)/2, B s(s-1)/2
    let p = atlas.patches[0];
    let count_a = (0..p.size * p.size)
        .filter(|&k| atlas.texel_triangle(p.first_texel + k as usize) == p.tris[0])
        .count();
    assert_eq!(count_a as u32, p.size * (p.size + 1) / 2);
}

#[test]
fn joined_pairs_are_continuous_across_the_diagonal() {
    let (mesh, _, atlas) = sphere_atlas();
    let nb = mesh.triangle_neighbors();
    let mut joined = 0;
    for p in &atlas.patches {
        let [a, b] = p.tris;
        if b == u32::MAX || !nb[a as usize].contains(&b) {
            continue;
        }
        joined += 1;
        // the same (u, v) on the diagonal maps to the same 3-D point from both triangles
        let sa = *atlas.triangle_slot(a as usize);
        let sb = *atlas.triangle_slot(b as usize);
        for k in 0..5 {
            let u = k as f64 / 4.0;
            let pa = mesh.point_at(
                a as usize,
                wavetex_geometry::atlas::uv_to_bary(&sa, u, 1.0 - u),
            );
            let pb = mesh.point_at(
                b as usize,
                wavetex_geometry::atlas::uv_to_bary(&sb, u, 1.0 - u),
            );
            assert!((pa - pb).norm() < 1e-12);
        }
    }
    assert_eq!(joined, atlas.joined_pair_count());
    eprintln!("joined pairs: {joined} of {} patches", atlas.patches.len());
    assert!(
        joined * 2 >= atlas.patches.len(),
        "most pairs share an edge"
    );
    // with one size class, greedy matching joins nearly all pairs
    let one = Atlas::build(
        &mesh,
        &[],
        &AtlasParams {
            patch_size: Some(4),
            ..Default::default()
        },
    );
    assert!(one.joined_pair_count() * 10 >= one.patches.len() * 9);
}

#[test]
fn layout_round_trip_is_exact_and_validated() {
    let (mesh, _, atlas) = sphere_atlas();
    let layout = atlas.layout();
    let json = serde_json::to_string(&layout).unwrap();
    let back: AtlasLayout = serde_json::from_str(&json).unwrap();
    let rebuilt = Atlas::from_layout(&mesh, &back).unwrap();
    assert_eq!(rebuilt.patches, atlas.patches);
    assert_eq!(rebuilt.texel_count, atlas.texel_count);
    assert_eq!(rebuilt.texel_positions(), atlas.texel_positions());
    assert_eq!(rebuilt.texel_normals(), atlas.texel_normals());
    assert_eq!(rebuilt.texel_triangles(), atlas.texel_triangles());
    for t in 0..atlas.texel_count {
        assert_eq!(rebuilt.texel_barycentric(t), atlas.texel_barycentric(t));
    }
    assert_eq!(rebuilt.texel_graph(), atlas.texel_graph());

    let bad = |f: &dyn Fn(&mut Vec<PatchLayout>)| {
        let mut l = layout.clone();
        f(&mut l.patches);
        match Atlas::from_layout(&mesh, &l) {
            Err(GeometryError::InvalidLayout { field, .. }) => field,
            other => panic!("expected InvalidLayout, got {other:?}"),
        }
    };
    assert_eq!(bad(&|p| p[0].size = 0), "patches[0].size");
    // A 1 x 1 patch holds one texel, so its two triangles must share an edge: swap the second
    // triangles of two pairs so that patch `i` holds two triangles that do not meet.
    let nbrs = mesh.triangle_neighbors();
    let pairs: Vec<usize> = (0..layout.patches.len())
        .filter(|&k| layout.patches[k].tri_b != u32::MAX)
        .collect();
    let (i, j) = pairs
        .iter()
        .flat_map(|&i| pairs.iter().map(move |&j| (i, j)))
        .find(|&(i, j)| {
            let (a, b) = (layout.patches[i].tri_a, layout.patches[j].tri_b);
            i != j && !nbrs[a as usize].contains(&b)
        })
        .expect("two pairs whose triangles do not meet");
    assert_eq!(
        bad(&|p| {
            let (bi, bj) = (p[i].tri_b, p[j].tri_b);
            p[i].tri_b = bj;
            p[j].tri_b = bi;
            p[i].size = 1;
        }),
        format!("patches[{i}].tri_b")
    );
    assert_eq!(bad(&|p| p[1].size = 100_000), "patches[1].size");
    assert_eq!(bad(&|p| p[2].tri_a = 9999), "patches[2].tri_a");
    let dup = layout.patches[0].tri_a;
    assert_eq!(bad(&|p| p[3].tri_a = dup), "patches[3].tri_a");
    assert_eq!(
        bad(&|p| {
            p.pop();
        }),
        "patches"
    );
}

#[test]
fn forced_patch_size_and_leftovers() {
    let mesh = cube(Point3::origin(), 1.0);
    let atlas = Atlas::build(
        &mesh,
        &ring_cameras(3, 32, 30.0),
        &AtlasParams {
            patch_size: Some(5),
            ..Default::default()
        },
    );
    assert!(atlas.patches.iter().all(|p| p.size == 5));
    assert_eq!(atlas.patches.len(), 6, "12 triangles pair into 6 squares");
    assert_eq!(atlas.texel_count, 6 * 25);
    // a mesh with an odd triangle count leaves one lone triangle with an unused half
    let p = vec![
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(0.0, 1.0, 0.0),
        Point3::new(1.0, 1.0, 0.0),
        Point3::new(2.0, 0.0, 0.0),
    ];
    let mesh = Mesh::from_triangles(p, vec![[0, 1, 2], [1, 3, 2], [1, 4, 3]]).unwrap();
    let atlas = Atlas::build(
        &mesh,
        &[],
        &AtlasParams {
            patch_size: Some(4),
            ..Default::default()
        },
    );
    assert_eq!(atlas.patches.len(), 2);
    let lone = atlas
        .patches
        .iter()
        .find(|p| p.tris[1] == u32::MAX)
        .unwrap();
    assert_eq!(
        (0..16)
            .filter(|&k| !atlas.is_texel_used(lone.first_texel + k))
            .count(),
        6
    );
    assert_eq!(atlas.used_texel_count(), 16 + 10);
}

#[test]
fn texel_graph_is_symmetric_and_connects_across_edges() {
    let (mesh, _, atlas) = sphere_atlas();
    let g = atlas.texel_graph();
    assert_eq!(g.offsets.len(), atlas.texel_count + 1);
    let mut cross_patch = 0;
    for t in 0..atlas.texel_count {
        let ns = g.neighbors_of(t);
        assert!(ns.windows(2).all(|w| w[0] < w[1]), "sorted, no duplicates");
        if atlas.is_texel_used(t) {
            assert!(!ns.is_empty(), "texel {t} isolated");
        }
        for &n in ns {
            assert_ne!(n as usize, t);
            assert!(
                g.neighbors_of(n as usize).contains(&(t as u32)),
                "asymmetric {t}-{n}"
            );
            // neighbours are close on the surface
            let d = (atlas.texel_position(t) - atlas.texel_position(n as usize)).norm();
            assert!(d < 0.5, "neighbours {t},{n} {d} apart");
            let (tt, tn) = (atlas.texel_triangle(t), atlas.texel_triangle(n as usize));
            if atlas.triangle_slot(tt as usize).patch != atlas.triangle_slot(tn as usize).patch {
                cross_patch += 1;
            }
        }
    }
    assert!(cross_patch > 0);
    // graph connectivity: BFS from texel 0 reaches every used texel (the sphere is connected)
    assert_eq!(
        reached_from_zero(&g, atlas.texel_count),
        atlas.used_texel_count()
    );
    let _ = mesh;
}

#[test]
fn sample_matrix_rows_sum_to_coverage_and_transpose_is_adjoint() {
    let (mesh, cams, atlas) = sphere_atlas();
    let (raster, m) = view_matrix(&mesh, &cams[1], &atlas);
    assert_eq!(m.rows(), 48 * 48);
    let mut partial = 0;
    for p in 0..m.rows() {
        let (idx, w) = m.row(p);
        let sum: f32 = w.iter().sum();
        assert!((sum - m.coverage(p)).abs() <= 1e-5 + 1e-5 * m.coverage(p));
        assert_eq!(m.coverage(p), raster.coverage(p as u32 % 48, p as u32 / 48));
        assert!(idx.iter().all(|&t| atlas.is_texel_used(t as usize)));
        if m.coverage(p) > 0.0 && m.coverage(p) < 1.0 {
            partial += 1;
        }
    }
    assert!(partial > 10, "silhouette pixels have partial coverage");
    assert_constant_renders_to_coverage(&atlas, &m);
    // <A x, y> = <x, A^T y>
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let x: Vec<[f32; 3]> = (0..atlas.texel_count)
        .map(|_| [rng.random(), rng.random(), rng.random()])
        .collect();
    let y: Vec<[f32; 3]> = (0..m.rows())
        .map(|_| [rng.random(), rng.random(), rng.random()])
        .collect();
    let mut ax = vec![[0.0f32; 3]; m.rows()];
    m.apply(&x, &mut ax);
    let mut aty = vec![[0.0f32; 3]; atlas.texel_count];
    m.apply_transpose(&y, &mut aty);
    for c in 0..3 {
        let l: f64 = ax
            .iter()
            .zip(&y)
            .map(|(a, b)| a[c] as f64 * b[c] as f64)
            .sum();
        let r: f64 = x
            .iter()
            .zip(&aty)
            .map(|(a, b)| a[c] as f64 * b[c] as f64)
            .sum();
        assert!((l - r).abs() <= 1e-6 + 1e-5 * l.abs(), "{l} vs {r}");
    }
}

#[test]
fn rendering_a_linear_field_is_close_and_gather_reads_the_image() {
    // texel value = 3-D position: rendering it back approximates the surface point per pixel
    let mesh = uv_sphere(Point3::origin(), 1.0, 12, 6);
    let cams = ring_cameras(4, 40, 45.0);
    let atlas = Atlas::build(
        &mesh,
        &cams,
        &AtlasParams {
            patch_size: Some(8),
            ..Default::default()
        },
    );
    let raster = rasterize(&mesh, &cams[0], &RasterParams::default());
    let m = SampleMatrix::build(&atlas, &raster);
    let vals: Vec<[f32; 3]> = atlas
        .texel_positions()
        .iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect();
    let mut out = vec![[0.0f32; 3]; m.rows()];
    m.apply(&vals, &mut out);
    let mut n = 0;
    for y in 0..40u32 {
        for x in 0..40u32 {
            let s = raster.samples(x, y).next().unwrap();
            if !s.is_hit() {
                continue;
            }
            n += 1;
            let p = mesh.point_at(s.tri as usize, s.bary.map(|v| v as f64));
            let o = out[(y * 40 + x) as usize];
            let err = (Point3::new(o[0] as f64, o[1] as f64, o[2] as f64) - p).norm();
            // bilinear interpolation of a linear field is exact away from clamped patch borders
            assert!(err < 0.1, "pixel ({x},{y}) error {err}");
        }
    }
    assert!(n > 100);
    // gather: an image equal to its pixel x coordinate gives each visible texel its projection
    let img: Vec<[f32; 3]> = (0..40 * 40)
        .map(|k| [(k % 40) as f32, (k / 40) as f32, 0.0])
        .collect();
    let g = bilinear_gather(&atlas, &cams[0], &img, 40, 40);
    let vis = visible_texels(&atlas, &cams[0], &raster);
    let mut checked = 0;
    for t in 0..atlas.texel_count {
        if !vis[t] {
            continue;
        }
        let (u, v, _) = cams[0].project(&atlas.texel_position(t)).unwrap();
        if u < 0.0 || v < 0.0 || u > 39.0 || v > 39.0 {
            continue;
        }
        checked += 1;
        assert!((g[t][0] as f64 - u).abs() < 1e-3 && (g[t][1] as f64 - v).abs() < 1e-3);
    }
    assert!(checked > 50);
    // convex mesh: a texel is visible exactly when its face looks at the camera
    let centre = cams[0].center();
    let mut facing = 0;
    for t in 0..atlas.texel_count {
        if !atlas.is_texel_used(t) {
            assert!(!vis[t]);
            continue;
        }
        let n = atlas.triangle_normal(atlas.texel_triangle(t) as usize);
        let p = atlas.texel_position(t);
        let f = n.dot(&(centre - p)) > 0.0;
        facing += f as usize;
        assert_eq!(vis[t], f, "texel {t}: visible {} facing {f}", vis[t]);
    }
    assert!(facing > 100);
}

#[test]
fn fused_render_equals_the_sample_matrix() {
    let (mesh, cams, atlas) = sphere_atlas();
    let raster = rasterize(
        &mesh,
        &cams[1],
        &RasterParams {
            samples_per_axis: 3,
            ..Default::default()
        },
    );
    // Texel values that vary across the atlas.
    let texels: Vec<[f32; 3]> = (0..atlas.texel_count)
        .map(|t| {
            let p = atlas.texel_position(t);
            [p.x as f32, p.y as f32 * 0.5 + 0.5, (t % 7) as f32 / 7.0]
        })
        .collect();
    let m = SampleMatrix::build(&atlas, &raster);
    let mut expect = vec![[0.0f32; 3]; m.rows()];
    m.apply(&texels, &mut expect);
    let (rgb, cov) = wavetex_geometry::texels_to_pixels(&atlas, &raster, &texels);
    assert_eq!(rgb.len(), m.rows());
    for p in 0..m.rows() {
        assert_eq!(cov[p], m.coverage(p));
        for c in 0..3 {
            assert!(
                (rgb[p][c] - expect[p][c]).abs() <= 1e-5,
                "pixel {p}: {:?} vs {:?}",
                rgb[p],
                expect[p]
            );
        }
    }
}

/// The smallest class: one texel per joined pair (at the midpoint of the shared edge), or per
/// lone triangle (at its centroid); the operator and the texel graph still cover every triangle.
#[test]
fn size_one_patches_hold_joined_pairs_or_lone_triangles() {
    let mesh = uv_sphere(Point3::origin(), 1.0, 16, 8);
    let cams = ring_cameras(6, 48, 50.0);
    let atlas = Atlas::build(
        &mesh,
        &cams,
        &AtlasParams {
            classes: vec![1],
            ..Default::default()
        },
    );
    let nb = mesh.triangle_neighbors();
    assert!(atlas.patches.iter().all(|p| p.size == 1));
    assert_eq!(atlas.texel_count, atlas.patches.len());
    let mut lone = 0;
    for p in &atlas.patches {
        let [a, b] = p.tris;
        let t = p.first_texel;
        assert_eq!(atlas.texel_triangle(t), a);
        let pos = atlas.texel_position(t);
        if b == u32::MAX {
            lone += 1;
            let [x, y, z] = mesh.triangle_points(a as usize);
            let c = Point3::from((x.coords + y.coords + z.coords) / 3.0);
            assert!((pos - c).norm() < 1e-12, "lone texel at the centroid");
        } else {
            assert!(nb[a as usize].contains(&b), "a 1 x 1 pair shares an edge");
            assert!(atlas.triangle_slot(a as usize).joined);
            let ta = mesh.triangles[a as usize];
            let shared: Vec<u32> = ta
                .iter()
                .copied()
                .filter(|v| mesh.triangles[b as usize].contains(v))
                .collect();
            assert_eq!(shared.len(), 2);
            let mid = Point3::from(
                (mesh.positions[shared[0] as usize].coords
                    + mesh.positions[shared[1] as usize].coords)
                    / 2.0,
            );
            assert!((pos - mid).norm() < 1e-12, "pair texel on the shared edge");
        }
    }
    assert!(
        lone * 10 <= atlas.patches.len(),
        "most triangles are paired"
    );
    // every covered sub-sample reads a texel: rows sum to the coverage, constants stay constant
    let (_, m) = view_matrix(&mesh, &cams[2], &atlas);
    assert_constant_renders_to_coverage(&atlas, &m);
    let covered = (0..m.rows()).filter(|&p| m.coverage(p) > 0.0).count();
    assert!(covered > 100);
    // the texel graph links every texel and is connected over the sphere
    let g = atlas.texel_graph();
    for t in 0..atlas.texel_count {
        assert!(!g.neighbors_of(t).is_empty(), "texel {t} isolated");
        for &n in g.neighbors_of(t) {
            assert!(g.neighbors_of(n as usize).contains(&(t as u32)));
        }
    }
    assert_eq!(
        reached_from_zero(&g, atlas.texel_count),
        atlas.texel_count,
        "graph connected"
    );
    // the layout round-trips, and 1 x 1 pairs survive validation
    let back = Atlas::from_layout(&mesh, &atlas.layout()).unwrap();
    assert_eq!(back.texel_positions(), atlas.texel_positions());
}

/// Neighbours of different size classes still pair along their shared edge: a triangle left
/// without a same-class partner joins a free neighbour, and the pair takes the larger size, so no
/// triangle gets fewer texels than its class.
#[test]
fn leftovers_join_a_neighbour_of_another_class() {
    let mesh = uv_sphere(Point3::origin(), 1.0, 16, 8);
    let nt = mesh.triangles.len();
    // Alternate a large and a tiny footprint: classes 5 (12.5 texels >= 10) and 1 (0.5 >= 0.5).
    let footprints: Vec<f64> = (0..nt)
        .map(|t| if t.is_multiple_of(2) { 10.0 } else { 0.5 })
        .collect();
    let params = AtlasParams {
        texels_per_pixel: 1.0,
        ..Default::default()
    };
    let layout = wavetex_geometry::atlas::plan_layout(&mesh, &footprints, &params);
    let own = |t: u32| if t.is_multiple_of(2) { 5 } else { 1 };
    let nb = mesh.triangle_neighbors();
    let mut joined = 0;
    for p in &layout.patches {
        assert!(p.size >= own(p.tri_a), "{p:?}");
        if p.tri_b != u32::MAX {
            assert!(p.size >= own(p.tri_b), "{p:?}");
            if nb[p.tri_a as usize].contains(&p.tri_b) {
                joined += 1;
            }
        }
    }
    eprintln!("joined {joined} of {} patches", layout.patches.len());
    assert!(joined * 10 >= layout.patches.len() * 9);
    let atlas = Atlas::from_layout(&mesh, &layout).unwrap();
    assert_eq!(atlas.joined_pair_count(), joined);
}

/// A uv sphere whose vertices are moved along the surface by up to `jitter` of the ring
/// spacing (seeded): triangles of every shape, as a decimated scan has.
fn irregular_sphere(seed: u64, jitter: f64) -> Mesh {
    let base = uv_sphere(Point3::origin(), 1.0, 24, 12);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let step = std::f64::consts::PI / 12.0;
    let positions = base
        .positions
        .iter()
        .map(|p| {
            let d = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ) * (jitter * step);
            Point3::from((p.coords + d).normalize())
        })
        .collect();
    Mesh::from_triangles(positions, base.triangles.clone()).expect("jittered sphere")
}

/// Area-weighted mean of the texel map's anisotropy over the triangles.
fn mean_anisotropy(mesh: &Mesh, atlas: &Atlas) -> f64 {
    let (mut sum, mut area) = (0.0, 0.0);
    for t in 0..mesh.triangles.len() {
        let apex = atlas.triangle_slot(t).corners[0] as usize;
        let a = mesh.triangle_area(t);
        sum += a * wavetex_geometry::atlas::apex_anisotropy(mesh, t, apex);
        area += a;
    }
    sum / area
}

#[test]
fn anisotropy_of_known_triangles() {
    use wavetex_geometry::atlas::{apex_anisotropy, best_apex};
    let right = Mesh::from_triangles(
        vec![
            Point3::origin(),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ],
        vec![[0, 1, 2]],
    )
    .unwrap();
    // The right angle on the patch's right angle: an isometry up to scale.
    assert!((apex_anisotropy(&right, 0, 0) - 1.0).abs() < 1e-12);
    // A 45-degree corner there: edges (-1, 1) and (-1, 0), Gram matrix [[2, 1], [1, 1]] with
    // eigenvalues (3 +- sqrt 5) / 2, so the singular values' ratio is (3 + sqrt 5) / 2 = 2.618.
    let golden_sq = (3.0 + 5f64.sqrt()) / 2.0;
    assert!((apex_anisotropy(&right, 0, 1) - golden_sq).abs() < 1e-12);
    assert_eq!(best_apex(&right, 0), 0);
    let h = 3f64.sqrt() / 2.0;
    let equilateral = Mesh::from_triangles(
        vec![
            Point3::origin(),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.5, h, 0.0),
        ],
        vec![[0, 1, 2]],
    )
    .unwrap();
    for k in 0..3 {
        assert!((apex_anisotropy(&equilateral, 0, k) - 3f64.sqrt()).abs() < 1e-12);
    }
}

#[test]
fn shape_pairing_lowers_the_distortion_and_round_trips() {
    use wavetex_geometry::atlas::best_apex;
    use wavetex_geometry::Pairing;
    let cams = ring_cameras(6, 64, 60.0);
    for seed in 0..3 {
        let mesh = irregular_sphere(seed, 0.35);
        let build = |pairing| {
            Atlas::build(
                &mesh,
                &cams,
                &AtlasParams {
                    pairing,
                    ..Default::default()
                },
            )
        };
        let (old, new) = (build(Pairing::Neighbours), build(Pairing::Shape));
        let (a_old, a_new) = (mean_anisotropy(&mesh, &old), mean_anisotropy(&mesh, &new));
        eprintln!(
            "seed {seed}: mean anisotropy {a_old:.3} -> {a_new:.3}, joined {} -> {}, texels {} -> {}",
            old.joined_pair_count(),
            new.joined_pair_count(),
            old.texel_count,
            new.texel_count
        );
        assert!(a_new < 0.93 * a_old, "seed {seed}: {a_old} -> {a_new}");
        for t in 0..mesh.triangles.len() {
            let slot = new.triangle_slot(t);
            if !slot.joined {
                assert_eq!(
                    slot.corners[0] as usize,
                    best_apex(&mesh, t),
                    "triangle {t}"
                );
            } else {
                // A joined triangle's apex is opposite the edge it shares with its partner.
                let p = new.patches[slot.patch as usize];
                let other = p.tris[1 - slot.slot as usize];
                let v = mesh.triangles[t];
                let apex = v[slot.corners[0] as usize];
                assert!(!mesh.triangles[other as usize].contains(&apex));
            }
        }
        // The layout (with its rule) rebuilds the same atlas, through JSON too.
        let json = serde_json::to_string(&new.layout()).unwrap();
        let back: AtlasLayout = serde_json::from_str(&json).unwrap();
        assert_eq!(back.pairing, Pairing::Shape);
        let rebuilt = Atlas::from_layout(&mesh, &back).unwrap();
        assert_eq!(rebuilt.texel_positions(), new.texel_positions());
        assert_eq!(rebuilt.texel_barycentric(7), new.texel_barycentric(7));
        // A layout written before the rule existed means the old corners.
        let mut v: serde_json::Value = serde_json::to_value(old.layout()).unwrap();
        v.as_object_mut().unwrap().remove("pairing");
        let legacy: AtlasLayout = serde_json::from_value(v).unwrap();
        assert_eq!(legacy.pairing, Pairing::Neighbours);
        let rebuilt = Atlas::from_layout(&mesh, &legacy).unwrap();
        assert_eq!(rebuilt.texel_positions(), old.texel_positions());
    }
}
