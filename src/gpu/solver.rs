//! The step's sparse solves on the device: a [`SparseSolver`] that the GPU backend puts
//! into the CPU stages' work, so that every BiCGStab of the predictor (eq. 10, the u and
//! v solves) and of the pressure stage (eq. 11, with its contact passes and the pinned
//! row's closure) runs on the device ([`Bicgstab`], reductions on the device), while the
//! matrices are assembled and the kept-preconditioner policy is decided on the host
//! (`scheme::solve::PreconditionerSlot`, one code path for both backends).
//!
//! Per solve: the matrix, the right-hand side and the guess go up; the solution comes
//! back. The preconditioner on the device follows the slot's
//! ([`crate::linalg::Preconditioner::kind`]):
//!
//! | host preconditioner | on the device |
//! |---|---|
//! | AMG ([`crate::linalg::Amg`]) | its hierarchy uploaded ([`DeviceAmg`], W-cycle with l1-Jacobi smoothing), kept while the host keeps the hierarchy ([`crate::linalg::Amg::build_id`]) |
//! | ILU(0), Jacobi | Jacobi of the matrix ([`super::krylov::DeviceJacobi`]): ILU's triangular solves are sequential; the viscous matrix is diagonally dominant |
//! | an AMG whose coarsening stalled | Jacobi (the device cycle needs a dense coarsest level) |
//! | the exact inverse (`method = "direct"`) | none: the solve stays on the host ([`bicgstab`]), counted as a host solve |
//!
//! So the device solve is the host's BiCGStab with another preconditioner: the iterates
//! differ, and both stop on the true residual below the tolerance. [`SolveCounts`] says
//! how many solves ran where, for the run log and the tests.
//!
//! One device queue: solves are serialised (a mutex), the predictor calls them one
//! after the other.

use super::amg::{AmgKernels, DeviceAmg};
use super::krylov::{Bicgstab, DeviceCsr, DeviceSystem, Krylov};
use super::{Gpu, GpuError};
use crate::linalg::{bicgstab, BicgstabWorkspace, PreconditionerKind, SolveStats};
use crate::scheme::solve::{LinearSolve, SparseSolver};
use crate::scheme::StepError;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// How many solves ran where (shared with the backend, which reports them).
#[derive(Debug, Default)]
pub struct SolveCounts {
    /// Solved on the device with the host's AMG hierarchy.
    pub device_amg: AtomicUsize,
    /// Solved on the device with Jacobi.
    pub device_jacobi: AtomicUsize,
    /// Solved on the host (the exact inverse of `method = "direct"`).
    pub host: AtomicUsize,
}

impl SolveCounts {
    pub fn get(&self) -> [usize; 3] {
        [
            self.device_amg.load(Ordering::Relaxed),
            self.device_jacobi.load(Ordering::Relaxed),
            self.host.load(Ordering::Relaxed),
        ]
    }
}

/// What the mutex guards: the kernels, the workspace of the last size, the hierarchy of
/// the last AMG build.
struct Inner {
    krylov: Krylov,
    amg_kernels: Arc<AmgKernels>,
    workspace: Option<Bicgstab>,
    /// (`Amg::build_id`, its hierarchy on the device).
    amg: Option<(u64, DeviceAmg)>,
}

/// See the module doc.
pub struct DeviceSolver {
    gpu: &'static Gpu,
    inner: Mutex<Inner>,
    pub counts: Arc<SolveCounts>,
}

impl DeviceSolver {
    pub fn new(gpu: &'static Gpu) -> Result<DeviceSolver, GpuError> {
        Ok(DeviceSolver {
            gpu,
            inner: Mutex::new(Inner {
                krylov: Krylov::new(gpu)?,
                amg_kernels: Arc::new(AmgKernels::new(gpu)?),
                workspace: None,
                amg: None,
            }),
            counts: Arc::default(),
        })
    }

    fn device_solve(
        &self,
        ls: &LinearSolve<'_>,
        b: &[f64],
        x: &mut [f64],
    ) -> Result<SolveStats, GpuError> {
        let gpu = self.gpu;
        let mut guard = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        let inner = &mut *guard;
        let n = ls.a.n;
        if inner.workspace.as_ref().is_none_or(|w| w.size() != n) {
            inner.workspace = Some(Bicgstab::new(gpu, n));
        }
        let a = DeviceCsr::upload(gpu, ls.a)?;
        let db = gpu.upload_f64("b", b);
        let dx = gpu.upload_f64("x", x);
        let k = &inner.krylov;
        let amg = match ls.pc.kind() {
            PreconditionerKind::Amg(h) => {
                let id = h.build_id();
                if inner.amg.as_ref().is_none_or(|(have, _)| *have != id) {
                    inner.amg = match DeviceAmg::new(gpu, &inner.amg_kernels, h) {
                        Ok(d) => Some((id, d)),
                        // A stalled coarsening: Jacobi below.
                        Err(GpuError::Unsupported(_)) => None,
                        Err(e) => return Err(e),
                    };
                }
                inner.amg.as_ref().filter(|(have, _)| *have == id)
            }
            _ => None,
        };
        let ws = inner.workspace.as_ref().expect("sized above");
        let st = match amg {
            Some((_, d)) => {
                let sys = DeviceSystem {
                    a: &a,
                    pc: d,
                    opts: ls.opts,
                };
                self.counts.device_amg.fetch_add(1, Ordering::Relaxed);
                ws.solve(gpu, k, &sys, &db, &dx)?
            }
            None => {
                let jac = k.jacobi(gpu, &a)?;
                let sys = DeviceSystem {
                    a: &a,
                    pc: &jac,
                    opts: ls.opts,
                };
                self.counts.device_jacobi.fetch_add(1, Ordering::Relaxed);
                ws.solve(gpu, k, &sys, &db, &dx)?
            }
        };
        x.copy_from_slice(&gpu.download_f64(&dx, n));
        Ok(st)
    }
}

impl SparseSolver for DeviceSolver {
    fn solve(
        &self,
        ls: &LinearSolve<'_>,
        b: &[f64],
        x: &mut [f64],
    ) -> Result<SolveStats, StepError> {
        if matches!(ls.pc.kind(), PreconditionerKind::Exact) {
            // The exact inverse is a host factorisation: the solve stays on the host.
            self.counts.host.fetch_add(1, Ordering::Relaxed);
            let mut ws = BicgstabWorkspace::new(ls.a.n);
            return Ok(bicgstab(ls.a, b, x, ls.pc, ls.opts, &mut ws));
        }
        // A device failure (a lost device, a system beyond one dispatch) is a failed
        // solve of this stage, with its cause.
        self.device_solve(ls, b, x)
            .map_err(|e| StepError::Preconditioner {
                stage: ls.which.name(),
                message: format!("GPU solve: {e}"),
            })
    }
}
