//! What a run writes as it goes: the CSV logs (`steps.csv`, `timings.csv`, `forces.csv`,
//! `surface.csv`), the frames and their `.pvd` (with the vorticity grids and theirs), and
//! the output directory they live in.

use super::error::{IoContext, RunError};
use crate::checkpoint;
use crate::config::Case;
use crate::diagnostics::forces::{ForceCoefficients, Surface};
use crate::diagnostics::{surface, vorticity};
use crate::io::csv::{header_of, real};
use crate::io::{write_vti, write_vtu, CsvLog, PointData, PvdWriter};
use crate::particles::{Kind, Particles};
use crate::scheme::{Simulation, StepStats};
use serde::Serialize;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

/// A row of `steps.csv`: one time step. The field names are the header. No wall-clock
/// values, so the log is the same however often the run was stopped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StepRow {
    pub step: usize,
    #[serde(serialize_with = "real")]
    pub t: f64,
    #[serde(serialize_with = "real")]
    pub dt: f64,
    /// All particles, fluid, wall and dummy.
    pub particles: usize,
    pub fluid_particles: usize,
    /// Fluid particles on the free surface.
    pub free_surface: usize,
    pub viscous_u_iters: usize,
    #[serde(serialize_with = "real")]
    pub viscous_u_residual: f64,
    pub viscous_v_iters: usize,
    #[serde(serialize_with = "real")]
    pub viscous_v_residual: f64,
    pub pressure_iters: usize,
    #[serde(serialize_with = "real")]
    pub pressure_residual: f64,
    #[serde(serialize_with = "real")]
    pub max_div: f64,
    #[serde(serialize_with = "real")]
    pub max_speed: f64,
    #[serde(serialize_with = "real")]
    pub fluid_volume: f64,
    /// Fluid particles nearer a wall line than dx/4.
    pub near_wall: usize,
    /// Smallest fluid-wall distance this step (negative: behind the wall line).
    #[serde(serialize_with = "real")]
    pub min_wall_distance: f64,
    /// The split and merge pass at the end of the step (paper section 2.8,
    /// `scheme::refine`): particles split, merges made, and the fluid volume and
    /// momentum (sum V u) before the pass, after its splits and after its merges.
    /// Without zones no pass runs and the three totals are the store's.
    pub splits: usize,
    pub merges: usize,
    #[serde(serialize_with = "real")]
    pub volume_before: f64,
    #[serde(serialize_with = "real")]
    pub volume_after_split: f64,
    #[serde(serialize_with = "real")]
    pub volume_after_merge: f64,
    #[serde(serialize_with = "real")]
    pub momentum_x_before: f64,
    #[serde(serialize_with = "real")]
    pub momentum_y_before: f64,
    #[serde(serialize_with = "real")]
    pub momentum_x_after_split: f64,
    #[serde(serialize_with = "real")]
    pub momentum_y_after_split: f64,
    #[serde(serialize_with = "real")]
    pub momentum_x_after_merge: f64,
    #[serde(serialize_with = "real")]
    pub momentum_y_after_merge: f64,
    /// Fluid particles that left through an open side this step and were removed
    /// (`Simulation::remove_through_open_sides`).
    pub left_open: usize,
    /// Inlet lanes after the step (0 without an inlet): the moving inlet level.
    pub inlet_lanes: usize,
    /// Pairs of free-surface particles the contact condition corrected this step
    /// (`scheme::surface_contact`).
    pub surface_contacts: usize,
}

impl StepRow {
    /// The row of step `st`, taken with `p` the particles after it.
    pub fn new(st: &StepStats, p: &Particles) -> StepRow {
        StepRow {
            step: st.step,
            t: st.t,
            dt: st.dt,
            particles: p.len(),
            fluid_particles: p.count(Kind::Fluid),
            free_surface: st.free_surface,
            viscous_u_iters: st.viscous_u.iterations,
            viscous_u_residual: st.viscous_u.residual,
            viscous_v_iters: st.viscous_v.iterations,
            viscous_v_residual: st.viscous_v.residual,
            pressure_iters: st.pressure.iterations,
            pressure_residual: st.pressure.residual,
            max_div: st.max_div,
            max_speed: st.max_speed,
            fluid_volume: st.fluid_volume,
            near_wall: st.near_wall,
            min_wall_distance: st.min_wall_distance,
            splits: st.refine.splits,
            merges: st.refine.merges,
            volume_before: st.refine.before.volume,
            volume_after_split: st.refine.after_split.volume,
            volume_after_merge: st.refine.after_merge.volume,
            momentum_x_before: st.refine.before.momentum[0],
            momentum_y_before: st.refine.before.momentum[1],
            momentum_x_after_split: st.refine.after_split.momentum[0],
            momentum_y_after_split: st.refine.after_split.momentum[1],
            momentum_x_after_merge: st.refine.after_merge.momentum[0],
            momentum_y_after_merge: st.refine.after_merge.momentum[1],
            left_open: st.left_open,
            inlet_lanes: st.inlet_lanes,
            surface_contacts: st.surface_contacts,
        }
    }
}

/// A row of `timings.csv`: the step, then wall-clock seconds of each stage of it
/// ([`crate::scheme::StageSeconds`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TimingRow {
    pub step: usize,
    #[serde(serialize_with = "real")]
    pub neighbours: f64,
    #[serde(serialize_with = "real")]
    pub free_surface: f64,
    #[serde(serialize_with = "real")]
    pub predictor: f64,
    #[serde(serialize_with = "real")]
    pub pressure: f64,
    #[serde(serialize_with = "real")]
    pub correction: f64,
    #[serde(serialize_with = "real")]
    pub shifting: f64,
    #[serde(serialize_with = "real")]
    pub total: f64,
}

impl TimingRow {
    pub fn new(st: &StepStats) -> TimingRow {
        let s = &st.seconds;
        TimingRow {
            step: st.step,
            neighbours: s.neighbours,
            free_surface: s.free_surface,
            predictor: s.predictor,
            pressure: s.pressure,
            correction: s.correction,
            shifting: s.shifting,
            total: s.total,
        }
    }
}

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
pub(super) fn forces_row(t: f64, forces: &[(ForceCoefficients, Surface)]) -> Vec<f64> {
    let mut row = Vec::with_capacity(1 + 6 * forces.len());
    row.push(t);
    for (c, _) in forces {
        row.extend_from_slice(&[c.cd, c.cl, c.cd_p, c.cd_v, c.cl_p, c.cl_v]);
    }
    row
}

/// Columns of `surface.csv` for the probes at `probes`: `t`, then `eta_x<X>` for each, X
/// the probe's x as Rust writes it (`eta_x12.5`, `eta_x-3`): a resumed run whose probes
/// moved then finds a header that differs and starts the log afresh.
pub fn surface_columns(probes: &[f64]) -> Vec<String> {
    let mut cols = vec!["t".to_string()];
    cols.extend(probes.iter().map(|x| format!("eta_x{x}")));
    cols
}

/// Files whose presence marks a directory as holding a run.
pub(super) const RUN_MARKERS: [&str; 3] = ["summary.json", "steps.csv", checkpoint::DIR_NAME];

pub(super) fn remove_if_present(path: &Path) -> Result<(), RunError> {
    match fs::remove_file(path) {
        Err(e) if e.kind() != io::ErrorKind::NotFound => Err(e).at(path),
        _ => Ok(()),
    }
}

/// Frame number of a frame file name (`000012.vtu`, or the temp file of a killed write
/// of it, `.000012.vtu.tmp.*`).
fn frame_number(name: &str) -> Option<usize> {
    numbered(name, "vtu")
}

/// The number of a file `NNNNNN.EXT` (or of the temp file of a killed write of it).
fn numbered(name: &str, ext: &str) -> Option<usize> {
    let base = match name.strip_prefix('.') {
        Some(rest) => rest.split_once(".tmp.")?.0,
        None => name,
    };
    let digits = base.strip_suffix(ext)?.strip_suffix('.')?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

/// Remove the frame files (and temp files of frame writes) numbered `from` or more.
pub(super) fn remove_frames_from(frames: &Path, from: usize) -> Result<(), RunError> {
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

/// Remove the files `NNNNNN.EXT` (and temp files of their writes) numbered `from` or more
/// in `dir`; nothing when `dir` does not exist.
pub(super) fn remove_numbered_from(dir: &Path, ext: &str, from: usize) -> Result<(), RunError> {
    let entries = match fs::read_dir(dir) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        other => other.at(dir)?,
    };
    for entry in entries {
        let entry = entry.at(dir)?;
        let name = entry.file_name();
        let number = numbered(&name.to_string_lossy(), ext);
        if number.is_some_and(|k| k >= from) && entry.file_type().at(dir)?.is_file() {
            fs::remove_file(entry.path()).at(&entry.path())?;
        }
    }
    Ok(())
}

/// The directory of the vorticity grids, beside `frames/`.
pub(super) const VORTICITY_DIR: &str = "vorticity";

/// Refuse a directory holding a run (unless `force`), create it and `frames/`, and with
/// `force` remove the outputs an earlier run left (only files this module writes).
pub(super) fn prepare_dir(out: &Path, force: bool) -> Result<(), RunError> {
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
            "surface.csv",
            "timings.csv",
            "frames.pvd",
            "vorticity.pvd",
            "picture.svg",
            "picture.png",
            "case.resolved.toml",
        ] {
            remove_if_present(&out.join(name))?;
        }
        // Old frames (and temp files of killed frame writes): a shorter run must not
        // leave frames of a longer one behind.
        remove_frames_from(&frames, 0)?;
        remove_numbered_from(&out.join(VORTICITY_DIR), "vti", 0)?;
        super::snapshots::remove_all(out)?;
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
pub(super) struct Frames {
    dir: PathBuf,
    pub(super) pvd: PvdWriter,
    pub(super) count: usize,
    /// Step of the last frame written.
    pub(super) last_step: Option<usize>,
    /// With `[output] vorticity_grid`: its points, and `vorticity.pvd` listing the grid
    /// of each frame (`vorticity/NNNNNN.vti`, the number of its frame).
    pub(super) vorticity: Option<(vorticity::Lattice, PvdWriter)>,
}

impl Frames {
    pub(super) fn new(out: &Path, case: &Case) -> Frames {
        Frames {
            dir: out.join("frames"),
            pvd: PvdWriter::new(out.join("frames.pvd")),
            count: 0,
            last_step: None,
            vorticity: case.output.vorticity_grid.as_ref().map(|g| {
                (
                    vorticity::Lattice::of(g),
                    PvdWriter::new(out.join("vorticity.pvd")),
                )
            }),
        }
    }

    /// Frames of a resumed run: those listed in its checkpoint; the vorticity grids of
    /// those of them that have one (the grid may have been added on resume).
    pub(super) fn resumed(
        out: &Path,
        case: &Case,
        entries: Vec<(f64, String)>,
        last_step: Option<usize>,
    ) -> Frames {
        let mut frames = Frames::new(out, case);
        if let Some((_, pvd)) = &mut frames.vorticity {
            let listed = entries.iter().enumerate().filter_map(|(k, (t, _))| {
                let file = format!("{VORTICITY_DIR}/{k:06}.vti");
                out.join(&file).is_file().then_some((*t, file))
            });
            *pvd = PvdWriter::with_entries(out.join("vorticity.pvd"), listed.collect());
        }
        frames.count = entries.len();
        frames.pvd = PvdWriter::with_entries(out.join("frames.pvd"), entries);
        frames.last_step = last_step;
        frames
    }

    /// Write the current state as the next frame and list it in the `.pvd` at time `t`.
    pub(super) fn write(&mut self, sim: &Simulation, t: f64) -> Result<(), RunError> {
        let name = format!("{:06}.vtu", self.count);
        let path = self.dir.join(&name);
        write_frame(&path, &sim.particles).at(&path)?;
        // A non-finite time cannot be listed; the file is still there.
        let t = if t.is_finite() { t } else { sim.t };
        self.pvd
            .add(t, &format!("frames/{name}"))
            .at(self.pvd.path())?;
        if let Some((lattice, pvd)) = &mut self.vorticity {
            // `frames/` and `vorticity/` are side by side in the output directory.
            let dir = self.dir.with_file_name(VORTICITY_DIR);
            fs::create_dir_all(&dir).at(&dir)?;
            let path = dir.join(format!("{:06}.vti", self.count));
            let file = format!("{VORTICITY_DIR}/{:06}.vti", self.count);
            let g = vorticity::on_grid(&sim.particles, &sim.period, lattice);
            let size = (lattice.nx, lattice.ny);
            let fields: [(&str, &[f64]); 2] = [("vorticity", &g.omega), ("phi", &g.phi)];
            write_vti(&path, lattice.origin, lattice.spacing, size, &fields).at(&path)?;
            pvd.add(t, &file).at(pvd.path())?;
        }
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

/// Frame k > 0 is due at t = k * interval: the time of the frame after one at `t`.
pub(super) fn next_frame_after(t: f64, interval: f64) -> f64 {
    if interval > 0.0 {
        ((t + 1e-12) / interval).floor() * interval + interval
    } else {
        f64::INFINITY
    }
}

/// The CSV logs of a run: `steps.csv`, `timings.csv`, for a case with bodies
/// `forces.csv`, and with `[output] surface_probes` `surface.csv`.
pub(super) struct Logs {
    pub(super) steps: CsvLog,
    pub(super) timings: CsvLog,
    pub(super) forces: Option<CsvLog>,
    pub(super) surface: Option<CsvLog>,
}

impl Logs {
    /// New logs in `out` for `case`.
    pub(super) fn create(out: &Path, case: &Case) -> Result<Logs, RunError> {
        let bodies = case.bodies.len();
        let probes = &case.output.surface_probes;
        Ok(Logs {
            steps: create_log(&out.join("steps.csv"), &header_of::<StepRow>().at(out)?)?,
            timings: create_log(&out.join("timings.csv"), &header_of::<TimingRow>().at(out)?)?,
            forces: (bodies > 0)
                .then(|| create_log(&out.join("forces.csv"), &forces_columns(bodies)))
                .transpose()?,
            surface: (!probes.is_empty())
                .then(|| create_log(&out.join("surface.csv"), &surface_columns(probes)))
                .transpose()?,
        })
    }

    /// The row of `surface.csv` for the state of `sim`, when the case has probes.
    fn record_surface(&mut self, sim: &Simulation) -> Result<(), RunError> {
        let Some(log) = &mut self.surface else {
            return Ok(());
        };
        let mut row = vec![sim.t];
        let probes = &sim.case.output.surface_probes;
        row.extend(surface::surface_heights(
            &sim.particles,
            &sim.period,
            probes,
        ));
        log.row(&row).at(log.path())
    }

    /// Log step `st` of `sim` (whose state is the one after it): its rows of `steps.csv`
    /// and `timings.csv` and the forces on the bodies after it in `forces.csv`. Returns the
    /// first body's force coefficients.
    pub(super) fn record(
        &mut self,
        st: &StepStats,
        sim: &Simulation,
    ) -> Result<Option<ForceCoefficients>, RunError> {
        let steps = &mut self.steps;
        steps
            .record(&StepRow::new(st, &sim.particles))
            .at(steps.path())?;
        let timings = &mut self.timings;
        timings.record(&TimingRow::new(st)).at(timings.path())?;
        self.record_surface(sim)?;
        let Some(log) = &mut self.forces else {
            return Ok(None);
        };
        let forces = sim.body_forces();
        log.row(&forces_row(sim.t, &forces)).at(log.path())?;
        Ok(forces.first().map(|(c, _)| *c))
    }

    /// Make every row written so far durable. Every log is synced; the first failure is
    /// returned.
    pub(super) fn sync(&self) -> Result<(), RunError> {
        let mut result = Ok(());
        let optional = self.forces.iter().chain(&self.surface);
        for log in [&self.steps, &self.timings].into_iter().chain(optional) {
            let synced = log.sync().at(log.path());
            result = result.and(synced);
        }
        result
    }
}

/// A new CSV log at `path` with the columns `header`.
pub(super) fn create_log<S: AsRef<str>>(path: &Path, header: &[S]) -> Result<CsvLog, RunError> {
    CsvLog::create(path, header).at(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first body's columns are unsuffixed, further bodies get `_k`; a row carries
    /// the time and six coefficients per body.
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
        assert_eq!(
            forces_row(0.25, &forces),
            [0.25, 1.0, 1.5, 1.0, 2.0, 3.0, 4.0, 7.0, 7.5, 1.0, 2.0, 3.0, 4.0]
        );
    }

    /// The headers of `steps.csv` and `timings.csv` are the row structs' field names, in
    /// the order of the logs of earlier runs (a resumed run checks the header it finds);
    /// the split and merge columns of issue 10 come after the earlier ones, the count of
    /// particles that left through an open side (issue 8) after those, then the inlet's
    /// lanes (issue 11).
    #[test]
    fn log_headers_are_the_row_fields() {
        assert_eq!(
            header_of::<StepRow>().unwrap().join(","),
            "step,t,dt,particles,fluid_particles,free_surface,viscous_u_iters,\
             viscous_u_residual,viscous_v_iters,viscous_v_residual,pressure_iters,\
             pressure_residual,max_div,max_speed,fluid_volume,near_wall,min_wall_distance,\
             splits,merges,volume_before,volume_after_split,volume_after_merge,\
             momentum_x_before,momentum_y_before,momentum_x_after_split,\
             momentum_y_after_split,momentum_x_after_merge,momentum_y_after_merge,left_open,\
             inlet_lanes,surface_contacts"
        );
        assert_eq!(
            header_of::<TimingRow>().unwrap().join(","),
            "step,neighbours,free_surface,predictor,pressure,correction,shifting,total"
        );
    }
}
