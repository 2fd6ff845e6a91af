//! The linear solves of a step: which preconditioner each system gets, its storage
//! (rebuilt in place every step), and BiCGStab with the failure as a [`StepError`].

use super::StepError;
use crate::config::Preconditioner as PrecondKind;
use crate::linalg::{
    bicgstab, Amg, AmgOptions, BicgstabWorkspace, CsrMatrix, Ilu0, Jacobi, LinalgError,
    Preconditioner, SolveStats, SolverOptions,
};

/// The two matrices of a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum System {
    /// (I - dt nu lap), eq. (10): diagonally dominant.
    Viscous,
    /// -lap, eq. (11): Poisson-like.
    Pressure,
}

impl System {
    pub fn name(self) -> &'static str {
        match self {
            System::Viscous => "viscous",
            System::Pressure => "pressure",
        }
    }
}

/// One solve of a step (its name in errors and logs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solve {
    ViscousU,
    ViscousV,
    Pressure,
}

impl Solve {
    pub fn name(self) -> &'static str {
        match self {
            Solve::ViscousU => "viscous-u",
            Solve::ViscousV => "viscous-v",
            Solve::Pressure => "pressure",
        }
    }
}

/// A built preconditioner of one of the kinds a case can ask for.
#[derive(Debug)]
enum Built {
    Jacobi(Jacobi),
    Ilu0(Ilu0),
    /// Boxed: the hierarchy keeps its set-up storage inline.
    Amg(Box<Amg>),
}

/// The preconditioner of one system, kept between steps so that its storage is reused.
#[derive(Debug, Default)]
pub struct PreconditionerSlot {
    built: Option<Built>,
}

impl PreconditionerSlot {
    /// Build the preconditioner of `system` for `a`: AMG pays off on the Poisson-like
    /// pressure matrix; the viscous matrix is diagonally dominant and converges in a
    /// couple of ILU(0) iterations. Each kind rebuilds into the storage of the last one.
    pub fn rebuild(
        &mut self,
        a: &CsrMatrix,
        pk: PrecondKind,
        system: System,
    ) -> Result<&dyn Preconditioner, StepError> {
        let err = |e: LinalgError| StepError::Preconditioner {
            stage: system.name(),
            message: e.to_string(),
        };
        match (pk, system, &mut self.built) {
            (PrecondKind::Amg, System::Pressure, Some(Built::Amg(m))) => {
                m.rebuild(a).map_err(err)?
            }
            (PrecondKind::Amg, System::Pressure, slot) => {
                let m = Amg::new(a, &AmgOptions::default()).map_err(err)?;
                *slot = Some(Built::Amg(Box::new(m)));
            }
            (PrecondKind::Amg | PrecondKind::Ilu0, _, Some(Built::Ilu0(f))) => {
                f.refactor(a).map_err(err)?
            }
            (PrecondKind::Amg | PrecondKind::Ilu0, _, slot) => {
                *slot = Some(Built::Ilu0(Ilu0::new(a).map_err(err)?));
            }
            (PrecondKind::Jacobi, _, Some(Built::Jacobi(j))) => j.update(a),
            (PrecondKind::Jacobi, _, slot) => *slot = Some(Built::Jacobi(Jacobi::new(a))),
        }
        Ok(match self.built.as_ref().expect("built above") {
            Built::Jacobi(j) => j,
            Built::Ilu0(f) => f,
            Built::Amg(m) => m.as_ref(),
        })
    }
}

/// A matrix and what solving with it needs, for [`solve`].
pub struct LinearSolve<'a> {
    pub a: &'a CsrMatrix,
    pub pc: &'a dyn Preconditioner,
    pub opts: &'a SolverOptions,
    pub which: Solve,
}

/// BiCGStab from the guess in `x`; not converging is a [`StepError::SolverFailed`].
pub fn solve(
    ls: &LinearSolve<'_>,
    b: &[f64],
    x: &mut [f64],
    ws: &mut BicgstabWorkspace,
) -> Result<SolveStats, StepError> {
    let st = bicgstab(ls.a, b, x, ls.pc, ls.opts, ws);
    if !st.converged {
        return Err(StepError::SolverFailed {
            stage: ls.which.name(),
            iterations: st.iterations,
            residual: st.relative_residual,
        });
    }
    Ok(st)
}
