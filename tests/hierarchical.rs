//! Hierarchical radiosity: the furnace and energy balance in a closed cube and a closed
//! furnished room, agreement with the dense solver on the Cornell box, and link counts that
//! grow sub-quadratically with the scene.

mod common;

use common::{case_scene, data, run};
use radiosity::evaluate::{self, Matching};
use radiosity::mesh::Resolution;
use radiosity::pipeline::Settings;
use radiosity::scene::{cornell_box, generate};
use radiosity::solve::Method;

fn hierarchical(display: usize) -> Settings {
    let mut s = Settings::default();
    s.solver.method = Method::Hierarchical;
    s.solver.tolerance = 1e-9;
    s.resolution = Resolution::ElementCount(display);
    s
}

#[test]
fn furnace_and_energy_balance_in_the_closed_cube() {
    // Every face emits E and reflects 0.5: B = E / (1 - rho) everywhere.
    let scene = case_scene("case3a_cube_furnace_rho0.5");
    let out = run(&scene, &hierarchical(2000));
    let expected = scene.materials[0].exitance()[0] as f64 / 0.5;
    let (mut sum, mut area) = (0.0, 0.0);
    for (e, b) in out.mesh.elements.iter().zip(&out.solution.radiosity) {
        sum += e.area as f64 * b[0];
        area += e.area as f64;
    }
    let mean = sum / area / expected - 1.0;
    let worst = out
        .lit
        .radiosity
        .iter()
        .map(|b| (b[0] as f64 / expected - 1.0).abs())
        .fold(0.0, f64::max);
    let e = &out.report.solve.energy;
    // Measured: mean +0.43 %, worst vertex 7.8 % (on the cube's edges); +0.35 % and 6.9 %
    // before the final sweeps gathered from split sources' children, which resolves the
    // leaves' own excess along the edges. Sources taken as points rather than disks: +0.94 %.
    assert!(mean.abs() < 5e-3, "mean radiosity off by {mean}");
    assert!(worst < 0.08, "a display vertex is off by {worst}");
    // Closed: all that is emitted is absorbed (measured +0.7 %). The link sums' own error,
    // reported as escaped light, is larger (measured 4 %).
    assert!((e.absorbed[0] / e.emitted[0] - 1.0).abs() < 0.02, "{e:?}");
    assert!(e.escaped[0] < 0.06 * e.emitted[0], "{e:?}");
}

#[test]
fn agrees_with_the_dense_solver_on_the_cornell_box() {
    let scene = cornell_box();
    let probes = evaluate::load_probes(&data("cornell_box/probes.json")).unwrap();
    let mut dense = Settings::default();
    dense.solver.method = Method::GaussSeidel;
    let dense = run(&scene, &dense);
    let mut s = hierarchical(8000);
    s.reconstruct.display_subdivision = 1;
    let hier = run(&scene, &s);
    // Surface by surface, the area-weighted mean radiosity of the two solutions.
    let means = |out: &radiosity::pipeline::Output| {
        let mut m = vec![(0.0f64, 0.0f64); scene.surfaces.len()];
        for (e, b) in out.mesh.elements.iter().zip(&out.solution.radiosity) {
            let s = &mut m[e.surface as usize];
            s.0 += e.area as f64 * (b[0] + b[1] + b[2]);
            s.1 += e.area as f64;
        }
        m.into_iter().map(|(b, a)| b / a).collect::<Vec<_>>()
    };
    let (a, b) = (means(&dense), means(&hier));
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (y / x - 1.0).abs())
        .fold(0.0, f64::max);
    // Measured: the leaves' means agree within 16 % (lowest on the block faces, whose leaves
    // along the floor come out dark); the gathered display scores 2.3 % on the probes
    // against the dense solver's 1.2 % (3.0 % when the blocks' footprints were not left out
    // of the floor's leaves, 4.0 % when links also gathered from split sources' averages
    // rather than their children).
    assert!(worst < 0.2, "surface means differ by {worst}");
    let score = evaluate::score(&hier.lit, &probes, Matching::default());
    assert!(score.overall.rel_rms < 0.03, "{}", score.overall.rel_rms);
    let h = hier.report.hierarchy.as_ref().unwrap();
    assert!(h.leaves > 1000 && h.links > h.leaves, "{h:?}");
}

#[test]
fn links_grow_sub_quadratically_with_the_scene() {
    let links = |triangles: usize| {
        let scene = generate::room(triangles);
        let out = run(&scene, &hierarchical(1));
        let h = out.report.hierarchy.unwrap();
        (scene.polygons.len(), h.links)
    };
    let (p1, l1) = links(1_000);
    let (p2, l2) = links(8_000);
    let growth = (l2 as f64 / l1 as f64).ln() / (p2 as f64 / p1 as f64).ln();
    // Quadratic would be 2; measured 0.56 from 1k to 16k triangles.
    assert!(
        growth < 1.0,
        "links {l1} -> {l2} for {p1} -> {p2} polygons: exponent {growth}"
    );
}

#[test]
fn the_closed_room_absorbs_what_it_emits() {
    // Tables, legs and clustered spheres: light reaches most surfaces through cluster
    // links, whose projected areas and shadow rays must neither lose nor make energy.
    let out = run(&generate::room(1_000), &hierarchical(1));
    let e = &out.report.solve.energy;
    let ratio = e.absorbed[0] / e.emitted[0];
    // Measured: 0.943. The rest is lost where it should be: on the backs of the light
    // panels, one-sided and so black, that hang 1 mm below the ceiling (the ceiling's link
    // sums are 7 % short), and in leaves straddling the tables' contact lines.
    assert!(
        (0.92..1.02).contains(&ratio),
        "absorbed {ratio} of emitted: {e:?}"
    );
    let h = out.report.hierarchy.as_ref().unwrap();
    assert!(h.cluster_links > 0, "{h:?}");
    // The display follows the leaves (the floor alone is one polygon split into hundreds),
    // so each leaf gives at least one displayed triangle.
    assert!(
        out.lit.triangles.len() >= h.leaves && out.report.mesh.elements >= h.leaves,
        "{} triangles for {} leaves",
        out.lit.triangles.len(),
        h.leaves
    );
}
