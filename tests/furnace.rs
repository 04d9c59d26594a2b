//! Random furnaces (`scene::furnace`): rooms of boxes that float, stand on the floor or cross
//! one another, where every surface emits and reflects alike, so that the exact radiosity
//! is `E / (1 - rho)` at every visible point. Each solver must converge on every scene and
//! come within a measured bound of the exact value: the bounds are 1.6 to 2 times the
//! means measured on these seeds (BENCHMARKS.md, "Random furnaces", has twelve).

mod common;

use common::run;
use radiosity::mesh::Resolution;
use radiosity::pipeline::Settings;
use radiosity::scene::furnace::{furnace, FurnaceErrors, Layout};
use radiosity::solve::Method;

const SEEDS: u64 = 4;

/// The means, over [`SEEDS`] furnaces of `layout`, of the RMS errors of all visible
/// vertices and of those clear of contacts, and of the largest error's size.
fn mean_errors(layout: Layout, settings: &Settings) -> (f64, f64, f64) {
    let errors: Vec<FurnaceErrors> = (0..SEEDS)
        .map(|seed| {
            let f = furnace(seed, layout);
            let e = f.errors(&run(&f.scene, settings).lit);
            assert!(
                e.all.vertices > 0 && e.all.rms.is_finite(),
                "{layout:?} {seed}"
            );
            e
        })
        .collect();
    let mean =
        |pick: fn(&FurnaceErrors) -> f64| errors.iter().map(pick).sum::<f64>() / SEEDS as f64;
    (
        mean(|e| e.all.rms),
        mean(|e| e.clear.rms),
        mean(|e| e.all.max.abs()),
    )
}

#[test]
fn hierarchical_radiosity_is_e_over_one_minus_rho_among_random_boxes() {
    // Measured means (all, clear), default preset: floating 0.64 %, 0.59 %; standing
    // 0.96 %, 0.54 %; crossing 4.11 %, 2.67 %. The first crossing furnace made the sweeps
    // diverge while the solver extrapolated whether or not it paid.
    for (layout, all, clear) in [
        (Layout::Floating, 0.012, 0.012),
        (Layout::Standing, 0.02, 0.01),
        (Layout::Crossing, 0.07, 0.045),
    ] {
        let (a, c, largest) = mean_errors(layout, &Settings::default());
        assert!(a < all && c < clear, "{layout:?}: {a} (all), {c} (clear)");
        // Floor vertices in front of a standing box, in a leaf the box covers but for a
        // strip, read 18 % off at worst on average (26 % while they took their links'
        // visibility, found from the open part behind the box).
        if layout == Layout::Standing {
            assert!(
                largest < 0.22,
                "standing boxes: largest error {largest} on average"
            );
        }
    }
}

#[test]
fn dense_radiosity_is_e_over_one_minus_rho_among_random_boxes() {
    let mut settings = Settings::default();
    settings.solver.method = Method::GaussSeidel;
    settings.resolution = Resolution::ElementCount(600);
    // Measured means (all, clear): floating 0.10 %, 0.10 %; standing 0.28 %, 0.08 %;
    // crossing 1.77 %, 1.05 %.
    for (layout, all, clear) in [
        (Layout::Floating, 0.002, 0.002),
        (Layout::Standing, 0.005, 0.002),
        (Layout::Crossing, 0.03, 0.02),
    ] {
        let (a, c, _) = mean_errors(layout, &settings);
        assert!(a < all && c < clear, "{layout:?}: {a} (all), {c} (clear)");
    }
}
