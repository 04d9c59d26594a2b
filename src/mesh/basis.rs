//! Basis functions of higher-order elements and the nodes they put on a mesh.
//!
//! Inside element e the radiosity is `B(y) = sum_a N_a(y) B_{n(e,a)}`, with `N_a` the shape
//! functions of the basis and `n(e, a)` the element's a-th node:
//!
//! | basis | nodes per quad / triangle | shape functions (quad: bilinear map `(u, v)`; triangle: barycentric `l`) |
//! | --- | --- | --- |
//! | constant | 1 / 1 (centroid) | `1` |
//! | bilinear | 4 / 3 (corners) | `(1-u)(1-v)`, `u(1-v)`, `uv`, `(1-u)v`; `l_k` |
//! | quadratic | 9 / 6 (+ edge midpoints, quad centre) | tensor products of `L_0 = (1-t)(1-2t)`, `L_m = 4t(1-t)`, `L_1 = t(2t-1)`; `l_k(2 l_k - 1)`, `4 l_k l_m` |
//!
//! The shape functions sum to one everywhere (partition of unity), so a constant field is
//! represented exactly and the rows of the node coupling sum to one in a closed scene.
//! Nodes are shared by the elements of one surface that meet at them and face the same way
//! (coplanar polygons of a surface), so the field is continuous across element borders
//! within a surface; nodes are never shared across surfaces or creases.
//!
//! [`SubCells`] splits each element into `m x m` sub-cells, each carrying the element's
//! shape functions at its centroid: the point-to-polygon kernel of a sub-cell times those
//! values integrates `F(x -> dA) N_a` over the element (midpoint rule, exact for constant
//! `N_a`), and the sub-cell areas times them give the basis integrals `∫ N_a dA`.

use super::{Element, Mesh, NO_NODE};
use crate::form_factor::sample::map_to_element;
use crate::scene::{MaterialId, SurfaceId};
use glam::{DVec3, Vec3};
use std::collections::HashMap;

/// Most nodes an element can have (quadratic quad).
pub const MAX_LOCAL_NODES: usize = 9;

/// How radiosity varies inside an element.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Basis {
    /// One value per element, at its centroid.
    #[default]
    Constant,
    /// Values at the corners, interpolated bilinearly (quads) or linearly (triangles).
    Bilinear,
    /// Values at the corners, edge midpoints and (quads) centre, interpolated quadratically.
    Quadratic,
}

impl std::str::FromStr for Basis {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "constant" => Ok(Basis::Constant),
            "bilinear" => Ok(Basis::Bilinear),
            "quadratic" => Ok(Basis::Quadratic),
            _ => Err(format!(
                "unknown basis '{s}' (constant, bilinear, quadratic)"
            )),
        }
    }
}

impl std::fmt::Display for Basis {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(match self {
            Basis::Constant => "constant",
            Basis::Bilinear => "bilinear",
            Basis::Quadratic => "quadratic",
        })
    }
}

impl Basis {
    /// Nodes of an element with `corners` corners (3 or 4).
    pub fn local_nodes(self, corners: usize) -> usize {
        match (self, corners) {
            (Basis::Constant, _) => 1,
            (Basis::Bilinear, c) => c,
            (Basis::Quadratic, 4) => 9,
            (Basis::Quadratic, _) => 6,
        }
    }

    /// Sub-cells per element edge for the kernel's integration of the shape functions: the
    /// midpoint rule's error falls as `1/m^2`, and a quadratic varies more within a cell.
    pub fn subcells(self) -> usize {
        match self {
            Basis::Constant => 1,
            Basis::Bilinear => 2,
            Basis::Quadratic => 3,
        }
    }

    /// Shape function values at local coordinates `(u, v)`: for quads the bilinear map of
    /// [`map_to_element`], for triangles `y = c0 + u (c1 - c0) + v (c2 - c0)`. Local node
    /// order: corners, then midpoints of edges `(0,1), (1,2), ...`, then the quad's centre.
    pub fn shape(self, corners: usize, u: f64, v: f64) -> [f64; MAX_LOCAL_NODES] {
        let mut n = [0.0; MAX_LOCAL_NODES];
        match (self, corners) {
            (Basis::Constant, _) => n[0] = 1.0,
            (Basis::Bilinear, 4) => n[..4].copy_from_slice(&[
                (1.0 - u) * (1.0 - v),
                u * (1.0 - v),
                u * v,
                (1.0 - u) * v,
            ]),
            (Basis::Bilinear, _) => n[..3].copy_from_slice(&[1.0 - u - v, u, v]),
            (Basis::Quadratic, 4) => {
                let l = |t: f64| {
                    [
                        (1.0 - t) * (1.0 - 2.0 * t),
                        4.0 * t * (1.0 - t),
                        t * (2.0 * t - 1.0),
                    ]
                };
                let (a, b) = (l(u), l(v));
                n = [
                    a[0] * b[0],
                    a[2] * b[0],
                    a[2] * b[2],
                    a[0] * b[2],
                    a[1] * b[0],
                    a[2] * b[1],
                    a[1] * b[2],
                    a[0] * b[1],
                    a[1] * b[1],
                ];
            }
            (Basis::Quadratic, _) => {
                let l = [1.0 - u - v, u, v];
                for k in 0..3 {
                    n[k] = l[k] * (2.0 * l[k] - 1.0);
                    n[3 + k] = 4.0 * l[k] * l[(k + 1) % 3];
                }
            }
        }
        n
    }

    /// Local coordinates of an element's nodes (see [`Basis::shape`]).
    pub fn node_coordinates(self, corners: usize) -> Vec<(f64, f64)> {
        type Points = &'static [(f64, f64)];
        let (c, m): (Points, Points) = if corners == 4 {
            (
                &[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)],
                &[(0.5, 0.0), (1.0, 0.5), (0.5, 1.0), (0.0, 0.5), (0.5, 0.5)],
            )
        } else {
            (
                &[(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)],
                &[(0.5, 0.0), (0.5, 0.5), (0.0, 0.5)],
            )
        };
        match self {
            Basis::Constant if corners == 4 => vec![(0.5, 0.5)],
            Basis::Constant => vec![(1.0 / 3.0, 1.0 / 3.0)],
            Basis::Bilinear => c.to_vec(),
            Basis::Quadratic => c.iter().chain(m).copied().collect(),
        }
    }
}

/// Point of an element at local coordinates `(u, v)` (see [`Basis::shape`]).
pub fn local_point(corners: &[DVec3], u: f64, v: f64) -> DVec3 {
    if corners.len() == 4 {
        map_to_element(corners, u, v)
    } else {
        corners[0] + (corners[1] - corners[0]) * u + (corners[2] - corners[0]) * v
    }
}

/// The nodes of a basis on a mesh: the unknowns of the collocation system.
#[derive(Clone, Debug)]
pub struct NodalMesh {
    /// Basis.
    pub basis: Basis,
    /// Node positions, m.
    pub positions: Vec<Vec3>,
    /// Collocation points: the positions moved a hair (0.1 % of the way to the centre of
    /// their elements) into their surface, so that a node on a crease is strictly in front
    /// of the neighbouring surface, where kernel and rays are well defined.
    pub collocation: Vec<DVec3>,
    /// Unit front normal of each node.
    pub normals: Vec<Vec3>,
    /// A polygon each node lies on.
    pub polygon: Vec<u32>,
    /// Surface of each node.
    pub surface: Vec<SurfaceId>,
    /// Material of each node.
    pub material: Vec<MaterialId>,
    /// Nodes of each element, in local order ([`Basis::shape`]); unused entries `NO_NODE`.
    pub element_nodes: Vec<[u32; MAX_LOCAL_NODES]>,
    /// Nodes sharing an element with each node.
    pub neighbours: Vec<Vec<u32>>,
    /// Bilinear nodes that hang on an unsplit neighbour's edge (after local refinement),
    /// each with the free nodes and weights whose combination its value must be so that
    /// the field stays continuous: `B_node = sum w_k B_k`. Sorted by node.
    pub constraints: Vec<(u32, Vec<(u32, f64)>)>,
    /// The same nodes where they lie: (element, edge from corner k to k + 1, position
    /// along it, node), sorted, so the display can take them into the element's outline.
    pub edge_nodes: Vec<(u32, u32, f64, u32)>,
}

impl NodalMesh {
    /// The nodes of `basis` on `mesh`.
    pub fn new(mesh: &Mesh, basis: Basis) -> Self {
        let mut nodal = NodalMesh {
            basis,
            positions: Vec::new(),
            collocation: Vec::new(),
            normals: Vec::new(),
            polygon: Vec::new(),
            surface: Vec::new(),
            material: Vec::new(),
            element_nodes: Vec::with_capacity(mesh.elements.len()),
            neighbours: Vec::new(),
            constraints: Vec::new(),
            edge_nodes: Vec::new(),
        };
        // (mesh node a, mesh node b) -> nodes there, one per facing direction: a corner is
        // (a, a), an edge midpoint (min, max); centres are never shared.
        let mut lookup: HashMap<(u32, u32), Vec<(Vec3, u32)>> = HashMap::new();
        let mut centre_sum: Vec<DVec3> = Vec::new();
        let mut centre_count: Vec<u32> = Vec::new();
        for e in &mesh.elements {
            let (p, len) = mesh.corner_positions(e);
            let corners = e.corners();
            let mut ids = [NO_NODE; MAX_LOCAL_NODES];
            for (a, &(u, v)) in basis.node_coordinates(len).iter().enumerate() {
                let key = if basis == Basis::Constant || (a >= len && a == 2 * len) {
                    None
                } else if a < len {
                    Some((corners[a], corners[a]))
                } else {
                    let (x, y) = (corners[a - len], corners[(a - len + 1) % len]);
                    Some((x.min(y), x.max(y)))
                };
                let found = key.and_then(|k| {
                    lookup
                        .get(&k)
                        .and_then(|list| list.iter().find(|(n, _)| n.dot(e.normal) > 0.999))
                        .map(|&(_, id)| id)
                });
                let id = found.unwrap_or_else(|| {
                    let id = nodal.positions.len() as u32;
                    nodal.positions.push(local_point(&p[..len], u, v).as_vec3());
                    nodal.normals.push(e.normal);
                    nodal.polygon.push(e.polygon);
                    nodal.surface.push(e.surface);
                    nodal.material.push(e.material);
                    centre_sum.push(DVec3::ZERO);
                    centre_count.push(0);
                    if let Some(k) = key {
                        lookup.entry(k).or_default().push((e.normal, id));
                    }
                    id
                });
                centre_sum[id as usize] += e.centroid.as_dvec3();
                centre_count[id as usize] += 1;
                ids[a] = id;
            }
            nodal.element_nodes.push(ids);
        }
        nodal.collocation = nodal
            .positions
            .iter()
            .enumerate()
            .map(|(i, x)| {
                let x = x.as_dvec3();
                let centre = centre_sum[i] / centre_count[i].max(1) as f64;
                x + (centre - x) * 1e-3
            })
            .collect();
        if basis == Basis::Bilinear {
            (nodal.constraints, nodal.edge_nodes) = hanging_constraints(mesh, &lookup);
        }
        nodal.neighbours = vec![Vec::new(); nodal.positions.len()];
        for ids in &nodal.element_nodes {
            let ids: Vec<u32> = ids.iter().copied().filter(|&n| n != NO_NODE).collect();
            for &a in &ids {
                for &b in &ids {
                    if a != b && !nodal.neighbours[a as usize].contains(&b) {
                        nodal.neighbours[a as usize].push(b);
                    }
                }
            }
        }
        nodal
    }

    /// Sets every constrained node to the combination of free nodes it must equal.
    pub fn apply_constraints(&self, values: &mut [[f64; 3]]) {
        for (node, masters) in &self.constraints {
            let mut v = [0.0; 3];
            for &(k, w) in masters {
                for c in 0..3 {
                    v[c] += w * values[k as usize][c];
                }
            }
            values[*node as usize] = v;
        }
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there are no nodes.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Nodes of element `e`.
    pub fn nodes_of(&self, e: usize) -> impl Iterator<Item = u32> + '_ {
        self.element_nodes[e]
            .iter()
            .copied()
            .take_while(|&n| n != NO_NODE)
    }

    /// Radiosity at local coordinates `(u, v)` of element `e` of `mesh`, from nodal values.
    pub fn value_at(&self, mesh: &Mesh, e: usize, u: f64, v: f64, values: &[[f64; 3]]) -> [f64; 3] {
        let n = self.basis.shape(mesh.elements[e].corner_count(), u, v);
        let mut out = [0.0; 3];
        for (a, node) in self.nodes_of(e).enumerate() {
            for c in 0..3 {
                out[c] += n[a] * values[node as usize][c];
            }
        }
        out
    }
}

/// The bilinear constraints of the nodes hanging on element edges: a node at `t` along an
/// edge from corner `a` to `b` takes `(1 - t) B_a + t B_b`, the value the coarse element
/// shows there (bilinear shape functions are linear along an edge). A corner may hang in
/// turn on a coarser edge, so masters are resolved to free nodes.
#[allow(clippy::type_complexity)]
fn hanging_constraints(
    mesh: &Mesh,
    lookup: &HashMap<(u32, u32), Vec<(Vec3, u32)>>,
) -> (Vec<(u32, Vec<(u32, f64)>)>, Vec<(u32, u32, f64, u32)>) {
    let at = |node: u32, normal: Vec3| {
        lookup.get(&(node, node)).and_then(|list| {
            list.iter()
                .find(|(n, _)| n.dot(normal) > 0.999)
                .map(|&(_, id)| id)
        })
    };
    let mut direct: HashMap<u32, Vec<(u32, f64)>> = HashMap::new();
    let mut edge_nodes = Vec::new();
    for h in super::hanging_nodes(mesh) {
        let element = &mesh.elements[h.element as usize];
        let normal = element.normal;
        if let (Some(m), Some(a), Some(b)) = (
            at(h.node, normal),
            at(h.ends[0], normal),
            at(h.ends[1], normal),
        ) {
            direct
                .entry(m)
                .or_insert_with(|| vec![(a, 1.0 - h.t), (b, h.t)]);
            let edge = element.corners().iter().position(|&c| c == h.ends[0]);
            edge_nodes.push((h.element, edge.unwrap_or(0) as u32, h.t, m));
        }
    }
    edge_nodes.sort_by(|x, y| (x.0, x.1).cmp(&(y.0, y.1)).then(x.2.total_cmp(&y.2)));
    fn resolve(
        node: u32,
        direct: &HashMap<u32, Vec<(u32, f64)>>,
        depth: usize,
        out: &mut Vec<(u32, f64)>,
        weight: f64,
    ) {
        match direct.get(&node) {
            Some(masters) if depth < 64 => {
                for &(k, w) in masters {
                    resolve(k, direct, depth + 1, out, weight * w);
                }
            }
            _ => match out.iter_mut().find(|(k, _)| *k == node) {
                Some(entry) => entry.1 += weight,
                None => out.push((node, weight)),
            },
        }
    }
    let mut constraints: Vec<(u32, Vec<(u32, f64)>)> = direct
        .keys()
        .map(|&node| {
            let mut masters = Vec::new();
            for &(k, w) in &direct[&node] {
                resolve(k, &direct, 1, &mut masters, w);
            }
            (node, masters)
        })
        .collect();
    constraints.sort_by_key(|c| c.0);
    (constraints, edge_nodes)
}

/// How far a higher-order solution departs from its next lower order, over a mesh: an
/// estimate of the lower order's error, and so a bound on the order's own where the
/// expansion converges.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ErrorEstimate {
    /// Per element: the largest difference over its sample points and channels, W/m^2
    /// (left out of serialised reports, which would grow with the mesh).
    #[serde(skip)]
    pub elements: Vec<f64>,
    /// Largest element value, W/m^2.
    pub max: f64,
    /// Area-weighted RMS of the element values, W/m^2.
    pub rms: f64,
    /// `rms` over the area-weighted RMS of the radiosity itself.
    pub relative_rms: f64,
}

impl NodalMesh {
    /// The difference between the solution and its projection onto the next lower order,
    /// element by element: bilinear against the element's mean (constant), quadratic
    /// against the bilinear interpolant of its corner values (its hierarchical surplus).
    /// Sampled at the nodes and between them (a 5 x 5 grid in local coordinates); `None`
    /// for constant elements, which have no lower order.
    pub fn error_estimate(&self, mesh: &Mesh, values: &[[f64; 3]]) -> Option<ErrorEstimate> {
        if self.basis == Basis::Constant {
            return None;
        }
        let grid: Vec<f64> = (0..=4).map(|k| k as f64 / 4.0).collect();
        let mut elements = Vec::with_capacity(mesh.elements.len());
        for (e, element) in mesh.elements.iter().enumerate() {
            let len = element.corner_count();
            let nodes: Vec<u32> = self.nodes_of(e).collect();
            let mean = self.corner_mean(e, len, values);
            let mut worst = 0.0f64;
            for &u in &grid {
                for &v in &grid {
                    if len == 3 && u + v > 1.0 + 1e-12 {
                        continue;
                    }
                    let here = self.value_at(mesh, e, u, v, values);
                    let lower = match self.basis {
                        Basis::Quadratic => {
                            let n = Basis::Bilinear.shape(len, u, v);
                            std::array::from_fn(|c| {
                                (0..len).map(|a| n[a] * values[nodes[a] as usize][c]).sum()
                            })
                        }
                        _ => mean,
                    };
                    for c in 0..3 {
                        worst = worst.max((here[c] - lower[c]).abs());
                    }
                }
            }
            elements.push(worst);
        }
        Some(ErrorEstimate::of_elements(mesh, self, values, elements))
    }

    /// Mean of an element's corner values.
    fn corner_mean(&self, e: usize, len: usize, values: &[[f64; 3]]) -> [f64; 3] {
        let nodes = &self.element_nodes[e][..len];
        std::array::from_fn(|c| {
            nodes.iter().map(|&n| values[n as usize][c]).sum::<f64>() / len as f64
        })
    }
}

impl ErrorEstimate {
    /// The summary of per-element errors (W/m^2), relative to the solution's area-weighted
    /// RMS (taken from each element's corner mean).
    pub fn of_elements(
        mesh: &Mesh,
        nodal: &NodalMesh,
        values: &[[f64; 3]],
        elements: Vec<f64>,
    ) -> ErrorEstimate {
        let (mut sum2, mut value2, mut area) = (0.0, 0.0, 0.0);
        for (e, element) in mesh.elements.iter().enumerate() {
            let mean = nodal.corner_mean(e, element.corner_count(), values);
            let a = element.area as f64;
            sum2 += a * elements[e] * elements[e];
            value2 += a * mean.iter().map(|x| x * x).sum::<f64>() / 3.0;
            area += a;
        }
        let rms = (sum2 / area.max(1e-300)).sqrt();
        let scale = (value2 / area.max(1e-300)).sqrt();
        ErrorEstimate {
            max: elements.iter().copied().fold(0.0, f64::max),
            rms,
            relative_rms: if scale > 0.0 { rms / scale } else { 0.0 },
            elements,
        }
    }
}

/// Share of the estimated squared error that the elements marked for refinement hold
/// (Dörfler's bulk criterion): the fewest elements, largest first, whose squared errors add
/// up to it.
pub const REFINED_SHARE: f64 = 0.8;

/// Elements are not split below this fraction of the mesh's element size.
const SMALLEST_EDGE: f64 = 1.0 / 64.0;

/// The elements to split so that the error falls fastest, given an error per element
/// (W/m^2): each relative to the element's mean radiosity (at least a hundredth of the
/// scene's mean), squared and weighted by its area, as the probes of a lit scene weigh it;
/// the largest are marked until they hold [`REFINED_SHARE`] of the sum. Elements already
/// below `SMALLEST_EDGE` of the element size are left.
pub fn marked(mesh: &Mesh, nodal: &NodalMesh, values: &[[f64; 3]], errors: &[f64]) -> Vec<bool> {
    let level: Vec<f64> = (mesh.elements.iter().enumerate())
        .map(|(e, element)| {
            let mean = nodal.corner_mean(e, element.corner_count(), values);
            mean[0].max(mean[1]).max(mean[2])
        })
        .collect();
    let area: f64 = mesh.total_area().max(1e-300);
    let mean = (mesh.elements.iter().zip(&level))
        .map(|(e, b)| e.area as f64 * b)
        .sum::<f64>()
        / area;
    let smallest = (mesh.element_size * SMALLEST_EDGE).powi(2);
    let mut weighted: Vec<(f64, usize)> = (mesh.elements.iter().enumerate())
        .filter(|(_, e)| e.area as f64 > smallest)
        .map(|(k, e)| {
            let relative = errors[k] / level[k].max(0.01 * mean).max(1e-300);
            (e.area as f64 * relative * relative, k)
        })
        .collect();
    weighted.sort_by(|a, b| b.0.total_cmp(&a.0));
    let total: f64 = weighted.iter().map(|w| w.0).sum();
    let mut marked = vec![false; mesh.elements.len()];
    let mut held = 0.0;
    for (w, k) in weighted {
        if held >= REFINED_SHARE * total || w <= 0.0 {
            break;
        }
        marked[k] = true;
        held += w;
    }
    marked
}

/// Every element split into `m x m` sub-cells (quads: a grid in the bilinear map; triangles:
/// `m^2` similar triangles), as a mesh whose elements keep their polygon order, with the
/// parent element's shape functions at each sub-cell's centroid.
#[derive(Clone, Debug)]
pub struct SubCells {
    /// The sub-cells as elements (nodes shared within a polygon, for the shared-edge kernel).
    pub mesh: Mesh,
    /// Parent element of each sub-cell.
    pub parent: Vec<u32>,
    /// Shape function values of the parent's nodes at the sub-cell's centroid.
    pub shape: Vec<[f32; MAX_LOCAL_NODES]>,
}

impl SubCells {
    /// The sub-cells of `mesh` for `basis`, `m` per element edge.
    pub fn new(mesh: &Mesh, basis: Basis, m: usize) -> Self {
        let m = m.max(1);
        let mut cells = SubCells {
            mesh: Mesh {
                element_size: mesh.element_size / m as f64,
                ..Mesh::default()
            },
            parent: Vec::new(),
            shape: Vec::new(),
        };
        let mut lookup: HashMap<(u32, [i64; 3]), u32> = HashMap::new();
        for (index, e) in mesh.elements.iter().enumerate() {
            let (p, len) = mesh.corner_positions(e);
            let p = &p[..len];
            let mut push = |params: &[(f64, f64)]| {
                let corners: Vec<DVec3> =
                    params.iter().map(|&(u, v)| local_point(p, u, v)).collect();
                let mut nodes = [NO_NODE; 4];
                for (k, c) in corners.iter().enumerate() {
                    let key = (e.polygon, (*c * 1e7).round().as_i64vec3().to_array());
                    let sub = &mut cells.mesh;
                    nodes[k] = *lookup.entry(key).or_insert_with(|| {
                        sub.nodes.push(c.as_vec3());
                        sub.node_surface.push(e.surface);
                        (sub.nodes.len() - 1) as u32
                    });
                }
                let n =
                    crate::scene::newell(&corners.iter().map(|c| c.as_vec3()).collect::<Vec<_>>());
                let (u, v) = params
                    .iter()
                    .fold((0.0, 0.0), |(a, b), &(u, v)| (a + u, b + v));
                let k = params.len() as f64;
                let values = basis.shape(len, u / k, v / k);
                cells.mesh.elements.push(Element {
                    nodes,
                    polygon: e.polygon,
                    surface: e.surface,
                    material: e.material,
                    area: 0.5 * n.length(),
                    normal: e.normal,
                    centroid: super::polygon_centroid(&corners).as_vec3(),
                });
                cells.parent.push(index as u32);
                cells.shape.push(values.map(|x| x as f32));
            };
            let t = |i: usize| i as f64 / m as f64;
            for j in 0..m {
                for i in 0..m {
                    if len == 4 {
                        push(&[
                            (t(i), t(j)),
                            (t(i + 1), t(j)),
                            (t(i + 1), t(j + 1)),
                            (t(i), t(j + 1)),
                        ]);
                    } else if i + j < m {
                        push(&[(t(i), t(j)), (t(i + 1), t(j)), (t(i), t(j + 1))]);
                        if i + j + 1 < m {
                            push(&[(t(i + 1), t(j)), (t(i + 1), t(j + 1)), (t(i), t(j + 1))]);
                        }
                    }
                }
            }
        }
        cells
    }

    /// The field of nodal values `radiosity` at each sub-cell's centroid,
    /// `B(y_s) = sum_a N_a(y_s) B_a`: the sub-cells as a piecewise-constant source.
    pub fn values(&self, nodal: &NodalMesh, radiosity: &[[f64; 3]]) -> Vec<[f64; 3]> {
        self.parent
            .iter()
            .zip(&self.shape)
            .map(|(&e, shape)| {
                let mut b = [0.0; 3];
                for (a, node) in nodal.nodes_of(e as usize).enumerate() {
                    for c in 0..3 {
                        b[c] += shape[a] as f64 * radiosity[node as usize][c];
                    }
                }
                b
            })
            .collect()
    }

    /// `∫ N_a dA` over the elements, summed per node (m^2): each node's share of the area.
    pub fn node_areas(&self, nodal: &NodalMesh) -> Vec<f64> {
        let mut area = vec![0.0; nodal.len()];
        for (k, cell) in self.mesh.elements.iter().enumerate() {
            let e = self.parent[k] as usize;
            for (a, node) in nodal.nodes_of(e).enumerate() {
                area[node as usize] += cell.area as f64 * self.shape[k][a] as f64;
            }
        }
        area
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{mesh, Resolution};
    use std::time::Instant;

    #[test]
    fn shape_functions_interpolate_and_sum_to_one() {
        for basis in [Basis::Constant, Basis::Bilinear, Basis::Quadratic] {
            for corners in [3, 4] {
                let nodes = basis.node_coordinates(corners);
                assert_eq!(nodes.len(), basis.local_nodes(corners));
                // N_a(node b) = delta_ab (a constant has one node and N = 1).
                for (b, &(u, v)) in nodes.iter().enumerate() {
                    let n = basis.shape(corners, u, v);
                    for (a, &x) in n.iter().enumerate().take(nodes.len()) {
                        let want = if a == b { 1.0 } else { 0.0 };
                        assert!(
                            (x - want).abs() < 1e-12,
                            "{basis} {corners}: N{a}({b}) = {x}"
                        );
                    }
                }
                let n = basis.shape(corners, 0.23, 0.41);
                assert!((n.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn nodes_are_shared_and_areas_partition_the_surface() {
        let scene = crate::scene::cornell_box();
        let (m, _) = mesh(&scene, Resolution::ElementSize(0.1)).unwrap();
        for basis in [Basis::Bilinear, Basis::Quadratic] {
            let nodal = NodalMesh::new(&m, basis);
            // Bilinear nodes are the mesh's nodes, split where a surface folds (the blocks'
            // edges): at least as many, far fewer than element corners. A quadratic grid of
            // n x n quads has (2n + 1)^2 nodes: about four per element.
            let corners: usize = m.elements.iter().map(|e| e.corner_count()).sum();
            let per_element = nodal.len() as f64 / m.elements.len() as f64;
            if basis == Basis::Bilinear {
                assert!(nodal.len() < corners / 2, "{} nodes", nodal.len());
                assert!(nodal.len() >= m.nodes.len());
            } else {
                assert!(
                    (3.5..5.0).contains(&per_element),
                    "{per_element} nodes per element"
                );
            }
            let cells = SubCells::new(&m, basis, basis.subcells());
            let areas = cells.node_areas(&nodal);
            let total: f64 = areas.iter().sum();
            assert!((total - m.total_area()).abs() < 1e-5 * total, "{total}");
            assert!((cells.mesh.total_area() - m.total_area()).abs() < 1e-5 * total);
        }
    }

    #[test]
    fn refined_bilinear_nodes_hang_on_their_neighbours_edges() {
        // A unit square in 2 x 2 elements with a triangle beside it in the same surface; the
        // element at the origin is split, then its child at the centre of the square again,
        // so one midpoint hangs on a midpoint that hangs in turn.
        let (mut b, m) = crate::scene::unit_square_builder();
        b.face(
            "g",
            vec![Vec3::X, Vec3::new(1.8, 0.5, 0.0), Vec3::new(1.0, 1.0, 0.0)],
            m,
        );
        let scene = b.build().unwrap();
        let (coarse, _) = mesh(&scene, Resolution::ElementSize(0.5)).unwrap();
        let first = coarse
            .elements
            .iter()
            .position(|e| e.centroid.distance(Vec3::new(0.25, 0.25, 0.0)) < 1e-6)
            .unwrap();
        let mut marked = vec![false; coarse.elements.len()];
        marked[first] = true;
        let once = crate::mesh::refine(&scene, &coarse, &marked);
        assert_eq!(once.elements.len(), coarse.elements.len() + 3);
        let area = |m: &Mesh| m.total_area();
        assert!((area(&once) - area(&coarse)).abs() < 1e-6);
        let centre = once
            .elements
            .iter()
            .position(|e| e.centroid.distance(Vec3::new(0.375, 0.375, 0.0)) < 1e-6)
            .unwrap();
        let mut marked = vec![false; once.elements.len()];
        marked[centre] = true;
        let twice = crate::mesh::refine(&scene, &once, &marked);

        // Hanging: (0.5, 0.25) and (0.25, 0.5) on the unsplit neighbours' edges; (0.5,
        // 0.375) and (0.375, 0.5) at a quarter of those edges; (0.25, 0.375) and (0.375,
        // 0.25) on the unsplit siblings' edges. The triangle, in halves like the square,
        // meets it node to node.
        let hanging = crate::mesh::hanging_nodes(&twice);
        let at = |n: u32| twice.nodes[n as usize];
        let mut points: Vec<[i32; 2]> = hanging
            .iter()
            .map(|h| [(at(h.node).x * 8.0) as i32, (at(h.node).y * 8.0) as i32])
            .collect();
        points.sort();
        assert_eq!(points, vec![[2, 3], [2, 4], [3, 2], [3, 4], [4, 2], [4, 3]]);

        // Any free values: each hanging node takes the value the coarse edge shows there,
        // so the field is continuous.
        let nodal = NodalMesh::new(&twice, Basis::Bilinear);
        assert_eq!(nodal.constraints.len(), 6);
        let f = |p: Vec3| {
            [
                ((3.0 * p.x).sin() + 4.0 * p.y * p.y) as f64,
                1.0,
                p.x as f64,
            ]
        };
        let mut values: Vec<[f64; 3]> = nodal.positions.iter().map(|&p| f(p)).collect();
        nodal.apply_constraints(&mut values);
        let node_at = |p: Vec3| {
            nodal
                .positions
                .iter()
                .position(|q| q.distance(p) < 1e-6)
                .unwrap()
        };
        for h in &hanging {
            let (m, a, b) = (
                node_at(at(h.node)),
                node_at(at(h.ends[0])),
                node_at(at(h.ends[1])),
            );
            for c in 0..3 {
                let edge = (1.0 - h.t) * values[a][c] + h.t * values[b][c];
                assert!((values[m][c] - edge).abs() < 1e-12, "{h:?}: {c}");
            }
            // And it differs from what the free value would have been: the constraint did
            // something.
            assert!((values[m][0] - f(at(h.node))[0]).abs() > 1e-4, "{h:?}");
        }
        // The display takes the hanging nodes into the coarse elements' outlines: every
        // edge has its twin but those on the outline of the two polygons.
        let (lit, _) = crate::reconstruct::nodal::nodal(&twice, &nodal, &values, Instant::now());
        let edges: Vec<(u32, u32)> = (lit.triangles.iter())
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
            .collect();
        let open: f32 = (edges.iter())
            .filter(|(a, b)| !edges.contains(&(*b, *a)))
            .map(|&(a, b)| lit.positions[a as usize].distance(lit.positions[b as usize]))
            .sum();
        let slant = 2.0 * Vec3::new(0.8, 0.5, 0.0).length();
        assert!((open - (3.0 + slant)).abs() < 1e-4, "{open}");
        // The masters are free nodes, with weights summing to one.
        for (_, masters) in &nodal.constraints {
            let sum: f64 = masters.iter().map(|m| m.1).sum();
            assert!((sum - 1.0).abs() < 1e-12);
            assert!(masters.iter().all(|m| nodal
                .constraints
                .binary_search_by_key(&m.0, |c| c.0)
                .is_err()));
        }
    }
}
