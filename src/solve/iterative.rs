//! Jacobi and Gauss-Seidel iteration: `B <- E + rho F B`, by whole sweeps (Jacobi) or in
//! place, element by element (Gauss-Seidel, about twice as fast per sweep here).

use super::{norm, Channels, Method, SolveError, SolverSettings, System};
use crate::progress::{Progress, Stage};

type Iterated = (Channels, usize, Vec<f64>, [f64; 3]);

/// Jacobi: `B^{k+1} = E + rho F B^k`; the residual of `B^k` is exactly `B^{k+1} - B^k`.
pub(super) fn jacobi(
    system: &System,
    settings: &SolverSettings,
    progress: &Progress,
) -> Result<Iterated, SolveError> {
    let n = system.len();
    let mut b = super::to_channels(&system.emission);
    let mut next: Channels = std::array::from_fn(|_| vec![0.0; n]);
    let mut history = Vec::new();
    progress.start(Stage::Solve, settings.max_iterations as u64);
    for sweep in 1..=settings.max_iterations {
        let mut diff2 = 0.0;
        for i in 0..n {
            let h = system.gather(i, &b);
            for c in 0..3 {
                let v = system.emission[i][c] + system.reflectance[i][c] * h[c];
                diff2 += (v - b[c][i]).powi(2);
                next[c][i] = v;
            }
        }
        let residual = diff2.sqrt() / norm(&b).max(f64::MIN_POSITIVE);
        std::mem::swap(&mut b, &mut next);
        history.push(residual);
        progress.advance(Stage::Solve, sweep as u64);
        if residual < settings.tolerance {
            progress.finish(Stage::Solve);
            return Ok((b, sweep, history, [0.0; 3]));
        }
    }
    progress.finish(Stage::Solve);
    Err(not_converged(Method::Jacobi, settings, settings.max_iterations, &history))
}

/// Gauss-Seidel: in-place sweeps; when the update falls below the tolerance the true
/// residual is computed and decides.
pub(super) fn gauss_seidel(
    system: &System,
    settings: &SolverSettings,
    progress: &Progress,
) -> Result<Iterated, SolveError> {
    let n = system.len();
    let mut b = super::to_channels(&system.emission);
    let mut history = Vec::new();
    progress.start(Stage::Solve, settings.max_iterations as u64);
    for sweep in 1..=settings.max_iterations {
        let mut diff2 = 0.0;
        for i in 0..n {
            let h = system.gather(i, &b);
            for c in 0..3 {
                let v = system.emission[i][c] + system.reflectance[i][c] * h[c];
                diff2 += (v - b[c][i]).powi(2);
                b[c][i] = v;
            }
        }
        let update = diff2.sqrt() / norm(&b).max(f64::MIN_POSITIVE);
        progress.advance(Stage::Solve, sweep as u64);
        if update < settings.tolerance {
            let residual = system.residual(&b);
            history.push(residual);
            if residual < settings.tolerance {
                progress.finish(Stage::Solve);
                return Ok((b, sweep, history, [0.0; 3]));
            }
        } else {
            history.push(update);
        }
    }
    progress.finish(Stage::Solve);
    Err(not_converged(Method::GaussSeidel, settings, settings.max_iterations, &history))
}

pub(super) fn not_converged(
    method: Method,
    settings: &SolverSettings,
    iterations: usize,
    history: &[f64],
) -> SolveError {
    SolveError::NotConverged {
        method,
        iterations,
        residual: history.last().copied().unwrap_or(f64::NAN),
        tolerance: settings.tolerance,
    }
}
