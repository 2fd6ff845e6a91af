//! The linear solves of a step: which preconditioner each system gets, its storage
//! (rebuilt in place, and kept across steps while it converges well), and BiCGStab with the failure as a [`StepError`].

use super::StepError;
use crate::config::{Method, Preconditioner as PrecondKind, Solver};
use crate::linalg::{
    bicgstab, Amg, AmgOptions, BicgstabWorkspace, CsrMatrix, DirectLu, Ilu0, Jacobi, LinalgError,
    Preconditioner, SolveStats, SolverOptions,
};

/// What a case asks of the solves (`[solver] method` and `preconditioner`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Choice {
    pub method: Method,
    /// The preconditioner of an iterative solve.
    pub preconditioner: PrecondKind,
}

impl From<&Solver> for Choice {
    fn from(s: &Solver) -> Self {
        Choice {
            method: s.method,
            preconditioner: s.preconditioner,
        }
    }
}
use serde::{Deserialize, Serialize};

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
    /// `method = "direct"`: the exact inverse, factorised anew for each matrix.
    Direct(DirectLu),
}

/// The preconditioner of one system, kept between steps: its storage is reused, and
/// the preconditioner itself serves the next steps' matrices while it still converges
/// well. The particles move little per step, so the matrix of a few steps ago is a good
/// preconditioner of today's; a fixed rebuild interval would either rebuild too often or
/// too late, so the trigger is the iteration count: [`PreconditionerSlot::record`].
#[derive(Debug, Default)]
pub struct PreconditionerSlot {
    built: Option<Built>,
    kept: Kept,
    /// Built by the last `prepare` or `rebuild` (not kept from an earlier matrix).
    fresh: bool,
}

/// What decides the next rebuild, and what a checkpoint carries of a slot: the matrix the
/// preconditioner was built from, so that a resumed run builds the very same one
/// ([`PreconditionerSlot::restore`]) and goes on bit for bit.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Kept {
    /// The matrix of the last build (`None`: nothing built yet).
    pub matrix: Option<CsrMatrix>,
    /// Iterations of the first solve after the last build.
    pub baseline: Option<usize>,
    /// Rebuild before the next solve.
    pub stale: bool,
}

/// A kept preconditioner is rebuilt once a solve takes more than this many iterations
/// above the first solve after its build. One: the bound on the mean rise, and
/// the smallest rise that is not the +-1 jitter of BiCGStab's half-iteration exit.
pub const ITERATION_RISE: usize = 1;

/// A solve with a kept preconditioner stops after this many times the iterations a
/// fresh one took (its baseline, plus [`ITERATION_RISE`]); the preconditioner is then
/// rebuilt and the solve repeated. By then the kept try has cost as much as a fresh
/// solve and at least the set-up it saves (an AMG set-up costs a few iterations), and a
/// preconditioner built from a matrix whose free-surface and wall rows have changed
/// may not converge at all: without the cap it ran to `max_iterations` first (the dam
/// break at dx = 0.02 after the impact on the far wall: 2000 wasted iterations in one
/// step of 4, each step 100 to 300 times its usual cost).
pub const KEPT_TRY_FACTOR: usize = 2;

/// The kept preconditioners of a step's two systems (checkpointed with the particles).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SolverState {
    pub viscous: Kept,
    pub pressure: Kept,
}

impl PreconditionerSlot {
    /// The preconditioner for `a`: the kept one, unless it is stale, missing or of
    /// another size, in which case it is rebuilt from `a` first. A direct solve's
    /// factorisation is always of `a`.
    pub fn prepare(
        &mut self,
        a: &CsrMatrix,
        pk: Choice,
        system: System,
    ) -> Result<&dyn Preconditioner, StepError> {
        let fits = self.kept.matrix.as_ref().is_some_and(|m| m.n == a.n);
        let direct = pk.method == Method::Direct;
        if direct || self.built.is_none() || self.kept.stale || !fits {
            self.rebuild(a, pk, system)?;
        } else {
            self.fresh = false;
        }
        Ok(self.get())
    }

    /// Account a solve with the kept preconditioner: the first after a build sets the
    /// baseline; one more than [`ITERATION_RISE`] above it makes the next step rebuild.
    pub fn record(&mut self, iterations: usize) {
        if matches!(self.built, Some(Built::Direct(_))) {
            return; // factorised for each matrix: nothing to keep track of
        }
        match self.kept.baseline {
            None => self.kept.baseline = Some(iterations),
            Some(b) if iterations > b + ITERATION_RISE => self.kept.stale = true,
            Some(_) => {}
        }
    }

    /// The iteration limit of a solve with the preconditioner that the last `prepare`
    /// returned: `max_iterations` for a fresh one, at most [`KEPT_TRY_FACTOR`] times
    /// (baseline + [`ITERATION_RISE`]) for a kept one.
    pub fn iteration_cap(&self, max_iterations: usize) -> usize {
        match (self.fresh, self.kept.baseline) {
            (false, Some(b)) => max_iterations.min(KEPT_TRY_FACTOR * (b + ITERATION_RISE)),
            _ => max_iterations,
        }
    }

    /// Was the preconditioner that the last `prepare` returned built for its matrix?
    /// A kept one that fails to converge is rebuilt and the solve repeated.
    pub fn is_fresh(&self) -> bool {
        self.fresh
    }

    /// Rebuild before the next solve (the particles were reordered, or the matrix was
    /// changed for one solve only).
    pub fn invalidate(&mut self) {
        self.kept.stale = true;
    }

    /// The state a checkpoint stores.
    pub fn kept(&self) -> &Kept {
        &self.kept
    }

    /// Take a checkpoint's state: rebuild from its matrix unless it was stale anyway.
    pub fn restore(&mut self, kept: &Kept, pk: Choice, system: System) -> Result<(), StepError> {
        self.built = None;
        self.kept = kept.clone();
        self.fresh = false;
        if let (Some(m), false) = (kept.matrix.as_ref(), kept.stale) {
            self.build(m, pk, system)?;
        }
        Ok(())
    }

    /// Build the preconditioner of `system` for `a` now, whatever the kept state. AMG
    /// pays off on the Poisson-like pressure matrix; the viscous matrix is diagonally
    /// dominant and converges in a couple of ILU(0) iterations. Each kind rebuilds into
    /// the storage of the last one.
    pub fn rebuild(
        &mut self,
        a: &CsrMatrix,
        pk: Choice,
        system: System,
    ) -> Result<&dyn Preconditioner, StepError> {
        self.build(a, pk, system)?;
        if pk.method == Method::Direct {
            // Factorised for this matrix only: nothing is kept for later steps, and a
            // checkpoint carries nothing.
            self.kept = Kept::default();
        } else {
            match &mut self.kept.matrix {
                Some(m) => m.copy_from(a),
                slot => *slot = Some(a.clone()),
            }
            self.kept.baseline = None;
            self.kept.stale = false;
        }
        self.fresh = true;
        Ok(self.get())
    }

    fn build(&mut self, a: &CsrMatrix, pk: Choice, system: System) -> Result<(), StepError> {
        let err = |e: LinalgError| StepError::Preconditioner {
            stage: system.name(),
            message: e.to_string(),
        };
        if pk.method == Method::Direct {
            self.built = Some(Built::Direct(DirectLu::new(a).map_err(err)?));
            return Ok(());
        }
        match (pk.preconditioner, system, &mut self.built) {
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
        Ok(())
    }

    /// The preconditioner that the last `prepare` or `rebuild` returned.
    pub fn current(&self) -> &dyn Preconditioner {
        self.get()
    }

    fn get(&self) -> &dyn Preconditioner {
        match self.built.as_ref().expect("built before use") {
            Built::Jacobi(j) => j,
            Built::Ilu0(f) => f,
            Built::Amg(m) => m.as_ref(),
            Built::Direct(lu) => lu,
        }
    }
}

/// A matrix and what solving with it needs, for [`solve`].
pub struct LinearSolve<'a> {
    pub a: &'a CsrMatrix,
    pub pc: &'a dyn Preconditioner,
    pub opts: &'a SolverOptions,
    pub which: Solve,
    /// Where the solve runs when not on the host (the GPU backend's device solver);
    /// `None`: [`bicgstab`] here.
    pub device: Option<&'a dyn SparseSolver>,
}

/// A solver of the step's sparse systems off the host: the GPU backend
/// (`crate::gpu::solver::DeviceSolver`) puts one into the CPU stages' work
/// ([`super::predictor::ViscousWork::device`], [`super::pressure::PressureWork::device`]),
/// so that the assembly, the kept-preconditioner policy, the contact passes and the
/// pinned row's closure stay one code path while every BiCGStab of the step runs on
/// the device. It solves `ls.a x = b` from the guess in `x` to `ls.opts`, with a device
/// form of `ls.pc` ([`Preconditioner::kind`]), and returns the statistics as
/// [`bicgstab`] does (not converging is not an error here: [`solve`] makes it one).
pub trait SparseSolver: Send + Sync {
    fn solve(
        &self,
        ls: &LinearSolve<'_>,
        b: &[f64],
        x: &mut [f64],
    ) -> Result<SolveStats, StepError>;
}

/// The work structs that hold a solver derive `Debug`.
impl std::fmt::Debug for dyn SparseSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("device sparse solver")
    }
}

/// BiCGStab from the guess in `x` (on the host, or on `ls.device`); not converging is
/// a [`StepError::SolverFailed`].
pub fn solve(
    ls: &LinearSolve<'_>,
    b: &[f64],
    x: &mut [f64],
    ws: &mut BicgstabWorkspace,
) -> Result<SolveStats, StepError> {
    let st = match ls.device {
        Some(d) => d.solve(ls, b, x)?,
        None => bicgstab(ls.a, b, x, ls.pc, ls.opts, ws),
    };
    if !st.converged {
        return Err(StepError::SolverFailed {
            stage: ls.which.name(),
            iterations: st.iterations,
            residual: st.relative_residual,
        });
    }
    Ok(st)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::test_util::poisson_2d;
    use crate::linalg::PreconditionerWorkspace;

    fn it(preconditioner: PrecondKind) -> Choice {
        Choice {
            method: Method::Iterative,
            preconditioner,
        }
    }

    fn scaled(a: &CsrMatrix, k: f64) -> CsrMatrix {
        let mut b = a.clone();
        b.values.iter_mut().for_each(|v| *v *= k);
        b
    }

    fn applied(pc: &dyn Preconditioner, n: usize) -> Vec<u64> {
        let r: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut z = vec![0.0; n];
        pc.apply(&r, &mut z, &mut PreconditionerWorkspace::default());
        z.iter().map(|v| v.to_bits()).collect()
    }

    /// Checks: the kept preconditioner serves later matrices until a solve takes more
    /// than ITERATION_RISE iterations above the first after its build; then (and after
    /// `invalidate`, or for a matrix of another size) `prepare` rebuilds from the matrix
    /// it is given, and the kept matrix is that one.
    #[test]
    fn kept_until_the_iterations_rise() {
        let (a, b) = (poisson_2d(12, 12), scaled(&poisson_2d(12, 12), 1.5));
        let mut slot = PreconditionerSlot::default();
        let pk = it(PrecondKind::Amg);
        slot.prepare(&a, pk, System::Pressure).unwrap();
        assert_eq!(slot.kept().matrix.as_ref(), Some(&a));
        slot.record(6);
        slot.record(6 + ITERATION_RISE);
        slot.prepare(&b, pk, System::Pressure).unwrap();
        assert_eq!(
            slot.kept().matrix.as_ref(),
            Some(&a),
            "a rise of one is kept"
        );
        assert_eq!(
            slot.iteration_cap(2000),
            KEPT_TRY_FACTOR * (6 + ITERATION_RISE)
        );
        assert_eq!(slot.iteration_cap(5), 5, "never above max_iterations");
        slot.record(7 + ITERATION_RISE);
        assert!(slot.kept().stale);
        slot.prepare(&b, pk, System::Pressure).unwrap();
        assert_eq!(
            slot.kept().matrix.as_ref(),
            Some(&b),
            "a rise of two rebuilds"
        );
        assert_eq!(slot.kept().baseline, None);
        assert_eq!(slot.iteration_cap(2000), 2000, "a fresh one has no cap");
        slot.record(5);
        slot.invalidate();
        slot.prepare(&a, pk, System::Pressure).unwrap();
        assert_eq!(slot.kept().matrix.as_ref(), Some(&a), "invalidate rebuilds");
        let c = poisson_2d(10, 12);
        slot.record(5);
        slot.prepare(&c, pk, System::Pressure).unwrap();
        assert_eq!(
            slot.kept().matrix.as_ref(),
            Some(&c),
            "another size rebuilds"
        );
    }

    /// Checks: a slot restored from a checkpoint's `Kept` applies bit for bit as the
    /// slot that wrote it, for every kind, so a resumed run goes on unchanged; a stale
    /// state builds nothing (the next `prepare` rebuilds anyway).
    #[test]
    fn restored_slot_applies_as_the_original() {
        let a = poisson_2d(15, 9);
        let later = scaled(&a, 0.5);
        for (pk, system) in [
            (PrecondKind::Amg, System::Pressure),
            (PrecondKind::Amg, System::Viscous),
            (PrecondKind::Jacobi, System::Pressure),
        ] {
            let pk = it(pk);
            let mut slot = PreconditionerSlot::default();
            slot.prepare(&a, pk, system).unwrap();
            slot.record(4);
            let kept = slot.kept().clone();
            let original = applied(slot.prepare(&later, pk, system).unwrap(), a.n);
            let mut back = PreconditionerSlot::default();
            back.restore(&kept, pk, system).unwrap();
            let restored = applied(back.prepare(&later, pk, system).unwrap(), a.n);
            assert_eq!(original, restored, "{pk:?} {system:?}");
            assert_eq!(back.kept(), &kept);
        }
        let stale = Kept {
            stale: true,
            ..Kept::default()
        };
        let mut slot = PreconditionerSlot::default();
        slot.restore(&stale, it(PrecondKind::Amg), System::Pressure)
            .unwrap();
        assert!(slot.built.is_none());
    }

    /// Checks: with `method = "direct"` every prepare factorises the matrix it is given
    /// (a kept factorisation of an earlier matrix would not be exact), the application is
    /// A^{-1} to round-off (bound as in `linalg::direct`), and nothing is kept for a
    /// checkpoint.
    #[test]
    fn direct_factorises_every_matrix_and_keeps_nothing() {
        let (a, b) = (poisson_2d(12, 12), scaled(&poisson_2d(12, 12), 1.5));
        let pk = Choice {
            method: Method::Direct,
            preconditioner: PrecondKind::Amg,
        };
        let mut slot = PreconditionerSlot::default();
        for m in [&a, &b] {
            let x: Vec<f64> = (0..m.n).map(|i| (i as f64 * 0.37).sin()).collect();
            let mut rhs = vec![0.0; m.n];
            m.spmv(&x, &mut rhs);
            let mut z = vec![0.0; m.n];
            slot.prepare(m, pk, System::Pressure).unwrap().apply(
                &rhs,
                &mut z,
                &mut PreconditionerWorkspace::default(),
            );
            let err = z
                .iter()
                .zip(&x)
                .fold(0.0, |e: f64, (u, v)| e.max((u - v).abs()));
            assert!(err < 1e-12, "error {err}");
            slot.record(1);
            assert_eq!(slot.kept(), &Kept::default());
        }
    }
}
