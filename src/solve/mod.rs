//! Solve: the discrete radiosity equation for the element radiosities `B_i` [W/m^2],
//!
//! ```text
//! B_i = E_i + rho_i * sum_j F_ij B_j      i.e.   (I - diag(rho) F) B = E,
//! ```
//!
//! per RGB channel (one form factor matrix, three right-hand sides). Solvers:
//! [`Method::Jacobi`], [`Method::GaussSeidel`], [`Method::Progressive`] (Southwell shooting
//! of the largest unshot power, with the ambient term of Cohen et al. 1988) and
//! [`Method::Direct`] (LU with partial pivoting, kept for relighting through
//! [`Factorization`]). Iterative methods stop when the relative residual
//! `||E + rho F B - B|| / ||B||` falls below the tolerance, and fail with
//! [`SolveError::NotConverged`] when they cannot.
//!
//! Symbols: `B` radiosity, `E` emitted exitance (`pi * Le`), `rho` reflectance, `F` form
//! factors, `A` element area.

mod direct;
pub mod escape;
pub mod hierarchical;
mod iterative;
mod progressive;

pub use direct::Factorization;

use crate::form_factor::FormFactors;
use crate::mesh::basis::Basis;
use crate::mesh::Mesh;
use crate::progress::Progress;
use crate::scene::Scene;
use std::time::Instant;

/// Which solver to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Hierarchical for constant elements, Gauss-Seidel for higher-order ones
    /// ([`Method::resolve`]); Gauss-Seidel again for a small scene whose hierarchical
    /// solution loses light.
    Auto,
    /// Jacobi iteration: every element gathers from the previous iterate.
    Jacobi,
    /// Gauss-Seidel: elements gather in order from the latest values.
    GaussSeidel,
    /// Progressive refinement: shoot the largest unshot power first (Southwell).
    Progressive,
    /// Direct LU factorization (kept for relighting).
    Direct,
    /// Hierarchical radiosity with clustering: links between adaptively refined patches
    /// and clusters instead of a dense matrix ([`hierarchical`]).
    Hierarchical,
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Method::Auto),
            "jacobi" => Ok(Method::Jacobi),
            "gauss-seidel" => Ok(Method::GaussSeidel),
            "progressive" => Ok(Method::Progressive),
            "direct" => Ok(Method::Direct),
            "hierarchical" => Ok(Method::Hierarchical),
            _ => Err(format!(
                "unknown solver '{s}' (auto, hierarchical, jacobi, gauss-seidel, progressive, direct)"
            )),
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(match self {
            Method::Auto => "auto",
            Method::Jacobi => "jacobi",
            Method::GaussSeidel => "gauss-seidel",
            Method::Progressive => "progressive",
            Method::Direct => "direct",
            Method::Hierarchical => "hierarchical",
        })
    }
}

impl Method {
    /// The solver [`Method::Auto`] stands for with elements of `basis`: the hierarchical
    /// solver for constant elements, Gauss-Seidel for the higher-order bases, which only the
    /// dense solvers take. On the Cornell box the hierarchical solver is both the faster and
    /// the more accurate (0.97 % probe error in 2 s against the dense default's 1.5 % in
    /// 3.9 s, one thread); on the analytic plate cases the dense factors are closer, but both
    /// are far within the cases' accuracy (0.010 % against 0.026 %). The pipeline checks
    /// the hierarchical answer and may solve again densely
    /// ([`crate::pipeline::AUTO_DENSE_ELEMENTS`]).
    pub fn resolve(self, basis: Basis) -> Method {
        match self {
            Method::Auto if basis == Basis::Constant => Method::Hierarchical,
            Method::Auto => Method::GaussSeidel,
            m => m,
        }
    }
}

/// Solver settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSettings {
    /// Solver. Default auto.
    pub method: Method,
    /// Relative residual at which iteration stops. Default (`None`): [`DENSE_TOLERANCE`]
    /// for the element solvers, [`hierarchical::TOLERANCE`] for the hierarchical one.
    pub tolerance: Option<f64>,
    /// Most sweeps (Jacobi, Gauss-Seidel) or sweeps' worth of shots (progressive: this
    /// times the element count) before giving up. Default 1000.
    pub max_iterations: usize,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            method: Method::Auto,
            tolerance: None,
            max_iterations: 1000,
        }
    }
}

/// Relative residual at which the element solvers stop unless told otherwise.
pub const DENSE_TOLERANCE: f64 = 1e-6;

impl SolverSettings {
    /// The relative residual `method` stops at: the one set, or the method's default.
    pub fn tolerance(&self, method: Method) -> f64 {
        self.tolerance.unwrap_or(match method {
            Method::Hierarchical => hierarchical::TOLERANCE,
            _ => DENSE_TOLERANCE,
        })
    }

    /// [`SolverSettings::tolerance`], refused unless it lies in (0, 1).
    pub(crate) fn checked_tolerance(&self, method: Method) -> Result<f64, SolveError> {
        let t = self.tolerance(method);
        if t > 0.0 && t < 1.0 {
            Ok(t)
        } else {
            Err(SolveError::Settings(format!(
                "tolerance {t} must be in (0, 1)"
            )))
        }
    }
}

/// The linear system `(I - diag(rho) F) B = E`, over elements (constant basis) or nodes
/// (higher-order bases, with the node coupling `K` in place of `F`).
#[derive(Clone, Debug)]
pub struct System<'a> {
    /// Form factors `F_ij`.
    pub form_factors: &'a FormFactors,
    /// Reflectance of each element.
    pub reflectance: Vec<[f64; 3]>,
    /// Emitted exitance `E = pi Le` of each element, W/m^2.
    pub emission: Vec<[f64; 3]>,
    /// Element areas that see the scene, m^2 (the geometric area less any buried part).
    pub area: Vec<f64>,
}

impl<'a> System<'a> {
    /// The system of a meshed scene.
    pub fn new(form_factors: &'a FormFactors, mesh: &Mesh, scene: &Scene) -> Self {
        let material = |e: &crate::mesh::Element| &scene.materials[e.material as usize];
        System {
            form_factors,
            reflectance: mesh
                .elements
                .iter()
                .map(|e| material(e).reflectance.map(|r| r as f64))
                .collect(),
            emission: mesh
                .elements
                .iter()
                .map(|e| material(e).exitance().map(|x| x as f64))
                .collect(),
            // The area that takes part: buried parts neither receive nor emit.
            area: mesh
                .elements
                .iter()
                .enumerate()
                .map(|(i, e)| e.area as f64 * form_factors.visible_fraction(i) as f64)
                .collect(),
        }
    }

    /// The collocation system of higher-order elements: one unknown per node, `K` the node
    /// coupling ([`crate::form_factor::nodal`]), reflectance and emission of each node's
    /// material, and each node's area `∫ N_j dA` (zero where buried), so that power sums
    /// integrate the basis.
    pub fn nodal(
        coupling: &'a FormFactors,
        nodal: &crate::mesh::basis::NodalMesh,
        node_areas: &[f64],
        scene: &Scene,
    ) -> Self {
        let material = |i: usize| &scene.materials[nodal.material[i] as usize];
        System {
            form_factors: coupling,
            reflectance: (0..nodal.len())
                .map(|i| material(i).reflectance.map(|r| r as f64))
                .collect(),
            emission: (0..nodal.len())
                .map(|i| material(i).exitance().map(|x| x as f64))
                .collect(),
            area: node_areas
                .iter()
                .enumerate()
                .map(|(i, a)| a * coupling.visible_fraction(i) as f64)
                .collect(),
        }
    }

    /// Number of unknowns (elements or nodes).
    pub fn len(&self) -> usize {
        self.area.len()
    }

    /// Whether the system is empty.
    pub fn is_empty(&self) -> bool {
        self.area.is_empty()
    }

    /// `sum_j F_ij B_j` (irradiance of element i), with B stored per channel.
    pub(crate) fn gather(&self, i: usize, b: &Channels) -> [f64; 3] {
        dot3(self.form_factors.row(i), b)
    }

    /// Relative residual `||E + rho F B - B|| / ||B||` over all channels.
    pub fn residual(&self, b: &Channels) -> f64 {
        let (mut r2, mut b2) = (0.0, 0.0);
        for i in 0..self.len() {
            let h = self.gather(i, b);
            for c in 0..3 {
                let bi = b[c][i];
                let r = self.emission[i][c] + self.reflectance[i][c] * h[c] - bi;
                r2 += r * r;
                b2 += bi * bi;
            }
        }
        if b2 > 0.0 {
            (r2 / b2).sqrt()
        } else {
            r2.sqrt()
        }
    }

    /// Power emitted, absorbed and escaped (W, per channel) by a solution.
    pub fn energy_balance(&self, b: &Channels) -> EnergyBalance {
        let mut e = EnergyBalance::default();
        for i in 0..self.len() {
            let h = self.gather(i, b);
            let row_sum = self.form_factors.row_sum(i);
            for c in 0..3 {
                let a = self.area[i];
                e.emitted[c] += a * self.emission[i][c];
                e.leaving[c] += a * b[c][i];
                e.absorbed[c] += a * (1.0 - self.reflectance[i][c]) * h[c];
                e.escaped[c] += a * b[c][i] * (1.0 - row_sum);
            }
        }
        e.with_imbalance()
    }

    /// Fails when some elements can neither absorb nor let light escape, directly or
    /// through the elements they receive from: `rho F` then has spectral radius 1 and the
    /// system has no solution (a closed scene with reflectance 1).
    fn check_solvable(&self) -> Result<(), SolveError> {
        let n = self.len();
        for c in 0..3 {
            // Element i drains if it loses energy or receives from one that drains.
            let mut drains: Vec<bool> = (0..n)
                .map(|i| self.reflectance[i][c] * self.form_factors.row_sum(i) < 1.0 - 1e-5)
                .collect();
            if drains.iter().all(|&d| d) {
                continue;
            }
            let mut queue: Vec<usize> = (0..n).filter(|&i| drains[i]).collect();
            while let Some(j) = queue.pop() {
                for (i, d) in drains.iter_mut().enumerate() {
                    if !*d && self.form_factors.get(i, j) > 0.0 {
                        *d = true;
                        queue.push(i);
                    }
                }
            }
            let trapped = drains.iter().filter(|d| !**d).count();
            if trapped > 0 {
                return Err(SolveError::NoSolution {
                    channel: c,
                    elements: trapped,
                });
            }
        }
        Ok(())
    }
}

/// Radiosity per channel: `b[c][i]` (structure of arrays, so gathers vectorise).
pub type Channels = [Vec<f64>; 3];

/// `sum_j row_j * b_j` for three channels, with several accumulators per channel so the
/// loop vectorises (a single accumulator chain is latency bound).
fn dot3(row: &[f32], b: &Channels) -> [f64; 3] {
    const LANES: usize = 4;
    let mut acc = [[0.0f64; LANES]; 3];
    let n = row.len();
    let split = n - n % LANES;
    let (r, (b0, (b1, b2))) = (
        &row[..split],
        (&b[0][..split], (&b[1][..split], &b[2][..split])),
    );
    for k in (0..split).step_by(LANES) {
        for l in 0..LANES {
            let f = r[k + l] as f64;
            acc[0][l] += f * b0[k + l];
            acc[1][l] += f * b1[k + l];
            acc[2][l] += f * b2[k + l];
        }
    }
    let mut out = acc.map(|a| a.iter().sum::<f64>());
    for k in split..n {
        let f = row[k] as f64;
        for (c, o) in out.iter_mut().enumerate() {
            *o += f * b[c][k];
        }
    }
    out
}

/// Power balance of a solution, W per channel.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct EnergyBalance {
    /// Emitted: `sum A_i E_i`.
    pub emitted: [f64; 3],
    /// Leaving the surfaces, emitted and reflected: `sum A_i B_i`.
    pub leaving: [f64; 3],
    /// Absorbed: `sum A_i (1 - rho_i) H_i`, H the irradiance.
    pub absorbed: [f64; 3],
    /// Leaving the scene. Element solvers: `sum A_i B_i (1 - sum_j F_ij)`, the light sent
    /// where an element sees nothing; signed, so that a row summing above one (the factors'
    /// own error) counts against the rest, and in a closed scene this is their net error
    /// rather than the sum of their shortfalls. Hierarchical: `sum A B - sum A H` over the
    /// leaves, the light that leaves the surfaces and arrives at none of them.
    pub escaped: [f64; 3],
    /// `(emitted - absorbed - escaped) / emitted`: the factors' reciprocity error for the
    /// element solvers, the radiosity equation's residual for the hierarchical one.
    pub relative_imbalance: [f64; 3],
}

impl EnergyBalance {
    /// Fills `relative_imbalance` from the three powers.
    pub fn with_imbalance(mut self) -> Self {
        for c in 0..3 {
            let out = self.absorbed[c] + self.escaped[c];
            self.relative_imbalance[c] = if self.emitted[c] > 0.0 {
                (self.emitted[c] - out) / self.emitted[c]
            } else {
                0.0
            };
        }
        self
    }
}

/// What the solver did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SolveReport {
    /// Solver used.
    pub method: Method,
    /// Sweeps (Jacobi, Gauss-Seidel), shots (progressive) or 1 (direct).
    pub iterations: usize,
    /// Residual estimate after each sweep (or check).
    pub residual_history: Vec<f64>,
    /// Relative residual of the returned solution, computed afresh.
    pub residual: f64,
    /// Ambient radiosity of the unshot power at the end (progressive only), W/m^2.
    pub ambient: [f64; 3],
    /// Power balance of the solution.
    pub energy: EnergyBalance,
    /// Wall-clock time, s.
    pub seconds: f64,
}

/// A solution: radiosity per element and how it was obtained.
#[derive(Clone, Debug)]
pub struct Solution {
    /// Radiosity `B_i`, W/m^2, per element.
    pub radiosity: Vec<[f64; 3]>,
    /// What the solver did.
    pub report: SolveReport,
}

/// Errors from solving.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    /// The solver ran out of iterations.
    #[error("{method} did not converge: relative residual {residual:.3e} after {iterations} iterations (tolerance {tolerance:.1e}); raise --max-iterations or the tolerance, or check for reflectance near 1")]
    NotConverged {
        /// Solver.
        method: Method,
        /// Iterations done.
        iterations: usize,
        /// Residual reached.
        residual: f64,
        /// Tolerance asked for.
        tolerance: f64,
    },
    /// The system is singular.
    #[error("no solution: {elements} elements in channel {channel} neither absorb nor let light escape (reflectance 1 in a closed scene?); lower the reflectance below 1")]
    NoSolution {
        /// RGB channel (0, 1, 2).
        channel: usize,
        /// Elements that trap light.
        elements: usize,
    },
    /// Invalid settings.
    #[error("invalid solver settings: {0}")]
    Settings(String),
}

/// Solves the system with the chosen method.
pub fn solve(
    system: &System,
    settings: &SolverSettings,
    progress: &Progress,
) -> Result<Solution, SolveError> {
    let start = Instant::now();
    // A matrix is already built: `auto` stands for the dense default here.
    let method = match settings.method {
        Method::Auto => Method::GaussSeidel,
        m => m,
    };
    settings.checked_tolerance(method)?;
    system.check_solvable()?;
    let (b, iterations, residual_history, ambient) = match method {
        Method::Jacobi | Method::GaussSeidel => {
            iterative::iterate(method, system, settings, progress)?
        }
        Method::Progressive => progressive::shoot(system, settings, progress)?,
        Method::Direct => {
            let b = Factorization::new(system).solve_channels(&system.emission);
            (b, 1, Vec::new(), [0.0; 3])
        }
        Method::Hierarchical | Method::Auto => {
            return Err(SolveError::Settings(
                "the hierarchical solver builds its own links: use hierarchical::solve".into(),
            ))
        }
    };
    let residual = system.residual(&b);
    let report = SolveReport {
        method,
        iterations,
        residual_history,
        residual,
        ambient,
        energy: system.energy_balance(&b),
        seconds: start.elapsed().as_secs_f64(),
    };
    Ok(Solution {
        radiosity: to_rows(&b),
        report,
    })
}

/// Per-element rows to per-channel arrays.
pub fn to_channels(rows: &[[f64; 3]]) -> Channels {
    std::array::from_fn(|c| rows.iter().map(|r| r[c]).collect())
}

/// Per-channel arrays to per-element rows.
pub fn to_rows(b: &Channels) -> Vec<[f64; 3]> {
    (0..b[0].len())
        .map(|i| [b[0][i], b[1][i], b[2][i]])
        .collect()
}

/// Euclidean norm over all channels.
fn norm(b: &Channels) -> f64 {
    b.iter().flatten().map(|x| x * x).sum::<f64>().sqrt()
}

#[cfg(test)]
mod tests;
