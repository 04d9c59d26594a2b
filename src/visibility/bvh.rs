//! Pure-Rust fallback: a 4-wide bounding volume hierarchy for any-hit segment queries.
//!
//! - **Build**: top-down binned surface area heuristic (Wald, "On fast Construction of
//!   SAH-based Bounding Volume Hierarchies", 2007) into a binary tree: 16 bins over
//!   triangle-box centres on each axis, cost `C_trav + (A_L N_L + A_R N_R) / A`, leaves of up
//!   to [`MAX_LEAF`] triangles where splitting does not pay. An explicit work stack (no
//!   recursion) and a depth cap keep adversarial inputs from overflowing the build or the
//!   traversal stack.
//! - **Layout**: the binary tree is collapsed into 4-wide nodes (each takes the children of
//!   its largest interior children until it has four), stored flat, 128 bytes each, with the
//!   four child boxes in structure-of-arrays form so one SSE operation tests all four
//!   (Wald, Benthin, Boulos, "Getting Rid of Packets", 2008). Triangles are copied into leaf
//!   order so a leaf reads one contiguous run.
//! - **Traversal**: a stack of nodes still to visit; a hit leaf is tested at once, a hit
//!   interior child pushed; the first triangle hit ends the query. The slab exit distance is
//!   widened by `1 + 2 gamma(3)` (Ize, "Robust BVH Ray Traversal", JCGT 2013) and the boxes
//!   are padded, so rounding never prunes a box that holds a hit the triangle test accepts.
//! - **Triangle test**: watertight (Woop, Benthin, Wald, JCGT 2013) rather than
//!   Möller–Trumbore: vertices are moved into a ray space that depends only on the ray, and
//!   every edge function is the same antisymmetric formula, so two triangles sharing an edge
//!   compute exactly opposite values on it and a ray can never slip between them (Möller–
//!   Trumbore computes each triangle's barycentrics from its own edge vectors, and those
//!   roundings need not agree). Both sides count as hits.

use super::shaft::{Shaft, MAX_PLANES};
use glam::{BVec4A, Vec3, Vec3A, Vec4};

/// Bins per axis in the SAH build.
const BINS: usize = 16;
/// Largest leaf the build makes by choice; larger ones appear only at [`MAX_DEPTH`] or when
/// all centres coincide.
const MAX_LEAF: usize = 8;
/// Depth cap of the binary tree (root = 0), and so of the 4-wide tree.
const MAX_DEPTH: usize = 64;
/// Traversal stack size: each visited node pops one entry and pushes at most four.
const STACK_SIZE: usize = 3 * MAX_DEPTH + 1;
/// Cost of visiting a node relative to one triangle test, for the SAH.
const TRAVERSAL_COST: f32 = 1.0;
/// `1 + 2 gamma(3)`, `gamma(n) = n eps / (1 - n eps)`, `eps = 2^-24`: Ize's bound on the
/// rounding of the slab distances.
const SLAB_ROBUSTNESS: f32 =
    1.0 + 2.0 * (3.0 * f32::EPSILON * 0.5) / (1.0 - 3.0 * f32::EPSILON * 0.5);
/// Box padding relative to the largest coordinate of the scene, to cover the rounding of the
/// triangle test (a hit it accepts may lie a few ulps outside the exact triangle).
const BOX_PADDING: f32 = 1.0 / (1 << 20) as f32;
/// Exclusive end of the segment in the ray parameter.
const SEGMENT_END: f32 = 1.0;

/// A 4-wide node: the boxes of up to four children and where to find them.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Node {
    /// `bounds[0]` lower and `bounds[1]` upper corners; `[axis]` holds that coordinate of the
    /// four children, one per lane.
    bounds: [[Vec4; 3]; 2],
    /// Interior child: its node index. Leaf child: its first triangle. Empty slot: 0 (the
    /// root, which is nobody's child).
    child: [u32; 4],
    /// Triangles in a leaf child; 0 for an interior child or an empty slot.
    count: [u32; 4],
}

impl Node {
    /// No children: every slot's box is inverted (lower +inf, upper -inf), which the slab
    /// test below rejects for every ray.
    const EMPTY: Node = Node {
        bounds: [[Vec4::INFINITY; 3], [Vec4::NEG_INFINITY; 3]],
        child: [0; 4],
        count: [0; 4],
    };

    /// Stores `bounds`, padded by `pad`, in `slot`.
    fn set_bounds(&mut self, slot: usize, bounds: &Aabb, pad: f32) {
        for axis in [0, 1, 2] {
            self.bounds[0][axis][slot] = bounds.min[axis] - pad;
            self.bounds[1][axis][slot] = bounds.max[axis] + pad;
        }
    }
}

/// A node of the binary tree the build makes first.
#[derive(Clone, Copy, Debug)]
struct BinaryNode {
    bounds: Aabb,
    /// Interior: index of the left child (the right one follows). Leaf: first triangle.
    first: u32,
    /// Number of triangles; 0 marks an interior node.
    count: u32,
}

/// An axis-aligned box; SIMD vectors, because the build spends its time growing these.
#[derive(Clone, Copy, Debug)]
struct Aabb {
    min: Vec3A,
    max: Vec3A,
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        min: Vec3A::splat(f32::INFINITY),
        max: Vec3A::splat(f32::NEG_INFINITY),
    };

    fn grow(&mut self, other: &Aabb) {
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
    }

    fn grow_point(&mut self, point: Vec3A) {
        self.min = self.min.min(point);
        self.max = self.max.max(point);
    }

    /// Half the surface area (the SAH only compares ratios); 0 for an empty box.
    fn half_area(&self) -> f32 {
        let extent = (self.max - self.min).max(Vec3A::ZERO);
        extent.x * extent.y + extent.y * extent.z + extent.z * extent.x
    }

    fn centre(&self) -> Vec3A {
        (self.min + self.max) * 0.5
    }
}

/// The pure-Rust occlusion structure.
pub(super) struct Bvh {
    /// The 4-wide tree, root first; empty for an empty scene.
    nodes: Vec<Node>,
    /// Triangles in leaf order.
    triangles: Vec<[Vec3; 3]>,
}

/// A triangle during the build: its box and its index in the input.
#[derive(Clone, Copy, Debug)]
struct Reference {
    bounds: Aabb,
    index: u32,
}

/// A node of the build still to be processed.
struct Task {
    node: usize,
    start: usize,
    end: usize,
    depth: usize,
}

/// The split chosen for a node: triangles whose centre falls in a bin below `bin` go left.
struct Split {
    axis: usize,
    bin: usize,
    cost: f32,
}

impl Bvh {
    /// Builds the tree. The triangles must be finite (checked by the caller).
    pub(super) fn new(triangles: &[[Vec3; 3]]) -> Bvh {
        if triangles.is_empty() {
            return Bvh {
                nodes: Vec::new(),
                triangles: Vec::new(),
            };
        }
        let boxes = triangle_boxes(triangles);
        let (binary, order) = build_binary(&boxes);
        // Pad every box by a margin that covers the triangle test's rounding.
        let largest = boxes.iter().fold(0.0f32, |largest, bounds| {
            largest
                .max(bounds.min.abs().max_element())
                .max(bounds.max.abs().max_element())
        });
        let nodes = collapse(&binary, largest * BOX_PADDING + f32::MIN_POSITIVE);
        let triangles = order
            .iter()
            .map(|&index| triangles[index as usize])
            .collect();
        Bvh { nodes, triangles }
    }

    /// Whether any triangle is hit at `0 < t < 1` on `origin + t direction`.
    /// `direction` must be finite and non-zero (checked by the caller).
    #[inline]
    pub(super) fn occluded(&self, origin: Vec3, direction: Vec3) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        // The ray-space z axis is the dominant direction axis; one monomorphised traversal per
        // choice keeps the component selection static in the inner loop.
        let magnitude = direction.abs();
        if magnitude.x >= magnitude.y && magnitude.x >= magnitude.z {
            self.traverse::<0>(origin, direction)
        } else if magnitude.y >= magnitude.z {
            self.traverse::<1>(origin, direction)
        } else {
            self.traverse::<2>(origin, direction)
        }
    }

    /// Whether some triangle may meet the interior of `shaft` (a flat one is met always):
    /// children whose boxes a face plane leaves outside are skipped, four at a time.
    pub(super) fn meets(&self, shaft: &Shaft) -> bool {
        if !shaft.is_solid() {
            return true;
        }
        if self.nodes.is_empty() {
            return false;
        }
        let lanes = ShaftLanes::new(shaft);
        self.search(
            |node| lanes.may_meet(node),
            |triangle| shaft.may_meet_triangle(triangle),
        )
    }

    fn traverse<const KZ: usize>(&self, origin: Vec3, direction: Vec3) -> bool {
        let ray = RaySpace::new::<KZ>(origin, direction);
        let slabs = Slabs::new(origin, direction);
        self.search(
            |node| slabs.entered(node),
            |triangle| ray.hits::<KZ>(triangle),
        )
    }

    /// Whether a triangle passes `hit` in some leaf reached from the root through the
    /// children that `enter` selects (bit `i` for slot `i`); the first such triangle ends
    /// the search.
    #[inline(always)]
    fn search(&self, enter: impl Fn(&Node) -> u32, hit: impl Fn(&[Vec3; 3]) -> bool) -> bool {
        let mut stack = [0u32; STACK_SIZE];
        let mut pending = 1; // the root, stack[0]
        while pending > 0 {
            pending -= 1;
            let node = &self.nodes[stack[pending] as usize];
            let mut hits = enter(node);
            while hits != 0 {
                let slot = hits.trailing_zeros() as usize;
                hits &= hits - 1;
                let (child, count) = (node.child[slot] as usize, node.count[slot] as usize);
                if count == 0 {
                    stack[pending] = child as u32;
                    pending += 1;
                } else if self.triangles[child..child + count].iter().any(&hit) {
                    return true;
                }
            }
        }
        false
    }
}

/// The bounding box of each triangle.
fn triangle_boxes(triangles: &[[Vec3; 3]]) -> Vec<Aabb> {
    triangles
        .iter()
        .map(|triangle| {
            let mut bounds = Aabb::EMPTY;
            triangle
                .iter()
                .for_each(|&vertex| bounds.grow_point(vertex.into()));
            bounds
        })
        .collect()
}

/// Builds the binary SAH tree over triangle boxes; returns its nodes (root first, siblings
/// adjacent) and the triangle order its leaves refer to.
fn build_binary(boxes: &[Aabb]) -> (Vec<BinaryNode>, Vec<u32>) {
    // The build permutes these in place, so each node's triangles are one contiguous run
    // that binning streams through.
    let mut references: Vec<Reference> = boxes
        .iter()
        .enumerate()
        .map(|(index, &bounds)| Reference {
            bounds,
            // `u32` is enough: the caller caps the count at `MAX_TRIANGLES`.
            index: index as u32,
        })
        .collect();
    let placeholder = BinaryNode {
        bounds: Aabb::EMPTY,
        first: 0,
        count: 0,
    };
    let mut nodes = Vec::with_capacity(2 * boxes.len());
    nodes.push(placeholder);
    let mut tasks = vec![Task {
        node: 0,
        start: 0,
        end: boxes.len(),
        depth: 0,
    }];
    while let Some(task) = tasks.pop() {
        // Bound the node's triangles and their centres.
        let run = &mut references[task.start..task.end];
        let mut bounds = Aabb::EMPTY;
        let mut centre_bounds = Aabb::EMPTY;
        for reference in run.iter() {
            bounds.grow(&reference.bounds);
            centre_bounds.grow_point(reference.bounds.centre());
        }
        let count = run.len();
        nodes[task.node].bounds = bounds;

        // Split where the SAH says it pays; otherwise make a leaf.
        let mut mid = None;
        if count > 1 && task.depth < MAX_DEPTH {
            match best_split(run, &centre_bounds, bounds.half_area()) {
                Some(split) if split.cost < count as f32 || count > MAX_LEAF => {
                    mid = Some(partition(run, &centre_bounds, &split));
                }
                Some(_) => {}
                // All centres coincide: no plane separates them, halve the run instead.
                None if count > MAX_LEAF => mid = Some(count / 2),
                None => {}
            }
        }
        // A split that leaves one side empty cannot happen with valid bins; treat it as
        // "halve" so the loop always makes progress.
        let mid = mid.map(|mid| {
            if mid == 0 || mid == count {
                count / 2
            } else {
                mid
            }
        });
        match mid {
            Some(mid) => {
                let left = nodes.len();
                nodes.extend([placeholder; 2]);
                nodes[task.node].first = left as u32;
                nodes[task.node].count = 0;
                let depth = task.depth + 1;
                tasks.push(Task {
                    node: left + 1,
                    start: task.start + mid,
                    end: task.end,
                    depth,
                });
                tasks.push(Task {
                    node: left,
                    start: task.start,
                    end: task.start + mid,
                    depth,
                });
            }
            None => {
                nodes[task.node].first = task.start as u32;
                nodes[task.node].count = count as u32;
            }
        }
    }
    let order = references.iter().map(|reference| reference.index).collect();
    (nodes, order)
}

/// Collapses the binary tree into 4-wide nodes, padding every box by `pad`.
fn collapse(binary: &[BinaryNode], pad: f32) -> Vec<Node> {
    let mut nodes = vec![Node::EMPTY];
    // (binary node, the 4-wide node that takes its place)
    let mut work = vec![(0usize, 0usize)];
    while let Some((source, target)) = work.pop() {
        // Gather up to four children: open the largest interior child until there are four.
        let mut kids = [0usize; 4];
        let mut len = 1;
        if binary[source].count == 0 {
            let first = binary[source].first as usize;
            (kids[0], kids[1], len) = (first, first + 1, 2);
            while len < 4 {
                let widest = (0..len)
                    .filter(|&k| binary[kids[k]].count == 0)
                    .max_by(|&a, &b| {
                        let area = |k: usize| binary[kids[k]].bounds.half_area();
                        area(a).total_cmp(&area(b))
                    });
                let Some(k) = widest else { break };
                let first = binary[kids[k]].first as usize;
                (kids[k], kids[len]) = (first, first + 1);
                len += 1;
            }
        } else {
            // A root that is a leaf: one slot.
            kids[0] = source;
        }
        for (slot, &kid) in kids[..len].iter().enumerate() {
            let kid_node = &binary[kid];
            nodes[target].set_bounds(slot, &kid_node.bounds, pad);
            if kid_node.count > 0 {
                nodes[target].child[slot] = kid_node.first;
                nodes[target].count[slot] = kid_node.count;
            } else {
                nodes[target].child[slot] = nodes.len() as u32;
                work.push((kid, nodes.len()));
                nodes.push(Node::EMPTY);
            }
        }
    }
    nodes
}

/// Per-shaft constants of the 4-wide box test.
struct ShaftLanes {
    lo: [Vec4; 3],
    hi: [Vec4; 3],
    /// Per face: for each axis the side of a box nearest along the outward normal (0, the
    /// lower corner, where the normal's component is positive), the normal and the offset.
    planes: [([usize; 3], [Vec4; 3], Vec4); MAX_PLANES],
    planes_len: usize,
}

impl ShaftLanes {
    fn new(shaft: &Shaft) -> ShaftLanes {
        let mut lanes = ShaftLanes {
            lo: shaft.lo.to_array().map(Vec4::splat),
            hi: shaft.hi.to_array().map(Vec4::splat),
            planes: [([0; 3], [Vec4::ZERO; 3], Vec4::ZERO); MAX_PLANES],
            planes_len: shaft.planes().len(),
        };
        for (slot, &(n, d)) in lanes.planes.iter_mut().zip(shaft.planes()) {
            let n = n.to_array();
            *slot = (
                n.map(|c| usize::from(c <= 0.0)),
                n.map(Vec4::splat),
                Vec4::splat(d),
            );
        }
        lanes
    }

    /// Bit `i` set when the box of `node`'s slot `i` overlaps the shaft's box and no face
    /// plane leaves it wholly outside.
    #[inline(always)]
    fn may_meet(&self, node: &Node) -> u32 {
        let mut alive = BVec4A::TRUE;
        for axis in 0..3 {
            alive &= node.bounds[0][axis].cmple(self.hi[axis]);
            alive &= node.bounds[1][axis].cmpge(self.lo[axis]);
        }
        for (near, n, d) in &self.planes[..self.planes_len] {
            let nearest = n[0] * node.bounds[near[0]][0]
                + n[1] * node.bounds[near[1]][1]
                + n[2] * node.bounds[near[2]][2];
            alive &= nearest.cmplt(*d);
        }
        alive.bitmask()
    }
}

/// Per-ray constants of the 4-wide slab test.
struct Slabs {
    /// Per axis: which of `bounds[0]`/`bounds[1]` the segment meets first (1 when the
    /// direction is negative).
    near: [usize; 3],
    origin: [Vec4; 3],
    inverse: [Vec4; 3],
}

impl Slabs {
    fn new(origin: Vec3, direction: Vec3) -> Slabs {
        // A component too small to invert gets a finite stand-in: an infinite inverse would
        // turn a ray in a box's face plane into `0 * inf = NaN`. The stand-in moves the ray by
        // under `1e-30` over the segment, far inside the box padding.
        let tiny = 1e-30f32;
        let inverse = direction.to_array().map(|d| {
            let safe = if d.abs() < tiny { tiny.copysign(d) } else { d };
            1.0 / safe
        });
        Slabs {
            near: inverse.map(|inv| usize::from(inv < 0.0)),
            origin: origin.to_array().map(Vec4::splat),
            inverse: inverse.map(Vec4::splat),
        }
    }

    /// Bit `i` set when the segment `0 <= t <= 1` enters the box of `node`'s slot `i`.
    #[inline(always)]
    fn entered(&self, node: &Node) -> u32 {
        let distance = |side: usize, axis: usize| {
            (node.bounds[side][axis] - self.origin[axis]) * self.inverse[axis]
        };
        let [nx, ny, nz] = self.near;
        let enter = distance(nx, 0)
            .max(distance(ny, 1))
            .max(distance(nz, 2).max(Vec4::ZERO));
        let exit = distance(1 - nx, 0)
            .min(distance(1 - ny, 1))
            .min(distance(1 - nz, 2).min(Vec4::splat(SEGMENT_END)))
            * SLAB_ROBUSTNESS;
        enter.cmple(exit).bitmask()
    }
}

/// Per-ray constants of the watertight test: the shear that maps the ray to the +z axis of a
/// space whose z axis is the dominant direction axis `KZ`.
struct RaySpace {
    origin: Vec3,
    shear_x: f32,
    shear_y: f32,
    scale_z: f32,
}

impl RaySpace {
    fn new<const KZ: usize>(origin: Vec3, direction: Vec3) -> RaySpace {
        let (kx, ky) = ((KZ + 1) % 3, (KZ + 2) % 3);
        RaySpace {
            origin,
            shear_x: direction[kx] / direction[KZ],
            shear_y: direction[ky] / direction[KZ],
            scale_z: 1.0 / direction[KZ],
        }
    }

    /// Whether the segment `0 < t < 1` hits `triangle` from either side.
    #[inline(always)]
    fn hits<const KZ: usize>(&self, triangle: &[Vec3; 3]) -> bool {
        let (kx, ky) = ((KZ + 1) % 3, (KZ + 2) % 3);
        // Translate to the origin and shear so the ray runs along +z. This depends only on
        // the vertex and the ray, so shared vertices land on identical coordinates.
        let a = triangle[0] - self.origin;
        let b = triangle[1] - self.origin;
        let c = triangle[2] - self.origin;
        let (ax, ay) = (a[kx] - self.shear_x * a[KZ], a[ky] - self.shear_y * a[KZ]);
        let (bx, by) = (b[kx] - self.shear_x * b[KZ], b[ky] - self.shear_y * b[KZ]);
        let (cx, cy) = (c[kx] - self.shear_x * c[KZ], c[ky] - self.shear_y * c[KZ]);

        // Edge functions, all `E(p, q) = q.x p.y - q.y p.x`; `E(q, p)` rounds to exactly
        // `-E(p, q)`, which is what makes the test watertight. (No `mul_add` here: fusing
        // would break that symmetry.)
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        // Inside when all agree in sign (either winding: both sides occlude); zero is the
        // edge itself and counts as inside, so neighbours share it rather than both missing.
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return false;
        }
        let determinant = u + v + w;
        if determinant == 0.0 {
            // Seen edge-on (or zero area): nothing to hit.
            return false;
        }
        // Distance `t = T / det`, compared without the division.
        let (az, bz, cz) = (
            self.scale_z * a[KZ],
            self.scale_z * b[KZ],
            self.scale_z * c[KZ],
        );
        let t_scaled = u * az + v * bz + w * cz;
        if determinant > 0.0 {
            t_scaled > 0.0 && t_scaled < SEGMENT_END * determinant
        } else {
            t_scaled < 0.0 && t_scaled > SEGMENT_END * determinant
        }
    }
}

/// The cheapest binned SAH split of `run`, or `None` when all its centres coincide.
fn best_split(run: &[Reference], centre_bounds: &Aabb, parent_half_area: f32) -> Option<Split> {
    // Bin the triangles by centre on all three axes in one pass. An axis the centres do not
    // spread along gets scale 0: everything lands in bin 0 and it offers no split.
    let scales = [0, 1, 2].map(|axis| bin_scale(centre_bounds, axis).unwrap_or(0.0));
    let mut bin_bounds = [[Aabb::EMPTY; BINS]; 3];
    let mut bin_counts = [[0usize; BINS]; 3];
    for reference in run {
        let centre = reference.bounds.centre();
        for axis in [0, 1, 2] {
            let bin = bin_of(centre[axis], centre_bounds.min[axis], scales[axis]);
            bin_bounds[axis][bin].grow(&reference.bounds);
            bin_counts[axis][bin] += 1;
        }
    }

    let mut best: Option<Split> = None;
    for axis in [0, 1, 2] {
        let (bin_bounds, bin_counts) = (&bin_bounds[axis], &bin_counts[axis]);
        // Sweep from the right to get the cost of every right side, then from the left.
        let mut right_cost = [0.0f32; BINS];
        let mut bounds = Aabb::EMPTY;
        let mut count = 0;
        for bin in (1..BINS).rev() {
            bounds.grow(&bin_bounds[bin]);
            count += bin_counts[bin];
            right_cost[bin] = bounds.half_area() * count as f32;
        }
        let mut bounds = Aabb::EMPTY;
        let mut count = 0;
        for bin in 1..BINS {
            bounds.grow(&bin_bounds[bin - 1]);
            count += bin_counts[bin - 1];
            if count == 0 || count == run.len() {
                continue;
            }
            let cost = TRAVERSAL_COST
                + (bounds.half_area() * count as f32 + right_cost[bin])
                    / parent_half_area.max(f32::MIN_POSITIVE);
            // A NaN cost (areas overflowing on absurd coordinates) never wins a comparison,
            // but the first valid split is kept regardless, so the build still progresses.
            if best.as_ref().is_none_or(|best| cost < best.cost) {
                best = Some(Split { axis, bin, cost });
            }
        }
    }
    best
}

/// Bins per metre along `axis`, or `None` if the centres do not spread along it.
fn bin_scale(centre_bounds: &Aabb, axis: usize) -> Option<f32> {
    let extent = centre_bounds.max[axis] - centre_bounds.min[axis];
    // Slightly under `BINS / extent`, so the largest centre lands in the last bin.
    let scale = BINS as f32 * (1.0 - 1e-6) / extent;
    (extent > 0.0 && scale.is_finite()).then_some(scale)
}

/// The bin of a centre coordinate; clamped, so rounding can never index out of range.
#[inline]
fn bin_of(coordinate: f32, min: f32, scale: f32) -> usize {
    // `as` saturates (and maps NaN to 0), so this cannot wrap.
    (((coordinate - min) * scale) as usize).min(BINS - 1)
}

/// Reorders `run` so that the triangles left of `split` come first; returns how many.
fn partition(run: &mut [Reference], centre_bounds: &Aabb, split: &Split) -> usize {
    let Some(scale) = bin_scale(centre_bounds, split.axis) else {
        return run.len() / 2;
    };
    let min = centre_bounds.min[split.axis];
    let goes_left = |reference: &Reference| {
        bin_of(reference.bounds.centre()[split.axis], min, scale) < split.bin
    };
    // Two-finger partition: deterministic, in place.
    let (mut i, mut j) = (0, run.len());
    while i < j {
        if goes_left(&run[i]) {
            i += 1;
        } else {
            j -= 1;
            run.swap(i, j);
        }
    }
    i
}

#[cfg(test)]
mod tests {
    use super::super::{random_triangle_soup, room, surface_segment, Pcg32};
    use super::*;

    impl Bvh {
        /// The reference answer: every triangle, same test, no tree.
        fn occluded_brute_force(&self, origin: Vec3, direction: Vec3) -> bool {
            let magnitude = direction.abs();
            if magnitude.x >= magnitude.y && magnitude.x >= magnitude.z {
                let ray = RaySpace::new::<0>(origin, direction);
                self.triangles
                    .iter()
                    .any(|triangle| ray.hits::<0>(triangle))
            } else if magnitude.y >= magnitude.z {
                let ray = RaySpace::new::<1>(origin, direction);
                self.triangles
                    .iter()
                    .any(|triangle| ray.hits::<1>(triangle))
            } else {
                let ray = RaySpace::new::<2>(origin, direction);
                self.triangles
                    .iter()
                    .any(|triangle| ray.hits::<2>(triangle))
            }
        }

        /// Depth of the 4-wide tree, its largest leaf and the number of triangles its leaves
        /// hold.
        fn shape(&self) -> (usize, usize, usize) {
            let mut stack = vec![(0usize, 0usize)];
            let (mut depth, mut largest, mut held) = (0, 0, 0);
            while let Some((node, level)) = stack.pop() {
                depth = depth.max(level);
                let node = &self.nodes[node];
                for slot in 0..4 {
                    let (child, count) = (node.child[slot] as usize, node.count[slot] as usize);
                    if count > 0 {
                        largest = largest.max(count);
                        held += count;
                    } else if child != 0 {
                        stack.push((child, level + 1));
                    }
                }
            }
            (depth, largest, held)
        }
    }

    #[test]
    fn tree_holds_every_triangle_once() {
        let mut rng = Pcg32::new(3);
        let triangles = random_triangle_soup(&mut rng, 10_000, 0.03);
        let bvh = Bvh::new(&triangles);
        let (depth, largest, held) = bvh.shape();
        assert_eq!(held, triangles.len());
        assert_eq!(bvh.triangles.len(), triangles.len());
        assert!(
            depth < 20 && largest <= MAX_LEAF,
            "depth {depth}, leaf {largest}"
        );
        // Every triangle appears exactly once, in leaf order.
        let mut sorted = bvh.triangles.clone();
        let mut original = triangles.clone();
        let key = |t: &[Vec3; 3]| t.map(|v| v.to_array().map(f32::to_bits));
        sorted.sort_by_key(key);
        original.sort_by_key(key);
        assert_eq!(sorted, original);
    }

    #[test]
    fn single_triangle_and_leaf_root() {
        let bvh = Bvh::new(&[[Vec3::ZERO, Vec3::X, Vec3::Y]]);
        assert_eq!(bvh.shape(), (0, 1, 1));
        let origin = Vec3::new(0.2, 0.2, -1.0);
        assert!(bvh.occluded(origin, Vec3::new(0.0, 0.0, 2.0)));
        assert!(!bvh.occluded(origin, Vec3::new(0.0, 0.0, 0.5)));
    }

    #[test]
    fn bvh_agrees_with_brute_force_on_random_segments() {
        let mut rng = Pcg32::new(42);
        let triangles = random_triangle_soup(&mut rng, 4000, 0.05);
        let bvh = Bvh::new(&triangles);
        let mut occluded = 0;
        let segments = 100_000;
        for _ in 0..segments {
            let (from, to) = (rng.next_vec3(), rng.next_vec3());
            let answer = bvh.occluded(from, to - from);
            // Exact agreement: same triangle test, so only pruning could differ, and the
            // padded boxes and widened slabs must never prune a hit.
            assert_eq!(
                answer,
                bvh.occluded_brute_force(from, to - from),
                "{from} -> {to}"
            );
            occluded += usize::from(answer);
        }
        assert!(
            occluded > segments / 10 && occluded < segments * 9 / 10,
            "{occluded}"
        );
    }

    #[test]
    fn bvh_agrees_with_brute_force_on_degenerate_layouts() {
        // Coincident centres (a stack of identical triangles), axis-aligned flat boxes (a grid
        // of squares in z = 0.5) and slivers: the cases that defeat naive builds.
        let mut triangles = vec![
            [
                Vec3::new(0.2, 0.2, 0.2),
                Vec3::new(0.8, 0.2, 0.2),
                Vec3::new(0.2, 0.8, 0.8)
            ];
            100
        ];
        for i in 0..20 {
            for j in 0..20 {
                let (x, y) = (i as f32 / 20.0, j as f32 / 20.0);
                let s = 1.0 / 20.0;
                let p = |dx: f32, dy: f32| Vec3::new(x + dx, y + dy, 0.5);
                triangles.push([p(0.0, 0.0), p(s, 0.0), p(s, s)]);
                triangles.push([p(0.0, 0.0), p(s, s), p(0.0, s)]);
            }
        }
        triangles.extend((0..200).map(|i| {
            let x = i as f32 / 200.0;
            [
                Vec3::new(x, 0.0, 0.9),
                Vec3::new(x, 1.0, 0.9),
                Vec3::new(x + 1e-6, 0.5, 0.9),
            ]
        }));
        let bvh = Bvh::new(&triangles);
        let mut rng = Pcg32::new(9);
        for _ in 0..20_000 {
            let (from, to) = (rng.next_vec3(), rng.next_vec3());
            assert_eq!(
                bvh.occluded(from, to - from),
                bvh.occluded_brute_force(from, to - from)
            );
        }
        // Every vertical segment through the grid is blocked, including those exactly on grid
        // lines and diagonals.
        for k in 0..=400 {
            let x = k as f32 / 400.0 * 0.999;
            for y in [x, 0.25, 0.5, 1.0 - x] {
                let from = Vec3::new(x, y, 0.0);
                assert!(
                    bvh.occluded(from, Vec3::new(0.0, 0.0, 0.8)),
                    "through ({x}, {y})"
                );
            }
        }
    }

    #[test]
    fn bvh_agrees_with_brute_force_in_a_room() {
        let triangles = room(8000);
        let bvh = Bvh::new(&triangles);
        let mut rng = Pcg32::new(23);
        for _ in 0..20_000 {
            let (from, to) = surface_segment(&mut rng, &triangles);
            assert_eq!(
                bvh.occluded(from, to - from),
                bvh.occluded_brute_force(from, to - from),
                "{from} -> {to}"
            );
        }
    }

    #[test]
    fn depth_stays_capped_on_a_pathological_scene() {
        // Triangles at geometrically shrinking positions make SAH peel one at a time.
        let triangles: Vec<[Vec3; 3]> = (0..500)
            .map(|i| {
                let x = 0.9f32.powi(i);
                [
                    Vec3::new(x, 0.0, 0.0),
                    Vec3::new(x, 1.0, 0.0),
                    Vec3::new(x, 0.0, 1.0),
                ]
            })
            .collect();
        let bvh = Bvh::new(&triangles);
        let (depth, _, held) = bvh.shape();
        assert!(depth <= MAX_DEPTH && held == triangles.len());
        let mut rng = Pcg32::new(1);
        for _ in 0..2000 {
            let from = Vec3::new(-0.5, rng.next_f32(), rng.next_f32());
            let to = Vec3::new(1.5, rng.next_f32(), rng.next_f32());
            assert_eq!(
                bvh.occluded(from, to - from),
                bvh.occluded_brute_force(from, to - from)
            );
        }
    }
}
