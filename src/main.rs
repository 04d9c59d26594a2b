//! The `radiosity` command line: parses flags into the library's settings, runs the
//! pipeline, writes the output and reports. Everything else lives in the library.

use anyhow::{bail, Context};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use radiosity::pipeline::{self, Quality, Settings};
use radiosity::progress::{Event, Progress, Stage};
use radiosity::render::RenderSettings;
use radiosity::{evaluate, io, mesh::Resolution, reconstruct, solve, visibility::Backend};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;

#[derive(Parser)]
#[command(
    name = "radiosity",
    version,
    about = "Diffuse global illumination by the radiosity method"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve a scene and render an image (PNG tone-mapped; EXR or PFM linear radiance W/(m^2 sr)).
    Render {
        #[command(flatten)]
        common: Common,
        /// Output image: .png, .exr or .pfm [default: SCENE-NAME.png]
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Image size WIDTHxHEIGHT
        #[arg(long, default_value = "512x512", value_parser = parse_size)]
        size: (u32, u32),
        /// Camera eye position x,y,z in metres [default: the scene's camera]
        #[arg(long, value_parser = parse_vec3)]
        eye: Option<[f32; 3]>,
        /// Camera target point x,y,z in metres [default: the scene's camera]
        #[arg(long, value_parser = parse_vec3)]
        target: Option<[f32; 3]>,
        /// Camera up direction x,y,z [default: the scene's camera, else 0,1,0]
        #[arg(long, value_parser = parse_vec3)]
        up: Option<[f32; 3]>,
        /// Vertical field of view in degrees [default: the scene's camera, else 40]
        #[arg(long)]
        vfov: Option<f32>,
        /// Exposure: linear factor on radiance before the sRGB transfer [default: automatic]
        #[arg(long)]
        exposure: Option<f32>,
        /// Anti-aliasing: N x N samples per pixel
        #[arg(long, default_value_t = 3)]
        supersample: u32,
    },
    /// Solve a scene and export the lit mesh (PLY: per-vertex radiosity_r/g/b in W/m^2).
    Solve {
        #[command(flatten)]
        common: Common,
        /// Output mesh (.ply)
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Score a PLY solution against reference probes (probes.json): relative RMS error.
    Evaluate {
        /// Reference probes (JSON with a "probes" list)
        probes: PathBuf,
        /// Candidate solution (.ply with per-vertex radiosity)
        solution: PathBuf,
    },
}

#[derive(Args)]
struct Common {
    /// Scene: a built-in name (cornell-box, room-N) or a file (.obj with its .mtl, or .ply)
    #[arg(default_value = "cornell-box")]
    scene: String,
    /// Quality preset. preview: 400 elements, 4 shadow rays, averaged vertices;
    /// default: 2000 elements, 4 rays, gather on a 2x finer display mesh;
    /// high: 4000 elements, 4 rays, gather 2x; reference: 16000 elements, 4 rays, gather 2x
    #[arg(long, default_value = "default")]
    quality: Quality,
    /// Target number of elements [default: from the preset]
    #[arg(long, conflicts_with = "element_size")]
    elements: Option<usize>,
    /// Target element edge length in metres [default: from the preset]
    #[arg(long)]
    element_size: Option<f64>,
    /// Solver: jacobi, gauss-seidel, progressive, direct [default: gauss-seidel]
    #[arg(long)]
    solver: Option<solve::Method>,
    /// Relative residual at which the solver stops [default: 1e-6]
    #[arg(long)]
    tolerance: Option<f64>,
    /// Most solver sweeps [default: 1000]
    #[arg(long)]
    max_iterations: Option<usize>,
    /// Hierarchical solver: tolerance of a link's error (relative radiosity error weighted
    /// by the square root of the receiver's share of the area) [default: from the preset]
    #[arg(long)]
    link_tolerance: Option<f64>,
    /// Hierarchical solver: smallest patch edge as a fraction of the scene's diagonal
    /// [default: from the preset]
    #[arg(long)]
    min_edge: Option<f64>,
    /// Shadow rays per element pair that could be blocked [default: from the preset]
    #[arg(long)]
    shadow_rays: Option<usize>,
    /// Receiver quadrature: N x N points per element [default: 1, the centroid]
    #[arg(long)]
    receiver_points: Option<usize>,
    /// Vertex reconstruction: average or gather [default: from the preset]
    #[arg(long)]
    reconstruct: Option<reconstruct::Method>,
    /// Display mesh refinement for gather: display edges N times shorter [default: from the preset]
    #[arg(long)]
    display_subdivision: Option<usize>,
    /// Ray-casting backend: auto, embree, bvh
    #[arg(long, default_value = "auto")]
    backend: Backend,
    /// Memory limit, e.g. 2GiB or 500MiB [default: 80% of available memory]
    #[arg(long, value_parser = parse_bytes)]
    memory_limit: Option<u64>,
    /// Seed of the shadow-ray sampling [default: 1]
    #[arg(long)]
    seed: Option<u64>,
    /// Worker threads [default: all cores]
    #[arg(long)]
    threads: Option<usize>,
    /// No progress bars and no summary
    #[arg(long, short)]
    quiet: bool,
    /// Print the report as JSON on stdout
    #[arg(long)]
    json: bool,
}

impl Common {
    fn settings(&self) -> Settings {
        let mut s = Settings::preset(self.quality);
        if let Some(n) = self.elements {
            s.resolution = Resolution::ElementCount(n);
        }
        if let Some(h) = self.element_size {
            s.resolution = Resolution::ElementSize(h);
        }
        if let Some(m) = self.solver {
            s.solver.method = m;
        }
        if let Some(t) = self.tolerance {
            s.solver.tolerance = t;
        }
        if let Some(m) = self.max_iterations {
            s.solver.max_iterations = m;
        }
        if let Some(r) = self.shadow_rays {
            s.form_factors.shadow_rays = r;
            s.reconstruct.shadow_rays = r;
            s.hierarchy.shadow_rays = r;
        }
        if let Some(t) = self.link_tolerance {
            s.hierarchy.link_tolerance = t;
        }
        if let Some(e) = self.min_edge {
            s.hierarchy.min_edge = e;
        }
        if let Some(q) = self.receiver_points {
            s.form_factors.receiver_points = q;
        }
        if let Some(m) = self.reconstruct {
            s.reconstruct.method = m;
        }
        if let Some(k) = self.display_subdivision {
            s.reconstruct.display_subdivision = k;
        }
        if let Some(seed) = self.seed {
            s.form_factors.seed = seed;
            s.hierarchy.seed = seed;
        }
        s.visibility = self.backend;
        s.memory_limit = self.memory_limit;
        s
    }
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once('x')
        .ok_or("expected WIDTHxHEIGHT, e.g. 512x512")?;
    let parse = |v: &str| {
        v.trim()
            .parse::<u32>()
            .ok()
            .filter(|&v| (1..=16384).contains(&v))
    };
    match (parse(w), parse(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err("width and height must be integers in 1..=16384".into()),
    }
}

fn parse_vec3(s: &str) -> Result<[f32; 3], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f32>()
                .map_err(|_| format!("'{x}' is not a number"))
        })
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([*x, *y, *z]),
        _ => Err("expected three finite numbers x,y,z".into()),
    }
}

fn parse_bytes(s: &str) -> Result<u64, String> {
    let lower = s.trim().to_ascii_lowercase();
    let (number, unit) = lower.split_at(
        lower
            .find(|c: char| c.is_ascii_alphabetic())
            .unwrap_or(lower.len()),
    );
    let scale: u64 = match unit.trim() {
        "" | "b" => 1,
        "k" | "kb" | "kib" => 1 << 10,
        "m" | "mb" | "mib" => 1 << 20,
        "g" | "gb" | "gib" => 1 << 30,
        "t" | "tb" | "tib" => 1 << 40,
        u => return Err(format!("unknown unit '{u}' (use B, KiB, MiB, GiB)")),
    };
    let n: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a size"))?;
    if !(n.is_finite() && n > 0.0) {
        return Err("memory limit must be positive".into());
    }
    Ok((n * scale as f64) as u64)
}

/// Progress bars on stderr, one per stage.
struct Bars {
    bars: Mutex<HashMap<Stage, ProgressBar>>,
}

impl Bars {
    fn event(&self, e: Event) {
        let Ok(mut bars) = self.bars.lock() else {
            return;
        };
        match e {
            Event::Start(stage, total) => {
                // A total of 0: not known in advance (solver sweeps), so a spinner.
                let (bar, template) = if total == 0 {
                    (
                        ProgressBar::new_spinner(),
                        "{prefix:>13} {spinner} {pos} {elapsed_precise}",
                    )
                } else {
                    (
                        ProgressBar::new(total),
                        "{prefix:>13} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta}",
                    )
                };
                bar.set_style(
                    ProgressStyle::with_template(template)
                        .unwrap_or_else(|_| ProgressStyle::default_bar())
                        .progress_chars("=> "),
                );
                bar.set_prefix(stage.name());
                bars.insert(stage, bar);
            }
            Event::Advance(stage, done) => {
                if let Some(b) = bars.get(&stage) {
                    b.set_position(done);
                }
            }
            Event::Finish(stage) => {
                if let Some(b) = bars.remove(&stage) {
                    b.finish_and_clear();
                }
            }
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .init();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Render {
            common,
            output,
            size,
            eye,
            target,
            up,
            vfov,
            exposure,
            supersample,
        } => {
            let render_settings = RenderSettings {
                samples_per_pixel_side: supersample,
                exposure,
            };
            render_settings.validate()?;
            let (scene, settings) = prepare(&common)?;
            let output = output.unwrap_or_else(|| PathBuf::from(format!("{}.png", scene.name)));
            check_output(&output, &common.scene, &["png", "exr", "pfm"])?;
            let mut camera = scene
                .camera
                .clone()
                .unwrap_or_else(|| pipeline::default_camera(&scene));
            camera.width = size.0;
            camera.height = size.1;
            if let Some(e) = eye {
                camera.eye = e.into();
            }
            if let Some(t) = target {
                camera.target = t.into();
            }
            if let Some(u) = up {
                camera.up = u.into();
            }
            if let Some(v) = vfov {
                camera.vfov_deg = v;
            }
            camera.validate()?;
            let out = solve_scene(&scene, &settings, &common)?;
            let t = std::time::Instant::now();
            let image = radiosity::render::render(&out.lit, &camera, &render_settings)?;
            io::image::write_image(&output, &image, exposure)
                .with_context(|| format!("writing {}", output.display()))?;
            let render_s = t.elapsed().as_secs_f64();
            finish(&common, &out.report, &output, Some(render_s))
        }
        Command::Solve { common, output } => {
            let (scene, settings) = prepare(&common)?;
            check_output(&output, &common.scene, &["ply"])?;
            let out = solve_scene(&scene, &settings, &common)?;
            io::ply::write_lit_ply(&output, &out.lit, None)
                .with_context(|| format!("writing {}", output.display()))?;
            finish(&common, &out.report, &output, None)
        }
        Command::Evaluate { probes, solution } => {
            let probes = evaluate::load_probes(&probes)?;
            let lit = io::ply::read_ply(&solution)?;
            let score = evaluate::score(&lit, &probes, evaluate::Matching::default());
            println!("{}", evaluate::format_score(&score));
            Ok(())
        }
    }
}

fn prepare(common: &Common) -> anyhow::Result<(radiosity::scene::Scene, Settings)> {
    if let Some(n) = common.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("setting the thread count")?;
    }
    let scene = io::load_scene(&common.scene)?;
    Ok((scene, common.settings()))
}

fn solve_scene(
    scene: &radiosity::scene::Scene,
    settings: &Settings,
    common: &Common,
) -> anyhow::Result<pipeline::Output> {
    let bars = Bars {
        bars: Mutex::new(HashMap::new()),
    };
    let sink = |e: Event| bars.event(e);
    let progress = if common.quiet || common.json {
        Progress::none()
    } else {
        Progress::to(&sink)
    };
    Ok(pipeline::run(scene, settings, &progress)?)
}

/// Refuses outputs that cannot be written, would overwrite the input, or have the wrong type.
fn check_output(output: &Path, input: &str, extensions: &[&str]) -> anyhow::Result<()> {
    let ext = output
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    if !extensions.contains(&ext.as_str()) {
        bail!(
            "{}: unsupported output type (use {})",
            output.display(),
            extensions
                .iter()
                .map(|e| format!(".{e}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let input = Path::new(input);
    if input.exists()
        && output.exists()
        && std::fs::canonicalize(input).ok() == std::fs::canonicalize(output).ok()
    {
        bail!(
            "{}: refusing to overwrite the input scene",
            output.display()
        );
    }
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            bail!(
                "{}: directory {} does not exist",
                output.display(),
                dir.display()
            );
        }
    }
    Ok(())
}

fn finish(
    common: &Common,
    report: &pipeline::Report,
    output: &Path,
    render_s: Option<f64>,
) -> anyhow::Result<()> {
    if common.json {
        let value = serde_json::json!({
            "output": output,
            "settings": common.settings(),
            "report": report,
            "render_seconds": render_s,
        });
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else if !common.quiet {
        eprint!("{}", report.summary());
        if let Some(s) = render_s {
            eprintln!("  render        {s:.2} s");
        }
        eprintln!("wrote {}", output.display());
    }
    Ok(())
}
