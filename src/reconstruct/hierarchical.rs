//! Radiosity of a hierarchical solution at any point of the scene's surfaces:
//!
//! ```text
//! B(x) = E(x) + rho(x) * (H_clusters(x) + sum over the patches P containing x,
//!                          sum over links P <- S of  F(x -> S) V(x, S) B_S),
//! ```
//!
//! the links of every patch that contains `x` evaluated at `x` itself: the point-to-polygon
//! kernel for patch sources (closed form, or a Gauss rule where the source is far), the
//! point formula for cluster sources, and
//! `H_clusters` the irradiance pushed down from the clusters above, the links from patches
//! into the clusters just above `x`'s root taken at `x` (the points' model with `x`'s own
//! distance and cosine) rather than at the cluster's centre. Links found partly
//! visible cast shadow rays again from `x`, in proportion to the share `s` of the leaf's
//! irradiance the source would bring unoccluded (`ceil(n s / 0.01)` of them, from 1 to
//! `2n`, `n` the link's; none below `s = 0.001`, where the link's visibility serves), and
//! every patch source with `s > 0.1` casts `10n`, whatever its link found, unless nothing
//! meets the shaft between `x` and it. Where a solid stands on part of `x`'s leaf, every
//! source above `s = 0.001` casts rays again, whatever its link found: the link's rays
//! started on the leaf's open part, which may lie on the solid's other side. So does a
//! point whose sources' kernels, with their links' visibilities, sum above 1.05 (more than
//! the hemisphere): some of its links were found in view from their receivers but are
//! hidden from it, and it gathers again so. The four links to a split source's children are
//! taken as one link to the source where it is far (beyond three radii), seen with the
//! radiosity of the parts they see. A patch source split below the level it is taken at
//! adds how its radiosity varies about its mean `B_S`, to first order: far from `x`,
//! `grad_y K(x, c_S) . M_S` with `M_S` the first moment of its radiosity about its centre
//! `c_S`; nearer (within three radii), the same expanded about its children's centres,
//! `sum_k A_k K(x, c_k) (B_k - B_S) + grad_y K(x, c_k) . M_k`;
//! nearer still (within 1.5 radii), it is taken from its children.
//!
//! The points are the corners of the display cells: the leaves, except that four leaves
//! whose radiosities `B_k` all lie within [`ALIKE`] of their parent's, `|B_k - B_P| <= 0.05
//! max(B_P)`, and that no shadow crosses (no link of theirs or of the parent's is partly
//! visible) are shown as their parent.

use crate::form_factor::link::{self, Link};
use crate::form_factor::lobe;
use crate::form_factor::sample::Rng;
use crate::form_factor::{clear_toward, kernel, shoot};
use crate::mesh::hierarchy::{NodeId, NO_NODE};
use crate::mesh::Cell;
use crate::solve::hierarchical::{max3, HierarchicalSolution, MORE_RAYS};
use crate::visibility::Visibility;
use glam::DVec3;

/// Sources nearer the point than this many times their radius take their variation from
/// their children's radiosity and moments rather than from their own moment.
const NEAR: f64 = 3.0;

/// Sources nearer the point than this many times their radius are taken from their
/// children.
const NEAREST: f64 = 1.5;

/// A source that would bring more than [`MUCH`] of its point's leaf's irradiance unoccluded
/// casts its shadow rays again from the point, [`PENUMBRA_RAYS`] times the usual, whatever
/// its link found, unless the shaft to it is clear. A partly visible one casts rays in
/// proportion to that share, the usual number at [`SOME`], at least one and at most
/// [`MORE_RAYS`] times the usual: the variance of a sum of estimates, each weighted by its
/// share, for a given number of rays is least with the rays in proportion to the weights
/// (where each ray's own variance is alike).
/// `room-10k`, three seeds: 35 % fewer display rays for 0.3 % more error against a tight
/// solution; Cornell box, six seeds: 0.94 % to 0.95 % probe error.
const MUCH: f64 = 0.1;
const SOME: f64 = 0.01;

/// A partly visible source that would bring less than this share of its point's leaf's
/// irradiance takes its link's visibility, casting nothing (a tenth of [`SOME`], where it
/// would cast its link's number of rays). A point has about twenty such sources
/// (`room-100k`), and one ray each was a tenth of the display's rays for no measurable gain
/// (`room-10k`, three seeds, against a tight solution: 3.393 % to 3.396 % mean error;
/// Cornell box, six seeds: 0.949 % either way). At 2.5e-3 the error grew by 0.7 %.
const LITTLE: f64 = 1e-3;

/// A point whose leaf has less than this share open (a solid stands on part of it) casts
/// rays again for every source above [`LITTLE`], whatever its link found: the link's rays
/// started on the open part, which may lie on the solid's other side. Random furnaces with
/// boxes standing on the floor: the largest error fell from 52 to 39 %.
const PARTLY_COVERED: f32 = 0.999;

/// The patch sources' kernels, with the links' visibilities, cannot sum beyond the
/// hemisphere (one); a point where they sum above this takes in light from sources its
/// links found in view from their receivers but which are hidden from it (a ceiling a few
/// centimetres above a box counts the floor beyond the box), and gathers again casting its
/// own rays to every source above [`LITTLE`].
const OVERSEEN: f64 = 1.05;

/// Shadow rays, in multiples of the usual, from a point to a source that brings it much
/// light and whose shaft holds something: the point is then most likely in its penumbra,
/// where the rays' noise is what shows. Cornell box, six seeds: 5 gave 0.99 % probe error,
/// 10 gives 0.94 %, 20 0.92 % for a quarter more of the display's rays.
const PENUMBRA_RAYS: usize = 10;

/// The clusters above a point's root, up to this many times the root's radius, whose links
/// the display evaluates at the point. The push gives every root of a cluster the light of
/// the cluster's links at its centre, with the root's cosine: the light from a wall patch at
/// a floor point beside the wall falls to nothing at the wall (the patch sees it edge-on),
/// which the root's one value misses. Closed cube, against `B = E / (1 - rho)`: the worst
/// display vertex 9.5 % to 3.7 % (3.6 % reaching four times the radius; every cluster
/// above the root took seven times the links and made `room-10k` worse).
const NEAR_CLUSTERS: f32 = 2.0;

/// Four leaves whose radiosities (each channel) all lie within this fraction of their
/// parent's largest channel, and that no shadow crosses, are shown as their parent. The
/// refinement splits a receiver where a link's transfer is uncertain, which need not be
/// where its radiosity varies, and the display evaluates the solution at each cell's
/// corners: where the four came out alike, their split buys the display little. Where a
/// link of theirs or of their parent's is partly visible, a shadow's edge may run through
/// them that their means hide. Cornell box, sixteen seeds: 0.971 % probe error with every
/// leaf shown (43 k vertices), 0.959 % with these merged (19.6 k vertices); merging where
/// alike alone, 1.008 % (16 k vertices: the floor's penumbrae lost most, 1.65 % to 2.03 %,
/// against 1.57 % now), and 1.007 % at 0.03; merging parents into grandparents as well, at
/// 0.03, 1.036 % (six seeds) for as many vertices.
pub const ALIKE: f64 = 0.05;

/// The display cells of `solution`: its leaves, four shown as their parent where they are
/// alike and unshadowed (see [`ALIKE`]) and the parent's edges are no longer than
/// `max_edge`, each cell split until no edge is longer than `max_edge`; with the patch each
/// cell shows.
pub fn display_cells(solution: &HierarchicalSolution, max_edge: f32) -> (Vec<Cell>, Vec<NodeId>) {
    let h = &solution.hierarchy;
    let shadowed = |id: NodeId| {
        (solution.links_of(id).iter()).any(|l| l.visibility > 0.0 && l.visibility < 1.0)
    };
    h.display_cells(max_edge, |parent| {
        let b = solution.radiosity[parent as usize];
        let spread = ALIKE * max3(b);
        !shadowed(parent)
            && h.children(parent).all(|c| {
                let child = solution.radiosity[c as usize];
                !shadowed(c) && (0..3).all(|k| (child[k] - b[k]).abs() <= spread)
            })
    })
}

/// A point on a surface.
#[derive(Clone, Copy, Debug)]
pub struct Point {
    /// Position, m.
    pub x: DVec3,
    /// Unit front normal.
    pub normal: DVec3,
    /// Input polygon it lies on.
    pub polygon: u32,
}

/// What evaluating at a point found.
#[derive(Clone, Copy, Debug, Default)]
pub struct PointRadiosity {
    /// Radiosity, W/m^2.
    pub radiosity: [f64; 3],
    /// Sum of the patch sources' kernels with visibility.
    pub seen: f64,
    /// Sum of the patch sources' kernels without visibility.
    pub unoccluded: f64,
    /// Shadow rays cast.
    pub rays: u64,
}

/// The radiosity of `solution` at `point` (see the module documentation). Points that no
/// patch of their polygon contains get the emission alone.
pub fn radiosity_at(
    solution: &HierarchicalSolution,
    point: &Point,
    visibility: &Visibility,
    shadow_rays: usize,
    offset: f64,
    rng: &mut Rng,
) -> PointRadiosity {
    let h = &solution.hierarchy;
    let Some(leaf) = h.locate(point.polygon, point.x.as_vec3()) else {
        return PointRadiosity::default();
    };
    let open = solution.open_share(leaf);
    let material = h.node(leaf).material;
    let (rho, e) = (solution.reflectance(material), solution.exitance(material));
    let b = solution.radiosity[leaf as usize];
    let reference = (0..3)
        .filter(|&k| rho[k] > 1e-3)
        .map(|k| (b[k] - e[k]) / rho[k])
        .fold(0.0, f64::max);
    let mut gather = Gather {
        solution,
        point,
        visibility,
        shadow_rays,
        own_rays: open > 0.0 && open < PARTLY_COVERED,
        reference,
        offset,
        rng,
        targets: Vec::new(),
        out: PointRadiosity::default(),
        irradiance: [0.0; 3],
    };
    let root = gather.links_from(leaf);
    if gather.out.seen > OVERSEEN && !gather.own_rays && shadow_rays > 0 {
        let rays = gather.out.rays;
        (gather.own_rays, gather.irradiance) = (true, [0.0; 3]);
        gather.out = PointRadiosity {
            rays,
            ..Default::default()
        };
        gather.links_from(leaf);
    }
    let (mut from, h) = (solution.from_clusters(root), gather.irradiance);
    let near = near_clusters(solution, point, root);
    for k in 0..3 {
        from[k] = (from[k] + near[k]).max(0.0);
    }
    let mut out = gather.out;
    out.radiosity = std::array::from_fn(|k| e[k] + rho[k] * (h[k] + from[k]));
    out
}

/// How much more than the push gave `root` the links from patches into the clusters just
/// above it (up to [`NEAR_CLUSTERS`] times its radius) bring `point`: each link's light at
/// the point, through the source patch's own kernel there, less what the push gave the
/// root for it. (The points model from the point, scaled by the link's correction, can
/// bring more than the hemisphere near a contact: beside two touching balls, 11.8 W/m^2
/// where everything in view brings pi.) (Links between two clusters are
/// judged more strictly and carry little each; see [`crate::solve::hierarchical`].)
fn near_clusters(solution: &HierarchicalSolution, point: &Point, root: NodeId) -> [f64; 3] {
    let h = &solution.hierarchy;
    let r = h.node(root);
    let reach = NEAR_CLUSTERS * r.radius;
    let mut sum = [0.0; 3];
    let mut id = r.parent;
    while id != NO_NODE && h.node(id).radius <= reach {
        let c = h.node(id);
        let flat = h.clusters[c.children as usize].normal;
        for l in solution.links_of(id) {
            // Unknown (NaN) or hidden: nothing.
            if l.visibility.is_nan() || l.visibility <= 0.0 || !h.node(l.source).is_patch() {
                continue;
            }
            if l.factor <= 0.0 {
                continue;
            }
            // What the push gave the root: the link's factor at the cluster's centre, times
            // the root's cosine toward the source as the cluster takes it in.
            let u = link::point_coupling(h, id, l.source).direction;
            let cosine = match flat {
                Some(n) => n.dot(u).max(0.0) as f64,
                None => lobe::cosine(u, r.normal),
            };
            // At the point: the source patch's own kernel there.
            let s = h.node(l.source);
            let (corners, len) = s.corners_f64();
            let sphere = (s.centre.as_dvec3(), s.radius as f64);
            let at_point = kernel::point_to_patch(
                point.x,
                point.normal,
                &corners[..len],
                s.normal.as_dvec3(),
                sphere,
            );
            let f = l.visibility as f64 * (at_point - l.factor as f64 * cosine);
            let b = solution.radiosity[l.source as usize];
            for k in 0..3 {
                sum[k] += f * b[k];
            }
        }
        id = c.parent;
    }
    sum
}

/// The gather at one point: what it reads, and what it has summed so far.
struct Gather<'a> {
    solution: &'a HierarchicalSolution,
    point: &'a Point,
    visibility: &'a Visibility,
    shadow_rays: usize,
    /// Whether the point casts its own rays to every source above [`LITTLE`], its links'
    /// visibilities not holding at it (see [`PARTLY_COVERED`] and [`OVERSEEN`]).
    own_rays: bool,
    /// The irradiance the solver found at the point's leaf, W/m^2.
    reference: f64,
    offset: f64,
    rng: &'a mut Rng,
    targets: Vec<DVec3>,
    out: PointRadiosity,
    irradiance: [f64; 3],
}

impl Gather<'_> {
    /// Adds the irradiance of the links of `leaf` and of the patches above it; returns the
    /// topmost of them, the leaf's patch root.
    fn links_from(&mut self, leaf: NodeId) -> NodeId {
        let h = &self.solution.hierarchy;
        let (mut id, mut root) = (leaf, leaf);
        while id != NO_NODE && h.node(id).is_patch() {
            let links = self.solution.links_of(id);
            let mut k = 0;
            while k < links.len() {
                k += self.siblings(&links[k..]).unwrap_or_else(|| {
                    self.link(&links[k]);
                    1
                });
            }
            root = id;
            id = h.node(id).parent;
        }
        root
    }

    /// Adds one link's irradiance at the point.
    fn link(&mut self, l: &Link) {
        let (solution, point) = (self.solution, self.point);
        let s = solution.hierarchy.node(l.source);
        if l.visibility.is_nan() {
            return;
        }
        if s.is_patch() {
            self.patch(l.source, l.visibility);
            return;
        }
        // The link's factor, moved by how much the solver's model (the cluster seen as a
        // disk of its projected area) changes from the receiver's centre to the point. The
        // model at the centre is the factor over the link's correction. (Scaling the model
        // at the point by the correction instead is ill-conditioned where the model at the
        // centre is nearly zero, the source's patches facing away from it: inside a torus a
        // correction of 207 made a factor of 35 at a point the patches do face.)
        let h = &solution.hierarchy;
        let scaled = match l.correction() {
            Some(c) => {
                let at = link::cluster_factor_at(h, point.x, point.normal, l.source);
                l.factor as f64 + at - l.factor as f64 / c
            }
            // No model to move from the receiver's centre to the point: the link's factor.
            None => l.factor as f64,
        };
        if scaled <= 0.0 {
            return;
        }
        let w = (point.x - s.centre.as_dvec3()).normalize().as_vec3();
        let i = solution.cluster_intensity(l.source, w);
        let f = l.visibility as f64 * scaled;
        for k in 0..3 {
            self.irradiance[k] += f * i[k];
        }
    }

    /// Adds the four links that start `links` as one, from their sources' parent, when they
    /// run to all four children of one patch (as the solver leaves the links of a split
    /// source) and that parent is far enough from the point to be taken whole; returns how
    /// many links it used. Where the children's visibilities differ, the parent is seen
    /// with their mean, weighted by the links' factors, and with the radiosity of what they
    /// see, `sum_k F_k V_k B_k / sum_k F_k V_k`.
    fn siblings(&mut self, links: &[Link]) -> Option<usize> {
        let h = &self.solution.hierarchy;
        let [a, b, c, d, ..] = links else {
            return None;
        };
        // Siblings are numbered in a row: most links fail this before any node is read
        // (each a cache miss).
        if [b, c, d]
            .iter()
            .zip(1..)
            .any(|(l, i)| l.source != a.source + i)
        {
            return None;
        }
        let parent = h.node(a.source).parent;
        if parent == NO_NODE || !h.node(parent).is_patch() {
            return None;
        }
        let p = h.node(parent);
        let four = [a, b, c, d];
        // In a row from the first child, as tested above.
        let siblings = a.source == p.children && four.iter().all(|l| !l.visibility.is_nan());
        let far = self.point.x.distance(p.centre.as_dvec3()) >= NEAR * p.radius as f64;
        if !(siblings && far) {
            return None;
        }
        if four.iter().all(|l| l.visibility == a.visibility) {
            self.patch(parent, a.visibility);
            return Some(4);
        }
        // Each child's own visibility weighs its radiosity: the parent is seen with the
        // links' mean visibility and the radiosity of its parts that they see.
        let (mut f, mut fv, mut fvb) = (0.0, 0.0, [0.0; 3]);
        for l in four {
            let w = (l.factor * l.visibility) as f64;
            f += l.factor as f64;
            fv += w;
            let b = self.solution.radiosity[l.source as usize];
            for k in 0..3 {
                fvb[k] += w * b[k];
            }
        }
        let seen = (fv > 0.0).then(|| fvb.map(|x| x / fv));
        let v = if f > 0.0 {
            (fv / f) as f32
        } else {
            a.visibility
        };
        self.patch_seen(parent, v, seen);
        Some(4)
    }

    /// Adds the irradiance from patch `id`, seen with link visibility `v`. A source close
    /// to the point compared with its size is taken from its children, so that the
    /// radiosity varying across it (near a contact line) is resolved at the point.
    fn patch(&mut self, id: NodeId, v: f32) {
        self.patch_seen(id, v, None);
    }

    /// [`Gather::patch`], with the source's radiosity `seen` in place of its own where given.
    fn patch_seen(&mut self, id: NodeId, v: f32, seen: Option<[f64; 3]>) {
        let (solution, point) = (self.solution, self.point);
        let s = solution.hierarchy.node(id);
        let distance = point.x.distance(s.centre.as_dvec3()) / s.radius as f64;
        if !s.is_leaf() && distance < NEAREST {
            for c in s.children..s.children + 4 {
                self.patch(c, v);
            }
            return;
        }
        let (corners, len) = s.corners_f64();
        let corners = &corners[..len];
        let normal = s.normal.as_dvec3();
        let sphere = (s.centre.as_dvec3(), s.radius as f64);
        let f = kernel::point_to_patch(point.x, point.normal, corners, normal, sphere);
        if f <= 0.0 {
            return;
        }
        self.out.unoccluded += f;
        let b = seen.unwrap_or(solution.radiosity[id as usize]);
        // What the source would bring unoccluded, against the leaf's irradiance: where that
        // is much, the point's own rays, and more of them, decide, whatever the link's
        // found (its rays start anywhere on its receiver, and a few of them may all miss a
        // shadow's edge that the point lies in).
        let share = f * max3(b) / self.reference.max(1e-300);
        let from = (point.x, point.normal);
        let v = if share > MUCH
            && clear_toward(self.visibility, self.offset, from, (corners, normal))
        {
            // Most sources that bring much are in full view: their rays would all arrive.
            1.0
        } else if (share > MUCH || ((self.own_rays || (v > 0.0 && v < 1.0)) && share >= LITTLE))
            && self.shadow_rays > 0
        {
            let rays = if share > MUCH {
                PENUMBRA_RAYS * self.shadow_rays
            } else {
                let proportional = (self.shadow_rays as f64 * share / SOME).ceil() as usize;
                proportional.clamp(1, MORE_RAYS * self.shadow_rays)
            };
            let shot = shoot(
                self.visibility,
                self.offset,
                (point.x, point.normal),
                (corners, normal),
                rays,
                self.rng,
                &mut self.targets,
            );
            self.out.rays += shot.cast as u64;
            shot.fraction()
        } else {
            v as f64
        };
        self.out.seen += f * v;
        let variation = if s.is_leaf() {
            [0.0; 3]
        } else if distance < NEAR {
            self.children_variation(id, b)
        } else {
            let (_, g) = kernel::point_kernel(point.x, point.normal, s.centre.as_dvec3(), normal);
            solution.moment(id).map(|m| g.dot(m.as_dvec3()))
        };
        for k in 0..3 {
            self.irradiance[k] += v * (f * b[k] + variation[k]);
        }
    }

    /// What the variation of patch `id`'s radiosity about its mean `b` adds at the point,
    /// expanded about its children's centres: `sum_k A_k K(x, c_k) (B_k - b) + grad_y K(x,
    /// c_k) . M_k`, the point kernel serving for each child's share of the difference. Near
    /// a source for its size this is what its own first moment misses (the kernel bends
    /// across it), at four point kernels rather than the four polygon kernels and rays of
    /// taking it from its children. Buried children have no part in either.
    fn children_variation(&self, id: NodeId, b: [f64; 3]) -> [f64; 3] {
        let (solution, point) = (self.solution, self.point);
        let h = &solution.hierarchy;
        let normal = h.node(id).normal.as_dvec3();
        let mut sum = [0.0; 3];
        for c in h.children(id) {
            if solution.is_buried(c) {
                continue;
            }
            let child = h.node(c);
            let y = child.centre.as_dvec3();
            let (value, g) = kernel::point_kernel(point.x, point.normal, y, normal);
            let share = child.area as f64 * value;
            let (bc, m) = (solution.radiosity[c as usize], solution.moment(c));
            for k in 0..3 {
                sum[k] += share * (bc[k] - b[k]) + g.dot(m[k].as_dvec3());
            }
        }
        sum
    }
}
