//! Input and output at the edges of the pipeline: OBJ+MTL, PLY and glTF 2.0 scenes and
//! TOML scene files in; lit meshes (PLY, binary glTF) and PNG/EXR/PFM images out. Every
//! output is written to a temporary file next to the target and renamed on success, so a
//! failed run never leaves a partial file.

pub mod gltf;
pub mod image;
pub mod obj;
pub mod ply;
pub mod scene_file;

use crate::reconstruct::LitMesh;
use crate::scene::{Scene, SceneBuilder, SceneError};
use std::path::{Path, PathBuf};

/// Errors reading input files, with the file and (where known) the line.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The file is malformed.
    #[error(
        "{}{}{}: {message}",
        path.display(),
        line.map(|l| format!(":{l}")).unwrap_or_default(),
        column.map(|c| format!(":{c}")).unwrap_or_default()
    )]
    Parse {
        /// File.
        path: PathBuf,
        /// 1-based line, where known.
        line: Option<usize>,
        /// 1-based column, where known (with the line).
        column: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// The file parsed but describes an invalid scene.
    #[error("{}: {source}", path.display())]
    Scene {
        /// File.
        path: PathBuf,
        /// Cause.
        source: SceneError,
    },
    /// The file type is not supported.
    #[error("{}: unsupported scene format (expected .obj, .ply, .gltf, .glb or .toml)", path.display())]
    Format {
        /// File.
        path: PathBuf,
    },
}

impl LoadError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        LoadError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn parse(path: &Path, line: Option<usize>, message: &str) -> Self {
        Self::parse_at(path, line, None, message)
    }

    pub(crate) fn parse_at(
        path: &Path,
        line: Option<usize>,
        column: Option<usize>,
        message: &str,
    ) -> Self {
        LoadError::Parse {
            path: path.to_path_buf(),
            line,
            column,
            message: message.to_string(),
        }
    }
}

/// Loads a scene: a built-in name (see [`crate::scene::builtin_names`]) or a file path.
pub fn load_scene(name_or_path: &str) -> Result<Scene, LoadError> {
    let path = Path::new(name_or_path);
    let is_file_like = path.extension().is_some() || name_or_path.contains('/');
    if !is_file_like {
        return crate::scene::builtin(name_or_path).map_err(|e| LoadError::Scene {
            path: path.to_path_buf(),
            source: e,
        });
    }
    match extension(path).as_deref() {
        Some("obj") => obj::load_obj(path),
        Some("ply") => ply::load_ply(path),
        Some("gltf" | "glb") => gltf::load_gltf(path),
        Some("toml") => Ok(scene_file::load_scene_file(path)?.scene),
        _ => Err(LoadError::Format {
            path: path.to_path_buf(),
        }),
    }
}

/// Reads a mesh file (.obj, .ply, .gltf, .glb) into an unvalidated builder.
pub fn read_builder(path: &Path) -> Result<SceneBuilder, LoadError> {
    match extension(path).as_deref() {
        Some("obj") => obj::read_obj(path),
        Some("ply") => ply::read_ply_scene(path),
        Some("gltf" | "glb") => gltf::read_gltf(path),
        _ => Err(LoadError::Format {
            path: path.to_path_buf(),
        }),
    }
}

fn extension(path: &Path) -> Option<String> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
}

/// A scene with what came with it: cameras by name, and, from a scene file, what to write
/// and settings changes.
#[derive(Clone, Debug)]
pub struct Loaded {
    /// The scene.
    pub scene: Scene,
    /// Named cameras (scene files).
    pub cameras: Vec<(String, crate::render::Camera)>,
    /// What to write (scene files).
    pub output: scene_file::Output,
    /// Settings changes (scene files), which command-line flags override.
    pub settings: crate::pipeline::Overrides,
    /// The files read (empty for a built-in scene), never to be written over.
    pub inputs: Vec<PathBuf>,
}

impl Loaded {
    /// The camera named `name`, or an error that lists the names there are.
    pub fn camera(&self, name: &str) -> Result<crate::render::Camera, String> {
        self.cameras
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, c)| c.clone())
            .ok_or_else(|| {
                let names: Vec<&str> = self.cameras.iter().map(|(n, _)| n.as_str()).collect();
                format!(
                    "no camera named '{name}' in {} (cameras: {})",
                    self.scene.name,
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                )
            })
    }
}

/// Loads a built-in scene, a mesh file or a scene file (.toml) with everything it names.
pub fn load(name_or_path: &str) -> Result<Loaded, LoadError> {
    let path = Path::new(name_or_path);
    if extension(path).as_deref() == Some("toml") {
        let f = scene_file::load_scene_file(path)?;
        return Ok(Loaded {
            scene: f.scene,
            cameras: f.cameras,
            output: f.output,
            settings: f.settings,
            inputs: f.inputs,
        });
    }
    Ok(Loaded {
        scene: load_scene(name_or_path)?,
        cameras: Vec::new(),
        output: scene_file::Output::default(),
        settings: crate::pipeline::Overrides::default(),
        inputs: std::fs::canonicalize(path).into_iter().collect(),
    })
}

/// Lit-mesh formats [`write_lit_mesh`] writes, by file extension.
pub const LIT_MESH_EXTENSIONS: [&str; 2] = ["ply", "glb"];

/// Writes a lit mesh in the format its extension names (`.ply` or `.glb`), with display
/// colours tone-mapped from its radiance `B / pi` (`exposure`: linear factor, automatic when
/// `None`, as for images).
pub fn write_lit_mesh(path: &Path, mesh: &LitMesh, exposure: Option<f32>) -> std::io::Result<()> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("ply") => ply::write_lit_ply(path, mesh, exposure),
        Some("glb") => gltf::write_lit_glb(path, mesh, exposure),
        _ => Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "{}: unsupported lit-mesh format (use .ply or .glb)",
                path.display()
            ),
        )),
    }
}

/// The exposure of a lit mesh's display colours: `exposure`, else the automatic exposure of
/// its vertex radiances `B / pi` (as if they were an image's pixels).
pub(crate) fn vertex_exposure(mesh: &LitMesh, exposure: Option<f32>) -> f32 {
    use crate::render::{tonemap, Image};
    exposure.unwrap_or_else(|| {
        tonemap::auto_exposure(&Image {
            width: mesh.radiosity.len() as u32,
            height: 1,
            pixels: vertex_radiance(mesh),
        })
    })
}

/// Radiance `L = B / pi` of each vertex, W/(m^2 sr).
pub(crate) fn vertex_radiance(mesh: &LitMesh) -> Vec<[f32; 3]> {
    mesh.radiosity
        .iter()
        .map(|b| b.map(|x| x / std::f32::consts::PI))
        .collect()
}

/// An output that must not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The extension names no format written there.
    #[error("{}: unsupported output type (use {expected})", path.display())]
    Format {
        /// Output.
        path: PathBuf,
        /// The extensions that are written, listed.
        expected: String,
    },
    /// The output is one of the files read.
    #[error("{}: refusing to overwrite an input file", path.display())]
    Input {
        /// Output.
        path: PathBuf,
    },
    /// The output's folder does not exist.
    #[error("{}: directory {} does not exist", path.display(), dir.display())]
    Directory {
        /// Output.
        path: PathBuf,
        /// Its folder.
        dir: PathBuf,
    },
}

/// Checks, before any work, that `output` has one of `extensions`, is none of the `inputs`
/// (canonical paths) and lies in an existing folder.
pub fn check_output(
    output: &Path,
    inputs: &[PathBuf],
    extensions: &[&str],
) -> Result<(), OutputError> {
    let ext = extension(output).unwrap_or_default();
    if !extensions.contains(&ext.as_str()) {
        return Err(OutputError::Format {
            path: output.to_path_buf(),
            expected: extensions
                .iter()
                .map(|e| format!(".{e}"))
                .collect::<Vec<_>>()
                .join(", "),
        });
    }
    if let Ok(target) = std::fs::canonicalize(output) {
        if inputs.contains(&target) {
            return Err(OutputError::Input {
                path: output.to_path_buf(),
            });
        }
    }
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            return Err(OutputError::Directory {
                path: output.to_path_buf(),
                dir: dir.to_path_buf(),
            });
        }
    }
    Ok(())
}

/// Writes a file atomically: `write` fills a temporary file in the target's directory,
/// which is renamed onto `path` only if it succeeds.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    use std::io::Write;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let file_name = path
        .file_name()
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "no file name"))?;
    let tmp = dir.join(format!(
        ".{}.tmp{}",
        file_name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut out = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
        write(&mut out)?;
        out.flush()?;
        out.get_ref().sync_all()?;
        drop(out);
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
