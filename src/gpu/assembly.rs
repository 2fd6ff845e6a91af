//! The pressure matrix of eq. (11) assembled in CSR on the GPU:
//! [`crate::scheme::pressure::pressure_matrix_into`] (Schwaiger's Laplacian rows), in the
//! paper's three passes (section 2.10: count per row, prefix sum, fill), as the host's
//! [`crate::scheme::assemble`] does with its sorted per-row lists.
//!
//! | kernel | does | CPU twin |
//! |---|---|---|
//! | `pressure_active.wgsl` | the unknown rows, whether a row is Dirichlet, the pin | `pressure_matrix_into`'s `active`, `has_dirichlet`, `pin` |
//! | `pressure_count.wgsl` | entries per row | `assemble_into`'s counts (after merging duplicate columns) |
//! | `scan.wgsl` | the row pointer | `assemble_into`'s `row_ptr` |
//! | `pressure_fill.wgsl` | columns ascending, values | `pressure_matrix_into`'s `row` closure, sorted and merged |
//!
//! The pattern (row pointer, columns, unknowns, pin) is integer work and equals the
//! host's exactly. The values are the host's sums: the diagonal in the same order, an
//! off-diagonal that merges several dummies' columns in list order where the host adds
//! them in its sort's order; they differ by round-off (`tests.rs`).

use super::binning::Binning;
use super::krylov::DeviceCsr;
use super::operators::{DeviceGeometry, DeviceLists};
use super::{Gpu, GpuError, Kernel};

/// The compiled assembly kernels.
pub struct Assembly {
    active: Kernel,
    count: Kernel,
    fill: Kernel,
}

/// The particle data the pressure matrix reads, on the device.
pub struct PressureInputs<'a> {
    /// `Particles::kind` as u32.
    pub kind: &'a wgpu::Buffer,
    /// `Particles::link`.
    pub link: &'a wgpu::Buffer,
    /// `Particles::colour` (the free surface: colour < 0.5).
    pub colour: &'a wgpu::Buffer,
    pub x: &'a wgpu::Buffer,
    pub vol: &'a wgpu::Buffer,
    /// `StepContext::outlet_zero_from`.
    pub outlet_zero_from: Option<f64>,
}

/// The pressure matrix on the device: [`crate::scheme::PressureMatrix`].
pub struct DevicePressureMatrix {
    pub a: DeviceCsr,
    /// 1 on the unknown rows, 0 elsewhere.
    pub active: wgpu::Buffer,
    /// The pin, [`u32::MAX`] for none (the host's `usize::MAX`).
    pub pin: u32,
    pub has_dirichlet: bool,
}

impl Assembly {
    pub fn new(gpu: &Gpu) -> Result<Assembly, GpuError> {
        let rows = include_str!("pressure_rows.wgsl");
        let shared = include_str!("pressure_shared.wgsl");
        let active = include_str!("pressure_active.wgsl");
        let count = include_str!("pressure_count.wgsl");
        let fill = include_str!("pressure_fill.wgsl");
        Ok(Assembly {
            active: gpu.kernel(&format!("{rows}\n{active}"), "pressure_active")?,
            count: gpu.kernel(&format!("{rows}\n{shared}\n{count}"), "pressure_count")?,
            fill: gpu.kernel(&format!("{rows}\n{shared}\n{fill}"), "pressure_fill")?,
        })
    }

    /// The pressure matrix of the particles `inp` with neighbour lists `lists` and the
    /// correction data `geo` (Schwaiger rows). Reads back the pin and the entry count
    /// (three words) to size the matrix: once per assembly.
    pub fn pressure_matrix(
        &self,
        gpu: &Gpu,
        bin: &Binning,
        near: (&DeviceLists, &DeviceGeometry),
        inp: &PressureInputs<'_>,
    ) -> Result<DevicePressureMatrix, GpuError> {
        let (lists, geo) = near;
        let n = lists.n;
        let zone = match inp.outlet_zero_from {
            Some(x) => [1.0, x],
            None => [0.0, 0.0],
        };
        let zone = gpu.upload_f64("outlet zone", &zone);
        let active = gpu.storage_u32("active", n);
        let flags = gpu.upload_u32("flags", &[0, u32::MAX]);
        let head = [&lists.row, &lists.nbr, inp.kind];
        let mut bufs = head.to_vec();
        bufs.extend([inp.colour, inp.x, &zone, &active, &flags]);
        gpu.run(&self.active, &bufs, n)?;
        let f = gpu.download_u32(&flags, 2);
        let has_dirichlet = f[0] != 0;
        let pin = if has_dirichlet { u32::MAX } else { f[1] };
        let counts = gpu.storage_u32("a_row", n + 1);
        let mut bufs = head.to_vec();
        bufs.extend([inp.link, &active, &flags, &counts]);
        gpu.run(&self.count, &bufs, n)?;
        bin.scan(gpu, &counts, n + 1)?;
        let nnz = gpu.download_u32_at(&counts, n) as usize;
        let col = gpu.storage_u32("a_col", nnz);
        let val = gpu.storage("a_val", nnz);
        let mut bufs = head.to_vec();
        bufs.extend([
            inp.link,
            &active,
            &flags,
            &lists.pair,
            inp.vol,
            &geo.b,
            &geo.lap_l,
            &counts,
            &col,
            &val,
            inp.colour,
        ]);
        gpu.run(&self.fill, &bufs, n)?;
        Ok(DevicePressureMatrix {
            a: DeviceCsr {
                row: counts,
                col,
                val,
                n,
                nnz,
            },
            active,
            pin,
            has_dirichlet,
        })
    }
}
