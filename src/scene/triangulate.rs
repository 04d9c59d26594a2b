//! Planar polygon geometry in the polygon's own plane: convexity, self-intersection and
//! triangulation by ear clipping.
//!
//! A polygon is projected onto the plane perpendicular to a normal `n` with a right-handed
//! basis `(u, v, n)`, so a polygon that runs counter-clockwise around `n` (the front side's
//! winding) runs counter-clockwise in the plane. There:
//!
//! - a polygon is **convex** when every corner turns left (or goes straight) and the edges
//!   turn once around in all (a pentagram turns left everywhere but twice around);
//! - it is **simple** when no two edges meet other than consecutive edges at their shared
//!   vertex (found with a sweep over edges sorted by their smallest `x`);
//! - a simple polygon is cut into triangles by **ear clipping**: an ear is a corner turning
//!   left whose triangle holds no other vertex, and every simple polygon with more than three
//!   vertices has two (Meisters 1975, "Polygons have ears"). Clipping one leaves a simple
//!   polygon with one vertex fewer.
//!
//! The triangles reuse the polygon's vertices and keep its winding, so each faces the way
//! the polygon does. Every test takes a length tolerance `tol`: a point within `tol` of a
//! line or segment counts as on it.

use glam::{DVec2, DVec3};

/// Polygons with at most this many vertices take the best-shaped ear at each step (O(n^2)
/// ear tests in all); larger ones the next ear found (about O(n) per ear).
const BEST_EAR_LIMIT: usize = 64;

/// Coordinates of `vertices` in the plane through the first vertex perpendicular to `normal`
/// (any length), in a basis `(u, v)` with `u x v` along `normal`.
pub(super) fn project(vertices: &[DVec3], normal: DVec3) -> Vec<DVec2> {
    let n = normal.normalize();
    let u = n.any_orthonormal_vector();
    let v = n.cross(u);
    let origin = vertices[0];
    vertices
        .iter()
        .map(|&p| {
            let d = p - origin;
            DVec2::new(d.dot(u), d.dot(v))
        })
        .collect()
}

/// Twice the signed area of triangle `(a, b, c)`: positive when it runs counter-clockwise.
fn cross(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    (b - a).perp_dot(c - a)
}

/// Signed distance of `c` from the line through `a` and `b` (positive on its left).
fn side(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    cross(a, b, c) / (b - a).length().max(f64::MIN_POSITIVE)
}

/// Whether a counter-clockwise polygon is convex: no corner turns right by more than `tol`
/// and the edges turn once around.
pub(crate) fn is_convex(p: &[DVec2], tol: f64) -> bool {
    let n = p.len();
    for i in 0..n {
        let (a, b, c) = (p[(i + n - 1) % n], p[i], p[(i + 1) % n]);
        if side(a, c, b) > tol {
            // `b` lies right of the chord `a -> c`: a right turn.
            return false;
        }
    }
    // With every corner turning left, the total turn is 2 pi times the number of loops;
    // at most four corners cannot loop twice.
    if n <= 4 {
        return true;
    }
    let mut turn = 0.0;
    for i in 0..n {
        let e0 = p[i] - p[(i + n - 1) % n];
        let e1 = p[(i + 1) % n] - p[i];
        turn += e0.perp_dot(e1).atan2(e0.dot(e1));
    }
    (turn - std::f64::consts::TAU).abs() < std::f64::consts::PI
}

/// Distance from `c` to the segment `a b`.
fn segment_distance(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    let ab = b - a;
    let t = ((c - a).dot(ab) / ab.length_squared().max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
    (a + t * ab - c).length()
}

/// Whether segments `a b` and `c d` cross or come within `tol` of each other.
fn segments_meet(a: DVec2, b: DVec2, c: DVec2, d: DVec2, tol: f64) -> bool {
    let (d1, d2) = (side(c, d, a), side(c, d, b));
    let (d3, d4) = (side(a, b, c), side(a, b, d));
    let opposite = |x: f64, y: f64| (x > tol && y < -tol) || (x < -tol && y > tol);
    if opposite(d1, d2) && opposite(d3, d4) {
        return true;
    }
    segment_distance(c, d, a) <= tol
        || segment_distance(c, d, b) <= tol
        || segment_distance(a, b, c) <= tol
        || segment_distance(a, b, d) <= tol
}

/// The first pair of edges that meet where they should not, if any: edge `i` runs from
/// vertex `i` to vertex `i + 1`. Consecutive edges may only share their common vertex; they
/// meet elsewhere when the boundary folds back onto itself.
pub(super) fn self_intersection(p: &[DVec2], tol: f64) -> Option<(usize, usize)> {
    let n = p.len();
    let end = |i: usize| p[(i + 1) % n];
    // Consecutive edges fold back when the corner between them turns by nearly 180 degrees.
    for i in 0..n {
        let (a, b, c) = (p[i], end(i), end((i + 1) % n));
        if side(a, b, c).abs() <= tol && (b - a).dot(c - b) < 0.0 {
            return Some((i, (i + 1) % n));
        }
    }
    // Sweep the other pairs in order of their smallest x: only edges whose x ranges
    // overlap can meet.
    let mut order: Vec<usize> = (0..n).collect();
    let lo = |i: usize| p[i].x.min(end(i).x);
    let hi = |i: usize| p[i].x.max(end(i).x);
    order.sort_by(|&i, &j| lo(i).total_cmp(&lo(j)));
    for (k, &i) in order.iter().enumerate() {
        for &j in &order[k + 1..] {
            if lo(j) > hi(i) + tol {
                break;
            }
            let adjacent = (i + 1) % n == j || (j + 1) % n == i;
            if !adjacent && segments_meet(p[i], end(i), p[j], end(j), tol) {
                return Some((i.min(j), i.max(j)));
            }
        }
    }
    None
}

/// Triangulates a simple counter-clockwise polygon by ear clipping: triangles of vertex
/// indices, counter-clockwise. Corners that go straight are dropped with no area lost.
/// `None` where no ear can be found (only for polygons that are not simple).
pub(super) fn ear_clip(p: &[DVec2], tol: f64) -> Option<Vec<[usize; 3]>> {
    let n = p.len();
    // Remaining vertices in boundary order.
    let mut ring: Vec<usize> = (0..n).collect();
    // Only corners that turn right or go straight in the input can lie inside an ear;
    // clipping ears only ever makes corners turn further left.
    let turns_left =
        |ring: &[usize], k: usize| corner(p, ring, k).map(|(a, b, c)| side(a, c, b) < -tol);
    let mut reflex: Vec<usize> = (0..n)
        .filter(|&k| turns_left(&ring, k) == Some(false))
        .collect();
    let mut alive = vec![true; n];
    let mut triangles = Vec::with_capacity(n.saturating_sub(2));
    let mut start = 0;
    while ring.len() > 3 {
        let m = ring.len();
        let is_ear = |k: usize| -> Option<f64> {
            let (a, b, c) = corner(p, &ring, k)?;
            if side(a, c, b) >= -tol {
                return None;
            }
            let own = [ring[(k + m - 1) % m], ring[k], ring[(k + 1) % m]];
            let blocked = reflex.iter().any(|&r| {
                alive[r]
                    && !own.contains(&r)
                    && side(a, b, p[r]) >= -tol
                    && side(b, c, p[r]) >= -tol
                    && side(c, a, p[r]) >= -tol
            });
            (!blocked).then(|| shape_quality(a, b, c))
        };
        let chosen = if m <= BEST_EAR_LIMIT {
            (0..m)
                .filter_map(|k| is_ear(k).map(|q| (k, q)))
                .max_by(|x, y| x.1.total_cmp(&y.1))
                .map(|(k, _)| k)
        } else {
            (0..m)
                .map(|i| (start + i) % m)
                .find(|&k| is_ear(k).is_some())
        };
        let k = match chosen {
            Some(k) => {
                triangles.push([ring[(k + m - 1) % m], ring[k], ring[(k + 1) % m]]);
                k
            }
            // Rounding can leave only corners that go straight: dropping one loses no area.
            None => (0..m).find(|&k| {
                corner(p, &ring, k).is_some_and(|(a, b, c)| {
                    side(a, c, b).abs() <= tol && (b - a).dot(c - b) >= 0.0
                })
            })?,
        };
        alive[ring[k]] = false;
        ring.remove(k);
        reflex.retain(|&r| alive[r]);
        start = k % ring.len();
    }
    let (a, b, c) = (p[ring[0]], p[ring[1]], p[ring[2]]);
    if side(a, c, b) < -tol {
        triangles.push([ring[0], ring[1], ring[2]]);
    }
    Some(triangles)
}

/// The corner at position `k` of `ring`: previous, own and next vertex.
fn corner(p: &[DVec2], ring: &[usize], k: usize) -> Option<(DVec2, DVec2, DVec2)> {
    let m = ring.len();
    (m >= 3).then(|| (p[ring[(k + m - 1) % m]], p[ring[k]], p[ring[(k + 1) % m]]))
}

/// Area over the sum of squared edges, scaled to 1 for an equilateral triangle.
fn shape_quality(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    let edges = (b - a).length_squared() + (c - b).length_squared() + (a - c).length_squared();
    2.0 * 3f64.sqrt() * cross(a, b, c) / edges.max(f64::MIN_POSITIVE)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn poly(v: &[(f64, f64)]) -> Vec<DVec2> {
        v.iter().map(|&(x, y)| DVec2::new(x, y)).collect()
    }

    fn area(p: &[DVec2]) -> f64 {
        (0..p.len())
            .map(|i| p[i].perp_dot(p[(i + 1) % p.len()]))
            .sum::<f64>()
            / 2.0
    }

    /// Even-odd point-in-polygon test.
    fn inside(p: &[DVec2], q: DVec2) -> bool {
        let mut c = false;
        for i in 0..p.len() {
            let (a, b) = (p[i], p[(i + 1) % p.len()]);
            if (a.y > q.y) != (b.y > q.y) && q.x < a.x + (q.y - a.y) / (b.y - a.y) * (b.x - a.x) {
                c = !c;
            }
        }
        c
    }

    #[test]
    fn convexity_and_simplicity() {
        let square = poly(&[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]);
        assert!(is_convex(&square, 1e-9));
        assert_eq!(self_intersection(&square, 1e-9), None);
        // A straight corner on an edge keeps a polygon convex.
        let straight = poly(&[(0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]);
        assert!(is_convex(&straight, 1e-9));
        // The pentagram turns left at every corner but winds twice.
        let star: Vec<DVec2> = (0..5)
            .map(|k| {
                let a = std::f64::consts::TAU * (2 * k) as f64 / 5.0;
                DVec2::new(a.cos(), a.sin())
            })
            .collect();
        assert!(!is_convex(&star, 1e-9));
        assert!(self_intersection(&star, 1e-9).is_some());
        let dart = poly(&[(0.0, 0.0), (2.0, 1.0), (0.0, 2.0), (0.5, 1.0)]);
        assert!(!is_convex(&dart, 1e-9));
        assert_eq!(self_intersection(&dart, 1e-9), None);
        // Edges 2 (2,2)-(1,-1) and 3 (1,-1)-(0,2) both cross edge 0 (0,0)-(2,0).
        let crossed = poly(&[(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (1.0, -1.0), (0.0, 2.0)]);
        let pair = self_intersection(&crossed, 1e-9);
        assert!(pair == Some((0, 2)) || pair == Some((0, 3)), "{pair:?}");
        // A boundary that touches itself at a vertex is not simple either.
        let touching = poly(&[
            (0.0, 0.0),
            (2.0, 0.0),
            (1.0, 1.0),
            (2.0, 2.0),
            (0.0, 2.0),
            (1.0, 1.0),
        ]);
        assert!(self_intersection(&touching, 1e-9).is_some());
    }

    /// A comb: the rectangle [0, 2t] x [0, 3] with `teeth` slots cut down to y = 1 from
    /// the top, counter-clockwise; `2 teeth` of its corners are reflex.
    fn comb(teeth: usize) -> Vec<DVec2> {
        let w = 2.0 * teeth as f64;
        let mut v = vec![(0.0, 0.0), (w, 0.0), (w, 3.0)];
        for t in (0..teeth).rev() {
            let x = 2.0 * t as f64;
            v.extend([
                (x + 1.5, 3.0),
                (x + 1.5, 1.0),
                (x + 0.5, 1.0),
                (x + 0.5, 3.0),
            ]);
        }
        v.push((0.0, 3.0));
        poly(&v)
    }

    #[test]
    fn ear_clipping_covers_a_comb_exactly() {
        // 5 teeth take the best-ear path, 20 (84 vertices) the next-ear path.
        for teeth in [5, 20] {
            let p = comb(teeth);
            let exact = 6.0 * teeth as f64 - 2.0 * teeth as f64;
            assert!((area(&p) - exact).abs() < 1e-12);
            assert!(!is_convex(&p, 1e-9));
            assert_eq!(self_intersection(&p, 1e-9), None);
            let tris = ear_clip(&p, 1e-9).unwrap();
            assert_eq!(tris.len(), p.len() - 2);
            let total: f64 = tris
                .iter()
                .map(|t| cross(p[t[0]], p[t[1]], p[t[2]]) / 2.0)
                .sum();
            assert!((total - exact).abs() < 1e-9, "{teeth}: {total} vs {exact}");
            for t in &tris {
                let (a, b, c) = (p[t[0]], p[t[1]], p[t[2]]);
                assert!(cross(a, b, c) > 0.0, "{t:?} clockwise");
                assert!(inside(&p, (a + b + c) / 3.0), "{t:?} outside");
            }
        }
    }

    #[test]
    fn straight_corners_cost_no_triangles() {
        // An L with an extra vertex in the middle of its long bottom edge.
        let p = poly(&[
            (0.0, 0.0),
            (1.0, 0.0),
            (2.0, 0.0),
            (2.0, 1.0),
            (1.0, 1.0),
            (1.0, 2.0),
            (0.0, 2.0),
        ]);
        let tris = ear_clip(&p, 1e-9).unwrap();
        let total: f64 = tris
            .iter()
            .map(|t| cross(p[t[0]], p[t[1]], p[t[2]]) / 2.0)
            .sum();
        assert!((total - 3.0).abs() < 1e-12, "{total}");
        assert!(
            tris.iter().all(|t| cross(p[t[0]], p[t[1]], p[t[2]]) > 1e-9),
            "{tris:?}"
        );
    }
}
