//! Form factors: the fraction of the energy leaving element i that arrives at element j,
//!
//! ```text
//! F_ij = 1/A_i ∫_Ai ∫_Aj cos(theta_i) cos(theta_j) / (pi r^2) V dA_j dA_i
//!      ≈ V_ij * sum_q w_q F(x_q -> j),
//! ```
//!
//! with `F(x -> j)` the closed-form point-to-polygon factor ([`kernel`]), `x_q, w_q` a
//! midpoint quadrature over the receiver ([`sample::receiver_points`]) and `V_ij` the
//! visibility from stratified shadow rays between the two elements, each weighted by the
//! kernel between its ends (see [`Shot::fraction`]). Pairs
//! that no polygon can block ([`blockers`]) cast no rays. In a closed unoccluded scene the
//! rows sum to one exactly for any quadrature; reciprocity `A_i F_ij = A_j F_ji` holds to
//! the quadrature's accuracy.
//!
//! Rows are computed in parallel; each pair seeds its own generator from (seed, i, j), so the
//! result does not depend on the number of threads.

pub mod blockers;
pub mod edges;
pub mod kernel;
pub mod link;
pub mod lobe;
pub mod nodal;
pub mod sample;

use crate::mesh::Mesh;
use crate::progress::{Progress, Stage};
use crate::visibility::shaft::{Shaft, MAX_POINTS};
use crate::visibility::Visibility;
use blockers::Blockers;
use glam::DVec3;
use rayon::prelude::*;
use sample::Rng;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// How form factors are estimated.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FormFactorSettings {
    /// Receiver quadrature: `m x m` points per element (1 = centroid collocation). Default 1.
    pub receiver_points: usize,
    /// Shadow rays per element pair that something could block. Default 16.
    pub shadow_rays: usize,
    /// Seed of the shadow-ray sampling. Default 1.
    pub seed: u64,
}

impl Default for FormFactorSettings {
    fn default() -> Self {
        FormFactorSettings {
            receiver_points: 1,
            shadow_rays: 16,
            seed: 1,
        }
    }
}

/// Dense form factor matrix, row-major: row i holds `F_ij` for all j (f32 storage).
#[derive(Clone, Debug)]
pub struct FormFactors {
    n: usize,
    values: Vec<f32>,
    /// Fraction of each element's area that sees the scene (below 1 where part of it is
    /// buried under an object standing on it).
    visible: Vec<f32>,
}

impl FormFactors {
    /// Bytes the matrix takes for `n` elements.
    pub fn bytes_for(n: usize) -> u64 {
        4 * (n as u64) * (n as u64)
    }

    /// Builds a matrix from row-major values (`n * n` of them).
    pub fn from_rows(n: usize, values: Vec<f32>) -> Self {
        assert_eq!(values.len(), n * n, "form factor matrix must be n x n");
        FormFactors {
            n,
            values,
            visible: vec![1.0; n],
        }
    }

    /// Fraction of element i's area that sees the scene (1 unless part of it is buried).
    pub fn visible_fraction(&self, i: usize) -> f32 {
        self.visible[i]
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the matrix is empty.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Row i: `F_ij` for every j.
    pub fn row(&self, i: usize) -> &[f32] {
        &self.values[i * self.n..(i + 1) * self.n]
    }

    /// `F_ij`.
    pub fn get(&self, i: usize, j: usize) -> f32 {
        self.values[i * self.n + j]
    }

    /// `sum_j F_ij`.
    pub fn row_sum(&self, i: usize) -> f64 {
        self.row(i).iter().map(|&f| f as f64).sum()
    }
}

/// What computing the form factors did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct FormFactorReport {
    /// Ordered element pairs with a non-zero factor.
    pub pairs: u64,
    /// Of those, pairs that nothing could block (no rays cast).
    pub unoccluded_pairs: u64,
    /// Shadow rays cast.
    pub rays: u64,
    /// Shadow rays that were blocked.
    pub blocked_rays: u64,
    /// Elements whose receiver points were buried and that were re-estimated from the
    /// visible points of a finer split.
    pub buried_receivers: u64,
    /// Wall-clock time, s.
    pub seconds: f64,
}

impl FormFactorReport {
    /// The counts of two parts of one computation, added (the time is set at the end).
    pub fn merge(self, other: FormFactorReport) -> FormFactorReport {
        FormFactorReport {
            pairs: self.pairs + other.pairs,
            unoccluded_pairs: self.unoccluded_pairs + other.unoccluded_pairs,
            rays: self.rays + other.rays,
            blocked_rays: self.blocked_rays + other.blocked_rays,
            buried_receivers: self.buried_receivers + other.buried_receivers,
            seconds: 0.0,
        }
    }
}

/// Geometry of one element in the precision the kernel uses.
#[derive(Clone, Debug)]
pub struct ElementGeometry {
    /// Corners (the first `len` are used).
    pub corners: [DVec3; 4],
    /// Number of corners.
    pub len: usize,
    /// Unit front normal.
    pub normal: DVec3,
    /// Input polygon.
    pub polygon: u32,
}

impl ElementGeometry {
    /// Corners as a slice.
    pub fn corners(&self) -> &[DVec3] {
        &self.corners[..self.len]
    }

    /// Geometry of every element of a mesh.
    pub fn of_mesh(mesh: &Mesh) -> Vec<ElementGeometry> {
        mesh.elements
            .iter()
            .map(|e| {
                let (corners, len) = mesh.corner_positions(e);
                ElementGeometry {
                    corners,
                    len,
                    normal: e.normal.as_dvec3(),
                    polygon: e.polygon,
                }
            })
            .collect()
    }
}

/// What the transfer estimate needs besides the two ends: shared by the matrix and the
/// final gather.
pub struct TransferContext<'a> {
    /// Shadow-ray caster.
    pub visibility: &'a Visibility,
    /// Blocker classification.
    pub blockers: &'a Blockers,
    /// Shadow rays per pair that could be blocked.
    pub shadow_rays: usize,
    /// Distance ray ends are lifted off their surfaces, m.
    pub offset: f64,
    /// Shared edges of each polygon's elements.
    pub edges: &'a edges::PolygonEdges,
}

/// A receiving point set: an element's quadrature points or a single point. Shadow rays
/// start from these points, so visibility is estimated where the kernel is evaluated.
pub struct Receiver<'a> {
    /// Quadrature points and weights (summing to 1).
    pub points: &'a [(DVec3, f64)],
    /// Unit front normal.
    pub normal: DVec3,
    /// Input polygon the receiver lies on.
    pub polygon: u32,
}

/// Scratch buffers reused across pairs, and the blocker candidates of the last
/// (receiver point, source polygon), which consecutive source elements share.
#[derive(Default)]
pub struct Scratch {
    targets: Vec<DVec3>,
    terms: Vec<f64>,
    factors: Vec<f64>,
    candidates: Vec<blockers::Shadows>,
    candidates_for: Vec<Option<(DVec3, u32)>>,
}

/// Outcome of one receiver-source estimate.
#[derive(Clone, Copy, Debug, Default)]
pub struct Transfer {
    /// Form factor with visibility.
    pub factor: f64,
    /// Form factor without visibility.
    pub unoccluded: f64,
    /// Rays cast.
    pub rays: u32,
    /// Rays blocked.
    pub blocked: u32,
}

impl TransferContext<'_> {
    /// Form factor from a receiver to a source element, with visibility:
    /// `sum_q w_q F(x_q -> j) V(x_q, j)`, `V` the fraction of rays from `x_q` to stratified
    /// points of `j` that arrive (1 without rays where nothing can block).
    pub fn transfer(
        &self,
        receiver: &Receiver,
        source: &ElementGeometry,
        rng: &mut Rng,
        scratch: &mut Scratch,
    ) -> Transfer {
        let corners = source.corners();
        let mut out = Transfer::default();
        self.ensure_candidates(receiver, scratch);
        for (q, &(x, w)) in receiver.points.iter().enumerate() {
            let f = kernel::point_to_polygon(x, receiver.normal, corners, source.normal);
            self.add_point(q, x, w, f, receiver, source, rng, scratch, &mut out);
        }
        out
    }

    /// Adds one receiver point's share `w F V` to `out`, given its unoccluded factor `f`.
    #[allow(clippy::too_many_arguments)]
    fn add_point(
        &self,
        q: usize,
        x: DVec3,
        w: f64,
        f: f64,
        receiver: &Receiver,
        source: &ElementGeometry,
        rng: &mut Rng,
        scratch: &mut Scratch,
        out: &mut Transfer,
    ) {
        let corners = source.corners();
        let per_point = self.shadow_rays.div_ceil(receiver.points.len());
        if f <= 0.0 {
            return;
        }
        out.unoccluded += w * f;
        if scratch.candidates_for[q] != Some((x, source.polygon)) {
            self.blockers.toward_polygon(
                receiver.polygon,
                x,
                receiver.normal,
                source.polygon,
                &mut scratch.candidates[q],
            );
            scratch.candidates_for[q] = Some((x, source.polygon));
        }
        if per_point == 0 || !self.blockers.any_may_block(&scratch.candidates[q], corners) {
            out.factor += w * f;
            return;
        }
        let shot = shoot(
            self.visibility,
            self.offset,
            (x, receiver.normal),
            (corners, source.normal),
            per_point,
            rng,
            &mut scratch.targets,
        );
        out.factor += w * f * shot.fraction();
        out.rays += shot.cast;
        out.blocked += shot.blocked;
    }

    /// Transfers from a receiver to every element not on the receiver's own polygon, in
    /// element order, with one generator per pair seeded from (seed, `receiver_id`, j).
    /// Single-point receivers evaluate the kernel once per shared edge of each polygon's
    /// elements where no clipping is needed. `geometry` must be the mesh `self.edges` was
    /// built from.
    pub fn for_each_source(
        &self,
        receiver: &Receiver,
        receiver_id: u64,
        geometry: &[ElementGeometry],
        seed: u64,
        scratch: &mut Scratch,
        mut each: impl FnMut(usize, Transfer),
    ) {
        let mut j = 0;
        while j < geometry.len() {
            let polygon = geometry[j].polygon;
            let elements = self.edges.elements(polygon);
            debug_assert_eq!(elements.start, j);
            if polygon == receiver.polygon {
                j = elements.end.max(j + 1);
                continue;
            }
            let shared = receiver.points.len() == 1
                && self.edges.factors(
                    polygon,
                    receiver.points[0].0,
                    receiver.normal,
                    &mut scratch.terms,
                    &mut scratch.factors,
                );
            for k in elements.clone() {
                let mut rng = Rng::for_pair(seed, receiver_id, k as u64);
                let t = if shared {
                    let (x, w) = receiver.points[0];
                    let f = scratch.factors[k - elements.start];
                    let mut out = Transfer::default();
                    self.ensure_candidates(receiver, scratch);
                    self.add_point(
                        0,
                        x,
                        w,
                        f,
                        receiver,
                        &geometry[k],
                        &mut rng,
                        scratch,
                        &mut out,
                    );
                    out
                } else {
                    self.transfer(receiver, &geometry[k], &mut rng, scratch)
                };
                each(k, t);
            }
            j = elements.end.max(j + 1);
        }
    }

    fn ensure_candidates(&self, receiver: &Receiver, scratch: &mut Scratch) {
        if scratch.candidates.len() < receiver.points.len() {
            scratch
                .candidates
                .resize(receiver.points.len(), blockers::Shadows::default());
            scratch.candidates_for.resize(receiver.points.len(), None);
        }
    }
}

/// Shadow rays cast from a point to a polygon.
#[derive(Clone, Copy, Debug, Default)]
pub struct Shot {
    /// Rays cast.
    pub cast: u32,
    /// Rays blocked.
    pub blocked: u32,
    /// Sum of the rays' kernels `cos_x cos_y / r^2`.
    pub weight: f64,
    /// Sum of the kernels of the rays that arrived.
    pub arrived: f64,
}

impl Shot {
    /// Counts one ray from `x` (normal `n`) to `y` (normal `ny`).
    pub fn add(&mut self, (x, n): (DVec3, DVec3), (y, ny): (DVec3, DVec3), blocked: bool) {
        let w = kernel::point_kernel(x, n, y, ny).0;
        self.cast += 1;
        self.blocked += blocked as u32;
        self.weight += w;
        self.arrived += if blocked { 0.0 } else { w };
    }

    /// The visibility the rays estimate, `sum_i K_i v_i / sum_i K_i`: each ray weighted
    /// by the kernel between its ends, so that its ratio tends to the visibility that
    /// multiplies the kernel's integral, `int K V / int K`. The plain fraction of rays
    /// that arrive tends to the visibility averaged over the source's area instead, which
    /// differs where the kernel is uneven: from a receiver by a large source, the near part
    /// carries most of the kernel and a blocker farther off hides much of the area but
    /// little of the light. 1 where no ray was cast (every target fell below the horizon: a
    /// sliver, left unoccluded).
    pub fn fraction(&self) -> f64 {
        if self.weight > 0.0 {
            self.arrived / self.weight
        } else if self.cast == 0 {
            1.0
        } else {
            (self.cast - self.blocked) as f64 / self.cast as f64
        }
    }
}

/// Casts `rays` shadow rays from the point `from = (x, normal)` to stratified points of the
/// polygon `to = (corners, normal)`, ends lifted by `offset` along their normals. Only
/// targets above the point's horizon count: the kernel has already clipped the rest away,
/// and rays to it would pass through the point's own surface.
pub fn shoot(
    visibility: &Visibility,
    offset: f64,
    from: (DVec3, DVec3),
    to: (&[DVec3], DVec3),
    rays: usize,
    rng: &mut Rng,
    targets: &mut Vec<DVec3>,
) -> Shot {
    let ((x, normal), (corners, source_normal)) = (from, to);
    sample::stratified_points(corners, rays, rng, targets);
    let start = (x + normal * offset).as_vec3();
    let mut shot = Shot::default();
    for t in targets.iter() {
        if (*t - x).dot(normal) <= 0.0 {
            continue;
        }
        let end = *t + source_normal * offset;
        let blocked = visibility.occluded(start, end.as_vec3());
        shot.add((x, normal), (*t, source_normal), blocked);
    }
    shot
}

/// Whether nothing meets the pyramid from the point `from = (x, normal)` to the polygon
/// `to = (corners, normal)`, ends lifted by `offset` as [`shoot`] lifts them, so that all
/// of its rays would arrive ([`Visibility::clear`]). The test costs about as much as four
/// rays: it pays where most such pyramids are clear.
pub fn clear_toward(
    visibility: &Visibility,
    offset: f64,
    (x, normal): (DVec3, DVec3),
    (corners, source_normal): (&[DVec3], DVec3),
) -> bool {
    if corners.len() >= MAX_POINTS {
        return false;
    }
    let mut lifted = [DVec3::ZERO; MAX_POINTS];
    for (end, c) in lifted.iter_mut().zip(corners) {
        *end = *c + source_normal * offset;
    }
    let shaft = Shaft::pyramid(x + normal * offset, &lifted[..corners.len()]);
    visibility.clear(&shaft)
}

/// A receiver point is buried (under an object standing on its surface, inside a solid) when
/// less than this fraction of what it would see unoccluded is visible.
pub const BURIED_FRACTION: f64 = 0.05;

/// Fills `row` with the factors from `receiver` (on element `i`) to every element; returns
/// (with visibility, without) row sums.
fn fill_row(
    context: &TransferContext,
    geometry: &[ElementGeometry],
    i: usize,
    receiver: &Receiver,
    seed: u64,
    row: &mut [f32],
    report: &mut FormFactorReport,
) -> (f64, f64) {
    let mut scratch = Scratch::default();
    let (mut seen, mut unoccluded) = (0.0, 0.0);
    // Elements of the receiver's own planar polygon do not see it.
    row.fill(0.0);
    context.for_each_source(receiver, i as u64, geometry, seed, &mut scratch, |j, t| {
        row[j] = t.factor as f32;
        seen += t.factor;
        unoccluded += t.unoccluded;
        report.unoccluded_pairs += (t.factor > 0.0 && t.rays == 0) as u64;
        report.rays += t.rays as u64;
        report.blocked_rays += t.blocked as u64;
    });
    (seen, unoccluded)
}

/// Computes the dense form factor matrix of a mesh.
pub fn compute(
    mesh: &Mesh,
    geometry: &[ElementGeometry],
    context: &TransferContext,
    settings: &FormFactorSettings,
    progress: &Progress,
) -> (FormFactors, FormFactorReport) {
    let start = Instant::now();
    let n = mesh.elements.len();
    let mut values = vec![0.0f32; n * n];
    let mut visible = vec![1.0f32; n];
    let done = AtomicUsize::new(0);
    progress.start(Stage::FormFactors, n as u64);
    let report = values
        .par_chunks_mut(n.max(1))
        .zip(visible.par_iter_mut())
        .enumerate()
        .map(|(i, (row, visible))| {
            let mut report = FormFactorReport::default();
            let mut points = Vec::new();
            let g = &geometry[i];
            sample::receiver_points(g.corners(), settings.receiver_points, &mut points);
            let receiver = Receiver {
                points: &points,
                normal: g.normal,
                polygon: g.polygon,
            };
            let (seen, unoccluded) = fill_row(
                context,
                geometry,
                i,
                &receiver,
                settings.seed,
                row,
                &mut report,
            );
            if seen < BURIED_FRACTION * unoccluded {
                // The receiver points are buried, but part of the element may be in the open
                // (the floor along a block's edge): estimate from the points of a finer split
                // that see the scene, so the element's radiosity is that of its visible part.
                report.buried_receivers += 1;
                let mut sub = Vec::new();
                sample::receiver_points(g.corners(), settings.receiver_points.max(3), &mut sub);
                let mut sum = vec![0.0f64; n];
                let mut kept = 0.0;
                let mut sub_row = vec![0.0f32; n];
                for (q, &(x, w)) in sub.iter().enumerate() {
                    let point = [(x, 1.0)];
                    let one = Receiver {
                        points: &point,
                        ..receiver
                    };
                    let seed = settings.seed ^ (q as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
                    let (s, u) =
                        fill_row(context, geometry, i, &one, seed, &mut sub_row, &mut report);
                    if s >= BURIED_FRACTION * u {
                        for (acc, &f) in sum.iter_mut().zip(&sub_row) {
                            *acc += w * f as f64;
                        }
                        kept += w;
                    }
                }
                if kept > 0.0 {
                    for (f, acc) in row.iter_mut().zip(&sum) {
                        *f = (acc / kept) as f32;
                    }
                }
                *visible = kept as f32;
            }
            report.pairs += row.iter().filter(|&&f| f > 0.0).count() as u64;
            let k = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress.advance(Stage::FormFactors, k as u64);
            report
        })
        .reduce(FormFactorReport::default, FormFactorReport::merge);
    progress.finish(Stage::FormFactors);
    let report = FormFactorReport {
        seconds: start.elapsed().as_secs_f64(),
        ..report
    };
    (FormFactors { n, values, visible }, report)
}
