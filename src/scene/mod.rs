//! Scene: the input of the method — planar polygons with diffuse materials.
//!
//! Each polygon carries a [`Material`] with a diffuse reflectance `rho` (linear RGB, in
//! [0, 1]) and an emitted radiance `Le` in W/(m^2 sr); the emitted exitance used by the
//! radiosity equation is `E = pi * Le`. A polygon's front side is the side from which its
//! vertices run counter-clockwise (right-hand rule normal): only the front side emits and
//! reflects, both sides block light.
//!
//! Input faces (from files or built-in scenes, through [`SceneBuilder`]) become polygons
//! after a cleaning pass that every input path shares: non-finite coordinates and faces of
//! more than [`MAX_FACE_VERTICES`] vertices are rejected with the face and its group, and
//! scenes whose bounding box spans less than [`MIN_SCENE_SIZE`] or more than
//! [`MAX_SCENE_SIZE`] as a whole (wrong units, or a stray far vertex); repeated vertices are merged and degenerate faces (within
//! [`LENGTH_TOLERANCE`] times the scene's diagonal of a line) dropped and counted; non-planar
//! convex faces are split into triangle fans; non-convex faces are triangulated by ear
//! clipping in their plane and self-intersecting ones rejected; coincident duplicate faces
//! are counted and warned about. Every polygon of a [`Scene`] is therefore planar and convex.
//! What was done is in the [`SceneReport`].
//!
//! Polygons are grouped into *surfaces*: edge-connected polygons of one input group with one
//! material and normals within the crease angle. Radiosity is interpolated within a surface
//! and never across surfaces, so walls meeting at a corner keep their own values.

mod builtin;
mod clean;
pub mod furnace;
pub mod generate;
mod surfaces;
pub(crate) mod triangulate;
pub mod zoo;

pub use builtin::{builtin, builtin_names, cornell_box};
pub use clean::LENGTH_TOLERANCE;

use crate::render::Camera;
use glam::{DVec3, Vec3};
use std::collections::HashMap;
use std::f32::consts::PI;

/// Reflectance of the material given to faces that name none (or an unknown one), linear RGB.
pub const DEFAULT_REFLECTANCE: [f32; 3] = [0.5; 3];

/// The material for faces without one: grey [`DEFAULT_REFLECTANCE`], no emission.
pub fn default_material() -> Material {
    Material {
        name: "default".into(),
        reflectance: DEFAULT_REFLECTANCE,
        emission: [0.0; 3],
    }
}

/// Index of a material in [`Scene::materials`].
pub type MaterialId = u32;
/// Index of a surface in [`Scene::surfaces`].
pub type SurfaceId = u32;

/// An ideal diffuse (Lambertian) material.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Material {
    /// Name, as given in the input file.
    pub name: String,
    /// Diffuse reflectance rho per RGB channel, each in [0, 1].
    pub reflectance: [f32; 3],
    /// Emitted radiance Le per RGB channel, W/(m^2 sr), from the front side only.
    pub emission: [f32; 3],
}

impl Material {
    /// Emitted exitance `E = pi * Le`, W/m^2.
    pub fn exitance(&self) -> [f32; 3] {
        self.emission.map(|l| PI * l)
    }

    /// Whether the material emits light.
    pub fn is_emitter(&self) -> bool {
        self.emission.iter().any(|&l| l > 0.0)
    }
}

/// A planar convex polygon (triangle, quad or more vertices) of the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Polygon {
    /// Vertices in metres, counter-clockwise seen from the front side.
    pub vertices: Vec<Vec3>,
    /// Material of the polygon.
    pub material: MaterialId,
    /// Surface the polygon belongs to.
    pub surface: SurfaceId,
}

impl Polygon {
    /// Newell normal scaled by twice the area (robust for any planar polygon).
    pub fn area_vector(&self) -> Vec3 {
        newell(&self.vertices)
    }

    /// Unit front-side normal.
    pub fn normal(&self) -> Vec3 {
        self.area_vector().normalize_or_zero()
    }

    /// Area, m^2.
    pub fn area(&self) -> f32 {
        0.5 * self.area_vector().length()
    }
}

/// A set of polygons over which radiosity is interpolated continuously.
#[derive(Clone, Debug, PartialEq)]
pub struct Surface {
    /// Name of the input group (OBJ `o`/`g`) the surface came from.
    pub name: String,
    /// Material shared by all polygons of the surface.
    pub material: MaterialId,
}

/// A scene ready for meshing: validated polygons, materials and surfaces.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Human-readable name (built-in name or file name).
    pub name: String,
    /// Materials referenced by the polygons.
    pub materials: Vec<Material>,
    /// Planar convex polygons.
    pub polygons: Vec<Polygon>,
    /// Surfaces the polygons are grouped into.
    pub surfaces: Vec<Surface>,
    /// Camera given by the scene, if any.
    pub camera: Option<Camera>,
    /// What building the scene dropped or changed.
    pub report: SceneReport,
}

/// What [`SceneBuilder::build`] did to the input.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SceneReport {
    /// Input faces read.
    pub input_faces: usize,
    /// Degenerate faces dropped: every vertex within the length tolerance
    /// ([`LENGTH_TOLERANCE`] times the scene's diagonal) of one line, which covers repeated
    /// points, zero area and collinear slivers.
    pub degenerate_dropped: usize,
    /// Non-planar convex faces split into a fan of triangles.
    pub nonplanar_split: usize,
    /// Non-convex faces (planar or not) triangulated by ear clipping.
    pub nonconvex_triangulated: usize,
    /// Faces that coincide with an earlier face (same vertices, either winding); kept, and
    /// warned about.
    pub duplicate_faces: usize,
    /// Warnings (missing material files, high reflectance, duplicate faces and the like),
    /// also logged.
    pub warnings: Vec<String>,
}

/// Errors found while building a scene.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// A material value is out of range.
    #[error("material '{material}': {message}")]
    Material {
        /// Material name.
        material: String,
        /// What is wrong.
        message: String,
    },
    /// A face is unusable.
    #[error("face {face} ({group}): {message}")]
    Face {
        /// Index of the face in input order.
        face: usize,
        /// Input group.
        group: String,
        /// What is wrong.
        message: String,
    },
    /// The scene has no polygons.
    #[error("the scene has no polygons with non-zero area")]
    Empty,
    /// Nothing emits light.
    #[error("no material emits light (set Ke > 0 on at least one material): the solution would be black")]
    NoEmitter,
    /// The scene is too small or too large for the method's tolerances (wrong units?).
    #[error(
        "the scene is {diagonal:.3e} m across (bounding box {lo} to {hi}): scenes must span \
         {MIN_SCENE_SIZE:e} to {MAX_SCENE_SIZE:e} m; wrong units? (a scene file's `scale` \
         converts them)"
    )]
    Size {
        /// Diagonal of the bounding box of every input vertex, m.
        diagonal: f64,
        /// Smallest corner of the bounding box, m.
        lo: Vec3,
        /// Largest corner of the bounding box, m.
        hi: Vec3,
    },
    /// An unknown built-in name.
    #[error("unknown built-in scene '{0}' (built-in scenes: {names})", names = builtin_names().join(", "))]
    UnknownBuiltin(String),
}

/// Collects input faces and materials, then validates them into a [`Scene`].
#[derive(Clone, Debug, Default)]
pub struct SceneBuilder {
    name: String,
    materials: Vec<Material>,
    faces: Vec<(Vec<Vec3>, MaterialId, u32)>,
    groups: Vec<String>,
    group_ids: HashMap<String, u32>,
    camera: Option<Camera>,
    warnings: Vec<String>,
}

/// Smallest scene diagonal accepted, m. The mesher welds nodes on a 1 um grid, so elements
/// must stay well above a micrometre: a two-square scene solves correctly down to 1e-4 m at
/// the `reference` preset's 16000 elements and gives wrong form factors at 1e-5 m.
pub const MIN_SCENE_SIZE: f64 = 1e-3;

/// Largest scene diagonal accepted, m: the same scene solves correctly up to 1e9 m and gives
/// no form factors at all at 1e10 m; beyond 1e19 m areas overflow f32.
pub const MAX_SCENE_SIZE: f64 = 1e7;

/// Most vertices a face may have. Ear clipping costs up to the square of the count (a
/// 10,000-vertex spiral takes 5 s, a 100,000-vertex star 80 s), and even a convex face
/// makes at least as many elements as it has vertices, more than a whole scene has at the
/// `default` preset.
pub const MAX_FACE_VERTICES: usize = 4096;

/// Angle between polygon normals above which two polygons are different surfaces.
pub const CREASE_ANGLE_DEG: f32 = 20.0;

impl SceneBuilder {
    /// Starts an empty scene with a name.
    pub fn new(name: impl Into<String>) -> Self {
        SceneBuilder {
            name: name.into(),
            ..Default::default()
        }
    }

    /// Adds a material and returns its id.
    pub fn material(&mut self, material: Material) -> MaterialId {
        self.materials.push(material);
        (self.materials.len() - 1) as MaterialId
    }

    /// Adds a face (counter-clockwise seen from the front) in a named group. Faces are
    /// numbered from 0 in the order they are added; errors name them so.
    pub fn face(&mut self, group: &str, vertices: Vec<Vec3>, material: MaterialId) {
        let g = match self.group_ids.get(group) {
            Some(&g) => g,
            None => {
                self.groups.push(group.to_string());
                let g = (self.groups.len() - 1) as u32;
                self.group_ids.insert(group.to_string(), g);
                g
            }
        };
        self.faces.push((vertices, material, g));
    }

    /// Number of faces added so far.
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }

    /// Records a warning about the input for the scene's report (logged when built).
    pub fn warning(&mut self, message: impl Into<String>) {
        self.warnings.push(message.into());
    }

    /// Materials added so far, in id order.
    pub fn materials(&self) -> &[Material] {
        &self.materials
    }

    /// Materials added so far, to change in place before building.
    pub fn materials_mut(&mut self) -> &mut [Material] {
        &mut self.materials
    }

    /// Names of the groups added so far.
    pub fn groups(&self) -> &[String] {
        &self.groups
    }

    /// Gives every face of `group` the material `material`; returns how many faces changed.
    pub fn set_group_material(&mut self, group: &str, material: MaterialId) -> usize {
        let Some(&g) = self.group_ids.get(group) else {
            return 0;
        };
        let mut count = 0;
        for f in self.faces.iter_mut().filter(|f| f.2 == g) {
            f.1 = material;
            count += 1;
        }
        count
    }

    /// The material of the first face of `group`, if it has any face.
    pub fn group_material(&self, group: &str) -> Option<MaterialId> {
        let g = *self.group_ids.get(group)?;
        self.faces.iter().find(|f| f.2 == g).map(|f| f.1)
    }

    /// Adds the faces and materials of `other`, its vertices moved by `place`; with
    /// `two_sided`, every face is also added reversed (back to back). Its camera is kept
    /// where this builder has none.
    pub fn append(&mut self, other: SceneBuilder, place: impl Fn(Vec3) -> Vec3, two_sided: bool) {
        let first = self.materials.len() as MaterialId;
        self.materials.extend(other.materials);
        self.warnings.extend(other.warnings);
        if self.camera.is_none() {
            self.camera = other.camera;
        }
        for (vertices, material, group) in other.faces {
            let moved: Vec<Vec3> = vertices.into_iter().map(&place).collect();
            let name = &other.groups[group as usize];
            if two_sided {
                let back: Vec<Vec3> = moved.iter().rev().copied().collect();
                self.face(name, back, first + material);
            }
            self.face(name, moved, first + material);
        }
    }

    /// Sets the scene's camera.
    pub fn camera(&mut self, camera: Camera) {
        self.camera = Some(camera);
    }

    /// Validates materials and faces, cleans the geometry (see the `clean` steps: repeated
    /// vertices merged, degenerate faces dropped, non-planar and non-convex faces split,
    /// duplicates counted) and groups polygons into surfaces.
    pub fn build(self) -> Result<Scene, SceneError> {
        let SceneBuilder {
            name,
            materials,
            faces,
            groups: group_names,
            camera,
            warnings,
            ..
        } = self;
        let mut report = SceneReport {
            input_faces: faces.len(),
            warnings,
            ..Default::default()
        };
        // Warnings are logged as they arise, so that they are seen even when building fails
        // (a missing material file is often why nothing emits).
        let mut logged = 0;
        let mut log_new = |warnings: &[String]| {
            for w in &warnings[logged..] {
                tracing::warn!("{w}");
            }
            logged = warnings.len();
        };
        log_new(&report.warnings);
        for m in &materials {
            validate_material(m, &mut report.warnings)?;
            log_new(&report.warnings);
        }
        let face_error = |index: usize, group: u32, message: String| SceneError::Face {
            face: index,
            group: group_names[group as usize].clone(),
            message,
        };
        // Validate every face first: the length tolerance depends on the whole scene.
        let mut lo = DVec3::INFINITY;
        let mut hi = DVec3::NEG_INFINITY;
        for (index, (vertices, material, group)) in faces.iter().enumerate() {
            if vertices.len() < 3 {
                let message = format!("{} vertices (need 3)", vertices.len());
                return Err(face_error(index, *group, message));
            }
            if vertices.len() > MAX_FACE_VERTICES {
                let message = format!(
                    "{} vertices, more than the {MAX_FACE_VERTICES} a face may have: split it \
                     into smaller faces",
                    vertices.len()
                );
                return Err(face_error(index, *group, message));
            }
            if let Some((k, v)) = vertices.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                let message = format!("vertex {} is not finite: {v}", k + 1);
                return Err(face_error(index, *group, message));
            }
            if *material as usize >= materials.len() {
                let message = format!("unknown material {material}");
                return Err(face_error(index, *group, message));
            }
            for v in vertices {
                lo = lo.min(v.as_dvec3());
                hi = hi.max(v.as_dvec3());
            }
        }
        let diagonal = if faces.is_empty() {
            0.0
        } else {
            (hi - lo).length()
        };
        let tol = (LENGTH_TOLERANCE * diagonal).max(f64::MIN_POSITIVE);
        let mut duplicates = clean::Duplicates::new(tol, faces.len());
        let mut cleaned = clean::Cleaned::default();
        let mut polygons = Vec::with_capacity(faces.len());
        let mut groups = Vec::with_capacity(faces.len());
        for (index, (vertices, material, group)) in faces.into_iter().enumerate() {
            clean::clean(&vertices, tol, &mut cleaned);
            let mut split = clean::split(&cleaned, tol).map_err(|m| face_error(index, group, m))?;
            if matches!(split, clean::Split::Fan(_)) {
                let start = duplicates.fan_start(&cleaned.points);
                if start > 0 {
                    cleaned.points.rotate_left(start);
                    cleaned.input.rotate_left(start);
                    split = clean::split(&cleaned, tol).map_err(|m| face_error(index, group, m))?;
                }
            }
            let parts = match split {
                clean::Split::Degenerate => {
                    report.degenerate_dropped += 1;
                    continue;
                }
                // Most faces lose no vertex: keep their own storage.
                clean::Split::Convex if cleaned.points.len() == vertices.len() => vec![vertices],
                clean::Split::Convex => vec![cleaned.points.iter().map(|p| p.as_vec3()).collect()],
                clean::Split::Fan(parts) => {
                    report.nonplanar_split += 1;
                    parts
                }
                clean::Split::Triangulated(parts) => {
                    report.nonconvex_triangulated += 1;
                    parts
                }
            };
            duplicates.add(&cleaned.points);
            for part in parts {
                polygons.push(Polygon {
                    vertices: part,
                    material,
                    surface: 0,
                });
                groups.push(group);
            }
        }
        let (duplicate_faces, reversed) = duplicates.count();
        report.duplicate_faces = duplicate_faces;
        if duplicate_faces > 0 {
            report.warnings.push(format!(
                "{duplicate_faces} faces coincide with an earlier face ({reversed} of them with \
                 the opposite winding): coincident faces block each other's light"
            ));
            log_new(&report.warnings);
        }
        if polygons.is_empty() {
            return Err(SceneError::Empty);
        }
        if !(MIN_SCENE_SIZE..=MAX_SCENE_SIZE).contains(&diagonal) {
            return Err(SceneError::Size {
                diagonal,
                lo: lo.as_vec3(),
                hi: hi.as_vec3(),
            });
        }
        if !polygons
            .iter()
            .any(|p| materials[p.material as usize].is_emitter())
        {
            return Err(SceneError::NoEmitter);
        }
        let surfaces = surfaces::assign(&mut polygons, &groups, &group_names);
        Ok(Scene {
            name,
            materials,
            polygons,
            surfaces,
            camera,
            report,
        })
    }
}

impl Scene {
    /// Material of a polygon.
    pub fn material_of(&self, polygon: &Polygon) -> &Material {
        &self.materials[polygon.material as usize]
    }

    /// Total polygon area, m^2.
    pub fn total_area(&self) -> f64 {
        self.polygons.iter().map(|p| p.area() as f64).sum()
    }

    /// Axis-aligned bounding box (min, max).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for v in self.polygons.iter().flat_map(|p| &p.vertices) {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        (lo, hi)
    }

    /// Length of the bounding box diagonal, m.
    pub fn diagonal(&self) -> f32 {
        let (lo, hi) = self.bounds();
        (hi - lo).length()
    }
}

fn validate_material(m: &Material, warnings: &mut Vec<String>) -> Result<(), SceneError> {
    let err = |message: String| SceneError::Material {
        material: m.name.clone(),
        message,
    };
    for &r in &m.reflectance {
        if !(0.0..=1.0).contains(&r) {
            return Err(err(format!(
                "reflectance (Kd) {:?} outside [0, 1]",
                m.reflectance
            )));
        }
    }
    for &l in &m.emission {
        if !l.is_finite() || l < 0.0 {
            return Err(err(format!(
                "emitted radiance (Ke) {:?} must be finite and >= 0",
                m.emission
            )));
        }
    }
    if m.reflectance.iter().any(|&r| r > 0.95) {
        warnings.push(format!(
            "material '{}': reflectance {:?} above 0.95 converges slowly",
            m.name, m.reflectance
        ));
    }
    Ok(())
}

/// Twice the signed area vector of a polygon (Newell's method), computed in f64 relative
/// to the first vertex so that small polygons far from the origin keep their precision.
pub fn newell(vertices: &[Vec3]) -> Vec3 {
    let Some(first) = vertices.first() else {
        return Vec3::ZERO;
    };
    let o = first.as_dvec3();
    let mut n = DVec3::ZERO;
    for k in 1..vertices.len().saturating_sub(1) {
        n += (vertices[k].as_dvec3() - o).cross(vertices[k + 1].as_dvec3() - o);
    }
    n.as_vec3()
}

/// A builder holding one grey emitting material and the unit square in the z = 0 plane
/// (facing +z), for tests to add to.
#[cfg(test)]
pub(crate) fn unit_square_builder() -> (SceneBuilder, MaterialId) {
    let mut b = SceneBuilder::new("square");
    let m = b.material(Material {
        name: "m".into(),
        reflectance: [0.5; 3],
        emission: [1.0; 3],
    });
    b.face(
        "g",
        vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
        m,
    );
    (b, m)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn white() -> Material {
        Material {
            name: "white".into(),
            reflectance: [0.5; 3],
            emission: [1.0; 3],
        }
    }

    #[test]
    fn rejects_reflectance_out_of_range_and_nan() {
        for bad in [1.5, -0.1, f32::NAN] {
            let mut b = SceneBuilder::new("t");
            let m = b.material(Material {
                reflectance: [0.5, bad, 0.5],
                ..white()
            });
            b.face("g", vec![Vec3::ZERO, Vec3::X, Vec3::Y], m);
            let e = b.build().unwrap_err().to_string();
            assert!(e.contains("white") && e.contains("outside [0, 1]"), "{e}");
        }
    }

    #[test]
    fn empty_and_dark_scenes_are_errors() {
        let b = SceneBuilder::new("t");
        assert!(matches!(b.build(), Err(SceneError::Empty)));
        let mut b = SceneBuilder::new("t");
        let m = b.material(Material {
            emission: [0.0; 3],
            ..white()
        });
        b.face("g", vec![Vec3::ZERO, Vec3::X, Vec3::Y], m);
        assert!(matches!(b.build(), Err(SceneError::NoEmitter)));
    }

    #[test]
    fn drops_degenerate_and_splits_nonplanar() {
        let mut b = SceneBuilder::new("t");
        let m = b.material(white());
        b.face("g", vec![Vec3::ZERO, Vec3::X, 2.0 * Vec3::X], m);
        b.face(
            "g",
            vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.1), Vec3::Y],
            m,
        );
        let s = b.build().unwrap();
        assert_eq!(s.report.degenerate_dropped, 1);
        assert_eq!(s.report.nonplanar_split, 1);
        assert_eq!(s.polygons.len(), 2);
        // The two halves of the warped quad are one surface (0.1 twist is under the crease).
        assert_eq!(s.polygons[0].surface, s.polygons[1].surface);
    }

    #[test]
    fn a_warped_face_and_its_twin_split_into_the_same_triangles() {
        // A two-sided warped quad: the face, then its back (the same vertices reversed)
        // from every starting vertex.
        let quad = [
            Vec3::new(0.3, 0.0, 0.0),
            Vec3::new(1.0, 0.1, 0.0),
            Vec3::new(1.1, 0.0, 1.0),
            Vec3::new(0.0, 0.2, 0.9),
        ];
        let corners = |p: &Polygon| {
            let mut c: Vec<[u32; 3]> = p
                .vertices
                .iter()
                .map(|v| v.to_array().map(f32::to_bits))
                .collect();
            c.sort();
            c
        };
        for start in 0..4 {
            let mut b = SceneBuilder::new("t");
            let m = b.material(white());
            b.face("g", quad.to_vec(), m);
            let mut back: Vec<Vec3> = (0..4).map(|k| quad[(start + k) % 4]).collect();
            back.reverse();
            b.face("g", back, m);
            let s = b.build().unwrap();
            assert_eq!((s.report.nonplanar_split, s.polygons.len()), (2, 4));
            let mut front: Vec<_> = s.polygons[..2].iter().map(corners).collect();
            let mut twin: Vec<_> = s.polygons[2..].iter().map(corners).collect();
            front.sort();
            twin.sort();
            assert_eq!(front, twin, "the back from vertex {start}");
        }
    }

    /// A polygon given in plane coordinates, placed on a tilted plane away from the origin,
    /// with its unit normal and the map back to plane coordinates.
    fn tilted(v: &[(f32, f32)]) -> (Vec<Vec3>, Vec3, impl Fn(Vec3) -> (f32, f32)) {
        let origin = Vec3::new(3.0, -2.0, 5.0);
        let (e1, e2) = (Vec3::new(0.8, 0.0, 0.6), Vec3::Y);
        let placed = v.iter().map(|&(x, y)| origin + x * e1 + y * e2).collect();
        (placed, e1.cross(e2), move |p: Vec3| {
            ((p - origin).dot(e1), (p - origin).dot(e2))
        })
    }

    /// Even-odd point-in-polygon test in plane coordinates.
    fn inside(poly: &[(f32, f32)], (x, y): (f32, f32)) -> bool {
        let mut c = false;
        for i in 0..poly.len() {
            let ((ax, ay), (bx, by)) = (poly[i], poly[(i + 1) % poly.len()]);
            if (ay > y) != (by > y) && x < ax + (y - ay) / (by - ay) * (bx - ax) {
                c = !c;
            }
        }
        c
    }

    #[test]
    fn triangulates_l_and_u_shaped_ngons_inside_with_their_area_and_normal() {
        let l = [
            (0.0, 0.0),
            (2.0, 0.0),
            (2.0, 1.0),
            (1.0, 1.0),
            (1.0, 2.0),
            (0.0, 2.0),
        ];
        let u = [
            (0.0, 0.0),
            (3.0, 0.0),
            (3.0, 2.0),
            (2.0, 2.0),
            (2.0, 1.0),
            (1.0, 1.0),
            (1.0, 2.0),
            (0.0, 2.0),
        ];
        for (shape, exact) in [(&l[..], 3.0), (&u[..], 5.0)] {
            let mut b = SceneBuilder::new("t");
            let m = b.material(white());
            let (placed, normal, to_plane) = tilted(shape);
            b.face("g", placed.clone(), m);
            let s = b.build().unwrap();
            assert_eq!(s.report.nonconvex_triangulated, 1);
            assert_eq!(s.polygons.len(), shape.len() - 2);
            let total: f64 = s.polygons.iter().map(|p| p.area() as f64).sum();
            assert!((total - exact).abs() < 1e-5, "area {total} vs {exact}");
            for p in &s.polygons {
                assert_eq!(p.vertices.len(), 3);
                assert!(p.vertices.iter().all(|v| placed.contains(v)));
                assert!(p.normal().dot(normal) > 1.0 - 1e-6, "{:?}", p.normal());
                // The centroid and the edge midpoints lie inside: no triangle covers a notch.
                let c = p.vertices.iter().sum::<Vec3>() / 3.0;
                assert!(inside(shape, to_plane(c)), "centroid of {:?}", p.vertices);
                for k in 0..3 {
                    let mid = 0.5 * (p.vertices[k] + p.vertices[(k + 1) % 3]);
                    let (x, y) = to_plane(mid);
                    // Nudge towards the centroid: midpoints of outer edges lie on the boundary.
                    let (cx, cy) = to_plane(c);
                    let q = (x + 1e-3 * (cx - x), y + 1e-3 * (cy - y));
                    assert!(inside(shape, q), "edge midpoint of {:?}", p.vertices);
                }
            }
            // All triangles of the n-gon form one surface.
            assert_eq!(s.surfaces.len(), 1);
        }
    }

    #[test]
    fn convex_ngons_stay_whole() {
        let mut b = SceneBuilder::new("t");
        let m = b.material(white());
        let hexagon: Vec<(f32, f32)> = (0..6)
            .map(|k| {
                let a = std::f32::consts::TAU * k as f32 / 6.0;
                (a.cos(), a.sin())
            })
            .collect();
        b.face("g", tilted(&hexagon).0, m);
        let s = b.build().unwrap();
        assert_eq!(s.polygons.len(), 1);
        assert_eq!(s.polygons[0].vertices.len(), 6);
        assert_eq!(s.report.nonconvex_triangulated, 0);
        assert_eq!(s.report.nonplanar_split, 0);
    }

    #[test]
    fn rejects_self_intersecting_bow_tie_with_its_face() {
        let (mut b, m) = unit_square_builder();
        b.face(
            "tie",
            vec![Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), Vec3::X, Vec3::Y],
            m,
        );
        let e = b.build().unwrap_err().to_string();
        assert!(
            e.contains("face 1 (tie)") && e.contains("self-intersecting") && e.contains("1-2"),
            "{e}"
        );
        // Unequal lobes: the net area does not cancel, the crossing is still found.
        let (mut b, m) = unit_square_builder();
        b.face(
            "tie",
            vec![
                Vec3::ZERO,
                Vec3::new(2.0, 1.0, 0.0),
                Vec3::new(2.0, 0.0, 0.0),
                Vec3::Y,
            ],
            m,
        );
        let e = b.build().unwrap_err().to_string();
        assert!(e.contains("self-intersecting"), "{e}");
    }

    #[test]
    fn counts_zero_area_faces_and_merges_repeated_vertices() {
        let (mut b, m) = unit_square_builder();
        // Collinear, a repeated point, and a sliver 1e-9 m wide (under 1e-6 of the diagonal).
        b.face("g", vec![Vec3::ZERO, Vec3::X, 2.0 * Vec3::X], m);
        b.face("g", vec![Vec3::ZERO, Vec3::ZERO, Vec3::ONE], m);
        b.face("g", vec![Vec3::ZERO, Vec3::X, Vec3::new(0.5, 1e-9, 0.0)], m);
        // A quad with a repeated corner stays a quad.
        let quad = vec![
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.0, 1.0, 1.0),
            Vec3::new(0.0, 1.0, 1.0),
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(1.0, 0.0, 1.0),
        ];
        b.face("g", quad, m);
        let s = b.build().unwrap();
        assert_eq!(s.report.input_faces, 5);
        assert_eq!(s.report.degenerate_dropped, 3);
        assert_eq!(s.polygons.len(), 2);
        assert_eq!(s.polygons[1].vertices.len(), 4);
        assert!((s.polygons[1].area() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn counts_duplicate_faces_in_either_winding() {
        let (mut b, m) = unit_square_builder();
        let q = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        b.face("g", vec![q[1], q[2], q[3], q[0]], m);
        b.face("g", vec![q[3], q[2], q[1], q[0]], m);
        // Same plane, other vertices: not a duplicate.
        b.face("g", vec![q[0], q[1], q[2]], m);
        let s = b.build().unwrap();
        assert_eq!(s.report.duplicate_faces, 2);
        assert_eq!(s.polygons.len(), 4);
        assert!(
            s.report
                .warnings
                .iter()
                .any(|w| w.contains("2 faces coincide") && w.contains("1 of them")),
            "{:?}",
            s.report.warnings
        );
    }

    #[test]
    fn rejects_non_finite_vertices_with_face_and_group() {
        let (mut b, m) = unit_square_builder();
        b.face(
            "walls",
            vec![Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 0.0), Vec3::Y],
            m,
        );
        let e = b.build().unwrap_err().to_string();
        assert!(
            e.contains("face 1 (walls)") && e.contains("vertex 2 is not finite"),
            "{e}"
        );
        let (mut b, m) = unit_square_builder();
        b.face(
            "g",
            vec![Vec3::ZERO, Vec3::X, Vec3::splat(f32::INFINITY)],
            m,
        );
        assert!(b.build().unwrap_err().to_string().contains("not finite"));
    }

    #[test]
    fn newell_keeps_small_polygons_far_away_precise() {
        // A 1 mm triangle 1 km from the origin (edges of 2^-10 m, exact in f32 there):
        // absolute f32 cross products would lose it entirely.
        let (o, e) = (Vec3::splat(1000.0), 2f32.powi(-10));
        let t = [o, o + e * Vec3::X, o + e * Vec3::Y];
        let n = newell(&t);
        assert!((n - Vec3::new(0.0, 0.0, e * e)).length() < 1e-12, "{n}");
    }
}
