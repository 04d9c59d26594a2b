//! Error against unknowns and against time for the three bases (constant, bilinear,
//! quadratic) and for bilinear elements refined adaptively: on the Cornell box (relative
//! RMS over the path-traced reference's 379 probes) and on the ceiling light over a floor (relative RMS of the floor's field against
//! Lambert's exact `B = pi Le F(x -> light)`). Prints a Markdown table and writes an SVG
//! with both plots, log-log.
//!
//! ```text
//! RAYON_NUM_THREADS=1 cargo run --release --example basis_plot -- [--out basis.svg]
//! ```

use glam::DVec3;
use plotters::prelude::*;
use radiosity::evaluate::{self, Matching};
use radiosity::form_factor::kernel::point_to_polygon;
use radiosity::mesh::basis::Basis;
use radiosity::mesh::Resolution;
use radiosity::pipeline::{self, Output, Settings};
use radiosity::progress::Progress;
use radiosity::{io, reconstruct, scene, solve};
use std::path::Path;
use std::time::Instant;

/// A series: its name, then (basis, adaptive passes) with the element count on the
/// Cornell box, and with the element size on the ceiling light.
struct Series {
    name: String,
    cornell: Vec<((Basis, usize), usize)>,
    lambert: Vec<((Basis, usize), f64)>,
}

/// One solved configuration.
struct Point {
    case: &'static str,
    series: String,
    unknowns: usize,
    seconds: f64,
    error: f64,
}

/// Name of the adaptive series.
const ADAPTIVE: &str = "bilinear adaptive";

/// The bases, each a series of uniform meshes.
const BASES: [Basis; 3] = [Basis::Constant, Basis::Bilinear, Basis::Quadratic];

fn solve_timed(scene: &scene::Scene, settings: &Settings) -> anyhow::Result<(Output, f64)> {
    let t = Instant::now();
    let out = pipeline::run(scene, settings, &Progress::none())?;
    Ok((out, t.elapsed().as_secs_f64()))
}

fn unknowns(out: &Output) -> usize {
    out.nodes
        .as_ref()
        .map_or(out.mesh.elements.len(), |n| n.len())
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out_path = args
        .iter()
        .position(|a| a == "--out")
        .and_then(|i| args.get(i + 1))
        .cloned()
        .unwrap_or_else(|| "basis.svg".into());
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let probes = evaluate::load_probes(&data.join("cornell_box/probes.json"))?;
    let lambert = io::obj::load_obj(&data.join("case5a_ceiling_light/scene.obj"))?;
    let floor = lambert
        .materials
        .iter()
        .position(|m| m.name == "floor")
        .expect("the case has a floor") as u32;
    let light = [
        DVec3::new(-0.5, -0.5, 2.0),
        DVec3::new(-0.5, 0.5, 2.0),
        DVec3::new(0.5, 0.5, 2.0),
        DVec3::new(0.5, -0.5, 2.0),
    ];
    let exact = |x: DVec3| std::f64::consts::PI * point_to_polygon(x, DVec3::Z, &light, -DVec3::Z);

    // Uniform meshes of each basis; adaptive bilinear runs from a coarse mesh, one run per
    // number of passes.
    let mut configurations: Vec<Series> = BASES
        .into_iter()
        .map(|basis| Series {
            name: basis.to_string(),
            cornell: [250, 500, 1000, 2000].map(|n| ((basis, 0), n)).to_vec(),
            lambert: [0.5, 0.25, 0.125, 0.0625].map(|h| ((basis, 0), h)).to_vec(),
        })
        .collect();
    configurations.push(Series {
        name: ADAPTIVE.into(),
        cornell: [0, 1, 2].map(|k| ((Basis::Bilinear, k), 1000)).to_vec(),
        lambert: [0, 1, 2, 3].map(|k| ((Basis::Bilinear, k), 0.25)).to_vec(),
    });
    let mut points = Vec::new();
    let cornell = scene::cornell_box();
    for series in configurations {
        // Constant elements are shown as the default preset shows them (final gather).
        for &((basis, passes), elements) in &series.cornell {
            let mut s = Settings {
                resolution: Resolution::ElementCount(elements),
                basis,
                adaptive_passes: passes,
                ..Settings::default()
            };
            s.solver.method = solve::Method::GaussSeidel;
            let (out, seconds) = solve_timed(&cornell, &s)?;
            let score = evaluate::score(&out.lit, &probes, Matching::default());
            points.push(Point {
                case: "cornell",
                series: series.name.clone(),
                unknowns: unknowns(&out),
                seconds,
                error: score.overall.rel_rms,
            });
        }
        for &((basis, passes), size) in &series.lambert {
            let mut s = Settings {
                resolution: Resolution::ElementSize(size),
                basis,
                adaptive_passes: passes,
                ..Settings::default()
            };
            s.solver.method = solve::Method::GaussSeidel;
            s.reconstruct.method = reconstruct::Method::Average;
            let (out, seconds) = solve_timed(&lambert, &s)?;
            points.push(Point {
                case: "ceiling light",
                series: series.name.clone(),
                unknowns: unknowns(&out),
                seconds,
                error: evaluate::field_error(&out, floor, exact),
            });
        }
    }

    println!("| case | elements | unknowns | time | error |\n| --- | --- | --- | --- | --- |");
    for p in &points {
        println!(
            "| {} | {} | {} | {:.3} s | {:.3e} |",
            p.case, p.series, p.unknowns, p.seconds, p.error
        );
    }
    plot(&points, &out_path)?;
    eprintln!("wrote {out_path}");
    Ok(())
}

/// Four panels: (Cornell, ceiling light) x (error against unknowns, against time).
fn plot(points: &[Point], path: &str) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (1200, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((2, 2));
    let colours = [RED, BLUE, GREEN, MAGENTA];
    let mut series: Vec<String> = BASES.iter().map(|b| b.to_string()).collect();
    series.push(ADAPTIVE.into());
    for (k, panel) in panels.iter().enumerate() {
        let case = if k < 2 { "cornell" } else { "ceiling light" };
        let by_time = k % 2 == 1;
        let x_of = |p: &Point| {
            if by_time {
                p.seconds.max(1e-3)
            } else {
                p.unknowns as f64
            }
        };
        let chosen: Vec<&Point> = points.iter().filter(|p| p.case == case).collect();
        let (x0, x1) = chosen
            .iter()
            .map(|p| x_of(p))
            .fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
        let (y0, y1) = chosen
            .iter()
            .map(|p| p.error.max(1e-9))
            .fold((f64::MAX, f64::MIN), |(a, b), y| (a.min(y), b.max(y)));
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!(
                    "{case}: error against {}",
                    if by_time { "time (s)" } else { "unknowns" }
                ),
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(
                (x0 * 0.8..x1 * 1.25).log_scale(),
                (y0 * 0.8..y1 * 1.25).log_scale(),
            )?;
        chart
            .configure_mesh()
            .x_desc(if by_time { "seconds" } else { "unknowns" })
            .y_desc("relative RMS error")
            .draw()?;
        for (name, colour) in series.iter().zip(colours) {
            let line: Vec<(f64, f64)> = chosen
                .iter()
                .filter(|p| p.series == *name)
                .map(|p| (x_of(p), p.error.max(1e-9)))
                .collect();
            chart
                .draw_series(LineSeries::new(line.clone(), colour.stroke_width(2)))?
                .label(name.to_string())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
            chart.draw_series(line.iter().map(|&p| Circle::new(p, 4, colour.filled())))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
    }
    root.present()?;
    Ok(())
}
