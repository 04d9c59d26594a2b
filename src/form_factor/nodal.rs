//! Node-to-node coupling of higher-order elements, by collocation at the nodes:
//!
//! ```text
//! B_i = E_i + rho_i * sum_j K_ij B_j,
//! K_ij = sum_{e ∋ j} ∫_e F(x_i -> dA_y) V(x_i, y) N_j(y) dA_y
//!      ≈ sum_{cells s of e} N_j(y_s) F(x_i -> s) V(x_i, s),
//! ```
//!
//! with `x_i` node i's collocation point, `N_j` node j's shape function on element e
//! ([`crate::mesh::basis`]) taken at the centroid `y_s` of each sub-cell s, `F(x -> s)` the
//! closed-form point-to-polygon kernel of the sub-cell and `V` its visibility from shadow
//! rays from `x_i` to the sub-cell, each weighted by its kernel (none where nothing can
//! block; see [`super::Shot::fraction`]). Each row is the
//! constant case's row for a single receiver point, over sub-cells instead of elements,
//! spread onto the nodes by the shape functions; since they sum to one, the rows sum to
//! one in a closed unoccluded scene.
//!
//! A bilinear node that hangs on an unsplit neighbour's edge (after local refinement) is
//! not an unknown of its own: its value is the combination of free nodes the neighbour's
//! edge shows there ([`NodalMesh::constraints`]), so its column is folded into theirs.
//!
//! Buried nodes (under an object standing on their surface: they see less than
//! [`BURIED_FRACTION`] of their unoccluded factor) take the row of the nearest visible
//! points of their elements (the contact shadow along the object), as buried constant
//! elements do; where none is found, the mean row of their visible neighbours, and they
//! count no area.

use super::{FormFactorReport, FormFactors, Receiver, Scratch, TransferContext, BURIED_FRACTION};
use crate::mesh::basis::{NodalMesh, SubCells};
use crate::mesh::Mesh;
use crate::progress::{Progress, Stage};
use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// One collocation row: `sum_s N_j(y_s) F(x -> s) V(x, s)` for every node j, with the
/// (visible, unoccluded) factor sums that tell a buried point.
#[allow(clippy::too_many_arguments)]
fn row_at(
    nodal: &NodalMesh,
    cells: &SubCells,
    geometry: &[super::ElementGeometry],
    context: &TransferContext,
    receiver: &Receiver,
    receiver_id: u64,
    seed: u64,
    report: &mut FormFactorReport,
) -> (Vec<f64>, f64, f64) {
    let mut scratch = Scratch::default();
    let mut sum = vec![0.0f64; nodal.len()];
    let (mut seen, mut unoccluded) = (0.0, 0.0);
    context.for_each_source(
        receiver,
        receiver_id,
        geometry,
        seed,
        &mut scratch,
        |k, t| {
            seen += t.factor;
            unoccluded += t.unoccluded;
            report.unoccluded_pairs += (t.factor > 0.0 && t.rays == 0) as u64;
            report.rays += t.rays as u64;
            report.blocked_rays += t.blocked as u64;
            if t.factor == 0.0 {
                return;
            }
            let e = cells.parent[k] as usize;
            for (a, node) in nodal.nodes_of(e).enumerate() {
                sum[node as usize] += t.factor * cells.shape[k][a] as f64;
            }
        },
    );
    (sum, seen, unoccluded)
}

/// Fractions of the way from a buried node toward the centroids of its elements at which
/// visible points are looked for, nearest first.
const BURIED_STEPS: [f64; 5] = [0.1, 0.25, 0.4, 0.6, 0.8];

/// Computes the dense node coupling `K` (nodes x nodes). `context.edges` and `geometry`
/// must be those of `cells.mesh`, the sub-cells of `mesh`. The visible fraction of a node
/// is 0 when it is buried, else 1.
pub fn compute(
    mesh: &Mesh,
    nodal: &NodalMesh,
    cells: &SubCells,
    geometry: &[super::ElementGeometry],
    context: &TransferContext,
    seed: u64,
    progress: &Progress,
) -> (FormFactors, FormFactorReport) {
    let start = Instant::now();
    let n = nodal.len();
    // Elements around each node, for the search of visible points near buried ones.
    let mut around: Vec<Vec<u32>> = vec![Vec::new(); n];
    for e in 0..mesh.elements.len() {
        for node in nodal.nodes_of(e) {
            around[node as usize].push(e as u32);
        }
    }
    let mut values = vec![0.0f32; n * n];
    let mut buried = vec![false; n];
    // Hanging nodes' rows are combinations of their masters' rows, made afterwards.
    let mut hanging = vec![false; n];
    for (node, _) in &nodal.constraints {
        hanging[*node as usize] = true;
    }
    let done = AtomicUsize::new(0);
    progress.start(Stage::FormFactors, n as u64);
    let report = values
        .par_chunks_mut(n.max(1))
        .zip(buried.par_iter_mut())
        .enumerate()
        .map(|(i, (row, buried))| {
            let mut report = FormFactorReport::default();
            if hanging[i] {
                let k = done.fetch_add(1, Ordering::Relaxed) + 1;
                progress.advance(Stage::FormFactors, k as u64);
                return report;
            }
            let normal = nodal.normals[i].as_dvec3();
            let points = [(nodal.collocation[i], 1.0)];
            let receiver = Receiver {
                points: &points,
                normal,
                polygon: nodal.polygon[i],
            };
            let (mut sum, seen, unoccluded) = row_at(
                nodal,
                cells,
                geometry,
                context,
                &receiver,
                i as u64,
                seed,
                &mut report,
            );
            *buried = seen < BURIED_FRACTION * unoccluded;
            if *buried {
                // Like a buried element, the node takes the radiosity of the visible part of
                // its elements nearest to it (the contact shadow along the object's edge):
                // the mean row of the nearest visible points toward their centroids.
                report.buried_receivers += 1;
                let x = nodal.collocation[i];
                for (step, &t) in BURIED_STEPS.iter().enumerate() {
                    let mut mean = vec![0.0f64; n];
                    let mut kept = 0;
                    for &e in &around[i] {
                        let element = &mesh.elements[e as usize];
                        let p = [(x + (element.centroid.as_dvec3() - x) * t, 1.0)];
                        let one = Receiver {
                            points: &p,
                            normal,
                            polygon: element.polygon,
                        };
                        let id = (n + i * BURIED_STEPS.len() + step) as u64 ^ ((e as u64) << 32);
                        let (r, s, u) =
                            row_at(nodal, cells, geometry, context, &one, id, seed, &mut report);
                        if s >= BURIED_FRACTION * u {
                            mean.iter_mut().zip(&r).for_each(|(m, f)| *m += f);
                            kept += 1;
                        }
                    }
                    if kept > 0 {
                        sum = mean.into_iter().map(|f| f / kept as f64).collect();
                        // Found: the node is represented, its area counts again.
                        *buried = false;
                        break;
                    }
                }
            }
            for (f, s) in row.iter_mut().zip(&sum) {
                *f = *s as f32;
            }
            report.pairs += row.iter().filter(|&&f| f != 0.0).count() as u64;
            let k = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress.advance(Stage::FormFactors, k as u64);
            report
        })
        .reduce(FormFactorReport::default, FormFactorReport::merge);
    progress.finish(Stage::FormFactors);
    let visible = replace_buried_rows(nodal, &mut values, &buried, &hanging);
    fold_constraints(nodal, &mut values);
    let report = FormFactorReport {
        seconds: start.elapsed().as_secs_f64(),
        ..report
    };
    (FormFactors { n, values, visible }, report)
}

/// Folds the nodes that hang on an unsplit neighbour's edge into the free nodes they are
/// combinations of: every row's weight on a hanging node goes to its masters (the
/// radiosity there is `sum w_k B_k`), and a hanging node's own row becomes the same
/// combination of its masters' rows, so that the solver keeps it at that value.
fn fold_constraints(nodal: &NodalMesh, values: &mut [f32]) {
    let n = nodal.len();
    if nodal.constraints.is_empty() {
        return;
    }
    values.par_chunks_mut(n.max(1)).for_each(|row| {
        for (node, masters) in &nodal.constraints {
            let f = std::mem::take(&mut row[*node as usize]);
            if f != 0.0 {
                for &(k, w) in masters {
                    row[k as usize] += (w * f as f64) as f32;
                }
            }
        }
    });
    for (node, masters) in &nodal.constraints {
        let mut row = vec![0.0f32; n];
        for &(k, w) in masters {
            let master = &values[k as usize * n..(k as usize + 1) * n];
            row.iter_mut()
                .zip(master)
                .for_each(|(r, f)| *r += (w * *f as f64) as f32);
        }
        values[*node as usize * n..(*node as usize + 1) * n].copy_from_slice(&row);
    }
}

/// Gives each buried node the mean row of its neighbours that see the scene, in waves
/// outward from the open ones (a node deep under an object takes the rows its neighbours
/// took; hanging nodes, whose rows come later, are passed over); returns the visible
/// fraction per node (0 buried, 1 open).
fn replace_buried_rows(
    nodal: &NodalMesh,
    values: &mut [f32],
    buried: &[bool],
    hanging: &[bool],
) -> Vec<f32> {
    let n = nodal.len();
    let mut filled: Vec<bool> = buried.iter().map(|b| !b).collect();
    loop {
        let wave: Vec<(usize, Vec<u32>)> = (0..n)
            .filter(|&i| !filled[i])
            .filter_map(|i| {
                let open: Vec<u32> = nodal.neighbours[i]
                    .iter()
                    .copied()
                    .filter(|&j| filled[j as usize] && !hanging[j as usize])
                    .collect();
                (!open.is_empty()).then_some((i, open))
            })
            .collect();
        if wave.is_empty() {
            break;
        }
        for (i, open) in &wave {
            let mut row = vec![0.0f32; n];
            for &j in open {
                for (r, f) in row
                    .iter_mut()
                    .zip(&values[j as usize * n..(j as usize + 1) * n])
                {
                    *r += f / open.len() as f32;
                }
            }
            values[i * n..(i + 1) * n].copy_from_slice(&row);
        }
        for (i, _) in wave {
            filled[i] = true;
        }
    }
    buried.iter().map(|&b| if b { 0.0 } else { 1.0 }).collect()
}
