//! Rendering: an image of a [`LitMesh`] from a pinhole [`Camera`].
//!
//! For a diffuse (Lambertian) surface the outgoing radiance does not depend on direction, so
//! the image is the radiosity field seen through the camera, converted to radiance:
//!
//! ```text
//! L = B / pi        [W/(m^2 sr)] from radiosity B [W/m^2], per RGB channel
//! ```
//!
//! The software rasterizer ([`raster`]) draws each triangle with a z-buffer, near-plane (and
//! guard-band) clipping, a top-left fill rule and `n x n` stratified supersampling with a box
//! filter; the pixel value is the mean radiance over the pixel's area, as a camera measures
//! it. Vertex radiance is interpolated perspective-correctly (Gouraud): with screen-space
//! barycentrics `l_i` of a sample and clip-space `w_i` (depth along the view direction) of
//! the vertices,
//!
//! ```text
//! L = (sum_i l_i L_i / w_i) / (sum_i l_i / w_i)
//! ```
//!
//! which equals the world-space linear interpolation at the surface point seen (plain affine
//! `sum_i l_i L_i` would not). `1 / w` is affine in screen space and is the depth stored.
//!
//! Only the front side of a triangle (vertices counter-clockwise as seen) reflects, so a back
//! side is drawn black; it still hides what lies behind it. Pixels that see no geometry are 0.
//!
//! Output: [`Image`], linear radiance, row 0 at the top of the view. [`tonemap`] maps it to
//! 8-bit sRGB for PNG; `io::image` writes PNG, EXR and PFM.
//!
//! | symbol | meaning |
//! | --- | --- |
//! | `B` | vertex radiosity, `LitMesh::radiosity`, W/m^2 |
//! | `L` | radiance, `Image::pixels`, W/(m^2 sr) |
//! | `w` | depth of a point along the camera's view direction, metres |
//! | `l_i` | screen-space barycentric coordinate of vertex `i` |

pub mod camera;
pub mod raster;
pub mod tonemap;

pub use camera::{Camera, CameraError};

use crate::reconstruct::LitMesh;
use serde::{Deserialize, Serialize};

/// Largest accepted [`RenderSettings::samples_per_pixel_side`] (256 samples per pixel).
pub const MAX_SAMPLES_PER_PIXEL_SIDE: u32 = 16;

/// Largest accepted image, pixels (a 12-byte RGB f32 each: 3 GiB).
pub const MAX_PIXELS: u64 = 1 << 28;

/// How to render. `Default` is the `default` preset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderSettings {
    /// Anti-aliasing: `n` gives `n x n` samples per pixel, one per cell of an `n x n` grid
    /// (sheared so that all x and all y offsets differ, see [`raster`]), averaged with a box
    /// filter. 1 ..= 16; default 3.
    pub samples_per_pixel_side: u32,
    /// Exposure for tone-mapped (PNG) output: a linear factor applied to radiance in
    /// W/(m^2 sr) before the sRGB transfer, so 1 W/(m^2 sr) times `exposure` = 1 is white.
    /// `None` (default): automatic, see [`tonemap::auto_exposure`]. Linear outputs (EXR, PFM)
    /// ignore it.
    pub exposure: Option<f32>,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            samples_per_pixel_side: 3,
            exposure: None,
        }
    }
}

impl RenderSettings {
    /// One sample per pixel: aliased edges, fastest.
    pub fn preview() -> Self {
        Self {
            samples_per_pixel_side: 1,
            ..Self::default()
        }
    }

    /// 5x5 samples per pixel.
    pub fn high() -> Self {
        Self {
            samples_per_pixel_side: 5,
            ..Self::default()
        }
    }

    /// 8x8 samples per pixel, for comparisons against reference images.
    pub fn reference() -> Self {
        Self {
            samples_per_pixel_side: 8,
            ..Self::default()
        }
    }

    /// Checks the sample count and the exposure.
    pub fn validate(&self) -> Result<(), RenderError> {
        if !(1..=MAX_SAMPLES_PER_PIXEL_SIDE).contains(&self.samples_per_pixel_side) {
            return Err(RenderError::InvalidSamples(self.samples_per_pixel_side));
        }
        tonemap::check_exposure(self.exposure)
    }
}

/// A linear RGB image.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Radiance W/(m^2 sr), linear RGB, row-major, row 0 = top of the view;
    /// `width * height` entries.
    pub pixels: Vec<[f32; 3]>,
}

impl Image {
    /// A black image.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            pixels: vec![[0.0; 3]; width as usize * height as usize],
        }
    }

    /// The pixel in column `x`, row `y` (0 = top). Panics outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> [f32; 3] {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) outside the image"
        );
        self.pixels[y as usize * self.width as usize + x as usize]
    }

    /// Whether `pixels` holds exactly `width * height` entries.
    pub fn is_consistent(&self) -> bool {
        self.pixels.len() as u64 == u64::from(self.width) * u64::from(self.height)
    }
}

/// What a render did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RenderReport {
    /// Triangles in the mesh.
    pub triangles: usize,
    /// Screen triangles after clipping (a clipped triangle can become several).
    pub screen_triangles: usize,
    /// Triangles entirely outside the view or degenerate on screen.
    pub culled: usize,
    /// Screen triangles seen from their back side (drawn black).
    pub back_facing: usize,
    /// Samples per pixel (`samples_per_pixel_side^2`).
    pub samples_per_pixel: u32,
    /// Wall-clock time, seconds.
    pub seconds: f64,
}

/// Why a render was refused.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The camera is invalid.
    #[error("invalid camera: {0}")]
    Camera(#[from] CameraError),
    /// `samples_per_pixel_side` is out of range.
    #[error("samples per pixel side {0} is invalid: it must be in 1..={max}", max = MAX_SAMPLES_PER_PIXEL_SIDE)]
    InvalidSamples(u32),
    /// The exposure is not a finite positive number.
    #[error("exposure {0} is invalid: it must be a finite number > 0 (a linear factor)")]
    InvalidExposure(f32),
    /// The image would be too large to hold.
    #[error("image {width}x{height} has more than {max} pixels", max = MAX_PIXELS)]
    TooLarge {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// `positions` and `radiosity` differ in length.
    #[error("lit mesh has {positions} positions but {radiosity} radiosity values")]
    LengthMismatch {
        /// Number of positions.
        positions: usize,
        /// Number of radiosity values.
        radiosity: usize,
    },
    /// A triangle refers to a vertex that does not exist.
    #[error(
        "lit mesh triangle {triangle} refers to vertex {index}, but there are {vertices} vertices"
    )]
    IndexOutOfRange {
        /// Triangle number.
        triangle: usize,
        /// The bad vertex index.
        index: u32,
        /// Number of vertices.
        vertices: usize,
    },
    /// A vertex position or radiosity is NaN or infinite.
    #[error("lit mesh vertex {vertex} has a non-finite position or radiosity")]
    NonFinite {
        /// Vertex number.
        vertex: usize,
    },
}

/// Renders `mesh` as seen by `camera`: linear radiance `L = B / pi` per pixel.
pub fn render(
    mesh: &LitMesh,
    camera: &Camera,
    settings: &RenderSettings,
) -> Result<Image, RenderError> {
    render_with_report(mesh, camera, settings).map(|(image, _)| image)
}

/// [`render`], also returning what was done.
pub fn render_with_report(
    mesh: &LitMesh,
    camera: &Camera,
    settings: &RenderSettings,
) -> Result<(Image, RenderReport), RenderError> {
    let start = std::time::Instant::now();
    camera.validate()?;
    settings.validate()?;
    if u64::from(camera.width) * u64::from(camera.height) > MAX_PIXELS {
        return Err(RenderError::TooLarge {
            width: camera.width,
            height: camera.height,
        });
    }
    validate_mesh(mesh)?;
    let (image, mut report) = raster::rasterize(mesh, camera, settings.samples_per_pixel_side);
    report.seconds = start.elapsed().as_secs_f64();
    tracing::debug!(?report, "rendered {}x{}", image.width, image.height);
    Ok((image, report))
}

/// Checks lengths, indices and finiteness, so the rasterizer can trust its input.
fn validate_mesh(mesh: &LitMesh) -> Result<(), RenderError> {
    let vertices = mesh.positions.len();
    if mesh.radiosity.len() != vertices {
        return Err(RenderError::LengthMismatch {
            positions: vertices,
            radiosity: mesh.radiosity.len(),
        });
    }
    if let Some(vertex) = mesh
        .positions
        .iter()
        .zip(&mesh.radiosity)
        .position(|(p, b)| !p.is_finite() || !b.iter().all(|c| c.is_finite()))
    {
        return Err(RenderError::NonFinite { vertex });
    }
    for (triangle, t) in mesh.triangles.iter().enumerate() {
        if let Some(&index) = t.iter().find(|&&i| i as usize >= vertices) {
            return Err(RenderError::IndexOutOfRange {
                triangle,
                index,
                vertices,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn settings_defaults_presets_and_validation() {
        let d = RenderSettings::default();
        assert_eq!((d.samples_per_pixel_side, d.exposure), (3, None));
        // Missing fields take the defaults; unknown fields are refused.
        let parsed: RenderSettings = serde_json::from_str(r#"{"exposure": 2.0}"#).unwrap();
        assert_eq!(parsed.samples_per_pixel_side, 3);
        assert!(serde_json::from_str::<RenderSettings>(r#"{"spp": 2}"#).is_err());
        for s in [
            RenderSettings::preview(),
            RenderSettings::high(),
            RenderSettings::reference(),
        ] {
            s.validate().unwrap();
        }
        for bad in [0, MAX_SAMPLES_PER_PIXEL_SIDE + 1] {
            let s = RenderSettings {
                samples_per_pixel_side: bad,
                ..d.clone()
            };
            assert!(matches!(s.validate(), Err(RenderError::InvalidSamples(_))));
        }
        for bad in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            let s = RenderSettings {
                exposure: Some(bad),
                ..d.clone()
            };
            assert!(matches!(s.validate(), Err(RenderError::InvalidExposure(_))));
        }
    }

    #[test]
    fn bad_meshes_are_reported_not_rendered() {
        let camera = Camera::cornell_box().with_size(8, 8);
        let settings = RenderSettings::default();
        let good = LitMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            normals: vec![Vec3::Z; 3],
            radiosity: vec![[1.0; 3]; 3],
            triangles: vec![[0, 1, 2]],
        };
        render(&good, &camera, &settings).unwrap();
        let mut m = good.clone();
        m.triangles.push([0, 1, 3]);
        let err = render(&m, &camera, &settings).unwrap_err();
        assert!(matches!(
            err,
            RenderError::IndexOutOfRange {
                triangle: 1,
                index: 3,
                ..
            }
        ));
        let mut m = good.clone();
        m.radiosity.pop();
        assert!(matches!(
            render(&m, &camera, &settings),
            Err(RenderError::LengthMismatch { .. })
        ));
        let mut m = good.clone();
        m.positions[2].x = f32::NAN;
        assert!(matches!(
            render(&m, &camera, &settings),
            Err(RenderError::NonFinite { vertex: 2 })
        ));
        let mut m = good;
        m.radiosity[1][0] = f32::INFINITY;
        assert!(matches!(
            render(&m, &camera, &settings),
            Err(RenderError::NonFinite { vertex: 1 })
        ));
        let bad_camera = Camera::cornell_box().with_size(0, 8);
        assert!(matches!(
            render(&LitMesh::default(), &bad_camera, &settings),
            Err(RenderError::Camera(_))
        ));
    }
}
