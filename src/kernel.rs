//! Wendland C2 kernel in 2D (the paper's "quintic Wendland", section 2.2), support 2h.
//!
//! W(r, h) = alpha (1 - q/2)^4 (2q + 1), q = r/h, alpha = 7 / (4 pi h^2)
//! (Wendland 1995; normalisation for 2D as in Dehnen & Aly 2012, Table 1 with H = 2h).
//!
//! The gradient with respect to particle i, in the paper's convention
//! x_ij = x_j - x_i, is grad_i W_ij = F(r) x_ij with F = -W'(r)/r >= 0: it points along
//! x_ij, towards the neighbour. F has no 1/r singularity, which is why it is what the
//! neighbour lists store.

use std::f64::consts::PI;

/// Support radius in units of h.
pub const SUPPORT: f64 = 2.0;

/// Smoothing length of a pair of particles with different h: the arithmetic mean, the
/// usual symmetrisation for variable-h SPH (e.g. Vacondio et al. 2013). The pair i, j
/// interacts when |x_ij| < 2 h_ij.
///
/// # Why the mean, not the larger h (issue 10, item 4)
/// The paper (sections 2.8 and 2.10) fixes the search, not the pair kernel: its cell
/// grid has "widths equal to the smoothing length of the largest particle", and only
/// neighbours "inside the smoothing circle" are listed. Here the cells are
/// `neighbours::max_support` wide, the largest support in the store, so the search
/// covers the larger support of every pair whichever pair h is used. Of the pair
/// kernels that make the operators symmetric (W_ij = W_ji and grad_i W_ij =
/// -grad_j W_ji, so that the pair lists are mutual and the Laplacian's pair weights
/// are the same seen from both ends), the mean and the maximum are the usual two. The
/// paper's operators (eq. 3's corrected gradient, eq. 5's Laplacian with its corrected
/// normalisation, eqs. 31-34) are corrected per particle with that particle's own
/// moments, so either choice keeps the corrected gradient exact on linear fields across
/// a zone edge (`verification/operators.rs`, `two_size_particles_across_a_zone_edge`).
/// The mean is taken because
/// - the smoothing scale then changes gradually at a size transition: a particle of
///   level k meets a level-(k-1) one at 2 h_ij = (1 + sqrt 3) h_k, between the two
///   supports, where the maximum jumps the fine particle's support from 2 h_k to
///   2 sqrt 3 h_k on the coarse side;
/// - the zones' nesting margin (`zones::nest_margin`) is derived from it: levels k and
///   k - 2 interact within 2 (h_k + 3 h_k) / 2 = 4 h_k, which the margin keeps apart;
///   with the maximum that reach would be 6 h_k and particles two levels apart could
///   meet;
/// - it adds no pairs: on uniform particles both are h, and across an edge the mean
///   lists fewer pairs.
#[inline]
pub fn pair_h(hi: f64, hj: f64) -> f64 {
    0.5 * (hi + hj)
}

/// Kernel value W(r, h).
#[inline]
pub fn w(r: f64, h: f64) -> f64 {
    let q = r / h;
    if q >= SUPPORT {
        return 0.0;
    }
    let a = 7.0 / (4.0 * PI * h * h);
    let t = 1.0 - 0.5 * q;
    let t2 = t * t;
    a * t2 * t2 * (2.0 * q + 1.0)
}

/// F(r, h) = -W'(r)/r, so that grad_i W_ij = F x_ij with x_ij = x_j - x_i.
/// From W' = -5 alpha q (1 - q/2)^3 / h: F = 5 alpha (1 - q/2)^3 / h^2.
#[inline]
pub fn f(r: f64, h: f64) -> f64 {
    let q = r / h;
    if q >= SUPPORT {
        return 0.0;
    }
    let a = 7.0 / (4.0 * PI * h * h);
    let t = 1.0 - 0.5 * q;
    5.0 * a * t * t * t / (h * h)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Integral of W over the plane is 1 (midpoint rule on a polar grid; the integrand
    /// is C2 so 4000 radial cells give ~1e-8).
    #[test]
    fn kernel_integrates_to_one() {
        let h = 0.7;
        let n = 4000;
        let dr = SUPPORT * h / n as f64;
        let s: f64 = (0..n)
            .map(|k| {
                let r = (k as f64 + 0.5) * dr;
                2.0 * PI * r * w(r, h) * dr
            })
            .sum();
        assert!((s - 1.0).abs() < 1e-7, "integral {s}");
    }

    /// F matches -W'(r)/r by central differences (error O(eps^2) ~ 1e-8 relative).
    #[test]
    fn gradient_factor_matches_finite_difference() {
        let h = 1.3;
        for k in 1..25 {
            let r = k as f64 * 0.1;
            let e = 1e-5;
            let dw = (w(r + e, h) - w(r - e, h)) / (2.0 * e);
            let expect = -dw / r;
            assert!(
                (f(r, h) - expect).abs() <= 1e-7 * (1.0 + expect.abs()),
                "r={r}"
            );
        }
    }

    /// Compact support: zero at and beyond 2h, positive inside.
    #[test]
    fn support_is_two_h() {
        assert_eq!(w(2.0, 1.0), 0.0);
        assert_eq!(f(2.0, 1.0), 0.0);
        assert!(w(1.999, 1.0) > 0.0 && f(1.999, 1.0) > 0.0);
    }
}
