//! A small least-squares solver for the unwrapping: conjugate gradients on the regularised normal
//! equations
//!
//! `min_x  sum_p m_p |(A x)_p - b_p|^2 + lambda |x - x0|^2`,
//!
//! with `A` given as a pair of closures (`apply`: texels to pixels, `apply_t`: its transpose), a
//! pixel mask `m` (pixels that carry a measurement), the start and prior `x0`, and a texel mask of
//! the unknowns (the others stay at `x0`). The three colour channels are independent systems solved
//! together. Dot products are accumulated sequentially in `f64`, so results are bit-for-bit
//! deterministic.

/// An RGB value.
pub type Rgb = [f32; 3];

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveParams {
    /// Conjugate-gradient iterations.
    pub iterations: usize,
    /// Tikhonov weight `lambda` pulling toward the start `x0` (relative to a unit-coverage pixel).
    pub lambda: f32,
}

/// 8 steps with `lambda = 0.05`: on spot-36 more steps with a weaker pull lower the round trip
/// (2.52 -> 2.40 with 16 steps and 0.02, 2.35 with 30 and 0.005, at 2.96 texels per object pixel)
/// but make the whole model both larger and worse at the same keep (density 0.55, keep 1.3: 52.6
/// KB at RMSE 5.08 with 8 steps, 53.7 KB at 5.17 with 16, 54.9 KB at 5.49 with 30;
/// `docs/RESULTS.md`).
impl Default for SolveParams {
    fn default() -> Self {
        SolveParams {
            iterations: 8,
            lambda: 0.05,
        }
    }
}

fn dot3(a: &[Rgb], b: &[Rgb]) -> [f64; 3] {
    let mut s = [0.0f64; 3];
    for (x, y) in a.iter().zip(b) {
        for c in 0..3 {
            s[c] += f64::from(x[c]) * f64::from(y[c]);
        }
    }
    s
}

/// Solves the problem in the module doc. `apply(x, out)` writes `A x` into `out` (pixels);
/// `apply_t(y, out)` writes `A^T y` into `out` (texels). `diag`, when given, is the diagonal of
/// `A^T M A` (per texel) and is used as a Jacobi preconditioner. Returns `x`.
#[allow(clippy::too_many_arguments)]
pub fn solve_tikhonov(
    apply: impl Fn(&[Rgb], &mut [Rgb]),
    apply_t: impl Fn(&[Rgb], &mut [Rgb]),
    pixel_mask: &[bool],
    b: &[Rgb],
    x0: &[Rgb],
    free: &[bool],
    diag: Option<&[f32]>,
    params: &SolveParams,
) -> Vec<Rgb> {
    let n = x0.len();
    let m = b.len();
    let lambda = f64::from(params.lambda);
    let mut px = vec![[0.0f32; 3]; m];
    let mut tx = vec![[0.0f32; 3]; n];
    // Normal operator N d = P (A^T M A + lambda) P d.
    let normal = |d: &[Rgb], px: &mut Vec<Rgb>, out: &mut Vec<Rgb>| {
        apply(d, px);
        for (v, &ok) in px.iter_mut().zip(pixel_mask) {
            if !ok {
                *v = [0.0; 3];
            }
        }
        apply_t(px, out);
        for ((o, di), &f) in out.iter_mut().zip(d).zip(free) {
            if f {
                for c in 0..3 {
                    o[c] += (lambda * f64::from(di[c])) as f32;
                }
            } else {
                *o = [0.0; 3];
            }
        }
    };
    // Right-hand side r = P A^T M (b - A x0).
    apply(x0, &mut px);
    for ((v, bi), &ok) in px.iter_mut().zip(b).zip(pixel_mask) {
        *v = if ok {
            [bi[0] - v[0], bi[1] - v[1], bi[2] - v[2]]
        } else {
            [0.0; 3]
        };
    }
    let mut r = vec![[0.0f32; 3]; n];
    apply_t(&px, &mut r);
    for (ri, &f) in r.iter_mut().zip(free) {
        if !f {
            *ri = [0.0; 3];
        }
    }
    // Jacobi preconditioner M^-1 = 1 / (diag(A^T M A) + lambda) on free texels.
    let minv: Vec<f64> = (0..n)
        .map(|i| {
            let dg = diag.and_then(|g| g.get(i)).map_or(1.0, |&v| f64::from(v));
            if free[i] {
                1.0 / (dg + lambda).max(1e-12)
            } else {
                0.0
            }
        })
        .collect();
    let precond = |r: &[Rgb]| -> Vec<Rgb> {
        r.iter()
            .zip(&minv)
            .map(|(v, &m)| v.map(|x| (f64::from(x) * m) as f32))
            .collect()
    };
    let mut d = vec![[0.0f32; 3]; n];
    let mut z = precond(&r);
    let mut p = z.clone();
    let mut rz = dot3(&r, &z);
    let rz0 = rz;
    for _ in 0..params.iterations {
        if rz.iter().zip(&rz0).all(|(a, b)| *a <= 1e-20 * b.max(1e-30)) {
            break;
        }
        normal(&p, &mut px, &mut tx);
        let pq = dot3(&p, &tx);
        let alpha: [f64; 3] =
            std::array::from_fn(|c| if pq[c] > 0.0 { rz[c] / pq[c] } else { 0.0 });
        for i in 0..n {
            for c in 0..3 {
                d[i][c] += (alpha[c] * f64::from(p[i][c])) as f32;
                r[i][c] -= (alpha[c] * f64::from(tx[i][c])) as f32;
            }
        }
        z = precond(&r);
        let rz_new = dot3(&r, &z);
        let beta: [f64; 3] =
            std::array::from_fn(|c| if rz[c] > 0.0 { rz_new[c] / rz[c] } else { 0.0 });
        for i in 0..n {
            for c in 0..3 {
                p[i][c] = (f64::from(z[i][c]) + beta[c] * f64::from(p[i][c])) as f32;
            }
        }
        rz = rz_new;
    }
    x0.iter()
        .zip(&d)
        .map(|(a, e)| [a[0] + e[0], a[1] + e[1], a[2] + e[2]])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Dense random `A`; with many iterations and tiny lambda the solution must satisfy the
    /// normal equations `(A^T A + lambda) x = A^T b + lambda x0` on the free unknowns.
    #[test]
    fn solves_normal_equations() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (m, n) = (30, 12);
        let a: Vec<f32> = (0..m * n).map(|_| rng.random_range(0.0..1.0)).collect();
        let b: Vec<Rgb> = (0..m)
            .map(|_| std::array::from_fn(|_| rng.random_range(0.0..1.0)))
            .collect();
        let x0: Vec<Rgb> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.random_range(0.0..1.0)))
            .collect();
        let mut free = vec![true; n];
        free[3] = false;
        let mask: Vec<bool> = (0..m).map(|i| i % 7 != 0).collect();
        let apply = |x: &[Rgb], out: &mut [Rgb]| {
            for (i, o) in out.iter_mut().enumerate() {
                *o = [0.0; 3];
                for j in 0..n {
                    for c in 0..3 {
                        o[c] += a[i * n + j] * x[j][c];
                    }
                }
            }
        };
        let apply_t = |y: &[Rgb], out: &mut [Rgb]| {
            for (j, o) in out.iter_mut().enumerate() {
                *o = [0.0; 3];
                for i in 0..m {
                    for c in 0..3 {
                        o[c] += a[i * n + j] * y[i][c];
                    }
                }
            }
        };
        let params = SolveParams {
            iterations: 60,
            lambda: 0.01,
        };
        let x = solve_tikhonov(apply, apply_t, &mask, &b, &x0, &free, None, &params);
        assert_eq!(x[3], x0[3]);
        let diag: Vec<f32> = (0..n)
            .map(|j| {
                (0..m)
                    .filter(|&i| mask[i])
                    .map(|i| a[i * n + j] * a[i * n + j])
                    .sum()
            })
            .collect();
        let xp = solve_tikhonov(apply, apply_t, &mask, &b, &x0, &free, Some(&diag), &params);
        for (u, v) in x.iter().zip(&xp) {
            for c in 0..3 {
                assert!(
                    (u[c] - v[c]).abs() <= 1e-3 + 1e-3 * u[c].abs(),
                    "{u:?} vs {v:?}"
                );
            }
        }
        assert_eq!(x[3], x0[3]);
        // Gradient of the objective vanishes on the free unknowns.
        let mut ax = vec![[0.0f32; 3]; m];
        apply(&x, &mut ax);
        for j in (0..n).filter(|&j| free[j]) {
            for c in 0..3 {
                let mut g = 0.01 * f64::from(x[j][c] - x0[j][c]);
                for i in (0..m).filter(|&i| mask[i]) {
                    g += f64::from(a[i * n + j]) * f64::from(ax[i][c] - b[i][c]);
                }
                assert!(g.abs() < 1e-3, "gradient {g} at {j},{c}");
            }
        }
    }
}
