//! Mesh: subdivision of the scene's polygons into finite elements.
//!
//! Each input polygon is split into elements no longer than a target edge length `h`:
//! quads into an `nu x nv` grid of bilinear-mapped quads (`nu = ceil(max(|e0|, |e2|) / h)`),
//! triangles into `n^2` similar triangles (`n = ceil(max |e| / h)`), other convex polygons
//! into a fan of triangles subdivided the same way. Elements of one surface share their
//! nodes (corner points), so reconstruction can average across element borders within a
//! surface; elements of different surfaces never share nodes.
//!
//! Given a target element count instead, `h` is found by bisection on the exact count.
//!
//! Adaptive refinement splits marked elements in four ([`refine`]); the new edge midpoints
//! that lie on an unsplit neighbour's edge hang there ([`hanging_nodes`]), and the basis
//! constrains them to it. A display mesh is made without such T-vertices
//! ([`conforming`]): elements that have nodes inside their edges become fans through them.

pub mod basis;
pub mod contact;
pub mod hierarchy;

use crate::scene::{MaterialId, Polygon, Scene, SurfaceId};
use glam::{DVec3, Vec3};
use std::borrow::Cow;
use std::collections::HashMap;

/// Index of an element in [`Mesh::elements`].
pub type ElementId = u32;

/// Marks the unused fourth node of a triangular element.
pub const NO_NODE: u32 = u32::MAX;

/// A planar element: a triangle or a convex quad.
#[derive(Clone, Debug, PartialEq)]
pub struct Element {
    /// Corner nodes, counter-clockwise seen from the front; `nodes[3] == NO_NODE` for triangles.
    pub nodes: [u32; 4],
    /// Input polygon the element lies on.
    pub polygon: u32,
    /// Surface of that polygon.
    pub surface: SurfaceId,
    /// Material of that polygon.
    pub material: MaterialId,
    /// Area, m^2.
    pub area: f32,
    /// Unit front-side normal.
    pub normal: Vec3,
    /// Centroid (area-weighted), m.
    pub centroid: Vec3,
}

impl Element {
    /// Number of corners (3 or 4).
    pub fn corner_count(&self) -> usize {
        if self.nodes[3] == NO_NODE {
            3
        } else {
            4
        }
    }

    /// Corner node ids.
    pub fn corners(&self) -> &[u32] {
        &self.nodes[..self.corner_count()]
    }
}

/// The finite-element mesh of a scene.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Node positions, m.
    pub nodes: Vec<Vec3>,
    /// Surface of each node.
    pub node_surface: Vec<SurfaceId>,
    /// Elements.
    pub elements: Vec<Element>,
    /// Target edge length used, m.
    pub element_size: f64,
}

impl Mesh {
    /// Corner positions of an element.
    pub fn corner_positions(&self, e: &Element) -> ([DVec3; 4], usize) {
        let mut p = [DVec3::ZERO; 4];
        let n = e.corner_count();
        for (k, &node) in e.corners().iter().enumerate() {
            p[k] = self.nodes[node as usize].as_dvec3();
        }
        (p, n)
    }

    /// Total element area, m^2.
    pub fn total_area(&self) -> f64 {
        self.elements.iter().map(|e| e.area as f64).sum()
    }
}

/// How finely to mesh.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Resolution {
    /// Target element edge length, m.
    ElementSize(f64),
    /// Approximate number of elements on the polygons larger than an element; a polygon
    /// smaller than one is one element more, over the count. (Were they counted, a scene of
    /// many small polygons, such as a scanned mesh, would spend the count on them and leave
    /// its large walls one element each, whose centroids are poor witnesses of all they
    /// see.)
    ElementCount(usize),
}

/// Errors from meshing.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The requested resolution is not usable.
    #[error("invalid mesh resolution: {0}")]
    Resolution(String),
}

/// What meshing produced.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct MeshReport {
    /// Elements.
    pub elements: usize,
    /// Nodes.
    pub nodes: usize,
    /// Target edge length used, m.
    pub element_size: f64,
    /// Footprints of solids cut out of the polygons they stand on ([`contact`]).
    pub footprints: usize,
}

/// What is meshed: the scene's polygons whole, or less the footprints of the solids that
/// stand on them ([`contact`]), each piece keeping its polygon's index.
pub struct Domain<'a> {
    scene: &'a Scene,
    pieces: Vec<(u32, Cow<'a, Polygon>)>,
    footprints: usize,
}

impl<'a> Domain<'a> {
    /// The polygons less the footprints on them: elements end on contact lines. For constant
    /// elements (the pieces are gridded independently, so their nodes do not meet).
    pub fn cut(scene: &'a Scene) -> Self {
        let (pieces, footprints) = contact::pieces(scene);
        let pieces = pieces
            .into_iter()
            .map(|(i, p)| (i, Cow::Owned(p)))
            .collect();
        Domain {
            scene,
            pieces,
            footprints,
        }
    }

    /// The polygons whole: for bases whose nodes must meet across the polygons of a surface,
    /// and for the hierarchy, whose quadtrees are on the whole polygons (it leaves the
    /// footprints' covered parts out of its patches instead, [`contact::Footprints`]).
    pub fn whole(scene: &'a Scene) -> Self {
        let pieces = (0..)
            .zip(scene.polygons.iter().map(Cow::Borrowed))
            .collect();
        Domain {
            scene,
            pieces,
            footprints: 0,
        }
    }

    /// The element edge length a resolution gives, and how many elements meshing at it
    /// makes (at most: elements of zero area are left out): what [`Domain::mesh`] would
    /// build, known before anything is allocated.
    pub fn plan(&self, resolution: Resolution) -> Result<(f64, usize), MeshError> {
        // The lengths that set every polygon's divisions, once: the count at a size is then
        // a sum over them, and the bisection for an element count takes sixty.
        let extents: Vec<(f64, Option<f64>)> =
            (self.pieces.iter()).flat_map(|(_, p)| extents(p)).collect();
        let h = match resolution {
            Resolution::ElementSize(h) if h.is_finite() && h > 0.0 => h,
            Resolution::ElementSize(h) => {
                return Err(MeshError::Resolution(format!(
                    "element size {h} m must be positive"
                )))
            }
            Resolution::ElementCount(0) => {
                return Err(MeshError::Resolution(
                    "element count must be positive".into(),
                ))
            }
            Resolution::ElementCount(n) => size_for_count(self.scene, &extents, n),
        };
        let count = count_elements(&extents, h);
        if count > u32::MAX as usize / 4 {
            return Err(MeshError::Resolution(format!(
                "element size {h} m gives {count} elements, too many"
            )));
        }
        Ok((h, count))
    }

    /// Meshes the domain at the given resolution.
    pub fn mesh(&self, resolution: Resolution) -> Result<(Mesh, MeshReport), MeshError> {
        let (h, _) = self.plan(resolution)?;
        let mut builder = Builder::default();
        for (index, polygon) in &self.pieces {
            builder.polygon(*index, polygon, h);
        }
        let mesh = Mesh {
            nodes: builder.nodes,
            node_surface: builder.node_surface,
            elements: builder.elements,
            element_size: h,
        };
        let report = MeshReport {
            elements: mesh.elements.len(),
            nodes: mesh.nodes.len(),
            element_size: h,
            footprints: self.footprints,
        };
        Ok((mesh, report))
    }
}

/// [`Domain::plan`] of the scene's polygons less their footprints.
pub fn plan(scene: &Scene, resolution: Resolution) -> Result<(f64, usize), MeshError> {
    Domain::cut(scene).plan(resolution)
}

/// [`Domain::mesh`] of the scene's polygons less their footprints.
pub fn mesh(scene: &Scene, resolution: Resolution) -> Result<(Mesh, MeshReport), MeshError> {
    Domain::cut(scene).mesh(resolution)
}

/// What sets a polygon's grid divisions at any element size: for a quad the longer of each
/// pair of opposite edges, `(u, Some(v))`; for a triangle, and each triangle of a fan, its
/// longest edge, `(l, None)`.
fn extents(p: &Polygon) -> impl Iterator<Item = (f64, Option<f64>)> + '_ {
    let v = |k: usize| p.vertices[k].as_dvec3();
    let is_quad = p.vertices.len() == 4;
    let fan = if is_quad {
        1..1
    } else {
        1..p.vertices.len() - 1
    };
    let quad = is_quad.then(|| {
        let u = v(0).distance(v(1)).max(v(3).distance(v(2)));
        (u, Some(v(1).distance(v(2)).max(v(0).distance(v(3)))))
    });
    quad.into_iter().chain(fan.map(move |k| {
        let t = [v(0), v(k), v(k + 1)];
        let longest = (0..3)
            .map(|i| t[i].distance(t[(i + 1) % 3]))
            .fold(0.0, f64::max);
        (longest, None)
    }))
}

/// Cells of edge at most `h` along a length.
fn cells(len: f64, h: f64) -> usize {
    ((len / h).ceil() as usize).max(1)
}

/// Grid divisions of a polygon: quads `(nu, nv)`, triangles and fans `(n, 0)`.
fn divisions(p: &Polygon, h: f64) -> Vec<(usize, usize)> {
    extents(p)
        .map(|(a, b)| (cells(a, h), b.map_or(0, |b| cells(b, h))))
        .collect()
}

/// Elements of the polygons whose [`extents`] are given, meshed at edge length `h`.
fn count_elements(extents: &[(f64, Option<f64>)], h: f64) -> usize {
    (extents.iter())
        .map(|&(a, b)| {
            let n = cells(a, h);
            n * b.map_or(n, |b| cells(b, h))
        })
        .sum()
}

/// Elements of the polygons of [`extents`] that meshing at edge length `h` splits: those
/// left whole are not counted.
fn count_split(extents: &[(f64, Option<f64>)], h: f64) -> usize {
    (extents.iter())
        .map(|&(a, b)| {
            let n = cells(a, h);
            let m = b.map_or(n, |b| cells(b, h));
            if n * m > 1 {
                n * m
            } else {
                0
            }
        })
        .sum()
}

/// Edge length whose count of split polygons' elements is closest to `target` (bisection; the count is monotone).
fn size_for_count(scene: &Scene, extents: &[(f64, Option<f64>)], target: usize) -> f64 {
    let diagonal = scene.diagonal() as f64;
    let (mut lo, mut hi) = (diagonal * 1e-6, diagonal * 2.0);
    for _ in 0..60 {
        let mid = (lo * hi).sqrt();
        if count_split(extents, mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    // `hi` gives at most `target`; take `lo` if it is closer.
    let (c_lo, c_hi) = (count_split(extents, lo), count_split(extents, hi));
    if c_lo.abs_diff(target) < c_hi.abs_diff(target) {
        lo
    } else {
        hi
    }
}

/// A convex planar cell of an input polygon (3 or 4 corners used, counter-clockwise), to be
/// meshed by [`conforming`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    /// Input polygon the cell lies on.
    pub polygon: u32,
    /// Corners.
    pub corners: [Vec3; 4],
    /// Number of corners used.
    pub len: usize,
}

/// The corners of the four cells a cell splits into: a quad at its edge midpoints and
/// centre, a triangle at its edge midpoints (the middle triangle last).
pub fn split_cell(c: &[Vec3; 4], len: usize) -> [([Vec3; 4], usize); 4] {
    let mid = |a: usize, b: usize| (c[a] + c[b]) / 2.0;
    if len == 4 {
        let m = (c[0] + c[1] + c[2] + c[3]) / 4.0;
        let (ab, bc, cd, da) = (mid(0, 1), mid(1, 2), mid(2, 3), mid(3, 0));
        [
            ([c[0], ab, m, da], 4),
            ([ab, c[1], bc, m], 4),
            ([m, bc, c[2], cd], 4),
            ([da, m, cd, c[3]], 4),
        ]
    } else {
        let (ab, bc, ca) = (mid(0, 1), mid(1, 2), mid(2, 0));
        let z = Vec3::ZERO;
        [
            ([c[0], ab, ca, z], 3),
            ([ab, c[1], bc, z], 3),
            ([ca, bc, c[2], z], 3),
            ([ab, bc, ca, z], 3),
        ]
    }
}

/// Which nodes of other cells a cell's edges take in, for [`conforming`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EdgePoints {
    /// The nodes at an edge's midpoint, the midpoints of its halves, and so on: all there
    /// are where the cells come from splitting ([`split_cell`]), found by exact lookups.
    Midpoints,
    /// Any node inside an edge: where the pieces of a polygon were gridded apart (a floor
    /// cut around the solids standing on it), so that their nodes fall anywhere along the
    /// cuts. A geometric search: on a display whose cells range widely in size (a
    /// hierarchy's leaves on `room-100k`), 1.2 s against the lookups' 0.12 s.
    Anywhere,
}

/// A mesh of cells without T-vertices: a node of one cell that lies inside another cell's
/// edge in the same surface (where cells of a surface were split to different depths, or
/// where pieces of a polygon were gridded apart: `points` says which to look for) is
/// inserted into that edge, and a cell so given extra points becomes a fan of triangles
/// about its centroid. Returns the mesh and, per element, the index of its cell.
pub fn conforming(scene: &Scene, cells: &[Cell], points: EdgePoints) -> (Mesh, Vec<u32>) {
    let mut builder = Builder::default();
    let mut edges = Vec::new();
    for cell in cells {
        let surface = scene.polygons[cell.polygon as usize].surface;
        let corners = &cell.corners[..cell.len];
        for (k, c) in corners.iter().enumerate() {
            builder.node(surface, c.as_dvec3());
            if points == EdgePoints::Anywhere {
                edges.push(c.distance(corners[(k + 1) % cell.len]));
            }
        }
    }
    let search = (points == EdgePoints::Anywhere)
        .then(|| EdgeSearch::new(&builder.nodes, &builder.node_surface, edges));
    let mut cell_of = Vec::with_capacity(cells.len());
    let (mut ring, mut found): (Vec<Vec3>, Vec<(u32, f64)>) = (Vec::new(), Vec::new());
    for (index, cell) in cells.iter().enumerate() {
        let polygon = &scene.polygons[cell.polygon as usize];
        let corners = &cell.corners[..cell.len];
        ring.clear();
        for k in 0..cell.len {
            ring.push(corners[k]);
            found.clear();
            let (a, b) = (corners[k], corners[(k + 1) % cell.len]);
            match &search {
                Some(search) => search.inside(&builder.nodes, polygon.surface, a, b, &mut found),
                None => edge_nodes(
                    &builder.lookup,
                    polygon.surface,
                    (a, 0.0),
                    (b, 1.0),
                    0,
                    &mut found,
                ),
            }
            ring.extend(found.iter().map(|&(n, _)| builder.nodes[n as usize]));
        }
        let before = builder.elements.len();
        let c: Vec<DVec3> = corners.iter().map(|c| c.as_dvec3()).collect();
        if ring.len() == cell.len {
            builder.element(cell.polygon, polygon, &c);
        } else {
            let centre = polygon_centroid(&c);
            for k in 0..ring.len() {
                let (a, b) = (ring[k].as_dvec3(), ring[(k + 1) % ring.len()].as_dvec3());
                builder.element(cell.polygon, polygon, &[a, b, centre]);
            }
        }
        cell_of.resize(
            cell_of.len() + builder.elements.len() - before,
            index as u32,
        );
    }
    let mesh = Mesh {
        nodes: builder.nodes,
        node_surface: builder.node_surface,
        elements: builder.elements,
        element_size: 0.0,
    };
    (mesh, cell_of)
}

/// Every element of `mesh` as a cell, split `levels` times by [`split_cell`] (4^levels
/// cells each): with [`conforming`], a finer display mesh that follows a locally refined
/// one.
pub fn split_cells(mesh: &Mesh, levels: usize) -> Vec<Cell> {
    let mut cells = Vec::with_capacity(mesh.elements.len() << (2 * levels));
    for element in &mesh.elements {
        let (p, len) = mesh.corner_positions(element);
        let mut stack = vec![(p.map(|c| c.as_vec3()), len, 0)];
        while let Some((corners, len, level)) = stack.pop() {
            if level == levels {
                cells.push(Cell {
                    polygon: element.polygon,
                    corners,
                    len,
                });
            } else {
                for (c, n) in split_cell(&corners, len) {
                    stack.push((c, n, level + 1));
                }
            }
        }
    }
    cells
}

/// The mesh with each marked element split once by [`split_cell`]; the others are kept
/// as they are, so a split element's new edge midpoints hang on the edges of unsplit
/// neighbours ([`hanging_nodes`]). Nodes stay shared within a surface.
pub fn refine(scene: &Scene, mesh: &Mesh, marked: &[bool]) -> Mesh {
    let mut builder = Builder::default();
    for (e, element) in mesh.elements.iter().enumerate() {
        let polygon = &scene.polygons[element.polygon as usize];
        let (p, len) = mesh.corner_positions(element);
        if marked.get(e).copied().unwrap_or(false) {
            let mut c = [Vec3::ZERO; 4];
            for k in 0..len {
                c[k] = p[k].as_vec3();
            }
            for (child, n) in split_cell(&c, len) {
                let corners: Vec<DVec3> = child[..n].iter().map(|v| v.as_dvec3()).collect();
                builder.element(element.polygon, polygon, &corners);
            }
        } else {
            builder.element(element.polygon, polygon, &p[..len]);
        }
    }
    Mesh {
        nodes: builder.nodes,
        node_surface: builder.node_surface,
        elements: builder.elements,
        element_size: mesh.element_size,
    }
}

/// A node inside an element's edge that is not one of its corners: where a neighbour was
/// split and the element was not.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HangingNode {
    /// The node.
    pub node: u32,
    /// Element whose edge it lies on.
    pub element: u32,
    /// The edge's end corners (mesh nodes).
    pub ends: [u32; 2],
    /// Where along the edge, from `ends[0]` (0) to `ends[1]` (1).
    pub t: f64,
}

/// Every node of the mesh lying at a midpoint, midpoint of a midpoint, and so on, of an
/// element's edge within the same surface: the points that [`refine`] leaves hanging. Only
/// those: a constraint must rest on coarser nodes, which the pieces of a cut polygon,
/// gridded apart, do not give (their nodes lie inside each other's edges both ways).
pub fn hanging_nodes(mesh: &Mesh) -> Vec<HangingNode> {
    let mut lookup = HashMap::with_capacity(mesh.nodes.len());
    for (k, (p, &surface)) in mesh.nodes.iter().zip(&mesh.node_surface).enumerate() {
        lookup.insert(Builder::key(surface, p.as_dvec3()), k as u32);
    }
    let mut out = Vec::new();
    let mut found = Vec::new();
    for (e, element) in mesh.elements.iter().enumerate() {
        let corners = element.corners();
        for k in 0..corners.len() {
            let ends = [corners[k], corners[(k + 1) % corners.len()]];
            let (a, b) = (mesh.nodes[ends[0] as usize], mesh.nodes[ends[1] as usize]);
            found.clear();
            edge_nodes(&lookup, element.surface, (a, 0.0), (b, 1.0), 0, &mut found);
            out.extend(found.iter().map(|&(node, t)| HangingNode {
                node,
                element: e as u32,
                ends,
                t,
            }));
        }
    }
    out
}

/// Deepest chain of edge midpoints followed along an edge (far below f32 resolution).
const MAX_EDGE_DEPTH: usize = 40;

/// The nodes at the dyadic points of the edge from `a` to `b` (positions and parameters).
fn edge_nodes(
    lookup: &HashMap<(SurfaceId, [i64; 3]), u32>,
    surface: SurfaceId,
    a: (Vec3, f64),
    b: (Vec3, f64),
    depth: usize,
    out: &mut Vec<(u32, f64)>,
) {
    let m = ((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0);
    if depth >= MAX_EDGE_DEPTH {
        return;
    }
    let Some(&node) = lookup.get(&Builder::key(surface, m.0.as_dvec3())) else {
        return;
    };
    edge_nodes(lookup, surface, a, m, depth + 1, out);
    out.push((node, m.1));
    edge_nodes(lookup, surface, m, b, depth + 1, out);
}

/// Most grid cells [`EdgeSearch`] steps through along one edge.
const EDGE_STEPS: usize = 256;

/// The nodes of a mesh by surface and grid cell, to find those that lie inside an edge.
struct EdgeSearch {
    cell: f32,
    grid: HashMap<(SurfaceId, [i32; 3]), Vec<u32>>,
}

impl EdgeSearch {
    /// Indexes `nodes`, with cells about the median length of `edges` (m), and at least
    /// the longest's [`EDGE_STEPS`]th, so that no edge crosses more cells than that.
    fn new(nodes: &[Vec3], surfaces: &[SurfaceId], mut edges: Vec<f32>) -> EdgeSearch {
        let cell = if edges.is_empty() {
            1.0
        } else {
            let longest = edges.iter().fold(0.0f32, |m, &x| m.max(x));
            let mid = edges.len() / 2;
            edges.select_nth_unstable_by(mid, f32::total_cmp);
            edges[mid].max(longest / EDGE_STEPS as f32).max(1e-6)
        };
        let mut grid: HashMap<_, Vec<u32>> = HashMap::with_capacity(nodes.len());
        for (k, (p, &surface)) in nodes.iter().zip(surfaces).enumerate() {
            grid.entry((surface, Self::key(cell, *p)))
                .or_default()
                .push(k as u32);
        }
        EdgeSearch { cell, grid }
    }

    fn key(cell: f32, p: Vec3) -> [i32; 3] {
        (p / cell).floor().as_ivec3().to_array()
    }

    /// Appends to `out` the nodes of `surface` that lie inside the edge from `a` to `b`,
    /// with where along it (0 at `a`, 1 at `b`), in order from `a`. A node lies on the edge
    /// within a few single-precision steps of its coordinates.
    fn inside(
        &self,
        nodes: &[Vec3],
        surface: SurfaceId,
        a: Vec3,
        b: Vec3,
        out: &mut Vec<(u32, f64)>,
    ) {
        let start = out.len();
        let (a64, d) = (a.as_dvec3(), (b - a).as_dvec3());
        let length = d.length();
        if length == 0.0 {
            return;
        }
        let tolerance = 1e-6 + 1e-6 * a.abs().max(b.abs()).max_element() as f64;
        let steps = (length / self.cell as f64).ceil() as usize;
        // Each step moves less than a cell along every axis, so a block of cells around one
        // step overlaps the blocks before it only where it overlaps the previous one: every
        // cell, and so every node, is visited once.
        let mut previous: Option<[i32; 3]> = None;
        for i in 0..=steps {
            let p = a + (b - a) * (i as f32 / steps.max(1) as f32);
            let centre = Self::key(self.cell, p);
            if previous == Some(centre) {
                continue;
            }
            for offset in
                (-1..=1).flat_map(|i| (-1..=1).flat_map(move |j| (-1..=1).map(move |k| [i, j, k])))
            {
                let key: [i32; 3] = std::array::from_fn(|c| centre[c] + offset[c]);
                let seen = previous.is_some_and(|q| (0..3).all(|c| (key[c] - q[c]).abs() <= 1));
                if seen {
                    continue;
                }
                let Some(candidates) = self.grid.get(&(surface, key)) else {
                    continue;
                };
                for &n in candidates {
                    let q = nodes[n as usize].as_dvec3() - a64;
                    let t = q.dot(d) / (length * length);
                    let off = (q - d * t).length();
                    if off < tolerance && t * length > tolerance && (1.0 - t) * length > tolerance {
                        out.push((n, t));
                    }
                }
            }
            previous = Some(centre);
        }
        out[start..].sort_by(|x, y| x.1.total_cmp(&y.1));
    }
}

#[derive(Default)]
struct Builder {
    nodes: Vec<Vec3>,
    node_surface: Vec<SurfaceId>,
    elements: Vec<Element>,
    /// (surface, quantised position) -> node, so elements of a surface share nodes.
    lookup: HashMap<(SurfaceId, [i64; 3]), u32>,
}

impl Builder {
    fn node(&mut self, surface: SurfaceId, p: DVec3) -> u32 {
        let key = Builder::key(surface, p);
        let nodes = &mut self.nodes;
        let node_surface = &mut self.node_surface;
        *self.lookup.entry(key).or_insert_with(|| {
            nodes.push(p.as_vec3());
            node_surface.push(surface);
            (nodes.len() - 1) as u32
        })
    }

    fn key(surface: SurfaceId, p: DVec3) -> (SurfaceId, [i64; 3]) {
        // 1 um quantum: far below any element size, far above f32 rounding of room-scale
        // coordinates.
        (surface, (p * 1e6).round().as_i64vec3().to_array())
    }

    fn element(&mut self, index: u32, polygon: &Polygon, corners: &[DVec3]) {
        let n = crate::scene::newell(&corners.iter().map(|c| c.as_vec3()).collect::<Vec<_>>());
        let area = 0.5 * n.length();
        if area <= 0.0 {
            return;
        }
        let centroid = polygon_centroid(corners);
        let mut nodes = [NO_NODE; 4];
        for (k, &c) in corners.iter().enumerate() {
            nodes[k] = self.node(polygon.surface, c);
        }
        self.elements.push(Element {
            nodes,
            polygon: index,
            surface: polygon.surface,
            material: polygon.material,
            area,
            normal: polygon.normal(),
            centroid: centroid.as_vec3(),
        });
    }

    fn polygon(&mut self, index: u32, polygon: &Polygon, h: f64) {
        let v: Vec<DVec3> = polygon.vertices.iter().map(|v| v.as_dvec3()).collect();
        let divs = divisions(polygon, h);
        if v.len() == 4 {
            let (nu, nv) = divs[0];
            let at = |i: usize, j: usize| {
                let (u, w) = (i as f64 / nu as f64, j as f64 / nv as f64);
                (1.0 - u) * (1.0 - w) * v[0]
                    + u * (1.0 - w) * v[1]
                    + u * w * v[2]
                    + (1.0 - u) * w * v[3]
            };
            for j in 0..nv {
                for i in 0..nu {
                    let c = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
                    self.element(index, polygon, &c);
                }
            }
            return;
        }
        for (k, &(n, _)) in divs.iter().enumerate() {
            let (a, b, c) = (v[0], v[k + 1], v[k + 2]);
            // Barycentric lattice point (i, j): a + i/n (b - a) + j/n (c - a).
            let at = |i: usize, j: usize| {
                a + (b - a) * (i as f64 / n as f64) + (c - a) * (j as f64 / n as f64)
            };
            for j in 0..n {
                for i in 0..n - j {
                    self.element(index, polygon, &[at(i, j), at(i + 1, j), at(i, j + 1)]);
                    if i + j + 1 < n {
                        self.element(
                            index,
                            polygon,
                            &[at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)],
                        );
                    }
                }
            }
        }
    }
}

/// Area centroid of a planar convex polygon.
pub fn polygon_centroid(corners: &[DVec3]) -> DVec3 {
    let mut sum = DVec3::ZERO;
    let mut weight = 0.0;
    for k in 1..corners.len() - 1 {
        let (a, b, c) = (corners[0], corners[k], corners[k + 1]);
        let w = (b - a).cross(c - a).length();
        sum += w * (a + b + c) / 3.0;
        weight += w;
    }
    if weight > 0.0 {
        sum / weight
    } else {
        corners.iter().sum::<DVec3>() / corners.len() as f64
    }
}

/// Distance from `p` to triangle `t` and the barycentric coordinates of the closest point
/// (Ericson, Real-Time Collision Detection, 5.1.5).
pub fn closest_on_triangle(p: DVec3, t: &[DVec3; 3]) -> (f64, [f64; 3]) {
    let (a, b, c) = (t[0], t[1], t[2]);
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    let bary = if d1 <= 0.0 && d2 <= 0.0 {
        [1.0, 0.0, 0.0]
    } else {
        let bp = p - b;
        let (d3, d4) = (ab.dot(bp), ac.dot(bp));
        let cp = p - c;
        let (d5, d6) = (ab.dot(cp), ac.dot(cp));
        let vc = d1 * d4 - d3 * d2;
        let vb = d5 * d2 - d1 * d6;
        let va = d3 * d6 - d5 * d4;
        if d3 >= 0.0 && d4 <= d3 {
            [0.0, 1.0, 0.0]
        } else if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
            let v = d1 / (d1 - d3);
            [1.0 - v, v, 0.0]
        } else if d6 >= 0.0 && d5 <= d6 {
            [0.0, 0.0, 1.0]
        } else if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
            let w = d2 / (d2 - d6);
            [1.0 - w, 0.0, w]
        } else if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
            let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
            [0.0, 1.0 - w, w]
        } else {
            let denom = 1.0 / (va + vb + vc);
            let (v, w) = (vb * denom, vc * denom);
            [1.0 - v - w, v, w]
        }
    };
    let q = a * bary[0] + b * bary[1] + c * bary[2];
    (p.distance(q), bary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::cornell_box;

    #[test]
    fn conforming_cells_leave_no_t_vertices_within_or_across_polygons() {
        // Two unit squares side by side in one surface, and a triangle apart; cells split to
        // different depths on either side of the shared edge x = 1.
        let (mut b, m) = crate::scene::unit_square_builder();
        let (p, q) = (Vec3::new(2.0, 0.0, 0.0), Vec3::new(2.0, 1.0, 0.0));
        b.face("g", vec![Vec3::X, p, q, Vec3::new(1.0, 1.0, 0.0)], m);
        b.face(
            "t",
            vec![
                Vec3::new(3.0, 0.0, 0.0),
                Vec3::new(4.0, 0.0, 0.0),
                Vec3::new(3.0, 1.0, 0.0),
            ],
            m,
        );
        let scene = b.build().unwrap();
        assert_eq!(scene.polygons[0].surface, scene.polygons[1].surface);
        let cell = |i: usize| {
            let v = &scene.polygons[i].vertices;
            let mut corners = [Vec3::ZERO; 4];
            corners[..v.len()].copy_from_slice(v);
            Cell {
                polygon: i as u32,
                corners,
                len: v.len(),
            }
        };
        let split = |c: Cell| {
            split_cell(&c.corners, c.len).map(|(corners, len)| Cell { corners, len, ..c })
        };
        let mut cells = Vec::new();
        // Left square: four children, the top-right one split again (its corners reach the
        // shared edge at y = 0.75) and one grandchild once more.
        let [a, bb, cc, d] = split(cell(0));
        let [g0, g1, g2, g3] = split(cc);
        cells.extend([a, bb, d, g0, g1, g3]);
        cells.extend(split(g2));
        // Right square whole; triangle split once, its middle child again.
        cells.push(cell(1));
        let [t0, t1, t2, t3] = split(cell(2));
        cells.extend([t0, t1, t2]);
        cells.extend(split(t3));
        let (mesh, cell_of) = conforming(&scene, &cells, EdgePoints::Midpoints);
        assert_eq!(cell_of.len(), mesh.elements.len());
        let total: f32 = mesh.elements.iter().map(|e| e.area).sum();
        assert!((total - 2.5).abs() < 1e-5, "{total}");
        // Every edge inside a surface has its twin running the other way; the others lie on
        // the outline of the two squares or of the triangle.
        let mut edges = std::collections::HashSet::new();
        for e in &mesh.elements {
            let c = e.corners();
            for k in 0..c.len() {
                edges.insert((c[k], c[(k + 1) % c.len()]));
            }
        }
        for &(i, j) in &edges {
            if edges.contains(&(j, i)) {
                continue;
            }
            let (u, v) = (mesh.nodes[i as usize], mesh.nodes[j as usize]);
            let on = |f: fn(Vec3) -> bool| f(u) && f(v);
            let outline = on(|x| x.y == 0.0)
                || on(|x| x.y == 1.0 && x.x <= 2.0)
                || on(|x| x.x == 0.0 || x.x == 2.0)
                || on(|x| x.x == 3.0)
                || on(|x| (x.x - 3.0 + x.y - 1.0).abs() < 1e-6);
            assert!(outline, "open edge {u} -> {v}");
        }
        // The right square (cell 10) took the left's points on x = 1 (y = 0.5, 0.75, 0.875):
        // a ring of seven points, fanned into seven triangles about its centroid.
        let right = cell_of.iter().filter(|&&c| c == 10).count();
        assert_eq!(right, 7);
    }

    /// Nodes lying inside an element's edge in the same surface, by brute force.
    fn t_vertices(mesh: &Mesh) -> usize {
        let mut count = 0;
        for e in &mesh.elements {
            let c = e.corners();
            for k in 0..c.len() {
                let a = mesh.nodes[c[k] as usize].as_dvec3();
                let d = mesh.nodes[c[(k + 1) % c.len()] as usize].as_dvec3() - a;
                for (n, p) in mesh.nodes.iter().enumerate() {
                    if mesh.node_surface[n] != e.surface || c.contains(&(n as u32)) {
                        continue;
                    }
                    let q = p.as_dvec3() - a;
                    let t = q.dot(d) / d.length_squared();
                    let inside = t * d.length() > 1e-5 && (1.0 - t) * d.length() > 1e-5;
                    if inside && (q - d * t).length() < 1e-7 {
                        count += 1;
                    }
                }
            }
        }
        count
    }

    #[test]
    fn cut_pieces_gridded_apart_conform_for_display() {
        // The floor is cut around the blocks' footprints into pieces gridded independently:
        // their nodes do not meet along the cuts. The display made from them has none left.
        let scene = cornell_box();
        let (mesh, _) = mesh(&scene, Resolution::ElementCount(1000)).unwrap();
        let before = t_vertices(&mesh);
        // Measured: 46.
        assert!(before > 20, "{before} T-vertices in the cut mesh");
        let (display, element_of) =
            conforming(&scene, &split_cells(&mesh, 0), EdgePoints::Anywhere);
        assert_eq!(t_vertices(&display), 0);
        assert_eq!(element_of.len(), display.elements.len());
        let rel = (display.total_area() - mesh.total_area()).abs() / mesh.total_area();
        assert!(rel < 1e-5, "{rel}");
        // Each display element lies on the element it came from.
        for (e, &from) in display.elements.iter().zip(&element_of) {
            assert_eq!(e.polygon, mesh.elements[from as usize].polygon);
        }
    }

    #[test]
    fn split_cells_tile_each_element_in_four_per_level() {
        let scene = cornell_box();
        let (mesh, _) = mesh(&scene, Resolution::ElementSize(0.1)).unwrap();
        let cells = split_cells(&mesh, 2);
        assert_eq!(cells.len(), 16 * mesh.elements.len());
        let (display, cell_of) = conforming(&scene, &cells, EdgePoints::Midpoints);
        assert_eq!(cell_of.len(), display.elements.len());
        let rel = (display.total_area() - mesh.total_area()).abs() / mesh.total_area();
        assert!(rel < 1e-5, "{rel}");
        // Only where polygons of one surface meet out of step (the floor's pieces around the
        // blocks) does a cell take a neighbour's points and become a fan.
        assert!(display.elements.len() >= cells.len());
        let longest = |m: &Mesh| {
            m.elements
                .iter()
                .flat_map(|e| {
                    let (p, len) = m.corner_positions(e);
                    (0..len).map(move |k| p[k].distance(p[(k + 1) % len]))
                })
                .fold(0.0, f64::max)
        };
        let ratio = longest(&display) / longest(&mesh);
        assert!((ratio - 0.25).abs() < 1e-3, "{ratio}");
    }

    #[test]
    fn elements_cover_the_polygons_exactly() {
        let scene = cornell_box();
        let (mesh, report) = mesh(&scene, Resolution::ElementSize(0.05)).unwrap();
        assert_eq!(report.elements, mesh.elements.len());
        // The polygons less the blocks' footprints on the floor (0.055 m^2).
        assert_eq!(report.footprints, 2);
        let (pieces, _) = contact::pieces(&scene);
        let kept: f64 = pieces.iter().map(|(_, p)| p.area() as f64).sum();
        let covered = scene.total_area() - kept;
        assert!((covered - 0.0553).abs() < 1e-3, "{covered}");
        let rel = (mesh.total_area() - kept).abs() / kept;
        assert!(rel < 1e-5, "area mismatch {rel}");
        for e in &mesh.elements {
            let (p, n) = mesh.corner_positions(e);
            for q in &p[..n] {
                assert!(q.distance(p[0]) <= 0.05 * 1.5, "element too large");
            }
        }
    }

    #[test]
    fn nodes_shared_within_surface_not_across() {
        let scene = cornell_box();
        let (mesh, _) = mesh(&scene, Resolution::ElementSize(0.1)).unwrap();
        let mut uses: HashMap<u32, Vec<SurfaceId>> = HashMap::new();
        for e in &mesh.elements {
            for &n in e.corners() {
                uses.entry(n).or_default().push(e.surface);
            }
        }
        // Interior grid nodes are shared by four quads of one surface.
        assert!(uses.values().any(|s| s.len() >= 4));
        for (node, surfaces) in uses {
            assert!(surfaces
                .iter()
                .all(|&s| s == mesh.node_surface[node as usize]));
        }
    }

    #[test]
    fn element_count_target_is_met() {
        let scene = cornell_box();
        for target in [500, 2000, 8000] {
            let (mesh, _) = mesh(&scene, Resolution::ElementCount(target)).unwrap();
            let rel = (mesh.elements.len() as f64 - target as f64).abs() / target as f64;
            assert!(
                rel < 0.1,
                "{} elements for target {target}",
                mesh.elements.len()
            );
        }
    }

    #[test]
    fn triangle_subdivision_is_regular() {
        let mut b = crate::scene::SceneBuilder::new("t");
        let m = b.material(crate::scene::Material {
            name: "m".into(),
            reflectance: [0.5; 3],
            emission: [1.0; 3],
        });
        b.face("g", vec![Vec3::ZERO, Vec3::X, Vec3::Y], m);
        let scene = b.build().unwrap();
        let (mesh, _) = mesh(&scene, Resolution::ElementSize(0.25)).unwrap();
        // Longest edge sqrt(2) -> n = 6 -> 36 triangles of equal area.
        assert_eq!(mesh.elements.len(), 36);
        for e in &mesh.elements {
            assert!((e.area - 0.5 / 36.0).abs() < 1e-6);
            assert!(e.normal.dot(Vec3::Z) > 0.999);
        }
        // (n+1)(n+2)/2 lattice nodes.
        assert_eq!(mesh.nodes.len(), 28);
    }
}
