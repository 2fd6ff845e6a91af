//! Step 2 of section 2.5: the implicit viscous predictor, eq. (10).

use super::assemble::{assemble_into, Assembly};
use super::backend::StepContext;
use super::boundary;
use super::solve::{solve, Choice, LinearSolve, PreconditionerSlot, Solve, System};
use super::StepError;
use crate::linalg::{BicgstabWorkspace, CsrMatrix, Preconditioner, SolveStats, SolverOptions};
use crate::neighbours::NeighbourLists;
use crate::operators::{self, Geometry};
use crate::particles::{Kind, Particles};
use rayon::prelude::*;

/// Storage of the viscous system, reused every step.
#[derive(Debug, Default)]
pub struct ViscousWork {
    pub a: CsrMatrix,
    pub assembly: Assembly,
    pub pc: PreconditionerSlot,
    /// The solver of the GPU backend, where the solves run on the device.
    pub device: Option<std::sync::Arc<dyn super::solve::SparseSolver>>,
}

/// The vectors the predictor reads and writes: one right-hand side, solution and
/// solver workspace per velocity component, so that the two solves run side by side.
pub struct PredictorVectors<'a> {
    /// grad p^n (explicit in eq. 10).
    pub gpx: &'a [f64],
    pub gpy: &'a [f64],
    pub rhs: [&'a mut [f64]; 2],
    pub sol: [&'a mut [f64]; 2],
    pub ws: [&'a mut BicgstabWorkspace; 2],
}

/// Eq. (10): (I - dt nu lap) u* = u^n + dt (-grad p^n + g), for fluid particles (in the
/// velocity-Verlet step, `[time] integrator`: (I - dt/2 nu lap) u* = u^n + dt/2 a^n +
/// dt/2 (-grad p^n + g), the other half of the impulse being the particle's
/// start-of-step acceleration a^n), with
/// the case's Laplacian (`[operators] laplacian`) and no-slip walls through the Morris extrapolation
/// (`boundary::no_slip_beta`). Non-fluid rows are identities (walls at rest).
pub fn predictor(
    p: &mut Particles,
    lists: &NeighbourLists,
    geo: &Geometry,
    ctx: &StepContext<'_>,
    work: &mut ViscousWork,
    vecs: PredictorVectors<'_>,
) -> Result<[SolveStats; 2], StepError> {
    // The implicit part acts over dt, or dt/2 in the velocity-Verlet step, whose other
    // half of the impulse is the start-of-step acceleration a^n (explicit).
    let (pr, dt) = (ctx.params, ctx.implicit_dt());
    let half_step = 0.5 * ctx.dt;
    let PredictorVectors {
        gpx,
        gpy,
        rhs,
        sol,
        ws,
    } = vecs;
    let n = p.len();
    let pp: &Particles = p;
    let row = |i: usize, e: &mut Vec<(u32, f64)>| {
        if pp.kind[i] != Kind::Fluid {
            e.push((i as u32, 1.0));
            return;
        }
        let k = dt * pr.nu * operators::laplacian_scale(geo, i);
        let mut diag = 1.0;
        let frame = boundary::WallFrame::nearest(pp, lists.of(i));
        let floor = 0.25 * pr.spacing(pp.h[i]);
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
                    diag += k * c * boundary::no_slip_beta(pp, frame.as_ref(), j, q.dx, q.dy, floor)
                }
                // Inlet and outlet particles: known velocity, moved to the right-hand side.
                Kind::InletBoundary | Kind::InletDummy | Kind::Outlet => diag += k * c,
            }
        }
        e.push((i as u32, diag));
    };
    assemble_into(n, row, &mut work.a, &mut work.assembly);
    let a = &work.a;
    // One factorisation serves both components: it is the same matrix. It is kept
    // across steps while it converges well (`PreconditionerSlot::prepare`).
    let opts = ctx.solver_options();
    let dev = work.device.as_deref();
    let pp: &Particles = p;
    // The two components are independent solves with the same matrix and
    // preconditioner: side by side, each on its own workspace (the ILU(0) triangular
    // solves are sequential, so one component alone leaves a core idle there).
    let component = |pc: &dyn Preconditioner,
                     opts: &SolverOptions,
                     c: usize,
                     rhs: &mut [f64],
                     sol: &mut [f64],
                     ws: &mut BicgstabWorkspace| {
        let (f, gp, g, acc, which) = if c == 0 {
            (&pp.u, gpx, pr.gx, &pp.ax, Solve::ViscousU)
        } else {
            (&pp.v, gpy, pr.gy, &pp.ay, Solve::ViscousV)
        };
        rhs.par_iter_mut().enumerate().for_each(|(i, r)| {
            *r = if pp.kind[i] == Kind::Fluid {
                let k = dt * pr.nu * operators::laplacian_scale(geo, i);
                let known: f64 = lists
                    .of(i)
                    .iter()
                    .filter(|q| known_velocity(pp.kind[q.j as usize]))
                    .map(|q| k * operators::laplacian_coeff(geo, i, q, &pp.vol) * f[q.j as usize])
                    .sum();
                let start = if ctx.verlet {
                    f[i] + half_step * acc[i]
                } else {
                    f[i]
                };
                start + dt * (-gp[i] + g) + known
            } else {
                f[i]
            };
        });
        sol.copy_from_slice(f);
        let ls = LinearSolve {
            a,
            pc,
            opts,
            which,
            device: dev,
        };
        solve(&ls, rhs, sol, ws)
    };
    let [ru, rv] = rhs;
    let [xu, xv] = sol;
    let [wu, wv] = ws;
    let mut both = |pc: &dyn Preconditioner, opts: &SolverOptions| {
        let (su, sv) = if dev.is_some() {
            // One device queue: the two solves one after the other.
            (
                component(pc, opts, 0, &mut *ru, &mut *xu, &mut *wu),
                component(pc, opts, 1, &mut *rv, &mut *xv, &mut *wv),
            )
        } else {
            rayon::join(
                || component(pc, opts, 0, &mut *ru, &mut *xu, &mut *wu),
                || component(pc, opts, 1, &mut *rv, &mut *xv, &mut *wv),
            )
        };
        Ok::<_, StepError>([su?, sv?])
    };
    let pk = Choice::from(&ctx.case.solver);
    work.pc.prepare(a, pk, System::Viscous)?;
    let kept_opts = SolverOptions {
        max_iterations: work.pc.iteration_cap(opts.max_iterations),
        ..opts
    };
    let first_try = both(work.pc.current(), &kept_opts);
    let stats = match first_try {
        // A kept preconditioner that no longer serves is rebuilt, never a failure.
        Err(StepError::SolverFailed { .. }) if !work.pc.is_fresh() => {
            both(work.pc.rebuild(a, pk, System::Viscous)?, &opts)?
        }
        other => other?,
    };
    for i in 0..n {
        if p.kind[i] == Kind::Fluid {
            p.u[i] = xu[i];
            p.v[i] = xv[i];
        }
    }
    work.pc.record(stats[0].iterations.max(stats[1].iterations));
    Ok(stats)
}

/// Inlet and outlet particles carry a prescribed or interpolated velocity.
#[inline]
fn known_velocity(k: Kind) -> bool {
    matches!(k, Kind::InletBoundary | Kind::InletDummy | Kind::Outlet)
}
