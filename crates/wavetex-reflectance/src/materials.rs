//! Specular materials shared by the texels (`share_materials`, [`SpecularSharing::Materials`]):
//! a few lobes, each fitted to all the observations of the texels that take it, in place of one
//! `K_s`, `sigma` per texel.
//!
//! A texel sees its highlight in one to a few views, so its own fit follows the noise of those
//! views and the mismatch between the lobe and the material: a Torrance–Sparrow lobe fitted to
//! a GGX coating trades `K_s` against `sigma` from texel to texel, by the range of angles each
//! one happened to see. Most objects are made of a few materials. A lobe fitted to every texel
//! of one material sees the whole range of angles, so it is the better estimate (also under a
//! light that was never captured), and a map of a few values costs far fewer bytes.
//!
//! How many materials, and which texel takes which, is found from the observations themselves
//! (Lensch et al. 2003 cluster lumitexels the same way; the count here is chosen by
//! cross-validation instead of a fixed error threshold):
//!
//! 1. Up to [`SAMPLE`] fitted texels, evenly spread over the texel order, and their specular
//!    observations, split into the first and the second half of the views: on a turntable the
//!    two halves see each texel under different light and view directions.
//! 2. One material: the lobe fitted to all of them. More: the material with the largest error
//!    is split, the new lobe seeded from its worst-fitting quarter of texels, then Lloyd rounds
//!    ([`LLOYD_ROUNDS`]): every texel takes the lobe that fits its observations best, every lobe
//!    is refitted to its texels' observations.
//! 3. Each count is scored by two-fold cross-validation across the halves: the materials are
//!    refitted (Lloyd rounds from the same lobes) to one half of the views, texels assigned by
//!    that half, and scored on the other half, over the texels that saw a highlight in the
//!    half they were assigned by. A split is kept while it lowers that error by at least
//!    [`MIN_GAIN`]; at most [`MAX_MATERIALS`].
//! 4. Every fitted texel then takes the material that fits its own observations best
//!    ([`SpecularSharing::TexelKs`]: its lobe width, with the texel's own `K_s` on it).
//!
//! A split into lobes that only fit the angles one half of the views saw does not predict the
//! other half, so a single material with a lobe that does not quite match it stays one material;
//! two coatings that differ predict each other's views badly and are split.
//!
//! Deterministic for any thread count: texel sums run in a fixed order, lobes are fitted one per
//! material (rayon over materials and texels, order preserving), ties go to the lower material.

use rayon::prelude::*;
use serde::Serialize;

use crate::input::FitInput;
use crate::observe::{gather, lum, specular_usable, Obs};
use crate::params::FitParams;
use crate::specular::{cost_at, fit_specular, ks_for, SpecObs};

/// Most texels the materials are found from.
pub const SAMPLE: usize = 2048;
/// Most texels a material's lobe is fitted to in one round (evenly spread over its texels).
pub const FIT_TEXELS: usize = 512;
/// Most materials.
pub const MAX_MATERIALS: usize = 8;
/// Rounds of assignment and refit after each split.
pub const LLOYD_ROUNDS: usize = 4;
/// A split is kept when it lowers the cross-validated mean-square error by at least this
/// fraction. Smaller gains cost more in the maps' bytes than they return in the views: on
/// twocoat-160-40 a fourth material gained 2% and the file grew 8% at keep 0.35 for relit views
/// 0.01 worse (`docs/RESULTS.md`).
pub const MIN_GAIN: f64 = 0.05;
/// Fewer fitted texels than this keep their own fits.
pub const MIN_TEXELS: usize = 32;

/// Whether texels keep their own specular fit or share a few materials.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
pub enum SpecularSharing {
    /// Every fitted texel keeps its own `K_s`, `sigma` (the paper's).
    Texel,
    /// The texels share a few materials, their number chosen by cross-validation
    /// ([`crate::materials`]).
    #[default]
    Materials,
    /// The materials' lobe widths, with each fitted texel's own `K_s` on its material's lobe
    /// (where the texel saw that lobe's peak; else the material's `K_s`).
    TexelKs,
}

/// One shared material.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Material {
    /// `K_s` per channel.
    pub ks: [f64; 3],
    /// Lobe width (radians).
    pub sigma: f64,
    /// Fitted texels that took it.
    pub texels: usize,
}

/// What [`SpecularSharing::Materials`] found ([`crate::FitReport::materials`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, serde::Deserialize)]
pub struct MaterialsReport {
    /// The materials, in the order they were found.
    pub materials: Vec<Material>,
    /// Cross-validated RMS error of the specular prediction (linear radiance per channel) for
    /// one, two, ... materials, up to the first count that was not kept.
    pub cv_rms: Vec<f64>,
    /// Texels the materials were found from.
    pub sample_texels: usize,
    /// Whether the fitted texels kept their own `K_s` on their material's lobe
    /// ([`SpecularSharing::TexelKs`]).
    #[serde(default)]
    pub texel_ks: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Lobe {
    ks: [f64; 3],
    sigma: f64,
}

/// A sampled texel's specular observations: all, and per half of the views.
struct TexelObs {
    all: Vec<SpecObs>,
    half: [Vec<SpecObs>; 2],
    /// Whether each half holds a significant observation (a highlight seen).
    seen: [bool; 2],
}

/// Which observations of each texel a step uses.
#[derive(Clone, Copy)]
enum Part {
    All,
    Half(usize),
}

impl TexelObs {
    fn get(&self, part: Part) -> &[SpecObs] {
        match part {
            Part::All => &self.all,
            Part::Half(k) => &self.half[k],
        }
    }
}

struct Ctx<'a> {
    texels: &'a [TexelObs],
    threshold: f64,
    p: &'a FitParams,
}

impl Ctx<'_> {
    fn cost(&self, obs: &[SpecObs], l: &Lobe) -> f64 {
        cost_at(obs, &l.ks, l.sigma, self.p.specular)
    }

    /// The best lobe of every texel (ties: the lower index).
    fn assign(&self, lobes: &[Lobe], part: Part) -> Vec<usize> {
        self.texels
            .par_iter()
            .map(|t| best_lobe(lobes, |l| self.cost(t.get(part), l)))
            .collect()
    }

    /// One lobe per material, fitted to (up to [`FIT_TEXELS`] of) its texels; a material left
    /// without texels keeps its lobe.
    fn refit(&self, lobes: &[Lobe], assign: &[usize], part: Part) -> Vec<Lobe> {
        (0..lobes.len())
            .into_par_iter()
            .map(|m| {
                let members: Vec<usize> = (0..assign.len()).filter(|&t| assign[t] == m).collect();
                self.fit(&members, part).unwrap_or(lobes[m])
            })
            .collect()
    }

    /// The lobe fitted to the observations of `members` (evenly thinned to [`FIT_TEXELS`]).
    fn fit(&self, members: &[usize], part: Part) -> Option<Lobe> {
        let n = members.len();
        let m = n.min(FIT_TEXELS);
        let obs: Vec<SpecObs> = (0..m)
            .flat_map(|k| self.texels[members[k * n / m]].get(part).iter().copied())
            .collect();
        if obs.is_empty() {
            return None;
        }
        let f = fit_specular(&obs, self.threshold, self.p);
        let ok = f.ks.iter().all(|k| k.is_finite()) && f.sigma.is_finite();
        ok.then_some(Lobe {
            ks: f.ks,
            sigma: f.sigma,
        })
    }

    /// Lloyd rounds from `lobes`.
    fn lloyd(&self, mut lobes: Vec<Lobe>, part: Part) -> (Vec<Lobe>, Vec<usize>) {
        for _ in 0..LLOYD_ROUNDS {
            let a = self.assign(&lobes, part);
            lobes = self.refit(&lobes, &a, part);
        }
        let a = self.assign(&lobes, part);
        (lobes, a)
    }

    /// Splits the material with the largest error: the new lobe is fitted to its worst-fitting
    /// quarter of texels (by error per unit weight), then Lloyd rounds. `None` when nothing
    /// can be split.
    fn split(&self, lobes: &[Lobe], assign: &[usize], part: Part) -> Option<Vec<Lobe>> {
        let costs: Vec<f64> = self
            .texels
            .par_iter()
            .zip(assign)
            .map(|(t, &a)| self.cost(t.get(part), &lobes[a]))
            .collect();
        let mut total = vec![0.0f64; lobes.len()];
        for (c, &a) in costs.iter().zip(assign) {
            total[a] += c;
        }
        let worst =
            (0..lobes.len()).max_by(|&a, &b| total[a].total_cmp(&total[b]).then(b.cmp(&a)))?;
        let members: Vec<usize> = (0..assign.len()).filter(|&t| assign[t] == worst).collect();
        if members.len() < 2 {
            return None;
        }
        // Error per unit weight, once per member (not per comparison of the sort).
        let per_weight: Vec<f64> = members
            .iter()
            .map(|&t| {
                let w: f64 = self.texels[t].get(part).iter().map(|o| o.w).sum();
                if w > 0.0 {
                    costs[t] / w
                } else {
                    0.0
                }
            })
            .collect();
        let mut order: Vec<usize> = (0..members.len()).collect();
        order.sort_by(|&a, &b| {
            per_weight[b]
                .total_cmp(&per_weight[a])
                .then(members[a].cmp(&members[b]))
        });
        let mut members: Vec<usize> = order.iter().map(|&i| members[i]).collect();
        members.truncate((members.len() / 4).max(1));
        members.sort_unstable();
        let seed = self.fit(&members, part)?;
        let mut next = lobes.to_vec();
        next.push(seed);
        Some(next)
    }

    /// One material: the lobe fitted to every texel, then Lloyd rounds (which only refit it).
    fn start(&self, part: Part) -> Grown {
        let all: Vec<usize> = (0..self.texels.len()).collect();
        let first = self.fit(&all, part).unwrap_or(Lobe {
            ks: [0.0; 3],
            sigma: self.p.default_sigma,
        });
        let (lobes, assign) = self.lloyd(vec![first], part);
        Grown { lobes, assign }
    }

    /// One more material ([`Ctx::split`], then Lloyd rounds); `None` when nothing splits.
    fn grow(&self, g: &Grown, part: Part) -> Option<Grown> {
        let next = self.split(&g.lobes, &g.assign, part)?;
        let (lobes, assign) = self.lloyd(next, part);
        Some(Grown { lobes, assign })
    }

    /// Two-fold cross-validated error per unit weight: the materials found from each half of
    /// the views (texels assigned by that half) scored on the other half.
    fn cv(&self, halves: &[Grown; 2]) -> f64 {
        let (mut err, mut w) = (0.0, 0.0);
        for (k, g) in halves.iter().enumerate() {
            // Only texels that saw a highlight in the training half: in the build every texel
            // takes its material by observations that hold its highlight, and a texel that
            // saw none in one half has nothing there to choose a material by.
            // Collected, then summed in texel order: a parallel sum's order (and so its
            // rounding) would follow the thread count.
            let per_texel: Vec<(f64, f64)> = self
                .texels
                .par_iter()
                .zip(&g.assign)
                .map(|(t, &a)| {
                    if !t.seen[k] {
                        return (0.0, 0.0);
                    }
                    let test = &t.half[1 - k];
                    (self.cost(test, &g.lobes[a]), test.iter().map(|o| o.w).sum())
                })
                .collect();
            for (e, x) in per_texel {
                err += e;
                w += x;
            }
        }
        if w > 0.0 {
            err / w
        } else {
            0.0
        }
    }
}

/// Materials found so far from one part of the observations, and each texel's choice.
struct Grown {
    lobes: Vec<Lobe>,
    assign: Vec<usize>,
}

/// The index of the lobe with the smallest `cost` (ties: the lower index).
fn best_lobe(lobes: &[Lobe], cost: impl Fn(&Lobe) -> f64) -> usize {
    let mut best = (0, f64::INFINITY);
    for (i, l) in lobes.iter().enumerate() {
        let c = cost(l);
        if c < best.1 {
            best = (i, c);
        }
    }
    best.0
}

/// A texel's own `K_s` (least squares, per channel) on the lobe of `l`, where one of its
/// significant observations lies within the fit's peak offset of that lobe (as
/// [`crate::fit`] accepts a texel's fit); `None` (the material's `K_s`) elsewhere.
fn texel_ks(obs: &[SpecObs], l: &Lobe, threshold: f64, p: &FitParams) -> Option<[f64; 3]> {
    let seen = obs
        .iter()
        .any(|o| lum(&o.s) > threshold && o.alpha2.sqrt() <= p.max_peak_offset * l.sigma);
    if !seen {
        return None;
    }
    let ks = ks_for(obs, l.sigma, p.specular);
    ks.iter().all(|k| k.is_finite()).then_some(ks)
}

/// A texel's specular observations as the fit uses them, all and per half of the views.
fn texel_obs(
    input: &FitInput,
    t: usize,
    threshold: f64,
    p: &FitParams,
    buf: &mut Vec<Obs>,
) -> TexelObs {
    gather(input, t, p, buf);
    let nv = input.n_views().max(1);
    let mut out = TexelObs {
        all: Vec::new(),
        half: [Vec::new(), Vec::new()],
        seen: [false; 2],
    };
    for o in buf.iter().filter(|o| specular_usable(o, p)) {
        let s = SpecObs::from_obs(o);
        let h = (o.view * 2 / nv).min(1);
        out.all.push(s);
        out.half[h].push(s);
        out.seen[h] |= lum(&o.s) > threshold;
    }
    out
}

/// Replaces the specular parameters `spec[t] = [K_s r, g, b, sigma]` of the fitted texels
/// (`known[t]`) by the material that fits each best (with [`SpecularSharing::TexelKs`], its
/// lobe width and the texel's own `K_s` on it), the materials found as
/// [`crate::materials`] describes. `threshold` is the fit's significance threshold. `None`
/// (nothing changed) with fewer than [`MIN_TEXELS`] fitted texels.
pub(crate) fn share_materials(
    input: &FitInput,
    known: &[bool],
    spec: &mut [[f64; 4]],
    threshold: f64,
    p: &FitParams,
) -> Option<MaterialsReport> {
    let fitted: Vec<usize> = (0..known.len()).filter(|&t| known[t]).collect();
    if fitted.len() < MIN_TEXELS {
        return None;
    }
    let n = fitted.len();
    let m = n.min(SAMPLE);
    let texels: Vec<TexelObs> = (0..m)
        .into_par_iter()
        .map_init(Vec::new, |buf, k| {
            texel_obs(input, fitted[k * n / m], threshold, p, buf)
        })
        .collect();
    let ctx = Ctx {
        texels: &texels,
        threshold,
        p,
    };
    // The materials from all the observations, one split at a time; each count scored by
    // refitting them to each half of the views (from the same lobes, so both halves keep the
    // materials' identity, which two separate searches would not) and predicting the other half.
    let halves_of = |g: &Grown| {
        [0, 1].map(|k| {
            let (lobes, assign) = ctx.lloyd(g.lobes.clone(), Part::Half(k));
            Grown { lobes, assign }
        })
    };
    let mut all = ctx.start(Part::All);
    let mut cv = vec![ctx.cv(&halves_of(&all))];
    while all.lobes.len() < MAX_MATERIALS {
        let Some(next) = ctx.grow(&all, Part::All) else {
            break;
        };
        let e = ctx.cv(&halves_of(&next));
        let last = cv[cv.len() - 1];
        cv.push(e);
        if e > last * (1.0 - MIN_GAIN) {
            break;
        }
        all = next;
    }
    let lobes = all.lobes;
    let own_ks = p.specular_sharing == SpecularSharing::TexelKs;
    let choice: Vec<(usize, Option<[f64; 3]>)> = fitted
        .par_iter()
        .map_init(Vec::new, |buf, &t| {
            let obs = texel_obs(input, t, threshold, p, buf);
            let c = best_lobe(&lobes, |l| ctx.cost(&obs.all, l));
            let ks = own_ks
                .then(|| texel_ks(&obs.all, &lobes[c], threshold, p))
                .flatten();
            (c, ks)
        })
        .collect();
    let mut materials: Vec<Material> = lobes
        .iter()
        .map(|l| Material {
            ks: l.ks,
            sigma: l.sigma,
            texels: 0,
        })
        .collect();
    for (&t, &(c, ks)) in fitted.iter().zip(&choice) {
        let l = &lobes[c];
        let k = ks.unwrap_or(l.ks);
        spec[t] = [k[0], k[1], k[2], l.sigma];
        materials[c].texels += 1;
    }
    Some(MaterialsReport {
        materials,
        cv_rms: cv.iter().map(|e| (e / 3.0).max(0.0).sqrt()).collect(),
        sample_texels: m,
        texel_ks: own_ks,
    })
}
