//! Inputs on which a fuzz target (`fuzz/`) once panicked, hung or allocated without bound,
//! replayed through the very path the target takes (`fuzz/harness.rs`: the in-memory
//! reader, `SceneBuilder::build`, meshing). Each must now give the result the table states:
//! an error saying what is wrong, or a mesh. Every file under `tests/data/fuzz/` must be in
//! the table, so no committed input goes unreplayed.

#[path = "../fuzz/harness.rs"]
mod harness;

use std::path::{Path, PathBuf};

/// What an input must give.
enum Expect {
    /// An error whose message contains the text.
    Error(&'static str),
}

/// (target, file in `tests/data/fuzz/TARGET/`, what it must give).
const CASES: &[(&str, &str, Expect)] = &[
    // `Kd` with no numbers: tobj's MTL reader panicked on fewer than three values.
    (
        "mtl",
        "kd-without-values.mtl",
        Expect::Error("fuzz.mtl:7: Kd needs 1 or 3 numbers"),
    ),
    // An image with neither `uri` nor `bufferView`: the gltf crate's `Image::source`
    // unwrapped the missing URI.
    (
        "gltf",
        "image-without-source.gltf",
        Expect::Error("fuzz.gltf: image 0 must have exactly one of uri and bufferView"),
    ),
];

fn data(target: &str, file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz")
        .join(target)
        .join(file)
}

fn run(target: &str, bytes: &[u8]) -> Result<usize, String> {
    match target {
        "obj" => harness::obj(bytes),
        "mtl" => harness::mtl(bytes),
        "ply" => harness::ply(bytes),
        "gltf" => harness::gltf(bytes),
        "scene" => harness::scene(bytes),
        _ => panic!("unknown fuzz target {target}"),
    }
}

#[test]
fn crashing_inputs_now_give_their_expected_result() {
    for (target, file, expect) in CASES {
        let bytes = std::fs::read(data(target, file)).unwrap();
        let result = run(target, &bytes);
        match (expect, &result) {
            (Expect::Error(fragment), Err(message)) => assert!(
                message.contains(fragment),
                "{target}/{file}: '{message}' lacks '{fragment}'"
            ),
            _ => panic!("{target}/{file}: unexpected {result:?}"),
        }
    }
}

#[test]
fn every_committed_input_is_replayed() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz");
    for target in std::fs::read_dir(&root).unwrap().flatten() {
        let target_name = target.file_name().to_string_lossy().into_owned();
        for file in std::fs::read_dir(target.path()).unwrap().flatten() {
            let name = file.file_name().to_string_lossy().into_owned();
            assert!(
                CASES
                    .iter()
                    .any(|(t, f, _)| *t == target_name && *f == name),
                "tests/data/fuzz/{target_name}/{name} is not in CASES"
            );
        }
    }
}

/// The fixed files the scene target names are themselves valid, so the target explores
/// scene files rather than failing on its own meshes.
#[test]
fn the_scene_targets_own_files_load() {
    for mesh in [
        "[[mesh]]\npath = \"box.obj\"\n",
        "[[mesh]]\npath = \"tri.gltf\"\n",
        // The PLY has no emission of its own.
        "[[mesh]]\npath = \"tri.ply\"\n[[emitter]]\nsurface = \"tri\"\nradiance = [1.0, 1.0, 1.0]\n",
    ] {
        assert!(harness::scene(mesh.as_bytes()).is_ok(), "{mesh}");
    }
    let nested = "include = [\"nested/inner.toml\"]\n[output]\ncamera = \"top\"\n";
    let r = harness::scene(nested.as_bytes());
    assert!(r.is_ok(), "{r:?}");
    let cycle = "include = [\"loop.toml\"]\n";
    let e = harness::scene(cycle.as_bytes()).unwrap_err();
    assert!(e.contains("includes itself"), "{e}");
    assert!(harness::obj(harness::BOX_OBJ.as_bytes()).is_ok());
}
