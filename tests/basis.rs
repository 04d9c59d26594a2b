//! Higher-order elements (bilinear, quadratic) against the exact cases: the furnace, the
//! rows' partition of unity, the convergence rate on Lambert's ceiling light, energy
//! balance and the Cornell box probes.

mod common;

use common::{case_scene, data, run};
use glam::DVec3;
use radiosity::evaluate::{self, Matching};
use radiosity::form_factor::kernel::point_to_polygon;
use radiosity::mesh::basis::Basis;
use radiosity::mesh::Resolution;
use radiosity::pipeline::{Overrides, Quality, Settings};
use radiosity::progress::Progress;
use radiosity::scene::cornell_box;
use radiosity::{pipeline, reconstruct, solve};

const HIGHER: [Basis; 2] = [Basis::Bilinear, Basis::Quadratic];

fn settings(basis: Basis, element_size: f64) -> Settings {
    let mut s = Settings {
        resolution: Resolution::ElementSize(element_size),
        basis,
        ..Settings::default()
    };
    s.solver.tolerance = Some(1e-9);
    s.solver.method = solve::Method::GaussSeidel;
    s.reconstruct.method = reconstruct::Method::Average;
    s
}

#[test]
fn furnace_gives_e_over_one_minus_rho_at_every_node() {
    let scene = case_scene("case3a_cube_furnace_rho0.5");
    let exact = std::f64::consts::PI / (1.0 - 0.5);
    for basis in HIGHER {
        for method in [solve::Method::GaussSeidel, solve::Method::Direct] {
            let mut s = settings(basis, 0.25);
            s.solver.method = method;
            let out = run(&scene, &s);
            let nodes = out.nodes.as_ref().unwrap().len();
            assert_eq!(out.solution.radiosity.len(), nodes);
            // A uniform field is its own lower order: the estimate vanishes.
            let estimate = out.report.error_estimate.as_ref().unwrap();
            assert!(estimate.max < 1e-5 * exact, "{basis}: {estimate:?}");
            for b in &out.solution.radiosity {
                for c in b {
                    assert!(
                        (c - exact).abs() / exact < 1e-5,
                        "{basis} {method}: {c} vs {exact}"
                    );
                }
            }
        }
    }
}

#[test]
fn rows_sum_to_one_in_the_closed_cube() {
    // The shape functions sum to one at every sub-cell, so each row is the sum of
    // closed-form factors over the whole enclosure: 1 up to f32 rounding.
    let scene = case_scene("case3a_cube_furnace_rho0.5");
    for basis in HIGHER {
        let out = run(&scene, &settings(basis, 0.2));
        let k = out.form_factors.as_ref().unwrap();
        let worst = (0..k.len())
            .map(|i| (k.row_sum(i) - 1.0).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-5, "{basis}: worst row sum error {worst:.2e}");
        // Every node, corners and edges of the cube included, took part.
        assert!(k.len() > 6 * 25, "{basis}: {} nodes", k.len());
        let e = &out.solution.report.energy;
        for c in 0..3 {
            assert!(e.relative_imbalance[c].abs() < 1e-5, "{basis}: {e:?}");
        }
    }
}

/// Relative RMS error on the floor of the ceiling-light scene of the radiosity field a
/// solution represents, against Lambert's point values `B = pi Le F(x -> light)`.
fn lambert_error(scene: &radiosity::scene::Scene, out: &pipeline::Output) -> f64 {
    let light = [
        DVec3::new(-0.5, -0.5, 2.0),
        DVec3::new(-0.5, 0.5, 2.0),
        DVec3::new(0.5, 0.5, 2.0),
        DVec3::new(0.5, -0.5, 2.0),
    ];
    let floor = scene
        .materials
        .iter()
        .position(|m| m.name == "floor")
        .unwrap() as u32;
    evaluate::field_error(out, floor, |x| {
        std::f64::consts::PI * point_to_polygon(x, DVec3::Z, &light, -DVec3::Z)
    })
}

/// [`lambert_error`] of a uniform mesh.
fn lambert_field_error(basis: Basis, element_size: f64) -> f64 {
    let scene = case_scene("case5a_ceiling_light");
    let out = run(&scene, &settings(basis, element_size));
    lambert_error(&scene, &out)
}

#[test]
fn error_falls_with_the_order_of_the_basis_on_the_ceiling_light() {
    // The floor only receives from the light, so the nodal values are Lambert's point
    // values and the error is the basis's interpolation error, O(h^(p+1)): halving h
    // divides it by 2, 4, 8. Measured: constant 4.88e-2 -> 2.44e-2 (2.00), bilinear
    // 5.30e-3 -> 1.33e-3 (3.98), quadratic 1.23e-4 -> 1.56e-5 (7.89).
    let ratio = |basis| {
        let (coarse, fine) = (
            lambert_field_error(basis, 0.25),
            lambert_field_error(basis, 0.125),
        );
        (coarse / fine, fine)
    };
    let (constant, constant_error) = ratio(Basis::Constant);
    let (bilinear, bilinear_error) = ratio(Basis::Bilinear);
    let (quadratic, quadratic_error) = ratio(Basis::Quadratic);
    assert!((1.7..2.3).contains(&constant), "constant: ratio {constant}");
    assert!((3.4..4.6).contains(&bilinear), "bilinear: ratio {bilinear}");
    assert!(quadratic > 6.5, "quadratic: ratio {quadratic}");
    assert!(
        bilinear_error < constant_error / 10.0,
        "{bilinear_error} vs {constant_error}"
    );
    assert!(
        quadratic_error < bilinear_error / 10.0,
        "{quadratic_error} vs {bilinear_error}"
    );
}

/// The error estimate's relative RMS over the floor of the ceiling-light scene (the
/// elements' estimates against their radiosity at the centre).
fn lambert_estimate(basis: Basis, element_size: f64) -> f64 {
    let scene = case_scene("case5a_ceiling_light");
    let out = run(&scene, &settings(basis, element_size));
    let estimate = out.report.error_estimate.as_ref().unwrap();
    let nodal = out.nodes.as_ref().unwrap();
    let (mut e2, mut b2) = (0.0, 0.0);
    for (e, element) in out.mesh.elements.iter().enumerate() {
        if scene.materials[element.material as usize].name != "floor" {
            continue;
        }
        let (u, v) = if element.corner_count() == 4 {
            (0.5, 0.5)
        } else {
            (1.0 / 3.0, 1.0 / 3.0)
        };
        let b = nodal.value_at(&out.mesh, e, u, v, &out.solution.radiosity)[0];
        e2 += element.area as f64 * estimate.elements[e].powi(2);
        b2 += element.area as f64 * b * b;
    }
    (e2 / b2).sqrt()
}

#[test]
fn the_error_estimate_falls_with_h_and_tracks_the_lower_order() {
    // Bilinear against its element means differs by h |grad B|: halving h halves it;
    // quadratic against its bilinear interpolant by h^2 |B''|: a quarter. Each estimates
    // the error of the order below, measured on the floor against Lambert's values.
    // Measured on the floor: bilinear 1.20e-1 -> 5.88e-2 (2.04), quadratic 7.77e-3 ->
    // 1.93e-3 (4.02); the lower orders' true RMS errors at h = 0.25 are 4.88e-2 and
    // 5.30e-3 (the estimate takes each element's largest difference, so it runs above).
    let (b1, b2) = (
        lambert_estimate(Basis::Bilinear, 0.25),
        lambert_estimate(Basis::Bilinear, 0.125),
    );
    let (q1, q2) = (
        lambert_estimate(Basis::Quadratic, 0.25),
        lambert_estimate(Basis::Quadratic, 0.125),
    );
    assert!((1.6..2.4).contains(&(b1 / b2)), "bilinear {b1} -> {b2}");
    assert!((3.2..4.8).contains(&(q1 / q2)), "quadratic {q1} -> {q2}");
    let constant_error = lambert_field_error(Basis::Constant, 0.25);
    let bilinear_error = lambert_field_error(Basis::Bilinear, 0.25);
    assert!(
        (1.0..4.0).contains(&(b1 / constant_error)),
        "{b1} vs {constant_error}"
    );
    assert!(
        (1.0..4.0).contains(&(q1 / bilinear_error)),
        "{q1} vs {bilinear_error}"
    );
}

#[test]
fn energy_balances_on_the_cornell_box() {
    let scene = cornell_box();
    for basis in HIGHER {
        let mut s = settings(basis, 0.0);
        s.resolution = Resolution::ElementCount(1000);
        s.form_factors.shadow_rays = 4;
        let out = run(&scene, &s);
        // Absorbed power integrates the collocated irradiance with the basis; the
        // imbalance is the quadrature's error, measured 5.9e-3 (bilinear) and -4.0e-3
        // (quadratic) at 1000 elements (constant elements: -7e-3).
        let e = &out.solution.report.energy;
        for c in 0..3 {
            assert!(e.relative_imbalance[c].abs() < 1e-2, "{basis}: {e:?}");
            assert!(e.escaped[c] > 0.05 * e.emitted[c], "{basis}: {e:?}");
        }
    }
}

#[test]
fn bilinear_matches_the_reference_probes_on_the_cornell_box() {
    let scene = cornell_box();
    let probes = evaluate::load_probes(&data("cornell_box/probes.json")).unwrap();
    let score = |basis: Basis, method: reconstruct::Method| {
        let mut s = Settings::preset(Quality::Default);
        s.resolution = Resolution::ElementCount(1000);
        s.basis = basis;
        s.reconstruct.method = method;
        // Constant elements on the same dense footing as the others.
        s.solver.method = solve::Method::GaussSeidel;
        let out = run(&scene, &s);
        let score = evaluate::score(&out.lit, &probes, Matching::default());
        assert_eq!(score.unmatched, 0);
        score.overall.rel_rms
    };
    let nodal = score(Basis::Bilinear, reconstruct::Method::Average);
    let bilinear = score(Basis::Bilinear, reconstruct::Method::Gather);
    let averaged = score(Basis::Constant, reconstruct::Method::Average);
    let gathered = score(Basis::Constant, reconstruct::Method::Gather);
    // Measured at 1000 elements: bilinear 3.78 % at the nodes, 3.21 % gathered from its
    // field; constant elements, meshed less the blocks' footprints (which bilinear ones are
    // not: their pieces' nodes would not meet), 2.06 % gathered and 6.52 % averaged. The
    // nodal values need no gather to beat averaging.
    assert!(nodal < 0.045, "{nodal}");
    assert!(nodal < 0.75 * averaged, "{nodal} vs {averaged}");
    assert!(bilinear < 0.9 * nodal, "{bilinear} vs {nodal}");
    assert!(gathered < 0.8 * bilinear, "{gathered} vs {bilinear}");
}

#[test]
fn adaptive_refinement_beats_a_finer_uniform_mesh_on_the_cornell_box() {
    // The estimate finds the contact shadows and the light's penumbrae: one pass from 1000
    // elements splits the elements holding 80 % of it. Measured: 971 nodes 3.78 %, after
    // one pass 1475 nodes 2.77 % (the estimate 2.85 % -> 2.13 %); uniform at 2000
    // elements, 1893 nodes, 3.29 %.
    let scene = cornell_box();
    let probes = evaluate::load_probes(&data("cornell_box/probes.json")).unwrap();
    let solve = |elements: usize, passes: usize| {
        let mut s = Settings::preset(Quality::Default);
        s.resolution = Resolution::ElementCount(elements);
        s.basis = Basis::Bilinear;
        s.adaptive_passes = passes;
        s.reconstruct.method = reconstruct::Method::Average;
        let out = run(&scene, &s);
        let score = evaluate::score(&out.lit, &probes, Matching::default());
        assert_eq!(score.unmatched, 0);
        (out, score.overall.rel_rms)
    };
    let (adaptive, adaptive_error) = solve(1000, 1);
    let (uniform, uniform_error) = solve(2000, 0);
    let passes = &adaptive.report.adaptive;
    assert_eq!(passes.len(), 2);
    assert!(passes[1].hanging > 0, "{passes:?}");
    assert!(passes[1].estimate < 0.85 * passes[0].estimate, "{passes:?}");
    let (nodes, uniform_nodes) = (passes[1].nodes, uniform.nodes.as_ref().unwrap().len());
    assert!(nodes < uniform_nodes, "{nodes} vs {uniform_nodes}");
    assert!(
        adaptive_error < 0.9 * uniform_error,
        "{adaptive_error} ({nodes} nodes) vs {uniform_error} ({uniform_nodes})"
    );
    // Hanging nodes are constrained, not lost: the power still balances.
    let e = &adaptive.solution.report.energy;
    for c in 0..3 {
        assert!(e.relative_imbalance[c].abs() < 1e-2, "{e:?}");
    }
}

#[test]
fn each_adaptive_pass_lowers_the_error_of_lamberts_field() {
    let scene = case_scene("case5a_ceiling_light");
    let error = |passes: usize| {
        let mut s = settings(Basis::Bilinear, 0.25);
        s.adaptive_passes = passes;
        let out = run(&scene, &s);
        (
            lambert_error(&scene, &out),
            out.nodes.as_ref().unwrap().len(),
        )
    };
    // Each pass splits where the field varies most, under the light's edge, and the
    // error against Lambert's values falls. Measured: 314 nodes 0.530 %, 850 nodes
    // 0.380 %, 2197 nodes 0.162 %. On so smooth a field uniform refinement does better per
    // node (1170 nodes 0.133 %): the estimate follows the variation, which a bilinear
    // element represents well.
    let (e0, n0) = error(0);
    let (e1, n1) = error(1);
    let (e2, n2) = error(2);
    assert!(n0 < n1 && n1 < n2, "{n0} {n1} {n2}");
    assert!(e1 < 0.8 * e0 && e2 < 0.6 * e1, "{e0} {e1} {e2}");
}

#[test]
fn basis_is_a_setting_of_files_and_flags() {
    let file: Overrides = toml::from_str("basis = \"quadratic\"").unwrap();
    assert_eq!(file.settings().basis, Basis::Quadratic);
    let flags = Overrides {
        basis: Some(Basis::Bilinear),
        ..Default::default()
    };
    assert_eq!(file.then(&flags).settings().basis, Basis::Bilinear);
    assert_eq!(Overrides::default().settings().basis, Basis::Constant);
    let adaptive: Overrides = toml::from_str("basis = \"bilinear\"\nadapt = 2").unwrap();
    assert_eq!(adaptive.settings().adaptive_passes, 2);
    let too_many: Overrides = toml::from_str("adapt = 9").unwrap();
    assert!(too_many.validate().unwrap_err().contains("at most 8"));
    assert!("cubic".parse::<Basis>().is_err());
    // `auto` is the hierarchical solver for constant elements only.
    assert_eq!(
        solve::Method::Auto.resolve(Basis::Bilinear),
        solve::Method::GaussSeidel
    );
    assert_eq!(
        solve::Method::Auto.resolve(Basis::Constant),
        solve::Method::Hierarchical
    );
    // The hierarchical solver keeps constant elements and says so.
    let mut s = settings(Basis::Bilinear, 0.2);
    s.solver.method = solve::Method::Hierarchical;
    let err = pipeline::run(&cornell_box(), &s, &Progress::none())
        .err()
        .unwrap();
    assert!(err.to_string().contains("dense solver"), "{err}");
    // Adaptive refinement needs the bilinear basis, and says so rather than ignore it.
    let mut s = settings(Basis::Constant, 0.2);
    s.adaptive_passes = 1;
    let err = pipeline::run(&cornell_box(), &s, &Progress::none())
        .err()
        .unwrap();
    assert!(err.to_string().contains("bilinear"), "{err}");
}
