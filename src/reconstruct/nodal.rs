//! Display of a higher-order solution: the lit mesh's vertices are the nodes, carrying the
//! nodal radiosity `B_j` directly (no averaging, no gather: the field is continuous within
//! a surface by construction). Bilinear elements are drawn as their corner triangles;
//! quadratic ones are split at their edge-midpoint and centre nodes (a quad into four
//! quads, a triangle into four triangles), so every node is a vertex and Gouraud
//! interpolation follows the quadratic between them. A bilinear element with nodes of split
//! neighbours hanging on its edges is drawn as a fan through them, so the display has no
//! T-vertices.

use super::{LitMesh, ReconstructReport};
use crate::mesh::basis::{Basis, NodalMesh};
use crate::mesh::Mesh;
use glam::Vec3;
use std::time::Instant;

/// Local node triples of the display triangles of one element (see
/// [`Basis::shape`] for the local order), counter-clockwise like the element.
fn local_triangles(basis: Basis, corners: usize) -> &'static [[usize; 3]] {
    match (basis, corners) {
        (Basis::Quadratic, 4) => &[
            [0, 4, 8],
            [0, 8, 7],
            [4, 1, 5],
            [4, 5, 8],
            [8, 5, 2],
            [8, 2, 6],
            [7, 8, 6],
            [7, 6, 3],
        ],
        (Basis::Quadratic, _) => &[[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]],
        (_, 4) => &[[0, 1, 2], [0, 2, 3]],
        _ => &[[0, 1, 2]],
    }
}

/// The lit mesh of nodal values `radiosity` (one per node of `nodal`, on `mesh`), timed
/// from `start`.
pub fn nodal(
    mesh: &Mesh,
    nodal: &NodalMesh,
    radiosity: &[[f64; 3]],
    start: Instant,
) -> (LitMesh, ReconstructReport) {
    let mut lit = LitMesh {
        positions: nodal.positions.clone(),
        normals: nodal.normals.clone(),
        radiosity: radiosity.iter().map(|b| b.map(|x| x as f32)).collect(),
        triangles: Vec::new(),
    };
    let mut hanging = nodal.edge_nodes.iter().peekable();
    for (e, element) in mesh.elements.iter().enumerate() {
        let ids = &nodal.element_nodes[e];
        let len = element.corner_count();
        if hanging.peek().is_some_and(|h| h.0 as usize == e) {
            // Nodes of split neighbours hang on this element's edges: draw it as a fan
            // about its centre through them, so no edge has a vertex on one side only
            // (their values lie on the edge's line, so the shading is the same).
            let mut ring = Vec::new();
            for k in 0..len {
                ring.push(ids[k]);
                while let Some(&&(_, _, _, node)) = hanging
                    .peek()
                    .filter(|h| h.0 as usize == e && h.1 as usize == k)
                {
                    ring.push(node);
                    hanging.next();
                }
            }
            // The centre's value is the corners' mean, as the bilinear map has it there.
            let centre = lit.positions.len() as u32;
            let corners = &ids[..len];
            let (mut position, mut value) = (Vec3::ZERO, Vec3::ZERO);
            for &n in corners {
                position += nodal.positions[n as usize] / len as f32;
                value += Vec3::from(lit.radiosity[n as usize]) / len as f32;
            }
            lit.positions.push(position);
            lit.normals.push(element.normal);
            lit.radiosity.push(value.to_array());
            for k in 0..ring.len() {
                lit.triangles
                    .push([ring[k], ring[(k + 1) % ring.len()], centre]);
            }
            continue;
        }
        for t in local_triangles(nodal.basis, len) {
            lit.triangles.push(t.map(|a| ids[a]));
        }
    }
    let report = ReconstructReport::without_rays(&lit, start);
    (lit, report)
}
