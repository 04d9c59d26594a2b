//! The exact analytic cases: point-to-polygon factors by Lambert's formula, Howell's
//! plate-to-plate factors, the closed-cube furnace, and every check of each case's
//! expected.json (the same checks as the reference check script).

mod common;

use common::{case_scene, data, run};
use glam::DVec3;
use radiosity::evaluate::{load_checks, run_checks};
use radiosity::form_factor::kernel::point_to_polygon;
use radiosity::mesh::Resolution;
use radiosity::pipeline::Settings;
use radiosity::scene::Scene;
use radiosity::{reconstruct, solve};

const CASES: [&str; 4] = [
    "case1_parallel_squares_white_receiver",
    "case2_perpendicular_squares",
    "case3a_cube_furnace_rho0.5",
    "case5a_ceiling_light",
];

fn settings(element_size: f64) -> Settings {
    let mut s = Settings {
        resolution: Resolution::ElementSize(element_size),
        ..Settings::default()
    };
    s.solver.tolerance = Some(1e-9);
    s.solver.method = solve::Method::GaussSeidel;
    s
}

/// Area-weighted factor from the elements on polygons with material `from` to those with
/// material `to`: `F_12 = sum_{i in 1} A_i sum_{j in 2} F_ij / A_1`.
fn plate_factor(
    scene: &Scene,
    element_size: f64,
    receiver_points: usize,
    from: &str,
    to: &str,
) -> f64 {
    let mut s = settings(element_size);
    s.form_factors.receiver_points = receiver_points;
    s.reconstruct.method = reconstruct::Method::Average;
    let out = run(scene, &s);
    let is = |e: &radiosity::mesh::Element, name: &str| {
        scene.materials[e.material as usize].name == name
    };
    let (mut sum, mut area) = (0.0, 0.0);
    for (i, ei) in out.mesh.elements.iter().enumerate() {
        if !is(ei, from) {
            continue;
        }
        area += ei.area as f64;
        for (j, ej) in out.mesh.elements.iter().enumerate() {
            if is(ej, to) {
                sum += ei.area as f64 * out.form_factors.as_ref().unwrap().get(i, j) as f64;
            }
        }
    }
    sum / area
}

#[test]
fn kernel_matches_lambert_on_the_ceiling_light_floor() {
    let light = [
        DVec3::new(-0.5, -0.5, 2.0),
        DVec3::new(-0.5, 0.5, 2.0),
        DVec3::new(0.5, 0.5, 2.0),
        DVec3::new(0.5, -0.5, 2.0),
    ];
    let checks = load_checks(&data("case5a_ceiling_light/expected.json")).unwrap();
    let mut tested = 0;
    for c in checks
        .iter()
        .filter(|c| c.kind == "probe" && c.name.starts_with("floor"))
    {
        let x = DVec3::from(c.point.unwrap());
        // Floor radiosity = irradiance = pi * Le * F (rho = 1, Le = 1).
        let b = std::f64::consts::PI * point_to_polygon(x, DVec3::Z, &light, -DVec3::Z);
        let rel = (b - c.expected[0]).abs() / c.expected[0];
        assert!(
            rel < 1e-3,
            "{}: {b} vs {} ({rel:.2e})",
            c.name,
            c.expected[0]
        );
        tested += 1;
    }
    assert_eq!(tested, 11);
}

#[test]
fn element_factors_match_howell() {
    // Parallel squares (Howell C-11) and perpendicular squares sharing an edge (C-14), at
    // 8 x 8 elements per square, centroid collocation.
    let cases = [
        ("case1_parallel_squares_white_receiver", 0.199824895698),
        ("case2_perpendicular_squares", 0.200043776075),
    ];
    for (case, exact) in cases {
        let scene = case_scene(case);
        let f = plate_factor(&scene, 0.125, 1, "receiver", "emitter");
        let rel = (f - exact).abs() / exact;
        assert!(rel < 5e-3, "{case}: F = {f}, Howell {exact}, rel {rel:.2e}");
    }
}

#[test]
fn reciprocity_holds_to_quadrature_accuracy() {
    let scene = case_scene("case2_perpendicular_squares");
    // Both plates as wholes: A_1 F_12 = A_2 F_21 (equal areas, so F_12 = F_21).
    let f12 = plate_factor(&scene, 0.125, 3, "receiver", "emitter");
    let f21 = plate_factor(&scene, 0.125, 3, "emitter", "receiver");
    assert!((f12 - f21).abs() / f12 < 1e-3, "F12 {f12} F21 {f21}");
    // Element pairs: the mismatch is the receiver quadrature's error, O(h^2) in the
    // midpoint rule, so 3 x 3 points must cut it well below the centroid's.
    let mismatch = |m: usize| {
        let mut s = settings(0.25);
        s.form_factors.receiver_points = m;
        s.reconstruct.method = reconstruct::Method::Average;
        let out = run(&scene, &s);
        let a: Vec<f64> = out.mesh.elements.iter().map(|e| e.area as f64).collect();
        let (mut diff, mut total, mut worst) = (0.0, 0.0, 0.0f64);
        for i in 0..a.len() {
            for j in 0..a.len() {
                let x = a[i] * out.form_factors.as_ref().unwrap().get(i, j) as f64;
                let y = a[j] * out.form_factors.as_ref().unwrap().get(j, i) as f64;
                diff += (x - y).abs();
                total += x;
                if x > 0.0 {
                    worst = worst.max((x - y).abs() / x);
                }
            }
        }
        (diff / total, worst)
    };
    let (weighted1, worst1) = mismatch(1);
    let (weighted3, worst3) = mismatch(3);
    assert!(weighted3 < 5e-3, "weighted reciprocity error {weighted3}");
    assert!(weighted3 < weighted1 / 4.0, "{weighted3} vs {weighted1}");
    assert!(worst3 < worst1 / 4.0, "{worst3} vs {worst1}");
}

#[test]
fn row_sums_are_one_in_the_closed_cube() {
    let scene = case_scene("case3a_cube_furnace_rho0.5");
    let out = run(&scene, &settings(0.125));
    for i in 0..out.form_factors.as_ref().unwrap().len() {
        let s = out.form_factors.as_ref().unwrap().row_sum(i);
        assert!((s - 1.0).abs() < 1e-3, "row {i} sums to {s}");
    }
    // Energy: emitted = absorbed in a closed scene.
    let e = &out.solution.report.energy;
    for c in 0..3 {
        assert!(e.relative_imbalance[c].abs() < 1e-3, "{e:?}");
        assert!(e.escaped[c] / e.emitted[c] < 1e-3, "{e:?}");
    }
}

#[test]
fn furnace_radiosity_is_e_over_one_minus_rho() {
    let scene = case_scene("case3a_cube_furnace_rho0.5");
    let exact = std::f64::consts::PI / (1.0 - 0.5);
    for method in [solve::Method::GaussSeidel, solve::Method::Direct] {
        let mut s = settings(0.125);
        s.solver.method = method;
        let out = run(&scene, &s);
        for b in &out.solution.radiosity {
            for c in b {
                assert!((c - exact).abs() / exact < 5e-3, "{method}: {c} vs {exact}");
            }
        }
    }
}

#[test]
fn every_check_of_every_case_passes() {
    for case in CASES {
        let scene = case_scene(case);
        let out = run(&scene, &settings(0.125));
        let checks = load_checks(&data(&format!("{case}/expected.json"))).unwrap();
        let results = run_checks(&out.lit, &checks);
        assert_eq!(results.len(), checks.len());
        for r in &results {
            assert!(
                r.pass,
                "{case}: {} got {:?} expected {:?} (rel err {:.2e})",
                r.name, r.got, r.expected, r.max_rel_err
            );
        }
    }
}
