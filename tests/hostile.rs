//! Hostile and malformed input, through the real command line: truncated and garbage files
//! of every format, absurd counts, sizes, indices and values, cyclic and missing references.
//! Each case must fail with a non-zero exit, `error:` on stderr with the location and the
//! message of its own mistake, no panic, and neither the output nor a temporary file left.
//! The files are in `tests/data/hostile/` (small ones) or written here (large ones).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// (file in `tests/data/hostile/`, where the error must point, what it must say). The
/// location is the file at fault (an MTL file for an OBJ's material, a mesh for a scene
/// file's), with its line where the format has lines.
#[rustfmt::skip]
const CASES: &[(&str, &str, &str)] = &[
    // OBJ.
    ("empty.obj", "empty.obj", "no polygons with non-zero area"),
    ("nul.obj", "nul.obj", "no polygons with non-zero area"),
    ("garbage.obj", "garbage.obj:1", "not UTF-8 text (byte 2)"),
    ("truncated.obj", "truncated.obj:8", "vertex needs 3 coordinates"),
    ("face-two-vertices.obj", "face-two-vertices.obj:7", "at least 3 vertices"),
    ("index-zero.obj", "index-zero.obj:7", "face index 0 out of range"),
    ("index-out-of-range.obj", "index-out-of-range.obj:7", "face index 9 out of range"),
    ("index-negative-beyond.obj", "index-negative-beyond.obj:7", "face index -5 out of range"),
    ("index-overflow.obj", "index-overflow.obj:7", "malformed face index"),
    ("nan-coordinate.obj", "nan-coordinate.obj:4", "non-finite vertex coordinate"),
    ("inf-coordinate.obj", "inf-coordinate.obj:4", "non-finite vertex coordinate"),
    ("weight-zero.obj", "weight-zero.obj:3", "vertex weight must be finite and non-zero"),
    ("huge-coordinates.obj", "huge-coordinates.obj", "the scene is 1.414e30 m across"),
    ("tiny-coordinates.obj", "tiny-coordinates.obj", "the scene is 1.414e-20 m across"),
    ("self-intersecting.obj", "self-intersecting.obj:7", "self-intersecting polygon"),
    ("no-emitter.obj", "no-emitter.obj", "no material emits light"),
    // The library is missing (a warning): the material it named falls back to grey.
    ("missing-library.obj", "missing-library.obj", "no material emits light"),
    ("directory.obj", "directory.obj", "Is a directory"),
    // MTL, through the OBJ files that name them.
    ("reflectance-above-one.obj", "reflectance-above-one.mtl:3", "[1.5, 0.5, 0.5] outside [0, 1]"),
    ("reflectance-negative.obj", "reflectance-negative.mtl:3", "[-0.1, 0.5, 0.5] outside [0, 1]"),
    ("reflectance-nan.obj", "reflectance-nan.mtl:3", "[NaN, 0.5, 0.5] outside [0, 1]"),
    ("emission-negative.obj", "emission-negative.mtl:4", "must be finite and >= 0"),
    ("emission-inf.obj", "emission-inf.mtl:4", "must be finite and >= 0"),
    ("kd-two-values.obj", "kd-two-values.mtl:3", "Kd needs 1 or 3 numbers"),
    ("garbage-library.obj", "garbage-library.mtl:1", "not UTF-8 text"),
    // PLY.
    ("empty.ply", "empty.ply", "truncated PLY"),
    ("nul.ply", "nul.ply:1", "Expected magic number 'ply'"),
    ("garbage.ply", "garbage.ply", "malformed PLY"),
    ("bad-format.ply", "bad-format.ply:2", "'format binary_middle_endian 1.0"),
    ("truncated-binary.ply", "truncated-binary.ply", "truncated PLY"),
    ("truncated-ascii.ply", "truncated-ascii.ply:14", "Expected 4 list elements"),
    ("huge-count.ply", "huge-count.ply", "declares 1000000000000 vertex"),
    ("count-overflow.ply", "count-overflow.ply", "declares 18446744073709551615 vertex"),
    ("list-longer-than-file.ply", "list-longer-than-file.ply", "truncated PLY"),
    ("index-out-of-range.ply", "index-out-of-range.ply", "face 0: vertex index 7 out of range"),
    ("index-negative.ply", "index-negative.ply", "face 0: vertex index -2 out of range"),
    ("face-two-vertices.ply", "face-two-vertices.ply", "face 0: 2 vertex indices (need 3)"),
    ("nan-vertex.ply", "nan-vertex.ply", "vertex 1: coordinates [NaN, 0, 0] are not finite"),
    ("colour-above-one.ply", "colour-above-one.ply", "colour [1.5, 0.5, 0.5] outside [0, 1]"),
    ("emission-negative.ply", "emission-negative.ply", "emission [-1.0, 1.0, 1.0] must be"),
    ("no-faces.ply", "no-faces.ply", "no face element"),
    ("float-indices.ply", "float-indices.ply", "must be a list of integers"),
    ("huge-coordinates.ply", "huge-coordinates.ply", "the scene is 1.414e30 m across"),
    // glTF and binary glTF.
    ("empty.gltf", "empty.gltf:1:0", "invalid glTF JSON: EOF"),
    ("nul.gltf", "nul.gltf:1:1", "invalid glTF JSON"),
    ("garbage.gltf", "garbage.gltf:1:1", "invalid glTF JSON"),
    ("not-json.gltf", "not-json.gltf:1:42", "invalid glTF JSON"),
    ("deep-json.gltf", "deep-json.gltf:1:", "invalid glTF JSON"),
    ("nul.glb", "nul.glb", "does not begin with 'glTF'"),
    ("garbage.glb", "garbage.glb", "does not begin with 'glTF'"),
    ("truncated.glb", "truncated.glb", "truncated binary glTF: the header gives"),
    ("chunk-4gib.glb", "chunk-4gib.glb", "claims 4294967280 bytes, 8 remain"),
    ("version-1.glb", "version-1.glb", "binary glTF version 1"),
    ("no-scene.gltf", "no-scene.gltf", "the file has no scene"),
    ("cyclic-nodes.gltf", "cyclic-nodes.gltf", "node 0 is reached twice"),
    ("shared-node.gltf", "shared-node.gltf", "node 2 is reached twice"),
    ("missing-accessor.gltf", "missing-accessor.gltf", "names accessor 99"),
    ("accessor-outside-buffer.gltf", "accessor-outside-buffer.gltf", "run past the end of buffer view 0"),
    ("view-outside-buffer.gltf", "view-outside-buffer.gltf", "lies outside buffer 0"),
    ("stride-too-small.gltf", "stride-too-small.gltf", "byteStride 4 is smaller than an element"),
    ("sparse-index-out-of-range.gltf", "sparse-index-out-of-range.gltf", "sparse index 1065353216 out of range"),
    ("buffer-longer-than-data.gltf", "buffer-longer-than-data.gltf", "byteLength is 4294967296"),
    ("bad-base64.gltf", "bad-base64.gltf", "buffer 0: data URI"),
    ("missing-buffer.gltf", "missing-buffer.gltf", "nowhere.bin cannot be read: No such file"),
    ("index-out-of-range.gltf", "index-out-of-range.gltf", "index 7 out of range (3 vertices)"),
    ("float-indices.gltf", "float-indices.gltf", "expected an unsigned integer SCALAR"),
    ("overflowing-transform.gltf", "overflowing-transform.gltf", "non-finite position"),
    ("camera-absurd.gltf", "camera-absurd.gltf", "vertical field of view 57295.78 degrees"),
    ("image-without-mime-type.gltf", "image-without-mime-type.gltf", "image 0: an image in a buffer view needs a mimeType"),
    ("texture-absurd-size.gltf", "texture-absurd-size.gltf", "image 0: Memory limit exceeded"),
    ("emission-negative.gltf", "emission-negative.gltf", "material 'dark': emitted radiance"),
    ("base-colour-above-one.gltf", "base-colour-above-one.gltf", "[2.0, 0.5, 0.5] outside [0, 1]"),
    ("huge-coordinates.gltf", "huge-coordinates.gltf", "the scene is 1.414e30 m across"),
    // Scene files.
    ("empty.toml", "empty.toml", "no [[mesh]]"),
    ("nul.toml", "nul.toml:1:2", "key with no value"),
    ("garbage.toml", "garbage.toml:1", "not UTF-8 text"),
    ("includes-itself.toml", "includes-itself.toml", "includes itself"),
    ("cycle-a.toml", "cycle-a.toml", "includes itself"),
    ("missing-include.toml", "missing-include.toml:1:12", "nowhere.toml not found"),
    ("missing-mesh.toml", "missing-mesh.toml:2:8", "nowhere.obj not found"),
    ("mesh-is-directory.toml", "mesh-is-directory.toml:2:8", "cannot be read: Is a directory"),
    ("mesh-is-scene-file.toml", "mesh-is-scene-file.toml:2:8", "a mesh cannot be a scene file"),
    ("broken-mesh.toml", "broken-mesh.toml:2:8", "in mesh: "),
    ("broken-mesh.toml", "nan-coordinate.obj:4", "non-finite vertex coordinate"),
    ("unknown-key.toml", "unknown-key.toml:3:1", "unknown field `colour`"),
    ("wrong-type.toml", "wrong-type.toml:2:8", "invalid type: integer `42`"),
    ("scale-zero.toml", "scale-zero.toml:3:9", "scale must be a positive number"),
    ("scale-inf.toml", "scale-inf.toml:3:9", "scale must be a positive number"),
    ("scale-huge.toml", "scale-huge.toml", "the scene is 1.414e30 m across"),
    ("image-size-absurd.toml", "image-size-absurd.toml:4:8", "image size must be 1 to 65536"),
    ("image-size-zero.toml", "image-size-zero.toml:4:8", "image size must be 1 to 65536"),
    ("camera-nan.toml", "camera-nan.toml:3:1", "must be finite"),
    ("camera-vfov.toml", "camera-vfov.toml:3:1", "vertical field of view 180 degrees"),
    ("camera-eye-at-target.toml", "camera-eye-at-target.toml:3:1", "eye and target coincide"),
    ("exposure-negative.toml", "exposure-negative.toml:4:12", "exposure must be a positive"),
    ("reflectance-above-one.toml", "reflectance-above-one.toml:3:1", "reflectance must be in [0, 1]"),
    ("emitter-negative.toml", "emitter-negative.toml:3:1", "radiance must be finite and not negative"),
    ("settings-elements-zero.toml", "settings-elements-zero.toml:3:1", "elements must be at least 1"),
    ("settings-element-size-negative.toml", "settings-element-size-negative.toml:3:1", "element_size must be a positive number, not -0.5"),
    ("settings-tolerance-nan.toml", "settings-tolerance-nan.toml:3:1", "tolerance must be in (0, 1), not NaN"),
    ("settings-shadow-rays-huge.toml", "settings-shadow-rays-huge.toml:3:1", "shadow_rays must be at most 4096, not 100000000"),
    // Refused by the memory guard before the mesh is built (it once built 10^8 elements).
    ("settings-elements-huge.toml", "settings-elements-huge.toml", "the hierarchy and display mesh for"),
    ("settings-unknown.toml", "settings-unknown.toml:4:1", "unknown field `turbo`"),
];

/// Files that other cases name, not cases themselves.
const NAMED_BY_CASES: &[&str] = &[
    "lamp.mtl",
    "grey.mtl",
    "scene-mesh.obj",
    "cycle-b.toml",
    "reflectance-above-one.mtl",
    "reflectance-negative.mtl",
    "reflectance-nan.mtl",
    "emission-negative.mtl",
    "emission-inf.mtl",
    "kd-two-values.mtl",
    "garbage-library.mtl",
];

/// Cases also rendered: every command reads its scene the same way.
const RENDERED: &[&str] = &[
    "garbage.obj",
    "huge-count.ply",
    "chunk-4gib.glb",
    "cycle-a.toml",
    "image-size-absurd.toml",
];

fn hostile(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/hostile")
        .join(name)
}

/// Runs `radiosity ARGS` in an empty folder and checks that it failed as a case must:
/// non-zero exit, `error:`, `location` and `message` on stderr, no panic, and nothing left
/// in the folder (the output is written there). The error says what went otherwise.
fn check(args: &[&str], location: &str, message: &str) -> Result<(), String> {
    let dir = tempfile::tempdir().unwrap();
    let out: Output = Command::new(env!("CARGO_BIN_EXE_radiosity"))
        .args(args)
        .current_dir(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.success() {
        return Err(format!("{args:?} succeeded:\n{stderr}"));
    }
    if stderr.contains("panicked") {
        return Err(format!("{args:?} panicked:\n{stderr}"));
    }
    if !(stderr.contains("error:") && stderr.contains(location) && stderr.contains(message)) {
        return Err(format!(
            "{args:?}: stderr lacks 'error:', '{location}' or '{message}':\n{stderr}"
        ));
    }
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    if !left.is_empty() {
        return Err(format!("{args:?} left {left:?}"));
    }
    Ok(())
}

fn fails(args: &[&str], location: &str, message: &str) {
    if let Err(e) = check(args, location, message) {
        panic!("{e}");
    }
}

#[test]
fn every_hostile_file_fails_with_its_own_message() {
    let mut failures = Vec::new();
    for (file, location, message) in CASES {
        let path = hostile(file);
        let path = path.to_str().unwrap();
        failures.extend(check(&["solve", path, "-o", "out.ply"], location, message).err());
        if RENDERED.contains(file) {
            failures.extend(check(&["render", path, "-o", "out.png"], location, message).err());
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn every_file_in_the_folder_is_a_case_or_named_by_one() {
    for entry in std::fs::read_dir(hostile("")).unwrap().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        assert!(
            CASES.iter().any(|(f, _, _)| *f == name) || NAMED_BY_CASES.contains(&name.as_str()),
            "tests/data/hostile/{name} is neither a case nor named by one"
        );
    }
    assert!(CASES.len() >= 30);
}

/// Large hostile files, written here rather than committed.
#[test]
fn large_hostile_files_fail_quickly() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        path.to_str().unwrap().to_string()
    };
    std::fs::copy(hostile("lamp.mtl"), dir.path().join("lamp.mtl")).unwrap();

    // A single face of a million vertices: refused before any cleaning or triangulation.
    let mut obj =
        String::from("mtllib lamp.mtl\nusemtl lamp\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf");
    for k in 0..1_000_000 {
        obj.push_str([" 1", " 2", " 3", " 4"][k % 4]);
    }
    obj.push('\n');
    let path = write("million.obj", &obj);
    fails(
        &["solve", &path, "-o", "out.ply"],
        "million.obj:7",
        "1000000 vertices, more than the 4096 a face may have",
    );

    // A node chain 100,000 deep whose last node points back to the first: walked without
    // recursion, the cycle found at the end.
    let n = 100_000;
    let mut nodes: Vec<String> = (1..n).map(|k| format!("{{\"children\": [{k}]}}")).collect();
    nodes.push("{\"children\": [0]}".into());
    let gltf = format!(
        "{{\"asset\": {{\"version\": \"2.0\"}}, \"scenes\": [{{\"nodes\": [0]}}], \"nodes\": [{}]}}",
        nodes.join(",")
    );
    let path = write("deep.gltf", &gltf);
    fails(
        &["solve", &path, "-o", "out.ply"],
        "deep.gltf",
        "node 0 is reached twice",
    );

    // Includes nested deeper than a scene file may nest them.
    for k in 0..20 {
        write(
            &format!("level{k}.toml"),
            &format!("include = [\"level{}.toml\"]\n", k + 1),
        );
    }
    write("level20.toml", "");
    let path = dir.path().join("level0.toml");
    fails(
        &["solve", path.to_str().unwrap(), "-o", "out.ply"],
        "level16.toml",
        "includes nest deeper than 16 files",
    );
}
