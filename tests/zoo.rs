//! The geometry zoo (`scene::zoo`): closed scenes of every kind of shape where every surface
//! emits `pi (1 - rho)` and reflects `rho`, so that `B = pi` exactly at every vertex that
//! sees into the scene. The bounds are about twice the errors measured on these seeds
//! (BENCHMARKS.md, "Geometry zoo", has the whole zoo).

mod common;

use common::run;
use radiosity::mesh::Resolution;
use radiosity::pipeline::Settings;
use radiosity::scene::zoo::{case, ErrorStats, Reflectance, Shape};
use radiosity::solve::Method;

/// The errors of the zoo's `shape` at `seed` and uniform reflectance `rho`.
fn errors(shape: Shape, seed: u64, rho: f64, settings: &Settings) -> ErrorStats {
    let c = case(shape, seed, Reflectance::Uniform(rho));
    let e = c.errors(&run(&c.scene, settings).lit);
    assert!(
        e.vertices > 100,
        "{shape:?} {seed}: {} vertices",
        e.vertices
    );
    e
}

/// Gauss-Seidel on `elements` elements, displayed by `display` (the preset's otherwise).
fn gauss_seidel(elements: usize, display: Option<radiosity::reconstruct::Method>) -> Settings {
    let mut settings = Settings::default();
    settings.solver.method = Method::GaussSeidel;
    settings.resolution = Resolution::ElementCount(elements);
    if let Some(m) = display {
        settings.reconstruct.method = m;
    }
    settings
}

#[test]
fn hierarchical_radiosity_finds_the_furnace_value_inside_a_tessellated_sphere() {
    // Seeds 1 and 2: 800 and 338 polygons. Measured RMS and worst vertex: 0.64 % and
    // +1.7 %, 0.65 % and +1.9 % at rho 0.5; 1.1 % and +2.6 %, 1.3 % and +4.6 % at 0.9. With
    // the cluster links' factors from the points model between their centres, every
    // patch's factors summed to 0.92 and the inside of a sphere of 768 faces read 12 % low
    // at rho 0.5, 45 % at 0.9; the ring of display vertices about each pole read black.
    for (rho, rms, worst) in [(0.5, 0.012, 0.035), (0.9, 0.025, 0.08)] {
        for seed in [1, 2] {
            let e = errors(Shape::SphereInside, seed, rho, &Settings::default());
            assert!(
                e.rms < rms && e.max.abs() < worst,
                "rho {rho} seed {seed}: {e:?}"
            );
        }
    }
}

#[test]
fn the_display_takes_a_near_patch_through_its_own_kernel() {
    // Two balls touching, seed 1, rho 0.5 (906 polygons): beside the contact the links
    // from the other ball's patches into the clusters above a point's root, taken at the
    // point through the points model scaled by the link's correction, brought 11.8 W/m^2
    // where the whole hemisphere brings pi: RMS 6.5 %, the worst vertex +184 %. With each
    // source patch's own kernel at the point: 3.9 % and +81 % (the rest is the solution's
    // own error at the contact).
    let mut settings = Settings::default();
    settings.solver.method = Method::Hierarchical;
    let e = errors(Shape::BallsTouching, 1, 0.5, &settings);
    assert!(e.rms < 0.05 && e.max.abs() < 1.2, "{e:?}");
}

#[test]
fn the_display_moves_a_cluster_links_factor_by_the_models_change() {
    // Inside a torus at rho 0.5, seeds 0 and 1: a cluster link whose model at its
    // receiver's centre is nearly zero carries a correction of up to 207, and the model
    // at a point scaled by it made the worst vertices +27 % and +35 % (RMS 0.86 % over the
    // two). The factor moved by the model's change instead: RMS 0.29 %, worst -2.1 %.
    let mut settings = Settings::default();
    settings.solver.method = Method::Hierarchical;
    for seed in [0, 1] {
        let e = errors(Shape::TorusInside, seed, 0.5, &settings);
        assert!(e.rms < 0.01 && e.max.abs() < 0.05, "seed {seed}: {e:?}");
    }
}

#[test]
fn dense_radiosity_finds_the_furnace_value_on_curved_solids_slabs_concave_rooms_and_t_junctions() {
    let settings = gauss_seidel(600, None);
    // Measured over seeds 0 and 1 at 600 elements, RMS at most 0.21 % and the worst vertex
    // 1.9 % (a ball at rho 0.9).
    for shape in [Shape::Ball, Shape::Slabs, Shape::URoom, Shape::TJunctions] {
        for rho in [0.5, 0.9] {
            for seed in [0, 1] {
                let e = errors(shape, seed, rho, &settings);
                assert!(
                    e.rms < 5e-3 && e.max.abs() < 0.04,
                    "{shape:?} rho {rho} seed {seed}: {e:?}"
                );
            }
        }
    }
}

#[test]
fn an_element_count_is_spent_on_the_walls_beside_a_mesh_of_small_triangles() {
    // The blob: 1,300 small triangles standing in a room, 600 elements asked for. When
    // every polygon counted against the 600, each wall stayed one element, whose centroid
    // stands badly for what the wall sees past the blob: seed 0 read 6.1 % dark on
    // average and lost a tenth of the light leaving its surfaces. Measured now on seeds 0
    // and 1: mean -0.24 % and -0.10 %, none lost (0.01 %); the worst vertices (21 to 56 %)
    // are where the blob touches the floor.
    let settings = gauss_seidel(600, Some(radiosity::reconstruct::Method::Average));
    for seed in [0, 1] {
        let c = case(Shape::Blob, seed, Reflectance::Uniform(0.5));
        let out = run(&c.scene, &settings);
        let e = c.errors(&out.lit);
        assert!(e.mean.abs() < 5e-3 && e.rms < 0.05, "seed {seed}: {e:?}");
        let escape = &out.report.escape;
        assert!(
            escape.lost.abs() < 2e-3 && escape.warning.is_none(),
            "{escape:?}"
        );
    }
}

#[test]
fn auto_solves_again_densely_where_the_hierarchy_loses_light() {
    // Among the slivers at rho 0.9 the hierarchical solution drops 0.67 % of the light
    // leaving the surfaces and reads 5.6 % dark. `auto` sees the loss against the rays
    // and solves again with Gauss-Seidel: measured RMS 0.10 %, nothing lost.
    let c = case(Shape::Slivers, 0, Reflectance::Uniform(0.9));
    let out = run(&c.scene, &Settings::default());
    let e = c.errors(&out.lit);
    assert!(e.rms < 5e-3, "{e:?}");
    assert!(
        out.report.escape.warning.is_none(),
        "{:?}",
        out.report.escape
    );
    assert_eq!(
        out.report.solve.method,
        Method::GaussSeidel,
        "{:?}",
        out.report.notes
    );
    assert_eq!(out.report.notes.len(), 1, "{:?}", out.report.notes);
}

#[test]
fn receivers_whose_links_err_together_are_split() {
    // Hierarchical, seed 0, rho 0.9. Links each within the tolerance whose errors at one
    // point of their receiver share a sign: judged one by one, inside the cone, the
    // cylinder and the dome the leaves' factors summed to 0.97 and the solution read 22,
    // 17 and 8 % dark (RMS), among the slivers 46 %. Judged together as well, measured:
    // 1.5, 1.8, 1.4 and 5.6 %.
    let mut settings = Settings::default();
    settings.solver.method = Method::Hierarchical;
    for (shape, rms) in [
        (Shape::ConeInside, 0.03),
        (Shape::CylinderInside, 0.03),
        (Shape::DomeInside, 0.03),
        (Shape::Slivers, 0.08),
    ] {
        let e = errors(shape, 0, 0.9, &settings);
        assert!(e.rms < rms, "{shape:?}: {e:?}");
    }
}

#[test]
fn the_two_faces_of_a_sheet_do_not_see_each_other() {
    // An irregular sheet across a room, each triangle once each way, back to back. A
    // point of one face lies in the plane of its twin, where the kernel's contour sum is
    // decided by rounding: it gave a factor of 1 to the twin for about half the elements,
    // and the dense solution created light (4 % of what left the surfaces): here RMS 26 %,
    // the worst vertex +160 %. Measured now at 300 elements on seed 0: RMS 0.16 % and
    // 0.29 %, worst 1.0 % and 1.8 %, nothing lost or made.
    let settings = gauss_seidel(300, Some(radiosity::reconstruct::Method::Average));
    for rho in [0.5, 0.9] {
        let c = case(Shape::Sheet, 0, Reflectance::Uniform(rho));
        let out = run(&c.scene, &settings);
        let e = c.errors(&out.lit);
        assert!(e.rms < 5e-3 && e.max.abs() < 0.04, "rho {rho}: {e:?}");
        let escape = &out.report.escape;
        assert!(escape.lost.abs() < 2e-3, "{escape:?}");
    }
}

#[test]
fn every_dense_solver_and_basis_finds_the_furnace_value() {
    // 300 elements, seed 0. Measured: Jacobi, progressive and direct alike (0.06 % RMS on
    // the ball at rho 0.5, 0.13 % at 0.9, worst 1.0 %; the U room 0.10 and 0.22 %, worst
    // 1.2 %); quadratic 0.02 to 0.18 %, worst 1.7 %; bilinear 0.05 and 0.15 % on the ball
    // and 0.21 % on the U room at 0.5. (Bilinear in the U room at 0.9 is 2.5 % RMS, worst
    // -7 %: its corners, not bounded here.)
    use radiosity::mesh::basis::Basis;
    let cases = [
        (Shape::Ball, 0.5),
        (Shape::Ball, 0.9),
        (Shape::URoom, 0.5),
        (Shape::URoom, 0.9),
    ];
    let methods = [
        (Method::Jacobi, Basis::Constant),
        (Method::Progressive, Basis::Constant),
        (Method::Direct, Basis::Constant),
        (Method::GaussSeidel, Basis::Bilinear),
        (Method::GaussSeidel, Basis::Quadratic),
    ];
    for (method, basis) in methods {
        for (shape, rho) in cases {
            if basis == Basis::Bilinear && shape == Shape::URoom && rho > 0.8 {
                continue;
            }
            let mut settings = Settings::default();
            settings.solver.method = method;
            settings.basis = basis;
            settings.resolution = Resolution::ElementCount(300);
            let e = errors(shape, 0, rho, &settings);
            assert!(
                e.rms < 5e-3 && e.max.abs() < 0.03,
                "{method:?} {basis:?} {shape:?} rho {rho}: {e:?}"
            );
        }
    }
}
