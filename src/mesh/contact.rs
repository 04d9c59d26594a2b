//! Contact footprints: where a solid stands on a polygon (a box on the floor), radiosity has
//! a discontinuity along the contact line, and the part under the solid receives nothing.
//! Elements that straddle the line average the two sides, so the polygon is cut along the
//! footprint before it is meshed: the elements then end on the contact line, and the
//! covered part is not meshed at all.
//!
//! A footprint on polygon `P` (plane `n . x = d`) is a closed convex loop of *contact
//! edges*: edges of other polygons `Q` that lie in `P`'s plane (within
//! [`CONTACT_TOLERANCE`] times the scene's diagonal), with `Q` standing on `P`'s front side
//! (`n . x >= d` at every vertex of `Q`) and not parallel to it. The part of the plane a
//! contact edge covers is behind `Q`, opposite `Q`'s normal projected into the plane,
//!
//! ```text
//! o = (n_Q - (n_Q . n) n) / |...|,    covered: (x - a) . o < 0 near the edge a -> b,
//! ```
//!
//! and the edges chain into a loop around the covered region, each with its covered side on
//! the left. `P` minus a convex footprint `F` is a set of convex pieces, one per edge of `F`
//! that `P` crosses: `P ∩ {outside edge k} ∩ {inside edges 0..k}`. Open chains (walls along
//! a floor's border), loops that are not convex or whose edges face inward are left alone:
//! the buried-receiver rule of the form factors still covers them.

use crate::scene::triangulate::is_convex;
use crate::scene::{Polygon, Scene};
use glam::{DVec2, DVec3, Vec3};
use std::collections::HashMap;

/// Distance from a polygon's plane, as a fraction of the scene's diagonal, within which an
/// edge of another polygon lies on it.
pub const CONTACT_TOLERANCE: f64 = 1e-5;

/// Longest loop of contact edges followed (a footprint's sides may be split into many).
const MAX_LOOP_EDGES: usize = 256;

/// Polygons of `scene` ready for meshing: each input polygon (by index) as itself, or, where
/// solids stand on it, as the convex pieces of it that their footprints leave uncovered.
/// Also returns the number of footprints cut out.
pub fn pieces(scene: &Scene) -> (Vec<(u32, Polygon)>, usize) {
    let footprints = Footprints::find(scene, 0.0);
    let mut out = Vec::with_capacity(scene.polygons.len());
    let mut cut = 0;
    for (index, polygon) in scene.polygons.iter().enumerate() {
        let found = footprints.on(index as u32);
        let parts = found.and_then(|on| cut_polygon(scene, polygon, &on.frame, &on.loops));
        match parts {
            Some((parts, footprints)) => {
                cut += footprints;
                out.extend(parts.into_iter().map(|vertices| {
                    (
                        index as u32,
                        Polygon {
                            vertices,
                            ..polygon.clone()
                        },
                    )
                }));
            }
            None => out.push((index as u32, polygon.clone())),
        }
    }
    (out, cut)
}

/// A contact edge on a polygon: end points and the unit direction, in the polygon's plane,
/// away from the covered side.
type ContactEdge = (DVec3, DVec3, DVec3);

/// The footprints on each polygon large enough to receive one, kept to tell how much of any
/// part of it they cover.
pub struct Footprints {
    /// By polygon, in polygon order: few polygons hold footprints, and a search among them
    /// is quicker than hashing (every shadow ray from a partly covered receiver asks).
    by_polygon: Vec<(u32, OnPolygon)>,
}

/// The footprints on one polygon, in its plane, with a uniform grid over their bounding
/// boxes: a point or a part is tested against the few footprints near it, not against
/// all of them (a room's floor holds every leg of its furniture, a thousand at 1M
/// triangles).
struct OnPolygon {
    frame: Frame,
    loops: Vec<Vec<DVec2>>,
    boxes: Vec<[DVec2; 2]>,
    /// The grid's lower corner, cells per metre along each axis, and cells along each.
    lo: DVec2,
    scale: DVec2,
    side: usize,
    /// The loops whose boxes meet cell `k` are `items[start[k]..start[k + 1]]`.
    start: Vec<u32>,
    items: Vec<u32>,
}

impl OnPolygon {
    fn new(frame: Frame, loops: Vec<Vec<DVec2>>) -> OnPolygon {
        let boxes: Vec<[DVec2; 2]> = loops.iter().map(|l| bounds(l.iter().copied())).collect();
        let [lo, hi] = bounds(boxes.iter().flatten().copied());
        // About one footprint a cell.
        let side = (loops.len() as f64).sqrt().ceil() as usize;
        let scale = DVec2::splat(side as f64) / (hi - lo).max(DVec2::splat(1e-300));
        let mut grid = OnPolygon {
            frame,
            loops,
            boxes,
            lo,
            scale,
            side,
            start: vec![0; side * side + 1],
            items: Vec::new(),
        };
        let ranges: Vec<_> = (grid.boxes.iter())
            .map(|&[a, b]| grid.range(a, b))
            .collect();
        for (x, y) in ranges.iter().flat_map(|r| r.clone()) {
            grid.start[y * side + x + 1] += 1;
        }
        for k in 0..side * side {
            grid.start[k + 1] += grid.start[k];
        }
        grid.items = vec![0; grid.start[side * side] as usize];
        let mut fill = grid.start.clone();
        for (i, r) in ranges.into_iter().enumerate() {
            for (x, y) in r {
                let slot = &mut fill[y * side + x];
                grid.items[*slot as usize] = i as u32;
                *slot += 1;
            }
        }
        grid
    }

    /// The cells a box from `a` to `b` meets, clamped to the grid.
    fn range(&self, a: DVec2, b: DVec2) -> impl Iterator<Item = (usize, usize)> + Clone {
        let cell = |p: DVec2, k: usize| {
            let t = ((p[k] - self.lo[k]) * self.scale[k]).floor();
            t.clamp(0.0, (self.side - 1) as f64) as usize
        };
        let (x0, x1, y0, y1) = (cell(a, 0), cell(b, 0), cell(a, 1), cell(b, 1));
        (y0..=y1).flat_map(move |y| (x0..=x1).map(move |x| (x, y)))
    }

    /// The loops whose boxes meet cell `(x, y)`.
    fn at(&self, (x, y): (usize, usize)) -> &[u32] {
        let k = y * self.side + x;
        &self.items[self.start[k] as usize..self.start[k + 1] as usize]
    }

    /// The loops whose boxes meet the cell of point `p` (the nearest cell, outside the
    /// grid).
    fn cell(&self, p: DVec2) -> &[u32] {
        self.at(self.range(p, p).next().unwrap_or_default())
    }

    /// The loops whose boxes meet the box from `a` to `b`, each once.
    fn near(&self, a: DVec2, b: DVec2) -> Vec<u32> {
        let mut found: Vec<u32> = (self.range(a, b))
            .flat_map(|c| self.at(c))
            .copied()
            .filter(|&i| {
                let [l, h] = self.boxes[i as usize];
                l.x <= b.x && l.y <= b.y && a.x <= h.x && a.y <= h.y
            })
            .collect();
        found.sort_unstable();
        found.dedup();
        found
    }
}

impl Footprints {
    /// Finds the footprints on the polygons of at least `min_area` m^2 (smaller ones are
    /// left out of the search, which is what keeps it fast on scenes of many small
    /// triangles: a sphere's triangles are never receivers of anything that matters).
    pub fn find(scene: &Scene, min_area: f64) -> Footprints {
        let eps = CONTACT_TOLERANCE * scene.diagonal() as f64;
        let mut by_polygon: Vec<(u32, OnPolygon)> = contact_edges(scene, min_area)
            .into_iter()
            .filter_map(|(p, edges)| {
                let frame = Frame::of(&scene.polygons[p as usize]);
                let loops = loops(&frame, &edges, eps);
                (!loops.is_empty()).then(|| (p, OnPolygon::new(frame, loops)))
            })
            .collect();
        by_polygon.sort_unstable_by_key(|&(p, _)| p);
        Footprints { by_polygon }
    }

    /// The footprints on input polygon `polygon`, if any.
    fn on(&self, polygon: u32) -> Option<&OnPolygon> {
        let k = self.by_polygon.binary_search_by_key(&polygon, |&(p, _)| p);
        k.ok().map(|k| &self.by_polygon[k].1)
    }

    /// Number of footprints found.
    pub fn count(&self) -> usize {
        self.by_polygon.iter().map(|(_, f)| f.loops.len()).sum()
    }

    /// Whether a footprint on input polygon `polygon` covers the point `x` of its plane.
    pub fn covers(&self, polygon: u32, x: DVec3) -> bool {
        let Some(on) = self.on(polygon) else {
            return false;
        };
        let p = on.frame.to_plane(x);
        // One cell holds every loop that may cover the point.
        (on.cell(p).iter()).any(|&i| {
            let ([l, h], f) = (on.boxes[i as usize], &on.loops[i as usize]);
            l.cmple(p).all() && p.cmple(h).all() && inside_convex(f, p)
        })
    }

    /// The fraction of the convex polygon `corners`, lying on input polygon `polygon`, that
    /// footprints cover (footprints do not overlap).
    pub fn covered(&self, polygon: u32, corners: &[Vec3]) -> f64 {
        let Some(on) = self.on(polygon) else {
            return 0.0;
        };
        let mut outline: Vec<DVec2> = corners
            .iter()
            .map(|c| on.frame.to_plane(c.as_dvec3()))
            .collect();
        let mut whole = area(&outline);
        if whole < 0.0 {
            outline.reverse();
            whole = -whole;
        }
        if whole == 0.0 {
            return 0.0;
        }
        let [a, b] = bounds(outline.iter().copied());
        let covered: f64 = (on.near(a, b).into_iter())
            .map(|i| area(&intersection(&outline, &on.loops[i as usize])).max(0.0))
            .sum();
        (covered / whole).clamp(0.0, 1.0)
    }
}

/// Contact edges per receiving polygon of at least `min_area` m^2, found through a uniform
/// grid over the receivers' bounding boxes (each edge is tested against the receivers whose
/// boxes share a cell with its own).
fn contact_edges(scene: &Scene, min_area: f64) -> HashMap<u32, Vec<ContactEdge>> {
    let diagonal = scene.diagonal() as f64;
    let eps = CONTACT_TOLERANCE * diagonal;
    let (lo, _) = scene.bounds();
    let lo = lo.as_dvec3();
    let cell = diagonal / 32.0;
    let key = |p: DVec3| ((p - lo) / cell).floor().as_ivec3().to_array();
    let bounds = |points: &mut dyn Iterator<Item = DVec3>| {
        points.fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(a, b), p| {
            (a.min(p), b.max(p))
        })
    };
    let cells = |a: DVec3, b: DVec3| {
        let (ka, kb) = (key(a - eps), key(b + eps));
        (ka[0]..=kb[0]).flat_map(move |i| {
            (ka[1]..=kb[1]).flat_map(move |j| (ka[2]..=kb[2]).map(move |k| [i, j, k]))
        })
    };
    let normals: Vec<DVec3> = scene
        .polygons
        .iter()
        .map(|p| p.normal().as_dvec3())
        .collect();
    let mut grid: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
    for (i, p) in scene.polygons.iter().enumerate() {
        if (p.area() as f64) < min_area {
            continue;
        }
        let (a, b) = bounds(&mut p.vertices.iter().map(|v| v.as_dvec3()));
        for c in cells(a, b) {
            grid.entry(c).or_default().push(i as u32);
        }
    }
    let mut found: HashMap<u32, Vec<ContactEdge>> = HashMap::new();
    let mut candidates = Vec::new();
    for (q, polygon) in scene.polygons.iter().enumerate() {
        let v: Vec<DVec3> = polygon.vertices.iter().map(|v| v.as_dvec3()).collect();
        let nq = normals[q];
        for k in 0..v.len() {
            let (a, b) = (v[k], v[(k + 1) % v.len()]);
            candidates.clear();
            for c in cells(a.min(b), a.max(b)) {
                candidates.extend(grid.get(&c).into_iter().flatten().copied());
            }
            candidates.sort_unstable();
            candidates.dedup();
            for &p in &candidates {
                let (n, origin) = (normals[p as usize], scene.polygons[p as usize].vertices[0]);
                let height = |x: DVec3| n.dot(x - origin.as_dvec3());
                let in_plane = height(a).abs() <= eps && height(b).abs() <= eps;
                if p as usize == q || !in_plane || nq.dot(n).abs() > 0.99 {
                    continue;
                }
                // Q stands on P's front side, reaching above it.
                let (low, high) = v.iter().fold((f64::MAX, f64::MIN), |(l, h), &x| {
                    (l.min(height(x)), h.max(height(x)))
                });
                if low < -eps || high <= eps {
                    continue;
                }
                let out = (nq - n * nq.dot(n)).normalize();
                found.entry(p).or_default().push((a, b, out));
            }
        }
    }
    found
}

/// The convex pieces `polygon` keeps outside its footprint `loops` (in `frame`'s plane
/// coordinates), and how many of them overlap it; `None` where none does.
fn cut_polygon(
    scene: &Scene,
    polygon: &Polygon,
    frame: &Frame,
    loops: &[Vec<DVec2>],
) -> Option<(Vec<Vec<Vec3>>, usize)> {
    let eps = CONTACT_TOLERANCE * scene.diagonal() as f64;
    let outline: Vec<DVec2> = polygon
        .vertices
        .iter()
        .map(|v| frame.to_plane(v.as_dvec3()))
        .collect();
    let mut pieces = vec![outline];
    let mut footprints = 0;
    for footprint in loops {
        let mut next = Vec::with_capacity(pieces.len() + footprint.len());
        let mut overlapped = false;
        for piece in pieces {
            if area(&intersection(&piece, footprint)) <= eps * eps {
                next.push(piece);
                continue;
            }
            overlapped = true;
            next.extend(difference(&piece, footprint, eps));
        }
        footprints += overlapped as usize;
        pieces = next;
    }
    if footprints == 0 {
        return None;
    }
    let parts = pieces
        .iter()
        .map(|piece| simplify(piece, eps))
        .filter(|piece| piece.len() >= 3 && area(piece) > eps * eps)
        .map(|piece| piece.iter().map(|&p| frame.to_space(p).as_vec3()).collect())
        .collect();
    Some((parts, footprints))
}

/// An orthonormal frame in a polygon's plane, counter-clockwise seen from its front.
struct Frame {
    origin: DVec3,
    u: DVec3,
    v: DVec3,
}

impl Frame {
    fn of(polygon: &Polygon) -> Frame {
        let origin = polygon.vertices[0].as_dvec3();
        let n = polygon.normal().as_dvec3();
        let u = (polygon.vertices[1].as_dvec3() - origin).normalize();
        Frame {
            origin,
            u,
            v: n.cross(u),
        }
    }

    fn to_plane(&self, x: DVec3) -> DVec2 {
        let d = x - self.origin;
        DVec2::new(d.dot(self.u), d.dot(self.v))
    }

    fn to_space(&self, p: DVec2) -> DVec3 {
        self.origin + self.u * p.x + self.v * p.y
    }
}

/// The closed convex loops the contact edges make, each counter-clockwise around the region
/// it covers, in plane coordinates.
fn loops(frame: &Frame, edges: &[ContactEdge], eps: f64) -> Vec<Vec<DVec2>> {
    // Each edge runs with its covered side on the left: the outward direction on its right.
    let directed: Vec<(DVec2, DVec2)> = edges
        .iter()
        .map(|&(a, b, out)| {
            let (a, b) = (frame.to_plane(a), frame.to_plane(b));
            let o = DVec2::new(out.dot(frame.u), out.dot(frame.v));
            let d = b - a;
            let right = DVec2::new(d.y, -d.x);
            if right.dot(o) >= 0.0 {
                (a, b)
            } else {
                (b, a)
            }
        })
        .collect();
    let quantum = 4.0 * eps;
    let key = |p: DVec2| (p / quantum).round().as_i64vec2().to_array();
    let mut starting: HashMap<[i64; 2], Vec<usize>> = HashMap::new();
    for (i, &(a, _)) in directed.iter().enumerate() {
        starting.entry(key(a)).or_default().push(i);
    }
    let next_of = |p: DVec2| -> Option<usize> {
        // Rounding may put a point on either side of a quantum's border: look around it.
        let k = key(p);
        let mut found = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for &i in starting.get(&[k[0] + dx, k[1] + dy]).into_iter().flatten() {
                    if directed[i].0.distance(p) <= quantum {
                        if found.is_some_and(|f| f != i) {
                            return None;
                        }
                        found = Some(i);
                    }
                }
            }
        }
        found
    };
    let mut used = vec![false; directed.len()];
    let mut out = Vec::new();
    for start in 0..directed.len() {
        if used[start] {
            continue;
        }
        let mut ring = vec![start];
        let mut at = start;
        let closed = loop {
            let Some(next) = next_of(directed[at].1) else {
                break false;
            };
            if next == start {
                break true;
            }
            if used[next] || ring.contains(&next) || ring.len() >= MAX_LOOP_EDGES {
                break false;
            }
            ring.push(next);
            at = next;
        };
        for &i in &ring {
            used[i] = true;
        }
        if !closed {
            continue;
        }
        let points = simplify(
            &ring.iter().map(|&i| directed[i].0).collect::<Vec<_>>(),
            eps,
        );
        if points.len() >= 3 && area(&points) > eps * eps && is_convex(&points, eps) {
            out.push(points);
        }
    }
    out
}

/// The lower and upper corners of the box about `points`.
fn bounds(points: impl IntoIterator<Item = DVec2>) -> [DVec2; 2] {
    (points.into_iter()).fold([DVec2::MAX, DVec2::MIN], |[a, b], p| [a.min(p), b.max(p)])
}

/// Whether `p` lies in the convex counter-clockwise polygon `f`.
fn inside_convex(f: &[DVec2], p: DVec2) -> bool {
    (0..f.len()).all(|i| (f[(i + 1) % f.len()] - f[i]).perp_dot(p - f[i]) >= 0.0)
}

/// The signed area of a plane polygon (positive counter-clockwise).
fn area(p: &[DVec2]) -> f64 {
    let n = p.len();
    0.5 * (0..n).map(|i| p[i].perp_dot(p[(i + 1) % n])).sum::<f64>()
}

/// The part of a convex polygon on the left of the line through `a` and `b`
/// (Sutherland-Hodgman against one half-plane).
fn clip_left(poly: &[DVec2], a: DVec2, b: DVec2) -> Vec<DVec2> {
    let side = |p: DVec2| (b - a).perp_dot(p - a);
    let mut out = Vec::with_capacity(poly.len() + 1);
    for i in 0..poly.len() {
        let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
        let (sp, sq) = (side(p), side(q));
        if sp >= 0.0 {
            out.push(p);
        }
        if (sp >= 0.0) != (sq >= 0.0) {
            out.push(p + (q - p) * (sp / (sp - sq)));
        }
    }
    out
}

/// The intersection of two convex counter-clockwise polygons.
fn intersection(poly: &[DVec2], footprint: &[DVec2]) -> Vec<DVec2> {
    let n = footprint.len();
    let mut rest = poly.to_vec();
    for k in 0..n {
        if rest.len() < 3 {
            break;
        }
        rest = clip_left(&rest, footprint[k], footprint[(k + 1) % n]);
    }
    rest
}

/// A convex polygon minus a convex footprint, as convex pieces: for each edge of the
/// footprint in turn, the part outside it and inside the edges before it. Which edge comes
/// first decides the pieces' shapes (the first takes the whole half-plane beyond it, the
/// last a wedge between extended edges); every start is tried, and the one whose thinnest
/// piece is fattest kept, since thin pieces make thin elements.
fn difference(poly: &[DVec2], footprint: &[DVec2], eps: f64) -> Vec<Vec<DVec2>> {
    let fatness = |p: &Vec<DVec2>| {
        let perimeter: f64 = (0..p.len())
            .map(|i| p[i].distance(p[(i + 1) % p.len()]))
            .sum();
        area(p) / (perimeter * perimeter).max(f64::MIN_POSITIVE)
    };
    (0..footprint.len())
        .map(|start| difference_from(poly, footprint, start, eps))
        .max_by(|a, b| {
            let thinnest =
                |pieces: &Vec<Vec<DVec2>>| pieces.iter().map(fatness).fold(1.0, f64::min);
            thinnest(a).total_cmp(&thinnest(b))
        })
        .unwrap_or_default()
}

/// [`difference`] with the footprint's edges taken from `start` on.
fn difference_from(poly: &[DVec2], footprint: &[DVec2], start: usize, eps: f64) -> Vec<Vec<DVec2>> {
    let n = footprint.len();
    let mut pieces = Vec::new();
    let mut rest = poly.to_vec();
    for k in (start..start + n).map(|k| k % n) {
        let (a, b) = (footprint[k], footprint[(k + 1) % n]);
        let outside = clip_left(&rest, b, a);
        if outside.len() >= 3 && area(&outside) > eps * eps {
            pieces.push(outside);
        }
        rest = clip_left(&rest, a, b);
        if rest.len() < 3 {
            break;
        }
    }
    pieces
}

/// A plane polygon without points within `eps` of the one before or on the line through
/// their neighbours.
fn simplify(p: &[DVec2], eps: f64) -> Vec<DVec2> {
    let mut out: Vec<DVec2> = Vec::with_capacity(p.len());
    for &x in p {
        if out.last().is_none_or(|l| l.distance(x) > eps) {
            out.push(x);
        }
    }
    while out.len() > 1 && out[0].distance(out[out.len() - 1]) <= eps {
        out.pop();
    }
    let mut changed = true;
    while changed && out.len() > 3 {
        changed = false;
        for i in 0..out.len() {
            let n = out.len();
            let (a, b, c) = (out[(i + n - 1) % n], out[i], out[(i + 1) % n]);
            let offset = (c - a).perp_dot(b - a).abs() / (c - a).length().max(eps);
            if offset <= eps {
                out.remove(i);
                changed = true;
                break;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::cornell_box;

    #[test]
    fn the_cornell_floor_loses_exactly_the_blocks_footprints() {
        let scene = cornell_box();
        let (pieces, footprints) = pieces(&scene);
        assert_eq!(footprints, 2);
        let floor = scene
            .polygons
            .iter()
            .position(|p| scene.surfaces[p.surface as usize].name == "floor")
            .unwrap() as u32;
        // Every other polygon is kept whole (walls along the floor's border make open
        // chains; the blocks' tops overhang nothing).
        let others: Vec<_> = pieces.iter().filter(|(i, _)| *i != floor).collect();
        assert_eq!(others.len(), scene.polygons.len() - 1);
        for (i, p) in &others {
            assert_eq!(p.vertices, scene.polygons[*i as usize].vertices);
        }
        // The floor's pieces are convex, face up, and cover the floor less the two
        // footprints: 0.16 x 0.167 (short block) and 0.166 x 0.167 m (tall), about.
        let short = [(0.13, 0.065), (0.29, 0.114), (0.24, 0.272), (0.082, 0.225)];
        let tall = [
            (0.423, 0.247),
            (0.472, 0.406),
            (0.314, 0.456),
            (0.265, 0.296),
        ];
        let shoelace = |p: &[(f64, f64)]| {
            let n = p.len();
            0.5 * (0..n)
                .map(|i| p[i].0 * p[(i + 1) % n].1 - p[(i + 1) % n].0 * p[i].1)
                .sum::<f64>()
                .abs()
        };
        let covered = shoelace(&short) + shoelace(&tall);
        let floor_pieces: Vec<_> = pieces.iter().filter(|(i, _)| *i == floor).collect();
        assert!(floor_pieces.len() >= 4, "{}", floor_pieces.len());
        let kept: f64 = floor_pieces.iter().map(|(_, p)| p.area() as f64).sum();
        let whole = scene.polygons[floor as usize].area() as f64;
        assert!(
            (whole - covered - kept).abs() < 1e-6,
            "{whole} - {covered} vs {kept}"
        );
        for (_, p) in &floor_pieces {
            assert!(p.normal().y > 0.999, "{:?}", p.vertices);
            let v = &p.vertices;
            for k in 0..v.len() {
                let (a, b, c) = (v[k], v[(k + 1) % v.len()], v[(k + 2) % v.len()]);
                assert!((b - a).cross(c - b).y > -1e-9, "not convex: {v:?}");
            }
            // No piece reaches under a block: its centroid is outside both footprints.
            let c = p.vertices.iter().sum::<Vec3>() / v.len() as f32;
            let inside = |f: &[(f64, f64)]| {
                let n = f.len();
                (0..n).all(|i| {
                    let (a, b) = (f[i], f[(i + 1) % n]);
                    (b.0 - a.0) * (c.z as f64 - a.1) - (b.1 - a.1) * (c.x as f64 - a.0) >= 0.0
                }) || (0..n).all(|i| {
                    let (a, b) = (f[i], f[(i + 1) % n]);
                    (b.0 - a.0) * (c.z as f64 - a.1) - (b.1 - a.1) * (c.x as f64 - a.0) <= 0.0
                })
            };
            assert!(!inside(&short) && !inside(&tall), "{:?}", p.vertices);
        }
    }

    #[test]
    fn footprints_tell_how_much_of_a_part_they_cover() {
        let scene = cornell_box();
        let floor = scene
            .polygons
            .iter()
            .position(|p| scene.surfaces[p.surface as usize].name == "floor")
            .unwrap() as u32;
        let found = Footprints::find(&scene, 0.0);
        assert_eq!(found.count(), 2);
        // Receivers smaller than the floor (0.31 m^2) are not searched.
        assert_eq!(Footprints::find(&scene, 0.5).count(), 0);
        let whole = &scene.polygons[floor as usize].vertices;
        let total = found.covered(floor, whole) * scene.polygons[floor as usize].area() as f64;
        // The blocks' footprints, as in the test above: 0.0263 + 0.0290 m^2.
        assert!((total - 0.055_274).abs() < 2e-5, "{total}");
        // The floor's four quadrants cover the same between them.
        let (lo, hi) = whole
            .iter()
            .fold((Vec3::MAX, Vec3::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        let mid = 0.5 * (lo + hi);
        let fraction = |x0: f32, x1: f32, z0: f32, z1: f32| {
            let c = [
                Vec3::new(x0, lo.y, z0),
                Vec3::new(x1, lo.y, z0),
                Vec3::new(x1, lo.y, z1),
                Vec3::new(x0, lo.y, z1),
            ];
            found.covered(floor, &c)
        };
        let quadrant = |x0: f32, x1: f32, z0: f32, z1: f32| {
            fraction(x0, x1, z0, z1) * ((x1 - x0) * (z1 - z0)) as f64
        };
        let parts = quadrant(lo.x, mid.x, lo.z, mid.z)
            + quadrant(mid.x, hi.x, lo.z, mid.z)
            + quadrant(lo.x, mid.x, mid.z, hi.z)
            + quadrant(mid.x, hi.x, mid.z, hi.z);
        assert!((parts - total).abs() < 1e-6, "{parts} vs {total}");
        // A centimetre square under the short block is all covered, one in a corner not.
        let (cx, cz) = (0.185, 0.169);
        assert!(fraction(cx, cx + 0.01, cz, cz + 0.01) > 1.0 - 1e-9);
        assert_eq!(fraction(lo.x, lo.x + 0.01, lo.z, lo.z + 0.01), 0.0);
        // The points they cover, on a 200 x 200 grid over the floor's bounding box, make up
        // the area they cover.
        let n = 200;
        let step = (hi - lo) / n as f32;
        let inside = (0..n * n)
            .filter(|k| {
                let (i, j) = ((k % n) as f32 + 0.5, (k / n) as f32 + 0.5);
                found.covers(
                    floor,
                    Vec3::new(lo.x + i * step.x, lo.y, lo.z + j * step.z).as_dvec3(),
                )
            })
            .count();
        let grid = inside as f64 * (step.x * step.z) as f64;
        assert!((grid - total).abs() < 0.01 * total, "{grid} vs {total}");
        assert!(found.covers(floor, Vec3::new(cx + 0.005, lo.y, cz + 0.005).as_dvec3()));
    }

    #[test]
    fn the_grid_finds_what_testing_every_footprint_finds() {
        let scene = crate::scene::generate::room(100_000);
        // Receivers as the hierarchical solver searches them: a 10 cm patch's four.
        let found = Footprints::find(&scene, 0.04);
        let &(polygon, ref on) = (found.by_polygon.iter())
            .max_by_key(|(_, on)| on.loops.len())
            .unwrap();
        assert!(on.loops.len() >= 32, "{} footprints", on.loops.len());
        let [lo, hi] = bounds(on.boxes.iter().flatten().copied());
        // A little beyond the footprints' extent too, where the grid clamps.
        let (lo, hi) = (lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo));
        let mut rng = crate::form_factor::sample::Rng::for_pair(3, 0, 0);
        let (mut hits, mut parts) = (0, 0.0);
        for _ in 0..5_000 {
            let p = lo + (hi - lo) * DVec2::new(rng.next_f64(), rng.next_f64());
            let every = on.loops.iter().any(|f| inside_convex(f, p));
            assert_eq!(found.covers(polygon, on.frame.to_space(p)), every, "{p}");
            hits += every as usize;
            // A square part about the point, a tenth of the extent across.
            let d = 0.05 * (hi - lo);
            let square = [
                p - d,
                DVec2::new(p.x + d.x, p.y - d.y),
                p + d,
                DVec2::new(p.x - d.x, p.y + d.y),
            ];
            let corners: Vec<Vec3> = square
                .iter()
                .map(|&q| on.frame.to_space(q).as_vec3())
                .collect();
            let outline: Vec<DVec2> = corners
                .iter()
                .map(|c| on.frame.to_plane(c.as_dvec3()))
                .collect();
            let every: f64 = (on.loops.iter())
                .map(|f| area(&intersection(&outline, f)).max(0.0))
                .sum::<f64>()
                / area(&outline);
            let got = found.covered(polygon, &corners);
            assert!(
                (got - every.clamp(0.0, 1.0)).abs() < 1e-12,
                "{got} vs {every}"
            );
            parts += got;
        }
        // Both answers are exercised: points in and out, parts partly covered.
        assert!(hits > 20 && hits < 4_980, "{hits}");
        assert!(parts > 2.0, "{parts}");
    }
}
