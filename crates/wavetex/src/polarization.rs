//! A physical model of the polarizing filters in front of the light and the camera, for
//! `wavetex synth --filter` and the Fresnel correction of `--separation linear` (issue #17).
//!
//! - **Specular (surface) reflection** keeps the polarization the light's filter gave it, so
//!   crossed filters of either kind block it (a parallel linear pair passes it twice as strongly
//!   as a depolarized reflection of the same intensity: see [`Response`]).
//! - **Diffuse reflection** is depolarized under the surface and leaves it through the interface
//!   by Fresnel transmission, which passes the p-component (in the plane of emission, which holds
//!   the normal and the view direction) more than the s-component. It is partially linearly
//!   polarized with degree [`diffuse_dop`] (0 at normal exit, largest at grazing exit), its
//!   stronger axis in the plane of emission.
//! - **A linear analyzer** at angle `phi` to the plane of emission passes
//!   `I/2 * (1 + P cos 2 phi)` of partially polarized light of intensity `I` (Malus' law on the
//!   Stokes vector `I (1, P cos 2psi, P sin 2psi, 0)`), `I/2` of unpolarized light.
//! - **A circular analyzer** (quarter-wave plate, then a linear polarizer at 45 degrees to its
//!   axes) passes `(S0 -+ S3) / 2`: `I/2` of any partially *linearly* polarized light, whatever
//!   the orientation of its plane.
//!
//! The white reference (a matte target, depolarizing) fixes the gain so that unpolarized diffuse
//! reads back at its unfiltered intensity; relative to that, [`Response`] gives what each filter
//! pair passes of the diffuse and the specular reflection.
//!
//! Caveat (outside this model): a real specular reflection at oblique incidence changes the
//! polarization state too (`r_s != r_p`), so crossed filters of either kind leak some of it
//! (`synth --leak` models a leak of a fixed fraction).

use nalgebra::Vector3;

/// Refractive index of common dielectrics (plastics, paints, glazes), the default.
pub const DEFAULT_IOR: f64 = 1.5;

/// Which filters a synthetic capture is photographed through (`synth --filter`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Filter {
    /// Crossed circular polarizers (the paper's).
    #[default]
    Circular,
    /// Crossed linear polarizers (Shibata's); optionally a parallel pair as well.
    Linear,
    /// No filters: unfiltered photographs only.
    None,
}

impl Filter {
    /// The option's spelling (also the capture's `separation` kind).
    pub fn name(self) -> &'static str {
        match self {
            Filter::Circular => "circular",
            Filter::Linear => "linear",
            Filter::None => "none",
        }
    }
}

/// Amplitude transmission coefficients `(t_s, t_p)` of light leaving a medium of refractive index
/// `n` into air at exit angle `theta_exit` (radians, from the normal) by the Fresnel equations;
/// `(0, 0)` at or beyond grazing exit.
pub fn fresnel_exit(n: f64, theta_exit: f64) -> (f64, f64) {
    let cos_t = theta_exit.cos();
    if cos_t <= 0.0 {
        return (0.0, 0.0);
    }
    let sin_i = theta_exit.sin() / n;
    let cos_i = (1.0 - sin_i * sin_i).max(0.0).sqrt();
    let ts = 2.0 * n * cos_i / (n * cos_i + cos_t);
    let tp = 2.0 * n * cos_i / (cos_i + n * cos_t);
    (ts, tp)
}

/// Degree of linear polarization of diffuse reflection leaving a surface of index `n` at exit
/// angle `theta` (radians): `(T_p - T_s) / (T_p + T_s)` for the Fresnel transmittances, in the
/// closed form of Atkinson and Hancock (2006, eq. 9):
///
/// `P = (n - 1/n)^2 sin^2 t / (2 + 2 n^2 - (n + 1/n)^2 sin^2 t + 4 cos t sqrt(n^2 - sin^2 t))`.
///
/// 0 at normal exit, rising to about 0.4 at 89 degrees for `n = 1.5`.
pub fn diffuse_dop(n: f64, theta: f64) -> f64 {
    let s2 = theta.sin().powi(2);
    let c = theta.cos().max(0.0);
    let a = n - 1.0 / n;
    let b = n + 1.0 / n;
    let den = 2.0 + 2.0 * n * n - b * b * s2 + 4.0 * c * (n * n - s2).max(0.0).sqrt();
    if den <= 0.0 {
        return 0.0;
    }
    (a * a * s2 / den).clamp(0.0, 1.0)
}

/// Exit geometry of one surface point seen by a camera: the exit angle and `cos 2 phi`, `phi`
/// the angle between the analyzer's transmission axis and the plane of emission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Emission {
    /// Angle between the normal and the direction to the camera, radians.
    pub theta: f64,
    /// `cos 2 phi` (0 where the plane of emission is undefined: normal exit).
    pub cos_2phi: f64,
}

/// The [`Emission`] of a point with unit `normal`, unit direction `to_camera` and the analyzer's
/// transmission axis `analyzer` (any vector across the line of sight: the camera's image axis
/// turned by the filter's angle).
pub fn emission(
    normal: &Vector3<f64>,
    to_camera: &Vector3<f64>,
    analyzer: &Vector3<f64>,
) -> Emission {
    let cos_t = normal.dot(to_camera).clamp(-1.0, 1.0);
    let theta = cos_t.acos();
    // The p-direction: the normal's part across the line of sight (it lies in the plane of
    // emission and is perpendicular to the ray); the analyzer's part across the line of sight.
    let ep = normal - to_camera * cos_t;
    let a = analyzer - to_camera * analyzer.dot(to_camera);
    let (ne, na) = (ep.norm(), a.norm());
    let cos_2phi = if ne < 1e-12 || na < 1e-12 {
        0.0
    } else {
        let c = ep.dot(&a) / (ne * na);
        2.0 * c * c - 1.0
    };
    Emission { theta, cos_2phi }
}

/// What a filter pair passes of the diffuse and the specular reflection, relative to the
/// unfiltered photograph scaled by the white-reference gain (a depolarized reflection reads 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Response {
    /// Factor on the diffuse reflection.
    pub diffuse: f64,
    /// Factor on the specular reflection.
    pub specular: f64,
}

/// The crossed pair of `filter` (`None` for [`Filter::None`]: no such photograph) on diffuse light
/// of degree of polarization `dop` at `cos_2phi` to the analyzer: circular 1 whatever the
/// orientation; linear `1 + dop cos 2 phi`; the specular is blocked by both.
pub fn crossed(filter: Filter, dop: f64, cos_2phi: f64) -> Option<Response> {
    match filter {
        Filter::Circular => Some(Response {
            diffuse: 1.0,
            specular: 0.0,
        }),
        Filter::Linear => Some(Response {
            diffuse: 1.0 + dop * cos_2phi,
            specular: 0.0,
        }),
        Filter::None => None,
    }
}

/// The parallel linear pair (analyzer turned 90 degrees from the crossed one): diffuse
/// `1 - dop cos 2 phi`, specular 2 (the polarized reflection passes the analyzer whole, where a
/// depolarized one loses half).
pub fn parallel_linear(dop: f64, cos_2phi: f64) -> Response {
    Response {
        diffuse: 1.0 - dop * cos_2phi,
        specular: 2.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type Stokes = [f64; 4];
    type Mueller = [[f64; 4]; 4];

    fn apply(m: &Mueller, s: &Stokes) -> Stokes {
        std::array::from_fn(|i| (0..4).map(|j| m[i][j] * s[j]).sum())
    }

    /// Ideal linear polarizer with transmission axis at `a` radians.
    fn linear_polarizer(a: f64) -> Mueller {
        let (c, s) = ((2.0 * a).cos(), (2.0 * a).sin());
        [
            [0.5, 0.5 * c, 0.5 * s, 0.0],
            [0.5 * c, 0.5 * c * c, 0.5 * c * s, 0.0],
            [0.5 * s, 0.5 * c * s, 0.5 * s * s, 0.0],
            [0.0; 4],
        ]
    }

    /// Ideal quarter-wave plate with fast axis at `a` radians.
    fn quarter_wave(a: f64) -> Mueller {
        let (c, s) = ((2.0 * a).cos(), (2.0 * a).sin());
        [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, c * c, c * s, -s],
            [0.0, c * s, s * s, c],
            [0.0, s, -c, 0.0],
        ]
    }

    /// Partially linearly polarized light of unit intensity, degree `p`, stronger axis at `psi`.
    fn partial(p: f64, psi: f64) -> Stokes {
        [1.0, p * (2.0 * psi).cos(), p * (2.0 * psi).sin(), 0.0]
    }

    #[test]
    fn degree_of_polarization_matches_the_fresnel_transmission_coefficients() {
        for n in [1.3, 1.5, 1.8, 2.4] {
            for deg in [0.0f64, 10.0, 30.0, 45.0, 60.0, 75.0, 80.0, 85.0, 89.0] {
                let th = deg.to_radians();
                let (ts, tp) = fresnel_exit(n, th);
                let want = (tp * tp - ts * ts) / (tp * tp + ts * ts);
                let got = diffuse_dop(n, th);
                assert!(
                    (got - want).abs() < 1e-12,
                    "n {n}, {deg} deg: closed form {got}, Fresnel {want}"
                );
            }
        }
        // Known values: 0 at normal exit, monotone, about 0.4 near grazing for n = 1.5.
        assert_eq!(diffuse_dop(1.5, 0.0), 0.0);
        let p89 = diffuse_dop(1.5, 89f64.to_radians());
        assert!((0.35..0.45).contains(&p89), "{p89}");
        assert!(diffuse_dop(1.5, 60f64.to_radians()) < 0.1);
        let mut last = 0.0;
        for k in 1..90 {
            let p = diffuse_dop(1.5, f64::from(k).to_radians());
            assert!(p > last, "not increasing at {k} deg");
            last = p;
        }
        // A denser medium polarizes more.
        let th = 80f64.to_radians();
        assert!(diffuse_dop(1.8, th) > diffuse_dop(1.5, th));
        // The p-component is the stronger one leaving a dielectric.
        let (ts, tp) = fresnel_exit(1.5, th);
        assert!(tp > ts);
    }

    #[test]
    fn filter_responses_follow_the_mueller_calculus() {
        let p = 0.35;
        let unpolarized = [1.0, 0.0, 0.0, 0.0];
        for k in 0..12 {
            let psi = f64::from(k) * 15f64.to_radians();
            // Linear analyzer at 0: output over the unpolarized output (the gain's reference).
            let lp = linear_polarizer(0.0);
            let ref_out = apply(&lp, &unpolarized)[0];
            let out = apply(&lp, &partial(p, psi))[0] / ref_out;
            let c2 = (2.0 * psi).cos();
            let r = crossed(Filter::Linear, p, c2).expect("linear");
            assert!((out - r.diffuse).abs() < 1e-12, "psi {psi}: {out} vs {r:?}");
            // Parallel analyzer: turned by 90 degrees.
            let out_par = apply(
                &linear_polarizer(std::f64::consts::FRAC_PI_2),
                &partial(p, psi),
            )[0] / ref_out;
            assert!((out_par - parallel_linear(p, c2).diffuse).abs() < 1e-12);
            // Circular analyzer (QWP at 0, linear polarizer at 45 degrees): independent of psi.
            let qwp = quarter_wave(0.0);
            let lp45 = linear_polarizer(std::f64::consts::FRAC_PI_4);
            let circ = |s: &Stokes| apply(&lp45, &apply(&qwp, s))[0];
            let out_c = circ(&partial(p, psi)) / circ(&unpolarized);
            let rc = crossed(Filter::Circular, p, c2).expect("circular");
            assert!((out_c - rc.diffuse).abs() < 1e-12, "psi {psi}: {out_c}");
        }
        // Specular: the light's filter polarizes it and the reflection keeps that state; the
        // crossed analyzer blocks it, the parallel one passes it whole (twice the depolarized
        // reference), the circular analyzer blocks the one handedness it is crossed with.
        let lp = linear_polarizer(0.0);
        let polarized_v = apply(&linear_polarizer(std::f64::consts::FRAC_PI_2), &unpolarized);
        let ref_out = apply(&lp, &unpolarized)[0] * polarized_v[0];
        assert!(apply(&lp, &polarized_v)[0].abs() < 1e-12);
        let polarized_h = apply(&lp, &unpolarized);
        let par = apply(&lp, &polarized_h)[0] / ref_out;
        assert!(
            (par - parallel_linear(0.3, 0.2).specular).abs() < 1e-12,
            "{par}"
        );
        let qwp = quarter_wave(0.0);
        let lp45 = linear_polarizer(std::f64::consts::FRAC_PI_4);
        let one_hand = [1.0, 0.0, 0.0, 1.0];
        let other = [1.0, 0.0, 0.0, -1.0];
        let a = apply(&lp45, &apply(&qwp, &one_hand))[0];
        let b = apply(&lp45, &apply(&qwp, &other))[0];
        assert!(a.abs() < 1e-12 || b.abs() < 1e-12, "{a} {b}");
        assert!((a + b - 1.0).abs() < 1e-12);
        assert_eq!(
            crossed(Filter::Linear, p, 1.0).map(|r| r.specular),
            Some(0.0)
        );
        assert_eq!(
            crossed(Filter::Circular, p, 1.0).map(|r| r.specular),
            Some(0.0)
        );
        assert!(crossed(Filter::None, p, 1.0).is_none());
    }

    #[test]
    fn emission_geometry_finds_the_plane_of_emission() {
        let v = Vector3::z();
        // Normal tilted toward +x: the plane of emission is x-z; an analyzer along x lies in it.
        let n = Vector3::new(80f64.to_radians().sin(), 0.0, 80f64.to_radians().cos());
        let e = emission(&n, &v, &Vector3::x());
        assert!((e.theta.to_degrees() - 80.0).abs() < 1e-9);
        assert!((e.cos_2phi - 1.0).abs() < 1e-12);
        let e = emission(&n, &v, &Vector3::y());
        assert!((e.cos_2phi + 1.0).abs() < 1e-12);
        let d = Vector3::new(1.0, 1.0, 0.0);
        assert!(emission(&n, &v, &d).cos_2phi.abs() < 1e-12);
        // Normal exit: no plane, no polarization.
        assert_eq!(emission(&v, &v, &Vector3::x()).cos_2phi, 0.0);
    }
}
