//! Checkpoints and `isph run --resume` end to end on a tiny case (272 particles, 77 steps):
//! a run killed with SIGKILL or stopped with SIGINT and then resumed writes, byte for
//! byte, the outputs of a run that never stopped (wall-clock fields aside); a damaged
//! newest checkpoint is detected and the previous one used; a diverged run keeps its
//! last good checkpoint; a directory that cannot be resumed is refused. A channel with an
//! inlet, an outlet and a cylinder checks that open-boundary state survives a restart.

mod common;

use common::{arg, assert_exit, case_file, read_csv, stderr, temp_dir, tiny_tank, ISPH};
use isph::checkpoint;
use isph::testing::Channel;
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The tiny tank of tests/cli.rs run to t = 1 (77 steps), with a checkpoint every 15
/// steps: steps 15, 30, ... cross the reorderings at steps 20, 40, 60.
fn tiny() -> String {
    tiny_tank(None) + "[checkpoint]\nevery_steps = 15\nevery_minutes = 0.0\n"
}

/// Milliseconds the runs that get stopped sleep after each step (77 steps: about 1 s).
const DELAY_MS: &str = "10";

/// `isph ARGS` in this process's working directory.
fn isph(args: &[&str]) -> Output {
    common::isph(args, Path::new("."))
}

/// `isph run CASE --out OUT -q` in the background, sleeping after each step.
fn spawn_slow(case: &Path, out: &Path) -> Child {
    Command::new(ISPH)
        .args(["run", arg(case), "--out", arg(out), "-q"])
        .env("ISPH_TEST_STEP_DELAY_MS", DELAY_MS)
        .env_remove("ISPH_LOG")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn the isph binary")
}

/// Wait until `path` exists (the run wrote that checkpoint).
fn wait_for(path: &Path, child: &mut Child) {
    let start = Instant::now();
    while !path.exists() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) before writing {}", path.display());
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no {}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Run `case` slowly into `out`, SIGKILL it `linger_ms` after the checkpoint of `step`
/// appears, and check that it died by the signal before finishing.
fn kill_after_checkpoint(case: &Path, out: &Path, step: usize, linger_ms: u64) {
    let mut child = spawn_slow(case, out);
    let ckpt = out.join("checkpoints").join(format!("step-{step:08}.ckpt"));
    wait_for(&ckpt, &mut child);
    std::thread::sleep(Duration::from_millis(linger_ms));
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert_eq!(status.code(), None, "killed by a signal, not finished");
    assert!(!out.join("summary.json").exists(), "killed mid-way");
}

/// The uninterrupted reference run, shared by the tests (run once).
fn reference() -> &'static Path {
    static REF: OnceLock<PathBuf> = OnceLock::new();
    REF.get_or_init(|| {
        // Shared by the tests, so no test can remove it: a fixed place under target/,
        // replaced by each run of this test binary.
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("isph-resume-reference");
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        let case = case_file(&dir, "tiny.toml", &tiny());
        let out = dir.join("run");
        assert_exit(&isph(&["run", arg(&case), "--out", arg(&out), "-q"]), 0);
        out
    })
}

/// Every file under `dir`, by path relative to it.
fn files(dir: &Path) -> BTreeMap<String, PathBuf> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<String, PathBuf>) {
        for e in fs::read_dir(dir).unwrap() {
            let e = e.unwrap();
            let path = e.path();
            if e.file_type().unwrap().is_dir() {
                walk(root, &path, out);
            } else {
                let rel = path
                    .strip_prefix(root)
                    .unwrap()
                    .to_string_lossy()
                    .into_owned();
                out.insert(rel, path);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// JSON of `summary.json` without its wall-clock fields.
fn summary_without_wall_clock(dir: &Path) -> serde_json::Value {
    let text = fs::read_to_string(dir.join("summary.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let m = v.as_object_mut().unwrap();
    for key in ["wall_seconds", "steps_per_second"] {
        assert!(m.remove(key).is_some(), "summary has {key}");
    }
    v
}

/// Assert that run `b` wrote what run `a` wrote: the same files; byte for byte except
/// `summary.json` (equal but for its wall-clock fields), checkpoints (equal states but
/// for `wall_seconds`) and `timings.csv` (wall-clock: the same steps only).
fn assert_same_outputs(a: &Path, b: &Path) {
    let (fa, fb) = (files(a), files(b));
    assert_eq!(
        fa.keys().collect::<Vec<_>>(),
        fb.keys().collect::<Vec<_>>(),
        "the same files in {} and {}",
        a.display(),
        b.display()
    );
    let mut compared = 0;
    for (rel, pa) in &fa {
        let pb = &fb[rel];
        if rel == "summary.json" {
            assert_eq!(summary_without_wall_clock(a), summary_without_wall_clock(b));
        } else if rel.ends_with(".ckpt") {
            let (mut sa, mut sb) = (checkpoint::read(pa).unwrap(), checkpoint::read(pb).unwrap());
            sa.wall_seconds = 0.0;
            sb.wall_seconds = 0.0;
            assert!(sa == sb, "checkpoint {rel} differs");
        } else if rel == "timings.csv" {
            let steps = |p: &Path| {
                let (header, rows) = read_csv(p);
                (header, rows.iter().map(|r| r[0]).collect::<Vec<f64>>())
            };
            assert_eq!(steps(pa), steps(pb), "timings.csv steps");
        } else {
            assert!(
                fs::read(pa).unwrap() == fs::read(pb).unwrap(),
                "{rel} differs between {} and {}",
                a.display(),
                b.display()
            );
            compared += 1;
        }
    }
    // steps.csv, frames.pvd, picture.png, case.resolved.toml, the frames (and forces.csv
    // where there are bodies).
    assert!(
        compared >= 5,
        "only {compared} files compared byte for byte"
    );
}

fn rows(out: &Path) -> usize {
    fs::read_to_string(out.join("steps.csv"))
        .unwrap()
        .lines()
        .count()
        - 1
}

/// Kill a run with SIGKILL after its checkpoint at step 30 (a few steps later, so that
/// steps.csv and the frames run past the checkpoint), resume it, and compare every
/// output with the uninterrupted run.
#[test]
fn resume_after_sigkill_is_bit_identical() {
    let reference = reference();
    let dir = temp_dir("sigkill");
    let case = case_file(&dir, "tiny.toml", &tiny());
    let out = dir.join("run");
    kill_after_checkpoint(&case, &out, 30, 60);
    let written = rows(&out);
    assert!((30..77).contains(&written), "{written} rows");

    let o = isph(&["run", "--resume", arg(&out)]);
    assert_exit(&o, 0);
    let err = stderr(&o);
    assert!(err.contains("resuming `tiny`"), "{err}");
    assert!(
        err.contains("step-00000030.ckpt") || err.contains("step-00000045.ckpt"),
        "{err}"
    );
    assert!(err.contains("isph: finished `tiny`: 77 steps"), "{err}");
    assert_eq!(rows(&out), 77);
    assert_same_outputs(reference, &out);
    fs::remove_dir_all(&dir).unwrap();
}

/// SIGINT: a final checkpoint at the step reached, status `interrupted` with the reason,
/// exit status 130; the checkpoint resumes to the uninterrupted outputs.
#[test]
fn sigint_writes_a_resumable_checkpoint() {
    let reference = reference();
    let dir = temp_dir("sigint");
    let case = case_file(&dir, "tiny.toml", &tiny());
    let out = dir.join("run");
    let mut child = spawn_slow(&case, &out);
    wait_for(
        &out.join("checkpoints").join("step-00000015.ckpt"),
        &mut child,
    );
    std::thread::sleep(Duration::from_millis(30));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    assert_exit(&o, 130);
    let err = stderr(&o);
    assert!(err.contains("interrupted by SIGINT at step"), "{err}");
    assert!(err.contains("--resume"), "{err}");

    let text = fs::read_to_string(out.join("summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(summary["status"], "interrupted");
    let steps = summary["steps"].as_u64().unwrap();
    assert!((15..77).contains(&steps), "{steps}");
    let reason = summary["reason"].as_str().unwrap();
    assert!(
        reason.contains("SIGINT") && reason.contains(&format!("step {steps}")),
        "{reason}"
    );
    let last = summary["last_checkpoint"].as_str().unwrap();
    assert_eq!(last, format!("checkpoints/step-{steps:08}.ckpt"));
    let state = checkpoint::read(&out.join(last)).unwrap();
    assert_eq!(state.step, steps);
    assert_eq!(rows(&out), steps as usize, "no rows past the checkpoint");

    let o = isph(&["run", "--resume", arg(&out), "-q"]);
    assert_exit(&o, 0);
    assert_same_outputs(reference, &out);
    fs::remove_dir_all(&dir).unwrap();
}

/// A run stopped after its checkpoint at step 45, whose newest checkpoint is then found
/// cut short (as a non-atomic write killed midway would leave it) next to the temp file
/// of an interrupted write: the checksum check rejects it, the previous checkpoint is
/// used, and the outputs are still those of the uninterrupted run. A flipped byte is
/// caught the same way; with no good checkpoint at all the resume is refused.
#[test]
fn damaged_newest_checkpoint_falls_back_to_the_previous() {
    let reference = reference();
    let dir = temp_dir("damaged");
    let case = case_file(&dir, "tiny.toml", &tiny());
    let out = dir.join("run");
    let ckpts = out.join("checkpoints");
    let mut child = spawn_slow(&case, &out);
    wait_for(&ckpts.join("step-00000045.ckpt"), &mut child);
    child.kill().unwrap();
    child.wait().unwrap();

    // Keep a copy to try a flipped byte afterwards.
    let spare = dir.join("spare");
    copy_dir(&out, &spare);

    // The newest checkpoint cut short, and a half-written temp file of the next one.
    let newest = ckpts.join("step-00000045.ckpt");
    let bytes = fs::read(&newest).unwrap();
    fs::write(&newest, &bytes[..bytes.len() / 2]).unwrap();
    let temp = ckpts.join(".step-00000060.ckpt.tmp.99999.0");
    fs::write(&temp, &bytes[..100]).unwrap();
    assert!(matches!(
        checkpoint::read(&newest),
        Err(checkpoint::CheckpointError::Truncated { .. })
    ));

    let o = isph(&["run", "--resume", arg(&out)]);
    assert_exit(&o, 0);
    let err = stderr(&o);
    assert!(
        err.contains("warning: checkpoint") && err.contains("truncated"),
        "{err}"
    );
    assert!(
        err.contains("from `") && err.contains("step-00000030.ckpt"),
        "{err}"
    );
    assert!(!temp.exists(), "stale temp file removed");
    // The damaged file is kept aside for inspection; apart from it, the same outputs.
    let aside = ckpts.join("step-00000045.ckpt.corrupt");
    assert!(aside.exists());
    fs::remove_file(&aside).unwrap();
    assert_same_outputs(reference, &out);

    // A flipped byte in the payload: a checksum mismatch.
    let newest = spare.join("checkpoints").join("step-00000045.ckpt");
    let mut bytes = fs::read(&newest).unwrap();
    let k = bytes.len() - 10;
    bytes[k] ^= 0x01;
    fs::write(&newest, &bytes).unwrap();
    assert!(matches!(
        checkpoint::read(&newest),
        Err(checkpoint::CheckpointError::Checksum { .. })
    ));
    let o = isph(&["run", "--resume", arg(&spare), "-q"]);
    assert_exit(&o, 0);
    fs::remove_file(spare.join("checkpoints").join("step-00000045.ckpt.corrupt")).unwrap();
    assert_same_outputs(reference, &spare);

    // No good checkpoint at all: refused, naming each file and why.
    let none = dir.join("none");
    copy_dir(&out, &none);
    for (_, path) in checkpoint::list(&none.join("checkpoints")).unwrap() {
        fs::write(&path, b"ISPHCKPT").unwrap();
    }
    let o = isph(&["run", "--resume", arg(&none)]);
    assert_exit(&o, 2);
    let err = stderr(&o);
    assert!(err.contains("no usable checkpoint"), "{err}");
    assert!(err.contains("step-00000077.ckpt`: truncated"), "{err}");
    fs::remove_dir_all(&dir).unwrap();
}

fn copy_dir(from: &Path, to: &Path) {
    for (rel, path) in files(from) {
        let target = to.join(rel);
        fs::create_dir_all(target.parent().unwrap()).unwrap();
        fs::copy(path, target).unwrap();
    }
}

/// A finished run continues to a later `time.t_end` set in its case.resolved.toml; the
/// step log is that of a run made to the later end at once.
#[test]
fn finished_run_extends_to_a_later_end() {
    let reference = reference();
    let dir = temp_dir("extend");
    let case = case_file(
        &dir,
        "tiny.toml",
        &tiny().replace("t_end = 1.0", "t_end = 0.5"),
    );
    let out = dir.join("run");
    assert_exit(&isph(&["run", arg(&case), "--out", arg(&out), "-q"]), 0);
    let short = rows(&out);
    assert!(short < 77);
    let resolved = out.join("case.resolved.toml");
    let text = fs::read_to_string(&resolved).unwrap();
    fs::write(&resolved, text.replace("t_end = 0.5", "t_end = 1.0")).unwrap();
    let o = isph(&["run", "--resume", arg(&out)]);
    assert_exit(&o, 0);
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
    assert_eq!(
        fs::read_to_string(out.join("steps.csv")).unwrap(),
        fs::read_to_string(reference.join("steps.csv")).unwrap()
    );
    let summary = summary_without_wall_clock(&out);
    assert_eq!(summary["status"], "finished");
    assert_eq!(summary["steps"], 77);
    fs::remove_dir_all(&dir).unwrap();
}

/// A deliberately unstable case (fixed dt = 0.2, about 15 times the CFL step): exit 3,
/// a message naming step, time, stage, the particle and a suggestion; summary status
/// `diverged` with the failure; the last good checkpoint (step 3) kept and named. (It
/// diverged at step 5 before the contact walls became no-penetration rows,
/// `scheme::contact`; at step 4 since, and at step 5 again once the shift's r_avg left
/// the ghosts out.) With a
/// sane dt put into case.resolved.toml, the run resumes from it (with a warning that it
/// now differs from an uninterrupted run) and finishes.
#[test]
fn unstable_case_is_diagnosed_and_keeps_its_last_good_checkpoint() {
    let dir = temp_dir("unstable");
    let text = tiny()
        .replace("t_end = 1.0", "t_end = 1.0\ndt = 0.2")
        .replace("every_steps = 15", "every_steps = 3");
    let case = case_file(&dir, "tiny.toml", &text);
    let out = dir.join("run");
    let o = isph(&["run", arg(&case), "--out", arg(&out)]);
    assert_exit(&o, 3);
    let err = stderr(&o);
    assert!(
        err.contains("error: the run diverged at step 5 (t = 0.800000) in stage `position`"),
        "{err}"
    );
    assert!(err.contains("left the domain: particle "), "{err}");
    assert!(err.contains("(Fluid) at ("), "{err}");
    assert!(err.contains("hint: ") && err.contains("time.dt"), "{err}");
    assert!(err.contains("step-00000003.ckpt"), "{err}");
    assert!(err.contains("--resume"), "{err}");

    let text = fs::read_to_string(out.join("summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(summary["status"], "diverged");
    assert_eq!(summary["steps"], 4);
    let reason = summary["reason"].as_str().unwrap();
    // The message names the wall the particle crossed.
    assert!(reason.contains("left the domain through the "), "{reason}");
    assert!(reason.contains(" wall at ("), "{reason}");
    let f = &summary["failure"];
    assert_eq!(f["step"], 5);
    assert_eq!(f["t"], 0.8);
    assert_eq!(f["stage"], "position");
    assert_eq!(f["particle"]["role"], "left the domain");
    assert_eq!(f["particle"]["kind"], "Fluid");
    assert!(f["particle"]["x"].is_f64() && f["particle"]["y"].is_f64());
    assert!(f["suggestion"].as_str().unwrap().contains("time.dt"));
    assert_eq!(summary["last_checkpoint"], "checkpoints/step-00000003.ckpt");
    let state = checkpoint::read(&out.join("checkpoints").join("step-00000003.ckpt")).unwrap();
    assert_eq!(state.step, 3);
    assert!(state.particles.x.iter().all(|x| x.is_finite()));
    // The failing state is the last frame, after the good ones.
    let pvd = fs::read_to_string(out.join("frames.pvd")).unwrap();
    assert_eq!(summary["frames"], pvd.matches("<DataSet").count());

    let resolved = out.join("case.resolved.toml");
    let text = fs::read_to_string(&resolved).unwrap();
    assert!(text.contains("dt = 0.2"), "{text}");
    fs::write(
        &resolved,
        text.replace("dt = 0.2", "dt = 0.01")
            .replace("t_end = 1.0", "t_end = 0.9"),
    )
    .unwrap();
    let o = isph(&["run", "--resume", arg(&out)]);
    assert_exit(&o, 0);
    let err = stderr(&o);
    assert!(
        err.contains("warning: [time] changed since the checkpoint"),
        "{err}"
    );
    let summary = summary_without_wall_clock(&out);
    assert_eq!(summary["status"], "finished");
    // From step 3 (t = 0.6) to 0.9 at dt = 0.01.
    assert_eq!(summary["steps"], 33);
    fs::remove_dir_all(&dir).unwrap();
}

/// The tiny tank with the velocity-Verlet step (`[time] integrator`): its acceleration
/// record (two vectors a particle, kept through the reorderings) travels in the
/// checkpoint, so a run killed after a checkpoint resumes to the same outputs byte for
/// byte. Fails if the record were left out (the resumed step would start without it).
#[test]
fn verlet_run_resumes_bit_identically() {
    let dir = temp_dir("verlet");
    let text = tiny().replacen("[time]\n", "[time]\nintegrator = \"verlet\"\n", 1);
    assert!(text.contains("integrator = \"verlet\""), "{text}");
    let case = case_file(&dir, "tiny.toml", &text);
    let reference = dir.join("reference");
    assert_exit(
        &isph(&["run", arg(&case), "--out", arg(&reference), "-q"]),
        0,
    );
    let out = dir.join("run");
    kill_after_checkpoint(&case, &out, 30, 60);
    assert_exit(&isph(&["run", "--resume", arg(&out), "-q"]), 0);
    assert_same_outputs(&reference, &out);
    fs::remove_dir_all(&dir).unwrap();
}

/// The tiny tank with the outputs of issue 11 item 6: two surface probes (`surface.csv`),
/// a vorticity grid with every frame and snapshot pictures at t = 0 and 0.5.
fn tiny_with_probes() -> String {
    tiny().replace(
        "[output]\n",
        "[output]\nsurface_probes = [0.15, 0.3]\n\
         vorticity_grid = { x = [0.0, 0.6], y = [0.0, 0.5], spacing = 0.05 }\n\
         snapshot_times = [0.0, 0.5]\n",
    )
}

/// The probes, vorticity grids and snapshots survive a SIGKILL and resume: `surface.csv`
/// (cut back to the checkpoint and appended), `vorticity/*.vti`, `vorticity.pvd` and the
/// snapshot pictures come out byte for byte as from the uninterrupted run, and the
/// summary's surface statistics too. The still tank's surface reads its still-water
/// level, 0.4, to 1% of dx at the start.
#[test]
fn probes_and_vorticity_resume_bit_identically() {
    let dir = temp_dir("probes");
    let case = case_file(&dir, "tiny.toml", &tiny_with_probes());
    let reference = dir.join("reference");
    assert_exit(
        &isph(&["run", arg(&case), "--out", arg(&reference), "-q"]),
        0,
    );
    let (header, rows_) = read_csv(&reference.join("surface.csv"));
    assert_eq!(header, ["t", "eta_x0.15", "eta_x0.3"]);
    assert_eq!(rows_.len(), rows(&reference));
    assert!((rows_[0][1] - 0.4).abs() < 0.01 * 0.05, "{:?}", rows_[0]);
    for name in ["vorticity.pvd", "vorticity/000000.vti", "snapshots/t-0.svg"] {
        assert!(reference.join(name).is_file(), "{name}");
    }
    assert!(reference.join("snapshots/t-0.5.png").is_file());
    let summary = summary_without_wall_clock(&reference);
    assert_eq!(summary["surface_probes"].as_array().unwrap().len(), 2);
    assert!(summary.get("surface_frequency").is_some(), "{summary}");

    let out = dir.join("run");
    kill_after_checkpoint(&case, &out, 30, 60);
    assert_exit(&isph(&["run", "--resume", arg(&out), "-q"]), 0);
    assert_same_outputs(&reference, &out);
    fs::remove_dir_all(&dir).unwrap();
}

/// A small channel past a cylinder: inlet (particle melting and recycling), outlet
/// buffer, periodic sides, forces on the body; about 1000 particles, 48 steps.
fn channel() -> String {
    let channel = Channel {
        name: "tiny-cylinder",
        x: [-1.5, 3.0],
        y: [-1.2, 1.2],
        inlet: Some(1.0),
        sides: "periodic",
        cylinder: Some(0.6),
        re: 40.0,
        dx: 0.1,
        t_end: 0.8,
        max_steps: None,
    };
    channel.toml()
        + "[output]\nframe_interval = 0.1\nlog_every = 10\n\
           [checkpoint]\nevery_steps = 10\nevery_minutes = 0.0\n"
}

fn forces_rows(out: &Path) -> usize {
    fs::read_to_string(out.join("forces.csv"))
        .unwrap()
        .lines()
        .count()
        - 1
}

/// The open-boundary channel killed after its checkpoint at step 20 resumes to the
/// outputs of the uninterrupted run: forces.csv, cut back to the checkpoint and appended,
/// byte for byte too, and the force statistics of summary.json (read back from it) the
/// same.
#[test]
fn open_boundary_run_resumes_bit_identically() {
    let dir = temp_dir("channel");
    let case = case_file(&dir, "tiny.toml", &channel());
    let reference = dir.join("reference");
    assert_exit(
        &isph(&["run", arg(&case), "--out", arg(&reference), "-q"]),
        0,
    );
    assert_eq!(forces_rows(&reference), rows(&reference));
    let summary = summary_without_wall_clock(&reference);
    assert!(summary["mean_cd"].as_f64().unwrap() > 0.0, "{summary}");
    assert!(summary["blockage"].as_f64().unwrap() == 0.25, "{summary}");
    let out = dir.join("run");
    kill_after_checkpoint(&case, &out, 20, 40);
    assert!(
        forces_rows(&out) >= 20,
        "forces.csv written as the run went"
    );
    assert_exit(&isph(&["run", "--resume", arg(&out), "-q"]), 0);
    // assert_same_outputs compares forces.csv byte for byte with the other files.
    assert_eq!(
        fs::read(out.join("forces.csv")).unwrap(),
        fs::read(reference.join("forces.csv")).unwrap()
    );
    assert_same_outputs(&reference, &out);
    fs::remove_dir_all(&dir).unwrap();
}

/// A periodic channel between walls with a level-1 refinement zone in the middle
/// (issue 10): the stream splits particles into the zone and merges them out of it, so
/// the particle count changes during the run; dx 0.1, about 1000 particles, 50 steps.
fn zoned_channel() -> String {
    "name = \"zoned-channel\"\n\
     [domain]\nx = [0.0, 4.0]\ny = [0.0, 2.0]\nleft = \"periodic\"\nright = \"periodic\"\n\
     bottom = \"wall\"\ntop = \"wall\"\n\
     [[fluid]]\nx = [0.0, 4.0]\ny = [0.0, 2.0]\n\
     [[zone]]\nx = [1.5, 2.5]\ny = [0.6, 1.4]\nlevel = 1\n\
     [physics]\nre = 100.0\ninitial_velocity = \"uniform\"\n\
     [resolution]\ndx = 0.1\n[time]\nt_end = 10.0\nmax_steps = 50\n\
     [free_surface]\nenabled = false\n\
     [output]\nframe_interval = 0.2\nlog_every = 10\n\
     [checkpoint]\nevery_steps = 10\nevery_minutes = 0.0\n"
        .to_owned()
}

/// The zoned channel killed after its checkpoint at step 20 resumes to the outputs of
/// the uninterrupted run, byte for byte, although particles split and merged (and the
/// store was resized) both before and after the checkpoint.
#[test]
fn zoned_run_with_splits_and_merges_resumes_bit_identically() {
    let dir = temp_dir("zoned");
    let case = case_file(&dir, "zoned.toml", &zoned_channel());
    let reference = dir.join("reference");
    assert_exit(
        &isph(&["run", arg(&case), "--out", arg(&reference), "-q"]),
        0,
    );
    let (header, steps) = read_csv(&reference.join("steps.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (splits, merges) = (col("splits"), col("merges"));
    let busy = |r: &[Vec<f64>]| {
        (
            r.iter().map(|row| row[splits]).sum::<f64>(),
            r.iter().map(|row| row[merges]).sum::<f64>(),
        )
    };
    let (before, after) = (busy(&steps[..20]), busy(&steps[20..]));
    assert!(
        before.0 > 0.0 && before.1 > 0.0 && after.0 > 0.0 && after.1 > 0.0,
        "splits and merges on both sides of the checkpoint: {before:?} {after:?}"
    );
    let out = dir.join("run");
    kill_after_checkpoint(&case, &out, 20, 40);
    assert_exit(&isph(&["run", "--resume", arg(&out), "-q"]), 0);
    assert_same_outputs(&reference, &out);
    fs::remove_dir_all(&dir).unwrap();
}

/// What cannot be resumed is refused with exit 2 and a reason: a directory without a
/// run, a run without checkpoints, a case whose physics changed, --resume with a case
/// or --force (usage errors).
#[test]
fn resume_refusals() {
    let dir = temp_dir("refuse");
    let o = isph(&["run", "--resume", arg(&dir.join("nothing"))]);
    assert_exit(&o, 2);
    assert!(stderr(&o).contains("holds no isph run"), "{}", stderr(&o));

    let case = case_file(
        &dir,
        "tiny.toml",
        &tiny().replace("t_end = 1.0", "t_end = 0.1"),
    );
    let out = dir.join("run");
    assert_exit(&isph(&["run", arg(&case), "--out", arg(&out), "-q"]), 0);

    let resolved = out.join("case.resolved.toml");
    let text = fs::read_to_string(&resolved).unwrap();
    fs::write(&resolved, text.replace("re = 100.0", "re = 50.0")).unwrap();
    let o = isph(&["run", "--resume", arg(&out)]);
    assert_exit(&o, 2);
    let err = stderr(&o);
    assert!(err.contains("differs from the case of checkpoint"), "{err}");
    assert!(err.contains("[physics]"), "{err}");
    fs::write(&resolved, "[domain]\n").unwrap();
    let o = isph(&["run", "--resume", arg(&out)]);
    assert_exit(&o, 2);
    assert!(stderr(&o).contains("case.resolved.toml"), "{}", stderr(&o));
    fs::write(&resolved, text).unwrap();

    fs::remove_dir_all(out.join("checkpoints")).unwrap();
    let o = isph(&["run", "--resume", arg(&out)]);
    assert_exit(&o, 2);
    assert!(stderr(&o).contains("no checkpoint"), "{}", stderr(&o));

    for extra in [&["--force"][..], &[arg(&case)][..], &["--out", "x"][..]] {
        let mut args = vec!["run", "--resume", arg(&out)];
        args.extend_from_slice(extra);
        assert_exit(&isph(&args), 2);
    }
    fs::remove_dir_all(&dir).unwrap();
}

/// The process has an f64 GPU adapter (lavapipe in CI), or the test says plainly that
/// it was skipped; with `ISPH_REQUIRE_GPU` set (CI) a missing adapter fails it.
fn gpu_or_skip(test: &str) -> bool {
    #[cfg(feature = "gpu")]
    let why = match isph::gpu::shared() {
        Ok(_) => return true,
        Err(e) => e.to_string(),
    };
    #[cfg(not(feature = "gpu"))]
    let why = "built without the `gpu` feature".to_string();
    if std::env::var_os("ISPH_REQUIRE_GPU").is_some_and(|v| v != "0") {
        panic!("GPU test {test}: ISPH_REQUIRE_GPU is set but {why}");
    }
    eprintln!("GPU test {test}: SKIPPED: {why}");
    false
}

/// Resume across backends, both ways: the tiny tank run to t = 0.5 on one backend,
/// continued to t = 1 with `--resume --backend` the other. The resumed run finishes
/// with the uninterrupted CPU run's 77 steps, its summary names the backend that
/// resumed it, and its step log agrees with the reference's. Bound: the backends'
/// velocities differ by the solves' stopping slack, summed over the steps
/// (`src/gpu/tests_backend.rs`, module doc): per step 2 cond tol (max |du| + max |u|)
/// <= 4 cond tol max |u|, cond = (L / dx)^2 = (0.6 / 0.05)^2 = 144, tol = 1e-8 (the
/// default). dt is set by CFL from max |u| and t sums dt, so both agree to a relative
/// 4 cond tol 77 = 4.4e-4 at most; a resume that lost the state (a restart from rest,
/// the old dt kept) differs by orders more at the first step after it.
#[test]
fn resume_across_backends_both_ways() {
    if !gpu_or_skip("resume_across_backends_both_ways") {
        return;
    }
    let reference = reference();
    let (ref_head, ref_rows) = read_csv(&reference.join("steps.csv"));
    let col = |h: &[String], name: &str| h.iter().position(|c| c == name).unwrap();
    for (first, second) in [("cpu", "gpu"), ("gpu", "cpu")] {
        let dir = temp_dir(&format!("across-{first}-{second}"));
        let case = case_file(
            &dir,
            "tiny.toml",
            &tiny().replace("t_end = 1.0", "t_end = 0.5"),
        );
        let out = dir.join("run");
        let o = isph(&[
            "run",
            arg(&case),
            "--out",
            arg(&out),
            "-q",
            "--backend",
            first,
        ]);
        assert_exit(&o, 0);
        let resolved = out.join("case.resolved.toml");
        let text = fs::read_to_string(&resolved).unwrap();
        fs::write(&resolved, text.replace("t_end = 0.5", "t_end = 1.0")).unwrap();
        let o = isph(&["run", "--resume", arg(&out), "--backend", second]);
        assert_exit(&o, 0);
        let summary = summary_without_wall_clock(&out);
        assert_eq!(summary["status"], "finished");
        assert_eq!(summary["steps"], 77, "{first} -> {second}");
        assert_eq!(summary["provenance"]["backend"], second, "{summary}");
        let (head, rows) = read_csv(&out.join("steps.csv"));
        assert_eq!(rows.len(), ref_rows.len(), "{first} -> {second}");
        for name in ["t", "dt"] {
            let (a, b) = (col(&head, name), col(&ref_head, name));
            for (k, (r, e)) in rows.iter().zip(&ref_rows).enumerate() {
                let (r, e) = (r[a], e[b]);
                assert!(
                    (r - e).abs() <= 4.0 * 144.0 * 1e-8 * 77.0 * e.abs(),
                    "{first} -> {second}: row {k} {name} {r} against {e}"
                );
            }
        }
        fs::remove_dir_all(&dir).unwrap();
    }
}

/// On the GPU backend alone a resume is bit-identical (`src/gpu/mod.rs`, Determinism:
/// every kernel sums in a fixed order, so one device and driver give the same bits):
/// the tiny tank run to t = 1 on the GPU, and run to t = 0.5 on the GPU then resumed to
/// t = 1 on the GPU, write the same step log byte for byte (every step's dt, solver
/// iterations and residuals, max div and speed in full precision) and the same final
/// state in their last checkpoints (particle store, time, kept preconditioners).
#[test]
fn gpu_resume_is_bit_identical() {
    if !gpu_or_skip("gpu_resume_is_bit_identical") {
        return;
    }
    let dir = temp_dir("gpu-resume");
    let full = case_file(&dir, "tiny.toml", &tiny());
    let short = case_file(
        &dir,
        "short.toml",
        &tiny().replace("t_end = 1.0", "t_end = 0.5"),
    );
    let (a, b) = (dir.join("full"), dir.join("resumed"));
    let gpu = ["-q", "--backend", "gpu"];
    let run = |case: &Path, out: &Path| {
        let mut args = vec!["run", arg(case), "--out", arg(out)];
        args.extend(gpu);
        assert_exit(&isph(&args), 0);
    };
    run(&full, &a);
    run(&short, &b);
    assert!(rows(&b) < 77);
    let resolved = b.join("case.resolved.toml");
    let text = fs::read_to_string(&resolved).unwrap();
    fs::write(&resolved, text.replace("t_end = 0.5", "t_end = 1.0")).unwrap();
    let mut args = vec!["run", "--resume", arg(&b)];
    args.extend(gpu);
    assert_exit(&isph(&args), 0);
    assert_eq!(
        summary_without_wall_clock(&b)["provenance"]["backend"],
        "gpu"
    );
    assert_eq!(
        fs::read_to_string(b.join("steps.csv")).unwrap(),
        fs::read_to_string(a.join("steps.csv")).unwrap()
    );
    let last = |out: &Path| checkpoint::read(&out.join("checkpoints/step-00000077.ckpt")).unwrap();
    let (sa, sb) = (last(&a), last(&b));
    assert_eq!(
        (sa.step, sa.t, sa.initial_dt),
        (sb.step, sb.t, sb.initial_dt)
    );
    assert!(
        sa.particles == sb.particles,
        "the final particle stores differ"
    );
    assert!(
        sa.solver == sb.solver,
        "the kept preconditioners' states differ"
    );
    fs::remove_dir_all(&dir).unwrap();
}
