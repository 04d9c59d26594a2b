//! Solvers on seeded synthetic systems: residuals, agreement, and the failure modes.

use super::*;
use crate::form_factor::sample::Rng;

/// Form factors, reflectance, emission and areas of a synthetic system.
type Parts = (FormFactors, Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<f64>);

/// A random dense system: rows of F sum to `row_sum`, F_ii = 0.
fn system(n: usize, row_sum: f64, reflectance: f64, seed: u64) -> Parts {
    let mut rng = Rng::for_pair(seed, n as u64, 0);
    let mut values = vec![0.0f32; n * n];
    for i in 0..n {
        let row: Vec<f64> = (0..n)
            .map(|j| if i == j { 0.0 } else { rng.next_f64() })
            .collect();
        let total: f64 = row.iter().sum();
        for j in 0..n {
            values[i * n + j] = (row[j] / total * row_sum) as f32;
        }
    }
    let rho = (0..n)
        .map(|i| {
            [
                reflectance,
                reflectance * 0.5,
                reflectance * (i % 3) as f64 / 2.0,
            ]
        })
        .collect();
    let emission = (0..n)
        .map(|i| {
            if i % 7 == 0 {
                [1.0, 2.0, 3.0]
            } else {
                [0.0; 3]
            }
        })
        .collect();
    let area = (0..n).map(|_| 0.5 + rng.next_f64()).collect();
    (FormFactors::from_rows(n, values), rho, emission, area)
}

fn solve_all(n: usize, row_sum: f64, reflectance: f64) -> Vec<Solution> {
    let (f, reflectance, emission, area) = system(n, row_sum, reflectance, 42);
    let sys = System {
        form_factors: &f,
        reflectance,
        emission,
        area,
    };
    [
        Method::Direct,
        Method::Jacobi,
        Method::GaussSeidel,
        Method::Progressive,
    ]
    .into_iter()
    .map(|method| {
        let settings = SolverSettings {
            method,
            tolerance: Some(1e-10),
            max_iterations: 100_000,
        };
        solve(&sys, &settings, &Progress::none()).unwrap()
    })
    .collect()
}

#[test]
fn residuals_fall_below_tolerance_and_solvers_agree() {
    for (n, row_sum, rho) in [(50, 0.9, 0.8), (200, 1.0, 0.95)] {
        let solutions = solve_all(n, row_sum, rho);
        let direct = &solutions[0].radiosity;
        // Tolerance scaled to the problem: f64 LU is accurate to ~ n * eps.
        assert!(solutions[0].report.residual < 8.0 * n as f64 * f64::EPSILON * 100.0);
        for s in &solutions[1..] {
            assert!(
                s.report.residual < 1e-10,
                "{:?}: {}",
                s.report.method,
                s.report.residual
            );
            let worst = s
                .radiosity
                .iter()
                .flatten()
                .zip(direct.iter().flatten())
                .map(|(a, b)| (a - b).abs() / b.abs().max(1e-3))
                .fold(0.0, f64::max);
            assert!(worst < 1e-8, "{:?} off by {worst}", s.report.method);
        }
    }
}

#[test]
fn progressive_shooting_settles_elements_without_area() {
    // A buried element counts no area, so it never has the largest unshot power; it still
    // gathers, and must still reach its radiosity for the residual to fall.
    let (f, reflectance, emission, mut area) = system(40, 0.9, 0.8, 7);
    area[5] = 0.0;
    area[17] = 0.0;
    let sys = System {
        form_factors: &f,
        reflectance,
        emission,
        area,
    };
    let run = |method| {
        let settings = SolverSettings {
            method,
            tolerance: Some(1e-10),
            max_iterations: 100_000,
        };
        solve(&sys, &settings, &Progress::none()).unwrap()
    };
    let (direct, shot) = (run(Method::Direct), run(Method::Progressive));
    assert!(shot.report.residual < 1e-10, "{}", shot.report.residual);
    for k in [5, 17] {
        for c in 0..3 {
            let (a, b) = (shot.radiosity[k][c], direct.radiosity[k][c]);
            assert!((a - b).abs() <= 1e-8 * b.abs().max(1e-3), "{k}: {a} vs {b}");
        }
    }
}

#[test]
fn residual_history_decreases_for_jacobi() {
    let s = &solve_all(80, 1.0, 0.7)[1];
    let h = &s.report.residual_history;
    assert!(h.len() > 5);
    // Jacobi contracts the max-norm error by rho_max * row_sum = 0.7 per sweep; the 2-norm
    // relative residual reported here follows within a few percent.
    for w in h.windows(2) {
        assert!(w[1] <= w[0] * 0.75, "{} -> {}", w[0], w[1]);
    }
}

#[test]
fn energy_balance_holds_for_reciprocal_factors() {
    // Symmetric F with equal areas is reciprocal: the balance is then exact.
    let n = 40;
    let mut rng = Rng::for_pair(9, 0, 0);
    let mut values = vec![0.0f32; n * n];
    for i in 0..n {
        for j in i + 1..n {
            let v = (rng.next_f64() / n as f64) as f32;
            values[i * n + j] = v;
            values[j * n + i] = v;
        }
    }
    let f = FormFactors::from_rows(n, values);
    let sys = System {
        form_factors: &f,
        reflectance: vec![[0.6, 0.3, 0.9]; n],
        emission: (0..n).map(|i| [i as f64 % 2.0; 3]).collect(),
        area: vec![1.0; n],
    };
    let s = solve(&sys, &SolverSettings::default(), &Progress::none()).unwrap();
    for c in 0..3 {
        assert!(
            s.report.energy.relative_imbalance[c].abs() < 1e-5,
            "{:?}",
            s.report.energy
        );
    }
}

#[test]
fn reflectance_one_in_a_closed_system_has_no_solution() {
    let (f, _, emission, area) = system(30, 1.0, 1.0, 3);
    let sys = System {
        form_factors: &f,
        reflectance: vec![[1.0; 3]; 30],
        emission,
        area,
    };
    for method in [Method::GaussSeidel, Method::Direct] {
        let settings = SolverSettings {
            method,
            ..Default::default()
        };
        let e = solve(&sys, &settings, &Progress::none()).unwrap_err();
        assert!(matches!(e, SolveError::NoSolution { .. }), "{e}");
    }
}

#[test]
fn too_few_iterations_is_an_error_not_a_result() {
    let (f, reflectance, emission, area) = system(30, 1.0, 0.9, 5);
    let sys = System {
        form_factors: &f,
        reflectance,
        emission,
        area,
    };
    for method in [Method::Jacobi, Method::GaussSeidel, Method::Progressive] {
        let settings = SolverSettings {
            method,
            tolerance: Some(1e-12),
            max_iterations: 3,
        };
        let e = solve(&sys, &settings, &Progress::none()).unwrap_err();
        assert!(
            matches!(e, SolveError::NotConverged { .. }),
            "{method}: {e}"
        );
    }
}

#[test]
fn equal_channels_share_one_factorization() {
    let (f, _, emission, area) = system(20, 0.9, 0.5, 1);
    let grey = System {
        form_factors: &f,
        reflectance: vec![[0.5; 3]; 20],
        emission: emission.clone(),
        area: area.clone(),
    };
    assert_eq!(Factorization::distinct_channels(&grey), 1);
    let mixed = System {
        form_factors: &f,
        reflectance: vec![[0.5, 0.4, 0.5]; 20],
        emission,
        area,
    };
    assert_eq!(Factorization::distinct_channels(&mixed), 2);
}
