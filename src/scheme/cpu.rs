//! The CPU backend: every stage on the host particle store, in parallel with rayon
//! where a stage is a map over particles.

use super::backend::{Backend, State, StepContext, StepTotals};
use super::open_boundary::{self, LaneWork, Transfers};
use super::positions::{self, StartOfStep};
use super::predictor::{self, PredictorVectors, ViscousWork};
use super::pressure::{self, Near, PressureVectors, PressureWork};
use super::shifting::{self, GhostSet, Ghosts};
use super::solve::{Choice, SolverState, SparseSolver, System};
use super::time_step::PairFloor;
use super::{absorption, boundary, free_surface, StepError};
use crate::diagnostics::wall_distance;
use crate::linalg::{BicgstabWorkspace, SolveStats};
use crate::neighbours::{self, CellGrid};
use crate::operators;
use crate::particles::{Kind, Particles, Periodicity, ReorderScratch};
use crate::setup;
use std::sync::Arc;

/// Arrays reused every step, sized by the first steps.
#[derive(Debug, Default)]
pub struct Workspace {
    start: StartOfStep,
    /// A gradient: grad p^n through steps 2 and 3, grad dp in step 4, then shifting's.
    gx: Vec<f64>,
    gy: Vec<f64>,
    rhs: Vec<f64>,
    sol: Vec<f64>,
    dp: Vec<f64>,
    div: Vec<f64>,
    shift: Vec<[f64; 2]>,
    /// Eq. (36)'s corrections of u, v and p.
    taylor: Vec<[f64; 3]>,
    ghosts: GhostSet,
    ghost_grid: CellGrid,
    reorder: ReorderScratch,
    /// New colours and normals of the free-surface detection.
    detection: Vec<(f64, [f64; 2])>,
    lanes: LaneWork,
    ws: BicgstabWorkspace,
    /// The v component's right-hand side, solution and solver workspace (the
    /// predictor solves u and v side by side; u takes `rhs`, `sol` and `ws`).
    rhs_v: Vec<f64>,
    sol_v: Vec<f64>,
    ws_v: BicgstabWorkspace,
    viscous: ViscousWork,
    pressure: PressureWork,
}

impl Workspace {
    fn resize(&mut self, n: usize) {
        for v in [
            &mut self.gx,
            &mut self.gy,
            &mut self.rhs,
            &mut self.sol,
            &mut self.dp,
            &mut self.div,
            &mut self.rhs_v,
            &mut self.sol_v,
        ] {
            v.resize(n, 0.0);
        }
        self.ws.resize(n);
        self.ws_v.resize(n);
    }
}

/// The rayon backend: today's stages, working on the host state in place.
#[derive(Debug, Default)]
pub struct CpuBackend {
    work: Workspace,
    /// The state at the last neighbour lists, for [`Backend::pair_distance_floor`].
    pairs: PairFloor,
}

impl CpuBackend {
    /// The CPU stages with every sparse solve of the predictor and the pressure stage
    /// on `device` ([`SparseSolver`]): the GPU backend's host stages.
    pub fn with_device_solver(device: Arc<dyn SparseSolver>) -> CpuBackend {
        let mut b = CpuBackend::default();
        b.work.viscous.device = Some(Arc::clone(&device));
        b.work.pressure.device = Some(device);
        b
    }

    /// The pressure increment dp of the last [`Backend::pressure_increment`] (eq. 11),
    /// which [`Backend::correction`] applies: read by the GPU backend, whose correction
    /// stage runs on the device.
    pub fn pressure_increment_values(&self) -> &[f64] {
        &self.work.dp
    }
}

impl Backend for CpuBackend {
    fn info(&self) -> super::BackendInfo {
        super::BackendInfo::cpu()
    }

    /// The host store is the store: nothing to copy. It may be a new store: the record
    /// of the last lists is dropped.
    fn upload(&mut self, _: &mut State<'_>) {
        self.pairs.invalidate();
    }

    fn download(&mut self, _: &mut State<'_>) {}

    fn resized(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.reorder(s, ctx);
    }

    fn reorder(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        reorder(s, ctx, &mut self.work.reorder);
        // The kept preconditioners and the record of the last lists are of the old order.
        self.work.viscous.pc.invalidate();
        self.work.pressure.pc.invalidate();
        self.pairs.invalidate();
    }

    fn intermediate_positions(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        self.work.start.save(s.particles);
        positions::intermediate_position(s.particles, ctx.period, ctx.dt, ctx.verlet);
    }

    fn neighbours(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        neighbours_at_positions(s, ctx);
        self.pairs.record(s.particles, s.lists);
    }

    fn pair_distance_floor(&self, p: &Particles, period: &Periodicity) -> Option<f64> {
        self.pairs.distance_floor(p, period)
    }

    fn free_surface(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        detect_free_surface(s, ctx, &mut self.work.detection);
    }

    fn open_boundary_values(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        let p = &mut *s.particles;
        open_boundary::set_inlet_velocity(p, ctx.case);
        if let Some((x_out, _)) = ctx.open.outlet {
            open_boundary::interpolate_outlet(p, s.grid, ctx.period, x_out);
        }
        if let Some(from) = ctx.outlet_zero_from() {
            outlet_zero_pressure(p, from);
        }
    }

    fn dry_walls(&mut self, s: &mut State<'_>, _: &StepContext<'_>) {
        boundary::dry_walls_to_zero(s.particles, s.lists);
    }

    fn dummies(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        let pr = ctx.params;
        boundary::update_dummies(s.particles, ctx.period, pr.gx, pr.gy);
    }

    fn predictor(
        &mut self,
        s: &mut State<'_>,
        ctx: &StepContext<'_>,
    ) -> Result<[SolveStats; 2], StepError> {
        let w = &mut self.work;
        w.resize(s.particles.len());
        let p = &mut *s.particles;
        operators::gradient(&p.p, &p.vol, s.lists, s.geo, &mut w.gx, &mut w.gy);
        // The support cut by the free surface counts the air at its ambient pressure.
        let g = Some((ctx.params.gx, ctx.params.gy));
        free_surface::add_air_pressure(p, s.lists, s.geo, &p.p, g, &mut w.gx, &mut w.gy);
        let vecs = PredictorVectors {
            gpx: &w.gx,
            gpy: &w.gy,
            rhs: [&mut w.rhs, &mut w.rhs_v],
            sol: [&mut w.sol, &mut w.sol_v],
            ws: [&mut w.ws, &mut w.ws_v],
        };
        let st = predictor::predictor(p, s.lists, s.geo, ctx, &mut w.viscous, vecs)?;
        check_finite(p, "predictor", &p.u)?;
        Ok(st)
    }

    fn pressure_increment(
        &mut self,
        s: &mut State<'_>,
        ctx: &StepContext<'_>,
    ) -> Result<SolveStats, StepError> {
        let w = &mut self.work;
        let nb = Near {
            lists: s.lists,
            geo: s.geo,
        };
        let vecs = PressureVectors {
            gpx: &w.gx,
            gpy: &w.gy,
            rhs: &mut w.rhs,
            div: &mut w.div,
            dp: &mut w.dp,
            ws: &mut w.ws,
        };
        let st = pressure::pressure_increment(s.particles, nb, ctx, &mut w.pressure, vecs)?;
        check_finite(s.particles, "pressure", &w.dp)?;
        Ok(st)
    }

    /// Dummies take their boundary particle's new pressure at once: at an inlet a dummy
    /// becomes the boundary particle when its predecessor melts, and must not carry a
    /// stale value.
    fn correction(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        let w = &mut self.work;
        let nb = Near {
            lists: s.lists,
            geo: s.geo,
        };
        pressure::correct(
            s.particles,
            nb,
            ctx.implicit_dt(),
            &w.dp,
            &mut w.gx,
            &mut w.gy,
        );
        self.dummies(s, ctx);
    }

    fn surface_contact(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) -> usize {
        let fs = &ctx.case.free_surface;
        if fs.enabled && fs.contact {
            super::surface_contact::surface_contact(s.particles, s.lists, ctx.dt)
        } else {
            0
        }
    }

    fn max_divergence(&mut self, s: &mut State<'_>, _: &StepContext<'_>) -> f64 {
        let w = &mut self.work;
        let p = &*s.particles;
        operators::divergence(&p.u, &p.v, &p.vol, s.lists, s.geo, &mut w.div);
        (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid && !p.is_free_surface(i))
            .map(|i| w.div[i].abs())
            .fold(0.0, f64::max)
    }

    fn final_positions(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        let start = &self.work.start;
        positions::final_position(s.particles, ctx.period, ctx.dt, start, ctx.verlet);
        if ctx.case.time.integrator == crate::config::Integrator::Verlet {
            positions::record_acceleration(s.particles, ctx.dt, start, !ctx.verlet);
        }
    }

    fn shifting(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        if ctx.case.shifting.enabled {
            shift(s, ctx, &mut self.work);
        }
    }

    fn absorption(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) {
        let p = &mut *s.particles;
        if let Some(layer) = &ctx.open.inlet_layer {
            absorption::relax_velocity(p, layer, |y| setup::inlet_velocity(ctx.case, y));
        }
        if let Some((layer, level)) = &ctx.open.outlet_layer {
            absorption::relax_elevation(p, layer, *level);
            if ctx.open.outlet_layer_velocity {
                absorption::relax_velocity(p, layer, |y| setup::inlet_velocity(ctx.case, y));
            }
        }
    }

    fn open_boundary_transfer(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) -> Transfers {
        let w = &mut self.work.lanes;
        open_boundary::transfer(s.particles, ctx.open, ctx.case, ctx.lanes, w)
    }

    fn check_positions(
        &mut self,
        s: &mut State<'_>,
        ctx: &StepContext<'_>,
    ) -> Result<(), StepError> {
        let p = &*s.particles;
        check_finite(p, "position", &p.x)?;
        check_finite(p, "position", &p.y)?;
        check_inside(p, ctx)
    }

    fn statistics(&mut self, s: &mut State<'_>, ctx: &StepContext<'_>) -> StepTotals {
        let p = &*s.particles;
        let totals = (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid)
            .map(|i| StepTotals::of(p, i))
            .fold(StepTotals::default(), StepTotals::combine);
        // The grid of this step's x* still finds the walls: they are at rest. Only the
        // particles with a wall neighbour at x* can be near one now (`wall_proximity`).
        let lists = &*s.lists;
        let wall_near = |i: usize| {
            lists
                .of(i)
                .iter()
                .any(|q| p.kind[q.j as usize] == Kind::Wall)
        };
        let threshold = |i: usize| 0.25 * ctx.params.spacing(p.h[i]);
        let near = wall_distance::wall_proximity(p, s.grid, ctx.period, threshold, wall_near);
        StepTotals {
            near_wall: near.near,
            min_wall_distance: near.min_distance,
            ..totals
        }
    }

    fn solver_state(&self) -> SolverState {
        SolverState {
            viscous: self.work.viscous.pc.kept().clone(),
            pressure: self.work.pressure.pc.kept().clone(),
        }
    }

    fn restore_solver_state(
        &mut self,
        state: &SolverState,
        ctx: &StepContext<'_>,
    ) -> Result<(), StepError> {
        let pk = Choice::from(&ctx.case.solver);
        let w = &mut self.work;
        w.viscous.pc.restore(&state.viscous, pk, System::Viscous)?;
        w.pressure.pc.restore(&state.pressure, pk, System::Pressure)
    }
}

/// Reorder in cell order (section 2.10): neighbours drift apart in memory slowly. The
/// free-surface normals belong to particles: they are reset until the next detection.
fn reorder(s: &mut State<'_>, ctx: &StepContext<'_>, scratch: &mut ReorderScratch) {
    let n = s.particles.len();
    neighbours::sort_into_cells_in(s.particles, ctx.period, s.grid, scratch);
    s.normal.clear();
    s.normal.resize(n, [0.0; 2]);
}

/// Neighbour lists at the current positions and the correction matrices (eqs. 3-5).
fn neighbours_at_positions(s: &mut State<'_>, ctx: &StepContext<'_>) {
    let p = &*s.particles;
    s.grid
        .rebuild(&p.x, &p.y, neighbours::max_support(&p.h), ctx.period);
    neighbours::build_lists(p, s.grid, ctx.period, s.lists);
    s.geo.laplacian = ctx.case.operators.laplacian;
    operators::correction_matrices(&p.vol, s.lists, s.geo);
}

/// Free-surface detection (section 2.4) at the current geometry; p = 0 there.
fn detect_free_surface(
    s: &mut State<'_>,
    ctx: &StepContext<'_>,
    scratch: &mut Vec<(f64, [f64; 2])>,
) {
    let n = s.particles.len();
    let case = ctx.case;
    if !case.free_surface.enabled {
        s.normal.clear();
        s.normal.resize(n, [0.0; 2]);
        return;
    }
    let det = free_surface::Detection {
        scan_radius: case.free_surface.scan_radius,
        eigenvalue_threshold: case.free_surface.eigenvalue_threshold,
        outlet_end: ctx.open.outlet.map(|(x, len)| x + len),
    };
    free_surface::detect(s.particles, s.lists, s.geo, &det, s.normal, scratch);
    operators::laplacian_surface_fallback(s.geo, s.particles);
    operators::floor_surface_gradients(s.geo, s.particles);
    let p = &mut *s.particles;
    for i in 0..n {
        let open = matches!(p.kind[i], Kind::Fluid | Kind::Outlet | Kind::InletBoundary);
        if open && p.is_free_surface(i) {
            p.p[i] = 0.0;
        }
    }
}

/// p = 0 in the outer half of the outlet buffer (x >= `from`): the pressure level of a
/// domain without a free surface.
fn outlet_zero_pressure(p: &mut Particles, from: f64) {
    for i in 0..p.len() {
        if p.kind[i] == Kind::Outlet && p.x[i] >= from {
            p.p[i] = 0.0;
        }
    }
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

/// Fluid particles must stay inside the domain: walls are on its edges, and one that
/// crosses a wall, an inlet or outlet side or a body stops the run. Through an open side
/// the fluid may leave (splash thrown out through an open top): such particles are not
/// an error here; the host removes and counts them after the step
/// (`Simulation::remove_through_open_sides`).
fn check_inside(p: &Particles, ctx: &StepContext<'_>) -> Result<(), StepError> {
    let d = &ctx.case.domain;
    let period = ctx.period;
    let (px, py) = (!period.periodic_x, !period.periodic_y);
    for i in 0..p.len() {
        if p.kind[i] != Kind::Fluid {
            continue;
        }
        // Slack of one spacing, the particle's own (refinement zones): a particle may
        // touch the wall line between steps.
        let e = ctx.params.spacing(p.h[i]);
        let side = [
            (px && p.x[i] < d.x[0] - e, "left", d.left),
            (px && p.x[i] > d.x[1] + e, "right", d.right),
            (py && p.y[i] < d.y[0] - e, "bottom", d.bottom),
            (py && p.y[i] > d.y[1] + e, "top", d.top),
        ];
        // Inside a body by more than the slack: through its surface.
        let body = ctx.case.bodies.iter().position(|b| {
            let crate::config::Body::Circle { centre, diameter } = *b;
            (p.x[i] - centre[0]).hypot(p.y[i] - centre[1]) < 0.5 * diameter - e
        });
        let wall = match (side.iter().find(|s| s.0), body) {
            (Some((_, _, crate::config::Side::Open)), None) => continue,
            (Some((_, s, crate::config::Side::Wall)), _) => format!("{s} wall"),
            (Some((_, s, kind)), _) => format!("{s} side ({kind:?})"),
            (None, Some(b)) => format!("surface of body {}", b + 1),
            (None, None) => continue,
        };
        return Err(StepError::Escaped {
            particle: p.id[i] as usize,
            x: p.x[i],
            y: p.y[i],
            wall,
        });
    }
    Ok(())
}

/// Modified particle shifting (eqs. 32-36) at the new positions.
fn shift(s: &mut State<'_>, ctx: &StepContext<'_>, w: &mut Workspace) {
    let pr = ctx.params;
    let cs = &ctx.case.shifting;
    let sp = shifting::ShiftParams {
        c: cs.coefficient,
        c_fs: cs.coefficient * cs.free_surface_factor,
        u_ref: pr.u_ref,
        dt: ctx.dt,
        ghost_dx: pr.dx,
        ghost_h: pr.h,
        ghost_layers: pr.dummy_layers,
    };
    let p = &mut *s.particles;
    let n = p.len();
    let real = shifting::RealParticles {
        grid: s.grid,
        period: ctx.period,
    };
    shifting::ghosts_into(p, s.normal, &sp, real, &mut w.ghosts);
    let support = neighbours::max_support(&p.h);
    let (gxs, gys) = (&w.ghosts.x, &w.ghosts.y);
    w.ghost_grid.rebuild(gxs, gys, support, ctx.period);
    w.shift.resize(n, [0.0; 2]);
    let ghosts = Ghosts {
        x: gxs,
        y: gys,
        vol: &w.ghosts.vol,
        grid: &w.ghost_grid,
        support,
    };
    shifting::shift_vectors(p, s.lists, ctx.period, s.normal, &ghosts, &sp, &mut w.shift);
    // Eq. (36): first-order Taylor correction of u and p with corrected gradients.
    shifting::taylor_corrections(p, s.lists, s.geo, &w.shift, &mut w.taylor);
    for i in 0..n {
        if p.kind[i] == Kind::Fluid {
            let [du, dv, dp] = w.taylor[i];
            p.u[i] += du;
            p.v[i] += dv;
            if p.colour[i] >= 0.5 {
                p.p[i] += dp;
            }
        }
    }
    for i in 0..n {
        if p.kind[i] == Kind::Fluid {
            let [sx, sy] = w.shift[i];
            p.x[i] += sx;
            p.y[i] += sy;
            ctx.period.wrap(&mut p.x[i], &mut p.y[i]);
        }
    }
}
