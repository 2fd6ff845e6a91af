//! Provenance of a result, for citing it: which code made it, from which case, on what.
//!
//! Every `summary.json`, every `results.json` of a validation and every report records a
//! [`Provenance`]: the isph version and git commit (baked in at build time by `build.rs`,
//! with a flag for sources that differed from that commit), the SHA-256 of the resolved case
//! (the text `case.resolved.toml` holds: every default filled in, so the hash names the
//! inputs exactly), the backend and the thread count. A number cited from `paper/` can then
//! be traced to the code and the inputs that made it.

use crate::scheme::BackendInfo;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// See the [module docs](self).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Provenance {
    /// `CARGO_PKG_VERSION` of the binary.
    pub isph_version: String,
    /// The commit the binary was built from, or "unknown" (no git at build time).
    pub git_commit: String,
    /// Whether the sources of the binary differed from that commit; `null` when unknown.
    pub git_dirty: Option<bool>,
    /// SHA-256 (lower-case hex) of the resolved case TOML ([`crate::config::resolved_toml`]).
    pub case_sha256: String,
    /// Where the numerics ran: "cpu" (rayon threads) or "gpu" (`[solver] backend`).
    pub backend: String,
    /// The GPU adapter of the GPU backend (name, device type, driver); absent for the CPU.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adapter: Option<String>,
    /// What ran on the device, stage by stage (the GPU backend); every other stage ran
    /// on the host. Absent for the CPU.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub device_stages: Vec<String>,
    /// Threads of the rayon pool the run used.
    pub threads: usize,
}

/// The commit baked in by build.rs.
pub const GIT_COMMIT: &str = env!("ISPH_GIT_COMMIT");
/// "true", "false" or "unknown", baked in by build.rs.
const GIT_DIRTY: &str = env!("ISPH_GIT_DIRTY");

/// SHA-256 of `text` as 64 lower-case hex digits.
pub fn sha256_hex(text: &str) -> String {
    Sha256::digest(text.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl Provenance {
    /// The provenance of a run of this binary on the case whose resolved TOML is
    /// `resolved_case`, on `backend`, in the current rayon pool.
    pub fn of_this_build(resolved_case: &str, backend: &BackendInfo) -> Provenance {
        Provenance {
            isph_version: env!("CARGO_PKG_VERSION").to_string(),
            git_commit: GIT_COMMIT.to_string(),
            git_dirty: match GIT_DIRTY {
                "true" => Some(true),
                "false" => Some(false),
                _ => None,
            },
            case_sha256: sha256_hex(resolved_case),
            backend: backend.name.to_string(),
            adapter: backend.adapter.clone(),
            device_stages: backend.device_stages.clone(),
            threads: rayon::current_num_threads(),
        }
    }

    /// The commit with its dirty flag, as a report prints it: `abc123...`, `abc123... (dirty)`,
    /// `abc123... (dirty flag unknown)`.
    pub fn commit_label(&self) -> String {
        match self.git_dirty {
            Some(false) => self.git_commit.clone(),
            Some(true) => format!("{} (dirty: sources differed from it)", self.git_commit),
            None => format!("{} (dirty flag unknown)", self.git_commit),
        }
    }
}

/// The provenance section of a Markdown report: one row per run, labelled by `label`;
/// runs without a record (made before isph recorded provenance) say so.
pub fn markdown_section<'a>(
    rows: impl IntoIterator<Item = (String, Option<&'a Provenance>)>,
) -> String {
    let mut s = String::from(
        "## Provenance\n\nThe code and inputs that made each run (from `results.json`): isph version, git commit, SHA-256 of the resolved case TOML, backend and threads.\n\n| run | isph | commit | case SHA-256 | backend | threads |\n|---|---|---|---|---|---|\n",
    );
    for (label, p) in rows {
        match p {
            Some(p) => s.push_str(&format!(
                "| {label} | {} | `{}` | `{}` | {} | {} |\n",
                p.isph_version,
                p.commit_label(),
                p.case_sha256,
                match &p.adapter {
                    Some(a) => format!("{} ({a})", p.backend),
                    None => p.backend.clone(),
                },
                p.threads
            )),
            None => s.push_str(&format!(
                "| {label} | not recorded (made before isph recorded provenance; see the git history of this directory) | | | | |\n"
            )),
        }
    }
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The SHA-256 of the empty string and of "abc" (FIPS 180-2 test vectors).
    #[test]
    fn sha256_matches_the_standard_test_vectors() {
        assert_eq!(
            sha256_hex(""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
        assert_eq!(
            sha256_hex("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    /// This build's record: the package version, a 40-hex commit (or "unknown"), the hash
    /// of the given text, cpu, and the pool's thread count.
    #[test]
    fn this_build_is_recorded() {
        let p = Provenance::of_this_build("abc", &BackendInfo::cpu());
        assert_eq!(p.isph_version, env!("CARGO_PKG_VERSION"));
        assert!(
            p.git_commit == "unknown"
                || (p.git_commit.len() == 40
                    && p.git_commit.chars().all(|c| c.is_ascii_hexdigit())),
            "{}",
            p.git_commit
        );
        assert_eq!(p.case_sha256, sha256_hex("abc"));
        assert_eq!(p.backend, "cpu");
        assert_eq!(p.adapter, None);
        // The CPU record has no adapter key (summaries as before the GPU backend); a
        // GPU record names its adapter and reads back.
        assert!(!serde_json::to_string(&p).unwrap().contains("adapter"));
        let gpu = BackendInfo {
            name: "gpu",
            adapter: Some("llvmpipe (Cpu, software, f64)".into()),
            device_stages: vec!["predictor: the solves".into()],
        };
        let q = Provenance::of_this_build("abc", &gpu);
        assert!(!serde_json::to_string(&p).unwrap().contains("device_stages"));
        let back: Provenance = serde_json::from_str(&serde_json::to_string(&q).unwrap()).unwrap();
        assert_eq!(back, q);
        assert_eq!(
            back.adapter.as_deref(),
            Some("llvmpipe (Cpu, software, f64)")
        );
        assert_eq!(back.device_stages, ["predictor: the solves"]);
        assert_eq!(p.threads, rayon::current_num_threads());
        let md = markdown_section([("a".to_string(), Some(&p)), ("b".to_string(), None)]);
        assert!(
            md.contains(&format!("| a | {} | `{}", p.isph_version, p.git_commit)),
            "{md}"
        );
        assert!(md.contains("| b | not recorded"), "{md}");
    }
}
