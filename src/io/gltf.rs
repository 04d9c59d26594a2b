//! glTF 2.0 scenes in (`.gltf` with its buffers and images, or binary `.glb`) and lit meshes
//! out (`.glb`).
//!
//! **Reading** ([`load_gltf`]). The default scene (else the first) is walked from its root
//! nodes; node transforms (a matrix, or translation * rotation * scale) are composed down the
//! hierarchy, and every triangle of every primitive becomes a polygon of the scene in world
//! space. Strips and fans are split into triangles; points and lines are skipped with a
//! warning. glTF is in metres, +Y up, with counter-clockwise front faces, as this crate is; a
//! node whose world transform mirrors (negative determinant) has its triangles reversed, as
//! the specification asks. Materials are read as ideal diffuse:
//!
//! - reflectance `rho = baseColorFactor.rgb * mean(baseColorTexture)`, the mean taken over
//!   the texels in linear RGB (the texture is sRGB-encoded and is decoded first);
//!   metallic, roughness and vertex colours are ignored;
//! - emitted radiance `Le = emissiveFactor * KHR_materials_emissive_strength` (strength 1
//!   when absent), times the linear mean of the emissive texture if there is one, in
//!   W/(m^2 sr), so the emitted exitance is `E = pi * Le`;
//! - `doubleSided` adds each triangle a second time, reversed: two back-to-back faces, each
//!   reflecting and emitting on its own side;
//! - a primitive without a material gets grey reflectance 0.5, as OBJ input does; unnamed
//!   materials are called `material_<index>`.
//!
//! Each node with a mesh is its own group, named after the node (else its mesh), so surfaces
//! never merge across objects. The first perspective camera met in the walk becomes the
//! scene's camera: eye at the node's origin, looking down the node's -Z with its +Y up,
//! `yfov` as the vertical field of view, 512 pixels high and as wide as `aspectRatio` asks.
//! Malformed input (a truncated file, invalid JSON, accessors outside their buffers, indices
//! out of range, non-finite positions) is an error naming the file and, where it applies, the
//! mesh and primitive.
//!
//! **Writing** ([`write_lit_glb`]): one triangle mesh with per-vertex `POSITION`, `NORMAL`,
//! `COLOR_0` and `_RADIOSITY`, `UNSIGNED_INT` indices and one `KHR_materials_unlit`
//! material, so that viewers show the computed light as it is. `_RADIOSITY` holds the
//! radiosity B (W/m^2, linear RGB); `COLOR_0` the display colour as linear floats, the tone
//! mapping of the PLY export's `red green blue` before its sRGB encoding (glTF colours are
//! linear; viewers encode them for display).

use super::{Files, LoadError};
use crate::reconstruct::LitMesh;
use crate::render::camera::MAX_DIMENSION;
use crate::render::{tonemap, Camera};
use crate::scene::{Material, MaterialId, Scene, SceneBuilder};
use ::gltf::accessor::{DataType, Dimensions};
use ::gltf::mesh::{Mode, Semantic};
use ::gltf::{Accessor, Document, Node};
use glam::{Mat4, Vec3};
use std::borrow::Cow;
use std::collections::HashMap;
use std::path::Path;

/// Height in pixels of a camera read from a file; the width follows its aspect ratio.
pub const CAMERA_HEIGHT: u32 = 512;

/// Grey reflectance of primitives without a material (as for OBJ groups without one).
const DEFAULT_REFLECTANCE: f32 = 0.5;

/// Reads a glTF file (`.gltf` with the buffers and images it names, or `.glb`) into a scene.
pub fn load_gltf(path: &Path) -> Result<Scene, LoadError> {
    read_gltf(path)?.build().map_err(|source| LoadError::Scene {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads a glTF file into a scene builder, not yet validated: for callers that add to the
/// scene before building it.
pub fn read_gltf(path: &Path) -> Result<SceneBuilder, LoadError> {
    let bytes = std::fs::read(path).map_err(|e| LoadError::io(path, e))?;
    let name = super::file_stem(path);
    parse(path, &bytes, &super::folder(path), &name, Files::Disk)
}

/// Parses glTF JSON or binary glTF bytes into a scene, as [`load_gltf`] reads a file, with
/// no external files: buffers and images are the binary chunk or data URIs, and a URI that
/// names a file is an error. `path` names the input in errors and the scene.
pub fn parse_bytes(path: &Path, bytes: &[u8]) -> Result<Scene, LoadError> {
    let name = super::file_stem(path);
    parse(
        path,
        bytes,
        &super::folder(path),
        &name,
        Files::Memory(&|_| None),
    )?
    .build()
    .map_err(|source| LoadError::Scene {
        path: path.to_path_buf(),
        source,
    })
}

/// Parses glTF or GLB bytes whose relative URIs are resolved in `base` and read from
/// `files`; `path` names the input in errors.
pub(crate) fn parse(
    path: &Path,
    bytes: &[u8],
    base: &Path,
    name: &str,
    files: Files,
) -> Result<SceneBuilder, LoadError> {
    let bad = |message: String| LoadError::parse(path, None, &message);
    let named_glb = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("glb"));
    if named_glb && !bytes.starts_with(b"glTF") {
        return Err(bad(
            "not binary glTF: the file does not begin with 'glTF'".into()
        ));
    }
    let (json, blob) = split_glb(bytes).map_err(bad)?;
    let root = parse_json(path, json, bytes.starts_with(b"glTF"))?;
    check_attribute_accessors(&root).map_err(&bad)?;
    check_images(&root).map_err(&bad)?;
    let document = Document::from_json(root).map_err(|e| bad(e.to_string()))?;
    let buffers = load_buffers(path, base, &document, blob, files)?;
    let mut reader = Reader {
        path,
        base,
        files,
        buffers: &buffers,
        builder: SceneBuilder::new(name),
        materials: HashMap::new(),
        default_material: None,
        texture_means: HashMap::new(),
        groups: HashMap::new(),
        has_camera: false,
    };
    reader.walk(&document)?;
    Ok(reader.builder)
}

/// Splits a binary glTF into its JSON and BIN chunks; anything else is taken as JSON text.
fn split_glb(bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>), String> {
    if !bytes.starts_with(b"glTF") {
        return Ok((bytes, None));
    }
    let word = |at: usize| -> Option<u32> {
        let b = bytes.get(at..at.checked_add(4)?)?;
        Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    let (Some(version), Some(length)) = (word(4), word(8)) else {
        return Err("truncated binary glTF: the 12-byte header is incomplete".into());
    };
    if version != 2 {
        return Err(format!(
            "binary glTF version {version} (only version 2 is supported)"
        ));
    }
    let length = length as usize;
    if length > bytes.len() {
        return Err(format!(
            "truncated binary glTF: the header gives {length} bytes, the file has {}",
            bytes.len()
        ));
    }
    let (mut json, mut bin) = (None, None);
    let (mut at, mut chunk) = (12usize, 0);
    while at < length {
        let chunk_length = match word(at) {
            Some(l) if at + 8 <= length => l,
            _ => {
                return Err(format!(
                    "truncated binary glTF: chunk {chunk} at byte {at} has no complete header"
                ))
            }
        };
        let start = at + 8;
        let end = start
            .checked_add(chunk_length as usize)
            .filter(|&end| end <= length)
            .ok_or_else(|| {
                format!(
                    "truncated binary glTF: chunk {chunk} at byte {at} claims {chunk_length} \
                     bytes, {} remain",
                    length.saturating_sub(start)
                )
            })?;
        let data = &bytes[start..end];
        match (&bytes[at + 4..at + 8], chunk) {
            (b"JSON", 0) => json = Some(data),
            (b"BIN\0", 1) => bin = Some(data),
            (_, 0) => return Err("binary glTF whose first chunk is not JSON".into()),
            (b"JSON" | b"BIN\0", _) => {
                return Err(format!("binary glTF with a misplaced chunk at byte {at}"))
            }
            // Unknown chunk types are skipped, as the specification asks.
            _ => {}
        }
        at = end;
        chunk += 1;
    }
    json.map(|j| (j, bin))
        .ok_or_else(|| "binary glTF without a JSON chunk".into())
}

/// Deserializes the JSON document, with the line and column of a syntax error.
fn parse_json(path: &Path, json: &[u8], binary: bool) -> Result<::gltf::json::Root, LoadError> {
    ::gltf::json::deserialize::from_slice(json).map_err(|e| {
        let text = e.to_string();
        // serde_json ends its message with " at line L column C"; keep that in the location.
        let (line, column, message) = match text.rfind(" at line ") {
            Some(i) if e.line() > 0 => (Some(e.line()), Some(e.column()), &text[..i]),
            _ => (None, None, text.as_str()),
        };
        let what = if binary {
            "invalid JSON chunk"
        } else {
            "invalid glTF JSON"
        };
        LoadError::parse_at(path, line, column, &format!("{what}: {message}"))
    })
}

/// Checks that primitives' attributes name existing accessors before the `gltf` crate's
/// validation, which looks up the POSITION accessor without checking.
fn check_attribute_accessors(root: &::gltf::json::Root) -> Result<(), String> {
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            for (semantic, accessor) in &primitive.attributes {
                if accessor.value() >= root.accessors.len() {
                    return Err(format!(
                        "mesh {m} primitive {p}: attribute {} names accessor {}, but the file \
                         has {} accessors",
                        semantic.to_string(),
                        accessor.value(),
                        root.accessors.len()
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Checks that every image says where its data is, once, and gives the MIME type of data in
/// a buffer view, as the specification asks: the `gltf` crate's image source assumes both
/// and panics otherwise.
fn check_images(root: &::gltf::json::Root) -> Result<(), String> {
    for (i, image) in root.images.iter().enumerate() {
        match (&image.uri, &image.buffer_view, &image.mime_type) {
            (Some(_), None, _) | (None, Some(_), Some(_)) => {}
            (None, Some(_), None) => {
                return Err(format!(
                    "image {i}: an image in a buffer view needs a mimeType"
                ))
            }
            _ => {
                return Err(format!(
                    "image {i} must have exactly one of uri and bufferView"
                ))
            }
        }
    }
    Ok(())
}

/// The data of every buffer: the GLB binary chunk, a data URI or a file next to the input.
fn load_buffers<'a>(
    path: &Path,
    base: &Path,
    document: &Document,
    blob: Option<&'a [u8]>,
    files: Files,
) -> Result<Vec<Cow<'a, [u8]>>, LoadError> {
    let mut buffers = Vec::new();
    for buffer in document.buffers() {
        let i = buffer.index();
        let what = format!("buffer {i}");
        let data = match buffer.source() {
            ::gltf::buffer::Source::Bin => Cow::Borrowed(blob.ok_or_else(|| {
                LoadError::parse(
                    path,
                    None,
                    &format!("{what} is the binary chunk, which the file lacks"),
                )
            })?),
            ::gltf::buffer::Source::Uri(uri) => {
                Cow::Owned(read_uri(path, base, uri, &what, files)?)
            }
        };
        if data.len() < buffer.length() {
            return Err(LoadError::parse(
                path,
                None,
                &format!(
                    "{what} has {} bytes, but its byteLength is {}",
                    data.len(),
                    buffer.length()
                ),
            ));
        }
        buffers.push(data);
    }
    Ok(buffers)
}

/// The bytes a URI names: a base64 `data:` URI, or a path relative to the input's folder.
fn read_uri(
    path: &Path,
    base: &Path,
    uri: &str,
    what: &str,
    files: Files,
) -> Result<Vec<u8>, LoadError> {
    let bad = |message: String| LoadError::parse(path, None, &format!("{what}: {message}"));
    if uri.starts_with("data:") {
        return ::gltf::buffer::Data::from_source(::gltf::buffer::Source::Uri(uri), None)
            .map(|d| d.0)
            .map_err(|e| bad(format!("data URI: {e}")));
    }
    if uri.contains(':') {
        return Err(bad(format!(
            "URI '{uri}' is neither a data URI nor a relative path"
        )));
    }
    let relative = percent_decode(uri)
        .ok_or_else(|| bad(format!("URI '{uri}' is not UTF-8 once percent-decoded")))?;
    let file = base.join(relative);
    files
        .read(&file)
        .map_err(|e| bad(format!("{} cannot be read: {e}", file.display())))
}

/// Decodes `%XX` escapes (a `%` not followed by two hex digits stays as it is).
fn percent_decode(uri: &str) -> Option<String> {
    let bytes = uri.as_bytes();
    let hex = |i: usize| bytes.get(i).and_then(|&b| (b as char).to_digit(16));
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        match (bytes[i], hex(i + 1), hex(i + 2)) {
            (b'%', Some(high), Some(low)) => {
                out.push((high * 16 + low) as u8);
                i += 3;
            }
            (b, _, _) => {
                out.push(b);
                i += 1;
            }
        }
    }
    String::from_utf8(out).ok()
}

/// The bytes of a buffer view, checked against its buffer.
fn view_bytes<'b>(
    view: &::gltf::buffer::View,
    buffers: &'b [Cow<'_, [u8]>],
) -> Result<&'b [u8], String> {
    let b = view.buffer().index();
    let buffer = buffers
        .get(b)
        .ok_or_else(|| format!("buffer view {} names missing buffer {b}", view.index()))?;
    view.offset()
        .checked_add(view.length())
        .and_then(|end| buffer.get(view.offset()..end))
        .ok_or_else(|| {
            format!(
                "buffer view {} (bytes {} + {}) lies outside buffer {b} ({} bytes)",
                view.index(),
                view.offset(),
                view.length(),
                buffer.len()
            )
        })
}

/// `count` elements of `size` bytes in a buffer view, bounds checked once.
struct Elements<'b> {
    bytes: &'b [u8],
    stride: usize,
    size: usize,
}

impl<'b> Elements<'b> {
    fn new(
        view: &::gltf::buffer::View,
        offset: usize,
        count: usize,
        size: usize,
        buffers: &'b [Cow<'_, [u8]>],
    ) -> Result<Self, String> {
        let bytes = view_bytes(view, buffers)?;
        let stride = view.stride().unwrap_or(size);
        if stride < size {
            return Err(format!(
                "buffer view {}: byteStride {stride} is smaller than an element ({size} bytes)",
                view.index()
            ));
        }
        if count == 0 {
            return Ok(Self {
                bytes: &[],
                stride,
                size,
            });
        }
        let needed = (count - 1)
            .checked_mul(stride)
            .and_then(|n| n.checked_add(size))
            .and_then(|n| n.checked_add(offset));
        match needed {
            Some(n) if n <= bytes.len() => Ok(Self {
                bytes: &bytes[offset..n],
                stride,
                size,
            }),
            _ => Err(format!(
                "{count} elements of {size} bytes from byte {offset} run past the end of \
                 buffer view {} ({} bytes)",
                view.index(),
                bytes.len()
            )),
        }
    }

    /// Element `i`; `i` below the count given to [`Elements::new`].
    fn get(&self, i: usize) -> &'b [u8] {
        let at = i * self.stride;
        &self.bytes[at..at + self.size]
    }
}

/// Every element of an accessor, decoded by `decode` from its `size` bytes, with sparse
/// substitutions applied.
fn read_elements<T: Copy + Default>(
    accessor: &Accessor,
    buffers: &[Cow<'_, [u8]>],
    size: usize,
    decode: impl Fn(&[u8]) -> T,
) -> Result<Vec<T>, String> {
    let count = accessor.count();
    // Check the bounds before allocating: the count is the file's word.
    let elements = match accessor.view() {
        Some(view) => Some(Elements::new(
            &view,
            accessor.offset(),
            count,
            size,
            buffers,
        )?),
        None => None,
    };
    let mut values = Vec::new();
    values.try_reserve_exact(count).map_err(|_| {
        format!(
            "accessor {}: {count} elements is too many",
            accessor.index()
        )
    })?;
    match elements {
        Some(elements) => values.extend((0..count).map(|i| decode(elements.get(i)))),
        // Without a buffer view the values start as zeros (sparse accessors).
        None => values.resize(count, T::default()),
    }
    if let Some(sparse) = accessor.sparse() {
        use ::gltf::accessor::sparse::IndexType;
        let n = sparse.count();
        let indices = sparse.indices();
        let index_size = match indices.index_type() {
            IndexType::U8 => 1,
            IndexType::U16 => 2,
            IndexType::U32 => 4,
        };
        let at = Elements::new(&indices.view(), indices.offset(), n, index_size, buffers)?;
        let substitutes = sparse.values();
        let new = Elements::new(&substitutes.view(), substitutes.offset(), n, size, buffers)?;
        for k in 0..n {
            let i = decode_index(at.get(k)) as usize;
            let slot = values.get_mut(i).ok_or_else(|| {
                format!(
                    "accessor {}: sparse index {i} out of range ({count} elements)",
                    accessor.index()
                )
            })?;
            *slot = decode(new.get(k));
        }
    }
    Ok(values)
}

/// A little-endian unsigned integer of 1, 2 or 4 bytes.
fn decode_index(b: &[u8]) -> u32 {
    match *b {
        [x] => x as u32,
        [x, y] => u16::from_le_bytes([x, y]) as u32,
        [x, y, z, w] => u32::from_le_bytes([x, y, z, w]),
        _ => 0,
    }
}

/// Reads a FLOAT VEC3 accessor.
fn read_vec3(accessor: &Accessor, buffers: &[Cow<'_, [u8]>]) -> Result<Vec<[f32; 3]>, String> {
    if accessor.data_type() != DataType::F32 || accessor.dimensions() != Dimensions::Vec3 {
        return Err(format!(
            "accessor {} is {:?} {:?}, expected FLOAT VEC3",
            accessor.index(),
            accessor.data_type(),
            accessor.dimensions()
        ));
    }
    let f = |b: &[u8], k: usize| f32::from_le_bytes([b[k], b[k + 1], b[k + 2], b[k + 3]]);
    read_elements(accessor, buffers, 12, |b| [f(b, 0), f(b, 4), f(b, 8)])
}

/// Reads an index accessor (UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT SCALAR).
fn read_indices(accessor: &Accessor, buffers: &[Cow<'_, [u8]>]) -> Result<Vec<u32>, String> {
    let size = match (accessor.data_type(), accessor.dimensions()) {
        (DataType::U8, Dimensions::Scalar) => 1,
        (DataType::U16, Dimensions::Scalar) => 2,
        (DataType::U32, Dimensions::Scalar) => 4,
        (t, d) => {
            return Err(format!(
                "accessor {} is {t:?} {d:?}, expected an unsigned integer SCALAR",
                accessor.index()
            ))
        }
    };
    read_elements(accessor, buffers, size, decode_index)
}

/// Triangles of a primitive as index triples, counter-clockwise seen from the front.
fn assemble(mode: Mode, indices: &[u32]) -> Result<Vec<[u32; 3]>, String> {
    let n = indices.len();
    Ok(match mode {
        Mode::Triangles => {
            if n % 3 != 0 {
                return Err(format!("{n} indices do not make whole triangles"));
            }
            indices
                .chunks_exact(3)
                .map(|t| [t[0], t[1], t[2]])
                .collect()
        }
        // Odd triangles of a strip run the other way: the specification's order keeps them
        // all front-facing.
        Mode::TriangleStrip => (0..n.saturating_sub(2))
            .map(|i| {
                let odd = i % 2;
                [indices[i], indices[i + 1 + odd], indices[i + 2 - odd]]
            })
            .collect(),
        Mode::TriangleFan => (1..n.saturating_sub(1))
            .map(|i| [indices[0], indices[i], indices[i + 1]])
            .collect(),
        Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip => Vec::new(),
    })
}

/// Mean of an image's texels in linear RGB: the sRGB-encoded texels are decoded first.
fn mean_linear_rgb(image: &::image::DynamicImage) -> [f32; 3] {
    let mut sum = [0.0f64; 3];
    let n = (image.width() as f64 * image.height() as f64).max(1.0);
    if image.color().bytes_per_pixel() / image.color().channel_count() == 1 {
        // 8-bit texels: decode through a table.
        let table: Vec<f64> = (0..=255u8)
            .map(|b| tonemap::srgb_decode(b as f32 / 255.0) as f64)
            .collect();
        for p in image.to_rgb8().pixels() {
            for c in 0..3 {
                sum[c] += table[p.0[c] as usize];
            }
        }
    } else {
        for p in image.to_rgb32f().pixels() {
            for c in 0..3 {
                sum[c] += tonemap::srgb_decode(p.0[c]) as f64;
            }
        }
    }
    sum.map(|s| (s / n) as f32)
}

/// State of the walk over a document's node tree.
struct Reader<'a> {
    path: &'a Path,
    base: &'a Path,
    files: Files<'a>,
    buffers: &'a [Cow<'a, [u8]>],
    builder: SceneBuilder,
    /// Scene material of each glTF material index.
    materials: HashMap<usize, MaterialId>,
    default_material: Option<MaterialId>,
    /// Linear mean of each glTF image index.
    texture_means: HashMap<usize, [f32; 3]>,
    /// Group names in use.
    groups: HashMap<String, usize>,
    has_camera: bool,
}

impl Reader<'_> {
    fn bad(&self, message: String) -> LoadError {
        LoadError::parse(self.path, None, &message)
    }

    /// Walks the default (else the first) scene depth first, composing transforms.
    fn walk(&mut self, document: &Document) -> Result<(), LoadError> {
        let scene = document
            .default_scene()
            .or_else(|| document.scenes().next())
            .ok_or_else(|| self.bad("the file has no scene".into()))?;
        let mut visited = vec![false; document.nodes().len()];
        let mut stack: Vec<(Node, Mat4)> = scene.nodes().map(|n| (n, Mat4::IDENTITY)).collect();
        stack.reverse();
        while let Some((node, parent)) = stack.pop() {
            let i = node.index();
            if std::mem::replace(&mut visited[i], true) {
                return Err(self.bad(format!(
                    "node {i} is reached twice: the node hierarchy must be a tree"
                )));
            }
            let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
            if let Some(mesh) = node.mesh() {
                self.add_mesh(&node, &mesh, &world)?;
            }
            if let Some(camera) = node.camera() {
                self.add_camera(&node, &camera, &world)?;
            }
            let children: Vec<Node> = node.children().collect();
            stack.extend(children.into_iter().rev().map(|c| (c, world)));
        }
        Ok(())
    }

    /// A group name of its own for the node: its name, else its mesh's, made unique.
    fn group_name(&mut self, node: &Node, mesh: &::gltf::Mesh) -> String {
        let name = node
            .name()
            .or(mesh.name())
            .map_or_else(|| format!("node_{}", node.index()), str::to_string);
        let unique = if self.groups.contains_key(&name) {
            format!("{name}#{}", node.index())
        } else {
            name
        };
        self.groups.insert(unique.clone(), node.index());
        unique
    }

    fn add_mesh(
        &mut self,
        node: &Node,
        mesh: &::gltf::Mesh,
        world: &Mat4,
    ) -> Result<(), LoadError> {
        let group = self.group_name(node, mesh);
        let mirrored = world.determinant() < 0.0;
        let mesh_name = mesh.name().map_or_else(
            || format!("mesh {}", mesh.index()),
            |n| format!("mesh '{n}'"),
        );
        for primitive in mesh.primitives() {
            let at = format!("{mesh_name} primitive {}", primitive.index());
            let bad = |message: String| self.bad(format!("{at}: {message}"));
            let mode = primitive.mode();
            if matches!(
                mode,
                Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip
            ) {
                tracing::warn!(
                    "{}: {at}: {mode:?} ignored (only triangles make surfaces)",
                    self.path.display()
                );
                continue;
            }
            let accessor = primitive
                .get(&Semantic::Positions)
                .ok_or_else(|| bad("no POSITION attribute".into()))?;
            let positions =
                read_vec3(&accessor, self.buffers).map_err(|m| bad(format!("POSITION: {m}")))?;
            if let Some((i, p)) = positions
                .iter()
                .enumerate()
                .find(|(_, p)| !p.iter().all(|x| x.is_finite()))
            {
                return Err(bad(format!("vertex {i} has a non-finite position {p:?}")));
            }
            let indices = match primitive.indices() {
                Some(a) => {
                    read_indices(&a, self.buffers).map_err(|m| bad(format!("indices: {m}")))?
                }
                None => (0..positions.len() as u32).collect(),
            };
            if let Some(&i) = indices.iter().find(|&&i| i as usize >= positions.len()) {
                return Err(bad(format!(
                    "index {i} out of range ({} vertices)",
                    positions.len()
                )));
            }
            let triangles = assemble(mode, &indices).map_err(&bad)?;
            let world_positions: Vec<Vec3> = positions
                .iter()
                .map(|&p| world.transform_point3(Vec3::from(p)))
                .collect();
            if let Some(p) = world_positions.iter().find(|p| !p.is_finite()) {
                return Err(bad(format!(
                    "the node transform gives a non-finite position {p}"
                )));
            }
            let material = primitive.material();
            let double_sided = material.double_sided();
            let id = self.material(&material, &group)?;
            for t in triangles {
                let [a, b, c] = t.map(|i| world_positions[i as usize]);
                // A mirroring transform turns counter-clockwise into clockwise.
                let front = if mirrored { [a, c, b] } else { [a, b, c] };
                self.builder.face(&group, front.to_vec(), id);
                if double_sided {
                    self.builder
                        .face(&group, vec![front[0], front[2], front[1]], id);
                }
            }
        }
        Ok(())
    }

    /// The scene material of a glTF material, created on first use.
    fn material(
        &mut self,
        material: &::gltf::Material,
        group: &str,
    ) -> Result<MaterialId, LoadError> {
        let Some(index) = material.index() else {
            if let Some(id) = self.default_material {
                return Ok(id);
            }
            tracing::warn!(
                "{}: group '{group}' has a primitive without a material; using grey \
                 reflectance {DEFAULT_REFLECTANCE}",
                self.path.display()
            );
            let id = self.builder.material(Material {
                name: "default".into(),
                reflectance: [DEFAULT_REFLECTANCE; 3],
                emission: [0.0; 3],
            });
            self.default_material = Some(id);
            return Ok(id);
        };
        if let Some(&id) = self.materials.get(&index) {
            return Ok(id);
        }
        let name = material
            .name()
            .map_or_else(|| format!("material_{index}"), str::to_string);
        let pbr = material.pbr_metallic_roughness();
        let [r, g, b, _] = pbr.base_color_factor();
        let mut reflectance = [r, g, b];
        if let Some(info) = pbr.base_color_texture() {
            let mean = self.texture_mean(&info.texture(), &name)?;
            reflectance = [0, 1, 2].map(|c| reflectance[c] * mean[c]);
        }
        let strength = material.emissive_strength().unwrap_or(1.0);
        let mut emission = material.emissive_factor().map(|e| e * strength);
        if let Some(info) = material.emissive_texture() {
            let mean = self.texture_mean(&info.texture(), &name)?;
            emission = [0, 1, 2].map(|c| emission[c] * mean[c]);
        }
        let id = self.builder.material(Material {
            name,
            reflectance,
            emission,
        });
        self.materials.insert(index, id);
        Ok(id)
    }

    /// The linear mean of a texture's image, decoded once per image.
    fn texture_mean(
        &mut self,
        texture: &::gltf::Texture,
        material: &str,
    ) -> Result<[f32; 3], LoadError> {
        let image = texture.source();
        let i = image.index();
        if let Some(&mean) = self.texture_means.get(&i) {
            return Ok(mean);
        }
        let what = format!("material '{material}': image {i}");
        let bytes: Cow<[u8]> = match image.source() {
            ::gltf::image::Source::View { view, .. } => Cow::Borrowed(
                view_bytes(&view, self.buffers).map_err(|m| self.bad(format!("{what}: {m}")))?,
            ),
            ::gltf::image::Source::Uri { uri, .. } => {
                Cow::Owned(read_uri(self.path, self.base, uri, &what, self.files)?)
            }
        };
        let decoded =
            ::image::load_from_memory(&bytes).map_err(|e| self.bad(format!("{what}: {e}")))?;
        let mean = mean_linear_rgb(&decoded);
        self.texture_means.insert(i, mean);
        Ok(mean)
    }

    /// Takes the first perspective camera as the scene's camera.
    fn add_camera(
        &mut self,
        node: &Node,
        camera: &::gltf::Camera,
        world: &Mat4,
    ) -> Result<(), LoadError> {
        let ::gltf::camera::Projection::Perspective(perspective) = camera.projection() else {
            tracing::info!(
                "{}: orthographic camera of node {} ignored (only pinhole cameras)",
                self.path.display(),
                node.index()
            );
            return Ok(());
        };
        if self.has_camera {
            return Ok(());
        }
        let eye = world.transform_point3(Vec3::ZERO);
        let forward = world.transform_vector3(Vec3::NEG_Z).normalize_or_zero();
        let up = world.transform_vector3(Vec3::Y);
        let height = CAMERA_HEIGHT;
        let width = match perspective.aspect_ratio() {
            Some(a) if a.is_finite() && a > 0.0 => {
                ((a * height as f32).round() as u32).clamp(1, MAX_DIMENSION)
            }
            _ => height,
        };
        let name = camera
            .name()
            .map_or_else(|| format!("{}", camera.index()), |n| format!("'{n}'"));
        let camera = Camera::new(
            eye,
            eye + forward,
            up,
            perspective.yfov().to_degrees(),
            width,
            height,
        )
        .map_err(|e| self.bad(format!("camera {name} (node {}): {e}", node.index())))?;
        self.builder.camera(camera);
        self.has_camera = true;
        Ok(())
    }
}

/// `componentType` of 32-bit floats.
const FLOAT: u32 = 5126;
/// `componentType` of 32-bit unsigned integers.
const UNSIGNED_INT: u32 = 5125;
/// Buffer view target of vertex attributes.
const ARRAY_BUFFER: u32 = 34962;
/// Buffer view target of indices.
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// Writes a lit mesh as binary glTF 2.0 (see the module doc); display colours are
/// tone-mapped from the radiance `B / pi` (`exposure`: linear factor, automatic when `None`,
/// as for images and the PLY export).
pub fn write_lit_glb(path: &Path, mesh: &LitMesh, exposure: Option<f32>) -> std::io::Result<()> {
    let glb = lit_glb(mesh, exposure)?;
    super::write_atomically(path, |out| std::io::Write::write_all(out, &glb))
}

/// The bytes [`write_lit_glb`] writes.
pub fn lit_glb(mesh: &LitMesh, exposure: Option<f32>) -> std::io::Result<Vec<u8>> {
    use serde_json::json;
    let invalid = |m: String| std::io::Error::new(std::io::ErrorKind::InvalidInput, m);
    let n = mesh.positions.len();
    if n == 0 || mesh.triangles.is_empty() {
        return Err(invalid(
            "the lit mesh is empty (glTF accessors need at least one element)".into(),
        ));
    }
    if mesh.normals.len() != n || mesh.radiosity.len() != n {
        return Err(invalid(format!(
            "the lit mesh has {n} positions, {} normals and {} radiosities",
            mesh.normals.len(),
            mesh.radiosity.len()
        )));
    }
    if let Some(t) = mesh
        .triangles
        .iter()
        .find(|t| t.iter().any(|&i| i as usize >= n))
    {
        return Err(invalid(format!(
            "triangle {t:?} indexes past the {n} vertices"
        )));
    }
    if let Some(p) = mesh.positions.iter().find(|p| !p.is_finite()) {
        return Err(invalid(format!("non-finite vertex position {p}")));
    }
    let k = super::vertex_exposure(mesh, exposure);
    let colors: Vec<[f32; 3]> = super::vertex_radiance(mesh)
        .iter()
        .map(|l| l.map(|x| tonemap::display_linear(x, k)))
        .collect();
    let positions: Vec<[f32; 3]> = mesh.positions.iter().map(|p| p.to_array()).collect();
    let normals: Vec<[f32; 3]> = mesh.normals.iter().map(|p| p.to_array()).collect();

    // One buffer view per attribute; every value is 4 bytes, so each view starts aligned.
    let mut bin: Vec<u8> = Vec::with_capacity(n * 48 + mesh.triangles.len() * 12);
    let mut views = Vec::new();
    let mut view = |bin: &mut Vec<u8>, words: &mut dyn Iterator<Item = [u8; 4]>, target| {
        let offset = bin.len();
        words.for_each(|w| bin.extend_from_slice(&w));
        views.push(json!({
            "buffer": 0, "byteOffset": offset, "byteLength": bin.len() - offset, "target": target,
        }));
        views.len() - 1
    };
    let floats = |v: &[[f32; 3]]| {
        v.iter()
            .flatten()
            .map(|x| x.to_le_bytes())
            .collect::<Vec<_>>()
    };
    let attributes = [&positions, &normals, &colors, &mesh.radiosity]
        .map(|v| view(&mut bin, &mut floats(v).into_iter(), ARRAY_BUFFER));
    let index_view = view(
        &mut bin,
        &mut mesh.triangles.iter().flatten().map(|i| i.to_le_bytes()),
        ELEMENT_ARRAY_BUFFER,
    );
    let (lo, hi) = positions.iter().fold(
        ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]),
        |(lo, hi), p| {
            (
                [0, 1, 2].map(|c| lo[c].min(p[c])),
                [0, 1, 2].map(|c| hi[c].max(p[c])),
            )
        },
    );
    let vec3 = |view: usize| json!({"bufferView": view, "componentType": FLOAT, "count": n, "type": "VEC3"});
    let mut position_accessor = vec3(attributes[0]);
    position_accessor["min"] = json!(lo);
    position_accessor["max"] = json!(hi);
    let document = json!({
        "asset": {
            "version": "2.0",
            "generator": concat!("radiosity ", env!("CARGO_PKG_VERSION")),
        },
        "extensionsUsed": ["KHR_materials_unlit"],
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "radiosity"}],
        "meshes": [{
            "name": "radiosity",
            "primitives": [{
                "attributes": {"POSITION": 0, "NORMAL": 1, "COLOR_0": 2, "_RADIOSITY": 3},
                "indices": 4,
                "material": 0,
                "mode": 4,
            }],
            "extras": {
                "_RADIOSITY": "radiosity B, W/m^2, linear RGB",
                "COLOR_0": "display colour: clamp(exposure * B / pi, 0, 1), linear RGB",
                "exposure": k,
            },
        }],
        "materials": [{
            "name": "radiosity",
            "pbrMetallicRoughness": {
                "baseColorFactor": [1.0, 1.0, 1.0, 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": 1.0,
            },
            "extensions": {"KHR_materials_unlit": {}},
        }],
        "accessors": [
            position_accessor,
            vec3(attributes[1]),
            vec3(attributes[2]),
            vec3(attributes[3]),
            {
                "bufferView": index_view,
                "componentType": UNSIGNED_INT,
                "count": 3 * mesh.triangles.len(),
                "type": "SCALAR",
            },
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}],
    });
    let mut json = serde_json::to_vec(&document).map_err(std::io::Error::other)?;
    glb(&mut json, &mut bin)
        .ok_or_else(|| invalid("the mesh is too large for binary glTF (4 GiB)".into()))
}

/// Frames a JSON document and a binary buffer as GLB: the JSON chunk padded with spaces, the
/// binary one with zeros, both to 4 bytes. `None` past the format's 4 GiB.
fn glb(json: &mut Vec<u8>, bin: &mut Vec<u8>) -> Option<Vec<u8>> {
    while json.len() % 4 != 0 {
        json.push(b' ');
    }
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let total = u32::try_from(12 + 8 + json.len() + 8 + bin.len()).ok()?;
    let mut out = Vec::with_capacity(total as usize);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&total.to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(bin);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{json, Value};

    fn base64(bytes: &[u8]) -> String {
        const ALPHABET: &[u8; 64] =
            b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        let mut out = String::new();
        for chunk in bytes.chunks(3) {
            let b = [0, 1, 2].map(|k| *chunk.get(k).unwrap_or(&0) as u32);
            let n = b[0] << 16 | b[1] << 8 | b[2];
            for k in 0..4 {
                if k <= chunk.len() {
                    out.push(ALPHABET[(n >> (18 - 6 * k)) as usize & 63] as char);
                } else {
                    out.push('=');
                }
            }
        }
        out
    }

    /// A glTF document being built: one buffer, with views and accessors appended.
    #[derive(Default)]
    struct Doc {
        buffer: Vec<u8>,
        views: Vec<Value>,
        accessors: Vec<Value>,
    }

    impl Doc {
        fn view(&mut self, bytes: &[u8]) -> usize {
            while self.buffer.len() % 4 != 0 {
                self.buffer.push(0);
            }
            let offset = self.buffer.len();
            self.buffer.extend_from_slice(bytes);
            self.views.push(json!({
                "buffer": 0, "byteOffset": offset, "byteLength": bytes.len(),
            }));
            self.views.len() - 1
        }

        fn accessor(&mut self, accessor: Value) -> usize {
            self.accessors.push(accessor);
            self.accessors.len() - 1
        }

        fn positions(&mut self, p: &[[f32; 3]]) -> usize {
            let bytes: Vec<u8> = p.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
            let view = self.view(&bytes);
            let lo = [0, 1, 2].map(|c| p.iter().map(|v| v[c]).fold(f32::INFINITY, f32::min));
            let hi = [0, 1, 2].map(|c| p.iter().map(|v| v[c]).fold(f32::NEG_INFINITY, f32::max));
            self.accessor(json!({
                "bufferView": view, "componentType": 5126, "count": p.len(), "type": "VEC3",
                "min": lo, "max": hi,
            }))
        }

        fn indices(&mut self, i: &[u16]) -> usize {
            let bytes: Vec<u8> = i.iter().flat_map(|x| x.to_le_bytes()).collect();
            let view = self.view(&bytes);
            self.accessor(json!({
                "bufferView": view, "componentType": 5123, "count": i.len(), "type": "SCALAR",
            }))
        }

        /// The file: `body` with the asset, the buffer (a data URI), views and accessors.
        fn finish(&self, mut body: Value) -> Vec<u8> {
            body["asset"] = json!({"version": "2.0"});
            body["buffers"] = json!([{
                "byteLength": self.buffer.len(),
                "uri": format!("data:application/octet-stream;base64,{}", base64(&self.buffer)),
            }]);
            body["bufferViews"] = json!(self.views);
            body["accessors"] = json!(self.accessors);
            serde_json::to_vec(&body).unwrap()
        }
    }

    const TRIANGLE: [[f32; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

    /// Mesh 0: the triangle `TRIANGLE` (facing +z) with material 0.
    fn triangle_mesh(doc: &mut Doc) -> Value {
        let p = doc.positions(&TRIANGLE);
        let i = doc.indices(&[0, 1, 2]);
        json!([{
            "name": "tri",
            "primitives": [{"attributes": {"POSITION": p}, "indices": i, "material": 0}],
        }])
    }

    fn lamp() -> Value {
        json!({"name": "lamp", "emissiveFactor": [1.0, 1.0, 1.0]})
    }

    /// One node holding the triangle mesh with `node`'s other properties.
    fn one_node(node: Value, material: Value) -> Vec<u8> {
        let mut doc = Doc::default();
        let meshes = triangle_mesh(&mut doc);
        let mut node = node;
        node["mesh"] = json!(0);
        doc.finish(json!({
            "scenes": [{"nodes": [0]}], "nodes": [node], "meshes": meshes,
            "materials": [material],
        }))
    }

    fn parse_bytes(bytes: &[u8]) -> Result<SceneBuilder, LoadError> {
        parse(Path::new("t.gltf"), bytes, Path::new("."), "t", Files::Disk)
    }

    fn load(bytes: &[u8]) -> Result<Scene, LoadError> {
        parse_bytes(bytes)?
            .build()
            .map_err(|source| LoadError::Scene {
                path: "t.gltf".into(),
                source,
            })
    }

    fn error(bytes: &[u8]) -> String {
        load(bytes).unwrap_err().to_string()
    }

    fn close(a: Vec3, b: [f32; 3]) -> bool {
        (a - Vec3::from(b)).length() < 1e-6
    }

    #[test]
    fn node_transforms_compose_down_the_hierarchy() {
        let mut doc = Doc::default();
        let meshes = triangle_mesh(&mut doc);
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let bytes = doc.finish(json!({
            "scene": 0,
            "scenes": [{"nodes": [0, 2]}],
            "nodes": [
                {"translation": [1.0, 2.0, 3.0], "children": [1]},
                // Scale by 2, then turn 90 degrees about +z.
                {"rotation": [0.0, 0.0, s, s], "scale": [2.0, 2.0, 2.0], "mesh": 0},
                // The same mesh again, placed by a column-major matrix: translation (10, 0, 0).
                {"matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 10, 0, 0, 1], "mesh": 0},
            ],
            "meshes": meshes,
            "materials": [lamp()],
        }));
        let scene = load(&bytes).unwrap();
        let expected = [
            [[1.0, 2.0, 3.0], [1.0, 4.0, 3.0], [-1.0, 2.0, 3.0]],
            [[10.0, 0.0, 0.0], [11.0, 0.0, 0.0], [10.0, 1.0, 0.0]],
        ];
        assert_eq!(scene.polygons.len(), 2);
        for (p, e) in scene.polygons.iter().zip(expected) {
            for (&a, b) in p.vertices.iter().zip(e) {
                assert!(close(a, b), "{a} vs {b:?}");
            }
            assert!(close(p.normal(), [0.0, 0.0, 1.0]), "{}", p.normal());
        }
        assert!((scene.polygons[0].area() - 2.0).abs() < 1e-6);
        // Two instances of one mesh are two groups, hence two surfaces.
        let names: Vec<&str> = scene.surfaces.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["tri", "tri#2"]);
    }

    #[test]
    fn sparse_accessors_substitute_values() {
        let mut doc = Doc::default();
        let p = doc.positions(&TRIANGLE);
        let at = doc.view(&[1u8, 0]);
        let new = doc.view(&[2.0f32, 0.0, 0.0].map(f32::to_le_bytes).concat());
        doc.accessors[p]["max"] = json!([2.0, 1.0, 0.0]);
        doc.accessors[p]["sparse"] = json!({
            "count": 1,
            "indices": {"bufferView": at, "componentType": 5121},
            "values": {"bufferView": new},
        });
        let bytes = doc.finish(json!({
            "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": p}, "material": 0}]}],
            "materials": [lamp()],
        }));
        let scene = load(&bytes).unwrap();
        let v = &scene.polygons[0].vertices;
        assert!(
            close(v[0], TRIANGLE[0]) && close(v[2], TRIANGLE[2]),
            "{v:?}"
        );
        assert!(close(v[1], [2.0, 0.0, 0.0]), "{v:?}");
    }

    #[test]
    fn mirroring_transforms_keep_the_front_side() {
        let scene = load(&one_node(json!({"scale": [-1.0, 1.0, 1.0]}), lamp())).unwrap();
        let p = &scene.polygons[0];
        // Mirrored in x, the triangle still faces +z: its winding was reversed.
        assert!(close(p.normal(), [0.0, 0.0, 1.0]), "{}", p.normal());
        assert!(p.vertices.iter().any(|&v| close(v, [-1.0, 0.0, 0.0])));
    }

    #[test]
    fn materials_read_base_colour_emission_and_strength() {
        let mut doc = Doc::default();
        let p = doc.positions(&TRIANGLE);
        let primitive = |m: Option<usize>| match m {
            Some(m) => json!({"attributes": {"POSITION": p}, "material": m}),
            None => json!({"attributes": {"POSITION": p}}),
        };
        let bytes = doc.finish(json!({
            "extensionsUsed": ["KHR_materials_emissive_strength"],
            "scenes": [{"nodes": [0]}],
            "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [primitive(Some(0)), primitive(Some(1)), primitive(None)]}],
            "materials": [
                {
                    "name": "lamp",
                    "pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.4, 0.6, 0.5]},
                    "emissiveFactor": [1.0, 0.5, 0.25],
                    "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4.0}},
                },
                {"emissiveFactor": [0.5, 0.5, 0.5]},
            ],
        }));
        let scene = load(&bytes).unwrap();
        let m = &scene.materials;
        assert_eq!(m.len(), 3);
        assert_eq!(m[0].name, "lamp");
        assert_eq!(m[0].reflectance, [0.2, 0.4, 0.6]);
        assert_eq!(m[0].emission, [4.0, 2.0, 1.0]);
        // glTF's default base colour is white; the strength defaults to 1.
        assert_eq!(m[1].name, "material_1");
        assert_eq!(m[1].reflectance, [1.0; 3]);
        assert_eq!(m[1].emission, [0.5; 3]);
        assert_eq!(m[2].reflectance, [DEFAULT_REFLECTANCE; 3]);
        assert_eq!(m[2].emission, [0.0; 3]);
        let used: Vec<u32> = scene.polygons.iter().map(|p| p.material).collect();
        assert_eq!(used, [0, 1, 2]);
    }

    #[test]
    fn double_sided_materials_give_back_to_back_faces() {
        let mut material = lamp();
        material["doubleSided"] = json!(true);
        let scene = load(&one_node(json!({}), material)).unwrap();
        assert_eq!(scene.polygons.len(), 2);
        let (a, b) = (&scene.polygons[0], &scene.polygons[1]);
        assert!(close(a.normal(), [0.0, 0.0, 1.0]) && close(b.normal(), [0.0, 0.0, -1.0]));
        assert_eq!(a.area(), b.area());
        assert_ne!(a.surface, b.surface);
        // A one-sided material gives one face.
        assert_eq!(
            load(&one_node(json!({}), lamp())).unwrap().polygons.len(),
            1
        );
    }

    #[test]
    fn texture_mean_is_taken_in_linear_rgb() {
        // Texels (sRGB bytes): red, green, blue and mid grey 128.
        let texels = vec![255, 0, 0, 0, 255, 0, 0, 0, 255, 128, 128, 128];
        let image = ::image::RgbImage::from_raw(2, 2, texels).unwrap();
        let mut png = Vec::new();
        image
            .write_to(
                &mut std::io::Cursor::new(&mut png),
                ::image::ImageFormat::Png,
            )
            .unwrap();
        let mut doc = Doc::default();
        let p = doc.positions(&TRIANGLE);
        let png_view = doc.view(&png);
        let primitive = |m: usize| json!({"attributes": {"POSITION": p}, "material": m});
        let textured = |texture: usize| {
            json!({
                "pbrMetallicRoughness": {
                    "baseColorFactor": [0.5, 1.0, 1.0, 1.0],
                    "baseColorTexture": {"index": texture},
                },
                "emissiveFactor": [2.0, 2.0, 2.0],
                "emissiveTexture": {"index": texture},
            })
        };
        let bytes = doc.finish(json!({
            "scenes": [{"nodes": [0]}],
            "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [primitive(0), primitive(1)]}],
            "materials": [textured(0), textured(1)],
            "textures": [{"source": 0}, {"source": 1}],
            "images": [
                {"uri": format!("data:image/png;base64,{}", base64(&png))},
                {"bufferView": png_view, "mimeType": "image/png"},
            ],
        }));
        let scene = load(&bytes).unwrap();
        // Per channel one texel of 1, two of 0 and sRGB 128 = 0.2158605 linear:
        // (1 + 0.2158605) / 4 = 0.3039651 (the mean of the encoded values would be 0.3755).
        let mean = 0.303_965_1;
        for m in &scene.materials {
            let r = m.reflectance;
            assert!((r[0] - 0.5 * mean).abs() < 1e-6, "{r:?}");
            assert!(
                (r[1] - mean).abs() < 1e-6 && (r[2] - mean).abs() < 1e-6,
                "{r:?}"
            );
            assert!(m.emission.iter().all(|e| (e - 2.0 * mean).abs() < 1e-6));
        }
    }

    #[test]
    fn strips_and_fans_become_front_facing_triangles_and_points_are_skipped() {
        let mut doc = Doc::default();
        let square = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
        ];
        let p = doc.positions(&square);
        let fan = doc.indices(&[0, 1, 3, 2]);
        let bytes = doc.finish(json!({
            "scenes": [{"nodes": [0]}],
            "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [
                {"attributes": {"POSITION": p}, "material": 0, "mode": 5},
                {"attributes": {"POSITION": p}, "material": 0, "mode": 6, "indices": fan},
                {"attributes": {"POSITION": p}, "material": 0, "mode": 0},
                {"attributes": {"POSITION": p}, "material": 0, "mode": 1},
            ]}],
            "materials": [lamp()],
        }));
        let scene = load(&bytes).unwrap();
        assert_eq!(scene.report.input_faces, 4);
        for polygon in &scene.polygons {
            assert!(close(polygon.normal(), [0.0, 0.0, 1.0]), "{polygon:?}");
        }
        assert!((scene.total_area() - 2.0).abs() < 1e-6);
    }

    #[test]
    fn the_first_perspective_camera_becomes_the_scene_camera() {
        let mut doc = Doc::default();
        let meshes = triangle_mesh(&mut doc);
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let bytes = doc.finish(json!({
            "scenes": [{"nodes": [0, 1, 2, 3]}],
            "nodes": [
                {"mesh": 0},
                {"camera": 0},
                // Turned 90 degrees about +y: it looks down -x.
                {"camera": 1, "translation": [0.0, 1.0, 5.0], "rotation": [0.0, s, 0.0, s]},
                {"camera": 2},
            ],
            "cameras": [
                {"type": "orthographic",
                 "orthographic": {"xmag": 1.0, "ymag": 1.0, "znear": 0.1, "zfar": 10.0}},
                {"type": "perspective",
                 "perspective": {"yfov": 0.8, "znear": 0.1, "aspectRatio": 1.5}},
                {"type": "perspective", "perspective": {"yfov": 0.5, "znear": 0.1}},
            ],
            "meshes": meshes,
            "materials": [lamp()],
        }));
        let camera = load(&bytes).unwrap().camera.unwrap();
        assert!(close(camera.eye, [0.0, 1.0, 5.0]), "{camera:?}");
        assert!(
            close(camera.target - camera.eye, [-1.0, 0.0, 0.0]),
            "{camera:?}"
        );
        assert!(close(camera.up, [0.0, 1.0, 0.0]), "{camera:?}");
        assert!((camera.vfov_deg - 45.836_624).abs() < 1e-4, "{camera:?}");
        assert_eq!((camera.width, camera.height), (768, 512));
        // Without an aspect ratio the image is square; without a camera there is none.
        let mut doc = Doc::default();
        let meshes = triangle_mesh(&mut doc);
        let bytes = doc.finish(json!({
            "scenes": [{"nodes": [0, 1]}],
            "nodes": [{"mesh": 0}, {"camera": 0}],
            "cameras": [{"type": "perspective", "perspective": {"yfov": 0.5, "znear": 0.1}}],
            "meshes": meshes,
            "materials": [lamp()],
        }));
        let camera = load(&bytes).unwrap().camera.unwrap();
        assert_eq!((camera.width, camera.height), (512, 512));
        assert!(
            close(camera.target - camera.eye, [0.0, 0.0, -1.0]),
            "{camera:?}"
        );
        let no_camera = one_node(json!({}), lamp());
        assert!(load(&no_camera).unwrap().camera.is_none());
    }

    #[test]
    fn malformed_files_are_errors_that_say_where() {
        let e = error(b"{\n  \"asset\": {\"version\": \"2.0\"},\n  \"scenes\": [}\n");
        assert!(
            e.starts_with("t.gltf:3:") && e.contains("invalid glTF JSON"),
            "{e}"
        );

        let e = error(b"{\"scenes\": []}");
        assert!(e.contains("asset"), "{e}");

        let bad_index = |indices: &[u16]| {
            let mut doc = Doc::default();
            let p = doc.positions(&TRIANGLE);
            let i = doc.indices(indices);
            doc.finish(json!({
                "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
                "meshes": [{"name": "tri",
                            "primitives": [{"attributes": {"POSITION": p}, "indices": i}]}],
            }))
        };
        let e = error(&bad_index(&[0, 1, 7]));
        assert!(
            e.contains("mesh 'tri' primitive 0: index 7 out of range (3 vertices)"),
            "{e}"
        );
        let e = error(&bad_index(&[0, 1]));
        assert!(e.contains("2 indices do not make whole triangles"), "{e}");

        let mut doc = Doc::default();
        let p = doc.positions(&[[0.0, 0.0, 0.0], [1.0, f32::NAN, 0.0], [0.0, 1.0, 0.0]]);
        let bytes = doc.finish(json!({
            "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": p}}]}],
        }));
        let e = error(&bytes);
        assert!(
            e.contains("mesh 0 primitive 0: vertex 1 has a non-finite position"),
            "{e}"
        );

        // An accessor that runs past its buffer view, one that does not exist, and indices
        // of the wrong type.
        let mut doc = Doc::default();
        let p = doc.positions(&TRIANGLE);
        doc.accessors[p]["count"] = json!(4);
        let floats = doc.accessor(json!({
            "bufferView": 0, "componentType": 5126, "count": 3, "type": "SCALAR",
        }));
        let body = |attributes: Value, indices: Option<usize>| {
            let mut primitive = json!({"attributes": attributes});
            if let Some(i) = indices {
                primitive["indices"] = json!(i);
            }
            json!({
                "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
                "meshes": [{"primitives": [primitive]}],
            })
        };
        let e = error(&doc.finish(body(json!({"POSITION": p}), None)));
        assert!(
            e.contains("POSITION") && e.contains("run past the end of buffer view 0"),
            "{e}"
        );
        let e = error(&doc.finish(body(json!({"POSITION": 99}), None)));
        assert!(e.contains("names accessor 99"), "{e}");
        doc.accessors[p]["count"] = json!(3);
        let e = error(&doc.finish(body(json!({"POSITION": p}), Some(floats))));
        assert!(
            e.contains("indices") && e.contains("unsigned integer"),
            "{e}"
        );

        let mut doc = Doc::default();
        let meshes = triangle_mesh(&mut doc);
        let cycle = doc.finish(json!({
            "scenes": [{"nodes": [0]}],
            "nodes": [{"children": [1]}, {"children": [0], "mesh": 0}],
            "meshes": meshes, "materials": [lamp()],
        }));
        assert!(error(&cycle).contains("reached twice"));

        let e = error(&one_node(
            json!({}),
            json!({"name": "hot", "pbrMetallicRoughness": {"baseColorFactor": [1.5, 0.5, 0.5, 1.0]},
                   "emissiveFactor": [1.0, 1.0, 1.0]}),
        ));
        assert!(e.contains("'hot'") && e.contains("outside [0, 1]"), "{e}");
    }

    #[test]
    fn missing_external_files_are_named() {
        let bytes = br#"{"asset": {"version": "2.0"}, "buffers": [{"byteLength": 4, "uri": "no%20such.bin"}]}"#;
        let e = error(bytes);
        assert!(
            e.starts_with("t.gltf: buffer 0: ./no such.bin cannot be read:"),
            "{e}"
        );
        let bytes =
            br#"{"asset": {"version": "2.0"}, "buffers": [{"byteLength": 4, "uri": "x%FF.bin"}]}"#;
        assert!(error(bytes).contains("not UTF-8"));
        let bytes = br#"{"asset": {"version": "2.0"}, "buffers": [{"byteLength": 4, "uri": "https://example.com/x.bin"}]}"#;
        assert!(error(bytes).contains("neither a data URI nor a relative path"));
    }

    fn small_lit_mesh() -> LitMesh {
        LitMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(0.0, 2.0, -1.0)],
            normals: vec![Vec3::Z; 3],
            radiosity: vec![[1.0, 2.0, 3.0], [0.5, 0.25, 0.125], [40.0, 50.0, 60.0]],
            triangles: vec![[0, 1, 2]],
        }
    }

    #[test]
    fn lit_glb_is_framed_and_padded_as_the_specification_asks() {
        let glb = lit_glb(&small_lit_mesh(), Some(0.5)).unwrap();
        let word = |at: usize| u32::from_le_bytes(glb[at..at + 4].try_into().unwrap()) as usize;
        assert_eq!(&glb[..4], b"glTF");
        assert_eq!((word(4), word(8)), (2, glb.len()));
        let json_length = word(12);
        assert_eq!(&glb[16..20], b"JSON");
        assert_eq!(json_length % 4, 0);
        let json = &glb[20..20 + json_length];
        let text = std::str::from_utf8(json).unwrap();
        assert!(text.trim_end().ends_with('}') && text.trim_end().len() > json_length - 4);
        let bin_at = 20 + json_length;
        assert_eq!(&glb[bin_at + 4..bin_at + 8], b"BIN\0");
        assert_eq!(word(bin_at) % 4, 0);
        assert_eq!(bin_at + 8 + word(bin_at), glb.len());
        let doc: Value = serde_json::from_str(text).unwrap();
        for view in doc["bufferViews"].as_array().unwrap() {
            assert_eq!(view["byteOffset"].as_u64().unwrap() % 4, 0, "{view}");
        }
        assert_eq!(doc["accessors"][0]["min"], json!([0.0, 0.0, -1.0]));
        assert_eq!(doc["accessors"][0]["max"], json!([1.0, 2.0, 0.0]));
        assert_eq!(doc["accessors"][4]["componentType"], json!(UNSIGNED_INT));
        // The gltf crate accepts it.
        ::gltf::Gltf::from_slice(&glb).unwrap();
        // An empty mesh has nothing to write.
        assert!(lit_glb(&LitMesh::default(), None).is_err());
    }

    #[test]
    fn truncated_and_foreign_glb_are_errors() {
        let glb = lit_glb(&small_lit_mesh(), None).unwrap();
        for cut in [6, 16, 30, glb.len() / 2, glb.len() - 1] {
            let e = error(&glb[..cut]);
            assert!(e.contains("truncated binary glTF"), "cut {cut}: {e}");
        }
        let e = parse(Path::new("t.glb"), b"{}", Path::new("."), "t", Files::Disk)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not binary glTF"), "{e}");
        let mut v1 = glb.clone();
        v1[4] = 1;
        assert!(error(&v1).contains("version 1"));
        // Whole, it reads (and lacks an emitter: it is a lit mesh, not a scene).
        let builder = parse_bytes(&glb).unwrap();
        assert!(matches!(
            builder.build(),
            Err(crate::scene::SceneError::NoEmitter)
        ));
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("a%20b%2Fc").as_deref(), Some("a b/c"));
        assert_eq!(percent_decode("100%").as_deref(), Some("100%"));
        assert_eq!(percent_decode("%e2%82%ac").as_deref(), Some("\u{20ac}"));
        assert_eq!(percent_decode("%FF"), None);
    }
}
