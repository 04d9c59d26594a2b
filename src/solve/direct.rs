//! Direct solution by LU factorization with partial pivoting (faer), one factorization per
//! distinct reflectance channel of `M = I - diag(rho) F`, factored in place (one matrix copy
//! per factorization). The factorization is kept: a new emission vector costs two
//! triangular solves, without recomputing form factors or refactoring (relighting).

use super::{Channels, System};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::lu::partial_pivoting::{factor, solve};
use faer::perm::PermRef;
use faer::{Mat, Par};

/// LU factors of `I - diag(rho_c) F` for each RGB channel.
#[derive(Clone, Debug)]
pub struct Factorization {
    /// Distinct factorizations; channels with equal reflectance share one.
    factors: Vec<Lu>,
    /// Which factorization each channel uses.
    channel: [usize; 3],
}

#[derive(Clone, Debug)]
struct Lu {
    lu: Mat<f64>,
    forward: Vec<usize>,
    inverse: Vec<usize>,
}

impl Factorization {
    /// Bytes needed to factor a system of `n` elements with `distinct` different
    /// reflectance channels.
    pub fn bytes_for(n: usize, distinct: usize) -> u64 {
        8 * (n as u64) * (n as u64) * distinct as u64
    }

    /// Number of distinct reflectance channels of a system (1 to 3).
    pub fn distinct_channels(system: &System) -> usize {
        Self::channel_map(system).iter().copied().max().unwrap_or(0) + 1
    }

    fn channel_map(system: &System) -> [usize; 3] {
        let column = |c: usize| system.reflectance.iter().map(move |r| r[c]);
        let mut map = [0, 1, 2];
        let mut next = 0;
        for c in 0..3 {
            map[c] = (0..c).find(|&d| column(d).eq(column(c))).map_or_else(
                || {
                    next += 1;
                    next - 1
                },
                |d| map[d],
            );
        }
        map
    }

    /// Factors the system's matrix.
    pub fn new(system: &System) -> Self {
        let n = system.len();
        let channel = Self::channel_map(system);
        let mut factors = Vec::new();
        for c in 0..3 {
            if channel[c] < factors.len() {
                continue;
            }
            let ff = system.form_factors;
            let mut lu = Mat::<f64>::from_fn(n, n, |i, j| {
                let m = -system.reflectance[i][c] * ff.get(i, j) as f64;
                if i == j {
                    1.0 + m
                } else {
                    m
                }
            });
            let mut forward = vec![0usize; n];
            let mut inverse = vec![0usize; n];
            let par = Par::Seq;
            let mut buffer = MemBuffer::new(factor::lu_in_place_scratch::<usize, f64>(
                n,
                n,
                par,
                Default::default(),
            ));
            factor::lu_in_place(
                lu.as_mut(),
                &mut forward,
                &mut inverse,
                par,
                MemStack::new(&mut buffer),
                Default::default(),
            );
            factors.push(Lu {
                lu,
                forward,
                inverse,
            });
        }
        Factorization { factors, channel }
    }

    /// Radiosity for a new emission vector (exitance per element, W/m^2).
    pub fn solve(&self, emission: &[[f64; 3]]) -> Vec<[f64; 3]> {
        super::to_rows(&self.solve_channels(emission))
    }

    pub(super) fn solve_channels(&self, emission: &[[f64; 3]]) -> Channels {
        let n = emission.len();
        std::array::from_fn(|c| {
            let f = &self.factors[self.channel[c]];
            let mut rhs = Mat::<f64>::from_fn(n, 1, |i, _| emission[i][c]);
            let par = Par::Seq;
            let mut buffer = MemBuffer::new(solve::solve_in_place_scratch::<usize, f64>(n, 1, par));
            // The permutation arrays come from lu_in_place, so they are valid inverses.
            let perm = PermRef::new_checked(&f.forward, &f.inverse, n);
            solve::solve_in_place(
                f.lu.as_ref(),
                f.lu.as_ref(),
                perm,
                rhs.as_mut(),
                par,
                MemStack::new(&mut buffer),
            );
            (0..n).map(|i| rhs[(i, 0)]).collect()
        })
    }
}
