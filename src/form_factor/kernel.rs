//! The point-to-polygon form factor (Lambert; Nishita and Nakamae 1985).
//!
//! For a differential area at `x` with unit normal `n` and a planar polygon with vertices
//! `p_k`, the unoccluded factor is
//!
//! ```text
//! F(x -> P) = 1/(2 pi) * | sum_k  gamma_k * n . (r_k x r_{k+1}) / |r_k x r_{k+1}| |,
//! r_k = p_k - x,   gamma_k = angle between r_k and r_{k+1}.
//! ```
//!
//! It is exact for any distance, finite even for polygons touching `x`, where the
//! point-to-point kernel `cos cos / (pi r^2)` diverges. The polygon is first clipped to the
//! hemisphere above `x` (the formula needs it), and only its front side emits. Far from a
//! polygon for its size, the same factor is `int_P cos cos / (pi r^2) dA`, integrated by a
//! Gauss rule at a fraction of the cost ([`point_to_patch`] chooses).

use glam::DVec3;
use std::f64::consts::PI;

/// Most vertices a clipped polygon can have for the inputs used here (quads and triangles,
/// plus one per clipping plane).
const MAX_CLIPPED: usize = 8;

/// How far in front of a polygon's plane a point must be, relative to its coordinates, to
/// be in front of it: a few units of single precision, which the geometry is in.
const PLANE_ROUNDING: f64 = 4.0 * f32::EPSILON as f64;

/// Cosine of 1 degree: sources within it of the receiver's facing send nothing.
const PARALLEL_COS: f64 = 0.999_847_695;

/// Unoccluded form factor from the differential area (`x`, `n`) to the convex planar
/// polygon `polygon` whose front normal is `polygon_normal` (unit vectors).
///
/// Zero when `x` is behind or in the polygon's plane, or the polygon is below x's horizon.
pub fn point_to_polygon(x: DVec3, n: DVec3, polygon: &[DVec3], polygon_normal: DVec3) -> f64 {
    debug_assert!(polygon.len() < MAX_CLIPPED);
    // Only the front side emits.
    if !in_front(x, polygon[0], polygon_normal) {
        return 0.0;
    }
    // A source facing the receiver's way within a degree lies in or below its horizon, up
    // to a sliver worth at most ~1/300 of it. It must count as nothing: for x on its
    // boundary (the fold of a warped quad) the contour sum below is decided by rounding.
    if n.dot(polygon_normal) >= PARALLEL_COS {
        return 0.0;
    }
    let mut clipped = [DVec3::ZERO; MAX_CLIPPED];
    let count = clip_to_hemisphere(x, n, polygon, &mut clipped);
    if count < 3 {
        return 0.0;
    }
    let mut sum = 0.0;
    for k in 0..count {
        sum += edge_term(x, n, clipped[k], clipped[(k + 1) % count]);
    }
    (sum / (2.0 * PI)).abs()
}

/// One edge's share of the contour sum, `gamma n . unit(r_a x r_b)`: the sum over a polygon's
/// edges (in order) is `2 pi` times its factor, so elements sharing an edge share the term
/// with opposite signs.
pub fn edge_term(x: DVec3, n: DVec3, a: DVec3, b: DVec3) -> f64 {
    let (a, b) = (a - x, b - x);
    let c = a.cross(b);
    let len = c.length();
    // An edge on a line through x subtends no solid angle.
    if len <= 1e-300 {
        return 0.0;
    }
    angle(len, a.dot(b)) * n.dot(c) / len
}

/// `tan(pi / 8)`: the reduced argument of [`angle`] stays within it.
const TAN_PI_8: f64 = 0.414_213_562_373_095_03;

/// `atan(w) / w` as a polynomial in `w^2` for `|w| <= tan(pi / 8)`: a least-squares fit at
/// Chebyshev nodes, within 2e-15 relative of `atan` there.
const ATAN: [f64; 10] = [
    0.999_999_999_999_999,
    -0.333_333_333_332_433_87,
    0.199_999_999_806_393_02,
    -0.142_857_127_645_245_97,
    0.111_110_513_738_830_91,
    -0.090_895_658_984_516_64,
    0.076_738_427_147_888,
    -0.065_075_319_858_813_94,
    0.050_289_980_918_241_765,
    -0.025_364_834_370_921_047,
];

/// `atan2(y, x)` for `y >= 0`, an angle in `[0, pi]`, to within a few units in the last
/// place. Each edge of every kernel takes one, and libm's `atan2` cost about twice as
/// much: a multiple of `pi / 4` takes the angle to within `pi / 8` of it, where the series
/// is short.
fn angle(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    let (base, w) = if y <= TAN_PI_8 * x.abs() {
        (if x > 0.0 { 0.0 } else { PI }, y / x)
    } else if x.abs() <= TAN_PI_8 * y {
        (FRAC_PI_2, -x / y)
    } else if x > 0.0 {
        (FRAC_PI_4, (y - x) / (y + x))
    } else {
        (3.0 * FRAC_PI_4, (x + y) / (x - y))
    };
    let z = w * w;
    let (z2, c) = (z * z, &ATAN);
    let z4 = z2 * z2;
    let low = (c[0] + c[1] * z) + z2 * (c[2] + c[3] * z);
    let high = (c[4] + c[5] * z) + z2 * (c[6] + c[7] * z);
    base + w * (low + z4 * (high + z4 * (c[8] + c[9] * z)))
}

/// Sources at least this many times their radius from the point are integrated by
/// [`point_to_far_polygon`]: there it is within 0.5 % of the closed form (0.05 % on
/// average), and the error falls as the fourth power of the source's size over its
/// distance.
pub const FAR: f64 = 4.0;

/// The unoccluded factor from (`x`, `n`) to a patch of 3 or 4 `corners` with the given
/// `centre` and `radius`: [`point_to_far_polygon`] where the patch is [`FAR`] and above the
/// horizon of `x`, [`point_to_polygon`] elsewhere.
pub fn point_to_patch(
    x: DVec3,
    n: DVec3,
    corners: &[DVec3],
    normal: DVec3,
    (centre, radius): (DVec3, f64),
) -> f64 {
    if x.distance_squared(centre) >= (FAR * radius).powi(2)
        && needs_no_clipping(x, n, corners, normal)
    {
        point_to_far_polygon(x, n, corners, normal)
    } else {
        point_to_polygon(x, n, corners, normal)
    }
}

/// The points of the 2 x 2 Gauss rule on `[0, 1]`, `(1 -+ 1 / sqrt 3) / 2`.
const GAUSS: [f64; 2] = [0.211_324_865_405_187_1, 0.788_675_134_594_812_9];

/// The six-point rule of degree 4 on a triangle (Dunavant 1985): each entry is a
/// barycentric weight `a` for one corner (`(1 - a) / 2` for the other two), taken at all
/// three corners, and the weight of each of those three points.
const TRIANGLE_RULE: [(f64, f64); 2] = [
    (0.108_103_018_168_070, 0.223_381_589_678_011),
    (0.816_847_572_980_459, 0.109_951_743_655_322),
];

/// The unoccluded factor from (`x`, `n`) to a convex planar polygon of 3 or 4 corners, by
/// quadrature of the point kernel: the 2 x 2 Gauss rule over a quad's bilinear map, the
/// six-point rule of degree 4 over a triangle. The point kernels cost about half of
/// [`point_to_polygon`]'s clipping and arctangents, and agree with it where the polygon is
/// [`FAR`] and wholly above the horizon of `x` (nothing is clipped: the kernel is smooth on
/// it).
pub fn point_to_far_polygon(x: DVec3, n: DVec3, polygon: &[DVec3], polygon_normal: DVec3) -> f64 {
    debug_assert!(matches!(polygon.len(), 3 | 4));
    let value = |y: DVec3| {
        let d = y - x;
        let (a, b, q) = (n.dot(d), -polygon_normal.dot(d), d.length_squared());
        if a <= 0.0 || b <= 0.0 {
            0.0
        } else {
            a * b / (q * q)
        }
    };
    let sum = if let &[p0, p1, p2, p3] = polygon {
        // The bilinear map's Jacobian at each point weighs it: a split quad need not be a
        // parallelogram.
        let mut sum = 0.0;
        for v in GAUSS {
            for u in GAUSS {
                let du = (p1 - p0) * (1.0 - v) + (p2 - p3) * v;
                let dv = (p3 - p0) * (1.0 - u) + (p2 - p1) * u;
                let y = (p0 * (1.0 - u) + p1 * u) * (1.0 - v) + (p3 * (1.0 - u) + p2 * u) * v;
                sum += 0.25 * polygon_normal.dot(du.cross(dv)) * value(y);
            }
        }
        sum
    } else {
        let [p0, p1, p2] = [polygon[0], polygon[1], polygon[2]];
        let area = 0.5 * polygon_normal.dot((p1 - p0).cross(p2 - p0));
        let mut sum = 0.0;
        for &(a, w) in &TRIANGLE_RULE {
            let b = 0.5 * (1.0 - a);
            let each = value(a * p0 + b * (p1 + p2))
                + value(a * p1 + b * (p2 + p0))
                + value(a * p2 + b * (p0 + p1));
            sum += w * area * each;
        }
        sum
    };
    sum / PI
}

/// Whether `x` is in front of the plane through `p` of normal `normal` by more than the
/// rounding of its single-precision coordinates ([`PLANE_ROUNDING`]). A point of one face
/// of a two-sided surface lies in the plane of its twin, back to back, and of the
/// neighbours of its twin where the surface barely bends; there the sign was rounding's,
/// and the contour sum over a polygon all on x's horizon gave a factor of up to 1, as if x
/// saw a whole hemisphere of the twin.
fn in_front(x: DVec3, p: DVec3, normal: DVec3) -> bool {
    (x - p).dot(normal) > PLANE_ROUNDING * x.abs().max_element()
}

/// Whether every part of `polygon` can be summed without clipping: x strictly in front of it,
/// not facing its way, and the whole polygon above x's horizon. Then the factor to any piece
/// of it is `|sum of edge_term| / (2 pi)`.
pub fn needs_no_clipping(x: DVec3, n: DVec3, polygon: &[DVec3], polygon_normal: DVec3) -> bool {
    in_front(x, polygon[0], polygon_normal)
        && n.dot(polygon_normal) < PARALLEL_COS
        && polygon.iter().all(|p| n.dot(*p - x) >= 0.0)
}

/// Sutherland-Hodgman clip of a convex polygon to the half-space `n . (y - x) >= 0`.
fn clip_to_hemisphere(
    x: DVec3,
    n: DVec3,
    polygon: &[DVec3],
    out: &mut [DVec3; MAX_CLIPPED],
) -> usize {
    let heights: [f64; MAX_CLIPPED] =
        std::array::from_fn(|k| polygon.get(k).map_or(0.0, |p| n.dot(*p - x)));
    let len = polygon.len();
    if heights[..len].iter().all(|&h| h >= 0.0) {
        out[..len].copy_from_slice(polygon);
        return len;
    }
    let mut count = 0;
    for k in 0..len {
        let (p, q) = (polygon[k], polygon[(k + 1) % len]);
        let (hp, hq) = (heights[k], heights[(k + 1) % len]);
        if hp >= 0.0 {
            out[count] = p;
            count += 1;
        }
        if (hp >= 0.0) != (hq >= 0.0) {
            let t = hp / (hp - hq);
            out[count] = p + (q - p) * t;
            count += 1;
        }
    }
    count
}

/// The point-to-point kernel `K = (n . d)(-ny . d) / (pi |d|^4)`, `d = y - x`, between
/// (`x`, `n`) and a source point `y` of unit normal `ny` (the factor per unit source area
/// far from the source), and its gradient with respect to `y` (how the light from a point
/// of a source changes as the point moves). Both zero where either side faces away.
pub fn point_kernel(x: DVec3, n: DVec3, y: DVec3, ny: DVec3) -> (f64, DVec3) {
    let d = y - x;
    let (a, b, q) = (n.dot(d), -ny.dot(d), d.length_squared());
    if a <= 0.0 || b <= 0.0 {
        return (0.0, DVec3::ZERO);
    }
    let scale = 1.0 / (PI * q * q);
    let gradient = ((b * n - a * ny) - (4.0 * a * b / q) * d) * scale;
    (a * b * scale, gradient)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_square_at(z: f64) -> [DVec3; 4] {
        // Facing -z (down), counter-clockwise seen from below.
        [
            DVec3::new(0.0, 0.0, z),
            DVec3::new(0.0, 1.0, z),
            DVec3::new(1.0, 1.0, z),
            DVec3::new(1.0, 0.0, z),
        ]
    }

    #[test]
    fn matches_lambert_values_of_parallel_squares() {
        // Point factors from the parallel-squares case (Lambert's formula, exact).
        let square = unit_square_at(1.0);
        let cases = [
            ((0.5, 0.5), 0.23945647),
            ((0.25, 0.25), 0.207842584),
            ((0.5, 0.0), 0.180368741),
            ((0.0, 0.0), 0.138531606),
        ];
        for ((px, py), expected) in cases {
            let f = point_to_polygon(DVec3::new(px, py, 0.0), DVec3::Z, &square, -DVec3::Z);
            assert!((f - expected).abs() < 1e-8, "{f} vs {expected}");
        }
    }

    #[test]
    fn the_angle_is_atan2_to_a_few_units_in_the_last_place() {
        // Both signs of x, every sector's boundary, and the ends 0 and pi.
        let mut worst: f64 = 0.0;
        for k in 0..=100_000 {
            let theta = PI * k as f64 / 100_000.0;
            let (y, x) = (theta.sin().abs() * 3.7, theta.cos() * 3.7);
            let (got, want) = (angle(y, x), y.atan2(x));
            worst = worst.max((got - want).abs() / want.max(f64::MIN_POSITIVE));
        }
        assert!(worst < 5e-15, "worst relative error {worst:e}");
        assert_eq!(angle(0.0, 1.0), 0.0);
        assert_eq!(angle(0.0, -1.0), PI);
        assert!((angle(1e-200, 1.0) - 1e-200).abs() < 1e-214);
    }

    #[test]
    fn far_polygons_quadrature_agrees_with_the_closed_form() {
        use crate::form_factor::sample::Rng;
        let mut rng = Rng::for_pair(7, 0, 0);
        let mut unit = || {
            let v = DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64()) * 2.0 - 1.0;
            v.normalize()
        };
        // A trapezoid (not a parallelogram) and a triangle in the plane z = 0, facing +z.
        let quad = [(0., 0.), (1., 0.), (0.8, 0.6), (0.1, 0.7)];
        let triangle = [(0., 0.), (1., 0.), (0.3, 0.9)];
        for shape in [&quad[..], &triangle[..]] {
            let corners: Vec<DVec3> = shape.iter().map(|&(a, b)| DVec3::new(a, b, 0.)).collect();
            let centre = corners.iter().sum::<DVec3>() / corners.len() as f64;
            let radius = corners
                .iter()
                .map(|c| c.distance(centre))
                .fold(0.0, f64::max);
            let (mut worst, mut mean, mut count) = (0.0f64, 0.0, 0);
            let mut far_worst = 0.0f64;
            while count < 400 {
                let (mut dir, mut n) = (unit(), unit());
                dir.z = dir.z.abs().max(0.1);
                let x = centre + dir.normalize() * FAR * radius;
                if n.dot(centre - x) < 0.0 {
                    n = -n;
                }
                if !needs_no_clipping(x, n, &corners, DVec3::Z) {
                    continue;
                }
                let exact = point_to_polygon(x, n, &corners, DVec3::Z);
                let error = (point_to_far_polygon(x, n, &corners, DVec3::Z) / exact - 1.0).abs();
                (worst, mean, count) = (worst.max(error), mean + error, count + 1);
                // Twice as far, the error falls by about the fourth power of two.
                let y = centre + (x - centre) * 2.0;
                let exact = point_to_polygon(y, n, &corners, DVec3::Z);
                let error = (point_to_far_polygon(y, n, &corners, DVec3::Z) / exact - 1.0).abs();
                far_worst = far_worst.max(error);
            }
            mean /= count as f64;
            assert!(
                worst < 5e-3 && mean < 1e-3,
                "{shape:?}: worst {worst:e}, mean {mean:e}"
            );
            assert!(
                far_worst < worst / 6.0,
                "{shape:?}: {far_worst:e} at twice {worst:e}"
            );
        }
    }

    #[test]
    fn back_side_and_below_horizon_give_zero() {
        let square = unit_square_at(1.0);
        // Seen from above, the square shows its back.
        assert_eq!(
            point_to_polygon(DVec3::new(0.5, 0.5, 2.0), -DVec3::Z, &square, -DVec3::Z),
            0.0
        );
        // Receiver facing away.
        assert_eq!(
            point_to_polygon(DVec3::new(0.5, 0.5, 0.0), -DVec3::Z, &square, -DVec3::Z),
            0.0
        );
    }

    #[test]
    fn a_point_in_a_polygons_plane_sees_none_of_it_whatever_the_rounding() {
        // The centroid of a triangle of single-precision corners, seen from the twin that
        // faces the other way (the other face of a two-sided surface): x lies in the
        // twin's plane up to rounding, and the factor is 0, not the hemisphere's 1.
        let mut rng = crate::form_factor::sample::Rng::for_pair(7, 0, 0);
        let mut u = || (rng.next_f64() * 6.0 - 3.0) as f32 as f64;
        for _ in 0..200 {
            let t = [0, 1, 2].map(|_| DVec3::new(u(), u(), u()));
            let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
            let c = ((t[0] + t[1] + t[2]) / 3.0).as_vec3().as_dvec3();
            let twin = [t[0], t[2], t[1]];
            assert_eq!(point_to_polygon(c, n, &twin, -n), 0.0, "{t:?}");
            assert!(!needs_no_clipping(c, n, &twin, -n), "{t:?}");
        }
    }

    #[test]
    fn infinite_plane_half_hemisphere_and_clipping() {
        // A huge wall x = 0 facing +x, seen from a floor point at its foot: half the
        // hemisphere's projected area, 1/2.
        let s = 1e4;
        let wall = [
            DVec3::new(0.0, -s, 0.0),
            DVec3::new(0.0, s, 0.0),
            DVec3::new(0.0, s, s),
            DVec3::new(0.0, -s, s),
        ];
        let wall_normal = DVec3::X;
        let f = point_to_polygon(DVec3::new(1e-9, 0.0, 0.0), DVec3::Z, &wall, wall_normal);
        assert!((f - 0.5).abs() < 1e-4, "{f}");
        // The same wall extending below the floor is clipped to the hemisphere.
        let tall = wall.map(|p| DVec3::new(p.x, p.y, p.z - s / 2.0));
        let f = point_to_polygon(DVec3::new(1e-9, 0.0, 0.0), DVec3::Z, &tall, wall_normal);
        assert!((f - 0.5).abs() < 1e-4, "{f}");
    }

    #[test]
    fn sums_to_one_inside_a_closed_cube() {
        let x = DVec3::new(0.3, 0.6, 0.0);
        let c = |a: f64, b: f64, d: f64| DVec3::new(a, b, d);
        // Six inward-facing faces of the unit cube (counter-clockwise seen from inside).
        let faces: [[DVec3; 4]; 6] = [
            [c(0., 0., 0.), c(1., 0., 0.), c(1., 1., 0.), c(0., 1., 0.)],
            [c(0., 0., 1.), c(0., 1., 1.), c(1., 1., 1.), c(1., 0., 1.)],
            [c(0., 0., 0.), c(0., 0., 1.), c(1., 0., 1.), c(1., 0., 0.)],
            [c(0., 1., 0.), c(1., 1., 0.), c(1., 1., 1.), c(0., 1., 1.)],
            [c(0., 0., 0.), c(0., 1., 0.), c(0., 1., 1.), c(0., 0., 1.)],
            [c(1., 0., 0.), c(1., 0., 1.), c(1., 1., 1.), c(1., 1., 0.)],
        ];
        let total: f64 = faces
            .iter()
            .map(|f| {
                let normal = (f[1] - f[0]).cross(f[2] - f[0]).normalize();
                point_to_polygon(x, DVec3::Z, f, normal)
            })
            .sum();
        assert!((total - 1.0).abs() < 1e-12, "{total}");
    }

    #[test]
    fn the_point_kernels_gradient_matches_its_differences() {
        let (x, n) = (DVec3::new(0.1, -0.2, 0.0), DVec3::Z);
        let ny = DVec3::new(0.3, 0.1, -1.0).normalize();
        let y = DVec3::new(0.4, 0.3, 1.5);
        let k = |y: DVec3| point_kernel(x, n, y, ny).0;
        let g = point_kernel(x, n, y, ny).1;
        let h = 1e-5;
        for axis in [DVec3::X, DVec3::Y, DVec3::Z] {
            let diff = (k(y + h * axis) - k(y - h * axis)) / (2.0 * h);
            assert!(
                (g.dot(axis) - diff).abs() < 1e-6 * g.length(),
                "{g} vs {diff}"
            );
        }
        // Facing away: no light, and none gained by moving a little.
        assert_eq!(point_kernel(x, -n, y, ny), (0.0, DVec3::ZERO));
    }

    #[test]
    fn the_point_kernel_is_a_far_polygons_factor_per_area() {
        // A 0.1 m square 2 m above a point, tilted: the point formula is within (size /
        // distance)^2 of the exact factor.
        let x = DVec3::new(0.3, -0.2, 0.0);
        let square = unit_square_at(2.0)
            .map(|p| 0.1 * (p - DVec3::new(0.5, 0.5, 2.0)) + DVec3::new(0.5, 0.5, 2.0));
        let centre = DVec3::new(0.5, 0.5, 2.0);
        let exact = point_to_polygon(x, DVec3::Z, &square, -DVec3::Z);
        let point = 0.01 * point_kernel(x, DVec3::Z, centre, -DVec3::Z).0;
        assert!(
            (point / exact - 1.0).abs() < (0.1f64 / 2.0).powi(2),
            "{point} vs {exact}"
        );
        assert_eq!(point_kernel(x, -DVec3::Z, centre, -DVec3::Z).0, 0.0);
    }
}
