//! Shared helpers of the integration tests: data paths, a quiet pipeline run, and glTF and
//! PLY writers.
#![allow(dead_code)]

use glam::Vec3;
use radiosity::pipeline::{self, Output, Settings};
use radiosity::progress::Progress;
use radiosity::scene::Scene;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Path of a file under tests/data.
pub fn data(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(path)
}

/// Loads an analytic case's scene.
pub fn case_scene(case: &str) -> Scene {
    radiosity::io::obj::load_obj(&data(&format!("{case}/scene.obj"))).expect("case scene loads")
}

/// Runs the pipeline without progress output.
pub fn run(scene: &Scene, settings: &Settings) -> Output {
    pipeline::run(scene, settings, &Progress::none()).expect("pipeline runs")
}

/// Writes a scene as glTF 2.0: `NAME.gltf` with its buffer in `NAME.bin` next to it. One
/// node and mesh per surface (named after the surface), polygons as triangle fans with
/// 16-bit indices, one material per scene material (emission as `emissiveFactor` times
/// `KHR_materials_emissive_strength`), and the scene's camera as a perspective camera.
pub fn write_gltf(scene: &Scene, dir: &Path, name: &str) -> PathBuf {
    let mut bin: Vec<u8> = Vec::new();
    let (mut views, mut accessors, mut meshes, mut nodes) = (vec![], vec![], vec![], vec![]);
    let mut view = |bin: &mut Vec<u8>, bytes: Vec<u8>, target: u32| {
        while bin.len() % 4 != 0 {
            bin.push(0);
        }
        views.push(json!({
            "buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len(), "target": target,
        }));
        bin.extend(bytes);
        views.len() - 1
    };
    for (s, surface) in scene.surfaces.iter().enumerate() {
        let mut positions: Vec<Vec3> = Vec::new();
        let mut indices: Vec<u16> = Vec::new();
        for p in scene.polygons.iter().filter(|p| p.surface == s as u32) {
            let first = positions.len() as u16;
            positions.extend(&p.vertices);
            for k in 1..p.vertices.len() as u16 - 1 {
                indices.extend([first, first + k, first + k + 1]);
            }
        }
        let (lo, hi) = positions.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        let p = view(
            &mut bin,
            positions
                .iter()
                .flat_map(|v| v.to_array())
                .flat_map(f32::to_le_bytes)
                .collect(),
            34962,
        );
        let i = view(
            &mut bin,
            indices.iter().flat_map(|i| i.to_le_bytes()).collect(),
            34963,
        );
        accessors.push(json!({
            "bufferView": p, "componentType": 5126, "count": positions.len(), "type": "VEC3",
            "min": lo.to_array(), "max": hi.to_array(),
        }));
        accessors.push(json!({
            "bufferView": i, "componentType": 5123, "count": indices.len(), "type": "SCALAR",
        }));
        meshes.push(json!({
            "name": surface.name,
            "primitives": [{
                "attributes": {"POSITION": accessors.len() - 2},
                "indices": accessors.len() - 1,
                "material": surface.material,
            }],
        }));
        nodes.push(json!({"name": surface.name, "mesh": s}));
    }
    let materials: Vec<Value> = scene
        .materials
        .iter()
        .map(|m| {
            let [r, g, b] = m.reflectance;
            let strength = m.emission.iter().fold(0.0f32, |a, &e| a.max(e));
            let mut material = json!({
                "name": m.name,
                "pbrMetallicRoughness": {"baseColorFactor": [r, g, b, 1.0], "metallicFactor": 0.0},
            });
            if strength > 0.0 {
                material["emissiveFactor"] = json!(m.emission.map(|e| e / strength));
                material["extensions"] =
                    json!({"KHR_materials_emissive_strength": {"emissiveStrength": strength}});
            }
            material
        })
        .collect();
    let mut cameras = vec![];
    if let Some(c) = &scene.camera {
        // The node's -z looks at the target: rotate -z onto the view direction.
        let rotation = glam::Quat::from_rotation_arc(-Vec3::Z, (c.target - c.eye).normalize());
        nodes.push(json!({
            "name": "camera", "camera": 0,
            "translation": c.eye.to_array(), "rotation": rotation.to_array(),
        }));
        cameras.push(json!({
            "type": "perspective",
            "perspective": {
                "yfov": c.vfov_deg.to_radians(),
                "aspectRatio": c.width as f32 / c.height as f32,
                "znear": 0.01,
            },
        }));
    }
    let bin_name = format!("{name}.bin");
    let document = json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_materials_emissive_strength"],
        "scene": 0,
        "scenes": [{"nodes": (0..nodes.len()).collect::<Vec<_>>()}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "cameras": cameras,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len(), "uri": bin_name}],
    });
    std::fs::write(dir.join(&bin_name), &bin).unwrap();
    let path = dir.join(format!("{name}.gltf"));
    std::fs::write(&path, serde_json::to_vec_pretty(&document).unwrap()).unwrap();
    path
}

/// A value of a PLY element, written as its declared type.
#[derive(Clone, Debug)]
pub enum PlyValue {
    /// `uchar`.
    UChar(u8),
    /// `float`.
    Float(f32),
    /// `double`.
    Double(f64),
    /// `list uchar int`.
    List(Vec<i32>),
}

/// PLY storage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlyFormat {
    /// Text.
    Ascii,
    /// Binary, little endian.
    LittleEndian,
    /// Binary, big endian.
    BigEndian,
}

/// An element of a PLY file: its name, its property lines (`"float x"`,
/// `"list uchar int vertex_indices"`) and one row of values per element.
pub struct PlyElement<'a> {
    pub name: &'a str,
    pub properties: &'a [&'a str],
    pub rows: Vec<Vec<PlyValue>>,
}

/// Writes a PLY file by hand (independently of the library's writer), in any format.
pub fn write_ply(path: &std::path::Path, format: PlyFormat, elements: &[PlyElement]) {
    let mut out = Vec::new();
    let encoding = match format {
        PlyFormat::Ascii => "ascii",
        PlyFormat::LittleEndian => "binary_little_endian",
        PlyFormat::BigEndian => "binary_big_endian",
    };
    out.extend(format!("ply\nformat {encoding} 1.0\ncomment written by a test\n").bytes());
    for e in elements {
        out.extend(format!("element {} {}\n", e.name, e.rows.len()).bytes());
        for p in e.properties {
            out.extend(format!("property {p}\n").bytes());
        }
    }
    out.extend(b"end_header\n");
    for e in elements {
        for row in &e.rows {
            if format == PlyFormat::Ascii {
                let words: Vec<String> = row
                    .iter()
                    .map(|v| match v {
                        PlyValue::UChar(x) => x.to_string(),
                        PlyValue::Float(x) => format!("{x:?}"),
                        PlyValue::Double(x) => format!("{x:?}"),
                        PlyValue::List(l) => std::iter::once(l.len().to_string())
                            .chain(l.iter().map(|i| i.to_string()))
                            .collect::<Vec<_>>()
                            .join(" "),
                    })
                    .collect();
                out.extend(words.join(" ").bytes());
                out.push(b'\n');
                continue;
            }
            let big = format == PlyFormat::BigEndian;
            for v in row {
                match v {
                    PlyValue::UChar(x) => out.push(*x),
                    PlyValue::Float(x) => out.extend(if big {
                        x.to_be_bytes()
                    } else {
                        x.to_le_bytes()
                    }),
                    PlyValue::Double(x) => out.extend(if big {
                        x.to_be_bytes()
                    } else {
                        x.to_le_bytes()
                    }),
                    PlyValue::List(l) => {
                        out.push(l.len() as u8);
                        for i in l {
                            out.extend(if big {
                                i.to_be_bytes()
                            } else {
                                i.to_le_bytes()
                            });
                        }
                    }
                }
            }
        }
    }
    std::fs::write(path, out).expect("PLY written");
}

/// The closed unit cube [0,1]^3 as a PLY: 8 vertices with `uchar red green blue` of sRGB
/// code `code`, 6 inward-facing quads with float `emission_r/g/b` = `emission`.
pub fn furnace_ply(path: &std::path::Path, format: PlyFormat, code: u8, emission: f32) {
    use PlyValue::*;
    let corners = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
        [0.0, 1.0, 1.0],
    ];
    let vertices = corners
        .iter()
        .map(|c: &[f32; 3]| {
            vec![
                Float(c[0]),
                Float(c[1]),
                Float(c[2]),
                UChar(code),
                UChar(code),
                UChar(code),
            ]
        })
        .collect();
    // Counter-clockwise seen from inside the cube.
    let quads = [
        [0, 1, 2, 3],
        [4, 7, 6, 5],
        [0, 4, 5, 1],
        [3, 2, 6, 7],
        [0, 3, 7, 4],
        [1, 5, 6, 2],
    ];
    let faces = quads
        .iter()
        .map(|q| {
            vec![
                List(q.to_vec()),
                Float(emission),
                Float(emission),
                Float(emission),
            ]
        })
        .collect();
    write_ply(
        path,
        format,
        &[
            PlyElement {
                name: "vertex",
                properties: &[
                    "float x",
                    "float y",
                    "float z",
                    "uchar red",
                    "uchar green",
                    "uchar blue",
                ],
                rows: vertices,
            },
            PlyElement {
                name: "face",
                properties: &[
                    "list uchar int vertex_indices",
                    "float emission_r",
                    "float emission_g",
                    "float emission_b",
                ],
                rows: faces,
            },
        ],
    );
}
