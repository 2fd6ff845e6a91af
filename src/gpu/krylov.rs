//! The sparse solve on the GPU: [`crate::linalg::bicgstab`] (right-preconditioned
//! BiCGStab, van der Vorst 1992) on a CSR matrix kept on the device, with its
//! reductions on the device and a Jacobi preconditioner.
//!
//! | kernel | does | CPU twin |
//! |---|---|---|
//! | `spmv.wgsl` `spmv`, `residual` | y = A x, r = b - A x | `CsrMatrix::spmv`, `CsrMatrix::residual` |
//! | `dot.wgsl` | a . b, a fixed tree per block of 256, then over the blocks | bicgstab's `dot` |
//! | `vector.wgsl` | axpy, the direction update | bicgstab's `axpy`, `update_direction` |
//! | `scale.wgsl` | z = d r | `Jacobi::apply` |
//! | `inv_diag.wgsl` | 1 / a_ii | `Jacobi::update` |
//!
//! # What crosses to the host
//! Vectors stay on the device. Each dot product is reduced on the device to one number,
//! which is read back (8 bytes): the host runs the iteration's scalar recurrence (rho,
//! alpha, beta, omega), the breakdown tests and the convergence test exactly as
//! [`crate::linalg::bicgstab`] does, so the two take the same iterations but for
//! round-off in the dot products. Five such reads per iteration, each a wait on the
//! queue: cheap on the software driver, the first thing to remove on a GPU (scalars on
//! the device, a convergence read every few iterations).
//!
//! # Determinism
//! Every kernel is one thread per entry with a fixed order, and the dot products are a
//! fixed binary tree set by n alone (`dot.wgsl`): no atomics, so a solve repeated on one
//! device gives the same bits, iterations included. Against the CPU the dot products are
//! summed in another order (within gamma(n) sum |a_i b_i|), so the iterates differ by
//! round-off and the iteration counts may differ where a residual lands at the
//! tolerance; both stop on the true residual below the tolerance.

use super::{Gpu, GpuError, Kernel};
use crate::linalg::{CsrMatrix, SolveStats, SolverOptions};

/// Threads per workgroup of the dot products (dot.wgsl's tile).
const DOT_BLOCK: usize = 256;

/// A CSR matrix on the device: [`CsrMatrix`] with u32 row pointers.
pub struct DeviceCsr {
    pub row: wgpu::Buffer,
    pub col: wgpu::Buffer,
    pub val: wgpu::Buffer,
    pub n: usize,
    pub nnz: usize,
}

impl DeviceCsr {
    /// `a` on the device (its row pointers must fit u32).
    pub fn upload(gpu: &Gpu, a: &CsrMatrix) -> Result<DeviceCsr, GpuError> {
        let nnz = a.values.len();
        if nnz > u32::MAX as usize {
            return Err(GpuError::TooLarge {
                threads: nnz,
                max: u32::MAX as usize,
            });
        }
        let row: Vec<u32> = a.row_ptr.iter().map(|&r| r as u32).collect();
        Ok(DeviceCsr {
            row: gpu.upload_u32("a_row", &row),
            col: gpu.upload_u32("a_col", &a.col_idx),
            val: gpu.upload_f64("a_val", &a.values),
            n: a.n,
            nnz,
        })
    }

    /// A matrix of `nrows` rows (rectangular or square) given by its arrays.
    pub fn from_parts(
        gpu: &Gpu,
        nrows: usize,
        row_ptr: &[usize],
        col_idx: &[u32],
        values: &[f64],
    ) -> DeviceCsr {
        let row: Vec<u32> = row_ptr.iter().map(|&r| r as u32).collect();
        DeviceCsr {
            row: gpu.upload_u32("a_row", &row),
            col: gpu.upload_u32("a_col", col_idx),
            val: gpu.upload_f64("a_val", values),
            n: nrows,
            nnz: values.len(),
        }
    }

    /// The matrix back on the host.
    pub fn download(&self, gpu: &Gpu) -> CsrMatrix {
        let row = gpu.download_u32(&self.row, self.n + 1);
        CsrMatrix::new(
            self.n,
            row.iter().map(|&r| r as usize).collect(),
            gpu.download_u32(&self.col, self.nnz),
            gpu.download_f64(&self.val, self.nnz),
        )
    }
}

/// The compiled solver kernels.
pub struct Krylov {
    spmv: Kernel,
    residual: Kernel,
    dot_blocks: Kernel,
    sum_blocks: Kernel,
    axpy: Kernel,
    update_direction: Kernel,
    scale: Kernel,
    inv_diag: Kernel,
}

impl Krylov {
    pub fn new(gpu: &Gpu) -> Result<Krylov, GpuError> {
        let spmv = include_str!("spmv.wgsl");
        let dot = include_str!("dot.wgsl");
        let vector = include_str!("vector.wgsl");
        let block = DOT_BLOCK as u32;
        Ok(Krylov {
            spmv: gpu.kernel(spmv, "spmv")?,
            residual: gpu.kernel(spmv, "residual")?,
            dot_blocks: gpu.kernel_sized(dot, "dot_blocks", block)?,
            sum_blocks: gpu.kernel_sized(dot, "sum_blocks", block)?,
            axpy: gpu.kernel(vector, "axpy")?,
            update_direction: gpu.kernel(vector, "update_direction")?,
            scale: gpu.kernel(include_str!("scale.wgsl"), "scale")?,
            inv_diag: gpu.kernel(include_str!("inv_diag.wgsl"), "inv_diag")?,
        })
    }

    /// y = A x.
    pub fn spmv(
        &self,
        gpu: &Gpu,
        a: &DeviceCsr,
        x: &wgpu::Buffer,
        y: &wgpu::Buffer,
    ) -> Result<(), GpuError> {
        gpu.run(&self.spmv, &[&a.row, &a.col, &a.val, x, y], a.n)
    }

    /// r = b - A x.
    pub(super) fn residual(
        &self,
        gpu: &Gpu,
        sys: (&DeviceCsr, &wgpu::Buffer),
        x: &wgpu::Buffer,
        r: &wgpu::Buffer,
    ) -> Result<(), GpuError> {
        let (a, b) = sys;
        gpu.run(&self.residual, &[&a.row, &a.col, &a.val, x, r, b], a.n)
    }

    /// y += alpha x.
    pub(super) fn axpy(
        &self,
        gpu: &Gpu,
        alpha: f64,
        x: &wgpu::Buffer,
        y: &wgpu::Buffer,
        n: usize,
    ) -> Result<(), GpuError> {
        let c = gpu.upload_f64("alpha", &[alpha]);
        gpu.run(&self.axpy, &[&c, x, y], n)
    }

    /// The Jacobi preconditioner of `a` ([`crate::linalg::Jacobi`]).
    pub fn jacobi(&self, gpu: &Gpu, a: &DeviceCsr) -> Result<DeviceJacobi, GpuError> {
        let inv_diag = gpu.storage("inv diag", a.n);
        gpu.run(&self.inv_diag, &[&a.row, &a.col, &a.val, &inv_diag], a.n)?;
        Ok(DeviceJacobi { inv_diag, n: a.n })
    }
}

/// The partial sums of the dot products of vectors of one length, level by level
/// (ceil(n / 256), then ceil of that / 256, ... down to 1).
struct DotLevels {
    n: usize,
    levels: Vec<wgpu::Buffer>,
}

impl DotLevels {
    fn new(gpu: &Gpu, n: usize) -> DotLevels {
        let mut levels = Vec::new();
        let mut len = n.max(1);
        loop {
            len = len.div_ceil(DOT_BLOCK);
            levels.push(gpu.storage("dot partials", len));
            if len == 1 {
                break;
            }
        }
        DotLevels { n, levels }
    }

    /// a . b, reduced on the device (dot.wgsl) and read back.
    fn dot(
        &self,
        gpu: &Gpu,
        k: &Krylov,
        a: &wgpu::Buffer,
        b: &wgpu::Buffer,
    ) -> Result<f64, GpuError> {
        gpu.run(&k.dot_blocks, &[a, &self.levels[0], b], self.n)?;
        let mut len = self.n.div_ceil(DOT_BLOCK);
        for w in self.levels.windows(2) {
            gpu.run(&k.sum_blocks, &[&w[0], &w[1]], len)?;
            len = len.div_ceil(DOT_BLOCK);
        }
        Ok(gpu.download_f64(self.levels.last().unwrap(), 1)[0])
    }
}

/// A preconditioner applied on the device: z = M^-1 r.
pub trait DevicePreconditioner {
    fn apply(
        &self,
        gpu: &Gpu,
        k: &Krylov,
        r: &wgpu::Buffer,
        z: &wgpu::Buffer,
    ) -> Result<(), GpuError>;
}

/// [`crate::linalg::Jacobi`] on the device: z_i = r_i / a_ii.
pub struct DeviceJacobi {
    inv_diag: wgpu::Buffer,
    n: usize,
}

impl DevicePreconditioner for DeviceJacobi {
    fn apply(
        &self,
        gpu: &Gpu,
        k: &Krylov,
        r: &wgpu::Buffer,
        z: &wgpu::Buffer,
    ) -> Result<(), GpuError> {
        gpu.run(&k.scale, &[&self.inv_diag, r, z], self.n)
    }
}

/// One system for [`Bicgstab::solve`]: the matrix, its preconditioner and the stopping
/// rule.
pub struct DeviceSystem<'a> {
    pub a: &'a DeviceCsr,
    pub pc: &'a dyn DevicePreconditioner,
    pub opts: &'a SolverOptions,
}

/// The work vectors of the GPU BiCGStab, on the device, for systems of one size.
pub struct Bicgstab {
    r: wgpu::Buffer,
    r_hat: wgpu::Buffer,
    p: wgpu::Buffer,
    v: wgpu::Buffer,
    t: wgpu::Buffer,
    z: wgpu::Buffer,
    dots: DotLevels,
}

/// True when `value` is negligible relative to `scale`: bicgstab's `negligible`.
fn negligible(value: f64, scale: f64) -> bool {
    !value.is_finite() || !scale.is_finite() || value.abs() <= f64::EPSILON * scale
}

impl Bicgstab {
    pub fn new(gpu: &Gpu, n: usize) -> Bicgstab {
        let v = |label| gpu.storage(label, n);
        Bicgstab {
            r: v("r"),
            r_hat: v("r_hat"),
            p: v("p"),
            v: v("v"),
            t: v("t"),
            z: v("z"),
            dots: DotLevels::new(gpu, n),
        }
    }

    /// The size of the systems this workspace is for.
    pub fn size(&self) -> usize {
        self.dots.n
    }

    /// a . b by the solver's own reduction (for the tests).
    #[cfg(test)]
    pub(super) fn dot_for_tests(
        &self,
        gpu: &Gpu,
        k: &Krylov,
        a: &wgpu::Buffer,
        b: &wgpu::Buffer,
    ) -> Result<f64, GpuError> {
        self.dots.dot(gpu, k, a, b)
    }

    /// Solve A x = b on the device, `x` the initial guess on entry: the iteration,
    /// restarts and stopping rule of [`crate::linalg::bicgstab`] line for line (see its
    /// documentation), the dot products reduced on the device.
    pub fn solve(
        &self,
        gpu: &Gpu,
        k: &Krylov,
        sys: &DeviceSystem<'_>,
        b: &wgpu::Buffer,
        x: &wgpu::Buffer,
    ) -> Result<SolveStats, GpuError> {
        let DeviceSystem { a, pc, opts } = *sys;
        let n = a.n;
        assert_eq!(n, self.dots.n, "Bicgstab: workspace of another size");
        let Bicgstab {
            r,
            r_hat,
            p,
            v,
            t,
            z,
            dots,
        } = self;
        let dot = |u: &wgpu::Buffer, w: &wgpu::Buffer| dots.dot(gpu, k, u, w);
        let tol = opts.tolerance;
        let b_norm = dot(b, b)?.sqrt();
        if b_norm == 0.0 {
            gpu.clear(x);
            return Ok(SolveStats {
                iterations: 0,
                relative_residual: 0.0,
                converged: true,
            });
        }
        k.residual(gpu, (a, b), x, r)?;
        let mut r_norm = dot(r, r)?.sqrt();
        let mut r_is_true = true;
        let mut converged = r_norm / b_norm <= tol;
        let mut iterations = 0;
        let mut restarts_left = 1usize;
        let mut fresh_start = true;
        let (mut rho_old, mut alpha, mut omega, mut r_hat_norm) = (1.0, 1.0, 1.0, r_norm);
        while !converged && iterations < opts.max_iterations {
            if fresh_start {
                gpu.copy_f64(r, r_hat, n);
                r_hat_norm = r_norm;
                gpu.clear(p);
                gpu.clear(v);
                (rho_old, alpha, omega) = (1.0, 1.0, 1.0);
                fresh_start = false;
            }
            iterations += 1;
            let step: Option<bool> = 'step: {
                let rho = dot(r_hat, r)?;
                if negligible(rho, r_hat_norm * r_norm) {
                    break 'step None;
                }
                let beta = (rho / rho_old) * (alpha / omega);
                rho_old = rho;
                let c = gpu.upload_f64("beta omega", &[beta, omega]);
                gpu.run(&k.update_direction, &[&c, r, p, v], n)?;
                pc.apply(gpu, k, p, z)?;
                k.spmv(gpu, a, z, v)?;
                let vr = dot(v, r_hat)?;
                let vv = dot(v, v)?;
                if negligible(vr, r_hat_norm * vv.sqrt()) {
                    break 'step None;
                }
                alpha = rho / vr;
                k.axpy(gpu, alpha, z, x, n)?;
                k.axpy(gpu, -alpha, v, r, n)?;
                r_is_true = false;
                r_norm = dot(r, r)?.sqrt();
                if r_norm / b_norm <= tol {
                    break 'step Some(true);
                }
                pc.apply(gpu, k, r, z)?;
                k.spmv(gpu, a, z, t)?;
                let ts = dot(t, r)?;
                let tt = dot(t, t)?;
                if tt == 0.0 || negligible(ts, tt.sqrt() * r_norm) {
                    break 'step None;
                }
                omega = ts / tt;
                k.axpy(gpu, omega, z, x, n)?;
                k.axpy(gpu, -omega, t, r, n)?;
                r_norm = dot(r, r)?.sqrt();
                Some(r_norm / b_norm <= tol)
            };
            if step == Some(false) {
                continue;
            }
            // Converged by the recursive residual (confirm with the true one, restart
            // on drift) or broke down (restart once): both from the true residual.
            k.residual(gpu, (a, b), x, r)?;
            r_norm = dot(r, r)?.sqrt();
            r_is_true = true;
            converged = r_norm / b_norm <= tol;
            if step.is_none() {
                if restarts_left == 0 {
                    break;
                }
                restarts_left -= 1;
            }
            fresh_start = true;
        }
        if !r_is_true {
            k.residual(gpu, (a, b), x, r)?;
            r_norm = dot(r, r)?.sqrt();
        }
        let relative_residual = r_norm / b_norm;
        Ok(SolveStats {
            iterations,
            relative_residual,
            converged: relative_residual <= tol,
        })
    }
}
