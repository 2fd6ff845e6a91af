//! Algebraic multigrid (AMG) preconditioner for the pressure Poisson equation.
//!
//! Hand-written rather than taken from a crate. The crates.io AMG codes we
//! found — scirs2-sparse (`AMGPreconditioner`), nalgebra-sparse-linalg
//! (`iteratives::amg`), math-solvers (`AmgPreconditioner`), oxiphysics-fem
//! (`solvers::amg`) and numr (`amg_setup`) — each work on their own sparse
//! and dense types (ndarray, nalgebra-sparse, tensors), so every time step
//! would convert our [`CsrMatrix`]; they allocate in every application; they
//! bring large dependency trees; and none is an established, maintained
//! library in the way hypre or AMGCL are in C/C++. As with the rest of
//! [`crate::linalg`], the kernels here (SpMV, Gauss–Seidel sweeps, the
//! Galerkin product) will be mirrored in the GPU backend, which is easiest
//! when we own them.
//!
//! # Method
//!
//! Aggregation AMG (aggregates as in Vaněk, Mandel & Brezina 1996; plain
//! aggregation with an over-corrected coarse-grid correction as in Braess
//! 1995, on a W-cycle):
//!
//! - strength of connection `|a_ij| >= theta sqrt(|a_ii a_jj|)`;
//! - greedy aggregation in row order (rows are in cell order, so aggregates
//!   are compact): a root with all its strong neighbours, then left-over rows
//!   join the neighbouring aggregate they are most strongly coupled to. Rows
//!   without off-diagonal entries (the identity rows of free-surface, dummy
//!   and inactive wall particles, a pinned row) are left out of the coarse
//!   space; the smoother solves them exactly;
//! - prolongator `P`: [`AmgProlongation::Plain`] is the piecewise-constant
//!   tentative prolongator `P_t` (1 on a row's aggregate), so the Galerkin
//!   operator `A_c = P^T A P` is a single pass summing `a_ij` by aggregate
//!   pairs; [`AmgProlongation::Smoothed`] is `P = (I - omega D_F^{-1} A_F)
//!   P_t`, smoothed aggregation with the filtered matrix `A_F` (strong entries
//!   only, weak ones lumped onto the diagonal) and `omega = 4 / (3 rho)`,
//!   `rho` the Gershgorin bound of `D_F^{-1} A_F`; `A_c = P^T (A P)` by two
//!   sparse products. Restriction `R = P^T` in both cases;
//! - coarsening until at most [`AmgOptions::max_coarse`] rows remain, solved
//!   by a dense LU factorisation with partial pivoting;
//! - smoother: Gauss–Seidel sweeps, alternately forward and backward, before
//!   (none by default) and after (two: backward then forward) the coarse
//!   correction. Levels with more than `PAR_THRESHOLD` rows use "hybrid"
//!   Gauss–Seidel: the rows are cut into a fixed number of contiguous blocks
//!   swept in parallel, Gauss–Seidel inside a block and Jacobi (values from
//!   before the sweep) across blocks. The partition depends only on the level
//!   size, never on the thread count, so the result is deterministic.
//!   Without pre-smoothing the residual to restrict is the right-hand side
//!   itself, so a visit of a level costs two matrix passes, and measured, it
//!   converges faster than one sweep before and one after;
//! - cycle: V (`cycle_index = 1`) or W (`2`), the coarse correction scaled by
//!   [`AmgOptions::coarse_correction_scale`] (plain aggregation's
//!   piecewise-constant interpolation underestimates the smooth error; a
//!   factor near 2 compensates in 2D; 2.2 measured best on the SPH
//!   matrices, with 2.0 to 2.4 within one iteration).
//!
//! Why this configuration (measured on the SPH pressure matrices, see
//! `amg_report` below): plain and smoothed aggregation need about the same
//! number of BiCGStab iterations (8 to 10 at 160k-200k rows, against about
//! 200 for ILU(0)), but plain aggregation's set-up is 2.5 to 3.5 times
//! cheaper (its Galerkin product is one pass over `A`, and its coarse
//! matrices are as sparse as the fine one), and the set-up is paid every
//! time step. Smoothed aggregation with the unfiltered matrix needs fewer
//! iterations (6), but its set-up alone costs about as much as a whole
//! plain-aggregation set-up and solve. Chebyshev smoothing (degree 3 on
//! l1-Jacobi, fully parallel) saved about a fifth of the iterations for
//! three times the matrix passes per smoothing step. Over-relaxed
//! Gauss–Seidel (SOR) did not help.
//!
//! One [`Preconditioner::apply`] is one cycle from a zero initial guess: a
//! fixed linear operator, as BiCGStab requires.
//!
//! The cycle runs in mixed precision: the level matrices, prolongators and
//! restrictions are stored in `f32` (with `u32` columns), vectors and
//! arithmetic stay `f64`. The cycle is memory-bound, and this streams 8
//! instead of 12 bytes per matrix entry; a preconditioner needs no more than
//! single-precision accuracy, and the outer BiCGStab works with the `f64`
//! matrix.
//!
//! # Scratch storage
//!
//! `apply` takes `&self`, yet a cycle needs per-level vectors. The caller
//! owns them in a [`PreconditionerWorkspace`] (the solver's workspace holds
//! one) and passes it to every `apply`: the first cycle sizes them to the
//! hierarchy, later ones reuse them (a rebuilt hierarchy of no larger levels
//! allocates nothing). No lock, and one hierarchy can be applied from several
//! threads at once, each with its own workspace.

use rayon::prelude::*;

use super::{
    CsrMatrix, LinalgError, Preconditioner, PreconditionerWorkspace, PAR_CHUNK, PAR_THRESHOLD,
};

/// Marker for "no aggregate" / "column not seen".
const NONE: u32 = u32::MAX;

/// Rows per task in the parallel set-up kernels.
const SETUP_BLOCK: usize = 1024;

/// Blocks of a hybrid Gauss–Seidel sweep on a level with more than
/// `PAR_THRESHOLD` rows: a few per core for load balance, few enough that the
/// Jacobi coupling across block edges concerns a small fraction of the rows.
/// Fixed (not the thread count) so that results are deterministic.
const GS_BLOCKS: usize = 8;

/// Symmetric Gauss–Seidel sweeps on a coarsest level that could not be
/// coarsened to `max_coarse` rows (see [`Amg::new`]).
const COARSE_SWEEPS: usize = 4;

/// Interpolation between consecutive levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AmgProlongation {
    /// Piecewise constant on aggregates: cheapest set-up; wants a W-cycle and
    /// an over-correction (`coarse_correction_scale` about 2).
    Plain,
    /// Smoothed aggregation with the filtered matrix: fewer iterations, more
    /// expensive set-up and coarse levels; use `coarse_correction_scale` 1.
    Smoothed,
}

/// Parameters of [`Amg::new`]. [`Default`] is the configuration measured
/// fastest (set-up plus solve) on the SPH pressure matrices; see
/// [`AmgOptions::smoothed_aggregation`] for the alternative.
#[derive(Debug, Clone, PartialEq)]
pub struct AmgOptions {
    /// Strength-of-connection threshold `theta`: `j` is a strong neighbour of
    /// `i` when `|a_ij| >= theta sqrt(|a_ii a_jj|)`. The largest useful value
    /// depends on the stencil: every neighbour of the 5-point Laplacian has
    /// ratio 1/4, but the ~20-neighbour SPH stencil spreads the diagonal over
    /// many entries (nearest neighbours about 0.1), so keep `theta` below
    /// about 0.1 there. Smaller `theta`: larger aggregates.
    pub strength_threshold: f64,
    /// Plain or smoothed aggregation.
    pub prolongation: AmgProlongation,
    /// Factor on the coarse-grid correction (1: the Galerkin correction).
    pub coarse_correction_scale: f64,
    /// Coarse cycles per level: 1 for a V-cycle, 2 for a W-cycle.
    pub cycle_index: usize,
    /// Gauss–Seidel sweeps before the coarse correction (forward, backward,
    /// ...); 0 skips pre-smoothing and restricts the right-hand side itself.
    pub pre_sweeps: usize,
    /// Gauss–Seidel sweeps after it (backward, forward, ...).
    pub post_sweeps: usize,
    /// Coarsen until a level has at most this many rows; it is then solved
    /// by dense LU.
    pub max_coarse: usize,
    /// Maximum number of levels, the finest and the coarsest included.
    pub max_levels: usize,
}

impl Default for AmgOptions {
    fn default() -> Self {
        AmgOptions::plain_aggregation()
    }
}

impl AmgOptions {
    /// Plain aggregation, W-cycle, over-correction 2.2, no pre- and two
    /// post-smoothing sweeps (the default).
    pub fn plain_aggregation() -> Self {
        AmgOptions {
            strength_threshold: 0.05,
            prolongation: AmgProlongation::Plain,
            coarse_correction_scale: 2.2,
            cycle_index: 2,
            pre_sweeps: 0,
            post_sweeps: 2,
            max_coarse: 100,
            max_levels: 16,
        }
    }

    /// Smoothed aggregation, V-cycle without over-correction, smoothing as in
    /// the default.
    pub fn smoothed_aggregation() -> Self {
        AmgOptions {
            strength_threshold: 0.05,
            prolongation: AmgProlongation::Smoothed,
            coarse_correction_scale: 1.0,
            cycle_index: 1,
            ..AmgOptions::plain_aggregation()
        }
    }
}

// ---------------------------------------------------------------------------
// Sparse matrices of the set-up (f64) and of the cycle (f32).

/// Rectangular CSR matrix used during set-up (prolongators, products).
#[derive(Debug, Clone, Default)]
struct Sparse {
    nrows: usize,
    ncols: usize,
    row_ptr: Vec<usize>,
    col_idx: Vec<u32>,
    values: Vec<f64>,
}

/// Borrowed CSR arrays, so that [`CsrMatrix`] and [`Sparse`] share kernels.
#[derive(Clone, Copy)]
struct View<'a> {
    nrows: usize,
    ncols: usize,
    row_ptr: &'a [usize],
    col_idx: &'a [u32],
    values: &'a [f64],
}

impl View<'_> {
    #[inline]
    fn row(&self, i: usize) -> (&[u32], &[f64]) {
        let (lo, hi) = (self.row_ptr[i], self.row_ptr[i + 1]);
        (&self.col_idx[lo..hi], &self.values[lo..hi])
    }
}

impl Sparse {
    fn view(&self) -> View<'_> {
        View {
            nrows: self.nrows,
            ncols: self.ncols,
            row_ptr: &self.row_ptr,
            col_idx: &self.col_idx,
            values: &self.values,
        }
    }
}

fn view(a: &CsrMatrix) -> View<'_> {
    View {
        nrows: a.n,
        ncols: a.n,
        row_ptr: &a.row_ptr,
        col_idx: &a.col_idx,
        values: &a.values,
    }
}

/// Single-precision CSR matrix of the cycle (a level matrix, `P` or `R`).
#[derive(Clone, Default)]
struct Csr32 {
    nrows: usize,
    row_ptr: Vec<usize>,
    col_idx: Vec<u32>,
    values: Vec<f32>,
}

impl Csr32 {
    /// Rounds `a` to single precision (in parallel for large matrices), into
    /// this matrix's storage.
    fn assign(&mut self, a: View<'_>) {
        if a.values.len() > PAR_THRESHOLD {
            a.values
                .par_iter()
                .with_min_len(PAR_CHUNK)
                .map(|&v| v as f32)
                .collect_into_vec(&mut self.values);
        } else {
            self.values.clear();
            self.values.extend(a.values.iter().map(|&v| v as f32));
        }
        self.nrows = a.nrows;
        self.row_ptr.clear();
        self.row_ptr.extend_from_slice(a.row_ptr);
        self.col_idx.clear();
        self.col_idx.extend_from_slice(a.col_idx);
    }

    fn nnz(&self) -> usize {
        self.values.len()
    }

    #[inline]
    fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let (lo, hi) = (self.row_ptr[i], self.row_ptr[i + 1]);
        self.col_idx[lo..hi]
            .iter()
            .zip(&self.values[lo..hi])
            .map(|(&c, &v)| v as f64 * x[c as usize])
            .sum()
    }

    /// `y[i] = f(i, (A x)_i)` for every row, in parallel over fixed blocks of
    /// rows when `y` is long; each row is summed in storage order, so the
    /// result does not depend on the thread count.
    #[inline]
    fn rows_apply(&self, x: &[f64], y: &mut [f64], f: impl Fn(usize, f64, &mut f64) + Sync) {
        debug_assert_eq!(y.len(), self.nrows);
        if y.len() > PAR_THRESHOLD {
            y.par_chunks_mut(PAR_CHUNK).enumerate().for_each(|(c, yc)| {
                let base = c * PAR_CHUNK;
                for (k, yi) in yc.iter_mut().enumerate() {
                    f(base + k, self.row_dot(base + k, x), yi);
                }
            });
        } else {
            for (i, yi) in y.iter_mut().enumerate() {
                f(i, self.row_dot(i, x), yi);
            }
        }
    }

    /// `r = b - A x`.
    fn residual(&self, b: &[f64], x: &[f64], r: &mut [f64]) {
        self.rows_apply(x, r, |i, ax, ri| *ri = b[i] - ax);
    }

    /// `y = A x`.
    fn mul(&self, x: &[f64], y: &mut [f64]) {
        self.rows_apply(x, y, |_, ax, yi| *yi = ax);
    }

    /// `y = s A x`.
    fn mul_scaled(&self, x: &[f64], s: f64, y: &mut [f64]) {
        self.rows_apply(x, y, |_, ax, yi| *yi = s * ax);
    }

    /// `y += s A x`.
    fn mul_add(&self, x: &[f64], s: f64, y: &mut [f64]) {
        self.rows_apply(x, y, |_, ax, yi| *yi += s * ax);
    }
}

/// Order of the columns within each row built by [`build_rows`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Columns {
    Sorted,
    /// In order of first appearance.
    FirstSeen,
}

/// One block of rows of [`build_rows_into`]: row lengths, columns, values.
#[derive(Debug, Clone, Default)]
struct RowBlock {
    counts: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<f64>,
}

/// A dense column marker and the entries of the row being built: one per
/// thread of [`build_rows_into`] (all `NONE` between rows).
#[derive(Debug, Default)]
struct RowScratch {
    marker: Vec<u32>,
    acc: Vec<(u32, f64)>,
}

/// Storage of [`build_rows_into`], reused from call to call.
#[derive(Debug, Default)]
struct RowsWork {
    blocks: Vec<RowBlock>,
    /// One per rayon thread; a block locks that of the thread running it
    /// (never contended: a row closure runs no parallel work).
    scratch: Vec<std::sync::Mutex<RowScratch>>,
}

/// Builds a `nrows x ncols` matrix row by row in parallel blocks. `row(i,
/// add)` calls `add(j, v)` for the entries of row `i` (duplicates summed);
/// the columns of each row are ordered as `sort` says. Each thread keeps a
/// dense marker over the columns.
fn build_rows<F>(nrows: usize, ncols: usize, sort: Columns, row: F) -> Sparse
where
    F: Fn(usize, &mut dyn FnMut(u32, f64)) + Sync,
{
    let mut out = Sparse::default();
    build_rows_into(nrows, ncols, sort, row, &mut RowsWork::default(), &mut out);
    out
}

/// As [`build_rows`], into `out`, with the storage of `work`.
fn build_rows_into<F>(
    nrows: usize,
    ncols: usize,
    sort: Columns,
    row: F,
    work: &mut RowsWork,
    out: &mut Sparse,
) where
    F: Fn(usize, &mut dyn FnMut(u32, f64)) + Sync,
{
    let threads = rayon::current_num_threads().max(1);
    work.scratch.resize_with(threads, Default::default);
    for m in work.scratch.iter_mut() {
        let m = m.get_mut().unwrap_or_else(|e| e.into_inner());
        m.marker.clear();
        m.marker.resize(ncols, NONE);
    }
    let scratch = &work.scratch;
    work.blocks
        .resize_with(nrows.div_ceil(SETUP_BLOCK), RowBlock::default);
    work.blocks
        .par_iter_mut()
        .enumerate()
        .for_each(|(blk, block)| {
            let t = rayon::current_thread_index().unwrap_or(0) % threads;
            let mut guard = scratch[t].lock().unwrap_or_else(|e| e.into_inner());
            let RowScratch { marker, acc } = &mut *guard;
            let (s, e) = (blk * SETUP_BLOCK, ((blk + 1) * SETUP_BLOCK).min(nrows));
            let RowBlock { counts, cols, vals } = block;
            counts.clear();
            cols.clear();
            vals.clear();
            for i in s..e {
                acc.clear();
                row(i, &mut |j, v| {
                    let m = &mut marker[j as usize];
                    if *m == NONE {
                        *m = acc.len() as u32;
                        acc.push((j, v));
                    } else {
                        acc[*m as usize].1 += v;
                    }
                });
                for &(j, _) in acc.iter() {
                    marker[j as usize] = NONE;
                }
                if sort == Columns::Sorted {
                    acc.sort_unstable_by_key(|e| e.0);
                }
                counts.push(acc.len());
                cols.extend(acc.iter().map(|e| e.0));
                vals.extend(acc.iter().map(|e| e.1));
            }
        });
    // Concatenate the blocks into CSR.
    out.nrows = nrows;
    out.ncols = ncols;
    out.row_ptr.clear();
    out.col_idx.clear();
    out.values.clear();
    out.row_ptr.push(0);
    for b in &work.blocks {
        for &c in &b.counts {
            out.row_ptr.push(out.row_ptr[out.row_ptr.len() - 1] + c);
        }
        out.col_idx.extend_from_slice(&b.cols);
        out.values.extend_from_slice(&b.vals);
    }
    debug_assert_eq!(out.row_ptr.len(), nrows + 1);
}

/// Sparse product `A B` (Gustavson, row by row).
fn spgemm(a: View<'_>, b: View<'_>, sort: Columns) -> Sparse {
    assert_eq!(a.ncols, b.nrows, "spgemm: inner dimensions differ");
    build_rows(a.nrows, b.ncols, sort, |i, add| {
        let (ac, av) = a.row(i);
        for (&k, &aik) in ac.iter().zip(av) {
            let (bc, bv) = b.row(k as usize);
            for (&j, &bkj) in bc.iter().zip(bv) {
                add(j, aik * bkj);
            }
        }
    })
}

/// `A^T` (counting sort; the rows of the result come out sorted), into `t`;
/// `next` is scratch.
fn transpose_into(a: View<'_>, t: &mut Sparse, next: &mut Vec<usize>) {
    let row_ptr = &mut t.row_ptr;
    row_ptr.clear();
    row_ptr.resize(a.ncols + 1, 0);
    for &c in a.col_idx {
        row_ptr[c as usize + 1] += 1;
    }
    for j in 0..a.ncols {
        row_ptr[j + 1] += row_ptr[j];
    }
    let nnz = a.col_idx.len();
    let (col_idx, values) = (&mut t.col_idx, &mut t.values);
    col_idx.resize(nnz, 0);
    values.resize(nnz, 0.0);
    next.clone_from(row_ptr);
    for i in 0..a.nrows {
        let (cols, vals) = a.row(i);
        for (&c, &v) in cols.iter().zip(vals) {
            let p = &mut next[c as usize];
            col_idx[*p] = i as u32;
            values[*p] = v;
            *p += 1;
        }
    }
    t.nrows = a.ncols;
    t.ncols = a.nrows;
}

/// Square [`CsrMatrix`] from a square [`Sparse`] with sorted rows, inserting
/// an explicit zero where a diagonal entry is missing, into `out` (which keeps
/// its storage unless a diagonal entry is missing, a case Galerkin products of
/// matrices with a positive diagonal do not produce).
fn square_into(s: &Sparse, out: &mut CsrMatrix) {
    assert_eq!(s.nrows, s.ncols);
    let n = s.nrows;
    let has_diag = |i: usize| {
        s.col_idx[s.row_ptr[i]..s.row_ptr[i + 1]]
            .binary_search(&(i as u32))
            .is_ok()
    };
    if (0..n).all(has_diag) {
        let mut row_ptr = std::mem::take(&mut out.row_ptr);
        let mut col_idx = std::mem::take(&mut out.col_idx);
        let mut values = std::mem::take(&mut out.values);
        row_ptr.clone_from(&s.row_ptr);
        col_idx.clone_from(&s.col_idx);
        values.clone_from(&s.values);
        *out = CsrMatrix::new(n, row_ptr, col_idx, values);
        return;
    }
    let mut t = Vec::with_capacity(s.values.len() + n);
    for i in 0..n {
        for k in s.row_ptr[i]..s.row_ptr[i + 1] {
            t.push((i, s.col_idx[k] as usize, s.values[k]));
        }
    }
    *out = CsrMatrix::from_triplets(n, &t);
}

// ---------------------------------------------------------------------------
// Set-up: strength, aggregation, prolongation, Galerkin product.

/// What the set-up needs to know about one level's matrix, gathered in one
/// pass over it (the set-up is memory-bound): its single-precision copy for
/// the cycle, the diagonal, and, when coarsening it, the strength of
/// connection (one flag per stored entry, true for `|a_ij| >= theta
/// sqrt(|a_ii a_jj|)`, `j != i`, `a_ij != 0`) and the rows without nonzero
/// off-diagonal entries.
#[cfg(test)]
struct Analysis {
    m: Smoothable,
    strong: Vec<bool>,
    isolated: Vec<bool>,
}

/// The per-level arrays of an analysis other than the smoother, reused
/// from level to level and from set-up to set-up.
#[derive(Debug, Default)]
struct AnalysisWork {
    diag: Vec<f64>,
    inv_sqrt: Vec<f64>,
    strong: Vec<bool>,
    isolated: Vec<bool>,
}

#[cfg(test)]
fn analyse(a: &CsrMatrix, theta: Option<f64>) -> Result<Analysis, LinalgError> {
    let mut m = Smoothable::default();
    let mut w = AnalysisWork::default();
    analyse_into(a, theta, &mut m, &mut w)?;
    Ok(Analysis {
        m,
        strong: w.strong,
        isolated: w.isolated,
    })
}

/// What the set-up needs to know about the level matrix `a`, in one pass
/// (see `Analysis`): the smoother into `m`, the diagonal, strength and
/// isolated rows into `w`.
fn analyse_into(
    a: &CsrMatrix,
    theta: Option<f64>,
    m: &mut Smoothable,
    w: &mut AnalysisWork,
) -> Result<(), LinalgError> {
    let n = a.n;
    // Gauss–Seidel divides by the diagonal: a missing, zero or non-finite
    // one is an error (the first such row is reported).
    const MISSING: usize = usize::MAX;
    (0..n)
        .into_par_iter()
        .with_min_len(PAR_CHUNK)
        .map(|i| {
            a.find_diagonal(i)
                .filter(|&k| a.values[k] != 0.0 && a.values[k].is_finite())
                .unwrap_or(MISSING)
        })
        .collect_into_vec(&mut m.diag_pos);
    if let Some(row) = m.diag_pos.iter().position(|&k| k == MISSING) {
        return Err(LinalgError::ZeroPivot { row });
    }
    let diag_pos = &m.diag_pos;
    let AnalysisWork {
        diag,
        inv_sqrt,
        strong,
        isolated,
    } = w;
    diag.clear();
    diag.extend(diag_pos.iter().map(|&k| a.values[k]));
    inv_sqrt.clear();
    inv_sqrt.extend(diag.iter().map(|&d| 1.0 / d.abs().sqrt()));
    let inv_sqrt = &*inv_sqrt;
    let nnz = a.nnz();
    let values = &mut m.a.values;
    values.resize(nnz, 0.0);
    strong.resize(if theta.is_some() { nnz } else { 0 }, false);
    isolated.resize(n, false);
    // Disjoint per-block output slices, filled in parallel: the rows are
    // halved (on block boundaries) down to single blocks.
    let whole = (0, n, &mut values[..], &mut strong[..], &mut isolated[..]);
    rayon::iter::split(whole, |(s, e, ov, os, oi)| {
        let blocks = (e - s).div_ceil(SETUP_BLOCK);
        if blocks <= 1 {
            return ((s, e, ov, os, oi), None);
        }
        let mid = s + blocks / 2 * SETUP_BLOCK;
        let len = a.row_ptr[mid] - a.row_ptr[s];
        let (hv, tv) = ov.split_at_mut(len);
        let (hs, ts) = os.split_at_mut(if theta.is_some() { len } else { 0 });
        let (hi, ti) = oi.split_at_mut(mid - s);
        ((s, mid, hv, hs, hi), Some((mid, e, tv, ts, ti)))
    })
    .for_each(|(s, e, ov, os, oi)| {
        let (lo, hi) = (a.row_ptr[s], a.row_ptr[e]);
        for (o, &v) in ov.iter_mut().zip(&a.values[lo..hi]) {
            *o = v as f32;
        }
        for i in s..e {
            let (r0, r1) = (a.row_ptr[i], a.row_ptr[i + 1]);
            let (cols, vals) = (&a.col_idx[r0..r1], &a.values[r0..r1]);
            let mut offdiag = false;
            for (&c, &v) in cols.iter().zip(vals) {
                offdiag |= c as usize != i && v != 0.0;
            }
            oi[i - s] = !offdiag;
            if let Some(theta) = theta {
                let t = theta / inv_sqrt[i].max(f64::MIN_POSITIVE);
                let out = &mut os[r0 - lo..r1 - lo];
                for ((o, &c), &v) in out.iter_mut().zip(cols).zip(vals) {
                    let j = c as usize;
                    *o = (j != i) & (v != 0.0) & (v.abs() * inv_sqrt[j] >= t);
                }
            }
        }
    });
    m.inv_diag.clear();
    m.inv_diag.extend(diag.iter().map(|&d| 1.0 / d));
    m.a.nrows = n;
    m.a.row_ptr.clone_from(&a.row_ptr);
    m.a.col_idx.clone_from(&a.col_idx);
    Ok(())
}

/// Greedy aggregation (Vaněk, Mandel & Brezina 1996) on the strength graph,
/// in row order. Returns the aggregate of each row and the number of
/// aggregates; `isolated` rows (no nonzero off-diagonal entry) get `NONE`.
#[cfg(test)]
fn aggregate(a: &CsrMatrix, strong: &[bool], isolated: &[bool]) -> (Vec<u32>, usize) {
    let (mut agg, mut phase1) = (Vec::new(), Vec::new());
    let nc = aggregate_into(a, strong, isolated, &mut agg, &mut phase1);
    (agg, nc)
}

/// As `aggregate`, into `agg` (`phase1` is scratch); returns the number of
/// aggregates.
fn aggregate_into(
    a: &CsrMatrix,
    strong: &[bool],
    isolated: &[bool],
    agg: &mut Vec<u32>,
    phase1: &mut Vec<u32>,
) -> usize {
    let n = a.n;
    // Strong neighbours of i that take part in the coarse space.
    let strong_of = |i: usize| {
        let (lo, hi) = (a.row_ptr[i], a.row_ptr[i + 1]);
        a.col_idx[lo..hi]
            .iter()
            .zip(&strong[lo..hi])
            .filter(|&(&c, &s)| s && !isolated[c as usize])
            .map(|(&c, _)| c as usize)
    };

    agg.clear();
    agg.resize(n, NONE);
    let mut count = 0u32;
    // Phase 1: a free row whose strong neighbours are all free becomes the
    // root of an aggregate with them.
    for i in 0..n {
        if agg[i] != NONE || isolated[i] {
            continue;
        }
        let mut any = false;
        let mut free = true;
        for j in strong_of(i) {
            any = true;
            if agg[j] != NONE {
                free = false;
                break;
            }
        }
        if !any || !free {
            continue;
        }
        agg[i] = count;
        for j in strong_of(i) {
            agg[j] = count;
        }
        count += 1;
    }
    // Phase 2: a left-over row joins the phase-1 aggregate of the neighbour
    // it is most strongly coupled to (strong connections first, then any),
    // judged on the phase-1 assignment only so that aggregates do not creep.
    phase1.clone_from(agg);
    for i in 0..n {
        if agg[i] != NONE || isolated[i] {
            continue;
        }
        let mut best = (NONE, 0.0f64);
        for k in a.row_ptr[i]..a.row_ptr[i + 1] {
            let j = a.col_idx[k] as usize;
            let w = a.values[k].abs() * if strong[k] { 2.0 } else { 1.0 };
            if j != i && phase1[j] != NONE && w > best.1 {
                best = (phase1[j], w);
            }
        }
        agg[i] = best.0;
    }
    // Phase 3: rows with no aggregated neighbour at all form aggregates with
    // their free strong neighbours, or alone.
    for i in 0..n {
        if agg[i] != NONE || isolated[i] {
            continue;
        }
        agg[i] = count;
        for j in strong_of(i) {
            if agg[j] == NONE {
                agg[j] = count;
            }
        }
        count += 1;
    }
    count as usize
}

/// Tentative prolongator: `P_iJ = 1` if row `i` is in aggregate `J`, into `p`.
fn tentative_into(agg: &[u32], nc: usize, p: &mut Sparse) {
    p.nrows = agg.len();
    p.ncols = nc;
    p.row_ptr.clear();
    p.col_idx.clear();
    p.values.clear();
    p.row_ptr.push(0);
    for &g in agg {
        if g != NONE {
            p.col_idx.push(g);
            p.values.push(1.0);
        }
        p.row_ptr.push(p.col_idx.len());
    }
}

/// Smoothed prolongator `P = (I - omega D_F^{-1} A_F) P_t` with the filtered
/// matrix `A_F` (strong off-diagonal entries of `a`; diagonal `d_F = a_ii +`
/// the weak off-diagonal entries, so row sums are kept) and `omega = 4 / (3
/// rho)`, `rho` the Gershgorin bound `max_i 1 + sum_strong |a_ij| / d_F,i`.
fn smoothed(a: &CsrMatrix, diag: &[f64], strong: &[bool], agg: &[u32], nc: usize) -> Sparse {
    let av = view(a);
    let rows: Vec<(f64, f64)> = (0..a.n)
        .into_par_iter()
        .with_min_len(PAR_CHUNK)
        .map(|i| {
            let (mut d, mut off) = (diag[i], 0.0f64);
            for k in av.row_ptr[i]..av.row_ptr[i + 1] {
                if av.col_idx[k] as usize == i {
                    continue;
                }
                if strong[k] {
                    off += av.values[k].abs();
                } else {
                    d += av.values[k];
                }
            }
            // Guard against a non-positive lumped diagonal (strongly positive
            // weak entries): fall back to a_ii.
            if d <= 0.0 || d.is_nan() {
                d = diag[i];
            }
            (d, off)
        })
        .collect();
    let rho = rows
        .iter()
        .filter(|(d, _)| *d != 0.0)
        .map(|(d, off)| 1.0 + off / d.abs())
        .fold(1.0f64, f64::max);
    let omega = 4.0 / (3.0 * rho);
    build_rows(a.n, nc, Columns::FirstSeen, |i, add| {
        if agg[i] != NONE {
            add(agg[i], 1.0);
        }
        let d = rows[i].0;
        if d == 0.0 {
            return;
        }
        let w = -omega / d;
        let (cols, vals) = av.row(i);
        for (k, (&c, &v)) in cols.iter().zip(vals).enumerate() {
            let g = agg[c as usize];
            if g == NONE {
                continue;
            }
            if c as usize == i {
                add(g, w * d);
            } else if strong[av.row_ptr[i] + k] {
                add(g, w * v);
            }
        }
    })
}

/// Galerkin product `P_t^T A P_t` of the tentative prolongator: entry `(I,
/// J)` sums `a_ij` over rows `i` of aggregate `I` and columns `j` of `J`.
/// `members` is `P_t^T`. Reads the single-precision copy of `A` (the one the
/// cycle uses, and fewer bytes to stream); sums in double precision.
fn galerkin_plain_into(
    a: &Csr32,
    agg: &[u32],
    members: &Sparse,
    work: &mut RowsWork,
    out: &mut Sparse,
) {
    let row = |ci: usize, add: &mut dyn FnMut(u32, f64)| {
        for &i in &members.col_idx[members.row_ptr[ci]..members.row_ptr[ci + 1]] {
            let (lo, hi) = (a.row_ptr[i as usize], a.row_ptr[i as usize + 1]);
            for (&c, &v) in a.col_idx[lo..hi].iter().zip(&a.values[lo..hi]) {
                let g = agg[c as usize];
                if g != NONE {
                    add(g, v as f64);
                }
            }
        }
    };
    let nc = members.nrows;
    build_rows_into(nc, nc, Columns::Sorted, row, work, out);
}

/// Dense LU factorisation with partial pivoting of the coarsest matrix.
#[derive(Clone, Default)]
struct DenseLu {
    n: usize,
    /// Row-major factors: unit lower `L` below the diagonal, `U` on and above.
    lu: Vec<f64>,
    /// At step `k`, row `k` was swapped with row `piv[k]`.
    piv: Vec<usize>,
}

impl DenseLu {
    /// Fails with [`LinalgError::ZeroPivot`] when a pivot is below `n eps`
    /// times the largest entry (numerically singular).
    fn factor(&mut self, a: &CsrMatrix) -> Result<(), LinalgError> {
        let n = a.n;
        self.n = n;
        let (lu, piv) = (&mut self.lu, &mut self.piv);
        lu.clear();
        lu.resize(n * n, 0.0);
        for i in 0..n {
            for k in a.row_ptr[i]..a.row_ptr[i + 1] {
                lu[i * n + a.col_idx[k] as usize] += a.values[k];
            }
        }
        piv.clear();
        piv.resize(n, 0);
        let scale = lu.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for k in 0..n {
            let (mut p, mut best) = (k, lu[k * n + k].abs());
            for i in k + 1..n {
                let v = lu[i * n + k].abs();
                if v > best {
                    (p, best) = (i, v);
                }
            }
            if !best.is_finite() || best <= n as f64 * f64::EPSILON * scale {
                return Err(LinalgError::ZeroPivot { row: k });
            }
            piv[k] = p;
            if p != k {
                for j in 0..n {
                    lu.swap(k * n + j, p * n + j);
                }
            }
            let inv = 1.0 / lu[k * n + k];
            let (top, bottom) = lu.split_at_mut((k + 1) * n);
            let row_k = &top[k * n..];
            for row_i in bottom.chunks_exact_mut(n) {
                let l = row_i[k] * inv;
                row_i[k] = l;
                if l != 0.0 {
                    for j in k + 1..n {
                        row_i[j] -= l * row_k[j];
                    }
                }
            }
        }
        Ok(())
    }

    /// Solves in place: `x` holds the right-hand side on entry.
    fn solve(&self, x: &mut [f64]) {
        let n = self.n;
        for k in 0..n {
            x.swap(k, self.piv[k]);
        }
        for i in 0..n {
            let row = &self.lu[i * n..i * n + i];
            let s: f64 = row.iter().zip(&x[..i]).map(|(l, x)| l * x).sum();
            x[i] -= s;
        }
        for i in (0..n).rev() {
            let row = &self.lu[i * n + i + 1..(i + 1) * n];
            let s: f64 = row.iter().zip(&x[i + 1..]).map(|(u, x)| u * x).sum();
            x[i] = (x[i] - s) / self.lu[i * n + i];
        }
    }
}

// ---------------------------------------------------------------------------
// The hierarchy and the cycle.

/// A level matrix with what Gauss–Seidel needs.
#[derive(Clone, Default)]
struct Smoothable {
    a: Csr32,
    /// Position of `a_ii` in each row.
    diag_pos: Vec<usize>,
    /// `1 / a_ii`.
    inv_diag: Vec<f64>,
}

impl Smoothable {
    fn n(&self) -> usize {
        self.a.nrows
    }

    fn sweep(&self, b: &[f64], x: &mut [f64], old: &mut [f64], sweep: Sweep) {
        gauss_seidel(self, b, x, old, sweep);
    }
}

/// One level above the coarsest.
#[derive(Clone, Default)]
struct Level {
    m: Smoothable,
    /// Prolongator, `n x n_coarse`.
    p: Csr32,
    /// Restriction `P^T`, `n_coarse x n`.
    r: Csr32,
}

/// Solver of the coarsest level.
#[derive(Clone)]
enum Coarsest {
    /// Dense LU (the level has at most `max_coarse` rows).
    Dense(DenseLu),
    /// Coarsening stalled above `max_coarse` rows (or `max_levels` was
    /// reached): a few symmetric Gauss–Seidel sweeps instead.
    Smooth(Smoothable),
}

/// Per-level scratch vectors.
#[derive(Debug, Clone, Default)]
struct LevelWork {
    /// Residual / copy of the iterate on this level (length `n`).
    tmp: Vec<f64>,
    /// Right-hand side and solution of the next coarser level.
    bc: Vec<f64>,
    xc: Vec<f64>,
    /// Coarse residual and correction of the extra coarse cycles (W-cycle).
    rc: Vec<f64>,
    ec: Vec<f64>,
}

/// Scratch of an AMG cycle, kept in a [`PreconditionerWorkspace`].
#[derive(Debug, Clone, Default)]
pub(crate) struct AmgWork {
    levels: Vec<LevelWork>,
    /// Scratch of a [`Coarsest::Smooth`] level.
    coarse_tmp: Vec<f64>,
}

/// Aggregation algebraic multigrid preconditioner: one cycle per
/// [`Preconditioner::apply`]. See the module documentation.
pub struct Amg {
    /// Which build this is ([`Amg::build_id`]).
    build: u64,
    levels: Vec<Level>,
    coarsest: Coarsest,
    coarse_n: usize,
    opts: AmgOptions,
    store: SetupStore,
}

/// Storage of the set-up kept for the next [`Amg::rebuild`]: a hierarchy of no
/// larger levels is then rebuilt without allocating.
#[derive(Default)]
struct SetupStore {
    /// Levels not in use (deepest first, so that `pop` hands out the finest).
    spare: Vec<Level>,
    /// The Galerkin matrix of each level below the finest (f64, the next
    /// level's input).
    coarse: Vec<CsrMatrix>,
    /// Storage of the coarsest solvers not in use.
    dense: DenseLu,
    smooth: Smoothable,
    /// The level being analysed.
    stage: Smoothable,
    analysis: AnalysisWork,
    agg: Vec<u32>,
    phase1: Vec<u32>,
    p: Sparse,
    r: Sparse,
    product: Sparse,
    next: Vec<usize>,
    rows: RowsWork,
}

/// A CSR matrix of [`Amg::export`], possibly rectangular (a prolongator or a
/// restriction).
#[derive(Debug, Clone, PartialEq)]
pub struct ExportedCsr {
    pub nrows: usize,
    pub row_ptr: Vec<usize>,
    pub col_idx: Vec<u32>,
    pub values: Vec<f64>,
}

/// An [`Amg`] hierarchy as plain arrays: [`Amg::export`].
#[derive(Debug, Clone)]
pub struct AmgExport {
    /// Each level above the coarsest: its matrix A, prolongator P and restriction R.
    pub levels: Vec<[ExportedCsr; 3]>,
    /// Rows of the coarsest level.
    pub coarse_n: usize,
    /// The coarsest matrix's inverse, row-major (`None`: smoothed, not solved).
    pub coarse_inverse: Option<Vec<f64>>,
    pub opts: AmgOptions,
}

/// Sizes of an [`Amg`] hierarchy, for diagnostics and logs.
#[derive(Debug, Clone, PartialEq)]
pub struct AmgInfo {
    /// Rows of each level, finest first; the last is the coarsest.
    pub rows: Vec<usize>,
    /// Stored entries of each level's matrix (the coarsest counted dense
    /// when it is solved by LU).
    pub nnz: Vec<usize>,
    /// Sum of `nnz` over the levels divided by the finest level's `nnz`.
    pub operator_complexity: f64,
    /// Whether the coarsest level is solved by dense LU (else by smoothing,
    /// because coarsening stalled).
    pub dense_coarsest: bool,
}

impl std::fmt::Debug for Amg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Amg")
            .field("info", &self.info())
            .field("opts", &self.opts)
            .finish()
    }
}

/// The next [`Amg::build_id`] (process-wide, so that no two builds share one).
static NEXT_BUILD: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

impl Amg {
    /// Which build of a hierarchy this is: a new one for every [`Amg::new`] and
    /// [`Amg::rebuild`] in the process, so that a copy of the hierarchy elsewhere (the
    /// GPU backend's, uploaded from [`Amg::export`]) knows when it is out of date.
    pub fn build_id(&self) -> u64 {
        self.build
    }

    /// Builds the hierarchy for `a`. Fails with [`LinalgError::ZeroPivot`]
    /// if a diagonal entry is missing, zero or not finite (the smoother divides
    /// by it; `row` is then a row of the level where this happened, the finest
    /// for any matrix with a positive diagonal) or if the coarsest matrix is
    /// numerically singular (`row`: the pivot step of its dense LU).
    pub fn new(a: &CsrMatrix, opts: &AmgOptions) -> Result<Amg, LinalgError> {
        let mut amg = Amg {
            build: 0,
            levels: Vec::new(),
            coarsest: Coarsest::Dense(DenseLu::default()),
            coarse_n: 0,
            opts: opts.clone(),
            store: SetupStore::default(),
        };
        amg.rebuild(a)?;
        Ok(amg)
    }

    /// Builds the hierarchy for `a` anew (same options), into the storage of
    /// the previous one. Fails as [`Amg::new`]; the hierarchy is then unusable
    /// until a rebuild succeeds.
    pub fn rebuild(&mut self, a: &CsrMatrix) -> Result<(), LinalgError> {
        self.build = NEXT_BUILD.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let opts = &self.opts;
        let st = &mut self.store;
        while let Some(l) = self.levels.pop() {
            st.spare.push(l);
        }
        match std::mem::replace(&mut self.coarsest, Coarsest::Dense(DenseLu::default())) {
            Coarsest::Dense(lu) => st.dense = lu,
            Coarsest::Smooth(m) => st.smooth = m,
        }
        self.coarse_n = 0;
        let mut depth = 0;
        loop {
            let cur: &CsrMatrix = if depth == 0 { a } else { &st.coarse[depth - 1] };
            let coarsen = cur.n > opts.max_coarse && depth + 1 < opts.max_levels;
            let theta = coarsen.then_some(opts.strength_threshold);
            // Analyse into this depth's storage of the last build (the spare levels
            // come back in depth order), so that every buffer keeps serving the same
            // level and stops growing once each level has seen its largest size.
            let mut level = st.spare.pop().unwrap_or_default();
            std::mem::swap(&mut level.m, &mut st.stage);
            analyse_into(cur, theta, &mut st.stage, &mut st.analysis)?;
            let an = &st.analysis;
            let nc = if coarsen {
                aggregate_into(cur, &an.strong, &an.isolated, &mut st.agg, &mut st.phase1)
            } else {
                0
            };
            // Stop at max_coarse rows, at max_levels, or when coarsening
            // makes no real progress (e.g. only identity rows are left).
            if !coarsen || nc == 0 || nc as f64 > 0.8 * cur.n as f64 {
                self.coarse_n = cur.n;
                self.coarsest = if cur.n <= opts.max_coarse {
                    st.dense.factor(cur)?;
                    Coarsest::Dense(std::mem::take(&mut st.dense))
                } else {
                    std::mem::swap(&mut st.smooth, &mut st.stage);
                    Coarsest::Smooth(std::mem::take(&mut st.smooth))
                };
                // The borrowed storage goes back to its level (no level at this depth).
                std::mem::swap(&mut level.m, &mut st.stage);
                st.spare.push(level);
                break;
            }
            let agg = &st.agg;
            match opts.prolongation {
                AmgProlongation::Plain => tentative_into(agg, nc, &mut st.p),
                // Smoothed aggregation (not the default) still allocates its
                // prolongator and products.
                AmgProlongation::Smoothed => {
                    st.p = smoothed(cur, &an.diag, &an.strong, agg, nc);
                }
            }
            transpose_into(st.p.view(), &mut st.r, &mut st.next);
            match opts.prolongation {
                AmgProlongation::Plain => {
                    galerkin_plain_into(&st.stage.a, agg, &st.r, &mut st.rows, &mut st.product)
                }
                AmgProlongation::Smoothed => {
                    let ap = spgemm(view(cur), st.p.view(), Columns::FirstSeen);
                    st.product = spgemm(st.r.view(), ap.view(), Columns::Sorted);
                }
            }
            std::mem::swap(&mut level.m, &mut st.stage);
            level.p.assign(st.p.view());
            level.r.assign(st.r.view());
            self.levels.push(level);
            if st.coarse.len() <= depth {
                st.coarse.push(CsrMatrix::default());
            }
            square_into(&st.product, &mut st.coarse[depth]);
            depth += 1;
        }
        Ok(())
    }

    /// The hierarchy as plain arrays, for a device to run the cycle on (the GPU
    /// backend's `gpu::amg`): each level's matrix, prolongator and restriction as the
    /// cycle stores them (f32 values, widened exactly to f64), the coarsest level's
    /// inverse (dense, row-major, from its LU factors: `None` where coarsening stalled
    /// and the coarsest level is smoothed instead), and the options.
    pub fn export(&self) -> AmgExport {
        let csr = |m: &Csr32| ExportedCsr {
            nrows: m.nrows,
            row_ptr: m.row_ptr.clone(),
            col_idx: m.col_idx.clone(),
            values: m.values.iter().map(|&v| f64::from(v)).collect(),
        };
        let coarse_inverse = match &self.coarsest {
            Coarsest::Dense(lu) => {
                let n = lu.n;
                let mut inv = vec![0.0; n * n];
                let mut e = vec![0.0; n];
                for c in 0..n {
                    e.fill(0.0);
                    e[c] = 1.0;
                    lu.solve(&mut e);
                    for r in 0..n {
                        inv[r * n + c] = e[r];
                    }
                }
                Some(inv)
            }
            Coarsest::Smooth(_) => None,
        };
        AmgExport {
            levels: self
                .levels
                .iter()
                .map(|l| [csr(&l.m.a), csr(&l.p), csr(&l.r)])
                .collect(),
            coarse_n: self.coarse_n,
            coarse_inverse,
            opts: self.opts.clone(),
        }
    }

    /// Dimension of the finest level (of the matrix given to [`Amg::new`]).
    pub fn n(&self) -> usize {
        self.levels.first().map_or(self.coarse_n, |l| l.m.n())
    }

    /// Number of levels, the coarsest included.
    pub fn num_levels(&self) -> usize {
        self.levels.len() + 1
    }

    /// Level sizes and operator complexity.
    pub fn info(&self) -> AmgInfo {
        let mut rows: Vec<usize> = self.levels.iter().map(|l| l.m.n()).collect();
        let mut nnz: Vec<usize> = self.levels.iter().map(|l| l.m.a.nnz()).collect();
        rows.push(self.coarse_n);
        let dense_coarsest = matches!(self.coarsest, Coarsest::Dense(_));
        nnz.push(match &self.coarsest {
            Coarsest::Dense(_) => self.coarse_n * self.coarse_n,
            Coarsest::Smooth(m) => m.a.nnz(),
        });
        let total: usize = nnz.iter().sum();
        AmgInfo {
            operator_complexity: total as f64 / nnz[0].max(1) as f64,
            rows,
            nnz,
            dense_coarsest,
        }
    }

    /// Sizes the cycle's scratch to this hierarchy, reusing its storage
    /// (allocates only where a level is larger than any seen before).
    fn size_work(&self, work: &mut AmgWork) {
        let w_cycle = self.opts.cycle_index > 1;
        let coarse_n = self.coarse_n;
        work.levels
            .resize_with(self.levels.len(), LevelWork::default);
        for (l, w) in work.levels.iter_mut().enumerate() {
            let nc = self.levels.get(l + 1).map_or(coarse_n, |c| c.m.n());
            w.tmp.resize(self.levels[l].m.n(), 0.0);
            w.bc.resize(nc, 0.0);
            w.xc.resize(nc, 0.0);
            w.rc.resize(if w_cycle { nc } else { 0 }, 0.0);
            w.ec.resize(if w_cycle { nc } else { 0 }, 0.0);
        }
        let coarse_tmp = match self.coarsest {
            Coarsest::Smooth(_) => coarse_n,
            Coarsest::Dense(_) => 0,
        };
        work.coarse_tmp.resize(coarse_tmp, 0.0);
    }

    /// Solves (approximately) on the coarsest level: `x ≈ A^{-1} b`.
    fn coarse_solve(&self, b: &[f64], x: &mut [f64], tmp: &mut [f64]) {
        match &self.coarsest {
            Coarsest::Dense(lu) => {
                x.copy_from_slice(b);
                lu.solve(x);
            }
            Coarsest::Smooth(m) => {
                m.sweep(b, x, tmp, Sweep::FORWARD_FROM_ZERO);
                m.sweep(b, x, tmp, Sweep::BACKWARD);
                for _ in 1..COARSE_SWEEPS {
                    m.sweep(b, x, tmp, Sweep::FORWARD);
                    m.sweep(b, x, tmp, Sweep::BACKWARD);
                }
            }
        }
    }

    /// One cycle on level `l` from a zero initial guess: `x ≈ A_l^{-1} b`.
    /// `work` holds the scratch of levels `l..`.
    fn cycle(&self, l: usize, b: &[f64], x: &mut [f64], work: &mut [LevelWork], ctmp: &mut [f64]) {
        if l == self.levels.len() {
            self.coarse_solve(b, x, ctmp);
            return;
        }
        let lev = &self.levels[l];
        let (w, rest) = work.split_first_mut().expect("one work entry per level");
        let LevelWork {
            tmp,
            bc,
            xc,
            rc,
            ec,
        } = w;
        // Pre-smoothing from x = 0 (forward, backward, ... sweeps), then
        // the restricted residual bc = R (b - A x).
        let pre = self.opts.pre_sweeps;
        if pre == 0 {
            lev.r.mul(b, bc);
        } else {
            lev.m.sweep(b, x, tmp, Sweep::FORWARD_FROM_ZERO);
            for k in 1..pre {
                lev.m
                    .sweep(b, x, tmp, Sweep::alternating(Direction::Forward, k));
            }
            lev.m.a.residual(b, x, tmp);
            lev.r.mul(tmp, bc);
        }
        self.cycle(l + 1, bc, xc, rest, ctmp);
        if l + 1 < self.levels.len() {
            // W-cycle: further cycles on the coarse residual.
            let ac = &self.levels[l + 1].m.a;
            for _ in 1..self.opts.cycle_index {
                ac.residual(bc, xc, rc);
                self.cycle(l + 1, rc, ec, rest, ctmp);
                for (x, e) in xc.iter_mut().zip(ec.iter()) {
                    *x += e;
                }
            }
        }
        if pre == 0 {
            lev.p.mul_scaled(xc, self.opts.coarse_correction_scale, x);
        } else {
            lev.p.mul_add(xc, self.opts.coarse_correction_scale, x);
        }
        // Post-smoothing (backward, forward, ... sweeps).
        for k in 0..self.opts.post_sweeps {
            lev.m
                .sweep(b, x, tmp, Sweep::alternating(Direction::Backward, k));
        }
    }
}

impl Preconditioner for Amg {
    fn kind(&self) -> super::PreconditionerKind<'_> {
        super::PreconditionerKind::Amg(self)
    }

    /// One cycle for `A z = r` from `z = 0`. Allocates only to grow `work`.
    fn apply(&self, r: &[f64], z: &mut [f64], work: &mut PreconditionerWorkspace) {
        assert_eq!(r.len(), self.n(), "Amg::apply: r has the wrong length");
        assert_eq!(z.len(), self.n(), "Amg::apply: z has the wrong length");
        self.size_work(&mut work.amg);
        let AmgWork { levels, coarse_tmp } = &mut work.amg;
        self.cycle(0, r, z, levels, coarse_tmp);
    }
}

// ---------------------------------------------------------------------------
// Gauss–Seidel.

/// Order of the rows in a Gauss–Seidel sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Direction {
    Forward,
    Backward,
}

/// What `x` holds when a sweep starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Guess {
    /// The current iterate.
    Current,
    /// Zero, whatever `x` holds (it is overwritten; a forward sweep then skips
    /// the entries right of the diagonal, which multiply zeros).
    Zero,
}

/// One Gauss–Seidel sweep: its direction and its starting guess.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Sweep {
    direction: Direction,
    guess: Guess,
}

impl Sweep {
    const FORWARD_FROM_ZERO: Sweep = Sweep {
        direction: Direction::Forward,
        guess: Guess::Zero,
    };
    const FORWARD: Sweep = Sweep {
        direction: Direction::Forward,
        guess: Guess::Current,
    };
    const BACKWARD: Sweep = Sweep {
        direction: Direction::Backward,
        guess: Guess::Current,
    };

    /// Sweep `k` (from 0) of a series from the current iterate that alternates
    /// directions, starting with `first`.
    fn alternating(first: Direction, k: usize) -> Sweep {
        match (first, k % 2) {
            (Direction::Forward, 0) | (Direction::Backward, 1) => Sweep::FORWARD,
            _ => Sweep::BACKWARD,
        }
    }
}

/// One Gauss–Seidel sweep for `A x = b` (`m.a`), in the direction of `sweep`, in
/// residual form `x_i += (b_i - sum_j a_ij x_j) / a_ii`, from the guess of `sweep`.
///
/// Levels with more than `PAR_THRESHOLD` rows are cut into `GS_BLOCKS`
/// contiguous blocks swept in parallel: Gauss–Seidel inside a block and, for
/// columns in other blocks, the values from before the sweep (copied to
/// `old`), so the result does not depend on the scheduling.
fn gauss_seidel(m: &Smoothable, b: &[f64], x: &mut [f64], old: &mut [f64], sweep: Sweep) {
    let (a, diag_pos, inv_diag) = (&m.a, &m.diag_pos, &m.inv_diag);
    let forward = sweep.direction == Direction::Forward;
    let zero_guess = sweep.guess == Guess::Zero;
    let n = a.nrows;
    let (rp, ci, va) = (&a.row_ptr, &a.col_idx, &a.values);
    let skip_upper = zero_guess && forward;
    // Sweeps the block of rows s..s + xb.len(), reading `outside` (None:
    // zero) for columns outside the block.
    let sweep = |s: usize, xb: &mut [f64], outside: Option<&[f64]>| {
        let e = s + xb.len();
        let mut row = |i: usize| {
            let (lo, d) = (rp[i], diag_pos[i]);
            let hi = if skip_upper { d } else { rp[i + 1] };
            let (cols, vals) = (&ci[lo..hi], &va[lo..hi]);
            let mut acc = b[i];
            let inside = cols
                .first()
                .is_none_or(|&c| c as usize >= s && (cols[cols.len() - 1] as usize) < e);
            if inside {
                // Two partial sums; the one holding the values just updated
                // (left of the diagonal going forward, right going backward)
                // comes last and in sweep order, so that the dependency on the
                // previous row is short and consecutive rows overlap in the
                // pipeline.
                let (cl, vl) = (&cols[..d - lo], &vals[..d - lo]);
                let (cu, vu) = (&cols[d - lo..], &vals[d - lo..]);
                if forward {
                    acc -= gather_dot(cu, vu, xb, s);
                    acc -= gather_dot(cl, vl, xb, s);
                } else {
                    acc -= gather_dot(cl, vl, xb, s);
                    acc -= gather_dot_rev(cu, vu, xb, s);
                }
            } else {
                for (&c, &v) in cols.iter().zip(vals) {
                    let j = c as usize;
                    let xj = if j >= s && j < e {
                        xb[j - s]
                    } else {
                        outside.map_or(0.0, |o| o[j])
                    };
                    acc -= v as f64 * xj;
                }
            }
            xb[i - s] += acc * inv_diag[i];
        };
        if forward {
            (s..e).for_each(&mut row);
        } else {
            (s..e).rev().for_each(&mut row);
        }
    };
    if n > PAR_THRESHOLD {
        let bs = n.div_ceil(GS_BLOCKS);
        let outside: Option<&[f64]> = if zero_guess {
            x.par_chunks_mut(PAR_CHUNK).for_each(|c| c.fill(0.0));
            None
        } else {
            old.par_chunks_mut(PAR_CHUNK)
                .zip(x.par_chunks(PAR_CHUNK))
                .for_each(|(o, x)| o.copy_from_slice(x));
            Some(old)
        };
        x.par_chunks_mut(bs)
            .enumerate()
            .for_each(|(k, xb)| sweep(k * bs, xb, outside));
    } else {
        if zero_guess {
            x.fill(0.0);
        }
        sweep(0, x, None);
    }
}

/// `sum_k v[k] x[c[k] - s]` with four partial sums (short dependency
/// chains); the last entry is added last.
#[inline(always)]
fn gather_dot(c: &[u32], v: &[f32], x: &[f64], s: usize) -> f64 {
    let mut acc = [0.0f64; 4];
    let m = c.len() / 4 * 4;
    for (c4, v4) in c[..m].chunks_exact(4).zip(v[..m].chunks_exact(4)) {
        for k in 0..4 {
            acc[k] += v4[k] as f64 * x[c4[k] as usize - s];
        }
    }
    let mut t = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (&c, &v) in c[m..].iter().zip(&v[m..]) {
        t += v as f64 * x[c as usize - s];
    }
    t
}

/// As [`gather_dot`], from the last entry to the first.
#[inline(always)]
fn gather_dot_rev(c: &[u32], v: &[f32], x: &[f64], s: usize) -> f64 {
    let mut acc = [0.0f64; 4];
    let r = c.len() % 4;
    for (c4, v4) in c[r..].chunks_exact(4).zip(v[r..].chunks_exact(4)) {
        for k in 0..4 {
            acc[k] += v4[k] as f64 * x[c4[k] as usize - s];
        }
    }
    let mut t = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (&c, &v) in c[..r].iter().zip(&v[..r]).rev() {
        t += v as f64 * x[c as usize - s];
    }
    t
}

#[cfg(test)]
mod tests {
    /// A hierarchy rebuilt into the storage of another (larger, then smaller,
    /// then larger matrix) applies exactly as a freshly built one: nothing of
    /// the old hierarchy leaks into the new (bitwise: same operations in the
    /// same order), and a workspace sized for another hierarchy is resized.
    #[test]
    fn rebuild_in_used_storage_equals_a_fresh_build() {
        let mut amg = Amg::new(&poisson_2d(70, 60), &AmgOptions::default()).unwrap();
        let mut work = PreconditionerWorkspace::default();
        for (nx, ny) in [(40, 30), (75, 64), (9, 9)] {
            let a = poisson_2d(nx, ny);
            amg.rebuild(&a).unwrap();
            let fresh = Amg::new(&a, &AmgOptions::default()).unwrap();
            let r = random_vec(a.n, 3);
            let (mut z1, mut z2) = (vec![0.0; a.n], vec![0.0; a.n]);
            amg.apply(&r, &mut z1, &mut work);
            fresh.apply(&r, &mut z2, &mut PreconditionerWorkspace::default());
            assert_eq!(z1, z2, "{nx} x {ny}");
            assert_eq!(amg.info(), fresh.info());
        }
    }

    use super::super::test_util::*;
    use super::super::{bicgstab, BicgstabWorkspace, Ilu0, SolveStats, SolverOptions};
    use super::*;

    /// BiCGStab from x = 0 to the relative residual `tol`. Asserts
    /// convergence, and that the reported residual agrees with an independent
    /// recomputation (to 1e-3 of itself: both are the same f64 quantity,
    /// summed in different orders).
    fn solve(a: &CsrMatrix, b: &[f64], pc: &dyn Preconditioner, tol: f64) -> SolveStats {
        let mut x = vec![0.0; a.n];
        let mut ws = BicgstabWorkspace::new(a.n);
        let opts = SolverOptions {
            tolerance: tol,
            max_iterations: 2000,
        };
        let st = bicgstab(a, b, &mut x, pc, &opts, &mut ws);
        assert!(st.converged, "{st:?}");
        let mut ax = vec![0.0; a.n];
        a.spmv(&x, &mut ax);
        let r: Vec<f64> = b.iter().zip(&ax).map(|(b, ax)| b - ax).collect();
        let check = ref_norm(&r) / ref_norm(b);
        assert!(check <= tol * (1.0 + 1e-3), "recomputed residual {check}");
        assert!((check - st.relative_residual).abs() <= 1e-3 * check);
        st
    }

    /// 2D 5-point Poisson on 64^2, 128^2 and 256^2 nodes (256^2 = 65536 rows
    /// also runs the parallel hybrid Gauss–Seidel). BiCGStab + AMG reaches
    /// 1e-8 with an iteration count that grows by at most 1.5x over the two
    /// refinements (measured 10, 11, 11), whereas ILU(0) roughly doubles per
    /// refinement (45, 80, 174), and AMG needs fewer iterations than ILU(0)
    /// at 256^2. Both presets are checked.
    #[test]
    fn poisson_iterations_nearly_mesh_independent() {
        for opts in [AmgOptions::default(), AmgOptions::smoothed_aggregation()] {
            let mut its = Vec::new();
            let mut ilu_its = 0;
            for m in [64, 128, 256] {
                let a = poisson_2d(m, m);
                let b = random_vec(a.n, m as u64);
                let amg = Amg::new(&a, &opts).unwrap();
                its.push(solve(&a, &b, &amg, 1e-8).iterations);
                ilu_its = solve(&a, &b, &Ilu0::new(&a).unwrap(), 1e-8).iterations;
            }
            assert!(
                its[2] as f64 <= 1.5 * its[0] as f64,
                "{:?}: {its:?}",
                opts.prolongation
            );
            assert!(its[2] < ilu_its, "AMG {its:?} vs ILU(0) {ilu_its}");
        }
    }

    /// A real SPH pressure matrix (free-surface tank, 42k rows, ~20
    /// nonzeros per row, identity rows for the surface and dummy particles):
    /// AMG reaches 1e-8 and needs far fewer iterations than ILU(0) (measured
    /// 9 against 104; asserted: at most a quarter).
    #[test]
    fn sph_tank_beats_ilu0() {
        let (a, b) = sph::ppe(&sph::tank(140));
        assert!(a.n > 40_000);
        let amg = Amg::new(&a, &AmgOptions::default()).unwrap();
        let it = solve(&a, &b, &amg, 1e-8).iterations;
        let it0 = solve(&a, &b, &Ilu0::new(&a).unwrap(), 1e-8).iterations;
        assert!(4 * it <= it0, "AMG {it} vs ILU(0) {it0}");
        assert!(it <= 20, "AMG {it}");
    }

    /// Other SPH matrices converge too, with both presets, in at most 20
    /// iterations (measured 7 to 11): the cylinder case (inlet, outlet with
    /// p = 0, periodic sides, a body with its dummies; 13k rows), a tank
    /// whose fluid particles are moved randomly by up to 0.2 dx (irregular
    /// stencils, more small positive off-diagonal entries), and the fully
    /// periodic Taylor–Green case (no Dirichlet row: singular up to a
    /// constant, one row pinned; 10k rows). faer's sparse LU (`DirectLu`) is the exact
    /// reference: the iterate is within 100 tol of it.
    #[test]
    fn sph_cylinder_disordered_and_periodic_converge() {
        let mut tank = sph::tank(70);
        sph::jitter(&mut tank, 0.2);
        for sim in [sph::cylinder(0.2), tank, sph::periodic(0.01)] {
            let (a, b) = sph::ppe(&sim);
            let exact = crate::linalg::DirectLu::new(&a).unwrap().solve(&b);
            for opts in [AmgOptions::default(), AmgOptions::smoothed_aggregation()] {
                let amg = Amg::new(&a, &opts).unwrap();
                assert!(amg.num_levels() >= 3, "{:?}", amg.info());
                let it = solve(&a, &b, &amg, 1e-8).iterations;
                assert!(it <= 20, "{}: {:?}: {it}", sim.case.name, opts.prolongation);
                let mut x = vec![0.0; a.n];
                let opts = SolverOptions {
                    tolerance: 1e-8,
                    max_iterations: 2000,
                };
                bicgstab(
                    &a,
                    &b,
                    &mut x,
                    &amg,
                    &opts,
                    &mut BicgstabWorkspace::new(a.n),
                );
                let d: Vec<f64> = x.iter().zip(&exact).map(|(x, e)| x - e).collect();
                let err = ref_norm(&d) / ref_norm(&exact);
                // Worst case cond(A) x tol (cond about (L / dx)^2, up to 2e4 here);
                // measured 1.1e-10 to 9.5e-9 (the AMG cycle reduces all modes alike),
                // so 100 tol is two orders above it and far below the worst case.
                assert!(
                    err <= 100.0 * opts.tolerance,
                    "{}: {err:e} from faer's LU",
                    sim.case.name
                );
            }
        }
    }

    /// One application is a fixed linear operator (as BiCGStab requires):
    /// M(r1 + 2 r2) = M r1 + 2 M r2 up to rounding, 1e-12 relative to the
    /// norms (the cycle is a composition of linear maps evaluated in f64).
    /// It is also deterministic: set-up and application under 1 and 2 rayon
    /// threads give bit-identical results (fixed partitions everywhere), and
    /// a repeated application reuses the scratch without changing the result.
    #[test]
    fn apply_is_linear_and_thread_count_independent() {
        let a = poisson_2d(256, 256);
        let n = a.n;
        let (r1, r2) = (random_vec(n, 1), random_vec(n, 2));
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let amg = Amg::new(&a, &AmgOptions::default()).unwrap();
                let mut work = PreconditionerWorkspace::default();
                let mut z1 = vec![0.0; n];
                amg.apply(&r1, &mut z1, &mut work);
                let mut again = vec![7.0; n];
                amg.apply(&r1, &mut again, &mut work);
                assert_eq!(z1, again);
                let mut z2 = vec![0.0; n];
                amg.apply(&r2, &mut z2, &mut work);
                let r12: Vec<f64> = r1.iter().zip(&r2).map(|(a, b)| a + 2.0 * b).collect();
                let mut z12 = vec![0.0; n];
                amg.apply(&r12, &mut z12, &mut work);
                (z1, z2, z12)
            })
        };
        let (z1, z2, z12) = run(2);
        let diff: Vec<f64> = (0..n).map(|i| z12[i] - z1[i] - 2.0 * z2[i]).collect();
        let scale = ref_norm(&z1) + 2.0 * ref_norm(&z2);
        assert!(
            ref_norm(&diff) <= 1e-12 * scale,
            "{}",
            ref_norm(&diff) / scale
        );
        assert_eq!(run(1), (z1, z2, z12));
    }

    /// A matrix with at most `max_coarse` rows is a single dense level, so
    /// the preconditioner is A^{-1}: A (M r) = r to 1e-12 (the 8x8 Poisson
    /// matrix has condition number ~30; LU with partial pivoting is
    /// backward stable).
    #[test]
    fn small_matrix_is_solved_exactly() {
        let a = poisson_2d(8, 8);
        let amg = Amg::new(&a, &AmgOptions::default()).unwrap();
        let mut work = PreconditionerWorkspace::default();
        assert_eq!(amg.num_levels(), 1);
        assert!(amg.info().dense_coarsest);
        let r = random_vec(a.n, 3);
        let mut z = vec![0.0; a.n];
        amg.apply(&r, &mut z, &mut work);
        let mut az = vec![0.0; a.n];
        a.spmv(&z, &mut az);
        for i in 0..a.n {
            assert!((az[i] - r[i]).abs() <= 1e-12, "row {i}");
        }
    }

    /// Identity (Dirichlet) rows that nothing couples to, as for free-surface
    /// and dummy particles, stay out of the coarse space, and the smoother
    /// solves them exactly: z_i = r_i / a_ii up to one rounding of the
    /// residual-form update (1e-15 relative).
    #[test]
    fn identity_rows_are_solved_exactly() {
        let (m, extra) = (40, 300);
        let base = poisson_2d(m, m);
        let nb = base.n;
        let mut t = Vec::new();
        for i in 0..nb {
            for k in base.row_ptr[i]..base.row_ptr[i + 1] {
                t.push((i, base.col_idx[k] as usize, base.values[k]));
            }
        }
        for k in 0..extra {
            t.push((nb + k, nb + k, 3.0));
        }
        let a = CsrMatrix::from_triplets(nb + extra, &t);
        let an = analyse(&a, Some(0.05)).unwrap();
        let (agg, nc) = aggregate(&a, &an.strong, &an.isolated);
        assert!(agg[nb..].iter().all(|&g| g == NONE));
        assert!(agg[..nb].iter().all(|&g| (g as usize) < nc));
        let amg = Amg::new(&a, &AmgOptions::default()).unwrap();
        let mut work = PreconditionerWorkspace::default();
        let r = random_vec(a.n, 4);
        let mut z = vec![0.0; a.n];
        amg.apply(&r, &mut z, &mut work);
        for i in nb..a.n {
            assert!((z[i] - r[i] / 3.0).abs() <= 1e-15 * r[i].abs(), "row {i}");
        }
    }

    /// When nothing can be aggregated (a diagonal matrix larger than
    /// `max_coarse`), the hierarchy is one level solved by Gauss–Seidel
    /// sweeps, which are exact for a diagonal matrix: z = r / d to one
    /// rounding (1e-15 relative).
    #[test]
    fn diagonal_matrix_falls_back_to_smoothing() {
        let n = 500;
        let t: Vec<(usize, usize, f64)> = (0..n).map(|i| (i, i, 1.0 + i as f64)).collect();
        let a = CsrMatrix::from_triplets(n, &t);
        let amg = Amg::new(&a, &AmgOptions::default()).unwrap();
        let mut work = PreconditionerWorkspace::default();
        assert_eq!(amg.num_levels(), 1);
        assert!(!amg.info().dense_coarsest);
        let r = random_vec(n, 5);
        let mut z = vec![0.0; n];
        amg.apply(&r, &mut z, &mut work);
        for i in 0..n {
            let expect = r[i] / (1.0 + i as f64);
            assert!((z[i] - expect).abs() <= 1e-15 * expect.abs(), "row {i}");
        }
    }

    /// Errors, never a panic or NaN: a numerically singular coarsest matrix,
    /// and a zero, non-finite or missing diagonal entry (reported with its
    /// row).
    #[test]
    fn invalid_matrices_are_errors() {
        let t: Vec<(usize, usize, f64)> = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j, 1.0)))
            .collect();
        let singular = CsrMatrix::from_triplets(3, &t);
        assert!(matches!(
            Amg::new(&singular, &AmgOptions::default()),
            Err(LinalgError::ZeroPivot { .. })
        ));
        let mut a = poisson_2d(30, 30);
        let d = a.diagonal_positions();
        a.values[d[123]] = 0.0;
        assert_eq!(
            Amg::new(&a, &AmgOptions::default()).unwrap_err(),
            LinalgError::ZeroPivot { row: 123 }
        );
        a.values[d[123]] = f64::NAN;
        assert_eq!(
            Amg::new(&a, &AmgOptions::default()).unwrap_err(),
            LinalgError::ZeroPivot { row: 123 }
        );
        // Diagonal missing from the pattern (bypassing `new`'s debug check).
        let missing = CsrMatrix {
            n: 2,
            row_ptr: vec![0, 1, 2],
            col_idx: vec![0, 0],
            values: vec![1.0, 1.0],
        };
        assert_eq!(
            Amg::new(&missing, &AmgOptions::default()).unwrap_err(),
            LinalgError::ZeroPivot { row: 1 }
        );
    }

    /// A random non-symmetric, diagonally dominant matrix without any
    /// geometric structure (aggregates are then arbitrary) still converges:
    /// the Gauss–Seidel smoother alone would. At most 50 iterations
    /// (measured about 10).
    #[test]
    fn nonsymmetric_random_matrix_converges() {
        let a = random_diag_dominant(3000, 8, 5);
        let b = random_vec(a.n, 6);
        for opts in [AmgOptions::default(), AmgOptions::smoothed_aggregation()] {
            let amg = Amg::new(&a, &opts).unwrap();
            let it = solve(&a, &b, &amg, 1e-10).iterations;
            assert!(it <= 50, "{:?}: {it}", opts.prolongation);
        }
    }

    /// The hybrid (block-parallel) Gauss–Seidel sweep on levels above
    /// `PAR_THRESHOLD` rows against a plain reference implementation of its
    /// definition (Gauss–Seidel within blocks of `n / GS_BLOCKS` rows, values
    /// from before the sweep across blocks), forward and backward, from zero
    /// and from a nonzero guess. Only the summation order differs, so they
    /// agree to 1e-12 relative.
    #[test]
    fn hybrid_gauss_seidel_matches_reference() {
        // Random columns (mostly the cross-block path) and a banded matrix
        // (mostly the in-block fast path).
        for a in [
            random_diag_dominant(PAR_THRESHOLD + 4321, 6, 8),
            poisson_2d(160, 160),
        ] {
            check_hybrid_gauss_seidel(&a);
        }
    }

    fn check_hybrid_gauss_seidel(a: &CsrMatrix) {
        assert!(a.n > PAR_THRESHOLD);
        let an = analyse(a, None).unwrap();
        let m = &an.m;
        let n = a.n;
        let b = random_vec(n, 9);
        let x0 = random_vec(n, 10);

        let bs = n.div_ceil(GS_BLOCKS);
        for (forward, zero) in [(true, true), (true, false), (false, false)] {
            let start = if zero { vec![0.0; n] } else { x0.clone() };
            let mut expect = start.clone();
            for blk in 0..n.div_ceil(bs) {
                let (s, e) = (blk * bs, ((blk + 1) * bs).min(n));
                let order: Vec<usize> = if forward {
                    (s..e).collect()
                } else {
                    (s..e).rev().collect()
                };
                for i in order {
                    // Current values inside the block, values from before the
                    // sweep outside it.
                    let ax: f64 = (a.row_ptr[i]..a.row_ptr[i + 1])
                        .map(|k| {
                            let j = a.col_idx[k] as usize;
                            let xj = if (s..e).contains(&j) {
                                expect[j]
                            } else {
                                start[j]
                            };
                            m.a.values[k] as f64 * xj
                        })
                        .sum();
                    expect[i] += (b[i] - ax) * m.inv_diag[i];
                }
            }
            let mut x = if zero { vec![5.0; n] } else { x0.clone() };
            let mut old = vec![0.0; n];
            let sweep = Sweep {
                direction: if forward {
                    Direction::Forward
                } else {
                    Direction::Backward
                },
                guess: if zero { Guess::Zero } else { Guess::Current },
            };
            m.sweep(&b, &mut x, &mut old, sweep);
            for i in 0..n {
                assert!(
                    (x[i] - expect[i]).abs() <= 1e-12 * expect[i].abs().max(1.0),
                    "forward {forward} zero {zero} row {i}: {} vs {}",
                    x[i],
                    expect[i]
                );
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod sph {
    //! Real SPH pressure Poisson matrices for the tests: particles laid out
    //! by `Simulation::new` from a case file, the matrix assembled by
    //! `scheme::pressure_matrix` exactly as in the time step.
    use super::*;
    use crate::config::{parse_case, OutletPressure};
    use crate::operators;
    use crate::particles::Kind;
    use crate::scheme::{pressure_matrix, Simulation};

    /// Free-surface tank, fluid 2 x 1 with `per_unit` particles per unit
    /// length (walls left, right and bottom; as in `benches/step.rs`).
    pub fn tank(per_unit: usize) -> Simulation {
        let text = format!(
            "{}[output]\nlog_every = 0\n",
            crate::testing::benchmark_tank("amg-tank", per_unit).toml()
        );
        Simulation::new(parse_case(&text, "amg-tank.toml").unwrap())
    }

    /// The Re = 40 cylinder case (inlet, outlet with p = 0, periodic sides,
    /// a cylinder body) at spacing `dx`, in the short domain x in [-8, 16],
    /// y in [-10, 10] to keep the tests quick (0.1: about 50k particles).
    pub fn cylinder(dx: f64) -> Simulation {
        let text = crate::validate::RE40
            .replace("dx = 0.1", &format!("dx = {dx:e}"))
            .replace("x = [-20.0, 40.0]", "x = [-8.0, 16.0]")
            .replace("y = [-20.0, 20.0]", "y = [-10.0, 10.0]");
        Simulation::new(parse_case(&text, "amg-cylinder.toml").unwrap())
    }

    /// The periodic Taylor–Green case (no wall, no free surface: the
    /// pressure matrix is singular up to a constant and one row is pinned)
    /// at spacing `dx`.
    pub fn periodic(dx: f64) -> Simulation {
        let text = include_str!("../../cases/verification/taylor-green.toml")
            .replace("dx = 0.02", &format!("dx = {dx:e}"));
        Simulation::new(parse_case(&text, "amg-periodic.toml").unwrap())
    }

    /// Moves the fluid particles by up to `amp` spacings in each direction
    /// (deterministic pseudo-random) and redoes the neighbour search and the
    /// free-surface detection: a disordered particle set, as after many
    /// time steps.
    pub fn jitter(sim: &mut Simulation, amp: f64) {
        let dx = sim.params.dx;
        let mut rng = super::super::test_util::Rng::new(99);
        let p = &mut sim.particles;
        for i in 0..p.len() {
            if p.kind[i] == Kind::Fluid {
                p.x[i] += amp * dx * rng.range(-1.0, 1.0);
                p.y[i] += amp * dx * rng.range(-1.0, 1.0);
            }
        }
        sim.refresh_neighbours(crate::scheme::Order::Reorder);
        sim.detect_free_surface();
    }

    /// The pressure matrix of `sim`'s current state and a right-hand side:
    /// -div u of the smooth field u = (sin(x/2) y, x y^2 / 10) on the active
    /// rows (mean removed when no row is Dirichlet), 0 elsewhere.
    pub fn ppe(sim: &Simulation) -> (CsrMatrix, Vec<f64>) {
        let outlet_zero_from = match (sim.open.outlet, sim.case.outlet.pressure) {
            (Some((x_out, len)), OutletPressure::Zero) => Some(x_out + 0.5 * len),
            _ => None,
        };
        let p = &sim.particles;
        let pm = pressure_matrix(p, &sim.lists, &sim.geo, outlet_zero_from);
        let n = p.len();
        let u: Vec<f64> = (0..n).map(|i| (0.5 * p.x[i]).sin() * p.y[i]).collect();
        let v: Vec<f64> = (0..n).map(|i| 0.1 * p.x[i] * p.y[i] * p.y[i]).collect();
        let mut div = vec![0.0; n];
        operators::divergence(&u, &v, &p.vol, &sim.lists, &sim.geo, &mut div);
        let unknown = |i: usize| pm.active[i] && i != pm.pin;
        let mut b: Vec<f64> = (0..n)
            .map(|i| if unknown(i) { -div[i] } else { 0.0 })
            .collect();
        if !pm.has_dirichlet {
            let (sum, cnt) = (0..n)
                .filter(|&i| unknown(i))
                .fold((0.0, 0usize), |(s, c), i| (s + b[i], c + 1));
            let mean = sum / cnt.max(1) as f64;
            (0..n).filter(|&i| unknown(i)).for_each(|i| b[i] -= mean);
        }
        (pm.a, b)
    }
}

/// Plain timing report, not a test (run by hand, see the function doc).
#[cfg(test)]
mod report {
    use super::super::{bicgstab, BicgstabWorkspace, Ilu0, SolverOptions};
    use super::*;
    use std::time::Instant;

    /// Iterations and wall-clock times of BiCGStab to 1e-8 from x = 0 with
    /// ILU(0) and with AMG (both presets), set-up included, on SPH pressure
    /// matrices (free-surface tank at 10k/40k/160k particles, cylinder case at
    /// 50k/200k). Minimum over repetitions. Run with
    /// `RAYON_NUM_THREADS=2 cargo test --release --lib amg_report -- --ignored --nocapture`
    /// (`AMG_REPORT_SIZES=10k,40k` to select).
    #[test]
    #[ignore]
    fn amg_report() {
        type Make = fn() -> crate::scheme::Simulation;
        let cases: [(&str, Make); 5] = [
            ("tank 10k", || sph::tank(70)),
            ("tank 40k", || sph::tank(140)),
            ("tank 160k", || sph::tank(280)),
            ("cylinder 50k", || sph::cylinder(0.1)),
            ("cylinder 200k", || sph::cylinder(0.05)),
        ];
        let want = std::env::var("AMG_REPORT_SIZES").unwrap_or_default();
        let so = SolverOptions {
            tolerance: 1e-8,
            max_iterations: 5000,
        };
        println!("rayon threads: {}", rayon::current_num_threads());
        println!("| matrix | rows | nnz | preconditioner | levels (rows) | iterations | set-up ms | set-up + solve ms |");
        println!("|---|---|---|---|---|---|---|---|");
        for (label, make) in cases {
            if !want.is_empty() && !want.split(',').any(|w| label.ends_with(w.trim())) {
                continue;
            }
            let (a, b) = sph::ppe(&make());
            let reps = if a.n > 100_000 { 3 } else { 5 };
            let mut ws = BicgstabWorkspace::new(a.n);
            let mut x = vec![0.0; a.n];
            let mut run = |name: &str, build: &dyn Fn() -> (Box<dyn Preconditioner>, String)| {
                let (mut t_setup, mut t_total, mut its) = (f64::INFINITY, f64::INFINITY, 0);
                let mut levels = String::new();
                for _ in 0..reps {
                    let t = Instant::now();
                    let (pc, lv) = build();
                    t_setup = t_setup.min(t.elapsed().as_secs_f64());
                    x.fill(0.0);
                    let st = bicgstab(&a, &b, &mut x, pc.as_ref(), &so, &mut ws);
                    t_total = t_total.min(t.elapsed().as_secs_f64());
                    assert!(st.converged, "{label} {name}: {st:?}");
                    its = st.iterations;
                    levels = lv;
                }
                println!(
                    "| {label} | {} | {} | {name} | {levels} | {its} | {:.1} | {:.1} |",
                    a.n,
                    a.nnz(),
                    t_setup * 1e3,
                    t_total * 1e3
                );
            };
            run("ILU(0)", &|| (Box::new(Ilu0::new(&a).unwrap()), "-".into()));
            for (name, opts) in [
                ("AMG plain (default)", AmgOptions::default()),
                ("AMG smoothed", AmgOptions::smoothed_aggregation()),
            ] {
                run(name, &|| {
                    let amg = Amg::new(&a, &opts).unwrap();
                    let rows = format!("{:?}", amg.info().rows);
                    (Box::new(amg), rows)
                });
            }
        }
    }
}
