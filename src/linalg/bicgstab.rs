//! Right-preconditioned BiCGStab (van der Vorst 1992) with a reusable
//! workspace.
//!
//! The vector kernels below (dot products, fused dot pairs, axpy-type
//! updates) are deliberately small and explicit: they are the operations the
//! GPU backend mirrors. Dot products are deterministic: serial for short
//! vectors, and for long ones a fixed partition into `PAR_CHUNK` blocks whose
//! partial sums are added in order, so results do not depend on the rayon
//! thread count or scheduling.

use rayon::prelude::*;

use super::{CsrMatrix, Preconditioner, PreconditionerWorkspace, PAR_CHUNK, PAR_THRESHOLD};

/// Stopping parameters for the iterative solvers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverOptions {
    /// Required true relative residual `|b - A x| / |b|`.
    pub tolerance: f64,
    /// Maximum number of BiCGStab iterations (each: 2 SpMV, 2 preconditioner
    /// applications).
    pub max_iterations: usize,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            tolerance: 1e-8,
            max_iterations: 1000,
        }
    }
}

/// Outcome of a solve.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SolveStats {
    /// Iterations performed (an iteration that broke down counts).
    pub iterations: usize,
    /// True relative residual `|b - A x| / |b|` of the returned `x`,
    /// recomputed from scratch at the end (0 when `b == 0`).
    pub relative_residual: f64,
    /// `relative_residual <= tolerance`.
    pub converged: bool,
}

/// Work vectors of [`bicgstab`], kept between solves so that the time loop
/// does not allocate. Grows (or shrinks) itself when the system size changes.
#[derive(Debug, Clone, Default)]
pub struct BicgstabWorkspace {
    r: Vec<f64>,
    r_hat: Vec<f64>,
    p: Vec<f64>,
    v: Vec<f64>,
    t: Vec<f64>,
    /// Preconditioned direction: `M^{-1} p`, later `M^{-1} s`.
    z: Vec<f64>,
    /// Per-chunk partial sums of the parallel dot products.
    partials: Vec<[f64; 2]>,
    /// Scratch of the preconditioner's applications.
    precond: PreconditionerWorkspace,
}

impl BicgstabWorkspace {
    /// Workspace for systems of dimension `n`.
    pub fn new(n: usize) -> Self {
        let mut ws = BicgstabWorkspace::default();
        ws.resize(n);
        ws
    }

    /// Adapts the workspace to dimension `n`; allocates only when `n` exceeds
    /// every size seen before.
    pub fn resize(&mut self, n: usize) {
        for w in [
            &mut self.r,
            &mut self.r_hat,
            &mut self.p,
            &mut self.v,
            &mut self.t,
            &mut self.z,
        ] {
            w.resize(n, 0.0);
        }
        self.partials.resize(n.div_ceil(PAR_CHUNK), [0.0; 2]);
    }

    /// Dimension the workspace is currently sized for.
    pub fn len(&self) -> usize {
        self.r.len()
    }

    /// Whether the workspace is sized for an empty system.
    pub fn is_empty(&self) -> bool {
        self.r.is_empty()
    }
}

/// Serial dot product with four independent accumulators (lets the compiler
/// vectorise while keeping a fixed summation order).
#[inline]
fn dot_serial(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (a4, a_tail) = a.split_at(a.len() - a.len() % 4);
    let (b4, b_tail) = b.split_at(a4.len());
    for (x, y) in a4.chunks_exact(4).zip(b4.chunks_exact(4)) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in a_tail.iter().zip(b_tail) {
        s += x * y;
    }
    s
}

/// `a · b`.
fn dot(a: &[f64], b: &[f64], partials: &mut [[f64; 2]]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    if a.len() > PAR_THRESHOLD {
        partials
            .par_iter_mut()
            .zip(a.par_chunks(PAR_CHUNK).zip(b.par_chunks(PAR_CHUNK)))
            .for_each(|(p, (a, b))| p[0] = dot_serial(a, b));
        partials.iter().map(|p| p[0]).sum()
    } else {
        dot_serial(a, b)
    }
}

/// `(x · y, x · w)` in one sweep over `x`.
fn dot_pair(x: &[f64], y: &[f64], w: &[f64], partials: &mut [[f64; 2]]) -> (f64, f64) {
    debug_assert!(x.len() == y.len() && x.len() == w.len());
    if x.len() > PAR_THRESHOLD {
        partials
            .par_iter_mut()
            .zip(
                x.par_chunks(PAR_CHUNK)
                    .zip(y.par_chunks(PAR_CHUNK).zip(w.par_chunks(PAR_CHUNK))),
            )
            .for_each(|(p, (x, (y, w)))| *p = [dot_serial(x, y), dot_serial(x, w)]);
        partials
            .iter()
            .fold((0.0, 0.0), |(s0, s1), p| (s0 + p[0], s1 + p[1]))
    } else {
        (dot_serial(x, y), dot_serial(x, w))
    }
}

fn norm(a: &[f64], partials: &mut [[f64; 2]]) -> f64 {
    dot(a, a, partials).sqrt()
}

/// `y += alpha x`.
fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    debug_assert_eq!(x.len(), y.len());
    if y.len() > PAR_THRESHOLD {
        y.par_iter_mut()
            .zip(x.par_iter())
            .with_min_len(PAR_CHUNK)
            .for_each(|(yi, xi)| *yi += alpha * xi);
    } else {
        for (yi, xi) in y.iter_mut().zip(x) {
            *yi += alpha * xi;
        }
    }
}

/// `p = r + beta (p - omega v)`.
fn update_direction(p: &mut [f64], r: &[f64], v: &[f64], beta: f64, omega: f64) {
    debug_assert!(p.len() == r.len() && p.len() == v.len());
    if p.len() > PAR_THRESHOLD {
        p.par_iter_mut()
            .zip(r.par_iter().zip(v.par_iter()))
            .with_min_len(PAR_CHUNK)
            .for_each(|(pi, (ri, vi))| *pi = ri + beta * (*pi - omega * vi));
    } else {
        for ((pi, ri), vi) in p.iter_mut().zip(r).zip(v) {
            *pi = ri + beta * (*pi - omega * vi);
        }
    }
}

/// True when `value` is negligible relative to `scale` (a product of norms
/// bounding it by Cauchy–Schwarz), i.e. the cosine is at rounding level, or
/// when it is not finite.
#[inline]
fn negligible(value: f64, scale: f64) -> bool {
    !value.is_finite() || !scale.is_finite() || value.abs() <= f64::EPSILON * scale
}

/// Solves `A x = b` with right-preconditioned BiCGStab, `A M^{-1} y = b`,
/// `x = M^{-1} y` (van der Vorst 1992), so the residual the iteration tracks
/// is the residual of the original system.
///
/// `x` holds the initial guess on entry and the solution on exit. The
/// iteration stops when the true relative residual `|b - A x| / |b|` is at
/// most `opts.tolerance`: when the recursively updated residual reaches the
/// tolerance, the true residual is recomputed, and if it has not (residual
/// drift) the iteration restarts from the current `x` with the true residual.
/// If `|b| == 0`, `x` is set to zero and the solve reports convergence after
/// 0 iterations.
///
/// On a breakdown (`rho = r̂·r`, `r̂·v` or `omega` numerically zero) the
/// iteration is restarted once from the current `x` with a fresh shadow
/// residual; a second breakdown ends the solve, reported as not converged.
/// The returned residual is always recomputed from `x` at the end.
///
/// No allocation happens once `ws` has the right size.
pub fn bicgstab(
    a: &CsrMatrix,
    b: &[f64],
    x: &mut [f64],
    precond: &dyn Preconditioner,
    opts: &SolverOptions,
    ws: &mut BicgstabWorkspace,
) -> SolveStats {
    let n = a.n;
    assert_eq!(b.len(), n, "bicgstab: b has the wrong length");
    assert_eq!(x.len(), n, "bicgstab: x has the wrong length");
    if ws.len() != n {
        ws.resize(n);
    }
    let BicgstabWorkspace {
        r,
        r_hat,
        p,
        v,
        t,
        z,
        partials,
        precond: pw,
    } = ws;
    let tol = opts.tolerance;

    let b_norm = norm(b, partials);
    if b_norm == 0.0 {
        x.fill(0.0);
        return SolveStats {
            iterations: 0,
            relative_residual: 0.0,
            converged: true,
        };
    }

    a.residual(b, x, r);
    let mut r_norm = norm(r, partials);
    // Whether `r` currently holds the true residual b - A x.
    let mut r_is_true = true;
    let mut converged = r_norm / b_norm <= tol;
    let mut iterations = 0;
    let mut restarts_left = 1usize;
    let mut fresh_start = true;
    let (mut rho_old, mut alpha, mut omega, mut r_hat_norm) = (1.0, 1.0, 1.0, r_norm);

    while !converged && iterations < opts.max_iterations {
        if fresh_start {
            // (Re)start from the current residual, which is the true one.
            debug_assert!(r_is_true);
            r_hat.copy_from_slice(r);
            r_hat_norm = r_norm;
            p.fill(0.0);
            v.fill(0.0);
            (rho_old, alpha, omega) = (1.0, 1.0, 1.0);
            fresh_start = false;
        }
        iterations += 1;

        // One iteration; `None` on breakdown, else whether the recursive
        // residual claims convergence.
        let step = 'step: {
            let rho = dot(r_hat, r, partials);
            if negligible(rho, r_hat_norm * r_norm) {
                break 'step None;
            }
            let beta = (rho / rho_old) * (alpha / omega);
            rho_old = rho;
            update_direction(p, r, v, beta, omega);
            precond.apply(p, z, pw);
            a.spmv(z, v);
            let (vr, vv) = dot_pair(v, r_hat, v, partials);
            if negligible(vr, r_hat_norm * vv.sqrt()) {
                break 'step None;
            }
            alpha = rho / vr;
            // Half step: x += alpha M^{-1} p, s = r - alpha v (kept in r).
            axpy(alpha, z, x);
            axpy(-alpha, v, r);
            r_is_true = false;
            r_norm = norm(r, partials);
            if r_norm / b_norm <= tol {
                break 'step Some(true);
            }
            precond.apply(r, z, pw);
            a.spmv(z, t);
            let (ts, tt) = dot_pair(t, r, t, partials);
            if tt == 0.0 || negligible(ts, tt.sqrt() * r_norm) {
                break 'step None;
            }
            omega = ts / tt;
            axpy(omega, z, x);
            axpy(-omega, t, r);
            r_norm = norm(r, partials);
            Some(r_norm / b_norm <= tol)
        };

        match step {
            Some(false) => {}
            Some(true) => {
                // Confirm with the true residual; restart on drift.
                a.residual(b, x, r);
                r_norm = norm(r, partials);
                r_is_true = true;
                converged = r_norm / b_norm <= tol;
                fresh_start = true;
            }
            None => {
                a.residual(b, x, r);
                r_norm = norm(r, partials);
                r_is_true = true;
                converged = r_norm / b_norm <= tol;
                if restarts_left == 0 {
                    break;
                }
                restarts_left -= 1;
                fresh_start = true;
            }
        }
    }

    if !r_is_true {
        a.residual(b, x, r);
        r_norm = norm(r, partials);
    }
    let relative_residual = r_norm / b_norm;
    SolveStats {
        iterations,
        relative_residual,
        converged: relative_residual <= tol,
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::*;
    use super::super::{Identity, Ilu0, Jacobi};
    use super::*;

    fn rel_err(x: &[f64], x_ref: &[f64]) -> f64 {
        let d: Vec<f64> = x.iter().zip(x_ref).map(|(a, b)| a - b).collect();
        ref_norm(&d) / ref_norm(x_ref)
    }

    /// Independent true relative residual.
    fn true_rel_residual(a: &CsrMatrix, b: &[f64], x: &[f64]) -> f64 {
        let mut ax = vec![0.0; a.n];
        a.spmv(x, &mut ax);
        let r: Vec<f64> = b.iter().zip(&ax).map(|(b, ax)| b - ax).collect();
        ref_norm(&r) / ref_norm(b)
    }

    /// Manufactured solution: smooth field plus noise.
    fn manufactured(n: usize, seed: u64) -> Vec<f64> {
        let noise = random_vec(n, seed);
        (0..n)
            .map(|i| (i as f64 * 0.01).sin() + 0.1 * noise[i])
            .collect()
    }

    /// Solves `A x = A x*` from x = 0 with each preconditioner and returns the
    /// iteration counts (Identity, Jacobi, ILU(0)).
    ///
    /// With tolerance 1e-10 on the relative residual, the relative error is
    /// bounded by cond(A) * 1e-10; both test matrices have cond(A) well below
    /// 1e4, so the 1e-6 error bound has a wide margin. The reported residual
    /// must be <= tolerance and agree with an independent recomputation. faer's sparse
    /// LU (`DirectLu`) is the exact reference beside the manufactured solution: its
    /// error is cond(A) x n eps (below 1e-10 here), and each iterate is within the
    /// same 1e-6 of it.
    fn solve_all(a: &CsrMatrix, seed: u64) -> [usize; 3] {
        let x_star = manufactured(a.n, seed);
        let mut b = vec![0.0; a.n];
        a.spmv(&x_star, &mut b);
        let exact = crate::linalg::DirectLu::new(a).unwrap().solve(&b);
        let lu_err = rel_err(&exact, &x_star);
        assert!(lu_err <= 1e-10, "faer's LU: relative error {lu_err}");
        let opts = SolverOptions {
            tolerance: 1e-10,
            max_iterations: 5000,
        };
        let jacobi = Jacobi::new(a);
        let ilu = Ilu0::new(a).unwrap();
        let preconds: [&dyn Preconditioner; 3] = [&Identity, &jacobi, &ilu];
        // Deliberately wrong initial size: the workspace must resize itself.
        let mut ws = BicgstabWorkspace::new(10);
        let mut its = [0; 3];
        for (k, pc) in preconds.into_iter().enumerate() {
            let mut x = vec![0.0; a.n];
            let stats = bicgstab(a, &b, &mut x, pc, &opts, &mut ws);
            assert!(stats.converged, "preconditioner {k}: {stats:?}");
            assert!(stats.relative_residual <= opts.tolerance, "{stats:?}");
            let check = true_rel_residual(a, &b, &x);
            assert!(
                (check - stats.relative_residual).abs() <= 1e-3 * check,
                "reported {} vs recomputed {check}",
                stats.relative_residual
            );
            let err = rel_err(&x, &x_star);
            assert!(err <= 1e-6, "preconditioner {k}: relative error {err}");
            let from_lu = rel_err(&x, &exact);
            assert!(
                from_lu <= 1e-6,
                "preconditioner {k}: {from_lu} from faer's LU"
            );
            its[k] = stats.iterations;
        }
        its
    }

    /// 2D 5-point Poisson matrix, 50x50 interior nodes, Dirichlet boundaries
    /// (cond ≈ 1e3): all three preconditioners reach the manufactured
    /// solution, and ILU(0) needs fewer iterations than Jacobi, which needs no
    /// more than Identity (with a constant diagonal of 4, Jacobi is an exact
    /// power-of-two rescaling, so those two counts coincide).
    #[test]
    fn poisson_2d_all_preconditioners() {
        let a = poisson_2d(50, 50);
        let [id, jac, ilu] = solve_all(&a, 1);
        assert!(ilu < jac, "ILU(0) {ilu} vs Jacobi {jac}");
        assert!(jac <= id, "Jacobi {jac} vs Identity {id}");
    }

    /// Random non-symmetric, strictly diagonally dominant sparse matrix
    /// (margin 1.5, so cond is O(10)): all preconditioners converge to the
    /// manufactured solution.
    #[test]
    fn random_nonsymmetric_all_preconditioners() {
        let a = random_diag_dominant(3000, 8, 5);
        let [id, jac, ilu] = solve_all(&a, 2);
        assert!(ilu <= jac && ilu <= id, "{id} {jac} {ilu}");
    }

    /// The parallel kernels (n = 40 000 > PAR_THRESHOLD) give the same
    /// accuracy as the serial ones on a 200x200 Poisson problem (cond ≈ 2e4,
    /// tolerance 1e-11, so the error bound 2e-7 is below 1e-6), and two
    /// solves are bit-identical (deterministic reductions).
    #[test]
    fn parallel_path_poisson_200() {
        let a = poisson_2d(200, 200);
        let x_star = manufactured(a.n, 3);
        let mut b = vec![0.0; a.n];
        a.spmv(&x_star, &mut b);
        let opts = SolverOptions {
            tolerance: 1e-11,
            max_iterations: 5000,
        };
        let ilu = Ilu0::new(&a).unwrap();
        let mut ws = BicgstabWorkspace::new(a.n);
        let mut x1 = vec![0.0; a.n];
        let s1 = bicgstab(&a, &b, &mut x1, &ilu, &opts, &mut ws);
        assert!(s1.converged, "{s1:?}");
        assert!(rel_err(&x1, &x_star) <= 1e-6);
        let mut x2 = vec![0.0; a.n];
        let s2 = bicgstab(&a, &b, &mut x2, &ilu, &opts, &mut ws);
        assert_eq!(s1, s2);
        assert_eq!(x1, x2);
    }

    /// b = 0 returns exactly x = 0 after 0 iterations, whatever the guess.
    #[test]
    fn zero_rhs_returns_zero() {
        let a = poisson_2d(10, 10);
        let b = vec![0.0; a.n];
        let mut x = random_vec(a.n, 9);
        let mut ws = BicgstabWorkspace::new(a.n);
        let stats = bicgstab(
            &a,
            &b,
            &mut x,
            &Identity,
            &SolverOptions::default(),
            &mut ws,
        );
        assert_eq!(
            stats,
            SolveStats {
                iterations: 0,
                relative_residual: 0.0,
                converged: true
            }
        );
        assert!(x.iter().all(|&v| v == 0.0));
    }

    /// An initial guess that already satisfies the tolerance costs 0
    /// iterations and is returned unchanged.
    #[test]
    fn exact_initial_guess_zero_iterations() {
        let a = poisson_2d(10, 10);
        let x_star = manufactured(a.n, 4);
        let mut b = vec![0.0; a.n];
        a.spmv(&x_star, &mut b);
        let mut x = x_star.clone();
        let mut ws = BicgstabWorkspace::new(a.n);
        let stats = bicgstab(
            &a,
            &b,
            &mut x,
            &Identity,
            &SolverOptions::default(),
            &mut ws,
        );
        assert_eq!(stats.iterations, 0);
        assert!(stats.converged);
        assert_eq!(x, x_star);
    }

    /// Hitting max_iterations reports not converged, the iteration count, and
    /// the true residual of the returned x (recomputation agrees to rounding).
    #[test]
    fn max_iterations_reports_true_residual() {
        let a = poisson_2d(30, 30);
        let b = vec![1.0; a.n];
        let mut x = vec![0.0; a.n];
        let opts = SolverOptions {
            tolerance: 1e-12,
            max_iterations: 3,
        };
        let mut ws = BicgstabWorkspace::new(a.n);
        let stats = bicgstab(&a, &b, &mut x, &Identity, &opts, &mut ws);
        assert!(!stats.converged);
        assert_eq!(stats.iterations, 3);
        let check = true_rel_residual(&a, &b, &x);
        assert!((check - stats.relative_residual).abs() <= 1e-12 * check);
    }

    /// Skew-symmetric A with Identity: r̂·A r̂ = 0, so the first iteration
    /// breaks down (alpha undefined), the restart breaks down again, and the
    /// solver must return "not converged" with a finite x instead of NaN.
    #[test]
    fn breakdown_restarts_once_then_fails() {
        let a = CsrMatrix::from_triplets(2, &[(0, 1, 1.0), (1, 0, -1.0)]);
        let b = [1.0, 0.0];
        let mut x = [0.0; 2];
        let mut ws = BicgstabWorkspace::new(2);
        let stats = bicgstab(
            &a,
            &b,
            &mut x,
            &Identity,
            &SolverOptions::default(),
            &mut ws,
        );
        assert!(!stats.converged);
        assert_eq!(stats.iterations, 2, "one restart, then stop");
        assert_eq!(stats.relative_residual, 1.0);
        assert!(x.iter().all(|v| v.is_finite()));
    }

    /// Serial and chunked-parallel dot products agree to rounding (1e-12
    /// relative on sums of 1e5 O(1) products) and the 4-lane serial kernel
    /// handles lengths that are not multiples of 4.
    #[test]
    fn dot_kernels() {
        for n in [0, 1, 3, 4, 5, 17] {
            let a = random_vec(n, 1);
            let b = random_vec(n, 2);
            let naive: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert!((dot_serial(&a, &b) - naive).abs() <= 1e-15 * (n as f64 + 1.0));
        }
        let n = 100_003;
        let a = random_vec(n, 3);
        let b = random_vec(n, 4);
        let mut partials = vec![[0.0; 2]; n.div_ceil(PAR_CHUNK)];
        let par = dot(&a, &b, &mut partials);
        let ser = dot_serial(&a, &b);
        let scale: f64 = a.iter().zip(&b).map(|(x, y)| (x * y).abs()).sum();
        assert!((par - ser).abs() <= 1e-12 * scale);
        let (d1, d2) = dot_pair(&a, &b, &a, &mut partials);
        assert_eq!(d1, par);
        assert!((d2 - dot_serial(&a, &a)).abs() <= 1e-12 * d2);
    }
}
