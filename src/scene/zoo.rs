//! A zoo of closed scenes with exact answers, of every kind of geometry: curved enclosures
//! seen from inside, curved and flat solids seen from outside (floating, standing, touching,
//! crossing), thin slabs, concave rooms and partitions, slivers and T-junctions, and
//! irregular meshes as scanners and modelling tools make them.
//!
//! Every case is closed, and every surface `g` reflects `rho_g` and emits
//! `E_g = c (1 - rho_g)`. A point that sees into the scene sees nothing but its surfaces, so
//! the kernel integrates to one over what it sees and `B = c` satisfies
//!
//! ```text
//! B(x) = E(x) + rho(x) * integral F(x, y) B(y) dy = c (1 - rho) + rho c = c
//! ```
//!
//! everywhere, whatever the shape hides. With one reflectance for every surface this is
//! the furnace, `B = E / (1 - rho)`; with reflectances drawn per surface it tests how a
//! solver carries light between materials as well. A surface that loses a share `d` of its
//! hemisphere reads about `rho d / (1 - rho)` low.
//!
//! One case is not a furnace: the inside of a sphere lit by a cap of it. From any point
//! inside a sphere every patch of it subtends a form factor proportional to its area, so
//! with `f` the cap's share of the area, `B = E + rho f E / (1 - rho)` off the cap and
//! `E` more on it. A tessellated sphere has this only approximately (see
//! [`Case::tolerance`]).
//!
//! Cases are drawn from seeds: sizes, positions, tessellations and reflectances vary, the
//! kind of geometry does not. [`Case::exact`] scores a lit mesh at every vertex that sees
//! into the scene, found by the generalised winding number of the scene's own polygons
//! (every enclosure faces inward and every solid outward, so air is where the winding is
//! 1).

use super::{Material, Scene, SceneBuilder};
use crate::form_factor::kernel;
use crate::form_factor::sample::Rng;
use glam::{DVec3, Vec3};
use std::f64::consts::{PI, TAU};

/// The kinds of geometry in the zoo.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Shape {
    /// The inside of a UV sphere.
    SphereInside,
    /// The inside of a capped cylinder, long and narrow.
    CylinderInside,
    /// The inside of a cone on a disc.
    ConeInside,
    /// The inside of a hemispherical dome over a disc floor.
    DomeInside,
    /// The inside of a torus.
    TorusInside,
    /// A room holding a floating ball.
    Ball,
    /// A room holding two balls that touch, one standing on the floor.
    BallsTouching,
    /// A room holding balls that cross one another.
    BallsCrossing,
    /// A room holding a column from floor to ceiling and a torus lying on the floor.
    ColumnAndTorus,
    /// A room holding a thin floating slab and a thin slab standing on edge.
    Slabs,
    /// An L-shaped room with a column.
    LRoom,
    /// A U-shaped room.
    URoom,
    /// A room split by a partition from floor to ceiling with a doorway.
    Partition,
    /// A room whose walls are fans of slivers, holding a cylinder whose caps are fans too.
    Slivers,
    /// A room whose floor and walls are tiled with T-junctions, holding a box standing on
    /// tiles of their own.
    TJunctions,
    /// A room holding an irregular closed blob of thousands of triangles, standing on the
    /// floor.
    Blob,
    /// A room holding a floating two-sided irregular sheet.
    Sheet,
    /// The inside of a sphere lit by a cap of it alone.
    SphereCap,
}

impl Shape {
    /// Every shape, in order.
    pub const ALL: [Shape; 18] = [
        Shape::SphereInside,
        Shape::CylinderInside,
        Shape::ConeInside,
        Shape::DomeInside,
        Shape::TorusInside,
        Shape::Ball,
        Shape::BallsTouching,
        Shape::BallsCrossing,
        Shape::ColumnAndTorus,
        Shape::Slabs,
        Shape::LRoom,
        Shape::URoom,
        Shape::Partition,
        Shape::Slivers,
        Shape::TJunctions,
        Shape::Blob,
        Shape::Sheet,
        Shape::SphereCap,
    ];

    /// A short name, for tables and files.
    pub fn name(self) -> &'static str {
        match self {
            Shape::SphereInside => "sphere-inside",
            Shape::CylinderInside => "cylinder-inside",
            Shape::ConeInside => "cone-inside",
            Shape::DomeInside => "dome-inside",
            Shape::TorusInside => "torus-inside",
            Shape::Ball => "ball",
            Shape::BallsTouching => "balls-touching",
            Shape::BallsCrossing => "balls-crossing",
            Shape::ColumnAndTorus => "column-torus",
            Shape::Slabs => "slabs",
            Shape::LRoom => "l-room",
            Shape::URoom => "u-room",
            Shape::Partition => "partition",
            Shape::Slivers => "slivers",
            Shape::TJunctions => "t-junctions",
            Shape::Blob => "blob",
            Shape::Sheet => "sheet",
            Shape::SphereCap => "sphere-cap",
        }
    }

    /// The shape of a name from [`Shape::name`].
    pub fn from_name(name: &str) -> Option<Shape> {
        Shape::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// How the surfaces of a case reflect.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reflectance {
    /// Every surface alike: the furnace.
    Uniform(f64),
    /// Drawn per surface from `[lo, hi]`, each emitting `c (1 - rho)`.
    Mixed(f64, f64),
}

/// The exact radiosity of a case.
#[derive(Clone, Debug, PartialEq)]
pub enum Exact {
    /// The same everywhere it is seen, W/m^2.
    Uniform(f64),
    /// Inside a sphere lit by its cap (`y` above `cap_from`, about the sphere's centre).
    /// On a smooth sphere every point receives the same share `f` (the cap's share of the
    /// area) of what the cap emits, and `off` off the cap and `on` on it, W/m^2. A
    /// tessellated sphere departs from that beside the rim: a facet next to the cap sees
    /// its neighbour at a grazing angle from every point, a factor of about a quarter of
    /// the square of the angle between them, whatever the distance to the shared edge
    /// (13 to 18 % more light a facet wide). So the light straight from the cap is taken
    /// from the facets themselves, `E F(x -> cap)`, and only the reflected light from the
    /// sphere's uniform share: `B(x) = E(x) + rho (E F(x -> cap) + rho f E / (1 - rho))`.
    Cap {
        /// Centre of the sphere.
        centre: Vec3,
        /// Height above the centre where the cap begins, m.
        cap_from: f32,
        /// Radiosity off the cap on a smooth sphere.
        off: f64,
        /// Radiosity on the cap on a smooth sphere.
        on: f64,
        /// Reflectance, the same everywhere.
        rho: f64,
        /// The cap's share of the area, `f`.
        share: f64,
        /// The cap's faces and their unit normals, to take the light straight from them.
        faces: Vec<(Vec<DVec3>, DVec3)>,
    },
}

/// A case of the zoo.
#[derive(Clone, Debug)]
pub struct Case {
    /// Its shape.
    pub shape: Shape,
    /// Its seed.
    pub seed: u64,
    /// The scene: one material and one group per surface.
    pub scene: Scene,
    /// Largest reflectance of any surface.
    pub max_rho: f64,
    /// The exact radiosity.
    pub exact: Exact,
}

/// Error statistics of a set of vertices against an exact radiosity.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorStats {
    /// Vertices counted.
    pub vertices: usize,
    /// Root mean square of the relative error (largest over the channels, per vertex).
    pub rms: f64,
    /// Mean relative error, signed.
    pub mean: f64,
    /// Largest relative error, signed.
    pub max: f64,
    /// Where the largest error is.
    pub worst: Vec3,
}

impl ErrorStats {
    /// The statistics of `(error, where)` pairs.
    pub fn of(errors: &[(f64, Vec3)]) -> Self {
        let n = errors.len().max(1) as f64;
        let squares: f64 = errors.iter().map(|(e, _)| e * e).sum();
        let (max, worst) = errors.iter().copied().fold((0.0f64, Vec3::ZERO), |m, e| {
            if e.0.abs() > m.0.abs() {
                e
            } else {
                m
            }
        });
        ErrorStats {
            vertices: errors.len(),
            rms: (squares / n).sqrt(),
            mean: errors.iter().map(|(e, _)| e).sum::<f64>() / n,
            max,
            worst,
        }
    }
}

/// The radiosity a furnace's surfaces all reach, `c`, W/m^2 (radiance `c / pi` = 1).
const C: f64 = PI;

/// The case of `shape` drawn from `seed`, its surfaces reflecting as `reflectance` says.
pub fn case(shape: Shape, seed: u64, reflectance: Reflectance) -> Case {
    let mut rng = Rng::for_pair(seed, 0x200, shape as u64);
    let mut z = Zoo {
        rng: &mut rng,
        groups: Vec::new(),
    };
    let exact_cap = z.build(shape);
    let Zoo { rng, groups } = z;
    let mut b = SceneBuilder::new(format!("{}-{seed}", shape.name()));
    let mut max_rho: f64 = 0.0;
    let mut cap = None;
    let mut draw = || match reflectance {
        Reflectance::Uniform(r) => r,
        Reflectance::Mixed(lo, hi) => lo + (hi - lo) * rng.next_f64(),
    } as f32;
    // The cap's exact answer needs one reflectance over the sphere.
    let one = draw();
    for (k, g) in groups.into_iter().enumerate() {
        let rho = if exact_cap.is_some() { one } else { draw() };
        let radiance = match &exact_cap {
            // The cap alone emits.
            Some(_) if g.name != "cap" => 0.0,
            Some(_) => 1.0,
            None => (C * (1.0 - rho as f64) / PI) as f32,
        };
        max_rho = max_rho.max(rho as f64);
        let material = b.material(Material {
            name: format!("{}{k}", g.name),
            reflectance: [rho; 3],
            emission: [radiance; 3],
        });
        if g.name == "cap" {
            cap = Some(rho as f64);
        }
        for f in g.faces {
            b.face(&g.name, f.iter().map(|p| p.as_vec3()).collect(), material);
        }
    }
    let scene = b.build().expect("a zoo scene is valid");
    let exact = match exact_cap {
        Some((centre, cap_from)) => {
            // The share of the sphere's area on the cap, from the polygons themselves.
            let on_cap = |p: &super::Polygon| scene.surfaces[p.surface as usize].name == "cap";
            let (cap_area, area) = scene.polygons.iter().fold((0.0, 0.0), |(c, a), p| {
                let s = p.area() as f64;
                (c + if on_cap(p) { s } else { 0.0 }, a + s)
            });
            let (f, rho, e) = (cap_area / area, cap.unwrap_or(0.0), PI);
            let off = rho * f * e / (1.0 - rho);
            let faces = scene
                .polygons
                .iter()
                .filter(|p| on_cap(p))
                .map(|p| {
                    let vertices = p.vertices.iter().map(|v| v.as_dvec3()).collect();
                    (vertices, p.normal().as_dvec3())
                })
                .collect();
            Exact::Cap {
                centre: centre.as_vec3(),
                cap_from: cap_from as f32,
                off,
                on: e + off,
                rho,
                share: f,
                faces,
            }
        }
        None => Exact::Uniform(C),
    };
    Case {
        shape,
        seed,
        scene,
        max_rho,
        exact,
    }
}

impl Case {
    /// The exact radiosity at `p` on a surface facing `normal`, W/m^2.
    pub fn exact_at(&self, p: Vec3, normal: Vec3) -> f64 {
        match &self.exact {
            Exact::Uniform(b) => *b,
            Exact::Cap {
                centre,
                cap_from,
                off,
                on,
                rho,
                share,
                faces,
            } => {
                let (x, n) = (p.as_dvec3(), normal.as_dvec3());
                let seen: f64 = faces
                    .iter()
                    .map(|(face, face_normal)| kernel::point_to_polygon(x, n, face, *face_normal))
                    .sum();
                let smooth = if p.y - centre.y > *cap_from {
                    *on
                } else {
                    *off
                };
                smooth + rho * (on - off) * (seen - share)
            }
        }
    }

    /// How far from exact the case itself may be, relative: 0 for the furnaces; for the
    /// cap-lit sphere, what its tessellation departs from a sphere's uniform factors
    /// (measured with a dense solution at 8,000 elements, see the zoo's test).
    pub fn tolerance(&self) -> f64 {
        match self.exact {
            Exact::Uniform(_) => 0.0,
            Exact::Cap { .. } => 5e-3,
        }
    }

    /// Relative errors of a lit mesh's vertices that see into the scene. A vertex sees
    /// into it where a point a hair off it along its normal lies in the air: winding 1
    /// about the scene's polygons, whose enclosures face inward and solids outward.
    pub fn errors(&self, lit: &crate::reconstruct::LitMesh) -> ErrorStats {
        let winding = Winding::new(&self.scene);
        let offset = 3e-4 * self.scene.diagonal() as f64;
        // Where the exact value changes across an edge (a cap's rim), a vertex on the edge
        // takes the value of the side its triangles lie on: their centroids' mean.
        let mut inside = vec![(Vec3::ZERO, 0u32); lit.positions.len()];
        for t in &lit.triangles {
            let c = t.iter().map(|&v| lit.positions[v as usize]).sum::<Vec3>() / 3.0;
            for &v in t {
                inside[v as usize].0 += c;
                inside[v as usize].1 += 1;
            }
        }
        let mut errors = Vec::new();
        for (k, ((p, n), b)) in
            (lit.positions.iter().zip(&lit.normals).zip(&lit.radiosity)).enumerate()
        {
            let q = p.as_dvec3() + offset * n.as_dvec3();
            if winding.at(q).round() != 1.0 {
                continue;
            }
            let (sum, count) = inside[k];
            // A hair toward its triangles: the side of the rim they lie on, and the light
            // a point of theirs receives next to the vertex.
            let within = if count > 0 { sum / count as f32 } else { *p };
            let exact = self.exact_at(*p + 1e-3 * (within - *p), *n);
            let error = b
                .iter()
                .map(|&c| (c as f64 - exact) / exact)
                .fold(0.0, |m: f64, e| if e.abs() > m.abs() { e } else { m });
            errors.push((error, *p));
        }
        ErrorStats::of(&errors)
    }
}

/// The generalised winding number of a scene's polygons, summed group by group; a point
/// outside a closed group's bounding box takes nothing from it. Groups that are not closed
/// (a sphere's cap) are summed whatever the point.
struct Winding {
    groups: Vec<Bounded>,
}

/// Polygons and the box that holds them.
#[derive(Clone)]
struct Bounded {
    lo: DVec3,
    hi: DVec3,
    polygons: Vec<Vec<DVec3>>,
}

impl Winding {
    fn new(scene: &Scene) -> Winding {
        let mut names: Vec<&str> = Vec::new();
        // Per group: its polygons, and their area vectors' sum and their area.
        let empty = Bounded {
            lo: DVec3::INFINITY,
            hi: DVec3::NEG_INFINITY,
            polygons: Vec::new(),
        };
        let mut groups: Vec<(Bounded, DVec3, f64)> = Vec::new();
        for p in &scene.polygons {
            let name = scene.surfaces[p.surface as usize].name.as_str();
            let g = names.iter().position(|n| *n == name).unwrap_or_else(|| {
                names.push(name);
                groups.push((empty.clone(), DVec3::ZERO, 0.0));
                names.len() - 1
            });
            let v: Vec<DVec3> = p.vertices.iter().map(|v| v.as_dvec3()).collect();
            let (b, sum, area) = &mut groups[g];
            for x in &v {
                b.lo = b.lo.min(*x);
                b.hi = b.hi.max(*x);
            }
            b.polygons.push(v);
            *sum += p.area_vector().as_dvec3();
            *area += p.area() as f64;
        }
        let mut open = Bounded {
            lo: DVec3::NEG_INFINITY,
            hi: DVec3::INFINITY,
            polygons: Vec::new(),
        };
        let mut closed = Vec::new();
        for (b, sum, area) in groups {
            if sum.length() <= 1e-4 * area {
                closed.push(b);
            } else {
                open.polygons.extend(b.polygons);
            }
        }
        closed.push(open);
        Winding { groups: closed }
    }

    /// The winding number at `q`: the solid angle of every polygon seen from `q`, signed
    /// by the side it shows, over `4 pi`.
    fn at(&self, q: DVec3) -> f64 {
        let mut sum = 0.0;
        for b in &self.groups {
            if q.cmplt(b.lo).any() || q.cmpgt(b.hi).any() {
                continue;
            }
            for v in &b.polygons {
                for k in 1..v.len() - 1 {
                    sum += solid_angle(v[0] - q, v[k] - q, v[k + 1] - q);
                }
            }
        }
        // Seen from its front a polygon's solid angle counts positive: inside an inward
        // enclosure the sum is 4 pi, inside an outward solid -4 pi.
        sum / (4.0 * PI)
    }
}

/// The signed solid angle of the triangle `a b c` seen from the origin (Van Oosterom and
/// Strackee 1983): positive where the origin sees its front, the side from which it runs
/// counter-clockwise.
fn solid_angle(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let numerator = a.dot(b.cross(c));
    let denominator = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    -2.0 * numerator.atan2(denominator)
}

/// A group of faces being built: its name and faces, counter-clockwise seen from the front.
struct Group {
    name: String,
    faces: Vec<Vec<DVec3>>,
}

/// The builder of a case's groups.
struct Zoo<'a> {
    rng: &'a mut Rng,
    groups: Vec<Group>,
}

/// Faces of a closed solid, each counter-clockwise seen from outside.
type Faces = Vec<Vec<DVec3>>;

impl Zoo<'_> {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.rng.next_f64()
    }

    fn count(&mut self, lo: usize, hi: usize) -> usize {
        lo + (self.rng.next_f64() * (hi - lo + 1) as f64) as usize % (hi - lo + 1)
    }

    /// Adds a group of faces, reversed when `inward` (an enclosure seen from inside).
    fn add(&mut self, name: &str, faces: Faces, inward: bool) {
        let faces = if inward {
            faces
                .into_iter()
                .map(|mut f| {
                    f.reverse();
                    f
                })
                .collect()
        } else {
            faces
        };
        self.groups.push(Group {
            name: name.to_string(),
            faces,
        });
    }

    /// A box room `[0, size]`, seen from inside, split into its six faces as groups.
    fn room(&mut self, size: DVec3) {
        let faces = prism(&rectangle(0.0, 0.0, size.x, size.z), 0.0, size.y);
        self.add("room", faces, true);
    }

    /// Builds the groups of `shape`; returns the sphere's centre and the cap's start for the
    /// cap-lit sphere.
    fn build(&mut self, shape: Shape) -> Option<(DVec3, f64)> {
        match shape {
            Shape::SphereInside => {
                let (r, seg) = (self.uniform(0.5, 2.0), self.count(12, 40));
                let rings = (seg / 2).max(6);
                self.add("sphere", uv_sphere(DVec3::ZERO, r, seg, rings), true);
            }
            Shape::CylinderInside => {
                let r = self.uniform(0.5, 1.5);
                let (length, seg) = (r * self.uniform(3.0, 8.0), self.count(12, 32));
                let rings = self.count(4, 12);
                self.add("tube", cylinder(DVec3::ZERO, r, length, seg, rings), true);
            }
            Shape::ConeInside => {
                let (r, h, seg) = (
                    self.uniform(0.5, 2.0),
                    self.uniform(0.5, 3.0),
                    self.count(8, 32),
                );
                self.add("cone", cone(DVec3::ZERO, r, h, seg), true);
            }
            Shape::DomeInside => {
                let (r, seg) = (self.uniform(1.0, 5.0), self.count(12, 32));
                let rings = (seg / 4).max(3);
                self.add("dome", dome(DVec3::ZERO, r, seg, rings), true);
            }
            Shape::TorusInside => {
                let big = self.uniform(1.0, 3.0);
                let small = big * self.uniform(0.2, 0.5);
                let (a, b) = (self.count(16, 32), self.count(8, 16));
                self.add("torus", torus(DVec3::ZERO, big, small, a, b), true);
            }
            Shape::Ball => {
                let size = self.size();
                self.room(size);
                let r = self.uniform(0.05, 0.25) * size.min_element();
                let c = self.inside(size, r * 1.05);
                let seg = self.count(8, 32);
                self.add("ball", uv_sphere(c, r, seg, (seg / 2).max(4)), false);
            }
            Shape::BallsTouching => {
                let size = self.size();
                self.room(size);
                let r = self.uniform(0.08, 0.2) * size.min_element();
                let seg = self.count(12, 32);
                let rings = (seg / 2).max(4);
                // The first stands on the floor on its pole; the second sits on it.
                let (x, z) = (
                    size.x * self.uniform(0.3, 0.7),
                    size.z * self.uniform(0.3, 0.7),
                );
                let below = DVec3::new(x, r, z);
                let above = below + DVec3::Y * 2.0 * r;
                self.add("ball1", uv_sphere(below, r, seg, rings), false);
                self.add("ball2", uv_sphere(above, r, seg, rings), false);
            }
            Shape::BallsCrossing => {
                let size = self.size();
                self.room(size);
                let r = self.uniform(0.08, 0.2) * size.min_element();
                let c = self.inside(size, 2.2 * r);
                let seg = self.count(12, 24);
                let rings = (seg / 2).max(4);
                let shift = DVec3::new(self.uniform(-1.0, 1.0), self.uniform(-1.0, 1.0), 1.0)
                    .normalize()
                    * r
                    * self.uniform(0.6, 1.4);
                self.add("ball1", uv_sphere(c, r, seg, rings), false);
                self.add("ball2", uv_sphere(c + shift, r * 0.8, seg, rings), false);
            }
            Shape::ColumnAndTorus => {
                let size = self.size();
                self.room(size);
                let r = self.uniform(0.05, 0.12) * size.x.min(size.z);
                let (x, z) = (size.x * self.uniform(0.3, 0.7), size.z * 0.3);
                let seg = self.count(8, 24);
                let column = cylinder(DVec3::new(x, 0.0, z), r, size.y, seg, 1);
                self.add("column", column, false);
                let big = self.uniform(0.1, 0.2) * size.x.min(size.z);
                let small = big * self.uniform(0.25, 0.45);
                let c = DVec3::new(size.x * 0.5, small, size.z * 0.72);
                let (a, b) = (self.count(12, 24), self.count(6, 12));
                self.add("torus", torus(c, big, small, a, b), false);
            }
            Shape::Slabs => {
                let size = self.size();
                self.room(size);
                let t = self.uniform(0.005, 0.03) * size.min_element();
                let (w, d) = (
                    size.x * self.uniform(0.2, 0.5),
                    size.z * self.uniform(0.2, 0.5),
                );
                let y = size.y * self.uniform(0.3, 0.7);
                let (x0, z0) = (size.x * 0.1, size.z * 0.1);
                self.add(
                    "slab",
                    prism(&rectangle(x0, z0, x0 + w, z0 + d), y, y + t),
                    false,
                );
                // On edge, standing on the floor.
                let (x1, z1) = (size.x * 0.6, size.z * 0.5);
                let h = size.y * self.uniform(0.2, 0.6);
                let fin = prism(&rectangle(x1, z1, x1 + w * 0.6, z1 + t), 0.0, h);
                self.add("fin", fin, false);
            }
            Shape::LRoom | Shape::URoom => {
                let (a, d, h) = (
                    self.uniform(3.0, 8.0),
                    self.uniform(3.0, 8.0),
                    self.uniform(2.4, 4.0),
                );
                let (c, b) = (a * self.uniform(0.3, 0.6), d * self.uniform(0.3, 0.6));
                let plan: Vec<(f64, f64)> = if shape == Shape::LRoom {
                    vec![(0.0, 0.0), (a, 0.0), (a, b), (c, b), (c, d), (0.0, d)]
                } else {
                    let c2 = a - c * 0.6;
                    let c1 = c * 0.6;
                    vec![
                        (0.0, 0.0),
                        (a, 0.0),
                        (a, d),
                        (c2, d),
                        (c2, b),
                        (c1, b),
                        (c1, d),
                        (0.0, d),
                    ]
                };
                self.add("room", prism(&plan, 0.0, h), true);
                if shape == Shape::LRoom {
                    let w = 0.15 * c.min(b);
                    let (x, z) = (c * 0.5, b * 0.5);
                    let column = prism(&rectangle(x - w, z - w, x + w, z + w), 0.0, h);
                    self.add("column", column, false);
                }
            }
            Shape::Partition => {
                let size = self.size();
                self.room(size);
                // An inverted U in x and height, extruded across z from z0 to z0 + t.
                let (t, z0) = (self.uniform(0.05, 0.2), size.z * self.uniform(0.3, 0.7));
                let (x0, x1) = (
                    size.x * self.uniform(0.0, 0.1),
                    size.x * self.uniform(0.7, 1.0),
                );
                let door = (
                    size.x * self.uniform(0.2, 0.35),
                    size.x * self.uniform(0.45, 0.6),
                );
                let hd = size.y * self.uniform(0.5, 0.8);
                let outline = vec![
                    (x0, 0.0),
                    (door.0, 0.0),
                    (door.0, hd),
                    (door.1, hd),
                    (door.1, 0.0),
                    (x1, 0.0),
                    (x1, size.y),
                    (x0, size.y),
                ];
                // The outline lies in (x, height); the prism runs along its third axis,
                // turned so that it runs along z: (x, y, z) -> (x, z, -y) is a rotation.
                let faces = prism(&outline, -(z0 + t), -z0)
                    .into_iter()
                    .map(|f| f.into_iter().map(|p| DVec3::new(p.x, p.z, -p.y)).collect())
                    .collect();
                // Where a wall end meets the room's wall the gap is left open.
                self.add("partition", faces, false);
            }
            Shape::Slivers => {
                let size = self.size();
                // Each face of the room a fan from one corner: long thin triangles.
                let n = self.count(6, 16);
                let room = prism(&rectangle(0.0, 0.0, size.x, size.z), 0.0, size.y);
                let fans = room.into_iter().flat_map(|f| fan(&f, n)).collect();
                self.add("room", fans, true);
                let r = self.uniform(0.05, 0.15) * size.x.min(size.z);
                let c = DVec3::new(size.x * 0.5, 0.0, size.z * 0.5);
                let seg = self.count(16, 48);
                let mut tube = cylinder(c, r, size.y * self.uniform(0.2, 0.6), seg, 1);
                // Caps (the n-gons) as fans from a rim vertex, as CAD exports write them.
                tube = tube
                    .into_iter()
                    .flat_map(|f| {
                        if f.len() > 4 {
                            fan_from_corner(&f)
                        } else {
                            vec![f]
                        }
                    })
                    .collect();
                self.add("cylinder", tube, false);
            }
            Shape::TJunctions => {
                let size = self.size();
                let room = prism(&rectangle(0.0, 0.0, size.x, size.z), 0.0, size.y);
                let rows = self.count(3, 7);
                let tiled = room.into_iter().flat_map(|f| bricks(&f, rows)).collect();
                self.add("room", tiled, true);
                let h = DVec3::new(0.15, 0.2, 0.12) * size.min_element();
                let c = DVec3::new(size.x * 0.4, 0.0, size.z * 0.6);
                let solid = prism(
                    &rectangle(c.x - h.x, c.z - h.z, c.x + h.x, c.z + h.z),
                    0.0,
                    h.y,
                );
                let solid = solid.into_iter().flat_map(|f| bricks(&f, 2)).collect();
                self.add("box", solid, false);
            }
            Shape::Blob => {
                let size = self.size();
                self.room(size);
                let r = self.uniform(0.1, 0.25) * size.min_element();
                let levels = self.count(2, 3);
                let (vertices, triangles) = self.blob(r, levels);
                // Stands on its lowest vertex.
                let low = vertices.iter().map(|v| v.y).fold(f64::INFINITY, f64::min);
                let at = DVec3::new(
                    size.x * self.uniform(0.3, 0.7),
                    -low,
                    size.z * self.uniform(0.3, 0.7),
                );
                let faces = triangles
                    .iter()
                    .map(|t| t.iter().map(|&k| vertices[k] + at).collect())
                    .collect();
                self.add("blob", faces, false);
            }
            Shape::Sheet => {
                let size = self.size();
                self.room(size);
                let faces = self.sheet(size);
                let back: Faces = faces
                    .iter()
                    .map(|f| f.iter().rev().copied().collect())
                    .collect();
                self.add("sheet", faces, false);
                self.add("sheet-back", back, false);
            }
            Shape::SphereCap => {
                let (r, seg) = (self.uniform(0.5, 2.0), 2 * self.count(8, 20));
                let rings = seg / 2;
                let cap_rings = self.count(1, rings / 3);
                let all = uv_sphere(DVec3::ZERO, r, seg, rings);
                // The top rings are the cap.
                let cap_from = r * (PI * cap_rings as f64 / rings as f64).cos();
                let (cap, rest): (Faces, Faces) = all
                    .into_iter()
                    .partition(|f| f.iter().all(|p| p.y >= cap_from - 1e-9 * r));
                self.add("cap", cap, true);
                self.add("sphere", rest, true);
                // The rim itself: every face lies on one side of it, and so does the
                // centroid of every display triangle cut from a face, however small.
                return Some((DVec3::ZERO, cap_from));
            }
        }
        None
    }

    /// A room's size, m.
    fn size(&mut self) -> DVec3 {
        DVec3::new(
            self.uniform(2.0, 8.0),
            self.uniform(2.0, 4.0),
            self.uniform(2.0, 8.0),
        )
    }

    /// A point inside a room of `size` at least `margin` from its faces.
    fn inside(&mut self, size: DVec3, margin: f64) -> DVec3 {
        DVec3::new(
            self.uniform(margin, size.x - margin),
            self.uniform(margin, size.y - margin),
            self.uniform(margin, size.z - margin),
        )
    }

    /// An irregular closed blob about the origin of radius about `r`: an icosahedron split
    /// `levels` times, its triangles split again at random interior points (mixed sizes and
    /// shapes), its vertices moved by a smooth random bulge.
    fn blob(&mut self, r: f64, levels: usize) -> (Vec<DVec3>, Vec<[usize; 3]>) {
        let (mut vertices, mut triangles) = icosphere(levels);
        // Split about half the triangles at a random interior point, twice.
        for _ in 0..2 {
            let mut next = Vec::with_capacity(triangles.len() * 2);
            for t in triangles {
                if self.rng.next_f64() < 0.5 {
                    next.push(t);
                    continue;
                }
                let (a, b) = (self.uniform(0.15, 0.7), self.uniform(0.15, 0.7));
                let (a, b) = if a + b > 0.85 {
                    (0.85 - b, 0.85 - a)
                } else {
                    (a, b)
                };
                let [p, q, s] = t.map(|k| vertices[k]);
                let m = p + (q - p) * a + (s - p) * b;
                vertices.push(m.normalize());
                let k = vertices.len() - 1;
                next.extend([[t[0], t[1], k], [t[1], t[2], k], [t[2], t[0], k]]);
            }
            triangles = next;
        }
        // A smooth bulge: a few low-frequency waves over the unit sphere.
        let waves: Vec<(DVec3, f64, f64)> = (0..4)
            .map(|_| {
                let d = DVec3::new(
                    self.uniform(-1.0, 1.0),
                    self.uniform(-1.0, 1.0),
                    self.uniform(-1.0, 1.0),
                );
                (
                    d.normalize_or(DVec3::X) * self.uniform(1.0, 3.0),
                    self.uniform(0.0, TAU),
                    self.uniform(0.05, 0.12),
                )
            })
            .collect();
        let moved = vertices
            .iter()
            .map(|&v| {
                let bulge: f64 = waves
                    .iter()
                    .map(|&(k, phase, a)| a * (k.dot(v) + phase).sin())
                    .sum();
                v * r * (1.0 + bulge)
            })
            .collect();
        (moved, triangles)
    }

    /// An irregular open sheet across a room of `size`: a jittered grid over a disc,
    /// bent, at a random height, its faces toward +y.
    fn sheet(&mut self, size: DVec3) -> Faces {
        let n = self.count(10, 24);
        let (cx, cz) = (size.x * 0.5, size.z * 0.5);
        let span = 0.3 * size.x.min(size.z);
        let (y, bend) = (
            size.y * self.uniform(0.3, 0.7),
            self.uniform(0.0, 0.3) * size.y,
        );
        let step = 2.0 * span / n as f64;
        let mut grid = vec![vec![DVec3::ZERO; n + 1]; n + 1];
        for (i, row) in grid.iter_mut().enumerate() {
            for (j, p) in row.iter_mut().enumerate() {
                let edge = i == 0 || j == 0 || i == n || j == n;
                let jitter = if edge { 0.0 } else { 0.35 * step };
                let u = -span + step * i as f64 + self.uniform(-jitter, jitter);
                let v = -span + step * j as f64 + self.uniform(-jitter, jitter);
                let lift = bend * (1.0 - (u * u + v * v) / (2.0 * span * span));
                *p = DVec3::new(cx + u, y + lift, cz + v);
            }
        }
        let mut faces = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (a, b, c, d) = (
                    grid[i][j],
                    grid[i + 1][j],
                    grid[i + 1][j + 1],
                    grid[i][j + 1],
                );
                // Counter-clockwise seen from above (+y): x then -z... i runs along x, j along
                // z, so a -> d -> c -> b.
                // Either diagonal at random, of those whose two triangles both face up:
                // the jitter can make a cell concave, and the other diagonal then folds a
                // triangle under its neighbour, closer to it than shadow rays are lifted.
                let up = |t: [DVec3; 3]| (t[1] - t[0]).cross(t[2] - t[0]).y > 0.0;
                let splits = [[[a, d, c], [a, c, b]], [[a, d, b], [d, c, b]]];
                let valid = |k: usize| splits[k].iter().all(|&t| up(t));
                let pick = usize::from(self.rng.next_f64() >= 0.5);
                let k = if valid(pick) { pick } else { 1 - pick };
                debug_assert!(valid(k), "a cell of the sheet folds over either way");
                faces.extend(splits[k].iter().map(|t| t.to_vec()));
            }
        }
        faces
    }
}

/// A rectangle in the (x, z) plane, counter-clockwise from x toward z.
fn rectangle(x0: f64, z0: f64, x1: f64, z1: f64) -> Vec<(f64, f64)> {
    vec![(x0, z0), (x1, z0), (x1, z1), (x0, z1)]
}

/// The closed solid of a polygon in the (x, z) plane (counter-clockwise from x toward z)
/// from height `y0` to `y1`: bottom, top and sides, counter-clockwise seen from outside.
fn prism(outline: &[(f64, f64)], y0: f64, y1: f64) -> Faces {
    let at = |k: usize, y: f64| DVec3::new(outline[k].0, y, outline[k].1);
    let n = outline.len();
    let bottom: Vec<DVec3> = (0..n).map(|k| at(k, y0)).collect();
    let top: Vec<DVec3> = (0..n).rev().map(|k| at(k, y1)).collect();
    let mut faces = vec![bottom, top];
    for k in 0..n {
        let l = (k + 1) % n;
        faces.push(vec![at(k, y0), at(k, y1), at(l, y1), at(l, y0)]);
    }
    faces
}

/// A UV sphere of `segments` around and `rings` from pole to pole, outward.
fn uv_sphere(c: DVec3, r: f64, segments: usize, rings: usize) -> Faces {
    sphere_cap(c, r, segments, rings, PI)
}

/// The part of a UV sphere from its top pole down to the polar angle `reach` (`PI` for the
/// whole sphere), in `rings` rings of `segments`, outward; rings meeting a pole are
/// triangles.
fn sphere_cap(c: DVec3, r: f64, segments: usize, rings: usize, reach: f64) -> Faces {
    let p = |i: usize, j: usize| {
        let theta = reach * j as f64 / rings as f64;
        let phi = TAU * i as f64 / segments as f64;
        let (sin, cos) = theta.sin_cos();
        c + r * DVec3::new(sin * phi.cos(), cos, sin * phi.sin())
    };
    let closes = reach >= PI;
    let mut faces = Vec::new();
    for j in 0..rings {
        for i in 0..segments {
            let (a, b, cc, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
            faces.push(if j == 0 {
                vec![a, cc, d]
            } else if closes && j == rings - 1 {
                vec![a, b, cc]
            } else {
                vec![a, b, cc, d]
            });
        }
    }
    faces
}

/// A hemisphere over a disc of radius `r` centred at `c`, outward.
fn dome(c: DVec3, r: f64, segments: usize, rings: usize) -> Faces {
    let mut faces = sphere_cap(c, r, segments, rings, 0.5 * PI);
    let p = |i: usize| {
        let phi = TAU * i as f64 / segments as f64;
        c + r * DVec3::new(phi.cos(), 0.0, phi.sin())
    };
    // The floor faces down: around in the direction of increasing angle.
    faces.push((0..segments).map(p).collect());
    faces
}

/// A capped cylinder standing on `c` along +y, `rings` bands high, outward.
fn cylinder(c: DVec3, r: f64, h: f64, segments: usize, rings: usize) -> Faces {
    let p = |i: usize, k: usize| {
        let phi = TAU * i as f64 / segments as f64;
        c + DVec3::new(r * phi.cos(), h * k as f64 / rings as f64, r * phi.sin())
    };
    let mut faces = Vec::new();
    for k in 0..rings {
        for i in 0..segments {
            faces.push(vec![p(i, k), p(i, k + 1), p(i + 1, k + 1), p(i + 1, k)]);
        }
    }
    faces.push((0..segments).map(|i| p(i, 0)).collect());
    faces.push((0..segments).rev().map(|i| p(i, rings)).collect());
    faces
}

/// A cone standing on a disc at `c`, its apex `h` above, outward.
fn cone(c: DVec3, r: f64, h: f64, segments: usize) -> Faces {
    let p = |i: usize| {
        let phi = TAU * i as f64 / segments as f64;
        c + DVec3::new(r * phi.cos(), 0.0, r * phi.sin())
    };
    let apex = c + DVec3::Y * h;
    let mut faces: Faces = (0..segments).map(|i| vec![p(i + 1), p(i), apex]).collect();
    faces.push((0..segments).map(p).collect());
    faces
}

/// A torus about the vertical through `c`, radii `big` and `small`, outward.
fn torus(c: DVec3, big: f64, small: f64, around: usize, across: usize) -> Faces {
    let p = |i: usize, j: usize| {
        let (u, v) = (
            TAU * i as f64 / around as f64,
            TAU * j as f64 / across as f64,
        );
        let ring = big + small * v.cos();
        c + DVec3::new(ring * u.cos(), small * v.sin(), ring * u.sin())
    };
    let mut faces = Vec::new();
    for i in 0..around {
        for j in 0..across {
            faces.push(vec![p(i, j), p(i, j + 1), p(i + 1, j + 1), p(i + 1, j)]);
        }
    }
    faces
}

/// A convex face as a fan of `n` triangles from its first corner to points along the far
/// edges: slivers.
fn fan(face: &[DVec3], n: usize) -> Faces {
    // The boundary from the second corner to the last, cut into n pieces.
    let rim: Vec<DVec3> = face[1..].to_vec();
    let mut lengths = vec![0.0];
    for w in rim.windows(2) {
        lengths.push(lengths.last().unwrap() + w[0].distance(w[1]));
    }
    let total = *lengths.last().unwrap();
    let at = |t: f64| {
        let s = t * total;
        let k = lengths.partition_point(|&l| l <= s).clamp(1, rim.len() - 1);
        let local = (s - lengths[k - 1]) / (lengths[k] - lengths[k - 1]).max(1e-300);
        rim[k - 1].lerp(rim[k], local.clamp(0.0, 1.0))
    };
    // Points at the rim's corners too, so that every triangle is flat in the face.
    let mut ts: Vec<f64> = (0..=n).map(|k| k as f64 / n as f64).collect();
    ts.extend(lengths.iter().map(|l| l / total));
    ts.sort_by(f64::total_cmp);
    ts.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    ts.windows(2)
        .map(|w| vec![face[0], at(w[0]), at(w[1])])
        .collect()
}

/// A convex polygon as a fan of triangles from its first corner.
fn fan_from_corner(face: &[DVec3]) -> Faces {
    (1..face.len() - 1)
        .map(|k| vec![face[0], face[k], face[k + 1]])
        .collect()
}

/// A quad face tiled in `rows` courses of bricks, each course offset by half a brick from
/// the last: every brick's corner lies on the middle of a neighbour's edge (T-junctions).
fn bricks(face: &[DVec3], rows: usize) -> Faces {
    let [a, b, _, d] = [face[0], face[1], face[2], face[3]];
    let (along, up) = (b - a, d - a);
    let per_row = 3;
    let at = |u: f64, v: f64| a + along * u + up * v;
    let mut faces = Vec::new();
    for row in 0..rows {
        let (v0, v1) = (row as f64 / rows as f64, (row + 1) as f64 / rows as f64);
        let shift = if row % 2 == 1 {
            0.5 / per_row as f64
        } else {
            0.0
        };
        let mut cuts = vec![0.0];
        for k in 0..per_row {
            let u = k as f64 / per_row as f64 + shift;
            if u > 1e-9 && u < 1.0 - 1e-9 {
                cuts.push(u);
            }
        }
        cuts.push(1.0);
        for w in cuts.windows(2) {
            faces.push(vec![at(w[0], v0), at(w[1], v0), at(w[1], v1), at(w[0], v1)]);
        }
    }
    faces
}

/// An icosahedron split `levels` times, its vertices on the unit sphere, triangles outward.
fn icosphere(levels: usize) -> (Vec<DVec3>, Vec<[usize; 3]>) {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut vertices: Vec<DVec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    let mut triangles: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut midpoints = std::collections::HashMap::new();
        let mut mid = |a: usize, b: usize, vertices: &mut Vec<DVec3>| {
            *midpoints.entry((a.min(b), a.max(b))).or_insert_with(|| {
                vertices.push(((vertices[a] + vertices[b]) / 2.0).normalize());
                vertices.len() - 1
            })
        };
        let mut next = Vec::with_capacity(triangles.len() * 4);
        for [a, b, c] in triangles {
            let (ab, bc, ca) = (
                mid(a, b, &mut vertices),
                mid(b, c, &mut vertices),
                mid(c, a, &mut vertices),
            );
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        triangles = next;
    }
    (vertices, triangles)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_is_closed_and_its_air_is_found() {
        for shape in Shape::ALL {
            for seed in 0..3 {
                let c = case(shape, seed, Reflectance::Mixed(0.1, 0.95));
                let s = &c.scene;
                assert_eq!(s.report.degenerate_dropped, 0, "{shape:?} {seed}");
                // Each group is closed (or two-sided): its area vectors cancel.
                let mut sums: std::collections::BTreeMap<&str, (Vec3, f32)> = Default::default();
                for p in &s.polygons {
                    // A sheet is closed with its back, a sphere's cap with the rest of it.
                    let name = s.surfaces[p.surface as usize].name.as_str();
                    let name = match name.trim_end_matches("-back") {
                        "cap" => "sphere",
                        other => other,
                    };
                    let e = sums.entry(name).or_default();
                    e.0 += p.area_vector();
                    e.1 += p.area();
                }
                for (name, (sum, area)) in &sums {
                    assert!(sum.length() < 1e-4 * area, "{shape:?} {seed} {name}: {sum}");
                }
                // Every polygon's centroid, a hair off its front, is in the air (winding 1),
                // and a hair off its back is not, but for the two-sided sheet.
                let w = Winding::new(s);
                let offset = 1e-4 * s.diagonal() as f64;
                let (mut air, mut total) = (0.0, 0.0);
                for p in &s.polygons {
                    let c = p.vertices.iter().map(|v| v.as_dvec3()).sum::<DVec3>()
                        / p.vertices.len() as f64;
                    let n = p.normal().as_dvec3();
                    total += p.area();
                    if w.at(c + offset * n).round() == 1.0 {
                        air += p.area();
                    }
                    if shape != Shape::Sheet {
                        assert!(w.at(c - offset * n).round() != 1.0, "{shape:?} {seed}");
                    }
                }
                // Faces on contact lines (a partition's top on the ceiling) look into a
                // solid, and so do the parts of crossing balls inside each other.
                let least = if shape == Shape::BallsCrossing {
                    0.6
                } else {
                    0.8
                };
                assert!(air >= total * least, "{shape:?} {seed}: {air} of {total}");
            }
        }
    }

    #[test]
    fn a_sphere_lit_by_its_cap_has_the_cap_on_top() {
        let c = case(Shape::SphereCap, 1, Reflectance::Uniform(0.5));
        let Exact::Cap { off, on, .. } = c.exact else {
            panic!("not a cap case")
        };
        assert!(off > 0.0 && (on - off - PI).abs() < 1e-12);
        let pole = Vec3::new(0.0, c.scene.bounds().1.y, 0.0);
        // Near the smooth sphere's values away from the rim.
        let top = c.exact_at(pole, -Vec3::Y);
        let bottom = c.exact_at(-pole, Vec3::Y);
        assert!((top / on - 1.0).abs() < 0.01, "{top} against {on}");
        assert!((bottom / off - 1.0).abs() < 0.01, "{bottom} against {off}");
    }
}
