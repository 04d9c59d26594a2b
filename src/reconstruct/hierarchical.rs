//! Radiosity of a hierarchical solution at any point of the scene's surfaces:
//!
//! ```text
//! B(x) = E(x) + rho(x) * (H_clusters(x) + sum over the patches P containing x,
//!                          sum over links P <- S of  F(x -> S) V(x, S) B_S),
//! ```
//!
//! the links of every patch that contains `x` evaluated at `x` itself: the closed-form
//! point-to-polygon kernel for patch sources, the point formula for cluster sources, and
//! `H_clusters` the irradiance pushed down from the clusters above. Links found partly
//! visible cast their shadow rays again from `x`.

use crate::form_factor::kernel;
use crate::form_factor::link::Link;
use crate::form_factor::sample::{self, Rng};
use crate::mesh::hierarchy::{axis_weights, NodeId, NO_NODE};
use crate::solve::hierarchical::HierarchicalSolution;
use crate::visibility::Visibility;
use glam::DVec3;
use std::f64::consts::PI;

/// Sources nearer the point than this many times their radius are taken from their
/// children.
const NEAR: f64 = 3.0;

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
    let mut out = PointRadiosity::default();
    let Some(leaf) = h.locate(point.polygon, point.x.as_vec3()) else {
        return out;
    };
    let material = h.node(leaf).material;
    let (rho, e) = (solution.reflectance(material), solution.exitance(material));
    let mut irradiance = [0.0f64; 3];
    let mut targets = Vec::new();
    let mut id = leaf;
    let mut root = leaf;
    while id != NO_NODE && h.node(id).is_patch() {
        for l in solution.links_of(id) {
            let c = contribution(
                solution,
                point,
                l,
                visibility,
                shadow_rays,
                offset,
                rng,
                &mut targets,
                &mut out,
            );
            for k in 0..3 {
                irradiance[k] += c[k];
            }
        }
        root = id;
        id = h.node(id).parent;
    }
    let from = solution.from_clusters(root);
    out.radiosity = std::array::from_fn(|k| e[k] + rho[k] * (irradiance[k] + from[k]));
    out
}

/// One link's irradiance at the point.
#[allow(clippy::too_many_arguments)]
fn contribution(
    solution: &HierarchicalSolution,
    point: &Point,
    l: &Link,
    visibility: &Visibility,
    shadow_rays: usize,
    offset: f64,
    rng: &mut Rng,
    targets: &mut Vec<DVec3>,
    out: &mut PointRadiosity,
) -> [f64; 3] {
    let h = &solution.hierarchy;
    let s = h.node(l.source);
    if l.visibility.is_nan() {
        return [0.0; 3];
    }
    if !s.is_patch() {
        let u = s.centre.as_dvec3() - point.x;
        let d2 = u.length_squared();
        let cos = point.normal.dot(u) / d2.sqrt();
        if cos <= 0.0 {
            return [0.0; 3];
        }
        let w = axis_weights((-u / d2.sqrt()).as_vec3());
        let i = solution.cluster_intensity(l.source, &w);
        let f = l.visibility as f64 * cos / (PI * d2);
        return i.map(|x| f * x);
    }
    let mut sum = [0.0; 3];
    patch_source(
        solution,
        point,
        l.source,
        l.visibility,
        visibility,
        shadow_rays,
        offset,
        rng,
        targets,
        out,
        &mut sum,
    );
    sum
}

/// Adds the irradiance at the point from patch `id` (seen with link visibility `v`) to `sum`.
/// A source close to the point compared with its size is taken from its children, so
/// that the radiosity varying across it (near a contact line) is resolved at the point.
#[allow(clippy::too_many_arguments)]
fn patch_source(
    solution: &HierarchicalSolution,
    point: &Point,
    id: NodeId,
    v: f32,
    visibility: &Visibility,
    shadow_rays: usize,
    offset: f64,
    rng: &mut Rng,
    targets: &mut Vec<DVec3>,
    out: &mut PointRadiosity,
    sum: &mut [f64; 3],
) {
    let h = &solution.hierarchy;
    let s = h.node(id);
    if s.children != NO_NODE && point.x.distance(s.centre.as_dvec3()) < NEAR * s.radius as f64 {
        for c in s.children..s.children + 4 {
            patch_source(
                solution,
                point,
                c,
                v,
                visibility,
                shadow_rays,
                offset,
                rng,
                targets,
                out,
                sum,
            );
        }
        return;
    }
    let (corners, len) = s.corners_f64();
    let corners = &corners[..len];
    let normal = s.normal.as_dvec3();
    let f = kernel::point_to_polygon(point.x, point.normal, corners, normal);
    if f <= 0.0 {
        return;
    }
    out.unoccluded += f;
    let v = if v > 0.0 && v < 1.0 && shadow_rays > 0 {
        sample::stratified_points(corners, shadow_rays, rng, targets);
        let from = point.x + point.normal * offset;
        let (mut cast, mut arrived) = (0u32, 0u32);
        for t in targets.iter() {
            if (*t - point.x).dot(point.normal) <= 0.0 {
                continue;
            }
            cast += 1;
            let to = *t + normal * offset;
            arrived += !visibility.occluded(from.as_vec3(), to.as_vec3()) as u32;
        }
        out.rays += cast as u64;
        if cast == 0 {
            1.0
        } else {
            arrived as f64 / cast as f64
        }
    } else {
        v as f64
    };
    out.seen += f * v;
    let b = solution.radiosity[id as usize];
    for k in 0..3 {
        sum[k] += f * v * b[k];
    }
}
