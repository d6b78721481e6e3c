//! Alignment of turntable range scans: multi-view point-to-plane ICP.
//!
//! 1. Per scan: a k-d tree, normals by local PCA (the `normal_k` nearest points, oriented towards
//!    the sensor) and a fixed, evenly strided sample of points with usable normals.
//! 2. Overlap at the guessed poses: for every ordered pair, the fraction of one scan's samples that
//!    find a point of the other within the initial gate with agreeing normals. Pairs above
//!    `min_overlap` (either direction) are constrained; a scan in no pair is an error.
//! 3. Joint Gauss-Newton over all poses at once (a bundle of pairwise point-to-plane constraints,
//!    both directions of every overlapping pair, so the loop around the turntable is closed and
//!    drift cannot accumulate): residual `r = m . (P_j p - P_i q)` with `m` the normal at `q`,
//!    Huber-weighted, correspondences gated by distance (the gate shrinks from `gate_start` to
//!    `gate_end` point spacings) and normal agreement. Scan 0 is held during the solve; afterwards
//!    one rigid transform moves the whole set to agree best with all the guesses (the absolute
//!    frame is not observable from the scans, only through the guesses).
//! 4. Checks per scan: inlier fraction, RMS against the set's median and how far the result moved
//!    from the guess. A scan that fails is reported, dropped and the rest aligned again without it.
//!
//! The per-pair work runs on rayon; contributions are summed in pair order, so the result does not
//! depend on the thread count.

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Matrix6, Point3, Rotation3, Translation3, UnitQuaternion,
    Vector3, Vector6,
};
use rayon::prelude::*;

use crate::error::{Result, ScanError};
use crate::io::Scan;
use crate::kdtree::KdTree;

/// Settings of [`align`].
#[derive(Debug, Clone, PartialEq)]
pub struct AlignParams {
    /// Neighbours used for each normal (local PCA).
    pub normal_k: usize,
    /// Points sampled per scan as correspondence sources.
    pub samples_per_scan: usize,
    /// Initial correspondence gate, in median point spacings (must cover the guess error).
    pub gate_start: f64,
    /// Final correspondence gate, in median point spacings.
    pub gate_end: f64,
    /// Factor the gate shrinks by per iteration.
    pub gate_shrink: f64,
    /// Huber threshold, in median point spacings.
    pub huber: f64,
    /// Smallest cosine between the normals of a correspondence.
    pub normal_cos: f64,
    /// Smallest overlap fraction for a pair to be constrained.
    pub min_overlap: f64,
    /// Gauss-Newton iterations at most.
    pub max_iterations: usize,
    /// Stop once the largest pose update is below this (radians; translations divided by 100
    /// point spacings), after the gate has reached `gate_end`.
    pub tolerance: f64,
    /// While the gate is still shrinking only every `coarse_stride`-th sample is used.
    pub coarse_stride: usize,
    /// A scan with fewer inlier samples than this fraction fails the checks.
    pub min_inlier_fraction: f64,
    /// A scan whose RMS exceeds this multiple of the median scan RMS fails the checks.
    pub max_rms_ratio: f64,
    /// A scan that moved more than this from its guess (degrees) fails the checks.
    pub max_move_deg: f64,
}

impl Default for AlignParams {
    fn default() -> Self {
        AlignParams {
            normal_k: 16,
            samples_per_scan: 4000,
            gate_start: 6.0,
            gate_end: 1.0,
            gate_shrink: 0.75,
            huber: 0.25,
            normal_cos: 0.7,
            min_overlap: 0.1,
            max_iterations: 30,
            tolerance: 5e-6,
            coarse_stride: 4,
            min_inlier_fraction: 0.15,
            max_rms_ratio: 3.0,
            max_move_deg: 6.0,
        }
    }
}

/// Result for one scan.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanAlignment {
    /// Aligned pose (sensor to world).
    pub pose: Isometry3<f64>,
    /// RMS point-to-plane residual of its inlier correspondences (scene units).
    pub rms: f64,
    /// Fraction of its samples with an inlier correspondence.
    pub inlier_fraction: f64,
    /// Scans it was constrained against.
    pub neighbours: Vec<usize>,
    /// Rotation from guess to result, degrees.
    pub moved_deg: f64,
    /// Translation from guess to result.
    pub moved: f64,
    /// Passed the checks.
    pub converged: bool,
}

/// Result of [`align`].
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// Per scan, in input order.
    pub scans: Vec<ScanAlignment>,
    /// Why scans failed the checks, each naming the scan.
    pub warnings: Vec<String>,
    /// Gauss-Newton iterations of the final solve.
    pub iterations: usize,
    /// Median point spacing (scene units) that the gates are measured in.
    pub spacing: f64,
}

/// A scan prepared for ICP: tree, normals, samples.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// Points in the sensor frame.
    pub points: Vec<Point3<f64>>,
    /// Unit normals (zero where PCA failed).
    pub normals: Vec<Vector3<f64>>,
    /// Tree over `points`.
    pub tree: KdTree,
    /// Indices of the sample points.
    pub samples: Vec<u32>,
    /// Median distance to the nearest neighbour.
    pub spacing: f64,
}

/// Normals by PCA over the `k` nearest points, oriented towards the sensor origin.
pub fn estimate_normals(points: &[Point3<f64>], tree: &KdTree, k: usize) -> Vec<Vector3<f64>> {
    normals_and_spacing(points, tree, k).0
}

/// [`estimate_normals`] and, from the same neighbour queries, each point's distance to its
/// nearest other point (one k-nearest query per point instead of two).
fn normals_and_spacing(
    points: &[Point3<f64>],
    tree: &KdTree,
    k: usize,
) -> (Vec<Vector3<f64>>, Vec<f64>) {
    points
        .par_iter()
        .map_init(Vec::new, |nb, p| {
            tree.k_nearest(p, k.max(2), nb);
            let nearest = nb.get(1).map_or(0.0, |e| e.1.sqrt());
            (normal_of(points, p, &nb[..nb.len().min(k)]), nearest)
        })
        .unzip()
}

fn normal_of(points: &[Point3<f64>], p: &Point3<f64>, nb: &[(usize, f64)]) -> Vector3<f64> {
    if nb.len() < 3 {
        return Vector3::zeros();
    }
    let mut c = Vector3::zeros();
    for &(i, _) in nb.iter() {
        c += points[i].coords;
    }
    c /= nb.len() as f64;
    let mut cov = Matrix3::zeros();
    for &(i, _) in nb.iter() {
        let d = points[i].coords - c;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let (mut imin, mut imid) = (0, 1);
    for j in 0..3 {
        if eig.eigenvalues[j] < eig.eigenvalues[imin] {
            imin = j;
        }
    }
    for j in 0..3 {
        if j != imin && (imid == imin || eig.eigenvalues[j] < eig.eigenvalues[imid]) {
            imid = j;
        }
    }
    // A line-like neighbourhood has no defined plane.
    if eig.eigenvalues[imid] <= 1e-12 || !eig.eigenvalues[imin].is_finite() {
        return Vector3::zeros();
    }
    let mut n: Vector3<f64> = eig.eigenvectors.column(imin).into();
    if n.dot(&p.coords) > 0.0 {
        n = -n;
    }
    n.normalize()
}

/// Builds the tree, normals and samples of one scan.
pub fn prepare(scan: &Scan, params: &AlignParams) -> Result<Prepared> {
    let needed = params.normal_k.max(3) + 1;
    if scan.points.len() < needed {
        return Err(ScanError::TooFewPoints {
            path: scan.path.clone(),
            points: scan.points.len(),
            needed,
        });
    }
    let tree = KdTree::new(&scan.points);
    let (normals, mut nn) = normals_and_spacing(&scan.points, &tree, params.normal_k);
    let mid = nn.len() / 2;
    nn.select_nth_unstable_by(mid, f64::total_cmp);
    let spacing = nn[mid];
    let valid: Vec<u32> = (0..scan.points.len() as u32)
        .filter(|&i| normals[i as usize] != Vector3::zeros())
        .collect();
    let take = params.samples_per_scan.min(valid.len()).max(1);
    let samples = (0..take).map(|s| valid[s * valid.len() / take]).collect();
    Ok(Prepared {
        points: scan.points.clone(),
        normals,
        tree,
        samples,
        spacing,
    })
}

/// Statistics of the correspondences from `src` samples into `dst` at the given poses.
#[derive(Debug, Clone, Default)]
struct PairTerms {
    h: [[Matrix6<f64>; 2]; 2],
    g: [Vector6<f64>; 2],
    inliers: Vec<bool>,
    sum_r2: f64,
    count: usize,
}

/// Correspondences of `src` samples in `dst` (indices into the pose slice), with Gauss-Newton
/// blocks: index 0 = dst (i), 1 = src (j).
/// How correspondences are gated and weighted.
#[derive(Debug, Clone, Copy)]
struct Gating {
    gate: f64,
    huber: f64,
    normal_cos: f64,
    with_blocks: bool,
    stride: usize,
}

fn pair_terms(
    dst: &Prepared,
    src: &Prepared,
    pose_dst: &Isometry3<f64>,
    pose_src: &Isometry3<f64>,
    gating: Gating,
) -> PairTerms {
    let Gating {
        gate,
        huber,
        normal_cos,
        with_blocks,
        stride,
    } = gating;
    let rel = pose_dst.inverse() * pose_src;
    let mut t = PairTerms {
        inliers: vec![false; src.samples.len()],
        ..Default::default()
    };
    let rot_dst = pose_dst.rotation;
    for (k, &s) in src.samples.iter().enumerate().step_by(stride.max(1)) {
        let p = src.points[s as usize];
        let q_local = rel * p;
        let Some((qi, _)) = dst.tree.nearest(&q_local, gate) else {
            continue;
        };
        let nq = dst.normals[qi];
        if nq == Vector3::zeros() {
            continue;
        }
        let np = rel.rotation * src.normals[s as usize];
        if np.dot(&nq) < normal_cos {
            continue;
        }
        let r = nq.dot(&(q_local - dst.points[qi]));
        t.inliers[k] = true;
        t.sum_r2 += r * r;
        t.count += 1;
        if !with_blocks {
            continue;
        }
        let w = if r.abs() <= huber {
            1.0
        } else {
            huber / r.abs()
        };
        let a = pose_src * p;
        let m = rot_dst * nq;
        let am = a.coords.cross(&m);
        let jrow = Vector6::new(am.x, am.y, am.z, m.x, m.y, m.z);
        let hh = jrow * jrow.transpose() * w;
        let gg = jrow * (w * r);
        // J_src = jrow, J_dst = -jrow.
        t.h[1][1] += hh;
        t.h[0][0] += hh;
        t.h[0][1] -= hh;
        t.h[1][0] -= hh;
        t.g[1] += gg;
        t.g[0] -= gg;
    }
    t
}

fn apply_twist(pose: &Isometry3<f64>, x: &[f64]) -> Isometry3<f64> {
    let w = Vector3::new(x[0], x[1], x[2]);
    let v = Vector3::new(x[3], x[4], x[5]);
    let delta = Isometry3::from_parts(Translation3::from(v), UnitQuaternion::from_scaled_axis(w));
    delta * pose
}

/// Poses, constrained pairs and iterations of one solve.
type Solved = (Vec<Isometry3<f64>>, Vec<(usize, usize)>, usize);

/// Aligns scans given their prepared data and guesses; `active[k] = false` leaves scan `k` out.
fn solve(
    prepared: &[Prepared],
    guesses: &[Isometry3<f64>],
    active: &[bool],
    spacing: f64,
    params: &AlignParams,
    paths: &[std::path::PathBuf],
) -> Result<Solved> {
    let n = prepared.len();
    let gate0 = params.gate_start * spacing;
    // Overlap at the guesses.
    let ordered: Vec<(usize, usize)> = (0..n)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .filter(|&(i, j)| i != j && active[i] && active[j])
        .collect();
    let overlaps: Vec<f64> = ordered
        .par_iter()
        .map(|&(i, j)| {
            let t = pair_terms(
                &prepared[i],
                &prepared[j],
                &guesses[i],
                &guesses[j],
                Gating {
                    gate: gate0,
                    huber: 0.0,
                    normal_cos: params.normal_cos,
                    with_blocks: false,
                    stride: 4,
                },
            );
            t.count as f64 / prepared[j].samples.len().div_ceil(4) as f64
        })
        .collect();
    let mut ov = vec![vec![0.0; n]; n];
    for (&(i, j), &o) in ordered.iter().zip(&overlaps) {
        ov[i][j] = o;
    }
    let mut pairs = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            if active[i] && active[j] && ov[i][j].max(ov[j][i]) >= params.min_overlap {
                pairs.push((i, j));
            }
        }
    }
    for k in (0..n).filter(|&k| active[k]) {
        if !pairs.iter().any(|&(i, j)| i == k || j == k) {
            let best = (0..n)
                .filter(|&o| o != k)
                .map(|o| ov[o][k].max(ov[k][o]))
                .fold(0.0, f64::max);
            return Err(ScanError::NoOverlap {
                index: k,
                file: paths[k].clone(),
                best_overlap: 100.0 * best,
            });
        }
    }
    // Connectivity from the first active scan.
    let anchor = (0..n).find(|&k| active[k]).unwrap_or(0);
    let mut seen = vec![false; n];
    seen[anchor] = true;
    let mut stack = vec![anchor];
    while let Some(k) = stack.pop() {
        for &(i, j) in &pairs {
            for (a, b) in [(i, j), (j, i)] {
                if a == k && !seen[b] {
                    seen[b] = true;
                    stack.push(b);
                }
            }
        }
    }
    if let Some(k) = (0..n).find(|&k| active[k] && !seen[k]) {
        return Err(ScanError::NoOverlap {
            index: k,
            file: paths[k].clone(),
            best_overlap: 0.0,
        });
    }
    let directed: Vec<(usize, usize)> = pairs.iter().flat_map(|&(i, j)| [(i, j), (j, i)]).collect();
    // Variables: every active scan but the anchor.
    let mut var = vec![usize::MAX; n];
    let mut nv = 0;
    for k in 0..n {
        if active[k] && k != anchor {
            var[k] = nv;
            nv += 1;
        }
    }
    let mut poses = guesses.to_vec();
    let mut gate = gate0;
    let huber = params.huber * spacing;
    let mut iterations = 0;
    // Translations are compared with rotations at the scale of the point sets.
    let scale = 100.0 * spacing.max(1e-12);
    for it in 0..params.max_iterations {
        iterations = it + 1;
        let at_end = gate <= params.gate_end * spacing * 1.0001;
        let terms: Vec<PairTerms> = directed
            .par_iter()
            .map(|&(i, j)| {
                pair_terms(
                    &prepared[i],
                    &prepared[j],
                    &poses[i],
                    &poses[j],
                    Gating {
                        gate,
                        huber,
                        normal_cos: params.normal_cos,
                        with_blocks: true,
                        stride: if at_end { 1 } else { params.coarse_stride },
                    },
                )
            })
            .collect();
        let mut h = DMatrix::<f64>::zeros(6 * nv, 6 * nv);
        let mut g = DVector::<f64>::zeros(6 * nv);
        for (&(i, j), t) in directed.iter().zip(&terms) {
            let idx = [var[i], var[j]];
            for a in 0..2 {
                if idx[a] == usize::MAX {
                    continue;
                }
                let ra = 6 * idx[a];
                let mut gs = g.rows_mut(ra, 6);
                gs += t.g[a];
                for (b, &ib) in idx.iter().enumerate() {
                    if ib == usize::MAX {
                        continue;
                    }
                    let rb = 6 * ib;
                    let mut blk = h.view_mut((ra, rb), (6, 6));
                    blk += t.h[a][b];
                }
            }
        }
        // Light Levenberg damping keeps weakly constrained directions in place.
        let damp = 1e-6
            * (0..6 * nv)
                .map(|k| h[(k, k)])
                .fold(0.0, f64::max)
                .max(1e-12);
        for k in 0..6 * nv {
            h[(k, k)] += damp;
        }
        let Some(chol) = h.cholesky() else {
            return Err(ScanError::Numerical {
                context: "alignment".into(),
                message: format!("normal equations singular at iteration {iterations}"),
            });
        };
        let x = chol.solve(&(-g));
        if x.iter().any(|v| !v.is_finite()) {
            return Err(ScanError::Numerical {
                context: "alignment".into(),
                message: format!("non-finite update at iteration {iterations}"),
            });
        }
        let mut biggest = 0.0f64;
        for k in 0..n {
            if var[k] == usize::MAX {
                continue;
            }
            let xs = x.rows(6 * var[k], 6);
            let xs: Vec<f64> = xs.iter().copied().collect();
            biggest = biggest
                .max(Vector3::new(xs[0], xs[1], xs[2]).norm())
                .max(Vector3::new(xs[3], xs[4], xs[5]).norm() / scale);
            poses[k] = apply_twist(&poses[k], &xs);
        }
        if std::env::var_os("WAVETEX_SCAN_DEBUG").is_some() {
            eprintln!("iteration {iterations}: gate {gate:.4} update {biggest:.3e}");
        }
        if at_end && biggest < params.tolerance {
            break;
        }
        gate = (gate * params.gate_shrink).max(params.gate_end * spacing);
    }
    // Gauge: the one rigid motion that brings the set closest to all guesses.
    let act: Vec<usize> = (0..n).filter(|&k| active[k]).collect();
    let est: Vec<Isometry3<f64>> = act.iter().map(|&k| poses[k]).collect();
    let gs: Vec<Isometry3<f64>> = act.iter().map(|&k| guesses[k]).collect();
    let gauge = best_fit_gauge(&est, &gs);
    for &k in &act {
        poses[k] = gauge * poses[k];
    }
    Ok((poses, pairs, iterations))
}

/// Rotation angle (degrees) and translation distance between two poses.
pub fn pose_difference(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let r = a.rotation * b.rotation.inverse();
    (
        r.angle().to_degrees(),
        (a.translation.vector - b.translation.vector).norm(),
    )
}

/// The rigid motion `G` of the whole set that brings `poses` closest to `truth` (chordal mean of
/// the rotation differences, then the mean translation difference).
pub fn best_fit_gauge(poses: &[Isometry3<f64>], truth: &[Isometry3<f64>]) -> Isometry3<f64> {
    let n = poses.len().min(truth.len());
    let mut rsum = Matrix3::zeros();
    for k in 0..n {
        rsum += (truth[k].rotation * poses[k].rotation.inverse())
            .to_rotation_matrix()
            .into_inner();
    }
    let svd = rsum.svd(true, true);
    let (u, vt) = (svd.u.unwrap_or_default(), svd.v_t.unwrap_or_default());
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let rg = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(u * d * vt));
    let mut tsum = Vector3::zeros();
    for k in 0..n {
        tsum += truth[k].translation.vector - rg * poses[k].translation.vector;
    }
    Isometry3::from_parts(Translation3::from(tsum / n.max(1) as f64), rg)
}

/// Per-pose errors against `truth` after the one rigid motion of the whole set that fits it best
/// (the frame of aligned scans is only defined up to that motion): `(degrees, distance)` per scan.
pub fn pose_errors_gauge_free(
    poses: &[Isometry3<f64>],
    truth: &[Isometry3<f64>],
) -> Vec<(f64, f64)> {
    let g = best_fit_gauge(poses, truth);
    poses
        .iter()
        .zip(truth)
        .map(|(p, t)| pose_difference(&(g * p), t))
        .collect()
}

/// Aligns the scans (see the module docs). Errors: a scan with too few points, a scan that
/// overlaps no other at its guess, a singular system. Scans failing the checks are reported in
/// [`Alignment::warnings`] and keep their guess.
pub fn align(scans: &[Scan], params: &AlignParams) -> Result<Alignment> {
    let prepared: Vec<Prepared> = scans
        .iter()
        .map(|s| prepare(s, params))
        .collect::<Result<_>>()?;
    align_prepared(scans, &prepared, params)
}

/// [`align`] on already prepared scans (for benchmarks and repeated runs).
pub fn align_prepared(
    scans: &[Scan],
    prepared: &[Prepared],
    params: &AlignParams,
) -> Result<Alignment> {
    let n = scans.len();
    let guesses: Vec<Isometry3<f64>> = scans.iter().map(|s| s.guess).collect();
    let paths: Vec<std::path::PathBuf> = scans.iter().map(|s| s.path.clone()).collect();
    let mut spacings: Vec<f64> = prepared.iter().map(|p| p.spacing).collect();
    spacings.sort_by(f64::total_cmp);
    let spacing = spacings[n / 2];
    if n < 2 {
        return Err(ScanError::NoOverlap {
            index: 0,
            file: paths.first().cloned().unwrap_or_default(),
            best_overlap: 0.0,
        });
    }
    let mut active = vec![true; n];
    let mut warnings = Vec::new();
    loop {
        let (poses, pairs, iterations) =
            solve(prepared, &guesses, &active, spacing, params, &paths)?;
        let gate = params.gate_end * spacing;
        let mut scans_out = Vec::with_capacity(n);
        for k in 0..n {
            let neighbours: Vec<usize> = pairs
                .iter()
                .filter_map(|&(i, j)| (i == k).then_some(j).or((j == k).then_some(i)))
                .collect();
            let mut hit = vec![false; prepared[k].samples.len()];
            let (mut s2, mut cnt) = (0.0, 0usize);
            for &o in &neighbours {
                let t = pair_terms(
                    &prepared[o],
                    &prepared[k],
                    &poses[o],
                    &poses[k],
                    Gating {
                        gate,
                        huber: 0.0,
                        normal_cos: params.normal_cos,
                        with_blocks: false,
                        stride: 1,
                    },
                );
                s2 += t.sum_r2;
                cnt += t.count;
                for (h, &b) in hit.iter_mut().zip(&t.inliers) {
                    *h |= b;
                }
            }
            let inlier_fraction =
                hit.iter().filter(|&&b| b).count() as f64 / hit.len().max(1) as f64;
            let (moved_deg, moved) = pose_difference(&poses[k], &guesses[k]);
            scans_out.push(ScanAlignment {
                pose: poses[k],
                rms: if cnt > 0 {
                    (s2 / cnt as f64).sqrt()
                } else {
                    f64::INFINITY
                },
                inlier_fraction,
                neighbours,
                moved_deg,
                moved,
                converged: active[k],
            });
        }
        let mut rms: Vec<f64> = (0..n)
            .filter(|&k| active[k])
            .map(|k| scans_out[k].rms)
            .collect();
        rms.sort_by(f64::total_cmp);
        let median = rms[rms.len() / 2];
        let mut failed = Vec::new();
        for k in (0..n).filter(|&k| active[k]) {
            let s = &scans_out[k];
            let mut why = Vec::new();
            if s.inlier_fraction < params.min_inlier_fraction {
                why.push(format!(
                    "only {:.0}% of its points match an overlapping scan",
                    100.0 * s.inlier_fraction
                ));
            }
            if s.rms.is_nan() || s.rms > params.max_rms_ratio * median {
                why.push(format!(
                    "residual {:.4} is {:.1}x the median {:.4}",
                    s.rms,
                    s.rms / median,
                    median
                ));
            }
            if s.moved_deg > params.max_move_deg {
                why.push(format!(
                    "moved {:.1} deg from its guess (more than {} deg)",
                    s.moved_deg, params.max_move_deg
                ));
            }
            if !why.is_empty() {
                failed.push((k, why.join("; ")));
            }
        }
        let remaining = active.iter().filter(|&&a| a).count() - failed.len();
        if failed.is_empty() || remaining < 2 {
            for (k, why) in &failed {
                scans_out[*k].converged = false;
                warnings.push(format!(
                    "scan {k} ({}): did not converge: {why}",
                    paths[*k].display()
                ));
            }
            for k in (0..n).filter(|&k| !active[k]) {
                scans_out[k].pose = guesses[k];
                scans_out[k].moved_deg = 0.0;
                scans_out[k].moved = 0.0;
            }
            return Ok(Alignment {
                scans: scans_out,
                warnings,
                iterations,
                spacing,
            });
        }
        for (k, why) in failed {
            warnings.push(format!(
                "scan {k} ({}): did not converge, left at its guess and the others aligned without it: {why}",
                paths[k].display()
            ));
            active[k] = false;
        }
    }
}

/// `file` with `sensor_to_world`, the per-scan residuals and the warnings of `result` filled in
/// (the schema of `scans.json`).
pub fn aligned_file(file: &crate::io::ScansFile, result: &Alignment) -> crate::io::ScansFile {
    let mut out = file.clone();
    for (entry, s) in out.scans.iter_mut().zip(&result.scans) {
        entry.sensor_to_world = Some(crate::io::isometry_to_matrix(&s.pose));
        entry.residual = Some(crate::io::ScanResidual {
            rms: s.rms,
            inlier_fraction: s.inlier_fraction,
            neighbours: s.neighbours.clone(),
            moved_deg: s.moved_deg,
            moved: s.moved,
            converged: s.converged,
        });
    }
    out.warnings = result.warnings.clone();
    out
}
