//! Scene files (TOML): which meshes make the scene and where they stand, material and
//! emitter changes, named cameras, and the output and solver settings of a run.
//!
//! ```toml
//! include = ["lamps.toml"]          # other scene files, read first (paths relative to this one)
//!
//! [[mesh]]
//! path = "office.obj"               # .obj, .gltf, .glb or .ply
//! scale = 0.001                     # file units to metres (here millimetres)
//! rotate = [0.0, 90.0, 0.0]         # degrees about x, then y, then z
//! translate = [1.0, 0.0, 2.5]       # metres, after scaling and rotating
//! two_sided = false                 # also add every face reversed
//!
//! [materials.wall]                  # every material of that name
//! reflectance = [0.7, 0.7, 0.68]
//!
//! [[emitter]]
//! material = "lamp"                 # or surface = "ceiling-light" (an OBJ group, a glTF node)
//! radiance = [10.0, 10.0, 9.0]      # W/(m^2 sr): the exitance is E = pi * radiance
//!
//! [cameras.door]
//! eye = [0.5, 1.6, -3.0]
//! target = [2.0, 1.0, 2.0]
//! up = [0.0, 1.0, 0.0]              # default +y
//! vfov = 50.0                       # degrees, default 40
//!
//! [output]
//! camera = "door"                   # default: the first camera here, else the meshes' own
//! size = [1024, 768]
//! image = "office.png"              # relative to this file
//! mesh = "office.glb"
//! exposure = 1.0                    # default automatic
//!
//! [settings]                        # as the command-line flags, which override them
//! quality = "high"
//! solver = "hierarchical"
//! memory_limit = "4GiB"
//! ```
//!
//! The reading is strict: an unknown key, a value of the wrong type or out of range, a
//! material, surface or camera name that matches nothing, a missing or cyclic include are
//! errors that give `file:line:column`.

use super::{Files, LoadError};
use crate::pipeline::Overrides;
use crate::render::Camera;
use crate::scene::{Material, Scene, SceneBuilder};
use glam::{Mat3, Vec3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// Deepest chain of includes followed.
const MAX_INCLUDE_DEPTH: usize = 16;
/// Largest scene file read, bytes: scene files name meshes, they do not hold them.
const MAX_FILE_BYTES: u64 = 16 << 20;

/// A scene file, read and its meshes loaded.
#[derive(Clone, Debug)]
pub struct SceneFile {
    /// The scene; its camera is the output camera.
    pub scene: Scene,
    /// The named cameras, in file order (includes first).
    pub cameras: Vec<(String, Camera)>,
    /// What to write.
    pub output: Output,
    /// Settings changes, which command-line flags override.
    pub settings: Overrides,
    /// Every file read: scene files and meshes (never to be written over).
    pub inputs: Vec<PathBuf>,
}

/// What a run of a scene file writes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Output {
    /// Image path (resolved against the scene file's folder).
    pub image: Option<PathBuf>,
    /// Lit mesh path (resolved against the scene file's folder).
    pub mesh: Option<PathBuf>,
    /// Image size, pixels.
    pub size: Option<(u32, u32)>,
    /// Name of the camera to render from.
    pub camera: Option<String>,
    /// Exposure: linear factor on radiance before the sRGB transfer.
    pub exposure: Option<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    include: Vec<Spanned<String>>,
    #[serde(default)]
    mesh: Vec<MeshEntry>,
    #[serde(default)]
    materials: BTreeMap<String, Spanned<MaterialEntry>>,
    #[serde(default)]
    emitter: Vec<Spanned<EmitterEntry>>,
    #[serde(default)]
    cameras: BTreeMap<String, Spanned<CameraEntry>>,
    output: Option<OutputEntry>,
    settings: Option<Spanned<Overrides>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MeshEntry {
    path: Spanned<String>,
    #[serde(default = "one")]
    scale: Spanned<f32>,
    #[serde(default = "zero")]
    rotate: Spanned<[f32; 3]>,
    #[serde(default = "zero")]
    translate: Spanned<[f32; 3]>,
    #[serde(default)]
    two_sided: bool,
}

fn one() -> Spanned<f32> {
    Spanned::new(0..0, 1.0)
}

fn zero() -> Spanned<[f32; 3]> {
    Spanned::new(0..0, [0.0; 3])
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialEntry {
    reflectance: Option<[f32; 3]>,
    emission: Option<[f32; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EmitterEntry {
    material: Option<String>,
    surface: Option<String>,
    radiance: [f32; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraEntry {
    eye: [f32; 3],
    target: [f32; 3],
    #[serde(default = "up")]
    up: [f32; 3],
    #[serde(default = "vfov")]
    vfov: f32,
}

fn up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}

fn vfov() -> f32 {
    40.0
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct OutputEntry {
    image: Option<String>,
    mesh: Option<String>,
    size: Option<Spanned<[u32; 2]>>,
    camera: Option<Spanned<String>>,
    exposure: Option<Spanned<f32>>,
}

/// Reads a scene file and everything it names.
pub fn load_scene_file(path: &Path) -> Result<SceneFile, LoadError> {
    let size = std::fs::metadata(path)
        .map_err(|e| LoadError::io(path, e))?
        .len();
    check_size(path, size)?;
    let bytes = std::fs::read(path).map_err(|e| LoadError::io(path, e))?;
    let text = decode(path, &bytes)?;
    parse_text(path, &text, Files::Disk)
}

/// Parses a scene file's text, as [`load_scene_file`] reads a file, with the files it names
/// (includes and meshes, and the files those name) given by `files`: `path` names the
/// input in errors and is the file relative names are resolved against, and `files` gets
/// each name joined to the folder of the file naming it, `.` and `..` resolved
/// (`meshes/box.obj` for `path = "box.obj"` in `meshes/scene.toml`); `None` is a missing
/// file.
pub fn parse_str(
    path: &Path,
    text: &str,
    files: impl Fn(&Path) -> Option<Vec<u8>>,
) -> Result<SceneFile, LoadError> {
    parse_text(path, text, Files::Memory(&files))
}

/// Refuses a scene file larger than [`MAX_FILE_BYTES`] before reading it.
fn check_size(path: &Path, size: u64) -> Result<(), LoadError> {
    if size > MAX_FILE_BYTES {
        return Err(LoadError::parse(
            path,
            None,
            &format!(
                "{size} bytes is too large for a scene file (at most {MAX_FILE_BYTES}; meshes \
                 go in their own files)"
            ),
        ));
    }
    Ok(())
}

/// A scene file's bytes as text.
pub(crate) fn decode(path: &Path, bytes: &[u8]) -> Result<std::sync::Arc<str>, LoadError> {
    check_size(path, bytes.len() as u64)?;
    Ok(super::utf8(path, bytes)?.into())
}

/// Reads a scene file's text and everything it names from `files`.
pub(crate) fn parse_text(path: &Path, text: &str, files: Files) -> Result<SceneFile, LoadError> {
    let mut reader = Reader {
        files,
        builder: None,
        cameras: Vec::new(),
        output: Output::default(),
        settings: Overrides::default(),
        emitters: Vec::new(),
        materials: Vec::new(),
        chain: Vec::new(),
        inputs: Vec::new(),
    };
    reader.read(path, text.into())?;
    let name = super::file_stem(path);
    let mut builder = reader.builder.take().ok_or_else(|| {
        LoadError::parse(
            path,
            None,
            "no [[mesh]]: a scene file needs at least one mesh",
        )
    })?;
    reader.apply_materials(&mut builder)?;
    reader.apply_emitters(&mut builder)?;
    // The output camera's name was checked when it was read.
    let camera = match &reader.output.camera {
        Some(name) => find_camera(&reader.cameras, name),
        None => reader.cameras.first().map(|(_, c)| c.clone()),
    };
    if let Some(c) = camera {
        builder.camera(c);
    }
    let mut scene = builder.build().map_err(|e| LoadError::Scene {
        path: path.to_path_buf(),
        source: e,
    })?;
    scene.name = name;
    if let (Some((w, h)), Some(c)) = (reader.output.size, scene.camera.as_mut()) {
        c.width = w;
        c.height = h;
    }
    Ok(SceneFile {
        scene,
        cameras: reader.cameras,
        output: reader.output.clone(),
        settings: reader.settings,
        inputs: reader.inputs,
    })
}

/// A change that must find its target once every mesh is loaded.
struct Pending<T> {
    file: PathBuf,
    text: std::sync::Arc<str>,
    span: Range<usize>,
    value: T,
}

struct Reader<'a> {
    files: Files<'a>,
    builder: Option<SceneBuilder>,
    cameras: Vec<(String, Camera)>,
    output: Output,
    settings: Overrides,
    emitters: Vec<Pending<EmitterEntry>>,
    materials: Vec<Pending<(String, MaterialEntry)>>,
    /// Canonical paths of the files being read, outermost first.
    chain: Vec<PathBuf>,
    /// Every file read.
    inputs: Vec<PathBuf>,
}

/// An error at a byte range of a file's text.
fn at(path: &Path, text: &str, span: Range<usize>, message: &str) -> LoadError {
    if span.is_empty() && span.start == 0 {
        return LoadError::parse(path, None, message);
    }
    let before = &text[..span.start.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |k| k + 1) + 1;
    LoadError::parse_at(path, Some(line), Some(column), message)
}

impl<T> Pending<T> {
    fn error(&self, message: &str) -> LoadError {
        at(&self.file, &self.text, self.span.clone(), message)
    }
}

impl Reader<'_> {
    /// Reads the scene file `path`, whose text is `text`, and the files it includes.
    fn read(&mut self, path: &Path, text: std::sync::Arc<str>) -> Result<(), LoadError> {
        let canonical = self
            .files
            .identity(path)
            .map_err(|e| LoadError::io(path, e))?;
        if self.chain.contains(&canonical) {
            return Err(LoadError::parse(
                path,
                None,
                "includes itself (through the chain of includes)",
            ));
        }
        if self.chain.len() >= MAX_INCLUDE_DEPTH {
            return Err(LoadError::parse(
                path,
                None,
                &format!("includes nest deeper than {MAX_INCLUDE_DEPTH} files"),
            ));
        }
        let file: File = toml::from_str(&text).map_err(|e| {
            at(
                path,
                &text,
                e.span().unwrap_or(0..0),
                e.message().trim_end(),
            )
        })?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let err = |span: Range<usize>, message: &str| at(path, &text, span, message);

        self.inputs.push(canonical.clone());
        self.chain.push(canonical);
        for include in &file.include {
            let target = dir.join(include.get_ref());
            let bytes = self.named_file(&target, "included file", &err, include.span())?;
            self.read(&target, decode(&target, &bytes)?)?;
        }
        self.chain.pop();

        for m in file.mesh {
            let scale = *m.scale.get_ref();
            if !(scale.is_finite() && scale > 0.0) {
                return Err(err(m.scale.span(), "scale must be a positive number"));
            }
            let (rotate, translate) = (*m.rotate.get_ref(), *m.translate.get_ref());
            if !rotate.iter().all(|x| x.is_finite()) {
                return Err(err(m.rotate.span(), "rotation angles must be finite"));
            }
            if !translate.iter().all(|x| x.is_finite()) {
                return Err(err(m.translate.span(), "translation must be finite"));
            }
            let target = dir.join(m.path.get_ref());
            let is_scene_file = target
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
            if is_scene_file {
                return Err(err(
                    m.path.span(),
                    "a mesh cannot be a scene file (use include)",
                ));
            }
            let bytes = self.named_file(&target, "mesh", &err, m.path.span())?;
            // Where the mesh is named, then what is wrong inside it.
            let mesh = super::builder_from_bytes(&target, &bytes, self.files)
                .map_err(|e| err(m.path.span(), &format!("in mesh: {e}")))?;
            self.inputs
                .push(std::fs::canonicalize(&target).unwrap_or(target.clone()));
            let [rx, ry, rz] = rotate.map(f32::to_radians);
            let rotation =
                Mat3::from_rotation_z(rz) * Mat3::from_rotation_y(ry) * Mat3::from_rotation_x(rx);
            let offset = Vec3::from(translate);
            let place = move |v: Vec3| rotation * (v * scale) + offset;
            match self.builder.as_mut() {
                Some(b) => b.append(mesh, place, m.two_sided),
                None => {
                    let mut b = SceneBuilder::new("");
                    b.append(mesh, place, m.two_sided);
                    self.builder = Some(b);
                }
            }
        }

        for (name, entry) in file.materials {
            let span = entry.span();
            let value = entry.into_inner();
            let check = |v: &Option<[f32; 3]>, what: &str, max: f32| match v {
                Some(c) if !c.iter().all(|x| x.is_finite() && (0.0..=max).contains(x)) => Err(err(
                    span.clone(),
                    &format!("material '{name}': {what} must be in [0, {max}]"),
                )),
                _ => Ok(()),
            };
            check(&value.reflectance, "reflectance", 1.0)?;
            check(&value.emission, "emission", f32::MAX)?;
            self.materials.push(Pending {
                file: path.to_path_buf(),
                text: text.clone(),
                span,
                value: (name, value),
            });
        }

        for e in file.emitter {
            let span = e.span();
            let value = e.into_inner();
            if value.material.is_some() == value.surface.is_some() {
                return Err(err(
                    span,
                    "an emitter names exactly one of material or surface",
                ));
            }
            if !value.radiance.iter().all(|x| x.is_finite() && *x >= 0.0) {
                return Err(err(span, "radiance must be finite and not negative"));
            }
            self.emitters.push(Pending {
                file: path.to_path_buf(),
                text: text.clone(),
                span,
                value,
            });
        }

        for (name, entry) in file.cameras {
            let span = entry.span();
            let c = entry.into_inner();
            let camera = Camera {
                eye: c.eye.into(),
                target: c.target.into(),
                up: c.up.into(),
                vfov_deg: c.vfov,
                ..Camera::cornell_box()
            };
            camera
                .validate()
                .map_err(|e| err(span.clone(), &format!("camera '{name}': {e}")))?;
            self.cameras.retain(|(n, _)| *n != name);
            self.cameras.push((name, camera));
        }

        if let Some(o) = file.output {
            if let Some(image) = o.image {
                self.output.image = Some(dir.join(image));
            }
            if let Some(mesh) = o.mesh {
                self.output.mesh = Some(dir.join(mesh));
            }
            if let Some(size) = o.size {
                let [w, h] = *size.get_ref();
                if !(1..=crate::render::camera::MAX_DIMENSION).contains(&w)
                    || !(1..=crate::render::camera::MAX_DIMENSION).contains(&h)
                {
                    return Err(err(
                        size.span(),
                        &format!(
                            "image size must be 1 to {} pixels each way",
                            crate::render::camera::MAX_DIMENSION
                        ),
                    ));
                }
                self.output.size = Some((w, h));
            }
            if let Some(c) = o.camera {
                let name = c.get_ref().clone();
                if !self.cameras.iter().any(|(n, _)| *n == name) {
                    return Err(err(
                        c.span(),
                        &format!(
                            "no camera named '{name}' (cameras: {})",
                            camera_names(&self.cameras)
                        ),
                    ));
                }
                self.output.camera = Some(name);
            }
            if let Some(x) = o.exposure {
                if !(x.get_ref().is_finite() && *x.get_ref() > 0.0) {
                    return Err(err(x.span(), "exposure must be a positive number"));
                }
                self.output.exposure = Some(*x.get_ref());
            }
        }

        if let Some(s) = file.settings {
            s.get_ref()
                .validate()
                .map_err(|m| err(s.span(), &format!("settings: {m}")))?;
            self.settings = self.settings.then(s.get_ref());
        }
        Ok(())
    }

    /// The bytes of a file the scene file names at `span`; `what` it is, for errors.
    fn named_file(
        &self,
        target: &Path,
        what: &str,
        err: &impl Fn(Range<usize>, &str) -> LoadError,
        span: Range<usize>,
    ) -> Result<Vec<u8>, LoadError> {
        self.files.read(target).map_err(|e| {
            let message = if e.kind() == std::io::ErrorKind::NotFound {
                format!("{what} {} not found", target.display())
            } else {
                format!("{what} {} cannot be read: {e}", target.display())
            };
            err(span, &message)
        })
    }

    fn apply_materials(&self, builder: &mut SceneBuilder) -> Result<(), LoadError> {
        for p in &self.materials {
            let (name, entry) = &p.value;
            let mut found = false;
            for m in builder
                .materials_mut()
                .iter_mut()
                .filter(|m| m.name == *name)
            {
                if let Some(r) = entry.reflectance {
                    m.reflectance = r;
                }
                if let Some(e) = entry.emission {
                    m.emission = e;
                }
                found = true;
            }
            if !found {
                return Err(p.error(&format!(
                    "no material named '{name}' in the meshes (materials: {})",
                    list(builder.materials().iter().map(|m| m.name.as_str()))
                )));
            }
        }
        Ok(())
    }

    fn apply_emitters(&self, builder: &mut SceneBuilder) -> Result<(), LoadError> {
        for p in &self.emitters {
            let e = &p.value;
            if let Some(name) = &e.material {
                let mut found = false;
                for m in builder
                    .materials_mut()
                    .iter_mut()
                    .filter(|m| m.name == *name)
                {
                    m.emission = e.radiance;
                    found = true;
                }
                if !found {
                    return Err(p.error(&format!(
                        "no material named '{name}' in the meshes (materials: {})",
                        list(builder.materials().iter().map(|m| m.name.as_str()))
                    )));
                }
            }
            if let Some(surface) = &e.surface {
                let Some(material) = builder.group_material(surface) else {
                    return Err(p.error(&format!(
                        "no surface named '{surface}' in the meshes (surfaces: {})",
                        list(builder.groups().iter().map(String::as_str))
                    )));
                };
                // The surface's own copy of its material, so that others sharing it stay dark.
                let base = builder.materials()[material as usize].clone();
                let id = builder.material(Material {
                    name: format!("{} ({surface})", base.name),
                    emission: e.radiance,
                    ..base
                });
                builder.set_group_material(surface, id);
            }
        }
        Ok(())
    }
}

/// The first names of a list, for messages.
fn list<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let mut v: Vec<&str> = names.collect();
    v.sort_unstable();
    v.dedup();
    let more = v.len().saturating_sub(12);
    v.truncate(12);
    let mut s = v.join(", ");
    if more > 0 {
        s.push_str(&format!(" and {more} more"));
    }
    if s.is_empty() {
        s = "none".into();
    }
    s
}

/// The camera called `name` among `cameras`.
pub(crate) fn find_camera(cameras: &[(String, Camera)], name: &str) -> Option<Camera> {
    cameras
        .iter()
        .find(|(n, _)| n == name)
        .map(|(_, c)| c.clone())
}

/// The names of `cameras`, for messages ("none" when there are none).
pub(crate) fn camera_names(cameras: &[(String, Camera)]) -> String {
    list(cameras.iter().map(|(n, _)| n.as_str()))
}
