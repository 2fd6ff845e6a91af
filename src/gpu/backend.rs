//! The GPU backend of `isph run --backend gpu`: the stages ported to the device run
//! there, every other stage runs through the [`CpuBackend`] on the host store, and
//! [`GpuBackend::device_stages`] says which is which (the run log and `summary.json`
//! carry that list: a host stage is never called a GPU stage).
//!
//! On the device now:
//! * `intermediate_positions` and `final_positions` (eqs. 9 and 14, [`Positions`]):
//!   x^n and u^n go up at eq. (9) and stay on the device for eq. (14); x* and x^{n+1}
//!   come down to the host store.
//! * `neighbours`: the host sets the cell grid's geometry (and keeps its own grid,
//!   which the outlet interpolation and the statistics read), the device bins the
//!   positions ([`Binning`]), builds the CSR lists from its grid ([`Lists`]) and the
//!   correction matrices ([`Operators::correction_matrices`], eqs. 3-5); both come back
//!   to the host's [`State`] for the host stages. Schwaiger's Laplacian only: with the
//!   Fatehi-Manzari consistent rows (not on the device) the stage runs on the host.
//! * the sparse solves of `predictor` (eq. 10, u and v) and `pressure_increment`
//!   (eq. 11, its contact passes and closure included): BiCGStab with device
//!   reductions and the device form of the host's preconditioner
//!   ([`DeviceSolver`]: the AMG hierarchy with a device W-cycle; Jacobi for the
//!   viscous system). The matrices, right-hand sides and the kept-preconditioner
//!   policy are the host's, so both backends share one code path around the solves.
//! * `correction` (step 4, eqs. 12, 13, [`Correction`]): grad dp with the air term of
//!   `free_surface::add_air_pressure`, the velocity and pressure update and the
//!   dummies, on the lists, geometry and x* that `neighbours` left on the device; and
//!   `max_divergence`'s divergence (eq. 3) of the corrected velocity, still on the
//!   device (the max over fluid off the surface is taken on the host). With the
//!   consistent Laplacian (host `neighbours`) both run on the host.
//!
//! The state lives on the host between stages (upload and download are the host's), so
//! checkpoints, frames and resume are the CPU backend's: a checkpoint of either backend
//! resumes on the other ([`SolverState`] is the host slots'). Each step moves x, y, h, V
//! up and the lists and geometry down; each solve its matrix and vectors; the
//! correction u*, v*, p^n, dp, kinds, colours and links up and u, v, p and the
//! divergence down; the host's free-surface stage sends G back up (it floors the G of
//! splash rows, `operators::floor_surface_gradients`): a correct path, not yet a fast one.
//!
//! # Determinism
//! On one device and driver every kernel here is deterministic (see [`super`]), and the
//! host stages are the CPU's: a rerun, or a resume, on the same device gives the same
//! bits. Against the CPU backend the states differ by the solves' tolerance (another
//! preconditioner, dot products summed in another order) and by round-off elsewhere.
//!
//! A device failure inside `neighbours`, `correction`, `max_divergence` or the
//! position stages (a lost
//! device) is not recoverable and panics with its cause, as [`Gpu`]'s downloads do;
//! inside a solve it is the step's error.

use super::binning::Binning;
use super::correct::{Correction, CorrectionInputs};
use super::lists::Lists;
use super::operators::{DeviceGeometry, DeviceLists, Operators};
use super::positions::{DeviceStart, Positions};
use super::solver::{DeviceSolver, SolveCounts};
use super::{Gpu, GpuError};
use crate::config::{Case, Integrator, Laplacian};
use crate::linalg::SolveStats;
use crate::neighbours;
use crate::particles::Kind;
use crate::scheme::open_boundary::Transfers;
use crate::scheme::StepError;
use crate::scheme::{
    Backend, BackendInfo, CpuBackend, SolverState, State, StepContext, StepTotals,
};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// What the device `neighbours` stage leaves on the device for the later stages of the
/// same step: the lists and correction data at x*, and the arrays they were built from.
struct DeviceNear {
    lists: DeviceLists,
    geo: DeviceGeometry,
    x: wgpu::Buffer,
    y: wgpu::Buffer,
    vol: wgpu::Buffer,
}

/// The GPU backend (see the module doc).
pub struct GpuBackend {
    gpu: &'static Gpu,
    /// The host stages, their solves on the device.
    cpu: CpuBackend,
    bin: Binning,
    lists: Lists,
    ops: Operators,
    correct: Correction,
    positions: Positions,
    /// x^n and u^n of this step's device eq. (9), for its eq. (14).
    start: Option<DeviceStart>,
    /// `neighbours` (and so `correction` and `max_divergence`) on the device
    /// (Schwaiger's Laplacian).
    device_neighbours: bool,
    /// `[time] integrator = "verlet"`: the position stages run on the host.
    host_positions: bool,
    /// The lists and geometry of this step's device `neighbours`; None until it ran,
    /// and after anything that changes the host store's order or count.
    near: Option<DeviceNear>,
    /// u^{n+1}, v^{n+1} of this step's device `correction`, for `max_divergence`.
    corrected: Option<[wgpu::Buffer; 2]>,
    /// Neighbour stages run on the device (shared, so a test can see them).
    pub device_neighbour_stages: Arc<AtomicUsize>,
    /// Correction stages run on the device (shared, so a test can see them).
    pub device_correction_stages: Arc<AtomicUsize>,
    /// Where the solves ran.
    pub solves: Arc<SolveCounts>,
}

impl GpuBackend {
    /// The backend on `gpu` (one device for the process: [`super::shared`]) for `case`.
    pub fn new(gpu: &'static Gpu, case: &Case) -> Result<GpuBackend, GpuError> {
        let solver = DeviceSolver::new(gpu)?;
        let solves = Arc::clone(&solver.counts);
        Ok(GpuBackend {
            gpu,
            cpu: CpuBackend::with_device_solver(Arc::new(solver)),
            bin: Binning::new(gpu)?,
            lists: Lists::new(gpu)?,
            ops: Operators::new(gpu)?,
            correct: Correction::new(gpu)?,
            positions: Positions::new(gpu)?,
            start: None,
            device_neighbours: case.operators.laplacian == Laplacian::Schwaiger,
            host_positions: case.time.integrator == Integrator::Verlet,
            near: None,
            corrected: None,
            device_neighbour_stages: Arc::default(),
            device_correction_stages: Arc::default(),
            solves,
        })
    }

    /// What runs on the device, stage by stage (every stage not named runs on the host,
    /// through the CPU backend): the run log and `summary.json`.
    pub fn device_stages(&self) -> Vec<String> {
        let mut v = Vec::new();
        if !self.host_positions {
            v.push("intermediate_positions: eq. (9), the periodic wrap".to_string());
        }
        if self.device_neighbours {
            v.push("neighbours: cell binning, CRS lists, correction matrices (eqs. 3-5)".into());
        }
        v.push("predictor: the u and v solves of eq. (10) (BiCGStab, Jacobi)".into());
        v.push(
            "pressure_increment: the solves of eq. (11) (BiCGStab, the host's AMG hierarchy with a device W-cycle)"
                .into(),
        );
        if self.device_neighbours {
            v.push("correction: grad dp with the air term, eqs. (12), (13), the dummies".into());
            v.push("max_divergence: the divergence of eq. (3) (its max on the host)".into());
        }
        if !self.host_positions {
            v.push("final_positions: eq. (14), the periodic wrap".into());
        }
        v
    }

    /// `neighbours` on the device: the CPU's `neighbours_at_positions`.
    fn neighbours_on_device(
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
        self.near = Some(DeviceNear {
            lists: dl,
            geo,
            x,
            y,
            vol,
        });
        self.device_neighbour_stages.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    /// `correction` on the device ([`Correction`]): the CPU's `pressure::correct` and
    /// `boundary::update_dummies` on this step's device lists and geometry. Up: u*, v*,
    /// p^n, dp, kinds, colours, links; down: u^{n+1}, v^{n+1}, p^{n+1}.
    fn correction_on_device(
        &mut self,
        s: &mut State<'_>,
        ctx: &StepContext<'_>,
        near: &DeviceNear,
    ) -> Result<(), GpuError> {
        let gpu = self.gpu;
        let p = &mut *s.particles;
        let n = p.len();
        let dp = self.cpu.pressure_increment_values();
        let kind = gpu.upload_u32("kind", &Correction::kinds(p));
        let (colour, link, bdp) = (
            gpu.upload_f64("colour", &p.colour),
            gpu.upload_u32("link", &p.link),
            gpu.upload_f64("dp", &dp[..n]),
        );
        let (u, v, pr) = (
            gpu.upload_f64("u", &p.u),
            gpu.upload_f64("v", &p.v),
            gpu.upload_f64("p", &p.p),
        );
        let inp = CorrectionInputs {
            kind: &kind,
            colour: &colour,
            link: &link,
            x: &near.x,
            y: &near.y,
            dp: &bdp,
            // The correction's impulse acts over dt, or dt/2 in the velocity-Verlet step.
            dt: ctx.implicit_dt(),
            gravity: [ctx.params.gx, ctx.params.gy],
            period: ctx.period,
        };
        let dnear = (&near.lists, &near.vol, &near.geo);
        self.correct
            .run(gpu, &self.ops, dnear, &inp, [&u, &v, &pr])?;
        p.u = gpu.download_f64(&u, n);
        p.v = gpu.download_f64(&v, n);
        p.p = gpu.download_f64(&pr, n);
        // The next solve's initial guess, as `pressure::correct` keeps it.
        p.dp.copy_from_slice(&dp[..n]);
        self.corrected = Some([u, v]);
        self.device_correction_stages
            .fetch_add(1, Ordering::Relaxed);
        Ok(())
    }
}

impl GpuBackend {
    /// Drop what the device holds of the last step's lists and velocities: the host
    /// store changed (or a new step began).
    fn forget(&mut self) {
        self.near = None;
        self.corrected = None;
    }
}

impl Backend for GpuBackend {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            name: "gpu",
            adapter: Some(self.gpu.adapter().to_string()),
            device_stages: self.device_stages(),
        }
    }
    fn upload(&mut self, s: &mut State<'_>) {
        self.forget();
        self.cpu.upload(s)
    }
    fn download(&mut self, s: &mut State<'_>) {
        self.cpu.download(s)
    }
    fn resized(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.forget();
        self.cpu.resized(s, ctx)
    }
    fn reorder(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.forget();
        self.cpu.reorder(s, ctx)
    }
    /// Eq. (9) on the device ([`Positions`]); x^n and u^n stay there for eq. (14).
    fn intermediate_positions(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        if self.host_positions {
            // The kernels are eqs. (9) and (14) as printed; the velocity-Verlet step and
            // its acceleration record run on the host.
            self.start = None;
            return self.cpu.intermediate_positions(s, ctx);
        }
        let start = self
            .positions
            .intermediate_position(self.gpu, s.particles, ctx.period, ctx.dt)
            .unwrap_or_else(|e| panic!("GPU intermediate positions failed: {e}"));
        self.start = Some(start);
    }
    fn neighbours(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.forget();
        if !self.device_neighbours {
            return self.cpu.neighbours(s, ctx);
        }
        if let Err(e) = self.neighbours_on_device(s, ctx) {
            panic!("GPU neighbour stage failed: {e}");
        }
    }
    fn free_surface(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.cpu.free_surface(s, ctx);
        // The detection floors the G of splash rows (`operators::floor_surface_gradients`):
        // the device's correction stage reads G from this step's device geometry.
        if let Some(near) = &self.near {
            self.gpu.write_f64(&near.geo.g, s.geo.g.as_flattened());
        }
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
        let Some(near) = self.near.take() else {
            return self.cpu.correction(s, ctx);
        };
        if let Err(e) = self.correction_on_device(s, ctx, &near) {
            panic!("GPU correction stage failed: {e}");
        }
        self.near = Some(near);
    }
    /// The divergence on the device from `correction`'s u^{n+1}; the max over fluid off
    /// the surface on the host, as the CPU backend takes it.
    fn max_divergence(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) -> f64 {
        let (Some(near), Some([u, v])) = (&self.near, &self.corrected) else {
            return self.cpu.max_divergence(s, ctx);
        };
        let gpu = self.gpu;
        let p = &*s.particles;
        let div = self
            .ops
            .divergence(gpu, &near.lists, &near.vol, &near.geo, [u, v])
            .unwrap_or_else(|e| panic!("GPU divergence failed: {e}"));
        let div = gpu.download_f64(&div, p.len());
        (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid && !p.is_free_surface(i))
            .map(|i| div[i].abs())
            .fold(0.0, f64::max)
    }
    /// Eq. (14) on the device, from this step's x^n and u^n of eq. (9).
    fn final_positions(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        if self.host_positions {
            return self.cpu.final_positions(s, ctx);
        }
        let start = self
            .start
            .take()
            .expect("final_positions without this step's intermediate_positions");
        self.positions
            .final_position(self.gpu, s.particles, ctx.period, ctx.dt, &start)
            .unwrap_or_else(|e| panic!("GPU final positions failed: {e}"));
    }
    fn surface_contact(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) -> usize {
        self.cpu.surface_contact(s, ctx)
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
