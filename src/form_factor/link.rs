//! Links: the transfer between two nodes of the hierarchy that hierarchical radiosity
//! gathers over, `H_R += c_RS * B_S`, with its error estimate.
//!
//! Between two patches the coupling is the form factor from the receiver to the source,
//! `F_RS ≈ F(x_R -> S) * V_RS`, with the closed-form point-to-polygon kernel averaged over
//! the receiver's centroid and corners and `V_RS ≈ sum_i K_i v_i / sum_i K_i` the
//! visibility from shadow rays between random points of the two, each weighted by the
//! point kernel `K_i` between its ends (the visibility that multiplies the kernel's
//! integral, not the one averaged over the source's area; see
//! [`super::Shot::fraction`]). The kernel's spread over the receiver's corners bounds how
//! far the receiver's irradiance varies over it. A cluster end's rays end on a few points
//! drawn once per cluster ([`ClusterPoints`]).
//!
//! Where a cluster takes part, surfaces are far enough apart to be treated as points: the
//! irradiance at a patch of normal `n` from a cluster `S` in direction `w` at distance `d` is
//! `I_S(w) (n . -w) / (d^2 + A_p / pi)`, with `pi I_S(w) = sum_k B_k A_k max(0, n_k . w)`
//! and `A_p` the source's projected area (a disk rather than a point, so that the factor
//! stays below one as clusters come close). `I_S` is estimated by
//! a [`super::lobe::Lobe`] and bounded by the six-axis weights of
//! [`crate::mesh::hierarchy`]. The transfer is bounded with the
//! distance between the nodes' bounding spheres and directions widened by their angular
//! size, so a cluster link is only accepted where the whole power it could carry is small.
//! The points' model is the gather's; what a link carries at unit radiosity is found by
//! quadrature over the ends' points ([`unit_power`]), and its factor scaled to match: a
//! cluster's centre lies off its surfaces, and a concave cluster is not a disk.

use super::kernel;
use super::sample::{self, Rng};
use crate::mesh::hierarchy::{axis_weights, Hierarchy, Node, NodeId};
use crate::visibility::shaft::Shaft;
use crate::visibility::Visibility;
use glam::{DVec3, Vec3};
use std::cell::RefCell;
use std::f64::consts::PI;
use std::ops::Range;

/// Visibility not estimated yet (the link carried no power when it was made).
pub const UNKNOWN: f32 = f32::NAN;

/// A link: the receiver gathers from the source.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    /// Receiving node.
    pub receiver: NodeId,
    /// Source node.
    pub source: NodeId,
    /// Coupling without visibility: the form factor `F(x_R -> S)` between patches; for
    /// cluster links the geometric factor described in the module documentation.
    pub factor: f32,
    /// Fraction of shadow rays that arrived, or [`UNKNOWN`].
    pub visibility: f32,
    /// Patches: receiver area times the kernel's spread over the receiver, m^2. Links with
    /// a cluster end: the ratio of `factor` to the points model ([`Link::correction`]), or
    /// [`NO_MODEL`].
    pub spread: f32,
}

/// The correction of a cluster link whose points model between the ends' centres is zero
/// (the receiver's or the source's patch faces away from the other's centre) while some of
/// the ends' points face each other.
pub const NO_MODEL: f32 = -1.0;

impl Link {
    /// Links with a cluster end: the ratio of `factor` to the points model between the
    /// ends' centres ([`cluster_factor`]), by which the display scales the model at its
    /// points; `None` where that model is zero, so that the link's factor holds for the
    /// whole receiver.
    pub fn correction(&self) -> Option<f64> {
        (self.spread != NO_MODEL).then_some(self.spread as f64)
    }

    /// The coupling with visibility (0 while visibility is unknown).
    pub fn coupling(&self) -> f32 {
        if self.visibility.is_nan() {
            0.0
        } else {
            self.factor * self.visibility
        }
    }
}

/// The kernel between two patches: the factor averaged over the receiver and its spread
/// (which also samples the receiver's point nearest a smaller source within reach).
#[derive(Clone, Copy, Debug)]
pub struct PatchEstimate {
    /// `F(x -> S)` averaged over the receiver: the mean of the centroid's value and the
    /// corners' mean (midpoint and trapezoid rules, whose errors have opposite signs for
    /// the convex rise of the kernel toward a shared edge).
    pub factor: f64,
    /// Largest minus smallest `F(x -> S)` over the receiver's centroid and corners.
    pub spread: f64,
}

/// Where the kernel is averaged over a receiver: its centroid, then its corners each a
/// hair inside (a corner on the source's plane, where a block stands on the floor, sees
/// nothing of it, while every point just inside sees half the sky).
fn receiver_points(h: &Hierarchy, r: NodeId) -> ([DVec3; 5], usize) {
    let rn = h.node(r);
    let (rc, rl) = rn.corners_f64();
    let centre = rn.centre.as_dvec3();
    let mut points = [centre; 5];
    for (q, &p) in points[1..].iter_mut().zip(&rc[..rl]) {
        *q = p + (centre - p) * 1e-2;
    }
    (points, rl + 1)
}

/// `F(x -> S)` at each receiver point; returns the factor (see [`PatchEstimate::factor`]).
fn kernels(h: &Hierarchy, r: NodeId, s: NodeId, points: &[DVec3], out: &mut [f64; 5]) -> f64 {
    let (rn, sn) = (h.node(r), h.node(s));
    let (sc, sl) = sn.corners_f64();
    let (rnorm, snorm) = (rn.normal.as_dvec3(), sn.normal.as_dvec3());
    let sphere = (sn.centre.as_dvec3(), sn.radius as f64);
    for (f, &p) in out.iter_mut().zip(points) {
        *f = kernel::point_to_patch(p, rnorm, &sc[..sl], snorm, sphere);
    }
    let corners = &out[1..points.len()];
    0.5 * (out[0] + corners.iter().sum::<f64>() / corners.len() as f64)
}

/// The receiver-averaged factor of each of `sources` (see [`PatchEstimate::factor`]) and
/// its slope across the receiver (see [`receiver_slope`]), the receiver's points placed
/// once: what the links to a split source's children take.
pub fn factors(
    h: &Hierarchy,
    r: NodeId,
    sources: impl Iterator<Item = NodeId>,
) -> Vec<(f64, Option<DVec3>)> {
    let (points, len) = receiver_points(h, r);
    let (normal, split) = (h.node(r).normal.as_dvec3(), !h.node(r).is_leaf());
    let mut values = [0.0; 5];
    sources
        .map(|s| {
            let factor = kernels(h, r, s, &points[..len], &mut values);
            let slope = split
                .then(|| plane_slope(normal, &points[1..len], &values[1..len]))
                .flatten();
            (factor, slope)
        })
        .collect()
}

/// Kernel values between two patches (see [`PatchEstimate`]).
pub fn patch_estimate(h: &Hierarchy, r: NodeId, s: NodeId) -> PatchEstimate {
    let (rn, sn) = (h.node(r), h.node(s));
    let (rc, rl) = rn.corners_f64();
    let (sc, sl) = sn.corners_f64();
    let (rnorm, snorm) = (rn.normal.as_dvec3(), sn.normal.as_dvec3());
    let centre = rn.centre.as_dvec3();
    let (points, len) = receiver_points(h, r);
    let mut values = [0.0; 5];
    let factor = kernels(h, r, s, &points[..len], &mut values);
    let values = &values[..len];
    let mut lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let mut hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    // A source smaller than the receiver and within its reach may light a spot that neither
    // the centroid nor the corners see (a block face standing in the middle of a floor
    // patch): sample the receiver's point nearest to the source's front too.
    if point_coupling(h, r, s).gap < 0.0 && sn.radius < rn.radius {
        let target = (sn.centre + sn.normal * 0.5 * sn.radius).as_dvec3();
        let p = closest_point(&rc[..rl], target);
        let f = kernel::point_to_polygon(p + (centre - p) * 1e-2, rnorm, &sc[..sl], snorm);
        lo = lo.min(f);
        hi = hi.max(f);
    }
    PatchEstimate {
        factor,
        spread: hi - lo,
    }
}

/// How far the factor toward patch `s` at each of receiver patch `r`'s rule points (its
/// centroid, then its corners) departs from the factor of the rule: `F(x_k -> S) - F_RS`.
pub fn point_deviations(h: &Hierarchy, r: NodeId, s: NodeId) -> ([f64; 5], usize) {
    let (points, len) = receiver_points(h, r);
    let mut values = [0.0; 5];
    let factor = kernels(h, r, s, &points[..len], &mut values);
    for v in &mut values[..len] {
        *v -= factor;
    }
    (values, len)
}

/// Receiver points nearer a source's centre than this many of its radii see its radiosity's
/// variation too closely for the kernel's gradient at the centre to carry it.
pub const MOMENT_REACH: f64 = 1.0;

/// The kernel's gradient at the centre of patch source `s`, averaged over the receiver `r`
/// with [`PatchEstimate::factor`]'s rule: what turns the first moment `M_S` of the source's
/// radiosity about its centre into the irradiance its variation adds,
/// `int_S K B dy - F_RS B_S ≈ grad_y K(x_R, c_S) . M_S`. `None` for a leaf source, which
/// varies not at all, and where a receiver point lies within [`MOMENT_REACH`] radii of the
/// source's centre.
pub fn moment_gradient(h: &Hierarchy, r: NodeId, s: NodeId) -> Option<DVec3> {
    let (rn, sn) = (h.node(r), h.node(s));
    if !(rn.is_patch() && sn.is_patch()) || sn.is_leaf() {
        return None;
    }
    let (points, len) = receiver_points(h, r);
    let (y, ny, n) = (
        sn.centre.as_dvec3(),
        sn.normal.as_dvec3(),
        rn.normal.as_dvec3(),
    );
    let reach = MOMENT_REACH * sn.radius as f64;
    if points[..len].iter().any(|p| p.distance(y) < reach) {
        return None;
    }
    let g = |p: DVec3| kernel::point_kernel(p, n, y, ny).1;
    let corners: DVec3 = points[1..len].iter().map(|&p| g(p)).sum();
    Some(0.5 * (g(points[0]) + corners / (len - 1) as f64))
}

/// How `F(x -> S)` varies across a split receiver patch `r`: the gradient, in `r`'s plane,
/// of the plane fitted (least squares) to the kernel at its corners. `None` for a leaf
/// receiver, whose children it would be for, or a cluster at either end.
pub fn receiver_slope(h: &Hierarchy, r: NodeId, s: NodeId) -> Option<DVec3> {
    let (rn, sn) = (h.node(r), h.node(s));
    if !(rn.is_patch() && sn.is_patch()) || rn.is_leaf() {
        return None;
    }
    let (points, len) = receiver_points(h, r);
    let mut values = [0.0; 5];
    kernels(h, r, s, &points[..len], &mut values);
    plane_slope(rn.normal.as_dvec3(), &points[1..len], &values[1..len])
}

/// The gradient, in the plane with unit `normal`, of the least-squares plane through the
/// values `f` at `points` (at least three, not on one line); `None` where they are.
fn plane_slope(normal: DVec3, points: &[DVec3], f: &[f64]) -> Option<DVec3> {
    let n = points.len() as f64;
    if points.len() < 3 {
        return None;
    }
    let mean_point = points.iter().sum::<DVec3>() / n;
    let mean = f.iter().sum::<f64>() / n;
    let u = (points[0] - mean_point)
        .reject_from(normal)
        .normalize_or_zero();
    let v = normal.cross(u);
    // Normal equations of the fit in the plane's (u, v) coordinates.
    let (mut m, mut b) = ([0.0; 3], [0.0; 2]);
    for (p, fk) in points.iter().zip(f) {
        let d = *p - mean_point;
        let (du, dv) = (d.dot(u), d.dot(v));
        m[0] += du * du;
        m[1] += du * dv;
        m[2] += dv * dv;
        b[0] += du * (fk - mean);
        b[1] += dv * (fk - mean);
    }
    let det = m[0] * m[2] - m[1] * m[1];
    if det <= 1e-12 * (m[0] + m[2]).powi(2) {
        return None;
    }
    let gu = (m[2] * b[0] - m[1] * b[1]) / det;
    let gv = (m[0] * b[1] - m[1] * b[0]) / det;
    Some(u * gu + v * gv)
}

/// The point of a convex polygon nearest to `p`: the nearest over its fan of triangles.
fn closest_point(corners: &[DVec3], p: DVec3) -> DVec3 {
    (1..corners.len() - 1)
        .map(|k| {
            let t = [corners[0], corners[k], corners[k + 1]];
            let (d, b) = crate::mesh::closest_on_triangle(p, &t);
            (d, t[0] * b[0] + t[1] * b[1] + t[2] * b[2])
        })
        .min_by(|x, y| x.0.total_cmp(&y.0))
        .map_or(corners[0], |(_, q)| q)
}

/// Geometry of a link between a cluster and another node, from their centres.
#[derive(Clone, Copy, Debug)]
pub struct PointCoupling {
    /// Unit direction from the receiver's centre to the source's, `u`.
    pub direction: Vec3,
    /// Distance between the centres, m.
    pub distance: f64,
    /// Distance between the bounding spheres, m (not positive when they overlap).
    pub gap: f64,
    /// Half-width of the cone of directions between the two spheres, as a sine.
    pub spread: f32,
}

/// Centre-to-centre geometry between `r` and `s`.
pub fn point_coupling(h: &Hierarchy, r: NodeId, s: NodeId) -> PointCoupling {
    let (rn, sn) = (h.node(r), h.node(s));
    let u = (sn.centre - rn.centre).as_dvec3();
    let distance = u.length();
    let radii = (rn.radius + sn.radius) as f64;
    PointCoupling {
        direction: if distance > 0.0 {
            (u / distance).as_vec3()
        } else {
            Vec3::Z
        },
        distance,
        gap: distance - radii,
        spread: if distance > 0.0 {
            (radii / distance).min(1.0) as f32
        } else {
            1.0
        },
    }
}

/// Six-axis weights of every direction within `spread` (a sine) of `w`: an upper bound of
/// [`axis_weights`] over that cone.
pub fn widened_weights(w: Vec3, spread: f32) -> [f32; 6] {
    axis_weights(w).map(|x| (x + spread).min(1.0))
}

/// Area of node `id` projected along its direction toward `w` (the centre direction), m^2:
/// `A max(0, n . w)` for a patch, the six-axis bound for a cluster. `weights` are the
/// node's axis weights for `w` (possibly widened).
pub fn projected_area(h: &Hierarchy, id: NodeId, w: Vec3, weights: &[f32; 6]) -> f32 {
    let n = h.node(id);
    if n.is_patch() {
        n.area * n.normal.dot(w).max(0.0)
    } else {
        let p = &h.clusters[n.children as usize].projected;
        (0..6).map(|k| weights[k] * p[k]).sum()
    }
}

/// The geometric factor of a link that involves a cluster, to be multiplied by the source's
/// radiosity (patch source) or its six-axis power (cluster source) in the gather:
///
/// - patch receiver, cluster source: `max(0, n_R . u) / (pi d^2 + A_p)`;
/// - cluster receiver, patch source: `A_S max(0, -n_S . u) / (pi d^2 + A_p)`;
/// - two clusters: `1 / (pi d^2 + A_p)`,
///
/// with `A_p` the source's area projected toward the receiver.
pub fn cluster_factor(h: &Hierarchy, r: NodeId, s: NodeId, g: &PointCoupling) -> f64 {
    let rn = h.node(r);
    let normal = rn.is_patch().then_some(rn.normal);
    points_factor(h, g.direction, g.distance, normal, s)
}

/// [`cluster_factor`] from point `x` of unit normal `normal` (a patch receiver there) to
/// `s`.
pub fn cluster_factor_at(h: &Hierarchy, x: DVec3, normal: DVec3, s: NodeId) -> f64 {
    let d = h.node(s).centre.as_dvec3() - x;
    let distance = d.length();
    if distance <= 0.0 {
        return 0.0;
    }
    let u = (d / distance).as_vec3();
    points_factor(h, u, distance, Some(normal.as_vec3()), s)
}

/// [`cluster_factor`] toward `s` from a receiver at `distance` along `u` from it, of
/// normal `normal` where it is a patch.
fn points_factor(h: &Hierarchy, u: Vec3, distance: f64, normal: Option<Vec3>, s: NodeId) -> f64 {
    let sn = h.node(s);
    // The source seen as a disk of its projected area `A_p` rather than a point:
    // `A_p / (pi d^2 + A_p)` is the exact factor of a facing disk on its axis, and stays
    // below one as clusters come close, where `A_p / (pi d^2)` overshoots.
    let w = -u;
    let disk = projected_area(h, s, w, &axis_weights(w)) as f64;
    let mut f = 1.0 / (PI * distance * distance + disk);
    if let Some(n) = normal {
        f *= n.dot(u).max(0.0) as f64;
    }
    if sn.is_patch() {
        f *= (sn.area * (-sn.normal.dot(u)).max(0.0)) as f64;
    }
    f
}

/// The power a link carries at unit radiosity over its source, `T = int_R int_S K(x, y) dy
/// dx` with `K = cos cos / (pi r^2)` (m^2), by quadrature. The receiver is taken at the
/// rule of [`PatchEstimate::factor`] (centroid and corners) over each of its patches, where
/// it is a patch or a cluster of at most eight patch roots, and at its kept points
/// ([`ClusterPoints`]) where it holds more; the source by the closed-form kernel toward each
/// of its patches where it is a patch or a cluster of few roots, and by its kept points
/// where it holds more. The gather's points model between the ends' centres is off by tens
/// of per cent where a cluster is concave or near (a bowl of a sphere's inside seen from
/// across it, 40 % low), always the same way for a given shape; the kept points are within
/// about 1.5 % per link and unbiased, and the kernels over few roots exact, and a cluster
/// link's factor is scaled so that it carries `T` (see [`crate::solve::hierarchical`]).
/// Both ends' points must be drawn ([`ClusterPoints::draw`]).
pub fn unit_power(h: &Hierarchy, r: NodeId, s: NodeId, kept: &ClusterPoints) -> f64 {
    let mut from = Vec::with_capacity(CLUSTER_POINTS);
    {
        match few_roots(h, r) {
            Some(roots) => {
                for root in roots {
                    let (p, len) = receiver_points(h, root);
                    let (normal, a) = (h.node(root).normal.as_dvec3(), h.node(root).area as f64);
                    let corner = 0.5 * a / (len - 1) as f64;
                    from.extend(
                        (0..len).map(|k| (p[k], normal, if k == 0 { 0.5 * a } else { corner })),
                    );
                }
            }
            None => {
                let share = area(h, r) / CLUSTER_POINTS as f64;
                let set = kept.set(h, r);
                from.extend(
                    set.iter()
                        .map(|&(p, n)| (p.as_dvec3(), n.as_dvec3(), share)),
                );
            }
        }
    }
    let mut total = 0.0;
    match few_roots(h, s) {
        Some(roots) => {
            for root in roots {
                let n = h.node(root);
                let (corners, len) = n.corners_f64();
                let (normal, sphere) =
                    (n.normal.as_dvec3(), (n.centre.as_dvec3(), n.radius as f64));
                for &(x, nx, w) in &from {
                    total += w * kernel::point_to_patch(x, nx, &corners[..len], normal, sphere);
                }
            }
        }
        None => {
            let share = area(h, s) / CLUSTER_POINTS as f64;
            for &(y, ny) in kept.set(h, s) {
                let (y, ny) = (y.as_dvec3(), ny.as_dvec3());
                for &(x, nx, w) in &from {
                    let d = y - x;
                    let (a, b) = (nx.dot(d), -ny.dot(d));
                    if a > 0.0 && b > 0.0 {
                        let d2 = d.length_squared();
                        total += w * share * a * b / (PI * d2 * d2);
                    }
                }
            }
        }
    }
    total
}

/// Clusters of at most this many patch roots are taken patch by patch in [`unit_power`],
/// exactly toward a source and by each patch's rule as a receiver: the rooms of boxes
/// (six faces a box) are mostly such clusters, and their kept points' noise, a per cent or
/// two per link and the same for every link of a cluster, put the random furnaces' RMS error
/// from 0.65 to 0.81 % on floating boxes.
const EXACT_ROOTS: usize = 8;

/// A node's patch roots where it is a patch (itself) or a cluster of at most
/// [`EXACT_ROOTS`] of them.
fn few_roots(h: &Hierarchy, id: NodeId) -> Option<impl Iterator<Item = NodeId>> {
    let n = h.node(id);
    let range = if n.is_patch() {
        id..id + 1
    } else {
        h.clusters[n.children as usize].roots.clone()
    };
    (range.len() <= EXACT_ROOTS).then_some(range)
}

/// Area of a node's surfaces, m^2, in f64 for a cluster (summed over its roots).
fn area(h: &Hierarchy, id: NodeId) -> f64 {
    let n = h.node(id);
    if n.is_patch() {
        n.area as f64
    } else {
        let (lo, hi) = running_area(h, &h.clusters[n.children as usize].roots);
        hi - lo
    }
}

/// A random point on a node's surfaces (area-uniform) and the normal there: what the
/// hierarchy's tests check its bounds against (shadow rays take [`ClusterPoints`]).
#[cfg(test)]
pub(crate) fn sample_point(h: &Hierarchy, id: NodeId, rng: &mut Rng) -> (DVec3, DVec3) {
    let n = h.node(id);
    if n.is_patch() {
        return point_on(n, rng);
    }
    let roots = h.clusters[n.children as usize].roots.clone();
    let (lo, hi) = running_area(h, &roots);
    point_at_area(h, roots, lo + rng.next_f64() * (hi - lo), rng)
}

/// The running area before and after `roots` ([`Hierarchy::area_prefix`]).
fn running_area(h: &Hierarchy, roots: &Range<u32>) -> (f64, f64) {
    (
        h.area_prefix[roots.start as usize],
        h.area_prefix[roots.end as usize],
    )
}

/// A random point (area-uniform) on the root among `roots` whose share of the running
/// area holds `t` ([`Hierarchy::root_at_area`]), and the normal there.
fn point_at_area(h: &Hierarchy, roots: Range<u32>, t: f64, rng: &mut Rng) -> (DVec3, DVec3) {
    point_on(h.node(h.root_at_area(roots, t)), rng)
}

/// A random point on patch `n` (area-uniform) and its normal.
fn point_on(n: &Node, rng: &mut Rng) -> (DVec3, DVec3) {
    let (c, len) = n.corners_f64();
    let p = sample::map_to_element(&c[..len], rng.next_f64(), rng.next_f64());
    (p, n.normal.as_dvec3())
}

/// Points a cluster's shadow rays end on, a power of two (see [`ClusterPoints`]).
pub const CLUSTER_POINTS: usize = 16;

/// The points that shadow rays with a cluster end end on: [`CLUSTER_POINTS`] of them per
/// cluster, stratified by area over its surfaces, drawn the first time the cluster is an
/// end and kept. A cluster is an end of many estimates (about thirty each on `room-100k`),
/// and a fresh area-weighted point for every try of each would cost a search of the
/// cluster's running area and a patch read from anywhere in memory; kept, they cost one
/// read. An estimate takes them in a random order without repeats, so that its sixteen
/// tries for a pair of points that face each other (four rays, four tries each) try each
/// point once. Each estimate is then one of the visibility over the cluster's points
/// rather than over its surfaces, the points a stratified sample of the cluster.
pub struct ClusterPoints {
    seed: u64,
    /// Per cluster: which block of [`CLUSTER_POINTS`] in `points` is its, or [`NO_SET`].
    index: Vec<u32>,
    points: Vec<(Vec3, Vec3)>,
}

/// A cluster whose points are not drawn yet.
const NO_SET: u32 = u32::MAX;

impl ClusterPoints {
    /// None drawn yet, for a hierarchy of `clusters` clusters; `seed` decides the points.
    pub fn new(clusters: usize, seed: u64) -> ClusterPoints {
        ClusterPoints {
            seed,
            index: vec![NO_SET; clusters],
            points: Vec::new(),
        }
    }

    /// Where the points of cluster `id` start in `points`, drawn on first use.
    fn drawn(&mut self, h: &Hierarchy, id: NodeId) -> usize {
        let slot = h.node(id).children as usize;
        if self.index[slot] == NO_SET {
            self.index[slot] = (self.points.len() / CLUSTER_POINTS) as u32;
            let mut rng = Rng::for_pair(self.seed ^ 0x636c_7573, id as u64, 0);
            let roots = h.clusters[slot].roots.clone();
            let (lo, hi) = running_area(h, &roots);
            for k in 0..CLUSTER_POINTS {
                let t = lo + (k as f64 + rng.next_f64()) / CLUSTER_POINTS as f64 * (hi - lo);
                let (p, n) = point_at_area(h, roots.clone(), t, &mut rng);
                self.points.push((p.as_vec3(), n.as_vec3()));
            }
        }
        self.index[slot] as usize * CLUSTER_POINTS
    }

    /// Draws the points [`unit_power`] takes for node `id`: a cluster's of more than
    /// eight roots (others are taken patch by patch).
    pub fn draw(&mut self, h: &Hierarchy, id: NodeId) {
        if few_roots(h, id).is_none() {
            self.drawn(h, id);
        }
    }

    /// The points of cluster `id`, drawn before.
    fn set(&self, h: &Hierarchy, id: NodeId) -> &[(Vec3, Vec3)] {
        let block = self.index[h.node(id).children as usize];
        assert!(block != NO_SET, "the points of cluster {id} are not drawn");
        let at = block as usize * CLUSTER_POINTS;
        &self.points[at..at + CLUSTER_POINTS]
    }

    /// Bytes held.
    pub fn bytes(&self) -> u64 {
        (self.index.capacity() * 4 + self.points.capacity() * std::mem::size_of::<(Vec3, Vec3)>())
            as u64
    }
}

/// How a link's shadow rays are cast.
pub struct ShadowRays<'a> {
    /// The scene's ray caster.
    pub caster: &'a Visibility,
    /// How far the rays' ends are lifted off their surfaces, toward the other end, m.
    pub offset: f64,
    /// Where on a patch receiver a ray may start (not under a solid standing on it).
    pub open: &'a dyn Fn(DVec3) -> bool,
    /// Where a cluster end's rays end.
    pub cluster_points: &'a RefCell<ClusterPoints>,
}

/// Fraction of `rays` shadow rays between random points of `r` and `s` that arrive, and
/// the rays cast: only pairs of points in front of both ends count, and a patch
/// receiver's rays start on its open part (`shadow.open`). Where no pair faces, two
/// patches are a sliver the kernel barely sees, left open (1); a cluster end's factor
/// knows only its six-axis projected areas, not which of its patches face the other end,
/// so there the rays' finding that none do (two sides of a sphere, the floor and a
/// sphere's cap) hides the pair (0).
pub fn visibility(
    h: &Hierarchy,
    r: NodeId,
    s: NodeId,
    rays: usize,
    rng: &mut Rng,
    shadow: &ShadowRays,
) -> (f32, u32) {
    let mut shot = super::Shot::default();
    cast(h, r, s, rays, rng, shadow, |x, y, seen| {
        shot.add(x, y, !seen)
    });
    if shot.cast == 0 && !(h.node(r).is_patch() && h.node(s).is_patch()) {
        return (0.0, 0);
    }
    (shot.fraction() as f32, shot.cast)
}

/// Whether nothing meets the convex hull of patches `r` and `s`, each lifted by `offset`
/// along its normal as the shadow rays' ends are, so that every ray between them would
/// arrive ([`Visibility::clear`]); false where either end is a cluster.
pub fn clear_between(
    h: &Hierarchy,
    r: NodeId,
    s: NodeId,
    caster: &Visibility,
    offset: f64,
) -> bool {
    let (rn, sn) = (h.node(r), h.node(s));
    if !(rn.is_patch() && sn.is_patch()) {
        return false;
    }
    let lifted = |n: &Node| {
        let (mut corners, count) = n.corners_f64();
        let lift = n.normal.as_dvec3() * offset;
        corners[..count].iter_mut().for_each(|c| *c += lift);
        (corners, count)
    };
    let ((a, la), (b, lb)) = (lifted(rn), lifted(sn));
    caster.clear(&Shaft::between(&a[..la], &b[..lb]))
}

/// How the visibility of `s` varies across patch receiver `r`: the in-plane gradient of
/// the least-squares plane through the outcomes (1 arrived, 0 not) of `rays` shadow rays
/// at their starts, and the rays cast. A link's visibility is the average over its
/// receiver; where that is split and a solid hides more of the source from one side of it
/// (a wall patch by a block, for the ceiling), this is what tells its children apart.
pub fn visibility_slope(
    h: &Hierarchy,
    r: NodeId,
    s: NodeId,
    rays: usize,
    rng: &mut Rng,
    shadow: &ShadowRays,
) -> (Option<DVec3>, u32) {
    let (mut starts, mut seen) = (Vec::with_capacity(rays), Vec::with_capacity(rays));
    cast(h, r, s, rays, rng, shadow, |(x, _), _, arrived| {
        starts.push(x);
        seen.push(arrived as u8 as f64);
    });
    let normal = h.node(r).normal.as_dvec3();
    let slope = h
        .node(r)
        .is_patch()
        .then(|| plane_slope(normal, &starts, &seen));
    (slope.flatten(), starts.len() as u32)
}

/// Casts `rays` shadow rays between random points of `r` and `s`, calling `each` with
/// every ray's ends (points and normals, receiver first) and whether it arrived. Only
/// pairs of points in front of both ends count: the kernel (patches) and the projected
/// areas and bins (clusters) already weigh each end by its cosine, so a ray from the back
/// of a sphere through its own front would count the sphere's shape twice. Ends on patches
/// are stratified; a cluster end takes the cluster's next kept point ([`ClusterPoints`]),
/// up to four times, until the pair faces. Ends are lifted by `offset` off their surfaces,
/// toward the other end.
///
/// A patch receiver's rays start only where `shadow.open` holds (not under a solid standing
/// on it): a stratified point that is covered is drawn again, uniformly, up to
/// [`OPEN_DRAWS`] times, and skipped if it stays covered. What they find is then the
/// visibility of the receiver's open part, which is what its irradiance lights.
fn cast(
    h: &Hierarchy,
    r: NodeId,
    s: NodeId,
    rays: usize,
    rng: &mut Rng,
    shadow: &ShadowRays,
    mut each: impl FnMut((DVec3, DVec3), (DVec3, DVec3), bool),
) {
    let open = shadow.open;
    let mut ends: [Vec<DVec3>; 2] = [Vec::new(), Vec::new()];
    for (k, id) in [r, s].into_iter().enumerate() {
        let n = h.node(id);
        if n.is_patch() {
            let (c, len) = n.corners_f64();
            sample::stratified_points(&c[..len], rays, rng, &mut ends[k]);
            if k == 0 {
                for x in ends[0].iter_mut() {
                    let mut tries = 0;
                    while !open(*x) {
                        if tries == OPEN_DRAWS {
                            // Marked: no ray starts here.
                            *x = DVec3::NAN;
                            break;
                        }
                        *x = sample::map_to_element(&c[..len], rng.next_f64(), rng.next_f64());
                        tries += 1;
                    }
                }
            }
        }
    }
    let draws = if h.node(r).is_patch() && h.node(s).is_patch() {
        1
    } else {
        CLUSTER_DRAWS
    };
    // A point whose tangent plane leaves the other end's bounding sphere wholly behind it
    // faces none of that end: its pair fails whatever the other point, which is then not
    // drawn (most draws between pieces of one sphere end so).
    let sphere = |id: NodeId| {
        let n = h.node(id);
        (n.centre.as_dvec3(), n.radius as f64)
    };
    let (sphere_r, sphere_s) = (sphere(r), sphere(s));
    let faces = |(x, n): (DVec3, DVec3), (c, radius): (DVec3, f64)| n.dot(c - x) + radius > 0.0;
    // A cluster end's points, and the order an estimate takes them in: a random start and
    // an odd stride, coprime with their power-of-two count.
    let mut kept = shadow.cluster_points.borrow_mut();
    let at = [r, s].map(|id| (!h.node(id).is_patch()).then(|| kept.drawn(h, id)));
    let mut take = at.map(|at| {
        let set = at.map(|at| &kept.points[at..at + CLUSTER_POINTS]);
        let (start, stride) = (rng.next_u64() as usize, rng.next_u64() as usize | 1);
        (set, start, stride)
    });
    for q in 0..rays {
        if ends[0].get(q).is_some_and(|x| x.x.is_nan()) {
            continue;
        }
        let mut end = |k: usize, id: NodeId| match &mut take[k] {
            (Some(set), next, stride) => {
                let (p, n) = set[*next % CLUSTER_POINTS];
                *next = next.wrapping_add(*stride);
                (p.as_dvec3(), n.as_dvec3())
            }
            (None, _, _) => (ends[k][q], h.node(id).normal.as_dvec3()),
        };
        // A patch end's point is the same for every draw of this ray.
        let hopeless = [(0, r, sphere_s), (1, s, sphere_r)]
            .into_iter()
            .any(|(k, id, other)| {
                let n = h.node(id);
                n.is_patch() && !faces((ends[k][q], n.normal.as_dvec3()), other)
            });
        if hopeless {
            continue;
        }
        for _ in 0..draws {
            let (x, nx) = end(0, r);
            if !faces((x, nx), sphere_s) {
                continue;
            }
            let (y, ny) = end(1, s);
            let d = y - x;
            let (fx, fy) = (d.dot(nx), -d.dot(ny));
            if fx <= 0.0 || fy <= 0.0 {
                continue;
            }
            let from = x + nx * shadow.offset;
            let to = y + ny * shadow.offset;
            let arrived = !shadow.caster.occluded(from.as_vec3(), to.as_vec3());
            each((x, nx), (y, ny), arrived);
            break;
        }
    }
}

/// How many times a covered start of a shadow ray is drawn again on the receiver before
/// the ray is given up.
pub const OPEN_DRAWS: usize = 32;

/// How many times a cluster's end of a shadow ray is drawn before giving up on a pair of
/// points that face each other.
const CLUSTER_DRAWS: usize = 4;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    /// A scene of `faces`, all of one material, with its hierarchy and ray caster.
    fn faces_with_rays(faces: Vec<(&str, Vec<Vec3>)>) -> (Scene, Hierarchy, Visibility) {
        use crate::scene::{Material, SceneBuilder};
        let mut b = SceneBuilder::new("faces");
        let m = b.material(Material {
            name: "m".into(),
            reflectance: [0.5; 3],
            emission: [1.0; 3],
        });
        for (name, face) in faces {
            b.face(name, face, m);
        }
        let scene = b.build().unwrap();
        let h = Hierarchy::new(&scene);
        let rays = Visibility::new(
            &crate::pipeline::scene_triangles(&scene),
            crate::visibility::Backend::Auto,
        )
        .unwrap();
        (scene, h, rays)
    }

    #[test]
    fn shadow_rays_start_on_the_open_part_of_a_covered_receiver() {
        // A 2 m floor, a box 0.1 m high standing on four fifths of it (x < 0.6), and a
        // source right above the open strip: from the strip every ray arrives, from under
        // the box none does.
        use crate::mesh::contact::Footprints;
        let p = Vec3::new;
        let (x0, x1, y0, y1, z0, z1) = (-1.0, 0.6, -1.0, 1.0, -1.0, -0.9);
        let floor = vec![
            p(-1., -1., z0),
            p(1., -1., z0),
            p(1., 1., z0),
            p(-1., 1., z0),
        ];
        let mut faces = vec![("floor", floor)];
        for f in [
            vec![p(x0, y0, z1), p(x1, y0, z1), p(x1, y1, z1), p(x0, y1, z1)],
            vec![p(x1, y0, z0), p(x1, y1, z0), p(x1, y1, z1), p(x1, y0, z1)],
            vec![p(x0, y0, z0), p(x0, y0, z1), p(x0, y1, z1), p(x0, y1, z0)],
            vec![p(x0, y0, z0), p(x1, y0, z0), p(x1, y0, z1), p(x0, y0, z1)],
            vec![p(x0, y1, z0), p(x0, y1, z1), p(x1, y1, z1), p(x1, y1, z0)],
        ] {
            faces.push(("box", f));
        }
        let source = vec![
            p(0.6, -0.2, 1.),
            p(0.6, 0.2, 1.),
            p(1., 0.2, 1.),
            p(1., -0.2, 1.),
        ];
        faces.push(("source", source));
        let (scene, h, rays) = faces_with_rays(faces);
        let footprints = Footprints::find(&scene, 0.0);
        let (floor, source) = (h.roots_of(0)[0], h.roots_of(6)[0]);
        let covered = footprints.covered(0, &h.node(floor).corners[..h.node(floor).len as usize]);
        assert!((covered - 0.8).abs() < 1e-6, "{covered}");
        let open = |x: DVec3| !footprints.covers(0, x);
        let points = RefCell::new(ClusterPoints::new(h.clusters.len(), 0));
        let shadow = |open| ShadowRays {
            caster: &rays,
            offset: 1e-5,
            open,
            cluster_points: &points,
        };
        let mut rng = Rng::for_pair(1, 2, 3);
        let (v, cast) = visibility(&h, floor, source, 16, &mut rng, &shadow(&open));
        assert_eq!((v, cast), (1.0, 16));
        // Every start allowed: only the strip's fifth of them arrives, those on the side
        // of +x, where the slope across the floor points.
        let anywhere = shadow(&|_| true);
        let (v, _) = visibility(&h, floor, source, 64, &mut rng, &anywhere);
        assert!((0.05..0.4).contains(&v), "{v}");
        let (g, cast) = visibility_slope(&h, floor, source, 64, &mut rng, &anywhere);
        let g = g.unwrap();
        assert_eq!(cast, 64);
        assert!(
            g.x > 0.2 && g.y.abs() < 0.5 * g.x && g.z.abs() < 1e-6,
            "{g}"
        );
    }

    #[test]
    fn cluster_points_are_stratified_by_area_and_kept() {
        // Two squares of areas 1 and 3 under one cluster: the sixteen strata of the running
        // area put exactly four points on the first, each on its surface, facing its way.
        let p = Vec3::new;
        let small = vec![p(0., 0., 0.), p(1., 0., 0.), p(1., 1., 0.), p(0., 1., 0.)];
        let large = vec![p(0., 0., 1.), p(0., 1., 1.), p(3., 1., 1.), p(3., 0., 1.)];
        let (_, h, _) = faces_with_rays(vec![("small", small), ("large", large)]);
        assert!(!h.node(h.top).is_patch());
        let mut kept = ClusterPoints::new(h.clusters.len(), 9);
        let at = kept.drawn(&h, h.top);
        let set = kept.points[at..at + CLUSTER_POINTS].to_vec();
        let on_small = set.iter().filter(|(x, _)| x.z.abs() < 1e-6).count();
        assert_eq!(on_small, CLUSTER_POINTS / 4);
        for &(x, n) in &set {
            let (z, inside) = if x.z.abs() < 1e-6 {
                (Vec3::Z, x.x <= 1.0)
            } else {
                (-Vec3::Z, (x.z - 1.0).abs() < 1e-6 && x.x <= 3.0)
            };
            assert!(inside && (0.0..=1.0).contains(&x.y) && n == z, "{x} {n}");
        }
        // Drawn once: the same points again, and the memory they take counted.
        assert_eq!(kept.drawn(&h, h.top), at);
        assert_eq!(kept.points.len(), CLUSTER_POINTS);
        assert!(kept.bytes() >= (CLUSTER_POINTS * 24) as u64);
    }

    #[test]
    fn visibility_weighs_each_ray_by_its_kernel() {
        // A small wall patch 6 cm above a unit floor, and a wall 0.3 m in front of it that
        // hides the rest of the floor: 30 % of the floor's area is seen, but the near part
        // carries most of the kernel, and the visibility that multiplies it is the ratio of
        // the kernels to the two parts.
        let p = Vec3::new;
        let floor = [p(0., 0., 0.), p(1., 0., 0.), p(1., 1., 0.), p(0., 1., 0.)];
        let patch = [
            p(0.49, 0., 0.05),
            p(0.49, 0., 0.07),
            p(0.51, 0., 0.07),
            p(0.51, 0., 0.05),
        ];
        let wall = [
            p(-1., 0.3, 0.),
            p(-1., 0.3, 2.),
            p(2., 0.3, 2.),
            p(2., 0.3, 0.),
        ];
        let faces = [("floor", floor), ("patch", patch), ("wall", wall)];
        let (_, h, rays) =
            faces_with_rays(faces.map(|(name, quad)| (name, quad.to_vec())).to_vec());
        let (source, receiver) = (h.roots_of(0)[0], h.roots_of(1)[0]);
        let points = RefCell::new(ClusterPoints::new(h.clusters.len(), 0));
        let shadow = ShadowRays {
            caster: &rays,
            offset: 1e-6,
            open: &|_| true,
            cluster_points: &points,
        };
        let (v, cast) = visibility(
            &h,
            receiver,
            source,
            1024,
            &mut Rng::for_pair(1, 2, 3),
            &shadow,
        );
        assert_eq!(cast, 1024);
        let near = floor.map(|c| DVec3::new(c.x as f64, c.y.min(0.3) as f64, 0.0));
        let whole = floor.map(|c| c.as_dvec3());
        let (mut seen, mut all) = (0.0, 0.0);
        for i in 0..4 {
            for j in 0..4 {
                let x = DVec3::new(0.4925 + 0.005 * i as f64, 0.0, 0.0525 + 0.005 * j as f64);
                seen += kernel::point_to_polygon(x, DVec3::Y, &near, DVec3::Z);
                all += kernel::point_to_polygon(x, DVec3::Y, &whole, DVec3::Z);
            }
        }
        let exact = seen / all;
        assert!((0.85..0.9).contains(&exact), "{exact}");
        assert!((v as f64 - exact).abs() < 0.03, "{v} against {exact}");
    }

    #[test]
    fn a_small_face_standing_on_a_large_patch_shows_in_its_spread() {
        // A 2 m floor quad and a 0.2 m face standing upright in its middle, facing +x: the
        // floor's centroid lies in the face's plane and its corners are far, so they see
        // next to nothing, but the floor just in front of the face sees much of it.
        let (mut b, m) = crate::scene::unit_square_builder();
        b.face(
            "floor",
            vec![
                Vec3::new(-1.0, -1.0, -1.0),
                Vec3::new(1.0, -1.0, -1.0),
                Vec3::new(1.0, 1.0, -1.0),
                Vec3::new(-1.0, 1.0, -1.0),
            ],
            m,
        );
        b.face(
            "face",
            vec![
                Vec3::new(0.0, -0.1, -1.0),
                Vec3::new(0.0, 0.1, -1.0),
                Vec3::new(0.0, 0.1, -0.8),
                Vec3::new(0.0, -0.1, -0.8),
            ],
            m,
        );
        let scene = b.build().unwrap();
        let h = Hierarchy::new(&scene);
        let (floor, face) = (h.roots_of(1)[0], h.roots_of(2)[0]);
        assert!(h.node(face).normal.x > 0.99 && h.node(floor).normal.z > 0.99);
        let e = patch_estimate(&h, floor, face);
        assert!(e.factor < 2e-3, "{}", e.factor);
        // Just in front of the face's base the kernel is about 0.3.
        assert!(e.spread > 0.2, "{}", e.spread);
    }

    #[test]
    fn patch_estimate_matches_the_kernel_and_spreads_vanish_far_away() {
        // Two unit squares facing each other at distance 1, then at distance 20.
        for (z, spread_below) in [(1.0f32, 1.0), (20.0, 4e-3)] {
            // A unit square facing up at z = 0, another facing down at height z.
            let (mut b, m) = crate::scene::unit_square_builder();
            b.face(
                "b",
                vec![
                    Vec3::new(0.0, 0.0, z),
                    Vec3::new(0.0, 1.0, z),
                    Vec3::new(1.0, 1.0, z),
                    Vec3::new(1.0, 0.0, z),
                ],
                m,
            );
            let scene = b.build().unwrap();
            let h = Hierarchy::new(&scene);
            let e = patch_estimate(&h, 0, 1);
            if z == 1.0 {
                // Howell's plate-to-plate factor 0.19982: the centre's point value alone
                // (0.23946) is 20 % off, the mixed rule within 6 %.
                assert!((e.factor - 0.19982).abs() < 0.012, "{}", e.factor);
                // Corner value 0.1385, centre 0.2395: the spread is about their difference.
                assert!(
                    (e.spread - (0.23945647 - 0.138531606)).abs() < 5e-3,
                    "{}",
                    e.spread
                );
            } else {
                // Far apart: the point-to-point kernel 1 / (pi d^2).
                let far = 1.0 / (PI * 400.0);
                assert!((e.factor - far).abs() < 3e-3 * far, "{} vs {far}", e.factor);
                let g = point_coupling(&h, 0, 1);
                let c = cluster_factor(&h, 0, 1, &g);
                // Patch-patch through the disk formula: A_S cos cos / (pi d^2 + A_S).
                assert!((c - far).abs() < 1e-3 * far, "{c} vs {far}");
            }
            assert!(
                e.spread < spread_below * e.factor,
                "{} vs {}",
                e.spread,
                e.factor
            );
        }
    }

    #[test]
    fn a_clusters_kept_points_correct_its_points_model() {
        // A room's corner, floor and wall of 2 x 2 tiles each, seen from a panel of 8 tiles
        // 3 m away that faces it at 45 degrees: the corner cluster's centre lies in the air
        // in front of its tiles.
        let mut b = crate::scene::SceneBuilder::new("corner");
        let material = |emission: f32| crate::scene::Material {
            name: format!("m{emission}"),
            reflectance: [0.5; 3],
            emission: [emission; 3],
        };
        let (m, light) = (b.material(material(0.0)), b.material(material(1.0)));
        let tile = |o: Vec3, u: Vec3, v: Vec3| vec![o, o + u, o + u + v, o + v];
        for i in 0..2 {
            for j in 0..2 {
                let (a, c) = (0.5 * i as f32, 0.5 * j as f32);
                let half = 0.5;
                let (floor, wall) = (Vec3::new(a, 5.0 + c, 0.0), Vec3::new(0.0, 5.0 + a, c));
                b.face("floor", tile(floor, Vec3::X * half, Vec3::Y * half), m);
                b.face("wall", tile(wall, Vec3::Y * half, Vec3::Z * half), m);
            }
        }
        // The panel: 2 x 4 tiles of 0.25 m around (3, 5.5, 3), facing (-1, 0, -1).
        let (u, v) = (Vec3::Y * 0.25, Vec3::new(0.25, 0.0, -0.25) / 2f32.sqrt());
        for i in 0..4 {
            for j in 0..2 {
                let o = Vec3::new(3.0, 5.0, 3.0) + u * i as f32 + v * (j as f32 - 1.0);
                b.face("panel", tile(o, u, v), light);
            }
        }
        let scene = b.build().unwrap();
        let h = Hierarchy::new(&scene);
        let corner = (0..h.len() as NodeId)
            .find(|&id| {
                let n = h.node(id);
                !n.is_patch()
                    && h.clusters[n.children as usize].roots.len() == 8
                    && n.centre.x < 1.0
            })
            .expect("the corner's tiles make one cluster");
        let panel = (0..h.len() as NodeId)
            .find(|&id| h.node(id).is_patch() && h.node(id).centre.x > 2.0)
            .unwrap();
        let rn = h.node(panel);
        assert!(rn.normal.dot(Vec3::new(-1.0, 0.0, -1.0).normalize()) > 0.999);
        // Exact: the tiles' point-to-polygon factors over the panel tile, on a 16 x 16 grid.
        let c = &h.clusters[h.node(corner).children as usize];
        let (pc, pl) = rn.corners_f64();
        let mut exact = 0.0;
        for i in 0..16 {
            for j in 0..16 {
                let (u, v) = ((i as f64 + 0.5) / 16.0, (j as f64 + 0.5) / 16.0);
                let x = sample::map_to_element(&pc[..pl], u, v);
                for k in c.roots.clone() {
                    let (kc, kl) = h.node(k).corners_f64();
                    let (n, m) = (rn.normal.as_dvec3(), h.node(k).normal.as_dvec3());
                    exact += kernel::point_to_polygon(x, n, &kc[..kl], m) / 256.0;
                }
            }
        }
        // The points model: the factor times the tiles' area seen along the centres'
        // direction; the quadrature over the cluster's kept points.
        let g = point_coupling(&h, panel, corner);
        let w = -g.direction;
        let seen = projected_area(&h, corner, w, &axis_weights(w)) as f64;
        let plain = cluster_factor(&h, panel, corner, &g) * seen;
        let mut kept = ClusterPoints::new(h.clusters.len(), 1);
        kept.draw(&h, panel);
        kept.draw(&h, corner);
        let quadrature = unit_power(&h, panel, corner, &kept) / rn.area as f64;
        // Measured: the points model +9.0 %, the quadrature -0.3 %.
        assert!(plain / exact - 1.0 > 0.05, "{plain} vs {exact}");
        assert!(
            (quadrature / exact - 1.0).abs() < 0.015,
            "{quadrature} vs {exact}"
        );
    }

    /// The unit square (node 0, facing up) and one more quad (node 1), as a hierarchy.
    fn unit_square_and(quad: [Vec3; 4]) -> Hierarchy {
        let (mut b, m) = crate::scene::unit_square_builder();
        b.face("other", quad.to_vec(), m);
        Hierarchy::new(&b.build().unwrap())
    }

    #[test]
    fn a_receivers_slope_predicts_its_childrens_factors() {
        // The unit square facing up and a unit square facing down 0.5 above it, beside it
        // (x from 1 to 2): the kernel over the receiver falls away from the source by a
        // factor of several.
        let mut h = unit_square_and([
            Vec3::new(1.0, 0.0, 0.5),
            Vec3::new(1.0, 1.0, 0.5),
            Vec3::new(2.0, 1.0, 0.5),
            Vec3::new(2.0, 0.0, 0.5),
        ]);
        let (floor, source) = (h.roots_of(0)[0], h.roots_of(1)[0]);
        assert_eq!(
            receiver_slope(&h, floor, source),
            None,
            "a leaf has no children"
        );
        let first = h.subdivide(floor);
        let whole = patch_estimate(&h, floor, source).factor;
        let g = receiver_slope(&h, floor, source).unwrap();
        assert!(
            g.x > 0.0 && g.y.abs() < 1e-9 * g.x && g.z.abs() < 1e-9 * g.x,
            "{g}"
        );
        let centre = h.node(floor).centre.as_dvec3();
        let (mut flat, mut sloped) = (0.0f64, 0.0f64);
        for c in first..first + 4 {
            let own = patch_estimate(&h, c, source).factor;
            let predicted = whole + g.dot(h.node(c).centre.as_dvec3() - centre);
            flat = flat.max((own - whole).abs() / own);
            sloped = sloped.max((own - predicted).abs() / own);
        }
        // The whole's factor is more than twice the far children's own (1.7 times it
        // above); the plane leaves an eighth of that.
        assert!(flat > 1.0, "{flat}");
        assert!(sloped < 0.2 * flat, "{sloped} against {flat}");
    }

    #[test]
    fn a_split_sources_children_carry_its_factor_between() {
        // A unit square facing up and a unit wall standing on its edge x = 0, facing +x: the
        // kernel rises steeply toward the shared edge, where quadrature errors are largest.
        let mut h = unit_square_and([
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 1.0),
            Vec3::new(0.0, 0.0, 1.0),
        ]);
        let (floor, wall) = (h.roots_of(0)[0], h.roots_of(1)[0]);
        assert!(h.node(floor).normal.z > 0.99 && h.node(wall).normal.x > 0.99);
        let whole = patch_estimate(&h, floor, wall).factor;
        let first = h.subdivide(wall);
        let parts: Vec<f64> = (factors(&h, floor, first..first + 4).iter())
            .map(|p| p.0)
            .collect();
        // The kernel is additive over the source and the receiver's points are the same, so
        // the children's factors add up to the whole's (perpendicular squares: 0.20004),
        // up to the quadrature of the parts far from a point (6e-6 here).
        let sum: f64 = parts.iter().sum();
        assert!((sum - whole).abs() < 1e-4 * whole, "{sum} vs {whole}");
        assert!((whole - 0.20004).abs() < 0.03, "{whole}");
        // The two children along the shared edge take most of it.
        let mut sorted = parts.clone();
        sorted.sort_by(f64::total_cmp);
        assert!(sorted[2] + sorted[3] > 0.6 * sum, "{parts:?}");
    }

    #[test]
    fn a_sources_first_moment_carries_its_variation() {
        // A unit floor facing up, and a unit square 2 m above and beside it facing down,
        // split into 16 leaves whose radiosity rises across it, B = 1 + 2 x: what the floor
        // gathers from the leaves, against the source's mean with and without its moment.
        let (mut b, m) = crate::scene::unit_square_builder();
        let (x0, z) = (0.5, 2.0);
        b.face(
            "source",
            vec![
                Vec3::new(x0, 0.0, z),
                Vec3::new(x0, 1.0, z),
                Vec3::new(x0 + 1.0, 1.0, z),
                Vec3::new(x0 + 1.0, 0.0, z),
            ],
            m,
        );
        let scene = b.build().unwrap();
        let mut h = Hierarchy::new(&scene);
        let (floor, source) = (h.roots_of(0)[0], h.roots_of(1)[0]);
        assert!(h.node(floor).normal.z > 0.99 && h.node(source).normal.z < -0.99);
        let first = h.subdivide(source);
        let leaves: Vec<NodeId> = (first..first + 4)
            .flat_map(|c| {
                let k = h.subdivide(c);
                k..k + 4
            })
            .collect();
        let radiosity = |id: NodeId| 1.0 + 2.0 * (h.node(id).centre.x - x0) as f64;
        let exact: f64 = (factors(&h, floor, leaves.iter().copied()).iter())
            .zip(&leaves)
            .map(|((f, _), &l)| f * radiosity(l))
            .sum();
        let s = h.node(source);
        let mean: f64 = leaves.iter().map(|&l| radiosity(l)).sum::<f64>() / 16.0;
        let moment: DVec3 = (leaves.iter())
            .map(|&l| {
                let n = h.node(l);
                (n.centre - s.centre).as_dvec3() * (n.area as f64 * (radiosity(l) - mean))
            })
            .sum();
        let plain = patch_estimate(&h, floor, source).factor * mean;
        let g = moment_gradient(&h, floor, source).expect("far enough");
        let corrected = plain + g.dot(moment);
        // Measured: the mean alone is 3.0 % high (the source's bright side is the farther),
        // with the moment 0.37 % low. At half the height, 8.0 % and 2.6 %: what is left is
        // the kernel's curvature over the source, which grows as it comes near.
        let (e_plain, e_corrected) = (plain / exact - 1.0, corrected / exact - 1.0);
        assert!(e_plain > 0.02, "{e_plain}");
        assert!(
            e_corrected.abs() < 0.2 * e_plain,
            "{e_corrected} vs {e_plain}"
        );
        // A leaf has no variation to carry.
        assert!(moment_gradient(&h, floor, leaves[0]).is_none());
    }
}
