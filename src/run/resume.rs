//! Resumption: continue a stopped run from its newest good checkpoint ([`resume_run`]),
//! with its logs and frames cut back to that checkpoint.

use super::error::{IoContext, RunError};
use super::outputs::{
    create_log, forces_columns, next_frame_after, remove_frames_from, remove_if_present,
    remove_numbered_from, surface_columns, Frames, Logs, StepRow, TimingRow, VORTICITY_DIR,
};
use super::{Carried, Run, RunOptions, RunSummary, Totals};
use crate::checkpoint::{self, RunState};
use crate::config::{self, Case};
use crate::io::csv::header_of;
use crate::io::{remove_stale_temp_files, CsvLog};
use crate::scheme::open_boundary::Transfers;
use crate::scheme::Simulation;
use std::fs;
use std::io;
use std::path::Path;
use std::time::Instant;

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
/// `forces.csv`; `None` without rows or when it is not a number).
fn last_logged(path: &Path) -> io::Result<Option<f64>> {
    let mut rdr = ::csv::ReaderBuilder::new()
        .flexible(true)
        .trim(::csv::Trim::All)
        .from_path(path)
        .map_err(io::Error::from)?;
    let mut last = None;
    for record in rdr.records() {
        let record = record.map_err(io::Error::from)?;
        last = record.get(0).map(|v| v.parse().ok());
    }
    Ok(last.flatten())
}

/// Continue the run in `opts.out` from its newest checkpoint that verifies (`opts.force`
/// is ignored). The case is read from `case.resolved.toml` there; it may differ from the
/// checkpoint's only in `time`, `solver`, `output`, `checkpoint` and `name` (changes to
/// time-step control or the solver are reported, as the continued run then differs from
/// an uninterrupted one). `steps.csv`, `forces.csv`, `timings.csv` and `frames.pvd` are cut
/// back to the checkpoint, frames written after it removed, and the run goes on as
/// [`run_case`](super::run_case) would have, appending to them: with the same build and
/// thread count, every output except
/// `timings.csv` and the wall-clock fields of `summary.json` comes out byte for byte as
/// from a run that never stopped. Newer checkpoint files that fail to verify are reported
/// and renamed `*.ckpt.corrupt`.
///
/// Errors: [`RunError::Resume`] when `opts.out` holds no run, no usable checkpoint, a case
/// that does not fit the checkpoint, or a `steps.csv` (or, with bodies, a `forces.csv`)
/// that stops short of the checkpoint;
/// [`RunError::Case`] for an invalid `case.resolved.toml`; then as
/// [`run_case`](super::run_case).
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
    let backend = super::choose_backend(&case, opts)?;
    let stepper = backend.backend(&case).map_err(RunError::Backend)?;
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

    let logs = resume_logs(out, &case, &state, &refuse)?;

    // Temp files of writes the stopped run was killed in (they never replaced anything).
    for name in [
        "frames.pvd",
        "summary.json",
        "picture.svg",
        "picture.png",
        "case.resolved.toml",
        "steps.csv",
        "timings.csv",
        "surface.csv",
        "vorticity.pvd",
    ] {
        let path = out.join(name);
        remove_stale_temp_files(&path).at(&path)?;
    }
    let frames = resume_frames(out, &case, &state)?;
    // A summary of an earlier segment would describe a state that no longer is.
    remove_if_present(&out.join("summary.json"))?;

    let carried = Carried {
        next_frame: if case.output.frame_interval == saved.output.frame_interval {
            state.next_frame
        } else {
            next_frame_after(state.t, case.output.frame_interval)
        },
        totals: Totals {
            pressure_iters: state.pressure_iters as usize,
            viscous_iters: state.viscous_iters as usize,
            last: state.last_step_stats,
        },
        checkpoint: Some(latest.path.clone()),
        wall_seconds: state.wall_seconds,
    };
    let case_toml = config::resolved_toml(&case);
    let step = state.step as usize;
    let mut sim = Simulation::from_state(case, state.particles, state.t, step, state.initial_dt);
    // The backend of this run, whichever wrote the checkpoint: the state and the
    // solver state are the host's on both.
    sim.set_backend(stepper);
    sim.restore_solver_state(&state.solver)
        .map_err(|e| RunError::Resume {
            dir: out.to_path_buf(),
            reason: format!("the checkpoint's preconditioners cannot be rebuilt: {e}"),
        })?;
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
    super::log_backend(&backend, &sim);
    Run::new(opts, started, sim, case_toml, logs, frames, carried).time_loop()
}

/// The logs of the run in `out`, cut back to the checkpoint `state`: `steps.csv` and
/// `forces.csv` must reach it (`refuse` says why not), `timings.csv` is started afresh
/// when it cannot be continued.
fn resume_logs(
    out: &Path,
    case: &Case,
    state: &RunState,
    refuse: &dyn Fn(String) -> RunError,
) -> Result<Logs, RunError> {
    let step = state.step as usize;
    let steps_csv = out.join("steps.csv");
    let steps = CsvLog::append_up_to(&steps_csv, &header_of::<StepRow>().at(out)?, 0, step as f64)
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
            let log = CsvLog::append_up_to(&path, &forces_columns(bodies), 0, state.t)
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
            Some(log)
        } else {
            // A run started by a build that did not write forces.csv.
            log::warn!(
                "`{}` is missing; starting it afresh (the force statistics in summary.json \
                 will cover only the steps from here)",
                path.display()
            );
            Some(create_log(&path, &forces_columns(bodies))?)
        }
    };
    let probes = &case.output.surface_probes;
    let surface = if probes.is_empty() {
        None
    } else {
        let path = out.join("surface.csv");
        let columns = surface_columns(probes);
        let continued = if path.is_file() {
            CsvLog::append_up_to(&path, &columns, 0, state.t).and_then(|log| {
                let logged = last_logged(&path)?;
                if logged == (step > 0).then_some(state.t) {
                    Ok(Some(log))
                } else {
                    Ok(None)
                }
            })
        } else {
            Ok(None)
        };
        match continued {
            Ok(Some(log)) => Some(log),
            other => {
                // Probes added or moved on resume, or a log that stops short: an output
                // of the case's [output], which may change on resume, so it starts afresh.
                let why = match other {
                    Err(e) => e.to_string(),
                    _ => "missing, or it does not reach the checkpoint".to_string(),
                };
                log::warn!(
                    "`{}`: {why}; starting it afresh (the surface statistics in summary.json \
                     will cover only the steps from here)",
                    path.display()
                );
                Some(create_log(&path, &columns)?)
            }
        }
    };
    let timings_csv = out.join("timings.csv");
    let columns = header_of::<TimingRow>().at(out)?;
    let timings = match CsvLog::append_up_to(&timings_csv, &columns, 0, step as f64) {
        Ok(log) => log,
        Err(e) => {
            // A diagnostic log only: start it afresh rather than refuse.
            log::warn!("`{}`: {e}; starting it afresh", timings_csv.display());
            create_log(&timings_csv, &columns)?
        }
    };
    Ok(Logs {
        steps,
        timings,
        forces,
        surface,
    })
}

/// The frames of the run in `out`, cut back to those the checkpoint `state` lists, and
/// its `frames.pvd` rewritten to list them.
fn resume_frames(out: &Path, case: &Case, state: &RunState) -> Result<Frames, RunError> {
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
    remove_numbered_from(&out.join(VORTICITY_DIR), "vti", state.frames.len())?;
    let frames = Frames::resumed(
        out,
        case,
        state.frames.clone(),
        state.frames_last_step.map(|s| s as usize),
    );
    frames.pvd.write().at(frames.pvd.path())?;
    if let Some((_, pvd)) = &frames.vorticity {
        pvd.write().at(pvd.path())?;
    }
    Ok(frames)
}
