//! Normals refined from the highlights: recovered on a synthetic sphere whose given normals are
//! tilted from the ones its images were rendered with (a mesh coarser than the object).

mod common;

use nalgebra::Vector3;
use wavetex_reflectance::{fit, refine_from_highlights, FitParams, HighlightParams, TexelStatus};

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b)).to_degrees()
}

fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// The true normals tilted by a smooth field of about 3 degrees (up to 4.2), different in
/// direction over the surface: what a decimated mesh's interpolated normals get wrong.
fn tilted(normals: &[Vector3<f64>], positions: &[nalgebra::Point3<f64>]) -> Vec<Vector3<f64>> {
    let tilt = 3.0f64.to_radians().tan();
    normals
        .iter()
        .zip(positions)
        .map(|(n, p)| {
            let a = if n.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let t1 = (a - n * n.dot(&a)).normalize();
            let t2 = n.cross(&t1);
            let (u, w) = ((3.0 * p.x + 2.0 * p.y).sin(), (2.5 * p.z - p.y).cos());
            (n + (t1 * u + t2 * w) * tilt).normalize()
        })
        .collect()
}

/// Fitted with the tilted normals (one shared material), the highlights bring the searched
/// texels' normals back: median error below 1 degree and 90th percentile below 2 (from about
/// 2.8; the prior toward the given normal keeps a bias of about a sixth of the tilt: measured
/// 0.51 and 1.39), and the other texels that moved closer than they started on average.
#[test]
fn tilted_normals_are_recovered_from_the_highlights() {
    let coat = |_: f64, _: f64| ([0.15, 0.12, 0.10], 0.1);
    let mut syn = common::sphere_with(30, 60, 36, 3, 0.002, 31, coat);
    let truth = syn.normals.clone();
    syn.normals = tilted(&truth, &syn.positions);
    let params = FitParams::default();
    let (fitted, report) = fit(&syn.input(), &params).unwrap();
    let m = report.materials.as_ref().expect("materials report");
    assert_eq!(m.materials.len(), 1, "{m:?}");
    let hp = HighlightParams::default();
    let (refined, hrep) =
        refine_from_highlights(&syn.input(), &fitted, &report, &params, &hp).unwrap();
    println!("{hrep:?}");
    let searched: Vec<usize> = (0..truth.len())
        .filter(|&t| fitted.status[t] == TexelStatus::Fitted)
        .collect();
    // Every fitted texel is searched, and some that saw one or two highlights.
    assert!(hrep.searched > searched.len(), "{hrep:?}");
    assert!(searched.len() > 200, "{} fitted texels", searched.len());
    let before: Vec<f64> = searched
        .iter()
        .map(|&t| angle_deg(&syn.normals[t], &truth[t]))
        .collect();
    let after: Vec<f64> = searched
        .iter()
        .map(|&t| angle_deg(&refined[t], &truth[t]))
        .collect();
    let (b50, a50, a90) = (
        percentile(before.clone(), 0.5),
        percentile(after.clone(), 0.5),
        percentile(after.clone(), 0.9),
    );
    println!("error before median {b50:.2}, after median {a50:.2} p90 {a90:.2} deg");
    assert!(b50 > 2.0, "the tilt is {b50} degrees");
    assert!(a50 < 1.0, "median error after {a50} degrees");
    assert!(a90 < 2.0, "90th percentile after {a90} degrees");
    assert!(hrep.rms_after < hrep.rms_before, "{hrep:?}");
    // The texels that were not fitted but moved (searched with their neighbours' lobe, or
    // given their neighbours' correction) came closer to the truth on average.
    let others: Vec<usize> = (0..truth.len())
        .filter(|&t| fitted.status[t] != TexelStatus::Fitted && refined[t] != syn.normals[t])
        .collect();
    assert!(others.len() >= hrep.filled, "{hrep:?}");
    let gain: f64 = others
        .iter()
        .map(|&t| angle_deg(&syn.normals[t], &truth[t]) - angle_deg(&refined[t], &truth[t]))
        .sum::<f64>()
        / others.len().max(1) as f64;
    println!(
        "{} other texels moved, {gain:.2} degrees closer on average",
        others.len()
    );
    assert!(
        gain > 0.0,
        "the other texels moved away from the truth by {}",
        -gain
    );
}

/// Given the normals the images were rendered with, the search leaves them within the noise:
/// median change below 0.3 degrees.
#[test]
fn exact_normals_stay() {
    let coat = |_: f64, _: f64| ([0.15, 0.12, 0.10], 0.1);
    let syn = common::sphere_with(30, 60, 36, 3, 0.002, 32, coat);
    let params = FitParams::default();
    let (fitted, report) = fit(&syn.input(), &params).unwrap();
    let (_, hrep) = refine_from_highlights(
        &syn.input(),
        &fitted,
        &report,
        &params,
        &HighlightParams::default(),
    )
    .unwrap();
    println!("{hrep:?}");
    assert!(hrep.searched > 200, "{hrep:?}");
    assert!(hrep.change_median_deg < 0.3, "{hrep:?}");
}
