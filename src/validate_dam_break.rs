//! `isph validate dam-break`: the collapse of a water column 1 wide and 2 high (issue 8,
//! item 2) at two or three resolutions, against Martin & Moyce (1952, n^2 = 2): surge
//! front, column height at the wall, fluid volume, free-surface pictures, pass/fail lines.
//! Writes `report.md`, `results.json` and figures; `--report-only` redraws from
//! results.json (the pictures are drawn during the run and kept).

use crate::config::{parse_case, resolved_toml, Case};
use crate::diagnostics::front;
use crate::io::atomic::{write_atomic, write_json_atomic};
use crate::kernel;
use crate::neighbours::CellGrid;
use crate::particles::{Kind, Particles};
use crate::plot::{Plot, Series, Style, PALETTE};
use crate::provenance::Provenance;
use crate::scheme::Simulation;
use crate::validate::fmt_opt;
pub use crate::validate::Criterion;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The case (validation/dam-break.toml), embedded so the command works from anywhere.
pub const CASE: &str = include_str!("../validation/dam-break.toml");
/// Martin & Moyce's front, with its provenance (validation/reference/).
pub const REFERENCE: &str = include_str!("../validation/reference/martin-moyce-1952.toml");

/// Default spacings: the two resolutions.
pub const DEFAULT_DX: [f64; 2] = [0.02, 0.01];
/// Simulated time between samples of front, height and volume (in sqrt(a/g)).
pub const SAMPLE_INTERVAL: f64 = 0.02;
/// Martin & Moyce times T at which the free surface is drawn, and the time after the
/// front reaches the far wall of the last picture.
pub const PICTURE_T: [f64; 3] = [1.0, 2.0, 3.0];
pub const AFTER_IMPACT_T: f64 = 1.0;
/// Fluid neighbours within 2h of a particle in the bulk (a lattice has 20; the two layers
/// under a surface have 12 and 17): the particles whose kernel sum measures compression.
pub const BULK_NEIGHBOURS: usize = 18;

/// Pass criteria of issue 8 ("Done when").
pub const FRONT_TOL: f64 = 0.10;
pub const FRONT_T_RANGE: (f64, f64) = (1.2, 3.5);
pub const CONVERGENCE_TOL: f64 = 0.03;
pub const VOLUME_TOL: f64 = 0.005;

#[derive(Debug, Clone)]
pub struct Options {
    pub dx: Vec<f64>,
    pub t_end: f64,
    pub out: PathBuf,
    pub quiet: bool,
    /// Set to the signal's number by SIGINT/SIGTERM (`isph validate`): each run stops
    /// after its step in progress, and the report is written for the time reached.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicUsize>>,
}

/// One sample of the state.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Sample {
    pub t: f64,
    /// Front distance from the left wall over a ([`front::ColumnMeasures`]).
    pub front: Option<f64>,
    /// Column height at the left wall over a.
    pub height: Option<f64>,
    /// Sum of the fluid particle volumes.
    pub volume: f64,
    /// Occupied volume: `volume` over the mean kernel sum of the bulk particles.
    pub occupied: Option<f64>,
}

/// One resolution's run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Run {
    pub dx: f64,
    pub h_over_dx: f64,
    pub re: f64,
    pub domain_x: [f64; 2],
    pub domain_y: [f64; 2],
    /// Column width a and height.
    pub column: [f64; 2],
    pub particles: usize,
    pub fluid_particles: usize,
    pub steps: usize,
    pub t_end: f64,
    pub t_reached: f64,
    /// None when it ran to t_end; else the error that stopped it.
    pub failure: Option<String>,
    /// A fluid particle crossed a wall (the failure says which).
    pub escaped: bool,
    /// Fluid particles that left through the open top (removed; the run went on).
    #[serde(default)]
    pub left_open: usize,
    pub wall_seconds: f64,
    pub samples: Vec<Sample>,
    /// Largest relative change of the particle volume sum over every step.
    pub max_volume_change: f64,
    /// Largest count of fluid particles nearer a wall than dx/4 in one step, and the
    /// smallest fluid-wall distance of the run.
    pub max_near_wall: usize,
    pub min_wall_distance: f64,
    /// When the front first reached the far wall.
    pub t_impact: Option<f64>,
    /// Free-surface pictures: (T, name; the files are NAME.svg and NAME.png).
    pub pictures: Vec<(f64, String)>,
    /// The code and case that made this run ([`Provenance`]); `None` in results written
    /// before it was recorded. The report prints this record, not the current binary's.
    #[serde(default)]
    pub provenance: Option<Provenance>,
}

/// Martin & Moyce's front series.
#[derive(Debug, Clone, Deserialize)]
pub struct RefSeries {
    pub label: String,
    pub a_inches: f64,
    pub t: Vec<f64>,
    pub z: Vec<f64>,
}

#[derive(Debug, Clone, Deserialize)]
struct RefFile {
    front: Vec<RefSeries>,
}

/// The reference series; the first is the comparison's (a = 2.25 in).
pub fn reference() -> Vec<RefSeries> {
    let r: RefFile = toml::from_str(REFERENCE).expect("martin-moyce-1952.toml parses");
    r.front
}

/// Time factor of Martin & Moyce: T = t sqrt(2 g / a).
fn t_scale(case: &Case) -> f64 {
    let g = case.physics.gravity[0].hypot(case.physics.gravity[1]);
    (2.0 * g / column(case)[0]).sqrt()
}

fn column(case: &Case) -> [f64; 2] {
    let f = &case.fluid[0];
    [f.x[1] - f.x[0], f.y[1] - f.y[0]]
}

/// Mean kernel sum sum_j V_j W_ij (j = i included) over fluid particles with at least
/// [`BULK_NEIGHBOURS`] fluid neighbours; about 1 at rest, larger where the particles have
/// crowded together. None when no particle is in the bulk.
pub fn bulk_kernel_sum(p: &Particles, grid: &CellGrid, counts: &[usize], h: f64) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    let r2 = (kernel::SUPPORT * h).powi(2);
    for i in 0..p.len() {
        if p.kind[i] != Kind::Fluid || counts[i] < BULK_NEIGHBOURS {
            continue;
        }
        let mut s = 0.0;
        grid.for_each_near(p.x[i], p.y[i], |j| {
            let j = j as usize;
            let (dx, dy) = (p.x[j] - p.x[i], p.y[j] - p.y[i]);
            let d2 = dx * dx + dy * dy;
            // Every kind: wall particles fill the support as fluid would.
            if d2 <= r2 {
                s += p.vol[j] * kernel::w(d2.sqrt(), h);
            }
        });
        sum += s;
        n += 1;
    }
    (n > 0).then(|| sum / n as f64)
}

fn sample(sim: &Simulation, a: [f64; 2]) -> Sample {
    let p = &sim.particles;
    let d = &sim.case.domain;
    let (h, dx) = (sim.params.h, sim.params.dx);
    let counts = front::body_counts(p, &sim.period, h);
    let m = front::ColumnMeasures::of(p, &counts, dx, d.x[0], d.y[0]);
    let grid = CellGrid::build(&p.x, &p.y, 2.0 * h, &sim.period);
    let volume: f64 = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(|i| p.vol[i])
        .sum();
    Sample {
        t: sim.t,
        front: m.front.map(|f| f / a[0]),
        height: m.height.map(|t| t / a[0]),
        volume,
        occupied: bulk_kernel_sum(p, &grid, &counts, h).map(|s| volume / s),
    }
}

/// Run one resolution; a failed step ends the run and is recorded, not returned.
pub fn run_one(dx: f64, opts: &Options) -> std::result::Result<Run, String> {
    let mut case = parse_case(CASE, "validation/dam-break.toml").map_err(|e| e.to_string())?;
    case.resolution.dx = dx;
    case.time.t_end = opts.t_end;
    let a = column(&case);
    let ts = t_scale(&case);
    let far_wall = case.domain.x[1] - case.domain.x[0];
    let mut sim = Simulation::new(case);
    let start = Instant::now();
    let mut samples = vec![sample(&sim, a)];
    let v0 = samples[0].volume;
    let (mut max_dv, mut max_near, mut min_wd) = (0.0f64, 0usize, f64::INFINITY);
    let (mut failure, mut escaped) = (None, false);
    let mut left_open = 0;
    let mut t_impact: Option<f64> = None;
    let mut pictures = Vec::new();
    let mut pending: Vec<f64> = PICTURE_T.to_vec();
    let mut next_sample = SAMPLE_INTERVAL;
    let mut last_log = 0.0;
    let tag = format!("dx {dx}");
    let stop_signal = || {
        let sig = opts
            .stop
            .as_ref()?
            .load(std::sync::atomic::Ordering::Relaxed);
        (sig != 0).then_some(sig)
    };
    while sim.t < opts.t_end - 1e-12 {
        if let Some(sig) = stop_signal() {
            let name = if sig == 15 { "SIGTERM" } else { "SIGINT" };
            failure = Some(format!(
                "interrupted by {name} at step {} (t = {:.4})",
                sim.step, sim.t
            ));
            break;
        }
        match sim.advance() {
            Ok(st) => {
                max_dv = max_dv.max((st.fluid_volume / v0 - 1.0).abs());
                max_near = max_near.max(st.near_wall);
                left_open += st.left_open;
                min_wd = min_wd.min(st.min_wall_distance);
            }
            Err(e) => {
                escaped = matches!(e, crate::scheme::StepError::Escaped { .. });
                failure = Some(format!("step {} (t = {:.4}): {e}", sim.step + 1, sim.t));
                break;
            }
        }
        let big_t = sim.t * ts;
        let picture_due = pending.first().is_some_and(|&tp| big_t >= tp);
        if sim.t >= next_sample - 1e-12 || picture_due {
            let s = sample(&sim, a);
            if t_impact.is_none() && s.front.is_some_and(|f| f * a[0] >= far_wall - dx) {
                t_impact = Some(sim.t);
                pending.push(big_t + AFTER_IMPACT_T);
                pending.sort_by(f64::total_cmp);
            }
            samples.push(s);
            next_sample = sim.t + SAMPLE_INTERVAL;
        }
        if picture_due {
            let tp = pending.remove(0);
            let name = format!("surface-dx{dx}-T{tp:.1}");
            crate::run::picture::write(&opts.out, &name, &sim).map_err(|e| e.to_string())?;
            pictures.push((big_t, name));
        }
        if !opts.quiet && sim.t - last_log >= 0.25 {
            last_log = sim.t;
            let s = samples.last().unwrap();
            eprintln!(
                "{tag}: t {:6.3} (T {:5.2})  front {}  height {}  min wall distance {:.2e}  {:.0} s",
                sim.t,
                big_t,
                fmt_opt(s.front, 3),
                fmt_opt(s.height, 3),
                min_wd,
                start.elapsed().as_secs_f64()
            );
        }
    }
    let p = &sim.particles;
    Ok(Run {
        dx,
        h_over_dx: sim.case.resolution.h_over_dx,
        re: sim.case.physics.re,
        domain_x: sim.case.domain.x,
        domain_y: sim.case.domain.y,
        column: a,
        particles: p.len(),
        fluid_particles: p.kind.iter().filter(|&&k| k == Kind::Fluid).count(),
        steps: sim.step,
        t_end: opts.t_end,
        t_reached: sim.t,
        failure,
        escaped,
        left_open,
        wall_seconds: start.elapsed().as_secs_f64(),
        samples,
        max_volume_change: max_dv,
        max_near_wall: max_near,
        min_wall_distance: min_wd,
        t_impact,
        pictures,
        provenance: Some(Provenance::of_this_build(
            &resolved_toml(&sim.case),
            &sim.backend_info(),
        )),
    })
}

/// Run every resolution (side by side) and write the report under `opts.out`.
pub fn dam_break(opts: &Options) -> std::result::Result<Vec<Run>, String> {
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| format!("cannot create {}: {e}", opts.out.display()))?;
    let mut runs: Vec<Run> = std::thread::scope(|s| {
        let handles: Vec<_> = opts
            .dx
            .iter()
            .map(|&dx| s.spawn(move || run_one(dx, opts)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("dam-break run panicked"))
            .collect::<std::result::Result<Vec<_>, _>>()
    })?;
    // Coarse to fine: the finest is last.
    runs.sort_by(|a, b| b.dx.total_cmp(&a.dx));
    write_json_atomic(&opts.out.join("results.json"), &runs).map_err(|e| e.to_string())?;
    write_report(&runs, &opts.out)?;
    Ok(runs)
}

/// Rewrite report.md and the figures from results.json.
pub fn report_only(out: &Path) -> std::result::Result<Vec<Run>, String> {
    let path = out.join("results.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let runs: Vec<Run> =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    write_report(&runs, out)?;
    Ok(runs)
}

/// T of a run (Martin & Moyce's time) at simulated time t.
fn big_t(r: &Run, t: f64) -> f64 {
    t * time_factor(r)
}

/// T / t = sqrt(2 g / a), with g = 1 of the case file (`t_scale` during the run).
fn time_factor(r: &Run) -> f64 {
    (2.0 / r.column[0]).sqrt()
}

/// Linear interpolation of a sampled quantity at T; None outside the samples or where
/// the quantity is missing at either end.
pub fn at_t(r: &Run, t_big: f64, q: impl Fn(&Sample) -> Option<f64>) -> Option<f64> {
    let s = &r.samples;
    let k = s.iter().position(|x| big_t(r, x.t) >= t_big)?;
    if k == 0 {
        return (big_t(r, s[0].t) == t_big).then(|| q(&s[0])).flatten();
    }
    let (t0, t1) = (big_t(r, s[k - 1].t), big_t(r, s[k].t));
    let (v0, v1) = (q(&s[k - 1])?, q(&s[k])?);
    Some(v0 + (v1 - v0) * (t_big - t0) / (t1 - t0))
}

/// The criteria on the runs (sorted coarse to fine).
pub fn criteria(runs: &[Run], mm: &RefSeries) -> Vec<Criterion> {
    let mut c = Vec::new();
    let Some(fine) = runs.last() else {
        return c;
    };
    let (lo, hi) = FRONT_T_RANGE;
    // 1. Front within 10% of Martin & Moyce at the finer dx.
    let mut worst: Option<(f64, f64)> = None;
    let mut missing = 0;
    for (&t, &z) in mm.t.iter().zip(&mm.z).filter(|(&t, _)| t >= lo && t <= hi) {
        match at_t(fine, t, |s| s.front) {
            Some(ours) => {
                let d = ours / z - 1.0;
                if worst.is_none_or(|(w, _)| d.abs() > w.abs()) {
                    worst = Some((d, t));
                }
            }
            None => missing += 1,
        }
    }
    c.push(Criterion {
        name: format!(
            "front within {:.0}% of Martin & Moyce at every point with {lo} <= T <= {hi} (dx = {})",
            100.0 * FRONT_TOL,
            fine.dx
        ),
        pass: missing == 0 && worst.is_some_and(|(d, _)| d.abs() <= FRONT_TOL),
        value: match worst {
            Some((d, t)) if missing == 0 => {
                format!("largest difference {:+.1}% at T = {t}", 100.0 * d)
            }
            Some((d, t)) => format!(
                "{missing} point(s) not reached; largest difference so far {:+.1}% at T = {t}",
                100.0 * d
            ),
            None => "no point of the range reached".into(),
        },
    });
    // 2. The two finest resolutions agree within 3% over the same range.
    if runs.len() >= 2 {
        let coarse = &runs[runs.len() - 2];
        let mut worst: Option<(f64, f64)> = None;
        let mut reached = true;
        let t_hi = big_t(fine, fine.t_reached).min(big_t(coarse, coarse.t_reached));
        if t_hi < hi {
            reached = false;
        }
        for s in &fine.samples {
            let t = big_t(fine, s.t);
            if t < lo || t > hi {
                continue;
            }
            if let (Some(zf), Some(zc)) = (s.front, at_t(coarse, t, |x| x.front)) {
                let d = zc / zf - 1.0;
                if worst.is_none_or(|(w, _)| d.abs() > w.abs()) {
                    worst = Some((d, t));
                }
            }
        }
        c.push(Criterion {
            name: format!(
                "fronts at dx = {} and {} within {:.0}% of each other for {lo} <= T <= {hi}",
                coarse.dx,
                fine.dx,
                100.0 * CONVERGENCE_TOL
            ),
            pass: reached && worst.is_some_and(|(d, _)| d.abs() <= CONVERGENCE_TOL),
            value: match worst {
                Some((d, t)) => format!(
                    "largest difference {:+.1}% at T = {t:.2}{}",
                    100.0 * d,
                    if reached {
                        ""
                    } else {
                        " (range not reached by both)"
                    }
                ),
                None => "no common samples in the range".into(),
            },
        });
    }
    // 3. Volume, 4. no particle escaping, 5. ran to the end: every run.
    for r in runs {
        let occ = max_occupied_change(r);
        c.push(Criterion {
            name: format!(
                "fluid volume within {:.1}% (dx = {}): particle volumes and occupied volume",
                100.0 * VOLUME_TOL,
                r.dx
            ),
            pass: r.max_volume_change <= VOLUME_TOL && occ.is_some_and(|o| o <= VOLUME_TOL),
            value: format!(
                "particle volumes {:.3}%, occupied volume {}",
                100.0 * r.max_volume_change,
                occ.map(|o| format!("{:.2}%", 100.0 * o))
                    .unwrap_or("n/a".into())
            ),
        });
        c.push(Criterion {
            name: format!("no particle escaping (dx = {})", r.dx),
            pass: !r.escaped && r.left_open == 0,
            value: if r.escaped {
                r.failure.clone().unwrap_or_default()
            } else if r.left_open > 0 {
                format!("{} left through the open top (removed)", r.left_open)
            } else {
                "none".into()
            },
        });
        c.push(Criterion {
            name: format!("runs to t = {} (dx = {})", r.t_end, r.dx),
            pass: r.failure.is_none(),
            value: match &r.failure {
                None => format!("t = {:.3} reached", r.t_reached),
                Some(f) => f.clone(),
            },
        });
    }
    c
}

/// Offsets in T tried by [`best_time_offset`]: 0 to `MAX_OFFSET` in steps of
/// `OFFSET_STEP` (a tenth of the digitisation's uncertainty, 0.05 in T).
pub const MAX_OFFSET: f64 = 0.5;
pub const OFFSET_STEP: f64 = 0.005;

/// The delay in T that best aligns a run's front with Martin & Moyce over
/// [`FRONT_T_RANGE`]: the dT minimising the largest |Z_ours(T - dT) / Z_MM(T) - 1|,
/// and that difference. A diagnostic, not a criterion: a constant dT is what a release
/// of the column slower than the instantaneous one of the simulation would leave (the
/// experiment's is not modelled). None where the run lacks a point of the range.
pub fn best_time_offset(r: &Run, mm: &RefSeries) -> Option<(f64, f64)> {
    let (lo, hi) = FRONT_T_RANGE;
    let points: Vec<(f64, f64)> =
        mm.t.iter()
            .zip(&mm.z)
            .filter(|(&t, _)| t >= lo && t <= hi)
            .map(|(&t, &z)| (t, z))
            .collect();
    let worst = |dt: f64| -> Option<f64> {
        points.iter().try_fold(0.0f64, |w, &(t, z)| {
            at_t(r, t - dt, |x| x.front).map(|ours| w.max((ours / z - 1.0).abs()))
        })
    };
    let steps = (MAX_OFFSET / OFFSET_STEP).round() as usize;
    (0..=steps)
        .filter_map(|k| {
            let dt = k as f64 * OFFSET_STEP;
            worst(dt).map(|w| (dt, w))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// Seconds per unit of T for Martin & Moyce's a = 2.25 in column: sqrt(a / 2g).
pub const MM_SECONDS_PER_T: f64 = 0.053_97;

/// Largest relative change of the occupied volume from its first sample.
fn max_occupied_change(r: &Run) -> Option<f64> {
    let v0 = r.samples.first()?.occupied?;
    r.samples
        .iter()
        .filter_map(|s| s.occupied)
        .map(|v| (v / v0 - 1.0).abs())
        .reduce(f64::max)
}

/// The command that regenerates a report whose runs share one t_end.
pub fn regenerate_command(runs: &[Run]) -> String {
    let dx: Vec<String> = runs.iter().map(|r| format!("--dx {}", r.dx)).collect();
    format!(
        "cargo run --release -- validate dam-break {} --t-end {} --out <this directory>",
        dx.join(" "),
        runs.first().map_or(8.0, |r| r.t_end)
    )
}

/// How to regenerate the report. Runs made to different t_end (a fine run cut short to
/// fit the time at hand) came from one command each, their `results.json` arrays joined
/// coarse to fine: say so rather than print one command that did not make them.
fn regenerate_sentence(runs: &[Run]) -> String {
    let same_end = runs.windows(2).all(|w| w[0].t_end == w[1].t_end);
    if same_end {
        return format!(
            "Regenerate with `{}`; `--report-only` redraws it from `results.json` (the free-surface pictures are drawn during the run).",
            regenerate_command(runs)
        );
    }
    let each: Vec<String> = runs
        .iter()
        .map(|r| {
            format!(
                "`cargo run --release -- validate dam-break --dx {} --t-end {} --out <dir {}>`",
                r.dx, r.t_end, r.dx
            )
        })
        .collect();
    format!(
        "The runs end at different t: each was made by its own command, {}, and their `results.json` arrays were joined (coarse first) into this directory's; `--report-only` redraws it from that file (the free-surface pictures are drawn during each run).",
        each.join(" and ")
    )
}

/// Markdown report.
pub fn report(runs: &[Run], figures: &[(String, String)]) -> String {
    let refs = reference();
    let mm = &refs[0];
    let mut s =
        String::from("# Dam break: collapse of a water column, against Martin & Moyce (1952)\n\n");
    s.push_str(&regenerate_sentence(runs));
    s.push_str("\n\n");
    if let Some(r) = runs.first() {
        s.push_str(&format!(
            "Case `validation/dam-break.toml`: a column {} wide and {} high at the left of a tank x in [{}, {}], y in [{}, {}] (walls left, right and bottom, open top), g = 1 downward, initial pressure hydrostatic, Re = sqrt(g a) a / nu = {} (Martin & Moyce's a = 2.25 in of water at 20 C; the calculation is in the case file), h/dx = {}. Units: a = g = rho = 1. Martin & Moyce's time is T = t sqrt(2 g / a), their front Z = z / a.\n\n",
            r.column[0], r.column[1], r.domain_x[0], r.domain_x[1], r.domain_y[0], r.domain_y[1], r.re, r.h_over_dx
        ));
    }
    s.push_str("## Pass criteria (issue 8)\n\n");
    for c in criteria(runs, mm) {
        s.push_str(&format!("- **{}** {}: {}\n", c.verdict(), c.name, c.value));
    }
    s.push_str("\n## Runs\n\n| dx | particles (fluid) | steps | t reached (T) | status | wall time | impact on the far wall (T) | max fluid particles < dx/4 from a wall | smallest fluid-wall distance / dx |\n|---|---|---|---|---|---|---|---|---|\n");
    for r in runs {
        s.push_str(&format!(
            "| {} | {} ({}) | {} | {:.3} ({:.2}) | {} | {:.0} s | {} | {} | {:.3} |\n",
            r.dx,
            r.particles,
            r.fluid_particles,
            r.steps,
            r.t_reached,
            big_t(r, r.t_reached),
            match &r.failure {
                None => "finished".to_string(),
                Some(f) => format!("stopped: {f}"),
            },
            r.wall_seconds,
            r.t_impact
                .map(|t| format!("{:.2}", big_t(r, t)))
                .unwrap_or("not reached".into()),
            r.max_near_wall,
            r.min_wall_distance / r.dx
        ));
    }
    s.push_str(&format!(
        "\nWall times were measured on whatever machine ran the study, the runs side by side.\n\n\
         **Front.** The largest x of a fluid particle with at least {} other fluid particles within the kernel support 2h, plus dx/2 (a particle stands for the square of side dx around it, so Z = 1 at t = 0), measured from the left wall (src/diagnostics/front.rs: a lone splash particle or a droplet of up to four does not count; a sheet two particles thick counts to its tip). \
         **Column height.** The highest such particle within 2 dx of the left wall, plus dx/2, over a. \
         **Volume.** The sum of the fluid particle volumes (constant per particle, so it changes only if particles are lost), and the occupied volume: that sum over the mean kernel sum sum_j V_j W_ij of the bulk particles (at least {} fluid neighbours), which falls when the particles spread apart and rises when they crowd (the compression an incompressible scheme should not have). \
         Sampled every {} in t.\n\n",
        front::MIN_NEIGHBOURS,
        BULK_NEIGHBOURS,
        SAMPLE_INTERVAL
    ));
    // Front table at the experiment's times.
    s.push_str(&format!(
        "## Front Z = z/a against T, reference {}\n\n| T | Martin & Moyce |",
        mm.label
    ));
    for r in runs {
        s.push_str(&format!(" isph dx = {} | difference |", r.dx));
    }
    s.push_str("\n|---|---|");
    for _ in runs {
        s.push_str("---|---|");
    }
    s.push('\n');
    // Only the points where the front still runs free (before the far wall).
    let free = runs.first().map_or(f64::INFINITY, |r| {
        (r.domain_x[1] - r.domain_x[0]) / r.column[0]
    });
    for (&t, &z) in mm.t.iter().zip(&mm.z).filter(|(_, &z)| z < free) {
        s.push_str(&format!("| {t} | {z} |"));
        for r in runs {
            match at_t(r, t, |x| x.front) {
                Some(v) => s.push_str(&format!(" {v:.3} | {:+.1}% |", 100.0 * (v / z - 1.0))),
                None => s.push_str(" - | - |"),
            }
        }
        s.push('\n');
    }
    s.push_str("\nThe reference is PySPH's digitisation of Martin & Moyce's Fig. 3 (validation/reference/martin-moyce-1952.md: source, commit, uncertainty about 0.05 in T and Z).\n\n");
    let (lo, hi) = FRONT_T_RANGE;
    s.push_str(&format!(
        "**Time offset** (a diagnostic, not a criterion). The delay dT that best aligns our front with Martin & Moyce's for {lo} <= T <= {hi} (the smallest largest |Z(T - dT) / Z_MM(T) - 1|, dT in 0 ... {MAX_OFFSET} by {OFFSET_STEP}); in seconds for their a = 2.25 in column, dT sqrt(a / 2g). The simulation releases the column at once; the experiment's release is not modelled.\n\n| dx | dT | seconds at a = 2.25 in | largest difference after the delay |\n|---|---|---|---|\n"
    ));
    for r in runs {
        match best_time_offset(r, mm) {
            Some((dt, w)) => s.push_str(&format!(
                "| {} | {dt:.3} | {:.1} ms | {:.1}% |\n",
                r.dx,
                1e3 * dt * MM_SECONDS_PER_T,
                100.0 * w
            )),
            None => s.push_str(&format!("| {} | - | - | range not reached |\n", r.dx)),
        }
    }
    s.push('\n');
    // Column height and volume at round T.
    s.push_str("## Column height at the left wall, and volume\n\nNo digitised Martin & Moyce column height with a documented source was found (validation/reference/martin-moyce-1952.md), so the height has no reference here.\n\n| T |");
    for r in runs {
        s.push_str(&format!(
            " height / a, dx = {} | occupied volume change, dx = {} |",
            r.dx, r.dx
        ));
    }
    s.push_str("\n|---|");
    for _ in runs {
        s.push_str("---|---|");
    }
    s.push('\n');
    let t_max = runs
        .iter()
        .map(|r| big_t(r, r.t_reached))
        .fold(0.0, f64::max);
    let n = (t_max / 0.5).floor() as usize;
    for k in 0..=n {
        let t = 0.5 * k as f64;
        s.push_str(&format!("| {t:.1} |"));
        for r in runs {
            let v0 = r.samples.first().and_then(|x| x.occupied);
            let occ = at_t(r, t, |x| x.occupied);
            s.push_str(&format!(
                " {} | {} |",
                fmt_opt(at_t(r, t, |x| x.height), 3),
                match (occ, v0) {
                    (Some(v), Some(v0)) => format!("{:+.2}%", 100.0 * (v / v0 - 1.0)),
                    _ => "-".into(),
                }
            ));
        }
        s.push('\n');
    }
    s.push('\n');
    s.push_str(&crate::provenance::markdown_section(
        runs.iter()
            .map(|r| (format!("dx = {}", r.dx), r.provenance.as_ref())),
    ));
    s.push_str("## Figures\n\n");
    for (name, caption) in figures {
        s.push_str(&crate::plot::markdown_figure(name, caption));
    }
    s
}

fn write_report(runs: &[Run], out: &Path) -> std::result::Result<(), String> {
    let figures = write_figures(runs, out).map_err(|e| e.to_string())?;
    let md = report(runs, &figures);
    write_atomic(&out.join("report.md"), md.as_bytes()).map_err(|e| e.to_string())
}

/// Front, height and volume against T; the free-surface pictures that exist.
fn write_figures(runs: &[Run], out: &Path) -> std::io::Result<Vec<(String, String)>> {
    let mut figs = Vec::new();
    let curve = |r: &Run, q: &dyn Fn(&Sample) -> Option<f64>| -> Vec<(f64, f64)> {
        r.samples
            .iter()
            .filter_map(|s| Some((big_t(r, s.t), q(s)?)))
            .collect()
    };
    let mut series: Vec<Series> = runs
        .iter()
        .enumerate()
        .map(|(k, r)| {
            Series::new(
                format!("isph dx = {}", r.dx),
                curve(r, &|s| s.front),
                Style::Line,
                PALETTE[k],
            )
        })
        .collect();
    for (k, m) in reference().iter().enumerate() {
        series.push(Series::new(
            m.label.clone(),
            m.t.iter().copied().zip(m.z.iter().copied()).collect(),
            Style::Markers,
            [[40, 40, 40], [150, 150, 150]][k.min(1)],
        ));
    }
    let plot = Plot {
        title: "Surge front".into(),
        x_label: "T = t sqrt(2g/a)".into(),
        y_label: "Z = z/a".into(),
        series,
        x_range: Some((0.0, 4.0)),
        y_range: Some((0.0, 6.5)),
    };
    plot.write(out, "front", 900, 600)?;
    figs.push((
        "front".into(),
        "Surge front Z = z/a against T; markers: Martin & Moyce (1952), n^2 = 2, two column sizes"
            .into(),
    ));
    let series = runs
        .iter()
        .enumerate()
        .map(|(k, r)| {
            Series::new(
                format!("isph dx = {}", r.dx),
                curve(r, &|s| s.height),
                Style::Line,
                PALETTE[k],
            )
        })
        .collect();
    let plot = Plot {
        title: "Column height at the left wall".into(),
        x_label: "T = t sqrt(2g/a)".into(),
        y_label: "height / a".into(),
        series,
        x_range: None,
        y_range: Some((0.0, 2.2)),
    };
    plot.write(out, "height", 900, 500)?;
    figs.push((
        "height".into(),
        "Column height at the left wall against T (no reference)".into(),
    ));
    let mut series = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        let v0 = r.samples.first().map_or(1.0, |s| s.volume);
        series.push(Series::new(
            format!("particle volumes, dx = {}", r.dx),
            curve(r, &|s| Some(100.0 * (s.volume / v0 - 1.0))),
            Style::Dashed,
            PALETTE[k],
        ));
        if let Some(o0) = r.samples.first().and_then(|s| s.occupied) {
            series.push(Series::new(
                format!("occupied volume, dx = {}", r.dx),
                curve(r, &|s| s.occupied.map(|o| 100.0 * (o / o0 - 1.0))),
                Style::Line,
                PALETTE[k],
            ));
        }
    }
    let plot = Plot {
        title: "Fluid volume".into(),
        x_label: "T = t sqrt(2g/a)".into(),
        y_label: "change (%)".into(),
        series,
        x_range: None,
        y_range: None,
    };
    plot.write(out, "volume", 900, 500)?;
    figs.push(("volume".into(), "Fluid volume change against T".into()));
    for r in runs {
        for (t, file) in &r.pictures {
            // Names were recorded with ".png" before the pictures came as SVG and PNG.
            let name = file.strip_suffix(".png").unwrap_or(file);
            if out.join(format!("{name}.svg")).exists() {
                figs.push((
                    name.to_string(),
                    format!(
                        "Particles at T = {t:.2} (t = {:.3}), dx = {}, coloured by speed",
                        t / time_factor(r),
                        r.dx
                    ),
                ));
            }
        }
    }
    Ok(figs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::particles::Periodicity;

    /// A run whose front is Z = 1 + T (so known at every T), sampled every 0.1 in T.
    fn run(dx: f64, slope: f64) -> Run {
        let k = (2.0f64).sqrt();
        let samples = (0..=40)
            .map(|i| {
                let t_big = 0.1 * i as f64;
                Sample {
                    t: t_big / k,
                    front: Some(1.0 + slope * t_big),
                    height: Some(2.0 - 0.3 * t_big),
                    volume: 2.0,
                    occupied: Some(2.0),
                }
            })
            .collect();
        Run {
            dx,
            h_over_dx: 1.3,
            re: 42700.0,
            domain_x: [0.0, 6.0],
            domain_y: [0.0, 4.0],
            column: [1.0, 2.0],
            particles: 100,
            fluid_particles: 50,
            steps: 10,
            t_end: 4.0 / k,
            t_reached: 4.0 / k,
            failure: None,
            escaped: false,
            left_open: 0,
            wall_seconds: 1.0,
            samples,
            max_volume_change: 0.0,
            max_near_wall: 0,
            min_wall_distance: 0.5 * dx,
            t_impact: None,
            pictures: vec![],
            provenance: None,
        }
    }

    /// The time offset recovers a known delay: a front that is Martin & Moyce's own,
    /// linearly interpolated, 0.2 earlier in T is best aligned by dT = 0.2 (to the
    /// offset grid), with a difference left that is only the interpolation's; a front
    /// exactly on the reference needs none.
    #[test]
    fn time_offset_recovers_a_known_delay() {
        let mm = &reference()[0];
        let z_mm = |t: f64| {
            let k = mm.t.iter().position(|&x| x >= t).unwrap().max(1);
            let (t0, t1, z0, z1) = (mm.t[k - 1], mm.t[k], mm.z[k - 1], mm.z[k]);
            z0 + (z1 - z0) * (t - t0) / (t1 - t0)
        };
        let k = (2.0f64).sqrt();
        let with_delay = |delay: f64| {
            let mut r = run(0.02, 1.0);
            r.samples = (0..=400)
                .map(|i| {
                    let t_big = 0.85 + 0.01 * i as f64;
                    Sample {
                        t: t_big / k,
                        front: Some(z_mm((t_big + delay).min(9.0))),
                        height: None,
                        volume: 2.0,
                        occupied: None,
                    }
                })
                .collect();
            r
        };
        let (dt, w) = best_time_offset(&with_delay(0.2), mm).unwrap();
        assert!((dt - 0.2).abs() <= OFFSET_STEP, "{dt}");
        // What is left is the samples' chords across the reference's corners: at most
        // 0.01 in T x the largest change of slope (about 1.5 per T) / 4, over Z >= 1.4;
        // a delay one grid step off leaves about 4e-3.
        assert!(w < 3e-3, "{w}");
        let (dt0, _) = best_time_offset(&with_delay(0.0), mm).unwrap();
        assert_eq!(dt0, 0.0);
    }

    /// The bulk kernel sum sees compression: a block squeezed to 98% of its spacing in x
    /// (the occupied area to 98%) raises it by 1/0.98 (to 0.2%: the lattice sum of the
    /// kernel varies a little with the spacing), and only bulk particles count.
    #[test]
    fn bulk_kernel_sum_measures_compression() {
        let dx = 0.02;
        let h = 1.3 * dx;
        let sum = |sx: f64| {
            let mut p = Particles::default();
            for j in 0..30 {
                for i in 0..30 {
                    p.push(Kind::Fluid, i as f64 * sx, j as f64 * dx, dx * dx, h);
                }
            }
            let fluid = vec![true; p.len()];
            let counts =
                front::fluid_neighbour_counts(&p.x, &p.y, &fluid, 2.0 * h, &Periodicity::none());
            // Bulk: (30 - 4)^2 particles (two layers at each edge excluded).
            assert_eq!(
                counts.iter().filter(|&&c| c >= BULK_NEIGHBOURS).count(),
                26 * 26
            );
            let grid = CellGrid::build(&p.x, &p.y, 2.0 * h, &Periodicity::none());
            bulk_kernel_sum(&p, &grid, &counts, h).unwrap()
        };
        let (c0, c1) = (sum(dx), sum(0.98 * dx));
        // The Wendland C2 lattice sum at h = 1.3 dx is 1.0105, not 1: only ratios are used.
        assert!((c0 - 1.0105).abs() < 1e-3, "{c0}");
        assert!((c1 / c0 * 0.98 - 1.0).abs() < 2e-3, "{c0} {c1}");
    }

    /// The reference parses: two series, equal lengths, T increasing; the first is the
    /// a = 2.25 in column.
    #[test]
    fn reference_parses_with_its_series() {
        let r = reference();
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].a_inches, 2.25);
        for s in &r {
            assert_eq!(s.t.len(), s.z.len());
            assert!(s.t.windows(2).all(|w| w[1] > w[0]));
        }
        assert_eq!((r[0].t[1], r[0].z[1]), (1.219, 1.474));
    }

    /// Interpolation in T is linear between samples and None beyond them.
    #[test]
    fn interpolates_at_experiment_times() {
        let r = run(0.02, 1.0);
        assert!((at_t(&r, 1.219, |s| s.front).unwrap() - 2.219).abs() < 1e-9);
        assert_eq!(at_t(&r, 4.5, |s| s.front), None);
        assert!((at_t(&r, 0.0, |s| s.front).unwrap() - 1.0).abs() < 1e-12);
    }

    /// The criteria: against a reference Z = 1 + T a run on it passes, one 20% ahead
    /// fails; two runs 1% apart agree, 5% apart do not; a lost particle and an escape fail.
    #[test]
    fn criteria_pass_and_fail_as_stated() {
        let mm = RefSeries {
            label: "line".into(),
            a_inches: 2.25,
            t: vec![1.0, 1.5, 2.5, 3.4, 3.8],
            z: vec![2.0, 2.5, 3.5, 4.4, 4.8],
        };
        let c = criteria(&[run(0.02, 1.01), run(0.01, 1.0)], &mm);
        assert!(c.iter().all(|c| c.pass), "{c:?}");
        assert!(c[0].value.contains("+0.0%"), "{c:?}");
        // 20% ahead at the finer dx: Z = 1.2 (1 + T).
        let mut fast = run(0.01, 1.0);
        for s in &mut fast.samples {
            s.front = s.front.map(|z| 1.2 * z);
        }
        let c = criteria(&[run(0.02, 1.0), fast.clone()], &mm);
        assert!(!c[0].pass && c[0].value.contains("+20.0%"), "{c:?}");
        assert!(!c[1].pass, "{c:?}");
        // Lost volume and an escape.
        let mut bad = run(0.01, 1.0);
        bad.max_volume_change = 0.01;
        bad.escaped = true;
        bad.failure = Some("fluid particle 3 left the domain through the bottom wall".into());
        let c = criteria(&[bad], &mm);
        let fails: Vec<&str> = c
            .iter()
            .filter(|c| !c.pass)
            .map(|c| c.name.as_str())
            .collect();
        assert_eq!(fails.len(), 3, "{c:?}");
        assert!(
            c.iter().any(|c| !c.pass && c.value.contains("bottom wall")),
            "{c:?}"
        );
    }

    /// The report has the pass lines, the table at the experiment's times with our value
    /// and the difference, and the regenerate command.
    #[test]
    fn report_has_table_criteria_and_command() {
        let md = report(&[run(0.02, 1.0), run(0.01, 1.0)], &[]);
        // At T = 1.219 ours is 2.219 against 1.474: +50.5%.
        assert!(
            md.contains("| 1.219 | 1.474 | 2.219 | +50.5% | 2.219 | +50.5% |"),
            "{md}"
        );
        assert!(md.contains("- **FAIL** front within 10%"), "{md}");
        assert!(
            md.contains("- **PASS** fronts at dx = 0.02 and 0.01 within 3%"),
            "{md}"
        );
        assert!(
            md.contains("validate dam-break --dx 0.02 --dx 0.01 --t-end"),
            "{md}"
        );
        assert!(
            md.contains("| 1.0 | 1.700 | +0.00% | 1.700 | +0.00% |"),
            "{md}"
        );
    }

    /// Runs to different t_end: the report names each run's own command, not one
    /// command with the first run's t_end (which would not remake the finer run).
    #[test]
    fn report_names_each_command_when_the_runs_end_apart() {
        let (mut coarse, mut fine) = (run(0.02, 1.0), run(0.01, 1.0));
        coarse.t_end = 8.0;
        fine.t_end = 3.0;
        let md = report(&[coarse, fine], &[]);
        assert!(
            md.contains("validate dam-break --dx 0.02 --t-end 8 --out <dir 0.02>"),
            "{md}"
        );
        assert!(
            md.contains("validate dam-break --dx 0.01 --t-end 3 --out <dir 0.01>"),
            "{md}"
        );
        assert!(!md.contains("--dx 0.02 --dx 0.01"), "{md}");
    }
}
