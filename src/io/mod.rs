//! Input and output at the edges of the pipeline: OBJ+MTL, PLY and glTF 2.0 scenes and
//! TOML scene files in; lit meshes (PLY, binary glTF) and PNG/EXR/PFM images out. Every
//! output is written to a temporary file next to the target and renamed on success, so a
//! failed run never leaves a partial file; an interrupted one removes its temporary files
//! with [`remove_unfinished`].
//!
//! Every reader also takes its input from memory (`obj::parse_bytes`, `ply::parse_bytes`,
//! `gltf::parse_bytes`, `scene_file::parse_str`, and [`load_bytes`] by extension), with the
//! files an input names (MTL libraries, included scene files, meshes) given by a closure:
//! the file readers are thin wrappers over the same code, which the fuzz targets in `fuzz/`
//! drive without touching the file system.

pub mod gltf;
pub mod image;
pub mod obj;
pub mod ply;
pub mod scene_file;

use crate::reconstruct::LitMesh;
use crate::scene::{Scene, SceneBuilder, SceneError};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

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

/// Where the files an input names (MTL libraries, glTF buffers and images, included scene
/// files and meshes) come from.
#[derive(Clone, Copy)]
pub(crate) enum Files<'a> {
    /// The file system.
    Disk,
    /// Memory: a file's bytes by path (relative names joined to the naming file's folder),
    /// `None` where there is no such file.
    Memory(&'a dyn Fn(&Path) -> Option<Vec<u8>>),
}

impl Files<'_> {
    /// The bytes of a file; a missing one is a [`std::io::ErrorKind::NotFound`] error.
    pub(crate) fn read(&self, path: &Path) -> std::io::Result<Vec<u8>> {
        match self {
            Files::Disk => std::fs::read(path),
            Files::Memory(files) => files(&normalize(path)).ok_or_else(|| {
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such file in memory")
            }),
        }
    }

    /// What identifies a file for finding cycles of includes: its canonical path on disk,
    /// its path with `.` and `..` resolved in memory.
    pub(crate) fn identity(&self, path: &Path) -> std::io::Result<PathBuf> {
        match self {
            Files::Disk => std::fs::canonicalize(path),
            Files::Memory(_) => Ok(normalize(path)),
        }
    }
}

/// `path` with `.` components removed and `name/..` pairs resolved, without looking at the
/// file system.
fn normalize(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir if out.file_name().is_some() => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    out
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

/// A mesh file's bytes (.obj, .ply, .gltf, .glb, by `path`'s extension) into an unvalidated
/// builder, with the files it names from `files`.
pub(crate) fn builder_from_bytes(
    path: &Path,
    bytes: &[u8],
    files: Files,
) -> Result<SceneBuilder, LoadError> {
    match extension(path).as_deref() {
        Some("obj") => Ok(obj::parse_builder(path, bytes, "", files)?.builder),
        Some("ply") => ply::builder_from_bytes(path, bytes),
        Some("gltf" | "glb") => gltf::parse(path, bytes, &folder(path), &file_stem(path), files),
        _ => Err(LoadError::Format {
            path: path.to_path_buf(),
        }),
    }
}

/// Loads a scene from memory, as [`load`] loads a file: `bytes` are the contents of `path`
/// (whose extension gives the format and which names the input in errors), and `files`
/// gives the files it names by path (MTL libraries, included scene files, meshes; glTF
/// buffers and images other than data URIs), relative names joined to the folder of the
/// file naming them; `None` is a missing file.
pub fn load_bytes(
    path: &Path,
    bytes: &[u8],
    files: impl Fn(&Path) -> Option<Vec<u8>>,
) -> Result<Loaded, LoadError> {
    let files = Files::Memory(&files);
    let scene =
        match extension(path).as_deref() {
            Some("toml") => {
                let text = scene_file::decode(path, bytes)?;
                return Ok(scene_file::parse_text(path, &text, files)?.into());
            }
            Some("obj") => obj::parse_with(path, bytes, files)?,
            Some("ply" | "gltf" | "glb") => builder_from_bytes(path, bytes, files)?
                .build()
                .map_err(|source| LoadError::Scene {
                    path: path.to_path_buf(),
                    source,
                })?,
            _ => {
                return Err(LoadError::Format {
                    path: path.to_path_buf(),
                })
            }
        };
    Ok(Loaded {
        scene,
        cameras: Vec::new(),
        output: scene_file::Output::default(),
        settings: crate::pipeline::Overrides::default(),
        inputs: Vec::new(),
    })
}

/// `bytes` as UTF-8 text, or an error at the line of the first byte that is not.
pub(crate) fn utf8<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a str, LoadError> {
    std::str::from_utf8(bytes).map_err(|e| {
        let at = e.valid_up_to();
        let line = bytes[..at].iter().filter(|&&b| b == b'\n').count() + 1;
        LoadError::parse(path, Some(line), &format!("not UTF-8 text (byte {at})"))
    })
}

/// The folder relative names in `path` are resolved in (`.` for a bare file name).
pub(crate) fn folder(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// The file name without its extension, as a scene name.
pub(crate) fn file_stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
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

impl From<scene_file::SceneFile> for Loaded {
    fn from(f: scene_file::SceneFile) -> Self {
        Loaded {
            scene: f.scene,
            cameras: f.cameras,
            output: f.output,
            settings: f.settings,
            inputs: f.inputs,
        }
    }
}

impl Loaded {
    /// The camera named `name`, or an error that lists the names there are.
    pub fn camera(&self, name: &str) -> Result<crate::render::Camera, String> {
        scene_file::find_camera(&self.cameras, name).ok_or_else(|| {
            format!(
                "no camera named '{name}' in {} (cameras: {})",
                self.scene.name,
                scene_file::camera_names(&self.cameras)
            )
        })
    }
}

/// Loads a built-in scene, a mesh file or a scene file (.toml) with everything it names.
pub fn load(name_or_path: &str) -> Result<Loaded, LoadError> {
    let path = Path::new(name_or_path);
    if extension(path).as_deref() == Some("toml") {
        return Ok(scene_file::load_scene_file(path)?.into());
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
    match extension(path).as_deref() {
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

/// Temporary files of writes under way.
static UNFINISHED: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn unfinished() -> MutexGuard<'static, Vec<PathBuf>> {
    // A writer that panicked left the list whole: each change to it is one push or remove.
    UNFINISHED.lock().unwrap_or_else(|e| e.into_inner())
}

/// Removes the temporary files of the writes under way and returns how many there were: what
/// a process about to be interrupted calls (the binary's Ctrl-C handler), so that it leaves
/// no partial file behind. A write whose file is removed fails at its rename.
pub fn remove_unfinished() -> usize {
    let mut list = unfinished();
    for tmp in list.iter() {
        let _ = std::fs::remove_file(tmp);
    }
    let count = list.len();
    list.clear();
    count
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
    unfinished().push(tmp.clone());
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
    unfinished().retain(|t| *t != tmp);
    result
}
