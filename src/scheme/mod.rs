//! The time step of paper section 2.5, driven by `Simulation`.
//!
//! [`Simulation::advance`] is the list of the stages in the paper's order; each stage
//! is a method of the [`Backend`] seam ([`backend`], where the state that crosses it
//! is written down), implemented for the CPU by [`CpuBackend`] with the functions of
//! the submodules: [`positions`] (eqs. 9, 14), [`predictor`] (eq. 10), [`pressure`]
//! (eqs. 11-13, 24), [`free_surface`] (section 2.4), [`boundary`] and
//! [`open_boundary`] (section 2.3), [`shifting`] (section 2.9).

pub mod absorption;
pub mod assemble;
pub mod backend;
pub mod boundary;
pub mod compatibility;
pub mod contact;
pub mod cpu;
pub mod free_surface;
pub mod open_boundary;
pub mod positions;
pub mod predictor;
pub mod pressure;
pub mod refine;
pub mod select;
pub mod shifting;
pub mod solve;
pub mod surface_contact;
pub mod time_step;

pub use backend::{Backend, State, StepContext, StepTotals};
pub use cpu::CpuBackend;
pub use positions::{final_position, intermediate_position};
pub use pressure::{pressure_matrix, PressureMatrix};
pub use select::{select, BackendInfo, SelectError, Selection};
pub use solve::SolverState;

use crate::config::Case;
use crate::diagnostics::forces::{self, ForceCoefficients, Surface};
use crate::linalg::SolveStats;
use crate::neighbours::{self, CellGrid, NeighbourLists};
use crate::operators::Geometry;
use crate::particles::{Kind, Particles, Periodicity};
use crate::setup::{self, Params};
use crate::zones::Layout;
use serde::Serialize;
use std::time::Instant;

/// Particles are reordered in cell order every this many steps: neighbours drift apart
/// in memory slowly (section 2.10); reordering every step would cost a full permutation.
pub const REORDER_INTERVAL: usize = 20;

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
    /// Fluid particles nearer a wall line than dx/4, and the smallest fluid-wall distance
    /// (src/diagnostics/wall_distance.rs).
    pub near_wall: usize,
    pub min_wall_distance: f64,
    /// Fluid particles that left through an open side this step, removed
    /// (`Simulation::remove_through_open_sides`).
    pub left_open: usize,
    /// Inlet lanes after the step (0 without an inlet): the moving inlet level
    /// (section 2.7), one spacing a lane.
    pub inlet_lanes: usize,
    /// Free-surface pairs the contact condition corrected (`surface_contact`).
    pub surface_contacts: usize,
    /// The split and merge pass at the end of the step (section 2.8): counts, and the
    /// fluid volume and momentum before and after each half.
    pub refine: refine::RefineStats,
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
    /// A fluid particle left the domain through `wall`: the left, right, bottom or top
    /// wall, another kind of side ("top side (Open)"), or the surface of body N.
    Escaped {
        particle: usize,
        x: f64,
        y: f64,
        wall: String,
    },
    /// The time step fell below DT_COLLAPSE of the first step's; `bound` is the
    /// criterion that set it.
    TimeStepCollapsed {
        dt: f64,
        initial: f64,
        bound: time_step::Criterion,
    },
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
            StepError::Escaped { particle, x, y, wall } => write!(
                f,
                "fluid particle {particle} left the domain through the {wall} at ({x:.6}, {y:.6})"
            ),
            StepError::TimeStepCollapsed { dt, initial, bound } => write!(
                f,
                "time step collapsed to {dt:.3e} (first step {initial:.3e}), set by {}",
                bound.describe()
            ),
        }
    }
}

impl std::error::Error for StepError {}

/// Whether [`Simulation::refresh_neighbours`] reorders the particles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    /// Reorder in cell order (section 2.10), then search.
    Reorder,
    /// Keep the order.
    Keep,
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
    /// Inlet lane heights (by lane index); the top lane follows the flow
    /// ([`open_boundary::adjust_inlet_level`]).
    pub lanes: Vec<f64>,
    /// Storage of the inlet-level pass.
    level_work: open_boundary::LaneWork,
    /// Particles moved between kinds by the open boundaries, since the start.
    pub transfers: open_boundary::Transfers,
    /// The refinement zones of the case on their lattices (empty: uniform particles).
    pub zones: Layout,
    /// Whether the time step may skip the shifting-limit search where it cannot bind.
    pub limit_search: time_step::LimitSearch,
    /// Time steps that skipped that search (for the tests of the skip).
    searches_skipped: usize,
    /// Steps the state; `advance` knows it only through the [`Backend`] trait.
    backend: Box<dyn Backend + Send>,
}

/// Seconds since the last lap.
struct Laps(Instant);

impl Laps {
    fn lap(&mut self) -> f64 {
        let e = self.0.elapsed().as_secs_f64();
        self.0 = Instant::now();
        e
    }
}

impl Simulation {
    /// Lay out the particles of a (checked) case and find the initial free surface.
    pub fn new(case: Case) -> Simulation {
        let particles = setup::build(&case);
        let mut sim = Simulation::from_state(case, particles, 0.0, 0, 0.0);
        sim.refresh_neighbours(Order::Reorder);
        sim.detect_free_surface();
        sim.initial_dt = sim.time_step();
        sim
    }

    /// Rebuild a simulation from saved state (a checkpoint): the particle store, the
    /// time and the step count are the whole state between steps (everything else is
    /// recomputed from positions inside `advance`) but for the kept preconditioners,
    /// which [`Simulation::restore_solver_state`] gives back; with both, continuing from
    /// here is bit-for-bit the same as never having stopped.
    pub fn from_state(
        case: Case,
        particles: Particles,
        t: f64,
        step: usize,
        initial_dt: f64,
    ) -> Simulation {
        let params = Params::of(&case);
        let lanes = open_boundary::lanes_of(&case, &particles);
        let mut sim = Simulation {
            params,
            period: setup::periodicity(&case),
            particles,
            t,
            step,
            initial_dt,
            lists: NeighbourLists::default(),
            grid: CellGrid::default(),
            geo: Geometry::default(),
            normal: Vec::new(),
            open: open_boundary::OpenBoundaries::of(&case, params.h),
            lanes,
            level_work: Default::default(),
            transfers: Default::default(),
            zones: Layout::of(&case),
            limit_search: time_step::LimitSearch::default(),
            searches_skipped: 0,
            backend: Box::new(CpuBackend::default()),
            case,
        };
        let (b, mut s, _) = sim.parts(0.0);
        b.upload(&mut s);
        sim
    }

    /// The backend, the state it steps and the context of a step of length `dt` (public
    /// for the stage-by-stage tools in `examples/`, which step their own backend).
    pub fn parts(&mut self, dt: f64) -> (&mut dyn Backend, State<'_>, StepContext<'_>) {
        let state = State {
            particles: &mut self.particles,
            lists: &mut self.lists,
            grid: &mut self.grid,
            geo: &mut self.geo,
            normal: &mut self.normal,
        };
        let ctx = StepContext {
            case: &self.case,
            params: &self.params,
            period: &self.period,
            open: &self.open,
            lanes: &self.lanes,
            dt,
            verlet: self.case.time.integrator == crate::config::Integrator::Verlet && self.step > 0,
        };
        (self.backend.as_mut(), state, ctx)
    }

    /// Neighbour search at the current positions (reordering the particles in cell
    /// order first with [`Order::Reorder`]), then the correction matrices.
    pub fn refresh_neighbours(&mut self, order: Order) {
        let (b, mut s, ctx) = self.parts(0.0);
        match order {
            // After a reorder the grid at the same positions has the identity order.
            Order::Reorder => {
                b.reorder(&mut s, &ctx);
                b.neighbours(&mut s, &ctx);
            }
            Order::Keep => b.neighbours(&mut s, &ctx),
        }
    }

    /// Free-surface detection (section 2.4) at the current geometry; p = 0 there.
    pub fn detect_free_surface(&mut self) {
        let (b, mut s, ctx) = self.parts(0.0);
        b.free_surface(&mut s, &ctx);
    }

    /// Bring the backend's state to the host store (a no-op on the CPU backend); call
    /// before reading `particles` for outputs when a device backend steps.
    pub fn download(&mut self) {
        let (b, mut s, _) = self.parts(0.0);
        b.download(&mut s);
    }

    /// Step with `backend` from now on: the state is brought to the host from the old
    /// backend and uploaded to the new one.
    pub fn set_backend(&mut self, backend: Box<dyn Backend + Send>) {
        self.download();
        self.backend = backend;
        let (b, mut s, _) = self.parts(0.0);
        b.upload(&mut s);
    }

    /// Which backend steps this simulation (and on which adapter).
    pub fn backend_info(&self) -> BackendInfo {
        self.backend.info()
    }

    /// The kept preconditioners' state, which a checkpoint carries beside the particles.
    pub fn solver_state(&self) -> SolverState {
        self.backend.solver_state()
    }

    /// Restore a checkpoint's [`SolverState`] (after [`Simulation::from_state`]).
    pub fn restore_solver_state(&mut self, state: &SolverState) -> Result<(), StepError> {
        let (b, _, ctx) = self.parts(0.0);
        b.restore_solver_state(state, &ctx)
    }

    /// The time step: CFL, body-force and shifting conditions (`config::schema::Time`),
    /// or the fixed dt of the case. The shifting condition's cell search uses the step's
    /// grid as scratch: the step rebuilds it at x* before reading it. The search is
    /// skipped where a floor on the shifting limit (`time_step::shifting_limit_floor`,
    /// from the backend's [`Backend::pair_distance_floor`]) reaches the step the other
    /// criteria give: the limit could not be smaller, so the step is the same bit for bit.
    pub fn time_step(&mut self) -> f64 {
        self.time_step_and_bound().0
    }

    /// The time step and the criterion that set it.
    pub fn time_step_and_bound(&mut self) -> (f64, time_step::Criterion) {
        use time_step::Criterion;
        if let Some(dt) = self.case.time.dt {
            return (dt, Criterion::Fixed);
        }
        let p = &self.particles;
        let umax = (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid)
            .map(|i| (p.u[i] * p.u[i] + p.v[i] * p.v[i]).sqrt())
            .fold(0.0, f64::max)
            .max(self.params.u_ref);
        let h = self.smallest_h();
        let mut best = (
            self.case.time.cfl * h / umax,
            Criterion::Cfl { speed: umax },
        );
        let g = (self.params.gx.powi(2) + self.params.gy.powi(2)).sqrt();
        if g > 0.0 {
            let force = self.case.time.force_number * (h / g).sqrt();
            if force < best.0 {
                best = (force, Criterion::BodyForce);
            }
        }
        if self.case.shifting.enabled {
            let (sh, u_ref) = (&self.case.shifting, self.params.u_ref);
            let floor = match self.limit_search {
                time_step::LimitSearch::Always => None,
                time_step::LimitSearch::WhereItCanBind => {
                    self.backend.pair_distance_floor(p, &self.period)
                }
            }
            .map(|r_lo| time_step::shifting_limit_floor(p, r_lo, sh, u_ref));
            // `shift < best` below cannot hold where shift >= floor >= best.
            if floor.is_some_and(|f| f >= best.0) {
                self.searches_skipped += 1;
                return best;
            }
            let shift = time_step::shifting_limit(p, &self.period, sh, u_ref, &mut self.grid);
            if shift < best.0 {
                best = (shift, Criterion::Shifting);
            }
        }
        best
    }

    /// The smoothing length of the time-step conditions: the case's h without zones,
    /// the smallest fluid h with them (the finest level present).
    fn smallest_h(&self) -> f64 {
        if self.zones.is_empty() {
            return self.params.h;
        }
        let p = &self.particles;
        (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid)
            .map(|i| p.h[i])
            .fold(self.params.h, f64::min)
    }

    /// The split and merge pass of section 2.8 at the step boundary (`refine`): with
    /// something to split or merge, neighbour lists at the final positions (into the
    /// step's grid and lists, which the next step rebuilds), the plan, the resized
    /// store, and the backend told of the new count ([`Backend::resized`]).
    fn refine(&mut self) -> refine::RefineStats {
        if !refine::any_candidate(&self.particles, &self.zones) {
            return refine::RefineStats::unchanged(&self.particles);
        }
        let p = &self.particles;
        self.grid
            .rebuild(&p.x, &p.y, neighbours::max_support(&p.h), &self.period);
        neighbours::build_lists(p, &self.grid, &self.period, &mut self.lists);
        let plan = refine::plan(p, &self.lists, &self.zones);
        let stats = refine::apply(&mut self.particles, &self.lists, &self.period, &plan);
        if !plan.is_empty() {
            let (b, mut s, ctx) = self.parts(0.0);
            b.resized(&mut s, &ctx);
        }
        stats
    }

    /// The moving inlet level of section 2.7 at the step boundary
    /// ([`open_boundary::adjust_inlet_level`]); particles change lanes, so the backend is
    /// told as after the split and merge pass.
    fn adjust_inlet_level(&mut self) {
        let change = open_boundary::adjust_inlet_level(
            &mut self.particles,
            &self.open,
            &self.case,
            &mut self.lanes,
            self.params.dummy_layers,
            &mut self.level_work,
        );
        if change != 0 {
            let (b, mut s, ctx) = self.parts(0.0);
            b.resized(&mut s, &ctx);
        }
    }

    /// Fluid particles beyond an open side of the domain by more than the position
    /// check's slack (one spacing) have left it: splash thrown out through an open top.
    /// An open side is nothing, so nothing brings them back; they are removed at the
    /// step boundary (links of the dummies renumbered, the backend told as after the
    /// split and merge pass) and counted: `steps.csv` (`left_open`) and a line in the
    /// log. A particle through a wall, an inlet or outlet side or a body still stops
    /// the run (`StepError::Escaped`).
    fn remove_through_open_sides(&mut self) -> usize {
        use crate::config::Side;
        let d = &self.case.domain;
        let (pr, per, p) = (&self.params, &self.period, &self.particles);
        let gone = |i: usize| {
            let (x, y) = (p.x[i], p.y[i]);
            let e = pr.spacing(p.h[i]);
            p.kind[i] == Kind::Fluid
                && ((!per.periodic_x
                    && ((d.left == Side::Open && x < d.x[0] - e)
                        || (d.right == Side::Open && x > d.x[1] + e)))
                    || (!per.periodic_y
                        && ((d.bottom == Side::Open && y < d.y[0] - e)
                            || (d.top == Side::Open && y > d.y[1] + e))))
        };
        let n = p.len();
        let count = (0..n).filter(|&i| gone(i)).count();
        if count == 0 {
            return 0;
        }
        let mut kept = Particles::default();
        let mut map = vec![crate::particles::NO_LINK; n];
        for i in 0..n {
            if !gone(i) {
                map[i] = kept.push_from(p, i) as u32;
            }
        }
        for l in kept.link.iter_mut() {
            if *l != crate::particles::NO_LINK {
                // Links point at boundary particles, which are never removed.
                *l = map[*l as usize];
            }
        }
        self.particles = kept;
        let (b, mut s, ctx) = self.parts(0.0);
        b.resized(&mut s, &ctx);
        count
    }

    /// The time step, or the error that stops a run whose step collapsed.
    fn checked_time_step(&mut self) -> Result<f64, StepError> {
        let (dt, bound) = self.time_step_and_bound();
        // Written so that a NaN dt also stops the run.
        if dt.is_nan() || dt < DT_COLLAPSE * self.initial_dt {
            return Err(StepError::TimeStepCollapsed {
                dt,
                initial: self.initial_dt,
                bound,
            });
        }
        Ok(dt)
    }

    /// Advance one time step: section 2.5, steps 1-5, then shifting (section 2.9), the
    /// wave absorption layers (section 2.7) and the open boundaries (section 2.3), each
    /// stage a call on the backend.
    pub fn advance(&mut self) -> Result<StepStats, StepError> {
        let start = Instant::now();
        let mut laps = Laps(Instant::now());
        let mut sec = StageSeconds::default();
        let dt = self.checked_time_step()?;
        let reorder = self.step.is_multiple_of(REORDER_INTERVAL);
        let (b, mut s, ctx) = self.parts(dt);
        let s = &mut s;
        if reorder {
            b.reorder(s, &ctx);
        }
        b.intermediate_positions(s, &ctx); // 1. eq. (9)
        b.neighbours(s, &ctx);
        sec.neighbours = laps.lap();
        b.free_surface(s, &ctx);
        sec.free_surface = laps.lap();
        b.open_boundary_values(s, &ctx);
        b.dry_walls(s, &ctx);
        b.dummies(s, &ctx);
        let [su, sv] = b.predictor(s, &ctx)?; // 2. eq. (10)
        sec.predictor = laps.lap();
        let sp = b.pressure_increment(s, &ctx)?; // 3. eqs. (11), (24)
        sec.pressure = laps.lap();
        b.correction(s, &ctx); // 4. eqs. (12), (13)
        let surface_contacts = b.surface_contact(s, &ctx); // what p = 0 leaves out
        let max_div = b.max_divergence(s, &ctx);
        b.final_positions(s, &ctx); // 5. eq. (14)
        sec.correction = laps.lap();
        b.shifting(s, &ctx); // eqs. (32)-(36)
        sec.shifting = laps.lap();
        b.absorption(s, &ctx); // eqs. (27)-(29)
        let tr = b.open_boundary_transfer(s, &ctx);
        let checked = b.check_positions(s, &ctx);
        let totals = b.statistics(s, &ctx);
        self.transfers.melted += tr.melted;
        self.transfers.to_outlet += tr.to_outlet;
        self.transfers.recycled += tr.recycled;
        checked?;
        self.t += dt;
        self.step += 1;
        let left_open = self.remove_through_open_sides();
        let refine = self.refine();
        self.adjust_inlet_level();
        Ok(StepStats {
            refine,
            left_open,
            inlet_lanes: self.lanes.len(),
            surface_contacts,
            near_wall: totals.near_wall,
            min_wall_distance: totals.min_wall_distance,
            step: self.step,
            t: self.t,
            dt,
            viscous_u: su.into(),
            viscous_v: sv.into(),
            pressure: sp.into(),
            max_div,
            max_speed: totals.max_speed,
            free_surface: totals.free_surface,
            fluid_volume: totals.fluid_volume,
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

    /// What the body forces integrate, for the outputs: with bodies and gravity, the
    /// pressure minus the still-water hydrostatic pressure (buoyancy excluded,
    /// validation-targets.md section 1), and the level it is measured from; None without
    /// bodies or without gravity (the pressure itself: nothing to subtract). The rule is
    /// automatic: with gravity the subtraction is always made. The level shifts the
    /// subtracted field by a constant, which integrates to no force round a closed body;
    /// it matters only for the surface pressures (Cp).
    pub fn force_pressure(&self) -> Option<String> {
        let (lx, ly) = self.still_water_level()?;
        if self.case.bodies.is_empty() {
            return None;
        }
        let [gx, gy] = self.case.physics.gravity;
        Some(format!(
            "p minus the still-water hydrostatic pressure rho g . (x - x_s), g = [{gx}, {gy}], \
             x_s = ({lx}, {ly}) (the top particle row of the highest fluid region): \
             buoyancy excluded"
        ))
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
}
