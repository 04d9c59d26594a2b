//! Pinhole camera: eye, target, up, vertical field of view and resolution.
//!
//! Frames (right-handed throughout):
//!
//! * view space: the eye at the origin, looking down `-z`, `+x` to the image's right and `+y`
//!   to its top; `right = normalize(forward × up)`, `true_up = right × forward`. Looking along
//!   world `+z` with up `+y`, image right is world `-x` (in the Cornell box the red wall at
//!   x ≈ 0.55 m appears on the left).
//! * clip space: `(x_c, y_c, w) = (s_x x_v, s_y y_v, -z_v)` with `s_y = 1 / tan(vfov / 2)` and
//!   `s_x = s_y / aspect`, `aspect = width / height`; the view is `|x_c| <= w`, `|y_c| <= w`.
//! * pixel coordinates: continuous, `(0, 0)` at the top-left corner of the image,
//!   `px = (x_c / w + 1) / 2 * width`, `py = (1 - y_c / w) / 2 * height`; pixel `(i, j)` covers
//!   `[i, i + 1) × [j, j + 1)` and row 0 is the top of the view.

use glam::{Mat4, Vec2, Vec3, Vec4};
use serde::{Deserialize, Serialize};

/// Largest accepted image width or height, pixels. It bounds the rasterizer's fixed-point
/// coordinates (see `raster`) and keeps a typo from asking for terabytes.
pub const MAX_DIMENSION: u32 = 65_536;

/// Why a [`Camera`] was rejected.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// Width or height is zero or above [`MAX_DIMENSION`].
    #[error("image size {width}x{height} is invalid: width and height must be in 1..={max}", max = MAX_DIMENSION)]
    InvalidResolution {
        /// Requested width, pixels.
        width: u32,
        /// Requested height, pixels.
        height: u32,
    },
    /// The vertical field of view is not strictly between 0 and 180 degrees.
    #[error(
        "vertical field of view {0} degrees is invalid: it must be strictly between 0 and 180"
    )]
    InvalidFieldOfView(f32),
    /// Eye, target or up has a NaN or infinite component.
    #[error("camera eye, target and up must be finite")]
    NonFinite,
    /// Eye and target coincide, so there is no view direction.
    #[error("camera eye and target coincide: {0}")]
    EyeAtTarget(Vec3),
    /// The up vector is zero or parallel to the view direction, so the image has no orientation.
    #[error("camera up vector {up} is zero or parallel to the view direction {forward}")]
    UpParallelToView {
        /// The up vector given.
        up: Vec3,
        /// Unit view direction, `normalize(target - eye)`.
        forward: Vec3,
    },
}

/// A pinhole camera. Fields are public for serialisation; [`Camera::validate`] (called by
/// [`Camera::new`] and by the renderer) checks them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Centre of projection, metres (world space).
    pub eye: Vec3,
    /// A point the camera looks at; the view direction is `target - eye`.
    pub target: Vec3,
    /// Approximate up direction; only its component perpendicular to the view is used.
    pub up: Vec3,
    /// Vertical field of view (top to bottom edge of the image), degrees, in (0, 180).
    pub vfov_deg: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

/// Orthonormal camera frame, world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraBasis {
    /// Unit vector toward the image's right.
    pub right: Vec3,
    /// Unit vector toward the image's top, perpendicular to `forward`.
    pub up: Vec3,
    /// Unit view direction.
    pub forward: Vec3,
}

impl Camera {
    /// A validated camera.
    pub fn new(
        eye: Vec3,
        target: Vec3,
        up: Vec3,
        vfov_deg: f32,
        width: u32,
        height: u32,
    ) -> Result<Self, CameraError> {
        let camera = Self {
            eye,
            target,
            up,
            vfov_deg,
            width,
            height,
        };
        camera.validate()?;
        Ok(camera)
    }

    /// The camera of the Cornell box data page: eye (0.278, 0.273, -0.8) m looking along `+z`,
    /// up `+y`, 35 mm lens on 25 mm film (vfov = 2 atan(12.5/35) = 39.3076°), 512x512 pixels.
    pub fn cornell_box() -> Self {
        Self {
            eye: Vec3::new(0.278, 0.273, -0.8),
            target: Vec3::new(0.278, 0.273, 0.0),
            up: Vec3::Y,
            vfov_deg: 39.307_648,
            width: 512,
            height: 512,
        }
    }

    /// The same camera with another resolution (not validated).
    pub fn with_size(mut self, width: u32, height: u32) -> Self {
        self.width = width;
        self.height = height;
        self
    }

    /// Checks resolution, field of view and the view frame.
    pub fn validate(&self) -> Result<(), CameraError> {
        if self.width == 0
            || self.height == 0
            || self.width > MAX_DIMENSION
            || self.height > MAX_DIMENSION
        {
            return Err(CameraError::InvalidResolution {
                width: self.width,
                height: self.height,
            });
        }
        // Written so that NaN fails too.
        if !(self.vfov_deg > 0.0 && self.vfov_deg < 180.0) {
            return Err(CameraError::InvalidFieldOfView(self.vfov_deg));
        }
        self.basis().map(|_| ())
    }

    /// The orthonormal frame `(right, up, forward)`; fails like [`Camera::validate`] on a
    /// degenerate eye/target/up.
    pub fn basis(&self) -> Result<CameraBasis, CameraError> {
        if !(self.eye.is_finite() && self.target.is_finite() && self.up.is_finite()) {
            return Err(CameraError::NonFinite);
        }
        let forward = (self.target - self.eye)
            .try_normalize()
            .ok_or(CameraError::EyeAtTarget(self.eye))?;
        // The sine of the angle between up and forward must not vanish.
        let side = forward.cross(self.up.normalize_or_zero());
        if side.length() <= 1e-6 {
            return Err(CameraError::UpParallelToView {
                up: self.up,
                forward,
            });
        }
        let right = side.normalize();
        Ok(CameraBasis {
            right,
            up: right.cross(forward),
            forward,
        })
    }

    /// Width over height.
    pub fn aspect(&self) -> f32 {
        self.width as f32 / self.height as f32
    }

    /// Clip-space scales `(s_x, s_y)`: `x_c = s_x x_v`, `y_c = s_y y_v` (see the module doc).
    pub fn clip_scale(&self) -> Vec2 {
        let s_y = 1.0 / (0.5 * self.vfov_deg.to_radians()).tan();
        Vec2::new(s_y / self.aspect(), s_y)
    }

    /// World-to-view matrix (right-handed, camera looking down `-z`). Falls back to the
    /// identity for an invalid camera; call [`Camera::validate`] first.
    pub fn view_matrix(&self) -> Mat4 {
        let Ok(b) = self.basis() else {
            return Mat4::IDENTITY;
        };
        let e = self.eye;
        Mat4::from_cols(
            Vec4::new(b.right.x, b.up.x, -b.forward.x, 0.0),
            Vec4::new(b.right.y, b.up.y, -b.forward.y, 0.0),
            Vec4::new(b.right.z, b.up.z, -b.forward.z, 0.0),
            Vec4::new(-b.right.dot(e), -b.up.dot(e), b.forward.dot(e), 1.0),
        )
    }

    /// View-to-clip matrix with depth mapped to [0, 1] between `near` and `far` (metres from
    /// the eye) and `w = -z_view`. The rasterizer itself needs no far plane: it stores `1/w`.
    pub fn projection_matrix(&self, near: f32, far: f32) -> Mat4 {
        let s = self.clip_scale();
        let a = far / (near - far);
        Mat4::from_cols(
            Vec4::new(s.x, 0.0, 0.0, 0.0),
            Vec4::new(0.0, s.y, 0.0, 0.0),
            Vec4::new(0.0, 0.0, a, -1.0),
            Vec4::new(0.0, 0.0, a * near, 0.0),
        )
    }

    /// Continuous pixel coordinates of a world point (see the module doc), or `None` if the
    /// point is not in front of the eye or the camera is invalid.
    pub fn project(&self, point: Vec3) -> Option<Vec2> {
        let b = self.basis().ok()?;
        let d = point - self.eye;
        let w = d.dot(b.forward);
        if w.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let s = self.clip_scale();
        let ndc = Vec2::new(s.x * d.dot(b.right), s.y * d.dot(b.up)) / w;
        Some(Vec2::new(
            (ndc.x + 1.0) * 0.5 * self.width as f32,
            (1.0 - ndc.y) * 0.5 * self.height as f32,
        ))
    }

    /// Unit world-space direction from the eye through continuous pixel coordinates `pixel`
    /// (the inverse of [`Camera::project`]); `None` for an invalid camera.
    pub fn ray_direction(&self, pixel: Vec2) -> Option<Vec3> {
        let b = self.basis().ok()?;
        let s = self.clip_scale();
        let ndc_x = 2.0 * pixel.x / self.width as f32 - 1.0;
        let ndc_y = 1.0 - 2.0 * pixel.y / self.height as f32;
        Some((b.forward + b.right * (ndc_x / s.x) + b.up * (ndc_y / s.y)).normalize())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cornell_box_orientation_red_wall_left_floor_bottom() {
        let camera = Camera::cornell_box();
        camera.validate().unwrap();
        // Red wall (x ~ 0.55) on the left, green wall (x ~ 0) on the right.
        let red = camera.project(Vec3::new(0.55, 0.273, 0.28)).unwrap();
        let green = camera.project(Vec3::new(0.0, 0.273, 0.28)).unwrap();
        assert!(red.x < 100.0 && green.x > 412.0, "{red} {green}");
        // The floor (y = 0) is in the bottom half, row 0 is the top.
        let floor = camera.project(Vec3::new(0.278, 0.0, 0.28)).unwrap();
        assert!(floor.y > 400.0, "{floor}");
        // The box opening (z = 0, 0.556 m wide) spans the 25 mm film of a 35 mm lens at 0.8 m:
        // half width 0.8 * 12.5 / 35 = 0.2857 m, so x = 0.278 + 0.2857 is the left edge.
        let edge = camera
            .project(Vec3::new(0.278 + 0.8 * 12.5 / 35.0, 0.273, 0.0))
            .unwrap();
        assert!(
            edge.x.abs() < 1e-3 && (edge.y - 256.0).abs() < 1e-3,
            "{edge}"
        );
    }

    #[test]
    fn project_and_ray_direction_are_inverse_and_match_view_matrix() {
        let camera = Camera::new(
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::ZERO,
            Vec3::Z,
            50.0,
            320,
            200,
        )
        .unwrap();
        let p = Vec3::new(0.3, -0.2, 0.1);
        let px = camera.project(p).unwrap();
        let dir = camera.ray_direction(px).unwrap();
        let expected = (p - camera.eye).normalize();
        assert!(dir.distance(expected) < 1e-5, "{dir} vs {expected}");
        // The matrices give the same pixel.
        let clip = camera.projection_matrix(0.1, 100.0) * camera.view_matrix() * p.extend(1.0);
        let ndc = clip / clip.w;
        let via_matrix = Vec2::new((ndc.x + 1.0) * 160.0, (1.0 - ndc.y) * 100.0);
        assert!(via_matrix.distance(px) < 1e-3, "{via_matrix} vs {px}");
        assert!((0.0..=1.0).contains(&ndc.z));
        // Behind the eye there is no projection.
        assert_eq!(camera.project(camera.eye * 2.0), None);
    }

    #[test]
    fn invalid_cameras_are_rejected() {
        let ok = Camera::cornell_box();
        let check = |c: Camera, want: fn(&CameraError) -> bool| {
            let err = c.validate().unwrap_err();
            assert!(want(&err), "{err}");
        };
        check(ok.clone().with_size(0, 10), |e| {
            matches!(e, CameraError::InvalidResolution { .. })
        });
        check(ok.clone().with_size(10, MAX_DIMENSION + 1), |e| {
            matches!(e, CameraError::InvalidResolution { .. })
        });
        for fov in [0.0, 180.0, -5.0, f32::NAN] {
            check(
                Camera {
                    vfov_deg: fov,
                    ..ok.clone()
                },
                |e| matches!(e, CameraError::InvalidFieldOfView(_)),
            );
        }
        check(
            Camera {
                target: ok.eye,
                ..ok.clone()
            },
            |e| matches!(e, CameraError::EyeAtTarget(_)),
        );
        check(
            Camera {
                up: Vec3::Z,
                ..ok.clone()
            },
            |e| matches!(e, CameraError::UpParallelToView { .. }),
        );
        check(
            Camera {
                up: Vec3::ZERO,
                ..ok.clone()
            },
            |e| matches!(e, CameraError::UpParallelToView { .. }),
        );
        check(
            Camera {
                eye: Vec3::NAN,
                ..ok
            },
            |e| matches!(e, CameraError::NonFinite),
        );
    }

    #[test]
    fn camera_serde_round_trip_rejects_unknown_fields() {
        let camera = Camera::cornell_box();
        let json = serde_json::to_string(&camera).unwrap();
        assert_eq!(serde_json::from_str::<Camera>(&json).unwrap(), camera);
        let bad = json.replace("\"width\"", "\"widht\"");
        assert!(serde_json::from_str::<Camera>(&bad).is_err());
    }
}
