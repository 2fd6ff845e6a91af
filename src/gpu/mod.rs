//! The GPU backend on wgpu (issue 12): adapters, an f64 compute harness and the
//! kernels written so far, in WGSL.
//!
//! Built with the `gpu` cargo feature (on by default). Every kernel runs in f64 and
//! needs the adapter feature `SHADER_F64` (Vulkan's `shaderFloat64`): hardware GPUs of
//! the last decade have it, and so has Mesa's software Vulkan driver (lavapipe), on
//! which the cross-backend tests run where no GPU is present.
//!
//! # What is here
//! * [`probe`]: the adapters wgpu sees (Vulkan only), with their f64 support;
//!   [`Gpu::open`] opens one with `SHADER_F64` (and the adapter's own limits).
//! * The harness: [`Gpu::upload_f64`], [`Gpu::upload_u32`], [`Gpu::storage`] put
//!   arrays on the device, [`Kernel`] is one compute entry point, [`Gpu::run`]
//!   dispatches one thread per particle and [`Gpu::download_f64`] reads a buffer back.
//! * [`binning`]: the cell grid of the neighbour search, the counting sort of
//!   `CellGrid::rebuild` with a parallel prefix sum.
//! * [`lists`]: compressed-row neighbour lists from that grid (`build_lists`: count,
//!   scan, fill), in the CPU's order.
//! * [`operators`]: the explicit operators of `crate::operators` on neighbour lists
//!   (correction matrices, eq. 4; corrected gradient and divergence, eq. 3; Schwaiger's
//!   Laplacian, eqs. 3 and 5; the Rhie-Chow divergence, eqs. 24-26).
//! * [`assembly`]: the pressure matrix of eq. (11) in CSR (`pressure_matrix_into`).
//! * [`krylov`]: BiCGStab on the device (`linalg::bicgstab`), dot products reduced on
//!   the device by a fixed tree, Jacobi; [`amg`]: the CPU's AMG hierarchy built on the
//!   host, its W-cycle on the device (l1-Jacobi smoothing in place of Gauss-Seidel).
//!
//! # Determinism
//! Every f64 kernel is one thread per particle (or row) summing its row in list order,
//! or (the dot products) a fixed binary tree over fixed blocks: no floating-point
//! atomics and no order that depends on scheduling, so on one device and driver a rerun
//! gives the same bits, solver iterations included (what bit-identical resume on the GPU
//! backend needs). Against the CPU the results differ by round-off (the driver may fuse
//! multiply-adds; the dot products sum in another order): the tests state the bounds.
//! Integer work (binning, lists' pattern, the pressure matrix's pattern, unknowns and
//! pin) equals the CPU's exactly, whatever the order the integer atomics ran in.
//!
//! * [`solver`]: the step's sparse solves on the device, behind the scheme's
//!   `SparseSolver` hook.
//! * [`correct`]: the correction stage (eqs. 12, 13, the air term and the dummies).
//! * [`positions`]: the position updates, eqs. (9) and (14), with the periodic wrap.
//! * [`backend::GpuBackend`]: the backend of `--backend gpu`, `neighbours`, every
//!   sparse solve, `correction` and `max_divergence`'s divergence on the device, the
//!   other stages on the host through the CPU backend;
//!   [`STAGES`] lists each stage and what it still needs.
//! * [`verify`]: `isph verify --backend gpu`, the operator table on these kernels.

pub mod amg;
pub mod assembly;
pub mod backend;
pub mod binning;
pub mod correct;
pub mod krylov;
pub mod lists;
pub mod operators;
pub mod positions;
pub mod solver;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_backend;
#[cfg(test)]
mod tests_correct;
#[cfg(test)]
mod tests_positions;
#[cfg(test)]
mod tests_stages;
pub mod verify;

use std::fmt;

/// One adapter as [`probe`] found it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AdapterReport {
    /// The device name (`llvmpipe (LLVM 15.0.6, 256 bits)`, `NVIDIA H100 ...`).
    pub name: String,
    /// wgpu's device type: `DiscreteGpu`, `IntegratedGpu`, `VirtualGpu`, `Cpu` (a
    /// software rasteriser such as lavapipe) or `Other`.
    pub device_type: String,
    /// The driver (`llvmpipe`, `NVIDIA`).
    pub driver: String,
    /// Whether it is a GPU (not a software driver on the CPU).
    pub hardware: bool,
    /// Whether it has `SHADER_F64`.
    pub f64: bool,
}

impl fmt::Display for AdapterReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} ({}, {}, {})",
            self.name,
            self.device_type,
            if self.hardware {
                "hardware"
            } else {
                "software"
            },
            if self.f64 { "f64" } else { "no f64" }
        )
    }
}

fn report(a: &wgpu::Adapter) -> AdapterReport {
    let info = a.get_info();
    AdapterReport {
        name: info.name,
        device_type: format!("{:?}", info.device_type),
        driver: info.driver,
        hardware: matches!(
            info.device_type,
            wgpu::DeviceType::DiscreteGpu
                | wgpu::DeviceType::IntegratedGpu
                | wgpu::DeviceType::VirtualGpu
        ),
        f64: a.features().contains(wgpu::Features::SHADER_F64),
    }
}

fn instance() -> wgpu::Instance {
    // Vulkan only: the one backend built (see Cargo.toml) and the one with f64 shaders.
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    desc.backends = wgpu::Backends::VULKAN;
    wgpu::Instance::new(desc)
}

fn adapters() -> Vec<wgpu::Adapter> {
    pollster::block_on(instance().enumerate_adapters(wgpu::Backends::VULKAN))
}

/// The Vulkan adapters of this machine (none where there is no Vulkan loader or driver).
pub fn probe() -> Vec<AdapterReport> {
    adapters().iter().map(report).collect()
}

/// Which adapters [`Gpu::open`] may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Want {
    /// A hardware GPU with f64 (`--backend auto`).
    Hardware,
    /// Any adapter with f64, a software driver too (`--backend gpu`, the tests).
    AnyF64,
}

/// Why no device was opened.
#[derive(Debug, Clone, PartialEq)]
pub enum GpuError {
    /// No adapter of the kind asked for; `seen` lists those there are.
    NoAdapter {
        want: Want,
        seen: Vec<AdapterReport>,
    },
    /// The adapter refused the device (`SHADER_F64` with its own limits).
    Device { adapter: String, reason: String },
    /// A kernel's WGSL did not compile or validate (a bug here, not bad input).
    Shader { entry: String, reason: String },
    /// More particles than one dispatch reaches ([`Gpu::run`]).
    TooLarge { threads: usize, max: usize },
    /// A case option the GPU kernels do not cover yet.
    Unsupported(String),
}

impl fmt::Display for GpuError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GpuError::NoAdapter { want, seen } => {
                let what = match want {
                    Want::Hardware => "no hardware GPU adapter with f64 shaders (SHADER_F64)",
                    Want::AnyF64 => "no GPU adapter with f64 shaders (SHADER_F64)",
                };
                if seen.is_empty() {
                    write!(f, "{what}: no Vulkan adapter found (is a Vulkan driver installed? Debian: mesa-vulkan-drivers libvulkan1)")
                } else {
                    let list: Vec<String> = seen.iter().map(|a| a.to_string()).collect();
                    write!(f, "{what}; adapters found: {}", list.join("; "))
                }
            }
            GpuError::Device { adapter, reason } => {
                write!(f, "adapter `{adapter}` refused an f64 device: {reason}")
            }
            GpuError::Shader { entry, reason } => {
                write!(f, "GPU kernel `{entry}` failed to compile: {reason}")
            }
            GpuError::TooLarge { threads, max } => write!(
                f,
                "{threads} threads exceed one GPU dispatch ({max}); not yet supported"
            ),
            GpuError::Unsupported(what) => write!(f, "not yet on the GPU: {what}"),
        }
    }
}

impl std::error::Error for GpuError {}

/// The process's device: the first adapter with f64 shaders ([`Want::AnyF64`]),
/// opened once (the GPU backend of a run and the tests share it).
pub fn shared() -> Result<&'static Gpu, GpuError> {
    static GPU: std::sync::OnceLock<Result<Gpu, GpuError>> = std::sync::OnceLock::new();
    GPU.get_or_init(|| Gpu::open(Want::AnyF64))
        .as_ref()
        .map_err(Clone::clone)
}

/// Threads per workgroup of every kernel (the WGSL's `@workgroup_size`).
pub const WORKGROUP: u32 = 64;

/// The most storage buffers a kernel binds (`rhie_chow.wgsl`), above WebGPU's default
/// of 8 per stage: [`Gpu::open`] asks the adapter for its own limits and refuses one
/// with fewer (Vulkan drivers of GPUs and lavapipe have far more).
pub const STORAGE_BUFFERS: u32 = 14;

/// An open f64 device and its queue.
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: AdapterReport,
    max_workgroups: u32,
}

impl Gpu {
    /// Open the first adapter of the kind `want` with `SHADER_F64`, hardware adapters
    /// first (so a machine with a GPU and lavapipe picks the GPU).
    pub fn open(want: Want) -> Result<Gpu, GpuError> {
        let all = adapters();
        let seen: Vec<AdapterReport> = all.iter().map(report).collect();
        let mut fit: Vec<(usize, &AdapterReport)> = seen
            .iter()
            .enumerate()
            .filter(|(_, r)| r.f64 && (want == Want::AnyF64 || r.hardware))
            .collect();
        fit.sort_by_key(|(_, r)| !r.hardware);
        let Some(&(k, rep)) = fit.first() else {
            return Err(GpuError::NoAdapter { want, seen });
        };
        let a = &all[k];
        let limits = a.limits();
        if limits.max_storage_buffers_per_shader_stage < STORAGE_BUFFERS {
            return Err(GpuError::Device {
                adapter: rep.name.clone(),
                reason: format!(
                    "{} storage buffers per shader stage, the kernels bind up to {STORAGE_BUFFERS}",
                    limits.max_storage_buffers_per_shader_stage
                ),
            });
        }
        let desc = wgpu::DeviceDescriptor {
            label: Some("isph"),
            required_features: wgpu::Features::SHADER_F64,
            required_limits: limits.clone(),
            ..Default::default()
        };
        let (device, queue) =
            pollster::block_on(a.request_device(&desc)).map_err(|e| GpuError::Device {
                adapter: rep.name.clone(),
                reason: e.to_string(),
            })?;
        Ok(Gpu {
            device,
            queue,
            adapter: rep.clone(),
            max_workgroups: limits.max_compute_workgroups_per_dimension,
        })
    }

    /// The adapter this device runs on.
    pub fn adapter(&self) -> &AdapterReport {
        &self.adapter
    }

    /// A storage buffer of `bytes`, holding elements of `elem` bytes. A kernel reads
    /// its particle count from `arrayLength`, so the buffer is exactly as long as the
    /// array, but for an empty one, which gets one element (wgpu rejects empty
    /// bindings) and is never dispatched over.
    fn buffer(&self, label: &str, bytes: u64, elem: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(elem),
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// A storage buffer holding `data`.
    pub fn upload_f64(&self, label: &str, data: &[f64]) -> wgpu::Buffer {
        let b = self.buffer(label, 8 * data.len() as u64, 8);
        self.queue.write_buffer(&b, 0, bytemuck::cast_slice(data));
        b
    }

    /// Overwrite the start of `buffer` with `data`.
    pub fn write_f64(&self, buffer: &wgpu::Buffer, data: &[f64]) {
        self.queue
            .write_buffer(buffer, 0, bytemuck::cast_slice(data));
    }

    /// A storage buffer holding `data`.
    pub fn upload_u32(&self, label: &str, data: &[u32]) -> wgpu::Buffer {
        let b = self.buffer(label, 4 * data.len() as u64, 4);
        self.queue.write_buffer(&b, 0, bytemuck::cast_slice(data));
        b
    }

    /// A zeroed storage buffer of `len` f64.
    pub fn storage(&self, label: &str, len: usize) -> wgpu::Buffer {
        self.buffer(label, 8 * len as u64, 8)
    }

    /// The first `len` f64 of `buffer`, copied to the host (waits for the queue).
    pub fn download_f64(&self, buffer: &wgpu::Buffer, len: usize) -> Vec<f64> {
        self.download(buffer, 8 * len as u64)
    }

    /// The first `len` u32 of `buffer`, copied to the host (waits for the queue).
    pub fn download_u32(&self, buffer: &wgpu::Buffer, len: usize) -> Vec<u32> {
        self.download(buffer, 4 * len as u64)
    }

    /// The u32 at index `k` of `buffer` (waits for the queue): a row pointer's total.
    pub fn download_u32_at(&self, buffer: &wgpu::Buffer, k: usize) -> u32 {
        self.download_from(buffer, 4 * k as u64, 4)[0]
    }

    /// Copy the first `len` f64 of `from` into `to` (queued).
    pub fn copy_f64(&self, from: &wgpu::Buffer, to: &wgpu::Buffer, len: usize) {
        if len == 0 {
            return;
        }
        let mut enc = self.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(from, 0, to, 0, 8 * len as u64);
        self.queue.submit([enc.finish()]);
    }

    /// Zero all of `buffer` (queued).
    pub fn clear(&self, buffer: &wgpu::Buffer) {
        let mut enc = self.device.create_command_encoder(&Default::default());
        enc.clear_buffer(buffer, 0, None);
        self.queue.submit([enc.finish()]);
    }

    /// A zeroed storage buffer of `len` u32.
    pub fn storage_u32(&self, label: &str, len: usize) -> wgpu::Buffer {
        self.buffer(label, 4 * len as u64, 4)
    }

    fn download<T: bytemuck::Pod>(&self, buffer: &wgpu::Buffer, bytes: u64) -> Vec<T> {
        self.download_from(buffer, 0, bytes)
    }

    fn download_from<T: bytemuck::Pod>(
        &self,
        buffer: &wgpu::Buffer,
        offset: u64,
        bytes: u64,
    ) -> Vec<T> {
        if bytes == 0 {
            return Vec::new();
        }
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("download"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(buffer, offset, &staging, 0, bytes);
        self.queue.submit([enc.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        // A lost device or a failed map is not recoverable here: say so plainly.
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .expect("GPU device lost while waiting for a download");
        rx.recv()
            .expect("GPU map callback dropped")
            .expect("GPU buffer map failed");
        let view = slice.get_mapped_range().expect("GPU buffer not mapped");
        bytemuck::pod_collect_to_vec(&view)
    }

    /// Compile entry point `entry` of the WGSL `source`, whose `@workgroup_size` is
    /// [`WORKGROUP`].
    pub fn kernel(&self, source: &str, entry: &str) -> Result<Kernel, GpuError> {
        self.kernel_sized(source, entry, WORKGROUP)
    }

    /// As [`Gpu::kernel`], for an entry point of `@workgroup_size(workgroup)`.
    pub fn kernel_sized(
        &self,
        source: &str,
        entry: &str,
        workgroup: u32,
    ) -> Result<Kernel, GpuError> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(entry),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
        let pipeline = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Shader {
                entry: entry.to_string(),
                reason: e.to_string(),
            });
        }
        Ok(Kernel {
            pipeline,
            entry: entry.to_string(),
            workgroup,
        })
    }

    /// Dispatch `kernel` with (at least) one thread per index in `0..threads`, in whole
    /// workgroups, buffer k bound at
    /// `@binding(k)` of group 0 (in the order of `buffers`). Queued, not waited for:
    /// a later [`Gpu::download_f64`] waits. Nothing is dispatched for no threads (an
    /// empty particle set), so callers need no guard of their own.
    pub fn run(
        &self,
        kernel: &Kernel,
        buffers: &[&wgpu::Buffer],
        threads: usize,
    ) -> Result<(), GpuError> {
        if threads == 0 {
            return Ok(());
        }
        let groups = threads.div_ceil(kernel.workgroup as usize);
        let max = self.max_workgroups as usize;
        if groups > max {
            return Err(GpuError::TooLarge {
                threads,
                max: max * kernel.workgroup as usize,
            });
        }
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(k, b)| wgpu::BindGroupEntry {
                binding: k as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        let bind = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(&kernel.entry),
            layout: &kernel.pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let mut enc = self.device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(&kernel.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(groups as u32, 1, 1);
        }
        self.queue.submit([enc.finish()]);
        Ok(())
    }
}

/// One compiled compute entry point.
pub struct Kernel {
    pipeline: wgpu::ComputePipeline,
    entry: String,
    /// Its `@workgroup_size`.
    workgroup: u32,
}

/// Where each stage of the [`Backend`](crate::scheme::Backend) seam stands on the GPU:
/// (stage, what runs on the device in [`backend::GpuBackend`], what remains). A stage
/// with nothing done runs on the host through the CPU backend (an honest fallback, and
/// not listed among the backend's device stages); other kernels named here are tested
/// against their CPU twins but not yet called by the backend.
pub const STAGES: &[(&str, &str, &str)] = &[
    (
        "upload / download",
        "",
        "the particle store and derived arrays kept on the device between steps (the host store is the state now)",
    ),
    (
        "reorder",
        "",
        "cell binning with a parallel prefix sum is done (binning.rs); the bounding box as a device reduction, the permutation of every particle array",
    ),
    (
        "intermediate_positions",
        "eq. (9) with the periodic wrap (positions.rs)",
        "x* kept on the device for the neighbour stage (downloaded, then uploaded again now)",
    ),
    (
        "neighbours",
        "CRS neighbour lists from the device grid, the CPU's pattern exactly (lists.rs); correction matrices G_i, b_i, L_i (eqs. 3-5)",
        "the Fatehi-Manzari consistent Laplacian rows (that case runs the stage on the host)",
    ),
    ("free_surface", "", "the Marrone scan (eqs. 6-8)"),
    (
        "open_boundary_values",
        "",
        "inlet velocity, outlet interpolation and p = 0 zone",
    ),
    ("dry_walls", "", "walls without fluid neighbours to p = 0"),
    ("dummies", "", "dummy pressure and wall velocity"),
    (
        "predictor",
        "the u and v solves: BiCGStab with device reductions, Jacobi (krylov.rs, solver.rs)",
        "the viscous matrix in CSR (eq. 10) and its right-hand side; grad p^n",
    ),
    (
        "pressure_increment",
        "every solve (contact passes and the pinned row's closure included): BiCGStab with the host-built AMG and a device W-cycle (krylov.rs, amg.rs, solver.rs)",
        "the matrix from the device assembly (assembly.rs, tested, not yet called), the Rhie-Chow divergence (rhie_chow.wgsl, tested, not yet called), the right-hand side and its mean; scalars of the iteration on the device",
    ),
    (
        "correction",
        "grad dp with the air term, eqs. (12), (13) and the dummies, on the lists and geometry of the device neighbours stage (correct.rs)",
        "keeping u, v, p on the device between stages (uploaded and downloaded each step now)",
    ),
    (
        "max_divergence",
        "the divergence (eq. 3) of the corrected velocity on the device",
        "the max reduction over fluid off the surface (on the host now)",
    ),
    (
        "final_positions",
        "eq. (14) with the periodic wrap, from x^n and u^n kept on the device since eq. (9) (positions.rs)",
        "u^{n+1} and x* taken from the correction stage's device buffers (uploaded from the host now)",
    ),
    ("shifting", "", "ghosts and eqs. (32)-(36)"),
    ("absorption", "", "eqs. (27)-(29)"),
    (
        "open_boundary_transfer",
        "",
        "kind changes on the host, moving only the particles involved",
    ),
    ("check_positions", "", "finiteness and domain reduction"),
    ("statistics", "", "the StepTotals reduction"),
    (
        "solver_state",
        "",
        "the host slots' state, shared with the CPU backend (checkpoints resume across backends)",
    ),
];
