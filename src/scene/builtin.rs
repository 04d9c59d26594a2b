//! Built-in scenes, shared by tests, examples, benchmarks and the command line.

use super::{Scene, SceneError};
use crate::render::Camera;
use std::path::Path;

const CORNELL_OBJ: &str = include_str!("cornell_box.obj");
const CORNELL_MTL: &str = include_str!("cornell_box.mtl");

/// Names accepted by [`builtin`]: `room-N` takes a triangle count, with `k` or `M`.
pub fn builtin_names() -> &'static [&'static str] {
    &["cornell-box", "room", "room-N"]
}

/// A built-in scene by name.
pub fn builtin(name: &str) -> Result<Scene, SceneError> {
    if name == "cornell-box" {
        return Ok(cornell_box());
    }
    match super::generate::parse_room(name) {
        Some(triangles) => Ok(super::generate::room(triangles)),
        None => Err(SceneError::UnknownBuiltin(name.to_string())),
    }
}

/// The Cornell box: the standard Cornell data geometry in metres, light 0.1 mm below the
/// ceiling, with its camera (eye (0.278, 0.273, -0.8), vertical field of view 39.31 degrees).
pub fn cornell_box() -> Scene {
    let mut scene =
        crate::io::obj::parse_bytes(Path::new("cornell_box.obj"), CORNELL_OBJ.as_bytes(), |_| {
            Some(CORNELL_MTL.as_bytes().to_vec())
        })
        .expect("the built-in Cornell box is valid");
    scene.name = "cornell-box".into();
    scene.camera = Some(Camera::cornell_box());
    scene
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cornell_box_has_the_standard_geometry() {
        let s = cornell_box();
        // 16 quads; the warped red wall is split into two triangles.
        assert_eq!(s.polygons.len(), 17);
        assert_eq!(s.report.nonplanar_split, 1);
        // Five walls, ten block faces, the light: the red wall's halves stay one surface.
        assert_eq!(s.surfaces.len(), 16);
        let light = s.materials.iter().find(|m| m.name == "light").unwrap();
        assert_eq!(light.emission, [17.0, 12.0, 4.0]);
        let floor = &s.polygons[0];
        assert!((floor.area() - 0.5528 * 0.5592).abs() < 2e-3);
        assert!((floor.normal() - glam::Vec3::Y).length() < 1e-3);
    }
}
