//! The command line: outputs are valid files, and bad input gives a clear error, a non-zero
//! exit, no panic and no output file.

mod common;

use std::path::PathBuf;
use std::process::{Command, Output};

struct Run {
    dir: tempfile::TempDir,
}

impl Run {
    fn new() -> Self {
        Run {
            dir: tempfile::tempdir().unwrap(),
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn radiosity(&self, args: &[&str]) -> Output {
        self.radiosity_with(&[], args)
    }

    /// Runs with the environment variables `env` set.
    fn radiosity_with(&self, env: &[(&str, &str)], args: &[&str]) -> Output {
        Command::new(env!("CARGO_BIN_EXE_radiosity"))
            .args(args)
            .envs(env.iter().copied())
            .current_dir(self.dir.path())
            .output()
            .unwrap()
    }

    /// Runs and expects failure with `message` in stderr and no file at `output`.
    fn fails(&self, args: &[&str], message: &str, output: &str) {
        let out = self.radiosity(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(
            stderr.contains("error:") && stderr.contains(message),
            "{args:?}: stderr was\n{stderr}"
        );
        assert!(!stderr.contains("panicked"), "{args:?} panicked:\n{stderr}");
        assert!(!self.path(output).exists(), "{args:?} left {output}");
        // No temporary files either.
        let left: Vec<_> = std::fs::read_dir(self.dir.path())
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert!(
            left.iter().all(|n| !n.to_string_lossy().contains(".tmp")),
            "{left:?}"
        );
    }
}

const QUICK: [&str; 4] = ["--quality", "preview", "--elements", "150"];

fn args<'a>(head: &[&'a str], tail: &[&'a str]) -> Vec<&'a str> {
    head.iter()
        .chain(QUICK.iter())
        .chain(tail)
        .copied()
        .collect()
}

fn cube(reflectance: &str) -> String {
    let mtl = format!("newmtl wall\nKd {reflectance} {reflectance} {reflectance}\nKe 1 1 1\n");
    let obj = "mtllib cube.mtl\nusemtl wall\n\
        v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
        f 1 2 3 4\nf 5 8 7 6\nf 1 5 6 2\nf 4 3 7 8\nf 1 4 8 5\nf 2 6 7 3\n";
    format!("{obj}\n#MTL\n{mtl}")
}

fn write_cube(run: &Run, reflectance: &str) -> PathBuf {
    let text = cube(reflectance);
    let (obj, mtl) = text.split_once("\n#MTL\n").unwrap();
    run.write("cube.mtl", mtl);
    run.write("cube.obj", obj)
}

#[test]
fn render_writes_png_exr_and_pfm() {
    let run = Run::new();
    for name in ["out.png", "out.exr", "out.pfm"] {
        let out = run.radiosity(&args(&["render", "-o", name, "--size", "64x48"], &["-q"]));
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let png = image::open(run.path("out.png")).unwrap();
    assert_eq!((png.width(), png.height()), (64, 48));
    let pfm = radiosity::io::image::read_pfm(run.path("out.pfm")).unwrap();
    let exr = radiosity::io::image::read_exr(run.path("out.exr")).unwrap();
    assert_eq!((pfm.width, pfm.height), (64, 48));
    assert_eq!(pfm.pixels, exr.pixels);
    // The light is in view: some pixel has the light's radiance, 17 W/(m^2 sr) in red.
    let brightest = pfm.pixels.iter().map(|p| p[0]).fold(0.0f32, f32::max);
    assert!((brightest - 17.0).abs() < 0.5, "brightest red {brightest}");
}

#[test]
fn default_render_needs_no_arguments() {
    let run = Run::new();
    let out = run.radiosity(&["render", "--quality", "preview"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(run.path("cornell-box.png").exists());
    // The summary names the stages and the backend.
    for word in [
        "elements",
        "rays",
        "iterations",
        "residual",
        "peak",
        "visibility",
    ] {
        assert!(stderr.contains(word), "summary lacks '{word}':\n{stderr}");
    }
}

#[test]
fn the_report_says_which_ray_caster_ran_and_why() {
    let run = Run::new();
    let off = [("RADIOSITY_EMBREE", "off")];
    let out = run.radiosity_with(&off, &args(&["solve", "-o", "box.ply"], &["--json"]));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let name = "bvh (pure Rust): RADIOSITY_EMBREE=off";
    assert_eq!(report["report"]["visibility_backend"], name);
    let out = run.radiosity_with(&off, &args(&["solve", "-o", "box.ply"], &[]));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(name),
        "the summary lacks {name:?}:\n{stderr}"
    );
    // Embree asked for where it cannot load: an error naming what was tried.
    let bogus = [("RADIOSITY_EMBREE", "/no/such/libembree4.so.4")];
    let out = run.radiosity_with(
        &bogus,
        &args(&["solve", "-o", "bogus.ply"], &["--backend", "embree"]),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    for words in ["/no/such/libembree4.so.4", "apt-get install"] {
        assert!(stderr.contains(words), "{stderr}");
    }
    assert!(!run.path("bogus.ply").exists());
}

#[test]
fn solve_writes_a_ply_with_radiosity_and_json_report() {
    let run = Run::new();
    let out = run.radiosity(&args(&["solve", "-o", "box.ply"], &["--json"]));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(report["report"]["mesh"]["elements"].as_u64().unwrap() > 100);
    let lit = radiosity::io::ply::read_ply(&run.path("box.ply")).unwrap();
    assert!(!lit.triangles.is_empty());
    assert!(lit
        .radiosity
        .iter()
        .all(|b| b.iter().all(|&x| x >= 0.0 && x.is_finite())));
    // Evaluate scores it against the reference probes.
    let probes = common::data("cornell_box/probes.json");
    let out = run.radiosity(&["evaluate", probes.to_str().unwrap(), "box.ply"]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("OVERALL"));
}

#[test]
fn solve_reads_gltf_and_writes_glb() {
    let run = Run::new();
    let scene = common::write_gltf(&radiosity::scene::cornell_box(), run.dir.path(), "box");
    let out = run.radiosity(&args(
        &["solve", scene.to_str().unwrap(), "-o", "box.glb"],
        &["-q"],
    ));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let glb = std::fs::read(run.path("box.glb")).unwrap();
    let document = gltf::Gltf::from_slice(&glb).unwrap();
    let primitive = document
        .meshes()
        .next()
        .unwrap()
        .primitives()
        .next()
        .unwrap();
    let radiosity = primitive
        .get(&gltf::Semantic::Extras("RADIOSITY".into()))
        .unwrap();
    let positions = primitive.get(&gltf::Semantic::Positions).unwrap();
    assert_eq!(radiosity.count(), positions.count());
    assert!(positions.count() > 150, "{}", positions.count());

    // Bad glTF input fails naming the file, and leaves no output.
    run.write(
        "bad.gltf",
        "{\"asset\": {\"version\": \"2.0\"}, \"scenes\": [",
    );
    run.fails(
        &["solve", "bad.gltf", "-o", "bad.glb"],
        "bad.gltf:1:",
        "bad.glb",
    );
    std::fs::write(run.path("cut.glb"), &glb[..glb.len() / 2]).unwrap();
    run.fails(
        &["solve", "cut.glb", "-o", "cut.ply"],
        "cut.glb: truncated binary glTF",
        "cut.ply",
    );
    run.fails(
        &args(&["solve", scene.to_str().unwrap(), "-o", "out.gltf"], &[]),
        "unsupported output type (use .ply, .glb)",
        "out.gltf",
    );
}

#[test]
fn help_documents_options_and_defaults() {
    let run = Run::new();
    let out = run.radiosity(&["render", "--help"]);
    let help = String::from_utf8_lossy(&out.stdout);
    for option in [
        "--quality",
        "--elements",
        "--element-size",
        "--solver",
        "--tolerance",
        "--size",
        "--backend",
        "--memory-limit",
        "--exposure",
        "default: 512x512",
    ] {
        assert!(help.contains(option), "help lacks {option}:\n{help}");
    }
}

#[test]
fn bad_inputs_fail_cleanly() {
    let run = Run::new();
    run.fails(
        &["render", "missing.obj", "-o", "a.png"],
        "missing.obj",
        "a.png",
    );
    run.fails(
        &["render", "no-such-scene", "-o", "a.png"],
        "unknown built-in scene",
        "a.png",
    );
    let bad_line = run.write("bad.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 7\n");
    run.fails(
        &["solve", bad_line.to_str().unwrap(), "-o", "a.ply"],
        "bad.obj:4",
        "a.ply",
    );
    let ngon = run.write(
        "tie.obj",
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n# crossed\nf 1 3 2 4\n",
    );
    run.fails(
        &["solve", ngon.to_str().unwrap(), "-o", "a.ply"],
        "tie.obj:6",
        "a.ply",
    );
    run.write("bad.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n");
    run.fails(
        &["solve", "bad.ply", "-o", "a.ply"],
        "face 0: vertex index 3 out of range",
        "a.ply",
    );
    let garbage = run.write("garbage.obj", "v 1 2\n\u{0}\u{1}binary");
    run.fails(
        &["solve", garbage.to_str().unwrap(), "-o", "a.ply"],
        "garbage.obj:1",
        "a.ply",
    );
    let empty = run.write("empty.obj", "# nothing here\n");
    run.fails(
        &["solve", empty.to_str().unwrap(), "-o", "a.ply"],
        "no polygons",
        "a.ply",
    );
    let dark = run.write("dark.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n");
    run.fails(
        &["solve", dark.to_str().unwrap(), "-o", "a.ply"],
        "no material emits",
        "a.ply",
    );
    run.write("hot.mtl", "newmtl m\nKe 1 1 1\nKd 0.5 1.5 0.5\n");
    let hot = run.write(
        "hot.obj",
        "mtllib hot.mtl\nusemtl m\nv 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n",
    );
    run.fails(
        &["solve", hot.to_str().unwrap(), "-o", "a.ply"],
        "hot.mtl:3",
        "a.ply",
    );
    run.write("nan.mtl", "newmtl m\nKe 1 1 1\nKd 0.5 nan 0.5\n");
    let nan = run.write(
        "nan.obj",
        "mtllib nan.mtl\nusemtl m\nv 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n",
    );
    run.fails(
        &["solve", nan.to_str().unwrap(), "-o", "a.ply"],
        "'m'",
        "a.ply",
    );
    let cube = write_cube(&run, "1");
    run.fails(
        &[
            "solve",
            cube.to_str().unwrap(),
            "--elements",
            "60",
            "-o",
            "a.ply",
        ],
        "no solution",
        "a.ply",
    );
    run.fails(
        &args(&["render", "-o", "a.png"], &["--max-iterations", "1"]),
        "did not converge",
        "a.png",
    );
    run.fails(
        &args(&["render", "-o", "a.png"], &["--memory-limit", "1KiB"]),
        "raise --memory-limit",
        "a.png",
    );
    run.fails(
        &args(&["render", "-o", "a.gif"], &[]),
        "unsupported output",
        "a.gif",
    );
    run.fails(
        &args(&["render", "-o", "nodir/a.png"], &[]),
        "does not exist",
        "nodir/a.png",
    );
    run.fails(
        &["render", "-o", "a.png", "--element-size=-1"],
        "element size",
        "a.png",
    );
}

#[test]
fn the_input_is_never_overwritten() {
    let run = Run::new();
    let cube = write_cube(&run, "0.5");
    let before = std::fs::read(&cube).unwrap();
    let out = run.radiosity(&[
        "solve",
        cube.to_str().unwrap(),
        "-o",
        cube.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert_eq!(std::fs::read(&cube).unwrap(), before);
    // A PLY scene written onto itself, directly or as a scene file's mesh.
    common::furnace_ply(&run.path("box.ply"), common::PlyFormat::Ascii, 188, 1.0);
    let before = std::fs::read(run.path("box.ply")).unwrap();
    run.write("box.toml", "[[mesh]]\npath = \"box.ply\"\n");
    for scene in ["box.ply", "box.toml"] {
        let out = run.radiosity(&["solve", scene, "-o", "box.ply"]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{scene}");
        assert!(
            stderr.contains("refusing to overwrite an input file"),
            "{stderr}"
        );
        assert_eq!(std::fs::read(run.path("box.ply")).unwrap(), before);
    }
}

#[test]
fn a_scene_file_names_its_camera_image_and_settings() {
    let run = Run::new();
    for f in ["cornell_box.obj", "cornell_box.mtl"] {
        std::fs::copy(common::data(&format!("cornell_box/{f}")), run.path(f)).unwrap();
    }
    run.write(
        "box.toml",
        r#"[[mesh]]
path = "cornell_box.obj"

[cameras.front]
eye = [0.278, 0.273, -0.8]
target = [0.278, 0.273, 0.0]
vfov = 39.3

[cameras.top]
eye = [0.278, 2.0, 0.279]
target = [0.278, 0.0, 0.28]
up = [0.0, 0.0, 1.0]

[output]
camera = "front"
size = [40, 30]
image = "front.png"

[settings]
quality = "preview"
elements = 100
"#,
    );
    let out = run.radiosity(&["render", "box.toml", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let image = image::open(run.path("front.png")).unwrap();
    assert_eq!((image.width(), image.height()), (40, 30));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["settings"]["resolution"]["element_count"], 100);
    // A flag wins over the file; a camera is picked by name.
    let out = run.radiosity(&[
        "render",
        "box.toml",
        "--camera",
        "top",
        "--elements",
        "60",
        "-o",
        "top.png",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["settings"]["resolution"]["element_count"], 60);
    assert!(run.path("top.png").exists());
    run.fails(
        &["render", "box.toml", "--camera", "side", "-o", "side.png"],
        "no camera named 'side'",
        "side.png",
    );
    // `solve` takes its output from -o or the file; with neither, it says so.
    run.fails(&["solve", "box.toml"], "no output mesh", "box.ply");
}

#[test]
fn info_describes_a_scene_without_solving_it() {
    let run = Run::new();
    let out = run.radiosity(&["info", "cornell-box", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let scene = radiosity::scene::cornell_box();
    assert_eq!(json["polygons"], scene.polygons.len());
    assert_eq!(json["surfaces"], scene.surfaces.len());
    assert_eq!(json["presets"].as_array().unwrap().len(), 4);
    let text = run.radiosity(&["info", "room-2k"]);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(
        text.contains("hierarchical") && text.contains("emitters"),
        "{text}"
    );
    run.fails(&["info", "nowhere.obj"], "nowhere.obj", "nowhere.png");
}

#[test]
fn solves_a_ply_scene() {
    let run = Run::new();
    // The closed-cube furnace with sRGB colour 188 (linear 0.5029) and Le = 1.
    common::furnace_ply(&run.path("box.ply"), common::PlyFormat::Ascii, 188, 1.0);
    let out = run.radiosity(&args(&["solve", "box.ply", "-o", "lit.ply"], &["--json"]));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["report"]["input"]["input_faces"], 6);
    let lit = radiosity::io::ply::read_ply(&run.path("lit.ply")).unwrap();
    let rho = ((188.0 / 255.0 + 0.055) / 1.055f64).powf(2.4);
    let exact = std::f64::consts::PI / (1.0 - rho);
    for b in &lit.radiosity {
        for &c in b {
            assert!((c as f64 - exact).abs() / exact < 5e-3, "{c} vs {exact}");
        }
    }
    // The solution it wrote is a PLY scene too, but one without emitters.
    run.fails(
        &["solve", "lit.ply", "-o", "again.ply"],
        "no material emits",
        "again.ply",
    );
}

#[test]
fn a_missing_material_library_is_a_warning() {
    let run = Run::new();
    let text = cube("0.5").replace("mtllib cube.mtl", "mtllib missing.mtl cube.mtl");
    let (obj, mtl) = text.split_once("\n#MTL\n").unwrap();
    run.write("cube.mtl", mtl);
    run.write("cube.obj", obj);
    let out = run.radiosity(&args(&["solve", "cube.obj", "-o", "a.ply"], &[]));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("WARN") && stderr.contains("cube.obj:1") && stderr.contains("missing.mtl"),
        "{stderr}"
    );
    // The report carries it too; the materials of cube.mtl still apply.
    let out = run.radiosity(&args(&["solve", "cube.obj", "-o", "a.ply"], &["--json"]));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let warnings = report["report"]["input"]["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].as_str().unwrap().contains("cannot be read"));
    // Without its library the walls would take the default material and nothing would emit.
    let bare = cube("0.5").replace("mtllib cube.mtl", "mtllib gone.mtl");
    run.write("bare.obj", bare.split_once("\n#MTL\n").unwrap().0);
    run.fails(
        &["solve", "bare.obj", "-o", "b.ply"],
        "no material emits",
        "b.ply",
    );
    // The warning that explains the error comes with it.
    let out = run.radiosity(&["solve", "bare.obj", "-o", "b.ply"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("gone.mtl") && stderr.contains("cannot be read"),
        "{stderr}"
    );
}
