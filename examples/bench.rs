//! Benchmark on the Cornell box: per-stage times, rays/s, peak memory and probe error
//! against the path-traced reference, for a sweep of element counts or presets.
//!
//! ```text
//! RAYON_NUM_THREADS=1 cargo run --release --example bench -- [--elements 1000,4000,16000]
//!     [--rays 16] [--subdivision 2] [--reconstruct gather|average] [--backend auto|embree|bvh]
//!     [--preset default|high|...] [--basis constant|bilinear|quadratic] [--json]
//!     [--solver auto|hierarchical|gauss-seidel|...] [--link-tolerance T] [--min-edge E]
//! ```
//!
//! The solver is the presets' `auto` unless `--solver` names one: hierarchical for constant
//! elements, Gauss-Seidel for the higher-order bases.
//!
//! Each configuration also renders a 512x512 PNG so the end-to-end time includes the image.

mod common;

use radiosity::evaluate::{self, Matching};
use radiosity::pipeline::{self, Quality, Settings};
use radiosity::progress::Progress;
use radiosity::render::{self, Camera, RenderSettings};
use radiosity::{io, mesh::Resolution, scene};
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |flag: &str| common::value(&args, flag);
    let probes_path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/cornell_box/probes.json"
    );
    let probes = evaluate::load_probes(std::path::Path::new(probes_path))?;
    let json = args.iter().any(|a| a == "--json");

    let mut configs: Vec<(String, Settings)> = Vec::new();
    if let Some(presets) = value("--preset") {
        for p in presets.split(',') {
            configs.push((
                p.to_string(),
                Settings::preset(p.parse().map_err(anyhow::Error::msg)?),
            ));
        }
    } else {
        let counts = value("--elements").unwrap_or_else(|| "1000,4000,16000".into());
        for n in counts.split(',') {
            let mut s = Settings::preset(Quality::Default);
            s.resolution = Resolution::ElementCount(n.trim().parse()?);
            configs.push((format!("{n} elements"), s));
        }
    }
    for (_, s) in configs.iter_mut() {
        if let Some(r) = value("--rays") {
            s.form_factors.shadow_rays = r.parse()?;
            s.reconstruct.shadow_rays = r.parse()?;
        }
        if let Some(k) = value("--subdivision") {
            s.reconstruct.display_subdivision = k.parse()?;
        }
        if let Some(m) = value("--reconstruct") {
            s.reconstruct.method = m.parse().map_err(anyhow::Error::msg)?;
        }
        if let Some(q) = value("--receiver-points") {
            s.form_factors.receiver_points = q.parse()?;
        }
        if let Some(b) = value("--basis") {
            s.basis = b.parse().map_err(anyhow::Error::msg)?;
        }
        if let Some(b) = value("--backend") {
            s.visibility = b.parse()?;
        }
        if let Some(m) = value("--solver") {
            s.solver.method = m.parse().map_err(anyhow::Error::msg)?;
        }
        if let Some(t) = value("--link-tolerance") {
            s.hierarchy.link_tolerance = t.parse()?;
        }
        if let Some(e) = value("--min-edge") {
            s.hierarchy.min_edge = e.parse()?;
        }
        if let Some(r) = value("--link-rays") {
            s.hierarchy.shadow_rays = r.parse()?;
        }
    }

    println!(
        "threads {}; columns: elements, unknowns (elements or nodes), pairs, rays (M), form factors s, Mrays/s, solve s (iterations), gather s, render s, total s, peak MiB, probe rel RMS",
        rayon::current_num_threads()
    );
    let out_dir = std::env::temp_dir();
    for (name, settings) in &configs {
        let start = Instant::now();
        let scene = scene::cornell_box();
        let output = pipeline::run(&scene, settings, &Progress::none())?;
        let t_render = Instant::now();
        let camera = Camera::cornell_box().with_size(512, 512);
        let image = render::render(&output.lit, &camera, &RenderSettings::default())?;
        io::image::write_image(out_dir.join("radiosity-bench.png"), &image, None)?;
        let render_s = t_render.elapsed().as_secs_f64();
        let total = start.elapsed().as_secs_f64();
        let r = &output.report;
        let score = evaluate::score(&output.lit, &probes, Matching::default());
        let rays = (r.form_factors.rays + r.reconstruct.rays) as f64;
        let ray_time = r.seconds.form_factors + r.seconds.reconstruct;
        if json {
            println!(
                "{}",
                serde_json::to_string(&serde_json::json!({
                    "config": name, "report": r, "render_s": render_s, "total_s": total,
                    "probe_rel_rms": score.overall.rel_rms, "unmatched": score.unmatched,
                }))?
            );
        }
        println!(
            "{name:>16}: {:>6} el, {:>6} unknowns, {:>9} pairs, {:>7.2} Mrays, ff {:>6.2} s, {:>5.2} Mrays/s, solve {:>5.2} s ({} it), gather {:>5.2} s, render {:>4.2} s, total {:>6.2} s, peak {:>6.0} MiB, probes {:.4} (max {:.3}, bias {:+.4}, unmatched {})",
            r.mesh.elements,
            output.solution.radiosity.len(),
            r.form_factors.pairs,
            rays / 1e6,
            r.seconds.form_factors,
            rays / 1e6 / ray_time.max(1e-9),
            r.seconds.solve,
            r.solve.iterations,
            r.seconds.reconstruct,
            render_s,
            total,
            r.peak_memory_bytes as f64 / (1 << 20) as f64,
            score.overall.rel_rms,
            score.overall.max_rel,
            score.overall.bias,
            score.unmatched,
        );
        if let Some(h) = &r.hierarchy {
            println!(
                "{:>16}  hierarchy: {} nodes, {} leaves, {} links ({} with clusters), {} rays, {} passes, {:.1} MiB",
                "", h.nodes, h.leaves, h.links, h.cluster_links, h.rays, h.passes,
                h.bytes as f64 / (1 << 20) as f64
            );
        }
        if args.iter().any(|a| a == "--surfaces") {
            for (s, st) in &score.per_surface {
                println!(
                    "    {s:>20}: n {:>3} rel_rms {:.4} max {:.4} bias {:+.4}",
                    st.n, st.rel_rms, st.max_rel, st.bias
                );
            }
        }
    }
    Ok(())
}
