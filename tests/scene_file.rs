//! Scene files: meshes placed by scale, rotation and translation, material and emitter
//! changes, cameras, includes and settings, and strict errors that say where.

mod common;

use common::data;
use radiosity::io::{self, scene_file::load_scene_file, LoadError};
use radiosity::pipeline::{Overrides, Quality};
use radiosity::scene::cornell_box;
use radiosity::solve::Method;
use std::path::{Path, PathBuf};

/// Writes `text` to `dir/name` and returns the path.
fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// The Cornell box OBJ with every coordinate in millimetres, and its MTL.
fn millimetre_cornell(dir: &Path) -> PathBuf {
    let obj = std::fs::read_to_string(data("cornell_box/cornell_box.obj")).unwrap();
    let scaled: String = obj
        .lines()
        .map(|l| match l.strip_prefix("v ") {
            Some(rest) => {
                let v: Vec<String> = rest
                    .split_whitespace()
                    .map(|x| format!("{}", x.parse::<f64>().unwrap() * 1000.0))
                    .collect();
                format!("v {}\n", v.join(" "))
            }
            None => format!("{l}\n"),
        })
        .collect();
    std::fs::copy(
        data("cornell_box/cornell_box.mtl"),
        dir.join("cornell_box.mtl"),
    )
    .unwrap();
    write(dir, "cornell_mm.obj", &scaled)
}

/// The error's text, which must name the file and the line and column.
fn error_at(path: &Path, line: usize, column: usize) -> impl Fn(LoadError) -> String + '_ {
    move |e| {
        let text = e.to_string();
        let at = format!("{}:{line}:{column}:", path.display());
        assert!(text.starts_with(&at), "'{text}' is not at {at}");
        text
    }
}

#[test]
fn a_millimetre_mesh_scaled_to_metres_is_the_builtin_box() {
    let dir = tempfile::tempdir().unwrap();
    millimetre_cornell(dir.path());
    let file = write(
        dir.path(),
        "box.toml",
        "[[mesh]]\npath = \"cornell_mm.obj\"\nscale = 0.001\n",
    );
    let loaded = load_scene_file(&file).unwrap();
    let builtin = cornell_box();
    let (a, b) = (loaded.scene.total_area(), builtin.total_area());
    assert!((a / b - 1.0).abs() < 1e-5, "{a} m^2 against {b} m^2");
    let ((lo, hi), (blo, bhi)) = (loaded.scene.bounds(), builtin.bounds());
    assert!(lo.distance(blo) < 1e-5 && hi.distance(bhi) < 1e-5);
    assert_eq!(loaded.scene.polygons.len(), builtin.polygons.len());
    assert_eq!(loaded.scene.name, "box");
}

#[test]
fn meshes_are_rotated_then_moved_and_may_be_two_sided() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "lamp.mtl",
        "newmtl lamp\nKd 0.5 0.5 0.5\nKe 2 2 2\n",
    );
    // A unit square in the xy plane, facing +z.
    write(
        dir.path(),
        "square.obj",
        "mtllib lamp.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl lamp\nf 1 2 3 4\n",
    );
    let file = write(
        dir.path(),
        "s.toml",
        "[[mesh]]\npath = \"square.obj\"\nscale = 2.0\nrotate = [0.0, 90.0, 0.0]\ntranslate = [10.0, 0.0, 0.0]\ntwo_sided = true\n",
    );
    let scene = load_scene_file(&file).unwrap().scene;
    // Scaled by 2, a quarter turn about +y takes +x to -z and +z to +x, then 10 m along x.
    assert_eq!(scene.polygons.len(), 2);
    let normals: Vec<_> = scene.polygons.iter().map(|p| p.normal()).collect();
    assert!(
        normals.iter().any(|n| (n.x - 1.0).abs() < 1e-5),
        "{normals:?}"
    );
    assert!(
        normals.iter().any(|n| (n.x + 1.0).abs() < 1e-5),
        "{normals:?}"
    );
    for p in &scene.polygons {
        assert!((p.area() - 4.0).abs() < 1e-5);
        for v in &p.vertices {
            assert!(
                (v.x - 10.0).abs() < 1e-5 && (-2.0..=1e-5).contains(&v.z),
                "{v}"
            );
        }
    }
}

#[test]
fn materials_emitters_cameras_and_settings_apply() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(
        data("cornell_box/cornell_box.obj"),
        dir.path().join("cornell_box.obj"),
    )
    .unwrap();
    std::fs::copy(
        data("cornell_box/cornell_box.mtl"),
        dir.path().join("cornell_box.mtl"),
    )
    .unwrap();
    write(
        dir.path(),
        "cameras.toml",
        "[cameras.top]\neye = [0.278, 2.0, 0.279]\ntarget = [0.278, 0.0, 0.28]\nup = [0.0, 0.0, 1.0]\nvfov = 30.0\n\n[settings]\nquality = \"preview\"\nsolver = \"jacobi\"\n",
    );
    let file = write(
        dir.path(),
        "scene.toml",
        r#"include = ["cameras.toml"]

[[mesh]]
path = "cornell_box.obj"

[materials.green]
reflectance = [0.1, 0.6, 0.1]

[[emitter]]
surface = "tall_block_top"
radiance = [1.0, 2.0, 3.0]

[cameras.front]
eye = [0.278, 0.273, -0.8]
target = [0.278, 0.273, 0.0]

[output]
camera = "top"
size = [64, 48]
image = "out/box.png"
exposure = 2.0

[settings]
solver = "gauss-seidel"
memory_limit = "1GiB"
"#,
    );
    let f = load_scene_file(&file).unwrap();
    let scene = &f.scene;
    let green = scene.materials.iter().find(|m| m.name == "green").unwrap();
    assert_eq!(green.reflectance, [0.1, 0.6, 0.1]);
    // The block top emits on its own; the other white surfaces stay dark.
    let emitting: Vec<&str> = scene
        .polygons
        .iter()
        .filter(|p| scene.material_of(p).is_emitter())
        .map(|p| scene.surfaces[p.surface as usize].name.as_str())
        .collect();
    assert!(emitting.contains(&"tall_block_top"), "{emitting:?}");
    assert!(!emitting.contains(&"short_block_top"), "{emitting:?}");
    let top = scene
        .polygons
        .iter()
        .find(|p| scene.surfaces[p.surface as usize].name == "tall_block_top")
        .unwrap();
    assert_eq!(scene.material_of(top).emission, [1.0, 2.0, 3.0]);
    // The output camera, at the output size; both cameras listed, the included one first.
    let camera = scene.camera.as_ref().unwrap();
    assert_eq!(
        (camera.width, camera.height, camera.vfov_deg),
        (64, 48, 30.0)
    );
    let names: Vec<&str> = f.cameras.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["top", "front"]);
    assert_eq!(f.output.image, Some(dir.path().join("out/box.png")));
    assert_eq!(f.output.exposure, Some(2.0));
    // Later settings win: the file's own over its include's, the command line's over both.
    assert_eq!(f.settings.quality, Some(Quality::Preview));
    assert_eq!(f.settings.solver, Some(Method::GaussSeidel));
    assert_eq!(f.settings.memory_limit, Some(1 << 30));
    let flags = Overrides {
        solver: Some(Method::Direct),
        ..Default::default()
    };
    let settings = f.settings.then(&flags).settings();
    assert_eq!(settings.solver.method, Method::Direct);
    assert_eq!(settings.memory_limit, Some(1 << 30));
    assert_eq!(
        settings.resolution,
        radiosity::pipeline::Settings::preset(Quality::Preview).resolution
    );
}

#[test]
fn mistakes_are_errors_at_their_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    millimetre_cornell(dir.path());
    let mesh = "[[mesh]]\npath = \"cornell_mm.obj\"\nscale = 0.001\n";
    let cases: &[(&str, usize, usize, &str)] = &[
        (
            "[[mesh]]\npath = \"cornell_mm.obj\"\nscael = 0.001\n",
            3,
            1,
            "unknown field",
        ),
        (
            "[[mesh]]\npath = \"cornell_mm.obj\"\nscale = \"big\"\n",
            3,
            9,
            "invalid type",
        ),
        (
            "[[mesh]]\npath = \"cornell_mm.obj\"\nscale = -1.0\n",
            3,
            9,
            "positive",
        ),
        ("[[mesh]]\npath = \"nowhere.obj\"\n", 2, 8, "not found"),
        ("[[mesh]]\npath = \"box.toml\"\n", 2, 8, "include"),
        (
            "[settings]\nquality = \"ultra\"\n",
            2,
            11,
            "unknown variant",
        ),
        (
            "[settings]\nmemory_limit = \"lots\"\n",
            2,
            16,
            "unknown unit",
        ),
        ("include = [\"missing.toml\"]\n", 1, 12, "not found"),
        (
            "[output]\ncamera = \"side\"\n",
            2,
            10,
            "no camera named 'side'",
        ),
        ("[output]\nsize = [0, 10]\n", 2, 8, "image size"),
        (
            "[cameras.a]\neye = [0.0, 0.0, 0.0]\ntarget = [0.0, 0.0, 0.0]\n",
            1,
            1,
            "camera 'a'",
        ),
        (
            "[[emitter]]\nradiance = [1.0, 1.0, 1.0]\n",
            1,
            1,
            "exactly one",
        ),
        (
            "[[emitter]]\nmaterial = \"white\"\nradiance = [-1.0, 1.0, 1.0]\n",
            1,
            1,
            "negative",
        ),
        (
            "[materials.white]\nreflectance = [1.5, 0.5, 0.5]\n",
            1,
            1,
            "[0, 1]",
        ),
        ("mesh = 3\n", 1, 8, "invalid type"),
        ("[[mesh]\n", 1, 8, "unclosed"),
    ];
    for (k, (body, line, column, what)) in cases.iter().enumerate() {
        // Tables after a valid mesh (their lines shift by three); whole files as they are.
        let whole = ["[[mesh]", "mesh", "include"]
            .iter()
            .any(|p| body.starts_with(p));
        let text = if whole {
            body.to_string()
        } else {
            format!("{mesh}{body}")
        };
        let shift = if text.len() > body.len() { 3 } else { 0 };
        let file = write(dir.path(), &format!("bad{k}.toml"), &text);
        let message = load_scene_file(&file)
            .map_err(error_at(&file, line + shift, *column))
            .expect_err(body);
        assert!(
            message.contains(what),
            "case {k}: '{message}' lacks '{what}'"
        );
    }
    // Names that match nothing once the meshes are in.
    for (k, body) in [
        "[materials.chrome]\nreflectance = [0.5, 0.5, 0.5]\n",
        "[[emitter]]\nsurface = \"sun\"\nradiance = [1.0, 1.0, 1.0]\n",
    ]
    .iter()
    .enumerate()
    {
        let file = write(
            dir.path(),
            &format!("names{k}.toml"),
            &format!("{mesh}{body}"),
        );
        let message = load_scene_file(&file)
            .map_err(error_at(&file, 4, 1))
            .expect_err(body);
        assert!(message.contains("no "), "{message}");
    }
}

#[test]
fn cyclic_includes_and_empty_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let a = write(dir.path(), "a.toml", "include = [\"b.toml\"]\n");
    write(dir.path(), "b.toml", "include = [\"a.toml\"]\n");
    let message = load_scene_file(&a).unwrap_err().to_string();
    assert!(message.contains("includes itself"), "{message}");
    let empty = write(dir.path(), "empty.toml", "");
    let message = load_scene_file(&empty).unwrap_err().to_string();
    assert!(message.contains("no [[mesh]]"), "{message}");
    // Through the general loader too, by extension.
    assert!(io::load(a.to_str().unwrap()).is_err());
}
