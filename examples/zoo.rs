//! The geometry zoo (`scene::zoo`): every shape, solved by every method at its default
//! settings, scored against the exact radiosity at every vertex that sees into the scene.
//!
//! ```text
//! RAYON_NUM_THREADS=1 cargo run --release --example zoo -- [--seeds 3] [--first-seed 0]
//!     [--methods hierarchical,gauss-seidel,jacobi,progressive,direct,bilinear,quadratic]
//!     [--rho 0.5,0.9,mixed] [--shapes sphere-inside,ball,...] [--quality default]
//!     [--elements N] [--link-tolerance T] [--min-edge E] [--reconstruct average|gather]
//!     [--per-case]
//! ```
//!
//! Prints one row per shape, method and reflectance: the mean over the seeds of the RMS
//! relative error, the largest error of any vertex of any seed (signed), and the mean time
//! per scene. `mixed` draws each surface's reflectance from [0.1, 0.95], every surface
//! emitting `pi (1 - rho)` so that `B = pi` exactly.

mod common;

use radiosity::mesh::basis::Basis;
use radiosity::pipeline::{self, Overrides};
use radiosity::progress::Progress;
use radiosity::scene::zoo::{case, Reflectance, Shape};
use radiosity::solve::Method;
use std::time::Instant;

/// A method of the zoo's table: a solver and a basis.
fn method(name: &str) -> anyhow::Result<(Method, Basis)> {
    Ok(match name {
        "bilinear" => (Method::Auto, Basis::Bilinear),
        "quadratic" => (Method::Auto, Basis::Quadratic),
        solver => (solver.parse().map_err(anyhow::Error::msg)?, Basis::Constant),
    })
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |flag: &str| common::value(&args, flag);
    let seeds: u64 = value("--seeds").map_or(Ok(3), |s| s.parse())?;
    let first: u64 = value("--first-seed").map_or(Ok(0), |s| s.parse())?;
    let methods = value("--methods").unwrap_or_else(|| {
        "hierarchical,gauss-seidel,jacobi,progressive,direct,bilinear,quadratic".into()
    });
    let rhos = value("--rho").unwrap_or_else(|| "0.5,0.9".into());
    let shapes: Vec<Shape> = match value("--shapes") {
        Some(list) => list
            .split(',')
            .map(|n| Shape::from_name(n).ok_or_else(|| anyhow::anyhow!("unknown shape {n}")))
            .collect::<anyhow::Result<_>>()?,
        None => Shape::ALL.to_vec(),
    };
    let per_case = args.iter().any(|a| a == "--per-case");
    println!("| shape | method | rho | RMS | worst vertex | time per scene |");
    println!("| --- | --- | --- | --- | --- | --- |");
    for &shape in &shapes {
        for name in methods.split(',') {
            let (solver, basis) = method(name)?;
            for rho in rhos.split(',') {
                let reflectance = match rho {
                    "mixed" => Reflectance::Mixed(0.1, 0.95),
                    r => Reflectance::Uniform(r.parse()?),
                };
                let overrides = Overrides {
                    quality: value("--quality")
                        .map(|q| q.parse())
                        .transpose()
                        .map_err(anyhow::Error::msg)?,
                    solver: Some(solver),
                    basis: Some(basis),
                    elements: value("--elements").map(|n| n.parse()).transpose()?,
                    link_tolerance: value("--link-tolerance").map(|t| t.parse()).transpose()?,
                    min_edge: value("--min-edge").map(|t| t.parse()).transpose()?,
                    reconstruct: value("--reconstruct")
                        .map(|m| m.parse())
                        .transpose()
                        .map_err(anyhow::Error::msg)?,
                    ..Default::default()
                };
                let settings = overrides.settings();
                let (mut rms, mut worst, mut seconds, mut done) = (0.0, 0.0f64, 0.0, 0);
                for seed in first..first + seeds {
                    let c = case(shape, seed, reflectance);
                    let t = Instant::now();
                    let out = match pipeline::run(&c.scene, &settings, &Progress::none()) {
                        Ok(out) => out,
                        Err(e) => {
                            eprintln!("{} {name} {rho} seed {seed}: {e}", shape.name());
                            continue;
                        }
                    };
                    seconds += t.elapsed().as_secs_f64();
                    let e = c.errors(&out.lit);
                    if per_case {
                        eprintln!(
                            "{} {name} {rho} seed {seed}: {} polygons, {} vertices, RMS {:.3} %, mean {:+.3} %, worst {:+.2} % at {}, light lost {:+.2} %{}",
                            shape.name(),
                            c.scene.polygons.len(),
                            e.vertices,
                            100.0 * e.rms,
                            100.0 * e.mean,
                            100.0 * e.max,
                            e.worst,
                            100.0 * out.report.escape.lost,
                            if out.report.escape.warning.is_some() { " (warned)" } else { "" }
                        );
                    }
                    rms += e.rms;
                    if e.max.abs() > worst.abs() {
                        worst = e.max;
                    }
                    done += 1;
                }
                let n = done.max(1) as f64;
                println!(
                    "| {} | {name} | {rho} | {:.2} % | {:+.1} % | {:.2} s |{}",
                    shape.name(),
                    100.0 * rms / n,
                    100.0 * worst,
                    seconds / n,
                    if done < seeds {
                        format!(" {} failed", seeds - done)
                    } else {
                        String::new()
                    }
                );
            }
        }
    }
    Ok(())
}
