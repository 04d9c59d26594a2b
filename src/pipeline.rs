//! The whole method in one call: scene -> mesh -> form factors -> solve -> reconstruct,
//! with settings presets, a memory guard before the big allocation, and one report.

use crate::form_factor::edges::PolygonEdges;
use crate::form_factor::{
    self, blockers::Blockers, ElementGeometry, FormFactorReport, FormFactorSettings, FormFactors,
    TransferContext,
};
use crate::memory::{self, MemoryError};
use crate::mesh::basis::{Basis, NodalMesh, SubCells};
use crate::mesh::{self, Mesh, MeshError, MeshReport, Resolution};
use crate::progress::Progress;
use crate::reconstruct::{self, ElementSolution, LitMesh, ReconstructReport, ReconstructSettings};
use crate::scene::Scene;
use crate::solve::escape::{self, EscapeCheck};
use crate::solve::hierarchical::{
    self, HierarchicalSettings, HierarchicalSolution, HierarchyReport,
};
use crate::solve::{
    self, Factorization, Method, Solution, SolveError, SolveReport, SolverSettings, System,
};
use crate::visibility::{Backend, Visibility, VisibilityError};
use glam::Vec3;
use std::time::Instant;

/// Named quality presets. The figures are the Cornell box's probe error against the
/// path-traced reference and the whole `render`'s time on one core, with the default
/// solver (hierarchical, for constant elements).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Quality {
    /// Quick look: coarse links (tolerance 1e-2), averaged vertices: 6.0 % in 0.35 s.
    Preview,
    /// Validated default: link tolerance 3e-3, a gathered display of 2,000 elements:
    /// 0.97 % in 2.1 s.
    Default,
    /// Finer: link tolerance 1.5e-3, 4,000 display elements: 0.71 % in 4.0 s.
    High,
    /// Link tolerance 7e-4, 16,000 display elements, 16 display rays: 0.49 % in 8.6 s.
    /// With the dense method (`--solver gauss-seidel`): 0.30 % in about 3 minutes, 1 GiB.
    Reference,
}

impl std::str::FromStr for Quality {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "preview" => Ok(Quality::Preview),
            "default" => Ok(Quality::Default),
            "high" => Ok(Quality::High),
            "reference" => Ok(Quality::Reference),
            _ => Err(format!(
                "unknown quality '{s}' (preview, default, high, reference)"
            )),
        }
    }
}

/// Everything that controls a solution.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// Mesh resolution.
    pub resolution: Resolution,
    /// Form factor estimation.
    pub form_factors: FormFactorSettings,
    /// Ray-casting backend.
    pub visibility: Backend,
    /// Solver.
    pub solver: SolverSettings,
    /// Hierarchical solver (when `solver.method` is hierarchical).
    pub hierarchy: HierarchicalSettings,
    /// Vertex reconstruction.
    pub reconstruct: ReconstructSettings,
    /// How radiosity varies inside an element (dense solvers). Default constant. With a
    /// higher-order basis `reconstruct`'s gather takes the basis's field as its source, and
    /// its average stands for the field itself: the nodes are the display's vertices.
    #[serde(default)]
    pub basis: Basis,
    /// Adaptive refinement passes (bilinear basis): after each solve the elements that
    /// hold most of the estimated error are split and the scene is solved again. Default 0.
    #[serde(default)]
    pub adaptive_passes: usize,
    /// Memory limit in bytes; `None`: 80 % of the memory available at start.
    pub memory_limit: Option<u64>,
}

impl Default for Settings {
    fn default() -> Self {
        Settings::preset(Quality::Default)
    }
}

impl Settings {
    /// The settings of a quality preset.
    pub fn preset(quality: Quality) -> Self {
        // Display elements, shadow rays per element pair or link, per display point, the
        // display's reconstruction and refinement, and the hierarchical link tolerance.
        let (elements, rays, display_rays, method, subdivision, link_tolerance) = match quality {
            Quality::Preview => (400, 4, 4, reconstruct::Method::Average, 1, 1e-2),
            Quality::Default => (2000, 4, 4, reconstruct::Method::Gather, 2, 3e-3),
            Quality::High => (4000, 4, 4, reconstruct::Method::Gather, 2, 1.5e-3),
            Quality::Reference => (16000, 4, 16, reconstruct::Method::Gather, 2, 7e-4),
        };
        Settings {
            resolution: Resolution::ElementCount(elements),
            form_factors: FormFactorSettings {
                shadow_rays: rays,
                ..Default::default()
            },
            visibility: Backend::Auto,
            solver: SolverSettings::default(),
            hierarchy: HierarchicalSettings {
                link_tolerance,
                shadow_rays: rays,
                ..Default::default()
            },
            reconstruct: ReconstructSettings {
                method,
                display_subdivision: subdivision,
                shadow_rays: display_rays,
            },
            basis: Basis::Constant,
            adaptive_passes: 0,
            memory_limit: None,
        }
    }
}

/// Changes to a preset, as given on the command line or in a scene file: each field left
/// `None` keeps the preset's value. Applied in order (a scene file's, then the command
/// line's), later values win.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Overrides {
    /// Quality preset the rest changes.
    pub quality: Option<Quality>,
    /// Target number of elements.
    pub elements: Option<usize>,
    /// Target element edge length, m.
    pub element_size: Option<f64>,
    /// Solver.
    pub solver: Option<Method>,
    /// Relative residual at which the solver stops.
    pub tolerance: Option<f64>,
    /// Most solver sweeps.
    pub max_iterations: Option<usize>,
    /// Hierarchical solver: tolerance of a link's error.
    pub link_tolerance: Option<f64>,
    /// Hierarchical solver: smallest patch edge as a fraction of the scene's diagonal.
    pub min_edge: Option<f64>,
    /// Shadow rays per element pair, link or display point.
    pub shadow_rays: Option<usize>,
    /// Receiver quadrature: N x N points per element.
    pub receiver_points: Option<usize>,
    /// Vertex reconstruction.
    pub reconstruct: Option<reconstruct::Method>,
    /// Display mesh refinement for the gather.
    pub display_subdivision: Option<usize>,
    /// How radiosity varies inside an element.
    pub basis: Option<Basis>,
    /// Adaptive refinement passes (bilinear basis).
    pub adapt: Option<usize>,
    /// Ray-casting backend.
    pub backend: Option<Backend>,
    /// Memory limit, bytes (in a file also as text: "4GiB", "500MiB").
    #[serde(default, deserialize_with = "crate::memory::deserialize_bytes")]
    pub memory_limit: Option<u64>,
    /// Seed of the shadow-ray sampling.
    pub seed: Option<u64>,
}

impl Overrides {
    /// `self`, with every value `later` sets taking its place.
    pub fn then(&self, later: &Overrides) -> Overrides {
        macro_rules! pick {
            ($($f:ident),*) => { Overrides { $($f: later.$f.or(self.$f)),* } };
        }
        pick!(
            quality,
            elements,
            element_size,
            solver,
            tolerance,
            max_iterations,
            link_tolerance,
            min_edge,
            shadow_rays,
            receiver_points,
            reconstruct,
            display_subdivision,
            basis,
            adapt,
            backend,
            memory_limit,
            seed
        )
    }

    /// Checks the values no run could use (a count of zero, a size or tolerance that is not
    /// a positive number), which the stages would otherwise refuse only when they run:
    /// scene files check their `[settings]` so, to say where the mistake is written.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |name: &str, value: Option<f64>| match value {
            Some(x) if !(x.is_finite() && x > 0.0) => {
                Err(format!("{name} must be a positive number, not {x}"))
            }
            _ => Ok(()),
        };
        positive("element_size", self.element_size)?;
        positive("link_tolerance", self.link_tolerance)?;
        positive("min_edge", self.min_edge)?;
        if let Some(t) = self.tolerance.filter(|t| !(*t > 0.0 && *t < 1.0)) {
            return Err(format!("tolerance must be in (0, 1), not {t}"));
        }
        for (name, value) in [
            ("elements", self.elements),
            ("max_iterations", self.max_iterations),
        ] {
            if value == Some(0) {
                return Err(format!("{name} must be at least 1"));
            }
        }
        if let Some(n) = self.shadow_rays.filter(|&n| n > MAX_SHADOW_RAYS) {
            return Err(format!(
                "shadow_rays must be at most {MAX_SHADOW_RAYS}, not {n}"
            ));
        }
        if let Some(n) = self.receiver_points.filter(|&n| n > MAX_RECEIVER_POINTS) {
            return Err(format!(
                "receiver_points must be at most {MAX_RECEIVER_POINTS}, not {n}"
            ));
        }
        if let Some(n) = self.adapt.filter(|&n| n > MAX_ADAPTIVE_PASSES) {
            return Err(format!(
                "adapt must be at most {MAX_ADAPTIVE_PASSES} passes, not {n}"
            ));
        }
        Ok(())
    }

    /// The preset (default quality unless set), with these changes.
    pub fn settings(&self) -> Settings {
        let mut s = Settings::preset(self.quality.unwrap_or(Quality::Default));
        if let Some(n) = self.elements {
            s.resolution = Resolution::ElementCount(n);
        }
        if let Some(h) = self.element_size {
            s.resolution = Resolution::ElementSize(h);
        }
        if let Some(m) = self.solver {
            s.solver.method = m;
        }
        if let Some(t) = self.tolerance {
            s.solver.tolerance = Some(t);
        }
        if let Some(m) = self.max_iterations {
            s.solver.max_iterations = m;
        }
        if let Some(r) = self.shadow_rays {
            s.form_factors.shadow_rays = r;
            s.reconstruct.shadow_rays = r;
            s.hierarchy.shadow_rays = r;
        }
        if let Some(t) = self.link_tolerance {
            s.hierarchy.link_tolerance = t;
        }
        if let Some(e) = self.min_edge {
            s.hierarchy.min_edge = e;
        }
        if let Some(q) = self.receiver_points {
            s.form_factors.receiver_points = q;
        }
        if let Some(m) = self.reconstruct {
            s.reconstruct.method = m;
        }
        if let Some(k) = self.display_subdivision {
            s.reconstruct.display_subdivision = k;
        }
        if let Some(b) = self.basis {
            s.basis = b;
        }
        if let Some(n) = self.adapt {
            s.adaptive_passes = n;
        }
        if let Some(b) = self.backend {
            s.visibility = b;
        }
        if let Some(seed) = self.seed {
            s.form_factors.seed = seed;
            s.hierarchy.seed = seed;
        }
        s.memory_limit = self.memory_limit.or(s.memory_limit);
        s
    }
}

/// Errors of the pipeline.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Meshing failed.
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// The ray caster could not be built.
    #[error(transparent)]
    Visibility(#[from] VisibilityError),
    /// The job would not fit in memory.
    #[error(transparent)]
    Memory(#[from] MemoryError),
    /// The solver failed.
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// The settings do not go together.
    #[error("invalid settings: {0}")]
    Settings(String),
}

/// Seconds spent per stage.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    /// Meshing.
    pub mesh: f64,
    /// Building the ray caster and blocker lists.
    pub visibility: f64,
    /// Form factors.
    pub form_factors: f64,
    /// Solving.
    pub solve: f64,
    /// Reconstruction.
    pub reconstruct: f64,
}

/// One solve of an adaptive run.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AdaptivePass {
    /// Elements.
    pub elements: usize,
    /// Nodes (the unknowns), hanging nodes included.
    pub nodes: usize,
    /// Nodes hanging on an unsplit neighbour's edge, constrained to it.
    pub hanging: usize,
    /// Estimated relative RMS error, what refinement follows
    /// ([`crate::mesh::basis::ErrorEstimate::relative_rms`]).
    pub estimate: f64,
    /// Node coupling and solve, s.
    pub seconds: f64,
}

/// Most adaptive refinement passes a run accepts: each may multiply the element count.
pub const MAX_ADAPTIVE_PASSES: usize = 8;

/// Most shadow rays a run accepts per element pair, link or display vertex and source: the
/// probe error stops falling long before (the reference preset takes 4, the display 16),
/// and every ray costs time.
pub const MAX_SHADOW_RAYS: usize = 4096;

/// Most receiver points a run accepts along an element's side (`N x N` in all): the kernel
/// is evaluated at each for every source.
pub const MAX_RECEIVER_POINTS: usize = 32;

/// Refuses the ray and quadrature counts that would make a run take days for no gain in
/// accuracy, naming the setting and its limit.
fn check_counts(settings: &Settings) -> Result<(), Error> {
    let rays = [
        ("form factors", settings.form_factors.shadow_rays),
        ("display", settings.reconstruct.shadow_rays),
        ("hierarchy", settings.hierarchy.shadow_rays),
    ];
    for (stage, n) in rays {
        if n > MAX_SHADOW_RAYS {
            return Err(Error::Settings(format!(
                "{n} shadow rays ({stage}) is more than the {MAX_SHADOW_RAYS} a run accepts (the presets take 4, and 16 for the display)"
            )));
        }
    }
    let n = settings.form_factors.receiver_points;
    if n > MAX_RECEIVER_POINTS {
        return Err(Error::Settings(format!(
            "{n} receiver points a side is more than the {MAX_RECEIVER_POINTS} a run accepts; refine the mesh (--elements) instead"
        )));
    }
    Ok(())
}

/// What a run did, stage by stage.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Report {
    /// Scene name.
    pub scene: String,
    /// Input polygons.
    pub polygons: usize,
    /// What building the scene dropped or split.
    pub input: crate::scene::SceneReport,
    /// Meshing.
    pub mesh: MeshReport,
    /// Ray-casting backend that ran and why ([`Visibility::name`]), e.g.
    /// `embree 3.13.5 (libembree3.so.3)` or `bvh (pure Rust): RADIOSITY_EMBREE=off`.
    pub visibility_backend: String,
    /// Form factors (dense solvers).
    pub form_factors: FormFactorReport,
    /// Nodes and links (hierarchical solver).
    pub hierarchy: Option<HierarchyReport>,
    /// Solver.
    pub solve: SolveReport,
    /// The light the solution lets escape, against what rays find leaving the scene.
    pub escape: EscapeCheck,
    /// What the run chose on its own, for people (`auto` solving again densely).
    pub notes: Vec<String>,
    /// Reconstruction.
    pub reconstruct: ReconstructReport,
    /// Estimated bytes of the solution: the form factor matrix (and factorization) of the
    /// dense solvers, the hierarchy and display mesh of the hierarchical one.
    pub estimated_bytes: u64,
    /// Peak resident memory of the process, bytes (0 where unknown).
    pub peak_memory_bytes: u64,
    /// Higher-order bases: how far the solution departs from its next lower order.
    pub error_estimate: Option<crate::mesh::basis::ErrorEstimate>,
    /// Adaptive refinement: each solve, first to last (empty without adaptive passes).
    pub adaptive: Vec<AdaptivePass>,
    /// Time per stage, s.
    pub seconds: StageTimes,
}

/// A solved scene.
pub struct Output {
    /// Solution mesh: the elements (dense solvers) or the hierarchy's leaves.
    pub mesh: Mesh,
    /// Form factors, kept for relighting and analysis (dense solvers).
    pub form_factors: Option<FormFactors>,
    /// Nodes, links and node radiosity (hierarchical solver).
    pub hierarchy: Option<HierarchicalSolution>,
    /// Nodes of a higher-order basis (`None` for constant elements).
    pub nodes: Option<NodalMesh>,
    /// Radiosity of each element of `mesh`, or of each node of `nodes`.
    pub solution: Solution,
    /// Display mesh with vertex radiosity.
    pub lit: LitMesh,
    /// What was done.
    pub report: Report,
}

/// Bytes a dense solve of `n` elements needs with these settings.
pub fn estimate_bytes(n: usize, method: Method) -> u64 {
    let direct = if method == Method::Direct {
        Factorization::bytes_for(n, 3)
    } else {
        0
    };
    FormFactors::bytes_for(n) + direct
}

/// Fails when `n` elements would not fit under `limit` bytes.
pub fn check_memory(n: usize, method: Method, limit: u64) -> Result<u64, MemoryError> {
    let needed = estimate_bytes(n, method);
    if needed <= limit {
        return Ok(needed);
    }
    let per_square = estimate_bytes(1, method) as f64;
    let fit = (limit as f64 / per_square).sqrt().floor() as usize;
    Err(MemoryError {
        advice: fewer_elements(fit),
        what: if method == Method::Direct {
            "the dense form factor matrix and its LU factorization".into()
        } else {
            "the dense form factor matrix".into()
        },
        elements: n,
        needed,
        limit,
    })
}

/// Triangles of every polygon (fans), for the ray caster.
pub fn scene_triangles(scene: &Scene) -> Vec<[Vec3; 3]> {
    scene
        .polygons
        .iter()
        .flat_map(|p| {
            (1..p.vertices.len() - 1)
                .map(move |k| [p.vertices[0], p.vertices[k], p.vertices[k + 1]])
        })
        .collect()
}

/// Runs the method on a scene. With the solver `auto` on constant elements, a hierarchical
/// solution that loses light (its [`EscapeCheck`] warns) is solved again with Gauss-Seidel
/// on the dense matrix, where that has at most [`AUTO_DENSE_ELEMENTS`] elements and fits
/// in memory, and kept where its own account is the better; the report's notes say so.
pub fn run(scene: &Scene, settings: &Settings, progress: &Progress) -> Result<Output, Error> {
    let out = run_checked(scene, settings, progress)?;
    if let Some(w) = &out.report.escape.warning {
        tracing::warn!("{w}");
    }
    for n in &out.report.notes {
        tracing::info!("{n}");
    }
    Ok(out)
}

/// [`run`], before its warnings are logged.
fn run_checked(scene: &Scene, settings: &Settings, progress: &Progress) -> Result<Output, Error> {
    let auto_checks = settings.solver.method == Method::Auto;
    let method = settings.solver.method.resolve(settings.basis);
    let settings = &Settings {
        solver: SolverSettings {
            method,
            ..settings.solver.clone()
        },
        ..settings.clone()
    };
    check_counts(settings)?;
    if settings.adaptive_passes > MAX_ADAPTIVE_PASSES {
        return Err(Error::Settings(format!(
            "at most {MAX_ADAPTIVE_PASSES} adaptive passes, not {}",
            settings.adaptive_passes
        )));
    }
    if settings.adaptive_passes > 0 && settings.basis != Basis::Bilinear {
        return Err(Error::Settings(format!(
            "adaptive refinement needs the bilinear basis (--basis bilinear), not {}",
            settings.basis
        )));
    }
    if method == Method::Hierarchical {
        if settings.basis != Basis::Constant {
            return Err(Error::Settings(format!(
                "the {} basis needs a dense solver (--solver gauss-seidel, jacobi, progressive or direct); the hierarchical solver uses constant elements",
                settings.basis
            )));
        }
        let out = run_hierarchical(scene, settings, progress)?;
        if out.report.escape.warning.is_none() {
            return Ok(out);
        }
        let lost = out.report.escape.lost;
        // `auto` checks the hierarchy's answer: where it drops light that a dense matrix
        // of the scene would keep, and the matrix is small, it solves again densely. (The
        // plan of the polygons whole: the dense run cuts the footprints out itself.)
        let (_, planned) = mesh::Domain::whole(scene).plan(settings.resolution)?;
        let limit = settings.memory_limit.unwrap_or_else(memory::default_limit);
        let dense = Method::GaussSeidel;
        if auto_checks && planned <= AUTO_DENSE_ELEMENTS && estimate_bytes(planned, dense) <= limit
        {
            let settings = &Settings {
                solver: SolverSettings {
                    method: dense,
                    ..settings.solver.clone()
                },
                ..settings.clone()
            };
            let mut again = run_dense(scene, settings, progress)?;
            // The dense answer is taken only where its own account is the better.
            if again.report.escape.lost.abs() >= lost.abs() {
                let mut out = out;
                out.report.notes.push(format!(
                    "auto: the hierarchical solution lost {:.1} % of the light leaving the surfaces; {dense} on {} elements, tried, was no better ({:+.1} %)",
                    100.0 * lost,
                    again.report.mesh.elements,
                    100.0 * again.report.escape.lost
                ));
                return Ok(out);
            }
            again.report.notes.push(format!(
                "auto: the hierarchical solution lost {:.1} % of the light leaving the surfaces; solved again with {dense} on {} elements",
                100.0 * lost,
                again.report.mesh.elements
            ));
            return Ok(again);
        }
        Ok(out)
    } else if settings.basis != Basis::Constant {
        run_nodal(scene, settings, progress)
    } else {
        run_dense(scene, settings, progress)
    }
}

/// Most elements at which `auto` solves again with the dense method a scene whose
/// hierarchical solution loses light ([`escape`]): a 64 MiB matrix, about as long again
/// as the hierarchy on the zoo's curved enclosures at the default preset.
pub const AUTO_DENSE_ELEMENTS: usize = 4096;

/// The advice of a job with too many elements: `fit` is the most that fit.
fn fewer_elements(fit: usize) -> String {
    format!("at most {fit} elements fit: use --elements {fit} (or a larger --element-size, or raise --memory-limit)")
}

/// Link tolerance at which [`estimate_hierarchical_bytes`]'s figures were measured.
const MEASURED_LINK_TOLERANCE: f64 = 3e-3;

/// How the hierarchy's memory grows as the link tolerance `t` tightens, `(3e-3 / t)^0.7`
/// below 3e-3 (looser tolerances take no credit). From 3e-3 to 7e-4 the peak grew 2.3
/// times on `room-10k` (67 to 157 MiB), 1.8 times on `room-100k` (239 to 430 MiB) and 2.7
/// times on the Cornell box (71 to 190 MiB); the factor is 2.8.
fn links_growth(t: f64) -> f64 {
    (MEASURED_LINK_TOLERANCE / t).max(1.0).powf(LINKS_EXPONENT)
}

/// The exponent of [`links_growth`].
const LINKS_EXPONENT: f64 = 0.7;

/// Bytes a hierarchical run's display mesh takes per element.
const DISPLAY_BYTES: u64 = 256;

/// Bytes a hierarchical solution of `scene` is expected to need at link tolerance
/// `link_tolerance`, with a display mesh of `display` elements: a fixed part (the ray
/// caster's and the program's own) and nodes, links and per-node values for each input
/// polygon, both growing as the tolerance tightens (as `(3e-3 / t)^0.7` below 3e-3), and
/// the display mesh. The rooms' peaks at 3e-3 are 1.9 KiB per polygon at 930k polygons and
/// 2.7 KiB at 93k (1.76 GiB and 254 MiB, against 3.05 GiB and 370 MiB estimated): other
/// scenes split their polygons more or less, so the margin is kept.
pub fn estimate_hierarchical_bytes(scene: &Scene, display: usize, link_tolerance: f64) -> u64 {
    let links = ((64 << 20) + 3200 * scene.polygons.len() as u64) as f64;
    (links * links_growth(link_tolerance)) as u64 + DISPLAY_BYTES * display as u64
}

/// What to change when a hierarchical job of `display` elements at link tolerance `t` does
/// not fit under `limit` bytes: fewer display elements where the hierarchy alone fits, else
/// a looser tolerance where one would do, else more memory.
fn hierarchical_advice(scene: &Scene, display: usize, t: f64, limit: u64) -> String {
    let hierarchy = estimate_hierarchical_bytes(scene, 0, t);
    if hierarchy < limit {
        return fewer_elements(((limit - hierarchy) / DISPLAY_BYTES) as usize);
    }
    let (base, shown) = (
        estimate_hierarchical_bytes(scene, 0, MEASURED_LINK_TOLERANCE),
        DISPLAY_BYTES * display as u64,
    );
    if base + shown < limit {
        // links_growth(t') = (limit - display) / base, solved for t'.
        let growth = (limit - shown) as f64 / base as f64;
        let fits = MEASURED_LINK_TOLERANCE / growth.powf(1.0 / LINKS_EXPONENT);
        return format!(
            "use --link-tolerance {:.1e} or looser (or raise --memory-limit)",
            fits * 1.05
        );
    }
    format!(
        "the hierarchy alone needs {} at any link tolerance: raise --memory-limit",
        memory::human(base)
    )
}

/// Hierarchical radiosity: links instead of a matrix, evaluated at the display mesh.
fn run_hierarchical(
    scene: &Scene,
    settings: &Settings,
    progress: &Progress,
) -> Result<Output, Error> {
    let mut seconds = StageTimes::default();
    // Refuse before allocating what would not fit, the display mesh included.
    let limit = settings.memory_limit.unwrap_or_else(memory::default_limit);
    let (h, planned) = mesh::Domain::whole(scene).plan(settings.resolution)?;
    let tolerance = settings.hierarchy.link_tolerance;
    let estimated_bytes = estimate_hierarchical_bytes(scene, planned, tolerance);
    if estimated_bytes > limit {
        return Err(MemoryError {
            what: "the hierarchy and display mesh".into(),
            elements: planned,
            needed: estimated_bytes,
            limit,
            advice: hierarchical_advice(scene, planned, tolerance, limit),
        }
        .into());
    }
    let t = Instant::now();
    let visibility = Visibility::new(&scene_triangles(scene), settings.visibility)?;
    seconds.visibility = t.elapsed().as_secs_f64();

    let (solved, solve_report) = hierarchical::solve(
        scene,
        &visibility,
        &settings.hierarchy,
        &settings.solver,
        progress,
    )?;
    seconds.form_factors = solved.report.refine_seconds;
    seconds.solve = solve_report.seconds - solved.report.refine_seconds;

    // The display follows the leaves (merged where alike), split further to the
    // resolution's element size, and is made conforming so that neighbours split to
    // different depths leave no cracks.
    let t = Instant::now();
    let (cells, shown) = reconstruct::hierarchical::display_cells(&solved, h as f32);
    let (display, cell_of) = mesh::conforming(scene, &cells, mesh::EdgePoints::Midpoints);
    drop(cells);
    let mesh_report = MeshReport {
        elements: display.elements.len(),
        nodes: display.nodes.len(),
        element_size: h,
        footprints: solved.report.footprints,
    };
    seconds.mesh = t.elapsed().as_secs_f64();

    let (lit, reconstruct_report) = match settings.reconstruct.method {
        reconstruct::Method::Average => {
            let t = Instant::now();
            let values: Vec<[f64; 3]> = cell_of
                .iter()
                .map(|&c| solved.radiosity[shown[c as usize] as usize])
                .collect();
            reconstruct::averaged(&display, &values, t)
        }
        reconstruct::Method::Gather => reconstruct::gather_hierarchical(
            &solved,
            &display,
            &visibility,
            settings.reconstruct.shadow_rays,
            settings.hierarchy.seed,
            progress,
        ),
    };
    seconds.reconstruct = reconstruct_report.seconds;

    let (mesh, ids) = solved.hierarchy.leaf_mesh(scene);
    let radiosity = ids
        .iter()
        .map(|&id| solved.radiosity[id as usize])
        .collect();
    let report = Report {
        scene: scene.name.clone(),
        polygons: scene.polygons.len(),
        input: scene.report.clone(),
        mesh: mesh_report,
        visibility_backend: visibility.name().to_string(),
        form_factors: FormFactorReport {
            rays: solved.report.rays,
            seconds: solved.report.refine_seconds,
            ..Default::default()
        },
        hierarchy: Some(solved.report.clone()),
        escape: escape_check(&lit, &solve_report, &visibility, settings.hierarchy.seed),
        solve: solve_report.clone(),
        reconstruct: reconstruct_report,
        estimated_bytes,
        peak_memory_bytes: memory::peak_bytes().unwrap_or(0),
        error_estimate: None,
        adaptive: Vec::new(),
        notes: Vec::new(),
        seconds,
    };
    Ok(Output {
        mesh,
        form_factors: None,
        hierarchy: Some(solved),
        nodes: None,
        solution: Solution {
            radiosity,
            report: solve_report,
        },
        lit,
        report,
    })
}

/// The dense method: a full form factor matrix and one of the matrix solvers.
fn run_dense(scene: &Scene, settings: &Settings, progress: &Progress) -> Result<Output, Error> {
    let mut seconds = StageTimes::default();

    // Refuse before allocating what would not fit: the matrix, before even the mesh.
    let limit = settings.memory_limit.unwrap_or_else(memory::default_limit);
    let domain = mesh::Domain::cut(scene);
    let (h, planned) = domain.plan(settings.resolution)?;
    check_memory(planned, settings.solver.method, limit)?;

    // Mesh.
    let t = Instant::now();
    let (mesh, mesh_report) = domain.mesh(Resolution::ElementSize(h))?;
    seconds.mesh = t.elapsed().as_secs_f64();
    let estimated_bytes = check_memory(mesh.elements.len(), settings.solver.method, limit)?;

    // Visibility.
    let t = Instant::now();
    let visibility = Visibility::new(&scene_triangles(scene), settings.visibility)?;
    let blockers = Blockers::new(scene);
    seconds.visibility = t.elapsed().as_secs_f64();
    tracing::info!("visibility backend: {}", visibility.name());

    // Form factors.
    let geometry = ElementGeometry::of_mesh(&mesh);
    let offset = 1e-5 * scene.diagonal() as f64;
    let edges = PolygonEdges::new(scene, &mesh);
    let context = TransferContext {
        visibility: &visibility,
        blockers: &blockers,
        shadow_rays: settings.form_factors.shadow_rays,
        offset,
        edges: &edges,
    };
    let (form_factors, ff_report) =
        form_factor::compute(&mesh, &geometry, &context, &settings.form_factors, progress);
    seconds.form_factors = ff_report.seconds;

    // Solve.
    let system = System::new(&form_factors, &mesh, scene);
    let solution = solve::solve(&system, &settings.solver, progress)?;
    seconds.solve = solution.report.seconds;

    // Reconstruct, on a display without T-vertices: the pieces a polygon is cut into are
    // gridded apart, so their nodes do not meet along the cuts.
    let conforming =
        |m: &Mesh| mesh::conforming(scene, &mesh::split_cells(m, 0), mesh::EdgePoints::Anywhere);
    let (lit, reconstruct_report) = match settings.reconstruct.method {
        reconstruct::Method::Average => {
            let t = Instant::now();
            let (display, element_of) = conforming(&mesh);
            let values: Vec<[f64; 3]> = (element_of.iter())
                .map(|&e| solution.radiosity[e as usize])
                .collect();
            reconstruct::averaged(&display, &values, t)
        }
        reconstruct::Method::Gather => {
            let k = settings.reconstruct.display_subdivision.max(1);
            let finer;
            let display = if k == 1 {
                &mesh
            } else {
                finer = domain
                    .mesh(Resolution::ElementSize(mesh.element_size / k as f64))?
                    .0;
                &finer
            };
            let (display, _) = conforming(display);
            let context = TransferContext {
                shadow_rays: settings.reconstruct.shadow_rays,
                ..context
            };
            let source = ElementSolution {
                geometry: &geometry,
                radiosity: &solution.radiosity,
            };
            reconstruct::gather(
                scene,
                &display,
                &source,
                &context,
                settings.form_factors.seed,
                progress,
            )
        }
    };
    seconds.reconstruct = reconstruct_report.seconds;

    let report = Report {
        scene: scene.name.clone(),
        polygons: scene.polygons.len(),
        input: scene.report.clone(),
        mesh: mesh_report,
        visibility_backend: visibility.name().to_string(),
        form_factors: ff_report,
        hierarchy: None,
        escape: escape_check(
            &lit,
            &solution.report,
            &visibility,
            settings.form_factors.seed,
        ),
        solve: solution.report.clone(),
        reconstruct: reconstruct_report,
        estimated_bytes,
        peak_memory_bytes: memory::peak_bytes().unwrap_or(0),
        error_estimate: None,
        adaptive: Vec::new(),
        notes: Vec::new(),
        seconds,
    };
    Ok(Output {
        mesh,
        form_factors: Some(form_factors),
        hierarchy: None,
        nodes: None,
        solution,
        lit,
        report,
    })
}

/// The dense method with a higher-order basis: collocation at the nodes, the node coupling
/// as the matrix, the same solvers, and the nodal values as the lit mesh's vertices. With
/// adaptive passes, the elements holding most of the estimated error are split after each
/// solve (their new edge midpoints constrained to the unsplit neighbours' edges) and the
/// scene is solved again on the refined mesh.
fn run_nodal(scene: &Scene, settings: &Settings, progress: &Progress) -> Result<Output, Error> {
    let mut seconds = StageTimes::default();
    let limit = settings.memory_limit.unwrap_or_else(memory::default_limit);
    let t = Instant::now();
    let (mut mesh, _) = mesh::Domain::whole(scene).mesh(settings.resolution)?;
    seconds.mesh = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let visibility = Visibility::new(&scene_triangles(scene), settings.visibility)?;
    let blockers = Blockers::new(scene);
    seconds.visibility = t.elapsed().as_secs_f64();
    tracing::info!("visibility backend: {}", visibility.name());

    let mut adaptive = Vec::new();
    loop {
        // Nodes and the sub-cells that integrate the basis.
        let t = Instant::now();
        let nodal = NodalMesh::new(&mesh, settings.basis);
        let m = settings.basis.subcells();
        let cells = SubCells::new(&mesh, settings.basis, m);
        let node_areas = cells.node_areas(&nodal);
        let mesh_report = MeshReport {
            elements: mesh.elements.len(),
            nodes: nodal.len(),
            element_size: mesh.element_size,
            footprints: 0,
        };
        seconds.mesh += t.elapsed().as_secs_f64();

        // Refuse before allocating what would not fit: the matrix is nodes x nodes.
        let estimated_bytes = check_memory(nodal.len(), settings.solver.method, limit)?;

        // Node coupling: the element's shadow rays are shared among its sub-cells.
        let geometry = ElementGeometry::of_mesh(&cells.mesh);
        let edges = PolygonEdges::new(scene, &cells.mesh);
        let context = TransferContext {
            visibility: &visibility,
            blockers: &blockers,
            shadow_rays: settings.form_factors.shadow_rays.div_ceil(m * m),
            offset: 1e-5 * scene.diagonal() as f64,
            edges: &edges,
        };
        let (coupling, ff_report) = form_factor::nodal::compute(
            &mesh,
            &nodal,
            &cells,
            &geometry,
            &context,
            settings.form_factors.seed,
            progress,
        );
        seconds.form_factors += ff_report.seconds;

        // Solve on the nodes; hanging nodes take exactly the value their edge shows.
        let system = System::nodal(&coupling, &nodal, &node_areas, scene);
        let mut solution = solve::solve(&system, &settings.solver, progress)?;
        nodal.apply_constraints(&mut solution.radiosity);
        seconds.solve += solution.report.seconds;
        let error_estimate = nodal.error_estimate(&mesh, &solution.radiosity);
        let mut marked = Vec::new();
        if let (Some(e), true) = (&error_estimate, settings.adaptive_passes > 0) {
            adaptive.push(AdaptivePass {
                elements: mesh.elements.len(),
                nodes: nodal.len(),
                hanging: nodal.constraints.len(),
                estimate: e.relative_rms,
                seconds: ff_report.seconds + solution.report.seconds,
            });
            if adaptive.len() <= settings.adaptive_passes {
                marked = mesh::basis::marked(&mesh, &nodal, &solution.radiosity, &e.elements);
            }
        }
        if marked.contains(&true) {
            tracing::info!(
                pass = adaptive.len(),
                nodes = nodal.len(),
                split = marked.iter().filter(|&&m| m).count(),
                "adaptive refinement"
            );
            let t = Instant::now();
            mesh = mesh::refine(scene, &mesh, &marked);
            seconds.mesh += t.elapsed().as_secs_f64();
            continue;
        }

        // Reconstruct: the nodes as the vertices, or a gather from the field (the sub-cells
        // that integrated the basis, as sources) at the vertices of the elements split
        // until their edges are `display_subdivision` times shorter.
        let (lit, reconstruct_report) = match settings.reconstruct.method {
            reconstruct::Method::Average => {
                reconstruct::nodal::nodal(&mesh, &nodal, &solution.radiosity, Instant::now())
            }
            reconstruct::Method::Gather => {
                let t = Instant::now();
                let k = settings.reconstruct.display_subdivision.max(1);
                let levels = k.next_power_of_two().trailing_zeros() as usize;
                let (display, _) = mesh::conforming(
                    scene,
                    &mesh::split_cells(&mesh, levels),
                    mesh::EdgePoints::Midpoints,
                );
                seconds.mesh += t.elapsed().as_secs_f64();
                let context = TransferContext {
                    shadow_rays: settings.reconstruct.shadow_rays.div_ceil(m * m),
                    ..context
                };
                let values = cells.values(&nodal, &solution.radiosity);
                let source = ElementSolution {
                    geometry: &geometry,
                    radiosity: &values,
                };
                let seed = settings.form_factors.seed;
                reconstruct::gather(scene, &display, &source, &context, seed, progress)
            }
        };
        seconds.reconstruct = reconstruct_report.seconds;
        let report = Report {
            scene: scene.name.clone(),
            polygons: scene.polygons.len(),
            input: scene.report.clone(),
            mesh: mesh_report,
            visibility_backend: visibility.name().to_string(),
            form_factors: ff_report,
            hierarchy: None,
            escape: escape_check(
                &lit,
                &solution.report,
                &visibility,
                settings.form_factors.seed,
            ),
            solve: solution.report.clone(),
            reconstruct: reconstruct_report,
            estimated_bytes,
            peak_memory_bytes: memory::peak_bytes().unwrap_or(0),
            error_estimate,
            adaptive,
            notes: Vec::new(),
            seconds,
        };
        return Ok(Output {
            mesh,
            form_factors: Some(coupling),
            hierarchy: None,
            nodes: Some(nodal),
            solution,
            lit,
            report,
        });
    }
}

/// [`escape::check`] of a solution.
fn escape_check(
    lit: &LitMesh,
    solve: &SolveReport,
    visibility: &Visibility,
    seed: u64,
) -> EscapeCheck {
    escape::check(lit, &solve.energy, visibility, escape::RAYS, seed)
}

/// A camera for scenes that bring none: it looks at the centre of the bounding box from the
/// side most front faces face (the area-weighted mean normal, when it is clear), else from
/// -z with +y up (the Cornell box convention, right for closed rooms), far enough to see
/// all of it.
pub fn default_camera(scene: &Scene) -> crate::render::Camera {
    let (lo, hi) = scene.bounds();
    let centre = (lo + hi) / 2.0;
    let radius = ((hi - lo).length() / 2.0).max(1e-3);
    let vfov_deg: f32 = 40.0;
    let distance = radius / (vfov_deg.to_radians() / 2.0).sin();
    let area_normal: Vec3 = scene.polygons.iter().map(|p| p.area_vector() / 2.0).sum();
    let facing = if area_normal.length() > 0.3 * scene.total_area() as f32 {
        area_normal.normalize()
    } else {
        -Vec3::Z
    };
    let up = if facing.y.abs() > 0.9 {
        -Vec3::Z * facing.y.signum()
    } else {
        Vec3::Y
    };
    crate::render::Camera {
        eye: centre + facing * distance,
        target: centre,
        up,
        vfov_deg,
        width: 512,
        height: 512,
    }
}

impl Report {
    /// A per-stage summary for people.
    pub fn summary(&self) -> String {
        let ff = &self.form_factors;
        let s = &self.solve;
        let t = &self.seconds;
        let ray_s = (t.form_factors + t.reconstruct).max(1e-9);
        let links = self.hierarchy.as_ref().map_or(String::new(), |h| {
            format!(
                "\x20 hierarchy     {} nodes ({} clusters), {} leaves, {} links ({} with clusters), {} rays, {} passes, {}\n",
                h.nodes, h.clusters, h.leaves, h.links, h.cluster_links, h.rays, h.passes,
                memory::human(h.bytes),
            )
        });
        let summary = format!(
            "scene {}: {} polygons ({} faces read, {} degenerate dropped, {} non-planar split, {} non-convex triangulated, {} duplicate), {} elements, {} nodes{}\n\
             \x20 visibility    {} ({:.2} s)\n\
             \x20 form factors  {} pairs ({} cast no rays), {} rays, {} buried receivers, {:.2} s\n\
             \x20 solve         {}: {} iterations, residual {:.2e}, energy imbalance {:.1e}, {:.2} s\n\
             \x20 escape        {:.1} ± {:.1} % of the light leaving the surfaces leaves the scene ({} rays); the solution lets {:.1} % escape\n\
             \x20 reconstruct   {} vertices, {} triangles, {} rays, {:.2} s\n\
             \x20 rays          {:.1} M/s over form factors and gather\n\
             \x20 memory        {} estimated, peak {}\n",
            self.scene,
            self.polygons,
            self.input.input_faces,
            self.input.degenerate_dropped,
            self.input.nonplanar_split,
            self.input.nonconvex_triangulated,
            self.input.duplicate_faces,
            self.mesh.elements,
            self.mesh.nodes,
            match self.mesh.footprints {
                0 => String::new(),
                n => format!(", {n} contact footprints left out"),
            },
            self.visibility_backend,
            t.visibility,
            ff.pairs,
            ff.unoccluded_pairs,
            ff.rays,
            ff.buried_receivers,
            t.form_factors,
            s.method,
            s.iterations,
            s.residual,
            s.energy.relative_imbalance.iter().fold(0.0f64, |m, x| m.max(x.abs())),
            t.solve,
            100.0 * self.escape.rays,
            100.0 * self.escape.noise,
            self.escape.cast,
            100.0 * self.escape.solution,
            self.reconstruct.vertices,
            self.reconstruct.triangles,
            self.reconstruct.rays,
            t.reconstruct,
            (ff.rays + self.reconstruct.rays) as f64 / 1e6 / ray_s,
            memory::human(self.estimated_bytes),
            memory::human(self.peak_memory_bytes),
        );
        let estimate = self.error_estimate.as_ref().map_or(String::new(), |e| {
            format!(
                "\x20 error         {:.2e} W/m^2 RMS ({:.1} %), {:.2e} largest: the solution against its next lower order\n",
                e.rms,
                100.0 * e.relative_rms,
                e.max
            )
        });
        let adaptive = if self.adaptive.is_empty() {
            String::new()
        } else {
            let steps = |f: &dyn Fn(&AdaptivePass) -> String| {
                self.adaptive.iter().map(f).collect::<Vec<_>>().join(" -> ")
            };
            format!(
                "\x20 adaptive      {} pass{}: nodes {}, estimate {} ({} hanging at the end)\n",
                self.adaptive.len() - 1,
                if self.adaptive.len() == 2 { "" } else { "es" },
                steps(&|p| p.nodes.to_string()),
                steps(&|p| format!("{:.1} %", 100.0 * p.estimate)),
                self.adaptive.last().map_or(0, |p| p.hanging),
            )
        };
        let warning = self
            .escape
            .warning
            .as_ref()
            .map_or(String::new(), |w| format!("\x20 WARNING       {w}\n"));
        let notes: String = (self.notes.iter())
            .map(|n| format!("\x20 note          {n}\n"))
            .collect();
        summary + &links + &estimate + &adaptive + &warning + &notes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_camera_faces_the_front_sides() {
        // A lone floor facing +z is seen from above, centred.
        let (b, _) = crate::scene::unit_square_builder();
        let camera = default_camera(&b.build().unwrap());
        assert!(
            camera.eye.z > 1.0 && camera.validate().is_ok(),
            "{camera:?}"
        );
        assert!((camera.target - Vec3::new(0.5, 0.5, 0.0)).length() < 1e-6);
        // A closed room (normals cancel) is seen from -z with +y up.
        let camera = default_camera(&crate::scene::cornell_box());
        assert!(camera.eye.z < 0.0 && camera.up == Vec3::Y, "{camera:?}");
    }

    #[test]
    fn a_hierarchical_job_too_large_is_told_what_would_fit() {
        let scene = crate::scene::generate::room(10_000);
        let progress = Progress::none();
        let refusal = |tolerance: f64, elements: usize, limit: u64| {
            let mut settings = Settings::default();
            settings.hierarchy.link_tolerance = tolerance;
            settings.resolution = Resolution::ElementCount(elements);
            settings.memory_limit = Some(limit);
            match run(&scene, &settings, &progress) {
                Err(Error::Memory(e)) => e,
                other => panic!("not refused: {:?}", other.err()),
            }
        };
        // Tighter tolerances need more.
        let at = |t| estimate_hierarchical_bytes(&scene, 0, t);
        assert!(at(7e-4) > 2 * at(3e-3) && at(1e-2) == at(3e-3));
        // Too many display elements: the count that fits does.
        let limit = at(3e-3) + (100 << 20);
        let e = refusal(3e-3, 1_000_000, limit);
        let fit: usize = e.advice.split(' ').nth(2).unwrap().parse().unwrap();
        assert!(
            estimate_hierarchical_bytes(&scene, fit, 3e-3) <= limit,
            "{e}"
        );
        assert!(
            estimate_hierarchical_bytes(&scene, fit + 1000, 3e-3) > limit,
            "{e}"
        );
        // Too tight a tolerance: the one advised fits, with little to spare.
        let limit = at(1e-3);
        let e = refusal(5e-4, 2000, limit);
        let advised: f64 = e.advice.split(' ').nth(2).unwrap().parse().unwrap();
        let needed = estimate_hierarchical_bytes(&scene, 2000, advised);
        assert!(needed <= limit && needed as f64 > 0.9 * limit as f64, "{e}");
        // Too many polygons for any tolerance.
        let e = refusal(3e-3, 2000, at(3e-3) / 2);
        assert!(e.advice.contains("raise --memory-limit"), "{e}");
    }

    #[test]
    fn absurd_ray_and_point_counts_are_refused_before_any_work() {
        let (b, _) = crate::scene::unit_square_builder();
        let scene = b.build().unwrap();
        let progress = Progress::none();
        type Change = fn(&mut Settings);
        let cases: [(&str, Change); 3] = [
            ("shadow rays (display)", |s| {
                s.reconstruct.shadow_rays = 1 << 40
            }),
            ("shadow rays (hierarchy)", |s| {
                s.hierarchy.shadow_rays = 5000
            }),
            ("receiver points", |s| {
                s.form_factors.receiver_points = 100_000
            }),
        ];
        for (what, change) in cases {
            let mut settings = Settings::default();
            change(&mut settings);
            let err = run(&scene, &settings, &progress).err().expect(what);
            assert!(
                matches!(&err, Error::Settings(m) if m.contains(what)),
                "{what}: {err}"
            );
        }
        // At the limits the run goes ahead.
        let mut settings = Settings::preset(Quality::Preview);
        settings.hierarchy.shadow_rays = MAX_SHADOW_RAYS;
        settings.form_factors.receiver_points = 2;
        assert!(run(&scene, &settings, &progress).is_ok());
        // Scene files and the command line are told which setting it is.
        let overrides = Overrides {
            shadow_rays: Some(MAX_SHADOW_RAYS + 1),
            ..Overrides::default()
        };
        assert!(overrides.validate().unwrap_err().contains("shadow_rays"));
    }
}
