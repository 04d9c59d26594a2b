//! Points on elements: receiver quadrature (midpoint rule on a regular split) and
//! stratified jittered samples for shadow rays, with a small seeded generator so that every
//! pair draws the same numbers whatever the thread count.

use glam::DVec3;

/// SplitMix64: tiny, fast, and good enough to jitter strata.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator for one (seed, a, b) triple, e.g. a receiver-source pair.
    pub fn for_pair(seed: u64, a: u64, b: u64) -> Self {
        let mut r = Rng(seed
            ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F));
        r.next_u64();
        r
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Maps (u, v) in the unit square to a point of a triangle or quad (bilinear for quads;
/// for triangles the area-preserving square-to-triangle map).
pub fn map_to_element(corners: &[DVec3], u: f64, v: f64) -> DVec3 {
    if corners.len() == 4 {
        (1.0 - u) * (1.0 - v) * corners[0]
            + u * (1.0 - v) * corners[1]
            + u * v * corners[2]
            + (1.0 - u) * v * corners[3]
    } else {
        let su = u.sqrt();
        let (b1, b2) = (su * (1.0 - v), su * v);
        corners[0] * (1.0 - b1 - b2) + corners[1] * b1 + corners[2] * b2
    }
}

/// Quadrature points and weights (summing to 1) for the area average over an element:
/// the centroids of an `m x m` split (quads) or of `m^2` similar triangles (triangles),
/// weighted by their areas. `m = 1` is the element centroid.
pub fn receiver_points(corners: &[DVec3], m: usize, out: &mut Vec<(DVec3, f64)>) {
    out.clear();
    let m = m.max(1);
    if corners.len() == 4 {
        let mut total = 0.0;
        for j in 0..m {
            for i in 0..m {
                let at = |a: usize, b: usize| {
                    map_to_element(corners, a as f64 / m as f64, b as f64 / m as f64)
                };
                let c = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
                let w = 0.5
                    * ((c[1] - c[0]).cross(c[2] - c[0]).length()
                        + (c[2] - c[0]).cross(c[3] - c[0]).length());
                out.push((crate::mesh::polygon_centroid(&c), w));
                total += w;
            }
        }
        for p in out.iter_mut() {
            p.1 /= total;
        }
        return;
    }
    let (a, b, c) = (corners[0], corners[1], corners[2]);
    let at =
        |i: usize, j: usize| a + (b - a) * (i as f64 / m as f64) + (c - a) * (j as f64 / m as f64);
    let w = 1.0 / (m * m) as f64;
    for j in 0..m {
        for i in 0..m - j {
            out.push(((at(i, j) + at(i + 1, j) + at(i, j + 1)) / 3.0, w));
            if i + j + 1 < m {
                out.push(((at(i + 1, j) + at(i + 1, j + 1) + at(i, j + 1)) / 3.0, w));
            }
        }
    }
}

/// `count` stratified jittered points on an element (a `k x k` grid of strata with
/// `k = ceil(sqrt(count))`, visited in a random order so that any prefix is spread out).
pub fn stratified_points(corners: &[DVec3], count: usize, rng: &mut Rng, out: &mut Vec<DVec3>) {
    out.clear();
    // The smallest k with k^2 >= count (integers: `ceil` is a library call on the baseline
    // target, and this runs for every shadow-ray batch).
    let k = (1..).find(|k| k * k >= count).unwrap_or(1);
    let strata = k * k;
    // Random offset and odd stride make a permutation of the strata.
    let start = (rng.next_u64() % strata as u64) as usize;
    let stride = largest_coprime_stride(strata, rng);
    // The stratum `start + s * stride (mod k^2)` as base-k digits (i, j), stepped without
    // division.
    let (mut i, mut j) = (start % k, start / k);
    let (si, sj) = (stride % k, stride / k);
    // One division for all the points: two per point took a fifth of this function.
    let cell = 1.0 / k as f64;
    for _ in 0..count {
        let u = (i as f64 + rng.next_f64()) * cell;
        let v = (j as f64 + rng.next_f64()) * cell;
        out.push(map_to_element(corners, u, v));
        i += si;
        j += sj;
        if i >= k {
            i -= k;
            j += 1;
        }
        if j >= k {
            j -= k;
        }
    }
}

fn largest_coprime_stride(n: usize, rng: &mut Rng) -> usize {
    if n <= 2 {
        return 1;
    }
    loop {
        let s = 1 + (rng.next_u64() % (n as u64 - 1)) as usize;
        if gcd(s, n) == 1 {
            return s;
        }
    }
}

/// Greatest common divisor, by Stein's binary method: shifts and subtractions, no division
/// (it runs for every shadow-ray batch).
pub(crate) fn gcd(mut a: usize, mut b: usize) -> usize {
    if a == 0 || b == 0 {
        return a | b;
    }
    let shift = (a | b).trailing_zeros();
    a >>= a.trailing_zeros();
    loop {
        b >>= b.trailing_zeros();
        if a > b {
            std::mem::swap(&mut a, &mut b);
        }
        b -= a;
        if b == 0 {
            return a << shift;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quadrature_integrates_linear_functions_exactly() {
        let quad = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(1.5, 1.0, 0.0),
            DVec3::new(0.2, 1.2, 0.0),
        ];
        let tri = [
            DVec3::ZERO,
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.3, 0.8, 0.0),
        ];
        let mut pts = Vec::new();
        for corners in [&quad[..], &tri[..]] {
            let centroid = crate::mesh::polygon_centroid(corners);
            for m in 1..4 {
                receiver_points(corners, m, &mut pts);
                let mean: DVec3 = pts.iter().map(|(p, w)| *p * *w).sum();
                let wsum: f64 = pts.iter().map(|(_, w)| w).sum();
                assert!((wsum - 1.0).abs() < 1e-12);
                assert!(mean.distance(centroid) < 1e-12, "m={m}");
            }
        }
    }

    #[test]
    fn strata_are_each_used_once() {
        let square = [DVec3::ZERO, DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y];
        let mut pts = Vec::new();
        for k in 2..=6 {
            for seed in 0..50 {
                let mut rng = Rng::for_pair(seed, 1, 2);
                stratified_points(&square, k * k, &mut rng, &mut pts);
                let mut seen = vec![0; k * k];
                for p in &pts {
                    let cell = |x: f64| (x * k as f64) as usize;
                    seen[cell(p.x) + k * cell(p.y)] += 1;
                }
                assert_eq!(seen, vec![1; k * k], "{k} x {k} strata, seed {seed}");
            }
        }
    }

    #[test]
    fn binary_gcd_agrees_with_the_largest_common_divisor() {
        for a in 0..80 {
            for b in 0..80 {
                let largest = (1..=a.max(b)).rev().find(|d| a % d == 0 && b % d == 0);
                assert_eq!(gcd(a, b), largest.unwrap_or(0), "gcd({a}, {b})");
            }
        }
    }
}
