//! Wavefront OBJ + MTL input.
//!
//! Read from the OBJ: `v x y z [w]` (an optional `w` divides the coordinates; vertex colours
//! after them are ignored), `f` with any number of vertices (references `v`, `v/vt`,
//! `v//vn` or `v/vt/vn`; negative ones count back from the latest vertex, `-1` being it),
//! `o` and `g` (each name is a group of the scene; faces before either are in group
//! `default`), `usemtl`, and `mtllib` with one or more file names, on as many lines as
//! needed. Other statements (`vt`, `vn`, `l`, `p`, `s`, ...) are ignored. Faces stay
//! polygons: the scene builder keeps convex ones whole and triangulates the others.
//!
//! Conventions: `Kd` is the diffuse reflectance (linear RGB), `Ke` the emitted **radiance**
//! W/(m^2 sr) (the pbrt/Mitsuba reading), so the emitted exitance is `E = pi * Ke`. MTL files
//! are found relative to the OBJ file's folder. Read from them: `newmtl` (the rest of the
//! line is the name), `Kd` and `Ke` as `r g b` or a single grey value (the format's `g` and
//! `b` default to `r`); a material without `Kd` is black, without `Ke` dark. Other
//! statements (`Ka`, `Ks`, `Ns`, `d`, `illum`, texture maps, ...) are ignored.
//!
//! Forgiving where a scene can still be rendered, strict elsewhere: a material library that
//! cannot be read, a `usemtl` naming no known material, and faces before any `usemtl` get the
//! default material (grey reflectance [`DEFAULT_REFLECTANCE`]) and a warning in the scene's
//! report. Malformed statements, face indices that are 0 or out of range, non-finite
//! coordinates and unusable faces (self-intersecting ones) are errors with `file:line`.

use super::{Files, LoadError};
use crate::scene::{
    default_material, Material, MaterialId, Scene, SceneBuilder, SceneError, DEFAULT_REFLECTANCE,
};
use glam::Vec3;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Reads an OBJ file and the MTL files it names.
pub fn load_obj(path: &Path) -> Result<Scene, LoadError> {
    let bytes = std::fs::read(path).map_err(|e| LoadError::io(path, e))?;
    parse_with(path, &bytes, Files::Disk)
}

/// Parses an OBJ file's bytes into a scene, its MTL files given by `mtl`: `path` names the
/// input in errors and is the file `mtllib` names are relative to, and `mtl` gets each name
/// joined to its folder (`a.mtl` for `mtllib a.mtl` in `scene.obj`); `None` is a library
/// that cannot be read, a warning as for a missing file.
pub fn parse_bytes(
    path: &Path,
    bytes: &[u8],
    mtl: impl Fn(&Path) -> Option<Vec<u8>>,
) -> Result<Scene, LoadError> {
    parse_with(path, bytes, Files::Memory(&mtl))
}

/// Parses OBJ bytes whose MTL files come from `files`, and builds the scene with every
/// error located in the OBJ or MTL file.
pub(crate) fn parse_with(path: &Path, bytes: &[u8], files: Files) -> Result<Scene, LoadError> {
    let parsed = parse_builder(path, bytes, &super::file_stem(path), files)?;
    parsed
        .builder
        .build()
        .map_err(|e| locate_scene_error(path, &parsed.libraries, &parsed.face_lines, e))
}

/// The MTL files read and the materials they define.
struct Libraries {
    /// Each file read, with its text (to locate material errors).
    files: Vec<(PathBuf, String)>,
    /// Material name -> id in the builder; the first definition of a name wins.
    by_name: HashMap<String, MaterialId>,
}

/// Reads an OBJ file and the MTL files it names into an unvalidated builder, for callers
/// that add to the scene before building it.
pub fn read_obj(path: &Path) -> Result<SceneBuilder, LoadError> {
    let bytes = std::fs::read(path).map_err(|e| LoadError::io(path, e))?;
    Ok(parse_builder(path, &bytes, "", Files::Disk)?.builder)
}

/// OBJ text read into a builder, with what locates the builder's errors later.
pub(crate) struct Parsed {
    pub(crate) builder: SceneBuilder,
    /// The MTL files read, with their text.
    libraries: Vec<(PathBuf, String)>,
    /// The OBJ line of each face.
    face_lines: Vec<usize>,
}

/// Reads OBJ bytes into a builder; MTL files come from `files`, relative to `path`'s folder.
/// A library that cannot be read is a warning; one that is not UTF-8 or not MTL, an error.
pub(crate) fn parse_builder(
    path: &Path,
    bytes: &[u8],
    name: &str,
    files: Files,
) -> Result<Parsed, LoadError> {
    let text = super::utf8(path, bytes)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mtl_source = |mtl: &Path| -> Result<(PathBuf, String), LoadError> {
        let p = dir.join(mtl);
        let bytes = files.read(&p).map_err(|e| LoadError::io(&p, e))?;
        let text = super::utf8(&p, &bytes)?.to_string();
        Ok((p, text))
    };
    parse_text(path, text, name, mtl_source)
}

fn parse_text(
    path: &Path,
    text: &str,
    name: &str,
    mtl_source: impl Fn(&Path) -> Result<(PathBuf, String), LoadError>,
) -> Result<Parsed, LoadError> {
    let mut builder = SceneBuilder::new(name);
    // Libraries first, wherever their `mtllib` lines are, so `usemtl` finds every material.
    let libraries = load_libraries(path, text, &mtl_source, &mut builder)?;
    let mut positions: Vec<Vec3> = Vec::new();
    let mut group = String::from("default");
    // The material of the next faces: `None` before any `usemtl`.
    let mut current: Option<MaterialId> = None;
    let mut default_id: Option<MaterialId> = None;
    // Unknown material names: (name, first line, faces using it); the one in use, if any.
    let mut unknown: Vec<(String, usize, usize)> = Vec::new();
    let mut current_unknown: Option<usize> = None;
    let mut faces_without_material = 0usize;
    // The line of each face, to locate the builder's errors.
    let mut face_lines: Vec<usize> = Vec::new();

    for (n, line) in text.lines().enumerate() {
        let line_no = n + 1;
        let bad = |what: &str| {
            LoadError::parse(path, Some(line_no), &format!("{what}: '{}'", line.trim()))
        };
        let mut tokens = line.split_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        // Words after a `#` are a comment.
        let args: Vec<&str> = tokens.take_while(|t| !t.starts_with('#')).collect();
        let rest = || line.trim_start()[keyword.len()..].trim();
        match keyword {
            "v" => {
                if args.len() < 3 {
                    return Err(bad("vertex needs 3 coordinates"));
                }
                let mut c = [0.0f32; 4];
                for (k, a) in args.iter().take(3).enumerate() {
                    c[k] = a
                        .parse::<f32>()
                        .map_err(|_| bad("malformed vertex coordinate"))?;
                }
                let mut v = Vec3::new(c[0], c[1], c[2]);
                if args.len() == 4 {
                    // x y z w: homogeneous coordinates (more values are colours, ignored).
                    let w: f32 = args[3]
                        .parse()
                        .map_err(|_| bad("malformed vertex weight"))?;
                    if !(w.is_finite() && w != 0.0) {
                        return Err(bad("vertex weight must be finite and non-zero"));
                    }
                    v /= w;
                }
                if !v.is_finite() {
                    return Err(bad("non-finite vertex coordinate"));
                }
                positions.push(v);
            }
            "f" => {
                if args.len() < 3 {
                    return Err(bad("face needs at least 3 vertices"));
                }
                let mut vertices = Vec::with_capacity(args.len());
                for a in &args {
                    let field = a.split('/').next().unwrap_or("");
                    let i: i64 = field.parse().map_err(|_| bad("malformed face index"))?;
                    let count = positions.len() as i64;
                    // OBJ counts from 1; negative indices count back from the latest vertex.
                    let resolved = if i < 0 { count + i } else { i - 1 };
                    if i == 0 || !(0..count).contains(&resolved) {
                        let range = if i < 0 { "-1..=-" } else { "1..=" };
                        return Err(bad(&format!(
                            "face index {i} out of range ({range}{count} with {count} vertices \
                             so far)"
                        )));
                    }
                    vertices.push(positions[resolved as usize]);
                }
                let material = match current {
                    Some(id) => {
                        if let Some(u) = current_unknown {
                            unknown[u].2 += 1;
                        }
                        id
                    }
                    None => {
                        faces_without_material += 1;
                        *default_id.get_or_insert_with(|| builder.material(default_material()))
                    }
                };
                builder.face(&group, vertices, material);
                face_lines.push(line_no);
            }
            "o" | "g" => {
                group = match rest() {
                    "" => "default".to_string(),
                    name => name.to_string(),
                };
            }
            "usemtl" => {
                let name = rest();
                if name.is_empty() {
                    return Err(bad("usemtl needs a material name"));
                }
                current_unknown = None;
                current = Some(match libraries.by_name.get(name) {
                    Some(&id) => id,
                    None => {
                        let u = match unknown.iter().position(|(n, _, _)| n == name) {
                            Some(u) => u,
                            None => {
                                unknown.push((name.to_string(), line_no, 0));
                                unknown.len() - 1
                            }
                        };
                        current_unknown = Some(u);
                        *default_id.get_or_insert_with(|| builder.material(default_material()))
                    }
                });
            }
            _ => {}
        }
    }

    let default = format!(
        "the default material (grey reflectance {})",
        DEFAULT_REFLECTANCE[0]
    );
    for (name, line, faces) in &unknown {
        builder.warning(format!(
            "{}:{line}: unknown material '{name}' ({faces} faces): using {default}",
            path.display()
        ));
    }
    if faces_without_material > 0 {
        builder.warning(format!(
            "{}: {faces_without_material} faces come before any usemtl: using {default}",
            path.display()
        ));
    }
    Ok(Parsed {
        builder,
        libraries: libraries.files,
        face_lines,
    })
}

/// Reads every material library named on `mtllib` lines, in order, into the builder.
fn load_libraries(
    path: &Path,
    text: &str,
    mtl_source: &impl Fn(&Path) -> Result<(PathBuf, String), LoadError>,
    builder: &mut SceneBuilder,
) -> Result<Libraries, LoadError> {
    let mut libraries = Libraries {
        files: Vec::new(),
        by_name: HashMap::new(),
    };
    let mut first_file: HashMap<String, PathBuf> = HashMap::new();
    let mut requested: Vec<String> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let trimmed = line.trim();
        if trimmed.split_whitespace().next() != Some("mtllib") {
            continue;
        }
        let rest = trimmed["mtllib".len()..].trim();
        // Several names are separated by spaces; a single name may contain spaces too.
        let whole = (rest.contains(char::is_whitespace) && mtl_source(Path::new(rest)).is_ok())
            .then(|| vec![rest]);
        for file in whole.unwrap_or_else(|| rest.split_whitespace().collect()) {
            if requested.iter().any(|r| r == file) {
                continue;
            }
            requested.push(file.to_string());
            let (mtl_path, mtl) = match mtl_source(Path::new(file)) {
                Ok(found) => found,
                Err(LoadError::Io { path: p, source }) => {
                    builder.warning(format!(
                        "{}:{}: material library {} cannot be read ({source}): its materials \
                         are replaced by the default material",
                        path.display(),
                        n + 1,
                        p.display()
                    ));
                    continue;
                }
                Err(e) => return Err(e),
            };
            for m in parse_mtl(&mtl_path, &mtl)? {
                if let Some(first) = first_file.get(&m.name) {
                    builder.warning(format!(
                        "{}: material '{}' is defined again (first in {}): the first definition \
                         is used",
                        mtl_path.display(),
                        m.name,
                        first.display()
                    ));
                    continue;
                }
                let id = builder.material(Material {
                    name: m.name.clone(),
                    reflectance: m.reflectance.unwrap_or([0.0; 3]),
                    emission: m.emission.unwrap_or([0.0; 3]),
                });
                first_file.insert(m.name.clone(), mtl_path.clone());
                libraries.by_name.insert(m.name, id);
            }
            libraries.files.push((mtl_path, mtl));
        }
    }
    Ok(libraries)
}

/// A material as an MTL file defines it.
struct MtlMaterial {
    name: String,
    /// `Kd`, where given.
    reflectance: Option<[f32; 3]>,
    /// `Ke`, where given.
    emission: Option<[f32; 3]>,
}

/// Reads the materials of an MTL file (see the module documentation for what is read);
/// malformed `newmtl`, `Kd` and `Ke` lines are errors at their line. Values are checked for
/// range when the scene is built, which locates its errors back to these lines.
fn parse_mtl(path: &Path, text: &str) -> Result<Vec<MtlMaterial>, LoadError> {
    let mut materials: Vec<MtlMaterial> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let bad =
            |what: &str| LoadError::parse(path, Some(n + 1), &format!("{what}: '{}'", line.trim()));
        let mut words = line.split_whitespace();
        let Some(keyword) = words.next() else {
            continue;
        };
        match keyword {
            "newmtl" => {
                let name = line.trim_start()[keyword.len()..].trim();
                if name.is_empty() {
                    return Err(bad("newmtl needs a material name"));
                }
                materials.push(MtlMaterial {
                    name: name.to_string(),
                    reflectance: None,
                    emission: None,
                });
            }
            "Kd" | "Ke" => {
                let Some(m) = materials.last_mut() else {
                    return Err(bad(&format!("{keyword} before any newmtl")));
                };
                // Words after a `#` are a comment.
                let values: Vec<&str> = words.take_while(|w| !w.starts_with('#')).collect();
                let numbers: Option<Vec<f32>> = values.iter().map(|v| v.parse().ok()).collect();
                let rgb = match numbers.as_deref() {
                    Some(&[grey]) => [grey; 3],
                    Some(&[r, g, b]) => [r, g, b],
                    _ => return Err(bad(&format!("{keyword} needs 1 or 3 numbers"))),
                };
                if keyword == "Kd" {
                    m.reflectance = Some(rgb);
                } else {
                    m.emission = Some(rgb);
                }
            }
            _ => {}
        }
    }
    Ok(materials)
}

/// Adds the file and line to a scene error: a face's line in the OBJ, or the MTL line of a
/// bad material value.
fn locate_scene_error(
    path: &Path,
    mtl_files: &[(PathBuf, String)],
    face_lines: &[usize],
    e: SceneError,
) -> LoadError {
    match &e {
        SceneError::Face { face, .. } => {
            return LoadError::parse(path, face_lines.get(*face).copied(), &e.to_string());
        }
        SceneError::Material { material, message } => {
            let keyword = if message.contains("(Kd)") { "Kd" } else { "Ke" };
            for (p, text) in mtl_files {
                let mut inside = false;
                for (n, line) in text.lines().enumerate() {
                    let mut t = line.split_whitespace();
                    match t.next() {
                        Some("newmtl") => {
                            inside = line.trim_start()["newmtl".len()..].trim() == material
                        }
                        Some(k) if inside && k == keyword => {
                            return LoadError::parse(p, Some(n + 1), &e.to_string())
                        }
                        _ => {}
                    }
                }
            }
        }
        _ => {}
    }
    LoadError::Scene {
        path: path.to_path_buf(),
        source: e,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Parses `obj` with MTL files from `(name, text)` pairs; other names are missing files.
    fn parse_with(obj: &str, mtls: &[(&str, &str)]) -> Result<Scene, LoadError> {
        parse_bytes(Path::new("t.obj"), obj.as_bytes(), |p| {
            let name = p.to_string_lossy();
            mtls.iter()
                .find(|(n, _)| *n == name)
                .map(|(_, t)| t.as_bytes().to_vec())
        })
    }

    fn parse_str(obj: &str, mtl: &str) -> Result<Scene, LoadError> {
        parse_with(obj, &[("t.mtl", mtl)])
    }

    const MTL: &str = "newmtl w\nKd 0.5 0.5 0.5\nKe 1 1 1\n";
    const SQUARE: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n";

    fn reflectance_of(s: &Scene, polygon: usize) -> [f32; 3] {
        s.material_of(&s.polygons[polygon]).reflectance
    }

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
        assert!(s.report.warnings.is_empty(), "{:?}", s.report.warnings);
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
        let e = parse_str("v 0 0 1e39\n", MTL).unwrap_err().to_string();
        assert!(e.contains("t.obj:1") && e.contains("non-finite"), "{e}");
        let e = parse_str("v 0 0 1 0\n", MTL).unwrap_err().to_string();
        assert!(e.contains("t.obj:1") && e.contains("weight"), "{e}");
        let e = parse_str("v 0 0 0\nv 1 0 0\nf 1 2\n", MTL)
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.obj:3") && e.contains("at least 3"), "{e}");
        let e = parse_str("usemtl\n", MTL).unwrap_err().to_string();
        assert!(e.contains("t.obj:1") && e.contains("usemtl"), "{e}");
    }

    #[test]
    fn negative_indices_count_back_and_zero_or_beyond_is_an_error_at_its_line() {
        // Relative references to the four latest vertices, after an unrelated one.
        let s = parse_str(
            &format!("mtllib t.mtl\nusemtl w\nv 5 5 5\n{SQUARE}f -4 -3 -2 -1\nf 2 3 -1\n"),
            MTL,
        )
        .unwrap();
        assert_eq!(s.polygons.len(), 2);
        assert_eq!(
            s.polygons[0].vertices,
            vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y]
        );
        assert_eq!(s.polygons[1].vertices, vec![Vec3::ZERO, Vec3::X, Vec3::Y]);
        for (face, line) in [("f 0 1 2", 5), ("f -5 -1 -2", 5), ("f 1 2 x", 5)] {
            let e = parse_str(&format!("{SQUARE}{face}\n"), MTL)
                .unwrap_err()
                .to_string();
            assert!(e.contains(&format!("t.obj:{line}")), "{face}: {e}");
        }
        let e = parse_str(&format!("{SQUARE}f -5 -1 -2\n"), MTL)
            .unwrap_err()
            .to_string();
        assert!(e.contains("face index -5 out of range (-1..=-4"), "{e}");
    }

    #[test]
    fn homogeneous_coordinates_are_divided_and_comments_skipped() {
        let s = parse_str(
            "mtllib t.mtl\nusemtl w\nv 0 0 0 # origin\nv 2 0 0 2\nv 0 4 0 4\nf 1 2 3 # tri\n",
            MTL,
        )
        .unwrap();
        assert_eq!(s.polygons[0].vertices, vec![Vec3::ZERO, Vec3::X, Vec3::Y]);
    }

    #[test]
    fn several_libraries_on_one_line_and_on_several_lines() {
        let obj = format!(
            "mtllib a.mtl b.mtl\nmtllib c.mtl\n{SQUARE}usemtl red\nf 1 2 3\nusemtl green\n\
             f 1 3 4\nusemtl light\nf 4 3 2 1\n"
        );
        let s = parse_with(
            &obj,
            &[
                ("a.mtl", "newmtl red\nKd 0.6 0.1 0.1\n"),
                ("b.mtl", "newmtl green\nKd 0.1 0.6 0.1\n"),
                ("c.mtl", "newmtl light\nKd 0 0 0\nKe 2 2 2\n"),
            ],
        )
        .unwrap();
        assert_eq!(reflectance_of(&s, 0), [0.6, 0.1, 0.1]);
        assert_eq!(reflectance_of(&s, 1), [0.1, 0.6, 0.1]);
        assert_eq!(s.material_of(&s.polygons[2]).emission, [2.0; 3]);
        assert!(s.report.warnings.is_empty(), "{:?}", s.report.warnings);
        // A name defined twice: the first definition is used, with a warning.
        let s = parse_with(
            &obj,
            &[
                ("a.mtl", "newmtl red\nKd 0.6 0.1 0.1\n"),
                (
                    "b.mtl",
                    "newmtl green\nKd 0.1 0.6 0.1\nnewmtl red\nKd 0.2 0.2 0.2\n",
                ),
                ("c.mtl", "newmtl light\nKd 0 0 0\nKe 2 2 2\n"),
            ],
        )
        .unwrap();
        assert_eq!(reflectance_of(&s, 0), [0.6, 0.1, 0.1]);
        assert!(
            s.report
                .warnings
                .iter()
                .any(|w| w.contains("'red' is defined again")),
            "{:?}",
            s.report.warnings
        );
    }

    #[test]
    fn missing_library_and_unknown_material_warn_and_use_the_default() {
        let obj = format!(
            "mtllib missing.mtl t.mtl\n{SQUARE}usemtl w\nf 1 2 3\nusemtl paint\nf 1 3 4\n\
             f 4 3 1\nusemtl gone\nf 2 3 4\n"
        );
        let s = parse_with(&obj, &[("t.mtl", MTL)]).unwrap();
        let w = &s.report.warnings;
        assert!(
            w.iter().any(|w| w.contains("t.obj:1")
                && w.contains("missing.mtl")
                && w.contains("cannot be read")),
            "{w:?}"
        );
        assert!(
            w.iter()
                .any(|w| w.contains("t.obj:8") && w.contains("'paint' (2 faces)")),
            "{w:?}"
        );
        assert!(w
            .iter()
            .any(|w| w.contains("t.obj:11") && w.contains("'gone' (1 faces)")));
        // The material from the library that exists, the default for the others.
        assert_eq!(s.material_of(&s.polygons[0]).name, "w");
        for p in &s.polygons[1..] {
            assert_eq!(s.material_of(p).name, "default");
            assert_eq!(s.material_of(p).reflectance, DEFAULT_REFLECTANCE);
        }
        // No library at all: every face gets the default material, which does not emit.
        let s = parse_with(&format!("usemtl w\n{SQUARE}f 1 2 3\n"), &[]);
        assert!(matches!(
            s,
            Err(LoadError::Scene {
                source: SceneError::NoEmitter,
                ..
            })
        ));
    }

    #[test]
    fn groups_and_objects_become_scene_groups() {
        // Two faces sharing an edge, with one material, are one surface only in one group.
        let obj = format!(
            "mtllib t.mtl\nusemtl w\n{SQUARE}v 2 0 0\nv 2 1 0\n\
             o table\nf 1 2 3 4\ng top\nf 2 5 6 3\ng table\nf 1 3 4\n"
        );
        let s = parse_str(&obj, MTL).unwrap();
        let names: Vec<&str> = s
            .polygons
            .iter()
            .map(|p| s.surfaces[p.surface as usize].name.as_str())
            .collect();
        assert_eq!(names, vec!["table", "top", "table"]);
        assert_ne!(s.polygons[0].surface, s.polygons[1].surface);
        let s = parse_str(
            &format!("mtllib t.mtl\nusemtl w\n{SQUARE}v 2 0 0\nv 2 1 0\nf 1 2 3 4\nf 2 5 6 3\n"),
            MTL,
        )
        .unwrap();
        assert_eq!(s.surfaces.len(), 1);
        assert_eq!(s.surfaces[0].name, "default");
    }

    #[test]
    fn ngons_are_triangulated_and_self_intersecting_ones_name_their_line() {
        // An L-shaped hexagon, concave at (1, 1).
        let l = "v 0 0 0\nv 2 0 0\nv 2 1 0\nv 1 1 0\nv 1 2 0\nv 0 2 0\n";
        let s = parse_str(&format!("mtllib t.mtl\nusemtl w\n{l}f 1 2 3 4 5 6\n"), MTL).unwrap();
        assert_eq!(s.report.nonconvex_triangulated, 1);
        assert_eq!(s.polygons.len(), 4);
        assert!((s.total_area() - 3.0).abs() < 1e-6);
        let e = parse_str(
            &format!("mtllib t.mtl\nusemtl w\n{l}\nf 1 2 3 4 5 6\nf 1 3 2 4\n"),
            MTL,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("t.obj:11")
                && e.contains("face 1 (default)")
                && e.contains("self-intersecting"),
            "{e}"
        );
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
