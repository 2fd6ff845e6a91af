//! The `isph` command line: `isph run [CASE]`, `isph run --resume DIR` and `isph verify`.
//!
//! Exit codes: 0 success; 1 an output could not be written; 2 a bad case file, bad
//! arguments, an output directory that already holds a run, or nothing to resume; 3 the
//! run diverged; 130 (SIGINT) or 143 (SIGTERM) the run was interrupted after writing a
//! checkpoint. A second SIGINT/SIGTERM ends the process at once (status 130/143 too).
//!
//! Log level: the environment variable `ISPH_LOG` (error, warn, info, debug; default
//! info), see `isph::run::progress`. For tests, `ISPH_TEST_STEP_DELAY_MS` makes the run
//! sleep that many milliseconds after every step, so a tiny run can be stopped mid-way.

use clap::{Args, Parser, Subcommand};
use isph::config::{self, Case, CaseError};
use isph::run::{progress, resume_run, run_case, RunError, RunOptions, RunStatus, RunSummary};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicUsize};
use std::sync::Arc;
use std::time::Duration;

/// The built-in demo case, run by `isph run` without a case file.
const DEMO_CASE: &str = include_str!("../cases/demo.toml");
/// How the demo case is named in error messages.
const DEMO_FILE: &str = "cases/demo.toml (built in)";

const EXAMPLES: &str = "\
Examples:
  isph run                              run the built-in demo (a cylinder at Re = 40) into out/demo-cylinder
  isph run tank.toml --out runs/tank
  isph run tank.toml --out runs/tank --force --quiet
  isph run --resume runs/tank           continue a stopped run from its last checkpoint
  isph verify --json verification.json

Exit codes: 0 success, 1 output not writable, 2 bad case file or arguments, 3 run diverged,
130/143 interrupted by SIGINT/SIGTERM (a checkpoint was written; continue with --resume).
Log level: ISPH_LOG=error|warn|info|debug (default info).";

const RUN_EXAMPLES: &str = "\
Outputs (in the --out directory):
  case.resolved.toml   the case with every default filled in (a valid case file)
  steps.csv            one row per time step: dt, solver iterations and residuals, max div, ...
  timings.csv          wall-clock seconds of each stage of each step
  frames/NNNNNN.vtu    particle frames; open frames.pvd in ParaView
  checkpoints/         step-NNNNNNNN.ckpt: checkpoints for --resume ([checkpoint] in the case)
  picture.svg, .png    the final state, fluid particles coloured by speed
  summary.json         status (finished | diverged | interrupted) and why, steps, time reached, ...

Progress: a progress bar when stderr is a terminal, else a line every output.log_every
steps; --quiet for neither. Log level: ISPH_LOG=error|warn|info|debug (default info).
Ctrl-C (SIGINT) or SIGTERM writes a checkpoint and stops; a second one stops at once.

Examples:
  isph run                              the built-in demo into out/demo-cylinder
  isph run tank.toml                    into out/<case name>
  isph run tank.toml --out runs/tank --force
  isph run --resume runs/tank           continue runs/tank (killed, interrupted, or with a
                                        larger time.t_end in runs/tank/case.resolved.toml)
  isph run out/tank/case.resolved.toml --out runs/tank-again
  ISPH_LOG=debug isph run tank.toml 2> tank.log

Exit codes: 0 finished, 1 output not writable, 2 bad case file, --out already holds a run
or nothing to resume, 3 the run diverged (the failing state is the last frame, the last good
checkpoint is kept; summary.json says why), 130/143 interrupted by SIGINT/SIGTERM.";

const VERIFY_EXAMPLES: &str = "\
Examples:
  isph verify
  isph verify --json verification.json
  isph verify --backend gpu            the same table from the GPU kernels (f64 adapter)";

/// Incompressible SPH (ISPH) for flow past a cylinder between a plane wall and a free surface.
#[derive(Debug, Parser)]
#[command(name = "isph", version, after_help = EXAMPLES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a case file (or the built-in demo) and write frames, a step log, a picture and a summary.
    #[command(after_help = RUN_EXAMPLES)]
    Run(RunArgs),
    /// Print the operator verification table: observed convergence of the SPH gradient,
    /// divergence and Laplacian on manufactured fields.
    #[command(after_help = VERIFY_EXAMPLES)]
    Verify(VerifyArgs),
    /// Run a validation study against the literature and write its report under paper/.
    #[command(after_help = VALIDATE_EXAMPLES)]
    Validate(ValidateArgs),
    /// Time the step on the free-surface benchmark tank: us per particle per step, each
    /// stage's share, pressure iterations, peak host and device memory, per size and
    /// backend.
    #[command(after_help = BENCH_EXAMPLES)]
    Bench(BenchArgs),
}

const BENCH_EXAMPLES: &str = "Examples:
  isph bench                                 # the CPU at 10k, 40k, 160k and 640k particles
  isph bench --sizes 10k,40k --steps 20
  isph bench --backend cpu,gpu --sizes 160k,640k   # both, with the GPU's speed-up

Each size runs in a process of its own, so each peak memory is that size's alone.
Timings depend on the machine and its load: compare them as ratios taken one after the
other. The same tank as examples/timing.rs.";

#[derive(Debug, Args)]
struct BenchArgs {
    /// Backends to time, comma-separated: `cpu`, `gpu`, `auto`; with two, the speed-up
    /// of the second over the first [default: cpu].
    #[arg(long, value_delimiter = ',', value_name = "NAMES")]
    backend: Vec<isph::config::BackendChoice>,
    /// Particle counts, comma-separated (2.5k, 10k, 640k, 1.2M, ...) [default:
    /// 10k,40k,160k,640k].
    #[arg(long, value_delimiter = ',', value_name = "SIZES")]
    sizes: Vec<isph::bench::Size>,
    /// Timed steps per size, after the warm-up steps.
    #[arg(long, default_value_t = 10, value_name = "N")]
    steps: usize,
    /// Measure one size on one backend and print it as JSON (what each child process of
    /// `isph bench` does).
    #[arg(long, hide = true)]
    child: bool,
}

const VALIDATE_EXAMPLES: &str = "Examples:
  isph validate cylinder-steady                 # Re = 34 and 40 at dx/D = 0.1 in the FV
                                                # reference's domain -> paper/cylinder-steady/
  isph validate cylinder-steady --dx 0.2 --height 20 --upstream 8 --downstream 16 --out /tmp/quick
                                                # a small domain (blockage 5%), a minute
  isph validate cylinder-steady --dx 0.2 --compare paper/cylinder-steady
                                                # beside the dx = 0.1 study
  isph validate cylinder-steady --report-only   # redraw report.md and figures from results.json,
                                                # with the --compare studies it records (run
                                                # from the repository root)
  isph validate dam-break                       # dx = 0.02 and 0.01 to t = 8 -> paper/dam-break/
  isph validate dam-break --dx 0.05 --dx 0.04 --t-end 1 --out /tmp/db   # a quick look
  isph validate table1                          # dx = 0.08, 0.06, 0.04 to t = 100 -> paper/table1/
  isph validate table1 --dx 0.25 --t-end 2 --out /tmp/t1   # a smoke run, about a minute

Studies:
  cylinder-steady   steady flow past a cylinder at Re = 34 and 40 (paper section 3.2):
                    Cd, wake length, separation angle, Cp(theta), u(y) at x = 2, against
                    the literature bands and the finite-volume reference
                    (validation/reference/, built in)
  dam-break         collapse of a water column 1 wide and 2 high (Re 4.27e4): front,
                    column height, volume and pictures against Martin & Moyce (1952);
                    Ctrl-C or SIGTERM stops the runs and writes the report so far
  table1            a cylinder below a free surface at Re 180, Fr 0.3, H/D 1 (the paper's
                    Table 1): mean Cl and Cd per dx against Reichl (2001) and the paper,
                    the free surface at a lift peak and trough, wall time per case";

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Study {
    /// Steady flow past a cylinder at Re = 34 and 40.
    CylinderSteady,
    /// Collapse of a water column (dam break) against Martin & Moyce (1952).
    DamBreak,
    /// The paper's Table 1: a cylinder below a free surface, against Reichl (2001).
    Table1,
}

#[derive(Debug, Args)]
struct ValidateArgs {
    /// Which study.
    study: Study,
    /// Particle spacing dx/D [default: 0.1]; dam-break and table1: repeatable or
    /// comma-separated, one run each [default: 0.02, 0.01; table1: 0.08, 0.06, 0.04].
    #[arg(long, value_delimiter = ',')]
    dx: Vec<f64>,
    /// Longest simulated time [default: 60, each run stopping earlier once its drag is
    /// steady; dam-break: 8; table1: 100].
    #[arg(long)]
    t_end: Option<f64>,
    /// Report directory [default: paper/<study>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Finite-volume Re = 40 reference in the layout of re40-reference.json [default: the
    /// copy built in, validation/reference/re40-reference.json].
    #[arg(long, value_name = "FILE")]
    reference: Option<PathBuf>,
    /// No progress lines.
    #[arg(short, long)]
    quiet: bool,
    /// Only rewrite report.md and the figures from the results.json of an earlier run.
    #[arg(long)]
    report_only: bool,
    /// Lateral period H in diameters (blockage D/H) [default: the case file's, 40].
    #[arg(long, value_name = "H")]
    height: Option<f64>,
    /// CFL number of the time-step control [default: the case file's, 0.2]; the steady
    /// Cd, wake length and separation angle depend on it at first order.
    #[arg(long, value_name = "C")]
    cfl: Option<f64>,
    /// Distance of the inlet upstream of the cylinder centre, in diameters [default: the
    /// case file's, 20]; a short one holds the approach flow uniform and raises Cd.
    #[arg(long, value_name = "L")]
    upstream: Option<f64>,
    /// Distance of the outlet downstream of the cylinder centre, in diameters [default:
    /// the case file's, 40].
    #[arg(long, value_name = "L")]
    downstream: Option<f64>,
    /// An earlier study's directory (with results.json) to tabulate beside this one, to
    /// show how the numbers move with resolution or domain; repeatable. Recorded in
    /// results.json; with --report-only, replaces the studies recorded there.
    #[arg(long, value_name = "DIR")]
    compare: Vec<PathBuf>,
    /// Laplacian of the runs, `schwaiger` or `fatehi-manzari` (the case option
    /// `[operators] laplacian`) [default: schwaiger].
    #[arg(long, value_name = "NAME")]
    laplacian: Option<String>,
    /// Refinement zones of the runs: the `[[zone]]` tables of FILE (a case file such as
    /// validation/cylinder-re40-zones.toml; its other tables are not read), in diameters
    /// about the cylinder [default: none, uniform particles].
    #[arg(long, value_name = "FILE")]
    zones: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct RunArgs {
    /// Case file (TOML). Without it, the built-in demo case (cases/demo.toml) is run.
    #[arg(value_name = "CASE")]
    case: Option<PathBuf>,
    /// Output directory, created if missing [default: out/<case name>].
    #[arg(short, long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Overwrite the outputs of an earlier run in the output directory.
    #[arg(short, long)]
    force: bool,
    /// Continue the run in DIR from its newest good checkpoint, with the case in
    /// DIR/case.resolved.toml (where time.t_end, time.max_steps, [output] and [checkpoint]
    /// may have been changed). The continued run's outputs are bit-for-bit those of a run
    /// that never stopped.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["case", "out", "force"])]
    resume: Option<PathBuf>,
    /// No progress bar or progress lines; only errors.
    #[arg(short, long)]
    quiet: bool,
    /// Where the time step runs: `cpu`, `gpu` (an f64 GPU adapter; an error without
    /// one) or `auto` (a hardware GPU with f64 when the GPU backend can run, else the
    /// CPU). Overrides the case's `[solver] backend` [default: the case's, cpu].
    #[arg(long, value_name = "NAME")]
    backend: Option<isph::config::BackendChoice>,
}

#[derive(Debug, Args)]
struct VerifyArgs {
    /// Also write the table's rows (errors at every dx, observed order) as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Which operators compute the table: `cpu`, or `gpu` (the WGSL kernels on an f64
    /// GPU adapter, software drivers too; an error without one; the Fatehi-Manzari rows,
    /// not on the device, are left out) or `auto` (as `isph run`) [default: cpu].
    #[arg(long, value_name = "NAME")]
    backend: Option<isph::config::BackendChoice>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run(args) => run(args),
        Command::Verify(args) => {
            progress::init_logging(false);
            verify(args)
        }
        Command::Validate(args) => validate(args),
        Command::Bench(args) => bench(args),
    }
}

/// `isph bench`: each (backend, size) in a child process of its own, then the table.
fn bench(args: BenchArgs) -> ExitCode {
    use isph::config::BackendChoice;
    let backends = if args.backend.is_empty() {
        vec![BackendChoice::Cpu]
    } else {
        args.backend.clone()
    };
    let sizes = if args.sizes.is_empty() {
        ["10k", "40k", "160k", "640k"]
            .map(|s| s.parse().expect("a standard size"))
            .to_vec()
    } else {
        args.sizes.clone()
    };
    if args.steps == 0 {
        eprintln!("error: `--steps` = 0: time at least one step");
        return ExitCode::from(2);
    }
    if args.child {
        let (backend, size) = (backends[0], &sizes[0]);
        return match isph::bench::measure(size, backend, args.steps) {
            Ok(m) => {
                println!(
                    "{}",
                    serde_json::to_string(&m).expect("a measurement serialises")
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        };
    }
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("error: cannot find this executable to run the sizes: {e}");
            return ExitCode::from(1);
        }
    };
    println!("rayon threads: {}", rayon::current_num_threads());
    let mut rows = Vec::new();
    for backend in &backends {
        for size in &sizes {
            eprintln!("bench: {} particles on {backend} ...", size.label);
            let out = std::process::Command::new(&exe)
                .args(["bench", "--child", "--backend", &backend.to_string()])
                .args(["--sizes", &size.label, "--steps", &args.steps.to_string()])
                .stderr(std::process::Stdio::inherit())
                .output();
            let out = match out {
                Ok(o) if o.status.success() => o,
                Ok(_) => return ExitCode::from(2),
                Err(e) => {
                    eprintln!("error: cannot run the child process: {e}");
                    return ExitCode::from(1);
                }
            };
            match serde_json::from_slice(&out.stdout) {
                Ok(m) => rows.push(m),
                Err(e) => {
                    eprintln!("error: the child process printed no measurement: {e}");
                    return ExitCode::from(1);
                }
            }
        }
    }
    print!("{}", isph::bench::table(&rows));
    ExitCode::SUCCESS
}

/// `isph validate STUDY`: run it and write the report.
fn validate(args: ValidateArgs) -> ExitCode {
    if let Study::DamBreak = args.study {
        return validate_dam_break(args);
    }
    if let Study::Table1 = args.study {
        return validate_table1(args);
    }
    let dx = match args.dx.as_slice() {
        [] => 0.1,
        [dx] => *dx,
        _ => {
            eprintln!("error: `--dx`: cylinder-steady takes one spacing");
            return ExitCode::from(2);
        }
    };
    if !(dx > 0.0 && dx <= 0.5) {
        eprintln!("error: `--dx` = {dx}: must be in (0, 0.5] (particle spacing in diameters)");
        return ExitCode::from(2);
    }
    if let Some(h) = args.height {
        if !(h.is_finite() && h >= 5.0) {
            eprintln!(
                "error: `--height` = {h}: must be at least 5 (lateral period in diameters; blockage D/H at most 20%)"
            );
            return ExitCode::from(2);
        }
    }
    if let Some(c) = args.cfl {
        if !(c > 0.0 && c <= 1.0) {
            eprintln!(
                "error: `--cfl` = {c}: must be in (0, 1] (the time step is cfl h / max speed)"
            );
            return ExitCode::from(2);
        }
    }
    for (name, v, min) in [
        ("--upstream", args.upstream, 5.0),
        ("--downstream", args.downstream, 8.0),
    ] {
        if let Some(l) = v {
            if !(l.is_finite() && l >= min) {
                eprintln!(
                    "error: `{name}` = {l}: must be at least {min} (distance from the cylinder centre in diameters; the flux and p_inf probes and the outlet buffer need the room)"
                );
                return ExitCode::from(2);
            }
        }
    }
    let laplacian = match args
        .laplacian
        .as_deref()
        .map(isph::validate::parse_laplacian)
    {
        None => isph::config::Laplacian::Schwaiger,
        Some(Ok(l)) => l,
        Some(Err(e)) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let zones = match args.zones.as_deref().map(isph::validate::read_zones) {
        None => Vec::new(),
        Some(Ok(z)) => z,
        Some(Err(e)) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let out = args
        .out
        .unwrap_or_else(|| PathBuf::from("paper/cylinder-steady"));
    let opts = isph::validate::Options {
        dx,
        t_end: args.t_end.unwrap_or(60.0),
        out: out.clone(),
        quiet: args.quiet,
        height: args.height,
        cfl: args.cfl,
        upstream: args.upstream,
        downstream: args.downstream,
        compare: args.compare.clone(),
        laplacian,
        zones,
    };
    let done = if args.report_only {
        isph::validate::report_only(&out, args.reference.as_deref(), &args.compare)
    } else {
        isph::validate::cylinder_steady(&opts, args.reference.as_deref())
    };
    match done {
        Ok(results) => {
            for r in &results {
                println!(
                    "Re {}: Cd {:.3} (p {:.3}, v {:.3}), L/D {}, separation {} deg, wall gap {} dx, {} steps, {:.0} s",
                    r.re,
                    r.mean_cd,
                    r.mean_cd_p,
                    r.mean_cd_v,
                    r.wake_length.map(|v| format!("{v:.2}")).unwrap_or("n/a".into()),
                    r.separation_angle_deg.map(|v| format!("{v:.1}")).unwrap_or("n/a".into()),
                    r.wall_gap_dx.map(|v| format!("{v:.3}")).unwrap_or("n/a".into()),
                    r.steps,
                    r.wall_seconds
                );
                if let Some([singular, surface]) = r.laplacian_fallbacks {
                    println!(
                        "  rows kept on Schwaiger's Laplacian at the last step: {singular} singular, {surface} free surface"
                    );
                }
            }
            println!("report: {}", out.join("report.md").display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(3)
        }
    }
}

/// Print a study's pass/fail lines and where its report is; exit 3 when a run stopped
/// early (the report is written all the same).
fn print_criteria(criteria: &[isph::validate::Criterion], out: &Path, stopped: bool) -> ExitCode {
    for c in criteria {
        println!("{} {}: {}", c.verdict(), c.name, c.value);
    }
    println!("report: {}", out.join("report.md").display());
    if stopped {
        ExitCode::from(3)
    } else {
        ExitCode::SUCCESS
    }
}

/// `--t-end` as given, or exit 2 unless it is a positive number.
fn positive_t_end(t_end: f64) -> Result<f64, ExitCode> {
    if t_end > 0.0 && t_end.is_finite() {
        Ok(t_end)
    } else {
        eprintln!("error: `--t-end` = {t_end}: must be a positive number");
        Err(ExitCode::from(2))
    }
}

/// Exit 2 naming the first option given that only `cylinder-steady` takes.
fn only_common_options(args: &ValidateArgs, study: &str) -> Result<(), ExitCode> {
    for (name, given) in [
        ("--height", args.height.is_some()),
        ("--cfl", args.cfl.is_some()),
        ("--upstream", args.upstream.is_some()),
        ("--downstream", args.downstream.is_some()),
        ("--compare", !args.compare.is_empty()),
        ("--reference", args.reference.is_some()),
        ("--laplacian", args.laplacian.is_some()),
        ("--zones", args.zones.is_some()),
    ] {
        if given {
            eprintln!("error: `{name}` is an option of cylinder-steady, not of {study}");
            return Err(ExitCode::from(2));
        }
    }
    Ok(())
}

/// `isph validate dam-break`: run (or with --report-only redraw) and write the report;
/// exit 3 when a run stopped early (the report is written all the same).
fn validate_dam_break(args: ValidateArgs) -> ExitCode {
    use isph::validate_dam_break as db;
    if let Err(code) = only_common_options(&args, "dam-break") {
        return code;
    }
    let dx = if args.dx.is_empty() {
        db::DEFAULT_DX.to_vec()
    } else {
        args.dx.clone()
    };
    for &d in &dx {
        if !(d > 0.0 && d <= 0.1) {
            eprintln!(
                "error: `--dx` = {d}: must be in (0, 0.1] (particle spacing over the column width; at least 10 across)"
            );
            return ExitCode::from(2);
        }
        // The column (1 wide, 2 high) is laid in whole particles.
        if ((1.0 / d) - (1.0 / d).round()).abs() > 1e-6 {
            eprintln!(
                "error: `--dx` = {d}: must divide the column width 1 (e.g. 0.05, 0.02, 0.01), else the column laid is not 1 wide"
            );
            return ExitCode::from(2);
        }
    }
    let t_end = match positive_t_end(args.t_end.unwrap_or(8.0)) {
        Ok(t) => t,
        Err(code) => return code,
    };
    let out = args.out.unwrap_or_else(|| PathBuf::from("paper/dam-break"));
    let done = if args.report_only {
        db::report_only(&out)
    } else {
        db::dam_break(&db::Options {
            dx,
            t_end,
            out: out.clone(),
            quiet: args.quiet,
            stop: stop_on_signals(),
        })
    };
    match done {
        Ok(runs) => {
            let stopped = runs.iter().any(|r| r.failure.is_some());
            print_criteria(&db::criteria(&runs, &db::reference()[0]), &out, stopped)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(3)
        }
    }
}

/// `isph validate table1`: run (or with --report-only redraw) and write the report; exit 3
/// when a run stopped early (the report is written all the same).
fn validate_table1(args: ValidateArgs) -> ExitCode {
    use isph::validate_table1 as t1;
    if let Err(code) = only_common_options(&args, "table1") {
        return code;
    }
    let dx = if args.dx.is_empty() {
        t1::DEFAULT_DX.to_vec()
    } else {
        args.dx.clone()
    };
    for &d in &dx {
        if !(d > 0.0 && d <= 0.25) {
            eprintln!(
                "error: `--dx` = {d}: must be in (0, 0.25] (particle spacing in diameters; at least 4 across the cylinder)"
            );
            return ExitCode::from(2);
        }
    }
    let t_end = match positive_t_end(args.t_end.unwrap_or(t1::DEFAULT_T_END)) {
        Ok(t) => t,
        Err(code) => return code,
    };
    let out = args.out.unwrap_or_else(|| PathBuf::from("paper/table1"));
    let done = if args.report_only {
        t1::report_only(&out)
    } else {
        t1::table1(&t1::Options {
            dx,
            t_end,
            out: out.clone(),
            quiet: args.quiet,
        })
    };
    match done {
        Ok(runs) => {
            let stopped = runs.iter().any(|r| r.failure.is_some());
            print_criteria(&t1::criteria(&runs, &t1::reference()), &out, stopped)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(3)
        }
    }
}

/// The case to run: the file given, or the built-in demo.
fn load(case: Option<&Path>) -> Result<Case, CaseError> {
    match case {
        Some(path) => config::load_case(path),
        None => config::parse_case(DEMO_CASE, DEMO_FILE),
    }
}

/// `out/<case name>`, with characters that do not belong in a directory name replaced.
fn default_out(case: &Case) -> PathBuf {
    let name: String = case
        .name
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    let name = match name.trim_matches('.') {
        "" => "case".to_string(),
        n => n.to_string(),
    };
    Path::new("out").join(name)
}

/// Set by the first SIGINT/SIGTERM: arms the immediate exit on the second.
static STOPPING: AtomicBool = AtomicBool::new(false);

/// SIGINT and SIGTERM ask the run to stop (it writes a checkpoint after the step in
/// progress); a second one ends the process at once with status 128 + signal.
/// Returns the flag to pass as [`RunOptions::stop`]: the number of the signal received.
fn stop_on_signals() -> Option<Arc<AtomicUsize>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    use signal_hook::flag;
    let flag_of_run = Arc::new(AtomicUsize::new(0));
    for sig in [SIGINT, SIGTERM] {
        // Registration order matters: the shutdown test runs before the flag is set.
        let ok = flag::register_conditional_shutdown(sig, 128 + sig, &STOPPING).is_ok()
            && flag::register(sig, &STOPPING).is_ok()
            && flag::register_usize(sig, Arc::clone(&flag_of_run), sig as usize).is_ok();
        if !ok {
            log::warn!("cannot handle signal {sig}: it will end the run without a checkpoint");
        }
    }
    Some(flag_of_run)
}

/// `ISPH_TEST_STEP_DELAY_MS`: a pause after every step, for tests.
fn step_delay() -> Option<Duration> {
    let ms: u64 = std::env::var("ISPH_TEST_STEP_DELAY_MS")
        .ok()?
        .trim()
        .parse()
        .ok()?;
    (ms > 0).then(|| Duration::from_millis(ms))
}

fn run(args: RunArgs) -> ExitCode {
    progress::init_logging(args.quiet);
    let mut opts = RunOptions {
        quiet: args.quiet,
        step_delay: step_delay(),
        backend: args.backend,
        ..RunOptions::default()
    };
    let result = match &args.resume {
        Some(dir) => {
            opts.out = dir.clone();
            opts.stop = stop_on_signals();
            resume_run(&opts)
        }
        None => {
            let case = match load(args.case.as_deref()) {
                Ok(case) => case,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            opts.out = args.out.clone().unwrap_or_else(|| default_out(&case));
            opts.force = args.force;
            opts.stop = stop_on_signals();
            run_case(case, &opts)
        }
    };
    match result {
        Ok(s) => {
            debug_assert_eq!(s.status, RunStatus::Finished);
            log::info!("{}", finished_line(&s, &opts.out));
            ExitCode::SUCCESS
        }
        Err(e @ RunError::Interrupted { .. }) => {
            // Asked for, so not an error; said even when quiet.
            eprintln!("isph: {e}");
            ExitCode::from(e.exit_code())
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

fn finished_line(s: &RunSummary, out: &Path) -> String {
    format!(
        "isph: finished `{}`: {} steps to t = {:.6} in {:.1} s ({:.1} steps/s, \
         {:.1} pressure iterations per step), {} frames in {}",
        s.case,
        s.steps,
        s.t_end,
        s.wall_seconds,
        s.steps_per_second,
        s.mean_pressure_iterations,
        s.frames,
        out.display()
    )
}

/// `isph verify`: the operator convergence table of [`isph::verify`] on stdout, and with
/// `--json FILE` its rows as JSON.
fn verify(args: VerifyArgs) -> ExitCode {
    let choice = args.backend.unwrap_or(isph::config::BackendChoice::Cpu);
    let selection = match isph::scheme::select(choice) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let rows = if selection.info.name == "gpu" {
        match isph::verify::run_verification_gpu() {
            Ok(rows) => {
                let adapter = selection.info.adapter.as_deref().unwrap_or("?");
                eprintln!(
                    "isph: verify on the GPU kernels, {adapter}; the Fatehi-Manzari rows \
                     are not on the device and are left out"
                );
                rows
            }
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
        }
    } else {
        if !selection.reason.is_empty() {
            eprintln!("isph: verify on the CPU ({})", selection.reason);
        }
        isph::verify::run_verification()
    };
    print!("{}", isph::verify::format_table(&rows));
    if let Some(path) = &args.json {
        if let Err(e) = isph::io::write_json_atomic(path, &rows) {
            eprintln!("error: cannot write `{}`: {e}", path.display());
            return ExitCode::from(1);
        }
    }
    ExitCode::SUCCESS
}
