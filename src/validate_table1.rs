//! `isph validate table1`: the particle-independence study of the paper's Table 1
//! (issue 11 item 10): the cylinder below a free surface at Re = 180, Fr = 0.3, H/D = 1.0
//! (`validation/table1.toml`) at a list of particle spacings, against Reichl's (2001)
//! finite-volume mean Cl and Cd and the paper's own ISPH column
//! (`validation/reference/table1.toml`).
//!
//! Each resolution is an ordinary `isph run` of the case into `OUT/dx<DX>/` (so every run
//! has its `forces.csv`, `surface.csv`, `summary.json`, frames and checkpoints, and can be
//! continued with `isph run --resume`); the runs go one after the other, as each uses
//! every core. From each the study takes the summary's force and surface statistics (the
//! last half of the record by time) and, from `forces.csv` and `surface.csv`, the
//! free-surface profile over the case's probes at the largest and the smallest lift of
//! that window (the paper's Fig. 8). It writes `results.json`, `report.md` (the table,
//! the differences in %, the pass/fail lines of issue 11, wall time per case and the
//! provenance) and the profile figure `surface-profile.svg`/`.png`; `--report-only`
//! redraws them from `results.json`.

use crate::config::{parse_case, Case};
use crate::io::atomic::{write_atomic, write_json_atomic};
use crate::plot::{markdown_figure, Plot, Series as Curve, Style, PALETTE};
use crate::provenance::Provenance;
use crate::run::{run_case, RunError, RunOptions, RunStatus, RunSummary};
use crate::validate::fmt_opt;
pub use crate::validate::Criterion;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The case, embedded so the command works from anywhere.
pub const CASE: &str = include_str!("../validation/table1.toml");
/// Reichl's values and the paper's column, with their source.
pub const REFERENCE: &str = include_str!("../validation/reference/table1.toml");

/// Default spacings dx/D: three resolutions, the finest at the 0.04 (uniform
/// particles; the paper's finest, 0.015-0.03, is inside refinement zones).
pub const DEFAULT_DX: [f64; 3] = [0.08, 0.06, 0.04];
/// Default end time: about 20 shedding periods at St 0.2, the last half averaged.
pub const DEFAULT_T_END: f64 = 100.0;

/// Pass criteria of issue 11 ("Done when"): at the finest resolution mean Cd within 4% and
/// mean Cl within 10% of Reichl's.
pub const CD_TOL: f64 = 0.04;
pub const CL_TOL: f64 = 0.10;

#[derive(Debug, Clone)]
pub struct Options {
    pub dx: Vec<f64>,
    pub t_end: f64,
    pub out: PathBuf,
    pub quiet: bool,
}

/// Reichl's values.
#[derive(Debug, Clone, Deserialize)]
pub struct Reichl {
    pub source: String,
    pub cl: f64,
    pub cd: f64,
}

/// One row of the paper's column.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct PaperRow {
    pub dx: f64,
    pub cl: f64,
    pub cd: f64,
}

/// `validation/reference/table1.toml`.
#[derive(Debug, Clone, Deserialize)]
pub struct Reference {
    pub reichl: Reichl,
    pub paper: Vec<PaperRow>,
}

/// The reference values built in.
pub fn reference() -> Reference {
    toml::from_str(REFERENCE).expect("validation/reference/table1.toml parses")
}

/// The free-surface profile at one instant: the probes' x (sorted) and the surface height
/// less the still-water level there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Profile {
    pub t: f64,
    pub cl: f64,
    pub x: Vec<f64>,
    pub eta: Vec<f64>,
}

/// One resolution's run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Run {
    pub dx: f64,
    /// The run's directory, relative to the report's.
    pub dir: String,
    pub particles: usize,
    pub fluid_particles: usize,
    pub steps: usize,
    pub t_end: f64,
    pub t_reached: f64,
    /// `finished`, `diverged` or `interrupted` (summary.json's status).
    pub status: String,
    /// Why it stopped early, if it did.
    pub failure: Option<String>,
    pub mean_cd: Option<f64>,
    pub mean_cl: Option<f64>,
    pub cl_amplitude: Option<f64>,
    pub lift_frequency: Option<f64>,
    pub surface_frequency: Option<f64>,
    /// The still-water level the profiles are measured from (the case's fluid top).
    pub still_water: f64,
    pub wall_seconds: f64,
    /// The profiles at the largest and smallest lift of the averaging window.
    pub peak: Option<Profile>,
    pub trough: Option<Profile>,
    pub provenance: Option<Provenance>,
}

/// The case at spacing `dx` to `t_end`.
pub fn case(dx: f64, t_end: f64) -> Result<Case, String> {
    let mut case = parse_case(CASE, "validation/table1.toml").map_err(|e| e.to_string())?;
    case.resolution.dx = dx;
    case.time.t_end = t_end;
    Ok(case)
}

/// What a run's logs give the study: `forces.csv`'s (t, cl) rows, the probes' x (from
/// `surface.csv`'s header `eta_x<X>`) and `surface.csv`'s rows.
struct Series {
    forces: Vec<[f64; 2]>,
    xs: Vec<f64>,
    surface: Vec<Vec<f64>>,
}

/// The [`Series`] of the run in `dir`.
fn read_series(dir: &Path) -> Result<Series, String> {
    let read = |name: &str| -> Result<(Vec<String>, Vec<Vec<f64>>), String> {
        let path = dir.join(name);
        let mut rdr = ::csv::ReaderBuilder::new()
            .trim(::csv::Trim::All)
            .from_path(&path)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let header: Vec<String> = rdr
            .headers()
            .map_err(|e| format!("{}: {e}", path.display()))?
            .iter()
            .map(String::from)
            .collect();
        let mut rows = Vec::new();
        for r in rdr.records() {
            let r = r.map_err(|e| format!("{}: {e}", path.display()))?;
            let row: Result<Vec<f64>, _> = r.iter().map(str::parse::<f64>).collect();
            rows.push(row.map_err(|e| format!("{}: {e}", path.display()))?);
        }
        Ok((header, rows))
    };
    let (fh, frows) = read("forces.csv")?;
    let cl = fh
        .iter()
        .position(|c| c == "cl")
        .ok_or("forces.csv has no `cl`")?;
    let forces = frows.iter().map(|r| [r[0], r[cl]]).collect();
    let (sh, srows) = read("surface.csv")?;
    let xs: Result<Vec<f64>, String> = sh[1..]
        .iter()
        .map(|c| {
            c.strip_prefix("eta_x")
                .and_then(|x| x.parse().ok())
                .ok_or_else(|| format!("surface.csv: column `{c}` is not `eta_x<X>`"))
        })
        .collect();
    Ok(Series {
        forces,
        xs: xs?,
        surface: srows,
    })
}

/// The profiles at the largest and smallest Cl over the last half (by time) of the
/// record: `forces` rows (t, cl), `surface` rows (t, heights at `xs`), one row per step
/// each; the heights less `still_water`, sorted by x.
pub fn lift_extreme_profiles(
    forces: &[[f64; 2]],
    xs: &[f64],
    surface: &[Vec<f64>],
    still_water: f64,
) -> (Option<Profile>, Option<Profile>) {
    let (Some(first), Some(last)) = (forces.first(), forces.last()) else {
        return (None, None);
    };
    let t0 = last[0] - 0.5 * (last[0] - first[0]);
    let window = forces.iter().filter(|r| r[0] >= t0 && r[1].is_finite());
    let pick = |better: fn(f64, f64) -> bool| {
        window.clone().fold(None::<[f64; 2]>, |best, r| match best {
            Some(b) if !better(r[1], b[1]) => Some(b),
            _ => Some(*r),
        })
    };
    let profile = |at: Option<[f64; 2]>| -> Option<Profile> {
        let [t, cl] = at?;
        // The surface row of the same step: the same t, or the nearest.
        let row = surface
            .iter()
            .min_by(|a, b| (a[0] - t).abs().total_cmp(&(b[0] - t).abs()))?;
        let mut pts: Vec<(f64, f64)> = xs
            .iter()
            .zip(&row[1..])
            .map(|(&x, &h)| (x, h - still_water))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        Some(Profile {
            t: row[0],
            cl,
            x: pts.iter().map(|p| p.0).collect(),
            eta: pts.iter().map(|p| p.1).collect(),
        })
    };
    (profile(pick(|a, b| a > b)), profile(pick(|a, b| a < b)))
}

/// Run the case at `dx` into `OUT/dx<DX>/` and collect its numbers.
pub fn run_one(dx: f64, opts: &Options) -> Result<Run, String> {
    let case = case(dx, opts.t_end)?;
    let still_water = case.fluid.iter().map(|f| f.y[1]).fold(f64::MIN, f64::max);
    let dir = format!("dx{dx}");
    let out = opts.out.join(&dir);
    let run_opts = RunOptions {
        out: out.clone(),
        force: true,
        quiet: opts.quiet,
        ..RunOptions::default()
    };
    let (summary, failure): (RunSummary, Option<String>) = match run_case(case, &run_opts) {
        Ok(s) => (s, None),
        Err(e) => {
            let msg = e.to_string();
            match e {
                RunError::Diverged { summary, .. } | RunError::Interrupted { summary, .. } => {
                    (*summary, Some(msg))
                }
                other => return Err(other.to_string()),
            }
        }
    };
    let logs = read_series(&out)?;
    let (peak, trough) = lift_extreme_profiles(&logs.forces, &logs.xs, &logs.surface, still_water);
    Ok(Run {
        dx,
        dir,
        particles: summary.particles,
        fluid_particles: summary.fluid_particles,
        steps: summary.steps,
        t_end: opts.t_end,
        t_reached: summary.t_end,
        status: match summary.status {
            RunStatus::Finished => "finished",
            RunStatus::Diverged => "diverged",
            RunStatus::Interrupted => "interrupted",
        }
        .into(),
        failure,
        mean_cd: summary.mean_cd,
        mean_cl: summary.mean_cl,
        cl_amplitude: summary.cl_amplitude,
        lift_frequency: summary.lift_frequency,
        surface_frequency: summary.surface.as_ref().and_then(|s| s.surface_frequency),
        still_water,
        wall_seconds: summary.wall_seconds,
        peak,
        trough,
        provenance: summary.provenance,
    })
}

/// Run every resolution, coarse to fine, and write the report under `opts.out`.
pub fn table1(opts: &Options) -> Result<Vec<Run>, String> {
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| format!("cannot create {}: {e}", opts.out.display()))?;
    let mut dx = opts.dx.clone();
    dx.sort_by(|a, b| b.total_cmp(a));
    let mut runs = Vec::new();
    for d in dx {
        if !opts.quiet {
            eprintln!(
                "table1: dx {d} to t = {} -> {}",
                opts.t_end,
                opts.out.display()
            );
        }
        runs.push(run_one(d, opts)?);
        // Written after each run, so a study stopped part-way keeps what it has.
        write_json_atomic(&opts.out.join("results.json"), &runs).map_err(|e| e.to_string())?;
    }
    write_report(&runs, &opts.out)?;
    Ok(runs)
}

/// Rewrite report.md and the figure from results.json.
pub fn report_only(out: &Path) -> Result<Vec<Run>, String> {
    let path = out.join("results.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let runs: Vec<Run> =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    write_report(&runs, out)?;
    Ok(runs)
}

/// Signed difference of `v` from `reference` in % of |reference|.
pub fn diff_percent(v: f64, reference: f64) -> f64 {
    100.0 * (v - reference) / reference.abs()
}

/// Issue 11's criteria on `runs` (coarse to fine, as [`table1`] orders them).
pub fn criteria(runs: &[Run], r: &Reference) -> Vec<Criterion> {
    let mut out = Vec::new();
    let finest = runs.iter().min_by(|a, b| a.dx.total_cmp(&b.dx));
    for (name, get, reference, tol) in [
        (
            "mean Cd",
            (|r: &Run| r.mean_cd) as fn(&Run) -> Option<f64>,
            r.reichl.cd,
            CD_TOL,
        ),
        ("mean Cl", |r: &Run| r.mean_cl, r.reichl.cl, CL_TOL),
    ] {
        let at = finest.and_then(|f| get(f).map(|v| (f.dx, v)));
        out.push(Criterion {
            name: format!(
                "{name} within {:.0}% of Reichl's {reference} at the finest dx",
                100.0 * tol
            ),
            pass: at.is_some_and(|(_, v)| (diff_percent(v, reference) / 100.0).abs() <= tol)
                && finest.is_some_and(|f| f.failure.is_none()),
            value: match at {
                Some((dx, v)) => format!("{v:.4} at dx {dx} ({:+.1}%)", diff_percent(v, reference)),
                None => "no value".into(),
            },
        });
        let mut sorted: Vec<&Run> = runs.iter().collect();
        sorted.sort_by(|a, b| b.dx.total_cmp(&a.dx));
        let diffs: Option<Vec<f64>> = sorted
            .iter()
            .map(|r| get(r).map(|v| diff_percent(v, reference).abs()))
            .collect();
        let toward = diffs
            .as_ref()
            .is_some_and(|d| d.len() >= 2 && d.windows(2).all(|w| w[1] <= w[0]));
        out.push(Criterion {
            name: format!("{name} moves toward Reichl's as dx falls"),
            pass: toward,
            value: match &diffs {
                Some(d) => d
                    .iter()
                    .map(|x| format!("{x:.1}%"))
                    .collect::<Vec<_>>()
                    .join(" -> "),
                None => "a run without a value".into(),
            },
        });
    }
    out
}

/// The command that regenerates the study.
pub fn regenerate_command(runs: &[Run]) -> String {
    let dx: Vec<String> = runs.iter().map(|r| format!("--dx {}", r.dx)).collect();
    format!(
        "cargo run --release -- validate table1 {} --t-end {} --out <this directory>",
        dx.join(" "),
        runs.first().map_or(DEFAULT_T_END, |r| r.t_end)
    )
}

/// `v` with `digits` decimals and its difference from `reference`.
fn with_diff(v: Option<f64>, reference: f64, digits: usize) -> (String, String) {
    match v {
        Some(v) => (
            format!("{v:.digits$}"),
            format!("{:+.1}%", diff_percent(v, reference)),
        ),
        None => ("n/a".into(), "".into()),
    }
}

/// Markdown report.
pub fn report(runs: &[Run], figures: &[(String, String)]) -> String {
    let r = reference();
    let mut s = String::from(
        "# Table 1: a cylinder below a free surface, Re = 180, Fr = 0.3, H/D = 1.0\n\n",
    );
    s.push_str(
        "The particle-independence study of Moballa, Chern & Borthwick (2020), Table 1: \
         `validation/table1.toml` (inlet 25 D upstream, outlet 30 D behind the cylinder, \
         a no-slip bed 6 D below it, uniform particles, absorption layers of 5 D at both \
         ends). Forces integrate the pressure less the still-water hydrostatic pressure \
         (buoyancy excluded) plus the viscous stress; means and lift statistics over the \
         last half of each run by time. Differences are (ours - reference) / |reference|.\n\n",
    );
    s.push_str(&format!("Regenerate: `{}`\n\n", regenerate_command(runs)));
    s.push_str(
        "| dx/D | particles | steps | t reached | mean Cl | vs Reichl | mean Cd | vs Reichl | \
         Cl amplitude | f lift | f surface | wall time (s) |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for run in runs {
        let (cl, dcl) = with_diff(run.mean_cl, r.reichl.cl, 4);
        let (cd, dcd) = with_diff(run.mean_cd, r.reichl.cd, 3);
        s.push_str(&format!(
            "| {} | {} | {} | {:.2}{} | {cl} | {dcl} | {cd} | {dcd} | {} | {} | {} | {:.0} |\n",
            run.dx,
            run.particles,
            run.steps,
            run.t_reached,
            if run.failure.is_some() {
                format!(" ({})", run.status)
            } else {
                String::new()
            },
            fmt_opt(run.cl_amplitude, 4),
            fmt_opt(run.lift_frequency, 4),
            fmt_opt(run.surface_frequency, 4),
            run.wall_seconds
        ));
    }
    s.push_str(&format!(
        "| Reichl (2001) | | | | {} | | {} | | | | | |\n\n",
        r.reichl.cl, r.reichl.cd
    ));
    s.push_str(&format!(
        "Reference: {} (`validation/reference/table1.toml`).\n\n",
        r.reichl.source
    ));
    s.push_str("The paper's ISPH (Table 1; three particle sizes, dx/D the finest):\n\n");
    s.push_str("| dx/D | mean Cl | vs Reichl | mean Cd | vs Reichl |\n|---|---|---|---|---|\n");
    for p in &r.paper {
        s.push_str(&format!(
            "| {} | {} | {:+.1}% | {} | {:+.1}% |\n",
            p.dx,
            p.cl,
            diff_percent(p.cl, r.reichl.cl),
            p.cd,
            diff_percent(p.cd, r.reichl.cd)
        ));
    }
    s.push_str("\n## Criteria (issue 11)\n\n");
    for c in criteria(runs, &r) {
        s.push_str(&format!("- **{}** {}: {}\n", c.verdict(), c.name, c.value));
    }
    let paper_cl: Vec<String> = r
        .paper
        .iter()
        .map(|p| format!("{:.1}%", diff_percent(p.cl, r.reichl.cl).abs()))
        .collect();
    s.push_str(&format!(
        "\nThe paper's own Cl difference goes {} as dx falls from {} to {}: it moves away \
         from Reichl's again at the finest spacing, so its column does not converge to \
         Reichl's monotonically either.\n",
        paper_cl.join(" -> "),
        r.paper.first().map_or(0.0, |p| p.dx),
        r.paper.last().map_or(0.0, |p| p.dx)
    ));
    for run in runs.iter().filter(|r| r.failure.is_some()) {
        s.push_str(&format!(
            "\ndx {} stopped early: {}\n",
            run.dx,
            run.failure.as_deref().unwrap_or("")
        ));
    }
    if !figures.is_empty() {
        s.push_str("\n## Free surface near the cylinder\n\n");
        for (name, caption) in figures {
            s.push_str(&markdown_figure(name, caption));
        }
    }
    s.push('\n');
    s.push_str(&crate::provenance::markdown_section(
        runs.iter()
            .map(|r| (format!("dx = {}", r.dx), r.provenance.as_ref())),
    ));
    s
}

fn write_report(runs: &[Run], out: &Path) -> Result<(), String> {
    let figures = write_figures(runs, out).map_err(|e| e.to_string())?;
    let md = report(runs, &figures);
    write_atomic(&out.join("report.md"), md.as_bytes()).map_err(|e| e.to_string())
}

/// The free-surface profiles at the lift peak and trough of the finest run that has them
/// (cf. the paper's Fig. 8).
fn write_figures(runs: &[Run], out: &Path) -> std::io::Result<Vec<(String, String)>> {
    let Some(run) = runs
        .iter()
        .filter(|r| r.peak.is_some() && r.trough.is_some())
        .min_by(|a, b| a.dx.total_cmp(&b.dx))
    else {
        return Ok(Vec::new());
    };
    let series: Vec<Curve> = [(&run.peak, "lift peak"), (&run.trough, "lift trough")]
        .iter()
        .enumerate()
        .filter_map(|(k, (p, what))| {
            let p = p.as_ref()?;
            Some(Curve::new(
                format!("{what}, t = {:.2}, Cl = {:.3}", p.t, p.cl),
                p.x.iter().copied().zip(p.eta.iter().copied()).collect(),
                Style::LineMarkers,
                PALETTE[k],
            ))
        })
        .collect();
    let plot = Plot {
        title: format!("Free surface near the cylinder, dx/D = {}", run.dx),
        x_label: "x / D (cylinder centre at 0)".into(),
        y_label: "elevation above still water / D".into(),
        series,
        x_range: None,
        y_range: None,
    };
    plot.write(out, "surface-profile", 900, 450)?;
    Ok(vec![(
        "surface-profile".into(),
        format!(
            "Free-surface elevation at the largest and the smallest lift of the averaging \
             window, dx/D = {} (cf. the paper's Fig. 8, which is at Re 180, Fr 0.35, \
             H/D 0.55)",
            run.dx
        ),
    )])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic run (no solver): Cl and Cd as given, two profiles.
    fn run(dx: f64, cl: f64, cd: f64) -> Run {
        let profile = |t: f64, a: f64| Profile {
            t,
            cl: a,
            x: vec![-1.0, 0.0, 1.0, 2.0],
            eta: vec![0.0, -0.05 * a, 0.02, 0.01],
        };
        Run {
            dx,
            dir: format!("dx{dx}"),
            particles: 1000,
            fluid_particles: 900,
            steps: 10,
            t_end: 100.0,
            t_reached: 100.0,
            status: "finished".into(),
            failure: None,
            mean_cd: Some(cd),
            mean_cl: Some(cl),
            cl_amplitude: Some(0.3),
            lift_frequency: Some(0.21),
            surface_frequency: Some(0.21),
            still_water: 8.0,
            wall_seconds: 12.0,
            peak: Some(profile(80.0, 0.2)),
            trough: Some(profile(82.5, -0.4)),
            provenance: None,
        }
    }

    /// The built-in reference is the paper's Table 1, and the case parses with its probes.
    #[test]
    fn reference_and_case() {
        let r = reference();
        assert_eq!((r.reichl.cl, r.reichl.cd), (-0.1242, 1.54));
        assert_eq!(r.paper.len(), 4);
        assert_eq!(
            (r.paper[2].dx, r.paper[2].cl, r.paper[2].cd),
            (0.018, -0.1243, 1.50)
        );
        let c = case(0.08, 1.0).unwrap();
        assert_eq!(
            (c.resolution.dx, c.time.t_end, c.physics.re),
            (0.08, 1.0, 180.0)
        );
        // Fr = U / sqrt(g D) = 0.3; H = still water - apex = 1; inlet 25 D up, outlet 30 down.
        assert!((1.0 / (-c.physics.gravity[1]).sqrt() - 0.3).abs() < 1e-12);
        let crate::config::Body::Circle { centre, diameter } = c.bodies[0].clone();
        assert_eq!(c.fluid[0].y[1] - (centre[1] + 0.5 * diameter), 1.0);
        assert_eq!(
            (centre[0] - c.domain.x[0], c.domain.x[1] - centre[0]),
            (25.0, 30.0)
        );
        assert_eq!(c.output.surface_probes[0], 2.0);
    }

    /// Synthetic results converging on Reichl's: the criteria pass; the differences are
    /// in the table with their sign; a finest Cd 5% off fails; a run that diverged fails
    /// the finest-resolution lines; the report and figure are written and redrawn by
    /// --report-only byte for byte.
    #[test]
    fn report_of_synthetic_results() {
        let runs = vec![
            run(0.08, -0.10, 1.45),
            run(0.06, -0.11, 1.50),
            run(0.04, -0.12, 1.53),
        ];
        let r = reference();
        let c = criteria(&runs, &r);
        assert_eq!(c.len(), 4);
        assert!(c.iter().all(|c| c.pass), "{c:?}");
        let md = report(&runs, &[]);
        // (1.53 - 1.54) / 1.54 = -0.6%; (-0.12 + 0.1242) / 0.1242 = +3.4%.
        assert!(
            md.contains("| 0.04 | 1000 | 10 | 100.00 | -0.1200 | +3.4% | 1.530 | -0.6% |"),
            "{md}"
        );
        assert!(
            md.contains("| 0.018 | -0.1243 | -0.1% | 1.5 | -2.6% |"),
            "{md}"
        );
        assert!(md.contains("6.4% -> 0.3% -> 0.1% -> 2.8%"), "{md}");
        assert!(md.contains("**PASS** mean Cd within 4%"), "{md}");

        let mut off = runs.clone();
        off[2].mean_cd = Some(1.54 * 1.05);
        let c = criteria(&off, &r);
        assert!(!c[0].pass && !c[1].pass, "{c:?}");
        let mut failed = runs.clone();
        failed[2].failure = Some("step 9: diverged".into());
        assert!(!criteria(&failed, &r)[0].pass);
        assert!(report(&failed, &[]).contains("dx 0.04 stopped early: step 9: diverged"));

        let dir = crate::io::test_dir("table1-report");
        write_json_atomic(&dir.join("results.json"), &runs).unwrap();
        write_report(&runs, &dir).unwrap();
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
        assert!(md.contains("surface-profile.svg"), "{md}");
        let svg = std::fs::read(dir.join("surface-profile.svg")).unwrap();
        assert!(dir.join("surface-profile.png").is_file());
        assert_eq!(report_only(&dir).unwrap(), runs);
        assert_eq!(std::fs::read_to_string(dir.join("report.md")).unwrap(), md);
        assert_eq!(std::fs::read(dir.join("surface-profile.svg")).unwrap(), svg);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The profiles are taken at the largest and smallest Cl of the last half of the
    /// record (not the larger transient of the first half), from the surface row of the
    /// same step, less the still-water level, sorted by x.
    #[test]
    fn profiles_at_the_lift_extremes_of_the_window() {
        let forces: Vec<[f64; 2]> = (0..=100)
            .map(|k| {
                let t = k as f64;
                let start = if t < 40.0 { 5.0 } else { 0.0 };
                [t, (0.3 * t).sin() + start]
            })
            .collect();
        let xs = [2.0, -1.0, 0.5];
        let surface: Vec<Vec<f64>> = forces
            .iter()
            .map(|r| vec![r[0], 8.0 + r[1], 8.1, 7.9])
            .collect();
        let (peak, trough) = lift_extreme_profiles(&forces, &xs, &surface, 8.0);
        let (peak, trough) = (peak.unwrap(), trough.unwrap());
        assert!(peak.t >= 50.0 && trough.t >= 50.0, "{peak:?} {trough:?}");
        assert!(peak.cl > 0.99 && trough.cl < -0.99);
        assert_eq!(peak.x, [-1.0, 0.5, 2.0]);
        assert!((peak.eta[2] - peak.cl).abs() < 1e-12 && (peak.eta[0] - 0.1).abs() < 1e-12);
        assert_eq!(lift_extreme_profiles(&[], &xs, &surface, 8.0), (None, None));
    }
}
