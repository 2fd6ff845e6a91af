//! Steps 3 and 4 of section 2.5: the pressure Poisson equation for the increment,
//! eqs. (11) and (24), and the correction, eqs. (12) and (13).

use super::assemble::{assemble_into, Assembly};
use super::backend::StepContext;
use super::solve::{solve, Choice, LinearSolve, PreconditionerSlot, Solve, SparseSolver, System};
use super::StepError;
use super::{compatibility, contact, free_surface};
use crate::linalg::{BicgstabWorkspace, CsrMatrix, Preconditioner, SolveStats, SolverOptions};
use crate::neighbours::NeighbourLists;
use crate::operators::{self, Geometry, RhieChow};
use crate::particles::{Kind, Particles};
use rayon::prelude::*;

/// The pressure Poisson matrix -lap (eq. 11) and which rows are unknowns.
#[derive(Debug, Default)]
pub struct PressureMatrix {
    pub a: CsrMatrix,
    /// Rows solved for: fluid off the free surface, walls that see fluid, inlet or
    /// outlet particles, inlet boundary particles off the free surface with a fluid
    /// neighbour, outlet particles off the free surface and outside the p = 0 zone.
    /// Every other row is an identity (dp = 0).
    pub active: Vec<bool>,
    /// Row pinned to dp = 0 when there is no Dirichlet row (usize::MAX otherwise).
    pub pin: usize,
    pub has_dirichlet: bool,
}

/// Storage of the pressure system, reused every step.
#[derive(Debug, Default)]
pub struct PressureWork {
    pub matrix: PressureMatrix,
    pub assembly: Assembly,
    pub pc: PreconditionerSlot,
    /// Scratch of the pinned-row closure (`compatibility`).
    pub closure: [Vec<f64>; 2],
    /// Contact walls with their static bounds, their pressures, and scratch (`contact`).
    pub contact: ContactWork,
    /// The solver of the GPU backend, where the solves run on the device.
    pub device: Option<std::sync::Arc<dyn SparseSolver>>,
}

/// Storage of the contact-wall rows (`contact`), reused every step.
#[derive(Debug, Default)]
pub struct ContactWork {
    /// Contact walls and their static bounds p_s.
    pub walls: Vec<(usize, f64)>,
    /// Their pressures p^{n+1} (`contact::contact_pressures`).
    pub target: Vec<f64>,
    pub slot: Vec<u32>,
}

/// Assemble -lap dp with the case's Laplacian (`[operators] laplacian`); each dummy's coefficient goes into its
/// boundary particle's column (section 2.3). `outlet_zero_from`: outlet particles at or
/// beyond this x are Dirichlet (p = 0).
pub fn pressure_matrix(
    p: &Particles,
    lists: &NeighbourLists,
    geo: &Geometry,
    outlet_zero_from: Option<f64>,
) -> PressureMatrix {
    let mut m = PressureMatrix::default();
    let mut assembly = Assembly::default();
    let near = Near { lists, geo };
    pressure_matrix_into(p, near, outlet_zero_from, &mut m, &mut assembly);
    m
}

/// Neighbour lists and correction matrices at x*: what the operators need.
#[derive(Clone, Copy)]
pub struct Near<'a> {
    pub lists: &'a NeighbourLists,
    pub geo: &'a Geometry,
}

/// As [`pressure_matrix`], into reused storage.
pub fn pressure_matrix_into(
    p: &Particles,
    near: Near<'_>,
    outlet_zero_from: Option<f64>,
    m: &mut PressureMatrix,
    assembly: &mut Assembly,
) {
    let Near { lists, geo } = near;
    let n = p.len();
    let pp = p;
    let outlet_zero = |i: usize| outlet_zero_from.is_some_and(|x| pp.x[i] >= x);
    // Active rows: as `PressureMatrix::active` says.
    m.active.resize(n, false);
    m.active.par_iter_mut().enumerate().for_each(|(i, a)| {
        *a = match pp.kind[i] {
            Kind::Fluid => !pp.is_free_surface(i),
            // Inlet and outlet particles wet a wall too (`boundary::dry_walls_to_zero`).
            Kind::Wall => lists.of(i).iter().any(|q| pp.kind[q.j as usize].is_flow()),
            // An inlet particle on the free surface takes p = 0 (section 2.3).
            Kind::InletBoundary => {
                !pp.is_free_surface(i)
                    && lists
                        .of(i)
                        .iter()
                        .any(|q| pp.kind[q.j as usize] == Kind::Fluid)
            }
            Kind::Outlet => !outlet_zero(i) && !pp.is_free_surface(i),
            Kind::WallDummy | Kind::InletDummy => false,
        }
    });
    let active = &m.active;
    let has_dirichlet = (0..n).any(|i| {
        (matches!(pp.kind[i], Kind::Fluid | Kind::Outlet | Kind::InletBoundary)
            && pp.is_free_surface(i))
            || (pp.kind[i] == Kind::Outlet && outlet_zero(i))
    });
    let pin = if has_dirichlet {
        usize::MAX
    } else {
        (0..n).find(|&i| active[i]).unwrap_or(usize::MAX)
    };
    let row = |i: usize, e: &mut Vec<(u32, f64)>| {
        if !active[i] || i == pin {
            e.push((i as u32, 1.0));
            return;
        }
        let k = operators::laplacian_scale(geo, i);
        let mut diag = 0.0;
        for q in lists.of(i) {
            let c = column(pp, q.j as usize);
            if c == i {
                continue;
            }
            let w = k * operators::laplacian_coeff(geo, i, q, &pp.vol);
            diag += w;
            if active[c] {
                e.push((c as u32, -w));
            }
        }
        // The air beside a free surface, as the correction's gradient counts it
        // (`free_surface::air_in_laplacian`); Schwaiger rows only (a consistent row's
        // first-order term is its own, and such rows beside the surface keep theirs).
        if !geo.lap_consistent[i] {
            diag += k * free_surface::air_in_laplacian(pp, lists, geo, i);
        }
        e.push((i as u32, diag));
    };
    assemble_into(n, row, &mut m.a, assembly);
    m.pin = pin;
    m.has_dirichlet = has_dirichlet;
}

/// The column of neighbour j in the pressure matrix: a dummy's dp is its boundary
/// particle's (section 2.3), so its coefficient goes into that particle's column.
/// The pressure solve with preconditioner `pc`.
fn pressure_solve<'a>(
    a: &'a CsrMatrix,
    pc: &'a dyn Preconditioner,
    opts: &'a SolverOptions,
    device: Option<&'a dyn SparseSolver>,
) -> LinearSolve<'a> {
    LinearSolve {
        a,
        pc,
        opts,
        which: Solve::Pressure,
        device,
    }
}

#[inline]
pub fn column(p: &Particles, j: usize) -> usize {
    if p.kind[j].is_dummy() {
        p.link[j] as usize
    } else {
        j
    }
}

/// The vectors the pressure stage reads and writes.
pub struct PressureVectors<'a> {
    /// grad p^n (for the Rhie-Chow term).
    pub gpx: &'a [f64],
    pub gpy: &'a [f64],
    pub rhs: &'a mut [f64],
    pub div: &'a mut [f64],
    /// The increment dp (output).
    pub dp: &'a mut [f64],
    pub ws: &'a mut BicgstabWorkspace,
}

/// Eq. (11): lap dp = div u* / dt, solved as -lap dp = -div u*/dt for fluid particles off
/// the free surface and wall boundary particles that see fluid. div u* is the Rhie-Chow
/// divergence (eq. 24) with p^n (or the plain corrected divergence when disabled).
/// A dummy's dp equals its boundary particle's, so its coefficient is summed into that
/// column (section 2.3); free-surface particles have dp = 0 (Dirichlet, p = 0).
/// Without any Dirichlet row (closed or periodic domains) the system is singular up to
/// a constant: the source's mean is removed, one row is pinned to dp = 0, and the pinned
/// row's equation is closed with a uniform source (`compatibility`).
pub fn pressure_increment(
    p: &mut Particles,
    near: Near<'_>,
    ctx: &StepContext<'_>,
    work: &mut PressureWork,
    vecs: PressureVectors<'_>,
) -> Result<SolveStats, StepError> {
    let Near { lists, geo } = near;
    // The projection's impulse acts over dt, or dt/2 in the velocity-Verlet step.
    let dt = ctx.implicit_dt();
    let PressureVectors {
        gpx,
        gpy,
        rhs,
        div,
        dp,
        ws,
    } = vecs;
    let n = p.len();
    if ctx.case.rhie_chow.enabled {
        let rc = RhieChow {
            u: &p.u,
            v: &p.v,
            p: &p.p,
            gpx,
            gpy,
            dt,
        };
        operators::rhie_chow_divergence(&rc, &p.vol, lists, geo, div);
    } else {
        operators::divergence(&p.u, &p.v, &p.vol, lists, geo, div);
    }
    pressure_matrix_into(
        p,
        near,
        ctx.outlet_zero_from(),
        &mut work.matrix,
        &mut work.assembly,
    );
    let (pin, has_dirichlet) = (work.matrix.pin, work.matrix.has_dirichlet);
    let active = &work.matrix.active;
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
    // The last step's increment as the initial guess (`Particles::dp`), on the rows
    // solved for: the identity rows (dp = 0) start at their answer.
    let active = &work.matrix.active;
    dp.par_iter_mut().enumerate().for_each(|(i, d)| {
        *d = if active[i] && i != pin { p.dp[i] } else { 0.0 };
    });
    // Contact walls (`contact`): Dirichlet rows at the pressure that stops the fluid
    // arriving at them and lets go of the fluid that leaves.
    if has_dirichlet {
        let c = &mut work.contact;
        contact::contact_walls_into(p, lists, (ctx.params.gx, ctx.params.gy), &mut c.walls);
        let spacing = |h: f64| ctx.params.spacing(h);
        let state = contact::ContactState {
            p: &*p,
            lists,
            geo,
            dt,
            spacing: &spacing,
        };
        contact::contact_pressures(state, &c.walls, &mut c.slot, &mut c.target);
        for (&(i, _), &pt) in c.walls.iter().zip(&c.target) {
            contact::make_identity_row(&mut work.matrix.a, i);
            rhs[i] = pt - p.p[i];
            dp[i] = rhs[i];
        }
    }
    let pk = Choice::from(&ctx.case.solver);
    let opts = ctx.solver_options();
    let dev = work.device.as_deref();
    let a = &work.matrix.a;
    work.pc.prepare(a, pk, System::Pressure)?;
    let kept_opts = SolverOptions {
        max_iterations: work.pc.iteration_cap(opts.max_iterations),
        ..opts
    };
    let first_try = solve(
        &pressure_solve(a, work.pc.current(), &kept_opts, dev),
        rhs,
        dp,
        ws,
    );
    // Iterations of a kept preconditioner's try that did not converge: counted in the
    // step's total, not in the baseline of the rebuilt one.
    let mut wasted = 0;
    let mut st = match first_try {
        // A kept preconditioner that no longer serves is rebuilt, never a failure.
        Err(StepError::SolverFailed { iterations, .. }) if !work.pc.is_fresh() => {
            wasted = iterations;
            dp.fill(0.0);
            solve(
                &pressure_solve(a, work.pc.rebuild(a, pk, System::Pressure)?, &opts, dev),
                rhs,
                dp,
                ws,
            )?
        }
        other => other?,
    };
    let first = st.iterations;
    st.iterations += wasted;
    if has_dirichlet {
        // The Krylov solve meets the identity rows only to its tolerance: hold them exact.
        let c = &work.contact;
        for (&(i, _), &pt) in c.walls.iter().zip(&c.target) {
            dp[i] = pt - p.p[i];
        }
    } else if pin != usize::MAX {
        // The pinned row's own equation, closed with a uniform source (`compatibility`).
        let ls = pressure_solve(a, work.pc.current(), &opts, dev);
        let sys = compatibility::Pinned {
            p: &*p,
            near,
            active,
            pin,
        };
        let pin_rhs = -div[pin] / dt - mean;
        let (st2, _) = compatibility::close_pinned_row(
            &sys,
            pin_rhs,
            dp,
            &mut work.closure,
            |b: &[f64], x: &mut [f64]| solve(&ls, b, x, ws),
        )?;
        st.iterations += st2.iterations;
    }
    work.pc.record(first);
    // Dummies share their boundary particle's increment; inactive walls stay.
    let active = &work.matrix.active;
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
/// refreshed from their boundary particles at the next step. Every particle keeps dp as
/// the next solve's initial guess.
pub fn correct(
    p: &mut Particles,
    near: Near<'_>,
    dt: f64,
    dp: &[f64],
    gx: &mut [f64],
    gy: &mut [f64],
) {
    let Near { lists, geo } = near;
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
    p.dp.copy_from_slice(dp);
}

#[cfg(test)]
mod tests {
    use crate::config::parse_case;
    use crate::scheme::Simulation;

    /// The last increment as the initial guess (`Particles::dp`): over the steps of a
    /// collapsing column, the solve from it takes fewer iterations than the solve from
    /// zero of the same system, and gives the same increment to within what the
    /// stopping rule allows.
    #[test]
    fn the_last_increment_is_a_better_guess_than_zero() {
        let case = parse_case(&crate::testing::collapsing_column(0.025), "column.toml").unwrap();
        let tol = case.solver.tolerance;
        let mut warm = Simulation::new(case.clone());
        let mut cold = Simulation::new(case);
        let (mut it_warm, mut it_cold) = (0, 0);
        for step in 0..30 {
            // Both at the same state: cold forgets the last increment.
            cold.particles = warm.particles.clone();
            cold.t = warm.t;
            cold.particles.dp.fill(0.0);
            let p0 = warm.particles.p.clone();
            let sw = warm.advance().unwrap();
            let sc = cold.advance().unwrap();
            if step < 2 {
                continue; // the first steps' guesses are zero for both
            }
            it_warm += sw.pressure.iterations;
            it_cold += sc.pressure.iterations;
            // Relative residual below `tol` for both: the increments differ by about
            // tol x (a condition-number factor) x |dp|. Measured: at most 2.9 tol x
            // |dp| over these steps; 100 tol leaves room for other round-off and still
            // fails on a solve that stopped early or on another system.
            let scale = (0..p0.len())
                .map(|i| (warm.particles.p[i] - p0[i]).abs())
                .fold(0.0, f64::max);
            let diff = (0..p0.len())
                .map(|i| (warm.particles.p[i] - cold.particles.p[i]).abs())
                .fold(0.0, f64::max);
            assert!(
                diff <= 100.0 * tol * scale,
                "step {step}: {diff:e} of {scale:e}"
            );
        }
        // Measured: 228 against 241 iterations over the 28 steps.
        assert!(
            it_warm < it_cold,
            "warm {it_warm} cold {it_cold} iterations"
        );
    }

    /// Checks: the step's pressure increment from BiCGStab + AMG agrees with faer's exact
    /// sparse LU (`[solver] method = "direct"`) on the same state, step after step of a
    /// collapsing column (free surface, walls, the active-set passes), and the direct
    /// solve's residual is round-off. Bound: the iterative increment's error is at most
    /// cond(A) x tol x |dp|, and the condition number of a discrete Laplacian grows as
    /// (L / dx)^2 = 900 here (L = 1.5, the tank). Measured: 125 tol at most (a smooth
    /// error mode); a solve stopped 10 times early, or another system, fails it.
    #[test]
    fn the_iterative_increment_agrees_with_the_direct_solve() {
        let case = parse_case(&crate::testing::collapsing_column(0.05), "column.toml").unwrap();
        let tol = case.solver.tolerance;
        let mut direct_case = case.clone();
        direct_case.solver.method = crate::config::Method::Direct;
        let mut iterative = Simulation::new(case);
        let mut direct = Simulation::new(direct_case);
        for step in 0..12 {
            direct.particles = iterative.particles.clone();
            direct.t = iterative.t;
            let p0 = iterative.particles.p.clone();
            iterative.advance().unwrap();
            let sd = direct.advance().unwrap();
            // LU backward error ~ n eps; 1e-10 leaves two orders for the conditioning
            // of the residual's own evaluation.
            assert!(
                sd.pressure.residual < 1e-10,
                "step {step}: direct residual {:e}",
                sd.pressure.residual
            );
            let scale = (0..p0.len())
                .map(|i| (iterative.particles.p[i] - p0[i]).abs())
                .fold(0.0, f64::max);
            let diff = (0..p0.len())
                .map(|i| (iterative.particles.p[i] - direct.particles.p[i]).abs())
                .fold(0.0, f64::max);
            let cond = (1.5f64 / 0.05).powi(2);
            assert!(
                diff <= cond * tol * scale,
                "step {step}: {diff:e} of {scale:e}"
            );
        }
    }

    /// Checks: a kept preconditioner that does not serve the step's matrix costs at most
    /// KEPT_TRY_FACTOR x (baseline + ITERATION_RISE) iterations before it is rebuilt, and
    /// the step reports them. The particles of a collapsing column are reversed in
    /// storage behind the solver's back, so the kept AMG hierarchy is that of an
    /// unrelated matrix of the same size (a run rebuilds after its own reorders; nothing
    /// tells it here). Without the cap the kept try ran to max_iterations (2000).
    #[test]
    fn a_kept_preconditioner_that_does_not_serve_is_rebuilt_within_its_cap() {
        use crate::scheme::solve::{ITERATION_RISE, KEPT_TRY_FACTOR};
        let case = parse_case(&crate::testing::collapsing_column(0.05), "column.toml").unwrap();
        let mut sim = Simulation::new(case);
        let fresh = (0..3)
            .map(|_| sim.advance().unwrap().pressure.iterations)
            .max()
            .unwrap();
        let n = sim.particles.len();
        let reversed: Vec<u32> = (0..n as u32).rev().collect();
        sim.particles.reorder(&reversed);
        let st = sim.advance().unwrap().pressure;
        let cap = KEPT_TRY_FACTOR * (fresh + ITERATION_RISE);
        assert!(st.converged);
        // The kept try did not serve (so a rebuild happened) ...
        assert!(
            st.iterations > fresh + ITERATION_RISE,
            "{} vs {fresh}",
            st.iterations
        );
        // ... and cost at most the cap: the fresh solve's own jitter is ITERATION_RISE.
        assert!(
            st.iterations <= cap + fresh + ITERATION_RISE,
            "{} iterations, cap {cap}, fresh {fresh}",
            st.iterations
        );
    }
}
