//! Scoring a lit mesh against reference surface probes (radiosity computed independently,
//! e.g. by a path tracer).
//!
//! For each probe (position `p`, normal `n`, reference `B_ref`) the candidate triangle is the
//! nearest one whose plane lies within `tol` of `p`, whose closest point lies within
//! `tol * sqrt(2)`, and whose normal satisfies `dot(n_t, n) > min_dot`; its vertex values are
//! interpolated barycentrically at the closest point. Per probe
//! `err = |B - B_ref| / |B_ref|` (Euclidean norm over RGB); the overall figure is
//! `rel_rms = sqrt(mean err^2)` over the non-emitting probes.

use crate::mesh;
use crate::reconstruct::LitMesh;
use glam::DVec3;
use std::collections::BTreeMap;
use std::path::Path;

/// One reference probe.
#[derive(Clone, Debug, serde::Deserialize)]
pub struct Probe {
    /// Surface name.
    pub surface: String,
    /// Material name.
    #[serde(default)]
    pub material: String,
    /// Position, m.
    pub position: [f64; 3],
    /// Unit normal.
    pub normal: [f64; 3],
    /// Reference radiosity, W/m^2.
    #[serde(rename = "B")]
    pub radiosity: [f64; 3],
    /// Emitted radiance at the probe.
    #[serde(rename = "Le", default)]
    pub emission: [f64; 3],
}

impl Probe {
    fn is_emitter(&self) -> bool {
        self.material == "light" || self.emission.iter().any(|&l| l > 0.0)
    }
}

#[derive(serde::Deserialize)]
struct ProbeFile {
    probes: Vec<Probe>,
}

/// Reads a probes.json file (`{"probes": [...]}`).
pub fn load_probes(path: &Path) -> Result<Vec<Probe>, crate::io::LoadError> {
    let text = std::fs::read_to_string(path).map_err(|e| crate::io::LoadError::io(path, e))?;
    let file: ProbeFile = serde_json::from_str(&text).map_err(|e| {
        crate::io::LoadError::parse(path, Some(e.line()), &format!("malformed probes file: {e}"))
    })?;
    Ok(file.probes)
}

/// Error statistics over a set of probes.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Stats {
    /// Probes counted.
    pub n: usize,
    /// `sqrt(mean err^2)`.
    pub rel_rms: f64,
    /// Largest `err`.
    pub max_rel: f64,
    /// `(sum B - sum B_ref) / sum B_ref` over probes and channels (signed).
    pub bias: f64,
    /// `sqrt(mean |B - B_ref|^2) / mean |B_ref|`: the error against the mean rather than
    /// each probe's own value, which dark probes (under a table) would otherwise dominate.
    pub rms_over_mean: f64,
}

/// The score of a lit mesh.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Score {
    /// All matched non-emitter probes.
    pub overall: Stats,
    /// Per surface name (emitters included).
    pub per_surface: BTreeMap<String, Stats>,
    /// Probes that matched no triangle.
    pub unmatched: usize,
}

/// Matching tolerances.
#[derive(Clone, Copy, Debug)]
pub struct Matching {
    /// Largest probe-to-plane and probe-to-triangle distance, m. Default 0.002.
    pub tol: f64,
    /// Smallest dot product of triangle and probe normals. Default 0.9.
    pub min_dot: f64,
}

impl Default for Matching {
    fn default() -> Self {
        Matching {
            tol: 0.002,
            min_dot: 0.9,
        }
    }
}

/// A matched probe: the probe, its relative error and the interpolated value.
type Matched<'a> = (&'a Probe, f64, [f64; 3]);

/// Scores a lit mesh against probes.
pub fn score(mesh: &LitMesh, probes: &[Probe], matching: Matching) -> Score {
    let tris = triangles(mesh);
    let mut matched: Vec<Matched> = Vec::new();
    let mut unmatched = 0;
    for probe in probes {
        let p = DVec3::from(probe.position);
        let n = DVec3::from(probe.normal);
        let mut best: Option<(f64, [f64; 3])> = None;
        for (v, normal, idx, _) in &tris {
            if normal.dot(n) <= matching.min_dot || (p - v[0]).dot(*normal).abs() > matching.tol {
                continue;
            }
            let (d, bary) = mesh::closest_on_triangle(p, v);
            if d > matching.tol * std::f64::consts::SQRT_2 || best.is_some_and(|b| b.0 <= d) {
                continue;
            }
            let value = std::array::from_fn(|c| {
                (0..3)
                    .map(|k| bary[k] * mesh.radiosity[idx[k] as usize][c] as f64)
                    .sum()
            });
            best = Some((d, value));
        }
        match best {
            Some((_, value)) => {
                let diff = DVec3::from(value) - DVec3::from(probe.radiosity);
                let err = diff.length() / DVec3::from(probe.radiosity).length().max(1e-12);
                matched.push((probe, err, value));
            }
            None => unmatched += 1,
        }
    }
    let stats = |rows: &[&Matched]| -> Stats {
        if rows.is_empty() {
            return Stats::default();
        }
        let n = rows.len();
        let sum_ref: f64 = rows.iter().map(|r| r.0.radiosity.iter().sum::<f64>()).sum();
        let sum_got: f64 = rows.iter().map(|r| r.2.iter().sum::<f64>()).sum();
        let squared: f64 = (rows.iter())
            .map(|r| (DVec3::from(r.2) - DVec3::from(r.0.radiosity)).length_squared())
            .sum();
        let mean_ref = (rows.iter())
            .map(|r| DVec3::from(r.0.radiosity).length())
            .sum::<f64>()
            / n as f64;
        Stats {
            n,
            rel_rms: (rows.iter().map(|r| r.1 * r.1).sum::<f64>() / n as f64).sqrt(),
            max_rel: rows.iter().map(|r| r.1).fold(0.0, f64::max),
            bias: (sum_got - sum_ref) / sum_ref,
            rms_over_mean: (squared / n as f64).sqrt() / mean_ref.max(1e-300),
        }
    };
    let mut per_surface: BTreeMap<String, Vec<&Matched>> = BTreeMap::new();
    for row in &matched {
        per_surface
            .entry(row.0.surface.clone())
            .or_default()
            .push(row);
    }
    let overall: Vec<_> = matched.iter().filter(|r| !r.0.is_emitter()).collect();
    Score {
        overall: stats(&overall),
        per_surface: per_surface
            .into_iter()
            .map(|(k, v)| (k, stats(&v)))
            .collect(),
        unmatched,
    }
}

/// One check of an analytic case (`expected.json`): a point value, an area average or
/// integral, or every vertex of a selection, with tolerances.
#[derive(Clone, Debug, serde::Deserialize)]
pub struct Check {
    /// `probe`, `area_average`, `area_integral` or `every_vertex`.
    #[serde(rename = "type")]
    pub kind: String,
    /// Name of the check.
    pub name: String,
    /// Probe position (probe checks).
    #[serde(default)]
    pub point: Option<[f64; 3]>,
    /// Probe normal (probe checks).
    #[serde(default)]
    pub normal: Option<[f64; 3]>,
    /// Faces the check covers (area and vertex checks).
    #[serde(default)]
    pub select: Option<Selection>,
    /// Exact value per channel.
    pub expected: [f64; 3],
    /// Relative tolerance.
    pub rel_tol: f64,
    /// Absolute tolerance.
    #[serde(default)]
    pub abs_tol: f64,
}

/// Faces selected by a check: all, or those whose centroid lies in a box (and whose normal
/// matches).
#[derive(Clone, Debug, Default, serde::Deserialize)]
pub struct Selection {
    /// Select every face.
    #[serde(default)]
    pub all: bool,
    /// Box `[min, max]` the face centroid must lie in.
    #[serde(default)]
    pub bbox: Option<[[f64; 3]; 2]>,
    /// Normal the face must have.
    #[serde(default)]
    pub normal: Option<[f64; 3]>,
}

#[derive(serde::Deserialize)]
struct CaseFile {
    checks: Vec<Check>,
}

/// Reads the checks of an analytic case's `expected.json`.
pub fn load_checks(path: &Path) -> Result<Vec<Check>, crate::io::LoadError> {
    let text = std::fs::read_to_string(path).map_err(|e| crate::io::LoadError::io(path, e))?;
    let file: CaseFile = serde_json::from_str(&text).map_err(|e| {
        crate::io::LoadError::parse(path, Some(e.line()), &format!("malformed case file: {e}"))
    })?;
    Ok(file.checks)
}

/// Outcome of one check.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CheckResult {
    /// Name of the check.
    pub name: String,
    /// Value found per channel (`None`: nothing matched).
    pub got: Option<[f64; 3]>,
    /// Exact value.
    pub expected: [f64; 3],
    /// Largest relative error over the channels.
    pub max_rel_err: f64,
    /// Whether every channel is within `max(rel_tol |expected|, abs_tol)`.
    pub pass: bool,
}

/// Runs analytic checks against a lit mesh (normal agreement: dot >= 0.999).
pub fn run_checks(mesh: &LitMesh, checks: &[Check]) -> Vec<CheckResult> {
    const NORMAL_DOT: f64 = 0.999;
    let tris = triangles(mesh);
    let value = |idx: &[u32; 3], bary: [f64; 3]| -> [f64; 3] {
        std::array::from_fn(|c| {
            (0..3)
                .map(|k| bary[k] * mesh.radiosity[idx[k] as usize][c] as f64)
                .sum()
        })
    };
    let selected = |sel: &Selection| -> Vec<usize> {
        (0..tris.len())
            .filter(|&t| {
                let (p, n, _, _) = &tris[t];
                let centroid = (p[0] + p[1] + p[2]) / 3.0;
                let in_box = sel.bbox.is_none_or(|[lo, hi]| {
                    centroid.cmpge(DVec3::from(lo)).all() && centroid.cmple(DVec3::from(hi)).all()
                });
                let facing = sel
                    .normal
                    .is_none_or(|m| n.dot(DVec3::from(m)) >= NORMAL_DOT);
                sel.all || (in_box && facing)
            })
            .collect()
    };
    checks
        .iter()
        .map(|check| {
            let got = match check.kind.as_str() {
                "probe" => {
                    let p = DVec3::from(check.point.unwrap_or_default());
                    let n = DVec3::from(check.normal.unwrap_or_default());
                    // Prefer a triangle containing the point; else the nearest within 2 cm.
                    let mut best: Option<(f64, [f64; 3])> = None;
                    for (v, normal, idx, _) in &tris {
                        if normal.dot(n) < NORMAL_DOT {
                            continue;
                        }
                        let (d, bary) = mesh::closest_on_triangle(p, v);
                        if d <= 0.02 && best.is_none_or(|b| d < b.0) {
                            best = Some((d, value(idx, bary)));
                        }
                    }
                    best.map(|b| b.1)
                }
                "area_average" | "area_integral" | "every_vertex" => {
                    let faces = selected(check.select.as_ref().unwrap_or(&Selection::default()));
                    if faces.is_empty() {
                        None
                    } else if check.kind == "every_vertex" {
                        // The vertex farthest from the expectation.
                        faces
                            .iter()
                            .flat_map(|&t| tris[t].2)
                            .map(|v| mesh.radiosity[v as usize].map(|x| x as f64))
                            .max_by(|a, b| {
                                rel_err(a, &check.expected).total_cmp(&rel_err(b, &check.expected))
                            })
                    } else {
                        let mut sum = [0.0; 3];
                        let mut area = 0.0;
                        for &t in &faces {
                            let (_, _, idx, a) = &tris[t];
                            let mean = value(idx, [1.0 / 3.0; 3]);
                            for c in 0..3 {
                                sum[c] += a * mean[c];
                            }
                            area += a;
                        }
                        Some(if check.kind == "area_average" {
                            sum.map(|s| s / area)
                        } else {
                            sum
                        })
                    }
                }
                _ => None,
            };
            let max_rel_err = got.map_or(f64::INFINITY, |g| rel_err(&g, &check.expected));
            let pass = got.is_some_and(|g| {
                (0..3).all(|c| {
                    (g[c] - check.expected[c]).abs()
                        <= (check.rel_tol * check.expected[c].abs()).max(check.abs_tol)
                })
            });
            CheckResult {
                name: check.name.clone(),
                got,
                expected: check.expected,
                max_rel_err,
                pass,
            }
        })
        .collect()
}

fn rel_err(got: &[f64; 3], expected: &[f64; 3]) -> f64 {
    (0..3)
        .map(|c| {
            let d = (got[c] - expected[c]).abs();
            if expected[c] != 0.0 {
                d / expected[c].abs()
            } else {
                d
            }
        })
        .fold(0.0, f64::max)
}

/// Relative RMS error of a solution's radiosity field (first channel) against an exact
/// one, `sqrt(sum (B_h - B)^2 / sum B^2)` over 3 x 3 points in every element of `material`
/// (a 6-point rule on triangles): the field as the basis represents it, the element value
/// for constant elements, the interpolated nodal values for higher orders.
pub fn field_error(
    out: &crate::pipeline::Output,
    material: u32,
    exact: impl Fn(DVec3) -> f64,
) -> f64 {
    use crate::mesh::basis::local_point;
    let quad = [1.0 / 6.0, 0.5, 5.0 / 6.0];
    let triangle = [
        (1.0 / 6.0, 1.0 / 6.0),
        (2.0 / 3.0, 1.0 / 6.0),
        (1.0 / 6.0, 2.0 / 3.0),
        (0.5, 0.0),
        (0.5, 0.5),
        (0.0, 0.5),
    ];
    let (mut err2, mut ref2) = (0.0, 0.0);
    for (e, element) in out.mesh.elements.iter().enumerate() {
        if element.material != material {
            continue;
        }
        let (corners, len) = out.mesh.corner_positions(element);
        let points: Vec<(f64, f64)> = if len == 4 {
            quad.iter()
                .flat_map(|&u| quad.iter().map(move |&v| (u, v)))
                .collect()
        } else {
            triangle.to_vec()
        };
        for (u, v) in points {
            let b = exact(local_point(&corners[..len], u, v));
            let got = match &out.nodes {
                Some(nodal) => nodal.value_at(&out.mesh, e, u, v, &out.solution.radiosity)[0],
                None => out.solution.radiosity[e][0],
            };
            err2 += (got - b).powi(2);
            ref2 += b * b;
        }
    }
    (err2 / ref2.max(1e-300)).sqrt()
}

/// A table of the score for people: per surface, then overall.
pub fn format_score(score: &Score) -> String {
    let mut out = format!(
        "{:<22} {:>4} {:>9} {:>9} {:>9}\n",
        "surface", "n", "rel_rms", "max_rel", "bias"
    );
    for (name, s) in &score.per_surface {
        out += &format!(
            "{name:<22} {:>4} {:>9.4} {:>9.4} {:>+9.4}\n",
            s.n, s.rel_rms, s.max_rel, s.bias
        );
    }
    let o = &score.overall;
    out += &format!(
        "OVERALL (without emitter probes): n={} rel_rms={:.5} max_rel={:.4} bias={:+.5} rms_over_mean={:.5}; unmatched {}",
        o.n, o.rel_rms, o.max_rel, o.bias, o.rms_over_mean, score.unmatched
    );
    out
}

/// The non-degenerate triangles of a mesh: corners, unit normal (winding), vertex ids, area.
fn triangles(mesh: &LitMesh) -> Vec<([DVec3; 3], DVec3, [u32; 3], f64)> {
    mesh.triangles
        .iter()
        .filter_map(|t| {
            let p = t.map(|i| mesh.positions[i as usize].as_dvec3());
            let n = (p[1] - p[0]).cross(p[2] - p[0]);
            (n.length() > 1e-14).then(|| (p, n.normalize(), *t, 0.5 * n.length()))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn interpolates_and_scores_a_linear_field_exactly() {
        // Radiosity 1 + x over the unit square; probes at interior points.
        let mesh = LitMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            normals: vec![Vec3::Z; 4],
            radiosity: vec![[1.0; 3], [2.0; 3], [2.0; 3], [1.0; 3]],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        };
        let probe = |x: f64, y: f64, b: f64| Probe {
            surface: "floor".into(),
            material: "white".into(),
            position: [x, y, 0.0005],
            normal: [0.0, 0.0, 1.0],
            radiosity: [b; 3],
            emission: [0.0; 3],
        };
        let exact = [probe(0.25, 0.5, 1.25), probe(0.9, 0.1, 1.9)];
        let s = score(&mesh, &exact, Matching::default());
        assert_eq!(s.overall.n, 2);
        assert!(s.overall.rel_rms < 1e-6);
        // 10 % high on one probe of two: rel_rms = 0.1 / sqrt(2).
        let off = [probe(0.25, 0.5, 1.25 / 1.1), probe(0.9, 0.1, 1.9)];
        let s = score(&mesh, &off, Matching::default());
        assert!((s.overall.rel_rms - 0.1 / 2f64.sqrt()).abs() < 1e-6);
        // Against the mean: the one difference over two probes, over the mean reference.
        let (low, high) = (1.25 / 1.1, 1.9);
        let expected = ((1.25 - low) / 2f64.sqrt()) / ((low + high) / 2.0);
        assert!((s.overall.rms_over_mean - expected).abs() < 1e-6);
        // Off the mesh, or facing the other way: unmatched.
        let mut away = probe(0.5, 0.5, 1.5);
        away.normal = [0.0, 0.0, -1.0];
        let s = score(&mesh, &[probe(3.0, 0.5, 1.0), away], Matching::default());
        assert_eq!(s.unmatched, 2);
    }
}
