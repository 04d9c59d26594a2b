//! Grouping of polygons into surfaces: union of edge-connected polygons of one group and one
//! material whose normals differ by less than [`CREASE_ANGLE_DEG`].

use super::clean::FastMap;
use super::{Polygon, Surface, SurfaceId, CREASE_ANGLE_DEG};
use glam::Vec3;

/// Sets `polygon.surface` for every polygon and returns the surfaces.
pub(super) fn assign(
    polygons: &mut [Polygon],
    groups: &[u32],
    group_names: &[String],
) -> Vec<Surface> {
    let scale = polygons
        .iter()
        .flat_map(|p| &p.vertices)
        .fold(0.0f32, |m, v| m.max(v.abs().max_element()))
        .max(1e-6);
    let quantum = 1e-6 * scale;
    let key = |v: Vec3| {
        let q = (v / quantum).round();
        (q.x as i64, q.y as i64, q.z as i64)
    };
    let cos_crease = CREASE_ANGLE_DEG.to_radians().cos();
    let normals: Vec<Vec3> = polygons.iter().map(|p| p.normal()).collect();

    // Link polygons that share an edge (by welded endpoint positions).
    let mut parent: Vec<usize> = (0..polygons.len()).collect();
    let mut edges: FastMap<(Key, Key), Vec<usize>> = FastMap::default();
    for (i, p) in polygons.iter().enumerate() {
        for k in 0..p.vertices.len() {
            let (a, b) = (
                key(p.vertices[k]),
                key(p.vertices[(k + 1) % p.vertices.len()]),
            );
            edges.entry((a.min(b), a.max(b))).or_default().push(i);
        }
    }
    for sharing in edges.values() {
        for (n, &i) in sharing.iter().enumerate() {
            for &j in &sharing[n + 1..] {
                let same = polygons[i].material == polygons[j].material
                    && groups[i] == groups[j]
                    && normals[i].dot(normals[j]) >= cos_crease;
                if same {
                    let (ri, rj) = (find(&mut parent, i), find(&mut parent, j));
                    parent[ri.max(rj)] = ri.min(rj);
                }
            }
        }
    }

    // Number the roots in polygon order so ids are deterministic.
    let mut ids: FastMap<usize, SurfaceId> = FastMap::default();
    let mut surfaces = Vec::new();
    for i in 0..polygons.len() {
        let root = find(&mut parent, i);
        let id = *ids.entry(root).or_insert_with(|| {
            surfaces.push(Surface {
                name: group_names[groups[i] as usize].clone(),
                material: polygons[i].material,
            });
            (surfaces.len() - 1) as SurfaceId
        });
        polygons[i].surface = id;
    }
    surfaces
}

/// A welded vertex position.
type Key = (i64, i64, i64);

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}
