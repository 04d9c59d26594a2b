//! Reconstruction: from element radiosities `B_j` to radiosity at the vertices of a display
//! mesh, interpolated linearly (Gouraud) across its triangles. Two methods:
//!
//! - [`Method::Average`]: the vertex takes the area-weighted mean of the solution elements of
//!   its surface around it, `B_v = sum_e A_e B_e / sum_e A_e` (the display mesh is the
//!   solution mesh). Cheap; smooths, and biases values on surface borders toward the
//!   interior.
//! - [`Method::Gather`] (default): a final gather evaluates the radiosity equation at the
//!   vertex itself from the element solution,
//!   `B(x) = E(x) + rho(x) * sum_j F(x -> j) V(x, j) B_j`,
//!   with the closed-form point-to-polygon kernel and shadow rays. The display mesh may be
//!   finer than the solution mesh.
//!
//! A higher-order solution is gathered the same way, from its field at the sub-cells that
//! integrated the basis, `B(y_s) = sum_a N_a(y_s) B_a`; in place of the average it is shown
//! at its nodes ([`nodal`]).
//!
//! Vertices are never shared between surfaces, so nothing bleeds across surfaces, materials
//! or creases.

pub mod hierarchical;
pub mod nodal;

use crate::form_factor::sample::Rng;
use crate::form_factor::{ElementGeometry, Receiver, Scratch, TransferContext, BURIED_FRACTION};
use crate::mesh::Mesh;
use crate::progress::{Progress, Stage};
use crate::scene::Scene;
use crate::solve::hierarchical::HierarchicalSolution;
use crate::visibility::Visibility;
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// A triangle mesh carrying per-vertex radiosity, ready for display and export.
///
/// Vertices are duplicated wherever radiosity is discontinuous (surface borders,
/// creases, material changes), so a vertex belongs to exactly one surface.
#[derive(Clone, Debug, Default)]
pub struct LitMesh {
    /// Vertex positions, metres.
    pub positions: Vec<Vec3>,
    /// Unit front-side normal of each vertex.
    pub normals: Vec<Vec3>,
    /// Outgoing radiosity B of each vertex, W/m^2, linear RGB.
    pub radiosity: Vec<[f32; 3]>,
    /// Triangles as vertex indices, counter-clockwise seen from the front side.
    pub triangles: Vec<[u32; 3]>,
}

/// How vertex radiosity is obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Area-weighted average of the surrounding elements.
    Average,
    /// Final gather of the radiosity equation at each vertex.
    Gather,
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "average" => Ok(Method::Average),
            "gather" => Ok(Method::Gather),
            _ => Err(format!("unknown reconstruction '{s}' (average, gather)")),
        }
    }
}

/// Reconstruction settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReconstructSettings {
    /// Method. Default gather.
    pub method: Method,
    /// Display elements per solution element edge (gather only): the display mesh has
    /// edges this many times shorter. Default 1.
    pub display_subdivision: usize,
    /// Shadow rays per vertex-element pair that could be blocked (gather). Default 16.
    pub shadow_rays: usize,
}

impl Default for ReconstructSettings {
    fn default() -> Self {
        ReconstructSettings {
            method: Method::Gather,
            display_subdivision: 1,
            shadow_rays: 16,
        }
    }
}

/// What reconstruction did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ReconstructReport {
    /// Display vertices.
    pub vertices: usize,
    /// Display triangles.
    pub triangles: usize,
    /// Shadow rays cast by the gather.
    pub rays: u64,
    /// Vertices that see almost nothing (inside a solid, under an object) and took their
    /// visible neighbours' mean.
    pub buried_vertices: usize,
    /// Wall-clock time, s.
    pub seconds: f64,
}

impl ReconstructReport {
    /// The report of a display that cast no rays: `lit`'s counts, timed from `start`.
    pub fn without_rays(lit: &LitMesh, start: Instant) -> ReconstructReport {
        ReconstructReport {
            vertices: lit.positions.len(),
            triangles: lit.triangles.len(),
            rays: 0,
            buried_vertices: 0,
            seconds: start.elapsed().as_secs_f64(),
        }
    }
}

/// Triangles and per-vertex normals of a mesh's elements (quads split along 0-2).
fn display_topology(mesh: &Mesh) -> (Vec<[u32; 3]>, Vec<Vec3>) {
    let mut triangles = Vec::with_capacity(mesh.elements.len() * 2);
    let mut normals = vec![Vec3::ZERO; mesh.nodes.len()];
    for e in &mesh.elements {
        let c = e.corners();
        triangles.push([c[0], c[1], c[2]]);
        if c.len() == 4 {
            triangles.push([c[0], c[2], c[3]]);
        }
        for &v in c {
            normals[v as usize] += e.normal * e.area;
        }
    }
    (
        triangles,
        normals.into_iter().map(|n| n.normalize_or_zero()).collect(),
    )
}

/// Vertex radiosity by area-weighted averaging over the solution mesh. Nodes on a surface's
/// border have elements on one side only, so their average is the value half an element
/// inside; they are extrapolated linearly through the element centroid instead: from a quad,
/// `B_v = 2 B_e - B_opposite`, from a triangle `B_v = 3 B_e - B_a - B_b`, using only elements
/// whose other nodes are interior, averaged. Linear fields are reproduced exactly, borders
/// and corners included.
pub fn average(mesh: &Mesh, radiosity: &[[f64; 3]]) -> LitMesh {
    let n = mesh.nodes.len();
    let mut sum = vec![[0.0f64; 3]; n];
    let mut weight = vec![0.0f64; n];
    for (e, b) in mesh.elements.iter().zip(radiosity) {
        for &v in e.corners() {
            for c in 0..3 {
                sum[v as usize][c] += e.area as f64 * b[c];
            }
            weight[v as usize] += e.area as f64;
        }
    }
    let mut value: Vec<[f64; 3]> = sum
        .iter()
        .zip(&weight)
        .map(|(s, &w)| s.map(|x| if w > 0.0 { x / w } else { 0.0 }))
        .collect();

    // Border nodes: on an edge that only one element uses (nodes are per surface).
    let mut edge_uses: HashMap<(u32, u32), u32> = HashMap::new();
    for e in &mesh.elements {
        let c = e.corners();
        for k in 0..c.len() {
            let (a, b) = (c[k], c[(k + 1) % c.len()]);
            *edge_uses.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let mut border = vec![false; n];
    for (&(a, b), &uses) in &edge_uses {
        if uses == 1 {
            border[a as usize] = true;
            border[b as usize] = true;
        }
    }
    // First from elements whose other nodes are interior, then, pass by pass, from elements
    // whose other nodes were extrapolated before (nodes near corners).
    let mut known: Vec<bool> = border.iter().map(|b| !b).collect();
    loop {
        let mut extrapolated = vec![[0.0f64; 3]; n];
        let mut count = vec![0u32; n];
        for (e, b) in mesh.elements.iter().zip(radiosity) {
            let c = e.corners();
            for (k, &v) in c.iter().enumerate() {
                if known[v as usize] {
                    continue;
                }
                // The nodes that, with v, have the centroid as their mean.
                let others: &[u32] = if c.len() == 4 {
                    &c[(k + 2) % 4..(k + 2) % 4 + 1]
                } else {
                    &[c[(k + 1) % 3], c[(k + 2) % 3]]
                };
                if others.iter().any(|&o| !known[o as usize]) {
                    continue;
                }
                let weight = others.len() as f64 + 1.0;
                for ch in 0..3 {
                    let rest: f64 = others.iter().map(|&o| value[o as usize][ch]).sum();
                    extrapolated[v as usize][ch] += (weight * b[ch] - rest).max(0.0);
                }
                count[v as usize] += 1;
            }
        }
        if count.iter().all(|&c| c == 0) {
            break;
        }
        for v in 0..n {
            if count[v] > 0 {
                value[v] = extrapolated[v].map(|x| x / count[v] as f64);
                known[v] = true;
            }
        }
    }
    let (triangles, normals) = display_topology(mesh);
    LitMesh {
        positions: mesh.nodes.clone(),
        normals,
        radiosity: value.iter().map(|b| b.map(|x| x as f32)).collect(),
        triangles,
    }
}

/// [`average`] with its report, timed from `start`.
pub fn averaged(
    mesh: &Mesh,
    radiosity: &[[f64; 3]],
    start: Instant,
) -> (LitMesh, ReconstructReport) {
    let lit = average(mesh, radiosity);
    let report = ReconstructReport::without_rays(&lit, start);
    (lit, report)
}

/// One vertex's gather.
struct Gathered {
    radiosity: [f32; 3],
    rays: u64,
    buried: bool,
}

/// An element solution to gather from.
pub struct ElementSolution<'a> {
    /// Element geometry.
    pub geometry: &'a [ElementGeometry],
    /// Element radiosity, W/m^2.
    pub radiosity: &'a [[f64; 3]],
}

/// Vertex radiosity by a final gather at the nodes of `display` from an element solution.
pub fn gather(
    scene: &Scene,
    display: &Mesh,
    solution: &ElementSolution,
    context: &TransferContext,
    seed: u64,
    progress: &Progress,
) -> (LitMesh, ReconstructReport) {
    let (geometry, radiosity) = (solution.geometry, solution.radiosity);
    gather_with(display, progress, |v, x, normal, polygon| {
        let material = &scene.materials[scene.polygons[polygon as usize].material as usize];
        let points = [(x, 1.0)];
        let receiver = Receiver {
            points: &points,
            normal,
            polygon,
        };
        let mut scratch = Scratch::default();
        let mut irradiance = [0.0f64; 3];
        let (mut rays, mut seen, mut unoccluded) = (0u64, 0.0, 0.0);
        context.for_each_source(
            &receiver,
            v as u64,
            geometry,
            seed ^ 0x6761_7468_6572,
            &mut scratch,
            |j, t| {
                rays += t.rays as u64;
                seen += t.factor;
                unoccluded += t.unoccluded;
                for c in 0..3 {
                    irradiance[c] += t.factor * radiosity[j][c];
                }
            },
        );
        let exitance = material.exitance();
        Gathered {
            radiosity: std::array::from_fn(|c| {
                (exitance[c] as f64 + material.reflectance[c] as f64 * irradiance[c]) as f32
            }),
            rays,
            buried: seen < BURIED_FRACTION * unoccluded,
        }
    })
}

/// Evaluates `at(vertex, point, normal, polygon)` at every node of `display` (nudged a hair
/// into its surface) and builds the lit mesh; buried vertices take their visible
/// neighbours' mean.
fn gather_with(
    display: &Mesh,
    progress: &Progress,
    at: impl Fn(usize, DVec3, DVec3, u32) -> Gathered + Sync,
) -> (LitMesh, ReconstructReport) {
    let start = Instant::now();
    let (triangles, normals) = display_topology(display);
    // Per node: a polygon it lies on and the mean centroid of that polygon's elements
    // around it, used to nudge border nodes a hair (1 % of the way) into the polygon, where
    // kernel and rays are well defined. Only that polygon's: a node of a curved surface is
    // shared by several polygons, and the mean of all their centroids may lie on another
    // one, where the point is then found on none (inside a tessellated sphere, the ring of
    // nodes around each pole read black).
    let mut polygon = vec![u32::MAX; display.nodes.len()];
    let mut centroid_sum = vec![DVec3::ZERO; display.nodes.len()];
    let mut count = vec![0u32; display.nodes.len()];
    for e in &display.elements {
        for &v in e.corners() {
            let v = v as usize;
            if polygon[v] == u32::MAX {
                polygon[v] = e.polygon;
            }
            if polygon[v] == e.polygon {
                centroid_sum[v] += e.centroid.as_dvec3();
                count[v] += 1;
            }
        }
    }
    polygon
        .iter_mut()
        .filter(|p| **p == u32::MAX)
        .for_each(|p| *p = 0);
    let done = AtomicUsize::new(0);
    let total = display.nodes.len();
    progress.start(Stage::Gather, total as u64);
    let results: Vec<Gathered> = (0..total)
        .into_par_iter()
        .map(|v| {
            let x = display.nodes[v].as_dvec3();
            let toward = centroid_sum[v] / count[v].max(1) as f64 - x;
            let g = at(v, x + toward * 1e-2, normals[v].as_dvec3(), polygon[v]);
            let k = done.fetch_add(1, Ordering::Relaxed) + 1;
            if k % 64 == 0 {
                progress.advance(Stage::Gather, k as u64);
            }
            g
        })
        .collect();
    progress.finish(Stage::Gather);
    let mut radiosity: Vec<[f32; 3]> = results.iter().map(|r| r.radiosity).collect();
    // Buried vertices (under a block standing on the floor) are never seen, but their
    // darkness would be interpolated into the visible side of every triangle that crosses
    // the contact line: they take the mean of their visible neighbours instead.
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); total];
    for t in &triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            neighbours[a as usize].push(b);
            neighbours[b as usize].push(a);
        }
    }
    let mut buried_vertices = 0;
    for v in (0..total).filter(|&v| results[v].buried) {
        buried_vertices += 1;
        let open: Vec<u32> = neighbours[v]
            .iter()
            .copied()
            .filter(|&u| !results[u as usize].buried)
            .collect();
        if !open.is_empty() {
            radiosity[v] = std::array::from_fn(|c| {
                open.iter()
                    .map(|&u| results[u as usize].radiosity[c])
                    .sum::<f32>()
                    / open.len() as f32
            });
        }
    }
    let lit = LitMesh {
        positions: display.nodes.clone(),
        normals,
        radiosity,
        triangles,
    };
    let report = ReconstructReport {
        vertices: lit.positions.len(),
        triangles: lit.triangles.len(),
        rays: results.iter().map(|r| r.rays).sum(),
        buried_vertices,
        seconds: start.elapsed().as_secs_f64(),
    };
    (lit, report)
}

/// Vertex radiosity of a hierarchical solution at the nodes of `display`: each vertex
/// gathers over the links of the patches that contain it
/// ([`hierarchical::radiosity_at`]), so the display mesh needs no relation to the
/// adaptive leaves and has no T-vertex cracks.
pub fn gather_hierarchical(
    solution: &HierarchicalSolution,
    display: &Mesh,
    visibility: &Visibility,
    shadow_rays: usize,
    seed: u64,
    progress: &Progress,
) -> (LitMesh, ReconstructReport) {
    let offset = solution.ray_offset;
    gather_with(display, progress, |v, x, normal, polygon| {
        let mut rng = Rng::for_pair(seed ^ 0x6761_7468_6572, v as u64, 0);
        let p = hierarchical::radiosity_at(
            solution,
            &hierarchical::Point { x, normal, polygon },
            visibility,
            shadow_rays,
            offset,
            &mut rng,
        );
        Gathered {
            radiosity: p.radiosity.map(|b| b as f32),
            rays: p.rays,
            buried: p.seen < BURIED_FRACTION * p.unoccluded,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{mesh, Resolution};

    #[test]
    fn averaging_reproduces_linear_fields_up_to_the_border() {
        let (mut b, m) = crate::scene::unit_square_builder();
        b.face(
            "t",
            vec![
                Vec3::new(2.0, 0.0, 0.0),
                Vec3::new(3.0, 0.0, 0.0),
                Vec3::new(2.0, 1.0, 0.0),
            ],
            m,
        );
        let scene = b.build().unwrap();
        let (mesh, _) = mesh(&scene, Resolution::ElementSize(0.25)).unwrap();
        let field = |p: Vec3| 1.0 + 2.0 * p.x as f64 + 0.5 * p.y as f64;
        let radiosity: Vec<[f64; 3]> = mesh
            .elements
            .iter()
            .map(|e| [field(e.centroid); 3])
            .collect();
        let lit = average(&mesh, &radiosity);
        for (p, b) in lit.positions.iter().zip(&lit.radiosity) {
            assert!(
                (b[0] as f64 - field(*p)).abs() < 1e-5,
                "at {p}: {} vs {}",
                b[0],
                field(*p)
            );
        }
    }
}
