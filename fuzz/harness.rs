//! What each fuzz target does with its input, shared with `tests/fuzz_regressions.rs` so that
//! a crashing input, once fixed, is replayed by `cargo test` on exactly the same path: the
//! bytes through a reader's in-memory entry point, `SceneBuilder::build` and meshing at
//! [`ELEMENTS`] elements. Nothing touches the file system.
//!
//! Each function returns the element count of the mesh, or the error as the command line
//! would print it. It panics only where the library breaks a promise: a panic inside the
//! library, or a mesh that is empty or has elements without a finite positive area.

#![allow(dead_code)]

use radiosity::io::{self, LoadError};
use radiosity::mesh::{self, Resolution};
use radiosity::scene::Scene;
use std::path::Path;

/// Elements asked of the mesher: enough to split every polygon, few enough to stay fast.
pub const ELEMENTS: usize = 64;

/// Meshes a scene and checks what every mesh of a valid scene must hold.
fn mesh(scene: &Scene) -> Result<usize, String> {
    let (mesh, _) =
        mesh::mesh(scene, Resolution::ElementCount(ELEMENTS)).map_err(|e| e.to_string())?;
    assert!(!mesh.elements.is_empty(), "a valid scene meshed to nothing");
    for e in &mesh.elements {
        assert!(
            e.area.is_finite() && e.area > 0.0 && e.normal.is_finite(),
            "element {e:?}"
        );
    }
    Ok(mesh.elements.len())
}

fn meshed(scene: Result<Scene, LoadError>) -> Result<usize, String> {
    mesh(&scene.map_err(|e| e.to_string())?)
}

/// An OBJ file (`fuzz.obj`) whose `mtllib` names all find one fixed library.
pub fn obj(bytes: &[u8]) -> Result<usize, String> {
    meshed(io::obj::parse_bytes(Path::new("fuzz.obj"), bytes, |_| {
        Some(BOX_MTL.as_bytes().to_vec())
    }))
}

/// An MTL library (`fuzz.mtl`) of a fixed OBJ file that uses, on a face each, the first 16
/// materials the library names.
pub fn mtl(bytes: &[u8]) -> Result<usize, String> {
    let mut obj = String::from("mtllib fuzz.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n");
    let text = String::from_utf8_lossy(bytes);
    let names = text
        .lines()
        .filter_map(|l| l.trim().strip_prefix("newmtl"))
        .map(str::trim)
        .filter(|n| !n.is_empty())
        .take(16);
    for name in names {
        obj.push_str(&format!("usemtl {name}\nf 1 2 3 4\n"));
    }
    meshed(io::obj::parse_bytes(
        Path::new("fixed.obj"),
        obj.as_bytes(),
        |p| (p == Path::new("fuzz.mtl")).then(|| bytes.to_vec()),
    ))
}

/// A PLY file (`fuzz.ply`).
pub fn ply(bytes: &[u8]) -> Result<usize, String> {
    meshed(io::ply::parse_bytes(Path::new("fuzz.ply"), bytes))
}

/// A glTF file: binary (`fuzz.glb`) when it starts with the GLB magic, else JSON
/// (`fuzz.gltf`).
pub fn gltf(bytes: &[u8]) -> Result<usize, String> {
    let name = if bytes.starts_with(b"glTF") {
        "fuzz.glb"
    } else {
        "fuzz.gltf"
    };
    meshed(io::gltf::parse_bytes(Path::new(name), bytes))
}

/// A scene file (`main.toml`) with the fixed files of [`SCENE_FILES`] beside it (which can
/// include it back).
pub fn scene(bytes: &[u8]) -> Result<usize, String> {
    let main = Path::new("main.toml");
    let loaded = io::load_bytes(main, bytes, |p| {
        if p == main {
            return Some(bytes.to_vec());
        }
        SCENE_FILES
            .iter()
            .find(|(name, _)| Path::new(name) == p)
            .map(|(_, text)| text.as_bytes().to_vec())
    });
    meshed(loaded.map(|l| l.scene))
}

/// A floor facing up under a lamp facing down, in groups `floor` and `light`.
pub const BOX_OBJ: &str = "mtllib box.mtl
v 0 0 0
v 1 0 0
v 1 0 1
v 0 0 1
v 0.25 1 0.25
v 0.75 1 0.25
v 0.75 1 0.75
v 0.25 1 0.75
g floor
usemtl white
f 1 4 3 2
g light
usemtl lamp
f 5 6 7 8
";

/// Materials `white` and `lamp` (emitting).
pub const BOX_MTL: &str = "newmtl white
Kd 0.7 0.7 0.7
newmtl lamp
Kd 0 0 0
Ke 5 5 5
";

/// The files a fuzzed scene file can name: meshes in each format, a file of cameras, an
/// include in a folder, and an include back to the fuzzed file (a cycle).
pub const SCENE_FILES: &[(&str, &str)] = &[
    ("box.obj", BOX_OBJ),
    ("box.mtl", BOX_MTL),
    (
        "tri.ply",
        "ply
format ascii 1.0
element vertex 3
property float x
property float y
property float z
property uchar red
property uchar green
property uchar blue
element face 1
property list uchar int vertex_indices
end_header
0 0 0 200 100 50
1 0 0 200 100 50
0 1 0 200 100 50
3 0 1 2
",
    ),
    (
        "tri.gltf",
        r#"{"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
"nodes": [{"name": "tri", "mesh": 0}],
"meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0}]}],
"materials": [{"name": "glow", "emissiveFactor": [1.0, 1.0, 1.0]}],
"accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
               "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]}],
"bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36}],
"buffers": [{"byteLength": 36,
             "uri": "data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA"}]}
"#,
    ),
    (
        "cameras.toml",
        "[cameras.top]\neye = [0.5, 3.0, 0.5]\ntarget = [0.5, 0.0, 0.5]\nup = [0.0, 0.0, 1.0]\n",
    ),
    (
        "nested/inner.toml",
        "include = [\"../cameras.toml\"]\n[[mesh]]\npath = \"../box.obj\"\n",
    ),
    ("loop.toml", "include = [\"main.toml\"]\n"),
];
