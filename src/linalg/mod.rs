//! Sparse linear algebra for the pressure Poisson and implicit viscous systems.
//!
//! This module is hand-written on purpose rather than taken from a crate:
//! the pressure and viscous matrices are rebuilt every time step in the same
//! CSR layout as the neighbour lists and are solved many times per run, so we
//! want allocation-free, reusable workspaces and factorisations; we need an
//! ILU(0) preconditioner, which faer does not provide; and the same small set
//! of kernels (SpMV, dot, axpy, ILU(0) sweeps, BiCGStab) must be mirrored one
//! to one in a GPU (wgpu) backend later, which is easiest when we own them.
//!
//! Contents:
//! - [`CsrMatrix`]: compressed sparse row matrix with parallel SpMV;
//! - [`Preconditioner`] with [`Identity`], [`Jacobi`], [`Ilu0`] and [`Amg`]
//!   (aggregation algebraic multigrid, for the pressure Poisson equation);
//! - [`DirectLu`]: faer's sparse LU, the exact reference and `method = "direct"`;
//! - [`bicgstab`]: right-preconditioned BiCGStab with a reusable
//!   [`BicgstabWorkspace`].

mod amg;
mod bicgstab;
mod csr;
mod direct;
mod ilu0;

pub use amg::{Amg, AmgExport, AmgInfo, AmgOptions, AmgProlongation, ExportedCsr};
pub use bicgstab::{bicgstab, BicgstabWorkspace, SolveStats, SolverOptions};
pub use csr::CsrMatrix;
pub use direct::DirectLu;
pub use ilu0::Ilu0;

use rayon::prelude::*;

/// Vectors longer than this are processed in parallel with rayon; shorter
/// ones serially, where the fork/join overhead would dominate. Two chunks: at
/// 20 000 the whole pressure solve of an 11k-particle case ran on one core
/// (`examples/timing.rs` 10k: 2.42 -> 2.10 us per particle-step on 2 cores).
pub(crate) const PAR_THRESHOLD: usize = 8_192;

/// Number of rows/entries handed to one rayon task in the parallel kernels.
pub(crate) const PAR_CHUNK: usize = 4_096;

/// Errors raised while building a preconditioner.
#[derive(Debug, Clone, PartialEq)]
pub enum LinalgError {
    /// A pivot of the incomplete factorisation is zero (or numerically zero,
    /// or the diagonal entry is missing from the sparsity pattern) in `row`.
    ZeroPivot { row: usize },
    /// The sparse LU of a direct solve found the matrix singular.
    Singular { message: String },
}

impl std::fmt::Display for LinalgError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinalgError::ZeroPivot { row } => {
                write!(f, "zero pivot in incomplete LU factorisation at row {row}")
            }
            LinalgError::Singular { message } => {
                write!(f, "the sparse LU found the matrix singular ({message})")
            }
        }
    }
}

impl std::error::Error for LinalgError {}

/// Approximate inverse `M^{-1}` of a matrix, applied as `z = M^{-1} r`.
///
/// `Sync` so that a solver may be shared across threads. The scratch an
/// application needs (the AMG cycle's level vectors) is the caller's
/// [`PreconditionerWorkspace`]; implementations allocate in
/// [`Preconditioner::apply`] only to grow it.
pub trait Preconditioner: Sync {
    /// Computes `z = M^{-1} r`. `r` and `z` have the matrix dimension.
    fn apply(&self, r: &[f64], z: &mut [f64], work: &mut PreconditionerWorkspace);

    /// What this preconditioner is, for a solver that runs elsewhere than the host
    /// (the GPU backend's device solves, `crate::gpu::solver`): an AMG hierarchy it can
    /// take over, an exact inverse that must stay on the host, or anything else.
    fn kind(&self) -> PreconditionerKind<'_> {
        PreconditionerKind::Other
    }
}

/// [`Preconditioner::kind`].
#[derive(Debug, Clone, Copy)]
pub enum PreconditionerKind<'a> {
    /// An aggregation AMG hierarchy ([`Amg::export`] gives its arrays).
    Amg(&'a Amg),
    /// The exact inverse (`method = "direct"`).
    Exact,
    /// Jacobi, ILU(0), the identity.
    Other,
}

/// Scratch of [`Preconditioner::apply`], owned by the caller and reused across
/// applications and across rebuilt preconditioners (a [`BicgstabWorkspace`]
/// holds one).
#[derive(Debug, Clone, Default)]
pub struct PreconditionerWorkspace {
    amg: amg::AmgWork,
}

/// No preconditioning: `z = r`.
#[derive(Debug, Clone, Copy, Default)]
pub struct Identity;

impl Preconditioner for Identity {
    fn apply(&self, r: &[f64], z: &mut [f64], _: &mut PreconditionerWorkspace) {
        z.copy_from_slice(r);
    }
}

/// Diagonal (Jacobi) preconditioner: `z_i = r_i / a_ii`.
#[derive(Debug, Clone)]
pub struct Jacobi {
    inv_diag: Vec<f64>,
}

impl Jacobi {
    /// Builds the preconditioner from the diagonal of `a`. Rows whose diagonal
    /// is zero or missing are left unscaled (`1/a_ii` replaced by 1).
    pub fn new(a: &CsrMatrix) -> Self {
        let mut j = Jacobi {
            inv_diag: Vec::with_capacity(a.n),
        };
        j.update(a);
        j
    }

    /// Recomputes the inverse diagonal from `a`, reusing the storage.
    pub fn update(&mut self, a: &CsrMatrix) {
        self.inv_diag.clear();
        self.inv_diag
            .extend((0..a.n).map(|i| match a.find_diagonal(i) {
                Some(k) if a.values[k] != 0.0 && a.values[k].is_finite() => 1.0 / a.values[k],
                _ => 1.0,
            }));
    }

    /// The stored inverse diagonal.
    pub fn inv_diag(&self) -> &[f64] {
        &self.inv_diag
    }
}

impl Preconditioner for Jacobi {
    fn apply(&self, r: &[f64], z: &mut [f64], _: &mut PreconditionerWorkspace) {
        assert_eq!(r.len(), self.inv_diag.len());
        assert_eq!(z.len(), self.inv_diag.len());
        if r.len() > PAR_THRESHOLD {
            z.par_iter_mut()
                .zip(r.par_iter().zip(self.inv_diag.par_iter()))
                .with_min_len(PAR_CHUNK)
                .for_each(|(zi, (ri, di))| *zi = ri * di);
        } else {
            for ((zi, ri), di) in z.iter_mut().zip(r).zip(&self.inv_diag) {
                *zi = ri * di;
            }
        }
    }
}

/// Shared helpers for the unit tests of the submodules.
#[cfg(test)]
pub(crate) mod test_util {
    use super::CsrMatrix;

    /// SplitMix64: tiny deterministic generator so that tests are reproducible
    /// without a `rand` dependency.
    pub struct Rng(u64);

    impl Rng {
        pub fn new(seed: u64) -> Self {
            Rng(seed)
        }

        pub fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }

        /// Uniform in [0, 1).
        pub fn uniform(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
        }

        /// Uniform in [lo, hi).
        pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.uniform()
        }

        /// Uniform integer in [0, n).
        pub fn below(&mut self, n: usize) -> usize {
            (self.next_u64() % n as u64) as usize
        }
    }

    /// 5-point Laplacian (negated, so SPD with diagonal 4) on an `nx` x `ny`
    /// grid of interior nodes with homogeneous Dirichlet boundaries eliminated.
    pub fn poisson_2d(nx: usize, ny: usize) -> CsrMatrix {
        let idx = |i: usize, j: usize| j * nx + i;
        let mut t = Vec::with_capacity(5 * nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let p = idx(i, j);
                t.push((p, p, 4.0));
                if i > 0 {
                    t.push((p, idx(i - 1, j), -1.0));
                }
                if i + 1 < nx {
                    t.push((p, idx(i + 1, j), -1.0));
                }
                if j > 0 {
                    t.push((p, idx(i, j - 1), -1.0));
                }
                if j + 1 < ny {
                    t.push((p, idx(i, j + 1), -1.0));
                }
            }
        }
        CsrMatrix::from_triplets(nx * ny, &t)
    }

    /// Random non-symmetric, strictly diagonally dominant sparse matrix with
    /// about `per_row` off-diagonal entries per row.
    pub fn random_diag_dominant(n: usize, per_row: usize, seed: u64) -> CsrMatrix {
        let mut rng = Rng::new(seed);
        let mut t = Vec::with_capacity(n * (per_row + 1));
        for i in 0..n {
            let mut row_sum = 0.0;
            for _ in 0..per_row {
                let j = rng.below(n);
                if j == i {
                    continue;
                }
                let v = rng.range(-1.0, 1.0);
                row_sum += v.abs();
                t.push((i, j, v));
            }
            // Dominance margin 1.5: comfortably non-singular, not trivial.
            t.push((i, i, 1.5 * row_sum + 0.5));
        }
        CsrMatrix::from_triplets(n, &t)
    }

    /// Random vector with entries in [-1, 1).
    pub fn random_vec(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = Rng::new(seed);
        (0..n).map(|_| rng.range(-1.0, 1.0)).collect()
    }

    /// Euclidean norm (serial, reference implementation for tests).
    pub fn ref_norm(x: &[f64]) -> f64 {
        x.iter().map(|v| v * v).sum::<f64>().sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::test_util::*;
    use super::*;

    /// Jacobi applies the exact inverse diagonal: 1/a_ii is computed once and
    /// multiplied, so the result agrees with r_i / a_ii to one rounding (1e-15).
    #[test]
    fn jacobi_scales_by_inverse_diagonal() {
        let a = random_diag_dominant(300, 4, 7);
        let r = random_vec(300, 8);
        let mut z = vec![0.0; 300];
        Jacobi::new(&a).apply(&r, &mut z, &mut PreconditionerWorkspace::default());
        let d = a.diagonal_positions();
        for i in 0..300 {
            let expect = r[i] / a.values[d[i]];
            assert!((z[i] - expect).abs() <= 1e-15 * expect.abs().max(1e-300));
        }
    }

    /// A zero diagonal must not produce inf/NaN: that row is left unscaled.
    #[test]
    fn jacobi_zero_diagonal_is_unscaled() {
        let a = CsrMatrix::from_triplets(2, &[(0, 1, 1.0), (1, 1, 2.0)]);
        let mut z = [0.0; 2];
        Jacobi::new(&a).apply(&[3.0, 4.0], &mut z, &mut PreconditionerWorkspace::default());
        assert_eq!(z, [3.0, 2.0]);
    }

    /// The parallel path (n > PAR_THRESHOLD) computes the same elementwise
    /// products as the serial one, so the comparison is exact.
    #[test]
    fn jacobi_parallel_matches_serial() {
        let n = PAR_THRESHOLD + 1234;
        let a = random_diag_dominant(n, 3, 11);
        let r = random_vec(n, 12);
        let jac = Jacobi::new(&a);
        let mut z = vec![0.0; n];
        jac.apply(&r, &mut z, &mut PreconditionerWorkspace::default());
        for i in 0..n {
            assert_eq!(z[i], r[i] * jac.inv_diag()[i]);
        }
    }

    #[test]
    fn error_displays_row() {
        let e = LinalgError::ZeroPivot { row: 3 };
        assert!(e.to_string().contains("row 3"));
    }
}
