//! `summary.json`: what a run did ([`RunSummary`]), with the first body's force
//! statistics (read back from `forces.csv`) and its wake in the final state.

use super::error::{IoContext, RunError};
use super::{Failure, Run};
use crate::analysis;
use crate::config::resolved_toml;
use crate::diagnostics::wake;
use crate::io::write_json_atomic;
use crate::neighbours::{self, CellGrid};
use crate::particles::Kind;
use crate::provenance::Provenance;
use crate::scheme::Simulation;
use serde::{Deserialize, Serialize};
use std::io;
use std::path::Path;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    /// Reached `time.t_end` or `time.max_steps`.
    Finished,
    /// A time step failed ([`StepError`](crate::scheme::StepError)).
    Diverged,
    /// Stopped on request (SIGINT, SIGTERM) after writing a checkpoint.
    Interrupted,
}

/// What a run did; written as `summary.json`.
///
/// `wall_seconds` and `steps_per_second` are the only wall-clock fields: everything else
/// is the same for a run that was stopped and resumed as for one that never stopped
/// (`provenance` too, with the same binary, case and thread count).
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
    /// What the forces integrate when the case has gravity and bodies
    /// ([`Simulation::force_pressure`]): the pressure minus the still-water hydrostatic
    /// pressure, so that Cl excludes buoyancy; absent otherwise (no gravity: the pressure
    /// itself).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_pressure: Option<String>,
    /// With `[output] surface_probes` only: `surface_frequency` and `surface_probes`
    /// ([`SurfaceMeasures`]); absent otherwise.
    #[serde(flatten, default, skip_serializing_if = "Option::is_none")]
    pub surface: Option<SurfaceMeasures>,
    /// The binary that ran (version, commit, dirty flag), the hash of the resolved case,
    /// backend and threads ([`Provenance`]); `null` in summaries written before it was
    /// recorded. Like the wall-clock fields, it differs between builds by design.
    #[serde(default)]
    pub provenance: Option<Provenance>,
}

/// The free-surface elevation statistics of `summary.json`, from `surface.csv` as written
/// (so a resumed run gives the same numbers), over the last half (by time) of the record,
/// the window of the force statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurfaceMeasures {
    /// The spectral peak of the first probe's elevation (`analysis::peak_frequency`, the
    /// lift's analysis): the paper's f_xi (Fig. 28) when the first probe is placed where
    /// the paper reads it; `null` for a steady surface (amplitude below
    /// [`SURFACE_STEADY`]) or too few cycles.
    pub surface_frequency: Option<f64>,
    /// Each probe in the order of `surface_probes`.
    pub surface_probes: Vec<ProbeStats>,
}

/// One probe's statistics over the window of [`SurfaceMeasures`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProbeStats {
    pub x: f64,
    /// Time-averaged surface height (`null` when the probe read no water in the window).
    pub mean: Option<f64>,
    /// Half the peak-to-peak range of the height.
    pub amplitude: Option<f64>,
    /// Its spectral peak; `null` as for `surface_frequency`.
    pub frequency: Option<f64>,
}

/// Elevation amplitude below which the surface is taken as steady, in the case's length
/// unit (D): the lift's [`analysis::STEADY`] in the same role. A still surface read by the
/// probes moves by far less (the kernel sum changes smoothly with the particles).
pub const SURFACE_STEADY: f64 = 1e-3;

/// [`SurfaceMeasures`] of a `surface.csv` record of probes at `probes`: rows (t, heights);
/// samples where a probe read NaN are left out of its statistics.
pub fn surface_measures(probes: &[f64], rows: &[Vec<f64>]) -> SurfaceMeasures {
    let t: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    let stats: Vec<ProbeStats> = probes
        .iter()
        .enumerate()
        .map(|(k, &x)| {
            let none = ProbeStats {
                x,
                mean: None,
                amplitude: None,
                frequency: None,
            };
            let Some(&t1) = t.last() else { return none };
            let t0 = t1 - 0.5 * (t1 - t[0]);
            let (ts, vs): (Vec<f64>, Vec<f64>) = rows
                .iter()
                .filter(|r| r[0] >= t0 && r.get(k + 1).is_some_and(|v| v.is_finite()))
                .map(|r| (r[0], r[k + 1]))
                .unzip();
            if ts.is_empty() {
                return none;
            }
            let (lo, hi) = vs
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                    (a.min(v), b.max(v))
                });
            let amplitude = 0.5 * (hi - lo);
            let frequency = if amplitude > SURFACE_STEADY && ts.len() > 2 {
                analysis::peak_frequency(&ts, &vs).and_then(finite)
            } else {
                None
            };
            ProbeStats {
                x,
                mean: finite(analysis::time_mean(&ts, &vs)),
                amplitude: finite(amplitude),
                frequency,
            }
        })
        .collect();
    SurfaceMeasures {
        surface_frequency: stats.first().and_then(|s| s.frequency),
        surface_probes: stats,
    }
}

/// The rows of `surface.csv` (header skipped), each (t, heights).
fn read_surface_rows(path: &Path) -> io::Result<Vec<Vec<f64>>> {
    let mut rdr = ::csv::ReaderBuilder::new()
        .trim(::csv::Trim::All)
        .from_path(path)
        .map_err(io::Error::from)?;
    let mut rows = Vec::new();
    for (k, record) in rdr.records().enumerate() {
        let record = record.map_err(io::Error::from)?;
        let row: Result<Vec<f64>, _> = record.iter().map(str::parse::<f64>).collect();
        rows.push(row.map_err(|e| {
            io::Error::new(
                io::ErrorKind::InvalidData,
                format!("row {} is malformed: {e}", k + 1),
            )
        })?);
    }
    Ok(rows)
}

/// The body quantities of [`RunSummary`] (all `None` without bodies).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct BodyMeasures {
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

/// One row of `forces.csv` as the statistics read it: the first body's columns `t`, `cd`
/// and `cl`, found by name.
#[derive(Deserialize)]
struct ForceSample {
    t: f64,
    cd: f64,
    cl: f64,
}

/// Columns `t`, `cd` and `cl` (the first body) of `forces.csv`.
fn read_force_series(path: &Path) -> io::Result<[Vec<f64>; 3]> {
    let mut rdr = ::csv::ReaderBuilder::new()
        .trim(::csv::Trim::All)
        .from_path(path)
        .map_err(io::Error::from)?;
    let mut series: [Vec<f64>; 3] = Default::default();
    for (k, row) in rdr.deserialize::<ForceSample>().enumerate() {
        let row = row.map_err(|e| {
            io::Error::new(
                io::ErrorKind::InvalidData,
                format!("row {} is malformed: {e}", k + 1),
            )
        })?;
        for (s, v) in series.iter_mut().zip([row.t, row.cd, row.cl]) {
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

impl Run<'_> {
    pub(super) fn summary(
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
            force_pressure: sim.force_pressure(),
            surface: self.surface_measures(),
            provenance: Some(Provenance::of_this_build(
                &resolved_toml(&sim.case),
                &sim.backend_info(),
            )),
        }
    }

    /// The first body's quantities for the summary: force statistics from `forces.csv`
    /// as written (the whole record, also of a resumed run), the wake length and
    /// separation angle of the current state (not for a diverged run: that state is the
    /// failing one), the blockage of the case.
    fn body_measures(&self, status: RunStatus) -> BodyMeasures {
        let sim = &self.sim;
        let (Some(forces), Some(crate::config::Body::Circle { diameter, .. })) =
            (&self.logs.forces, sim.case.bodies.first())
        else {
            return BodyMeasures::default();
        };
        let mut m = force_statistics(forces.path());
        if status != RunStatus::Diverged {
            (m.wake_length, m.separation_angle_deg) = final_state_measures(sim);
        }
        let height = sim.case.domain.y[1] - sim.case.domain.y[0];
        m.blockage = finite(diameter / height);
        m
    }

    /// The elevation statistics of `surface.csv` as written; `None` without probes (and,
    /// with a warning, when the log cannot be read back).
    fn surface_measures(&self) -> Option<SurfaceMeasures> {
        let log = self.logs.surface.as_ref()?;
        match read_surface_rows(log.path()) {
            Ok(rows) => Some(surface_measures(
                &self.sim.case.output.surface_probes,
                &rows,
            )),
            Err(e) => {
                log::warn!(
                    "cannot read `{}` back for the surface statistics: {e}",
                    log.path().display()
                );
                None
            }
        }
    }

    pub(super) fn write_summary(&self, s: &RunSummary) -> Result<(), RunError> {
        let path = self.out.join("summary.json");
        write_json_atomic(&path, s).at(&path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::CsvLog;
    use std::fs;

    /// The probe statistics: a sine of amplitude 0.02 and frequency 0.25 about 1.5 is
    /// found (frequency to 0.5%, the lift analysis' own tolerance on ~20 cycles; mean and
    /// amplitude to 1% of the amplitude, the sampling); a still probe has no frequency; a
    /// probe that only reads NaN has nothing; only the last half is used (a start-up
    /// transient in the first half changes nothing); the first probe's frequency is
    /// `surface_frequency`; the JSON has both keys, and a summary without probes neither.
    #[test]
    fn surface_statistics() {
        let rows: Vec<Vec<f64>> = (0..4000)
            .map(|k| {
                let t = k as f64 * 0.04;
                let wave = 1.5 + 0.02 * (2.0 * std::f64::consts::PI * 0.25 * t).sin();
                let start = if t < 60.0 { 0.3 } else { 0.0 };
                vec![t, wave + start, 1.2, f64::NAN]
            })
            .collect();
        let m = surface_measures(&[3.0, 5.0, 7.0], &rows);
        let p = &m.surface_probes;
        assert_eq!(p.len(), 3);
        let f = p[0].frequency.unwrap();
        assert!((f - 0.25).abs() < 0.005 * 0.25, "{f}");
        assert!((p[0].mean.unwrap() - 1.5).abs() < 2e-4, "{:?}", p[0].mean);
        assert!((p[0].amplitude.unwrap() - 0.02).abs() < 2e-4);
        assert_eq!(m.surface_frequency, Some(f));
        // A constant averages to itself to rounding.
        assert!((p[1].mean.unwrap() - 1.2).abs() < 1e-12);
        assert_eq!((p[1].amplitude, p[1].frequency), (Some(0.0), None));
        assert_eq!((p[2].x, p[2].mean, p[2].frequency), (7.0, None, None));
        let json = serde_json::to_value(&m).unwrap();
        assert!(json.get("surface_frequency").is_some() && json.get("surface_probes").is_some());
    }

    /// `forces.csv` reads back as (t, cd, cl) of the first body, found by column name; a
    /// malformed row is an error, and the statistics of an unreadable file are empty.
    #[test]
    fn force_series_read_back() {
        let dir = crate::io::test_dir("run-forces");
        let path = dir.join("forces.csv");
        let mut log = CsvLog::create(&path, &crate::run::forces_columns(2)).unwrap();
        let row = |t: f64| {
            [
                t, 1.0, 1.5, 1.0, 2.0, 3.0, 4.0, 7.0, 7.5, 1.0, 2.0, 3.0, 4.0,
            ]
        };
        log.row(&row(0.25)).unwrap();
        log.row(&row(0.5)).unwrap();
        let [t, cd, cl] = read_force_series(&path).unwrap();
        assert_eq!((t, cd, cl), (vec![0.25, 0.5], vec![1.0; 2], vec![1.5; 2]));
        fs::write(&path, "t,cd,cl\n0.1,x,2\n").unwrap();
        assert!(read_force_series(&path).is_err());
        assert_eq!(force_statistics(&path), BodyMeasures::default());
        fs::remove_dir_all(&dir).unwrap();
    }
}
