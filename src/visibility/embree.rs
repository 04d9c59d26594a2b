//! Embree backend: Intel Embree 3 or 4, opened at run time, with one triangle-mesh geometry
//! in a committed scene queried with `rtcOccluded1`.
//!
//! Embree casts shadow rays several times faster than the pure-Rust BVH, but it is a C++
//! library that many machines lack. Linking it would make it a condition of building and of
//! starting the binary; opening it at run time instead lets one build run everywhere, on
//! Embree where it is installed and on the BVH where it is not, and [`Library::name`] or
//! [`Unavailable`] says which and why.
//!
//! - **Finding it**: [`Setting`] says where to look, read from [`ENV_VAR`]
//!   (`RADIOSITY_EMBREE`): unset, the platform's names of Embree 4 and then 3 are tried
//!   (`libembree4.so.4`, `libembree4.so`, `libembree3.so.3`, `libembree3.so` on Linux) in
//!   the loader's search path; a path loads that file; `off` loads nothing. [`runtime`]
//!   looks once per process; [`load`] takes the setting as an argument.
//! - **The interface**: the dozen functions used are declared here by hand from the official
//!   headers (`embree3/rtcore_*.h`, `embree4/rtcore_*.h`), resolved once when the library is
//!   opened and kept as plain function pointers, so a query costs one indirect call, as a
//!   linked call through the PLT does. In what is used here the two versions differ only in
//!   `rtcOccluded1`: Embree 3 takes an intersect context before the ray, Embree 4 optional
//!   arguments after it; the device's version property says which one the library speaks.
//! - **One device per process**, made when the library is opened (Embree's advice: a device
//!   owns the thread pool) and never released; the library is never unloaded either, since
//!   its worker threads would outlive its code.
//! - **Both sides occlude**: Embree culls back faces only when the library itself is built
//!   with `EMBREE_BACKFACE_CULLING`, which Debian's (and Intel's release) builds are not; the
//!   device property is checked (with a warning) and the tests cast from both sides.
//! - **Watertight**: the scene is built with `RTC_SCENE_FLAG_ROBUST` (robust traversal, no
//!   accuracy-reducing shortcuts), Embree's documented cure for rays slipping through the
//!   edges between neighbouring triangles. Without it a test ray through the centre vertex of
//!   a triangle fan got through; with it none did. It costs about 20% of the throughput. (The
//!   input is a soup, three vertices per triangle, bit-identical where the caller's are.)
//! - **Packets**: `rtcOccluded4` was no faster than single rays for these incoherent
//!   segments, so queries go one ray at a time.
//! - **Threads**: Embree allows concurrent queries on a committed scene; each query brings
//!   its own ray (and, for Embree 3, its own context) on the stack, so nothing is shared
//!   between calls and no lock is taken.

use std::ffi::{c_char, c_int, c_uint, c_void, CStr, OsStr};
use std::path::PathBuf;
use std::ptr;
use std::sync::OnceLock;

use glam::Vec3;

use super::VisibilityError;

/// The environment variable [`Setting::from_env`] reads: a library file to load, `off` for
/// none, unset or empty for the default search.
pub const ENV_VAR: &str = "RADIOSITY_EMBREE";

/// The names the default search tries, in order: Embree 4 (the maintained series) before
/// 3, the versioned name that runtime packages install before the bare one of development
/// packages and unpacked releases.
#[cfg(not(any(windows, target_os = "macos")))]
const CANDIDATES: &[&str] = &[
    "libembree4.so.4",
    "libembree4.so",
    "libembree3.so.3",
    "libembree3.so",
];
/// The names the default search tries, in order (Homebrew's directory is not in the
/// loader's default path on Apple silicon).
#[cfg(target_os = "macos")]
const CANDIDATES: &[&str] = &[
    "libembree4.4.dylib",
    "libembree4.dylib",
    "libembree3.3.dylib",
    "libembree3.dylib",
    "/opt/homebrew/lib/libembree4.dylib",
    "/opt/homebrew/lib/libembree3.dylib",
];
/// The names the default search tries, in order.
#[cfg(windows)]
const CANDIDATES: &[&str] = &["embree4.dll", "embree3.dll"];

/// The segment end in the ray parameter: the largest `f32` below 1. Embree accepts hits at
/// `tnear < t <= tfar`, so this makes the tested segment `0 < t < 1`, open at both ends as in
/// the BVH backend.
const SEGMENT_END: f32 = 1.0 - f32::EPSILON / 2.0;

// Constants of the C enums used, the same in both versions' headers.
const DEVICE_PROPERTY_VERSION: c_int = 0;
const DEVICE_PROPERTY_BACKFACE_CULLING_ENABLED: c_int = 65;
const SCENE_FLAG_ROBUST: c_int = 1 << 2;
const GEOMETRY_TYPE_TRIANGLE: c_int = 0;
const BUFFER_TYPE_INDEX: c_int = 0;
const BUFFER_TYPE_VERTEX: c_int = 1;
const FORMAT_UINT3: c_int = 0x5003;
const FORMAT_FLOAT3: c_int = 0x9003;
const INVALID_GEOMETRY_ID: c_uint = c_uint::MAX;

/// `RTCDevice`, `RTCScene`, `RTCGeometry`: opaque handles.
type Handle = *mut c_void;

/// `RTCErrorFunction`: `void (*)(void* userPtr, enum RTCError code, const char* str)`.
type ErrorFunction = unsafe extern "C" fn(*mut c_void, c_int, *const c_char);

/// `struct RTCRay` (the same in both versions): one ray, 16-byte aligned as the headers'
/// `RTC_ALIGN(16)` requires. `rtcOccluded1` sets `tfar` to minus infinity on a hit.
#[repr(C, align(16))]
struct Ray {
    org: [f32; 3],
    tnear: f32,
    dir: [f32; 3],
    time: f32,
    tfar: f32,
    mask: c_uint,
    id: c_uint,
    flags: c_uint,
}

/// Embree 3's `struct RTCIntersectContext` as its release builds lay it out
/// (`RTC_MAX_INSTANCE_LEVEL_COUNT` 1 and `RTC_MIN_WIDTH` 0 in `rtcore_config.h`, as in
/// Intel's and Debian's packages): flags, filter function, instance id stack.
#[repr(C)]
struct IntersectContext3 {
    flags: c_int,
    filter: Option<unsafe extern "C" fn(*const c_void)>,
    inst_id: [c_uint; 1],
}

impl IntersectContext3 {
    /// What the header's inline `rtcInitIntersectContext` sets: incoherent rays
    /// (`RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT` = 0), no filter, no instance.
    #[inline]
    fn incoherent() -> IntersectContext3 {
        IntersectContext3 {
            flags: 0,
            filter: None,
            inst_id: [INVALID_GEOMETRY_ID],
        }
    }
}

/// `rtcOccluded1`, whose arguments changed between the versions.
#[derive(Clone, Copy)]
enum Occluded {
    /// Embree 3: `void rtcOccluded1(RTCScene, struct RTCIntersectContext*, struct RTCRay*)`.
    V3(unsafe extern "C" fn(Handle, *mut IntersectContext3, *mut Ray)),
    /// Embree 4, from its headers (`embree4/rtcore_scene.h`, 4.0 to 4.4):
    /// `void rtcOccluded1(RTCScene, struct RTCRay*, struct RTCOccludedArguments*)`. A null
    /// `args` makes the library use what `rtcInitOccludedArguments` sets (incoherent, every
    /// feature, no context, no filter), which spares us that struct, whose layout depends on
    /// the library's build options (`RTC_MIN_WIDTH`).
    V4(unsafe extern "C" fn(Handle, *mut Ray, *mut c_void)),
}

/// The functions used besides `rtcOccluded1`, with the signatures both versions' headers
/// give them (`ssize_t` is `isize`, C enums are `int`).
#[derive(Clone, Copy)]
struct Functions {
    new_device: unsafe extern "C" fn(*const c_char) -> Handle,
    release_device: unsafe extern "C" fn(Handle),
    get_device_error: unsafe extern "C" fn(Handle) -> c_int,
    set_device_error_function: unsafe extern "C" fn(Handle, Option<ErrorFunction>, *mut c_void),
    get_device_property: unsafe extern "C" fn(Handle, c_int) -> isize,
    new_scene: unsafe extern "C" fn(Handle) -> Handle,
    set_scene_flags: unsafe extern "C" fn(Handle, c_int),
    new_geometry: unsafe extern "C" fn(Handle, c_int) -> Handle,
    set_new_geometry_buffer:
        unsafe extern "C" fn(Handle, c_int, c_uint, c_int, usize, usize) -> *mut c_void,
    commit_geometry: unsafe extern "C" fn(Handle),
    attach_geometry: unsafe extern "C" fn(Handle, Handle) -> c_uint,
    release_geometry: unsafe extern "C" fn(Handle),
    commit_scene: unsafe extern "C" fn(Handle),
    release_scene: unsafe extern "C" fn(Handle),
}

impl Functions {
    /// Resolves every function in `library`.
    ///
    /// # Safety
    /// `library` must be an Embree 3 or 4 library, whose symbols have these signatures.
    unsafe fn resolve(library: &libloading::Library) -> Result<Functions, String> {
        Ok(Functions {
            new_device: symbol(library, "rtcNewDevice")?,
            release_device: symbol(library, "rtcReleaseDevice")?,
            get_device_error: symbol(library, "rtcGetDeviceError")?,
            set_device_error_function: symbol(library, "rtcSetDeviceErrorFunction")?,
            get_device_property: symbol(library, "rtcGetDeviceProperty")?,
            new_scene: symbol(library, "rtcNewScene")?,
            set_scene_flags: symbol(library, "rtcSetSceneFlags")?,
            new_geometry: symbol(library, "rtcNewGeometry")?,
            set_new_geometry_buffer: symbol(library, "rtcSetNewGeometryBuffer")?,
            commit_geometry: symbol(library, "rtcCommitGeometry")?,
            attach_geometry: symbol(library, "rtcAttachGeometry")?,
            release_geometry: symbol(library, "rtcReleaseGeometry")?,
            commit_scene: symbol(library, "rtcCommitScene")?,
            release_scene: symbol(library, "rtcReleaseScene")?,
        })
    }
}

/// The function `name` of `library` as a `T`.
///
/// # Safety
/// `T` must be the function pointer type of the symbol.
unsafe fn symbol<T: Copy>(library: &libloading::Library, name: &str) -> Result<T, String> {
    // SAFETY: the caller vouches for the type; the pointer stays valid because the
    // library is never unloaded (see `Library`).
    unsafe { library.get::<T>(name.as_bytes()) }
        .map(|symbol| *symbol)
        .map_err(|error| format!("it lacks {name} ({error})"))
}

/// Where to look for the Embree library.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Setting {
    /// Try the platform's library names for Embree 4, then 3, in the loader's search path.
    Search,
    /// Load this file (or name, searched as the loader does).
    File(PathBuf),
    /// Load nothing: the pure-Rust BVH answers.
    Off,
}

impl Setting {
    /// The setting [`ENV_VAR`] makes (see [`Setting::parse`]); [`Setting::Search`] when it
    /// is unset.
    pub fn from_env() -> Setting {
        std::env::var_os(ENV_VAR).map_or(Setting::Search, |value| Setting::parse(&value))
    }

    /// Reads a value of [`ENV_VAR`]: empty is [`Setting::Search`], `off` (any case)
    /// [`Setting::Off`], anything else a [`Setting::File`].
    pub fn parse(value: &OsStr) -> Setting {
        if value.is_empty() {
            Setting::Search
        } else if value.eq_ignore_ascii_case("off") {
            Setting::Off
        } else {
            Setting::File(PathBuf::from(value))
        }
    }
}

/// Why no Embree library is in use: what was searched or set and what went wrong.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{reason}")]
pub struct Unavailable {
    /// For people, e.g. `Embree not found (tried libembree4.so.4, ...)` or
    /// `RADIOSITY_EMBREE=off`.
    pub reason: String,
}

impl Unavailable {
    fn new(reason: String) -> Unavailable {
        Unavailable { reason }
    }
}

/// An opened Embree library and the device made with it, for the life of the process.
pub struct Library {
    functions: Functions,
    occluded: Occluded,
    device: Handle,
    version: String,
    file: String,
    culls_back_faces: bool,
    /// Keeps the function pointers valid. Never dropped: [`load`] leaks the `Library`.
    _library: libloading::Library,
}

// SAFETY: the device handle is only passed to Embree, whose API is thread-safe for a
// device (it creates scenes from any thread, and keeps its error codes per thread); the
// rest is plain data and function pointers.
unsafe impl Send for Library {}
// SAFETY: as for `Send`: no method mutates the struct, and Embree synchronises the device.
unsafe impl Sync for Library {}

impl Library {
    /// Embree's version as the device reports it, e.g. `3.13.5`.
    pub fn version(&self) -> &str {
        &self.version
    }

    /// The file loaded, as it was named: a search candidate or [`ENV_VAR`]'s value.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// For reports: `embree VERSION (FILE)`.
    pub fn name(&self) -> String {
        format!("embree {} ({})", self.version, self.file)
    }

    /// Whether this library was built to cull back faces, so that back sides would not
    /// occlude (Debian's and Intel's builds do not).
    pub fn culls_back_faces(&self) -> bool {
        self.culls_back_faces
    }
}

impl std::fmt::Debug for Library {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Library")
            .field("version", &self.version)
            .field("file", &self.file)
            .field("culls_back_faces", &self.culls_back_faces)
            .finish_non_exhaustive()
    }
}

/// The library [`ENV_VAR`] asks for, opened on the first call and kept for the process.
pub fn runtime() -> &'static Result<&'static Library, Unavailable> {
    static RUNTIME: OnceLock<Result<&'static Library, Unavailable>> = OnceLock::new();
    RUNTIME.get_or_init(|| {
        let setting = Setting::from_env();
        let outcome = load(&setting);
        match (&outcome, &setting) {
            (Ok(library), _) => tracing::debug!(library = library.name(), "loaded Embree"),
            // Someone named a file that does not work: worth more than a line in a report.
            (Err(why), Setting::File(_)) => tracing::warn!("Embree not loaded: {why}"),
            (Err(why), _) => tracing::debug!("Embree not loaded: {why}"),
        }
        outcome
    })
}

/// Opens the Embree library `setting` names and makes a device with it.
///
/// Each successful call opens the library and makes a device anew, and keeps both for the
/// life of the process (unloading a library whose worker threads may still run is not
/// safe): call it a few times, not per scene; [`runtime`] is the cached one.
pub fn load(setting: &Setting) -> Result<&'static Library, Unavailable> {
    match setting {
        Setting::Off => Err(Unavailable::new(format!("{ENV_VAR}=off"))),
        Setting::File(path) => {
            let file = path.display().to_string();
            open(path.as_os_str(), file.clone())
                .map_err(|error| Unavailable::new(format!("{ENV_VAR}={file}: {error}")))
        }
        Setting::Search => {
            // Missing names are expected; a library that is there but fails is news.
            let mut failures = Vec::new();
            for &name in CANDIDATES {
                match open(OsStr::new(name), name.to_owned()) {
                    Ok(library) => return Ok(library),
                    Err(Open::Missing(_)) => {}
                    Err(error) => failures.push(format!("{name}: {error}")),
                }
            }
            let tried = CANDIDATES.join(", ");
            Err(Unavailable::new(if failures.is_empty() {
                format!("Embree not found (tried {tried})")
            } else {
                format!("no usable Embree (tried {tried}): {}", failures.join("; "))
            }))
        }
    }
}

/// Why one file did not give a usable library.
#[derive(Debug, thiserror::Error)]
enum Open {
    /// The loader found no such file.
    #[error("{0}")]
    Missing(String),
    /// The loader found it but could not load it (a missing dependency, another
    /// architecture).
    #[error("{0}")]
    Unloadable(String),
    /// It loaded but is not a working Embree 3 or 4.
    #[error("{0}")]
    Unusable(String),
}

/// Opens `name` (shown as `file`), resolves the functions and makes a device.
fn open(name: &OsStr, file: String) -> Result<&'static Library, Open> {
    // SAFETY: loading runs the library's initialisers; the names are Embree's, or the one
    // the user set.
    let library = unsafe { libloading::Library::new(name) }.map_err(|error| {
        let message = error.to_string();
        let lower = message.to_ascii_lowercase();
        // The loaders' words for a file that is not there (glibc, macOS, Windows).
        if [
            "no such file",
            "not found",
            "could not be found",
            "os error 126",
        ]
        .iter()
        .any(|words| lower.contains(words))
        {
            Open::Missing(message)
        } else {
            Open::Unloadable(message)
        }
    })?;
    // SAFETY: a library exporting Embree's function names has Embree's signatures.
    let functions = unsafe { Functions::resolve(&library) }.map_err(Open::Unusable)?;

    // SAFETY: a null configuration string asks for the defaults.
    let device = preserving_float_mode(|| unsafe { (functions.new_device)(ptr::null()) });
    if device.is_null() {
        // SAFETY: a null device asks for the error of the last failed device creation.
        let code = unsafe { (functions.get_device_error)(ptr::null_mut()) };
        return Err(Open::Unusable(format!(
            "it could not make a device ({})",
            error_name(code)
        )));
    }
    // SAFETY: `device` is live; the function logs and touches no user data.
    unsafe { (functions.set_device_error_function)(device, Some(log_error), ptr::null_mut()) };

    // SAFETY: `device` is live; an unknown property reads 0 and sets an error.
    let property = |property| unsafe { (functions.get_device_property)(device, property) };
    let packed = property(DEVICE_PROPERTY_VERSION);
    let (major, minor, patch) = (packed / 10_000, packed / 100 % 100, packed % 100);
    let version = format!("{major}.{minor}.{patch}");
    // SAFETY: the version says which signature the library's `rtcOccluded1` has.
    let occluded = match major {
        3 => unsafe { symbol(&library, "rtcOccluded1") }.map(Occluded::V3),
        4 => unsafe { symbol(&library, "rtcOccluded1") }.map(Occluded::V4),
        _ => Err(format!(
            "it is Embree {version}; this program speaks the interface of Embree 3 and 4"
        )),
    };
    let occluded = match occluded {
        Ok(occluded) => occluded,
        Err(reason) => {
            // SAFETY: `device` is live and nothing else holds it.
            unsafe { (functions.release_device)(device) };
            return Err(Open::Unusable(reason));
        }
    };
    let culls_back_faces = property(DEVICE_PROPERTY_BACKFACE_CULLING_ENABLED) == 1;
    if culls_back_faces {
        // Such a library would let light through the back of every surface.
        tracing::warn!("{file} culls back faces: back sides will not occlude");
    }
    Ok(Box::leak(Box::new(Library {
        functions,
        occluded,
        device,
        version,
        file,
        culls_back_faces,
        _library: library,
    })))
}

/// Routes Embree's asynchronous errors to the log instead of raw stderr.
unsafe extern "C" fn log_error(_user: *mut c_void, code: c_int, message: *const c_char) {
    let message = if message.is_null() {
        String::new()
    } else {
        // SAFETY: Embree passes a NUL-terminated string that lives for the call.
        unsafe { CStr::from_ptr(message) }
            .to_string_lossy()
            .into_owned()
    };
    tracing::error!(code = %error_name(code), message, "embree error");
}

/// The name of an `RTCError` code.
fn error_name(code: c_int) -> String {
    let name = match code {
        0 => "RTC_ERROR_NONE",
        1 => "RTC_ERROR_UNKNOWN",
        2 => "RTC_ERROR_INVALID_ARGUMENT",
        3 => "RTC_ERROR_INVALID_OPERATION",
        4 => "RTC_ERROR_OUT_OF_MEMORY",
        5 => "RTC_ERROR_UNSUPPORTED_CPU",
        6 => "RTC_ERROR_CANCELLED",
        7 => "RTC_ERROR_LEVEL_ZERO_RAYTRACING_SUPPORT_MISSING",
        other => return format!("error code {other}"),
    };
    name.to_owned()
}

/// A committed Embree scene over the triangles.
pub(super) struct EmbreeScene {
    scene: Handle,
    /// Copied out of the [`Library`] so that a query reads nothing else.
    occluded: Occluded,
    release_scene: unsafe extern "C" fn(Handle),
}

// SAFETY: Embree allows `rtcOccluded1` on a committed scene from any number of threads at
// once, and the scene is never modified after `EmbreeScene::new`.
unsafe impl Send for EmbreeScene {}
// SAFETY: as for `Send`.
unsafe impl Sync for EmbreeScene {}

impl Drop for EmbreeScene {
    fn drop(&mut self) {
        // SAFETY: the scene is live and this is the only reference this program holds.
        unsafe { (self.release_scene)(self.scene) };
    }
}

/// Releases a geometry handle when it goes out of scope, on error paths too.
struct Geometry(Handle, unsafe extern "C" fn(Handle));

impl Drop for Geometry {
    fn drop(&mut self) {
        // SAFETY: the handle is live and ours; a scene it is attached to keeps its own.
        unsafe { (self.1)(self.0) };
    }
}

impl EmbreeScene {
    /// Builds the scene with `library`'s device. The triangles must be finite and at most
    /// `MAX_TRIANGLES` (checked by the caller).
    pub(super) fn new(
        library: &'static Library,
        triangles: &[[Vec3; 3]],
    ) -> Result<EmbreeScene, VisibilityError> {
        // A commit runs with flush-to-zero on; this thread's float results must not change.
        preserving_float_mode(|| EmbreeScene::build(library, triangles))
    }

    fn build(
        library: &'static Library,
        triangles: &[[Vec3; 3]],
    ) -> Result<EmbreeScene, VisibilityError> {
        let f = &library.functions;
        let device = library.device;
        // SAFETY: `device` lives for the process; error codes are this thread's.
        let error = |operation| embree_error(operation, unsafe { (f.get_device_error)(device) });

        // SAFETY (this block and below): every handle passed is live, made just before
        // from `device`, and the buffers are written within the sizes they were made with.
        let scene = unsafe { (f.new_scene)(device) };
        if scene.is_null() {
            return Err(error("create a scene"));
        }
        // Owned from here on, so that an early return releases it.
        let scene = EmbreeScene {
            scene,
            occluded: library.occluded,
            release_scene: f.release_scene,
        };
        // Watertight test and robust traversal: without it a ray through a vertex shared
        // by a fan of triangles slipped through in the tests; it costs about 20% throughput.
        unsafe { (f.set_scene_flags)(scene.scene, SCENE_FLAG_ROBUST) };
        // Embree rejects zero-sized buffers, so an empty scene just has no geometry.
        if !triangles.is_empty() {
            let count = triangles.len();
            let mesh = unsafe { (f.new_geometry)(device, GEOMETRY_TYPE_TRIANGLE) };
            if mesh.is_null() {
                return Err(error("create a triangle mesh"));
            }
            let mesh = Geometry(mesh, f.release_geometry);
            let buffer = |kind, format, items| unsafe {
                (f.set_new_geometry_buffer)(mesh.0, kind, 0, format, 12, items)
            };
            let vertices = buffer(BUFFER_TYPE_VERTEX, FORMAT_FLOAT3, 3 * count).cast::<[f32; 3]>();
            if vertices.is_null() {
                return Err(error("allocate the vertex buffer"));
            }
            // Embree's buffers are 16-byte aligned and hold `items` entries of 12 bytes.
            let vertices = unsafe { std::slice::from_raw_parts_mut(vertices, 3 * count) };
            for (slot, vertex) in vertices.iter_mut().zip(triangles.iter().flatten()) {
                *slot = vertex.to_array();
            }
            let indices = buffer(BUFFER_TYPE_INDEX, FORMAT_UINT3, count).cast::<[u32; 3]>();
            if indices.is_null() {
                return Err(error("allocate the index buffer"));
            }
            let indices = unsafe { std::slice::from_raw_parts_mut(indices, count) };
            // A soup: triangle i uses vertices 3i, 3i + 1, 3i + 2 (fits: count <= u32::MAX / 3).
            for (i, slot) in indices.iter_mut().enumerate() {
                let first = 3 * i as u32;
                *slot = [first, first + 1, first + 2];
            }
            unsafe { (f.commit_geometry)(mesh.0) };
            unsafe { (f.attach_geometry)(scene.scene, mesh.0) };
        }
        unsafe { (f.commit_scene)(scene.scene) };
        match unsafe { (f.get_device_error)(device) } {
            0 => Ok(scene),
            code => Err(embree_error("build the scene", code)),
        }
    }

    /// Whether any triangle is hit at `0 < t < 1` on `origin + t direction`.
    #[inline]
    pub(super) fn occluded(&self, origin: Vec3, direction: Vec3) -> bool {
        let mut ray = Ray {
            org: origin.to_array(),
            tnear: 0.0,
            dir: direction.to_array(),
            time: 0.0,
            tfar: SEGMENT_END,
            mask: c_uint::MAX,
            id: 0,
            flags: 0,
        };
        match self.occluded {
            Occluded::V3(occluded) => {
                // A fresh context per call: it is tiny, and sharing one would race.
                let mut context = IntersectContext3::incoherent();
                // SAFETY: the scene is committed and live; ray and context are valid and
                // exclusively ours for the call.
                unsafe { occluded(self.scene, &mut context, &mut ray) };
            }
            // SAFETY: as above; null arguments are allowed.
            Occluded::V4(occluded) => unsafe { occluded(self.scene, &mut ray, ptr::null_mut()) },
        }
        ray.tfar == f32::NEG_INFINITY
    }
}

fn embree_error(operation: &'static str, code: c_int) -> VisibilityError {
    VisibilityError::Embree {
        operation,
        code: error_name(code),
    }
}

/// Runs `f` and then restores this thread's SSE control register: Embree runs its work with
/// flush-to-zero and denormals-are-zero on (and bindings of it have switched them on for the
/// thread that made the device), which would silently change the float results of whatever
/// thread built the scene (and make them differ from the rayon workers that did not).
#[cfg(target_arch = "x86_64")]
fn preserving_float_mode<R>(f: impl FnOnce() -> R) -> R {
    let mut saved: u32 = 0;
    // SAFETY: `stmxcsr` stores the 32-bit MXCSR to the given, valid, writable address.
    unsafe {
        std::arch::asm!("stmxcsr [{}]", in(reg) &mut saved, options(nostack, preserves_flags));
    }
    let result = f();
    // SAFETY: `ldmxcsr` loads a value that `stmxcsr` produced on this thread, so every bit is
    // valid; it only changes floating-point modes back to what they were.
    unsafe {
        std::arch::asm!("ldmxcsr [{}]", in(reg) &saved, options(nostack, preserves_flags, readonly));
    }
    result
}

#[cfg(not(target_arch = "x86_64"))]
fn preserving_float_mode<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(test)]
mod tests {
    use super::super::{Backend, Visibility};
    use super::*;

    /// The process's library, or `None` after saying why these tests are skipped.
    fn library(test: &str) -> Option<&'static Library> {
        match runtime() {
            Ok(library) => Some(library),
            Err(why) => {
                println!("skipping {test}: {why}");
                None
            }
        }
    }

    #[test]
    fn embree_library_does_not_cull_back_faces() {
        let Some(library) = library("embree_library_does_not_cull_back_faces") else {
            return;
        };
        assert!(!library.culls_back_faces(), "both sides must occlude");
    }

    #[test]
    fn embree_reports_its_version_and_file() {
        let Some(library) = library("embree_reports_its_version_and_file") else {
            return;
        };
        let major = library.version().split('.').next();
        assert!(matches!(major, Some("3" | "4")), "{library:?}");
        let visibility = Visibility::new(&[], Backend::Embree).expect("build");
        assert_eq!(visibility.name(), library.name());
        assert!(visibility.name().contains(library.file()), "{visibility:?}");
        println!("Embree backend in use: {}", visibility.name());
    }

    #[test]
    fn opening_embree_and_building_a_scene_keep_denormals() {
        let Some(library) = library("opening_embree_and_building_a_scene_keep_denormals") else {
            return;
        };
        // Open it again on this thread: the process's device may have been made elsewhere.
        let again = load(&Setting::File(library.file().into())).expect("load again");
        let triangle = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let scene = EmbreeScene::new(again, &[triangle]).expect("build");
        assert!(scene.occluded(Vec3::new(0.2, 0.2, 1.0), Vec3::new(0.0, 0.0, -2.0)));
        // Flush-to-zero would turn this denormal quotient into 0.
        let tiny = std::hint::black_box(f32::MIN_POSITIVE) / std::hint::black_box(4.0);
        assert!(tiny > 0.0, "Embree switched this thread to flush-to-zero");
    }

    #[test]
    fn settings_read_from_the_variable() {
        assert_eq!(Setting::parse(OsStr::new("")), Setting::Search);
        assert_eq!(Setting::parse(OsStr::new("OFF")), Setting::Off);
        assert_eq!(
            Setting::parse(OsStr::new("/opt/embree/lib/libembree4.so")),
            Setting::File("/opt/embree/lib/libembree4.so".into())
        );
    }

    #[test]
    fn off_and_a_missing_file_say_why() {
        let off = load(&Setting::Off).expect_err("off");
        assert_eq!(off.reason, "RADIOSITY_EMBREE=off");
        let missing =
            load(&Setting::File("/nonexistent/libembree9.so".into())).expect_err("no such file");
        assert!(
            missing
                .reason
                .starts_with("RADIOSITY_EMBREE=/nonexistent/libembree9.so: "),
            "{missing}"
        );
    }

    #[test]
    fn a_library_that_is_not_embree_is_refused() {
        // The C library loads anywhere this test runs but exports no `rtcNewDevice`.
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        {
            let error = load(&Setting::File("libc.so.6".into())).expect_err("not Embree");
            assert!(error.reason.contains("lacks rtcNewDevice"), "{error}");
        }
    }
}
