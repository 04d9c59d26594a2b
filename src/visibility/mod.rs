//! Visibility: occlusion queries for shadow rays between surface points.
//!
//! The radiosity integral weights every pair of points by the visibility term
//!
//! ```text
//! V(x, y) = 1 if no surface lies strictly between x and y, else 0,
//! ```
//!
//! and the form-factor stage estimates it with shadow rays, millions to billions of them: this
//! is the hot loop of the renderer. [`Visibility`] answers one question, fast and from many
//! threads at once: does any triangle intersect the *open* segment between two points?
//!
//! | symbol | name here | meaning |
//! | --- | --- | --- |
//! | `x`, `y` | `from`, `to` | segment end points, metres, already offset off their surfaces |
//! | `t` | — | ray parameter: `p(t) = from + t (to - from)`, the segment is `0 < t < 1` |
//! | `V` | `!occluded(from, to)` | visibility, 1 = unoccluded |
//!
//! # Conventions
//!
//! - **Any-hit segment query.** [`Visibility::occluded`] is true when some triangle is hit at a
//!   parameter `0 < t < 1` on the unnormalised direction `to - from`. It stops at the first hit
//!   found, so it costs less than a closest-hit query and its answer does not depend on
//!   traversal order: results are deterministic and independent of the thread count.
//! - **Both sides of every triangle occlude** (design §3: only the front side emits and
//!   reflects, but both block light). Neither backend culls back faces.
//! - **Offsets are the caller's job.** The end points are used as given. A caller casting from
//!   a surface point must move each end off its own surface, along the surface normal and
//!   towards the other end, by a small distance (about `1e-4` of the scene size), or the
//!   segment will hit the very surfaces it starts and ends on.
//! - **Degenerate input.** Triangles with a non-finite coordinate are rejected by
//!   [`Visibility::new`] with an error naming the triangle; zero-area triangles are accepted
//!   and never occlude. A zero-length segment or one with a non-finite end point is reported
//!   unoccluded (there is no open segment to block).
//! - **Precision.** Geometry is `f32`, as everywhere in the crate's geometry; both backends
//!   are watertight on shared edges (a segment through the edge or vertex shared by two
//!   triangles is blocked).
//!
//! # Backends
//!
//! [`Backend::Embree`] is Intel Embree 3 or 4, opened at run time where it is installed
//! (see [`embree`]: nothing is linked, so building and starting need no library; Debian:
//! `libembree3-3`), about twice as fast as the pure-Rust fallback [`Backend::Bvh`], a
//! binned-SAH 4-wide bounding volume hierarchy with the watertight ray/triangle test of Woop,
//! Benthin and Wald, "Watertight Ray/Triangle Intersection", JCGT 2(1), 2013. (Single thread,
//! 100,000 triangles: see [`benchmark`] for the measurement.) [`Backend::Auto`] picks Embree
//! when the library loads and the BVH otherwise; `RADIOSITY_EMBREE=off` forces the BVH.
//! [`Visibility::name`] says which one ran and why, for reports.
//!
//! # Shafts
//!
//! [`Visibility::clear`] answers a second question: does any triangle meet the interior of
//! a convex [`shaft::Shaft`], the hull of a shadow ray's possible ends? Where none does,
//! every such ray would arrive, and none need be cast. The pure-Rust tree answers it
//! whatever the backend (with Embree it is built beside Embree's, for about the same time
//! and memory again as the triangles themselves).
//!
//! # Counting rays
//!
//! The stage keeps no counters of its own (a shared atomic in the hot path would serialise the
//! threads): each call casts exactly one ray per segment, so callers count the segments they
//! pass, per thread, and sum.

mod bvh;
pub mod embree;
pub mod shaft;

use std::fmt;
use std::str::FromStr;
use std::time::{Duration, Instant};

use glam::Vec3;

/// Which ray-casting implementation answers the occlusion queries.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// Embree when its library loads (see [`embree::runtime`]), otherwise the pure-Rust BVH.
    #[default]
    Auto,
    /// Intel Embree 3 or 4 (`rtcOccluded1`), opened at run time; an error where it is missing.
    Embree,
    /// The crate's own binned-SAH BVH: always available, about half Embree's speed.
    Bvh,
}

impl Backend {
    /// Every backend, in the order they are listed in help texts.
    pub const ALL: [Backend; 3] = [Backend::Auto, Backend::Embree, Backend::Bvh];

    /// Whether the Embree library loads here (see [`embree::runtime`]).
    pub fn embree_available() -> bool {
        embree::runtime().is_ok()
    }

    /// The lowercase name used on the command line and in settings files.
    pub const fn as_str(self) -> &'static str {
        match self {
            Backend::Auto => "auto",
            Backend::Embree => "embree",
            Backend::Bvh => "bvh",
        }
    }

    /// The concrete backend this choice means here: `Auto` becomes `Embree` where the
    /// library loads (see [`embree::runtime`]) and `Bvh` elsewhere; asking for `Embree`
    /// where it does not load is an error.
    pub fn resolve(self) -> Result<Backend, VisibilityError> {
        self.choose(embree::runtime).map(|choice| match choice {
            Choice::Embree(_) => Backend::Embree,
            Choice::Bvh(_) => Backend::Bvh,
        })
    }

    /// What this choice comes to given the outcome of looking for Embree, which is asked
    /// for only when it matters (opening the library makes a device and its threads).
    fn choose<'a>(
        self,
        embree: impl FnOnce() -> &'a Result<&'static embree::Library, embree::Unavailable>,
    ) -> Result<Choice, VisibilityError> {
        if self == Backend::Bvh {
            return Ok(Choice::Bvh("requested".to_owned()));
        }
        match (self, embree()) {
            (_, Ok(library)) => Ok(Choice::Embree(library)),
            (Backend::Embree, Err(why)) => Err(VisibilityError::EmbreeUnavailable {
                reason: why.reason.clone(),
            }),
            (_, Err(why)) => Ok(Choice::Bvh(why.reason.clone())),
        }
    }
}

/// A concrete backend and, for the BVH, why it was chosen.
enum Choice {
    Embree(&'static embree::Library),
    Bvh(String),
}

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Backend {
    type Err = ParseBackendError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        Backend::ALL
            .into_iter()
            .find(|backend| backend.as_str().eq_ignore_ascii_case(text.trim()))
            .ok_or_else(|| ParseBackendError {
                input: text.to_owned(),
            })
    }
}

/// A backend name that is not `auto`, `embree` or `bvh`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown visibility backend {input:?}: expected one of auto, embree, bvh")]
pub struct ParseBackendError {
    /// The text that failed to parse.
    pub input: String,
}

/// Why a [`Visibility`] could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum VisibilityError {
    /// The Embree backend was requested but its library does not load.
    #[error(
        "the Embree visibility backend was requested but {reason}: install Embree 4 or 3 \
         (Debian and Ubuntu: apt-get install libembree3-3; elsewhere Intel's release from \
         github.com/RenderKit/embree), set RADIOSITY_EMBREE to the library file, or choose \
         the `bvh` backend"
    )]
    EmbreeUnavailable {
        /// What was searched or set and what went wrong ([`embree::Unavailable`]).
        reason: String,
    },
    /// A triangle has a NaN or infinite vertex coordinate.
    #[error("triangle {index} has a non-finite vertex coordinate: {vertices:?}")]
    NonFiniteTriangle {
        /// Index of the triangle in the slice given to [`Visibility::new`].
        index: usize,
        /// Its three vertices, metres.
        vertices: [[f32; 3]; 3],
    },
    /// More triangles than the 32-bit indices of the acceleration structures can address.
    #[error("too many triangles for the visibility structure: {count} (at most {max})")]
    TooManyTriangles {
        /// Number of triangles given.
        count: usize,
        /// The largest number supported.
        max: usize,
    },
    /// Embree reported an error while building the scene.
    #[error("Embree failed to {operation}: {code}")]
    Embree {
        /// What was being done, e.g. "create a device".
        operation: &'static str,
        /// Embree's error code.
        code: String,
    },
}

/// The most triangles one [`Visibility`] holds: Embree's triangle soup needs `3 n` vertex
/// indices in `u32`.
pub const MAX_TRIANGLES: usize = (u32::MAX / 3) as usize;

/// An occlusion-query structure over a fixed set of triangles.
///
/// Built once per scene by [`Visibility::new`], then queried read-only (`&self`) from any number
/// of threads: it is `Send + Sync` and holds no per-query state.
pub struct Visibility {
    /// The implementation; an enum rather than a trait object so the query dispatch is one
    /// predictable branch and both variants are visible here.
    inner: Inner,
    /// The pure-Rust tree: it answers the shaft queries whatever the backend, and the rays
    /// where the backend is [`Backend::Bvh`].
    tree: bvh::Bvh,
    /// [`Visibility::name`].
    name: String,
    triangle_count: usize,
    build_time: Duration,
}

enum Inner {
    Embree(embree::EmbreeScene),
    Bvh,
}

impl Visibility {
    /// Builds the query structure over `triangles` (vertices in metres) with `backend`,
    /// Embree being the library [`embree::runtime`] opens.
    ///
    /// Fails when a triangle has a non-finite coordinate, when there are more than
    /// [`MAX_TRIANGLES`], when Embree is requested but does not load, or when Embree itself
    /// fails. An empty slice is fine: nothing is ever occluded.
    pub fn new(triangles: &[[Vec3; 3]], backend: Backend) -> Result<Visibility, VisibilityError> {
        Visibility::build(triangles, backend, embree::runtime)
    }

    /// [`Visibility::new`] with the outcome of looking for Embree given, e.g. by
    /// [`embree::load`] with a [`embree::Setting`] of the caller's.
    pub fn with_embree(
        triangles: &[[Vec3; 3]],
        backend: Backend,
        embree: &Result<&'static embree::Library, embree::Unavailable>,
    ) -> Result<Visibility, VisibilityError> {
        Visibility::build(triangles, backend, || embree)
    }

    fn build<'a>(
        triangles: &[[Vec3; 3]],
        backend: Backend,
        embree: impl FnOnce() -> &'a Result<&'static embree::Library, embree::Unavailable>,
    ) -> Result<Visibility, VisibilityError> {
        let start = Instant::now();
        let choice = backend.choose(embree)?;
        validate(triangles)?;
        let (inner, name) = match choice {
            Choice::Embree(library) => (
                Inner::Embree(embree::EmbreeScene::new(library, triangles)?),
                library.name(),
            ),
            Choice::Bvh(why) => (Inner::Bvh, format!("bvh (pure Rust): {why}")),
        };
        let tree = bvh::Bvh::new(triangles);
        let build_time = start.elapsed();
        let visibility = Visibility {
            inner,
            tree,
            name,
            triangle_count: triangles.len(),
            build_time,
        };
        tracing::debug!(
            backend = visibility.name(),
            triangles = triangles.len(),
            build_ms = build_time.as_secs_f64() * 1e3,
            "built visibility structure"
        );
        Ok(visibility)
    }

    /// The backend in use: [`Backend::Embree`] or [`Backend::Bvh`], never `Auto`.
    pub fn backend(&self) -> Backend {
        match self.inner {
            Inner::Embree(_) => Backend::Embree,
            Inner::Bvh => Backend::Bvh,
        }
    }

    /// Which backend answers and why, for reports: `embree VERSION (FILE)`, e.g.
    /// `embree 3.13.5 (libembree3.so.3)`, or `bvh (pure Rust): REASON`, the reason being
    /// `requested` or why Embree is not in use (`RADIOSITY_EMBREE=off`,
    /// `Embree not found (tried ...)`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of triangles the structure was built over.
    pub fn triangle_count(&self) -> usize {
        self.triangle_count
    }

    /// Wall-clock time [`Visibility::new`] took, validation included.
    pub fn build_time(&self) -> Duration {
        self.build_time
    }

    /// Whether any triangle intersects the open segment strictly between `from` and `to`
    /// (metres): `1 - V(from, to)`.
    ///
    /// The end points are used as given: offset them off their surfaces first (see the module
    /// docs). A zero-length segment or a non-finite end point gives `false`.
    #[inline]
    pub fn occluded(&self, from: Vec3, to: Vec3) -> bool {
        let direction = to - from;
        // Rejected here so both backends agree on junk input without each guarding it.
        if !(from.is_finite() && direction.is_finite()) || direction == Vec3::ZERO {
            return false;
        }
        match &self.inner {
            Inner::Embree(scene) => scene.occluded(from, direction),
            Inner::Bvh => self.tree.occluded(from, direction),
        }
    }

    /// Whether no triangle meets the interior of `shaft`, so that no segment inside it is
    /// occluded (see [`shaft`]). Conservative: `false` says only that rays must decide.
    pub fn clear(&self, shaft: &shaft::Shaft) -> bool {
        !self.tree.meets(shaft)
    }

    /// [`Visibility::occluded`] for each segment `(from, to)`: `out[i]` answers `segments[i]`.
    ///
    /// Only the first `min(segments.len(), out.len())` entries are processed; pass slices of
    /// equal length. One ray is cast per processed segment.
    pub fn occluded_many(&self, segments: &[(Vec3, Vec3)], out: &mut [bool]) {
        // A plain loop: Embree's 4-wide packets measured no faster than single rays for these
        // incoherent segments (see `embree.rs`), and the BVH traverses one ray at a time.
        for (&(from, to), occluded) in segments.iter().zip(out.iter_mut()) {
            *occluded = self.occluded(from, to);
        }
    }
}

impl fmt::Debug for Visibility {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Visibility")
            .field("backend", &self.name())
            .field("triangle_count", &self.triangle_count)
            .field("build_time", &self.build_time)
            .finish_non_exhaustive()
    }
}

/// Rejects inputs neither backend can hold: non-finite coordinates and too many triangles.
fn validate(triangles: &[[Vec3; 3]]) -> Result<(), VisibilityError> {
    if triangles.len() > MAX_TRIANGLES {
        return Err(VisibilityError::TooManyTriangles {
            count: triangles.len(),
            max: MAX_TRIANGLES,
        });
    }
    match triangles
        .iter()
        .position(|triangle| !triangle.iter().all(|vertex| vertex.is_finite()))
    {
        Some(index) => Err(VisibilityError::NonFiniteTriangle {
            index,
            vertices: triangles[index].map(|vertex| vertex.to_array()),
        }),
        None => Ok(()),
    }
}

/// Settings of [`benchmark`]: a seeded scene in the unit cube and random segments.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BenchmarkSettings {
    /// The scene. Default [`BenchmarkScene::Soup`].
    pub scene: BenchmarkScene,
    /// Number of triangles (the room rounds it to whole grids). Default 100,000.
    pub triangles: usize,
    /// Number of segments cast per timed pass. Default 1,000,000.
    pub segments: usize,
    /// Soup only: side of the cube each triangle's vertices are drawn from, around a centre
    /// uniform in the unit cube, metres. Default 0.012 (about half of the volume segments are occluded
    /// at 100,000 triangles).
    pub triangle_size: f32,
    /// Where the segments end. Default [`SegmentEnds::Volume`].
    pub ends: SegmentEnds,
    /// Timed passes per backend; the fastest counts. Default 3.
    pub repeats: usize,
    /// Seed of the random scene and segments. Default 1.
    pub seed: u64,
}

impl Default for BenchmarkSettings {
    fn default() -> Self {
        BenchmarkSettings {
            scene: BenchmarkScene::Soup,
            triangles: 100_000,
            segments: 1_000_000,
            triangle_size: 0.012,
            ends: SegmentEnds::Volume,
            repeats: 3,
            seed: 1,
        }
    }
}

/// The scene [`benchmark`] casts in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BenchmarkScene {
    /// Random triangles filling the unit cube: every segment crosses many boxes.
    #[default]
    Soup,
    /// A closed unit room with two tilted blocks, like the Cornell box, every face cut into a
    /// fine grid: segments cross empty space, as form-factor rays mostly do.
    Room,
}

/// Where [`benchmark`]'s random segments start and end.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SegmentEnds {
    /// Uniform in the unit cube.
    #[default]
    Volume,
    /// Uniform on two random triangles, each end offset by `1e-4` off its triangle towards
    /// the other end, as form-factor rays are cast.
    Surface,
}

/// What [`benchmark`] measured for one backend.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BenchmarkReport {
    /// The backend measured.
    pub backend: Backend,
    /// Its [`Visibility::name`].
    pub name: String,
    /// The scene.
    pub scene: BenchmarkScene,
    /// Where the segments ended.
    pub ends: SegmentEnds,
    /// Triangles in the scene.
    pub triangles: usize,
    /// Segments cast per pass.
    pub segments: usize,
    /// Fastest build, seconds.
    pub build_seconds: f64,
    /// Fastest pass over all segments, seconds (one thread).
    pub trace_seconds: f64,
    /// Million segments per second in the fastest pass (one thread).
    pub mrays_per_second: f64,
    /// Fraction of segments found occluded.
    pub occluded_fraction: f64,
}

/// Measures build time and single-thread any-hit throughput of every backend compiled in, on
/// a seeded random triangle soup with random incoherent segments (both in the unit cube).
///
/// Everything runs on the calling thread, so the figures are per core; Embree's build uses
/// its own worker threads.
pub fn benchmark(settings: &BenchmarkSettings) -> Result<Vec<BenchmarkReport>, VisibilityError> {
    let mut rng = Pcg32::new(settings.seed);
    let triangles = match settings.scene {
        BenchmarkScene::Soup => {
            random_triangle_soup(&mut rng, settings.triangles, settings.triangle_size)
        }
        BenchmarkScene::Room => room(settings.triangles),
    };
    let segments: Vec<(Vec3, Vec3)> = (0..settings.segments)
        .map(|_| match settings.ends {
            SegmentEnds::Volume => (rng.next_vec3(), rng.next_vec3()),
            SegmentEnds::Surface => surface_segment(&mut rng, &triangles),
        })
        .collect();
    let mut out = vec![false; segments.len()];
    let repeats = settings.repeats.max(1);

    let backends = [Backend::Embree, Backend::Bvh]
        .into_iter()
        .filter(|backend| backend.resolve().is_ok());
    let mut reports = Vec::new();
    for backend in backends {
        // Build and trace `repeats` times and keep the best of each (least disturbed run).
        let mut build_seconds = f64::INFINITY;
        let mut trace_seconds = f64::INFINITY;
        let mut name = String::new();
        for _ in 0..repeats {
            let visibility = Visibility::new(&triangles, backend)?;
            build_seconds = build_seconds.min(visibility.build_time().as_secs_f64());
            name = visibility.name().to_owned();
            let start = Instant::now();
            visibility.occluded_many(&segments, &mut out);
            trace_seconds = trace_seconds.min(start.elapsed().as_secs_f64());
        }
        let occluded = out.iter().filter(|&&occluded| occluded).count();
        let report = BenchmarkReport {
            backend,
            name,
            scene: settings.scene,
            ends: settings.ends,
            triangles: triangles.len(),
            segments: segments.len(),
            build_seconds,
            trace_seconds,
            mrays_per_second: segments.len() as f64 / trace_seconds.max(1e-12) / 1e6,
            occluded_fraction: occluded as f64 / segments.len().max(1) as f64,
        };
        tracing::info!(?report, "visibility benchmark");
        reports.push(report);
    }
    Ok(reports)
}

/// `count` triangles, each with vertices drawn from a cube of side `size` around a centre
/// uniform in the unit cube.
fn random_triangle_soup(rng: &mut Pcg32, count: usize, size: f32) -> Vec<[Vec3; 3]> {
    (0..count)
        .map(|_| {
            let centre = rng.next_vec3();
            [(); 3].map(|_| centre + (rng.next_vec3() - Vec3::splat(0.5)) * size)
        })
        .collect()
}

/// A unit room (six walls) with two blocks rotated about the vertical, all faces cut into
/// grids of `2 k^2` triangles, `k` chosen so the total is about `count`.
fn room(count: usize) -> Vec<[Vec3; 3]> {
    // Unit-square faces as (corner, edge u, edge v).
    let mut faces: Vec<(Vec3, Vec3, Vec3)> = vec![
        (Vec3::ZERO, Vec3::X, Vec3::Z), // floor
        (Vec3::Y, Vec3::Z, Vec3::X),    // ceiling
        (Vec3::Z, Vec3::X, Vec3::Y),    // back
        (Vec3::ZERO, Vec3::Y, Vec3::X), // front
        (Vec3::ZERO, Vec3::Z, Vec3::Y), // left
        (Vec3::X, Vec3::Y, Vec3::Z),    // right
    ];
    // Blocks: centre (x, z), half extents, height, rotation about +y.
    for (cx, cz, half, height, angle) in [
        (0.35f32, 0.65f32, 0.15f32, 0.6f32, 0.3f32),
        (0.68, 0.3, 0.15, 0.3, -0.29),
    ] {
        let (sin, cos) = angle.sin_cos();
        let u = Vec3::new(cos, 0.0, sin) * (2.0 * half);
        let w = Vec3::new(-sin, 0.0, cos) * (2.0 * half);
        let up = Vec3::Y * height;
        let base = Vec3::new(cx, 0.0, cz) - (u + w) * 0.5;
        faces.extend([
            (base + up, w, u), // top
            (base, up, u),     // four sides
            (base + u, up, w),
            (base + u + w, up, -u),
            (base + w, up, -w),
        ]);
    }
    let k = ((count as f64 / (2.0 * faces.len() as f64)).sqrt().round() as usize).max(1);
    let step = 1.0 / k as f32;
    let mut triangles = Vec::with_capacity(2 * k * k * faces.len());
    for (corner, u, v) in faces {
        for i in 0..k {
            for j in 0..k {
                let p = |a: usize, b: usize| corner + u * (a as f32 * step) + v * (b as f32 * step);
                triangles.push([p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
                triangles.push([p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
            }
        }
    }
    triangles
}

/// A segment between uniform points on two random triangles of `triangles`, each end moved
/// `1e-4` off its triangle towards the other (or the two volume points if there are none).
fn surface_segment(rng: &mut Pcg32, triangles: &[[Vec3; 3]]) -> (Vec3, Vec3) {
    if triangles.is_empty() {
        return (rng.next_vec3(), rng.next_vec3());
    }
    let point = |rng: &mut Pcg32| {
        let [a, b, c] = triangles[rng.next_u32() as usize % triangles.len()];
        // Uniform on the triangle: fold the unit square onto it.
        let (mut u, mut v) = (rng.next_f32(), rng.next_f32());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        (
            a + (b - a) * u + (c - a) * v,
            (b - a).cross(c - a).normalize_or_zero(),
        )
    };
    let (from, from_normal) = point(rng);
    let (to, to_normal) = point(rng);
    let offset = |normal: Vec3, towards: Vec3| normal * towards.dot(normal).signum() * 1e-4;
    (
        from + offset(from_normal, to - from),
        to + offset(to_normal, from - to),
    )
}

/// PCG32 (O'Neill, pcg-random.org, `pcg32_random_r`): a tiny seeded generator for the
/// benchmark and the tests, so neither needs a random-number crate.
struct Pcg32 {
    state: u64,
    increment: u64,
}

impl Pcg32 {
    fn new(seed: u64) -> Pcg32 {
        // The reference seeding routine, with a fixed stream.
        let mut rng = Pcg32 {
            state: 0,
            increment: (0xda3e_39cb_94b9_5bdb << 1) | 1,
        };
        rng.next_u32();
        rng.state = rng.state.wrapping_add(seed);
        rng.next_u32();
        rng
    }

    fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(self.increment);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }

    /// Uniform in [0, 1), on the 2^-24 grid.
    fn next_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// Uniform in the unit cube [0, 1)^3.
    fn next_vec3(&mut self) -> Vec3 {
        let x = self.next_f32();
        let y = self.next_f32();
        let z = self.next_f32();
        Vec3::new(x, y, z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every backend available here: the BVH, and Embree where its library loads.
    fn backends() -> Vec<Backend> {
        match embree::runtime() {
            Ok(_) => vec![Backend::Embree, Backend::Bvh],
            Err(why) => {
                println!("testing the BVH only: {why}");
                vec![Backend::Bvh]
            }
        }
    }

    /// Whether Embree loads here; if not, says that `test` is skipped and why.
    fn embree_or_skip(test: &str) -> bool {
        let available = embree::runtime().as_ref().map_err(|why| {
            println!("skipping {test}: {why}");
        });
        available.is_ok()
    }

    /// One unit triangle in the plane z = 0, counter-clockwise seen from +z.
    fn unit_triangle() -> [Vec3; 3] {
        [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ]
    }

    #[test]
    fn visibility_is_send_and_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<Visibility>();
    }

    #[test]
    fn backend_parses_prints_and_serialises() {
        for backend in Backend::ALL {
            assert_eq!(backend.to_string().parse::<Backend>(), Ok(backend));
            let json = serde_json::to_string(&backend).expect("serialise");
            assert_eq!(json, format!("\"{backend}\""));
            let back: Backend = serde_json::from_str(&json).expect("deserialise");
            assert_eq!(back, backend);
        }
        assert_eq!(" BVH ".parse::<Backend>(), Ok(Backend::Bvh));
        let error = "optix".parse::<Backend>().expect_err("unknown name");
        assert!(error.to_string().contains("optix"), "{error}");
    }

    #[test]
    fn auto_resolves_to_a_concrete_backend() {
        for backend in backends() {
            let visibility = Visibility::new(&[unit_triangle()], backend).expect("build");
            assert_eq!(visibility.backend(), backend);
        }
        let auto = Visibility::new(&[unit_triangle()], Backend::Auto).expect("build");
        let expected = if Backend::embree_available() {
            Backend::Embree
        } else {
            Backend::Bvh
        };
        assert_eq!(auto.backend(), expected);
        assert_ne!(auto.backend(), Backend::Auto);
        assert!(!auto.name().is_empty());
    }

    #[test]
    fn embree_off_gives_the_bvh_and_says_why() {
        let off = embree::load(&embree::Setting::Off);
        let auto = Visibility::with_embree(&[unit_triangle()], Backend::Auto, &off).expect("build");
        assert_eq!(auto.backend(), Backend::Bvh);
        assert_eq!(auto.name(), "bvh (pure Rust): RADIOSITY_EMBREE=off");
        let bvh = Visibility::with_embree(&[unit_triangle()], Backend::Bvh, &off).expect("build");
        assert_eq!(bvh.name(), "bvh (pure Rust): requested");
        let error = Visibility::with_embree(&[unit_triangle()], Backend::Embree, &off)
            .expect_err("embree is off");
        assert!(
            error.to_string().contains("RADIOSITY_EMBREE=off"),
            "{error}"
        );
    }

    #[test]
    fn embree_requested_from_a_bogus_path_is_a_clear_error() {
        let bogus = embree::load(&embree::Setting::File("/no/such/libembree4.so.4".into()));
        let error = Visibility::with_embree(&[unit_triangle()], Backend::Embree, &bogus)
            .expect_err("no such library");
        assert!(
            matches!(&error, VisibilityError::EmbreeUnavailable { reason }
                if reason.starts_with("RADIOSITY_EMBREE=/no/such/libembree4.so.4: ")),
            "{error:?}"
        );
        let message = error.to_string();
        for words in ["requested", "apt-get install libembree3-3", "`bvh` backend"] {
            assert!(message.contains(words), "{message}");
        }
        // Auto falls back, naming the file that did not load.
        let auto = Visibility::with_embree(&[unit_triangle()], Backend::Auto, &bogus).expect("bvh");
        assert_eq!(auto.backend(), Backend::Bvh);
        assert!(
            auto.name().contains("/no/such/libembree4.so.4"),
            "{}",
            auto.name()
        );
    }

    #[test]
    fn non_finite_triangle_is_rejected_with_its_index() {
        let mut triangles = vec![unit_triangle(); 5];
        triangles[3][1].y = f32::NAN;
        triangles[4][2].x = f32::INFINITY;
        for backend in backends() {
            let error = Visibility::new(&triangles, backend).expect_err("NaN vertex");
            assert!(
                matches!(error, VisibilityError::NonFiniteTriangle { index: 3, .. }),
                "{error:?}"
            );
            assert!(error.to_string().contains("triangle 3"), "{error}");
        }
    }

    #[test]
    fn empty_scene_occludes_nothing() {
        for backend in backends() {
            let visibility = Visibility::new(&[], backend).expect("build");
            assert!(!visibility.occluded(Vec3::ZERO, Vec3::ONE));
        }
    }

    #[test]
    fn triangle_between_points_blocks() {
        for backend in backends() {
            let visibility = Visibility::new(&[unit_triangle()], backend).expect("build");
            let above = Vec3::new(0.25, 0.25, 1.0);
            let below = Vec3::new(0.25, 0.25, -1.0);
            assert!(visibility.occluded(above, below), "{backend}: front side");
            assert!(visibility.occluded(below, above), "{backend}: back side");
            // Oblique, through the interior.
            let oblique = Vec3::new(-0.5, 0.4, -2.0);
            let target = Vec3::new(0.3, 0.2, 0.0);
            assert!(visibility.occluded(oblique, oblique + (target - oblique) * 1.5));
        }
    }

    #[test]
    fn segment_off_the_triangle_is_not_blocked() {
        for backend in backends() {
            let visibility = Visibility::new(&[unit_triangle()], backend).expect("build");
            let above = Vec3::new(0.25, 0.25, 1.0);
            // Stops short of the plane.
            assert!(!visibility.occluded(above, Vec3::new(0.25, 0.25, 1e-3)));
            // Starts beyond it and leads away.
            assert!(!visibility.occluded(Vec3::new(0.25, 0.25, -1e-3), Vec3::new(0.3, 0.3, -1.0)));
            // Crosses the plane outside the triangle.
            assert!(!visibility.occluded(Vec3::new(0.6, 0.6, 1.0), Vec3::new(0.6, 0.6, -1.0)));
            // Parallel to the plane.
            assert!(!visibility.occluded(Vec3::new(-1.0, 0.2, 0.5), Vec3::new(2.0, 0.2, 0.5)));
        }
    }

    #[test]
    fn end_points_offset_off_surfaces_see_each_other() {
        // Two facing unit squares (each two triangles), as a form-factor caller would cast.
        let quad = |z: f32| {
            let corner = |x: f32, y: f32| Vec3::new(x, y, z);
            [
                [corner(0.0, 0.0), corner(1.0, 0.0), corner(1.0, 1.0)],
                [corner(0.0, 0.0), corner(1.0, 1.0), corner(0.0, 1.0)],
            ]
        };
        let triangles: Vec<[Vec3; 3]> = quad(0.0).into_iter().chain(quad(1.0)).collect();
        let offset = 1e-4;
        for backend in backends() {
            let visibility = Visibility::new(&triangles, backend).expect("build");
            let from = Vec3::new(0.3, 0.7, offset);
            let to = Vec3::new(0.8, 0.1, 1.0 - offset);
            assert!(!visibility.occluded(from, to), "{backend}");
            // (Without the offset the hits sit at t = 0 and t = 1 up to rounding, and either
            // answer is possible: that is why callers offset.) A segment that passes through
            // the far square is blocked.
            assert!(
                visibility.occluded(from, Vec3::new(0.8, 0.1, 1.5)),
                "{backend}"
            );
        }
    }

    #[test]
    fn ray_through_shared_edge_and_vertex_is_blocked() {
        // A unit quad split along its diagonal (0,0)-(1,1), plus a fan of 6 triangles around
        // the point (3, 0.5): rays aimed exactly at the shared edge, the shared vertices and
        // the fan centre must not slip through the crack.
        let c = |x: f32, y: f32| Vec3::new(x, y, 0.0);
        let mut triangles = vec![
            [c(0.0, 0.0), c(1.0, 0.0), c(1.0, 1.0)],
            [c(0.0, 0.0), c(1.0, 1.0), c(0.0, 1.0)],
        ];
        let centre = c(3.0, 0.5);
        let rim = |k: usize| {
            let angle = k as f32 * std::f32::consts::TAU / 6.0;
            centre + Vec3::new(angle.cos(), angle.sin(), 0.0) * 0.7
        };
        triangles.extend((0..6).map(|k| [centre, rim(k), rim(k + 1)]));
        let mut targets = vec![c(0.5, 0.5), c(0.25, 0.25), centre];
        // Points along the diagonal that are not exactly representable midpoints.
        targets.extend((1..200).map(|i| {
            let s = i as f32 / 200.0;
            c(s, s)
        }));
        // Points along the fan's spokes.
        targets.extend(
            (0..6)
                .flat_map(|k| (1..50).map(move |i| (k, i as f32 / 50.0)))
                .map(|(k, s)| centre + (rim(k) - centre) * s),
        );
        let mut rng = Pcg32::new(7);
        for backend in backends() {
            let visibility = Visibility::new(&triangles, backend).expect("build");
            for &target in &targets {
                for _ in 0..8 {
                    // Random directions from both sides, through the target and beyond.
                    let tilt = (rng.next_vec3() - Vec3::splat(0.5)) * 2.0;
                    let side = if rng.next_u32() & 1 == 0 { 1.0 } else { -1.0 };
                    let from = target + Vec3::new(tilt.x, tilt.y, side);
                    let to = target + (target - from) * 0.5;
                    assert!(
                        visibility.occluded(from, to),
                        "{backend}: ray {from} -> {to} through {target} slipped through"
                    );
                }
            }
        }
    }

    #[test]
    fn axis_aligned_and_flat_cases() {
        // Segments along coordinate axes (zero direction components) and a triangle whose
        // bounding box is flat.
        for backend in backends() {
            let visibility = Visibility::new(&[unit_triangle()], backend).expect("build");
            assert!(visibility.occluded(Vec3::new(0.2, 0.2, 5.0), Vec3::new(0.2, 0.2, -5.0)));
            assert!(!visibility.occluded(Vec3::new(0.2, 0.2, 5.0), Vec3::new(0.2, 0.2, 0.5)));
            assert!(!visibility.occluded(Vec3::new(-5.0, 0.2, 0.1), Vec3::new(5.0, 0.2, 0.1)));
            assert!(
                !visibility.occluded(Vec3::splat(0.1), Vec3::splat(0.1)),
                "zero length"
            );
            assert!(!visibility.occluded(Vec3::NAN, Vec3::ONE), "non-finite end");
        }
    }

    #[test]
    fn occluded_many_matches_occluded() {
        let mut rng = Pcg32::new(11);
        let triangles = random_triangle_soup(&mut rng, 500, 0.1);
        let segments: Vec<(Vec3, Vec3)> = (0..2000)
            .map(|_| (rng.next_vec3(), rng.next_vec3()))
            .collect();
        for backend in backends() {
            let visibility = Visibility::new(&triangles, backend).expect("build");
            let mut out = vec![false; segments.len()];
            visibility.occluded_many(&segments, &mut out);
            for (&(from, to), &occluded) in segments.iter().zip(&out) {
                assert_eq!(occluded, visibility.occluded(from, to));
            }
            let fraction = out.iter().filter(|&&o| o).count() as f64 / out.len() as f64;
            assert!((0.1..0.9).contains(&fraction), "{backend}: {fraction}");
        }
    }

    #[test]
    fn results_do_not_depend_on_threads() {
        use rayon::prelude::*;
        let mut rng = Pcg32::new(5);
        let triangles = random_triangle_soup(&mut rng, 3000, 0.05);
        let segments: Vec<(Vec3, Vec3)> = (0..20_000)
            .map(|_| (rng.next_vec3(), rng.next_vec3()))
            .collect();
        for backend in backends() {
            let visibility = Visibility::new(&triangles, backend).expect("build");
            let serial: Vec<bool> = segments
                .iter()
                .map(|&(from, to)| visibility.occluded(from, to))
                .collect();
            let parallel: Vec<bool> = segments
                .par_iter()
                .with_max_len(64)
                .map(|&(from, to)| visibility.occluded(from, to))
                .collect();
            assert_eq!(serial, parallel, "{backend}");
        }
    }

    #[test]
    fn embree_and_bvh_agree_in_a_room() {
        if !embree_or_skip("embree_and_bvh_agree_in_a_room") {
            return;
        }
        // Gridded walls and tilted blocks (shared edges everywhere) with segments between
        // offset surface points, the way form factors cast them.
        let triangles = room(8000);
        let embree = Visibility::new(&triangles, Backend::Embree).expect("embree");
        let bvh = Visibility::new(&triangles, Backend::Bvh).expect("bvh");
        let mut rng = Pcg32::new(17);
        let mut occluded = 0;
        for _ in 0..50_000 {
            let (from, to) = surface_segment(&mut rng, &triangles);
            let answer = bvh.occluded(from, to);
            assert_eq!(answer, embree.occluded(from, to), "{from} -> {to}");
            occluded += usize::from(answer);
        }
        assert!((5_000..45_000).contains(&occluded), "{occluded}");
    }

    #[test]
    fn embree_and_bvh_agree_on_random_scenes() {
        if !embree_or_skip("embree_and_bvh_agree_on_random_scenes") {
            return;
        }
        let mut disagreements = 0;
        let mut occluded = 0;
        let mut total = 0;
        for (seed, count, size) in [(1, 3000, 0.05), (2, 20_000, 0.02), (3, 200, 0.3)] {
            let mut rng = Pcg32::new(seed);
            let triangles = random_triangle_soup(&mut rng, count, size);
            let embree = Visibility::new(&triangles, Backend::Embree).expect("embree");
            let bvh = Visibility::new(&triangles, Backend::Bvh).expect("bvh");
            for _ in 0..100_000 {
                let (from, to) = (rng.next_vec3(), rng.next_vec3());
                let answer = bvh.occluded(from, to);
                disagreements += usize::from(answer != embree.occluded(from, to));
                occluded += usize::from(answer);
                total += 1;
            }
        }
        // Both tests are watertight but round differently, so the two could in principle
        // differ on rays that graze an edge to within rounding; none did on these seeds.
        assert_eq!(
            disagreements, 0,
            "of {total} segments ({occluded} occluded)"
        );
        assert!(
            occluded > total / 10 && occluded < total * 9 / 10,
            "{occluded} of {total}"
        );
    }

    #[test]
    #[ignore = "benchmark: cargo test --release --lib visibility_benchmark -- --ignored --nocapture"]
    fn visibility_benchmark() {
        let cases = [
            (BenchmarkScene::Soup, SegmentEnds::Volume),
            (BenchmarkScene::Soup, SegmentEnds::Surface),
            (BenchmarkScene::Room, SegmentEnds::Surface),
        ];
        for (scene, ends) in cases {
            let settings = BenchmarkSettings {
                scene,
                ends,
                ..BenchmarkSettings::default()
            };
            for report in benchmark(&settings).expect("benchmark") {
                println!(
                    "{:<16} {scene:?} of {} triangles, {ends:?} ends: build {:.1} ms, \
                     {:.2} Mrays/s (1 thread), {:.1}% occluded",
                    report.name,
                    report.triangles,
                    report.build_seconds * 1e3,
                    report.mrays_per_second,
                    report.occluded_fraction * 100.0
                );
            }
        }
    }
}
