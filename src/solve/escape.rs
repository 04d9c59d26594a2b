//! Escape: the share of the light leaving the surfaces that leaves the scene, found by rays,
//! and the solution's own account checked against it.
//!
//! A diffuse surface sends its light out in a cosine lobe, so of the power `sum A B` that
//! leaves the surfaces the share
//!
//! ```text
//! s = sum_i A_i B_i e_i / sum_i A_i B_i,    e_i = (1 / pi) integral over the hemisphere of
//!                                                  V_out(x, w) cos(theta) dw, averaged over i,
//! ```
//!
//! escapes, `V_out` being 1 where the ray from `x` along `w` meets no surface. A ray from a
//! point drawn in proportion to `A B`, along a cosine-distributed direction, escapes with
//! probability `s`: the share of `R` rays that hit nothing estimates it within
//! `sqrt(s (1 - s) / R)`. This uses the geometry alone and none of the solver's factors.
//!
//! A solver says what it lets escape in its [`EnergyBalance`]: the light that leaves the
//! surfaces and arrives at none of them. Where that share is larger than the rays' by more
//! than their noise, the solution has dropped light that the geometry keeps (links or
//! factors that fall short). What the loss does to the radiosity grows with how often light
//! is reflected before it leaves or is absorbed: with a share `l` of the leaving light lost
//! at every bounce, the leaving power `L = E / (1 - rho (1 - s - l))` of emitted power `E`
//! reads low by
//!
//! ```text
//! dL / L = l rho / (1 - rho (1 - s)) = l (L - E) / (E (1 - s)),
//! ```
//!
//! the solution's own reflected-to-emitted ratio over the share kept: `l` at `rho = 0.5`
//! in a closed scene, nine times `l` at `rho = 0.9`. The run warns where the share lost,
//! beyond the rays' noise, makes the escape figure wrong by more than [`TOLERATED`] or the
//! radiosity low by more than [`TOLERATED_BIAS`].

use super::EnergyBalance;
use crate::form_factor::sample::{self, Rng};
use crate::reconstruct::LitMesh;
use crate::visibility::Visibility;
use glam::DVec3;
use std::f64::consts::PI;

/// Rays [`check`] casts.
pub const RAYS: usize = 1 << 14;

/// Share of the leaving light, beyond four standard errors of the rays' estimate, that the
/// solution may lose before the run warns: the links' and factors' net error in closed
/// scenes is a few tenths of a percent.
pub const TOLERATED: f64 = 5e-3;

/// How low the loss may make the radiosity, relatively, before the run warns: the closed
/// generated rooms lose 0.4 % of their leaving light (`room-10k`), 0.7 % of their radiosity,
/// while a closed cylinder of reflectance 0.9 that loses 0.3 % reads 1.3 % low.
pub const TOLERATED_BIAS: f64 = 1e-2;

/// The solution's escaped light against the geometry's.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct EscapeCheck {
    /// Share of the light leaving the surfaces that the solution lets escape:
    /// `escaped / leaving` of its energy balance, over the channels.
    pub solution: f64,
    /// The same share by rays from the lit mesh.
    pub rays: f64,
    /// Standard error of `rays`.
    pub noise: f64,
    /// Rays cast.
    pub cast: usize,
    /// Share of the leaving light that the solution loses, `solution - rays` (negative
    /// where it lets out less than the rays find).
    pub lost: f64,
    /// How much lower the radiosity reads for the share lost beyond four standard errors,
    /// relatively (see the module documentation); 0 where nothing is lost beyond them.
    pub bias: f64,
    /// Why the run is not to be trusted, when it loses more than [`TOLERATED`] beyond the
    /// noise, or so much that its radiosity reads more than [`TOLERATED_BIAS`] low.
    pub warning: Option<String>,
}

/// Checks a solution's energy account against `rays` rays leaving the lit mesh.
pub fn check(
    lit: &LitMesh,
    energy: &EnergyBalance,
    visibility: &Visibility,
    rays: usize,
    seed: u64,
) -> EscapeCheck {
    let leaving: f64 = energy.leaving.iter().sum();
    let solution = if leaving > 0.0 {
        energy.escaped.iter().sum::<f64>() / leaving
    } else {
        0.0
    };
    let triangles: Vec<([DVec3; 3], f64)> = (lit.triangles.iter())
        .map(|t| {
            let corners = t.map(|k| lit.positions[k as usize].as_dvec3());
            let b: f64 = (t.iter())
                .map(|&k| {
                    lit.radiosity[k as usize]
                        .iter()
                        .map(|&x| x as f64)
                        .sum::<f64>()
                })
                .sum();
            let area = 0.5
                * (corners[1] - corners[0])
                    .cross(corners[2] - corners[0])
                    .length();
            (corners, area * b.max(0.0))
        })
        .collect();
    let front = |t: &[u32; 3]| -> DVec3 {
        (t.iter())
            .map(|&k| lit.normals[k as usize].as_dvec3())
            .sum()
    };
    let normals: Vec<DVec3> = (lit.triangles.iter().zip(&triangles))
        .map(|(t, (c, _))| {
            let n = (c[1] - c[0]).cross(c[2] - c[0]).normalize_or_zero();
            if n.dot(front(t)) < 0.0 {
                -n
            } else {
                n
            }
        })
        .collect();
    let Some((escaped, cast)) = share_escaping(&triangles, &normals, visibility, rays, seed) else {
        return EscapeCheck::default();
    };
    let p = escaped as f64 / cast as f64;
    // The binomial error, kept above zero where no ray or every ray escaped.
    let noise = ((p * (1.0 - p)).max(1.0 / cast as f64) / cast as f64).sqrt();
    let lost = solution - p;
    let beyond = (lost - 4.0 * noise).max(0.0);
    let emitted: f64 = energy.emitted.iter().sum();
    let bounces = if emitted > 0.0 {
        (leaving - emitted).max(0.0) / emitted / (1.0 - p).max(1e-3)
    } else {
        0.0
    };
    let bias = beyond * bounces;
    let warning = (beyond > TOLERATED || bias > TOLERATED_BIAS).then(|| {
        format!(
            "the solution loses {:.1} % of the light leaving the surfaces: it lets {:.1} % escape, \
             where rays find {:.1} ± {:.1} % leaving the scene; its radiosity reads about \
             {:.1} % low (raise --quality, or choose --solver gauss-seidel for a small scene)",
            100.0 * lost,
            100.0 * solution,
            100.0 * p,
            100.0 * noise,
            100.0 * bias
        )
    });
    EscapeCheck {
        solution,
        rays: p,
        noise,
        cast,
        lost,
        bias,
        warning,
    }
}

/// Casts `rays` rays leaving the fronts of `triangles`, each drawn in proportion to its
/// weight, from a uniform point of it along a cosine-distributed direction about its
/// normal; returns how many hit nothing and how many were cast (`None` where no triangle
/// has weight).
pub fn share_escaping(
    triangles: &[([DVec3; 3], f64)],
    normals: &[DVec3],
    visibility: &Visibility,
    rays: usize,
    seed: u64,
) -> Option<(usize, usize)> {
    let mut cumulative = Vec::with_capacity(triangles.len());
    let mut total = 0.0;
    let mut lo = DVec3::INFINITY;
    let mut hi = DVec3::NEG_INFINITY;
    for (corners, w) in triangles {
        total += w;
        cumulative.push(total);
        for c in corners {
            lo = lo.min(*c);
            hi = hi.max(*c);
        }
    }
    if total.is_nan() || total <= 0.0 || rays == 0 {
        return None;
    }
    let diagonal = (hi - lo).length();
    let (reach, offset) = (2.0 * diagonal, 1e-5 * diagonal);
    let mut rng = Rng::for_pair(seed, u64::MAX, 1);
    let mut escaped = 0;
    for _ in 0..rays {
        let u = rng.next_f64() * total;
        let at = cumulative.partition_point(|&s| s < u);
        let at = at.min(triangles.len() - 1);
        let (corners, n) = (triangles[at].0, normals[at]);
        let x = sample::map_to_element(&corners, rng.next_f64(), rng.next_f64()) + offset * n;
        let (r, phi) = (rng.next_f64().sqrt(), 2.0 * PI * rng.next_f64());
        let (t1, t2) = n.any_orthonormal_pair();
        let d = r * phi.cos() * t1 + r * phi.sin() * t2 + (1.0 - r * r).sqrt() * n;
        if !visibility.occluded(x.as_vec3(), (x + reach * d).as_vec3()) {
            escaped += 1;
        }
    }
    Some((escaped, rays))
}
