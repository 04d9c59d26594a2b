//! The Cornell box: solvers agree, relighting through the kept factorization, determinism,
//! visibility invariants, energy balance, and the exported solution scored against the
//! path-traced reference probes.

mod common;

use common::{data, run};
use radiosity::evaluate::{self, Matching};
use radiosity::form_factor::blockers::Blockers;
use radiosity::form_factor::edges::PolygonEdges;
use radiosity::form_factor::sample::Rng;
use radiosity::form_factor::{ElementGeometry, FormFactors, Receiver, Scratch, TransferContext};
use radiosity::mesh::Resolution;
use radiosity::pipeline;
use radiosity::pipeline::{Quality, Settings};
use radiosity::progress::Progress;
use radiosity::scene::cornell_box;
use radiosity::solve::{self, Factorization, Method, SolverSettings, System};
use radiosity::visibility::{Backend, Visibility};
use radiosity::{io, reconstruct};

fn small(elements: usize) -> Settings {
    let mut s = Settings::preset(Quality::Default);
    s.resolution = Resolution::ElementCount(elements);
    s.form_factors.shadow_rays = 4;
    s.reconstruct.method = reconstruct::Method::Average;
    // The dense method's matrix and mesh are what these tests look at.
    s.solver.method = Method::GaussSeidel;
    s
}

fn max_rel_diff(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    let scale = a.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
    a.iter()
        .flatten()
        .zip(b.iter().flatten())
        .map(|(x, y)| (x - y).abs() / scale)
        .fold(0.0, f64::max)
}

#[test]
fn all_solvers_agree() {
    let scene = cornell_box();
    let out = run(&scene, &small(600));
    let system = System::new(out.form_factors.as_ref().unwrap(), &out.mesh, &scene);
    let solve_with = |method| {
        let settings = SolverSettings {
            method,
            tolerance: Some(1e-10),
            max_iterations: 10_000,
        };
        solve::solve(&system, &settings, &Progress::none()).unwrap()
    };
    let direct = solve_with(Method::Direct);
    assert!(direct.report.residual < 1e-12, "{}", direct.report.residual);
    for method in [Method::Jacobi, Method::GaussSeidel, Method::Progressive] {
        let s = solve_with(method);
        assert!(
            s.report.residual < 1e-9,
            "{method}: residual {}",
            s.report.residual
        );
        let d = max_rel_diff(&s.radiosity, &direct.radiosity);
        assert!(d < 1e-5, "{method} differs from direct by {d:.2e}");
    }
    // Gauss-Seidel needs fewer sweeps than Jacobi.
    assert!(
        solve_with(Method::GaussSeidel).report.iterations
            < solve_with(Method::Jacobi).report.iterations
    );
}

#[test]
fn relighting_reuses_the_factorization() {
    let scene = cornell_box();
    let out = run(&scene, &small(500));
    let mut system = System::new(out.form_factors.as_ref().unwrap(), &out.mesh, &scene);
    let factorization = Factorization::new(&system);
    // New lighting: the light dimmed and blue, and the back wall glowing red.
    let back_wall = scene
        .surfaces
        .iter()
        .position(|s| s.name == "back_wall")
        .unwrap() as u32;
    let emission: Vec<[f64; 3]> = out
        .mesh
        .elements
        .iter()
        .zip(&system.emission)
        .map(|(e, old)| {
            if e.surface == back_wall {
                [2.0, 0.1, 0.1]
            } else {
                [0.2 * old[0], 0.2 * old[1], 0.9 * old[2]]
            }
        })
        .collect();
    let relit = factorization.solve(&emission);
    system.emission = emission;
    let fresh = solve::solve(
        &system,
        &SolverSettings {
            method: Method::GaussSeidel,
            tolerance: Some(1e-11),
            max_iterations: 10_000,
        },
        &Progress::none(),
    )
    .unwrap();
    let d = max_rel_diff(&relit, &fresh.radiosity);
    assert!(d < 1e-8, "relit vs fresh: {d:.2e}");
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let scene = cornell_box();
    let solve_in = |threads: usize| -> FormFactors {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| run(&scene, &small(300)).form_factors.unwrap())
    };
    let (one, three) = (solve_in(1), solve_in(3));
    for i in 0..one.len() {
        assert_eq!(one.row(i), three.row(i), "row {i}");
    }
}

#[test]
fn occlusion_only_removes_light_and_energy_balances() {
    let scene = cornell_box();
    let (mesh, _) = radiosity::mesh::mesh(&scene, Resolution::ElementCount(400)).unwrap();
    let geometry = ElementGeometry::of_mesh(&mesh);
    let visibility = Visibility::new(&pipeline::scene_triangles(&scene), Backend::Auto).unwrap();
    let blockers = Blockers::new(&scene);
    let edges = PolygonEdges::new(&scene, &mesh);
    let context = TransferContext {
        visibility: &visibility,
        blockers: &blockers,
        shadow_rays: 16,
        offset: 1e-5,
        edges: &edges,
    };
    let mut scratch = Scratch::default();
    let mut removed = 0.0;
    for (i, e) in mesh.elements.iter().enumerate() {
        let points = [(e.centroid.as_dvec3(), 1.0)];
        let receiver = Receiver {
            points: &points,
            normal: e.normal.as_dvec3(),
            polygon: e.polygon,
        };
        for (j, source) in geometry.iter().enumerate() {
            let t = context.transfer(
                &receiver,
                source,
                &mut Rng::for_pair(1, i as u64, j as u64),
                &mut scratch,
            );
            assert!(
                t.factor <= t.unoccluded * (1.0 + 1e-12),
                "pair ({i},{j}): {t:?}"
            );
            assert!(t.blocked <= t.rays);
            removed += t.unoccluded - t.factor;
        }
    }
    assert!(
        removed > 1.0,
        "the blocks must occlude something: {removed}"
    );
    // The box is open at the front: what is emitted is absorbed or escapes. The balance
    // holds to the reciprocity of the centroid factors: measured -1.2e-2 at 400 elements,
    // -7e-3 at 1000, -3.3e-3 at 2000.
    let occluded = run(&scene, &small(1000));
    let e = &occluded.solution.report.energy;
    for c in 0..3 {
        assert!(e.relative_imbalance[c].abs() < 1e-2, "{e:?}");
        assert!(e.escaped[c] > 0.05 * e.emitted[c], "{e:?}");
    }
}

#[test]
fn non_convergence_is_reported() {
    let scene = cornell_box();
    let mut s = small(200);
    s.solver.max_iterations = 2;
    let err = radiosity::pipeline::run(&scene, &s, &Progress::none())
        .err()
        .unwrap();
    assert!(err.to_string().contains("did not converge"), "{err}");
}

#[test]
fn default_preset_export_scores_within_one_point_seven_percent_over_three_seeds() {
    // The shadow rays' seed moves one run's score by about a quarter of it (seeds 1 to 5:
    // 1.24, 1.90, 1.45, 1.46, 1.46 %), so a bound on a single seed holds by that seed's
    // luck: any change in how the rays are drawn can cross it. The mean of three seeds
    // varies about a third as much. Measured: 1.53 % (seeds 1 to 3); with the floor meshed
    // whole under the blocks (elements straddling the contact lines), 1.83 % at seed 1.
    let scene = cornell_box();
    let probes = evaluate::load_probes(&data("cornell_box/probes.json")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let seeds = [1, 2, 3];
    let mut sum = 0.0;
    for seed in seeds {
        let settings = pipeline::Overrides {
            seed: Some(seed),
            ..Default::default()
        }
        .settings();
        let out = run(&scene, &settings);
        let path = dir.path().join(format!("cornell-{seed}.ply"));
        io::ply::write_lit_ply(&path, &out.lit, None).unwrap();
        let lit = io::ply::read_ply(&path).unwrap();
        let score = evaluate::score(&lit, &probes, Matching::default());
        assert_eq!(score.unmatched, 0);
        assert_eq!(score.overall.n, 370);
        sum += score.overall.rel_rms;
    }
    let mean = sum / seeds.len() as f64;
    assert!(mean <= 0.017, "mean probe relative RMS {mean:.4}");
}
