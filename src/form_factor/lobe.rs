//! Cosine lobes in spherical harmonics of order two: how a cluster's surfaces emit toward,
//! and take light from, each direction.
//!
//! A patch of normal `n` projects its area along a direction `w` by the clamped cosine
//! `max(0, n . w)`, a zonal function with the expansion
//!
//! ```text
//! max(0, n . w) = sum_l f_l sum_m Y_lm(n) Y_lm(w),   f_0 = pi, f_1 = 2 pi / 3, f_2 = pi / 4, ...
//! ```
//!
//! (Ramamoorthi and Hanrahan 2001). Cut after `l = 2` (nine terms), the sum over a cluster's
//! patches of `B_k A_k max(0, n_k . w)` is a nine-coefficient [`Lobe`] per colour channel, and
//! so is the irradiance a cluster takes in over its links, turned into each patch's own
//! cosine at its normal. The cut keeps the `l = 0` term exactly, so a lobe carries its
//! total power (integrated over all directions) without error; a single patch's lobe is off
//! by at most `0.1` of its peak, near grazing directions (and `+6 %` at the peak). Six axis
//! weights, the other cheap choice, overstate a sphere's projected area by up to `sqrt(3)`.
//!
//! A flat cluster (a wall or a table top split into many polygons, every normal `n` the
//! same) needs no expansion: its lobe is `P max(0, n . w)` with `P = sum_k B_k A_k`, which
//! the `l = 0` term keeps exactly ([`toward`]).

use glam::Vec3;
use std::f32::consts::PI;

/// Nine real spherical-harmonic coefficients (l <= 2) per RGB channel.
pub type Lobe = [[f32; 3]; 9];

/// The clamped cosine's expansion factors `f_l`, one per coefficient.
const COSINE: [f32; 9] = [
    PI,
    2.0 * PI / 3.0,
    2.0 * PI / 3.0,
    2.0 * PI / 3.0,
    PI / 4.0,
    PI / 4.0,
    PI / 4.0,
    PI / 4.0,
    PI / 4.0,
];

/// `Y_00`, the constant harmonic `1 / (2 sqrt(pi))`.
const Y00: f32 = 0.282_094_8;

/// The real spherical harmonics `Y_lm(w)` for l <= 2 at a unit direction.
pub fn basis(w: Vec3) -> [f32; 9] {
    let (x, y, z) = (w.x, w.y, w.z);
    [
        Y00,
        0.488_602_5 * y,
        0.488_602_5 * z,
        0.488_602_5 * x,
        1.092_548_4 * x * y,
        1.092_548_4 * y * z,
        0.315_391_57 * (3.0 * z * z - 1.0),
        1.092_548_4 * x * z,
        0.546_274_2 * (x * x - y * y),
    ]
}

/// Adds `weight * max(0, n . w)` (a clamped cosine about the unit direction `n`) to `lobe`.
pub fn add_cosine(lobe: &mut Lobe, n: Vec3, weight: [f64; 3]) {
    let y = basis(n);
    for k in 0..9 {
        let s = COSINE[k] * y[k];
        for c in 0..3 {
            lobe[k][c] += s * weight[c] as f32;
        }
    }
}

/// One clamped cosine `max(0, u . n)` as the expansion has it: what [`add_cosine`] about
/// `u` then [`eval`] at `n` give for a single direction (before [`eval`]'s clamp at zero).
pub fn cosine(u: Vec3, n: Vec3) -> f64 {
    let (a, b) = (basis(u), basis(n));
    (0..9).map(|k| (COSINE[k] * a[k] * b[k]) as f64).sum()
}

/// Adds `scale * other` to `lobe`.
pub fn add(lobe: &mut Lobe, other: &Lobe, scale: f32) {
    for k in 0..9 {
        for c in 0..3 {
            lobe[k][c] += scale * other[k][c];
        }
    }
}

/// The lobe's value toward the unit direction `w`, per channel, never negative (the cut
/// expansion dips slightly below zero behind a single patch).
pub fn eval(lobe: &Lobe, w: Vec3) -> [f64; 3] {
    let y = basis(w);
    std::array::from_fn(|c| {
        let v: f32 = (0..9).map(|k| y[k] * lobe[k][c]).sum();
        v.max(0.0) as f64
    })
}

/// The total weight of the cosines added to `lobe`, per channel: `P = sum_k B_k A_k` for a
/// cluster's power (the `l = 0` coefficient of `P max(0, n . w)` is `pi Y_00 P`, whatever
/// `n`).
pub fn power(lobe: &Lobe) -> [f64; 3] {
    std::array::from_fn(|c| (lobe[0][c] / (COSINE[0] * Y00)) as f64)
}

/// A cluster's lobe toward `w`: exact, `P max(0, n . w)`, where every cosine added shares the
/// axis `normal`; the order-two expansion ([`eval`]) otherwise.
pub fn toward(lobe: &Lobe, normal: Option<Vec3>, w: Vec3) -> [f64; 3] {
    match normal {
        Some(n) => {
            let cosine = n.dot(w).max(0.0) as f64;
            power(lobe).map(|p| p * cosine)
        }
        None => eval(lobe, w),
    }
}

/// One channel's lobe: a cluster's projected area `sum_k A_k max(0, n_k . w)`, what its
/// [`Lobe`] is at unit radiosity. A cluster link's factor is normalised by it, so that the
/// link carries the power its quadrature finds whatever the lobe's cut makes of the shape.
pub type AreaLobe = [f32; 9];

/// Adds `area * max(0, n . w)` to `lobe`.
pub fn add_area(lobe: &mut AreaLobe, n: Vec3, area: f32) {
    let y = basis(n);
    for k in 0..9 {
        lobe[k] += COSINE[k] * y[k] * area;
    }
}

/// The projected area toward the unit direction `w`: exact, `A max(0, n . w)`, where every
/// cosine added shares the axis `normal`, the order-two expansion (never negative)
/// otherwise; as [`toward`] is for a lobe of radiosity.
pub fn area_toward(lobe: &AreaLobe, normal: Option<Vec3>, w: Vec3) -> f64 {
    match normal {
        Some(n) => (lobe[0] / (COSINE[0] * Y00)) as f64 * n.dot(w).max(0.0) as f64,
        None => {
            let y = basis(w);
            ((0..9).map(|k| y[k] * lobe[k]).sum::<f32>()).max(0.0) as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn direction(theta: f32, phi: f32) -> Vec3 {
        Vec3::new(
            theta.sin() * phi.cos(),
            theta.sin() * phi.sin(),
            theta.cos(),
        )
    }

    #[test]
    fn one_patch_is_within_a_tenth_of_its_cosine() {
        let n = Vec3::new(0.3, -0.5, 0.8).normalize();
        let mut lobe = Lobe::default();
        add_cosine(&mut lobe, n, [1.0, 2.0, 0.0]);
        let mut worst = 0.0f64;
        for i in 0..=40 {
            for j in 0..80 {
                let w = direction(PI * i as f32 / 40.0, 2.0 * PI * j as f32 / 80.0);
                let exact = n.dot(w).max(0.0) as f64;
                let v = eval(&lobe, w);
                worst = worst.max((v[0] - exact).abs());
                assert!((v[1] - 2.0 * v[0]).abs() < 1e-5 && v[2] == 0.0);
            }
        }
        // The order-two cut of the clamped cosine: 1.0625 at the peak, 0.094 at grazing.
        assert!((0.09..0.1).contains(&worst), "worst {worst}");
    }

    #[test]
    fn one_cosine_is_what_a_lobe_of_it_gives() {
        let u = Vec3::new(0.3, -0.5, 0.8).normalize();
        let mut lobe = Lobe::default();
        add_cosine(&mut lobe, u, [1.0; 3]);
        for i in 0..=20 {
            for j in 0..40 {
                let n = direction(PI * i as f32 / 20.0, 2.0 * PI * j as f32 / 40.0);
                let (one, whole) = (cosine(u, n), eval(&lobe, n)[0]);
                assert!((one.max(0.0) - whole).abs() < 1e-6, "{one} {whole}");
                // The expansion's value: within a tenth of the exact clamped cosine.
                assert!((one - u.dot(n).max(0.0) as f64).abs() < 0.1, "{one}");
            }
        }
    }

    #[test]
    fn a_sphere_of_patches_projects_its_disc_in_every_direction() {
        // Area-uniform normals over a unit sphere: sum A max(0, n . w) = pi r^2 = pi.
        let (rings, segments) = (60, 120);
        let mut lobe = Lobe::default();
        for i in 0..rings {
            for j in 0..segments {
                let theta = PI * (i as f32 + 0.5) / rings as f32;
                let phi = 2.0 * PI * (j as f32 + 0.5) / segments as f32;
                let area = theta.sin() * (PI / rings as f32) * (2.0 * PI / segments as f32);
                add_cosine(&mut lobe, direction(theta, phi), [area as f64; 3]);
            }
        }
        for w in [Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 1.0).normalize()] {
            let v = eval(&lobe, w)[0];
            assert!(
                (v / std::f64::consts::PI - 1.0).abs() < 1e-3,
                "{v} toward {w}"
            );
        }
    }

    #[test]
    fn a_flat_lobe_is_its_clamped_cosine_exactly() {
        // Tiles of one wall, powers 1, 2 and 0.5: `P max(0, n . w)` with P = 3.5, where the
        // order-two expansion is 6 % high toward the normal.
        let n = Vec3::new(0.0, -0.6, 0.8);
        let mut lobe = Lobe::default();
        for p in [1.0, 2.0, 0.5] {
            add_cosine(&mut lobe, n, [p, 0.0, 2.0 * p]);
        }
        for i in 0..=40 {
            for j in 0..80 {
                let w = direction(PI * i as f32 / 40.0, 2.0 * PI * j as f32 / 80.0);
                let exact = 3.5 * n.dot(w).max(0.0) as f64;
                let v = toward(&lobe, Some(n), w);
                assert!(
                    (v[0] - exact).abs() < 1e-5 * 3.5,
                    "{v:?} vs {exact} toward {w}"
                );
                assert!(v[1] == 0.0 && (v[2] - 2.0 * v[0]).abs() < 1e-5 * 7.0);
            }
        }
        let peak = eval(&lobe, n)[0] / 3.5;
        assert!((peak - 1.0625).abs() < 1e-4, "{peak}");
        assert_eq!(toward(&lobe, None, n), eval(&lobe, n));
    }

    #[test]
    fn the_total_power_is_kept_exactly() {
        // Integrated over all directions, a clamped cosine gives pi whatever its axis; the
        // lobe's l = 0 term is that integral over 4 pi.
        let mut lobe = Lobe::default();
        add_cosine(&mut lobe, Vec3::new(0.0, 0.6, -0.8), [2.0; 3]);
        let integral = 4.0 * PI * lobe[0][0] * 0.282_094_8;
        assert!((integral / (2.0 * PI) - 1.0).abs() < 1e-5, "{integral}");
    }
}
