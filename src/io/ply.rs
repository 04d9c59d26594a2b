//! PLY export and import of lit meshes.
//!
//! Per vertex: `float x y z`, `float nx ny nz`, `float radiosity_r radiosity_g radiosity_b`
//! (W/m^2, linear) and `uchar red green blue` (tone-mapped sRGB for viewers); faces as
//! `list uchar int vertex_indices`, counter-clockwise seen from the front side. Written as
//! binary little endian; read (any PLY flavour) through `ply-rs-bw`.

use super::LoadError;
use crate::reconstruct::LitMesh;
use glam::Vec3;
use std::io::Write;
use std::path::Path;

/// Writes a lit mesh; `colors` gives the display colour of each vertex.
pub fn write_ply(path: &Path, mesh: &LitMesh, colors: &[[u8; 3]]) -> std::io::Result<()> {
    super::write_atomically(path, |out| {
        write!(
            out,
            "ply\nformat binary_little_endian 1.0\ncomment radiosity W/m^2, linear RGB; metres\n\
             element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
             property float nx\nproperty float ny\nproperty float nz\n\
             property float radiosity_r\nproperty float radiosity_g\nproperty float radiosity_b\n\
             property uchar red\nproperty uchar green\nproperty uchar blue\n\
             element face {}\nproperty list uchar int vertex_indices\nend_header\n",
            mesh.positions.len(),
            mesh.triangles.len()
        )?;
        let mut buf = Vec::with_capacity(mesh.positions.len() * 39);
        for i in 0..mesh.positions.len() {
            let floats = mesh.positions[i]
                .to_array()
                .into_iter()
                .chain(mesh.normals[i].to_array())
                .chain(mesh.radiosity[i]);
            for f in floats {
                buf.extend_from_slice(&f.to_le_bytes());
            }
            buf.extend_from_slice(&colors[i]);
        }
        for t in &mesh.triangles {
            buf.push(3);
            for &v in t {
                buf.extend_from_slice(&(v as i32).to_le_bytes());
            }
        }
        out.write_all(&buf)
    })
}

/// Writes a lit mesh with display colours tone-mapped from its radiance `B / pi`
/// (`exposure`: linear factor, automatic when `None`, as for images).
pub fn write_lit_ply(path: &Path, mesh: &LitMesh, exposure: Option<f32>) -> std::io::Result<()> {
    use crate::render::tonemap;
    let k = super::vertex_exposure(mesh, exposure);
    let colors: Vec<[u8; 3]> = super::vertex_radiance(mesh)
        .iter()
        .map(|l| l.map(|x| tonemap::to_srgb8(x, k)))
        .collect();
    write_ply(path, mesh, &colors)
}

/// Reads a PLY mesh with per-vertex `radiosity_r/g/b` (or `red/green/blue`) into a lit mesh;
/// polygons are fan-triangulated and normals follow the winding.
pub fn read_ply(path: &Path) -> Result<LitMesh, LoadError> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Property};
    let file = std::fs::File::open(path).map_err(|e| LoadError::io(path, e))?;
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut std::io::BufReader::new(file))
        .map_err(|e| LoadError::parse(path, None, &format!("malformed PLY: {e}")))?;
    let bad = |m: &str| LoadError::parse(path, None, m);
    let vertices = ply
        .payload
        .get("vertex")
        .ok_or_else(|| bad("no vertex element"))?;
    let faces = ply
        .payload
        .get("face")
        .ok_or_else(|| bad("no face element"))?;
    let get = |e: &DefaultElement, k: &str| e.get(k).and_then(Property::to_f32_lossy);
    let names = match vertices.first() {
        Some(v) if v.contains_key("radiosity_r") => ["radiosity_r", "radiosity_g", "radiosity_b"],
        _ => ["red", "green", "blue"],
    };
    let mut mesh = LitMesh::default();
    for v in vertices {
        let f = |k| get(v, k).ok_or_else(|| bad(&format!("vertex lacks float '{k}'")));
        mesh.positions.push(Vec3::new(f("x")?, f("y")?, f("z")?));
        mesh.radiosity
            .push([f(names[0])?, f(names[1])?, f(names[2])?]);
    }
    let mut normals = vec![Vec3::ZERO; mesh.positions.len()];
    for face in faces {
        let idx = face
            .get("vertex_indices")
            .or_else(|| face.get("vertex_index"))
            .and_then(Property::to_u32_list)
            .ok_or_else(|| bad("face lacks vertex_indices"))?;
        if idx.iter().any(|&i| i as usize >= mesh.positions.len()) {
            return Err(bad("face index out of range"));
        }
        for k in 1..idx.len().saturating_sub(1) {
            let t = [idx[0], idx[k], idx[k + 1]];
            let p = t.map(|i| mesh.positions[i as usize]);
            let n = (p[1] - p[0]).cross(p[2] - p[0]);
            for i in t {
                normals[i as usize] += n;
            }
            mesh.triangles.push(t);
        }
    }
    mesh.normals = normals.into_iter().map(|n| n.normalize_or_zero()).collect();
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let mesh = LitMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            normals: vec![Vec3::Z; 3],
            radiosity: vec![[1.0, 2.0, 3.0], [0.5, 0.25, 0.125], [4.0, 5.0, 6.0]],
            triangles: vec![[0, 1, 2]],
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.ply");
        write_ply(&path, &mesh, &[[1, 2, 3]; 3]).unwrap();
        let back = read_ply(&path).unwrap();
        assert_eq!(back.positions, mesh.positions);
        assert_eq!(back.radiosity, mesh.radiosity);
        assert_eq!(back.triangles, mesh.triangles);
        assert!((back.normals[0] - Vec3::Z).length() < 1e-6);
    }
}
