//! Random furnaces: scenes of any shape with an exact answer. A closed room holds boxes that
//! float, stand on the floor or cross one another and the floor; every surface emits the
//! same exitance `E` and reflects the same `rho`. What a point sees of the room is closed,
//! so the kernel integrates to one over it whatever the boxes hide, and
//!
//! ```text
//! B(x) = E + rho * integral F(x, y) B(y) dy = E / (1 - rho)
//! ```
//!
//! at every point that sees into the room. Any departure is what a solver makes of
//! occlusion, contacts and narrow gaps, amplified by `rho / (1 - rho)`: a point that misses
//! a share `d` of its hemisphere reads `rho d / (1 - rho)` low.

use super::{Material, Scene, SceneBuilder};
use crate::form_factor::sample::Rng;
use crate::reconstruct::LitMesh;
use glam::{DVec3, Vec3};

/// Where the boxes of a furnace are put.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// Clear of the room's faces and of one another: occlusion and gaps only.
    Floating,
    /// Standing on the floor, clear of the walls and of one another: contact lines.
    Standing,
    /// Anywhere inside the walls, crossing one another and sunk into the floor or not.
    Crossing,
}

/// A box turned by `angle` radians about the vertical through its centre.
#[derive(Clone, Copy, Debug)]
struct Solid {
    centre: DVec3,
    half: DVec3,
    angle: f64,
}

impl Solid {
    /// Signed distance from `p` to the box: negative inside.
    fn distance(&self, p: DVec3) -> f64 {
        let d = p - self.centre;
        let (s, c) = self.angle.sin_cos();
        let local = DVec3::new(c * d.x - s * d.z, d.y, s * d.x + c * d.z);
        let q = local.abs() - self.half;
        let outside = q.max(DVec3::ZERO).length();
        if outside > 0.0 {
            outside
        } else {
            q.max_element()
        }
    }

    /// The corner `(i, j, k)` of the box, each 0 (low) or 1 (high) along its own axes.
    fn corner(&self, i: usize, j: usize, k: usize) -> Vec3 {
        let sign = |n: usize| if n == 0 { -1.0 } else { 1.0 };
        let (x, y, z) = (
            sign(i) * self.half.x,
            sign(j) * self.half.y,
            sign(k) * self.half.z,
        );
        let (s, c) = self.angle.sin_cos();
        (self.centre + DVec3::new(c * x + s * z, y, -s * x + c * z)).as_vec3()
    }

    /// Radius of the box's footprint.
    fn reach(&self) -> f64 {
        self.half.x.hypot(self.half.z)
    }
}

/// A random furnace and what it takes to score a solution of it.
#[derive(Clone, Debug)]
pub struct Furnace {
    /// The scene: one material, group `room` and groups `box1`, `box2`, ...
    pub scene: Scene,
    /// Reflectance of every surface, all channels.
    pub rho: f64,
    /// Exact radiosity at every point that sees into the room, W/m^2.
    pub exact: f64,
    /// The room spans `[0, size]` on each axis, m.
    size: DVec3,
    solids: Vec<Solid>,
}

pub use super::zoo::ErrorStats;

/// A lit mesh of a furnace, scored: every vertex that sees into the room, and those of
/// them farther than [`CLEARANCE`] from any other solid (the room's faces, the boxes).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FurnaceErrors {
    /// Every vertex that sees into the room.
    pub all: ErrorStats,
    /// Vertices clear of contacts and gaps.
    pub clear: ErrorStats,
}

/// Distance from any other solid beyond which a vertex is clear, as a share of the room's
/// shortest side.
pub const CLEARANCE: f64 = 0.02;

/// Most boxes in a furnace.
const MAX_BOXES: usize = 5;

/// The furnace of `seed` with boxes laid out as `layout`. Rooms are 1 to 4 m on each side,
/// boxes 5 to 50 % of the room on each axis, a third of them turned; `rho` lies in
/// [0.2, 0.8] and every surface emits a radiance of 1 W/(m^2 sr).
pub fn furnace(seed: u64, layout: Layout) -> Furnace {
    let mut rng = Rng::for_pair(seed, 0x5EED, layout as u64);
    let mut uniform = |lo: f64, hi: f64| lo + (hi - lo) * rng.next_f64();
    // As the scene stores it, so that the exact value is the scene's own.
    let rho = uniform(0.2, 0.8) as f32 as f64;
    let size = DVec3::new(uniform(1.0, 4.0), uniform(1.0, 4.0), uniform(1.0, 4.0));
    let count = 1 + (uniform(0.0, MAX_BOXES as f64) as usize).min(MAX_BOXES - 1);
    let gap = 0.01 * size.min_element();
    let mut solids: Vec<Solid> = Vec::new();
    // Layouts that keep the boxes apart give up on a box after a few tries.
    for _ in 0..count * 8 {
        if solids.len() == count {
            break;
        }
        let half = DVec3::new(
            uniform(0.025, 0.25) * size.x,
            uniform(0.025, 0.25) * size.y,
            uniform(0.025, 0.25) * size.z,
        );
        let angle = if uniform(0.0, 3.0) < 1.0 {
            uniform(0.0, std::f64::consts::FRAC_PI_2)
        } else {
            0.0
        };
        let reach = half.x.hypot(half.z) + gap;
        if 2.0 * reach >= size.x.min(size.z) || 2.0 * (half.y + gap) >= size.y {
            continue;
        }
        let (x, z) = (
            uniform(reach, size.x - reach),
            uniform(reach, size.z - reach),
        );
        let y = match layout {
            Layout::Floating => uniform(half.y + gap, size.y - half.y - gap),
            Layout::Standing => half.y,
            // Half stand, a fifth of the rest sink into the floor, the others float.
            Layout::Crossing => match uniform(0.0, 1.0) {
                u if u < 0.5 => half.y,
                u if u < 0.6 => half.y * uniform(0.4, 1.0),
                _ => uniform(half.y + gap, size.y - half.y - gap),
            },
        };
        let solid = Solid {
            centre: DVec3::new(x, y, z),
            half,
            angle,
        };
        let apart = |o: &Solid| {
            let d = (solid.centre - o.centre).with_y(0.0).length();
            d > solid.reach() + o.reach() + gap
        };
        if layout == Layout::Crossing || solids.iter().all(apart) {
            solids.push(solid);
        }
    }

    let mut b = SceneBuilder::new(format!("furnace-{seed}"));
    let material = b.material(Material {
        name: "furnace".into(),
        reflectance: [rho as f32; 3],
        emission: [1.0; 3],
    });
    let room = Solid {
        centre: size / 2.0,
        half: size / 2.0,
        angle: 0.0,
    };
    add_box(&mut b, "room", &room, true, material);
    for (k, solid) in solids.iter().enumerate() {
        add_box(&mut b, &format!("box{}", k + 1), solid, false, material);
    }
    Furnace {
        scene: b.build().expect("a generated furnace is valid"),
        rho,
        exact: std::f64::consts::PI / (1.0 - rho),
        size,
        solids,
    }
}

/// The six faces of `solid`, counter-clockwise seen from outside, or from inside when
/// `inward`.
fn add_box(b: &mut SceneBuilder, group: &str, solid: &Solid, inward: bool, material: u32) {
    let c = |i, j, k| solid.corner(i, j, k);
    let faces = [
        [c(0, 0, 0), c(0, 0, 1), c(0, 1, 1), c(0, 1, 0)], // -x
        [c(1, 0, 0), c(1, 1, 0), c(1, 1, 1), c(1, 0, 1)], // +x
        [c(0, 0, 0), c(1, 0, 0), c(1, 0, 1), c(0, 0, 1)], // -y
        [c(0, 1, 0), c(0, 1, 1), c(1, 1, 1), c(1, 1, 0)], // +y
        [c(0, 0, 0), c(0, 1, 0), c(1, 1, 0), c(1, 0, 0)], // -z
        [c(0, 0, 1), c(1, 0, 1), c(1, 1, 1), c(0, 1, 1)], // +z
    ];
    for mut f in faces {
        if inward {
            f.reverse();
        }
        b.face(group, f.to_vec(), material);
    }
}

impl Furnace {
    /// Signed distance from `p` to the room's faces: positive inside the room.
    fn inside_room(&self, p: DVec3) -> f64 {
        p.min(self.size - p).min_element()
    }

    /// Whether a point just off a surface at `p` on its front side (`n`) sees into the
    /// room: inside the room and inside no box.
    fn sees_room(&self, p: DVec3, n: DVec3) -> bool {
        let q = p + self.offset() * n;
        self.inside_room(q) > 0.0 && self.solids.iter().all(|s| s.distance(q) > 0.0)
    }

    /// How far off a surface [`Furnace::sees_room`] looks, m: well above the rounding of
    /// f32 positions and well below any box.
    fn offset(&self) -> f64 {
        3e-4 * self.size.max_element()
    }

    /// Distance from `p` (on a surface facing `n`) to the nearest solid other than its own
    /// surface's: a solid is `p`'s own when `p` lies on it and moving off along `n` moves
    /// straight away from it.
    fn clearance(&self, p: DVec3, n: DVec3) -> f64 {
        let (eps, q) = (self.offset() / 3.0, p + self.offset() * n);
        let own = |d: f64, dq: f64| d.abs() < eps && dq > self.offset() - eps;
        let room = self.inside_room(p);
        let mut nearest = if own(room, self.inside_room(q)) {
            f64::INFINITY
        } else {
            room
        };
        for s in &self.solids {
            let d = s.distance(p);
            if !own(d, s.distance(q)) {
                nearest = nearest.min(d);
            }
        }
        nearest
    }

    /// Relative errors of the lit mesh's vertices against [`Furnace::exact`].
    pub fn errors(&self, lit: &LitMesh) -> FurnaceErrors {
        let clear_beyond = CLEARANCE * self.size.min_element();
        let (mut all, mut clear) = (Vec::new(), Vec::new());
        for ((p, n), b) in lit.positions.iter().zip(&lit.normals).zip(&lit.radiosity) {
            let (pd, nd) = (p.as_dvec3(), n.as_dvec3());
            if !self.sees_room(pd, nd) {
                continue;
            }
            let error = b
                .iter()
                .map(|&c| (c as f64 - self.exact) / self.exact)
                .fold(0.0, |m: f64, e| if e.abs() > m.abs() { e } else { m });
            all.push((error, *p));
            if self.clearance(pd, nd) > clear_beyond {
                clear.push((error, *p));
            }
        }
        FurnaceErrors {
            all: ErrorStats::of(&all),
            clear: ErrorStats::of(&clear),
        }
    }

    /// Number of boxes.
    pub fn boxes(&self) -> usize {
        self.solids.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn furnaces_are_closed_solids_inside_a_closed_room() {
        for layout in [Layout::Floating, Layout::Standing, Layout::Crossing] {
            for seed in 0..20 {
                let f = furnace(seed, layout);
                assert!(f.boxes() >= 1, "{layout:?} {seed}");
                assert!((0.2..=0.8).contains(&f.rho));
                // Each box and the room are closed: their area vectors cancel.
                let groups = std::iter::once("room".to_string())
                    .chain((1..=f.boxes()).map(|k| format!("box{k}")));
                for group in groups {
                    let scene = &f.scene;
                    let polygons = scene.polygons.iter();
                    let mine =
                        polygons.filter(|p| scene.surfaces[p.surface as usize].name == group);
                    let (sum, area) = mine.fold((Vec3::ZERO, 0.0), |(s, a), p| {
                        (s + p.area_vector(), a + p.area())
                    });
                    assert!(area > 0.0, "{layout:?} {seed}: no {group}");
                    assert!(sum.length() < 1e-5 * area, "{layout:?} {seed}: {sum}");
                }
                for s in &f.solids {
                    let (lo, hi) = (s.centre.y - s.half.y, s.centre.y + s.half.y);
                    assert!(hi < f.size.y, "{layout:?} {seed}: box above the ceiling");
                    match layout {
                        Layout::Floating => assert!(lo > 0.0),
                        Layout::Standing => assert!(lo.abs() < 1e-12),
                        Layout::Crossing => assert!(lo <= 1e-12 || lo > 0.0),
                    }
                    assert!(s.centre.x - s.reach() > 0.0 && s.centre.x + s.reach() < f.size.x);
                    assert!(s.centre.z - s.reach() > 0.0 && s.centre.z + s.reach() < f.size.z);
                }
            }
        }
    }

    #[test]
    fn points_are_told_apart_by_what_they_see() {
        let f = furnace(3, Layout::Standing);
        let s = f.solids[0];
        let top = s.centre + DVec3::Y * s.half.y;
        // The top of a box sees the room; the floor under the box does not.
        assert!(f.sees_room(top, DVec3::Y));
        assert!(!f.sees_room(s.centre.with_y(0.0), DVec3::Y));
        // The floor 4 mm from the middle of a side sees the room and is 4 mm clear (the
        // boxes stand at least 1 cm apart).
        let (sin, cos) = s.angle.sin_cos();
        let side = DVec3::new(cos, 0.0, -sin);
        let beside = s.centre.with_y(0.0) + side * (s.half.x + 0.004);
        assert!(f.sees_room(beside, DVec3::Y));
        let clearance = f.clearance(beside, DVec3::Y);
        assert!((clearance - 0.004).abs() < 1e-9, "{clearance}");
        // The top's own box does not count.
        assert!(f.clearance(top, DVec3::Y) > 0.0);
        // A lit mesh reading the exact value everywhere scores zero.
        let lit = LitMesh {
            positions: vec![top.as_vec3(), beside.as_vec3()],
            normals: vec![Vec3::Y; 2],
            radiosity: vec![[f.exact as f32; 3]; 2],
            triangles: vec![],
        };
        let e = f.errors(&lit);
        assert_eq!(e.all.vertices, 2);
        assert!(e.all.rms < 1e-6 && e.all.max.abs() < 1e-6);
    }
}
