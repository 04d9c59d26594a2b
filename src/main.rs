//! The `radiosity` command line: parses flags into the library's settings, runs the
//! pipeline, writes the output and reports. Everything else lives in the library.

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use radiosity::mesh::basis::Basis;
use radiosity::pipeline::{self, Overrides, Quality, Settings};
use radiosity::progress::{Event, Progress, Stage};
use radiosity::render::RenderSettings;
use radiosity::{evaluate, io, reconstruct, solve, visibility::Backend};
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
        /// Image size WIDTHxHEIGHT [default: 512x512, or the size of the scene's camera]
        #[arg(long, value_parser = parse_size)]
        size: Option<(u32, u32)>,
        /// Camera by name, from a scene file's [cameras] [default: the scene's camera]
        #[arg(long)]
        camera: Option<String>,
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
    /// Solve a scene and export the lit mesh (PLY: per-vertex radiosity_r/g/b in W/m^2;
    /// binary glTF: per-vertex _RADIOSITY in W/m^2 and COLOR_0, unlit material).
    Solve {
        #[command(flatten)]
        common: Common,
        /// Output mesh (.ply or .glb) [default: a scene file's output mesh]
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Describe a scene without solving it: polygons, surfaces, materials, emitters, area,
    /// bounding box and the memory each quality preset would need.
    Info {
        /// Scene: a built-in name or a file (.obj, .gltf, .glb, .toml)
        #[arg(default_value = "cornell-box")]
        scene: String,
        /// Print the description as JSON on stdout
        #[arg(long)]
        json: bool,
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
    /// Scene: a built-in name (cornell-box, room-N) or a file (.obj, .ply, .gltf, .glb, .toml)
    #[arg(default_value = "cornell-box")]
    scene: String,
    /// Quality preset. preview: link tolerance 1e-2, 400 display elements, averaged
    /// vertices; default: 3e-3, 2000 elements, gathered (dense solvers: on a 2x finer
    /// display mesh); high: 1.5e-3, 4000 elements; reference: 7e-4, 16000 elements, 16
    /// display rays. 4 shadow rays per link or element pair
    /// [default: default, or a scene file's]
    #[arg(long)]
    quality: Option<Quality>,
    /// Target number of elements, counted on the polygons larger than an element (each
    /// smaller one is one element more) [default: from the preset]
    #[arg(long, conflicts_with = "element_size")]
    elements: Option<usize>,
    /// Target element edge length in metres [default: from the preset]
    #[arg(long)]
    element_size: Option<f64>,
    /// Solver: auto (hierarchical for constant elements, and Gauss-Seidel again on a small
    /// scene where that loses light; Gauss-Seidel for higher-order ones), hierarchical,
    /// jacobi, gauss-seidel, progressive, direct [default: auto]
    #[arg(long)]
    solver: Option<solve::Method>,
    /// Relative residual at which the solver stops [default: 1e-6, hierarchical 1e-4]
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
    /// How radiosity varies inside an element: constant, bilinear (values at the corners)
    /// or quadratic (plus edge midpoints and quad centres); dense solvers only [default: constant]
    #[arg(long)]
    basis: Option<Basis>,
    /// Adaptive refinement passes (bilinear basis): after each solve, split the elements
    /// that hold 80 % of the estimated error and solve again; at most 8 [default: 0]
    #[arg(long)]
    adapt: Option<usize>,
    /// Ray-casting backend: auto (Embree where its library loads, else bvh), embree, bvh;
    /// RADIOSITY_EMBREE=PATH loads that Embree library, =off none [default: auto]
    #[arg(long)]
    backend: Option<Backend>,
    /// Memory limit, e.g. 2GiB or 500MiB [default: 80% of available memory]
    #[arg(long, value_parser = radiosity::memory::parse_bytes)]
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
    /// What the flags change.
    fn overrides(&self) -> Overrides {
        Overrides {
            quality: self.quality,
            elements: self.elements,
            element_size: self.element_size,
            solver: self.solver,
            tolerance: self.tolerance,
            max_iterations: self.max_iterations,
            link_tolerance: self.link_tolerance,
            min_edge: self.min_edge,
            shadow_rays: self.shadow_rays,
            receiver_points: self.receiver_points,
            reconstruct: self.reconstruct,
            display_subdivision: self.display_subdivision,
            basis: self.basis,
            adapt: self.adapt,
            backend: self.backend,
            memory_limit: self.memory_limit,
            seed: self.seed,
        }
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
    // Ctrl-C: a write under way leaves its temporary file, which goes first.
    if let Err(e) = ctrlc::set_handler(|| {
        io::remove_unfinished();
        eprintln!("\ninterrupted");
        std::process::exit(130);
    }) {
        eprintln!(
            "warning: no Ctrl-C handler ({e}): an interrupted write may leave a temporary file"
        );
    }
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line. A cause whose text the message already holds is
/// left out: the library's errors print their sources themselves.
fn message(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Render {
            common,
            output,
            size,
            camera,
            eye,
            target,
            up,
            vfov,
            exposure,
            supersample,
        } => {
            let job = prepare(&common)?;
            let exposure = exposure.or(job.loaded.output.exposure);
            let render_settings = RenderSettings {
                samples_per_pixel_side: supersample,
                exposure,
            };
            render_settings.validate()?;
            let scene = &job.loaded.scene;
            let output = output
                .or_else(|| job.loaded.output.image.clone())
                .unwrap_or_else(|| PathBuf::from(format!("{}.png", scene.name)));
            io::check_output(&output, &job.loaded.inputs, &io::image::EXTENSIONS)?;
            let mut camera = match &camera {
                Some(name) => job.loaded.camera(name).map_err(anyhow::Error::msg)?,
                None => scene
                    .camera
                    .clone()
                    .unwrap_or_else(|| pipeline::default_camera(scene)),
            };
            if let Some((width, height)) = size.or(job.loaded.output.size) {
                camera.width = width;
                camera.height = height;
            }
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
            let out = solve_scene(scene, &job.settings, &common)?;
            let t = std::time::Instant::now();
            let image = radiosity::render::render(&out.lit, &camera, &render_settings)?;
            io::image::write_image(&output, &image, exposure)
                .with_context(|| format!("writing {}", output.display()))?;
            let render_s = t.elapsed().as_secs_f64();
            finish(&common, &job.settings, &out.report, &output, Some(render_s))
        }
        Command::Solve { common, output } => {
            let job = prepare(&common)?;
            let output = output.or_else(|| job.loaded.output.mesh.clone()).context(
                "no output mesh: give -o OUT.ply or OUT.glb (or [output] mesh in a scene file)",
            )?;
            io::check_output(&output, &job.loaded.inputs, &io::LIT_MESH_EXTENSIONS)?;
            let out = solve_scene(&job.loaded.scene, &job.settings, &common)?;
            io::write_lit_mesh(&output, &out.lit, job.loaded.output.exposure)
                .with_context(|| format!("writing {}", output.display()))?;
            finish(&common, &job.settings, &out.report, &output, None)
        }
        Command::Info { scene, json } => {
            let loaded = io::load(&scene)?;
            let info = radiosity::info::describe(&loaded.scene, &loaded.settings);
            if json {
                println!("{}", serde_json::to_string_pretty(&info)?);
            } else {
                print!("{info}");
            }
            Ok(())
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

/// A scene ready to solve and the settings it runs with.
struct Job {
    loaded: io::Loaded,
    settings: Settings,
}

fn prepare(common: &Common) -> anyhow::Result<Job> {
    if let Some(n) = common.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("setting the thread count")?;
    }
    let loaded = io::load(&common.scene)?;
    // The preset, the scene file's changes, then the flags'.
    let settings = loaded.settings.then(&common.overrides()).settings();
    Ok(Job { loaded, settings })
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
    // The pipeline's errors (memory, convergence) are about the scene: say which.
    pipeline::run(scene, settings, &progress).with_context(|| common.scene.clone())
}

fn finish(
    common: &Common,
    settings: &Settings,
    report: &pipeline::Report,
    output: &Path,
    render_s: Option<f64>,
) -> anyhow::Result<()> {
    if common.json {
        let value = serde_json::json!({
            "output": output,
            "settings": settings,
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
