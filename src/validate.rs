//! `isph validate cylinder-steady`: steady flow past a cylinder at Re = 34 and 40 (paper
//! section 3.2), compared with the literature and the finite-volume reference
//! (`validation/reference/re40-reference.json`, built into the binary; its README says where
//! it comes from). Writes a Markdown report with figures, and `results.json`, from which
//! `--report-only` redraws the same report.

use crate::analysis;
use crate::config::{parse_case, resolved_toml, Case, Laplacian};
use crate::diagnostics::wake;
use crate::io::atomic::{write_atomic, write_json_atomic};
use crate::neighbours::{self, CellGrid};
use crate::particles::Kind;
use crate::provenance::Provenance;
use crate::scheme::Simulation;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The finite-volume reference, embedded so the command works from any directory and a
/// fresh clone needs nothing beside it (source: validation/reference/README.md).
pub const FV_REFERENCE: &str = include_str!("../validation/reference/re40-reference.json");

/// Case files of the validation, embedded so the command works from any directory.
pub const RE34: &str = include_str!("../validation/cylinder-re34.toml");
pub const RE40: &str = include_str!("../validation/cylinder-re40.toml");

/// Options of one validation run.
#[derive(Debug, Clone)]
pub struct Options {
    pub dx: f64,
    /// End time; the run stops earlier once steady (see `STEADY_TOL`).
    pub t_end: f64,
    pub out: PathBuf,
    pub quiet: bool,
    /// Lateral period H (the blockage is D/H); None keeps the case file's (40).
    pub height: Option<f64>,
    /// CFL number of the time-step control; None keeps the case file's (the default 0.2).
    pub cfl: Option<f64>,
    /// Distances of the inlet and the outlet from the cylinder centre, in diameters; None
    /// keeps the case file's (20 and 40). The inlet's uniform velocity holds the flow near
    /// it uniform, so a short inlet distance raises Cd (see the README's records).
    pub upstream: Option<f64>,
    pub downstream: Option<f64>,
    /// Earlier studies (directories with a results.json) to tabulate beside this one.
    pub compare: Vec<PathBuf>,
    /// The Laplacian of the runs (`[operators] laplacian`; the case files' default is
    /// Schwaiger's).
    pub laplacian: Laplacian,
    /// Refinement zones of the runs (`[[zone]]`, paper section 2.8; [`read_zones`]), in
    /// diameters about the cylinder at the origin; empty: uniform particles of `dx`.
    pub zones: Vec<crate::config::schema::Zone>,
}

/// The `[[zone]]` tables of a TOML file (a case file such as
/// validation/cylinder-re40-zones.toml: its other tables are not read), for
/// `isph validate cylinder-steady --zones FILE`. They are checked against each run's
/// case when it starts ([`run_one`]), since their margins depend on dx.
pub fn read_zones(path: &Path) -> std::result::Result<Vec<crate::config::schema::Zone>, String> {
    #[derive(serde::Deserialize)]
    struct ZoneFile {
        #[serde(default, rename = "zone")]
        zones: Vec<crate::config::schema::Zone>,
    }
    let name = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| format!("`--zones` {name}: {e}"))?;
    let f: ZoneFile = toml::from_str(&text).map_err(|e| format!("`--zones` {name}: {e}"))?;
    if f.zones.is_empty() {
        return Err(format!("`--zones` {name}: has no [[zone]] table"));
    }
    Ok(f.zones)
}

fn is_schwaiger(l: &Laplacian) -> bool {
    *l == Laplacian::Schwaiger
}

/// The case-file name of a Laplacian (`schwaiger`, `fatehi-manzari`).
pub fn laplacian_name(l: Laplacian) -> String {
    serde_json::to_string(&l)
        .unwrap_or_default()
        .trim_matches('"')
        .to_string()
}

/// A Laplacian from its case-file name; the error lists the names.
pub fn parse_laplacian(name: &str) -> std::result::Result<Laplacian, String> {
    serde_json::from_value(serde_json::Value::String(name.to_string()))
        .map_err(|_| format!("`--laplacian` = {name}: must be `schwaiger` or `fatehi-manzari`"))
}

/// Steady when the mean Cd over the last 5 time units differs from the mean over the
/// 5 before by less than this (relative): the wake is still lengthening otherwise.
pub const STEADY_TOL: f64 = 2e-3;

/// Results of one Reynolds number.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Result {
    pub re: f64,
    pub dx: f64,
    /// CFL number of the time-step control (records written before it was stored ran
    /// with the default).
    #[serde(default = "crate::config::schema::default_cfl")]
    pub cfl: f64,
    pub domain_x: [f64; 2],
    pub domain_y: [f64; 2],
    pub blockage: f64,
    pub particles: usize,
    pub steps: usize,
    pub t_end: f64,
    pub steady: bool,
    pub wall_seconds: f64,
    pub mean_cd: f64,
    pub mean_cd_p: f64,
    pub mean_cd_v: f64,
    pub mean_cl: f64,
    pub wake_length: Option<f64>,
    pub separation_angle_deg: Option<f64>,
    pub cp_theta: Vec<(f64, f64)>,
    pub u_profile_x2: Vec<(f64, f64)>,
    pub history: Vec<(f64, f64, f64)>,
    /// Volume flux through the full height at x = -4 (upstream) and x = 2 (wake), over
    /// U H: 1 when the inlet delivers what it should and the fluid is incompressible.
    #[serde(default)]
    pub flux_ratio: Option<[f64; 2]>,
    /// Mean gap between the cylinder's wall line and the fluid, in dx
    /// ([`wake::near_wall_gap`]): a gap enlarges the body the flow sees.
    #[serde(default)]
    pub wall_gap_dx: Option<f64>,
    /// The Laplacian the run used; absent (Schwaiger's) in records made before it was an
    /// option, and not written when it is the default.
    #[serde(default, skip_serializing_if = "is_schwaiger")]
    pub laplacian: Laplacian,
    /// Rows that asked for the consistent Laplacian but kept Schwaiger's at the last
    /// step: [singular 3x3 system, free surface] (absent for Schwaiger runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub laplacian_fallbacks: Option<[usize; 2]>,
    /// With refinement zones (`--zones`): the finest spacing, dx / sqrt 3^level of the
    /// deepest zone (eq. 30), around the cylinder. Absent for uniform particles.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finest_dx: Option<f64>,
    /// The code and case that made this run ([`Provenance`]); `None` in results written
    /// before it was recorded. The report prints this record, not the current binary's, so
    /// that `--report-only` redraws the same report.
    #[serde(default)]
    pub provenance: Option<Provenance>,
}

/// Run one case to steady state (or t_end) and measure it.
pub fn run_one(mut case: Case, opts: &Options) -> std::result::Result<Result, String> {
    case.resolution.dx = opts.dx;
    case.time.t_end = opts.t_end;
    case.operators.laplacian = opts.laplacian;
    if let Some(c) = opts.cfl {
        case.time.cfl = c;
    }
    if let Some(h) = opts.height {
        // The fluid fills the domain (case files of this study), so both change together.
        case.domain.y = [-0.5 * h, 0.5 * h];
        for f in &mut case.fluid {
            f.y = case.domain.y;
        }
    }
    if opts.upstream.is_some() || opts.downstream.is_some() {
        let x = [
            opts.upstream.map_or(case.domain.x[0], |u| -u),
            opts.downstream.unwrap_or(case.domain.x[1]),
        ];
        case.domain.x = x;
        for f in &mut case.fluid {
            f.x = x;
        }
    }
    if !opts.zones.is_empty() {
        // Read back through the case-file checks: the zones' margins depend on dx and
        // on the domain set above.
        case.zones = opts.zones.clone();
        case = parse_case(&resolved_toml(&case), "cylinder case with --zones")
            .map_err(|e| e.to_string())?;
    }
    let re = case.physics.re;
    let d = case.domain.clone();
    let crate::config::Body::Circle { centre, diameter } = case.bodies[0];
    let mut sim = Simulation::new(case);
    let start = Instant::now();
    let (mut ts, mut cds, mut cdp, mut cdv, mut cls) = (vec![], vec![], vec![], vec![], vec![]);
    let mut steady = false;
    let mut last_log = 0.0;
    while sim.t < opts.t_end {
        let st = sim
            .advance()
            .map_err(|e| format!("Re = {re}: step {} t = {:.4}: {e}", sim.step, sim.t))?;
        let (f, _) = sim.body_forces()[0].clone();
        ts.push(sim.t);
        cds.push(f.cd);
        cdp.push(f.cd_p);
        cdv.push(f.cd_v);
        cls.push(f.cl);
        if !opts.quiet && sim.t - last_log >= 1.0 {
            last_log = sim.t;
            eprintln!(
                "Re {re}: t {:7.2}  cd {:.4}  cl {:+.4}  p iters {:3}  {:.0} s",
                sim.t,
                f.cd,
                f.cl,
                st.pressure.iterations,
                start.elapsed().as_secs_f64()
            );
        }
        if sim.t > 20.0 {
            let w = |a: f64, b: f64| {
                let k0 = ts.iter().position(|&t| t >= a).unwrap_or(0);
                let k1 = ts.iter().position(|&t| t >= b).unwrap_or(ts.len());
                analysis::time_mean(&ts[k0..k1], &cds[k0..k1])
            };
            let (now, before) = (w(sim.t - 5.0, sim.t), w(sim.t - 10.0, sim.t - 5.0));
            if ((now - before) / now).abs() < STEADY_TOL {
                steady = true;
                break;
            }
        }
    }
    // Means over the last 5 time units.
    let k0 = ts.iter().position(|&t| t >= sim.t - 5.0).unwrap_or(0);
    let mean = |v: &[f64]| analysis::time_mean(&ts[k0..], &v[k0..]);
    let (_, surface) = sim.body_forces()[0].clone();
    let p = &sim.particles;
    let grid = CellGrid::build(&p.x, &p.y, neighbours::max_support(&p.h), &sim.period);
    // p_inf: pressure on the axis just inside the inlet (as the FV reference: p at the
    // inlet on the axis).
    let x_ref = d.x[0] + 2.0 * opts.dx;
    let p_inf = crate::diagnostics::forces::interpolate(
        p,
        &grid,
        &sim.period,
        x_ref,
        centre[1],
        |k| k == Kind::Fluid,
        |j| p.p[j],
    )
    .map(|v| v.0)
    .unwrap_or(0.0);
    let ys: Vec<f64> = (0..=60).map(|k| -3.0 + 0.1 * k as f64).collect();
    let us = wake::u_profile(p, &grid, &sim.period, centre[0] + 2.0, &ys);
    let step = (0..cds.len())
        .step_by((cds.len() / 400).max(1))
        .map(|k| (ts[k], cds[k], cls[k]))
        .collect();
    Ok(Result {
        re,
        dx: opts.dx,
        cfl: sim.case.time.cfl,
        domain_x: d.x,
        domain_y: d.y,
        blockage: diameter / (d.y[1] - d.y[0]),
        particles: p.len(),
        finest_dx: sim
            .zones
            .rects
            .iter()
            .map(|r| r.level)
            .max()
            .map(|k| sim.params.dx / crate::zones::RATIO.powi(k as i32)),
        steps: sim.step,
        t_end: sim.t,
        steady,
        wall_seconds: start.elapsed().as_secs_f64(),
        mean_cd: mean(&cds),
        mean_cd_p: mean(&cdp),
        mean_cd_v: mean(&cdv),
        mean_cl: mean(&cls),
        wake_length: wake::wake_length(p, &grid, &sim.period, centre, diameter, 0.25 * opts.dx),
        separation_angle_deg: wake::separation_angle(&surface),
        cp_theta: wake::cp_theta(&surface, p_inf),
        u_profile_x2: ys.into_iter().zip(us).collect(),
        wall_gap_dx: Some(wake::near_wall_gap(p, centre, 0.5 * diameter, opts.dx)),
        flux_ratio: Some([-4.0, 2.0].map(|x| {
            let n = ((d.y[1] - d.y[0]) / (0.5 * opts.dx)).round() as usize;
            let dy = (d.y[1] - d.y[0]) / n as f64;
            let yq: Vec<f64> = (0..n).map(|k| d.y[0] + (k as f64 + 0.5) * dy).collect();
            let u = wake::u_profile(p, &grid, &sim.period, centre[0] + x, &yq);
            // Midpoint rule; a NaN (inside the body: none on these lines) would show.
            u.iter().sum::<f64>() * dy / (d.y[1] - d.y[0])
        })),
        history: step,
        laplacian: opts.laplacian,
        laplacian_fallbacks: (opts.laplacian != Laplacian::Schwaiger)
            .then_some([sim.geo.lap_singular, sim.geo.lap_surface]),
        provenance: Some(Provenance::of_this_build(
            &resolved_toml(&sim.case),
            &sim.backend_info(),
        )),
    })
}

/// Literature values for Re = 40 (validation/reference/validation-targets.md section 2).
pub struct Band {
    pub name: &'static str,
    pub lo: f64,
    pub hi: f64,
    pub source: &'static str,
}

pub const RE40_BANDS: [Band; 3] = [
    Band { name: "Cd", lo: 1.50, hi: 1.58, source: "Fornberg 1980 (1.50), Dennis & Chang 1970 (1.52), Tritton 1959 exp. (1.59)" },
    Band { name: "L/D from the rear", lo: 2.13, hi: 2.35, source: "Coutanceau & Bouard 1977 exp. (2.13), Nieuwstadt & Keller 1973 (2.21), Fornberg 1980 (2.24), Dennis & Chang 1970 (2.35)" },
    Band { name: "separation angle (deg)", lo: 126.0, hi: 127.0, source: "Coutanceau & Bouard 1977 exp. (126.5); steady computations agree within a degree" },
];

/// One solution of the finite-volume reference ([`FV_REFERENCE`]).
#[derive(Debug, Clone, Default)]
pub struct FvCase {
    /// Which solution, as the report cites it.
    pub source: &'static str,
    /// D over the distance between the slip walls.
    pub blockage: f64,
    /// Inlet and outlet positions (cylinder centre at 0).
    pub domain_x: [f64; 2],
    pub cd: f64,
    pub cd_p: f64,
    pub cd_v: f64,
    pub wake_length: f64,
    pub separation: f64,
    pub cp_theta: Vec<(f64, f64)>,
    pub u_profile_x2: Vec<(f64, f64)>,
}

/// The finite-volume reference: the unbounded solution (blockage 0.25%) and, when the file
/// has it, the confined one (slip walls at y = +-20, blockage 2.5%).
#[derive(Debug, Clone, Default)]
pub struct FvReference {
    pub unbounded: FvCase,
    pub confined: Option<FvCase>,
}

impl FvReference {
    /// The solution whose blockage is nearest (in ratio) to a run's.
    pub fn nearest(&self, blockage: f64) -> &FvCase {
        let dist = |c: &FvCase| (blockage / c.blockage).ln().abs();
        match &self.confined {
            Some(c) if dist(c) < dist(&self.unbounded) => c,
            _ => &self.unbounded,
        }
    }
}

/// Parse a finite-volume reference in the layout of `re40-reference.json` (`name` for the
/// messages). Every value the report uses must be there: a missing or malformed one is an
/// error, not a row left out. `variant_domain20_fine_mesh` may be absent (then runs are
/// compared with the unbounded solution, and the report says their blockage differs).
pub fn parse_fv_reference(text: &str, name: &str) -> std::result::Result<FvReference, String> {
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| format!("{name} is not valid JSON: {e}"))?;
    let case = |v: &serde_json::Value,
                key: &str,
                source: &'static str,
                blockage: f64,
                domain_x: [f64; 2]|
     -> std::result::Result<FvCase, String> {
        let missing = |field: &str| format!("{name}: {key}{field} is missing or not a number");
        let num = |field: &str| v[field].as_f64().ok_or_else(|| missing(field));
        let pairs = |field: &str| -> std::result::Result<Vec<(f64, f64)>, String> {
            let bad = || format!("{name}: {key}{field} is missing or not a list of [x, y] pairs");
            let list = v[field]
                .as_array()
                .filter(|a| !a.is_empty())
                .ok_or_else(bad)?;
            list.iter()
                .map(|p| p[0].as_f64().zip(p[1].as_f64()).ok_or_else(bad))
                .collect()
        };
        Ok(FvCase {
            source,
            blockage,
            domain_x,
            cd: num("cd")?,
            cd_p: num("cd_pressure")?,
            cd_v: num("cd_viscous")?,
            wake_length: num("wake_length_from_rear")?,
            separation: num("separation_angle_from_front_deg")?,
            cp_theta: pairs("cp_theta")?,
            u_profile_x2: pairs("u_profile_x2")?,
        })
    };
    const CONFINED: &str = "variant_domain20_fine_mesh";
    Ok(FvReference {
        // Blockages as the file's "about" and "domain" entries give them.
        unbounded: case(
            &v,
            "",
            "re40-reference.json (OpenFOAM, blockage 0.25%)",
            0.0025,
            [-200.0, 300.0],
        )?,
        confined: match v.get(CONFINED) {
            None => None,
            Some(c) => Some(case(
                c,
                "variant_domain20_fine_mesh.",
                "re40-reference.json, variant_domain20_fine_mesh (OpenFOAM, x in [-20, 40], slip walls at y = +-20, blockage 2.5%)",
                0.025,
                [-20.0, 40.0],
            )?),
        },
    })
}

/// The finite-volume reference: the one built in ([`FV_REFERENCE`]), or the file `path`.
pub fn load_fv_reference(path: Option<&Path>) -> std::result::Result<FvReference, String> {
    match path {
        None => parse_fv_reference(FV_REFERENCE, "validation/reference/re40-reference.json"),
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("cannot read the reference {}: {e}", path.display()))?;
            parse_fv_reference(&text, &path.display().to_string())
        }
    }
}

/// One pass/fail criterion of a study's report: its statement, whether it holds, and the
/// measured value (the dam-break and Table 1 studies).
#[derive(Debug, Clone, PartialEq)]
pub struct Criterion {
    pub name: String,
    pub pass: bool,
    pub value: String,
}

impl Criterion {
    /// "PASS" or "FAIL".
    pub fn verdict(&self) -> &'static str {
        if self.pass {
            "PASS"
        } else {
            "FAIL"
        }
    }
}

/// `v` with `digits` decimals, or "n/a".
pub(crate) fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "n/a".into())
}

/// Markdown report of the results.
pub fn report(
    results: &[Result],
    fv: &FvReference,
    figures: &[(&str, &str)],
    others: &[(String, Vec<Result>)],
) -> String {
    let mut s = String::new();
    s.push_str("# Steady flow past a cylinder, Re = 34 and 40\n\n");
    if let Some(r) = results.first() {
        let h = r.domain_y[1] - r.domain_y[0];
        s.push_str(&format!(
            "Regenerate with `cargo run --release -- validate cylinder-steady --dx {} --height {h} --upstream {} --downstream {}{}{} --out <this directory>`{}; `--report-only` redraws it from `results.json`.\n",
            r.dx,
            -r.domain_x[0],
            r.domain_x[1],
            if r.cfl == crate::config::schema::default_cfl() {
                String::new()
            } else {
                format!(" --cfl {}", r.cfl)
            },
            if is_schwaiger(&r.laplacian) {
                String::new()
            } else {
                format!(" --laplacian {}", laplacian_name(r.laplacian))
            },
            if others.is_empty() {
                String::new()
            } else {
                let flags: Vec<String> =
                    others.iter().map(|(n, _)| format!("`--compare {n}`")).collect();
                format!(", with {}", flags.join(" "))
            }
        ));
    }
    s.push_str("Paper: Moballa, Chern & Borthwick (2020), section 3.2, Figs. 6-7. Non-dimensional: D = U = rho = 1.\n\n");
    s.push_str("## Runs\n\n| Re | dx/D | CFL | domain | blockage D/H | particles | steps | t reached | steady | wall time | flux / UH at x = -4, 2 | wall gap / dx |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in results {
        s.push_str(&format!(
            "| {} | {} | {} | x in [{}, {}], y in [{}, {}] (periodic in y) | {:.1}% | {} | {} | {:.1} | {} | {:.0} s | {} | {} |\n",
            r.re, dx_cell(r), r.cfl, r.domain_x[0], r.domain_x[1], r.domain_y[0], r.domain_y[1], 100.0 * r.blockage, r.particles, r.steps, r.t_end,
            if r.steady { "yes" } else { "no (t_end reached)" }, r.wall_seconds,
            r.flux_ratio.map(|f| format!("{:.4}, {:.4}", f[0], f[1])).unwrap_or("n/a".into()),
            fmt_opt(r.wall_gap_dx, 3)
        ));
    }
    s.push_str("\nPeriodic lateral sides H apart are equivalent to slip walls at y = +-H/2 for this symmetric flow (mirror images), so the blockage is D/H. The flux through the full height (MLS-interpolated u, midpoint rule) checks that the inlet delivers U H and the flow conserves it. The wall gap is the fluid volume missing next to the cylinder (annulus of 3 dx) over its circumference: a gap g makes the body look 2 g wider to the flow.\n\n");
    s.push_str("## Results\n\n| Re | quantity | isph | reference | difference | source |\n|---|---|---|---|---|---|\n");
    for r in results {
        let cd = r.mean_cd;
        let rows: Vec<(String, String, String, String, String)> = if (r.re - 40.0).abs() < 1e-9 {
            let b = &RE40_BANDS;
            let band = |v: Option<f64>, b: &Band| match v {
                Some(x) if x < b.lo => format!("{:+.3} below the band", x - b.lo),
                Some(x) if x > b.hi => format!("{:+.3} above the band", x - b.hi),
                Some(_) => "inside the band".into(),
                None => "n/a".into(),
            };
            let mut v = vec![
                (
                    "Cd (mean, last 5 t)".to_string(),
                    format!("{cd:.3}"),
                    format!("{:.2} - {:.2}", b[0].lo, b[0].hi),
                    band(Some(cd), &b[0]),
                    b[0].source.to_string(),
                ),
                (
                    "L/D".into(),
                    fmt_opt(r.wake_length, 2),
                    format!("{:.2} - {:.2}", b[1].lo, b[1].hi),
                    band(r.wake_length, &b[1]),
                    b[1].source.into(),
                ),
                (
                    "separation angle (deg)".into(),
                    fmt_opt(r.separation_angle_deg, 1),
                    "126.5".into(),
                    r.separation_angle_deg
                        .map(|a| format!("{:+.1}", a - 126.5))
                        .unwrap_or("n/a".into()),
                    b[2].source.into(),
                ),
            ];
            let near = fv.nearest(r.blockage);
            let pct = |ours: f64, refv: f64| format!("{:+.1}%", 100.0 * (ours / refv - 1.0));
            let mut note = near.source.to_string();
            if (r.blockage / near.blockage).ln().abs() > 0.1 {
                note.push_str(&format!(
                    "; the run's blockage is {:.1}%: Cd grows roughly like the blockage, about 1.59 at 5% (validation-targets.md)",
                    100.0 * r.blockage
                ));
            }
            if r.domain_x != near.domain_x {
                note.push_str(&format!(
                    "; the run's inlet and outlet are at x = {}, {} (FV: {}, {}): a near inlet holds the approach flow uniform and raises Cd (README, validation records)",
                    r.domain_x[0], r.domain_x[1], near.domain_x[0], near.domain_x[1]
                ));
            }
            v.push((
                "Cd vs FV".into(),
                format!("{cd:.3}"),
                format!("{:.3}", near.cd),
                pct(cd, near.cd),
                note,
            ));
            for (part, ours, refv) in [
                ("pressure", r.mean_cd_p, near.cd_p),
                ("viscous", r.mean_cd_v, near.cd_v),
            ] {
                v.push((
                    format!("Cd {part} part vs FV"),
                    format!("{ours:.3}"),
                    format!("{refv:.3}"),
                    pct(ours, refv),
                    near.source.into(),
                ));
            }
            v.push((
                "L/D vs FV".into(),
                fmt_opt(r.wake_length, 2),
                format!("{:.3}", near.wake_length),
                r.wake_length
                    .map(|l| pct(l, near.wake_length))
                    .unwrap_or("n/a".into()),
                near.source.into(),
            ));
            v.push((
                "separation vs FV (deg)".into(),
                fmt_opt(r.separation_angle_deg, 1),
                format!("{:.1}", near.separation),
                r.separation_angle_deg
                    .map(|a| format!("{:+.1}", a - near.separation))
                    .unwrap_or("n/a".into()),
                near.source.into(),
            ));
            if !std::ptr::eq(near, &fv.unbounded) {
                v.push((
                    "Cd vs FV, unbounded".into(),
                    format!("{cd:.3}"),
                    format!("{:.3}", fv.unbounded.cd),
                    pct(cd, fv.unbounded.cd),
                    fv.unbounded.source.into(),
                ));
            }
            v
        } else {
            vec![
                (
                    "Cd (mean, last 5 t)".to_string(),
                    format!("{cd:.3}"),
                    "-".into(),
                    "-".into(),
                    "no sourced reference value in validation-targets.md for Re = 34".into(),
                ),
                (
                    "L/D".into(),
                    fmt_opt(r.wake_length, 2),
                    "-".into(),
                    "-".into(),
                    "(idem)".into(),
                ),
                (
                    "separation angle (deg)".into(),
                    fmt_opt(r.separation_angle_deg, 1),
                    "-".into(),
                    "-".into(),
                    "(idem)".into(),
                ),
            ]
        };
        for (q, ours, refv, diff, src) in rows {
            s.push_str(&format!(
                "| {} | {q} | {ours} | {refv} | {diff} | {src} |\n",
                r.re
            ));
        }
        if (r.re - 40.0).abs() > 1e-9 {
            s.push_str(&format!(
                "| {} | Cd pressure / viscous | {:.3} / {:.3} | - | | |\n",
                r.re, r.mean_cd_p, r.mean_cd_v
            ));
        }
    }
    if !others.is_empty() {
        s.push_str(&resolution_table(results, others));
    }
    s.push('\n');
    s.push_str(&crate::provenance::markdown_section(results.iter().map(
        |r| {
            (
                format!("Re = {}, dx/D = {}", r.re, r.dx),
                r.provenance.as_ref(),
            )
        },
    )));
    s.push_str("## Figures\n\n");
    for (name, caption) in figures {
        s.push_str(&crate::plot::markdown_figure(name, caption));
    }
    s
}

/// How the numbers move with resolution and domain: this study and the earlier ones
/// given with `--compare`, one row per run.
/// The dx/D cell of a run's row: dx, and with zones the finest spacing beside it.
fn dx_cell(r: &Result) -> String {
    match r.finest_dx {
        Some(f) => format!("{} (zones, finest {f:.4})", r.dx),
        None => r.dx.to_string(),
    }
}

fn resolution_table(results: &[Result], others: &[(String, Vec<Result>)]) -> String {
    let mut s = String::from(
        "\n## Resolution and domain\n\n| study | Re | dx/D | CFL | x range | blockage | particles | Cd | Cd pressure | Cd viscous | L/D | separation (deg) |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let all = std::iter::once(("this report".to_string(), results))
        .chain(others.iter().map(|(n, r)| (format!("`{n}`"), r.as_slice())));
    for (name, rs) in all {
        for r in rs {
            s.push_str(&format!(
                "| {name} | {} | {} | {} | [{}, {}] | {:.1}% | {} | {:.3} | {:.3} | {:.3} | {} | {} |\n",
                r.re,
                dx_cell(r),
                r.cfl,
                r.domain_x[0],
                r.domain_x[1],
                100.0 * r.blockage,
                r.particles,
                r.mean_cd,
                r.mean_cd_p,
                r.mean_cd_v,
                fmt_opt(r.wake_length, 2),
                fmt_opt(r.separation_angle_deg, 1)
            ));
        }
    }
    s
}

/// A study's `results.json`: its results, and the earlier studies its report tabulates
/// beside them (`--compare`), so that `--report-only` redraws the same report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Study {
    /// The `--compare` directories as given (relative ones from the directory the command
    /// runs in: the repository root for the records under paper/).
    pub compare: Vec<PathBuf>,
    pub results: Vec<Result>,
}

/// `results.json` as written now, or by earlier builds: the results alone, nothing compared.
#[derive(Deserialize)]
#[serde(untagged)]
enum StudyFile {
    Study(Study),
    Results(Vec<Result>),
}

/// Read the `results.json` of the study in `dir`.
pub fn read_study(dir: &Path) -> std::result::Result<Study, String> {
    let path = dir.join("results.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let file: StudyFile =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let study = match file {
        StudyFile::Study(s) => s,
        StudyFile::Results(results) => Study {
            compare: Vec::new(),
            results,
        },
    };
    if study.results.is_empty() {
        return Err(format!("{} holds no results", path.display()));
    }
    Ok(study)
}

/// Results of earlier studies (their results.json), named by directory.
fn load_others(dirs: &[PathBuf]) -> std::result::Result<Vec<(String, Vec<Result>)>, String> {
    dirs.iter()
        .map(|d| {
            let study = read_study(d).map_err(|e| format!("--compare {}: {e}", d.display()))?;
            Ok((d.display().to_string(), study.results))
        })
        .collect()
}

/// Run the validation and write `results.json` and the report under `opts.out`, with the
/// reference `reference` (None: the one built in).
pub fn cylinder_steady(
    opts: &Options,
    reference: Option<&Path>,
) -> std::result::Result<Vec<Result>, String> {
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| format!("cannot create {}: {e}", opts.out.display()))?;
    // Read the reference and the studies to compare first: a typo should not cost an
    // hour's run.
    let fv = load_fv_reference(reference)?;
    let others = load_others(&opts.compare)?;
    // Both Reynolds numbers at once: much of a step (the ILU(0) triangular solves) is
    // serial, so two runs side by side use two cores better than one after the other.
    let cases: Vec<Case> = [RE40, RE34]
        .iter()
        .map(|text| parse_case(text, "cylinder.toml").map_err(|e| e.to_string()))
        .collect::<std::result::Result<_, _>>()?;
    let results: Vec<Result> = std::thread::scope(|s| {
        let handles: Vec<_> = cases
            .into_iter()
            .map(|c| s.spawn(move || run_one(c, opts)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("validation run panicked"))
            .collect::<std::result::Result<Vec<_>, _>>()
    })?;
    let study = Study {
        compare: opts.compare.clone(),
        results,
    };
    write_json_atomic(&opts.out.join("results.json"), &study).map_err(|e| e.to_string())?;
    write_report(&study.results, &fv, &opts.out, &others)?;
    Ok(study.results)
}

/// Rewrite report.md and the figures from a finished study's results.json, with the
/// studies it records as compared; `compare`, when not empty, replaces those (and is
/// recorded in results.json in their place).
pub fn report_only(
    out: &Path,
    reference: Option<&Path>,
    compare: &[PathBuf],
) -> std::result::Result<Vec<Result>, String> {
    let fv = load_fv_reference(reference)?;
    let mut study = read_study(out)?;
    if !compare.is_empty() {
        study.compare = compare.to_vec();
    }
    let others = load_others(&study.compare).map_err(|e| {
        format!(
            "{e} (compared studies are read relative to the directory the command runs in; \
             the records under paper/ from the repository root)"
        )
    })?;
    if !compare.is_empty() {
        write_json_atomic(&out.join("results.json"), &study).map_err(|e| e.to_string())?;
    }
    write_report(&study.results, &fv, out, &others)?;
    Ok(study.results)
}

fn write_report(
    results: &[Result],
    fv: &FvReference,
    out: &Path,
    others: &[(String, Vec<Result>)],
) -> std::result::Result<(), String> {
    let figures = write_figures(results, fv, out).map_err(|e| e.to_string())?;
    let fig_refs: Vec<(&str, &str)> = figures
        .iter()
        .map(|(a, b)| (a.as_str(), b.as_str()))
        .collect();
    let md = report(results, fv, &fig_refs, others);
    write_atomic(&out.join("report.md"), md.as_bytes()).map_err(|e| e.to_string())
}

/// The FV solutions to draw, the one nearest the run's blockage in dark grey first.
fn fv_curves(fv: &FvReference, blockage: f64) -> Vec<(&FvCase, [u8; 3])> {
    let near = fv.nearest(blockage);
    let mut v = vec![(near, [40, 40, 40])];
    for c in std::iter::once(&fv.unbounded).chain(fv.confined.as_ref()) {
        if !std::ptr::eq(c, near) {
            v.push((c, [170, 170, 170]));
        }
    }
    v
}

/// Cp(theta) at Re = 40 and u(y) at x = 2 for both Re, against the reference curves.
fn write_figures(
    results: &[Result],
    fv: &FvReference,
    out: &Path,
) -> std::io::Result<Vec<(String, String)>> {
    use crate::plot::{Plot, Series, Style};
    const BLUE: [u8; 3] = [31, 119, 180];
    const ORANGE: [u8; 3] = [255, 127, 14];
    let mut figs = Vec::new();
    if let Some(r40) = results.iter().find(|r| (r.re - 40.0).abs() < 1e-9) {
        let mut series = vec![Series {
            label: format!("isph, dx/D = {}", r40.dx),
            points: r40.cp_theta.clone(),
            style: Style::Markers,
            colour: BLUE,
        }];
        for (c, colour) in fv_curves(fv, r40.blockage) {
            series.push(Series {
                label: format!("FV, blockage {}% (re40-reference.json)", 100.0 * c.blockage),
                points: c.cp_theta.clone(),
                style: Style::Line,
                colour,
            });
        }
        let plot = Plot {
            title: "Surface pressure, Re = 40".into(),
            x_label: "theta from front stagnation (deg)".into(),
            y_label: "Cp".into(),
            series,
            x_range: Some((0.0, 180.0)),
            y_range: None,
        };
        plot.write(out, "cp_re40", 900, 600)?;
        figs.push((
            "cp_re40".to_string(),
            "Cp(theta) at Re = 40; reference: mesh-converged OpenFOAM, re40-reference.json"
                .to_string(),
        ));
    }
    let mut series = Vec::new();
    for (r, c) in results.iter().zip([ORANGE, BLUE]) {
        let pts: Vec<(f64, f64)> = r.u_profile_x2.iter().map(|&(y, u)| (u, y)).collect();
        series.push(Series {
            label: format!("isph Re = {}", r.re),
            points: pts,
            style: Style::LineMarkers,
            colour: c,
        });
    }
    for (c, colour) in fv_curves(fv, results[0].blockage) {
        series.push(Series {
            label: format!("FV Re = 40, blockage {}%", 100.0 * c.blockage),
            points: c.u_profile_x2.iter().map(|&(y, u)| (u, y)).collect(),
            style: Style::Line,
            colour,
        });
    }
    let plot = Plot {
        title: "u(y) at x = 2 (from the centre)".into(),
        x_label: "u / U".into(),
        y_label: "y / D".into(),
        series,
        x_range: None,
        y_range: Some((-3.0, 3.0)),
    };
    plot.write(out, "u_profile_x2", 700, 700)?;
    figs.push((
        "u_profile_x2".to_string(),
        "u(y) at x = 2; reference: OpenFOAM Re = 40, re40-reference.json".to_string(),
    ));
    let mut series = Vec::new();
    for (r, c) in results.iter().zip([ORANGE, BLUE]) {
        series.push(Series {
            label: format!("Cd, Re = {}", r.re),
            points: r.history.iter().map(|h| (h.0, h.1)).collect(),
            style: Style::Line,
            colour: c,
        });
    }
    let plot = Plot {
        title: "Drag history".into(),
        x_label: "t U / D".into(),
        y_label: "Cd".into(),
        series,
        x_range: None,
        y_range: Some((0.0, 4.0)),
    };
    plot.write(out, "cd_history", 900, 500)?;
    figs.push((
        "cd_history".to_string(),
        "Drag coefficient against time".to_string(),
    ));
    Ok(figs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fv_case(blockage: f64, cd: f64) -> FvCase {
        FvCase {
            source: if blockage < 0.01 {
                "unbounded"
            } else {
                "confined"
            },
            blockage,
            domain_x: if blockage < 0.01 {
                [-200.0, 300.0]
            } else {
                [-20.0, 40.0]
            },
            cd,
            cd_p: 1.0,
            cd_v: 0.5,
            wake_length: 2.2,
            separation: 126.4,
            ..Default::default()
        }
    }

    fn fv() -> FvReference {
        FvReference {
            unbounded: fv_case(0.0025, 1.50),
            confined: Some(fv_case(0.025, 1.544)),
        }
    }

    fn result(re: f64, dx: f64, blockage: f64, cd: f64) -> Result {
        Result {
            re,
            dx,
            cfl: 0.2,
            domain_x: [-20.0, 40.0],
            domain_y: [-10.0, 10.0],
            blockage,
            particles: 1000,
            steps: 10,
            t_end: 30.0,
            steady: true,
            wall_seconds: 1.0,
            mean_cd: cd,
            mean_cd_p: 1.1,
            mean_cd_v: 0.5,
            mean_cl: 0.0,
            wake_length: Some(2.4),
            separation_angle_deg: Some(128.0),
            cp_theta: vec![],
            u_profile_x2: vec![],
            history: vec![],
            flux_ratio: None,
            wall_gap_dx: None,
            laplacian: Laplacian::Schwaiger,
            laplacian_fallbacks: None,
            finest_dx: None,
            provenance: None,
        }
    }

    /// A run is compared with the FV solution nearest its blockage (in ratio): 5% and
    /// 2.5% with the confined one, 0.5% with the unbounded one.
    #[test]
    fn fv_solution_nearest_in_blockage() {
        let f = fv();
        assert_eq!(f.nearest(0.05).blockage, 0.025);
        assert_eq!(f.nearest(0.025).blockage, 0.025);
        assert_eq!(f.nearest(0.005).blockage, 0.0025);
        let only = FvReference {
            confined: None,
            ..fv()
        };
        assert_eq!(only.nearest(0.05).blockage, 0.0025);
    }

    /// The report's rows carry our value, the reference, the difference and the source;
    /// a blockage other than the reference's is said; compared studies get a table.
    #[test]
    fn report_rows_name_reference_difference_and_source() {
        let f = fv();
        let ours = vec![result(40.0, 0.1, 0.05, 1.6), result(34.0, 0.1, 0.05, 1.7)];
        let others = vec![(
            "paper/coarse".to_string(),
            vec![result(40.0, 0.2, 0.05, 1.75)],
        )];
        let md = report(&ours, &f, &[], &others);
        // 1.6 / 1.544 - 1 = +3.6%.
        assert!(
            md.contains(
                "| 40 | Cd vs FV | 1.600 | 1.544 | +3.6% | confined; the run's blockage is 5.0%"
            ),
            "{md}"
        );
        assert!(
            md.contains("| 40 | separation vs FV (deg) | 128.0 | 126.4 | +1.6 | confined |"),
            "{md}"
        );
        assert!(
            md.contains("| 40 | Cd vs FV, unbounded | 1.600 | 1.500 | +6.7% | unbounded |"),
            "{md}"
        );
        // 1.1 / 1.0 - 1 = +10.0%; 0.5 / 0.5 - 1 = +0.0%.
        assert!(
            md.contains("| 40 | Cd pressure part vs FV | 1.100 | 1.000 | +10.0% | confined |"),
            "{md}"
        );
        assert!(
            md.contains("| 40 | Cd viscous part vs FV | 0.500 | 0.500 | +0.0% | confined |"),
            "{md}"
        );
        assert!(
            md.contains("| 40 | separation angle (deg) | 128.0 | 126.5 | +1.5 |"),
            "{md}"
        );
        assert!(md.contains("## Resolution and domain"), "{md}");
        assert!(
            md.contains("| `paper/coarse` | 40 | 0.2 | 0.2 | [-20, 40] | 5.0% | 1000 | 1.750 |"),
            "{md}"
        );
        // A domain other than the reference's is said.
        let mut short = result(40.0, 0.1, 0.025, 1.6);
        short.domain_x = [-8.0, 16.0];
        let md = report(&[short], &f, &[], &[]);
        assert!(
            md.contains("| 40 | Cd vs FV | 1.600 | 1.544 | +3.6% | confined; the run's inlet and outlet are at x = -8, 16 (FV: -20, 40)"),
            "{md}"
        );
        assert!(md.contains("--upstream 8 --downstream 16"), "{md}");
        // At the reference's own blockage and domain no caveat, and no unbounded row twice.
        let mut unbounded = result(40.0, 0.1, 0.0025, 1.5);
        unbounded.domain_x = [-200.0, 300.0];
        let md = report(&[unbounded], &f, &[], &[]);
        assert!(
            md.contains("| 40 | Cd vs FV | 1.500 | 1.500 | +0.0% | unbounded |"),
            "{md}"
        );
        assert!(!md.contains("Cd vs FV, unbounded"), "{md}");
        assert!(!md.contains("## Resolution and domain"), "{md}");
    }

    /// `--zones FILE` takes the `[[zone]]` tables of a case file (the zoned Re = 40 case:
    /// three levels, the finest 0.1 / sqrt 27 = 0.0192 around the cylinder), and the
    /// case is valid at dx 0.1 and 0.2 (the zones' margins grow with dx); a file without
    /// zones is an error that names it.
    #[test]
    fn zones_come_from_the_zoned_case_file() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("validation/cylinder-re40-zones.toml");
        let zones = read_zones(&path).unwrap();
        assert_eq!(zones.iter().map(|z| z.level).collect::<Vec<_>>(), [1, 2, 3]);
        for dx in [0.1, 0.2] {
            let mut case = parse_case(RE40, "re40.toml").unwrap();
            case.resolution.dx = dx;
            case.zones = zones.clone();
            let case = parse_case(&resolved_toml(&case), "zoned.toml").unwrap();
            let finest = case.resolution.dx / crate::zones::RATIO.powi(3);
            assert!(dx != 0.1 || (finest - 0.019245).abs() < 1e-6, "{finest}");
        }
        let plain = Path::new(env!("CARGO_MANIFEST_DIR")).join("validation/cylinder-re40.toml");
        let e = read_zones(&plain).unwrap_err();
        assert!(
            e.contains("no [[zone]] table") && e.contains("cylinder-re40.toml"),
            "{e}"
        );
    }

    /// Each zoned case file is its uniform validation case (Re = 34 and 40) with the
    /// `[[zone]]` tables added and nothing else changed, so a zoned run differs from the
    /// uniform one only by its particle sizes; and `--zones` takes the Re = 34 file as it
    /// takes the Re = 40 one: the same three levels, valid on both cases at dx 0.1 and
    /// 0.2.
    #[test]
    fn zoned_case_files_are_the_uniform_cases_with_zones() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("validation");
        let forty = read_zones(&dir.join("cylinder-re40-zones.toml")).unwrap();
        for (uniform, file) in [
            (RE34, "cylinder-re34-zones.toml"),
            (RE40, "cylinder-re40-zones.toml"),
        ] {
            let path = dir.join(file);
            let mut zoned = crate::config::load_case(&path).unwrap();
            let base = parse_case(uniform, "uniform.toml").unwrap();
            assert_eq!(zoned.zones.len(), 3, "{file}");
            zoned.zones.clear();
            zoned.name = base.name.clone();
            assert_eq!(resolved_toml(&zoned), resolved_toml(&base), "{file}");
            let zones = read_zones(&path).unwrap();
            assert_eq!(zones, forty, "{file}");
            for case_text in [RE34, RE40] {
                for dx in [0.1, 0.2] {
                    let mut case = parse_case(case_text, "case.toml").unwrap();
                    case.resolution.dx = dx;
                    case.zones = zones.clone();
                    parse_case(&resolved_toml(&case), "zoned.toml")
                        .unwrap_or_else(|e| panic!("{file} at dx {dx}: {e}"));
                }
            }
        }
    }

    /// The built-in reference parses with both solutions, at the values the reports cite.
    #[test]
    fn built_in_reference_has_both_solutions() {
        let f = load_fv_reference(None).expect("re40-reference.json parses");
        // Cd of the two solutions (the file's cd and variant_domain20_fine_mesh.cd).
        assert!((f.unbounded.cd - 1.5014).abs() < 1e-4, "{}", f.unbounded.cd);
        assert_eq!(f.unbounded.cp_theta.len(), 37);
        let c = f.confined.expect("variant_domain20_fine_mesh");
        assert!((c.cd - 1.5441).abs() < 1e-4, "{}", c.cd);
        assert_eq!((c.cp_theta.len(), c.u_profile_x2.len()), (37, 61));
    }

    /// A value the report uses that is missing or malformed is an error naming it; only the
    /// confined solution may be absent.
    #[test]
    fn reference_without_a_value_is_an_error() {
        let full: serde_json::Value = serde_json::from_str(FV_REFERENCE).unwrap();
        for (path, why) in [
            (&["cd_pressure"][..], "cd_pressure is missing"),
            (&["u_profile_x2"][..], "u_profile_x2 is missing"),
            (
                &["variant_domain20_fine_mesh", "wake_length_from_rear"][..],
                "variant_domain20_fine_mesh.wake_length_from_rear is missing",
            ),
        ] {
            let mut v = full.clone();
            let (last, parents) = path.split_last().unwrap();
            let mut obj = &mut v;
            for p in parents {
                obj = &mut obj[*p];
            }
            obj.as_object_mut().unwrap().remove(*last);
            let err = parse_fv_reference(&v.to_string(), "test.json").unwrap_err();
            assert!(err.contains(why), "{err}");
        }
        let mut v = full.clone();
        v["cp_theta"][3] = serde_json::json!(["a", 1.0]);
        let err = parse_fv_reference(&v.to_string(), "test.json").unwrap_err();
        assert!(err.contains("cp_theta"), "{err}");
        let mut v = full;
        v.as_object_mut()
            .unwrap()
            .remove("variant_domain20_fine_mesh");
        let f = parse_fv_reference(&v.to_string(), "test.json").unwrap();
        assert!(f.confined.is_none());
    }

    /// results.json holds the compared studies beside the results; the older layout (the
    /// results alone) still reads, comparing nothing; no results is an error.
    #[test]
    fn results_json_records_the_compared_studies() {
        let dir = std::env::temp_dir().join(format!("isph-study-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let results = vec![result(40.0, 0.1, 0.025, 1.6)];
        let study = Study {
            compare: vec![PathBuf::from("paper/coarse")],
            results: results.clone(),
        };
        write_json_atomic(&dir.join("results.json"), &study).unwrap();
        let back = read_study(&dir).unwrap();
        assert_eq!(back.compare, study.compare);
        assert_eq!(back.results[0].mean_cd, 1.6);
        write_json_atomic(&dir.join("results.json"), &results).unwrap();
        let old = read_study(&dir).unwrap();
        assert!(old.compare.is_empty() && old.results.len() == 1);
        write_json_atomic(&dir.join("results.json"), &Vec::<Result>::new()).unwrap();
        assert!(read_study(&dir).unwrap_err().contains("holds no results"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
