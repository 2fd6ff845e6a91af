//! What went wrong in a diverged run: the stage of the failing step, the particle it
//! points at and what to try ([`diagnose`]), as `summary.json` records it ([`Failure`]).

use crate::particles::{Kind, Particles};
use crate::scheme::time_step::Criterion;
use crate::scheme::{Simulation, StepError};
use serde::{Deserialize, Serialize};

/// The particle a failure points at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticleReport {
    /// Why this one: `non-finite value`, `left the domain` or `fastest fluid particle`.
    pub role: String,
    /// Stable particle id (its point index in the frames).
    pub id: u32,
    /// `Fluid`, `Wall`, `WallDummy`, ...
    pub kind: String,
    pub x: f64,
    pub y: f64,
    /// |u| in the failing state (`null` when not finite).
    pub speed: f64,
}

/// What went wrong in a diverged run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    /// The step that failed (completed steps + 1).
    pub step: usize,
    /// Simulated time at the start of the failing step.
    pub t: f64,
    /// Stage of the step: `predictor`, `viscous-u`, `pressure`, `position`, `time step`, ...
    pub stage: String,
    /// The step error as text.
    pub error: String,
    /// The worst particle, where the error names one; else the fastest fluid particle.
    pub particle: Option<ParticleReport>,
    /// What to try.
    pub suggestion: String,
}

/// What to try after a step failed (`fixed_dt`: the case sets `time.dt`, so that is
/// the knob rather than `time.cfl`).
fn hint(error: &StepError, fixed_dt: bool) -> String {
    let h = hint_cfl(error);
    if fixed_dt {
        h.replace("time.cfl (or time.dt)", "time.dt")
            .replace("time.cfl", "time.dt")
    } else {
        h.to_string()
    }
}

fn hint_cfl(error: &StepError) -> &'static str {
    match error {
        StepError::NotFinite { .. } => {
            "try a smaller time.cfl (or time.dt) or a finer resolution.dx"
        }
        StepError::SolverFailed { .. } => {
            "try a smaller time.cfl or a finer resolution.dx, or raise solver.max_iterations"
        }
        StepError::Preconditioner { .. } => {
            "try a smaller time.cfl or a finer resolution.dx, or solver.preconditioner = \"jacobi\""
        }
        StepError::Escaped { .. } => {
            "check that walls enclose the fluid (domain sides) and try a smaller time.cfl"
        }
        StepError::TimeStepCollapsed {
            bound: Criterion::Shifting,
            ..
        } => {
            "two particles nearly coincide (fluid driven into a wall or into other fluid): \
             a smaller time.cfl does not help here"
        }
        StepError::TimeStepCollapsed { .. } => {
            "the flow is blowing up: try a smaller time.cfl or a finer resolution.dx"
        }
    }
}

/// The stage of the step in which `error` arose.
fn stage(error: &StepError) -> &'static str {
    match error {
        StepError::NotFinite { stage, .. }
        | StepError::SolverFailed { stage, .. }
        | StepError::Preconditioner { stage, .. } => stage,
        StepError::Escaped { .. } => "position",
        StepError::TimeStepCollapsed { .. } => "time step",
    }
}

/// Index of the particle with stable id `id`.
fn index_of(p: &Particles, id: usize) -> Option<usize> {
    p.id.iter().position(|&k| k as usize == id)
}

fn speed(p: &Particles, i: usize) -> f64 {
    (p.u[i] * p.u[i] + p.v[i] * p.v[i]).sqrt()
}

/// The diagnosis of a failed step: its stage, the worst particle and what to try.
pub(super) fn diagnose(sim: &Simulation, error: &StepError, step: usize, t: f64) -> Failure {
    let p = &sim.particles;
    let named = |role: &str, id: usize, x: f64, y: f64, kind: Option<Kind>| {
        let i = index_of(p, id);
        let kind = kind.or_else(|| i.map(|i| p.kind[i]));
        ParticleReport {
            role: role.into(),
            id: id as u32,
            kind: kind.map_or_else(|| "unknown".into(), |k| format!("{k:?}")),
            x,
            y,
            speed: i.map_or(f64::NAN, |i| speed(p, i)),
        }
    };
    let particle = match *error {
        StepError::NotFinite {
            particle,
            x,
            y,
            kind,
            ..
        } => Some(named("non-finite value", particle, x, y, Some(kind))),
        StepError::Escaped { particle, x, y, .. } => {
            Some(named("left the domain", particle, x, y, Some(Kind::Fluid)))
        }
        _ => (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid && speed(p, i).is_finite())
            .max_by(|&a, &b| speed(p, a).total_cmp(&speed(p, b)))
            .map(|i| ParticleReport {
                role: "fastest fluid particle".into(),
                id: p.id[i],
                kind: format!("{:?}", p.kind[i]),
                x: p.x[i],
                y: p.y[i],
                speed: speed(p, i),
            }),
    };
    Failure {
        step,
        t,
        stage: stage(error).into(),
        error: error.to_string(),
        particle,
        suggestion: hint(error, sim.case.time.dt.is_some()),
    }
}
