//! The run's check of its own energy account: the light a solution lets escape against the
//! share of rays leaving the surfaces that hit nothing. Correct runs of closed and open
//! scenes pass it; a solution whose factors fall short is flagged, by the amount it drops.

mod common;

use common::{case_scene, run};
use radiosity::form_factor::FormFactors;
use radiosity::pipeline::{scene_triangles, Overrides};
use radiosity::progress::Progress;
use radiosity::scene::cornell_box;
use radiosity::solve::{self, escape, Method, SolverSettings, System};
use radiosity::visibility::{Backend, Visibility};

fn with_solver(method: Method) -> radiosity::pipeline::Settings {
    Overrides {
        solver: Some(method),
        elements: Some(600),
        ..Default::default()
    }
    .settings()
}

#[test]
fn correct_runs_lose_no_light() {
    // The closed cube lets nothing out; the open one (floor removed) a sixth of the
    // light of a point at its centre and more from its walls; the Cornell box its open
    // front's share. Measured: every solver's account within 0.3 % of the rays'.
    let closed = case_scene("case3a_cube_furnace_rho0.5");
    let mut open = closed.clone();
    open.polygons
        .retain(|p| !p.vertices.iter().all(|v| v.z == 0.0));
    for (scene, escapes) in [(&closed, false), (&open, true), (&cornell_box(), true)] {
        for method in [Method::Hierarchical, Method::GaussSeidel] {
            let out = run(scene, &with_solver(method));
            let c = &out.report.escape;
            assert!(c.warning.is_none(), "{} {method:?}: {c:?}", scene.name);
            assert!(
                c.lost.abs() < 4.0 * c.noise + escape::TOLERATED,
                "{} {method:?}: {c:?}",
                scene.name
            );
            assert_eq!(c.rays > 0.05, escapes, "{} {method:?}: {c:?}", scene.name);
            if !escapes {
                assert_eq!(c.rays, 0.0, "{c:?}");
            }
        }
    }
}

#[test]
fn factors_that_fall_short_are_flagged_by_what_they_drop() {
    // The closed cube's matrix with every factor a tenth short: a tenth of the light
    // leaving each element arrives nowhere, which the rays do not see.
    let scene = case_scene("case3a_cube_furnace_rho0.5");
    let out = run(&scene, &with_solver(Method::GaussSeidel));
    let exact = out
        .form_factors
        .as_ref()
        .expect("a dense run keeps its matrix");
    let n = exact.len();
    let short: Vec<f32> = (0..n)
        .flat_map(|i| exact.row(i).iter().map(|f| 0.9 * f).collect::<Vec<_>>())
        .collect();
    let short = FormFactors::from_rows(n, short);
    let system = System::new(&short, &out.mesh, &scene);
    let lossy = solve::solve(&system, &SolverSettings::default(), &Progress::none())
        .expect("the short system solves");
    let visibility = Visibility::new(&scene_triangles(&scene), Backend::Auto).unwrap();
    let c = escape::check(&out.lit, &lossy.report.energy, &visibility, escape::RAYS, 1);
    assert!(c.warning.is_some(), "{c:?}");
    assert_eq!(c.rays, 0.0, "{c:?}");
    // The exact matrix's rows sum to one within the factors' own error (measured 0.3 %).
    assert!((c.lost - 0.1).abs() < 5e-3, "{c:?}");
    // The correct solution, checked the same way, is not.
    let c = escape::check(
        &out.lit,
        &out.report.solve.energy,
        &visibility,
        escape::RAYS,
        1,
    );
    assert!(c.warning.is_none(), "{c:?}");
}
