//! The backend seam: one method per stage of the time step (paper section 2.5).
//!
//! [`Simulation::advance`](super::Simulation::advance) is the order of the stages and
//! nothing else; it calls them on a [`Backend`] and knows nothing of how or where they
//! run. [`CpuBackend`](super::cpu::CpuBackend) is the rayon implementation (the code of
//! the stages themselves lives in the `scheme` submodules); a device backend (issue 12,
//! wgpu) implements the same methods on arrays it keeps on the device.
//!
//! # What crosses the seam each step
//!
//! Into the backend, every step, by value: the [`StepContext`] (the case, its derived
//! parameters, periodicity and open-boundary lines, all constant over a run, and this
//! step's `dt`). Out of it, every step, by value: the solver statistics of the predictor
//! and the pressure solve, `max |div u|`, the [`Transfers`] of the open boundaries, the
//! [`StepTotals`] reduction, and a [`StepError`] when a stage fails. Nothing else.
//!
//! The particle store and what each step derives from it (neighbour lists, cell grid,
//! correction matrices, free-surface normals) are the [`State`]: host structures the
//! CPU backend works on in place. A device backend keeps its own copies on the device
//! and leaves these host structures alone between [`Backend::upload`] (at the start,
//! after a checkpoint is restored, or after the host changed the store) and
//! [`Backend::download`] (before frames, checkpoints, forces and the failure diagnosis,
//! which read the host store). The particle count changes only at a step boundary, in
//! the split and merge pass of the refinement zones (section 2.8, `scheme::refine`,
//! after the last stage of a step and before the next one's time step), which the host
//! runs on its store and then reports with [`Backend::resized`]; open boundaries only
//! change kinds. So the topology changes a device must be told of are the reorder
//! (every [`REORDER_INTERVAL`](super::REORDER_INTERVAL) steps, [`Backend::reorder`]),
//! the kind changes of [`Backend::open_boundary_transfer`], both inside the seam, and a
//! resize, across it (a device backend downloads before the pass and uploads in
//! [`Backend::resized`]; a case without zones never resizes).
//! The time step `dt` is computed above the seam from the host store
//! ([`Simulation::time_step`](super::Simulation::time_step)): a device backend
//! downloads the velocities it needs or reports `max |u|` through [`StepTotals`]. It
//! asks the backend for one number more, a floor on the pair distances
//! ([`Backend::pair_distance_floor`]), which lets it skip the shifting limit's search
//! where that cannot bind; a backend that gives none (None) costs only the search.
//!
//! The linear solves keep their preconditioners across steps while they converge
//! well ([`PreconditionerSlot`](super::solve::PreconditionerSlot)). A checkpoint
//! carries what decides them, the [`SolverState`] (the matrices they were built from
//! and the rebuild criterion's state), read out by [`Backend::solver_state`] and given
//! back by [`Backend::restore_solver_state`], so that a resumed run goes on bit for bit.

use super::open_boundary::{OpenBoundaries, Transfers};
use super::solve::SolverState;
use super::StepError;
use crate::config::{Case, OutletPressure};
use crate::linalg::{SolveStats, SolverOptions};
use crate::neighbours::{CellGrid, NeighbourLists};
use crate::operators::Geometry;
use crate::particles::{Particles, Periodicity};
use crate::setup::Params;

/// What a step's stages read and do not change: the case and its derived data, and dt.
#[derive(Debug, Clone, Copy)]
pub struct StepContext<'a> {
    pub case: &'a Case,
    pub params: &'a Params,
    pub period: &'a Periodicity,
    pub open: &'a OpenBoundaries,
    /// Inlet lane heights (by lane index).
    pub lanes: &'a [f64],
    pub dt: f64,
    /// This step takes the velocity-Verlet form (`[time] integrator = "verlet"`, after
    /// the first step): half the impulse from the start-of-step acceleration, half from
    /// the implicit stages.
    pub verlet: bool,
}

impl StepContext<'_> {
    /// The time over which the implicit stages (viscous solve, projection, correction)
    /// act: dt, or dt/2 in the velocity-Verlet step (the other half of the impulse is the
    /// start-of-step acceleration's).
    pub fn implicit_dt(&self) -> f64 {
        if self.verlet {
            0.5 * self.dt
        } else {
            self.dt
        }
    }

    /// Stopping rule of the linear solves.
    pub fn solver_options(&self) -> SolverOptions {
        SolverOptions {
            tolerance: self.case.solver.tolerance,
            max_iterations: self.case.solver.max_iterations,
        }
    }

    /// Outlet particles at or beyond this x hold p = 0 (outer half of the buffer), when
    /// the case asks for a zero outlet pressure.
    pub fn outlet_zero_from(&self) -> Option<f64> {
        match (self.open.outlet, self.case.outlet.pressure) {
            (Some((x_out, len)), OutletPressure::Zero) => Some(x_out + 0.5 * len),
            _ => None,
        }
    }
}

/// The particle store and what each step derives from it, as the host holds them.
pub struct State<'a> {
    pub particles: &'a mut Particles,
    /// Neighbour lists at the intermediate positions x* of the step.
    pub lists: &'a mut NeighbourLists,
    /// The cell grid of those lists.
    pub grid: &'a mut CellGrid,
    /// Correction matrices at x*.
    pub geo: &'a mut Geometry,
    /// Free-surface normals of the last detection ((0, 0) off the surface).
    pub normal: &'a mut Vec<[f64; 2]>,
}

/// Step statistics over the fluid particles, a reduction: `of` one particle, `combine`
/// two partial results (associative; the CPU folds in index order, so the sums are
/// those of a serial loop).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepTotals {
    /// Fluid particles on the free surface.
    pub free_surface: usize,
    /// Sum of fluid particle volumes.
    pub fluid_volume: f64,
    /// max |u| over fluid particles.
    pub max_speed: f64,
    /// Fluid particles nearer a wall line than dx/4
    /// (`diagnostics::wall_distance`).
    pub near_wall: usize,
    /// Smallest fluid-wall distance (infinite without a wall in reach).
    pub min_wall_distance: f64,
}

impl Default for StepTotals {
    /// The identity of `combine`.
    fn default() -> Self {
        StepTotals {
            free_surface: 0,
            fluid_volume: 0.0,
            max_speed: 0.0,
            near_wall: 0,
            min_wall_distance: f64::INFINITY,
        }
    }
}

impl StepTotals {
    /// The contribution of fluid particle `i` (its wall distance is the CPU
    /// backend's `wall_proximity`, another reduction of the same kind).
    pub fn of(p: &Particles, i: usize) -> StepTotals {
        StepTotals {
            free_surface: p.is_free_surface(i) as usize,
            fluid_volume: p.vol[i],
            max_speed: (p.u[i] * p.u[i] + p.v[i] * p.v[i]).sqrt(),
            ..StepTotals::default()
        }
    }

    pub fn combine(self, o: StepTotals) -> StepTotals {
        StepTotals {
            free_surface: self.free_surface + o.free_surface,
            fluid_volume: self.fluid_volume + o.fluid_volume,
            max_speed: self.max_speed.max(o.max_speed),
            near_wall: self.near_wall + o.near_wall,
            min_wall_distance: self.min_wall_distance.min(o.min_wall_distance),
        }
    }
}

/// One method per stage of the time step, in the order `advance` calls them. Stages
/// that can fail return a [`StepError`]; finiteness checks belong to the stage whose
/// output they check.
pub trait Backend {
    /// Which backend this is and on which adapter (the run log, `summary.json`).
    fn info(&self) -> super::BackendInfo;
    /// Take the host state as the state to step (start, restored checkpoint, or after
    /// the host changed the particle store). The CPU backend works on the host state.
    fn upload(&mut self, s: &mut State<'_>);
    /// Bring the stepped state to the host (before outputs, checkpoints, diagnosis).
    fn download(&mut self, s: &mut State<'_>);
    /// The host changed the particle count at a step boundary (the split and merge pass
    /// of section 2.8, `scheme::refine`): take the new store (a device backend uploads
    /// it) and drop what was sized or ordered for the old one. The CPU backend reorders
    /// in cell order, which resizes the normals and invalidates the kept
    /// preconditioners.
    fn resized(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>);
    /// Particle reordering in cell order (section 2.10); free-surface normals follow.
    fn reorder(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>);
    /// Step 1, eq. (9): keep x^n, u^n, then x* = x^n + dt u^n.
    fn intermediate_positions(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>);
    /// Neighbour lists and correction matrices (eqs. 3-5) at x*.
    fn neighbours(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>);
    /// Free-surface detection (section 2.4, eqs. 6-8); p = 0 there.
    fn free_surface(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>);
    /// Inlet velocity, outlet interpolation and outlet p = 0 zone (section 2.3).
    fn open_boundary_values(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>);
    /// Walls with no fluid neighbour carry p = 0 (section 2.3; `boundary::dry_walls_to_zero`).
    fn dry_walls(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>);
    /// Dummy pressure and wall velocity (section 2.3).
    fn dummies(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>);
    /// Step 2, eq. (10): implicit viscous predictor; the u and v solves.
    fn predictor(
        &mut self,
        s: &mut State<'_>,
        ctx: &StepContext<'_>,
    ) -> Result<[SolveStats; 2], StepError>;
    /// Step 3, eqs. (11), (24): pressure Poisson equation for the increment.
    fn pressure_increment(
        &mut self,
        s: &mut State<'_>,
        ctx: &StepContext<'_>,
    ) -> Result<SolveStats, StepError>;
    /// Step 4, eqs. (12), (13): velocity and pressure correction, then the dummies.
    fn correction(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>);
    /// Two free-surface particles may not close their gap faster than the step allows
    /// ([`surface_contact`](super::surface_contact), `[free_surface] contact`).
    /// Returns the number of pairs corrected.
    fn surface_contact(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) -> usize;
    /// Diagnostic: max |div u^{n+1}| at x* over fluid particles off the free surface.
    fn max_divergence(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) -> f64;
    /// Step 5, eq. (14): x^{n+1} from x^n and the mean of u^n and u^{n+1}.
    fn final_positions(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>);
    /// Particle shifting (section 2.9, eqs. 32-36).
    fn shifting(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>);
    /// Wave absorption layers (section 2.7, [`absorption`](super::absorption)) on the
    /// state at the end of the step: after the inlet, eq. (27) relaxes the fluid velocity
    /// toward the inlet profile at its height; before the outlet, eq. (29) relaxes the
    /// elevation of the free-surface particles toward the outlet's still-water level;
    /// both with the weight of eq. (28). Nothing without layers.
    fn absorption(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>);
    /// Kind changes at the open boundaries (section 2.3, Fig. 1).
    fn open_boundary_transfer(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) -> Transfers;
    /// Positions finite and fluid inside the domain (and outside the bodies).
    fn check_positions(
        &mut self,
        s: &mut State<'_>,
        ctx: &StepContext<'_>,
    ) -> Result<(), StepError>;
    /// The [`StepTotals`] reduction over the fluid particles.
    fn statistics(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) -> StepTotals;
    /// A lower bound on the distance of every pair of particles at the host store's
    /// current positions, from what the backend's last neighbour search saw
    /// ([`PairFloor`](super::time_step::PairFloor)); None where it keeps no such record
    /// (the default). The time step skips its shifting-limit search where this bound
    /// proves that the limit cannot set the step.
    fn pair_distance_floor(&self, _p: &Particles, _period: &Periodicity) -> Option<f64> {
        None
    }
    /// The kept preconditioners' state, for a checkpoint.
    fn solver_state(&self) -> SolverState;
    /// Take a checkpoint's [`SolverState`]: rebuild the preconditioners it describes.
    fn restore_solver_state(
        &mut self,
        state: &SolverState,
        ctx: &StepContext<'_>,
    ) -> Result<(), StepError>;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::particles::Kind;

    /// The reduction combined over two halves equals the serial fold (counts and
    /// maxima exactly; the volume sum to rounding, 1e-15 relative, since a split
    /// reassociates the additions), and the identity leaves a total unchanged.
    #[test]
    fn totals_combine_like_a_serial_fold() {
        let mut p = Particles::default();
        for k in 0..101 {
            let i = p.push(Kind::Fluid, 0.0, 0.0, 1.0 + 0.01 * k as f64, 1.0);
            p.u[i] = (k as f64 * 0.37).sin();
            p.v[i] = (k as f64 * 0.11).cos();
            p.colour[i] = if k % 7 == 0 { 0.0 } else { 1.0 };
        }
        let fold = |r: std::ops::Range<usize>| {
            r.map(|i| StepTotals::of(&p, i))
                .fold(StepTotals::default(), StepTotals::combine)
        };
        let serial = fold(0..101);
        let split = fold(0..40).combine(fold(40..101));
        assert_eq!(
            serial.free_surface,
            (0..101).filter(|&i| p.is_free_surface(i)).count()
        );
        assert_eq!(split.free_surface, serial.free_surface);
        assert_eq!(split.max_speed, serial.max_speed);
        assert!((split.fluid_volume - serial.fluid_volume).abs() <= 1e-15 * serial.fluid_volume);
        assert_eq!(serial.combine(StepTotals::default()), serial);
    }
}
