//! The CPU's algebraic multigrid ([`crate::linalg::Amg`]) as a preconditioner on the
//! GPU: the hierarchy is built on the host ([`Amg::export`]: aggregates, Galerkin
//! matrices, prolongators, restrictions, the coarsest level's inverse) and uploaded;
//! the cycle runs on the device.
//!
//! The cycle is the CPU's (`Amg::cycle`): no pre-smoothing, the restricted right-hand
//! side, W-cycles (`cycle_index` coarse cycles per level, each on the coarse
//! residual), the coarse correction scaled by `coarse_correction_scale`, the coarsest
//! level solved exactly (its inverse, dense, as a matrix-vector product). One thing
//! differs: the smoother. The CPU's Gauss-Seidel sweeps are sequential within a block;
//! here each post-smoothing sweep is an l1-Jacobi sweep (`smooth.wgsl`, Baker et al.
//! 2011), fully parallel and convergent without a damping factor. So the GPU cycle is
//! another fixed linear operator than the CPU's, and BiCGStab takes another number of
//! iterations with it (the tests report both).
//!
//! | kernel | does | CPU twin |
//! |---|---|---|
//! | `spmv.wgsl` `spmv` | bc = R b; the coarsest x = A_c^-1 b (dense) | `Csr32::mul`, `DenseLu::solve` |
//! | `spmv.wgsl` `residual` | the W-cycle's coarse residual | `Csr32::residual` |
//! | `prolong.wgsl` | x = s P xc | `Csr32::mul_scaled` |
//! | `smooth.wgsl` | an l1-Jacobi sweep | (`gauss_seidel`, replaced) |
//! | `inv_l1.wgsl` | 1 / sum_j abs(a_ij) | - |
//!
//! Nothing of the cycle crosses to the host; it is deterministic as every kernel here
//! (one thread per row, fixed order, no atomics).

use super::krylov::{DeviceCsr, DevicePreconditioner, Krylov};
use super::{Gpu, GpuError, Kernel};
use crate::linalg::{Amg, ExportedCsr};
use std::sync::Arc;

/// The compiled cycle kernels (beside [`Krylov`]'s).
pub struct AmgKernels {
    prolong: Kernel,
    smooth: Kernel,
    inv_l1: Kernel,
}

impl AmgKernels {
    pub fn new(gpu: &Gpu) -> Result<AmgKernels, GpuError> {
        Ok(AmgKernels {
            prolong: gpu.kernel(include_str!("prolong.wgsl"), "prolong")?,
            smooth: gpu.kernel(include_str!("smooth.wgsl"), "l1_jacobi")?,
            inv_l1: gpu.kernel(include_str!("inv_l1.wgsl"), "inv_l1")?,
        })
    }
}

/// One level above the coarsest, on the device, with its scratch vectors.
struct Level {
    a: DeviceCsr,
    p: DeviceCsr,
    r: DeviceCsr,
    /// 1 / sum_j |a_ij|.
    d: wgpu::Buffer,
    /// The smoother's other iterate (n).
    tmp: wgpu::Buffer,
    /// The next level's right-hand side and solution, and the W-cycle's coarse
    /// residual and correction (n_coarse each).
    bc: wgpu::Buffer,
    xc: wgpu::Buffer,
    rc: wgpu::Buffer,
    ec: wgpu::Buffer,
}

/// An AMG hierarchy on the device, applied as one cycle from zero.
pub struct DeviceAmg {
    kernels: Arc<AmgKernels>,
    levels: Vec<Level>,
    /// The coarsest level's inverse (dense, as CSR).
    coarse: DeviceCsr,
    scale: wgpu::Buffer,
    cycle_index: usize,
    post_sweeps: usize,
}

fn upload(gpu: &Gpu, m: &ExportedCsr) -> DeviceCsr {
    DeviceCsr::from_parts(gpu, m.nrows, &m.row_ptr, &m.col_idx, &m.values)
}

impl DeviceAmg {
    /// Upload the hierarchy of `amg` (built on the host).
    pub fn new(gpu: &Gpu, kernels: &Arc<AmgKernels>, amg: &Amg) -> Result<DeviceAmg, GpuError> {
        let ex = amg.export();
        if ex.opts.pre_sweeps != 0 {
            return Err(GpuError::Unsupported("AMG pre-smoothing sweeps".into()));
        }
        let Some(inv) = ex.coarse_inverse else {
            return Err(GpuError::Unsupported(
                "an AMG hierarchy whose coarsening stalled (coarsest level smoothed)".into(),
            ));
        };
        let nc = ex.coarse_n;
        let dense_rows: Vec<usize> = (0..=nc).map(|r| r * nc).collect();
        let dense_cols: Vec<u32> = (0..nc * nc).map(|k| (k % nc) as u32).collect();
        let coarse = DeviceCsr::from_parts(gpu, nc, &dense_rows, &dense_cols, &inv);
        let mut levels = Vec::new();
        for [a, p, r] in &ex.levels {
            let (n, nc) = (a.nrows, r.nrows);
            let a = upload(gpu, a);
            let d = gpu.storage("l1 diag", n);
            gpu.run(&kernels.inv_l1, &[&a.row, &a.val, &d], n)?;
            levels.push(Level {
                p: upload(gpu, p),
                r: upload(gpu, r),
                a,
                d,
                tmp: gpu.storage("amg tmp", n),
                bc: gpu.storage("amg bc", nc),
                xc: gpu.storage("amg xc", nc),
                rc: gpu.storage("amg rc", nc),
                ec: gpu.storage("amg ec", nc),
            });
        }
        Ok(DeviceAmg {
            kernels: Arc::clone(kernels),
            levels,
            coarse,
            scale: gpu.upload_f64("coarse scale", &[ex.opts.coarse_correction_scale]),
            cycle_index: ex.opts.cycle_index,
            post_sweeps: ex.opts.post_sweeps,
        })
    }

    /// Levels, the coarsest included.
    pub fn num_levels(&self) -> usize {
        self.levels.len() + 1
    }

    /// One cycle for A x = b from x = 0 on level `l` (`Amg::cycle` with the smoother
    /// of the module doc).
    fn cycle(
        &self,
        gpu: &Gpu,
        k: &Krylov,
        l: usize,
        b: &wgpu::Buffer,
        x: &wgpu::Buffer,
    ) -> Result<(), GpuError> {
        let Some(lev) = self.levels.get(l) else {
            return k.spmv(gpu, &self.coarse, b, x);
        };
        k.spmv(gpu, &lev.r, b, &lev.bc)?;
        self.cycle(gpu, k, l + 1, &lev.bc, &lev.xc)?;
        if let Some(next) = self.levels.get(l + 1) {
            for _ in 1..self.cycle_index {
                k.residual(gpu, (&next.a, &lev.bc), &lev.xc, &lev.rc)?;
                self.cycle(gpu, k, l + 1, &lev.rc, &lev.ec)?;
                k.axpy(gpu, 1.0, &lev.ec, &lev.xc, lev.r.n)?;
            }
        }
        let ker = &*self.kernels;
        let p = &lev.p;
        gpu.run(
            &ker.prolong,
            &[&p.row, &p.col, &p.val, &lev.xc, x, &self.scale],
            p.n,
        )?;
        let a = &lev.a;
        for _ in 0..self.post_sweeps {
            gpu.run(
                &ker.smooth,
                &[&a.row, &a.col, &a.val, x, &lev.tmp, b, &lev.d],
                a.n,
            )?;
            gpu.copy_f64(&lev.tmp, x, a.n);
        }
        Ok(())
    }
}

impl DevicePreconditioner for DeviceAmg {
    fn apply(
        &self,
        gpu: &Gpu,
        k: &Krylov,
        r: &wgpu::Buffer,
        z: &wgpu::Buffer,
    ) -> Result<(), GpuError> {
        self.cycle(gpu, k, 0, r, z)
    }
}
