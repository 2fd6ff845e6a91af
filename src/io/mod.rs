//! Output: crash-safe file writing, VTK XML frames for ParaView, CSV time series.
//!
//! * [`atomic`] — [`write_atomic`] / [`write_json_atomic`]: temp file in the same directory,
//!   fsync, rename, fsync the directory, so a killed run never leaves a half-written file.
//! * [`vtk`] — [`write_vtu`] (VTK XML UnstructuredGrid of the particles, inline base64 binary,
//!   `UInt64` headers) and [`PvdWriter`] (a `.pvd` time collection rewritten after each frame).
//!   [`write_vti`]: scalar fields on a regular grid (VTK XML ImageData), the vorticity.
//! * [`csv`] — [`CsvLog`], an append-only CSV time series with a fixed header, one `write` per
//!   row.
//!
//! Crates: `serde`/`serde_json` (JSON), `base64` (frames), `csv` (the CSV logs).

pub mod atomic;
pub mod csv;
pub mod raster;
pub mod vtk;

pub use atomic::{remove_stale_temp_files, write_atomic, write_json_atomic};
pub use csv::CsvLog;
pub use vtk::{render_vti, render_vtu, write_vti, write_vtu, PointData, PvdWriter};

/// A fresh, empty, uniquely named directory under the system temp dir for one test.
#[cfg(test)]
pub(crate) fn test_dir(name: &str) -> std::path::PathBuf {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!(
        "isph-io-test-{}-{}-{}",
        name,
        std::process::id(),
        n
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create test dir");
    dir
}
