//! Incomplete LU factorisation with zero fill-in, ILU(0).

use super::{CsrMatrix, LinalgError, Preconditioner, PreconditionerWorkspace};

/// Marker for "column not present in the current row" in the work array.
const NONE: usize = usize::MAX;

/// ILU(0) preconditioner: `A ≈ L U` with `L` unit lower triangular and `U`
/// upper triangular, both restricted to the sparsity pattern of `A`.
///
/// The factors are stored in place in one CSR array on a copy of `A`'s
/// pattern (strictly lower part: `L` without its unit diagonal; diagonal and
/// upper part: `U`), with the inverted pivots kept separately so that the
/// backward sweep multiplies instead of divides. [`Ilu0::refactor`] reuses
/// all storage; [`Preconditioner::apply`] performs the two triangular solves
/// sequentially and does not allocate.
#[derive(Debug, Clone)]
pub struct Ilu0 {
    n: usize,
    row_ptr: Vec<usize>,
    col_idx: Vec<u32>,
    /// Combined `L` (strictly lower) and `U` (diagonal and upper) factors.
    lu: Vec<f64>,
    /// Position of the diagonal of each row in `lu`.
    diag: Vec<usize>,
    /// `1 / U_ii`.
    inv_diag: Vec<f64>,
    /// Work array: position in `lu` of column `j` of the row being
    /// eliminated, or [`NONE`]. All `NONE` between rows.
    marker: Vec<usize>,
    /// False after a failed (re)factorisation; `apply` refuses to run then.
    factored: bool,
}

impl Ilu0 {
    /// Factorises `a`. Fails with [`LinalgError::ZeroPivot`] if a pivot is
    /// zero, numerically zero (below `f64::EPSILON` times the largest entry of
    /// its row of `a`), not finite, or if a diagonal entry is missing.
    pub fn new(a: &CsrMatrix) -> Result<Self, LinalgError> {
        let mut f = Ilu0 {
            n: 0,
            row_ptr: Vec::new(),
            col_idx: Vec::new(),
            lu: Vec::new(),
            diag: Vec::new(),
            inv_diag: Vec::new(),
            marker: Vec::new(),
            factored: false,
        };
        f.refactor(a)?;
        Ok(f)
    }

    /// Recomputes the factorisation for a new matrix (typically the next time
    /// step's, with a pattern of similar size), reusing the existing storage:
    /// no allocation happens when `n` and `nnz` do not exceed those already
    /// seen. On error the preconditioner is unusable until a successful call.
    pub fn refactor(&mut self, a: &CsrMatrix) -> Result<(), LinalgError> {
        self.factored = false;
        let n = a.n;
        self.n = n;
        // `clone_from` reuses the allocations of the destination vectors.
        self.row_ptr.clone_from(&a.row_ptr);
        self.col_idx.clone_from(&a.col_idx);
        self.lu.clone_from(&a.values);
        self.diag.clear();
        self.inv_diag.clear();
        self.inv_diag.resize(n, 0.0);
        self.marker.clear();
        self.marker.resize(n, NONE);
        for i in 0..n {
            match a.find_diagonal(i) {
                Some(k) => self.diag.push(k),
                None => return Err(LinalgError::ZeroPivot { row: i }),
            }
        }

        let (row_ptr, col_idx, lu) = (&self.row_ptr, &self.col_idx, &mut self.lu);
        let (diag, inv_diag, marker) = (&self.diag, &mut self.inv_diag, &mut self.marker);
        for i in 0..n {
            let (lo, hi) = (row_ptr[i], row_ptr[i + 1]);
            let scale = lu[lo..hi].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for p in lo..hi {
                marker[col_idx[p] as usize] = p;
            }
            // Eliminate with every earlier row k for which a_ik is stored
            // (IKJ variant); updates only land on positions already in row i.
            for p in lo..diag[i] {
                let k = col_idx[p] as usize;
                let l_ik = lu[p] * inv_diag[k];
                lu[p] = l_ik;
                for q in diag[k] + 1..row_ptr[k + 1] {
                    let m = marker[col_idx[q] as usize];
                    if m != NONE {
                        lu[m] -= l_ik * lu[q];
                    }
                }
            }
            for p in lo..hi {
                marker[col_idx[p] as usize] = NONE;
            }
            let pivot = lu[diag[i]];
            // Also catches NaN/inf and the all-zero row (scale == 0).
            if !pivot.is_finite() || pivot.abs() <= f64::EPSILON * scale {
                return Err(LinalgError::ZeroPivot { row: i });
            }
            inv_diag[i] = 1.0 / pivot;
        }
        self.factored = true;
        Ok(())
    }

    /// Matrix dimension.
    pub fn n(&self) -> usize {
        self.n
    }
}

impl Preconditioner for Ilu0 {
    /// `z = U^{-1} L^{-1} r`, forward then backward substitution in place in
    /// `z`.
    fn apply(&self, r: &[f64], z: &mut [f64], _: &mut PreconditionerWorkspace) {
        assert!(self.factored, "Ilu0::apply after a failed factorisation");
        assert_eq!(r.len(), self.n);
        assert_eq!(z.len(), self.n);
        let (row_ptr, col_idx, lu) = (&self.row_ptr, &self.col_idx, &self.lu);
        // L y = r (unit diagonal).
        for i in 0..self.n {
            let mut s = r[i];
            for p in row_ptr[i]..self.diag[i] {
                s -= lu[p] * z[col_idx[p] as usize];
            }
            z[i] = s;
        }
        // U z = y.
        for i in (0..self.n).rev() {
            let mut s = z[i];
            for p in self.diag[i] + 1..row_ptr[i + 1] {
                s -= lu[p] * z[col_idx[p] as usize];
            }
            z[i] = s * self.inv_diag[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::*;
    use super::*;

    /// Random non-symmetric, diagonally dominant tridiagonal matrix.
    fn tridiagonal(n: usize, seed: u64) -> CsrMatrix {
        let mut rng = Rng::new(seed);
        let mut t = Vec::new();
        for i in 0..n {
            let mut off = 0.0;
            if i > 0 {
                let v = rng.range(-1.0, 1.0);
                off += v.abs();
                t.push((i, i - 1, v));
            }
            if i + 1 < n {
                let v = rng.range(-1.0, 1.0);
                off += v.abs();
                t.push((i, i + 1, v));
            }
            t.push((i, i, off + rng.range(0.5, 1.5)));
        }
        CsrMatrix::from_triplets(n, &t)
    }

    /// A tridiagonal matrix has no fill-in, so ILU(0) is its exact LU
    /// factorisation and M^{-1} A x must return x. The matrix is diagonally
    /// dominant (condition number O(10)), so rounding stays near 1e-15 and
    /// 1e-12 absolute on entries of size <= 1 is a safe bound.
    #[test]
    fn tridiagonal_ilu0_is_exact_lu() {
        let n = 500;
        let a = tridiagonal(n, 42);
        let x = random_vec(n, 43);
        let mut b = vec![0.0; n];
        a.spmv(&x, &mut b);
        let ilu = Ilu0::new(&a).unwrap();
        let mut z = vec![0.0; n];
        ilu.apply(&b, &mut z, &mut PreconditionerWorkspace::default());
        for i in 0..n {
            assert!(
                (z[i] - x[i]).abs() <= 1e-12,
                "row {i}: {} vs {}",
                z[i],
                x[i]
            );
        }
    }

    /// Dense L (unit lower) and U from the stored factors.
    fn dense_lu(f: &Ilu0) -> (Vec<f64>, Vec<f64>) {
        let n = f.n;
        let mut l = vec![0.0; n * n];
        let mut u = vec![0.0; n * n];
        for i in 0..n {
            l[i * n + i] = 1.0;
            for p in f.row_ptr[i]..f.row_ptr[i + 1] {
                let j = f.col_idx[p] as usize;
                if j < i {
                    l[i * n + j] = f.lu[p];
                } else {
                    u[i * n + j] = f.lu[p];
                }
            }
        }
        (l, u)
    }

    /// Defining property of ILU(0): (L U)_ij = a_ij for every (i, j) in the
    /// pattern of A (fill outside the pattern is dropped). Checked on a small
    /// 2D Poisson matrix (which does produce dropped fill) and on a random
    /// non-symmetric one; entries are O(1) and products short, so 1e-12
    /// covers rounding.
    #[test]
    fn lu_matches_a_on_pattern() {
        for a in [poisson_2d(6, 5), random_diag_dominant(60, 5, 9)] {
            let n = a.n;
            let f = Ilu0::new(&a).unwrap();
            let (l, u) = dense_lu(&f);
            let mut fill_outside = false;
            let dense_a = a.to_dense();
            for i in 0..n {
                for j in 0..n {
                    let lu_ij: f64 = (0..n).map(|k| l[i * n + k] * u[k * n + j]).sum();
                    let in_pattern = a.col_idx[a.row_ptr[i]..a.row_ptr[i + 1]]
                        .binary_search(&(j as u32))
                        .is_ok();
                    if in_pattern {
                        assert!((lu_ij - dense_a[i * n + j]).abs() <= 1e-12, "({i},{j})");
                    } else if lu_ij.abs() > 1e-12 {
                        fill_outside = true;
                    }
                }
            }
            assert!(fill_outside, "test matrix should exercise dropped fill-in");
        }
    }

    /// Singular or zero-pivot matrices give an error, never a panic or NaN.
    #[test]
    fn zero_pivot_is_an_error() {
        // Singular: second pivot is 1 - 1*1 = 0 exactly.
        let a = CsrMatrix::from_triplets(2, &[(0, 0, 1.0), (0, 1, 1.0), (1, 0, 1.0), (1, 1, 1.0)]);
        assert_eq!(
            Ilu0::new(&a).unwrap_err(),
            LinalgError::ZeroPivot { row: 1 }
        );
        // Non-singular but zero first pivot (ILU without pivoting fails).
        let a = CsrMatrix::from_triplets(2, &[(0, 1, 1.0), (1, 0, 1.0), (1, 1, 2.0)]);
        assert_eq!(
            Ilu0::new(&a).unwrap_err(),
            LinalgError::ZeroPivot { row: 0 }
        );
        // All-zero matrix (explicit zero diagonals).
        let a = CsrMatrix::from_triplets(3, &[]);
        assert_eq!(
            Ilu0::new(&a).unwrap_err(),
            LinalgError::ZeroPivot { row: 0 }
        );
        // Diagonal missing from the pattern (bypassing `new`'s debug check).
        let a = CsrMatrix {
            n: 2,
            row_ptr: vec![0, 1, 2],
            col_idx: vec![0, 0],
            values: vec![1.0, 1.0],
        };
        assert_eq!(
            Ilu0::new(&a).unwrap_err(),
            LinalgError::ZeroPivot { row: 1 }
        );
    }

    /// Refactoring with new values on the same pattern gives bit-identical
    /// factors to a fresh factorisation and keeps the same allocation; a
    /// failed refactor can be followed by a successful one.
    #[test]
    fn refactor_reuses_storage() {
        let a1 = random_diag_dominant(400, 6, 1);
        let mut a2 = a1.clone();
        let mut rng = Rng::new(2);
        for v in &mut a2.values {
            *v *= rng.range(0.9, 1.1);
        }
        let mut f = Ilu0::new(&a1).unwrap();
        let ptr = f.lu.as_ptr();
        f.refactor(&a2).unwrap();
        assert_eq!(f.lu.as_ptr(), ptr, "lu storage was reallocated");
        let fresh = Ilu0::new(&a2).unwrap();
        assert_eq!(f.lu, fresh.lu);
        assert_eq!(f.inv_diag, fresh.inv_diag);

        let singular = CsrMatrix::from_triplets(400, &[]);
        assert!(f.refactor(&singular).is_err());
        f.refactor(&a1).unwrap();
        assert_eq!(f.lu, Ilu0::new(&a1).unwrap().lu);
    }
}
