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
//! * `steps.csv` — one row per time step ([`StepRow`]), appended as the run goes.
//!   No wall-clock values, so it is the same however often the run was stopped.
//! * `forces.csv` — only when the case has bodies: one row per time step with the force
//!   coefficients at the end of the step ([`forces_columns`]): `t, cd, cl, cd_p, cd_v,
//!   cl_p, cl_v` of the first `[[body]]`, then the same six for each further body with the
//!   suffix `_k`, k its 0-based place among the `[[body]]` tables (`cd_1, cl_1, ...` for
//!   the second). Appended and cut back on resume like `steps.csv`.
//! * `surface.csv` — only with `[output] surface_probes`: one row per time step, `t` and
//!   the free-surface height at each probe ([`surface_columns`],
//!   [`crate::diagnostics::surface`]). Appended and cut back on resume like `forces.csv`.
//! * `vorticity/NNNNNN.vti` and `vorticity.pvd` — only with `[output] vorticity_grid`: the
//!   vorticity and the water fraction on the grid with every frame, same number and time
//!   ([`crate::diagnostics::vorticity`]).
//! * `snapshots/t-<T>.svg`, `.png` — only with `[output] snapshot_times`: the free surface
//!   and vorticity contours at each time ([`snapshots`]).
//! * `timings.csv` — wall-clock seconds of each stage of each step ([`TimingRow`]).
//! * `frames/NNNNNN.vtu` and `frames.pvd` — particle frames for ParaView at t = 0, every
//!   `output.frame_interval` of simulated time, and at the end (also when a step fails:
//!   the failing state). Particles are written in `id` order, so point k is the same
//!   particle in every frame even though the store is reordered during the run.
//! * `checkpoints/step-NNNNNNNN.ckpt` — [`checkpoint`](crate::checkpoint) files: at the
//!   start, every `checkpoint.every_steps` steps and `checkpoint.every_minutes` of
//!   wall-clock time, when interrupted and at the end; the newest `checkpoint.keep` are
//!   kept.
//! * `picture.svg`, `picture.png` — the final state, fluid particles coloured by speed.
//! * `summary.json` — [`RunSummary`], written last (status `finished`, `diverged` or
//!   `interrupted`, and why). With bodies it also holds the first body's force statistics
//!   (read back from `forces.csv`, so a resumed run gives the same numbers), its wake
//!   length and separation angle in the final state, and the blockage ratio.
//!
//! Every file except the CSV logs (append-only, one write per row) is written atomically,
//! so a killed run never leaves a half-written one. A resumed run cuts the CSV logs and
//! the frame list back to the checkpoint and appends from there.
//!
//! This module holds the time loop; its submodules the rest: `outputs` (the CSV logs and
//! frames as they are written), `checkpoints` (when they are due, what they store),
//! `resume` ([`resume_run`]), `summary` (`summary.json`), `diagnosis` (of a failed step),
//! `error` ([`RunError`]), [`picture`] and [`progress`] (messages and the progress bar).

mod checkpoints;
mod diagnosis;
mod error;
mod outputs;
pub mod picture;
pub mod progress;
mod resume;
pub mod snapshots;
mod summary;

pub use diagnosis::{Failure, ParticleReport};
pub use error::{signal_name, RunError};
pub use outputs::{forces_columns, surface_columns, StepRow, TimingRow, FORCES_COLUMNS};
pub use resume::resume_run;
pub use summary::{RunStatus, RunSummary};

use crate::config::{self, BackendChoice, Case};
use crate::io::write_atomic;
use crate::particles::Kind;
use crate::scheme::{select, Selection, Simulation, StepError};
use checkpoints::Checkpoints;
use error::IoContext;
use outputs::{next_frame_after, prepare_dir, Frames, Logs};
use progress::Progress;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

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
    /// The backend (`isph run --backend`), overriding the case's `[solver] backend`.
    pub backend: Option<BackendChoice>,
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

/// Running totals over the steps (kept in checkpoints).
#[derive(Default)]
struct Totals {
    pressure_iters: usize,
    viscous_iters: usize,
    /// `[max_div, max_speed]` of the last completed step.
    last: Option<[f64; 2]>,
}

/// What a run carries over from its earlier segments (nothing for a new run).
struct Carried {
    /// Time at which the next frame is due.
    next_frame: f64,
    totals: Totals,
    /// The checkpoint this segment starts from.
    checkpoint: Option<PathBuf>,
    /// Wall-clock seconds of the earlier segments.
    wall_seconds: f64,
}

/// A run in progress: the simulation and everything its outputs need.
struct Run<'a> {
    opts: &'a RunOptions,
    out: &'a Path,
    sim: Simulation,
    /// `case.resolved.toml` of the case being run, stored in checkpoints.
    case_toml: String,
    logs: Logs,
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

impl<'a> Run<'a> {
    /// A run of `sim` into `opts.out`, its process started at `started`.
    fn new(
        opts: &'a RunOptions,
        started: Instant,
        sim: Simulation,
        case_toml: String,
        logs: Logs,
        frames: Frames,
        carried: Carried,
    ) -> Run<'a> {
        let out = opts.out.as_path();
        let ckpt = Checkpoints::new(out, &sim.case, carried.checkpoint);
        let loop_start_step = sim.step;
        Run {
            opts,
            out,
            sim,
            case_toml,
            logs,
            frames,
            next_frame: carried.next_frame,
            totals: carried.totals,
            ckpt,
            started,
            wall_before: carried.wall_seconds,
            loop_started: Instant::now(),
            loop_start_step,
        }
    }
}

impl Run<'_> {
    /// The signal that asked the run to stop, if any.
    fn stop_requested(&self) -> Option<usize> {
        let s = self.opts.stop.as_ref()?.load(Ordering::SeqCst);
        (s != 0).then_some(s)
    }

    /// Write the picture of the current state.
    fn picture(&self) -> Result<(), RunError> {
        let path = self.out.join("picture.svg");
        picture::write(self.out, "picture", &self.sim)
            .map(|_| ())
            .at(&path)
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
                    if st.left_open > 0 {
                        log::warn!(
                            "step {} (t = {:.6}): {} fluid particle(s) left through an open side and were removed ({} fluid particles remain)",
                            st.step,
                            st.t,
                            st.left_open,
                            self.sim.particles.count(crate::particles::Kind::Fluid)
                        );
                    }
                    // The logs, and the first body's Cd and Cl after the step for the
                    // progress display.
                    let first = self.logs.record(&st, &self.sim)?;
                    self.totals.pressure_iters += st.pressure.iterations;
                    self.totals.viscous_iters += st.viscous_u.iterations + st.viscous_v.iterations;
                    self.totals.last = Some([st.max_div, st.max_speed]);
                    match first {
                        Some(c) => progress.step(&st, &[("Cd", c.cd), ("Cl", c.cl)]),
                        None => progress.step(&st, &[]),
                    }
                    if self.sim.t >= self.next_frame - 1e-12 {
                        self.frames.write(&self.sim, self.sim.t)?;
                        self.next_frame = next_frame_after(self.sim.t, interval);
                    }
                    let times = &self.sim.case.output.snapshot_times;
                    for t in snapshots::due(times, t_before, self.sim.t) {
                        snapshots::write(self.out, &self.sim, t)?;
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
        self.picture()?;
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
        if let Err(e) = self.picture() {
            log::warn!("{e}");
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
        let failure = diagnosis::diagnose(&self.sim, &error, step, t_before);
        if let Err(e) = self.logs.sync() {
            log::warn!("{e}");
        }
        // The failing state, for inspection, listed at the time the step was heading
        // for (so ParaView shows it after the last good frame).
        let t_fail = t_before + self.sim.time_step();
        if let Err(e) = self.frames.write(&self.sim, t_fail) {
            log::warn!("{e}");
        }
        if let Err(e) = self.picture() {
            log::warn!("{e}");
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

/// The backend of a run: `opts.backend`, else the case's `[solver] backend`, resolved by
/// [`crate::scheme::select`] ([`RunError::Backend`] when it cannot run), before anything
/// is written.
fn choose_backend(case: &Case, opts: &RunOptions) -> Result<Selection, RunError> {
    let choice = opts.backend.unwrap_or(case.solver.backend);
    select(choice).map_err(RunError::Backend)
}

/// The run log's line on the backend that steps `sim` (and, for `auto`, why).
fn log_backend(sel: &Selection, sim: &Simulation) {
    let info = sim.backend_info();
    debug_assert_eq!(info.name, sel.info.name);
    if sel.reason.is_empty() {
        log::info!("isph: backend {info}");
    } else {
        log::info!("isph: backend {info} ({})", sel.reason);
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
    let backend = choose_backend(&case, opts)?;
    let stepper = backend.backend(&case).map_err(RunError::Backend)?;
    prepare_dir(out, opts.force)?;
    let case_toml = config::resolved_toml(&case);
    let resolved = out.join("case.resolved.toml");
    write_atomic(&resolved, case_toml.as_bytes()).at(&resolved)?;

    let mut sim = Simulation::new(case);
    sim.set_backend(stepper);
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
    log_backend(&backend, &sim);

    let logs = Logs::create(out, &sim.case)?;
    let mut frames = Frames::new(out, &sim.case);
    frames.write(&sim, sim.t)?;
    for t in snapshots::due(&sim.case.output.snapshot_times, f64::NEG_INFINITY, sim.t) {
        snapshots::write(out, &sim, t)?;
    }
    let carried = Carried {
        next_frame: next_frame_after(0.0, sim.case.output.frame_interval),
        totals: Totals::default(),
        checkpoint: None,
        wall_seconds: 0.0,
    };
    let mut run = Run::new(opts, started, sim, case_toml, logs, frames, carried);
    // A checkpoint of the initial state: a run killed before its first periodic
    // checkpoint can still be resumed.
    run.checkpoint()?;
    run.time_loop()
}
