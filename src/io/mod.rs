//! Input and output at the edges of the pipeline: OBJ+MTL and PLY scenes in; PLY meshes and
//! PNG/EXR/PFM images out. Every output is written to a temporary file next to the target
//! and renamed on success, so a failed run never leaves a partial file.

pub mod image;
pub mod obj;
pub mod ply;

use crate::scene::{Scene, SceneError};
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
    #[error("{}{}: {message}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    Parse {
        /// File.
        path: PathBuf,
        /// 1-based line, where known.
        line: Option<usize>,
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
    #[error("{}: unsupported scene format (expected .obj or .ply)", path.display())]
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
        LoadError::Parse {
            path: path.to_path_buf(),
            line,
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
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
    {
        Some(e) if e == "obj" => obj::load_obj(path),
        Some(e) if e == "ply" => ply::load_ply(path),
        _ => Err(LoadError::Format {
            path: path.to_path_buf(),
        }),
    }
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
