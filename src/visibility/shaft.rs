//! Shaft culling: whether any triangle could cut a segment inside the convex hull of a few
//! points, so that every shadow ray between two surfaces is known to arrive without casting
//! one (Haines and Wallace, "Shaft Culling for Efficient Ray-Traced Radiosity", 1991).
//!
//! Shadow rays between a point `x` and a polygon `S`, or between two polygons `R` and `S`,
//! run between points of those ends (lifted off their surfaces); each segment lies in the
//! convex hull `H` of the ends' corners, a [`Shaft`]:
//!
//! ```text
//! H = { p : n_k . p <= d_k for every face k },   V(x, y) = 1 for every x, y in H
//!     when no triangle meets the interior of H.
//! ```
//!
//! A triangle cannot meet the interior when one plane leaves it outside: a face plane of `H`
//! with all three vertices beyond it, or the triangle's own plane with all of `H` on one
//! side (a surface the shaft only touches, such as the floor a wall patch stands on). The
//! boxes of the crate's BVH are culled the same way, by the face planes, four children at a
//! time, before their triangles are read. The test is conservative (a triangle it keeps may still miss `H`; then rays are
//! cast as usual), except that a triangle within a rounding margin of a face, about
//! `1e-6` of the coordinates, counts as outside: rays grazing a face at that distance are a
//! vanishing share.

use glam::{DVec3, Vec3, Vec3A};

/// Most points a shaft is the hull of: two quadrilaterals, or a point and a polygon of up
/// to eight corners.
pub const MAX_POINTS: usize = 9;

/// Most face planes kept; a hull of nine points has at most fourteen triangular faces, and
/// dropping one only makes the shaft larger.
pub(super) const MAX_PLANES: usize = 16;

/// Margin, relative to the largest coordinate, within which a triangle touching a face
/// counts as outside (a few `f32` roundings of a dot product).
const TOUCHING: f64 = 1e-6;

/// Margin, relative to the hull's size, within which a point counts as on a face plane
/// while the faces are found.
const FLAT: f64 = 1e-9;

/// The convex hull of a few points, as face planes and a box.
#[derive(Clone, Debug)]
pub struct Shaft {
    /// Outward unit normal `n` and offset `d` of each face, `n . p <= d` inside, `d` moved
    /// in by the touching margin.
    planes: [(Vec3A, f32); MAX_PLANES],
    planes_len: usize,
    points: [Vec3A; MAX_POINTS],
    points_len: usize,
    /// Lower and upper corners of the points' box.
    pub(super) lo: Vec3,
    pub(super) hi: Vec3,
    /// The touching margin, metres.
    margin: f32,
    /// Whether the points span a volume; a flat hull is never reported clear.
    solid: bool,
}

/// Face planes found so far while a hull is built.
struct Faces {
    planes: [(DVec3, f64); MAX_PLANES],
    count: usize,
}

impl Default for Faces {
    fn default() -> Self {
        Faces {
            planes: [(DVec3::ZERO, 0.0); MAX_PLANES],
            count: 0,
        }
    }
}

impl Faces {
    /// Keeps the plane of (unnormalised) `normal` through `at` if every point lies on one
    /// side of it, within [`FLAT`] of the points' `size`, oriented outward and moved out by
    /// that margin; false if every point lies on it (the points are flat).
    fn try_plane(&mut self, normal: DVec3, at: DVec3, points: &[DVec3], size: f64) -> bool {
        let flat = FLAT * size;
        let length = normal.length();
        if length <= flat * size {
            return true;
        }
        // Heights along the unnormalised normal, `length` times the true ones.
        let tolerance = flat * length;
        let (mut below, mut above) = (false, false);
        for p in points {
            let h = normal.dot(*p - at);
            below |= h < -tolerance;
            above |= h > tolerance;
            if below && above {
                return true;
            }
        }
        let outward = match (below, above) {
            (true, false) => normal / length,
            (false, true) => -normal / length,
            _ => return false,
        };
        let d = outward.dot(at) + flat;
        let known = (self.planes[..self.count].iter())
            .any(|&(m, e)| m.dot(outward) > 1.0 - 1e-12 && (e - d).abs() <= flat);
        if !known && self.count < MAX_PLANES {
            self.planes[self.count] = (outward, d);
            self.count += 1;
        }
        true
    }
}

/// Twice a planar polygon's area along its front normal (corners counter-clockwise seen
/// from the front).
fn area_normal(corners: &[DVec3]) -> DVec3 {
    let n = corners.len();
    (0..n).map(|k| corners[k].cross(corners[(k + 1) % n])).sum()
}

impl Shaft {
    /// The convex hull of two convex polygons `a` and `b` (corners in order): its faces
    /// are the polygons' own planes where the other lies on one side, and planes through
    /// an edge of one and a corner of the other with both on one side.
    pub fn between(a: &[DVec3], b: &[DVec3]) -> Shaft {
        let many = a.len() + b.len() > MAX_POINTS;
        let mut shaft = Shaft::empty(a.iter().chain(b).copied());
        if many || a.len() < 3 || b.len() < 3 {
            return shaft;
        }
        let mut points = [DVec3::ZERO; MAX_POINTS];
        for (slot, p) in points.iter_mut().zip(a.iter().chain(b)) {
            *slot = *p;
        }
        let points = &points[..a.len() + b.len()];
        let size = (shaft.hi - shaft.lo).max_element() as f64;
        let mut faces = Faces::default();
        for polygon in [a, b] {
            if !faces.try_plane(area_normal(polygon), polygon[0], points, size) {
                return shaft;
            }
        }
        for (p, q) in [(a, b), (b, a)] {
            for k in 0..p.len() {
                let (start, end) = (p[k], p[(k + 1) % p.len()]);
                for v in q {
                    faces.try_plane((end - start).cross(*v - start), start, points, size);
                }
            }
        }
        shaft.set_faces(&faces.planes[..faces.count]);
        shaft
    }

    /// The pyramid from `apex` to the convex polygon `corners` (in order, at most
    /// `MAX_POINTS - 1` of them): its base's plane and one side through the apex and each
    /// edge.
    pub fn pyramid(apex: DVec3, corners: &[DVec3]) -> Shaft {
        let n = corners.len();
        let mut shaft = Shaft::empty(std::iter::once(apex).chain(corners.iter().copied()));
        if n < 3 || n + 1 > MAX_POINTS {
            return shaft;
        }
        let centre = corners.iter().sum::<DVec3>() / n as f64;
        let base = area_normal(corners);
        let height = base.normalize_or_zero().dot(apex - centre);
        let size = (shaft.hi - shaft.lo).max_element() as f64;
        if height.abs() <= FLAT * size {
            return shaft;
        }
        let mut faces = [(DVec3::ZERO, 0.0); MAX_POINTS];
        let base = if height > 0.0 { -base } else { base }.normalize();
        faces[0] = (base, base.dot(centre));
        for k in 0..n {
            let (a, b) = (corners[k] - apex, corners[(k + 1) % n] - apex);
            let side = a.cross(b).normalize_or_zero();
            let side = if side.dot(centre - apex) > 0.0 {
                -side
            } else {
                side
            };
            faces[k + 1] = (side, side.dot(apex));
        }
        shaft.set_faces(&faces[..n + 1]);
        shaft
    }

    /// A shaft over (the first [`MAX_POINTS`] of) `points` with their box and no faces
    /// yet: never clear until [`Shaft::set_faces`].
    fn empty(points: impl Iterator<Item = DVec3>) -> Shaft {
        let mut shaft = Shaft {
            planes: [(Vec3A::ZERO, 0.0); MAX_PLANES],
            planes_len: 0,
            points: [Vec3A::ZERO; MAX_POINTS],
            points_len: 0,
            lo: Vec3::ZERO,
            hi: Vec3::ZERO,
            margin: 0.0,
            solid: false,
        };
        let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        for p in points.take(MAX_POINTS) {
            lo = lo.min(p);
            hi = hi.max(p);
            shaft.points[shaft.points_len] = p.as_vec3().into();
            shaft.points_len += 1;
        }
        (shaft.lo, shaft.hi) = (lo.as_vec3(), hi.as_vec3());
        let largest = lo
            .abs()
            .max(hi.abs())
            .max_element()
            .max((hi - lo).max_element());
        shaft.margin = (TOUCHING * largest) as f32;
        shaft
    }

    /// Keeps the outward face planes `(n, d)`, `n . p <= d` inside, each moved in by the
    /// touching margin; a shaft of fewer than four faces is never clear.
    fn set_faces(&mut self, faces: &[(DVec3, f64)]) {
        let margin = self.margin as f64;
        for (slot, &(normal, d)) in faces.iter().take(MAX_PLANES).enumerate() {
            self.planes[slot] = (normal.as_vec3().into(), (d - margin) as f32);
        }
        self.planes_len = faces.len().min(MAX_PLANES);
        self.solid = faces.len() >= 4;
    }

    /// Whether the points span a volume: a flat shaft is never clear.
    pub(super) fn is_solid(&self) -> bool {
        self.solid
    }

    /// The face planes, outward normal `n` and offset `d`, `n . p < d` inside.
    pub(super) fn planes(&self) -> &[(Vec3A, f32)] {
        &self.planes[..self.planes_len]
    }

    /// Whether the triangle may meet the hull's interior (see the module documentation).
    #[inline]
    pub(super) fn may_meet_triangle(&self, triangle: &[Vec3; 3]) -> bool {
        let [a, b, c] = triangle.map(Vec3A::from);
        let outside = self.planes[..self.planes_len]
            .iter()
            .any(|&(n, d)| n.dot(a) >= d && n.dot(b) >= d && n.dot(c) >= d);
        if outside {
            return false;
        }
        let normal = (b - a).cross(c - a);
        let length = normal.length();
        if length <= 0.0 {
            // Zero-area triangles never occlude.
            return false;
        }
        let normal = normal / length;
        let (mut below, mut above) = (false, false);
        for p in &self.points[..self.points_len] {
            let h = normal.dot(*p - a);
            below |= h < -self.margin;
            above |= h > self.margin;
        }
        below && above
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::form_factor::sample::Rng;
    use crate::visibility::{Backend, Visibility};

    /// The reference: the convex hull of `points`, its faces searched among the planes
    /// through any three of them with every point on one side.
    fn hull(points: &[DVec3]) -> Shaft {
        assert!(points.len() <= MAX_POINTS);
        let mut shaft = Shaft::empty(points.iter().copied());
        let size = (shaft.hi - shaft.lo).max_element() as f64;
        let n = points.len();
        let mut faces = Faces::default();
        for i in 0..n {
            for j in i + 1..n {
                for k in j + 1..n {
                    let (a, b, c) = (points[i], points[j], points[k]);
                    if !faces.try_plane((b - a).cross(c - a), a, points, size) {
                        return shaft;
                    }
                }
            }
        }
        shaft.set_faces(&faces.planes[..faces.count]);
        shaft
    }

    fn tree(triangles: &[[Vec3; 3]]) -> Visibility {
        Visibility::new(triangles, Backend::Bvh).unwrap()
    }

    fn square(z: f64, size: f64) -> Vec<DVec3> {
        [(0.0, 0.0), (size, 0.0), (size, size), (0.0, size)]
            .map(|(x, y)| DVec3::new(x, y, z))
            .to_vec()
    }

    #[test]
    fn hull_of_a_box_has_its_six_faces() {
        let mut points = square(0.0, 1.0);
        points.extend(square(1.0, 1.0));
        let shaft = hull(&points);
        assert!(shaft.solid);
        assert_eq!(shaft.planes_len, 6);
    }

    #[test]
    fn flat_hull_is_never_clear() {
        let shaft = hull(&square(0.0, 1.0));
        assert!(!shaft.solid);
        assert!(!tree(&[]).clear(&shaft));
    }

    /// Two facing squares: a blocker between them, one beside them, and the surfaces they
    /// lie on (which the shaft only touches).
    #[test]
    fn blockers_between_facing_squares() {
        let mut points = square(0.0, 1.0);
        points.extend(square(1.0, 1.0));
        let shaft = hull(&points);
        let floor = [
            Vec3::new(-5.0, -5.0, 0.0),
            Vec3::new(5.0, -5.0, 0.0),
            Vec3::new(0.0, 5.0, 0.0),
        ];
        let ceiling = floor.map(|v| v + Vec3::Z);
        let between = [
            Vec3::new(0.4, 0.4, 0.5),
            Vec3::new(0.6, 0.4, 0.5),
            Vec3::new(0.5, 0.6, 0.5),
        ];
        let beside = between.map(|v| v + Vec3::new(2.0, 0.0, 0.0));
        assert!(tree(&[floor, ceiling, beside]).clear(&shaft));
        assert!(!tree(&[floor, ceiling, beside, between]).clear(&shaft));
        // A wall through the hull's edge line, leaning away: it touches, no more.
        let wall = [
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 3.0, 0.0),
            Vec3::new(1.0, 1.0, 3.0),
        ];
        assert!(tree(&[wall]).clear(&shaft));
        let inside = wall.map(|v| v - Vec3::new(0.01, 0.0, 0.0));
        assert!(!tree(&[inside]).clear(&shaft));
    }

    /// A pyramid has the faces its hull has, found without the search.
    #[test]
    fn pyramid_is_the_hull_of_its_points() {
        let mut rng = Rng::for_pair(3, 0, 0);
        for _ in 0..100 {
            let mut point = || DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64());
            let (apex, corner) = (point() * 2.0, point());
            let (u, v) = (DVec3::new(0.5, 0.1, 0.0), DVec3::new(0.0, 0.3, 0.4));
            let polygon = [corner, corner + u, corner + u + v, corner + v];
            let pyramid = Shaft::pyramid(apex, &polygon);
            let mut points = vec![apex];
            points.extend(polygon);
            let hull = hull(&points);
            assert!(pyramid.solid && hull.solid);
            assert_eq!(pyramid.planes_len, hull.planes_len);
            for &(n, d) in pyramid.planes() {
                let same = hull
                    .planes()
                    .iter()
                    .any(|&(m, e)| n.dot(m) > 1.0 - 1e-5 && (d - e).abs() < 1e-5);
                assert!(same, "face {n} {d} of the pyramid is not the hull's");
            }
        }
    }

    /// Two polygons' hull has the faces the search over their corners finds.
    #[test]
    fn hull_between_two_polygons_is_their_corners_hull() {
        let mut rng = Rng::for_pair(5, 0, 0);
        for trial in 0..200 {
            let mut point = || DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64());
            let (c, d, u, v, w) = (point(), point() * 2.0, point(), point(), point());
            let a = [c, c + u * 0.5, c + u * 0.5 + v * 0.3, c + v * 0.3];
            // Triangles too, and a pair sharing an edge (a wall on a floor).
            let b: Vec<DVec3> = match trial % 3 {
                0 => vec![d, d + w * 0.4, d + v * 0.4],
                1 => vec![a[1], a[0], a[0] + w, a[1] + w],
                _ => vec![d, d + u * 0.2, d + u * 0.2 + w * 0.3, d + w * 0.3],
            };
            let between = Shaft::between(&a, &b);
            let mut points = a.to_vec();
            points.extend(&b);
            let hull = hull(&points);
            assert_eq!(between.solid, hull.solid);
            assert_eq!(between.planes_len, hull.planes_len, "trial {trial}");
            for &(n, e) in between.planes() {
                let same = (hull.planes().iter())
                    .any(|&(m, f)| n.dot(m) > 1.0 - 1e-5 && (e - f).abs() < 1e-5);
                assert!(same, "trial {trial}: face {n} {e} is not the hull's");
            }
        }
    }

    /// Against rays: wherever the shaft is clear, every segment between its ends arrives.
    #[test]
    fn clear_shafts_let_every_ray_through() {
        let mut rng = Rng::for_pair(7, 0, 0);
        let mut triangles = Vec::new();
        for _ in 0..300 {
            let c = Vec3::new(
                rng.next_f64() as f32 * 4.0,
                rng.next_f64() as f32 * 4.0,
                rng.next_f64() as f32 * 4.0,
            );
            let v = |rng: &mut Rng| {
                c + Vec3::new(
                    rng.next_f64() as f32 - 0.5,
                    rng.next_f64() as f32 - 0.5,
                    rng.next_f64() as f32 - 0.5,
                ) * 0.3
            };
            triangles.push([v(&mut rng), v(&mut rng), v(&mut rng)]);
        }
        let caster = tree(&triangles);
        let (mut clear, mut blocked) = (0, 0);
        for _ in 0..400 {
            let x = DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64()) * 4.0;
            let corner = DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64()) * 4.0;
            let (u, v) = (DVec3::X * 0.5, DVec3::Y * 0.5);
            let polygon = [corner, corner + u, corner + u + v, corner + v];
            let mut points = vec![x];
            points.extend(polygon);
            if !caster.clear(&hull(&points)) {
                continue;
            }
            clear += 1;
            for _ in 0..50 {
                let (a, b) = (rng.next_f64(), rng.next_f64());
                let y = corner + u * a + v * b;
                if caster.occluded(x.as_vec3(), y.as_vec3()) {
                    blocked += 1;
                }
            }
        }
        assert!(clear > 40, "{clear} shafts clear");
        assert_eq!(blocked, 0);
    }
}
