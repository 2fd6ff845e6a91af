//! Helpers shared by the integration tests that run the `isph` binary (tests/cli.rs and
//! tests/resume.rs): scratch directories, case files, running the binary and checking how
//! it exited, and the tiny tank case both run.

use isph::testing::Tank;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

pub const ISPH: &str = env!("CARGO_BIN_EXE_isph");

/// The tiny free-surface tank: 12 x 8 fluid particles (dx = 0.05, water 0.4 deep in a
/// 0.6 x 0.6 box) to t = 1, a frame every 0.03 and a progress line every 5 steps, and
/// `max_steps` when given. Tables appended to it start on line 24 with `max_steps`, 23
/// without.
pub fn tiny_tank(max_steps: Option<u64>) -> String {
    let tank = Tank {
        name: "tiny",
        width: 0.6,
        height: 0.6,
        depth: 0.4,
        dx: 0.05,
        t_end: 1.0,
        max_steps,
    };
    tank.toml() + "[output]\nframe_interval = 0.03\nlog_every = 5\n"
}

/// A fresh, empty, uniquely named directory under the system temp dir (named after the
/// test binary, the test's `name` and the process).
pub fn temp_dir(name: &str) -> PathBuf {
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!(
        "isph-{}-test-{name}-{}-{n}",
        env!("CARGO_CRATE_NAME"),
        std::process::id()
    ));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

/// Write `text` as `dir/name` and return its path.
pub fn case_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    fs::write(&path, text).unwrap();
    path
}

/// `p` as a command-line argument.
pub fn arg(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `isph ARGS` run in `cwd`, to its end.
pub fn isph(args: &[&str], cwd: &Path) -> Output {
    isph_env(args, cwd, &[])
}

/// `isph` with extra environment variables (`ISPH_LOG` is unset unless given).
pub fn isph_env(args: &[&str], cwd: &Path, env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new(ISPH);
    cmd.args(args).current_dir(cwd).env_remove("ISPH_LOG");
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().expect("run the isph binary")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Assert a clean exit with `code`, and no panic.
pub fn assert_exit(o: &Output, code: i32) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "stderr:\n{err}");
    assert!(!err.contains("panicked"), "panic:\n{err}");
}

/// The header and the rows (every cell a number) of the CSV log `path`.
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut rdr = csv::Reader::from_path(path).unwrap();
    let header = rdr.headers().unwrap().iter().map(String::from).collect();
    let rows = rdr
        .records()
        .map(|r| r.unwrap().iter().map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}
