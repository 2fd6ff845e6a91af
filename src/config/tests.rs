use super::*;
use crate::testing::Tank;
use proptest::prelude::*;

/// The hydrostatic tank: a valid case that leaves most keys at their defaults
/// (`dx = 0.05` on line 17; 19 lines).
fn tank() -> String {
    Tank {
        name: "hydrostatic-tank",
        width: 1.0,
        height: 1.5,
        depth: 1.0,
        dx: 0.05,
        t_end: 1.0,
        max_steps: None,
    }
    .toml()
}

/// The tank with `from` (which must occur exactly once) replaced by `to`.
fn edited(from: &str, to: &str) -> String {
    let tank = tank();
    assert_eq!(tank.matches(from).count(), 1, "`{from}` must occur once");
    tank.replacen(from, to, 1)
}

/// The error for the tank with one edit.
fn bad(from: &str, to: &str) -> CaseError {
    let text = edited(from, to);
    match parse_case(&text, "tank.toml") {
        Ok(case) => panic!("accepted after `{from}` -> `{to}`: {case:?}"),
        Err(e) => e,
    }
}

#[test]
fn tank_parses_with_defaults() {
    let case = parse_case(&tank(), "tank.toml").unwrap();
    assert_eq!(case.name, "hydrostatic-tank");
    assert_eq!(case.domain.x, [0.0, 1.0]);
    assert_eq!(case.domain.top, Side::Open);
    assert_eq!(case.fluid.len(), 1);
    assert_eq!(case.fluid[0].surface_wave, None);
    assert_eq!(case.physics.gravity, [0.0, -1.0]);
    assert_eq!(case.physics.initial_pressure, InitialPressure::Hydrostatic);
    assert_eq!(case.physics.initial_velocity, InitialVelocity::Rest);
    assert_eq!(case.physics.reference_velocity, 1.0);
    assert_eq!(case.resolution.h_over_dx, 1.3);
    assert_eq!(case.resolution.dummy_layers, 0);
    assert_eq!(dummy_layers(&case), 3);
    assert_eq!(case.time.cfl, 0.2);
    assert_eq!(case.time.force_number, 0.25);
    assert_eq!(case.time.dt, None);
    assert_eq!(case.solver, Solver::default());
    assert_eq!(case.shifting, Shifting::default());
    assert_eq!(case.free_surface, FreeSurface::default());
    assert_eq!(case.rhie_chow, RhieChow::default());
    assert_eq!(case.operators.laplacian, Laplacian::Schwaiger);
    assert_eq!(case.output, Output::default());
    assert_eq!(case.checkpoint, Checkpoint::default());
}

/// `[operators] laplacian` takes both names; an unknown one is an error at its line
/// that names the key and both allowed values.
#[test]
fn laplacian_option() {
    let text = format!("{}[operators]\nlaplacian = \"fatehi-manzari\"\n", tank());
    let case = parse_case(&text, "tank.toml").unwrap();
    assert_eq!(case.operators.laplacian, Laplacian::FatehiManzari);
    let text = format!("{}[operators]\nlaplacian = \"schwaiger\"\n", tank());
    let case = parse_case(&text, "tank.toml").unwrap();
    assert_eq!(case.operators.laplacian, Laplacian::Schwaiger);
    let err = bad(
        "t_end = 1.0\n",
        "t_end = 1.0\n[operators]\nlaplacian = \"fatemi\"\n",
    );
    assert_eq!(
        (err.key.as_str(), err.line),
        ("operators.laplacian", Some(21))
    );
    let msg = err.to_string();
    for word in ["fatemi", "schwaiger", "fatehi-manzari"] {
        assert!(msg.contains(word), "`{word}` missing from: {msg}");
    }
}

#[test]
fn checkpoint_table_defaults_and_values() {
    let d = Checkpoint::default();
    assert_eq!((d.every_steps, d.every_minutes, d.keep), (500, 10.0, 2));
    let text = format!(
        "{}[checkpoint]\nevery_steps = 50\nevery_minutes = 0.5\n",
        tank()
    );
    let case = parse_case(&text, "tank.toml").unwrap();
    assert_eq!(
        case.checkpoint,
        Checkpoint {
            every_steps: 50,
            every_minutes: 0.5,
            keep: 2
        }
    );
    // 0 switches either trigger off.
    let text = format!(
        "{}[checkpoint]\nevery_steps = 0\nevery_minutes = 0\nkeep = 1\n",
        tank()
    );
    assert!(parse_case(&text, "tank.toml").is_ok());
    // The resolved case writes the table out and reads it back.
    let resolved = resolved_toml(&case);
    assert!(
        resolved.contains("[checkpoint]\nevery_steps = 50\nevery_minutes = 0.5\nkeep = 2\n"),
        "{resolved}"
    );
    assert_eq!(parse_case(&resolved, "resolved.toml").unwrap(), case);
}

#[test]
fn name_defaults_to_file_stem() {
    let text = edited("name = \"hydrostatic-tank\"\n", "");
    let case = parse_case(&text, "cases/dam-break.toml").unwrap();
    assert_eq!(case.name, "dam-break");
}

#[test]
fn load_case_reads_files_and_reports_io_errors() {
    let dir = std::env::temp_dir().join(format!("isph-config-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tank2.toml");
    std::fs::write(&path, edited("name = \"hydrostatic-tank\"\n", "")).unwrap();
    let case = load_case(&path).unwrap();
    assert_eq!(case.name, "tank2");
    std::fs::remove_dir_all(&dir).unwrap();

    let err = load_case(&dir.join("missing.toml")).unwrap_err();
    assert_eq!(err.key, "");
    assert_eq!(err.line, None);
    assert!(
        err.allowed.starts_with("cannot read the case file"),
        "{err}"
    );
}

#[test]
fn dummy_layers_explicit_or_full_support() {
    let mut case = parse_case(&tank(), "tank.toml").unwrap();
    case.resolution.h_over_dx = 1.5;
    assert_eq!(dummy_layers(&case), 3);
    case.resolution.h_over_dx = 1.0;
    assert_eq!(dummy_layers(&case), 2);
    case.resolution.dummy_layers = 5;
    assert_eq!(dummy_layers(&case), 5);
}

#[test]
fn resolved_toml_round_trips() {
    let case = parse_case(&tank(), "tank.toml").unwrap();
    let text = resolved_toml(&case);
    // Every default is written out.
    for key in [
        "h_over_dx",
        "dummy_layers",
        "cfl",
        "force_number",
        "max_steps",
        "tolerance",
        "method",
        "preconditioner",
        "coefficient",
        "free_surface_factor",
        "scan_radius",
        "eigenvalue_threshold",
        "[rhie_chow]",
        "[operators]",
        "laplacian",
        "frame_interval",
        "log_every",
        "[checkpoint]",
        "every_steps",
        "every_minutes",
        "keep",
        "reference_velocity",
        "initial_velocity",
    ] {
        assert!(text.contains(key), "`{key}` missing from:\n{text}");
    }
    assert_eq!(parse_case(&text, "resolved.toml").unwrap(), case);

    // Optional keys and several regions survive too.
    let mut case = case;
    case.time.dt = Some(1e-3);
    case.fluid[0].surface_wave = Some(SurfaceWave {
        amplitude: 0.05,
        wavenumber: std::f64::consts::PI,
    });
    case.fluid.push(FluidRegion {
        x: [0.25, 0.5],
        y: [1.0, 1.25],
        surface_wave: None,
    });
    case.solver.tolerance = 1e-10;
    let text = resolved_toml(&case);
    assert_eq!(parse_case(&text, "resolved.toml").unwrap(), case);
}

// Snapshot tests of the messages a user sees.

#[test]
fn unknown_key() {
    let err = bad("dx = 0.05", "dxx = 0.05");
    assert_eq!(err.key, "resolution.dxx");
    assert_eq!(err.line, Some(17));
    assert_eq!(err.allowed, "one of: dx, h_over_dx, dummy_layers");
    insta::assert_snapshot!(err.to_string());
}

#[test]
fn wrong_type() {
    let err = bad("dx = 0.05", "dx = \"abc\"");
    assert_eq!(err.key, "resolution.dx");
    assert_eq!(err.line, Some(17));
    assert_eq!(err.value, "\"abc\"");
    insta::assert_snapshot!(err.to_string());
}

#[test]
fn negative_dx() {
    let err = bad("dx = 0.05", "dx = -0.01");
    assert_eq!(
        err.to_string(),
        "tank.toml:17: `resolution.dx` = -0.01: must be a positive number"
    );
    insta::assert_snapshot!(err.to_string());
}

#[test]
fn fluid_outside_domain() {
    let err = bad(
        "x = [0.0, 1.0]\ny = [0.0, 1.0]",
        "x = [0.0, 1.0]\ny = [0.0, 2.0]",
    );
    assert_eq!(err.key, "fluid[0].y");
    assert_eq!(err.line, Some(11));
    insta::assert_snapshot!(err.to_string());
}

#[test]
fn h_over_dx_too_small() {
    let err = bad("dx = 0.05", "dx = 0.05\nh_over_dx = 0.8");
    assert_eq!(err.key, "resolution.h_over_dx");
    assert_eq!(err.line, Some(18));
    insta::assert_snapshot!(err.to_string());
}

#[test]
fn unpaired_periodic_side() {
    let err = bad("left = \"wall\"", "left = \"periodic\"");
    assert_eq!(err.key, "domain.left");
    assert_eq!(err.line, Some(5));
    insta::assert_snapshot!(err.to_string());
}

#[test]
fn missing_required_table() {
    let err = bad("[time]\nt_end = 1.0\n", "");
    assert_eq!(err.key, "time");
    assert_eq!(err.line, None);
    insta::assert_snapshot!(err.to_string());
}

/// The error for the tank with `table` appended (it starts on line 20).
fn bad_tail(table: &str) -> CaseError {
    let text = format!("{}{table}", tank());
    match parse_case(&text, "tank.toml") {
        Ok(case) => panic!("accepted `{table}`: {case:?}"),
        Err(e) => e,
    }
}

#[test]
fn checkpoint_unknown_key() {
    let err = bad_tail("[checkpoint]\nevery_step = 100\n");
    assert_eq!(err.key, "checkpoint.every_step");
    assert_eq!(err.line, Some(21));
    assert_eq!(err.allowed, "one of: every_steps, every_minutes, keep");
    insta::assert_snapshot!(err.to_string());
}

#[test]
fn checkpoint_wrong_type() {
    let err = bad_tail("[checkpoint]\nevery_minutes = \"ten\"\n");
    assert_eq!(err.key, "checkpoint.every_minutes");
    assert_eq!(err.value, "\"ten\"");
    insta::assert_snapshot!(err.to_string());
}

#[test]
fn checkpoint_negative_minutes() {
    let err = bad_tail("[checkpoint]\nevery_minutes = -10.0\n");
    assert_eq!(
        err.to_string(),
        "tank.toml:21: `checkpoint.every_minutes` = -10.0: must be a non-negative number \
         of wall-clock minutes (0: none by time)"
    );
    insta::assert_snapshot!(err.to_string());
}

#[test]
fn checkpoint_keep_zero() {
    let err = bad_tail("[checkpoint]\nkeep = 0\n");
    assert_eq!((err.key.as_str(), err.line), ("checkpoint.keep", Some(21)));
    insta::assert_snapshot!(err.to_string());
}

#[test]
fn checkpoint_not_a_table() {
    let text = format!("checkpoint = 500\n{}", tank());
    let err = parse_case(&text, "tank.toml").unwrap_err();
    assert_eq!((err.key.as_str(), err.line), ("checkpoint", Some(1)));
    assert_eq!(err.allowed, "must be a table: [checkpoint]");
    insta::assert_snapshot!(err.to_string());
}

/// Every check names the right key and line; `(edit from, edit to, key, line)`.
#[test]
fn each_check_names_its_key() {
    let cases: &[(&str, &str, &str, Option<usize>)] = &[
        // syntax errors
        ("re = 100.0", "re = 1..0", "physics.re", Some(13)),
        ("[physics]", "[physics", "", Some(12)),
        (
            "y = [0.0, 1.5]",
            "y = [0.0, 1.5]\nx = 2.0",
            "domain.x",
            Some(5),
        ),
        // serde errors
        ("top = \"open\"", "top = \"opn\"", "domain.top", Some(8)),
        ("top = \"open\"", "top = 3", "domain.top", Some(8)),
        (
            "t_end = 1.0",
            "t_end = 1.0\nmax_steps = -3",
            "time.max_steps",
            Some(20),
        ),
        (
            "t_end = 1.0",
            "t_end = 1.0\nmax_steps = 2.5",
            "time.max_steps",
            Some(20),
        ),
        ("y = [0.0, 1.5]", "y = [0.0, \"a\"]", "domain.y[1]", Some(4)),
        ("y = [0.0, 1.5]", "y = [1.5]", "domain.y", Some(4)),
        ("y = [0.0, 1.5]", "y = [0.0, 1.5, 2.0]", "domain.y", Some(4)),
        (
            "y = [0.0, 1.0]",
            "y = [0.0, 1.0, 2.0]",
            "fluid[0].y",
            Some(11),
        ),
        (
            "gravity = [0.0, -1.0]",
            "gravity = [0.0]",
            "physics.gravity",
            Some(14),
        ),
        ("dx = 0.05\n", "", "resolution.dx", Some(16)),
        ("[physics]", "[phys]", "phys", Some(12)),
        ("[resolution]", "[[resolution]]", "resolution", Some(16)),
        ("name = \"hydrostatic-tank\"", "name = 3", "name", Some(1)),
        (
            "y = [0.0, 1.0]",
            "y = [0.0, 1.0]\nsurface_wave = { amplitude = 0.1 }",
            "fluid[0].surface_wave.wavenumber",
            Some(12),
        ),
        (
            "[[fluid]]\nx = [0.0, 1.0]\ny = [0.0, 1.0]\n",
            "",
            "fluid",
            None,
        ),
        (
            "[[fluid]]\nx = [0.0, 1.0]\ny = [0.0, 1.0]\n",
            "fluid = []\n",
            "domain.fluid",
            Some(9),
        ),
        // range checks
        (
            "x = [0.0, 1.0]\ny = [0.0, 1.5]",
            "x = [1.0, 0.0]\ny = [0.0, 1.5]",
            "domain.x",
            Some(3),
        ),
        ("y = [0.0, 1.5]", "y = [0.0, inf]", "domain.y", Some(4)),
        (
            "bottom = \"wall\"",
            "bottom = \"periodic\"",
            "domain.bottom",
            Some(7),
        ),
        (
            "top = \"open\"",
            "top = \"periodic\"",
            "domain.top",
            Some(8),
        ),
        (
            "x = [0.0, 1.0]\ny = [0.0, 1.0]",
            "x = [0.5, 0.5]\ny = [0.0, 1.0]",
            "fluid[0].x",
            Some(10),
        ),
        (
            "x = [0.0, 1.0]\ny = [0.0, 1.0]",
            "x = [-0.1, 1.0]\ny = [0.0, 1.0]",
            "fluid[0].x",
            Some(10),
        ),
        (
            "y = [0.0, 1.0]",
            "y = [0.0, 1.0]\nsurface_wave = { amplitude = 1.0, wavenumber = 3.0 }",
            "fluid[0].surface_wave.amplitude",
            Some(12),
        ),
        ("re = 100.0", "re = 0.0", "physics.re", Some(13)),
        ("re = 100.0", "re = nan", "physics.re", Some(13)),
        (
            "re = 100.0",
            "re = 100.0\nreference_velocity = -1.0",
            "physics.reference_velocity",
            Some(14),
        ),
        (
            "gravity = [0.0, -1.0]",
            "gravity = [0.0, -inf]",
            "physics.gravity",
            Some(14),
        ),
        ("dx = 0.05", "dx = 0.0", "resolution.dx", Some(17)),
        ("dx = 0.05", "dx = 0.3", "resolution.dx", Some(17)),
        (
            "dx = 0.05",
            "dx = 0.05\nh_over_dx = 3.5",
            "resolution.h_over_dx",
            Some(18),
        ),
        ("t_end = 1.0", "t_end = 0.0", "time.t_end", Some(19)),
        (
            "t_end = 1.0",
            "t_end = 1.0\ncfl = 0.0",
            "time.cfl",
            Some(20),
        ),
        (
            "t_end = 1.0",
            "t_end = 1.0\ncfl = 1.5",
            "time.cfl",
            Some(20),
        ),
        (
            "t_end = 1.0",
            "t_end = 1.0\nforce_number = 2.0",
            "time.force_number",
            Some(20),
        ),
        (
            "t_end = 1.0",
            "t_end = 1.0\ndt = -1e-3",
            "time.dt",
            Some(20),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[solver]\ntolerance = 1.0\n",
            "solver.tolerance",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[solver]\nmax_iterations = 0\n",
            "solver.max_iterations",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[solver]\npreconditioner = \"ilu\"\n",
            "solver.preconditioner",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[solver]\nbackend = \"cuda\"\n",
            "solver.backend",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[solver]\nmethod = \"lu\"\n",
            "solver.method",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[shifting]\ncoefficient = -0.1\n",
            "shifting.coefficient",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[shifting]\nfree_surface_factor = 1.5\n",
            "shifting.free_surface_factor",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[free_surface]\nscan_radius = 2.5\n",
            "free_surface.scan_radius",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[free_surface]\neigenvalue_threshold = 1.0\n",
            "free_surface.eigenvalue_threshold",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[output]\nframe_interval = -1.0\n",
            "output.frame_interval",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[output]\nsurface_probes = [0.5, 1.5]\n",
            "output.surface_probes[1]",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[output]\nsurface_probes = [0.5, 0.5]\n",
            "output.surface_probes[1]",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[output]\nvorticity_grid = { x = [0.0, 1.0], y = [0.0, 1.0], spacing = 0.0 }\n",
            "output.vorticity_grid.spacing",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[output]\nvorticity_grid = { x = [0.0, 1.0], y = [0.0, 1.0], spacing = 1e-4 }\n",
            "output.vorticity_grid.spacing",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[output]\nvorticity_grid = { x = [1.0, 0.0], y = [0.0, 1.0], spacing = 0.1 }\n",
            "output.vorticity_grid.x",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[output]\nsnapshot_times = [1.0]\n",
            "output.snapshot_times",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[output]\nsnapshot_times = [-1.0]\n",
            "output.snapshot_times[0]",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[checkpoint]\nevery_steps = -1\n",
            "checkpoint.every_steps",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[checkpoint]\nevery_steps = 1.5\n",
            "checkpoint.every_steps",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[checkpoint]\nevery_minutes = inf\n",
            "checkpoint.every_minutes",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[checkpoint]\nevery_minutes = nan\n",
            "checkpoint.every_minutes",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[checkpoint]\nkeep = 0\n",
            "checkpoint.keep",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[checkpoint]\nkeep = true\n",
            "checkpoint.keep",
            Some(21),
        ),
        (
            "t_end = 1.0\n",
            "t_end = 1.0\n[[checkpoint]]\nkeep = 1\n",
            "checkpoint",
            Some(20),
        ),
    ];
    for &(from, to, key, line) in cases {
        let err = bad(from, to);
        assert_eq!(
            (err.key.as_str(), err.line),
            (key, line),
            "`{from}` -> `{to}`: {err}"
        );
    }
}

/// An error in the second of several regions points at that region's line.
#[test]
fn second_fluid_region_is_located() {
    let text = edited(
        "y = [0.0, 1.0]\n",
        "y = [0.0, 0.5]\n[[fluid]]\nx = [0.0, 1.0]\ny = [0.5, 1.6]\n",
    );
    let err = parse_case(&text, "tank.toml").unwrap_err();
    assert_eq!(err.key, "fluid[1].y");
    assert_eq!(err.line, Some(14));
    assert_eq!(err.value, "[0.5, 1.6]");

    let text = edited(
        "y = [0.0, 1.0]\n",
        "y = [0.0, 0.5]\n[[fluid]]\nx = [0.0, 1.0]\n",
    );
    let err = parse_case(&text, "tank.toml").unwrap_err();
    assert_eq!(
        (err.key.as_str(), err.line),
        ("fluid[1].y", Some(12)),
        "{err}"
    );
}

#[test]
fn empty_fluid_array_is_rejected() {
    let text = edited("[[fluid]]\nx = [0.0, 1.0]\ny = [0.0, 1.0]\n", "").replacen(
        "[domain]",
        "fluid = []\n[domain]",
        1,
    );
    let err = parse_case(&text, "tank.toml").unwrap_err();
    assert_eq!(
        err.to_string(),
        "tank.toml:2: `fluid` = []: at least one [[fluid]] region is required"
    );
}

#[test]
fn inline_tables_are_accepted() {
    let text = r#"
name = "hydrostatic-tank"
domain = { x = [0.0, 1.0], y = [0.0, 1.5], left = "wall", right = "wall", bottom = "wall", top = "open" }
fluid = [{ x = [0.0, 1.0], y = [0.0, 1.0] }]
physics = { re = 100.0, gravity = [0.0, -1.0], initial_pressure = "hydrostatic" }
resolution.dx = 0.05
time = { t_end = 1.0 }
"#;
    let inline = parse_case(text, "tank.toml").unwrap();
    assert_eq!(inline, parse_case(&tank(), "tank.toml").unwrap());

    let err = parse_case(
        &text.replace("[0.0, 1.0] }]", "[0.0, 1.5, 2.0] }]"),
        "t.toml",
    );
    let err = err.unwrap_err();
    assert_eq!(
        (err.key.as_str(), err.line),
        ("fluid[0].y", Some(4)),
        "{err}"
    );
}

#[test]
fn periodic_pairs_are_accepted() {
    let text = edited(
        "left = \"wall\"\nright = \"wall\"",
        "left = \"periodic\"\nright = \"periodic\"",
    );
    let case = parse_case(&text, "tank.toml").unwrap();
    assert_eq!(case.domain.left, Side::Periodic);
}

#[test]
fn deep_nesting_is_an_error_not_a_crash() {
    for open in ["[", "{a="] {
        let text = format!("x = {}", open.repeat(100_000));
        assert!(parse_case(&text, "deep.toml").is_err());
    }
    let text = format!("{}\n", "[a".repeat(10_000));
    assert!(parse_case(&text, "deep.toml").is_err());
    let text = format!("{} = 1\n", vec!["a"; 10_000].join("."));
    assert!(parse_case(&text, "deep.toml").is_err());
}

/// Characters that make TOML interesting, for the mutation strategy.
const ALPHABET: &[char] = &[
    '[', ']', '{', '}', '=', '"', '\'', '.', ',', '\n', ' ', '#', '-', '+', '0', '1', '9', 'e',
    'x', '_', 'a', 'é', '\t', '\\',
];

#[derive(Debug, Clone)]
enum Edit {
    Delete(usize, usize),
    Insert(usize, String),
    Replace(usize, char),
    DuplicateLine(usize),
}

fn edit_strategy() -> impl Strategy<Value = Edit> {
    let text = prop::collection::vec(prop::sample::select(ALPHABET), 1..6)
        .prop_map(|c| c.into_iter().collect::<String>());
    prop_oneof![
        (any::<usize>(), 1usize..8).prop_map(|(at, n)| Edit::Delete(at, n)),
        (any::<usize>(), text).prop_map(|(at, s)| Edit::Insert(at, s)),
        (any::<usize>(), prop::sample::select(ALPHABET)).prop_map(|(at, c)| Edit::Replace(at, c)),
        any::<usize>().prop_map(Edit::DuplicateLine),
        (
            any::<usize>(),
            "[a-z_]{1,12} = (-?[0-9.e]{1,6}|\"[a-z]{0,8}\"|true|\\[[0-9., ]{0,9}\\])"
        )
            .prop_map(|(at, s)| Edit::Insert(at, format!("\n{s}\n"))),
    ]
}

fn apply(text: &str, edit: &Edit) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    let at = |i: usize, len: usize| if len == 0 { 0 } else { i % (len + 1) };
    match edit {
        Edit::Delete(i, n) => {
            let start = at(*i, chars.len()).min(chars.len());
            let end = (start + n).min(chars.len());
            chars.drain(start..end);
        }
        Edit::Insert(i, s) => {
            let pos = at(*i, chars.len());
            chars.splice(pos..pos, s.chars());
        }
        Edit::Replace(i, c) => {
            if !chars.is_empty() {
                let pos = i % chars.len();
                chars[pos] = *c;
            }
        }
        Edit::DuplicateLine(i) => {
            let lines: Vec<&str> = text.split('\n').collect();
            let line = lines[i % lines.len()];
            return format!("{text}\n{line}\n");
        }
    }
    chars.into_iter().collect()
}

/// Whatever parse_case accepts, resolved_toml writes back to an equal case.
fn check(text: &str) -> Result<(), TestCaseError> {
    if let Ok(case) = parse_case(text, "fuzz.toml") {
        let resolved = resolved_toml(&case);
        let again = parse_case(&resolved, "fuzz.toml");
        prop_assert_eq!(again.as_ref(), Ok(&case), "resolved:\n{}", resolved);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn random_text_never_panics(text in any::<String>()) {
        check(&text)?;
    }

    #[test]
    fn random_toml_like_text_never_panics(text in "[\\[\\]{}=\"'.,\n #a-z0-9_-]{0,200}") {
        check(&text)?;
    }

    #[test]
    fn mutated_case_never_panics(edits in prop::collection::vec(edit_strategy(), 1..5)) {
        let mut text = tank();
        for edit in &edits {
            text = apply(&text, edit);
        }
        check(&text)?;
        // Errors always name the file, and the line when given is inside the text.
        if let Err(e) = parse_case(&text, "fuzz.toml") {
            prop_assert_eq!(e.file.as_str(), "fuzz.toml");
            if let Some(line) = e.line {
                prop_assert!(line >= 1 && line <= text.split('\n').count(), "{}", e);
            }
        }
    }
}

/// A cylinder above the water (no submergence) is refused, naming the body's centre.
#[test]
fn cylinder_out_of_the_water() {
    let text = format!(
        "{}\n[[body]]\nshape = \"circle\"\ncentre = [0.5, 1.2]\ndiameter = 0.2\n",
        tank()
    );
    let err = crate::config::parse_case(&text, "tank.toml").unwrap_err();
    assert_eq!(err.key, "body[0].centre");
    assert!(err.line.is_some());
    insta::assert_snapshot!(err.to_string());
}

/// A 4 x 2 box of water, open on every side, dx 0.1 (h 0.13, margin 4 h_0 = 0.52 from
/// a side that is not open), with the `[[zone]]` tables `zones` appended.
fn zoned(sides: &str, zones: &str) -> Result<Case, CaseError> {
    let text = format!(
        "[domain]\nx = [0.0, 4.0]\ny = [0.0, 2.0]\n{sides}\n[[fluid]]\nx = [0.0, 4.0]\n\
         y = [0.0, 2.0]\n[resolution]\ndx = 0.1\n[time]\nt_end = 1.0\n{zones}"
    );
    parse_case(&text, "zoned.toml")
}

const OPEN: &str = "left = \"open\"\nright = \"open\"\nbottom = \"open\"\ntop = \"open\"";
const WALLS: &str = "left = \"wall\"\nright = \"wall\"\nbottom = \"wall\"\ntop = \"open\"";

fn zone(x: [f64; 2], y: [f64; 2], level: u32) -> String {
    format!("[[zone]]\nx = {x:?}\ny = {y:?}\nlevel = {level}\n")
}

/// Nested zones parse, keep their values as written, and write back through the
/// resolved dump; a case without zones dumps no `zone` key.
#[test]
fn zones_parse_and_round_trip() {
    let zs = zone([1.0, 3.0], [0.5, 1.5], 1) + &zone([1.6, 2.4], [0.85, 1.15], 2);
    let case = zoned(OPEN, &zs).unwrap();
    assert_eq!(case.zones.len(), 2);
    assert_eq!(case.zones[1].level, 2);
    assert_eq!(case.zones[0].x, [1.0, 3.0]);
    let back = parse_case(&resolved_toml(&case), "r.toml").unwrap();
    assert_eq!(back, case);
    let plain = parse_case(&tank(), "tank.toml").unwrap();
    assert!(!resolved_toml(&plain).contains("zone"));
}

/// Each rule of `config::schema::Zone` has its error, at the zone's key, saying why.
#[test]
fn zone_errors_name_the_rule() {
    let err = |sides: &str, zs: String| zoned(sides, &zs).unwrap_err();
    let e = err(OPEN, zone([1.0, 3.0], [0.5, 1.5], 0));
    assert_eq!(e.key, "zone[0].level");
    assert!(e.allowed.contains("level 0 is the particles"), "{e}");
    let e = err(OPEN, zone([3.0, 1.0], [0.5, 1.5], 1));
    assert_eq!(e.key, "zone[0].x");
    assert!(e.allowed.contains("non-empty"), "{e}");
    // Outside the domain.
    let e = err(OPEN, zone([3.0, 4.5], [0.5, 1.5], 1));
    assert!(e.allowed.contains("inside the domain"), "{e}");
    // Too near a wall: 0.3 < 0.52 from the left wall; fine against an open side.
    let e = err(WALLS, zone([0.3, 3.0], [0.6, 1.5], 1));
    assert!(
        e.allowed.contains("from its left side, which is `wall`"),
        "{e}"
    );
    assert!(zoned(OPEN, &zone([0.3, 3.0], [0.6, 1.5], 1)).is_ok());
    // Not nested: a level-2 zone with no level-1 zone around it.
    let e = err(OPEN, zone([1.6, 2.4], [0.85, 1.15], 2));
    assert_eq!(e.key, "zone[0].x");
    assert!(e.allowed.contains("inside a zone of level 1"), "{e}");
    // Nested but too near the parent's edge (0.1 < 4 h_1 = 0.30).
    let e = err(
        OPEN,
        zone([1.0, 3.0], [0.5, 1.5], 1) + &zone([1.1, 2.4], [0.8, 1.2], 2),
    );
    assert_eq!(e.key, "zone[1].x");
    assert!(e.allowed.contains("inside its edges"), "{e}");
    // Two zones of one level that overlap.
    let e = err(
        OPEN,
        zone([1.0, 2.5], [0.5, 1.5], 1) + &zone([2.0, 3.0], [0.5, 1.5], 1),
    );
    assert_eq!(e.key, "zone[1].x");
    assert!(e.allowed.contains("overlaps `zone[0]`"), "{e}");
    // Narrower than two cells of the level below.
    let e = err(OPEN, zone([1.0, 1.1], [0.5, 1.5], 1));
    assert!(e.allowed.contains("two spacings"), "{e}");
}

/// A body takes its zone's level: accepted well inside a zone, refused across a zone
/// edge, and refused at level 0 when a finer zone comes within the margin.
#[test]
fn zone_and_body_rules() {
    let body =
        |c: [f64; 2]| format!("[[body]]\nshape = \"circle\"\ncentre = {c:?}\ndiameter = 0.2\n");
    let z = zone([1.0, 3.0], [0.3, 1.7], 1);
    assert!(zoned(OPEN, &format!("{z}{}", body([2.0, 1.0]))).is_ok());
    let e = zoned(OPEN, &format!("{z}{}", body([1.1, 1.0]))).unwrap_err();
    assert_eq!(e.key, "body[0].centre");
    assert!(e.allowed.contains("inside that zone"), "{e}");
    let e = zoned(OPEN, &format!("{z}{}", body([0.7, 1.0]))).unwrap_err();
    assert!(e.allowed.contains("clear of the finer zones"), "{e}");
}

/// The absorption layers' keys (`schema::Absorption`): ref. [40]'s weight and the
/// outlet's velocity relaxation by default, the printed reading on request, and an inlet
/// layer that would relax nothing (velocity = false) is an error at its key.
#[test]
fn absorption_keys_default_to_the_absorbing_layer_and_the_inlet_needs_its_velocity() {
    let text = |inlet: &str, outlet: &str| {
        crate::testing::open_channel(
            2.0,
            false,
            &format!(
                "[inlet]\nvelocity = 0.0\nabsorption = {{ length = 0.5{inlet} }}\n\
                 [outlet]\nabsorption = {{ length = 0.5{outlet} }}\n"
            ),
        )
    };
    let c = parse_case(&text("", ""), "c.toml").unwrap();
    let a = c.outlet.absorption.unwrap();
    assert_eq!((a.weight, a.velocity), (AbsorptionWeight::Fuhrman, true));
    let c = parse_case(
        &text("", ", weight = \"as-printed\", velocity = false"),
        "c.toml",
    )
    .unwrap();
    let a = c.outlet.absorption.unwrap();
    assert_eq!((a.weight, a.velocity), (AbsorptionWeight::AsPrinted, false));
    let e = parse_case(&text(", velocity = false", ""), "c.toml").unwrap_err();
    assert_eq!(e.key, "inlet.absorption.velocity");
    assert!(e.allowed.contains("for the outlet layer"), "{e}");
}

/// `[time] integrator`: the paper's step by default, "verlet" on request, a misspelling
/// named at its key; zones with the Verlet step are refused at `time.integrator` (split
/// and merged particles carry no acceleration record).
#[test]
fn integrator_option() {
    assert_eq!(
        parse_case(&tank(), "tank.toml").unwrap().time.integrator,
        Integrator::Paper
    );
    let case = parse_case(
        &edited("t_end = 1.0\n", "t_end = 1.0\nintegrator = \"verlet\"\n"),
        "tank.toml",
    )
    .unwrap();
    assert_eq!(case.time.integrator, Integrator::Verlet);
    let err = bad("t_end = 1.0\n", "t_end = 1.0\nintegrator = \"leapfrog\"\n");
    assert_eq!(err.key, "time.integrator");
    let zoned = include_str!("../../validation/cylinder-re40-zones.toml");
    assert!(parse_case(zoned, "zoned.toml").is_ok());
    let text = zoned.replacen("[time]\n", "[time]\nintegrator = \"verlet\"\n", 1);
    assert_ne!(text, zoned, "the zoned case has a [time] table");
    let err = parse_case(&text, "zoned.toml").unwrap_err();
    assert_eq!(err.key, "time.integrator");
    assert!(err.allowed.contains("zones need"), "{err}");
}
