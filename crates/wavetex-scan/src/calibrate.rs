//! Camera calibration from checkerboard photographs (Zhang's method).
//!
//! 1. Corners: saddle points of the blurred image (`Ixy^2 - Ixx Iyy`, non-maximum suppressed),
//!    kept when a circle around them crosses the local mean four times (an X junction; the board's
//!    outer L corners and edges do not), refined to sub-pixel precision by the gradient
//!    orthogonality iteration (OpenCV's `cornerSubPix`).
//! 2. The board: a lattice grown from the corner nearest the centroid, each step predicted from
//!    the local spacing. An image counts only when the full `columns x rows` lattice is found
//!    (boards that leave the frame are skipped with a warning naming the image).
//! 3. Zhang's closed form (homographies by normalized DLT, `B = K^-T K^-1`, board poses).
//! 4. Levenberg-Marquardt over fx, fy, cx, cy, k1, k2, p1, p2 (OpenCV's distortion model) and every
//!    board pose; the reprojection RMSE is reported overall and per image.
//!
//! [`undistort_image`] resamples a photograph to the distortion-free pinhole camera with the same
//! intrinsics (the capture format's cameras are distortion-free).

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector, Matrix3, Point2, Rotation3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{io_err, Result, ScanError};

/// Settings of [`calibrate`] and [`detect_board`].
#[derive(Debug, Clone, PartialEq)]
pub struct CalibParams {
    /// Gaussian blur before the saddle response, pixels.
    pub blur_sigma: f64,
    /// Half size of the sub-pixel refinement window, pixels.
    pub subpix_half: i32,
    /// Gaussian blur of the image the sub-pixel refinement reads (0: none).
    pub subpix_sigma: f64,
    /// Half size of the window of the final point-symmetry refinement (0: off).
    pub symmetric_half: i32,
    /// Radius of the X-junction test circle, pixels.
    pub junction_radius: f64,
    /// Saddle response threshold relative to the image's largest response.
    pub response_threshold: f64,
    /// Fewest boards to calibrate from.
    pub min_boards: usize,
    /// Fewest corners for a (partial) board to be used.
    pub min_corners: usize,
    /// Rounds of corner refinement in the undistorted image followed by a new fit.
    pub undistorted_rounds: usize,
    /// Levenberg-Marquardt iterations at most.
    pub max_iterations: usize,
    /// Estimate tangential distortion (p1, p2); otherwise they stay 0.
    pub tangential: bool,
}

impl Default for CalibParams {
    fn default() -> Self {
        CalibParams {
            blur_sigma: 1.0,
            subpix_half: 5,
            subpix_sigma: 0.7,
            symmetric_half: 5,
            junction_radius: 4.0,
            response_threshold: 0.03,
            min_boards: 3,
            min_corners: 12,
            undistorted_rounds: 2,
            max_iterations: 100,
            tangential: true,
        }
    }
}

/// The checkerboard of `calib.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Checkerboard {
    /// Inner corners `[columns, rows]`.
    pub inner_corners: [usize; 2],
    /// Square size (scene units).
    pub square_m: f64,
}

/// `calib.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibSet {
    /// The board.
    pub checkerboard: Checkerboard,
    /// Image files, relative to the folder of `calib.json`.
    pub images: Vec<String>,
}

impl CalibSet {
    /// Reads and validates `calib.json`.
    pub fn load(path: &Path) -> Result<CalibSet> {
        let bytes = std::fs::read(path).map_err(io_err(path))?;
        let set: CalibSet = serde_json::from_slice(&bytes).map_err(|e| ScanError::Decode {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let invalid = |field: &str, message: String| ScanError::Invalid {
            path: path.to_path_buf(),
            field: field.into(),
            message,
        };
        let [c, r] = set.checkerboard.inner_corners;
        if c < 2 || r < 2 || c > 100 || r > 100 {
            return Err(invalid(
                "checkerboard.inner_corners",
                format!("[{c}, {r}]: each must be between 2 and 100"),
            ));
        }
        if !(set.checkerboard.square_m.is_finite() && set.checkerboard.square_m > 0.0) {
            return Err(invalid(
                "checkerboard.square_m",
                format!("{} must be positive", set.checkerboard.square_m),
            ));
        }
        if set.images.is_empty() {
            return Err(invalid("images", "no image listed".into()));
        }
        Ok(set)
    }
}

/// Intrinsics and distortion (OpenCV model: radial k1, k2; tangential p1, p2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
    /// Radial r^2 coefficient.
    pub k1: f64,
    /// Radial r^4 coefficient.
    pub k2: f64,
    /// Tangential p1.
    pub p1: f64,
    /// Tangential p2.
    pub p2: f64,
}

impl Intrinsics {
    /// Distorts normalized image coordinates.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        distort(&[self.k1, self.k2, self.p1, self.p2], x, y)
    }

    /// Pixel of a point in camera coordinates.
    pub fn project(&self, p: &Vector3<f64>) -> (f64, f64) {
        let (xd, yd) = self.distort(p.x / p.z, p.y / p.z);
        (self.fx * xd + self.cx, self.fy * yd + self.cy)
    }
}

fn distort(k: &[f64; 4], x: f64, y: f64) -> (f64, f64) {
    let r2 = x * x + y * y;
    let radial = 1.0 + k[0] * r2 + k[1] * r2 * r2;
    (
        x * radial + 2.0 * k[2] * x * y + k[3] * (r2 + 2.0 * x * x),
        y * radial + k[2] * (r2 + 2.0 * y * y) + 2.0 * k[3] * x * y,
    )
}

/// One image's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageReport {
    /// Image file as listed.
    pub file: String,
    /// The full board was found.
    pub found: bool,
    /// Corners used.
    pub corners: usize,
    /// Reprojection RMSE in pixels (0 when not found).
    pub rmse_px: f64,
    /// Board-to-camera pose (row-major 4x4) when found.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub board_to_camera: Option<[[f64; 4]; 4]>,
}

/// Result of [`calibrate`] (also the `camera.json` written by the CLI).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Estimated intrinsics and distortion.
    pub camera: Intrinsics,
    /// Reprojection RMSE over all used corners, pixels.
    pub rmse_px: f64,
    /// Per image.
    pub images: Vec<ImageReport>,
    /// Images skipped and why.
    pub warnings: Vec<String>,
}

/// Luminance image in `[0, 1]`, row-major.
#[derive(Debug, Clone)]
pub struct Gray {
    /// Width.
    pub w: usize,
    /// Height.
    pub h: usize,
    /// Pixels.
    pub data: Vec<f32>,
}

impl Gray {
    /// From any decoded image (luminance of the 8/16-bit or float values).
    pub fn from_image(img: &image::DynamicImage) -> Gray {
        let l = img.to_luma32f();
        Gray {
            w: l.width() as usize,
            h: l.height() as usize,
            data: l.into_raw(),
        }
    }

    fn at(&self, x: i64, y: i64) -> f32 {
        let x = x.clamp(0, self.w as i64 - 1) as usize;
        let y = y.clamp(0, self.h as i64 - 1) as usize;
        self.data[y * self.w + x]
    }

    /// Bilinear sample (clamped at the border).
    pub fn sample(&self, x: f64, y: f64) -> f64 {
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (xi, yi) = (x0 as i64, y0 as i64);
        let a = self.at(xi, yi) as f64;
        let b = self.at(xi + 1, yi) as f64;
        let c = self.at(xi, yi + 1) as f64;
        let d = self.at(xi + 1, yi + 1) as f64;
        (a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy
    }

    fn blur(&self, sigma: f64) -> Gray {
        let r = (3.0 * sigma).ceil() as i64;
        let k: Vec<f32> = (-r..=r)
            .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
            .collect();
        let s: f32 = k.iter().sum();
        let k: Vec<f32> = k.iter().map(|v| v / s).collect();
        let mut tmp = vec![0.0f32; self.data.len()];
        for y in 0..self.h {
            for x in 0..self.w {
                let mut acc = 0.0;
                for (i, kv) in k.iter().enumerate() {
                    acc += kv * self.at(x as i64 + i as i64 - r, y as i64);
                }
                tmp[y * self.w + x] = acc;
            }
        }
        let t = Gray {
            w: self.w,
            h: self.h,
            data: tmp,
        };
        let mut out = vec![0.0f32; self.data.len()];
        for y in 0..self.h {
            for x in 0..self.w {
                let mut acc = 0.0;
                for (i, kv) in k.iter().enumerate() {
                    acc += kv * t.at(x as i64, y as i64 + i as i64 - r);
                }
                out[y * self.w + x] = acc;
            }
        }
        Gray {
            w: self.w,
            h: self.h,
            data: out,
        }
    }
}

/// Sub-pixel corner candidates (X junctions) of an image.
pub fn corner_candidates(img: &Gray, params: &CalibParams) -> Vec<Point2<f64>> {
    let b = img.blur(params.blur_sigma);
    let sb = if params.subpix_sigma > 0.0 {
        img.blur(params.subpix_sigma)
    } else {
        img.clone()
    };
    let (w, h) = (img.w as i64, img.h as i64);
    let mut resp = vec![0.0f64; img.data.len()];
    let mut max_r = 0.0f64;
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let c = b.at(x, y) as f64;
            let ixx = b.at(x + 1, y) as f64 - 2.0 * c + b.at(x - 1, y) as f64;
            let iyy = b.at(x, y + 1) as f64 - 2.0 * c + b.at(x, y - 1) as f64;
            let ixy =
                (b.at(x + 1, y + 1) as f64 - b.at(x + 1, y - 1) as f64 - b.at(x - 1, y + 1) as f64
                    + b.at(x - 1, y - 1) as f64)
                    / 4.0;
            let r = ixy * ixy - ixx * iyy;
            resp[(y * w + x) as usize] = r;
            max_r = max_r.max(r);
        }
    }
    let (lo, hi) = img
        .data
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let range = (hi - lo) as f64;
    let thr = params.response_threshold * max_r;
    let nms = 3i64;
    let margin = params.junction_radius.ceil() as i64 + 1;
    let mut out = Vec::new();
    for y in margin..h - margin {
        for x in margin..w - margin {
            let r = resp[(y * w + x) as usize];
            if r <= thr {
                continue;
            }
            let mut is_max = true;
            'n: for dy in -nms..=nms {
                for dx in -nms..=nms {
                    let (xx, yy) = (x + dx, y + dy);
                    if (dx, dy) == (0, 0) || xx < 0 || yy < 0 || xx >= w || yy >= h {
                        continue;
                    }
                    let o = resp[(yy * w + xx) as usize];
                    if o > r || (o == r && (dy, dx) < (0, 0)) {
                        is_max = false;
                        break 'n;
                    }
                }
            }
            if !is_max {
                continue;
            }
            let mut p = subpix(&sb, Point2::new(x as f64, y as f64), params.subpix_half);
            if params.symmetric_half > 0 {
                p = symmetric_refine(&sb, p, params.symmetric_half);
            }
            if p.x < 1.0 || p.y < 1.0 || p.x > (w - 2) as f64 || p.y > (h - 2) as f64 {
                continue;
            }
            if is_junction(&b, &p, params.junction_radius, range) {
                out.push((r, p));
            }
        }
    }
    // Several maxima can refine onto the same corner: keep the strongest of each.
    out.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut kept: Vec<Point2<f64>> = Vec::with_capacity(out.len());
    for (_, p) in out {
        if kept.iter().all(|q| (q - p).norm() > 2.0) {
            kept.push(p);
        }
    }
    kept
}

/// Four alternating sectors on a circle around `p` with enough contrast.
fn is_junction(img: &Gray, p: &Point2<f64>, radius: f64, range: f64) -> bool {
    const N: usize = 32;
    let v: Vec<f64> = (0..N)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / N as f64;
            img.sample(p.x + radius * a.cos(), p.y + radius * a.sin())
        })
        .collect();
    let (mn, mx) = v
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    if mx - mn < 0.25 * range {
        return false;
    }
    let mid = 0.5 * (mn + mx);
    let crossings = (0..N)
        .filter(|&k| (v[k] > mid) != (v[(k + 1) % N] > mid))
        .count();
    if crossings != 4 {
        return false;
    }
    // Opposite points agree (dark faces dark) for an X junction.
    (0..N / 2)
        .filter(|&k| (v[k] > mid) == (v[k + N / 2] > mid))
        .count()
        >= N / 2 - 4
}

/// Point-symmetry refinement: an X junction looks the same rotated by 180 degrees about its
/// centre (opposite squares share a colour, locally an affine image of the board), whatever the
/// tone curve, so the centre minimizes `sum w(d) (I(c + d) - I(c - d))^2` (Gauss-Newton).
fn symmetric_refine(img: &Gray, start: Point2<f64>, half: i32) -> Point2<f64> {
    symmetric_refine_with(|x, y| img.sample(x, y), start, half)
}

fn symmetric_refine_with<F: Fn(f64, f64) -> f64>(
    sample: F,
    start: Point2<f64>,
    half: i32,
) -> Point2<f64> {
    let mut c = start;
    let sigma = half as f64 / 1.5;
    let grad = |x: f64, y: f64| {
        nalgebra::Vector2::new(
            sample(x + 0.5, y) - sample(x - 0.5, y),
            sample(x, y + 0.5) - sample(x, y - 0.5),
        )
    };
    for _ in 0..10 {
        let mut a = nalgebra::Matrix2::zeros();
        let mut b = nalgebra::Vector2::zeros();
        for dy in -half..=half {
            for dx in -half..=half {
                if dy < 0 || (dy == 0 && dx <= 0) {
                    continue;
                }
                let (ddx, ddy) = (dx as f64, dy as f64);
                let w = (-(ddx * ddx + ddy * ddy) / (2.0 * sigma * sigma)).exp();
                let r = sample(c.x + ddx, c.y + ddy) - sample(c.x - ddx, c.y - ddy);
                let j = grad(c.x + ddx, c.y + ddy) - grad(c.x - ddx, c.y - ddy);
                a += j * j.transpose() * w;
                b += j * (r * w);
            }
        }
        let Some(inv) = a.try_inverse() else {
            return start;
        };
        let step = -(inv * b);
        if !step.x.is_finite() || step.norm() > 2.0 {
            return start;
        }
        c += step;
        if (c - start).norm() > half as f64 {
            return start;
        }
        if step.norm() < 1e-4 {
            break;
        }
    }
    c
}

/// Gradient-orthogonality refinement (`cornerSubPix`).
fn subpix(img: &Gray, start: Point2<f64>, half: i32) -> Point2<f64> {
    let mut p = start;
    let sigma = half as f64 / 2.0;
    for _ in 0..20 {
        let mut a = nalgebra::Matrix2::zeros();
        let mut bv = nalgebra::Vector2::zeros();
        for dy in -half..=half {
            for dx in -half..=half {
                let (qx, qy) = (p.x + dx as f64, p.y + dy as f64);
                let gx = (img.sample(qx + 1.0, qy) - img.sample(qx - 1.0, qy)) / 2.0;
                let gy = (img.sample(qx, qy + 1.0) - img.sample(qx, qy - 1.0)) / 2.0;
                let wgt = (-((dx * dx + dy * dy) as f64) / (2.0 * sigma * sigma)).exp();
                let g = nalgebra::Vector2::new(gx, gy);
                let gg = g * g.transpose() * wgt;
                a += gg;
                bv += gg * nalgebra::Vector2::new(qx, qy);
            }
        }
        let Some(inv) = a.try_inverse() else {
            break;
        };
        let np = inv * bv;
        let shift = ((np.x - p.x).powi(2) + (np.y - p.y).powi(2)).sqrt();
        if !np.x.is_finite() || shift > half as f64 {
            return start;
        }
        p = Point2::new(np.x, np.y);
        if shift < 1e-4 {
            break;
        }
    }
    p
}

/// A detected board: lattice coordinates (columns, rows; origin at the lattice's first corner)
/// and the sub-pixel image position of each corner.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardCorners {
    /// Integer lattice position of each corner.
    pub grid: Vec<(usize, usize)>,
    /// Pixel position of each corner.
    pub pixels: Vec<Point2<f64>>,
    /// The whole board was seen.
    pub complete: bool,
}

/// Detects the board: the largest lattice of X junctions that fits in the board, at least
/// `min_corners` corners spanning at least 3 x 3 (a board partly out of the frame still counts:
/// its lattice origin is then not the board's, which the board's pose absorbs), or why not.
pub fn detect_board(
    img: &Gray,
    board: &Checkerboard,
    params: &CalibParams,
) -> std::result::Result<BoardCorners, String> {
    let cand = corner_candidates(img, params);
    let [cols, rows] = board.inner_corners;
    if cand.len() < params.min_corners {
        return Err(format!(
            "{} corner candidates, at least {} needed",
            cand.len(),
            params.min_corners
        ));
    }
    let n = cand.len();
    let mut centroid = nalgebra::Vector2::zeros();
    for p in &cand {
        centroid += p.coords;
    }
    centroid /= n as f64;
    // Try seeds from the centre outwards until a full lattice is grown.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| {
        (cand[a].coords - centroid)
            .norm()
            .total_cmp(&(cand[b].coords - centroid).norm())
    });
    let mut best: Option<BoardCorners> = None;
    let mut largest = 0usize;
    for &seed in order.iter().take(10) {
        match grow(&cand, seed, cols, rows) {
            Ok(g) => {
                if g.pixels.len() >= params.min_corners
                    && best
                        .as_ref()
                        .is_none_or(|b| g.pixels.len() > b.pixels.len())
                {
                    let full = g.complete;
                    best = Some(g);
                    if full {
                        break;
                    }
                }
                largest = largest.max(best.as_ref().map_or(0, |b| b.pixels.len()));
            }
            Err(found) => largest = largest.max(found),
        }
    }
    best.ok_or_else(|| {
        format!(
            "largest consistent lattice has {largest} corners; at least {} spanning 3 x 3 needed ({} candidates)",
            params.min_corners,
            cand.len()
        )
    })
}

fn nearest_cand(cand: &[Point2<f64>], p: &Point2<f64>, used: &[bool]) -> Option<(usize, f64)> {
    cand.iter()
        .enumerate()
        .filter(|(i, _)| !used[*i])
        .map(|(i, c)| (i, (c - p).norm()))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

fn grow(
    cand: &[Point2<f64>],
    seed: usize,
    cols: usize,
    rows: usize,
) -> std::result::Result<BoardCorners, usize> {
    use std::collections::{HashMap, VecDeque};
    let s = cand[seed];
    let mut nb: Vec<(usize, f64)> = cand
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != seed)
        .map(|(i, c)| (i, (c - s).norm()))
        .collect();
    nb.sort_by(|a, b| a.1.total_cmp(&b.1));
    let Some(&(first, _)) = nb.first() else {
        return Err(0);
    };
    let d1 = cand[first] - s;
    let Some(&(second, _)) = nb.iter().take(8).find(|(i, _)| {
        let d = cand[*i] - s;
        let c = d.dot(&d1) / (d.norm() * d1.norm());
        c.abs() < 0.5 && d.norm() < 1.8 * d1.norm()
    }) else {
        return Err(1);
    };
    let d2 = cand[second] - s;
    let mut grid: HashMap<(i64, i64), usize> = HashMap::new();
    let mut used = vec![false; cand.len()];
    grid.insert((0, 0), seed);
    used[seed] = true;
    let mut queue = VecDeque::from([(0i64, 0i64)]);
    let steps = [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)];
    while let Some((i, j)) = queue.pop_front() {
        let p = cand[grid[&(i, j)]];
        for &(di, dj) in &steps {
            let key = (i + di, j + dj);
            if grid.contains_key(&key) {
                continue;
            }
            // Step from the opposite neighbour when known, else from any known step in this axis.
            let step = if let Some(&back) = grid.get(&(i - di, j - dj)) {
                p - cand[back]
            } else if let Some(&fwd) = grid.get(&(i + 2 * di, j + 2 * dj)) {
                (cand[fwd] - p) / 2.0
            } else {
                let base = if di != 0 {
                    d1 * di as f64
                } else {
                    d2 * dj as f64
                };
                // Look for a local estimate from a neighbouring row/column.
                let mut local = None;
                for &(oi, oj) in &[(dj.abs(), di.abs()), (-dj.abs(), -di.abs())] {
                    if let (Some(&a), Some(&b)) = (
                        grid.get(&(i + oi, j + oj)),
                        grid.get(&(i + oi + di, j + oj + dj)),
                    ) {
                        local = Some(cand[b] - cand[a]);
                        break;
                    }
                }
                local.unwrap_or(base)
            };
            let pred = p + step;
            if let Some((c, dist)) = nearest_cand(cand, &pred, &used) {
                if dist < 0.3 * step.norm() {
                    grid.insert(key, c);
                    used[c] = true;
                    queue.push_back(key);
                }
            }
        }
        if grid.len() > (cols + 2) * (rows + 2) {
            break;
        }
    }
    let (mut imin, mut imax, mut jmin, mut jmax) = (i64::MAX, i64::MIN, i64::MAX, i64::MIN);
    for &(i, j) in grid.keys() {
        imin = imin.min(i);
        imax = imax.max(i);
        jmin = jmin.min(j);
        jmax = jmax.max(j);
    }
    let (ni, nj) = ((imax - imin + 1) as usize, (jmax - jmin + 1) as usize);
    let fits = (ni <= cols && nj <= rows) || (ni <= rows && nj <= cols);
    if !fits || ni < 3 || nj < 3 {
        return Err(grid.len());
    }
    let mut keys: Vec<(i64, i64)> = grid.keys().copied().collect();
    keys.sort_by_key(|&(i, j)| (j, i));
    let complete = grid.len() == cols * rows;
    Ok(BoardCorners {
        grid: keys
            .iter()
            .map(|&(i, j)| ((i - imin) as usize, (j - jmin) as usize))
            .collect(),
        pixels: keys.iter().map(|k| cand[grid[k]]).collect(),
        complete,
    })
}

/// Normalized DLT homography from plane points to pixels.
fn homography(obj: &[Point2<f64>], img: &[Point2<f64>]) -> Option<Matrix3<f64>> {
    let norm = |pts: &[Point2<f64>]| {
        let n = pts.len() as f64;
        let c = pts
            .iter()
            .fold(nalgebra::Vector2::zeros(), |a, p| a + p.coords)
            / n;
        let d = pts.iter().map(|p| (p.coords - c).norm()).sum::<f64>() / n;
        let s = std::f64::consts::SQRT_2 / d.max(1e-12);
        Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0)
    };
    let (to, ti) = (norm(obj), norm(img));
    let mut a = DMatrix::<f64>::zeros(2 * obj.len(), 9);
    for (k, (o, p)) in obj.iter().zip(img).enumerate() {
        let o = to * Vector3::new(o.x, o.y, 1.0);
        let p = ti * Vector3::new(p.x, p.y, 1.0);
        let (x, y, u, v) = (o.x, o.y, p.x, p.y);
        let r0 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let r1 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for c in 0..9 {
            a[(2 * k, c)] = r0[c];
            a[(2 * k + 1, c)] = r1[c];
        }
    }
    let h = smallest_right_singular(&a)?;
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    Some(ti.try_inverse()? * hn * to)
}

fn smallest_right_singular(a: &DMatrix<f64>) -> Option<DVector<f64>> {
    // Eigenvector of A^T A with the smallest eigenvalue.
    let ata = a.transpose() * a;
    let eig = ata.symmetric_eigen();
    let (k, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    Some(eig.eigenvectors.column(k).into_owned())
}

/// Zhang's closed form: intrinsics (no skew) from homographies.
fn zhang(hs: &[Matrix3<f64>]) -> Option<(f64, f64, f64, f64)> {
    let v = |h: &Matrix3<f64>, i: usize, j: usize| {
        let (hi, hj) = (h.column(i), h.column(j));
        [
            hi[0] * hj[0],
            hi[0] * hj[1] + hi[1] * hj[0],
            hi[1] * hj[1],
            hi[2] * hj[0] + hi[0] * hj[2],
            hi[2] * hj[1] + hi[1] * hj[2],
            hi[2] * hj[2],
        ]
    };
    let mut m = DMatrix::<f64>::zeros(2 * hs.len(), 6);
    for (k, h) in hs.iter().enumerate() {
        let h = h / h.norm();
        let v12 = v(&h, 0, 1);
        let v11 = v(&h, 0, 0);
        let v22 = v(&h, 1, 1);
        for c in 0..6 {
            m[(2 * k, c)] = v12[c];
            m[(2 * k + 1, c)] = v11[c] - v22[c];
        }
    }
    let b = smallest_right_singular(&m)?;
    let (b11, b12, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4], b[5]);
    let den = b11 * b22 - b12 * b12;
    let v0 = (b12 * b13 - b11 * b23) / den;
    let lambda = b33 - (b13 * b13 + v0 * (b12 * b13 - b11 * b23)) / b11;
    let alpha = (lambda / b11).sqrt();
    let beta = (lambda * b11 / den).sqrt();
    let gamma = -b12 * alpha * alpha * beta / lambda;
    let u0 = gamma * v0 / beta - b13 * alpha * alpha / lambda;
    [alpha, beta, u0, v0]
        .iter()
        .all(|x| x.is_finite())
        .then_some((alpha, beta, u0, v0))
}

fn pose_from_h(h: &Matrix3<f64>, k: &Matrix3<f64>) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let kinv = k.try_inverse()?;
    let mut h1 = kinv * h.column(0);
    let mut h2 = kinv * h.column(1);
    let mut h3 = kinv * h.column(2);
    let lam = 1.0 / h1.norm();
    if h3.z * lam < 0.0 {
        h1 = -h1;
        h2 = -h2;
        h3 = -h3;
    }
    let r1 = h1 * lam;
    let r2 = h2 * lam;
    let r3 = r1.cross(&r2);
    let rm = Matrix3::from_columns(&[r1, r2, r3]);
    let svd = rm.svd(true, true);
    let mut r = svd.u? * svd.v_t?;
    if r.determinant() < 0.0 {
        r = -r;
    }
    let rot = Rotation3::from_matrix_unchecked(r);
    Some((rot.scaled_axis(), h3 * lam))
}

const NI: usize = 8;

fn project_board(x: &[f64], pose: &[f64], (obj, img): &Obs, out: &mut [f64]) {
    let rot = Rotation3::from_scaled_axis(Vector3::new(pose[0], pose[1], pose[2]));
    let t = Vector3::new(pose[3], pose[4], pose[5]);
    let k = [x[4], x[5], x[6], x[7]];
    for (i, (o, p)) in obj.iter().zip(img).enumerate() {
        let c = rot * Vector3::new(o.x, o.y, 0.0) + t;
        let (xd, yd) = distort(&k, c.x / c.z, c.y / c.z);
        out[2 * i] = x[0] * xd + x[2] - p.x;
        out[2 * i + 1] = x[1] * yd + x[3] - p.y;
    }
}

/// One board's observations: board-plane points and their pixels.
type Obs = (Vec<Point2<f64>>, Vec<Point2<f64>>);

/// Levenberg-Marquardt over intrinsics, distortion and board poses.
fn refine(
    intr: &mut [f64; NI],
    poses: &mut [[f64; 6]],
    obs: &[Obs],
    iterations: usize,
    free: &[bool; NI],
) -> f64 {
    let nb = poses.len();
    let np = NI + 6 * nb;
    let cost = |intr: &[f64; NI], poses: &[[f64; 6]]| -> f64 {
        let mut s = 0.0;
        for b in 0..nb {
            let mut r = vec![0.0; 2 * obs[b].0.len()];
            project_board(intr, &poses[b], &obs[b], &mut r);
            s += r.iter().map(|v| v * v).sum::<f64>();
        }
        s
    };
    let mut lambda = 1e-3;
    let mut current = cost(intr, poses);
    for _ in 0..iterations {
        // Jacobian blocks by central differences, per board.
        let blocks: Vec<(DMatrix<f64>, DMatrix<f64>, DVector<f64>)> = (0..nb)
            .into_par_iter()
            .map(|b| {
                let npts = obs[b].0.len();
                let mut r0 = vec![0.0; 2 * npts];
                project_board(intr, &poses[b], &obs[b], &mut r0);
                let mut ji = DMatrix::<f64>::zeros(2 * npts, NI);
                let mut jp = DMatrix::<f64>::zeros(2 * npts, 6);
                let mut rp = vec![0.0; 2 * npts];
                let mut rm = vec![0.0; 2 * npts];
                for c in (0..NI).filter(|&c| free[c]) {
                    let h = 1e-6 * intr[c].abs().max(1e-2);
                    let mut a = *intr;
                    a[c] += h;
                    project_board(&a, &poses[b], &obs[b], &mut rp);
                    a[c] -= 2.0 * h;
                    project_board(&a, &poses[b], &obs[b], &mut rm);
                    for i in 0..2 * npts {
                        ji[(i, c)] = (rp[i] - rm[i]) / (2.0 * h);
                    }
                }
                for c in 0..6 {
                    let h = 1e-7 * poses[b][c].abs().max(1e-1);
                    let mut a = poses[b];
                    a[c] += h;
                    project_board(intr, &a, &obs[b], &mut rp);
                    a[c] -= 2.0 * h;
                    project_board(intr, &a, &obs[b], &mut rm);
                    for i in 0..2 * npts {
                        jp[(i, c)] = (rp[i] - rm[i]) / (2.0 * h);
                    }
                }
                (ji, jp, DVector::from_vec(r0))
            })
            .collect();
        let mut h = DMatrix::<f64>::zeros(np, np);
        let mut g = DVector::<f64>::zeros(np);
        for (b, (ji, jp, r)) in blocks.iter().enumerate() {
            let o = NI + 6 * b;
            let mut hii = h.view_mut((0, 0), (NI, NI));
            hii += ji.transpose() * ji;
            let hip = ji.transpose() * jp;
            h.view_mut((0, o), (NI, 6)).copy_from(&hip);
            h.view_mut((o, 0), (6, NI)).copy_from(&hip.transpose());
            h.view_mut((o, o), (6, 6)).copy_from(&(jp.transpose() * jp));
            let mut gi = g.rows_mut(0, NI);
            gi += ji.transpose() * r;
            g.rows_mut(o, 6).copy_from(&(jp.transpose() * r));
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut a = h.clone();
            for k in 0..np {
                a[(k, k)] += lambda * h[(k, k)].max(1e-12);
            }
            // Held parameters: an identity row, so their step is exactly 0.
            for c in (0..NI).filter(|&c| !free[c]) {
                a[(c, c)] = 1.0;
            }
            let Some(ch) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let dx = ch.solve(&(-&g));
            let mut ni = *intr;
            for c in 0..NI {
                ni[c] += dx[c];
            }
            let mut npz = poses.to_vec();
            for b in 0..nb {
                for c in 0..6 {
                    npz[b][c] += dx[NI + 6 * b + c];
                }
            }
            let nc = cost(&ni, &npz);
            if nc.is_finite() && nc < current {
                let rel = (current - nc) / current.max(1e-300);
                *intr = ni;
                poses.copy_from_slice(&npz);
                current = nc;
                lambda = (lambda * 0.3).max(1e-12);
                improved = true;
                if rel < 1e-12 {
                    return current;
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    current
}

/// Calibrates from the boards of `calib.json` (`path`); images are read relative to its folder.
pub fn calibrate(path: &Path, params: &CalibParams) -> Result<Calibration> {
    let set = CalibSet::load(path)?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    type Detection = ((u32, u32), Gray, std::result::Result<BoardCorners, String>);
    let detections: Vec<(PathBuf, Result<Detection>)> = set
        .images
        .par_iter()
        .map(|f| {
            let p = dir.join(f);
            let r = image::open(&p)
                .map_err(|e| ScanError::Decode {
                    path: p.clone(),
                    message: e.to_string(),
                })
                .map(|img| {
                    let g = Gray::from_image(&img);
                    let det = detect_board(&g, &set.checkerboard, params);
                    let sb = if params.subpix_sigma > 0.0 {
                        g.blur(params.subpix_sigma)
                    } else {
                        g
                    };
                    ((img.width(), img.height()), sb, det)
                });
            (p, r)
        })
        .collect();
    let mut size = None;
    let mut used = Vec::new();
    let mut warnings = Vec::new();
    let mut images = Vec::new();
    for (k, (p, r)) in detections.into_iter().enumerate() {
        let ((w, h), gray, det) = r?;
        match size {
            None => size = Some((w, h)),
            Some(s) if s != (w, h) => {
                return Err(ScanError::Invalid {
                    path: p,
                    field: format!("images[{k}]"),
                    message: format!("is {w} x {h}, the first image is {} x {}", s.0, s.1),
                })
            }
            _ => {}
        }
        match det {
            Ok(c) => {
                if !c.complete {
                    warnings.push(format!(
                        "{}: board partly seen ({} of {} corners), used",
                        p.display(),
                        c.pixels.len(),
                        set.checkerboard.inner_corners[0] * set.checkerboard.inner_corners[1]
                    ));
                }
                used.push((k, c, gray));
            }
            Err(why) => warnings.push(format!("{}: board not found, skipped: {why}", p.display())),
        }
        images.push(ImageReport {
            file: set.images[k].clone(),
            found: false,
            corners: 0,
            rmse_px: 0.0,
            board_to_camera: None,
        });
    }
    if used.len() < params.min_boards {
        return Err(ScanError::TooFewBoards {
            path: path.to_path_buf(),
            found: used.len(),
            total: set.images.len(),
            needed: params.min_boards,
        });
    }
    let (w, h) = size.unwrap_or((0, 0));
    let sq = set.checkerboard.square_m;
    let mut obs: Vec<Obs> = used
        .iter()
        .map(|(_, c, _)| {
            (
                c.grid
                    .iter()
                    .map(|&(i, j)| Point2::new(i as f64 * sq, j as f64 * sq))
                    .collect(),
                c.pixels.clone(),
            )
        })
        .collect();
    let numerical = |m: &str| ScanError::Numerical {
        context: format!("{}: calibration", path.display()),
        message: m.into(),
    };
    let hs: Vec<Matrix3<f64>> = used
        .iter()
        .zip(&obs)
        .map(|((k, _, _), (o, c))| {
            homography(o, c)
                .ok_or_else(|| numerical(&format!("no homography for {}", set.images[*k])))
        })
        .collect::<Result<_>>()?;
    let (fx, fy, cx, cy) = zhang(&hs)
        .ok_or_else(|| numerical("closed form has no real solution (boards too similar?)"))?;
    let kmat = Matrix3::new(fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0);
    let mut poses: Vec<[f64; 6]> = hs
        .iter()
        .map(|hm| {
            let (r, t) =
                pose_from_h(hm, &kmat).ok_or_else(|| numerical("board pose from homography"))?;
            Ok([r.x, r.y, r.z, t.x, t.y, t.z])
        })
        .collect::<Result<_>>()?;
    let mut intr = [fx, fy, cx, cy, 0.0, 0.0, 0.0, 0.0];
    let free = [
        true,
        true,
        true,
        true,
        true,
        true,
        params.tangential,
        params.tangential,
    ];
    let mut total = refine(&mut intr, &mut poses, &obs, params.max_iterations, &free);
    // Corners refined again in the undistorted image (straight edges, so the point-symmetry
    // estimate is not pulled by the lens' curvature), then the whole model again.
    for _ in 0..params.undistorted_rounds {
        if params.symmetric_half == 0 {
            break;
        }
        let cam = intr;
        let distort_px = |x: f64, y: f64| {
            let (xd, yd) = distort(
                &[cam[4], cam[5], cam[6], cam[7]],
                (x - cam[2]) / cam[0],
                (y - cam[3]) / cam[1],
            );
            (cam[0] * xd + cam[2], cam[1] * yd + cam[3])
        };
        obs.par_iter_mut()
            .zip(&used)
            .for_each(|((_, pix), (_, _, gray))| {
                for p in pix.iter_mut() {
                    let u = undistort_point(&cam, *p);
                    let c = symmetric_refine_with(
                        |x, y| {
                            let (a, b) = distort_px(x, y);
                            gray.sample(a, b)
                        },
                        u,
                        params.symmetric_half,
                    );
                    let (a, b) = distort_px(c.x, c.y);
                    *p = Point2::new(a, b);
                }
            });
        total = refine(&mut intr, &mut poses, &obs, params.max_iterations, &free);
    }
    let corners: usize = obs.iter().map(|o| o.0.len()).sum();
    if !total.is_finite() || intr.iter().any(|v| !v.is_finite()) {
        return Err(numerical("refinement diverged"));
    }
    for (b, (k, _, _)) in used.iter().enumerate() {
        let n = obs[b].0.len();
        let mut r = vec![0.0; 2 * n];
        project_board(&intr, &poses[b], &obs[b], &mut r);
        let rm = (r.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
        let rot = Rotation3::from_scaled_axis(Vector3::new(poses[b][0], poses[b][1], poses[b][2]));
        let mut m = [[0.0; 4]; 4];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] = rot[(i, j)];
            }
            m[i][3] = poses[b][3 + i];
        }
        m[3][3] = 1.0;
        images[*k] = ImageReport {
            file: set.images[*k].clone(),
            found: true,
            corners: n,
            rmse_px: rm,
            board_to_camera: Some(m),
        };
    }
    Ok(Calibration {
        camera: Intrinsics {
            width: w,
            height: h,
            fx: intr[0],
            fy: intr[1],
            cx: intr[2],
            cy: intr[3],
            k1: intr[4],
            k2: intr[5],
            p1: intr[6],
            p2: intr[7],
        },
        rmse_px: (total / corners as f64).sqrt(),
        images,
        warnings,
    })
}

/// Undistorted pixel of a distorted pixel (fixed-point inversion of the distortion).
fn undistort_point(cam: &[f64; NI], p: Point2<f64>) -> Point2<f64> {
    let (xd, yd) = ((p.x - cam[2]) / cam[0], (p.y - cam[3]) / cam[1]);
    let (mut x, mut y) = (xd, yd);
    for _ in 0..50 {
        let (fx, fy) = distort(&[cam[4], cam[5], cam[6], cam[7]], x, y);
        x += xd - fx;
        y += yd - fy;
    }
    Point2::new(cam[0] * x + cam[2], cam[1] * y + cam[3])
}

/// Resamples `img` (bilinear) to the distortion-free pinhole camera with the same fx, fy, cx, cy.
pub fn undistort_image(img: &image::DynamicImage, cam: &Intrinsics) -> image::DynamicImage {
    let src = img.to_rgba32f();
    let (w, h) = (src.width(), src.height());
    let mut out = image::Rgba32FImage::new(w, h);
    let sample = |x: f64, y: f64| -> [f32; 4] {
        if x < -0.5 || y < -0.5 || x > w as f64 - 0.5 || y > h as f64 - 0.5 {
            return [0.0; 4];
        }
        let (x, y) = (x.clamp(0.0, w as f64 - 1.0), y.clamp(0.0, h as f64 - 1.0));
        let (x0, y0) = (x.floor() as u32, y.floor() as u32);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let mut o = [0.0f32; 4];
        let (a, b, c, d) = (
            src.get_pixel(x0, y0).0,
            src.get_pixel(x1, y0).0,
            src.get_pixel(x0, y1).0,
            src.get_pixel(x1, y1).0,
        );
        for k in 0..4 {
            o[k] =
                (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (c[k] * (1.0 - fx) + d[k] * fx) * fy;
        }
        o
    };
    for (u, v, px) in out.enumerate_pixels_mut() {
        let x = (u as f64 - cam.cx) / cam.fx;
        let y = (v as f64 - cam.cy) / cam.fy;
        let (xd, yd) = cam.distort(x, y);
        px.0 = sample(cam.fx * xd + cam.cx, cam.fy * yd + cam.cy);
    }
    let outd = image::DynamicImage::ImageRgba32F(out);
    match img {
        image::DynamicImage::ImageLuma8(_) => image::DynamicImage::ImageLuma8(outd.to_luma8()),
        image::DynamicImage::ImageRgb8(_) => image::DynamicImage::ImageRgb8(outd.to_rgb8()),
        image::DynamicImage::ImageRgba8(_) | image::DynamicImage::ImageLumaA8(_) => {
            image::DynamicImage::ImageRgba8(outd.to_rgba8())
        }
        image::DynamicImage::ImageRgb32F(_) | image::DynamicImage::ImageRgba32F(_) => outd,
        _ => image::DynamicImage::ImageRgba16(outd.to_rgba16()),
    }
}
