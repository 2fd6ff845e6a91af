//! Running a case end to end: the time loop and everything it writes.
//!
//! [`run_case`] fills one output directory; [`resume_run`] continues a run stopped in one
//! (killed, interrupted, diverged or finished with a later `time.t_end` since) from its
//! newest good checkpoint, so that the outputs end up bit-for-bit those of a run that
//! never stopped (same build and thread count), wall-clock fields aside:
//!
//! * `case.resolved.toml` — the case with every default filled in
//!   ([`config::resolved_toml`]); `isph run` accepts it as a case file, and a resumed run
//!   reads its case from it.
//! * `steps.csv` — one row per time step ([`STEPS_COLUMNS`]), appended as the run goes.
//!   No wall-clock values, so it is the same however often the run was stopped.
//! * `forces.csv` — only when the case has bodies: one row per time step with the force
//!   coefficients at the end of the step ([`forces_columns`]): `t, cd, cl, cd_p, cd_v,
//!   cl_p, cl_v` of the first `[[body]]`, then the same six for each further body with the
//!   suffix `_k`, k its 0-based place among the `[[body]]` tables (`cd_1, cl_1, ...` for
//!   the second). Appended and cut back on resume like `steps.csv`.
//! * `timings.csv` — wall-clock seconds of each stage of each step ([`TIMINGS_COLUMNS`]).
//! * `frames/NNNNNN.vtu` and `frames.pvd` — particle frames for ParaView at t = 0, every
//!   `output.frame_interval` of simulated time, and at the end (also when a step fails:
//!   the failing state). Particles are written in `id` order, so point k is the same
//!   particle in every frame even though the store is reordered during the run.
//! * `checkpoints/step-NNNNNNNN.ckpt` — [`checkpoint`] files: at the start, every
//!   `checkpoint.every_steps` steps and `checkpoint.every_minutes` of wall-clock time,
//!   when interrupted and at the end; the newest `checkpoint.keep` are kept.
//! * `picture.png` — the final state, fluid particles coloured by speed.
//! * `summary.json` — [`RunSummary`], written last (status `finished`, `diverged` or
//!   `interrupted`, and why). With bodies it also holds the first body's force statistics
//!   (read back from `forces.csv`, so a resumed run gives the same numbers), its wake
//!   length and separation angle in the final state, and the blockage ratio.
//!
//! Every file except the CSV logs (append-only, one write per row) is written atomically,
//! so a killed run never leaves a half-written one. A resumed run cuts the CSV logs and
//! the frame list back to the checkpoint and appends from there.
//!
//! Messages and the progress bar: [`progress`].

pub mod progress;

use crate::analysis;
use crate::checkpoint::{self, RunState};
use crate::config::{self, Case, CaseError};
use crate::diagnostics::forces::{ForceCoefficients, Surface};
use crate::diagnostics::wake;
use crate::io::{
    remove_stale_temp_files, write_atomic, write_json_atomic, write_vtu, CsvLog, PointData,
    PvdWriter,
};
use crate::neighbours::{self, CellGrid};
use crate::particles::{Kind, Particles};
use crate::scheme::open_boundary::Transfers;
use crate::scheme::{Simulation, StepError, StepStats};
use progress::Progress;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Columns of `steps.csv`, in order.
pub const STEPS_COLUMNS: [&str; 17] = [
    "step",
    "t",
    "dt",
    "particles",
    "fluid_particles",
    "free_surface",
    "viscous_u_iters",
    "viscous_u_residual",
    "viscous_v_iters",
    "viscous_v_residual",
    "pressure_iters",
    "pressure_residual",
    "max_div",
    "max_speed",
    "fluid_volume",
    "near_wall",
    "min_wall_distance",
];

/// Columns of `timings.csv`: the step, then wall-clock seconds of each stage of it
/// ([`crate::scheme::StageSeconds`]).
pub const TIMINGS_COLUMNS: [&str; 8] = [
    "step",
    "neighbours",
    "free_surface",
    "predictor",
    "pressure",
    "correction",
    "shifting",
    "total",
];

/// Columns of `forces.csv` for the first body, in order: the time, then the drag and lift
/// coefficients and their pressure and viscous parts.
pub const FORCES_COLUMNS: [&str; 7] = ["t", "cd", "cl", "cd_p", "cd_v", "cl_p", "cl_v"];

/// Columns of `forces.csv` for a case with `bodies` bodies: [`FORCES_COLUMNS`], then for
/// the body at 0-based place k >= 1 among the `[[body]]` tables the six coefficients
/// again with the suffix `_k` (`cd_1, cl_1, cd_p_1, ...`).
pub fn forces_columns(bodies: usize) -> Vec<String> {
    let mut cols: Vec<String> = FORCES_COLUMNS.iter().map(|c| c.to_string()).collect();
    for k in 1..bodies {
        cols.extend(FORCES_COLUMNS[1..].iter().map(|c| format!("{c}_{k}")));
    }
    cols
}

/// A row of `forces.csv`: time `t` and the coefficients of every body.
fn forces_row(t: f64, forces: &[(ForceCoefficients, Surface)]) -> Vec<f64> {
    let mut row = Vec::with_capacity(1 + 6 * forces.len());
    row.push(t);
    for (c, _) in forces {
        row.extend_from_slice(&[c.cd, c.cl, c.cd_p, c.cd_v, c.cl_p, c.cl_v]);
    }
    row
}

/// Files whose presence marks a directory as holding a run.
const RUN_MARKERS: [&str; 3] = ["summary.json", "steps.csv", checkpoint::DIR_NAME];

/// How to run a case.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Output directory (created if missing); for [`resume_run`] the run to continue.
    pub out: PathBuf,
    /// Overwrite the outputs of an earlier run in `out`.
    pub force: bool,
    /// No progress bar or lines (messages go through [`log`]; see [`progress`]).
    pub quiet: bool,
    /// A stop request: once it holds a non-zero value (the number of the signal that
    /// asked, e.g. 2 for SIGINT), the run writes a checkpoint after the step in progress
    /// and stops with [`RunError::Interrupted`].
    pub stop: Option<Arc<AtomicUsize>>,
    /// Sleep this long after every step (lets tests stop a tiny run mid-way).
    pub step_delay: Option<Duration>,
}

impl RunOptions {
    /// Options for a run into `out`: no force, not quiet, no stop flag, no delay.
    pub fn new(out: impl Into<PathBuf>) -> RunOptions {
        RunOptions {
            out: out.into(),
            ..RunOptions::default()
        }
    }
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    /// Reached `time.t_end` or `time.max_steps`.
    Finished,
    /// A time step failed ([`StepError`]).
    Diverged,
    /// Stopped on request (SIGINT, SIGTERM) after writing a checkpoint.
    Interrupted,
}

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

/// What a run did; written as `summary.json`.
///
/// `wall_seconds` and `steps_per_second` are the only wall-clock fields: everything else
/// is the same for a run that was stopped and resumed as for one that never stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Case name.
    pub case: String,
    pub status: RunStatus,
    /// Why the run diverged or was interrupted (step, time and cause); `null` when finished.
    pub reason: Option<String>,
    /// Details of a divergence; `null` otherwise.
    pub failure: Option<Failure>,
    /// The newest checkpoint written (relative to the output directory), from which
    /// `isph run --resume` continues.
    pub last_checkpoint: Option<String>,
    /// All particles: fluid, wall and dummy.
    pub particles: usize,
    pub fluid_particles: usize,
    /// Time steps completed.
    pub steps: usize,
    /// Simulated time reached.
    pub t_end: f64,
    /// `time.t_end` of the case.
    pub t_end_requested: f64,
    /// Wall-clock time of the whole run, set-up and output included (all segments of a
    /// resumed run).
    pub wall_seconds: f64,
    /// Steps per wall-clock second of the time loop (of the last segment).
    pub steps_per_second: f64,
    pub dx: f64,
    pub h_over_dx: f64,
    /// Frames written to `frames/`.
    pub frames: usize,
    /// Mean BiCGStab iterations of the pressure solve per step (0 without steps).
    pub mean_pressure_iterations: f64,
    /// Mean BiCGStab iterations of one viscous solve (u or v) per step.
    pub mean_viscous_iterations: f64,
    /// `max_div` of the last completed step (0 without steps).
    pub final_max_div: f64,
    /// `max_speed` of the last completed step (0 without steps).
    pub final_max_speed: f64,
    /// Time-averaged drag coefficient of the first body over the last half (by time) of
    /// the `forces.csv` record ([`analysis::force_stats`]); `null` without bodies or rows.
    #[serde(default)]
    pub mean_cd: Option<f64>,
    /// Time-averaged lift coefficient of the first body, same window.
    #[serde(default)]
    pub mean_cl: Option<f64>,
    /// Half the peak-to-peak range of the first body's Cl over the same window.
    #[serde(default)]
    pub cl_amplitude: Option<f64>,
    /// Frequency of the largest spectral peak of the first body's Cl over the same window;
    /// `null` for a steady lift (amplitude below [`analysis::STEADY`]) or too few cycles.
    #[serde(default)]
    pub lift_frequency: Option<f64>,
    /// Recirculation length L/D behind the first body in the final state, from its rear
    /// point ([`wake::wake_length`], sampled every dx/4); `null` without reversed flow, and
    /// for a diverged run (whose final state is the failing one).
    #[serde(default)]
    pub wake_length: Option<f64>,
    /// Separation angle from the front stagnation point, degrees, of the first body in the
    /// final state ([`wake::separation_angle`]); `null` without separation, and for a
    /// diverged run.
    #[serde(default)]
    pub separation_angle_deg: Option<f64>,
    /// Diameter of the first body over the domain height.
    #[serde(default)]
    pub blockage: Option<f64>,
}

/// The body quantities of [`RunSummary`] (all `None` without bodies).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct BodyMeasures {
    mean_cd: Option<f64>,
    mean_cl: Option<f64>,
    cl_amplitude: Option<f64>,
    lift_frequency: Option<f64>,
    wake_length: Option<f64>,
    separation_angle_deg: Option<f64>,
    blockage: Option<f64>,
}

/// `v` when finite.
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// Columns `t`, `cd` and `cl` (the first body) of `forces.csv`.
fn read_force_series(path: &Path) -> io::Result<[Vec<f64>; 3]> {
    let text = fs::read_to_string(path)?;
    let mut series: [Vec<f64>; 3] = Default::default();
    for (k, line) in text.lines().skip(1).enumerate() {
        let mut cells = line.split(',');
        for s in series.iter_mut() {
            let v = cells.next().and_then(|c| c.trim().parse().ok());
            let v = v.ok_or_else(|| {
                io::Error::new(
                    io::ErrorKind::InvalidData,
                    format!("row {} is malformed: {line:?}", k + 1),
                )
            })?;
            s.push(v);
        }
    }
    Ok(series)
}

/// Force statistics of the record in `forces.csv` (see [`RunSummary::mean_cd`]).
fn force_statistics(path: &Path) -> BodyMeasures {
    let [t, cd, cl] = match read_force_series(path) {
        Ok(s) => s,
        Err(e) => {
            log::warn!(
                "cannot read `{}` back for the force statistics: {e}",
                path.display()
            );
            return BodyMeasures::default();
        }
    };
    if t.is_empty() {
        return BodyMeasures::default();
    }
    let s = analysis::force_stats(&t, &cd, &cl, 0.5);
    BodyMeasures {
        mean_cd: finite(s.mean_cd),
        mean_cl: finite(s.mean_cl),
        cl_amplitude: finite(s.cl_amplitude),
        lift_frequency: s.lift_frequency.and_then(finite),
        ..BodyMeasures::default()
    }
}

/// Wake length and separation angle of the first body in the current state of `sim`.
fn final_state_measures(sim: &Simulation) -> (Option<f64>, Option<f64>) {
    let Some(crate::config::Body::Circle { centre, diameter }) = sim.case.bodies.first().cloned()
    else {
        return (None, None);
    };
    let p = &sim.particles;
    let step = 0.25 * sim.case.resolution.dx;
    // wake_length samples 10 D at `step`: it needs at least two samples.
    let wake_length = if step > 0.0 && 10.0 * diameter >= 2.0 * step {
        let grid = CellGrid::build(&p.x, &p.y, neighbours::max_support(&p.h), &sim.period);
        wake::wake_length(p, &grid, &sim.period, centre, diameter, step).and_then(finite)
    } else {
        None
    };
    let separation = sim
        .body_forces()
        .first()
        .and_then(|(_, surface)| wake::separation_angle(surface))
        .and_then(finite);
    (wake_length, separation)
}

/// Why [`run_case`] or [`resume_run`] failed.
#[derive(Debug)]
pub enum RunError {
    /// `out` already holds a run (`found` exists there) and `force` was not set.
    OutputExists { dir: PathBuf, found: &'static str },
    /// An output could not be written.
    Io { path: PathBuf, source: io::Error },
    /// The case of a resumed run (`case.resolved.toml`) is not a valid case file.
    Case(CaseError),
    /// The directory cannot be resumed: no run, no usable checkpoint, a case that does
    /// not fit the checkpoint, or outputs that do not reach the checkpoint.
    Resume { dir: PathBuf, reason: String },
    /// A time step failed. The failing state was written as the last frame and the
    /// summary (status `diverged`) to `summary.json`; the checkpoints are kept.
    Diverged {
        /// The step that failed (1-based: completed steps + 1).
        step: usize,
        /// Simulated time at the start of the failing step.
        t: f64,
        error: Box<StepError>,
        failure: Box<Failure>,
        /// Where the outputs are.
        out: PathBuf,
        /// The last good checkpoint.
        checkpoint: Option<PathBuf>,
        summary: Box<RunSummary>,
    },
    /// Stopped by a signal (or [`RunOptions::stop`]) after writing `checkpoint` and the
    /// summary (status `interrupted`).
    Interrupted {
        signal: usize,
        step: usize,
        t: f64,
        checkpoint: PathBuf,
        out: PathBuf,
        summary: Box<RunSummary>,
    },
}

impl RunError {
    /// Process exit code for the command line: 3 for a diverged run, 2 for an output
    /// directory that holds a run, a bad case or nothing to resume, 1 for I/O failures,
    /// 128 + the signal for an interrupted run (130 for SIGINT, 143 for SIGTERM).
    pub fn exit_code(&self) -> u8 {
        match self {
            RunError::OutputExists { .. } | RunError::Case(_) | RunError::Resume { .. } => 2,
            RunError::Io { .. } => 1,
            RunError::Diverged { .. } => 3,
            RunError::Interrupted { signal, .. } => 128u8.saturating_add((*signal).min(127) as u8),
        }
    }
}

/// `SIGINT`, `SIGTERM`, or `signal N`.
pub fn signal_name(signal: usize) -> String {
    match signal {
        2 => "SIGINT".into(),
        15 => "SIGTERM".into(),
        1 => "SIGHUP".into(),
        n => format!("signal {n}"),
    }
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
fn diagnose(sim: &Simulation, error: &StepError, step: usize, t: f64) -> Failure {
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

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunError::OutputExists { dir, found } => write!(
                f,
                "output directory `{}` already holds a run ({found} exists); \
                 choose another directory with --out, pass --force to overwrite it, \
                 or --resume {} to continue it",
                dir.display(),
                dir.display()
            ),
            RunError::Io { path, source } => {
                write!(f, "cannot write `{}`: {source}", path.display())
            }
            RunError::Case(e) => write!(f, "{e}"),
            RunError::Resume { dir, reason } => {
                write!(f, "cannot resume `{}`: {reason}", dir.display())
            }
            RunError::Diverged {
                step,
                t,
                failure,
                out,
                checkpoint,
                ..
            } => {
                write!(
                    f,
                    "the run diverged at step {step} (t = {t:.6}) in stage `{}`: {}",
                    failure.stage, failure.error
                )?;
                if let Some(p) = &failure.particle {
                    write!(
                        f,
                        "\n  {}: particle {} ({}) at ({:.6}, {:.6}), speed {:.3e}",
                        p.role, p.id, p.kind, p.x, p.y, p.speed
                    )?;
                }
                write!(
                    f,
                    "\n  hint: {}\n  the failing state is the last frame in `{}`",
                    failure.suggestion,
                    out.join("frames.pvd").display()
                )?;
                if let Some(c) = checkpoint {
                    write!(
                        f,
                        "; the last good checkpoint is `{}`: change time.* or solver.* in `{}` \
                         and continue with `isph run --resume {}`",
                        c.display(),
                        out.join("case.resolved.toml").display(),
                        out.display()
                    )?;
                }
                Ok(())
            }
            RunError::Interrupted {
                signal,
                step,
                t,
                checkpoint,
                out,
                ..
            } => write!(
                f,
                "interrupted by {} at step {step} (t = {t:.6}); checkpoint `{}` written, \
                 continue with `isph run --resume {}`",
                signal_name(*signal),
                checkpoint.display(),
                out.display()
            ),
        }
    }
}

impl std::error::Error for RunError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RunError::Io { source, .. } => Some(source),
            RunError::Diverged { error, .. } => Some(error.as_ref()),
            RunError::Case(e) => Some(e),
            _ => None,
        }
    }
}

/// Attach the path to an I/O error.
trait IoContext<T> {
    fn at(self, path: &Path) -> Result<T, RunError>;
}

impl<T> IoContext<T> for io::Result<T> {
    fn at(self, path: &Path) -> Result<T, RunError> {
        self.map_err(|source| RunError::Io {
            path: path.to_path_buf(),
            source,
        })
    }
}

fn remove_if_present(path: &Path) -> Result<(), RunError> {
    match fs::remove_file(path) {
        Err(e) if e.kind() != io::ErrorKind::NotFound => Err(e).at(path),
        _ => Ok(()),
    }
}

/// Frame number of a frame file name (`000012.vtu`, or the temp file of a killed write
/// of it, `.000012.vtu.tmp.*`).
fn frame_number(name: &str) -> Option<usize> {
    let base = match name.strip_prefix('.') {
        Some(rest) => rest.split_once(".tmp.")?.0,
        None => name,
    };
    let digits = base.strip_suffix(".vtu")?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

/// Remove the frame files (and temp files of frame writes) numbered `from` or more.
fn remove_frames_from(frames: &Path, from: usize) -> Result<(), RunError> {
    for entry in fs::read_dir(frames).at(frames)? {
        let entry = entry.at(frames)?;
        let name = entry.file_name();
        let number = frame_number(&name.to_string_lossy());
        if number.is_some_and(|k| k >= from) && entry.file_type().at(frames)?.is_file() {
            fs::remove_file(entry.path()).at(&entry.path())?;
        }
    }
    Ok(())
}

/// Refuse a directory holding a run (unless `force`), create it and `frames/`, and with
/// `force` remove the outputs an earlier run left (only files this module writes).
fn prepare_dir(out: &Path, force: bool) -> Result<(), RunError> {
    for found in RUN_MARKERS {
        if out.join(found).exists() && !force {
            return Err(RunError::OutputExists {
                dir: out.to_path_buf(),
                found,
            });
        }
    }
    let frames = out.join("frames");
    fs::create_dir_all(&frames).at(&frames)?;
    if force {
        for name in [
            "summary.json",
            "steps.csv",
            "forces.csv",
            "timings.csv",
            "frames.pvd",
            "picture.png",
            "case.resolved.toml",
        ] {
            remove_if_present(&out.join(name))?;
        }
        // Old frames (and temp files of killed frame writes): a shorter run must not
        // leave frames of a longer one behind.
        remove_frames_from(&frames, 0)?;
        // Old checkpoints: a resume must never pick up the earlier run's.
        let ck = out.join(checkpoint::DIR_NAME);
        for (_, path) in checkpoint::list(&ck).at(&ck)? {
            fs::remove_file(&path).at(&path)?;
        }
        checkpoint::remove_temp_files(&ck).at(&ck)?;
        for entry in fs::read_dir(&ck).into_iter().flatten().flatten() {
            let name = entry.file_name();
            if name.to_string_lossy().ends_with(".ckpt.corrupt") {
                fs::remove_file(entry.path()).at(&entry.path())?;
            }
        }
    }
    Ok(())
}

/// The frames written so far and the `.pvd` listing them.
struct Frames {
    dir: PathBuf,
    pvd: PvdWriter,
    count: usize,
    /// Step of the last frame written.
    last_step: Option<usize>,
}

impl Frames {
    fn new(out: &Path) -> Frames {
        Frames {
            dir: out.join("frames"),
            pvd: PvdWriter::new(out.join("frames.pvd")),
            count: 0,
            last_step: None,
        }
    }

    /// Frames of a resumed run: those listed in its checkpoint.
    fn resumed(out: &Path, entries: Vec<(f64, String)>, last_step: Option<usize>) -> Frames {
        Frames {
            dir: out.join("frames"),
            count: entries.len(),
            pvd: PvdWriter::with_entries(out.join("frames.pvd"), entries),
            last_step,
        }
    }

    /// Write the current state as the next frame and list it in the `.pvd` at time `t`.
    fn write(&mut self, sim: &Simulation, t: f64) -> Result<(), RunError> {
        let name = format!("{:06}.vtu", self.count);
        let path = self.dir.join(&name);
        write_frame(&path, &sim.particles).at(&path)?;
        // A non-finite time cannot be listed; the file is still there.
        let t = if t.is_finite() { t } else { sim.t };
        self.pvd
            .add(t, &format!("frames/{name}"))
            .at(self.pvd.path())?;
        self.count += 1;
        self.last_step = Some(sim.step);
        Ok(())
    }
}

/// Indices of the particles in `id` order.
fn id_order(p: &Particles) -> Vec<usize> {
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_unstable_by_key(|&i| p.id[i]);
    order
}

/// One VTU frame: velocity, pressure, kind, colour, id and volume, in `id` order.
fn write_frame(path: &Path, p: &Particles) -> io::Result<()> {
    let order = id_order(p);
    let pick = |f: &[f64]| -> Vec<f64> { order.iter().map(|&i| f[i]).collect() };
    let (x, y, u, v) = (pick(&p.x), pick(&p.y), pick(&p.u), pick(&p.v));
    let (pressure, colour, volume) = (pick(&p.p), pick(&p.colour), pick(&p.vol));
    let kind: Vec<i32> = order.iter().map(|&i| p.kind[i] as u8 as i32).collect();
    let id: Vec<i32> = order.iter().map(|&i| p.id[i] as i32).collect();
    write_vtu(
        path,
        &x,
        &y,
        &[
            PointData::Vector("velocity", &u, &v),
            PointData::Scalar("pressure", &pressure),
            PointData::Int("kind", &kind),
            PointData::Scalar("colour", &colour),
            PointData::Int("id", &id),
            PointData::Scalar("volume", &volume),
        ],
    )
}

/// Running totals over the steps (kept in checkpoints).
#[derive(Default)]
struct Totals {
    pressure_iters: usize,
    viscous_iters: usize,
    /// `[max_div, max_speed]` of the last completed step.
    last: Option<[f64; 2]>,
}

fn csv_row(st: &StepStats, particles: usize, fluid: usize) -> [f64; 17] {
    [
        st.step as f64,
        st.t,
        st.dt,
        particles as f64,
        fluid as f64,
        st.free_surface as f64,
        st.viscous_u.iterations as f64,
        st.viscous_u.residual,
        st.viscous_v.iterations as f64,
        st.viscous_v.residual,
        st.pressure.iterations as f64,
        st.pressure.residual,
        st.max_div,
        st.max_speed,
        st.fluid_volume,
        st.near_wall as f64,
        st.min_wall_distance,
    ]
}

fn timings_row(st: &StepStats) -> [f64; 8] {
    let s = &st.seconds;
    [
        st.step as f64,
        s.neighbours,
        s.free_surface,
        s.predictor,
        s.pressure,
        s.correction,
        s.shifting,
        s.total,
    ]
}

/// Frame k > 0 is due at t = k * interval: the time of the frame after one at `t`.
fn next_frame_after(t: f64, interval: f64) -> f64 {
    if interval > 0.0 {
        ((t + 1e-12) / interval).floor() * interval + interval
    } else {
        f64::INFINITY
    }
}

/// When to write checkpoints, and the last one written.
struct Checkpoints {
    dir: PathBuf,
    every_steps: usize,
    every: Option<Duration>,
    keep: usize,
    last_time: Instant,
    last: Option<PathBuf>,
}

impl Checkpoints {
    fn new(out: &Path, case: &Case, last: Option<PathBuf>) -> Checkpoints {
        let c = &case.checkpoint;
        Checkpoints {
            dir: out.join(checkpoint::DIR_NAME),
            every_steps: c.every_steps,
            every: (c.every_minutes > 0.0).then(|| Duration::from_secs_f64(c.every_minutes * 60.0)),
            keep: c.keep,
            last_time: Instant::now(),
            last,
        }
    }

    /// Is a checkpoint due after step `step`?
    fn due(&self, step: usize) -> bool {
        (self.every_steps > 0 && step.is_multiple_of(self.every_steps))
            || self.every.is_some_and(|d| self.last_time.elapsed() >= d)
    }
}

/// `forces.csv` (cases with bodies).
struct ForcesLog {
    path: PathBuf,
    log: CsvLog,
}

impl ForcesLog {
    /// A new `forces.csv` in `out` for a case with `bodies` bodies.
    fn create(out: &Path, bodies: usize) -> Result<ForcesLog, RunError> {
        let path = out.join("forces.csv");
        let cols = forces_columns(bodies);
        let cols: Vec<&str> = cols.iter().map(String::as_str).collect();
        let log = CsvLog::create(&path, &cols).at(&path)?;
        Ok(ForcesLog { path, log })
    }
}

/// A run in progress: the simulation and everything its outputs need.
struct Run<'a> {
    opts: &'a RunOptions,
    out: &'a Path,
    sim: Simulation,
    /// `case.resolved.toml` of the case being run, stored in checkpoints.
    case_toml: String,
    steps_csv: PathBuf,
    csv: CsvLog,
    /// `forces.csv`, when the case has bodies.
    forces: Option<ForcesLog>,
    timings_csv: PathBuf,
    timings: CsvLog,
    frames: Frames,
    next_frame: f64,
    totals: Totals,
    ckpt: Checkpoints,
    /// Wall clock of this segment (process), and seconds spent in earlier segments.
    started: Instant,
    wall_before: f64,
    /// Where this segment's time loop started.
    loop_started: Instant,
    loop_start_step: usize,
}

impl Run<'_> {
    /// The signal that asked the run to stop, if any.
    fn stop_requested(&self) -> Option<usize> {
        let s = self.opts.stop.as_ref()?.load(Ordering::SeqCst);
        (s != 0).then_some(s)
    }

    fn state(&self) -> RunState {
        let sim = &self.sim;
        RunState {
            case_toml: self.case_toml.clone(),
            step: sim.step as u64,
            t: sim.t,
            initial_dt: sim.initial_dt,
            particles: sim.particles.clone(),
            frames: self.frames.pvd.entries().to_vec(),
            frames_last_step: self.frames.last_step.map(|s| s as u64),
            next_frame: self.next_frame,
            pressure_iters: self.totals.pressure_iters as u64,
            viscous_iters: self.totals.viscous_iters as u64,
            last_step_stats: self.totals.last,
            transfers: {
                let tr = &sim.transfers;
                [tr.melted as u64, tr.to_outlet as u64, tr.recycled as u64]
            },
            wall_seconds: self.wall_before + self.started.elapsed().as_secs_f64(),
        }
    }

    /// Make the logs durable, then write a checkpoint of the current state.
    fn checkpoint(&mut self) -> Result<PathBuf, RunError> {
        self.csv.sync().at(&self.steps_csv)?;
        if let Some(f) = &self.forces {
            f.log.sync().at(&f.path)?;
        }
        self.timings.sync().at(&self.timings_csv)?;
        let state = self.state();
        let path = checkpoint::write(&self.ckpt.dir, &state, self.ckpt.keep).at(&self.ckpt.dir)?;
        log::debug!("checkpoint `{}` written", path.display());
        self.ckpt.last_time = Instant::now();
        self.ckpt.last = Some(path.clone());
        Ok(path)
    }

    fn summary(
        &self,
        status: RunStatus,
        reason: Option<String>,
        failure: Option<Failure>,
    ) -> RunSummary {
        let sim = &self.sim;
        let steps = sim.step;
        let per_step = |n: usize| {
            if steps > 0 {
                n as f64 / steps as f64
            } else {
                0.0
            }
        };
        let loop_secs = self.loop_started.elapsed().as_secs_f64();
        let loop_steps = steps.saturating_sub(self.loop_start_step);
        let last_checkpoint = self.ckpt.last.as_ref().map(|p| {
            p.strip_prefix(self.out)
                .unwrap_or(p)
                .to_string_lossy()
                .into_owned()
        });
        let body = self.body_measures(status);
        RunSummary {
            case: sim.case.name.clone(),
            status,
            reason,
            failure,
            last_checkpoint,
            particles: sim.particles.len(),
            fluid_particles: sim.particles.count(Kind::Fluid),
            steps,
            t_end: sim.t,
            t_end_requested: sim.case.time.t_end,
            wall_seconds: self.wall_before + self.started.elapsed().as_secs_f64(),
            steps_per_second: if loop_secs > 0.0 {
                loop_steps as f64 / loop_secs
            } else {
                0.0
            },
            dx: sim.case.resolution.dx,
            h_over_dx: sim.case.resolution.h_over_dx,
            frames: self.frames.count,
            mean_pressure_iterations: per_step(self.totals.pressure_iters),
            mean_viscous_iterations: per_step(self.totals.viscous_iters) / 2.0,
            final_max_div: self.totals.last.map_or(0.0, |s| s[0]),
            final_max_speed: self.totals.last.map_or(0.0, |s| s[1]),
            mean_cd: body.mean_cd,
            mean_cl: body.mean_cl,
            cl_amplitude: body.cl_amplitude,
            lift_frequency: body.lift_frequency,
            wake_length: body.wake_length,
            separation_angle_deg: body.separation_angle_deg,
            blockage: body.blockage,
        }
    }

    /// The first body's quantities for the summary: force statistics from `forces.csv`
    /// as written (the whole record, also of a resumed run), the wake length and
    /// separation angle of the current state (not for a diverged run: that state is the
    /// failing one), the blockage of the case.
    fn body_measures(&self, status: RunStatus) -> BodyMeasures {
        let sim = &self.sim;
        let (Some(forces), Some(crate::config::Body::Circle { diameter, .. })) =
            (&self.forces, sim.case.bodies.first())
        else {
            return BodyMeasures::default();
        };
        let mut m = force_statistics(&forces.path);
        if status != RunStatus::Diverged {
            (m.wake_length, m.separation_angle_deg) = final_state_measures(sim);
        }
        let height = sim.case.domain.y[1] - sim.case.domain.y[0];
        m.blockage = finite(diameter / height);
        m
    }

    fn write_summary(&self, s: &RunSummary) -> Result<(), RunError> {
        let path = self.out.join("summary.json");
        write_json_atomic(&path, s).at(&path)
    }

    /// Step until `time.t_end` or `time.max_steps`, a stop request or a failing step.
    fn time_loop(mut self) -> Result<RunSummary, RunError> {
        let t_end = self.sim.case.time.t_end;
        let max_steps = self.sim.case.time.max_steps;
        let interval = self.sim.case.output.frame_interval;
        let mut progress = Progress::new(
            self.opts.quiet,
            self.sim.case.output.log_every,
            self.sim.t,
            self.sim.step,
            t_end,
            max_steps,
        );
        self.loop_started = Instant::now();
        self.loop_start_step = self.sim.step;
        while self.sim.t < t_end - 1e-12 && (max_steps == 0 || self.sim.step < max_steps) {
            if let Some(signal) = self.stop_requested() {
                progress.finish();
                return Err(self.interrupted(signal));
            }
            let t_before = self.sim.t;
            match self.sim.advance() {
                Ok(st) => {
                    let p = &self.sim.particles;
                    let row = csv_row(&st, p.len(), p.count(Kind::Fluid));
                    self.csv.row(&row).at(&self.steps_csv)?;
                    self.timings.row(&timings_row(&st)).at(&self.timings_csv)?;
                    self.totals.pressure_iters += st.pressure.iterations;
                    self.totals.viscous_iters += st.viscous_u.iterations + st.viscous_v.iterations;
                    self.totals.last = Some([st.max_div, st.max_speed]);
                    // The forces on the bodies after the step: a row of forces.csv, and
                    // the first body's Cd and Cl for the progress display.
                    let mut first = None;
                    if let Some(f) = &mut self.forces {
                        let forces = self.sim.body_forces();
                        f.log.row(&forces_row(self.sim.t, &forces)).at(&f.path)?;
                        first = forces.first().map(|(c, _)| *c);
                    }
                    match first {
                        Some(c) => progress.step(&st, &[("Cd", c.cd), ("Cl", c.cl)]),
                        None => progress.step(&st, &[]),
                    }
                    if self.sim.t >= self.next_frame - 1e-12 {
                        self.frames.write(&self.sim, self.sim.t)?;
                        self.next_frame = next_frame_after(self.sim.t, interval);
                    }
                    if self.ckpt.due(self.sim.step) {
                        self.checkpoint()?;
                    }
                    if let Some(d) = self.opts.step_delay {
                        std::thread::sleep(d);
                    }
                }
                Err(error) => {
                    progress.finish();
                    return Err(self.diverged(error, t_before));
                }
            }
        }
        progress.finish();
        if self.frames.last_step != Some(self.sim.step) {
            self.frames.write(&self.sim, self.sim.t)?;
        }
        self.checkpoint()?;
        let picture = self.out.join("picture.png");
        write_picture(&picture, &self.sim).at(&picture)?;
        let s = self.summary(RunStatus::Finished, None, None);
        self.write_summary(&s)?;
        Ok(s)
    }

    /// Stop on request: a checkpoint of the current state, the picture and the summary.
    fn interrupted(mut self, signal: usize) -> RunError {
        let (step, t) = (self.sim.step, self.sim.t);
        let checkpoint = match self.checkpoint() {
            Ok(path) => path,
            Err(e) => return e,
        };
        let picture = self.out.join("picture.png");
        if let Err(e) = write_picture(&picture, &self.sim) {
            log::warn!("cannot write `{}`: {e}", picture.display());
        }
        let reason = format!(
            "interrupted by {} at step {step} (t = {t})",
            signal_name(signal)
        );
        let s = self.summary(RunStatus::Interrupted, Some(reason), None);
        if let Err(e) = self.write_summary(&s) {
            return e;
        }
        RunError::Interrupted {
            signal,
            step,
            t,
            checkpoint,
            out: self.out.to_path_buf(),
            summary: Box::new(s),
        }
    }

    /// A failed step: the failing state as a last frame, the picture and the summary
    /// (status `diverged`); the checkpoints are left as they are (the last one is good).
    /// Failures to write these are reported but do not hide the divergence.
    fn diverged(mut self, error: StepError, t_before: f64) -> RunError {
        let step = self.sim.step + 1;
        let failure = diagnose(&self.sim, &error, step, t_before);
        let _ = self.csv.sync();
        if let Some(f) = &self.forces {
            let _ = f.log.sync();
        }
        let _ = self.timings.sync();
        // The failing state, for inspection, listed at the time the step was heading
        // for (so ParaView shows it after the last good frame).
        let t_fail = t_before + self.sim.time_step();
        if let Err(e) = self.frames.write(&self.sim, t_fail) {
            log::warn!("{e}");
        }
        let picture = self.out.join("picture.png");
        if let Err(e) = write_picture(&picture, &self.sim) {
            log::warn!("cannot write the picture: {e}");
        }
        let reason = format!("step {step} (t = {t_before}): {error}");
        let s = self.summary(RunStatus::Diverged, Some(reason), Some(failure.clone()));
        if let Err(e) = self.write_summary(&s) {
            log::warn!("{e}");
        }
        RunError::Diverged {
            step,
            t: t_before,
            error: Box::new(error),
            failure: Box::new(failure),
            out: self.out.to_path_buf(),
            checkpoint: self.ckpt.last.clone(),
            summary: Box::new(s),
        }
    }
}

/// Run `case` to `time.t_end` (or `time.max_steps`, when > 0), writing every output into
/// `opts.out` (see the module docs).
///
/// Errors: [`RunError::OutputExists`] when `opts.out` holds an earlier run (`summary.json`,
/// `steps.csv` or `checkpoints/`) and `opts.force` is not set, before anything is written;
/// [`RunError::Io`] when an output cannot be written; [`RunError::Diverged`] when a time
/// step fails, after writing the failing state as a last frame and `summary.json` with
/// status `diverged`; [`RunError::Interrupted`] on a stop request, after writing a
/// checkpoint and `summary.json` with status `interrupted`.
pub fn run_case(case: Case, opts: &RunOptions) -> Result<RunSummary, RunError> {
    let started = Instant::now();
    let out = opts.out.as_path();
    prepare_dir(out, opts.force)?;
    let case_toml = config::resolved_toml(&case);
    let resolved = out.join("case.resolved.toml");
    write_atomic(&resolved, case_toml.as_bytes()).at(&resolved)?;

    let sim = Simulation::new(case);
    let particles = sim.particles.len();
    let fluid = sim.particles.count(Kind::Fluid);
    let t_end = sim.case.time.t_end;
    let max_steps = sim.case.time.max_steps;
    log::info!(
        "isph: case `{}`: {particles} particles ({fluid} fluid), dx {}, h/dx {}, t_end {t_end}{} -> {}",
        sim.case.name,
        sim.case.resolution.dx,
        sim.case.resolution.h_over_dx,
        if max_steps > 0 {
            format!(" (at most {max_steps} steps)")
        } else {
            String::new()
        },
        out.display()
    );

    let steps_csv = out.join("steps.csv");
    let csv = CsvLog::create(&steps_csv, &STEPS_COLUMNS).at(&steps_csv)?;
    let bodies = sim.case.bodies.len();
    let forces = (bodies > 0)
        .then(|| ForcesLog::create(out, bodies))
        .transpose()?;
    let timings_csv = out.join("timings.csv");
    let timings = CsvLog::create(&timings_csv, &TIMINGS_COLUMNS).at(&timings_csv)?;
    let mut frames = Frames::new(out);
    frames.write(&sim, sim.t)?;
    let interval = sim.case.output.frame_interval;
    let ckpt = Checkpoints::new(out, &sim.case, None);
    let mut run = Run {
        opts,
        out,
        sim,
        case_toml,
        steps_csv,
        csv,
        forces,
        timings_csv,
        timings,
        frames,
        next_frame: next_frame_after(0.0, interval),
        totals: Totals::default(),
        ckpt,
        started,
        wall_before: 0.0,
        loop_started: Instant::now(),
        loop_start_step: 0,
    };
    // A checkpoint of the initial state: a run killed before its first periodic
    // checkpoint can still be resumed.
    run.checkpoint()?;
    run.time_loop()
}

/// Top-level tables of `a` and `b` (as TOML) whose values differ, in order.
fn differing_tables(a: &Case, b: &Case) -> Vec<String> {
    let table = |c: &Case| match toml::Value::try_from(c) {
        Ok(toml::Value::Table(t)) => t,
        _ => toml::Table::new(),
    };
    let (ta, tb) = (table(a), table(b));
    let mut keys: Vec<&String> = ta.keys().chain(tb.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter(|k| ta.get(*k) != tb.get(*k))
        .cloned()
        .collect()
}

/// Whether a resumed run may use `now` for a state computed with `saved`: `Err` names the
/// tables that define the particles or the physics and differ; `Ok` names the changed
/// settings that make the continued run differ from an uninterrupted one (time-step
/// control and solver); the end time, step limit, output, checkpoints and name may change
/// freely.
fn compare_cases(saved: &Case, now: &Case) -> Result<Vec<String>, Vec<String>> {
    let mut fixed = Vec::new();
    let mut numerics = Vec::new();
    for table in differing_tables(saved, now) {
        match table.as_str() {
            "name" | "output" | "checkpoint" => {}
            "time" => {
                let (a, b) = (&saved.time, &now.time);
                if a.cfl != b.cfl || a.force_number != b.force_number || a.dt != b.dt {
                    numerics.push("time".to_string());
                }
            }
            "solver" => numerics.push(table),
            _ => fixed.push(table),
        }
    }
    if fixed.is_empty() {
        Ok(numerics)
    } else {
        Err(fixed)
    }
}

/// The first column of the last row of a CSV log (the step of `steps.csv`, the time of
/// `forces.csv`; `None` without rows).
fn last_logged(path: &Path) -> io::Result<Option<f64>> {
    let text = fs::read_to_string(path)?;
    Ok(text
        .lines()
        .skip(1)
        .last()
        .and_then(|l| l.split(',').next())
        .and_then(|v| v.trim().parse().ok()))
}

/// Continue the run in `opts.out` from its newest checkpoint that verifies (`opts.force`
/// is ignored). The case is read from `case.resolved.toml` there; it may differ from the
/// checkpoint's only in `time`, `solver`, `output`, `checkpoint` and `name` (changes to
/// time-step control or the solver are reported, as the continued run then differs from
/// an uninterrupted one). `steps.csv`, `forces.csv`, `timings.csv` and `frames.pvd` are cut
/// back to the checkpoint, frames written after it removed, and the run goes on as [`run_case`] would
/// have, appending to them: with the same build and thread count, every output except
/// `timings.csv` and the wall-clock fields of `summary.json` comes out byte for byte as
/// from a run that never stopped. Newer checkpoint files that fail to verify are reported
/// and renamed `*.ckpt.corrupt`.
///
/// Errors: [`RunError::Resume`] when `opts.out` holds no run, no usable checkpoint, a case
/// that does not fit the checkpoint, or a `steps.csv` (or, with bodies, a `forces.csv`)
/// that stops short of the checkpoint;
/// [`RunError::Case`] for an invalid `case.resolved.toml`; then as [`run_case`].
pub fn resume_run(opts: &RunOptions) -> Result<RunSummary, RunError> {
    let started = Instant::now();
    let out = opts.out.as_path();
    let refuse = |reason: String| RunError::Resume {
        dir: out.to_path_buf(),
        reason,
    };
    let resolved = out.join("case.resolved.toml");
    if !resolved.is_file() {
        return Err(refuse(format!(
            "it holds no isph run (no `{}`)",
            resolved.display()
        )));
    }
    let case = config::load_case(&resolved).map_err(RunError::Case)?;
    let ck_dir = out.join(checkpoint::DIR_NAME);
    checkpoint::remove_temp_files(&ck_dir).at(&ck_dir)?;
    let latest = match checkpoint::latest(&ck_dir).at(&ck_dir)? {
        Ok(latest) => latest,
        Err(tried) if tried.is_empty() => {
            return Err(refuse(format!(
                "no checkpoint in `{}`; start it again with --force",
                ck_dir.display()
            )))
        }
        Err(tried) => {
            let list: Vec<String> = tried
                .iter()
                .map(|(p, e)| format!("`{}`: {e}", p.display()))
                .collect();
            return Err(refuse(format!("no usable checkpoint: {}", list.join("; "))));
        }
    };
    let state = latest.state;
    let saved_file = format!("{} (the checkpoint's case)", latest.path.display());
    let saved = config::parse_case(&state.case_toml, &saved_file)
        .map_err(|e| refuse(format!("the case stored in the checkpoint is invalid: {e}")))?;
    let numerics = compare_cases(&saved, &case).map_err(|tables| {
        refuse(format!(
            "`{}` differs from the case of checkpoint `{}` in [{}]; only [time], [solver], \
             [output], [checkpoint] and the name may change on resume",
            resolved.display(),
            latest.path.display(),
            tables.join("], [")
        ))
    })?;
    for (path, e) in &latest.skipped {
        let aside = path.with_extension("ckpt.corrupt");
        log::warn!(
            "checkpoint `{}` is unusable ({e}); moved aside to `{}`",
            path.display(),
            aside.display()
        );
        fs::rename(path, &aside).at(path)?;
    }
    if !numerics.is_empty() {
        log::warn!(
            "[{}] changed since the checkpoint: the continued run will not be identical to \
             an uninterrupted one",
            numerics.join("], [")
        );
    }

    // The logs, cut back to the checkpoint's step.
    let step = state.step as usize;
    let steps_csv = out.join("steps.csv");
    let csv = CsvLog::append_up_to(&steps_csv, &STEPS_COLUMNS, 0, step as f64)
        .map_err(|e| refuse(format!("cannot continue `{}`: {e}", steps_csv.display())))?;
    let logged = last_logged(&steps_csv).at(&steps_csv)?;
    if logged != (step > 0).then_some(step as f64) {
        return Err(refuse(format!(
            "`{}` ends at step {}, but the checkpoint is at step {step}: the log would have a gap",
            steps_csv.display(),
            logged.map_or("0".to_string(), |s| s.to_string())
        )));
    }
    let bodies = case.bodies.len();
    let forces = if bodies == 0 {
        None
    } else {
        let path = out.join("forces.csv");
        remove_stale_temp_files(&path).at(&path)?;
        if path.is_file() {
            let cols = forces_columns(bodies);
            let cols: Vec<&str> = cols.iter().map(String::as_str).collect();
            let log = CsvLog::append_up_to(&path, &cols, 0, state.t)
                .map_err(|e| refuse(format!("cannot continue `{}`: {e}", path.display())))?;
            let logged = last_logged(&path).at(&path)?;
            if logged != (step > 0).then_some(state.t) {
                return Err(refuse(format!(
                    "`{}` ends at t = {}, but the checkpoint is at t = {}: the log would \
                     have a gap",
                    path.display(),
                    logged.map_or("0".to_string(), |t| t.to_string()),
                    state.t
                )));
            }
            Some(ForcesLog { path, log })
        } else {
            // A run started by a build that did not write forces.csv.
            log::warn!(
                "`{}` is missing; starting it afresh (the force statistics in summary.json \
                 will cover only the steps from here)",
                path.display()
            );
            Some(ForcesLog::create(out, bodies)?)
        }
    };
    let timings_csv = out.join("timings.csv");
    let timings = match CsvLog::append_up_to(&timings_csv, &TIMINGS_COLUMNS, 0, step as f64) {
        Ok(log) => log,
        Err(e) => {
            // A diagnostic log only: start it afresh rather than refuse.
            log::warn!("`{}`: {e}; starting it afresh", timings_csv.display());
            CsvLog::create(&timings_csv, &TIMINGS_COLUMNS).at(&timings_csv)?
        }
    };

    // Temp files of writes the stopped run was killed in (they never replaced anything).
    for name in [
        "frames.pvd",
        "summary.json",
        "picture.png",
        "case.resolved.toml",
        "steps.csv",
        "timings.csv",
    ] {
        let path = out.join(name);
        remove_stale_temp_files(&path).at(&path)?;
    }

    // The frames, cut back to those the checkpoint lists.
    let frames_dir = out.join("frames");
    fs::create_dir_all(&frames_dir).at(&frames_dir)?;
    for (_, file) in &state.frames {
        let path = out.join(file);
        if !path.is_file() {
            log::warn!(
                "frame `{}` listed in the checkpoint is missing",
                path.display()
            );
        }
    }
    remove_frames_from(&frames_dir, state.frames.len())?;
    let frames = Frames::resumed(
        out,
        state.frames,
        state.frames_last_step.map(|s| s as usize),
    );
    frames.pvd.write().at(frames.pvd.path())?;
    // A summary of an earlier segment would describe a state that no longer is.
    remove_if_present(&out.join("summary.json"))?;

    let next_frame = if case.output.frame_interval == saved.output.frame_interval {
        state.next_frame
    } else {
        next_frame_after(state.t, case.output.frame_interval)
    };
    let case_toml = config::resolved_toml(&case);
    let mut sim = Simulation::from_state(case, state.particles, state.t, step, state.initial_dt);
    let [melted, to_outlet, recycled] = state.transfers.map(|n| n as usize);
    sim.transfers = Transfers {
        melted,
        to_outlet,
        recycled,
    };
    log::info!(
        "isph: resuming `{}` from `{}` (step {step}, t = {:.6}) to t_end {} -> {}",
        sim.case.name,
        latest.path.display(),
        sim.t,
        sim.case.time.t_end,
        out.display()
    );
    let ckpt = Checkpoints::new(out, &sim.case, Some(latest.path));
    let run = Run {
        opts,
        out,
        sim,
        case_toml,
        steps_csv,
        csv,
        forces,
        timings_csv,
        timings,
        frames,
        next_frame,
        totals: Totals {
            pressure_iters: state.pressure_iters as usize,
            viscous_iters: state.viscous_iters as usize,
            last: state.last_step_stats,
        },
        ckpt,
        started,
        wall_before: state.wall_seconds,
        loop_started: Instant::now(),
        loop_start_step: step,
    };
    run.time_loop()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first body's columns are unsuffixed, further bodies get `_k`; a row carries
    /// the time and six coefficients per body, and reads back as (t, cd, cl).
    #[test]
    fn forces_columns_and_rows() {
        assert_eq!(forces_columns(1), FORCES_COLUMNS);
        let cols = forces_columns(3);
        assert_eq!(cols.len(), 19);
        assert_eq!(&cols[7..9], ["cd_1", "cl_1"]);
        assert_eq!(cols[18], "cl_v_2");
        let c = |k: f64| ForceCoefficients {
            cd: k,
            cl: k + 0.5,
            cd_p: 1.0,
            cd_v: 2.0,
            cl_p: 3.0,
            cl_v: 4.0,
        };
        let forces = [(c(1.0), Surface::default()), (c(7.0), Surface::default())];
        let row = forces_row(0.25, &forces);
        assert_eq!(
            row,
            [0.25, 1.0, 1.5, 1.0, 2.0, 3.0, 4.0, 7.0, 7.5, 1.0, 2.0, 3.0, 4.0]
        );

        let dir = crate::io::test_dir("run-forces");
        let path = dir.join("forces.csv");
        let names = forces_columns(2);
        let cols: Vec<&str> = names.iter().map(String::as_str).collect();
        let mut log = CsvLog::create(&path, &cols).unwrap();
        log.row(&row).unwrap();
        log.row(&forces_row(0.5, &forces)).unwrap();
        let [t, cd, cl] = read_force_series(&path).unwrap();
        assert_eq!((t, cd, cl), (vec![0.25, 0.5], vec![1.0; 2], vec![1.5; 2]));
        fs::write(&path, "t,cd,cl\n0.1,x,2\n").unwrap();
        assert!(read_force_series(&path).is_err());
        assert_eq!(force_statistics(&path), BodyMeasures::default());
        fs::remove_dir_all(&dir).unwrap();
    }
}

/// Render the particles as `picture.png` (see [`picture::render`]).
fn write_picture(path: &Path, sim: &Simulation) -> io::Result<()> {
    let bytes = picture::render(&sim.particles, sim.case.resolution.dx, sim.t)?;
    write_atomic(path, &bytes)
}

/// A PNG of the particles: fluid and outlet particles coloured by speed (viridis), wall and
/// inlet boundary particles (a body's surface included) dark grey, wall and inlet dummies
/// (a body's inside) light grey, non-finite speeds red; a colour bar with its range
/// underneath. Drawn on a [`Canvas`](crate::io::raster::Canvas) in the
/// [`Font::Tiny`](crate::io::raster::Font::Tiny) font.
pub mod picture {
    use crate::io::raster::{Canvas, Font};
    use crate::particles::{Kind, Particles};
    use std::io;

    /// Width of the picture in pixels.
    pub const WIDTH: u32 = 800;
    /// Largest height of the plot area in pixels (tall domains get a narrower plot).
    const MAX_PLOT_HEIGHT: f64 = 1200.0;
    const MARGIN: u32 = 20;
    const BAR_HEIGHT: u32 = 14;
    /// Glyphs ([`Font::Tiny`], 3 x 5) are drawn at SCALE x SCALE pixels per cell.
    const SCALE: u32 = 2;

    /// Viridis at 0, 1/8, ..., 1.
    const VIRIDIS: [[f64; 3]; 9] = [
        [68.0, 1.0, 84.0],
        [71.0, 44.0, 122.0],
        [59.0, 81.0, 139.0],
        [44.0, 113.0, 142.0],
        [33.0, 144.0, 141.0],
        [39.0, 173.0, 129.0],
        [92.0, 200.0, 99.0],
        [170.0, 220.0, 50.0],
        [253.0, 231.0, 37.0],
    ];

    /// Viridis colour of `s` in [0, 1] (clamped).
    pub fn viridis(s: f64) -> [u8; 3] {
        let s = if s.is_finite() {
            s.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let x = s * (VIRIDIS.len() - 1) as f64;
        let k = (x.floor() as usize).min(VIRIDIS.len() - 2);
        let f = x - k as f64;
        let mut c = [0u8; 3];
        for (ch, out) in c.iter_mut().enumerate() {
            *out = (VIRIDIS[k][ch] * (1.0 - f) + VIRIDIS[k + 1][ch] * f).round() as u8;
        }
        c
    }

    /// A number for the colour bar in the glyph set of [`Font::Tiny`], about 4 significant digits:
    /// `0.1235`, `1.500`, `12.35`, `1.50E-5`.
    fn label(v: f64) -> String {
        let a = v.abs();
        if v == 0.0 {
            "0".into()
        } else if (1e-2..1.0).contains(&a) {
            format!("{v:.4}")
        } else if (1.0..10.0).contains(&a) {
            format!("{v:.3}")
        } else if (10.0..100.0).contains(&a) {
            format!("{v:.2}")
        } else if (100.0..1e4).contains(&a) {
            format!("{v:.0}")
        } else {
            format!("{v:.2e}").to_uppercase()
        }
    }

    /// PNG bytes of the particles at spacing `dx`, simulated time `t`.
    pub fn render(p: &Particles, dx: f64, t: f64) -> io::Result<Vec<u8>> {
        let finite = |i: usize| p.x[i].is_finite() && p.y[i].is_finite();
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for i in (0..p.len()).filter(|&i| finite(i)) {
            xmin = xmin.min(p.x[i]);
            xmax = xmax.max(p.x[i]);
            ymin = ymin.min(p.y[i]);
            ymax = ymax.max(p.y[i]);
        }
        if xmin > xmax {
            (xmin, xmax, ymin, ymax) = (0.0, 1.0, 0.0, 1.0);
        }
        let pad = 0.5 * dx;
        let (xmin, xmax, ymin, ymax) = (xmin - pad, xmax + pad, ymin - pad, ymax + pad);
        let (wx, wy) = ((xmax - xmin).max(1e-12), (ymax - ymin).max(1e-12));
        let plot_w = (WIDTH - 2 * MARGIN) as f64;
        let scale = (plot_w / wx).min(MAX_PLOT_HEIGHT / wy);
        let plot_h = (wy * scale).ceil() as u32;
        let off_x = MARGIN as f64 + 0.5 * (plot_w - wx * scale);
        let bar_top = MARGIN + plot_h + 12;
        let text_top = bar_top + BAR_HEIGHT + 6;
        let height = text_top + Font::Tiny.cap_height() * SCALE + MARGIN;
        let mut cv = Canvas::new(WIDTH, height);

        let speed = |i: usize| (p.u[i] * p.u[i] + p.v[i] * p.v[i]).sqrt();
        let vmax = (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid)
            .map(speed)
            .filter(|s| s.is_finite())
            .fold(0.0, f64::max);
        let r = (0.5 * dx * scale).max(0.75);
        // Solid particles first, fluid on top.
        for pass in [
            Kind::WallDummy,
            Kind::InletDummy,
            Kind::Wall,
            Kind::InletBoundary,
            Kind::Fluid,
            Kind::Outlet,
        ] {
            for i in (0..p.len()).filter(|&i| p.kind[i] == pass && finite(i)) {
                let c = match pass {
                    Kind::WallDummy | Kind::InletDummy => [190, 190, 190],
                    Kind::Wall | Kind::InletBoundary => [100, 100, 100],
                    Kind::Fluid | Kind::Outlet => {
                        let s = speed(i);
                        if !s.is_finite() {
                            [230, 0, 0]
                        } else if vmax > 0.0 {
                            viridis(s / vmax)
                        } else {
                            viridis(0.0)
                        }
                    }
                };
                let cx = off_x + (p.x[i] - xmin) * scale;
                let cy = MARGIN as f64 + (ymax - p.y[i]) * scale;
                cv.disc(cx, cy, r, c);
            }
        }

        // Colour bar with 0 and the maximum speed at its ends.
        let (bar_x0, bar_x1) = (MARGIN + 60, WIDTH - MARGIN - 60);
        for x in bar_x0..bar_x1 {
            let c = viridis((x - bar_x0) as f64 / (bar_x1 - bar_x0 - 1) as f64);
            for y in bar_top..bar_top + BAR_HEIGHT {
                cv.set(x as i64, y as i64, c);
            }
        }
        let ink = [0, 0, 0];
        let text = |cv: &mut Canvas, x: u32, y: u32, s: &str| {
            cv.text(x as i64, y as i64, s, Font::Tiny, SCALE, ink);
        };
        let width = |s: &str| Font::Tiny.text_width(s, SCALE);
        let lo = "0";
        text(&mut cv, bar_x0 - width(lo) - 8, bar_top + 2, lo);
        text(&mut cv, bar_x1 + 8, bar_top + 2, &label(vmax));
        let caption = format!("SPEED   T={}", label(t));
        text(&mut cv, (WIDTH - width(&caption)) / 2, text_top, &caption);
        cv.encode_png()
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn viridis_ends_and_clamping() {
            assert_eq!(viridis(0.0), [68, 1, 84]);
            assert_eq!(viridis(1.0), [253, 231, 37]);
            assert_eq!(viridis(-3.0), viridis(0.0));
            assert_eq!(viridis(7.0), viridis(1.0));
            assert_eq!(viridis(f64::NAN), viridis(0.0));
        }

        #[test]
        fn labels_use_the_glyph_set() {
            assert_eq!(label(0.0), "0");
            assert_eq!(label(1.0), "1.000");
            assert_eq!(label(0.123456), "0.1235");
            assert_eq!(label(12.3456), "12.35");
            assert_eq!(label(1.5e-5), "1.50E-5");
            for v in [0.0, 1.0, 0.123456, 1.5e-5, 123456.0, -2.0] {
                for c in label(v).chars() {
                    assert!(Font::Tiny.has_glyph(c), "no glyph for {c:?} in {v}");
                }
            }
        }

        /// The picture is a PNG 800 px wide; empty and non-finite stores do not panic.
        #[test]
        fn renders_png() {
            let mut p = Particles::default();
            for k in 0..10 {
                let i = p.push(Kind::Fluid, k as f64 * 0.1, 0.0, 0.01, 0.13);
                p.u[i] = k as f64;
            }
            p.push(Kind::Wall, 0.0, -0.1, 0.01, 0.13);
            p.push(Kind::WallDummy, 0.0, -0.2, 0.01, 0.13);
            let bytes = render(&p, 0.1, 0.5).unwrap();
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
            assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), WIDTH);
            p.u[3] = f64::NAN;
            p.x[4] = f64::INFINITY;
            render(&p, 0.1, f64::NAN).unwrap();
            render(&Particles::default(), 0.1, 0.0).unwrap();
        }
    }
}
