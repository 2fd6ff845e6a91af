//! Sparse direct solves with faer's sparse LU: the exact reference that the iterative
//! solves are tested against, and `[solver] method = "direct"` for small cases.
//!
//! A [`DirectLu`] is also a [`Preconditioner`] (the exact inverse), so the step's solve
//! path stays one: BiCGStab right-preconditioned by the exact inverse stops at its first
//! half-iteration, with the true residual checked as for every other preconditioner.

use super::{CsrMatrix, LinalgError, Preconditioner, PreconditionerWorkspace};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::Lu;
use faer::sparse::{SparseColMat, Triplet};

/// The LU factorisation of a [`CsrMatrix`] (faer: fill-reducing column ordering and
/// partial pivoting).
pub struct DirectLu {
    lu: Lu<usize, f64>,
    n: usize,
}

impl std::fmt::Debug for DirectLu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DirectLu").field("n", &self.n).finish()
    }
}

impl DirectLu {
    /// Factorise `a`. A singular matrix is [`LinalgError::Singular`]: faer's LU goes on
    /// through a zero pivot, so the factorisation is checked by solving A x = A 1, which
    /// is not finite (or not near 1) when a pivot vanished.
    pub fn new(a: &CsrMatrix) -> Result<Self, LinalgError> {
        let mut t = Vec::with_capacity(a.nnz());
        for i in 0..a.n {
            for k in a.row_ptr[i]..a.row_ptr[i + 1] {
                t.push(Triplet::new(i, a.col_idx[k] as usize, a.values[k]));
            }
        }
        let singular = |message: String| LinalgError::Singular { message };
        let m = SparseColMat::<usize, f64>::try_new_from_triplets(a.n, a.n, &t)
            .map_err(|e| singular(format!("{e:?}")))?;
        let lu = m.sp_lu().map_err(|e| singular(format!("{e:?}")))?;
        let direct = DirectLu { lu, n: a.n };
        let mut x = vec![0.0; a.n];
        a.spmv(&vec![1.0; a.n], &mut x);
        direct.solve_in_place(&mut x);
        // A nonsingular but badly conditioned matrix loses digits here, never all of them
        // below cond ~ 1e12 (error ~ cond eps); 1e-3 flags only a failed factorisation.
        if let Some(i) = x
            .iter()
            .position(|v| !v.is_finite() || (v - 1.0).abs() > 1e-3)
        {
            return Err(singular(format!(
                "zero pivot: row {i} of A x = A 1 solved as {}",
                x[i]
            )));
        }
        Ok(direct)
    }

    /// Overwrite `x` (holding b) with A^{-1} b.
    pub fn solve_in_place(&self, x: &mut [f64]) {
        assert_eq!(x.len(), self.n);
        self.lu
            .solve_in_place(faer::ColMut::from_slice_mut(x).as_mat_mut());
    }

    /// A^{-1} b.
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let mut x = b.to_vec();
        self.solve_in_place(&mut x);
        x
    }
}

impl Preconditioner for DirectLu {
    fn kind(&self) -> super::PreconditionerKind<'_> {
        super::PreconditionerKind::Exact
    }

    /// The exact inverse. faer's solve takes its scratch from the heap, so a direct
    /// solve allocates per application (direct is for small cases; the iterative
    /// default allocates nothing per step).
    fn apply(&self, r: &[f64], z: &mut [f64], _: &mut PreconditionerWorkspace) {
        z.copy_from_slice(r);
        self.solve_in_place(z);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::test_util::{poisson_2d, Rng};

    fn max_abs_residual(a: &CsrMatrix, b: &[f64], x: &[f64]) -> f64 {
        let mut r = vec![0.0; a.n];
        a.residual(b, x, &mut r);
        r.iter().fold(0.0, |m: f64, v| m.max(v.abs()))
    }

    /// Checks: the solve of a manufactured system returns its solution to round-off,
    /// on the 2D Poisson matrix (symmetric) and on a random non-symmetric diagonally
    /// dominant one. Bound: backward stability of LU with partial pivoting, residual
    /// ~ n eps |A| |x|; with |A| |x| ~ 10 here, 1e-11 leaves a factor 100 at n = 400.
    #[test]
    fn solves_manufactured_systems_to_round_off() {
        let mut rng = Rng::new(7);
        let random = {
            let n = 300;
            let mut t = Vec::new();
            for i in 0..n {
                let mut off = 0.0;
                for _ in 0..6 {
                    let j = rng.below(n);
                    if j != i {
                        let v = rng.range(-0.5, 0.5);
                        off += v.abs();
                        t.push((i, j, v));
                    }
                }
                t.push((i, i, off + 0.5));
            }
            CsrMatrix::from_triplets(n, &t)
        };
        for a in [poisson_2d(20, 20), random] {
            let x_true: Vec<f64> = (0..a.n).map(|i| (i as f64 * 0.61).sin()).collect();
            let mut b = vec![0.0; a.n];
            a.spmv(&x_true, &mut b);
            let lu = DirectLu::new(&a).unwrap();
            let x = lu.solve(&b);
            let err = x
                .iter()
                .zip(&x_true)
                .fold(0.0, |m: f64, (u, v)| m.max((u - v).abs()));
            assert!(max_abs_residual(&a, &b, &x) < 1e-11, "residual");
            // Forward error <= cond(A) * backward error; both matrices have cond < 1e3.
            assert!(err < 1e-9, "error {err}");
        }
    }

    /// Checks: a matrix with an empty row is reported singular, not solved into NaN.
    #[test]
    fn a_singular_matrix_is_an_error() {
        let a = CsrMatrix::from_triplets(3, &[(0, 0, 1.0), (1, 1, 1.0), (0, 2, 1.0)]);
        assert!(matches!(
            DirectLu::new(&a),
            Err(LinalgError::Singular { .. })
        ));
    }
}
