//! Wavefront OBJ + MTL input (through `tobj`).
//!
//! Conventions: `Kd` is the diffuse reflectance (linear RGB), `Ke` the emitted **radiance**
//! W/(m^2 sr) (the pbrt/Mitsuba reading), so the emitted exitance is `E = pi * Ke`. Faces are
//! read as polygons without triangulation; each `o`/`g` group becomes a group of the scene.

use super::LoadError;
use crate::scene::{Material, Scene, SceneBuilder, SceneError};
use glam::Vec3;
use std::cell::RefCell;
use std::io::{BufReader, Cursor};
use std::path::{Path, PathBuf};

/// Reads an OBJ file and the MTL files it names.
pub fn load_obj(path: &Path) -> Result<Scene, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|e| LoadError::io(path, e))?;
    let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mtl_text = |mtl: &Path| -> Result<(PathBuf, String), LoadError> {
        let p = dir.join(mtl);
        std::fs::read_to_string(&p)
            .map(|t| (p.clone(), t))
            .map_err(|e| LoadError::io(&p, e))
    };
    parse(path, &text, &name, mtl_text)
}

/// Reads an OBJ file and the MTL files it names into an unvalidated builder, for callers
/// that add to the scene before building it.
pub fn read_obj(path: &Path) -> Result<SceneBuilder, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|e| LoadError::io(path, e))?;
    let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let mtl_text = |mtl: &Path| -> Result<(PathBuf, String), LoadError> {
        let p = dir.join(mtl);
        std::fs::read_to_string(&p)
            .map(|t| (p.clone(), t))
            .map_err(|e| LoadError::io(&p, e))
    };
    Ok(parse_builder(path, &text, "", mtl_text)?.0)
}

/// Parses OBJ text whose MTL files come from `mtl_source` (path as written in `mtllib`).
pub(crate) fn parse(
    path: &Path,
    text: &str,
    name: &str,
    mtl_source: impl Fn(&Path) -> Result<(PathBuf, String), LoadError>,
) -> Result<Scene, LoadError> {
    let (builder, mtl_files) = parse_builder(path, text, name, mtl_source)?;
    builder
        .build()
        .map_err(|e| locate_scene_error(path, &mtl_files, e))
}

/// The faces and materials of OBJ text, and the MTL files read (for error locations).
#[allow(clippy::type_complexity)]
fn parse_builder(
    path: &Path,
    text: &str,
    name: &str,
    mtl_source: impl Fn(&Path) -> Result<(PathBuf, String), LoadError>,
) -> Result<(SceneBuilder, Vec<(PathBuf, String)>), LoadError> {
    // Find the problem line ourselves first: tobj's errors carry no location.
    check_lines(path, text)?;
    // tobj takes an `Fn` loader; collect what it saw through cells.
    let mtl_files: RefCell<Vec<(PathBuf, String)>> = RefCell::new(Vec::new());
    let mtl_error: RefCell<Option<LoadError>> = RefCell::new(None);
    let options = tobj::LoadOptions {
        triangulate: false,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let loaded = tobj::load_obj_buf(&mut BufReader::new(Cursor::new(text)), &options, |mtl| {
        let source = mtl_source(mtl);
        match source {
            Ok((p, t)) => {
                let parsed = tobj::load_mtl_buf(&mut BufReader::new(Cursor::new(t.as_bytes())));
                if parsed.is_err() {
                    mtl_error.borrow_mut().get_or_insert(LoadError::parse(
                        &p,
                        None,
                        "malformed MTL file",
                    ));
                }
                mtl_files.borrow_mut().push((p, t));
                parsed
            }
            Err(e) => {
                mtl_error.borrow_mut().get_or_insert(e);
                Err(tobj::LoadError::OpenFileFailed)
            }
        }
    });
    let (models, materials) =
        loaded.map_err(|e| LoadError::parse(path, None, &format!("malformed OBJ: {e}")))?;
    if let Some(e) = mtl_error.into_inner() {
        return Err(e);
    }
    let mtl_files = mtl_files.into_inner();
    let materials = materials.unwrap_or_default();

    let mut builder = SceneBuilder::new(name);
    let mut ids = Vec::with_capacity(materials.len());
    for m in &materials {
        ids.push(builder.material(Material {
            name: m.name.clone(),
            reflectance: m.diffuse.unwrap_or([0.0; 3]),
            emission: m.emissive.unwrap_or([0.0; 3]),
        }));
    }
    let mut default_material = None;
    for model in &models {
        let mesh = &model.mesh;
        let material = match mesh.material_id.and_then(|i| ids.get(i)) {
            Some(&id) => id,
            None => *default_material.get_or_insert_with(|| {
                tracing::warn!(
                    "{}: group '{}' has no material; using grey reflectance 0.5",
                    path.display(),
                    model.name
                );
                builder.material(Material {
                    name: "default".into(),
                    reflectance: [0.5; 3],
                    emission: [0.0; 3],
                })
            }),
        };
        let position = |i: u32| {
            let k = 3 * i as usize;
            Vec3::new(
                mesh.positions[k],
                mesh.positions[k + 1],
                mesh.positions[k + 2],
            )
        };
        let mut start = 0usize;
        let arities: Vec<u32> = if mesh.face_arities.is_empty() {
            vec![3; mesh.indices.len() / 3]
        } else {
            mesh.face_arities.clone()
        };
        for arity in arities {
            let face = &mesh.indices[start..start + arity as usize];
            start += arity as usize;
            builder.face(
                &model.name,
                face.iter().map(|&i| position(i)).collect(),
                material,
            );
        }
    }
    Ok((builder, mtl_files))
}

/// Checks each `v` and `f` line so that malformed input is reported with its line.
fn check_lines(path: &Path, text: &str) -> Result<(), LoadError> {
    let mut vertices = 0i64;
    for (n, line) in text.lines().enumerate() {
        let line_no = n + 1;
        let mut tokens = line.split_whitespace();
        let bad = |what: &str| {
            LoadError::parse(path, Some(line_no), &format!("{what}: '{}'", line.trim()))
        };
        match tokens.next() {
            Some("v") => {
                let coords: Vec<&str> = tokens.collect();
                if coords.len() < 3 {
                    return Err(bad("vertex needs 3 coordinates"));
                }
                for c in &coords[..3] {
                    match c.parse::<f32>() {
                        Ok(x) if x.is_finite() => {}
                        Ok(_) => return Err(bad("non-finite vertex coordinate")),
                        Err(_) => return Err(bad("malformed vertex coordinate")),
                    }
                }
                vertices += 1;
            }
            Some("f") => {
                let refs: Vec<&str> = tokens.collect();
                if refs.len() < 3 {
                    return Err(bad("face needs at least 3 vertices"));
                }
                for r in refs {
                    let index = r.split('/').next().unwrap_or("");
                    let i: i64 = index.parse().map_err(|_| bad("malformed face index"))?;
                    let resolved = if i < 0 { vertices + i + 1 } else { i };
                    if i == 0 || resolved < 1 || resolved > vertices {
                        return Err(bad(&format!(
                            "face index {i} out of range (1..={vertices} vertices so far)"
                        )));
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// Adds the MTL file and line to a material error, where the material can be found.
fn locate_scene_error(path: &Path, mtl_files: &[(PathBuf, String)], e: SceneError) -> LoadError {
    if let SceneError::Material { material, message } = &e {
        let keyword = if message.contains("(Kd)") { "Kd" } else { "Ke" };
        for (p, text) in mtl_files {
            let mut inside = false;
            for (n, line) in text.lines().enumerate() {
                let mut t = line.split_whitespace();
                match t.next() {
                    Some("newmtl") => inside = t.next() == Some(material.as_str()),
                    Some(k) if inside && k == keyword => {
                        return LoadError::parse(p, Some(n + 1), &e.to_string())
                    }
                    _ => {}
                }
            }
        }
    }
    LoadError::Scene {
        path: path.to_path_buf(),
        source: e,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_str(obj: &str, mtl: &str) -> Result<Scene, LoadError> {
        let mtl = mtl.to_string();
        parse(Path::new("t.obj"), obj, "t", |p| {
            Ok((p.to_path_buf(), mtl.clone()))
        })
    }

    const MTL: &str = "newmtl w\nKd 0.5 0.5 0.5\nKe 1 1 1\n";

    #[test]
    fn reads_polygons_and_materials() {
        let s = parse_str(
            "mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl w\nf 1 2 3 4\n",
            MTL,
        )
        .unwrap();
        assert_eq!(s.polygons.len(), 1);
        assert_eq!(s.polygons[0].vertices.len(), 4);
        assert_eq!(s.materials[0].emission, [1.0; 3]);
        assert!((s.polygons[0].normal() - Vec3::Z).length() < 1e-6);
    }

    #[test]
    fn malformed_lines_name_the_line() {
        let e = parse_str("v 0 0 0\nv 1 x 0\n", MTL)
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.obj:2"), "{e}");
        let e = parse_str("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 9\n", MTL)
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.obj:4") && e.contains("out of range"), "{e}");
        let e = parse_str("v 0 0 nan\n", MTL).unwrap_err().to_string();
        assert!(e.contains("t.obj:1") && e.contains("non-finite"), "{e}");
    }

    #[test]
    fn bad_reflectance_names_mtl_line() {
        let e = parse_str(
            "mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nusemtl w\nf 1 2 3\n",
            "newmtl w\nKe 1 1 1\nKd 1.5 0.5 0.5\n",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("t.mtl:3") && e.contains("outside [0, 1]"), "{e}");
    }
}
