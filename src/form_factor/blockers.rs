//! Which polygons could block light between two elements: a conservative classification
//! that lets unoccluded pairs skip shadow rays entirely.
//!
//! A polygon K can block a segment from element a to element b only if K reaches in front
//! of a's plane, in front of b's plane, and into the bounding box of a and b (every segment
//! lies in that box and in front of both planes). The test runs once per pair of input
//! polygons to make short candidate lists, then per element pair against that list.

use crate::scene::Scene;
use glam::DVec3;

/// Scenes with more polygons than this skip the per-polygon-pair lists (their cost grows
/// as the cube of the polygon count) and cast rays for every pair.
const MAX_LISTED_POLYGONS: usize = 256;

/// Candidate blockers for every pair of input polygons.
#[derive(Clone, Debug)]
pub struct Blockers {
    polygons: Vec<Blocker>,
    /// For polygon pair (I, J): `lists[offsets[I * P + J]..offsets[I * P + J + 1]]`.
    offsets: Vec<u32>,
    lists: Vec<u32>,
    listed: bool,
    epsilon: f64,
}

#[derive(Clone, Debug)]
struct Blocker {
    vertices: Vec<DVec3>,
    normal: DVec3,
    lo: DVec3,
    hi: DVec3,
}

impl Blockers {
    /// Classifies every pair of the scene's polygons.
    pub fn new(scene: &Scene) -> Self {
        let epsilon = 1e-6 * scene.diagonal() as f64;
        let polygons: Vec<Blocker> = scene
            .polygons
            .iter()
            .map(|p| {
                let vertices: Vec<DVec3> = p.vertices.iter().map(|v| v.as_dvec3()).collect();
                let (lo, hi) = bounds(&vertices);
                Blocker {
                    normal: p.normal().as_dvec3(),
                    vertices,
                    lo,
                    hi,
                }
            })
            .collect();
        let n = polygons.len();
        let mut b = Blockers {
            polygons,
            offsets: vec![0],
            lists: Vec::new(),
            listed: n <= MAX_LISTED_POLYGONS,
            epsilon,
        };
        if b.listed {
            for i in 0..n {
                for j in 0..n {
                    let (pi, pj) = (&b.polygons[i], &b.polygons[j]);
                    for k in 0..n {
                        if k != i
                            && k != j
                            && b.may_block(k, &pi.vertices, pi.normal, &pj.vertices, pj.normal)
                        {
                            b.lists.push(k as u32);
                        }
                    }
                    b.offsets.push(b.lists.len() as u32);
                }
            }
        }
        b
    }

    /// Candidate blockers between polygons `i` and `j`, or `None` when not classified
    /// (every polygon is then a candidate).
    pub fn candidates(&self, i: u32, j: u32) -> Option<&[u32]> {
        if !self.listed {
            return None;
        }
        let at = i as usize * self.polygons.len() + j as usize;
        Some(&self.lists[self.offsets[at] as usize..self.offsets[at + 1] as usize])
    }

    /// Whether any polygon could block segments between the point sets `a` (a receiver
    /// element, or a single point) and `b`, lying on polygons `pa` and `pb`.
    pub fn any_may_block(&self, pa: u32, a: &[DVec3], na: DVec3, pb: u32, b: &[DVec3], nb: DVec3) -> bool {
        match self.candidates(pa, pb) {
            Some(list) => list.iter().any(|&k| self.may_block(k as usize, a, na, b, nb)),
            None => (0..self.polygons.len())
                .filter(|&k| k != pa as usize && k != pb as usize)
                .any(|k| self.may_block(k, a, na, b, nb)),
        }
    }

    fn may_block(&self, k: usize, a: &[DVec3], na: DVec3, b: &[DVec3], nb: DVec3) -> bool {
        let blocker = &self.polygons[k];
        let eps = self.epsilon;
        let in_front = |origin: DVec3, normal: DVec3| {
            blocker.vertices.iter().any(|v| (*v - origin).dot(normal) > eps)
        };
        if !in_front(a[0], na) || !in_front(b[0], nb) {
            return false;
        }
        let (alo, ahi) = bounds(a);
        let (blo, bhi) = bounds(b);
        let (lo, hi) = (alo.min(blo) - eps, ahi.max(bhi) + eps);
        blocker.lo.cmple(hi).all() && blocker.hi.cmpge(lo).all()
    }
}

fn bounds(points: &[DVec3]) -> (DVec3, DVec3) {
    points.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::cornell_box;

    #[test]
    fn cornell_box_lists_blocks_between_floor_and_ceiling_only_where_they_stand() {
        let scene = cornell_box();
        let b = Blockers::new(&scene);
        let floor = 0u32;
        let ceiling = 1u32;
        let list = b.candidates(floor, ceiling).unwrap();
        // Only the two blocks' faces and the light can stand between floor and ceiling.
        assert!(!list.is_empty());
        for &k in list {
            let name = &scene.surfaces[scene.polygons[k as usize].surface as usize].name;
            assert!(name.contains("block") || name == "light", "{name}");
        }
        // A floor patch in the open front-left corner sees the ceiling above it unblocked.
        let patch = |y: f64| {
            [
                DVec3::new(0.50, y, 0.01),
                DVec3::new(0.54, y, 0.01),
                DVec3::new(0.54, y, 0.05),
                DVec3::new(0.50, y, 0.05),
            ]
        };
        assert!(!b.any_may_block(floor, &patch(0.0), DVec3::Y, ceiling, &patch(0.5488), -DVec3::Y));
        // A floor patch next to the short block, to a ceiling patch above the tall one, may be blocked.
        let far = [
            DVec3::new(0.40, 0.5488, 0.30),
            DVec3::new(0.44, 0.5488, 0.30),
            DVec3::new(0.44, 0.5488, 0.34),
            DVec3::new(0.40, 0.5488, 0.34),
        ];
        let near_block = [
            DVec3::new(0.10, 0.0, 0.30),
            DVec3::new(0.14, 0.0, 0.30),
            DVec3::new(0.14, 0.0, 0.34),
            DVec3::new(0.10, 0.0, 0.34),
        ];
        assert!(b.any_may_block(floor, &near_block, DVec3::Y, ceiling, &far, -DVec3::Y));
    }
}
