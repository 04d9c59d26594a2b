//! Embree 3 backend: one triangle-mesh geometry in a committed scene, queried with
//! `rtcOccluded1`.
//!
//! - **Both sides occlude**: Embree culls back faces only when the library itself is built
//!   with `EMBREE_BACKFACE_CULLING`, which Debian's (and Intel's release) builds are not; the
//!   constructor checks the device property and the tests cast from both sides.
//! - **Watertight**: the scene is built with `RTC_SCENE_FLAG_ROBUST` (robust traversal, no
//!   accuracy-reducing shortcuts), Embree's documented cure for rays slipping through the
//!   edges between neighbouring triangles. Without it a test ray through the centre vertex of
//!   a triangle fan got through; with it none did. It costs about 20% of the throughput. (The
//!   input is a soup, three vertices per triangle, bit-identical where the caller's are.)
//! - **Packets**: `occluded4` was no faster than single rays for these incoherent segments,
//!   and `occluded8` crashed in a trial (the crate's `ValidMaskN<8>` is only 16-byte aligned,
//!   Embree wants 32), so queries go one ray at a time.
//! - **Threads**: a committed `Scene` is `Send + Sync` and Embree allows concurrent queries on
//!   it; each query brings its own intersect context on the stack, so nothing is shared
//!   between calls and no lock is taken.

use embree3::{
    BufferUsage, Device, DeviceProperty, Format, GeometryKind, IntersectContext, Ray, Scene,
    SceneFlags,
};
use glam::Vec3;

use super::VisibilityError;

/// The segment end in the ray parameter: the largest `f32` below 1. Embree accepts hits at
/// `tnear < t <= tfar`, so this makes the tested segment `0 < t < 1`, open at both ends as in
/// the BVH backend.
const SEGMENT_END: f32 = 1.0 - f32::EPSILON / 2.0;

/// A committed Embree scene over the triangles.
pub(super) struct EmbreeScene {
    /// Field order matters for drop order: the scene goes before the device it came from
    /// (both are reference counted by Embree, so this is tidiness rather than safety).
    scene: Scene<'static>,
    _device: Device,
}

impl EmbreeScene {
    /// Creates a device and builds the scene. The triangles must be finite and at most
    /// `MAX_TRIANGLES` (checked by the caller).
    pub(super) fn new(triangles: &[[Vec3; 3]]) -> Result<EmbreeScene, VisibilityError> {
        let device = preserving_float_mode(Device::new)
            .map_err(|code| embree_error("create a device", code))?;
        // Route Embree's asynchronous errors to the log instead of raw stderr.
        device.set_error_function(|code, message| {
            tracing::error!(%code, message, "embree error");
        });
        if device.get_property(DeviceProperty::BACKFACE_CULLING_ENABLED) == Ok(1) {
            // Such a library would let light through the back of every surface.
            tracing::warn!("this Embree library culls back faces: back sides will not occlude");
        }

        let mut scene = device
            .create_scene()
            .map_err(|code| embree_error("create a scene", code))?;
        // Watertight test and robust traversal: without it a ray through a vertex shared
        // by a fan of triangles slipped through in the tests; it costs about 20% throughput.
        scene.set_flags(SceneFlags::ROBUST);
        // Embree rejects zero-sized buffers, so an empty scene just has no geometry.
        if !triangles.is_empty() {
            let count = triangles.len();
            let mut mesh = device
                .create_geometry(GeometryKind::TRIANGLE)
                .map_err(|code| embree_error("create a triangle mesh", code))?;
            let mut vertices = mesh
                .set_new_buffer::<[f32; 3]>(BufferUsage::VERTEX, 0, Format::FLOAT3, 12, 3 * count)
                .map_err(|code| embree_error("allocate the vertex buffer", code))?;
            for (slot, vertex) in vertices.iter_mut().zip(triangles.iter().flatten()) {
                *slot = vertex.to_array();
            }
            let mut indices = mesh
                .set_new_buffer::<[u32; 3]>(BufferUsage::INDEX, 0, Format::UINT3, 12, count)
                .map_err(|code| embree_error("allocate the index buffer", code))?;
            // A soup: triangle i uses vertices 3i, 3i + 1, 3i + 2 (fits: count <= u32::MAX / 3).
            for (i, slot) in indices.iter_mut().enumerate() {
                let first = 3 * i as u32;
                *slot = [first, first + 1, first + 2];
            }
            let mesh = mesh.commit();
            scene.attach_geometry(&mesh);
        }
        scene.commit();
        match device.get_error() {
            embree3::Error::NONE => Ok(EmbreeScene {
                scene,
                _device: device,
            }),
            code => Err(embree_error("build the scene", code)),
        }
    }

    /// Whether any triangle is hit at `0 < t < 1` on `origin + t direction`.
    #[inline]
    pub(super) fn occluded(&self, origin: Vec3, direction: Vec3) -> bool {
        // A fresh context per call: it is tiny, and sharing one across threads would race.
        let mut context = IntersectContext::incoherent();
        let mut ray = Ray::segment(origin.to_array(), direction.to_array(), 0.0, SEGMENT_END);
        self.scene.occluded(&mut context, &mut ray)
    }
}

fn embree_error(operation: &'static str, code: embree3::Error) -> VisibilityError {
    VisibilityError::Embree {
        operation,
        code: code.to_string(),
    }
}

/// Runs `f` and then restores this thread's SSE control register: `embree3`'s device
/// constructor switches on flush-to-zero and denormals-are-zero for the calling thread, which
/// would silently change the float results of whatever thread built the scene (and make them
/// differ from the rayon workers that did not).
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

    #[test]
    fn embree_library_does_not_cull_back_faces() {
        let device = preserving_float_mode(Device::new).expect("device");
        assert_eq!(
            device.get_property(DeviceProperty::BACKFACE_CULLING_ENABLED),
            Ok(0),
            "both sides must occlude"
        );
    }

    #[test]
    fn building_an_embree_scene_keeps_denormals() {
        let triangle = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let visibility = Visibility::new(&[triangle], Backend::Embree).expect("build");
        assert!(visibility.occluded(Vec3::new(0.2, 0.2, 1.0), Vec3::new(0.2, 0.2, -1.0)));
        // Flush-to-zero would turn this denormal quotient into 0.
        let tiny = std::hint::black_box(f32::MIN_POSITIVE) / std::hint::black_box(4.0);
        assert!(
            tiny > 0.0,
            "the Embree device switched this thread to flush-to-zero"
        );
    }
}
