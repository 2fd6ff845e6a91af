//! Checkpoints: the whole state of a run between two steps, in one self-checking file.
//!
//! A checkpoint is `checkpoints/step-NNNNNNNN.ckpt` in the output directory:
//!
//! | bytes | content |
//! | --- | --- |
//! | 8 | magic `ISPHCKPT` |
//! | 4 | format version ([`FORMAT_VERSION`]), little endian |
//! | 4 | layout fingerprint ([`layout_fingerprint`]), little endian |
//! | 8 | payload length in bytes, little endian |
//! | 4 | CRC-32 (IEEE) of the payload, little endian |
//! | n | payload: [`RunState`] as postcard |
//!
//! Postcard stores every `f64` as its 8 IEEE bytes, so a run continued from a checkpoint
//! starts from exactly the state the original run had. The layout fingerprint is the
//! CRC-32 of the field names of [`RunState`] (particle store included), so a checkpoint
//! written by a build whose state has other fields is refused with a clear message
//! instead of being misread; [`FORMAT_VERSION`] covers changes the field names do not show.
//!
//! Files are written with [`write_atomic`] (temporary file, fsync, rename, fsync of the
//! directory), read back and verified, and only then are older checkpoints pruned, so a
//! run killed at any moment leaves its previous checkpoint intact. [`latest`] picks the
//! newest checkpoint that verifies and reports every newer one that did not.

use crate::io::{remove_stale_temp_files, write_atomic};
use crate::particles::Particles;
use crate::scheme::SolverState;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

/// First bytes of every checkpoint file.
pub const MAGIC: [u8; 8] = *b"ISPHCKPT";
/// Version of the file layout and payload; bump it when their meaning changes.
pub const FORMAT_VERSION: u32 = 3;
/// Bytes before the payload: magic, version, layout, length, checksum.
pub const HEADER_LEN: usize = 8 + 4 + 4 + 8 + 4;
/// Name of the checkpoint directory inside a run's output directory.
pub const DIR_NAME: &str = "checkpoints";
/// File extension of checkpoints.
pub const EXTENSION: &str = "ckpt";

/// Everything a run needs to continue after step `step` exactly as if it had never
/// stopped: the simulation state ([`crate::scheme::Simulation::from_state`]) plus the
/// bookkeeping of the outputs.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// The case the state was computed with, as `case.resolved.toml` text.
    pub case_toml: String,
    /// Time steps completed.
    pub step: u64,
    /// Simulated time reached.
    pub t: f64,
    /// The first step's dt (the yardstick for a collapsing time step).
    pub initial_dt: f64,
    /// The particle store after step `step`.
    pub particles: Particles,
    /// The kept preconditioners after step `step` (version 2 on): the matrices they were
    /// built from and their rebuild state ([`crate::scheme::SolverState`]).
    pub solver: SolverState,
    /// Frames listed in `frames.pvd` so far: (time, file relative to the output directory).
    pub frames: Vec<(f64, String)>,
    /// Step at which the last frame was written.
    pub frames_last_step: Option<u64>,
    /// Simulated time at which the next frame is due (infinite: only the last).
    pub next_frame: f64,
    /// Pressure iterations summed over all steps so far.
    pub pressure_iters: u64,
    /// Viscous iterations (u and v) summed over all steps so far.
    pub viscous_iters: u64,
    /// `[max_div, max_speed]` of the last completed step, if any.
    pub last_step_stats: Option<[f64; 2]>,
    /// Open-boundary kind changes since the start: `[melted, to_outlet, recycled]`
    /// ([`crate::scheme::Simulation::transfers`]).
    pub transfers: [u64; 3],
    /// Wall-clock seconds the run had spent when the checkpoint was written (all
    /// earlier segments of a resumed run included). The only wall-clock field.
    pub wall_seconds: f64,
}

/// Why a checkpoint file could not be used.
#[derive(Debug)]
pub enum CheckpointError {
    /// The file could not be read.
    Io(io::Error),
    /// The file does not start with [`MAGIC`].
    NotACheckpoint,
    /// Written with another [`FORMAT_VERSION`].
    Version { found: u32, supported: u32 },
    /// Written by a build whose state has other fields ([`layout_fingerprint`]).
    Layout { found: u32, expected: u32 },
    /// The file is shorter (or longer) than its header says: a partial write.
    Truncated { expected: u64, found: u64 },
    /// The payload does not match its checksum: the file is corrupt.
    Checksum { stored: u32, computed: u32 },
    /// The payload passed the checksum but could not be decoded.
    Decode(String),
}

impl fmt::Display for CheckpointError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CheckpointError::Io(e) => write!(f, "cannot read it: {e}"),
            CheckpointError::NotACheckpoint => write!(f, "not an isph checkpoint (bad magic)"),
            CheckpointError::Version { found, supported } => write!(
                f,
                "format version {found}, this build reads version {supported}"
            ),
            CheckpointError::Layout { found, expected } => write!(
                f,
                "written by an incompatible build of isph (state layout {found:08x}, \
                 this build has {expected:08x})"
            ),
            CheckpointError::Truncated { expected, found } => write!(
                f,
                "truncated: {found} bytes, the header says {expected} (a partial write)"
            ),
            CheckpointError::Checksum { stored, computed } => write!(
                f,
                "checksum mismatch: stored {stored:08x}, computed {computed:08x} (the file is corrupt)"
            ),
            CheckpointError::Decode(e) => write!(f, "cannot decode the state: {e}"),
        }
    }
}

impl std::error::Error for CheckpointError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            CheckpointError::Io(e) => Some(e),
            _ => None,
        }
    }
}

/// CRC-32 of the serde field names of [`RunState`] with an empty particle store (JSON of
/// `RunState::default()`): changes whenever a field is added, removed or renamed there or
/// in [`Particles`].
pub fn layout_fingerprint() -> u32 {
    let names = serde_json::to_string(&RunState::default()).unwrap_or_default();
    crc32fast::hash(names.as_bytes())
}

/// The checkpoint file bytes for `state`.
pub fn encode(state: &RunState) -> io::Result<Vec<u8>> {
    let payload =
        postcard::to_stdvec(state).map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))?;
    let mut bytes = Vec::with_capacity(HEADER_LEN + payload.len());
    bytes.extend_from_slice(&MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&layout_fingerprint().to_le_bytes());
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    bytes.extend_from_slice(&payload);
    Ok(bytes)
}

/// Check the header and checksum of checkpoint `bytes`; returns the payload.
pub fn verify(bytes: &[u8]) -> Result<&[u8], CheckpointError> {
    let found = bytes.len() as u64;
    if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
        // A file cut inside the magic is a partial write, not a foreign file.
        return Err(if MAGIC.starts_with(bytes) {
            CheckpointError::Truncated {
                expected: HEADER_LEN as u64,
                found,
            }
        } else {
            CheckpointError::NotACheckpoint
        });
    }
    if bytes.len() < HEADER_LEN {
        return Err(CheckpointError::Truncated {
            expected: HEADER_LEN as u64,
            found,
        });
    }
    let u32_at = |k: usize| u32::from_le_bytes(bytes[k..k + 4].try_into().unwrap());
    let version = u32_at(8);
    if version != FORMAT_VERSION {
        return Err(CheckpointError::Version {
            found: version,
            supported: FORMAT_VERSION,
        });
    }
    let layout = u32_at(12);
    let expected_layout = layout_fingerprint();
    if layout != expected_layout {
        return Err(CheckpointError::Layout {
            found: layout,
            expected: expected_layout,
        });
    }
    let len = u64::from_le_bytes(bytes[16..24].try_into().unwrap());
    let stored = u32_at(24);
    let expected = (HEADER_LEN as u64).saturating_add(len);
    if found != expected {
        return Err(CheckpointError::Truncated { expected, found });
    }
    let payload = &bytes[HEADER_LEN..];
    let computed = crc32fast::hash(payload);
    if computed != stored {
        return Err(CheckpointError::Checksum { stored, computed });
    }
    Ok(payload)
}

/// Decode checkpoint file `bytes` (header, checksum, payload).
pub fn decode(bytes: &[u8]) -> Result<RunState, CheckpointError> {
    let payload = verify(bytes)?;
    let (state, rest): (RunState, &[u8]) =
        postcard::take_from_bytes(payload).map_err(|e| CheckpointError::Decode(e.to_string()))?;
    if !rest.is_empty() {
        return Err(CheckpointError::Decode(format!(
            "{} bytes after the state",
            rest.len()
        )));
    }
    if !particles_consistent(&state.particles) {
        return Err(CheckpointError::Decode(
            "the particle arrays have different lengths".into(),
        ));
    }
    Ok(state)
}

/// Every per-particle array has the same length, and links point inside the store.
fn particles_consistent(p: &Particles) -> bool {
    let n = p.len();
    let lens = [
        p.y.len(),
        p.u.len(),
        p.v.len(),
        p.p.len(),
        p.vol.len(),
        p.h.len(),
        p.kind.len(),
        p.colour.len(),
        p.link.len(),
        p.nx.len(),
        p.ny.len(),
        p.wall_dist.len(),
        p.id.len(),
        p.lane.len(),
        p.dp.len(),
        p.ax.len(),
        p.ay.len(),
        p.amx.len(),
        p.amy.len(),
    ];
    lens.iter().all(|&l| l == n)
        && p.link
            .iter()
            .all(|&l| l == crate::particles::NO_LINK || (l as usize) < n)
}

/// File name of the checkpoint after step `step`: `step-NNNNNNNN.ckpt`.
pub fn file_name(step: u64) -> String {
    format!("step-{step:08}.{EXTENSION}")
}

/// The step of a checkpoint file name, if it is one.
pub fn step_of(name: &str) -> Option<u64> {
    let digits = name.strip_prefix("step-")?.strip_suffix(".ckpt")?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

/// Checkpoint files in `dir`, oldest (smallest step) first. A missing directory has none.
pub fn list(dir: &Path) -> io::Result<Vec<(u64, PathBuf)>> {
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e),
    };
    let mut found = Vec::new();
    for entry in entries {
        let entry = entry?;
        let name = entry.file_name();
        if let Some(step) = step_of(&name.to_string_lossy()) {
            if entry.file_type()?.is_file() {
                found.push((step, entry.path()));
            }
        }
    }
    found.sort();
    Ok(found)
}

/// Read and verify the checkpoint at `path`.
pub fn read(path: &Path) -> Result<RunState, CheckpointError> {
    let bytes = fs::read(path).map_err(CheckpointError::Io)?;
    decode(&bytes)
}

/// Write `state` as `dir/step-NNNNNNNN.ckpt` atomically (creating `dir`), read it back
/// and verify it, then delete all but the newest `keep` (at least 1) checkpoints and any
/// temp files of interrupted checkpoint writes. Returns the path written.
///
/// On any error the previous checkpoints are untouched.
pub fn write(dir: &Path, state: &RunState, keep: usize) -> io::Result<PathBuf> {
    fs::create_dir_all(dir)?;
    let path = dir.join(file_name(state.step));
    let bytes = encode(state)?;
    write_atomic(&path, &bytes)?;
    let back = fs::read(&path)?;
    if back != bytes {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "{} reads back different from what was written",
                path.display()
            ),
        ));
    }
    prune(dir, keep.max(1), state.step)?;
    Ok(path)
}

/// Delete the checkpoints older than the newest `keep` among those at or before
/// `newest_step` (newer ones, left by a run that was resumed from an earlier checkpoint,
/// are overwritten as the run reaches them), and stale temp files.
fn prune(dir: &Path, keep: usize, newest_step: u64) -> io::Result<()> {
    let all = list(dir)?;
    let upto: Vec<&(u64, PathBuf)> = all.iter().filter(|(s, _)| *s <= newest_step).collect();
    let drop_n = upto.len().saturating_sub(keep);
    for (_, path) in &upto[..drop_n] {
        match fs::remove_file(path) {
            Err(e) if e.kind() != io::ErrorKind::NotFound => return Err(e),
            _ => {}
        }
    }
    // Temp files of killed writes: `.step-*.ckpt.tmp.*`. This process writes checkpoints
    // one at a time, so any other temp file is stale.
    for (step, _) in list(dir)? {
        remove_stale_temp_files(&dir.join(file_name(step)))?;
    }
    Ok(())
}

/// Remove temp files of interrupted checkpoint writes in `dir` (`.step-*.ckpt.tmp.*`);
/// returns how many. Call it only while nothing is writing checkpoints there.
pub fn remove_temp_files(dir: &Path) -> io::Result<usize> {
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(e),
    };
    let mut removed = 0;
    for entry in entries {
        let entry = entry?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let is_temp = name
            .strip_prefix('.')
            .and_then(|rest| rest.split_once(".tmp."))
            .is_some_and(|(target, _)| step_of(target).is_some());
        if is_temp && entry.file_type()?.is_file() {
            fs::remove_file(entry.path())?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// The newest usable checkpoint of a directory.
#[derive(Debug)]
pub struct Latest {
    pub path: PathBuf,
    pub state: RunState,
    /// Newer checkpoint files that failed to verify, newest first, with the reason.
    pub skipped: Vec<(PathBuf, CheckpointError)>,
}

/// The newest checkpoint in `dir` that verifies. `Ok(Err(skipped))` when there is none:
/// `skipped` lists every file tried, with the reason (empty when there were none).
pub fn latest(dir: &Path) -> io::Result<Result<Latest, Vec<(PathBuf, CheckpointError)>>> {
    let mut skipped = Vec::new();
    for (_, path) in list(dir)?.into_iter().rev() {
        match read(&path) {
            Ok(state) => {
                return Ok(Ok(Latest {
                    path,
                    state,
                    skipped,
                }))
            }
            Err(e) => skipped.push((path, e)),
        }
    }
    Ok(Err(skipped))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_dir;
    use crate::linalg::CsrMatrix;
    use crate::particles::Kind;
    use crate::scheme::solve::Kept;

    fn state(step: u64) -> RunState {
        let mut p = Particles::default();
        for k in 0..7 {
            let i = p.push(Kind::Fluid, k as f64 * 0.1, 1.0 / 3.0, 0.01, 0.013);
            p.u[i] = -0.0;
            p.v[i] = f64::MIN_POSITIVE / 3.0; // subnormal
            p.p[i] = 1e300 * k as f64;
        }
        p.push(Kind::WallDummy, 0.0, -0.1, 0.01, 0.013);
        p.link[7] = 0;
        RunState {
            case_toml: "name = \"x\"\n".into(),
            step,
            t: 0.1 + 0.2,
            initial_dt: 1e-3,
            particles: p,
            solver: SolverState {
                viscous: Kept::default(),
                pressure: Kept {
                    matrix: Some(CsrMatrix::new(
                        2,
                        vec![0, 2, 3],
                        vec![0, 1, 1],
                        vec![2.0, -1.0 / 3.0, f64::MIN_POSITIVE / 3.0],
                    )),
                    baseline: Some(7),
                    stale: false,
                },
            },
            frames: vec![(0.0, "frames/000000.vtu".into())],
            frames_last_step: Some(0),
            next_frame: f64::INFINITY,
            pressure_iters: 12,
            viscous_iters: 4,
            last_step_stats: Some([1e-3, 0.5]),
            transfers: [3, 2, 1],
            wall_seconds: 1.25,
        }
    }

    fn bits(p: &Particles) -> Vec<u64> {
        [&p.x, &p.y, &p.u, &p.v, &p.p, &p.dp]
            .iter()
            .flat_map(|f| f.iter().map(|v| v.to_bits()))
            .collect()
    }

    /// Checks: encode/decode round-trips every value bit for bit (negative zero,
    /// subnormals, huge values, infinity); the header carries magic and version.
    #[test]
    fn round_trip_is_bit_exact() {
        let s = state(40);
        let bytes = encode(&s).unwrap();
        assert_eq!(&bytes[..8], b"ISPHCKPT");
        assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 3);
        let back = decode(&bytes).unwrap();
        assert_eq!(back, s);
        assert_eq!(bits(&back.particles), bits(&s.particles));
        assert_eq!(back.t.to_bits(), s.t.to_bits());
    }

    /// Checks: every truncation and every flipped byte is detected (no panic), each with
    /// the right error class.
    #[test]
    fn corruption_is_detected() {
        let bytes = encode(&state(3)).unwrap();
        for cut in 0..bytes.len() {
            let err = decode(&bytes[..cut]).unwrap_err();
            assert!(
                matches!(err, CheckpointError::Truncated { .. }),
                "cut at {cut}: {err}"
            );
        }
        for k in 0..bytes.len() {
            let mut bad = bytes.clone();
            bad[k] ^= 0x10;
            let err = decode(&bad).unwrap_err();
            let ok = match k {
                0..=7 => matches!(err, CheckpointError::NotACheckpoint),
                8..=11 => matches!(err, CheckpointError::Version { .. }),
                12..=15 => matches!(err, CheckpointError::Layout { .. }),
                16..=23 => matches!(err, CheckpointError::Truncated { .. }),
                _ => matches!(err, CheckpointError::Checksum { .. }),
            };
            assert!(ok, "byte {k}: {err}");
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(matches!(
            decode(&longer),
            Err(CheckpointError::Truncated { .. })
        ));
        assert!(matches!(
            decode(b"<VTKFile"),
            Err(CheckpointError::NotACheckpoint)
        ));
    }

    /// Checks: a payload with a valid checksum but arrays of different lengths is refused.
    #[test]
    fn inconsistent_particles_are_refused() {
        let mut s = state(1);
        s.particles.u.pop();
        let err = decode(&encode(&s).unwrap()).unwrap_err();
        assert!(matches!(err, CheckpointError::Decode(_)), "{err}");
    }

    #[test]
    fn names_and_steps() {
        assert_eq!(file_name(42), "step-00000042.ckpt");
        assert_eq!(step_of("step-00000042.ckpt"), Some(42));
        assert_eq!(step_of("step-123456789.ckpt"), Some(123456789));
        for bad in [
            "step-.ckpt",
            "step-12.ckpt.tmp.1.0",
            ".step-1.ckpt",
            "step-1a.ckpt",
        ] {
            assert_eq!(step_of(bad), None, "{bad}");
        }
    }

    /// Checks: `write` keeps the newest `keep`, removes stale temp files; `latest` skips a
    /// truncated newest checkpoint and a corrupt one, reporting both, and returns the
    /// previous one; with none valid it lists every file tried.
    #[test]
    fn write_prune_and_fall_back() {
        let dir = test_dir("ckpt-latest");
        for step in [10, 20, 30] {
            write(&dir, &state(step), 2).unwrap();
        }
        let steps: Vec<u64> = list(&dir).unwrap().iter().map(|(s, _)| *s).collect();
        assert_eq!(steps, vec![20, 30]);

        // A write of step 40 killed before its rename: a partial temp file.
        let full = encode(&state(40)).unwrap();
        let temp = dir.join(".step-00000040.ckpt.tmp.99999.0");
        fs::write(&temp, &full[..full.len() / 2]).unwrap();
        let l = latest(&dir).unwrap().unwrap();
        assert_eq!(l.state.step, 30);
        assert!(l.skipped.is_empty());

        // A newest checkpoint cut short, and a flipped byte in the one before.
        fs::write(dir.join(file_name(50)), &full[..full.len() - 3]).unwrap();
        let mut bad = encode(&state(45)).unwrap();
        let last = bad.len() - 1;
        bad[last] ^= 1;
        fs::write(dir.join(file_name(45)), &bad).unwrap();
        let l = latest(&dir).unwrap().unwrap();
        assert_eq!(l.state, state(30));
        assert_eq!(l.path, dir.join(file_name(30)));
        assert_eq!(l.skipped.len(), 2);
        assert!(matches!(l.skipped[0].1, CheckpointError::Truncated { .. }));
        assert!(matches!(l.skipped[1].1, CheckpointError::Checksum { .. }));

        assert_eq!(remove_temp_files(&dir).unwrap(), 1);
        assert!(!temp.exists());

        // Writing step 35 prunes older ones at or before it, leaves the newer files.
        write(&dir, &state(35), 2).unwrap();
        let steps: Vec<u64> = list(&dir).unwrap().iter().map(|(s, _)| *s).collect();
        assert_eq!(steps, vec![30, 35, 45, 50]);

        let empty = test_dir("ckpt-none");
        assert!(latest(&empty).unwrap().unwrap_err().is_empty());
        fs::write(empty.join(file_name(1)), b"junk").unwrap();
        let tried = latest(&empty).unwrap().unwrap_err();
        assert_eq!(tried.len(), 1);
        assert!(latest(&empty.join("missing")).unwrap().is_err());
        fs::remove_dir_all(&dir).unwrap();
        fs::remove_dir_all(&empty).unwrap();
    }
}
