//! The time step of paper section 2.5, one function per stage, driven by `Simulation`.

pub mod assemble;
pub mod boundary;
pub mod compatibility;
pub mod contact;
pub mod free_surface;
pub mod open_boundary;
pub mod shifting;
pub mod time_step;

use crate::config::{Case, OutletPressure, Preconditioner as PrecondKind};
use crate::diagnostics::forces::{self, ForceCoefficients, Surface};
use crate::linalg::{
    bicgstab, Amg, AmgOptions, BicgstabWorkspace, CsrMatrix, Ilu0, Jacobi, Preconditioner,
    SolveStats, SolverOptions,
};
use crate::neighbours::{self, CellGrid, NeighbourLists};
use crate::operators::{self, Geometry};
use crate::particles::{Kind, Particles, Periodicity};
use crate::setup::{self, Params};
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// What one step did, for `steps.csv` and progress lines.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct StepStats {
    pub step: usize,
    pub t: f64,
    pub dt: f64,
    pub viscous_u: SolveStatsOut,
    pub viscous_v: SolveStatsOut,
    pub pressure: SolveStatsOut,
    /// max |div u^{n+1}| over fluid particles off the free surface.
    pub max_div: f64,
    pub max_speed: f64,
    pub free_surface: usize,
    pub fluid_volume: f64,
    /// Wall-clock seconds spent in each stage of this step.
    pub seconds: StageSeconds,
}

/// Wall-clock time of each stage of one step (for benchmarks and progress reports).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct StageSeconds {
    /// Reordering, neighbour lists and correction matrices.
    pub neighbours: f64,
    pub free_surface: f64,
    /// Viscous predictor: assembly and both solves.
    pub predictor: f64,
    /// Pressure Poisson equation: source, assembly and solve.
    pub pressure: f64,
    /// Correction, position update and diagnostics.
    pub correction: f64,
    pub shifting: f64,
    pub total: f64,
}

#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct SolveStatsOut {
    pub iterations: usize,
    pub residual: f64,
    pub converged: bool,
}

impl From<SolveStats> for SolveStatsOut {
    fn from(s: SolveStats) -> Self {
        SolveStatsOut {
            iterations: s.iterations,
            residual: s.relative_residual,
            converged: s.converged,
        }
    }
}

/// Why a step failed.
#[derive(Debug, Clone, PartialEq)]
pub enum StepError {
    NotFinite {
        stage: &'static str,
        particle: usize,
        x: f64,
        y: f64,
        kind: Kind,
    },
    SolverFailed {
        stage: &'static str,
        iterations: usize,
        residual: f64,
    },
    Preconditioner {
        stage: &'static str,
        message: String,
    },
    /// A fluid particle left the domain.
    Escaped { particle: usize, x: f64, y: f64 },
    /// The CFL/force time step fell below DT_COLLAPSE of the first step's.
    TimeStepCollapsed { dt: f64, initial: f64 },
}

/// A time step this much smaller than the first one means the run is blowing up.
pub const DT_COLLAPSE: f64 = 1e-3;

impl std::fmt::Display for StepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StepError::NotFinite { stage, particle, x, y, kind } => write!(
                f,
                "non-finite value after stage `{stage}` at particle {particle} ({kind:?}) at ({x:.6}, {y:.6})"
            ),
            StepError::SolverFailed { stage, iterations, residual } => write!(
                f,
                "linear solve `{stage}` did not converge: relative residual {residual:.3e} after {iterations} iterations"
            ),
            StepError::Preconditioner { stage, message } => {
                write!(f, "preconditioner for `{stage}` failed: {message}")
            }
            StepError::Escaped { particle, x, y } => write!(
                f,
                "fluid particle {particle} left the domain at ({x:.6}, {y:.6})"
            ),
            StepError::TimeStepCollapsed { dt, initial } => write!(
                f,
                "time step collapsed to {dt:.3e} (first step {initial:.3e}): velocities are blowing up"
            ),
        }
    }
}

impl std::error::Error for StepError {}

/// Scratch arrays reused every step (no allocation in the steady state beyond
/// matrix assembly).
#[derive(Debug, Default)]
struct Scratch {
    x0: Vec<f64>,
    y0: Vec<f64>,
    u0: Vec<f64>,
    v0: Vec<f64>,
    gx: Vec<f64>,
    gy: Vec<f64>,
    rhs: Vec<f64>,
    sol: Vec<f64>,
    dp: Vec<f64>,
    div: Vec<f64>,
    shift: Vec<[f64; 2]>,
    ws: BicgstabWorkspace,
}

/// A running simulation: the particle store and everything derived from it.
pub struct Simulation {
    pub case: Case,
    pub params: Params,
    pub period: Periodicity,
    pub particles: Particles,
    pub t: f64,
    pub step: usize,
    /// The first step's dt, the yardstick for a collapsing time step.
    pub initial_dt: f64,
    pub lists: NeighbourLists,
    pub grid: CellGrid,
    pub geo: Geometry,
    /// Free-surface normals of the last detection ((0, 0) off the surface).
    pub normal: Vec<[f64; 2]>,
    /// Inlet and outlet lines of the case.
    pub open: open_boundary::OpenBoundaries,
    /// Inlet lane heights (by lane index).
    pub lanes: Vec<f64>,
    /// Particles moved between kinds by the open boundaries, since the start.
    pub transfers: open_boundary::Transfers,
    scratch: Scratch,
}

impl Simulation {
    /// Lay out the particles of a (checked) case and find the initial free surface.
    pub fn new(case: Case) -> Simulation {
        let params = Params::of(&case);
        let period = setup::periodicity(&case);
        let particles = setup::build(&case);
        let mut sim = Simulation {
            params,
            period,
            particles,
            t: 0.0,
            step: 0,
            initial_dt: 0.0,
            lists: NeighbourLists::default(),
            grid: CellGrid::default(),
            geo: Geometry::default(),
            normal: Vec::new(),
            open: open_boundary::OpenBoundaries::of(&case, params.h),
            lanes: setup::inlet_lanes(&case),
            transfers: Default::default(),
            scratch: Scratch::default(),
            case,
        };
        sim.refresh_neighbours(true);
        sim.detect_free_surface();
        sim.initial_dt = sim.time_step();
        sim
    }

    /// Rebuild a simulation from saved state (a checkpoint): the particle store, the
    /// time and the step count are the whole state between steps (everything else is
    /// recomputed from positions inside `advance`), so continuing from here is
    /// bit-for-bit the same as never having stopped.
    pub fn from_state(
        case: Case,
        particles: Particles,
        t: f64,
        step: usize,
        initial_dt: f64,
    ) -> Simulation {
        Simulation {
            params: Params::of(&case),
            period: setup::periodicity(&case),
            particles,
            t,
            step,
            initial_dt,
            lists: NeighbourLists::default(),
            grid: CellGrid::default(),
            geo: Geometry::default(),
            normal: Vec::new(),
            open: open_boundary::OpenBoundaries::of(&case, Params::of(&case).h),
            lanes: setup::inlet_lanes(&case),
            transfers: Default::default(),
            scratch: Scratch::default(),
            case,
        }
    }

    /// Neighbour search at the current positions (reordering in cell order when
    /// `reorder`), then the correction matrices.
    pub fn refresh_neighbours(&mut self, reorder: bool) {
        let p = &mut self.particles;
        if reorder {
            self.grid = neighbours::sort_into_cells(p, &self.period);
            // The free-surface normals belong to particles: keep them in step.
            self.normal.clear();
        } else {
            self.grid = CellGrid::build(&p.x, &p.y, neighbours::max_support(&p.h), &self.period);
        }
        neighbours::build_lists(p, &self.grid, &self.period, &mut self.lists);
        operators::correction_matrices(&p.vol, &self.lists, &mut self.geo);
    }

    /// Free-surface detection (section 2.4) at the current geometry; p = 0 there.
    pub fn detect_free_surface(&mut self) {
        let n = self.particles.len();
        if !self.case.free_surface.enabled {
            self.normal.clear();
            self.normal.resize(n, [0.0; 2]);
            return;
        }
        let det = free_surface::Detection {
            radius: self.case.free_surface.scan_radius * self.params.h,
            eigenvalue_threshold: self.case.free_surface.eigenvalue_threshold,
        };
        free_surface::detect(
            &mut self.particles,
            &self.lists,
            &self.geo,
            &det,
            self.params.h,
            &mut self.normal,
        );
        let p = &mut self.particles;
        for i in 0..n {
            if matches!(p.kind[i], Kind::Fluid | Kind::Outlet) && p.is_free_surface(i) {
                p.p[i] = 0.0;
            }
        }
    }

    /// The time step: CFL and body-force conditions, or the fixed dt of the case.
    pub fn time_step(&self) -> f64 {
        if let Some(dt) = self.case.time.dt {
            return dt;
        }
        let p = &self.particles;
        let umax = (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid)
            .map(|i| (p.u[i] * p.u[i] + p.v[i] * p.v[i]).sqrt())
            .fold(0.0, f64::max)
            .max(self.params.u_ref);
        let mut dt = self.case.time.cfl * self.params.h / umax;
        let g = (self.params.gx.powi(2) + self.params.gy.powi(2)).sqrt();
        if g > 0.0 {
            dt = dt.min(self.case.time.force_number * (self.params.h / g).sqrt());
        }
        if self.case.shifting.enabled {
            let sh =
                time_step::shifting_limit(p, &self.period, &self.case.shifting, self.params.u_ref);
            dt = dt.min(sh);
        }
        dt
    }

    /// Advance one time step (section 2.5, steps 1-5, then shifting, section 2.9).
    pub fn advance(&mut self) -> Result<StepStats, StepError> {
        let start = Instant::now();
        let mut clock = Instant::now();
        let mut lap = move || {
            let e = clock.elapsed().as_secs_f64();
            clock = Instant::now();
            e
        };
        let mut sec = StageSeconds::default();
        let dt = self.time_step();
        // Written so that a NaN dt also stops the run.
        if dt.is_nan() || dt < DT_COLLAPSE * self.initial_dt {
            return Err(StepError::TimeStepCollapsed {
                dt,
                initial: self.initial_dt,
            });
        }
        let n = self.particles.len();
        // Reorder in cell order every 20 steps: neighbours drift apart in memory slowly
        // (section 2.10); reordering every step would cost a full permutation.
        if self.step.is_multiple_of(20) {
            let grid = neighbours::sort_into_cells(&mut self.particles, &self.period);
            // Keep normals aligned with the new order (only used within a step).
            self.normal.clear();
            self.normal.resize(n, [0.0; 2]);
            let _ = grid;
        }
        let s = &mut self.scratch;
        let p = &mut self.particles;
        s.x0.clone_from(&p.x);
        s.y0.clone_from(&p.y);
        s.u0.clone_from(&p.u);
        s.v0.clone_from(&p.v);

        // 1. Intermediate position, eq. (9).
        intermediate_position(p, &self.period, dt);

        // Neighbours, correction matrices and free surface at x*.
        self.refresh_neighbours(false);
        sec.neighbours = lap();
        self.detect_free_surface();
        sec.free_surface = lap();
        let p = &mut self.particles;
        open_boundary::set_inlet_velocity(p, &self.case);
        if let Some((x_out, len)) = self.open.outlet {
            open_boundary::interpolate_outlet(p, &self.grid, &self.period, x_out);
            if self.case.outlet.pressure == OutletPressure::Zero {
                for i in 0..n {
                    if p.kind[i] == Kind::Outlet && p.x[i] >= x_out + 0.5 * len {
                        p.p[i] = 0.0;
                    }
                }
            }
        }
        boundary::dry_walls_to_zero(p, &self.lists);
        boundary::update_dummies(p, &self.period, self.params.gx, self.params.gy);

        let s = &mut self.scratch;
        resize(&mut s.gx, n);
        resize(&mut s.gy, n);
        resize(&mut s.rhs, n);
        resize(&mut s.sol, n);
        resize(&mut s.dp, n);
        resize(&mut s.div, n);
        s.ws.resize(n);
        let opts = SolverOptions {
            tolerance: self.case.solver.tolerance,
            max_iterations: self.case.solver.max_iterations,
        };
        let pk = self.case.solver.preconditioner;

        // 2. Predictor, eq. (10): implicit viscous step with grad p^n explicit.
        operators::gradient(&p.p, &p.vol, &self.lists, &self.geo, &mut s.gx, &mut s.gy);
        let g = Some((self.params.gx, self.params.gy));
        free_surface::add_air_pressure(p, &self.lists, &self.geo, &p.p, g, &mut s.gx, &mut s.gy);
        let (su, sv) = predictor(
            p,
            &self.lists,
            &self.geo,
            &self.params,
            dt,
            &s.gx,
            &s.gy,
            &mut s.rhs,
            &mut s.sol,
            &mut s.ws,
            &opts,
            pk,
        )?;
        check_finite(p, "predictor", &p.u)?;
        sec.predictor = lap();

        // 3. Pressure Poisson equation for the increment, eq. (11), Rhie-Chow source (24).
        let outlet_zero_from = match (self.open.outlet, self.case.outlet.pressure) {
            (Some((x_out, len)), OutletPressure::Zero) => Some(x_out + 0.5 * len),
            _ => None,
        };
        let sp = pressure_increment(
            p,
            &self.lists,
            &self.geo,
            dt,
            self.case.rhie_chow.enabled,
            &s.gx,
            &s.gy,
            &mut s.rhs,
            &mut s.div,
            &mut s.dp,
            &mut s.ws,
            &opts,
            pk,
            outlet_zero_from,
            (self.params.gx, self.params.gy),
        )?;
        check_finite(p, "pressure", &s.dp)?;
        sec.pressure = lap();

        // 4. Velocity and pressure correction, eqs. (12), (13). Dummies take their
        // boundary particle's new pressure at once: at an inlet a dummy becomes the
        // boundary particle when its predecessor melts, and must not carry a stale value.
        correct(p, &self.lists, &self.geo, dt, &s.dp, &mut s.gx, &mut s.gy);
        boundary::update_dummies(p, &self.period, self.params.gx, self.params.gy);

        // Diagnostics at x* with u^{n+1}.
        operators::divergence(&p.u, &p.v, &p.vol, &self.lists, &self.geo, &mut s.div);
        let max_div = (0..n)
            .filter(|&i| p.kind[i] == Kind::Fluid && !p.is_free_surface(i))
            .map(|i| s.div[i].abs())
            .fold(0.0, f64::max);

        // 5. Position update, eq. (14).
        final_position(p, &self.period, dt, &s.x0, &s.y0, &s.u0, &s.v0);

        sec.correction = lap();

        // Shifting, section 2.9.
        if self.case.shifting.enabled {
            self.shift(dt);
        }
        sec.shifting = lap();
        let tr = open_boundary::transfer(&mut self.particles, &self.open, &self.case, &self.lanes);
        self.transfers.melted += tr.melted;
        self.transfers.to_outlet += tr.to_outlet;
        self.transfers.recycled += tr.recycled;
        let p = &self.particles;
        check_finite(p, "position", &p.x)?;
        check_finite(p, "position", &p.y)?;
        self.check_inside()?;

        self.t += dt;
        self.step += 1;
        let mut fs = 0;
        let mut vol = 0.0;
        let mut umax: f64 = 0.0;
        for i in 0..n {
            if p.kind[i] == Kind::Fluid {
                vol += p.vol[i];
                umax = umax.max((p.u[i] * p.u[i] + p.v[i] * p.v[i]).sqrt());
                if p.is_free_surface(i) {
                    fs += 1;
                }
            }
        }
        Ok(StepStats {
            step: self.step,
            t: self.t,
            dt,
            viscous_u: su.into(),
            viscous_v: sv.into(),
            pressure: sp.into(),
            max_div,
            max_speed: umax,
            free_surface: fs,
            fluid_volume: vol,
            seconds: StageSeconds {
                total: start.elapsed().as_secs_f64(),
                ..sec
            },
        })
    }

    /// Force coefficients and surface samples of every body (section 3), from the current
    /// state; with gravity the still-water hydrostatic pressure is subtracted first.
    pub fn body_forces(&self) -> Vec<(ForceCoefficients, Surface)> {
        let p = &self.particles;
        if self.case.bodies.is_empty() {
            return Vec::new();
        }
        let grid = CellGrid::build(&p.x, &p.y, neighbours::max_support(&p.h), &self.period);
        let level = self.still_water_level();
        let gy = self.params.gy;
        let gx = self.params.gx;
        self.case
            .bodies
            .iter()
            .map(|b| {
                let crate::config::Body::Circle { centre, diameter } = *b;
                let body = forces::Body {
                    centre,
                    diameter,
                    samples: (0..p.len())
                        .filter(|&i| {
                            p.kind[i] == Kind::Wall
                                && (p.x[i] - centre[0]).hypot(p.y[i] - centre[1]) < 0.5 * diameter
                        })
                        .count(),
                };
                forces::body_forces(p, &grid, &self.period, &body, self.params.nu, |x, y| {
                    match level {
                        Some((lx, ly)) => gx * (x - lx) + gy * (y - ly),
                        None => 0.0,
                    }
                })
            })
            .collect()
    }

    /// Reference point of the still-water hydrostatic field: the top particle layer of the
    /// highest fluid region (where p = 0 initially), or None without gravity.
    pub fn still_water_level(&self) -> Option<(f64, f64)> {
        if self.params.gx == 0.0 && self.params.gy == 0.0 {
            return None;
        }
        let dx = self.params.dx;
        let top = self
            .case
            .fluid
            .iter()
            .map(|r| r.y[0] + (((r.y[1] - r.y[0]) / dx).round() - 0.5) * dx)
            .fold(f64::NEG_INFINITY, f64::max);
        Some((0.0, top))
    }

    /// Fluid particles must stay inside the domain (walls are on its edges; an open side
    /// lets the fluid rise, but not past the domain's extent).
    fn check_inside(&self) -> Result<(), StepError> {
        let p = &self.particles;
        let d = &self.case.domain;
        // Slack of one spacing: a particle may touch the wall line between steps.
        let e = self.params.dx;
        for i in 0..p.len() {
            if p.kind[i] != Kind::Fluid {
                continue;
            }
            let out_x = !self.period.periodic_x && (p.x[i] < d.x[0] - e || p.x[i] > d.x[1] + e);
            let out_y = !self.period.periodic_y && (p.y[i] < d.y[0] - e || p.y[i] > d.y[1] + e);
            if out_x || out_y {
                return Err(StepError::Escaped {
                    particle: p.id[i] as usize,
                    x: p.x[i],
                    y: p.y[i],
                });
            }
        }
        Ok(())
    }

    /// Modified particle shifting (eqs. 32-36) at the new positions.
    fn shift(&mut self, dt: f64) {
        let pr = &self.params;
        let cs = &self.case.shifting;
        let sp = shifting::ShiftParams {
            c: cs.coefficient,
            c_fs: cs.coefficient * cs.free_surface_factor,
            u_ref: pr.u_ref,
            dt,
            ghost_dx: pr.dx,
            ghost_layers: pr.dummy_layers,
        };
        let p = &mut self.particles;
        let n = p.len();
        let (gxs, gys, gvs) = shifting::ghosts(p, &self.normal, &sp);
        let support = neighbours::max_support(&p.h);
        let ghost_grid = CellGrid::build(&gxs, &gys, support, &self.period);
        let s = &mut self.scratch;
        s.shift.resize(n, [0.0; 2]);
        shifting::shift_vectors(
            p,
            &self.lists,
            &self.period,
            &self.normal,
            (&gxs, &gys, &gvs),
            &ghost_grid,
            support,
            &sp,
            &mut s.shift,
        );
        // Eq. (36): first-order Taylor correction of u and p with corrected gradients.
        for (field, is_p) in [(0, false), (1, false), (2, true)] {
            let f: &[f64] = match field {
                0 => &p.u,
                1 => &p.v,
                _ => &p.p,
            };
            operators::gradient(f, &p.vol, &self.lists, &self.geo, &mut s.gx, &mut s.gy);
            let f: &mut [f64] = match field {
                0 => &mut p.u,
                1 => &mut p.v,
                _ => &mut p.p,
            };
            for i in 0..n {
                if p.kind[i] != Kind::Fluid || (is_p && p.colour[i] < 0.5) {
                    continue;
                }
                let [sx, sy] = s.shift[i];
                f[i] += s.gx[i] * sx + s.gy[i] * sy;
            }
        }
        for i in 0..n {
            if p.kind[i] == Kind::Fluid {
                let [sx, sy] = s.shift[i];
                p.x[i] += sx;
                p.y[i] += sy;
                self.period.wrap(&mut p.x[i], &mut p.y[i]);
            }
        }
    }
}

fn resize(v: &mut Vec<f64>, n: usize) {
    v.resize(n, 0.0);
}

fn check_finite(p: &Particles, stage: &'static str, f: &[f64]) -> Result<(), StepError> {
    if let Some(i) = f.iter().position(|v| !v.is_finite()) {
        return Err(StepError::NotFinite {
            stage,
            particle: p.id[i] as usize,
            x: p.x[i],
            y: p.y[i],
            kind: p.kind[i],
        });
    }
    Ok(())
}

/// Eq. (9): x* = x^n + dt u^n for fluid particles; inlet and outlet particles move
/// with their prescribed or interpolated velocity too.
pub fn intermediate_position(p: &mut Particles, period: &Periodicity, dt: f64) {
    for i in 0..p.len() {
        if moves(p.kind[i]) {
            p.x[i] += dt * p.u[i];
            p.y[i] += dt * p.v[i];
            period.wrap(&mut p.x[i], &mut p.y[i]);
        }
    }
}

/// Eq. (14): x^{n+1} = x^n + dt (u^{n+1} + u^n)/2 for fluid particles.
pub fn final_position(
    p: &mut Particles,
    period: &Periodicity,
    dt: f64,
    x0: &[f64],
    y0: &[f64],
    u0: &[f64],
    v0: &[f64],
) {
    for i in 0..p.len() {
        if p.kind[i] == Kind::Fluid {
            p.x[i] = x0[i] + 0.5 * dt * (p.u[i] + u0[i]);
            p.y[i] = y0[i] + 0.5 * dt * (p.v[i] + v0[i]);
            period.wrap(&mut p.x[i], &mut p.y[i]);
        } else if moves(p.kind[i]) {
            p.x[i] = x0[i] + dt * p.u[i];
            p.y[i] = y0[i] + dt * p.v[i];
            period.wrap(&mut p.x[i], &mut p.y[i]);
        }
    }
}

/// Fluid, inlet and outlet particles move; walls and bodies are fixed.
#[inline]
fn moves(k: Kind) -> bool {
    !k.is_wall()
}

fn preconditioner(
    a: &CsrMatrix,
    pk: PrecondKind,
    stage: &'static str,
) -> Result<Box<dyn Preconditioner>, StepError> {
    let err = |e: crate::linalg::LinalgError| StepError::Preconditioner {
        stage,
        message: e.to_string(),
    };
    Ok(match pk {
        // AMG pays off on the Poisson-like pressure matrix; the viscous matrix is
        // diagonally dominant and converges in a couple of ILU(0) iterations.
        PrecondKind::Amg if stage == "pressure" => {
            Box::new(Amg::new(a, &AmgOptions::default()).map_err(err)?)
        }
        PrecondKind::Amg | PrecondKind::Ilu0 => Box::new(Ilu0::new(a).map_err(err)?),
        PrecondKind::Jacobi => Box::new(Jacobi::new(a)),
    })
}

fn solve(
    a: &CsrMatrix,
    pc: &dyn Preconditioner,
    b: &[f64],
    x: &mut [f64],
    opts: &SolverOptions,
    ws: &mut BicgstabWorkspace,
    stage: &'static str,
) -> Result<SolveStats, StepError> {
    let st = bicgstab(a, b, x, pc, opts, ws);
    if !st.converged {
        return Err(StepError::SolverFailed {
            stage,
            iterations: st.iterations,
            residual: st.relative_residual,
        });
    }
    Ok(st)
}

/// Eq. (10): (I - dt nu lap) u* = u^n + dt (-grad p^n + g), for fluid particles, with
/// the Schwaiger Laplacian and no-slip walls through the Morris extrapolation
/// (`boundary::no_slip_beta`). Non-fluid rows are identities (walls at rest).
#[allow(clippy::too_many_arguments)]
fn predictor(
    p: &mut Particles,
    lists: &NeighbourLists,
    geo: &Geometry,
    pr: &Params,
    dt: f64,
    gpx: &[f64],
    gpy: &[f64],
    rhs: &mut [f64],
    sol: &mut [f64],
    ws: &mut BicgstabWorkspace,
    opts: &SolverOptions,
    pk: PrecondKind,
) -> Result<(SolveStats, SolveStats), StepError> {
    let n = p.len();
    let pp: &Particles = p;
    let a = assemble::assemble(n, |i, e| {
        if pp.kind[i] != Kind::Fluid {
            e.push((i as u32, 1.0));
            return;
        }
        let k = dt * pr.nu * 2.0 * geo.lap_l[i];
        let mut diag = 1.0;
        let frame = boundary::WallFrame::nearest(pp, lists.of(i));
        for q in lists.of(i) {
            let j = q.j as usize;
            let c = operators::laplacian_coeff(geo, i, q, &pp.vol);
            match pp.kind[j] {
                Kind::Fluid => {
                    diag += k * c;
                    e.push((q.j, -k * c));
                }
                // No-slip walls and bodies: Morris extrapolation (wall at rest).
                Kind::Wall | Kind::WallDummy => {
                    diag += k
                        * c
                        * boundary::no_slip_beta(pp, frame.as_ref(), j, q.dx, q.dy, 0.25 * pr.dx)
                }
                // Inlet and outlet particles: known velocity, moved to the right-hand side.
                Kind::InletBoundary | Kind::InletDummy | Kind::Outlet => diag += k * c,
            }
        }
        e.push((i as u32, diag));
    });
    // One factorisation serves both components: it is the same matrix.
    let pc = preconditioner(&a, pk, "viscous")?;
    let mut stats = [SolveStats {
        iterations: 0,
        relative_residual: 0.0,
        converged: true,
    }; 2];
    for (c, st) in stats.iter_mut().enumerate() {
        let (f, gp, g) = if c == 0 {
            (&p.u, gpx, pr.gx)
        } else {
            (&p.v, gpy, pr.gy)
        };
        rhs.par_iter_mut().enumerate().for_each(|(i, r)| {
            *r = if pp_kind_fluid(&p.kind, i) {
                let k = dt * pr.nu * 2.0 * geo.lap_l[i];
                let known: f64 = lists
                    .of(i)
                    .iter()
                    .filter(|q| known_velocity(p.kind[q.j as usize]))
                    .map(|q| k * operators::laplacian_coeff(geo, i, q, &p.vol) * f[q.j as usize])
                    .sum();
                f[i] + dt * (-gp[i] + g) + known
            } else {
                f[i]
            };
        });
        sol.copy_from_slice(f);
        *st = solve(
            &a,
            pc.as_ref(),
            rhs,
            sol,
            opts,
            ws,
            if c == 0 { "viscous-u" } else { "viscous-v" },
        )?;
        let f = if c == 0 { &mut p.u } else { &mut p.v };
        for i in 0..n {
            if p.kind[i] == Kind::Fluid {
                f[i] = sol[i];
            }
        }
    }
    Ok((stats[0], stats[1]))
}

/// Inlet and outlet particles carry a prescribed or interpolated velocity.
#[inline]
fn known_velocity(k: Kind) -> bool {
    matches!(k, Kind::InletBoundary | Kind::InletDummy | Kind::Outlet)
}

#[inline]
fn pp_kind_fluid(k: &[Kind], i: usize) -> bool {
    k[i] == Kind::Fluid
}

/// The pressure Poisson matrix -lap (eq. 11) and which rows are unknowns.
pub struct PressureMatrix {
    pub a: CsrMatrix,
    /// Rows solved for: fluid off the free surface, wall and inlet boundary particles
    /// with a fluid neighbour, outlet particles outside the p = 0 zone. Every other row
    /// is an identity (dp = 0).
    pub active: Vec<bool>,
    /// Row pinned to dp = 0 when there is no Dirichlet row (usize::MAX otherwise).
    pub pin: usize,
    pub has_dirichlet: bool,
}

/// Assemble -lap dp with the Schwaiger Laplacian; each dummy's coefficient goes into its
/// boundary particle's column (section 2.3). `outlet_zero_from`: outlet particles at or
/// beyond this x are Dirichlet (p = 0).
pub fn pressure_matrix(
    p: &Particles,
    lists: &NeighbourLists,
    geo: &Geometry,
    outlet_zero_from: Option<f64>,
) -> PressureMatrix {
    let n = p.len();
    let pp = p;
    let outlet_zero = |i: usize| outlet_zero_from.is_some_and(|x| pp.x[i] >= x);
    // Active rows: fluid off the surface, wall and inlet boundary particles with a
    // fluid neighbour, outlet particles outside the p = 0 zone.
    let active: Vec<bool> = (0..n)
        .into_par_iter()
        .map(|i| match pp.kind[i] {
            Kind::Fluid => !pp.is_free_surface(i),
            Kind::Wall | Kind::InletBoundary => lists
                .of(i)
                .iter()
                .any(|q| pp.kind[q.j as usize] == Kind::Fluid),
            Kind::Outlet => !outlet_zero(i) && !pp.is_free_surface(i),
            Kind::WallDummy | Kind::InletDummy => false,
        })
        .collect();
    let has_dirichlet = (0..n).any(|i| {
        (matches!(pp.kind[i], Kind::Fluid | Kind::Outlet) && pp.is_free_surface(i))
            || (pp.kind[i] == Kind::Outlet && outlet_zero(i))
    });
    let pin = if has_dirichlet {
        usize::MAX
    } else {
        (0..n).find(|&i| active[i]).unwrap_or(usize::MAX)
    };
    let col_of = |j: usize| -> usize {
        if pp.kind[j].is_dummy() {
            pp.link[j] as usize
        } else {
            j
        }
    };
    let a = assemble::assemble(n, |i, e| {
        if !active[i] || i == pin {
            e.push((i as u32, 1.0));
            return;
        }
        let k = 2.0 * geo.lap_l[i];
        let mut diag = 0.0;
        for q in lists.of(i) {
            let c = col_of(q.j as usize);
            if c == i {
                continue;
            }
            let w = k * operators::laplacian_coeff(geo, i, q, &pp.vol);
            diag += w;
            if active[c] {
                e.push((c as u32, -w));
            }
        }
        e.push((i as u32, diag));
    });
    PressureMatrix {
        a,
        active,
        pin,
        has_dirichlet,
    }
}

/// Eq. (11): lap dp = div u* / dt, solved as -lap dp = -div u*/dt for fluid particles off
/// the free surface and wall boundary particles that see fluid. div u* is the Rhie-Chow
/// divergence (eq. 24) with p^n (or the plain corrected divergence when disabled).
/// A dummy's dp equals its boundary particle's, so its coefficient is summed into that
/// column (section 2.3); free-surface particles have dp = 0 (Dirichlet, p = 0).
/// Without any Dirichlet row (closed or periodic domains) the system is singular up to
/// a constant: the source's mean is removed and one row is pinned to dp = 0.
#[allow(clippy::too_many_arguments)]
fn pressure_increment(
    p: &mut Particles,
    lists: &NeighbourLists,
    geo: &Geometry,
    dt: f64,
    rhie_chow: bool,
    gpx: &[f64],
    gpy: &[f64],
    rhs: &mut [f64],
    div: &mut [f64],
    dp: &mut [f64],
    ws: &mut BicgstabWorkspace,
    opts: &SolverOptions,
    pk: PrecondKind,
    outlet_zero_from: Option<f64>,
    g: (f64, f64),
) -> Result<SolveStats, StepError> {
    let n = p.len();
    if rhie_chow {
        operators::rhie_chow_divergence(&p.u, &p.v, &p.p, gpx, gpy, dt, &p.vol, lists, geo, div);
    } else {
        operators::divergence(&p.u, &p.v, &p.vol, lists, geo, div);
    }
    let PressureMatrix {
        mut a,
        active,
        pin,
        has_dirichlet,
    } = pressure_matrix(p, lists, geo, outlet_zero_from);
    rhs.par_iter_mut().enumerate().for_each(|(i, r)| {
        *r = if active[i] && i != pin {
            -div[i] / dt
        } else {
            0.0
        };
    });
    let mut mean = 0.0;
    if !has_dirichlet {
        let (s, c) = (0..n)
            .filter(|&i| active[i] && i != pin)
            .fold((0.0, 0usize), |(s, c), i| (s + rhs[i], c + 1));
        mean = s / c.max(1) as f64;
        for i in 0..n {
            if active[i] && i != pin {
                rhs[i] -= mean;
            }
        }
    }
    dp.fill(0.0);
    let pc = preconditioner(&a, pk, "pressure")?;
    let mut st = solve(&a, pc.as_ref(), rhs, dp, opts, ws, "pressure")?;
    if has_dirichlet {
        let walls = contact::contact_walls(p, lists, g);
        let resolve = |a: &CsrMatrix, b: &[f64], x: &mut [f64]| {
            let pc = preconditioner(a, pk, "pressure")?;
            Ok(solve(a, pc.as_ref(), b, x, opts, ws, "pressure")?.iterations)
        };
        let (_, it) = contact::unilateral_walls(&mut a, rhs, dp, &p.p, &walls, resolve)?;
        st.iterations += it;
    }
    if !has_dirichlet && pin != usize::MAX {
        let pin_rhs = -div[pin] / dt - mean;
        let solve1 = |b: &[f64], x: &mut [f64]| solve(&a, pc.as_ref(), b, x, opts, ws, "pressure");
        let (st2, _) = compatibility::close_pinned_row(
            p,
            lists,
            geo,
            &active,
            pin,
            pin_rhs,
            dp,
            &mut Vec::new(),
            solve1,
        )?;
        st.iterations += st2.iterations;
    }
    // Dummies share their boundary particle's increment; inactive walls stay.
    for i in 0..n {
        if p.kind[i].is_dummy() {
            dp[i] = dp[p.link[i] as usize];
        } else if !active[i] {
            dp[i] = 0.0;
        }
    }
    if !has_dirichlet {
        // Fix the free constant: zero mean increment over fluid particles.
        let (s, c) = (0..n)
            .filter(|&i| p.kind[i] == Kind::Fluid)
            .fold((0.0, 0usize), |(s, c), i| (s + dp[i], c + 1));
        let mean = s / c.max(1) as f64;
        for d in dp.iter_mut() {
            *d -= mean;
        }
    }
    Ok(st)
}

/// Eqs. (12), (13): u^{n+1} = u* - dt grad dp, p^{n+1} = p^n + dp. Dummy pressures are
/// refreshed from their boundary particles at the next step.
fn correct(
    p: &mut Particles,
    lists: &NeighbourLists,
    geo: &Geometry,
    dt: f64,
    dp: &[f64],
    gx: &mut [f64],
    gy: &mut [f64],
) {
    operators::gradient(dp, &p.vol, lists, geo, gx, gy);
    free_surface::add_air_pressure(p, lists, geo, dp, None, gx, gy);
    for i in 0..p.len() {
        match p.kind[i] {
            Kind::Fluid => {
                p.u[i] -= dt * gx[i];
                p.v[i] -= dt * gy[i];
                p.p[i] += dp[i];
            }
            Kind::Wall | Kind::InletBoundary | Kind::Outlet => p.p[i] += dp[i],
            Kind::WallDummy | Kind::InletDummy => {}
        }
    }
}
