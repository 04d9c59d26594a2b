//! Scene: the input of the method — planar polygons with diffuse materials.
//!
//! Each polygon carries a [`Material`] with a diffuse reflectance `rho` (linear RGB, in
//! [0, 1]) and an emitted radiance `Le` in W/(m^2 sr); the emitted exitance used by the
//! radiosity equation is `E = pi * Le`. A polygon's front side is the side from which its
//! vertices run counter-clockwise (right-hand rule normal): only the front side emits and
//! reflects, both sides block light.
//!
//! Polygons are grouped into *surfaces*: edge-connected polygons of one input group with one
//! material and normals within the crease angle. Radiosity is interpolated within a surface
//! and never across surfaces, so walls meeting at a corner keep their own values.

mod builtin;
pub mod generate;
mod surfaces;

pub use builtin::{builtin, builtin_names, cornell_box};

use crate::render::Camera;
use glam::Vec3;
use std::f32::consts::PI;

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
    /// Degenerate (zero-area) faces dropped.
    pub degenerate_dropped: usize,
    /// Non-planar faces split into triangles.
    pub nonplanar_split: usize,
    /// Warnings (high reflectance and the like), also logged.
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
    camera: Option<Camera>,
}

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

    /// Adds a face (counter-clockwise seen from the front) in a named group.
    pub fn face(&mut self, group: &str, vertices: Vec<Vec3>, material: MaterialId) {
        let g = match self.groups.iter().position(|n| n == group) {
            Some(g) => g,
            None => {
                self.groups.push(group.to_string());
                self.groups.len() - 1
            }
        };
        self.faces.push((vertices, material, g as u32));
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
        let Some(g) = self.groups.iter().position(|n| n == group) else {
            return 0;
        };
        let mut count = 0;
        for f in self.faces.iter_mut().filter(|f| f.2 == g as u32) {
            f.1 = material;
            count += 1;
        }
        count
    }

    /// The material of the first face of `group`, if it has any face.
    pub fn group_material(&self, group: &str) -> Option<MaterialId> {
        let g = self.groups.iter().position(|n| n == group)? as u32;
        self.faces.iter().find(|f| f.2 == g).map(|f| f.1)
    }

    /// Adds the faces and materials of `other`, its vertices moved by `place`; with
    /// `two_sided`, every face is also added reversed (back to back). Its camera is kept
    /// where this builder has none.
    pub fn append(&mut self, other: SceneBuilder, place: impl Fn(Vec3) -> Vec3, two_sided: bool) {
        let first = self.materials.len() as MaterialId;
        self.materials.extend(other.materials);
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

    /// Validates materials and faces and groups polygons into surfaces.
    pub fn build(self) -> Result<Scene, SceneError> {
        let mut report = SceneReport {
            input_faces: self.faces.len(),
            ..Default::default()
        };
        for m in &self.materials {
            validate_material(m, &mut report.warnings)?;
        }
        let mut polygons = Vec::new();
        let mut groups = Vec::new();
        for (index, (vertices, material, group)) in self.faces.into_iter().enumerate() {
            let group_name = &self.groups[group as usize];
            let face_error = |message: String| SceneError::Face {
                face: index,
                group: group_name.clone(),
                message,
            };
            if vertices.len() < 3 {
                return Err(face_error(format!("{} vertices (need 3)", vertices.len())));
            }
            if let Some(v) = vertices.iter().find(|v| !v.is_finite()) {
                return Err(face_error(format!("non-finite vertex {v}")));
            }
            if material as usize >= self.materials.len() {
                return Err(face_error(format!("unknown material {material}")));
            }
            for part in split_face(vertices, &mut report) {
                if let Err(message) = check_convex(&part) {
                    return Err(face_error(message));
                }
                polygons.push(Polygon {
                    vertices: part,
                    material,
                    surface: 0,
                });
                groups.push(group);
            }
        }
        if polygons.is_empty() {
            return Err(SceneError::Empty);
        }
        if !polygons
            .iter()
            .any(|p| self.materials[p.material as usize].is_emitter())
        {
            return Err(SceneError::NoEmitter);
        }
        let surfaces = surfaces::assign(&mut polygons, &groups, &self.groups);
        for w in &report.warnings {
            tracing::warn!("{w}");
        }
        Ok(Scene {
            name: self.name,
            materials: self.materials,
            polygons,
            surfaces,
            camera: self.camera,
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

/// Twice the signed area vector of a polygon (Newell's method).
pub fn newell(vertices: &[Vec3]) -> Vec3 {
    let mut n = Vec3::ZERO;
    for (i, a) in vertices.iter().enumerate() {
        let b = vertices[(i + 1) % vertices.len()];
        n += a.cross(b);
    }
    n
}

/// Drops degenerate faces and splits non-planar ones into a triangle fan from the first
/// vertex (the OBJ reading of a warped quad).
fn split_face(vertices: Vec<Vec3>, report: &mut SceneReport) -> Vec<Vec<Vec3>> {
    let vertices = dedup_vertices(vertices);
    let n = newell(&vertices);
    let size = vertices
        .iter()
        .map(|v| (*v - vertices[0]).length())
        .fold(0.0f32, f32::max);
    // Area below (1e-6 * extent)^2 is rounding noise, not geometry.
    if vertices.len() < 3 || n.length() <= 2.0 * (1e-6 * size).powi(2).max(f32::MIN_POSITIVE) {
        report.degenerate_dropped += 1;
        return Vec::new();
    }
    let unit = n.normalize();
    let planar = vertices
        .iter()
        .all(|v| (*v - vertices[0]).dot(unit).abs() <= 1e-5 * size);
    if planar {
        return vec![vertices];
    }
    report.nonplanar_split += 1;
    (1..vertices.len() - 1)
        .map(|k| vec![vertices[0], vertices[k], vertices[k + 1]])
        .filter(|t| newell(t).length() > 0.0)
        .collect()
}

/// Removes consecutive repeated vertices (including last == first).
fn dedup_vertices(mut v: Vec<Vec3>) -> Vec<Vec3> {
    v.dedup();
    while v.len() > 1 && v.first() == v.last() {
        v.pop();
    }
    v
}

fn check_convex(vertices: &[Vec3]) -> Result<(), String> {
    if vertices.len() == 3 {
        return Ok(());
    }
    let n = newell(vertices);
    for i in 0..vertices.len() {
        let a = vertices[i];
        let b = vertices[(i + 1) % vertices.len()];
        let c = vertices[(i + 2) % vertices.len()];
        if (b - a).cross(c - b).dot(n) < -1e-9 * n.length_squared() {
            return Err(format!(
                "non-convex polygon with {} vertices (not supported: split it into convex parts)",
                vertices.len()
            ));
        }
    }
    Ok(())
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
    fn rejects_nonconvex() {
        let mut b = SceneBuilder::new("t");
        let m = b.material(white());
        let v = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (1.0, 0.5), (0.0, 2.0)];
        b.face(
            "g",
            v.iter().map(|&(x, y)| Vec3::new(x, y, 0.0)).collect(),
            m,
        );
        assert!(b.build().unwrap_err().to_string().contains("non-convex"));
    }
}
