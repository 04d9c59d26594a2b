//! Geometry hygiene of input faces: what [`SceneBuilder::build`](super::SceneBuilder::build)
//! keeps, splits, drops and warns about.
//!
//! Lengths are compared with one tolerance for the whole scene, `tol = 1e-6 * D`, `D` the
//! diagonal of the bounding box of every input vertex: about 16 steps of f32 resolution at
//! coordinates of the scene's size, so anything closer is rounding, not geometry. For each
//! face, in order:
//!
//! 1. vertices within `tol` of the one before are merged (the last with the first too), and
//!    spikes (a vertex where the boundary runs out and straight back) removed;
//! 2. a face whose vertices all lie within `tol` of one line (repeated points, collinear
//!    slivers, zero area) is **dropped** and counted;
//! 3. a convex face is kept whole if planar (every vertex within `max(1e-5 L, tol)` of its
//!    plane, `L` the face's size) and split into a fan of triangles from its first vertex
//!    otherwise (the OBJ reading of a warped quad), or from the vertex an earlier face of
//!    the same vertices was fanned from (the back of a two-sided surface);
//! 4. a face that is not convex is rejected if its boundary crosses or touches itself, and
//!    otherwise triangulated by ear clipping in its plane ([`super::triangulate`]).
//!
//! Faces that coincide with an earlier face (the same vertices in the same cyclic order,
//! either winding, positions quantised to `tol`) are counted and warned about, found in
//! O(n) by hashing a canonical form of each face.

use super::triangulate;
use glam::{DVec3, Vec3};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// The scene's length tolerance as a fraction of its bounding-box diagonal.
pub const LENGTH_TOLERANCE: f64 = 1e-6;

/// A face after merging repeated vertices and removing spikes.
#[derive(Default)]
pub(super) struct Cleaned {
    /// Remaining vertices, exactly as input.
    pub points: Vec<DVec3>,
    /// Position of each remaining vertex in the input face, from 0.
    pub input: Vec<usize>,
}

/// Merges vertices within `tol` of the previous one and removes spikes, into `out` (whose
/// storage is reused from face to face).
pub(super) fn clean(vertices: &[Vec3], tol: f64, out: &mut Cleaned) {
    let Cleaned { points, input } = out;
    points.clear();
    input.clear();
    for (i, v) in vertices.iter().enumerate() {
        let p = v.as_dvec3();
        if points.last().is_some_and(|q| (p - *q).length() <= tol) {
            continue;
        }
        points.push(p);
        input.push(i);
    }
    // Spikes and wrap-around repeats can appear after each removal: repeat until stable.
    loop {
        let n = points.len();
        if n < 3 {
            break;
        }
        if (points[n - 1] - points[0]).length() <= tol {
            points.pop();
            input.pop();
            continue;
        }
        if n == 3 {
            // A triangle with a spike is collinear, which `split` finds anyway.
            break;
        }
        let spike = (0..n).find(|&k| {
            let (a, m, b) = (points[(k + n - 1) % n], points[k], points[(k + 1) % n]);
            let out = m - a;
            out.cross(b - a).length() <= tol * out.length() && out.dot(b - m) < 0.0
        });
        match spike {
            Some(k) => {
                points.remove(k);
                input.remove(k);
                // The neighbours of a removed spike may now coincide.
                let n = points.len();
                if n >= 2 {
                    let (prev, next) = ((k + n - 1) % n, k % n);
                    if prev != next && (points[prev] - points[next]).length() <= tol {
                        points.remove(next);
                        input.remove(next);
                    }
                }
            }
            None => break,
        }
    }
}

/// What becomes of one face.
#[derive(Debug, PartialEq)]
pub(super) enum Split {
    /// All vertices within the tolerance of a line: dropped.
    Degenerate,
    /// A planar convex polygon, kept whole (the cleaned vertices).
    Convex,
    /// A non-planar convex polygon, as a fan of triangles from its first vertex.
    Fan(Vec<Vec<Vec3>>),
    /// A simple non-convex polygon, as triangles by ear clipping.
    Triangulated(Vec<Vec<Vec3>>),
}

/// Decides what becomes of a cleaned face; the error says why it cannot be used.
pub(super) fn split(face: &Cleaned, tol: f64) -> Result<Split, String> {
    let v = &face.points;
    let n = v.len();
    if n < 3 {
        return Ok(Split::Degenerate);
    }
    // Degenerate when every vertex is within `tol` of the line from the first vertex to the
    // farthest one.
    let far = (1..n)
        .max_by(|&i, &j| (v[i] - v[0]).length().total_cmp(&(v[j] - v[0]).length()))
        .unwrap_or(0);
    let size = (v[far] - v[0]).length();
    if size <= tol {
        return Ok(Split::Degenerate);
    }
    let axis = (v[far] - v[0]) / size;
    let off_axis = |p: DVec3| (p - v[0]).cross(axis).length();
    let widest = (0..n)
        .max_by(|&i, &j| off_axis(v[i]).total_cmp(&off_axis(v[j])))
        .unwrap_or(0);
    if off_axis(v[widest]) <= tol {
        return Ok(Split::Degenerate);
    }
    if n == 3 {
        // A triangle that is not degenerate is planar, convex and simple.
        return Ok(Split::Convex);
    }
    // The plane: Newell's normal, unless the face's parts cancel out (a bow-tie), then the
    // plane through the first, farthest and widest vertices.
    let newell = newell_f64(v);
    let thin = newell.length() < tol * size;
    let normal = if thin {
        (v[far] - v[0]).cross(v[widest] - v[0])
    } else {
        newell
    };
    let unit = normal.normalize();
    let flatness = (1e-5 * size).max(tol);
    let planar = v.iter().all(|p| (*p - v[0]).dot(unit).abs() <= flatness);
    let plane = triangulate::project(v, normal);
    let as_vec3 = |i: usize| v[i].as_vec3();
    if !thin && triangulate::is_convex(&plane, tol) {
        if planar {
            return Ok(Split::Convex);
        }
        let fan = (1..n - 1)
            .filter(|&k| {
                let longest = (v[k] - v[0]).length().max((v[k + 1] - v[0]).length());
                (v[k] - v[0]).cross(v[k + 1] - v[0]).length() > tol * longest
            })
            .map(|k| vec![as_vec3(0), as_vec3(k), as_vec3(k + 1)])
            .collect();
        return Ok(Split::Fan(fan));
    }
    if let Some((i, j)) = triangulate::self_intersection(&plane, tol) {
        let number = |k: usize| face.input[k % n] + 1;
        return Err(format!(
            "self-intersecting polygon: edges {}-{} and {}-{} meet (vertices numbered from 1 \
             in the face's order)",
            number(i),
            number(i + 1),
            number(j),
            number(j + 1)
        ));
    }
    if thin {
        // Simple, but thinner than the tolerance everywhere.
        return Ok(Split::Degenerate);
    }
    let triangles = triangulate::ear_clip(&plane, tol)
        .ok_or_else(|| format!("non-convex polygon with {n} vertices could not be triangulated"))?;
    if triangles.is_empty() {
        return Ok(Split::Degenerate);
    }
    Ok(Split::Triangulated(
        triangles
            .into_iter()
            .map(|t| t.iter().map(|&i| as_vec3(i)).collect())
            .collect(),
    ))
}

/// Twice the area vector of a polygon, relative to its first vertex (Newell's method, which
/// does not depend on the origin; relative coordinates keep f64 rounding to the polygon's
/// own size).
pub(super) fn newell_f64(v: &[DVec3]) -> DVec3 {
    let mut n = DVec3::ZERO;
    for k in 1..v.len().saturating_sub(1) {
        n += (v[k] - v[0]).cross(v[k + 1] - v[0]);
    }
    n
}

/// Finds faces that coincide with an earlier one: each face's canonical form is hashed as
/// it is added, and equal hashes are found by sorting once at the end (sequential memory
/// access, faster than a hash table at a million faces).
pub(super) struct Duplicates {
    quantum: f64,
    keys: Vec<[i64; 3]>,
    /// (canonical hash, face number, whether the canonical form runs reversed).
    hashes: Vec<(u128, u32, bool)>,
    /// The first vertex (on the grid) of each face fanned so far, by canonical hash.
    fans: FastMap<u128, [i64; 3]>,
}

impl Duplicates {
    /// Positions are compared on a grid of `quantum` (m); room for `faces` faces.
    pub fn new(quantum: f64, faces: usize) -> Self {
        Duplicates {
            quantum,
            keys: Vec::new(),
            hashes: Vec::with_capacity(faces),
            fans: FastMap::default(),
        }
    }

    /// Where a warped face is to be fanned from: the vertex an earlier face of the same
    /// vertices (either winding) was fanned from, if any, else its own first, which is
    /// remembered. A two-sided warped surface (each face twice, back to back) then splits
    /// into the same triangles on both sides; along crossing diagonals the back lies in
    /// front of the face in places, where a point of it sees the face's twin fill its
    /// hemisphere. (Fanning every face from a canonical vertex would do as well, but would
    /// move the diagonal of single warped faces, as the Cornell box's red wall, away from
    /// the first vertex's, the OBJ reading of a warped quad.)
    pub fn fan_start(&mut self, points: &[DVec3]) -> usize {
        self.quantise(points);
        let (hash, _) = canonical_hash(&self.keys);
        match self.fans.get(&hash) {
            Some(first) => self.keys.iter().position(|k| k == first).unwrap_or(0),
            None => {
                self.fans.insert(hash, self.keys[0]);
                0
            }
        }
    }

    fn quantise(&mut self, points: &[DVec3]) {
        self.keys.clear();
        for p in points {
            let q = (*p / self.quantum).round();
            self.keys.push([q.x as i64, q.y as i64, q.z as i64]);
        }
    }

    /// Adds a face.
    pub fn add(&mut self, points: &[DVec3]) {
        self.quantise(points);
        let (hash, reversed) = canonical_hash(&self.keys);
        let number = self.hashes.len() as u32;
        self.hashes.push((hash, number, reversed));
    }

    /// Faces that coincide with an earlier face, and how many of those have the opposite
    /// winding to the first of their kind.
    pub fn count(mut self) -> (usize, usize) {
        self.hashes.sort_unstable();
        let (mut count, mut reversed) = (0, 0);
        for run in self.hashes.chunk_by(|a, b| a.0 == b.0) {
            count += run.len() - 1;
            reversed += run[1..].iter().filter(|f| f.2 != run[0].2).count();
        }
        (count, reversed)
    }
}

/// Hash of a closed loop of points that is the same for every starting point and both
/// directions: the sequence from the smallest point, in the direction whose second point
/// is smaller. Also says whether that direction is the reverse of the input's.
fn canonical_hash(keys: &[[i64; 3]]) -> (u128, bool) {
    let n = keys.len();
    let start = (0..n).min_by_key(|&i| keys[i]).unwrap_or(0);
    let forward = |k: usize| keys[(start + k) % n];
    let backward = |k: usize| keys[(start + n - k) % n];
    let reversed = (1..n)
        .map(|k| backward(k).cmp(&forward(k)))
        .find(|o| o.is_ne())
        .is_some_and(|o| o.is_lt());
    // Two independent 64-bit hashes: a collision of both is beyond any scene's size.
    let mut halves = [
        0x9e37_79b9_7f4a_7c15_u64 ^ n as u64,
        0xd1b5_4a32_d192_ed03 ^ n as u64,
    ];
    for k in 0..n {
        let key = if reversed { backward(k) } else { forward(k) };
        for (lane, half) in halves.iter_mut().enumerate() {
            for c in key {
                *half = mix(*half ^ (c as u64).wrapping_add(lane as u64));
            }
        }
    }
    (((halves[0] as u128) << 64) | halves[1] as u128, reversed)
}

/// The SplitMix64 finaliser: a bijection of u64 that spreads every input bit.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A hash map for the integer keys of geometry (welded positions, hashes): several times
/// faster than the default SipHash, whose resistance to chosen keys a scene does not need.
pub(super) type FastMap<K, V> = HashMap<K, V, BuildHasherDefault<WordHasher>>;

/// Hashes integer words through [`mix`].
#[derive(Default)]
pub(super) struct WordHasher(u64);

impl Hasher for WordHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.write_u64(u64::from_le_bytes(word));
        }
    }

    fn write_u64(&mut self, i: u64) {
        self.0 = mix(self.0 ^ i);
    }

    fn write_i64(&mut self, i: i64) {
        self.write_u64(i as u64);
    }

    fn write_usize(&mut self, i: usize) {
        self.write_u64(i as u64);
    }

    fn write_u128(&mut self, i: u128) {
        self.write_u64(i as u64);
        self.write_u64((i >> 64) as u64);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn face(v: &[(f32, f32, f32)]) -> Vec<Vec3> {
        v.iter().map(|&(x, y, z)| Vec3::new(x, y, z)).collect()
    }

    #[test]
    fn cleaning_merges_repeats_and_removes_spikes() {
        let tol = 1e-6;
        // Repeated first/last vertex, a near-repeat, and a spike out to (3, 0, 0).
        let mut c = Cleaned::default();
        clean(
            &face(&[
                (0.0, 0.0, 0.0),
                (1.0, 0.0, 0.0),
                (1.0, 1e-7, 0.0),
                (3.0, 0.0, 0.0),
                (1.0, 0.0, 0.0),
                (1.0, 1.0, 0.0),
                (0.0, 0.0, 0.0),
            ]),
            tol,
            &mut c,
        );
        let kept: Vec<(f64, f64)> = c.points.iter().map(|p| (p.x, p.y)).collect();
        assert_eq!(kept, vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]);
        assert_eq!(c.input, vec![0, 1, 5]);
    }

    fn split_face(v: &[(f32, f32, f32)], tol: f64) -> Result<Split, String> {
        let mut c = Cleaned::default();
        clean(&face(v), tol, &mut c);
        split(&c, tol)
    }

    #[test]
    fn slivers_below_the_tolerance_are_degenerate() {
        let tol = 1e-6;
        let sliver = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.5, 5e-7, 0.0)];
        assert_eq!(split_face(&sliver, tol), Ok(Split::Degenerate));
        // Twice as wide as the tolerance: kept.
        let thin = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.5, 2e-6, 0.0)];
        assert_eq!(split_face(&thin, tol), Ok(Split::Convex));
        // A pentagon with a sliver of a notch is simple but not convex.
        let notched = [
            (0.0, 0.0, 0.0),
            (2.0, 0.0, 0.0),
            (2.0, 1.0, 0.0),
            (1.0, 0.9, 0.0),
            (0.0, 1.0, 0.0),
        ];
        match split_face(&notched, tol) {
            Ok(Split::Triangulated(t)) => assert_eq!(t.len(), 3),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn duplicates_are_found_in_any_rotation_and_winding() {
        let mut d = Duplicates::new(1e-6, 5);
        let quad = [DVec3::ZERO, DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y];
        d.add(&quad);
        d.add(&[quad[2], quad[3], quad[0], quad[1]]);
        d.add(&[quad[3], quad[2], quad[1], quad[0]]);
        // The same points in another order is another polygon.
        d.add(&[quad[0], quad[2], quad[1], quad[3]]);
        d.add(&quad[..3]);
        assert_eq!(d.count(), (2, 1));
    }
}
