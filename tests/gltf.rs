//! glTF end to end: the Cornell box read from glTF solves as the built-in one does, and the
//! lit binary glTF export reads back, through the `gltf` crate and as a scene, with the lit
//! mesh's geometry and radiosity.

mod common;

use common::{run, write_gltf};
use glam::Vec3;
use radiosity::mesh::Resolution;
use radiosity::pipeline::{Output, Quality, Settings};
use radiosity::render::tonemap;
use radiosity::scene::{cornell_box, Material, Scene, SceneBuilder};
use radiosity::solve::Method;
use radiosity::{io, reconstruct};
use std::collections::HashMap;

fn small(elements: usize) -> Settings {
    let mut s = Settings::preset(Quality::Default);
    s.resolution = Resolution::ElementCount(elements);
    s.form_factors.shadow_rays = 4;
    s.reconstruct.method = reconstruct::Method::Average;
    // The dense method's matrix and mesh are what these tests look at.
    s.solver.method = Method::GaussSeidel;
    s
}

/// Area-weighted mean element radiosity of each surface, by surface name.
fn surface_means(scene: &Scene, out: &Output) -> HashMap<String, [f64; 3]> {
    let mut sums: HashMap<String, ([f64; 3], f64)> = HashMap::new();
    for (e, b) in out.mesh.elements.iter().zip(&out.solution.radiosity) {
        let name = &scene.surfaces[e.surface as usize].name;
        let (sum, area) = sums.entry(name.clone()).or_default();
        for c in 0..3 {
            sum[c] += e.area as f64 * b[c];
        }
        *area += e.area as f64;
    }
    sums.into_iter()
        .map(|(name, (sum, area))| (name, sum.map(|s| s / area)))
        .collect()
}

/// Total area and material of each surface, by surface name.
fn surface_areas(scene: &Scene) -> HashMap<String, (f64, Material)> {
    let mut areas: HashMap<String, (f64, Material)> = HashMap::new();
    for p in &scene.polygons {
        let surface = &scene.surfaces[p.surface as usize];
        let material = scene.materials[surface.material as usize].clone();
        areas
            .entry(surface.name.clone())
            .or_insert((0.0, material))
            .0 += p.area() as f64;
    }
    areas
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// The Cornell box written to glTF and read back.
fn cornell_from_gltf() -> Scene {
    let dir = tempfile::tempdir().unwrap();
    let path = write_gltf(&cornell_box(), dir.path(), "cornell");
    io::load_scene(path.to_str().unwrap()).unwrap()
}

/// A scene with each polygon split into the triangle fan `write_gltf` writes.
fn triangulated(scene: &Scene) -> Scene {
    let mut builder = SceneBuilder::new("triangulated");
    let ids: Vec<_> = scene
        .materials
        .iter()
        .map(|m| builder.material(m.clone()))
        .collect();
    for (s, surface) in scene.surfaces.iter().enumerate() {
        for p in scene.polygons.iter().filter(|p| p.surface == s as u32) {
            let v = &p.vertices;
            for k in 1..v.len() - 1 {
                builder.face(
                    &surface.name,
                    vec![v[0], v[k], v[k + 1]],
                    ids[p.material as usize],
                );
            }
        }
    }
    builder.build().unwrap()
}

#[test]
fn cornell_box_from_gltf_has_the_builtin_geometry_and_solution() {
    let builtin = cornell_box();
    let gltf = cornell_from_gltf();

    // The same surfaces, areas and materials. The built-in box has 15 quads and the two
    // halves of the warped red wall; glTF brings each quad as two triangles.
    assert_eq!(gltf.surfaces.len(), builtin.surfaces.len());
    assert_eq!(builtin.polygons.len(), 17);
    assert_eq!(gltf.polygons.len(), 2 * 15 + 2);
    let (expected, got) = (surface_areas(&builtin), surface_areas(&gltf));
    assert_eq!(
        expected.len(),
        builtin.surfaces.len(),
        "surface names are unique"
    );
    for (name, (area, material)) in &expected {
        let (gltf_area, gltf_material) = &got[name];
        assert!(
            relative(*gltf_area, *area) < 1e-6,
            "{name}: {gltf_area} vs {area}"
        );
        assert_eq!(gltf_material.name, material.name);
        assert_eq!(gltf_material.reflectance, material.reflectance);
        for c in 0..3 {
            assert!((gltf_material.emission[c] - material.emission[c]).abs() < 1e-5);
        }
    }
    let (camera, gltf_camera) = (
        builtin.camera.clone().unwrap(),
        gltf.camera.clone().unwrap(),
    );
    assert!((gltf_camera.eye - camera.eye).length() < 1e-6);
    let direction = |c: &radiosity::render::Camera| (c.target - c.eye).normalize();
    assert!((direction(&gltf_camera) - direction(&camera)).length() < 1e-6);
    assert!((gltf_camera.vfov_deg - camera.vfov_deg).abs() < 1e-4);
    assert_eq!(
        (gltf_camera.width, gltf_camera.height),
        (camera.width, camera.height)
    );

    // Against the built-in box split into the same triangles, the mesh and the solution are
    // the same, element by element (measured: bit for bit; the light's emission could
    // differ by the f32 rounding of emissiveFactor * strength).
    let reference = triangulated(&builtin);
    let settings = small(800);
    let (a, b) = (run(&reference, &settings), run(&gltf, &settings));
    assert_eq!(a.mesh.elements.len(), b.mesh.elements.len());
    for (x, y) in a.mesh.elements.iter().zip(&b.mesh.elements) {
        assert_eq!(
            (x.area, x.centroid, x.normal),
            (y.area, y.centroid, y.normal)
        );
    }
    let scale = a
        .solution
        .radiosity
        .iter()
        .flatten()
        .fold(0.0f64, |m, &x| m.max(x));
    let largest = a
        .solution
        .radiosity
        .iter()
        .flatten()
        .zip(b.solution.radiosity.iter().flatten())
        .map(|(x, y)| (x - y).abs() / scale)
        .fold(0.0, f64::max);
    eprintln!("glTF vs triangulated built-in, 800 elements: element radiosity differs by at most {largest:.1e} of the largest");
    assert!(largest < 1e-6, "{largest:.2e}");
}

#[test]
fn cornell_box_from_gltf_agrees_with_the_builtin_quads() {
    // The quads and their triangles mesh differently, so surface means agree to the
    // discretization error: measured at most 18.8 % (a dim block face) at 800 elements,
    // 3.5 % at 2000 and 1.4 % at 4000.
    let builtin = cornell_box();
    let gltf = cornell_from_gltf();
    let settings = small(4000);
    let (a, b) = (run(&builtin, &settings), run(&gltf, &settings));
    let (means, gltf_means) = (surface_means(&builtin, &a), surface_means(&gltf, &b));
    let mut worst = (0.0, String::new());
    for (name, m) in &means {
        for c in 0..3 {
            let d = relative(gltf_means[name][c], m[c]);
            if d > worst.0 {
                worst = (d, format!("{name} channel {c}"));
            }
        }
    }
    let (ea, eb) = (&a.solution.report.energy, &b.solution.report.energy);
    let emitted = (0..3).map(|c| relative(eb.emitted[c], ea.emitted[c]));
    let absorbed = (0..3).map(|c| relative(eb.absorbed[c], ea.absorbed[c]));
    let (emitted, absorbed) = (emitted.fold(0.0, f64::max), absorbed.fold(0.0, f64::max));
    eprintln!(
        "glTF vs built-in quads ({} and {} elements): surface means differ by at most \
         {:.2} % ({}), emitted power by {emitted:.1e}, absorbed power by {absorbed:.1e}",
        a.mesh.elements.len(),
        b.mesh.elements.len(),
        100.0 * worst.0,
        worst.1
    );
    assert!(worst.0 < 0.02, "{worst:?}");
    assert!(emitted < 1e-6 && absorbed < 5e-3, "{emitted} {absorbed}");
}

/// The red, green and blue bytes of each vertex of a PLY export.
fn ply_colors(path: &std::path::Path) -> Vec<[u8; 3]> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Property};
    let mut file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let ply = Parser::<DefaultElement>::new().read_ply(&mut file).unwrap();
    let byte = |v: &DefaultElement, k: &str| match v.get(k) {
        Some(Property::UChar(x)) => *x,
        other => panic!("{k}: {other:?}"),
    };
    ply.payload["vertex"]
        .iter()
        .map(|v| [byte(v, "red"), byte(v, "green"), byte(v, "blue")])
        .collect()
}

#[test]
fn lit_glb_reads_back_with_the_gltf_crate() {
    let scene = cornell_box();
    let out = run(&scene, &small(300));
    let lit = &out.lit;
    let glb = io::gltf::lit_glb(lit, None).unwrap();
    let (document, buffers, _) = gltf::import_slice(&glb).unwrap();
    assert!(document
        .extensions_used()
        .any(|e| e == "KHR_materials_unlit"));
    assert_eq!(document.meshes().count(), 1);
    let primitive = document
        .meshes()
        .next()
        .unwrap()
        .primitives()
        .next()
        .unwrap();
    assert!(primitive.material().unlit());
    assert_eq!(primitive.mode(), gltf::mesh::Mode::Triangles);
    let data = |b: gltf::Buffer| Some(&buffers[b.index()].0[..]);
    let reader = primitive.reader(data);

    let positions: Vec<Vec3> = reader.read_positions().unwrap().map(Vec3::from).collect();
    assert_eq!(positions, lit.positions);
    let normals: Vec<Vec3> = reader.read_normals().unwrap().map(Vec3::from).collect();
    assert_eq!(normals, lit.normals);
    let indices: Vec<u32> = reader.read_indices().unwrap().into_u32().collect();
    assert_eq!(indices, lit.triangles.concat());
    let radiosity = primitive
        .get(&gltf::Semantic::Extras("RADIOSITY".into()))
        .unwrap();
    assert_eq!(radiosity.data_type(), gltf::accessor::DataType::F32);
    let radiosity: Vec<[f32; 3]> = gltf::accessor::Iter::new(radiosity, data)
        .unwrap()
        .collect();
    assert_eq!(radiosity, lit.radiosity);
    // The light's vertices carry its exitance pi * Le = 53.4 W/m^2 in red, plus reflections.
    let brightest = radiosity.iter().map(|b| b[0]).fold(0.0f32, f32::max);
    assert!(brightest > 53.4 && brightest < 60.0, "{brightest}");

    // COLOR_0 is the PLY export's display colour before its sRGB encoding.
    let colors: Vec<[f32; 3]> = reader.read_colors(0).unwrap().into_rgb_f32().collect();
    let dir = tempfile::tempdir().unwrap();
    let ply = dir.path().join("lit.ply");
    io::ply::write_lit_ply(&ply, lit, None).unwrap();
    let bytes = ply_colors(&ply);
    assert_eq!(colors.len(), bytes.len());
    for (linear, srgb) in colors.iter().zip(&bytes) {
        let encoded = linear.map(|x| (tonemap::srgb_encode(x) * 255.0).round() as u8);
        assert_eq!(&encoded, srgb, "{linear:?}");
    }
    assert!(colors.iter().flatten().all(|x| (0.0..=1.0).contains(x)));
}

#[test]
fn exported_glb_reads_back_as_the_same_geometry() {
    let scene = cornell_box();
    let out = run(&scene, &small(300));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("lit.glb");
    io::write_lit_mesh(&path, &out.lit, None).unwrap();
    let mut builder = io::gltf::read_gltf(&path).unwrap();
    // A lit mesh emits nothing; a small lamp far away lets the scene build.
    let lamp = builder.material(Material {
        name: "lamp".into(),
        reflectance: [0.0; 3],
        emission: [1.0; 3],
    });
    let corner = Vec3::splat(10.0);
    builder.face(
        "lamp",
        vec![corner, corner + 0.01 * Vec3::X, corner + 0.01 * Vec3::Y],
        lamp,
    );
    let back = builder.build().unwrap();
    assert_eq!(back.report.degenerate_dropped, 0);
    assert_eq!(back.polygons.len(), out.lit.triangles.len() + 1);
    // The lit mesh is the scene less the blocks' footprints on the floor.
    let p = &out.lit.positions;
    let lit: f64 = out
        .lit
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| p[i as usize].as_dvec3());
            0.5 * (b - a).cross(c - a).length()
        })
        .sum();
    let area = back.total_area() - 0.5e-4;
    assert!(relative(area, lit) < 1e-5, "{area} vs {lit}");
    assert!(lit < scene.total_area() - 0.05, "{lit}");
}
