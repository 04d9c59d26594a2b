//! Hierarchical radiosity (Hanrahan, Salzman and Aupperle 1991) with clustering (Smits, Arvo
//! and Greenberg 1994; Sillion 1995).
//!
//! The radiosity equation is solved on the nodes of a [`Hierarchy`]: every node gathers
//! irradiance over its links, `H_R = sum_links c_RS B_S`, a push carries each node's
//! irradiance down to the leaves (`H_leaf = sum over the node and its ancestors`), where
//! `B = E + rho H`, and a pull carries radiosity back up as area averages. Clusters keep
//! their projected power `sum B A max(0, n . w)` as a [`Lobe`] for the gather and along the
//! six axes as a bound for the oracle; the irradiance a cluster takes in is a lobe too,
//! evaluated at each patch's own normal on the way down. A flat cluster (every patch's
//! normal the same: a wall or a ceiling of many polygons) needs no expansion, and emits and
//! takes in exactly, by its one clamped cosine. Links are made by refinement from
//! the top cluster's link to itself: a link is kept where the radiosity it could misplace at
//! its receiver, relative to the receiver's own and weighted by `sqrt(A_R / A_total)`, is
//! below the link tolerance, else the receiver or the source is split. The power a link may
//! misplace is:
//!
//! - patch to patch: `rho_R B_S A_R dF_R` (the kernel's spread over the receiver),
//!   `rho_R dB_S A_S dF_S` (the source's own variation seen through the reverse kernel) and,
//!   where shadow rays find the pair partly visible, `rho_R B_S A_R F_RS` (ten times that
//!   where the edge of a solid's footprint crosses the receiver, since along a contact the
//!   shadow falls from full to none within it), so that shadow boundaries get small patches
//!   and open regions stay coarse. A link casts 4 rays, 8 where a tenth of that last term
//!   is too large and 20 where all of it is, the number fixed before any is cast, so that
//!   the estimate stays unbiased;
//! - with a cluster: the largest power the pair could carry, bounded with the gap between the
//!   bounding spheres, relative to the receiver's radiosity (a cluster's mean over its
//!   patches) where either end is a patch, and to a tenth of the scene's mean emitted
//!   radiosity between two clusters. The link's factor is scaled so that the gather
//!   carries the power a quadrature over the ends' points finds at unit radiosity
//!   ([`link::unit_power`]): the ends taken as points at their centres are off by tens of
//!   per cent where a cluster is concave or near. A link whose shadow rays drew no pair of
//!   points facing each other (two sides of a sphere), or whose quadrature found none, is
//!   dropped.
//!
//! Two parts of one convex surface (a sphere's) see nothing of each other, so they are
//! never linked, and a cluster of one convex surface has no links among its parts. (Their
//! shadow rays would find no pair of points facing each other, and the link would be
//! dropped all the same: in a room of spheres, after most of the cluster links' draws.)
//!
//! Where a solid stands on a polygon, the part of each patch under its footprint is left out:
//! it counts in no area, and a receiver's shadow rays start on its open part only (from
//! under the solid they would arrive nowhere).
//!
//! Refinement depends on B, so passes alternate: refine with the current B, solve, and
//! refine again until hardly any link changes. The final sweeps then gather each link
//! between patches from its source's children where the source is split:
//! `F_RS B_S -> sum_k F_RS_k B_k`, the same geometry with the light taken from where it
//! leaves the source and seen with each child's own visibility (what a blocker hides of a
//! source is often what it darkens). Below the level a source is gathered at, its
//! radiosity's variation is added to first order: with `M_S = int_S (B - B_S)(y - c_S) dy`
//! its first moment about its centre, pulled up from the leaves,
//!
//! ```text
//! int_S K(x, y) B(y) dy ≈ F(x -> S) B_S + grad_y K(x, c_S) . M_S,
//! ```
//!
//! for receivers at least the source's radius from its centre, where the point kernel `K`
//! is near enough to linear over it. The receiver's side is taken to first order too: a
//! link's factor and visibility are averages over the receiver, and the push hands each
//! child the irradiance of a plane across it,
//!
//! ```text
//! H_child = H_R + G_R . (c_child - c_R),   G_R = sum_links B_S (V grad F + F grad V),
//! ```
//!
//! `grad F` fitted to the kernel at the receiver's corners and, for links partly visible,
//! `grad V` to the outcomes of shadow rays at their starts: the part of a large receiver
//! nearer a source, or less hidden from it, takes more of its light.

use super::{EnergyBalance, Method, SolveError, SolveReport, SolverSettings};
use crate::form_factor::link::{self, ClusterPoints, Link, ShadowRays, UNKNOWN};
use crate::form_factor::lobe::{self, Lobe};
use crate::form_factor::sample::Rng;
use crate::form_factor::{kernel, BURIED_FRACTION};
use crate::mesh::contact::Footprints;
use crate::mesh::hierarchy::{along, axis_weights, Hierarchy, NodeId, NO_NODE};
use crate::progress::{Progress, Stage};
use crate::scene::Scene;
use crate::visibility::Visibility;
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::cell::RefCell;
use std::f64::consts::PI;
use std::time::Instant;

/// Relative residual at which the hierarchical solver stops unless told otherwise. Each
/// link is allowed an error of the link tolerance (3e-3 by default), so solving much
/// further buys nothing: against 1e-6, `room-100k` takes 20 sweeps rather than 27 (2.03
/// against 2.60 s) with a mean vertex change of 0.07 %, `room-10k`'s error against a tight
/// solution moves from 3.367/3.379/3.441 % to 3.368/3.380/3.442 % (three seeds) and the
/// Cornell box's from 0.949 % to 0.945 % (six seeds).
pub const TOLERANCE: f64 = 1e-4;

/// Shadow rays that tell how a partly visible link's visibility varies across its split
/// receiver (once, for the final links).
const VISIBILITY_SLOPE_RAYS: usize = 16;

/// Shadow rays, in multiples of the usual, for patch links that carry more than the link
/// tolerance allows, and for those that carry more than a tenth of it (see
/// [`Solver::ray_scale`]); the display takes the second as the most for a partly visible
/// source that brings a point little of its light.
const MANY_RAYS: usize = 5;
pub(crate) const MORE_RAYS: usize = 2;

/// Shadow rays, in multiples of the usual, for each child of a split source that a link is
/// gathered from.
const CHILD_RAYS: usize = 1;

/// How many times more a partly visible link weighs in the oracle when its receiver lies
/// near the edge of a solid's footprint ([`NEAR_CONTACT`]). Along a contact the blocker is
/// at zero distance, so visibility falls from full to none within the receiver, faster than
/// its average and linear slope follow; these receivers are few, so a tighter judgement
/// costs little (Cornell box, six seeds: probe error 1.06 % to 0.99 %, 8 % more links, for
/// the receivers the edge crosses; 3 gains a third of that, 30 or more no more).
const CONTACT: f64 = 10.0;

/// How far from a footprint's edge a receiver counts as near it: grown about its centre by
/// this factor, it is covered over at least [`NEAR_SHARE`] of its own area. Beside a
/// block's face the floor's view of the walls behind the block shrinks to nothing at the
/// contact, over a distance like its own; a receiver within half its size of the edge, not
/// crossed by it, still takes the average of that fall-off, and lights the face above it
/// too brightly. Cornell box, sixteen seeds: probe error 1.013 % (only the receivers the
/// edge crosses) to 0.971 %, 3 % more links (a factor of 3: 0.981 %, 6 % more; 5:
/// 1.017 %, each with no least share).
const NEAR_CONTACT: f32 = 2.0;

/// The least part of a receiver's area that footprints must cover once it is grown by
/// [`NEAR_CONTACT`] for it to count as near them: what a blocker hides from a receiver
/// goes with the blocker's size beside it, and a table leg beside a large floor patch
/// hides too little of the patch's view for its average to miss. `room-1M`: 9.91 M links
/// with no least share, 9.72 M with a twentieth (9.57 M judging only the crossed
/// receivers); Cornell box, sixteen seeds: 0.975 % and 0.971 % (a fifth: 0.984 %).
const NEAR_SHARE: f64 = 0.05;

/// Deepest quadtree level below an input polygon.
const MAX_DEPTH: u8 = 20;

/// Relative residual to which the sweeps between refinement passes solve. The oracle needs
/// B only to about a percent: a B that close moves few of its decisions, and the final solve
/// goes on from where these sweeps stop. Against 1e-3: `room-100k` 13 sweeps rather than 18
/// (solve 1.10 s against 1.43 s), its links within 0.4 %; `room-10k` against a tight
/// solution 4.456, 4.407, 4.272 % against 4.457, 4.407, 4.274 % (seeds 1 to 3); Cornell
/// box, sixteen seeds, 1.013 % against 1.016 % mean probe error.
const BETWEEN_PASSES: f64 = 1e-2;

/// Share of the links a refinement pass may change and still end the refinement: what
/// changes last are links near the threshold flipping as B settles, at no measurable gain
/// (`room-10k`: the same probe error, 18 % less time than refining until nothing changes).
/// The changes fall about tenfold a pass: at 5 % rather than 1 % the rooms stop a pass
/// sooner (`room-100k` after 3.1 %, its next pass changing 0.1 %: 0.976x the time, its
/// display vertices 0.05 % RMS apart; `room-10k` 0.007 %), the Cornell box as before.
const SETTLED: f64 = 0.05;

/// How far, relative to its radiosity, a split source's children may differ from it and
/// still be gathered from as one.
const UNIFORM: f64 = 1e-2;

/// How close two successive ratios of change must be, relatively, for the solver to
/// extrapolate.
const STEADY: f64 = 0.05;

/// The relative change below which a sweep that changes the leaves no less than the one
/// before it ends the solve: the clusters' lobes and the leaves' slopes are single
/// precision, and their rounding leaves a cycle of that size that no sweep can remove.
const ROUNDING: f64 = f32::EPSILON as f64;

/// Settings of the hierarchical solver.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HierarchicalSettings {
    /// Tolerance of a link's error: its radiosity error relative to the receiver's, weighted by the square root of the receiver's share of the area. Default 3e-3.
    pub link_tolerance: f64,
    /// Smallest patch edge, as a fraction of the scene's bounding-box diagonal. Default 1/200.
    pub min_edge: f64,
    /// Shadow rays per link; links that carry much get 2 or 5 times as many. Default 4.
    pub shadow_rays: usize,
    /// Most refinement passes. Default 8.
    pub max_passes: usize,
    /// Seed of the shadow-ray sampling. Default 1.
    pub seed: u64,
}

impl Default for HierarchicalSettings {
    fn default() -> Self {
        HierarchicalSettings {
            link_tolerance: 3e-3,
            min_edge: 1.0 / 200.0,
            shadow_rays: 4,
            max_passes: 8,
            seed: 1,
        }
    }
}

/// What the hierarchical solver built.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct HierarchyReport {
    /// Nodes (clusters and patches).
    pub nodes: usize,
    /// Clusters.
    pub clusters: usize,
    /// Unsplit patches.
    pub leaves: usize,
    /// Links.
    pub links: usize,
    /// Links with a cluster at one end or both.
    pub cluster_links: usize,
    /// Shadow rays cast while linking.
    pub rays: u64,
    /// Refinement passes.
    pub passes: usize,
    /// Footprints of solids standing on the polygons, whose covered parts are left out.
    pub footprints: usize,
    /// Bytes of nodes, links and per-node solution.
    pub bytes: u64,
    /// Time spent refining links (rays included), s.
    pub refine_seconds: f64,
}

/// A solved hierarchy: evaluates the radiosity anywhere on the scene's surfaces.
pub struct HierarchicalSolution {
    /// The nodes.
    pub hierarchy: Hierarchy,
    /// Links, sorted by receiver.
    pub links: Vec<Link>,
    /// Links of node `i`: `links[link_start[i]..link_start[i + 1]]`.
    link_start: Vec<u32>,
    /// Radiosity of every patch node (area average for inner nodes, and over the visible
    /// patches for clusters), W/m^2.
    pub radiosity: Vec<[f64; 3]>,
    /// First moment of every patch's radiosity about its centre (see [`Solver::moment`]).
    moments: Vec<[Vec3; 3]>,
    /// Area of every node that sees the scene, m^2 (0 for leaves buried under a solid).
    visible: Vec<f32>,
    /// Clusters' projected power `sum B A max(0, n . w)` as lobes, W.
    cluster_lobes: Vec<Lobe>,
    /// Irradiance each patch root receives through the clusters above it, W/m^2.
    from_clusters: Vec<[f64; 3]>,
    /// Reflectance and exitance by material.
    reflectance: Vec<[f64; 3]>,
    exitance: Vec<[f64; 3]>,
    /// Distance shadow-ray ends are lifted off their surfaces, m.
    pub ray_offset: f64,
    /// What was done.
    pub report: HierarchyReport,
}

/// The solver's working state.
struct Solver<'a> {
    h: Hierarchy,
    visibility: &'a Visibility,
    settings: &'a HierarchicalSettings,
    offset: f64,
    /// Mean emitted radiosity `B_ref = emitted power / A_total`, W/m^2.
    b_ref: f64,
    /// Total area, m^2.
    total_area: f64,
    min_area: f32,
    reflectance: Vec<[f64; 3]>,
    exitance: Vec<[f64; 3]>,
    /// Per node: radiosity (patches), mean radiosity over the visible area (clusters).
    b: Vec<[f64; 3]>,
    /// Per patch, per channel: the first moment of its radiosity about its centre,
    /// `M = int (B - B_mean)(y - c) dy` over its visible part, W m (0 for leaves, which are
    /// uniform); kept up by the pull once the final sweeps need it.
    moment: Vec<[Vec3; 3]>,
    /// The final links whose source's variation is gathered: the link's index among the
    /// links swept and [`link::moment_gradient`] (empty until the final sweeps).
    gradients: Vec<(u32, Vec3)>,
    /// Whether the pull keeps `moment` up: from the final sweeps on, which gather it.
    with_moments: bool,
    /// The final links into split patches: the link's index among the links swept and
    /// `grad (F V) / V` across the receiver (see [`Solver::gather_from_children`]; empty
    /// until the final sweeps).
    slopes: Vec<(u32, Vec3)>,
    /// Per node, per channel: the gradient of the irradiance gathered over its own links
    /// across it, W/m^3 (patches; empty until the final sweeps).
    gathered_slope: Vec<[Vec3; 3]>,
    /// Per cluster: power along the six axes, an upper bound for the oracle.
    power: Vec<[[f64; 3]; 6]>,
    /// Per cluster: projected power `sum B A max(0, n . w)` as a lobe, what is gathered.
    lobes: Vec<Lobe>,
    /// Per cluster: projected area `sum A max(0, n . w)` as a lobe, the power's at unit
    /// radiosity, which a cluster link's factor is normalised by.
    area_lobes: Vec<lobe::AreaLobe>,
    /// Per node: irradiance gathered over its own links (patches and flat clusters, whose
    /// patches share the normal it is for).
    gathered: Vec<[f64; 3]>,
    /// Per cluster that is not flat: irradiance gathered over its links, as a lobe over the
    /// receiving normal: `sum_links E max(0, n . u)`.
    binned: Vec<Lobe>,
    /// Per node: total irradiance, ancestors included (patches).
    total: Vec<[f64; 3]>,
    /// Per patch root: the part of `total` that came through clusters.
    from_clusters: Vec<[f64; 3]>,
    /// Per node: what the gather reads of it.
    places: Vec<Place>,
    /// Per node: area that sees the scene, m^2 (0 for leaves buried under an object
    /// standing on their surface), the weight of the pull.
    visible: Vec<f32>,
    /// Footprints of the solids standing on the polygons.
    footprints: Footprints,
    /// Per patch: the fraction of it that no footprint covers.
    uncovered: Vec<f32>,
    /// Per patch: whether it lies near a footprint's edge ([`Solver::near_contact`]).
    near_contact: Vec<bool>,
    /// Where the shadow rays of links with a cluster end end.
    cluster_points: RefCell<ClusterPoints>,
    rays: u64,
}

/// What the gather reads of a node, packed: the nodes themselves are three times larger, the
/// radiosity is apart from them, and the sweeps over tens of millions of links are bound by
/// memory. (Aligned to 32 bytes, so that none straddles two cache lines, it took 7 % more
/// peak memory on `room-100k` for no measurable gain.)
#[derive(Clone, Copy, Default)]
struct Place {
    centre: Vec3,
    /// Cluster slot ([`NO_NODE`] for patches).
    slot: u32,
    /// Radiosity (patches), W/m^2, as of the last pull.
    radiosity: [f32; 3],
}

/// A link to consider: new, or one from the previous pass to check again.
enum Candidate {
    New(NodeId, NodeId),
    Existing(Link),
}

/// The largest of three channels.
pub(crate) fn max3(v: [f64; 3]) -> f64 {
    v[0].max(v[1]).max(v[2])
}

fn add_scaled(acc: &mut [f64; 3], s: f64, v: [f64; 3]) {
    for c in 0..3 {
        acc[c] += s * v[c];
    }
}

impl<'a> Solver<'a> {
    fn new(
        scene: &Scene,
        visibility: &'a Visibility,
        settings: &'a HierarchicalSettings,
    ) -> Solver<'a> {
        let h = Hierarchy::new(scene);
        let reflectance: Vec<[f64; 3]> = scene
            .materials
            .iter()
            .map(|m| m.reflectance.map(|r| r as f64))
            .collect();
        let exitance: Vec<[f64; 3]> = scene
            .materials
            .iter()
            .map(|m| m.exitance().map(|e| e as f64))
            .collect();
        let emitted: f64 = scene
            .polygons
            .iter()
            .map(|p| p.area() as f64 * max3(exitance[p.material as usize]))
            .sum();
        let diagonal = scene.diagonal() as f64;
        let min_edge = settings.min_edge * diagonal;
        let (n, clusters) = (h.len(), h.clusters.len());
        let roots = h.root_count();
        let mut s = Solver {
            h,
            visibility,
            settings,
            offset: 1e-5 * diagonal,
            b_ref: emitted / scene.total_area().max(1e-300),
            total_area: scene.total_area().max(1e-300),
            min_area: (min_edge * min_edge) as f32,
            reflectance,
            exitance,
            b: vec![[0.0; 3]; n],
            moment: vec![[Vec3::ZERO; 3]; n],
            gradients: Vec::new(),
            with_moments: false,
            slopes: Vec::new(),
            gathered_slope: Vec::new(),
            power: vec![[[0.0; 3]; 6]; clusters],
            gathered: vec![[0.0; 3]; n],
            lobes: vec![Lobe::default(); clusters],
            area_lobes: Vec::new(),
            binned: vec![Lobe::default(); clusters],
            total: vec![[0.0; 3]; n],
            from_clusters: vec![[0.0; 3]; roots],
            visible: Vec::new(),
            footprints: Footprints::find(scene, 4.0 * (min_edge * min_edge)),
            uncovered: Vec::new(),
            near_contact: Vec::new(),
            places: Vec::new(),
            cluster_points: RefCell::new(ClusterPoints::new(clusters, settings.seed)),
            rays: 0,
        };
        s.uncovered = (0..s.h.len() as NodeId)
            .map(|id| s.uncovered_part(id))
            .collect();
        s.near_contact = (0..s.h.len() as NodeId)
            .map(|id| s.near_contact(id))
            .collect();
        s.visible = (s.h.nodes.iter().zip(&s.uncovered))
            .map(|(n, u)| n.area * u)
            .collect();
        // Clusters are numbered before their children: from the last, each child's lobe
        // is whole when its parent's is summed.
        let mut area_lobes = vec![lobe::AreaLobe::default(); clusters];
        for slot in (0..clusters).rev() {
            for c in s.h.clusters[slot].children {
                let child = s.h.node(c);
                if child.is_patch() {
                    lobe::add_area(&mut area_lobes[slot], child.normal, s.visible[c as usize]);
                } else {
                    let below = area_lobes[child.children as usize];
                    (0..9).for_each(|k| area_lobes[slot][k] += below[k]);
                }
            }
        }
        s.area_lobes = area_lobes;
        s
    }

    /// The factor of a link with a cluster end, such that the gather carries `power`, what
    /// the link carries at unit radiosity ([`link::unit_power`]): that power over what the gather makes
    /// of a unit factor, the receiver's area (a patch) or projected area toward the source
    /// (a cluster) times the source's projected area toward the receiver (a cluster; a
    /// patch source's factor holds its own). The gather's points model between the centres
    /// is off by tens of per cent for concave or near clusters, always the same way for a
    /// shape (inside a sphere, every patch's sum of factors was 0.92).
    fn cluster_link_factor(&self, r: NodeId, s: NodeId, u: Vec3, power: f64) -> f64 {
        let projected = |id: NodeId, w: Vec3| {
            let n = self.h.node(id);
            if n.is_patch() {
                1.0
            } else {
                let slot = n.children as usize;
                lobe::area_toward(&self.area_lobes[slot], self.h.clusters[slot].normal, w)
            }
        };
        let receiving = if self.h.node(r).is_patch() {
            self.h.node(r).area as f64
        } else {
            projected(r, u)
        };
        let unit = receiving * projected(s, -u);
        if unit <= 0.0 {
            return 0.0;
        }
        power / unit
    }

    fn rho(&self, id: NodeId) -> f64 {
        let n = self.h.node(id);
        if n.is_patch() {
            max3(self.reflectance[n.material as usize])
        } else {
            let m = self.h.clusters[n.children as usize].max_reflectance;
            m[0].max(m[1]).max(m[2]) as f64
        }
    }

    /// Whether a link that may misplace `power` (W) at receiver `r` is too coarse: the
    /// radiosity error `power / A_R`, relative to the receiver's own radiosity (a cluster's
    /// mean over its patches; at least a
    /// tenth of the scene's mean emitted radiosity `B_ref`, so that black or unlit
    /// receivers stay finite), weighted by `sqrt(A_R / A_total)`, above the link
    /// tolerance. Relative, because dark regions are looked at as closely as bright ones;
    /// the weight is what minimises the area-integrated squared error for a given number of
    /// links (plain power, `A_R`, lets small receivers be badly wrong; plain radiosity,
    /// `A_R^0`, spends links on them).
    fn too_large(&self, power: f64, r: NodeId) -> bool {
        self.too_large_against(power, r, max3(self.b[r as usize]))
    }

    /// [`Solver::too_large`] with the receiver's radiosity taken as `own`, W/m^2.
    fn too_large_against(&self, power: f64, r: NodeId, own: f64) -> bool {
        let level = own.max(0.1 * self.b_ref);
        let area = (self.h.node(r).area as f64).max(1e-300);
        power / area / level * (area / self.total_area).sqrt() > self.settings.link_tolerance
    }

    /// How much more a partly visible link into `r` weighs: [`CONTACT`] near a footprint's
    /// edge, 1 elsewhere.
    fn contact(&self, r: NodeId) -> f64 {
        if self.near_contact[r as usize] {
            CONTACT
        } else {
            1.0
        }
    }

    /// Whether patch `id` is not wholly covered and lies near a footprint's edge: crossed by
    /// it, or, grown about its centre by [`NEAR_CONTACT`], covered over at least
    /// [`NEAR_SHARE`] of its own area.
    fn near_contact(&self, id: NodeId) -> bool {
        let n = self.h.node(id);
        let u = self.uncovered[id as usize];
        if !n.is_patch() || u <= 0.0 {
            return false;
        }
        if u < 1.0 {
            return true;
        }
        let grown = n.corners.map(|p| n.centre + NEAR_CONTACT * (p - n.centre));
        // The grown patch's area is NEAR_CONTACT^2 times the patch's.
        let covered = self.footprints.covered(n.polygon, &grown[..n.len as usize]);
        covered * (NEAR_CONTACT * NEAR_CONTACT) as f64 >= NEAR_SHARE
    }

    /// The fraction of patch `id` that no footprint covers (1 for clusters).
    fn uncovered_part(&self, id: NodeId) -> f32 {
        let n = self.h.node(id);
        if !n.is_patch() {
            return 1.0;
        }
        let corners = &n.corners[..n.len as usize];
        1.0 - self.footprints.covered(n.polygon, corners) as f32
    }

    fn can_split(&self, id: NodeId) -> bool {
        let n = self.h.node(id);
        !n.is_patch() || (n.area > self.min_area && n.depth < MAX_DEPTH)
    }

    /// Splits unsplit patch `id` in four; the children start from its values.
    fn subdivide(&mut self, id: NodeId) {
        let first = self.h.subdivide(id);
        let parent = self.b[id as usize];
        for c in first..first + 4 {
            self.b.push(parent);
            self.moment.push([Vec3::ZERO; 3]);
            self.gathered.push([0.0; 3]);
            self.total.push([0.0; 3]);
            let u = self.uncovered_part(c);
            self.uncovered.push(u);
            self.visible.push(self.h.node(c).area * u);
            let near = self.near_contact(c);
            self.near_contact.push(near);
        }
        debug_assert_eq!(first as usize + 4, self.b.len());
    }

    /// Splits `node` (the receiver when `receiver` is true) of the link r <- s, pushing the
    /// links to its children; false when it cannot be split.
    fn split(&mut self, r: NodeId, s: NodeId, receiver: bool, stack: &mut Vec<Candidate>) -> bool {
        let id = if receiver { r } else { s };
        if !self.can_split(id) {
            return false;
        }
        if !self.h.has_children(id) {
            self.subdivide(id);
        }
        for c in self.h.children(id) {
            stack.push(if receiver {
                Candidate::New(c, s)
            } else {
                Candidate::New(r, c)
            });
        }
        true
    }

    /// Splits one end of the link r <- s, the receiver first when `receiver_first`, the
    /// other end when that one cannot be split; false when neither can.
    fn split_either(
        &mut self,
        r: NodeId,
        s: NodeId,
        receiver_first: bool,
        stack: &mut Vec<Candidate>,
    ) -> bool {
        self.split(r, s, receiver_first, stack) || self.split(r, s, !receiver_first, stack)
    }

    /// How far the irradiance at the receiver's centroid from a split source differs when
    /// gathered from the source's children rather than from its average:
    /// `max_c |sum_k F(x_R -> S_k) B_k - F(x_R -> S) B_S|` (0 for an unsplit source). The
    /// kernel is additive, so the two agree exactly where B is uniform.
    fn source_variation(&self, r: NodeId, s: NodeId, factor: f64) -> f64 {
        let sn = self.h.node(s);
        if sn.is_leaf() {
            return 0.0;
        }
        let rn = self.h.node(r);
        let (x, n) = (rn.centre.as_dvec3(), rn.normal.as_dvec3());
        let mut split = [0.0; 3];
        for k in self.h.children(s) {
            let c = self.h.node(k);
            let (corners, len) = c.corners_f64();
            let f = kernel::point_to_polygon(x, n, &corners[..len], c.normal.as_dvec3());
            add_scaled(&mut split, f, self.b[k as usize]);
        }
        let whole = self.b[s as usize];
        (0..3)
            .map(|c| (split[c] - factor * whole[c]).abs())
            .fold(0.0, f64::max)
    }

    /// An upper bound of [`Solver::source_variation`] without kernels: with `F_k` the
    /// kernels of the children at the centroid, `|sum_k F_k B_k - f B_S| <= F_c max_k |B_k -
    /// B_S| + |F_c - f| B_S`, where `F_c = sum_k F_k` is the centroid's kernel, within half the
    /// receiver's `spread` of the link's factor `f`.
    fn variation_bound(&self, s: NodeId, factor: f64, spread: f64) -> f64 {
        if self.h.node(s).is_leaf() {
            return 0.0;
        }
        let whole = self.b[s as usize];
        let differs = self
            .h
            .children(s)
            .map(|k| {
                let b = self.b[k as usize];
                (0..3).map(|c| (b[c] - whole[c]).abs()).fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        (factor + 0.5 * spread) * differs + 0.5 * spread * max3(whole)
    }

    /// How many times the usual shadow rays a patch link that carries `transfer` (W) into
    /// `r` gets: [`MANY_RAYS`] where that alone is too large, so that a partial occlusion
    /// a few rays would miss splits it, [`MORE_RAYS`] where a tenth of it is, 1 elsewhere.
    /// Decided before any ray is cast: casting more only where the first few agree, and
    /// keeping the second estimate, is biased toward what stops the casting. With 4 rays,
    /// then 16 where those agree, a link of visibility `V` is found `V - V (1 - V) (V^3 -
    /// (1 - V)^3)` on average, 7 % low at 0.9: mostly visible links lose light.
    fn ray_scale(&self, transfer: f64, r: NodeId) -> usize {
        if self.too_large(transfer, r) {
            MANY_RAYS
        } else if self.too_large(10.0 * transfer, r) {
            MORE_RAYS
        } else {
            1
        }
    }

    /// Visibility from `scale` times the shadow rays of a link, as seen from the part of the
    /// receiver that no footprint covers: rays from under a solid standing on the receiver
    /// would arrive nowhere, and where most of it is covered, all of a few rays would start
    /// there and find a link that the open part sees wholly hidden.
    fn estimate_visibility(&mut self, r: NodeId, s: NodeId, scale: usize) -> f32 {
        // Links that carry much are mostly in full view: where nothing meets the hull of
        // their ends, all their rays would arrive.
        if scale >= MANY_RAYS && link::clear_between(&self.h, r, s, self.visibility, self.offset) {
            return 1.0;
        }
        let mut rng = Rng::for_pair(self.settings.seed ^ scale as u64, r as u64, s as u64);
        let rays = scale * self.settings.shadow_rays.max(1);
        let (v, cast) = self.with_shadow_rays(r, |h, shadow| {
            link::visibility(h, r, s, rays, &mut rng, shadow)
        });
        self.rays += cast as u64;
        v
    }

    /// [`link::visibility_slope`] of a link from [`VISIBILITY_SLOPE_RAYS`] rays.
    fn visibility_slope(&mut self, r: NodeId, s: NodeId) -> Option<DVec3> {
        let mut rng = Rng::for_pair(self.settings.seed ^ 0x736c_6f70, r as u64, s as u64);
        let (slope, cast) = self.with_shadow_rays(r, |h, shadow| {
            link::visibility_slope(h, r, s, VISIBILITY_SLOPE_RAYS, &mut rng, shadow)
        });
        self.rays += cast as u64;
        slope
    }

    /// Calls `f` with the shadow rays of links into receiver `r`: they start on its part
    /// that no footprint covers.
    fn with_shadow_rays<T>(&self, r: NodeId, f: impl FnOnce(&Hierarchy, &ShadowRays) -> T) -> T {
        let polygon = self.h.node(r).polygon;
        let footprints = &self.footprints;
        let partly_covered = self.uncovered[r as usize] < 1.0 && self.h.node(r).is_patch();
        let open = |x: DVec3| !partly_covered || !footprints.covers(polygon, x);
        let shadow = ShadowRays {
            caster: self.visibility,
            offset: self.offset,
            open: &open,
            cluster_points: &self.cluster_points,
        };
        f(&self.h, &shadow)
    }

    /// The six-axis bound of a cluster source's projected power toward the weights.
    fn cluster_bound(&self, s: NodeId, weights: &[f32; 6]) -> [f64; 3] {
        along(&self.power[self.h.node(s).children as usize], weights)
    }

    /// Decides one candidate: keeps it in `out`, drops it, or splits it onto `stack`.
    /// Returns whether anything changed (a split, or a visibility estimated).
    fn consider(&mut self, c: Candidate, stack: &mut Vec<Candidate>, out: &mut Vec<Link>) -> bool {
        let (r, s, old) = match c {
            Candidate::New(r, s) => (r, s, None),
            Candidate::Existing(l) => (l.receiver, l.source, Some(l)),
        };
        if r == s {
            // A cluster's light among its own children; a planar patch, or a cluster of one
            // convex surface, sees nothing of itself.
            if !self.h.node(r).is_patch() && !self.h.on_one_convex_surface(r, r) {
                let kids: Vec<NodeId> = self.h.children(r).collect();
                for &a in &kids {
                    for &b in &kids {
                        stack.push(Candidate::New(a, b));
                    }
                }
                return true;
            }
            return false;
        }
        if self.h.on_one_convex_surface(r, s) {
            return old.is_some();
        }
        let (rn, sn) = (self.h.node(r).clone(), self.h.node(s).clone());
        let rho = self.rho(r);
        if rn.is_patch() && sn.is_patch() {
            if rn.polygon == sn.polygon {
                return false;
            }
            let (area_r, area_s) = (rn.area, sn.area);
            let (factor, spread_r) = match old {
                Some(l) => (l.factor, l.spread),
                None => {
                    let e = link::patch_estimate(&self.h, r, s);
                    (e.factor as f32, (area_r as f64 * e.spread) as f32)
                }
            };
            if factor == 0.0 && spread_r == 0.0 {
                // Neither end sees the other.
                return old.is_some();
            }
            let bs = max3(self.b[s as usize]);
            let e_r = rho * bs * spread_r as f64;
            // The source's variation costs four kernels; a bound from its children's
            // radiosity alone settles most links without them.
            let bound = self.variation_bound(s, factor as f64, spread_r as f64 / area_r as f64);
            let e_s = if self.too_large(e_r.max(rho * area_r as f64 * bound), r) {
                rho * area_r as f64 * self.source_variation(r, s, factor as f64)
            } else {
                0.0
            };
            if self.too_large(e_r.max(e_s), r) {
                let receiver_first = e_r >= e_s;
                if self.split_either(r, s, receiver_first, stack) {
                    return true;
                }
            }
            let mut visibility = old.map_or(UNKNOWN, |l| l.visibility);
            let mut changed = false;
            let transfer = rho * bs * area_r as f64 * factor as f64;
            if visibility.is_nan() && bs > 0.0 {
                visibility = self.estimate_visibility(r, s, self.ray_scale(transfer, r));
                changed = true;
            }
            if visibility > 0.0 && visibility < 1.0 && self.too_large(self.contact(r) * transfer, r)
            {
                let receiver_first = area_r >= area_s;
                if self.split_either(r, s, receiver_first, stack) {
                    return true;
                }
            }
            out.push(Link {
                receiver: r,
                source: s,
                factor,
                visibility,
                spread: spread_r,
            });
            return changed || old.is_none();
        }

        // A cluster at one end or both: points at a distance.
        let g = link::point_coupling(&self.h, r, s);
        let larger_first = rn.radius >= sn.radius;
        if g.gap <= 0.0 {
            return self.split_either(r, s, larger_first, stack);
        }
        // A cluster whose patches all have the other end behind their planes sees none of
        // it, and nor do its parts: neither the link nor any below it carries light.
        let (rc, sc) = (rn.centre.as_dvec3(), sn.centre.as_dvec3());
        if self.h.faces_away(r, sc, sn.radius as f64) || self.h.faces_away(s, rc, rn.radius as f64)
        {
            return old.is_some();
        }
        let toward_s = link::widened_weights(g.direction, g.spread);
        let toward_r = link::widened_weights(-g.direction, g.spread);
        let projected_r = link::projected_area(&self.h, r, g.direction, &toward_s) as f64;
        let intensity = if sn.is_patch() {
            let a = sn.area * (-sn.normal.dot(g.direction) + g.spread).clamp(0.0, 1.0);
            max3(self.b[s as usize]) * a as f64
        } else {
            max3(self.cluster_bound(s, &toward_r))
        };
        let facing_r = !rn.is_patch() || rn.normal.dot(g.direction) + g.spread > 0.0;
        let facing_s = !sn.is_patch() || -sn.normal.dot(g.direction) + g.spread > 0.0;
        if !(facing_r && facing_s) || projected_r == 0.0 {
            return old.is_some();
        }
        let bound = rho * projected_r * intensity / (PI * g.gap * g.gap);
        // A cluster receiver is judged against its own mean radiosity, as a patch is, where
        // the source is a patch. Between two clusters it stays judged against a tenth of the
        // scene's mean: a non-flat source's order-two lobe is 2 to 5 % off, and links that
        // carry much of it put the closed cube's furnace 1.5 % high (against 0.14 %).
        let too_large = if rn.is_patch() || sn.is_patch() {
            self.too_large(bound, r)
        } else {
            self.too_large_against(bound, r, 0.0)
        };
        if too_large && self.split_either(r, s, larger_first, stack) {
            return true;
        }
        let mut visibility = old.map_or(UNKNOWN, |l| l.visibility);
        let mut changed = old.is_none();
        if visibility.is_nan() && intensity > 0.0 {
            visibility = self.estimate_visibility(r, s, 1);
            changed = true;
        }
        if visibility == 0.0 {
            return true;
        }
        // The factor only for links kept: most that are dropped are pairs whose rays found
        // no facing points. Until the links settle, the points model between the centres;
        // then the quadrature ([`Solver::finish_cluster_factors`]).
        let (factor, correction) = match old {
            Some(l) => (l.factor, l.spread),
            None => (link::cluster_factor(&self.h, r, s, &g) as f32, 1.0),
        };
        out.push(Link {
            receiver: r,
            source: s,
            factor,
            visibility,
            spread: correction,
        });
        changed
    }

    /// One refinement pass over `links` (or from the top when empty); returns the new links
    /// and how many decisions changed something.
    fn refine(&mut self, links: Vec<Link>) -> (Vec<Link>, usize) {
        let mut out = Vec::with_capacity(links.len() + links.len() / 4);
        let mut changes = 0;
        let mut stack: Vec<Candidate> = if links.is_empty() {
            vec![Candidate::New(self.h.top, self.h.top)]
        } else {
            links.into_iter().map(Candidate::Existing).collect()
        };
        // Receivers found within the tolerance, by how many links they held then: links
        // are only added to a receiver within a pass, so one that holds as many holds the
        // same ones and need not be checked again.
        let mut passed = vec![0u32; self.h.nodes.len()];
        loop {
            while let Some(c) = stack.pop() {
                changes += self.consider(c, &mut stack, &mut out) as usize;
            }
            let split = self.split_accumulated(&mut out, &mut stack, &mut passed);
            if split == 0 {
                break;
            }
            changes += split;
        }
        (out, changes)
    }

    /// Splits the patch receivers whose links, each within the tolerance, err together
    /// beyond it, moving their links onto the children (`stack`); returns how many
    /// receivers were split. A link's error at a point of its receiver is its factor
    /// there less its average, and at one point the links' errors often share a sign: a
    /// receiver beside a fan of slivers holds a thousand links, each too small to split,
    /// whose factors at one end of it sum to half again their average. The bound (the sum
    /// of the links' spreads) spares most receivers the five kernels a link the signed
    /// sum at the rule's points costs.
    fn split_accumulated(
        &mut self,
        links: &mut Vec<Link>,
        stack: &mut Vec<Candidate>,
        passed: &mut Vec<u32>,
    ) -> usize {
        let patches =
            |l: &Link| self.h.node(l.receiver).is_patch() && self.h.node(l.source).is_patch();
        let mut order: Vec<u32> = (0..links.len() as u32)
            .filter(|&k| patches(&links[k as usize]))
            .collect();
        order.sort_unstable_by_key(|&k| links[k as usize].receiver);
        let mut moved = vec![false; links.len()];
        let mut split = 0;
        let mut at = 0;
        while at < order.len() {
            let r = links[order[at] as usize].receiver;
            let end = at + order[at..].partition_point(|&k| links[k as usize].receiver == r);
            let group = &order[at..end];
            at = end;
            if passed.get(r as usize) == Some(&(group.len() as u32))
                || group.len() < 2
                || !self.can_split(r)
            {
                continue;
            }
            if passed.len() < self.h.nodes.len() {
                passed.resize(self.h.nodes.len(), 0);
            }
            passed[r as usize] = group.len() as u32;
            let rho = self.rho(r);
            let bound: f64 = (group.iter())
                .map(|&k| {
                    let l = &links[k as usize];
                    rho * max3(self.b[l.source as usize])
                        * (l.spread * l.visibility.max(0.0)) as f64
                })
                .sum();
            if !self.too_large(bound, r) {
                continue;
            }
            let mut sums = [[0.0f64; 3]; 5];
            let mut len = 5;
            for &k in group {
                let l = &links[k as usize];
                let (d, n) = link::point_deviations(&self.h, r, l.source);
                len = n;
                let (v, b) = (l.visibility.max(0.0) as f64, self.b[l.source as usize]);
                for (sum, dk) in sums.iter_mut().zip(&d[..n]) {
                    for c in 0..3 {
                        sum[c] += v * dk * b[c];
                    }
                }
            }
            let worst = (sums[..len].iter().flatten())
                .map(|x| x.abs())
                .fold(0.0, f64::max);
            let area = self.h.node(r).area as f64;
            if !self.too_large(rho * area * worst, r) {
                continue;
            }
            passed[r as usize] = 0;
            for &k in group {
                let l = links[k as usize];
                if self.split(r, l.source, true, stack) {
                    moved[k as usize] = true;
                }
            }
            split += 1;
        }
        if split > 0 {
            let mut k = 0;
            links.retain(|_| {
                k += 1;
                !moved[k - 1]
            });
        }
        split
    }

    /// Gives every settled link with a cluster end the factor of
    /// [`Solver::cluster_link_factor`], and the ratio of it to the points model between the
    /// ends' centres, by which the display moves the model to its points
    /// ([`Link::correction`]); drops those whose quadrature finds no pair of points facing.
    /// Done once the refinement has settled: a link made in one pass may be split in the
    /// next, and the quadrature is what a cluster link costs most (`room-100k`: 0.84 M
    /// cluster links, 1.1 s).
    fn finish_cluster_factors(&mut self, links: &mut Vec<Link>) {
        // Links between the same two nodes, either way, carry the same power at unit
        // radiosity (`A_R F_RS = A_S F_SR`): one quadrature serves both, and reciprocity
        // holds exactly. It is taken with a patch end, if any, as the receiver.
        let pair = |l: &Link| (l.receiver.min(l.source), l.receiver.max(l.source));
        let mut order: Vec<u32> = (0..links.len() as u32)
            .filter(|&k| {
                let l = &links[k as usize];
                !(self.h.node(l.receiver).is_patch() && self.h.node(l.source).is_patch())
            })
            .collect();
        order.sort_unstable_by_key(|&k| pair(&links[k as usize]));
        let mut groups = Vec::new();
        let mut at = 0;
        while at < order.len() {
            let (a, b) = pair(&links[order[at] as usize]);
            let end = at + order[at..].partition_point(|&k| pair(&links[k as usize]) == (a, b));
            let (r, s) = if self.h.node(b).is_patch() {
                (b, a)
            } else {
                (a, b)
            };
            groups.push((at, end, r, s));
            at = end;
        }
        // The quadratures are most of the cost, and independent once the points are drawn.
        let powers: Vec<f64> = {
            let mut points = self.cluster_points.borrow_mut();
            for &(_, _, r, s) in &groups {
                points.draw(&self.h, r);
                points.draw(&self.h, s);
            }
            let (h, points) = (&self.h, &*points);
            (groups.par_iter())
                .map(|&(_, _, r, s)| link::unit_power(h, r, s, points))
                .collect()
        };
        let mut keep = vec![true; links.len()];
        for (&(at, end, _, _), &power) in groups.iter().zip(&powers) {
            for &k in &order[at..end] {
                let l = &mut links[k as usize];
                let g = link::point_coupling(&self.h, l.receiver, l.source);
                let factor = self.cluster_link_factor(l.receiver, l.source, g.direction, power);
                if factor <= 0.0 {
                    keep[k as usize] = false;
                    continue;
                }
                let model = link::cluster_factor(&self.h, l.receiver, l.source, &g);
                l.factor = factor as f32;
                l.spread = if model > 0.0 {
                    (factor / model) as f32
                } else {
                    link::NO_MODEL
                };
            }
        }
        let mut k = 0;
        links.retain(|_| {
            k += 1;
            keep[k - 1]
        });
    }

    /// Estimates the visibility of links that carry power but have none yet.
    fn finish_visibility(&mut self, links: &mut [Link]) {
        for k in 0..links.len() {
            let l = links[k];
            if l.visibility.is_nan() {
                links[k].visibility = self.estimate_visibility(l.receiver, l.source, 1);
            }
        }
    }

    /// Replaces every link between patches whose source is split by links to the source's
    /// children: `F(R -> S) B_S` becomes `sum_k F(R -> S_k) B_k`
    /// (the kernel is additive over the source, so the geometry is unchanged). The source's
    /// average hides how its radiosity varies, and the part of it nearest the receiver is
    /// often the part the receiver itself lights (a wall by the ceiling, a floor by a
    /// block), so gathering from the average loses light at every bounce. The refinement
    /// judges this variation from the children at a few points; taking them anyway, once
    /// the links are settled, costs twenty kernels and sixteen rays a link. Sources with a
    /// buried child stay whole (the link's visibility already counts the covered part as
    /// unseen), and so do sources whose children are all within [`UNIFORM`] of them. The
    /// children's links keep their parent's spread and its place in the order, and cast
    /// their own shadow rays ([`CHILD_RAYS`]): the part of a source that a blocker hides is
    /// often the part it darkens. Returns the links and, for those into a split receiver,
    /// their slopes across it with their indices: `grad (F V) / V = grad F + (F / V) grad
    /// V`, the kernel's ([`link::receiver_slope`], from the same kernels where the source's
    /// children are taken) and, for links partly visible, the visibility's
    /// ([`link::visibility_slope`]).
    fn gather_from_children(&mut self, links: Vec<Link>) -> (Vec<Link>, Vec<(u32, Vec3)>) {
        let mut out = Vec::with_capacity(links.len() * 2);
        let mut slopes = Vec::new();
        let mut keep = |out: &mut Vec<Link>, l: Link, slope: Option<DVec3>| {
            if let Some(g) = slope {
                slopes.push((out.len() as u32, g.as_vec3()));
            }
            out.push(l);
        };
        for l in links {
            let (rn, sn) = (self.h.node(l.receiver), self.h.node(l.source));
            let split = rn.is_patch()
                && sn.is_patch()
                && !sn.is_leaf()
                && !l.visibility.is_nan()
                && self
                    .h
                    .children(l.source)
                    .all(|k| self.visible[k as usize] > 0.0)
                && self.children_differ(l.source);
            let v = l.visibility as f64;
            let partly = v > 0.0 && v < 1.0 && rn.is_patch() && sn.is_patch() && !rn.is_leaf();
            let seen = if partly {
                self.visibility_slope(l.receiver, l.source)
            } else {
                None
            };
            // However noisy the rays' plane fit (and `f / v` is large where a sliver of the
            // source shows), a link's irradiance carried linearly across its receiver
            // stays non-negative: `|grad (F V)| <= F V / r`, and the slope kept is
            // `grad (F V) / V`.
            let radius = self.h.node(l.receiver).radius as f64;
            let with_seen = |slope: Option<DVec3>, f: f64| {
                let slope = match seen {
                    Some(g) => slope.map(|k| k + g * (f / v)),
                    None => slope,
                };
                slope.map(|g| g.clamp_length_max(f / radius))
            };
            if !split {
                let slope = link::receiver_slope(&self.h, l.receiver, l.source);
                keep(&mut out, l, with_seen(slope, l.factor as f64));
                continue;
            }
            let factors = link::factors(&self.h, l.receiver, self.h.children(l.source));
            // A hull that holds nothing holds nothing between the receiver and any part of
            // the source: one test in place of four children's rays.
            let clear = l.visibility == 1.0
                && link::clear_between(&self.h, l.receiver, l.source, self.visibility, self.offset);
            for (k, (f, slope)) in self.h.children(l.source).zip(factors) {
                // The parts of a source hidden from the receiver are often those the
                // blocker darkens (the floor under a table, seen from the ceiling): the
                // parent's visibility with each child's radiosity would count that
                // darkness twice. Every child casts, whatever its parent found: casting
                // only where that was partial would bias the links toward 0 and 1.
                let visibility = if clear {
                    1.0
                } else {
                    self.estimate_visibility(l.receiver, k, CHILD_RAYS)
                };
                let child = Link {
                    source: k,
                    factor: f as f32,
                    visibility,
                    ..l
                };
                keep(&mut out, child, with_seen(slope, f));
            }
        }
        (out, slopes)
    }

    /// Whether some child of `s` differs from it by more than [`UNIFORM`] of its radiosity,
    /// so that gathering from the children could change what a link carries.
    fn children_differ(&self, s: NodeId) -> bool {
        let whole = self.b[s as usize];
        let level = UNIFORM * max3(whole);
        self.h.children(s).any(|k| {
            let b = self.b[k as usize];
            (0..3).any(|c| (b[c] - whole[c]).abs() > level)
        })
    }

    /// Irradiance over every link from the current radiosity: `gathered` for patches,
    /// `binned` for clusters.
    fn gather(&mut self, links: &[Link]) {
        self.gathered.iter_mut().for_each(|g| *g = [0.0; 3]);
        self.binned.iter_mut().for_each(|g| *g = Lobe::default());
        if self.places.len() != self.h.len() {
            self.places = (self.h.nodes.iter())
                .map(|n| Place {
                    centre: n.centre,
                    slot: if n.is_patch() { NO_NODE } else { n.children },
                    ..Place::default()
                })
                .collect();
        }
        for (p, b) in self.places.iter_mut().zip(&self.b) {
            p.radiosity = b.map(|x| x as f32);
        }
        for l in links {
            let c = l.coupling() as f64;
            if c == 0.0 {
                continue;
            }
            let (r, s) = (
                &self.places[l.receiver as usize],
                &self.places[l.source as usize],
            );
            let (rc, r_slot, sc, s_slot) = (r.centre, r.slot, s.centre, s.slot);
            // Only a cluster end needs the direction between the ends.
            let u = || (sc - rc).normalize_or_zero();
            let i = if s_slot == NO_NODE {
                s.radiosity.map(|x| x as f64)
            } else {
                let s = s_slot as usize;
                lobe::toward(&self.lobes[s], self.h.clusters[s].normal, -u())
            };
            if r_slot == NO_NODE {
                add_scaled(&mut self.gathered[l.receiver as usize], c, i);
            } else if let Some(n) = self.h.clusters[r_slot as usize].normal {
                // A flat cluster takes in its patches' own irradiance, exactly.
                let cosine = c * n.dot(u()).max(0.0) as f64;
                add_scaled(&mut self.gathered[l.receiver as usize], cosine, i);
            } else {
                lobe::add_cosine(&mut self.binned[r_slot as usize], u(), i.map(|x| c * x));
            }
        }
    }

    /// How the final links' irradiance varies across their receivers: `B_S grad (F V)` per
    /// channel (the source's variation aside).
    fn gather_slopes(&mut self, links: &[Link]) {
        if self.slopes.is_empty() {
            return;
        }
        self.gathered_slope.resize(self.h.len(), [Vec3::ZERO; 3]);
        self.gathered_slope.fill([Vec3::ZERO; 3]);
        for &(k, g) in &self.slopes {
            let l = &links[k as usize];
            let (b, v) = (self.b[l.source as usize], l.visibility);
            let slope = &mut self.gathered_slope[l.receiver as usize];
            for c in 0..3 {
                slope[c] += g * (v * b[c] as f32);
            }
        }
    }

    /// What the final links' sources' variation adds: `V grad_y K . M_S` per channel.
    fn gather_variation(&mut self, links: &[Link]) {
        for &(k, g) in &self.gradients {
            let l = &links[k as usize];
            let (m, v) = (&self.moment[l.source as usize], l.visibility);
            let i = std::array::from_fn(|c| (v * g.dot(m[c])) as f64);
            add_scaled(&mut self.gathered[l.receiver as usize], 1.0, i);
        }
    }

    /// Push: carries irradiance down to every patch (`total`). Lobes gathered by clusters
    /// are evaluated at each patch root's normal, or once at a flat cluster's, whose
    /// irradiance then comes down as `down` with its own. Within a polygon, `slope` is the
    /// gradient of what comes down from the ancestors: each child takes the irradiance at
    /// its centre.
    fn push(&mut self, id: NodeId, down: [f64; 3], slope: [Vec3; 3], bins: Lobe) {
        let n = self.h.node(id);
        if n.is_patch() {
            let mut slope = slope;
            if let Some(own) = self.gathered_slope.get(id as usize) {
                for c in 0..3 {
                    slope[c] += own[c];
                }
            }
            let mut total = self.gathered[id as usize];
            if n.depth == 0 {
                let mut from = lobe::eval(&bins, n.normal);
                add_scaled(&mut from, 1.0, down);
                self.from_clusters[id as usize] = from;
                add_scaled(&mut total, 1.0, from);
            } else {
                add_scaled(&mut total, 1.0, down);
            }
            self.total[id as usize] = total;
            if n.children != NO_NODE {
                let (first, centre) = (n.children, n.centre);
                for c in first..first + 4 {
                    let d = self.h.node(c).centre - centre;
                    // Irradiance is never negative, however steep the plane.
                    let down =
                        std::array::from_fn(|k| (total[k] + slope[k].dot(d) as f64).max(0.0));
                    self.push(c, down, slope, Lobe::default());
                }
            }
        } else {
            let slot = n.children as usize;
            let mut bins = bins;
            lobe::add(&mut bins, &self.binned[slot], 1.0);
            let mut down = down;
            if let Some(normal) = self.h.clusters[slot].normal {
                add_scaled(&mut down, 1.0, lobe::eval(&bins, normal));
                add_scaled(&mut down, 1.0, self.gathered[id as usize]);
                bins = Lobe::default();
            }
            for c in self.h.clusters[slot].children {
                self.push(c, down, [Vec3::ZERO; 3], bins);
            }
        }
    }

    /// Pull: leaves take `B = E + rho H`, moved `x` times their change further when `leaves`
    /// is `Some(x)` (left as they are when `None`), inner patches the
    /// average of their children over the visible area, clusters the sum of their
    /// children's six-axis power and lobes, and their mean radiosity (what the oracle judges
    /// a cluster receiver against). Returns the area-weighted squared
    /// change and squared value of the leaves' radiosity.
    fn pull(&mut self, id: NodeId, leaves: Option<f64>) -> (f64, f64) {
        let n = self.h.node(id);
        if n.is_patch() {
            let (area, first, material) = (n.area as f64, n.children, n.material as usize);
            if first == NO_NODE {
                let Some(x) = leaves else {
                    return (0.0, 0.0);
                };
                let (rho, e) = (self.reflectance[material], self.exitance[material]);
                let h = self.total[id as usize];
                let old = self.b[id as usize];
                // B >= E whatever the extrapolation: the irradiance is never negative.
                let new: [f64; 3] = std::array::from_fn(|c| {
                    let jacobi = e[c] + rho[c] * h[c];
                    (jacobi + x * (jacobi - old[c])).max(e[c])
                });
                self.b[id as usize] = new;
                let change: f64 = (0..3).map(|c| (new[c] - old[c]).powi(2)).sum();
                let value: f64 = new.iter().map(|x| x * x).sum();
                return (area * change, area * value);
            }
            let (mut change, mut value) = (0.0, 0.0);
            // The average over the visible part: a buried child neither emits nor reflects.
            let (mut sum, mut plain) = ([0.0; 3], [0.0; 3]);
            for c in first..first + 4 {
                let (dc, dv) = self.pull(c, leaves);
                change += dc;
                value += dv;
                add_scaled(
                    &mut sum,
                    self.visible[c as usize] as f64,
                    self.b[c as usize],
                );
                add_scaled(&mut plain, self.h.node(c).area as f64, self.b[c as usize]);
            }
            let visible = self.visible[id as usize] as f64;
            self.b[id as usize] = if visible > 0.0 {
                sum.map(|x| x / visible)
            } else {
                plain.map(|x| x / area.max(1e-300))
            };
            if self.with_moments {
                self.moment[id as usize] = self.moment_of_children(id);
            }
            (change, value)
        } else {
            let slot = n.children as usize;
            let (mut change, mut value) = (0.0, 0.0);
            let mut power = [[0.0; 3]; 6];
            let mut lobe = Lobe::default();
            let (mut sum, mut visible) = ([0.0; 3], 0.0);
            for c in self.h.clusters[slot].children {
                let (dc, dv) = self.pull(c, leaves);
                change += dc;
                value += dv;
                let a = self.visible[c as usize] as f64;
                add_scaled(&mut sum, a, self.b[c as usize]);
                visible += a;
                let child = self.h.node(c);
                if child.is_patch() {
                    let w = axis_weights(child.normal);
                    let (b, a) = (self.b[c as usize], self.visible[c as usize]);
                    for k in 0..6 {
                        add_scaled(&mut power[k], (a * w[k]) as f64, b);
                    }
                    lobe::add_cosine(&mut lobe, child.normal, b.map(|x| x * a as f64));
                } else {
                    let p = self.power[child.children as usize];
                    for k in 0..6 {
                        add_scaled(&mut power[k], 1.0, p[k]);
                    }
                    lobe::add(&mut lobe, &self.lobes[child.children as usize], 1.0);
                }
            }
            self.power[slot] = power;
            self.lobes[slot] = lobe;
            self.b[id as usize] = sum.map(|x| x / visible.max(1e-300));
            (change, value)
        }
    }

    /// The first moment of patch `id`'s radiosity about its centre from its children's, by
    /// the parallel-axis rule `M = sum_k M_k + A_k (B_k - B)(c_k - c)`. A buried child,
    /// which emits nothing and whose link visibility already counts it as unseen, adds
    /// nothing.
    fn moment_of_children(&self, id: NodeId) -> [Vec3; 3] {
        let n = self.h.node(id);
        let (centre, mean) = (n.centre, self.b[id as usize]);
        let mut moment = [Vec3::ZERO; 3];
        for c in self.h.children(id) {
            if self.visible[c as usize] == 0.0 {
                continue;
            }
            let child = self.h.node(c);
            let offset = (child.centre - centre) * child.area;
            let b = self.b[c as usize];
            for k in 0..3 {
                moment[k] += self.moment[c as usize][k] + offset * (b[k] - mean[k]) as f32;
            }
        }
        moment
    }

    /// Marks the buried leaves: those that see less than [`BURIED_FRACTION`] of what their
    /// patch links would show them unoccluded. Sets `visible` for every node.
    fn mark_buried(&mut self, links: &[Link]) {
        let mut own = vec![(0.0f64, 0.0f64); self.h.len()];
        for l in links {
            if self.h.node(l.source).is_patch() && self.h.node(l.receiver).is_patch() {
                let seen = if l.visibility.is_nan() {
                    1.0
                } else {
                    l.visibility
                };
                let o = &mut own[l.receiver as usize];
                o.0 += (l.factor * seen) as f64;
                o.1 += l.factor as f64;
            }
        }
        self.mark_below(self.h.top, (0.0, 0.0), &own);
    }

    fn mark_below(&mut self, id: NodeId, above: (f64, f64), own: &[(f64, f64)]) -> f32 {
        let n = self.h.node(id);
        let visible = if n.is_patch() {
            let o = own[id as usize];
            let sums = (above.0 + o.0, above.1 + o.1);
            if n.children == NO_NODE {
                if sums.0 < BURIED_FRACTION * sums.1 {
                    0.0
                } else {
                    n.area * self.uncovered[id as usize]
                }
            } else {
                let first = n.children;
                (first..first + 4)
                    .map(|c| self.mark_below(c, sums, own))
                    .sum()
            }
        } else {
            let kids = self.h.clusters[n.children as usize].children;
            kids.iter()
                .map(|&c| self.mark_below(c, (0.0, 0.0), own))
                .sum()
        };
        self.visible[id as usize] = visible;
        visible
    }

    /// The irradiance every patch takes in over `links` from the current radiosity
    /// (`total`): the gather, its first-order terms, and the push.
    fn irradiance(&mut self, links: &[Link]) {
        self.gather(links);
        self.gather_variation(links);
        self.gather_slopes(links);
        self.push(self.h.top, [0.0; 3], [Vec3::ZERO; 3], Lobe::default());
    }

    /// One Jacobi sweep, its leaves moved `extrapolate` times their change further; returns
    /// the relative change of the leaves' radiosity.
    fn sweep(&mut self, links: &[Link], extrapolate: f64) -> f64 {
        self.irradiance(links);
        let (change, value) = self.pull(self.h.top, Some(extrapolate));
        if value > 0.0 {
            (change / value).sqrt()
        } else {
            change.sqrt()
        }
    }

    /// Sweeps until the relative change falls below `tolerance`. Once the change has shrunk
    /// by the same ratio `q` twice running, the error is one mode decaying as `q^k`, and the
    /// next sweep jumps to its limit (Aitken's extrapolation): each leaf moves `q / (1 - q)`
    /// times its change further. Such a sweep does not count toward convergence. Where
    /// several modes decay at once the jump excites the others; a jump after which the sweep
    /// changes the leaves more than the sweep before it did has not paid, and the solver
    /// stops jumping (else, in a furnace of crossing boxes, each jump grew the change by
    /// half again and the sweeps diverged). Below [`ROUNDING`] a sweep that changes the
    /// leaves no less than the one before has met the rounding floor, and ends the solve.
    fn solve(
        &mut self,
        links: &[Link],
        tolerance: f64,
        max_iterations: usize,
        history: &mut Vec<f64>,
    ) -> Result<usize, SolveError> {
        let first = history.len();
        let mut jumps = true;
        while history.len() - first < max_iterations {
            let recent = &history[first..];
            let before = recent.last().copied().unwrap_or(f64::INFINITY);
            let extrapolate = match recent {
                [.., a, b, c] if jumps && *a > 0.0 && *b > 0.0 => {
                    let (q1, q2) = (b / a, c / b);
                    if (q1 - q2).abs() < STEADY * q2 && q2 < 0.95 {
                        q2 / (1.0 - q2)
                    } else {
                        0.0
                    }
                }
                _ => 0.0,
            };
            let r = self.sweep(links, extrapolate);
            history.push(r);
            let r = if extrapolate > 0.0 {
                let after = self.sweep(links, 0.0);
                history.push(after);
                jumps = after < before;
                after
            } else {
                r
            };
            if r < tolerance || (r < ROUNDING && r >= before) {
                return Ok(history.len() - first);
            }
        }
        Err(SolveError::NotConverged {
            method: Method::Hierarchical,
            iterations: max_iterations,
            residual: *history.last().unwrap_or(&f64::NAN),
            tolerance,
        })
    }

    /// Power emitted, absorbed and escaped at the leaves. Links carry light from sources to
    /// receivers, so what escapes is what leaves the surfaces and arrives at none of them,
    /// `sum A B - sum A H`: light that leaves the scene, or in a closed one the links' net
    /// error. (The dense solver's `sum A_i B_i (1 - sum_j F_ij)` counts the same light from
    /// the receivers' side, which here would rest on the emitters' own links: they reflect
    /// nothing, so the oracle leaves those coarse.) The balance is then the radiosity
    /// equation's residual at the leaves.
    fn energy(&self) -> EnergyBalance {
        let mut e = EnergyBalance::default();
        for id in self.h.leaves() {
            let n = self.h.node(id);
            let (rho, ex) = (
                self.reflectance[n.material as usize],
                self.exitance[n.material as usize],
            );
            let (a, b, h) = (
                self.visible[id as usize] as f64,
                self.b[id as usize],
                self.total[id as usize],
            );
            for c in 0..3 {
                e.emitted[c] += a * ex[c];
                e.leaving[c] += a * b[c];
                e.absorbed[c] += a * (1.0 - rho[c]) * h[c];
                e.escaped[c] += a * (b[c] - h[c]);
            }
        }
        e.with_imbalance()
    }

    /// For each material, the share of the light its leaves send out at unit radiosity
    /// that the links deliver to some receiver: `sum A H` over all leaves with `B = 1` on
    /// the material's leaves and 0 on the others, over their `sum A`. In a closed scene
    /// every ray from a surface arrives at another, so each share is one but for the links'
    /// error and the light that a one-sided polygon's back takes in. (The escaped light of
    /// [`Solver::energy`] is the shortfall of the same sums at the solution's radiosity,
    /// every material at once.) `NaN` for a material on no leaf. The solver's state is as
    /// it was afterwards.
    #[cfg(test)]
    fn delivered(&mut self, links: &[Link]) -> Vec<f64> {
        let (b, total, from_clusters) = (
            self.b.clone(),
            self.total.clone(),
            self.from_clusters.clone(),
        );
        let leaves: Vec<NodeId> = self.h.leaves().collect();
        let top = self.h.top;
        let shares = (0..self.reflectance.len() as u32)
            .map(|m| {
                for &id in &leaves {
                    let lit = self.h.node(id).material == m;
                    self.b[id as usize] = [if lit { 1.0 } else { 0.0 }; 3];
                }
                self.pull(top, None);
                self.irradiance(links);
                let (mut sent, mut received) = (0.0, 0.0);
                for &id in &leaves {
                    let a = self.visible[id as usize] as f64;
                    sent += a * self.b[id as usize][0];
                    received += a * self.total[id as usize][0];
                }
                received / sent
            })
            .collect();
        (self.b, self.total, self.from_clusters) = (b, total, from_clusters);
        self.pull(top, None);
        shares
    }
}

/// Rays [`check_solvable`] casts to find whether light leaves a scene.
const LEAK_RAYS: usize = 4096;

/// Fails when in some channel every polygon reflects all it receives and no ray leaving a
/// polygon's front escapes the scene: no light is then absorbed or lost, `rho F` has
/// spectral radius 1 and the system has no solution. This is the dense solver's test on
/// the rows of `rho F` made with rays, since the links' sums are estimates (within a few
/// tenths of a percent of one in a closed scene, either side). A scene that lets a share
/// `f` of its light escape keeps all [`LEAK_RAYS`] rays with probability
/// `(1 - f)^4096`, 2 % at `f = 1e-3`, where the sweeps would take some 10^4 iterations.
fn check_solvable(scene: &Scene, visibility: &Visibility, seed: u64) -> Result<(), SolveError> {
    let reflects_all = |c: usize| {
        (scene.polygons.iter()).all(|p| scene.material_of(p).reflectance[c] >= 1.0 - 1e-5)
    };
    let Some(channel) = (0..3).find(|&c| reflects_all(c)) else {
        return Ok(());
    };
    // Triangles of the polygons' fans, drawn in proportion to their area.
    let triangles: Vec<([DVec3; 3], f64)> = crate::pipeline::scene_triangles(scene)
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| v.as_dvec3());
            ([a, b, c], 0.5 * (b - a).cross(c - a).length())
        })
        .collect();
    let normals: Vec<DVec3> = (triangles.iter())
        .map(|([a, b, c], _)| (b - a).cross(c - a).normalize_or_zero())
        .collect();
    let shares = super::escape::share_escaping(&triangles, &normals, visibility, LEAK_RAYS, seed);
    if shares.is_some_and(|(escaped, _)| escaped > 0) {
        return Ok(());
    }
    Err(SolveError::NoSolution {
        channel,
        elements: scene.polygons.len(),
    })
}

/// Solves a scene hierarchically.
pub fn solve(
    scene: &Scene,
    visibility: &Visibility,
    settings: &HierarchicalSettings,
    solver: &SolverSettings,
    progress: &Progress,
) -> Result<(HierarchicalSolution, SolveReport), SolveError> {
    let (solution, report, ()) =
        solve_then(scene, visibility, settings, solver, progress, |_, _| ())?;
    Ok((solution, report))
}

/// [`solve`], calling `check` with the solver and its final links once it has converged.
fn solve_then<T>(
    scene: &Scene,
    visibility: &Visibility,
    settings: &HierarchicalSettings,
    solver: &SolverSettings,
    progress: &Progress,
    check: impl FnOnce(&mut Solver, &[Link]) -> T,
) -> Result<(HierarchicalSolution, SolveReport, T), SolveError> {
    let start = Instant::now();
    let tolerance = solver.checked_tolerance(Method::Hierarchical)?;
    if !(settings.link_tolerance > 0.0 && settings.min_edge > 0.0) {
        return Err(SolveError::Settings(format!(
            "link tolerance {} and smallest edge {} must be positive",
            settings.link_tolerance, settings.min_edge
        )));
    }
    check_solvable(scene, visibility, settings.seed)?;
    let mut s = Solver::new(scene, visibility, settings);
    let mut history = Vec::new();
    let mut iterations = 0;
    let mut refine_seconds = 0.0;
    progress.start(Stage::Solve, settings.max_passes as u64);
    // B = E to begin with: the first links are made for direct light.
    let top = s.h.top;
    s.push(top, [0.0; 3], [Vec3::ZERO; 3], Lobe::default());
    s.pull(top, Some(0.0));
    let t = Instant::now();
    let (mut links, _) = s.refine(Vec::new());
    s.mark_buried(&links);
    refine_seconds += t.elapsed().as_secs_f64();
    let coarse = tolerance.max(BETWEEN_PASSES);
    let mut passes = 1;
    // With no links, nothing sees anything: B stays E, and each pass would refine again from
    // the top to find the same.
    while !links.is_empty() && passes < settings.max_passes {
        let sweeps = s.solve(&links, coarse, solver.max_iterations, &mut history)?;
        iterations += sweeps;
        progress.advance(Stage::Solve, passes as u64);
        let t = Instant::now();
        let (next, changes) = s.refine(links);
        links = next;
        s.mark_buried(&links);
        refine_seconds += t.elapsed().as_secs_f64();
        tracing::debug!(
            pass = passes,
            sweeps,
            links = links.len(),
            changes,
            "refined"
        );
        // A pass that changes hardly anything settles the links and is not counted.
        if changes as f64 <= SETTLED * links.len() as f64 {
            break;
        }
        passes += 1;
    }
    let t = Instant::now();
    s.finish_visibility(&mut links);
    let t_factors = Instant::now();
    s.finish_cluster_factors(&mut links);
    tracing::debug!(
        seconds = t_factors.elapsed().as_secs_f64(),
        links = links.len(),
        "cluster factors"
    );
    // Sorted by receiver (as the solution keeps them), the final sweeps write the
    // irradiance in order; a split source's children take its place.
    links.sort_unstable_by_key(|l| (l.receiver, l.source));
    (links, s.slopes) = s.gather_from_children(links);
    refine_seconds += t.elapsed().as_secs_f64();
    s.gradients = (links.iter().enumerate())
        .filter_map(|(k, l)| {
            let g = link::moment_gradient(&s.h, l.receiver, l.source)?;
            Some((k as u32, g.as_vec3()))
        })
        .collect();
    s.with_moments = true;
    s.pull(s.h.top, None);
    iterations += s.solve(&links, tolerance, solver.max_iterations, &mut history)?;
    progress.finish(Stage::Solve);
    let energy = s.energy();
    let checked = check(&mut s, &links);

    let mut link_start = vec![0u32; s.h.len() + 1];
    for l in &links {
        link_start[l.receiver as usize + 1] += 1;
    }
    for k in 0..s.h.len() {
        link_start[k + 1] += link_start[k];
    }
    let cluster_links = links
        .iter()
        .filter(|l| !(s.h.node(l.receiver).is_patch() && s.h.node(l.source).is_patch()))
        .count();
    let bytes = s.h.bytes()
        + (links.capacity() * std::mem::size_of::<Link>()) as u64
        + (s.b.capacity() * 24 * 3) as u64
        + (s.moment.capacity() * std::mem::size_of::<[Vec3; 3]>()) as u64
        + (s.visible.capacity() * std::mem::size_of::<f32>()) as u64
        + (s.gradients.capacity() * std::mem::size_of::<(u32, Vec3)>()) as u64
        + (s.slopes.capacity() * std::mem::size_of::<(u32, Vec3)>()) as u64
        + (s.gathered_slope.capacity() * std::mem::size_of::<[Vec3; 3]>()) as u64
        + (s.power.capacity() * std::mem::size_of::<[[f64; 3]; 6]>()) as u64
        + (s.lobes.capacity() * std::mem::size_of::<Lobe>() * 2) as u64
        + s.cluster_points.borrow().bytes();
    let report = HierarchyReport {
        nodes: s.h.len(),
        clusters: s.h.clusters.len(),
        leaves: s.h.leaves().count(),
        links: links.len(),
        cluster_links,
        rays: s.rays,
        passes,
        footprints: s.footprints.count(),
        bytes,
        refine_seconds,
    };
    let residual = *history.last().unwrap_or(&0.0);
    let solve_report = SolveReport {
        method: Method::Hierarchical,
        iterations,
        residual_history: history,
        residual,
        ambient: [0.0; 3],
        energy,
        seconds: start.elapsed().as_secs_f64(),
    };
    let solution = HierarchicalSolution {
        hierarchy: s.h,
        links,
        link_start,
        radiosity: s.b,
        moments: s.moment,
        visible: s.visible,
        cluster_lobes: s.lobes,
        from_clusters: s.from_clusters,
        reflectance: s.reflectance,
        exitance: s.exitance,
        ray_offset: s.offset,
        report,
    };
    Ok((solution, solve_report, checked))
}

impl HierarchicalSolution {
    /// Links whose receiver is `id`.
    pub fn links_of(&self, id: NodeId) -> &[Link] {
        &self.links
            [self.link_start[id as usize] as usize..self.link_start[id as usize + 1] as usize]
    }

    /// A cluster's projected power `sum B A max(0, n . w)` toward the unit direction `w`, W.
    pub fn cluster_intensity(&self, id: NodeId, w: Vec3) -> [f64; 3] {
        let slot = self.hierarchy.node(id).children as usize;
        let normal = self.hierarchy.clusters[slot].normal;
        lobe::toward(&self.cluster_lobes[slot], normal, w)
    }

    /// The first moment of patch `id`'s radiosity about its centre, per channel,
    /// `int (B - B_mean)(y - c) dy`, W m: how it varies below the node, to first order (zero
    /// for leaves).
    pub fn moment(&self, id: NodeId) -> [Vec3; 3] {
        self.moments[id as usize]
    }

    /// Whether patch `id` lies wholly under a solid standing on its surface, so that it
    /// neither emits nor reflects: the part its parent's radiosity and moment leave out.
    pub fn is_buried(&self, id: NodeId) -> bool {
        self.visible[id as usize] == 0.0
    }

    /// The share of patch `id` that sees the scene: 0 under a solid standing on its
    /// surface, below 1 where such a solid's footprint covers part of it.
    pub fn open_share(&self, id: NodeId) -> f32 {
        self.visible[id as usize] / self.hierarchy.node(id).area.max(f32::MIN_POSITIVE)
    }

    /// Irradiance a patch root receives through the clusters above it, W/m^2.
    pub fn from_clusters(&self, root: NodeId) -> [f64; 3] {
        self.from_clusters[root as usize]
    }

    /// Reflectance of a material.
    pub fn reflectance(&self, material: u32) -> [f64; 3] {
        self.reflectance[material as usize]
    }

    /// Emitted exitance of a material, W/m^2.
    pub fn exitance(&self, material: u32) -> [f64; 3] {
        self.exitance[material as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::form_factor::sample;
    use crate::scene::generate;

    /// A generated room of about `triangles` triangles, solved at the default settings,
    /// with what `check` finds in the converged solver.
    fn solved_room<T>(
        triangles: usize,
        check: impl FnOnce(&mut Solver, &[Link]) -> T,
    ) -> (Scene, HierarchicalSolution, T) {
        let scene = generate::room(triangles);
        let soup = crate::pipeline::scene_triangles(&scene);
        let visibility =
            Visibility::new(&soup, crate::visibility::Backend::Auto).expect("a ray caster");
        let (solution, _, found) = solve_then(
            &scene,
            &visibility,
            &HierarchicalSettings::default(),
            &SolverSettings::default(),
            &Progress::none(),
            check,
        )
        .expect("the room solves");
        (scene, solution, found)
    }

    #[test]
    fn the_light_of_every_material_arrives_somewhere_in_the_closed_room() {
        let (scene, _, shares) = solved_room(10_000, |s, links| s.delivered(links));
        for (m, share) in scene.materials.iter().zip(&shares) {
            // Measured, seed 1: walls and ceiling 0.983 (the ceiling behind the light
            // panels sends its light into their black backs, 1.6 % of that material's
            // area), floor 0.993, wood 0.964, light 1.000, the spheres' four paints 0.974
            // to 1.031 (their mean 1.008). With the cluster links' factors from the points
            // model between their centres (and a correction from their parts) the paints
            // delivered 0.944 to 0.976, all low; the quadrature over kept points is
            // unbiased, and its error is the points' (sixteen a cluster). A cluster tree
            // that kept each sphere whole (split by the surface area heuristic) delivered
            // 0.84 to 0.95 of the paints' light, most of it lost on the way to the walls
            // through clusters that hold spheres and a table, whose shadow rays leave
            // mostly from the table: weighing each ray by the radiosity where it leaves
            // brought that back to 0.91 to 0.99.
            assert!(
                (0.95..1.05).contains(share),
                "{} delivers {share} of its light: {shares:?}",
                m.name
            );
        }
    }

    #[test]
    fn receivers_within_half_their_size_of_a_footprint_are_near_it() {
        // The Cornell box's floor, split four times (cells of about 3.5 cm), around the
        // blocks' footprints.
        let scene = crate::scene::cornell_box();
        let soup = crate::pipeline::scene_triangles(&scene);
        let visibility =
            Visibility::new(&soup, crate::visibility::Backend::Auto).expect("a ray caster");
        let settings = HierarchicalSettings::default();
        let mut s = Solver::new(&scene, &visibility, &settings);
        let floor = (0..s.h.root_count() as NodeId)
            .find(|&r| s.uncovered[r as usize] < 1.0)
            .expect("the floor holds footprints");
        let mut cells = vec![floor];
        for _ in 0..4 {
            let mut next = Vec::new();
            for id in cells {
                s.subdivide(id);
                next.extend(s.h.children(id));
            }
            cells = next;
        }
        let (mut crossed, mut beside, mut far) = (0, 0, 0);
        for &id in &cells {
            let n = s.h.node(id).clone();
            let u = s.uncovered[id as usize];
            // Points of the cell grown twice about its centre, on a 32 x 32 grid.
            let grown: Vec<DVec3> = (n.corners[..n.len as usize].iter())
                .map(|&p| (n.centre + 2.0 * (p - n.centre)).as_dvec3())
                .collect();
            // The footprints' part of the grown cell, over the cell's own area (the grid
            // is good to about an eighth of it).
            let share = (0..32 * 32)
                .filter(|&k| {
                    let (a, b) = ((k % 32) as f64 / 31.0, (k / 32) as f64 / 31.0);
                    let x = sample::map_to_element(&grown, a, b);
                    s.footprints.covers(n.polygon, x)
                })
                .count() as f64
                * 4.0
                / 1024.0;
            let touched = share >= NEAR_SHARE + 0.2;
            let near = s.near_contact[id as usize];
            if u > 0.0 && u < 1.0 {
                assert!(near, "cell {id} is crossed by a footprint's edge");
                crossed += 1;
            } else if u == 1.0 && touched {
                assert!(
                    near,
                    "cell {id} lies within half its size of a footprint ({share})"
                );
                beside += 1;
            } else if u == 1.0 && !near {
                far += 1;
            } else {
                // Wholly covered cells are near nothing; open ones the grid cannot tell
                // may be near or not.
                assert!(u == 1.0 || !near, "cell {id}: covered, yet near");
            }
        }
        // Measured: 47 crossed, 12 beside, 164 far of 256.
        assert!(
            crossed > 20 && beside > 10 && far > 100,
            "{crossed} {beside} {far}"
        );
    }

    #[test]
    fn cluster_links_carry_the_ratio_of_their_factor_to_the_points_model() {
        // The display scales its points' model by the correction a link keeps: it must be
        // the ratio of the link's factor to the model between the ends' centres.
        let (_, solution, ()) = solved_room(1_000, |_, _| ());
        let h = &solution.hierarchy;
        let (mut with_clusters, mut corrected) = (0, 0);
        for l in &solution.links {
            if h.node(l.receiver).is_patch() && h.node(l.source).is_patch() {
                continue;
            }
            with_clusters += 1;
            let c = l.correction();
            assert!(l.factor > 0.0, "{l:?} carries nothing");
            let Some(c) = c else {
                continue;
            };
            assert!(c.is_finite() && c > 0.0, "{l:?}");
            corrected += usize::from(c != 1.0);
            let g = link::point_coupling(h, l.receiver, l.source);
            let model = link::cluster_factor(h, l.receiver, l.source, &g) * c;
            assert!(
                (l.factor as f64 - model).abs() <= 1e-6 * model.max(1e-30),
                "{l:?}: {model}"
            );
        }
        // Measured: 26.8 k of the 41.8 k links with a cluster end are corrected.
        assert!(
            corrected * 2 > with_clusters,
            "{corrected} of {with_clusters}"
        );
    }
}
