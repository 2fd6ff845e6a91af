//! Backend selection: `[solver] backend` of the case, or `isph run --backend`.
//!
//! * `cpu`: the rayon backend; no adapter is probed.
//! * `gpu`: the wgpu backend (`crate::gpu::backend`) on the first adapter with f64
//!   shaders (hardware first, a software driver such as lavapipe otherwise). An error
//!   when there is none or when the binary was built without the `gpu` feature. The
//!   stages not yet on the device run on the host, and the backend's [`BackendInfo`]
//!   lists those that run on the device (`crate::gpu::STAGES` says what remains).
//! * `auto`: the CPU for now, with the reason in the run log: the GPU backend still
//!   runs most stages on the host and is not faster. A software driver is never chosen
//!   by `auto`: it is slower than the CPU backend.

use super::{Backend, CpuBackend};
use crate::config::BackendChoice;
use std::fmt;

/// Which backend ran, for the run log and the provenance of `summary.json`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BackendInfo {
    /// "cpu" or "gpu".
    pub name: &'static str,
    /// The GPU adapter (name, type, driver), for the GPU backend.
    pub adapter: Option<String>,
    /// What runs on the device, stage by stage; every other stage runs on the host
    /// (empty for the CPU backend).
    pub device_stages: Vec<String>,
}

impl BackendInfo {
    pub fn cpu() -> BackendInfo {
        BackendInfo {
            name: "cpu",
            adapter: None,
            device_stages: Vec::new(),
        }
    }
}

impl fmt::Display for BackendInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.adapter {
            Some(a) if self.device_stages.is_empty() => write!(f, "{} on {a}", self.name),
            Some(a) => write!(
                f,
                "{} on {a}; on the device: {}; every other stage on the host",
                self.name,
                self.device_stages.join("; ")
            ),
            None => write!(
                f,
                "{} ({} threads)",
                self.name,
                rayon::current_num_threads()
            ),
        }
    }
}

/// Why the backend asked for cannot run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SelectError {
    /// `gpu` asked for, and no adapter with f64 shaders (the text says which were seen).
    NoAdapter(String),
    /// `gpu` asked for in a binary built without the `gpu` feature.
    NotBuilt,
    /// `gpu` asked for, an adapter found, but the backend could not be set up on it
    /// (a kernel failed to compile, a device limit).
    Device { adapter: String, reason: String },
}

impl fmt::Display for SelectError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SelectError::NoAdapter(why) => write!(
                f,
                "backend `gpu` asked for, but {why}; use `--backend cpu` (or `auto`)"
            ),
            SelectError::NotBuilt => write!(
                f,
                "backend `gpu` asked for, but this isph was built without the `gpu` feature \
                 (cargo build --release --features gpu)"
            ),
            SelectError::Device { adapter, reason } => write!(
                f,
                "backend `gpu` on {adapter}: the GPU backend could not be set up: {reason}; \
                 use `--backend cpu`"
            ),
        }
    }
}

impl std::error::Error for SelectError {}

/// The outcome of [`select`]: the backend to run, and for `auto` why it was taken.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Selection {
    /// "cpu" or "gpu", and the adapter (the backend's own [`BackendInfo`], with its
    /// device stages, comes from [`Selection::backend`]).
    pub info: BackendInfo,
    /// One line for the run log on how the choice was made (empty for `cpu`).
    pub reason: String,
}

impl Selection {
    /// The backend selected, for `case`: the CPU backend, or the GPU backend on the
    /// process's device ([`crate::gpu::shared`]).
    pub fn backend(
        &self,
        case: &crate::config::Case,
    ) -> Result<Box<dyn Backend + Send>, SelectError> {
        if self.info.name == "cpu" {
            return Ok(Box::new(CpuBackend::default()));
        }
        gpu_backend(case)
    }
}

#[cfg(feature = "gpu")]
fn gpu_backend(case: &crate::config::Case) -> Result<Box<dyn Backend + Send>, SelectError> {
    let gpu = crate::gpu::shared().map_err(|e| SelectError::NoAdapter(e.to_string()))?;
    match crate::gpu::backend::GpuBackend::new(gpu, case) {
        Ok(b) => Ok(Box::new(b)),
        Err(e) => Err(SelectError::Device {
            adapter: gpu.adapter().to_string(),
            reason: e.to_string(),
        }),
    }
}

#[cfg(not(feature = "gpu"))]
fn gpu_backend(_: &crate::config::Case) -> Result<Box<dyn Backend + Send>, SelectError> {
    Err(SelectError::NotBuilt)
}

/// Resolve `choice` to the backend that runs (see the module docs).
pub fn select(choice: BackendChoice) -> Result<Selection, SelectError> {
    match choice {
        BackendChoice::Cpu => Ok(Selection {
            info: BackendInfo::cpu(),
            reason: String::new(),
        }),
        BackendChoice::Gpu => select_gpu(),
        BackendChoice::Auto => Ok(select_auto()),
    }
}

#[cfg(feature = "gpu")]
fn select_gpu() -> Result<Selection, SelectError> {
    let gpu = crate::gpu::shared().map_err(|e| SelectError::NoAdapter(e.to_string()))?;
    Ok(Selection {
        info: BackendInfo {
            name: "gpu",
            adapter: Some(gpu.adapter().to_string()),
            device_stages: Vec::new(),
        },
        reason: "asked for".into(),
    })
}

#[cfg(not(feature = "gpu"))]
fn select_gpu() -> Result<Selection, SelectError> {
    Err(SelectError::NotBuilt)
}

/// `auto` stays on the CPU: the GPU backend runs most stages on the host and moves the
/// state across every step, so it is not yet faster than the CPU backend on any
/// adapter; a software driver never is.
#[cfg(feature = "gpu")]
fn select_auto() -> Selection {
    use crate::gpu::{Gpu, Want};
    let reason = match Gpu::open(Want::Hardware) {
        Err(e) => format!("auto: {e}"),
        Ok(gpu) => format!(
            "auto: {} has f64, but the GPU backend still runs most stages on the host \
             (not yet faster than the CPU); ask for it with `--backend gpu`",
            gpu.adapter()
        ),
    };
    Selection {
        info: BackendInfo::cpu(),
        reason,
    }
}

#[cfg(not(feature = "gpu"))]
fn select_auto() -> Selection {
    Selection {
        info: BackendInfo::cpu(),
        reason: "auto: built without the `gpu` feature".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_probes_nothing_and_names_itself() {
        let s = select(BackendChoice::Cpu).unwrap();
        assert_eq!(s.info, BackendInfo::cpu());
        assert!(s.reason.is_empty());
    }

    /// `auto` runs on the CPU while the GPU backend runs most stages on the host,
    /// whatever adapters the machine has (never a software driver), and says why.
    #[test]
    fn auto_falls_back_to_cpu_with_a_reason() {
        let s = select(BackendChoice::Auto).unwrap();
        assert_eq!(s.info.name, "cpu");
        assert!(s.reason.starts_with("auto: "), "{}", s.reason);
    }

    /// `gpu` runs on an f64 adapter (lavapipe here) and names it, or is a clear error
    /// (no adapter, no `gpu` feature), never a silent CPU run.
    #[test]
    fn gpu_runs_on_an_f64_adapter_or_is_a_clear_error() {
        match select(BackendChoice::Gpu) {
            Ok(s) => {
                assert_eq!(s.info.name, "gpu");
                assert!(s.info.adapter.as_deref().is_some_and(|a| a.contains("f64")));
            }
            Err(e) => {
                let text = e.to_string();
                match e {
                    SelectError::NoAdapter(_) => assert!(text.contains("f64"), "{text}"),
                    SelectError::NotBuilt => assert!(text.contains("`gpu` feature"), "{text}"),
                    SelectError::Device { .. } => panic!("{text}"),
                }
            }
        }
    }
}
