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
//! hemisphere above `x` (the formula needs it), and only its front side emits.

use glam::DVec3;
use std::f64::consts::PI;

/// Most vertices a clipped polygon can have for the inputs used here (quads and triangles,
/// plus one per clipping plane).
const MAX_CLIPPED: usize = 8;

/// Cosine of 1 degree: sources within it of the receiver's facing send nothing.
const PARALLEL_COS: f64 = 0.999_847_695;

/// Unoccluded form factor from the differential area (`x`, `n`) to the convex planar
/// polygon `polygon` whose front normal is `polygon_normal` (unit vectors).
///
/// Zero when `x` is behind or in the polygon's plane, or the polygon is below x's horizon.
pub fn point_to_polygon(x: DVec3, n: DVec3, polygon: &[DVec3], polygon_normal: DVec3) -> f64 {
    debug_assert!(polygon.len() < MAX_CLIPPED);
    // Only the front side emits.
    if (x - polygon[0]).dot(polygon_normal) <= 0.0 {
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
    len.atan2(a.dot(b)) * n.dot(c) / len
}

/// Whether every part of `polygon` can be summed without clipping: x strictly in front of it,
/// not facing its way, and the whole polygon above x's horizon. Then the factor to any piece
/// of it is `|sum of edge_term| / (2 pi)`.
pub fn needs_no_clipping(x: DVec3, n: DVec3, polygon: &[DVec3], polygon_normal: DVec3) -> bool {
    (x - polygon[0]).dot(polygon_normal) > 0.0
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
