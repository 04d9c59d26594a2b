//! Procedural scenes that scale: a furnished room of about `N` input triangles, for tests,
//! benchmarks and the command line (`room-10k`, `room-1M`).
//!
//! The room has white walls, a grey floor and a grid of ceiling lights; tables (boxes for
//! the top and the legs) stand in a grid on the floor, and each carries four tessellated
//! spheres whose triangles make up the budget. The room grows with the number of tables so
//! that the density of objects, and so the kind of lighting problem, stays the same at
//! every size.

use super::{Material, Scene, SceneBuilder};
use crate::render::Camera;
use glam::Vec3;

/// Triangles per sphere: enough for small scenes, and spheres of this size at large ones.
const SPHERE_TRIANGLES: usize = 2000;

/// Spheres per table.
const SPHERES_PER_TABLE: usize = 4;

/// Distance between table centres, m.
const TABLE_PITCH: f32 = 2.0;

/// Room height, m.
const HEIGHT: f32 = 3.0;

/// A furnished room of about `triangles` input triangles (at least one table).
pub fn room(triangles: usize) -> Scene {
    let per_sphere = SPHERE_TRIANGLES.min((triangles / SPHERES_PER_TABLE).max(40));
    let spheres = (triangles / per_sphere).max(SPHERES_PER_TABLE);
    let tables = spheres.div_ceil(SPHERES_PER_TABLE);
    let columns = (tables as f64).sqrt().ceil() as usize;
    let rows = tables.div_ceil(columns);
    let (width, depth) = (columns as f32 * TABLE_PITCH, rows as f32 * TABLE_PITCH);
    let mut b = SceneBuilder::new(format!("room-{triangles}"));
    let material = |b: &mut SceneBuilder, name: &str, rho: [f32; 3], le: f32| {
        b.material(Material {
            name: name.into(),
            reflectance: rho,
            emission: [le; 3],
        })
    };
    let wall = material(&mut b, "wall", [0.7, 0.7, 0.68], 0.0);
    let floor = material(&mut b, "floor", [0.45, 0.42, 0.4], 0.0);
    let wood = material(&mut b, "wood", [0.55, 0.38, 0.22], 0.0);
    let light = material(&mut b, "light", [0.8; 3], 8.0);
    let colours = [
        [0.75, 0.2, 0.15],
        [0.2, 0.6, 0.25],
        [0.2, 0.3, 0.7],
        [0.8, 0.75, 0.3],
    ];
    let paints: Vec<u32> = colours
        .iter()
        .enumerate()
        .map(|(k, &c)| material(&mut b, &format!("paint{k}"), c, 0.0))
        .collect();

    // The room, seen from inside: floor y = 0 up, ceiling down, walls inward.
    let (w, h, d) = (width, HEIGHT, depth);
    let p = Vec3::new;
    b.face(
        "floor",
        vec![p(0., 0., 0.), p(0., 0., d), p(w, 0., d), p(w, 0., 0.)],
        floor,
    );
    b.face(
        "ceiling",
        vec![p(0., h, 0.), p(w, h, 0.), p(w, h, d), p(0., h, d)],
        wall,
    );
    b.face(
        "walls",
        vec![p(0., 0., 0.), p(w, 0., 0.), p(w, h, 0.), p(0., h, 0.)],
        wall,
    );
    b.face(
        "walls",
        vec![p(0., 0., d), p(0., h, d), p(w, h, d), p(w, 0., d)],
        wall,
    );
    b.face(
        "walls",
        vec![p(0., 0., 0.), p(0., h, 0.), p(0., h, d), p(0., 0., d)],
        wall,
    );
    b.face(
        "walls",
        vec![p(w, 0., 0.), p(w, 0., d), p(w, h, d), p(w, h, 0.)],
        wall,
    );

    let mut sphere = 0;
    for t in 0..tables {
        let centre = Vec3::new(
            (t % columns) as f32 * TABLE_PITCH + TABLE_PITCH / 2.0,
            0.0,
            (t / columns) as f32 * TABLE_PITCH + TABLE_PITCH / 2.0,
        );
        // A light panel above every table, a hair below the ceiling, facing down.
        let (lx, lz) = (0.3, 0.3);
        let c = centre + Vec3::Y * (h - 1e-3);
        b.face(
            "lights",
            vec![
                c + p(-lx, 0., -lz),
                c + p(lx, 0., -lz),
                c + p(lx, 0., lz),
                c + p(-lx, 0., lz),
            ],
            light,
        );
        // Table: top slab and four legs.
        let top = 0.75;
        add_box(
            &mut b,
            "tables",
            centre + p(-0.6, top - 0.05, -0.4),
            centre + p(0.6, top, 0.4),
            wood,
        );
        for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let leg = centre + p(0.5 * sx, 0.0, 0.3 * sz);
            add_box(
                &mut b,
                "tables",
                leg + p(-0.04, 0., -0.04),
                leg + p(0.04, top - 0.05, 0.04),
                wood,
            );
        }
        for k in 0..SPHERES_PER_TABLE {
            if sphere == spheres {
                break;
            }
            let offset = p(
                -0.36 + 0.24 * k as f32,
                top + 0.12,
                0.1 * (k % 2) as f32 - 0.05,
            );
            add_sphere(
                &mut b,
                centre + offset,
                0.1,
                per_sphere,
                paints[sphere % paints.len()],
            );
            sphere += 1;
        }
    }
    b.camera(Camera {
        eye: p(0.3, 1.7, 0.3),
        target: p(w / 2.0, 0.6, d / 2.0),
        up: Vec3::Y,
        vfov_deg: 60.0,
        width: 512,
        height: 512,
    });
    b.build().expect("the generated room is valid")
}

/// Parses `room` (10k triangles) or `room-N` with an optional `k` or `M` suffix.
pub fn parse_room(name: &str) -> Option<usize> {
    if name == "room" {
        return Some(10_000);
    }
    let n = name.strip_prefix("room-")?;
    let (digits, scale) = match n.as_bytes().last()? {
        b'k' | b'K' => (&n[..n.len() - 1], 1_000),
        b'm' | b'M' => (&n[..n.len() - 1], 1_000_000),
        _ => (n, 1),
    };
    let value: usize = digits.parse().ok()?;
    value
        .checked_mul(scale)
        .filter(|&v| (1..=50_000_000).contains(&v))
}

/// An axis-aligned box with outward faces, open at the bottom when it stands on y = 0.
fn add_box(b: &mut SceneBuilder, group: &str, lo: Vec3, hi: Vec3, material: u32) {
    let c = |x: usize, y: usize, z: usize| {
        Vec3::new(
            if x == 0 { lo.x } else { hi.x },
            if y == 0 { lo.y } else { hi.y },
            if z == 0 { lo.z } else { hi.z },
        )
    };
    let mut faces = vec![
        [c(0, 1, 0), c(0, 1, 1), c(1, 1, 1), c(1, 1, 0)], // top
        [c(0, 0, 0), c(0, 1, 0), c(1, 1, 0), c(1, 0, 0)], // -z
        [c(0, 0, 1), c(1, 0, 1), c(1, 1, 1), c(0, 1, 1)], // +z
        [c(0, 0, 0), c(0, 0, 1), c(0, 1, 1), c(0, 1, 0)], // -x
        [c(1, 0, 0), c(1, 1, 0), c(1, 1, 1), c(1, 0, 1)], // +x
    ];
    if lo.y > 0.0 {
        faces.push([c(0, 0, 0), c(1, 0, 0), c(1, 0, 1), c(0, 0, 1)]); // bottom
    }
    for f in faces {
        b.face(group, f.to_vec(), material);
    }
}

/// A UV sphere of about `triangles` triangles, counter-clockwise seen from outside, in the
/// group `objects`.
pub fn add_sphere(
    b: &mut SceneBuilder,
    centre: Vec3,
    radius: f32,
    triangles: usize,
    material: u32,
) {
    // 2 * segments * (rings - 1) triangles with segments = 2 * rings.
    let rings = (((triangles as f64) / 4.0).sqrt().round() as usize).max(3);
    let segments = 2 * rings;
    let at = |i: usize, j: usize| {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        let phi = std::f32::consts::TAU * (j % segments) as f32 / segments as f32;
        centre
            + radius
                * Vec3::new(
                    theta.sin() * phi.cos(),
                    theta.cos(),
                    theta.sin() * phi.sin(),
                )
    };
    for i in 0..rings {
        for j in 0..segments {
            let (a, bb, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            if i > 0 {
                b.face("objects", vec![a, d, c], material);
            }
            if i + 1 < rings {
                b.face("objects", vec![a, c, bb], material);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rooms_have_about_the_asked_triangles_and_face_inward() {
        for target in [1_000, 20_000] {
            let scene = room(target);
            let triangles: usize = scene.polygons.iter().map(|p| p.vertices.len() - 2).sum();
            let ratio = triangles as f64 / target as f64;
            assert!((0.8..1.3).contains(&ratio), "{triangles} for {target}");
            assert!(scene.materials.iter().any(|m| m.is_emitter()));
            // The spheres are closed: their area vectors cancel.
            let paint = |p: &&crate::scene::Polygon| scene.material_of(p).name.starts_with("paint");
            let sum: Vec3 = scene
                .polygons
                .iter()
                .filter(paint)
                .map(|p| p.area_vector())
                .sum();
            let area: f32 = scene.polygons.iter().filter(paint).map(|p| p.area()).sum();
            assert!(sum.length() < 1e-3 * area, "{sum} over {area}");
            // The floor faces up, into the room.
            assert!(scene.polygons[0].normal().y > 0.99);
            // Faces point out of their objects: by the divergence theorem, the enclosed
            // volume `sum A (n . x) / 3` is positive and equals the boxes' volume (legs are
            // open at the floor, y = 0, where the missing face would add nothing).
            let volume = |group: &str| -> f32 {
                scene
                    .polygons
                    .iter()
                    .filter(|p| scene.surfaces[p.surface as usize].name == group)
                    .map(|p| p.area_vector().dot(p.vertices[0]) / 6.0)
                    .sum()
            };
            let lights = scene
                .polygons
                .iter()
                .filter(|p| scene.material_of(p).is_emitter())
                .count();
            let per_table = 1.2 * 0.8 * 0.05 + 4.0 * 0.08 * 0.08 * 0.7;
            let v = volume("tables");
            assert!(
                (v / (lights as f32 * per_table) - 1.0).abs() < 1e-3,
                "{v} m^3 of tables for {lights} lights"
            );
            let per_sphere = SPHERE_TRIANGLES.min(target / SPHERES_PER_TABLE);
            let spheres = (target / per_sphere).max(SPHERES_PER_TABLE);
            let ball = 4.0 / 3.0 * std::f32::consts::PI * 0.1f32.powi(3);
            let v = volume("objects") / (spheres as f32 * ball);
            assert!((0.9..1.0).contains(&v), "spheres hold {v} of their volume");
        }
        assert_eq!(parse_room("room-1M"), Some(1_000_000));
        assert_eq!(parse_room("room-250k"), Some(250_000));
        assert_eq!(parse_room("room"), Some(10_000));
        assert_eq!(parse_room("room-x"), None);
        assert_eq!(parse_room("room-0"), None);
    }
}
