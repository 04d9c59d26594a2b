//! Hierarchy: the node tree hierarchical radiosity links between.
//!
//! Two kinds of nodes:
//!
//! - **Patches**: a quadtree over each input polygon. A root is the polygon itself (quads and
//!   triangles; larger convex polygons are first split into a fan of triangles); a patch
//!   subdivides lazily into four: a quad at its edge midpoints and centre, a triangle at its
//!   edge midpoints.
//! - **Clusters**: a binary volume hierarchy over the patch roots (median split of the
//!   centroids along the longest axis), so that linking starts from one root and is not
//!   quadratic in the number of input polygons. A cluster keeps its area projected along
//!   the six axis directions, `P(±a) = sum_k A_k max(0, ±n_k . a)`, from which the projected
//!   area along any unit `w` is bounded by `P(w) <= sum_a |w_a| P(sign(w_a) a)` (exact for
//!   axis-aligned patches).
//!
//! Each scene surface is tested once for convexity: whether every vertex of it lies on or
//! behind the plane of every polygon of it. Two disjoint parts of a convex surface (of a
//! sphere, of one wall) exchange no light, `F = 0`, since a point sees nothing behind its
//! own plane; [`Hierarchy::on_one_convex_surface`] says so of two nodes.
//!
//! Patch roots are numbered first, in cluster order (the roots below a cluster are a range of
//! ids, so that they lie together in memory for the draws and sweeps that visit them
//! together), clusters next, subdivisions after.

use crate::form_factor::sample::gcd;
use crate::scene::{MaterialId, Scene, SurfaceId};
use glam::{DVec3, Vec3};
use std::ops::Range;

/// Index of a node in [`Hierarchy::nodes`].
pub type NodeId = u32;

/// Marks a missing node (no parent, no children).
pub const NO_NODE: NodeId = u32::MAX;

/// What a node is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A quadtree node on one input polygon.
    Patch,
    /// A group of patch roots.
    Cluster,
}

/// A node of the hierarchy.
#[derive(Clone, Debug)]
pub struct Node {
    /// Patch or cluster.
    pub kind: Kind,
    /// Parent, or [`NO_NODE`] for the top.
    pub parent: NodeId,
    /// Patches: first of four contiguous children; clusters: index into
    /// [`Hierarchy::clusters`]. [`NO_NODE`] for an unsplit patch.
    pub children: u32,
    /// Patch corners (3 or 4 used), counter-clockwise seen from the front.
    pub corners: [Vec3; 4],
    /// Number of corners (0 for clusters).
    pub len: u8,
    /// Subdivision depth below the patch root (0 for roots and clusters).
    pub depth: u8,
    /// Patches: input polygon.
    pub polygon: u32,
    /// Patches: material.
    pub material: MaterialId,
    /// Patches: unit front normal.
    pub normal: Vec3,
    /// Centroid (patches) or box centre (clusters), m.
    pub centre: Vec3,
    /// Radius of a sphere about `centre` that holds the node, m.
    pub radius: f32,
    /// Area of the node's surfaces, m^2.
    pub area: f32,
}

impl Node {
    /// Whether the node is a patch.
    pub fn is_patch(&self) -> bool {
        self.kind == Kind::Patch
    }

    /// Whether the node is an unsplit patch.
    pub fn is_leaf(&self) -> bool {
        self.kind == Kind::Patch && self.children == NO_NODE
    }

    /// Patch corners in double precision.
    pub fn corners_f64(&self) -> ([DVec3; 4], usize) {
        let mut c = [DVec3::ZERO; 4];
        for k in 0..self.len as usize {
            c[k] = self.corners[k].as_dvec3();
        }
        (c, self.len as usize)
    }
}

/// What a cluster holds.
#[derive(Clone, Debug, Default)]
pub struct Cluster {
    /// The two children (patch roots or clusters).
    pub children: [NodeId; 2],
    /// The patch roots below, a range of ids.
    pub roots: Range<u32>,
    /// Area projected along +x, -x, +y, -y, +z, -z, m^2.
    pub projected: [f32; 6],
    /// Largest reflectance of any patch below, per channel.
    pub max_reflectance: [f32; 3],
    /// The normal every patch below shares (within [`FLAT_COS`]), if they share one: such a
    /// flat cluster emits and receives by one clamped cosine, exactly.
    pub normal: Option<Vec3>,
    /// The scene surface every patch below lies on, if they lie on one.
    pub surface: Option<SurfaceId>,
    /// Bounding box.
    pub lo: Vec3,
    /// Bounding box.
    pub hi: Vec3,
    /// A cone that holds every normal below: its unit axis and the cosine of its half-angle
    /// (-1 for the whole sphere), from its children's.
    pub cone: (Vec3, f32),
}

/// The narrowest cone that holds cones `a` and `b` (each an axis and the cosine of its
/// half-angle, -1 for the whole sphere), a little wider for rounding.
fn cone_around(a: (Vec3, f32), b: (Vec3, f32)) -> (Vec3, f32) {
    const WHOLE: (Vec3, f32) = (Vec3::Z, -1.0);
    // About 0.006 degrees: covers the rounding of f32 normals and angles.
    const SLACK: f32 = 1e-4;
    if a.1 <= -1.0 || b.1 <= -1.0 {
        return WHOLE;
    }
    let (ta, tb) = (a.1.clamp(-1.0, 1.0).acos(), b.1.clamp(-1.0, 1.0).acos());
    let d = a.0.dot(b.0).clamp(-1.0, 1.0).acos();
    if d + tb <= ta {
        return a;
    }
    if d + ta <= tb {
        return b;
    }
    let t = (d + ta + tb) / 2.0 + SLACK;
    // Perpendicular to a's axis, toward b's: undefined where they are opposite.
    let toward = b.0 - a.0 * a.0.dot(b.0);
    match toward.try_normalize() {
        Some(p) if t < std::f32::consts::PI => {
            let turn = t - SLACK - ta;
            let axis = (a.0 * turn.cos() + p * turn.sin()).normalize();
            (axis, t.cos())
        }
        _ => WHOLE,
    }
}

/// Bounding boxes (centre, half extent) of runs of [`RUN`] points, and of runs of [`RUN`]
/// such boxes: for asking whether all the points lie behind a plane.
struct Boxes {
    runs: Vec<(DVec3, DVec3)>,
    groups: Vec<(DVec3, DVec3)>,
}

/// Points a box of a surface's convexity test bounds, and boxes a group of them.
const RUN: usize = 16;

impl Boxes {
    fn new(points: &[DVec3]) -> Self {
        fn bound(boxes: impl Iterator<Item = (DVec3, DVec3)>) -> (DVec3, DVec3) {
            let (lo, hi) = boxes.fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), b| {
                (lo.min(b.0), hi.max(b.1))
            });
            ((lo + hi) / 2.0, (hi - lo) / 2.0)
        }
        let runs: Vec<_> = (points.chunks(RUN))
            .map(|run| bound(run.iter().map(|&p| (p, p))))
            .collect();
        let groups = (runs.chunks(RUN))
            .map(|group| bound(group.iter().map(|&(c, h)| (c - h, c + h))))
            .collect();
        Boxes { runs, groups }
    }

    /// Length of the diagonal of the points' bounding box.
    fn diagonal(&self) -> f64 {
        let (lo, hi) = (self.groups.iter()).fold(
            (DVec3::INFINITY, DVec3::NEG_INFINITY),
            |(lo, hi), &(c, h)| (lo.min(c - h), hi.max(c + h)),
        );
        if self.groups.is_empty() {
            0.0
        } else {
            (hi - lo).length()
        }
    }

    /// Whether every point has `n . p <= offset`; false too once `budget` boxes and points
    /// have been looked at.
    fn all_behind(&self, points: &[DVec3], n: DVec3, offset: f64, budget: &mut usize) -> bool {
        let abs = n.abs();
        let behind = |&(c, h): &(DVec3, DVec3)| n.dot(c) + abs.dot(h) <= offset;
        for (g, group) in self.groups.iter().enumerate() {
            if *budget == 0 {
                return false;
            }
            *budget -= 1;
            if behind(group) {
                continue;
            }
            let runs = g * RUN..((g + 1) * RUN).min(self.runs.len());
            *budget = budget.saturating_sub(runs.len());
            for r in runs {
                if behind(&self.runs[r]) {
                    continue;
                }
                let run = &points[r * RUN..((r + 1) * RUN).min(points.len())];
                *budget = budget.saturating_sub(run.len());
                if run.iter().any(|p| n.dot(*p) > offset) {
                    return false;
                }
            }
        }
        true
    }
}

/// The node tree of a scene.
#[derive(Clone, Debug)]
pub struct Hierarchy {
    /// Every node; grows as patches subdivide.
    pub nodes: Vec<Node>,
    /// Cluster data, indexed by a cluster node's `children`.
    pub clusters: Vec<Cluster>,
    /// The top node.
    pub top: NodeId,
    /// Running area of the patch roots, in id order, for area-weighted sampling of a
    /// cluster's surfaces: root `k` spans `area_prefix[k]..area_prefix[k + 1]`.
    pub area_prefix: Vec<f64>,
    /// Patch roots of each input polygon: `polygon_roots[root_start[p]..root_start[p + 1]]`.
    root_start: Vec<u32>,
    polygon_roots: Vec<NodeId>,
    /// Surface of each input polygon.
    surface_of: Vec<SurfaceId>,
    /// Whether each of the scene's surfaces is convex: every vertex of it on or behind the
    /// plane of every polygon of it.
    convex: Vec<bool>,
}

/// Cosine of the widest angle between patch normals in a flat cluster (0.8 degrees): the
/// clamped cosines of its patches then differ by at most 0.014 from their common one.
pub const FLAT_COS: f32 = 0.9999;

/// How far in front of a polygon's plane, relative to its surface's size, a vertex of the
/// surface may lie and the surface still count as convex: f32 corners and normals are good
/// to about 1e-7 of the coordinates, and a pair of points that faces by less than this
/// exchanges next to nothing. (A small surface far from the origin may then fail the test
/// from rounding alone: it is only not culled.)
const CONVEX_MARGIN: f64 = 1e-5;

/// Boxes and points a surface's convexity test may look at, per patch root of it: a sphere
/// of 1,848 triangles takes about 630.
const CONVEX_VISITS: usize = 1024;

/// Deepest subdivision of a display cell below its patch root.
const DISPLAY_DEPTH: u8 = 24;

/// Six-direction weights of a unit vector: `w[2a] = max(0, w_a)`, `w[2a + 1] = max(0, -w_a)`.
pub fn axis_weights(w: Vec3) -> [f32; 6] {
    [
        w.x.max(0.0),
        (-w.x).max(0.0),
        w.y.max(0.0),
        (-w.y).max(0.0),
        w.z.max(0.0),
        (-w.z).max(0.0),
    ]
}

/// `sum_k w[k] v[k]` over the six axis directions, per channel: a six-axis quantity seen
/// along the direction whose [`axis_weights`] are `w`.
pub fn along(v: &[[f64; 3]; 6], w: &[f32; 6]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for k in 0..6 {
        for c in 0..3 {
            out[c] += w[k] as f64 * v[k][c];
        }
    }
    out
}

/// Area of a planar polygon, m^2.
fn area_of(corners: &[Vec3]) -> f32 {
    0.5 * crate::scene::newell(corners).length()
}

fn centroid_of(corners: &[Vec3]) -> Vec3 {
    let c: Vec<DVec3> = corners.iter().map(|c| c.as_dvec3()).collect();
    super::polygon_centroid(&c).as_vec3()
}

impl Hierarchy {
    /// Patch roots for every polygon and the cluster tree above them.
    pub fn new(scene: &Scene) -> Self {
        let mut nodes = Vec::new();
        let mut root_start = Vec::with_capacity(scene.polygons.len() + 1);
        for (index, p) in scene.polygons.iter().enumerate() {
            root_start.push(nodes.len() as u32);
            let v = &p.vertices;
            let pieces: Vec<Vec<Vec3>> = if v.len() <= 4 {
                vec![v.clone()]
            } else {
                (1..v.len() - 1)
                    .map(|k| vec![v[0], v[k], v[k + 1]])
                    .collect()
            };
            for piece in pieces {
                let mut corners = [Vec3::ZERO; 4];
                corners[..piece.len()].copy_from_slice(&piece);
                nodes.push(Hierarchy::patch(
                    corners,
                    piece.len(),
                    index as u32,
                    p.material,
                    p.normal(),
                    NO_NODE,
                    0,
                ));
            }
        }
        root_start.push(nodes.len() as u32);
        let mut h = Hierarchy {
            nodes,
            clusters: Vec::new(),
            top: NO_NODE,
            polygon_roots: Vec::new(),
            area_prefix: Vec::new(),
            root_start,
            surface_of: scene.polygons.iter().map(|p| p.surface).collect(),
            convex: Vec::new(),
        };
        let roots = h.nodes.len();
        let mut order: Vec<NodeId> = (0..roots as u32).collect();
        if !order.is_empty() {
            h.top = h.build_clusters(scene, &mut order, 0, roots);
        }
        h.renumber_roots(&order);
        let mut sum = 0.0;
        h.area_prefix.push(0.0);
        for n in &h.nodes[..roots] {
            sum += n.area as f64;
            h.area_prefix.push(sum);
        }
        h.convex = h.convex_surfaces(scene.surfaces.len());
        h
    }

    /// Renumbers the patch roots so that root `order[k]` becomes root `k`.
    fn renumber_roots(&mut self, order: &[NodeId]) {
        let roots = order.len();
        let mut new_id = vec![0; roots];
        for (k, &old) in order.iter().enumerate() {
            new_id[old as usize] = k as NodeId;
        }
        let moved: Vec<Node> = (order.iter())
            .map(|&old| self.nodes[old as usize].clone())
            .collect();
        self.nodes[..roots].clone_from_slice(&moved);
        let renamed = |id: NodeId| {
            if (id as usize) < roots {
                new_id[id as usize]
            } else {
                id
            }
        };
        for c in &mut self.clusters {
            c.children = c.children.map(renamed);
        }
        self.top = renamed(self.top);
        self.polygon_roots = new_id;
    }

    /// Which surfaces are convex: for each, whether every vertex of it lies on or behind
    /// the plane of every patch root of it, within [`CONVEX_MARGIN`] of its size. The
    /// vertices are kept in cluster order, so that runs of them lie near one another, in
    /// boxes of [`RUN`] and boxes of those, and a box wholly behind a plane is passed over;
    /// planes are tried spread over the surface, so that one with something in front of it
    /// is met early. A surface whose test takes more than [`CONVEX_VISITS`] boxes and
    /// points a root counts as not convex (a tilted floor of many tiles, whose boxes all
    /// straddle each tile's plane).
    fn convex_surfaces(&self, count: usize) -> Vec<bool> {
        let surface = |r: &NodeId| self.surface_of[self.nodes[*r as usize].polygon as usize];
        // A stable sort keeps each surface's roots in cluster order.
        let mut by_surface: Vec<NodeId> = (0..self.root_count() as NodeId).collect();
        by_surface.sort_by_key(surface);
        // A surface of one polygon is flat.
        let mut convex = vec![true; count];
        let mut points = Vec::new();
        for roots in by_surface.chunk_by(|a, b| surface(a) == surface(b)) {
            let len = roots.len();
            if len == 1 {
                continue;
            }
            points.clear();
            points
                .extend((roots.iter()).flat_map(|&r| self.corners(r).iter().map(|c| c.as_dvec3())));
            let boxes = Boxes::new(&points);
            let margin = CONVEX_MARGIN * boxes.diagonal();
            let mut budget = CONVEX_VISITS * len;
            // A stride coprime with the count visits every root once, far apart.
            let mut stride = len * 5 / 8;
            while gcd(stride, len) != 1 {
                stride += 1;
            }
            convex[surface(&roots[0]) as usize] = (0..len).all(|k| {
                let p = &self.nodes[roots[(k * stride) % len] as usize];
                let n = p.normal.as_dvec3();
                let offset = n.dot(p.corners[0].as_dvec3()) + margin;
                boxes.all_behind(&points, n, offset, &mut budget)
            });
        }
        convex
    }

    /// The scene surface node `id` lies on, if all of it lies on one.
    pub fn surface(&self, id: NodeId) -> Option<SurfaceId> {
        let n = &self.nodes[id as usize];
        match n.kind {
            Kind::Patch => Some(self.surface_of[n.polygon as usize]),
            Kind::Cluster => self.clusters[n.children as usize].surface,
        }
    }

    /// Whether the sphere about `centre` of `radius` lies wholly behind the plane of every
    /// patch below cluster `id`, so that no point of the cluster faces any point in it:
    /// each patch normal `n` is within the cluster's cone (axis `a`, half-angle `t`), each
    /// point within its bounding sphere `(c_C, r_C)`, so `n . (centre - x) <= |v| cos(max(0,
    /// angle(a, v) - t)) + r_C` with `v = centre - c_C`. False for patches, and with a
    /// margin for rounding.
    pub fn faces_away(&self, id: NodeId, centre: DVec3, radius: f64) -> bool {
        let n = &self.nodes[id as usize];
        if n.is_patch() {
            return false;
        }
        let (axis, cos_t) = self.clusters[n.children as usize].cone;
        let v = centre - n.centre.as_dvec3();
        let length = v.length();
        if cos_t <= -1.0 || length == 0.0 {
            return false;
        }
        let cos_p = (axis.as_dvec3().dot(v) / length).clamp(-1.0, 1.0);
        let cos_t = cos_t as f64;
        if cos_p >= cos_t {
            return false;
        }
        // cos(p - t), p > t.
        let sin = |c: f64| (1.0 - c * c).max(0.0).sqrt();
        let nearest = cos_p * cos_t + sin(cos_p) * sin(cos_t);
        let reach = radius + n.radius as f64;
        length * nearest + reach < -1e-5 * (length + reach)
    }

    /// Whether all of nodes `a` and `b` lie on one convex surface. Then, if they are
    /// disjoint, neither sees any of the other: a point sees nothing behind its own plane,
    /// and the whole surface lies behind the plane of each of its patches.
    pub fn on_one_convex_surface(&self, a: NodeId, b: NodeId) -> bool {
        match (self.surface(a), self.surface(b)) {
            (Some(x), Some(y)) => x == y && self.convex[x as usize],
            _ => false,
        }
    }

    fn patch(
        corners: [Vec3; 4],
        len: usize,
        polygon: u32,
        material: MaterialId,
        normal: Vec3,
        parent: NodeId,
        depth: u8,
    ) -> Node {
        let used = &corners[..len];
        let centre = centroid_of(used);
        let radius = used.iter().map(|c| c.distance(centre)).fold(0.0, f32::max);
        Node {
            kind: Kind::Patch,
            parent,
            children: NO_NODE,
            corners,
            len: len as u8,
            depth,
            polygon,
            material,
            normal,
            centre,
            radius,
            area: area_of(used),
        }
    }

    /// Builds the clusters over `order[start..end]` (reordering it); returns the subtree's
    /// top node.
    fn build_clusters(
        &mut self,
        scene: &Scene,
        order: &mut [NodeId],
        start: usize,
        end: usize,
    ) -> NodeId {
        if end - start == 1 {
            return order[start];
        }
        let (mut clo, mut chi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for &r in &order[start..end] {
            let c = self.nodes[r as usize].centre;
            clo = clo.min(c);
            chi = chi.max(c);
        }
        let extent = chi - clo;
        let axis = if extent.x >= extent.y && extent.x >= extent.z {
            0
        } else if extent.y >= extent.z {
            1
        } else {
            2
        };
        let mid = (start + end) / 2;
        {
            let nodes = &self.nodes;
            order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
                let (a, b) = (
                    nodes[a as usize].centre[axis],
                    nodes[b as usize].centre[axis],
                );
                a.total_cmp(&b)
            });
        }
        // Numbered before its children (pre-order), so that the solver's walks from the top
        // read the clusters and their nodes in memory order.
        let (id, slot) = (self.nodes.len() as NodeId, self.clusters.len());
        self.nodes.push(Node {
            kind: Kind::Cluster,
            parent: NO_NODE,
            children: slot as u32,
            corners: [Vec3::ZERO; 4],
            len: 0,
            depth: 0,
            polygon: 0,
            material: 0,
            normal: Vec3::ZERO,
            centre: Vec3::ZERO,
            radius: 0.0,
            area: 0.0,
        });
        // Filled in once the children are built.
        self.clusters.push(Cluster::default());
        let left = self.build_clusters(scene, order, start, mid);
        let right = self.build_clusters(scene, order, mid, end);
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        let mut projected = [0.0f32; 6];
        let mut max_reflectance = [0.0f32; 3];
        let mut area = 0.0;
        let mut normals = [None; 2];
        for (child, normal) in [left, right].into_iter().zip(&mut normals) {
            let n = &self.nodes[child as usize];
            area += n.area;
            *normal = if n.is_patch() {
                Some(n.normal)
            } else {
                self.clusters[n.children as usize].normal
            };
            if n.is_patch() {
                for c in &n.corners[..n.len as usize] {
                    lo = lo.min(*c);
                    hi = hi.max(*c);
                }
                for (p, w) in projected.iter_mut().zip(axis_weights(n.normal)) {
                    *p += n.area * w;
                }
                let rho = scene.materials[n.material as usize].reflectance;
                for c in 0..3 {
                    max_reflectance[c] = max_reflectance[c].max(rho[c]);
                }
            } else {
                let c = &self.clusters[n.children as usize];
                lo = lo.min(c.lo);
                hi = hi.max(c.hi);
                for k in 0..6 {
                    projected[k] += c.projected[k];
                }
                for k in 0..3 {
                    max_reflectance[k] = max_reflectance[k].max(c.max_reflectance[k]);
                }
            }
        }
        let centre = (lo + hi) / 2.0;
        // Flat when every patch below is within FLAT_COS of the first one's normal.
        let normal = match normals {
            [Some(a), Some(_)] => {
                let flat = order[start..end]
                    .iter()
                    .all(|&k| self.nodes[k as usize].normal.dot(a) >= FLAT_COS);
                flat.then_some(a)
            }
            _ => None,
        };
        let cone = {
            let [a, b] = [left, right].map(|c| {
                let n = &self.nodes[c as usize];
                if n.is_patch() {
                    (n.normal, 1.0)
                } else {
                    self.clusters[n.children as usize].cone
                }
            });
            cone_around(a, b)
        };
        let surface = match [left, right].map(|c| self.surface(c)) {
            [Some(a), Some(b)] if a == b => Some(a),
            _ => None,
        };
        self.clusters[slot] = Cluster {
            children: [left, right],
            surface,
            roots: start as u32..end as u32,
            projected,
            max_reflectance,
            normal,
            lo,
            hi,
            cone,
        };
        let node = &mut self.nodes[id as usize];
        node.centre = centre;
        node.radius = (hi - lo).length() / 2.0;
        node.area = area;
        self.nodes[left as usize].parent = id;
        self.nodes[right as usize].parent = id;
        id
    }

    /// A patch's corners (none for a cluster).
    fn corners(&self, id: NodeId) -> &[Vec3] {
        let n = &self.nodes[id as usize];
        &n.corners[..n.len as usize]
    }

    /// A node.
    pub fn node(&self, id: NodeId) -> &Node {
        &self.nodes[id as usize]
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether there are no nodes.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Children of a node (empty for an unsplit patch).
    pub fn children(&self, id: NodeId) -> Children {
        let n = &self.nodes[id as usize];
        match n.kind {
            Kind::Cluster => Children::Two(self.clusters[n.children as usize].children, 0),
            Kind::Patch if n.children == NO_NODE => Children::Range(0..0),
            Kind::Patch => Children::Range(n.children..n.children + 4),
        }
    }

    /// Whether a node has children.
    pub fn has_children(&self, id: NodeId) -> bool {
        let n = &self.nodes[id as usize];
        n.kind == Kind::Cluster || n.children != NO_NODE
    }

    /// Patch roots of input polygon `p`.
    pub fn roots_of(&self, p: u32) -> &[NodeId] {
        &self.polygon_roots
            [self.root_start[p as usize] as usize..self.root_start[p as usize + 1] as usize]
    }

    /// Number of patch roots.
    pub fn root_count(&self) -> usize {
        self.polygon_roots.len()
    }

    /// The root among `roots` whose share of the running area holds `t` (from
    /// [`Hierarchy::area_prefix`]): the last whose running area starts at or below `t`.
    pub fn root_at_area(&self, roots: Range<u32>, t: f64) -> NodeId {
        let prefix = &self.area_prefix;
        let last_in = roots.end as usize - 1;
        let slice = &prefix[roots.start as usize + 1..roots.end as usize];
        (roots.start as usize + slice.partition_point(|&a| a <= t)).min(last_in) as NodeId
    }

    /// Splits an unsplit patch into four; returns the first child.
    pub fn subdivide(&mut self, id: NodeId) -> NodeId {
        let n = &self.nodes[id as usize];
        debug_assert!(n.is_leaf());
        let (polygon, material, normal, depth) = (n.polygon, n.material, n.normal, n.depth + 1);
        let pieces = super::split_cell(&n.corners, n.len as usize);
        let first = self.nodes.len() as NodeId;
        for (corners, len) in pieces {
            self.nodes.push(Hierarchy::patch(
                corners, len, polygon, material, normal, id, depth,
            ));
        }
        self.nodes[id as usize].children = first;
        first
    }

    /// The deepest patch on input polygon `p` that contains the point `x` (which should
    /// lie on the polygon), or `None` when no root of `p` contains it.
    pub fn locate(&self, p: u32, x: Vec3) -> Option<NodeId> {
        let best = |ids: &mut dyn Iterator<Item = NodeId>| {
            ids.map(|id| (id, self.inside_margin(id, x)))
                .max_by(|a, b| a.1.total_cmp(&b.1))
        };
        let (mut id, margin) = best(&mut self.roots_of(p).iter().copied())?;
        // Points a little outside (rounding) still belong to the nearest root.
        let node = &self.nodes[id as usize];
        if margin < -1e-3 * node.radius.max(1e-9) {
            return None;
        }
        while let Children::Range(r) = self.children(id) {
            if r.is_empty() {
                break;
            }
            id = best(&mut r.clone())?.0;
        }
        Some(id)
    }

    /// Smallest signed distance from `x` to the patch's edges, inward positive.
    fn inside_margin(&self, id: NodeId, x: Vec3) -> f32 {
        let n = &self.nodes[id as usize];
        let len = n.len as usize;
        (0..len)
            .map(|k| {
                let (a, b) = (n.corners[k], n.corners[(k + 1) % len]);
                let inward = n.normal.cross(b - a).normalize_or_zero();
                (x - a).dot(inward)
            })
            .fold(f32::INFINITY, f32::min)
    }

    /// The leaves (unsplit patches).
    pub fn leaves(&self) -> impl Iterator<Item = NodeId> + '_ {
        (0..self.nodes.len() as NodeId).filter(|&id| self.nodes[id as usize].is_leaf())
    }

    /// The display cells: the leaves, except that four leaves are shown as their parent
    /// where `whole(parent)` says so and the parent's edges are no longer than `max_edge`;
    /// each cell split further (as [`Hierarchy::subdivide`] would) until no edge is longer
    /// than `max_edge`. Returns the cells, for [`super::conforming`], with the patch each
    /// shows.
    pub fn display_cells(
        &self,
        max_edge: f32,
        whole: impl Fn(NodeId) -> bool,
    ) -> (Vec<super::Cell>, Vec<NodeId>) {
        let longest = |corners: &[Vec3; 4], len: usize| {
            (0..len)
                .map(|k| corners[k].distance(corners[(k + 1) % len]))
                .fold(0.0, f32::max)
        };
        // Whether a parent whose children are all leaves is shown whole, asked at its first
        // child: its siblings follow that one among the leaves.
        let merges = |p: NodeId| {
            let parent = &self.nodes[p as usize];
            self.children(p).all(|c| self.nodes[c as usize].is_leaf())
                && longest(&parent.corners, parent.len as usize) <= max_edge
                && whole(p)
        };
        let (mut cells, mut shown) = (Vec::new(), Vec::new());
        let mut stack = Vec::new();
        let mut merged = None;
        for leaf in self.leaves() {
            let p = self.nodes[leaf as usize].parent;
            let first_child = p != NO_NODE
                && self.nodes[p as usize].is_patch()
                && self.nodes[p as usize].children == leaf;
            let id = if merged == Some(p) {
                continue;
            } else if first_child && merges(p) {
                merged = Some(p);
                p
            } else {
                leaf
            };
            let n = &self.nodes[id as usize];
            stack.push((n.corners, n.len as usize, n.depth));
            while let Some((corners, len, depth)) = stack.pop() {
                if longest(&corners, len) > max_edge && depth < DISPLAY_DEPTH {
                    for (c, l) in super::split_cell(&corners, len) {
                        stack.push((c, l, depth + 1));
                    }
                } else {
                    cells.push(super::Cell {
                        polygon: n.polygon,
                        corners,
                        len,
                    });
                    shown.push(id);
                }
            }
        }
        (cells, shown)
    }

    /// The unsplit patches as a mesh of elements, in node order (corners not shared between
    /// leaves: neighbouring leaves may be split differently).
    pub fn leaf_mesh(&self, scene: &Scene) -> (super::Mesh, Vec<NodeId>) {
        let mut mesh = super::Mesh::default();
        let mut ids = Vec::new();
        for id in self.leaves() {
            let n = &self.nodes[id as usize];
            let surface = scene.polygons[n.polygon as usize].surface;
            let mut nodes = [super::NO_NODE; 4];
            for k in 0..n.len as usize {
                nodes[k] = mesh.nodes.len() as u32;
                mesh.nodes.push(n.corners[k]);
                mesh.node_surface.push(surface);
            }
            mesh.elements.push(super::Element {
                nodes,
                polygon: n.polygon,
                surface,
                material: n.material,
                area: n.area,
                normal: n.normal,
                centroid: n.centre,
            });
            ids.push(id);
        }
        (mesh, ids)
    }

    /// Bytes the nodes take.
    pub fn bytes(&self) -> u64 {
        (self.nodes.capacity() * std::mem::size_of::<Node>()
            + self.clusters.capacity() * std::mem::size_of::<Cluster>()
            + self.polygon_roots.capacity() * 4
            + self.area_prefix.capacity() * 8
            + self.surface_of.capacity() * 4
            + self.convex.capacity()) as u64
    }
}

/// Children of a node.
pub enum Children {
    /// A cluster's two children (and the next to yield).
    Two([NodeId; 2], usize),
    /// A patch's four contiguous children, or none.
    Range(Range<u32>),
}

impl Iterator for Children {
    type Item = NodeId;
    fn next(&mut self) -> Option<NodeId> {
        match self {
            Children::Two(ids, k) => {
                let out = ids.get(*k).copied();
                *k += 1;
                out
            }
            Children::Range(r) => r.next(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clusters_cover_every_root_once_and_areas_add_up() {
        let scene = crate::scene::cornell_box();
        let h = Hierarchy::new(&scene);
        assert_eq!(h.root_count(), scene.polygons.len());
        // A binary tree over R roots has R - 1 clusters.
        assert_eq!(h.clusters.len(), h.root_count() - 1);
        let top = h.node(h.top);
        assert!((top.area as f64 - scene.total_area()).abs() < 1e-4 * scene.total_area());
        let c = &h.clusters[top.children as usize];
        assert_eq!(c.roots, 0..h.root_count() as u32);
        // The polygons' roots are the ids 0..R, each once, and every cluster's roots are
        // its two children's, one range after the other.
        let mut sorted: Vec<NodeId> = (0..scene.polygons.len() as u32)
            .flat_map(|p| h.roots_of(p).to_vec())
            .collect();
        sorted.sort();
        assert_eq!(sorted, (0..h.root_count() as u32).collect::<Vec<_>>());
        let below = |id: NodeId| match h.node(id).kind {
            Kind::Patch => id..id + 1,
            Kind::Cluster => h.clusters[h.node(id).children as usize].roots.clone(),
        };
        for c in &h.clusters {
            let [a, b] = c.children.map(below);
            assert_eq!(
                (a.start, a.end, b.end),
                (c.roots.start, b.start, c.roots.end)
            );
        }
        // Projected areas: the red and green walls face each other, and the blocks' sides
        // cancel, so as much area faces +x as -x.
        assert!((c.projected[0] - c.projected[1]).abs() < 0.05 * c.projected[0]);
    }

    #[test]
    fn display_cells_show_four_alike_leaves_as_their_parent_and_tile_the_polygon() {
        // The unit square split twice in one corner: three quarter leaves and four
        // sixteenth leaves under the fourth quarter.
        let scene = crate::scene::unit_square_builder().0.build().unwrap();
        let mut h = Hierarchy::new(&scene);
        let root = h.roots_of(0)[0];
        let quarter = h.subdivide(root);
        let sixteenth = h.subdivide(quarter);
        let area = |cells: &[crate::mesh::Cell]| -> f32 {
            cells.iter().map(|c| area_of(&c.corners[..c.len])).sum()
        };
        // Alike: the sixteenths are shown as their quarter, the quarters are not merged
        // again (their children are not all leaves).
        let (cells, mut shown) = h.display_cells(1.0, |_| true);
        shown.sort();
        assert_eq!(shown, [quarter, quarter + 1, quarter + 2, quarter + 3]);
        assert!((area(&cells) - 1.0).abs() < 1e-6);
        // Not alike, or the quarter longer than the display's edge: every leaf, and with
        // a quarter of the unit edge, the three large leaves split once more.
        let leaves: Vec<NodeId> = [quarter + 1, quarter + 2, quarter + 3]
            .into_iter()
            .chain(sixteenth..sixteenth + 4)
            .collect();
        let (cells, mut shown) = h.display_cells(1.0, |_| false);
        shown.sort();
        assert_eq!(shown, leaves);
        let (cells_fine, shown_fine) = h.display_cells(0.25, |_| true);
        assert_eq!(shown_fine.len(), 3 * 4 + 4);
        for cells in [cells, cells_fine] {
            assert!((area(&cells) - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn clusters_come_before_their_children_and_area_draws_fall_in_their_roots_share() {
        // A room: roots of many sizes (walls, furniture, small objects).
        let scene = crate::scene::generate::room(2000);
        let h = Hierarchy::new(&scene);
        let mut rng = crate::form_factor::sample::Rng::for_pair(7, 0, 0);
        for c in &h.clusters {
            let id = h.node(c.children[0]).parent;
            assert!(c
                .children
                .iter()
                .all(|&k| k > id || (k as usize) < h.root_count()));
            let (lo, hi) = (
                h.area_prefix[c.roots.start as usize],
                h.area_prefix[c.roots.end as usize],
            );
            // Both ends, and draws between them: each falls in its root's share.
            let targets = [lo, hi]
                .into_iter()
                .chain((0..8).map(|_| lo + rng.next_f64() * (hi - lo)));
            for t in targets {
                let k = h.root_at_area(c.roots.clone(), t);
                assert!(c.roots.contains(&k));
                let (a, b) = (h.area_prefix[k as usize], h.area_prefix[k as usize + 1]);
                assert!(
                    a <= t && (t < b || k + 1 == c.roots.end),
                    "{t} outside {a}..{b}"
                );
            }
        }
    }

    /// The unit square and a sphere of 400 triangles (radius 1 about (0, 0, 3)), whose faces
    /// `change` may move or turn, as a scene and its hierarchy.
    fn square_and_sphere(change: impl Fn(Vec<Vec3>) -> Vec<Vec3>) -> (Scene, Hierarchy) {
        let (mut b, m) = crate::scene::unit_square_builder();
        let (mut sphere, n) = crate::scene::unit_square_builder();
        crate::scene::generate::add_sphere(&mut sphere, Vec3::new(0.0, 0.0, 3.0), 1.0, 400, n);
        for p in sphere.build().unwrap().polygons.into_iter().skip(1) {
            b.face("sphere", change(p.vertices), m);
        }
        let scene = b.build().unwrap();
        let h = Hierarchy::new(&scene);
        (scene, h)
    }

    #[test]
    fn parts_of_a_convex_surface_are_known_and_none_faces_another() {
        let (scene, h) = square_and_sphere(|v| v);
        let sphere = scene.polygons.last().unwrap().surface;
        assert_eq!(scene.surfaces.len(), 2);
        assert!(h.convex[sphere as usize]);
        // Every cluster of sphere triangles only is one convex surface with every other.
        let parts: Vec<NodeId> = (0..h.len() as NodeId)
            .filter(|&id| !h.node(id).is_patch() && h.surface(id) == Some(sphere))
            .collect();
        assert!(parts.len() > 300, "{} clusters", parts.len());
        assert!(parts.iter().all(|&a| h.on_one_convex_surface(a, parts[0])));
        let square = (0..h.root_count() as NodeId)
            .find(|&r| h.node(r).polygon == 0)
            .unwrap();
        assert!(!h.on_one_convex_surface(square, parts[0]));
        // What that claims: no two points of two triangles face each other.
        let mut rng = crate::form_factor::sample::Rng::for_pair(7, 1, 2);
        let roots = h.root_count() as u64;
        let point = |rng: &mut crate::form_factor::sample::Rng| loop {
            let r = (rng.next_u64() % roots) as NodeId;
            if h.node(r).polygon != 0 {
                return crate::form_factor::link::sample_point(&h, r, rng);
            }
        };
        for _ in 0..20_000 {
            let ((x, nx), (y, ny)) = (point(&mut rng), point(&mut rng));
            let d = y - x;
            assert!(!(d.dot(nx) > 1e-6 && -d.dot(ny) > 1e-6), "{x} {y}");
        }
    }

    #[test]
    fn a_cluster_facing_away_has_the_sphere_behind_all_its_patches() {
        // Parts of a sphere (radius 1 about (0, 0, 3)) against random spheres about it:
        // where a part is said to face away, no point of it faces any point of the sphere.
        let (scene, h) = square_and_sphere(|v| v);
        let sphere = scene.polygons.last().unwrap().surface;
        let parts: Vec<NodeId> = (0..h.len() as NodeId)
            .filter(|&id| !h.node(id).is_patch() && h.surface(id) == Some(sphere))
            .collect();
        let mut rng = crate::form_factor::sample::Rng::for_pair(3, 1, 2);
        let mut u = |a: f64, b: f64| a + (b - a) * rng.next_f64();
        let (mut away, tries) = (0, 4000);
        for k in 0..tries {
            let id = parts[k % parts.len()];
            // Near the sphere, where a loose bound would show.
            let w = DVec3::new(u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0)).normalize_or_zero();
            let centre = DVec3::new(0.0, 0.0, 3.0) + w * u(1.2, 4.0);
            let radius = u(0.0, 0.5);
            if !h.faces_away(id, centre, radius) {
                continue;
            }
            away += 1;
            let mut draws = crate::form_factor::sample::Rng::for_pair(5, k as u64, 0);
            for _ in 0..64 {
                let (x, n) = crate::form_factor::link::sample_point(&h, id, &mut draws);
                // The sphere's point farthest in front of x's plane.
                let y = centre + n * radius;
                assert!(n.dot(y - x) <= 0.0, "part {id}: {x} faces {y}");
            }
        }
        // The parts are caps: a good share of the spheres lie behind the whole of one.
        assert!(away > tries / 10, "{away} of {tries}");
        // The largest part (half the sphere, about +z) faces what lies above it.
        let half = (parts.iter().copied())
            .max_by_key(|&id| h.clusters[h.node(id).children as usize].roots.len())
            .unwrap();
        let axis = h.clusters[h.node(half).children as usize].cone.0;
        assert!(axis.z > 0.99, "{axis}");
        assert!(!h.faces_away(half, DVec3::new(0.0, 0.0, 6.0), 0.5));
    }

    #[test]
    fn a_sphere_seen_from_inside_or_dented_is_not_convex() {
        let inside = square_and_sphere(|mut v| {
            v.reverse();
            v
        });
        // One vertex (at the equator, on +x) pulled in by 2 % of the radius.
        let at = Vec3::new(1.0, 0.0, 3.0);
        let dented = square_and_sphere(|v| {
            v.into_iter()
                .map(|p| {
                    if p.distance(at) < 1e-4 {
                        at - 0.02 * Vec3::X
                    } else {
                        p
                    }
                })
                .collect()
        });
        for (scene, h) in [inside, dented] {
            assert_eq!(scene.surfaces.len(), 2);
            let sphere = scene.polygons.last().unwrap().surface;
            assert!(!h.convex[sphere as usize]);
            assert!(h.convex[scene.polygons[0].surface as usize]);
        }
    }

    #[test]
    fn flat_clusters_are_those_whose_patches_share_a_normal() {
        // A floor of 4 x 4 tiles, one of them tilted by 2 degrees, and a wall of 2 tiles.
        let (mut b, m) = crate::scene::unit_square_builder();
        let tilt = 2f32.to_radians().tan();
        for i in 0..4 {
            for j in 0..4 {
                let (x, y) = (2.0 + i as f32, j as f32);
                let dz = if (i, j) == (3, 3) { tilt } else { 0.0 };
                let v = vec![
                    Vec3::new(x, y, 0.0),
                    Vec3::new(x + 1.0, y, dz),
                    Vec3::new(x + 1.0, y + 1.0, dz),
                    Vec3::new(x, y + 1.0, 0.0),
                ];
                b.face("floor", v, m);
            }
        }
        for k in 0..2 {
            let y = k as f32;
            let v = vec![
                Vec3::new(1.5, y, 0.0),
                Vec3::new(1.5, y + 1.0, 0.0),
                Vec3::new(1.5, y + 1.0, 1.0),
                Vec3::new(1.5, y, 1.0),
            ];
            b.face("wall", v, m);
        }
        let scene = b.build().unwrap();
        let h = Hierarchy::new(&scene);
        let mut flat = 0;
        for c in &h.clusters {
            let normals: Vec<Vec3> = c.roots.clone().map(|k| h.node(k).normal).collect();
            let shared = normals.iter().all(|n| n.dot(normals[0]) >= FLAT_COS);
            assert_eq!(c.normal.is_some(), shared, "{normals:?}");
            if let Some(n) = c.normal {
                assert!(n.dot(Vec3::Z) > 0.9999 || n.dot(Vec3::X) > 0.9999, "{n}");
                flat += 1;
            }
        }
        // The unit square, 15 level tiles and the wall's pair make flat clusters below the
        // top; the tilted tile and the wall keep the top from being one.
        assert!(flat >= 4, "{flat} flat clusters");
        assert!(h.clusters[h.node(h.top).children as usize].normal.is_none());
    }

    #[test]
    fn subdivision_tiles_the_parent_and_location_finds_the_leaf() {
        let scene = crate::scene::cornell_box();
        let mut h = Hierarchy::new(&scene);
        for root in [0u32, 1] {
            let first = h.subdivide(root);
            let parent = h.node(root).clone();
            let sum: f32 = (first..first + 4).map(|c| h.node(c).area).sum();
            assert!((sum - parent.area).abs() < 1e-5 * parent.area);
            for c in first..first + 4 {
                assert_eq!(h.node(c).parent, root);
                assert!(h.node(c).normal.dot(parent.normal) > 0.999);
            }
            h.subdivide(first + 2);
            // The centroid of a grandchild locates to it.
            let target = h.node(first + 2).children + 1;
            let x = h.node(target).centre;
            assert_eq!(h.locate(parent.polygon, x), Some(target));
        }
        // A point far off the polygon is not located.
        assert_eq!(h.locate(0, Vec3::splat(10.0)), None);
    }
}
