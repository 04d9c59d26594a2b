//! Software rasterizer: z-buffered, clipped, supersampled Gouraud triangles.
//!
//! Steps (see the module doc of `render` for the equations):
//!
//! 1. Transform every vertex to clip space `(x_c, y_c, w)` once, so triangles sharing a vertex
//!    see bit-identical coordinates.
//! 2. Clip each triangle (Sutherland-Hodgman) against the near plane `w >= near` and a guard
//!    band `|x_c|, |y_c| <= 2 w`. The guard band keeps screen coordinates within half an image
//!    size outside the view, so they fit fixed point however close a triangle comes to the eye. A new vertex
//!    is always interpolated from the inside end of the edge to the outside end, so two
//!    triangles sharing a clipped edge get the same vertex.
//! 3. Snap vertices to a fixed-point grid of about 1/256 pixel and evaluate edge functions in
//!    `i64`: exact, so the top-left rule covers every sample on a shared edge exactly once
//!    (no cracks, no double coverage).
//! 4. Bin the screen triangles into 32x32-pixel tiles in mesh order; tiles are rendered in
//!    parallel, each drawing its triangles in mesh order, so the output does not depend on the
//!    thread count.
//! 5. Per covered sample: `1/w` and `L/w` from screen-space planes through the unsnapped
//!    vertices (barycentric interpolation of those values, written as planes), z-test on
//!    `1/w` (larger is nearer), `L = (L/w) / (1/w)`; then a box filter over the `n x n`
//!    samples of each pixel (summed in f64).
//!
//! Sample pattern: `n x n` per pixel, one in each of the `n x n` cells of the pixel (as a
//! regular grid), sheared so that all `N = n^2` samples have distinct x and distinct y
//! offsets ("n-rooks"): sample `(a, b)`, `a, b in 0..n`, of pixel `(i, j)` sits at
//!
//! ```text
//! x = i + (a n + b + 1/2) / N,    y = j + (b n + a + 1/2) / N
//! ```
//!
//! A regular grid resolves the coverage of a horizontal or vertical edge in steps of `1/n` of
//! a pixel; this pattern in steps of `1/N` at the same cost, which matters for axis-aligned
//! scenes such as the Cornell box, where the light's edges dominate the image error.
//!
//! Facing is decided by the winding on screen: counter-clockwise as seen is the front; back
//! sides are black but write depth.

use super::{Camera, Image, RenderReport};
use crate::reconstruct::LitMesh;
use glam::Vec3;
use rayon::prelude::*;

/// Guard band: clip at `|x_c| <= GUARD w` (twice the view's half-width).
const GUARD: f32 = 2.0;
/// Near plane distance as a fraction of the scene size (bounding box diagonal plus the eye's
/// distance to it). Depth is stored as `1/w` in f32, so nothing finer is needed.
const NEAR_FRACTION: f32 = 1e-6;
/// Tile side, pixels.
const TILE: u32 = 32;
/// Triangles per parallel setup task.
const SETUP_CHUNK: usize = 2048;

/// A vertex in clip space with its radiance.
#[derive(Clone, Copy, Debug)]
struct ClipVertex {
    x: f32,
    y: f32,
    w: f32,
    radiance: [f32; 3],
}

impl ClipVertex {
    fn lerp(self, to: Self, t: f32) -> Self {
        let l = |a: f32, b: f32| a + t * (b - a);
        Self {
            x: l(self.x, to.x),
            y: l(self.y, to.y),
            w: l(self.w, to.w),
            radiance: std::array::from_fn(|c| l(self.radiance[c], to.radiance[c])),
        }
    }
}

/// A convex polygon of at most 3 + 5 vertices (each clip plane adds at most one).
struct Polygon {
    vertices: [ClipVertex; 8],
    len: usize,
}

impl Polygon {
    fn push(&mut self, v: ClipVertex) {
        self.vertices[self.len] = v;
        self.len += 1;
    }
}

/// Signed distance-like value to clip plane `plane`; inside where `>= 0`.
fn plane_value(v: &ClipVertex, plane: usize, near: f32) -> f32 {
    match plane {
        0 => v.w - near,
        1 => GUARD * v.w - v.x,
        2 => GUARD * v.w + v.x,
        3 => GUARD * v.w - v.y,
        _ => GUARD * v.w + v.y,
    }
}

/// Clips `poly` in place against the near plane and the guard band.
fn clip(poly: &mut Polygon, near: f32) {
    for plane in 0..5 {
        let d: [f32; 8] = std::array::from_fn(|i| {
            if i < poly.len {
                plane_value(&poly.vertices[i], plane, near)
            } else {
                0.0
            }
        });
        if d[..poly.len].iter().all(|&x| x >= 0.0) {
            continue;
        }
        let mut out = Polygon {
            vertices: poly.vertices,
            len: 0,
        };
        for i in 0..poly.len {
            let j = (i + 1) % poly.len;
            let (a, b) = (poly.vertices[i], poly.vertices[j]);
            let (a_in, b_in) = (d[i] >= 0.0, d[j] >= 0.0);
            if a_in {
                out.push(a);
            }
            if a_in != b_in {
                // Always from the inside end, so a shared edge is cut at the same point.
                let (inside, outside, di, dout) = if a_in {
                    (a, b, d[i], d[j])
                } else {
                    (b, a, d[j], d[i])
                };
                out.push(inside.lerp(outside, di / (di - dout)));
            }
        }
        *poly = out;
        if poly.len < 3 {
            return;
        }
    }
}

/// An affine function of fine coordinates: `value + dx (x - x_o) + dy (y - y_o)`.
#[derive(Clone, Copy, Debug, Default)]
struct Plane {
    value: f32,
    dx: f32,
    dy: f32,
}

/// A triangle ready to rasterize: fixed-point coordinates, positively oriented (clockwise on
/// screen, y down), with `1/w` and `L/w` as screen-space planes.
#[derive(Clone, Debug)]
struct ScreenTriangle {
    x: [i64; 3],
    y: [i64; 3],
    /// Plane origin `(x_o, y_o)`, fine units.
    origin: [f64; 2],
    inv_w: Plane,
    radiance_over_w: [Plane; 3],
    /// Set when all vertices have the same radiance: written as is, bit-exact.
    flat: Option<[f32; 3]>,
    /// Inclusive bounds, clamped to the image: fine columns x0, x1; pixel rows y0, y1.
    bounds: [i64; 4],
}

/// Counts from triangle setup.
#[derive(Default)]
struct SetupCounts {
    culled: usize,
    back_facing: usize,
}

/// Floor and ceiling of `a / b` for `b > 0`.
fn div_floor(a: i64, b: i64) -> i64 {
    a.div_euclid(b)
}
fn div_ceil(a: i64, b: i64) -> i64 {
    -(-a).div_euclid(b)
}

/// The sampling grid and what triangle setup needs about the frame.
///
/// Coordinates are in fine units of `1/N` pixel, `N = n^2`, and fixed point has `fixed`
/// steps per fine unit. Sample `m = a n + b` (`a, b in 0..n`) of pixel `(i, j)` sits at fine
/// `(i N + m + 1/2, j N + perm[m] + 1/2)` with `perm[m] = b n + a`.
struct Frame {
    near: f32,
    /// Samples per pixel side `n`.
    n: i64,
    /// Samples per pixel `N = n^2`.
    per_pixel: i64,
    /// Fixed-point steps per fine unit (even, so sample centres are integers): about 256
    /// steps per pixel, at least 2 per fine unit. Coordinates stay below 1.5 x 65,536 x 768
    /// < 2^27 and edge functions below 2^56.
    fixed: i64,
    /// Image size, pixels.
    width: i64,
    height: i64,
}

impl Frame {
    fn new(near: f32, width: u32, height: u32, n: u32) -> Self {
        let per_pixel = i64::from(n * n);
        Self {
            near,
            n: i64::from(n),
            per_pixel,
            fixed: 2 * (128 + per_pixel - 1).div_euclid(per_pixel),
            width: i64::from(width),
            height: i64::from(height),
        }
    }

    /// Vertical fine offset of the sample in column `m` of a pixel.
    fn perm(&self, m: i64) -> i64 {
        (m % self.n) * self.n + m / self.n
    }

    /// Fine coordinates of a clipped vertex (x right, y down).
    fn screen(&self, v: &ClipVertex) -> [f64; 2] {
        let (nx, ny) = (f64::from(v.x / v.w), f64::from(v.y / v.w));
        let n = self.per_pixel as f64;
        [
            (nx + 1.0) * 0.5 * (self.width as f64 * n),
            (1.0 - ny) * 0.5 * (self.height as f64 * n),
        ]
    }

    /// Clips, projects and orients one mesh triangle, appending the results to `out`.
    fn setup(
        &self,
        corners: [ClipVertex; 3],
        out: &mut Vec<ScreenTriangle>,
        counts: &mut SetupCounts,
    ) {
        let outside_one_plane = (0..5).any(|plane| {
            corners
                .iter()
                .all(|v| plane_value(v, plane, self.near) < 0.0)
        });
        if outside_one_plane {
            counts.culled += 1;
            return;
        }
        let flat = corners[1..]
            .iter()
            .all(|v| v.radiance == corners[0].radiance)
            .then_some(corners[0].radiance);
        let mut poly = Polygon {
            vertices: [corners[0]; 8],
            len: 0,
        };
        corners.iter().for_each(|&v| poly.push(v));
        clip(&mut poly, self.near);
        let before = out.len();
        let fixed = self.fixed;
        let row = self.per_pixel * fixed;
        // Fan-triangulate the convex clipped polygon.
        for k in 1..poly.len.saturating_sub(1) {
            let mut v = [poly.vertices[0], poly.vertices[k], poly.vertices[k + 1]];
            let mut f = v.map(|q| self.screen(&q));
            let snap = |c: f64| (c * fixed as f64).round() as i64;
            let mut p = f.map(|c| (snap(c[0]), snap(c[1])));
            let area2 =
                (p[1].0 - p[0].0) * (p[2].1 - p[0].1) - (p[1].1 - p[0].1) * (p[2].0 - p[0].0);
            if area2 == 0 {
                continue;
            }
            // Counter-clockwise as seen is negative area with y down: the front side.
            let front = area2 < 0;
            if front {
                v.swap(1, 2);
                p.swap(1, 2);
                f.swap(1, 2);
            } else {
                counts.back_facing += 1;
            }
            let (xs, ys) = (p.map(|q| q.0), p.map(|q| q.1));
            let (min_x, max_x) = (xs.iter().min(), xs.iter().max());
            let (min_y, max_y) = (ys.iter().min(), ys.iter().max());
            let (Some(&min_x), Some(&max_x), Some(&min_y), Some(&max_y)) =
                (min_x, max_x, min_y, max_y)
            else {
                continue;
            };
            let bounds = [
                div_ceil(min_x - fixed / 2, fixed).max(0),
                div_floor(max_x - fixed / 2, fixed).min(self.width * self.per_pixel - 1),
                div_floor(min_y, row).max(0),
                div_floor(max_y, row).min(self.height - 1),
            ];
            if bounds[0] > bounds[1] || bounds[2] > bounds[3] {
                continue;
            }
            // Interpolate on the unsnapped positions (snapping moves vertices by up to half a
            // fixed step, enough to bias steep gradients); fall back to the snapped ones for
            // slivers whose unsnapped area vanishes or flips.
            let det = (f[1][0] - f[0][0]) * (f[2][1] - f[0][1])
                - (f[1][1] - f[0][1]) * (f[2][0] - f[0][0]);
            if det * (fixed * fixed) as f64 <= 0.5 * area2.abs() as f64 {
                f = p.map(|q| [q.0 as f64 / fixed as f64, q.1 as f64 / fixed as f64]);
            }
            let inv_w = v.map(|q| 1.0 / q.w);
            let shade = |r: [f32; 3]| if front { r } else { [0.0; 3] };
            let radiance: [[f32; 3]; 3] = std::array::from_fn(|i| shade(v[i].radiance));
            out.push(ScreenTriangle {
                x: xs,
                y: ys,
                origin: f[0],
                inv_w: plane(&f, inv_w),
                radiance_over_w: std::array::from_fn(|c| {
                    plane(&f, std::array::from_fn(|i| radiance[i][c] * inv_w[i]))
                }),
                flat: flat.map(shade).or((!front).then_some([0.0; 3])),
                bounds,
            });
        }
        if out.len() == before {
            counts.culled += 1;
        }
    }
}

/// The affine function through `values` at the screen points `f` (non-degenerate).
fn plane(f: &[[f64; 2]; 3], values: [f32; 3]) -> Plane {
    let (x1, y1) = (f[1][0] - f[0][0], f[1][1] - f[0][1]);
    let (x2, y2) = (f[2][0] - f[0][0], f[2][1] - f[0][1]);
    let det = x1 * y2 - y1 * x2;
    let a = values.map(f64::from);
    let (a1, a2) = (a[1] - a[0], a[2] - a[0]);
    Plane {
        value: values[0],
        dx: ((a1 * y2 - a2 * y1) / det) as f32,
        dy: ((a2 * x1 - a1 * x2) / det) as f32,
    }
}

/// Sample buffers of one tile: `N` samples per pixel, row-major by pixel row, a pixel's
/// samples contiguous.
struct TileBuffers {
    depth: Vec<f32>,
    radiance: Vec<[f32; 3]>,
}

/// Draws the triangles `list` into the tile of pixels `[px0, px1) x [py0, py1)` and returns
/// its box-filtered pixels, row-major.
fn render_tile(
    frame: &Frame,
    triangles: &[ScreenTriangle],
    list: &[u32],
    rect: [u32; 4],
    buffers: &mut TileBuffers,
) -> Vec<[f32; 3]> {
    let [px0, px1, py0, py1] = rect.map(i64::from);
    let (tw, th) = ((px1 - px0) as usize, (py1 - py0) as usize);
    if list.is_empty() {
        return vec![[0.0; 3]; tw * th];
    }
    let per_pixel = frame.per_pixel;
    let fixed = frame.fixed;
    let stride = tw * per_pixel as usize;
    buffers.depth.clear();
    buffers.depth.resize(stride * th, 0.0);
    buffers.radiance.clear();
    buffers.radiance.resize(stride * th, [0.0; 3]);
    let perm: Vec<i64> = (0..per_pixel).map(|m| frame.perm(m)).collect();
    let (fx0, fx1) = (px0 * per_pixel, px1 * per_pixel - 1);

    for &index in list {
        let t = &triangles[index as usize];
        let (x0, x1) = (t.bounds[0].max(fx0), t.bounds[1].min(fx1));
        let (y0, y1) = (t.bounds[2].max(py0), t.bounds[3].min(py1 - 1));
        if x0 > x1 || y0 > y1 {
            continue;
        }
        // Edge i runs from vertex i+1 to vertex i+2: E_i(p) = (b - a) x (p - a), positive
        // inside, stepped exactly in integers: -dy per fixed step in x, dx in y.
        let mut step_x = [0i64; 3];
        let mut step_row = [0i64; 3];
        let mut per_perm = [0i64; 3];
        let mut origin = [0i64; 3];
        let mut threshold = [0i64; 3];
        // Fixed-point position of fine column x0 at perm offset 0 in pixel row y0.
        let (ox, oy) = (x0 * fixed + fixed / 2, y0 * per_pixel * fixed + fixed / 2);
        for i in 0..3 {
            let (a, b) = ((i + 1) % 3, (i + 2) % 3);
            let (dx, dy) = (t.x[b] - t.x[a], t.y[b] - t.y[a]);
            step_x[i] = -dy * fixed;
            step_row[i] = dx * per_pixel * fixed;
            per_perm[i] = dx * fixed;
            origin[i] = dx * (oy - t.y[a]) - dy * (ox - t.x[a]);
            // Top-left rule (clockwise on screen): a top edge runs right, a left edge up.
            let top_left = (dy == 0 && dx > 0) || dy < 0;
            threshold[i] = if top_left { 0 } else { 1 };
        }
        // Plane values at fine column x0, perm offset 0 of a row; then per column and offset.
        let at_row = |p: &Plane, y: i64| {
            let dx = (x0 as f64 + 0.5 - t.origin[0]) as f32;
            let dy = ((y * per_pixel) as f64 + 0.5 - t.origin[1]) as f32;
            p.value + p.dx * dx + p.dy * dy
        };
        let r = &t.radiance_over_w;
        for y in y0..=y1 {
            let mut e: [i64; 3] = std::array::from_fn(|i| origin[i] + (y - y0) * step_row[i]);
            let base = (y - py0) as usize * stride;
            let q0 = at_row(&t.inv_w, y);
            let r0 = [at_row(&r[0], y), at_row(&r[1], y), at_row(&r[2], y)];
            let mut m = x0.rem_euclid(per_pixel) as usize;
            for x in x0..=x1 {
                let off = perm[m];
                let covered = (0..3).all(|i| e[i] + off * per_perm[i] >= threshold[i]);
                if covered {
                    let (dx, dy) = ((x - x0) as f32, off as f32);
                    let q = q0 + t.inv_w.dx * dx + t.inv_w.dy * dy;
                    let s = base + (x - fx0) as usize;
                    if q > buffers.depth[s] {
                        buffers.depth[s] = q;
                        buffers.radiance[s] = t.flat.unwrap_or_else(|| {
                            std::array::from_fn(|c| (r0[c] + r[c].dx * dx + r[c].dy * dy) / q)
                        });
                    }
                }
                e = std::array::from_fn(|i| e[i] + step_x[i]);
                m += 1;
                if m == per_pixel as usize {
                    m = 0;
                }
            }
        }
    }

    // Box filter: the mean over each pixel's N samples (contiguous).
    let scale = 1.0 / per_pixel as f64;
    buffers
        .radiance
        .chunks_exact(per_pixel as usize)
        .map(|samples| {
            let mut sum = [0f64; 3];
            for r in samples {
                for (s, &v) in sum.iter_mut().zip(r) {
                    *s += f64::from(v);
                }
            }
            sum.map(|s| (s * scale) as f32)
        })
        .collect()
}

/// Rasterizes `mesh` (validated by the caller) with `n x n` samples per pixel.
pub(super) fn rasterize(mesh: &LitMesh, camera: &Camera, n: u32) -> (Image, RenderReport) {
    let (width, height) = (camera.width, camera.height);
    let mut image = Image::new(width, height);
    let mut report = RenderReport {
        triangles: mesh.triangles.len(),
        samples_per_pixel: n * n,
        ..RenderReport::default()
    };
    if mesh.positions.is_empty() || mesh.triangles.is_empty() {
        return (image, report);
    }

    // Transform all vertices to clip space, with L = B / pi.
    let view = camera.view_matrix();
    let scale = camera.clip_scale();
    let clip_vertices: Vec<ClipVertex> = mesh
        .positions
        .par_iter()
        .zip(mesh.radiosity.par_iter())
        .map(|(&p, b)| {
            let v = view.transform_point3(p);
            ClipVertex {
                x: scale.x * v.x,
                y: scale.y * v.y,
                w: -v.z,
                radiance: b.map(|c| c / std::f32::consts::PI),
            }
        })
        .collect();

    // Near plane from the scene size.
    let (lo, hi) = mesh.positions.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );
    let size = (hi - lo).length() + (0.5 * (lo + hi) - camera.eye).length();
    let near = (NEAR_FRACTION * size).max(f32::MIN_POSITIVE);
    let frame = Frame::new(near, width, height, n);

    // Set up screen triangles in parallel chunks, kept in mesh order.
    let chunks: Vec<(Vec<ScreenTriangle>, SetupCounts)> = mesh
        .triangles
        .par_chunks(SETUP_CHUNK)
        .map(|chunk| {
            let mut out = Vec::with_capacity(chunk.len());
            let mut counts = SetupCounts::default();
            for t in chunk {
                let corners = t.map(|i| clip_vertices[i as usize]);
                frame.setup(corners, &mut out, &mut counts);
            }
            (out, counts)
        })
        .collect();
    let mut triangles = Vec::with_capacity(mesh.triangles.len());
    for (tris, counts) in chunks {
        triangles.extend(tris);
        report.culled += counts.culled;
        report.back_facing += counts.back_facing;
    }
    report.screen_triangles = triangles.len();

    // Bin triangles into tiles, in order.
    let tiles_x = width.div_ceil(TILE);
    let tiles_y = height.div_ceil(TILE);
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); (tiles_x * tiles_y) as usize];
    let tile_columns = i64::from(TILE) * frame.per_pixel;
    let tile_rows = i64::from(TILE);
    for (index, t) in triangles.iter().enumerate() {
        let [x0, x1] = [t.bounds[0], t.bounds[1]].map(|b| (b / tile_columns) as u32);
        let [y0, y1] = [t.bounds[2], t.bounds[3]].map(|b| (b / tile_rows) as u32);
        for ty in y0..=y1 {
            for tx in x0..=x1 {
                bins[(ty * tiles_x + tx) as usize].push(index as u32);
            }
        }
    }

    // Render tiles in parallel and copy them into the image.
    let tiles: Vec<Vec<[f32; 3]>> = bins
        .par_iter()
        .enumerate()
        .map_init(
            || TileBuffers {
                depth: Vec::new(),
                radiance: Vec::new(),
            },
            |buffers, (k, list)| {
                let (tx, ty) = (k as u32 % tiles_x, k as u32 / tiles_x);
                let rect = [
                    tx * TILE,
                    ((tx + 1) * TILE).min(width),
                    ty * TILE,
                    ((ty + 1) * TILE).min(height),
                ];
                render_tile(&frame, &triangles, list, rect, buffers)
            },
        )
        .collect();
    for (k, tile) in tiles.iter().enumerate() {
        let (tx, ty) = (k as u32 % tiles_x, k as u32 / tiles_x);
        let (px0, py0) = (tx * TILE, ty * TILE);
        let tw = (((tx + 1) * TILE).min(width) - px0) as usize;
        for (j, row) in tile.chunks_exact(tw).enumerate() {
            let start = (py0 as usize + j) * width as usize + px0 as usize;
            image.pixels[start..start + tw].copy_from_slice(row);
        }
    }
    (image, report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::{render, render_with_report, RenderSettings};
    use glam::Vec2;
    use std::f32::consts::PI;

    /// A camera at the origin looking along +z (image right = world -x).
    fn camera(vfov_deg: f32, width: u32, height: u32) -> Camera {
        Camera::new(Vec3::ZERO, Vec3::Z, Vec3::Y, vfov_deg, width, height).unwrap()
    }

    fn settings(n: u32) -> RenderSettings {
        RenderSettings {
            samples_per_pixel_side: n,
            exposure: None,
        }
    }

    /// A mesh of triangles given by corners (counter-clockwise from the front) and radiosity.
    fn mesh(triangles: &[([Vec3; 3], [[f32; 3]; 3])]) -> LitMesh {
        let mut m = LitMesh::default();
        for (corners, radiosity) in triangles {
            let base = m.positions.len() as u32;
            let normal = (corners[1] - corners[0])
                .cross(corners[2] - corners[0])
                .normalize();
            m.positions.extend_from_slice(corners);
            m.normals.extend([normal; 3]);
            m.radiosity.extend_from_slice(radiosity);
            m.triangles.push([base, base + 1, base + 2]);
        }
        m
    }

    /// A quad `a b c d` (counter-clockwise from the front) as two triangles sharing `a c`.
    fn quad(c: [Vec3; 4], b: [[f32; 3]; 4]) -> LitMesh {
        let mut m = mesh(&[]);
        m.positions.extend_from_slice(&c);
        let normal = (c[1] - c[0]).cross(c[2] - c[0]).normalize();
        m.normals.extend([normal; 4]);
        m.radiosity.extend_from_slice(&b);
        m.triangles = vec![[0, 1, 2], [0, 2, 3]];
        m
    }

    /// A quad facing the camera of [`camera`] at depth `z`, world x in `[x0, x1]` (image left
    /// is +x), y in `[y0, y1]`.
    fn facing_quad(x0: f32, x1: f32, y0: f32, y1: f32, z: f32, b: [f32; 3]) -> LitMesh {
        quad(
            [
                Vec3::new(x1, y0, z),
                Vec3::new(x0, y0, z),
                Vec3::new(x0, y1, z),
                Vec3::new(x1, y1, z),
            ],
            [b; 4],
        )
    }

    #[test]
    fn constant_quad_filling_view_gives_exactly_b_over_pi() {
        let b = [1.0, 2.5, 7.0];
        let m = facing_quad(-10.0, 10.0, -10.0, 10.0, 2.0, b);
        let cam = camera(60.0, 40, 30);
        for n in [1, 3, 4] {
            let image = render(&m, &cam, &settings(n)).unwrap();
            let expected = b.map(|c| c / PI);
            assert!(image.pixels.iter().all(|&p| p == expected), "n = {n}");
        }
    }

    #[test]
    fn back_side_is_black_and_still_occludes() {
        let cam = camera(60.0, 24, 24);
        // Reverse the winding: the camera sees the back side.
        let mut m = facing_quad(-10.0, 10.0, -10.0, 10.0, 2.0, [5.0; 3]);
        m.triangles = vec![[0, 2, 1], [0, 3, 2]];
        let (image, report) = render_with_report(&m, &cam, &settings(2)).unwrap();
        assert_eq!(report.back_facing, 2);
        assert!(image.pixels.iter().all(|&p| p == [0.0; 3]));
        // A front-facing quad behind it stays hidden; in front of it, it shows.
        let behind = facing_quad(-10.0, 10.0, -10.0, 10.0, 3.0, [1.0; 3]);
        let mut both = m.clone();
        let base = both.positions.len() as u32;
        both.positions.extend(&behind.positions);
        both.normals.extend(&behind.normals);
        both.radiosity.extend(&behind.radiosity);
        both.triangles
            .extend(behind.triangles.iter().map(|t| t.map(|i| i + base)));
        let image = render(&both, &cam, &settings(2)).unwrap();
        assert!(image.pixels.iter().all(|&p| p == [0.0; 3]));
        for p in both.positions.iter_mut().skip(base as usize) {
            p.z = 1.0;
        }
        let image = render(&both, &cam, &settings(2)).unwrap();
        assert!(image.pixels.iter().all(|&p| p == [1.0 / PI; 3]));
    }

    #[test]
    fn quad_covering_half_the_view_covers_half_the_pixels() {
        let cam = camera(60.0, 40, 30);
        let n = 3;
        // The sheared pattern resolves axis-aligned edges to 1/9 pixel (a 3x3 grid: 1/3).
        let tolerance = 1.0 / (n * n) as f32;
        // Aligned with the pixel grid (x = 0 is the image centre) and not (x = 0.37).
        for edge_x in [0.0f32, 0.37] {
            let m = facing_quad(edge_x, 10.0, -10.0, 10.0, 2.0, [PI; 3]);
            let image = render(&m, &cam, &settings(n)).unwrap();
            // World +x is image left: the quad covers columns [0, edge).
            let edge = cam.project(Vec3::new(edge_x, 0.0, 2.0)).unwrap().x;
            for y in 0..cam.height {
                let covered: f32 = (0..cam.width).map(|x| image.pixel(x, y)[0]).sum();
                assert!(
                    (covered - edge).abs() <= tolerance,
                    "row {y}: {covered} vs {edge}"
                );
            }
            if edge_x == 0.0 {
                let total: f32 = image.pixels.iter().map(|p| p[0]).sum();
                assert_eq!(total, (cam.width * cam.height / 2) as f32);
                assert_eq!(image.pixel(19, 0), [1.0; 3]);
                assert_eq!(image.pixel(20, 29), [0.0; 3]);
            }
        }
        // A horizontal edge: the quad covers the rows above world y = 0.123.
        let m = facing_quad(-10.0, 10.0, 0.123, 10.0, 2.0, [PI; 3]);
        let image = render(&m, &cam, &settings(n)).unwrap();
        let edge = cam.project(Vec3::new(0.0, 0.123, 2.0)).unwrap().y;
        for x in 0..cam.width {
            let covered: f32 = (0..cam.height).map(|y| image.pixel(x, y)[0]).sum();
            assert!(
                (covered - edge).abs() <= tolerance,
                "column {x}: {covered} vs {edge}"
            );
        }
    }

    #[test]
    fn interpolation_is_perspective_correct() {
        // A floor quad y = -1 from z = 1.5 to 20 with B = z: linear in world space.
        let cam = camera(90.0, 64, 64);
        let (z0, z1) = (1.5f32, 20.0f32);
        let c = [
            Vec3::new(3.0, -1.0, z0),
            Vec3::new(-3.0, -1.0, z0),
            Vec3::new(-3.0, -1.0, z1),
            Vec3::new(3.0, -1.0, z1),
        ];
        let m = quad(c, c.map(|p| [p.z; 3]));
        let image = render(&m, &cam, &settings(1)).unwrap();
        let screen = c.map(|p| cam.project(p).unwrap());
        let mut checked = 0;
        for y in (36..64).step_by(3) {
            for x in (4..60).step_by(5) {
                let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                let dir = cam.ray_direction(centre).unwrap();
                let hit = dir * (-1.0 / dir.y);
                if hit.x.abs() > 2.9 || hit.z < z0 + 0.1 || hit.z > z1 - 0.5 {
                    continue;
                }
                let expected = hit.z / PI;
                let got = image.pixel(x, y)[0];
                assert!(
                    (got - expected).abs() <= 2e-5 * expected,
                    "pixel ({x}, {y}): {got} vs {expected}"
                );
                // The affine (screen-space linear) answer is far off, so the test tells them
                // apart.
                let affine = [[0, 1, 2], [0, 2, 3]]
                    .iter()
                    .find_map(|t| {
                        let [a, b, d] = t.map(|i| screen[i]);
                        let area = (b - a).perp_dot(d - a);
                        let l1 = (centre - a).perp_dot(d - a) / area;
                        let l2 = (b - a).perp_dot(centre - a) / area;
                        let l0 = 1.0 - l1 - l2;
                        (l0.min(l1).min(l2) >= 0.0)
                            .then(|| (l0 * c[t[0]].z + l1 * c[t[1]].z + l2 * c[t[2]].z) / PI)
                    })
                    .unwrap();
                assert!(
                    (affine - expected).abs() > 0.05 * expected,
                    "pixel ({x}, {y}): affine {affine} too close to {expected}"
                );
                checked += 1;
            }
        }
        assert!(checked > 30, "only {checked} pixels checked");
    }

    #[test]
    fn triangle_through_the_eye_plane_is_clipped_at_the_near_plane() {
        let cam = camera(90.0, 64, 64);
        // A floor triangle (front side up, towards the eye) from z = 3 to z = -1 behind the eye.
        let m = mesh(&[(
            [
                Vec3::new(-1.0, -0.5, 3.0),
                Vec3::new(1.0, -0.5, 3.0),
                Vec3::new(0.0, -0.5, -1.0),
            ],
            [[PI; 3]; 3],
        )]);
        let (image, report) = render_with_report(&m, &cam, &settings(1)).unwrap();
        assert!(
            report.screen_triangles >= 2 && report.back_facing == 0,
            "{report:?}"
        );
        // The floor never shows above the horizon; unclipped, the vertex behind the eye would
        // project there.
        assert!((0..32 * 64).all(|i| image.pixels[i] == [0.0; 3]));
        // Straight down the floor is seen at z ~ 0.51, inside the triangle; the bottom corners
        // are outside it.
        assert_eq!(image.pixel(32, 63), [1.0; 3]);
        assert_eq!(image.pixel(0, 63), [0.0; 3]);
        assert_eq!(image.pixel(63, 63), [0.0; 3]);
        // Lit pixels are in front of the eye and inside the triangle.
        let lit = image.pixels.iter().filter(|p| p[0] > 0.0).count();
        assert!(lit > 200, "{lit}");

        // Entirely behind the eye, or edge-on through it: nothing, and no panic.
        for corners in [
            [
                Vec3::new(-1.0, -0.5, -3.0),
                Vec3::new(1.0, -0.5, -3.0),
                Vec3::new(0.0, -0.5, -1.0),
            ],
            [
                Vec3::new(-1.0, 0.0, 3.0),
                Vec3::new(1.0, 0.0, 3.0),
                Vec3::new(0.0, 0.0, -1.0),
            ],
            [
                Vec3::ZERO,
                Vec3::new(1.0, 0.0, 1.0),
                Vec3::new(0.0, 1.0, 1.0),
            ],
        ] {
            let m = mesh(&[(corners, [[1.0; 3]; 3])]);
            let image = render(&m, &cam, &settings(2)).unwrap();
            assert!(image.pixels.iter().all(|&p| p == [0.0; 3]));
        }
    }

    #[test]
    fn shared_edges_cover_every_sample_exactly_once() {
        // A fan around the view centre with spokes through sample centres (horizontal,
        // vertical, diagonal: ties for the fill rule) and odd slopes, reaching far outside the
        // view (so the guard band clips the shared spokes).
        let cam = camera(90.0, 63, 63);
        let spokes = [
            (10.0, 0.0),
            (10.0, 10.0),
            (0.0, 10.0),
            (-7.0, 10.0),
            (-10.0, 3.0),
            (-10.0, -10.0),
            (0.0, -10.0),
            (4.0, -10.0),
            (10.0, -3.3),
        ];
        let centre = Vec3::new(0.0, 0.0, 1.0);
        let point = |(x, y): (f32, f32)| Vec3::new(x, y, 1.0);
        let triangles: Vec<_> = (0..spokes.len())
            .map(|i| {
                let (a, b) = (spokes[i], spokes[(i + 1) % spokes.len()]);
                // Decreasing angle about +z is counter-clockwise seen from the eye.
                ([centre, point(b), point(a)], [[PI; 3]; 3])
            })
            .collect();
        let n = 3;
        let mut coverage = vec![0.0f32; 63 * 63];
        for t in &triangles {
            let image = render(&mesh(&[*t]), &cam, &settings(n)).unwrap();
            for (sum, p) in coverage.iter_mut().zip(&image.pixels) {
                *sum += p[0];
            }
        }
        let holes = coverage.iter().filter(|&&c| c < 1.0 - 1e-6).count();
        let doubles = coverage.iter().filter(|&&c| c > 1.0 + 1e-6).count();
        assert_eq!((holes, doubles), (0, 0));
        // Drawn together, every pixel is fully covered.
        let image = render(&mesh(&triangles), &cam, &settings(n)).unwrap();
        assert!(image.pixels.iter().all(|&p| p == [1.0; 3]));
    }

    #[test]
    fn output_does_not_depend_on_thread_count() {
        // Overlapping random triangles with varying radiosity.
        let mut state = 12345u64;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let triangles: Vec<_> = (0..300)
            .map(|_| {
                let c = Vec3::new(next() * 4.0 - 2.0, next() * 4.0 - 2.0, next() * 4.0 + 0.5);
                let corner = |c: Vec3, s: &mut dyn FnMut() -> f32| {
                    c + Vec3::new(s() - 0.5, s() - 0.5, s() - 0.5)
                };
                let p = [
                    corner(c, &mut next),
                    corner(c, &mut next),
                    corner(c, &mut next),
                ];
                (
                    p,
                    [[next(), next(), next()], [next(); 3], [1.0, 0.0, next()]],
                )
            })
            .collect();
        let m = mesh(&triangles);
        let cam = camera(70.0, 100, 75);
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| render(&m, &cam, &settings(3)).unwrap())
        };
        let one = run(1);
        assert_eq!(one, run(3));
        assert!(one.pixels.iter().filter(|p| p[0] > 0.0).count() > 1000);
    }

    /// Times a 512x512 frame, 3x3 samples, of a ~20k-triangle room on one thread.
    /// Run with `cargo test --release -- --ignored --nocapture render_time`.
    #[test]
    #[ignore = "timing"]
    fn render_time_512_single_thread() {
        // A box room 0.556 m wide around the Cornell camera's view, 42x42 quads per wall.
        let k = 42;
        let mut m = LitMesh::default();
        let size = 0.556f32;
        let walls: [(Vec3, Vec3, Vec3); 5] = [
            (Vec3::ZERO, Vec3::X, Vec3::Z),                // floor
            (Vec3::new(0.0, size, 0.0), Vec3::Z, Vec3::X), // ceiling
            (Vec3::new(0.0, 0.0, size), Vec3::X, Vec3::Y), // back
            (Vec3::ZERO, Vec3::Y, Vec3::Z),                // x = 0
            (Vec3::new(size, 0.0, 0.0), Vec3::Z, Vec3::Y), // x = size
        ];
        for (origin, u, v) in walls {
            let base = m.positions.len() as u32;
            for j in 0..=k {
                for i in 0..=k {
                    let p = origin + (u * i as f32 + v * j as f32) * (size / k as f32);
                    m.positions.push(p);
                    m.normals.push(u.cross(v));
                    m.radiosity.push([p.x + 0.1, p.y + 0.1, p.z + 0.1]);
                }
            }
            for j in 0..k {
                for i in 0..k {
                    let a = base + j * (k + 1) + i;
                    m.triangles.push([a, a + 1, a + k + 2]);
                    m.triangles.push([a, a + k + 2, a + k + 1]);
                }
            }
        }
        let cam = Camera::cornell_box();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let best = (0..5)
            .map(|_| {
                pool.install(|| {
                    render_with_report(&m, &cam, &settings(3))
                        .unwrap()
                        .1
                        .seconds
                })
            })
            .fold(f64::INFINITY, f64::min);
        println!(
            "{} triangles, 512x512, 3x3 spp, 1 thread: {best:.4} s",
            m.triangles.len()
        );
        assert!(best < 1.0);
    }
}
