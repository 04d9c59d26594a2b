//! PLY meshes: the lit-mesh export, and PLY files read back as lit meshes or as scenes.
//!
//! **Written** ([`write_ply`]): per vertex `float x y z`, `float nx ny nz`,
//! `float radiosity_r radiosity_g radiosity_b` (W/m^2, linear) and `uchar red green blue`
//! (tone-mapped sRGB for viewers); faces as `list uchar int vertex_indices`,
//! counter-clockwise seen from the front side; binary little endian.
//!
//! **Read** (ASCII and both binary byte orders, through `ply-rs-bw`) as a scene
//! ([`load_ply`]):
//!
//! - element `vertex`: `x y z` (any numeric type), optionally `red green blue` and
//!   `emission_r emission_g emission_b`; element `face`: a list `vertex_indices` (or
//!   `vertex_index`) of any length from 3, optionally its own `red green blue` and
//!   `emission_r emission_g emission_b`, which take precedence over its vertices'. Other
//!   elements and properties (normals, `radiosity_r/g/b`, texture coordinates) are ignored.
//! - Colours are the diffuse reflectance. `uchar` (and `ushort`) colours are sRGB-encoded
//!   and decoded to linear; `float` and `double` colours are linear, in [0, 1]. A face's
//!   reflectance is the mean of its vertices' linear colours. Without colours every face
//!   gets the default material (grey [`DEFAULT_REFLECTANCE`], as OBJ faces without a
//!   material), with a warning.
//! - PLY has no emission of its own: `emission_r/g/b` (float) are the emitted **radiance** in
//!   W/(m^2 sr), as `Ke` in MTL, so the emitted exitance is `E = pi * Le`; a face's is its
//!   own, else the mean of its vertices'.
//! - Faces whose reflectance has the same 8-bit sRGB code and whose emission agrees to
//!   1/256 share one material, which takes the mean of their values: a coloured mesh has at
//!   most as many materials as it has distinct colours, not one per face.
//! - Checked before anything is allocated: the element counts of the header against the
//!   size of the file; then every vertex finite and every index in range. Errors name the
//!   file and the element (ASCII files: the line).
//!
//! Every face is in one group named after the file. The lit-mesh export has no emitters, so
//! loading one alone as a scene ends in the "no material emits light" error;
//! [`read_ply_scene`] returns its faces as a [`SceneBuilder`] that lights can be added to.

use super::LoadError;
use crate::reconstruct::LitMesh;
use crate::render::tonemap::{srgb_decode, to_srgb8};
use crate::scene::{Material, MaterialId, Scene, SceneBuilder, DEFAULT_REFLECTANCE};
use glam::Vec3;
use ply_rs_bw::parser::{ParseError, Parser, Reader};
use ply_rs_bw::ply::{
    ElementDef, Encoding, Header, PropertyAccess, PropertyAccessResult, PropertyType, ScalarType,
};
use std::collections::HashMap;
use std::io::{BufRead, BufReader, Seek, Write};
use std::path::Path;
/// Writes a lit mesh; `colors` gives the display colour of each vertex.
pub fn write_ply(path: &Path, mesh: &LitMesh, colors: &[[u8; 3]]) -> std::io::Result<()> {
    super::write_atomically(path, |out| {
        write!(
            out,
            "ply\nformat binary_little_endian 1.0\ncomment radiosity W/m^2, linear RGB; metres\n\
             element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
             property float nx\nproperty float ny\nproperty float nz\n\
             property float radiosity_r\nproperty float radiosity_g\nproperty float radiosity_b\n\
             property uchar red\nproperty uchar green\nproperty uchar blue\n\
             element face {}\nproperty list uchar int vertex_indices\nend_header\n",
            mesh.positions.len(),
            mesh.triangles.len()
        )?;
        let mut buf = Vec::with_capacity(mesh.positions.len() * 39);
        for i in 0..mesh.positions.len() {
            let floats = mesh.positions[i]
                .to_array()
                .into_iter()
                .chain(mesh.normals[i].to_array())
                .chain(mesh.radiosity[i]);
            for f in floats {
                buf.extend_from_slice(&f.to_le_bytes());
            }
            buf.extend_from_slice(&colors[i]);
        }
        for t in &mesh.triangles {
            buf.push(3);
            for &v in t {
                buf.extend_from_slice(&(v as i32).to_le_bytes());
            }
        }
        out.write_all(&buf)
    })
}

/// Writes a lit mesh with display colours tone-mapped from its radiance `B / pi`
/// (`exposure`: linear factor, automatic when `None`, as for images).
pub fn write_lit_ply(path: &Path, mesh: &LitMesh, exposure: Option<f32>) -> std::io::Result<()> {
    use crate::render::tonemap;
    let k = super::vertex_exposure(mesh, exposure);
    let colors: Vec<[u8; 3]> = super::vertex_radiance(mesh)
        .iter()
        .map(|l| l.map(|x| tonemap::to_srgb8(x, k)))
        .collect();
    write_ply(path, mesh, &colors)
}

/// Reads a PLY file as a scene (see the module documentation for what is read).
pub fn load_ply(path: &Path) -> Result<Scene, LoadError> {
    read_ply_scene(path)?
        .build()
        .map_err(|source| LoadError::Scene {
            path: path.to_path_buf(),
            source,
        })
}

/// Parses a PLY file's bytes into a scene, as [`load_ply`] reads a file; `path` names the
/// input in errors and the scene.
pub fn parse_bytes(path: &Path, bytes: &[u8]) -> Result<Scene, LoadError> {
    builder_from_bytes(path, bytes)?
        .build()
        .map_err(|source| LoadError::Scene {
            path: path.to_path_buf(),
            source,
        })
}

/// Reads a PLY file's faces and materials into a scene builder, not yet built: faces are
/// numbered as in the file, and more (lights, for a PLY that has none) can be added.
pub fn read_ply_scene(path: &Path) -> Result<SceneBuilder, LoadError> {
    builder_of(path, read_raw(path)?)
}

/// A PLY file's bytes into a scene builder, as [`read_ply_scene`].
pub(crate) fn builder_from_bytes(path: &Path, bytes: &[u8]) -> Result<SceneBuilder, LoadError> {
    let raw = read_raw_from(path, std::io::Cursor::new(bytes), bytes.len() as u64)?;
    builder_of(path, raw)
}

/// The faces and materials of a PLY file read into a builder.
fn builder_of(path: &Path, raw: RawPly) -> Result<SceneBuilder, LoadError> {
    let layout = Layout::of(path, &raw.header)?;
    let bad = |message: String| LoadError::parse(path, None, &message);
    let positions = raw.positions(path)?;
    let n = positions.len();

    // Per-vertex reflectance and emission, checked.
    let vertex_color: Option<Vec<[f32; 3]>> = layout.vertex_color.map(|encoding| {
        raw.vertices
            .iter()
            .map(|v| encoding.decode(v.color))
            .collect()
    });
    if let Some(colors) = &vertex_color {
        if let Some(i) = colors.iter().position(|c| !is_reflectance(c)) {
            let c = raw.vertices[i].color;
            return Err(bad(format!("vertex {i}: colour {c:?} outside [0, 1]")));
        }
    }
    if layout.vertex_emission {
        if let Some(i) = raw.vertices.iter().position(|v| !is_emission(&v.emission)) {
            let e = raw.vertices[i].emission;
            return Err(bad(format!(
                "vertex {i}: emission {e:?} must be finite and >= 0"
            )));
        }
    }

    // Each face's values, grouped into materials by quantised value.
    let mut bins: Vec<Bin> = Vec::new();
    let mut bin_of_key: HashMap<([u8; 3], [u32; 3]), u32> = HashMap::new();
    let mut face_bin: Vec<u32> = Vec::with_capacity(raw.faces.len());
    for (f, face) in raw.faces.iter().enumerate() {
        face.check(f, n).map_err(bad)?;
        let mean = |values: &dyn Fn(usize) -> [f32; 3]| {
            let mut sum = [0.0f64; 3];
            for &i in &face.indices {
                let v = values(i as usize);
                for c in 0..3 {
                    sum[c] += v[c] as f64;
                }
            }
            sum.map(|s| (s / face.indices.len() as f64) as f32)
        };
        let reflectance = match (layout.face_color, &vertex_color) {
            (Some(encoding), _) => {
                let c = encoding.decode(face.color);
                if !is_reflectance(&c) {
                    let raw_color = face.color;
                    return Err(bad(format!(
                        "face {f}: colour {raw_color:?} outside [0, 1]"
                    )));
                }
                c
            }
            (None, Some(colors)) => mean(&|i| colors[i]),
            (None, None) => DEFAULT_REFLECTANCE,
        };
        let emission = if layout.face_emission {
            if !is_emission(&face.emission) {
                let e = face.emission;
                return Err(bad(format!(
                    "face {f}: emission {e:?} must be finite and >= 0"
                )));
            }
            face.emission
        } else if layout.vertex_emission {
            mean(&|i| raw.vertices[i].emission)
        } else {
            [0.0; 3]
        };
        let key = (
            reflectance.map(|r| to_srgb8(r, 1.0)),
            emission.map(quantise_emission),
        );
        let bin = *bin_of_key.entry(key).or_insert_with(|| {
            bins.push(Bin::default());
            (bins.len() - 1) as u32
        });
        bins[bin as usize].add(reflectance, emission);
        face_bin.push(bin);
    }

    // One material per bin, then the faces.
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut builder = SceneBuilder::new(name.clone());
    let colored = layout.vertex_color.is_some() || layout.face_color.is_some();
    let materials: Vec<MaterialId> = bins
        .iter()
        .map(|bin| builder.material(bin.material(colored)))
        .collect();
    for (face, bin) in raw.faces.iter().zip(face_bin) {
        let vertices = face
            .indices
            .iter()
            .map(|&i| positions[i as usize])
            .collect();
        builder.face(&name, vertices, materials[bin as usize]);
    }
    if !colored {
        builder.warning(format!(
            "{}: no red/green/blue on vertices or faces: every face gets the default material \
             (grey reflectance {})",
            path.display(),
            DEFAULT_REFLECTANCE[0]
        ));
    }
    Ok(builder)
}

/// Reads a PLY mesh with per-vertex `radiosity_r/g/b` (or, failing those, `red/green/blue`
/// taken as they are) into a lit mesh; polygons are fan-triangulated and normals follow the
/// winding.
pub fn read_ply(path: &Path) -> Result<LitMesh, LoadError> {
    let raw = read_raw(path)?;
    let layout = Layout::of(path, &raw.header)?;
    let bad = |message: String| LoadError::parse(path, None, &message);
    let values = if layout.vertex_radiosity {
        |v: &RawVertex| v.radiosity
    } else if layout.vertex_color.is_some() {
        |v: &RawVertex| v.color
    } else {
        return Err(bad(
            "vertices carry neither radiosity_r/g/b nor red/green/blue".into(),
        ));
    };
    let mut mesh = LitMesh {
        positions: raw.positions(path)?,
        radiosity: raw.vertices.iter().map(values).collect(),
        ..Default::default()
    };
    let mut normals = vec![Vec3::ZERO; mesh.positions.len()];
    for (f, face) in raw.faces.iter().enumerate() {
        face.check(f, mesh.positions.len()).map_err(bad)?;
        let idx = &face.indices;
        for k in 1..idx.len() - 1 {
            let t = [idx[0], idx[k], idx[k + 1]];
            let p = t.map(|i| mesh.positions[i as usize]);
            let n = (p[1] - p[0]).cross(p[2] - p[0]);
            for i in t {
                normals[i as usize] += n;
            }
            mesh.triangles.push(t);
        }
    }
    mesh.normals = normals.into_iter().map(|n| n.normalize_or_zero()).collect();
    Ok(mesh)
}

fn is_reflectance(c: &[f32; 3]) -> bool {
    c.iter().all(|x| (0.0..=1.0).contains(x))
}

fn is_emission(e: &[f32; 3]) -> bool {
    e.iter().all(|x| x.is_finite() && *x >= 0.0)
}

/// Emitted radiance rounded to 8 significant bits (steps of 1/256 relative) for grouping:
/// an f32 keeps its sign, exponent and top 8 of 23 mantissa bits.
fn quantise_emission(x: f32) -> u32 {
    (x.to_bits() + (1 << 14)) >> 15
}

/// Faces grouped into one material: sums of their values.
#[derive(Default)]
struct Bin {
    reflectance: [f64; 3],
    emission: [f64; 3],
    faces: usize,
}

impl Bin {
    fn add(&mut self, reflectance: [f32; 3], emission: [f32; 3]) {
        for c in 0..3 {
            self.reflectance[c] += reflectance[c] as f64;
            self.emission[c] += emission[c] as f64;
        }
        self.faces += 1;
    }

    /// The mean values, named after the colour's sRGB code (and emission, if any).
    fn material(&self, colored: bool) -> Material {
        let n = self.faces as f64;
        let reflectance = self.reflectance.map(|s| (s / n) as f32);
        let emission = self.emission.map(|s| (s / n) as f32);
        let code = reflectance.map(|r| to_srgb8(r, 1.0));
        let mut name = if colored {
            format!("srgb #{:02x}{:02x}{:02x}", code[0], code[1], code[2])
        } else {
            "default".to_string()
        };
        if emission.iter().any(|&e| e > 0.0) {
            name += &format!(" Le {} {} {}", emission[0], emission[1], emission[2]);
        }
        Material {
            name,
            reflectance,
            emission,
        }
    }
}

/// How an RGB triple is stored.
#[derive(Clone, Copy, Debug)]
enum ColorEncoding {
    /// Integers sRGB-encoded over `0..=max`.
    Srgb { max: f32 },
    /// Floats, linear.
    Linear,
}

impl ColorEncoding {
    fn decode(self, c: [f32; 3]) -> [f32; 3] {
        match self {
            ColorEncoding::Srgb { max } => c.map(|x| srgb_decode(x / max)),
            ColorEncoding::Linear => c,
        }
    }
}

/// The optional properties a file declares, checked against what can be read.
struct Layout {
    vertex_color: Option<ColorEncoding>,
    face_color: Option<ColorEncoding>,
    vertex_emission: bool,
    face_emission: bool,
    vertex_radiosity: bool,
}

impl Layout {
    fn of(path: &Path, header: &Header) -> Result<Layout, LoadError> {
        let bad = |message: String| LoadError::parse(path, None, &message);
        let vertex = header
            .elements
            .get("vertex")
            .ok_or_else(|| bad("no vertex element".into()))?;
        let face = header
            .elements
            .get("face")
            .ok_or_else(|| bad("no face element".into()))?;
        if triple(vertex, ["x", "y", "z"]).map_err(&bad)?.is_none() {
            return Err(bad("vertex element lacks x y z".into()));
        }
        let indices = face
            .properties
            .get("vertex_indices")
            .or_else(|| face.properties.get("vertex_index"))
            .ok_or_else(|| bad("face element lacks a vertex_indices list".into()))?;
        match &indices.data_type {
            PropertyType::List(_, t) if !matches!(t, ScalarType::Float | ScalarType::Double) => {}
            other => {
                return Err(bad(format!(
                    "face {} must be a list of integers, not {other:?}",
                    indices.name
                )))
            }
        }
        if vertex.count > u32::MAX as usize {
            return Err(bad(format!(
                "{} vertices: at most 2^32 - 1 can be indexed",
                vertex.count
            )));
        }
        let color = |element: &ElementDef| -> Result<Option<ColorEncoding>, LoadError> {
            Ok(match triple(element, COLOR).map_err(&bad)? {
                None => None,
                Some(ScalarType::UChar) => Some(ColorEncoding::Srgb { max: 255.0 }),
                Some(ScalarType::UShort) => Some(ColorEncoding::Srgb { max: 65535.0 }),
                Some(ScalarType::Float | ScalarType::Double) => Some(ColorEncoding::Linear),
                Some(t) => {
                    return Err(bad(format!(
                        "{} colours are {t:?}: use uchar or ushort (sRGB) or float or double \
                         (linear)",
                        element.name
                    )))
                }
            })
        };
        Ok(Layout {
            vertex_color: color(vertex)?,
            face_color: color(face)?,
            vertex_emission: triple(vertex, EMISSION).map_err(&bad)?.is_some(),
            face_emission: triple(face, EMISSION).map_err(&bad)?.is_some(),
            vertex_radiosity: triple(vertex, RADIOSITY).map_err(&bad)?.is_some(),
        })
    }
}

/// The scalar type of a triple of properties that must come together: none of them, or all
/// three as scalars (the type of the first).
fn triple(element: &ElementDef, names: [&str; 3]) -> Result<Option<ScalarType>, String> {
    let found: Vec<Option<&PropertyType>> = names
        .iter()
        .map(|n| element.properties.get(*n).map(|p| &p.data_type))
        .collect();
    match found.as_slice() {
        [None, None, None] => Ok(None),
        [Some(PropertyType::Scalar(t)), Some(PropertyType::Scalar(_)), Some(PropertyType::Scalar(_))] => {
            Ok(Some(t.clone()))
        }
        _ => Err(format!(
            "{} element: {} must all be present as numbers, or none",
            element.name,
            names.join(" ")
        )),
    }
}

const COLOR: [&str; 3] = ["red", "green", "blue"];
const EMISSION: [&str; 3] = ["emission_r", "emission_g", "emission_b"];
const RADIOSITY: [&str; 3] = ["radiosity_r", "radiosity_g", "radiosity_b"];

/// A PLY file's header and the elements this module reads, as stored.
struct RawPly {
    header: Header,
    vertices: Vec<RawVertex>,
    faces: Vec<RawFace>,
}

impl RawPly {
    /// Vertex positions, each checked to be finite.
    fn positions(&self, path: &Path) -> Result<Vec<Vec3>, LoadError> {
        self.vertices
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let p = Vec3::from(v.position);
                if p.is_finite() {
                    Ok(p)
                } else {
                    Err(LoadError::parse(
                        path,
                        None,
                        &format!("vertex {i}: coordinates {p} are not finite"),
                    ))
                }
            })
            .collect()
    }
}

/// Reads a PLY file (see [`read_raw_from`]).
fn read_raw(path: &Path) -> Result<RawPly, LoadError> {
    let file = std::fs::File::open(path).map_err(|e| LoadError::io(path, e))?;
    let file_len = file.metadata().map_err(|e| LoadError::io(path, e))?.len();
    read_raw_from(path, BufReader::new(file), file_len)
}

/// Reads the header, checks its counts against the `file_len` bytes of the input, then
/// reads the elements.
fn read_raw_from<R: BufRead + Seek>(
    path: &Path,
    input: R,
    file_len: u64,
) -> Result<RawPly, LoadError> {
    let mut reader = Reader::new(input);
    let header = Parser::<Skip>::new()
        .read_header(&mut reader)
        .map_err(|e| ply_error(path, &e, true))?;
    let header_len = reader
        .get_mut()
        .stream_position()
        .map_err(|e| LoadError::io(path, e))?;
    check_counts(path, &header, file_len.saturating_sub(header_len))?;
    let ascii = header.encoding == Encoding::Ascii;
    let mut raw = RawPly {
        vertices: Vec::new(),
        faces: Vec::new(),
        header: Header::new(),
    };
    for (name, element) in &header.elements {
        let read = match name.as_str() {
            "vertex" => Parser::<RawVertex>::new()
                .read_payload_for_element(&mut reader, element, &header)
                .map(|v| raw.vertices = v),
            "face" => Parser::<RawFace>::new()
                .read_payload_for_element(&mut reader, element, &header)
                .map(|f| raw.faces = f),
            // Binary elements without properties take no bytes: nothing to read.
            _ if !ascii && element.properties.is_empty() => Ok(()),
            _ => Parser::<Skip>::new()
                .read_payload_for_element(&mut reader, element, &header)
                .map(|_| ()),
        };
        read.map_err(|e| ply_error(path, &e, ascii))?;
    }
    raw.header = header;
    Ok(raw)
}

/// Refuses headers whose elements cannot fit in the bytes that follow them, before any
/// allocation sized by the header.
fn check_counts(path: &Path, header: &Header, available: u64) -> Result<(), LoadError> {
    let scalar_bytes = |t: &ScalarType| match t {
        ScalarType::Char | ScalarType::UChar => 1u128,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    };
    let mut needed = 0u128;
    for element in header.elements.values() {
        let per_element: u128 = match header.encoding {
            // A number and a separator per property; a line even with none.
            Encoding::Ascii => (2 * element.properties.len() as u128).max(1),
            _ => element
                .properties
                .values()
                .map(|p| match &p.data_type {
                    PropertyType::Scalar(t) => scalar_bytes(t),
                    PropertyType::List(count, _) => scalar_bytes(count),
                })
                .sum(),
        };
        needed += element.count as u128 * per_element;
    }
    if needed > available as u128 {
        let counts: Vec<String> = header
            .elements
            .values()
            .map(|e| format!("{} {}", e.count, e.name))
            .collect();
        return Err(LoadError::parse(
            path,
            None,
            &format!(
                "the header declares {} elements, at least {needed} bytes, but only {available} \
                 bytes follow it: truncated file or wrong header",
                counts.join(" and ")
            ),
        ));
    }
    Ok(())
}

/// A parser error as a load error: truncation said as such, whitespace folded, and the line
/// kept where lines mean something (the header, ASCII data).
fn ply_error(path: &Path, e: &ParseError, lines: bool) -> LoadError {
    let text = e.to_string();
    let text = match e.line() {
        Some(l) => text
            .strip_prefix(&format!("Line {l}: "))
            .unwrap_or(&text)
            .to_string(),
        None => text,
    };
    let mut text = text.split_whitespace().collect::<Vec<_>>().join(" ");
    // The header grammar's own error is a debug dump of the parser's state: the line that
    // failed, quoted before it, says enough.
    if let Some(i) = text.find(" Error: ParseError {") {
        text.truncate(i);
    }
    let what = if e.kind() == std::io::ErrorKind::UnexpectedEof {
        "truncated PLY"
    } else {
        "malformed PLY"
    };
    LoadError::Parse {
        path: path.to_path_buf(),
        line: e.line().filter(|_| lines),
        column: None,
        message: format!("{what}: {text}"),
    }
}

/// Forwards every scalar setter of [`PropertyAccess`] to `self.set(name, value as f64)`.
macro_rules! scalar_setters {
    () => {
        fn set_char(&mut self, name: &str, v: i8) -> PropertyAccessResult {
            self.set(name, v as f64)
        }
        fn set_uchar(&mut self, name: &str, v: u8) -> PropertyAccessResult {
            self.set(name, v as f64)
        }
        fn set_short(&mut self, name: &str, v: i16) -> PropertyAccessResult {
            self.set(name, v as f64)
        }
        fn set_ushort(&mut self, name: &str, v: u16) -> PropertyAccessResult {
            self.set(name, v as f64)
        }
        fn set_int(&mut self, name: &str, v: i32) -> PropertyAccessResult {
            self.set(name, v as f64)
        }
        fn set_uint(&mut self, name: &str, v: u32) -> PropertyAccessResult {
            self.set(name, v as f64)
        }
        fn set_float(&mut self, name: &str, v: f32) -> PropertyAccessResult {
            self.set(name, v as f64)
        }
        fn set_double(&mut self, name: &str, v: f64) -> PropertyAccessResult {
            self.set(name, v)
        }
    };
}

/// The properties of a vertex this module reads (48 bytes, not a map of names).
#[derive(Clone, Copy, Default)]
struct RawVertex {
    position: [f32; 3],
    color: [f32; 3],
    emission: [f32; 3],
    radiosity: [f32; 3],
}

/// The slot of a colour or emission property, which vertices and faces both carry.
fn shading_slot<'a>(
    name: &str,
    color: &'a mut [f32; 3],
    emission: &'a mut [f32; 3],
) -> Option<&'a mut f32> {
    Some(match name {
        "red" => &mut color[0],
        "green" => &mut color[1],
        "blue" => &mut color[2],
        "emission_r" => &mut emission[0],
        "emission_g" => &mut emission[1],
        "emission_b" => &mut emission[2],
        _ => return None,
    })
}

/// Stores `value` in `slot`, if the property is one that is read.
fn store(slot: Option<&mut f32>, value: f64) -> PropertyAccessResult {
    match slot {
        Some(slot) => {
            *slot = value as f32;
            PropertyAccessResult::Set
        }
        None => PropertyAccessResult::Ignored,
    }
}

impl RawVertex {
    fn set(&mut self, name: &str, value: f64) -> PropertyAccessResult {
        let slot = match name {
            "x" => Some(&mut self.position[0]),
            "y" => Some(&mut self.position[1]),
            "z" => Some(&mut self.position[2]),
            "radiosity_r" => Some(&mut self.radiosity[0]),
            "radiosity_g" => Some(&mut self.radiosity[1]),
            "radiosity_b" => Some(&mut self.radiosity[2]),
            _ => shading_slot(name, &mut self.color, &mut self.emission),
        };
        store(slot, value)
    }
}

impl PropertyAccess for RawVertex {
    fn new() -> Self {
        Self::default()
    }
    scalar_setters!();
}

/// The properties of a face this module reads.
#[derive(Default)]
struct RawFace {
    indices: Vec<u32>,
    /// The first index that is negative or beyond u32, if any.
    bad_index: Option<i64>,
    color: [f32; 3],
    emission: [f32; 3],
}

impl RawFace {
    fn set(&mut self, name: &str, value: f64) -> PropertyAccessResult {
        store(
            shading_slot(name, &mut self.color, &mut self.emission),
            value,
        )
    }

    fn set_indices<T: Into<i64>>(&mut self, name: &str, values: Vec<T>) -> PropertyAccessResult {
        if name != "vertex_indices" && name != "vertex_index" {
            return PropertyAccessResult::Ignored;
        }
        self.indices = values
            .into_iter()
            .map(|v| {
                let v = v.into();
                u32::try_from(v).unwrap_or_else(|_| {
                    self.bad_index.get_or_insert(v);
                    u32::MAX
                })
            })
            .collect();
        PropertyAccessResult::Set
    }

    /// Checks the indices of face number `f` against `vertices`.
    fn check(&self, f: usize, vertices: usize) -> Result<(), String> {
        let out_of_range = |i: i64| {
            format!("face {f}: vertex index {i} out of range (the file has {vertices} vertices)")
        };
        if let Some(i) = self.bad_index {
            return Err(out_of_range(i));
        }
        if self.indices.len() < 3 {
            return Err(format!(
                "face {f}: {} vertex indices (need 3)",
                self.indices.len()
            ));
        }
        match self.indices.iter().find(|&&i| i as usize >= vertices) {
            Some(&i) => Err(out_of_range(i as i64)),
            None => Ok(()),
        }
    }
}

impl PropertyAccess for RawFace {
    fn new() -> Self {
        Self::default()
    }
    scalar_setters!();
    fn set_list_char(&mut self, name: &str, v: Vec<i8>) -> PropertyAccessResult {
        self.set_indices(name, v)
    }
    fn set_list_uchar(&mut self, name: &str, v: Vec<u8>) -> PropertyAccessResult {
        self.set_indices(name, v)
    }
    fn set_list_short(&mut self, name: &str, v: Vec<i16>) -> PropertyAccessResult {
        self.set_indices(name, v)
    }
    fn set_list_ushort(&mut self, name: &str, v: Vec<u16>) -> PropertyAccessResult {
        self.set_indices(name, v)
    }
    fn set_list_int(&mut self, name: &str, v: Vec<i32>) -> PropertyAccessResult {
        self.set_indices(name, v)
    }
    fn set_list_uint(&mut self, name: &str, v: Vec<u32>) -> PropertyAccessResult {
        self.set_indices(name, v)
    }
}

/// An element this module does not read: every property is passed over.
struct Skip;

impl PropertyAccess for Skip {
    fn new() -> Self {
        Skip
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let mesh = LitMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            normals: vec![Vec3::Z; 3],
            radiosity: vec![[1.0, 2.0, 3.0], [0.5, 0.25, 0.125], [4.0, 5.0, 6.0]],
            triangles: vec![[0, 1, 2]],
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.ply");
        write_ply(&path, &mesh, &[[1, 2, 3]; 3]).unwrap();
        let back = read_ply(&path).unwrap();
        assert_eq!(back.positions, mesh.positions);
        assert_eq!(back.radiosity, mesh.radiosity);
        assert_eq!(back.triangles, mesh.triangles);
        assert!((back.normals[0] - Vec3::Z).length() < 1e-6);
    }
}
