//! Random furnaces (`scene::furnace`): the relative error of every visible vertex against
//! the exact `E / (1 - rho)`, for each layout of boxes over a run of seeds.
//!
//! ```text
//! RAYON_NUM_THREADS=1 cargo run --release --example furnace -- [--seeds 12]
//!     [--quality default] [--solver hierarchical|gauss-seidel|...] [--elements N]
//!     [--shadow-rays N] [--link-rays N] [--display-rays N] [--link-tolerance T]
//!     [--per-seed] [--obj DIR]
//! ```
//!
//! Prints, per layout, the mean over the seeds of the RMS error of all visible vertices and
//! of those clear of contacts, the median and worst of the largest error, and the time.
//! `--obj DIR` also writes each scene as `DIR/LAYOUT-SEED.obj` (and `.mtl`).

mod common;

use radiosity::pipeline::{self, Overrides};
use radiosity::progress::Progress;
use radiosity::scene::furnace::{furnace, Layout};
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |flag: &str| common::value(&args, flag);
    let seeds: u64 = value("--seeds").map_or(Ok(12), |s| s.parse())?;
    let overrides = Overrides {
        quality: value("--quality")
            .map(|q| q.parse())
            .transpose()
            .map_err(anyhow::Error::msg)?,
        solver: value("--solver")
            .map(|s| s.parse())
            .transpose()
            .map_err(anyhow::Error::msg)?,
        elements: value("--elements").map(|n| n.parse()).transpose()?,
        shadow_rays: value("--shadow-rays").map(|n| n.parse()).transpose()?,
        link_tolerance: value("--link-tolerance").map(|t| t.parse()).transpose()?,
        ..Default::default()
    };
    let mut settings = overrides.settings();
    // The hierarchy's links and the display's gather apart, to tell their errors apart.
    if let Some(n) = value("--link-rays") {
        settings.hierarchy.shadow_rays = n.parse()?;
    }
    if let Some(n) = value("--display-rays") {
        settings.reconstruct.shadow_rays = n.parse()?;
    }
    let per_seed = args.iter().any(|a| a == "--per-seed");
    println!("| layout | seeds | RMS, all | RMS, clear | largest, median | largest, worst | time per scene |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for layout in [Layout::Floating, Layout::Standing, Layout::Crossing] {
        let (mut rms_all, mut rms_clear, mut largest, mut seconds) = (0.0, 0.0, vec![], 0.0);
        let mut failed = 0;
        for seed in 0..seeds {
            let f = furnace(seed, layout);
            if let Some(dir) = value("--obj") {
                write_obj(
                    &f,
                    &std::path::Path::new(&dir).join(format!("{layout:?}-{seed}")),
                )?;
            }
            let t = Instant::now();
            let out = match pipeline::run(&f.scene, &settings, &Progress::none()) {
                Ok(out) => out,
                Err(e) => {
                    eprintln!("{layout:?} {seed}: {e}");
                    failed += 1;
                    continue;
                }
            };
            seconds += t.elapsed().as_secs_f64();
            let e = f.errors(&out.lit);
            if per_seed {
                eprintln!(
                    "{layout:?} {seed}: {} boxes, rho {:.3}: all {:.4} ({:+.4} at {}), clear {:.4} ({:+.4})",
                    f.boxes(),
                    f.rho,
                    e.all.rms,
                    e.all.max,
                    e.all.worst,
                    e.clear.rms,
                    e.clear.max
                );
            }
            rms_all += e.all.rms;
            rms_clear += e.clear.rms;
            largest.push(e.all.max.abs());
        }
        largest.sort_by(f64::total_cmp);
        let n = (seeds - failed) as f64;
        println!(
            "| {layout:?} | {}{} | {:.2} % | {:.2} % | {:.1} % | {:.1} % | {:.2} s |",
            seeds - failed,
            if failed > 0 {
                format!(" ({failed} failed)")
            } else {
                String::new()
            },
            100.0 * rms_all / n,
            100.0 * rms_clear / n,
            100.0 * largest.get(largest.len() / 2).copied().unwrap_or(f64::NAN),
            100.0 * largest.last().copied().unwrap_or(0.0),
            seconds / n
        );
    }
    Ok(())
}

/// Writes a furnace's polygons as OBJ with its one material, for the command line.
fn write_obj(
    f: &radiosity::scene::furnace::Furnace,
    path: &std::path::Path,
) -> std::io::Result<()> {
    use std::fmt::Write;
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let (mut obj, mut index) = (format!("mtllib {name}.mtl\nusemtl furnace\n"), 1);
    for p in &f.scene.polygons {
        for v in &p.vertices {
            let _ = writeln!(obj, "v {} {} {}", v.x, v.y, v.z);
        }
        let face: Vec<String> = (index..index + p.vertices.len())
            .map(|i| i.to_string())
            .collect();
        let _ = writeln!(obj, "f {}", face.join(" "));
        index += p.vertices.len();
    }
    std::fs::write(path.with_extension("obj"), obj)?;
    let mtl = format!("newmtl furnace\nKd {0} {0} {0}\nKe 1 1 1\n", f.rho);
    std::fs::write(path.with_extension("mtl"), mtl)
}
