//! Jacobi and Gauss-Seidel iteration: `B <- E + rho F B`, by whole sweeps from the previous
//! iterate (Jacobi) or in place, element by element (Gauss-Seidel, fewer sweeps).

use super::{norm, Channels, Method, SolveError, SolverSettings, System};
use crate::progress::{Progress, Stage};

type Iterated = (Channels, usize, Vec<f64>, [f64; 3]);

/// Jacobi (`B^{k+1} = E + rho F B^k`, every element from the previous iterate) or
/// Gauss-Seidel (in place, each element gathering the latest values), chosen by `method`.
/// Sweeps until the update falls below the tolerance; then the true residual is computed and
/// decides (for Jacobi the update is the residual of the previous iterate, so the new one
/// always passes).
pub(super) fn iterate(
    method: Method,
    system: &System,
    settings: &SolverSettings,
    progress: &Progress,
) -> Result<Iterated, SolveError> {
    let n = system.len();
    let tolerance = settings.tolerance(method);
    let mut b = super::to_channels(&system.emission);
    let mut next: Option<Channels> =
        (method == Method::Jacobi).then(|| std::array::from_fn(|_| vec![0.0; n]));
    let mut history = Vec::new();
    // How many sweeps it takes is not known in advance.
    progress.start(Stage::Solve, 0);
    for sweep in 1..=settings.max_iterations {
        let previous_norm = norm(&b);
        let mut diff2 = 0.0;
        for i in 0..n {
            let h = system.gather(i, &b);
            for c in 0..3 {
                let v = system.emission[i][c] + system.reflectance[i][c] * h[c];
                diff2 += (v - b[c][i]).powi(2);
                match next.as_mut() {
                    Some(target) => target[c][i] = v,
                    None => b[c][i] = v,
                }
            }
        }
        if let Some(target) = next.as_mut() {
            std::mem::swap(&mut b, target);
        }
        let update = diff2.sqrt() / previous_norm.max(f64::MIN_POSITIVE);
        progress.advance(Stage::Solve, sweep as u64);
        if update < tolerance {
            let residual = system.residual(&b);
            history.push(residual);
            if residual < tolerance {
                progress.finish(Stage::Solve);
                return Ok((b, sweep, history, [0.0; 3]));
            }
        } else {
            history.push(update);
        }
    }
    progress.finish(Stage::Solve);
    Err(not_converged(
        method,
        settings,
        settings.max_iterations,
        &history,
    ))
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
        tolerance: settings.tolerance(method),
    }
}
