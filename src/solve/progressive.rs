//! Progressive refinement (Cohen, Chen, Wallace, Greenberg 1988) as Southwell iteration:
//! repeatedly shoot the element with the largest unshot power `A_j dB_j`,
//!
//! ```text
//! B_i += rho_i F_ij dB_j,   dB_i += rho_i F_ij dB_j,   dB_j = 0,
//! ```
//!
//! which keeps `B = E + rho F (B - dB)`, so the residual is `rho F dB` and `||dB|| / ||B||`
//! bounds it. The ambient term `(sum A_j dB_j / sum A) / (1 - rho_avg)` estimates the light
//! not yet shot, for display of an unfinished solution.

use super::iterative::not_converged;
use super::{norm, Channels, Method, SolveError, SolverSettings, System};
use crate::progress::{Progress, Stage};

/// Shots between convergence checks, as a fraction of the element count.
const CHECK_EVERY_FRACTION: usize = 8;

pub(super) fn shoot(
    system: &System,
    settings: &SolverSettings,
    progress: &Progress,
) -> Result<(Channels, usize, Vec<f64>, [f64; 3]), SolveError> {
    let n = system.len();
    let tolerance = settings.tolerance(Method::Progressive);
    let mut b = super::to_channels(&system.emission);
    let mut unshot = b.clone();
    let mut history = Vec::new();
    let max_shots = settings.max_iterations.saturating_mul(n.max(1));
    let check_every = (n / CHECK_EVERY_FRACTION).max(1);
    let ff = system.form_factors;
    // Distributes element j's unshot radiosity to every receiver i through column j.
    let shoot_one = |j: usize, b: &mut Channels, unshot: &mut Channels| {
        let shooting = [unshot[0][j], unshot[1][j], unshot[2][j]];
        for c in 0..3 {
            unshot[c][j] = 0.0;
        }
        for i in 0..n {
            let f = ff.get(i, j) as f64;
            if f == 0.0 {
                continue;
            }
            for c in 0..3 {
                let d = system.reflectance[i][c] * f * shooting[c];
                b[c][i] += d;
                unshot[c][i] += d;
            }
        }
    };
    // Buried elements count no area, so they hold no power to pick them by; they are shot
    // before each check instead, or their unshot radiosity would stay in the residual.
    let buried: Vec<usize> = (0..n).filter(|&k| system.area[k] <= 0.0).collect();
    progress.start(Stage::Solve, 0);
    for shot in 1..=max_shots {
        // Pick the largest unshot power.
        let (mut j, mut best) = (0, -1.0);
        for k in 0..n {
            let p = system.area[k] * (unshot[0][k] + unshot[1][k] + unshot[2][k]);
            if p > best {
                (j, best) = (k, p);
            }
        }
        shoot_one(j, &mut b, &mut unshot);
        if shot % check_every == 0 {
            for &k in &buried {
                shoot_one(k, &mut b, &mut unshot);
            }
            let estimate = norm(&unshot) / norm(&b).max(f64::MIN_POSITIVE);
            history.push(estimate);
            progress.advance(Stage::Solve, shot as u64);
            if estimate < tolerance {
                progress.finish(Stage::Solve);
                return Ok((b, shot, history, ambient(system, &unshot)));
            }
        }
    }
    progress.finish(Stage::Solve);
    Err(not_converged(
        Method::Progressive,
        settings,
        max_shots,
        &history,
    ))
}

/// Ambient radiosity of the unshot power: `R * sum A_j dB_j / sum A`, `R = 1 / (1 - rho_avg)`.
fn ambient(system: &System, unshot: &Channels) -> [f64; 3] {
    let total_area: f64 = system.area.iter().sum();
    std::array::from_fn(|c| {
        let mean_reflectance = (0..system.len())
            .map(|i| system.area[i] * system.reflectance[i][c])
            .sum::<f64>()
            / total_area;
        let unshot_power: f64 = (0..system.len())
            .map(|i| system.area[i] * unshot[c][i])
            .sum();
        unshot_power / total_area / (1.0 - mean_reflectance).max(1e-12)
    })
}
