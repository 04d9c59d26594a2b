//! Which polygons could block light between a receiving point and a source element: a
//! conservative classification that lets unoccluded pairs skip shadow rays entirely.
//!
//! Every segment from a point `x` to a convex source polygon `S` lies in the pyramid with
//! apex `x` over `S`. A convex blocker `K` cannot cut such a segment if one plane separates
//! it from the pyramid; the planes tried are the receiver's tangent plane, the source's plane,
//! and the pyramid's side planes through `x` and each edge of `S`. The same test with the
//! convex hull of two whole polygons (side planes through an edge of one and a vertex of the
//! other) makes, once per scene, a short list of candidate blockers for each polygon pair.

use crate::scene::Scene;
use glam::DVec3;

/// Scenes with more polygons than this skip the per-polygon-pair lists (their cost grows
/// as the cube of the polygon count) and test every polygon for every pair.
const MAX_LISTED_POLYGONS: usize = 128;

/// Vertices a clipped blocker can reach: the blocker's own, one per clipping plane.
const CLIP_CAPACITY: usize = 16;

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

/// Shadow rectangles on one source polygon, seen from one point: see
/// [`Blockers::toward_polygon`].
#[derive(Clone, Debug, Default)]
pub struct Shadows {
    /// Origin and unit axes of the source polygon's plane.
    frame: [DVec3; 3],
    /// `[umin, vmin, umax, vmax]` of each possible blocker's shadow.
    rectangles: Vec<[f64; 4]>,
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
                Blocker {
                    normal: p.normal().as_dvec3(),
                    lo: vertices.iter().fold(DVec3::INFINITY, |m, v| m.min(*v)),
                    hi: vertices.iter().fold(DVec3::NEG_INFINITY, |m, v| m.max(*v)),
                    vertices,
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
                            && !b.hull_separates(
                                k,
                                &pi.vertices,
                                pi.normal,
                                &pj.vertices,
                                pj.normal,
                            )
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

    /// The shadows that possible blockers cast, seen from the point `x` (normal `nx`, on
    /// polygon `px`), on the whole source polygon `ps`: each blocker is clipped to the
    /// pyramid from `x` over `ps` and projected from `x` onto the plane of `ps`, where its
    /// bounding rectangle is kept. An element of `ps` can only be shadowed where it meets one
    /// of these rectangles.
    pub fn toward_polygon(&self, px: u32, x: DVec3, nx: DVec3, ps: u32, out: &mut Shadows) {
        out.rectangles.clear();
        let source = &self.polygons[ps as usize];
        let origin = source.vertices[0];
        let u = (source.vertices[1] - origin).normalize();
        let v = source.normal.cross(u);
        out.frame = [origin, u, v];
        let height = (origin - x).dot(source.normal);
        // Every segment lies in the box around x and the source.
        let (lo, hi) = source
            .vertices
            .iter()
            .fold((x, x), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        let mut consider = |k: usize| {
            let b = &self.polygons[k];
            if b.lo.cmpgt(hi + self.epsilon).any() || b.hi.cmplt(lo - self.epsilon).any() {
                return;
            }
            let mut clipped = [DVec3::ZERO; CLIP_CAPACITY];
            let len = self.clip_to_pyramid(k, x, nx, &source.vertices, source.normal, &mut clipped);
            if len == 0 {
                return;
            }
            // Central projection from x onto the source plane: y = x + (p - x) h / ((p - x) . n).
            let mut r = [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ];
            for p in &clipped[..len] {
                let along = (*p - x).dot(source.normal);
                // Points at the apex project anywhere: the whole source may be shadowed.
                let y = if along.abs() > 1e-12 * height.abs() {
                    x + (*p - x) * (height / along)
                } else {
                    r = [
                        f64::NEG_INFINITY,
                        f64::NEG_INFINITY,
                        f64::INFINITY,
                        f64::INFINITY,
                    ];
                    break;
                };
                let (a, b) = ((y - origin).dot(u), (y - origin).dot(v));
                r = [r[0].min(a), r[1].min(b), r[2].max(a), r[3].max(b)];
            }
            out.rectangles.push(r);
        };
        match self.candidates(px, ps) {
            Some(list) => list.iter().for_each(|&k| consider(k as usize)),
            None => (0..self.polygons.len())
                .filter(|&k| k != px as usize && k != ps as usize)
                .for_each(consider),
        }
    }

    /// Whether the convex source element `source`, lying on the polygon of `shadows`, meets
    /// any of the shadows (conservatively: by bounding rectangles).
    pub fn any_may_block(&self, shadows: &Shadows, source: &[DVec3]) -> bool {
        if shadows.rectangles.is_empty() {
            return false;
        }
        let [origin, u, v] = shadows.frame;
        let mut r = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in source {
            let (a, b) = ((*p - origin).dot(u), (*p - origin).dot(v));
            r = [r[0].min(a), r[1].min(b), r[2].max(a), r[3].max(b)];
        }
        let eps = self.epsilon;
        shadows.rectangles.iter().any(|s| {
            s[0] <= r[2] + eps && s[2] >= r[0] - eps && s[1] <= r[3] + eps && s[3] >= r[1] - eps
        })
    }

    /// All of blocker `k` lies on or behind the plane through `origin` with `normal`.
    fn behind(&self, k: usize, origin: DVec3, normal: DVec3) -> bool {
        let eps = self.epsilon * normal.length();
        self.polygons[k]
            .vertices
            .iter()
            .all(|v| (*v - origin).dot(normal) <= eps)
    }

    /// Clips blocker `k` to the pyramid with apex `x` over `source`, in front of both
    /// planes (Sutherland-Hodgman, exact for convex blockers); writes the clipped polygon to
    /// `out` and returns its vertex count (0: the blocker cannot cut any segment from `x`
    /// to `source`).
    fn clip_to_pyramid(
        &self,
        k: usize,
        x: DVec3,
        nx: DVec3,
        source: &[DVec3],
        ns: DVec3,
        out: &mut [DVec3; CLIP_CAPACITY],
    ) -> usize {
        let blocker = &self.polygons[k].vertices;
        if blocker.len() + source.len() + 2 > CLIP_CAPACITY {
            // Too many vertices to clip here: keep it whole (conservative).
            out[..blocker.len().min(CLIP_CAPACITY)]
                .copy_from_slice(&blocker[..blocker.len().min(CLIP_CAPACITY)]);
            return blocker.len().min(CLIP_CAPACITY);
        }
        let mut scratch = [DVec3::ZERO; CLIP_CAPACITY];
        out[..blocker.len()].copy_from_slice(blocker);
        let mut len = blocker.len();
        let eps = self.epsilon;
        // Keep the side where (v - origin) . normal >= eps |normal|: blockers that only touch
        // the bundle's boundary cannot stop rays to jittered points inside the source.
        let mut clip =
            |origin: DVec3, normal: DVec3, poly: &mut [DVec3; CLIP_CAPACITY], len: &mut usize| {
                let tol = eps * normal.length();
                let mut d = [0.0f64; CLIP_CAPACITY];
                let (mut inside, mut outside) = (0, 0);
                for i in 0..*len {
                    d[i] = (poly[i] - origin).dot(normal) - tol;
                    if d[i] >= 0.0 {
                        inside += 1;
                    } else {
                        outside += 1;
                    }
                }
                // Wholly inside or outside: no clipping needed (the common cases).
                if outside == 0 {
                    return;
                }
                if inside == 0 {
                    *len = 0;
                    return;
                }
                let mut count = 0;
                for i in 0..*len {
                    let j = (i + 1) % *len;
                    if d[i] >= 0.0 {
                        scratch[count] = poly[i];
                        count += 1;
                    }
                    if (d[i] >= 0.0) != (d[j] >= 0.0) {
                        scratch[count] = poly[i] + (poly[j] - poly[i]) * (d[i] / (d[i] - d[j]));
                        count += 1;
                    }
                }
                poly[..count].copy_from_slice(&scratch[..count]);
                *len = count;
            };
        // In front of the receiver and of the source.
        clip(x, nx, out, &mut len);
        clip(source[0], ns, out, &mut len);
        // Inside each side plane through x and a source edge.
        let centre = source.iter().sum::<DVec3>() / source.len() as f64;
        for e in 0..source.len() {
            if len == 0 {
                break;
            }
            let (a, b) = (source[e], source[(e + 1) % source.len()]);
            let mut m = (a - x).cross(b - x);
            if (centre - x).dot(m) < 0.0 {
                m = -m;
            }
            if m.length_squared() > 0.0 {
                clip(x, m, out, &mut len);
            }
        }
        len
    }

    /// A plane separates blocker `k` from the convex hull of polygons `a` and `b`.
    fn hull_separates(&self, k: usize, a: &[DVec3], na: DVec3, b: &[DVec3], nb: DVec3) -> bool {
        if self.behind(k, a[0], na) || self.behind(k, b[0], nb) {
            return true;
        }
        let points: Vec<DVec3> = a.iter().chain(b).copied().collect();
        let eps = self.epsilon;
        let supporting_separates = |edge: &[DVec3], others: &[DVec3]| {
            (0..edge.len()).any(|e| {
                let (p, q) = (edge[e], edge[(e + 1) % edge.len()]);
                others.iter().any(|&o| {
                    let m = (p - o).cross(q - o);
                    let len = m.length();
                    if len == 0.0 {
                        return false;
                    }
                    let side = |v: &DVec3| (*v - o).dot(m) / len;
                    // A supporting plane has the whole hull on one side.
                    let m = if points.iter().all(|v| side(v) <= eps) {
                        m
                    } else if points.iter().all(|v| side(v) >= -eps) {
                        -m
                    } else {
                        return false;
                    };
                    // Touching the plane counts as outside: it cannot cut a segment between
                    // interior points.
                    self.polygons[k]
                        .vertices
                        .iter()
                        .all(|v| (*v - o).dot(m) / len >= -eps)
                })
            })
        };
        supporting_separates(b, a) || supporting_separates(a, b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::cornell_box;

    fn floor_patch(x: f64, z: f64) -> DVec3 {
        DVec3::new(x, 0.0, z)
    }

    fn ceiling_patch(x: f64, z: f64) -> [DVec3; 4] {
        let y = 0.5488;
        [
            DVec3::new(x, y, z),
            DVec3::new(x, y, z + 0.04),
            DVec3::new(x + 0.04, y, z + 0.04),
            DVec3::new(x + 0.04, y, z),
        ]
    }

    #[test]
    fn cornell_box_floor_to_ceiling() {
        let scene = cornell_box();
        let b = Blockers::new(&scene);
        let (floor, ceiling) = (0u32, 1u32);
        // Only the blocks and the light can stand between floor and ceiling.
        let list = b.candidates(floor, ceiling).unwrap();
        assert!(!list.is_empty());
        for &k in list {
            let name = &scene.surfaces[scene.polygons[k as usize].surface as usize].name;
            assert!(name.contains("block") || name == "light", "{name}");
        }
        // Open front-left corner: the ceiling straight above is unblocked.
        let may = |x: DVec3, source: &[DVec3]| {
            let mut shadows = Shadows::default();
            b.toward_polygon(floor, x, DVec3::Y, ceiling, &mut shadows);
            b.any_may_block(&shadows, source)
        };
        assert!(!may(floor_patch(0.52, 0.03), &ceiling_patch(0.50, 0.01)));
        // Beside the short block, looking across to above the tall one: may be blocked.
        assert!(may(floor_patch(0.12, 0.32), &ceiling_patch(0.40, 0.30)));
    }

    #[test]
    fn classification_is_conservative() {
        // Whenever a ray between the point and the source hits a candidate's plane inside
        // the polygon, the pair must be classified as possibly blocked.
        let scene = cornell_box();
        let b = Blockers::new(&scene);
        let tris = crate::pipeline::scene_triangles(&scene);
        let vis =
            crate::visibility::Visibility::new(&tris, crate::visibility::Backend::Auto).unwrap();
        let mut rng = crate::form_factor::sample::Rng::for_pair(3, 0, 0);
        let mut checked = 0;
        for _ in 0..20000 {
            let x = floor_patch(0.01 + 0.53 * rng.next_f64(), 0.01 + 0.54 * rng.next_f64());
            let source = ceiling_patch(0.01 + 0.5 * rng.next_f64(), 0.01 + 0.5 * rng.next_f64());
            let t =
                crate::form_factor::sample::map_to_element(&source, rng.next_f64(), rng.next_f64());
            let blocked = vis.occluded(
                (x + DVec3::Y * 1e-5).as_vec3(),
                (t - DVec3::Y * 1e-5).as_vec3(),
            );
            if blocked {
                let mut shadows = Shadows::default();
                b.toward_polygon(0, x, DVec3::Y, 1, &mut shadows);
                assert!(
                    b.any_may_block(&shadows, &source),
                    "missed a blocker at {x} -> {t}"
                );
                checked += 1;
            }
        }
        assert!(checked > 500, "{checked}");
    }
}
