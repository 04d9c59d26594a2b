//! What a scene holds and what solving it would take, without solving it: polygons,
//! surfaces, materials and emitters, the emitted power `Phi = sum_emitters pi Le A`, the
//! total area and bounding box, and, per quality preset, the solver `auto` would pick and
//! the memory it would need.

use crate::memory;
use crate::mesh;
use crate::pipeline::{self, Overrides, Quality, Settings};
use crate::scene::{Scene, SceneReport};
use crate::solve::Method;
use std::fmt;

/// Scenes wider than this, in metres, are probably not in metres.
const LARGE_SCENE_M: f32 = 500.0;
/// Scenes narrower than this, in metres, are probably not in metres.
const SMALL_SCENE_M: f32 = 0.01;

/// A description of a scene.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SceneInfo {
    /// Scene name.
    pub name: String,
    /// Input polygons after cleaning.
    pub polygons: usize,
    /// Triangles, counting an n-gon as n - 2.
    pub triangles: usize,
    /// Surfaces (radiosity is interpolated within one, never across).
    pub surfaces: usize,
    /// Materials with their use.
    pub materials: Vec<MaterialUse>,
    /// Polygons that emit.
    pub emitting_polygons: usize,
    /// Emitted power per channel, W.
    pub emitted_power: [f64; 3],
    /// Total area, m^2.
    pub area: f64,
    /// Smallest corner of the bounding box, m.
    pub bounds_min: [f32; 3],
    /// Largest corner of the bounding box, m.
    pub bounds_max: [f32; 3],
    /// What reading and cleaning the input did.
    pub input: SceneReport,
    /// What solving would take, per preset, with the given changes applied.
    pub presets: Vec<PresetCost>,
    /// Memory the run may use, bytes.
    pub memory_limit: u64,
    /// Things worth a look before solving.
    pub warnings: Vec<String>,
}

/// A material and how much of the scene it covers.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MaterialUse {
    /// Name.
    pub name: String,
    /// Diffuse reflectance, linear RGB.
    pub reflectance: [f32; 3],
    /// Emitted radiance, W/(m^2 sr).
    pub emission: [f32; 3],
    /// Polygons with this material.
    pub polygons: usize,
    /// Their area, m^2.
    pub area: f64,
}

/// What one preset would cost on the scene.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PresetCost {
    /// Preset.
    pub quality: Quality,
    /// Solver that would run.
    pub method: Method,
    /// Elements (dense) or display elements (hierarchical), about.
    pub elements: usize,
    /// The hierarchical solver's link tolerance; `None` for a dense solver.
    pub link_tolerance: Option<f64>,
    /// Estimated bytes.
    pub bytes: u64,
    /// Whether that fits under the memory limit.
    pub fits: bool,
}

/// Describes `scene` as it would be solved with `overrides` on each preset.
pub fn describe(scene: &Scene, overrides: &Overrides) -> SceneInfo {
    let mut materials: Vec<MaterialUse> = scene
        .materials
        .iter()
        .map(|m| MaterialUse {
            name: m.name.clone(),
            reflectance: m.reflectance,
            emission: m.emission,
            polygons: 0,
            area: 0.0,
        })
        .collect();
    let (mut emitting, mut power) = (0, [0.0f64; 3]);
    for p in &scene.polygons {
        let area = p.area() as f64;
        let m = &mut materials[p.material as usize];
        m.polygons += 1;
        m.area += area;
        let e = scene.materials[p.material as usize].exitance();
        if scene.materials[p.material as usize].is_emitter() {
            emitting += 1;
            for c in 0..3 {
                power[c] += e[c] as f64 * area;
            }
        }
    }
    let (lo, hi) = scene.bounds();
    let size = (hi - lo).max_element();
    let mut warnings = scene.report.warnings.clone();
    if size > LARGE_SCENE_M {
        warnings.push(format!(
            "the scene is {size:.0} m across: if its units are millimetres, scale it by 0.001 (scale = 0.001 in a scene file)"
        ));
    } else if size < SMALL_SCENE_M {
        warnings.push(format!(
            "the scene is {size:.2e} m across: check its units (scale in a scene file)"
        ));
    }
    let limit = overrides.memory_limit.unwrap_or_else(memory::default_limit);
    let presets = [
        Quality::Preview,
        Quality::Default,
        Quality::High,
        Quality::Reference,
    ]
    .into_iter()
    .map(|quality| {
        let settings = Overrides {
            quality: Some(quality),
            ..Default::default()
        }
        .then(overrides)
        .settings();
        cost(scene, quality, &settings, limit)
    })
    .collect();
    SceneInfo {
        name: scene.name.clone(),
        polygons: scene.polygons.len(),
        triangles: scene.polygons.iter().map(|p| p.vertices.len() - 2).sum(),
        surfaces: scene.surfaces.len(),
        materials,
        emitting_polygons: emitting,
        emitted_power: power,
        area: scene.total_area(),
        bounds_min: lo.into(),
        bounds_max: hi.into(),
        input: scene.report.clone(),
        presets,
        memory_limit: limit,
        warnings,
    }
}

/// The estimate for one preset. Meshing is not run, only planned (the element count of
/// the polygons whole, contact footprints not cut out).
fn cost(scene: &Scene, quality: Quality, settings: &Settings, limit: u64) -> PresetCost {
    let method = settings.solver.method.resolve(settings.basis);
    let elements = match mesh::Domain::whole(scene).plan(settings.resolution) {
        Ok((_, count)) => count,
        Err(_) => scene.polygons.len(),
    };
    let bytes = if method == Method::Hierarchical {
        pipeline::estimate_hierarchical_bytes(scene, elements, settings.hierarchy.link_tolerance)
    } else {
        pipeline::estimate_bytes(elements, method)
    };
    PresetCost {
        quality,
        method,
        elements,
        link_tolerance: (method == Method::Hierarchical)
            .then_some(settings.hierarchy.link_tolerance),
        bytes,
        fits: bytes <= limit,
    }
}

impl fmt::Display for SceneInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [x0, y0, z0] = self.bounds_min;
        let [x1, y1, z1] = self.bounds_max;
        writeln!(f, "scene        {}", self.name)?;
        writeln!(
            f,
            "polygons     {} ({} triangles) in {} surfaces",
            self.polygons, self.triangles, self.surfaces
        )?;
        writeln!(f, "area         {:.4} m^2", self.area)?;
        writeln!(
            f,
            "bounds       ({x0:.3}, {y0:.3}, {z0:.3}) to ({x1:.3}, {y1:.3}, {z1:.3}) m: {:.3} x {:.3} x {:.3} m",
            x1 - x0,
            y1 - y0,
            z1 - z0
        )?;
        let p = self.emitted_power;
        writeln!(
            f,
            "emitters     {} polygons, {:.4} {:.4} {:.4} W emitted (RGB)",
            self.emitting_polygons, p[0], p[1], p[2]
        )?;
        writeln!(f, "materials    {}", self.materials.len())?;
        for m in &self.materials {
            let [r, g, b] = m.reflectance;
            write!(
                f,
                "  {:<24} rho {r:.3} {g:.3} {b:.3}  {:>8} polygons {:>10.4} m^2",
                m.name, m.polygons, m.area
            )?;
            if m.emission.iter().any(|&e| e > 0.0) {
                let [r, g, b] = m.emission;
                write!(f, "  emits {r:.4} {g:.4} {b:.4} W/(m^2 sr)")?;
            }
            writeln!(f)?;
        }
        let i = &self.input;
        writeln!(
            f,
            "input        {} faces read, {} degenerate dropped, {} non-planar split",
            i.input_faces, i.degenerate_dropped, i.nonplanar_split
        )?;
        writeln!(f, "memory       limit {}", memory::human(self.memory_limit))?;
        for c in &self.presets {
            let method = match c.link_tolerance {
                Some(t) => format!("{}, link tolerance {t:.1e}", c.method),
                None => c.method.to_string(),
            };
            writeln!(
                f,
                "  {:<10} {:<36} about {:>9} elements {:>11}{}",
                format!("{:?}", c.quality).to_lowercase(),
                method,
                c.elements,
                memory::human(c.bytes),
                if c.fits { "" } else { "  (over the limit)" }
            )?;
        }
        for w in &self.warnings {
            writeln!(f, "warning: {w}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cornell_box_is_described_in_its_own_numbers() {
        let scene = crate::scene::cornell_box();
        let info = describe(&scene, &Overrides::default());
        assert_eq!(info.polygons, scene.polygons.len());
        assert_eq!(info.surfaces, scene.surfaces.len());
        // The light: 0.13 x 0.105 m, radiance Le, emitting pi Le A.
        let light = scene.materials.iter().find(|m| m.is_emitter()).unwrap();
        let expected = std::f64::consts::PI * light.emission[0] as f64 * 0.13 * 0.105;
        assert!(
            (info.emitted_power[0] / expected - 1.0).abs() < 1e-2,
            "{info:?}"
        );
        let used: f64 = info.materials.iter().map(|m| m.area).sum();
        assert!((used - info.area).abs() < 1e-9 * info.area);
        assert!(info.warnings.is_empty(), "{:?}", info.warnings);
        // Constant elements: the hierarchy, whose estimate grows with the polygons.
        let default = &info.presets[1];
        assert_eq!(default.method, Method::Hierarchical);
        // The planned count: the element size closest to 2,000 elements.
        assert!(default.elements.abs_diff(2000) < 40, "{default:?}");
        assert_eq!(
            default.bytes,
            pipeline::estimate_hierarchical_bytes(&scene, default.elements, 3e-3)
        );
        assert_eq!(default.link_tolerance, Some(3e-3));
        let text = info.to_string();
        assert!(
            text.contains("cornell-box") && text.contains("hierarchical, link tolerance 3.0e-3"),
            "{text}"
        );
    }

    #[test]
    fn millimetre_scenes_are_flagged() {
        let (mut b, m) = crate::scene::unit_square_builder();
        b.face(
            "big",
            vec![
                glam::Vec3::new(0.0, 0.0, 0.0),
                glam::Vec3::new(2000.0, 0.0, 0.0),
                glam::Vec3::new(2000.0, 0.0, 2000.0),
            ],
            m,
        );
        let info = describe(&b.build().unwrap(), &Overrides::default());
        assert!(
            info.warnings.iter().any(|w| w.contains("millimetres")),
            "{:?}",
            info.warnings
        );
    }
}
