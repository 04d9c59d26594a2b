//! Mesh files end to end: PLY scenes in ASCII and both binary byte orders (geometry,
//! colours decoded to linear reflectance, emission, materials grouped by colour), the
//! closed-cube furnace solved from a PLY, the project's own PLY export read back as the same
//! geometry, and bad PLY files failing with the file and the element named.

mod common;

use common::{furnace_ply, run, write_ply, PlyElement, PlyFormat, PlyValue};
use radiosity::io;
use radiosity::mesh::Resolution;
use radiosity::pipeline::{Quality, Settings};
use radiosity::scene::{Material, Scene, DEFAULT_REFLECTANCE};
use radiosity::solve;
use std::path::{Path, PathBuf};

/// The sRGB decoding of an 8-bit code, written out here independently of the library.
fn srgb_to_linear(code: u8) -> f64 {
    let c = code as f64 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn close(a: [f32; 3], b: [f64; 3], tol: f64) -> bool {
    (0..3).all(|c| (a[c] as f64 - b[c]).abs() <= tol)
}

fn temp(name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    (dir, path)
}

fn load(path: &Path) -> Scene {
    io::load_scene(path.to_str().unwrap()).expect("scene loads")
}

#[test]
fn ply_furnace_in_every_format_gives_e_over_one_minus_rho() {
    let code = 188;
    let rho = srgb_to_linear(code);
    let mut scenes = Vec::new();
    for format in [
        PlyFormat::Ascii,
        PlyFormat::LittleEndian,
        PlyFormat::BigEndian,
    ] {
        let (_dir, path) = temp("furnace.ply");
        furnace_ply(&path, format, code, 1.0);
        let scene = load(&path);
        assert_eq!(scene.polygons.len(), 6, "{format:?}");
        for p in &scene.polygons {
            assert_eq!(p.vertices.len(), 4);
            assert!(
                (p.area() - 1.0).abs() < 1e-6,
                "{format:?}: area {}",
                p.area()
            );
        }
        // One colour, one emission: one material, the colour decoded to linear.
        assert_eq!(scene.materials.len(), 1, "{format:?}");
        let m = &scene.materials[0];
        assert!(close(m.reflectance, [rho; 3], 1e-6), "{format:?}: {m:?}");
        assert_eq!(m.emission, [1.0; 3]);
        scenes.push(scene);
    }
    for other in &scenes[1..] {
        assert_eq!(other.polygons, scenes[0].polygons);
        assert_eq!(other.materials, scenes[0].materials);
    }

    // Solved as the OBJ furnace is in tests/analytic.rs: B = E / (1 - rho) everywhere.
    let mut settings = Settings {
        resolution: Resolution::ElementSize(0.125),
        ..Settings::default()
    };
    settings.solver.tolerance = Some(1e-9);
    settings.solver.method = solve::Method::GaussSeidel;
    let out = run(&scenes[1], &settings);
    let exact = std::f64::consts::PI / (1.0 - rho);
    assert_eq!(out.solution.radiosity.len(), 6 * 64);
    for b in &out.solution.radiosity {
        for c in b {
            assert!((c - exact).abs() / exact < 5e-3, "{c} vs {exact}");
        }
    }
}

/// Vertex rows `x y z red green blue emission_r emission_g emission_b`.
fn colored_vertex(p: [f32; 3], rgb: [u8; 3], le: [f32; 3]) -> Vec<PlyValue> {
    use PlyValue::*;
    vec![
        Float(p[0]),
        Float(p[1]),
        Float(p[2]),
        UChar(rgb[0]),
        UChar(rgb[1]),
        UChar(rgb[2]),
        Float(le[0]),
        Float(le[1]),
        Float(le[2]),
    ]
}

#[test]
fn vertex_colours_average_in_linear_space_and_equal_colours_share_a_material() {
    let (_dir, path) = temp("colours.ply");
    let (pink, dark) = ([255, 188, 255], [0, 188, 255]);
    let vertices = vec![
        colored_vertex([0.0, 0.0, 0.0], dark, [3.0, 0.0, 0.0]),
        colored_vertex([1.0, 0.0, 0.0], pink, [0.0; 3]),
        colored_vertex([0.0, 1.0, 0.0], pink, [0.0; 3]),
        colored_vertex([1.0, 1.0, 0.0], pink, [0.0; 3]),
        colored_vertex([0.0, 0.0, 1.0], pink, [0.0; 3]),
        colored_vertex([2.0, 0.0, 1.0], pink, [0.0; 3]),
        colored_vertex([0.0, 2.0, 1.0], pink, [0.0; 3]),
    ];
    let faces = [[0, 1, 2], [1, 3, 2], [4, 5, 6]]
        .iter()
        .map(|f| vec![PlyValue::List(f.to_vec())])
        .collect();
    write_ply(
        &path,
        PlyFormat::Ascii,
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
                    "float emission_r",
                    "float emission_g",
                    "float emission_b",
                ],
                rows: vertices,
            },
            PlyElement {
                name: "face",
                properties: &["list uchar int vertex_indices"],
                rows: faces,
            },
        ],
    );
    let s = load(&path);
    assert_eq!(s.polygons.len(), 3);
    let g = srgb_to_linear(188);
    // The mean of linear values: (0 + 1 + 1) / 3 in red, not the decoded mean code 170
    // (which would be 0.402).
    let first = s.material_of(&s.polygons[0]);
    assert!(
        close(first.reflectance, [2.0 / 3.0, g, 1.0], 1e-6),
        "{first:?}"
    );
    assert!(close(first.emission, [1.0, 0.0, 0.0], 1e-6), "{first:?}");
    // The other two faces have one colour and no emission: one material between them.
    assert_eq!(s.polygons[1].material, s.polygons[2].material);
    assert_eq!(s.materials.len(), 2);
    let second = s.material_of(&s.polygons[1]);
    assert!(close(second.reflectance, [1.0, g, 1.0], 1e-6), "{second:?}");
    assert_eq!(second.emission, [0.0; 3]);
    // Geometry as written, areas 1/2 and 2.
    assert_eq!(
        s.polygons[1].vertices,
        vec![glam::Vec3::X, glam::Vec3::new(1.0, 1.0, 0.0), glam::Vec3::Y]
    );
    assert!((s.polygons[0].area() - 0.5).abs() < 1e-6);
    assert!((s.polygons[2].area() - 2.0).abs() < 1e-6);
}

#[test]
fn face_colours_as_floats_are_linear_and_files_without_colours_get_the_default() {
    use PlyValue::*;
    let (_dir, path) = temp("floats.ply");
    let square = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let vertices: Vec<Vec<PlyValue>> = square
        .iter()
        .map(|p: &[f64; 3]| vec![Double(p[0]), Double(p[1]), Double(p[2])])
        .collect();
    let face = |rgb: [f32; 3], le: f32| {
        vec![
            List(vec![0, 1, 2, 3]),
            Float(rgb[0]),
            Float(rgb[1]),
            Float(rgb[2]),
            Float(le),
            Float(le),
            Float(le),
        ]
    };
    write_ply(
        &path,
        PlyFormat::BigEndian,
        &[
            PlyElement {
                name: "vertex",
                properties: &["double x", "double y", "double z"],
                rows: vertices.clone(),
            },
            PlyElement {
                name: "face",
                properties: &[
                    "list uchar int vertex_indices",
                    "float red",
                    "float green",
                    "float blue",
                    "float emission_r",
                    "float emission_g",
                    "float emission_b",
                ],
                rows: vec![face([0.2, 0.4, 0.6], 2.5)],
            },
        ],
    );
    let s = load(&path);
    assert_eq!(s.materials.len(), 1);
    assert_eq!(s.materials[0].reflectance, [0.2, 0.4, 0.6]);
    assert_eq!(s.materials[0].emission, [2.5; 3]);
    assert!(s.report.warnings.is_empty(), "{:?}", s.report.warnings);

    // No colours anywhere: the default reflectance of faces without a material, and a warning.
    write_ply(
        &path,
        PlyFormat::LittleEndian,
        &[
            PlyElement {
                name: "vertex",
                properties: &["double x", "double y", "double z"],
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
                rows: vec![vec![
                    List(vec![0, 1, 2, 3]),
                    Float(1.0),
                    Float(1.0),
                    Float(1.0),
                ]],
            },
        ],
    );
    let s = load(&path);
    assert_eq!(s.materials[0].reflectance, DEFAULT_REFLECTANCE);
    assert!(
        s.report
            .warnings
            .iter()
            .any(|w| w.contains("floats.ply") && w.contains("no red/green/blue")),
        "{:?}",
        s.report.warnings
    );
}

#[test]
fn the_projects_own_export_loads_with_the_same_geometry() {
    let mut settings = Settings::preset(Quality::Preview);
    settings.resolution = Resolution::ElementCount(200);
    let out = run(&radiosity::scene::cornell_box(), &settings);
    let (_dir, path) = temp("solved.ply");
    io::ply::write_lit_ply(&path, &out.lit, None).unwrap();

    // The export has no emitters: alone it is not a scene that can be lit.
    let e = io::load_scene(path.to_str().unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("solved.ply") && e.contains("no material emits"),
        "{e}"
    );

    // With a light added, every exported triangle is a polygon at the exported positions.
    let mut b = io::ply::read_ply_scene(&path).unwrap();
    let light = b.material(Material {
        name: "light".into(),
        reflectance: [0.0; 3],
        emission: [1.0; 3],
    });
    b.face(
        "light",
        vec![
            glam::Vec3::new(0.0, 10.0, 0.0),
            glam::Vec3::new(0.0, 10.0, 1.0),
            glam::Vec3::new(1.0, 10.0, 1.0),
        ],
        light,
    );
    let s = b.build().unwrap();
    let lit = &out.lit;
    assert_eq!(s.report.degenerate_dropped, 0);
    assert_eq!(s.polygons.len(), lit.triangles.len() + 1);
    for (p, t) in s.polygons.iter().zip(&lit.triangles) {
        let exported: Vec<glam::Vec3> = t.iter().map(|&i| lit.positions[i as usize]).collect();
        assert_eq!(p.vertices, exported);
    }
}

/// Writes `text` (a whole PLY file) and returns the load error's message.
fn load_error(name: &str, bytes: &[u8]) -> String {
    let (_dir, path) = temp(name);
    std::fs::write(&path, bytes).unwrap();
    let e = io::load_scene(path.to_str().unwrap())
        .expect_err("bad file rejected")
        .to_string();
    assert!(e.contains(name), "message lacks the file: {e}");
    e
}

const CUBE_HEADER: &str = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n\
    property float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\n\
    end_header\n";

#[test]
fn bad_ply_files_name_the_file_and_the_element() {
    let v = "0 0 0\n1 0 0\n1 1 0\n0 1 0\n";
    let cases = [
        (
            format!("{v}3 0 1 2\n3 0 2 9\n"),
            "face 1: vertex index 9 out of range",
        ),
        (
            format!("{v}3 0 1 2\n3 0 -1 2\n"),
            "face 1: vertex index -1 out of range",
        ),
        (
            format!("{v}3 0 1 2\n2 0 1\n"),
            "face 1: 2 vertex indices (need 3)",
        ),
        // The ASCII grammar has no words for NaN: a malformed line (binary NaN is below).
        (
            "0 0 0\n1 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n3 0 2 3\n".to_string(),
            "bad.ply:12: malformed PLY",
        ),
        // The last face, due at line 15, is missing.
        (format!("{v}3 0 1 2\n"), "bad.ply:15: truncated PLY"),
        (
            format!("{v}3 0 1 2\n3 0 x 2\n"),
            "bad.ply:15: malformed PLY",
        ),
    ];
    for (body, message) in cases {
        let e = load_error("bad.ply", format!("{CUBE_HEADER}{body}").as_bytes());
        assert!(e.contains(message), "expected '{message}' in: {e}");
    }

    // A header promising a trillion vertices to a file of a few bytes: refused before
    // anything is allocated for them.
    let absurd = "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\n\
        property float x\nproperty float y\nproperty float z\nelement face 0\n\
        property list uchar int vertex_indices\nend_header\n0000";
    let e = load_error("huge.ply", absurd.as_bytes());
    assert!(
        e.contains("1000000000000 vertex") && e.contains("only 4 bytes"),
        "{e}"
    );

    // Non-finite coordinates in a binary file: named by vertex.
    for (k, bad) in [(1, f32::NAN), (3, f32::INFINITY)] {
        use PlyValue::*;
        let (_dir, path) = temp("nan.ply");
        let mut rows: Vec<Vec<PlyValue>> = (0..4)
            .map(|i| vec![Float(i as f32), Float((i / 2) as f32), Float(0.0)])
            .collect();
        rows[k][2] = Float(bad);
        write_ply(
            &path,
            PlyFormat::LittleEndian,
            &[
                PlyElement {
                    name: "vertex",
                    properties: &["float x", "float y", "float z"],
                    rows,
                },
                PlyElement {
                    name: "face",
                    properties: &["list uchar int vertex_indices"],
                    rows: vec![vec![List(vec![0, 1, 2])]],
                },
            ],
        );
        let e = load_error("nan.ply", &std::fs::read(&path).unwrap());
        assert!(
            e.contains(&format!("vertex {k}: coordinates")) && e.contains("not finite"),
            "{e}"
        );
    }

    // A binary file cut short inside its last face.
    let (_dir, path) = temp("whole.ply");
    furnace_ply(&path, PlyFormat::LittleEndian, 188, 1.0);
    let mut bytes = std::fs::read(&path).unwrap();
    bytes.truncate(bytes.len() - 5);
    let e = load_error("cut.ply", &bytes);
    assert!(e.contains("truncated PLY") && e.contains("'face'"), "{e}");

    // Properties that cannot be read as a scene.
    let partial = CUBE_HEADER.replace(
        "property float z\n",
        "property float z\nproperty uchar red\n",
    );
    let e = load_error(
        "red.ply",
        format!("{partial}0 0 0 1\n1 0 0 1\n1 1 0 1\n0 1 0 1\n3 0 1 2\n3 0 2 3\n").as_bytes(),
    );
    assert!(e.contains("red green blue must all be present"), "{e}");
    let floats = CUBE_HEADER.replace(
        "property float z\n",
        "property float z\nproperty float red\nproperty float green\nproperty float blue\n",
    );
    let e = load_error(
        "bright.ply",
        format!("{floats}0 0 0 1.5 0 0\n1 0 0 0 0 0\n1 1 0 0 0 0\n0 1 0 0 0 0\n3 0 1 2\n3 0 2 3\n")
            .as_bytes(),
    );
    assert!(
        e.contains("vertex 0: colour") && e.contains("outside [0, 1]"),
        "{e}"
    );
    let e = load_error("scene.stl", b"solid x\n");
    assert!(e.contains("expected .obj, .ply"), "{e}");
}
