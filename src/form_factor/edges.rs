//! The elements of each input polygon as a set of shared edges, so that the kernel's contour
//! sum is evaluated once per edge rather than once per element side (about half the `atan2`
//! calls on a grid), where no element of the polygon needs clipping.

use super::kernel;
use crate::mesh::Mesh;
use crate::scene::Scene;
use glam::DVec3;
use std::collections::HashMap;
use std::f64::consts::PI;
use std::ops::Range;

/// Edge topology of the elements of every input polygon.
#[derive(Clone, Debug)]
pub struct PolygonEdges {
    /// Elements of each polygon (they are contiguous in mesh order).
    ranges: Vec<Range<usize>>,
    /// Edges of each polygon (contiguous too).
    edge_ranges: Vec<Range<usize>>,
    /// Polygon corners and normals, for the no-clipping test.
    polygons: Vec<(Vec<DVec3>, DVec3)>,
    /// Edge end points, per polygon's edges in turn.
    edges: Vec<[DVec3; 2]>,
    /// Per element: its sides as (edge, +1 or -1 for the direction it runs), and count.
    sides: Vec<([(u32, f64); 4], u8)>,
}

impl PolygonEdges {
    /// The edges of a mesh of `scene`.
    pub fn new(scene: &Scene, mesh: &Mesh) -> Self {
        let mut ranges = vec![0..0; scene.polygons.len()];
        let mut edge_ranges = vec![0..0; scene.polygons.len()];
        let mut edges = Vec::new();
        let mut sides = Vec::with_capacity(mesh.elements.len());
        let mut index: HashMap<(u32, u32), u32> = HashMap::new();
        for (j, e) in mesh.elements.iter().enumerate() {
            let range = &mut ranges[e.polygon as usize];
            // First element of this polygon.
            if range.start == range.end {
                *range = j..j;
                edge_ranges[e.polygon as usize] = edges.len()..edges.len();
                index.clear();
            }
            debug_assert_eq!(range.end, j, "elements of a polygon must be contiguous");
            range.end = j + 1;
            let c = e.corners();
            let mut side = [(0u32, 0.0f64); 4];
            for k in 0..c.len() {
                let (a, b) = (c[k], c[(k + 1) % c.len()]);
                let id = *index.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    edges.push([
                        mesh.nodes[a.min(b) as usize].as_dvec3(),
                        mesh.nodes[a.max(b) as usize].as_dvec3(),
                    ]);
                    (edges.len() - 1) as u32
                });
                side[k] = (id, if a < b { 1.0 } else { -1.0 });
            }
            sides.push((side, c.len() as u8));
            edge_ranges[e.polygon as usize].end = edges.len();
        }
        let polygons = scene
            .polygons
            .iter()
            .map(|p| {
                (
                    p.vertices.iter().map(|v| v.as_dvec3()).collect(),
                    p.normal().as_dvec3(),
                )
            })
            .collect();
        PolygonEdges {
            ranges,
            edge_ranges,
            polygons,
            edges,
            sides,
        }
    }

    /// Elements of polygon `p`.
    pub fn elements(&self, p: u32) -> Range<usize> {
        self.ranges[p as usize].clone()
    }

    /// Unoccluded factors from the point `x` (normal `n`) to every element of polygon `p`, in
    /// element order, if none of them needs clipping; `false` (and `out` untouched) otherwise.
    pub fn factors(
        &self,
        p: u32,
        x: DVec3,
        n: DVec3,
        terms: &mut Vec<f64>,
        out: &mut Vec<f64>,
    ) -> bool {
        let (corners, normal) = &self.polygons[p as usize];
        if !kernel::needs_no_clipping(x, n, corners, *normal) {
            return false;
        }
        let range = self.elements(p);
        if range.is_empty() {
            out.clear();
            return true;
        }
        let edge_range = self.edge_ranges[p as usize].clone();
        let first_edge = edge_range.start;
        terms.clear();
        terms.extend(
            self.edges[edge_range]
                .iter()
                .map(|[a, b]| kernel::edge_term(x, n, *a, *b)),
        );
        out.clear();
        out.extend(range.map(|j| {
            let (side, count) = &self.sides[j];
            let sum: f64 = side[..*count as usize]
                .iter()
                .map(|&(e, sign)| sign * terms[e as usize - first_edge])
                .sum();
            (sum / (2.0 * PI)).abs()
        }));
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{mesh, Resolution};

    #[test]
    fn shared_edges_give_the_per_element_kernel() {
        let scene = crate::scene::cornell_box();
        let (m, _) = mesh(&scene, Resolution::ElementCount(800)).unwrap();
        let edges = PolygonEdges::new(&scene, &m);
        let geometry = super::super::ElementGeometry::of_mesh(&m);
        let (mut terms, mut out) = (Vec::new(), Vec::new());
        let mut compared = 0;
        for e in m.elements.iter().step_by(17) {
            let (x, n) = (e.centroid.as_dvec3(), e.normal.as_dvec3());
            for p in 0..scene.polygons.len() as u32 {
                if !edges.factors(p, x, n, &mut terms, &mut out) {
                    continue;
                }
                for (k, j) in edges.elements(p).enumerate() {
                    let g = &geometry[j];
                    let direct = kernel::point_to_polygon(x, n, g.corners(), g.normal);
                    assert!(
                        (out[k] - direct).abs() <= 1e-12 * direct.max(1e-3),
                        "{} vs {direct}",
                        out[k]
                    );
                    compared += 1;
                }
            }
        }
        assert!(compared > 10_000, "{compared}");
    }
}
