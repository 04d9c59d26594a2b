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
//! side (a surface the shaft only touches, such as the floor a wall patch stands on). Boxes
//! of a binary SAH tree are culled the same way, by the face planes, before their triangles
//! are read. The test is conservative (a triangle it keeps may still miss `H`; then rays are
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

impl Shaft {
    /// The convex hull of `points`. Its faces are the planes through three of the points
    /// with every point on one side. More than [`MAX_POINTS`] points make a shaft that is
    /// never clear.
    pub fn hull(points: &[DVec3]) -> Shaft {
        let many = points.len() > MAX_POINTS;
        let points = &points[..points.len().min(MAX_POINTS)];
        let mut shaft = Shaft::empty(points.iter().copied());
        let size = (shaft.hi - shaft.lo).max_element() as f64;
        let flat = FLAT * size;
        let n = points.len();
        let mut faces = [(DVec3::ZERO, 0.0); MAX_PLANES];
        let mut count = 0;
        for i in 0..n {
            for j in i + 1..n {
                for k in j + 1..n {
                    let (a, b, c) = (points[i], points[j], points[k]);
                    let normal = (b - a).cross(c - a);
                    let length = normal.length();
                    if length <= flat * size {
                        continue;
                    }
                    // Heights along the unnormalised normal, `length` times the true ones.
                    let (mut below, mut above) = (false, false);
                    let tolerance = flat * length;
                    for p in points {
                        let h = normal.dot(*p - a);
                        below |= h < -tolerance;
                        above |= h > tolerance;
                        if below && above {
                            break;
                        }
                    }
                    let normal = normal / length;
                    let outward = match (below, above) {
                        (true, true) => continue,
                        (true, false) => normal,
                        (false, true) => -normal,
                        // Every point on this plane: the hull is flat.
                        (false, false) => return shaft,
                    };
                    // Moved out by the flatness margin, so that every point is inside.
                    let d = outward.dot(a) + flat;
                    let known = faces[..count]
                        .iter()
                        .any(|&(m, e)| m.dot(outward) > 1.0 - 1e-12 && (e - d).abs() <= flat);
                    if !known && count < MAX_PLANES {
                        faces[count] = (outward, d);
                        count += 1;
                    }
                }
            }
        }
        shaft.set_faces(&faces[..count], many);
        shaft
    }

    /// The pyramid from `apex` to the convex polygon `corners` (in order, at most
    /// `MAX_POINTS - 1` of them): its base's plane and one side through the apex and each
    /// edge. The same as [`Shaft::hull`] of the points, without searching for the faces.
    pub fn pyramid(apex: DVec3, corners: &[DVec3]) -> Shaft {
        let n = corners.len();
        let mut shaft = Shaft::empty(std::iter::once(apex).chain(corners.iter().copied()));
        if n < 3 || n + 1 > MAX_POINTS {
            return shaft;
        }
        let centre = corners.iter().sum::<DVec3>() / n as f64;
        let mut base = DVec3::ZERO;
        for k in 0..n {
            base += corners[k].cross(corners[(k + 1) % n]);
        }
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
        shaft.set_faces(&faces[..n + 1], false);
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
    /// touching margin; a shaft of fewer than four faces, or of too `many` points, is never
    /// clear.
    fn set_faces(&mut self, faces: &[(DVec3, f64)], many: bool) {
        let margin = self.margin as f64;
        for (slot, &(normal, d)) in faces.iter().take(MAX_PLANES).enumerate() {
            self.planes[slot] = (normal.as_vec3().into(), (d - margin) as f32);
        }
        self.planes_len = faces.len().min(MAX_PLANES);
        self.solid = faces.len() >= 4 && !many;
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
        let shaft = Shaft::hull(&points);
        assert!(shaft.solid);
        assert_eq!(shaft.planes_len, 6);
    }

    #[test]
    fn flat_hull_is_never_clear() {
        let shaft = Shaft::hull(&square(0.0, 1.0));
        assert!(!shaft.solid);
        assert!(!tree(&[]).clear(&shaft));
    }

    /// Two facing squares: a blocker between them, one beside them, and the surfaces they
    /// lie on (which the shaft only touches).
    #[test]
    fn blockers_between_facing_squares() {
        let mut points = square(0.0, 1.0);
        points.extend(square(1.0, 1.0));
        let shaft = Shaft::hull(&points);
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
            let hull = Shaft::hull(&points);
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
            if !caster.clear(&Shaft::hull(&points)) {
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
