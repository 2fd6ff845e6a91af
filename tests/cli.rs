//! The `isph` binary end to end on a tiny case (about 300 particles, 10 steps): outputs,
//! refusal to overwrite a run, exit codes and messages for bad case files and divergence,
//! log levels; forces.csv and the body measures of summary.json on a tiny channel past a
//! cylinder; `validate --report-only` redrawing the committed reports under paper/.
//! Checkpoints and `--resume` are in tests/resume.rs.

mod common;

use common::{arg, assert_exit, case_file, isph, isph_env, read_csv, stderr, temp_dir, tiny_tank};
use isph::testing::Channel;
use std::fs;
use std::path::Path;

/// The tiny tank (12 x 8 fluid particles), 10 steps.
fn tiny() -> String {
    tiny_tank(Some(10))
}

const STEPS_HEADER: &str = "step,t,dt,particles,fluid_particles,free_surface,viscous_u_iters,\
viscous_u_residual,viscous_v_iters,viscous_v_residual,pressure_iters,pressure_residual,\
max_div,max_speed,fluid_volume,near_wall,min_wall_distance,splits,merges,volume_before,\
volume_after_split,volume_after_merge,momentum_x_before,momentum_y_before,\
momentum_x_after_split,momentum_y_after_split,momentum_x_after_merge,momentum_y_after_merge,left_open,inlet_lanes,\
surface_contacts";

fn summary(out: &Path) -> serde_json::Value {
    let text = fs::read_to_string(out.join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// The `file` attributes of frames.pvd, in order.
fn pvd_files(out: &Path) -> Vec<String> {
    let text = fs::read_to_string(out.join("frames.pvd")).unwrap();
    assert!(text.contains("<VTKFile type=\"Collection\""), "{text}");
    text.split("file=\"")
        .skip(1)
        .map(|s| s[..s.find('"').unwrap()].to_string())
        .collect()
}

#[test]
fn run_writes_every_output() {
    let dir = temp_dir("outputs");
    let case = case_file(&dir, "tiny.toml", &tiny());
    let out = dir.join("run");
    let o = isph(&["run", arg(&case), "--out", arg(&out)], &dir);
    assert_exit(&o, 0);
    let err = stderr(&o);
    // Progress lines every 5 steps.
    assert!(err.contains("step       5"), "{err}");
    assert!(err.contains("step      10"), "{err}");
    assert!(err.contains("steps/s"), "{err}");

    // The resolved case reads back to the case that was run.
    let resolved = fs::read_to_string(out.join("case.resolved.toml")).unwrap();
    let back = isph::config::parse_case(&resolved, "case.resolved.toml").unwrap();
    assert_eq!(back, isph::config::load_case(&case).unwrap());
    assert!(resolved.contains("max_steps = 10"), "{resolved}");

    // steps.csv: the header and one row per step.
    let (header, rows) = read_csv(&out.join("steps.csv"));
    assert_eq!(header.join(","), STEPS_HEADER);
    assert_eq!(rows.len(), 10);
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), 31);
        assert_eq!(row[0], (k + 1) as f64, "step column");
        assert!(row[2] > 0.0, "dt > 0");
        assert_eq!(row[4], 96.0, "fluid particles");
        assert!(row[3] > row[4], "walls counted in particles");
        assert!(row[10] >= 1.0, "pressure iterations");
        // A tank at rest: fluid laid half a spacing (0.025) off the walls stays clear of
        // a quarter spacing, and the nearest is within a spacing of the wall line.
        assert_eq!(row[15], 0.0, "fluid particles nearer a wall than dx/4");
        assert_eq!(row[28], 0.0, "fluid particles out through the open top");
        assert!(
            row[16] > 0.0125 && row[16] < 0.05,
            "min wall distance {}",
            row[16]
        );
        // No zones: no split or merge, and the pass's three totals are the store's (the
        // fluid volume column's sum, in the same index order).
        assert_eq!((row[17], row[18]), (0.0, 0.0), "splits, merges");
        assert_eq!((row[19], row[20], row[21]), (row[14], row[14], row[14]));
        assert_eq!((row[24], row[26]), (row[22], row[22]), "momentum x");
        assert_eq!((row[25], row[27]), (row[23], row[23]), "momentum y");
    }

    // Frames: t = 0, every 0.03 of simulated time, the end; all listed and present.
    let files = pvd_files(&out);
    assert!(files.len() >= 3, "{files:?}");
    for (k, f) in files.iter().enumerate() {
        assert_eq!(f, &format!("frames/{k:06}.vtu"));
        let vtu = fs::read_to_string(out.join(f)).unwrap();
        for name in ["velocity", "pressure", "kind", "colour", "id", "volume"] {
            assert!(
                vtu.contains(&format!("Name=\"{name}\"")),
                "{name} missing in {f}"
            );
        }
    }
    assert_eq!(
        fs::read_dir(out.join("frames")).unwrap().count(),
        files.len()
    );

    let png = fs::read(out.join("picture.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let svg = fs::read_to_string(out.join("picture.svg")).unwrap();
    assert!(svg.starts_with("<svg ") && svg.trim_end().ends_with("</svg>"));

    // timings.csv: a row of stage seconds per step.
    let timings = fs::read_to_string(out.join("timings.csv")).unwrap();
    assert!(timings.starts_with("step,neighbours,"), "{timings}");
    assert_eq!(timings.lines().count(), 11);
    // Checkpoints at the start and the end (the default every_steps is 500).
    let ckpts: Vec<String> = fs::read_dir(out.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let mut ckpts = ckpts;
    ckpts.sort();
    assert_eq!(ckpts, ["step-00000000.ckpt", "step-00000010.ckpt"]);

    let s = summary(&out);
    assert_eq!(s["status"], "finished");
    assert!(s["reason"].is_null());
    assert_eq!(s["case"], "tiny");
    assert_eq!(s["steps"], 10);
    assert_eq!(s["fluid_particles"], 96);
    assert_eq!(s["frames"], files.len());
    assert_eq!(s["dx"], 0.05);
    assert_eq!(s["h_over_dx"], 1.3);
    assert_eq!(s["t_end"].as_f64().unwrap(), rows[9][1]);
    assert!(s["failure"].is_null());
    assert_eq!(s["last_checkpoint"], "checkpoints/step-00000010.ckpt");
    assert!(s["wall_seconds"].as_f64().unwrap() > 0.0);
    assert!(s["mean_pressure_iterations"].as_f64().unwrap() >= 1.0);
    assert_provenance(&s["provenance"], &out);
    fs::remove_dir_all(&dir).unwrap();
}

/// A provenance block as src/provenance.rs writes it: this package's version, a 40-hex
/// commit (or "unknown" when built without git) with a boolean or null dirty flag, the
/// SHA-256 of the run's case.resolved.toml (64 lower-case hex digits, checked against the
/// file in `out`), backend "cpu" and a positive thread count.
fn assert_provenance(p: &serde_json::Value, out: &Path) {
    let obj = p
        .as_object()
        .unwrap_or_else(|| panic!("no provenance block: {p}"));
    // serde_json's map is ordered by key.
    let keys: Vec<&str> = obj.keys().map(String::as_str).collect();
    let want = [
        "backend",
        "case_sha256",
        "git_commit",
        "git_dirty",
        "isph_version",
        "threads",
    ];
    assert_eq!(keys, want, "{p}");
    assert_eq!(p["isph_version"], env!("CARGO_PKG_VERSION"));
    let commit = p["git_commit"].as_str().unwrap();
    assert!(
        commit == "unknown"
            || (commit.len() == 40 && commit.chars().all(|c| c.is_ascii_hexdigit())),
        "{commit}"
    );
    assert!(
        p["git_dirty"].is_boolean() || p["git_dirty"].is_null(),
        "{p}"
    );
    let hash = p["case_sha256"].as_str().unwrap();
    assert_eq!(
        hash,
        isph::provenance::sha256_hex(&fs::read_to_string(out.join("case.resolved.toml")).unwrap())
    );
    assert_eq!(p["backend"], "cpu");
    assert!(p["threads"].as_u64().unwrap() >= 1, "{p}");
}

#[test]
fn rerun_needs_force() {
    let dir = temp_dir("force");
    let case = case_file(&dir, "tiny.toml", &tiny_tank(Some(3)));
    let out = dir.join("run");
    let args = ["run", arg(&case), "--out", arg(&out), "--quiet"];
    let o = isph(&args, &dir);
    assert_exit(&o, 0);
    assert!(
        stderr(&o).is_empty(),
        "--quiet prints nothing: {}",
        stderr(&o)
    );
    let before = fs::read_to_string(out.join("summary.json")).unwrap();

    let o = isph(&args, &dir);
    assert_exit(&o, 2);
    let err = stderr(&o);
    assert!(err.starts_with("error: "), "{err}");
    assert!(err.contains("--force"), "{err}");
    assert!(err.contains(arg(&out)), "names the directory: {err}");
    assert_eq!(
        fs::read_to_string(out.join("summary.json")).unwrap(),
        before,
        "the earlier run is untouched"
    );

    // A stray frame of a longer earlier run is removed by --force.
    fs::write(out.join("frames").join("000099.vtu"), "old").unwrap();
    let mut forced = args.to_vec();
    forced.push("--force");
    assert_exit(&isph(&forced, &dir), 0);
    assert_eq!(summary(&out)["status"], "finished");
    assert!(!out.join("frames").join("000099.vtu").exists());
    assert_eq!(
        fs::read_dir(out.join("frames")).unwrap().count(),
        pvd_files(&out).len()
    );
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_case_exits_2_naming_the_key() {
    let dir = temp_dir("bad-case");
    let case = case_file(&dir, "bad.toml", &tiny().replace("dx = 0.05", "dx = -0.05"));
    let out = dir.join("run");
    let o = isph(&["run", arg(&case), "--out", arg(&out)], &dir);
    assert_exit(&o, 2);
    let err = stderr(&o);
    assert!(err.starts_with("error: "), "{err}");
    assert!(err.contains("`resolution.dx` = -0.05"), "{err}");
    assert!(err.contains("bad.toml:"), "names the file and line: {err}");
    assert!(!out.exists(), "nothing written for a bad case");

    // A missing case file and an unknown key: exit 2 too.
    let o = isph(&["run", "no-such-case.toml"], &dir);
    assert_exit(&o, 2);
    assert!(
        stderr(&o).contains("cannot read the case file"),
        "{}",
        stderr(&o)
    );
    let case = case_file(&dir, "typo.toml", &tiny().replace("t_end", "t_ned"));
    let o = isph(&["run", arg(&case)], &dir);
    assert_exit(&o, 2);
    assert!(stderr(&o).contains("time.t_ned"), "{}", stderr(&o));
    fs::remove_dir_all(&dir).unwrap();
}

/// Bad `validate` options exit 2 naming the option, the value and what is allowed,
/// before anything runs or is written.
#[test]
fn bad_validate_options_exit_2_naming_the_option() {
    let dir = temp_dir("bad-validate");
    let out = dir.join("report");
    for (flag, value, allowed) in [
        ("--dx", "0", "must be in (0, 0.5]"),
        ("--height", "2", "must be at least 5"),
        ("--cfl", "1.5", "must be in (0, 1]"),
        ("--upstream", "3", "must be at least 5"),
        ("--downstream", "7", "must be at least 8"),
    ] {
        let o = isph(
            &[
                "validate",
                "cylinder-steady",
                flag,
                value,
                "--out",
                arg(&out),
            ],
            &dir,
        );
        assert_exit(&o, 2);
        let err = stderr(&o);
        assert!(err.contains(&format!("`{flag}` = {value}")), "{err}");
        assert!(err.contains(allowed), "{err}");
        assert!(!out.exists(), "nothing written for a bad option");
    }
    fs::remove_dir_all(&dir).unwrap();
}

/// The validation studies recorded under paper/ (report.md and figures from results.json).
const STUDIES: [&str; 7] = [
    "cylinder-steady",
    "cylinder-steady-dx0.2",
    "cylinder-steady-short",
    "cylinder-steady-short-dx0.2",
    "cylinder-steady-short-h40",
    "laplacian/schwaiger-dx0.2",
    "laplacian/fatehi-manzari-dx0.2",
];

/// Copies of the studies' results.json, and nothing else, in `root/paper/`: a fresh clone's
/// records with nothing beside them (no FV reference file, no figures, no report).
fn study_records(root: &Path) {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    for study in STUDIES {
        let dir = root.join("paper").join(study);
        fs::create_dir_all(&dir).unwrap();
        let from = repo.join("paper").join(study).join("results.json");
        fs::copy(&from, dir.join("results.json")).unwrap();
    }
}

/// `isph validate cylinder-steady --report-only` redraws every committed report byte for
/// byte from its results.json alone: the FV reference is built into the binary, and the
/// compared studies (the resolution table) are the ones results.json records.
#[test]
fn report_only_reproduces_the_committed_reports() {
    let root = temp_dir("report-only");
    study_records(&root);
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    for study in STUDIES {
        let out = format!("paper/{study}");
        let o = isph(
            &[
                "validate",
                "cylinder-steady",
                "--report-only",
                "--out",
                &out,
            ],
            &root,
        );
        assert_exit(&o, 0);
        let committed = fs::read_to_string(repo.join(&out).join("report.md")).unwrap();
        let redrawn = fs::read_to_string(root.join(&out).join("report.md")).unwrap();
        assert_eq!(
            redrawn, committed,
            "{out}/report.md differs from the committed one"
        );
        for figure in [
            "cp_re40.svg",
            "cp_re40.png",
            "u_profile_x2.svg",
            "u_profile_x2.png",
            "cd_history.svg",
            "cd_history.png",
        ] {
            let same = fs::read(repo.join(&out).join(figure)).unwrap()
                == fs::read(root.join(&out).join(figure)).unwrap();
            assert!(same, "{out}/{figure} differs from the committed one");
        }
    }
    fs::remove_dir_all(&root).unwrap();
}

/// A compared study that cannot be read is an error naming it, and no report is written
/// (never a report silently without its table); so is a reference file that cannot be read.
#[test]
fn report_only_refuses_a_missing_comparison() {
    let root = temp_dir("report-only-missing");
    study_records(&root);
    fs::remove_dir_all(root.join("paper/cylinder-steady-short-h40")).unwrap();
    let args = ["validate", "cylinder-steady", "--report-only"];
    let o = isph(
        &[&args[..], &["--out", "paper/cylinder-steady"]].concat(),
        &root,
    );
    assert_exit(&o, 3);
    let err = stderr(&o);
    assert!(
        err.contains("--compare paper/cylinder-steady-short-h40"),
        "{err}"
    );
    assert!(!root.join("paper/cylinder-steady/report.md").exists());
    let o = isph(
        &[
            &args[..],
            &["--out", "paper/cylinder-steady-short-dx0.2"],
            &["--reference", "none.json"],
        ]
        .concat(),
        &root,
    );
    assert_exit(&o, 3);
    assert!(stderr(&o).contains("none.json"), "{}", stderr(&o));
    assert!(!root
        .join("paper/cylinder-steady-short-dx0.2/report.md")
        .exists());
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn diverged_run_exits_3_with_summary() {
    let dir = temp_dir("diverged");
    // One BiCGStab iteration to 1e-14 cannot converge: the first step fails.
    let text = format!(
        "{}[solver]\nmax_iterations = 1\ntolerance = 1e-14\n",
        tiny()
    );
    let case = case_file(&dir, "div.toml", &text);
    let out = dir.join("run");
    let o = isph(&["run", arg(&case), "--out", arg(&out)], &dir);
    assert_exit(&o, 3);
    let err = stderr(&o);
    assert!(
        err.contains("error: the run diverged at step 1 (t = 0.000000) in stage `viscous-u`"),
        "{err}"
    );
    assert!(err.contains("did not converge"), "{err}");
    // No particle is named by a failed solve: the fastest one is reported.
    assert!(err.contains("fastest fluid particle: particle "), "{err}");
    assert!(
        err.contains("hint: ") && err.contains("solver.max_iterations"),
        "{err}"
    );
    assert!(err.contains("step-00000000.ckpt"), "{err}");
    let s = summary(&out);
    assert_eq!(s["status"], "diverged");
    let reason = s["reason"].as_str().unwrap();
    assert!(
        reason.contains("step 1") && reason.contains("did not converge"),
        "{reason}"
    );
    assert_eq!(s["steps"], 0);
    assert_eq!(s["failure"]["stage"], "viscous-u");
    assert_eq!(s["failure"]["step"], 1);
    assert_eq!(s["failure"]["particle"]["role"], "fastest fluid particle");
    assert_eq!(s["failure"]["particle"]["kind"], "Fluid");
    assert!(s["failure"]["suggestion"]
        .as_str()
        .unwrap()
        .contains("solver.max_iterations"));
    // The last good checkpoint (the initial state) is kept.
    assert_eq!(s["last_checkpoint"], "checkpoints/step-00000000.ckpt");
    assert!(out.join("checkpoints").join("step-00000000.ckpt").exists());
    // The initial frame and the failing state.
    assert_eq!(pvd_files(&out).len(), 2);
    assert_eq!(s["frames"], 2);
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn default_out_dir_is_out_slash_case_name() {
    let dir = temp_dir("default-out");
    let case = case_file(&dir, "tiny.toml", &tiny_tank(Some(2)));
    let o = isph(&["run", arg(&case), "-q"], &dir);
    assert_exit(&o, 0);
    assert_eq!(summary(&dir.join("out").join("tiny"))["steps"], 2);
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn help_shows_examples() {
    let dir = std::env::temp_dir();
    let o = isph(&["--help"], &dir);
    assert_exit(&o, 0);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("Examples:") && text.contains("isph run"),
        "{text}"
    );
    let o = isph(&["run", "--help"], &dir);
    assert_exit(&o, 0);
    let text = String::from_utf8_lossy(&o.stdout);
    for s in [
        "Examples:",
        "--out",
        "--force",
        "--quiet",
        "--resume",
        "summary.json",
        "checkpoints/",
        "ISPH_LOG",
        "interrupted",
    ] {
        assert!(text.contains(s), "`{s}` missing:\n{text}");
    }
    // Unknown options are usage errors (exit 2).
    assert_exit(&isph(&["run", "--bogus"], &dir), 2);
}

#[test]
fn verify_prints_the_table_and_writes_json() {
    let dir = temp_dir("verify");
    let json = dir.join("verify.json");
    let o = isph(&["verify", "--json", arg(&json)], &dir);
    assert_exit(&o, 0);
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.starts_with("operator"), "{table}");
    let rows: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&json).unwrap()).unwrap();
    let rows = rows.as_array().unwrap();
    assert!(!rows.is_empty());
    assert_eq!(table.lines().count(), rows.len() + 1, "{table}");
    fs::remove_dir_all(&dir).unwrap();
}

/// ISPH_LOG sets the level: `error` silences progress, `debug` adds a line per step with
/// stage timings, a bad value is a warning; --quiet wins over ISPH_LOG.
#[test]
fn log_levels() {
    let dir = temp_dir("log");
    let case = case_file(&dir, "tiny.toml", &tiny_tank(Some(3)));
    let run = |out: &str, env: &[(&str, &str)], quiet: bool| {
        let mut args = vec!["run", arg(&case), "--out", out];
        if quiet {
            args.push("-q");
        }
        let o = isph_env(&args, &dir, env);
        assert_exit(&o, 0);
        stderr(&o)
    };
    assert_eq!(run("a", &[("ISPH_LOG", "error")], false), "");
    let err = run("b", &[("ISPH_LOG", "debug")], false);
    for step in 1..=3 {
        assert!(err.contains(&format!("debug: step {step:>7}")), "{err}");
    }
    assert!(err.contains("stages s: neighbours"), "{err}");
    assert!(err.contains("debug: checkpoint"), "{err}");
    assert!(err.contains("isph: finished"), "{err}");
    let err = run("c", &[("ISPH_LOG", "loud")], false);
    assert!(
        err.contains("warning: ISPH_LOG=\"loud\" is not a log level"),
        "{err}"
    );
    assert!(err.contains("isph: finished"), "{err}");
    assert_eq!(run("d", &[("ISPH_LOG", "debug")], true), "");
    fs::remove_dir_all(&dir).unwrap();
}

/// A bad [checkpoint] table is a case-file error (exit 2) naming the key; a directory
/// holding only checkpoints is a run that is not overwritten without --force.
#[test]
fn checkpoint_table_errors_and_refusal() {
    let dir = temp_dir("ckpt-table");
    for (text, key, allowed) in [
        (
            "[checkpoint]\nevery_minutes = -1.0\n",
            "`checkpoint.every_minutes` = -1.0",
            "must be a non-negative number",
        ),
        (
            "[checkpoint]\nevery = 3\n",
            "`checkpoint.every` = 3",
            "one of: every_steps, every_minutes, keep",
        ),
        (
            "[checkpoint]\nevery_steps = -5\n",
            "`checkpoint.every_steps` = -5",
            "must be a non-negative integer",
        ),
        (
            "[checkpoint]\nkeep = 0\n",
            "`checkpoint.keep` = 0",
            "must be at least 1",
        ),
    ] {
        let case = case_file(&dir, "bad.toml", &format!("{}{text}", tiny()));
        let o = isph(&["run", arg(&case), "--out", "never"], &dir);
        assert_exit(&o, 2);
        let err = stderr(&o);
        assert!(err.contains("bad.toml:25: "), "{err}");
        assert!(err.contains(key) && err.contains(allowed), "{err}");
        assert!(!dir.join("never").exists());
    }

    let out = dir.join("run");
    fs::create_dir_all(out.join("checkpoints")).unwrap();
    let case = case_file(&dir, "tiny.toml", &tiny());
    let o = isph(&["run", arg(&case), "--out", arg(&out)], &dir);
    assert_exit(&o, 2);
    let err = stderr(&o);
    assert!(
        err.contains("already holds a run (checkpoints exists)"),
        "{err}"
    );
    assert!(err.contains("--force") && err.contains("--resume"), "{err}");
    fs::remove_dir_all(&dir).unwrap();
}

/// A small channel past a cylinder (inlet, outlet, no-slip side walls, dx 0.25, about 800
/// particles, 6 steps).
fn cylinder() -> String {
    let channel = Channel {
        name: "tiny-cylinder",
        x: [-2.0, 4.0],
        y: [-2.0, 2.0],
        inlet: Some(1.0),
        sides: "wall",
        cylinder: Some(1.0),
        re: 20.0,
        dx: 0.25,
        t_end: 10.0,
        max_steps: Some(6),
    };
    channel.toml() + "[output]\nframe_interval = 1.0\nlog_every = 2\n"
}

/// The summary keys of the body measures.
const BODY_KEYS: [&str; 7] = [
    "mean_cd",
    "mean_cl",
    "cl_amplitude",
    "lift_frequency",
    "wake_length",
    "separation_angle_deg",
    "blockage",
];

/// A case with a body writes forces.csv (header, one row per step at the times of
/// steps.csv, finite coefficients whose parts add up), the progress lines show the same
/// Cd, and summary.json has the body measures (numbers or null) with the blockage and the
/// mean drag of the last half of the record. Without a body: no forces.csv, all null.
#[test]
fn bodies_write_forces_and_summary_measures() {
    let dir = temp_dir("forces");
    let case = case_file(&dir, "cyl.toml", &cylinder());
    let out = dir.join("run");
    let o = isph(&["run", arg(&case), "--out", arg(&out)], &dir);
    assert_exit(&o, 0);
    let err = stderr(&o);

    let (header, rows) = read_csv(&out.join("forces.csv"));
    assert_eq!(header.join(","), "t,cd,cl,cd_p,cd_v,cl_p,cl_v");
    assert_eq!(rows.len(), 6, "{rows:?}");
    let step_t: Vec<f64> = read_csv(&out.join("steps.csv"))
        .1
        .iter()
        .map(|r| r[1])
        .collect();
    for (row, t) in rows.iter().zip(&step_t) {
        assert_eq!(row.len(), 7);
        assert_eq!(row[0], *t, "forces.csv t is the step's t");
        assert!(row.iter().all(|v| v.is_finite()), "{row:?}");
        assert!(row[1] > 0.0, "drag on a body in a stream: {row:?}");
        assert!((row[1] - row[3] - row[4]).abs() < 1e-9 * row[1].abs().max(1.0));
        assert!((row[2] - row[5] - row[6]).abs() < 1e-9);
    }
    // The progress line at step 2 shows the Cd of forces.csv.
    let line = err
        .lines()
        .find(|l| l.starts_with("step       2"))
        .unwrap_or_else(|| panic!("{err}"));
    assert!(
        line.contains(&format!("Cd {:.4}", rows[1][1])),
        "{line}\n{rows:?}"
    );

    let s = summary(&out);
    for key in BODY_KEYS {
        let v = &s[key];
        assert!(
            v.is_null() || v.as_f64().is_some_and(f64::is_finite),
            "{key} = {v}"
        );
        assert!(s.as_object().unwrap().contains_key(key), "{key} missing");
    }
    assert_eq!(s["blockage"], 0.25);
    // The mean over the last half by time: rows from t >= t_end - (t_end - t_1) / 2.
    let mean_cd = s["mean_cd"].as_f64().unwrap();
    let (lo, hi) = rows[2..]
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), r| (a.min(r[1]), b.max(r[1])));
    assert!((lo..=hi).contains(&mean_cd), "{mean_cd} in {lo}..{hi}");
    assert!(s["cl_amplitude"].as_f64().unwrap() >= 0.0);
    // A symmetric start: no lift oscillation to measure yet.
    assert!(s["lift_frequency"].is_null());

    // No body: no forces.csv, every body measure null.
    let case = case_file(&dir, "tiny.toml", &tiny_tank(Some(2)));
    let out = dir.join("tank");
    let args = ["run", arg(&case), "--out", arg(&out), "-q"];
    assert_exit(&isph(&args, &dir), 0);
    assert!(!out.join("forces.csv").exists());
    let s = summary(&out);
    for key in BODY_KEYS {
        assert!(s.as_object().unwrap().contains_key(key), "{key} missing");
        assert!(s[key].is_null(), "{key} = {}", s[key]);
    }
    fs::remove_dir_all(&dir).unwrap();
}

/// The built-in demo case stays a valid case file.
#[test]
fn demo_case_is_valid() {
    let text = include_str!("../cases/demo.toml");
    let case = isph::config::parse_case(text, "demo.toml").unwrap();
    assert_eq!(case.name, "demo-cylinder");
    // The demo is the paper's object (a cylinder) and writes forces; it stays short:
    // at most ~20k particles and t_end <= 20 keep it to a few minutes on 2 cores.
    assert_eq!(case.bodies.len(), 1);
    let fluid: f64 = case
        .fluid
        .iter()
        .map(|r| (r.x[1] - r.x[0]) * (r.y[1] - r.y[0]))
        .sum();
    assert!(fluid / case.resolution.dx.powi(2) <= 20_000.0 && case.time.t_end <= 20.0);
}

// `isph validate dam-break` end to end on a coarse, short study (dx = 0.1 and 0.05, the
// column 10 and 20 particles wide, to t = 0.75): the report, results.json, figures and
// pictures are written; `--report-only` redraws the same report; bad options exit 2.

#[test]
fn dam_break_study_writes_report_and_redraws_it() {
    let dir = temp_dir("dam-break");
    let out = dir.join("report");
    let o = isph(
        &[
            "validate",
            "dam-break",
            "--dx",
            "0.1",
            "--dx",
            "0.05",
            "--t-end",
            "0.75",
            "--out",
            arg(&out),
            "--quiet",
        ],
        &dir,
    );
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    // Exit 0 when both ran to t_end, 3 when one stopped early; the report is written
    // either way and says which.
    let code = o.status.code();
    assert!(matches!(code, Some(0) | Some(3)), "{}", stderr(&o));
    assert!(stdout.contains("report: "), "{stdout}");
    for f in [
        "report.md",
        "results.json",
        "front.svg",
        "front.png",
        "height.svg",
        "height.png",
        "volume.svg",
        "volume.png",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let md = fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Pass criteria (issue 8)"), "{md}");
    assert!(md.contains("fronts at dx = 0.1 and 0.05 within 3%"), "{md}");
    assert!(md.contains("no particle escaping (dx = 0.05)"), "{md}");
    assert!(
        md.contains(
            "| T | Martin & Moyce | isph dx = 0.1 | difference | isph dx = 0.05 | difference |"
        ),
        "{md}"
    );
    assert!(
        md.contains("validate dam-break --dx 0.1 --dx 0.05 --t-end 0.75"),
        "{md}"
    );
    // The first point of the experiment (T = 0.832, t = 0.588) is reached by both runs
    // (the case runs to about t = 0.65 before the free-surface physics fix).
    let row = md
        .lines()
        .find(|l| l.starts_with("| 0.832 | 1.217 |"))
        .unwrap();
    assert!(!row.contains(" - |"), "{row}");
    // T = 1 is due at t = 0.707: a picture at dx = 0.1 is drawn if the run got there.
    let v: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let runs = v.as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0]["dx"], 0.1);
    for r in runs {
        // At t = 0 the front is the column's width and the height its height.
        let s0 = &r["samples"][0];
        assert!((s0["front"].as_f64().unwrap() - 1.0).abs() < 1e-9, "{s0}");
        assert!((s0["height"].as_f64().unwrap() - 2.0).abs() < 1e-9, "{s0}");
        for (t, file) in r["pictures"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| (p[0].as_f64().unwrap(), p[1].as_str().unwrap()))
        {
            assert!(t >= 1.0, "{file} at T = {t}");
            for ext in ["svg", "png"] {
                assert!(out.join(format!("{file}.{ext}")).exists(), "{file}.{ext}");
            }
        }
        let p = &r["provenance"];
        assert_eq!(p["backend"], "cpu", "{r}");
        assert_eq!(p["case_sha256"].as_str().unwrap().len(), 64, "{p}");
    }
    assert!(md.contains("## Provenance"), "{md}");
    // --report-only redraws the same report from results.json.
    fs::remove_file(out.join("report.md")).unwrap();
    let o = isph(
        &["validate", "dam-break", "--report-only", "--out", arg(&out)],
        &dir,
    );
    // The same exit status: 3 when a run of the study stopped early.
    assert_eq!(o.status.code(), code, "{}", stderr(&o));
    assert_eq!(fs::read_to_string(out.join("report.md")).unwrap(), md);
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn dam_break_bad_options_exit_2_writing_nothing() {
    let dir = temp_dir("dam-break-bad");
    let out = dir.join("report");
    for (flag, value, allowed) in [
        ("--dx", "0.2", "must be in (0, 0.1]"),
        ("--dx", "0.03", "must divide the column width 1"),
        ("--t-end", "0", "must be a positive number"),
    ] {
        let o = isph(
            &["validate", "dam-break", flag, value, "--out", arg(&out)],
            &dir,
        );
        assert_exit(&o, 2);
        let err = stderr(&o);
        assert!(err.contains(&format!("`{flag}` = {value}")), "{err}");
        assert!(err.contains(allowed), "{err}");
        assert!(!out.exists(), "nothing written for a bad option");
    }
    // A cylinder-steady option is refused, not ignored.
    for (flag, value) in [("--cfl", "0.1"), ("--reference", "fv.json")] {
        let o = isph(
            &["validate", "dam-break", flag, value, "--out", arg(&out)],
            &dir,
        );
        assert_exit(&o, 2);
        let err = stderr(&o);
        assert!(
            err.contains(&format!("`{flag}` is an option of cylinder-steady")),
            "{err}"
        );
        assert!(!out.exists());
    }
    fs::remove_dir_all(&dir).unwrap();
}

/// `isph validate table1`: bad options exit 2 before anything is written; a
/// cylinder-steady option is refused. (The study itself is long: its report writer is
/// tested on synthetic results in `validate_table1`.)
#[test]
fn table1_bad_options_exit_2_writing_nothing() {
    let dir = temp_dir("table1-bad");
    let out = dir.join("report");
    for (flag, value, allowed) in [
        ("--dx", "0.5", "must be in (0, 0.25]"),
        ("--t-end", "0", "must be a positive number"),
        (
            "--height",
            "10",
            "is an option of cylinder-steady, not of table1",
        ),
    ] {
        let o = isph(
            &["validate", "table1", flag, value, "--out", arg(&out)],
            &dir,
        );
        assert_exit(&o, 2);
        let err = stderr(&o);
        assert!(err.contains(allowed), "{err}");
        assert!(!out.exists(), "nothing written for a bad option");
    }
    fs::remove_dir_all(&dir).unwrap();
}

/// `--backend`: `auto` runs on the CPU (the GPU backend runs most stages on the host)
/// and the log says why; `gpu` runs on an adapter with f64 shaders (lavapipe in CI),
/// the log and `summary.json` naming it and the stages that ran on the device, and
/// without one exits 2 before writing anything, saying that no adapter with f64
/// shaders exists; a bad name is refused by the argument parser; `[solver] backend` in
/// the case does the same as the flag.
#[test]
fn backend_choice_is_logged_or_refused() {
    let dir = temp_dir("backend");
    let case = case_file(&dir, "tiny.toml", &tiny_tank(Some(2)));
    let out = dir.join("auto");
    let o = isph(
        &["run", arg(&case), "--out", arg(&out), "--backend", "auto"],
        &dir,
    );
    assert_exit(&o, 0);
    let err = stderr(&o);
    assert!(err.contains("isph: backend cpu ("), "{err}");
    assert!(err.contains("auto: "), "the reason: {err}");
    assert_eq!(summary(&out)["provenance"]["backend"], "cpu");

    #[cfg(feature = "gpu")]
    let have_gpu = isph::gpu::shared().is_ok();
    #[cfg(not(feature = "gpu"))]
    let have_gpu = false;
    for (name, args) in [("flag", vec!["--backend", "gpu"]), ("case", vec![])] {
        let case = if args.is_empty() {
            let text = tiny_tank(Some(2)) + "[solver]\nbackend = \"gpu\"\n";
            case_file(&dir, "gpu.toml", &text)
        } else {
            case.clone()
        };
        let out = dir.join(name);
        let mut all = vec!["run", arg(&case), "--out", arg(&out)];
        all.extend(args);
        let o = isph(&all, &dir);
        let err = stderr(&o);
        if have_gpu {
            assert_exit(&o, 0);
            assert!(err.contains("isph: backend gpu on "), "{err}");
            assert!(err.contains("on the device: "), "{err}");
            assert!(err.contains("every other stage on the host"), "{err}");
            let p = &summary(&out)["provenance"];
            assert_eq!(p["backend"], "gpu");
            assert!(
                p["adapter"].as_str().is_some_and(|a| a.contains("f64")),
                "{p}"
            );
            let stages = p["device_stages"].as_array().unwrap();
            for stage in ["neighbours", "pressure_increment", "correction"] {
                assert!(
                    stages
                        .iter()
                        .any(|s| s.as_str().unwrap().starts_with(stage)),
                    "{stage}: {p}"
                );
            }
            continue;
        }
        assert_exit(&o, 2);
        // Mesa's Vulkan loader may print its own lines first (XDG_RUNTIME_DIR unset).
        assert!(
            err.lines().any(|l| l.starts_with("error: backend `gpu`")),
            "{err}"
        );
        assert!(
            err.contains("f64") || err.contains("without the `gpu` feature"),
            "{err}"
        );
        assert!(!out.exists(), "nothing written: {}", out.display());
    }

    let o = isph(&["run", arg(&case), "--backend", "cuda"], &dir);
    assert_exit(&o, 2);
    assert!(stderr(&o).contains("cpu, gpu or auto"), "{}", stderr(&o));
    fs::remove_dir_all(&dir).unwrap();
}

/// `isph bench` times each size in a child process and prints one row per size with
/// its particle count; a size that is not a count and `--steps 0` exit 2 naming the
/// option.
#[test]
fn bench_prints_a_row_per_size_and_refuses_bad_sizes() {
    let dir = temp_dir("bench");
    let o = isph(&["bench", "--sizes", "500,1k", "--steps", "1"], &dir);
    assert_exit(&o, 0);
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let rows: Vec<&str> = out
        .lines()
        .filter(|l| l.split_whitespace().nth(1) == Some("cpu"))
        .collect();
    assert_eq!(rows.len(), 2, "{out}");
    for (row, size) in rows.iter().zip(["500", "1k"]) {
        assert!(row.trim_start().starts_with(size), "{row}");
    }
    let o = isph(&["bench", "--sizes", "ten"], &dir);
    assert_exit(&o, 2);
    assert!(stderr(&o).contains("--sizes"), "{}", stderr(&o));
    let o = isph(&["bench", "--steps", "0"], &dir);
    assert_exit(&o, 2);
    assert!(stderr(&o).contains("--steps"), "{}", stderr(&o));
}

/// (operator, lattice, field) of a table row as JSON.
fn row_key(r: &serde_json::Value) -> (String, String, String) {
    let s = |k: &str| r[k].as_str().unwrap().to_string();
    (s("operator"), s("lattice"), s("field"))
}

/// A JSON array of numbers.
fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// `isph verify --backend gpu` (issue 12): the operator table from the GPU kernels is
/// the CPU's table to round-off. Each entry (l2 and linf error at each dx) is compared
/// with the CPU's within `isph::verify::roundoff_bounds` (the bound derived there from
/// the CPU's terms: the two backends evaluate the same sums, and may round differently);
/// the observed orders within what those bounds allow of a least-squares slope; rows
/// exact on one backend are exact on the other. Every CPU row is there but the
/// Fatehi-Manzari Laplacian's (no kernel yet).
///
/// Without an adapter with f64 shaders the test checks the plain refusal (exit 2, the
/// reason named) and says on stderr that the comparison was skipped; with
/// `ISPH_REQUIRE_GPU=1` (CI, on Mesa's lavapipe) it fails instead.
#[test]
fn verify_gpu_table_matches_the_cpu_within_round_off() {
    use std::io::Write;
    let dir = temp_dir("verify-gpu");
    let (cpu_json, gpu_json) = (dir.join("cpu.json"), dir.join("gpu.json"));
    assert_exit(&isph(&["verify", "--json", arg(&cpu_json)], &dir), 0);
    let o = isph(
        &["verify", "--backend", "gpu", "--json", arg(&gpu_json)],
        &dir,
    );
    let err = stderr(&o);
    if o.status.code() == Some(2) && err.lines().any(|l| l.starts_with("error: backend `gpu`")) {
        // The refusal: plain, before any table.
        assert!(
            err.contains("f64") || err.contains("without the `gpu` feature"),
            "{err}"
        );
        assert!(o.stdout.is_empty() && !gpu_json.exists());
        if std::env::var_os("ISPH_REQUIRE_GPU").is_some_and(|v| v != "0") {
            panic!(
                "ISPH_REQUIRE_GPU is set but `isph verify --backend gpu` found no adapter: {err}"
            );
        }
        let _ = writeln!(
            std::io::stderr(),
            "GPU test verify_gpu_table_matches_the_cpu_within_round_off: SKIPPED: {err}"
        );
        fs::remove_dir_all(&dir).unwrap();
        return;
    }
    assert_exit(&o, 0);
    assert!(err.contains("isph: verify on the GPU kernels, "), "{err}");
    let read = |p: &std::path::Path| -> Vec<serde_json::Value> {
        serde_json::from_str::<serde_json::Value>(&fs::read_to_string(p).unwrap())
            .unwrap()
            .as_array()
            .unwrap()
            .clone()
    };
    let (cpu, gpu) = (read(&cpu_json), read(&gpu_json));
    let table = String::from_utf8_lossy(&o.stdout);
    assert_eq!(table.lines().count(), gpu.len() + 1, "{table}");
    let fm = "laplacian-fatehi-manzari";
    let want: Vec<_> = cpu.iter().map(row_key).filter(|k| k.0 != fm).collect();
    let got: Vec<_> = gpu.iter().map(row_key).collect();
    assert_eq!(
        got, want,
        "the GPU table has the CPU's rows, in order, but the FM rows"
    );

    let ops = [
        isph::verify::Operator::Gradient,
        isph::verify::Operator::Divergence,
        isph::verify::Operator::Laplacian,
        isph::verify::Operator::RhieChowDivergence,
    ];
    let bounds: Vec<serde_json::Value> = isph::verify::roundoff_bounds(&ops)
        .iter()
        .map(|b| serde_json::to_value(b).unwrap())
        .collect();
    let (mut worst, mut same, mut entries) = (0.0f64, 0, 0);
    for g in &gpu {
        let c = cpu.iter().find(|c| row_key(c) == row_key(g)).unwrap();
        let b = bounds.iter().find(|b| row_key(b) == row_key(g)).unwrap();
        assert_eq!(floats(&g["dx"]), floats(&c["dx"]), "{:?}", row_key(g));
        for norm in ["l2", "linf"] {
            let (gv, cv, bv) = (floats(&g[norm]), floats(&c[norm]), floats(&b[norm]));
            for k in 0..cv.len() {
                let d = (gv[k] - cv[k]).abs();
                assert!(
                    d <= bv[k],
                    "{:?} {norm} at dx {}: gpu {:e} cpu {:e} differ by {d:e} > bound {:e}",
                    row_key(g),
                    floats(&c["dx"])[k],
                    gv[k],
                    cv[k],
                    bv[k]
                );
                worst = worst.max(d / bv[k]);
                same += usize::from(d == 0.0);
                entries += 1;
            }
        }
        // The order: the least-squares slope sum_k w_k ln l2_k with w_k = (x_k - mean)
        // / sxx, x = ln dx, moves by at most sum |w_k| |d ln l2_k|, and |d ln l2_k| <=
        // delta_k / (l2_k - delta_k) for delta_k = the l2 bound.
        match (g["order"].as_f64(), c["order"].as_f64()) {
            (None, None) => {}
            (Some(go), Some(co)) => {
                let x: Vec<f64> = floats(&c["dx"]).iter().map(|v| v.ln()).collect();
                let mx = x.iter().sum::<f64>() / x.len() as f64;
                let sxx: f64 = x.iter().map(|v| (v - mx) * (v - mx)).sum();
                let (cl, bl) = (floats(&c["l2"]), floats(&b["l2"]));
                let bound: f64 = (0..x.len())
                    .map(|k| {
                        assert!(bl[k] < cl[k], "{:?}: bound above the error", row_key(g));
                        (x[k] - mx).abs() / sxx * bl[k] / (cl[k] - bl[k])
                    })
                    .sum();
                assert!(
                    (go - co).abs() <= bound,
                    "{:?}: order {go} against the CPU's {co} (bound {bound:e})",
                    row_key(g)
                );
            }
            (go, co) => panic!(
                "{:?}: order {go:?} on the GPU, {co:?} on the CPU",
                row_key(g)
            ),
        }
    }
    let _ = writeln!(
        std::io::stderr(),
        "verify --backend gpu: {} rows, {entries} entries, {same} equal to the CPU's, \
         largest |gpu - cpu| / bound = {worst:.3e}",
        gpu.len()
    );
    fs::remove_dir_all(&dir).unwrap();
}

/// SIGTERM during `validate dam-break` stops each run after its step in progress and
/// still writes results.json and the report, which names the interruption and the time
/// reached (a long study stopped by hand keeps what it computed); exit 3, as for a run
/// that stopped early.
#[test]
fn dam_break_study_interrupted_writes_its_report() {
    let dir = temp_dir("dam-break-sigterm");
    let out = dir.join("report");
    let mut child = std::process::Command::new(common::ISPH)
        .args([
            "validate",
            "dam-break",
            "--dx",
            "0.1",
            "--t-end",
            "50",
            "--out",
            arg(&out),
            "--quiet",
        ])
        .current_dir(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The picture at T = 1 is written at t = 0.71: the run is well under way.
    let first = out.join("surface-dx0.1-T1.0.svg");
    let start = std::time::Instant::now();
    while !first.exists() {
        assert!(
            start.elapsed().as_secs() < 120,
            "no picture after 2 minutes"
        );
        assert!(child.try_wait().unwrap().is_none(), "the study ended early");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let kill = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    assert_exit(&o, 3);
    let report = fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("interrupted by SIGTERM at step"),
        "{report}"
    );
    let results: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let t = results[0]["t_reached"].as_f64().unwrap();
    assert!(t > 0.7 && t < 50.0, "t reached {t}");
    fs::remove_dir_all(&dir).unwrap();
}
