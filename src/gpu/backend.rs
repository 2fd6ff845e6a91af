//! A hybrid backend, for testing the device stages inside the time step: the
//! `neighbours` stage on the GPU, every other stage through the [`CpuBackend`].
//!
//! `neighbours` here: the host sets the cell grid's geometry (and keeps its own grid,
//! which the outlet interpolation and the statistics read), the device bins the
//! positions ([`Binning`]), builds the CSR lists from its grid ([`Lists`]) and the
//! correction matrices ([`Operators::correction_matrices`], eqs. 3-5), and both come
//! back to the host's [`State`] for the CPU stages. So each step moves x, y, h, V up
//! and the lists and geometry down: a test of the stages in the loop, not a fast path.
//! [`super::STAGES`] says which stage runs where; `--backend gpu` still refuses (the
//! CLI is not wired to this backend).
//!
//! Schwaiger's Laplacian only: [`GpuBackend::new`] refuses the consistent Laplacian,
//! whose rows are not on the device. A device failure during a step (a lost device) is
//! not recoverable and panics with its cause, as [`Gpu`]'s downloads do.

use super::binning::Binning;
use super::lists::Lists;
use super::operators::{DeviceLists, Operators};
use super::{Gpu, GpuError};
use crate::config::{Case, Laplacian};
use crate::linalg::SolveStats;
use crate::neighbours;
use crate::scheme::open_boundary::Transfers;
use crate::scheme::StepError;
use crate::scheme::{
    Backend, BackendInfo, CpuBackend, SolverState, State, StepContext, StepTotals,
};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// The hybrid backend (see the module doc).
pub struct GpuBackend {
    gpu: &'static Gpu,
    cpu: CpuBackend,
    bin: Binning,
    lists: Lists,
    ops: Operators,
    /// Neighbour stages run on the device (shared, so a test can see them).
    pub device_neighbour_stages: Arc<AtomicUsize>,
}

impl GpuBackend {
    /// The backend on `gpu` (one device for the process: [`Box::leak`] one where it is
    /// opened) for `case`.
    pub fn new(gpu: &'static Gpu, case: &Case) -> Result<GpuBackend, GpuError> {
        if case.operators.laplacian != Laplacian::Schwaiger {
            return Err(GpuError::Unsupported(
                "the Fatehi-Manzari consistent Laplacian rows".into(),
            ));
        }
        Ok(GpuBackend {
            gpu,
            cpu: CpuBackend::default(),
            bin: Binning::new(gpu)?,
            lists: Lists::new(gpu)?,
            ops: Operators::new(gpu)?,
            device_neighbour_stages: Arc::default(),
        })
    }

    /// `neighbours` on the device: the CPU's `neighbours_at_positions`.
    fn device_neighbours(
        &mut self,
        s: &mut State<'_>,
        ctx: &StepContext<'_>,
    ) -> Result<(), GpuError> {
        let gpu = self.gpu;
        let p = &*s.particles;
        s.grid
            .rebuild(&p.x, &p.y, neighbours::max_support(&p.h), ctx.period);
        let (x, y, h, vol) = (
            gpu.upload_f64("x", &p.x),
            gpu.upload_f64("y", &p.y),
            gpu.upload_f64("h", &p.h),
            gpu.upload_f64("vol", &p.vol),
        );
        let dg = self.bin.bin(gpu, [&x, &y], p.len(), s.grid)?;
        let dl: DeviceLists =
            self.lists
                .build(gpu, &self.bin, [&x, &y, &h], (&dg, s.grid), ctx.period)?;
        let geo = self.ops.correction_matrices(gpu, &dl, &vol)?;
        let (row, nbr, pair) = dl.download(gpu);
        s.lists.fill_from_csr(&row, &nbr, &pair);
        *s.geo = geo.download(gpu);
        self.device_neighbour_stages.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }
}

impl Backend for GpuBackend {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            name: "gpu-hybrid",
            adapter: Some(self.gpu.adapter().to_string()),
        }
    }
    fn upload(&mut self, s: &mut State<'_>) {
        self.cpu.upload(s)
    }
    fn download(&mut self, s: &mut State<'_>) {
        self.cpu.download(s)
    }
    fn resized(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.cpu.resized(s, ctx)
    }
    fn reorder(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.cpu.reorder(s, ctx)
    }
    fn intermediate_positions(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.cpu.intermediate_positions(s, ctx)
    }
    fn neighbours(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        if let Err(e) = self.device_neighbours(s, ctx) {
            panic!("GPU neighbour stage failed: {e}");
        }
    }
    fn free_surface(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.cpu.free_surface(s, ctx)
    }
    fn open_boundary_values(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.cpu.open_boundary_values(s, ctx)
    }
    fn dry_walls(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.cpu.dry_walls(s, ctx)
    }
    fn dummies(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.cpu.dummies(s, ctx)
    }
    fn predictor(
        &mut self,
        s: &mut State<'_>,
        ctx: &StepContext<'_>,
    ) -> Result<[SolveStats; 2], StepError> {
        self.cpu.predictor(s, ctx)
    }
    fn pressure_increment(
        &mut self,
        s: &mut State<'_>,
        ctx: &StepContext<'_>,
    ) -> Result<SolveStats, StepError> {
        self.cpu.pressure_increment(s, ctx)
    }
    fn correction(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.cpu.correction(s, ctx)
    }
    fn max_divergence(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) -> f64 {
        self.cpu.max_divergence(s, ctx)
    }
    fn final_positions(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.cpu.final_positions(s, ctx)
    }
    fn shifting(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.cpu.shifting(s, ctx)
    }
    fn absorption(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.cpu.absorption(s, ctx)
    }
    fn open_boundary_transfer(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) -> Transfers {
        self.cpu.open_boundary_transfer(s, ctx)
    }
    fn check_positions(
        &mut self,
        s: &mut State<'_>,
        ctx: &StepContext<'_>,
    ) -> Result<(), StepError> {
        self.cpu.check_positions(s, ctx)
    }
    fn statistics(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) -> StepTotals {
        self.cpu.statistics(s, ctx)
    }
    fn solver_state(&self) -> SolverState {
        self.cpu.solver_state()
    }
    fn restore_solver_state(
        &mut self,
        state: &SolverState,
        ctx: &StepContext<'_>,
    ) -> Result<(), StepError> {
        self.cpu.restore_solver_state(state, ctx)
    }
}
